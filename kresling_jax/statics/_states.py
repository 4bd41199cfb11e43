"""The stable states of one design: stationary points of the path energy, barriers, region
I-IV and compaction ratio (`stable_states`), and the energy criterion's inputs
(`well_criterion`)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._format import (
    ANGLE,
    DIMENSIONLESS,
    ENERGY,
    LENGTH,
    MAX_LIST,
    STIFFNESS,
    UNITS_LEGEND,
    batch_shape,
    concrete,
    counts,
    pretty_repr,
)
from .._types import Array, Bool, Float, Int
from ..energy import axial_lengths, module_energy
from ..geometry import KreslingModule
from ._path import DEFAULT_TWIST_GRID, min_energy_twist

DEFAULT_HEIGHT_GRID = 96
NUM_NEAR_ONE = 16
MAX_STATIONARY = 4
REGION_NAMES = ("I", "II", "III", "IV")
DESIGN_PARAMS = ("delta0", "R0")


def energy_landscape(
    mod: KreslingModule, heights: Float[Array, " H"], twists: Float[Array, " T"]
) -> Float[Array, "H T"]:
    """Strain energy of a module on the grid ``heights × twists`` (relative twists ``φ``,
    radians; docs/model.md, "The paper's scenes", scene 1).
    ``result[i, j] = E(heights[i], twists[j])``."""
    heights, twists = jnp.asarray(heights), jnp.asarray(twists)
    if heights.ndim != 1 or twists.ndim != 1:
        raise ValueError(
            f"heights and twists must be 1-D, got shapes {heights.shape} and {twists.shape}"
        )
    return module_energy(mod, heights[:, None], twists[None, :])


def second_stress_free_state(mod: KreslingModule) -> tuple[Float[Array, ""], Float[Array, ""]]:
    """Closed form of the second stress-free state (docs/model.md): relative twist
    ``φ2 = χ (π - 2π/n - δ0)`` (radians) and ``h2² = 1 + 2R0²(cos φ2 - cos δ0)``.

    **Returns:** ``(phi2, h2_squared)``; the state exists where ``h2_squared > 0``.
    """
    phi2 = jnp.pi - 2.0 * jnp.pi / mod.n - mod.delta0
    h2sq = 1.0 + 2.0 * mod.R0**2 * (jnp.cos(phi2) - jnp.cos(mod.delta0))
    return mod.chirality * phi2, h2sq


def _stiffness_at(mod: KreslingModule, height, phi):
    La, Lb = axial_lengths(mod.n, mod.R0, mod.chirality, height, phi)
    La = jnp.where(La > 0, La, 1.0)
    Lb = jnp.where(Lb > 0, Lb, 1.0)
    return mod.n * ((1.0 - mod.a0 / La) + mod.r_k * (1.0 - mod.b0 / Lb))


def path_stiffness(mod: KreslingModule, height, **kwargs):
    """``q(h) = (dE/dp3) / p3`` along the minimum-energy path (envelope theorem:
    ``dE/dp3 = ∂U/∂h`` at ``φ*(h)``), ``q = n[(1 - a0/L_a) + r_k (1 - b0/L_b)]``.

    ``q(0) = d²E/dp3²`` at the flat state, and ``q(1) = 0`` at the stress-free state. Scalar
    `height`; keyword arguments go to `min_energy_twist`.

    **Returns:** ``(q, phi, ok)`` with ``phi = φ*(h)`` (radians).
    """
    phi, ok = min_energy_twist(mod, height, **kwargs)
    return _stiffness_at(mod, height, phi), phi, ok


class StableStates(eqx.Module):
    """Stable states of one module along its minimum-energy path (batched: leading axes).

    Heights are ``p3`` (stress-free height 1), twists ``φ`` are relative, radians. Every field
    has a fixed shape whatever the design, so this `vmap`s over designs; quantities that do not
    exist for a design are set to a finite placeholder and flagged by `has_other`.

    **Fields** (scalars per design):

    - `extended_height`, `extended_phi`, `extended_energy`: the stress-free state (located by
      Newton on ``dE/dp3 / p3``; 1, ``χ δ0`` and 0 up to round-off).
    - `other_height`, `other_phi`, `other_energy`: the second stable state (lowest-energy local
      minimum of ``E(p3)`` other than the extended one, the flat state ``p3 = 0`` included).
      Placeholder: the extended state.
    - `has_other`: whether a second stable state exists (bool).
    - `region`: 1..4 for docs/model.md's regions I..IV (int). I: monostable; II: the other state has
      positive energy (the flat state); III: zero-energy other state below 1; IV: above 1.
    - `saddle_height`, `saddle_phi`, `saddle_energy`: highest maximum of ``E(p3)`` between the
      two stable states (placeholder: the extended state).
    - `barrier_deploy`: ``E_saddle - E_other`` (0 when there is no other state).
    - `barrier_collapse`: ``E_saddle - E_extended`` (0 when there is no other state).
    - `compaction_ratio`: ``η = h_c / h_d``, the lower over the higher stable height
      (``other_height`` in II/III, ``1/other_height`` in IV; **0 where not bistable**, so use
      `has_other` to tell region I from the flat state of region II).
    - `flat_stiffness`: ``d²E/dp3²`` at ``p3 = 0`` (the flat state is a minimum iff ``> 0``).
    - `flat_energy`: ``E(0)``, the strain energy of the flat state at its minimising twist
      (`well_criterion`'s barrier of a monostable design).
    - `num_stationary`: number of stationary points of ``E`` in ``0 < p3 < p_max`` other than
      the extended state (found on the grid).
    - `ok`: every minimisation converged and the bookkeeping is consistent.
    """

    extended_height: Float[Array, "..."]
    extended_phi: Float[Array, "..."]
    extended_energy: Float[Array, "..."]
    other_height: Float[Array, "..."]
    other_phi: Float[Array, "..."]
    other_energy: Float[Array, "..."]
    has_other: Bool[Array, "..."]
    region: Int[Array, "..."]
    saddle_height: Float[Array, "..."]
    saddle_phi: Float[Array, "..."]
    saddle_energy: Float[Array, "..."]
    barrier_deploy: Float[Array, "..."]
    barrier_collapse: Float[Array, "..."]
    compaction_ratio: Float[Array, "..."]
    flat_stiffness: Float[Array, "..."]
    flat_energy: Float[Array, "..."]
    num_stationary: Int[Array, "..."]
    ok: Bool[Array, "..."]

    def __repr__(self) -> str:
        return _repr_stable_states(self)


def _bracketed(h, args):
    # Stationary points of E other than p3 = 0 and p3 = 1 are the roots of q(h)/(h - 1);
    # dividing out the known root keeps a nearby second state resolvable (δ0 near 67.5°).
    # The slot with deflate = False locates the stress-free state itself (a root of q).
    mod, sign, deflate, kwargs = args
    q, _, _ = path_stiffness(mod, h, **kwargs)
    return sign * q / jnp.where(deflate, h - 1.0, 1.0)


@jax.custom_jvp
def _stationary_points(mod: KreslingModule, heights, twists):
    """Stationary points ``(h, φ)`` ``(P,)`` of a module's strain energy ``U(h, φ)``, located
    with the design held constant (`jax.lax.stop_gradient`), returned as they are and
    differentiable in the design of `mod` by the implicit function theorem: ``d(h, φ) =
    -H⁻¹ d(∇U)``, with ``H`` the Hessian of ``U`` in ``(h, φ)`` at the point and ``d(∇U)`` the
    change of its gradient with the design there (to every order: the rule differentiates
    again). The last point is the flat state, whose height stays 0 (``U`` is even in ``h``);
    only its twist moves.

    One 2 × 2 solve per point replaces differentiating the searches that found them (height
    bisections, each nesting a twist minimisation): the same derivatives from a program a
    fraction of the size. Where ``H`` is singular (two stationary points merging) the point
    carries no derivative."""
    return heights, twists


@_stationary_points.defjvp
def _stationary_points_jvp(primals, tangents):
    mod, heights, twists = primals
    heights, twists = _stationary_points(mod, heights, twists)

    def grad_u(m, h, p):
        return jax.grad(module_energy, argnums=(1, 2))(m, h, p)

    def at_points(m):
        return jax.vmap(grad_u, in_axes=(None, 0, 0))(m, heights, twists)

    _, (dg_h, dg_p) = jax.jvp(at_points, (mod,), (tangents[0],))
    (u_hh, u_hp), (u_ph, u_pp) = jax.vmap(
        jax.jacfwd(lambda h, p: grad_u(mod, h, p), argnums=(0, 1)))(heights, twists)
    flat = jnp.arange(heights.shape[0]) == heights.shape[0] - 1
    det = jnp.where(flat, u_pp, u_hh * u_pp - u_hp * u_ph)
    safe = jnp.isfinite(det) & (det != 0)
    det = jnp.where(safe, det, 1.0)
    dh = jnp.where(flat, 0.0, -(u_pp * dg_h - u_hp * dg_p)) / det
    dp = jnp.where(flat, -dg_p, -(u_hh * dg_p - u_ph * dg_h)) / det
    return (heights, twists), (jnp.where(safe, dh, 0.0), jnp.where(safe, dp, 0.0))


@eqx.filter_jit
def stable_states(
    mod: KreslingModule,
    *,
    num_heights: int = DEFAULT_HEIGHT_GRID,
    p_max=None,
    num_grid: int = DEFAULT_TWIST_GRID,
) -> StableStates:
    """Stable states, saddle, barriers, region and compaction ratio of one module.

    A grid of heights on ``[0, p_max]`` brackets the sign changes of
    ``G(h) = (dE/dp3) / (p3 (p3 - 1))`` (the stationary points of ``E`` other than the flat and
    the stress-free state); each bracket is refined by bisection (optimistix), and so is the
    stress-free state (a root of ``(dE/dp3)/p3`` bracketed around 1). A root of ``G`` is a
    minimum of ``E`` iff ``(h - 1) G'(h) > 0``. The flat state is a minimum iff
    ``d²E/dp3²(0) = ∂²U/∂h²(0, φ*(0)) > 0`` (envelope theorem; ``∂²U/∂h∂φ = 0`` there as U is
    even in h). Differentiable in the design (`R0`, `delta0`, `r_k`) by implicit
    differentiation at the states found (each a stationary point of ``U(h, φ)``: one 2 × 2
    solve per state, not derivatives through the searches).

    **Arguments:**

    - `mod`: the `KreslingModule` (scalar fields; `vmap` for many designs).
    - `num_heights`: size of the uniform height grid (static), default 96; ``2 × 16`` more
      heights are placed geometrically near ``p3 = 1``.
    - `p_max`: top of the height grid; default ``max(2, 1.5 h2)`` with ``h2`` the closed-form
      second stress-free height.
    - `num_grid`: twist grid of `min_energy_twist`.

    **Returns:** a `StableStates`. At ``δ0 = π/2 - π/n`` exactly, where the two branches merge
    at ``p3 = 1``, the design has one (degenerate) stable state: region I.
    """
    if num_heights < 4:
        raise ValueError(f"num_heights must be >= 4, got {num_heights}")
    dtype = jnp.result_type(mod.R0, mod.delta0)
    eps = jnp.finfo(dtype).eps
    tol = 1e-12 if dtype == jnp.float64 else 1e-6
    kw = dict(num_grid=num_grid)
    const = jax.lax.stop_gradient(mod)

    _, h2sq = second_stress_free_state(const)
    if p_max is None:
        p_max = jnp.maximum(2.0, 1.5 * jnp.sqrt(jnp.maximum(h2sq, 0.0)))
    p_max = jax.lax.stop_gradient(jnp.asarray(p_max, dtype))
    hs = jnp.linspace(0.0, p_max, num_heights, dtype=dtype)
    dh = hs[1] - hs[0]
    hs = jnp.where(jnp.abs(hs - 1.0) < 0.1 * dh, hs + 0.3 * dh, hs)  # never on the known root
    # Near δ0 ≈ π/2 - π/n the other state and the saddle merge into p3 = 1: refine
    # geometrically there so both stay bracketed down to |p3 - 1| ~ 1e-5.
    # (Round-off in q limits how close to 1 a root can be told from the known one.)
    closest = -5.0 if dtype == jnp.float64 else -2.5
    near = jnp.logspace(closest, -1.5, NUM_NEAR_ONE, dtype=dtype)
    hs = jnp.sort(jnp.concatenate([hs, 1.0 - near, 1.0 + near]))
    q_grid, _, ok_grid = jax.vmap(lambda h: path_stiffness(const, h, **kw))(hs)
    g_grid = q_grid / (hs - 1.0)

    change = jnp.sign(g_grid[:-1]) * jnp.sign(g_grid[1:]) < 0
    count = jnp.sum(change)
    (cells,) = jnp.nonzero(change, size=MAX_STATIONARY, fill_value=0)
    used = jnp.arange(MAX_STATIONARY) < count
    # Slot 0: the stress-free state, q rising through 0 inside [1 - 1e-5, 1 + 1e-5].
    lower = jnp.concatenate([(1.0 - near[:1]), hs[cells]])
    upper = jnp.concatenate([(1.0 + near[:1]), hs[cells + 1]])
    sign = jnp.concatenate([jnp.ones((1,), dtype), jnp.where(g_grid[cells] < 0, 1.0, -1.0)])
    deflate = jnp.arange(MAX_STATIONARY + 1) > 0

    def refine(lo, hi, s, dfl):
        solver = optx.Bisection(rtol=tol, atol=tol, flip=False)  # s·G rises through 0
        sol = optx.root_find(_bracketed, solver, 0.5 * (lo + hi), args=(const, s, dfl, kw),
                             options=dict(lower=lo, upper=hi), throw=False, max_steps=128)
        # Converged when the bracket has shrunk, even where round-off in G keeps |G| above atol
        # (very flat E near the merger of the two branches).
        width = jnp.abs(sol.state.upper - sol.state.lower)
        return sol.value, width <= 4 * tol * (1.0 + jnp.abs(sol.value))

    found, conv = jax.vmap(refine)(lower, upper, sign.astype(dtype), deflate)
    h_all = jnp.concatenate([found, jnp.zeros((1,), dtype)])  # ..., and the flat state
    phi_all, ok_all = jax.vmap(lambda h: min_energy_twist(const, h, **kw))(h_all)
    h_all, phi_all = _stationary_points(mod, h_all, phi_all)
    e_all = module_energy(mod, h_all, phi_all)
    h_ext, phi_ext, e_ext = h_all[0], phi_all[0], e_all[0]
    roots, root_phi, root_e = h_all[1:-1], phi_all[1:-1], e_all[1:-1]
    is_min = (roots - 1.0) * sign[1:] > 0
    q0 = _stiffness_at(mod, h_all[-1], phi_all[-1])
    flat_min = q0 > 0

    cand_h, cand_phi, cand_e = h_all[1:], phi_all[1:], e_all[1:]
    distinct = jnp.abs(roots - h_ext) > 0.5 * near[0]  # not the stress-free state again
    cand = jnp.concatenate([used & is_min & distinct, flat_min[None]])
    has_other = jnp.any(cand)
    k = jnp.argmin(jnp.where(cand, cand_e, jnp.inf))
    h_o = jnp.where(has_other, cand_h[k], h_ext)
    phi_o = jnp.where(has_other, cand_phi[k], phi_ext)
    e_o = jnp.where(has_other, cand_e[k], e_ext)

    lo_s, hi_s = jnp.minimum(h_o, h_ext), jnp.maximum(h_o, h_ext)
    sad = used & ~is_min & (roots > lo_s) & (roots < hi_s)
    has_saddle = jnp.any(sad)
    j = jnp.argmax(jnp.where(sad, root_e, -jnp.inf))
    h_s = jnp.where(has_saddle, roots[j], h_ext)
    phi_s = jnp.where(has_saddle, root_phi[j], phi_ext)
    e_s = jnp.where(has_saddle, root_e[j], e_ext)

    zero_energy = e_o <= 1e-3 * jnp.sqrt(eps)
    region = jnp.where(
        ~has_other, 1, jnp.where(~zero_energy, 2, jnp.where(h_o < h_ext, 3, 4))
    ).astype(jnp.int32)
    eta = jnp.where(has_other, jnp.minimum(h_o, h_ext) / jnp.maximum(h_o, h_ext), 0.0)

    solved = jnp.concatenate([jnp.ones((1,), bool), used, jnp.ones((1,), bool)])
    ok = jnp.all(ok_grid) & jnp.all(jnp.where(solved, ok_all, True))
    ok = ok & conv[0] & jnp.all(jnp.where(used, conv[1:], True)) & (count <= MAX_STATIONARY)
    ok = ok & (has_saddle | ~has_other)
    return StableStates(
        extended_height=h_ext,
        extended_phi=phi_ext,
        extended_energy=e_ext,
        other_height=h_o,
        other_phi=phi_o,
        other_energy=e_o,
        has_other=has_other,
        region=region,
        saddle_height=h_s,
        saddle_phi=phi_s,
        saddle_energy=e_s,
        barrier_deploy=jnp.where(has_other, e_s - e_o, 0.0),
        barrier_collapse=jnp.where(has_other, e_s - e_ext, 0.0),
        compaction_ratio=eta,
        flat_stiffness=q0,
        flat_energy=e_all[-1],
        num_stationary=count.astype(jnp.int32),
        ok=ok,
    )


class WellCriterion(eqx.Module):
    """What separates a module's extended well from its other well (docs/model.md, "Outcome and
    basin criterion"); batched designs give leading axes.

    **Fields:**

    - `saddle_height`: ``h_s``; for a monostable design the flat state ``p3 = 0`` (which
      separates the stress-free state from its mirror image).
    - `barrier`: ``E_s = E(h_s)``, the least strain energy of any axisymmetric state at ``|p3| =
      h_s``.
    - `other_energy`: ``E_o``, strain energy of the other stable state (0 when monostable).
    - `extended_above`: whether the extended well lies at ``|p3| > h_s`` (false in region IV,
      whose other state is taller than the stress-free one).
    - `ok`: the statics behind it converged.
    """

    saddle_height: Float[Array, "..."]
    barrier: Float[Array, "..."]
    other_energy: Float[Array, "..."]
    extended_above: Bool[Array, "..."]
    ok: Bool[Array, "..."]

    def __repr__(self) -> str:
        return _repr_well_criterion(self)


@eqx.filter_jit
def well_criterion(mod: KreslingModule, states: StableStates | None = None,
                   **kwargs) -> WellCriterion:
    """The energy criterion's inputs for one design (`vmap` for many), from its `states` (default:
    `stable_states` of `mod`, keyword arguments passed on). Chirality plays no part (energies and
    heights are mirror-symmetric). The flat state's energy is `StableStates.flat_energy`, its
    twist solve part of `StableStates.ok`."""
    st = stable_states(mod, **kwargs) if states is None else states
    e_flat = st.flat_energy
    bi = st.has_other
    h_s = jnp.where(bi, st.saddle_height, 0.0)
    e_s = jnp.where(bi, st.saddle_energy, e_flat)
    return WellCriterion(
        saddle_height=h_s,
        barrier=e_s,
        other_energy=jnp.where(bi, st.other_energy, 0.0),
        extended_above=jnp.where(bi, st.extended_height > st.saddle_height, True),
        ok=st.ok & jnp.isfinite(e_s) & jnp.isfinite(h_s),
    )


def classify_region(mod: KreslingModule, **kwargs) -> Int[Array, ""]:
    """docs/model.md region of a design, 1..4 for I..IV (see `StableStates.region`). Keyword
    arguments go to `stable_states`."""
    return stable_states(mod, **kwargs).region


def _region_names(region):
    arr = concrete(region)
    if arr is None:
        return region
    names = np.asarray(["?", *REGION_NAMES])[np.clip(arr.astype(int), 0, 4)]
    return names.item() if names.ndim == 0 else (
        ", ".join(names.tolist()) if names.size <= MAX_LIST else
        "counts " + counts(names))


def _repr_stable_states(s) -> str:
    batch = batch_shape(s.region)
    title = "StableStates" + (f", batch {batch}" if batch else "")
    region = concrete(s.region)
    if region is not None and region.ndim == 0:
        title += f" (region {_region_names(region)}"
        has = concrete(s.has_other)
        title += ", bistable)" if has is not None and bool(has) else ", monostable)"
    fields = [
        ("region", None, lambda: _region_names(s.region)), ("has_other", None),
        ("extended_height", LENGTH), ("extended_phi", ANGLE), ("extended_energy", ENERGY),
        ("other_height", LENGTH), ("other_phi", ANGLE), ("other_energy", ENERGY),
        ("saddle_height", LENGTH), ("saddle_phi", ANGLE), ("saddle_energy", ENERGY),
        ("barrier_deploy", ENERGY), ("barrier_collapse", ENERGY),
        ("compaction_ratio", DIMENSIONLESS),
        ("flat_stiffness", STIFFNESS + " (d²E/dp3² at p3 = 0)"),
        ("flat_energy", ENERGY + " (E at p3 = 0)"),
        ("num_stationary", None), ("ok", None),
    ]
    notes = ["other_*, saddle_* and barriers are placeholders where has_other is False",
             UNITS_LEGEND]
    return pretty_repr(s, fields, title=title, notes=notes)


def _repr_well_criterion(w) -> str:
    batch = batch_shape(w.saddle_height)
    title = "WellCriterion (energy criterion of the outcome)" + (f", batch {batch}" if batch
                                                                 else "")
    fields = [("saddle_height", LENGTH), ("barrier", ENERGY), ("other_energy", ENERGY),
              ("extended_above", None), ("ok", None)]
    return pretty_repr(w, fields, title=title,
                       notes=['see docs/model.md, "Outcome and basin criterion"'])
