"""Pseudo-arc-length continuation of one branch of the equilibrium curve, batched over
branches: tangent predictor, Newton corrector (optimistix) on the hyperplane normal to the
tangent, adaptive step, exact landing on contact kinks and on the ends of the height range,
limit points of the control located by bisection on the way, and the stop at the first branch
point, bracketed by bisection too (docs/model.md, "Equilibrium paths").

One loop over `_Phase`, so that a single corrector and a single evaluation serve every step,
bisection and kink of the compiled program.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from .._types import Array, Bool, Float, Int
from ._system import (
    AUTO,
    OFF,
    ON,
    Problem,
    eigen_tolerance,
    energy,
    fold_tests,
    local,
    module_coords,
    residual,
    switching,
    tangent,
    unstable_counts,
)

# Why a branch ended (`Piece.status`).
RUNNING, BOUNDARY, BRANCH, KINK, CLOSED, FULL, FAILED = range(7)
STATUS_NAMES = ("running", "boundary", "branch point", "branch point at a contact kink",
                "closed", "point limit", "step below minimum")
# Point flags (bits of the table's flags column).
KINKED, SINGULAR, FOLD = 1, 2, 4
BISECTIONS = 44  # of a fold's step: to round-off
BRANCH_BISECTIONS = 16  # of a branch point's step: the corrector stays well conditioned
_NEWTON_STEPS = 16


class _Phase(eqx.Enumeration):
    """What one iteration of `_trace_one` does."""

    start = "evaluate the first point"
    step = "step to the next point"
    kink = "evaluate the leaving side of a contact kink just landed on"
    fold = "bisect on the control's fold test within the last step"
    branch = "bisect on the crossing eigenvalue within the last step"
    finish = "evaluate the branch point between the bracket's ends"
    done = "the branch has ended"


class Settings(eqx.Module):
    """Step control and the box of a continuation (arc length in the metric of
    `Problem.weights`): `ds_max`, `ds_min` the largest and smallest step, `lo`, `hi` the range of
    top heights, `h_max` the largest module height magnitude, `control` 0 (height) or 1
    (force): whose folds are located."""

    ds_max: Float[Array, ""]
    ds_min: Float[Array, ""]
    lo: Float[Array, ""]
    hi: Float[Array, ""]
    h_max: Float[Array, ""]
    control: Int[Array, ""]


def kink_tolerance(dtype) -> float:
    """Switching functions this close to zero at a point landed on a kink are on it too (the
    curve crosses their kinks there as well: a branch point on the kink)."""
    return 1e-8 if dtype == jnp.float64 else 1e-3


def tolerances(dtype) -> tuple[float, float]:
    """``(atol, rtol)`` of the corrector: residual and step size of a converged Newton
    iteration."""
    return (1e-12, 1e-11) if dtype == jnp.float64 else (1e-5, 1e-5)


def correct(p: Problem, y_pred, c, b):
    """Newton's method (optimistix) on ``r(y) = 0``, ``c · y = b`` from `y_pred`. **Returns**
    ``(y, converged, steps)``."""
    atol, rtol = tolerances(y_pred.dtype)

    def fn(y, _):
        return jnp.concatenate([residual(p, y), jnp.reshape(c @ y - b, (1,))])

    sol = optx.root_find(fn, optx.Newton(rtol=rtol, atol=atol), y_pred, max_steps=_NEWTON_STEPS,
                         throw=False)
    y = sol.value
    ok = (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(y))
    return y, ok, sol.stats["num_steps"]


class Evaluation(eqx.Module):
    """A point's quantities on one side (`evaluate`): `counts` ``(2,)`` unstable directions
    under displacement and force control, `tests` ``(2,)`` ``(dH/ds, dF/ds)``, `tangent`,
    `force`, `energy`, and the displacement control's Hessian's ascending `eigenvalues` and
    `eigenvectors`."""

    counts: Int[Array, " 2"]
    tests: Float[Array, " 2"]
    tangent: Float[Array, " D+1"]
    force: Float[Array, ""]
    energy: Float[Array, ""]
    eigenvalues: Float[Array, " D"]
    eigenvectors: Float[Array, "D D"]


def evaluate(p: Problem, y, pattern, reference) -> Evaluation:
    """The `Evaluation` of `y` with contact `pattern`, its tangent along `reference`."""
    loc = local(p, y, pattern)
    t = tangent(p, loc, reference)
    return Evaluation(counts=unstable_counts(loc), tests=fold_tests(p, loc, t), tangent=t,
                      force=loc.force, energy=energy(p, y, pattern), eigenvalues=loc.eigenvalues,
                      eigenvectors=loc.eigenvectors)


def _oriented(ev: Evaluation, sign) -> Evaluation:
    return dataclasses.replace(ev, tangent=sign * ev.tangent, tests=sign * ev.tests)


def _select(c, a, b):
    return jax.tree_util.tree_map(lambda u, v: jnp.where(c, u, v), a, b)


class Piece(eqx.Module):
    """A traced branch (`trace`): ``P`` rows of `table` (`columns` says which columns hold
    what), `num` of them used, per point: ``y`` ``(D + 1,)``; the counts of unstable
    directions ``(2,)`` and the fold tests ``(2,)`` on the side the branch arrives from and on
    the side it leaves to (different only at a contact kink); the leaving side's tangent
    ``(D + 1,)``; the force and the energy; the flags (bits `KINKED`: on a contact kink,
    `SINGULAR`: a branch point, whose counts leave out its null directions, `FOLD`: a located
    limit point of the control). `status`: why it ended (`STATUS_NAMES`)."""

    table: Float[Array, "P W"]
    num: Int[Array, ""]
    status: Int[Array, ""]


def columns(D1: int) -> dict[str, slice]:
    """The columns of `Piece.table` for ``D + 1 = D1`` coordinates."""
    names = (("y", D1), ("counts_before", 2), ("tests_before", 2), ("counts_after", 2),
             ("tests_after", 2), ("tangent", D1), ("force", 1), ("energy", 1), ("flags", 1))
    out, k = {}, 0
    for name, width in names:
        out[name] = slice(k, k + width)
        k += width
    return out


def _row(y, before: Evaluation, after: Evaluation, flags) -> Float[Array, " W"]:
    dtype = y.dtype
    return jnp.concatenate([
        y, before.counts.astype(dtype), before.tests, after.counts.astype(dtype), after.tests,
        after.tangent, jnp.reshape(before.force, (1,)), jnp.reshape(before.energy, (1,)),
        jnp.reshape(flags, (1,)).astype(dtype)])


def _put(a, i, v, write):
    # A select over the whole (small) array rather than a scatter at a batched index: cheaper
    # to compile under `vmap`.
    hit = (jnp.arange(a.shape[0]) == i) & write
    return jnp.where(hit[:, None], v, a)


def _store(piece: Piece, y, before: Evaluation, after: Evaluation, flags, write) -> Piece:
    return dataclasses.replace(
        piece, table=_put(piece.table, piece.num, _row(y, before, after, flags), write),
        num=piece.num + write.astype(jnp.int32))


def _negative(ev: Evaluation) -> Bool[Array, " D"]:
    return ev.eigenvalues < -eigen_tolerance(ev.eigenvalues)


def _crossings(a: Evaluation, b: Evaluation):
    """Eigenvalues of the displacement control's Hessian that changed sign from `a` to `b`,
    each followed by its eigenvector (the nearest of `a`'s to each of `b`'s). **Returns**
    ``(number, the first such eigenvector of a, whether it was negative there)``: unlike the
    counts, two eigenvalues crossing zero in opposite directions are both seen."""
    D = a.eigenvalues.shape[0]
    overlap = jnp.abs(a.eigenvectors.T @ b.eigenvectors)  # [old, new]
    hot = jnp.arange(D)[:, None] == jnp.argmax(overlap, axis=0)[None, :]
    was = jnp.any(hot & _negative(a)[:, None], axis=0)
    changed = was != _negative(b)
    first = jnp.arange(D) == jnp.argmax(changed)
    old = jnp.any(hot & first[None, :], axis=1)  # the old index of the first change
    return (jnp.sum(changed), a.eigenvectors @ old.astype(a.eigenvectors.dtype),
            jnp.any(old & _negative(a)))


def _followed(ev: Evaluation, u) -> Float[Array, ""]:
    """The eigenvalue of `ev` whose eigenvector is nearest `u`."""
    overlap = jnp.abs(ev.eigenvectors.T @ u)
    return jnp.sum(jnp.where(jnp.arange(overlap.shape[0]) == jnp.argmax(overlap),
                             ev.eigenvalues, 0.0))


def _regular(a: Evaluation, b: Evaluation) -> Bool[Array, ""]:
    """No branch point between two points: as many eigenvalues changed sign as folds of ``H``
    lie between them (one each), and the force control's count changed as its folds say."""
    flips = (jnp.sign(a.tests) != jnp.sign(b.tests)).astype(jnp.int32)
    n, _, _ = _crossings(a, b)
    return (n == flips[0]) & (jnp.abs(b.counts[1] - a.counts[1]) == flips[1])


class _Carry(eqx.Module):
    """The loop state: the `piece` so far; the current point `y` and its leaving side `cur`
    (tangent, counts, tests, eigenpairs), the step `ds` (at most `ds_max`); `fresh` while the
    current point is the branch point the branch leaves (nothing to compare with). A kink
    landed on: the leaving `pattern`, the switching gradient `kink_row` and the side
    `kink_rate` the tangent crossed to, the arriving side `kink_ev`. A bisection within the
    step from ``y`` along its tangent of length `step`: ``lo``, ``hi``, `count`; a fold's: the
    test's `sign` at the start and the step's end still to be stored, `next_y`, `next_ev`,
    `next_flags`, `next_phase`, `next_status`; a branch point's: the crossing eigenvector
    `track`, whether its eigenvalue was negative at the start, `track_neg`, the bracket's ends
    `y_lo`, `y_hi` and that eigenvalue there, `lam_lo`, `lam_hi`."""

    piece: Piece
    phase: _Phase
    y: Float[Array, " D+1"]
    cur: Evaluation
    ds: Float[Array, ""]
    ds_max: Float[Array, ""]
    fresh: Bool[Array, ""]
    start: Float[Array, " D+1"]
    travelled: Float[Array, ""]
    iters: Int[Array, ""]
    pattern: Int[Array, " N"]
    kink_row: Float[Array, " D+1"]
    kink_rate: Float[Array, ""]
    kink_ev: Evaluation
    step: Float[Array, ""]
    lo: Float[Array, ""]
    hi: Float[Array, ""]
    count: Int[Array, ""]
    sign: Float[Array, ""]
    next_y: Float[Array, " D+1"]
    next_ev: Evaluation
    next_flags: Int[Array, ""]
    next_phase: _Phase
    next_status: Int[Array, ""]
    track: Float[Array, " D"]
    track_neg: Bool[Array, ""]
    y_lo: Float[Array, " D+1"]
    y_hi: Float[Array, " D+1"]
    lam_lo: Float[Array, ""]
    lam_hi: Float[Array, ""]


def _body(p: Problem, s: Settings, S, c: _Carry) -> _Carry:
    """One iteration: the phase's point is corrected (a step, a bisection) and evaluated once,
    then the phase's bookkeeping."""
    dtype = c.y.dtype
    N = p.num_modules
    w2 = p.weights**2
    P = c.piece.table.shape[0]
    tiny = 1e3 * jnp.finfo(dtype).eps
    Ph = _Phase
    starting, stepping, kinking = c.phase == Ph.start, c.phase == Ph.step, c.phase == Ph.kink
    folding, branching, finishing = (c.phase == Ph.fold, c.phase == Ph.branch,
                                     c.phase == Ph.finish)
    bisecting = folding | branching
    y, t, ds = c.y, c.cur.tangent, c.ds

    # -- the point of this iteration. A step: it lands exactly on the nearer of a contact kink
    # ahead (a switching function reaching zero along the tangent) and an end of the height
    # range. A bisection: the point at σ of the bracketed step, on the hyperplane normal to it.
    sw = switching(p, y)
    rate = S @ t
    approach = jnp.isfinite(sw) & (sw * rate < 0) & (jnp.abs(sw) > tiny)
    reach = jnp.where(approach, -sw / jnp.where(approach, rate, 1.0), jnp.inf)
    # The nearest kink's module as a one-hot mask (selects compile faster than gathers at a
    # batched index).
    jhot = jnp.arange(N) == jnp.argmin(reach)
    reach_j = jnp.where(jnp.any(approach), jnp.sum(jnp.where(jhot & approach, reach, 0.0)),
                        jnp.inf)
    sw_j = jnp.sum(jnp.where(jhot & jnp.isfinite(sw), sw, 0.0))
    rate_j = jnp.sum(jnp.where(jhot, rate, 0.0))
    S_j = jhot.astype(dtype) @ S
    tH = t[-1]
    to_lo = jnp.where(tH < 0, (s.lo - y[-1]) / jnp.where(tH < 0, tH, 1.0), jnp.inf)
    to_hi = jnp.where(tH > 0, (s.hi - y[-1]) / jnp.where(tH > 0, tH, 1.0), jnp.inf)
    to_box = jnp.minimum(to_lo, to_hi)
    to_box = jnp.where(to_box > 0, to_box, jnp.inf)  # on the boundary and leaving it: inside
    box = stepping & (to_box <= ds) & (to_box <= reach_j)
    surface = stepping & ~box & (reach_j <= ds)
    step = jnp.where(box, to_box, jnp.where(surface, reach_j, ds))
    sigma = 0.5 * (c.lo + c.hi)
    y_pred = y + jnp.where(bisecting, sigma * c.step, step) * t
    e_H = jnp.zeros_like(y).at[-1].set(1.0)
    row = jnp.where(box, e_H, jnp.where(surface, S_j, w2 * t))
    target = jnp.where(box, jnp.where(to_lo <= to_hi, s.lo, s.hi),
                       jnp.where(surface, S_j @ y_pred - (sw_j + step * rate_j), row @ y_pred))
    y_new, conv, iters = correct(p, y_pred, row, target)
    moved = jnp.sqrt(jnp.sum(w2 * (y_new - y_pred) ** 2))
    # The branch point: between the bracket's ends (where the corrector is still well
    # conditioned), where the crossing eigenvalue interpolates to zero.
    lin = jnp.where(jnp.sign(c.lam_lo) != jnp.sign(c.lam_hi),
                    c.lam_lo / jnp.where(c.lam_lo != c.lam_hi, c.lam_lo - c.lam_hi, 1.0), 0.5)
    y_star = c.y_lo + jnp.clip(lin, 0.0, 1.0) * (c.y_hi - c.y_lo)

    # -- the one evaluation: the start, a step's or a bisection's point (its arriving side), a
    # kink's leaving side, or the branch point.
    zeros = jnp.zeros((N,), jnp.int32) + AUTO
    side = jnp.where(sw_j > 0, OFF, ON)
    # Landed on a kink: every module on it (the one aimed at, and any other whose kink the
    # curve crosses there too) is taken on the side it arrives from.
    on_new = (jnp.abs(switching(p, y_new)) <= kink_tolerance(dtype)) | jhot
    sides = jnp.where(sw > 0, OFF, ON)
    at = jnp.where(starting | kinking, y, jnp.where(finishing, y_star, y_new))
    pattern = jnp.where(kinking, c.pattern, jnp.where(surface & on_new, sides, zeros))
    reference = jnp.where(kinking, c.kink_row, jnp.where(stepping, y_new - y, t))
    ev = evaluate(p, at, pattern, reference)
    # A kink's leaving side goes along the side the tangent crossed into.
    ev = _oriented(ev, jnp.where(kinking & (c.kink_row @ ev.tangent * jnp.sign(c.kink_rate)
                                            < 0), -1.0, 1.0))
    piece = c.piece

    # -- kink: the leaving side of the point just stored; two modules on the kink at once, or
    # a change that no fold explains, is a branch point there.
    kink_branch = kinking & ((jnp.sum(jnp.abs(sw) <= kink_tolerance(dtype)) >= 2)
                             | ~_regular(c.kink_ev, ev))
    piece = dataclasses.replace(piece, table=_put(piece.table, piece.num - 1, _row(
        y, c.kink_ev, ev, jnp.asarray(KINKED)), kinking))

    # -- step: accepted where Newton converged near the prediction along a curve that did not
    # bend much (the first step off a branch point must land where its direction says).
    cosine = jnp.sum(w2 * t * ev.tangent)
    bend = ~box & ~surface & (cosine < 0.8) & (step > 10.0 * s.ds_min)
    limit = jnp.where(c.fresh, 0.3, 0.5)
    ok = stepping & conv & (moved <= limit * step + tiny) & (~bend | c.fresh)
    multiple = surface & (jnp.sum(on_new) >= 2)  # a branch point on the kink
    branch = ok & ~c.fresh & ~multiple & ~_regular(c.cur, ev)
    fold = ok & ~c.fresh & ~branch & (jnp.sign(c.cur.tests[s.control])
                                      != jnp.sign(ev.tests[s.control]))
    store_now = ok & ~branch & ~fold
    h, _ = module_coords(p, y_new)
    travelled = c.travelled + jnp.where(ok, step, 0.0)
    closed = ok & (travelled > 4.0 * c.ds_max) & (
        jnp.sqrt(jnp.sum(w2 * (y_new - c.start) ** 2)) < 0.5 * c.ds_max)
    outside = box | jnp.any(jnp.abs(h) > s.h_max)
    step_status = jnp.where(multiple, KINK, jnp.where(outside, BOUNDARY, jnp.where(
        closed, CLOSED, jnp.where(piece.num + 1 >= P, FULL, RUNNING))))
    step_phase = _Phase.where(surface & ~multiple, Ph.kink, _Phase.where(
        step_status == RUNNING, Ph.step, Ph.done))
    failed = stepping & ~ok & ((0.5 * step < s.ds_min) | c.fresh)
    _, u, u_neg = _crossings(c.cur, ev)

    # -- bisection: halve the bracket on the sign of the fold test, or of the crossing
    # eigenvalue (followed by its eigenvector).
    lam = _followed(ev, c.track)
    same = jnp.where(folding, jnp.sign(ev.tests[s.control]) == c.sign,
                     (lam < -eigen_tolerance(ev.eigenvalues)) == c.track_neg)
    to_lo, to_hi = bisecting & same, bisecting & ~same
    count = c.count + bisecting.astype(jnp.int32)
    found_fold = folding & (count >= BISECTIONS)
    bracketed = branching & (count >= BRANCH_BISECTIONS)

    # -- one store of the evaluated point (the start, a step's end, a located point), one of a
    # step's end held back by a fold's bisection.
    flags = jnp.where(starting, jnp.where(c.fresh, SINGULAR, 0), jnp.where(
        found_fold, FOLD, jnp.where(finishing | multiple, SINGULAR, jnp.where(surface, KINKED,
                                                                            0))))
    piece = _store(piece, at, ev, ev, flags, starting | store_now | found_fold | finishing)
    piece = _store(piece, c.next_y, c.next_ev, c.next_ev, c.next_flags, found_fold)

    # -- the next phase and status.
    phase = _Phase.where(
        starting, Ph.step, _Phase.where(
            kinking, _Phase.where(kink_branch, Ph.done, Ph.step), _Phase.where(
                finishing, Ph.done, _Phase.where(
                    bracketed, Ph.finish, _Phase.where(
                        found_fold, c.next_phase, _Phase.where(
                            bisecting, c.phase, _Phase.where(
                                branch, Ph.branch, _Phase.where(
                                    fold, Ph.fold, _Phase.where(
                                        store_now, step_phase, _Phase.where(
                                            failed, Ph.done, c.phase))))))))))
    status = jnp.where(kink_branch, KINK, jnp.where(finishing, BRANCH, jnp.where(
        found_fold, c.next_status, jnp.where(store_now, step_status, jnp.where(
            failed, FAILED, piece.status)))))
    # Step control: grow after an easy correction along a straight curve, shrink after a hard
    # one or a bend; halve after a failure; keep it over a landing.
    easy = (iters <= 3) & (cosine > 0.995)
    hard = (iters >= 6) | (cosine < 0.98)
    factor = jnp.where(easy, 1.5, jnp.where(hard, 0.5, 1.0))
    ds_ok = jnp.where(box | surface, ds, jnp.clip(step * factor, s.ds_min, c.ds_max))
    # The current point moves to the step's end (stored now, or after a fold's bisection).
    moves = store_now | found_fold
    end_y = jnp.where(found_fold, c.next_y, y_new)
    end_ev = _select(found_fold, c.next_ev, ev)
    kinked = surface & ok & ~multiple
    start_ev = _select(c.fresh, dataclasses.replace(ev, tangent=t), ev)
    cur = _select(starting, start_ev, _select(kinking, ev, _select(moves, end_ev, c.cur)))
    new = branch | fold
    return _Carry(
        piece=dataclasses.replace(piece, status=status), phase=phase,
        y=jnp.where(moves, end_y, y), cur=cur,
        ds=jnp.where(stepping, jnp.where(ok, ds_ok, 0.5 * step), ds), ds_max=c.ds_max,
        fresh=c.fresh & ~ok, start=c.start, travelled=travelled, iters=c.iters + 1,
        pattern=jnp.where(kinked, jnp.where(jhot, jnp.where(side == OFF, ON, OFF), zeros),
                          c.pattern),
        kink_row=jnp.where(kinked, S_j, c.kink_row),
        kink_rate=jnp.where(kinked, rate_j, c.kink_rate),
        kink_ev=_select(kinked, ev, c.kink_ev),
        step=jnp.where(new, step, c.step), lo=jnp.where(new, 0.0, jnp.where(to_lo, sigma, c.lo)),
        hi=jnp.where(new, 1.0, jnp.where(to_hi, sigma, c.hi)),
        count=jnp.where(new, 0, count),
        sign=jnp.where(fold, jnp.sign(c.cur.tests[s.control]), c.sign),
        next_y=jnp.where(fold, y_new, c.next_y), next_ev=_select(fold, ev, c.next_ev),
        next_flags=jnp.where(fold, jnp.where(surface, KINKED, 0), c.next_flags),
        next_phase=_Phase.where(fold, step_phase, c.next_phase),
        next_status=jnp.where(fold, step_status, c.next_status),
        track=jnp.where(branch, u, c.track), track_neg=jnp.where(branch, u_neg, c.track_neg),
        y_lo=jnp.where(branch, y, jnp.where(to_lo & branching, y_new, c.y_lo)),
        y_hi=jnp.where(branch | (to_hi & branching), y_new, c.y_hi),
        lam_lo=jnp.where(branch, _followed(c.cur, u), jnp.where(to_lo & branching, lam,
                                                                 c.lam_lo)),
        lam_hi=jnp.where(branch, _followed(ev, u), jnp.where(to_hi & branching, lam,
                                                              c.lam_hi)))


def _empty(P: int, D1: int, dtype) -> Piece:
    W = sum(sl.stop - sl.start for sl in columns(D1).values())
    return Piece(table=jnp.zeros((P, W), dtype), num=jnp.asarray(0, jnp.int32),
                 status=jnp.asarray(RUNNING, jnp.int32))


def _trace_one(p: Problem, s: Settings, y0, t0, ds0, ds_max, from_branch, active,
               num_points: int, max_iters) -> Piece:
    dtype = y0.dtype
    N = p.num_modules
    D1 = y0.shape[0]
    S = jax.jacfwd(lambda v: switching(p, v))(y0)  # linear in y
    S = jnp.where(jnp.isfinite(S), S, 0.0)
    blank = Evaluation(counts=jnp.zeros((2,), jnp.int32), tests=jnp.zeros((2,), dtype),
                       tangent=t0, force=jnp.zeros((), dtype), energy=jnp.zeros((), dtype),
                       eigenvalues=jnp.zeros((D1 - 1,), dtype),
                       eigenvectors=jnp.eye(D1 - 1, dtype=dtype))
    zero = jnp.zeros((), dtype)
    carry = _Carry(
        piece=dataclasses.replace(_empty(num_points, D1, dtype),
                                  status=jnp.where(active, RUNNING, FAILED)),
        phase=_Phase.where(active, _Phase.start, _Phase.done), y=y0, cur=blank, ds=ds0,
        ds_max=jnp.minimum(ds_max, s.ds_max), fresh=from_branch, start=y0, travelled=zero,
        iters=jnp.asarray(0, jnp.int32), pattern=jnp.zeros((N,), jnp.int32),
        kink_row=jnp.zeros_like(y0), kink_rate=zero, kink_ev=blank, step=zero, lo=zero,
        hi=jnp.ones((), dtype), count=jnp.asarray(0, jnp.int32), sign=jnp.ones((), dtype),
        next_y=y0, next_ev=blank, next_flags=jnp.asarray(0, jnp.int32), next_phase=_Phase.step,
        next_status=jnp.asarray(RUNNING, jnp.int32), track=jnp.zeros((D1 - 1,), dtype),
        track_neg=jnp.asarray(False), y_lo=y0, y_hi=y0, lam_lo=zero, lam_hi=zero)

    def cond(c):
        return (c.phase != _Phase.done) & (c.iters < max_iters)

    c = jax.lax.while_loop(cond, lambda c: _body(p, s, S, c), carry)
    return dataclasses.replace(c.piece, status=jnp.where(c.piece.status == RUNNING, FULL,
                                                         c.piece.status))


@eqx.filter_jit
def trace(p: Problem, s: Settings, y0, t0, ds0, ds_max, from_branch, num_points: int) -> Piece:
    """Trace one branch from `y0` along the direction `t0` (unit in the arc-length metric) with
    first step `ds0` and steps up to `ds_max` (and `Settings.ds_max`); where `from_branch`,
    `y0` is a branch point and the first step must land where `t0` says (else the branch
    fails at once). At most `num_points` points. One compiled program serves every branch of
    a chain's diagram (the loop runs unbatched: a batch would turn each of its branches into
    selects, compiling twice as long for little gain at these sizes)."""
    max_iters = jnp.asarray(12 * num_points, jnp.int32)
    return _trace_one(p, s, y0, t0, ds0, ds_max, from_branch, jnp.asarray(True), num_points,
                      max_iters)
