# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 03 · Deployment dynamics
#
# The paper's Figs. 9 and 10 (`docs/model.md`, "The paper's scenes"): four modules compressed and
# released from rest, base fixed, critical damping. `fig9`: `δ0 = 22°` (monostable) at 40 %;
# `fig10a`/`fig10b`: `δ0 = 55°` (bistable) at 22.5 % and 25 %; `fig10c`: 22.5 % with the damping
# halved. The presets carry a stiff panel contact (panels cannot interpenetrate). `run_scene`
# picks the reduced axial model for these axisymmetric scenes.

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

T1 = 60.0 if QUICK else None  # None: the preset's duration with its steady-state stop
runs = {}
for name in ("fig9", "fig10a", "fig10b", "fig10c"):
    sc = get_scene(name)
    t0 = time.perf_counter()
    r = run_scene(sc, t1=T1)
    jax.block_until_ready(r)
    runs[name] = r
    sol = r.solution
    print(f"{name:7s} {r.model:5s} t_final = {float(sol.t_final):6.1f}  steps = "
          f"{int(sol.num_steps):6d}  heights = {np.round(np.asarray(sol.final_module_heights), 3)}"
          f"  deployed = {np.asarray(r.deployed).astype(int)}  ({time.perf_counter() - t0:.1f} s)")

# %% [markdown]
# ## Time series: panel heights and twists

# %%
for name, r in runs.items():
    show(plotting.plot_time_series(r.solution, title=f"{name}: {r.scene.description}"), dpi=70)

# %% [markdown]
# ## 3D snapshots
#
# Trusses coloured by strain on one colour scale per strip: watch which modules snap through to
# the deployed state and which stay compressed.

# %%
for name in ("fig9", "fig10a"):
    r = runs[name]
    t_end = float(r.solution.t_final)
    times = np.linspace(0.0, min(t_end, 60.0), 5)
    show(plotting.plot_snapshots(r.solution, r.scene.chain, times, title=name), dpi=70)

# %% [markdown]
# ## Animation
#
# `plotting.animate` writes a GIF (matplotlib's Pillow writer) or, with a `.mp4` path and ffmpeg
# installed, an MP4. The command line does the same: `kresling run fig10a --animate`.

# %%
import tempfile
from pathlib import Path

out = Path(tempfile.mkdtemp()) / "fig10a.gif"
r = runs["fig10a"]
every = 60 if QUICK else 12  # every 12th saved time: a GIF of about half a megabyte
t0 = time.perf_counter()
plotting.animate(r.solution, r.scene.chain, out, fps=15, every=every, dpi=60, title="fig10a")
print(f"wrote {out.name} ({out.stat().st_size / 1e3:.0f} kB) in {time.perf_counter() - t0:.1f} s")
display(Image(filename=str(out)))

# %% [markdown]
# ## A 3D view to turn
#
# `plotting.view_figure` draws the same trajectory with plotly: drag to rotate, scroll to zoom,
# and a time slider with a play button, the module heights and the energy following it (at most
# 200 of the saved times; here ten, to keep the notebook small). JupyterLab and VS Code show
# it interactive; a static page (this site, a notebook viewer) shows the snapshot of the last
# frame that comes with it. `plotting.write_view` writes it as one HTML file that opens offline
# in any browser, as `kresling run fig10a --html` and `kresling view RUN_DIR` do
# (`pip install 'kresling_jax[view]'`).

# %%
import base64
import json

fig = plotting.view_figure(r.solution, r.scene.chain, max_frames=4 if QUICK else 10,
                           title="fig10a")
snapshot = io.BytesIO()
plotting.plot_chain(r.scene.chain, r.solution.ys[-1], title="fig10a, last frame",
                    figsize=(3.5, 4)).savefig(snapshot, format="png", dpi=70,
                                              bbox_inches="tight")
display({"application/vnd.plotly.v1+json": json.loads(fig.to_json()),
         "image/png": base64.b64encode(snapshot.getvalue()).decode(),
         "text/plain": f"3D view of fig10a: {len(fig.frames)} frames"}, raw=True)
