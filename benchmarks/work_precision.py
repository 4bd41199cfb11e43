"""Work-precision: error against a tight reference vs wall time and vs function evaluations.

For the scenes single55 (one module), fig10a (four modules) and fig12a (four modules, off-axis
kick; full model only), every solver (Tsit5, Dopri5, Dopri8, Bosh3, Kvaerno5) over rtol 1e-3 …
1e-10 (atol = rtol/100, the ratio of the defaults), in float64 and float32, and for the axial and
the full model where the scene allows both. The reference of each (scene, model) is Dopri8 at
rtol 1e-12, atol 1e-14 in float64.

Errors are measured on observables both models share: panel centres ``(N, 3)`` and module twists
``(N,)`` (radians), max-abs over modules and components, at ``t1`` ("final") and over 151 saved
times in ``[0, t1]`` ("trajectory"). "Right state" means every module ends on the same side of
the energy barrier (height 0.817 for δ0 = 55°, from `energy_path`) as in the reference.

Timing: wall time of one jitted call after compilation (median of repeats, `block_until_ready`);
compile time of each (scene, model, solver, precision) group separately. The tolerances are passed
as traced arrays to the jitted core `kresling_jax.simulation._simulate` (as `simulate` itself now
does), so one compilation serves every rtol; the script checks that `simulate` gives the same
answer at the defaults. Function evaluations: ``stages × steps + 1`` for
the explicit solvers (checked with a counting callback under ``--check-fevals``), counted with a
callback for Kvaerno5 (its Jacobian, a batched jvp, counts as one evaluation).

float32 runs stop at rtol 1e-7 (its eps is 1.2e-7; tighter tolerances only exhaust max_steps);
a run slower than 5 s skips the tighter tolerances of its group (they would only be slower).

Pareto front: per (scene, model), the settings not dominated in (wall time, trajectory error) by
another setting at least 10 % faster (timing noise margin) with no larger error; the same in
(function evaluations, trajectory error), which is free of timing noise.

    python benchmarks/work_precision.py [--quick] [--check-fevals]
    # or in parallel parts, then merged:
    python benchmarks/work_precision.py --configs fig10a/full --part-out /tmp/a.pkl
    python benchmarks/work_precision.py --merge /tmp/a.pkl /tmp/b.pkl
"""

from __future__ import annotations

import argparse
import math
import pickle
import time

import _common as C  # noqa: I001  (sets jax_enable_x64 before the package is imported)
import jax
import jax.numpy as jnp
import numpy as np

import kresling_jax as kj
import kresling_jax.simulation as S
from kresling_jax import scenes

SOLVERS = ["tsit5", "dopri5", "dopri8", "bosh3", "kvaerno5"]
RTOLS = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10]
CONFIGS = [("single55", "axial"), ("single55", "full"), ("fig10a", "axial"), ("fig10a", "full"),
           ("fig12a", "full")]
DEFAULT = ("tsit5", 1e-8, "f64")
DTYPES = {"f64": jnp.float64, "f32": jnp.float32}
ATOL_RATIO = 1e-2
MAX_STEPS = 100_000
NOISE = 0.10
SLOW_S = 5.0  # a run slower than this skips the tighter tolerances of its group
F32_MIN_RTOL = 1e-7  # float32 eps is 1.2e-7: tighter tolerances only exhaust max_steps


def run_core(ch, y0, t1, ts, model, solver, rtol, atol, max_steps):
    """One jitted simulation with traced tolerances (see the module docstring)."""
    dt = y0.dtype
    return S._simulate(ch, y0, jnp.asarray(t1, dt), jnp.asarray(ts, dt), model=model,
                       solver=solver, rtol=jnp.asarray(rtol, dt), atol=jnp.asarray(atol, dt),
                       max_steps=max_steps, settle_tol=None, dt0=None, adjoint=None, throw=False)


_COUNT = [0]


def _bump():
    _COUNT[0] += 1


def _counted(f):
    def g(t, y, args):
        jax.debug.callback(_bump)
        return f(t, y, args)
    return g


_COUNTED = (_counted(S.full_vector_field), _counted(S.axial_vector_field))


def count_fevals(ch, y0, t1, ts, model, solver, rtol, atol, max_steps):
    """Right-hand-side evaluations of one run, counted with a host callback (slow; not timed)."""
    saved = S.full_vector_field, S.axial_vector_field
    S.full_vector_field, S.axial_vector_field = _COUNTED
    _COUNT[0] = 0
    try:
        # A different static max_steps forces a trace that sees the counting field (once per
        # group; the compiled callback then serves every rtol).
        sol = run_core(ch, y0, t1, ts, model, solver, rtol, atol, max_steps + 1)
        C.block(sol)
        jax.effects_barrier()
    finally:
        S.full_vector_field, S.axial_vector_field = saved
    return _COUNT[0], int(sol.num_steps)


def observables(sol):
    pos = np.asarray(sol.positions, np.float64)
    tw = np.asarray(sol.module_twists, np.float64)
    return np.concatenate([pos.reshape(pos.shape[0], -1), tw], axis=1)


def barrier_height(delta0):
    mod = kj.module(delta0=delta0)
    h = jnp.linspace(0.3, 1.1, 801)
    p = kj.energy_path(mod, h)
    e, hh = np.asarray(p.energy), np.asarray(p.height)
    inside = (hh > 0.55) & (hh < 0.98)
    return float(hh[np.argmax(np.where(inside, e, -np.inf))])


def pareto(points, noise=NOISE):
    """Indices of points (cost, err) not dominated by a point with cost < (1-noise)·cost and
    err <= err."""
    front = []
    for i, (c, e) in enumerate(points):
        if not (math.isfinite(c) and math.isfinite(e)):
            continue
        dominated = any(
            j != i and math.isfinite(c2) and math.isfinite(e2) and c2 < (1 - noise) * c and e2 <= e
            for j, (c2, e2) in enumerate(points))
        if not dominated:
            front.append(i)
    return front


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a ~1-minute subset")
    ap.add_argument("--check-fevals", action="store_true",
                    help="verify the explicit-solver feval formula with a counting callback")
    ap.add_argument("--t1", type=float, default=None)
    ap.add_argument("--configs", default=None,
                    help="comma-separated scene/model subset, e.g. fig10a/full,fig12a/full")
    ap.add_argument("--solvers", default=None, help="comma-separated subset of solvers")
    ap.add_argument("--part-out", default=None,
                    help="save the raw rows to this pickle (after every group) and stop")
    ap.add_argument("--merge", nargs="+", default=None,
                    help="build the report from --part-out pickles instead of running")
    args = ap.parse_args()

    if args.quick:
        configs = [("single55", "axial"), ("fig10a", "axial"), ("fig12a", "full")]
        solvers, rtols, t1 = ["tsit5", "dopri5", "dopri8"], [1e-4, 1e-6, 1e-8], 100.0
        reps = dict(min_repeats=3, min_total=0.1)
    else:
        configs, solvers, rtols, t1 = CONFIGS, SOLVERS, RTOLS, 150.0
        reps = dict(min_repeats=3, min_total=0.3)
    t1 = args.t1 or t1
    if args.configs:
        configs = [tuple(c.split("/")) for c in args.configs.split(",")]
    if args.solvers:
        solvers = args.solvers.split(",")
    print(C.device_line(), flush=True)
    t_start = time.perf_counter()

    rows, groups, refs = [], [], {}
    loop_configs = configs
    if args.merge:
        for f in args.merge:
            with open(f, "rb") as fh:
                d = pickle.load(fh)
            seen = {(r["scene"], r["model"], r["solver"], r["precision"], r["rtol"]) for r in rows}
            rows += [r for r in d["rows"] if (r["scene"], r["model"], r["solver"],
                                              r["precision"], r["rtol"]) not in seen]
            gseen = {(g["scene"], g["model"], g["solver"], g["precision"]) for g in groups}
            groups += [g for g in d["groups"]
                       if (g["scene"], g["model"], g["solver"], g["precision"]) not in gseen]
            for k, v in d["refs"].items():
                refs.setdefault(k, v)
            t1 = d["t1"]
        loop_configs = []
    ts = np.linspace(0.0, t1, 151)

    def save_part():
        if args.part_out:
            with open(args.part_out, "wb") as fh:
                pickle.dump(dict(rows=rows, groups=groups, refs=refs, t1=t1), fh)

    for scene_name, model in loop_configs:
        sc = scenes.get_scene(scene_name)
        hb = barrier_height(float(sc.chain.delta0[0]))
        y0_64 = scenes.initial_state(sc, model)
        t = time.perf_counter()
        ref = run_core(sc.chain, y0_64, t1, ts, model, "dopri8", 1e-12, 1e-14, 1_000_000)
        C.block(ref)
        ref_time = time.perf_counter() - t
        assert bool(ref.ok), f"reference failed for {scene_name}/{model}: {ref.status}"
        ref_obs = observables(ref)
        ref_state = np.asarray(ref.module_heights[-1]) > hb
        refs[(scene_name, model)] = dict(obs=ref_obs, steps=int(ref.num_steps),
                                         seconds=ref_time, extended=ref_state.tolist(),
                                         final_heights=np.asarray(ref.module_heights[-1]).tolist())
        print(f"reference {scene_name}/{model}: {int(ref.num_steps)} steps, {ref_time:.1f} s "
              f"(incl. compile), final heights {np.round(ref.module_heights[-1], 4)}, "
              f"barrier h = {hb:.3f}", flush=True)

        # The public API at the default settings agrees with the traced-tolerance core.
        if (scene_name, model) == configs[0]:
            pub = kj.simulate(sc.chain, y0_64, t1, model=model, ts=jnp.asarray(ts))
            core = run_core(sc.chain, y0_64, t1, ts, model, "tsit5", 1e-8, 1e-10, 16384)
            diff = float(np.max(np.abs(observables(pub) - observables(core))))
            print(f"simulate() vs traced-tolerance core at the defaults: max diff {diff:.1e}")

        for solver in solvers:
            for prec, dtype in DTYPES.items():
                ch = C.as_dtype(sc.chain, dtype)
                y0 = y0_64.astype(dtype)
                failed_looser = False
                compile_s = None
                for rtol in rtols:
                    if prec == "f32" and rtol < F32_MIN_RTOL:
                        continue  # below float32 resolution: hits max_steps (see --quick runs)
                    atol = rtol * ATOL_RATIO
                    row = dict(scene=scene_name, model=model, solver=solver, precision=prec,
                               rtol=rtol, atol=atol)
                    if failed_looser:
                        row.update(status="skipped (looser rtol failed or > 10 s)", ok=False)
                        rows.append(row)
                        continue

                    def fn():
                        return C.block(run_core(ch, y0, t1, ts, model, solver, rtol, atol,
                                                MAX_STEPS))

                    t = time.perf_counter()
                    sol = fn()
                    first = time.perf_counter() - t
                    ok = bool(sol.ok)
                    if ok:
                        _, med, mn, nrep, sol = C.time_call(fn, **reps)
                    else:
                        med = mn = float("nan")
                        nrep = 0
                    if compile_s is None:
                        compile_s = max(first - (med if ok else 0.0), 0.0)
                    steps = int(sol.num_steps)
                    counted = None
                    if (solver not in C.EXPLICIT_STAGES and ok and med < 1.0) or \
                            args.check_fevals:
                        counted, steps_c = count_fevals(ch, y0, t1, ts, model, solver, rtol,
                                                        atol, MAX_STEPS)
                        if solver in C.EXPLICIT_STAGES:
                            print(f"  check fevals {solver}: counted {counted}, formula "
                                  f"{C.fevals(solver, steps_c)}")
                    nfe = C.fevals(solver, steps, counted)
                    nfe = None if nfe < 0 else nfe  # Kvaerno5 not counted (slow run)
                    if ok:
                        obs = observables(sol)
                        err = np.abs(obs - ref_obs)
                        err_final = float(np.max(err[-1]))
                        err_traj = float(np.max(err))
                        state = np.asarray(sol.module_heights[-1]) > hb
                        right = bool(np.all(state == ref_state) and not np.any(sol.inverted))
                    else:
                        err_final = err_traj = float("nan")
                        right = False
                        failed_looser = True
                    row.update(status=str(sol.status).split("<")[-1].rstrip(">"), ok=ok,
                               steps=steps, rejected=int(sol.num_rejected_steps), fevals=nfe,
                               run_s=med, run_min_s=mn, repeats=nrep, err_final=err_final,
                               err_traj=err_traj, right_state=right)
                    if ok and med > SLOW_S:
                        failed_looser = True  # tighter tolerances would only be slower
                    rows.append(row)
                    print(f"  {scene_name:8s} {model:5s} {solver:8s} {prec} rtol={rtol:.0e}: "
                          f"{row['status'][:20]:20s} steps={steps:6d} run={med * 1e3:8.2f} ms "
                          f"err_traj={err_traj:.2e} right={right}", flush=True)
                groups.append(dict(scene=scene_name, model=model, solver=solver, precision=prec,
                                   compile_s=compile_s))
                save_part()
    if args.part_out:
        print(f"saved {len(rows)} rows to {args.part_out}")
        return

    # Pareto fronts per (scene, model).
    for key in refs:
        idx = [i for i, r in enumerate(rows) if (r["scene"], r["model"]) == key]
        pts_t = [(rows[i].get("run_s", math.nan), rows[i].get("err_traj", math.nan)) for i in idx]
        pts_f = [(float(rows[i]["fevals"]) if rows[i].get("ok") and rows[i].get("fevals")
                  else math.nan,
                  rows[i].get("err_traj", math.nan)) for i in idx]
        ft, ff = set(pareto(pts_t)), set(pareto(pts_f, noise=0.0))
        for k, i in enumerate(idx):
            rows[i]["pareto_time"] = k in ft
            rows[i]["pareto_fevals"] = k in ff

    md = [f"# Work-precision (t1 = {t1:g}, {len(ts)} saved times)\n",
          "Error = max-abs deviation of panel centres and module twists from the Dopri8 rtol 1e-12 "
          "float64 reference of the same scene and model; atol = rtol/100. Wall time: median of "
          "repeats after compilation, on a shared 2-core machine (noisy). `P(t)` / `P(f)`: on the "
          "Pareto front in (wall time, trajectory error) with a 10 % noise margin / in "
          "(function evaluations, trajectory error).\n"]

    # Default-settings verdicts.
    md.append("## Are the defaults (tsit5, rtol 1e-8, atol 1e-10, float64) on the Pareto front?\n")
    verdict_rows = []
    for key in refs:
        d = [r for r in rows if (r["scene"], r["model"]) == key and r["solver"] == DEFAULT[0]
             and r["rtol"] == DEFAULT[1] and r["precision"] == DEFAULT[2]]
        if not d:
            continue
        d = d[0]
        same = [r for r in rows if (r["scene"], r["model"]) == key and r.get("ok")]
        dominating = [r for r in same if r["run_s"] < (1 - NOISE) * d["run_s"]
                      and r["err_traj"] <= d["err_traj"]]
        best = min(dominating, key=lambda r: r["run_s"]) if dominating else None
        verdict_rows.append([f"{key[0]}/{key[1]}", d["pareto_time"], d["pareto_fevals"],
                             d["run_s"] * 1e3, d["err_traj"],
                             "–" if best is None else
                             f"{best['solver']} {best['precision']} rtol {best['rtol']:.0e}: "
                             f"{best['run_s'] * 1e3:.3g} ms, err {best['err_traj']:.2g}"])
    md.append(C.md_table(["scene/model", "P(t)", "P(f)", "default ms", "default err_traj",
                          "fastest setting that dominates it"], verdict_rows))

    # Cheapest setting per error target (the table to choose from).
    md.append("\n## Cheapest setting reaching a trajectory error target (every module right; "
              "by function evaluations, which timing noise does not affect)\n")
    targets = [1e-2, 1e-4, 1e-6, 1e-8]
    trows = []
    for key in refs:
        line = [f"{key[0]}/{key[1]}"]
        for tgt in targets:
            ok = [r for r in rows if (r["scene"], r["model"]) == key and r.get("ok")
                  and r["right_state"] and r["err_traj"] <= tgt]
            if ok:
                # By function evaluations (noise-free); wall time shown.
                b = min(ok, key=lambda r: (r["fevals"] or math.inf, r["run_s"]))
                line.append(f"{b['solver']} {b['precision']} {b['rtol']:.0e} "
                            f"({(b['fevals'] or 0) / 1e3:.1f}k evals, {b['run_s'] * 1e3:.3g} ms)")
            else:
                line.append("none")
        trows.append(line)
    md.append(C.md_table(["scene/model"] + [f"err ≤ {t:.0e}" for t in targets], trows))

    # Axial vs full at the defaults.
    md.append("\n## Axial vs full model (tsit5, float64)\n")
    arows = []
    for sname in sorted({k[0] for k in refs}):
        if (sname, "axial") in refs and (sname, "full") in refs:
            dmodel = float(np.max(np.abs(refs[(sname, "axial")]["obs"]
                                         - refs[(sname, "full")]["obs"])))
            for rtol in rtols:
                ra = [r for r in rows if r["scene"] == sname and r["model"] == "axial"
                      and r["solver"] == "tsit5" and r["precision"] == "f64" and r["rtol"] == rtol]
                rf = [r for r in rows if r["scene"] == sname and r["model"] == "full"
                      and r["solver"] == "tsit5" and r["precision"] == "f64" and r["rtol"] == rtol]
                if ra and rf and ra[0].get("ok") and rf[0].get("ok"):
                    arows.append([sname, f"{rtol:.0e}", ra[0]["run_s"] * 1e3,
                                  rf[0]["run_s"] * 1e3, rf[0]["run_s"] / ra[0]["run_s"],
                                  ra[0]["steps"], rf[0]["steps"], dmodel])
    if arows:
        md.append(C.md_table(["scene", "rtol", "axial ms", "full ms", "full/axial",
                              "axial steps", "full steps", "|axial ref − full ref|"], arows))
    else:
        md.append("(no scene run with both models in this mode)")

    md.append("\n## Compile time per (scene, model, solver, precision) group, seconds\n")
    md.append(C.md_table(["scene", "model", "solver", "precision", "compile s"],
                         [[g["scene"], g["model"], g["solver"], g["precision"], g["compile_s"]]
                          for g in groups]))

    md.append("\n## All runs\n")
    header = ["scene", "model", "solver", "prec", "rtol", "status", "steps", "rej", "fevals",
              "run ms", "err_final", "err_traj", "right", "P(t)", "P(f)"]
    table = []
    for r in rows:
        table.append([r["scene"], r["model"], r["solver"], r["precision"], f"{r['rtol']:.0e}",
                      r["status"], r.get("steps"), r.get("rejected"), r.get("fevals"),
                      r["run_s"] * 1e3 if r.get("ok") else None, r.get("err_final"),
                      r.get("err_traj"), r.get("right_state"), r.get("pareto_time"),
                      r.get("pareto_fevals")])
    md.append(C.md_table(header, table))
    md.append(f"\nTotal benchmark time {time.perf_counter() - t_start:.0f} s.")

    fig = plot(rows, refs)
    refs_out = {f"{k[0]}/{k[1]}": {kk: v for kk, v in d.items() if kk != "obs"}
                for k, d in refs.items()}
    C.write_results("work_precision", "\n".join(md),
                    dict(t1=t1, num_saves=len(ts), quick=args.quick, f32_min_rtol=F32_MIN_RTOL,
                         rows=rows, groups=groups, references=refs_out, default=DEFAULT),
                    fig)


def plot(rows, refs):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(refs)
    fig, axes = plt.subplots(2, len(keys), figsize=(4.2 * len(keys), 7.5), squeeze=False)
    colors = dict(zip(SOLVERS, ["C0", "C1", "C2", "C3", "C4"]))
    for c, key in enumerate(keys):
        for r_, (xkey, xlabel) in enumerate((("run_s", "wall time per run [s]"),
                                             ("fevals", "function evaluations"))):
            ax = axes[r_][c]
            for solver in SOLVERS:
                for prec, ls in (("f64", "-"), ("f32", "--")):
                    pts = [r for r in rows if (r["scene"], r["model"]) == key
                           and r["solver"] == solver and r["precision"] == prec and r.get("ok")
                           and r.get(xkey) is not None]
                    if not pts:
                        continue
                    x = [r[xkey] for r in pts]
                    y = [max(r["err_traj"], 1e-16) for r in pts]
                    ax.plot(x, y, ls, color=colors[solver], lw=1,
                            label=f"{solver} {prec}" if c == 0 and r_ == 0 else None)
                    for r, xi, yi in zip(pts, x, y):
                        ax.plot(xi, yi, "o", ms=4, color=colors[solver],
                                mfc=colors[solver] if r["right_state"] else "white")
            flag = "pareto_time" if xkey == "run_s" else "pareto_fevals"
            front = sorted([r for r in rows if (r["scene"], r["model"]) == key and r.get(flag)],
                           key=lambda r: r[xkey])
            if front:
                ax.step([r[xkey] for r in front], [max(r["err_traj"], 1e-16) for r in front],
                        where="post", color="k", lw=2, alpha=0.3)
            d = [r for r in rows if (r["scene"], r["model"]) == key and r.get("ok")
                 and (r["solver"], r["rtol"], r["precision"]) == DEFAULT]
            if d and d[0].get(xkey) is not None:
                ax.plot(d[0][xkey], max(d[0]["err_traj"], 1e-16), "*", ms=14, color="k",
                        mfc="gold", zorder=5)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel(xlabel)
            ax.set_ylabel("trajectory error")
            ax.set_title(f"{key[0]} / {key[1]}")
            ax.grid(alpha=0.3)
    fig.legend(loc="lower center", ncol=5, fontsize=8)
    fig.suptitle("Work-precision (filled: every module in the right final state; open: not; "
                 "star: defaults; grey: Pareto front)", fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 0.97))
    return fig


if __name__ == "__main__":
    main()
