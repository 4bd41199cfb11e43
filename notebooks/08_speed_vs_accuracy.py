# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 08 · Speed versus accuracy
#
# How to choose the solver, the tolerance, the precision and the model. The tables written by
# `benchmarks/` (in `benchmarks/results/`, if they were run on this machine or committed) are
# shown first; then a small live comparison on the machine running this notebook.
#
# Rules of thumb (`docs/model.md`, "Pitfalls"): the damped system is mildly stiff, its fastest
# mode caps an explicit solver's step near 0.2 whatever the tolerance, so at loose tolerances
# every explicit solver costs about the same number of steps; tighten the tolerance only as far as
# the answer needs. Use the axial model for axisymmetric scenes (it is exact there and much
# cheaper), float64 for tolerances below about `1e-6`, and the implicit `kvaerno5` only for stiff
# designs (large `r_k`).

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

root = Path.cwd().parent if Path.cwd().name == "notebooks" else Path.cwd()
results = root / "benchmarks" / "results"
tables = sorted(results.glob("*.md")) if results.is_dir() else []
for path in tables:
    print(f"===== {path.name} =====")
    print(path.read_text()[:3000])
if not tables:
    print("no benchmark tables found; run the scripts in benchmarks/ to make them")

# %% [markdown]
# ## Live: work versus precision on one module
#
# `single55` (one module, `δ0 = 55°`, 22.5 %) released for a fixed time; the error is that of the
# final state against a tight-tolerance reference. Each solver is compiled once (the tolerances are
# traced arrays, so changing them does not recompile); timings exclude compilation.

# %%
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

# %% [markdown]
# ## Precision: float32 versus float64
#
# The dtype of the initial state sets the precision. float32 cannot deliver tolerances much below
# `1e-6`.

# %%
for dtype in (np.float32, np.float64):
    sol = kj.simulate(ch, y0.astype(dtype), T, model="axial", rtol=1e-6, atol=1e-8)
    err = float(np.max(np.abs(np.asarray(sol.y_final, float) - np.asarray(ref.y_final))))
    print(f"{np.dtype(dtype).name}: ok {bool(sol.ok)}, steps {int(sol.num_steps)}, "
          f"error {err:.2e}")

# %% [markdown]
# ## Model: axial versus full
#
# For an axisymmetric scene both models give the same trajectory; the full model integrates 13
# numbers per panel instead of 4 and evaluates the forces of every truss.

# %%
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
