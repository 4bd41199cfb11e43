"""Strain energy, panel contact and Rayleigh dissipation of a chain (docs/model.md, "Energy and
forces").

All forces and torques of the simulator are gradients of the two scalar functions here
(`potential_energy` and `dissipation`); none is written by hand.

Two equivalent parametrisations of the state:

- **full**: every panel's pose, centres ``positions (N+1, 3)`` and rotations ``(N+1, 3, 3)``
  (panel 0 is the base), velocities and space-frame angular velocities ``(N+1, 3)``;
- **axial**: axisymmetric states (off-axis coordinates zero, every truss of a family of a module
  alike), given by panel heights and absolute twists ``(N+1,)`` (radians). For uniform trusses
  the full energy evaluated at such a state equals the axial one (tested).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._types import Array, Float
from .geometry import Chain, panel_nodes


def safe_norm(x: Float[Array, "... d"], axis: int = -1) -> Float[Array, "..."]:
    """Euclidean norm whose gradient is 0 (not NaN) where ``x = 0``."""
    sq = jnp.sum(x * x, axis=axis)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def _safe_sqrt(sq):
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


# --------------------------------------------------------------------------------------------
# Full (6-DOF) parametrisation
# --------------------------------------------------------------------------------------------


def node_positions(
    ch: Chain, positions: Float[Array, "N+1 3"], rotations: Float[Array, "N+1 3 3"]
) -> Float[Array, "N+1 n 3"]:
    """Space positions ``p_j + R_j b_i`` of every node of every panel."""
    b = panel_nodes(ch.n, ch.R0).astype(positions.dtype)
    return positions[:, None, :] + jnp.sum(rotations[:, None] * b[None, :, None, :], axis=-1)


def _diagonal_upper(ch: Chain, upper: Float[Array, "N n 3"]) -> Float[Array, "N n 3"]:
    # Diagonal i of module j joins lower node i to upper node i + χ_j.
    plus = jnp.roll(upper, -1, axis=1)
    minus = jnp.roll(upper, 1, axis=1)
    chi = ch.chirality_array[:, None, None]
    return jnp.where(chi > 0, plus, minus)


def truss_vectors(
    ch: Chain, nodes: Float[Array, "N+1 n 3"]
) -> tuple[Float[Array, "N n 3"], Float[Array, "N n 3"]]:
    """Vectors from lower to upper end of every vertical and diagonal truss."""
    lower, upper = nodes[:-1], nodes[1:]
    return upper - lower, _diagonal_upper(ch, upper) - lower


def truss_lengths(
    ch: Chain, nodes: Float[Array, "N+1 n 3"]
) -> tuple[Float[Array, "N n"], Float[Array, "N n"]]:
    """Current lengths ``(L_a, L_b)`` of the vertical and diagonal trusses."""
    va, vb = truss_vectors(ch, nodes)
    return safe_norm(va), safe_norm(vb)


def _truss_energy(ch: Chain, La, Lb):
    a0, b0 = ch.rest_lengths
    ea = ch.k_vertical * (La - a0[:, None]) ** 2
    eb = ch.r_k[:, None] * ch.k_diagonal * (Lb - b0[:, None]) ** 2
    return 0.5 * (jnp.sum(ea) + jnp.sum(eb))


def strain_energy_nodes(ch: Chain, nodes: Float[Array, "N+1 n 3"]) -> Float[Array, ""]:
    """``U = ½ Σ k_a,i (L_a,i - a0)² + ½ r_k Σ k_b,i (L_b,i - b0)²`` over all modules."""
    La, Lb = truss_lengths(ch, nodes)
    return _truss_energy(ch, La, Lb)


def strain_energy(
    ch: Chain, positions: Float[Array, "N+1 3"], rotations: Float[Array, "N+1 3 3"]
) -> Float[Array, ""]:
    """Truss strain energy of a chain at the given panel poses (panel 0 included)."""
    return strain_energy_nodes(ch, node_positions(ch, positions, rotations))


def contact_distances(
    ch: Chain, positions: Float[Array, "N+1 3"], rotations: Float[Array, "N+1 3 3"]
) -> tuple[Float[Array, "N n"], Float[Array, "N n"]]:
    """Signed distances of each module's upper nodes above its lower panel's plane, and of its
    lower nodes below its upper panel's plane (both equal the height at axisymmetric states)."""
    nodes = node_positions(ch, positions, rotations)
    e3 = rotations[..., :, 2]
    d_up = jnp.sum(e3[:-1, None] * (nodes[1:] - positions[:-1, None, :]), axis=-1)
    d_low = -jnp.sum(e3[1:, None] * (nodes[:-1] - positions[1:, None, :]), axis=-1)
    return d_up, d_low


def contact_energy(
    ch: Chain, positions: Float[Array, "N+1 3"], rotations: Float[Array, "N+1 3 3"]
) -> Float[Array, ""]:
    """Panel-contact repulsion ``¼ k_c Σ_i [max(t0 - d_up,i, 0)² + max(t0 - d_low,i, 0)²]``.

    Zero while a module is taller than the thickness ``t0``; continuously differentiable; at an
    axisymmetric state it reduces to ``½ k_c n max(t0 - h, 0)²`` per module.
    """
    d_up, d_low = contact_distances(ch, positions, rotations)
    pen = jax.nn.relu(ch.thickness - d_up) ** 2 + jax.nn.relu(ch.thickness - d_low) ** 2
    return 0.25 * ch.contact_stiffness * jnp.sum(pen)


def potential_energy(
    ch: Chain, positions: Float[Array, "N+1 3"], rotations: Float[Array, "N+1 3 3"]
) -> Float[Array, ""]:
    """Strain energy plus panel-contact energy (the potential the dynamics derives from)."""
    return strain_energy(ch, positions, rotations) + contact_energy(ch, positions, rotations)


def dissipation(
    ch: Chain,
    positions: Float[Array, "N+1 3"],
    rotations: Float[Array, "N+1 3 3"],
    velocities: Float[Array, "N+1 3"],
    omegas: Float[Array, "N+1 3"],
) -> Float[Array, ""]:
    """Rayleigh function ``D = Σ_j ζ_j [Σ_i c_a,i L̇_a,i² + r_c Σ_i c_b,i L̇_b,i²]``.

    ``omegas`` are space-frame angular velocities. Its velocity gradient gives the truss damping
    force ``-2ζ (ṙ·ê) ê`` on an end node (docs/model.md).
    """
    nodes = node_positions(ch, positions, rotations)
    node_vel = velocities[:, None, :] + jnp.cross(omegas[:, None, :], nodes - positions[:, None, :])
    va, vb = truss_vectors(ch, nodes)
    dva, dvb = truss_vectors(ch, node_vel)
    La, Lb = safe_norm(va), safe_norm(vb)
    rate_a = jnp.sum(va * dva, -1) / jnp.where(La > 0, La, 1.0)
    rate_b = jnp.sum(vb * dvb, -1) / jnp.where(Lb > 0, Lb, 1.0)
    zeta = ch.zeta[:, None]
    da = zeta * ch.c_vertical * rate_a**2
    db = zeta * ch.r_c[:, None] * ch.c_diagonal * rate_b**2
    return jnp.sum(da) + jnp.sum(db)


# --------------------------------------------------------------------------------------------
# Axial parametrisation (axisymmetric states of chains with uniform trusses)
# --------------------------------------------------------------------------------------------


def axial_lengths(n: int, R0, chirality, height, twist):
    """Lengths ``(L_a, L_b)`` of a module's trusses at relative height ``h`` and relative twist
    ``φ`` (radians): ``L_a² = h² + 2R0²(1 - cos φ)``, ``L_b² = h² + 2R0²(1 - cos(φ + χ 2π/n))``.
    Broadcasts over its array arguments."""
    La = _safe_sqrt(height**2 + 2.0 * R0**2 * (1.0 - jnp.cos(twist)))
    Lb = _safe_sqrt(height**2 + 2.0 * R0**2 * (1.0 - jnp.cos(twist + chirality * 2.0 * jnp.pi / n)))
    return La, Lb


def _axial_relative(ch: Chain, heights, twists):
    return axial_lengths(ch.n, ch.R0, ch.chirality_array, jnp.diff(heights), jnp.diff(twists))


def axial_potential_energy(
    ch: Chain, heights: Float[Array, " N+1"], twists: Float[Array, " N+1"]
) -> Float[Array, ""]:
    """Strain plus contact energy of an axisymmetric state, from panel heights and absolute
    twists (radians), panel 0 included. Assumes uniform trusses within each module."""
    La, Lb = _axial_relative(ch, heights, twists)
    a0, b0 = ch.rest_lengths
    kv = jnp.sum(ch.k_vertical, axis=1)
    kd = jnp.sum(ch.k_diagonal, axis=1)
    strain = 0.5 * jnp.sum(kv * (La - a0) ** 2 + ch.r_k * kd * (Lb - b0) ** 2)
    h = jnp.diff(heights)
    contact = 0.5 * ch.contact_stiffness * ch.n * jnp.sum(jax.nn.relu(ch.thickness - h) ** 2)
    return strain + contact


def axial_dissipation(
    ch: Chain,
    heights: Float[Array, " N+1"],
    twists: Float[Array, " N+1"],
    height_rates: Float[Array, " N+1"],
    twist_rates: Float[Array, " N+1"],
) -> Float[Array, ""]:
    """Rayleigh function of an axisymmetric motion (same `D` as `dissipation`)."""
    (_, _), (rate_a, rate_b) = jax.jvp(
        lambda h, g: _axial_relative(ch, h, g), (heights, twists), (height_rates, twist_rates)
    )
    cv = jnp.sum(ch.c_vertical, axis=1)
    cd = jnp.sum(ch.c_diagonal, axis=1)
    return jnp.sum(ch.zeta * (cv * rate_a**2 + ch.r_c * cd * rate_b**2))


def module_energy(mod, height, twist) -> Float[Array, "..."]:
    """Strain energy of one intact module (a `KreslingModule`) at relative height ``h`` and
    relative twist ``φ`` (radians, ``φ = χ δ0`` at rest), axisymmetric:
    ``½ n (L_a - a0)² + ½ n r_k (L_b - b0)²``. Broadcasts over `height`, `twist`."""
    La, Lb = axial_lengths(mod.n, mod.R0, mod.chirality, height, twist)
    a0, b0 = mod.a0, mod.b0
    return 0.5 * mod.n * ((La - a0) ** 2 + mod.r_k * (Lb - b0) ** 2)
