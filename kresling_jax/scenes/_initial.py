"""A scene's initial state (pose per its twist rule, at rest, plus the kicks) and the model it
needs (`choose_model`)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._types import Array, Float
from ..dynamics import full_state
from ..rotations import euler_rate_matrix, euler_to_matrix
from ..simulation import MODELS
from ._equilibrium import _min_energy_twists, constrained_equilibrium
from ._scene import KICK_FRAMES, Scene

MODEL_CHOICES = ("auto", *MODELS)


def initial_pose(sc: Scene, axisymmetric: bool | None = None) -> Float[Array, "N 6"]:
    """Generalized coordinates ``(p1, p2, p3, γ, β, α)`` ``(N, 6)`` of the free panels at
    ``t = 0`` per the scene's twist rule (module docstring; absolute heights and twists,
    radians). `axisymmetric` goes to `constrained_equilibrium`."""
    ch = sc.chain
    if sc.twist_rule in ("constrained_free", "constrained_held"):
        return constrained_equilibrium(
            ch, sc.compression, hold_twist=sc.twist_rule == "constrained_held",
            axisymmetric=axisymmetric).coords
    if sc.twist_rule == "stress_free":
        phi = ch.signed_delta0
    else:
        phi = _min_energy_twists(ch, sc.compression)
    z = jnp.zeros_like(sc.compression)
    return jnp.stack([z, z, jnp.cumsum(sc.compression), jnp.cumsum(phi), z, z], axis=-1)


def initial_twists(sc: Scene) -> Float[Array, " N"]:
    """Relative twist ``φ_j`` (radians) of each module at ``t = 0`` per the scene's twist rule
    (for the constrained rules: the relative twists of the equilibrium, exact at zero tilt)."""
    g = initial_pose(sc)[:, 3]
    return jnp.diff(g, prepend=jnp.zeros((1,), g.dtype))


def kick_to_space(omega: Float[Array, "N 3"], euler: Float[Array, "N 3"],
                  frame: str) -> Float[Array, "N 3"]:
    """Space-frame angular velocities ``(N, 3)`` of kicks ``omega`` read in `frame`
    (`KICK_FRAMES`) for panels at 3-2-1 Euler angles ``euler = (γ, β, α)`` (radians):
    ``"space"`` as given, ``"body"`` ``R ω``, ``"euler"`` ``R_ω (ω_3, ω_2, ω_1)`` (the rates
    ``(γ̇, β̇, α̇)`` from ``omega = (α̇, β̇, γ̇)``)."""
    if frame == "space":
        return omega
    if frame == "body":
        R = euler_to_matrix(euler)
        return jnp.einsum("jab,jb->ja", R, omega)
    if frame == "euler":
        return jnp.einsum("jab,jb->ja", euler_rate_matrix(euler), omega[:, ::-1])
    raise ValueError(f"kick_frame must be one of {KICK_FRAMES}, got {frame!r}")


def initial_state(sc: Scene, model: str) -> Float[Array, "N k"]:
    """Initial state of the scene for ``model`` (``"axial"``: ``(N, 4)``, ``"full"``:
    ``(N, 13)``): the pose of `initial_pose`, at rest, plus the kicks (``omega`` read per
    the scene's `kick_frame`). The axial state keeps the heights, twists and axial components
    (it is exact for axisymmetric scenes, whose off-axis coordinates are zero)."""
    return _with_kicks(initial_pose(sc, sc.chain.is_uniform), sc.velocities, sc.omegas,
                       sc.kick_frame, model)


@eqx.filter_jit
def _with_kicks(pose, velocities, omegas, kick_frame: str, model: str) -> Float[Array, "N k"]:
    euler = pose[:, 3:6]
    omega = kick_to_space(omegas, euler, kick_frame)
    if model == "axial":
        return jnp.stack([pose[:, 2], pose[:, 3], velocities[:, 2], omega[:, 2]], axis=-1)
    return full_state(pose[:, :3], euler, velocities, omega)


def choose_model(sc: Scene, model: str = "auto") -> tuple[str, str]:
    """Pick the model a scene needs. Returns ``(model, reason)``.

    ``"auto"`` gives ``"axial"`` when the scene is axisymmetric (every truss of a family of a
    module alike, no off-axis initial motion and no off-axis load: the off-axis coordinates then
    stay exactly zero) and ``"full"`` otherwise. Forcing ``"axial"`` on a non-axisymmetric
    scene is an error.
    """
    if model not in MODEL_CHOICES:
        raise ValueError(f"model must be one of {MODEL_CHOICES}, got {model!r}")
    uniform = sc.chain.is_uniform
    off_axis = bool(np.any(np.asarray(sc.velocities)[:, :2] != 0)
                    or np.any(np.asarray(sc.omegas)[:, :2] != 0))
    off_axis_loads = sc.loads is not None and not sc.loads.axisymmetric
    axisymmetric = uniform and not off_axis and not off_axis_loads
    why = []
    if not uniform:
        why.append("trusses differ within a module (defect)")
    if off_axis:
        why.append("off-axis initial motion (kick)")
    if off_axis_loads:
        why.append("off-axis loads (a force, torque or base motion off E3)")
    if model == "full":
        return "full", "forced by the user"
    if model == "axial":
        if not axisymmetric:
            raise ValueError("model='axial' needs an axisymmetric scene, but this one has "
                             + " and ".join(why) + "; use model='full' or 'auto'")
        return "axial", "forced by the user"
    if axisymmetric:
        return "axial", "axisymmetric scene: off-axis coordinates stay zero"
    return "full", "not axisymmetric: " + " and ".join(why)
