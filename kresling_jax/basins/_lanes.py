"""A batched explicit Runge-Kutta integrator over a pool of lanes, free of any physics.

Many independent initial-value problems ("cells") of one system run in a fixed pool of ``W`` lanes
inside one `lax.while_loop`. A lane whose cell has met its event (or failed, or reached its horizon)
writes its result and is refilled from the queue every few steps, so finished cells stop costing
work; once the queue is empty the pool halves whenever half of its lanes are idle
(``pool="halving"``: one while loop per width) or keeps its width (``pool="single"``: one while
loop, faster to compile, slower in a chunk's tail; `POOLS`). The solvers are
diffrax's FSAL tableaux (Tsit5, Dopri5, Bosh3, Dopri8) with the error norm and I-controller of
`diffrax.PIDController`.

The system is a `LaneSystem`: a right-hand side, observables (anything the event needs, e.g.
an energy), the event, and the error norm's weights. Arrays are **lanes-last**: a lane batch of
states is ``(S, *B, W)`` (``S`` state entries, any batch axes ``B``, ``W`` lanes), parameters
are pytrees with leaves ``(..., W)``, so that every elementwise operation runs contiguously over
the lanes (faster on CPU than lanes-first: benchmarks/README.md, "Basin engine internals").

What is static and what is traced: the solver, the pool width and strategy and the refill period
change the program (static, `PoolConfig`); the tolerances, both horizons and the step budget are
traced arguments (`LaneControls`), so a new ``rtol`` or ``t_max`` reuses the compiled program
(measured: no slower than compile-time constants, ``benchmarks/results/basin_scaling.md``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._types import Array, Bool, Float, Int, PyTree

# Explicit solvers: diffrax tableau and the controller's exponent (the method's order).
_TABLEAUX = {
    "tsit5": (diffrax.Tsit5, 5),
    "dopri5": (diffrax.Dopri5, 5),
    "bosh3": (diffrax.Bosh3, 3),
    "dopri8": (diffrax.Dopri8, 8),
}
_SAFETY, _FACTOR_MIN, _FACTOR_MAX = 0.9, 0.2, 10.0
_MIN_WIDTH = 8  # narrowest pool of the shrinking tail
POOLS = ("halving", "single")  # pool strategies (`_pool_widths`)

# Result codes of a cell. EVENT: the event held at an accepted step (or at t = 0); HORIZON:
# reached `t_max` without it; MAX_STEPS: step budget spent; NONFINITE: a non-finite step;
# SKIPPED: the caller kept the cell out of the pool.
EVENT, HORIZON, MAX_STEPS, NONFINITE, SKIPPED = 0, 1, 2, 3, 4


class LaneSystem(eqx.Module):
    """The integrator's view of a system (all functions of lane batches, lanes-last).

    **Fields:**

    - `rhs`: ``rhs(p, y) -> dy/dt`` and ``rhs(p, y, True) -> (dy/dt, obs)``, with the
      observables of ``y`` from the same evaluation (the last stage of an FSAL step is its new
      state, so the observables of every accepted state cost no extra evaluation).
    - `observe`: ``observe(p, y) -> obs``, a pytree with leaves ``(..., W)``.
    - `event`: ``event(p, obs) -> (W,)`` bool: the cell is done (checked at ``t = 0`` and at
      every accepted step).
    - `augment`, `reduce`: the map from stored states ``(S0, *B, W)`` to integrated ones
      ``(S, *B, W)`` and back (identity for most systems; auxiliary entries are re-projected
      from the stored ones at every refill).
    - `weights`: ``(S,)`` weights of the integrated entries in the error norm (0 for auxiliary
      ones).
    """

    rhs: Callable = eqx.field(static=True)
    observe: Callable = eqx.field(static=True)
    event: Callable = eqx.field(static=True)
    augment: Callable = eqx.field(static=True)
    reduce: Callable = eqx.field(static=True)
    weights: tuple = eqx.field(static=True)


class PoolConfig(eqx.Module):
    """What changes the compiled program: `solver` (a key of `_TABLEAUX`), `lanes` (pool width
    ``W``, capped at the number of cells), `refill_every` (steps between refills) and `pool`
    (``"halving"``, default, or ``"single"``: `_pool_widths`)."""

    solver: str = eqx.field(static=True)
    lanes: int = eqx.field(static=True)
    refill_every: int = eqx.field(static=True)
    pool: str = eqx.field(static=True, default="halving")


class LaneControls(eqx.Module):
    """Traced scalars of a run: `rtol`, `atol`; `t1`, the first horizon of every lane and
    `t_max`, the cap to which a cell without its event at `t1` carries on (time units of the
    system); `max_steps`, the step budget per cell."""

    rtol: Float[Array, ""]
    atol: Float[Array, ""]
    t1: Float[Array, ""]
    t_max: Float[Array, ""]
    max_steps: Int[Array, ""]


def _rms(x, weights):
    """Weighted RMS over a lane batch's entries ``(S, *B, W) -> (W,)`` (``weights (S,)``)."""
    w = jnp.asarray(weights, x.dtype).reshape((-1,) + (1,) * (x.ndim - 1))
    axes = tuple(range(x.ndim - 1))
    return jnp.sqrt(jnp.sum(w * x * x, axis=axes) / (sum(weights) * math.prod(x.shape[1:-1])))


def _initial_dt(ctl, weights, y0, f0):
    # First guess of Hairer, Nørsett & Wanner's starting step, ``0.01 |y0| / |f0|`` in the
    # error norm (the controller corrects it within a step or two).
    scale = ctl.atol + ctl.rtol * jnp.abs(y0)
    d0, d1 = _rms(y0 / scale, weights), _rms(f0 / scale, weights)
    h0 = jnp.where((d0 < 1e-5) | (d1 < 1e-5), 1e-6, 0.01 * d0 / jnp.where(d1 > 0, d1, 1.0))
    return jnp.minimum(h0, 0.1)


def _rk_step(tab, rhs, p, y0, f0, dt):
    """One explicit Runge-Kutta step of a lane batch: ``(y1, f1, err, obs1)``, with the
    observables of ``y1`` from the evaluation of ``f1 = rhs(p, y1)``.

    Every tableau of `_TABLEAUX` is FSAL with its last stage at ``y1`` (last row of ``a`` =
    ``b_sol``), so that stage gives ``f1`` and ``obs1``. The inner stages run in a
    `lax.fori_loop` over a stage buffer ``(stages, *y.shape)``, as diffrax does: one copy of
    the right-hand side in the program instead of one per stage, which compiles several times
    faster than unrolled stages and solves no slower (benchmarks/README.md, "Basin engine
    internals")."""
    if not (tab.fsal and np.array_equal(tab.a_lower[-1], tab.b_sol[:-1]) and tab.b_sol[-1] == 0):
        raise NotImplementedError("the batched integrator needs an FSAL tableau")
    stages = len(tab.a_lower) + 1
    a = np.zeros((stages - 2, stages))  # rows of the inner stages 1 .. stages - 2
    for i, row in enumerate(tab.a_lower[:-1]):
        a[i, :len(row)] = row
    a = jnp.asarray(a, y0.dtype)
    ks = jnp.zeros((stages,) + y0.shape, y0.dtype).at[0].set(f0)

    def comb(coeffs, ks):
        return y0 + dt * jnp.tensordot(coeffs, ks, axes=1)

    def stage(i, ks):
        return ks.at[i + 1].set(rhs(p, comb(a[i], ks)))

    ks = jax.lax.fori_loop(0, stages - 2, stage, ks)
    y1 = comb(jnp.asarray(tab.b_sol, y0.dtype), ks)
    f1, obs1 = rhs(p, y1, True)
    ks = ks.at[stages - 1].set(f1)
    err = dt * jnp.tensordot(jnp.asarray(tab.b_error, y0.dtype), ks, axes=1)
    return y1, f1, err, obs1


def _pool_widths(W: int, pool: str = "halving", min_width: int = _MIN_WIDTH) -> list[int]:
    # "single": the full width to the end (one loop: the fastest compile). "halving": down to
    # a few lanes, so that the slow tail of a chunk (a few long transients) runs on a narrow
    # pool. Every width is a while loop of its own (one program, several copies of the step:
    # most of the compile time). One width compiles faster and solves slower in a chunk's tail
    # (`benchmarks/basin_pools.py`); the strategies give the same results.
    # `basin_map`'s `Pool(strategy="auto")` takes "single" below a break-even map size.
    if pool not in POOLS:
        raise ValueError(f"pool must be one of {POOLS}, got {pool!r}")
    widths = [W]
    while pool == "halving" and widths[-1] // 2 >= min_width:
        widths.append(widths[-1] // 2)
    return widths


def _take(tree, idx):
    return jax.tree_util.tree_map(lambda x: x[..., idx], tree)


def _where(mask, new, old):
    return jax.tree_util.tree_map(lambda a, b: jnp.where(mask, a, b), new, old)


def _advance(tab, order: int, system: LaneSystem, ctl: LaneControls, lane: dict) -> dict:
    """One Runge-Kutta step of every active lane, with the I-controller's new step size and the
    lane's result code where its cell is done (event, non-finite step, horizon, step budget)."""
    act = lane["active"]
    # Each lane's horizon is `t1` first; a cell still running there carries on to `t_max`
    # (same steps up to `t1`: cells done by then are unchanged).
    t, t_end = lane["t"], lane["t_end"]
    dt = jnp.minimum(lane["dt"], t_end - t)
    y1, f1, err, obs1 = _rk_step(tab, system.rhs, lane["p"], lane["y"], lane["f"], dt)
    scale = ctl.atol + ctl.rtol * jnp.maximum(jnp.abs(lane["y"]), jnp.abs(y1))
    en = _rms(err / scale, system.weights)
    finite = jnp.isfinite(en) & jnp.all(jnp.isfinite(y1), axis=tuple(range(y1.ndim - 1)))
    accept = act & finite & (en <= 1.0)
    safe_en = jnp.where(finite & (en > 0), en, 1.0)
    factor = jnp.where(en > 0, _SAFETY * safe_en ** (-1.0 / order), _FACTOR_MAX)
    factor = jnp.clip(factor, _FACTOR_MIN, _FACTOR_MAX)
    factor = jnp.where(en <= 1.0, factor, jnp.minimum(factor, 1.0))
    factor = jnp.where(finite, factor, _FACTOR_MIN)
    tn = jnp.where(accept, t + dt, t)
    # Only an accepted step can end a cell by its event; `obs` follows the current state.
    event = system.event(lane["p"], obs1)
    steps = lane["steps"] + act
    at_end = tn >= t_end
    status = jnp.where(
        event & accept, EVENT,
        jnp.where(~finite, NONFINITE,
                  jnp.where(at_end & (t_end >= ctl.t_max), HORIZON,
                            jnp.where(steps >= ctl.max_steps, MAX_STEPS, -1))))
    done = act & (status >= 0)
    return dict(
        lane, active=act & ~done, t=tn, y=jnp.where(accept, y1, lane["y"]),
        f=jnp.where(accept, f1, lane["f"]),
        t_end=jnp.where(act & at_end & ~done, ctl.t_max, t_end),
        dt=jnp.where(act, dt * factor, lane["dt"]), steps=steps,
        rej=lane["rej"] + (act & ~accept),
        status=jnp.where(done, status, lane["status"]),
        obs=_where(accept, obs1, lane["obs"]),
    )


def _flush(system: LaneSystem, C: int, lane: dict, out: dict) -> tuple[dict, dict]:
    """Lanes that finished since the last flush write their cell's result to `out` (``C``
    cells) and become free."""
    fin = (~lane["active"]) & (lane["cell"] >= 0) & (lane["status"] >= 0)
    idx = jnp.where(fin, lane["cell"], C)
    upd = dict(status=lane["status"], y=system.reduce(lane["y"]), t=lane["t"],
               obs=lane["obs"], steps=lane["steps"], rej=lane["rej"])
    out = jax.tree_util.tree_map(
        lambda o, u: o.at[..., idx].set(u.astype(o.dtype), mode="drop"), out, upd)
    return dict(lane, cell=jnp.where(fin, -1, lane["cell"])), out


def integrate_lanes(system: LaneSystem, config: PoolConfig, controls: LaneControls,
                    params: PyTree, y0: Float[Array, "S0 *B C"],
                    enter: Bool[Array, " C"]) -> dict:
    """Integrate ``C`` cells from ``t = 0`` in a pool of ``min(config.lanes, C)`` lanes.

    **Arguments:**

    - `system`: the `LaneSystem`. `config`: the `PoolConfig`. `controls`: the `LaneControls`.
    - `params`: per-cell parameters, a pytree with leaves ``(..., C)``.
    - `y0`: ``(S0, *B, C)`` stored initial states.
    - `enter`: ``(C,)`` bool: cells that may enter the pool (the others are `SKIPPED`).

    **Returns:** a dict of per-cell results: ``status`` ``(C,)`` int8 (`EVENT`, `HORIZON`,
    `MAX_STEPS`, `NONFINITE`, `SKIPPED`), ``y`` ``(S0, *B, C)`` the state when the cell stopped,
    ``t`` ``(C,)`` its time, ``obs`` its observables (those of the last accepted state; at
    ``t = 0`` for cells that never entered), ``steps`` and ``rej`` ``(C,)`` int32 attempted
    and rejected steps.
    """
    cls, order = _TABLEAUX[config.solver]
    tab = cls.tableau
    C = y0.shape[-1]
    W = min(config.lanes, C)
    dtype = y0.dtype
    ctl = LaneControls(*(jnp.asarray(x, dtype) for x in (controls.rtol, controls.atol,
                                                       controls.t1, controls.t_max)),
                    max_steps=jnp.asarray(controls.max_steps, jnp.int32))
    rhs = system.rhs
    y0_all = system.augment(y0)

    # Cells whose event holds at t = 0 (or kept out) never enter the pool.
    obs0 = system.observe(params, y0_all)
    done0 = system.event(params, obs0) & enter
    todo = enter & ~done0
    n_todo = jnp.sum(todo).astype(jnp.int32)
    order_idx = jnp.argsort(~todo, stable=True).astype(jnp.int32)  # cells to integrate first

    status0 = jnp.where(enter, jnp.where(done0, EVENT, HORIZON), SKIPPED)
    out = dict(status=status0.astype(jnp.int8), y=y0, t=jnp.zeros(C, dtype), obs=obs0,
               steps=jnp.zeros(C, jnp.int32), rej=jnp.zeros(C, jnp.int32))

    def load(carry):
        lane, ptr = carry
        free = ~lane["active"]
        pos = ptr + jnp.cumsum(free, dtype=jnp.int32) - 1
        fill = free & (pos < n_todo)
        cell = order_idx[jnp.clip(pos, 0, C - 1)]
        p = _where(fill, _take(params, cell), lane["p"])
        y = jnp.where(fill, y0_all[..., cell], lane["y"])
        f = rhs(p, y)
        zi = jnp.zeros_like(lane["steps"])
        new = dict(active=jnp.ones_like(fill), cell=cell, p=p, y=y, f=f,
                   t=jnp.zeros_like(lane["t"]), t_end=jnp.full_like(lane["t"], ctl.t1),
                   dt=_initial_dt(ctl, system.weights, y, f), steps=zi, rej=zi,
                   status=zi - 1, obs=_take(obs0, cell))
        return _where(fill, new, lane), ptr + jnp.sum(free, dtype=jnp.int32)

    def step(_, lane):
        return _advance(tab, order, system, ctl, lane)

    def body(carry):
        lane, ptr, out = carry
        lane, ptr = jax.lax.cond(ptr < n_todo, load, lambda c: c, (lane, ptr))
        lane = jax.lax.fori_loop(0, config.refill_every, step, lane)
        # Re-project the auxiliary entries on the integrated ones (no drift).
        lane = dict(lane, y=system.augment(system.reduce(lane["y"])))
        lane, out = _flush(system, C, lane, out)
        return lane, ptr, out

    first = jnp.zeros(W, jnp.int32)
    yi = y0_all[..., first]
    zi = jnp.zeros(W, jnp.int32)
    lane = dict(active=jnp.zeros(W, bool), cell=zi - 1, p=_take(params, first), y=yi,
                f=jnp.zeros_like(yi), t=jnp.zeros(W, dtype), t_end=jnp.full(W, ctl.t1),
                dt=jnp.ones(W, dtype), steps=zi, rej=zi, status=zi - 1,
                obs=_take(obs0, first))
    ptr = jnp.zeros((), jnp.int32)
    widths = _pool_widths(W, config.pool)
    for k in range(len(widths)):
        nxt = widths[k + 1] if k + 1 < len(widths) else 0

        def cond(carry, nxt=nxt):
            lane, ptr, _ = carry
            return (ptr < n_todo) | (jnp.sum(lane["active"]) > nxt)

        lane, ptr, out = jax.lax.while_loop(cond, body, (lane, ptr, out))
        if nxt:
            lane = _take(lane, jnp.argsort(~lane["active"], stable=True)[:nxt])
    return out
