"""Options and helpers shared by several subcommands."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from .. import _io
from .._checks import MAX_SIDES, check_delta0, range_text
from ..simulation import DEFAULT_TOLERANCES, SOLVERS

# --------------------------------------------------------------------------------------------
# Option types that check their range while the command line is parsed (argparse then prints
# ``kresling CMD: error: argument --OPTION: must be ..., got ...`` and exits with status 2,
# before anything is imported or computed)
# --------------------------------------------------------------------------------------------


def number(low=None, high=None, *, low_open=False, high_open=False):
    """An argparse type: a finite float in the range given (docs/model.md, "Allowed ranges")."""
    rng = range_text(low, high, low_open=low_open, high_open=high_open)

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number {rng}, got {text!r}") from None
        if not math.isfinite(v) or (low is not None and (v <= low if low_open else v < low)) \
                or (high is not None and (v >= high if high_open else v > high)):
            raise argparse.ArgumentTypeError(f"must be a finite number {rng}, got {text!r}")
        return v

    parse.__name__ = "number"
    return parse


def integer(low=None, high=None):
    """An argparse type: an integer in ``[low, high]``."""
    rng = range_text(low, high)

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer {rng}, got {text!r}") from None
        if (low is not None and v < low) or (high is not None and v > high):
            raise argparse.ArgumentTypeError(f"must be an integer {rng}, got {text!r}")
        return v

    parse.__name__ = "integer"
    return parse


FINITE = number()
POSITIVE = number(0.0, low_open=True)
NONNEGATIVE = number(0.0)
TOLERANCE = number(0.0, 1.0, low_open=True, high_open=True)
THICKNESS = number(0.0, 1.0, low_open=True, high_open=True)
COMPRESSION = number(0.0, 2.0, low_open=True)
SIDES = integer(3, MAX_SIDES)


def count(low: int = 1):
    """An argparse type: a count ``>= low``."""
    return integer(low)


def add_solver_options(p: argparse.ArgumentParser, *, rtol: float | None = None,
                       atol: float | None = None):
    """``--solver``, ``--rtol``, ``--atol`` and ``--precision``; without `rtol`/`atol` the
    tolerances default per precision (`kresling_jax.simulation.DEFAULT_TOLERANCES`)."""
    f64, f32 = DEFAULT_TOLERANCES["float64"], DEFAULT_TOLERANCES["float32"]
    p.add_argument("--solver", choices=sorted(SOLVERS), default="tsit5",
                   help="ODE solver (default tsit5)")
    p.add_argument("--rtol", type=TOLERANCE, default=rtol, help="relative tolerance, in (0, 1) "
                   "(default " + (f"{rtol:g}" if rtol else f"{f64[0]:g} in f64, {f32[0]:g} in "
                                  "f32") + ")")
    p.add_argument("--atol", type=TOLERANCE, default=atol, help="absolute tolerance, in (0, 1) "
                   "(default " + (f"{atol:g}" if atol else f"{f64[1]:g} in f64, {f32[1]:g} in "
                                  "f32") + ")")
    p.add_argument("--precision", choices=("f64", "f32"), default="f64",
                   help="floating-point precision (default f64)")


def add_design_options(p: argparse.ArgumentParser, *, delta0: float = 55.0,
                       delta0_help: str = "stress-free twist delta0 in degrees") -> None:
    """The module design: ``--n``, ``--R0``, ``--delta0`` (degrees) and ``--rk``, defaults of
    the paper's module (n = 8, R0 = 0.917, r_k = 1). ``--delta0`` is checked against ``--n``
    by `check_design`."""
    p.add_argument("--n", type=SIDES, default=8,
                   help=f"polygon sides, 3 .. {MAX_SIDES} (default 8)")
    p.add_argument("--R0", type=POSITIVE, default=0.917,
                   help="panel radius in stress-free heights, > 0 (default 0.917)")
    p.add_argument("--delta0", type=FINITE, default=delta0,
                   help=f"{delta0_help}, in [0, 180 - 360/n) (default {delta0:g})")
    p.add_argument("--rk", type=POSITIVE, default=1.0,
                   help="stiffness ratio k_b/k_a, > 0 (default 1)")


def check_design(args) -> None:
    """``--delta0`` within ``[0, 180 - 360/n)`` degrees for ``--n`` (before anything runs)."""
    check_delta0("--delta0", args.delta0, args.n, degrees=True, n_name="--n")


def output_dir(args, default: Path | str, *, resume: bool = False) -> Path:
    """The command's ``--out`` (`default` when not given), prepared by
    `kresling_jax._io.prepare_out_dir` (created, probed for writing; one that holds files is
    refused unless ``--force`` or `resume`). Call it once the arguments are validated and
    before computing. A directory it creates is recorded, so that the command line removes it
    again if the command then fails or is interrupted while it is still empty."""
    out = Path(default if getattr(args, "out", None) is None else args.out)
    existed = out.exists()
    out = _io.prepare_out_dir(out, bool(getattr(args, "force", False)), resume=resume)
    if not existed:
        args.created_out = out
    return out


def timestamped(command: str) -> Path:
    """The default ``--out`` of `command`: ``runs/COMMAND/TIMESTAMP``."""
    return Path("runs") / command / time.strftime("%Y%m%d-%H%M%S")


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


def wants_files(args) -> bool:
    """Whether the command writes its files: always without ``--json`` (into ``--out`` or its
    default directory), with ``--json`` only into an ``--out`` given (the rule of
    `kresling_jax.cli.JSON_HELP`)."""
    return not args.json or getattr(args, "out", None) is not None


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


# --------------------------------------------------------------------------------------------
# Physical units (kresling_jax.units): --units, and outputs converted by a table of kinds
# --------------------------------------------------------------------------------------------


def add_units_option(p: argparse.ArgumentParser) -> None:
    """``--units length_mm=L,stiffness_N_per_m=K,mass_g=M`` (or ``--units FILE.toml``)."""
    p.add_argument("--units", default=None, metavar="SPEC|FILE.toml",
                   help="print and write physical values: length_mm=L,stiffness_N_per_m=K,"
                   "mass_g=M (stress-free module height in mm, vertical truss stiffness in N/m, "
                   "panel mass in g) or a TOML file with a [units] table of those keys; "
                   "lengths then in mm, forces in N, torques in N mm, energies in mJ, times in "
                   "s, frequencies in Hz (default: nondimensional; other inputs stay "
                   "nondimensional)")


def units_of(args):
    """The `Units` of ``--units`` (None without it: nondimensional)."""
    spec = getattr(args, "units", None)
    if spec is None:
        return None
    from ..units import parse_units

    return parse_units(spec)


def radius_option(p: argparse.ArgumentParser) -> None:
    """``--radius-mm``: the panel radius in mm, with ``--units`` (then ``R0 = radius/h0``)."""
    p.add_argument("--radius-mm", type=float, default=None, metavar="R",
                   help="panel circumradius in mm instead of --R0 (needs --units: R0 = R / "
                   "length_mm)")


def design_radius(args, u) -> float:
    """``R0`` of the arguments: ``--radius-mm / length_mm`` where given (with ``--units``),
    else ``--R0``."""
    r = getattr(args, "radius_mm", None)
    if r is None:
        return args.R0
    if u is None:
        raise ValueError("--radius-mm needs --units (the stress-free height length_mm sets "
                         "R0 = radius_mm / length_mm); or give --R0 in stress-free heights")
    if not (math.isfinite(r) and r > 0):
        raise ValueError(f"--radius-mm must be a finite number > 0, got {r}")
    return r / u.length_mm


def convert_output(data: dict, kinds: dict, u) -> dict:
    """`data` with its fields in physical units (with `u`, a `Units`) or as they are (None),
    and two entries added: ``units`` (``"nondimensional"`` or the three numbers) and
    ``field_units`` (the unit of every field of `kinds`).

    `kinds` maps a field's path (keys joined by dots, e.g. ``"snaps.height"``; a list on the
    way applies it to each of its items) to a quantity kind of `kresling_jax.units.KINDS`
    (converted) or to any other text, the unit of a field that no scale changes (``"deg"``),
    written as it is. A path missing from `data` is skipped."""
    from ..units import KINDS, describe, unit_name

    out = dict(data)
    field_units = {}
    for path, kind in kinds.items():
        keys = path.split(".")
        if kind in KINDS:
            factor = 1.0 if u is None else u.factor(kind)
            if not _apply(out, keys, factor):
                continue
            field_units[path] = unit_name(kind, u)
        elif _apply(out, keys, None):
            field_units[path] = kind
    out["units"] = describe(u)
    out["field_units"] = field_units
    return out


def _apply(node, keys, factor) -> bool:
    """Scale the field at `keys` below `node` by `factor` in place (copying the containers on
    the way); None: only whether it is there."""
    if isinstance(node, list):
        found = False
        for i, item in enumerate(node):
            if isinstance(item, dict):
                node[i] = dict(item)
                found = _apply(node[i], keys, factor) or found
        return found
    if not isinstance(node, dict) or keys[0] not in node:
        return False
    if len(keys) > 1:
        child = node[keys[0]]
        node[keys[0]] = list(child) if isinstance(child, list) else (
            dict(child) if isinstance(child, dict) else child)
        return _apply(node[keys[0]], keys[1:], factor)
    if factor is not None and factor != 1.0:
        node[keys[0]] = _times(node[keys[0]], factor)
    return True


def _times(value, factor):
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (list, tuple)):
        return [_times(v, factor) for v in value]
    if isinstance(value, dict):
        return {k: _times(v, factor) for k, v in value.items()}
    return np.asarray(value) * factor if hasattr(value, "shape") else value * factor


def units_metadata(u) -> dict:
    """What a data file (``.npz``, whose arrays stay nondimensional) records of ``--units``:
    ``physical_units``, ``"nondimensional"`` or the three numbers with the factor of every
    quantity kind (physical value = factor × stored value)."""
    from ..units import KINDS, describe, physical_unit

    if u is None:
        return {"physical_units": describe(None)}
    return {"physical_units": {**describe(u), "factors": {
        k: {"factor": float(u.factor(k)), "unit": physical_unit(k)} for k in KINDS}}}
