"""Basin-map scaling over devices and processes: cells per second of
`kresling_jax.basins.basin_map` on the same map for 1 process × 1 device, 1 process × 2 devices
and 2 processes × 1 device (`jax.distributed` on localhost, CPU collectives over gloo), in one
run; the cost of gathering a chunk's results across processes; and traced against
compile-time-constant tolerances in the lane pool.

Map: one module (n = 8, R0 = 0.917, r_k = r_c = 1, critical damping), δ0 over 50° … 60° (101
values) × 50 compressions 0.05 … 0.95 = 5,050 cells, float64, axial model, Tsit5, rtol 1e-6,
atol 1e-8, fixed horizon t1 = t_max = 1000, chunks of 1,024 cells (5 chunks), 512 lanes per
device (``--quick``: 51 × 40 cells, chunks of 512). Every layout runs in fresh processes
(``JAX_PLATFORMS=cpu``, ``--xla_force_host_platform_device_count`` = devices per process), one
layout at a time; solve time is the best of 3 warm calls (`BasinMap.wall_time_s`: the solve of
every chunk and, with several processes, the gather of its results; compilation excluded and
reported separately, as the slowest process's).

The gather: one chunk's eight per-cell outputs (labels, status, flags, final states, times,
energies, step counts), timed alone on arrays of a chunk's shapes (median of 20) in every
layout: across processes the all-gather of their packed bytes (one collective per chunk), in
one process the copy to the host.

Traced tolerances (1 process × 1 device, same cells, same program): the pool with ``rtol``,
``atol``, ``t1``, ``t_max``, ``max_steps`` and the contact parameters as traced arguments
against the same pool with them baked in as constants; solve time alternated, best of 7.

    python benchmarks/basin_scaling.py [--quick] [--no-traced] [--repeats R]
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
LAYOUTS = (("1 process × 1 device", 1, 1), ("1 process × 2 devices", 1, 2),
           ("2 processes × 1 device", 2, 1))
KW = dict(solver="tsit5", rtol=1e-6, atol=1e-8, t1=1000.0, t_max=1000.0)


def _grid(quick: bool):
    import numpy as np

    K, M, chunk = (51, 40, 512) if quick else (101, 50, 1024)
    return np.radians(np.linspace(50.0, 60.0, K)), np.linspace(0.05, 0.95, M), chunk


def _gather_seconds(basins_partition, layout, cells: int, dtype) -> float:
    """Median time to gather one chunk's outputs (as `basin_map` does: across processes the
    packed bytes of a chunk's eight per-cell outputs; in one process the eight arrays)."""
    import jax
    import numpy as np

    like = [((), np.int32), ((), np.int8), ((), bool), ((1, 4), dtype), ((), dtype),
            ((), dtype), ((), np.int32), ((), np.int32)]
    if layout.multiprocess:
        width = sum(int(np.prod(s)) * np.dtype(d).itemsize for s, d in like)
        host = dict(packed=np.zeros((cells, width), np.uint8))
    else:
        host = {f"a{k}": np.zeros((cells, *s), d) for k, (s, d) in enumerate(like)}
    chunk, _ = basins_partition._put(layout, host, np.zeros(()))
    outs = chunk["packed"] if layout.multiprocess else [chunk[k] for k in sorted(chunk)]
    jax.block_until_ready(outs)
    basins_partition._fetch(layout, outs, like)  # compile the gather
    times = []
    for _ in range(20):
        basins_partition._barrier(layout)
        t = time.perf_counter()
        basins_partition._fetch(layout, outs, like)
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def _traced_vs_constant(values, comps) -> dict:
    """Solve time of one pool program with traced scalars against the same with constants."""
    import jax
    import numpy as np

    import kresling_jax as kj
    from kresling_jax.basins import _designs, _solve

    designs = kj.basins.design_rows(len(values), np.float64, delta0=values)
    _, cells = _designs.prepare_cells(designs, np.tile(comps, len(values)),
                                      np.repeat(np.arange(len(values)), len(comps)), n=8,
                                      num_modules=1)
    cfg = _solve._Config(model="axial", solver="tsit5", n=8, lanes=512, refill_every=8)
    py = dict(rtol=KW["rtol"], atol=KW["atol"], t1=KW["t1"], t_max=KW["t_max"],
              max_steps=100_000, contact_stiffness=0.0, thickness=0.02)
    traced = _solve._Scalars(**{k: np.asarray(v, np.int32 if k == "max_steps" else np.float64)
                                for k, v in py.items()})
    constant = _solve._Scalars(**py)  # Python numbers: constants of the traced program
    cells = jax.device_put(cells)
    t = time.perf_counter()
    run_traced = jax.jit(functools.partial(_solve._pool, cfg)).lower(cells, traced).compile()
    compile_traced = time.perf_counter() - t
    t = time.perf_counter()
    run_constant = jax.jit(lambda c: _solve._pool(cfg, c, constant)).lower(cells).compile()
    compile_constant = time.perf_counter() - t
    a = jax.block_until_ready(run_traced(cells, traced))
    b = jax.block_until_ready(run_constant(cells))
    same = all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(a, b))
    times = dict(traced=[], constant=[])
    for _ in range(7):
        for name, fn in (("traced", lambda: run_traced(cells, traced)),
                         ("constant", lambda: run_constant(cells))):
            t = time.perf_counter()
            jax.block_until_ready(fn())
            times[name].append(time.perf_counter() - t)
    return dict(cells=int(cells.y0.shape[0]), compile_traced_s=compile_traced,
                compile_constant_s=compile_constant, solve_traced_s=min(times["traced"]),
                solve_constant_s=min(times["constant"]), identical_results=same,
                ratio=min(times["traced"]) / min(times["constant"]))


def worker(args) -> None:
    """One process of a layout, driven over stdin: ``map`` (one warm call of the map; the
    first call compiles), ``gather`` (time one chunk's gather, at the map's chunk size and at
    the default 65,536 cells), ``traced`` (traced against constant scalars), ``done``. Answers
    one JSON line each on stdout."""
    import jax

    jax.config.update("jax_enable_x64", True)
    if args.num_processes > 1:
        jax.distributed.initialize(coordinator_address=f"127.0.0.1:{args.port}",
                                   num_processes=args.num_processes,
                                   process_id=args.process_id, initialization_timeout=300)
    import numpy as np

    from kresling_jax import basins
    from kresling_jax.basins import _partition

    out = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)  # native libraries' chatter (the CPU collectives) stays off the answers
    values, comps, chunk = _grid(args.quick)
    t = time.perf_counter()
    bm = basins.basin_map("delta0", values, comps, integrator=basins.Integrator(**KW),
                          pool=basins.Pool(chunk_size=chunk))
    res = dict(process_id=jax.process_index(), devices=jax.device_count(),
               cells=bm.num_cells, chunks=-(-bm.num_cells // chunk), chunk_size=chunk,
               first_call_s=time.perf_counter() - t, compile_s=bm.compile_time_s,
               decided=int(np.sum(bm.decided)), labels=np.asarray(bm.labels).tolist())
    out.write(json.dumps(res) + "\n")
    out.flush()
    layout = _partition._layout(None, "shard_map")
    for line in sys.stdin:
        cmd = line.strip()
        if cmd == "map":
            ans = dict(solve_s=basins.basin_map(
                "delta0", values, comps, integrator=basins.Integrator(**KW),
                pool=basins.Pool(chunk_size=chunk)).wall_time_s)
        elif cmd == "gather":
            ans = {f"gather_s_{n}": _gather_seconds(_partition, layout, n, np.float64)
                   for n in (chunk, 65536)}
        elif cmd == "traced":
            ans = _traced_vs_constant(values, comps)
        else:
            break
        out.write(json.dumps(ans) + "\n")
        out.flush()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Layout:
    """The worker processes of one layout."""

    def __init__(self, nproc: int, ndev: int, quick: bool):
        env = dict(os.environ, JAX_PLATFORMS="cpu",
                   XLA_FLAGS=f"--xla_force_host_platform_device_count={ndev}")
        port = str(_free_port())
        self.procs = []
        for i in range(nproc):
            cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--port", port,
                   "--num-processes", str(nproc), "--process-id", str(i)] + ["--quick"] * quick
            self.procs.append(subprocess.Popen(cmd, env=env, stdin=subprocess.PIPE,
                                               stdout=subprocess.PIPE, text=True))
        self.first = self._answers()

    def _answers(self) -> list[dict]:
        got = []
        for p in self.procs:
            line = p.stdout.readline()
            if not line:
                raise RuntimeError(f"a worker exited (status {p.wait()})")
            got.append(json.loads(line))
        return got

    def ask(self, cmd: str) -> list[dict]:
        for p in self.procs:
            p.stdin.write(cmd + "\n")
            p.stdin.flush()
        return self._answers()

    def close(self) -> None:
        for p in self.procs:  # all at once: the processes of a layout shut down together
            p.stdin.write("done\n")
            p.stdin.close()
        for p in self.procs:
            p.wait(timeout=300)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--no-traced", action="store_true", help="skip traced vs constant scalars")
    ap.add_argument("--repeats", type=int, default=5, help="warm calls per layout (default 5)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--port", default="0", help=argparse.SUPPRESS)
    ap.add_argument("--num-processes", type=int, default=1, help=argparse.SUPPRESS)
    ap.add_argument("--process-id", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        return worker(args)

    sys.path.insert(0, str(HERE))
    import _common as C  # noqa: E402  (sets jax_enable_x64)

    print(C.device_line(), "— CPU devices; the layouts' warm calls alternate")
    t_all = time.perf_counter()
    load0 = os.getloadavg()
    layouts = {}
    try:
        for name, nproc, ndev in LAYOUTS:  # started (and compiled) one after the other
            layouts[name] = _Layout(nproc, ndev, args.quick)
            print(name, "compiled", [round(a["compile_s"], 1) for a in layouts[name].first])
        solves = {name: [] for name in layouts}
        for _ in range(args.repeats):
            for name, lay in layouts.items():
                solves[name].append(max(a["solve_s"] for a in lay.ask("map")))
        gathers = {name: lay.ask("gather") for name, lay in layouts.items()}
        traced = None if args.no_traced else layouts[LAYOUTS[0][0]].ask("traced")[0]
    finally:
        for lay in layouts.values():
            lay.close()
    base = layouts[LAYOUTS[0][0]].first[0]
    base_solve = min(solves[LAYOUTS[0][0]])
    rows, data = [], dict(layouts={}, settings=dict(KW, chunk_size=base["chunk_size"],
                                                    lanes=512, model="axial",
                                                    repeats=args.repeats))
    for name, nproc, ndev in LAYOUTS:
        first = layouts[name].first
        solve = min(solves[name])
        rate = base["cells"] / solve
        same = all(a["labels"] == base["labels"] for a in first)
        g_chunk = max(g[f"gather_s_{base['chunk_size']}"] for g in gathers[name])
        g_big = max(g["gather_s_65536"] for g in gathers[name])
        per_chunk = solve / base["chunks"]
        rows.append([name, base["cells"], C.fmt(max(a["compile_s"] for a in first)),
                     C.fmt(solve), f"{rate:,.0f}", f"{base_solve / solve:.2f}×",
                     f"{1e3 * g_chunk:.2f}", f"{100 * g_chunk / per_chunk:.1f} %",
                     f"{1e3 * g_big:.1f}", "yes" if same else "no"])
        data["layouts"][name] = dict(processes=nproc, devices_per_process=ndev,
                                     solve_s=solve, solve_all_s=solves[name],
                                     cells_per_second=rate,
                                     compile_s=[a["compile_s"] for a in first],
                                     first_call_s=[a["first_call_s"] for a in first],
                                     gather_s_per_chunk=g_chunk, solve_s_per_chunk=per_chunk,
                                     gather_s_65536_cells=g_big, labels_equal_one_device=same)
    md = ["## Basin-map scaling over devices and processes (one module, axial, float64, "
          "Tsit5, rtol 1e-6, t1 = t_max = 1000)", "",
          C.md_table(["layout", "cells", "compile s", "solve s", "cells/s", "speed-up",
                      f"gather ms / chunk of {base['chunk_size']:,}", "gather / chunk solve",
                      "gather ms / 65,536 cells", "labels = 1 × 1"], rows), "",
          f"- {base['cells']:,} cells ({base['decided']:,} decided by t = 1000) in "
          f"{base['chunks']} chunks of {base['chunk_size']:,}; solve = best of "
          f"{args.repeats} warm calls, the layouts' calls alternating (`wall_time_s`: every "
          "chunk's solve and, across processes, the gather of its results); compile = the "
          "slowest process's, statics included (a process other than 0 compiles for itself: "
          "on CPU jax's persistent cache keys include the process's device ids).",
          "- Gather: one chunk's eight per-cell outputs, timed alone (median of 20): across "
          "processes the all-gather of their packed bytes (gloo over localhost), in one "
          "process the copy to the host; its share is of the layout's solve time per chunk. "
          "At the default chunk size (65,536 cells) it is the last column.",
          f"- Load average before the run {load0[0]:.1f}, after {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} cores (other jobs share the machine: compare within this run). "
          f"All layouts took {time.perf_counter() - t_all:.0f} s."]
    if traced:
        data["traced_vs_constant"] = traced
        md += ["", "### Traced against constant tolerances (1 process × 1 device)", "",
               C.md_table(["scalars", "cells", "compile s", "solve s (best of 7)"],
                          [["traced arguments", traced["cells"],
                            C.fmt(traced["compile_traced_s"]), C.fmt(traced["solve_traced_s"])],
                           ["compile-time constants", traced["cells"],
                            C.fmt(traced["compile_constant_s"]),
                            C.fmt(traced["solve_constant_s"])]]), "",
               f"- Traced / constant solve time: {traced['ratio']:.3f} (calls alternating); "
               f"results identical: {'yes' if traced['identical_results'] else 'no'}. A new "
               "rtol, atol, t1, t_max, max_steps or contact parameter therefore reuses the "
               "compiled program."]
    data["load_average"] = [load0, os.getloadavg()]
    C.write_results("basin_scaling", "\n".join(md), data)


if __name__ == "__main__":
    main()
