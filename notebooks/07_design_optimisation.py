# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 07 · Design optimisation
#
# The worked design problems of `kresling_jax.problems`. The design quantities of
# `kresling_jax.design` (compaction ratio, energy barriers, stable heights, stored energy,
# frequencies, deployed height after a release) are differentiable functions of the design
# `(δ0, R0)`; `kresling_jax.optimize` minimises an objective under inequality constraints and box
# bounds from several starts (an augmented Lagrangian around BFGS) and reports per start whether it
# converged; `kresling_jax.problems` states the worked problems. The same problems run from the
# command line: `kresling optimize examples/max_compaction.toml --json`.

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
from kresling_jax import design, problems, statics

mod = kj.module(delta0=math.radians(58.0), R0=0.9)
print("design quantities:", ", ".join(design.quantity_names()))
g = design.value_and_grad("compaction_ratio", mod)
print(f"compaction ratio at δ0 = 58°, R0 = 0.9: η = {float(g.value):.6f}; "
      f"dη/dδ0 = {float(g.grad[0]):.6f} per rad, dη/dR0 = {float(g.grad[1]):.6f}")

# %% [markdown]
# A central finite difference of the same quantity, as a check of the implicit differentiation
# through the stable-state search:

# %%
eps = 1e-6
fd = []
for p in ("delta0", "R0"):
    hi = design.with_params(mod, (p,), np.array([float(getattr(mod, p)) + eps]))
    lo = design.with_params(mod, (p,), np.array([float(getattr(mod, p)) - eps]))
    # Same quantity, same structure: the compiled program of the cell above is reused.
    fd.append((float(design.value_and_grad("compaction_ratio", hi).value)
               - float(design.value_and_grad("compaction_ratio", lo).value)) / (2 * eps))
print("finite differences:", np.round(fd, 6), " autodiff:", np.round(np.asarray(g.grad), 6))

# %% [markdown]
# ## Problem 1: maximum compaction
#
# Smallest compaction ratio `η = h_c/h_d` of a bistable module whose deployment barrier
# (compressed → extended) is at most `B_max`, whose compressed state is at least `h_min` tall, with
# `δ0` and `R0` in boxes. Three starts; each should reach the same optimum.

# %%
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
ax.set_ylabel(r"objective $\eta$")
ax.legend()
ax.grid(alpha=0.3)
show(fig)

# %% [markdown]
# An independent check: the compaction ratio and the deployment barrier over `δ0` at the optimal
# `R0`, from a plain `stability_sweep`; the optimum should sit where the barrier constraint becomes
# active. (`η = 0` on the left is region II's flat state, which the `h_min` constraint excludes.)

# %%
best = np.asarray(res.x[max(res.best, 0)])
vals = np.radians(np.linspace(45.0, 66.0, 22 if QUICK else 211))
st = statics.stability_sweep("delta0", vals, kj.module(R0=float(best[1])))
fig = Figure(figsize=(7, 3.5), layout="constrained")
ax1, ax2 = fig.subplots(1, 2)
ok = np.asarray(st.has_other)
ax1.plot(np.degrees(vals)[ok], np.asarray(st.compaction_ratio)[ok], "k.-")
ax1.axvline(np.degrees(best[0]), color="C3", ls="--", label="optimum")
ax1.set_xlabel(r"$\delta_0$ (deg)")
ax1.set_ylabel(r"$\eta$")
ax1.legend()
ax2.semilogy(np.degrees(vals)[ok], np.asarray(st.barrier_deploy)[ok], "k.-")
ax2.axhline(2e-4, color="C0", label="$B_{max}$")
ax2.axvline(np.degrees(best[0]), color="C3", ls="--")
ax2.set_xlabel(r"$\delta_0$ (deg)")
ax2.set_ylabel("deployment barrier")
ax2.legend()
show(fig)

# %% [markdown]
# ## Problems 2 and 3 (outside QUICK)
#
# Problem 2: maximise the lowest off-axis frequency of the deployed state subject to
# `f_axial / f_off_axis ≤ 0.3` (soft to deploy, stiff off-axis). Problem 3: the smallest initial
# compression from which a chain of four modules has deployed fully by a time `t1`, by bisection on
# simulations, over a few designs (the answer depends on `t1`). Read it with the basin maps of
# notebook 04 at hand: the bisection assumes that the deploying compressions form one interval,
# but for bistable designs the basins interleave in stripes, and the bisection then returns one
# of their edges. These problems compile their own programs (a minute or two on a laptop CPU),
# so QUICK mode skips them.

# %%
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
