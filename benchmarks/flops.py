"""Closeness to the limit: FLOPs of one right-hand-side evaluation, achieved FLOP/s, where the
time goes.

1. **FLOP count** of one evaluation of `full_vector_field` (N = 1 and 4 modules) and
   `axial_vector_field` (N = 4): XLA's `cost_analysis()` of the compiled function, and a hand
   count of the explicit-force formulation (`numpy_reference.py`, the minimum work the physics
   needs).
2. **Machine peak**: a 2048² float64 matmul (BLAS-class code) and a fused elementwise kernel of
   64 chained multiply-adds per element over 2²⁰ float64 (the best case for code like a vector
   field), both with XLA on all cores, and per core.
3. **Where the time goes** (float64, fig10a chain, N = 4), time per RHS evaluation:
   - a jitted call from Python (dispatch + one evaluation),
   - 2,000 chained evaluations inside one `lax.fori_loop` (no dispatch: the bare vector field,
     latency-bound),
   - a batch of 4,096 states under `vmap` (throughput-bound),
   - inside diffrax: one Tsit5 trajectory (rtol 1e-8, t1 = 150), run time / (6 × steps),
   - inside diffrax under `vmap` (256 trajectories of one module, axial): time / cell-step / 6,
   plus the cost of an empty jitted call (pure dispatch).

    python benchmarks/flops.py [--quick]
"""

from __future__ import annotations

import argparse
import time

import _common as C  # noqa: I001  (sets jax_enable_x64 first)
import jax
import jax.numpy as jnp
import numpy as np

import kresling_jax as kj
from kresling_jax import dynamics, scenes


def xla_flops(fn, *args):
    c = jax.jit(fn).lower(*args).compile()
    ca = c.cost_analysis()
    if isinstance(ca, (list, tuple)):
        ca = ca[0]
    return float(ca.get("flops", float("nan"))), float(ca.get("transcendentals", 0.0))


def hand_count_full(n, N):
    """FLOPs of the explicit-force right-hand side of `numpy_reference.py` (sqrt, division
    count as one; contact inactive, so only its distance test is counted)."""
    per_node = 15 + 3 + 9 + 3  # R b (9 mul + 6 add), + p, ω × arm, + v
    nodes = (N + 1) * n * per_node + (N + 1) * 15  # + ω = R ω_B per panel
    per_truss = (3 + 5 + 1 + 3  # d, L², sqrt, ê
                 + 3 + 5  # relative velocity, rate
                 + 5  # scalar force k (L - L0) + 2 c rate
                 + 3  # force vector
                 + 2 * (9 + 3) + 6)  # torques on both panels (cross + accumulate) and forces
    trusses = N * 2 * n * per_truss
    contact = N * 2 * n * (5 + 1)  # two plane distances per node pair and the relu test
    newton_euler = N * (15 + 9 + 3 + 3 + 3 + 16 + 3)  # Rᵀ τ, ω × Iω, ω̇, q̇, v̇
    return nodes + trusses + contact + newton_euler


def hand_count_axial(n, N):
    """FLOPs of a closed-form axial right-hand side: per module two lengths and their
    derivatives in (h, φ), forces and damping of both truss families (all n alike)."""
    per_module = 2 * (4 + 6 + 1) + 2 * 12 + 2 * 10 + 10  # lengths, gradients, damping, sum
    return N * per_module + N * 4


def bench(fn, *args, repeats=5):
    c = jax.jit(fn).lower(*args).compile()
    C.block(c(*args))
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        C.block(c(*args))
        times.append(time.perf_counter() - t)
    return float(np.median(times)), c


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    quick = args.quick
    print(C.device_line(), flush=True)
    cores = C.device_info()["cpu_count"] or 1
    t_start = time.perf_counter()

    # --- machine peak -----------------------------------------------------------------------
    n_mm = 1024 if quick else 2048
    a = jnp.asarray(np.random.default_rng(0).standard_normal((n_mm, n_mm)))
    t_mm, _ = bench(lambda a: a @ a, a, repeats=3)
    peak_mm = 2 * n_mm**3 / t_mm

    x = jnp.linspace(0.0, 1.0, 2**20)

    def fma_chain(x):
        for _ in range(64):
            x = x * 0.999999 + 1e-7
        return x

    t_el, _ = bench(fma_chain, x)
    peak_el = 2 * 64 * x.size / t_el

    # --- FLOP counts -------------------------------------------------------------------------
    sc4 = scenes.get_scene("fig10a")
    ch4 = sc4.chain
    y4 = scenes.initial_state(sc4, "full")
    ya4 = scenes.initial_state(sc4, "axial")
    sc1 = scenes.get_scene("single55")
    ch1, y1 = sc1.chain, scenes.initial_state(sc1, "full")
    f_full, f_ax = dynamics.full_vector_field, dynamics.axial_vector_field
    t0 = jnp.zeros(())
    counts = {
        "full N=1": (xla_flops(f_full, t0, y1, ch1), hand_count_full(8, 1)),
        "full N=4": (xla_flops(f_full, t0, y4, ch4), hand_count_full(8, 4)),
        "axial N=4": (xla_flops(f_ax, t0, ya4, ch4), hand_count_axial(8, 4)),
    }

    # --- where the time goes -----------------------------------------------------------------
    empty_s, empty_c = bench(lambda y: y, y4, repeats=50)
    reps = 200

    def dispatch_loop(c, *a):
        c(*a)
        t = time.perf_counter()
        for _ in range(reps):
            out = c(*a)
        C.block(out)
        return (time.perf_counter() - t) / reps

    empty_call = dispatch_loop(empty_c, y4)
    _, rhs_c = bench(f_full, t0, y4, ch4)
    call_full = dispatch_loop(rhs_c, t0, y4, ch4)
    _, rhs_ca = bench(f_ax, t0, ya4, ch4)
    call_ax = dispatch_loop(rhs_ca, t0, ya4, ch4)

    K = 2000

    def chained(f):
        def run(y, ch):
            return jax.lax.fori_loop(0, K, lambda i, y: y + 1e-9 * f(t0, y, ch), y)
        return run

    loop_full = bench(chained(f_full), y4, ch4, repeats=3)[0] / K
    loop_ax = bench(chained(f_ax), ya4, ch4, repeats=3)[0] / K

    B = 1024 if quick else 4096
    KB = 10
    ys = jnp.broadcast_to(y4, (B, *y4.shape)) * (1 + 1e-3 * jnp.arange(B))[:, None, None]
    ysa = jnp.broadcast_to(ya4, (B, *ya4.shape)) * (1 + 1e-3 * jnp.arange(B))[:, None, None]

    def batched(f):
        def run(ys, ch):
            g = jax.vmap(lambda y: f(t0, y, ch))
            return jax.lax.fori_loop(0, KB, lambda i, ys: ys + 1e-9 * g(ys), ys)
        return run

    vmap_full = bench(batched(f_full), ys, ch4, repeats=3)[0] / (KB * B)
    vmap_ax = bench(batched(f_ax), ysa, ch4, repeats=3)[0] / (KB * B)

    t1 = 50.0 if quick else 150.0
    solver_rows = {}
    for model, y0 in (("full", y4), ("axial", ya4)):
        def sim(ch, y0, model=model):
            s = kj.simulate(ch, y0, t1, model=model, rtol=1e-8, atol=1e-10, max_steps=100_000)
            return s.y_final, s.num_steps
        med, c = bench(sim, ch4, y0, repeats=3)
        steps = int(c(ch4, y0)[1])
        solver_rows[model] = dict(run_s=med, steps=steps, per_eval=med / (6 * steps + 1))

    # Batched trajectories under vmap (one module, axial).
    mod = kj.module(delta0=float(ch4.delta0[0]))
    ch1m = kj.chain(mod, num_modules=1)
    Bt = 256
    comps = jnp.linspace(0.2, 0.8, Bt)
    phi = jax.vmap(lambda h: kj.min_energy_twist(mod, h)[0])(comps)
    yb = jnp.stack([comps, phi, jnp.zeros(Bt), jnp.zeros(Bt)], -1)[:, None, :]

    def vsim(ch, yb):
        s = jax.vmap(lambda y: kj.simulate(ch, y, 20.0, model="axial", rtol=1e-6, atol=1e-8,
                                           max_steps=100_000))(yb)
        return s.y_final, s.num_steps
    vmed, vc = bench(vsim, ch1m, yb, repeats=3)
    vsteps = np.asarray(vc(ch1m, yb)[1])
    # The batched loop runs max(steps) iterations over all lanes.
    vm_eval = vmed / (6 * int(vsteps.max()) * Bt)
    ax1_vmap = bench(batched(f_ax), jnp.broadcast_to(yb, (Bt, 1, 4)) + 0.0, ch1m,
                     repeats=3)[0] / (KB * Bt)
    ax1_flops = xla_flops(f_ax, t0, yb[0], ch1m)[0]

    fl_full4 = counts["full N=4"][0][0]
    fl_ax4 = counts["axial N=4"][0][0]
    hand_full4 = counts["full N=4"][1]
    peak_core = peak_el / cores

    def gf(flops, sec):
        return flops / sec / 1e9

    md = ["# FLOPs, achieved FLOP/s and where the time goes\n"]
    md.append("## Machine peak (measured, float64)\n")
    md.append(C.md_table(["kernel", "GFLOP/s (all cores)", f"GFLOP/s per core ({cores} cores)"],
                         [[f"matmul {n_mm}²", peak_mm / 1e9, peak_mm / 1e9 / cores],
                          ["fused elementwise, 64 FMA/element", peak_el / 1e9, peak_core / 1e9]]))
    md.append("\n## FLOPs of one right-hand-side evaluation\n")
    md.append(C.md_table(["vector field", "XLA cost_analysis flops", "transcendentals",
                          "hand count (explicit forces)", "XLA / hand"],
                         [[k, v[0][0], v[0][1], v[1], v[0][0] / v[1]] for k, v in counts.items()]))
    md.append("\n## Time per right-hand-side evaluation (fig10a chain, N = 4, float64)\n")
    rows = [
        ["empty jitted call (dispatch only)", "–", empty_call * 1e6, None, None],
        ["full: jitted call from Python", "dispatch + 1 eval", call_full * 1e6,
         gf(fl_full4, call_full), gf(fl_full4, call_full) / (peak_core / 1e9)],
        ["full: chained in fori_loop", "latency-bound", loop_full * 1e6, gf(fl_full4, loop_full),
         gf(fl_full4, loop_full) / (peak_core / 1e9)],
        [f"full: vmap over {B} states", "throughput-bound", vmap_full * 1e6,
         gf(fl_full4, vmap_full), gf(fl_full4, vmap_full) / (peak_core / 1e9)],
        ["full: inside diffrax Tsit5 (per eval)", f"{solver_rows['full']['steps']} steps",
         solver_rows["full"]["per_eval"] * 1e6, gf(fl_full4, solver_rows["full"]["per_eval"]),
         gf(fl_full4, solver_rows["full"]["per_eval"]) / (peak_core / 1e9)],
        ["axial: jitted call from Python", "dispatch + 1 eval", call_ax * 1e6, gf(fl_ax4, call_ax),
         None],
        ["axial: chained in fori_loop", "latency-bound", loop_ax * 1e6, gf(fl_ax4, loop_ax),
         gf(fl_ax4, loop_ax) / (peak_core / 1e9)],
        [f"axial: vmap over {B} states", "throughput-bound", vmap_ax * 1e6, gf(fl_ax4, vmap_ax),
         gf(fl_ax4, vmap_ax) / (peak_core / 1e9)],
        ["axial: inside diffrax Tsit5 (per eval)", f"{solver_rows['axial']['steps']} steps",
         solver_rows["axial"]["per_eval"] * 1e6, gf(fl_ax4, solver_rows["axial"]["per_eval"]),
         gf(fl_ax4, solver_rows["axial"]["per_eval"]) / (peak_core / 1e9)],
        [f"axial N=1: vmap over {Bt} states", "throughput-bound", ax1_vmap * 1e6,
         gf(ax1_flops, ax1_vmap), gf(ax1_flops, ax1_vmap) / (peak_core / 1e9)],
        [f"axial N=1: vmap(simulate) of {Bt} cells (per lane-eval)",
         f"max {int(vsteps.max())} / mean {vsteps.mean():.0f} steps", vm_eval * 1e6,
         gf(ax1_flops, vm_eval), gf(ax1_flops, vm_eval) / (peak_core / 1e9)],
    ]
    md.append(C.md_table(["what", "regime", "µs per eval", "GFLOP/s (XLA flops)",
                          "fraction of elementwise peak per core"], rows))
    bound_full = fl_full4 / peak_core
    hand_bound = hand_full4 / peak_core
    md.append(
        f"\nFLOP-count bound per core of one full N = 4 evaluation: {bound_full * 1e6:.3f} µs "
        f"(XLA's count) or {hand_bound * 1e6:.3f} µs (hand count) at the fused-elementwise peak "
        f"of {peak_core / 1e9:.2f} GFLOP/s per core. Achieved: {loop_full / bound_full:.0f}× "
        f"the bound chained in a loop, {vmap_full / bound_full:.1f}× batched, "
        f"{solver_rows['full']['per_eval'] / bound_full:.0f}× inside diffrax.")
    md.append(
        f"\nSolver overhead of a single trajectory: per evaluation inside diffrax "
        f"{solver_rows['full']['per_eval'] * 1e6:.1f} µs vs {loop_full * 1e6:.1f} µs bare "
        f"(full), {solver_rows['axial']['per_eval'] * 1e6:.2f} µs vs {loop_ax * 1e6:.2f} µs "
        f"(axial): the remainder is the Runge-Kutta combination, error norm, step-size "
        f"controller, dense-output saving and the while-loop. Under `vmap(simulate)` a "
        f"lane-evaluation costs {vm_eval * 1e6:.3f} µs vs {ax1_vmap * 1e6:.3f} µs for the "
        f"batched bare field: the batched while-loop runs every lane for the slowest lane's "
        f"{int(vsteps.max())} steps (mean {vsteps.mean():.0f}) and carries the solver state of "
        f"all lanes through every iteration. Dispatch of one jitted call: "
        f"{empty_call * 1e6:.1f} µs.")
    md.append(f"\nTotal benchmark time {time.perf_counter() - t_start:.0f} s.")
    data = dict(peak_matmul_flops=peak_mm, peak_elementwise_flops=peak_el, cores=cores,
                counts={k: dict(xla_flops=v[0][0], transcendentals=v[0][1], hand=v[1])
                        for k, v in counts.items()},
                per_eval_s=dict(empty_call=empty_call, call_full=call_full, loop_full=loop_full,
                                vmap_full=vmap_full, diffrax_full=solver_rows["full"]["per_eval"],
                                call_axial=call_ax, loop_axial=loop_ax, vmap_axial=vmap_ax,
                                diffrax_axial=solver_rows["axial"]["per_eval"],
                                vmap_axial_n1=ax1_vmap, vmap_simulate_axial_n1=vm_eval),
                solver=solver_rows, bound_full_s=bound_full, hand_bound_full_s=hand_bound)
    fig = plot(rows, peak_core)
    C.write_results("flops", "\n".join(md), data, fig)


def plot(rows, peak_core):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    labels = [r[0] for r in rows if r[3] is not None]
    vals = [r[3] for r in rows if r[3] is not None]
    ax.barh(range(len(vals)), vals, color="C0")
    ax.axvline(peak_core / 1e9, color="k", ls="--", label="fused-elementwise peak per core")
    ax.set_yticks(range(len(vals)), labels, fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel("achieved GFLOP/s (XLA flop count)")
    ax.legend(fontsize=8)
    ax.invert_yaxis()
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
