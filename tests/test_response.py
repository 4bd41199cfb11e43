"""Frequency response to base motion (docs/model.md, "Frequency response"): the linear
transmissibility peaks at the modal frequencies and tends to 1 at low frequency, its matrices
agree with the closed forms at the stress-free state, the simulated steady state agrees with it
at small amplitude, `kresling response` reports and writes both, and bad input is refused by
name."""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import kresling_jax as kj
from kresling_jax import _io, modes, problems
from kresling_jax import response as kr
from kresling_jax.cli import main
from kresling_jax.cli.optimize import load_problem

DELTA0 = math.radians(55.0)
DAMPING = 0.05  # lightly damped: 5 % of the critical rule's ζ = a0/√n


@pytest.fixture(scope="module")
def light():
    """One module (δ0 = 55°), lightly damped, about its stress-free state (state A)."""
    mod = kj.module(delta0=DELTA0)
    ch = kr.module_chain(mod, damping_scale=DAMPING)
    coords = kr.equilibrium_coords(ch, "A")
    # What `kresling modal` reports for this state: lowest axial and off-axis frequencies of
    # `modes.module_modes` (its `modal_sweep` computes exactly these).
    axial, off = modes.lowest_frequencies(modes.module_modes(mod, 1.0, mod.delta0))
    return mod, ch, coords, kr.linear_system(ch, coords), float(axial), float(off)


def test_transmissibility_peaks_at_the_modal_frequencies(light):
    _, ch, coords, sys, axial, off = light
    for direction, f in (("axial", axial), ("off_axis", off)):
        w = np.linspace(0.9, 1.1, 2001) * f
        tr = kr.transmissibility(ch, coords, w, direction=direction, system=sys)
        assert abs(tr.peak_frequency / f - 1) < 0.01  # measured: 5e-5 axial, 3e-4 off-axis
        assert float(np.max(tr.transmissibility)) > 10  # a sharp, lightly damped resonance
        assert np.any(np.isclose(tr.excited_frequencies(), f, rtol=1e-9))
    # Low frequency: the structure follows its base.
    low = kr.transmissibility(ch, coords, [1e-4, 1e-3], direction="off_axis", system=sys)
    np.testing.assert_allclose(low.transmissibility, 1.0, atol=2e-5)
    low = kr.transmissibility(ch, coords, [1e-4, 1e-3], system=sys)
    np.testing.assert_allclose(low.transmissibility, 1.0, atol=2e-5)
    # Axial base motion of the axisymmetric state moves only p3 and γ.
    X = np.asarray(low.response)
    np.testing.assert_allclose(X[:, [0, 1, 4, 5]], 0.0, atol=1e-12)


def test_linear_system_matches_the_closed_form_at_the_stress_free_state(light):
    mod, ch, coords, sys, _, _ = light
    K, C, M = kr.stress_free_system(mod, damping_scale=DAMPING)
    np.testing.assert_allclose(sys.stiffness, K, atol=1e-12)
    np.testing.assert_allclose(sys.damping, C, atol=1e-12)
    np.testing.assert_allclose(sys.mass, M, atol=1e-14)
    # For r_c = r_k the Rayleigh matrix at the stress-free state is 2ζ K (docs/model.md,
    # "Damping"), so every mode has the damping ratio ζ Ω.
    np.testing.assert_allclose(sys.damping, 2.0 * float(ch.zeta[0]) * K, atol=1e-12)
    assert float(sys.residual) < 1e-12 and bool(sys.stable)
    w = jnp.asarray([0.05, 0.1847, 0.4])
    three = kr.transmissibility(ch, coords, w, system=sys).transmissibility
    np.testing.assert_allclose(kr.stress_free_transmissibility(mod, w, damping_scale=DAMPING),
                               three, rtol=1e-10)
    # Every frequency is computed on its own: a shorter sweep gives the same numbers.
    two = kr.transmissibility(ch, coords, w[:2], system=sys).transmissibility
    assert two.shape == (2,)
    np.testing.assert_allclose(two, three[:2], rtol=1e-13)


def test_simulated_steady_state_agrees_with_the_linear_response_at_small_amplitude(light):
    _, ch, coords, sys, axial, _ = light
    w = np.array([0.5, 0.97, 1.0, 1.5]) * axial
    nl = kr.nonlinear_response(ch, coords, w, 1e-5, cycles=2, measure_cycles=2)
    assert nl.model == "axial" and bool(np.all(nl.ok))
    lin = np.asarray(kr.transmissibility(ch, coords, w, system=sys).transmissibility)
    ratio = np.asarray(nl.amplitude_ratio[0])
    np.testing.assert_allclose(ratio, lin, rtol=0.02)  # measured: 0.2 % at the peak
    assert float(np.max(nl.drift)) < 0.01  # started on the linear orbit: steady at once
    np.testing.assert_allclose(nl.peak_ratio[0], ratio, rtol=0.02)  # hardly any distortion
    # More periods and other tolerances: the same steady state, from the same program (the
    # periods and the tolerances are traced).
    programs = kr._nonlinear._nonlinear._cached._cache_size()
    longer = kr.nonlinear_response(ch, coords, w, 1e-5, cycles=4, measure_cycles=2, rtol=1e-7,
                                   atol=1e-9)
    assert kr._nonlinear._nonlinear._cached._cache_size() == programs and bool(np.all(longer.ok))
    np.testing.assert_allclose(longer.amplitude_ratio[0], lin, rtol=0.02)


@pytest.mark.smoke
def test_cli_response_json_and_files(light, tmp_path, capsys):
    _, _, _, _, axial, _ = light
    out = tmp_path / "resp"
    w = np.array([0.5, 0.97, 1.0, 1.5]) * axial
    args = ["response", "--damping", str(DAMPING), "--freq-start", "0.17", "--freq-stop", "0.2",
            "--num", "301", "--json"]
    assert main(args) == 0
    rep = json.loads(capsys.readouterr().out)
    assert abs(rep["peak"]["frequency"] / axial - 1) < 0.01
    assert rep["natural_frequencies"]["axial"][0] == pytest.approx(axial, rel=1e-9)
    assert len(rep["frequency"]) == len(rep["transmissibility"]) == 301
    # With an amplitude: the simulated ratio next to the linear one, files written.
    args = ["response", "--damping", str(DAMPING), "--freq-start", str(w[0]), "--freq-stop",
            str(w[-1]), "--num", "4", "--amplitude", "1e-5", "--cycles", "2", "--json",
            "--out", str(out)]
    assert main(args) == 0
    rep = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(rep["amplitude_ratio"], rep["transmissibility"], rtol=0.02)
    meta = _io.load_metadata(out / "response.npz")
    assert meta["direction"] == "axial" and meta["amplitude"] == 1e-5
    assert "sqrt(k_a/m)" in meta["units"]["frequency"]
    with np.load(out / "response.npz") as data:
        np.testing.assert_allclose(data["transmissibility"], rep["transmissibility"])
    assert (out / "response.png").stat().st_size > 1000


@pytest.mark.parametrize(
    "extra,match",
    [
        (["--num", "1"], "--num must be"),
        (["--freq-start", "-1"], "--freq-start must be"),
        (["--freq-start", "0.3", "--freq-stop", "0.2"], "--freq-stop must be > --freq-start"),
        (["--damping", "-0.1"], "--damping must be"),
        (["--amplitude", "0"], "--amplitude must be"),
        (["--amplitude", "0.01", "--measure-cycles", "3"], "--measure-cycles must be even"),
    ],
)
def test_cli_response_bad_input(extra, match, capsys):
    assert main(["response", *extra]) == 2
    assert match in capsys.readouterr().err


def test_python_api_bad_input(light):
    _, ch, coords, sys, _, _ = light
    with pytest.raises(ValueError, match="direction must be one of"):
        kr.transmissibility(ch, coords, [0.1], direction="sideways", system=sys)
    with pytest.raises(ValueError, match="frequencies must be"):
        kr.transmissibility(ch, coords, [0.1, -0.2], system=sys)
    with pytest.raises(ValueError, match="not an equilibrium"):
        kr.transmissibility(ch, coords.at[0, 2].set(0.9), [0.1])
    with pytest.raises(ValueError, match="amplitudes must be"):
        kr.nonlinear_response(ch, coords, [0.1], 0.0)
    with pytest.raises(ValueError, match="sweep must be one of"):
        kr.nonlinear_response(ch, coords, [0.1], 0.01, sweep="sideways")
    with pytest.raises(ValueError, match="measure_cycles must be even"):
        kr.nonlinear_response(ch, coords, [0.1], 0.01, measure_cycles=3, cycles=4)
    with pytest.raises(ValueError, match="state must be one of"):
        kr.equilibrium_coords(ch, "C")


def test_isolation_problem_constraint_is_the_transmissibility(tmp_path):
    # The worked problem's constraint is the closed-form transmissibility at the target
    # frequency over its bound; its objective the off-axis frequency with the payload.
    mod = kj.module(delta0=math.radians(62.0), R0=1.2)
    args = tuple(jnp.asarray(v) for v in (0.1, 0.5, 1.0, 1.0))
    target, _, scale, payload = args
    f, g = problems.isolation_fn(mod, args)
    T = kr.stress_free_transmissibility(mod, target, damping_scale=scale,
                                        payload_mass=payload)[0]
    np.testing.assert_allclose(g[0], T / 0.5 - 1.0, rtol=1e-12)
    K, _, M = (np.asarray(a) for a in kr.stress_free_system(mod, damping_scale=scale,
                                                             payload_mass=payload))
    off = np.ix_([0, 1, 4, 5], [0, 1, 4, 5])
    lowest = math.sqrt(scipy.linalg.eigh(K[off], M[off], eigvals_only=True)[0])
    assert -float(f) == pytest.approx(lowest, rel=1e-9)
    # The TOML problem format knows it, and names a wrong key.
    path = tmp_path / "iso.toml"
    path.write_text('problem = "isolation_frequency"\ntarget_frequency = 0.12\n')
    assert load_problem(path)["target_frequency"] == 0.12
    path.write_text('problem = "isolation_frequency"\ntarget_freq = 0.12\n')
    with pytest.raises(ValueError, match="'target_freq'"):
        load_problem(path)
