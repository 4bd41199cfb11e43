"""One chunk of basin cells through the lane pool: the cells' inputs, the model's lane system,
the energy criterion as the pool's event, and the labels it gives."""

from __future__ import annotations

import dataclasses
import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._types import Array, Bool, Float, Int
from ._axial import _axial_augment, _axial_energy, _axial_reduce, _axial_rhs
from ._full import _full_energy, _full_rhs
from ._lanes import EVENT, LaneControls, LaneSystem, PoolConfig, integrate_lanes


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
    # Per-truss stiffness and damping factors of the vertical (a) and diagonal (b) trusses,
    # ``(C, N)`` (axial model: one per family and module) or ``(C, n, N)`` (full model), or
    # None (every factor 1: the physics is then the uniform one, unchanged).
    k_a: Array | None = None
    k_b: Array | None = None
    c_a: Array | None = None
    c_b: Array | None = None


# Fields of `_Cells` that are per module, ``(C, N)``, in a chain of unlike modules.
PER_MODULE = ("delta0", "r_k", "r_c", "damping", "a0", "b0", "zeta", "h_s", "e_s", "e_o",
              "ext_above")
FACTORS = ("k_a", "k_b", "c_a", "c_b")


def _cells_like(C: int, N: int, S: int, dtype, per_module: bool = False,
                factors: tuple | None = None) -> _Cells:
    """Zeros with the structure, shapes and dtypes of a chunk of `C` cells of `N` modules with
    states of `S` entries (`kresling_jax.basins._designs._prepare`): the stand-in on which a
    map's chunk program compiles while its cells are computed. `per_module`: the fields
    `PER_MODULE` are ``(C, N)`` (modules unlike); `factors`: the trailing shape of the truss
    factors (``(N,)`` or ``(n, N)``), or None (none)."""
    zeros, false = np.zeros(C, dtype), np.zeros(C, bool)
    cells = _Cells(R0=zeros, delta0=zeros, r_k=zeros, r_c=zeros, damping=zeros, a0=zeros,
                   b0=zeros, zeta=zeros, h_s=zeros, e_s=zeros, e_o=zeros, ext_above=false,
                   y0=np.zeros((C, N, S), dtype), ok=false)
    if per_module:
        cells = dataclasses.replace(cells, **{
            k: np.zeros((C, N), bool if k == "ext_above" else dtype) for k in PER_MODULE})
    if factors is not None:
        cells = dataclasses.replace(cells, **{k: np.zeros((C, *factors), dtype)
                                              for k in FACTORS})
    return cells


class _Config(eqx.Module):
    """What changes the compiled pool program: the model (``"axial"``, ``"full"``), the solver,
    ``n`` (polygon sides), the pool width, refill period and strategy (``"halving"``,
    ``"single"``: `kresling_jax.basins._lanes.POOLS`), and whether panel contact is on
    (its forces are extra work in every stage, so a map without contact compiles without
    them). Everything else is a traced `_Scalars`."""

    model: str = eqx.field(static=True)
    solver: str = eqx.field(static=True)
    n: int = eqx.field(static=True)
    lanes: int = eqx.field(static=True)
    refill_every: int = eqx.field(static=True)
    contact: bool = eqx.field(static=True, default=False)
    pool: str = eqx.field(static=True, default="halving")


class _Scalars(eqx.Module):
    """Traced scalars of a map (a new value reuses the compiled program): tolerances, first
    horizon and cap (time units), step budget per cell, contact stiffness ``k_c`` and
    thickness ``t0`` (read only where `_Config.contact`)."""

    rtol: Float[Array, ""]
    atol: Float[Array, ""]
    t1: Float[Array, ""]
    t_max: Float[Array, ""]
    max_steps: Int[Array, ""]
    contact_stiffness: Float[Array, ""]
    thickness: Float[Array, ""]


def _classify(p, e, h):
    """Decision and label of lanes from energies ``(W,)`` and module heights ``(N, W)``:
    ``decided (W,)``, ``label (W,)`` (modules on the stress-free side), ``inverted (W,)``."""
    a = jnp.abs(h)
    on_ext = jnp.where(p.ext_above, a > p.h_s, a < p.h_s)
    if jnp.ndim(p.e_s) == 2:
        # Unlike modules ``(N, W)``: module ``k`` crosses its saddle only with at least
        # ``E_s,k + Σ_{j ∈ O, j ≠ k} E_o,j`` (docs/model.md, "Outcome and basin criterion").
        held = jnp.where(on_ext, 0.0, jnp.maximum(p.e_o, 0.0))
        thr = jnp.min(p.e_s + jnp.sum(held, axis=0) - held, axis=0)
    else:
        n_other = jnp.sum(~on_ext, axis=0)
        thr = p.e_s + jnp.maximum(n_other - 1, 0) * jnp.maximum(p.e_o, 0.0)
    decided = (e < thr) & p.ok
    return decided, jnp.sum(on_ext, axis=0).astype(jnp.int32), jnp.any(h < 0, axis=0)


def _system(cfg: _Config, scalars: _Scalars) -> LaneSystem:
    """The lane system of a map: the model's right-hand side with the total energy and module
    heights as observables, and the energy criterion as the event."""
    contact = (scalars.contact_stiffness, scalars.thickness) if cfg.contact else None

    def event(p, obs):
        return _classify(p, *obs)[0]

    if cfg.model == "axial":
        phys = functools.partial(_axial_rhs, cfg.n, contact=contact)
        observe = functools.partial(_axial_energy, cfg.n, contact=contact)
        augment, reduce, weights = _axial_augment, _axial_reduce, (1, 1, 0, 0, 1, 1)
    else:
        phys = functools.partial(_full_rhs, cfg.n, contact=contact)
        observe = functools.partial(_full_energy, cfg.n, contact=contact)
        augment = reduce = lambda y: y  # noqa: E731
        weights = (1,) * 13

    def rhs(p, y, with_observables=False):
        if not with_observables:
            return phys(p, y)
        dy, e, h = phys(p, y, True)
        return dy, (e, h)

    return LaneSystem(rhs=rhs, observe=observe, event=event, augment=augment, reduce=reduce,
                       weights=weights)


def _pool(cfg: _Config, cells: _Cells, scalars: _Scalars) -> tuple[
        Int[Array, " C"], Int[Array, " C"], Bool[Array, " C"], Float[Array, "C N S"],
        Float[Array, " C"], Float[Array, " C"], Int[Array, " C"], Int[Array, " C"]]:
    """Integrate every cell of ``cells`` (leading axis ``C``) in a pool of ``cfg.lanes``
    lanes (`kresling_jax.basins._lanes.integrate_lanes`); cells decided at ``t = 0`` or whose
    statics failed never enter it.

    **Returns:** per-cell ``(label, status, inverted, y_final, t_final, e_final, steps,
    rejected)``: the label and the mirror-side flag where the cell was decided (else -1 and
    False), its `CELL_STATUS` code, the state, time and total energy when it was decided (or
    stopped), and its attempted and rejected steps.
    """
    # Per-module and per-truss fields ``(C, ...)`` go lanes-last, ``(..., C)``.
    params = jax.tree_util.tree_map(lambda x: jnp.moveaxis(x, 0, -1) if x.ndim > 1 else x,
                                    dataclasses.replace(cells, y0=None))
    res = integrate_lanes(
        _system(cfg, scalars), PoolConfig(cfg.solver, cfg.lanes, cfg.refill_every, cfg.pool),
        LaneControls(scalars.rtol, scalars.atol, scalars.t1, scalars.t_max, scalars.max_steps),
        params, jnp.transpose(cells.y0, (2, 1, 0)), cells.ok)
    e, h = res["obs"]
    _, label, inverted = _classify(params, e, h)
    decided = res["status"] == EVENT
    return (jnp.where(decided, label, -1).astype(jnp.int32), res["status"], inverted & decided,
            jnp.transpose(res["y"], (2, 1, 0)), res["t"], e, res["steps"], res["rej"])
