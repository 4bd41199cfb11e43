"""Simulation of scenes: model choice, the paper's Fig. 9, jit/vmap/grad, failures reported."""

import math
import os
import subprocess
import sys

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kresling_jax as kj
from kresling_jax import scenes

# Equinox's error mode of this process (tests/conftest.py): runtime checks raise, or give NaN.
RAISES = os.environ.get("EQX_ON_ERROR", "raise") == "raise"


@pytest.fixture(scope="module")
def fig10a_both_models():
    sc = scenes.get_scene("fig10a")
    sc = eqx.tree_at(lambda s: s.t1, sc, jnp.asarray(60.0))
    axial = scenes.run_scene(sc, model="auto")
    full = scenes.run_scene(sc, model="full")
    return axial, full


def test_auto_model_choice():
    assert scenes.choose_model(scenes.get_scene("fig10a"))[0] == "axial"
    assert scenes.choose_model(scenes.get_scene("fig12a"))[0] == "full"
    model, why = scenes.choose_model(scenes.get_scene("fig12c"))
    assert model == "full" and "defect" in why
    with pytest.raises(ValueError, match="axisymmetric"):
        scenes.choose_model(scenes.get_scene("fig12b"), "axial")


def test_axisymmetric_scene_stays_on_axis_in_full_model(fig10a_both_models):
    _, full = fig10a_both_models
    assert full.model == "full" and full.solution.ok
    sol = full.solution
    off = jnp.concatenate([sol.positions[..., :2].reshape(-1), sol.euler[..., 1:].reshape(-1)])
    assert float(jnp.max(jnp.abs(off))) < 1e-12


def test_axial_and_full_models_give_the_same_trajectory(fig10a_both_models):
    axial, full = fig10a_both_models
    assert axial.model == "axial"
    # The scene really moves: modules deploy from 22.5 % of their height.
    assert float(jnp.max(axial.solution.module_heights)) > 0.9
    np.testing.assert_allclose(axial.solution.module_heights, full.solution.module_heights,
                               atol=1e-6)
    np.testing.assert_allclose(axial.solution.module_twists, full.solution.module_twists,
                               atol=1e-6)


def test_fig9_deploys_every_module():
    run = scenes.run_scene(scenes.get_scene("fig9"))
    sol = run.solution
    assert sol.status == kj.Status.settled
    assert not bool(jnp.any(sol.inverted))
    assert bool(jnp.all(run.deployed))
    np.testing.assert_allclose(sol.final_module_heights, 1.0, atol=1e-3)
    np.testing.assert_allclose(sol.final_module_twists, math.radians(22.0), atol=1e-3)


def test_bare_truss_model_inversion_is_flagged():
    # Without panel contact one module passes through the flat state into its mirror image:
    # the result says so and does not call it deployed.
    run = scenes.run_scene(scenes.get_scene("fig9-bare"))
    inv = np.asarray(run.solution.inverted)
    assert inv.any()
    assert not np.any(np.asarray(run.deployed)[inv])
    assert np.all(np.asarray(run.solution.final_module_heights)[inv] < 0)


def _one_module_axial(delta0, compression, t1=5.0, rtol=1e-12, adjoint=None):
    mod = kj.module(delta0=delta0)
    ch = kj.chain(mod)
    phi, _ = kj.min_energy_twist(mod, compression)
    y0 = jnp.stack([compression, phi, 0.0 * phi, 0.0 * phi])[None]
    return kj.simulate(ch, y0, t1, model="axial", rtol=rtol, atol=rtol * 1e-2, adjoint=adjoint)


# One compiled program for the unbatched reference runs and the finite differences below.
_final_height = jax.jit(lambda d, c: _one_module_axial(d, c).final_module_heights[0])


def test_jit_and_vmap_over_initial_compressions():
    comps = jnp.array([0.2, 0.4, 0.6, 0.8])
    batched = jax.jit(jax.vmap(lambda c: _one_module_axial(math.radians(55), c)))(comps)
    assert batched.final_module_heights.shape == (4, 1)
    ref = [_final_height(math.radians(55), c) for c in comps]
    np.testing.assert_allclose(batched.final_module_heights[:, 0], ref, rtol=1e-9)
    assert np.all(np.asarray(batched.status == kj.Status.completed))


def test_vmap_over_design_parameters():
    deltas = jnp.radians(jnp.array([30.0, 45.0, 60.0]))
    out = jax.vmap(lambda d: _final_height(d, 0.5))(deltas)
    ref = [_final_height(d, 0.5) for d in deltas]
    np.testing.assert_allclose(out, ref, rtol=1e-9)


def test_grad_of_final_height_wrt_delta0_matches_finite_differences():
    """Through the initial state (implicit differentiation of the min-energy twist), the damping
    rule (ζ depends on a0(δ0)) and the solve. Finite differences at rtol 1e-12 are the
    reference; reverse mode runs at the default rtol 1e-8, forward mode at 1e-12."""

    def final_height(d, rtol=1e-12, adjoint=None):
        return _one_module_axial(d, 0.4, rtol=rtol, adjoint=adjoint).final_module_heights[0]

    d0 = math.radians(40.0)
    eps = 1e-5
    fd = (_final_height(d0 + eps, 0.4) - _final_height(d0 - eps, 0.4)) / (2 * eps)
    g = jax.jit(jax.grad(lambda d: final_height(d, rtol=1e-8)))(d0)
    assert abs(float(g)) > 1e-2
    np.testing.assert_allclose(g, fd, rtol=1e-5)
    gf = jax.jit(jax.jacfwd(lambda d: final_height(d, adjoint=diffrax.ForwardMode())))(d0)
    np.testing.assert_allclose(gf, fd, rtol=1e-6)


def test_step_limit_is_reported_not_hidden():
    sc = scenes.get_scene("single55")
    sol = kj.simulate(sc.chain, scenes.initial_state(sc, "axial"), 100.0, model="axial",
                      max_steps=20)
    assert sol.status == kj.Status.max_steps
    assert not bool(sol.ok)
    # throw=True: a runtime error in equinox's default mode (checked in a process of its own,
    # below), non-finite values in the command line's mode (`EQX_ON_ERROR=nan`).
    if RAISES:
        with pytest.raises(Exception, match="did not complete"):
            kj.simulate(sc.chain, scenes.initial_state(sc, "axial"), 100.0, model="axial",
                        max_steps=20, throw=True)
    else:
        thrown = kj.simulate(sc.chain, scenes.initial_state(sc, "axial"), 100.0,
                             model="axial", max_steps=20, throw=True)
        assert np.all(np.isnan(np.asarray(thrown.ys)))
        assert np.all(np.isnan(np.asarray(thrown.final_module_heights)))


def test_ode45_step_control():
    """MATLAB's ode45 control (max norm of the scaled error, safety 0.8, steps 0.1-5 times the
    last) at ode45's default tolerances: an error estimate at least as large as the RMS one and
    a smaller safety factor give at least as many accepted steps as diffrax's control on the
    same Dopri5 pair, and both stay within the tolerance's reach of a tight reference."""
    sc = scenes.get_scene("single55")
    y0 = scenes.initial_state(sc, "axial")
    run = dict(model="axial", ts=jnp.linspace(0.0, 20.0, 5), solver="dopri5")
    ref = kj.simulate(sc.chain, y0, 20.0, rtol=1e-10, atol=1e-12, **run)
    pid = kj.simulate(sc.chain, y0, 20.0, rtol=1e-3, atol=1e-6, **run)
    ode45 = kj.simulate(sc.chain, y0, 20.0, rtol=1e-3, atol=1e-6, step_control="ode45", **run)
    assert bool(pid.ok) and bool(ode45.ok)
    assert int(ode45.num_accepted_steps) >= int(pid.num_accepted_steps)
    for sol in (pid, ode45):
        err = float(jnp.max(jnp.abs(sol.module_heights - ref.module_heights)))
        assert err < 1e-2
    # The controllers differ: not the same trajectory to round-off.
    assert float(jnp.max(jnp.abs(ode45.module_heights - pid.module_heights))) > 1e-12


def test_saved_times_traced_by_the_caller_are_checked_in_the_program():
    """`simulate` checks concrete saved times on the host (a ValueError before compiling, see
    below); times traced by the caller's `jax.jit` are checked by diffrax inside the program:
    a runtime error by default (checked by `test_runtime_checks_raise_in_equinox_default_mode`),
    non-finite saved states and the status ``nonfinite`` under ``EQX_ON_ERROR=nan`` (the command
    line's mode, that of the suite), never a run that says it completed."""
    sc = scenes.get_scene("single55")
    y0 = scenes.initial_state(sc, "axial")
    run = jax.jit(lambda ts: kj.simulate(sc.chain, y0, 2.0, model="axial", ts=ts))
    assert run(jnp.linspace(0.0, 2.0, 3)).status == kj.Status.completed
    for bad in (jnp.array([0.0, 1.5, 1.0]), jnp.array([0.0, 1.0, 3.0])):  # unordered, past t1
        if RAISES:
            with pytest.raises(Exception, match="saveat.ts must"):
                jax.block_until_ready(run(bad))
        else:
            sol = run(bad)  # the saved states come back non-finite, and the run says so
            assert sol.status == kj.Status.nonfinite and not bool(sol.ok)
            assert not np.all(np.isfinite(np.asarray(sol.module_heights)))


_DEFAULT_MODE_CHECKS = """
import jax, jax.numpy as jnp
jax.config.update("jax_enable_x64", True)
import kresling_jax as kj
from kresling_jax import scenes

sc = scenes.get_scene("single55")
y0 = scenes.initial_state(sc, "axial")


def raises(match, f):
    try:
        jax.block_until_ready(f())
    except Exception as err:
        assert match in str(err), (match, str(err)[:500])
    else:
        raise AssertionError(f"no error: {match}")


raises("did not complete", lambda: kj.simulate(sc.chain, y0, 100.0, model="axial",
                                               max_steps=20, throw=True).ys)
raises("did not complete", lambda: kj.simulate(sc.chain, y0.at[0, 0].set(jnp.nan), 30.0,
                                               model="axial", throw=True).ys)
run = jax.jit(lambda ts: kj.simulate(sc.chain, y0, 2.0, model="axial", ts=ts).status)
for bad in (jnp.array([0.0, 1.5, 1.0]), jnp.array([0.0, 1.0, 3.0])):
    raises("saveat.ts must", lambda: run(bad))
print("ok")
"""


def test_runtime_checks_raise_in_equinox_default_mode():
    """In equinox's default error mode (the Python API's), a failed run with ``throw=True``
    (out of steps; a non-finite initial state) and saved times traced by the caller that
    diffrax refuses are runtime errors. A process of its own: the suite runs in the command
    line's mode (tests/conftest.py)."""
    env = dict(os.environ, EQX_ON_ERROR="raise")
    proc = subprocess.run([sys.executable, "-c", _DEFAULT_MODE_CHECKS], env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-3000:]


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(model="reduced"), "model"),
        (dict(solver="euler"), "solver"),
        (dict(rtol=0.0), "rtol"),
        (dict(max_steps=0), "max_steps"),
        (dict(settle_tol=-1.0), "settle_tol"),
        # Concrete 0-d arrays are checked like numbers (only traced ones are the caller's).
        (dict(settle_tol=jnp.asarray(jnp.nan)), "settle_tol"),
        (dict(rtol=jnp.asarray(2.0)), "rtol"),
        (dict(ts=[0.5, 2.0]), r"ts must lie in \[0, t1\]"),
        (dict(ts=[0.6, 0.2]), "ts must be non-decreasing"),
        (dict(ts=[0.0, math.nan]), "ts must be finite"),
        (dict(ts=[[0.5]]), "ts must be a non-empty 1-D array"),
        (dict(step_control="matlab"), "step_control"),
    ],
)
def test_simulate_validation(kwargs, match):
    ch = kj.chain(kj.module())
    with pytest.raises(ValueError, match=match):
        kj.simulate(ch, jnp.zeros((1, 13)), 1.0, **kwargs)


def test_simulate_rejects_wrong_state_shape():
    ch = kj.chain(kj.module(), 2)
    with pytest.raises(ValueError, match="y0 must have shape"):
        kj.simulate(ch, jnp.zeros((1, 13)), 1.0)
    with pytest.raises(ValueError, match="t1"):
        kj.simulate(ch, jnp.zeros((2, 13)), -1.0)
