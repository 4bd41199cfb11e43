"""The equilibrium set of a chain under a top-panel constraint in the coordinates
``y = (x, H)`` that every continuation works in: energy (with a contact pattern for one-sided
derivatives at contact kinks), residual, Jacobian, the two controls' Hessians and their
unstable directions, tangents and switching functions (docs/model.md, "Equilibrium paths").

Coordinates: the reduced axial model takes `kresling_jax.compression`'s free coordinates
``x = (z_1 … z_{N-1}, γ_1 … γ_N)``; the full model every free panel's six coordinates
``(p1, p2, p3, γ, β, α)`` (as `kresling_jax.modes`) but the top height. ``H`` (the top height)
comes last. Angles in **radians**. Everything is pure and traceable.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp

from .._types import Array, Float, Int
from ..compression._system import energy as axial_energy
from ..compression._system import pose as axial_pose
from ..energy import contact_distances, potential_energy
from ..geometry import Chain
from ..rotations import euler_to_matrix

MODELS = ("axial", "full")
# Contact pattern of a module: the model's own (a kink at h = t0), or held on or off (one-sided
# derivatives at a kink).
AUTO, ON, OFF = 0, 1, 2


class Problem(eqx.Module):
    """A chain under a top-panel constraint (`problem`): `mask` ``(D,)`` marks the free
    coordinates of ``x`` (0: held: the top twist locked, and every coordinate of an inert
    module's upper panel), `held` ``(D,)`` the values held, `weights` ``(D + 1,)`` the
    arc-length metric of ``y`` (1 on lengths, ``R0`` on angles, so that arc length is a
    displacement of the panels' rims), `active` ``(N,)`` 1 for a module of the chain and 0
    for an inert one (`padded`), `model` (static) ``"axial"`` or ``"full"``."""

    chain: Chain
    mask: Float[Array, " D"]
    held: Float[Array, " D"]
    weights: Float[Array, " D+1"]
    active: Float[Array, " N"]
    model: str = eqx.field(static=True)

    @property
    def num_modules(self) -> int:
        return self.chain.num_modules

    @property
    def size(self) -> int:
        """``D``, the number of coordinates of ``x``."""
        return self.mask.shape[0]


def coordinate_count(N: int, model: str) -> int:
    return 2 * N - 1 if model == "axial" else 6 * N - 1


def _top_index(N: int) -> int:
    return 6 * (N - 1) + 2  # the top panel's p3 among the full coordinates


def slots(N: int) -> int:
    """The number of modules a chain of `N` is padded to (`padded`): 4, 8, 16, …; chains of
    up to 4 modules share one compiled continuation."""
    return max(4, 1 << (N - 1).bit_length())


def padded(ch: Chain, num: int) -> tuple[Chain, Float[Array, " S"]]:
    """`ch` with ``num - N`` inert modules below it (no trusses, no contact; the continuation
    holds their upper panels on the base), so that chains of different sizes share one
    compiled program; and the ``(num,)`` mask of the chain's own modules."""
    pad = num - ch.num_modules
    dtype = ch.delta0.dtype

    def front(a, fill):
        return jnp.concatenate([jnp.full((pad,) + a.shape[1:], fill, a.dtype), a])

    out = dataclasses.replace(
        ch, delta0=front(ch.delta0, ch.delta0[0]), r_k=front(ch.r_k, 1.0),
        r_c=front(ch.r_c, 1.0), chirality=(1,) * pad + tuple(ch.chirality),
        k_vertical=front(ch.k_vertical, 0.0), k_diagonal=front(ch.k_diagonal, 0.0),
        c_vertical=front(ch.c_vertical, 0.0), c_diagonal=front(ch.c_diagonal, 0.0),
        damping_scale=front(ch.damping_scale, 1.0))
    return out, (jnp.arange(num) >= pad).astype(dtype)


def problem(ch: Chain, model: str, locked, held_x: Float[Array, " D"],
            active=None) -> Problem:
    """The `Problem` of `ch` in `model`, the top twist held at its value in `held_x` where
    `locked` (a bool, may be traced), and every coordinate of the upper panel of a module
    that `active` ``(N,)`` marks inert held at its value in `held_x` too."""
    N = ch.num_modules
    dtype = held_x.dtype
    D = coordinate_count(N, model)
    active = jnp.ones((N,), dtype) if active is None else jnp.asarray(active, dtype)
    if model == "axial":
        k = jnp.arange(D)
        twist = k == D - 1
        angle = k >= N - 1
        panel = jnp.where(angle, k - (N - 1), k)  # 0-based module whose upper panel it moves
    else:
        k = jnp.delete(jnp.arange(6 * N), _top_index(N))
        twist = k == 6 * (N - 1) + 3
        angle = (k % 6) >= 3
        panel = k // 6
    inert = active[panel] == 0
    mask = jnp.where((twist & locked) | inert, 0.0, 1.0).astype(dtype)
    w = jnp.where(angle, ch.R0, 1.0).astype(dtype)
    return Problem(chain=ch, mask=mask, held=held_x * (1 - mask),
                   weights=jnp.concatenate([w, jnp.ones((1,), dtype)]), active=active,
                   model=model)


def full_coords(N: int, y: Float[Array, " D+1"]) -> Float[Array, "N 6"]:
    """The full model's ``(N, 6)`` panel coordinates of ``y``."""
    i = _top_index(N)
    q = jnp.concatenate([y[:i], y[-1:], y[i:-1]])
    return q.reshape(N, 6)


def embed_axial(N: int, y: Float[Array, " 2N"]) -> Float[Array, " 6N"]:
    """An axial ``y`` (``2N`` entries) as the full model's ``y`` (off-axis coordinates zero)."""
    z, g = axial_pose(y[:-1], y[-1], N)
    q = jnp.zeros((N, 6), y.dtype).at[:, 2].set(z[1:]).at[:, 3].set(g[1:])
    flat = q.reshape(-1)
    i = _top_index(N)
    return jnp.concatenate([jnp.delete(flat, i), flat[i:i + 1]])


def module_coords(p: Problem, y) -> tuple[Float[Array, " N"], Float[Array, " N"]]:
    """Module heights ``h_j`` (the rise of panel ``j`` over panel ``j - 1``) and relative twists
    ``φ_j`` (radians) of ``y``, bottom first."""
    N = p.num_modules
    if p.model == "axial":
        z, g = axial_pose(y[:-1], y[-1], N)
        return jnp.diff(z), jnp.diff(g)
    q = full_coords(N, y)
    zero = jnp.zeros((1,), y.dtype)
    return (jnp.diff(jnp.concatenate([zero, q[:, 2]])),
            jnp.diff(jnp.concatenate([zero, q[:, 3]])))


def _contact_term(ch: Chain, d, pattern):
    """``max(t0 - d, 0)²``, held on (``(t0 - d)²``) or off (0) per module by `pattern`."""
    gap = ch.thickness - d
    pat = pattern.reshape(pattern.shape + (1,) * (d.ndim - 1))
    return jnp.where(pat == ON, gap**2, jnp.where(pat == OFF, 0.0, jax.nn.relu(gap) ** 2))


def energy(p: Problem, y: Float[Array, " D+1"], pattern: Int[Array, " N"]) -> Float[Array, ""]:
    """``U(y)``, strain plus contact energy (``k_a h0²``), the contact of each module as
    `pattern` says (`AUTO` everywhere: the model's own energy; an inert module has none)."""
    ch = p.chain
    pattern = jnp.where(p.active > 0, pattern, OFF)
    bare = eqx.tree_at(lambda c: c.contact_stiffness, ch, jnp.zeros_like(ch.contact_stiffness))
    N = ch.num_modules
    if p.model == "axial":
        h, _ = module_coords(p, y)
        contact = 0.5 * ch.contact_stiffness * ch.n * jnp.sum(_contact_term(ch, h, pattern))
        return axial_energy(bare, y[:-1], y[-1]) + contact
    q = full_coords(N, y)
    positions = jnp.concatenate([jnp.zeros((1, 3), y.dtype), q[:, :3]])
    rotations = jnp.concatenate([jnp.eye(3, dtype=y.dtype)[None], euler_to_matrix(q[:, 3:])])
    d_up, d_low = contact_distances(ch, positions, rotations)
    contact = 0.25 * ch.contact_stiffness * (jnp.sum(_contact_term(ch, d_up, pattern))
                                             + jnp.sum(_contact_term(ch, d_low, pattern)))
    return potential_energy(bare, positions, rotations) + contact


def residual(p: Problem, y, pattern=None) -> Float[Array, " D"]:
    """The equilibrium equations ``r(y) = 0``: ``∂U/∂x`` on the free coordinates, ``x - held``
    on the held one (so that their Jacobian is regular)."""
    pattern = jnp.zeros((p.num_modules,), jnp.int32) if pattern is None else pattern
    g = jax.grad(lambda v: energy(p, v, pattern))(y)[:-1]
    return p.mask * g + (1 - p.mask) * (y[:-1] - p.held)


def force(p: Problem, y) -> Float[Array, ""]:
    """``F = -∂U/∂H``, the axial force of the chain on the top panel (``k_a h0``; ``> 0``: it
    pushes the panel up)."""
    pattern = jnp.zeros((p.num_modules,), jnp.int32)
    return -jax.grad(lambda v: energy(p, v, pattern))(y)[-1]


def switching(p: Problem, y) -> Float[Array, " N"]:
    """``h_j - t0`` for every module: where it changes sign the contact energy has a kink
    (``inf`` without contact: no kink)."""
    h, _ = module_coords(p, y)
    ch = p.chain
    return jnp.where((ch.contact_stiffness > 0) & (p.active > 0), h - ch.thickness, jnp.inf)


class Local(eqx.Module):
    """Everything the continuation needs at one point ``y`` (`local`), for one contact pattern.

    **Fields** (``D`` coordinates of ``x``): `residual` ``(D,)``; `jacobian` ``(D, D + 1)``
    ``∂r/∂y``; `force` ``F``; `force_gradient` ``(D + 1,)`` ``∂F/∂y``; `hessian` ``(D, D)``
    ``∂²U/∂x²`` over the free coordinates (the Hessian of displacement control; a held
    coordinate's row and column are the identity scaled past every free eigenvalue) and
    `eigenvalues`, `eigenvectors` its ascending eigenpairs; `stiffness` the tangent stiffness
    ``k_t = -dF/dH = ∂²U/∂H² - ∂²U/∂H∂x K⁻¹ ∂²U/∂x∂H``, the Schur complement that the Hessian
    of force control over ``(x, H)`` adds to `hessian`."""

    residual: Float[Array, " D"]
    jacobian: Float[Array, "D D+1"]
    force: Float[Array, ""]
    force_gradient: Float[Array, " D+1"]
    hessian: Float[Array, "D D"]
    eigenvalues: Float[Array, " D"]
    eigenvectors: Float[Array, "D D"]
    stiffness: Float[Array, ""]


def local(p: Problem, y, pattern) -> Local:
    """The `Local` quantities of `p` at `y` with contact `pattern`, from one forward-over-reverse
    Hessian of ``U`` over ``y``."""
    def grad_fn(v):
        gv = jax.grad(lambda u: energy(p, u, pattern))(v)
        return gv, gv

    hess, gy = jax.jacfwd(grad_fn, has_aux=True)(y)
    m = p.mask
    Kxx = hess[:-1, :-1]
    bound = 2.0 * (1.0 + jnp.max(jnp.sum(jnp.abs(Kxx), axis=1)))  # Gershgorin
    K = m[:, None] * Kxx * m[None, :] + jnp.diag((1.0 - m) * bound)
    cross = m * hess[:-1, -1]
    J = jnp.concatenate([m[:, None] * Kxx + jnp.diag(1.0 - m), cross[:, None]], axis=1)
    k_t = hess[-1, -1] - cross @ jnp.linalg.solve(K, cross)
    lam, vec = jnp.linalg.eigh(K)
    return Local(residual=m * gy[:-1] + (1 - m) * (y[:-1] - p.held), jacobian=J,
                 force=-gy[-1], force_gradient=-hess[-1], hessian=K, eigenvalues=lam,
                 eigenvectors=vec, stiffness=k_t)


def eigen_tolerance(eigenvalues) -> Float[Array, ""]:
    """Eigenvalues below minus this are unstable directions (round-off of the Hessian)."""
    eps = jnp.finfo(eigenvalues.dtype).eps
    return 100.0 * eps * (1.0 + jnp.max(jnp.abs(eigenvalues)))


def unstable_counts(loc: Local) -> Int[Array, " 2"]:
    """The number of unstable directions under displacement and under force control: the
    negative eigenvalues of `Local.hessian`, and of the force control's Hessian over
    ``(x, H)``, which has one more where ``k_t < 0`` (Haynsworth's inertia additivity)."""
    n_d = jnp.sum(loc.eigenvalues < -eigen_tolerance(loc.eigenvalues)).astype(jnp.int32)
    return jnp.stack([n_d, n_d + (loc.stiffness < 0).astype(jnp.int32)])


def tangent(p: Problem, loc: Local, reference) -> Float[Array, " D+1"]:
    """The unit tangent (in the arc-length metric) of the equilibrium curve at `loc`: the null
    vector of the Jacobian, bordered by `reference` (its sign: ``t · W² reference > 0``)."""
    w = p.weights
    Js = loc.jacobian / w[None, :]
    ref = reference * w
    A = jnp.concatenate([Js, ref[None, :]], axis=0)
    rhs = jnp.zeros((A.shape[0],), A.dtype).at[-1].set(1.0)
    ts = jnp.linalg.solve(A, rhs)
    ts = ts / jnp.linalg.norm(ts)
    return ts / w


def fold_tests(p: Problem, loc: Local, t) -> Float[Array, " 2"]:
    """The two fold test functions along the tangent `t`: ``dH/ds`` (a fold of the top height:
    a limit point under displacement control) and ``dF/ds`` (of the force: under force
    control)."""
    return jnp.stack([t[-1], loc.force_gradient @ t])
