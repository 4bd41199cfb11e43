# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 01 · Geometry and energy of one Kresling module
#
# The paper's Fig. 5 (`docs/model.md`, "The paper's scenes"): one module (`n = 8`,
# `R0 = 0.917`, `δ0 = 32°`). We draw it in 3D, map its strain energy over height `p3` and twist `γ`
# (zero at the stress-free state), follow the minimum-energy deployment path `γ*(p3)` and read the
# vertical and diagonal truss strains along it. Angles are radians in the Python API; figures use
# degrees.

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

# %%
from kresling_jax import statics

mod = kj.module(n=8, R0=0.917, delta0=math.radians(32.0))
ch = kj.chain(mod)
a0, b0 = float(mod.a0), float(mod.b0)
R0, d0 = float(mod.R0), float(mod.delta0)
print(f"a0 = {a0:.5f}  (closed form {math.sqrt(1 + 2 * R0**2 * (1 - math.cos(d0))):.5f})")
print(f"b0 = {b0:.5f}  (closed form "
      f"{math.sqrt(1 + 2 * R0**2 * (1 - math.cos(d0 + 2 * math.pi / 8))):.5f})")

# %% [markdown]
# ## The module in 3D
#
# Three poses on the minimum-energy path: stress-free (`p3 = 1`), and compressed to 60 % and 30 %
# at the twist that minimises the energy. Trusses are coloured by strain `ΔL/L0` (blue: shortened,
# red: stretched, grey: unstrained).

# %%
heights_3d = np.array([1.0, 0.6, 0.3])
pts = statics.energy_path(mod, heights_3d)
lim = float(np.max(np.abs(np.concatenate([np.asarray(pts.strain_vertical),
                                           np.asarray(pts.strain_diagonal)]))))
fig = Figure(figsize=(10, 3.8), layout="constrained")
axes = []
for k, h in enumerate(heights_3d):
    ax = fig.add_subplot(1, 3, k + 1, projection="3d")
    state = np.array([[h, float(pts.phi[k]), 0.0, 0.0]])  # axial state: height, twist, rates
    art = plotting.draw_chain(ax, ch, state, strain_limit=lim, zmax=1.1)
    ax.set_title(f"$p_3 = {h:.1f}$, $\\gamma^* = {np.degrees(float(pts.gamma[k])):.1f}°$")
    axes.append(ax)
fig.colorbar(art.mappable, ax=axes, shrink=0.6, label=r"truss strain $\Delta L/L_0$")
show(fig)

# %% [markdown]
# ## Energy landscape and the minimum-energy path
#
# `statics.energy_landscape` evaluates the strain energy on a `(p3, φ)` grid; the white curve is
# `γ*(p3)` from `statics.energy_path` (a grid search followed by a Newton polish for every height).

# %%
H, T = (41, 51) if QUICK else (161, 181)
twists = d0 + np.radians(np.linspace(-np.degrees(d0) - 60.0, 90.0, T))
show(plotting.plot_landscape(mod, heights=np.linspace(0.0, 1.6, H), twists=twists))

# %% [markdown]
# ## Truss strains along the path

# %%
path = statics.energy_path(mod, np.linspace(0.0, 1.6, 41 if QUICK else 161))
print("all minimisations converged:", bool(np.all(path.ok)))
show(plotting.plot_strains(path))

# %% [markdown]
# ## Stable states
#
# `statics.stable_states` locates the minima of `E(p3)`. For `δ0 = 32°` the paper reports region
# II (asymmetric bistable: the flat state `p3 = 0` is a second, strained, stable state). This is a
# check to read, not a target the notebook enforces.

# %%
import equinox as eqx

# `stable_states` is not jitted at its boundary: compiling it whole is faster than running it
# op by op.
s = eqx.filter_jit(statics.stable_states)(mod)
region = statics.REGION_NAMES[int(s.region) - 1]
print(f"region {region}; second stable state: {bool(s.has_other)} at p3 = "
      f"{float(s.other_height):.4f} with energy {float(s.other_energy):.4g}")
print(f"saddle at p3 = {float(s.saddle_height):.4f}; barriers: deploy "
      f"{float(s.barrier_deploy):.4g}, collapse {float(s.barrier_collapse):.4g}")
print("paper: region II for 24° < δ0 < 49.5°")
