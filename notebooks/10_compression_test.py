# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 10 · Compression tests
#
# The force–displacement curve of a quasi-static compression test, as experimental Kresling
# papers report it (`docs/model.md`, "Quasi-static analysis", "Compression tests"): a press
# holds the top panel at a height `H` and moves it down slowly, the top panel free to turn or
# locked, and the chain follows its stable equilibria. We read off the axial force `F` on the
# top panel (positive: it pushes the panel up), the stored energy, every module's height, the
# snaps where the chain jumps (displacement control) and the snap-through and snap-back points
# under force control (the limit points of `F`), for one module and for chains.

# %%
import jax

jax.config.update("jax_enable_x64", True)

import io
import math
import os
import time

import numpy as np
from IPython.display import Image, display
from matplotlib.figure import Figure

import kresling_jax as kj
from kresling_jax import plotting

QUICK = os.environ.get("KRESLING_QUICK", "0") == "1"  # small grids and short runs (CI)


def show(fig, dpi=90):
    """Display a matplotlib Figure (the package never touches pyplot)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    display(Image(buf.getvalue()))


print("QUICK =", QUICK, "| JAX", jax.__version__, "on", jax.devices()[0].platform)

# %% [markdown]
# ## One module, its twist free
#
# The paper's tote (`n = 8`, `R0 = 0.917`, `δ0 = 55°`, region III) pressed from its stress-free
# height `H = 1` down to `H = 0.1`. The force vanishes at the stable states and the saddle that
# `kresling stability` reports; it peaks at the snap-through point, where a press that
# prescribed the force would let the module snap shut, and has a minimum (negative: the module
# must be pulled) at the snap-back point.

# %%
from kresling_jax import compression, statics

num = 61 if QUICK else 201
one = kj.chain(kj.module(), 1)
t0 = time.perf_counter()
free = compression.compression_test(one, 1.0, 0.1, num)
print(f"{num} heights in {time.perf_counter() - t0:.1f} s (compilation included)\n")
print(free)
st = statics.stable_states(kj.module())
print(f"\nstable_states: extended {float(st.extended_height):.6f}, saddle "
      f"{float(st.saddle_height):.6f}, other {float(st.other_height):.6f}")
show(plotting.plot_compression(free))

# %% [markdown]
# The work of the press, `W = -∫ F dH` with the path's own quadrature (cubic Hermite: the
# path knows `F` and its derivative `-k` at every point), equals the stored energy:

# %%
E = np.asarray(free.path.energy)
print(f"max |U - U0 - W| = {np.max(np.abs(E - E[0] - np.asarray(free.work))):.2e} k_a h0^2")
H, F = np.asarray(free.path.height), np.asarray(free.path.force)
trap = -np.cumsum(np.r_[0.0, 0.5 * (F[1:] + F[:-1]) * np.diff(H)])
print(f"plain trapezoid on the same points: max error {np.max(np.abs(E - E[0] - trap)):.2e}")

# %% [markdown]
# ## Twist locked
#
# Locked, the top panel keeps the twist it had at the start (`δ0` at `H = 1`). The module is
# then a structure with no free coordinate: its force is the truss force at fixed twist,
# `F = -n h [(1 - a0/L_a) + r_k (1 - b0/L_b)]`, far stiffer than with the twist free, and the
# fixture must hold a torque `-τ`.

# %%
locked = compression.compression_test(one, 1.0, 0.1, num, twist="locked")
print(locked)
mod = kj.module()
h, phi = np.asarray(locked.path.height), float(mod.delta0)
R0, n = float(mod.R0), mod.n
a0, b0 = float(mod.a0), float(mod.b0)
La = np.sqrt(h**2 + 2 * R0**2 * (1 - np.cos(phi)))
Lb = np.sqrt(h**2 + 2 * R0**2 * (1 - np.cos(phi + 2 * np.pi / n)))
closed = -n * h * ((1 - a0 / La) + (1 - b0 / Lb))
print(f"\nmax |F - closed form| = {np.max(np.abs(np.asarray(locked.path.force) - closed)):.1e}")

fig = Figure(figsize=(7, 4), layout="constrained")
ax, ax2 = fig.subplots(1, 2)
ax.plot(H, F, label="twist free")
ax.plot(h, np.asarray(locked.path.force), label="twist locked")
ax.set_xlabel("top height $H$")
ax.set_ylabel("force $F$ ($k_a h_0$)")
ax.invert_xaxis()
ax.legend()
ax.grid(alpha=0.3)
ax2.plot(h, np.asarray(locked.path.torque), color="C1")
ax2.set_xlabel("top height $H$")
ax2.set_ylabel(r"torque $\tau$ on the top panel ($k_a h_0^2$)")
ax2.invert_xaxis()
ax2.grid(alpha=0.3)
show(fig)

# %% [markdown]
# ## A chain snaps module by module
#
# Three equal modules (two in QUICK mode), twist free. The uniform chain loses stability where
# one module's force peaks; which module goes is then a tie, and the bottom one goes first.
# Every further snap collapses one more module, at the top height where the branch the chain
# follows ends: module heights, the force and the stored energy jump there, and the energy
# released is dissipated.

# %%
# QUICK (CI): two modules, pressed as the test suite presses them (its compiled programs).
pressed = kj.chain(kj.module(), 2 if QUICK else 3)
chain_test = compression.compression_test(pressed, *((2.0, 1.3, 71) if QUICK else (3.0, 1.2, 271)))
print(chain_test)
s = chain_test.snaps
for k in range(s.height.shape[0]):
    print(f"snap at H = {float(s.height[k]):.5f}: module {int(s.module[k]) + 1}, heights "
          f"{np.round(np.asarray(s.module_heights_before[k]), 3)} -> "
          f"{np.round(np.asarray(s.module_heights_after[k]), 3)}, released "
          f"{float(s.energy_released[k]):.2e} k_a h0^2")
E3 = np.asarray(chain_test.path.energy)
balance = E3 - E3[0] - (np.asarray(chain_test.work) - np.asarray(chain_test.released))
print(f"energy balance U - U0 - (W - D): max {np.max(np.abs(balance)):.1e}")
show(plotting.plot_compression(chain_test))

# %% [markdown]
# ## Differentiable in the design
#
# Along a smooth stretch of the path every equilibrium is differentiated implicitly, so
# `jax.grad` of, say, the force at `H = 0.8` with respect to `δ0` and `R0` is exact; finite
# differences agree.

# %%
heights = np.linspace(1.1, 0.2, 61)  # heights[20] = 0.8


def force_at_0_8(delta0, R0):
    path = compression.compression_path(kj.chain(kj.module(delta0=delta0, R0=R0), 1), heights)
    return path.force[20]


d0, r0 = math.radians(55.0), 0.917
g = jax.grad(force_at_0_8, argnums=(0, 1))(jax.numpy.asarray(d0), jax.numpy.asarray(r0))
eps = 1e-6
fd = ((force_at_0_8(d0 + eps, r0) - force_at_0_8(d0 - eps, r0)) / (2 * eps),
      (force_at_0_8(d0, r0 + eps) - force_at_0_8(d0, r0 - eps)) / (2 * eps))
print(f"dF/d(delta0) = {float(g[0]):.8f} per rad (finite differences {float(fd[0]):.8f})")
print(f"dF/dR0       = {float(g[1]):.8f}         (finite differences {float(fd[1]):.8f})")

# %% [markdown]
# ## The snap-through force over the design
#
# The peak force of one module (its snap-through point under force control) over `δ0`: a
# design quantity an experiment measures directly.

# %%
d_deg = np.linspace(30.0, 65.0, 4 if QUICK else 15)
peaks, where = [], []
for d in d_deg:
    test = compression.compression_test(kj.chain(kj.module(delta0=math.radians(d)), 1), 1.0,
                                        0.3, num)
    lp = test.limit_points
    through = np.asarray(lp.kind) == 1
    peaks.append(float(np.asarray(lp.force)[through][0]) if np.any(through) else np.nan)
    where.append(float(np.asarray(lp.height)[through][0]) if np.any(through) else np.nan)
fig = Figure(figsize=(7, 3.5), layout="constrained")
ax, ax2 = fig.subplots(1, 2)
ax.plot(d_deg, peaks, "o-")
ax.set_xlabel(r"$\delta_0$ (deg)")
ax.set_ylabel(r"snap-through force ($k_a h_0$)")
ax.grid(alpha=0.3)
ax2.plot(d_deg, where, "o-", color="C1")
ax2.set_xlabel(r"$\delta_0$ (deg)")
ax2.set_ylabel("snap-through height $H$")
ax2.grid(alpha=0.3)
show(fig)
