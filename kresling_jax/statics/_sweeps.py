"""One-parameter design sweeps: stable states (`stability_sweep`), region boundaries
(`region_boundaries`) and energy maps (`energy_map`), each one vmapped, jitted computation."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._checks import is_traced
from .._format import (
    concrete,
    pretty_repr,
    safe,
)
from .._types import Array, Float, Int
from ..geometry import KreslingModule
from ._path import DEFAULT_TWIST_GRID, energy_path
from ._states import (
    DEFAULT_HEIGHT_GRID,
    DESIGN_PARAMS,
    StableStates,
    _region_names,
    stable_states,
)


def with_design(base: KreslingModule, param: str, value) -> KreslingModule:
    """`base` with its design parameter `param` (``"delta0"`` in radians, or ``"R0"``) set to
    `value` (a scalar; traced values allowed)."""
    if param not in DESIGN_PARAMS:
        raise ValueError(f"param must be one of {DESIGN_PARAMS}, got {param!r}")
    value = jnp.asarray(value, dtype=jnp.result_type(getattr(base, param)))
    return eqx.tree_at(lambda m: getattr(m, param), base, value)


def _check_values(values, dtype, param: str | None = None) -> Float[Array, " B"]:
    values = jnp.asarray(values, dtype=dtype)
    if values.ndim != 1 or values.shape[0] < 1:
        raise ValueError(f"values must be a non-empty 1-D array, got shape {values.shape}")
    if not is_traced(values):
        if not bool(jnp.all(jnp.isfinite(values))):
            raise ValueError(f"values must be finite, got {values}")
        # A radius <= 0 is no design (the energy is even in R0, so it would pass for one).
        if param == "R0" and not bool(jnp.all(values > 0)):
            raise ValueError(f"values for R0 must be > 0, got {values}")
    return values


def _set_design(base: KreslingModule, which, value) -> KreslingModule:
    # `which` is traced (0: δ0, 1: R0) so that sweeps over either parameter share one
    # compilation.
    delta0 = jnp.where(which == 0, value, base.delta0)
    R0 = jnp.where(which == 1, value, base.R0)
    return eqx.tree_at(lambda m: (m.delta0, m.R0), base, (delta0, R0))


@eqx.filter_jit
def _sweep_program(base, which, values, num_heights, num_grid):
    return jax.vmap(
        lambda v: stable_states(_set_design(base, which, v), num_heights=num_heights,
                                num_grid=num_grid)
    )(values)


def stability_sweep(
    param: str,
    values: Float[Array, " B"],
    base: KreslingModule,
    *,
    num_heights: int = DEFAULT_HEIGHT_GRID,
    num_grid: int = DEFAULT_TWIST_GRID,
) -> StableStates:
    """`stable_states` of the designs ``base`` with `param` (``"delta0"``, radians, or
    ``"R0"``) set to each of `values`, as one jitted, vmapped computation.

    **Returns:** a `StableStates` whose fields have shape ``(B,)``.
    """
    if param not in DESIGN_PARAMS:
        raise ValueError(f"param must be one of {DESIGN_PARAMS}, got {param!r}")
    values = _check_values(values, jnp.result_type(getattr(base, param)), param)
    return _sweep_program(base, jnp.asarray(DESIGN_PARAMS.index(param)), values, num_heights,
                          num_grid)


class RegionBoundaries(eqx.Module):
    """Boundaries between regions along a one-parameter sweep (``K`` of them, concrete).

    **Fields:** `value` ``(K,)`` (design parameter at the boundary, radians for ``delta0``),
    `from_region`, `to_region` ``(K,)`` (1..4 of the sweep values below and above it), `width`
    ``(K,)`` (final bracket, an error bound on `value`). `value` is where the region first
    stops being `from_region` (at ``δ0 = π/2 - π/n`` the III/IV boundary passes through the
    degenerate, single-state merger point).
    """

    value: Float[Array, " K"]
    from_region: Int[Array, " K"]
    to_region: Int[Array, " K"]
    width: Float[Array, " K"]

    def __repr__(self) -> str:
        return _repr_region_boundaries(self)


def _merge_at_merger(lo, hi, r_lo, r_hi, n: int):
    """One III/IV boundary at the merger point ``δ* = π/2 - π/n`` instead of two around it.

    At ``δ*`` the closed-form second stress-free state reaches ``p3 = 1`` for every ``R0`` and
    ``r_k``: regions III and IV meet there, with one degenerate (zero-stiffness) state at the
    point itself. Within a few thousandths of a degree of it the second state is closer to
    ``p3 = 1`` than the height grid resolves, so the sweep sees region I in a sliver around
    ``δ*``; a III→I→IV (or IV→I→III) pair of boundaries around ``δ*`` is that sliver, and it is
    replaced by one boundary at ``δ*`` exactly (width 0)."""
    merger = math.pi / 2 - math.pi / n
    keep = np.ones(lo.size, bool)
    lo, hi, r_lo, r_hi = lo.copy(), hi.copy(), r_lo.copy(), r_hi.copy()
    for k in range(lo.size - 1):
        pair = {int(r_lo[k]), int(r_hi[k + 1])}
        sliver = (int(r_hi[k]) == 1 and int(r_lo[k + 1]) == 1 and pair == {3, 4}
                  and min(lo[k], hi[k]) - 1e-3 <= merger <= max(lo[k + 1], hi[k + 1]) + 1e-3
                  and abs(0.5 * (lo[k + 1] + hi[k + 1] - lo[k] - hi[k])) < math.radians(0.1))
        if keep[k] and sliver:
            lo[k] = hi[k] = merger
            r_hi[k] = r_hi[k + 1]
            keep[k + 1] = False
    return lo[keep], hi[keep], r_lo[keep], r_hi[keep]


def region_boundaries(
    param: str,
    values: Float[Array, " B"],
    base: KreslingModule,
    *,
    sweep: StableStates | None = None,
    tol: float | None = None,
    num_heights: int = DEFAULT_HEIGHT_GRID,
    num_grid: int = DEFAULT_TWIST_GRID,
) -> RegionBoundaries:
    """Region boundaries along a sweep, each located by bisection on the design parameter
    between the two neighbouring `values` whose regions differ.

    All brackets are refined together, and each step re-uses the sweep's own compiled batch:
    with ``B`` values and ``K`` brackets, one step classifies ``B // K`` interior points per
    bracket (multisection: bisection with ``B // K + 1`` sub-intervals), so a step shrinks every
    bracket by that factor and nothing new is compiled.

    **Arguments:** as `stability_sweep`; `sweep` reuses its result; `tol` is the final bracket
    width (default ``0.01°`` in radians for ``delta0``, ``0.001`` for ``R0``).

    **Returns:** a `RegionBoundaries` (concrete arrays; not jittable, the number of boundaries
    is data-dependent).
    """
    if param not in DESIGN_PARAMS:
        raise ValueError(f"param must be one of {DESIGN_PARAMS}, got {param!r}")
    dtype = jnp.result_type(getattr(base, param))
    values = _check_values(values, dtype, param)
    if tol is None:
        tol = math.radians(0.01) if param == "delta0" else 1e-3
    if not tol > 0:
        raise ValueError(f"tol must be > 0, got {tol}")
    which = jnp.asarray(DESIGN_PARAMS.index(param))
    if sweep is None:
        sweep = _sweep_program(base, which, values, num_heights, num_grid)
    regions = np.asarray(sweep.region)
    if regions.shape != values.shape:
        raise ValueError(f"sweep holds {regions.shape} designs for values of shape "
                         f"{values.shape}")
    vals = np.asarray(values)
    idx = np.nonzero(regions[:-1] != regions[1:])[0]
    if idx.size == 0:
        empty = jnp.zeros((0,), dtype)
        return RegionBoundaries(empty, empty.astype(jnp.int32), empty.astype(jnp.int32), empty)
    B, K = vals.size, idx.size
    per = B // K
    frac = np.arange(1, per + 1) / (per + 1)
    lo, hi = vals[idx].astype(float), vals[idx + 1].astype(float)
    r_lo, r_hi = regions[idx], regions[idx + 1]
    rows = np.arange(K)
    for _ in range(64):
        if np.max(np.abs(hi - lo)) <= tol:
            break
        pts = lo[:, None] + (hi - lo)[:, None] * frac[None, :]  # (K, per)
        batch = np.concatenate([pts.ravel(), np.full(B - K * per, pts[-1, -1])])
        reg = np.asarray(_sweep_program(base, which, jnp.asarray(batch, dtype), num_heights,
                                        num_grid).region)[: K * per].reshape(K, per)
        changed = reg != r_lo[:, None]
        j = np.argmax(changed, axis=1)
        found = changed[rows, j]
        new_hi = np.where(found, pts[rows, j], hi)
        new_lo = np.where(found, np.where(j > 0, pts[rows, np.maximum(j - 1, 0)], lo),
                          pts[:, -1])
        lo, hi = new_lo, new_hi
    if param == "delta0":
        lo, hi, r_lo, r_hi = _merge_at_merger(lo, hi, r_lo, r_hi, base.n)
    return RegionBoundaries(
        value=jnp.asarray(0.5 * (lo + hi), dtype),
        from_region=jnp.asarray(r_lo, jnp.int32),
        to_region=jnp.asarray(r_hi, jnp.int32),
        width=jnp.asarray(np.abs(hi - lo), dtype),
    )


@eqx.filter_jit
def _energy_map_program(base, which, values, heights, num_grid):
    return jax.vmap(
        lambda v: energy_path(_set_design(base, which, v), heights, num_grid=num_grid).energy
    )(values)


def energy_map(
    param: str,
    values: Float[Array, " B"],
    base: KreslingModule,
    heights: Float[Array, " H"],
    *,
    num_grid: int = DEFAULT_TWIST_GRID,
) -> Float[Array, "B H"]:
    """Energy ``E(p3)`` along the minimum-energy path for every design of a sweep of `param`
    (``"delta0"`` radians, or ``"R0"``) at the given heights: ``(B, H)`` (docs/model.md, "The
    paper's scenes", scene 2)."""
    if param not in DESIGN_PARAMS:
        raise ValueError(f"param must be one of {DESIGN_PARAMS}, got {param!r}")
    values = _check_values(values, jnp.result_type(getattr(base, param)), param)
    heights = _check_values(heights, values.dtype)
    return _energy_map_program(base, jnp.asarray(DESIGN_PARAMS.index(param)), values, heights,
                               num_grid)


# Readable summaries (`__repr__` of the result classes above)


def _repr_region_boundaries(b) -> str:
    fields = [("value", "rad if delta0 was swept, h0 if R0", lambda: b.value),
              ("value in degrees", "deg (if delta0 was swept)",
               lambda: np.round(np.degrees(concrete(b.value)), 4) + 0.0),
              ("from_region", None, lambda: _region_names(b.from_region)),
              ("to_region", None, lambda: _region_names(b.to_region)),
              ("width", "(bracket: error bound on value, same unit)")]
    n = safe(lambda: str(int(np.shape(b.value)[0])), "?")
    return pretty_repr(b, fields, title=f"RegionBoundaries ({n} boundaries)")
