"""Scaling: cost vs number of modules for one trajectory, and vs batch size for basin-style
batches.

1. **Modules.** Chains of N = 1, 2, 4, 8, 16, 32 modules (δ0 = 55°, every module at 22.5 %,
   panel contact on, as the paper presets), full and axial model, Tsit5 rtol 1e-8 atol 1e-10,
   float64, t1 = 50: compile time (lower + compile, separately), run time (median of repeats,
   `block_until_ready`), steps, time per step and per step and module, and memory (XLA's
   `memory_analysis` of the compiled program: arguments + outputs + temporaries; and the
   process's peak RSS).
2. **Batch.** `jax.vmap(simulate)` over B initial compressions (0.1 … 0.9) of one module, axial
   model, Tsit5 rtol 1e-6 atol 1e-8, float64, t1 = 20 (final state only), for B = 1 … 65,536
   (--quick: … 1,024): compile and run time, cells per second, memory. With the package's
   dedicated basin path (`kresling_jax.basins.basin_map`, same cells, same solver and
   tolerances and horizon; it stops each cell once its final well is certain, so it does less
   work by design) alongside when it is importable.

    python benchmarks/scaling.py [--quick]
"""

from __future__ import annotations

import argparse
import math
import resource
import time

import _common as C  # noqa: I001  (sets jax_enable_x64 first)
import jax
import jax.numpy as jnp
import numpy as np

import kresling_jax as kj
from kresling_jax import scenes

DELTA0 = math.radians(55.0)


def peak_rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def mem_mb(compiled):
    try:
        m = compiled.memory_analysis()
        tot = (m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes
               - getattr(m, "alias_size_in_bytes", 0))
        return tot / 2**20, m.temp_size_in_bytes / 2**20
    except Exception:
        return float("nan"), float("nan")


def compile_and_time(fn, *args, min_repeats=3, min_total=0.3):
    t = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - t
    mem, temp = mem_mb(compiled)

    def run():
        return C.block(compiled(*args))

    _, med, mn, nrep, out = C.time_call(run, min_repeats=min_repeats, min_total=min_total)
    return dict(compile_s=compile_s, run_s=med, run_min_s=mn, repeats=nrep, mem_mb=mem,
                temp_mb=temp), out


def modules_part(Ns, t1):
    rows = []
    for N in Ns:
        ch = kj.chain(kj.module(delta0=DELTA0), num_modules=N, contact_stiffness=100.0,
                      thickness=0.02)
        sc = scenes.scene(ch, 0.225, t1=t1)
        for model in ("axial", "full"):
            y0 = scenes.initial_state(sc, model)

            def fn(ch, y0, model=model):
                s = kj.simulate(ch, y0, t1, model=model, rtol=1e-8, atol=1e-10,
                                max_steps=1_000_000)
                return s.y_final, s.num_steps

            r, out = compile_and_time(fn, ch, y0)
            steps = int(out[1])
            r.update(N=N, model=model, steps=steps, us_per_step=r["run_s"] / steps * 1e6,
                     us_per_step_module=r["run_s"] / steps / N * 1e6, rss_mb=peak_rss_mb(),
                     device_peak_mb=C.device_peak_mb())
            rows.append(r)
            print(f"  N={N:3d} {model:5s}: compile {r['compile_s']:.1f} s, run "
                  f"{r['run_s'] * 1e3:.1f} ms, {steps} steps, {r['us_per_step']:.1f} µs/step",
                  flush=True)
    return rows


def batch_part(Bs, t1, with_basins=True):
    mod = kj.module(delta0=DELTA0)
    ch = kj.chain(mod, num_modules=1)
    rows = []
    for B in Bs:
        comps = jnp.linspace(0.1, 0.9, B)
        # Initial states: min-energy twist at each compression, at rest (axial model).
        phi = jax.vmap(lambda h: kj.min_energy_twist(mod, h)[0])(comps)
        y0 = jnp.stack([comps, phi, jnp.zeros(B), jnp.zeros(B)], -1)[:, None, :]

        def fn(ch, y0):
            sol = jax.vmap(lambda y: kj.simulate(ch, y, t1, model="axial", rtol=1e-6, atol=1e-8,
                                                 max_steps=100_000))(y0)
            return sol.final_module_heights, sol.num_steps

        r, out = compile_and_time(fn, ch, y0, min_repeats=3 if B <= 4096 else 1,
                                  min_total=0.3 if B <= 4096 else 0.0)
        steps = np.asarray(out[1])
        r.update(engine="vmap(simulate)", B=B, cells_per_s=B / r["run_s"],
                 max_steps=int(steps.max()), mean_steps=float(steps.mean()),
                 us_per_cell_step=r["run_s"] / float(steps.sum()) * 1e6, rss_mb=peak_rss_mb(),
                 device_peak_mb=C.device_peak_mb())
        rows.append(r)
        print(f"  B={B:6d} vmap(simulate): compile {r['compile_s']:.1f} s, run "
              f"{r['run_s'] * 1e3:.1f} ms, {r['cells_per_s']:.0f} cells/s, "
              f"steps max {steps.max()} mean {steps.mean():.0f}", flush=True)
    if with_basins:
        try:
            from kresling_jax import basins
        except ImportError:
            basins = None
        if basins is not None:
            for B in Bs:
                if B < 16:
                    continue
                comps = np.linspace(0.1, 0.9, B)
                kw = dict(integrator=basins.Integrator(rtol=1e-6, atol=1e-8, t1=t1,
                                                       solver="tsit5"), model="axial")
                t = time.perf_counter()
                bm = basins.basin_map("delta0", [DELTA0], comps, **kw)
                first = time.perf_counter() - t
                t = time.perf_counter()
                bm = basins.basin_map("delta0", [DELTA0], comps, **kw)
                second = time.perf_counter() - t
                decided = float(np.mean(bm.decided))
                r = dict(engine="basins.basin_map", B=B, compile_s=bm.compile_time_s,
                         first_call_s=first, run_s=bm.wall_time_s, call_s=second,
                         cells_per_s=B / bm.wall_time_s, decided=decided,
                         mean_steps=float(np.mean(bm.num_steps)),
                         max_steps=int(np.max(bm.num_steps)), rss_mb=peak_rss_mb())
                rows.append(r)
                print(f"  B={B:6d} basin_map: solve {bm.wall_time_s * 1e3:.1f} ms "
                      f"(whole call {second * 1e3:.1f} ms), {r['cells_per_s']:.0f} cells/s, "
                      f"decided {decided:.2f}", flush=True)
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    return run(quick=args.quick)


def run(quick=False):
    Ns = [1, 2, 4, 8] if quick else [1, 2, 4, 8, 16, 32]
    Bs = [1, 16, 256, 1024] if quick else [1, 4, 16, 64, 256, 1024, 4096, 16384, 65536]
    t1_mod, t1_batch = (20.0, 20.0) if quick else (50.0, 20.0)
    print(C.device_line(), flush=True)
    t0 = time.perf_counter()
    mrows = modules_part(Ns, t1_mod)
    brows = batch_part(Bs, t1_batch)

    md = [f"# Scaling (t1 = {t1_mod:g} for chains, {t1_batch:g} for batches)\n",
          "Run time: median of repeats after compilation (`block_until_ready`), shared 2-core "
          "machine. Memory: XLA `memory_analysis` of the compiled program (arguments + outputs "
          "+ temporaries) and the process's peak RSS so far (monotone).\n",
          "## Cost vs number of modules (one trajectory, Tsit5 rtol 1e-8, float64)\n"]
    md.append(C.md_table(
        ["N", "model", "compile s", "run ms", "steps", "µs/step", "µs/step/module",
         "XLA MiB", "peak RSS MiB"],
        [[r["N"], r["model"], r["compile_s"], r["run_s"] * 1e3, r["steps"], r["us_per_step"],
          r["us_per_step_module"], r["mem_mb"], r["rss_mb"]] for r in mrows]))
    md.append("\n## Cost vs batch size (one module, axial, Tsit5 rtol 1e-6, float64)\n")
    md.append(C.md_table(
        ["engine", "B", "compile s", "run ms", "cells/s", "steps mean", "steps max",
         "ns/cell-step", "XLA MiB", "peak RSS MiB"],
        [[r["engine"], r["B"], r["compile_s"], r["run_s"] * 1e3, r["cells_per_s"],
          r.get("mean_steps"), r.get("max_steps"),
          r["us_per_cell_step"] * 1e3 if "us_per_cell_step" in r else None,
          r.get("mem_mb"), r["rss_mb"]] for r in brows]))
    md.append("\n`vmap(simulate)` runs every cell to t1 inside one batched while loop (the loop "
              "runs until the slowest cell ends); `basin_map` (if present) stops each cell as "
              "soon as its final well is certain and refills its lane, so its step counts are "
              "lower by design.")
    md.append(f"\nTotal benchmark time {time.perf_counter() - t0:.0f} s.")
    fig = plot(mrows, brows)
    C.write_results("scaling", "\n".join(md), dict(quick=quick, modules=mrows, batch=brows),
                    fig)


def plot(mrows, brows):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    for model, m in (("axial", "o-"), ("full", "s-")):
        rs = [r for r in mrows if r["model"] == model]
        ax[0].plot([r["N"] for r in rs], [r["run_s"] for r in rs], m, label=f"{model} run")
        ax[0].plot([r["N"] for r in rs], [r["compile_s"] for r in rs], m, alpha=0.4,
                   label=f"{model} compile")
        ax[1].plot([r["N"] for r in rs], [r["us_per_step"] for r in rs], m, label=model)
    for a, yl in ((ax[0], "seconds"), (ax[1], "µs per step")):
        a.set_xscale("log", base=2)
        a.set_yscale("log")
        a.set_xlabel("modules N")
        a.set_ylabel(yl)
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    ax[0].set_title("one trajectory (t1 = 50)")
    ax[1].set_title("cost per step")
    for eng, m in (("vmap(simulate)", "o-"), ("basins.basin_map", "s-")):
        rs = [r for r in brows if r["engine"] == eng]
        if rs:
            ax[2].plot([r["B"] for r in rs], [r["cells_per_s"] for r in rs], m, label=eng)
    ax[2].set_xscale("log")
    ax[2].set_yscale("log")
    ax[2].set_xlabel("batch size (cells)")
    ax[2].set_ylabel("cells per second")
    ax[2].set_title("batch throughput (1 module, axial, t1 = 20)")
    ax[2].grid(alpha=0.3)
    ax[2].legend(fontsize=8)
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
