"""Classical baseline: `scipy.integrate.solve_ivp` (RK45, DOP853) on an independent NumPy
right-hand side (`numpy_reference.py`) against `kresling_jax.simulate`, same scenes, same run.

For fig10a and fig12a (``--scenes`` adds others, e.g. single55; full 6-DOF model on both sides;
for the axisymmetric scenes the JAX axial model, which `run_scene` picks, is shown too):

1. **Agreement.** The NumPy right-hand side against `full_vector_field` at the initial state, and
   the tightest scipy DOP853 trajectory against the JAX Dopri8 rtol 1e-12 reference (both
   float64): independent code, same physics.
2. **Throughput and accuracy.** Wall time and error (max-abs deviation of panel centres and module
   twists from the JAX reference over 151 saved times) of scipy RK45 / DOP853 and of JAX Tsit5 /
   Dopri5 / Dopri8 over rtol (atol = rtol/100). JAX times are after compilation, median of
   repeats; scipy times median of up to 3 runs. Ratios at matched tolerance (JAX Dopri5 is the
   same Dormand-Prince 5(4) pair as scipy's RK45) and at matched error (the fastest JAX float64
   setting whose error is no larger than scipy's).
3. **A small basin-style batch.** 8 initial compressions of one module (full model): a Python
   loop of scipy RK45 against one `jax.vmap(simulate)` call; the final-state classifications
   compared.

Issue target: fig10a at rtol 1e-8, JAX ≥ 50× faster than scipy RK45 at the same error.

    python benchmarks/classical_baseline.py [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import time

import _common as C  # sets jax_enable_x64 before jax is used (sorted first)
import jax
import jax.numpy as jnp
import numpy as np
import numpy_reference as NR
from scipy.integrate import solve_ivp
from work_precision import barrier_height, run_core

import kresling_jax as kj
from kresling_jax import dynamics, scenes

TARGET_SCENE, TARGET_RTOL, TARGET_SPEEDUP = "fig10a", 1e-8, 50.0


def np_observables(ys, N):
    """Panel centres and module twists ``(T, 4N)`` from full states ``(T, N, 13)`` (NumPy)."""
    p = ys[..., 0:3]
    R = NR.quat_matrix(ys[..., 3:7])
    Rl = np.concatenate([np.broadcast_to(np.eye(3), R.shape[:-3] + (1, 3, 3)), R[..., :-1, :, :]],
                        axis=-3)
    rel = np.einsum("...ba,...bc->...ac", Rl, R)
    tw = np.arctan2(rel[..., 1, 0] - rel[..., 0, 1], rel[..., 0, 0] + rel[..., 1, 1])
    return np.concatenate([p.reshape(p.shape[0], -1), tw], axis=1)


def scipy_run(par, y0, t1, ts, method, rtol, atol):
    N = y0.shape[0]
    f = NR.flat_rhs(par, N)
    t = time.perf_counter()
    res = solve_ivp(f, (0.0, t1), np.asarray(y0, float).ravel(), method=method, t_eval=ts,
                    rtol=rtol, atol=atol)
    dt = time.perf_counter() - t
    ys = res.y.T.reshape(len(ts), N, 13) if res.success else None
    return dt, ys, res


def time_scipy(par, y0, t1, ts, method, rtol, atol, budget=3.0):
    dt, ys, res = scipy_run(par, y0, t1, ts, method, rtol, atol)
    times = [dt]
    while len(times) < 3 and sum(times) < budget:
        times.append(scipy_run(par, y0, t1, ts, method, rtol, atol)[0])
    return statistics.median(times), ys, res


def jax_point(ch, y0, t1, ts, model, solver, rtol):
    def fn():
        return C.block(run_core(ch, y0, t1, ts, model, solver, rtol, rtol * 1e-2, 200_000))

    first, med, _, _, sol = C.time_call(fn, min_repeats=3, min_total=0.3)
    return first, med, sol


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--scenes", default=None, help="comma-separated scenes (default fig10a,fig12a)")
    ap.add_argument("--t1", type=float, default=None, help="duration (default 150; quick 50)")
    ap.add_argument("--cells", type=int, default=None, help="cells of the basin-style batch")
    args = ap.parse_args()
    if args.quick:
        scene_names, t1 = ["fig10a"], 50.0
        sp_rtols = {"RK45": [1e-6, 1e-8], "DOP853": [1e-8]}
        jx_rtols = [1e-5, 1e-6, 1e-7, 1e-8, 1e-9]
        jx_solvers = ["tsit5", "dopri5"]
        ncells = 4
    else:
        scene_names, t1 = ["fig10a", "fig12a"], 150.0
        sp_rtols = {"RK45": [1e-6, 1e-8], "DOP853": [1e-8]}
        jx_rtols = [1e-6, 1e-7, 1e-8, 1e-9]
        jx_solvers = ["tsit5", "dopri5", "dopri8"]
        ncells = 8
    if args.scenes:
        scene_names = args.scenes.split(",")
    t1 = args.t1 or t1
    ncells = args.cells or ncells
    ts = np.linspace(0.0, t1, 151)
    print(C.device_line(), flush=True)
    t_start = time.perf_counter()

    md = [f"# Classical baseline: scipy solve_ivp on a NumPy right-hand side (t1 = {t1:g})\n",
          "Same machine, same run (shared 2-core CPU, noisy). Error = max-abs deviation of panel "
          "centres and module twists from the JAX Dopri8 rtol 1e-12 float64 reference, over 151 "
          "saved times; atol = rtol/100.\n"]
    data = dict(t1=t1, quick=args.quick, scenes={})
    agree_rows, rows, ratio_rows = [], [], []
    target = None
    for name in scene_names:
        sc = scenes.get_scene(name)
        ch, N = sc.chain, sc.chain.num_modules
        par = NR.params_from_chain(ch)
        y0 = np.asarray(scenes.initial_state(sc, "full"))
        rhs_diff = float(np.max(np.abs(NR.vector_field(par, y0) - np.asarray(
            dynamics.full_vector_field(0.0, jnp.asarray(y0), ch)))))
        f = NR.flat_rhs(par, N)
        yf = y0.ravel()
        k = 200
        t = time.perf_counter()
        for _ in range(k):
            f(0.0, yf)
        rhs_us = (time.perf_counter() - t) / k * 1e6

        ref = run_core(ch, jnp.asarray(y0), t1, ts, "full", "dopri8", 1e-12, 1e-14, 1_000_000)
        ref_obs = np_observables(np.asarray(ref.ys), N)
        print(f"{name}: NumPy vs JAX RHS {rhs_diff:.1e}; NumPy RHS {rhs_us:.0f} µs", flush=True)

        pts = []  # (engine, model, solver, rtol, seconds, err, nfev/steps, compile)
        for method, rtols in sp_rtols.items():
            for rtol in rtols:
                sec, ys, res = time_scipy(par, y0, t1, ts, method, rtol, rtol * 1e-2)
                err = float(np.max(np.abs(np_observables(ys, N) - ref_obs))) if ys is not None \
                    else float("nan")
                pts.append(dict(engine="scipy", model="full", solver=method, rtol=rtol,
                                seconds=sec, err=err, nfev=int(res.nfev), compile_s=None))
                print(f"  scipy {method} rtol={rtol:.0e}: {sec:.2f} s, nfev={res.nfev}, "
                      f"err={err:.2e}", flush=True)
        tight = min((p for p in pts if p["solver"] == "DOP853"), key=lambda p: p["rtol"])
        agree_rows.append([name, rhs_diff, f"{tight['err']:.2g} (rtol {tight['rtol']:.0e})",
                           rhs_us, tight["nfev"], tight["seconds"]])
        traj_diff = tight["err"]
        models = ["full"] + (["axial"] if name != "fig12a" else [])
        for model in models:
            y0m = scenes.initial_state(sc, model)
            for solver in jx_solvers:
                for rtol in jx_rtols:
                    first, med, sol = jax_point(ch, y0m, t1, ts, model, solver, rtol)
                    ys = np.asarray(sol.ys if model == "full" else
                                    jax.vmap(dynamics.axial_to_full)(sol.ys))
                    err = float(np.max(np.abs(np_observables(ys, N) - ref_obs))) \
                        if bool(sol.ok) else float("nan")
                    pts.append(dict(engine="jax", model=model, solver=solver, rtol=rtol,
                                    seconds=med, err=err,
                                    nfev=C.fevals(solver, int(sol.num_steps)),
                                    compile_s=max(first - med, 0.0)))
            print(f"  jax {model}: done", flush=True)
        for p in pts:
            rows.append([name, p["engine"], p["model"], p["solver"], f"{p['rtol']:.0e}",
                         p["seconds"] * 1e3, p["nfev"], p["err"]])

        # Ratios against each scipy point.
        for s in [p for p in pts if p["engine"] == "scipy"]:
            for model in models:
                jx = [p for p in pts if p["engine"] == "jax" and p["model"] == model]
                same_tol = [p for p in jx if p["solver"] == "dopri5" and p["rtol"] == s["rtol"]]
                tsit_tol = [p for p in jx if p["solver"] == "tsit5" and p["rtol"] == s["rtol"]]
                better = [p for p in jx if p["err"] <= s["err"]]
                best = min(better, key=lambda p: p["seconds"]) if better else None
                r_same = s["seconds"] / same_tol[0]["seconds"] if same_tol else None
                r_tsit = s["seconds"] / tsit_tol[0]["seconds"] if tsit_tol else None
                r_err = s["seconds"] / best["seconds"] if best else None
                ratio_rows.append([
                    name, f"{s['solver']} {s['rtol']:.0e}", s["seconds"] * 1e3, s["err"], model,
                    r_same, None if not same_tol else same_tol[0]["err"], r_tsit,
                    "none" if best is None else
                    f"{best['solver']} {best['rtol']:.0e} ({best['seconds'] * 1e3:.3g} ms, "
                    f"err {best['err']:.2g})", r_err])
                if (name == TARGET_SCENE and s["solver"] == "RK45" and s["rtol"] == TARGET_RTOL):
                    target = target or {}
                    target[model] = dict(scipy_s=s["seconds"], scipy_err=s["err"],
                                         jax_same_tol_tsit5=r_tsit, jax_same_tol_dopri5=r_same,
                                         jax_same_error=r_err,
                                         jax_best=None if best is None else
                                         {k: best[k] for k in ("solver", "rtol", "seconds",
                                                               "err")})
        data["scenes"][name] = dict(points=pts, rhs_diff=rhs_diff, dop853_vs_ref=traj_diff,
                                    numpy_rhs_us=rhs_us)

    md.append("## Agreement of the independent NumPy physics with kresling_jax\n")
    md.append(C.md_table(["scene", "max |f_np − f_jax| at y0", "scipy DOP853 vs JAX ref (traj)",
                          "NumPy RHS µs/eval", "DOP853 nfev", "DOP853 s"], agree_rows))
    md.append("\n## Speed-ups of JAX over scipy (scipy seconds / JAX seconds)\n")
    md.append("`×dopri5 same rtol`: same Dormand-Prince 5(4) pair as RK45 at the same tolerance; "
              "`×tsit5 same rtol`: the package default solver; `×same error`: the fastest JAX "
              "float64 run (Tsit5/Dopri5/Dopri8 over rtol) at least as accurate as the scipy "
              "run.\n")
    md.append(C.md_table(["scene", "scipy run", "scipy ms", "scipy err", "JAX model",
                          "×dopri5 same rtol", "dopri5 err", "×tsit5 same rtol",
                          "fastest JAX at ≤ same error", "×same error"], ratio_rows))
    if target:
        md.append(f"\n## Target: {TARGET_SCENE}, rtol {TARGET_RTOL:.0e}, ≥ {TARGET_SPEEDUP:g}× "
                  "faster than scipy RK45 at the same error\n")
        for model, tg in target.items():
            r = tg["jax_same_error"]
            ok = r is not None and r >= TARGET_SPEEDUP
            md.append(f"- JAX {model} model: {fmt_x(r)} at the same error "
                      f"({fmt_x(tg['jax_same_tol_tsit5'])} Tsit5 and "
                      f"{fmt_x(tg['jax_same_tol_dopri5'])} Dopri5 at the same rtol; scipy RK45 "
                      f"{tg['scipy_s']:.2f} s, err {tg['scipy_err']:.2g}): "
                      f"**{'met' if ok else 'not met'}**.")
        data["target"] = target

    # Small basin-style batch.
    md.append("\n## A small basin-style batch (one module, full model)\n")
    bb = basin_batch(ncells, t1=60.0)
    md.append(C.md_table(["engine", "cells", "seconds", "cells/s", "agree with reference"],
                         bb["rows"]))
    md.append(f"\nCompressions {bb['compressions'][0]:.2f} … {bb['compressions'][-1]:.2f}, "
              f"t1 = 60, rtol 1e-6; reference Dopri8 rtol 1e-12 (JAX). JAX compile "
              f"{bb['compile_s']:.1f} s (not included).")
    data["basin_batch"] = bb
    md.append("\n## All points\n")
    md.append(C.md_table(["scene", "engine", "model", "solver", "rtol", "ms", "nfev", "err"],
                         rows))
    md.append(f"\nTotal benchmark time {time.perf_counter() - t_start:.0f} s.")
    fig = plot(data)
    C.write_results("classical_baseline", "\n".join(md), data, fig)


def fmt_x(r):
    return "–" if r is None else f"{r:.1f}×"


def basin_batch(ncells, t1):
    sc = scenes.get_scene("single55")
    ch = sc.chain
    hb = barrier_height(float(ch.delta0[0]))
    comps = np.linspace(0.15, 0.75, ncells)
    y0s = []
    for c in comps:
        s = scenes.scene(ch, float(c), t1=t1)
        y0s.append(np.asarray(scenes.initial_state(s, "full")))
    y0s = np.stack(y0s)
    par = NR.params_from_chain(ch)
    ts = np.array([0.0, t1])

    def jx(rtol, atol, solver="tsit5"):
        f = jax.vmap(lambda y: kj.simulate(ch, y, t1, model="full", solver=solver, rtol=rtol,
                                           atol=atol, max_steps=200_000).final_module_heights)
        return lambda: C.block(f(jnp.asarray(y0s)))

    ref = np.asarray(jx(1e-12, 1e-14, "dopri8")())[:, 0] > hb
    first, med, _, _, out = C.time_call(jx(1e-6, 1e-8), min_repeats=3, min_total=0.3)
    jx_class = np.asarray(out)[:, 0] > hb
    t = time.perf_counter()
    sp_class = []
    for y0 in y0s:
        _, ys, _ = scipy_run(par, y0, t1, ts, "RK45", 1e-6, 1e-8)
        sp_class.append(NR.module_heights(ys[-1], 1)[0] > hb)
    sp_s = time.perf_counter() - t
    sp_class = np.array(sp_class)
    rows = [["jax vmap(simulate) tsit5", ncells, med, ncells / med,
             f"{int(np.sum(jx_class == ref))}/{ncells}"],
            ["scipy RK45 loop", ncells, sp_s, ncells / sp_s,
             f"{int(np.sum(sp_class == ref))}/{ncells}"]]
    return dict(rows=rows, compressions=comps.tolist(), compile_s=max(first - med, 0.0),
                reference_extended=ref.tolist(), speedup=sp_s / med)


def plot(data):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(data["scenes"])
    fig, axes = plt.subplots(1, len(names), figsize=(4.5 * len(names), 4), squeeze=False)
    for ax, name in zip(axes[0], names):
        pts = data["scenes"][name]["points"]
        groups = {}
        for p in pts:
            groups.setdefault((p["engine"], p["model"], p["solver"]), []).append(p)
        for (eng, model, solver), g in groups.items():
            g = [p for p in g if np.isfinite(p["err"])]
            ax.plot([p["seconds"] for p in g], [max(p["err"], 1e-16) for p in g],
                    "s--" if eng == "scipy" else "o-", ms=4,
                    label=f"{eng} {solver}" + (f" ({model})" if eng == "jax" else ""))
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time per trajectory [s]")
        ax.set_ylabel("trajectory error")
        ax.set_title(name)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("kresling_jax vs scipy solve_ivp on a NumPy right-hand side", fontsize=10)
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
