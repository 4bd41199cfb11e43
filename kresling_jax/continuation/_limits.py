"""Limit points as functions of the design: Newton's method (optimistix) on the extended
system of a fold, differentiated by the implicit function theorem (docs/model.md,
"Equilibrium paths", "Differentiable limit loads").
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from .._types import Array, Bool, Float
from ..compression._checks import check_twist
from ..energy import module_energy
from ..geometry import Chain, KreslingModule, chain, stress_free_pose
from ..statics import second_stress_free_state
from ._results import CONTROLS
from ._system import MODELS, Problem, embed_axial, energy, force, problem, residual

_GRID = 64  # heights of the scan that starts `module_limit_loads`' Newton iterations


class LimitPoint(eqx.Module):
    """A limit point of the control on a chain's equilibrium curve (`limit_point`): a fold of
    ``H`` (displacement control: a snap of the press) or of ``F`` (force control: snap-through
    at a maximum of ``F``, snap-back at a minimum).

    **Fields:** `height` ``H`` (``h0``), `force` ``F`` (``k_a h0``), `energy` (``k_a h0²``),
    `coords` ``(D + 1,)`` the point ``y = (x, H)``, `null_vector` the null vector of the
    control's Hessian there (``(D,)`` over ``x``, or ``(D + 1,)`` over ``(x, H)``; unit), and
    `converged` (Newton's method converged on the extended system). Every field is
    differentiable in the design (the implicit function theorem on the extended system).
    """

    height: Float[Array, ""]
    force: Float[Array, ""]
    energy: Float[Array, ""]
    coords: Float[Array, " D+1"]
    null_vector: Float[Array, " K"]
    converged: Bool[Array, ""]


def _control_equations(p: Problem, y, control: str):
    """The equations whose Jacobian in the unknowns is the control's Hessian: ``r(y)``
    (displacement control, over ``x``), or ``r(y)`` with ``∂U/∂H`` (force control, over
    ``(x, H)``)."""
    if control == "height":
        return residual(p, y)
    N = p.num_modules
    dU_dH = jax.grad(lambda v: energy(p, v, jnp.zeros((N,), jnp.int32)))(y)[-1]
    return jnp.concatenate([residual(p, y), jnp.reshape(dU_dH, (1,))])


def _extended(z, args):
    """The extended system of a fold: equilibrium, the control's Hessian times ``v`` zero,
    ``l · v = 1``; ``z = (y, v)``."""
    p, ref, control = args
    D1 = p.size + 1
    y, v = z[:D1], z[D1:]
    if control == "height":
        Kv = jax.jvp(lambda u: residual(p, jnp.concatenate([u, y[-1:]])), (y[:-1],), (v,))[1]
    else:
        Kv = jax.jvp(lambda u: _control_equations(p, u, control), (y,), (v,))[1]
    return jnp.concatenate([residual(p, y), Kv, jnp.reshape(ref @ v - 1.0, (1,))])


def _hessian(p: Problem, y, control: str):
    if control == "height":
        return jax.jacfwd(lambda u: residual(p, jnp.concatenate([u, y[-1:]])))(y[:-1])
    return jax.jacfwd(lambda u: _control_equations(p, u, control))(y)


def solve_limit_point(p: Problem, y_guess, control: str) -> LimitPoint:
    """The fold of `control` nearest `y_guess` on the equilibrium curve of `p` (traceable).
    Newton's method on `_extended` from `y_guess` and the least eigenvector of the control's
    Hessian there; its derivative in `p` (the design) is that of the implicit function theorem
    (optimistix's implicit adjoint), not of the iterations."""
    y0 = jax.lax.stop_gradient(y_guess)
    const = jax.lax.stop_gradient(p)
    K = _hessian(const, y0, control)
    lam, vec = jnp.linalg.eigh(0.5 * (K + K.T))
    v0 = vec[:, jnp.argmin(jnp.abs(lam))]
    v0 = v0 * jnp.sign(v0[jnp.argmax(jnp.abs(v0))])
    tol = 1e-13 if y0.dtype == jnp.float64 else 1e-6
    sol = optx.root_find(_extended, optx.Newton(rtol=tol, atol=tol),
                         jnp.concatenate([y0, v0]), args=(p, v0, control), max_steps=64,
                         throw=False)
    D1 = y0.shape[0]
    y, v = sol.value[:D1], sol.value[D1:]
    N = p.num_modules
    return LimitPoint(height=y[-1], force=force(p, y),
                      energy=energy(p, y, jnp.zeros((N,), jnp.int32)), coords=y,
                      null_vector=v / jnp.linalg.norm(v),
                      converged=(sol.result == optx.RESULTS.successful)
                      & jnp.all(jnp.isfinite(sol.value)))


def _stress_free(ch: Chain, dtype):
    z, g = stress_free_pose(ch)
    return jnp.concatenate([z[1:-1], g[1:], z[-1:]]).astype(dtype)


@eqx.filter_jit
def _limit_point(ch: Chain, coords, control: str, twist: str, model: str) -> LimitPoint:
    dtype = coords.dtype
    N = ch.num_modules
    held = _stress_free(ch, dtype)
    held = held if model == "axial" else embed_axial(N, held)
    p = problem(ch, model, jnp.asarray(twist == "locked"), held[:-1])
    return solve_limit_point(p, coords, control)


def limit_point(ch: Chain, coords, *, control: str = "force", twist: str = "free",
                model: str = "axial") -> LimitPoint:
    """The limit point of `control` of `ch` nearest the point `coords` of its equilibrium
    curve, differentiable in the design.

    Newton's method (optimistix) on the extended system ``r(y) = 0``, ``K v = 0``,
    ``l · v = 1`` (``K`` the control's Hessian: over ``x`` for ``"height"``, over ``(x, H)``
    for ``"force"``), so that `jax.grad` of its fields with respect to the chain's arrays
    (``delta0``, ``R0``, ``r_k``, …) is the implicit-function derivative at the fold
    (docs/model.md, "Differentiable limit loads"). A held top twist is the stress-free one,
    ``Σ χ_j δ0_j``, as `equilibrium_diagram` holds it when it starts at ``H = N``.

    **Arguments:** `ch`; `coords` ``(D + 1,)``, a point near the fold (`SpecialPoint.coords` of
    a limit point of an `EquilibriumDiagram`, or a branch point); `control` ``"force"``
    (default) or ``"height"``; `twist`, `model` as the diagram's.

    **Returns:** a `LimitPoint` (check `converged`).
    """
    if not isinstance(ch, Chain):
        raise TypeError(f"ch must be a kresling_jax Chain, got {type(ch).__name__}")
    check_twist(twist)
    if control not in CONTROLS:
        raise ValueError(f"control must be one of {CONTROLS}, got {control!r}")
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    coords = jnp.asarray(coords, jnp.result_type(ch.R0))
    return _limit_point(ch, coords, control, twist, model)


class LimitLoads(eqx.Module):
    """The snap-through and snap-back points of one module compressed from its stress-free
    state under force control (`module_limit_loads`): `snap_through`, the first maximum of
    ``F`` below ``h = 1``; `snap_back`, the minimum of ``F`` that follows it (the closed module
    pulled open again). Each a `LimitPoint` of a chain of that one module."""

    snap_through: LimitPoint
    snap_back: LimitPoint


def _twist_equilibria(mod: KreslingModule, h, num: int = 181):
    """The minimum-energy relative twist at each height `h` ``(K,)``: the deepest of a grid of
    `num` twists on ``[-π, π)``, then three Newton steps on ``∂u/∂φ = 0`` (a start for
    `solve_limit_point`, which refines the point anyway)."""
    grid = jnp.linspace(-jnp.pi, jnp.pi, num, endpoint=False, dtype=h.dtype)
    phi = grid[jnp.argmin(module_energy(mod, h[:, None], grid[None, :]), axis=1)]
    du = jax.grad(lambda f, hh: module_energy(mod, hh, f))
    d2u = jax.grad(du)
    for _ in range(3):
        phi = phi - jax.vmap(du)(phi, h) / jax.vmap(d2u)(phi, h)
    return phi


def _scan(mod: KreslingModule, twist: str):
    """The problem of one module and the starts of its two folds: a scan of the force along
    the path on ``[max(h2, 0.3), 1)``, its largest value (the first maximum below 1) and the
    least below it. **Returns** ``(problem, (snap-through start, snap-back start))``."""
    dtype = jnp.result_type(mod.R0)
    ch = chain(mod, 1)
    p = problem(ch, "axial", jnp.asarray(twist == "locked"), _stress_free(ch, dtype)[:-1])
    const, fixed = jax.lax.stop_gradient(p), jax.lax.stop_gradient(mod)
    _, h2sq = second_stress_free_state(fixed)
    lo = jnp.clip(jnp.sqrt(jnp.clip(h2sq, 0.0, 1.0)), 0.3, 0.9)
    h = lo + (1.0 - lo) * jnp.linspace(0.0, 1.0, _GRID + 1, dtype=dtype)[:-1]
    phi = (_twist_equilibria(fixed, h) if twist == "free"
           else jnp.full_like(h, ch.signed_delta0[0]))
    ys = jnp.stack([phi, h], axis=1)
    F = jax.vmap(lambda y: force(const, y))(ys)
    top = jnp.argmax(F)
    bottom = jnp.argmin(jnp.where(jnp.arange(h.shape[0]) < top, F, jnp.inf))
    return p, (ys[top], ys[bottom])


@eqx.filter_jit
def _module_limit_loads(mod: KreslingModule, twist: str) -> LimitLoads:
    p, starts = _scan(mod, twist)
    both = jax.vmap(lambda y: solve_limit_point(p, y, "force"))(jnp.stack(starts))
    through, back = (jax.tree_util.tree_map(lambda a, k=k: a[k], both) for k in range(2))
    return LimitLoads(snap_through=through, snap_back=back)


@eqx.filter_jit
def _module_snap_through(mod: KreslingModule, twist: str) -> LimitPoint:
    p, (start, _) = _scan(mod, twist)
    return solve_limit_point(p, start, "force")


def module_limit_loads(mod: KreslingModule, *, twist: str = "free") -> LimitLoads:
    """The snap-through and snap-back loads of one module under force control (no contact:
    neither lies near the flat state), differentiable in the design (``δ0``, ``R0``, ``r_k``;
    radians) by the implicit function theorem on the extended system of each fold.

    A scan of the force along the equilibrium path on ``[max(h2, 0.3), 1)`` (``h2`` the
    second stress-free height; the twist at each height the deepest of a grid, refined) gives
    the start of Newton's method for each fold: the largest force (snap-through) and, below
    it, the smallest (snap-back). Jittable and vmappable over
    designs; `jax.grad` through it is exact at the fold (docs/model.md, "Differentiable limit
    loads").

    **Arguments:** `mod`, a `KreslingModule`; `twist` ``"free"`` (default) or ``"locked"``
    (held at ``χ δ0``).

    **Returns:** a `LimitLoads` (forces in ``k_a h0``, heights in ``h0``; check each point's
    `converged`: a design without a snap-back, such as a monostable one, has none).
    """
    if not isinstance(mod, KreslingModule):
        raise TypeError(f"mod must be a KreslingModule, got {type(mod).__name__}")
    check_twist(twist)
    return _module_limit_loads(mod, twist)


def module_snap_through(mod: KreslingModule, *, twist: str = "free") -> LimitPoint:
    """The snap-through point of `module_limit_loads` alone (the snap-back is not solved for,
    so that a design without one, whose Newton iterations for it fail, leaves the snap-through
    and its gradient intact): a `LimitPoint`, differentiable in the design. Arguments as
    `module_limit_loads`'."""
    if not isinstance(mod, KreslingModule):
        raise TypeError(f"mod must be a KreslingModule, got {type(mod).__name__}")
    check_twist(twist)
    return _module_snap_through(mod, twist)
