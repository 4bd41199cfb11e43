"""Quasi-static compression tests (docs/model.md, "Quasi-static analysis", "Compression tests").

A press holds the top panel of a chain (one module or several) at a prescribed height ``H``
(displacement control) and moves it from a start height to a stop height slowly enough that the
chain is in static equilibrium at every height: every free coordinate sits at a **stable**
equilibrium of the potential energy ``U`` (strain + contact). Free are the heights and twists of
the inner panels, and the top panel's twist unless the fixture locks it (`TWIST_FIXTURES`):

- ``"free"``: the top panel turns freely (zero torque about ``E3``);
- ``"locked"``: the top panel's twist relative to the base is held at its value in the
  free-twist equilibrium at the start height (``Σ_j χ_j δ0_j`` when the test starts at the
  stress-free height ``H = N``): the press grips the panel once the chain sits in it and never
  lets it turn.

At every prescribed height the test reports the axial force ``F = -∂U/∂H`` and the torque
``τ = -∂U/∂γ_N`` of the chain on the top panel (``F > 0`` pushes the panel up: the press pushes
down with ``F``; units ``k_a h0`` and ``k_a h0²``), the stored energy ``U``, the tangent stiffness
``k_t = -dF/dH``, every module's height and twist; and the events along the path:

- **snaps** (displacement control): the stable branch the chain follows ends (a limit point of
  ``H``, or a loss of stability at a bifurcation) and the chain jumps, at that top height, to
  another stable state: module heights and the force jump, and strain energy is released;
- **bifurcations** without a jump: the branch loses stability but the new stable branch starts
  from the same state (a chain of equal modules that localises continuously);
- **limit points of the force** (force control): local maxima of ``F`` (**snap-through**: a press
  that prescribed the force would see the chain snap towards smaller heights there) and local
  minima (**snap-back**: on unloading the chain snaps back towards larger heights);
- **force-free states**: zeros of ``F``, the equilibria of the unloaded chain met on the path
  (stable where ``k_t > 0``).

**Continuation.** Natural-parameter continuation in ``H``: a tangent predictor and a Newton
corrector, accepted only where the corrected state is a stable equilibrium (positive definite
Hessian over the free coordinates) close to the prediction. Where it is not, the end of the branch
is located by bisection with the same continuation, and the chain's new state is the end of the
gradient flow ``ẋ = -∇U`` (the overdamped motion) from the branch's last state with the top at the
new height; that new branch is then followed back to the end height, so that both states of a
snap are known at the same height. Where the flow would leave a symmetric saddle by round-off
(equal modules: which one goes is a tie), it is stepped off deliberately, shortening the lowest
module that takes part (the bottom one for equal modules). This follows the stable branch as a
quasi-static experiment does, crossing a limit point by the jump the experiment makes, where an
arc-length method would trace the unstable branch instead. Limit points and force-free states
come from cubic Hermite interpolation of ``F`` with its exact derivative ``-k_t`` along the
path, and the work of the press from the matching quadrature (trapezoid with the end-derivative
correction; a square-root fit next to a limit point of ``H``), so that
``U(H) - U(H_start) = W(H) - Q(H)``, ``Q`` the energy the snaps released.

**Coordinates** (axial model, uniform trusses): ``x = (z_1 … z_{N-1}, γ_1 … γ_N)``, the inner
panels' heights and every free panel's absolute twist (radians); the top height ``z_N = H`` is the
control. Angles are **radians** here (the CLI speaks degrees). `compression_path` is jitted and
differentiable in the design where the path is smooth (implicit differentiation of every
equilibrium); `compression_test` adds the events (concrete arrays, not jittable).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._types import Array, Bool, Float, Int
from .energy import axial_potential_energy, module_energy
from .geometry import Chain

TWIST_FIXTURES = ("free", "locked")
LIMIT_KINDS = {1: "snap-through", -1: "snap-back"}
EVENT_KINDS = ("none", "snap", "bifurcation")  # `CompressionPath.event` codes 0, 1, 2
MAX_HEIGHT_PER_MODULE = 2.0  # top heights are accepted in (0, 2N]

_NEWTON_ITER = 12
_DESCENT_ITER = 400
_BISECT_ITER = 52
_BACK_ITER = 40
_STEP_OFF = 1e-2  # h0: the deliberate step off a symmetric saddle


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------


class EquilibriumPoints(eqx.Module):
    """Equilibria of a compression test, one per top height (the path's own points, or the two
    ends of its events). Shapes ``(K,)`` or ``(K, N)`` (``N`` modules); forces in ``k_a h0``,
    torques and energies in ``k_a h0²``, heights in ``h0``, twists in **radians**.

    **Fields:**

    - `height`: top-panel height ``H``.
    - `force`: axial force of the chain on the top panel, ``F = -∂U/∂H`` (``> 0``: it pushes the
      panel up; the press pushes down).
    - `stiffness`: tangent stiffness ``k_t = -dF/dH`` along the branch (``> 0``: it resists
      compression; ``< 0``: negative stiffness, unstable under force control).
    - `torque`: torque of the chain on the top panel about ``E3``, ``τ = -∂U/∂γ_N`` (zero with
      the twist free; the locked fixture holds ``-τ``).
    - `energy`: stored potential energy ``U`` (strain + contact).
    - `module_heights`, `module_twists`: ``(K, N)`` heights ``h_j`` and relative twists ``φ_j``,
      bottom first.
    - `module_height_rates`: ``(K, N)`` ``dh_j/dH`` along the branch.
    - `top_twist`: absolute twist of the top panel ``γ_N``.
    - `coords`: ``(K, 2N-1)`` the free coordinates ``(z_1 … z_{N-1}, γ_1 … γ_N)``.
    - `min_eigenvalue`: least eigenvalue of the Hessian over the free coordinates (``> 0``:
      stable; ``inf`` where nothing is free: one module with its twist locked).
    - `ok`: a converged, stable equilibrium.
    """

    height: Float[Array, " K"]
    force: Float[Array, " K"]
    stiffness: Float[Array, " K"]
    torque: Float[Array, " K"]
    energy: Float[Array, " K"]
    module_heights: Float[Array, "K N"]
    module_twists: Float[Array, "K N"]
    module_height_rates: Float[Array, "K N"]
    top_twist: Float[Array, " K"]
    coords: Float[Array, "K D"]
    min_eigenvalue: Float[Array, " K"]
    ok: Bool[Array, " K"]


class CompressionPath(eqx.Module):
    """The equilibrium path of a compression test at ``K`` prescribed top heights
    (`compression_path`).

    **Fields:**

    - `points`: `EquilibriumPoints` at the prescribed heights, the path itself (also reachable
      as attributes: ``path.force`` is ``path.points.force``, and so on).
    - `event`: ``(K,)`` what happened between points ``i - 1`` and ``i`` (`EVENT_KINDS`): 0
      nothing, 1 a snap, 2 a bifurcation without a jump.
    - `tie`: ``(K,)`` bool: that event was a tie between alike modules in the same state (which
      one goes is then chosen: the lowest).
    - `before`, `after`: `EquilibriumPoints` ``(K,)``: where `event` is not 0, the last state
      of the old branch (at the end height, located by bisection) and the first of the new one
      (followed back to the end height); elsewhere copies of the path's points.
    - `inverted`: ``(K,)`` bool: some module height is ``≤ 0`` (through the flat state).
    - `locked`: bool scalar, the twist fixture (``True``: ``"locked"``).
    """

    points: EquilibriumPoints
    event: Int[Array, " K"]
    tie: Bool[Array, " K"]
    before: EquilibriumPoints
    after: EquilibriumPoints
    inverted: Bool[Array, " K"]
    locked: Bool[Array, ""]

    def __getattr__(self, name):
        # Convenience: the path's own points' fields.
        if name in EquilibriumPoints.__dataclass_fields__:
            return getattr(self.points, name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def __repr__(self) -> str:
        h, f = np.asarray(self.points.height), np.asarray(self.points.force)
        if h.ndim != 1:
            return f"CompressionPath(batched, height shape {h.shape})"
        ev = np.asarray(self.event)
        return (f"CompressionPath({h.size} top heights {h[0]:.4g} -> {h[-1]:.4g} h0, "
                f"{self.points.module_heights.shape[-1]} module(s), twist "
                f"{'locked' if bool(self.locked) else 'free'}, force {np.nanmin(f):.4g} .. "
                f"{np.nanmax(f):.4g} k_a h0, {int(np.sum(ev == 1))} snap(s), ok "
                f"{int(np.sum(np.asarray(self.points.ok)))}/{h.size})")


class Snaps(eqx.Module):
    """Snaps under displacement control: where the followed stable branch ends and the chain
    jumps, at that top height, to another stable state (``S`` of them, concrete, in path order).

    **Fields:** `height` ``(S,)`` (``h0``); `force_before`, `force_after` ``(S,)`` (``k_a h0``);
    `energy_released` ``(S,)`` (``U_before - U_after``, ``k_a h0²``: dissipated by the snap);
    `module` ``(S,)``, 0-based: the module whose height changes most in the direction of the test
    (shortens most while compressing, lengthens most while extending); `module_heights_before`,
    `module_heights_after`, `module_twists_before`, `module_twists_after` ``(S, N)``; `interval`
    ``(S,)``: the snap lies between path points ``interval - 1`` and ``interval``.
    """

    height: Float[Array, " S"]
    force_before: Float[Array, " S"]
    force_after: Float[Array, " S"]
    energy_released: Float[Array, " S"]
    module: Int[Array, " S"]
    module_heights_before: Float[Array, "S N"]
    module_heights_after: Float[Array, "S N"]
    module_twists_before: Float[Array, "S N"]
    module_twists_after: Float[Array, "S N"]
    interval: Int[Array, " S"]


class LimitPoints(eqx.Module):
    """Limit points of the force along the path: the snap points under force control (``L`` of
    them, concrete, in path order).

    **Fields:** `height`, `force` ``(L,)``; `kind` ``(L,)``: ``+1`` a local maximum of ``F``
    (snap-through), ``-1`` a local minimum (snap-back) (`LIMIT_KINDS`); `module` ``(L,)``,
    0-based: the module whose height moves fastest with ``H`` there (the one whose own stiffness
    vanishes).
    """

    height: Float[Array, " L"]
    force: Float[Array, " L"]
    kind: Int[Array, " L"]
    module: Int[Array, " L"]


class ForceFreeStates(eqx.Module):
    """Zeros of the force along the path: equilibria of the chain with the press taken away (the
    top twist as the fixture holds it). **Fields:** `height`, `energy` ``(Z,)``; `stable`
    ``(Z,)`` bool (tangent stiffness ``k_t > 0``)."""

    height: Float[Array, " Z"]
    energy: Float[Array, " Z"]
    stable: Bool[Array, " Z"]


class CompressionTest(eqx.Module):
    """A quasi-static compression test with its events (`compression_test`).

    **Fields:**

    - `path`: the `CompressionPath` at the prescribed heights.
    - `snaps`: `Snaps` under displacement control.
    - `limit_points`: `LimitPoints` of the force (snap-through and snap-back under force
      control).
    - `force_free`: `ForceFreeStates` met on the path.
    - `bifurcations`: ``(B,)`` top heights where the followed branch lost stability without a
      jump (``h0``).
    - `work`: ``(K,)`` work done on the chain by the press from the start, ``W = -∫ F dH``
      (``k_a h0²``; Hermite quadrature on each smooth piece, snaps resolved).
    - `released`: ``(K,)`` strain energy released by the snaps since the start (``k_a h0²``);
      ``energy - energy[0] = work - released``.
    - `twist`: static, the fixture (`TWIST_FIXTURES`).
    """

    path: CompressionPath
    snaps: Snaps
    limit_points: LimitPoints
    force_free: ForceFreeStates
    bifurcations: Float[Array, " B"]
    work: Float[Array, " K"]
    released: Float[Array, " K"]
    twist: str = eqx.field(static=True)

    def __repr__(self) -> str:
        p = self.path.points
        h = np.asarray(p.height)
        lines = [f"CompressionTest: {p.module_heights.shape[-1]} module(s), twist {self.twist}, "
                 f"top height {h[0]:.4g} -> {h[-1]:.4g} h0 ({h.size} points, ok "
                 f"{int(np.sum(np.asarray(p.ok)))}/{h.size}); forces in k_a h0"]
        s = self.snaps
        for hs, fb, fa, m in zip(np.asarray(s.height), np.asarray(s.force_before),
                                 np.asarray(s.force_after), np.asarray(s.module)):
            lines.append(f"  snap (displacement control) at H = {hs:.6g}: module {m + 1}, "
                         f"force {fb:.6g} -> {fa:.6g}")
        for hb in np.asarray(self.bifurcations):
            lines.append(f"  bifurcation without a jump at H = {hb:.6g}")
        lp = self.limit_points
        for hl, fl, k, m in zip(np.asarray(lp.height), np.asarray(lp.force), np.asarray(lp.kind),
                                np.asarray(lp.module)):
            lines.append(f"  {LIMIT_KINDS[int(k)]} (force control) at H = {hl:.6g}: module "
                         f"{m + 1}, force {fl:.6g}")
        for hz, st in zip(np.asarray(self.force_free.height), np.asarray(self.force_free.stable)):
            lines.append(f"  force-free state at H = {hz:.6g} ({'stable' if st else 'unstable'})")
        return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# Energy in the free coordinates
# --------------------------------------------------------------------------------------------


def _pose(x, H, N: int):
    dtype = x.dtype
    z = jnp.concatenate([jnp.zeros((1,), dtype), x[: N - 1], jnp.reshape(H, (1,)).astype(dtype)])
    g = jnp.concatenate([jnp.zeros((1,), dtype), x[N - 1:]])
    return z, g


def _mask(N: int, locked, dtype):
    """1 for a free coordinate, 0 for the held top twist."""
    return jnp.ones((2 * N - 1,), dtype).at[-1].set(jnp.where(locked, 0.0, 1.0).astype(dtype))


def _tolerances(dtype) -> dict:
    eps = float(jnp.finfo(dtype).eps)
    f64 = dtype == jnp.float64
    return dict(eps=eps, gtol=1e-11 if f64 else 2e-5, xtol=1e-10 if f64 else 1e-5,
                jump=1e-3 if f64 else 1e-2, tie=1e-2, null=1e-6 if f64 else 1e-3)


def _system(ch: Chain, mask, x, H) -> dict:
    """Energy, masked gradient ``g``, masked Hessian ``K`` (a held coordinate gets an identity row
    scaled past every free eigenvalue), ``∂²U/∂x∂H`` (masked), ``∂U/∂H``, ``∂²U/∂H²`` and the full
    gradient in ``x``, from one forward-over-reverse pass."""
    xh = jnp.concatenate([x, jnp.reshape(H, (1,)).astype(x.dtype)])

    def value_and_grad(v):
        value, grad = jax.value_and_grad(
            lambda u: axial_potential_energy(ch, *_pose(u[:-1], u[-1], ch.num_modules)))(v)
        return grad, (value, grad)

    hess, (value, grad) = jax.jacfwd(value_and_grad, has_aux=True)(xh)
    Kxx = hess[:-1, :-1]
    bound = 2.0 * (1.0 + jnp.max(jnp.sum(jnp.abs(Kxx), axis=1)))  # Gershgorin
    K = mask[:, None] * Kxx * mask[None, :] + jnp.diag((1.0 - mask) * bound)
    return dict(energy=value, g=grad[:-1] * mask, K=K, KxH=hess[:-1, -1] * mask, UH=grad[-1],
                UHH=hess[-1, -1], grad=grad[:-1])


def _least_free_eigenvalue(lam, mask):
    # Held coordinates carry the Gershgorin bound, above every free eigenvalue.
    return jnp.where(jnp.sum(mask) > 0, lam[0], jnp.inf)


def _is_stable(sys, lam, mask, tol):
    """Gradient below ``gtol`` and least free eigenvalue above round-off."""
    gmax = jnp.max(jnp.abs(sys["g"]), initial=0.0)
    lam_tol = 100.0 * tol["eps"] * (1.0 + jnp.max(jnp.abs(sys["K"])) * sys["K"].shape[0])
    return ((gmax <= tol["gtol"]) & (_least_free_eigenvalue(lam, mask) > lam_tol)
            & jnp.isfinite(sys["energy"]))


def _tangent_of(sys):
    return -jnp.linalg.solve(sys["K"], sys["KxH"])


# --------------------------------------------------------------------------------------------
# Solvers
# --------------------------------------------------------------------------------------------


def _zeros_like_system(ch: Chain, mask, x, H) -> dict:
    # A placeholder of the right structure for loop carries (shapes only, nothing compiled).
    shapes = jax.eval_shape(lambda: _system(ch, mask, x, H))
    return jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), shapes)


def _newton(ch: Chain, mask, x, H, tol):
    """Pure Newton on the masked gradient (fixed iterations, steps capped at 0.25).
    **Returns** ``(x, stable, tangent)``: whether the end is a stable equilibrium, and
    ``dx/dH`` there."""

    def body(i, c):
        x, _ = c
        sys = _system(ch, mask, x, H)
        dx = -jnp.linalg.solve(sys["K"], sys["g"])
        size = jnp.max(jnp.abs(dx))
        dx = jnp.where(size > 0.25, dx * 0.25 / size, dx)
        # The last pass only evaluates: its system is the final state's.
        step = (i < _NEWTON_ITER) & jnp.all(jnp.isfinite(dx))
        return jnp.where(step, x + dx, x), sys

    x, sys = jax.lax.fori_loop(0, _NEWTON_ITER + 1, body,
                               (x, _zeros_like_system(ch, mask, x, H)))
    stable = _is_stable(sys, jnp.linalg.eigvalsh(sys["K"]), mask, tol) & jnp.all(jnp.isfinite(x))
    return x, stable, _tangent_of(sys)


def _continue(ch: Chain, mask, x, t, H_from, H_to, tol):
    """Predict along the tangent ``t`` from ``(x, H_from)`` to ``H_to`` and correct. **Returns**
    ``(x, accepted, tangent)``: accepted when the correction is a stable equilibrium within
    ``0.1 + 10 |ΔH|`` of the prediction (a far one is another branch)."""
    x_pred = x + t * (H_to - H_from)
    x_new, stable, t_new = _newton(ch, mask, x_pred, H_to, tol)
    close = jnp.max(jnp.abs(x_new - x_pred)) <= 0.1 + 10.0 * jnp.abs(H_to - H_from)
    return x_new, stable & close, t_new


def _step_off(ch: Chain, mask, null, vec):
    """The direction to leave a saddle by, largest entry 1: the projection onto the eigenvectors
    ``vec[:, null]`` (the unstable or null ones) of "shorten module ``k``, lengthen the others
    equally" for the lowest ``k`` with a sizeable projection; failing that (one module: the
    heights are held) the least eigenvector, its largest entry positive."""
    N = ch.num_modules
    dtype = vec.dtype
    V = vec * null.astype(dtype)[None, :] * mask[:, None]
    v0 = vec[:, 0] * mask
    v0 = v0 * jnp.sign(v0[jnp.argmax(jnp.abs(v0))])
    best = v0
    if N >= 2:
        dh = jnp.full((N, N), 1.0 / (N - 1), dtype) - jnp.eye(N, dtype=dtype) * N / (N - 1)
        D = jnp.concatenate([jnp.cumsum(dh, axis=1)[:, : N - 1], jnp.zeros((N, N), dtype)],
                            axis=1)
        P = (V @ (V.T @ D.T)).T  # (N, 2N-1) projections
        size = jnp.linalg.norm(P, axis=1) / jnp.linalg.norm(D, axis=1)
        k = jnp.argmax(size > 0.1)
        best = jnp.where(size[k] > 0.1, P[k], v0)
    return best / jnp.maximum(jnp.max(jnp.abs(best)), jnp.finfo(dtype).tiny)


def _equal_pair(ch: Chain, x, H, tol):
    """Whether two modules are alike and in the same state (height and twist, mirrored for
    opposite chiralities, within ``tol["jump"]``): the symmetry that makes a tie."""
    N = ch.num_modules
    if N < 2:
        return jnp.asarray(False)
    z, g = _pose(x, H, N)
    h, chi = jnp.diff(z), ch.chirality_array.astype(x.dtype)
    phi = chi * jnp.diff(g)
    kv, kd = jnp.sum(ch.k_vertical, axis=1), jnp.sum(ch.k_diagonal, axis=1)
    params = jnp.stack([ch.delta0, ch.r_k, kv, kd], axis=1)
    alike = jnp.all(params[:, None] == params[None, :], axis=-1)
    same = ((jnp.abs(h[:, None] - h[None, :]) <= tol["jump"])
            & (ch.R0 * jnp.abs(phi[:, None] - phi[None, :]) <= tol["jump"]))
    return jnp.any(alike & same & ~jnp.eye(N, dtype=bool))


def _robust(ch: Chain, mask, x0, H, tol):
    """A stable equilibrium at ``H`` in the basin of ``x0`` under the gradient flow
    ``ẋ = -∇U``: backward-Euler steps ``-(K + μ I)⁻¹ ∇U`` with ``μ = 1/τ`` (raised where needed
    to keep ``K + μ I`` positive definite), ``τ`` grown by 25 % after a step that lowers the
    energy and quartered otherwise. Small ``τ`` at first keeps the descent on the flow, so that
    it ends in the basin ``x0`` lies in; large ``τ`` later makes it Newton's method. Should it
    stop on a saddle, it restarts from there stepped off (`_step_off`), then the other way.
    **Returns** ``(x, stable, tangent)``."""
    eye = jnp.eye(x0.shape[0], dtype=x0.dtype)

    def cond(c):
        return (c["attempt"] <= 2) & ~c["done"]

    def value_and_grad(x):
        value, grad = jax.value_and_grad(
            lambda u: axial_potential_energy(ch, *_pose(u, H, ch.num_modules)))(x)
        return value, grad * mask

    def body(c):
        x, tau = c["x"], c["tau"]
        sys = _system(ch, mask, x, H)
        lam, vec = jnp.linalg.eigh(sys["K"])
        stable = _is_stable(sys, lam, mask, tol)
        converged = jnp.max(jnp.abs(sys["g"]), initial=0.0) <= tol["gtol"]
        stuck = ~stable & (converged | (c["it"] >= _DESCENT_ITER))
        first_end = stuck & (c["attempt"] == 0)
        saddle = jnp.where(first_end, x, c["saddle"])
        unstable = (lam < 0) | (jnp.arange(lam.shape[0]) == 0)
        away = jnp.where(first_end, _step_off(ch, mask, unstable, vec), c["away"])
        restart = saddle + _STEP_OFF * jnp.where(c["attempt"] == 0, 1.0, -1.0) * away
        # Once stable, pure Newton steps polish the state (up to 5, or to a step below xtol).
        newton = jnp.linalg.solve(sys["K"], sys["g"])
        polished = stable & ((jnp.max(jnp.abs(newton), initial=0.0) <= tol["xtol"])
                             | (c["polish"] >= 5))
        mu = jnp.maximum(1.0 / tau, -2.0 * lam[0])
        x_flow = x - jnp.linalg.solve(sys["K"] + mu * eye, sys["g"])
        x_new = jnp.where(stuck, restart, jnp.where(stable, x - newton, x_flow))
        e, (e_new, g_new) = sys["energy"], value_and_grad(x_new)
        # Near the minimum a Newton step changes U by less than its last digit: accept a step
        # within rounding of the energy as long as the gradient shrinks.
        close = (e_new <= e + 10 * tol["eps"] * (1.0 + jnp.abs(e))) & (
            jnp.max(jnp.abs(g_new), initial=0.0) < jnp.max(jnp.abs(sys["g"]), initial=0.0))
        fine = jnp.isfinite(e_new) & jnp.all(jnp.isfinite(x_new))
        better = ((fine & ((e_new <= e) | close | stable)) | stuck) & ~polished
        # Once polished, x stays and `sys` is its system.
        return dict(
            sys=sys, x=jnp.where(better, x_new, x),
            tau=jnp.where(stuck, 0.1, jnp.where(better, jnp.minimum(1.25 * tau, 1e12), 0.25 * tau)),
            it=jnp.where(stuck, 0, c["it"] + 1), attempt=c["attempt"] + stuck, saddle=saddle,
            away=away, polish=c["polish"] + stable, done=polished)

    init = dict(sys=_zeros_like_system(ch, mask, x0, H), x=x0, tau=jnp.asarray(0.1, x0.dtype),
                it=jnp.asarray(0), attempt=jnp.asarray(0), saddle=x0, away=jnp.zeros_like(x0),
                polish=jnp.asarray(0), done=jnp.asarray(False))
    c = jax.lax.while_loop(cond, body, init)
    # A failed descent ends on its first saddle; its tangent is then not needed (nor right).
    return jnp.where(c["done"], c["x"], c["saddle"]), c["done"], _tangent_of(c["sys"])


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
    (zx, gx), (zy, gy) = _pose(x, H_x, N), _pose(y, H_y, N)
    return jnp.maximum(jnp.max(jnp.abs(jnp.diff(zx) - jnp.diff(zy))),
                       ch.R0 * jnp.max(jnp.abs(jnp.diff(gx) - jnp.diff(gy))))


# Phases of `_step`.
_STEP, _BISECT, _FLOW, _BACK, _REFLOW, _DONE = range(6)


def _step(ch: Chain, mask, x, t, H_prev, H, first, tol):
    """One point of the path: the branch through ``(x, H_prev)`` (tangent ``t``) continued to
    ``H``. Where it is no stable equilibrium there: its end ``H_s`` is located by bisection, the
    chain flows (`_robust`) from the branch's last state to its new state just past ``H_s``
    (``10⁻³`` of the step further), the new branch is followed back to ``H_s``, and a second
    flow takes the chain on to ``H``. After a tie (`_equal_pair`) the chain, stepped off, flows
    at ``H`` at once, and the new branch is followed back to ``H_s``. One event is recorded per
    interval: should the new branch end too before ``H``, a finer grid of heights separates the
    two. For the first point (``first``) only the flow, at ``H``, from the start guess ``x``.

    One loop of phases (`_STEP` … `_DONE`), so that a single corrector serves every
    continuation and a single descent both flows. **Returns** ``(x_new, ok, tangent, event,
    tie, end height, end state, back height, back state)``."""
    dtype = x.dtype
    past = 1e-3 * (H - H_prev)

    def continuation(c):
        phase = c["phase"]
        target = jnp.where(phase == _BISECT, 0.5 * (c["lo"] + c["hi"]), jnp.where(
            phase == _BACK, c["Ha"] + (c["end"] - c["Ha"]) * c["f"], H))
        xc, good, tc = _continue(ch, mask, c["xa"], c["ta"], c["Ha"], target, tol)
        count = c["count"] + 1
        moved = good & ((phase == _BISECT) | (phase == _BACK))
        new = dict(c, count=count,
                   xa=jnp.where(moved, xc, c["xa"]), ta=jnp.where(moved, tc, c["ta"]),
                   Ha=jnp.where(moved, target, c["Ha"]))
        arrived = good & (phase == _STEP)
        new["x_new"] = jnp.where(arrived, xc, c["x_new"])
        new["t_new"] = jnp.where(arrived, tc, c["t_new"])
        new["ok"] = c["ok"] | arrived
        new["stepped"] = (phase == _STEP) & good
        new["lo"] = jnp.where((phase == _BISECT) & good, target, c["lo"])
        new["hi"] = jnp.where((phase == _BISECT) & ~good, target, c["hi"])
        new["f"] = jnp.where((phase == _BACK) & ~good, 0.5 * c["f"], c["f"])
        bisected = (phase == _BISECT) & (count >= _BISECT_ITER)
        # The branch went on to H after all (the corrector had failed by chance): no event.
        reached = bisected & (new["hi"] == H)
        new["end"] = jnp.where(bisected, new["lo"], c["end"])
        new["reached"] = reached
        new["x_new"] = jnp.where(reached, new["xa"], new["x_new"])
        new["t_new"] = jnp.where(reached, new["ta"], new["t_new"])
        new["ok"] = new["ok"] | reached
        back_done = (phase == _BACK) & ((count >= _BACK_ITER) | (new["Ha"] == c["end"]))
        new["phase"] = jnp.select(
            [phase == _STEP, bisected, back_done],
            [jnp.where(good, _DONE, _BISECT), jnp.where(reached, _DONE, _FLOW),
             jnp.where(c["tie"], _DONE, _REFLOW)], phase)
        new["count"] = jnp.where(new["phase"] != phase, 0, count)
        return new

    def flow(c):
        reflow = c["phase"] == _REFLOW
        # At the end of the branch the Hessian has a null direction v. Where the loading drives
        # it (v·∂(∇U)/∂H ≠ 0: a limit point of H) the flow leaves along it by itself; where it
        # does not (a bifurcation: equal modules, which one goes is a tie that round-off would
        # break), step off deliberately.
        xl, end = c["xa"], c["end"]
        sys = _system(ch, mask, xl, end)
        lam, vec = jnp.linalg.eigh(sys["K"])
        null = lam <= lam[0] + 10.0 * jnp.maximum(jnp.abs(lam[0]), 1e3 * tol["eps"] * (
            1.0 + jnp.max(jnp.abs(lam))))
        V = vec * null.astype(dtype)[None, :]
        driven = jnp.linalg.norm(V.T @ sys["KxH"]) > tol["tie"] * jnp.linalg.norm(sys["KxH"])
        tie = ~first & ~reflow & ~driven & _equal_pair(ch, xl, end, tol)
        tie = jnp.where(reflow, c["tie"], tie)
        start = jnp.where(tie, xl + _STEP_OFF * _step_off(ch, mask, null, vec), xl)
        start = jnp.where(reflow, c["xf"], start)
        # After a tie the step off decides the side, and the new branch starts at the end
        # itself: flow at H at once (a flow next to the bifurcation would need to keep a side
        # smaller than its own first step). After a limit point, flow just past it.
        H_flow = jnp.where(first | reflow | tie, H, end + past)
        # The flow starts with every inner panel moved in proportion to the top (every module
        # compressed alike): lowering the top alone would press the top module first.
        H_from = jnp.where(first, H, jnp.where(reflow, end + past, end))
        start = start.at[: ch.num_modules - 1].multiply(H_flow / H_from)
        xf, ok, tf = _robust(ch, mask, start, H_flow, tol)
        # The first point and the second flow end the step; after the first flow, go back along
        # the new branch (phase _BACK), then (after a limit point) flow on to H (_REFLOW).
        done = first | reflow
        at_H = done | tie
        return dict(
            c, x_new=jnp.where(at_H, xf, c["x_new"]), t_new=jnp.where(at_H, tf, c["t_new"]),
            ok=jnp.where(at_H, ok, c["ok"]), tie=tie,
            xl=jnp.where(reflow, c["xl"], xl), xa=jnp.where(reflow, c["xa"], xf),
            ta=jnp.where(reflow, c["ta"], tf), Ha=jnp.where(reflow, c["Ha"], H_flow), xf=xf,
            f=jnp.ones_like(H), count=jnp.asarray(0), phase=jnp.where(done, _DONE, _BACK))

    c = dict(phase=jnp.where(first, _FLOW, _STEP), count=jnp.asarray(0), xa=x, ta=t, Ha=H_prev,
             lo=H_prev, hi=H, end=jnp.where(first, H, H_prev), f=jnp.ones_like(H), x_new=x,
             t_new=t, ok=jnp.asarray(False), tie=jnp.asarray(False), xl=x, xf=x,
             reached=jnp.asarray(False), stepped=jnp.asarray(False))
    flowing = lambda c: (c["phase"] == _FLOW) | (c["phase"] == _REFLOW)  # noqa: E731
    c = jax.lax.while_loop(lambda c: c["phase"] < _DONE,
                           lambda c: jax.lax.cond(flowing(c), flow, continuation, c), c)
    jump = _distance(ch, c["xl"], c["xa"], c["end"], c["Ha"]) > tol["jump"]
    quiet = first | c["stepped"] | c["reached"]
    event = jnp.where(quiet, 0, jnp.where(jump, 1, 2)).astype(jnp.int32)
    return (c["x_new"], c["ok"], c["t_new"], event, c["tie"] & ~quiet, c["end"], c["xl"],
            c["Ha"], c["xa"])


# --------------------------------------------------------------------------------------------
# Points of the path (differentiable)
# --------------------------------------------------------------------------------------------


def _polish(ch: Chain, mask, x_star, H):
    """The converged ``x*`` with the derivative of one Newton step from it (its free coordinates
    held constant): in the design and in ``H`` that is the implicit-function derivative
    ``-K⁻¹ ∂(∇U)/∂θ``."""
    # The held coordinate keeps its own derivative (the held twist depends on the design).
    x_star = jnp.where(mask > 0, jax.lax.stop_gradient(x_star), x_star)
    sys = _system(ch, mask, x_star, H)
    step = -jnp.linalg.solve(sys["K"], sys["g"])
    # Only the derivative of the step: the value stays x* (near a limit point, where K is
    # nearly singular, a step on the converged state's round-off could leave the branch).
    return x_star + (step - jax.lax.stop_gradient(step))


def _evaluate(ch: Chain, mask, x, H, tol, project):
    """Everything reported at the equilibrium ``x`` of height ``H``. With `project` (the old
    branch's end at a bifurcation, where the Hessian is singular) the tangent and the stiffness
    leave out the null directions, which the loading does not drive there (values only)."""
    N = ch.num_modules
    sys = _system(ch, mask, x, H)
    t = _tangent_of(sys)
    k = sys["UHH"] + sys["KxH"] @ t  # -dF/dH = U_HH - U_Hx K⁻¹ U_xH
    const = jax.lax.stop_gradient(sys)
    lam, vec = jnp.linalg.eigh(const["K"])
    keep = jnp.abs(lam) > tol["null"] * (1.0 + jnp.max(jnp.abs(lam)))
    t_proj = -(vec * jnp.where(keep, 1.0 / jnp.where(keep, lam, 1.0), 0.0)) @ (vec.T @ const["KxH"])
    t = jnp.where(project, t_proj, t)
    k = jnp.where(project, const["UHH"] + const["KxH"] @ t_proj, k)
    z, gam = _pose(x, H, N)
    rates = jnp.diff(jnp.concatenate([jnp.zeros((1,), x.dtype), t[: N - 1],
                                      jnp.ones((1,), x.dtype)]))
    lam = _least_free_eigenvalue(jnp.linalg.eigvalsh(sys["K"]), mask)
    ok = (jnp.max(jnp.abs(sys["g"]), initial=0.0) <= 10 * tol["gtol"]) & (lam > 0)
    return EquilibriumPoints(
        height=H, force=-sys["UH"], stiffness=k, torque=-sys["grad"][-1],
        energy=sys["energy"], module_heights=jnp.diff(z), module_twists=jnp.diff(gam),
        module_height_rates=rates, top_twist=gam[-1], coords=x, min_eigenvalue=lam,
        ok=ok & jnp.all(jnp.isfinite(x)))


# --------------------------------------------------------------------------------------------
# Validation (concrete values only, before anything is compiled)
# --------------------------------------------------------------------------------------------


def _concrete(*xs) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in xs)


def _check_chain(ch) -> None:
    if not isinstance(ch, Chain):
        raise TypeError(f"ch must be a kresling_jax Chain, got {type(ch).__name__}")
    arrays = (ch.k_vertical, ch.k_diagonal)
    if _concrete(*arrays) and not all(
            bool(np.all(np.asarray(a) == np.asarray(a)[:, :1])) for a in arrays):
        raise ValueError("ch must have uniform trusses within each module (a defect on all n "
                         "trusses of a family or none): a one-sided defect tilts the panels, "
                         "which the axisymmetric compression test does not model")


def _check_twist(twist) -> None:
    if twist not in TWIST_FIXTURES:
        raise ValueError(f"twist must be one of {TWIST_FIXTURES}, got {twist!r}")


def _check_height(name: str, value, N: int) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} (top-panel height) must be a real number, got {value!r}") from None
    top = MAX_HEIGHT_PER_MODULE * N
    if not math.isfinite(v) or not 0.0 < v <= top:
        raise ValueError(f"{name} (top-panel height, in stress-free module heights) must be in "
                         f"(0, {top:g}] for {N} module(s), got {value!r}")
    return v


def _check_heights(heights, N: int, dtype) -> Float[Array, " K"]:
    if _concrete(heights):
        arr = np.asarray(heights, dtype=float)
        if arr.ndim != 1 or arr.size < 2:
            raise ValueError(f"heights must be a 1-D array of at least 2 top heights, got shape "
                             f"{arr.shape}")
        top = MAX_HEIGHT_PER_MODULE * N
        if not np.all(np.isfinite(arr)) or np.any(arr <= 0) or np.any(arr > top):
            raise ValueError(f"heights (top-panel heights) must lie in (0, {top:g}] for {N} "
                             f"module(s), got {arr.min():g} .. {arr.max():g}")
        d = np.diff(arr)
        if not (np.all(d > 0) or np.all(d < 0)):
            raise ValueError("heights must be strictly monotone (the press moves one way)")
    return jnp.asarray(heights, dtype=dtype)


# --------------------------------------------------------------------------------------------
# The path
# --------------------------------------------------------------------------------------------


@eqx.filter_jit
def _trace(ch: Chain, locked, heights):
    """The stable path at `heights`, states only: the start state (the gradient flow from the
    uniform guess with the twist free), then continuation with the fixture's mask."""
    N = ch.num_modules
    dtype = heights.dtype
    tol = _tolerances(dtype)
    mask = _mask(N, locked, dtype)
    first = jnp.arange(heights.shape[0]) == 0
    # Point 0 goes straight to the descent, with the twist free: the start state.
    masks = jnp.where(first[:, None], _mask(N, False, dtype)[None], mask[None])

    def step(carry, inputs):
        x, t, H_prev = carry
        H, m, is_first = inputs
        out = _step(ch, m, x, t, H_prev, H, is_first, tol)
        # The next predictor moves no held coordinate (the first point's mask was the free one).
        return (out[0], out[2] * mask, H), (out[0], out[1], *out[3:])

    x_guess = _uniform_guess(ch, heights[0])
    init = (x_guess, jnp.zeros_like(x_guess), heights[0])
    _, (xs, oks, *rest) = jax.lax.scan(step, init, (heights, masks, first))
    return (xs, oks & oks[0], *rest)


@eqx.filter_jit
def _finish(ch: Chain, locked, heights, traced) -> CompressionPath:
    """Every reported quantity at the traced states, differentiable in `ch` and `heights`."""
    xs, oks, events, ties, lo, xl, Ha, xa = traced
    N = ch.num_modules
    K = heights.shape[0]
    dtype = heights.dtype
    tol = _tolerances(dtype)
    mask = _mask(N, locked, dtype)
    # The held twist is the start state's (a function of the design too).
    held = _polish(ch, _mask(N, False, dtype), xs[0], heights[0])[-1]
    # The path's points, then the old and new ends of its events, in one batch.
    X = jnp.concatenate([xs, xl, xa])
    Hs = jnp.concatenate([heights, jnp.where(events > 0, lo, heights),
                          jnp.where(events > 0, Ha, heights)])
    X = X.at[:, -1].set(jnp.where(locked, held, X[:, -1]))
    X = jax.vmap(lambda x, H: _polish(ch, mask, x, H))(X, Hs)
    none = jnp.zeros(events.shape, bool)
    project = jnp.concatenate([none, ties, none])  # singular ends of symmetric bifurcations
    pts = jax.vmap(lambda x, H, p: _evaluate(ch, mask, x, H, tol, p))(X, Hs, project)
    part = [jax.tree_util.tree_map(lambda a, k=k: a[k * K:(k + 1) * K], pts) for k in range(3)]
    path = eqx.tree_at(lambda p: p.ok, part[0], part[0].ok & oks)
    return CompressionPath(points=path, event=events.astype(jnp.int32), tie=ties, before=part[1],
                           after=part[2], inverted=jnp.any(path.module_heights <= 0, axis=1),
                           locked=jnp.asarray(locked))


def _path(ch: Chain, locked, heights) -> CompressionPath:
    # Strong dtypes throughout, the panel radius's (`chain` leaves a Python float it was given
    # weakly typed, which would compile the same program twice, or promote float32).
    dtype = jnp.result_type(ch.R0)
    ch = jax.tree_util.tree_map(
        lambda a: jnp.asarray(a, dtype=dtype if jnp.issubdtype(a.dtype, jnp.floating) else a.dtype),
        ch)
    # Two compiled programs: the continuation sees no derivative (its inputs are constants to
    # autodiff, so `jax.grad` reuses its executable) and `_finish` carries every derivative.
    traced = _trace(jax.lax.stop_gradient(ch), locked, jax.lax.stop_gradient(heights))
    return _finish(ch, locked, heights, traced)


def compression_path(ch: Chain, heights: Float[Array, " K"], *,
                     twist: str = "free") -> CompressionPath:
    """The equilibrium path of a quasi-static compression test at the prescribed top heights.

    The top panel of `ch` is held at each of `heights` in turn (displacement control); the inner
    panels' heights and twists, and the top twist when `twist` is ``"free"``, follow the stable
    branch from the start (module docstring). The start state at ``heights[0]`` is the stable
    equilibrium with the twist free that the gradient flow reaches from the uniform state (every
    module at ``heights[0]/N``, at the deepest twist of a grid of 361); with ``"locked"`` the top
    twist then stays at its start value. Two compiled programs, shared by both fixtures;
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
    _check_chain(ch)
    _check_twist(twist)
    heights = _check_heights(heights, ch.num_modules, jnp.result_type(ch.R0))
    return _path(ch, jnp.asarray(twist == "locked"), heights)


# --------------------------------------------------------------------------------------------
# Events (concrete)
# --------------------------------------------------------------------------------------------


def _hermite(h0, h1, y0, y1, d0, d1):
    """The cubic Hermite interpolant on ``[h0, h1]`` of values ``y`` and derivatives ``d``."""
    w = h1 - h0

    def y(H):
        s = (H - h0) / w
        return ((2 * s**3 - 3 * s**2 + 1) * y0 + (s**3 - 2 * s**2 + s) * w * d0
                + (-2 * s**3 + 3 * s**2) * y1 + (s**3 - s**2) * w * d1)

    return y


def _hermite_root(h0, h1, y0, y1, d0, d1) -> float:
    """A root of the Hermite cubic in ``[h0, h1]``, between end values of opposite sign."""
    y = _hermite(h0, h1, y0, y1, d0, d1)
    lo, hi, ylo = h0, h1, y0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        ym = y(mid)
        if ym == 0:
            return mid
        if (ym > 0) == (ylo > 0):
            lo, ylo = mid, ym
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _hermite_extremum(h0, h1, y0, y1, d0, d1) -> float:
    """Where the Hermite cubic's derivative vanishes in ``[h0, h1]``, its end derivatives of
    opposite sign (the root of a quadratic; linear interpolation of ``d`` if it has none)."""
    w = h1 - h0
    # y'(s)·w = A s² + B s + C on s ∈ [0, 1].
    A = 6 * (y0 - y1) + 3 * w * (d0 + d1)
    B = 6 * (y1 - y0) - 2 * w * (2 * d0 + d1)
    C = w * d0
    roots = np.roots([A, B, C]) if abs(A) > 1e-300 or abs(B) > 1e-300 else np.array([])
    inside = [float(r.real) for r in np.atleast_1d(roots)
              if abs(r.imag) <= 1e-12 and -1e-12 <= r.real <= 1 + 1e-12]
    s = min(inside, key=lambda r: abs(r - d0 / (d0 - d1))) if inside else d0 / (d0 - d1)
    return h0 + min(max(s, 0.0), 1.0) * w


def _fold_integral(Ha, Fa, ka, Hf, Ff) -> float:
    """``∫ F dH`` from ``Ha`` to a limit point of the branch at ``Hf``, where ``F`` goes as
    ``F_f + β u + γ u²`` in ``u = √|H_f - H|`` (the square-root shape of a fold; a Hermite cubic
    cannot follow its infinite slope), ``β``, ``γ`` fitted to ``F`` and ``k_t = -dF/dH`` at
    ``Ha``."""
    sigma = math.copysign(1.0, Hf - Ha)
    u2 = abs(Hf - Ha)
    u = math.sqrt(u2)
    gamma = 2.0 * sigma * ka - (Fa - Ff) / u2
    beta = 2.0 * sigma * u * ka - 2.0 * gamma * u
    return 2.0 * sigma * (Ff * u2 / 2.0 + beta * u**3 / 3.0 + gamma * u2**2 / 4.0)


def _branch_integral(Hb, Fb, kb, He, Fe, ke) -> float:
    """``∫ F dH`` along a branch that leaves a bifurcation at ``Hb``, from ``Hb`` to ``He``: its
    state moves as ``√|H - H_b|``, and ``F`` goes as ``F_b + p2 u² + p3 u³ + p4 u⁴`` in
    ``u = √|H - H_b|``, fitted to ``k_t = -dF/dH`` at ``Hb`` and to ``F``, ``k_t`` at ``He``."""
    sigma = math.copysign(1.0, He - Hb)
    v = abs(He - Hb)
    u = math.sqrt(v)
    p2 = -sigma * kb
    # F_e - F_b - p2 v = p3 u³ + p4 u⁴;  -σ k_e - p2 = 1.5 p3 u + 2 p4 u².
    A = np.array([[u**3, u**4], [1.5 * u, 2.0 * u**2]])
    p3, p4 = np.linalg.solve(A, [Fe - Fb - p2 * v, -sigma * ke - p2])
    return sigma * (Fb * v + p2 * v**2 / 2.0 + p3 * 0.4 * v**2.5 + p4 * v**3 / 3.0)


def _nodes(points: EquilibriumPoints) -> list[dict]:
    keys = ("height", "force", "stiffness", "energy", "module_heights",
            "module_twists", "module_height_rates")
    arrays = {k: np.asarray(getattr(points, k), float) for k in keys}
    return [{k: arrays[k][i] for k in keys} for i in range(arrays["height"].shape[0])]


def _at_fold(a: dict, b: dict) -> bool:
    """Whether ``b`` ends its branch at a limit point of ``H`` seen from ``a``: the stiffness there
    is far beyond what the force change over the interval allows (it is infinite at a fold)."""
    w = abs(b["height"] - a["height"])
    return bool(b.get("snap")) and abs(b["stiffness"]) * w > 10.0 * abs(b["force"] - a["force"])


def compression_test(
    ch: Chain,
    start=None,
    stop=None,
    num: int = 201,
    *,
    twist: str = "free",
) -> CompressionTest:
    """A quasi-static compression test with its snaps, limit points and force-free states.

    Runs `compression_path` on ``num`` equally spaced top heights from `start` to `stop`, then
    reads off the events (module docstring): snaps and bifurcations from the path's events,
    limit points of the force and its zeros from cubic Hermite interpolation on each smooth
    piece, and the work of the press from the matching quadrature.

    **Arguments:**

    - `ch`: the `Chain` (uniform trusses in each module).
    - `start`: first top-panel height (default ``N``: every module stress-free).
    - `stop`: last top-panel height (default ``0.1 N``); both in ``(0, 2N]`` and different.
    - `num`: number of heights, ``>= 2`` (default 201).
    - `twist`: ``"free"`` (default) or ``"locked"`` (`TWIST_FIXTURES`).

    **Returns:** a `CompressionTest` (concrete arrays; not jittable: the number of events is
    data-dependent). Raises `ValueError`/`TypeError` naming a bad argument.
    """
    _check_chain(ch)
    _check_twist(twist)
    N = ch.num_modules
    if isinstance(num, bool) or not isinstance(num, (int, np.integer)):
        raise TypeError(f"num (number of heights) must be an integer >= 2, got {num!r}")
    if num < 2:
        raise ValueError(f"num (number of heights) must be >= 2, got {num}")
    start = _check_height("start", float(N) if start is None else start, N)
    stop = _check_height("stop", 0.1 * N if stop is None else stop, N)
    if start == stop:
        raise ValueError(f"start and stop must differ (the press must move), got {start:g} for "
                         "both")
    heights = jnp.linspace(start, stop, int(num), dtype=jnp.result_type(ch.R0))
    path = _path(ch, jnp.asarray(twist == "locked"), heights)
    return path_events(ch, path, twist)


def path_events(ch: Chain, path: CompressionPath, twist: str = "free") -> CompressionTest:
    """The events, work and released energy of a `CompressionPath` of `ch` (what
    `compression_test` adds to the path; concrete). `twist` names the fixture the path used."""
    _check_twist(twist)
    N = ch.num_modules
    dtype = path.points.height.dtype
    tol = _tolerances(dtype)
    pts, before, after = _nodes(path.points), _nodes(path.before), _nodes(path.after)
    events = np.asarray(path.event)
    ties = np.asarray(path.tie)
    kscale = max(float(np.max(np.abs(np.asarray(path.points.stiffness)))), 1e-300)
    H = np.asarray(path.points.height, float)
    direction = np.sign(H[-1] - H[0])
    # Nodes in path order with the two ends of every event; cut[k]: a jump between k and k + 1.
    nodes, cut, where = [], [], []
    snaps, bifurcations = [], []
    for i, pt in enumerate(pts):
        if events[i] > 0:
            b, a = dict(before[i]), dict(after[i])
            # Alike modules that all reach their peak force together: the old branch ends with
            # zero stiffness, at an extremum of F (round-off aside).
            b["flat_end"] = bool(ties[i]) and abs(b["stiffness"]) <= 1e-3 * kscale
            if b["flat_end"]:
                b["stiffness"] = 0.0
            if events[i] == 1:
                dh = (a["module_heights"] - b["module_heights"]) * (direction or -1.0)
                snaps.append(dict(height=b["height"], force_before=b["force"],
                                  force_after=a["force"], energy_released=b["energy"] - a["energy"],
                                  module=int(np.argmax(dh)), before=b, after=a, interval=i))
                b["snap"] = True
                b["snap_module"] = int(np.argmax(dh))
            else:
                bifurcations.append(b["height"])
                b["bifurcation"] = True
                a["branch_start"] = True
                b["next_rates"] = pt["module_height_rates"]
            nodes += [b, a]
            cut += [events[i] == 1, False]
        where.append(len(nodes))
        nodes.append(dict(pt))
        cut.append(False)

    W = np.zeros(len(nodes))  # work of the press, -∫ F dH
    D = np.zeros(len(nodes))  # energy released by snaps
    for k in range(len(nodes) - 1):
        a, b = nodes[k], nodes[k + 1]
        W[k + 1], D[k + 1] = W[k], D[k]
        if cut[k]:
            D[k + 1] += a["energy"] - b["energy"]
            continue
        w = b["height"] - a["height"]
        if _at_fold(a, b):
            W[k + 1] -= _fold_integral(a["height"], a["force"], a["stiffness"], b["height"],
                                       b["force"])
            continue
        if a.get("branch_start") and w != 0:
            W[k + 1] -= _branch_integral(a["height"], a["force"], a["stiffness"], b["height"],
                                         b["force"], b["stiffness"])
            continue
        # ∫F dH by the trapezoid with the end-derivative correction (F' = -k): exact for cubics.
        W[k + 1] -= w * 0.5 * (a["force"] + b["force"]) + w**2 / 12.0 * (
            b["stiffness"] - a["stiffness"])

    fscale = max(float(np.max(np.abs([nd["force"] for nd in nodes]))), 1e-300)
    ftol = 1e4 * tol["eps"] * fscale
    for end in (nodes[0], nodes[-1]):  # a zero within round-off at an end is that end
        if abs(end["force"]) <= ftol:
            end["force"] = 0.0
    zeros, limits = [], []
    if nodes[0]["force"] == 0.0:
        zeros.append((nodes[0]["height"], nodes[0]["energy"], nodes[0]["stiffness"] > 0))
    for k in range(len(nodes) - 1):
        a, b = nodes[k], nodes[k + 1]
        if cut[k] or a["height"] == b["height"]:
            continue
        ha, hb = a["height"], b["height"]
        if a["force"] * b["force"] < 0:
            hz = _hermite_root(ha, hb, a["force"], b["force"], -a["stiffness"], -b["stiffness"])
            s = (hz - ha) / (hb - ha)
            e = _hermite(ha, hb, a["energy"], b["energy"], -a["force"], -b["force"])(hz)
            zeros.append((hz, e, (1 - s) * a["stiffness"] + s * b["stiffness"] > 0))
        if b.get("flat_end") and a["stiffness"] != 0:
            # The old branch ends at an extremum of F: a maximum where k_t > 0 on its larger-H
            # side (the approach, when compressing).
            kind = 1 if (a["stiffness"] if ha > hb else -a["stiffness"]) > 0 else -1
            module = b.get("snap_module")
            if module is None:
                module = int(np.argmax(b["next_rates"]))
            limits.append((hb, b["force"], kind, module))
            continue
        if a["stiffness"] * b["stiffness"] < 0 and not _at_fold(a, b):
            if a.get("bifurcation") or b.get("bifurcation"):
                # The old branch's stiffness vanishes at the bifurcation itself.
                end = a if a.get("bifurcation") else b
                hl, fl = end["height"], end["force"]
            else:
                hl = _hermite_extremum(ha, hb, a["force"], b["force"], -a["stiffness"],
                                       -b["stiffness"])
                fl = _hermite(ha, hb, a["force"], b["force"], -a["stiffness"], -b["stiffness"])(hl)
            # A maximum of F(H): k_t = -dF/dH is positive on its larger-H side.
            kind = 1 if (a["stiffness"] if ha > hb else b["stiffness"]) > 0 else -1
            beyond = fl - max(a["force"], b["force"]) if kind > 0 else min(
                a["force"], b["force"]) - fl
            if beyond < -1e-6 * fscale:
                continue  # k changed sign through a pole, not a zero: no extremum of F
            rates = 0.5 * (a["module_height_rates"] + b["module_height_rates"])
            module = int(np.argmax(rates))
            if a.get("bifurcation") or b.get("bifurcation"):
                # Which module goes is seen on the new branch (the ends' rates are singular).
                module = int(np.argmax((a if a.get("bifurcation") else b)["next_rates"]))
            elif b.get("snap"):
                module = b["snap_module"]  # F peaks where the branch ends: the snapping module
            limits.append((hl, fl, kind, module))
    if len(nodes) > 1 and nodes[-1]["force"] == 0.0:
        zeros.append((nodes[-1]["height"], nodes[-1]["energy"], nodes[-1]["stiffness"] > 0))

    def arr(values, integer=False):
        a = np.asarray(values, dtype=np.int32 if integer else float)
        return jnp.asarray(a, jnp.int32 if integer else dtype)

    shape = (len(snaps), N)

    def ends(side, key):
        return arr([sn[side][key] for sn in snaps]).reshape(shape)

    return CompressionTest(
        path=path,
        snaps=Snaps(
            height=arr([sn["height"] for sn in snaps]),
            force_before=arr([sn["force_before"] for sn in snaps]),
            force_after=arr([sn["force_after"] for sn in snaps]),
            energy_released=arr([sn["energy_released"] for sn in snaps]),
            module=arr([sn["module"] for sn in snaps], integer=True),
            module_heights_before=ends("before", "module_heights"),
            module_heights_after=ends("after", "module_heights"),
            module_twists_before=ends("before", "module_twists"),
            module_twists_after=ends("after", "module_twists"),
            interval=arr([sn["interval"] for sn in snaps], integer=True)),
        limit_points=LimitPoints(height=arr([x[0] for x in limits]),
                                 force=arr([x[1] for x in limits]),
                                 kind=arr([x[2] for x in limits], integer=True),
                                 module=arr([x[3] for x in limits], integer=True)),
        force_free=ForceFreeStates(height=arr([z[0] for z in zeros]),
                                   energy=arr([z[1] for z in zeros]),
                                   stable=jnp.asarray(np.asarray([z[2] for z in zeros], bool))),
        bifurcations=arr(bifurcations),
        work=arr(W[where]),
        released=arr(D[where]),
        twist=twist,
    )
