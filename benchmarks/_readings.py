"""Readings of the paper for the convention study (`conventions.py`) beyond the package's own
convention parameters: which trusses form "one side" of the tube, the compressed stable state
as the start of the kicked scenes, the end state of a quasi-static press, the paper's body
frame of a kick, and the module outcome read off the plotted window of a figure.

Angles in radians; heights in stress-free module heights.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

import kresling_jax as kj
from kresling_jax import compression, dynamics, geometry, scenes


def side_trusses(ch, azimuth: float | None = None) -> list[list[int]]:
    """For every module (bottom first) the two adjacent vertical trusses nearest one azimuth of
    the tube at its stress-free state: truss ``i`` of module ``j`` spans the azimuths
    ``2πi/n + g_j`` to ``2πi/n + g_{j+1}`` (``g`` the panels' stress-free twists), its
    midpoint stands for it. Default azimuth: the middle of trusses 0 and 1 of the bottom
    module (the preset's damaged pair there)."""
    n = ch.n
    _, g = (np.asarray(x) for x in geometry.stress_free_pose(ch))
    mid = 0.5 * (g[:-1] + g[1:])  # (N,)
    if azimuth is None:
        azimuth = math.pi / n + mid[0]
    out = []
    for j in range(ch.num_modules):
        # Centre of the pair (i, i + 1) of module j, against the azimuth (mod 2π).
        centres = 2 * math.pi * np.arange(n) / n + math.pi / n + mid[j]
        gap = np.abs((centres - azimuth + math.pi) % (2 * math.pi) - math.pi)
        i = int(np.argmin(gap))
        out.append([i, (i + 1) % n])
    return out


def defects_for(reading: str, ch, stiffness: float = 0.5, damping: float = 0.5) -> list[dict]:
    """The two weakened vertical trusses of Fig. 12c under a reading of "the two vertical
    trusses along one side of the structure" (1-based modules, as the presets):
    ``helix`` trusses 0 and 1 of every module (the preset; they lie on a helix, not on one
    side), ``bottom`` / ``top`` trusses 0 and 1 of the bottom / top module only, ``side`` the
    pair nearest one azimuth in every module (`side_trusses`)."""
    N = ch.num_modules
    if reading == "helix":
        pairs = {m: [0, 1] for m in range(N)}
    elif reading == "bottom":
        pairs = {0: [0, 1]}
    elif reading == "top":
        pairs = {N - 1: [0, 1]}
    elif reading == "side":
        pairs = dict(enumerate(side_trusses(ch)))
    else:
        raise ValueError(f"defect reading must be helix, bottom, top or side, got {reading!r}")
    return [dict(module=m + 1, family="vertical", trusses=t, stiffness=stiffness,
                 damping=damping) for m, t in pairs.items()]


def start_compression(reading: str, spec: dict) -> float:
    """Initial height of every module of a kicked scene: ``preset`` the preset's (22.5 %),
    ``stable`` the second stable height of its design (at rest there, the kick is the only
    energy), ``0.25`` a quarter."""
    if reading == "preset":
        return float(spec["compression"])
    if reading == "0.25":
        return 0.25
    if reading == "stable":
        mod = kj.module(n=spec["n"], R0=spec["R0"], delta0=math.radians(spec["delta0_deg"]))
        return float(kj.stable_states(mod).other_height)
    raise ValueError(f"compression reading must be preset, stable or 0.25, got {reading!r}")


def press_pose(ch, compression_: float, twist: str, num: int = 121) -> np.ndarray:
    """Generalized coordinates ``(N, 6)`` of the chain at the end of a quasi-static press
    (`kresling_jax.compression.compression_path`, panel contact as in `ch`) from the
    stress-free height ``N`` to ``N · compression_``, the top twist free or locked: the
    modules snap one at a time instead of being pressed alike."""
    N = ch.num_modules
    heights = jnp.linspace(float(N), N * compression_, num)
    path = compression.compression_path(ch, heights, twist=twist)
    x = np.asarray(path.points.coords[-1])
    z = np.concatenate([x[: N - 1], [N * compression_]])
    g = x[N - 1:]
    pose = np.zeros((N, 6))
    pose[:, 2], pose[:, 3] = z, g
    return pose


def press_heights(pose: np.ndarray) -> np.ndarray:
    return np.diff(pose[:, 2], prepend=0.0)


def paper_body_to_space(omega, pose, ch) -> np.ndarray:
    """Space-frame angular velocities ``(N, 3)`` of kicks given in the paper's body frame, in
    which a panel at its stress-free state is unturned (its nodes carry ``δ0``, Eq. 5a): the
    project's body frame turned back by the panel's stress-free twist ``g_j``. At zero tilt
    ``ω = Rz(γ_j − g_j) ω_paper``."""
    _, g = (np.asarray(x) for x in geometry.stress_free_pose(ch))
    turn = np.asarray(pose)[:, 3] - g[1:]
    c, s = np.cos(turn), np.sin(turn)
    w = np.asarray(omega)
    return np.stack([c * w[:, 0] - s * w[:, 1], s * w[:, 0] + c * w[:, 1], w[:, 2]], -1)


def state_from_pose(pose, velocities, omegas_space, model: str) -> np.ndarray:
    """The initial state for `model` from a pose ``(N, 6)``, space-frame velocities and angular
    velocities (as `kresling_jax.scenes.initial_state` builds it)."""
    pose = jnp.asarray(pose)
    if model == "axial":
        return np.asarray(jnp.stack([pose[:, 2], pose[:, 3], jnp.asarray(velocities)[:, 2],
                                     jnp.asarray(omegas_space)[:, 2]], -1))
    return np.asarray(dynamics.full_state(pose[:, :3], pose[:, 3:6], jnp.asarray(velocities),
                                          jnp.asarray(omegas_space)))


def window_deployed(ch, heights, ts, windows):
    """Modules deployed (by the final state alone, as a plot's reader sees it: on the extended
    side of the saddle height, upright) at the saved time nearest each window end. Traceable:
    ``heights`` ``(T, N)``, ``ts`` ``(T,)``; returns ``(W,)`` counts."""
    wc = scenes.chain_criterion(ch).wells
    idx = jnp.argmin(jnp.abs(ts[None, :] - jnp.asarray(windows)[:, None]), axis=1)
    h = heights[idx]  # (W, N)
    a = jnp.abs(h)
    on_ext = jnp.where(wc.extended_above, a > wc.saddle_height, a < wc.saddle_height)
    return jnp.sum(on_ext & (h > 0), axis=-1)
