"""Time integration of a chain with diffrax (docs/model.md, "Rigid-panel dynamics").

`simulate` is the one entry point: it integrates the full 6-DOF or the reduced axial model with
an adaptive Runge-Kutta method (Tsit5 by default; Dopri5, Dopri8, Bosh3 explicit; Kvaerno5
implicit for stiff chains), optionally stops once the structure has settled, and returns a
`Solution` with the trajectory, derived panel and module quantities, a status per run and solver
statistics. It is `jit`-compiled at its boundary and composes with `jax.vmap` (over initial
states and over chain parameters) and `jax.grad` (through diffrax's adjoint).

With ``loads`` (a `kresling_jax.loads.Loads`) it integrates the loaded vector fields of
`kresling_jax.dynamics` together with the work of the applied loads and the dissipated energy
(`Solution.work`, `Solution.dissipated`; docs/model.md, "External loads"). Without loads
(``loads=None``, the default) the compiled program is the unloaded one, unchanged.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ._checks import is_traced
from ._format import ANGLE, ENERGY, LENGTH, TIME, UNITS_LEGEND, concrete, pretty_repr, safe
from ._types import Array, Bool, Float, Int
from .dynamics import (
    AXIAL_STATE_SIZE,
    FULL_STATE_SIZE,
    axial_total_energy,
    axial_vector_field,
    full_total_energy,
    full_vector_field,
    loaded_axial_total_energy,
    loaded_axial_vector_field,
    loaded_full_total_energy,
    loaded_full_vector_field,
)
from .geometry import Chain
from .loads import Loads
from .rotations import quat_to_euler, quat_to_matrix

MODELS = ("full", "axial")
SOLVERS = {
    "tsit5": diffrax.Tsit5,
    "dopri5": diffrax.Dopri5,
    "dopri8": diffrax.Dopri8,
    "bosh3": diffrax.Bosh3,
    "kvaerno5": diffrax.Kvaerno5,
}
IMPLICIT_SOLVERS = ("kvaerno5",)
# Step-size control: diffrax's PID controller as it comes (RMS error norm), or the one of
# MATLAB's ode45 (docs/model.md, "Rigid-panel dynamics").
STEP_CONTROLS = ("diffrax", "ode45")
# Default step-size tolerances ``(rtol, atol)`` per float dtype: float32 gets ones it can reach
# (its unit roundoff is 6e-8, so 1e-8 would only exhaust the step budget).
DEFAULT_TOLERANCES = {"float64": (1e-8, 1e-10), "float32": (1e-5, 1e-7)}


def default_tolerances(dtype) -> tuple[float, float]:
    """The default ``(rtol, atol)`` of a run in `dtype` (`DEFAULT_TOLERANCES`)."""
    return DEFAULT_TOLERANCES[jnp.dtype(dtype).name]


# New vector-field evaluations per attempted step of the explicit solvers (FSAL tableaus).
_EVALS_PER_STEP = {"tsit5": 6, "dopri5": 6, "dopri8": 13, "bosh3": 3}


class Status(eqx.Enumeration):
    """Outcome of one simulation (``Solution.status``)."""

    completed = "integrated up to t1"
    settled = "stopped early: the structure settled (steady-state stop)"
    max_steps = "stopped: hit max_steps before t1 (raise max_steps or loosen the tolerance)"
    nonfinite = "stopped: the state became NaN or Inf"
    failed = "stopped: the solver failed (step size collapsed or an implicit solve diverged)"


# The `Status` items' names in their order, and those of a run that ended well.
STATUS_NAMES = ("completed", "settled", "max_steps", "nonfinite", "failed")
OK_STATUSES = ("completed", "settled")


class Solution(eqx.Module):
    """Result of `simulate` (one run; every field gains a leading batch axis under `vmap`).

    **Fields** (``T`` saved times, ``N`` modules; free panels are ``1..N``, bottom first):

    - `model`: ``"full"`` or ``"axial"`` (static).
    - `ts`: ``(T,)`` saved times. Entries after `t_final` (early stop) hold the final state.
    - `ys`: ``(T, N, 13)`` or ``(T, N, 4)`` raw states (see `kresling_jax.dynamics`).
    - `y_final`: ``(N, k)`` state at `t_final`.
    - `t_final`: time reached (``t1``, or the settling time with the steady-state stop).
    - `positions`, `velocities`: ``(T, N, 3)`` panel centres and velocities.
    - `euler`: ``(T, N, 3)`` Euler angles ``(γ, β, α)`` in **radians** (3-2-1; ``γ`` unwrapped
      along time).
    - `omegas`: ``(T, N, 3)`` space-frame angular velocities.
    - `module_heights`: ``(T, N)`` height of each module (upper centre above the lower panel's
      plane); `module_twists`: ``(T, N)`` relative twist ``φ`` of each module (radians).
    - `energy`: ``(T,)`` total energy (kinetic + strain + contact; under loads also the payload's
      kinetic energy and the gravity potential, in the base frame).
    - `work`, `dissipated`: ``(T,)`` under loads only (None without): work done by the applied
      loads (panel loads and the inertial force of base motion; gravity is in `energy`) and
      energy dissipated by damping since ``t = 0``, so that
      ``energy - energy[0] = work - dissipated`` (docs/model.md, "External loads").
    - `final_module_heights`, `final_module_twists`: ``(N,)`` the same at `t_final`.
    - `inverted`: ``(N,)`` a module's height went negative at a saved time or at the end (it
      passed through the flat state into its mirror image).
    - `status`: a `Status` item; `ok` is true for ``completed`` or ``settled``.
    - `num_steps`, `num_accepted_steps`, `num_rejected_steps`: solver statistics;
      `num_function_evals`: vector-field evaluations of explicit solvers (from the tableau's
      stage count per attempted step; -1 for the implicit Kvaerno5).
    """

    model: str = eqx.field(static=True)
    ts: Float[Array, " T"]
    ys: Float[Array, "T N k"]
    y_final: Float[Array, "N k"]
    t_final: Float[Array, ""]
    positions: Float[Array, "T N 3"]
    euler: Float[Array, "T N 3"]
    velocities: Float[Array, "T N 3"]
    omegas: Float[Array, "T N 3"]
    module_heights: Float[Array, "T N"]
    module_twists: Float[Array, "T N"]
    energy: Float[Array, " T"]
    final_module_heights: Float[Array, " N"]
    final_module_twists: Float[Array, " N"]
    inverted: Bool[Array, " N"]
    status: Status
    num_steps: Int[Array, ""]
    num_accepted_steps: Int[Array, ""]
    num_rejected_steps: Int[Array, ""]
    num_function_evals: Int[Array, ""]
    work: Float[Array, " T"] | None = None
    dissipated: Float[Array, " T"] | None = None

    @property
    def ok(self) -> Bool[Array, ""]:
        return (self.status == Status.completed) | (self.status == Status.settled)

    @property
    def status_name(self) -> str:
        """The `Status` item's name (``"completed"``, ``"settled"``, ...) of one run."""
        message = Status[self.status]  # read on the host: no compiled comparison
        for name in STATUS_NAMES:
            if message == Status[getattr(Status, name)]:
                return name
        raise ValueError("status_name needs the concrete Solution of one run (not a batch, "
                         "not traced)")

    def __repr__(self) -> str:
        return _repr_solution(self)



def vector_field(model: str):
    """The model's vector field ``f(t, y, chain)``."""
    return full_vector_field if model == "full" else axial_vector_field


def total_energy(model: str):
    """The model's total-energy function ``E(chain, y)``."""
    return full_total_energy if model == "full" else axial_total_energy


def loaded_vector_field(model: str):
    """The model's loaded vector field ``f(t, (y, [W, W_d]), (chain, loads))``."""
    return loaded_full_vector_field if model == "full" else loaded_axial_vector_field


def loaded_total_energy(model: str):
    """The model's loaded total-energy function ``E(chain, loads, y)``."""
    return loaded_full_total_energy if model == "full" else loaded_axial_total_energy


def state_rate(model: str, ch: Chain, y: Float[Array, "N k"], t=0.0,
               loads: Loads | None = None) -> Float[Array, "N k"]:
    """``dy/dt`` of a panel state ``y`` at time `t` (``max |dy/dt|`` is what the steady-state
    stop compares with `settle_tol`), with the loads if given."""
    if loads is None:
        return vector_field(model)(t, y, ch)
    acc = jnp.zeros(2, jnp.asarray(y).dtype)
    return loaded_vector_field(model)(t, (y, acc), (ch, loads))[0]


def check_loads(loads, ch: Chain, model: str) -> None:
    """Validate `loads` for a chain and a model before compiling (raises naming `loads`)."""
    if loads is None:
        return
    if not isinstance(loads, Loads):
        raise TypeError(f"loads must be a kresling_jax.loads.Loads or None, got "
                        f"{type(loads).__name__} (build it with kresling_jax.loads.loads)")
    for k, p in enumerate(loads.panel_loads):
        if not 1 <= p.panel <= ch.num_modules:
            raise ValueError(f"loads.panel_loads[{k}].panel must be in [1, {ch.num_modules}] "
                             f"(free panels of this chain), got {p.panel}")
    # Traced loads (inside a caller's program) were checked by that caller (`choose_model`).
    if model == "axial" and not is_traced(loads) and not loads.axisymmetric:
        raise ValueError("loads: model='axial' needs axial loads (forces along E3, torques "
                         "about E3, base motion along E3); these have off-axis components: "
                         "use model='full'")


def _panel_quantities(model: str, ys: Float[Array, "T N k"]):
    if model == "full":
        positions, velocities = ys[..., 0:3], ys[..., 7:10]
        R = quat_to_matrix(ys[..., 3:7])
        euler = quat_to_euler(ys[..., 3:7])
        omegas = jnp.einsum("...ab,...b->...a", R, ys[..., 10:13])
        base_R = jnp.broadcast_to(jnp.eye(3, dtype=ys.dtype), (*R.shape[:-3], 1, 3, 3))
        lower_R = jnp.concatenate([base_R, R[..., :-1, :, :]], axis=-3)
        base_p = jnp.zeros((*positions.shape[:-2], 1, 3), ys.dtype)
        lower_p = jnp.concatenate([base_p, positions[..., :-1, :]], axis=-2)
        heights = jnp.einsum("...a,...a->...", lower_R[..., :, 2], positions - lower_p)
        # Relative twist: the twist of R_lower^T R_upper (exact when off-axis tilts vanish).
        rel = jnp.einsum("...ba,...bc->...ac", lower_R, R)
        twists = jnp.arctan2(rel[..., 1, 0] - rel[..., 0, 1], rel[..., 0, 0] + rel[..., 1, 1])
    else:
        z = jnp.zeros_like(ys[..., 0])
        positions = jnp.stack([z, z, ys[..., 0]], -1)
        velocities = jnp.stack([z, z, ys[..., 2]], -1)
        euler = jnp.stack([ys[..., 1], z, z], -1)
        omegas = jnp.stack([z, z, ys[..., 3]], -1)
        base = jnp.zeros_like(ys[..., :1, 0])
        heights = jnp.diff(jnp.concatenate([base, ys[..., 0]], -1), axis=-1)
        twists = jnp.diff(jnp.concatenate([base, ys[..., 1]], -1), axis=-1)
    return positions, euler, velocities, omegas, heights, twists


def _function_evals(solver, num_steps, chose_dt0, settle):
    """Vector-field evaluations of an explicit solve: per attempted step the tableau's new
    stages, one at the start (first-same-as-last), two to choose the first step, and one per
    step for the steady-state test. -1 for implicit solvers (their Newton iterations are not
    counted)."""
    if solver not in _EVALS_PER_STEP:
        return jnp.asarray(-1)
    per_step = _EVALS_PER_STEP[solver] + (1 if settle else 0)
    return per_step * num_steps + 1 + (2 if chose_dt0 else 0)


_TRACED = object()  # `_option_value` of a traced scalar


def _option_value(v):
    """A scalar option as `_check_options` judges it: `_TRACED` for a traced 0-d array (one
    program for all values: its caller checked it), a concrete 0-d array as a Python float,
    anything else as it is."""
    if is_traced(v) and v.shape == ():
        return _TRACED
    if isinstance(v, jax.Array) and v.shape == ():
        return float(v)
    return v


def _check_options(model, solver, rtol, atol, max_steps, settle_tol):
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {tuple(SOLVERS)}, got {solver!r}")
    for name, v in (("rtol", rtol), ("atol", atol)):
        v = _option_value(v)
        if v is not _TRACED and (not isinstance(v, (int, float)) or not 0 < v < 1):
            raise ValueError(f"{name} must be a number in (0, 1), got {v!r}")
    if not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
    settle_tol = _option_value(settle_tol)
    if settle_tol is _TRACED:
        return
    if settle_tol is not None and (isinstance(settle_tol, bool)
                                   or not isinstance(settle_tol, (int, float))
                                   or not 0 < settle_tol < float("inf")):
        raise ValueError(f"settle_tol must be None or a finite positive number, got {settle_tol!r}")


def simulate(
    ch: Chain,
    y0: Float[Array, "N k"],
    t1: float | Float[Array, ""],
    *,
    model: str = "full",
    ts: Float[Array, " T"] | None = None,
    solver: str = "tsit5",
    rtol: float | None = None,
    atol: float | None = None,
    max_steps: int = 16384,
    settle_tol: float | None = None,
    dt0: float | None = None,
    adjoint: diffrax.AbstractAdjoint | None = None,
    throw: bool = False,
    loads: Loads | None = None,
    step_control: str = "diffrax",
) -> Solution:
    """Integrate a chain from ``y0`` at ``t = 0`` to ``t1``.

    **Arguments:**

    - `ch`: the `Chain`.
    - `y0`: initial state, ``(N, 13)`` for ``model="full"`` or ``(N, 4)`` for ``"axial"`` (build
      it with `kresling_jax.dynamics.full_state`, or from a scene with
      `kresling_jax.scenes.initial_state`). Its dtype sets the precision (float32 or float64).
    - `t1`: final time (nondimensional, ``> 0``).
    - `model`: ``"full"`` (default) or ``"axial"`` (only valid for axisymmetric motion of chains
      with uniform trusses; `kresling_jax.scenes` chooses it automatically).
    - `ts`: ``(T,)`` times to save, non-decreasing, in ``[0, t1]``; default ``(t1,)`` (final
      only). Checked before compiling (a `ValueError`) where `ts` and `t1` are concrete; under
      the caller's `jax.jit` a violation gives ``Status.nonfinite``.
    - `solver`: ``"tsit5"`` (default), ``"dopri5"``, ``"dopri8"``, ``"bosh3"`` or ``"kvaerno5"``
      (implicit, for stiff chains such as large ``r_k``).
    - `rtol`, `atol`: step-size controller tolerances (default `default_tolerances` of the run's
      dtype: ``1e-8``, ``1e-10`` in float64; ``1e-5``, ``1e-7`` in float32).
    - `max_steps`: step budget (default 16384); reaching it is reported as ``Status.max_steps``.
    - `settle_tol`: if given, stop as soon as ``max |dy/dt| < settle_tol`` (velocities *and*
      accelerations small: the structure is at rest in an equilibrium); saved times after that
      hold the final state. Default ``None`` (integrate to ``t1``).
    - `dt0`: initial step (default: chosen by diffrax).
    - `adjoint`: diffrax adjoint (default ``RecursiveCheckpointAdjoint``, reverse mode for
      `jax.grad` only: `jax.jacfwd` or `jax.jvp` through it is a `TypeError` that names
      ``adjoint=diffrax.ForwardMode()``). For gradients with respect to a few design
      parameters prefer ``diffrax.ForwardMode()`` with `jax.jacfwd`: it is cheaper and exact to
      the solver's accuracy, whereas reverse mode through the adaptive step controller drifts at
      very tight tolerances (measured with Tsit5 on one module: 6e-10 relative error at
      ``rtol = 1e-8``, 4e-5 at ``rtol = 1e-12``; cf.
      https://github.com/patrick-kidger/diffrax/issues/499).
    - `throw`: raise a runtime error if the run did not complete or settle (default ``False``:
      the failure is reported in ``Solution.status``, also per element under `vmap`). Under
      equinox's ``EQX_ON_ERROR=nan`` (the command line's mode) the solution's floating-point
      fields come back NaN instead, and its integer fields are not to be read.
    - `loads`: external loads (`kresling_jax.loads.loads`: gravity, payload, panel forces and
      torques, base motion), or None (default: the unloaded program). With loads the work
      they do and the dissipated energy are integrated with the state (`Solution.work`,
      `Solution.dissipated`); with base motion the state is relative to the base. The axial
      model takes axial loads only.
    - `step_control`: ``"diffrax"`` (default: diffrax's `PIDController`, an integral controller
      on the RMS norm of the error scaled by ``atol + rtol max(|y0|, |y1|)``) or ``"ode45"``
      (MATLAB's ode45: the max norm of that scaled error, safety factor 0.8, each step between
      0.1 and 5 times the last).

    **Returns:** a `Solution`.
    """
    y0 = jnp.asarray(y0)
    if jnp.issubdtype(y0.dtype, jnp.floating) and (rtol is None or atol is None):
        rtol0, atol0 = default_tolerances(y0.dtype)
        rtol = rtol0 if rtol is None else rtol
        atol = atol0 if atol is None else atol
    _check_options(model, solver, rtol, atol, max_steps, settle_tol)
    if step_control not in STEP_CONTROLS:
        raise ValueError(f"step_control must be one of {STEP_CONTROLS}, got {step_control!r}")
    check_loads(loads, ch, model)
    size = FULL_STATE_SIZE if model == "full" else AXIAL_STATE_SIZE
    if y0.shape != (ch.num_modules, size):
        raise ValueError(
            f"y0 must have shape ({ch.num_modules}, {size}) for model={model!r} with "
            f"{ch.num_modules} modules, got {y0.shape}"
        )
    if not jnp.issubdtype(y0.dtype, jnp.floating):
        raise TypeError(f"y0 must be a floating-point array, got dtype {y0.dtype}")
    if isinstance(t1, (int, float)) and not t1 > 0:
        raise ValueError(f"t1 must be > 0, got {t1!r}")
    dtype = y0.dtype
    if ts is not None:
        _check_saved_times(ts, t1, dtype)
        ts = jnp.asarray(ts, dtype)
    # Tolerances travel as arrays: one compiled program serves every tolerance.
    try:
        return _simulate(ch, y0, jnp.asarray(t1, dtype), ts, jnp.asarray(rtol, dtype),
                         jnp.asarray(atol, dtype),
                         None if settle_tol is None else jnp.asarray(settle_tol, dtype),
                         None if dt0 is None else jnp.asarray(dt0, dtype), model=model,
                         solver=solver, max_steps=max_steps, adjoint=adjoint, throw=throw,
                         loads=loads, step_control=step_control)
    except TypeError as err:
        # Forward mode (jax.jvp, jax.jacfwd) meets the checkpointed loop of the default
        # reverse-mode adjoint, a custom_vjp, while it traces: say what to pass instead.
        if "custom_vjp" not in str(err) or not isinstance(
                adjoint, (type(None), diffrax.RecursiveCheckpointAdjoint)):
            raise
        raise TypeError(
            "simulate: forward-mode differentiation (jax.jvp, jax.jacfwd) needs "
            "adjoint=diffrax.ForwardMode(); the default adjoint, "
            "diffrax.RecursiveCheckpointAdjoint(), serves reverse mode (jax.grad, jax.vjp) only"
        ) from None


def _check_saved_times(ts, t1, dtype) -> None:
    """`simulate`'s `ts`: a non-empty 1-D array; where it and `t1` are concrete (not traced),
    finite, non-decreasing and within ``[0, t1]`` (compared in the run's `dtype`)."""
    shape = jnp.shape(ts)
    if len(shape) != 1 or shape[0] < 1:
        raise ValueError(f"ts must be a non-empty 1-D array of times, got shape {shape}")
    if is_traced((ts, t1)):
        return
    t = np.asarray(ts, dtype)
    end = np.asarray(t1, dtype)
    if not np.all(np.isfinite(t)):
        raise ValueError("ts must be finite")
    if np.any(np.diff(t) < 0):
        raise ValueError("ts must be non-decreasing (saved times in order)")
    if t[0] < 0 or t[-1] > end:
        raise ValueError(f"ts must lie in [0, t1] = [0, {float(end):g}], got "
                         f"[{float(t[0]):g}, {float(t[-1]):g}]")


def _cast(tree, dtype):
    return jax.tree_util.tree_map(lambda x: x.astype(dtype) if eqx.is_inexact_array(x) else x,
                                  tree)


@eqx.filter_jit
def _simulate(ch, y0, t1, ts, rtol, atol, settle_tol, dt0, *, model, solver, max_steps, adjoint,
              throw, loads=None, step_control="diffrax"):
    dtype = y0.dtype
    ch = jax.tree_util.tree_map(lambda x: x.astype(dtype) if eqx.is_inexact_array(x) else x, ch)
    if loads is None:
        f = vector_field(model)
        args, state0 = ch, y0
    else:
        # The loaded state carries the work of the loads and the dissipated energy.
        loads = _cast(loads, dtype)
        f = loaded_vector_field(model)
        args, state0 = (ch, loads), (y0, jnp.zeros(2, dtype))
    term = diffrax.ODETerm(f)
    if solver in IMPLICIT_SOLVERS:
        # Newton tolerances tied to the step controller's, as diffrax recommends. Full Newton,
        # not the chord method: with a Jacobian frozen per step the stiff diagonals (r_k = 100)
        # make most steps' nonlinear solves fail (measured: 23k steps, 13k rejected, against
        # 800 steps with Newton, over t = 20 at rtol 1e-8).
        slv = SOLVERS[solver](root_finder=optx.Newton(rtol=rtol, atol=atol))
    else:
        slv = SOLVERS[solver]()
    if step_control == "ode45":
        controller = diffrax.PIDController(rtol=rtol, atol=atol, norm=optx.max_norm,
                                           safety=0.8, factormin=0.1, factormax=5.0)
    else:
        controller = diffrax.PIDController(rtol=rtol, atol=atol)
    if ts is None:
        saveat = diffrax.SaveAt(t1=True)
        ts_out = t1[None]
    else:
        # Two sub-saves: with an event, diffrax leaves unfilled `ts` entries after it, and the
        # final state goes in its own slot.
        saveat = diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts), diffrax.SubSaveAt(t1=True)])
        ts_out = ts
    event = None
    if settle_tol is not None:
        if loads is None:
            def settled(t, y, args, **kwargs):
                del kwargs
                return jnp.max(jnp.abs(f(t, y, args))) < settle_tol
        else:
            def settled(t, y, args, **kwargs):
                del kwargs
                return jnp.max(jnp.abs(f(t, y, args)[0])) < settle_tol

        event = diffrax.Event(settled)
    sol = diffrax.diffeqsolve(
        term, slv, t0=jnp.zeros((), dtype), t1=t1, dt0=dt0, y0=state0, args=args, saveat=saveat,
        stepsize_controller=controller, max_steps=max_steps, event=event, throw=False,
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
    )
    if loads is None:
        sol_ys = sol.ys
        accs = None
    else:
        # Split the (state, accumulators) pairs; the accumulators follow the same path.
        sol_ys = (sol.ys[0] if ts is None else [s[0] for s in sol.ys])
        accs = (sol.ys[1] if ts is None else [s[1] for s in sol.ys])
    if ts is None:
        t_final, y_final = sol.ts[-1], sol_ys[-1]
        ys = sol_ys
        acc = None if accs is None else accs
    else:
        t_final, y_final = sol.ts[1][-1], sol_ys[1][-1]
        # After an early (settled) stop the structure is at rest in equilibrium: later saved
        # times hold the final state.
        after = (ts_out > t_final)[:, None, None]
        ys = jnp.where(after, y_final[None], sol_ys[0])
        acc = None if accs is None else jnp.where(after[:, :, 0], accs[1][-1][None], accs[0])

    res = sol.result
    status = Status.where(
        res == diffrax.RESULTS.successful, Status.completed,
        Status.where(res == diffrax.RESULTS.event_occurred, Status.settled,
                     Status.where(res == diffrax.RESULTS.max_steps_reached, Status.max_steps,
                                  Status.failed)),
    )

    positions, euler, velocities, omegas, heights, twists = _panel_quantities(model, ys)
    euler = euler.at[..., 0].set(jnp.unwrap(euler[..., 0], axis=0))
    if loads is None:
        energy = jax.vmap(lambda y: total_energy(model)(ch, y))(ys)
    else:
        energy = jax.vmap(lambda y: loaded_total_energy(model)(ch, loads, y))(ys)
    # Every returned number counts: a finite final state whose saved trajectory or energy
    # overflowed (a huge kick) is no valid result either.
    finite = jnp.all(jnp.isfinite(y_final)) & jnp.all(jnp.isfinite(ys)) & jnp.all(
        jnp.isfinite(energy))
    if loads is not None:
        finite = finite & jnp.all(jnp.isfinite(acc))
    status = Status.where(finite, status, Status.nonfinite)
    _, _, _, _, h_final, tw_final = _panel_quantities(model, y_final[None])
    inverted = jnp.any(heights < 0, axis=0) | (h_final[0] < 0)
    stats = sol.stats
    out = Solution(
        model=model, ts=ts_out, ys=ys, y_final=y_final, t_final=t_final, positions=positions,
        euler=euler, velocities=velocities, omegas=omegas, module_heights=heights,
        module_twists=twists, energy=energy, final_module_heights=h_final[0],
        final_module_twists=tw_final[0], inverted=inverted, status=status,
        num_steps=stats["num_steps"], num_accepted_steps=stats["num_accepted_steps"],
        num_rejected_steps=stats["num_rejected_steps"],
        num_function_evals=_function_evals(solver, stats["num_steps"], dt0 is None,
                                           settle_tol is not None),
        work=None if acc is None else acc[:, 0],
        dissipated=None if acc is None else acc[:, 1],
    )
    if throw:
        ok = (status == Status.completed) | (status == Status.settled)
        out = eqx.error_if(out, ~ok, "simulate: the run did not complete (see Solution.status)")
    return out


# Readable summaries (`__repr__` of the result classes above)

def _status_text(status, enum) -> str:
    parts = []
    for name in STATUS_NAMES:
        hit = concrete(status == getattr(enum, name))
        if hit is None:
            return "traced"
        if hit.ndim == 0:
            if bool(hit):
                return f"{name} ({enum[getattr(enum, name)]})"
        elif hit.any():
            parts.append(f"{name}: {int(hit.sum())}")
    return ", ".join(parts) if parts else "unknown"


def _repr_solution(sol) -> str:
    batch = tuple(np.shape(sol.t_final))
    N = safe(lambda: str(np.shape(sol.final_module_heights)[-1]), "?")
    T = safe(lambda: str(np.shape(sol.ts)[-1]), "?")
    title = (f"Solution ({sol.model} model, {N} module(s), {T} saved times"
             + (f", batch {batch})" if batch else ")"))
    fields = [
        ("status", None, lambda: _status_text(sol.status, Status)),
        ("t_final", TIME), ("num_steps", None), ("num_accepted_steps", None),
        ("num_rejected_steps", None), ("num_function_evals", None),
        ("final_module_heights", LENGTH), ("final_module_twists", ANGLE), ("inverted", None),
        ("final energy", ENERGY, lambda: sol.energy[..., -1]),
        ("ts", TIME), ("ys", None),
    ]
    state = ("[z, twist, z rate, twist rate] per panel" if sol.model == "axial" else
             "[p (3), quaternion (4, scalar first), v (3), body-frame omega (3)] per panel")
    return pretty_repr(sol, fields, title=title, notes=[f"ys: {state}", UNITS_LEGEND])
