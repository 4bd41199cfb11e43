"""Options and helpers shared by several subcommands."""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from ..simulation import SOLVERS


def add_solver_options(p: argparse.ArgumentParser, *, rtol: float = 1e-8, atol: float = 1e-10):
    p.add_argument("--solver", choices=sorted(SOLVERS), default="tsit5",
                   help="ODE solver (default tsit5)")
    p.add_argument("--rtol", type=float, default=rtol, help=f"relative tolerance (default {rtol})")
    p.add_argument("--atol", type=float, default=atol, help=f"absolute tolerance (default {atol})")
    p.add_argument("--precision", choices=("f64", "f32"), default="f64",
                   help="floating-point precision (default f64)")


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
