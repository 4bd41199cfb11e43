"""Deployment probability under scatter (`kresling_jax.reliability`): accuracy against a
quadrature of the deterministic basin labels, samples per second on the axial and the full
model against `vmap(simulate)` of the same samples in the same run, and the interval half-width
against the number of samples.

1. δ0 scatter only, one module released from rest, at (δ0 = 57° ± 0.5°, compression 0.3) and
   (60° ± 0.3°, 0.5): 20,000 samples each (``--quick``: 4,000); the quadrature of the project's
   own labels (`basin_cells`) over a 0.01° grid (±5 SD) against the normal density, and its
   derivative (on that grid and a 0.002° one) against the likelihood-ratio gradient. Warm
   rate = samples / wall time of a second call (sampling, statics, integration and
   classification included).
2. The statics of 2,000 sampled designs: exact per design (`design_statics`) against the
   lattice-and-Newton route of `kresling_jax.reliability`.
3. Full model: per-truss stiffness and damping scatter (CV 5 %) with δ0 ± 0.5°, 2,000 samples
   (``--quick``: 500); `vmap(simulate)` of the first 200 of the same samples (full model, to the
   engine's latest decision time, classified by `scenes.outcome_of`), and on the axial model of
   the first 2,000 δ0 samples of step 1: rates and sample-by-sample agreement.
4. Half-width of the 95 % interval against N from the prefixes of the first δ0 run.

    python benchmarks/reliability.py [--quick]
"""

from __future__ import annotations

import os

if "XLA_FLAGS" not in os.environ:  # before JAX starts: one host device per core
    os.environ["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={os.cpu_count() or 1}"

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402

import _common as C  # noqa: E402,I001  (sets jax_enable_x64)
import equinox as eqx  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import kresling_jax as kj  # noqa: E402
from kresling_jax.basins import Integrator, basin_cells, design_rows  # noqa: E402
from kresling_jax.basins._designs import design_statics  # noqa: E402
from kresling_jax.reliability import (  # noqa: E402
    Scatter,
    deployment_probability,
    wilson_interval,
)
from kresling_jax.reliability._statics import sample_statics  # noqa: E402
from kresling_jax.scenes import initial_state, outcome_codes, outcome_of  # noqa: E402

INTEGRATOR = Integrator(t1=1000.0, rtol=1e-6, atol=1e-8)


def quadrature(delta0_deg: float, sd_deg: float, compression: float,
               step_deg: float = 0.01) -> tuple[float, float]:
    """``P`` and ``∂P/∂δ0`` (per degree) of the deterministic labels over a grid of `step_deg`
    (±5 SD) against the normal density."""
    mu, sd = math.radians(delta0_deg), math.radians(sd_deg)
    grid = mu + np.radians(np.arange(-5 * sd_deg, 5 * sd_deg + 1e-9, step_deg))
    cells = basin_cells(design_rows(grid.size, delta0=grid), np.full(grid.size, compression),
                        integrator=INTEGRATOR)
    lab = np.asarray(cells.labels)
    assert np.all(lab >= 0), "undecided grid cells"
    D = ((lab == 1) & ~np.asarray(cells.inverted)).astype(float)
    w = np.exp(-0.5 * ((grid - mu) / sd) ** 2)
    w /= w.sum()
    return float(np.sum(D * w)), float(np.sum(D * w * (grid - mu) / sd**2)) * math.pi / 180


def axial_point(delta0_deg, sd_deg, comp, S):
    mod = kj.module(delta0=math.radians(delta0_deg))
    sc = Scatter(delta0=math.radians(sd_deg))

    def run():
        return deployment_probability(mod, sc, S, 2026, compression=comp, grad=True,
                                      integrator=INTEGRATOR)

    t = time.perf_counter()
    run()
    first = time.perf_counter() - t
    res = run()
    P, dP_coarse = quadrature(delta0_deg, sd_deg, comp)
    # The derivative weighs every stripe edge by the density there: a 0.01° grid places the
    # edges within ±0.005°, which moves it by several per cent; 0.002° settles it.
    _, dP = quadrature(delta0_deg, sd_deg, comp, 0.002)
    g, se = res.gradient.as_dict(degrees=True)
    return res, dict(delta0_deg=delta0_deg, sd_deg=sd_deg, compression=comp, samples=S,
                     probability=res.probability, ci95=list(res.ci95),
                     undecided=res.num_undecided, quadrature=P,
                     contains=bool(res.ci95[0] <= P <= res.ci95[1]), grad=g["delta0"],
                     grad_stderr=se["delta0"], quadrature_grad=dP,
                     quadrature_grad_001=dP_coarse,
                     grad_z=abs(g["delta0"] - dP) / se["delta0"],
                     grad_rel_error=abs(g["delta0"] - dP) / abs(dP), first_call_s=first,
                     warm_s=res.seconds, samples_per_s=S / res.seconds)


def simulate_outcomes(res, idx, model: str):
    """Outcome codes ``(len(idx), N)`` of `vmap(simulate)` of samples `idx` of `res`, run to
    the engine's latest decision time among them (+ 100), and the wall time of a warm call."""
    scenes = [res.scene(int(i)) for i in idx]
    chains = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[s.chain for s in scenes])
    y0 = jnp.stack([initial_state(s, model) for s in scenes])
    t1 = float(np.max(np.asarray(res.cells.t_final)[idx])) + 100.0

    @eqx.filter_jit
    @eqx.filter_vmap
    def run(ch, y):
        sol = kj.simulate(ch, y, t1, model=model, max_steps=400_000, rtol=1e-6, atol=1e-8)
        return outcome_codes(outcome_of(ch, sol)[0])

    jax.block_until_ready(run(chains, y0))
    t = time.perf_counter()
    codes = np.asarray(jax.block_until_ready(run(chains, y0)))
    return codes, time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    S = 4000 if args.quick else 20000
    S_full = 500 if args.quick else 2000
    load0 = os.getloadavg()
    t_all = time.perf_counter()
    data = dict(device=C.device_info(), quick=args.quick)

    # 1. δ0 scatter against the quadrature.
    points, runs = [], []
    for d0, sd, comp in ((57.0, 0.5, 0.3), (60.0, 0.3, 0.5)):
        res, row = axial_point(d0, sd, comp, S)
        points.append(row)
        runs.append(res)
    data["axial_points"] = points

    # 2. Statics: exact per design against the lattice and Newton.
    rows = np.asarray(runs[0].cells.designs)[:2000]
    design_statics(rows[:8, :4], 8)  # compile
    t = time.perf_counter()
    jax.block_until_ready(design_statics(rows[:, :4], 8))
    exact_s = time.perf_counter() - t
    sample_statics(rows, 8)
    t = time.perf_counter()
    sample_statics(np.asarray(runs[0].cells.designs), 8)
    lattice_s = time.perf_counter() - t
    data["statics"] = dict(exact_per_s=2000 / exact_s, lattice_per_s=S / lattice_s)

    # 3. Full model and vmap(simulate).
    mod = kj.module(delta0=math.radians(57.0))
    full_sc = Scatter(delta0=math.radians(0.5), k_vertical=0.05, k_diagonal=0.05,
                      c_vertical=0.05, c_diagonal=0.05)

    def full_run():
        return deployment_probability(mod, full_sc, S_full, 7, compression=0.3,
                                      integrator=INTEGRATOR)

    t = time.perf_counter()
    full_run()
    full_first = time.perf_counter() - t
    full = full_run()
    n_sim = min(200, S_full)
    idx = np.arange(n_sim)
    codes, sim_s = simulate_outcomes(full, idx, "full")
    n_ax = min(2000, S)
    codes_ax, sim_ax_s = simulate_outcomes(runs[0], np.arange(n_ax), "axial")
    data["full"] = dict(samples=S_full, probability=full.probability, ci95=list(full.ci95),
                        undecided=full.num_undecided, first_call_s=full_first,
                        warm_s=full.seconds, samples_per_s=S_full / full.seconds,
                        vmap_simulate_samples=n_sim, vmap_simulate_s=sim_s,
                        vmap_simulate_per_s=n_sim / sim_s,
                        agree=int(np.sum(np.all(codes == full.outcomes[idx], axis=1))))
    data["axial_vmap_simulate"] = dict(
        samples=n_ax, seconds=sim_ax_s, per_s=n_ax / sim_ax_s,
        agree=int(np.sum(np.all(codes_ax == runs[0].outcomes[:n_ax], axis=1))))

    # 4. Half-width against N (prefixes of the first run: the same key's first N samples).
    data["mean_steps_axial"] = float(np.mean(np.asarray(runs[0].cells.num_steps)))
    data["mean_steps_full"] = float(np.mean(np.asarray(full.cells.num_steps)))
    dep = np.asarray(runs[0].deployed)
    hw = []
    N = 250
    while N <= S:
        lo, hi = wilson_interval(int(dep[:N].sum()), N)
        hw.append(dict(N=N, half_width=0.5 * (hi - lo), scaled=0.5 * (hi - lo) * math.sqrt(N)))
        N *= 2
    if hw[-1]["N"] != S:
        lo, hi = runs[0].ci95
        hw.append(dict(N=S, half_width=0.5 * (hi - lo), scaled=0.5 * (hi - lo) * math.sqrt(S)))
    data["half_width"] = hw
    data["load_average"] = [load0, os.getloadavg()]

    md = ["## Deployment probability under δ0 scatter (one module from rest, axial model, "
          "float64, Tsit5, rtol 1e-6)", "",
          C.md_table(["δ0", "compression", "samples", "P", "95 % interval", "undecided",
                      "quadrature", "contains", "dP/dδ0 (per °)", "± stderr",
                      "quadrature 0.01°", "quadrature 0.002°", "error / stderr",
                      "rel. error", "first call s", "warm s", "samples/s"],
                     [[f"{p['delta0_deg']:g}° ± {p['sd_deg']:g}°", p["compression"],
                       p["samples"], C.fmt(p["probability"], ".4f"),
                       f"[{p['ci95'][0]:.4f}, {p['ci95'][1]:.4f}]", p["undecided"],
                       C.fmt(p["quadrature"], ".4f"), p["contains"], C.fmt(p["grad"], ".4f"),
                       C.fmt(p["grad_stderr"], ".2g"), C.fmt(p["quadrature_grad_001"], ".4f"),
                       C.fmt(p["quadrature_grad"], ".4f"), C.fmt(p["grad_z"], ".2f"),
                       C.fmt(p["grad_rel_error"], ".2f"), C.fmt(p["first_call_s"]),
                       C.fmt(p["warm_s"]), f"{p['samples_per_s']:,.0f}"] for p in points]), "",
          "- Quadrature: the project's own deterministic labels (`basin_cells`) over a 0.01° "
          "grid of ±5 SD against the normal density (P); its derivative weighs them with the "
          "normal's score, on that grid and on a 0.002° one (every stripe edge counts with "
          "the density there, and the coarse grid misplaces edges by up to 0.005°: several "
          "per cent of the derivative). The gradient is the likelihood-ratio estimate with "
          "its standard error (`--grad`), compared with the 0.002° quadrature; relative error "
          "against it.",
          f"- Statics of sampled designs: exact per design {data['statics']['exact_per_s']:,.0f}"
          f" designs/s; lattice and Newton {data['statics']['lattice_per_s']:,.0f} designs/s.",
          "", "## Samples per second against vmap(simulate) of the same samples", "",
          C.md_table(["route", "samples", "warm s", "samples/s", "agreement"], [
              ["deployment_probability, axial (δ0 scatter)", points[0]["samples"],
               C.fmt(points[0]["warm_s"]), f"{points[0]['samples_per_s']:,.0f}", "–"],
              ["vmap(simulate), axial, same samples", n_ax, C.fmt(sim_ax_s),
               f"{n_ax / sim_ax_s:,.0f}", f"{data['axial_vmap_simulate']['agree']}/{n_ax}"],
              ["deployment_probability, full (per-truss CV 5 %, δ0 ± 0.5°)", S_full,
               C.fmt(full.seconds), f"{S_full / full.seconds:,.0f}", "–"],
              ["vmap(simulate), full, same samples", n_sim, C.fmt(sim_s),
               f"{n_sim / sim_s:,.0f}", f"{data['full']['agree']}/{n_sim}"]]), "",
          f"- Full model: P = {full.probability:.4f}, 95 % [{full.ci95[0]:.4f}, "
          f"{full.ci95[1]:.4f}], {full.num_undecided} undecided; first call "
          f"{full_first:.1f} s (compilation). Mean integrator steps per sample: axial "
          f"{data['mean_steps_axial']:.0f}, full {data['mean_steps_full']:.0f} (every sample "
          "is released from rest and integrated to its decision).",
          "- vmap(simulate): one compiled batch to the engine's latest decision time among its "
          "samples (+100), classified by `scenes.outcome_of` at the end; agreement = samples "
          "with every module's outcome equal. Its time excludes compilation; the engine's "
          "warm time includes sampling, statics and the chunk program's cache read.",
          "", "## Interval half-width against the number of samples", "",
          C.md_table(["N", "half-width", "half-width × √N"],
                     [[h["N"], C.fmt(h["half_width"], ".4f"), C.fmt(h["scaled"], ".3f")]
                      for h in hw]), "",
          f"- Prefixes of the first {S:,}-sample run (the same key's first N samples): the "
          "half-width falls as 1/√N (its product with √N stays near 1.96 √(P(1-P))).",
          f"- Load average before the run {load0[0]:.1f}, after {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} cores (other jobs share the machine: rates are lower bounds). "
          f"The run took {time.perf_counter() - t_all:.0f} s."]
    C.write_results("reliability", "\n".join(md), data)


if __name__ == "__main__":
    main()
