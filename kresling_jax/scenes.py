"""Scenes: one simulation set-up each (structure, defects, initial state, kicks, duration, record).

A `Scene` is declared in Python (`scene(...)`), loaded from a TOML file (`load_scene`), or taken
from the presets of the paper's dynamic studies (`PRESETS`, `get_scene`). `run_scene` builds the
initial state, picks the model the scene needs (reduced axial model for axisymmetric scenes, the
full 6-DOF model otherwise; automatic, forceable, reported) and integrates it.

Conventions (parameters; the defaults are stated and every preset uses them unless it says so):

- **Initial state** (`TWIST_RULES`, all panels at rest before the kicks):

  - ``twist_rule="min_energy"`` (default): every module at its prescribed height (a fraction
    `compression` of the stress-free height 1) at the twist that minimises its strain energy
    there.
  - ``"stress_free"``: every module at its prescribed height at its stress-free twist ``χ δ0``.
  - ``"constrained_free"``: the chain in static equilibrium with the top panel held at the total
    prescribed height ``Σ_j compression_j`` and its twist free; every inner panel (all six
    coordinates) and the top panel's tilt and sideways position are free
    (`constrained_equilibrium`). Identical modules always have the uniform state as an
    equilibrium; where the path energy is concave there (``E''(h) < 0``) it is unstable and the
    chain localises: the solver starts from the uniform state with the bottom module shortened
    by 5 % of its height and descends to a stable equilibrium.
  - ``"constrained_held"``: the same with the top panel's twist also held, at its stress-free
    value ``Σ_j χ_j δ0_j``: the chain pressed from its stress-free state by a plate that does not
    turn (for alternating chiralities with ``N`` even that is 0 and the state equals
    ``"constrained_free"``; for equal chiralities the modules are twisted against their
    min-energy twist and hold a torque).
- **Kicks** are initial velocities (space frame) and angular velocities (radians per unit time)
  of any free panel, added to the rest state. `kick_frame` says how a kick's ``omega`` is read
  (`KICK_FRAMES`): ``"space"`` (default) space-frame components, ``"body"`` components in the
  panel's body frame, ``"euler"`` the 3-2-1 Euler rates ``(α̇, β̇, γ̇)`` (``omega[0]`` about the
  first body axis, ..., so ``omega[1]`` is ``β̇``). At zero tilt ``"body"`` and ``"euler"``
  coincide; they differ from ``"space"`` by the panel's twist ``γ``.
- **Damping**: the chain's rule (default ``"critical"``, ``ζ = a0/√n`` per module).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Sequence
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._presets import DEFAULT_SCENE as DEFAULT_SCENE
from ._presets import PRESET_CONVENTIONS as PRESET_CONVENTIONS
from ._presets import PRESETS as PRESETS
from ._presets import PAPER_OUTCOMES as PAPER_OUTCOMES
from ._presets import list_scenes as list_scenes
from ._types import Array, Bool, Float, Int
from .dynamics import full_state
from .geometry import (
    DAMPING_RULES,
    INERTIA_RULES,
    TRUSS_FAMILIES,
    Chain,
    KreslingModule,
    chain,
    module,
)
from .loads import Loads
from .loads import loads as make_loads
from .rotations import euler_rate_matrix, euler_to_matrix
from . import _export
from .simulation import MODELS, SOLVERS, Solution, Status, _check_options, simulate, state_rate
from . import _design_batch
from .statics import WellCriterion, min_energy_twist, well_criterion

TWIST_RULES = ("min_energy", "stress_free", "constrained_free", "constrained_held")
KICK_FRAMES = ("space", "body", "euler")
MODEL_CHOICES = ("auto", *MODELS)
# Bounds that keep a scene's arrays in memory (a typo in a TOML file must not exhaust it).
MAX_SAVES = 1_000_000
MAX_SIDES = 1024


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
      or one per module, each in ``(0, 3]``.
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
    if not np.all(np.isfinite(comp)) or np.any(comp <= 0) or np.any(comp > 3):
        raise ValueError(f"compression must be in (0, 3] (fraction of height), got {comp}")
    if twist_rule not in TWIST_RULES:
        raise ValueError(f"twist_rule must be one of {TWIST_RULES}, got {twist_rule!r}")
    if kick_frame not in KICK_FRAMES:
        raise ValueError(f"kick_frame must be one of {KICK_FRAMES}, got {kick_frame!r}")
    if not (isinstance(t1, (int, float)) and math.isfinite(t1) and t1 > 0):
        raise ValueError(f"t1 must be a finite number > 0, got {t1!r}")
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


# --------------------------------------------------------------------------------------------
# Initial state and model selection
# --------------------------------------------------------------------------------------------


def _min_energy_twists(ch: Chain, heights: Float[Array, " N"]) -> Float[Array, " N"]:
    def one(j_params, h):
        delta0, r_k, r_c, chi = j_params
        mod = dataclasses.replace(ch.module(0), delta0=delta0, r_k=r_k, r_c=r_c)
        phi_pos, _ = min_energy_twist(dataclasses.replace(mod, chirality=1), h)
        return chi * phi_pos

    chi = ch.chirality_array.astype(ch.delta0.dtype)
    return jax.vmap(one)((ch.delta0, ch.r_k, ch.r_c, chi), heights)


class Equilibrium(eqx.Module):
    """A static equilibrium of a chain under a top-panel constraint (`constrained_equilibrium`).

    **Fields:**

    - `coords`: ``(N, 6)`` generalized coordinates ``(p1, p2, p3, γ, β, α)`` of the free panels
      (radians for the angles; `kresling_jax.modes.coordinate_energy`).
    - `energy`: potential energy (strain + contact) there.
    - `gradient`: largest ``|∂U/∂x|`` over the free coordinates (0 at an equilibrium).
    - `min_eigenvalue`: least eigenvalue of the Hessian over the free coordinates (``> 0``: a
      stable equilibrium; the rigid-body coordinates held by the constraint are excluded).
    - `stable`: ``min_eigenvalue > 0`` and the gradient small (``< 1e-8`` in float64).
    """

    coords: Float[Array, "N 6"]
    energy: Float[Array, ""]
    gradient: Float[Array, ""]
    min_eigenvalue: Float[Array, ""]
    stable: Bool[Array, ""]


def _free_mask(N: int, axisymmetric: bool) -> np.ndarray:
    """The coordinates a constrained equilibrium may move: every inner panel's, and the top
    panel's but its height (its twist is in the set too; where it is held, `_frozen` freezes
    it); with `axisymmetric` the heights and twists only."""
    mask = np.ones((N, 6), bool)
    if axisymmetric:
        mask[:, [0, 1, 4, 5]] = False
    mask[-1, 2] = False  # top height held
    return mask


def _frozen(idx: np.ndarray, N: int, hold_twist) -> Bool[Array, " F"]:
    """Which of the coordinates ``idx`` (flat indices into ``(N, 6)``) are held although in the
    free set: the top twist where `hold_twist` (a traced boolean: one program either way)."""
    return jnp.asarray(idx == 6 * (N - 1) + 3) & hold_twist


def _descend(energy, x0, num_iter: int, perturbation, frozen):
    """Damped Newton descent that follows the gradient flow ``ẋ = -∇U`` from ``x0``: backward
    Euler steps ``Δ = -(H + I/τ)⁻¹ ∇U`` with ``τ`` grown by 25 % after every step that lowers the
    energy (and quartered otherwise); ``H + I/τ`` is kept positive definite. Small ``τ`` at the
    start keeps the path close to the flow, so it ends in the basin the start lies in; large
    ``τ`` at the end makes it Newton's method.

    After `num_iter` steps, a point stuck on a saddle (a symmetric start cannot leave it) is
    stepped off by `perturbation` along the most unstable direction (its largest entry made
    positive) and descended again for `num_iter` steps; the second end point is kept if the
    first was a saddle and it lies lower. Both descents and the step between them run in one
    loop: each iteration evaluates the Hessian once (its eigenpairs give both the shift and
    the unstable direction) and the energy and gradient once, at the new point (the gradient
    is carried to the next iteration), so the compiled program holds one copy of each.
    The `frozen` coordinates (on which `energy` does not depend: held ones) have a zero gradient
    and a zero Hessian row, so they do not move, and they are never the unstable direction."""
    value_and_grad = jax.value_and_grad(energy)
    hess = jax.hessian(energy)
    eye = jnp.eye(x0.shape[0], dtype=x0.dtype)
    tau0 = jnp.asarray(0.1, x0.dtype)

    def body(i, carry):
        # (x, U(x), ∇U(x), τ) of the descent, and the first descent's end point, its energy
        # and least Hessian eigenvalue (recorded at the step off it).
        x, e, g, tau, x_first, e_first, lam_first = carry
        H = hess(x)
        # The frozen coordinates' eigenvalues raised out of the way: the least one is the free
        # coordinates' (the shift is then what the zero eigenvalues of the frozen rows would
        # give: they never undercut a negative one, and 1/τ > 0 wins over them otherwise).
        lam, vec = jnp.linalg.eigh(_raise_frozen(H, frozen))
        step_off = i == num_iter
        mu = jnp.maximum(1.0 / tau, -2.0 * lam[0])
        v = vec[:, 0] * jnp.sign(vec[jnp.argmax(jnp.abs(vec[:, 0])), 0])
        x_new = jnp.where(step_off, x + perturbation * v, x - jnp.linalg.solve(H + mu * eye, g))
        e_new, g_new = value_and_grad(x_new)
        # Accept within rounding of the energy too (near the minimum Newton steps change it by
        # less than its last digit), as long as the gradient shrinks.
        close = (e_new <= e + 1e-13 * (1.0 + jnp.abs(e))) & (
            jnp.max(jnp.abs(g_new)) < jnp.max(jnp.abs(g)))
        better = step_off | (jnp.isfinite(e_new) & ((e_new <= e) | close))
        tau = jnp.where(step_off, tau0,
                        jnp.where(better, jnp.minimum(1.25 * tau, 1e12), 0.25 * tau))
        return (jnp.where(better, x_new, x), jnp.where(better, e_new, e),
                jnp.where(better, g_new, g), tau, jnp.where(step_off, x, x_first),
                jnp.where(step_off, e, e_first), jnp.where(step_off, lam[0], lam_first))

    e0, g0 = value_and_grad(x0)
    inf = jnp.asarray(jnp.inf, x0.dtype)
    x2, e2, _, _, x1, e1, lam1 = jax.lax.fori_loop(0, 2 * num_iter + 1, body,
                                                   (x0, e0, g0, tau0, x0, e0, inf))
    return jnp.where((lam1 < 0) & (e2 < e1), x2, x1)


def _raise_frozen(H: Float[Array, "F F"], frozen: Bool[Array, " F"]) -> Float[Array, "F F"]:
    """The Hessian `H` with the diagonal of its `frozen` coordinates (whose rows and columns are
    zero) raised above every eigenvalue of the rest (a Gershgorin bound): its eigenpairs are
    those of the free coordinates, and the frozen ones' come last."""
    bound = jnp.max(jnp.sum(jnp.abs(H), axis=1)) + 1.0
    return H + jnp.diag(jnp.where(frozen, bound, 0.0))


@eqx.filter_jit
def _constrained_equilibrium(ch, compression, top_twist, hold_twist, axisymmetric,
                             perturbation, num_iter):
    from .modes import coordinate_energy

    N = ch.num_modules
    dtype = ch.R0.dtype
    compression = jnp.asarray(compression, dtype)
    phi = _min_energy_twists(ch, compression)
    target = jnp.sum(ch.signed_delta0) if top_twist is None else jnp.asarray(top_twist, dtype)
    phi = jnp.where(hold_twist, phi + (target - jnp.sum(phi)) / N, phi)
    start = (jnp.zeros((N, 6), dtype).at[:, 2].set(jnp.cumsum(compression))
             .at[:, 3].set(jnp.cumsum(phi)))
    if N > 1:
        start = start.at[:-1, 2].add(-perturbation * compression[0])

    def energy_on(mask):
        idx = np.flatnonzero(mask.ravel())
        frozen = _frozen(idx, N, hold_twist)
        held = start.ravel()[idx]

        def assemble(x):
            x = jnp.where(frozen, held, x)
            return start.ravel().at[idx].set(x).reshape(N, 6)

        return (lambda x: coordinate_energy(ch, assemble(x))), assemble, idx, frozen

    energy, assemble, idx, frozen = energy_on(_free_mask(N, axisymmetric))
    coords = assemble(_descend(energy, start.ravel()[idx], num_iter, perturbation, frozen))
    # Equilibrium and stability are judged in all six coordinates of every free panel.
    full_energy, _, full_idx, frozen = energy_on(_free_mask(N, False))
    xf = coords.ravel()[full_idx]
    g = jnp.max(jnp.abs(jax.grad(full_energy)(xf)))
    lam = jnp.min(jnp.linalg.eigvalsh(_raise_frozen(jax.hessian(full_energy)(xf), frozen)))
    gtol = 1e-8 if dtype == jnp.float64 else 1e-3
    return Equilibrium(coords=coords, energy=full_energy(xf), gradient=g, min_eigenvalue=lam,
                       stable=(lam > 0) & (g < gtol))


def constrained_equilibrium(
    ch: Chain,
    compression: Float[Array, " N"],
    *,
    hold_twist: bool = False,
    top_twist: Float[Array, ""] | None = None,
    perturbation: float = 0.05,
    axisymmetric: bool | None = None,
    num_iter: int = 400,
) -> Equilibrium:
    """Static equilibrium of a chain whose top panel is held at height ``Σ_j compression_j``.

    Every inner panel's six coordinates and the top panel's sideways position and tilt are free;
    the top panel's twist is free too unless `hold_twist`. The start is the uniform state (every
    module at its prescribed height; relative twists at each module's minimum-energy twist,
    shifted equally so that they add up to the held top twist), with the inner panels lowered
    by ``perturbation · compression_0`` (the bottom module shortened, the top one lengthened:
    where the uniform state is unstable the chain localises and this picks the bottom module to
    go first). A damped Newton descent that follows the gradient flow (`_descend`) takes it to
    the equilibrium in whose basin the start lies (where it ends on a saddle it steps off along
    the most unstable direction and descends again); `Equilibrium` reports the gradient and the
    least Hessian eigenvalue over all free coordinates (with `axisymmetric`, an off-axis
    instability shows there although the descent cannot follow it).

    **Arguments:**

    - `ch`: the `Chain`; `compression`: ``(N,)`` module heights of the uniform start (fractions
      of the stress-free height).
    - `hold_twist`: hold the top panel's twist (default False).
    - `top_twist`: the held top twist in radians (default: the stress-free ``Σ χ_j δ0_j``).
    - `perturbation`: symmetry-breaking shortening of the bottom module at the start, as a
      fraction of its height (default 0.05).
    - `axisymmetric`: descend in heights and twists only (off-axis coordinates stay zero, as
      they do by symmetry for uniform trusses). Default: `Chain.is_uniform`.
    - `num_iter`: descent iterations (default 400; >= 1), and as many again after a step
      off a saddle.

    **Returns:** an `Equilibrium`.
    """
    if isinstance(num_iter, bool) or not isinstance(num_iter, int) or num_iter < 1:
        raise ValueError(f"num_iter must be a positive integer, got {num_iter!r}")
    if axisymmetric is None:
        axisymmetric = ch.is_uniform
    # The hold is traced (free and held top twist share one program); the free set's size
    # (`axisymmetric`) and the iteration count are static. The compression is passed in the
    # chain's dtype and never weakly typed, so that a Python-scalar fill (`jnp.full`) and a
    # NumPy array share the program too.
    compression = jnp.asarray(compression, ch.R0.dtype)
    return _constrained_equilibrium(ch, compression, top_twist, jnp.asarray(bool(hold_twist)),
                                    bool(axisymmetric), float(perturbation), int(num_iter))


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


# Outcome of a module, as an index into OUTCOMES (docs/model.md, "Outcome and basin criterion").
OUTCOMES = ("deployed", "other", "inverted", "undecided")
DEPLOYED, OTHER, INVERTED, UNDECIDED = range(4)


def _chain_criterion(ch: Chain):
    """Per-module criterion inputs of a chain: `WellCriterion` with ``(N,)`` fields, and the
    smallest stiffness factor ``f_j`` of each module's trusses (a damaged module's strain energy
    is at least ``f_j`` times the intact module's at the same configuration).

    A concrete chain's distinct designs go through the statics program that the basin maps
    use (`kresling_jax._design_batch`: one program per side count and dtype, whatever the
    chain, kept between processes), so that a scene's own program holds its simulation only
    (`run_scene`); a traced chain (under `jax.jit`, `jax.vmap` or `jax.grad`, and always inside
    `outcome_of` and `loaded_outcome`, which are jitted) takes the traced form, with the same
    statics."""
    if _export.is_traced(eqx.filter(ch, eqx.is_array)):
        return _chain_criterion_traced(ch)
    rows = _design_batch.design_rows(
        ch.num_modules, np.dtype(ch.R0.dtype), R0=float(ch.R0), delta0=np.asarray(ch.delta0),
        r_k=np.asarray(ch.r_k), r_c=np.asarray(ch.r_c))
    designs, inv = np.unique(rows, axis=0, return_inverse=True)
    wc = _design_batch.well_criterion_of(_design_batch.statics_of(designs, ch.n),
                                         inv.reshape(-1))
    factor = np.minimum(np.min(np.asarray(ch.k_vertical), axis=-1),
                        np.min(np.asarray(ch.k_diagonal), axis=-1))
    return wc, jnp.asarray(factor)


def _criterion_like(ch: Chain):
    """Zeros with the structure, shapes and dtypes of ``_chain_criterion(ch)``: its stand-in
    while the scene's program is traced before the criterion is computed (`run_scene`)."""
    N, dtype = ch.num_modules, ch.R0.dtype
    zeros, false = np.zeros(N, dtype), np.zeros(N, bool)  # NumPy: nothing to compile
    wc = WellCriterion(saddle_height=zeros, barrier=zeros, other_energy=zeros,
                       extended_above=false, ok=false)
    return wc, np.zeros(N, ch.k_vertical.dtype)


@eqx.filter_jit
def _chain_criterion_traced(ch: Chain):
    def one(delta0, r_k, r_c):
        return well_criterion(KreslingModule(n=ch.n, R0=ch.R0, delta0=delta0, r_k=r_k, r_c=r_c))

    wc = jax.vmap(one)(ch.delta0, ch.r_k, ch.r_c)
    factor = jnp.minimum(jnp.min(ch.k_vertical, axis=-1), jnp.min(ch.k_diagonal, axis=-1))
    return wc, factor


@eqx.filter_jit
def outcome_of(ch: Chain, sol: Solution) -> tuple[Int[Array, " N"], Float[Array, ""]]:
    """Classify every module of a simulated chain with the energy criterion of the basin maps,
    evaluated at every saved time of `sol` (docs/model.md, "Outcome and basin criterion").

    Each module's well is told apart by its saddle height ``h_s`` (`well_criterion`; the flat
    state for a monostable design). With ``O`` the set of modules in their other well, module
    ``k`` can only cross its saddle if the total energy is at least
    ``f_k E_s,k + Σ_{j ∈ O, j ≠ k} f_j E_o,j`` (every module of ``O`` holds at least its other
    state's energy ``E_o``, scaled by its smallest truss stiffness factor ``f``). The total
    energy of the damped chain never rises, so at the first saved time where it is below the
    least of these thresholds no module can change well again: the outcome is final. A module
    in its extended well is ``"deployed"``, or ``"inverted"`` on the mirror side (``p3 < 0``);
    in the other well, ``"other"``. Before that time, or if the statics behind the criterion
    failed, every module is ``"undecided"``: never a guess. The bound holds for axisymmetric
    states; off-axis states (full model) are judged by the same axisymmetric barrier. A run
    under external loads (``sol.work`` present) is classified by `loaded_outcome` instead.

    **Arguments:** `ch`, the simulated `Chain`; `sol`, its `Solution` (saved trajectory; the
    denser `ts`, the earlier a decision is seen). Composes with `jax.vmap` over both.

    **Returns:** ``(codes, decided_at)``: ``(N,)`` int32 indices into `OUTCOMES` (bottom module
    first), and the time at which the outcome became final (NaN when undecided).
    """
    return _classify(ch, sol, _chain_criterion(ch))


def _classify(ch: Chain, sol: Solution, criterion):
    """`outcome_of` with the chain's `_chain_criterion` given."""
    wc, factor = criterion
    if sol.work is not None:
        # A loaded run (whether the solution carries the work of loads is part of its pytree
        # structure, so this branch is static): the energy criterion does not hold there.
        return settled_outcome(ch, sol, wc)
    heights = sol.module_heights  # (T, N)
    a = jnp.abs(heights)
    on_ext = jnp.where(wc.extended_above, a > wc.saddle_height, a < wc.saddle_height)
    e_o = factor * jnp.maximum(wc.other_energy, 0.0)
    held = jnp.where(on_ext, 0.0, e_o)
    threshold = jnp.min(factor * wc.barrier + jnp.sum(held, -1, keepdims=True) - held, axis=-1)
    decided = (sol.energy < threshold) & jnp.all(wc.ok) & jnp.isfinite(sol.energy)
    first = jnp.argmax(decided)
    any_decided = jnp.any(decided)
    codes = jnp.where(on_ext[first], jnp.where(heights[first] > 0, DEPLOYED, INVERTED), OTHER)
    codes = jnp.where(any_decided, codes, UNDECIDED).astype(jnp.int32)
    t = jnp.minimum(sol.ts[first], sol.t_final)
    return codes, jnp.where(any_decided, t, jnp.nan)


@eqx.filter_jit
def loaded_outcome(ch: Chain, sol: Solution) -> tuple[Int[Array, " N"], Float[Array, ""]]:
    """Classify every module of a **loaded** run (`Solution.work` not None; docs/model.md,
    "External loads"), where the energy criterion of `outcome_of` does not hold: gravity and a
    payload move the wells and the barrier, and time-dependent loads do work, so the energy
    may rise again. A loaded run is classified by its final state, and only once it has
    settled (``Status.settled``: at rest in an equilibrium under the loads); otherwise every
    module is ``"undecided"``, always for a harmonic load or base motion, which never come to
    rest.

    A settled module is in its extended well when its final height lies on the extended side
    of its unloaded saddle height ``h_s`` (`well_criterion`), exactly as `outcome_of` tells
    the wells apart. That is exact for constant axial loads: an equilibrium under an axial
    force ``F`` on the minimum-energy path solves ``E'(h) = -F`` with ``E'' > 0``, and ``E'``
    changes sign only at the stationary points of ``E``, so each stable loaded equilibrium lies
    on its own well's side of ``h_s``. A module pressed down onto its panel contact (contact
    on and final height ``<= t0``) is ``"other"`` whatever its design: a load it cannot carry
    has crushed it (a monostable design, ``h_s = 0``, has no other well of its own).

    **Returns:** ``(codes, decided_at)`` as `outcome_of` (``decided_at`` the settling time, NaN
    while undecided). Composes with `jax.vmap`.
    """
    return settled_outcome(ch, sol, _chain_criterion(ch)[0])


def settled_outcome(ch: Chain, sol: Solution, wc) -> tuple[Int[Array, " N"], Float[Array, ""]]:
    """The classification of `loaded_outcome` with the modules' `WellCriterion` `wc` (``(N,)``
    fields) given."""
    h = sol.final_module_heights
    a = jnp.abs(h)
    on_ext = jnp.where(wc.extended_above, a > wc.saddle_height, a < wc.saddle_height)
    crushed = (ch.contact_stiffness > 0) & (a <= ch.thickness)
    codes = jnp.where(on_ext & ~crushed, jnp.where(h > 0, DEPLOYED, INVERTED), OTHER)
    decided = (sol.status == Status.settled) & jnp.all(wc.ok) & jnp.all(jnp.isfinite(h))
    codes = jnp.where(decided, codes, UNDECIDED).astype(jnp.int32)
    return codes, jnp.where(decided, sol.t_final, jnp.nan)


class SceneRun(eqx.Module):
    """A scene's simulation: the `Solution` plus what the scene asked for.

    **Fields:** `scene`, `solution`, `model` and `model_reason` (static strings), `solver`,
    `rtol`, `atol` (static), `outcome_codes` ``(N,)`` (indices into `OUTCOMES`, from
    `outcome_of`), `decided_at` (time the outcome became final; NaN while undecided),
    `deployed` ``(N,)`` (true exactly where the outcome is ``"deployed"``), `final_max_rate`
    (``max |dy/dt|`` at the end of the run, velocities and accelerations, under the scene's
    loads if any: what the steady-state stop compares with ``settle_tol``; near 0 once the
    chain has come to rest).
    """

    scene: Scene
    solution: Solution
    model: str = eqx.field(static=True)
    model_reason: str = eqx.field(static=True)
    solver: str = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    outcome_codes: Int[Array, " N"]
    decided_at: Float[Array, ""]
    deployed: Bool[Array, " N"]
    final_max_rate: Float[Array, ""]

    @property
    def outcome(self) -> tuple[str, ...]:
        """Outcome of each module (bottom first): one of `OUTCOMES`."""
        return tuple(OUTCOMES[int(c)] for c in np.asarray(self.outcome_codes))

    @property
    def decided(self) -> bool:
        """Whether the outcome is final (every module decided)."""
        return bool(np.isfinite(np.asarray(self.decided_at)))

    def __repr__(self) -> str:
        sol = self.solution
        when = (f"decided at t = {float(self.decided_at):.4g}" if self.decided
                else f"undecided at t = {float(sol.t_final):.4g}")
        heights = ", ".join(f"{h:.4f}" for h in np.asarray(sol.final_module_heights))
        return (f"SceneRun({self.scene.name}: model {self.model}, solver {self.solver}, "
                f"status {sol.status_name}; outcome {list(self.outcome)} ({when}); "
                f"final heights [{heights}] (stress-free height 1))")


class _RunOptions(eqx.Module):
    """Solver options of `run_scene`'s program: static choices, traced tolerances and
    steady-state threshold (one compiled program serves every value; whether the scene stops
    at a steady state at all is its static `Scene.settle_tol` being None or not)."""

    model: str = eqx.field(static=True)
    solver: str = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    axisymmetric: bool = eqx.field(static=True)
    rtol: Float[Array, ""]
    atol: Float[Array, ""]
    settle_tol: Float[Array, ""] | None = None


@eqx.filter_jit
def _run_program(args: tuple) -> tuple[Solution, Int[Array, " N"], Float[Array, ""],
                                       Float[Array, ""]]:
    # args: the scene, its `_RunOptions` and its chain's `_chain_criterion`. Returns the
    # solution, the outcome codes, the decision time and `SceneRun.final_max_rate`.
    sc, opt, criterion = args
    y0 = _with_kicks(initial_pose(sc, opt.axisymmetric), sc.velocities, sc.omegas,
                     sc.kick_frame, opt.model)
    sol = simulate(sc.chain, y0, sc.t1, model=opt.model, ts=sc.ts, solver=opt.solver,
                   rtol=opt.rtol, atol=opt.atol, max_steps=opt.max_steps,
                   settle_tol=None if sc.settle_tol is None else opt.settle_tol, loads=sc.loads)
    codes, decided_at = _classify(sc.chain, sol, criterion)
    rate = state_rate(opt.model, sc.chain, sol.y_final, sol.t_final, sc.loads)
    return sol, codes, decided_at, jnp.max(jnp.abs(rate))


def run_scene(
    sc: Scene,
    *,
    model: str = "auto",
    solver: str = "tsit5",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    precision: str | None = None,
    max_steps: int = 65536,
    t1: float | None = None,
    until_decided: bool = False,
    t_max: float = 1e4,
) -> SceneRun:
    """Simulate a scene and classify its outcome.

    **Arguments:**

    - `sc`: the `Scene`.
    - `model`: ``"auto"`` (default), ``"axial"`` or ``"full"``; see `choose_model`.
    - `solver`, `rtol`, `atol`, `max_steps`: passed to `kresling_jax.simulate`.
    - `precision`: ``"f64"``, ``"f32"`` or None (default: the scene's dtype). ``"f64"`` needs
      ``jax_enable_x64``.
    - `t1`: override the scene's duration.
    - `until_decided`: if the outcome is still undecided at ``t1``, run again with the duration
      doubled (same saved-time count, so nothing recompiles) until it is decided, the run stops
      early (settled or failed) or the duration would pass `t_max` (default ``1e4``).

    **Returns:** a `SceneRun`; its outcome comes from `outcome_of`.
    """
    if precision not in (None, "f64", "f32"):
        raise ValueError(f"precision must be 'f64' or 'f32', got {precision!r}")
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {tuple(SOLVERS)}, got {solver!r}")
    if precision == "f64" and not jax.config.jax_enable_x64:
        raise ValueError("precision='f64' needs jax.config.update('jax_enable_x64', True)")
    for name, value in (("t1", t1), ("t_max", t_max)):
        if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value)
                                      and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    if t1 is not None:
        sc = eqx.tree_at(lambda s: s.t1, sc, jnp.asarray(t1, sc.t1.dtype))
    if precision is not None:
        dtype = jnp.float64 if precision == "f64" else jnp.float32
        sc = jax.tree_util.tree_map(
            lambda x: x.astype(dtype) if eqx.is_inexact_array(x) else x, sc)
    _check_options(model if model in MODELS else "full", solver, rtol, atol, max_steps,
                   sc.settle_tol)
    chosen, reason = choose_model(sc, model)
    dtype = sc.compression.dtype
    options = _RunOptions(model=chosen, solver=solver, max_steps=int(max_steps),
                          axisymmetric=bool(sc.chain.is_uniform),
                          rtol=jnp.asarray(rtol, dtype), atol=jnp.asarray(atol, dtype),
                          settle_tol=None if sc.settle_tol is None else jnp.asarray(
                              sc.settle_tol, dtype))
    # The outcome criterion's statics depend on the designs only: they run apart, in the
    # statics program that every chain and basin map of the same side count and dtype shares.
    # The scene's own program is then about half the size: for fig10a on 2 cores, tracing and
    # lowering 1.5 s instead of 3.5 s, compiling 2.8 s instead of 4.7 s.
    #
    # One program (initial state, solve, classification), traced once per scene structure and
    # kept serialized between processes when the compilation cache is on (`_export`). The name
    # and description do not enter the computation, and the steady-state threshold travels in
    # `options`: scenes that differ only in them (and in array values) share the program. It
    # is traced first and compiled in the background while the criterion's statics are traced
    # and compiled here (`_export.compile_ahead`; on 2 cores a first `kresling run` of fig10a
    # took 8.2-9.3 s in all instead of 10.7-12.8 s).
    def anonymous(sc):
        return dataclasses.replace(sc, name="", description="",
                                   settle_tol=None if sc.settle_tol is None else 1.0)

    program = _export.compile_ahead("run_scene", _run_program,
                                    (anonymous(sc), options, _criterion_like(sc.chain)))
    criterion = _chain_criterion(sc.chain)
    while True:
        sol, codes, decided_at, rate = program((anonymous(sc), options, criterion))
        longer = 2.0 * float(sc.t1)
        # A periodically driven scene never settles, so its outcome never becomes final.
        periodic = sc.loads is not None and sc.loads.periodic
        if (not until_decided or periodic or bool(jnp.isfinite(decided_at)) or longer > t_max
                or sol.status_name != "completed"):
            break
        sc = eqx.tree_at(lambda s: s.t1, sc, jnp.asarray(longer, sc.t1.dtype))
    return SceneRun(scene=sc, solution=sol, model=chosen, model_reason=reason, solver=solver,
                    rtol=rtol, atol=atol, outcome_codes=codes, decided_at=decided_at,
                    deployed=jnp.asarray(np.asarray(codes) == DEPLOYED), final_max_rate=rate)


# --------------------------------------------------------------------------------------------
# TOML scenes
# --------------------------------------------------------------------------------------------

_TOML_KEYS = {
    "name": str, "description": str, "modules": int, "n": int, "R0": float,
    "delta0_deg": (float, list), "r_k": (float, list), "r_c": (float, list),
    "chirality": (int, list), "damping_scale": (float, list), "damping_rule": str,
    "mass": float, "contact_stiffness": float, "thickness": float,
    "compression": (float, list), "twist_rule": str, "t1": float, "num_saves": int,
    "settle_tol": float, "kicks": list, "defects": list, "inertia": str, "kick_frame": str,
    "gravity": float, "payload_mass": float, "payload_inertia": (float, list),
    "panel_loads": list, "base_motion": dict,
}
_DEFECT_KEYS = {"module", "family", "trusses", "stiffness", "damping"}


def _per_module(name, value, N):
    if isinstance(value, list):
        if len(value) != N:
            raise ValueError(f"scene key {name!r} must have {N} entries (one per module), "
                             f"got {len(value)}")
        return value
    return [value] * N


def _check_type(key, value, types):
    types = types if isinstance(types, tuple) else (types,)
    ok = any(
        (t is float and isinstance(value, (int, float)) and not isinstance(value, bool))
        or (t is int and isinstance(value, int) and not isinstance(value, bool))
        or (t in (str, list, dict) and isinstance(value, t))
        for t in types
    )
    if not ok:
        allowed = " or ".join("number" if t is float else t.__name__ for t in types)
        raise ValueError(f"scene key {key!r} must be {allowed}, got {value!r}")


def scene_from_dict(data: dict, *, default_name: str = "custom") -> Scene:
    """Build a scene from the dictionary form of a TOML scene (see `load_scene`)."""
    if not isinstance(data, dict):
        raise ValueError("a scene must be a table of keys")
    unknown = set(data) - set(_TOML_KEYS)
    if unknown:
        raise ValueError(f"unknown scene keys {sorted(unknown)}; allowed: {sorted(_TOML_KEYS)}")
    for key, value in data.items():
        _check_type(key, value, _TOML_KEYS[key])
    name = data.get("name", default_name)
    # `kresling run` makes a directory of the name: one plain path component only.
    if not name or name in (".", "..") or any(c in name for c in "/\\\0"):
        raise ValueError(f"scene key 'name' must be a non-empty name without '/', '\\' or "
                         f"NUL (it names the output directory), got {name!r}")
    N = data.get("modules", 1)
    if N < 1 or N > 4096:
        raise ValueError(f"scene key 'modules' must be in [1, 4096], got {N}")
    n = data.get("n", 8)
    if not 3 <= n <= MAX_SIDES:
        raise ValueError(f"scene key 'n' must be an integer in [3, {MAX_SIDES}], got {n}")
    deltas = _per_module("delta0_deg", data.get("delta0_deg", 55.0), N)
    rks = _per_module("r_k", data.get("r_k", 1.0), N)
    rcs = _per_module("r_c", data.get("r_c", 1.0), N)
    chis = _per_module("chirality", data.get("chirality", 1), N)
    for key, vals in (("delta0_deg", deltas), ("r_k", rks), ("r_c", rcs)):
        for v in vals:
            _check_type(key, v, float)
    mods = [
        module(n=n, R0=float(data.get("R0", 0.917)), delta0=math.radians(d),
               r_k=float(rk), r_c=float(rc), chirality=chi)
        for d, rk, rc, chi in zip(deltas, rks, rcs, chis)
    ]
    rule = data.get("damping_rule", "critical")
    if rule not in DAMPING_RULES:
        raise ValueError(f"scene key 'damping_rule' must be one of {DAMPING_RULES}, got {rule!r}")
    damping = data.get("damping_scale", 1.0)
    inertia = data.get("inertia", "disk")
    if inertia not in INERTIA_RULES:
        raise ValueError(f"scene key 'inertia' must be one of {INERTIA_RULES}, got {inertia!r}")
    ch = chain(mods, damping_scale=damping, damping_rule=rule, mass=data.get("mass"),
               contact_stiffness=float(data.get("contact_stiffness", 0.0)),
               thickness=float(data.get("thickness", 0.02)), inertia=inertia)
    for k, d in enumerate(data.get("defects", [])):
        if not isinstance(d, dict):
            raise ValueError(f"defects[{k}] must be a table")
        unknown = set(d) - _DEFECT_KEYS
        if unknown:
            raise ValueError(f"defects[{k}] has unknown keys {sorted(unknown)}; "
                             f"allowed: {sorted(_DEFECT_KEYS)}")
        fam = d.get("family", "vertical")
        if fam not in TRUSS_FAMILIES:
            raise ValueError(f"defects[{k}].family must be one of {TRUSS_FAMILIES}, got {fam!r}")
        mod_idx = d.get("module", 1)
        if isinstance(mod_idx, bool) or not isinstance(mod_idx, int) or not 1 <= mod_idx <= N:
            raise ValueError(f"defects[{k}].module must be an integer in [1, {N}] (1 = bottom), "
                             f"got {mod_idx!r}")
        ch = ch.with_defect(mod_idx - 1, fam, d.get("trusses", [0]), d.get("stiffness", 1.0),
                            d.get("damping", 1.0))
    kicks = data.get("kicks", [])
    for k, kick in enumerate(kicks):
        if not isinstance(kick, dict):
            raise ValueError(f"kicks[{k}] must be a table")
    panel_loads = data.get("panel_loads", [])
    for k, load in enumerate(panel_loads):
        if not isinstance(load, dict):
            raise ValueError(f"panel_loads[{k}] must be a table")
    return scene(
        ch, data.get("compression", 0.225), name=name,
        description=data.get("description", ""), twist_rule=data.get("twist_rule", "min_energy"),
        kicks=kicks, t1=float(data.get("t1", 150.0)), num_saves=data.get("num_saves", 601),
        settle_tol=data.get("settle_tol"), kick_frame=data.get("kick_frame", "space"),
        gravity=data.get("gravity", 0.0), payload_mass=data.get("payload_mass", 0.0),
        payload_inertia=data.get("payload_inertia"), panel_loads=panel_loads,
        base_motion=data.get("base_motion"),
    )


def load_scene(path: str | Path) -> Scene:
    """Load a scene from a TOML file.

    Keys (all optional; angles in **degrees**, angular velocities in rad per unit time):
    ``name``, ``description``, ``modules`` (N, default 1), ``n`` (8), ``R0`` (0.917),
    ``delta0_deg`` (55), ``r_k`` (1), ``r_c`` (1), ``chirality`` (1) — each of these four a number
    or a list of N —, ``damping_scale`` (1), ``damping_rule`` ("critical"), ``mass`` (1),
    ``contact_stiffness`` (0), ``thickness`` (0.02), ``inertia`` ("disk" or "ring"),
    ``compression`` (0.225, number or list), ``twist_rule`` ("min_energy", "stress_free",
    "constrained_free", "constrained_held"), ``t1`` (150), ``num_saves`` (601), ``settle_tol``,
    ``kick_frame`` ("space", "body" or "euler": how every kick's ``omega`` is read), and arrays
    of tables ``[[kicks]]`` (``panel``, ``velocity``, ``omega``) and ``[[defects]]`` (``module``
    1-based, ``family``, ``trusses`` 0-based, ``stiffness``, ``damping`` factors).
    Loads (docs/model.md, "External loads"; all absent: none): ``gravity`` (``g >= 0`` along
    ``-E3``), ``payload_mass`` (``m_p`` on the top panel), ``payload_inertia`` (a number or 3,
    body frame), arrays of tables ``[[panel_loads]]`` (``panel`` 1..N, ``force``, ``torque``
    (3 numbers each, space frame), ``profile`` "constant", "ramp" or "harmonic",
    ``frequency``, ``phase`` (radians), ``ramp_time``) and a table ``[base_motion]``
    (``amplitude``: a number along ``E3`` or 3 numbers, ``frequency``, ``phase``).
    Unknown keys are errors.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"scene file not found: {path}")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"scene file {path} is not valid TOML: {err}") from None
    return scene_from_dict(data, default_name=path.stem)


def get_scene(name: str) -> Scene:
    """A preset by name, or a TOML scene by path (anything ending in ``.toml``)."""
    if name.endswith(".toml") or Path(name).is_file():
        return load_scene(name)
    if name not in PRESETS:
        raise ValueError(f"unknown scene {name!r}; presets: {sorted(PRESETS)} "
                         "(or give a path to a .toml file)")
    return scene_from_dict(dict(PRESETS[name], name=name))
