"""Branch switching at a branch point: the directions of every branch through it, from the
algebraic bifurcation equation (smooth branch points) or from the one-sided tangents of the
contact patterns (branch points on a contact kink) (docs/model.md, "Equilibrium paths": its
paragraph on branch switching).
"""

from __future__ import annotations

import itertools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._types import Array, Float
from ._system import AUTO, OFF, ON, Problem, energy, force, local, residual, switching

KINK_MAX = 4  # modules on one contact kink whose contact patterns are enumerated


class Analysis(eqx.Module):
    """What `analyse` returns at a branch point ``y*`` (the largest multiplicity ``M``
    considered, ``D`` coordinates, ``N`` modules):

    - `y`: the branch point, refined (`refine`; a point on a contact kink as given), and
      `refined` the residual of the refinement there; `force`, `energy` there;
    - `singular_values` ``(D,)``, descending, of the Jacobian in the arc-length metric;
    - `right` ``(M + 1, D + 1)``: the right singular vectors of the ``M + 1`` smallest (the
      smallest last; unscaled directions of ``y``, unit in the arc-length metric), `left`
      ``(M, D)`` the left ones of the ``M`` smallest: a basis of the null space of the
      Jacobian and of its transpose (the null eigenvectors of the Hessian) at a branch point
      of multiplicity ``M``;
    - `tensor` ``(M, M + 1, M + 1)``: ``ψ_i · D²r(y*)[φ_k, φ_l]``, the coefficients of the
      algebraic bifurcation equation on those bases;
    - `patterns` ``(2^KINK_MAX, D + 1)``: the tangent (unit, arc-length metric) of the curve
      of each contact pattern of the modules on a kink (bit ``j`` of the row number: the
      ``j``-th module on the kink in contact);
    - `switching_gradient` ``(N, D + 1)``: the gradients of the switching functions.
    """

    y: Float[Array, " D+1"]
    refined: Float[Array, ""]
    force: Float[Array, ""]
    energy: Float[Array, ""]
    singular_values: Float[Array, " D"]
    right: Float[Array, "M+1 D+1"]
    left: Float[Array, "M D"]
    tensor: Float[Array, "M M+1 M+1"]
    patterns: Float[Array, "Q D+1"]
    switching_gradient: Float[Array, "N D+1"]


def refine(p: Problem, y, projector, num_steps: int = 8):
    """A branch point near `y`: Gauss-Newton steps on ``r(y) = 0``, ``Jᵀ(y) ψ = 0``,
    ``|ψ| = 1`` (over ``y`` and the left null vector ``ψ`` of the Jacobian ``J = ∂r/∂y``;
    overdetermined by one, and with a zero residual exactly at a branch point), from the least
    left singular vector at `y`, ``y`` kept in the range of `projector` (the symmetry of the
    branch that arrived: with a continuum of branches through the point, as a tilting of an
    axisymmetric chain has, the steps would drift along it). **Returns** ``(y*, residual)``:
    the largest entry of that residual, as a check."""
    N = p.num_modules
    auto = jnp.zeros((N,), jnp.int32) + AUTO
    D = y.shape[0] - 1
    y = projector @ y
    U, _, _ = jnp.linalg.svd(local(p, y, auto).jacobian, full_matrices=True)

    def fn(z):
        yy, psi = z[:D + 1], z[D + 1:]
        r, pull = jax.vjp(lambda v: residual(p, v), yy)
        return jnp.concatenate([r, pull(psi)[0], jnp.reshape(psi @ psi - 1.0, (1,))])

    def step(_, z):
        dz = jnp.linalg.lstsq(jax.jacfwd(fn)(z), fn(z))[0]
        dz = jnp.concatenate([projector @ dz[:D + 1], dz[D + 1:]])
        return jnp.where(jnp.all(jnp.isfinite(dz)), z - dz, z)

    z = jax.lax.fori_loop(0, num_steps, step, jnp.concatenate([y, U[:, -1]]))
    return z[:D + 1], jnp.max(jnp.abs(fn(z)))


def _analyse_one(p: Problem, y, on_kink, projector, M: int) -> Analysis:
    N = p.num_modules
    D = y.shape[0] - 1
    w = p.weights
    auto = jnp.zeros((N,), jnp.int32) + AUTO
    y_ref, res = refine(p, y, projector)
    y = jnp.where(jnp.any(on_kink), y, y_ref)
    J = local(p, y, auto).jacobian / w[None, :]
    U, S, Vt = jnp.linalg.svd(J, full_matrices=True)
    right = Vt[D - M:] / w[None, :]
    left = U[:, D - M:].T

    def second(u, v):
        return jax.jvp(lambda z: jax.jvp(lambda q: residual(p, q), (z,), (u,))[1], (y,), (v,))[1]

    pairs = jax.vmap(lambda u: jax.vmap(lambda v: second(u, v))(right))(right)
    tensor = jnp.einsum("id,kld->ikl", left, pairs)

    rank = jnp.cumsum(on_kink) - 1  # of each module among those on the kink

    def pattern_tangent(q):
        bits = (q >> jnp.clip(rank, 0, KINK_MAX - 1)) & 1
        pattern = jnp.where(on_kink, jnp.where(bits == 1, ON, OFF), AUTO).astype(jnp.int32)
        Jq = local(p, y, pattern).jacobian / w[None, :]
        return jnp.linalg.svd(Jq, full_matrices=True)[2][-1] / w

    patterns = jax.vmap(pattern_tangent)(jnp.arange(2**KINK_MAX))
    Sg = jax.jacfwd(lambda v: switching(p, v))(y)
    return Analysis(y=y, refined=jnp.where(jnp.any(on_kink), 0.0, res), force=force(p, y),
                    energy=energy(p, y, auto), singular_values=S,
                    right=right, left=left, tensor=tensor, patterns=patterns,
                    switching_gradient=jnp.where(jnp.isfinite(Sg), Sg, 0.0))


@eqx.filter_jit
def analyse(p: Problem, y, on_kink, projector, M: int) -> Analysis:
    """`Analysis` of the branch point `y` ``(D + 1,)``, the modules on a contact kink
    `on_kink` ``(N,)`` (bool), refined within the range of `projector` ``(D + 1, D + 1)``,
    multiplicities up to `M` (static)."""
    return _analyse_one(p, y, on_kink, projector, M)


def _starts(n: int, rng: np.random.Generator) -> np.ndarray:
    """Starting directions on the unit sphere of ``R^n`` for the bifurcation equation: every
    vector of entries in ``{-1, 0, 1}`` up to sign, and a few random ones."""
    grid = [np.array(v, float) for v in itertools.product((-1, 0, 1), repeat=n)]
    grid = [v for v in grid if np.any(v) and v[np.nonzero(v)[0][0]] > 0]
    extra = rng.standard_normal((4 * n, n))
    starts = np.concatenate([np.array(grid), extra])
    return starts / np.linalg.norm(starts, axis=1, keepdims=True)


def bifurcation_directions(tensor: np.ndarray, m: int, *, tol: float = 1e-10):
    """The solutions ``a`` (unit, up to sign) of the algebraic bifurcation equation
    ``aᵀ T_i a = 0``, ``i < m``, on the ``m + 1`` smallest directions of `tensor` (an
    `Analysis.tensor`, the smallest last), by Newton's method from `_starts`.

    **Returns** ``(directions (L, m + 1), degenerate)``: the isolated solutions, and whether some
    solutions were not isolated (a continuum of branches, as off-axis buckling of an
    axisymmetric chain has: any direction of the null space)."""
    M = tensor.shape[0]
    T = tensor[M - m:, M - m:, M - m:]
    T = 0.5 * (T + np.swapaxes(T, 1, 2))
    rng = np.random.default_rng(0)
    found, degenerate = [], False
    for a in _starts(m + 1, rng):
        for _ in range(60):
            F = np.concatenate([np.einsum("ikl,k,l->i", T, a, a), [0.5 * (a @ a - 1.0)]])
            Jac = np.concatenate([2.0 * np.einsum("ikl,l->ik", T, a), a[None, :]])
            try:
                da = np.linalg.lstsq(Jac, -F, rcond=None)[0]
            except np.linalg.LinAlgError:
                break
            a = a + da
            if np.max(np.abs(da)) < 1e-14:
                break
        F = np.concatenate([np.einsum("ikl,k,l->i", T, a, a), [0.5 * (a @ a - 1.0)]])
        scale = max(np.max(np.abs(T)), 1e-300)
        if np.max(np.abs(F[:-1])) > tol * scale or abs(F[-1]) > 1e-12:
            continue
        a = a / np.linalg.norm(a)
        Jac = np.concatenate([2.0 * np.einsum("ikl,l->ik", T, a), a[None, :]])
        sv = np.linalg.svd(Jac, compute_uv=False)
        if sv[-1] < 1e-6 * sv[0]:
            degenerate = True
            continue
        if not any(abs(a @ b) > 1 - 1e-8 for b in found):
            found.append(a)
    return np.array(found).reshape(-1, m + 1), degenerate


def smooth_candidates(an: Analysis, m: int) -> np.ndarray:
    """Unit directions (arc-length metric) of the lines through a smooth branch point of
    multiplicity `m` (host arrays of one `Analysis`): the isolated solutions of the
    bifurcation equation, and, where a continuum of solutions exists, its representatives
    along the null eigenvectors."""
    right = np.asarray(an.right)
    M = right.shape[0] - 1
    basis = right[M - m:]  # the m + 1 smallest, in the order of `tensor`
    dirs, degenerate = bifurcation_directions(np.asarray(an.tensor), m)
    lines = [a @ basis for a in dirs]
    if degenerate:
        left = np.asarray(an.left)[M - m:]
        for psi in left:
            lines.append(np.concatenate([psi, [0.0]]))
    return np.array(lines).reshape(-1, right.shape[1])


def kink_candidates(an: Analysis, on_kink: np.ndarray, weights: np.ndarray):
    """Unit directions (arc-length metric) of the half-branches leaving a branch point on a
    contact kink: for every pattern of the modules on the kink (each in contact or not; the
    first `KINK_MAX` of them), the tangent of that pattern's curve, in the sense that keeps
    every such module on its side. **Returns** ``(directions (L, D + 1), patterns (L, N))``."""
    on_kink = np.asarray(on_kink, bool)
    where = np.flatnonzero(on_kink)[:KINK_MAX]
    G = np.asarray(an.switching_gradient)[where]
    out, pats = [], []
    for q in range(2 ** where.size):
        bits = (q >> np.arange(where.size)) & 1
        t = np.asarray(an.patterns[q])
        t = t / np.sqrt(np.sum((weights * t) ** 2))
        for sgn in (1.0, -1.0):
            d = sgn * t
            rate = G @ d
            want = np.where(bits == 1, -1.0, 1.0)
            if np.all(rate * want > 1e-6):
                out.append(d)
                pattern = np.full(on_kink.shape, AUTO)
                pattern[where] = np.where(bits == 1, ON, OFF)
                pats.append(pattern)
    D1 = weights.shape[0]
    return np.array(out).reshape(-1, D1), np.array(pats, int).reshape(-1, on_kink.shape[0])
