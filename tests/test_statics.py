"""Statics: stable states, regions and their boundaries (docs/model.md, "Quasi-static analysis")."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar

from kresling_jax import module
from kresling_jax.statics import (
    energy_landscape,
    region_boundaries,
    second_stress_free_state,
    stability_sweep,
    stable_states,
    well_criterion,
)

N_SWEEP = 60  # avoids δ0 = 67.5° exactly, where the two branches merge (region I)
SWEEP_DEG = (10.0, 85.0)


@jax.jit
def _states_jvp(delta0, R0, t_delta0, t_R0):
    # One compilation serves values (primal, for finite differences) and directional derivatives.
    return jax.jvp(lambda d, r: stable_states(module(delta0=d, R0=r)), (delta0, R0),
                   (t_delta0, t_R0))


def _f64(x):
    return jnp.asarray(x, jnp.float64)  # strong dtype: no retrace for weakly typed floats


def states_at(delta0, R0=0.917):
    return _states_jvp(_f64(delta0), _f64(R0), _f64(0.0), _f64(0.0))[0]


@pytest.fixture(scope="module")
def base():
    return module(n=8, R0=0.917, delta0=math.radians(55.0), r_k=1.0)


@pytest.fixture(scope="module")
def sweep(base):
    values = jnp.radians(jnp.linspace(*SWEEP_DEG, N_SWEEP))
    return values, stability_sweep("delta0", values, base)


@pytest.fixture(scope="module")
def boundaries(base, sweep):
    values, sw = sweep
    return region_boundaries("delta0", values, base, sweep=sw)


def test_sweep_ok_and_shapes(sweep):
    values, sw = sweep
    assert sw.region.shape == (N_SWEEP,)
    assert bool(jnp.all(sw.ok))
    np.testing.assert_allclose(sw.extended_height, 1.0, atol=1e-12)
    np.testing.assert_allclose(sw.extended_energy, 0.0, atol=1e-20)
    np.testing.assert_allclose(sw.extended_phi, values, atol=1e-9)
    # Regions are monotone in δ0 for the paper's tote: I, II, III, IV.
    assert np.all(np.diff(np.asarray(sw.region)) >= 0)
    assert set(np.asarray(sw.region).tolist()) == {1, 2, 3, 4}


def test_second_state_matches_closed_form(base, sweep):
    values, sw = sweep
    mods = jax.vmap(lambda d: eqx.tree_at(lambda m: m.delta0, base, d))(values)
    phi2, h2sq = jax.vmap(second_stress_free_state)(mods)
    zero_state = np.asarray(sw.region) >= 3
    np.testing.assert_array_equal(zero_state, np.asarray(h2sq) > 0)
    h = np.asarray(sw.other_height)[zero_state]
    np.testing.assert_allclose(h, np.sqrt(np.asarray(h2sq)[zero_state]), atol=1e-8, rtol=0)
    np.testing.assert_allclose(np.asarray(sw.other_phi)[zero_state],
                               np.asarray(phi2)[zero_state], atol=1e-6)
    assert np.all(np.asarray(sw.other_energy)[zero_state] < 1e-16)
    # Region II: the other state is the flat one, with positive energy and curvature.
    flat = np.asarray(sw.region) == 2
    np.testing.assert_array_equal(np.asarray(sw.other_height)[flat], 0.0)
    assert np.all(np.asarray(sw.flat_stiffness)[flat] > 0)
    assert np.all(np.asarray(sw.other_energy)[flat] > 0)
    # Barriers and compaction ratio are consistent.
    bi = np.asarray(sw.has_other)
    assert np.all(np.asarray(sw.barrier_deploy)[bi] > 0)
    assert np.all(np.asarray(sw.barrier_collapse)[bi] > 0)
    eta = np.asarray(sw.compaction_ratio)
    assert np.all((eta[bi] >= 0) & (eta[bi] < 1)) and np.all(eta[~bi] == 0)
    lo = np.minimum(h, 1.0) / np.maximum(h, 1.0)
    np.testing.assert_allclose(eta[zero_state], lo, rtol=1e-8)


def test_region_boundaries_match_model(boundaries):
    b = boundaries
    assert np.asarray(b.from_region).tolist() == [1, 2, 3]
    assert np.asarray(b.to_region).tolist() == [2, 3, 4]
    found = np.degrees(np.asarray(b.value))
    np.testing.assert_allclose(found, [24.0, 49.5, 67.5], atol=1.0)
    assert np.all(np.degrees(np.asarray(b.width)) < 0.05)


def _flat_curvature_independent(delta0, n=8, R0=0.917):
    return _flat_state_independent(delta0, n, R0)[1]


def _flat_state_independent(delta0, n=8, R0=0.917):
    # E(0) and d²E/dp3² at p3 = 0 from scratch: minimise U(0, φ) over φ, then
    # ∂²U/∂h² = Σ k (1 - L0/L).
    a0 = math.sqrt(1 + 2 * R0**2 * (1 - math.cos(delta0)))
    b0 = math.sqrt(1 + 2 * R0**2 * (1 - math.cos(delta0 + 2 * math.pi / n)))

    def lengths(phi):
        La = np.sqrt(2 * R0**2 * (1 - np.cos(phi)))
        Lb = np.sqrt(2 * R0**2 * (1 - np.cos(phi + 2 * np.pi / n)))
        return La, Lb

    def U(phi):
        La, Lb = lengths(phi)
        return 0.5 * n * ((La - a0) ** 2 + (Lb - b0) ** 2)

    grid = np.linspace(-math.pi, math.pi, 2001)
    start = grid[np.argmin(U(grid))]
    res = minimize_scalar(U, bounds=(start - 0.01, start + 0.01), method="bounded",
                          options=dict(xatol=1e-12))
    La, Lb = lengths(res.x)
    return res.fun, n * ((1 - a0 / La) + (1 - b0 / Lb))


def test_flat_boundary_vs_second_derivative(boundaries):
    flat = brentq(_flat_curvature_independent, math.radians(15), math.radians(35), xtol=1e-12)
    found = float(boundaries.value[0])
    assert abs(found - flat) < 0.5 * float(boundaries.width[0]) + 1e-9
    R0, n = 0.917, 8
    h2_zero = brentq(lambda d: 1 + 2 * R0**2 * (math.cos(math.pi - 2 * math.pi / n - d)
                                               - math.cos(d)), 0.6, 1.1, xtol=1e-14)
    assert abs(float(boundaries.value[1]) - h2_zero) < 0.5 * float(boundaries.width[1]) + 1e-9
    # The flat state's curvature and energy agree with the independent derivation, and the
    # energy is the barrier of a monostable design's criterion.
    d = math.radians(32.0)
    s = states_at(d)
    e_flat, k_flat = _flat_state_independent(d)
    np.testing.assert_allclose(float(s.flat_stiffness), k_flat, rtol=1e-6)
    np.testing.assert_allclose(float(s.flat_energy), e_flat, rtol=1e-9)
    mono = states_at(math.radians(20.0))
    assert not bool(mono.has_other)
    np.testing.assert_allclose(float(well_criterion(module(delta0=math.radians(20.0)),
                                                    mono).barrier),
                               _flat_state_independent(math.radians(20.0))[0], rtol=1e-9)


def test_r0_sweep_boundaries(base):
    b0 = module(delta0=math.radians(53.0))
    values = jnp.linspace(0.6, 1.8, N_SWEEP)
    b = region_boundaries("R0", values, b0)
    assert np.asarray(b.from_region).tolist() == [3, 2]
    assert np.all(np.asarray(b.width) < 0.005)
    # III -> II where the second stress-free state reaches p3 = 0 (closed form).
    d = math.radians(53.0)
    r_star = math.sqrt(-1 / (2 * (math.cos(math.pi - math.pi / 4 - d) - math.cos(d))))
    assert abs(float(b.value[0]) - r_star) < 0.005


def _fields(s):
    return np.array([s.other_height, s.barrier_deploy, s.saddle_height, s.other_energy,
                     s.barrier_collapse])


def _h2_closed_form(d, R0):
    """Region III's other state, the second stress-free state of n = 8: ``h2`` and its first
    and second derivatives in δ0, from h2² = 1 + 2R0²(cos φ2 - cos δ0), φ2 = π - 2π/n - δ0."""
    phi2 = math.pi - math.pi / 4 - d
    h2 = math.sqrt(1 + 2 * R0**2 * (math.cos(phi2) - math.cos(d)))
    dh = R0**2 * (math.sin(phi2) + math.sin(d)) / h2
    d2h = R0**2 * (math.cos(d) - math.cos(phi2)) / h2 - dh**2 / h2
    return h2, dh, d2h


@pytest.mark.parametrize("deg", [40.0, 55.0])
def test_gradients_vs_finite_differences(deg):
    d, R0, eps = math.radians(deg), 0.917, 1e-6
    for td, tr in [(1.0, 0.0), (0.0, 1.0)]:
        _, tangent = _states_jvp(_f64(d), _f64(R0), _f64(td), _f64(tr))
        plus = _fields(states_at(d + eps * td, R0 + eps * tr))
        minus = _fields(states_at(d - eps * td, R0 - eps * tr))
        np.testing.assert_allclose(_fields(tangent), (plus - minus) / (2 * eps), rtol=2e-5,
                                   atol=1e-9)
        if deg == 55.0 and td == 1.0:
            _, dh, _ = _h2_closed_form(d, R0)
            np.testing.assert_allclose(float(tangent.other_height), dh, rtol=1e-7)


def test_second_derivative_matches_closed_form():
    # The states carry their derivatives by the implicit function theorem at each state, a rule
    # that is differentiated in turn: reverse over reverse and forward over forward give the
    # closed form's d²h2/dδ0² (region III at 55°: the other state is the second stress-free
    # state).
    d, R0 = math.radians(55.0), 0.917

    def h(delta0):
        return stable_states(module(delta0=delta0, R0=_f64(R0))).other_height

    _, _, d2h = _h2_closed_form(d, R0)
    for second in (jax.grad(jax.grad(h)), jax.jacfwd(jax.jacfwd(h))):
        np.testing.assert_allclose(float(jax.jit(second)(_f64(d))), d2h, rtol=1e-9)


def test_reverse_mode_over_a_batch_matches_forward_mode():
    # grad∘vmap (what a design optimiser uses) against the finite-difference-checked jvp.
    ds = jnp.radians(jnp.array([40.0, 55.0]))

    def total(ds):
        return jnp.sum(jax.vmap(lambda d: stable_states(module(delta0=d)).barrier_deploy)(ds))

    g = jax.jit(jax.grad(total))(ds)
    for d, gd in zip(ds, g):
        _, t = _states_jvp(_f64(d), _f64(0.917), _f64(1.0), _f64(0.0))
        np.testing.assert_allclose(float(gd), float(t.barrier_deploy), rtol=1e-8)


def test_landscape(base):
    heights = jnp.linspace(0.0, 1.5, 7)
    twists = jnp.linspace(-math.pi, math.pi, 9)
    land = energy_landscape(base, heights, twists)
    assert land.shape == (7, 9)
    assert float(energy_landscape(base, jnp.ones(1), base.delta0[None])[0, 0]) < 1e-28
    s = states_at(float(base.delta0))
    e_other = energy_landscape(base, s.other_height[None], s.other_phi[None])[0, 0]
    np.testing.assert_allclose(float(e_other), float(s.other_energy), atol=1e-14)
    with pytest.raises(ValueError, match="heights"):
        energy_landscape(base, jnp.zeros((2, 2)), twists)
    with pytest.raises(ValueError, match="param"):
        stability_sweep("n", jnp.ones(3), base)


@pytest.mark.smoke
def test_cli_stability_json(capsys, tmp_path):
    import json

    from kresling_jax.cli import main

    # 60 designs: the same shapes as the sweep above, so the compiled functions are reused.
    assert main(["stability", "--num", str(N_SWEEP), "--start", "10", "--stop", "85",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["values"]) == N_SWEEP and len(out["region"]) == N_SWEEP
    assert len(out["stable_heights"]) == len(out["energies"]) == len(out["compaction_ratio"])
    assert [(b["from"], b["to"]) for b in out["boundaries"]] == [("I", "II"), ("II", "III"),
                                                                  ("III", "IV")]
    np.testing.assert_allclose([b["value"] for b in out["boundaries"]], [24.0, 49.5, 67.5],
                               atol=1.0)
    assert out["compaction_ratio"][0] is None
    assert out["stable_heights"][0] == [pytest.approx(1.0, abs=1e-12)]
    assert main(["stability", "--num", "1", "--json"]) == 2
    assert "--num" in capsys.readouterr().err


def test_figures(sweep, boundaries):
    from matplotlib.figure import Figure

    from kresling_jax.plotting import plot_compaction, plot_energy_vs_design

    values, sw = sweep
    heights = np.linspace(0.0, 2.0, 5)
    energies = np.outer(np.ones(len(values)), (heights - 1.0) ** 2)  # any (B, H) field
    fig = plot_energy_vs_design(values, heights, energies, sw, "delta0", boundaries)
    assert isinstance(fig, Figure)
    assert isinstance(plot_compaction(values, sw, "delta0"), Figure)


def test_zero_stiffness_point_is_one_boundary(base):
    # A sweep whose grid hits δ* = π/2 - π/n exactly (67.5° for n = 8): one III→IV boundary at
    # δ*, not a sliver of region I between two boundaries 0.003° apart.
    values = jnp.radians(67.5 + 0.25 * (jnp.arange(N_SWEEP) - N_SWEEP // 2))  # one compile
    assert np.any(np.isclose(np.degrees(np.asarray(values)), 67.5))
    b = region_boundaries("delta0", values, base)
    assert np.asarray(b.from_region).tolist() == [3]
    assert np.asarray(b.to_region).tolist() == [4]
    np.testing.assert_allclose(float(b.value[0]), math.pi / 2 - math.pi / 8, atol=1e-12)


def test_one_program_serves_every_height_however_given():
    """Python numbers, NumPy scalars and 0-d arrays of the height (and of a mode's height and
    twist) reach one compiled program each: equinox keeps Python numbers static, so without
    the conversion every height value would compile anew."""
    from kresling_jax import modes, statics
    from kresling_jax.statics import min_energy_twist

    def programs(f):  # traced programs of a jitted function in this process so far
        return f._cached._cache_size()

    mod = module(delta0=math.radians(55.0))
    heights = (0.31, 0.42, np.float64(0.53), jnp.asarray(0.64), 0.75)
    before = programs(statics._path._min_energy_twist)
    twists = [float(min_energy_twist(mod, h)[0]) for h in heights]
    assert programs(statics._path._min_energy_twist) - before <= 1
    # The same numbers as a batch under vmap.
    np.testing.assert_allclose(twists, jax.vmap(lambda h: min_energy_twist(mod, h)[0])(
        jnp.asarray([float(h) for h in heights])), rtol=1e-12)
    before = programs(modes._module_modes)
    for h, phi in ((1.0, mod.delta0), (0.9, 0.8), (np.float64(0.8), jnp.asarray(0.7))):
        modes.module_modes(mod, h, phi)
    assert programs(modes._module_modes) - before <= 1
