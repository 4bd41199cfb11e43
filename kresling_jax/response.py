"""Frequency response to base motion, linear and nonlinear (docs/model.md, "Modal analysis",
"Frequency response").

**Linear.** About an equilibrium ``q0`` (free panels' coordinates ``(p1, p2, p3, γ, β, α)``,
`kresling_jax.modes`) the motion relative to a base translated by ``u_b(t) e`` obeys

    M q̈ + C q̇ + K q = -M r ü_b,

with ``K`` the Hessian of the potential (`kresling_jax.modes.stiffness_matrix`), ``M`` the
kinetic-energy metric (`kresling_jax.modes.mass_matrix`, plus a payload on the top panel),
``C`` the Hessian of the Rayleigh function of the truss length rates with respect to the
generalized velocities (`damping_matrix`, by `jax.hessian`, as ``K``: the damping model of the
simulator, linearised), and ``r`` the influence vector: ``e`` on every panel's centre, 0 on its
angles (a translation of the base moves every panel rigidly with it). For
``u_b = U e^{iΩt}`` the relative response is ``X = Ω² (K - Ω² M + iΩ C)⁻¹ M r U``, and the
**transmissibility** from the base to the top panel's centre, along ``e``, is

    T(Ω) = 1 + e · X_top / U,

``|T| → 1`` as ``Ω → 0`` (the structure follows its base), peaks near the natural frequencies
of the modes that ``e`` excites, and falls below 1 above them (isolation). ``e = E3``
(``"axial"``) excites the axial modes of an axisymmetric state; ``e = E1`` (``"off_axis"``)
the off-axis ones.

**Nonlinear.** `nonlinear_response` integrates the full equations (`kresling_jax.simulate`
with `kresling_jax.loads.BaseMotion`, relative to the base) for every amplitude and frequency,
in one compiled, batched program (`jax.vmap`): each run lasts a whole number of periods and the
last ones are sampled; the **amplitude ratio** is the first Fourier harmonic of the top panel's
absolute displacement along ``e`` over the base amplitude (it equals ``|T|`` in the linear
limit). Runs start on the linear steady state (small start-up transient) or at rest, each
frequency on its own (``sweep="independent"``) or stepped up or down in frequency, each from
the previous one's final state (``"up"``, ``"down"``: the jumps and hysteresis of a nonlinear
resonance).

Frequencies are angular, ``Ω`` in units of ``sqrt(k_a/m)`` (rad per time unit), as in
`kresling_jax.modes`.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._types import Array, Bool, Float, Int
from .dynamics import full_state
from .energy import dissipation
from .geometry import Chain, KreslingModule, chain
from .loads import BaseMotion, Loads
from .loads import loads as make_loads
from .modes import (
    AXIAL_COORDS,
    _poses,
    axisymmetric_coords,
    coordinate_energy,
    generalized_modes,
    mass_matrix,
    stiffness_matrix,
    stress_free_length_jacobian,
)
from .rotations import euler_rate_matrix, euler_to_matrix
from .simulation import SOLVERS, STATUS_NAMES, Solution, Status, simulate
from .statics import stable_states

DIRECTIONS = {"axial": (0.0, 0.0, 1.0), "off_axis": (1.0, 0.0, 0.0)}
STATES = ("A", "B")
SWEEPS = ("independent", "up", "down")
# `NonlinearResponse.status` codes: indices into `STATUS_NAMES`, the `kresling_jax.Status`
# names (from `kresling_jax.simulation`).
STARTS = ("linear", "rest")


def _direction(direction: str) -> np.ndarray:
    if direction not in DIRECTIONS:
        raise ValueError(f"direction must be one of {tuple(DIRECTIONS)}, got {direction!r}")
    return np.asarray(DIRECTIONS[direction])


def _frequencies(frequencies, dtype) -> Float[Array, " F"]:
    w = np.asarray(frequencies, dtype=float)
    if w.ndim == 0:
        w = w[None]
    if w.ndim != 1 or w.size < 1 or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ValueError("frequencies must be a 1-D array of finite angular frequencies > 0 "
                         f"(rad per time unit), got {np.asarray(frequencies).tolist()!r}")
    return jnp.asarray(w, dtype)


# --------------------------------------------------------------------------------------------
# Equilibria and the linearised system
# --------------------------------------------------------------------------------------------


def equilibrium_coords(ch: Chain, state: str = "A") -> Float[Array, "N 6"]:
    """Coordinates ``(N, 6)`` of an unloaded equilibrium of a chain: ``"A"`` every module at
    its stress-free state (``h = 1``, ``φ = χ δ0``), ``"B"`` every module at its other stable
    state (`kresling_jax.statics.stable_states`; each module at a stationary point of its own
    path is an equilibrium of the chain). Raises where a module has no other stable state or
    the statics did not converge. A loaded equilibrium (gravity, payload) is the final state of
    a settled run: `coords_from_state`."""
    if state not in STATES:
        raise ValueError(f"state must be one of {STATES}, got {state!r}")
    N = ch.num_modules
    if state == "A":
        heights, phis = jnp.ones(N, ch.R0.dtype), ch.signed_delta0
    else:
        hs, ps = [], []
        for j in range(N):
            st = stable_states(ch.module(j))
            if not bool(st.ok):
                raise ValueError(f"state 'B': the stable-state search of module {j + 1} did not "
                                 "converge")
            if not bool(st.has_other):
                raise ValueError(f"state 'B': module {j + 1} (delta0 = "
                                 f"{math.degrees(float(ch.delta0[j])):.4g} deg) has no other "
                                 "stable state (region I, monostable); use state 'A'")
            hs.append(st.other_height)
            ps.append(st.other_phi)
        heights, phis = jnp.stack(hs), jnp.stack(ps)
    return axisymmetric_coords(jnp.cumsum(heights), jnp.cumsum(phis))


def coords_from_state(model: str, y: Float[Array, "N k"]) -> Float[Array, "N 6"]:
    """Generalized coordinates ``(N, 6)`` of a simulated panel state (e.g. the final state of
    a settled loaded run, `Solution.y_final`), ``model`` ``"full"`` or ``"axial"``."""
    from .rotations import quat_to_euler

    y = jnp.asarray(y)
    if model == "axial":
        z = jnp.zeros_like(y[:, 0])
        return jnp.stack([z, z, y[:, 0], y[:, 1], z, z], axis=-1)
    if model != "full":
        raise ValueError(f"model must be 'full' or 'axial', got {model!r}")
    return jnp.concatenate([y[:, 0:3], quat_to_euler(y[:, 3:7])], axis=-1)


def damping_matrix(ch: Chain, coords: Float[Array, "N 6"]) -> Float[Array, "6N 6N"]:
    """``C = ∂²D/∂q̇²`` at `coords` (autodiff Hessian of the Rayleigh function
    `kresling_jax.energy.dissipation` with respect to the generalized velocities
    ``(ṗ, γ̇, β̇, α̇)``, ``ω = R_ω Θ̇``): the damping force is ``-C q̇``. ``D`` is quadratic in
    the velocities, so ``C`` is exact, not a linearisation in them."""
    coords = jnp.asarray(coords)
    positions, rotations = _poses(coords)
    rw = euler_rate_matrix(coords[:, 3:])
    zero = jnp.zeros((1, 3), coords.dtype)

    def rayleigh(qd):
        qd = qd.reshape(coords.shape)
        om = jnp.einsum("jab,jb->ja", rw, qd[:, 3:])
        return dissipation(ch, positions, rotations, jnp.concatenate([zero, qd[:, :3]]),
                           jnp.concatenate([zero, om]))

    return jax.hessian(rayleigh)(jnp.zeros(coords.size, coords.dtype))


def loaded_mass_matrix(ch: Chain, coords: Float[Array, "N 6"],
                       loads: Loads | None = None) -> Float[Array, "6N 6N"]:
    """`kresling_jax.modes.mass_matrix` plus the payload of `loads` on the top panel: its mass
    ``m_p I3`` and ``R_ωᵀ R I_p Rᵀ R_ω`` of its body-frame inertia ``I_p``."""
    M = mass_matrix(ch, coords)
    if loads is None:
        return M
    euler = coords[-1, 3:]
    R = euler_to_matrix(euler)
    rw = euler_rate_matrix(euler)
    rot = rw.T @ (R * loads.payload_inertia.astype(coords.dtype)) @ R.T @ rw
    k = 6 * (ch.num_modules - 1)
    M = M.at[k:k + 3, k:k + 3].add(loads.payload_mass * jnp.eye(3, dtype=coords.dtype))
    return M.at[k + 3:k + 6, k + 3:k + 6].add(rot)


class LinearSystem(eqx.Module):
    """The linearised motion about an equilibrium, ``M q̈ + C q̇ + K q = Q`` (``D = 6N``
    coordinates, panel by panel ``(p1, p2, p3, γ, β, α)``).

    **Fields:** `coords` ``(N, 6)`` (the equilibrium), `mass`, `damping`, `stiffness`
    ``(D, D)``, `natural_frequencies` ``(D,)`` (undamped, ascending, ``sqrt(max(λ, 0))``,
    angular), `eigenvalues` ``(D,)`` (``λ = Ω²``), `is_axial` ``(D,)`` (more than half the
    mode's kinetic energy in ``p3``, ``γ``), `residual` (``max |∂(U + V_g)/∂q|``: 0 at an
    equilibrium, the gravity potential ``V_g`` included), `stable` (every ``λ`` non-negative
    to a relative ``1e-9``).
    """

    coords: Float[Array, "N 6"]
    mass: Float[Array, "D D"]
    damping: Float[Array, "D D"]
    stiffness: Float[Array, "D D"]
    natural_frequencies: Float[Array, " D"]
    eigenvalues: Float[Array, " D"]
    is_axial: Bool[Array, " D"]
    residual: Float[Array, ""]
    stable: Bool[Array, ""]


@eqx.filter_jit
def linear_system(ch: Chain, coords: Float[Array, "N 6"],
                  loads: Loads | None = None) -> LinearSystem:
    """`LinearSystem` of a chain about `coords` (an equilibrium: `equilibrium_coords`, or
    `coords_from_state` of a settled loaded run), with the payload and gravity of `loads`
    (gravity only moves the equilibrium: its potential is linear, its Hessian 0)."""
    coords = jnp.asarray(coords)
    K = stiffness_matrix(ch, coords)
    M = loaded_mass_matrix(ch, coords, loads)
    C = damping_matrix(ch, coords)
    lam, x = generalized_modes(K, M)
    share = x * (M @ x)
    axial = jnp.tile(jnp.zeros(6, bool).at[jnp.asarray(AXIAL_COORDS)].set(True), ch.num_modules)
    weight = jnp.sum(jnp.where(axial[:, None], share, 0.0), axis=0)

    def potential(q):
        u = coordinate_energy(ch, q)
        return u if loads is None else u + loads.gravity_energy(ch, q[:, 2])

    residual = jnp.max(jnp.abs(jax.grad(potential)(coords)))
    return LinearSystem(coords=coords, mass=M, damping=C, stiffness=K,
                        natural_frequencies=jnp.sqrt(jnp.maximum(lam, 0.0)), eigenvalues=lam,
                        is_axial=weight > 0.5, residual=residual,
                        stable=jnp.all(lam > -1e-9 * jnp.max(jnp.abs(lam))))


def _influence(N: int, e, dtype) -> Float[Array, " D"]:
    r = jnp.zeros((N, 6), dtype).at[:, :3].set(jnp.asarray(e, dtype))
    return r.ravel()


def _relative_response(sys: LinearSystem, w, r):
    """``X(Ω) = Ω² (K - Ω² M + iΩ C)⁻¹ M r`` ``(F, D)`` complex, per unit base amplitude."""
    K, M, C = sys.stiffness, sys.mass, sys.damping
    f = M @ r

    def one(w):
        A = (K - w**2 * M).astype(jnp.result_type(K, 1j)) + 1j * w * C
        return jnp.linalg.solve(A, (w**2 * f).astype(A.dtype))

    return jax.vmap(one)(w)


def _check_system(sys: LinearSystem) -> None:
    scale = float(jnp.max(jnp.abs(sys.stiffness)))
    if float(sys.residual) > 1e-6 * max(scale, 1.0):
        raise ValueError(f"coords: not an equilibrium (max |dU/dq| = {float(sys.residual):.3g});"
                         " linearise about an equilibrium (equilibrium_coords, or the final "
                         "state of a settled run)")
    if not bool(sys.stable):
        raise ValueError("coords: the state is unstable (a negative stiffness eigenvalue): it "
                         "has no steady-state response")


class Transmissibility(eqx.Module):
    """Linear transmissibility from base motion to the top panel (module docstring).

    **Fields:**

    - `frequencies`: ``(F,)`` angular frequencies ``Ω`` (rad per time unit, ``sqrt(k_a/m)``).
    - `transmissibility`: ``(F,)`` ``|T(Ω)|``, the top panel centre's absolute displacement
      amplitude along `direction` per unit base amplitude.
    - `phase`: ``(F,)`` ``arg T`` (radians; the top panel's lag is ``-phase``).
    - `response`: ``(F, D)`` complex relative response ``X/U`` of every coordinate.
    - `direction`: static, ``"axial"`` (``E3``) or ``"off_axis"`` (``E1``).
    - `system`: the `LinearSystem` (its `natural_frequencies`, `stable`, `residual`).
    """

    frequencies: Float[Array, " F"]
    transmissibility: Float[Array, " F"]
    phase: Float[Array, " F"]
    response: Array
    direction: str = eqx.field(static=True)
    system: LinearSystem

    @property
    def peak_index(self) -> int:
        """Index of the largest ``|T|`` on the frequency grid."""
        return int(np.argmax(np.asarray(self.transmissibility)))

    @property
    def peak_frequency(self) -> float:
        """Frequency of the largest ``|T|`` on the grid (resolution: the grid spacing)."""
        return float(self.frequencies[self.peak_index])

    def excited_frequencies(self) -> np.ndarray:
        """Natural frequencies of the modes `direction` excites (axial or off-axis modes)."""
        s = self.system
        axial = np.asarray(s.is_axial)
        keep = axial if self.direction == "axial" else ~axial
        return np.asarray(s.natural_frequencies)[keep]


@eqx.filter_jit
def _transmissibility(sys, w, e, N):
    r = _influence(N, e, w.dtype)
    X = _relative_response(sys, w, r)
    top = X[:, 6 * (N - 1):6 * (N - 1) + 3] @ e.astype(X.dtype)
    T = 1.0 + top
    return jnp.abs(T), jnp.angle(T), X


def transmissibility(
    ch: Chain,
    coords: Float[Array, "N 6"],
    frequencies: Float[Array, " F"],
    *,
    direction: str = "axial",
    loads: Loads | None = None,
    system: LinearSystem | None = None,
) -> Transmissibility:
    """Linear transmissibility ``|T(Ω)|`` from base motion along `direction` to the top panel's
    centre (module docstring).

    **Arguments:**

    - `ch`: the `Chain` (its damping rule and scale give ``C``).
    - `coords`: ``(N, 6)`` a stable equilibrium (`equilibrium_coords` ``"A"`` / ``"B"``, or
      `coords_from_state` of a settled loaded run).
    - `frequencies`: ``(F,)`` angular frequencies ``> 0`` (rad per time unit).
    - `direction`: ``"axial"`` (base motion and response along ``E3``, default) or
      ``"off_axis"`` (along ``E1``).
    - `loads`: the payload (mass and inertia) of a `kresling_jax.loads.Loads`, or None; base
      motion and panel loads in it play no part.
    - `system`: a precomputed `LinearSystem` (skips `linear_system`).

    **Returns:** a `Transmissibility`. Raises where the state is unstable or not an
    equilibrium (no steady state to linearise about).
    """
    e = _direction(direction)
    coords = jnp.asarray(coords)
    if coords.shape != (ch.num_modules, 6):
        raise ValueError(f"coords must have shape ({ch.num_modules}, 6), got {coords.shape}")
    w = _frequencies(frequencies, coords.dtype)
    sys = linear_system(ch, coords, loads) if system is None else system
    _check_system(sys)
    mag, ph, X = _transmissibility(sys, w, jnp.asarray(e, w.dtype), ch.num_modules)
    return Transmissibility(frequencies=w, transmissibility=mag, phase=ph, response=X,
                            direction=direction, system=sys)


# --------------------------------------------------------------------------------------------
# Closed form at the stress-free state (first derivatives only: cheap to differentiate)
# --------------------------------------------------------------------------------------------


@eqx.filter_jit
def stress_free_system(mod: KreslingModule, *, damping_scale=1.0, payload_mass=0.0):
    """``(K, C, M)`` ``(6, 6)`` of one module (base fixed) at its stress-free state, in closed
    form: every truss is at its rest length there, so ``K = Jᵀ diag(k) J`` and
    ``C = 2ζ Jᵀ diag(c) J`` with ``J = ∂L/∂q`` (``k = (1, r_k)``, ``c = (1, r_c)`` per family,
    ``ζ = s a0/√n``, the ``"critical"`` damping rule with scale ``s``), and
    ``M = diag(m + m_p, m + m_p, m + m_p, 2 I0, I0, I0)`` (``m = 1``, thin disk
    ``I0 = R0²/4``). The same matrices as `linear_system` there (tested), with no Hessian."""
    dtype = jnp.result_type(mod.R0)
    J = stress_free_length_jacobian(mod)
    ones = jnp.ones(mod.n, dtype)
    k = jnp.concatenate([ones, mod.r_k * ones])
    c = jnp.concatenate([ones, mod.r_c * ones])
    zeta = damping_scale * mod.a0 / math.sqrt(mod.n)
    i0 = mod.R0**2 / 4.0
    mt = 1.0 + payload_mass
    M = jnp.diag(jnp.stack([mt, mt, mt, 2 * i0, i0, i0]).astype(dtype))
    return J.T @ (k[:, None] * J), 2.0 * zeta * (J.T @ (c[:, None] * J)), M


def stress_free_transmissibility(mod: KreslingModule, frequencies, *, direction="axial",
                                 damping_scale=1.0, payload_mass=0.0) -> Float[Array, " F"]:
    """``|T(Ω)|`` of one module at its stress-free state from `stress_free_system` (closed
    form, differentiable in the design; `frequencies` may be traced)."""
    dtype = jnp.result_type(mod.R0)
    e = jnp.asarray(_direction(direction), dtype)
    # The scale and the payload travel as arrays: one compiled program serves every value.
    return _stress_free_transmissibility(mod, frequencies, e, jnp.asarray(damping_scale, dtype),
                                         jnp.asarray(payload_mass, dtype))


@eqx.filter_jit
def _stress_free_transmissibility(mod, frequencies, e, damping_scale, payload_mass):
    K, C, M = stress_free_system(mod, damping_scale=damping_scale, payload_mass=payload_mass)
    w = jnp.atleast_1d(jnp.asarray(frequencies, K.dtype))
    r = _influence(1, e, K.dtype)
    sys = LinearSystem(coords=jnp.zeros((1, 6), K.dtype), mass=M, damping=C, stiffness=K,
                       natural_frequencies=jnp.zeros(6, K.dtype),
                       eigenvalues=jnp.zeros(6, K.dtype), is_axial=jnp.zeros(6, bool),
                       residual=jnp.zeros((), K.dtype), stable=jnp.asarray(True))
    X = _relative_response(sys, w, r)
    return jnp.abs(1.0 + X[:, :3] @ e.astype(X.dtype))


# --------------------------------------------------------------------------------------------
# Nonlinear steady state (batched simulations)
# --------------------------------------------------------------------------------------------


class NonlinearResponse(eqx.Module):
    """Steady-state response to harmonic base motion from simulations (module docstring).

    **Fields** (``A`` amplitudes, ``F`` frequencies, in the order given):

    - `frequencies` ``(F,)``, `amplitudes` ``(A,)`` (base displacement amplitude, h0).
    - `amplitude_ratio` ``(A, F)``: first Fourier harmonic of the top panel centre's absolute
      displacement along `direction`, over the measuring window, divided by the amplitude
      (``|T|`` in the linear limit).
    - `peak_ratio` ``(A, F)``: half its peak-to-peak excursion over the amplitude (all
      harmonics: shows distortion).
    - `drift` ``(A, F)``: relative change of the first harmonic between the two halves of the
      measuring window (small: steady; large: still in its transient, use more `cycles`).
    - `ok` ``(A, F)``: the run completed; `status` ``(A, F)``: its `Status` as an index into
      `STATUS_NAMES`.
    - `final_states` ``(A, F, N, k)``: each run's final state (relative to the base).
    - `direction`, `sweep`, `start`, `model` (static strings); `cycles`, `measure_cycles`
      (static ints).
    """

    frequencies: Float[Array, " F"]
    amplitudes: Float[Array, " A"]
    amplitude_ratio: Float[Array, "A F"]
    peak_ratio: Float[Array, "A F"]
    drift: Float[Array, "A F"]
    ok: Bool[Array, "A F"]
    status: Int[Array, "A F"]
    final_states: Float[Array, "A F N k"]
    direction: str = eqx.field(static=True)
    sweep: str = eqx.field(static=True)
    start: str = eqx.field(static=True)
    model: str = eqx.field(static=True)
    cycles: int = eqx.field(static=True)
    measure_cycles: int = eqx.field(static=True)


def _state_of(model: str, q, qd):
    """Panel state of generalized coordinates `q` and rates `qd` ``(N, 6)``."""
    if model == "axial":
        return jnp.stack([q[:, 2], q[:, 3], qd[:, 2], qd[:, 3]], axis=-1)
    om = jnp.einsum("jab,jb->ja", euler_rate_matrix(q[:, 3:]), qd[:, 3:])
    return full_state(q[:, :3], q[:, 3:], qd[:, :3], om)


class _Setup(eqx.Module):
    """A nonlinear response's run configuration. The number of periods per run and the
    tolerances are traced arrays (another value runs the same program); the rest shapes the
    program and is static."""

    model: str = eqx.field(static=True)
    solver: str = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    measure: int = eqx.field(static=True)
    samples: int = eqx.field(static=True)
    sweep: str = eqx.field(static=True)
    start: str = eqx.field(static=True)
    cycles: Float[Array, ""]
    rtol: Float[Array, ""]
    atol: Float[Array, ""]


def _segment(ch, lo, y0, w, a, e, setup: _Setup):
    """One run of `setup.cycles` periods at frequency `w`, amplitude `a` from `y0`; the first
    harmonic over the last `setup.measure` periods (whole periods: the sum is exact for every
    harmonic below the sampling's Nyquist frequency)."""
    period = 2.0 * jnp.pi / w
    K = setup.samples
    n = setup.measure * K
    ts = (setup.cycles - setup.measure) * period + jnp.arange(n, dtype=w.dtype) * (period / K)
    base = BaseMotion(amplitude=a * e, frequency=w, phase=jnp.zeros_like(w),
                      ramp_time=jnp.zeros_like(w))
    loads = Loads(gravity=lo.gravity, payload_mass=lo.payload_mass,
                  payload_inertia=lo.payload_inertia, panel_loads=lo.panel_loads, base=base)
    sol: Solution = simulate(ch, y0, setup.cycles * period, model=setup.model, ts=ts,
                             solver=setup.solver, rtol=setup.rtol, atol=setup.atol,
                             max_steps=setup.max_steps, loads=loads)
    s = sol.positions[:, -1, :] @ e + a * jnp.sin(w * ts)
    ph = w * ts

    def harmonic(x, p):
        m = x.shape[0]
        return 2.0 / m * jnp.hypot(jnp.sum(x * jnp.cos(p)), jnp.sum(x * jnp.sin(p)))

    c = harmonic(s, ph)
    half = n // 2
    drift = jnp.abs(harmonic(s[:half], ph[:half]) - harmonic(s[half:], ph[half:])) / c
    peak = 0.5 * (jnp.max(s) - jnp.min(s))
    code = sum(jnp.where(sol.status == getattr(Status, name), k, 0)
               for k, name in enumerate(STATUS_NAMES))
    return c / a, peak / a, drift, jnp.asarray(code, jnp.int32), sol.y_final


@eqx.filter_jit
def _nonlinear(ch, lo, sys, q0, w, amps, e, order, setup: _Setup):
    N = ch.num_modules
    r = _influence(N, e, w.dtype)

    def start_state(wk, a):
        if setup.start == "rest":
            return _state_of(setup.model, q0, jnp.zeros_like(q0))
        X = _relative_response(sys, wk[None], r)[0].reshape(q0.shape)
        # u_b = a sin(Ωt) = Im(a e^{iΩt}): q = q0 + a Im(X e^{iΩt}), so at t = 0 ...
        return _state_of(setup.model, q0 + a * jnp.imag(X), a * wk * jnp.real(X))

    def run(y0, wk, a):
        return _segment(ch, lo, y0, wk, a, e, setup)

    if setup.sweep == "independent":
        def one(a):
            return jax.vmap(lambda wk: run(start_state(wk, a), wk, a))(w)

        return jax.vmap(one)(amps)
    # Up and down sweeps are one program: only the order of the steps differs.
    ws = w[order]

    def stepped(a):
        def step(y, wk):
            out = run(y, wk, a)
            return out[-1], out

        _, out = jax.lax.scan(step, start_state(ws[0], a), ws)
        inverse = jnp.argsort(order)
        return jax.tree_util.tree_map(lambda x: x[inverse], out)

    return jax.vmap(stepped)(amps)


def nonlinear_response(
    ch: Chain,
    coords: Float[Array, "N 6"],
    frequencies: Float[Array, " F"],
    amplitudes: float | Float[Array, " A"],
    *,
    direction: str = "axial",
    sweep: str = "independent",
    start: str = "linear",
    cycles: int = 10,
    measure_cycles: int = 2,
    samples_per_cycle: int = 32,
    loads: Loads | None = None,
    model: str = "auto",
    solver: str = "tsit5",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int = 65536,
) -> NonlinearResponse:
    """Steady-state amplitude ratio under harmonic base motion, from batched simulations.

    **Arguments:**

    - `ch`, `coords`: the chain and the stable equilibrium ``(N, 6)`` the runs start from (as
      for `transmissibility`).
    - `frequencies`: ``(F,)`` angular frequencies ``Ω > 0`` of the base motion.
    - `amplitudes`: base displacement amplitude(s) ``> 0`` (h0), scalar or ``(A,)``.
    - `direction`: ``"axial"`` (``E3``, default) or ``"off_axis"`` (``E1``).
    - `sweep`: ``"independent"`` (default: every frequency on its own), ``"up"`` or ``"down"``
      (frequencies stepped in increasing or decreasing order, each run continuing from the
      previous one's final state; results are returned in the order of `frequencies`).
    - `start`: ``"linear"`` (default: the linear steady state at the run's frequency, which
      leaves a small start-up transient; for a stepped sweep only the first run) or
      ``"rest"`` (the equilibrium, at rest relative to the base).
    - `cycles`: periods per run (default 10), the last `measure_cycles` (even, ``>= 2``,
      default 2) measured with `samples_per_cycle` samples each (default 32). `cycles`,
      `rtol` and `atol` are traced: another value runs the program already compiled.
    - `loads`: gravity and payload (a `kresling_jax.loads.Loads` without panel loads or base
      motion), or None.
    - `model`: ``"auto"`` (axial for axial excitation of a uniform chain, else full),
      ``"axial"`` or ``"full"``; `solver`, `rtol`, `atol`, `max_steps`: per run, as for
      `kresling_jax.simulate`.

    **Returns:** a `NonlinearResponse`. Failed runs are flagged in `ok`, never raised.
    """
    e = _direction(direction)
    if sweep not in SWEEPS:
        raise ValueError(f"sweep must be one of {SWEEPS}, got {sweep!r}")
    if start not in STARTS:
        raise ValueError(f"start must be one of {STARTS}, got {start!r}")
    for name, v, low in (("cycles", cycles, 1), ("measure_cycles", measure_cycles, 2),
                         ("samples_per_cycle", samples_per_cycle, 8), ("max_steps", max_steps, 1)):
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
    if measure_cycles % 2:
        raise ValueError(f"measure_cycles must be even (its two halves are compared), got "
                         f"{measure_cycles}")
    if cycles < measure_cycles:
        raise ValueError(f"cycles must be >= measure_cycles = {measure_cycles}, got {cycles}")
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {tuple(SOLVERS)}, got {solver!r}")
    for name, v in (("rtol", rtol), ("atol", atol)):
        if not isinstance(v, (int, float)) or not 0 < v < 1:
            raise ValueError(f"{name} must be a number in (0, 1), got {v!r}")
    coords = jnp.asarray(coords)
    if coords.shape != (ch.num_modules, 6):
        raise ValueError(f"coords must have shape ({ch.num_modules}, 6), got {coords.shape}")
    dtype = coords.dtype
    w = _frequencies(frequencies, dtype)
    amps = np.atleast_1d(np.asarray(amplitudes, dtype=float))
    if amps.ndim != 1 or not np.all(np.isfinite(amps)) or np.any(amps <= 0):
        raise ValueError(f"amplitudes must be finite base amplitudes > 0 (h0), got "
                         f"{np.asarray(amplitudes).tolist()!r}")
    if loads is None:
        loads = make_loads(ch.num_modules, dtype=dtype)
    elif loads.panel_loads or loads.base is not None:
        raise ValueError("loads: give gravity and payload only; the base motion is the "
                         "excitation, and panel loads would not leave a periodic steady state")
    axisymmetric = bool(ch.is_uniform) and direction == "axial" and loads.axisymmetric
    if model == "auto":
        model = "axial" if axisymmetric else "full"
    elif model == "axial" and not axisymmetric:
        raise ValueError("model='axial' needs axial excitation of a chain with uniform trusses; "
                         "use model='full' or 'auto'")
    elif model != "full" and model != "axial":
        raise ValueError(f"model must be one of ('auto', 'full', 'axial'), got {model!r}")
    sys = linear_system(ch, coords, loads)
    _check_system(sys)
    setup = _Setup(model=model, solver=solver, max_steps=max_steps, measure=measure_cycles,
                   samples=samples_per_cycle,
                   sweep="independent" if sweep == "independent" else "stepped", start=start,
                   cycles=jnp.asarray(cycles, dtype), rtol=jnp.asarray(rtol, dtype),
                   atol=jnp.asarray(atol, dtype))
    order = np.argsort(np.asarray(w)) if sweep != "down" else np.argsort(-np.asarray(w))
    ratio, peak, drift, status, finals = _nonlinear(ch, loads, sys, coords, w,
                                                    jnp.asarray(amps, dtype),
                                                    jnp.asarray(e, dtype), jnp.asarray(order),
                                                    setup)
    ok = status <= 1  # completed or settled
    return NonlinearResponse(frequencies=w, amplitudes=jnp.asarray(amps, dtype),
                             amplitude_ratio=ratio, peak_ratio=peak, drift=drift, ok=ok,
                             status=status, final_states=finals, direction=direction,
                             sweep=sweep, start=start, model=model, cycles=cycles,
                             measure_cycles=measure_cycles)


# --------------------------------------------------------------------------------------------
# One module, as `kresling response` computes it
# --------------------------------------------------------------------------------------------


def module_chain(mod: KreslingModule, *, damping_scale: float = 1.0) -> Chain:
    """One module as a chain with the ``"critical"`` damping rule at scale `damping_scale`
    (``ζ = s a0/√n``; ``s = 1`` the paper's critical value)."""
    return chain(mod, damping_scale=damping_scale)


__all__ = [
    "DIRECTIONS", "LinearSystem", "NonlinearResponse", "STATES", "STATUS_NAMES", "SWEEPS",
    "Transmissibility",
    "coords_from_state", "damping_matrix", "equilibrium_coords", "linear_system",
    "loaded_mass_matrix", "module_chain", "nonlinear_response", "stress_free_system",
    "stress_free_transmissibility", "transmissibility",
]
