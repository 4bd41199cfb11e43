"""The stable equilibrium path of a compression test: natural-parameter continuation in the top
height, across the snaps and bifurcations where the followed branch ends, and the differentiable
evaluation of its points (docs/model.md, "Compression tests": its continuation).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp

from .._types import Array, Bool, Float, Int
from ..energy import module_energy
from ..geometry import Chain, strongly_typed
from ._checks import check_chain, check_heights, check_twist
from ._results import CompressionPath, PathEvent
from ._system import (
    STEP_OFF,
    Tolerances,
    descend,
    equilibrium_system,
    evaluate,
    free_mask,
    implicit_equilibrium,
    newton,
    pose,
    step_off_direction,
    tolerances,
)

_BISECT_ITER = 52
_BACK_ITER = 40


def _continue(ch: Chain, mask, x, t, H_from, H_to, tol: Tolerances):
    """Predict along the tangent ``t`` from ``(x, H_from)`` to ``H_to`` and correct. **Returns**
    ``(x, accepted, tangent)``: accepted when the correction is a stable equilibrium within
    ``0.1 + 10 |ΔH|`` of the prediction (a far one is another branch)."""
    x_pred = x + t * (H_to - H_from)
    x_new, stable, t_new = newton(ch, mask, x_pred, H_to, tol)
    close = jnp.max(jnp.abs(x_new - x_pred)) <= 0.1 + 10.0 * jnp.abs(H_to - H_from)
    return x_new, stable & close, t_new


def _equal_pair(ch: Chain, x, H, tol: Tolerances) -> Bool[Array, ""]:
    """Whether two modules are alike and in the same state (height and twist, mirrored for
    opposite chiralities, within ``tol.jump``): the symmetry that makes a tie."""
    N = ch.num_modules
    if N < 2:
        return jnp.asarray(False)
    z, g = pose(x, H, N)
    h, chi = jnp.diff(z), ch.chirality_array.astype(x.dtype)
    phi = chi * jnp.diff(g)
    kv, kd = jnp.sum(ch.k_vertical, axis=1), jnp.sum(ch.k_diagonal, axis=1)
    params = jnp.stack([ch.delta0, ch.r_k, kv, kd], axis=1)
    alike = jnp.all(params[:, None] == params[None, :], axis=-1)
    same = ((jnp.abs(h[:, None] - h[None, :]) <= tol.jump)
            & (ch.R0 * jnp.abs(phi[:, None] - phi[None, :]) <= tol.jump))
    return jnp.any(alike & same & ~jnp.eye(N, dtype=bool))


def _uniform_guess(ch: Chain, H):
    """Every module at height ``H/N`` and the deepest twist of a grid of 361 on ``[-π, π]``
    there (as `kresling_jax.statics.min_energy_twist` starts; the descent refines it)."""
    N = ch.num_modules
    h = H / N
    grid = jnp.linspace(-jnp.pi, jnp.pi, 361, dtype=h.dtype)
    phis = [grid[jnp.argmin(module_energy(ch.module(j), h, grid))] for j in range(N)]
    z = h * jnp.arange(1, N, dtype=h.dtype)
    return jnp.concatenate([z, jnp.cumsum(jnp.stack(phis))])


def _distance(ch: Chain, x, y, H_x, H_y):
    """Largest change of a module height, or of a module twist times ``R0`` (an arc length)."""
    N = ch.num_modules
    (zx, gx), (zy, gy) = pose(x, H_x, N), pose(y, H_y, N)
    return jnp.maximum(jnp.max(jnp.abs(jnp.diff(zx) - jnp.diff(zy))),
                       ch.R0 * jnp.max(jnp.abs(jnp.diff(gx) - jnp.diff(gy))))


class _Phase(eqx.Enumeration):
    """What one point of the path (`_step`) is doing."""

    step = "continue the branch to the next height"
    bisect = "locate the end of the branch by bisection"
    flow = "flow from the branch's end to the chain's new state"
    back = "follow the new branch back to the end height"
    reflow = "flow on along the new branch to the next height"
    done = "the point is known"


class _StepState(eqx.Module):
    """The carry of `_step`. The continuation starts from the anchor ``(xa, ta, Ha)``: state,
    tangent and height; ``lo``, ``hi`` bracket the end of the branch, ``end`` is that end and
    ``xl`` the branch's last state there, ``f`` the fraction of the way back to it still tried,
    ``xf`` the last flow's end; ``x_new``, ``t_new``, ``ok`` the result at the next height."""

    phase: _Phase
    count: Int[Array, ""]
    xa: Float[Array, " D"]
    ta: Float[Array, " D"]
    Ha: Float[Array, ""]
    lo: Float[Array, ""]
    hi: Float[Array, ""]
    end: Float[Array, ""]
    f: Float[Array, ""]
    x_new: Float[Array, " D"]
    t_new: Float[Array, " D"]
    ok: Bool[Array, ""]
    tie: Bool[Array, ""]
    xl: Float[Array, " D"]
    xf: Float[Array, " D"]
    reached: Bool[Array, ""]
    stepped: Bool[Array, ""]


class _Traced(eqx.Module):
    """One point of the traced path (stacked over the heights by `_trace`): its state `x`
    and whether it is a stable equilibrium; the `event` of its interval, whether that was a
    `tie`; the end height of the old branch and its last state there; the height the new branch
    was followed back to and its state there."""

    x: Float[Array, " D"]
    ok: Bool[Array, ""]
    event: PathEvent
    tie: Bool[Array, ""]
    end_height: Float[Array, ""]
    end_state: Float[Array, " D"]
    back_height: Float[Array, ""]
    back_state: Float[Array, " D"]


def _step(ch: Chain, mask, x, t, H_prev, H, first, tol: Tolerances):
    """One point of the path: the branch through ``(x, H_prev)`` (tangent ``t``) continued to
    ``H``. Where it is no stable equilibrium there: its end ``H_s`` is located by bisection, the
    chain flows (`descend`) from the branch's last state to its new state just past ``H_s``
    (``10⁻³`` of the step further), the new branch is followed back to ``H_s``, and a second
    flow takes the chain on to ``H``. After a tie (`_equal_pair`) the chain, stepped off, flows
    at ``H`` at once, and the new branch is followed back to ``H_s``. One event is recorded per
    interval: should the new branch end too before ``H``, a finer grid of heights separates the
    two. For the first point (``first``) only the flow, at ``H``, from the start guess ``x``.

    One loop over `_Phase`, so that a single corrector serves every continuation and a single
    descent both flows. **Returns** ``(tangent at H, _Traced)``."""
    dtype = x.dtype
    past = 1e-3 * (H - H_prev)

    def continuation(c: _StepState) -> _StepState:
        stepping, bisect, back = (c.phase == _Phase.step, c.phase == _Phase.bisect,
                                  c.phase == _Phase.back)
        target = jnp.where(bisect, 0.5 * (c.lo + c.hi), jnp.where(
            back, c.Ha + (c.end - c.Ha) * c.f, H))
        xc, good, tc = _continue(ch, mask, c.xa, c.ta, c.Ha, target, tol)
        count = c.count + 1
        moved = good & (bisect | back)
        xa, ta = jnp.where(moved, xc, c.xa), jnp.where(moved, tc, c.ta)
        Ha = jnp.where(moved, target, c.Ha)
        arrived = good & stepping
        lo = jnp.where(bisect & good, target, c.lo)
        hi = jnp.where(bisect & ~good, target, c.hi)
        bisected = bisect & (count >= _BISECT_ITER)
        # The branch went on to H after all (the corrector had failed by chance): no event.
        reached = bisected & (hi == H)
        back_done = back & ((count >= _BACK_ITER) | (Ha == c.end))
        phase = _Phase.where(
            stepping, _Phase.where(good, _Phase.done, _Phase.bisect),
            _Phase.where(bisected, _Phase.where(reached, _Phase.done, _Phase.flow),
                         _Phase.where(back_done, _Phase.where(c.tie, _Phase.done, _Phase.reflow),
                                      c.phase)))
        return dataclasses.replace(
            c, phase=phase, count=jnp.where(phase != c.phase, 0, count), xa=xa, ta=ta, Ha=Ha,
            lo=lo, hi=hi, end=jnp.where(bisected, lo, c.end),
            f=jnp.where(back & ~good, 0.5 * c.f, c.f),
            x_new=jnp.where(reached, xa, jnp.where(arrived, xc, c.x_new)),
            t_new=jnp.where(reached, ta, jnp.where(arrived, tc, c.t_new)),
            ok=c.ok | arrived | reached, reached=reached, stepped=stepping & good)

    def flow(c: _StepState) -> _StepState:
        reflow = c.phase == _Phase.reflow
        # At the end of the branch the Hessian has a null direction v. Where the loading drives
        # it (v·∂(∇U)/∂H ≠ 0: a limit point of H) the flow leaves along it by itself; where it
        # does not (a bifurcation: equal modules, which one goes is a tie that round-off would
        # break), step off deliberately.
        xl, end = c.xa, c.end
        sys = equilibrium_system(ch, mask, xl, end)
        lam, vec = jnp.linalg.eigh(sys.hessian)
        null = lam <= lam[0] + 10.0 * jnp.maximum(jnp.abs(lam[0]), 1e3 * tol.eps * (
            1.0 + jnp.max(jnp.abs(lam))))
        V = vec * null.astype(dtype)[None, :]
        driven = jnp.linalg.norm(V.T @ sys.cross) > tol.tie * jnp.linalg.norm(sys.cross)
        tie = ~first & ~reflow & ~driven & _equal_pair(ch, xl, end, tol)
        tie = jnp.where(reflow, c.tie, tie)
        start = jnp.where(tie, xl + STEP_OFF * step_off_direction(ch, mask, null, vec), xl)
        start = jnp.where(reflow, c.xf, start)
        # After a tie the step off decides the side, and the new branch starts at the end
        # itself: flow at H at once (a flow next to the bifurcation would need to keep a side
        # smaller than its own first step). After a limit point, flow just past it.
        H_flow = jnp.where(first | reflow | tie, H, end + past)
        # The flow starts with every inner panel moved in proportion to the top (every module
        # compressed alike): lowering the top alone would press the top module first.
        H_from = jnp.where(first, H, jnp.where(reflow, end + past, end))
        start = start.at[: ch.num_modules - 1].multiply(H_flow / H_from)
        xf, ok, tf = descend(ch, mask, start, H_flow, tol)
        # The first point and the second flow end the step; after the first flow, go back along
        # the new branch (phase back), then (after a limit point) flow on to H (phase reflow).
        done = first | reflow
        at_H = done | tie
        return dataclasses.replace(
            c, x_new=jnp.where(at_H, xf, c.x_new), t_new=jnp.where(at_H, tf, c.t_new),
            ok=jnp.where(at_H, ok, c.ok), tie=tie,
            xl=jnp.where(reflow, c.xl, xl), xa=jnp.where(reflow, c.xa, xf),
            ta=jnp.where(reflow, c.ta, tf), Ha=jnp.where(reflow, c.Ha, H_flow), xf=xf,
            f=jnp.ones_like(H), count=jnp.asarray(0),
            phase=_Phase.where(done, _Phase.done, _Phase.back))

    c = _StepState(
        phase=_Phase.where(first, _Phase.flow, _Phase.step), count=jnp.asarray(0), xa=x, ta=t,
        Ha=H_prev, lo=H_prev, hi=H, end=jnp.where(first, H, H_prev), f=jnp.ones_like(H),
        x_new=x, t_new=t, ok=jnp.asarray(False), tie=jnp.asarray(False), xl=x, xf=x,
        reached=jnp.asarray(False), stepped=jnp.asarray(False))

    def flowing(c: _StepState):
        return (c.phase == _Phase.flow) | (c.phase == _Phase.reflow)

    c = jax.lax.while_loop(lambda c: c.phase != _Phase.done,
                           lambda c: jax.lax.cond(flowing(c), flow, continuation, c), c)
    jump = _distance(ch, c.xl, c.xa, c.end, c.Ha) > tol.jump
    quiet = first | c.stepped | c.reached
    event = PathEvent.where(quiet, PathEvent.none,
                            PathEvent.where(jump, PathEvent.snap, PathEvent.bifurcation))
    return c.t_new, _Traced(x=c.x_new, ok=c.ok, event=event, tie=c.tie & ~quiet,
                            end_height=c.end, end_state=c.xl, back_height=c.Ha, back_state=c.xa)


@eqx.filter_jit
def _trace(ch: Chain, locked, heights) -> _Traced:
    """The stable path at `heights`, states only: the start state (the gradient flow from the
    uniform guess with the twist free), then continuation with the fixture's mask."""
    N = ch.num_modules
    dtype = heights.dtype
    tol = tolerances(dtype)
    mask = free_mask(N, locked, dtype)
    first = jnp.arange(heights.shape[0]) == 0
    # Point 0 goes straight to the descent, with the twist free: the start state.
    masks = jnp.where(first[:, None], free_mask(N, False, dtype)[None], mask[None])

    def step(carry, inputs):
        x, t, H_prev = carry
        H, m, is_first = inputs
        t_new, out = _step(ch, m, x, t, H_prev, H, is_first, tol)
        # The next predictor moves no held coordinate (the first point's mask was the free one).
        return (out.x, t_new * mask, H), out

    x_guess = _uniform_guess(ch, heights[0])
    init = (x_guess, jnp.zeros_like(x_guess), heights[0])
    _, traced = jax.lax.scan(step, init, (heights, masks, first))
    return dataclasses.replace(traced, ok=traced.ok & traced.ok[0])


@eqx.filter_jit
def _finish(ch: Chain, locked, heights, traced: _Traced) -> CompressionPath:
    """Every reported quantity at the traced states, differentiable in `ch` and `heights`."""
    N = ch.num_modules
    K = heights.shape[0]
    dtype = heights.dtype
    tol = tolerances(dtype)
    mask = free_mask(N, locked, dtype)
    # The held twist is the start state's (a function of the design too).
    held = implicit_equilibrium(ch, free_mask(N, False, dtype), traced.x[0], heights[0])[-1]
    # The path's points, then the old and new ends of its events, in one batch.
    some = traced.event != PathEvent.none
    X = jnp.concatenate([traced.x, traced.end_state, traced.back_state])
    Hs = jnp.concatenate([heights, jnp.where(some, traced.end_height, heights),
                          jnp.where(some, traced.back_height, heights)])
    X = X.at[:, -1].set(jnp.where(locked, held, X[:, -1]))
    X = jax.vmap(lambda x, H: implicit_equilibrium(ch, mask, x, H))(X, Hs)
    none = jnp.zeros(some.shape, bool)
    project = jnp.concatenate([none, traced.tie, none])  # singular ends of symmetric bifurcations
    # One point at a time: batched over every point, the tangent's solve and the eigenproblem
    # (independent LAPACK calls) are each split by jaxlib over XLA's CPU threads, which it
    # blocks until the parts are done, and two such calls at once can block every thread.
    pts = jax.lax.map(lambda a: evaluate(ch, mask, *a[:2], tol, a[2]), (X, Hs, project))
    part = [jax.tree_util.tree_map(lambda a, k=k: a[k * K:(k + 1) * K], pts) for k in range(3)]
    path = eqx.tree_at(lambda p: p.ok, part[0], part[0].ok & traced.ok)
    return CompressionPath(points=path, event_kind=traced.event, tie=traced.tie, before=part[1],
                           after=part[2], inverted=jnp.any(path.module_heights <= 0, axis=1),
                           locked=jnp.asarray(locked))


def trace_path(ch: Chain, locked, heights) -> CompressionPath:
    """`compression_path` after its checks (`locked` a bool array)."""
    # Strong dtypes throughout, the panel radius's (`chain` leaves a Python float it was given
    # weakly typed, which would compile the same program twice, or promote float32).
    ch = strongly_typed(ch)
    # Two compiled programs: the continuation sees no derivative (its inputs are constants to
    # autodiff, so `jax.grad` reuses its executable) and `_finish` carries every derivative.
    traced = _trace(jax.lax.stop_gradient(ch), locked, jax.lax.stop_gradient(heights))
    return _finish(ch, locked, heights, traced)


def compression_path(ch: Chain, heights: Float[Array, " K"], *,
                     twist: str = "free") -> CompressionPath:
    """The equilibrium path of a quasi-static compression test at the prescribed top heights.

    The top panel of `ch` is held at each of `heights` in turn (displacement control); the inner
    panels' heights and twists, and the top twist when `twist` is ``"free"``, follow the stable
    branch from the start (docs/model.md, "Compression tests"), crossing a snap by the jump a
    quasi-static experiment makes. The start state at ``heights[0]`` is the stable equilibrium
    with the twist free that the gradient flow reaches from the uniform state (every module at
    ``heights[0]/N``, at the deepest twist of a grid of 361); with ``"locked"`` the top twist
    then stays at its start value. Two compiled programs, shared by both fixtures;
    differentiable in the design (`ch`'s arrays) and in `heights` wherever the path is smooth
    (implicit differentiation of every equilibrium); `vmap` it over designs.

    **Arguments:**

    - `ch`: a `Chain` with uniform trusses in each module (any ``N``; contact included).
    - `heights`: ``(K,)`` top-panel heights in stress-free module heights, strictly monotone,
      in ``(0, 2N]``, ``K >= 2`` (decreasing: compression).
    - `twist`: ``"free"`` (default: no torque on the top panel) or ``"locked"`` (its twist held
      at the start value).

    **Returns:** a `CompressionPath`. Raises `ValueError`/`TypeError` naming a bad argument.
    """
    check_chain(ch)
    check_twist(twist)
    heights = check_heights(heights, ch.num_modules, jnp.result_type(ch.R0))
    return trace_path(ch, jnp.asarray(twist == "locked"), heights)
