# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 05 · Off-axis motion: kicks and a damaged side
#
# The paper's Fig. 12 (`docs/model.md`, "The paper's scenes"). The axial model cannot leave the
# axis, so these scenes run the full 6-DOF model (`run_scene` switches automatically and says
# why). `fig12a`: `fig10a` with the top panel kicked (`ṗ3 = 0.1`, `ω2 = 0.3`); `fig12b`: a
# larger kick (`ω2 = 0.4`); `fig12c`: no kick, but two vertical trusses on one side of every
# module at 50 % stiffness and damping.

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
from kresling_jax.scenes import get_scene, run_scene

T1 = 30.0 if QUICK else None
runs = {}
for name in ("fig12a", "fig12b", "fig12c"):
    t0 = time.perf_counter()
    r = run_scene(get_scene(name), t1=T1)
    jax.block_until_ready(r)
    runs[name] = r
    sol = r.solution
    print(f"{name}: {r.model} model ({r.model_reason}); t_final = {float(sol.t_final):.1f}; "
          f"heights {np.round(np.asarray(sol.final_module_heights), 3)}; "
          f"deployed {np.asarray(r.deployed).astype(int)} ({time.perf_counter() - t0:.1f} s)")

# %% [markdown]
# ## Off-axis coordinates
#
# Lateral displacement `(p1, p2)` and the tilts `β`, `α` of every panel. A kick excites the
# lightly damped off-axis modes; the damaged side tilts the tube towards the weak trusses.

# %%
fig = Figure(figsize=(11, 6.5), layout="constrained")
grid = fig.subplots(2, 3, sharex="col")
for col, (name, r) in enumerate(runs.items()):
    sol = r.solution
    ts = np.asarray(sol.ts)
    lateral = np.linalg.norm(np.asarray(sol.positions[..., :2]), axis=-1)
    tilt = np.degrees(np.asarray(sol.euler[..., 1:]))
    for j in range(lateral.shape[1]):
        grid[0, col].plot(ts, lateral[:, j], label=f"panel {j + 1}")
        grid[1, col].plot(ts, tilt[:, j, 0], color=f"C{j}", label=f"β{j + 1}")
        grid[1, col].plot(ts, tilt[:, j, 1], color=f"C{j}", ls="--")
    grid[0, col].set_title(name)
    grid[1, col].set_xlabel("time $t$")
grid[0, 0].set_ylabel(r"lateral offset $\sqrt{p_1^2 + p_2^2}$")
grid[1, 0].set_ylabel(r"tilts $\beta$ (solid), $\alpha$ (dashed) (deg)")
grid[0, 0].legend(fontsize="small")
show(fig, dpi=70)

# %% [markdown]
# ## Heights and twists, and the damaged tube in 3D

# %%
for name, r in runs.items():
    show(plotting.plot_time_series(r.solution, title=name), dpi=60)
r = runs["fig12c"]
times = np.linspace(0.0, float(r.solution.t_final), 4)
show(plotting.plot_snapshots(r.solution, r.scene.chain, times, title="fig12c: damaged side",
                             elev=10.0), dpi=70)
