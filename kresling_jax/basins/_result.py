"""The results of basin maps: `BasinMap` (a grid) and `BasinCells` (cells of design rows), the
cells' status `CellStatus`, and the map's file format (`save`, `load`: self-describing ``.npz``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import equinox as eqx
import numpy as np

from .. import _io
from .._format import (
    ANGULAR_RATE,
    DIMENSIONLESS,
    FRACTION,
    LENGTH,
    MAX_LIST,
    SECONDS,
    STIFFNESS,
    TIME,
    concrete,
    counts,
    format_number,
    pretty_repr,
    safe,
)
from .._types import Array, Bool, Float, Int
from . import _lanes


class CellStatus(eqx.Enumeration):
    """How a basin cell ended. The result arrays (`BasinMap.status`, `BasinCells.status`, and
    the files) hold it as an int8 code: the member's position in `CELL_STATUS_NAMES`."""

    decided = "decided: its total energy fell below the criterion's barrier (its label is final)"
    undecided_by_t_max = "undecided: still above the barrier at t_max (label -1; raise t_max)"
    max_steps = "stopped: the step budget max_steps ran out before a decision (label -1)"
    nonfinite = "stopped: a step became NaN or Inf (label -1)"
    statics_failed = ("skipped: the design's stable-state analysis or the cell's initial twist "
                      "failed (label -1)")


# `CellStatus`'s members in their order: a cell's int8 code is its status's position here.
CELL_STATUS_NAMES = ("decided", "undecided_by_t_max", "max_steps", "nonfinite", "statics_failed")
# The lane pool's result codes are those positions: a cell whose design statics failed is one
# the pool skipped (`tests/test_basins.py::test_cell_status_codes_are_the_pools`).
_LANE_STATUS = {_lanes.EVENT: "decided", _lanes.HORIZON: "undecided_by_t_max",
                _lanes.MAX_STEPS: "max_steps", _lanes.NONFINITE: "nonfinite",
                _lanes.SKIPPED: "statics_failed"}
_DECIDED = CELL_STATUS_NAMES.index("decided")


def _status_names(status) -> np.ndarray:
    return np.asarray(CELL_STATUS_NAMES)[np.asarray(status)]


class AbstractBasinResult(eqx.Module):
    """What `BasinMap` and `BasinCells` share: per-cell labels and status codes, final times,
    the first horizon and the solve statistics of the call."""

    labels: eqx.AbstractVar[Int[Array, "*cells"]]
    status: eqx.AbstractVar[Int[Array, "*cells"]]
    t_final: eqx.AbstractVar[Float[Array, "*cells"]]
    t1: eqx.AbstractVar[float]
    wall_time_s: eqx.AbstractVar[float]
    cells_computed: eqx.AbstractVar[int]

    @property
    def num_cells(self) -> int:
        return int(np.prod(np.shape(self.labels)))

    @property
    def num_undecided(self) -> int:
        """Cells without a label (status other than decided: undecided by `t_max` or failed)."""
        return int(np.sum(~self.decided))

    @property
    def decided_after_t1(self) -> Bool[Array, "*cells"]:
        """Cells the adaptive horizon decided: still undecided at `t1`, decided by `t_max`."""
        return self.decided & (np.asarray(self.t_final) > self.t1)

    @property
    def decided(self) -> Bool[Array, "*cells"]:
        return np.asarray(self.status) == _DECIDED

    @property
    def status_names(self) -> np.ndarray:
        """Every cell's `CellStatus` name (`CELL_STATUS_NAMES`), a string array of the cells'
        shape."""
        return _status_names(self.status)

    @property
    def cells_per_second(self) -> float:
        """Decided cells per second of solve time (compilation excluded; cells from disk and
        cells decided at ``t = 0`` included; ``nan`` when nothing was computed)."""
        if self.cells_computed == 0 or self.wall_time_s <= 0:
            return float("nan")
        frac = float(np.mean(self.decided))
        return self.cells_computed * frac / self.wall_time_s


class BasinMap(AbstractBasinResult):
    """A basin-of-attraction map (arrays are NumPy/JAX arrays; shapes with ``K`` values of the
    first parameter, ``K2`` of the second (1 when there is none), ``M`` compressions, ``N``
    modules, ``S`` = 4 (axial) or 13 (full) state entries per free panel).

    **Fields:**

    - `param`, `param2`: static names of the design parameters (``param2`` None for one).
    - `values` ``(K,)``, `values2` ``(K2,)``: their values, in the Python API's units (**radians**
      for ``delta0``; ``damping`` is the scale of the critical damping).
    - `compressions` ``(M,)``: initial heights as fractions of the stress-free height.
    - `labels` ``(K, K2, M)`` int32: modules deployed (one module: 1 deployed, 0 other state),
      ``-1`` undecided or failed.
    - `status` ``(K, K2, M)`` int8: every cell's `CellStatus`, as its position in
      `CELL_STATUS_NAMES` (`status_names` gives the names).
    - `inverted` ``(K, K2, M)`` bool: some module ended on the mirror side (``p3 < 0``).
    - `final_states` ``(K, K2, M, N, S)``: state when the cell was decided (or stopped).
    - `t_final`, `energy_final` ``(K, K2, M)``: its time and total energy.
    - `num_steps`, `num_rejected_steps` ``(K, K2, M)`` int32: solver statistics per cell.
    - `region`, `saddle_height`, `other_height`, `barrier`, `other_energy`, `ok_statics`
      ``(K, K2)``: the design's region (1..4), saddle height (0 for a monostable design: the
      flat state), the second stable state's height (placeholder where
      monostable, region 1: the stress-free height, as `StableStates`), the barrier energy
      ``E_s`` and other-state energy used by the criterion, and whether `stable_states`
      succeeded.
    - `model`, `solver` (static strings), `num_modules` (static), `rtol`, `atol`, `t1`,
      `t_max` (static floats: the first horizon and the cap to which undecided cells carry on).
    - `contact_stiffness`, `thickness` (static floats: the panel contact, ``k_c = 0`` off),
      `kick_velocity`, `kick_omega` (static 3-tuples: the top panel's initial velocity and
      space-frame angular velocity; with ``param`` or ``param2`` ``"omega2"`` the E2 component
      of every cell is its ``omega2`` value instead).
    - `base_design` (static ``(n, R0, delta0, r_k, r_c)``, radians; None in files written
      before it was recorded): the design the parameters vary around; `damping_scale` (static):
      the damping scale where ``damping`` is not a parameter.
    - `wall_time_s`: solve time of the chunks computed by this call (seconds, compilation
      excluded); `compile_time_s`: seconds to compute the cells' statics and initial states
      and to compile the chunk program (overlapped where the program compiles in the
      background, so the two are not told apart); `cells_computed`: cells solved by this call
      (the rest came from disk).
    """

    param: str = eqx.field(static=True)
    param2: str | None = eqx.field(static=True)
    values: Float[Array, " K"]
    values2: Float[Array, " K2"]
    compressions: Float[Array, " M"]
    labels: Int[Array, "K K2 M"]
    status: Int[Array, "K K2 M"]
    inverted: Bool[Array, "K K2 M"]
    final_states: Float[Array, "K K2 M N S"]
    t_final: Float[Array, "K K2 M"]
    energy_final: Float[Array, "K K2 M"]
    num_steps: Int[Array, "K K2 M"]
    num_rejected_steps: Int[Array, "K K2 M"]
    region: Int[Array, "K K2"]
    saddle_height: Float[Array, "K K2"]
    other_height: Float[Array, "K K2"]
    barrier: Float[Array, "K K2"]
    other_energy: Float[Array, "K K2"]
    ok_statics: Bool[Array, "K K2"]
    model: str = eqx.field(static=True)
    solver: str = eqx.field(static=True)
    num_modules: int = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    t1: float = eqx.field(static=True)
    wall_time_s: float = eqx.field(static=True)
    compile_time_s: float = eqx.field(static=True)
    cells_computed: int = eqx.field(static=True)
    t_max: float | None = eqx.field(static=True, default=None)
    contact_stiffness: float = eqx.field(static=True, default=0.0)
    thickness: float = eqx.field(static=True, default=0.02)
    kick_velocity: tuple = eqx.field(static=True, default=(0.0, 0.0, 0.0))
    kick_omega: tuple = eqx.field(static=True, default=(0.0, 0.0, 0.0))
    base_design: tuple | None = eqx.field(static=True, default=None)
    damping_scale: float = eqx.field(static=True, default=1.0)

    def __repr__(self) -> str:
        return _repr_basin_map(self)

    def labels_2d(self) -> Int[Array, "K M"]:
        """Labels of a one-parameter map as ``(K, M)``."""
        if self.param2 is not None:
            raise ValueError("labels_2d needs a one-parameter map (param2 is set)")
        return np.asarray(self.labels)[:, 0, :]


class BasinCells(AbstractBasinResult):
    """The cells of `basin_cells`: one module or chain per cell, each of a row of `designs`
    (``C`` cells, ``D`` design rows, ``N`` modules, ``S`` = 4 (axial) or 13 (full) state
    entries per free panel).

    **Fields:**

    - `designs` ``(D, 6)``: the design rows (`DESIGN_COLUMNS`; ``delta0`` in **radians**).
    - `design_index` ``(C,)``: every cell's row of `designs` (or ``(C, N)``: every module's).
      `compressions` ``(C,)``: its initial height, a fraction of the stress-free height (every
      module).
    - `labels`, `status`, `inverted`, `final_states`, `t_final`, `energy_final`, `num_steps`,
      `num_rejected_steps`: per cell (leading axis ``C``), as the fields of `BasinMap`.
    - `region`, `saddle_height`, `other_height`, `barrier`, `other_energy`, `ok_statics`
      ``(D,)``: per design, as the fields of `BasinMap`.
    - `n` (polygon sides), `model`, `solver`, `num_modules`, `rtol`, `atol`, `t1`, `t_max`,
      `contact_stiffness`, `thickness`, `kick_velocity`, `kick_omega` (static): what the cells
      were computed with (as `BasinMap`'s).
    - `wall_time_s`, `compile_time_s`, `cells_computed`: as `BasinMap`'s.
    """

    designs: Float[Array, "D 6"]
    design_index: Int[Array, " C *N"]
    compressions: Float[Array, " C"]
    labels: Int[Array, " C"]
    status: Int[Array, " C"]
    inverted: Bool[Array, " C"]
    final_states: Float[Array, "C N S"]
    t_final: Float[Array, " C"]
    energy_final: Float[Array, " C"]
    num_steps: Int[Array, " C"]
    num_rejected_steps: Int[Array, " C"]
    region: Int[Array, " D"]
    saddle_height: Float[Array, " D"]
    other_height: Float[Array, " D"]
    barrier: Float[Array, " D"]
    other_energy: Float[Array, " D"]
    ok_statics: Bool[Array, " D"]
    n: int = eqx.field(static=True)
    model: str = eqx.field(static=True)
    solver: str = eqx.field(static=True)
    num_modules: int = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    t1: float = eqx.field(static=True)
    t_max: float = eqx.field(static=True)
    contact_stiffness: float = eqx.field(static=True)
    thickness: float = eqx.field(static=True)
    kick_velocity: tuple = eqx.field(static=True)
    kick_omega: tuple = eqx.field(static=True)
    wall_time_s: float = eqx.field(static=True)
    compile_time_s: float = eqx.field(static=True)
    cells_computed: int = eqx.field(static=True)


def _check_integrated(status: Int[Array, " C"], steps: Int[Array, " C"],
                      meant: Bool[Array, " C"]) -> None:
    """Raise where a chunk came back with cells that were never integrated.

    A cell that enters the lane pool takes at least one step before it gets any status, so a
    cell meant to be integrated (`meant`: its statics succeeded, not padding) with 0 `steps`
    must be one decided at ``t = 0`` (status ``decided``: it never entered). Any other such cell was
    dropped by the compiled program: a `RuntimeError` instead of a map that calls it
    undecided.

    **Arguments:** `status`, `steps`: ``(C,)`` the chunk's per-cell status codes and attempted
    steps; `meant`: ``(C,)`` bool, the cells handed to the pool.
    """
    never = np.asarray(meant) & (np.asarray(steps) == 0) & (np.asarray(status) != _DECIDED)
    if np.any(never):
        import jax
        import jaxlib

        raise RuntimeError(
            f"{int(np.sum(never))} of {int(np.sum(meant))} basin-map cells handed to the solver "
            f"came back never integrated (0 steps, not decided at t = 0); the installed jax "
            f"{jax.__version__} (jaxlib {jaxlib.__version__}) is the likely cause: use a jax "
            f"release within the package's declared requirements")


_ARRAY_FIELDS = ("values", "values2", "compressions", "labels", "status", "inverted",
                 "final_states", "t_final", "energy_final", "num_steps", "num_rejected_steps",
                 "region", "saddle_height", "other_height", "barrier", "other_energy", "ok_statics")
_META_FIELDS = ("param", "param2", "model", "solver", "num_modules", "rtol", "atol", "t1",
                "wall_time_s", "compile_time_s", "cells_computed", "t_max", "contact_stiffness",
                "thickness", "kick_velocity", "kick_omega", "base_design", "damping_scale")
_PARAM_UNITS = {"delta0": "rad", "R0": "h0", "r_k": "dimensionless (k_b/k_a)",
                "damping": "dimensionless (scale of the critical damping a0/sqrt(n))",
                "omega2": "rad per time unit (initial space-frame angular velocity of the top "
                          "panel about E2)"}


def _file_units(bm: BasinMap) -> dict:
    """Unit (or meaning) of every array `save` writes."""
    return {
        "values": _PARAM_UNITS[bm.param],
        "values2": _PARAM_UNITS[bm.param2] if bm.param2 else "unused (single placeholder 0)",
        "compressions": "fraction of the stress-free height",
        "labels": "count: modules on the stress-free side of the saddle when decided (one "
                  "module: 1 deployed, 0 other stable state); -1 undecided by t_max or failed",
        "status": "code, see status_codes",
        "inverted": "bool: some module ended on the mirror side (p3 < 0)",
        "final_states": "see final_states_layout",
        "t_final": "time units (when the cell was decided or stopped)",
        "energy_final": "k_a h0^2 (total energy: strain + contact + kinetic, at t_final)",
        "num_steps": "count (attempted solver steps)", "num_rejected_steps": "count",
        "region": "1..4 (I monostable, II asymmetric bistable, III symmetric bistable, IV "
                  "extended)",
        "saddle_height": "h0 (0 for a monostable design: the flat state)",
        "other_height": "h0 (second stable state; the stress-free height where monostable)",
        "barrier": "k_a h0^2 (saddle energy E_s of the criterion, plus contact at the saddle "
                   "height)",
        "other_energy": "k_a h0^2 (energy of the other stable state)",
        "ok_statics": "bool: the design's stable-state analysis succeeded",
        "meta": "JSON string of the map's static fields (read by kresling_jax.basins.load)",
    }


def save(path: str | Path, bm: BasinMap) -> Path:
    """Write a `BasinMap` to an ``.npz`` file (atomically); `load` reads it back. Besides the
    arrays it holds ``meta`` (the static fields, JSON, for `load`) and ``metadata`` (a JSON
    string, `kresling_jax._io.load_metadata`, that describes the file to a reader without this
    package: the map's parameters, the unit of every array, the layout of ``final_states``,
    the package version)."""
    meta = {k: getattr(bm, k) for k in _META_FIELDS}
    arrays = {k: np.asarray(getattr(bm, k)) for k in _ARRAY_FIELDS}
    arrays["meta"] = np.asarray(json.dumps(meta))
    S = np.shape(bm.final_states)[-1]
    return _io.save_described_npz(
        path, arrays, units=_file_units(bm),
        description="basin-of-attraction map: cells (values, values2, compressions), each "
                    "released and labelled by the rigorous energy criterion of "
                    "kresling_jax.basins",
        axes=["values (param)", "values2 (param2)", "compressions"],
        param=bm.param, param2=bm.param2,
        final_states_layout=("shape (K, K2, M, N, S): values, values2, compressions, modules; "
                             + (_io.AXIAL_STATE_LAYOUT if S == 4 else _io.FULL_STATE_LAYOUT)),
        status_codes={str(k): v for k, v in enumerate(CELL_STATUS_NAMES)},
        map={**{k: meta[k] for k in ("model", "solver", "num_modules", "rtol", "atol", "t1",
                                     "t_max", "contact_stiffness", "thickness",
                                     "kick_velocity", "kick_omega", "damping_scale")},
             "base_design": None if bm.base_design is None else dict(
                 zip(("n", "R0", "delta0", "r_k", "r_c"), bm.base_design),
                 delta0_deg=math.degrees(bm.base_design[2]))},
        kick_note="kick_velocity (h0 per time unit) and kick_omega (rad per time unit, space "
                  "frame) of the top panel, added to the rest state of every cell",
        conventions=_io.CONVENTIONS,
    )


def load(path: str | Path) -> BasinMap:
    """Read a `BasinMap` written by `save`."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"basin map file not found: {path}")
    with np.load(path, allow_pickle=False) as f:
        meta = json.loads(str(f["meta"]))
        arrays = {k: f[k] for k in _ARRAY_FIELDS}
    for k in ("kick_velocity", "kick_omega", "base_design"):
        if meta.get(k) is not None:
            meta[k] = tuple(meta[k])
    return BasinMap(**arrays, **meta)


# Readable summaries (`__repr__` of the result classes above)

def _repr_basin_map(bm) -> str:
    shape = safe(lambda: str(tuple(np.shape(bm.labels))), "?")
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
    fields = [(bm.param, unit(bm.param), vals("values", bm.param))]
    if bm.param2:
        fields.append((bm.param2, unit(bm.param2), vals("values2", bm.param2)))
    fields += [
        ("compressions", FRACTION, vals("compressions", None)),
        ("labels", None, lambda: counts(bm.labels, label_names)),
        ("undecided", None, lambda: int(np.sum(np.asarray(bm.labels) < 0))),
        ("status", None, lambda: counts(bm.status, dict(enumerate(CELL_STATUS_NAMES)))),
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
