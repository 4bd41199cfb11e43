"""Designs, statics and initial states of a map's cells: the energy criterion's inputs of every
design (`kresling_jax.statics.stable_states`, `kresling_jax.statics.well_criterion`) and every
cell's release state (rest at its minimum-energy twist, plus the kick), in fixed-size compiled
batches; and the checks of the map's arguments."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from .._runtime.batching import in_batches
from ..dynamics import axial_to_full
from ..geometry import KreslingModule, rest_lengths
from ..rotations import quat_to_matrix
from ..statics import min_energy_twist, stable_states, well_criterion
from ._solve import _Cells

# Columns of a design row (`design_rows`): the first four enter the statics and the initial
# twists; each cell's damping scale and initial E2 angular velocity ride in the last two.
DESIGN_COLUMNS = ("R0", "delta0", "r_k", "r_c", "damping", "omega2")
# Designs per compiled statics call: fixed, so that every map size shares one program.
_STATICS_BATCH = 8
_INIT_BATCH = 1024  # cells per compiled initial-state call


def design_rows(n_rows: int, dtype, **columns) -> np.ndarray:
    """Design rows ``(n_rows, len(DESIGN_COLUMNS))`` of `dtype`: each column named in
    `columns` set to its value (a scalar or ``(n_rows,)``; ``delta0`` in radians), the others
    zero."""
    rows = np.zeros((n_rows, len(DESIGN_COLUMNS)), dtype)
    for name, value in columns.items():
        rows[:, DESIGN_COLUMNS.index(name)] = value
    return rows


def _geometry(rows: np.ndarray) -> np.ndarray:
    """The columns ``(R0, delta0, r_k, r_c)`` of design rows that enter the statics and the
    initial twists: rows differing in damping or kick share a program's input."""
    return rows[..., :4]


@functools.partial(jax.jit, static_argnums=1)
def design_statics(designs, n: int):
    """Criterion inputs of designs ``(D, 4)`` (`_geometry` columns, ``delta0`` in radians) with
    `n` polygon sides: a dict of ``(D,)`` arrays ``h_s``, ``e_s``, ``e_o``, ``ext_above``,
    ``ok`` (the `WellCriterion` fields), ``region``, ``other_height`` (`StableStates`) and the
    rest lengths ``a0``, ``b0``."""

    def one(d):
        mod = KreslingModule(n=n, R0=d[0], delta0=d[1], r_k=d[2], r_c=d[3])
        st = stable_states(mod)
        wc = well_criterion(mod, st)
        a0, b0 = rest_lengths(n, d[0], d[1])
        return dict(h_s=wc.saddle_height, e_s=wc.barrier, e_o=wc.other_energy,
                    ext_above=wc.extended_above, ok=wc.ok, region=st.region, a0=a0, b0=b0,
                    other_height=st.other_height)

    # One design after another (`jax.lax.map`), not `jax.vmap`: batching the statics' root
    # finds (while loops under a custom JVP) is most of their tracing, and the designs of a
    # batch gain nothing from running in lockstep.
    return jax.lax.map(one, designs)


@functools.partial(jax.jit, static_argnums=2)
def _initial_twists(designs, comps, n: int):
    """Minimum-energy twist (radians) and its flag of cells ``(C, 4)`` (`_geometry` columns)
    at heights ``(C,)``."""

    def one(d, c):
        return min_energy_twist(KreslingModule(n=n, R0=d[0], delta0=d[1], r_k=d[2], r_c=d[3]), c)

    return jax.vmap(one)(designs, comps)


def _prepare(base: KreslingModule, damping0, grid, params, comps, N: int, dtype, *,
             model: str = "axial", kick_velocity=(0.0, 0.0, 0.0), kick_omega=(0.0, 0.0, 0.0),
             contact=None, share=None):
    """Design statics ``(D,)`` (dict of NumPy arrays) and the `_Cells` ``(D*M,)`` of the map
    (cells design-major, compression-minor). `grid` ``(D, P)`` holds the values of `params`.

    The top panel's initial velocity `kick_velocity` and space-frame angular velocity
    `kick_omega` (its E2 component replaced by the cell's ``omega2`` when that is a parameter)
    are added to the rest state; ``model="full"`` gives 13-entry states. `contact`
    ``(k_c, t0)`` raises the barrier by the contact energy at the saddle height (every state
    at that height holds at least ``E_s`` plus it).

    `share`: None (everything computed here), or ``(compute, exchange)`` for a run of several
    processes: the compiled statics and twists run only where `compute` is true, and
    ``exchange(arrays)`` returns that process's arrays on every process (zeros of the same
    shapes stand in elsewhere). The rest is cheap NumPy, done everywhere: only ``~2`` numbers
    per cell travel, and no other process compiles the statics."""
    D, M = grid.shape[0], comps.shape[0]
    designs = design_rows(
        D, dtype, R0=float(base.R0), delta0=float(base.delta0), r_k=float(base.r_k),
        r_c=float(base.r_c), damping=float(damping0), omega2=float(kick_omega[1]))
    for k, name in enumerate(params):
        designs[:, DESIGN_COLUMNS.index(name)] = grid[:, k]
    rows = np.repeat(designs, M, axis=0)
    hs = np.tile(comps, D)
    geometry = _geometry(rows)
    if share is None or share[0]:
        st = in_batches("design_statics", design_statics, base.n, _STATICS_BATCH,
                        _geometry(designs))
        phi, okp = in_batches("basin_twists", _initial_twists, base.n, _INIT_BATCH, geometry, hs)
    else:  # shapes only (traced, not compiled); the values come from `exchange`
        zeros = lambda s, n: np.zeros((n, *s.shape[1:]), s.dtype)  # noqa: E731
        one = _geometry(designs[:1])
        statics = functools.partial(design_statics, n=base.n)
        twists = functools.partial(_initial_twists, n=base.n)
        st = {k: zeros(v, D) for k, v in jax.eval_shape(statics, one).items()}
        phi, okp = (zeros(v, D * M) for v in jax.eval_shape(twists, geometry[:1], hs[:1]))
    if share is not None:
        got = share[1](dict(phi=phi, okp=okp, **{f"st_{k}": v for k, v in st.items()}))
        phi, okp = got["phi"], got["okp"]
        st = {k: got[f"st_{k}"] for k in st}
    if contact is not None:
        kc, t0 = contact
        st = dict(st, e_s=st["e_s"] + 0.5 * kc * base.n * np.maximum(t0 - st["h_s"], 0.0) ** 2)
    k = np.arange(1, N + 1, dtype=dtype)
    z, g = hs[:, None] * k, phi[:, None] * k
    zd, gd = np.zeros_like(z), np.zeros_like(z)
    zd[:, -1], gd[:, -1] = kick_velocity[2], kick_omega[2]
    y0 = np.stack([z, g, zd, gd], -1).astype(dtype)
    if model == "full":
        y0 = np.array(jax.vmap(axial_to_full)(y0))
        om = np.stack([np.full(D * M, kick_omega[0]), rows[:, 5], np.full(D * M, kick_omega[2])],
                      -1)
        R = np.asarray(quat_to_matrix(jnp.asarray(y0[:, -1, 3:7])))
        y0[:, -1, 7:9] = kick_velocity[:2]
        y0[:, -1, 10:13] = np.einsum("cba,cb->ca", R, om)  # body frame: Rᵀ ω
        y0 = y0.astype(dtype)
    rep = lambda x: np.repeat(np.asarray(x), M)  # noqa: E731
    cells = _Cells(
        R0=rows[:, 0], delta0=rows[:, 1], r_k=rows[:, 2], r_c=rows[:, 3], damping=rows[:, 4],
        a0=rep(st["a0"]), b0=rep(st["b0"]),
        zeta=(rows[:, 4] * rep(st["a0"]) / math.sqrt(base.n)).astype(dtype),
        h_s=rep(st["h_s"]), e_s=rep(st["e_s"]), e_o=rep(st["e_o"]),
        ext_above=rep(st["ext_above"]), y0=y0, ok=rep(st["ok"]) & np.asarray(okp),
    )
    return st, cells


def _check_values(name, values, dtype):
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or arr.shape[0] < 1:
        raise ValueError(f"{name} must be a non-empty 1-D sequence, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr.astype(dtype)


def _check_vector(name, v):
    arr = np.asarray(v, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be 3 finite numbers (E1, E2, E3 components), got {v!r}")
    return tuple(float(x) for x in arr)


def _check_param_values(name, param, arr):
    if param in ("R0", "r_k") and np.any(arr <= 0):
        raise ValueError(f"{name} for {param} must be > 0, got {arr}")
    if param == "damping" and np.any(arr < 0):
        raise ValueError(f"{name} for damping must be >= 0, got {arr}")
