"""Robustness: numerical extremes, bad input, failures reported and not hidden, data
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
import re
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
        (dict(n=10**12), r"'n' \(number of polygon sides\) must be an integer in \[3, 1024\]"),
        (dict(n=2), r"'n' \(number of polygon sides\) must be an integer in \[3, 1024\]"),
        (dict(num_saves=10**12), "num_saves must be an integer in"),
        (dict(settle_tol=math.inf), "settle_tol"),
        (dict(compression=["a"]), "'compression' must be a real number"),
        (dict(kicks=[dict(panel=1, velocity=["a", 1, 2])]), r"kicks\[0\].velocity"),
        (dict(kicks=[dict(panel=1, omega={"x": 1})]), r"kicks\[0\].omega"),
        (dict(defects=[dict(trusses=[])]), "at least one truss"),
        (dict(defects=[dict(trusses=1.5)]), r"trusses must be integers in \[1, 8\] \(1-based"),
        (dict(defects=[dict(trusses=[0])]), r"trusses must be integers in \[1, 8\] \(1-based"),
        (dict(defects=[dict(stiffness=[0.5, 0.5])]), "stiffness must be a scalar or"),
        (dict(name="../../elsewhere"), "scene key 'name'"),
        (dict(name=""), "scene key 'name'"),
        (dict(delta0_deg=math.nan), "'delta0_deg' must be finite"),
        (dict(delta0_deg=200.0), r"'delta0_deg' must be in \[0, 135\) degrees"),
        (dict(R0=-1.0), "'R0' must be > 0"),
        (dict(compression=2.5), r"'compression' must be in \(0, 2\]"),
        (dict(base_motion=dict(amplitude=0.1, frequency=1.0, phase=1.0)), "phase_deg"),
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
        # Found here: negative and zero radii were swept and classified (R0 enters as R0²).
        (lambda: statics.stability_sweep("R0", [-1.0, 0.5], kj.module()), "R0 must be > 0"),
        (lambda: statics.energy_map("R0", [0.0], kj.module(), [0.5]), "R0 must be > 0"),
        (lambda: statics.stability_sweep("delta0", [math.nan], kj.module()), "finite"),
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
_keys = st.sampled_from(sorted(scenes._toml._TOML_KEYS) + ["bogus", "delta0", "panel"])
_table = st.dictionaries(st.sampled_from([
    "panel", "velocity", "omega", "module", "family", "trusses", "stiffness", "damping", "x",
    "force", "torque", "profile", "frequency", "phase", "phase_deg", "ramp_time", "amplitude"]),
    _values | st.sampled_from([0, 1, 8, 9, [1, 2], [0], 90.0, "harmonic", "ramp"]), max_size=4)
_scene_dicts = st.builds(
    lambda base, extra, tables: {**base, **extra, **tables},
    st.just(_GOOD) | st.just({}),
    st.dictionaries(_keys, _values, max_size=4),
    st.dictionaries(st.sampled_from(["kicks", "defects", "panel_loads"]),
                    st.lists(_table, min_size=1, max_size=2), max_size=2)
    | st.builds(lambda t: {"base_motion": t}, _table),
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


from kresling_jax.cli.optimize import KEYS as _PROBLEM_KEYS  # noqa: E402


@FUZZ
@given(blob=_garbage | _scene_dicts.map(lambda d: _to_toml(d).encode("utf-8", "surrogatepass"))
       | st.builds(lambda name, extra: _to_toml({"problem": name, **extra}).encode(
           "utf-8", "surrogatepass"), st.sampled_from(["max_compaction", "frequency_ratio",
                                                      "nope"]),
                   st.dictionaries(st.sampled_from(sorted(set().union(*_PROBLEM_KEYS.values()))
                                                   + ["bogus"]),
                                   _values | st.sampled_from([[40.0, 66.0], [[55.0, 1.0]],
                                                              [0.6, 1.6], 200.0, 0]),
                                   max_size=4)))
def test_fuzz_load_problem(blob):
    """The `kresling optimize` problem loader (parsing, key and value checks): a dict or a
    clean error naming the key."""
    from kresling_jax.cli.optimize import load_problem

    with tempfile.TemporaryDirectory() as d:
        path = Path(d, "p.toml")
        path.write_bytes(blob)
        try:
            data = load_problem(path)
        except ValueError as err:
            assert str(err) and _raised_by_us(err)
        else:
            assert isinstance(data, dict) and "problem" in data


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


class _Reached(Exception):
    """Raised in place of the computation: the command line accepted its input."""


# The computation each command reaches once its input is valid (replaced by `_Reached`).
_COMPUTE = {
    "run": ("kresling_jax.cli.run", "run_scene"),
    "stability": ("kresling_jax.cli.stability", "states_of"),
    "modal": ("kresling_jax.cli.modal", "states_of"),
    "basin": ("kresling_jax.cli.basin", "basin_map"),
    "optimize": ("kresling_jax.cli.optimize", "solve"),
    "grad": ("kresling_jax.cli.grad", "value_and_grad"),
    "compress": ("kresling_jax.cli.compress", "compression_test"),
    "response": ("kresling_jax.response", "equilibrium_coords"),
    # the first draw, before either mode's engine call
    "reliability": ("kresling_jax.reliability", "sample"),
}
# Options that change the process (float policy, device count, distributed start): not fuzzed.
_PROCESS_OPTIONS = {"--precision", "--devices", "--coordinator", "--num-processes",
                    "--process-id", "--coordinator-timeout", "-h", "--help"}


def _options(command: str) -> list[tuple[str, object]]:
    """``(option, nargs)`` of every option of `command`, from its parser."""
    from kresling_jax.cli import build_parser

    sub = build_parser(only=command)._subparsers._group_actions[0].choices[command]
    return [(a.option_strings[-1], a.nargs if a.nargs is not None else
             (0 if a.const is not None or a.default is False else 1))
            for a in sub._actions if a.option_strings
            and not set(a.option_strings) & _PROCESS_OPTIONS]


_texts = st.one_of(
    st.sampled_from(["0", "-1", "1", "2", "3", "8", "55", "200", "0.5", "1e9", "nan", "inf",
                     "-inf", "abc", "", "delta0", "R0", "1e-300", "2147483648"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10**12, 10**12).map(str), st.text(max_size=4))


@st.composite
def _argvs(draw):
    command = draw(st.sampled_from(sorted(_COMPUTE)))
    argv = [command]
    if command in ("run", "grad", "optimize"):
        argv.append(draw(st.sampled_from({
            "run": ["single55", "fig12c", "nope", "x.toml"],
            "grad": ["stored_energy", "compaction_ratio", "deployed_height", "nope"],
            "optimize": ["nope.toml"]}[command])))
    options = _options(command)
    for name, nargs in draw(st.lists(st.sampled_from(options), max_size=5)):
        argv.append(name)
        count = {"?": 1, "*": 1, "+": 1}.get(nargs, nargs)
        argv += [draw(_texts) for _ in range(int(count))]
    if command == "basin" and "--start" not in argv:
        argv += ["--start", "50", "--stop", "60", "--num", "2"]
    return argv


@settings(max_examples=60, deadline=None, derandomize=True, database=None,
          suppress_health_check=list(HealthCheck))
@given(argv=_argvs())
def test_fuzz_cli_arguments(argv, monkeypatch_module):
    """Random option lists from every command's real option names, with random values: the
    command line either accepts them (and reaches its computation, replaced here) or ends in
    exit status 2 with one ``kresling CMD: error: ...`` line, never a traceback."""
    here = os.getcwd()
    with tempfile.TemporaryDirectory() as d:
        os.chdir(d)  # every --out, and the default runs/..., inside it
        try:
            code, _, err = _cli(argv)
        except _Reached:
            return
        finally:
            os.chdir(here)
        assert "Traceback" not in err
        if code == 0:
            return  # e.g. grad --list
        assert code == 2, (argv, code, err)
        last = err.strip().splitlines()[-1]
        assert last.startswith(f"kresling {argv[0]}: error: ") or last.startswith(
            "kresling: error: "), (argv, err)


@pytest.fixture(scope="module")
def monkeypatch_module():
    import importlib

    mp = pytest.MonkeyPatch()

    def reached(*args, **kwargs):
        raise _Reached

    for module, name in _COMPUTE.values():
        mp.setattr(importlib.import_module(module), name, reached)
    yield mp
    mp.undo()


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--t1", "nan"], "t1"),
        (["--t1", "-3"], "t1"),
        (["--rtol", "2"], "rtol"),
        (["--atol", "0"], "atol"),
        (["--max-steps", "0"], "--max-steps"),
        (["--model", "axial", "--t1", "1"], None),  # fine: the default scene is axisymmetric
    ],
)
def test_cli_run_bad_options_exit_2_with_message(tmp_path, extra, match):
    code, _, err = _cli(["run", "single55", "--out", str(tmp_path / "o"), *extra]
                        if match else ["run", "nope-scene", *extra])
    assert code == 2 and "Traceback" not in err
    assert "error" in err and (match is None or match in err)


@pytest.mark.parametrize(
    "argv, match",
    [
        (["stability", "--param", "R0", "--start", "-1", "--stop", "2", "--num", "3",
          "--json"], "--start (R0) must be > 0"),
        (["stability", "--start", "nan", "--json"], "--start"),
        (["stability", "--n", "2", "--json"], "argument --n: must be an integer in [3, 1024]"),
        (["modal", "--R0", "0", "--json"], "argument --R0: must be a finite number > 0"),
        (["modal", "--num", "-5", "--json"], "--num"),
        (["basin", "--start", "50", "--stop", "40", "--num", "3"], "--start"),
        (["basin", "--start", "50", "--stop", "60", "--num", "3", "--modules", "0"],
         "argument --modules"),
        (["basin", "--param", "R0", "--start", "-1", "--stop", "1", "--num", "3"], "R0"),
        (["basin", "--start", "50", "--stop", "60", "--num", "3", "--rtol", "5"], "rtol"),
        (["basin", "--start", "50", "--stop", "60", "--num", "3", "--compression-start", "0"],
         "argument --compression-start: must be a finite number in (0, 2]"),
    ],
)
def test_cli_other_commands_reject_bad_input(tmp_path, argv, match):
    if argv[0] == "basin":
        argv = [*argv, "--out", str(tmp_path / "b")]
    code, _, err = _cli(argv)
    assert code == 2 and match in err and "Traceback" not in err


def test_cli_unwritable_out_is_a_clean_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = _cli(["run", "single55", "--t1", "1", "--out", str(blocker / "sub")])
    assert code == 2 and "error:" in err and "Traceback" not in err


# ============================================================================================
# 1. and 3. Dynamics at the extremes; failures flagged per batch element
# ============================================================================================

T_SAVES = 9  # saved times per run (one compiled shape)
BATCH = 8


def _make_runner(n=8, N=1, model="axial", solver="tsit5", max_steps=20000):
    """A jitted, vmapped `simulate` over designs ``p = (R0, δ0, r_k, damping_scale)`` and
    initial states, for one module (or `N` alike) with `n` sides. `t1` and `rtol` are passed
    as arrays: traced, so that every call of one runner (one batch shape and dtype) shares one
    compiled program (Python floats would be static arguments of `eqx.filter_jit`)."""
    base = kj.chain(kj.module(n=n), N)

    def run(p, y0, t1, rtol):
        return _run(p, y0, jnp.asarray(t1, y0.dtype), jnp.asarray(rtol, y0.dtype))

    @eqx.filter_jit
    def _run(p, y0, t1, rtol):
        def one(p, y0):
            R0, d0, rk, damp = p[0], p[1], p[2], p[3]
            ch = eqx.tree_at(lambda c: (c.R0, c.delta0, c.r_k, c.damping_scale), base,
                             (R0, jnp.full((N,), d0), jnp.full((N,), rk), jnp.full((N,), damp)))
            ts = jnp.linspace(0.0, 1.0, T_SAVES, dtype=y0.dtype) * t1
            return kj.simulate(ch, y0, t1, model=model, ts=ts, solver=solver,
                               max_steps=max_steps, rtol=rtol, atol=rtol * 1e-2)

        return jax.vmap(one)(p.astype(y0.dtype), y0)

    return run


@pytest.fixture(scope="module")
def axial8():
    return _make_runner()


def _axial_y0(comp, twist, zdot=0.0, gdot=0.0, dtype=jnp.float64):
    return jnp.asarray([[comp, twist, zdot, gdot]], dtype)


def _check_energy_balance(sol, damped, rtol=1e-5):
    """Damped: the energy never rises (beyond the solver's error). Undamped: it is conserved."""
    e = np.asarray(sol.energy)
    scale = max(abs(e[0]), 1e-12)
    if damped:
        assert np.all(np.diff(e) <= rtol * scale), e
    else:
        np.testing.assert_allclose(e, e[0], rtol=rtol, atol=rtol * scale)


def _elem(sol, i):
    return jax.tree_util.tree_map(lambda x: x[i], sol)


# (R0, δ0 [deg], r_k, damping scale, compression, twist [rad] or None = δ0)
EXTREME_DESIGNS = [
    (0.2, 1.0, 1.0, 1.0, 0.5, None),      # slender, nearly untwisted
    (3.0, 89.0, 1.0, 1.0, 0.3, None),     # wide, near the top of the δ0 range
    (0.917, 130.0, 1.0, 1.0, 0.5, None),  # beyond π - 2π/n (region IV side and past it)
    (0.917, 55.0, 0.01, 1.0, 0.5, None),  # soft diagonals
    (0.917, 55.0, 100.0, 1.0, 0.5, None),  # stiff diagonals (explicit solver copes)
    (3.0, 1.0, 100.0, 0.0, 0.7, None),    # undamped, stiff
    (0.2, 89.0, 0.01, 0.0, 1.3, None),    # undamped, soft, stretched
    (0.917, 55.0, 1.0, 1.0, 0.0, None),   # flat (p3 = 0): E is even in p3, F_z = 0 there
]


def _batch(designs, dtype=jnp.float64):
    p = jnp.asarray([(R0, math.radians(d), rk, dmp) for R0, d, rk, dmp, _, _ in designs],
                    dtype)
    y0 = jnp.stack([_axial_y0(c, math.radians(d) if tw is None else tw, dtype=dtype)
                    for _, d, _, _, c, tw in designs])
    return p, y0


def test_axial_dynamics_at_the_design_extremes(axial8):
    p, y0 = _batch(EXTREME_DESIGNS)
    sol = axial8(p, y0, 30.0, 1e-10)
    _assert_valid_or_flagged(sol)
    status = [_elem(sol, i).status for i in range(BATCH)]
    # Wide, stiff and undamped (R0 = 3, r_k = 100): fast undamped oscillations exhaust the
    # explicit solver's 20000 steps before t = 30, and it says so.
    assert status[5] == Status.max_steps and float(sol.t_final[5]) < 30.0
    assert all(s == Status.completed for i, s in enumerate(status) if i != 5)
    for i, design in enumerate(EXTREME_DESIGNS):
        _check_energy_balance(_elem(sol, i), damped=design[3] > 0)
    # The flat state is an equilibrium in p3 (E is even in p3): it stays flat, finite.
    np.testing.assert_allclose(sol.module_heights[-1], 0.0, atol=1e-12)


def test_coincident_nodes_give_finite_forces_and_an_honest_status(axial8):
    """At p3 = 0 and zero relative twist the vertical trusses have zero length: their force
    is finite (zero, by `safe_norm`) but its direction is undefined and jumps as soon as the
    twist moves, so an explicit solver chatters there. Found: Tsit5 spends its whole step
    budget before t = 1e-3. That is reported as ``max_steps`` with a finite partial
    trajectory, never as NaN or as a completed run."""
    p, y0 = _batch([(0.917, 5.0, 1.0, 1.0, 0.0, 0.0)] * BATCH)
    y0 = y0.at[1:, 0, 1].set(jnp.linspace(0.05, 0.5, BATCH - 1))  # the same, but nodes apart
    sol = axial8(p, y0, 5.0, 1e-10)
    _assert_valid_or_flagged(sol)
    first = _elem(sol, 0)
    assert first.status in (Status.completed, Status.max_steps)
    assert _leaves_finite(first.ys) and _leaves_finite(first.energy)
    _check_energy_balance(first, damped=True)
    assert np.all(np.asarray(sol.ok)[1:])


@settings(max_examples=4, deadline=None, derandomize=True, database=None,
          suppress_health_check=list(HealthCheck))
@given(designs=st.lists(st.tuples(
    st.floats(0.2, 3.0), st.floats(1.0, 179.0), st.floats(0.01, 100.0), st.floats(0.0, 4.0),
    st.floats(0.0, 2.0), st.none() | st.floats(-3.2, 3.2)), min_size=BATCH, max_size=BATCH))
def test_fuzz_axial_dynamics_energy_balance(axial8, designs):
    p, y0 = _batch(designs)
    sol = axial8(p, y0, 10.0, 1e-9)
    _assert_valid_or_flagged(sol)
    for i, design in enumerate(designs):
        one = _elem(sol, i)
        if bool(one.ok):
            _check_energy_balance(one, damped=design[3] > 0, rtol=1e-4)
        else:  # allowed only as the explicit solver's honest step limit
            assert one.status == Status.max_steps


def test_zero_damping_long_horizon_conserves_energy(axial8):
    designs = [(0.917, 55.0, 1.0, 0.0, c, None) for c in (0.2, 0.4, 0.6, 0.8, 1.2, 1.5)]
    designs += [(0.5, 30.0, 5.0, 0.0, 0.5, None), (2.0, 70.0, 0.1, 0.0, 0.5, None)]
    p, y0 = _batch(designs)
    sol = axial8(p, y0, 200.0, 1e-8)  # some 30 periods of the slowest of them
    assert np.all(np.asarray(sol.status == Status.completed))
    for i in range(BATCH):  # measured drift at most 2e-6
        _check_energy_balance(_elem(sol, i), damped=False, rtol=1e-5)


def test_failures_are_flagged_per_element_and_do_not_poison_the_batch(axial8):
    good = [(0.917, 55.0, 1.0, 1.0, c, None) for c in (0.2, 0.3, 0.5, 0.7, 0.9)]
    p, y0 = _batch(good + good[:3])
    # Element 5: negative damping, a non-physical parameter that validation cannot see under
    # vmap (traced) and that only bites later: the energy grows until it overflows. 6: a
    # non-finite initial state. 7: so stiff (r_k = 1e6) that the explicit solver runs out of
    # steps.
    y0 = y0.at[6, 0, 0].set(jnp.nan)
    p = p.at[7, 2].set(1e6).at[5, 3].set(-20.0)
    sol = axial8(p, y0, 30.0, 1e-10)
    ref = axial8(*_batch(good + good[:3]), 30.0, 1e-10)
    status = [_elem(sol, i).status for i in range(BATCH)]
    assert all(s == Status.completed for s in status[:5])
    assert status[5] in (Status.nonfinite, Status.max_steps, Status.failed)
    assert status[6] == Status.nonfinite
    assert status[7] == Status.max_steps
    assert not np.any(np.asarray(sol.ok)[5:])
    _assert_valid_or_flagged(sol)
    for i in range(5):  # the good elements are exactly those of a batch without the bad ones
        for k, v in _solution_floats(_elem(sol, i)).items():
            np.testing.assert_array_equal(v, _solution_floats(_elem(ref, i))[k], err_msg=k)
    # ... and equal their unbatched runs.
    ch = kj.chain(kj.module(), 1)
    one = kj.simulate(ch, y0[2], 30.0, model="axial", ts=jnp.linspace(0, 30.0, T_SAVES),
                      max_steps=20000, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(one.ys, sol.ys[2], rtol=1e-12, atol=1e-13)
    # throw=True fails the bad one instead of returning it: a runtime error in equinox's
    # default mode (tests/test_simulation.py checks it in a process of its own), non-finite
    # values in the command line's mode that the suite runs in.
    if os.environ.get("EQX_ON_ERROR", "raise") == "raise":
        with pytest.raises(Exception, match="did not complete"):
            kj.simulate(ch, y0[6], 30.0, model="axial", throw=True)
    else:
        thrown = kj.simulate(ch, y0[6], 30.0, model="axial", throw=True)
        assert np.all(np.isnan(np.asarray(thrown.ys)))


def test_huge_kick_overflow_is_nonfinite_not_completed(axial8):
    """Found here: a kick whose kinetic energy overflows (v² > 1.8e308) left the trajectory
    finite but the energy infinite, and `simulate` reported ``completed``."""
    p, y0 = _batch([(0.917, 55.0, 1.0, 1.0, 0.5, None)] * BATCH)
    y0 = y0.at[:, 0, 2].set(jnp.asarray([1e160, 1e100, 1e3, -1e3, 1e300, 0, 0, 0]))
    sol = axial8(p, y0, 1.0, 1e-8)
    _assert_valid_or_flagged(sol)
    assert _elem(sol, 0).status == Status.nonfinite and _elem(sol, 4).status == Status.nonfinite
    # Large but representable: valid, finite answers that balance their energy.
    for i in (1, 2, 3, 5):
        assert _elem(sol, i).status == Status.completed
        _check_energy_balance(_elem(sol, i), damped=True)


def test_stiff_chain_implicit_copes_explicit_reports_step_limit(axial8):
    """r_k = 100: Kvaerno5 integrates it; Tsit5 with a small budget says it hit max_steps and
    returns a finite, partial trajectory up to `t_final` < t1. Found here: with diffrax's chord
    method (Jacobian frozen per step) Kvaerno5 needed more than 20000 steps for this, more than
    half of them rejected; with full Newton it takes about 800."""
    designs = [(0.917, 55.0, 100.0, 1.0, 0.5, None), (0.917, 55.0, 0.01, 1.0, 0.5, None),
               (3.0, 80.0, 100.0, 1.0, 0.4, None)]
    designs = designs + designs[:1] * (BATCH - len(designs))
    p, y0 = _batch(designs)
    implicit = _make_runner(solver="kvaerno5", max_steps=20000)(p, y0, 20.0, 1e-8)
    explicit = axial8(p, y0, 20.0, 1e-10)
    assert np.all(np.asarray(implicit.status == Status.completed))
    assert int(np.max(implicit.num_steps)) < 5000
    np.testing.assert_allclose(implicit.final_module_heights, explicit.final_module_heights,
                               atol=1e-5)
    # A short horizon's step budget is the explicit solver's honest limit (see also r_k = 1e6
    # in the batch-failure test): finite, partial, flagged.
    short = axial8(p.at[:, 2].set(1e5), y0, 20.0, 1e-10)
    assert np.all(np.asarray(short.status == Status.max_steps))
    assert np.all(np.asarray(short.t_final) < 20.0) and _leaves_finite(short.ys)


def test_float32_agrees_with_float64_and_flags_its_own_overflow(axial8):
    designs = EXTREME_DESIGNS[:5] + [(0.917, 55.0, 1.0, 1.0, c, None) for c in (0.2, 0.4, 0.8)]
    p64, y64 = _batch(designs)
    p32, y32 = _batch(designs, jnp.float32)
    run32 = _make_runner()
    r32 = run32(p32, y32, 10.0, 1e-5)
    r64 = axial8(p64, y64, 10.0, 1e-10)
    assert r32.ys.dtype == jnp.float32
    assert np.all(np.asarray(r32.ok))
    np.testing.assert_allclose(r32.module_heights, r64.module_heights, atol=2e-3)
    # 1e20² overflows float32 but not float64.
    r32 = run32(p32, y32.at[0, 0, 2].set(1e20), 10.0, 1e-5)
    assert _elem(r32, 0).status == Status.nonfinite
    assert np.all(np.asarray(r32.ok)[1:])


def test_many_sides_and_a_32_module_chain():
    p, y0 = _batch([(0.917, 40.0, 1.0, 1.0, 0.5, None)] * BATCH)
    sol24 = _make_runner(n=24)(p.at[:, 3].set(jnp.linspace(0, 2, BATCH)), y0, 20.0, 1e-9)
    assert np.all(np.asarray(sol24.ok)) and _leaves_finite(sol24.ys)
    _check_energy_balance(_elem(sol24, 0), damped=False, rtol=1e-5)
    _check_energy_balance(_elem(sol24, BATCH - 1), damped=True)

    N = 32
    ch = kj.chain(kj.module(delta0=math.radians(55)), N)
    comp = jnp.linspace(0.3, 0.9, N)
    y0 = jnp.stack([jnp.cumsum(comp), jnp.cumsum(ch.signed_delta0), 0 * comp, 0 * comp], -1)
    ts = jnp.linspace(0.0, 20.0, T_SAVES)
    sol = kj.simulate(ch, y0, 20.0, model="axial", ts=ts, rtol=1e-9, atol=1e-11)
    assert sol.ok and sol.ys.shape == (T_SAVES, N, 4) and _leaves_finite(sol)
    _check_energy_balance(sol, damped=True)
    # The undamped 32-module chain conserves energy.
    ch0 = kj.chain(kj.module(delta0=math.radians(55)), N, damping_scale=0.0)
    sol0 = kj.simulate(ch0, y0, 20.0, model="axial", ts=ts, rtol=1e-9, atol=1e-11)
    assert sol0.ok
    _check_energy_balance(sol0, damped=False, rtol=1e-6)


def test_simulate_is_bit_identical_run_to_run(axial8):
    p, y0 = _batch(EXTREME_DESIGNS)
    a = axial8(p, y0, 5.0, 1e-9)
    b = axial8(p, y0, 5.0, 1e-9)
    for k, v in _solution_floats(a).items():
        np.testing.assert_array_equal(v, _solution_floats(b)[k], err_msg=k)
    np.testing.assert_array_equal(a.num_steps, b.num_steps)


# ============================================================================================
# 4. and 5. Data safety and determinism
# ============================================================================================


def test_atomic_write_leaves_the_old_file_on_interruption(tmp_path, monkeypatch):
    path = tmp_path / "result.npz"
    _io.save_npz(path, x=np.arange(3))

    def crash(*args):
        raise KeyboardInterrupt  # e.g. Ctrl-C between writing and renaming

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(KeyboardInterrupt):
        _io.save_npz(path, x=np.arange(5))
    monkeypatch.undo()
    with np.load(path) as f:
        np.testing.assert_array_equal(f["x"], np.arange(3))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.npz"]  # no temporary left


def test_prepare_out_dir_refuses_to_overwrite(tmp_path):
    (tmp_path / "old.json").write_text("{}")
    with pytest.raises(ValueError, match="--force"):
        _io.prepare_out_dir(tmp_path, force=False)
    assert _io.prepare_out_dir(tmp_path, force=True) == tmp_path
    assert (tmp_path / "old.json").exists()  # --force lets files be replaced, deletes nothing
    with pytest.raises(ValueError, match="not a directory"):
        _io.prepare_out_dir(tmp_path / "old.json", force=True)


_BASIN_ARGS = ["basin", "--start", "50", "--stop", "58", "--num", "4", "--compression-start",
               "0.05", "--compression-stop", "0.95", "--compression-num", "16", "--t1", "400",
               "--rtol", "1e-9", "--atol", "1e-11", "--chunk-size", "4", "--partition", "none"]


def _basin_cmd(out, *extra):
    return [sys.executable, "-m", "kresling_jax", *_BASIN_ARGS, "--out", str(out), *extra]


def _basin_env():
    # The environment carries the suite's persistent compilation cache (tests/conftest.py sets
    # JAX_COMPILATION_CACHE_DIR): the processes share their compilations with each other and
    # with the rest of the suite (the design statics, say).
    return dict(os.environ, JAX_PLATFORMS="cpu",
                JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
                JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")


def _chunks_are_sound(out: Path, fingerprint: str) -> list[str]:
    names = sorted(p.name for p in out.glob("chunk_*.npz"))
    for name in names:
        with np.load(out / name, allow_pickle=False) as f:
            assert str(f["fingerprint"]) == fingerprint and f["label"].shape == (4,)
    return names


def test_killed_basin_run_resumes_to_the_same_map(tmp_path):
    """SIGKILL a `kresling basin` run after its first chunks; truncate one of the chunks it
    wrote and plant an empty one (what a crash of a non-atomic writer would leave); resume.
    Every chunk on disk is sound or recomputed (found: a truncated or empty chunk made the
    resume crash with `BadZipFile`/`EOFError`), sound ones are reused, and a chunk recomputed
    by the resuming process is bit-identical to the one the killed process wrote
    (determinism run to run, across processes)."""
    out = tmp_path / "out"
    env = _basin_env()
    proc = subprocess.Popen(_basin_cmd(out, "--progress"), env=env, stderr=subprocess.PIPE,
                            stdout=subprocess.DEVNULL)
    seen, deadline = b"", time.monotonic() + 240
    while not re.search(rb"\] ([89]|[1-9]\d)/64 cells", seen):  # two chunks done: kill
        data = os.read(proc.stderr.fileno(), 256)
        if not data or time.monotonic() > deadline:
            break
        seen += data
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    proc.stderr.close()
    fp = json.loads((out / "manifest.json").read_text())["fingerprint"]
    survivors = _chunks_are_sound(out, fp)
    assert {"chunk_00000.npz", "chunk_00001.npz"} <= set(survivors), seen[-300:]
    assert not (out / "basin.npz").exists() or len(survivors) == 16
    first = (out / "chunk_00000.npz").read_bytes()
    with np.load(out / "chunk_00001.npz") as f:
        kept = {k: f[k] for k in f.files}
    (out / "chunk_00000.npz").write_bytes(first[: len(first) // 2])
    (out / "chunk_00004.npz").write_bytes(b"")

    resumed = subprocess.run(_basin_cmd(out, "--json"), env=env, capture_output=True,
                             text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert "Traceback" not in resumed.stderr
    assert len(_chunks_are_sound(out, fp)) == 16
    with np.load(out / "chunk_00000.npz") as a, np.load(io.BytesIO(first)) as b:
        for k in b.files:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    with np.load(out / "chunk_00001.npz") as f:
        for k in kept:
            np.testing.assert_array_equal(f[k], kept[k], err_msg=k)
    labels = np.asarray(json.loads(resumed.stdout)["labels"])
    assert labels.shape == (4, 16) and set(np.unique(labels)) <= {-1, 0, 1}
    np.testing.assert_array_equal(labels.reshape(-1)[4:8], kept["label"])


# ============================================================================================
# 1. Full 6-DOF model: tumbling through β = ±90°, very large kicks, the flat state
# ============================================================================================


def test_full_model_tumbling_large_kicks_and_flat_state():
    run = _make_runner(model="full")
    rows = [  # (R0, δ0, r_k, damping), compression, space-frame ω, velocity
        ((0.917, 55.0, 1.0, 0.0), 0.8, (0.0, 30.0, 0.0), (0, 0, 0)),  # tumbles, undamped
        ((0.917, 55.0, 1.0, 0.0), 0.8, (0.0, 200.0, 0.0), (0, 0, 0)),
        ((0.917, 55.0, 1.0, 1.0), 0.8, (0.0, 30.0, 0.0), (0, 0, 0)),  # tumbles, damped
        ((3.0, 30.0, 1.0, 0.0), 0.5, (15.0, 15.0, 5.0), (0, 0, 0)),
        ((0.917, 55.0, 1.0, 0.0), 0.5, (0.0, 0.0, 0.0), (1e3, -1e3, 1e3)),  # very large kick
        ((0.917, 55.0, 1.0, 1.0), 0.5, (0.0, 0.0, 0.0), (1e6, 0.0, 0.0)),
        ((0.917, 55.0, 1.0, 1.0), 0.0, (0.0, 0.0, 0.0), (0, 0, 0)),  # flat, at rest
        ((0.2, 10.0, 1.0, 1.0), 0.0, (0.0, 0.3, 0.0), (0, 0, 0.1)),  # flat, kicked
    ]
    p = jnp.asarray([(R0, math.radians(d), rk, dmp) for (R0, d, rk, dmp), *_ in rows])
    y0 = jnp.stack([
        kj.dynamics.full_state(jnp.asarray([[0.0, 0.0, c]]),
                               jnp.asarray([[math.radians(d), 0.0, 0.0]]),
                               jnp.asarray([v], float), jnp.asarray([w], float))
        for (_, d, _, _), c, w, v in rows])
    sol = run(p, y0, 3.0, 1e-9)
    _assert_valid_or_flagged(sol)
    assert np.all(np.asarray(sol.ok)), sol.status
    beta = np.asarray(sol.euler[..., 0, 1])
    # The first two really pass through gimbal lock (|β| reaches 90° within saved times or
    # the quaternion turned past it: the tilt of the panel normal exceeds 90°).
    normal_z = 1 - 2 * (np.asarray(sol.ys[..., 0, 4]) ** 2 + np.asarray(sol.ys[..., 0, 5]) ** 2)
    assert np.all(np.min(normal_z[:2], axis=1) < 0), normal_z[:2]
    assert np.all(np.abs(beta) <= math.pi / 2 + 1e-12)
    np.testing.assert_allclose(np.linalg.norm(np.asarray(sol.ys[..., 0, 3:7]), axis=-1), 1.0,
                               atol=1e-7)
    for i, (design, *_rest) in enumerate(rows):
        _check_energy_balance(_elem(sol, i), damped=design[3] > 0, rtol=1e-5)


# ============================================================================================
# 1. and 3. Statics and modes at the extremes; convergence flags per batch element
# ============================================================================================

SWEEP_B = 8


def _closed_form_second_state(n, R0, delta0):
    phi = math.pi - 2 * math.pi / n - delta0
    h2 = 1 + 2 * R0**2 * (math.cos(phi) - math.cos(delta0))
    return phi, h2


@pytest.fixture(scope="module")
def sweeps():
    deltas = np.radians([1.0, 10.0, 30.0, 55.0, 80.0, 89.0, 100.0, 130.0])
    radii = np.array([0.2, 0.5, 0.917, 1.2, 1.8, 2.4, 3.0, 1e200])  # last: overflows
    out = {}
    for rk in (0.01, 1.0, 100.0):
        base = kj.module(r_k=rk)
        out["delta0", rk] = (deltas, statics.stability_sweep("delta0", deltas, base))
    out["R0", 1.0] = (radii, statics.stability_sweep("R0", radii, kj.module()))
    return out


def test_stable_states_at_the_extremes_are_checked_or_flagged(sweeps):
    for (param, rk), (values, states) in sweeps.items():
        ok = np.asarray(states.ok)
        for i, v in enumerate(values):
            if not ok[i]:
                continue
            R0 = v if param == "R0" else 0.917
            d0 = v if param == "delta0" else math.radians(55.0)
            one = jax.tree_util.tree_map(lambda x: x[i], states)
            assert _leaves_finite(one), (param, rk, v)
            assert int(one.region) in (1, 2, 3, 4)
            np.testing.assert_allclose(one.extended_height, 1.0, atol=1e-9)
            assert abs(float(one.extended_energy)) < 1e-12
            if int(one.region) in (3, 4):  # a second stress-free state: the closed form
                phi, h2 = _closed_form_second_state(8, R0, d0)
                assert h2 > 0
                np.testing.assert_allclose(one.other_height, math.sqrt(h2), rtol=1e-6)
                assert abs(float(one.other_energy)) < 1e-9
            if int(one.region) == 4:
                assert float(one.other_height) > 1.0
            if int(one.region) == 3:
                assert 0.0 < float(one.other_height) < 1.0
    # The overflowing radius is flagged, not returned as valid.
    values, states = sweeps["R0", 1.0]
    assert not bool(states.ok[-1])


def test_a_failed_design_does_not_poison_the_sweep(sweeps):
    values, st = sweeps["R0", 1.0]
    clean = statics.stability_sweep("R0", np.where(values > 1e100, 0.917, values), kj.module())
    assert np.all(np.asarray(clean.ok)) and not bool(st.ok[-1])
    for leaf, ref in zip(jax.tree_util.tree_leaves(st), jax.tree_util.tree_leaves(clean)):
        np.testing.assert_array_equal(np.asarray(leaf)[:-1], np.asarray(ref)[:-1])


_HEIGHTS = np.array([-1.2, -1.0, -0.5, 0.0, 0.5, 1.0, 1.2])


@pytest.fixture(scope="module")
def paths():
    """One jitted, vmapped min-energy path per polygon size: n = 3 and n = 24."""
    fns = {}
    for n in (3, 24):
        base = kj.module(n=n)

        @eqx.filter_jit
        def f(p, base=base):
            def one(q):
                mod = eqx.tree_at(lambda m: (m.R0, m.delta0, m.r_k), base, (q[0], q[1], q[2]))
                return statics.energy_path(mod, jnp.asarray(_HEIGHTS))

            return jax.vmap(one)(p)

        fns[n] = f
    return fns


@settings(max_examples=10, deadline=None, derandomize=True, database=None,
          suppress_health_check=list(HealthCheck))
@given(n=st.sampled_from([3, 24]), designs=st.lists(st.tuples(
    st.floats(0.2, 3.0), st.floats(0.005, 0.995), st.floats(0.01, 100.0)), min_size=4,
    max_size=4))
def test_fuzz_min_energy_paths(paths, n, designs):
    # delta0 anywhere in its allowed range [0, 180 - 360/n) degrees, as a fraction of it.
    designs = [(R0, frac * (180.0 - 360.0 / n), rk) for R0, frac, rk in designs]
    p = jnp.asarray([(R0, math.radians(d), rk) for R0, d, rk in designs])
    path = paths[n](p)
    ok = np.asarray(path.ok)
    E = np.asarray(path.energy)
    for i, (R0, d, rk) in enumerate(designs):
        if not ok[i].all():
            continue  # flagged: the refinement did not converge (allowed, never hidden)
        assert np.all(np.isfinite(E[i])) and np.all(E[i] >= -1e-12)
        np.testing.assert_allclose(E[i], E[i][::-1], rtol=1e-9, atol=1e-12)  # even in p3
        assert abs(E[i][5]) < 1e-10  # h = 1: the stress-free state is the global minimum
        # The minimum over the twist is below the energy at the stress-free twist.
        mod = kj.module(n=n, R0=R0, delta0=math.radians(d), r_k=rk)
        e_rest = np.asarray(kj.energy.module_energy(mod, jnp.asarray(_HEIGHTS), mod.delta0))
        assert np.all(E[i] <= e_rest + 1e-10)


@pytest.fixture(scope="module")
def modal():
    @eqx.filter_jit
    def f(p, heights, phis):
        def one(q, h, phi):
            mod = eqx.tree_at(lambda m: (m.R0, m.delta0, m.r_k), kj.module(), (q[0], q[1], q[2]))
            return modes.module_modes(mod, h, phi)

        return jax.vmap(one)(p, heights, phis)

    return f


def test_modes_at_the_extremes_are_symmetric_and_finite(modal):
    designs = [(0.2, 1.0, 1.0), (3.0, 89.0, 1.0), (0.917, 130.0, 1.0), (0.917, 55.0, 0.01),
               (0.917, 55.0, 100.0), (1.5, 40.0, 10.0), (0.917, 55.0, 1.0), (0.917, 5.0, 1.0)]
    p = jnp.asarray([(R0, math.radians(d), rk) for R0, d, rk in designs])
    heights = jnp.asarray([1.0] * 6 + [0.0, 0.0])  # extended stable state; the flat state
    phis = jnp.asarray([math.radians(d) for _, d, _ in designs[:6]] + [math.radians(55), 0.0])
    md = modal(p, heights, phis)
    assert _leaves_finite(md.eigenvalues) and _leaves_finite(md.shapes)
    lam = np.asarray(md.eigenvalues)
    for i in range(6):  # the stress-free extended state: stable, 2 axial modes, the off-axis
        one = jax.tree_util.tree_map(lambda x: x[i], md)  # ones in degenerate pairs (C_n)
        assert bool(one.stable) and int(np.sum(np.asarray(one.is_axial))) == 2
        off = np.sort(lam[i][~np.asarray(one.is_axial)])
        scale = max(np.max(np.abs(lam[i])), 1e-300)
        np.testing.assert_allclose(off[0::2], off[1::2], rtol=1e-6, atol=1e-9 * scale)
        K, M, x = (np.asarray(a) for a in (one.stiffness, one.mass, one.shapes))
        np.testing.assert_allclose(K @ x, M @ x * lam[i], atol=1e-8 * scale)
        assert float(one.residual) < 1e-9
    # The flat state (coincident nodes in the last design): finite eigenvalues; a frequency
    # that does not exist (ω² < 0) is NaN by documentation, never a number.
    f_ax, f_off = modes.lowest_frequencies(md)
    for i in (6, 7):
        for f, mask in ((f_ax, md.is_axial), (f_off, ~md.is_axial)):
            lowest = np.min(np.where(np.asarray(mask[i]), lam[i], np.inf))
            assert np.isnan(f[i]) == (lowest < -1e-9 * np.max(np.abs(lam[i])))
