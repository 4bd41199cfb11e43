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

from .._checks import check_compression, check_delta0
from .._runtime.batching import in_batches
from ..dynamics import axial_to_full
from ..geometry import KreslingModule, module, rest_lengths
from ..rotations import quat_to_matrix
from ..statics import min_energy_twist, stable_states, well_criterion
from ._options import Contact, Kick
from ._solve import _Cells

# Columns of a design row (`design_rows`): the first four enter the statics and the initial
# twists; each cell's damping scale and initial E2 angular velocity ride in the last two.
DESIGN_COLUMNS = ("R0", "delta0", "r_k", "r_c", "damping", "omega2")
# Designs per compiled statics call: fixed, so that every map size shares one program.
_STATICS_BATCH = 8
_INIT_BATCH = 1024  # cells per compiled initial-state call


def design_rows(n_rows: int, dtype=None, *, base: KreslingModule | None = None,
                **columns) -> np.ndarray:
    """Design rows ``(n_rows, len(DESIGN_COLUMNS))``: the input of `basin_cells`, one row per
    design.

    **Arguments:**

    - `n_rows`: number of rows.
    - `dtype`: float dtype (default float64 if ``jax_enable_x64``, else float32).
    - `base`: the `KreslingModule` whose ``R0``, ``delta0`` (radians), ``r_k``, ``r_c`` fill the
      columns not named (default `kresling_jax.module()`); ``damping`` defaults to 1 (the
      paper's critical damping) and ``omega2`` to 0.
    - `columns`: values of columns of `DESIGN_COLUMNS`, each a scalar or ``(n_rows,)``:
      ``R0`` (stress-free heights), ``delta0`` (**radians**), ``r_k``, ``r_c``, ``damping``
      (scale of the critical damping ``ζ = s a0/√n``), ``omega2`` (initial space-frame angular
      velocity of the top panel about E2, radians per time unit; nonzero needs the full model).

    **Returns:** a NumPy array ``(n_rows, 6)`` of `dtype`.
    """
    unknown = set(columns) - set(DESIGN_COLUMNS)
    if unknown:
        raise ValueError(f"design_rows takes the columns {DESIGN_COLUMNS}, got {sorted(unknown)}")
    base = module() if base is None else base
    fill = dict(R0=float(base.R0), delta0=float(base.delta0), r_k=float(base.r_k),
                r_c=float(base.r_c), damping=1.0, omega2=0.0)
    rows = np.zeros((n_rows, len(DESIGN_COLUMNS)), _float_dtype(dtype))
    for k, name in enumerate(DESIGN_COLUMNS):
        rows[:, k] = columns.get(name, fill[name])
    return rows


def grid_designs(base: KreslingModule, damping: float, omega2: float, grid: np.ndarray,
                 params: tuple[str, ...], dtype) -> np.ndarray:
    """Design rows ``(D, 6)`` of a map's grid: `base`, the damping scale `damping` and the
    kick's E2 angular velocity `omega2`, with the columns `params` set to the values of
    `grid` ``(D, len(params))``."""
    designs = design_rows(grid.shape[0], dtype, base=base, damping=float(damping),
                          omega2=float(omega2))
    for k, name in enumerate(params):
        designs[:, DESIGN_COLUMNS.index(name)] = grid[:, k]
    return designs


def _float_dtype(dtype) -> np.dtype:
    if dtype is None:
        dtype = jnp.float64 if jax.config.jax_enable_x64 else jnp.float32
    dtype = np.dtype(dtype)
    if dtype == np.float64 and not jax.config.jax_enable_x64:
        raise ValueError("dtype float64 needs jax.config.update('jax_enable_x64', True)")
    if dtype not in (np.float32, np.float64):
        raise ValueError(f"dtype must be float32 or float64, got {dtype}")
    return dtype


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


def prepare_cells(designs: np.ndarray, compressions: np.ndarray, design_index: np.ndarray, *,
                  n: int, num_modules: int, model: str = "axial", kick: Kick = Kick(),
                  contact: Contact | None = None, share=None, kicks: np.ndarray | None = None,
                  factors: np.ndarray | None = None,
                  statics: dict | None = None) -> tuple[dict, _Cells]:
    """The energy criterion's inputs of every design and the release state of every cell.

    **Arguments:**

    - `designs`: ``(D, 6)`` design rows (`design_rows`; their dtype is the cells' dtype).
    - `compressions`: ``(C,)`` every cell's initial height, a fraction of the stress-free
      height (every module of its chain).
    - `design_index`: ``(C,)`` every cell's row of `designs`, or ``(C, N)`` every module's
      (bottom first; the rows of a cell share ``R0``).
    - `n`: polygon sides. `num_modules`: modules ``N`` of every chain.
    - `model`: ``"axial"`` (states ``(C, N, 4)``) or ``"full"`` (``(C, N, 13)``).
    - `kick`: the top panel's `Kick`, added to the rest state at the minimum-energy twist (its
      E2 angular velocity replaced by the design's ``omega2`` column in the full model).
    - `contact`: a `Contact` raises the barrier by the contact energy at the saddle height
      (every state at that height holds at least ``E_s`` plus it), or None.
    - `share`: None (everything computed here), or ``(compute, exchange)`` for a run of several
      processes: the compiled statics and twists run only where `compute` is true, and
      ``exchange(arrays)`` returns that process's arrays on every process (zeros of the same
      shapes stand in elsewhere). The rest is cheap NumPy, done everywhere: only ``~2``
      numbers per cell travel, and no other process compiles the statics.
    - `kicks`: ``(C, 6)`` every cell's own kick of the top panel (velocity, then space-frame
      angular velocity), added to `kick`; or None.
    - `factors`: ``(C, 4, N, n)`` per-truss stiffness factors of the vertical and the diagonal
      trusses, then damping factors of both (`Chain.k_vertical`'s layout, right-handed), or
      None (all 1). The barrier and the other state's energy of every module are scaled by its
      smallest stiffness factor (docs/model.md, "Outcome and basin criterion").
    - `statics`: the `design_statics` dict of `designs` if known already (then not computed).

    **Returns:** ``(statics, cells)``: a dict of NumPy ``(D,)`` arrays (`design_statics`, with
    the contact in ``e_s``) and the `_Cells` ``(C,)`` (with ``(C, N)`` per-module fields where
    `design_index` is ``(C, N)`` or `factors` are given). The statics and the twists are
    computed in fixed-size compiled batches and, with a compilation cache on, kept as results
    (`kresling_jax._runtime.batching.in_batches`).
    """
    dtype, D = designs.dtype, designs.shape[0]
    C, N = compressions.shape[0], num_modules
    per_module = design_index.ndim == 2 or factors is not None
    if per_module:  # one twist per module
        design_index = np.broadcast_to(design_index.reshape(C, -1), (C, N))
        hs = np.repeat(compressions, N)
    else:
        hs = compressions
    rows = designs[design_index]
    geometry = _geometry(rows).reshape(-1, 4)
    if share is None or share[0]:
        st = (in_batches("design_statics", design_statics, n, _STATICS_BATCH,
                         _geometry(designs)) if statics is None else dict(statics))
        phi, okp = in_batches("basin_twists", _initial_twists, n, _INIT_BATCH, geometry, hs)
    else:  # shapes only (traced, not compiled); the values come from `exchange`
        zeros = lambda s, k: np.zeros((k, *s.shape[1:]), s.dtype)  # noqa: E731
        one = _geometry(designs[:1])
        statics_fn = functools.partial(design_statics, n=n)
        twists = functools.partial(_initial_twists, n=n)
        st = ({k: zeros(v, D) for k, v in jax.eval_shape(statics_fn, one).items()}
              if statics is None else dict(statics))
        phi, okp = (zeros(v, hs.shape[0]) for v in jax.eval_shape(twists, geometry[:1], hs[:1]))
    if share is not None:
        computed = {} if statics is not None else {f"st_{k}": v for k, v in st.items()}
        got = share[1](dict(phi=phi, okp=okp, **computed))
        phi, okp = got["phi"], got["okp"]
        if statics is None:
            st = {k: got[f"st_{k}"] for k in st}
    if per_module:
        return st, _unlike_cells(rows, compressions, phi, okp, st, design_index, n, N, model,
                                 kick, contact, kicks, factors, dtype)
    if contact is not None:
        kc, t0 = contact.stiffness, contact.thickness
        st = dict(st, e_s=st["e_s"] + 0.5 * kc * n * np.maximum(t0 - st["h_s"], 0.0) ** 2)
    y0 = _release_states(rows, hs, phi, num_modules, model, kick, dtype, kicks)
    per_cell = lambda x: np.asarray(x)[design_index]  # noqa: E731
    cells = _Cells(
        R0=rows[:, 0], delta0=rows[:, 1], r_k=rows[:, 2], r_c=rows[:, 3], damping=rows[:, 4],
        a0=per_cell(st["a0"]), b0=per_cell(st["b0"]),
        zeta=(rows[:, 4] * per_cell(st["a0"]) / math.sqrt(n)).astype(dtype),
        h_s=per_cell(st["h_s"]), e_s=per_cell(st["e_s"]), e_o=per_cell(st["e_o"]),
        ext_above=per_cell(st["ext_above"]), y0=y0, ok=per_cell(st["ok"]) & np.asarray(okp),
    )
    return st, cells


def _unlike_cells(rows, hs, phi, okp, st, index, n, N, model, kick, contact, kicks, factors,
                  dtype) -> _Cells:
    """The `_Cells` of chains of unlike modules: every module's design row `rows` ``(C, N, 6)``
    (statics `st` of the rows `index` ``(C, N)``), minimum-energy twists `phi` ``(C·N,)``,
    per-truss `factors` ``(C, 4, N, n)`` or None."""
    C = hs.shape[0]
    of = lambda x: np.asarray(x)[index]  # noqa: E731  (C, N)
    scale = np.ones((C, N), dtype)
    fields = {}
    if factors is not None:
        f = np.asarray(factors, dtype)
        scale = np.minimum(f[:, 0].min(-1), f[:, 1].min(-1))  # weakest truss of each module
        if model == "axial":  # one factor per family and module
            fields = dict(zip(("k_a", "k_b", "c_a", "c_b"), (f[:, k, :, 0] for k in range(4))))
        else:
            fields = dict(zip(("k_a", "k_b", "c_a", "c_b"),
                              (np.swapaxes(f[:, k], 1, 2) for k in range(4))))
    e_s = scale * of(st["e_s"])
    if contact is not None:
        kc, t0 = contact.stiffness, contact.thickness
        e_s = e_s + 0.5 * kc * n * np.maximum(t0 - of(st["h_s"]), 0.0) ** 2
    phi = np.asarray(phi).reshape(C, N)
    y0 = _release_states(rows[:, -1], hs, phi, N, model, kick, dtype, kicks)
    a0 = of(st["a0"])
    ok = np.all(of(st["ok"]) & np.asarray(okp).reshape(C, N), axis=1)
    return _Cells(
        R0=rows[:, 0, 0], delta0=rows[..., 1], r_k=rows[..., 2], r_c=rows[..., 3],
        damping=rows[..., 4], a0=a0, b0=of(st["b0"]),
        zeta=(rows[..., 4] * a0 / math.sqrt(n)).astype(dtype), h_s=of(st["h_s"]),
        e_s=e_s.astype(dtype), e_o=(scale * of(st["e_o"])).astype(dtype),
        ext_above=of(st["ext_above"]), y0=y0, ok=ok, **fields)


def _release_states(rows, hs, phi, N: int, model: str, kick: Kick, dtype,
                    kicks=None) -> np.ndarray:
    """Cells ``(C, N, S)`` at rest at heights `hs` and twists `phi` (``(C,)`` every module, or
    ``(C, N)`` each module's), plus the kick of the top panel (its E2 angular velocity from the
    rows' ``omega2`` column in the full model) and every cell's own `kicks` ``(C, 6)``."""
    k = np.arange(1, N + 1, dtype=dtype)
    z = hs[:, None] * k
    g = phi[:, None] * k if phi.ndim == 1 else np.cumsum(phi, axis=1)
    zd, gd = np.zeros_like(z), np.zeros_like(z)
    zd[:, -1], gd[:, -1] = kick.velocity[2], kick.omega[2]
    C = rows.shape[0]
    extra = np.zeros((C, 6), dtype) if kicks is None else np.asarray(kicks, dtype)
    if kicks is not None:
        zd[:, -1] += extra[:, 2]
        gd[:, -1] += extra[:, 5]
    y0 = np.stack([z, g, zd, gd], -1).astype(dtype)
    if model == "full":
        y0 = np.array(jax.vmap(axial_to_full)(y0))
        om = np.stack([np.full(C, kick.omega[0]), rows[:, 5], np.full(C, kick.omega[2])], -1)
        R = np.asarray(quat_to_matrix(jnp.asarray(y0[:, -1, 3:7])))
        y0[:, -1, 7:9] = kick.velocity[:2]
        if kicks is not None:
            om = om + extra[:, 3:]
            y0[:, -1, 7:9] += extra[:, :2]
        y0[:, -1, 10:13] = np.einsum("cba,cb->ca", R, om)  # body frame: Rᵀ ω
        y0 = y0.astype(dtype)
    return y0


def _check_values(name, values, dtype):
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or arr.shape[0] < 1:
        raise ValueError(f"{name} must be a non-empty 1-D sequence, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr.astype(dtype)


def _check_param_values(name, param, arr):
    if param in ("R0", "r_k") and np.any(arr <= 0):
        raise ValueError(f"{name} for {param} must be > 0, got {arr}")
    if param == "damping" and np.any(arr < 0):
        raise ValueError(f"{name} for damping must be >= 0, got {arr}")


def _check_designs(designs, compressions, design_index, n: int,
                   num_modules: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`basin_cells`'s rows checked (docs/model.md, "Allowed ranges"): designs ``(D, 6)``
    finite with ``R0 > 0``, ``δ0`` in ``[0, π - 2π/n)``, ``r_k > 0``, ``r_c >= 0``,
    ``damping >= 0``; compressions ``(C,)`` in ``(0, 2]``; a design index ``(C,)`` (or
    ``(C, N)``: every module's, with one ``R0`` per cell) of integers in ``[0, D)`` (None:
    ``D = C``, cell ``i`` of design ``i``)."""
    designs = np.asarray(designs)
    if designs.ndim != 2 or designs.shape[1] != len(DESIGN_COLUMNS) or designs.shape[0] < 1:
        raise ValueError(f"designs must be design rows (D, {len(DESIGN_COLUMNS)}) with the "
                         f"columns {DESIGN_COLUMNS} (design_rows), got shape {designs.shape}")
    if designs.dtype not in (np.float32, np.float64):
        raise ValueError(f"designs must be float32 or float64 rows, got {designs.dtype}")
    if not np.all(np.isfinite(designs)):
        raise ValueError("designs must be finite")
    for name, strict in (("R0", True), ("r_k", True), ("r_c", False), ("damping", False)):
        col = designs[:, DESIGN_COLUMNS.index(name)]
        if np.any(col <= 0) if strict else np.any(col < 0):
            raise ValueError(f"designs column {name} must be {'> 0' if strict else '>= 0'}, "
                             f"got {col}")
    check_delta0("designs column delta0", designs[:, DESIGN_COLUMNS.index("delta0")], n)
    comps = _check_values("compressions", compressions, designs.dtype)
    check_compression("compressions", comps)
    if design_index is None:
        if designs.shape[0] != comps.shape[0]:
            raise ValueError(f"without design_index, designs ({designs.shape[0]} rows) and "
                             f"compressions ({comps.shape[0]}) must have one row per cell")
        design_index = np.arange(comps.shape[0])
    index = np.asarray(design_index)
    C, N = comps.shape[0], num_modules
    if (index.shape not in (comps.shape, (C, N)) or not np.issubdtype(index.dtype, np.integer)
            or np.any(index < 0) or np.any(index >= designs.shape[0])):
        raise ValueError(f"design_index must be {C} integers in [0, {designs.shape[0]}) (a row "
                         f"of designs per cell), or ({C}, {N}) of them (a row per module), got "
                         f"shape {index.shape}: {design_index!r}")
    if index.ndim == 2:
        R0 = designs[index, DESIGN_COLUMNS.index("R0")]
        if np.any(R0 != R0[:, :1]):
            raise ValueError("design_index: the modules of a cell must share R0 (neighbours "
                             "share a panel); rows of one cell have different R0")
    return designs, comps, index.astype(np.int64)


def check_cell_extras(kicks, factors, C: int, N: int, n: int, dtype) -> tuple:
    """`basin_cells`'s per-cell `kicks` ``(C, 6)`` (finite) and truss `factors`
    ``(C, 4, N, n)`` (stiffness factors > 0, damping factors >= 0, finite), as arrays of
    `dtype` (None stays None)."""
    if kicks is not None:
        kicks = np.asarray(kicks, dtype)
        if kicks.shape != (C, 6) or not np.all(np.isfinite(kicks)):
            raise ValueError(f"kicks must be finite ({C}, 6): every cell's top-panel velocity "
                             f"and angular velocity, got shape {kicks.shape}")
    if factors is not None:
        factors = np.asarray(factors, dtype)
        if factors.shape != (C, 4, N, n) or not np.all(np.isfinite(factors)):
            raise ValueError(f"truss_factors must be finite ({C}, 4, {N}, {n}) (stiffness of "
                             f"vertical, diagonal trusses, damping of both), got shape "
                             f"{factors.shape}")
        if np.any(factors[:, :2] <= 0) or np.any(factors[:, 2:] < 0):
            raise ValueError("truss_factors: stiffness factors must be > 0 and damping factors "
                             ">= 0")
    return kicks, factors
