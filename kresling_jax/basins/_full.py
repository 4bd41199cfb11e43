"""Lane-wise physics of the full 6-DOF model (docs/model.md's truss model): right-hand side,
panel contact and total energy of lane batches ``(13, N, W)`` (`kresling_jax.dynamics` layout
``[p, q, v, ω_B]`` per panel), forces by autodiff of lane-wise energies."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..rotations import quat_matrix_rows
from ._axial import _lane_sqrt


def _cross(a, b):
    return jnp.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                      a[0] * b[1] - a[1] * b[0]])


def _rotate(R, v, transpose=False):
    """``R v`` (or ``Rᵀ v``) of rotations ``R (3, 3, N, W)`` and vectors ``v (3, N, W)``, written
    out elementwise: an ``einsum`` here lowers to a batched 3×3 ``dot`` with lanes-first copies
    around it, which made the right-hand side twice as slow on CPU."""
    M = (lambda a, b: R[b, a]) if transpose else (lambda a, b: R[a, b])
    return jnp.stack([M(a, 0) * v[0] + M(a, 1) * v[1] + M(a, 2) * v[2] for a in range(3)])


def _full_frame(n, p, y):
    """Panel rotations ``(3, 3, N, W)``, node offsets ``r = R b (3, n, N, W)`` and base nodes
    ``(3, n, 1, W)`` of a full lane batch ``y (13, N, W)`` (docs/model.md's truss model)."""
    q = y[3:7] / jnp.sqrt(jnp.sum(y[3:7] ** 2, axis=0))
    R = jnp.stack([jnp.stack(row) for row in quat_matrix_rows(*q)])  # (3, 3, N, W)
    theta = 2.0 * np.pi * np.arange(n) / n
    bx = jnp.asarray(np.cos(theta), y.dtype)[:, None, None] * p.R0  # (n, 1, W)
    by = jnp.asarray(np.sin(theta), y.dtype)[:, None, None] * p.R0
    r = R[:, 0, None] * bx + R[:, 1, None] * by  # node offsets (3, n, N, W)
    base = jnp.stack([bx + 0 * r[0, :, :1], by + 0 * r[0, :, :1], 0 * r[0, :, :1]])
    return R, r, base


def _full_truss_vectors(base, X_up):
    """Lower-to-upper vectors ``(3, n, N, W)`` of the vertical and the diagonal trusses
    (right-handed: diagonal ``i`` joins lower node ``i`` to upper node ``i + 1``) from the
    upper nodes ``X_up (3, n, N, W)`` of every module (panel ``j``'s nodes)."""
    X_low = jnp.concatenate([base, X_up[:, :, :-1]], 2)
    return X_up - X_low, jnp.roll(X_up, -1, axis=1) - X_low


def _full_lengths(base, X_up):
    da, db = _full_truss_vectors(base, X_up)
    return _lane_sqrt(jnp.sum(da * da, axis=0)), _lane_sqrt(jnp.sum(db * db, axis=0))


def _full_strain(p, La, Lb):
    """Strain energy ``(W,)`` of trusses of lengths ``La, Lb (n, N, W)``: uniform, or with the
    per-truss stiffness factors ``p.k_a``, ``p.k_b`` ``(n, N, W)``."""
    if getattr(p, "k_a", None) is None:
        return 0.5 * jnp.sum((La - p.a0) ** 2 + p.r_k * (Lb - p.b0) ** 2, axis=(0, 1))
    return 0.5 * jnp.sum(p.k_a * (La - p.a0) ** 2 + p.r_k * p.k_b * (Lb - p.b0) ** 2,
                         axis=(0, 1))


def _full_contact(contact, y, R, r, base, dx=None, dth=None):
    """Panel-contact energy ``(W,)`` ``¼ k_c Σ [max(t0 - d_up, 0)² + max(t0 - d_low, 0)²]``
    (`kresling_jax.energy.contact_energy`) of a full lane batch with rotations ``R``, node
    offsets ``r`` and base nodes ``base`` (`_full_frame`): ``d_up`` are the distances of a
    module's upper nodes above its lower panel's plane, ``d_low`` those of its lower nodes below
    its upper panel's plane. ``dx``, ``dth`` ``(3, N, W)``: small displacements and rotations
    of the free panels (the gradients at 0 are minus the contact force and space-frame
    torque)."""
    kc, t0 = contact
    pos, e3 = y[0:3], R[:, 2]
    if dx is not None:
        pos, r, e3 = pos + dx, r + _cross(dth[:, None], r), e3 + _cross(dth, e3)
    X_up = pos[:, None] + r  # (3, n, N, W)
    z1 = jnp.zeros_like(pos[:, :1])
    ez = jnp.concatenate([z1[:2], z1[:1] + 1.0])
    pos_low = jnp.concatenate([z1, pos[:, :-1]], 1)
    e3_low = jnp.concatenate([ez, e3[:, :-1]], 1)
    X_low = jnp.concatenate([base, X_up[:, :, :-1]], 2)
    d_up = jnp.sum(e3_low[:, None] * (X_up - pos_low[:, None]), axis=0)
    d_low = -jnp.sum(e3[:, None] * (X_low - pos[:, None]), axis=0)
    pen = jnp.maximum(t0 - d_up, 0.0) ** 2 + jnp.maximum(t0 - d_low, 0.0) ** 2
    return 0.25 * kc * jnp.sum(pen, axis=(0, 1))


def _full_rayleigh(p, rate_a, rate_b):
    """Rayleigh function ``(W,)`` ``D = ζ Σ (L̇_a² + r_c L̇_b²)`` of truss length rates
    ``(n, N, W)`` (`kresling_jax.energy.dissipation`), with the per-truss damping factors
    ``p.c_a``, ``p.c_b`` ``(n, N, W)`` where given."""
    if getattr(p, "c_a", None) is None:
        return jnp.sum(p.zeta * (rate_a**2 + p.r_c * rate_b**2), axis=(0, 1))
    return jnp.sum(p.zeta * (p.c_a * rate_a**2 + p.r_c * p.c_b * rate_b**2), axis=(0, 1))


def _full_rhs(n, p, y, with_energy=False, contact=None):
    """``dy/dt`` of the full 6-DOF model for a lane batch ``y (13, N, W)``
    (`kresling_jax.dynamics` layout ``[p, q, v, ω_B]`` per panel, mass 1): force and
    space-frame torque on every panel are ``-∂(U + D)/∂(position, small rotation)`` by
    autodiff of the strain energy `_full_strain` and the Rayleigh function `_full_rayleigh`
    (`kresling_jax.energy.dissipation`); Newton-Euler per panel.

    The node positions ``X`` and velocities ``V = v + ω × r`` are built once; the generalised
    force on the nodes is ``G = ∂U/∂X + ∂D/∂V = Jᵀ (∂U/∂L + ∂D/∂L̇)`` with ``J = ∂L/∂X``
    (``L̇ = J V``): one transposed linearisation of the truss lengths for both terms (each
    ``∂/∂L`` by `jax.grad` of the lane-wise energies). Panel force and torque are the chain
    rule through ``X = p + r + dθ × r``: ``Σ_i G_i`` and ``Σ_i r_i × G_i``.

    With `with_energy`, returns ``(dy/dt, E, h)`` with `_full_energy` of ``y`` from the same
    frame and truss lengths (the integrator's last stage is its new state). `contact`:
    ``(k_c, t0)`` of the panel contact `_full_contact` (its force and torque by `jax.grad`
    with respect to small panel displacements and rotations), or None (off)."""
    # Barriers keep XLA from re-fusing a stage's input and the frame into every consumer.
    y = jax.lax.optimization_barrier(y)
    R, r, base = _full_frame(n, p, y)
    wb = y[10:13]
    omega = _rotate(R, wb)  # space-frame angular velocity
    X = y[0:3, None] + r  # node positions (3, n, N, W)
    V = y[7:10, None] + _cross(omega[:, None], r)  # node velocities
    R, r, X, V = jax.lax.optimization_barrier((R, r, X, V))
    (La, Lb), J = jax.linearize(lambda X: _full_lengths(base, X), X)
    rate_a, rate_b = J(V)
    gLa, gLb = jax.grad(lambda a, b: jnp.sum(_full_strain(p, a, b)), argnums=(0, 1))(La, Lb)
    gRa, gRb = jax.grad(lambda a, b: jnp.sum(_full_rayleigh(p, a, b)), argnums=(0, 1))(
        rate_a, rate_b)
    (G,) = jax.linear_transpose(J, X)((gLa + gRa, gLb + gRb))
    force = -jnp.sum(G, axis=1)
    torque = -jnp.sum(_cross(r, G), axis=1)
    U = _full_strain(p, La, Lb)
    if contact is not None:
        z3 = jnp.zeros_like(y[0:3])
        cf, ct = jax.grad(lambda a, b: jnp.sum(_full_contact(contact, y, R, r, base, a, b)),
                          argnums=(0, 1))(z3, z3)
        force, torque = force - cf, torque - ct
        U = U + _full_contact(contact, y, R, r, base)
    i0 = 0.25 * p.R0**2
    inertia = jnp.stack([i0, i0, 2.0 * i0])[:, None]
    tb = _rotate(R, torque, transpose=True)
    dwb = (tb - _cross(wb, inertia * wb)) / inertia
    q = y[3:7]
    dq = 0.5 * jnp.concatenate([-jnp.sum(q[1:] * wb, axis=0)[None],
                                q[0] * wb + _cross(q[1:], wb)])
    dy = jnp.concatenate([y[7:10], dq, force, dwb])
    if not with_energy:
        return dy
    return (dy, *_full_energy_of(p, y, R, U))


def _full_energy_of(p, y, R, U):
    """Total energy ``(W,)`` and module heights ``(N, W)`` (along the lower panel's axis) of a
    full lane batch with rotations ``R`` and strain energy ``U``."""
    i0 = 0.25 * p.R0**2
    wb = y[10:13]
    K = 0.5 * jnp.sum(y[7:10] ** 2, axis=(0, 1)) + 0.5 * i0 * jnp.sum(
        wb[0] ** 2 + wb[1] ** 2 + 2.0 * wb[2] ** 2, axis=0)
    e3 = jnp.concatenate([jnp.zeros_like(R[:, 2, :1]).at[2].set(1.0), R[:, 2, :-1]], 1)
    lower = jnp.concatenate([jnp.zeros_like(y[0:3, :1]), y[0:3, :-1]], 1)
    return U + K, jnp.sum(e3 * (y[0:3] - lower), axis=0)


def _full_energy(n, p, y, contact=None):
    """Total energy ``(W,)`` of a full lane batch and module heights ``(N, W)``."""
    R, r, base = _full_frame(n, p, y)
    U = _full_strain(p, *_full_lengths(base, y[0:3, None] + r))
    if contact is not None:
        U = U + _full_contact(contact, y, R, r, base)
    return _full_energy_of(p, y, R, U)

