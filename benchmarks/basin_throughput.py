"""Basin-map throughput: decided cells per second of `kresling_jax.basins.basin_map`
against the classical route and the unbatched JAX solve, in one run.

Map: one module (n = 8, R0 = 0.917, r_k = r_c = 1, critical damping), δ0 over 50° … 60° at
0.02° (501 values) × 100 initial compressions 0.05 … 0.95 = 50,100 cells (the paper's
resolution; ``--quick``: 101 × 50), float64, Tsit5, rtol 1e-6, atol 1e-8, horizon t1 = 1000,
released from rest at the minimum-energy twist. A cell is decided by the rigorous energy
criterion (see `kresling_jax.basins`); "decided cells per second" = decided cells / solve time
(compilation excluded and reported separately; cells decided at t = 0 count, as they do in the
map).

Routes, all on the same cells:

1. `basin_map`, axial model, sharded over every host device with `shard_map` (the script forces
   ``--xla_force_host_platform_device_count = cpu count`` unless ``XLA_FLAGS`` is set), on the
   full map: cells/s and end-to-end time of a warm call (statics and chunk transfer included).
2. The same on a 5,000-cell subset with ``partition="shard_map"``, ``"auto"`` (XLA's automatic
   partitioner on one global pool; https://github.com/patrick-kidger/diffrax/issues/407)
   and ``"none"`` (one device).
3. `basin_map`, full 6-DOF model, on a 1,000-cell subset.
4. `scipy.integrate.solve_ivp` RK45 on an independent NumPy right-hand side
   (`basins.scipy_cell`, terminal event at the same criterion), one cell at a time, on a random
   sample of cells (seeded); labels compared.
5. The unbatched JAX solve in a Python loop: one jitted `diffrax.diffeqsolve` (Tsit5, PID
   controller, `diffrax.Event` at the criterion, the package's autodiff `axial_vector_field`)
   per cell, on a random sample.
6. Plain `jax.vmap` of that diffrax solve over the 5,000-cell subset (one compiled batch; the
   while loop runs until its slowest cell).
7. Speed-accuracy: misclassified cells vs rtol on the subset against a Dopri8 rtol 1e-10 map,
   and how many of them sit next to a basin boundary.

    python benchmarks/basin_throughput.py [--quick] [--no-rtol]
"""

from __future__ import annotations

import os

if "XLA_FLAGS" not in os.environ:  # before JAX starts: one host device per core
    os.environ["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={os.cpu_count() or 1}"

import argparse  # noqa: E402
import time  # noqa: E402

import _common as C  # noqa: E402,I001  (sets jax_enable_x64)
import diffrax  # noqa: E402
import equinox as eqx  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import kresling_jax as kj  # noqa: E402
from kresling_jax import basins, dynamics  # noqa: E402

KW = dict(solver="tsit5", rtol=1e-6, atol=1e-8, t1=1000.0, t_max=1000.0)  # fixed horizon


CPU = {}  # process CPU seconds of the last warm call of `timed_map` (contention-free measure)


def timed_map(values, comps, repeats=2, partition="shard_map", model="auto", **integrator):
    """(map of the last call, best solve time, compile time, best end-to-end time);
    `integrator`: the `basins.Integrator` fields."""
    kw = dict(model=model, integrator=basins.Integrator(**integrator),
              pool=basins.Pool(partition=partition))
    t = time.perf_counter()
    bm = basins.basin_map("delta0", values, comps, **kw)
    first = time.perf_counter() - t
    compile_s, walls, ends, cpus = bm.compile_time_s, [], [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        bm = basins.basin_map("delta0", values, comps, **kw)
        ends.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
        walls.append(bm.wall_time_s)
    CPU["last"] = min(cpus)
    return bm, min(walls), compile_s, min(ends), first


def decided_rate(bm, wall):
    return float(np.sum(bm.decided)) / wall


def boundary_adjacent(labels):
    lab = np.asarray(labels)
    adj = np.zeros(lab.shape, bool)
    for ax in range(lab.ndim):
        d = np.diff(lab, axis=ax) != 0
        lo = [slice(None)] * lab.ndim
        hi = [slice(None)] * lab.ndim
        lo[ax], hi[ax] = slice(0, -1), slice(1, None)
        adj[tuple(lo)] |= d
        adj[tuple(hi)] |= d
    return adj


def cell_inputs(bm, k, j):
    d = float(bm.values[k])
    phi, _ = kj.min_energy_twist(kj.module(delta0=d), float(bm.compressions[j]))
    return d, np.array([float(bm.compressions[j]), float(phi), 0.0, 0.0])


@eqx.filter_jit
def diffrax_cell(ch, y0, h_s, e_s, rtol, atol, t1):
    """One cell by diffrax with the energy criterion as an event (the unbatched JAX route)."""

    def cond(t, y, args, **kw):
        return dynamics.axial_total_energy(args, y) < e_s

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(dynamics.axial_vector_field), diffrax.Tsit5(), 0.0, t1, None, y0,
        args=ch, stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        event=diffrax.Event(cond), max_steps=200_000, throw=False)
    y = sol.ys[-1]
    decided = sol.result == diffrax.RESULTS.event_occurred
    return jnp.where(decided, (jnp.abs(y[0, 0]) > h_s).astype(jnp.int32), -1), sol.stats[
        "num_steps"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--no-rtol", action="store_true", help="skip the speed-accuracy sweep")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    K, M = (101, 50) if args.quick else (501, 100)
    values = np.radians(np.linspace(50.0, 60.0, K))
    comps = np.linspace(0.05, 0.95, M)
    ndev = jax.device_count()
    rows, data = [], dict(cells=K * M, num_devices=ndev, settings=KW)
    print(C.device_line(), f"— {ndev} JAX devices")

    # 1. The full map, sharded.
    bm, wall, comp, end, first = timed_map(values, comps, **KW)
    rate = decided_rate(bm, wall)
    data["map"] = dict(cells=bm.num_cells, decided=int(np.sum(bm.decided)), solve_s=wall,
                       end_to_end_s=end, compile_s=comp, first_call_s=first,
                       cells_per_second=rate, mean_steps=float(np.mean(bm.num_steps)),
                       integrated_fraction=float(np.mean(bm.num_steps > 0)),
                       cpu_s=CPU["last"], cells_per_cpu_second=bm.num_cells / CPU["last"],
                       load_average=os.getloadavg())
    rows.append([f"basin_map axial, shard_map × {ndev}", bm.num_cells, C.fmt(wall),
                 C.fmt(comp), f"{rate:,.0f}"])
    print(rows[-1])

    # 2. Partition routes on a subset.
    sub_k = np.linspace(0, K - 1, max(2, 5000 // M)).astype(int)
    sub_values = values[sub_k]
    parts = {}
    for part in ("shard_map", "auto", "none"):
        bms, w, c, _, _ = timed_map(sub_values, comps, partition=part, **KW)
        parts[part] = dict(solve_s=w, compile_s=c, cells_per_second=decided_rate(bms, w),
                           same_labels=bool(np.array_equal(bms.labels, bm.labels[sub_k])))
        rows.append([f"basin_map axial, partition={part}", bms.num_cells, C.fmt(w), C.fmt(c),
                     f"{decided_rate(bms, w):,.0f}"])
        print(rows[-1])
    data["partitions"] = parts
    sub_labels = bm.labels[sub_k]

    # 3. Full model on 1,000 cells.
    fk = np.linspace(0, K - 1, max(1, 1000 // M)).astype(int)
    bmf, w, c, _, _ = timed_map(values[fk], comps, model="full", repeats=3, **KW)
    agree = float(np.mean(bmf.labels == bm.labels[fk]))
    data["full"] = dict(cells=bmf.num_cells, solve_s=w, compile_s=c,
                        cells_per_second=decided_rate(bmf, w), label_agreement_axial=agree)
    rows.append(["basin_map full 6-DOF, shard_map", bmf.num_cells, C.fmt(w), C.fmt(c),
                 f"{decided_rate(bmf, w):,.0f}"])
    print(rows[-1])

    # 4. scipy RK45, one cell at a time, on a random sample.
    n_scipy = 6 if args.quick else 12
    flat = rng.choice(K * M, n_scipy, replace=False)
    t_sc, agree_sc = 0.0, 0
    for f in flat:
        k, j = divmod(int(f), M)
        d, y0 = cell_inputs(bm, k, j)
        t = time.perf_counter()
        lab, _, _ = basins.scipy_cell(y0, n=8, R0=0.917, delta0=d,
                                      saddle_height=float(bm.saddle_height[k, 0]),
                                      barrier=float(bm.barrier[k, 0]), **KW_SCIPY)
        t_sc += time.perf_counter() - t
        agree_sc += lab == bm.labels[k, 0, j]
    scipy_rate = n_scipy / t_sc
    data["scipy_rk45"] = dict(cells=n_scipy, seconds=t_sc, cells_per_second=scipy_rate,
                              labels_agree=int(agree_sc))
    rows.append(["scipy solve_ivp RK45 (NumPy RHS), loop", n_scipy, C.fmt(t_sc), "-",
                 f"{scipy_rate:,.2f}"])
    print(rows[-1])

    # 5. Unbatched JAX (diffrax + Event) in a Python loop.
    n_loop = 40 if args.quick else 100
    flat = rng.choice(K * M, n_loop, replace=False)
    ch0 = kj.chain(kj.module(delta0=float(values[0])))
    tc = time.perf_counter()
    jax.block_until_ready(diffrax_cell(ch0, jnp.zeros((1, 4)) + 0.5, jnp.asarray(0.8),
                                       jnp.asarray(0.1), 1e-6, 1e-8, 1000.0))
    loop_compile = time.perf_counter() - tc
    t_loop, agree_loop = 0.0, 0
    for f in flat:
        k, j = divmod(int(f), M)
        d, y0 = cell_inputs(bm, k, j)
        ch = kj.chain(kj.module(delta0=d))
        t = time.perf_counter()
        lab, _ = jax.block_until_ready(diffrax_cell(
            ch, jnp.asarray(y0)[None], jnp.asarray(bm.saddle_height[k, 0]),
            jnp.asarray(bm.barrier[k, 0]), 1e-6, 1e-8, 1000.0))
        t_loop += time.perf_counter() - t
        agree_loop += int(lab) == bm.labels[k, 0, j]
    loop_rate = n_loop / t_loop
    data["jax_loop"] = dict(cells=n_loop, seconds=t_loop, cells_per_second=loop_rate,
                            compile_s=loop_compile, labels_agree=int(agree_loop))
    rows.append(["unbatched diffrax (+Event), Python loop", n_loop, C.fmt(t_loop),
                 C.fmt(loop_compile), f"{loop_rate:,.0f}"])
    print(rows[-1])

    # 6. Plain vmap of the diffrax solve over the subset (one device).
    Ks = len(sub_k)
    phis = jax.vmap(lambda d, c: kj.min_energy_twist(kj.module(delta0=d), c)[0])(
        jnp.repeat(jnp.asarray(sub_values), M), jnp.tile(jnp.asarray(comps), Ks))
    y0s = jnp.stack([jnp.tile(jnp.asarray(comps), Ks), phis, 0 * phis, 0 * phis], -1)[:, None]
    chs = jax.vmap(lambda d: kj.chain(kj.module(delta0=d)))(jnp.repeat(jnp.asarray(sub_values),
                                                                        M))
    hs = jnp.repeat(jnp.asarray(bm.saddle_height[sub_k, 0]), M)
    es = jnp.repeat(jnp.asarray(bm.barrier[sub_k, 0]), M)
    vm = jax.jit(jax.vmap(lambda ch, y, h, e: diffrax_cell(ch, y, h, e, 1e-6, 1e-8, 1000.0)))
    tc = time.perf_counter()
    jax.block_until_ready(vm(chs, y0s, hs, es))
    vm_compile = time.perf_counter() - tc
    t = time.perf_counter()
    labs, _ = jax.block_until_ready(vm(chs, y0s, hs, es))
    t_vm = time.perf_counter() - t
    vm_rate = float(np.sum(np.asarray(labs) >= 0)) / t_vm
    data["vmap_diffrax"] = dict(cells=Ks * M, seconds=t_vm, compile_s=vm_compile,
                                cells_per_second=vm_rate,
                                labels_agree=float(np.mean(np.asarray(labs).reshape(Ks, M)
                                                           == sub_labels[:, 0])))
    rows.append(["plain vmap(diffrax + Event), one device", Ks * M, C.fmt(t_vm),
                 C.fmt(vm_compile), f"{vm_rate:,.0f}"])
    print(rows[-1])

    # 7. Speed-accuracy on the subset.
    if not args.no_rtol:
        ref = basins.basin_map("delta0", sub_values, comps, integrator=basins.Integrator(
            solver="dopri8", rtol=1e-10, atol=1e-12, t1=1000.0, t_max=1000.0)).labels
        adj = boundary_adjacent(ref[:, 0])[:, None]
        trade = []
        for rtol in (1e-4, 1e-5, 1e-6, 1e-8):
            m, w, c, _, _ = timed_map(sub_values, comps, repeats=1, solver="tsit5", rtol=rtol,
                                      atol=rtol * 1e-2, t1=1000.0, t_max=1000.0)
            wrong = (m.labels != ref) & (m.labels >= 0) & (ref >= 0)
            trade.append(dict(rtol=rtol, misclassified=int(wrong.sum()),
                              misclassified_off_boundary=int((wrong & ~adj).sum()),
                              undecided=int((m.labels < 0).sum()),
                              cells_per_second=decided_rate(m, w)))
            print(trade[-1])
        data["rtol_trade"] = trade

    speed_vs_scipy = rate / scipy_rate
    data["speedup_vs_scipy"] = speed_vs_scipy
    data["speedup_vs_jax_loop"] = rate / loop_rate
    data["speedup_vs_vmap_diffrax"] = rate / vm_rate
    md = ["## Basin-map throughput (one module, float64, Tsit5, rtol 1e-6, t1 = 1000)", "",
          C.md_table(["route", "cells", "solve s", "compile s", "decided cells/s"], rows), "",
          f"- Full map: {bm.num_cells:,} cells in {data['map']['solve_s']:.2f} s solve, "
          f"{data['map']['end_to_end_s']:.2f} s end to end (warm; statics included), "
          f"compile {data['map']['compile_s']:.1f} s (first call "
          f"{data['map']['first_call_s']:.1f} s); "
          f"{100 * data['map']['integrated_fraction']:.0f} % of cells integrated (the rest "
          "are decided at t = 0), mean steps per cell "
          f"{data['map']['mean_steps']:.0f}.",
          "- `basin_map` rows: solve time is the best of 2 warm calls (3 for the full model); "
          "their compile time includes the design statics and initial states of the cells.",
          f"- Speed-up: {speed_vs_scipy:,.0f}× scipy RK45, {rate / loop_rate:,.0f}× the "
          f"unbatched diffrax loop, {rate / vm_rate:,.1f}× plain vmap(diffrax).",
          f"- Label agreement: scipy {agree_sc}/{n_scipy}, diffrax loop {agree_loop}/{n_loop}, "
          f"vmap(diffrax) {100 * data['vmap_diffrax']['labels_agree']:.1f} %, full model vs "
          f"axial {100 * agree:.1f} %.",
          f"- Process CPU time of a warm full-map call {data['map']['cpu_s']:.2f} s "
          f"({data['map']['cells_per_cpu_second']:,.0f} cells per CPU-second, all threads); "
          f"load average during the run {data['map']['load_average'][0]:.1f} on "
          f"{os.cpu_count()} cores (other jobs share the machine: wall-clock rates are lower "
          "bounds).",
          "- Targets: ≥ 10,000 decided cells/s axial, ≥ 1,000 full, ≥ 3,000× scipy, "
          "50,000-cell map < 10 s."]
    if "rtol_trade" in data:
        md += ["", "### Speed-accuracy (subset, against Dopri8 rtol 1e-10)", "",
               C.md_table(["rtol", "misclassified", "of them off a boundary", "undecided",
                           "cells/s"],
                          [[t["rtol"], t["misclassified"], t["misclassified_off_boundary"],
                            t["undecided"], f"{t['cells_per_second']:,.0f}"]
                           for t in data["rtol_trade"]])]
    C.write_results("basin_throughput", "\n".join(md), data)


KW_SCIPY = dict(t1=1000.0, rtol=1e-6, atol=1e-8)

if __name__ == "__main__":
    main()
