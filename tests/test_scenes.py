"""Scenes: presets, TOML files, initial states, and the `kresling run` / `kresling scenes` CLI."""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

import kresling_jax as kj
from kresling_jax import scenes
from kresling_jax.cli import main
from kresling_jax.dynamics import full_total_energy

PAPER_PRESETS = ("fig9", "fig10a", "fig10b", "fig10c", "fig12a", "fig12b", "fig12c")


def test_presets_exist_and_say_what_they_are():
    listed = scenes.list_scenes()
    for name in PAPER_PRESETS:
        assert name in listed and listed[name]
    assert scenes.DEFAULT_SCENE == "fig10a"
    assert float(scenes.get_scene("fig10c").chain.damping_scale[0]) == 0.5
    sc = scenes.get_scene("fig12b")
    np.testing.assert_allclose(sc.omegas[3], [0.0, 0.4, 0.0])
    np.testing.assert_allclose(sc.velocities[3], [0.0, 0.0, 0.1])
    assert not scenes.get_scene("fig12c").chain.is_uniform


def test_initial_state_is_compressed_at_min_energy_twist_and_at_rest():
    sc = scenes.get_scene("fig10a")
    ya = scenes.initial_state(sc, "axial")
    np.testing.assert_allclose(ya[:, 0], 0.225 * np.arange(1, 5))
    phi = np.diff(np.concatenate([[0.0], np.asarray(ya[:, 1])]))
    mod = sc.chain.module(0)
    ref, ok = kj.min_energy_twist(mod, 0.225)
    assert ok
    np.testing.assert_allclose(phi, float(ref), rtol=1e-12)
    e = kj.energy.module_energy(mod, 0.225, jnp.linspace(-math.pi, math.pi, 2001))
    assert float(kj.energy.module_energy(mod, 0.225, ref)) <= float(e.min()) + 1e-12
    np.testing.assert_allclose(ya[:, 2:], 0.0)


def test_kick_enters_full_state_as_space_frame_angular_velocity():
    sc = scenes.get_scene("fig12a")
    y = scenes.initial_state(sc, "full")
    sol_like = kj.simulation._panel_quantities("full", y[None])
    omegas = np.asarray(sol_like[3][0])
    np.testing.assert_allclose(omegas[3], [0.0, 0.3, 0.0], atol=1e-14)
    np.testing.assert_allclose(y[3, 7:10], [0.0, 0.0, 0.1])
    # kinetic energy of the kick: ½ m v² + ½ ω·I ω with I_xx = m R0²/4
    ke = full_total_energy(sc.chain, y) - full_total_energy(sc.chain, y.at[:, 7:].set(0.0))
    R0 = 0.917
    np.testing.assert_allclose(ke, 0.5 * 0.1**2 + 0.5 * (R0**2 / 4) * 0.3**2, rtol=1e-12)


def test_toml_scene_round_trip(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text(
        'description = "two modules of opposite chirality"\n'
        "modules = 2\n"
        "delta0_deg = [50.0, 40.0]\n"
        "chirality = [1, -1]\n"
        "compression = [0.5, 0.6]\n"
        "t1 = 5.0\n"
        "num_saves = 11\n"
        "[[kicks]]\npanel = 2\nomega = [0.1, 0.0, 0.0]\n"
        '[[defects]]\nmodule = 1\nfamily = "diagonal"\ntrusses = [4]\nstiffness = 0.8\n'
    )
    sc = scenes.load_scene(f)
    assert sc.name == "mine" and sc.chain.chirality == (1, -1)
    np.testing.assert_allclose(np.degrees(sc.chain.delta0), [50.0, 40.0])
    # TOML truss 4 (1-based) is the Python truss index 3.
    assert float(sc.chain.k_diagonal[0, 3]) == 0.8
    assert np.sum(np.asarray(sc.chain.k_diagonal) != 1.0) == 1
    assert scenes.choose_model(sc)[0] == "full"
    ya = scenes.initial_state(sc, "axial")
    assert float(ya[1, 1] - ya[0, 1]) < 0  # the left-handed module twists the other way


@pytest.mark.parametrize(
    "text,match",
    [
        ("modules = 2\nbogus = 1\n", "unknown scene keys"),
        ("modules = 2\ndelta0_deg = [1.0]\n", "2 entries"),
        ("compression = -0.1\n", "compression"),
        ('delta0_deg = "fifty"\n', "delta0_deg"),
        ("[[kicks]]\npanel = 3\n", "panel"),
        ('[[defects]]\nmodule = 1\nfamily = "lateral"\n', "family"),
        ("t1 = 0.0\n", "t1"),
        ("n = 2\n", "n"),
        ("modules = [\n", "not valid TOML"),
    ],
)
def test_bad_toml_scenes_give_clear_errors(tmp_path, text, match):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises((ValueError, TypeError), match=match):
        scenes.load_scene(f)


def test_unknown_preset():
    with pytest.raises(ValueError, match="unknown scene"):
        scenes.get_scene("fig99")


@pytest.mark.smoke
def test_cli_scenes_lists_presets(capsys):
    assert main(["scenes", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["default"] == "fig10a" and set(PAPER_PRESETS) <= set(out["scenes"])


@pytest.mark.smoke
def test_cli_run_json_and_files(tmp_path, capsys):
    out_dir = tmp_path / "run"
    code = main(["run", "single55", "--out", str(out_dir), "--json", "--t1", "20",
                 "--no-until-decided", "--rtol", "1e-6", "--atol", "1e-8"])
    assert code == 0
    rep = json.loads(capsys.readouterr().out)
    for key in ("model", "final_heights", "final_twists", "deployed", "t_final", "num_steps",
                "solver", "rtol", "atol"):
        assert key in rep
    assert rep["model"] == "axial" and rep["solver"] == "tsit5" and rep["t_final"] == 20.0
    assert len(rep["final_heights"]) == 1
    with np.load(out_dir / "trajectory.npz") as data:
        assert data["positions"].shape[1:] == (1, 3)
        np.testing.assert_allclose(data["module_heights"][-1], rep["final_heights"])
    assert (out_dir / "trajectory.png").stat().st_size > 1000
    # existing results are not overwritten without --force
    assert main(["run", "single55", "--out", str(out_dir), "--t1", "20"]) == 2
    assert "--force" in capsys.readouterr().err


def test_cli_run_reports_failure_with_nonzero_exit(tmp_path, capsys):
    code = main(["run", "single55", "--out", str(tmp_path / "r"), "--json", "--max-steps", "5"])
    assert code == 1
    captured = capsys.readouterr()
    assert json.loads(captured.out)["status"] == "max_steps"
    assert "max_steps" in captured.err


def test_cli_bad_input_is_a_clean_error(capsys):
    assert main(["run", "no-such-scene"]) == 2
    assert "unknown scene" in capsys.readouterr().err
    assert main(["run", "single55", "--rtol", "2"]) == 2
    assert "rtol" in capsys.readouterr().err
