"""The lane pool's strategies, ``"halving"`` against ``"single"`` (`basin_map`'s `Pool.strategy`):
compile time and solve time of the same maps under both, in one process, and after how many
chunks halving's longer compile pays back (what `pool="auto"` decides by).

Maps (one module, n = 8, R0 = 0.917, r_k = r_c = 1, critical damping, float64, Tsit5, rtol
1e-6, atol 1e-8; δ0 in degrees × initial compressions 0.05 … 0.95):

- axial, 12 δ0 45..65° × 10 (a notebook's quick map) and 250 δ0 40..60° × 200 (50,000 cells,
  `benchmarks/latency.py`'s map), t1 = 1000;
- axial and full (6-DOF, off-axis kick 0.02 rad per unit time about E2), δ0 60..70° with
  t_max 2e4: cells near the boundary with long transients, the slow tail that halving is for;
- full, 20 δ0 45..65° × 20 compressions, t1 = 600.

Compile s: first call minus the best warm call, each strategy after `jax.clear_caches()` (the
design statics compile in both and cancel in ``ΔC``). Solve s: `BasinMap.wall_time_s`, best of R
warm calls, the two strategies alternating. What a single pool loses,
``loss = solve single - solve halving``, is spent in a chunk's slow tail; halving's extra
compile ``ΔC`` pays back after ``ΔC / loss`` chunks like it (the program compiles once for every
chunk of a call; with a persistent cache a later call skips the compile and loads a larger
program). `pool="auto"` takes "single" below a map size of a few such chunks
(`kresling_jax.basins._chunks._SINGLE_BELOW`). Compile times vary by up to 2× from run to run on
a shared 2-core machine: run it more than once before changing that threshold.

    python benchmarks/basin_pools.py [--quick] [--repeats R]
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import numpy as np
from _common import device_line, md_table, write_results

import kresling_jax.basins as kb
from kresling_jax.basins import _chunks

# (name, model, δ0 degrees (start, stop, num), compressions num, extra keywords)
MAPS = (
    ("axial, notebook quick map", "axial", (45, 65, 12), 10, {}),
    ("axial, 50,000 cells", "axial", (40, 60, 250), 200, {}),
    ("axial, slow cells, t_max 2e4", "axial", (60, 70, 20), 100, dict(t_max=2e4)),
    ("full, 400 cells, t1 600", "full", (45, 65, 20), 20, dict(t1=600.0)),
    ("full, slow cells, t_max 2e4", "full", (60, 70, 8), 25, dict(t_max=2e4)),
)
QUICK = {"axial, 50,000 cells": (40, 60, 50), "axial, slow cells, t_max 2e4": (60, 70, 10),
         "full, slow cells, t_max 2e4": (60, 70, 4)}


HEADER = ["map", "cells", "lanes", "compile s halving", "compile s single", "solve s halving",
          "solve s single", "solve single / halving", "loss s", "halving pays after (chunks)",
          "labels equal"]


def _run(model, values, comps, pool, kw):
    full = dict(kick=kb.Kick(omega=(0.0, 0.02, 0.0))) if model == "full" else {}
    t = time.perf_counter()
    m = kb.basin_map("delta0", values, comps, model=model, pool=kb.Pool(strategy=pool),
                     integrator=kb.Integrator(**kw), **full)
    return time.perf_counter() - t, m


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smaller maps (about a minute)")
    ap.add_argument("--repeats", type=int, default=3, help="warm calls per strategy")
    args = ap.parse_args(argv)
    print(device_line())
    rows, data, paybacks = [], [], {}
    for name, model, (a, b, K), M, kw in MAPS:
        if args.quick and name in QUICK:
            a, b, K = QUICK[name]
        values, comps = np.radians(np.linspace(a, b, K)), np.linspace(0.05, 0.95, M)
        first, solve, labels = {}, {}, {}
        for pool in ("halving", "single"):
            jax.clear_caches()
            _chunks._compiled_runner.cache_clear()
            first[pool], m = _run(model, values, comps, pool, kw)
            labels[pool] = np.asarray(m.labels)
            solve[pool] = []
        for _ in range(args.repeats):
            for pool in ("halving", "single"):
                wall, m = _run(model, values, comps, pool, kw)
                solve[pool].append((m.wall_time_s, wall))
        best = {p: min(s for s, _ in v) for p, v in solve.items()}
        call = {p: min(w for _, w in v) for p, v in solve.items()}
        compile_s = {p: first[p] - call[p] for p in first}
        cells = K * M
        ratio = best["single"] / best["halving"]
        dc = compile_s["halving"] - compile_s["single"]
        loss = best["single"] - best["halving"]
        payback = dc / loss if loss > 0 else float("inf")
        paybacks[model] = min(paybacks.get(model, float("inf")), payback)
        same = bool(np.array_equal(labels["halving"], labels["single"]))
        # The pool width basin_map takes on one device: the default, capped at the padded chunk.
        lanes = min(_chunks._DEFAULT_LANES[model], _chunks._chunk_order(cells, 1)[0])
        rows.append([name, cells, lanes, round(compile_s["halving"], 1),
                     round(compile_s["single"], 1), round(best["halving"], 3),
                     round(best["single"], 3), round(ratio, 3), round(loss, 3),
                     "never" if not np.isfinite(payback) else round(payback, 1), same])
        data.append(dict(name=name, model=model, cells=cells, lanes=lanes, compile_s=compile_s,
                         solve_s=best, ratio=ratio, loss_s=loss, payback_chunks=payback,
                         labels_equal=same))
        print(md_table(HEADER, rows[-1:]))
    table = md_table(HEADER, rows)
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    pay = ", ".join(f"{m} {'never' if not np.isfinite(v) else f'{v:.0f}'}"
                    for m, v in paybacks.items())
    md = "\n".join([
        "## Lane-pool strategies: halving against single (one process, float64, Tsit5, "
        "rtol 1e-6)", "", table, "",
        f"- Fewest chunks after which halving pays for its compile, per model: {pay} "
        "(`pool=\"auto\"` takes \"single\" below "
        f"`kresling_jax.basins._chunks._SINGLE_BELOW` = {_chunks._SINGLE_BELOW} cells per "
        "device).",
        f"- Solve: best of {args.repeats} warm calls, strategies alternating; compile: first "
        "call minus the best warm call (design statics included in both). Load average at the "
        "end: " + load + " (2 cores).",
    ])
    write_results("basin_pools", md, dict(maps=data, payback_chunks=paybacks,
                                          repeats=args.repeats, quick=args.quick))


if __name__ == "__main__":
    main()
