"""Argument checks shared by the public functions, the TOML loaders and the command line:
whether values are traced, and the allowed ranges of the physical parameters (docs/model.md,
"Allowed ranges"), checked wherever a value is concrete, before anything is compiled.

Each check takes the name to show: the Python argument (``delta0``), the TOML key
(``delta0_deg``) or the command-line option (``--delta0``), so that every message names what
the user wrote, in the unit they wrote it in."""

from __future__ import annotations

import math
import os

import jax
import numpy as np

# Largest number of polygon sides: a typo must not exhaust memory (n enters every array).
MAX_SIDES = 1024
# Initial module heights, fractions of the stress-free height: (0, COMPRESSION_MAX].
COMPRESSION_MAX = 2.0
# XLA indexes an array's elements with 32-bit integers.
XLA_INDEX_MAX = 2**31 - 1
# Part of the available memory one computation may plan to use.
MEMORY_SHARE = 0.8


def is_traced(tree) -> bool:
    """Whether any leaf of `tree` is a tracer: the call is inside `jax.jit`, `jax.vmap`,
    `jax.grad`, ..., so its values cannot be checked on the host (the caller checked them)."""
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


def range_text(low=None, high=None, *, low_open=False, high_open=False) -> str:
    """``"> 0"``, ``">= 0"``, ``"<= 2"``, ``"in (0, 2]"``, ... for the bounds given."""
    if low is not None and high is not None:
        return f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    if low is not None:
        return f"{'>' if low_open else '>='} {low:g}"
    if high is not None:
        return f"{'<' if high_open else '<='} {high:g}"
    return "finite"


def check_real(name: str, value, *, low=None, high=None, low_open=False, high_open=False,
               scalar=False, unit: str = "", why: str = ""):
    """`value` (a number or an array of them) as a float array, or a `ValueError`/`TypeError`
    that names `name`, the allowed range (with `unit`, and `why` appended) and the value.
    Traced values are not checked (None is returned)."""
    if is_traced(value):
        return None
    if isinstance(value, (bool, np.bool_, str, bytes)) or value is None:
        raise TypeError(f"{name} must be a real number, got {value!r}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise TypeError(f"{name} must be a real number, got {value!r}") from None
    if scalar and arr.ndim != 0:
        raise ValueError(f"{name} must be a scalar, got shape {arr.shape}")
    shown = (f"{float(arr):g}" if arr.ndim == 0 else
             f"{[float(f'{x:g}') for x in arr.ravel()]}" if arr.size <= 8 else
             f"{arr.min():g} .. {arr.max():g}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {shown}")
    bad = np.zeros(arr.shape, bool)
    if low is not None:
        bad |= arr <= low if low_open else arr < low
    if high is not None:
        bad |= arr >= high if high_open else arr > high
    if np.any(bad):
        rng = range_text(low, high, low_open=low_open, high_open=high_open)
        rng += f" {unit}" if unit else ""
        raise ValueError(f"{name} must be {rng}{f' ({why})' if why else ''}, got {shown}")
    return arr


def check_int(name: str, value, *, low=None, high=None) -> int:
    """`value` as an `int` in ``[low, high]``, or an error naming `name`."""
    rng = range_text(low, high)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer {rng}, got {value!r}")
    if (low is not None and value < low) or (high is not None and value > high):
        raise ValueError(f"{name} must be an integer {rng}, got {value!r}")
    return int(value)


def check_sides(name: str, n) -> int:
    """The number of polygon sides, an integer in ``[3, MAX_SIDES]``."""
    return check_int(f"{name} (number of polygon sides)", n, low=3, high=MAX_SIDES)


def delta0_max(n: int) -> float:
    """The upper end of the allowed stress-free twist, ``π − 2π/n`` radians: there a diagonal
    truss spans the diameter of the panels (docs/model.md, "Allowed ranges")."""
    return math.pi - 2.0 * math.pi / n


def check_delta0(name: str, value, n: int, *, degrees: bool = False, n_name: str = "n"):
    """The stress-free twist, in ``[0, π − 2π/n)`` (radians, or degrees with `degrees`). In
    radians, a value beyond ``π`` can only be meant in degrees: the error says so and shows
    the conversion."""
    if is_traced(value):
        return None
    arr = check_real(name, value)
    top = delta0_max(n)
    if not degrees and np.any(np.abs(arr) > math.pi):
        big = float(arr.flat[int(np.argmax(np.abs(arr)))])
        raise ValueError(
            f"{name} is in radians, and {big:g} rad is beyond pi: it looks like degrees; pass "
            f"{name}=np.radians({big:g}) (= {math.radians(big):.6g} rad) for {big:g} degrees")
    hi, unit = (math.degrees(top), "degrees") if degrees else (top, "rad")
    bound = "180 - 360/n" if degrees else "pi - 2 pi/n"
    sep = " " if n_name.startswith("-") else " = "
    why = (f"for {n_name}{sep}{n}: 0 is the untwisted prism; from {bound} = {hi:.6g} {unit} on, "
           "a diagonal truss spans the panels' diameter")
    return check_real(name, value, low=0.0, high=hi, high_open=True, unit=unit, why=why)


def check_compression(name: str, value):
    """Initial module heights, fractions of the stress-free height, in
    ``(0, COMPRESSION_MAX]``."""
    return check_real(name, value, low=0.0, low_open=True, high=COMPRESSION_MAX,
                      unit="(fraction of the stress-free height)")


def check_tolerance(name: str, value):
    """A relative or absolute solver tolerance, in ``(0, 1)``."""
    return check_real(name, value, low=0.0, high=1.0, low_open=True, high_open=True,
                      scalar=True)


def check_duration(name: str, value):
    """A duration (time units), finite and ``> 0``."""
    return check_real(name, value, low=0.0, low_open=True, scalar=True,
                      unit="(time units sqrt(m/k_a))")


def available_memory() -> int:
    """Bytes of memory available to this process: ``MemAvailable`` where the system reports
    it (Linux), else the physical memory."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 2**63 - 1


def _size(num_bytes: float) -> str:
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if num_bytes >= scale:
            return f"{num_bytes / scale:.1f} {unit}"
    return f"{num_bytes / 2**10:.1f} KiB"


def check_grid(name: str, count: int, *, per_item_bytes: float = 0.0,
               per_item_elements: int = 1, what: str = "grid points") -> None:
    """Refuse, before allocating, a grid of `count` items (`name`: the option or argument
    that sets it) whose arrays hold more than XLA's ``2**31 - 1`` elements
    (`per_item_elements` each) or would need more than `MEMORY_SHARE` of the available
    memory (`per_item_bytes` each)."""
    if count * per_item_elements > XLA_INDEX_MAX:
        most = XLA_INDEX_MAX // per_item_elements
        raise ValueError(f"{name}: {count:,} {what} is too large: its arrays would hold "
                         f"{count * per_item_elements:,} elements, past XLA's limit of "
                         f"2**31 - 1; at most {most:,} {what}")
    need = count * per_item_bytes
    have = available_memory()
    if need > MEMORY_SHARE * have:
        most = int(MEMORY_SHARE * have // per_item_bytes) if per_item_bytes else 0
        raise ValueError(f"{name}: {count:,} {what} need about {_size(need)} of memory, more "
                         f"than the {_size(have)} available; at most about {most:,} {what} "
                         "here")
