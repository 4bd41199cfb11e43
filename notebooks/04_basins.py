# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 04 · Basins of attraction
#
# The paper's Fig. 11 (`docs/model.md`, "The paper's scenes"): where does one released module
# settle? Each cell of a map is one module released from rest at an initial compression `p3(0)`
# (at its minimum-energy twist); it is labelled *deployed* or *other state* once its total energy
# has fallen below the saddle's energy (a rigorous criterion: it can no longer cross), and
# *undecided* otherwise (never a guess). `basins.basin_map` integrates all cells in a batched pool
# of lanes. Outside QUICK the grids are the paper's resolution (0.02° in `δ0`, 0.01 in `R0`); the
# δ0 map then takes a few minutes on a laptop CPU and is saved under `runs/notebooks/` so that a
# rerun resumes from disk.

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
from pathlib import Path

from kresling_jax import basins

if QUICK:
    d_vals = np.radians(np.linspace(45.0, 65.0, 12))
    r_vals = np.linspace(0.7, 1.3, 12)
    comps = np.linspace(0.05, 0.6, 10)
    out_d = out_r = None
    t_max = None  # the default adaptive horizon (no cell of this grid is near 67.5°)
else:
    d_vals = np.radians(np.arange(40.0, 70.0 + 1e-9, 0.02))
    r_vals = np.arange(0.6, 1.8 + 1e-9, 0.01)
    comps = np.linspace(0.02, 0.7, 69)
    root = Path.cwd().parent if Path.cwd().name == "notebooks" else Path.cwd()
    out_d, out_r = root / "runs/notebooks/basin_delta0", root / "runs/notebooks/basin_R0"
    t_max = 2e4  # cap of the adaptive horizon for the δ0 map (see below)
print(f"δ0 map: {d_vals.size} x {comps.size} cells; R0 map: {r_vals.size} x {comps.size} cells")

# %%
bm_d = basins.basin_map("delta0", d_vals, comps, integrator=basins.Integrator(t_max=t_max),
                        storage=basins.Storage(out_d))
print(f"compile {bm_d.compile_time_s:.1f} s, solve {bm_d.wall_time_s:.1f} s, "
      f"{bm_d.cells_per_second:.0f} cells/s; undecided cells: {int(np.sum(~bm_d.decided))}")
show(plotting.plot_basin_map(bm_d, title="one module, n = 8, R0 = 0.917"))

# %% [markdown]
# A cell still undecided at the first horizon `t1` (default 1000) carries on in its lane up to
# the cap `t_max` of the adaptive horizon. Grey cells are still undecided there: designs near the
# zero-stiffness point `δ0 = 67.5°` ring for a long time with an energy barrier close to zero, and
# need `t ≈ 1.9e4 / d²` to be decided (`d = |67.5° - δ0|` in degrees; docs/model.md,
# "Basin maps: adaptive horizon").
# The full-resolution map above caps the horizon at `t_max = 2e4`, which leaves a band of about
# ±1° around 67.5° grey; the default cap (3e5) narrows it to ±0.26° at a much larger cost. Next,
# the map over `R0` at `δ0 = 55°`.

# %%
base55 = kj.module(delta0=math.radians(55.0))
bm_r = basins.basin_map("R0", r_vals, comps, base=base55, storage=basins.Storage(out_r))
print(f"compile {bm_r.compile_time_s:.1f} s, solve {bm_r.wall_time_s:.1f} s; "
      f"undecided cells: {int(np.sum(~bm_r.decided))}")
show(plotting.plot_basin_map(bm_r, title="one module, n = 8, δ0 = 55°"))

# %% [markdown]
# ## A check against a single simulation
#
# Pick one decided cell and rerun it with `kj.simulate` (diffrax, tight tolerance) to confirm its
# label.

# %%
from kresling_jax.scenes import run_scene, scene

lab = bm_d.labels_2d()
i, j = np.argwhere(lab >= 0)[len(np.argwhere(lab >= 0)) // 2]
d, c = float(bm_d.values[i]), float(bm_d.compressions[j])
sc = scene(kj.chain(kj.module(delta0=d)), c, t1=1000.0, settle_tol=1e-7)
r = run_scene(sc)
print(f"δ0 = {np.degrees(d):.2f}°, p3(0) = {c:.3f}: basin label {lab[i, j]}, "
      f"simulate: final height {float(r.solution.final_module_heights[0]):.4f}, "
      f"deployed = {bool(r.deployed[0])}")
