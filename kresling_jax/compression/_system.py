"""The equilibrium system of a chain under a top constraint: energy, gradient and Hessian over
the free coordinates, stability, and the two local solvers (Newton, gradient flow) that find an
equilibrium at a fixed top height (docs/model.md, "Compression tests").

Coordinates (axial model, uniform trusses): ``x = (z_1 … z_{N-1}, γ_1 … γ_N)``, ``D = 2N - 1``,
the inner panels' heights and every panel's absolute twist (radians); the top height
``z_N = H`` is the control. A `free_mask` marks the held coordinates (the top twist with the
twist locked): the solvers never move them, and their value in ``x`` is what the fixture holds.
Everything here is pure and traceable (any ``N``, float32 or float64), for any continuation in
``H`` to build on.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .._types import Array, Bool, Float, Int
from ..energy import axial_potential_energy
from ..geometry import Chain
from ._results import EquilibriumPoints

_NEWTON_ITER = 12
_DESCENT_ITER = 400
STEP_OFF = 1e-2  # h0: the deliberate step off a symmetric saddle


class Tolerances(NamedTuple):
    """Tolerances of the solvers for one dtype (`tolerances`): `eps` machine epsilon, `gtol`
    largest gradient entry of an equilibrium, `xtol` Newton step that ends a polish, `jump`
    state change that makes an event a snap, `tie` share of the loading along a null direction
    below which it is not driven, `null` relative size of a null eigenvalue."""

    eps: float
    gtol: float
    xtol: float
    jump: float
    tie: float
    null: float


def tolerances(dtype) -> Tolerances:
    """The `Tolerances` for float64 or float32 states."""
    f64 = dtype == jnp.float64
    return Tolerances(eps=float(jnp.finfo(dtype).eps), gtol=1e-11 if f64 else 2e-5,
                      xtol=1e-10 if f64 else 1e-5, jump=1e-3 if f64 else 1e-2, tie=1e-2,
                      null=1e-6 if f64 else 1e-3)


def pose(x: Float[Array, " D"], H, N: int) -> tuple[Float[Array, " N+1"], Float[Array, " N+1"]]:
    """Panel heights ``z`` and absolute twists ``γ`` (base first, both ``(N + 1,)``) of the
    coordinates `x` ``(2N - 1,)`` with the top at height `H`."""
    dtype = x.dtype
    z = jnp.concatenate([jnp.zeros((1,), dtype), x[: N - 1], jnp.reshape(H, (1,)).astype(dtype)])
    g = jnp.concatenate([jnp.zeros((1,), dtype), x[N - 1:]])
    return z, g


def free_mask(N: int, locked, dtype) -> Float[Array, " D"]:
    """``(2N - 1,)``: 1 for a free coordinate, 0 for the held top twist (`locked`, a bool that
    may be traced)."""
    return jnp.ones((2 * N - 1,), dtype).at[-1].set(jnp.where(locked, 0.0, 1.0).astype(dtype))


def energy(ch: Chain, x: Float[Array, " D"], H) -> Float[Array, ""]:
    """The potential energy ``U(x, H)`` (strain + contact, ``k_a h0²``) of `ch` at coordinates
    `x` with the top at `H` (docs/model.md, "The axial model")."""
    return axial_potential_energy(ch, *pose(x, H, ch.num_modules))


class EquilibriumSystem(eqx.Module):
    """``U`` and its first and second derivatives at ``(x, H)`` (`equilibrium_system`), over the
    free coordinates: the residual of an equilibrium is `gradient`, its Jacobian in ``x`` is
    `hessian` and in ``H`` is `cross` (the bordered system of any continuation in ``H``).

    **Fields** (``D = 2N - 1``):

    - `energy`: ``U``.
    - `gradient`: ``(D,)`` ``∂U/∂x``, zero on held coordinates.
    - `hessian`: ``(D, D)`` ``∂²U/∂x²`` over the free coordinates; a held coordinate's row and
      column are those of the identity scaled past every free eigenvalue (a Gershgorin bound),
      so that a solve never moves it and the least eigenvalue is a free one.
    - `cross`: ``(D,)`` ``∂²U/∂x∂H``, zero on held coordinates.
    - `dU_dH`, `d2U_dH2`: ``∂U/∂H = -F`` and ``∂²U/∂H²`` at fixed ``x``.
    - `gradient_all`: ``(D,)`` ``∂U/∂x`` on every coordinate (the held twist's entry is minus
      the torque the fixture holds).
    """

    energy: Float[Array, ""]
    gradient: Float[Array, " D"]
    hessian: Float[Array, "D D"]
    cross: Float[Array, " D"]
    dU_dH: Float[Array, ""]
    d2U_dH2: Float[Array, ""]
    gradient_all: Float[Array, " D"]


def equilibrium_system(ch: Chain, mask: Float[Array, " D"], x: Float[Array, " D"],
                       H) -> EquilibriumSystem:
    """The `EquilibriumSystem` of `ch` at coordinates `x` with the top at `H`, the held
    coordinates those where `mask` (`free_mask`) is 0, from one forward-over-reverse pass over
    ``(x, H)``."""
    xh = jnp.concatenate([x, jnp.reshape(H, (1,)).astype(x.dtype)])

    def value_and_grad(v):
        value, grad = jax.value_and_grad(lambda u: energy(ch, u[:-1], u[-1]))(v)
        return grad, (value, grad)

    hess, (value, grad) = jax.jacfwd(value_and_grad, has_aux=True)(xh)
    Kxx = hess[:-1, :-1]
    bound = 2.0 * (1.0 + jnp.max(jnp.sum(jnp.abs(Kxx), axis=1)))  # Gershgorin
    K = mask[:, None] * Kxx * mask[None, :] + jnp.diag((1.0 - mask) * bound)
    return EquilibriumSystem(energy=value, gradient=grad[:-1] * mask, hessian=K,
                             cross=hess[:-1, -1] * mask, dU_dH=grad[-1], d2U_dH2=hess[-1, -1],
                             gradient_all=grad[:-1])


def zeros_like_system(ch: Chain, mask, x, H) -> EquilibriumSystem:
    """An `EquilibriumSystem` of zeros with the structure of ``equilibrium_system(ch, mask, x,
    H)``, for loop carries (shapes only, nothing compiled)."""
    shapes = jax.eval_shape(lambda: equilibrium_system(ch, mask, x, H))
    return jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), shapes)


def least_free_eigenvalue(lam: Float[Array, " D"], mask) -> Float[Array, ""]:
    """The least eigenvalue over the free coordinates, from the ascending eigenvalues `lam` of
    `EquilibriumSystem.hessian` (``inf`` where nothing is free)."""
    # Held coordinates carry the Gershgorin bound, above every free eigenvalue.
    return jnp.where(jnp.sum(mask) > 0, lam[0], jnp.inf)


def is_stable(sys: EquilibriumSystem, lam, mask, tol: Tolerances) -> Bool[Array, ""]:
    """A stable equilibrium: gradient below ``gtol`` and least free eigenvalue (of the
    ascending `lam`) above round-off."""
    gmax = jnp.max(jnp.abs(sys.gradient), initial=0.0)
    lam_tol = 100.0 * tol.eps * (1.0 + jnp.max(jnp.abs(sys.hessian)) * sys.hessian.shape[0])
    return ((gmax <= tol.gtol) & (least_free_eigenvalue(lam, mask) > lam_tol)
            & jnp.isfinite(sys.energy))


def tangent(sys: EquilibriumSystem) -> Float[Array, " D"]:
    """``dx/dH = -K⁻¹ ∂²U/∂x∂H`` along the equilibrium branch (zero on held coordinates)."""
    return -jnp.linalg.solve(sys.hessian, sys.cross)


def newton(ch: Chain, mask, x, H, tol: Tolerances):
    """Pure Newton on the gradient at fixed `H` from `x` (fixed iterations, steps capped at
    0.25 in every coordinate). **Returns** ``(x, stable, tangent)``: whether the end is a stable
    equilibrium, and ``dx/dH`` there."""

    def body(i, c):
        x, _ = c
        sys = equilibrium_system(ch, mask, x, H)
        dx = -jnp.linalg.solve(sys.hessian, sys.gradient)
        size = jnp.max(jnp.abs(dx))
        dx = jnp.where(size > 0.25, dx * 0.25 / size, dx)
        # The last pass only evaluates: its system is the final state's.
        step = (i < _NEWTON_ITER) & jnp.all(jnp.isfinite(dx))
        return jnp.where(step, x + dx, x), sys

    x, sys = jax.lax.fori_loop(0, _NEWTON_ITER + 1, body,
                               (x, zeros_like_system(ch, mask, x, H)))
    stable = is_stable(sys, jnp.linalg.eigvalsh(sys.hessian), mask, tol) & jnp.all(
        jnp.isfinite(x))
    return x, stable, tangent(sys)


def step_off_direction(ch: Chain, mask, null, vec) -> Float[Array, " D"]:
    """The direction to leave a saddle by, largest entry 1: the projection onto the eigenvectors
    ``vec[:, null]`` (the unstable or null ones, `null` a ``(D,)`` bool) of "shorten module
    ``k``, lengthen the others equally" for the lowest ``k`` with a sizeable projection; failing
    that (one module: the heights are held) the least eigenvector, its largest entry positive."""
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


class _Descent(eqx.Module):
    sys: EquilibriumSystem
    x: Float[Array, " D"]
    tau: Float[Array, ""]
    it: Int[Array, ""]
    attempt: Int[Array, ""]
    saddle: Float[Array, " D"]
    away: Float[Array, " D"]
    polish: Int[Array, ""]
    done: Bool[Array, ""]


def descend(ch: Chain, mask, x0, H, tol: Tolerances):
    """A stable equilibrium at `H` in the basin of `x0` under the gradient flow ``ẋ = -∇U``:
    backward-Euler steps ``-(K + μ I)⁻¹ ∇U`` with ``μ = 1/τ`` (raised where needed to keep
    ``K + μ I`` positive definite), ``τ`` grown by 25 % after a step that lowers the energy and
    quartered otherwise. Small ``τ`` at first keeps the descent on the flow, so that it ends in
    the basin ``x0`` lies in; large ``τ`` later makes it Newton's method. Should it stop on a
    saddle, it restarts from there stepped off (`step_off_direction`), then the other way.
    **Returns** ``(x, stable, tangent)``; a failed descent returns its first saddle."""
    eye = jnp.eye(x0.shape[0], dtype=x0.dtype)

    def value_and_grad(x):
        value, grad = jax.value_and_grad(lambda u: energy(ch, u, H))(x)
        return value, grad * mask

    def body(c: _Descent) -> _Descent:
        x, tau = c.x, c.tau
        sys = equilibrium_system(ch, mask, x, H)
        lam, vec = jnp.linalg.eigh(sys.hessian)
        stable = is_stable(sys, lam, mask, tol)
        converged = jnp.max(jnp.abs(sys.gradient), initial=0.0) <= tol.gtol
        stuck = ~stable & (converged | (c.it >= _DESCENT_ITER))
        first_end = stuck & (c.attempt == 0)
        saddle = jnp.where(first_end, x, c.saddle)
        unstable = (lam < 0) | (jnp.arange(lam.shape[0]) == 0)
        away = jnp.where(first_end, step_off_direction(ch, mask, unstable, vec), c.away)
        restart = saddle + STEP_OFF * jnp.where(c.attempt == 0, 1.0, -1.0) * away
        # Once stable, pure Newton steps polish the state (up to 5, or to a step below xtol).
        step = jnp.linalg.solve(sys.hessian, sys.gradient)
        polished = stable & ((jnp.max(jnp.abs(step), initial=0.0) <= tol.xtol)
                             | (c.polish >= 5))
        mu = jnp.maximum(1.0 / tau, -2.0 * lam[0])
        x_flow = x - jnp.linalg.solve(sys.hessian + mu * eye, sys.gradient)
        x_new = jnp.where(stuck, restart, jnp.where(stable, x - step, x_flow))
        e, (e_new, g_new) = sys.energy, value_and_grad(x_new)
        # Near the minimum a Newton step changes U by less than its last digit: accept a step
        # within rounding of the energy as long as the gradient shrinks.
        close = (e_new <= e + 10 * tol.eps * (1.0 + jnp.abs(e))) & (
            jnp.max(jnp.abs(g_new), initial=0.0) < jnp.max(jnp.abs(sys.gradient), initial=0.0))
        fine = jnp.isfinite(e_new) & jnp.all(jnp.isfinite(x_new))
        better = ((fine & ((e_new <= e) | close | stable)) | stuck) & ~polished
        # Once polished, x stays and `sys` is its system.
        return _Descent(
            sys=sys, x=jnp.where(better, x_new, x),
            tau=jnp.where(stuck, 0.1, jnp.where(better, jnp.minimum(1.25 * tau, 1e12), 0.25 * tau)),
            it=jnp.where(stuck, 0, c.it + 1), attempt=c.attempt + stuck, saddle=saddle,
            away=away, polish=c.polish + stable, done=polished)

    init = _Descent(sys=zeros_like_system(ch, mask, x0, H), x=x0, tau=jnp.asarray(0.1, x0.dtype),
                    it=jnp.asarray(0), attempt=jnp.asarray(0), saddle=x0,
                    away=jnp.zeros_like(x0), polish=jnp.asarray(0), done=jnp.asarray(False))
    c = jax.lax.while_loop(lambda c: (c.attempt <= 2) & ~c.done, body, init)
    # A failed descent ends on its first saddle; its tangent is then not needed (nor right).
    return jnp.where(c.done, c.x, c.saddle), c.done, tangent(c.sys)


def implicit_equilibrium(ch: Chain, mask, x_star, H) -> Float[Array, " D"]:
    """The converged equilibrium `x_star` with the derivative of one Newton step from it (its
    free coordinates held constant): in the design and in `H` that is the implicit-function
    derivative ``-K⁻¹ ∂(∇U)/∂θ``, so that what is computed from the result differentiates
    along the branch."""
    # The held coordinate keeps its own derivative (the held twist depends on the design).
    x_star = jnp.where(mask > 0, jax.lax.stop_gradient(x_star), x_star)
    sys = equilibrium_system(ch, mask, x_star, H)
    step = -jnp.linalg.solve(sys.hessian, sys.gradient)
    # Only the derivative of the step: the value stays x* (near a limit point, where K is
    # nearly singular, a step on the converged state's round-off could leave the branch).
    return x_star + (step - jax.lax.stop_gradient(step))


def evaluate(ch: Chain, mask, x, H, tol: Tolerances, project) -> EquilibriumPoints:
    """Everything reported at the equilibrium `x` with the top at `H`, as one
    `EquilibriumPoints` entry (scalar fields; `vmap` it over points); `ok` there means a
    converged, stable equilibrium. With `project` (a bool: the old branch's end at a symmetric
    bifurcation, where the Hessian is singular) the tangent and the stiffness leave out the null
    directions, which the loading does not drive there (values only)."""
    N = ch.num_modules
    sys = equilibrium_system(ch, mask, x, H)
    t = tangent(sys)
    k = sys.d2U_dH2 + sys.cross @ t  # -dF/dH = U_HH - U_Hx K⁻¹ U_xH
    const = jax.lax.stop_gradient(sys)
    lam, vec = jnp.linalg.eigh(const.hessian)
    keep = jnp.abs(lam) > tol.null * (1.0 + jnp.max(jnp.abs(lam)))
    t_proj = -(vec * jnp.where(keep, 1.0 / jnp.where(keep, lam, 1.0), 0.0)) @ (vec.T @ const.cross)
    t = jnp.where(project, t_proj, t)
    k = jnp.where(project, const.d2U_dH2 + const.cross @ t_proj, k)
    z, gam = pose(x, H, N)
    rates = jnp.diff(jnp.concatenate([jnp.zeros((1,), x.dtype), t[: N - 1],
                                      jnp.ones((1,), x.dtype)]))
    lam = least_free_eigenvalue(jnp.linalg.eigvalsh(sys.hessian), mask)
    ok = (jnp.max(jnp.abs(sys.gradient), initial=0.0) <= 10 * tol.gtol) & (lam > 0)
    return EquilibriumPoints(
        height=H, force=-sys.dU_dH, stiffness=k, torque=-sys.gradient_all[-1],
        energy=sys.energy, module_heights=jnp.diff(z), module_twists=jnp.diff(gam),
        module_height_rates=rates, top_twist=gam[-1], coords=x, min_eigenvalue=lam,
        ok=ok & jnp.all(jnp.isfinite(x)))
