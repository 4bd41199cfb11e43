"""The front door: allowed ranges (docs/model.md, "Allowed ranges"), angles in degrees in TOML,
one index base per interface, and no lost work (``--out`` checked first, nothing left behind by
a failed run, oversized grids refused, Ctrl-C exits 130 with one line and the map resumes).

Everything here fails before anything is compiled, except the Ctrl-C test, which runs one tiny
basin map in a subprocess."""

from __future__ import annotations

import contextlib
import io
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kresling_jax as kj
from kresling_jax import _checks, _io, scenes


def _cli(argv) -> tuple[int, str, str]:
    from kresling_jax.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as e:  # argparse: bad option values
            code = e.code
    return code, out.getvalue(), err.getvalue()


def _one_error_line(err: str, command: str) -> str:
    """The last line of stderr is ``kresling COMMAND: error: ...``; no traceback."""
    assert "Traceback" not in err
    line = err.strip().splitlines()[-1]
    assert line.startswith(f"kresling {command}: error: "), err
    return line


# --------------------------------------------------------------------------------------------
# Allowed ranges: named in the user's own terms
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("argv", [
    ["grad", "stored_energy", "--delta0", "200"],
    ["stability", "--param", "R0", "--delta0", "200", "--json"],
    ["compress", "--delta0", "200", "--json"],
])
def test_cli_delta0_200_is_an_error_naming_the_option(argv):
    code, _, err = _cli(argv)
    line = _one_error_line(err, argv[0])
    assert code == 2 and "--delta0 must be in [0, 135) degrees" in line and "got 200" in line


def test_cli_delta0_range_follows_n():
    """The bound is 180 - 360/n degrees: 120 for n = 6, where 125 is refused and 119 not."""
    code, _, err = _cli(["grad", "stored_energy", "--n", "6", "--delta0", "125"])
    assert code == 2 and "[0, 120) degrees" in _one_error_line(err, "grad")
    assert math.degrees(_checks.delta0_max(6)) == pytest.approx(120.0)
    _checks.check_delta0("--delta0", 119.0, 6, degrees=True)


def test_delta0_bound_is_where_a_diagonal_spans_the_diameter():
    """At δ0 = π − 2π/n the diagonal's rest length is the largest a diagonal can have,
    √(1 + 4 R0²) (the chord of the diameter), and the second stress-free twist π − 2π/n − δ0
    is zero: below it b0 grows with δ0, beyond it b0 would fall again."""
    n, R0 = 8, 0.917
    top = _checks.delta0_max(n)
    _, b0 = kj.geometry.rest_lengths(n, R0, jnp.asarray([top - 1e-3, top, top + 1e-3]))
    assert float(b0[1]) == pytest.approx(math.sqrt(1 + 4 * R0**2), rel=1e-12)
    assert float(b0[0]) < float(b0[1]) and float(b0[2]) < float(b0[1])
    with pytest.raises(ValueError, match=r"delta0 must be in \[0, 2.35619\) rad"):
        kj.module(delta0=top)
    kj.module(delta0=top - 1e-9)
    kj.module(delta0=0.0)  # the untwisted prism


def test_toml_delta0_deg_200_names_the_key():
    with pytest.raises(ValueError, match=r"scene key 'delta0_deg' must be in \[0, 135\) degrees"):
        scenes.scene_from_dict(dict(delta0_deg=200.0))


def test_toml_scene_with_delta0_deg_200_leaves_no_out(tmp_path):
    toml = tmp_path / "s.toml"
    toml.write_text("delta0_deg = 200\n")
    code, _, err = _cli(["run", str(toml), "--out", str(tmp_path / "o")])
    assert code == 2 and "delta0_deg" in _one_error_line(err, "run")
    assert not (tmp_path / "o").exists()


def test_python_delta0_in_degrees_says_radians():
    with pytest.raises(ValueError, match=r"delta0 is in radians.*np\.radians\(55\)"):
        kj.module(delta0=55.0)
    np.testing.assert_allclose(float(kj.module(delta0=np.radians(55.0)).delta0),
                               math.radians(55.0))


@pytest.mark.parametrize("call, match", [
    (lambda: kj.module(n=2), r"n \(number of polygon sides\) must be an integer in \[3, 1024\]"),
    (lambda: kj.module(R0=0.0), "R0 must be > 0"),
    (lambda: kj.module(r_k=0.0), "r_k must be > 0"),
    (lambda: kj.module(r_c=-1.0), "r_c must be >= 0"),
    (lambda: kj.chain(kj.module(), damping_scale=-0.1), "damping_scale must be >= 0"),
    (lambda: kj.chain(kj.module(), thickness=1.0), r"thickness must be in \(0, 1\)"),
    (lambda: scenes.scene(kj.chain(kj.module()), 5.0), r"compression must be in \(0, 2\]"),
    (lambda: scenes.scene(kj.chain(kj.module()), 0.5, t1=0.0), "t1 must be > 0"),
    (lambda: kj.basins.basin_map("delta0", [np.radians(140.0)], [0.5]), r"values must be in \[0"),
    (lambda: kj.basins.basin_map("delta0", [1.0], [2.5]), r"compressions must be in \(0, 2\]"),
])
def test_python_ranges_name_the_argument(call, match):
    with pytest.raises((ValueError, TypeError), match=match):
        call()


@pytest.mark.parametrize("argv, match", [
    (["grad", "stored_energy", "--compression", "5"], "argument --compression: must be a "
     "finite number in (0, 2]"),
    (["run", "single55", "--t1", "0"], "argument --t1: must be a finite number > 0"),
    (["run", "single55", "--rtol", "1"], "argument --rtol: must be a finite number in (0, 1)"),
    (["basin", "--start", "50", "--stop", "60", "--num", "2", "--thickness", "1.5", "--out",
      "x"], "argument --thickness"),
    (["basin", "--start", "50", "--stop", "140", "--num", "2", "--out", "x"],
     "--stop (delta0) must be in [0, 135) degrees"),
    (["modal", "--n", "2", "--json"], "argument --n: must be an integer in [3, 1024]"),
])
def test_cli_ranges_name_the_option(tmp_path, monkeypatch, argv, match):
    monkeypatch.chdir(tmp_path)
    code, _, err = _cli(argv)
    assert code == 2 and match in _one_error_line(err, argv[0])
    assert not (tmp_path / "x").exists()


def test_grad_compression_5_was_an_energy_of_98_now_refused():
    """A start at 5 stress-free heights stretches every truss several times over."""
    with pytest.raises(ValueError, match=r"compression must be in \(0, 2\]"):
        kj.design.value_and_grad("stored_energy", kj.module(), compression=5.0)


# --------------------------------------------------------------------------------------------
# Angles in degrees in TOML; one index base per interface
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("table", ["base_motion", "panel_loads"])
def test_toml_phase_is_an_error_naming_its_unit(table):
    spec = dict(amplitude=0.01, frequency=0.3, phase=90) if table == "base_motion" else \
        dict(panel=1, force=[0.0, 0.0, 0.1], profile="harmonic", frequency=0.3, phase=90)
    data = {table: spec if table == "base_motion" else [spec]}
    with pytest.raises(ValueError, match=r"phase is no TOML key.*degrees.*phase_deg"):
        scenes.scene_from_dict(data)
    spec = {**{k: v for k, v in spec.items() if k != "phase"}, "phase_deg": 90}
    sc = scenes.scene_from_dict({table: spec if table == "base_motion" else [spec]})
    loaded = sc.loads.base if table == "base_motion" else sc.loads.panel_loads[0]
    assert float(loaded.phase) == pytest.approx(math.pi / 2, rel=1e-15)


def test_toml_trusses_count_from_one():
    ch = scenes.scene_from_dict(dict(modules=2, defects=[dict(
        module=2, family="vertical", trusses=[1, 2], stiffness=0.5)])).chain
    same = kj.chain(kj.module(), 2).with_defect(1, "vertical", [0, 1], 0.5)
    np.testing.assert_array_equal(ch.k_vertical, same.k_vertical)
    with pytest.raises(ValueError, match=r"trusses must be integers in \[1, 8\] \(1-based"):
        scenes.scene_from_dict(dict(defects=[dict(trusses=[0])]))
    with pytest.raises(ValueError, match=r"module must be an integer in \[1, 1\] \(1-based"):
        scenes.scene_from_dict(dict(defects=[dict(module=0)]))
    with pytest.raises(ValueError, match=r"module must be in \[0, 1\] \(0-based"):
        kj.chain(kj.module(), 2).with_defect(2, "vertical", 0)
    with pytest.raises(ValueError, match=r"truss index must be an integer in \[0, 7\] \(0-based"):
        kj.chain(kj.module(), 2).with_defect(0, "vertical", 8)


def test_fig12c_weakens_the_same_trusses_as_before():
    """The preset's defects, now written 1-based (trusses 1 and 2), weaken Python trusses 0 and
    1 of every module, as the 0-based [0, 1] did: its results do not change."""
    ch = scenes.get_scene("fig12c").chain
    expected = np.ones((4, 8))
    expected[:, :2] = 0.5
    np.testing.assert_array_equal(ch.k_vertical, expected)
    np.testing.assert_array_equal(ch.c_vertical, expected)
    np.testing.assert_array_equal(ch.k_diagonal, np.ones((4, 8)))


# --------------------------------------------------------------------------------------------
# No lost work
# --------------------------------------------------------------------------------------------


def test_oversized_stability_sweep_is_one_line():
    code, _, err = _cli(["stability", "--num", "100000000", "--json"])
    line = _one_error_line(err, "stability")
    assert code == 2 and line.count("\n") == 0 and "--num: 100,000,000 designs" in line
    assert "memory" in line or "2**31 - 1" in line


def test_oversized_basin_grid_is_one_line(tmp_path):
    out = tmp_path / "b"
    code, _, err = _cli(["basin", "--start", "50", "--stop", "60", "--num", "100000",
                         "--compression-num", "100000", "--out", str(out)])
    line = _one_error_line(err, "basin")
    assert code == 2 and "--num x --compression-num: 10,000,000,000 cells" in line
    assert "2**31 - 1" in line and not out.exists()


def test_grid_memory_estimate_names_the_option(monkeypatch):
    monkeypatch.setattr(_checks, "available_memory", lambda: 2**30)
    with pytest.raises(ValueError, match=r"--num: 1,000,000 designs need about 3.8 GiB of "
                                         r"memory, more than the 1.0 GiB available"):
        _checks.check_grid("--num", 10**6, per_item_bytes=4096, what="designs")
    _checks.check_grid("--num", 1000, per_item_bytes=4096, what="designs")


def test_long_sweeps_run_in_batches(monkeypatch):
    """Above `MAX_BATCH` entries a sweep runs in batches of that size: the same values."""
    from kresling_jax._runtime import batching

    monkeypatch.setattr(batching, "MAX_BATCH", 16)
    calls = []

    def square(v):
        calls.append(v.shape)
        return v**2

    v = jnp.arange(40.0)
    np.testing.assert_array_equal(batching.sweep("front_door_square", square, v), v**2)
    assert calls and all(shape == (16,) for shape in calls)


def test_unwritable_out_is_found_before_computing(tmp_path, monkeypatch):
    import kresling_jax.cli.basin as basin_cli

    monkeypatch.setattr(basin_cli, "basin_map", lambda *a, **k: pytest.fail("computed"))
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = _cli(["basin", "--start", "50", "--stop", "60", "--num", "2",
                         "--out", str(blocker / "sub")])
    assert code == 2 and "--out" in _one_error_line(err, "basin")


def test_out_probe_refuses_a_directory_that_takes_no_files(tmp_path, monkeypatch):
    def refuse(self, data):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(Path, "write_bytes", refuse)
    with pytest.raises(ValueError, match="--out .* is not writable"):
        _io.prepare_out_dir(tmp_path / "new", force=False)
    assert not (tmp_path / "new").exists()  # the directory it made is gone again


def test_validation_error_leaves_no_directory(tmp_path):
    """Refused while parsing (--t1 0), and refused by the run itself once --out is made (an
    off-axis kick in the axial model): neither leaves a directory."""
    for extra in (["--t1", "0"], ["--model", "axial"]):
        out = tmp_path / "o"
        code, _, err = _cli(["run", "fig12a" if "--model" in extra else "single55",
                             "--out", str(out), *extra])
        _one_error_line(err, "run")
        assert code == 2 and not out.exists(), extra


def test_complete_rerun_summary_has_no_nan(tmp_path):
    from kresling_jax.cli.basin import _rate_words

    bm = SimpleNamespace(num_cells=16, cells_computed=0, wall_time_s=0.0,
                         cells_per_second=float("nan"), compile_time_s=0.1)
    words = _rate_words(bm, tmp_path)
    assert "nan" not in words and "all 16 read back" in words


def test_forward_mode_through_simulate_names_forward_mode():
    ch = kj.chain(kj.module(), 1)

    def final(c):
        y0 = jnp.stack([jnp.asarray([c, 0.9, 0.0, 0.0])])
        return kj.simulate(ch, y0, 1.0, model="axial").y_final

    with pytest.raises(TypeError, match=r"adjoint=diffrax\.ForwardMode\(\)"):
        jax.jacfwd(final)(0.5)
    assert diffrax.ForwardMode  # the adjoint the message names exists


def _basin_argv(out: Path) -> list[str]:
    # Cells near the zero-stiffness point decide slowly (they run to t1 = 1000 here): each of
    # the 8 chunks takes a while, so that the map is interrupted after its first chunk.
    return [sys.executable, "-m", "kresling_jax", "basin", "--start", "66", "--stop", "67.5",
            "--num", "2", "--compression-num", "8", "--compression-start", "0.3",
            "--compression-stop", "0.6", "--chunk-size", "2", "--lanes", "2", "--devices",
            "1", "--t-max", "1000", "--out", str(out)]


def test_ctrl_c_during_a_basin_map_exits_130_and_the_rerun_resumes(tmp_path):
    out = tmp_path / "map"
    env = dict(os.environ, PYTHONUNBUFFERED="1")  # the suite's compilation caches
    proc = subprocess.Popen(_basin_argv(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)
    first = out / "chunk_00000.npz"
    deadline = time.monotonic() + 300
    while not first.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert first.exists(), proc.communicate()
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    reaction = time.monotonic() - sent
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    line = err.strip().splitlines()[-1]
    assert line.startswith("kresling basin: interrupted: ") and "of 8 chunks saved in" in line
    assert "rerun the same command to resume" in line
    assert reaction < 5.0, reaction
    saved = len(list(out.glob("chunk_*.npz")))
    assert 1 <= saved < 8

    again = subprocess.run(_basin_argv(out), capture_output=True, text=True, env=env,
                           timeout=600)
    assert again.returncode == 0, again.stderr
    assert f"resuming: {saved} of 8 chunks already in {out}" in again.stderr
    assert "nan" not in again.stdout
