"""Deployment probability under scatter: zero scatter is the basin map's label, δ0 scatter
agrees with a quadrature of the deterministic labels against the normal density (and so does
its likelihood-ratio gradient), per-truss scatter on the full model agrees sample by sample with
`vmap` of `simulate`, the samples are reproducible, bad scatter is refused.

The shared runs are module-scoped fixtures with small sample counts (JIT compilation dominates);
benchmarks/reliability.py repeats the δ0 check with 20,000 samples.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kresling_jax as kj
from kresling_jax.basins import Integrator, basin_cells, basin_map, design_rows
from kresling_jax.reliability import (
    Scatter,
    Spread,
    deployment_probability,
    sample,
    widened_interval,
    wilson_interval,
)
from kresling_jax.scenes import OUTCOMES, initial_state, outcome_codes, outcome_of, scene

MOD57 = kj.module(delta0=math.radians(57.0))
SD = math.radians(0.5)
INTEGRATOR = Integrator(t1=600.0, rtol=1e-6, atol=1e-8)


def test_wilson_interval_closed_form():
    # Wilson's interval for 0 of n: [0, z²/(n + z²)]; symmetric about 1/2 for n/2 of n.
    z2 = 1.959963984540054**2
    lo, hi = wilson_interval(0, 100)
    assert lo == pytest.approx(0.0, abs=1e-15) and hi == pytest.approx(z2 / (100 + z2))
    lo, hi = wilson_interval(50, 100)
    assert lo + hi == pytest.approx(1.0)
    # The undecided widen it both ways: all failures below, all successes above.
    assert widened_interval(40, 10, 100) == (wilson_interval(40, 100)[0],
                                             wilson_interval(50, 100)[1])


@pytest.fixture(scope="module")
def delta0_map():
    """A 5 × 4 basin map of one module over δ0 × compression."""
    deg = np.array([50.0, 55.0, 57.0, 60.0, 63.0])
    comps = np.array([0.2, 0.4, 0.6, 0.8])
    m = basin_map("delta0", np.radians(deg), comps, base=MOD57,
                  integrator=INTEGRATOR)
    return deg, comps, np.asarray(m.labels)[:, 0, :], np.asarray(m.inverted)[:, 0, :]


def test_zero_scatter_is_the_basin_label(delta0_map):
    deg, comps, labels, inverted = delta0_map
    deployed = (labels == 1) & ~inverted
    assert np.all(labels >= 0)
    assert 0 < deployed.sum() < deployed.size  # both outcomes among the cells
    picks = [(i, j) for i in range(len(deg)) for j in range(len(comps))][1::4]  # 5 cells
    for i, j in picks:
        res = deployment_probability(kj.module(delta0=math.radians(deg[i])), Scatter(), 2,
                                     key=0, compression=comps[j], integrator=INTEGRATOR)
        assert res.model == "axial" and res.num_undecided == 0
        assert res.probability == float(deployed[i, j]), (deg[i], comps[j])
        assert np.all(res.deployed == deployed[i, j])


@pytest.fixture(scope="module")
def delta0_scatter():
    """δ0 = 57° ± 0.5° at compression 0.3: the sampled probability (with its gradient) and the
    quadrature of the deterministic labels over a 0.01° grid (±5 SD) against the normal."""
    res = deployment_probability(MOD57, Scatter(delta0=SD), 1500, key=7, compression=0.3,
                                 grad=True, integrator=INTEGRATOR)
    mu = math.radians(57.0)
    grid = mu + np.radians(np.arange(-2.5, 2.5 + 1e-9, 0.01))
    cells = basin_cells(design_rows(grid.size, delta0=grid), np.full(grid.size, 0.3),
                        integrator=INTEGRATOR)
    labels = np.asarray(cells.labels)
    assert np.all(labels >= 0)
    D = ((labels == 1) & ~np.asarray(cells.inverted)).astype(float)
    w = np.exp(-0.5 * ((grid - mu) / SD) ** 2)
    w /= w.sum()
    P = float(np.sum(D * w))
    dP = float(np.sum(D * w * (grid - mu) / SD**2))  # ∂/∂μ of ∫ D φ_μ
    return res, P, dP


def test_delta0_interval_contains_the_quadrature(delta0_scatter):
    res, P, _ = delta0_scatter
    assert 0.05 < P < 0.95  # a mixed cell: the check has teeth
    lo, hi = res.ci95
    assert lo <= P <= hi, (res, P)
    assert res.num_undecided == 0 and res.num_samples == 1500
    assert res.num_deployed == int(res.deployed.sum())
    assert res.per_module[0] == pytest.approx(res.probability)
    # The samples are δ0's alone: the others sit at their nominal values.
    s = res.samples
    assert np.all(s.compression == 0.3) and np.all(s.factors == 1.0)
    assert np.std(s.delta0) == pytest.approx(SD, rel=0.1)


def test_likelihood_ratio_gradient_matches_the_quadrature(delta0_scatter):
    res, _, dP = delta0_scatter
    g, se = res.gradient.value, res.gradient.stderr
    assert np.isnan(g[1]) and np.isnan(g[2])  # R0 and compression do not scatter
    assert abs(dP) > 5 * se[0]  # a derivative the estimator resolves
    assert abs(g[0] - dP) < 3 * se[0], (g[0], se[0], dP)


def test_per_truss_scatter_full_model_matches_vmap_simulate():
    scatter = Scatter(k_vertical=0.1, k_diagonal=0.1, c_vertical=0.1)
    res = deployment_probability(MOD57, scatter, 6, key=3, compression=0.3,
                                 integrator=Integrator(t1=600.0, rtol=1e-8, atol=1e-10))
    assert res.model == "full" and res.num_undecided == 0
    s = res.samples
    assert np.ptp(s.factors[:, 0]) > 0  # every truss its own factor

    def chain_of(i):
        ch = kj.chain(kj.module(delta0=s.delta0[i, 0], R0=s.R0[i], r_k=s.r_k[i, 0]))
        return eqx.tree_at(lambda c: (c.k_vertical, c.k_diagonal, c.c_vertical, c.c_diagonal),
                           ch, tuple(jnp.asarray(s.factors[i, k]) for k in range(4)))

    chains = [chain_of(i) for i in range(s.num_samples)]
    y0 = jnp.stack([initial_state(scene(ch, float(s.compression[i])), "full")
                    for i, ch in enumerate(chains)])
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *chains)
    t1 = float(np.max(res.cells.t_final)) + 100.0

    @eqx.filter_vmap
    def run(ch, y):
        sol = kj.simulate(ch, y, t1, model="full", max_steps=200_000, rtol=1e-8, atol=1e-10)
        return outcome_codes(outcome_of(ch, sol)[0])

    codes = np.asarray(run(stacked, y0))
    assert np.all(codes != OUTCOMES.index("undecided"))
    assert np.array_equal(codes, res.outcomes), (codes, res.outcomes)


def test_same_key_same_samples_and_prefixes():
    sc = Scatter(delta0=SD, R0=0.01, r_k=Spread(0.1, "lognormal"), compression=0.02,
                 k_vertical=0.05, kick_velocity=(0.0, 0.0, 0.1))
    a = sample(MOD57, sc, 64, jax.random.key(5), compression=0.4, num_modules=2)
    b = sample(MOD57, sc, 64, 5, compression=0.4, num_modules=2)
    c = sample(MOD57, sc, 16, 5, compression=0.4, num_modules=2)
    d = sample(MOD57, sc, 64, 6, compression=0.4, num_modules=2)
    for f in ("delta0", "R0", "r_k", "compression", "factors", "velocity", "omega"):
        x = getattr(a, f)
        assert np.array_equal(x, getattr(b, f)), f
        assert np.array_equal(x[:16], getattr(c, f)), f
    assert not np.array_equal(a.delta0, d.delta0)
    assert a.delta0.shape == (64, 2) and a.factors.shape == (64, 4, 2, 8)
    assert np.all(a.velocity[:, :2] == 0) and np.std(a.velocity[:, 2]) > 0
    # per structure: both modules get the same twist
    e = sample(MOD57, Scatter(delta0=SD, delta0_per_module=False), 8, 5, compression=0.4,
               num_modules=2)
    assert np.array_equal(e.delta0[:, 0], e.delta0[:, 1]) and np.std(e.delta0) > 0


def test_means_sit_at_the_nominal_values():
    n = 20000
    sc = Scatter(r_k=Spread(0.2, "lognormal"), R0=Spread(0.05, "uniform"), delta0=SD)
    s = sample(MOD57, sc, n, 11, compression=0.4)
    for x, mean, sd in ((s.r_k[:, 0], 1.0, 0.2), (s.R0, float(MOD57.R0), 0.05),
                        (s.delta0[:, 0], math.radians(57.0), SD)):
        assert abs(x.mean() - mean) < 4 * sd / math.sqrt(n)
        assert x.std() == pytest.approx(sd, rel=0.05)
    half = math.sqrt(3) * 0.05
    assert s.R0.min() >= float(MOD57.R0) - half and s.R0.max() <= float(MOD57.R0) + half


def test_bad_scatter_is_refused():
    with pytest.raises(ValueError, match="sd must be finite and >= 0"):
        Scatter(delta0=-0.01)
    with pytest.raises(ValueError, match=r"r_k: a coefficient of variation must be in \[0, 1\)"):
        Scatter(r_k=1.0)
    with pytest.raises(ValueError, match="kind must be one of"):
        Spread(0.1, "cauchy")
    with pytest.raises(ValueError, match="kick standard deviations"):
        Scatter(kick_omega=(0.0, -1.0, 0.0))
    # A normal that can cross the allowed range of the compression (0, 2]: refused until the
    # truncation is stated, then confined to the range.
    wide = Spread(0.5)
    with pytest.raises(ValueError, match=r"compression: a normal .* outside the allowed range"
                       r".*truncate=True"):
        sample(MOD57, Scatter(compression=wide), 4, 0, compression=1.5)
    s = sample(MOD57, Scatter(compression=Spread(0.5, truncate=True)), 4000, 0, compression=1.5)
    assert np.all((s.compression > 0) & (s.compression <= 2.0)) and s.compression.max() > 1.9
    # A factor's normal with CV 0.3 crosses zero (mass ~3e-4); its lognormal never does.
    with pytest.raises(ValueError, match="k_vertical"):
        sample(MOD57, Scatter(k_vertical=0.3), 4, 0, compression=0.4)
    sample(MOD57, Scatter(k_vertical=Spread(0.3, "lognormal")), 4, 0, compression=0.4)
    # δ0 near 0: a uniform crossing 0 is refused.
    with pytest.raises(ValueError, match="delta0: a uniform"):
        sample(kj.module(delta0=0.01), Scatter(delta0=Spread(0.02, "uniform")), 4, 0,
               compression=0.4)
    with pytest.raises(ValueError, match="compression="):
        sample(MOD57, Scatter(), 4, 0)
    with pytest.raises(ValueError, match="num_samples"):
        deployment_probability(MOD57, Scatter(), 0, 0, compression=0.4)
    with pytest.raises(ValueError, match="model 'axial' needs"):
        deployment_probability(MOD57, Scatter(k_vertical=0.05), 4, 0, compression=0.4,
                               model="axial")


@pytest.mark.smoke
def test_cli_json_npz_and_figure(tmp_path, capsys):
    import json

    from kresling_jax import _io
    from kresling_jax.cli import main

    out = tmp_path / "rel"
    argv = ["reliability", "--delta0", "57", "--compression", "0.3", "--delta0-sd", "0.5",
            "--compression-sd", "0.005", "--samples", "40", "--seed", "3", "--grad", "--json",
            "--out", str(out)]
    assert main(argv) == 0
    got = json.loads(capsys.readouterr().out)
    for k in ("probability", "ci95", "num_samples", "num_deployed", "num_undecided",
              "per_module", "model", "seconds", "grad", "grad_stderr"):
        assert k in got, k
    assert got["num_samples"] == 40 and got["model"] == "axial"
    assert got["ci95"][0] <= got["probability"] <= got["ci95"][1]
    assert got["probability"] == got["num_deployed"] / 40 == got["per_module"][0]
    assert got["grad"]["R0"] is None and got["grad_stderr"]["delta0"] > 0
    # The same samples as the Python API's (degrees at the CLI, radians there).
    res = deployment_probability(MOD57, Scatter(delta0=SD, compression=0.005), 40, key=3,
                                 compression=0.3, grad=True)
    assert res.num_deployed == got["num_deployed"]
    assert got["grad"]["delta0"] == pytest.approx(res.gradient.value[0] * math.pi / 180)
    with np.load(out / "reliability.npz") as z:
        assert np.allclose(z["delta0_deg"], np.degrees(res.samples.delta0))
        assert np.array_equal(z["deployed"], res.deployed)
    meta = _io.load_metadata(out / "reliability.npz")
    assert "outcomes" in meta["units"] and meta["summary"]["num_samples"] == 40
    assert (out / "reliability.png").stat().st_size > 0
    assert got["units"] == "nondimensional" and got["field_units"]["grad.R0"] == "per h0"
    # In physical units (h0 = 50 mm, the radius given in mm): the same samples and outcomes,
    # the release height in mm and the gradients per mm.
    si = ["--units", "length_mm=50,stiffness_N_per_m=200,mass_g=2", "--radius-mm", "45.85"]
    assert main([a for a in argv if a not in ("--out", str(out))] + si) == 0
    phys = json.loads(capsys.readouterr().out)
    assert phys["num_deployed"] == got["num_deployed"] and phys["compression"] == 0.3 * 50
    assert phys["grad"]["delta0"] == pytest.approx(got["grad"]["delta0"], rel=1e-12)
    assert phys["grad_stderr"]["compression"] == pytest.approx(
        got["grad_stderr"]["compression"] / 50, rel=1e-12)
    assert phys["grad"]["compression"] == pytest.approx(got["grad"]["compression"] / 50,
                                                        rel=1e-12)
    assert phys["grad"]["R0"] is None
    # The figure's histogram is over a scattered quantity, never the nominal R0 (whose
    # standard deviation is round-off); its axis in mm where it is a length.
    from kresling_jax.plotting import plot_reliability
    from kresling_jax.units import units

    si = units(50.0, 200.0, 2.0)
    for u in (None, si):
        xlabel = plot_reliability(res, units=u).axes[0].get_xlabel()
        assert "R_0" not in xlabel, xlabel
    assert "(mm)" in plot_reliability(res, quantity="compression", units=si).axes[0].get_xlabel()
    assert phys["field_units"]["compression"] == "mm"
    assert phys["field_units"]["grad.compression"] == "per mm"
    assert phys["units"]["length_mm"] == 50
    # Bad scatter: one line, status 2, before any work.
    assert main(["reliability", "--rk-cv", "1.0", "--json"]) == 2
    assert main(["reliability", "--compression", "1.5", "--compression-sd", "0.5",
                 "--json"]) == 2
    err = capsys.readouterr().err
    assert "--truncate" in err and "--compression-sd" in err


def test_probability_map_without_scatter_is_the_basin_map(delta0_map):
    from kresling_jax.reliability import probability_map

    deg, comps, labels, inverted = delta0_map
    pm = probability_map("delta0", np.radians(deg), comps, Scatter(), 1, 0, base=MOD57,
                         integrator=INTEGRATOR)
    assert pm.probability.shape == labels.shape and pm.model == "axial"
    assert np.array_equal(pm.probability, ((labels == 1) & ~inverted).astype(float))
    assert np.all(pm.ci95[..., 0] <= pm.probability) and np.all(pm.probability <= pm.ci95[..., 1])


def test_reliable_compaction_without_scatter_is_the_lowest_deploying_height(delta0_map):
    from kresling_jax.problems import reliable_compaction

    deg, comps, labels, inverted = delta0_map
    i = int(np.flatnonzero(deg == 57.0)[0])
    deployed = (labels[i] == 1) & ~inverted[i]
    assert deployed.any()
    res = reliable_compaction(Scatter(), base=MOD57, compressions=comps, num_samples=400,
                              integrator=INTEGRATOR)
    assert res.height == comps[deployed].min()
    assert np.array_equal(res.probability, deployed.astype(float))
    with pytest.raises(ValueError, match="num_samples >= 381"):
        reliable_compaction(Scatter(), base=MOD57, num_samples=100)


def test_reliable_compaction_from_a_problem_file(delta0_map, tmp_path, capsys):
    import json

    from kresling_jax.cli import main

    deg, comps, labels, inverted = delta0_map
    i = int(np.flatnonzero(deg == 57.0)[0])
    deployed = (labels[i] == 1) & ~inverted[i]
    path = tmp_path / "p.toml"
    path.write_text('problem = "reliable_compaction"\ndelta0_deg = 57.0\n'
                    f"compressions = {[float(c) for c in comps]}\nnum_samples = 400\n"
                    "t1 = 600.0\n[scatter]\n")  # an empty table: no scatter
    assert main(["optimize", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["converged"] and out["objective"] == comps[deployed].min()
    assert [h["probability"] for h in out["heights"]] == deployed.astype(float).tolist()
    assert out["constraints"][0]["satisfied"] and out["model"] == "axial"
    assert out["field_units"]["optimum.height"] == "fraction of the stress-free height"
    # Too few samples to certify 0.99, and a spread outside its range: one line each, in the
    # file's words, before any work.
    path.write_text('problem = "reliable_compaction"\nnum_samples = 100\n')
    assert main(["optimize", str(path)]) == 2
    path.write_text('problem = "reliable_compaction"\n[scatter]\nrk_cv = 1.5\n')
    assert main(["optimize", str(path)]) == 2
    err = capsys.readouterr().err
    assert "num_samples >= 381" in err and "[scatter]: rk_cv" in err


def test_cli_map_mode(tmp_path, capsys, delta0_map):
    import json

    from kresling_jax.cli import main

    deg, comps, labels, inverted = delta0_map
    out = tmp_path / "map"
    argv = ["reliability", "--param", "delta0", "--start", "55", "--stop", "57", "--num", "2",
            "--compression-start", "0.2", "--compression-stop", "0.4", "--compression-num", "2",
            "--samples", "3", "--t1", "600", "--json", "--out", str(out)]
    assert main(argv) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["values"] == [55.0, 57.0] and got["compressions"] == [0.2, 0.4]
    # No scatter: the deterministic labels of the same cells (rows 55°, 57° of the fixture).
    rows = [int(np.flatnonzero(deg == d)[0]) for d in (55.0, 57.0)]
    expected = ((labels == 1) & ~inverted)[rows][:, :2].astype(float)
    assert np.array_equal(np.array(got["probability"]), expected)
    with np.load(out / "reliability_map.npz") as z:
        assert np.array_equal(z["probability"], expected)
        assert np.array_equal(z["basin_labels"], labels[rows][:, :2])
    assert (out / "reliability_map.png").stat().st_size > 0


def test_sequential_sampling_stops_at_the_half_width():
    # No scatter: every sample alike, so the Wilson interval of 0 (or N) of N, half-width
    # (z²/2) / (N + z²) in closed form, at most 0.05 from N = 35 on: 16 → 32 → 64.
    res = deployment_probability(MOD57, Scatter(), 16, 0, compression=0.8,
                                 integrator=INTEGRATOR, half_width=0.05)
    z2 = 1.959963984540054**2
    assert res.probability in (0.0, 1.0) and res.num_samples == 64
    assert res.half_width == pytest.approx(0.5 * z2 / (64 + z2)) and res.half_width <= 0.05
    capped = deployment_probability(MOD57, Scatter(), 16, 0, compression=0.8,
                                    integrator=INTEGRATOR, half_width=0.05, max_samples=20)
    assert capped.num_samples == 20 and capped.half_width > 0.05


def test_family_factors_fold_into_the_axial_design_as_the_full_model_sees_them():
    # One factor per module and family: axisymmetric, so the axial model runs with r_k times
    # k_diagonal/k_vertical and the energy scaled by k_vertical; the full model, given the same
    # samples as per-truss factors, must agree sample by sample.
    sc = Scatter(delta0=SD, k_vertical=0.1, k_diagonal=0.1, c_vertical=0.1, truss_scope="module")
    kw = dict(compression=0.3, integrator=Integrator(t1=600.0, rtol=1e-8, atol=1e-10))
    axial = deployment_probability(MOD57, sc, 6, 4, **kw)
    full = deployment_probability(MOD57, sc, 6, 4, model="full", **kw)
    assert axial.model == "axial" and full.model == "full"
    assert np.ptp(axial.samples.factors[:, 0, 0, 0]) > 0
    assert np.array_equal(axial.outcomes, full.outcomes)
    assert 0 < axial.num_deployed < 6  # both outcomes among the samples


def test_a_kicked_scene_without_scatter_is_its_run():
    # A scene's chain, release height and off-axis kick of the top panel go to the full model;
    # with no scatter every module's outcome is run_scene's.
    from kresling_jax.scenes import run_scene

    sc = scene(kj.chain(MOD57, contact_stiffness=100.0), 0.3,
               kicks=[dict(panel=1, velocity=(0.0, 0.0, 0.1), omega=(0.0, 0.3, 0.0))])
    res = deployment_probability(sc, Scatter(), 1, 0, integrator=INTEGRATOR)
    run = run_scene(sc, until_decided=True)
    assert res.model == "full" == run.model
    assert [OUTCOMES[k] for k in res.outcomes[0]] == list(run.outcome)
