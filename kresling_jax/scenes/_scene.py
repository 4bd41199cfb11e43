"""A scene: one simulation set-up (structure, defects, initial state, kicks, loads, duration,
what to record), built and validated by `scene`."""

from __future__ import annotations

import math
from collections.abc import Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._checks import check_compression, check_duration
from .._types import Array, Float
from ..geometry import Chain
from ..loads import Loads
from ..loads import loads as make_loads

TWIST_RULES = ("min_energy", "stress_free", "constrained_free", "constrained_held")
KICK_FRAMES = ("space", "body", "euler")
# Bounds that keep a scene's arrays in memory (a typo in a TOML file must not exhaust it;
# `kresling_jax._checks.MAX_SIDES` bounds n everywhere).
MAX_SAVES = 1_000_000


class Scene(eqx.Module):
    """One simulation set-up.

    **Fields:**

    - `name`, `description`: static strings.
    - `chain`: the `Chain` (with any defects already applied).
    - `compression`: ``(N,)`` initial height of each module as a fraction of its stress-free
      height (``> 0``; 1 = not compressed).
    - `twist_rule`: static, see the module docstring (default ``"min_energy"``).
    - `velocities`: ``(N, 3)`` initial velocities of the free panels (kicks), default zero.
    - `omegas`: ``(N, 3)`` initial angular velocities (rad per unit time) as given, read per
      `kick_frame`.
    - `kick_frame`: static, ``"space"`` (default), ``"body"`` or ``"euler"`` (module docstring).
    - `t1`: duration (nondimensional time).
    - `num_saves`: static, number of equally spaced saved times in ``[0, t1]``.
    - `settle_tol`: static, steady-state stop threshold (None = integrate to `t1`).
    - `loads`: external loads (`kresling_jax.loads.Loads`: gravity, payload, panel forces and
      torques, base motion), or None (default: no loads, the unloaded program).
    """

    name: str = eqx.field(static=True)
    description: str = eqx.field(static=True)
    chain: Chain
    compression: Float[Array, " N"]
    twist_rule: str = eqx.field(static=True)
    velocities: Float[Array, "N 3"]
    omegas: Float[Array, "N 3"]
    t1: Float[Array, ""]
    num_saves: int = eqx.field(static=True)
    settle_tol: float | None = eqx.field(static=True)
    kick_frame: str = eqx.field(static=True, default="space")
    loads: Loads | None = None

    @property
    def ts(self) -> Float[Array, " T"]:
        return jnp.linspace(0.0, self.t1, self.num_saves, dtype=self.compression.dtype)


def scene(
    ch: Chain,
    compression: float | Sequence[float],
    *,
    name: str = "custom",
    description: str = "",
    twist_rule: str = "min_energy",
    kicks: Sequence[dict] = (),
    t1: float = 150.0,
    num_saves: int = 601,
    settle_tol: float | None = None,
    kick_frame: str = "space",
    gravity: float = 0.0,
    payload_mass: float = 0.0,
    payload_inertia: float | Sequence[float] | None = None,
    panel_loads: Sequence[dict] = (),
    base_motion: dict | None = None,
) -> Scene:
    """Build a validated `Scene`.

    **Arguments:**

    - `ch`: the `Chain` (apply defects first with `Chain.with_defect`).
    - `compression`: initial module height(s) as fraction(s) of the stress-free height, scalar
      or one per module, each in ``(0, 2]`` (docs/model.md, "Allowed ranges").
    - `twist_rule`: one of `TWIST_RULES`: ``"min_energy"`` (default), ``"stress_free"``,
      ``"constrained_free"``, ``"constrained_held"`` (module docstring).
    - `kicks`: dicts ``{"panel": j, "velocity": (3,), "omega": (3,)}`` with ``1 <= j <= N`` (the
      top panel is ``N``); omitted vectors are zero; ``velocity`` is space-frame, ``omega`` is
      read per `kick_frame`, rad per unit time.
    - `kick_frame`: ``"space"`` (default), ``"body"`` or ``"euler"``.
    - `t1`: duration ``> 0`` (default 150); `num_saves`: saved times, ``>= 2`` (default 601).
    - `settle_tol`: steady-state stop threshold, or None (default). Not with a harmonic load
      or base motion (they never come to rest).
    - `gravity`, `payload_mass`, `payload_inertia`, `panel_loads`, `base_motion`: external
      loads (`kresling_jax.loads.loads`; docs/model.md, "External loads"): ``g >= 0`` along
      ``-E3``; a payload ``m_p >= 0`` (and body-frame inertia, 3 numbers) on the top panel;
      dicts ``{"panel": j, "force": (3,), "torque": (3,), "profile": "constant" | "ramp" |
      "harmonic", "frequency": Ω, "phase": ψ, "ramp_time": t_r}`` (``1 <= j <= N``, space
      frame); ``{"amplitude": a or (3,), "frequency": Ω, "phase": ψ}`` for the base motion
      ``u_b = A sin(Ω t + ψ)`` (a number is along ``E3``). All absent (the default): no
      loads, ``Scene.loads = None``.
    """
    N = ch.num_modules
    dtype = ch.R0.dtype
    comp = _float_array("compression", compression)
    comp = np.broadcast_to(comp, (N,)) if comp.ndim == 0 else comp
    if comp.shape != (N,):
        raise ValueError(f"compression must be a scalar or have {N} entries, got {comp.shape}")
    check_compression("compression", comp)
    if twist_rule not in TWIST_RULES:
        raise ValueError(f"twist_rule must be one of {TWIST_RULES}, got {twist_rule!r}")
    if kick_frame not in KICK_FRAMES:
        raise ValueError(f"kick_frame must be one of {KICK_FRAMES}, got {kick_frame!r}")
    if isinstance(t1, bool) or not isinstance(t1, (int, float)):
        raise ValueError(f"t1 must be a finite number > 0, got {t1!r}")
    check_duration("t1", t1)
    if (isinstance(num_saves, bool) or not isinstance(num_saves, int)
            or not 2 <= num_saves <= MAX_SAVES):
        raise ValueError(f"num_saves must be an integer in [2, {MAX_SAVES}], got {num_saves!r}")
    if settle_tol is not None and not (isinstance(settle_tol, (int, float))
                                       and not isinstance(settle_tol, bool)
                                       and 0 < settle_tol < math.inf):
        raise ValueError(f"settle_tol must be None or a finite number > 0, got {settle_tol!r}")
    vel = np.zeros((N, 3))
    om = np.zeros((N, 3))
    for k, kick in enumerate(kicks):
        unknown = set(kick) - {"panel", "velocity", "omega"}
        if unknown:
            raise ValueError(f"kicks[{k}] has unknown keys {sorted(unknown)}; "
                             "allowed: panel, velocity, omega")
        panel = kick.get("panel")
        if isinstance(panel, bool) or not isinstance(panel, int) or not 1 <= panel <= N:
            raise ValueError(f"kicks[{k}].panel must be an integer in [1, {N}], got {panel!r}")
        for key, arr in (("velocity", vel), ("omega", om)):
            v = _float_array(f"kicks[{k}].{key}", kick.get(key, (0.0, 0.0, 0.0)))
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ValueError(f"kicks[{k}].{key} must be 3 finite numbers, got {v.tolist()}")
            arr[panel - 1] += v
    lo = None
    if gravity or payload_mass or payload_inertia is not None or panel_loads or (
            base_motion is not None):
        lo = make_loads(N, gravity=gravity, payload_mass=payload_mass,
                        payload_inertia=payload_inertia, panel_loads=panel_loads,
                        base=base_motion, dtype=dtype)
        if settle_tol is not None and lo.periodic:
            raise ValueError("settle_tol must be None for a scene with a harmonic load or base "
                             "motion: it never comes to rest")
    return Scene(
        name=name, description=description, chain=ch, compression=jnp.asarray(comp, dtype),
        twist_rule=twist_rule, velocities=jnp.asarray(vel, dtype), omegas=jnp.asarray(om, dtype),
        t1=jnp.asarray(t1, dtype), num_saves=num_saves, settle_tol=settle_tol,
        kick_frame=kick_frame, loads=lo,
    )


def _float_array(name: str, value) -> np.ndarray:
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number or a list of numbers, got {value!r}") from None

