"""Outcome verdicts of scene runs: the energy criterion along the run (docs/model.md, "Outcome and
basin criterion") against long simulations, never a guess while undecided."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kresling_jax as kj
from kresling_jax import scenes
from kresling_jax._types import member_names
from kresling_jax.cli import main


def _single(compression, t1, delta0_deg=55.0):
    ch = kj.chain(kj.module(delta0=math.radians(delta0_deg)))
    return scenes.scene(ch, compression, t1=t1, num_saves=201)


@pytest.mark.parametrize("compression", [0.225, 0.5])
def test_one_module_outcome_agrees_with_a_long_run(compression):
    # Decided early by the criterion; the final state of a run ten times longer must agree.
    run = scenes.run_scene(_single(compression, 200.0))
    assert run.decided
    sc = _single(compression, 2000.0)
    y0 = scenes.initial_state(sc, "axial")
    long = kj.simulate(sc.chain, y0, 2000.0, model="axial", rtol=1e-9, atol=1e-11,
                       max_steps=200_000)
    h = float(long.final_module_heights[0])
    st = kj.stable_states(kj.module(delta0=math.radians(55.0)))
    expected = "deployed" if abs(h - 1.0) < 1e-3 else "other"
    if expected == "other":
        assert abs(h - float(st.other_height)) < 1e-3
    assert run.outcome == (expected,)
    assert bool(run.deployed[0]) == (expected == "deployed")
    assert float(run.decided_at) < 200.0


def test_chain_outcome_is_final_once_decided():
    # A four-module chain: the verdict at the decision time equals the state after a run four
    # times longer (module by module).
    run = scenes.run_scene(scenes.get_scene("fig10b"))
    assert run.decided
    t_dec = float(run.decided_at)
    long = scenes.run_scene(scenes.get_scene("fig10b"), t1=4 * 400.0)
    h = np.asarray(long.solution.final_module_heights)
    st = kj.stable_states(kj.module(delta0=math.radians(55.0)))
    for code, hj in zip(run.outcome, h):
        target = 1.0 if code == "deployed" else float(st.other_height)
        assert abs(hj - target) < 0.02, (run.outcome, h)
    # Cut just after the decision: the same verdict, decided at the same saved time.
    cut = scenes.run_scene(scenes.get_scene("fig10b"), t1=t_dec + 50.0)
    assert cut.outcome == run.outcome


def test_short_run_is_undecided_not_other():
    run = scenes.run_scene(scenes.get_scene("fig10a"), t1=5.0)
    assert run.outcome == ("undecided",) * 4
    assert not run.decided and np.isnan(float(run.decided_at))
    assert not np.any(np.asarray(run.deployed))


def test_until_decided_extends_the_run():
    short = scenes.run_scene(scenes.get_scene("single55"), t1=5.0)
    assert not short.decided
    run = scenes.run_scene(scenes.get_scene("single55"), t1=5.0, until_decided=True)
    assert run.decided and float(run.scene.t1) > 5.0
    assert run.outcome == scenes.run_scene(scenes.get_scene("single55")).outcome
    capped = scenes.run_scene(scenes.get_scene("single55"), t1=5.0, until_decided=True,
                              t_max=9.0)
    assert not capped.decided and float(capped.scene.t1) == 5.0
    with pytest.raises(ValueError, match="t_max"):
        scenes.run_scene(scenes.get_scene("single55"), until_decided=True, t_max=-1.0)


def test_mirror_side_is_inverted():
    # The bare truss model (no panel contact) lets a module pass through the flat state.
    run = scenes.run_scene(scenes.get_scene("fig9-bare"))
    h = np.asarray(run.solution.final_module_heights)
    assert run.decided
    for code, hj in zip(run.outcome, h):
        assert code == ("inverted" if hj < 0 else "deployed")
    assert "inverted" in run.outcome


def test_threshold_of_a_damaged_module_is_scaled_by_its_weakest_truss():
    ch = kj.chain(kj.module(delta0=math.radians(55.0)), num_modules=2)
    ch = ch.with_defect(module=1, family="vertical", truss=[0, 1], stiffness=0.5, damping=0.5)
    crit = scenes.chain_criterion(ch)
    wc, factor = crit.wells, crit.factor
    np.testing.assert_allclose(np.asarray(factor), [1.0, 0.5])
    st = kj.stable_states(kj.module(delta0=math.radians(55.0)))
    np.testing.assert_allclose(np.asarray(wc.barrier), float(st.saddle_energy), rtol=1e-12)
    # The bound itself: the damaged module's strain energy at a configuration is at least half
    # the intact one's (here at the saddle height and twist of the intact module).
    y = kj.dynamics.axial_to_full(jnp.array([[float(st.saddle_height), float(st.saddle_phi),
                                              0.0, 0.0]]))
    one = kj.chain(kj.module(delta0=math.radians(55.0)))
    bad = one.with_defect(module=0, family="vertical", truss=[0, 1], stiffness=0.5)
    e_intact = float(kj.dynamics.full_total_energy(one, y))
    e_bad = float(kj.dynamics.full_total_energy(bad, y))
    assert 0.5 * e_intact <= e_bad <= e_intact


def test_criterion_is_each_modules_own_and_ignores_chirality():
    # Module by module, defects and mirror modules included (the statics ignore chirality):
    # the chain's criterion is each module's `well_criterion`, scaled by its weakest truss.
    designs = ((55.0, 1.0, 1), (62.0, 1.2, -1), (55.0, 1.0, -1))
    mods = [kj.module(delta0=math.radians(d), r_k=rk, chirality=c) for d, rk, c in designs]
    ch = kj.chain(mods).with_defect(module=2, family="diagonal", truss=[3], stiffness=0.25)
    crit = scenes.chain_criterion(ch)
    for j, (d, rk, _) in enumerate(designs):
        own = kj.statics.well_criterion(kj.module(delta0=math.radians(d), r_k=rk))
        for got, want in zip(jax.tree_util.tree_leaves(crit.wells),
                             jax.tree_util.tree_leaves(own)):
            assert got.shape == (3,)
            np.testing.assert_allclose(np.asarray(got[j], float), np.asarray(want, float),
                                       rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(np.asarray(crit.factor), [1.0, 1.0, 0.25])
    assert bool(jnp.all(crit.wells.ok)) and float(crit.wells.barrier[1]) != float(
        crit.wells.barrier[0])


def test_criterion_placeholder_has_the_criterion_program_key():
    # `run_scene` compiles its program ahead on the criterion's shapes (`jax.eval_shape`);
    # unlike ones would take the ordinary path.
    from kresling_jax._runtime import programs

    mods = [kj.module(delta0=math.radians(d)) for d in (55.0, 62.0)]
    ch = kj.chain(mods).with_defect(module=1, family="vertical", truss=[0], stiffness=0.5)
    like = jax.eval_shape(scenes.chain_criterion, ch)
    assert (programs.program_key("criterion", like)
            == programs.program_key("criterion", scenes.chain_criterion(ch)))


def test_outcome_vmaps_over_runs():
    # A vmapped run and classification (the criterion's statics traced) gives each run's
    # `run_scene` outcome (its statics from the shared program): the same scene, saved times
    # and initial state.
    sc = _single(0.3, 100.0)
    comps = jnp.array([0.225, 0.5])

    def run(c):
        phi, _ = kj.min_energy_twist(sc.chain.module(0), c)
        sol = kj.simulate(sc.chain, jnp.stack([c, phi, 0.0, 0.0])[None], 100.0, model="axial",
                          ts=jnp.linspace(0.0, 100.0, 201))
        return scenes.outcome_of(sc.chain, sol)

    outcomes, when = jax.jit(jax.vmap(run))(comps)
    names = member_names(scenes.Outcome, scenes.OUTCOMES, outcomes)  # (runs, modules)
    for c, code, t in zip(comps, names, np.asarray(when)):
        single = scenes.run_scene(_single(float(c), 100.0))
        phi, _ = kj.min_energy_twist(sc.chain.module(0), c)
        np.testing.assert_allclose(scenes.initial_state(single.scene, "axial"),
                                   [[float(c), float(phi), 0.0, 0.0]], rtol=1e-12)
        assert single.model == "axial" and single.decided
        assert single.outcome == tuple(code)
        np.testing.assert_allclose(float(single.decided_at), t, rtol=1e-12)


def test_cli_run_reports_outcome(tmp_path, capsys):
    assert main(["run", "single55", "--out", str(tmp_path / "a"), "--json", "--t1", "5",
                 "--no-until-decided"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["outcome"] == ["undecided"] and s["decided_at"] is None and s["deployed"] == [False]
    # By default the run goes on until the outcome is decided, and says how far it ran.
    assert main(["run", "single55", "--out", str(tmp_path / "c"), "--t1", "5"]) == 0
    text = capsys.readouterr().out
    assert "ran on to t1 = 160 " in text and "the scene's t1 = 5 " in text
    assert main(["run", "single55", "--out", str(tmp_path / "b"), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    run = scenes.run_scene(scenes.get_scene("single55"))
    assert s["outcome"] == list(run.outcome) and s["outcome"] != ["undecided"]
    assert s["decided_at"] == pytest.approx(float(run.decided_at))
    assert s["deployed"] == [o == "deployed" for o in run.outcome]
