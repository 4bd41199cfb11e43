"""Nonlinear steady-state response to harmonic base motion (`nonlinear_response`): the full
equations integrated over whole periods, in one batched program; docs/model.md, "Frequency
response"."""


from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._types import Array, Bool, Float, Int
from ..dynamics import full_state
from ..geometry import Chain, KreslingModule, chain
from ..loads import BaseMotion, Loads
from ..loads import loads as make_loads
from ..rotations import euler_rate_matrix
from ..simulation import SOLVERS, STATUS_NAMES, Solution, Status, default_tolerances, simulate
from ._linear import (
    STARTS,
    SWEEPS,
    _check_system,
    _direction,
    _frequencies,
    _influence,
    _relative_response,
    linear_system,
)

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
    rtol: float | None = None,
    atol: float | None = None,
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
    coords = jnp.asarray(coords)
    rtol0, atol0 = default_tolerances(coords.dtype)
    rtol = rtol0 if rtol is None else rtol
    atol = atol0 if atol is None else atol
    for name, v in (("rtol", rtol), ("atol", atol)):
        if not isinstance(v, (int, float)) or not 0 < v < 1:
            raise ValueError(f"{name} must be a number in (0, 1), got {v!r}")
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
