"""Design quantities, their gradients, the optimiser and the worked problems.

Cost is compilation: every jitted function below is built once at module level and shared;
finite differences reuse the compiled function that gives the gradient (its `aux` values).
"""

import gc
import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kresling_jax as kj
from kresling_jax import design as kd
from kresling_jax import problems
from kresling_jax.cli import main
from kresling_jax.modes import lowest_frequencies, module_modes
from kresling_jax.optimize import optimize

PARAMS = ("delta0", "R0", "r_k")
COMPRESSION = 0.5


def _static_jac(x):
    """Values ``(Q,)``, Jacobian ``(Q, 3)`` w.r.t. (δ0, R0, r_k) and flags of every static
    quantity; the compiled `design_jacobian` (also behind the CLI) gives the FD values too."""
    dj = kd.design_jacobian(kd.with_params(kj.module(), PARAMS, x), COMPRESSION)
    return dj.value, dj.grad, dj.defined


def _deploy_jac(x, compression):
    mod = kd.with_params(kj.module(), PARAMS, x)
    return kd.deployed_height_jacobian(mod, compression, 20.0, rtol=1e-12, atol=1e-14)


def _fd(fun, x, rel=1e-5):
    x = np.asarray(x, float)
    cols = []
    for i in range(x.size):
        h = rel * max(abs(x[i]), 1.0)
        e = np.zeros_like(x)
        e[i] = h
        cols.append((np.asarray(fun(jnp.asarray(x + e))[0])
                     - np.asarray(fun(jnp.asarray(x - e))[0])) / (2 * h))
    return np.stack(cols, axis=-1)


def _check_fd(jac, fd, names):
    """Every quantity's gradient within 1e-5 of central differences, relative to the gradient's
    norm (entries far below the norm are limited by the FD's round-off, ~1e-7 absolute)."""
    jac, fd = np.atleast_2d(jac), np.atleast_2d(fd)
    for name, g, f in zip(names, jac, fd):
        scale = np.linalg.norm(f)
        if scale < 1e-6:  # zero gradient (the stress-free height is 1), FD round-off only
            assert np.all(np.abs(g) < 1e-6), (name, g)
            continue
        assert np.linalg.norm(g - f) < 1e-5 * scale, (name, g, f)


GENERIC = {
    "III_55deg": (math.radians(55.0), 0.917, 1.0),
    "III_61deg_rk": (math.radians(61.0), 1.1, 1.3),
    "IV_70deg": (math.radians(70.0), 0.8, 0.9),
}


@pytest.mark.parametrize("name", list(GENERIC))
def test_static_gradients_match_central_differences(name):
    x = jnp.asarray(GENERIC[name])
    v, jac, d = _static_jac(x)
    d = np.asarray(d)
    assert np.all(d), dict(zip(kd.STATIC_QUANTITIES, d))
    fd = _fd(lambda y: _static_jac(y), x)
    _check_fd(np.asarray(jac), fd, kd.STATIC_QUANTITIES)
    assert np.all(np.isfinite(np.asarray(jac)))


@pytest.mark.smoke
def test_deployed_height_gradient_through_simulation_matches_central_differences():
    x = jnp.asarray((math.radians(55.0), 0.917, 1.0))
    v, jac, d = _deploy_jac(x, 0.5)
    assert bool(d) and 0.0 < float(v) < 2.0
    fd = _fd(lambda y: _deploy_jac(y, 0.5), x)
    _check_fd(np.asarray(jac)[None], fd[None], ["deployed_height"])


def test_quantities_flagged_not_nan_at_region_boundaries():
    """Region I (no second state), the flat state of region II (tilt-unstable), and the
    zero-stiffness point: undefined quantities are flagged; defined ones have finite
    gradients. No silent NaN."""
    cases = {
        "region_I": (math.radians(30.0), 1.5, 1.0),
        "region_II": (math.radians(45.0), 1.1, 1.0),
        "zero_stiffness": (math.pi / 2 - math.pi / 8, 0.917, 1.0),
    }
    names = list(kd.STATIC_QUANTITIES)
    for case, x in cases.items():
        v, jac, d = (np.asarray(a) for a in _static_jac(jnp.asarray(x)))
        assert np.all(np.isfinite(v[d])), case
        assert np.all(np.isnan(v[~d])), case
        assert np.all(np.isfinite(jac)), case
        flags = dict(zip(names, d))
        if case == "region_I":
            assert not flags["compaction_ratio"] and not flags["energy_barrier_deploy"]
            assert flags["axial_frequency"] and flags["stored_energy"]
        if case == "region_II":
            assert flags["compaction_ratio"] and v[names.index("compaction_ratio")] == 0.0
            assert not flags["off_axis_frequency_other"]
        if case == "zero_stiffness":
            assert not flags["axial_frequency"] and flags["off_axis_frequency"]


def test_quantity_registry_and_validation():
    assert set(kd.STATIC_QUANTITIES) | {"deployed_height"} == set(kd.QUANTITIES)
    mod = kj.module()
    with pytest.raises(ValueError, match="unknown quantity"):
        kd.value_and_grad("nope", mod)
    with pytest.raises(ValueError, match="params"):
        kd.value_and_grad("compaction_ratio", mod, params=("delta0", "n"))
    with pytest.raises(ValueError, match="takes no compression"):
        kd.value_and_grad("compaction_ratio", mod, compression=0.3)
    with pytest.raises(ValueError, match=r"compression must be in \(0, 2\]"):
        kd.value_and_grad("stored_energy", mod, compression=-0.3)


# --------------------------------------------------------------------------------------------
# Worked problems: three starts, one optimum, checked on an independent grid
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def compaction():
    return problems.max_compaction()


@pytest.fixture(scope="module")
def frequency():
    return problems.frequency_ratio()


def _grid_best(fun, d_range, r_range, num):
    """Best feasible objective of `fun(x) -> (f, feasible)` on a ``num x num`` grid."""
    best = (np.inf, None)
    for d in np.linspace(*d_range, num):
        for r in np.linspace(*r_range, num):
            f, ok = fun(d, r)
            if ok and f < best[0]:
                best = (f, (d, r))
    return best


def _assert_same_optimum(res, *, dtol=math.radians(0.01), rtol=1e-4):
    assert bool(np.all(np.asarray(res.converged))), res.message
    assert res.x.shape[0] >= 3
    x = np.asarray(res.x)
    assert np.ptp(x[:, 0]) < dtol and np.ptp(x[:, 1]) < rtol, x
    assert np.ptp(np.asarray(res.objective)) < 1e-7
    assert res.history_x.shape[0] == res.history_objective.shape[0] >= 2


def test_max_compaction_from_three_starts(compaction):
    res = compaction
    _assert_same_optimum(res)
    d, r = np.asarray(res.optimum)
    assert abs(math.degrees(d) - 57.006) < 0.01 and abs(r - 1.2) < 1e-6  # on the R0 bound
    assert np.max(np.asarray(res.constraints)) < 1e-6

    def fun(d, r):
        v, _, ok = (np.asarray(a) for a in _static_jac(jnp.asarray((d, r, 1.0))))
        q = dict(zip(kd.STATIC_QUANTITIES, v))
        ok = dict(zip(kd.STATIC_QUANTITIES, ok))
        feasible = (ok["compaction_ratio"] and q["energy_barrier_deploy"] <= 2e-4
                    and q["stable_height_compressed"] >= 0.05)
        return q["compaction_ratio"], feasible

    f_opt = float(res.objective[res.best])
    # Coarse grid over the whole box, then a fine one around the optimum.
    f_coarse, x_coarse = _grid_best(fun, (math.radians(45), math.radians(66)), (0.6, 1.2), 7)
    assert f_opt <= f_coarse + 1e-9
    f_fine, x_fine = _grid_best(fun, (d - math.radians(0.5), d + math.radians(0.5)),
                                (r - 0.05, r), 6)
    assert f_opt <= f_fine + 1e-9
    assert abs(x_fine[0] - d) <= math.radians(0.3) and abs(x_fine[1] - r) <= 0.011
    # The closed-form/envelope formulation the optimiser used agrees with `stable_states`.
    v, jac, ok = (np.asarray(a) for a in _static_jac(jnp.asarray((d, r, 1.0))))
    q = dict(zip(kd.STATIC_QUANTITIES, v))
    np.testing.assert_allclose(q["compaction_ratio"], f_opt, rtol=1e-9)
    np.testing.assert_allclose(q["energy_barrier_deploy"], 2e-4, rtol=1e-6)


def test_frequency_ratio_from_three_starts(frequency):
    res = frequency
    _assert_same_optimum(res)
    d, r = np.asarray(res.optimum)
    assert abs(math.degrees(d) - 54.2186) < 0.01 and abs(r - 1.3002) < 1e-3
    assert abs(float(res.constraints[res.best, 0])) < 1e-6  # the ratio constraint is active
    names = list(kd.STATIC_QUANTITIES)

    def fun(d, r):
        v, _, ok = (np.asarray(a) for a in _static_jac(jnp.asarray((d, r, 1.0))))
        fa, fo = v[names.index("axial_frequency")], v[names.index("off_axis_frequency")]
        return -fo, bool(ok[names.index("off_axis_frequency")]) and fa / fo <= 0.3

    f_opt = float(res.objective[res.best])
    f_coarse, _ = _grid_best(fun, (math.radians(40), math.radians(66)), (0.6, 1.6), 7)
    assert f_opt <= f_coarse + 1e-9
    f_fine, x_fine = _grid_best(fun, (d - math.radians(1.0), d + math.radians(1.0)),
                                (r - 0.1, r + 0.1), 7)
    assert f_opt <= f_fine + 1e-9
    # The objective is flat along the active ratio constraint: the best grid point lies
    # within a few grid steps of the optimum.
    assert abs(x_fine[0] - d) <= math.radians(1.0) and abs(x_fine[1] - r) <= 0.1


def test_stress_free_frequencies_match_modal_analysis():
    """The Gauss-Newton stiffness at the unstrained state equals `kresling_jax.modes`."""

    @jax.jit
    @jax.vmap
    def both(x):
        mod = kd.with_params(kj.module(), PARAMS, x)
        ax, off, _, _ = kd.stress_free_frequencies(mod)
        ref = lowest_frequencies(module_modes(mod, jnp.ones_like(x[0]), mod.delta0))
        return jnp.stack([ax, off]), jnp.stack(ref)

    xs = jnp.asarray([(math.radians(55.0), 0.917, 1.0), (math.radians(40.0), 1.3, 0.7)])
    fast, ref = both(xs)
    np.testing.assert_allclose(fast, ref, rtol=1e-9)


def test_optimizer_reports_non_convergence_and_validates():
    base = kj.module()
    with pytest.raises(ValueError, match="strictly inside"):
        problems.frequency_ratio(x0=((math.radians(70.0), 1.0),) * 3)
    with pytest.raises(ValueError, match="bounds"):
        optimize(problems.frequency_fn, x0=((1.0, 1.0),), bounds=((1.0, 0.5), (0.5, 2)),
                        base=base, args=jnp.asarray(0.3))
    # One outer iteration cannot tell that the design stopped moving: reported, not thrown.
    res = problems.frequency_ratio(max_outer=1)
    assert not bool(np.any(np.asarray(res.converged)))
    assert "converged" in res.message and res.best == -1
    with pytest.raises(ValueError, match="no start converged"):
        res.optimum


def test_chain_deployment_threshold_and_most_robust_design():
    """A 4-module chain (δ0 = 64.5°) deploys from initial heights just above the threshold and
    not just below; the most robust δ0 (smallest threshold) from three brackets agrees with a
    grid of thresholds."""
    opts = dict(bracket=(0.05, 0.99), tol=1e-3)
    res = problems.most_robust_deployment(delta0_tol=math.radians(0.05), **opts)
    assert bool(np.all(np.asarray(res.converged))), res.message
    deg = np.degrees(np.asarray(res.delta0))
    assert np.ptp(deg) < 0.1 and abs(np.mean(deg) - 64.5) < 0.1, deg
    thr = float(np.min(np.asarray(res.threshold)))
    # Four designs: the padded batch size of the search (no new compilation).
    grid = np.radians([64.0, 64.25, 64.5, 64.75])
    g = problems.deploy_threshold(grid, 0.917, **opts)
    assert bool(np.all(np.asarray(g.bracketed)))
    assert thr <= float(np.min(np.asarray(g.threshold))) + 2e-3
    # At the optimum the chain fails 0.02 below the threshold and deploys 0.02 above.
    d = np.full(3, float(res.delta0[int(np.argmin(np.asarray(res.threshold)))]))
    near = problems.deploy_threshold(d, 0.917, bracket=(thr - 0.02, thr + 0.02), tol=0.04)
    assert bool(np.all(np.asarray(near.bracketed)))


# --------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------


def test_cli_grad(capsys, monkeypatch):
    assert main(["grad", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()  # name, description, [unit]
    assert [line.split()[0] for line in lines] == list(kd.QUANTITIES)
    assert all(line.rstrip().endswith("]") for line in lines)
    freezes = []
    with monkeypatch.context() as patch:
        patch.setattr(gc, "freeze", lambda: freezes.append(1))
        assert main(["grad", "compaction_ratio", "--n", "8", "--R0", "0.917", "--delta0",
                     "55", "--json"]) == 0
    assert not freezes  # called with argv: the caller's collector is kept
    out = json.loads(capsys.readouterr().out)
    v, jac, _ = _static_jac(jnp.asarray((math.radians(55.0), 0.917, 1.0)))
    k = kd.STATIC_QUANTITIES.index("compaction_ratio")
    np.testing.assert_allclose(out["value"], float(v[k]), rtol=1e-12)
    np.testing.assert_allclose(out["grad"]["delta0"], float(jac[k, 0]) * math.pi / 180,
                               rtol=1e-9)  # per degree
    np.testing.assert_allclose(out["grad"]["R0"], float(jac[k, 1]), rtol=1e-9)
    assert out["unit"] == "dimensionless"
    assert out["grad_units"] == {"delta0": "per_degree", "R0": "per_unit_R0"}
    # Undefined: a monostable design has no compaction ratio.
    assert main(["grad", "compaction_ratio", "--delta0", "30", "--R0", "1.5", "--json"]) == 2
    assert "undefined" in capsys.readouterr().err
    assert main(["grad", "axial_frequency", "--compression", "0.3", "--json"]) == 2
    assert "no --compression" in capsys.readouterr().err


@pytest.mark.smoke
def test_cli_optimize(tmp_path, capsys, frequency):
    path = tmp_path / "p.toml"
    src = (Path(__file__).parents[1] / "examples" / "frequency_ratio.toml").read_text()
    path.write_text(src)
    assert main(["optimize", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["converged"] and out["history_length"] >= 2
    (c,) = out["constraints"]  # the frequency ratio, in its own terms
    assert c["name"] == "frequency_ratio" and c["relation"] == "<=" and c["bound"] == 0.3
    np.testing.assert_allclose(c["value"], (c["g"] + 1.0) * 0.3, rtol=1e-12)
    assert c["satisfied"] and c["value"] <= 0.3 + 1e-6
    for p, b in out["bounds"].items():
        assert b["lower"] <= out["optimum"][p] <= b["upper"]
        assert (b["at_bound"] is not None) == (p in out["on_bound"])
    np.testing.assert_allclose(out["optimum"]["delta0"], math.degrees(frequency.optimum[0]),
                               atol=1e-6)
    path.write_text(src + "\nratio_maxx = 0.2\n")
    assert main(["optimize", str(path), "--json"]) == 2
    assert "'ratio_maxx'" in capsys.readouterr().err
