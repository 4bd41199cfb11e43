"""Worked design problems, each a function returning an `OptimizeResult` (or, for the
deployment threshold, a `DeployThreshold`; for a reliable release under scatter, a
`ReliableCompaction`). Angles in **radians**; see `kresling_jax.optimize`.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ._checks import check_real
from ._types import Array, Bool, Float
from .continuation import module_snap_through
from .design import release, stress_free_frequencies
from .energy import module_energy
from .geometry import KreslingModule, module
from .optimize import OptimizeResult, optimize
from .response import stress_free_system, stress_free_transmissibility
from .statics import min_energy_twist, path_stiffness, second_stress_free_state

# --------------------------------------------------------------------------------------------
# 1. Maximum compaction
# --------------------------------------------------------------------------------------------


def symmetric_bistable_states(mod: KreslingModule):
    """Region III in closed form plus one saddle search, for optimisation: the compressed state
    is the second stress-free state (docs/model.md), ``h2² = 1 + 2R0²(cos φ2 - cos δ0)``, and the
    saddle is the root of ``dE/dp3`` between ``h2`` and 1 (bisection, optimistix). The barrier
    ``E_saddle`` is differentiated by the envelope theorem (``∇_(h, φ) U = 0`` at the saddle,
    so ``dE_s/dθ = ∂U/∂θ`` at the fixed saddle): exact, with no implicit solve.

    **Returns** ``(h2_squared, barrier, ok)``; meaningful where ``0 < h2² < 1`` (region III),
    where ``barrier`` is both the deploy and the collapse barrier; `ok`: the bisection
    converged. Checked against `kresling_jax.statics.stable_states` in the tests."""
    dtype = jnp.result_type(mod.R0)
    _, h2sq = second_stress_free_state(mod)
    const = jax.lax.stop_gradient(mod)
    lo = jnp.sqrt(jnp.clip(jax.lax.stop_gradient(h2sq), 0.0, 1.0)) + 1e-6
    hi = jnp.asarray(1.0 - 1e-6, dtype)
    lo = jnp.minimum(lo, hi - 1e-6)

    def q(h, _):
        return -path_stiffness(const, h)[0]  # rises through 0 at the saddle

    tol = 1e-12 if dtype == jnp.float64 else 1e-6
    sol = optx.root_find(q, optx.Bisection(rtol=tol, atol=tol, flip=False), 0.5 * (lo + hi),
                         options=dict(lower=lo, upper=hi), throw=False, max_steps=128)
    h_s = jax.lax.stop_gradient(sol.value)
    phi_s, ok = min_energy_twist(const, h_s)
    barrier = module_energy(mod, h_s, jax.lax.stop_gradient(phi_s))
    return h2sq, barrier, ok & (sol.result == optx.RESULTS.successful)


def compaction_fn(mod: KreslingModule, args):
    """Objective ``η = h2`` and constraints of `max_compaction`: ``barrier / B_max - 1`` and
    ``1 - h2² / h_min²`` (a symmetric-bistable compressed state at least ``h_min`` high, which
    excludes region II's flat state and region I; smooth across the II/III boundary), with
    ``args = (B_max, h_min)``."""
    b_max, h_min = args
    h2sq, barrier, _ = symmetric_bistable_states(mod)
    eta = jnp.sqrt(jnp.maximum(h2sq, 1e-12))
    return eta, jnp.stack([barrier / b_max - 1.0, 1.0 - h2sq / h_min**2])


def max_compaction(
    x0=((math.radians(56.0), 0.7), (math.radians(60.0), 0.9), (math.radians(63.0), 1.1)),
    *,
    barrier_max: float = 2e-4,
    min_height: float = 0.05,
    delta0_bounds=(math.radians(45.0), math.radians(66.0)),
    R0_bounds=(0.6, 1.2),
    base: KreslingModule | None = None,
    **options,
) -> OptimizeResult:
    """Smallest compaction ratio ``η = h_c/h_d`` of a bistable module subject to
    ``E_saddle - E_compressed <= barrier_max`` (deployable with little energy),
    ``h_c >= min_height`` and box bounds on ``δ0`` (radians) and ``R0``. Default base: the
    paper's ``n = 8``, ``r_k = 1``. Starts `x0` ``(S, 2)`` as ``(δ0, R0)``; `options` go to
    `optimize`."""
    base = module() if base is None else base
    dtype = jnp.result_type(base.R0)
    args = (jnp.asarray(barrier_max, dtype), jnp.asarray(min_height, dtype))
    return optimize(compaction_fn, x0=x0, bounds=(delta0_bounds, R0_bounds), base=base,
                    params=("delta0", "R0"), args=args, **options)


# --------------------------------------------------------------------------------------------
# 2. Frequency ratio at the deployed state
# --------------------------------------------------------------------------------------------


def frequency_fn(mod: KreslingModule, args):
    """Objective ``-f_off`` (maximise the off-axis frequency) and constraint
    ``(f_ax / f_off) / ratio_max - 1`` at the stress-free state, ``args = ratio_max``
    (`kresling_jax.design.stress_free_frequencies`)."""
    axial, off, _, _ = stress_free_frequencies(mod)
    return -off, jnp.stack([axial / off / args - 1.0])


def frequency_ratio(
    x0=((math.radians(45.0), 0.8), (math.radians(55.0), 1.0), (math.radians(62.0), 1.4)),
    *,
    ratio_max: float = 0.3,
    delta0_bounds=(math.radians(40.0), math.radians(66.0)),
    R0_bounds=(0.6, 1.6),
    base: KreslingModule | None = None,
    **options,
) -> OptimizeResult:
    """Soft to deploy, stiff off-axis: maximise the lowest off-axis frequency of the deployed
    (stress-free) state subject to ``f_axial / f_off_axis <= ratio_max`` and box bounds
    (``δ0`` radians). The zero-stiffness point itself (``f_axial → 0``) sits at
    ``δ0 = π/2 - π/n`` for every ``R0`` (docs/model.md), so it is not an optimisation problem;
    a target ratio is."""
    base = module() if base is None else base
    args = jnp.asarray(ratio_max, jnp.result_type(base.R0))
    return optimize(frequency_fn, x0=x0, bounds=(delta0_bounds, R0_bounds), base=base,
                    params=("delta0", "R0"), args=args, **options)


# --------------------------------------------------------------------------------------------
# 1b. A target snap-through force at the smallest compaction ratio
# --------------------------------------------------------------------------------------------


def snap_through_fn(mod: KreslingModule, args):
    """Objective ``η = h2`` and constraints of `target_snap_through`: the snap-through force
    ``F_st`` (`kresling_jax.continuation.module_snap_through`) within `force_rtol` of the
    target, as two inequalities ``±(F_st / F_t - 1) / force_rtol - 1``, and
    ``1 - h2² / h_min²``, with ``args = (F_t, force_rtol, h_min)``."""
    target, rtol, h_min = args
    _, h2sq = second_stress_free_state(mod)
    miss = (module_snap_through(mod).force / target - 1.0) / rtol
    eta = jnp.sqrt(jnp.maximum(h2sq, 1e-12))
    return eta, jnp.stack([miss - 1.0, -miss - 1.0, 1.0 - h2sq / h_min**2])


def target_snap_through(
    x0=((math.radians(55.0), 0.8), (math.radians(57.0), 1.1), (math.radians(59.0), 1.4)),
    *,
    force: float = 1e-3,
    force_rtol: float = 1e-3,
    min_height: float = 0.05,
    delta0_bounds=(math.radians(45.0), math.radians(66.0)),
    R0_bounds=(0.6, 1.5),
    base: KreslingModule | None = None,
    **options,
) -> OptimizeResult:
    """Smallest compaction ratio ``η = h_c/h_d`` of a bistable module whose snap-through force
    under force control (the first maximum of ``F`` below the stress-free height, ``k_a h0``)
    is `force` to within the relative `force_rtol`, with ``h_c >= min_height`` and box bounds
    on ``δ0`` (radians) and ``R0``. The snap-through force and its gradient come from the
    extended system of the fold and the implicit function theorem (docs/model.md,
    "Differentiable limit loads"). Starts `x0` ``(S, 2)`` as ``(δ0, R0)``; `options` go to
    `optimize`.

    A stronger module (smaller ``δ0``, larger ``R0``) also folds flatter, so the smallest
    ratio for a given force lies where the force constraint meets the ``min_height`` one."""
    check_real("force (snap-through force, k_a h0)", force, low=0.0, low_open=True, scalar=True)
    check_real("force_rtol", force_rtol, low=0.0, high=1.0, low_open=True, high_open=True,
               scalar=True)
    check_real("min_height", min_height, low=0.0, high=1.0, low_open=True, high_open=True,
               scalar=True)
    base = module() if base is None else base
    dtype = jnp.result_type(base.R0)
    args = tuple(jnp.asarray(v, dtype) for v in (force, force_rtol, min_height))
    return optimize(snap_through_fn, x0=x0, bounds=(delta0_bounds, R0_bounds), base=base,
                    params=("delta0", "R0"), args=args, **options)


# --------------------------------------------------------------------------------------------
# 2b. Isolation of a target frequency (docs/model.md, "Frequency response")
# --------------------------------------------------------------------------------------------


def payload_frequencies(mod: KreslingModule, *, damping_scale=1.0, payload_mass=0.0):
    """Lowest axial and off-axis natural frequencies ``(Ω_axial, Ω_off)`` of one module at its
    stress-free state with a payload ``m_p`` on its top panel (`stress_free_system`: closed
    form, differentiable in the design). Angular, rad per time unit."""
    K, _, M = stress_free_system(mod, damping_scale=damping_scale, payload_mass=payload_mass)
    minv = 1.0 / jnp.sqrt(jnp.diag(M))
    A = K * minv[:, None] * minv[None, :]

    def lowest(idx):
        idx = jnp.asarray(idx)
        lam = jnp.linalg.eigvalsh(A[idx][:, idx])[0]
        return jnp.sqrt(jnp.where(lam > 0, lam, 0.0))

    return lowest([2, 3]), lowest([0, 1, 4, 5])


def isolation_fn(mod: KreslingModule, args):
    """Objective ``-Ω_off`` (maximise the lowest off-axis frequency with the payload: lateral
    stiffness) and constraint ``|T(Ω_t)| / T_max - 1`` (the axial transmissibility at the
    target frequency at most ``T_max``) of `isolation_frequency`, with
    ``args = (Ω_t, T_max, damping_scale, payload_mass)``."""
    target, t_max, scale, payload = args
    T = stress_free_transmissibility(mod, target, damping_scale=scale, payload_mass=payload)[0]
    _, off = payload_frequencies(mod, damping_scale=scale, payload_mass=payload)
    return -off, jnp.stack([T / t_max - 1.0])


def isolation_frequency(
    x0=((math.radians(62.0), 1.0), (math.radians(64.0), 1.3), (math.radians(65.0), 0.8)),
    *,
    target_frequency: float = 0.1,
    transmissibility_max: float = 0.5,
    damping_scale: float = 1.0,
    payload_mass: float = 1.0,
    delta0_bounds=(math.radians(40.0), math.radians(66.0)),
    R0_bounds=(0.6, 1.6),
    base: KreslingModule | None = None,
    **options,
) -> OptimizeResult:
    """An isolator for a target frequency: the design (``δ0`` radians, ``R0``) whose axial
    transmissibility from base motion to a payload ``m_p`` on its top panel, at its stress-free
    state, is at most `transmissibility_max` at the angular frequency `target_frequency`
    ``Ω_t`` (`kresling_jax.response.stress_free_transmissibility`, the ``"critical"`` damping
    rule at `damping_scale`), and that is laterally the stiffest (the largest lowest off-axis
    frequency). A softer fold isolates lower frequencies but is softer off-axis too; the
    optimum puts the fold resonance just low enough for ``|T(Ω_t)| = T_max``. The zero-stiffness
    point ``δ0 = π/2 - π/n`` isolates everything but carries nothing, so the upper bound on
    ``δ0`` stays below it. `options` go to `optimize`."""
    for name, v in (("target_frequency", target_frequency),
                    ("transmissibility_max", transmissibility_max)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    for name, v in (("damping_scale", damping_scale), ("payload_mass", payload_mass)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    base = module() if base is None else base
    dtype = jnp.result_type(base.R0)
    args = tuple(jnp.asarray(v, dtype) for v in (target_frequency, transmissibility_max,
                                                 damping_scale, payload_mass))
    return optimize(isolation_fn, x0=x0, bounds=(delta0_bounds, R0_bounds), base=base,
                    params=("delta0", "R0"), args=args, **options)


# --------------------------------------------------------------------------------------------
# 3. Deployment of a chain: threshold compression and the most robust design
# --------------------------------------------------------------------------------------------

DEPLOY_TOL = 0.1


def chain_deployed(mod: KreslingModule, compression, *, num_modules: int = 4, t1=30.0,
                   rtol: float = 1e-7, atol: float = 1e-9) -> Bool[Array, ""]:
    """Whether ``num_modules`` identical modules, each released from rest at height
    `compression`, have all deployed at `t1`: every module height within `DEPLOY_TOL` of 1
    (still ringing inside the extended well counts)."""
    sol = release(mod, compression, num_modules=num_modules, t1=t1, rtol=rtol, atol=atol)
    h = sol.final_module_heights
    return jnp.all(jnp.abs(h - 1.0) < DEPLOY_TOL) & sol.ok


class DeployThreshold(eqx.Module):
    """Smallest initial compression that deploys a chain, per design (``B`` designs).

    `compression` here is the initial **height** fraction; the chain deploys from heights in
    ``[threshold, 1)`` near the threshold, so "smallest compression that deploys" is the lowest
    such height, ``threshold``. **Fields:** `delta0` ``(B,)`` (radians), `R0` ``(B,)``,
    `threshold` ``(B,)``, `width` ``(B,)`` (final bracket), `bracketed` ``(B,)`` (the lower
    end of the bracket failed and the upper end deployed, so the bisection is meaningful).
    """

    delta0: Float[Array, " B"]
    R0: Float[Array, " B"]
    threshold: Float[Array, " B"]
    width: Float[Array, " B"]
    bracketed: Bool[Array, " B"]


@eqx.filter_jit
def _bisect_deploy(base, delta0, R0, lo, hi, num_steps, num_modules, t1):
    def one(d, r):
        mod = eqx.tree_at(lambda m: (m.delta0, m.R0), base, (d, r))
        dep = lambda c: chain_deployed(mod, c, num_modules=num_modules, t1=t1)  # noqa: E731
        ok = ~dep(lo) & dep(hi)

        def body(_, b):
            a, c = b
            mid = 0.5 * (a + c)
            good = dep(mid)
            return jnp.where(good, a, mid), jnp.where(good, mid, c)

        a, c = jax.lax.fori_loop(0, num_steps, body, (lo, hi))
        return c, c - a, ok

    return jax.vmap(one)(delta0, R0)


def deploy_threshold(delta0, R0=0.917, *, base: KreslingModule | None = None,
                     num_modules: int = 4, bracket=(0.05, 0.99), tol: float = 1e-3,
                     t1: float = 30.0) -> DeployThreshold:
    """Smallest initial height fraction from which a chain of ``num_modules`` identical modules
    (`base` with `delta0` [radians] and `R0`, scalars or ``(B,)`` arrays) deploys fully by
    `t1`, by bisection on the compression with the simulation (all designs at once; the
    deployed set is assumed to be an interval above the threshold inside `bracket`).

    **Caveat.** The basin maps show that for bistable designs the deploying compressions form
    alternating stripes, not one interval (`kresling_jax.basins`, notebook 04): the result is a
    deploy/not-deploy boundary inside `bracket` that bisection lands on, not necessarily the
    smallest deploying compression, and it depends on `bracket`. `t1` makes it a "deploys
    within `t1`" criterion (default 30: fast deployment); lightly damped chains can deploy much
    later. Check a threshold against a basin map before relying on it."""
    base = module() if base is None else base
    lo, hi = map(float, bracket)
    if not 0 < lo < hi:
        raise ValueError(f"bracket must satisfy 0 < lo < hi, got {bracket!r}")
    if not tol > 0:
        raise ValueError(f"tol must be > 0, got {tol!r}")
    dtype = jnp.result_type(base.R0)
    d, r = jnp.broadcast_arrays(jnp.atleast_1d(jnp.asarray(delta0, dtype)),
                                jnp.atleast_1d(jnp.asarray(R0, dtype)))
    steps = max(1, math.ceil(math.log2((hi - lo) / tol)))
    # Pad the batch to a power of two (>= 4) and trace the trip count: a few batch sizes and
    # every tolerance share one compilation.
    B = d.shape[0]
    slots = max(4, 1 << (B - 1).bit_length())
    dp = jnp.concatenate([d, jnp.broadcast_to(d[:1], (slots - B,))])
    rp = jnp.concatenate([r, jnp.broadcast_to(r[:1], (slots - B,))])
    thr, width, ok = _bisect_deploy(base, dp, rp, jnp.asarray(lo, dtype), jnp.asarray(hi, dtype),
                                    jnp.asarray(steps), num_modules, jnp.asarray(t1, dtype))
    return DeployThreshold(delta0=d, R0=r, threshold=thr[:B], width=width[:B], bracketed=ok[:B])


class RobustDeployment(eqx.Module):
    """Result of `most_robust_deployment`, one row per starting bracket (``S``).

    **Fields:** `delta0` ``(S,)`` (radians, the optimum), `threshold` ``(S,)`` (its deployment
    threshold height), `history_delta0` ``(K, S)``, `history_threshold` ``(K, S)``
    (per golden-section iteration: the current best), `width` ``(S,)`` (final bracket,
    radians), `converged` ``(S,)`` (bracket below `tol`), `message` (static).
    """

    delta0: Float[Array, " S"]
    threshold: Float[Array, " S"]
    history_delta0: Float[Array, "K S"]
    history_threshold: Float[Array, "K S"]
    width: Float[Array, " S"]
    converged: Bool[Array, " S"]
    message: str = eqx.field(static=True)


_GOLD = (math.sqrt(5.0) - 1.0) / 2.0


def most_robust_deployment(
    brackets=((math.radians(63.0), math.radians(66.0)),
              (math.radians(63.5), math.radians(65.5)),
              (math.radians(64.0), math.radians(66.25))),
    *,
    R0: float = 0.917,
    base: KreslingModule | None = None,
    num_modules: int = 4,
    delta0_tol: float = math.radians(0.02),
    max_iter: int = 40,
    **threshold_options,
) -> RobustDeployment:
    """The twist ``δ0`` (radians; `R0` fixed) whose chain deploys from the widest range of
    initial compressions, i.e. the smallest `deploy_threshold`, by golden-section search from
    every bracket at once.

    The threshold is a basin boundary of the dynamics, discontinuous in the design, so this
    search is derivative-free (it needs the threshold to be unimodal within each bracket);
    gradients of the deployment itself are `kresling_jax.design.deployed_height`.
    `delta0_tol`: final bracket width (radians); `threshold_options` go to `deploy_threshold`
    (``bracket``, ``tol``, ``t1``).
    """
    b = np.asarray(brackets, float)
    if b.ndim != 2 or b.shape[1] != 2 or np.any(b[:, 0] >= b[:, 1]):
        raise ValueError(f"brackets must be (S, 2) pairs with lo < hi, got {b.tolist()}")
    if not delta0_tol > 0:
        raise ValueError(f"delta0_tol must be > 0, got {delta0_tol!r}")

    def thr(d):
        return np.asarray(deploy_threshold(d, R0, base=base, num_modules=num_modules,
                                           **threshold_options).threshold)

    a, c = b[:, 0].copy(), b[:, 1].copy()
    x1, x2 = c - _GOLD * (c - a), a + _GOLD * (c - a)
    f1, f2 = thr(x1), thr(x2)  # two calls of the iterations' batch size: one compilation
    hd, hf = [], []
    for _ in range(max_iter):
        if np.all(c - a <= delta0_tol):
            break
        left = f1 <= f2  # minimum in [a, x2]
        a, c = np.where(left, a, x1), np.where(left, x2, c)
        new = np.where(left, c - _GOLD * (c - a), a + _GOLD * (c - a))
        fn = thr(new)
        x1, x2, f1, f2 = (np.where(left, new, x2), np.where(left, x1, new),
                          np.where(left, fn, f2), np.where(left, f1, fn))
        best = np.where(f1 <= f2, x1, x2)
        hd.append(best)
        hf.append(np.minimum(f1, f2))
    best = np.where(f1 <= f2, x1, x2)
    conv = (c - a) <= delta0_tol
    message = (f"all {len(a)} brackets converged" if np.all(conv) else
               f"{int(np.sum(conv))} of {len(a)} brackets converged in {max_iter} iterations")
    return RobustDeployment(
        delta0=jnp.asarray(best), threshold=jnp.asarray(np.minimum(f1, f2)),
        history_delta0=jnp.asarray(np.array(hd).reshape(-1, len(a))),
        history_threshold=jnp.asarray(np.array(hf).reshape(-1, len(a))),
        width=jnp.asarray(c - a), converged=jnp.asarray(conv), message=message)


# --------------------------------------------------------------------------------------------
# 5. The most compact release that deploys reliably under manufacturing scatter
# --------------------------------------------------------------------------------------------


class ReliableCompaction(eqx.Module):
    """Result of `reliable_compaction` (``M`` release heights).

    **Fields:** `compressions` ``(M,)`` (release heights tried, fractions of the stress-free
    height), `probability` ``(M,)`` and `ci95` ``(M, 2)`` (every module deploys, under the
    scatter), `height` (the lowest release height whose whole 95 % interval lies at or above
    `target`; NaN if none does), `target`, `num_samples` (per height), `model` (static).
    """

    compressions: Float[Array, " M"]
    probability: Float[Array, " M"]
    ci95: Float[Array, "M 2"]
    height: float
    target: float
    num_samples: int
    model: str = eqx.field(static=True)


def reliable_compaction(scatter, *, base: KreslingModule | None = None, num_modules: int = 1,
                        target: float = 0.99, compressions=None, num_samples: int = 400,
                        key=0, **options) -> ReliableCompaction:
    """The most compact release (lowest initial height) of a chain of ``num_modules`` modules
    `base` (default `kresling_jax.module()`) that deploys with probability at least `target`
    under `scatter` (a `kresling_jax.reliability.Scatter`), certified by the interval: the
    lowest height of `compressions` (default 0.05 … 0.95 in steps of 0.05) whose 95 % interval
    (`kresling_jax.reliability.probability_map`, `num_samples` per height, `key`) lies at or
    above `target`. All heights run in one call of the basin engine. The deploying heights form
    stripes (docs/model.md, "Deployment probability"), so every height of the grid is tried,
    not bisected. `options` go to `probability_map` (``model``, ``contact``, ``integrator``, …).

    With ``N`` samples of which all deploy, Wilson's lower bound is ``N / (N + 1.96²)``: a
    target of 0.99 needs ``N >= 381``; fewer samples cannot certify it (a `ValueError`)."""
    from .reliability import probability_map

    if not 0 < target < 1:
        raise ValueError(f"target must be in (0, 1), got {target!r}")
    z2 = 1.959963984540054**2
    if num_samples / (num_samples + z2) < target:
        need = math.ceil(target * z2 / (1 - target))
        raise ValueError(f"num_samples={num_samples} cannot certify target={target:g} (the "
                         f"interval's lower end stays below it even if every sample deploys); "
                         f"use num_samples >= {need}")
    base = module() if base is None else base
    comps = (np.round(np.arange(0.05, 0.95 + 1e-9, 0.05), 10) if compressions is None
             else np.asarray(compressions, float).ravel())
    pm = probability_map("delta0", [float(base.delta0)], comps, scatter, num_samples, key,
                         base=base, num_modules=num_modules, **options)
    P, ci = np.asarray(pm.probability)[0], np.asarray(pm.ci95)[0]
    good = np.flatnonzero(ci[:, 0] >= target)
    height = float(comps[good].min()) if good.size else math.nan
    return ReliableCompaction(compressions=comps, probability=P, ci95=ci, height=height,
                              target=float(target), num_samples=int(num_samples),
                              model=pm.model)
