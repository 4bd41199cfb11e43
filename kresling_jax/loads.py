"""External loads on a chain (docs/model.md, "Rigid-panel dynamics", "External loads").

A `Loads` holds everything outside the structure that acts on it:

- **gravity** ``g``: an acceleration along ``-E3`` (nondimensional, in units of ``k_a h0/m``),
  acting on every free panel and the payload; it enters as the potential ``g Σ_j m_j p3_j``;
- a **payload** on the top panel: an extra mass ``m_p`` at the panel's centre and extra
  body-frame principal moments of inertia ``I_p`` (default 0: a point mass);
- **panel loads** (`PanelLoad`): a space-frame force and torque on any free panel with a time
  profile, constant, ramp or harmonic (`PROFILES`);
- **base motion** (`BaseMotion`): a prescribed harmonic translation
  ``u_b(t) = A r(t) sin(Ω t + ψ)`` of the base panel (along ``E3``, off-axis, or any direction
  ``A``), optionally switched on smoothly over ``t_r`` by the envelope ``r(t)`` (``r = 1``
  without a ramp).

With base motion the state is held **relative to the base**: positions and velocities of the
free panels are measured in the frame that translates with the base (it does not rotate), so
every truss and contact term is unchanged and the base's acceleration enters as the inertial
force ``-m_j ü_b(t)`` on every panel. The structure starts at rest relative to the base;
absolute positions are ``p + u_b(t)`` (`BaseMotion.displacement`).

Energy bookkeeping (`kresling_jax.simulate` with ``loads``): the total energy of a loaded run is
kinetic + strain + contact + the gravity potential, in the base frame; the work of the panel
loads and of the inertial force of the base motion, ``W(t) = ∫ Σ_j (F_j · v_j + τ_j · ω_j) dt``,
and the dissipated energy ``W_d(t) = ∫ 2D dt`` (``D`` the Rayleigh function) are integrated
with the state, so that ``E(t) - E(0) = W(t) - W_d(t)`` to the solver's tolerance
(`Solution.work`, `Solution.dissipated`). An integrated state rather than a quadrature over the
saved times: exact to the solver's tolerance whatever the saving, and it costs two scalars.

Build a `Loads` with `loads` (validated, before anything is compiled); a scene without loads
carries ``None`` and compiles exactly the unloaded program.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ._checks import is_traced
from ._types import Array, Float
from .geometry import Chain

PROFILES = ("constant", "ramp", "harmonic")
# Profiles whose load never comes to rest (no steady state to stop at).
PERIODIC_PROFILES = ("harmonic",)


class PanelLoad(eqx.Module):
    """A force and a torque on one free panel, with one time profile ``s(t)``.

    **Fields:**

    - `panel`: static, the free panel ``1..N`` (``N`` the top; panel 0 is the base).
    - `profile`: static, one of `PROFILES`: ``"constant"`` (``s = 1``), ``"ramp"``
      (``s = min(t / ramp_time, 1)``: from 0 to the full load over `ramp_time`, then held) or
      ``"harmonic"`` (``s = sin(Ω t + ψ)``).
    - `force`: ``(3,)`` space-frame force at full load (units ``k_a h0``).
    - `torque`: ``(3,)`` space-frame torque at full load (units ``k_a h0²``).
    - `frequency`: ``Ω`` of the harmonic profile (angular, rad per time unit).
    - `phase`: ``ψ`` of the harmonic profile (radians).
    - `ramp_time`: duration of the ramp (time units).
    """

    panel: int = eqx.field(static=True)
    profile: str = eqx.field(static=True)
    force: Float[Array, " 3"]
    torque: Float[Array, " 3"]
    frequency: Float[Array, ""]
    phase: Float[Array, ""]
    ramp_time: Float[Array, ""]

    def factor(self, t) -> Float[Array, "..."]:
        """The profile ``s(t)`` (dimensionless) at time(s) `t`."""
        t = jnp.asarray(t, self.force.dtype)
        if self.profile == "constant":
            return jnp.ones_like(t)
        if self.profile == "ramp":
            return jnp.clip(t / self.ramp_time, 0.0, 1.0)
        return jnp.sin(self.frequency * t + self.phase)


class BaseMotion(eqx.Module):
    """Prescribed harmonic translation of the base, ``u_b(t) = A r(t) sin(Ω t + ψ)``.

    **Fields:** `amplitude` ``A`` ``(3,)`` (space frame, h0: ``(0, 0, a)`` along ``E3``,
    ``(a, 0, 0)`` off-axis along ``E1``), `frequency` ``Ω`` (angular, rad per time unit),
    `phase` ``ψ`` (radians), `ramp_time` ``t_r >= 0`` (time units): the envelope
    ``r = s³(10 - 15 s + 6 s²)``, ``s = t/t_r``, rises smoothly (twice continuously
    differentiable) from 0 to 1 over ``t_r`` and stays 1; ``t_r = 0`` (default) starts at full
    amplitude. A slow ramp (``t_r`` several periods of the structure's lowest mode) keeps the
    start-up transient of a lightly damped structure small.
    """

    amplitude: Float[Array, " 3"]
    frequency: Float[Array, ""]
    phase: Float[Array, ""]
    ramp_time: Float[Array, ""]

    def _envelope(self, t):
        # r, ṙ, r̈ of the quintic smoothstep; exactly (1, 0, 0) without a ramp or after it.
        tr = jnp.where(self.ramp_time > 0, self.ramp_time, 1.0)
        s = jnp.clip(t / tr, 0.0, 1.0)
        on = (self.ramp_time > 0) & (t < self.ramp_time)
        r = jnp.where(on, s**3 * (10.0 - 15.0 * s + 6.0 * s**2), 1.0)
        dr = jnp.where(on, 30.0 * s**2 * (1.0 - s) ** 2 / tr, 0.0)
        ddr = jnp.where(on, 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / tr**2, 0.0)
        return r, dr, ddr

    def _terms(self, t):
        t = jnp.asarray(t, self.amplitude.dtype)
        arg = self.frequency * t + self.phase
        return (jnp.sin(arg), jnp.cos(arg)), self._envelope(t)

    def displacement(self, t) -> Float[Array, "... 3"]:
        """``u_b(t)`` ``(..., 3)`` (h0) at time(s) `t`."""
        (sn, _), (r, _, _) = self._terms(t)
        return (r * sn)[..., None] * self.amplitude

    def velocity(self, t) -> Float[Array, "... 3"]:
        """``u̇_b(t)`` ``(..., 3)`` (h0 per time unit)."""
        (sn, cs), (r, dr, _) = self._terms(t)
        return (dr * sn + r * self.frequency * cs)[..., None] * self.amplitude

    def acceleration(self, t) -> Float[Array, "... 3"]:
        """``ü_b(t)`` ``(..., 3)`` (h0 per time unit²)."""
        (sn, cs), (r, dr, ddr) = self._terms(t)
        w = self.frequency
        return (ddr * sn + 2.0 * dr * w * cs - r * w**2 * sn)[..., None] * self.amplitude


class Loads(eqx.Module):
    """External loads on a chain (module docstring). Build it with `loads`.

    **Fields:**

    - `gravity`: ``g >= 0``, acceleration along ``-E3`` (units ``k_a h0/m``).
    - `payload_mass`: ``m_p >= 0``, extra mass at the top panel's centre (units ``m``).
    - `payload_inertia`: ``(3,)`` extra body-frame principal moments of the top panel
      (units ``m h0²``).
    - `panel_loads`: tuple of `PanelLoad`.
    - `base`: a `BaseMotion`, or None (the base is fixed).
    """

    gravity: Float[Array, ""]
    payload_mass: Float[Array, ""]
    payload_inertia: Float[Array, " 3"]
    panel_loads: tuple[PanelLoad, ...] = ()
    base: BaseMotion | None = None

    @property
    def axisymmetric(self) -> bool:
        """True when every load acts along or about ``E3`` (concrete check; ``False`` under
        tracing): no off-axis force or torque component and base motion along ``E3`` only.
        The axial model needs it."""
        arrays = [p.force[:2] for p in self.panel_loads] + [p.torque[:2] for p in
                                                             self.panel_loads]
        if self.base is not None:
            arrays.append(self.base.amplitude[:2])
        if is_traced(arrays):
            return False
        return all(not np.any(np.asarray(a)) for a in arrays)

    @property
    def periodic(self) -> bool:
        """True when a load never comes to rest (a harmonic panel load or base motion)."""
        return self.base is not None or any(
            p.profile in PERIODIC_PROFILES for p in self.panel_loads)

    def panel_masses(self, ch: Chain) -> Float[Array, " N"]:
        """Mass of every free panel ``(N,)``, the payload added to the top one."""
        m = jnp.broadcast_to(ch.mass, (ch.num_modules,))
        return m.at[-1].add(self.payload_mass)

    def panel_inertias(self, ch: Chain) -> Float[Array, "N 3"]:
        """Body-frame principal moments of every free panel ``(N, 3)``, payload included."""
        ib = jnp.broadcast_to(ch.inertia_body, (ch.num_modules, 3))
        return ib.at[-1].add(self.payload_inertia)

    def applied(self, ch: Chain, t) -> tuple[Float[Array, "N 3"], Float[Array, "N 3"]]:
        """Space-frame forces and torques ``(N, 3)`` each at time `t` that do work (gravity
        excluded, it is a potential): the panel loads plus the inertial force ``-m_j ü_b(t)``
        of the base motion."""
        dtype = self.gravity.dtype
        force = jnp.zeros((ch.num_modules, 3), dtype)
        torque = jnp.zeros((ch.num_modules, 3), dtype)
        for p in self.panel_loads:
            s = p.factor(t)
            force = force.at[p.panel - 1].add(s * p.force)
            torque = torque.at[p.panel - 1].add(s * p.torque)
        if self.base is not None:
            force = force - self.panel_masses(ch)[:, None] * self.base.acceleration(t)
        return force, torque

    def gravity_energy(self, ch: Chain, heights: Float[Array, " N"]) -> Float[Array, ""]:
        """Gravity potential ``g Σ_j m_j p3_j`` of the free panels at heights `heights`
        (relative to the base plane)."""
        return self.gravity * jnp.sum(self.panel_masses(ch) * heights)

    def __repr__(self) -> str:
        return describe(self)


# --------------------------------------------------------------------------------------------
# Validated constructors (run on concrete Python/NumPy values, before anything is compiled)
# --------------------------------------------------------------------------------------------


def _number(name: str, value, *, low=None, low_open=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        try:
            value = float(np.asarray(value))
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a number, got {value!r}") from None
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if low is not None and (v <= low if low_open else v < low):
        raise ValueError(f"{name} must be {'>' if low_open else '>='} {low}, got {value!r}")
    return v


def _vector(name: str, value, *, nonnegative: bool = False) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 3 numbers, got {value!r}") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be 3 finite numbers, got {np.asarray(value).tolist()}")
    if nonnegative and np.any(v < 0):
        raise ValueError(f"{name} must be 3 numbers >= 0, got {v.tolist()}")
    return v


PANEL_LOAD_KEYS = ("panel", "force", "torque", "profile", "frequency", "phase", "ramp_time")
BASE_MOTION_KEYS = ("amplitude", "frequency", "phase", "ramp_time")


def _check_table(name: str, spec, keys) -> None:
    """`spec` must be a dict whose keys are among `keys` (`name` prefixes the errors)."""
    if not isinstance(spec, dict):
        raise ValueError(f"{name} must be a table/dict of {', '.join(keys)}")
    unknown = set(spec) - set(keys)
    if unknown:
        raise ValueError(f"{name} has unknown keys {sorted(unknown)}; allowed: "
                         f"{', '.join(keys)}")


def panel_load(spec: dict, num_modules: int, *, name: str = "panel_loads[0]",
               dtype=None) -> PanelLoad:
    """A validated `PanelLoad` from a dict with keys `PANEL_LOAD_KEYS`: ``panel`` (``1..N``,
    required), ``force`` and ``torque`` (3 numbers each, default zero), ``profile``
    (``"constant"``, default, ``"ramp"`` or ``"harmonic"``), ``frequency`` (``Ω > 0``, required
    for ``"harmonic"``), ``phase`` (radians, default 0), ``ramp_time`` (``> 0``, required for
    ``"ramp"``). `name` prefixes the error messages."""
    _check_table(name, spec, PANEL_LOAD_KEYS)
    N = num_modules
    panel = spec.get("panel")
    if isinstance(panel, bool) or not isinstance(panel, (int, np.integer)) or not 1 <= panel <= N:
        raise ValueError(f"{name}.panel must be an integer in [1, {N}] (free panels; {N} is the "
                         f"top, 0 the fixed base), got {panel!r}")
    profile = spec.get("profile", "constant")
    if profile not in PROFILES:
        raise ValueError(f"{name}.profile must be one of {PROFILES}, got {profile!r}")
    force = _vector(f"{name}.force", spec.get("force", (0.0, 0.0, 0.0)))
    torque = _vector(f"{name}.torque", spec.get("torque", (0.0, 0.0, 0.0)))
    if profile == "harmonic" and "frequency" not in spec:
        raise ValueError(f"{name}.frequency is required for profile 'harmonic' (Ω > 0, rad per "
                         "time unit)")
    if profile == "ramp" and "ramp_time" not in spec:
        raise ValueError(f"{name}.ramp_time is required for profile 'ramp' (> 0, time units)")
    if profile != "harmonic" and ("frequency" in spec or "phase" in spec):
        raise ValueError(f"{name}: frequency and phase belong to profile 'harmonic', not "
                         f"{profile!r}")
    if profile != "ramp" and "ramp_time" in spec:
        raise ValueError(f"{name}: ramp_time belongs to profile 'ramp', not {profile!r}")
    frequency = _number(f"{name}.frequency", spec.get("frequency", 1.0), low=0.0, low_open=True)
    phase = _number(f"{name}.phase", spec.get("phase", 0.0))
    ramp_time = _number(f"{name}.ramp_time", spec.get("ramp_time", 1.0), low=0.0, low_open=True)
    dtype = dtype or jnp.result_type(float)
    return PanelLoad(panel=int(panel), profile=profile, force=jnp.asarray(force, dtype),
                     torque=jnp.asarray(torque, dtype), frequency=jnp.asarray(frequency, dtype),
                     phase=jnp.asarray(phase, dtype), ramp_time=jnp.asarray(ramp_time, dtype))


def base_motion(spec: dict, *, name: str = "base_motion", dtype=None) -> BaseMotion:
    """A validated `BaseMotion` from a dict with keys `BASE_MOTION_KEYS`: ``amplitude`` (a
    number: along ``E3``; or 3 numbers, space frame; h0; required), ``frequency`` (``Ω > 0``,
    required), ``phase`` (radians, default 0), ``ramp_time`` (``t_r >= 0``, default 0: no
    ramp)."""
    _check_table(name, spec, BASE_MOTION_KEYS)
    for key in ("amplitude", "frequency"):
        if key not in spec:
            raise ValueError(f"{name}.{key} is required")
    amp = spec["amplitude"]
    if isinstance(amp, (int, float, np.floating, np.integer)) and not isinstance(amp, bool):
        amp = (0.0, 0.0, _number(f"{name}.amplitude", amp))
    amp = _vector(f"{name}.amplitude", amp)
    frequency = _number(f"{name}.frequency", spec["frequency"], low=0.0, low_open=True)
    phase = _number(f"{name}.phase", spec.get("phase", 0.0))
    ramp = _number(f"{name}.ramp_time", spec.get("ramp_time", 0.0), low=0.0)
    dtype = dtype or jnp.result_type(float)
    return BaseMotion(amplitude=jnp.asarray(amp, dtype), frequency=jnp.asarray(frequency, dtype),
                      phase=jnp.asarray(phase, dtype), ramp_time=jnp.asarray(ramp, dtype))


def loads(
    num_modules: int,
    *,
    gravity: float = 0.0,
    payload_mass: float = 0.0,
    payload_inertia: float | Sequence[float] | None = None,
    panel_loads: Sequence[dict | PanelLoad] = (),
    base: dict | BaseMotion | None = None,
    dtype=None,
) -> Loads:
    """Build validated `Loads` for a chain of `num_modules` modules.

    **Arguments:**

    - `num_modules`: ``N`` (panel loads name free panels ``1..N``).
    - `gravity`: ``g >= 0`` along ``-E3`` (default 0), units ``k_a h0/m``.
    - `payload_mass`: ``m_p >= 0`` on the top panel's centre (default 0), units of the panel
      mass ``m``.
    - `payload_inertia`: extra body-frame principal moments of the top panel, 3 numbers
      ``>= 0`` or one (the same about every axis); default 0 (a point mass), units ``m h0²``.
    - `panel_loads`: dicts for `panel_load` (or `PanelLoad`s).
    - `base`: a dict for `base_motion` (or a `BaseMotion`), or None (fixed base, default).
    - `dtype`: floating dtype of the arrays (default: JAX's default float).

    **Returns:** a `Loads`. Raises `ValueError` naming the bad parameter and its allowed range.
    """
    if isinstance(num_modules, bool) or not isinstance(num_modules, (int, np.integer)) or (
            num_modules < 1):
        raise ValueError(f"num_modules must be a positive integer, got {num_modules!r}")
    dtype = dtype or jnp.result_type(float)
    g = _number("gravity", gravity, low=0.0)
    mp = _number("payload_mass", payload_mass, low=0.0)
    if payload_inertia is None:
        ip = np.zeros(3)
    elif np.ndim(payload_inertia) == 0:
        ip = np.full(3, _number("payload_inertia", payload_inertia, low=0.0))
    else:
        ip = _vector("payload_inertia", payload_inertia, nonnegative=True)
    pl = []
    for k, spec in enumerate(panel_loads):
        if isinstance(spec, PanelLoad):
            if not 1 <= spec.panel <= num_modules:
                raise ValueError(f"panel_loads[{k}].panel must be in [1, {num_modules}], got "
                                 f"{spec.panel}")
            pl.append(spec)
        else:
            pl.append(panel_load(spec, num_modules, name=f"panel_loads[{k}]", dtype=dtype))
    if base is not None and not isinstance(base, BaseMotion):
        base = base_motion(base, dtype=dtype)
    return Loads(gravity=jnp.asarray(g, dtype), payload_mass=jnp.asarray(mp, dtype),
                 payload_inertia=jnp.asarray(ip, dtype), panel_loads=tuple(pl), base=base)


def describe(lo: Loads) -> str:
    """One readable line per load (numbers and units), for reprs and file metadata."""

    def vec(x):
        if is_traced(x) or np.ndim(x) != 1:
            return "(traced or batched)"
        return "(" + ", ".join(f"{v:.6g}" for v in np.asarray(x, float)) + ")"

    def num(x):
        if is_traced(x) or np.ndim(x) != 0:
            return "(traced or batched)"
        return f"{float(x):.6g}"

    parts = [f"gravity g = {num(lo.gravity)} along -E3 (k_a h0/m)",
             f"payload m_p = {num(lo.payload_mass)} m on the top panel, inertia "
             f"{vec(lo.payload_inertia)} m h0^2"]
    for p in lo.panel_loads:
        prof = {"constant": "constant",
                "ramp": f"ramp over {num(p.ramp_time)} time units",
                "harmonic": f"harmonic sin(Ω t + ψ), Ω = {num(p.frequency)} rad per time unit, "
                            f"ψ = {num(p.phase)} rad"}[p.profile]
        parts.append(f"panel {p.panel}: force {vec(p.force)} k_a h0, torque {vec(p.torque)} "
                     f"k_a h0^2, space frame, {prof}")
    if lo.base is not None:
        parts.append(f"base motion u_b = A r(t) sin(Ω t + ψ), A = {vec(lo.base.amplitude)} "
                     f"h0, Ω = {num(lo.base.frequency)} rad per time unit, ψ = "
                     f"{num(lo.base.phase)} rad, ramp r over t_r = {num(lo.base.ramp_time)} "
                     "time units (0: none)")
    return "Loads(" + "; ".join(parts) + ")"
