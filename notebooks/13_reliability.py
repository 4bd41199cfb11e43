# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 13 · Will the built structure deploy?
#
# A basin map (notebook 04) tells where one exact design lands. Near `δ0 = 60°` its deploy and
# stay stripes are a few tenths of a degree wide, while a folded or printed module is made to
# `δ0` within about a degree. `kresling_jax.reliability` answers the practical question: under a
# stated manufacturing and release scatter, how likely is it that every module deploys?
# (`docs/model.md`, "Deployment probability": the estimator, the interval, the undecided
# samples, the truncation rule and which model runs.)

# %%
import jax

jax.config.update("jax_enable_x64", True)

import io
import math
import os

import numpy as np
from IPython.display import Image, display
from matplotlib.figure import Figure

import kresling_jax as kj
from kresling_jax import basins, plotting
from kresling_jax.reliability import Scatter, Spread, deployment_probability, probability_map

QUICK = os.environ.get("KRESLING_QUICK", "0") == "1"  # small grids and few samples (CI)


def show(fig, dpi=90):
    """Display a matplotlib Figure (the package never touches pyplot)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    display(Image(buf.getvalue()))


print("QUICK =", QUICK, "| JAX", jax.__version__, "on", jax.devices()[0].platform)

# %% [markdown]
# ## One design under twist scatter
#
# `δ0 = 57° ± 0.5°`, released from rest at 30 % of its height. Each sample is a module of its
# own twist; the basin engine integrates all of them and labels each by the energy criterion.
# The interval is Wilson's 95 % interval (widened over any undecided sample, never guessed), and
# `grad=True` adds the likelihood-ratio estimate of `∂P/∂δ0` of the nominal twist.

# %%
mod = kj.module(delta0=math.radians(57.0))
res = deployment_probability(mod, Scatter(delta0=math.radians(0.5)), 500 if QUICK else 4000,
                             key=0, compression=0.3, grad=True)
print(res)
g, se = res.gradient.as_dict(degrees=True)
print(f"dP/dδ0 = {g['delta0']:.3f} ± {se['delta0']:.3f} per degree")
show(plotting.plot_reliability(res))

# %% [markdown]
# The histogram is the deterministic stripe pattern seen through the scatter: deployed samples
# (amber) below 56.8° and above 57.3°, the other stable state (blue) between. The probability
# is a little over one half, and moving the nominal twist up lowers it. Every sample is kept with
# its outcome, so a failure can be rebuilt and run on its own:

# %%
failed = int(np.flatnonzero(~res.deployed)[0])
run = kj.scenes.run_scene(res.scene(failed, t1=300.0))
print(f"sample {failed}: δ0 = {math.degrees(res.samples.delta0[failed, 0]):.3f}°, "
      f"outcome {list(run.outcome)} (the engine said "
      f"{kj.scenes.OUTCOMES[res.outcomes[failed, 0]]})")

# %% [markdown]
# ## The stripes wash out as the tolerance grows
#
# The paper's `δ0` map, and the probability of deploying over the same grid for twist
# tolerances (standard deviations) from 0.05° to 1°. Every cell draws its samples from the same
# key (common random numbers), so neighbouring cells differ only by their nominal design.

# %%
if QUICK:
    d_vals, comps, S = np.radians(np.linspace(55.0, 62.0, 8)), np.linspace(0.1, 0.9, 5), 16
else:
    d_vals, comps, S = np.radians(np.arange(55.0, 62.0 + 1e-9, 0.1)), np.linspace(
        0.1, 0.9, 17), 100
bm = basins.basin_map("delta0", d_vals, comps)
maps = {}
for sd in (0.05, 0.2, 0.5, 1.0):
    maps[sd] = probability_map("delta0", d_vals, comps, Scatter(delta0=math.radians(sd)), S,
                               key=1)
    print(f"± {sd:4.2f}°: {maps[sd].seconds:5.1f} s, {S} samples per cell, "
          f"{int(maps[sd].num_undecided.sum())} undecided")
show(plotting.plot_probability_map(maps[0.05], bm, title="P(deploy), δ0 ± 0.05°"))

# %%
fig = Figure(figsize=(13, 7), layout="constrained")
axes = fig.subplots(2, 2, sharex=True, sharey=True).ravel()
for ax, (sd, pm) in zip(axes, maps.items()):
    mesh = ax.pcolormesh(np.degrees(d_vals), comps, pm.probability.T, cmap="cividis", vmin=0,
                         vmax=1, shading="nearest")
    if d_vals.size > 1 and comps.size > 1:
        cs = ax.contour(np.degrees(d_vals), comps, pm.probability.T, levels=(0.5, 0.9, 0.99),
                        colors=["w", "#f4a300", "#c0392b"], linewidths=1.2)
        ax.clabel(cs, fmt="%.2f", fontsize="small")
    ax.set_title(f"δ0 ± {sd:g}°")
for ax in axes[2:]:
    ax.set_xlabel("$\\delta_0$ (deg)")
for ax in axes[::2]:
    ax.set_ylabel("initial height $p_3(0)$ ($h_0$)")
fig.colorbar(mesh, ax=axes, label="P(deploy) (dimensionless)")
show(fig)

# %% [markdown]
# At 0.05° the probability map is the deterministic map with soft edges; by 0.5° the narrow
# stripes have merged into a grey band where the structure deploys about half the time, and only
# the broad regions keep a probability near 0 or 1. A designer should sit where the contour of
# the required probability encloses the design with room to spare at the tolerance the process
# can hold. Per tolerance: how much of the map deploys with `P ≥ 0.99`, and the lowest release
# height (the most compact stowage) that still does. With 100 samples per cell an interval can
# certify no more than `P ≥ 0.963` (Wilson's lower end when every sample deploys); certifying
# 0.99 takes at least 381 samples (`kresling_jax.problems.reliable_compaction`).

# %%
for sd, pm in maps.items():
    ok = pm.probability >= 0.99
    line = f"± {sd:4.2f}°: P ≥ 0.99 in {int(ok.sum()):4d} of {ok.size} cells"
    heights = np.flatnonzero(ok.any(axis=0))
    if heights.size:
        j = heights.min()
        dd = np.degrees(d_vals[ok[:, j]])
        line += (f"; lowest release height with P ≥ 0.99: {comps[j]:.2f} "
                 f"(at δ0 {dd.min():.1f}° … {dd.max():.1f}°)")
    print(line + f"; interval's lower end ≥ 0.95 in {int(np.sum(pm.ci95[..., 0] >= 0.95))}")

# %% [markdown]
# The compact releases that deploy at 0.05° (the amber stripes at low heights) lose their
# certainty one by one as the tolerance grows; what is left at 1° is the band of releases just
# below the stress-free height. A compact, reliable design needs either a tighter twist tolerance
# or a design region whose deploying basin is wider than the tolerance.

# %% [markdown]
# ## Every crease its own stiffness
#
# Scatter of each truss's stiffness and damping breaks the axisymmetry, so the samples run on
# the full 6-DOF model (chosen automatically). With 5 % creases on top of the twist tolerance:

# %%
truss = Scatter(delta0=math.radians(0.5), k_vertical=0.05, k_diagonal=0.05,
                c_vertical=Spread(0.1, "lognormal"), c_diagonal=Spread(0.1, "lognormal"))
full = deployment_probability(mod, truss, 50 if QUICK else 400, key=2, compression=0.3)
print(full)
show(plotting.plot_reliability(full))
