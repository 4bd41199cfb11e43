"""Write the tutorial notebooks (``notebooks/NN_topic.ipynb``) from the cell lists below.

The notebooks are generated, committed with their outputs stripped, and executed by
``tests/test_notebooks.py`` in QUICK mode (``KRESLING_QUICK=1``: small grids and short runs).
Edit the cells here, then run ``python notebooks/_build.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent

HEADER = '''\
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


print("QUICK =", QUICK, "| JAX", jax.__version__, "on", jax.devices()[0].platform)'''


def md(text: str):
    return new_markdown_cell(text.strip("\n"))


def code(text: str):
    return new_code_cell(text.strip("\n"))


# --------------------------------------------------------------------------------------------
NB01 = [
    md("""
# 01 · Geometry and energy of one Kresling module

MODEL.md scene 1: one module (`n = 8`, `R0 = 0.917`, `δ0 = 32°`). We draw it in 3D, map its
strain energy over height `p3` and twist `γ` (zero at the stress-free state), follow the
minimum-energy deployment path `γ*(p3)` and read the vertical and diagonal truss strains along it.
Angles are radians in the Python API; figures use degrees.
"""),
    code(HEADER),
    code("""
from kresling_jax import statics

mod = kj.module(n=8, R0=0.917, delta0=math.radians(32.0))
ch = kj.chain(mod)
a0, b0 = float(mod.a0), float(mod.b0)
R0, d0 = float(mod.R0), float(mod.delta0)
print(f"a0 = {a0:.5f}  (closed form {math.sqrt(1 + 2 * R0**2 * (1 - math.cos(d0))):.5f})")
print(f"b0 = {b0:.5f}  (closed form "
      f"{math.sqrt(1 + 2 * R0**2 * (1 - math.cos(d0 + 2 * math.pi / 8))):.5f})")
"""),
    md("""
## The module in 3D

Three poses on the minimum-energy path: stress-free (`p3 = 1`), and compressed to 60 % and 30 %
at the twist that minimises the energy. Trusses are coloured by strain `ΔL/L0` (blue: shortened,
red: stretched, grey: unstrained).
"""),
    code("""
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
    ax.set_title(f"$p_3 = {h:.1f}$, $\\\\gamma^* = {np.degrees(float(pts.gamma[k])):.1f}°$")
    axes.append(ax)
fig.colorbar(art.mappable, ax=axes, shrink=0.6, label=r"truss strain $\\Delta L/L_0$")
show(fig)
"""),
    md("""
## Energy landscape and the minimum-energy path

`statics.energy_landscape` evaluates the strain energy on a `(p3, φ)` grid; the white curve is
`γ*(p3)` from `statics.energy_path` (a grid search followed by a Newton polish for every height).
"""),
    code("""
H, T = (41, 51) if QUICK else (161, 181)
twists = d0 + np.radians(np.linspace(-np.degrees(d0) - 60.0, 90.0, T))
show(plotting.plot_landscape(mod, heights=np.linspace(0.0, 1.6, H), twists=twists))
"""),
    md("## Truss strains along the path"),
    code("""
path = statics.energy_path(mod, np.linspace(0.0, 1.6, 41 if QUICK else 161))
print("all minimisations converged:", bool(np.all(path.ok)))
show(plotting.plot_strains(path))
"""),
    md("""
## Stable states

`statics.stable_states` locates the minima of `E(p3)`. For `δ0 = 32°` the paper reports region
II (asymmetric bistable: the flat state `p3 = 0` is a second, strained, stable state). This is a
check to read, not a target the notebook enforces.
"""),
    code("""
import equinox as eqx

# `stable_states` is not jitted at its boundary: compiling it whole is faster than running it
# op by op.
s = eqx.filter_jit(statics.stable_states)(mod)
region = statics.REGION_NAMES[int(s.region) - 1]
print(f"region {region}; second stable state: {bool(s.has_other)} at p3 = "
      f"{float(s.other_height):.4f} with energy {float(s.other_energy):.4g}")
print(f"saddle at p3 = {float(s.saddle_height):.4f}; barriers: deploy "
      f"{float(s.barrier_deploy):.4g}, collapse {float(s.barrier_collapse):.4g}")
print("paper (MODEL.md): region II for 24° < δ0 < 49.5°")
"""),
]

# --------------------------------------------------------------------------------------------
NB02 = [
    md("""
# 02 · Stability regions

MODEL.md scene 2: the energy along the minimum-energy path `E(p3)` over the stress-free twist
`δ0` (10°–85°) and over the panel radius `R0` (0.6–1.8, at `δ0 = 53°`), with the stable branches,
the regions I–IV and the compaction ratio `η = h_c/h_d`; then the six energy curves of the paper.
"""),
    code(HEADER),
    code("""
from kresling_jax import statics

base = kj.module(n=8, R0=0.917, delta0=math.radians(53.0))
heights = np.linspace(0.0, 1.6, 41 if QUICK else 121)
d_vals = np.radians(np.linspace(10.0, 85.0, 31 if QUICK else 151))
t0 = time.perf_counter()
st_d = statics.stability_sweep("delta0", d_vals, base)
rb_d = statics.region_boundaries("delta0", d_vals, base, sweep=st_d)
E_d = statics.energy_map("delta0", d_vals, base, heights)
print(f"δ0 sweep of {d_vals.size} designs: {time.perf_counter() - t0:.1f} s "
      f"(all converged: {bool(np.all(st_d.ok))})")
show(plotting.plot_energy_vs_design(d_vals, heights, E_d, st_d, "delta0", rb_d))
"""),
    md("""
Region boundaries, each located by bisection on `δ0` between neighbouring sweep points (the
bracket width is the error bound). The paper's values are printed alongside as a check.
"""),
    code("""
for v, a, b, w in zip(np.degrees(np.asarray(rb_d.value)), np.asarray(rb_d.from_region),
                      np.asarray(rb_d.to_region), np.degrees(np.asarray(rb_d.width))):
    print(f"{statics.REGION_NAMES[a - 1]:>3} -> {statics.REGION_NAMES[b - 1]:<3} "
          f"at δ0 = {v:7.3f}° (± {w / 2:.3f}°)")
print("paper: I|II 24°, II|III 49.5°, III|IV 67.5°")
show(plotting.plot_compaction(d_vals, st_d, "delta0"))
"""),
    md("## The same over `R0` at `δ0 = 53°`"),
    code("""
# As many designs as the δ0 sweep, so that its compiled batch is reused.
r_vals = np.linspace(0.6, 1.8, d_vals.size)
st_r = statics.stability_sweep("R0", r_vals, base)
E_r = statics.energy_map("R0", r_vals, base, heights)
rb_r = statics.region_boundaries("R0", r_vals, base, sweep=st_r)
print("boundaries at R0 =", np.round(np.asarray(rb_r.value), 4))
show(plotting.plot_energy_vs_design(r_vals, heights, E_r, st_r, "R0", rb_r))
show(plotting.plot_compaction(r_vals, st_r, "R0"))
"""),
    md("""
## Six energy curves

`E(p3)` for `δ0` = 20°, 32°, 49°, 53°, 67°, 80° (one batched `energy_map` call), each on its
own energy scale; the dots are the local minima of the sampled curve.
"""),
    code("""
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
    ax.set_title(rf"$\\delta_0 = {d:.0f}°$")
    ax.grid(alpha=0.3)
for ax in fig.axes[3:]:
    ax.set_xlabel("height $p_3$")
fig.axes[0].set_ylabel("$E(p_3)$")
fig.axes[3].set_ylabel("$E(p_3)$")
fig.axes[0].legend(fontsize="small")
show(fig)
"""),
]

# --------------------------------------------------------------------------------------------
NB03 = [
    md("""
# 03 · Deployment dynamics

MODEL.md scenes 3 and 4: four modules compressed and released from rest, base fixed, critical
damping. `fig9`: `δ0 = 22°` (monostable) at 40 %; `fig10a`/`fig10b`: `δ0 = 55°` (bistable) at
22.5 % and 25 %; `fig10c`: 22.5 % with the damping halved. The presets carry a stiff panel
contact (panels cannot interpenetrate). `run_scene` picks the reduced axial model for these
axisymmetric scenes.
"""),
    code(HEADER),
    code("""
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
"""),
    md("## Time series: panel heights and twists"),
    code("""
for name, r in runs.items():
    show(plotting.plot_time_series(r.solution, title=f"{name}: {r.scene.description}"), dpi=70)
"""),
    md("""
## 3D snapshots

Trusses coloured by strain on one colour scale per strip: watch which modules snap through to
the deployed state and which stay compressed.
"""),
    code("""
for name in ("fig9", "fig10a"):
    r = runs[name]
    t_end = float(r.solution.t_final)
    times = np.linspace(0.0, min(t_end, 60.0), 5)
    show(plotting.plot_snapshots(r.solution, r.scene.chain, times, title=name), dpi=70)
"""),
    md("""
## Animation

`plotting.animate` writes a GIF (matplotlib's Pillow writer) or, with a `.mp4` path and ffmpeg
installed, an MP4. The command line does the same: `kresling run fig10a --animate`.
"""),
    code("""
import tempfile
from pathlib import Path

out = Path(tempfile.mkdtemp()) / "fig10a.gif"
r = runs["fig10a"]
every = 60 if QUICK else 4
t0 = time.perf_counter()
plotting.animate(r.solution, r.scene.chain, out, fps=15, every=every, dpi=60, title="fig10a")
print(f"wrote {out} ({out.stat().st_size / 1e3:.0f} kB) in {time.perf_counter() - t0:.1f} s")
display(Image(filename=str(out)))
"""),
]

# --------------------------------------------------------------------------------------------
NB04 = [
    md("""
# 04 · Basins of attraction

MODEL.md scene 5: where does one released module settle? Each cell of a map is one module
released from rest at an initial compression `p3(0)` (at its minimum-energy twist); it is
labelled *deployed* or *other state* once its total energy has fallen below the saddle's energy
(a rigorous criterion: it can no longer cross), and *undecided* otherwise (never a guess).
`basins.basin_map` integrates all cells in a batched pool of lanes. Outside QUICK the grids are
the paper's resolution (0.02° in `δ0`, 0.01 in `R0`); the δ0 map then takes a few minutes on a
laptop CPU and is saved under `runs/notebooks/` so that a rerun resumes from disk.
"""),
    code(HEADER),
    code("""
from pathlib import Path

from kresling_jax import basins

if QUICK:
    d_vals = np.radians(np.linspace(45.0, 65.0, 12))
    r_vals = np.linspace(0.7, 1.3, 12)
    comps = np.linspace(0.05, 0.6, 10)
    out_d = out_r = None
else:
    d_vals = np.radians(np.arange(40.0, 70.0 + 1e-9, 0.02))
    r_vals = np.arange(0.6, 1.8 + 1e-9, 0.01)
    comps = np.linspace(0.02, 0.7, 69)
    root = Path.cwd().parent if Path.cwd().name == "notebooks" else Path.cwd()
    out_d, out_r = root / "runs/notebooks/basin_delta0", root / "runs/notebooks/basin_R0"
print(f"δ0 map: {d_vals.size} x {comps.size} cells; R0 map: {r_vals.size} x {comps.size} cells")
"""),
    code("""
bm_d = basins.basin_map("delta0", d_vals, comps, out_dir=out_d)
print(f"compile {bm_d.compile_time_s:.1f} s, solve {bm_d.wall_time_s:.1f} s, "
      f"{bm_d.cells_per_second:.0f} cells/s; undecided cells: {int(np.sum(~bm_d.decided))}")
show(plotting.plot_basin_map(bm_d, title="one module, n = 8, R0 = 0.917"))
"""),
    md("""
Grey cells are not decided by the horizon `t1` (default 1000): designs near the zero-stiffness
point `δ0 = 67.5°` ring for a long time with an energy barrier close to zero. A larger `t1` (an
argument of `basin_map`) decides more of them, at a cost. Next, the map over `R0` at `δ0 = 55°`.
"""),
    code("""
base55 = kj.module(delta0=math.radians(55.0))
bm_r = basins.basin_map("R0", r_vals, comps, base=base55, out_dir=out_r)
print(f"compile {bm_r.compile_time_s:.1f} s, solve {bm_r.wall_time_s:.1f} s; "
      f"undecided cells: {int(np.sum(~bm_r.decided))}")
show(plotting.plot_basin_map(bm_r, title="one module, n = 8, δ0 = 55°"))
"""),
    md("""
## A check against a single simulation

Pick one decided cell and rerun it with `kj.simulate` (diffrax, tight tolerance) to confirm its
label.
"""),
    code("""
from kresling_jax.scenes import scene, run_scene

lab = bm_d.labels_2d()
i, j = np.argwhere(lab >= 0)[len(np.argwhere(lab >= 0)) // 2]
d, c = float(bm_d.values[i]), float(bm_d.compressions[j])
sc = scene(kj.chain(kj.module(delta0=d)), c, t1=1000.0, settle_tol=1e-7)
r = run_scene(sc)
print(f"δ0 = {np.degrees(d):.2f}°, p3(0) = {c:.3f}: basin label {lab[i, j]}, "
      f"simulate: final height {float(r.solution.final_module_heights[0]):.4f}, "
      f"deployed = {bool(r.deployed[0])}")
"""),
]

# --------------------------------------------------------------------------------------------
NB05 = [
    md("""
# 05 · Off-axis motion: kicks and a damaged side

MODEL.md scene 6. The axial model cannot leave the axis, so these scenes run the full 6-DOF
model (`run_scene` switches automatically and says why). `fig12a`: `fig10a` with the top panel
kicked (`ṗ3 = 0.1`, `ω2 = 0.3`); `fig12b`: a larger kick (`ω2 = 0.4`); `fig12c`: no kick, but two
vertical trusses on one side of every module at 50 % stiffness and damping.
"""),
    code(HEADER),
    code("""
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
"""),
    md("""
## Off-axis coordinates

Lateral displacement `(p1, p2)` and the tilts `β`, `α` of every panel. A kick excites the
lightly damped off-axis modes; the damaged side tilts the tube towards the weak trusses.
"""),
    code("""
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
grid[0, 0].set_ylabel(r"lateral offset $\\sqrt{p_1^2 + p_2^2}$")
grid[1, 0].set_ylabel(r"tilts $\\beta$ (solid), $\\alpha$ (dashed) (deg)")
grid[0, 0].legend(fontsize="small")
show(fig, dpi=70)
"""),
    md("## Heights and twists, and the damaged tube in 3D"),
    code("""
for name, r in runs.items():
    show(plotting.plot_time_series(r.solution, title=name), dpi=60)
r = runs["fig12c"]
times = np.linspace(0.0, float(r.solution.t_final), 4)
show(plotting.plot_snapshots(r.solution, r.scene.chain, times, title="fig12c: damaged side",
                             elev=10.0), dpi=70)
"""),
]

# --------------------------------------------------------------------------------------------
NB06 = [
    md("""
# 06 · Linear modes

MODEL.md scene 7. Linearised about a stable state, the stiffness matrix is the Hessian of the
strain energy in the free panels' coordinates `(p1, p2, p3, γ, β, α)` and the mass matrix is the
panels' translational and rotational inertia; natural frequencies solve `K x = ω² M x`. Mode
shapes separate into axial modes (`p3`, `γ`) and off-axis modes (`p1`, `p2`, `β`, `α`).
"""),
    code(HEADER),
    code("""
import equinox as eqx

from kresling_jax import modes, statics

mod = kj.module(delta0=math.radians(55.0))
vals = np.radians(np.linspace(20.0, 80.0, 13 if QUICK else 121))  # contains 55°
st = statics.stability_sweep("delta0", vals, mod)
ms = modes.modal_sweep("delta0", vals, mod, st)
k55 = int(np.argmin(np.abs(vals - math.radians(55.0))))
print(f"δ0 = 55°: branch A (p3 = {float(st.extended_height[k55]):.4f}): axial ω = "
      f"{float(ms.axial_A[k55]):.4f}, off-axis ω = {float(ms.off_axis_A[k55]):.4f}")
print(f"          branch B (p3 = {float(st.other_height[k55]):.4f}): axial ω = "
      f"{float(ms.axial_B[k55]):.4f}, off-axis ω = {float(ms.off_axis_B[k55]):.4f}")
"""),
    md("""
## Frequencies over `δ0` on both stable branches

`modes.modal_sweep` computes the lowest axial and off-axis frequency of each design on branch A
(the stress-free state) and branch B (the second stable state, where it exists), one vmapped
computation. NaN where a branch is missing or the lowest mode of its kind is unstable.
"""),
    code("""
show(plotting.plot_modal(ms, "delta0", states=st))
"""),
    md("""
## Mode shapes in 3D

A chain of four modules at its deployed state: the four lowest modes, each drawn at a finite
amplitude (trusses coloured by the strain of the displaced shape), and the full spectrum.
"""),
    code("""
ch4 = kj.chain(mod, num_modules=4)
h4, tw4 = kj.stress_free_pose(ch4)
q0 = np.asarray(modes.axisymmetric_coords(h4[1:], tw4[1:]))
m4 = eqx.filter_jit(modes.chain_modes)(ch4, q0)  # compiled once: faster than op by op
kinds = np.where(np.asarray(m4.is_axial), "axial", "off-axis")
print("ω =", ", ".join(f"{w:.3f} ({k})" for w, k in zip(np.asarray(m4.frequencies), kinds)))
fig = Figure(figsize=(12, 4.2), layout="constrained")
axes = []
for k in range(4):
    shape = np.asarray(m4.shapes[:, k]).reshape(4, 6)
    amp = 0.35 / np.max(np.abs(shape))
    ax = fig.add_subplot(1, 4, k + 1, projection="3d")
    ax.view_init(elev=12.0, azim=-60.0)
    art = plotting.draw_chain(ax, ch4, q0 + amp * shape, strain_limit=0.05, zmax=4.4)
    ax.set_title(f"mode {k + 1}: ω = {float(m4.frequencies[k]):.3f} ({kinds[k]})")
    ax.set_xticklabels([])
    ax.set_yticklabels([])
    axes.append(ax)
fig.colorbar(art.mappable, ax=axes, shrink=0.6, label=r"truss strain $\\Delta L/L_0$")
show(fig, dpi=70)
"""),
]

# --------------------------------------------------------------------------------------------
NB07 = [
    md("""
# 07 · Design optimisation

The worked design problems of issue 5. The design quantities of `kresling_jax.design`
(compaction ratio, energy barriers, stable heights, stored energy, frequencies, deployed height
after a release) are differentiable functions of the design `(δ0, R0)`; `kresling_jax.optimize`
minimises an objective under inequality constraints and box bounds from several starts (an
augmented Lagrangian around BFGS) and reports per start whether it converged;
`kresling_jax.problems` states the worked problems. The same problems run from the command
line: `kresling optimize examples/max_compaction.toml --json`.
"""),
    code(HEADER),
    code("""
from kresling_jax import design, problems, statics

mod = kj.module(delta0=math.radians(58.0), R0=0.9)
print("design quantities:", ", ".join(design.quantity_names()))
g = design.value_and_grad("compaction_ratio", mod)
print(f"compaction ratio at δ0 = 58°, R0 = 0.9: η = {float(g.value):.6f}; "
      f"dη/dδ0 = {float(g.grad[0]):.6f} per rad, dη/dR0 = {float(g.grad[1]):.6f}")
"""),
    md("""
A central finite difference of the same quantity, as a check of the implicit differentiation
through the stable-state search:
"""),
    code("""
eps = 1e-6
fd = []
for p in ("delta0", "R0"):
    hi = design.with_params(mod, (p,), np.array([float(getattr(mod, p)) + eps]))
    lo = design.with_params(mod, (p,), np.array([float(getattr(mod, p)) - eps]))
    # Same quantity, same structure: the compiled program of the cell above is reused.
    fd.append((float(design.value_and_grad("compaction_ratio", hi).value)
               - float(design.value_and_grad("compaction_ratio", lo).value)) / (2 * eps))
print("finite differences:", np.round(fd, 6), " autodiff:", np.round(np.asarray(g.grad), 6))
"""),
    md("""
## Problem 1: maximum compaction

Smallest compaction ratio `η = h_c/h_d` of a bistable module whose deployment barrier
(compressed → extended) is at most `B_max`, whose compressed state is at least `h_min` tall, with
`δ0` and `R0` in boxes. Three starts; each should reach the same optimum.
"""),
    code("""
t0 = time.perf_counter()
res = problems.max_compaction()
print(f"{res.message} ({time.perf_counter() - t0:.1f} s incl. compilation)")
for k, (x, f, ok) in enumerate(zip(np.asarray(res.x), np.asarray(res.objective),
                                   np.asarray(res.converged))):
    print(f"start {k}: δ0 = {np.degrees(x[0]):8.4f}°, R0 = {x[1]:.4f}, η = {f:.6f}, "
          f"converged {bool(ok)}")
fig = Figure(figsize=(6, 3.5), layout="constrained")
ax = fig.subplots()
for k in range(res.x.shape[0]):
    ax.plot(np.asarray(res.history_objective[:, k]), "o-", label=f"start {k}")
ax.set_xlabel("outer iteration")
ax.set_ylabel(r"objective $\\eta$")
ax.legend()
ax.grid(alpha=0.3)
show(fig)
"""),
    md("""
An independent check: the compaction ratio and the deployment barrier over `δ0` at the optimal
`R0`, from a plain `stability_sweep`; the optimum should sit where the barrier constraint becomes
active. (`η = 0` on the left is region II's flat state, which the `h_min` constraint excludes.)
"""),
    code("""
best = np.asarray(res.x[max(res.best, 0)])
vals = np.radians(np.linspace(45.0, 66.0, 22 if QUICK else 211))
st = statics.stability_sweep("delta0", vals, kj.module(R0=float(best[1])))
fig = Figure(figsize=(7, 3.5), layout="constrained")
ax1, ax2 = fig.subplots(1, 2)
ok = np.asarray(st.has_other)
ax1.plot(np.degrees(vals)[ok], np.asarray(st.compaction_ratio)[ok], "k.-")
ax1.axvline(np.degrees(best[0]), color="C3", ls="--", label="optimum")
ax1.set_xlabel(r"$\\delta_0$ (deg)")
ax1.set_ylabel(r"$\\eta$")
ax1.legend()
ax2.semilogy(np.degrees(vals)[ok], np.asarray(st.barrier_deploy)[ok], "k.-")
ax2.axhline(2e-4, color="C0", label="$B_{max}$")
ax2.axvline(np.degrees(best[0]), color="C3", ls="--")
ax2.set_xlabel(r"$\\delta_0$ (deg)")
ax2.set_ylabel("deployment barrier")
ax2.legend()
show(fig)
"""),
    md("""
## Problems 2 and 3 (outside QUICK)

Problem 2: maximise the lowest off-axis frequency of the deployed state subject to
`f_axial / f_off_axis ≤ 0.3` (soft to deploy, stiff off-axis). Problem 3: the smallest initial
compression from which a chain of four modules has deployed fully by a time `t1`, by bisection on
simulations, over a few designs (the answer depends on `t1`). Read it with the basin maps of
notebook 04 at hand: the bisection assumes that the deploying compressions form one interval,
but for bistable designs the basins interleave in stripes, and the bisection then returns one
of their edges. These problems compile their own programs (a minute or two on a laptop CPU),
so QUICK mode skips them.
"""),
    code("""
if not QUICK:
    t0 = time.perf_counter()
    res2 = problems.frequency_ratio()
    print(f"{res2.message} ({time.perf_counter() - t0:.1f} s)")
    for k, (x, f) in enumerate(zip(np.asarray(res2.x), np.asarray(res2.objective))):
        print(f"start {k}: δ0 = {np.degrees(x[0]):8.4f}°, R0 = {x[1]:.4f}, f_off = {-f:.5f}")
    t0 = time.perf_counter()
    d = np.radians(np.array([52.0, 55.0, 58.0, 61.0]))
    # "Deployed" means every module within problems.DEPLOY_TOL of height 1 at t1: with a short
    # t1 only chains that start almost deployed qualify, so give the snap-through time.
    thr = problems.deploy_threshold(d, 0.917, t1=150.0)
    print(f"deployment thresholds by t1 = 150 ({time.perf_counter() - t0:.1f} s):")
    for dd, th, w, okb in zip(np.degrees(d), np.asarray(thr.threshold), np.asarray(thr.width),
                              np.asarray(thr.bracketed)):
        print(f"  δ0 = {dd:.1f}°: deploys from p3(0) >= {th:.4f} (± {w / 2:.4f}); "
              f"bracketed {bool(okb)}")
else:
    print("QUICK: skipped")
"""),
]

# --------------------------------------------------------------------------------------------
NB08 = [
    md("""
# 08 · Speed versus accuracy

How to choose the solver, the tolerance, the precision and the model. The tables written by
`benchmarks/` (in `benchmarks/results/`, if they were run on this machine or committed) are shown
first; then a small live comparison on the machine running this notebook.

Rules of thumb (MODEL.md, "Pitfalls"): the damped system is mildly stiff, its fastest mode caps
an explicit solver's step near 0.2 whatever the tolerance, so at loose tolerances every explicit
solver costs about the same number of steps; tighten the tolerance only as far as the answer
needs. Use the axial model for axisymmetric scenes (it is exact there and much cheaper), float64
for tolerances below about `1e-6`, and the implicit `kvaerno5` only for stiff designs (large
`r_k`).
"""),
    code(HEADER),
    code("""
from pathlib import Path

root = Path.cwd().parent if Path.cwd().name == "notebooks" else Path.cwd()
results = root / "benchmarks" / "results"
tables = sorted(results.glob("*.md")) if results.is_dir() else []
for path in tables:
    print(f"===== {path.name} =====")
    print(path.read_text()[:3000])
if not tables:
    print("no benchmark tables found; run the scripts in benchmarks/ to make them")
"""),
    md("""
## Live: work versus precision on one module

`single55` (one module, `δ0 = 55°`, 22.5 %) released for a fixed time; the error is that of the
final state against a tight-tolerance reference. Each solver is compiled once (the tolerances are
traced arrays, so changing them does not recompile); timings exclude compilation.
"""),
    code("""
from kresling_jax.scenes import get_scene, initial_state

sc = get_scene("single55")
ch = sc.chain
T = 20.0 if QUICK else 100.0
y0 = initial_state(sc, "axial")
solvers = ("tsit5", "bosh3") if QUICK else ("tsit5", "dopri5", "dopri8", "bosh3", "kvaerno5")
rtols = (1e-4, 1e-6, 1e-8) if QUICK else (1e-4, 1e-6, 1e-8, 1e-10)
ref_solver = "tsit5" if QUICK else "dopri8"
ref = kj.simulate(ch, y0, T, model="axial", solver=ref_solver, rtol=1e-12, atol=1e-14,
                  max_steps=200_000)
rows = []
for solver in solvers:
    for rtol in rtols:
        def run():
            return kj.simulate(ch, y0, T, model="axial", solver=solver, rtol=rtol,
                               atol=rtol * 1e-2, max_steps=200_000)
        sol = jax.block_until_ready(run())  # compile (once per solver)
        walls = []
        for _ in range(3):
            t0 = time.perf_counter()
            jax.block_until_ready(run())
            walls.append(time.perf_counter() - t0)
        wall = min(walls)
        err = float(np.max(np.abs(np.asarray(sol.y_final) - np.asarray(ref.y_final))))
        rows.append((solver, rtol, int(sol.num_steps), err, wall))
print(f"{'solver':9s} {'rtol':>7s} {'steps':>7s} {'error':>10s} {'wall (ms)':>10s}")
for solver, rtol, steps, err, wall in rows:
    print(f"{solver:9s} {rtol:7.0e} {steps:7d} {err:10.2e} {wall * 1e3:10.1f}")
fig = Figure(figsize=(6, 4), layout="constrained")
ax = fig.subplots()
for solver in solvers:
    sel = [r for r in rows if r[0] == solver]
    ax.loglog([r[4] for r in sel], [max(r[3], 1e-16) for r in sel], "o-", label=solver)
ax.set_xlabel("wall time (s, compiled)")
ax.set_ylabel("error of the final state")
ax.legend()
ax.grid(alpha=0.3, which="both")
show(fig)
"""),
    md("""
## Precision: float32 versus float64

The dtype of the initial state sets the precision. float32 cannot deliver tolerances much below
`1e-6`.
"""),
    code("""
for dtype in (np.float32, np.float64):
    sol = kj.simulate(ch, y0.astype(dtype), T, model="axial", rtol=1e-6, atol=1e-8)
    err = float(np.max(np.abs(np.asarray(sol.y_final, float) - np.asarray(ref.y_final))))
    print(f"{np.dtype(dtype).name}: ok {bool(sol.ok)}, steps {int(sol.num_steps)}, "
          f"error {err:.2e}")
"""),
    md("""
## Model: axial versus full

For an axisymmetric scene both models give the same trajectory; the full model integrates 13
numbers per panel instead of 4 and evaluates the forces of every truss.
"""),
    code("""
from kresling_jax.dynamics import axial_to_full

sc4 = get_scene("single55" if QUICK else "fig10a")
ch4, y4 = sc4.chain, initial_state(sc4, "axial")
T4 = 10.0 if QUICK else 60.0
out = {}
for model, y in (("axial", y4), ("full", axial_to_full(y4))):
    def run():
        return kj.simulate(ch4, y, T4, model=model, rtol=1e-6, atol=1e-8)
    jax.block_until_ready(run())
    t0 = time.perf_counter()
    out[model] = jax.block_until_ready(run())
    print(f"{model:5s}: {int(out[model].num_steps)} steps, "
          f"{(time.perf_counter() - t0) * 1e3:.1f} ms, final heights "
          f"{np.round(np.asarray(out[model].final_module_heights), 6)}")
diff = np.max(np.abs(np.asarray(out["axial"].final_module_heights)
                     - np.asarray(out["full"].final_module_heights)))
print(f"largest difference of the final heights between the models: {diff:.1e}")
"""),
]

NOTEBOOKS = {
    "01_geometry_and_energy": NB01,
    "02_stability_regions": NB02,
    "03_deployment_dynamics": NB03,
    "04_basins": NB04,
    "05_off_axis": NB05,
    "06_modes": NB06,
    "07_design_optimisation": NB07,
    "08_speed_vs_accuracy": NB08,
}


def build(names=None) -> list[Path]:
    """Write the notebooks (all, or those named) with empty outputs; return their paths."""
    written = []
    for name, cells in NOTEBOOKS.items():
        if names and name not in names:
            continue
        nb = new_notebook(cells=cells)
        for k, cell in enumerate(nb.cells):
            cell.id = f"cell-{k:02d}"  # deterministic ids: a rebuild changes only what changed
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                     "language": "python"}
        nb.metadata["language_info"] = {"name": "python"}
        path = HERE / f"{name}.ipynb"
        nbformat.validate(nb)
        nbformat.write(nb, path)
        written.append(path)
    return written


if __name__ == "__main__":
    for p in build(sys.argv[1:]):
        print("wrote", p.relative_to(HERE.parent))
