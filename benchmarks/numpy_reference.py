"""An independent NumPy right-hand side of the full 6-DOF truss model (docs/model.md), for the
classical baseline (`classical_baseline.py`) and as a physics cross-check of `kresling_jax`
(the smoke test `tests/test_benchmarks_smoke.py`).

Written from docs/model.md with explicit truss forces and torques; it does not call the package's
physics (only plain parameters are read from a `Chain`, by `params_from_chain`). Same state layout
as `kresling_jax.dynamics`: per free panel ``[p (3), q (4, scalar first), v (3), ω_B (3)]``, with
the node ``i`` of every panel at ``p + R b_i``, ``b_i = R0 (cos 2πi/n, sin 2πi/n, 0)`` (so the
stress-free twist ``δ0`` lives in the panels' rotations, not in the body-frame nodes).

Forces on the upper end ``Q`` of a truss from lower end ``P`` (``d = Q - P``, ``L = |d|``,
``ê = d/L``, ``ṙ`` the relative velocity of the end nodes):

    F_Q = -k (L - L0) ê - 2 ζ c (ṙ·ê) ê,        F_P = -F_Q

with ``k = k_a,i`` (vertical) or ``r_k k_b,i`` (diagonal), ``c = c_a,i`` or ``r_c c_b,i``,
``ζ = damping_scale · a0/√n``. Panel contact: ``E = ¼ k_c Σ relu(t0 - d)²`` for the distance
``d`` of each upper node above its lower panel's plane and of each lower node below its upper
panel's plane, with the forces and torques of its derivative written out. Newton-Euler:
``m v̇ = ΣF``, ``I_B ω̇_B = Rᵀ Στ - ω_B × I_B ω_B``, ``q̇ = ½ q ⊗ (0, ω_B)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Params:
    n: int
    R0: float
    a0: np.ndarray  # (N,) rest lengths of the verticals
    b0: np.ndarray  # (N,) rest lengths of the diagonals
    chirality: np.ndarray  # (N,) ±1
    kv: np.ndarray  # (N, n) vertical stiffness
    kd: np.ndarray  # (N, n) diagonal stiffness (r_k included)
    cv: np.ndarray  # (N, n) vertical damping (ζ included)
    cd: np.ndarray  # (N, n) diagonal damping (ζ r_c included)
    mass: float
    inertia: np.ndarray  # (3,) body-frame principal moments
    kc: float
    t0: float
    body_nodes: np.ndarray  # (n, 3)


def make_params(n, R0, delta0, num_modules, *, r_k=1.0, r_c=1.0, chirality=1,
                damping_scale=1.0, mass=1.0, kc=0.0, t0=0.02, kv=None, kd=None, cv=None,
                cd=None) -> Params:
    """Parameters from the design (closed forms of docs/model.md); arrays broadcast to ``(N,)`` /
    ``(N, n)``. ``kv, kd, cv, cd`` are the per-truss factors (default 1)."""
    N = num_modules
    d0 = np.broadcast_to(np.asarray(delta0, float), (N,))
    rk = np.broadcast_to(np.asarray(r_k, float), (N,))
    rc = np.broadcast_to(np.asarray(r_c, float), (N,))
    a0 = np.sqrt(1.0 + 2.0 * R0**2 * (1.0 - np.cos(d0)))
    b0 = np.sqrt(1.0 + 2.0 * R0**2 * (1.0 - np.cos(d0 + 2.0 * math.pi / n)))
    zeta = np.broadcast_to(np.asarray(damping_scale, float), (N,)) * a0 / math.sqrt(n)
    ones = np.ones((N, n))
    f = lambda x: ones if x is None else np.asarray(x, float)  # noqa: E731
    theta = 2.0 * math.pi * np.arange(n) / n
    nodes = R0 * np.stack([np.cos(theta), np.sin(theta), np.zeros(n)], -1)
    i0 = mass * R0**2 / 4.0
    return Params(n=n, R0=R0, a0=a0, b0=b0,
                  chirality=np.broadcast_to(np.asarray(chirality), (N,)).astype(int),
                  kv=f(kv), kd=rk[:, None] * f(kd), cv=zeta[:, None] * f(cv),
                  cd=(zeta * rc)[:, None] * f(cd), mass=mass,
                  inertia=np.array([i0, i0, 2 * i0]), kc=kc, t0=t0, body_nodes=nodes)


def params_from_chain(ch) -> Params:
    """Read the plain design numbers of a `kresling_jax.Chain` (no package physics is used)."""
    a = lambda x: np.asarray(x, float)  # noqa: E731
    if ch.damping_rule != "critical":
        raise NotImplementedError("only the 'critical' damping rule")
    return make_params(ch.n, float(ch.R0), a(ch.delta0), ch.num_modules, r_k=a(ch.r_k),
                       r_c=a(ch.r_c), chirality=np.asarray(ch.chirality),
                       damping_scale=a(ch.damping_scale), mass=float(ch.mass),
                       kc=float(ch.contact_stiffness), t0=float(ch.thickness),
                       kv=a(ch.k_vertical), kd=a(ch.k_diagonal), cv=a(ch.c_vertical),
                       cd=a(ch.c_diagonal))


def quat_matrix(q):
    """Rotation matrices ``(..., 3, 3)`` of (normalised) scalar-first quaternions."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def cross(a, b):
    """``a × b`` over the last axis (much faster than `np.cross` on small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _truss(P, Q, vP, vQ, L0, k, c):
    """Force on the upper ends ``Q`` of trusses ``P–Q`` (all arrays ``(N, n, 3)``)."""
    d = Q - P
    L = np.sqrt(np.einsum("jia,jia->ji", d, d))
    e = d / L[..., None]
    rate = np.einsum("jia,jia->ji", vQ - vP, e)
    return (-(k * (L - L0[:, None]) + 2.0 * c * rate))[..., None] * e


def forces_torques(par: Params, y):
    """Total force and space-frame torque about the centre, ``(N, 3)`` each, on the free panels."""
    N = y.shape[0]
    p = np.zeros((N + 1, 3))
    p[1:] = y[:, 0:3]
    R = np.empty((N + 1, 3, 3))
    R[0] = np.eye(3)
    R[1:] = quat_matrix(y[:, 3:7])
    v = np.zeros((N + 1, 3))
    v[1:] = y[:, 7:10]
    w = np.zeros((N + 1, 3))
    w[1:] = np.einsum("jab,jb->ja", R[1:], y[:, 10:13])
    arm = np.einsum("jab,ib->jia", R, par.body_nodes)  # (N+1, n, 3): node - centre
    X = p[:, None, :] + arm
    V = v[:, None, :] + cross(w[:, None, :], arm)

    F = np.zeros((N + 1, 3))
    T = np.zeros((N + 1, 3))

    def apply(j_low, j_up, idx_up, f_up):
        # f_up (N, n, 3) acts on upper nodes idx_up of panels j_up; minus it on lower nodes
        # (index 0..n-1) of panels j_low.
        arm_up = np.take_along_axis(arm[j_up], idx_up[..., None], axis=1)
        F[j_up] += f_up.sum(1)
        T[j_up] += cross(arm_up, f_up).sum(1)
        F[j_low] -= f_up.sum(1)
        T[j_low] -= cross(arm[j_low], f_up).sum(1)

    low, up = np.arange(N), np.arange(1, N + 1)
    ii = np.broadcast_to(np.arange(par.n), (N, par.n))
    # Vertical trusses: lower node i to upper node i.
    f_a = _truss(X[low], X[up], V[low], V[up], par.a0, par.kv, par.cv)
    apply(low, up, ii, f_a)
    # Diagonal trusses: lower node i to upper node i + χ.
    jd = (ii + par.chirality[:, None]) % par.n
    Xd = np.take_along_axis(X[up], jd[..., None], axis=1)
    Vd = np.take_along_axis(V[up], jd[..., None], axis=1)
    f_b = _truss(X[low], Xd, V[low], Vd, par.b0, par.kd, par.cd)
    apply(low, up, jd, f_b)

    if par.kc > 0:
        e3 = R[:, :, 2]  # (N+1, 3) panel normals
        # Upper nodes of module j above its lower panel's plane.
        rel_up = X[up] - p[low][:, None, :]
        d_up = np.einsum("ja,jia->ji", e3[low], rel_up)
        s_up = 0.5 * par.kc * np.maximum(par.t0 - d_up, 0.0)  # -dE/dd
        f_node = s_up[..., None] * e3[low][:, None, :]
        F[up] += f_node.sum(1)
        T[up] += cross(arm[up], f_node).sum(1)
        F[low] -= f_node.sum(1)
        T[low] += cross(e3[low][:, None, :], rel_up * s_up[..., None]).sum(1)
        # Lower nodes of module j below its upper panel's plane.
        rel_low = X[low] - p[up][:, None, :]
        d_low = -np.einsum("ja,jia->ji", e3[up], rel_low)
        s_low = 0.5 * par.kc * np.maximum(par.t0 - d_low, 0.0)
        f_node = -s_low[..., None] * e3[up][:, None, :]
        F[low] += f_node.sum(1)
        T[low] += cross(arm[low], f_node).sum(1)
        F[up] -= f_node.sum(1)
        T[up] -= cross(e3[up][:, None, :], rel_low * s_low[..., None]).sum(1)
    return F[1:], T[1:], R[1:]


def vector_field(par: Params, y):
    """``dy/dt`` of the full model, ``y`` of shape ``(N, 13)``."""
    F, T, R = forces_torques(par, y)
    q, v, wb = y[:, 3:7], y[:, 7:10], y[:, 10:13]
    Ib = par.inertia
    tb = np.einsum("jba,jb->ja", R, T)
    dwb = (tb - cross(wb, Ib * wb)) / Ib
    qw, qv = q[:, :1], q[:, 1:]
    dq = 0.5 * np.concatenate([-(qv * wb).sum(1, keepdims=True),
                               qw * wb + cross(qv, wb)], axis=1)
    return np.concatenate([v, dq, F / par.mass, dwb], axis=1)


def flat_rhs(par: Params, N: int):
    """``f(t, y_flat)`` for `scipy.integrate.solve_ivp`."""
    def f(t, yf):
        return vector_field(par, yf.reshape(N, 13)).ravel()
    return f


def module_heights(y, N):
    """Height of each module (upper centre above the lower panel's plane), from full states
    ``(..., N, 13)``."""
    p = y[..., 0:3]
    R = quat_matrix(y[..., 3:7])
    lower_p = np.concatenate([np.zeros(p.shape[:-2] + (1, 3)), p[..., :-1, :]], axis=-2)
    lower_e3 = np.concatenate([np.broadcast_to(np.array([0.0, 0.0, 1.0]), p.shape[:-2] + (1, 3)),
                               R[..., :-1, :, 2]], axis=-2)
    return np.einsum("...a,...a->...", lower_e3, p - lower_p)
