"""Option groups of a basin map (`basin_map`, `basin_cells`), in the manner of diffrax's `SaveAt`
and `PIDController`: the top panel's kick, the panel contact, the integrator, the lane pool and
the storage. Each group checks its own fields when it is built; a bad value raises a
`ValueError` naming ``Group.field`` and the allowed range, before anything is compiled."""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import equinox as eqx

from .._checks import check_duration, check_int, check_real, check_tolerance
from ._lanes import _TABLEAUX, POOLS
from ._partition import PARTITIONS

BASIN_SOLVERS = tuple(_TABLEAUX)
BASIN_POOLS = ("auto",) + POOLS
DEFAULT_T_MAX = 3.0e5  # default cap of the adaptive horizon (`Integrator.t_max`)
_INT32_MAX = 2**31 - 1


def _scalar(name: str, v, **bounds) -> float:
    """`v` as a float, a finite number in the range `bounds` (`check_real`'s), or an error
    naming `name` and the range."""
    return float(check_real(name, v, scalar=True, **bounds))


def _count(name: str, v) -> int:
    v = check_int(name, v, low=1)
    if v > _INT32_MAX:
        raise ValueError(f"{name} must be an integer in [1, 2**31), got {v!r}")
    return v


def _vector(name: str, v) -> tuple[float, float, float]:
    arr = check_real(name, v)
    if arr.shape != (3,):
        raise ValueError(f"{name} must be 3 finite numbers (E1, E2, E3 components), got {v!r}")
    return tuple(float(x) for x in arr)


def _choice(name: str, v, allowed: tuple) -> str:
    if v not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {v!r}")
    return v


class Kick(eqx.Module):
    """A kick of the top panel: its initial velocity and angular velocity, added to the rest
    state of every cell (as a `kresling_jax.scenes` kick of panel ``N``).

    **Fields:**

    - `velocity`: ``(3,)`` initial velocity, space frame, in stress-free heights ``h0`` per time
      unit (default zero).
    - `omega`: ``(3,)`` initial angular velocity, space frame, in **radians** per time unit
      (default zero). A map over ``"omega2"`` replaces its E2 component cell by cell.

    Nonzero E1 or E2 components (off-axis) need the full model.
    """

    velocity: tuple[float, float, float]
    omega: tuple[float, float, float]

    def __init__(self, velocity: Sequence[float] = (0.0, 0.0, 0.0),
                 omega: Sequence[float] = (0.0, 0.0, 0.0)):
        self.velocity = _vector("Kick.velocity", velocity)
        self.omega = _vector("Kick.omega", omega)

    @property
    def off_axis(self) -> bool:
        """Whether the kick has an E1 or E2 component (it then needs the full model)."""
        return any(self.velocity[:2]) or any(self.omega[:2])


class Contact(eqx.Module):
    """Panel contact (`kresling_jax.energy.contact_energy`; docs/model.md, "Panel contact"), as
    in `kresling_jax.chain`.

    **Fields:**

    - `stiffness`: contact stiffness ``k_c >= 0`` in units of ``k_a`` (default 100, the paper
      presets; 0 turns the contact off: the bare truss model).
    - `thickness`: panel thickness ``t0`` in ``(0, 1)`` stress-free heights ``h0`` (default
      0.02, the paper presets).

    With contact the criterion's barrier includes the contact energy at the saddle height.
    """

    stiffness: float
    thickness: float

    def __init__(self, stiffness: float = 100.0, thickness: float = 0.02):
        self.stiffness = _scalar("Contact.stiffness", stiffness, low=0.0)
        self.thickness = _scalar("Contact.thickness", thickness, low=0.0, low_open=True,
                                 high=1.0, high_open=True)


class Integrator(eqx.Module):
    """The batched integrator of the cells: solver, tolerances, horizons and step budget
    (docs/model.md, "Basin maps: adaptive horizon"). Every field but `solver` is a traced
    argument of the compiled pool: a new value reuses the program.

    **Fields:**

    - `solver`: ``"tsit5"`` (default), ``"dopri5"``, ``"bosh3"`` or ``"dopri8"`` (explicit
      Runge-Kutta tableaux of diffrax, `BASIN_SOLVERS`).
    - `rtol`, `atol`: relative and absolute tolerances of the error norm, in ``(0, 1)``
      (defaults ``1e-6``, ``1e-8``; the controller of `diffrax.PIDController`).
    - `t1`: first horizon in time units ``sqrt(m/k_a)``, finite ``> 0`` (default 1000).
    - `t_max`: cap of the **adaptive horizon**, finite ``>= t1``; None (default) is
      ``max(DEFAULT_T_MAX, t1)`` = 3e5. A cell still undecided at `t1` carries on in its lane
      up to `t_max`; cells decided by `t1` are bit-identical to a run with ``t_max = t1``, which
      turns the adaptive horizon off.
    - `max_steps`: attempted steps per cell, an integer in ``[1, 2**31)``; None (default) is
      ``max(100 000, 10 t_max)`` (the explicit solvers' steps are capped near 0.2 by the damped
      system's fastest mode).
    """

    solver: str = eqx.field(static=True)
    rtol: float
    atol: float
    t1: float
    t_max: float | None
    max_steps: int | None = eqx.field(static=True)

    def __init__(self, solver: str = "tsit5", rtol: float = 1e-6, atol: float = 1e-8,
                 t1: float = 1000.0, t_max: float | None = None, max_steps: int | None = None):
        if solver not in _TABLEAUX:
            raise ValueError(f"Integrator.solver must be one of {BASIN_SOLVERS} (explicit "
                             f"solvers of the batched integrator), got {solver!r}")
        self.solver = solver
        self.rtol = float(check_tolerance("Integrator.rtol", rtol))
        self.atol = float(check_tolerance("Integrator.atol", atol))
        self.t1 = float(check_duration("Integrator.t1", t1))
        self.t_max = None if t_max is None else _scalar(
            "Integrator.t_max", t_max, low=self.t1, why="at least t1")
        self.max_steps = None if max_steps is None else _count("Integrator.max_steps", max_steps)

    @property
    def horizon(self) -> float:
        """The cap of the adaptive horizon: `t_max`, or its default."""
        return max(DEFAULT_T_MAX, self.t1) if self.t_max is None else self.t_max

    @property
    def step_budget(self) -> int:
        """The step budget per cell: `max_steps`, or its default."""
        if self.max_steps is not None:
            return self.max_steps
        return min(max(100_000, int(math.ceil(10 * self.horizon))), _INT32_MAX)


class Pool(eqx.Module):
    """How the cells are processed: chunks, the lane pool, and the devices
    (docs/model.md, "Basin maps: the lane pool" and "Basin maps: chunks, devices, processes").

    **Fields:**

    - `chunk_size`: cells per chunk, a positive integer (default 65536; one compiled program;
      memory ``~ chunk_size × N × S``). Chunks hold `chunk_size` cells whatever the devices, so
      a map started on one machine resumes on another.
    - `lanes`: pool width per device, a positive integer or None (default: 512 for the axial
      model, 64 for the full one, measured in ``benchmarks/basin_throughput.py``; capped at the
      chunk's share).
    - `refill_every`: steps between refills of finished lanes, a positive integer (default 8).
    - `strategy`: ``"auto"`` (default), ``"halving"`` or ``"single"`` (`BASIN_POOLS`): the pool
      halves its width for the slow tail of a chunk (one compiled loop per width), or keeps one
      width (one loop). ``"auto"`` takes ``"single"`` below 524,288 cells per device and
      ``"halving"`` from there (the break-even measured in ``benchmarks/basin_pools.py``). The
      strategies give bit-identical results, so a map resumes under any of them.
    - `partition`: ``"shard_map"`` (default: every device runs its own pool on its share),
      ``"auto"`` (XLA's automatic partitioner) or ``"none"`` (first device only; one process)
      (`PARTITIONS`).
    - `devices`: the devices to split every chunk over (default `jax.devices()`, which after
      `jax.distributed.initialize` lists every process's devices; docs/launch.md).
    """

    chunk_size: int = eqx.field(static=True)
    lanes: int | None = eqx.field(static=True)
    refill_every: int = eqx.field(static=True)
    strategy: str = eqx.field(static=True)
    partition: str = eqx.field(static=True)
    devices: tuple | None = eqx.field(static=True)

    def __init__(self, chunk_size: int = 65536, lanes: int | None = None, refill_every: int = 8,
                 strategy: str = "auto", partition: str = "shard_map",
                 devices: Sequence | None = None):
        self.chunk_size = _count("Pool.chunk_size", chunk_size)
        if lanes is not None and (isinstance(lanes, bool) or not isinstance(lanes, int)
                                  or lanes < 1):
            raise ValueError(f"Pool.lanes must be None or a positive integer, got {lanes!r}")
        self.lanes = lanes
        self.refill_every = _count("Pool.refill_every", refill_every)
        self.strategy = _choice("Pool.strategy", strategy, BASIN_POOLS)
        self.partition = _choice("Pool.partition", partition, PARTITIONS)
        self.devices = None if devices is None else tuple(devices)


class Storage(eqx.Module):
    """Where a map's chunks go, and how its progress is reported.

    **Fields:**

    - `out_dir`: a directory, or None (default: nothing is written). Every finished chunk is
      written there atomically and a rerun with the same arguments resumes from them (a
      finished map is never recomputed); `basin_map` saves the finished map there as
      ``basin.npz``. With several processes only process 0 reads and writes it.
    - `progress`: False (default), True (a progress line on stderr, process 0 only), or a
      callback ``progress(cells_done, cells_total)`` (called on every process).
    """

    out_dir: Path | None = eqx.field(static=True)
    progress: bool | Callable[[int, int], None] = eqx.field(static=True)

    def __init__(self, out_dir: str | os.PathLike | None = None,
                 progress: bool | Callable[[int, int], None] = False):
        if out_dir is not None and not isinstance(out_dir, (str, os.PathLike)):
            raise ValueError(f"Storage.out_dir must be None or a path, got {out_dir!r}")
        if not (isinstance(progress, bool) or callable(progress)):
            raise ValueError(f"Storage.progress must be a bool or a callable "
                             f"progress(cells_done, cells_total), got {progress!r}")
        self.out_dir = None if out_dir is None else Path(out_dir)
        self.progress = progress


# The flat keywords of the previous release: the group keyword and field each one moved to.
_FLAT = {
    "kick_velocity": ("kick", "velocity"), "kick_omega": ("kick", "omega"),
    "contact_stiffness": ("contact", "stiffness"), "thickness": ("contact", "thickness"),
    **{k: ("integrator", k) for k in ("solver", "rtol", "atol", "t1", "t_max", "max_steps")},
    **{k: ("pool", k) for k in ("chunk_size", "lanes", "refill_every", "partition", "devices")},
    "out_dir": ("storage", "out_dir"), "progress": ("storage", "progress"),
}
_GROUPS = {"kick": Kick, "contact": Contact, "integrator": Integrator, "pool": Pool,
           "storage": Storage}


def _with_flat(caller: str, groups: dict, flat: dict) -> dict:
    """The option groups `groups` (keyword -> group or None) with the deprecated flat keywords
    `flat` of `caller` applied to them, each with a `DeprecationWarning` naming its new group
    and field. A flat ``pool`` string is ``Pool.strategy``. Flat contact keywords on no
    `Contact` start from ``Contact(stiffness=0)``: the old default was contact off."""
    if isinstance(groups.get("pool"), str):
        flat = dict(flat, strategy=groups["pool"])
        groups = dict(groups, pool=None)
    moved: dict[str, dict] = {}
    for name, value in flat.items():
        if name == "strategy":
            group, field = "pool", "strategy"
            old = f"pool={value!r}"
        elif name in _FLAT:
            group, field = _FLAT[name]
            old = f"{name}=..."
        else:
            raise TypeError(f"{caller}() got an unexpected keyword argument {name!r}")
        cls = _GROUPS[group].__name__
        warnings.warn(f"{caller}({old}) is deprecated and will be removed in the next release: "
                      f"use {group}={cls}({field}=...)", DeprecationWarning, stacklevel=3)
        moved.setdefault(group, {})[field] = value
    out = dict(groups)
    for group, fields in moved.items():
        current = out.get(group)
        if current is None:
            current = Contact(stiffness=0.0) if group == "contact" else _GROUPS[group]()
        kept = {f: getattr(current, f) for f in _init_fields(_GROUPS[group])}
        out[group] = _GROUPS[group](**{**kept, **fields})
    return out


def _init_fields(cls) -> tuple[str, ...]:
    return tuple(f.name for f in cls.__dataclass_fields__.values())
