"""Options and helpers shared by several subcommands."""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from ..simulation import DEFAULT_TOLERANCES, SOLVERS


def add_solver_options(p: argparse.ArgumentParser, *, rtol: float | None = None,
                       atol: float | None = None):
    """``--solver``, ``--rtol``, ``--atol`` and ``--precision``; without `rtol`/`atol` the
    tolerances default per precision (`kresling_jax.simulation.DEFAULT_TOLERANCES`)."""
    f64, f32 = DEFAULT_TOLERANCES["float64"], DEFAULT_TOLERANCES["float32"]
    p.add_argument("--solver", choices=sorted(SOLVERS), default="tsit5",
                   help="ODE solver (default tsit5)")
    p.add_argument("--rtol", type=float, default=rtol, help="relative tolerance (default "
                   + (f"{rtol:g}" if rtol else f"{f64[0]:g} in f64, {f32[0]:g} in f32") + ")")
    p.add_argument("--atol", type=float, default=atol, help="absolute tolerance (default "
                   + (f"{atol:g}" if atol else f"{f64[1]:g} in f64, {f32[1]:g} in f32") + ")")
    p.add_argument("--precision", choices=("f64", "f32"), default="f64",
                   help="floating-point precision (default f64)")


def add_design_options(p: argparse.ArgumentParser, *, delta0: float = 55.0,
                       delta0_help: str = "stress-free twist delta0 in degrees") -> None:
    """The module design: ``--n``, ``--R0``, ``--delta0`` (degrees) and ``--rk``, defaults of
    the paper's module (n = 8, R0 = 0.917, r_k = 1)."""
    p.add_argument("--n", type=int, default=8, help="polygon sides (default 8)")
    p.add_argument("--R0", type=float, default=0.917,
                   help="panel radius in stress-free heights (default 0.917)")
    p.add_argument("--delta0", type=float, default=delta0,
                   help=f"{delta0_help} (default {delta0:g})")
    p.add_argument("--rk", type=float, default=1.0, help="stiffness ratio k_b/k_a (default 1)")


def to_jsonable(x):
    """Convert arrays and NumPy scalars to JSON values (NaN and Inf become null)."""
    if isinstance(x, dict):
        return {k: to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if hasattr(x, "shape") or isinstance(x, (np.generic,)):
        arr = np.asarray(x)
        if arr.dtype == bool:
            return arr.tolist()
        if np.issubdtype(arr.dtype, np.integer):
            return arr.tolist()
        arr = arr.astype(float)
        out = np.where(np.isfinite(arr), arr, np.nan).tolist()
        return _nan_to_none(out)
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def _nan_to_none(v):
    if isinstance(v, list):
        return [_nan_to_none(u) for u in v]
    return None if isinstance(v, float) and not np.isfinite(v) else v


def print_json(obj) -> None:
    json.dump(to_jsonable(obj), sys.stdout, allow_nan=False)
    sys.stdout.write("\n")


# --------------------------------------------------------------------------------------------
# Warnings: probable mistakes, one line each on stderr (the exit status is unchanged)
# --------------------------------------------------------------------------------------------

RADIAN_LOOKALIKE_DEG = 3.0  # every angle below this many degrees looks like radians


def warn(command: str, parameter: str, message: str) -> None:
    """Print ``kresling COMMAND: warning: PARAMETER: MESSAGE`` on one line of stderr."""
    text = f"kresling {command}: warning: {parameter}: {message}"
    print(" ".join(text.split()), file=sys.stderr)


def warn_if_radians(command: str, parameter: str, degrees) -> bool:
    """Warn when every angle of `degrees` (a CLI or TOML value, meant in degrees) is below
    3 degrees in magnitude, as a value in radians would be. **Returns** whether it warned."""
    v = np.atleast_1d(np.asarray(degrees, float)).ravel()
    v = v[np.isfinite(v)]
    if not v.size or not np.all(np.abs(v) < RADIAN_LOOKALIKE_DEG):
        return False
    one = bool(np.all(v == v[0]))
    shown = f"{v[0]:g} deg looks" if one else f"{v.min():g}..{v.max():g} deg look"
    every = "" if one else "every value "
    big = float(v[np.argmax(np.abs(v))])
    warn(command, parameter, f"{shown} like radians ({every}below {RADIAN_LOOKALIKE_DEG:g} "
         f"deg); angles are in degrees here ({big:g} rad = {math.degrees(big):.4g} deg)")
    return True


def plain(text: str) -> str:
    """Help text from a Markdown docstring: code marks and emphasis removed."""
    return text.replace("``", "").replace("`", "").replace("**", "")
