"""Readable summaries of results: one line per named field, with its number(s) and unit
(`pretty_repr`). It knows no result type: each result class lists its own fields and units in
its ``__repr__``. Units are those of the nondimensional model (docs/model.md, "Units and
symbols"); angles in radians show their degrees alongside. A traced field prints as its shape and
dtype, and a repr never raises."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence

import numpy as np

from ._checks import is_traced

# Units (strings printed after a number).
DIMENSIONLESS = "(dimensionless)"
LENGTH = "h0"
ENERGY = "k_a h0²"
STIFFNESS = "k_a"
ANGLE = "rad"
ANGULAR_RATE = "rad per time unit"
TIME = "time units sqrt(m/k_a)"
FREQUENCY = "sqrt(k_a/m) (angular frequency, rad per time unit)"
EIGENVALUE = "k_a/m (squared angular frequency)"
FRACTION = "(fraction of the stress-free height)"
SECONDS = "s (wall clock)"

# The nondimensional units as figures write them on an axis (matplotlib mathtext), by quantity
# kind (the kinds of `kresling_jax.units.KINDS`, and the angles): see `axis_label`.
AXIS_UNITS = {
    "length": r"$h_0$",
    "force": r"$k_a h_0$",
    "torque": r"$k_a h_0^2$",
    "energy": r"$k_a h_0^2$",
    "stiffness": r"$k_a$",
    "time": r"$\sqrt{m/k_a}$",
    "frequency": r"$\sqrt{k_a/m}$",
    "angular_rate": r"rad per $\sqrt{m/k_a}$",
    "eigenvalue": r"$k_a/m$",
    "velocity": r"$h_0\sqrt{k_a/m}$",
    "dimensionless": "dimensionless",
    "angle": "rad",
    "degrees": "deg",
}

UNITS_LEGEND = ("units: h0 = stress-free module height, k_a = vertical truss stiffness, "
                "m = panel mass, time unit sqrt(m/k_a)")

MAX_LIST = 8  # arrays up to this many entries are printed in full


def _short_unit(unit: str) -> str:
    """The unit without its parenthesised explanation (for derived units)."""
    return unit.split(" (", 1)[0] if not unit.startswith("(") else unit


def axis_label(quantity: str, unit: str) -> str:
    """The label of a figure's axis, ``"quantity (unit)"``: `unit` a kind of `AXIS_UNITS`
    (``"length"``, ``"time"``, ``"energy"``, ...) for its nondimensional unit, any other
    string (a physical unit, ``"mm"``) as it is."""
    return f"{quantity} ({AXIS_UNITS.get(unit, unit)})"


def gradient_unit(value_unit: str | None, param: str, *, degrees: bool = False) -> str:
    """Unit of ``d(value)/d(param)``: e.g. ``"h0 per radian"``, ``"per unit R0"``."""
    per = {"delta0": "per degree" if degrees else "per radian", "R0": "per unit R0",
           "r_k": "per unit r_k"}.get(param, f"per unit {param}")
    if value_unit is None or value_unit == DIMENSIONLESS:
        return per
    return f"{_short_unit(value_unit)} {per}"


# --------------------------------------------------------------------------------------------
# Formatting of values
# --------------------------------------------------------------------------------------------


def concrete(x):
    """`x` as a NumPy array, or None if it is traced (or not an array)."""
    if x is None or is_traced(x):
        return None
    try:
        return np.asarray(x)
    except Exception:  # noqa: BLE001 - a repr must not raise (anything without values)
        return None


def format_number(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    v = float(v)
    if math.isnan(v):
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return f"{v:.6g}"


def _nested(arr: np.ndarray) -> str:
    if arr.ndim == 0:
        return format_number(arr.item())
    return "[" + ", ".join(_nested(a) for a in arr) + "]"


def summarize(x, *, max_list: int = MAX_LIST) -> str:
    """A short text for one value: number, short list, or shape/dtype/range of an array."""
    if x is None:
        return "None"
    if isinstance(x, str):
        return x
    if isinstance(x, (bool, int, float, np.generic)):
        return format_number(x)
    if isinstance(x, (tuple, list)) and all(isinstance(v, str) for v in x):
        return ", ".join(x) if x else "()"
    shape, dtype = getattr(x, "shape", None), getattr(x, "dtype", None)
    if is_traced(x):
        return f"traced, shape {tuple(shape)}, {dtype}"
    arr = concrete(x)
    if arr is None or arr.dtype == object:
        return f"shape {shape}, {dtype}" if shape is not None else type(x).__name__
    if arr.ndim == 0:
        return format_number(arr.item())
    if arr.size <= max_list:
        return _nested(arr)
    head = f"array {arr.shape} {arr.dtype}"
    if arr.dtype == bool:
        return f"{head}: {int(arr.sum())} of {arr.size} true"
    if not np.issubdtype(arr.dtype, np.number):
        return head
    finite = np.isfinite(arr)
    bad = arr.size - int(finite.sum())
    if not finite.any():
        return f"{head}: no finite entry"
    vals = arr[finite]
    text = f"{head}, min {format_number(vals.min())}, max {format_number(vals.max())}"
    return text + (f", {bad} not finite" if bad else "")


def _with_degrees(x, text: str) -> str:
    arr = concrete(x)
    if arr is None or arr.dtype.kind not in "fiu" or arr.size > MAX_LIST:
        if arr is not None and arr.dtype.kind == "f" and arr.size > MAX_LIST:
            fin = arr[np.isfinite(arr)]
            if fin.size:
                return (f"{text} (degrees: {format_number(np.degrees(fin.min()))} .. "
                        f"{format_number(np.degrees(fin.max()))})")
        return text
    return f"{text} ({_nested(np.round(np.degrees(arr.astype(float)), 4) + 0.0)} deg)"


def pretty_repr(obj, fields: Sequence[tuple], *, title: str | None = None,
                notes: Sequence[str] = ()) -> str:
    """Readable multi-line text of a result object.

    **Arguments:**

    - `obj`: the object (its type names the first line unless `title` is given).
    - `fields`: ``(name, unit)`` pairs (the value is ``getattr(obj, name)``) or
      ``(label, unit, value)`` triples (`value` may be a zero-argument callable, evaluated
      safely). `unit` is a string or None; ``"rad"`` values also show in degrees.
    - `title`: the first line (default: the type's name).
    - `notes`: extra lines printed after the fields.

    **Returns:** one line per field, ``label = value unit``. Never raises: a value that cannot
    be computed (e.g. under tracing) shows as its shape, or as ``<unavailable>``.
    """
    lines, rows = [title or type(obj).__name__], []
    for item in fields:
        if len(item) == 2:
            label, unit = item
            getter = functools.partial(getattr, obj, label)
        else:
            label, unit, value = item
            getter = value if callable(value) else (lambda v=value: v)
        try:
            value = getter()
            text = summarize(value)
            if unit and not text.startswith("traced"):
                text = f"{text} {unit}"
            if unit == ANGLE:
                text = _with_degrees(value, text)
        except Exception:  # noqa: BLE001 - a repr must not raise
            text = "<unavailable>"
        rows.append((label, text))
    width = max((len(label) for label, _ in rows), default=0)
    lines += [f"  {label:<{width}} = {text}" for label, text in rows]
    lines += [f"  {n}" for n in notes]
    return "\n".join(lines)


def safe(fn: Callable[[], str], default: str = "") -> str:
    try:
        return fn()
    except Exception:  # noqa: BLE001 - a repr must not raise
        return default


def batch_shape(x) -> tuple:
    return tuple(np.shape(x)) if getattr(x, "shape", None) is not None else ()


def counts(arr, names: dict | None = None) -> str:
    """``"a: 3, b: 2"`` counts of the values of a concrete array."""
    vals, counts = np.unique(np.asarray(arr).ravel(), return_counts=True)
    parts = []
    for v, c in zip(vals.tolist(), counts.tolist()):
        name = names.get(v, str(v)) if names else str(v)
        parts.append(f"{name}: {c}")
    return ", ".join(parts) if parts else "none"
