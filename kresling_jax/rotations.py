"""Rotations: 3-2-1 Euler angles, unit quaternions, the Euler-rate matrix (docs/model.md,
"Rigid-panel dynamics").

Euler angles are ``Θ = (γ, β, α)`` in **radians** with ``R = Rz(γ) Ry(β) Rx(α)``: ``γ`` is the
twist about E3, ``β`` and ``α`` the off-axis tilts. The simulator integrates unit quaternions
(scalar first, ``q = (w, x, y, z)``), which have no gimbal lock; Euler angles are only an input
and output format. All functions act on the last axes and broadcast over leading ones.
"""

from __future__ import annotations

import jax.numpy as jnp

from ._types import Array, Float


def rot_x(a) -> Float[Array, "... 3 3"]:
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack([jnp.stack([o, z, z], -1), jnp.stack([z, c, -s], -1),
                      jnp.stack([z, s, c], -1)], -2)


def rot_y(a) -> Float[Array, "... 3 3"]:
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack([jnp.stack([c, z, s], -1), jnp.stack([z, o, z], -1),
                      jnp.stack([-s, z, c], -1)], -2)


def rot_z(a) -> Float[Array, "... 3 3"]:
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack([jnp.stack([c, -s, z], -1), jnp.stack([s, c, z], -1),
                      jnp.stack([z, z, o], -1)], -2)


def euler_to_matrix(euler: Float[Array, "... 3"]) -> Float[Array, "... 3 3"]:
    """``R = Rz(γ) Ry(β) Rx(α)`` from ``euler = (γ, β, α)`` (radians)."""
    g, b, a = euler[..., 0], euler[..., 1], euler[..., 2]
    return rot_z(g) @ rot_y(b) @ rot_x(a)


def matrix_to_euler(R: Float[Array, "... 3 3"]) -> Float[Array, "... 3"]:
    """Inverse of `euler_to_matrix`, with ``β ∈ [-π/2, π/2]`` and ``γ, α ∈ (-π, π]``.

    At ``β = ±π/2`` (gimbal lock) only ``γ ∓ α`` is defined; there ``α = 0`` is returned.
    """
    sb = jnp.clip(-R[..., 2, 0], -1.0, 1.0)
    beta = jnp.arcsin(sb)
    cb = jnp.sqrt(R[..., 2, 1] ** 2 + R[..., 2, 2] ** 2)
    locked = cb < 1e-12
    alpha = jnp.where(locked, 0.0, jnp.arctan2(R[..., 2, 1], R[..., 2, 2]))
    gamma_reg = jnp.arctan2(R[..., 1, 0], R[..., 0, 0])
    # Locked: R = Rz(γ) Ry(±π/2) with α = 0, read γ from the second column.
    gamma_locked = jnp.arctan2(-R[..., 0, 1], R[..., 1, 1])
    gamma = jnp.where(locked, gamma_locked, gamma_reg)
    return jnp.stack([gamma, beta, alpha], axis=-1)


def euler_rate_matrix(euler: Float[Array, "... 3"]) -> Float[Array, "... 3 3"]:
    """``R_ω`` with ``ω = R_ω Θ̇`` (space-frame angular velocity), ``Θ̇ = (γ̇, β̇, α̇)``.

    From ``ω = γ̇ E3 + β̇ Rz(γ) E2 + α̇ Rz(γ) Ry(β) E1``. Entry (3, 3) is ``-sin β``
    (docs/model.md notes the paper's ``+sin β`` is a misprint). Singular at ``β = ±π/2``.
    """
    g, b = euler[..., 0], euler[..., 1]
    cg, sg, cb, sb = jnp.cos(g), jnp.sin(g), jnp.cos(b), jnp.sin(b)
    z, o = jnp.zeros_like(g), jnp.ones_like(g)
    col_g = jnp.stack([z, z, o], -1)
    col_b = jnp.stack([-sg, cg, z], -1)
    col_a = jnp.stack([cg * cb, sg * cb, -sb], -1)
    return jnp.stack([col_g, col_b, col_a], axis=-1)


def hat(w: Float[Array, "... 3"]) -> Float[Array, "... 3 3"]:
    """Skew matrix with ``hat(w) @ x == cross(w, x)``."""
    z = jnp.zeros_like(w[..., 0])
    return jnp.stack(
        [
            jnp.stack([z, -w[..., 2], w[..., 1]], -1),
            jnp.stack([w[..., 2], z, -w[..., 0]], -1),
            jnp.stack([-w[..., 1], w[..., 0], z], -1),
        ],
        -2,
    )


def quat_matrix_rows(w, x, y, z):
    """Entries ``((R00, R01, R02), (R10, ...), ...)`` of the rotation matrix of the unit
    quaternion ``(w, x, y, z)`` (scalar first; arrays of any common shape), for callers that
    lay the matrix out themselves."""
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def quat_to_matrix(q: Float[Array, "... 4"]) -> Float[Array, "... 3 3"]:
    """Rotation matrix of the quaternion ``q / |q|`` (scalar first)."""
    q = q / jnp.linalg.norm(q, axis=-1, keepdims=True)
    rows = quat_matrix_rows(q[..., 0], q[..., 1], q[..., 2], q[..., 3])
    return jnp.stack([jnp.stack(row, -1) for row in rows], -2)


def quat_multiply(p: Float[Array, "... 4"], q: Float[Array, "... 4"]) -> Float[Array, "... 4"]:
    """Hamilton product ``p ⊗ q`` (scalar first)."""
    pw, pv = p[..., :1], p[..., 1:]
    qw, qv = q[..., :1], q[..., 1:]
    w = pw * qw - jnp.sum(pv * qv, axis=-1, keepdims=True)
    v = pw * qv + qw * pv + jnp.cross(pv, qv)
    return jnp.concatenate([w, v], axis=-1)


def _axis_quat(angle, axis: int):
    h = 0.5 * angle
    c, s = jnp.cos(h), jnp.sin(h)
    z = jnp.zeros_like(h)
    comps = [z, z, z]
    comps[axis] = s
    return jnp.stack([c, *comps], axis=-1)


def euler_to_quat(euler: Float[Array, "... 3"]) -> Float[Array, "... 4"]:
    """Unit quaternion of ``Rz(γ) Ry(β) Rx(α)``."""
    qz = _axis_quat(euler[..., 0], 2)
    qy = _axis_quat(euler[..., 1], 1)
    qx = _axis_quat(euler[..., 2], 0)
    return quat_multiply(quat_multiply(qz, qy), qx)


def quat_to_euler(q: Float[Array, "... 4"]) -> Float[Array, "... 3"]:
    """Euler angles ``(γ, β, α)`` (radians) of a quaternion, via `matrix_to_euler`."""
    return matrix_to_euler(quat_to_matrix(q))


def quat_derivative(q: Float[Array, "... 4"], omega_body: Float[Array, "... 3"]):
    """``q̇ = ½ q ⊗ (0, ω_B)`` for a body-frame angular velocity ``ω_B``."""
    zero = jnp.zeros_like(omega_body[..., :1])
    return 0.5 * quat_multiply(q, jnp.concatenate([zero, omega_body], axis=-1))
