"""The outcome of every module of a simulated chain: the energy criterion of the basin maps for a
free run (`outcome_of`), the settled state for a loaded one (`loaded_outcome`); docs/model.md,
"Outcome and basin criterion"."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._types import Array, Bool, Float, Int, member_names
from ..geometry import Chain, KreslingModule
from ..simulation import Solution, Status
from ..statics import WellCriterion, well_criterion


class Outcome(eqx.Enumeration):
    """Outcome of one module of a simulated chain (`SceneRun.outcomes`; a chain's outcomes are
    one item per module, bottom first)."""

    deployed = "in its extended (stress-free) well, upright"
    other = "in its other stable well (it stayed compressed, or a load crushed it)"
    inverted = "in its extended well on the mirror side: it passed through the flat state"
    undecided = "not final yet: the chain's energy could still carry it over a barrier"


# `Outcome`'s members in their order.
OUTCOMES = ("deployed", "other", "inverted", "undecided")


class ChainCriterion(eqx.Module):
    """Per-module inputs of the energy criterion of a chain (`chain_criterion`).

    **Fields:** `wells`, a `kresling_jax.statics.WellCriterion` with ``(N,)`` fields, and
    `factor` ``(N,)``, the smallest stiffness factor ``f_j`` of each module's trusses (a damaged
    module's strain energy is at least ``f_j`` times the intact module's at the same state).
    """

    wells: WellCriterion
    factor: Float[Array, " N"]


@eqx.filter_jit
def chain_criterion(ch: Chain) -> ChainCriterion:
    """The energy criterion's inputs of every module of `ch` (one `well_criterion` per module,
    vmapped)."""

    def one(delta0, r_k, r_c):
        return well_criterion(KreslingModule(n=ch.n, R0=ch.R0, delta0=delta0, r_k=r_k, r_c=r_c))

    wells = jax.vmap(one)(ch.delta0, ch.r_k, ch.r_c)
    factor = jnp.minimum(jnp.min(ch.k_vertical, axis=-1), jnp.min(ch.k_diagonal, axis=-1))
    return ChainCriterion(wells=wells, factor=factor)


def _per_module(on_ext: Bool[Array, " N"], upright: Bool[Array, " N"],
                decided: Bool[Array, ""]) -> Outcome:
    """One `Outcome` per module: in the extended well (upright or inverted) or the other one,
    and undecided unless `decided`."""

    def one(ext, up):
        well = Outcome.where(ext, Outcome.where(up, Outcome.deployed, Outcome.inverted),
                             Outcome.other)
        return Outcome.where(decided, well, Outcome.undecided)

    return jax.vmap(one)(on_ext, upright)


@eqx.filter_jit
def outcome_of(ch: Chain, sol: Solution,
               criterion: ChainCriterion | None = None) -> tuple[Outcome, Float[Array, ""]]:
    """Classify every module of a simulated chain with the energy criterion of the basin maps,
    evaluated at every saved time of `sol` (docs/model.md, "Outcome and basin criterion").

    Each module's well is told apart by its saddle height ``h_s`` (`well_criterion`; the flat
    state for a monostable design). With ``O`` the set of modules in their other well, module
    ``k`` can only cross its saddle if the total energy is at least
    ``f_k E_s,k + Σ_{j ∈ O, j ≠ k} f_j E_o,j`` (every module of ``O`` holds at least its other
    state's energy ``E_o``, scaled by its smallest truss stiffness factor ``f``). The total
    energy of the damped chain never rises, so at the first saved time where it is below the
    least of these thresholds no module can change well again: the outcome is final. A module
    in its extended well is ``deployed``, or ``inverted`` on the mirror side (``p3 < 0``); in the
    other well, ``other``. Before that time, or if the statics behind the criterion failed,
    every module is ``undecided``: never a guess. The bound holds for axisymmetric states;
    off-axis states (full model) are judged by the same axisymmetric barrier. A run under
    external loads (``sol.work`` present) is classified by `loaded_outcome` instead.

    **Arguments:** `ch`, the simulated `Chain`; `sol`, its `Solution` (the denser its saved
    times, the earlier a decision is seen); `criterion`, `chain_criterion(ch)` if computed
    already (default: computed here). Composes with `jax.vmap`.

    **Returns:** ``(outcomes, decided_at)``: an `Outcome` per module (an item of shape
    ``(N,)``, bottom module first; names by `SceneRun.outcome` or `outcome_names`), and the time
    at which the outcome became final (NaN while undecided).
    """
    crit = chain_criterion(ch) if criterion is None else criterion
    wc, factor = crit.wells, crit.factor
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
    outcomes = _per_module(on_ext[first], heights[first] > 0, any_decided)
    t = jnp.minimum(sol.ts[first], sol.t_final)
    return outcomes, jnp.where(any_decided, t, jnp.nan)


@eqx.filter_jit
def loaded_outcome(ch: Chain, sol: Solution) -> tuple[Outcome, Float[Array, ""]]:
    """Classify every module of a **loaded** run (`Solution.work` not None; docs/model.md,
    "External loads"), where the energy criterion of `outcome_of` does not hold: gravity and a
    payload move the wells and the barrier, and time-dependent loads do work, so the energy
    may rise again. A loaded run is classified by its final state, and only once it has
    settled (``Status.settled``: at rest in an equilibrium under the loads); otherwise every
    module is ``undecided``, always for a harmonic load or base motion, which never come to
    rest.

    A settled module is in its extended well when its final height lies on the extended side
    of its unloaded saddle height ``h_s`` (`well_criterion`), exactly as `outcome_of` tells
    the wells apart. That is exact for constant axial loads: an equilibrium under an axial
    force ``F`` on the minimum-energy path solves ``E'(h) = -F`` with ``E'' > 0``, and ``E'``
    changes sign only at the stationary points of ``E``, so each stable loaded equilibrium lies
    on its own well's side of ``h_s``. A module pressed down onto its panel contact (contact
    on and final height ``<= t0``) is ``other`` whatever its design: a load it cannot carry
    has crushed it (a monostable design, ``h_s = 0``, has no other well of its own).

    **Returns:** ``(outcomes, decided_at)`` as `outcome_of` (``decided_at`` the settling time,
    NaN while undecided). Composes with `jax.vmap`.
    """
    return settled_outcome(ch, sol, chain_criterion(ch).wells)


def settled_outcome(ch: Chain, sol: Solution,
                    wc: WellCriterion) -> tuple[Outcome, Float[Array, ""]]:
    """The classification of `loaded_outcome` with the modules' `WellCriterion` `wc` (``(N,)``
    fields) given."""
    h = sol.final_module_heights
    a = jnp.abs(h)
    on_ext = jnp.where(wc.extended_above, a > wc.saddle_height, a < wc.saddle_height)
    crushed = (ch.contact_stiffness > 0) & (a <= ch.thickness)
    decided = (sol.status == Status.settled) & jnp.all(wc.ok) & jnp.all(jnp.isfinite(h))
    return _per_module(on_ext & ~crushed, h > 0, decided), jnp.where(decided, sol.t_final,
                                                                      jnp.nan)


def outcome_codes(outcomes: Outcome) -> Int[Array, ...]:
    """The positions in `OUTCOMES` of `Outcome` items, elementwise (int32; traceable): for
    storing many runs' outcomes as one integer array."""
    hits = jnp.stack([outcomes == getattr(Outcome, n) for n in OUTCOMES], axis=-1)
    return jnp.argmax(hits, axis=-1).astype(jnp.int32)


def outcome_names(outcomes: Outcome) -> tuple[str, ...]:
    """The names (`OUTCOMES`) of concrete `Outcome` items, in order (one run's ``(N,)``)."""
    return tuple(np.ravel(member_names(Outcome, OUTCOMES, outcomes)).tolist())
