"""Poses of a chain's panels and the geometry they put in space (NumPy, on the host): panel
centres and rotations from any state form, node positions, truss segments and strains, for one
pose or a whole trajectory. The drawings (`kresling_jax.plotting`) and the file exports
(`kresling_jax.exchange`) share them.

Trusses are ordered as everywhere in the package: the ``nN`` verticals module by module
(truss ``i`` of module ``j`` at ``j n + i``), then the ``nN`` diagonals in the same order.
"""

from __future__ import annotations

import functools

import jax
import numpy as np

from .geometry import panel_nodes, rest_lengths
from .rotations import euler_to_matrix, quat_to_matrix

# One compiled program each (op by op, every operation would compile on its own).
_euler_matrices = jax.jit(euler_to_matrix)
_quat_matrices = jax.jit(quat_to_matrix)


@functools.partial(jax.jit, static_argnums=0)
def _panel_constants(n, R0, delta0):
    return panel_nodes(n, R0), *rest_lengths(n, R0, delta0)


def chain_poses(chain, pose) -> tuple[np.ndarray, np.ndarray]:
    """Centres ``(N+1, 3)`` and rotations ``(N+1, 3, 3)`` of every panel (base first) from any
    form of a pose:

    - a pair ``(positions, rotations)`` of shapes ``(N+1, 3)``, ``(N+1, 3, 3)`` (base
      included) or ``(N, 3)``, ``(N, 3, 3)`` (free panels; the base is added at the origin
      with ``R = I``);
    - a full state ``(N, 13)`` or an axial state ``(N, 4)`` (`kresling_jax.dynamics`);
    - generalized coordinates ``(N, 6)`` = ``(p1, p2, p3, γ, β, α)`` (radians;
      `kresling_jax.modes`).
    """
    N = chain.num_modules
    if isinstance(pose, (tuple, list)):
        p, R = np.asarray(pose[0], float), np.asarray(pose[1], float)
    else:
        y = np.asarray(pose, float)
        if y.ndim != 2 or y.shape[0] != N or y.shape[1] not in (4, 6, 13):
            raise ValueError(f"a state must have shape ({N}, 13), ({N}, 4) or ({N}, 6) for this "
                             f"{N}-module chain, got {y.shape}")
        k = y.shape[1]
        if k == 13:
            p, R = y[:, 0:3], np.asarray(_quat_matrices(y[:, 3:7]))
        elif k == 4:
            z = np.zeros(N)
            p = np.stack([z, z, y[:, 0]], -1)
            R = np.asarray(_euler_matrices(np.stack([y[:, 1], z, z], -1)))
        else:
            p, R = y[:, 0:3], np.asarray(_euler_matrices(y[:, 3:6]))
    if p.shape[0] == N:
        p = np.concatenate([np.zeros((1, 3)), p])
        R = np.concatenate([np.eye(3)[None], R])
    if p.shape != (N + 1, 3) or R.shape != (N + 1, 3, 3):
        raise ValueError(f"poses must be ({N + 1}, 3) and ({N + 1}, 3, 3) (or without the base), "
                         f"got {p.shape} and {R.shape}")
    return p, R


def trajectory_poses(solution, indices=None) -> tuple[np.ndarray, np.ndarray]:
    """Poses ``(K, N+1, 3)``, ``(K, N+1, 3, 3)`` (base first) at the saved times `indices`
    (default: all ``T``) of a `Solution`, full or axial model, or of any record with its
    fields `model`, `positions`, `ys` and `euler` (`kresling_jax.exchange.SavedRun`). The full
    model's rotations come from its quaternions, exact at any tilt."""
    k = slice(None) if indices is None else np.asarray(indices, int)
    p = np.asarray(solution.positions, float)[k]
    # Every saved time, then the ones asked for: one compiled program per trajectory shape.
    if solution.model == "full":
        R = np.asarray(_quat_matrices(np.asarray(solution.ys, float)[..., 3:7]))[k]
    else:
        R = np.asarray(_euler_matrices(np.asarray(solution.euler, float)))[k]
    K, N = p.shape[:2]
    base_p = np.zeros((K, 1, 3))
    base_R = np.broadcast_to(np.eye(3), (K, 1, 3, 3))
    return np.concatenate([base_p, p], axis=1), np.concatenate([base_R, R], axis=1)


def solution_poses(solution, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Poses ``(N+1, 3)``, ``(N+1, 3, 3)`` at saved time `index` of a `Solution` (full or axial
    model; see `trajectory_poses`)."""
    p, R = trajectory_poses(solution, [index])
    return p[0], R[0]


def chain_geometry(chain, positions, rotations):
    """Nodes ``(..., N+1, n, 3)``, truss segments ``(..., 2nN, 2, 3)`` (lower end first) and
    truss strains ``ΔL/L0`` ``(..., 2nN)`` of poses ``(..., N+1, 3)``, ``(..., N+1, 3, 3)``
    (leading axes: several poses, e.g. the saved times of a trajectory). Node ``i`` of panel
    ``j`` sits at ``p_j + R_j b_i`` (`kresling_jax.energy.node_positions`)."""
    p, R = np.asarray(positions, float), np.asarray(rotations, float)
    b, a0, b0 = (np.asarray(x, float) for x in _panel_constants(chain.n, chain.R0, chain.delta0))
    nodes = p[..., :, None, :] + np.einsum("...jab,ib->...jia", R, b)
    lower, upper = nodes[..., :-1, :, :], nodes[..., 1:, :, :]
    chi = np.asarray(chain.chirality)[:, None, None]
    diag_upper = np.where(chi > 0, np.roll(upper, -1, axis=-2), np.roll(upper, 1, axis=-2))
    lead = nodes.shape[:-3]
    vert = np.stack([lower, upper], axis=-2).reshape(*lead, -1, 2, 3)
    diag = np.stack([lower, diag_upper], axis=-2).reshape(*lead, -1, 2, 3)
    segments = np.concatenate([vert, diag], axis=-3)
    rest = np.concatenate([np.repeat(a0, chain.n), np.repeat(b0, chain.n)])
    lengths = np.linalg.norm(segments[..., 1, :] - segments[..., 0, :], axis=-1)
    return nodes, segments, lengths / rest - 1.0
