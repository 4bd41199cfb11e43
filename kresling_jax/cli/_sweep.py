"""Options and helpers shared by the design-sweep subcommands (``stability``, ``modal``).

Angles at the CLI are **degrees**; they are converted to radians here.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import check_delta0, check_grid, check_real
from .._runtime.batching import sweep
from ..geometry import module
from ..modes import ModalSweep, modal_sweep
from ..statics import REGION_NAMES, StableStates, energy_map, stability_sweep
from . import JSON_HELP
from ._common import (
    FINITE,
    add_design_options,
    add_units_option,
    check_design,
    count,
    design_radius,
    output_dir,
    radius_option,
    timestamped,
    units_of,
    warn,
    warn_if_radians,
)

DEFAULT_RANGES = {"delta0": (10.0, 85.0), "R0": (0.6, 1.8)}
ENERGY_HEIGHTS = 81  # heights of the energy map of `kresling stability`
# Memory per design of a sweep, an upper estimate: its results (about 20 numbers of
# StableStates or the modes, the energy map over ENERGY_HEIGHTS heights: 0.8 KiB) and its
# summary as Python objects and JSON text (about 2 KiB). A sweep computes in batches of
# `kresling_jax._runtime.batching.MAX_BATCH` designs (16 KiB of working memory per design of a
# batch, measured: the peak memory of `kresling stability --json` from 2048 to 8192 designs).
SWEEP_DESIGN_BYTES = 4 * 2**10


def add_sweep_parser(sub, name: str, help: str, description: str, func) -> None:
    """Register subcommand `name` with the common sweep options; `func(args) -> int`."""
    p = sub.add_parser(name, help=help, description=description)
    add_sweep_options(p)
    p.set_defaults(func=func)


def add_sweep_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--param", choices=("delta0", "R0"), default="delta0",
                   help="design parameter swept: delta0 (degrees, the default) or R0 "
                   "(stress-free heights)")
    p.add_argument("--start", type=FINITE, default=None,
                   help="first value (default 10 deg for delta0, 0.6 for R0)")
    p.add_argument("--stop", type=FINITE, default=None,
                   help="last value (default 85 deg for delta0, 1.8 for R0)")
    p.add_argument("--num", type=count(2), default=300,
                   help="number of designs, >= 2 (default 300)")
    add_design_options(p, delta0=53.0,
                       delta0_help="stress-free twist in degrees when sweeping R0")
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.add_argument("--out", default=None, help="output directory (default runs/CMD/TIMESTAMP)")
    p.add_argument("--force", action="store_true", help="overwrite results already in --out")
    p.add_argument("--precision", choices=("f64", "f32"), default="f64",
                   help="floating-point precision (default f64)")
    add_units_option(p)
    radius_option(p)


def _command(args) -> str:
    return getattr(args, "command", None) or "sweep"


def sweep_setup(args):
    """``(base module, values in radians/R0 units, values as printed)`` from the arguments."""
    if args.num < 2:
        raise ValueError(f"--num must be >= 2, got {args.num}")
    start, stop = DEFAULT_RANGES[args.param]
    start = start if args.start is None else args.start
    stop = stop if args.stop is None else args.stop
    if not (math.isfinite(start) and math.isfinite(stop)) or not start < stop:
        raise ValueError(f"--start must be finite and below --stop, got {start} and {stop}")
    check_design(args)
    for name, v in (("--start", start), ("--stop", stop)):
        if args.param == "delta0":
            check_delta0(f"{name} (delta0)", v, args.n, degrees=True, n_name="--n")
        else:
            check_real(f"{name} (R0)", v, low=0.0, low_open=True)
    check_grid("--num", args.num, per_item_bytes=SWEEP_DESIGN_BYTES, what="designs")
    shown = np.linspace(start, stop, args.num)
    if args.param == "delta0":
        warn_if_radians(_command(args), "--start/--stop (delta0)", shown)
    else:
        warn_if_radians(_command(args), "--delta0", args.delta0)
    dtype = jnp.float32 if args.precision == "f32" else jnp.float64
    R0 = design_radius(args, units_of(args))
    if args.param == "R0" and args.radius_mm is not None:
        raise ValueError("--radius-mm sets the fixed R0; --param R0 sweeps it (--start/--stop "
                         "in stress-free heights): give one of them")
    base = module(n=args.n, R0=R0, delta0=math.radians(args.delta0), r_k=args.rk)
    if dtype == jnp.float32:
        base = jax.tree_util.tree_map(lambda x: x.astype(dtype), base)
    values = np.radians(shown) if args.param == "delta0" else shown
    return base, jnp.asarray(values, dtype), shown


# The sweeps of the commands, each through one serialized program per bucket of sweep lengths
# (`kresling_jax._runtime.batching.sweep`): nearby --num values and later processes share it.

def _states(values, param, base):
    return stability_sweep(param, values, base)


def _energies(values, param, base, heights):
    return energy_map(param, values, base, heights)


def _modes(batch, param, base):
    values, states = batch
    return modal_sweep(param, values, base, states)


def states_of(param: str, values, base) -> StableStates:
    """`kresling_jax.statics.stability_sweep` of the sweep."""
    return sweep("stability_sweep", _states, values, param, base)


def energies_of(param: str, values, base, heights):
    """`kresling_jax.statics.energy_map` of the sweep at `heights`."""
    return sweep("energy_map", _energies, values, param, base, heights)


def modes_of(param: str, values, base, states: StableStates) -> ModalSweep:
    """`kresling_jax.modes.modal_sweep` of the sweep on its stable `states`."""
    return sweep("modal_sweep", _modes, (values, states), param, base)


def shown_value(x, param: str) -> float:
    return float(np.degrees(x)) if param == "delta0" else float(x)


def region_names(region) -> list[str]:
    return [REGION_NAMES[int(r) - 1] for r in np.asarray(region)]


def warn_if_undefined(args, ok, what: str = "stable-state search") -> bool:
    """Warn when no design of the sweep is defined (`ok` false everywhere)."""
    if np.any(np.asarray(ok)):
        return False
    warn(_command(args), f"--param {args.param}",
         f"every point of the sweep is undefined (the {what} failed at all {len(np.asarray(ok))}"
         f" designs); check --start/--stop ({'degrees' if args.param == 'delta0' else 'h0'}) "
         "and the fixed design options")
    return True


def out_dir(args, command: str) -> Path:
    """``--out`` of a sweep (default ``runs/COMMAND/TIMESTAMP``), prepared (`output_dir`)."""
    return output_dir(args, timestamped(command))
