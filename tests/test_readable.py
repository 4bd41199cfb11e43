"""Readable results: reprs with numbers and units, self-describing files, plain help texts, and
warnings where a user has probably made a mistake."""

import argparse
import json
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kresling_jax as kj
from kresling_jax import _io, design, scenes
from kresling_jax.basins import CELL_STATUS_NAMES, BasinMap
from kresling_jax.cli import build_parser, main
from kresling_jax.cli import run as cli_run
from kresling_jax.cli._common import warn_if_radians
from kresling_jax.optimize import OptimizeResult
from kresling_jax.statics import StableStates

# --------------------------------------------------------------------------------------------
# Reprs
# --------------------------------------------------------------------------------------------


def _line(text: str, label: str) -> str:
    (line,) = [ln for ln in text.splitlines() if ln.strip().startswith(label + " ")]
    return line


def _number(line: str) -> float:
    return float(line.split("=", 1)[1].split()[0])


def test_quantity_grad_repr_shows_value_and_gradients_with_units():
    # The README prints `design.value_and_grad(...)`; the same type built here from a closed-form
    # quantity (cheap to differentiate) so that the numbers can be checked against jacfwd.
    mod = kj.module(delta0=np.radians(55.0))

    def f(x):
        return design.axial_frequency(design.with_params(mod, ("delta0", "R0"), x)).value

    x = jnp.stack([mod.delta0, mod.R0])
    g = design.QuantityGrad(name="axial_frequency", params=("delta0", "R0"),
                            value=jax.jit(f)(x), grad=jax.jit(jax.jacfwd(f))(x),
                            defined=jnp.asarray(True))
    text = repr(g)
    assert text == str(g) and text.splitlines()[0] == "QuantityGrad axial_frequency"
    value = _line(text, "value")
    assert "sqrt(k_a/m) (angular frequency" in value
    assert _number(value) == pytest.approx(float(g.value), rel=1e-5)
    d_delta = _line(text, "d/d(delta0)")
    assert d_delta.endswith("sqrt(k_a/m) per radian")
    assert _number(d_delta) == pytest.approx(float(g.grad[0]), rel=1e-5)
    d_r0 = _line(text, "d/d(R0)")
    assert d_r0.endswith("sqrt(k_a/m) per unit R0")
    assert _number(d_r0) == pytest.approx(float(g.grad[1]), rel=1e-5)
    assert "UNDEFINED" in repr(eqx.tree_at(lambda q: q.defined, g, jnp.asarray(False)))


def _states(region=3, batch=()):
    f = jnp.full(batch, 0.5)
    return StableStates(
        extended_height=f * 2, extended_phi=f * 0 + np.radians(55.0), extended_energy=f * 0,
        other_height=f, other_phi=f * 0 + np.radians(80.0), other_energy=f * 0,
        has_other=jnp.full(batch, True), region=jnp.full(batch, region, jnp.int32),
        saddle_height=f * 1.6, saddle_phi=f, saddle_energy=f * 4e-4, barrier_deploy=f * 4e-4,
        barrier_collapse=f * 4e-4, compaction_ratio=f, flat_stiffness=-f, flat_energy=f * 0.1,
        num_stationary=jnp.full(batch, 2, jnp.int32), ok=jnp.full(batch, True))


def test_stable_states_repr_names_region_units_and_degrees():
    text = repr(_states())
    assert text.splitlines()[0] == "StableStates (region III, bistable)"
    assert _line(text, "other_height").endswith("0.5 h0")
    assert "rad (80 deg)" in _line(text, "other_phi")
    assert "k_a h0²" in _line(text, "barrier_deploy")
    big = repr(_states(batch=(100,)))
    assert "batch (100,)" in big and "array (100,) float64, min 0.5, max 0.5" in big
    assert "counts III: 100" in _line(big, "region")


def test_repr_never_fails_under_tracing():
    seen = {}

    def f(x):
        seen["jit"] = repr(StableStates(*[x] * 18))
        return x

    jax.jit(f)(jnp.ones(()))
    assert "traced, shape (), float64" in _line(seen["jit"], "other_height")
    out = jax.vmap(lambda h: (seen.setdefault("vmap", repr(kj.PathPoint(
        h, h, h, h, h, h, h > 0))), h)[1])(jnp.linspace(0.1, 1.0, 3))
    assert out.shape == (3,) and "traced" in seen["vmap"]


def test_basin_map_and_optimize_result_reprs_count_and_name():
    labels = np.array([1, 0, -1, 1, 1, 0], np.int32).reshape(2, 1, 3)
    z = np.zeros((2, 1, 3))
    bm = BasinMap(param="delta0", param2=None, values=np.radians([50.0, 60.0]),
                  values2=np.zeros(1), compressions=np.array([0.2, 0.5, 0.8]), labels=labels,
                  status=np.where(labels < 0, 1, 0).astype(np.int8), inverted=z > 0,
                  final_states=np.zeros((2, 1, 3, 1, 4)), t_final=z, energy_final=z,
                  num_steps=z.astype(np.int32), num_rejected_steps=z.astype(np.int32),
                  region=np.full((2, 1), 3), saddle_height=np.ones((2, 1)),
                  other_height=np.ones((2, 1)), barrier=np.ones((2, 1)),
                  other_energy=np.ones((2, 1)), ok_statics=np.ones((2, 1), bool), model="axial",
                  solver="tsit5", num_modules=1, rtol=1e-6, atol=1e-8, t1=300.0,
                  wall_time_s=1.0, compile_time_s=2.0, cells_computed=6)
    text = repr(bm)
    assert "[50, 60] deg" in _line(text, "delta0")
    assert _line(text, "labels").endswith(
        "-1 (undecided/failed): 1, 0 (other stable state): 2, 1 (deployed): 3")
    assert _number(_line(text, "undecided")) == 1
    assert f"{CELL_STATUS_NAMES[0]}: 5, {CELL_STATUS_NAMES[1]}: 1" in _line(text, "status")

    r = OptimizeResult(params=("delta0", "R0"), x=jnp.array([[np.radians(60.0), 0.9]]),
                       objective=jnp.array([0.4]), constraints=jnp.array([[-0.1, 0.0]]),
                       multipliers=jnp.zeros((1, 2)), history_x=jnp.zeros((3, 1, 2)),
                       history_objective=jnp.zeros((3, 1)),
                       history_constraints=jnp.zeros((3, 1, 2)), converged=jnp.array([True]),
                       num_inner_steps=jnp.array([7]), best=0, message="all 1 starts converged")
    text = repr(r)
    assert "all 1 starts converged" in text.splitlines()[0]
    assert "rad ([60] deg)" in _line(text, "x[delta0]")
    assert "(<= 0 feasible)" in _line(text, "constraints")
    assert _number(_line(text, "num_iterations")) == 2


def test_modes_repr_frequency_is_the_angular_closed_form():
    mod = kj.module()
    text = repr(kj.modes.module_modes(mod, 1.0, mod.delta0))
    line = _line(text, "lowest axial frequency")
    assert "angular frequency, rad per time unit" in line
    # The same angular frequency from the decoupled 2x2 axial block at the stress-free state.
    w_axial = float(design.stress_free_frequencies(mod)[0])
    assert _number(line) == pytest.approx(w_axial, rel=1e-5)


def test_every_design_quantity_has_a_description_and_unit():
    assert set(design.QUANTITY_INFO) == set(design.QUANTITIES)
    assert all(d and u for d, u in design.QUANTITY_INFO.values())


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------


def test_described_npz_names_a_unit_for_every_array(tmp_path):
    path = _io.save_described_npz(tmp_path / "a.npz", {"x": np.ones(2)}, units={"x": "h0"},
                                  description="test", extra={"k": np.float64(1.5)})
    meta = _io.load_metadata(path)
    assert meta["units"] == {"x": "h0"} and meta["extra"] == {"k": 1.5}
    assert meta["version"] == kj.__version__
    with pytest.raises(ValueError, match=r"missing \['y'\]"):
        _io.save_described_npz(tmp_path / "b.npz", {"x": 1, "y": 2}, units={"x": "h0"},
                               description="test")


def test_cli_run_trajectory_is_self_describing_and_unsettled_run_warns(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "single55", "--t1", "5", "--no-until-decided", "--json",
                 "--out", str(out)]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    (line,) = [ln for ln in captured.err.splitlines() if "did not settle" in ln]
    assert line.startswith("kresling run: warning: --t1:") and "longer --t1" in line
    assert summary["final_max_rate"] > 1e-6  # still moving: the steady-state stop was missed
    with np.load(out / "trajectory.npz") as f:
        data = {k: f[k] for k in f.files}
    meta = json.loads(str(data["metadata"]))
    assert set(meta["units"]) == set(data) - {"metadata"}
    assert meta["version"] == kj.__version__ and meta["model"] == "axial"
    assert meta["states_layout"].startswith("per free panel")
    assert "[z, twist, z rate, twist rate]" in meta["states_layout"]
    assert "3-2-1" in meta["euler_angles"] and "(gamma, beta, alpha)" in meta["euler_angles"]
    assert meta["scene"]["chain"]["delta0_deg"] == [pytest.approx(55.0)]
    sc = kj.scenes.get_scene("single55")  # derived values of the chain travel with it
    np.testing.assert_allclose(meta["scene"]["chain"]["zeta"], np.asarray(sc.chain.zeta))
    np.testing.assert_allclose(meta["scene"]["chain"]["inertia_body"],
                               np.asarray(sc.chain.inertia_body))
    assert meta["scene"]["compression"] == [0.225] and meta["scene"]["t1"] == 5.0
    assert meta["solver"] == {"name": "tsit5", "rtol": 1e-8, "atol": 1e-10, "precision": "f64",
                              "max_steps": 65536, "settle_tol": 1e-6}
    # The states' layout is what the file holds: z and twist of the panel over time.
    np.testing.assert_allclose(data["states"][:, 0, 0], data["module_heights"][:, 0])
    np.testing.assert_allclose(data["states"][:, 0, 1], data["euler_rad"][:, 0, 0])
    # The same run in Python (compiled program shared) prints readably.
    sol = scenes.run_scene(scenes.get_scene("single55"), t1=5.0).solution
    text = repr(sol)
    assert _line(text, "status").endswith("completed (integrated up to t1)")
    assert _number(_line(text, "t_final")) == 5.0
    twist = _line(text, "final_module_twists")
    deg = float(twist.split("([")[1].split("]")[0])
    assert deg == pytest.approx(summary["final_twists"][0], abs=1e-3)  # degrees, as the CLI
    assert _line(text, "final_module_heights").endswith(" h0")
    batch = repr(jax.tree_util.tree_map(lambda x: jnp.stack([x, x, x]), sol))
    assert "batch (3,)" in batch.splitlines()[0]
    assert _line(batch, "status").endswith("completed: 3")


def _walk(parser, path="kresling"):
    yield path, parser.description or ""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _walk(sub, f"{path} {name}")
            for choice in action._choices_actions:
                yield f"{path} {choice.dest}", choice.help or ""
        else:
            yield f"{path} {'/'.join(action.option_strings) or action.dest}", action.help or ""


def test_cli_help_texts_are_plain_text():
    texts = list(_walk(build_parser()))
    assert len(texts) > 60
    for where, text in texts:
        assert "``" not in text and "`" not in text and "**" not in text, (where, text)


# --------------------------------------------------------------------------------------------
# Warnings
# --------------------------------------------------------------------------------------------


def test_warn_if_radians(capsys):
    assert warn_if_radians("grad", "--delta0", 0.96)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--delta0" in err and "angles are in degrees here" in err
    assert not warn_if_radians("grad", "--delta0", 55.0)
    assert not warn_if_radians("stability", "--start/--stop", [0.5, 2.0, 4.0])
    assert capsys.readouterr().err == ""


def test_stability_warns_that_angles_are_degrees(capsys):
    code = main(["stability", "--param", "delta0", "--start", "0.17", "--stop", "1.48", "--num",
                 "5", "--json"])
    assert code == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["values"][0] == 0.17
    warnings = [ln for ln in captured.err.splitlines() if "warning" in ln]
    assert any("delta0" in ln and "angles are in degrees here" in ln for ln in warnings)
    # All five designs are region I: no boundary in range, which is said too.
    assert any("boundary table is empty" in ln for ln in warnings)


def test_toml_scene_warnings_name_the_key(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text("modules = 2\ndelta0_deg = [0.96, 0.96]\ncompression = [0.5, 1.2]\n")
    sc = scenes.load_scene(path)
    cli_run._warn_scene(argparse.Namespace(scene=str(path)), sc)
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 2
    assert "scene key delta0_deg" in lines[0] and "angles are in degrees here" in lines[0]
    assert "scene key compression" in lines[1] and "module(s) 2 start at 1.2" in lines[1]
    assert "extension" in lines[1]
    assert math.isclose(float(sc.compression[1]), 1.2)


def test_cli_modal_states_the_frequency_unit_and_every_row(tmp_path, capsys):
    # 60 designs, as in test_modes: the compiled sweep is shared.
    out = tmp_path / "modal"
    assert main(["modal", "--num", "60", "--start", "10", "--stop", "85", "--out",
                 str(out)]) == 0
    text = capsys.readouterr().out.splitlines()
    assert "angular frequency omega (rad per time unit) in units of sqrt(k_a/m)" in text[1]
    # value, four frequencies, and whether B is stable, unstable or none
    rows = [ln for ln in text if len(ln.split()) == 6 and ln.split()[0][0].isdigit()]
    left_out = 60 - len(rows)
    assert 0 < left_out and f"{left_out} left out" in text[-1]
    first = [float(v) if v != "-" else None for v in rows[0].split()[:5]]
    saved = json.loads((out / "modal.json").read_text())
    assert first[0] == pytest.approx(10.0) and first[1] == pytest.approx(saved["A"]["axial"][0],
                                                                          abs=1e-4)
    assert "angular" in saved["frequency_unit"]
    meta = _io.load_metadata(out / "modal.npz")
    assert meta["units"]["values"] == "rad" and "angular" in meta["units"]["axial_A"]
