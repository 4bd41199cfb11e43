"""Linear frequency response to base motion about a stable equilibrium: the linear system
(`linear_system`: K, C, M by autodiff) and the transmissibility (`transmissibility`); docs/model.md,
"Frequency response"."""


from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._types import Array, Bool, Float
from ..energy import dissipation
from ..geometry import Chain, KreslingModule
from ..loads import Loads
from ..modes import (
    AXIAL_COORDS,
    _poses,
    axisymmetric_coords,
    coordinate_energy,
    generalized_modes,
    mass_matrix,
    stiffness_matrix,
    stress_free_length_jacobian,
)
from ..rotations import euler_rate_matrix, euler_to_matrix
from ..statics import stable_states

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
