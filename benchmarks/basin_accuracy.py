"""Basin-map accuracy vs cost: misclassified cells vs rtol, solver and precision, against a
tight-tolerance map, and cells per second for each.

Map: one module (n = 8, R0 = 0.917), δ0 over 45° … 65° × initial compression 0.05 … 0.95
(24 × 24 cells; --quick 12 × 12), released from rest at the minimum-energy twist, critical
damping, horizon t1 = 1000, computed with `kresling_jax.basins.basin_map` (axial model, its
rigorous energy criterion decides each cell). Reference: Dopri8, rtol 1e-10, atol 1e-12,
float64. Each variant: atol = rtol/100. "Misclassified": cells decided in both maps with
different labels; "undecided": cells with label -1 (not decided by t1 or failed; never guessed).
Cells per second: cells / the map's solve time (compilation excluded, reported separately;
every `basin_map` call compiles anew for a new tolerance).

    python benchmarks/basin_accuracy.py [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import time

import _common as C  # noqa: I001  (sets jax_enable_x64 first)
import jax.numpy as jnp
import numpy as np

from kresling_jax import basins


def one_map(deltas, comps, solver, rtol, dtype, t1, repeats=1):
    # A fixed horizon: undecided by t1 stays undecided.
    kw = dict(integrator=basins.Integrator(solver=solver, rtol=rtol, atol=rtol * 1e-2, t1=t1,
                                           t_max=t1), dtype=dtype, model="axial")
    t = time.perf_counter()
    bm = basins.basin_map("delta0", deltas, comps, **kw)
    first = time.perf_counter() - t
    walls = [bm.wall_time_s]
    compile_s = bm.compile_time_s
    for _ in range(repeats - 1):
        bm = basins.basin_map("delta0", deltas, comps, **kw)
        walls.append(bm.wall_time_s)
    return bm, statistics.median(walls), compile_s, first


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    K, M = (12, 12) if args.quick else (24, 24)
    t1 = 1000.0
    deltas = np.radians(np.linspace(45.0, 65.0, K))
    comps = np.linspace(0.05, 0.95, M)
    if args.quick:
        variants = [("tsit5", r, p) for r in (1e-3, 1e-5, 1e-7) for p in ("f64", "f32")]
    else:
        variants = [("tsit5", r, "f64") for r in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)]
        variants += [("tsit5", r, "f32") for r in (1e-3, 1e-4, 1e-5, 1e-6)]
        variants += [(s, 1e-6, "f64") for s in ("dopri5", "bosh3", "dopri8")]
    print(C.device_line(), flush=True)
    t_start = time.perf_counter()
    ref, ref_wall, ref_compile, _ = one_map(deltas, comps, "dopri8", 1e-10, jnp.float64, t1,
                                            repeats=1)
    ref_lab = np.asarray(ref.labels)
    ref_dec = ref_lab >= 0
    print(f"reference: {ref.num_cells} cells, {ref_wall:.1f} s solve, decided "
          f"{ref_dec.mean():.3f}, deployed fraction {np.mean(ref_lab == 1):.3f}", flush=True)
    rows = []
    for solver, rtol, prec in variants:
        dtype = jnp.float64 if prec == "f64" else jnp.float32
        bm, wall, compile_s, first = one_map(deltas, comps, solver, rtol, dtype, t1)
        lab = np.asarray(bm.labels)
        both = (lab >= 0) & ref_dec
        mis = int(np.sum(both & (lab != ref_lab)))
        und = int(np.sum(lab < 0))
        lost = int(np.sum((lab < 0) & ref_dec))  # undecided here, decided in the reference
        n = lab.size
        r = dict(solver=solver, rtol=rtol, precision=prec, misclassified=mis,
                 misclassified_frac=mis / n, undecided=und, undecided_frac=und / n, lost=lost,
                 lost_frac=lost / n,
                 wall_s=wall, cells_per_s=n / wall, compile_s=compile_s,
                 mean_steps=float(np.mean(bm.num_steps)))
        rows.append(r)
        print(f"  {solver:6s} {prec} rtol={rtol:.0e}: misclassified {mis}/{n}, undecided {und} "
              f"({lost} decided in the reference), "
              f"{r['cells_per_s']:.0f} cells/s, compile {compile_s:.1f} s", flush=True)

    md = [f"# Basin-map accuracy vs cost ({K} δ0 × {M} compressions = {K * M} cells, t1 = "
          f"{t1:g})\n",
          "δ0 45° … 65°, compression 0.05 … 0.95, one module, axial model, "
          "`kresling_jax.basins.basin_map`. Reference: Dopri8 rtol 1e-10 float64 "
          f"({ref_wall:.1f} s solve, {ref.num_cells / ref_wall:.0f} cells/s, "
          f"{ref_dec.mean() * 100:.1f} % decided). atol = rtol/100. Shared 2-core CPU; "
          "one call per setting, solve time (compilation excluded); mean steps per cell is the "
          "noise-free cost.\n"]
    md.append(C.md_table(
        ["solver", "precision", "rtol", "misclassified", "undecided",
         "undecided but decided in reference", "cells/s", "mean steps", "compile s"],
        [[r["solver"], r["precision"], f"{r['rtol']:.0e}",
          f"{r['misclassified']} ({100 * r['misclassified_frac']:.2f} %)",
          f"{r['undecided']} ({100 * r['undecided_frac']:.2f} %)",
          f"{r['lost']} ({100 * r['lost_frac']:.2f} %)", r["cells_per_s"],
          r["mean_steps"], r["compile_s"]] for r in rows]))
    ok = [r for r in rows if r["misclassified"] == 0 and r["lost"] == 0]
    if ok:
        b = max(ok, key=lambda r: r["cells_per_s"])
        md.append(f"\nFastest setting with no misclassified cell and every cell the reference "
                  f"decides decided: "
                  f"{b['solver']} {b['precision']} rtol {b['rtol']:.0e} "
                  f"({b['cells_per_s']:.0f} cells/s).")
    md.append(f"\nTotal benchmark time {time.perf_counter() - t_start:.0f} s.")
    fig = plot(rows, ref_lab, deltas, comps)
    C.write_results("basin_accuracy", "\n".join(md),
                    dict(quick=args.quick, K=K, M=M, t1=t1, reference=dict(
                        solver="dopri8", rtol=1e-10, wall_s=ref_wall, compile_s=ref_compile,
                        decided=float(ref_dec.mean())), rows=rows), fig)


def plot(rows, ref_lab, deltas, comps):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    ax[0].pcolormesh(np.degrees(deltas), comps, ref_lab[:, 0, :].T, shading="nearest",
                     cmap="coolwarm", vmin=-1, vmax=1)
    ax[0].set_xlabel("δ0 [deg]")
    ax[0].set_ylabel("initial compression")
    ax[0].set_title("reference map (red: deployed, blue: other state)")
    for (solver, prec), m in ((("tsit5", "f64"), "o-"), (("tsit5", "f32"), "o--"),
                              (("dopri5", "f64"), "s-"), (("bosh3", "f64"), "^-"),
                              (("dopri8", "f64"), "d-")):
        rs = [r for r in rows if r["solver"] == solver and r["precision"] == prec]
        if not rs:
            continue
        bad = [max(r["misclassified_frac"] + r["lost_frac"], 1e-4) for r in rs]
        ax[1].plot([r["cells_per_s"] for r in rs], bad, m, label=f"{solver} {prec}")
        for r, b in zip(rs, bad):
            ax[1].annotate(f"{r['rtol']:.0e}", (r["cells_per_s"], b), fontsize=6)
    ax[1].set_xscale("log")
    ax[1].set_yscale("log")
    ax[1].set_xlabel("cells per second")
    ax[1].set_ylabel("misclassified + newly undecided (floor 1e-4 = none)")
    ax[1].grid(alpha=0.3)
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
