"""Lane-wise physics of the axial model (docs/model.md, axisymmetric reduction): right-hand side
and total energy of lane batches of uniform chains, forces by autodiff of lane-wise energies.

The per-lane parameters ``p`` are any object with the fields of `_Cells` that the physics reads
(``R0``, ``r_k``, ``r_c``, ``a0``, ``b0``, ``zeta``), each ``(W,)`` (or ``(N, W)`` per module
in a chain of unlike modules), and optionally the per-module stiffness and damping factors of
the two truss families ``k_a``, ``k_b``, ``c_a``, ``c_b`` ``(N, W)``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

# Inside the integrator, lane batches are **lanes-last**: states ``(S, N, W)`` and parameters
# ``(W,)``, so that every elementwise operation and every reduction over a cell's entries runs
# contiguously over the lanes (faster on CPU than ``(W, N, S)``: benchmarks/README.md).
#
# Both right-hand sides take their generalised forces from `jax.grad` of a lane-wise potential
# energy and Rayleigh function (pure functions returning ``(W,)``): lanes are independent, so
# the gradient of the sum over lanes is every lane's own gradient. No force is written by hand.


def _pad_first(x):
    """``x (N, ...)`` with a zero row in front (the fixed base panel)."""
    return jnp.concatenate([jnp.zeros_like(x[:1]), x], 0)


@jax.custom_jvp
def _lane_sqrt(x):
    """``√max(x, 0)`` whose derivative ``1/(2√x)`` is 0 (not inf) at ``x = 0``: one guarded
    reciprocal of the primal, shared by every derivative of a stage. (Through `jnp.sqrt`'s own
    rule XLA rewrites ``0.5 / √x`` as ``rsqrt``, and the sharded map then no longer reproduced
    the unsharded one to 1e-9.)"""
    return jnp.sqrt(jnp.maximum(x, 0.0))


@_lane_sqrt.defjvp
def _lane_sqrt_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    L = _lane_sqrt(x)
    return L, dx * (0.5 / jnp.where(L > 0, L, 1.0))


def _axial_lengths(n, p, h, c, s):
    """Truss lengths ``(L_a, L_b)`` of modules at relative height ``h`` and relative twist with
    cosine ``c``, sine ``s`` (`kresling_jax.energy.axial_lengths`, right-handed, without the
    transcendental functions): ``L² = h² + 2R0²(1 - cos φ)`` with ``φ`` and ``φ + 2π/n``."""
    R2 = p.R0**2
    c_n, s_n = math.cos(2 * math.pi / n), math.sin(2 * math.pi / n)
    cb = c * c_n - s * s_n  # cos(φ + 2π/n)
    return (_lane_sqrt(h * h + 2.0 * R2 * (1.0 - c)),
            _lane_sqrt(h * h + 2.0 * R2 * (1.0 - cb)))


def _axial_potential(n, p, h, c, s, contact=None):
    """Strain energy ``(W,)`` of uniform modules ``(N, W)``: ``½ n Σ (L_a - a0)² + r_k (L_b - b0)²``
    (`kresling_jax.energy.module_energy`), plus the panel contact ``½ k_c n Σ max(t0 - h, 0)²``
    (`kresling_jax.energy.axial_potential_energy`) when ``contact = (k_c, t0)`` is given."""
    La, Lb = _axial_lengths(n, p, h, c, s)
    if getattr(p, "k_a", None) is None:
        U = 0.5 * n * jnp.sum((La - p.a0) ** 2 + p.r_k * (Lb - p.b0) ** 2, axis=0)
    else:  # stiffness factors of each module's vertical and diagonal trusses
        U = 0.5 * n * jnp.sum(p.k_a * (La - p.a0) ** 2 + p.r_k * p.k_b * (Lb - p.b0) ** 2,
                              axis=0)
    if contact is not None:
        kc, t0 = contact
        U = U + 0.5 * kc * n * jnp.sum(jnp.maximum(t0 - h, 0.0) ** 2, axis=0)
    return U


def _axial_coords(y, z, dg):
    """Module heights, cosines and sines of an augmented axial batch ``y (6, N, W)`` =
    ``[z, γ, cos φ, sin φ, ż, γ̇]`` at panel heights ``z`` and small panel twists ``dg`` added
    to its own (first order in ``dg``: exact for first derivatives at ``dg = 0``)."""
    h = jnp.diff(_pad_first(z), axis=0)
    dphi = jnp.diff(_pad_first(dg), axis=0)
    c, s = y[2], y[3]
    return h, c - s * dphi, s + c * dphi


def _axial_rhs(n, p, y, with_energy=False, contact=None):
    """``dy/dt`` of the augmented axial model ``y (6, N, W)`` of uniform chains (mass 1,
    ``I_zz = R0²/2``): force and torque on every panel are ``-∂(U + D)/∂(z, γ)`` by autodiff of
    `_axial_potential` and the Rayleigh function ``D = ζ n Σ (L̇_a² + r_c L̇_b²)``. Carrying
    ``cos φ``, ``sin φ`` as states (``d cos φ/dt = -sin φ φ̇``) keeps transcendental functions
    out of the stages: they dominate the cost of a float64 evaluation on CPU.

    With `with_energy`, returns ``(dy/dt, E, h)`` with `_axial_energy` of ``y`` from the same
    evaluation (the integrator's last stage is its new state). `contact`: ``(k_c, t0)`` of the
    panel contact, or None (off)."""
    z0, dg0 = y[0], jnp.zeros_like(y[1])

    def lengths(z, dg):
        return _axial_lengths(n, p, *_axial_coords(y, z, dg))

    def potential(z, dg):
        return jnp.sum(_axial_potential(n, p, *_axial_coords(y, z, dg), contact))

    def dissipation(zd, gd):
        _, (rate_a, rate_b) = jax.jvp(lengths, (z0, dg0), (zd, gd))
        if getattr(p, "c_a", None) is None:
            return jnp.sum(p.zeta * n * (rate_a**2 + p.r_c * rate_b**2))
        return jnp.sum(p.zeta * n * (p.c_a * rate_a**2 + p.r_c * p.c_b * rate_b**2))

    uz, ug = jax.grad(potential, argnums=(0, 1))(z0, dg0)
    dz, dg = jax.grad(dissipation, argnums=(0, 1))(y[4], y[5])
    phid = jnp.diff(_pad_first(y[5]), axis=0)
    izz = 0.5 * p.R0**2
    dy = jnp.stack([y[4], y[5], -y[3] * phid, y[2] * phid, -(uz + dz), -(ug + dg) / izz], 0)
    return (dy, *_axial_energy(n, p, y, contact)) if with_energy else dy


def _axial_energy(n, p, y, contact=None):
    """Total energy ``(W,)`` of an augmented axial lane batch, and module heights ``(N, W)``."""
    h = jnp.diff(_pad_first(y[0]), axis=0)
    U = _axial_potential(n, p, h, y[2], y[3], contact)
    K = 0.5 * jnp.sum(y[4] ** 2 + 0.5 * p.R0**2 * y[5] ** 2, axis=0)
    return U + K, h


def _axial_augment(y):
    """Lanes-last axial states ``(4, N, W)`` to the augmented ``(6, N, W)`` (exact sines)."""
    phi = jnp.diff(_pad_first(y[1]), axis=0)
    return jnp.stack([y[0], y[1], jnp.cos(phi), jnp.sin(phi), y[2], y[3]], 0)


def _axial_reduce(y):
    return jnp.stack([y[0], y[1], y[4], y[5]], 0)

