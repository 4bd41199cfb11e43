"""Linear modes (docs/model.md, "Modal analysis")."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from kresling_jax import chain, module
from kresling_jax.modes import (
    axisymmetric_coords,
    chain_modes,
    coordinate_energy,
    lowest_frequencies,
    mass_matrix,
    modal_sweep,
    module_modes,
)
from kresling_jax.statics import stability_sweep

AXIAL = np.array([2, 3])
OFF = np.array([0, 1, 4, 5])
SWEEP = jnp.radians(jnp.linspace(10.0, 85.0, 60))  # the statics tests' sweep (shared jit)
K55 = 35  # SWEEP[35] = 54.5°, region III
_modes_jit = jax.jit(module_modes)


def modes_at(mod, h, phi):
    # Strongly typed float64 arguments: one compilation for every call.
    f = lambda x: jnp.asarray(x, jnp.float64)  # noqa: E731
    return _modes_jit(mod, f(h), f(phi))


@pytest.fixture(scope="module")
def sweep():
    return stability_sweep("delta0", SWEEP, module())


@pytest.fixture(scope="module")
def mod():
    return module(n=8, R0=0.917, delta0=SWEEP[K55])


@pytest.fixture(scope="module")
def other(sweep):
    return jax.tree_util.tree_map(lambda x: x[K55], sweep)


def _fd_hessian(f, x, eps=1e-4):
    x = np.asarray(x, float)
    d = x.size
    H = np.zeros((d, d))
    for i in range(d):
        for j in range(i, d):
            ei, ej = np.eye(d)[i] * eps, np.eye(d)[j] * eps
            H[i, j] = H[j, i] = (f(x + ei + ej) - f(x + ei - ej) - f(x - ei + ej)
                                 + f(x - ei - ej)) / (4 * eps**2)
    return H


def test_frequencies_vs_finite_difference_hessian(mod):
    ch = chain(mod)
    coords = axisymmetric_coords(jnp.ones(1), mod.delta0[None])
    energy = jax.jit(lambda q: coordinate_energy(ch, q.reshape(1, 6)))
    H = _fd_hessian(lambda q: float(energy(jnp.asarray(q))), np.asarray(coords).ravel())
    modes = modes_at(mod, 1.0, mod.delta0)
    np.testing.assert_allclose(modes.stiffness, H, atol=2e-6)
    lam = scipy.linalg.eigh(H, np.asarray(modes.mass), eigvals_only=True)
    np.testing.assert_allclose(modes.frequencies, np.sqrt(lam), rtol=1e-5)
    assert float(modes.residual) < 1e-12 and bool(modes.stable)
    # Mass-normalised shapes.
    x = np.asarray(modes.shapes)
    np.testing.assert_allclose(x.T @ np.asarray(modes.mass) @ x, np.eye(6), atol=1e-12)


def test_mass_matrix_order():
    ch = chain(module())
    coords = axisymmetric_coords(jnp.array([0.7]), jnp.array([1.3]))  # any twist, β = 0
    i0 = float(ch.mass) * float(ch.R0) ** 2 / 4
    np.testing.assert_allclose(mass_matrix(ch, coords), np.diag([1, 1, 1, 2 * i0, i0, i0]),
                               atol=1e-14)


@pytest.mark.parametrize("branch", ["extended", "other"])
def test_axial_off_axis_decoupling_and_degeneracy(mod, other, branch):
    h, phi = ((1.0, mod.delta0) if branch == "extended"
              else (other.other_height, other.other_phi))
    modes = modes_at(mod, h, phi)
    K = np.asarray(modes.stiffness)
    np.testing.assert_allclose(K[np.ix_(AXIAL, OFF)], 0.0, atol=1e-12)
    assert float(modes.residual) < 1e-9
    w = np.asarray(modes.axial_weight)
    assert np.sum(modes.is_axial) == 2
    np.testing.assert_allclose(np.minimum(w, 1 - w), 0.0, atol=1e-12)
    off = np.sort(np.asarray(modes.frequencies)[~np.asarray(modes.is_axial)])
    np.testing.assert_allclose(off[0], off[1], rtol=1e-9)
    np.testing.assert_allclose(off[2], off[3], rtol=1e-9)
    axial, lowest_off = lowest_frequencies(modes)
    np.testing.assert_allclose(lowest_off, off[0], rtol=1e-12)
    assert float(axial) > 0


def test_chain_modes_two_modules():
    ch = chain(module(delta0=math.radians(55.0)), num_modules=2)
    d = float(ch.delta0[0])
    coords = axisymmetric_coords(jnp.array([1.0, 2.0]), jnp.array([d, 2 * d]))
    modes = jax.jit(chain_modes)(ch, coords)
    assert modes.frequencies.shape == (12,)
    assert int(np.sum(modes.is_axial)) == 4 and bool(modes.stable)
    off = np.sort(np.asarray(modes.frequencies)[~np.asarray(modes.is_axial)])
    np.testing.assert_allclose(off[0::2], off[1::2], rtol=1e-9)
    with pytest.raises(ValueError, match="coords"):
        chain_modes(ch, coords[:1])


def test_modal_sweep_branches(sweep):
    base, values, states = module(), SWEEP, sweep
    ms = modal_sweep("delta0", values, base, states)
    assert bool(jnp.all(ms.valid_A)) and bool(jnp.all(ms.stable_A))
    np.testing.assert_array_equal(ms.valid_B, states.has_other & states.ok)
    assert np.all(np.isnan(np.asarray(ms.axial_B)[~np.asarray(ms.valid_B)]))
    zero_state = np.asarray(states.region) >= 3
    assert np.all(np.asarray(ms.stable_B)[zero_state])
    assert np.all(np.isfinite(np.asarray(ms.off_axis_B)[zero_state]))
    # The flat state (region II) is unstable to tilting in the bare truss model.
    flat = np.asarray(states.region) == 2
    assert not np.any(np.asarray(ms.stable_B)[flat])
    assert np.all(np.isnan(np.asarray(ms.off_axis_B)[flat]))
    assert np.all(np.asarray(ms.axial_B)[flat] > 0)
    with pytest.raises(ValueError, match="states"):
        modal_sweep("delta0", values[:3], base, states)


@pytest.mark.smoke
def test_cli_modal_json(capsys):
    import json

    from kresling_jax.cli import main

    assert main(["modal", "--num", "60", "--start", "10", "--stop", "85", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["values"]) == 60
    assert set(out["A"]) >= {"axial", "off_axis"} and set(out["B"]) >= {"axial", "off_axis"}
    assert all(f is not None and f > 0 for f in out["A"]["axial"])
    assert out["B"]["axial"][0] is None  # region I: no other state
    assert out["B"]["off_axis"][-1] is not None  # region IV


def test_modal_figure(sweep):
    from matplotlib.figure import Figure

    from kresling_jax.plotting import plot_modal

    ms = modal_sweep("delta0", SWEEP, module(), sweep)
    assert isinstance(plot_modal(ms, "delta0", sweep), Figure)
