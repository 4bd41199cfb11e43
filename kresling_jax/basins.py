"""Basin-of-attraction maps (docs/model.md, "The paper's scenes", scene 5): where does a released module settle?

A map is a grid of **designs** (one or two parameters: ``delta0``, ``R0``, ``r_k``, the damping
scale, or the top panel's initial angular velocity ``omega2``) × **initial compressions**. Every
cell is one module (or a chain of ``N`` identical modules) released from rest at height
``p3_0 = compression`` (every module), at its minimum-energy twist, with the chain's default
damping (docs/model.md, "Defaults"), optionally with panel contact (``contact_stiffness``,
``thickness``: as `kresling_jax.chain`; the paper presets use ``k_c = 100``, ``t0 = 0.02``) and a
kick of the top panel (``kick_velocity``, ``kick_omega``, space frame, as a
`kresling_jax.scenes` kick; ``omega2`` sweeps its E2 component). A chain map with contact and
``damping_scale = 1`` is the physics of the paper presets (same initial state, same forces:
tested against `kresling_jax.dynamics` and `kresling_jax.scenes.initial_state`).

**Classification (rigorous energy criterion).** Let ``h_s`` be the saddle height of the design's
minimum-energy path ``E(p3)`` and ``E_s = E(h_s)`` its energy (from
`kresling_jax.statics.stable_states`; for a monostable design the flat state ``p3 = 0`` plays the
saddle, it separates the stress-free state from its mirror image). Any axisymmetric state at
height ``h_s`` has strain energy ``U ≥ E_s`` (``E`` is the minimum of ``U`` over the twist), and
the total energy of the damped motion never rises, so once a cell's total energy is below
``E_s`` no module can cross ``h_s`` any more (``E`` is even in ``p3``, so ``|p3|`` is used, and
the mirror side counts as the same well; `inverted` flags it). For a chain with ``S`` modules
on the other side of the saddle, crossing needs ``E_s + (S - 1) E_o`` at least (every other
module on that side holds at least the other state's energy ``E_o``), which is the threshold
used. A cell is **decided** at the first accepted step below the threshold and its run stops
there; its label is the number of modules on the stress-free side of ``h_s`` (one module:
``1`` = deployed, the well of the stress-free state ``p3 = 1``; ``0`` = the other stable state).
Cells not decided by the horizon, or whose solve failed, are labelled ``-1`` and get a
per-cell `status` code (`CELL_STATUS`): never a guess. With panel contact the barrier includes
the contact energy at the saddle height (a monostable design's flat state: ``½ k_c n t0²``).

**Adaptive horizon.** Each lane's horizon is `t1` first; a cell still undecided there carries on
in its lane up to `t_max` (default 3e5), while decided cells have already left the pool, so only
the slow cells pay. The steps up to `t1` are the same, so cells decided by `t1` are bit-identical
to a map with ``t_max = t1``. **Why cells are slow:** near ``δ0 = 67.5°`` (``n = 8``,
``R0 = 0.917``) the second stable state merges with the stress-free one (the zero-stiffness
point). There the minimum-energy path is an almost-mechanism: the truss lengths are stationary
along it to first order, so the strain energy grows only as the fourth power of the distance
``s`` along the path, and the Rayleigh damping, which acts on truss length rates
``L̇ = (dL/ds) ṡ ∝ s ṡ``, vanishes to the same order. A released cell first loses its energy
fast, then keeps swinging along the path over both wells and the saddle between them (at
``t = 1000`` and ``δ0 = 67°``: ``p3`` between 0.92 and 1.04 around wells at 0.986 and 1, rates
``ṗ3 ≈ 2e-3``): a quartic oscillator with damping ``∝ s² ṡ²`` whose energy decays only
algebraically, ``dE/dt ∝ -E^{3/2}``, ``E ∝ t^-2`` (measured: exponent 2.2), while the barrier
vanishes as ``E_s ∝ d⁴`` with ``d = 67.5° - δ0`` (4.5e-10 at 67°, 3.7e-8 at 66°). The decision
time is then ``∝ d^-2``: measured ``t ≈ 1.9e4 / d²`` (``d`` in degrees: 1.7e3 at 64°, 8.7e3 at
66°, 7.7e4 at 67°; the same for every compression of a design, so it is the design, not cells
starting near the saddle). The default cap decides every cell with ``d ≳ 0.26°`` (the region-IV
side, ``δ0 > 67.5°``, is the mirror image); closer to 67.5° a rigorous label needs
``t ≈ 1.9e4 / d²``, which `t_max` may be raised to. Exactly at the merge the design is
monostable and every cell is decided at once.

The criterion bounds ``U`` on axisymmetric states; with the full 6-DOF model a path through
off-axis states could in principle pass lower, so there it is the axisymmetric barrier.

**Integration.** A purpose-built batched explicit Runge-Kutta integrator (the Butcher tableaux of
diffrax's Tsit5, Dopri5, Bosh3, Dopri8; the same error norm and I-controller as
`diffrax.PIDController`) advances a fixed pool of ``W`` lanes inside one `lax.while_loop`.
Every lane holds one cell; a lane whose cell is decided (or fails, or reaches ``t_max``) writes
its result and is refilled from the chunk's queue every few steps, so decided cells stop costing
work and the loop runs until the queue is empty. Cells decided at ``t = 0`` never enter the
pool. Both right-hand sides take their forces from `jax.grad` of a lane-wise potential energy and
Rayleigh function (the axial one with all ``n`` trusses of a family alike and ``cos φ``, ``sin φ``
carried as states; tested against the dynamics of `kresling_jax.dynamics`).

**Scale.** Cells are processed in chunks (one compiled program per chunk shape); with `out_dir`
every finished chunk is written atomically and a rerun resumes from the chunks on disk (a
finished map is never recomputed). Each chunk is split over all `jax.devices()`: with
``partition="shard_map"`` (default) every device runs its own pool on its share (no
communication inside the solve); ``"auto"`` instead hands one global pool to XLA's automatic
partitioner (reported far slower for adaptive while-loops, https://github.com/patrick-kidger/diffrax/issues/407; measured in
``benchmarks/basin_throughput.py``). Several hosts: call `jax.distributed.initialize()` on
every host first; `jax.devices()` then lists every host's devices and the same call shards over
all of them (every host runs the same program and writes the same chunk files, so give each host
its own `out_dir` or a shared file system).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import sys
import time
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _io
from ._types import Array, Bool, Float, Int
from .dynamics import axial_to_full
from .geometry import KreslingModule, module, rest_lengths
from .rotations import quat_matrix_rows, quat_to_matrix
from .statics import min_energy_twist, stable_states, well_criterion

BASIN_PARAMS = ("delta0", "R0", "r_k", "damping", "omega2")
BASIN_MODELS = ("auto", "axial", "full")
PARTITIONS = ("shard_map", "auto", "none")
# Explicit solvers of the batched integrator: diffrax tableau and the controller's exponent.
_TABLEAUX = {
    "tsit5": (diffrax.Tsit5, 5),
    "dopri5": (diffrax.Dopri5, 5),
    "bosh3": (diffrax.Bosh3, 3),
    "dopri8": (diffrax.Dopri8, 8),
}
BASIN_SOLVERS = tuple(_TABLEAUX)

# Per-cell status codes (`BasinMap.status`).
DECIDED, UNDECIDED, MAX_STEPS, NONFINITE, STATICS_FAILED = 0, 1, 2, 3, 4
CELL_STATUS = ("decided", "undecided_by_t_max", "max_steps", "nonfinite", "statics_failed")
DEFAULT_T_MAX = 3.0e5  # default cap of the adaptive horizon (see `basin_map`)

_SAFETY, _FACTOR_MIN, _FACTOR_MAX = 0.9, 0.2, 10.0


# --------------------------------------------------------------------------------------------
# Result
# --------------------------------------------------------------------------------------------


class BasinMap(eqx.Module):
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
    - `status` ``(K, K2, M)`` int8: `CELL_STATUS` code of every cell.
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
      excluded); `compile_time_s`: compilation time; `cells_computed`: cells solved by this
      call (the rest came from disk).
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
        from ._pretty import repr_basin_map

        return repr_basin_map(self)

    @property
    def num_cells(self) -> int:
        return int(np.prod(np.shape(self.labels)))

    @property
    def num_undecided(self) -> int:
        """Cells without a label (status other than decided: undecided by `t_max` or failed)."""
        return int(np.sum(~self.decided))

    @property
    def decided_after_t1(self) -> Bool[Array, "K K2 M"]:
        """Cells the adaptive horizon decided: still undecided at `t1`, decided by `t_max`."""
        return self.decided & (np.asarray(self.t_final) > self.t1)

    @property
    def decided(self) -> Bool[Array, "K K2 M"]:
        return np.asarray(self.status) == DECIDED

    @property
    def cells_per_second(self) -> float:
        """Decided cells per second of solve time (compilation excluded; cells from disk and
        cells decided at ``t = 0`` included; ``nan`` when nothing was computed)."""
        if self.cells_computed == 0 or self.wall_time_s <= 0:
            return float("nan")
        frac = float(np.mean(self.decided))
        return self.cells_computed * frac / self.wall_time_s

    def labels_2d(self) -> Int[Array, "K M"]:
        """Labels of a one-parameter map as ``(K, M)``."""
        if self.param2 is not None:
            raise ValueError("labels_2d needs a one-parameter map (param2 is set)")
        return np.asarray(self.labels)[:, 0, :]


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
        status_codes={str(k): v for k, v in enumerate(CELL_STATUS)},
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


# --------------------------------------------------------------------------------------------
# Per-lane physics (lanes-last; forces by autodiff of lane-wise energies)
# --------------------------------------------------------------------------------------------


class _Cells(eqx.Module):
    """Per-cell inputs of the integrator, every leaf with a leading cell axis ``(C, ...)``."""

    R0: Array
    delta0: Array
    r_k: Array
    r_c: Array
    damping: Array
    a0: Array
    b0: Array
    zeta: Array
    h_s: Array  # saddle height
    e_s: Array  # barrier energy
    e_o: Array  # other-state energy (lower bound on the other side of the saddle)
    ext_above: Array  # bool: the stress-free well is on the side |p3| > h_s
    y0: Array  # (C, N, S)
    ok: Array  # bool: statics succeeded


# Inside the integrator, lane batches are **lanes-last**: states ``(S, N, W)`` and parameters
# ``(W,)``, so that every elementwise operation and every reduction over a cell's entries runs
# contiguously over the lanes (about twice as fast on CPU as ``(W, N, S)``).
#
# Both right-hand sides take their generalised forces from `jax.grad` of a lane-wise potential
# energy and Rayleigh function (pure functions returning ``(W,)``): lanes are independent, so
# the gradient of the sum over lanes is every lane's own gradient. No force is written by hand.


def _pad_first(x):
    """``x (N, ...)`` with a zero row in front (the fixed base panel)."""
    return jnp.concatenate([jnp.zeros_like(x[:1]), x], 0)


@jax.custom_jvp
def _lane_sqrt(x):
    """``√max(x, 0)`` whose derivative ``1/(2√x)`` is 0 (not inf) at ``x = 0``: one guarded
    reciprocal of the primal, shared by every derivative of a stage. (Through `jnp.sqrt`'s own
    rule XLA rewrites ``0.5 / √x`` as ``rsqrt``, and the sharded map then no longer reproduced
    the unsharded one to 1e-9.)"""
    return jnp.sqrt(jnp.maximum(x, 0.0))


@_lane_sqrt.defjvp
def _lane_sqrt_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    L = _lane_sqrt(x)
    return L, dx * (0.5 / jnp.where(L > 0, L, 1.0))


def _axial_lengths(n, p, h, c, s):
    """Truss lengths ``(L_a, L_b)`` of modules at relative height ``h`` and relative twist with
    cosine ``c``, sine ``s`` (`kresling_jax.energy.axial_lengths`, right-handed, without the
    transcendental functions): ``L² = h² + 2R0²(1 - cos φ)`` with ``φ`` and ``φ + 2π/n``."""
    R2 = p.R0**2
    c_n, s_n = math.cos(2 * math.pi / n), math.sin(2 * math.pi / n)
    cb = c * c_n - s * s_n  # cos(φ + 2π/n)
    return (_lane_sqrt(h * h + 2.0 * R2 * (1.0 - c)),
            _lane_sqrt(h * h + 2.0 * R2 * (1.0 - cb)))


def _axial_potential(n, p, h, c, s, contact=None):
    """Strain energy ``(W,)`` of uniform modules ``(N, W)``: ``½ n Σ (L_a - a0)² + r_k (L_b - b0)²``
    (`kresling_jax.energy.module_energy`), plus the panel contact ``½ k_c n Σ max(t0 - h, 0)²``
    (`kresling_jax.energy.axial_potential_energy`) when ``contact = (k_c, t0)`` is given."""
    La, Lb = _axial_lengths(n, p, h, c, s)
    U = 0.5 * n * jnp.sum((La - p.a0) ** 2 + p.r_k * (Lb - p.b0) ** 2, axis=0)
    if contact is not None:
        kc, t0 = contact
        U = U + 0.5 * kc * n * jnp.sum(jnp.maximum(t0 - h, 0.0) ** 2, axis=0)
    return U


def _axial_coords(y, z, dg):
    """Module heights, cosines and sines of an augmented axial batch ``y (6, N, W)`` =
    ``[z, γ, cos φ, sin φ, ż, γ̇]`` at panel heights ``z`` and small panel twists ``dg`` added
    to its own (first order in ``dg``: exact for first derivatives at ``dg = 0``)."""
    h = jnp.diff(_pad_first(z), axis=0)
    dphi = jnp.diff(_pad_first(dg), axis=0)
    c, s = y[2], y[3]
    return h, c - s * dphi, s + c * dphi


def _axial_rhs(n, p, y, with_energy=False, contact=None):
    """``dy/dt`` of the augmented axial model ``y (6, N, W)`` of uniform chains (mass 1,
    ``I_zz = R0²/2``): force and torque on every panel are ``-∂(U + D)/∂(z, γ)`` by autodiff of
    `_axial_potential` and the Rayleigh function ``D = ζ n Σ (L̇_a² + r_c L̇_b²)``. Carrying
    ``cos φ``, ``sin φ`` as states (``d cos φ/dt = -sin φ φ̇``) keeps transcendental functions
    out of the stages: they dominate the cost of a float64 evaluation on CPU.

    With `with_energy`, returns ``(dy/dt, E, h)`` with `_axial_energy` of ``y`` from the same
    evaluation (the integrator's last stage is its new state). `contact`: ``(k_c, t0)`` of the
    panel contact, or None (off)."""
    z0, dg0 = y[0], jnp.zeros_like(y[1])

    def lengths(z, dg):
        return _axial_lengths(n, p, *_axial_coords(y, z, dg))

    def potential(z, dg):
        return jnp.sum(_axial_potential(n, p, *_axial_coords(y, z, dg), contact))

    def dissipation(zd, gd):
        _, (rate_a, rate_b) = jax.jvp(lengths, (z0, dg0), (zd, gd))
        return jnp.sum(p.zeta * n * (rate_a**2 + p.r_c * rate_b**2))

    uz, ug = jax.grad(potential, argnums=(0, 1))(z0, dg0)
    dz, dg = jax.grad(dissipation, argnums=(0, 1))(y[4], y[5])
    phid = jnp.diff(_pad_first(y[5]), axis=0)
    izz = 0.5 * p.R0**2
    dy = jnp.stack([y[4], y[5], -y[3] * phid, y[2] * phid, -(uz + dz), -(ug + dg) / izz], 0)
    return (dy, *_axial_energy(n, p, y, contact)) if with_energy else dy


def _axial_energy(n, p, y, contact=None):
    """Total energy ``(W,)`` of an augmented axial lane batch, and module heights ``(N, W)``."""
    h = jnp.diff(_pad_first(y[0]), axis=0)
    U = _axial_potential(n, p, h, y[2], y[3], contact)
    K = 0.5 * jnp.sum(y[4] ** 2 + 0.5 * p.R0**2 * y[5] ** 2, axis=0)
    return U + K, h


def _axial_augment(y):
    """Lanes-last axial states ``(4, N, W)`` to the augmented ``(6, N, W)`` (exact sines)."""
    phi = jnp.diff(_pad_first(y[1]), axis=0)
    return jnp.stack([y[0], y[1], jnp.cos(phi), jnp.sin(phi), y[2], y[3]], 0)


def _axial_reduce(y):
    return jnp.stack([y[0], y[1], y[4], y[5]], 0)


def _cross(a, b):
    return jnp.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                      a[0] * b[1] - a[1] * b[0]])


def _rotate(R, v, transpose=False):
    """``R v`` (or ``Rᵀ v``) of rotations ``R (3, 3, N, W)`` and vectors ``v (3, N, W)``, written
    out elementwise: an ``einsum`` here lowers to a batched 3×3 ``dot`` with lanes-first copies
    around it, which made the right-hand side twice as slow on CPU."""
    M = (lambda a, b: R[b, a]) if transpose else (lambda a, b: R[a, b])
    return jnp.stack([M(a, 0) * v[0] + M(a, 1) * v[1] + M(a, 2) * v[2] for a in range(3)])


def _full_frame(n, p, y):
    """Panel rotations ``(3, 3, N, W)``, node offsets ``r = R b (3, n, N, W)`` and base nodes
    ``(3, n, 1, W)`` of a full lane batch ``y (13, N, W)`` (docs/model.md's truss model)."""
    q = y[3:7] / jnp.sqrt(jnp.sum(y[3:7] ** 2, axis=0))
    R = jnp.stack([jnp.stack(row) for row in quat_matrix_rows(*q)])  # (3, 3, N, W)
    theta = 2.0 * np.pi * np.arange(n) / n
    bx = jnp.asarray(np.cos(theta), y.dtype)[:, None, None] * p.R0  # (n, 1, W)
    by = jnp.asarray(np.sin(theta), y.dtype)[:, None, None] * p.R0
    r = R[:, 0, None] * bx + R[:, 1, None] * by  # node offsets (3, n, N, W)
    base = jnp.stack([bx + 0 * r[0, :, :1], by + 0 * r[0, :, :1], 0 * r[0, :, :1]])
    return R, r, base


def _full_truss_vectors(base, X_up):
    """Lower-to-upper vectors ``(3, n, N, W)`` of the vertical and the diagonal trusses
    (right-handed: diagonal ``i`` joins lower node ``i`` to upper node ``i + 1``) from the
    upper nodes ``X_up (3, n, N, W)`` of every module (panel ``j``'s nodes)."""
    X_low = jnp.concatenate([base, X_up[:, :, :-1]], 2)
    return X_up - X_low, jnp.roll(X_up, -1, axis=1) - X_low


def _full_lengths(base, X_up):
    da, db = _full_truss_vectors(base, X_up)
    return _lane_sqrt(jnp.sum(da * da, axis=0)), _lane_sqrt(jnp.sum(db * db, axis=0))


def _full_strain(p, La, Lb):
    """Strain energy ``(W,)`` of uniform trusses of lengths ``La, Lb (n, N, W)``."""
    return 0.5 * jnp.sum((La - p.a0) ** 2 + p.r_k * (Lb - p.b0) ** 2, axis=(0, 1))


def _full_contact(contact, y, R, r, base, dx=None, dth=None):
    """Panel-contact energy ``(W,)`` ``¼ k_c Σ [max(t0 - d_up, 0)² + max(t0 - d_low, 0)²]``
    (`kresling_jax.energy.contact_energy`) of a full lane batch with rotations ``R``, node
    offsets ``r`` and base nodes ``base`` (`_full_frame`): ``d_up`` are the distances of a
    module's upper nodes above its lower panel's plane, ``d_low`` those of its lower nodes below
    its upper panel's plane. ``dx``, ``dth`` ``(3, N, W)``: small displacements and rotations
    of the free panels (the gradients at 0 are minus the contact force and space-frame
    torque)."""
    kc, t0 = contact
    pos, e3 = y[0:3], R[:, 2]
    if dx is not None:
        pos, r, e3 = pos + dx, r + _cross(dth[:, None], r), e3 + _cross(dth, e3)
    X_up = pos[:, None] + r  # (3, n, N, W)
    z1 = jnp.zeros_like(pos[:, :1])
    ez = jnp.concatenate([z1[:2], z1[:1] + 1.0])
    pos_low = jnp.concatenate([z1, pos[:, :-1]], 1)
    e3_low = jnp.concatenate([ez, e3[:, :-1]], 1)
    X_low = jnp.concatenate([base, X_up[:, :, :-1]], 2)
    d_up = jnp.sum(e3_low[:, None] * (X_up - pos_low[:, None]), axis=0)
    d_low = -jnp.sum(e3[:, None] * (X_low - pos[:, None]), axis=0)
    pen = jnp.maximum(t0 - d_up, 0.0) ** 2 + jnp.maximum(t0 - d_low, 0.0) ** 2
    return 0.25 * kc * jnp.sum(pen, axis=(0, 1))


def _full_rayleigh(p, rate_a, rate_b):
    """Rayleigh function ``(W,)`` ``D = ζ Σ (L̇_a² + r_c L̇_b²)`` of truss length rates
    ``(n, N, W)`` (`kresling_jax.energy.dissipation`)."""
    return jnp.sum(p.zeta * (rate_a**2 + p.r_c * rate_b**2), axis=(0, 1))


def _full_rhs(n, p, y, with_energy=False, contact=None):
    """``dy/dt`` of the full 6-DOF model for a lane batch ``y (13, N, W)``
    (`kresling_jax.dynamics` layout ``[p, q, v, ω_B]`` per panel, mass 1): force and
    space-frame torque on every panel are ``-∂(U + D)/∂(position, small rotation)`` by
    autodiff of the strain energy `_full_strain` and the Rayleigh function `_full_rayleigh`
    (`kresling_jax.energy.dissipation`); Newton-Euler per panel.

    The node positions ``X`` and velocities ``V = v + ω × r`` are built once; the generalised
    force on the nodes is ``G = ∂U/∂X + ∂D/∂V = Jᵀ (∂U/∂L + ∂D/∂L̇)`` with ``J = ∂L/∂X``
    (``L̇ = J V``): one transposed linearisation of the truss lengths for both terms (each
    ``∂/∂L`` by `jax.grad` of the lane-wise energies). Panel force and torque are the chain
    rule through ``X = p + r + dθ × r``: ``Σ_i G_i`` and ``Σ_i r_i × G_i``.

    With `with_energy`, returns ``(dy/dt, E, h)`` with `_full_energy` of ``y`` from the same
    frame and truss lengths (the integrator's last stage is its new state). `contact`:
    ``(k_c, t0)`` of the panel contact `_full_contact` (its force and torque by `jax.grad`
    with respect to small panel displacements and rotations), or None (off)."""
    # Barriers keep XLA from re-fusing a stage's input and the frame into every consumer.
    y = jax.lax.optimization_barrier(y)
    R, r, base = _full_frame(n, p, y)
    wb = y[10:13]
    omega = _rotate(R, wb)  # space-frame angular velocity
    X = y[0:3, None] + r  # node positions (3, n, N, W)
    V = y[7:10, None] + _cross(omega[:, None], r)  # node velocities
    R, r, X, V = jax.lax.optimization_barrier((R, r, X, V))
    (La, Lb), J = jax.linearize(lambda X: _full_lengths(base, X), X)
    rate_a, rate_b = J(V)
    gLa, gLb = jax.grad(lambda a, b: jnp.sum(_full_strain(p, a, b)), argnums=(0, 1))(La, Lb)
    gRa, gRb = jax.grad(lambda a, b: jnp.sum(_full_rayleigh(p, a, b)), argnums=(0, 1))(
        rate_a, rate_b)
    (G,) = jax.linear_transpose(J, X)((gLa + gRa, gLb + gRb))
    force = -jnp.sum(G, axis=1)
    torque = -jnp.sum(_cross(r, G), axis=1)
    U = _full_strain(p, La, Lb)
    if contact is not None:
        z3 = jnp.zeros_like(y[0:3])
        cf, ct = jax.grad(lambda a, b: jnp.sum(_full_contact(contact, y, R, r, base, a, b)),
                          argnums=(0, 1))(z3, z3)
        force, torque = force - cf, torque - ct
        U = U + _full_contact(contact, y, R, r, base)
    i0 = 0.25 * p.R0**2
    inertia = jnp.stack([i0, i0, 2.0 * i0])[:, None]
    tb = _rotate(R, torque, transpose=True)
    dwb = (tb - _cross(wb, inertia * wb)) / inertia
    q = y[3:7]
    dq = 0.5 * jnp.concatenate([-jnp.sum(q[1:] * wb, axis=0)[None],
                                q[0] * wb + _cross(q[1:], wb)])
    dy = jnp.concatenate([y[7:10], dq, force, dwb])
    if not with_energy:
        return dy
    return (dy, *_full_energy_of(p, y, R, U))


def _full_energy_of(p, y, R, U):
    """Total energy ``(W,)`` and module heights ``(N, W)`` (along the lower panel's axis) of a
    full lane batch with rotations ``R`` and strain energy ``U``."""
    i0 = 0.25 * p.R0**2
    wb = y[10:13]
    K = 0.5 * jnp.sum(y[7:10] ** 2, axis=(0, 1)) + 0.5 * i0 * jnp.sum(
        wb[0] ** 2 + wb[1] ** 2 + 2.0 * wb[2] ** 2, axis=0)
    e3 = jnp.concatenate([jnp.zeros_like(R[:, 2, :1]).at[2].set(1.0), R[:, 2, :-1]], 1)
    lower = jnp.concatenate([jnp.zeros_like(y[0:3, :1]), y[0:3, :-1]], 1)
    return U + K, jnp.sum(e3 * (y[0:3] - lower), axis=0)


def _full_energy(n, p, y, contact=None):
    """Total energy ``(W,)`` of a full lane batch and module heights ``(N, W)``."""
    R, r, base = _full_frame(n, p, y)
    U = _full_strain(p, *_full_lengths(base, y[0:3, None] + r))
    if contact is not None:
        U = U + _full_contact(contact, y, R, r, base)
    return _full_energy_of(p, y, R, U)


# --------------------------------------------------------------------------------------------
# Batched lane-pool integrator
# --------------------------------------------------------------------------------------------


class _Config(eqx.Module):
    """Static configuration of one compiled pool program."""

    model: str = eqx.field(static=True)
    solver: str = eqx.field(static=True)
    n: int = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    t1: float = eqx.field(static=True)
    t_max: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    lanes: int = eqx.field(static=True)
    refill_every: int = eqx.field(static=True)
    contact_stiffness: float = eqx.field(static=True, default=0.0)
    thickness: float = eqx.field(static=True, default=0.02)


def _classify(cfg, p, e, h):
    """Decision and label of lanes from energies ``(W,)`` and module heights ``(N, W)``:
    ``decided (W,)``, ``label (W,)`` (modules on the stress-free side), ``inverted (W,)``."""
    del cfg
    a = jnp.abs(h)
    on_ext = jnp.where(p.ext_above, a > p.h_s, a < p.h_s)
    n_other = jnp.sum(~on_ext, axis=0)
    thr = p.e_s + jnp.maximum(n_other - 1, 0) * jnp.maximum(p.e_o, 0.0)
    decided = (e < thr) & p.ok
    return decided, jnp.sum(on_ext, axis=0).astype(jnp.int32), jnp.any(h < 0, axis=0)


def _rms(x, weights):
    """Weighted RMS over a lane batch's entries ``(S, N, W) -> (W,)`` (``weights (S,)``: 1 for
    the entries of the stored state, 0 for the auxiliary ones)."""
    w = jnp.asarray(weights, x.dtype)[:, None, None]
    return jnp.sqrt(jnp.sum(w * x * x, axis=(0, 1)) / (sum(weights) * x.shape[1]))


class _Model(eqx.Module):
    """The integrator's view of a model: right-hand side and energy of a lane batch, the map
    between the stored state and the integrated one, and the error norm's weights."""

    rhs: Callable = eqx.field(static=True)
    energy: Callable = eqx.field(static=True)
    augment: Callable = eqx.field(static=True)
    reduce: Callable = eqx.field(static=True)
    weights: tuple = eqx.field(static=True)


def _functions(cfg) -> _Model:
    contact = (cfg.contact_stiffness, cfg.thickness) if cfg.contact_stiffness > 0 else None
    if cfg.model == "axial":
        return _Model(rhs=functools.partial(_axial_rhs, cfg.n, contact=contact),
                      energy=functools.partial(_axial_energy, cfg.n, contact=contact),
                      augment=_axial_augment, reduce=_axial_reduce, weights=(1, 1, 0, 0, 1, 1))
    ident = lambda y: y  # noqa: E731
    return _Model(rhs=functools.partial(_full_rhs, cfg.n, contact=contact),
                  energy=functools.partial(_full_energy, cfg.n, contact=contact), augment=ident,
                  reduce=ident, weights=(1,) * 13)


def _initial_dt(cfg, md, y0, f0):
    # First guess of Hairer, Nørsett & Wanner's starting step, ``0.01 |y0| / |f0|`` in the
    # error norm (the controller corrects it within a step or two).
    scale = cfg.atol + cfg.rtol * jnp.abs(y0)
    d0, d1 = _rms(y0 / scale, md.weights), _rms(f0 / scale, md.weights)
    h0 = jnp.where((d0 < 1e-5) | (d1 < 1e-5), 1e-6, 0.01 * d0 / jnp.where(d1 > 0, d1, 1.0))
    return jnp.minimum(h0, 0.1)


def _rk_step(tab, rhs, p, y0, f0, dt):
    """One explicit Runge-Kutta step of a lane batch: ``(y1, f1, err, E1, h1)``, with the total
    energy and module heights of ``y1`` from the evaluation of ``f1 = rhs(p, y1)``.

    ``rhs(p, y, with_energy)``; every tableau of `_TABLEAUX` is FSAL with its last stage at
    ``y1`` (last row of ``a`` = ``b_sol``), so that stage gives ``f1``, ``E1`` and ``h1``."""
    if not (tab.fsal and np.array_equal(tab.a_lower[-1], tab.b_sol[:-1]) and tab.b_sol[-1] == 0):
        raise NotImplementedError("the batched integrator needs an FSAL tableau")
    ks = [f0]
    comb = lambda coeffs: y0 + dt * sum(  # noqa: E731
        float(c) * k for c, k in zip(coeffs, ks) if c != 0)
    for a in tab.a_lower[:-1]:
        ks.append(rhs(p, comb(a)))
    y1 = comb(tab.b_sol)
    f1, e1, h1 = rhs(p, y1, with_energy=True)
    ks.append(f1)
    err = dt * sum(float(b) * k for b, k in zip(tab.b_error, ks) if b != 0)
    return y1, f1, err, e1, h1


def _pool_widths(W: int, min_width: int = 8) -> list[int]:
    # Halving down to a few lanes: a step's cost is about linear in the width on CPU, so the
    # slow tail of a chunk (a few long transients) runs on a narrow pool.
    widths = [W]
    while widths[-1] // 2 >= min_width:
        widths.append(widths[-1] // 2)
    return widths


def _pool(cfg: _Config, cells: _Cells):
    """Integrate every cell of ``cells`` (leading axis ``C``) in a pool of ``cfg.lanes`` lanes.

    Once the queue is empty the pool shrinks by 2× whenever half of its lanes are idle (the
    running lanes are compacted), so that the slow tail of a chunk does not pay for idle lanes.

    Returns per-cell ``(label, status, inverted, y_final, t_final, e_final, steps, rejected)``.
    """
    md = _functions(cfg)
    cls, order = _TABLEAUX[cfg.solver]
    tab = cls.tableau
    C = cells.y0.shape[0]
    W = min(cfg.lanes, C)
    dtype = cells.y0.dtype
    t1 = jnp.asarray(cfg.t1, dtype)
    t_max = jnp.asarray(cfg.t_max, dtype)
    params = dataclasses.replace(cells, y0=None)
    y0_all = md.augment(jnp.transpose(cells.y0, (2, 1, 0)))  # (S, N, C)

    # Cells decided at t = 0 (or whose statics failed) never enter the pool.
    e0, h0 = md.energy(params, y0_all)
    dec0, lab0, inv0 = _classify(cfg, params, e0, h0)
    status0 = jnp.where(cells.ok, jnp.where(dec0, DECIDED, UNDECIDED), STATICS_FAILED)
    todo = cells.ok & ~dec0
    n_todo = jnp.sum(todo).astype(jnp.int32)
    order_idx = jnp.argsort(~todo, stable=True).astype(jnp.int32)  # undecided cells first

    out = dict(label=jnp.where(dec0, lab0, -1).astype(jnp.int32),
               status=status0.astype(jnp.int8), inverted=inv0 & dec0,
               y=jnp.transpose(cells.y0, (2, 1, 0)), t=jnp.zeros(C, dtype), e=e0,
               steps=jnp.zeros(C, jnp.int32), rej=jnp.zeros(C, jnp.int32))

    def take(tree, idx):
        return jax.tree_util.tree_map(lambda x: x[..., idx], tree)

    def where_lanes(mask, new, old):
        return jax.tree_util.tree_map(lambda a, b: jnp.where(mask, a, b), new, old)

    def load(carry):
        lane, ptr = carry
        free = ~lane["active"]
        pos = ptr + jnp.cumsum(free, dtype=jnp.int32) - 1
        fill = free & (pos < n_todo)
        cell = order_idx[jnp.clip(pos, 0, C - 1)]
        p = where_lanes(fill, take(params, cell), lane["p"])
        y = jnp.where(fill, y0_all[..., cell], lane["y"])
        f = md.rhs(p, y)
        zi = jnp.zeros_like(lane["steps"])
        new = dict(active=jnp.ones_like(fill), cell=cell, p=p, y=y, f=f,
                   t=jnp.zeros_like(lane["t"]), t_end=jnp.full_like(lane["t"], t1),
                   dt=_initial_dt(cfg, md, y, f), steps=zi,
                   rej=zi, status=zi - 1, label=zi - 1, inv=jnp.zeros_like(fill),
                   e=e0[cell])
        return where_lanes(fill, new, lane), ptr + jnp.sum(free, dtype=jnp.int32)

    def step(_, lane):
        act = lane["active"]
        # Each lane's horizon is `t1` first; a cell still undecided there carries on to
        # `t_max` (same steps up to `t1`: cells decided by then are unchanged).
        t, t_end = lane["t"], lane["t_end"]
        dt = jnp.minimum(lane["dt"], t_end - t)
        y1, f1, err, e1, h1 = _rk_step(tab, md.rhs, lane["p"], lane["y"], lane["f"], dt)
        scale = cfg.atol + cfg.rtol * jnp.maximum(jnp.abs(lane["y"]), jnp.abs(y1))
        en = _rms(err / scale, md.weights)
        finite = jnp.isfinite(en) & jnp.all(jnp.isfinite(y1), axis=(0, 1))
        accept = act & finite & (en <= 1.0)
        safe_en = jnp.where(finite & (en > 0), en, 1.0)
        factor = jnp.where(en > 0, _SAFETY * safe_en ** (-1.0 / order), _FACTOR_MAX)
        factor = jnp.clip(factor, _FACTOR_MIN, _FACTOR_MAX)
        factor = jnp.where(en <= 1.0, factor, jnp.minimum(factor, 1.0))
        factor = jnp.where(finite, factor, _FACTOR_MIN)
        tn = jnp.where(accept, t + dt, t)
        yn = jnp.where(accept, y1, lane["y"])
        fn = jnp.where(accept, f1, lane["f"])
        # Only an accepted step can decide; `e` keeps the energy of the lane's current state.
        decided, label, inv = _classify(cfg, lane["p"], e1, h1)
        steps = lane["steps"] + act
        at_end = tn >= t_end
        status = jnp.where(
            decided & accept, DECIDED,
            jnp.where(~finite, NONFINITE,
                      jnp.where(at_end & (t_end >= t_max), UNDECIDED,
                                jnp.where(steps >= cfg.max_steps, MAX_STEPS, -1))))
        done = act & (status >= 0)
        return dict(
            lane, active=act & ~done, t=tn, y=yn, f=fn,
            t_end=jnp.where(act & at_end & ~done, t_max, t_end),
            dt=jnp.where(act, dt * factor, lane["dt"]), steps=steps,
            rej=lane["rej"] + (act & ~accept),
            status=jnp.where(done, status, lane["status"]),
            label=jnp.where(done, jnp.where(status == DECIDED, label, -1), lane["label"]),
            inv=jnp.where(done, inv & (status == DECIDED), lane["inv"]),
            e=jnp.where(accept, e1, lane["e"]),
        )

    def flush(lane, out):
        # Lanes that finished since the last flush write their cell's result.
        fin = (~lane["active"]) & (lane["cell"] >= 0) & (lane["status"] >= 0)
        idx = jnp.where(fin, lane["cell"], C)
        upd = dict(label=lane["label"], status=lane["status"], inverted=lane["inv"],
                   y=md.reduce(lane["y"]), t=lane["t"], e=lane["e"], steps=lane["steps"],
                   rej=lane["rej"])
        out = {k: out[k].at[..., idx].set(upd[k].astype(out[k].dtype), mode="drop")
               for k in out}
        return dict(lane, cell=jnp.where(fin, -1, lane["cell"])), out

    def body(carry):
        lane, ptr, out = carry
        lane, ptr = jax.lax.cond(ptr < n_todo, load, lambda c: c, (lane, ptr))
        lane = jax.lax.fori_loop(0, cfg.refill_every, step, lane)
        # Re-project cos φ, sin φ on the integrated twist (no drift off the unit circle).
        lane = dict(lane, y=md.augment(md.reduce(lane["y"])))
        lane, out = flush(lane, out)
        return lane, ptr, out

    first = jnp.zeros(W, jnp.int32)
    p0, yi = take(params, first), y0_all[..., first]
    zi = jnp.zeros(W, jnp.int32)
    lane = dict(active=jnp.zeros(W, bool), cell=zi - 1, p=p0, y=yi, f=jnp.zeros_like(yi),
                t=jnp.zeros(W, dtype), t_end=jnp.full(W, t1), dt=jnp.ones(W, dtype), steps=zi,
                rej=zi,
                status=zi - 1, label=zi - 1, inv=jnp.zeros(W, bool), e=jnp.zeros(W, dtype))
    ptr = jnp.zeros((), jnp.int32)
    widths = _pool_widths(W)
    for k in range(len(widths)):
        nxt = widths[k + 1] if k + 1 < len(widths) else 0

        def cond(carry, nxt=nxt):
            lane, ptr, _ = carry
            return (ptr < n_todo) | (jnp.sum(lane["active"]) > nxt)

        lane, ptr, out = jax.lax.while_loop(cond, body, (lane, ptr, out))
        if nxt:
            lane = take(lane, jnp.argsort(~lane["active"], stable=True)[:nxt])
    return (out["label"], out["status"], out["inverted"], jnp.transpose(out["y"], (2, 1, 0)),
            out["t"], out["e"], out["steps"], out["rej"])


@functools.lru_cache(maxsize=32)
def _compiled_runner(cfg: _Config, partition: str, devices: tuple):
    """A jitted function ``cells -> outputs`` for a chunk, split over `devices`."""
    if partition == "none" or len(devices) == 1:
        return jax.jit(functools.partial(_pool, cfg))
    mesh = jax.sharding.Mesh(np.asarray(devices), ("cells",))
    spec = jax.sharding.PartitionSpec("cells")
    if partition == "shard_map":
        fn = jax.shard_map(functools.partial(_pool, cfg), mesh=mesh, in_specs=spec,
                           out_specs=spec, check_vma=False)
        return jax.jit(fn)
    sharding = jax.sharding.NamedSharding(mesh, spec)
    return jax.jit(functools.partial(_pool, cfg), in_shardings=sharding,
                   out_shardings=sharding)


# --------------------------------------------------------------------------------------------
# Designs, statics and initial states
# --------------------------------------------------------------------------------------------


_STATICS_BATCH = 64  # designs per compiled statics call (fixed: one compilation)
_INIT_BATCH = 1024  # cells per compiled initial-state call


def _batched(fn, n_rows: int, batch: int, *arrays):
    """Apply a jitted row-wise `fn` to ``arrays`` (leading axis `n_rows`) in fixed-size
    batches (padding repeats the last row), so that every map size shares one compilation."""
    outs = []
    for s0 in range(0, n_rows, batch):
        idx = np.minimum(np.arange(s0, s0 + batch), n_rows - 1)
        res = jax.device_get(fn(*(a[idx] for a in arrays)))
        outs.append(jax.tree_util.tree_map(lambda x: x[: min(batch, n_rows - s0)], res))
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *outs)


@functools.partial(jax.jit, static_argnames=("n",))
def _design_statics(designs, *, n):
    """Criterion inputs of designs ``(D, 6)`` = ``(R0, delta0, r_k, r_c, damping, omega2)``
    rows (the last two do not enter the statics)."""

    def one(d):
        mod = KreslingModule(n=n, R0=d[0], delta0=d[1], r_k=d[2], r_c=d[3])
        st = stable_states(mod)
        wc = well_criterion(mod, st)
        a0, b0 = rest_lengths(n, d[0], d[1])
        return dict(h_s=wc.saddle_height, e_s=wc.barrier, e_o=wc.other_energy,
                    ext_above=wc.extended_above, ok=wc.ok, region=st.region, a0=a0, b0=b0,
                    other_height=st.other_height)

    return jax.vmap(one)(designs)


@functools.partial(jax.jit, static_argnames=("n",))
def _initial_twists(designs, comps, *, n):
    """Minimum-energy twist (radians) and its flag of cells ``(C, 6)`` design rows at
    heights ``(C,)``."""

    def one(d, c):
        return min_energy_twist(KreslingModule(n=n, R0=d[0], delta0=d[1], r_k=d[2], r_c=d[3]), c)

    return jax.vmap(one)(designs, comps)


def _prepare(base: KreslingModule, damping0, grid, params, comps, N: int, dtype, *,
             model: str = "axial", kick_velocity=(0.0, 0.0, 0.0), kick_omega=(0.0, 0.0, 0.0),
             contact=None):
    """Design statics ``(D,)`` (dict of NumPy arrays) and the `_Cells` ``(D*M,)`` of the map
    (cells design-major, compression-minor). `grid` ``(D, P)`` holds the values of `params`.

    The top panel's initial velocity `kick_velocity` and space-frame angular velocity
    `kick_omega` (its E2 component replaced by the cell's ``omega2`` when that is a parameter)
    are added to the rest state; ``model="full"`` gives 13-entry states. `contact`
    ``(k_c, t0)`` raises the barrier by the contact energy at the saddle height (every state
    at that height holds at least ``E_s`` plus it)."""
    cols = dict(R0=0, delta0=1, r_k=2, r_c=3, damping=4, omega2=5)
    D, M = grid.shape[0], comps.shape[0]
    designs = np.empty((D, 6), dtype)
    designs[:] = [float(base.R0), float(base.delta0), float(base.r_k), float(base.r_c),
                  float(damping0), float(kick_omega[1])]
    for k, name in enumerate(params):
        designs[:, cols[name]] = grid[:, k]
    st = _batched(functools.partial(_design_statics, n=base.n), D, _STATICS_BATCH, designs)
    if contact is not None:
        kc, t0 = contact
        st = dict(st, e_s=st["e_s"] + 0.5 * kc * base.n * np.maximum(t0 - st["h_s"], 0.0) ** 2)
    rows = np.repeat(designs, M, axis=0)
    hs = np.tile(comps, D)
    phi, okp = _batched(functools.partial(_initial_twists, n=base.n), D * M, _INIT_BATCH, rows,
                        hs)
    k = np.arange(1, N + 1, dtype=dtype)
    z, g = hs[:, None] * k, phi[:, None] * k
    zd, gd = np.zeros_like(z), np.zeros_like(z)
    zd[:, -1], gd[:, -1] = kick_velocity[2], kick_omega[2]
    y0 = np.stack([z, g, zd, gd], -1).astype(dtype)
    if model == "full":
        y0 = np.array(jax.vmap(axial_to_full)(y0))
        om = np.stack([np.full(D * M, kick_omega[0]), rows[:, 5], np.full(D * M, kick_omega[2])],
                      -1)
        R = np.asarray(quat_to_matrix(jnp.asarray(y0[:, -1, 3:7])))
        y0[:, -1, 7:9] = kick_velocity[:2]
        y0[:, -1, 10:13] = np.einsum("cba,cb->ca", R, om)  # body frame: Rᵀ ω
        y0 = y0.astype(dtype)
    rep = lambda x: np.repeat(np.asarray(x), M)  # noqa: E731
    cells = _Cells(
        R0=rows[:, 0], delta0=rows[:, 1], r_k=rows[:, 2], r_c=rows[:, 3], damping=rows[:, 4],
        a0=rep(st["a0"]), b0=rep(st["b0"]),
        zeta=(rows[:, 4] * rep(st["a0"]) / math.sqrt(base.n)).astype(dtype),
        h_s=rep(st["h_s"]), e_s=rep(st["e_s"]), e_o=rep(st["e_o"]),
        ext_above=rep(st["ext_above"]), y0=y0, ok=rep(st["ok"]) & np.asarray(okp),
    )
    return st, cells


def _check_values(name, values, dtype):
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or arr.shape[0] < 1:
        raise ValueError(f"{name} must be a non-empty 1-D sequence, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr.astype(dtype)


def _check_vector(name, v):
    arr = np.asarray(v, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be 3 finite numbers (E1, E2, E3 components), got {v!r}")
    return tuple(float(x) for x in arr)


def _check_param_values(name, param, arr):
    if param in ("R0", "r_k") and np.any(arr <= 0):
        raise ValueError(f"{name} for {param} must be > 0, got {arr}")
    if param == "damping" and np.any(arr < 0):
        raise ValueError(f"{name} for damping must be >= 0, got {arr}")


def _fingerprint(config: dict) -> str:
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:16]


class _Progress:
    """Plain-text progress line on stderr: cells done, cells per second (of solve time,
    compilation excluded), time left."""

    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled = total, enabled

    def __call__(self, done: int, computed: int, wall: float) -> None:
        if not self.enabled:
            return
        rate = computed / wall if wall > 0 and computed else float("nan")
        left = (self.total - done) / rate if rate == rate and rate > 0 else float("nan")
        k = int(30 * done / self.total)
        sys.stderr.write(f"\rbasin [{'#' * k}{'-' * (30 - k)}] {done}/{self.total} cells  "
                         f"{rate:8.0f} cells/s  {left:6.1f} s left")
        if done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def basin_map(
    param: str,
    values: Sequence[float],
    compressions: Sequence[float],
    *,
    base: KreslingModule | None = None,
    param2: str | None = None,
    values2: Sequence[float] | None = None,
    num_modules: int = 1,
    damping_scale: float = 1.0,
    model: str = "auto",
    solver: str = "tsit5",
    rtol: float = 1e-6,
    atol: float = 1e-8,
    t1: float = 1000.0,
    t_max: float | None = None,
    max_steps: int | None = None,
    contact_stiffness: float = 0.0,
    thickness: float = 0.02,
    kick_velocity: Sequence[float] = (0.0, 0.0, 0.0),
    kick_omega: Sequence[float] = (0.0, 0.0, 0.0),
    chunk_size: int = 65536,
    lanes: int | None = None,
    refill_every: int = 8,
    out_dir: str | Path | None = None,
    partition: str = "shard_map",
    devices: Sequence | None = None,
    progress: bool | Callable[[int, int], None] = False,
    dtype=None,
) -> BasinMap:
    """Compute a basin-of-attraction map (see the module docstring for the criterion).

    **Arguments:**

    - `param`: parameter of the first axis, ``"delta0"`` (**radians**), ``"R0"``, ``"r_k"``,
      ``"damping"`` (scale of the critical damping ``ζ = s a0/√n``) or ``"omega2"`` (initial
      space-frame angular velocity of the top panel about E2, rad per unit time: an off-axis
      kick, full model; it replaces the E2 component of `kick_omega`).
    - `values`: ``(K,)`` its values. `compressions`: ``(M,)`` initial heights, fractions of the
      stress-free height, in ``(0, 3]``.
    - `base`: the design the parameters vary around (default `kresling_jax.module()`: ``n = 8``,
      ``R0 = 0.917``, ``δ0 = 55°``, ``r_k = r_c = 1``; chirality is irrelevant to the labels, the
      map is computed right-handed). `param2`, `values2`: optional second design axis.
    - `num_modules`: modules ``N`` of the chain (all alike, all at the same compression).
    - `damping_scale`: default damping scale (1 = the paper's critical value).
    - `model`: ``"auto"`` (``"axial"`` for axisymmetric cells, ``"full"`` with an off-axis
      kick), ``"axial"`` or ``"full"`` (6-DOF, same initial state; slower).
    - `solver`: ``"tsit5"`` (default), ``"dopri5"``, ``"bosh3"`` or ``"dopri8"``.
    - `rtol`, `atol`: tolerances (defaults ``1e-6``, ``1e-8``).
    - `t1`: first horizon (default 1000). `t_max`: cap of the **adaptive horizon** (default
      ``max(DEFAULT_T_MAX, t1)`` = 3e5): a cell still undecided at `t1` carries on in its lane,
      up to `t_max`, while decided cells have already left the pool (only slow cells pay; cells
      decided by `t1` are bit-identical to a run with ``t_max = t1``). ``t_max = t1`` turns
      it off. Slow cells are those near ``δ0 ≈ 67.5°`` (see the module docstring).
    - `max_steps`: step budget per cell (default ``max(100 000, 10 t_max)``: the explicit
      solvers' steps are capped near 0.2 by the damped system's fastest mode).
    - `contact_stiffness`, `thickness`: panel contact ``k_c >= 0`` (default 0: off, the bare
      truss model of `kresling_jax.chain`; the paper presets use 100) and ``t0 > 0``
      (default 0.02), as `kresling_jax.chain`.
    - `kick_velocity`, `kick_omega`: ``(3,)`` initial velocity and space-frame angular velocity
      (rad per unit time) of the top panel, added to the rest state of every cell (as a
      `kresling_jax.scenes` kick of panel ``N``; default zero). Off-axis components need the
      full model.
    - `chunk_size`: cells per chunk (one compiled program; memory ``~ chunk_size × N × S``).
      `lanes`: pool width per device (default 512 for the axial model, 64 for the full one:
      small enough that a step's stages stay in cache, measured on CPU in
      ``benchmarks/basin_throughput.py``; capped at the chunk's share). `refill_every`: steps
      between refills of finished lanes.
    - `out_dir`: if given, chunks are written there as they finish (atomically) and a rerun
      with the same arguments resumes from them; the finished map is saved as ``basin.npz``.
    - `partition`: ``"shard_map"`` (each device runs its share, default), ``"auto"`` (XLA's
      automatic partitioner) or ``"none"`` (first device only). `devices`: default
      `jax.devices()`.
    - `progress`: print a progress line on stderr (True), or a callback
      ``progress(cells_done, cells_total)``.
    - `dtype`: float dtype (default float64 if ``jax_enable_x64``, else float32).

    **Returns:** a `BasinMap`.
    """
    if param not in BASIN_PARAMS:
        raise ValueError(f"param must be one of {BASIN_PARAMS}, got {param!r}")
    if (param2 is None) != (values2 is None):
        raise ValueError("param2 and values2 must be given together")
    if param2 is not None:
        if param2 not in BASIN_PARAMS:
            raise ValueError(f"param2 must be one of {BASIN_PARAMS}, got {param2!r}")
        if param2 == param:
            raise ValueError(f"param2 must differ from param, both are {param!r}")
    if model not in BASIN_MODELS:
        raise ValueError(f"model must be one of {BASIN_MODELS}, got {model!r}")
    kick_velocity = _check_vector("kick_velocity", kick_velocity)
    kick_omega = _check_vector("kick_omega", kick_omega)
    off_axis = ("omega2" in (param, param2) or any(kick_velocity[:2]) or any(kick_omega[:2]))
    if model == "auto":
        model = "full" if off_axis else "axial"
    elif model == "axial" and off_axis:
        raise ValueError("model 'axial' cannot take an off-axis kick (param 'omega2' or "
                         "nonzero E1/E2 components of kick_velocity/kick_omega); use 'full'")
    if solver not in _TABLEAUX:
        raise ValueError(f"solver must be one of {BASIN_SOLVERS} (explicit solvers of the "
                         f"batched integrator), got {solver!r}")
    for name, v in (("rtol", rtol), ("atol", atol)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < 1:
            raise ValueError(f"{name} must be a number in (0, 1), got {v!r}")
    if isinstance(t1, bool) or not isinstance(t1, (int, float)) or not (
            math.isfinite(t1) and t1 > 0):
        raise ValueError(f"t1 must be a finite number > 0, got {t1!r}")
    if t_max is None:
        t_max = max(DEFAULT_T_MAX, float(t1))
    if isinstance(t_max, bool) or not isinstance(t_max, (int, float)) or not (
            math.isfinite(t_max) and t_max >= t1):
        raise ValueError(f"t_max must be a finite number >= t1 ({t1!r}), got {t_max!r}")
    if max_steps is None:
        max_steps = max(100_000, int(math.ceil(10 * t_max)))
    for name, v, strict in (("contact_stiffness", contact_stiffness, False),
                            ("thickness", thickness, True)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (
                v <= 0 if strict else v < 0):
            raise ValueError(f"{name} must be a finite number {'> 0' if strict else '>= 0'}, "
                             f"got {v!r}")
    for name, v in (("num_modules", num_modules), ("max_steps", max_steps),
                    ("chunk_size", chunk_size), ("refill_every", refill_every)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    if lanes is not None and (isinstance(lanes, bool) or not isinstance(lanes, int) or lanes < 1):
        raise ValueError(f"lanes must be None or a positive integer, got {lanes!r}")
    if partition not in PARTITIONS:
        raise ValueError(f"partition must be one of {PARTITIONS}, got {partition!r}")
    if not (isinstance(damping_scale, (int, float)) and damping_scale >= 0):
        raise ValueError(f"damping_scale must be a number >= 0, got {damping_scale!r}")
    if dtype is None:
        dtype = jnp.float64 if jax.config.jax_enable_x64 else jnp.float32
    dtype = jnp.dtype(dtype)
    if dtype == jnp.float64 and not jax.config.jax_enable_x64:
        raise ValueError("dtype float64 needs jax.config.update('jax_enable_x64', True)")
    base = module() if base is None else base
    if not isinstance(base, KreslingModule):
        raise TypeError(f"base must be a KreslingModule, got {type(base).__name__}")

    vals = _check_values("values", values, dtype)
    _check_param_values("values", param, vals)
    comps = _check_values("compressions", compressions, dtype)
    if np.any(comps <= 0) or np.any(comps > 3):
        raise ValueError(f"compressions must be in (0, 3], got {comps}")
    if param2 is not None:
        vals2 = _check_values("values2", values2, dtype)
        _check_param_values("values2", param2, vals2)
        params = (param, param2)
        grid = np.stack(np.meshgrid(vals, vals2, indexing="ij"), -1).reshape(-1, 2)
    else:
        vals2 = np.zeros(1, dtype)
        params = (param,)
        grid = vals[:, None]
    K, K2, M, N = len(vals), len(vals2), len(comps), int(num_modules)
    devices = tuple(jax.devices() if devices is None else devices)
    ndev = 1 if partition == "none" else len(devices)
    if partition == "none":
        devices = devices[:1]
    S = 4 if model == "axial" else 13
    if lanes is None:
        lanes = 512 if model == "axial" else 64  # cache-sized; measured on CPU
    total = K * K2 * M

    # Statics and initial states of every cell (one compiled, vmapped computation).
    t_prep = time.perf_counter()
    contact = (float(contact_stiffness), float(thickness)) if contact_stiffness > 0 else None
    st, cells = _prepare(base, damping_scale, grid, params, comps, N, dtype, model=model,
                         kick_velocity=kick_velocity, kick_omega=kick_omega, contact=contact)
    prep_time = time.perf_counter() - t_prep

    config = dict(param=param, param2=param2, values=vals.tolist(), values2=vals2.tolist(),
                  compressions=comps.tolist(), N=N, model=model, solver=solver, rtol=rtol,
                  atol=atol, t1=float(t1), max_steps=int(max_steps), dtype=str(dtype),
                  base=[float(base.R0), float(base.delta0), float(base.r_k),
                        float(base.r_c)], n=base.n,
                  damping_scale=float(damping_scale), chunk_size=int(chunk_size))
    # Entries that a map without them never had: its fingerprint (and chunks on disk) stay valid.
    extra = dict(t_max=float(t_max), contact_stiffness=float(contact_stiffness),
                 thickness=float(thickness), kick_velocity=list(kick_velocity),
                 kick_omega=list(kick_omega))
    config.update({k: v for k, v in extra.items() if v != dict(
        t_max=float(t1), contact_stiffness=0.0, thickness=0.02, kick_velocity=[0.0] * 3,
        kick_omega=[0.0] * 3)[k]})
    fp = _fingerprint(config)
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        manifest = out_dir / "manifest.json"
        if manifest.exists():
            old = json.loads(manifest.read_text())
            if old.get("fingerprint") != fp:
                raise ValueError(f"out_dir {out_dir} holds chunks of a different map "
                                 "(other arguments); use a new directory")
        else:
            _io.save_json(manifest, dict(fingerprint=fp, config=config))

    # Chunks: a multiple of the device count (padding repeats the last cell).
    csize = int(min(chunk_size, total))
    csize = ndev * math.ceil(csize / ndev)
    share = csize // ndev
    # Device d gets cells d, d + ndev, ... of a chunk: neighbouring cells cost about the same,
    # so every device's pool gets an even share of the long transients (contiguous shares of a
    # map left one device idle for a third of the solve).
    interleave = np.arange(csize).reshape(share, ndev).T.reshape(-1)
    deinterleave = np.argsort(interleave)
    cfg = _Config(model=model, solver=solver, n=base.n, rtol=float(rtol), atol=float(atol),
                  t1=float(t1), t_max=float(t_max), max_steps=int(max_steps),
                  lanes=int(min(lanes, share)), refill_every=int(refill_every),
                  contact_stiffness=float(contact_stiffness), thickness=float(thickness))
    runner = _compiled_runner(cfg, partition, devices)
    if ndev > 1:
        mesh = jax.sharding.Mesh(np.asarray(devices), ("cells",))
        in_sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("cells"))
    else:
        in_sharding = devices[0]

    outs = dict(label=np.full(total, -1, np.int32), status=np.zeros(total, np.int8),
                inverted=np.zeros(total, bool), y=np.zeros((total, N, S), dtype),
                t=np.zeros(total, dtype), e=np.zeros(total, dtype),
                steps=np.zeros(total, np.int32), rej=np.zeros(total, np.int32))
    keys = tuple(outs)
    starts = list(range(0, total, csize))
    bar = _Progress(total, bool(progress) and not callable(progress))

    def report(done, computed, wall):
        if callable(progress):
            progress(done, total)
        bar(done, computed, wall)

    compile_time, wall, computed, done = 0.0, 0.0, 0, 0
    compiled = None
    for ci, start in enumerate(starts):
        stop = min(start + csize, total)
        path = None if out_dir is None else out_dir / f"chunk_{ci:05d}.npz"
        if path is not None and path.exists():
            try:
                with np.load(path, allow_pickle=False) as f:
                    if str(f["fingerprint"]) == fp and f["label"].shape[0] == stop - start:
                        for k in keys:
                            outs[k][start:stop] = f[k]
                        done += stop - start
                        report(done, computed, wall)
                        continue
            except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
                pass  # unreadable chunk (truncated, empty, foreign): recompute it
        idx = np.minimum(start + interleave, total - 1)
        chunk = jax.tree_util.tree_map(lambda x: x[idx], cells)
        chunk = jax.device_put(chunk, in_sharding)
        if compiled is None:
            t0 = time.perf_counter()
            compiled = runner.lower(chunk).compile()
            compile_time = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = jax.block_until_ready(compiled(chunk))
        wall += time.perf_counter() - t0
        res = [np.asarray(r)[deinterleave][: stop - start] for r in res]
        for k, r in zip(keys, res):
            outs[k][start:stop] = r
        if path is not None:
            _io.save_npz(path, fingerprint=np.asarray(fp), **dict(zip(keys, res)))
        computed += stop - start
        done += stop - start
        report(done, computed, wall)

    shp = (K, K2, M)
    bm = BasinMap(
        param=param, param2=param2, values=vals, values2=vals2, compressions=comps,
        labels=outs["label"].reshape(shp), status=outs["status"].reshape(shp),
        inverted=outs["inverted"].reshape(shp), final_states=outs["y"].reshape(*shp, N, S),
        t_final=outs["t"].reshape(shp), energy_final=outs["e"].reshape(shp),
        num_steps=outs["steps"].reshape(shp), num_rejected_steps=outs["rej"].reshape(shp),
        region=np.asarray(st["region"]).reshape(K, K2),
        saddle_height=np.asarray(st["h_s"]).reshape(K, K2),
        other_height=np.asarray(st["other_height"]).reshape(K, K2),
        barrier=np.asarray(st["e_s"]).reshape(K, K2),
        other_energy=np.asarray(st["e_o"]).reshape(K, K2),
        ok_statics=np.asarray(st["ok"]).reshape(K, K2),
        model=model, solver=solver, num_modules=N, rtol=float(rtol), atol=float(atol),
        t1=float(t1), wall_time_s=float(wall), compile_time_s=float(compile_time + prep_time),
        cells_computed=int(computed), t_max=float(t_max),
        contact_stiffness=float(contact_stiffness), thickness=float(thickness),
        kick_velocity=kick_velocity, kick_omega=kick_omega,
        base_design=(int(base.n), float(base.R0), float(base.delta0), float(base.r_k),
                     float(base.r_c)),
        damping_scale=float(damping_scale),
    )
    if out_dir is not None:
        save(out_dir / "basin.npz", bm)
    return bm


# --------------------------------------------------------------------------------------------
# Independent reference route (NumPy right-hand side, scipy RK45): validation and benchmarks
# --------------------------------------------------------------------------------------------


def numpy_axial_rhs(t, y, n, R0, delta0, r_k=1.0, r_c=1.0, damping=1.0):
    """``dy/dt`` of one module's axial motion, ``y = [h, φ, ḣ, φ̇]`` (radians), written from
    docs/model.md's truss forces on explicit node positions in NumPy (independent of the JAX code;
    mass 1, critical damping times `damping`)."""
    del t
    h, phi, hd, phid = y
    theta = 2.0 * np.pi * np.arange(n) / n
    A = np.stack([R0 * np.cos(theta), R0 * np.sin(theta), np.zeros(n)], -1)
    B = np.stack([R0 * np.cos(theta + phi), R0 * np.sin(theta + phi), np.full(n, h)], -1)
    Bd = np.stack([-R0 * np.sin(theta + phi) * phid, R0 * np.cos(theta + phi) * phid,
                   np.full(n, hd)], -1)
    a0 = math.sqrt(1 + 2 * R0**2 * (1 - math.cos(delta0)))
    b0 = math.sqrt(1 + 2 * R0**2 * (1 - math.cos(delta0 + 2 * math.pi / n)))
    zeta = damping * a0 / math.sqrt(n)
    force = np.zeros((n, 3))
    for upper, rest, k, c in ((B, a0, 1.0, 1.0), (np.roll(B, -1, 0), b0, r_k, r_c)):
        vel = Bd if upper is B else np.roll(Bd, -1, 0)
        d = upper - A
        L = np.linalg.norm(d, axis=1)
        e = d / L[:, None]
        f = -(k * (L - rest) + 2 * zeta * c * np.sum(vel * e, 1))[:, None] * e
        force += f if upper is B else np.roll(f, 1, 0)  # force on the upper node it ends at
    Bc = B - np.array([0.0, 0.0, h])
    torque = np.sum(Bc[:, 0] * force[:, 1] - Bc[:, 1] * force[:, 0])
    return np.array([hd, phid, np.sum(force[:, 2]), torque / (0.5 * R0**2)])


def numpy_axial_energy(y, n, R0, delta0, r_k=1.0):
    """Total energy of `numpy_axial_rhs`'s state (NumPy)."""
    h, phi, hd, phid = y
    a0 = math.sqrt(1 + 2 * R0**2 * (1 - math.cos(delta0)))
    b0 = math.sqrt(1 + 2 * R0**2 * (1 - math.cos(delta0 + 2 * math.pi / n)))
    La = math.sqrt(h * h + 2 * R0**2 * (1 - math.cos(phi)))
    Lb = math.sqrt(h * h + 2 * R0**2 * (1 - math.cos(phi + 2 * math.pi / n)))
    U = 0.5 * n * ((La - a0) ** 2 + r_k * (Lb - b0) ** 2)
    return U + 0.5 * hd**2 + 0.25 * R0**2 * phid**2


def scipy_cell(y0, *, n, R0, delta0, saddle_height, barrier, ext_above=True, r_k=1.0,
               r_c=1.0, damping=1.0, t1=1000.0, rtol=1e-6, atol=1e-8):
    """The classical route for one single-module cell: `scipy.integrate.solve_ivp` (RK45, the
    analogue of MATLAB's ``ode45``) of `numpy_axial_rhs` from ``y0 = [h, φ, 0, 0]`` with a
    terminal event at the energy criterion. **Returns** ``(label, t_final, num_fevals)`` with
    label 1 / 0 / -1 as `BasinMap.labels`."""
    from scipy.integrate import solve_ivp

    def label_of(y):
        return int((abs(y[0]) > saddle_height) == ext_above)

    if numpy_axial_energy(y0, n, R0, delta0, r_k) < barrier:
        return label_of(y0), 0.0, 0

    def event(t, y, *args):
        return numpy_axial_energy(y, n, R0, delta0, r_k) - barrier

    event.terminal, event.direction = True, -1
    sol = solve_ivp(numpy_axial_rhs, (0.0, t1), np.asarray(y0, float), method="RK45",
                    rtol=rtol, atol=atol, events=event, args=(n, R0, delta0, r_k, r_c, damping))
    if sol.status != 1:
        return -1, float(sol.t[-1]), int(sol.nfev)
    return label_of(sol.y_events[0][0]), float(sol.t_events[0][0]), int(sol.nfev)
