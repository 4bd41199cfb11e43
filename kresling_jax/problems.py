"""Worked design problems (issue 5), each a function returning an `OptimizeResult` (or, for the
deployment threshold, a `DeployThreshold`). Angles in **radians**; see `kresling_jax.optimize`.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._types import Array, Bool, Float
from .design import release, stable_states
from .geometry import KreslingModule, module
from .modes import lowest_frequencies, module_modes
from .optimize import OptimizeResult, optimize

# --------------------------------------------------------------------------------------------
# 1. Maximum compaction
# --------------------------------------------------------------------------------------------


def compaction_fn(mod: KreslingModule, args):
    """Objective ``η`` and constraints of `max_compaction`: ``barrier_deploy / B_max - 1``,
    ``1 - h_c / h_min`` (a symmetric-bistable compressed state of height at least ``h_min``,
    which excludes region II's flat state and region I) with ``args = (B_max, h_min)``."""
    b_max, h_min = args
    s = stable_states(mod)
    g = jnp.stack([s.barrier_deploy / b_max - 1.0, 1.0 - s.other_height / h_min])
    return s.compaction_ratio, g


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
    ``(f_ax / f_off) / ratio_max - 1`` at the stress-free state, ``args = ratio_max``."""
    h = jnp.ones((), jnp.result_type(mod.R0))
    axial, off = lowest_frequencies(module_modes(mod, h, mod.chirality * mod.delta0))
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
    ``δ0 = π/2 - π/n`` for every ``R0`` (MODEL.md), so it is not an optimisation problem;
    a target ratio is."""
    base = module() if base is None else base
    args = jnp.asarray(ratio_max, jnp.result_type(base.R0))
    return optimize(frequency_fn, x0=x0, bounds=(delta0_bounds, R0_bounds), base=base,
                    params=("delta0", "R0"), args=args, **options)
