"""`basin_map` (a grid of designs × initial compressions) and `basin_cells` (cells of any design
rows): their arguments, their cells (`_designs.prepare_cells`), the chunk loop
(`_chunks.solve_cells`) and their results."""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

import equinox as eqx
import numpy as np

from .._checks import check_compression, check_delta0, check_grid, check_sides
from ..geometry import KreslingModule, module
from ._chunks import _Solved, solve_cells
from ._designs import (
    _check_designs,
    _check_param_values,
    _check_values,
    _float_dtype,
    check_cell_extras,
    grid_designs,
    prepare_cells,
)
from ._options import Contact, Integrator, Kick, Pool, Storage, _count, _scalar, _with_flat
from ._result import BasinCells, BasinMap, save

BASIN_PARAMS = ("delta0", "R0", "r_k", "damping", "omega2")
BASIN_MODELS = ("auto", "axial", "full")
_OFF = Contact(stiffness=0.0)  # the panel contact of a map without one


def basin_map(
    param: str,
    values: Sequence[float],
    compressions: Sequence[float],
    *,
    base: KreslingModule | None = None,
    param2: str | None = None,
    values2: Sequence[float] | None = None,
    num_modules: int = 1,
    damping_scale: float = 1.0,
    model: str = "auto",
    kick: Kick = Kick(),
    contact: Contact | None = None,
    integrator: Integrator = Integrator(),
    pool: Pool = Pool(),
    storage: Storage = Storage(),
    dtype=None,
    **deprecated,
) -> BasinMap:
    """Compute a basin-of-attraction map: every cell of a grid of designs × initial
    compressions released from rest and labelled by the energy criterion (docs/model.md,
    "Outcome and basin criterion" and "Basin maps").

    **Arguments:**

    - `param`: parameter of the first axis (`BASIN_PARAMS`): ``"delta0"`` (**radians**),
      ``"R0"``, ``"r_k"``, ``"damping"`` (scale of the critical damping ``ζ = s a0/√n``) or
      ``"omega2"`` (initial space-frame angular velocity of the top panel about E2, radians per
      time unit: an off-axis kick, full model; it replaces the E2 component of ``kick.omega``).
    - `values`: ``(K,)`` its values. `compressions`: ``(M,)`` initial heights, fractions of the
      stress-free height, in ``(0, 2]`` (docs/model.md, "Allowed ranges").
    - `base`: the design the parameters vary around (default `kresling_jax.module()`: ``n = 8``,
      ``R0 = 0.917``, ``δ0 = 55°``, ``r_k = r_c = 1``; chirality is irrelevant to the labels, the
      map is computed right-handed). `param2`, `values2`: optional second design axis.
    - `num_modules`: modules ``N`` of the chain (all alike, all at the same compression).
    - `damping_scale`: damping scale of every cell, ``>= 0`` (default 1: the paper's critical
      value) where ``"damping"`` is not a parameter.
    - `model`: ``"auto"`` (default: ``"axial"`` for axisymmetric cells, ``"full"`` with an
      off-axis kick), ``"axial"`` or ``"full"`` (6-DOF, same initial state; slower).
    - `kick`: the top panel's initial velocity and angular velocity, a `Kick` (default none).
    - `contact`: panel contact, a `Contact`, or None (default: off, the bare truss model).
    - `integrator`: solver, tolerances, first horizon ``t1``, cap ``t_max`` of the adaptive
      horizon and step budget, an `Integrator` (default ``Integrator()``: Tsit5, ``rtol =
      1e-6``, ``atol = 1e-8``, ``t1 = 1000``, ``t_max = 3e5``).
    - `pool`: chunk size, lane pool and devices, a `Pool` (default ``Pool()``).
    - `storage`: output directory (chunks written as they finish, a rerun resumes; the finished
      map saved as ``basin.npz``) and progress report, a `Storage` (default: nothing written).
    - `dtype`: float dtype (default float64 if ``jax_enable_x64``, else float32).
    - The flat keywords of the previous release (``rtol=``, ``t1=``, ``kick_velocity=``,
      ``contact_stiffness=``, ``chunk_size=``, ``pool="single"``, ``out_dir=``, ...) still work
      for this release, each with a `DeprecationWarning` naming its group and field.

    The model, solver, chain size, dtype, pool width and strategy, chunk shape and whether
    contact is on select the compiled pool; tolerances, horizons, step budget and contact
    parameters are traced arguments (a new value reuses the program). A map's chunks do not
    depend on the pool strategy, the devices or the processes, so it resumes on any of them.

    **Returns:** a `BasinMap` (the same one on every process).
    """
    opts = _with_flat("basin_map", dict(kick=kick, contact=contact, integrator=integrator,
                                        pool=pool, storage=storage), deprecated)
    _check_groups(opts)
    kick, integrator = opts["kick"], opts["integrator"]
    contact = _OFF if opts["contact"] is None else opts["contact"]
    dtype = _float_dtype(dtype)
    base = module() if base is None else base
    if not isinstance(base, KreslingModule):
        raise TypeError(f"base must be a KreslingModule, got {type(base).__name__}")
    grid = _Grid.of(param, values, param2, values2, compressions, dtype, base.n)
    model = _check_model(model, "omega2" in grid.params or kick.off_axis)
    N = _count("num_modules", num_modules)
    damping_scale = _scalar("damping_scale", damping_scale, low=0.0)
    designs = grid_designs(base, damping_scale, kick.omega[1], grid.table, grid.params, dtype)
    K, K2, M = len(grid.values), len(grid.values2), len(grid.comps)
    _check_size("values x values2 x compressions", K * K2 * M, N, model)
    config = _map_config(grid, base, N, model, dtype, damping_scale, kick, contact, integrator,
                         opts["pool"])

    def prepare(share):
        return prepare_cells(designs, np.tile(grid.comps, K * K2),
                             np.repeat(np.arange(K * K2), M), n=base.n, num_modules=N,
                             model=model, kick=kick, contact=_active(contact), share=share)

    def assemble(solved: _Solved) -> BasinMap:
        return BasinMap(
            param=grid.param, param2=grid.param2, values=grid.values, values2=grid.values2,
            compressions=grid.comps,
            **_result_fields(solved, (K, K2, M), (K, K2), model, integrator, contact, kick, N),
            base_design=(int(base.n), float(base.R0), float(base.delta0), float(base.r_k),
                         float(base.r_c)),
            damping_scale=damping_scale)

    return solve_cells(prepare, K * K2 * M, config, n=base.n, num_modules=N, model=model,
                       dtype=dtype, integrator=integrator, contact=contact, pool=opts["pool"],
                       storage=opts["storage"], assemble=assemble,
                       write=lambda out_dir, bm: save(out_dir / "basin.npz", bm))


def basin_cells(
    designs: np.ndarray,
    compressions: Sequence[float],
    *,
    design_index: Sequence[int] | None = None,
    n: int = 8,
    num_modules: int = 1,
    model: str = "auto",
    kick: Kick = Kick(),
    contact: Contact | None = None,
    integrator: Integrator = Integrator(),
    pool: Pool = Pool(),
    storage: Storage = Storage(),
    kicks: np.ndarray | None = None,
    truss_factors: np.ndarray | None = None,
    statics: dict | None = None,
) -> BasinCells:
    """Label cells of any designs by the energy criterion, as `basin_map` labels a grid's: each
    cell is a module (or a chain of `num_modules` alike) of a design row, released from rest at
    its compression and minimum-energy twist, plus the kick (docs/model.md, "Outcome and basin
    criterion" and "Basin maps"). Sampled designs (say, manufacturing scatter) run through the
    same chunked, resumable, multi-device engine as a map.

    **Arguments:**

    - `designs`: ``(D, 6)`` design rows (`design_rows`; columns `DESIGN_COLUMNS`: ``R0``,
      ``delta0`` in **radians**, ``r_k``, ``r_c``, ``damping``, ``omega2``); their float dtype
      is the computation's.
    - `compressions`: ``(C,)`` every cell's initial height, a fraction of the stress-free height
      in ``(0, 2]`` (docs/model.md, "Allowed ranges").
    - `design_index`: ``(C,)`` every cell's row of `designs` (default: cell ``i`` is design
      ``i``, ``D = C``), or ``(C, N)`` every module's row (bottom first; the rows of one cell
      must share ``R0``): a chain of unlike modules. The statics are computed once per design
      row.
    - `n`: polygon sides of every design, an integer ``>= 3`` (default 8).
    - `num_modules`, `model`, `kick`, `contact`, `integrator`, `pool`: as `basin_map`'s;
      ``model="auto"`` takes the full model where the kick or a row's ``omega2`` is off-axis.
    - `storage`: as `basin_map`'s, except that no finished file is written: the chunks in
      ``out_dir`` are the stored result, and a rerun with the same arguments reads them back.
    - `kicks`: ``(C, 6)`` every cell's own kick of the top panel, added to `kick`: velocity
      (E1, E2, E3) then space-frame angular velocity (radians per time unit); or None.
    - `truss_factors`: ``(C, 4, N, n)`` every truss's stiffness factor (vertical, then
      diagonal trusses) and damping factor (vertical, diagonal), as `Chain.k_vertical`,
      `Chain.k_diagonal`, `Chain.c_vertical`, `Chain.c_diagonal` of a right-handed chain; or
      None (all 1). The axial model takes factors alike within each family of a module;
      ``model="auto"`` takes the full model otherwise. Each module's barrier and other-state
      energy are scaled by its smallest stiffness factor (docs/model.md, "Outcome and basin
      criterion").
    - `statics`: the criterion inputs of `designs` if computed already, a dict of ``(D,)``
      arrays with the keys of `kresling_jax.basins._designs.design_statics` (``h_s``, ``e_s``,
      ``e_o``, ``ext_above``, ``ok``, ``region``, ``other_height``, ``a0``, ``b0``); default:
      computed here.

    **Returns:** a `BasinCells` (the same one on every process).
    """
    n = check_sides("n", n)
    N = _count("num_modules", num_modules)
    designs, comps, index = _check_designs(designs, compressions, design_index, n, N)
    opts = dict(kick=kick, contact=contact, integrator=integrator, pool=pool, storage=storage)
    _check_groups(opts)
    contact = _OFF if contact is None else contact
    dtype = _float_dtype(designs.dtype)
    C = comps.shape[0]
    kicks, factors = check_cell_extras(kicks, truss_factors, C, N, n, dtype)
    statics = _check_statics(statics, designs.shape[0])
    off_axis = (kick.off_axis or bool(np.any(designs[:, 5] != 0))
                or (kicks is not None and bool(np.any(kicks[:, [0, 1, 3, 4]] != 0))))
    uneven = factors is not None and bool(np.any(factors != factors[..., :1]))
    if model == "axial" and uneven:
        raise ValueError("model 'axial' needs truss_factors alike within each family of a "
                         "module (the axisymmetric reduction); use 'full'")
    model = _check_model(model, off_axis or uneven)
    _check_size("compressions", C, N, model)
    digest = hashlib.sha256()
    extras = [a for a in (kicks, factors) if a is not None]
    if statics is not None:
        extras += [statics[k] for k in sorted(statics)]
    for a in (designs, index, comps, *extras):
        digest.update(repr((a.shape, str(a.dtype))).encode() + a.tobytes())
    config = dict(cells=digest.hexdigest(), n=int(n), N=N, model=model,
                  solver=integrator.solver, rtol=integrator.rtol, atol=integrator.atol,
                  t1=integrator.t1, t_max=integrator.horizon, max_steps=integrator.step_budget,
                  dtype=str(dtype), chunk_size=pool.chunk_size,
                  contact_stiffness=contact.stiffness, thickness=contact.thickness,
                  kick_velocity=list(kick.velocity), kick_omega=list(kick.omega))

    def prepare(share):
        return prepare_cells(designs, comps, index, n=int(n), num_modules=N, model=model,
                             kick=kick, contact=_active(contact), share=share, kicks=kicks,
                             factors=factors, statics=statics)

    def assemble(solved: _Solved) -> BasinCells:
        D, C = designs.shape[0], comps.shape[0]
        return BasinCells(designs=designs, design_index=index, compressions=comps, n=int(n),
                          **_result_fields(solved, (C,), (D,), model, integrator, contact,
                                           kick, N))

    return solve_cells(prepare, comps.shape[0], config, n=int(n), num_modules=N, model=model,
                       dtype=dtype, integrator=integrator, contact=contact, pool=pool,
                       storage=storage, assemble=assemble,
                       per_module=index.ndim == 2 or factors is not None,
                       factors=None if factors is None else ((N,) if model == "axial"
                                                              else (n, N)))


_STATICS_KEYS = ("h_s", "e_s", "e_o", "ext_above", "ok", "region", "other_height", "a0", "b0")


def _check_statics(statics, D: int) -> dict | None:
    if statics is None:
        return None
    if not isinstance(statics, dict) or set(statics) != set(_STATICS_KEYS):
        got = sorted(statics) if isinstance(statics, dict) else type(statics).__name__
        raise ValueError(f"statics must be a dict with the keys {_STATICS_KEYS}, got {got}")
    out = {k: np.asarray(v) for k, v in statics.items()}
    for k, v in out.items():
        if v.shape != (D,):
            raise ValueError(f"statics[{k!r}] must be ({D},) (one per design row), got "
                             f"{v.shape}")
    return out


class _Grid(eqx.Module):
    """A map's checked axes: `param`, `param2`, their `values`, `values2` (one placeholder 0
    without a second axis), the compressions `comps`, and the design `table` ``(K·K2, P)`` of
    the `params`' values (first axis major)."""

    param: str = eqx.field(static=True)
    values: np.ndarray
    param2: str | None = eqx.field(static=True)
    values2: np.ndarray
    comps: np.ndarray
    table: np.ndarray
    params: tuple = eqx.field(static=True)

    @classmethod
    def of(cls, param, values, param2, values2, compressions, dtype, n: int) -> _Grid:
        if param not in BASIN_PARAMS:
            raise ValueError(f"param must be one of {BASIN_PARAMS}, got {param!r}")
        if (param2 is None) != (values2 is None):
            raise ValueError("param2 and values2 must be given together")
        if param2 is not None:
            if param2 not in BASIN_PARAMS:
                raise ValueError(f"param2 must be one of {BASIN_PARAMS}, got {param2!r}")
            if param2 == param:
                raise ValueError(f"param2 must differ from param, both are {param!r}")
        vals = _axis_values("values", param, values, dtype, n)
        comps = _check_values("compressions", compressions, dtype)
        check_compression("compressions", comps)
        if param2 is None:
            return cls(param, vals, None, np.zeros(1, dtype), comps, vals[:, None], (param,))
        vals2 = _axis_values("values2", param2, values2, dtype, n)
        table = np.stack(np.meshgrid(vals, vals2, indexing="ij"), -1).reshape(-1, 2)
        return cls(param, vals, param2, vals2, comps, table, (param, param2))


def _axis_values(name: str, param: str, values, dtype, n: int) -> np.ndarray:
    vals = _check_values(name, values, dtype)
    _check_param_values(name, param, vals)
    if param == "delta0":
        check_delta0(name, vals, n)
    return vals


def _check_size(name: str, cells: int, N: int, model: str) -> None:
    """Every cell's initial state is computed in one program and every result kept in memory:
    a grid too large for XLA's index range or the memory is refused before."""
    S = 4 if model == "axial" else 13
    check_grid(name, cells, per_item_elements=N * S, per_item_bytes=24 * N * S + 128,
               what="cells")


def _check_groups(opts: dict) -> None:
    classes = dict(kick=Kick, contact=Contact, integrator=Integrator, pool=Pool,
                   storage=Storage)
    for name, cls in classes.items():
        v = opts[name]
        if not (isinstance(v, cls) or (v is None and name == "contact")):
            article = "an" if cls.__name__[0] in "AEIOU" else "a"
            raise TypeError(f"{name} must be {article} {cls.__name__}"
                            f"{' or None' if name == 'contact' else ''}, got {v!r}")


def _check_model(model: str, off_axis: bool) -> str:
    if model not in BASIN_MODELS:
        raise ValueError(f"model must be one of {BASIN_MODELS}, got {model!r}")
    if model == "axial" and off_axis:
        raise ValueError("model 'axial' cannot take an off-axis kick (param 'omega2' or "
                         "nonzero E1/E2 components of the Kick); use 'full'")
    if model == "auto":
        return "full" if off_axis else "axial"
    return model


def _active(contact: Contact) -> Contact | None:
    """The contact the cells' barrier includes: None where it is off (``k_c = 0``)."""
    return contact if contact.stiffness > 0 else None


def _map_config(grid: _Grid, base, N, model, dtype, damping_scale, kick, contact, integrator,
                pool) -> dict:
    """The arguments that fix a map's cells and chunks (its fingerprint keys the chunks on
    disk)."""
    config = dict(param=grid.param, param2=grid.param2, values=grid.values.tolist(),
                  values2=grid.values2.tolist(), compressions=grid.comps.tolist(), N=N,
                  model=model, solver=integrator.solver, rtol=integrator.rtol,
                  atol=integrator.atol, t1=integrator.t1, max_steps=integrator.step_budget,
                  dtype=str(dtype),
                  base=[float(base.R0), float(base.delta0), float(base.r_k), float(base.r_c)],
                  n=base.n, damping_scale=damping_scale, chunk_size=pool.chunk_size)
    # Entries that a map without them never had: its fingerprint (and chunks on disk) stay valid.
    extra = dict(t_max=integrator.horizon, contact_stiffness=contact.stiffness,
                 thickness=contact.thickness, kick_velocity=list(kick.velocity),
                 kick_omega=list(kick.omega))
    unset = dict(t_max=integrator.t1, contact_stiffness=0.0, thickness=0.02,
                 kick_velocity=[0.0] * 3, kick_omega=[0.0] * 3)
    config.update({k: v for k, v in extra.items() if v != unset[k]})
    return config


def _result_fields(solved: _Solved, cells: tuple, designs: tuple, model, integrator, contact,
                   kick, N) -> dict:
    """The fields `BasinMap` and `BasinCells` share: per-cell outputs shaped `cells`, design
    statics shaped `designs`, and what the cells were computed with."""
    o, st = solved.outs, solved.statics
    S = o["y"].shape[-1]
    return dict(
        labels=o["label"].reshape(cells), status=o["status"].reshape(cells),
        inverted=o["inverted"].reshape(cells), final_states=o["y"].reshape(*cells, N, S),
        t_final=o["t"].reshape(cells), energy_final=o["e"].reshape(cells),
        num_steps=o["steps"].reshape(cells), num_rejected_steps=o["rej"].reshape(cells),
        region=np.asarray(st["region"]).reshape(designs),
        saddle_height=np.asarray(st["h_s"]).reshape(designs),
        other_height=np.asarray(st["other_height"]).reshape(designs),
        barrier=np.asarray(st["e_s"]).reshape(designs),
        other_energy=np.asarray(st["e_o"]).reshape(designs),
        ok_statics=np.asarray(st["ok"]).reshape(designs),
        model=model, solver=integrator.solver, num_modules=N, rtol=integrator.rtol,
        atol=integrator.atol, t1=integrator.t1, t_max=integrator.horizon,
        contact_stiffness=contact.stiffness, thickness=contact.thickness,
        kick_velocity=kick.velocity, kick_omega=kick.omega, wall_time_s=float(solved.wall),
        compile_time_s=float(solved.prep), cells_computed=int(solved.computed))

