"""Readable summaries of the package's results: one line per named field, with its number(s)
and unit.

`pretty_repr` is the one formatter; the ``repr_*`` functions below hold the field lists and
units of the public result types, whose ``__repr__`` calls them. Units are those of the
nondimensional model (docs/model.md, "Units and symbols"): lengths in stress-free module heights
``h0``, energies in ``k_a h0²`` (``k_a`` the vertical truss stiffness), time in
``sqrt(m/k_a)`` (``m`` the panel mass), angles in radians (degrees shown alongside).

Arrays are summarised: a scalar as its number, a short vector as a list, anything larger as its
shape, dtype and range. Under `jax.jit` / `jax.vmap` the fields are tracers with no values: a
traced field prints as its shape and dtype, and a repr never raises.

This module imports nothing of the package at import time (every result module may use it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import jax
import numpy as np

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

UNITS_LEGEND = ("units: h0 = stress-free module height, k_a = vertical truss stiffness, "
                "m = panel mass, time unit sqrt(m/k_a)")

# Design quantities of `kresling_jax.design.QUANTITIES`: (one-line description, unit of value).
QUANTITY_INFO: dict[str, tuple[str, str]] = {
    "compaction_ratio": (
        "compaction ratio h_c/h_d: lower over higher stable height (bistable designs)",
        DIMENSIONLESS),
    "energy_barrier_deploy": (
        "energy barrier from the compressed to the deployed stable state", ENERGY),
    "energy_barrier_collapse": (
        "energy barrier from the deployed to the compressed stable state", ENERGY),
    "stable_height_compressed": ("height of the lower stable state (bistable designs)", LENGTH),
    "stable_height_deployed": ("height of the higher stable state", LENGTH),
    "stored_energy": (
        "strain energy on the minimum-energy path at height = compression", ENERGY),
    "axial_frequency": (
        "lowest axial angular frequency (rad per time unit) at the stress-free state",
        FREQUENCY),
    "off_axis_frequency": (
        "lowest off-axis angular frequency (rad per time unit) at the stress-free state",
        FREQUENCY),
    "axial_frequency_other": (
        "lowest axial angular frequency (rad per time unit) at the other stable state",
        FREQUENCY),
    "off_axis_frequency_other": (
        "lowest off-axis angular frequency (rad per time unit) at the other stable state",
        FREQUENCY),
    "deployed_height": (
        "height at t1 of one module released from rest at height = compression", LENGTH),
}

MAX_LIST = 8  # arrays up to this many entries are printed in full


def _short_unit(unit: str) -> str:
    """The unit without its parenthesised explanation (for derived units)."""
    return unit.split(" (", 1)[0] if not unit.startswith("(") else unit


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


def is_traced(x) -> bool:
    return isinstance(x, jax.core.Tracer)


def concrete(x):
    """`x` as a NumPy array, or None if it is traced (or not an array)."""
    if x is None or is_traced(x):
        return None
    try:
        return np.asarray(x)
    except Exception:  # noqa: BLE001 - anything without values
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
            getter = (lambda name=label: getattr(obj, name))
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


def _safe(fn: Callable[[], str], default: str = "") -> str:
    try:
        return fn()
    except Exception:  # noqa: BLE001
        return default


def _batch_shape(x) -> tuple:
    return tuple(np.shape(x)) if getattr(x, "shape", None) is not None else ()


def _counts(arr, names: dict | None = None) -> str:
    """``"a: 3, b: 2"`` counts of the values of a concrete array."""
    vals, counts = np.unique(np.asarray(arr).ravel(), return_counts=True)
    parts = []
    for v, c in zip(vals.tolist(), counts.tolist()):
        name = names.get(v, str(v)) if names else str(v)
        parts.append(f"{name}: {c}")
    return ", ".join(parts) if parts else "none"


# --------------------------------------------------------------------------------------------
# Field lists of the public result types
# --------------------------------------------------------------------------------------------

REGION_NAMES = ("I", "II", "III", "IV")


def _region_names(region):
    arr = concrete(region)
    if arr is None:
        return region
    names = np.asarray(["?", *REGION_NAMES])[np.clip(arr.astype(int), 0, 4)]
    return names.item() if names.ndim == 0 else (
        ", ".join(names.tolist()) if names.size <= MAX_LIST else
        "counts " + _counts(names))


def repr_quantity(q) -> str:
    return pretty_repr(q, [("value", None), ("defined", None)],
                       notes=["(the unit is the quantity's: see kresling_jax.design)"])


def repr_quantity_grad(g) -> str:
    desc, unit = QUANTITY_INFO.get(g.name, ("", None))
    fields = [("value", unit)]
    for i, p in enumerate(g.params):
        fields.append((f"d/d({p})", gradient_unit(unit, p),
                       lambda i=i: np.asarray(concrete(g.grad))[..., i]
                       if concrete(g.grad) is not None else g.grad))
    fields.append(("defined", None))
    batch = _batch_shape(g.value)
    title = f"QuantityGrad {g.name}" + (f", batch {batch}" if batch else "")
    d = concrete(g.defined)
    if d is not None and not bool(np.all(d)):
        title += " (UNDEFINED where defined is False: value NaN, gradient 0)"
    return pretty_repr(g, fields, title=title, notes=[desc] if desc else [])


def repr_design_jacobian(dj) -> str:
    params = ("delta0", "R0", "r_k")
    fields = []
    for k, name in enumerate(dj.names):
        unit = QUANTITY_INFO.get(name, ("", None))[1]
        fields.append((name, unit, lambda k=k: np.asarray(concrete(dj.value))[..., k]))
        for i, p in enumerate(params):
            fields.append((f"  d/d({p})", gradient_unit(unit, p),
                           lambda k=k, i=i: np.asarray(concrete(dj.grad))[..., k, i]))
        fields.append(("  defined", None, lambda k=k: np.asarray(concrete(dj.defined))[..., k]))
    return pretty_repr(dj, fields, title="DesignJacobian (value, then its gradient)")


def repr_stable_states(s) -> str:
    batch = _batch_shape(s.region)
    title = "StableStates" + (f", batch {batch}" if batch else "")
    region = concrete(s.region)
    if region is not None and region.ndim == 0:
        title += f" (region {_region_names(region)}"
        has = concrete(s.has_other)
        title += ", bistable)" if has is not None and bool(has) else ", monostable)"
    fields = [
        ("region", None, lambda: _region_names(s.region)), ("has_other", None),
        ("extended_height", LENGTH), ("extended_phi", ANGLE), ("extended_energy", ENERGY),
        ("other_height", LENGTH), ("other_phi", ANGLE), ("other_energy", ENERGY),
        ("saddle_height", LENGTH), ("saddle_phi", ANGLE), ("saddle_energy", ENERGY),
        ("barrier_deploy", ENERGY), ("barrier_collapse", ENERGY),
        ("compaction_ratio", DIMENSIONLESS),
        ("flat_stiffness", STIFFNESS + " (d²E/dp3² at p3 = 0)"),
        ("flat_energy", ENERGY + " (E at p3 = 0)"),
        ("num_stationary", None), ("ok", None),
    ]
    notes = ["other_*, saddle_* and barriers are placeholders where has_other is False",
             UNITS_LEGEND]
    return pretty_repr(s, fields, title=title, notes=notes)


def repr_well_criterion(w) -> str:
    batch = _batch_shape(w.saddle_height)
    title = "WellCriterion (energy criterion of the outcome)" + (f", batch {batch}" if batch
                                                                 else "")
    fields = [("saddle_height", LENGTH), ("barrier", ENERGY), ("other_energy", ENERGY),
              ("extended_above", None), ("ok", None)]
    return pretty_repr(w, fields, title=title,
                       notes=['see docs/model.md, "Outcome and basin criterion"'])


def repr_path_point(p) -> str:
    batch = _batch_shape(p.height)
    title = "PathPoint (minimum-energy path)" + (f", shape {batch}" if batch else "")
    fields = [("height", LENGTH), ("phi", ANGLE), ("gamma", ANGLE), ("energy", ENERGY),
              ("strain_vertical", DIMENSIONLESS), ("strain_diagonal", DIMENSIONLESS),
              ("ok", None)]
    return pretty_repr(p, fields, title=title, notes=[UNITS_LEGEND])


def repr_region_boundaries(b) -> str:
    fields = [("value", "rad if delta0 was swept, h0 if R0", lambda: b.value),
              ("value in degrees", "deg (if delta0 was swept)",
               lambda: np.round(np.degrees(concrete(b.value)), 4) + 0.0),
              ("from_region", None, lambda: _region_names(b.from_region)),
              ("to_region", None, lambda: _region_names(b.to_region)),
              ("width", "(bracket: error bound on value, same unit)")]
    n = _safe(lambda: str(int(np.shape(b.value)[0])), "?")
    return pretty_repr(b, fields, title=f"RegionBoundaries ({n} boundaries)")


def _status_text(status, enum) -> str:
    from .simulation import STATUS_NAMES

    parts = []
    for name in STATUS_NAMES:
        hit = concrete(status == getattr(enum, name))
        if hit is None:
            return "traced"
        if hit.ndim == 0:
            if bool(hit):
                return f"{name} ({enum[getattr(enum, name)]})"
        elif hit.any():
            parts.append(f"{name}: {int(hit.sum())}")
    return ", ".join(parts) if parts else "unknown"


def repr_solution(sol) -> str:
    from .simulation import Status

    batch = tuple(np.shape(sol.t_final))
    N = _safe(lambda: str(np.shape(sol.final_module_heights)[-1]), "?")
    T = _safe(lambda: str(np.shape(sol.ts)[-1]), "?")
    title = (f"Solution ({sol.model} model, {N} module(s), {T} saved times"
             + (f", batch {batch})" if batch else ")"))
    fields = [
        ("status", None, lambda: _status_text(sol.status, Status)),
        ("t_final", TIME), ("num_steps", None), ("num_accepted_steps", None),
        ("num_rejected_steps", None), ("num_function_evals", None),
        ("final_module_heights", LENGTH), ("final_module_twists", ANGLE), ("inverted", None),
        ("final energy", ENERGY, lambda: sol.energy[..., -1]),
        ("ts", TIME), ("ys", None),
    ]
    state = ("[z, twist, z rate, twist rate] per panel" if sol.model == "axial" else
             "[p (3), quaternion (4, scalar first), v (3), body-frame omega (3)] per panel")
    return pretty_repr(sol, fields, title=title, notes=[f"ys: {state}", UNITS_LEGEND])


def repr_modes(m) -> str:
    from .modes import lowest_frequencies

    D = _safe(lambda: str(np.shape(m.eigenvalues)[-1]), "?")
    batch = _batch_shape(m.residual)
    title = f"Modes ({D} coordinates" + (f", batch {batch})" if batch else ")")

    def low(k):
        return lambda: lowest_frequencies(m)[k]

    fields = [("lowest axial frequency", FREQUENCY, low(0)),
              ("lowest off-axis frequency", FREQUENCY, low(1)),
              ("frequencies", FREQUENCY), ("eigenvalues", EIGENVALUE),
              ("is_axial", None), ("stable", None), ("residual", ENERGY + " per coordinate unit"),
              ("shapes", None), ("stiffness", None), ("mass", None)]
    notes = ["frequencies are angular (rad per time unit); cycles per time unit = / 2π",
             "coordinates per panel: (p1, p2, p3, γ, β, α)"]
    return pretty_repr(m, fields, title=title, notes=notes)


def repr_modal_sweep(ms) -> str:
    B = _safe(lambda: str(np.shape(ms.values)[-1]), "?")
    fields = [("values", "(rad for delta0, h0 for R0)")]
    for branch in ("A", "B"):
        fields += [(f"axial_{branch}", FREQUENCY), (f"off_axis_{branch}", FREQUENCY),
                   (f"valid_{branch}", None), (f"stable_{branch}", None)]
    fields.append(("height_B", LENGTH))
    notes = ["branch A: stress-free state; branch B: the other stable state (NaN: none or "
             "unstable)", "frequencies are angular (rad per time unit); cycles = / 2π"]
    return pretty_repr(ms, fields, title=f"ModalSweep ({B} designs)", notes=notes)


def repr_optimize_result(r) -> str:
    title = f"OptimizeResult (params {', '.join(r.params)}): {r.message}"
    fields = []
    for i, p in enumerate(r.params):
        fields.append((f"x[{p}]", ANGLE if p == "delta0" else
                       (LENGTH if p == "R0" else DIMENSIONLESS),
                       lambda i=i: np.asarray(concrete(r.x))[..., i]))
    fields += [("objective", None), ("constraints", "(<= 0 feasible)"), ("multipliers", None),
               ("converged", None), ("best", None, lambda: r.best),
               ("num_iterations", None, lambda: int(np.shape(r.history_x)[0]) - 1),
               ("num_inner_steps", None)]
    notes = ["one row per starting point"]
    return pretty_repr(r, fields, title=title, notes=notes)


def repr_basin_map(bm) -> str:
    shape = _safe(lambda: str(tuple(np.shape(bm.labels))), "?")
    grid = f"{bm.param}" + (f" × {bm.param2}" if bm.param2 else "") + " × compression"
    title = f"BasinMap {grid} {shape}, {bm.model} model, {bm.solver}"

    def vals(name, param):
        def get():
            v = concrete(getattr(bm, name))
            if v is None:
                return getattr(bm, name)
            v = np.degrees(v) if param == "delta0" else v
            return v if v.size <= MAX_LIST else (
                f"{v.size} values {format_number(v.min())} .. {format_number(v.max())}")
        return get

    def unit(param):
        return {"delta0": "deg", "damping": "(scale of the critical damping)", "R0": LENGTH,
                "omega2": "rad per time unit"}.get(param, DIMENSIONLESS)

    N = bm.num_modules
    label_names = {-1: "-1 (undecided/failed)"}
    if N == 1:
        label_names.update({1: "1 (deployed)", 0: "0 (other stable state)"})
    else:
        label_names.update({k: f"{k} deployed" for k in range(N + 1)})
    from .basins import CELL_STATUS

    fields = [(bm.param, unit(bm.param), vals("values", bm.param))]
    if bm.param2:
        fields.append((bm.param2, unit(bm.param2), vals("values2", bm.param2)))
    fields += [
        ("compressions", FRACTION, vals("compressions", None)),
        ("labels", None, lambda: _counts(bm.labels, label_names)),
        ("undecided", None, lambda: int(np.sum(np.asarray(bm.labels) < 0))),
        ("status", None, lambda: _counts(bm.status, dict(enumerate(CELL_STATUS)))),
        ("inverted", None, lambda: int(np.sum(np.asarray(bm.inverted)))),
        ("num_modules", None, lambda: N), ("t1", TIME, lambda: bm.t1),
        *[(name, unit_, (lambda name=name: getattr(bm, name)))
          for name, unit_ in (("t_max", TIME), ("contact_stiffness", STIFFNESS),
                              ("thickness", LENGTH), ("kick_velocity", "h0 per time unit"),
                              ("kick_omega", ANGULAR_RATE + " (space frame)"))
          if hasattr(bm, name)],
        ("rtol", None, lambda: bm.rtol), ("atol", None, lambda: bm.atol),
        ("cells_computed", None, lambda: bm.cells_computed),
        ("wall_time_s", SECONDS, lambda: bm.wall_time_s),
        ("compile_time_s", SECONDS, lambda: bm.compile_time_s),
        ("cells_per_second", "decided cells per second", lambda: bm.cells_per_second),
    ]
    return pretty_repr(bm, fields, title=title,
                       notes=["labels: modules on the stress-free side when decided; -1 "
                              "undecided by the horizon or failed (never guessed)"])
