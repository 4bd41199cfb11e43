# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 02 · Stability regions
#
# The paper's Figs. 6 and 8 (`docs/model.md`, "The paper's scenes"): the energy along the
# minimum-energy path `E(p3)` over the stress-free twist `δ0` (10°–85°) and over the panel radius
# `R0` (0.6–1.8, at `δ0 = 53°`), with the stable branches, the regions I–IV and the compaction
# ratio `η = h_c/h_d`; then the six energy curves of the paper (its Fig. 7).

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

base = kj.module(n=8, R0=0.917, delta0=math.radians(53.0))
heights = np.linspace(0.0, 1.6, 41 if QUICK else 121)
d_vals = np.radians(np.linspace(10.0, 85.0, 61 if QUICK else 151))
t0 = time.perf_counter()
st_d = statics.stability_sweep("delta0", d_vals, base)
rb_d = statics.region_boundaries("delta0", d_vals, base, sweep=st_d)
E_d = statics.energy_map("delta0", d_vals, base, heights)
print(f"δ0 sweep of {d_vals.size} designs: {time.perf_counter() - t0:.1f} s "
      f"(all converged: {bool(np.all(st_d.ok))})")
show(plotting.plot_energy_vs_design(d_vals, heights, E_d, st_d, "delta0", rb_d))

# %% [markdown]
# Region boundaries, each located by bisection on `δ0` between neighbouring sweep points (the
# bracket width is the error bound). The paper's values are printed alongside as a check.

# %%
for v, a, b, w in zip(np.degrees(np.asarray(rb_d.value)), np.asarray(rb_d.from_region),
                      np.asarray(rb_d.to_region), np.degrees(np.asarray(rb_d.width))):
    print(f"{statics.REGION_NAMES[a - 1]:>3} -> {statics.REGION_NAMES[b - 1]:<3} "
          f"at δ0 = {v:7.3f}° (± {w / 2:.3f}°)")
print("paper: I|II 24°, II|III 49° (once 49.5°), III|IV 67.5°")
show(plotting.plot_compaction(d_vals, st_d, "delta0"))

# %% [markdown]
# ## The same over `R0` at `δ0 = 53°`

# %%
# As many designs as the δ0 sweep, so that its compiled batch is reused.
r_vals = np.linspace(0.6, 1.8, d_vals.size)
st_r = statics.stability_sweep("R0", r_vals, base)
E_r = statics.energy_map("R0", r_vals, base, heights)
rb_r = statics.region_boundaries("R0", r_vals, base, sweep=st_r)
print("boundaries at R0 =", np.round(np.asarray(rb_r.value), 4))
show(plotting.plot_energy_vs_design(r_vals, heights, E_r, st_r, "R0", rb_r))
show(plotting.plot_compaction(r_vals, st_r, "R0"))

# %% [markdown]
# ## Six energy curves
#
# `E(p3)` for `δ0` = 20°, 32°, 49°, 53°, 67°, 80° (one batched `energy_map` call), each on its
# own energy scale; the dots are the local minima of the sampled curve.

# %%
six = np.array([20.0, 32.0, 49.0, 53.0, 67.0, 80.0])
hh = np.linspace(0.0, 1.6, 81 if QUICK else 321)
E6 = np.asarray(statics.energy_map("delta0", np.radians(six), base, hh))
fig = Figure(figsize=(10, 5.5), layout="constrained")
for ax, d, E in zip(fig.subplots(2, 3, sharex=True).ravel(), six, E6):
    ax.plot(hh, E, "k-")
    inner = (E[1:-1] <= E[:-2]) & (E[1:-1] <= E[2:])
    mins = np.concatenate([[E[0] < E[1]], inner, [False]])
    ax.plot(hh[mins], E[mins], "o", color="C3", label="local minima")
    ax.set_ylim(-0.05 * E[hh <= 1.35].max(), 1.15 * E[hh <= 1.35].max())
    ax.set_title(rf"$\delta_0 = {d:.0f}°$")
    ax.grid(alpha=0.3)
for ax in fig.axes[3:]:
    ax.set_xlabel("height $p_3$")
fig.axes[0].set_ylabel("$E(p_3)$")
fig.axes[3].set_ylabel("$E(p_3)$")
fig.axes[0].legend(fontsize="small")
show(fig)
