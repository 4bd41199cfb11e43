"""Robustness (issue 8): numerical extremes, bad input, failures reported and not hidden, data
safety and determinism, across statics, dynamics, modes, scenes, the CLI and basin maps.

Every case either returns a finite, physically checked answer (energy balance, symmetry,
closed forms) or says that it failed: a `Status`/`ok` flag per batch element, or a
`ValueError`/`TypeError`/`FileNotFoundError` naming the field at the Python API, exit code 2
with a message (no traceback) at the CLI. Compiled functions are module-scoped and shapes few,
so that JIT compilation stays cheap; hypothesis runs derandomized with few examples.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import kresling_jax as kj
from kresling_jax import _io, modes, scenes, statics
from kresling_jax.simulation import Status

FUZZ = settings(max_examples=25, deadline=None, derandomize=True, database=None,
                suppress_health_check=list(HealthCheck))


def _leaves_finite(tree) -> bool:
    return all(bool(np.all(np.isfinite(np.asarray(x)))) for x in jax.tree_util.tree_leaves(tree)
               if eqx.is_inexact_array(x))


def _solution_floats(sol) -> dict:
    return {k: np.asarray(getattr(sol, k)) for k in (
        "ys", "y_final", "positions", "euler", "velocities", "omegas", "module_heights",
        "module_twists", "energy", "final_module_heights", "final_module_twists")}


def _assert_valid_or_flagged(sol):
    """Never a NaN/Inf in a solution that says it is ok (per batch element)."""
    ok = np.asarray(sol.ok)
    for name, arr in _solution_floats(sol).items():
        bad = ~np.isfinite(arr).reshape(*ok.shape, -1).all(-1) if ok.ndim else ~np.all(
            np.isfinite(arr))
        assert not np.any(bad & ok), f"{name} is non-finite in a run reported ok"


def _raised_by_us(err: BaseException) -> bool:
    """The innermost frame of the error is kresling_jax's own validation, not JAX/NumPy."""
    tb = err.__traceback__
    while tb.tb_next is not None:
        tb = tb.tb_next
    return "kresling_jax" in tb.tb_frame.f_code.co_filename


# ============================================================================================
# 2. Input validation: Python API, TOML scenes, CLI
# ============================================================================================


@pytest.mark.parametrize(
    "data, match",
    [
        (dict(n=10**12), "'n' must be an integer in"),
        (dict(n=2), "'n' must be an integer in"),
        (dict(num_saves=10**12), "num_saves must be an integer in"),
        (dict(settle_tol=math.inf), "settle_tol"),
        (dict(compression=["a"]), "compression must be a number"),
        (dict(kicks=[dict(panel=1, velocity=["a", 1, 2])]), r"kicks\[0\].velocity"),
        (dict(kicks=[dict(panel=1, omega={"x": 1})]), r"kicks\[0\].omega"),
        (dict(defects=[dict(trusses=[])]), "at least one truss"),
        (dict(defects=[dict(trusses=1.5)]), "truss must be an integer index"),
        (dict(defects=[dict(stiffness=[0.5, 0.5])]), "stiffness must be a scalar or"),
        (dict(name="../../elsewhere"), "scene key 'name'"),
        (dict(name=""), "scene key 'name'"),
        (dict(delta0_deg=math.nan), "delta0 must be finite"),
        (dict(R0=-1.0), "R0 must be > 0"),
        (dict(modules=2, chirality=[1]), "'chirality' must have 2 entries"),
    ],
)
def test_scene_gaps_found_by_fuzzing_are_clean_errors(data, match):
    with pytest.raises((ValueError, TypeError), match=match) as info:
        scenes.scene_from_dict(data)
    assert _raised_by_us(info.value)


def test_with_defect_validates_trusses_and_factors():
    ch = kj.chain(kj.module(n=6), 2)
    for kwargs, err, match in [
        (dict(truss=[]), ValueError, "at least one"),
        (dict(truss="01"), TypeError, "truss must be"),
        (dict(truss=[0, 1], stiffness=[0.5, 0.5, 0.5]), ValueError, "one entry per truss"),
        (dict(truss=6), ValueError, r"\[0, 5\]"),
        (dict(truss=0, damping=-1.0), ValueError, "damping must be >= 0"),
    ]:
        with pytest.raises(err, match=match):
            ch.with_defect(0, "vertical", **kwargs)
    # Per-truss factors remain allowed.
    hurt = ch.with_defect(1, "diagonal", [0, 2], stiffness=[0.5, 0.25])
    np.testing.assert_array_equal(hurt.k_diagonal[1], [0.5, 1, 0.25, 1, 1, 1])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(settle_tol=math.inf), "settle_tol"),
        (dict(settle_tol=True), "settle_tol"),
        (dict(rtol=math.nan), "rtol"),
        (dict(atol=1.5), "atol"),
        (dict(max_steps=2.5), "max_steps"),
        (dict(t1=math.nan), "t1"),
        (dict(t1=0.0), "t1"),
    ],
)
def test_simulate_rejects_bad_options_before_compiling(kwargs, match):
    ch = kj.chain(kj.module())
    args = dict(t1=1.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        kj.simulate(ch, jnp.zeros((1, 4)), args.pop("t1"), model="axial", **args)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: kj.module(n=2.0), "n"),
        (lambda: kj.module(n=True), "n"),
        (lambda: kj.module(R0=0.0), "R0"),
        (lambda: kj.module(R0="big"), "R0"),
        (lambda: kj.module(delta0=math.inf), "delta0"),
        (lambda: kj.module(r_k=-1.0), "r_k"),
        (lambda: kj.module(r_c=math.nan), "r_c"),
        (lambda: kj.module(chirality=0), "chirality"),
        (lambda: kj.chain(kj.module(), 0), "num_modules"),
        (lambda: kj.chain([kj.module(n=6), kj.module(n=8)]), "n must match"),
        (lambda: kj.chain([kj.module(R0=1.0), kj.module(R0=0.5)]), "R0 must match"),
        (lambda: kj.chain(kj.module(), mass=1.0, density=1.0), "mass and density"),
        (lambda: kj.chain(kj.module(), 2, damping_scale=[1.0, 2.0, 3.0]), "damping_scale"),
        (lambda: kj.chain(kj.module(), thickness=0.0), "thickness"),
        (lambda: kj.chain(kj.module(), damping_rule="viscous"), "damping_rule"),
        (lambda: statics.stability_sweep("n", [3.0], kj.module()), "param"),
        (lambda: statics.stability_sweep("delta0", [[0.5]], kj.module()), "values"),
        (lambda: modes.chain_modes(kj.chain(kj.module(), 2), jnp.zeros((1, 6))), "coords"),
    ],
)
def test_python_api_errors_name_the_field(call, match):
    with pytest.raises((ValueError, TypeError), match=match) as info:
        call()
    assert _raised_by_us(info.value)


# --- fuzzing the TOML loader and `kresling run` ---------------------------------------------

_GOOD = dict(name="fuzz", modules=1, n=8, R0=0.917, delta0_deg=55.0, compression=0.5, t1=1.0,
             num_saves=3)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return {math.inf: "inf", -math.inf: "-inf"}.get(v, "nan" if v != v else repr(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def _to_toml(data: dict) -> str:
    lines, tables = [], []
    for k, v in data.items():
        if isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            tables.append((k, v))
        else:
            lines.append(f"{json.dumps(k)} = {_toml_value(v)}")
    for k, rows in tables:
        for row in rows:
            lines.append(f"[[{k}]]")
            lines += [f"{json.dumps(a)} = {_toml_value(b)}" for a, b in row.items()]
    return "\n".join(lines) + "\n"


_scalars = st.one_of(
    st.integers(-10, 40), st.integers(-2**63, 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True), st.floats(-5, 5), st.booleans(),
    st.text(max_size=6), st.sampled_from(["min_energy", "stress_free", "critical", "vertical"]),
)
_values = st.recursive(_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=4), inner, max_size=3)),
    max_leaves=8)
_keys = st.sampled_from(sorted(scenes._TOML_KEYS) + ["bogus", "delta0", "panel"])
_table = st.dictionaries(st.sampled_from(["panel", "velocity", "omega", "module", "family",
                                          "trusses", "stiffness", "damping", "x"]), _values,
                         max_size=4)
_scene_dicts = st.builds(
    lambda base, extra, kicks, defects: {**base, **extra, **kicks, **defects},
    st.just(_GOOD) | st.just({}),
    st.dictionaries(_keys, _values, max_size=4),
    st.just({}) | st.builds(lambda t: {"kicks": t}, st.lists(_table, min_size=1, max_size=2)),
    st.just({}) | st.builds(lambda t: {"defects": t}, st.lists(_table, min_size=1,
                                                               max_size=2)),
)
_garbage = st.one_of(st.binary(max_size=200).map(lambda b: b),
                     st.text(max_size=200).map(lambda s: s.encode("utf-8", "replace")))


def _check_loaded_or_clean(path):
    try:
        sc = scenes.load_scene(path)
    except (ValueError, TypeError, FileNotFoundError) as err:
        assert str(err), "an error without a message"
        assert _raised_by_us(err), f"error raised outside kresling_jax: {err!r}"
        return None
    assert isinstance(sc, scenes.Scene)
    assert _leaves_finite(sc)
    return sc


@FUZZ
@given(data=_scene_dicts)
def test_fuzz_load_scene_structured(data):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d, "s.toml")
        path.write_text(_to_toml(data), encoding="utf-8", errors="surrogatepass")
        _check_loaded_or_clean(path)


@FUZZ
@given(blob=_garbage)
def test_fuzz_load_scene_garbage_bytes(blob):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d, "s.toml")
        path.write_bytes(blob)
        _check_loaded_or_clean(path)


def test_load_scene_missing_file_and_directory(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        scenes.load_scene(tmp_path / "nope.toml")
    (tmp_path / "dir.toml").mkdir()
    with pytest.raises(FileNotFoundError, match="not found"):
        scenes.load_scene(tmp_path / "dir.toml")


def _cli(argv) -> tuple[int, str, str]:
    from kresling_jax.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as e:  # argparse: bad option values
            code = e.code
    return code, out.getvalue(), err.getvalue()


# One key of a valid one-module scene replaced by a random value: shapes that change the
# compiled program (modules, n, kicks, chirality, twist rule) are mostly invalid here.
_cli_mutations = st.one_of(
    # Numbers in or near the allowed ranges: these scenes run (and may fail at run time).
    st.tuples(st.just("R0"), st.floats(0.05, 5.0)),
    st.tuples(st.just("delta0_deg"), st.floats(-10.0, 200.0)),
    st.tuples(st.just("r_k"), st.floats(1e-3, 1e3)),
    st.tuples(st.just("compression"), st.floats(1e-3, 3.0)),
    st.tuples(st.just("t1"), st.floats(0.1, 3.0)),
    st.tuples(st.just("damping_scale"), st.floats(0.0, 100.0)),
    st.tuples(st.sampled_from(["R0", "delta0_deg", "r_k", "r_c", "compression", "t1", "mass",
                               "damping_scale", "contact_stiffness", "thickness", "settle_tol",
                               "name", "bogus"]), _values),
    st.tuples(st.sampled_from(["modules", "n", "num_saves", "chirality", "twist_rule",
                               "damping_rule"]),
              st.one_of(st.integers(-5, 0), st.floats(allow_nan=True), st.text(max_size=3),
                        st.lists(st.integers(), max_size=2), st.just(10**15))),
)


@settings(max_examples=20, deadline=None, derandomize=True, database=None,
          suppress_health_check=list(HealthCheck))
@given(mutation=_cli_mutations)
def test_fuzz_cli_run(mutation):
    key, value = mutation
    data = dict(_GOOD, **{key: value})
    with tempfile.TemporaryDirectory() as d:
        path = Path(d, "s.toml")
        path.write_text(_to_toml(data), encoding="utf-8", errors="surrogatepass")
        code, out, err = _cli(["run", str(path), "--out", str(Path(d, "out")), "--json"])
        assert "Traceback" not in err
        assert code in (0, 1, 2), (code, err)
        if code == 2:
            assert "error:" in err
        else:
            summary = json.loads(out)
            assert summary["ok"] == (code == 0)
            if code == 1:
                assert "error:" in err and summary["status"] in ("max_steps", "nonfinite",
                                                                 "failed")


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--t1", "nan"], "t1"),
        (["--t1", "-3"], "t1"),
        (["--rtol", "2"], "rtol"),
        (["--atol", "0"], "atol"),
        (["--max-steps", "0"], "max_steps"),
        (["--model", "axial", "--t1", "1"], None),  # fine: the default scene is axisymmetric
    ],
)
def test_cli_run_bad_options_exit_2_with_message(tmp_path, extra, match):
    code, _, err = _cli(["run", "single55", "--out", str(tmp_path / "o"), *extra]
                        if match else ["run", "nope-scene", *extra])
    assert code == 2 and "Traceback" not in err
    assert "error" in err and (match is None or match in err)


def test_cli_unwritable_out_is_a_clean_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = _cli(["run", "single55", "--t1", "1", "--out", str(blocker / "sub")])
    assert code == 2 and "error:" in err and "Traceback" not in err
