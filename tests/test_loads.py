"""External loads (docs/model.md, "External loads"): gravity and a payload settle a module where
its quasi-static force carries the weight, the energy balance closes with the work of the loads,
the axial and full models agree under axial loads, the model choice follows the loads, a scene
without loads runs the unloaded program, and bad input is refused by name."""

import json
import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

import kresling_jax as kj
from kresling_jax import loads as kl
from kresling_jax import scenes, simulation, statics
from kresling_jax.cli import main
from kresling_jax.dynamics import full_state

# --------------------------------------------------------------------------------------------
# Gravity and payload: the settled height carries the weight
# --------------------------------------------------------------------------------------------

SETTLE_TOML = """
description = "one monostable module under gravity with a payload"
modules = 1
delta0_deg = 22.0
compression = 0.8
gravity = 0.025
payload_mass = 1.0
t1 = 300.0
num_saves = 31
settle_tol = 1e-9
"""


def _quasi_static_height(delta0, weight, n=8, R0=0.917):
    """Height on the upper branch where the quasi-static force ``-dE/dp3`` of one module with
    its twist free equals `weight`, in NumPy/SciPy from docs/model.md's closed forms alone:
    ``E(p3) = min_φ U(p3, φ)`` (bounded scalar minimisation near the stress-free twist), its
    derivative by central differences, its root by Brent's method."""
    a0 = math.sqrt(1 + 2 * R0**2 * (1 - math.cos(delta0)))
    b0 = math.sqrt(1 + 2 * R0**2 * (1 - math.cos(delta0 + 2 * math.pi / n)))

    def U(h, phi):
        la = math.sqrt(h**2 + 2 * R0**2 * (1 - math.cos(phi)))
        lb = math.sqrt(h**2 + 2 * R0**2 * (1 - math.cos(phi + 2 * math.pi / n)))
        return 0.5 * n * ((la - a0) ** 2 + (lb - b0) ** 2)

    def E(h):
        return scipy.optimize.minimize_scalar(lambda p: U(h, p), method="bounded",
                                              bounds=(delta0 - 0.5, delta0 + 0.5),
                                              options=dict(xatol=1e-12)).fun

    def force(h, eps=1e-5):
        return -(E(h + eps) - E(h - eps)) / (2 * eps)

    # The force peaks near h = 0.84 for this design and falls to 0 at the stress-free state.
    return scipy.optimize.brentq(lambda h: force(h) - weight, 0.86, 1.0 - 1e-4, xtol=1e-12)


@pytest.fixture(scope="module")
def settled(tmp_path_factory):
    path = tmp_path_factory.mktemp("scene") / "weighted.toml"
    path.write_text(SETTLE_TOML)
    return path


def test_gravity_and_payload_settle_where_the_quasi_static_force_carries_the_weight(
        settled, tmp_path, capsys):
    assert main(["run", str(settled), "--out", str(tmp_path / "r"), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["model"] == "axial" and rep["status"] == "settled"
    assert rep["final_max_rate"] < 1e-9  # the loaded vector field: at rest under the weight
    h_star = _quasi_static_height(math.radians(22.0), weight=0.025 * (1.0 + 1.0))
    assert 0.9 < h_star < 0.999
    assert abs(rep["final_heights"][0] - h_star) < 1e-4
    # The same scene from Python: its energy balance closes (gravity is potential energy,
    # the damping dissipates what the fall released).
    sc = scenes.load_scene(settled)
    res = scenes.run_scene(sc, precision="f64")  # the CLI's program, reused
    sol = res.solution
    # The run's final rate is the loaded vector field's at its last state (what the CLI
    # reports, and what the steady-state stop compared with settle_tol).
    rate = simulation.state_rate(res.model, res.scene.chain, sol.y_final, sol.t_final,
                                 res.scene.loads)
    np.testing.assert_allclose(float(res.final_max_rate), float(jnp.max(jnp.abs(rate))),
                               rtol=1e-10, atol=1e-15)
    assert float(res.final_max_rate) == rep["final_max_rate"] < float(sc.settle_tol)
    e, w, d = (np.asarray(a) for a in (sol.energy, sol.work, sol.dissipated))
    np.testing.assert_allclose(w, 0.0, atol=1e-15)  # gravity does no "work" term: it is in e
    assert d[-1] > 0 and np.all(np.diff(d) >= -1e-13)
    np.testing.assert_allclose(e - e[0], w - d, atol=1e-8 * abs(e[0]))
    # The trajectory file written by the CLI carries the same balance, with its units.
    with np.load(tmp_path / "r" / "trajectory.npz") as f:
        fe, fw, fd = f["energy"], f["work"], f["dissipated"]
        units = json.loads(str(f["metadata"]))["units"]
    np.testing.assert_allclose(fe - fe[0], fw - fd, atol=1e-8 * abs(fe[0]))
    assert units["work"].startswith("k_a h0^2") and units["dissipated"].startswith("k_a h0^2")
    # A settled loaded run is classified by its final state (`scenes.loaded_outcome`, with the
    # statics of `outcome_of`; here with the criterion of this monostable design given:
    # the flat state plays the saddle).
    wc = statics.WellCriterion(saddle_height=jnp.zeros(1), barrier=jnp.full(1, 0.046),
                               other_energy=jnp.zeros(1), extended_above=jnp.ones(1, bool),
                               ok=jnp.ones(1, bool))

    def outcome(ch, sol):
        outcomes, when = scenes.settled_outcome(ch, sol, wc)
        return list(scenes.outcome_names(outcomes)), float(when)

    assert outcome(sc.chain, sol) == (["deployed"], float(sol.t_final))
    # ... pressed onto its panel contact it is "other" (crushed), unsettled it is undecided.
    ch = eqx.tree_at(lambda c: c.contact_stiffness, sc.chain, jnp.asarray(100.0))
    crushed = eqx.tree_at(lambda s: s.final_module_heights, sol, jnp.array([0.019]))
    assert outcome(ch, crushed)[0] == ["other"]
    mirrored = eqx.tree_at(lambda s: s.final_module_heights, sol, -sol.final_module_heights)
    assert outcome(sc.chain, mirrored)[0] == ["inverted"]
    moving = eqx.tree_at(lambda s: s.status, sol, simulation.Status.completed)
    codes, when = outcome(sc.chain, moving)
    assert codes == ["undecided"] and np.isnan(when)


# --------------------------------------------------------------------------------------------
# Energy balance with time-dependent loads (full model), and the axial model under axial loads
# --------------------------------------------------------------------------------------------

TS = jnp.linspace(0.0, 30.0, 61)


def _loaded_chain(damping, force, base):
    ch = kj.chain(kj.module(delta0=math.radians(40.0)), 2, damping_scale=damping)
    lo = kl.loads(2, gravity=0.01, payload_mass=0.5, payload_inertia=(0.05, 0.07, 0.1),
                  panel_loads=[dict(panel=2, force=force, torque=(0.0, 0.0, 0.01),
                                    profile="harmonic", frequency=0.8, phase=0.3)],
                  base=dict(amplitude=base, frequency=1.3, ramp_time=5.0))
    return ch, lo


def _kicked_state():
    pos = jnp.array([[0.0, 0.0, 0.9], [0.0, 0.0, 1.9]])
    eul = jnp.array([[math.radians(40.0), 0.0, 0.0], [math.radians(80.0), 0.0, 0.0]])
    return full_state(pos, eul, jnp.array([[0.02, 0.0, 0.0], [0.0, -0.03, 0.05]]),
                      jnp.array([[0.0, 0.1, 0.0], [0.05, 0.0, 0.02]]))


def _full_run(ch, lo):
    return kj.simulate(ch, _kicked_state(), 30.0, ts=TS, solver="tsit5", rtol=1e-11,
                       atol=1e-13, loads=lo)


def test_energy_change_equals_the_work_of_the_loads():
    # Undamped: harmonic force and torque on the top panel, off-axis base motion, gravity and
    # a payload with inertia; energy - energy[0] = work exactly (to the solver's tolerance).
    ch, lo = _loaded_chain(0.0, (0.02, 0.0, 0.03), (0.01, 0.0, 0.005))
    sol = _full_run(ch, lo)
    assert sol.status_name == "completed"
    e, w, d = (np.asarray(a) for a in (sol.energy, sol.work, sol.dissipated))
    assert np.max(np.abs(w)) > 1e-3  # the loads really do work ...
    np.testing.assert_allclose(d, 0.0, atol=1e-14)
    np.testing.assert_allclose(e - e[0], w, atol=1e-9)  # ... and it is all accounted for
    # Without the time-dependent loads the total energy, gravity potential included, is
    # conserved (same compiled program: only array values changed).
    ch0, lo0 = _loaded_chain(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    lo0 = eqx.tree_at(lambda lo: lo.panel_loads[0].torque, lo0, jnp.zeros(3))
    sol0 = _full_run(ch0, lo0)
    e0 = np.asarray(sol0.energy)
    np.testing.assert_allclose(np.asarray(sol0.work), 0.0, atol=1e-15)
    assert np.max(np.abs(e0 - e0[0])) < 1e-9 * abs(e0[0])
    # The gravity potential is part of that total: it changes far more than the total does.
    vg = np.asarray(jax.vmap(lambda z: lo0.gravity_energy(ch0, z))(sol0.positions[..., 2]))
    assert np.ptp(vg) > 1e4 * np.ptp(e0)
    # Damped: energy change = work - dissipated, and the dissipation grows.
    ch1, lo1 = _loaded_chain(1.0, (0.02, 0.0, 0.03), (0.01, 0.0, 0.005))
    sol1 = _full_run(ch1, lo1)
    e1, w1, d1 = (np.asarray(a) for a in (sol1.energy, sol1.work, sol1.dissipated))
    assert d1[-1] > 1e-3 and np.all(np.diff(d1) >= -1e-14)
    np.testing.assert_allclose(e1 - e1[0], w1 - d1, atol=1e-9)


def test_axial_and_full_models_agree_under_axial_loads():
    ch, lo = _loaded_chain(1.0, (0.0, 0.0, 0.03), (0.0, 0.0, 0.01))
    lo = eqx.tree_at(lambda lo: lo.payload_inertia, lo, jnp.array([0.0, 0.0, 0.1]))
    assert lo.axisymmetric
    ya = jnp.array([[0.9, math.radians(40.0), 0.0, 0.0], [1.9, math.radians(80.0), 0.05, 0.02]])
    yf = kj.dynamics.axial_to_full(ya)
    full = kj.simulate(ch, yf, 30.0, ts=TS, solver="tsit5", rtol=1e-11, atol=1e-13, loads=lo)
    axial = kj.simulate(ch, ya, 30.0, ts=TS, model="axial", solver="tsit5", rtol=1e-11,
                        atol=1e-13, loads=lo)
    np.testing.assert_allclose(full.module_heights, axial.module_heights, atol=1e-8)
    np.testing.assert_allclose(full.energy, axial.energy, atol=1e-9)
    np.testing.assert_allclose(full.work, axial.work, atol=1e-9)
    np.testing.assert_allclose(full.positions[..., :2], 0.0, atol=1e-12)  # stays on axis
    with pytest.raises(ValueError, match="loads: model='axial' needs axial loads"):
        kj.simulate(ch, ya, 30.0, model="axial", loads=_loaded_chain(1.0, (0.02, 0, 0),
                                                                     (0, 0, 0.01))[1])


# --------------------------------------------------------------------------------------------
# Scenes: no loads, no cost; the model follows the loads; presets; TOML and errors
# --------------------------------------------------------------------------------------------


def test_a_scene_without_loads_runs_the_unloaded_program(monkeypatch):
    sc = scenes.get_scene("single55")
    assert sc.loads is None
    seen = {}
    real = diffrax.diffeqsolve

    def record(terms, solver, t0, t1, dt0, y0, args=None, **kwargs):
        seen.update(field=terms.vector_field, y0=y0, args=args)
        return real(terms, solver, t0, t1, dt0, y0, args, **kwargs)

    monkeypatch.setattr(simulation.diffrax, "diffeqsolve", record)
    y0 = scenes.initial_state(sc, "axial")
    with jax.disable_jit():  # trace the Python function itself, not a cached program
        jax.eval_shape(lambda y: kj.simulate(sc.chain, y, 5.0, model="axial"), y0)
    # The unloaded vector field on the bare panel state with the chain as its only argument:
    # exactly the program of a run that never heard of loads.
    assert seen["field"] is kj.dynamics.axial_vector_field
    assert isinstance(seen["y0"], jax.Array) and isinstance(seen["args"], kj.Chain)
    shape = jax.eval_shape(lambda y: kj.simulate(sc.chain, y, 5.0, model="axial"), y0)
    assert shape.work is None and shape.dissipated is None


def test_model_choice_follows_the_loads():
    ch = kj.chain(kj.module(), 2)
    axial = scenes.scene(ch, 0.5, gravity=0.01, payload_mass=1.0,
                         panel_loads=[dict(panel=2, force=(0, 0, 0.01), torque=(0, 0, 0.001))],
                         base_motion=dict(amplitude=0.01, frequency=0.5))
    assert scenes.choose_model(axial)[0] == "axial"
    for kw in (dict(panel_loads=[dict(panel=1, force=(0.01, 0, 0))]),
               dict(panel_loads=[dict(panel=2, torque=(0, 0.01, 0), profile="ramp",
                                      ramp_time=3.0)]),
               dict(base_motion=dict(amplitude=(0.01, 0.0, 0.0), frequency=0.5))):
        sc = scenes.scene(ch, 0.5, **kw)
        model, reason = scenes.choose_model(sc)
        assert model == "full" and "off-axis loads" in reason
        with pytest.raises(ValueError, match="off-axis loads"):
            scenes.choose_model(sc, "axial")
    assert scenes.scene(ch, 0.5, gravity=0.0).loads is None  # all absent: no loads


def test_load_profiles_and_base_motion_derivatives():
    p = kl.panel_load(dict(panel=1, force=(0, 0, 1), profile="ramp", ramp_time=4.0), 1)
    np.testing.assert_allclose(p.factor(jnp.array([0.0, 2.0, 4.0, 9.0])), [0, 0.5, 1, 1])
    h = kl.panel_load(dict(panel=1, profile="harmonic", frequency=2.0, phase=0.5), 1)
    np.testing.assert_allclose(h.factor(1.5), math.sin(3.5))
    b = kl.base_motion(dict(amplitude=(0.1, 0.0, 0.2), frequency=1.7, phase=0.2, ramp_time=3.0))
    t = jnp.linspace(0.01, 6.0, 300)
    eps = 1e-6
    for f, df in ((b.displacement, b.velocity), (b.velocity, b.acceleration)):
        fd = (f(t + eps) - f(t - eps)) / (2 * eps)
        np.testing.assert_allclose(df(t), fd, atol=1e-7)
    np.testing.assert_allclose(b.displacement(0.0), 0.0, atol=1e-15)  # switched on smoothly
    np.testing.assert_allclose(b.velocity(0.0), 0.0, atol=1e-15)
    np.testing.assert_allclose(b.displacement(5.0), np.sin(1.7 * 5 + 0.2) * np.array([0.1, 0, 0.2]))


def test_load_presets():
    boom, iso = scenes.get_scene("boom-payload"), scenes.get_scene("isolator")
    assert float(boom.loads.gravity) > 0 and float(boom.loads.payload_mass) > 0
    assert iso.loads.base is not None and iso.settle_tol is None and iso.loads.periodic
    assert scenes.choose_model(boom)[0] == scenes.choose_model(iso)[0] == "axial"
    assert math.degrees(float(iso.chain.delta0[0])) > 60.0  # near the zero-stiffness point


def test_toml_loads_round_trip(tmp_path):
    f = tmp_path / "loaded.toml"
    f.write_text("modules = 2\ngravity = 0.01\npayload_mass = 2.0\n"
                 "payload_inertia = [0.1, 0.1, 0.2]\n"
                 "[[panel_loads]]\npanel = 1\nforce = [0.0, 0.0, 0.5]\nprofile = \"harmonic\"\n"
                 "frequency = 0.7\n"
                 "[base_motion]\namplitude = [0.0, 0.01, 0.0]\nfrequency = 0.4\nramp_time = 20.0\n")
    sc = scenes.load_scene(f)
    lo = sc.loads
    assert float(lo.gravity) == 0.01 and float(lo.payload_mass) == 2.0
    np.testing.assert_allclose(lo.payload_inertia, [0.1, 0.1, 0.2])
    (p,) = lo.panel_loads
    assert p.panel == 1 and p.profile == "harmonic" and float(p.frequency) == 0.7
    np.testing.assert_allclose(lo.base.amplitude, [0.0, 0.01, 0.0])
    np.testing.assert_allclose(lo.panel_masses(sc.chain), [1.0, 3.0])
    assert scenes.choose_model(sc)[0] == "full"
    assert "payload m_p = 2" in repr(lo)


@pytest.mark.parametrize(
    "text,match",
    [
        ("gravity = -1.0\n", "gravity must be >= 0"),
        ("payload_mass = -0.5\n", "payload_mass must be >= 0"),
        ("payload_inertia = [1.0, 2.0]\n", "payload_inertia must be 3"),
        ("[[panel_loads]]\npanel = 2\n", r"panel_loads\[0\].panel must be an integer in \[1, 1\]"),
        ('[[panel_loads]]\npanel = 1\nprofile = "square"\n', "profile must be one of"),
        ('[[panel_loads]]\npanel = 1\nprofile = "harmonic"\n', "frequency is required"),
        ('[[panel_loads]]\npanel = 1\nprofile = "ramp"\nramp_time = 0.0\n', "ramp_time must be >"),
        ("[[panel_loads]]\npanel = 1\nforce = [1.0]\n", "force must be 3 finite numbers"),
        ("[[panel_loads]]\npanel = 1\nspeed = 1.0\n", "unknown keys"),
        ("[base_motion]\namplitude = 0.01\n", "base_motion.frequency is required"),
        ("[base_motion]\namplitude = 0.01\nfrequency = -1.0\n", "frequency must be > 0"),
        ("base_motion = 0.1\n", "base_motion"),
        ("settle_tol = 1e-6\n[base_motion]\namplitude = 0.01\nfrequency = 1.0\n",
         "settle_tol must be None"),
    ],
)
def test_bad_loads_give_clear_errors(tmp_path, text, match):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ValueError, match=match):
        scenes.load_scene(f)
