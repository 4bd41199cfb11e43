"""Static equilibrium of a chain whose top panel is held at a height (`constrained_equilibrium`),
the start of the constrained initial-state rules."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._types import Array, Bool, Float
from ..geometry import Chain
from ..modes import coordinate_energy
from ..statics import min_energy_twist


def _min_energy_twists(ch: Chain, heights: Float[Array, " N"]) -> Float[Array, " N"]:
    def one(j_params, h):
        delta0, r_k, r_c, chi = j_params
        mod = dataclasses.replace(ch.module(0), delta0=delta0, r_k=r_k, r_c=r_c)
        phi_pos, _ = min_energy_twist(dataclasses.replace(mod, chirality=1), h)
        return chi * phi_pos

    chi = ch.chirality_array.astype(ch.delta0.dtype)
    return jax.vmap(one)((ch.delta0, ch.r_k, ch.r_c, chi), heights)


class Equilibrium(eqx.Module):
    """A static equilibrium of a chain under a top-panel constraint (`constrained_equilibrium`).

    **Fields:**

    - `coords`: ``(N, 6)`` generalized coordinates ``(p1, p2, p3, γ, β, α)`` of the free panels
      (radians for the angles; `kresling_jax.modes.coordinate_energy`).
    - `energy`: potential energy (strain + contact) there.
    - `gradient`: largest ``|∂U/∂x|`` over the free coordinates (0 at an equilibrium).
    - `min_eigenvalue`: least eigenvalue of the Hessian over the free coordinates (``> 0``: a
      stable equilibrium; the rigid-body coordinates held by the constraint are excluded).
    - `stable`: ``min_eigenvalue > 0`` and the gradient small (``< 1e-8`` in float64).
    """

    coords: Float[Array, "N 6"]
    energy: Float[Array, ""]
    gradient: Float[Array, ""]
    min_eigenvalue: Float[Array, ""]
    stable: Bool[Array, ""]


def _free_mask(N: int, axisymmetric: bool) -> np.ndarray:
    """The coordinates a constrained equilibrium may move: every inner panel's, and the top
    panel's but its height (its twist is in the set too; where it is held, `_frozen` freezes
    it); with `axisymmetric` the heights and twists only."""
    mask = np.ones((N, 6), bool)
    if axisymmetric:
        mask[:, [0, 1, 4, 5]] = False
    mask[-1, 2] = False  # top height held
    return mask


def _frozen(idx: np.ndarray, N: int, hold_twist) -> Bool[Array, " F"]:
    """Which of the coordinates ``idx`` (flat indices into ``(N, 6)``) are held although in the
    free set: the top twist where `hold_twist` (a traced boolean: one program either way)."""
    return jnp.asarray(idx == 6 * (N - 1) + 3) & hold_twist


def _descend(energy, x0, num_iter: int, perturbation, frozen):
    """Damped Newton descent that follows the gradient flow ``ẋ = -∇U`` from ``x0``: backward
    Euler steps ``Δ = -(H + I/τ)⁻¹ ∇U`` with ``τ`` grown by 25 % after every step that lowers the
    energy (and quartered otherwise); ``H + I/τ`` is kept positive definite. Small ``τ`` at the
    start keeps the path close to the flow, so it ends in the basin the start lies in; large
    ``τ`` at the end makes it Newton's method.

    After `num_iter` steps, a point stuck on a saddle (a symmetric start cannot leave it) is
    stepped off by `perturbation` along the most unstable direction (its largest entry made
    positive) and descended again for `num_iter` steps; the second end point is kept if the
    first was a saddle and it lies lower. Both descents and the step between them run in one
    loop: each iteration evaluates the Hessian once (its eigenpairs give both the shift and
    the unstable direction) and the energy and gradient once, at the new point (the gradient
    is carried to the next iteration), so the compiled program holds one copy of each.
    The `frozen` coordinates (on which `energy` does not depend: held ones) have a zero gradient
    and a zero Hessian row, so they do not move, and they are never the unstable direction."""
    value_and_grad = jax.value_and_grad(energy)
    hess = jax.hessian(energy)
    eye = jnp.eye(x0.shape[0], dtype=x0.dtype)
    tau0 = jnp.asarray(0.1, x0.dtype)

    def body(i, carry):
        # (x, U(x), ∇U(x), τ) of the descent, and the first descent's end point, its energy
        # and least Hessian eigenvalue (recorded at the step off it).
        x, e, g, tau, x_first, e_first, lam_first = carry
        H = hess(x)
        # The frozen coordinates' eigenvalues raised out of the way: the least one is the free
        # coordinates' (the shift is then what the zero eigenvalues of the frozen rows would
        # give: they never undercut a negative one, and 1/τ > 0 wins over them otherwise).
        lam, vec = jnp.linalg.eigh(_raise_frozen(H, frozen))
        step_off = i == num_iter
        mu = jnp.maximum(1.0 / tau, -2.0 * lam[0])
        v = vec[:, 0] * jnp.sign(vec[jnp.argmax(jnp.abs(vec[:, 0])), 0])
        x_new = jnp.where(step_off, x + perturbation * v, x - jnp.linalg.solve(H + mu * eye, g))
        e_new, g_new = value_and_grad(x_new)
        # Accept within rounding of the energy too (near the minimum Newton steps change it by
        # less than its last digit), as long as the gradient shrinks.
        close = (e_new <= e + 1e-13 * (1.0 + jnp.abs(e))) & (
            jnp.max(jnp.abs(g_new)) < jnp.max(jnp.abs(g)))
        better = step_off | (jnp.isfinite(e_new) & ((e_new <= e) | close))
        tau = jnp.where(step_off, tau0,
                        jnp.where(better, jnp.minimum(1.25 * tau, 1e12), 0.25 * tau))
        return (jnp.where(better, x_new, x), jnp.where(better, e_new, e),
                jnp.where(better, g_new, g), tau, jnp.where(step_off, x, x_first),
                jnp.where(step_off, e, e_first), jnp.where(step_off, lam[0], lam_first))

    e0, g0 = value_and_grad(x0)
    inf = jnp.asarray(jnp.inf, x0.dtype)
    x2, e2, _, _, x1, e1, lam1 = jax.lax.fori_loop(0, 2 * num_iter + 1, body,
                                                   (x0, e0, g0, tau0, x0, e0, inf))
    return jnp.where((lam1 < 0) & (e2 < e1), x2, x1)


def _raise_frozen(H: Float[Array, "F F"], frozen: Bool[Array, " F"]) -> Float[Array, "F F"]:
    """The Hessian `H` with the diagonal of its `frozen` coordinates (whose rows and columns are
    zero) raised above every eigenvalue of the rest (a Gershgorin bound): its eigenpairs are
    those of the free coordinates, and the frozen ones' come last."""
    bound = jnp.max(jnp.sum(jnp.abs(H), axis=1)) + 1.0
    return H + jnp.diag(jnp.where(frozen, bound, 0.0))


@eqx.filter_jit
def _constrained_equilibrium(ch, compression, top_twist, hold_twist, axisymmetric,
                             perturbation, num_iter):
    N = ch.num_modules
    dtype = ch.R0.dtype
    compression = jnp.asarray(compression, dtype)
    phi = _min_energy_twists(ch, compression)
    target = jnp.sum(ch.signed_delta0) if top_twist is None else jnp.asarray(top_twist, dtype)
    phi = jnp.where(hold_twist, phi + (target - jnp.sum(phi)) / N, phi)
    start = (jnp.zeros((N, 6), dtype).at[:, 2].set(jnp.cumsum(compression))
             .at[:, 3].set(jnp.cumsum(phi)))
    if N > 1:
        start = start.at[:-1, 2].add(-perturbation * compression[0])

    def energy_on(mask):
        idx = np.flatnonzero(mask.ravel())
        frozen = _frozen(idx, N, hold_twist)
        held = start.ravel()[idx]

        def assemble(x):
            x = jnp.where(frozen, held, x)
            return start.ravel().at[idx].set(x).reshape(N, 6)

        return (lambda x: coordinate_energy(ch, assemble(x))), assemble, idx, frozen

    energy, assemble, idx, frozen = energy_on(_free_mask(N, axisymmetric))
    coords = assemble(_descend(energy, start.ravel()[idx], num_iter, perturbation, frozen))
    # Equilibrium and stability are judged in all six coordinates of every free panel.
    full_energy, _, full_idx, frozen = energy_on(_free_mask(N, False))
    xf = coords.ravel()[full_idx]
    g = jnp.max(jnp.abs(jax.grad(full_energy)(xf)))
    lam = jnp.min(jnp.linalg.eigvalsh(_raise_frozen(jax.hessian(full_energy)(xf), frozen)))
    gtol = 1e-8 if dtype == jnp.float64 else 1e-3
    return Equilibrium(coords=coords, energy=full_energy(xf), gradient=g, min_eigenvalue=lam,
                       stable=(lam > 0) & (g < gtol))


def constrained_equilibrium(
    ch: Chain,
    compression: Float[Array, " N"],
    *,
    hold_twist: bool = False,
    top_twist: Float[Array, ""] | None = None,
    perturbation: float = 0.05,
    axisymmetric: bool | None = None,
    num_iter: int = 400,
) -> Equilibrium:
    """Static equilibrium of a chain whose top panel is held at height ``Σ_j compression_j``.

    Every inner panel's six coordinates and the top panel's sideways position and tilt are free;
    the top panel's twist is free too unless `hold_twist`. The start is the uniform state (every
    module at its prescribed height; relative twists at each module's minimum-energy twist,
    shifted equally so that they add up to the held top twist), with the inner panels lowered
    by ``perturbation · compression_0`` (the bottom module shortened, the top one lengthened:
    where the uniform state is unstable the chain localises and this picks the bottom module to
    go first). A damped Newton descent that follows the gradient flow (`_descend`) takes it to
    the equilibrium in whose basin the start lies (where it ends on a saddle it steps off along
    the most unstable direction and descends again); `Equilibrium` reports the gradient and the
    least Hessian eigenvalue over all free coordinates (with `axisymmetric`, an off-axis
    instability shows there although the descent cannot follow it).

    **Arguments:**

    - `ch`: the `Chain`; `compression`: ``(N,)`` module heights of the uniform start (fractions
      of the stress-free height).
    - `hold_twist`: hold the top panel's twist (default False).
    - `top_twist`: the held top twist in radians (default: the stress-free ``Σ χ_j δ0_j``).
    - `perturbation`: symmetry-breaking shortening of the bottom module at the start, as a
      fraction of its height (default 0.05).
    - `axisymmetric`: descend in heights and twists only (off-axis coordinates stay zero, as
      they do by symmetry for uniform trusses). Default: `Chain.is_uniform`.
    - `num_iter`: descent iterations (default 400; >= 1), and as many again after a step
      off a saddle.

    **Returns:** an `Equilibrium`.
    """
    if isinstance(num_iter, bool) or not isinstance(num_iter, int) or num_iter < 1:
        raise ValueError(f"num_iter must be a positive integer, got {num_iter!r}")
    if axisymmetric is None:
        axisymmetric = ch.is_uniform
    # The hold is traced (free and held top twist share one program); the free set's size
    # (`axisymmetric`) and the iteration count are static. The compression is passed in the
    # chain's dtype and never weakly typed, so that a Python-scalar fill (`jnp.full`) and a
    # NumPy array share the program too.
    compression = jnp.asarray(compression, ch.R0.dtype)
    return _constrained_equilibrium(ch, compression, top_twist, jnp.asarray(bool(hold_twist)),
                                    bool(axisymmetric), float(perturbation), int(num_iter))

