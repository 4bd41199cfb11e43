"""Equations of motion of a chain (docs/model.md, "Rigid-panel dynamics", "Chains of modules").

Two models, one physics:

- **full** (6 DOF per free panel). State ``y`` of shape ``(N, 13)``, one row per free panel
  ``j = 1..N``: ``[p (3), q (4), v (3), ω_B (3)]`` with ``p`` the centre, ``q`` a unit quaternion
  (scalar first; no gimbal lock at ``β = ±90°``), ``v`` the velocity and ``ω_B`` the
  **body-frame** angular velocity. Newton-Euler: ``m v̇ = F``,
  ``I_B ω̇_B = τ_B - ω_B × I_B ω_B`` (equivalent to ``I ω̇ = τ - ω × Iω`` with ``I = R I_B Rᵀ``).
- **axial** (height and twist per free panel), for axisymmetric scenes. State ``(N, 4)``:
  ``[z, γ, ż, γ̇]`` with ``γ`` the absolute twist (radians). ``m z̈ = F_z``, ``I_zz γ̈ = τ_z``.

Forces and torques are ``-∂(U + D)/∂(position, small rotation)`` by `jax.grad` of the energy and
dissipation functions of `kresling_jax.energy`; the base panel (panel 0) is fixed at the origin
with ``R = I``.

**Loaded vector fields** (`loaded_full_vector_field`, `loaded_axial_vector_field`; docs/model.md,
"External loads"): the same equations with the loads of a `kresling_jax.loads.Loads` added
(gravity, payload mass and inertia on the top panel, panel forces and torques, the inertial
force of base motion; positions relative to the base). Their state is the pair
``(y, [W, W_d])``: the panel state and two accumulators, the work ``W`` of the applied loads
and the dissipated energy ``W_d``, integrated with it (``Ẇ = Σ F·v + τ·ω``, ``Ẇ_d = 2D``).
The unloaded fields above are untouched: a run without loads compiles the same program.

**Tracing once.** An adaptive solve evaluates its vector field at several places of its program
(the first step size, the Runge-Kutta stages, the steady-state event, the saved energies), each
of which would trace it again. The internal forces of both models
(`_axial_internal`, `_full_internal`) are jitted with ``inline=True``: traced once per argument
shapes, their equations are then inlined into the caller's program as if written there, so the
compiled program and its results are the same (bit for bit) and a scene's program traces and
lowers faster.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from ._types import Array, Float
from .energy import axial_dissipation, axial_potential_energy, dissipation, potential_energy
from .geometry import Chain
from .loads import Loads
from .rotations import euler_to_quat, hat, quat_derivative, quat_to_matrix

FULL_STATE_SIZE = 13
AXIAL_STATE_SIZE = 4


def _with_base(x: Float[Array, "N ..."], base) -> Float[Array, "N+1 ..."]:
    return jnp.concatenate([jnp.broadcast_to(base, (1, *x.shape[1:])).astype(x.dtype), x], axis=0)


def full_poses(y: Float[Array, "N 13"]):
    """Centres ``(N+1, 3)`` and rotations ``(N+1, 3, 3)`` of all panels, base included."""
    positions = _with_base(y[:, 0:3], jnp.zeros(3))
    rotations = _with_base(quat_to_matrix(y[:, 3:7]), jnp.eye(3))
    return positions, rotations


def full_generalized_forces(ch: Chain, y: Float[Array, "N 13"]):
    """Total force and space-frame torque ``(N, 3)`` each on every free panel, elastic plus
    contact plus damping, from gradients of `potential_energy` and `dissipation`."""
    force, torque, _, _ = _full_internal(ch, y)
    return force, torque


def full_vector_field(t, y: Float[Array, "N 13"], ch: Chain) -> Float[Array, "N 13"]:
    """``dy/dt`` of the full 6-DOF model (signature ``(t, y, args)`` as diffrax expects)."""
    del t
    force, torque = full_generalized_forces(ch, y)
    q, v, wb = y[:, 3:7], y[:, 7:10], y[:, 10:13]
    R = quat_to_matrix(q)
    Ib = ch.inertia_body
    torque_b = jnp.sum(R * torque[:, :, None], axis=-2)
    dwb = (torque_b - jnp.cross(wb, Ib * wb)) / Ib
    dq = quat_derivative(q, wb)
    return jnp.concatenate([v, dq, force / ch.mass, dwb], axis=-1)


def axial_generalized_forces(ch: Chain, y: Float[Array, "N 4"]):
    """Axial force and twisting torque ``(N,)`` each on every free panel."""
    force, torque, _ = _axial_internal(ch, y)
    return force, torque


def axial_vector_field(t, y: Float[Array, "N 4"], ch: Chain) -> Float[Array, "N 4"]:
    """``dy/dt`` of the reduced axial model."""
    del t
    fz, tz = axial_generalized_forces(ch, y)
    izz = ch.inertia_body[2]
    return jnp.stack([y[:, 2], y[:, 3], fz / ch.mass, tz / izz], axis=-1)


# --------------------------------------------------------------------------------------------
# Energies of a state and conversions between the two models
# --------------------------------------------------------------------------------------------


def full_kinetic_energy(ch: Chain, y: Float[Array, "N 13"]) -> Float[Array, ""]:
    v, wb = y[:, 7:10], y[:, 10:13]
    return 0.5 * ch.mass * jnp.sum(v**2) + 0.5 * jnp.sum(ch.inertia_body * wb**2)


def full_total_energy(ch: Chain, y: Float[Array, "N 13"]) -> Float[Array, ""]:
    """Kinetic (translational + rotational) plus potential energy of a full state."""
    positions, rotations = full_poses(y)
    return full_kinetic_energy(ch, y) + potential_energy(ch, positions, rotations)


def axial_kinetic_energy(ch: Chain, y: Float[Array, "N 4"]) -> Float[Array, ""]:
    izz = ch.inertia_body[2]
    return 0.5 * ch.mass * jnp.sum(y[:, 2] ** 2) + 0.5 * izz * jnp.sum(y[:, 3] ** 2)


def axial_total_energy(ch: Chain, y: Float[Array, "N 4"]) -> Float[Array, ""]:
    zero = jnp.zeros(1, y.dtype)
    pot = axial_potential_energy(
        ch, jnp.concatenate([zero, y[:, 0]]), jnp.concatenate([zero, y[:, 1]])
    )
    return axial_kinetic_energy(ch, y) + pot


def full_state(
    positions: Float[Array, "N 3"],
    euler: Float[Array, "N 3"],
    velocities: Float[Array, "N 3"] | None = None,
    omegas: Float[Array, "N 3"] | None = None,
) -> Float[Array, "N 13"]:
    """Assemble a full state from free-panel centres, Euler angles ``(γ, β, α)`` (radians),
    velocities and **space-frame** angular velocities (zeros by default)."""
    positions = jnp.asarray(positions)
    q = euler_to_quat(jnp.asarray(euler, positions.dtype))
    v = jnp.zeros_like(positions) if velocities is None else jnp.asarray(velocities)
    w = jnp.zeros_like(positions) if omegas is None else jnp.asarray(omegas)
    wb = jnp.einsum("jba,jb->ja", quat_to_matrix(q), w)
    return jnp.concatenate([positions, q, v, wb], axis=-1)


def axial_to_full(y: Float[Array, "N 4"]) -> Float[Array, "N 13"]:
    """Embed an axial state in the full model (zero off-axis coordinates)."""
    z = jnp.zeros_like(y[:, 0])
    positions = jnp.stack([z, z, y[:, 0]], -1)
    euler = jnp.stack([y[:, 1], z, z], -1)
    vel = jnp.stack([z, z, y[:, 2]], -1)
    om = jnp.stack([z, z, y[:, 3]], -1)
    return full_state(positions, euler, vel, om)


# --------------------------------------------------------------------------------------------
# Loaded models (docs/model.md, "External loads")
# --------------------------------------------------------------------------------------------


@functools.partial(jax.jit, inline=True)  # traced once, inlined (module docstring)
def _full_internal(ch: Chain, y: Float[Array, "N 13"]):
    """Force and torque of `full_generalized_forces`, the value of the Rayleigh function, and
    the space-frame angular velocities ``(N, 3)``."""
    positions, rotations = full_poses(y)
    R = rotations[1:]
    v = y[:, 7:10]
    omega = jnp.sum(R * y[:, None, 10:13], axis=-1)

    def pot(dp, dth):
        # First-order perturbation R -> (I + hat(dθ)) R: its gradient at 0 is minus the torque.
        P = positions.at[1:].add(dp)
        Rs = rotations.at[1:].set(R + jnp.sum(hat(dth)[..., None] * R[:, None], axis=2))
        return potential_energy(ch, P, Rs)

    def diss(vel, om):
        return dissipation(ch, positions, rotations, _with_base(vel, jnp.zeros(3)),
                           _with_base(om, jnp.zeros(3)))

    zeros = jnp.zeros_like(v)
    gp, gth = jax.grad(pot, argnums=(0, 1))(zeros, zeros)
    d, (dv, dw) = jax.value_and_grad(diss, argnums=(0, 1))(v, omega)
    return -(gp + dv), -(gth + dw), d, omega


def loaded_full_vector_field(t, state, args):
    """``d(y, [W, W_d])/dt`` of the full model under loads; ``args = (chain, loads)``.

    Per free panel ``m_j v̇ = F - m_j g E3 + F_applied(t)`` and
    ``I_B,j ω̇_B = Rᵀ(τ + τ_applied(t)) - ω_B × I_B,j ω_B`` with the payload in ``m_j``, ``I_B,j``
    of the top panel (`Loads.panel_masses`, `Loads.panel_inertias`, `Loads.applied`)."""
    ch, lo = args
    y, _ = state
    force, torque, d, omega = _full_internal(ch, y)
    m = lo.panel_masses(ch)
    ib = lo.panel_inertias(ch)
    f_app, tau_app = lo.applied(ch, t)
    power = jnp.sum(f_app * y[:, 7:10]) + jnp.sum(tau_app * omega)
    force = (force + f_app).at[:, 2].add(-lo.gravity * m)
    q, v, wb = y[:, 3:7], y[:, 7:10], y[:, 10:13]
    R = quat_to_matrix(q)
    torque_b = jnp.sum(R * (torque + tau_app)[:, :, None], axis=-2)
    dwb = (torque_b - jnp.cross(wb, ib * wb)) / ib
    dq = quat_derivative(q, wb)
    dy = jnp.concatenate([v, dq, force / m[:, None], dwb], axis=-1)
    return dy, jnp.stack([power, 2.0 * d])


@functools.partial(jax.jit, inline=True)  # traced once, inlined (module docstring)
def _axial_internal(ch: Chain, y: Float[Array, "N 4"]):
    """Force and torque of `axial_generalized_forces`, and the value of the Rayleigh
    function."""
    zero = jnp.zeros(1, y.dtype)
    z, g, zd, gd = y[:, 0], y[:, 1], y[:, 2], y[:, 3]

    def pot(z, g):
        return axial_potential_energy(ch, jnp.concatenate([zero, z]), jnp.concatenate([zero, g]))

    def diss(zd, gd):
        return axial_dissipation(ch, jnp.concatenate([zero, z]), jnp.concatenate([zero, g]),
                                 jnp.concatenate([zero, zd]), jnp.concatenate([zero, gd]))

    uz, ug = jax.grad(pot, argnums=(0, 1))(z, g)
    d, (dz, dg) = jax.value_and_grad(diss, argnums=(0, 1))(zd, gd)
    return -(uz + dz), -(ug + dg), d


def loaded_axial_vector_field(t, state, args):
    """``d(y, [W, W_d])/dt`` of the axial model under axial loads (forces along ``E3``, torques
    about it, base motion along it; `Loads.axisymmetric`); ``args = (chain, loads)``."""
    ch, lo = args
    y, _ = state
    fz, tz, d = _axial_internal(ch, y)
    m = lo.panel_masses(ch)
    izz = lo.panel_inertias(ch)[:, 2]
    f_app, tau_app = lo.applied(ch, t)
    fa, ta = f_app[:, 2], tau_app[:, 2]
    power = jnp.sum(fa * y[:, 2]) + jnp.sum(ta * y[:, 3])
    acc = (fz + fa - lo.gravity * m) / m
    dy = jnp.stack([y[:, 2], y[:, 3], acc, (tz + ta) / izz], axis=-1)
    return dy, jnp.stack([power, 2.0 * d])


def loaded_full_total_energy(ch: Chain, lo: Loads, y: Float[Array, "N 13"]) -> Float[Array, ""]:
    """Kinetic (payload included) + strain + contact + gravity potential of a full state
    (base frame)."""
    positions, rotations = full_poses(y)
    v, wb = y[:, 7:10], y[:, 10:13]
    kinetic = 0.5 * jnp.sum(lo.panel_masses(ch)[:, None] * v**2) + 0.5 * jnp.sum(
        lo.panel_inertias(ch) * wb**2)
    return kinetic + potential_energy(ch, positions, rotations) + lo.gravity_energy(ch, y[:, 2])


def loaded_axial_total_energy(ch: Chain, lo: Loads, y: Float[Array, "N 4"]) -> Float[Array, ""]:
    """Kinetic (payload included) + strain + contact + gravity potential of an axial state."""
    zero = jnp.zeros(1, y.dtype)
    pot = axial_potential_energy(
        ch, jnp.concatenate([zero, y[:, 0]]), jnp.concatenate([zero, y[:, 1]]))
    kinetic = 0.5 * jnp.sum(lo.panel_masses(ch) * y[:, 2] ** 2) + 0.5 * jnp.sum(
        lo.panel_inertias(ch)[:, 2] * y[:, 3] ** 2)
    return kinetic + pot + lo.gravity_energy(ch, y[:, 0])
