"""Forces from autodiff, conservation laws, symmetry and the two models (docs/model.md)."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kresling_jax as kj
from kresling_jax import dynamics, energy
from kresling_jax.dynamics import axial_to_full, full_state

# Eager op-by-op evaluation of these gradients is slow; compile them once for the module.
full_forces = jax.jit(dynamics.full_generalized_forces)
full_field = jax.jit(dynamics.full_vector_field)
axial_field = jax.jit(dynamics.axial_vector_field)


def _chain3(damping=1.0):
    mods = [kj.module(delta0=math.radians(40)),
            kj.module(delta0=math.radians(30), chirality=-1, r_k=1.7, r_c=0.6),
            kj.module(delta0=math.radians(55))]
    ch = kj.chain(mods, damping_scale=damping)
    return ch.with_defect(1, "vertical", [0, 1], stiffness=0.5, damping=0.5)


def _random_state(key, ch, spread=0.15):
    N = ch.num_modules
    k1, k2, k3, k4 = jax.random.split(key, 4)
    pos = jnp.stack([jnp.zeros(N), jnp.zeros(N), 0.7 * jnp.arange(1, N + 1)], -1)
    pos = pos + spread * jax.random.normal(k1, (N, 3))
    eul = jnp.stack([jnp.cumsum(ch.signed_delta0), jnp.zeros(N), jnp.zeros(N)], -1)
    eul = eul + 2 * spread * jax.random.normal(k2, (N, 3))
    vel = 2 * spread * jax.random.normal(k3, (N, 3))
    om = 2 * spread * jax.random.normal(k4, (N, 3))
    return full_state(pos, eul, vel, om), vel, om


def _explicit_forces(ch, y, vel, om):
    """Truss forces and torques written out from docs/model.md, independently of the energy."""
    P, R = (np.asarray(a) for a in dynamics.full_poses(y))
    b = np.asarray(kj.geometry.panel_nodes(ch.n, ch.R0))
    X = P[:, None, :] + np.einsum("jab,ib->jia", R, b)
    V = np.concatenate([np.zeros((1, 3)), np.asarray(vel)])
    W = np.concatenate([np.zeros((1, 3)), np.asarray(om)])
    Vn = V[:, None, :] + np.cross(W[:, None, :], X - P[:, None, :])
    a0, b0 = (np.asarray(x) for x in ch.rest_lengths)
    zeta = np.asarray(ch.zeta)
    F = np.zeros_like(X)
    for j in range(ch.num_modules):
        for i in range(ch.n):
            for fam in ("a", "b"):
                iu = i if fam == "a" else (i + ch.chirality[j]) % ch.n
                r = X[j + 1, iu] - X[j, i]
                L = np.linalg.norm(r)
                e = r / L
                rd = Vn[j + 1, iu] - Vn[j, i]
                if fam == "a":
                    k, c, L0 = ch.k_vertical[j, i], ch.c_vertical[j, i], a0[j]
                else:
                    k = ch.r_k[j] * ch.k_diagonal[j, i]
                    c, L0 = ch.r_c[j] * ch.c_diagonal[j, i], b0[j]
                f = -float(k) * (L - L0) * e - 2 * zeta[j] * float(c) * np.dot(rd, e) * e
                F[j + 1, iu] += f
                F[j, i] -= f
    force = F[1:].sum(1)
    torque = np.cross(X[1:] - P[1:, None, :], F[1:]).sum(1)
    return force, torque


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_autodiff_forces_match_explicit_truss_forces(seed):
    ch = _chain3()
    y, vel, om = _random_state(jax.random.PRNGKey(seed), ch)
    force, torque = full_forces(ch, y)
    f_ref, t_ref = _explicit_forces(ch, y, vel, om)
    np.testing.assert_allclose(force, f_ref, rtol=0, atol=1e-10)
    np.testing.assert_allclose(torque, t_ref, rtol=0, atol=1e-10)


def test_elastic_force_is_minus_energy_gradient():
    ch = _chain3(damping=0.0)
    y, _, _ = _random_state(jax.random.PRNGKey(5), ch)
    force, _ = full_forces(ch, y)

    def U(p):
        P, R = dynamics.full_poses(y.at[:, 0:3].set(p))
        return energy.potential_energy(ch, P, R)

    np.testing.assert_allclose(force, -jax.jit(jax.grad(U))(y[:, 0:3]), atol=1e-12)


def test_zero_length_trusses_give_finite_forces():
    # δ0 → 0 at p3 = 0: every vertical truss has zero length.
    ch = kj.chain(kj.module(delta0=0.0), contact_stiffness=10.0)
    y = full_state(jnp.zeros((1, 3)), jnp.zeros((1, 3)))
    f = full_field(0.0, y, ch)
    assert np.all(np.isfinite(f))
    ya = jnp.zeros((1, 4))
    assert np.all(np.isfinite(axial_field(0.0, ya, ch)))
    g = jax.grad(lambda z: axial_field(0.0, ya.at[0, 0].set(z), ch)[0, 2])(0.0)
    assert np.isfinite(g)


def test_axial_and_full_vector_fields_agree_on_axisymmetric_states():
    ch = kj.chain(kj.module(delta0=math.radians(55)), 3, contact_stiffness=50.0)
    ya = jnp.array([[0.01, 0.8, 0.1, -0.2], [1.1, 1.3, 0.2, 0.3], [1.9, 2.0, -0.1, 0.05]])
    fa = axial_field(0.0, ya, ch)
    ff = full_field(0.0, axial_to_full(ya), ch)
    np.testing.assert_allclose(ff[:, 9], fa[:, 2], rtol=1e-12)
    np.testing.assert_allclose(ff[:, 12], fa[:, 3], rtol=1e-12)
    np.testing.assert_allclose(ff[:, [7, 8, 10, 11]], 0.0, atol=1e-12)
    np.testing.assert_allclose(dynamics.axial_total_energy(ch, ya),
                               dynamics.full_total_energy(ch, axial_to_full(ya)), rtol=1e-13)


# One compiled full-model program (Dopri8, 3 modules, 51 saves) serves the next three tests.
TS = jnp.linspace(0.0, 50.0, 51)


def _kicked(damping):
    ch = _chain3(damping)
    y0, _, _ = _random_state(jax.random.PRNGKey(11), ch, spread=0.1)
    return ch, y0


def test_energy_conserved_without_damping():
    ch, y0 = _kicked(0.0)
    sol = kj.simulate(ch, y0, 50.0, ts=TS, solver="dopri8", rtol=1e-11, atol=1e-13)
    assert sol.status == kj.Status.completed
    # the kick really moves the chain off axis
    assert float(jnp.max(jnp.abs(sol.positions[..., :2]))) > 0.05
    e = np.asarray(sol.energy)
    assert np.max(np.abs(e - e[0])) / e[0] < 1e-7


def test_energy_never_increases_with_damping():
    ch, y0 = _kicked(1.0)
    sol = kj.simulate(ch, y0, 50.0, ts=TS, solver="dopri8", rtol=1e-11, atol=1e-13)
    e = np.asarray(sol.energy)
    assert np.all(np.diff(e) <= 1e-12 * e[0])
    assert e[-1] < 0.5 * e[0]


def test_tumbling_through_gimbal_lock_has_no_nan():
    # A fast spin about E2 takes the top panel through β = ±90° several times.
    ch, y0 = _kicked(0.0)
    y0 = y0.at[2, 10:13].set(jnp.array([0.0, 4.0, 0.0]))
    sol = kj.simulate(ch, y0, 50.0, ts=TS, solver="dopri8", rtol=1e-11, atol=1e-13)
    assert sol.status == kj.Status.completed
    beta = np.asarray(sol.euler[:, 2, 1])
    assert np.max(np.abs(beta)) > math.radians(80)
    for leaf in jax.tree_util.tree_leaves(eqx.filter(sol, eqx.is_inexact_array)):
        assert np.all(np.isfinite(leaf))
    e = np.asarray(sol.energy)
    assert np.max(np.abs(e - e[0])) / e[0] < 1e-6


@pytest.mark.smoke
def test_float32_matches_float64():
    ch = kj.chain(kj.module(delta0=math.radians(55)), 2)
    ya = jnp.array([[0.4, 1.2, 0.0, 0.0], [0.8, 2.4, 0.0, 0.0]])
    ts = jnp.linspace(0.0, 20.0, 21)
    s64 = kj.simulate(ch, ya, 20.0, model="axial", ts=ts, rtol=1e-6, atol=1e-8)
    ch32 = jax.tree_util.tree_map(lambda x: x.astype(jnp.float32) if eqx.is_inexact_array(x)
                                  else x, ch)
    s32 = kj.simulate(ch32, ya.astype(jnp.float32), 20.0, model="axial", ts=ts, rtol=1e-6,
                      atol=1e-8)
    assert s32.ys.dtype == jnp.float32 and s64.ys.dtype == jnp.float64
    np.testing.assert_allclose(s32.module_heights, s64.module_heights, atol=2e-3)


def test_space_frame_inertia_is_R_IB_RT():
    # docs/model.md, "Corrections to the paper's printed equations": in space the inertia is
    # R I_B Rᵀ. At a tilted, twisted pose the kinetic energy of a space-frame angular velocity
    # must be ½ ωᵀ R I_B Rᵀ ω; the printed Rᵀ I_B R gives a different number there.
    from kresling_jax.dynamics import full_kinetic_energy, full_state
    from kresling_jax.rotations import euler_to_matrix

    ch = kj.chain(kj.module(), num_modules=1)
    euler = jnp.array([[0.7, 0.4, -0.3]])
    w = jnp.array([[0.3, -0.2, 0.5]])
    y = full_state(jnp.array([[0.1, -0.2, 0.9]]), euler, omegas=w)
    R = euler_to_matrix(euler[0])
    IB = jnp.diag(ch.inertia_body)
    right = 0.5 * w[0] @ (R @ IB @ R.T) @ w[0]
    wrong = 0.5 * w[0] @ (R.T @ IB @ R) @ w[0]
    ke = full_kinetic_energy(ch, y) - 0.5 * ch.mass * jnp.sum(y[:, 7:10] ** 2)
    np.testing.assert_allclose(float(ke), float(right), rtol=1e-12)
    assert abs(float(wrong) - float(right)) > 1e-3 * float(right)
