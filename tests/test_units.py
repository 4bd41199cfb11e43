"""Physical units (`kresling_jax.units`, ``--units``): the scales of the three numbers, their
parsing, and the commands' physical outputs against their nondimensional ones."""

import json
import math

import numpy as np
import pytest

from kresling_jax import scenes
from kresling_jax.cli import main
from kresling_jax.cli._common import convert_output
from kresling_jax.units import KINDS, Units, parse_units, units, units_from_table

SPEC = "length_mm=50,stiffness_N_per_m=200,mass_g=2"
U = units(50.0, 200.0, 2.0)


def test_scales_are_those_of_the_three_numbers():
    # h0 = 50 mm, k_a = 200 N/m, m = 2 g = 0.002 kg.
    assert U.force(1.0) == pytest.approx(200.0 * 0.05)  # k_a h0 in N
    assert U.energy(1.0) == pytest.approx(200.0 * 0.05**2 * 1e3)  # k_a h0^2 in mJ
    assert U.torque(1.0) == pytest.approx(200.0 * 0.05 * 50.0)  # N mm
    assert U.time(1.0) == pytest.approx(math.sqrt(0.002 / 200.0))
    assert U.frequency(1.0) == pytest.approx(math.sqrt(200.0 / 0.002) / (2 * math.pi))
    assert U.velocity(1.0) == pytest.approx(50.0 / math.sqrt(0.002 / 200.0))
    assert U.to_physical("damping", 1.0) == pytest.approx(math.sqrt(200.0 * 0.002))
    # Consistent: force = stiffness x length, energy = force x length, velocity = length/time.
    assert U.factor("force") == pytest.approx(U.factor("stiffness") * U.factor("length") / 1e3)
    assert U.factor("energy") == pytest.approx(U.factor("force") * U.factor("length") / 1e3
                                               * 1e3)
    assert U.factor("velocity") == pytest.approx(U.factor("length") / U.factor("time"))
    for kind in KINDS:
        assert U.from_physical(kind, U.to_physical(kind, 3.0)) == pytest.approx(3.0)


def test_parsing_and_its_errors(tmp_path):
    assert parse_units(SPEC) == U
    assert parse_units("mass_g=2, length_mm=50 ,stiffness_N_per_m=200") == U
    f = tmp_path / "u.toml"
    f.write_text("[units]\nlength_mm = 50\nstiffness_N_per_m = 200\nmass_g = 2\n")
    assert parse_units(str(f)) == U
    for spec, match in [("length_mm=50,stiffness_N_per_m=200", "missing key.*mass_g"),
                        (SPEC + ",colour=3", "unknown key.*colour"),
                        ("length_mm=-5,stiffness_N_per_m=200,mass_g=2", "length_mm must be"),
                        ("length_mm=50,stiffness_N_per_m=inf,mass_g=2", "stiffness_N_per_m"),
                        ("length_mm=x,stiffness_N_per_m=200,mass_g=2", "length_mm must be a"),
                        ("length_mm", "KEY=VALUE")]:
        with pytest.raises(ValueError, match=match):
            parse_units(spec)
    with pytest.raises(ValueError, match="mass_g must be"):
        Units(length_mm=1.0, stiffness_N_per_m=1.0, mass_g=0.0)
    with pytest.raises(ValueError, match=r"\[units\]"):
        units_from_table({"length_mm": 1})


def test_convert_output_walks_nested_fields():
    data = {"height": [1.0, 0.5], "snaps": [{"height": 0.9, "module": 1}], "B": {"f": None}}
    kinds = {"height": "length", "snaps.height": "length", "snaps.module": "1-based",
             "B.f": "frequency", "absent": "force"}
    out = convert_output(data, kinds, U)
    assert out["height"] == [50.0, 25.0] and out["snaps"][0]["height"] == pytest.approx(45.0)
    assert out["snaps"][0]["module"] == 1 and out["B"]["f"] is None
    assert out["field_units"] == {"height": "mm", "snaps.height": "mm", "snaps.module": "1-based",
                                  "B.f": "Hz"}
    assert out["units"] == U.as_dict() and data["height"] == [1.0, 0.5]  # not changed
    same = convert_output(data, kinds, None)
    assert same["height"] == [1.0, 0.5] and same["units"] == "nondimensional"
    assert same["field_units"]["height"] == "h0"


def test_compress_in_physical_units_scales_the_nondimensional_test(capsys):
    base = ["compress", "--num", "21", "--stop", "0.3", "--json"]
    assert main(base) == 0
    nd = json.loads(capsys.readouterr().out)
    assert main(base + ["--units", SPEC]) == 0
    ph = json.loads(capsys.readouterr().out)
    assert nd["units"] == "nondimensional" and ph["units"] == U.as_dict()
    assert ph["field_units"]["force"] == "N" and ph["field_units"]["height"] == "mm"
    assert nd["field_units"]["force"] == "k_a h0"
    np.testing.assert_allclose(ph["force"], np.asarray(nd["force"]) * 200.0 * 0.05,
                               rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(ph["height"], np.asarray(nd["height"]) * 50.0, rtol=1e-12)
    np.testing.assert_allclose(ph["energy"], np.asarray(nd["energy"]) * 500.0, rtol=1e-12)  # mJ
    assert [e["height"] for e in ph["snaps"]] == pytest.approx(
        [50.0 * e["height"] for e in nd["snaps"]], rel=1e-12)
    # The radius in mm: R0 = radius / h0.
    assert main(base + ["--units", SPEC, "--radius-mm", "45.85"]) == 0
    again = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(again["force"], ph["force"], rtol=1e-9)


def test_modal_in_hz(capsys):
    # 60 designs, as in test_modes: the compiled sweep is shared.
    base = ["modal", "--num", "60", "--start", "10", "--stop", "85", "--json"]
    assert main(base) == 0
    nd = json.loads(capsys.readouterr().out)
    assert main(base + ["--units", SPEC]) == 0
    ph = json.loads(capsys.readouterr().out)
    hz = math.sqrt(200.0 / 0.002) / (2 * math.pi)  # Ω/(2π) √(k_a/m)
    for branch in ("A", "B"):
        for key in ("axial", "off_axis"):
            a = np.array([np.nan if v is None else v for v in nd[branch][key]])
            b = np.array([np.nan if v is None else v for v in ph[branch][key]])
            np.testing.assert_allclose(b, a * hz, rtol=1e-12)
    assert ph["field_units"]["A.axial"] == "Hz" and "Hz" in ph["frequency_unit"]
    assert ph["values"] == nd["values"]  # degrees stay degrees


def test_scene_and_problem_files_take_a_units_table(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("modules = 1\n[units]\nlength_mm = 50\nstiffness_N_per_m = 200\n"
                    "mass_g = 2\n")
    assert scenes.scene_units(path) == U
    sc = scenes.load_scene(path)
    assert sc.chain.num_modules == 1  # the scene itself stays nondimensional
    assert scenes.scene_units("fig10a") is None
    path.write_text("modules = 1\n[units]\nlength_mm = 50\n")
    with pytest.raises(ValueError, match="missing"):
        scenes.load_scene(path)
    from kresling_jax.cli.optimize import load_problem

    prob = tmp_path / "p.toml"
    prob.write_text('problem = "frequency_ratio"\n[units]\nlength_mm = 50\n'
                    'stiffness_N_per_m = 200\nmass_g = 2\n')
    assert load_problem(prob)["units"] == U
    prob.write_text('problem = "frequency_ratio"\n[units]\nlength_mm = 50\nfoo = 1\n')
    with pytest.raises(ValueError, match="unknown key"):
        load_problem(prob)


def test_every_computing_command_takes_units():
    from kresling_jax.cli import build_parser

    # scenes lists presets; optimize reads a [units] table from its problem file; calibrate
    # works in mm and N already; view draws a run as it was written.
    without = {"scenes", "optimize", "calibrate", "view"}
    subs = build_parser()._subparsers._group_actions[0].choices
    for name, sub in subs.items():
        options = {o for a in sub._actions for o in a.option_strings}
        assert ("--units" in options) == (name not in without), name
