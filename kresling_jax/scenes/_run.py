"""Running a scene: its initial state, the model it needs, the simulation and the outcome of every
module, in one compiled program (`run_scene`)."""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._runtime import programs
from .._types import Array, Bool, Float
from ..simulation import (
    MODELS,
    SOLVERS,
    Solution,
    _check_options,
    default_tolerances,
    simulate,
    state_rate,
)
from ._initial import _with_kicks, choose_model, initial_pose
from ._outcome import ChainCriterion, Outcome, chain_criterion, outcome_names, outcome_of
from ._scene import Scene


class SceneRun(eqx.Module):
    """A scene's simulation: the `Solution` plus what the scene asked for.

    **Fields:** `scene`, `solution`, `model` and `model_reason` (static strings), `solver`,
    `rtol`, `atol` (static), `outcomes` (an `Outcome` per module, from `outcome_of`),
    `decided_at` (time the outcome became final; NaN while undecided), `deployed` ``(N,)``
    (true exactly where the outcome is ``deployed``), `final_max_rate` (``max |dy/dt|`` at the
    end of the run, velocities and accelerations, under the scene's loads if any: what the
    steady-state stop compares with ``settle_tol``; near 0 once the chain has come to rest).
    """

    scene: Scene
    solution: Solution
    model: str = eqx.field(static=True)
    model_reason: str = eqx.field(static=True)
    solver: str = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    outcomes: Outcome
    decided_at: Float[Array, ""]
    deployed: Bool[Array, " N"]
    final_max_rate: Float[Array, ""]

    @property
    def outcome(self) -> tuple[str, ...]:
        """Outcome of each module (bottom first): names of `Outcome` members (`OUTCOMES`)."""
        return outcome_names(self.outcomes)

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
def _run_program(args: tuple[Scene, _RunOptions, ChainCriterion]):
    """The initial state, the solve and the classification of a scene: ``(solution,
    outcomes, decided_at, final_max_rate)``."""
    sc, opt, criterion = args
    y0 = _with_kicks(initial_pose(sc, opt.axisymmetric), sc.velocities, sc.omegas,
                     sc.kick_frame, opt.model)
    sol = simulate(sc.chain, y0, sc.t1, model=opt.model, ts=sc.ts, solver=opt.solver,
                   rtol=opt.rtol, atol=opt.atol, max_steps=opt.max_steps,
                   settle_tol=None if sc.settle_tol is None else opt.settle_tol, loads=sc.loads)
    outcomes, decided_at = outcome_of(sc.chain, sol, criterion)
    rate = state_rate(opt.model, sc.chain, sol.y_final, sol.t_final, sc.loads)
    return sol, outcomes, decided_at, jnp.max(jnp.abs(rate))


def _anonymous(sc: Scene) -> Scene:
    """`sc` as its program sees it: the name and description do not enter the computation,
    and the steady-state threshold travels in `_RunOptions`, so scenes that differ only in them
    (and in array values) share one program."""
    return dataclasses.replace(sc, name="", description="",
                               settle_tol=None if sc.settle_tol is None else 1.0)


def run_scene(
    sc: Scene,
    *,
    model: str = "auto",
    solver: str = "tsit5",
    rtol: float | None = None,
    atol: float | None = None,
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
    - `solver`, `rtol`, `atol`, `max_steps`: passed to `kresling_jax.simulate` (default tolerances
      per precision: `kresling_jax.simulation.default_tolerances`).
    - `precision`: ``"f64"``, ``"f32"`` or None (default: the scene's dtype). ``"f64"`` needs
      ``jax_enable_x64``.
    - `t1`: override the scene's duration.
    - `until_decided`: if the outcome is still undecided at ``t1``, run again with the duration
      doubled (same saved-time count, so nothing recompiles) until it is decided, the run stops
      early (settled or failed) or the duration would pass `t_max` (default ``1e4``).

    **Returns:** a `SceneRun`; its outcome comes from `outcome_of`.

    The criterion's statics (`chain_criterion`) run in a program of their own, which every
    scene with the same side count, number of modules and dtype shares; the scene's program
    (initial state, solve, classification) takes them as inputs. With a compilation cache on
    (`kresling_jax.enable_cache`; the command line always) both are serialized programs
    (`kresling_jax._runtime.programs`), and the scene's is compiled in another thread while the
    statics are traced, compiled and run.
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
    dtype = sc.compression.dtype
    rtol0, atol0 = default_tolerances(dtype)
    rtol = rtol0 if rtol is None else rtol
    atol = atol0 if atol is None else atol
    _check_options(model if model in MODELS else "full", solver, rtol, atol, max_steps,
                   sc.settle_tol)
    chosen, reason = choose_model(sc, model)
    options = _RunOptions(model=chosen, solver=solver, max_steps=int(max_steps),
                          axisymmetric=bool(sc.chain.is_uniform),
                          rtol=jnp.asarray(rtol, dtype), atol=jnp.asarray(atol, dtype),
                          settle_tol=None if sc.settle_tol is None else jnp.asarray(
                              sc.settle_tol, dtype))
    criterion_like = programs.output_like("chain_criterion", chain_criterion, sc.chain)
    program = programs.compile_ahead("run_scene", _run_program,
                                     (_anonymous(sc), options, criterion_like))
    criterion = programs.call("chain_criterion", chain_criterion, sc.chain)
    while True:
        sol, outcomes, decided_at, rate = program((_anonymous(sc), options, criterion))
        longer = 2.0 * float(sc.t1)
        # A periodically driven scene never settles, so its outcome never becomes final.
        periodic = sc.loads is not None and sc.loads.periodic
        if (not until_decided or periodic or bool(jnp.isfinite(decided_at)) or longer > t_max
                or sol.status_name != "completed"):
            break
        sc = eqx.tree_at(lambda s: s.t1, sc, jnp.asarray(longer, sc.t1.dtype))
    return SceneRun(scene=sc, solution=sol, model=chosen, model_reason=reason, solver=solver,
                    rtol=rtol, atol=atol, outcomes=outcomes, decided_at=decided_at,
                    deployed=jnp.asarray(outcomes == Outcome.deployed), final_max_rate=rate)


__all__ = ["SceneRun", "run_scene"]
