"""Geometry, rotations and validation (docs/model.md "Geometry", "Rigid-panel dynamics")."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kresling_jax as kj
from kresling_jax import energy, rotations
from kresling_jax.dynamics import full_poses, full_state


@eqx.filter_jit
def _stress_free_lengths(ch):
    """Truss lengths and strain energy of a one-module chain at its stress-free pose."""
    heights, twists = kj.stress_free_pose(ch)
    pos = jnp.stack([jnp.zeros(2), jnp.zeros(2), heights], -1)
    R = rotations.rot_z(twists)
    La, Lb = energy.truss_lengths(ch, energy.node_positions(ch, pos, R))
    return La, Lb, energy.strain_energy(ch, pos, R)


@pytest.mark.parametrize("n,R0,d", [(8, 0.917, 32.0), (3, 0.5, 10.0), (12, 1.7, 70.0)])
def test_rest_lengths_match_node_geometry(n, R0, d):
    mod = kj.module(n=n, R0=R0, delta0=math.radians(d))
    ch = kj.chain(mod)
    La, Lb, strain = _stress_free_lengths(ch)
    np.testing.assert_allclose(La, mod.a0, rtol=1e-14)
    np.testing.assert_allclose(Lb, mod.b0, rtol=1e-14)
    # closed forms of docs/model.md
    np.testing.assert_allclose(mod.a0**2, 1 + 2 * R0**2 * (1 - math.cos(math.radians(d))))
    np.testing.assert_allclose(
        mod.b0**2, 1 + 2 * R0**2 * (1 - math.cos(math.radians(d) + 2 * math.pi / n)))
    assert float(strain) < 1e-28


def test_python_and_numpy_numbers_build_the_same_pytree():
    """No parameter is weakly typed: a design given as Python floats and the same design given
    as NumPy floats are one pytree type (one compiled program serves both); one float32 input
    makes the whole module float32."""

    def spec(tree):
        return [(x.dtype, x.weak_type) for x in jax.tree_util.tree_leaves(tree)]

    py = kj.module(n=8, R0=0.917, delta0=math.radians(55.0), r_k=1, r_c=1.0)
    npy = kj.module(n=8, R0=np.float64(0.917), delta0=np.radians(55.0), r_k=np.float64(1.0))
    assert spec(py) == spec(npy) and not any(w for _, w in spec(py))
    assert spec(kj.chain(py, 3, contact_stiffness=100.0)) == spec(
        kj.chain(npy, 3, contact_stiffness=np.float64(100.0)))
    f32 = kj.module(delta0=np.float32(0.9))
    assert {d for d, _ in spec(f32)} == {np.dtype(np.float32)}
    assert {d for d, _ in spec(kj.chain(f32, 2, mass=2.0))} == {np.dtype(np.float32)}


def test_mirror_module_has_same_energy_landscape():
    d = math.radians(40.0)
    right, left = kj.module(delta0=d), kj.module(delta0=d, chirality=-1)
    h = jnp.linspace(0.1, 1.2, 7)
    phi = jnp.linspace(-2.0, 2.0, 9)[:, None]
    np.testing.assert_allclose(energy.module_energy(right, h, phi),
                               energy.module_energy(left, h, -phi), rtol=1e-13, atol=1e-15)


def test_critical_damping_rule():
    """ζ = a0/√n makes a module held only by its vertical trusses critically damped axially."""
    mod = kj.module(delta0=math.radians(55.0))
    ch = kj.chain(mod)
    ch = ch.with_defect(0, "diagonal", list(range(8)), stiffness=0.0, damping=0.0)
    zero = jnp.zeros(1)
    g = jnp.asarray([0.0, ch.signed_delta0[0]])

    def U(z):
        return energy.axial_potential_energy(ch, jnp.concatenate([zero, z]), g)

    def D(zd):
        return energy.axial_dissipation(ch, jnp.asarray([0.0, 1.0]), g,
                                        jnp.concatenate([zero, zd]), jnp.zeros(2))

    k = jax.jit(jax.hessian(U))(jnp.ones(1))[0, 0]
    c = jax.jit(jax.hessian(D))(jnp.zeros(1))[0, 0]  # damping force -c ż: D = ½ c ż²
    np.testing.assert_allclose(c**2, 4 * k * ch.mass, rtol=1e-12)
    np.testing.assert_allclose(ch.zeta[0], mod.a0 / math.sqrt(8), rtol=1e-14)


def test_euler_rate_matrix_matches_rotation_derivative():
    key = jax.random.PRNGKey(3)
    th, thd = jax.random.normal(key, (2, 3))

    def R(t):
        return rotations.euler_to_matrix(th + t * thd)

    Rdot = jax.jacfwd(R)(0.0)
    W = Rdot @ R(0.0).T
    omega = jnp.array([W[2, 1], W[0, 2], W[1, 0]])
    np.testing.assert_allclose(rotations.euler_rate_matrix(th) @ thd, omega, atol=1e-13)
    # The (3,3) entry is -sin β (docs/model.md corrects the paper's +sin β).
    np.testing.assert_allclose(rotations.euler_rate_matrix(th)[2, 2], -jnp.sin(th[1]))


def test_quaternion_euler_round_trip_and_gimbal_lock():
    eul = jnp.array([[0.3, -0.4, 1.2], [-2.0, 1.0, -0.5], [1.0, math.pi / 2, 0.0]])
    q = rotations.euler_to_quat(eul)
    np.testing.assert_allclose(rotations.quat_to_matrix(q), rotations.euler_to_matrix(eul),
                               atol=1e-14)
    back = rotations.quat_to_euler(q)
    np.testing.assert_allclose(rotations.euler_to_matrix(back), rotations.euler_to_matrix(eul),
                               atol=1e-7)
    assert np.all(np.isfinite(back))


def test_whole_structure_rotation_about_e3_leaves_energy_unchanged():
    ch = kj.chain([kj.module(delta0=0.6), kj.module(delta0=0.9, chirality=-1)])
    key = jax.random.PRNGKey(0)
    k1, k2 = jax.random.split(key)
    pos = jnp.array([[0.0, 0.0, 0.6], [0.0, 0.0, 1.3]]) + 0.1 * jax.random.normal(k1, (2, 3))
    eul = jnp.array([[0.6, 0.0, 0.0], [-0.3, 0.0, 0.0]]) + 0.2 * jax.random.normal(k2, (2, 3))
    y = full_state(pos, eul)
    P, R = full_poses(y)
    Q = rotations.rot_z(jnp.asarray(0.77))
    # Rotating every panel (the base too) about E3 is a symmetry of the energy.
    pot = jax.jit(energy.potential_energy)
    e0 = pot(ch, P, R)
    e1 = pot(ch, P @ Q.T, Q[None] @ R)
    np.testing.assert_allclose(e1, e0, rtol=1e-13)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(n=2), "n"),
        (dict(n=8.0), "n"),
        (dict(R0=0.0), "R0"),
        (dict(R0=-1.0), "R0"),
        (dict(delta0=float("nan")), "delta0"),
        (dict(r_k=0.0), "r_k"),
        (dict(r_c=-0.1), "r_c"),
        (dict(chirality=0), "chirality"),
    ],
)
def test_module_validation(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        kj.module(**kwargs)


def test_chain_validation():
    with pytest.raises(ValueError, match="n must match"):
        kj.chain([kj.module(n=8), kj.module(n=6)])
    with pytest.raises(ValueError, match="R0 must match"):
        kj.chain([kj.module(R0=0.9), kj.module(R0=1.0)])
    with pytest.raises(ValueError, match="num_modules"):
        kj.chain(kj.module(), num_modules=0)
    with pytest.raises(ValueError, match="damping_rule"):
        kj.chain(kj.module(), damping_rule="viscous")
    with pytest.raises(ValueError, match="thickness"):
        kj.chain(kj.module(), thickness=0.0)
    ch = kj.chain(kj.module(), 2)
    with pytest.raises(ValueError, match="module"):
        ch.with_defect(2, "vertical", 0, 0.5)
    with pytest.raises(ValueError, match="truss index"):
        ch.with_defect(0, "vertical", 8, 0.5)
    with pytest.raises(ValueError, match="family"):
        ch.with_defect(0, "horizontal", 0, 0.5)


def test_defect_changes_only_the_named_trusses():
    ch = kj.chain(kj.module(), 3).with_defect(1, "vertical", [0, 1], stiffness=0.5, damping=0.25)
    kv, cv = np.asarray(ch.k_vertical), np.asarray(ch.c_vertical)
    assert kv[1, 0] == kv[1, 1] == 0.5 and cv[1, 0] == cv[1, 1] == 0.25
    assert kv.sum() == 3 * 8 - 1.0 and np.all(np.asarray(ch.k_diagonal) == 1.0)
    assert not ch.is_uniform and kj.chain(kj.module(), 3).is_uniform
