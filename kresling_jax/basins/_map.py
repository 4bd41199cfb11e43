"""`basin_map`: the map's arguments, its cells, and the loop over chunks (computed, or read back
from the output directory), on any number of devices and processes."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._checks import check_compression, check_delta0, check_grid
from .._runtime import programs
from .._runtime.xla import split_invariant_options
from ..geometry import KreslingModule, module
from ._designs import _check_param_values, _check_values, _check_vector
from ._lanes import _TABLEAUX, POOLS, _pool_widths
from ._partition import (
    PARTITIONS,
    _barrier,
    _broadcast,
    _check_same,
    _chunk_order,
    _compiled_runner,
    _fetch,
    _layout,
    _put,
    _raise_together,
)
from ._progress import _Progress
from ._result import DEFAULT_T_MAX, BasinMap, _check_integrated
from ._solve import _cells_like, _Config, _pool, _Scalars
from ._store import _ChunkStore, _fingerprint

BASIN_PARAMS = ("delta0", "R0", "r_k", "damping", "omega2")
BASIN_MODELS = ("auto", "axial", "full")
BASIN_SOLVERS = tuple(_TABLEAUX)
BASIN_POOLS = ("auto",) + POOLS
# `pool="auto"`: a "single" pool below this many cells per device. What a single pool loses is
# spent in a chunk's slow tail, not in every cell (`benchmarks/basin_pools.py`, 2-core CPU, three
# runs: at most 0.5 s per chunk axial, 0.4 to 0.9 s full), against 6 to 11 s more compile for
# halving: it paid back after 39 chunks at the earliest (axial) and 12 to 30 (full). Below 8
# chunks of the default size, single (package docstring, "Pool").
_SINGLE_BELOW = dict(axial=2**19, full=2**19)
# Default pool width per device (`basin_map`'s `lanes`): cache-sized, measured on CPU
# (``benchmarks/basin_throughput.py``).
_DEFAULT_LANES = dict(axial=512, full=64)
_INT32_MAX = 2**31 - 1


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
    solver: str = "tsit5",
    rtol: float = 1e-6,
    atol: float = 1e-8,
    t1: float = 1000.0,
    t_max: float | None = None,
    max_steps: int | None = None,
    contact_stiffness: float = 0.0,
    thickness: float = 0.02,
    kick_velocity: Sequence[float] = (0.0, 0.0, 0.0),
    kick_omega: Sequence[float] = (0.0, 0.0, 0.0),
    chunk_size: int = 65536,
    lanes: int | None = None,
    refill_every: int = 8,
    pool: str = "auto",
    out_dir: str | Path | None = None,
    partition: str = "shard_map",
    devices: Sequence | None = None,
    progress: bool | Callable[[int, int], None] = False,
    dtype=None,
) -> BasinMap:
    """Compute a basin-of-attraction map (see the module docstring for the criterion).

    **Arguments:**

    - `param`: parameter of the first axis, ``"delta0"`` (**radians**), ``"R0"``, ``"r_k"``,
      ``"damping"`` (scale of the critical damping ``ζ = s a0/√n``) or ``"omega2"`` (initial
      space-frame angular velocity of the top panel about E2, rad per unit time: an off-axis
      kick, full model; it replaces the E2 component of `kick_omega`).
    - `values`: ``(K,)`` its values. `compressions`: ``(M,)`` initial heights, fractions of the
      stress-free height, in ``(0, 2]`` (docs/model.md, "Allowed ranges").
    - `base`: the design the parameters vary around (default `kresling_jax.module()`: ``n = 8``,
      ``R0 = 0.917``, ``δ0 = 55°``, ``r_k = r_c = 1``; chirality is irrelevant to the labels, the
      map is computed right-handed). `param2`, `values2`: optional second design axis.
    - `num_modules`: modules ``N`` of the chain (all alike, all at the same compression).
    - `damping_scale`: default damping scale (1 = the paper's critical value).
    - `model`: ``"auto"`` (``"axial"`` for axisymmetric cells, ``"full"`` with an off-axis
      kick), ``"axial"`` or ``"full"`` (6-DOF, same initial state; slower).
    - `solver`: ``"tsit5"`` (default), ``"dopri5"``, ``"bosh3"`` or ``"dopri8"``.
    - `rtol`, `atol`: tolerances (defaults ``1e-6``, ``1e-8``). They, `t1`, `t_max`,
      `max_steps`, `contact_stiffness` and `thickness` are traced arguments of the compiled
      pool: a new value reuses the program (the model, solver, chain size, dtype, pool width
      and chunk shape, and whether contact is on, select it; chunks are padded to a few bucket
      sizes, so nearby map sizes share it). With a compilation cache on
      (`kresling_jax.enable_cache`, the command line always) the design statics, the initial
      twists and (in one process) the pool are kept as serialized programs: a
      later process neither traces nor compiles them; and the statics and initial twists of
      the same designs and compressions are read back, not solved again.
    - `t1`: first horizon (default 1000). `t_max`: cap of the **adaptive horizon** (default
      ``max(DEFAULT_T_MAX, t1)`` = 3e5): a cell still undecided at `t1` carries on in its lane,
      up to `t_max`, while decided cells have already left the pool (only slow cells pay; cells
      decided by `t1` are bit-identical to a run with ``t_max = t1``). ``t_max = t1`` turns
      it off. Slow cells are those near ``δ0 ≈ 67.5°`` (see the module docstring).
    - `max_steps`: step budget per cell (default ``max(100 000, 10 t_max)``: the explicit
      solvers' steps are capped near 0.2 by the damped system's fastest mode).
    - `contact_stiffness`, `thickness`: panel contact ``k_c >= 0`` (default 0: off, the bare
      truss model of `kresling_jax.chain`; the paper presets use 100) and ``t0 > 0``
      (default 0.02), as `kresling_jax.chain`.
    - `kick_velocity`, `kick_omega`: ``(3,)`` initial velocity and space-frame angular velocity
      (rad per unit time) of the top panel, added to the rest state of every cell (as a
      `kresling_jax.scenes` kick of panel ``N``; default zero). Off-axis components need the
      full model.
    - `chunk_size`: cells per chunk (one compiled program; memory ``~ chunk_size × N × S``).
      `lanes`: pool width per device (default 512 for the axial model, 64 for the full one:
      small enough that a step's stages stay in cache, measured on CPU in
      ``benchmarks/basin_throughput.py``; capped at the chunk's share). `refill_every`: steps
      between refills of finished lanes.
    - `pool`: ``"auto"`` (default), ``"halving"`` or ``"single"``: the lane pool halves its
      width for the slow tail of a chunk (one compiled loop per width: 4 to 7 of them, the
      fastest solve) or keeps one width (one loop: compiles about twice as fast, solves up
      to 1.4× slower, a loss in each chunk's tail). ``"auto"`` takes ``"single"`` when the call has
      fewer than 524,288 cells per device (8 chunks of the default size), all chunks
      together, and ``"halving"`` otherwise (the break-even, package docstring). The
      strategies give bit-identical results, so it is not part of a map's fingerprint: a map
      resumes under any of them.
    - `out_dir`: if given, chunks are written there as they finish (atomically) and a rerun
      with the same arguments resumes from them; the finished map is saved as ``basin.npz``.
      Chunks hold `chunk_size` cells whatever the number of devices or processes, so a map
      started on one machine resumes on another.
    - `partition`: ``"shard_map"`` (each device runs its share, default), ``"auto"`` (XLA's
      automatic partitioner) or ``"none"`` (first device only; one process). `devices`:
      default `jax.devices()`, which after `jax.distributed.initialize` lists every process's
      devices: the map is then split over all of them, each process supplies its own devices'
      cells, the results are gathered to every process, and only process 0 reads and writes
      `out_dir` (see the package docstring and docs/launch.md).
    - `progress`: print a progress line on stderr (True; process 0 only), or a callback
      ``progress(cells_done, cells_total)`` (called on every process).
    - `dtype`: float dtype (default float64 if ``jax_enable_x64``, else float32).

    **Returns:** a `BasinMap` (the same one on every process).
    """
    if param not in BASIN_PARAMS:
        raise ValueError(f"param must be one of {BASIN_PARAMS}, got {param!r}")
    if (param2 is None) != (values2 is None):
        raise ValueError("param2 and values2 must be given together")
    if param2 is not None:
        if param2 not in BASIN_PARAMS:
            raise ValueError(f"param2 must be one of {BASIN_PARAMS}, got {param2!r}")
        if param2 == param:
            raise ValueError(f"param2 must differ from param, both are {param!r}")
    if model not in BASIN_MODELS:
        raise ValueError(f"model must be one of {BASIN_MODELS}, got {model!r}")
    kick_velocity = _check_vector("kick_velocity", kick_velocity)
    kick_omega = _check_vector("kick_omega", kick_omega)
    off_axis = ("omega2" in (param, param2) or any(kick_velocity[:2]) or any(kick_omega[:2]))
    if model == "auto":
        model = "full" if off_axis else "axial"
    elif model == "axial" and off_axis:
        raise ValueError("model 'axial' cannot take an off-axis kick (param 'omega2' or "
                         "nonzero E1/E2 components of kick_velocity/kick_omega); use 'full'")
    if solver not in _TABLEAUX:
        raise ValueError(f"solver must be one of {BASIN_SOLVERS} (explicit solvers of the "
                         f"batched integrator), got {solver!r}")
    for name, v in (("rtol", rtol), ("atol", atol)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < 1:
            raise ValueError(f"{name} must be a number in (0, 1), got {v!r}")
    if isinstance(t1, bool) or not isinstance(t1, (int, float)) or not (
            math.isfinite(t1) and t1 > 0):
        raise ValueError(f"t1 must be a finite number > 0, got {t1!r}")
    if t_max is None:
        t_max = max(DEFAULT_T_MAX, float(t1))
    if isinstance(t_max, bool) or not isinstance(t_max, (int, float)) or not (
            math.isfinite(t_max) and t_max >= t1):
        raise ValueError(f"t_max must be a finite number >= t1 ({t1!r}), got {t_max!r}")
    if max_steps is None:
        max_steps = min(max(100_000, int(math.ceil(10 * t_max))), _INT32_MAX)
    for name, v, strict in (("contact_stiffness", contact_stiffness, False),
                            ("thickness", thickness, True)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (
                v <= 0 if strict else v < 0):
            raise ValueError(f"{name} must be a finite number {'> 0' if strict else '>= 0'}, "
                             f"got {v!r}")
    for name, v in (("num_modules", num_modules), ("max_steps", max_steps),
                    ("chunk_size", chunk_size), ("refill_every", refill_every)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= (
                _INT32_MAX):
            raise ValueError(f"{name} must be a positive integer (< 2**31), got {v!r}")
    if lanes is not None and (isinstance(lanes, bool) or not isinstance(lanes, int) or lanes < 1):
        raise ValueError(f"lanes must be None or a positive integer, got {lanes!r}")
    if partition not in PARTITIONS:
        raise ValueError(f"partition must be one of {PARTITIONS}, got {partition!r}")
    if pool not in BASIN_POOLS:
        raise ValueError(f"pool must be one of {BASIN_POOLS}, got {pool!r}")
    if not (isinstance(damping_scale, (int, float)) and damping_scale >= 0):
        raise ValueError(f"damping_scale must be a number >= 0, got {damping_scale!r}")
    if dtype is None:
        dtype = jnp.float64 if jax.config.jax_enable_x64 else jnp.float32
    dtype = jnp.dtype(dtype)
    if dtype == jnp.float64 and not jax.config.jax_enable_x64:
        raise ValueError("dtype float64 needs jax.config.update('jax_enable_x64', True)")
    base = module() if base is None else base
    if not isinstance(base, KreslingModule):
        raise TypeError(f"base must be a KreslingModule, got {type(base).__name__}")

    vals = _check_values("values", values, dtype)
    _check_param_values("values", param, vals)
    if param == "delta0":
        check_delta0("values", vals, base.n)
    comps = _check_values("compressions", compressions, dtype)
    check_compression("compressions", comps)
    if param2 is not None:
        vals2 = _check_values("values2", values2, dtype)
        _check_param_values("values2", param2, vals2)
        if param2 == "delta0":
            check_delta0("values2", vals2, base.n)
        params = (param, param2)
        grid = np.stack(np.meshgrid(vals, vals2, indexing="ij"), -1).reshape(-1, 2)
    else:
        vals2 = np.zeros(1, dtype)
        params = (param,)
        grid = vals[:, None]
    K, K2, M, N = len(vals), len(vals2), len(comps), int(num_modules)
    layout = _layout(devices, partition)
    S = 4 if model == "axial" else 13
    if lanes is None:
        lanes = _DEFAULT_LANES[model]
    total = K * K2 * M
    # Initial states of every cell in one program, the results in memory: refused before.
    check_grid("values x values2 x compressions", total, per_item_elements=N * S,
               per_item_bytes=24 * N * S + 128, what="cells")

    config = dict(param=param, param2=param2, values=vals.tolist(), values2=vals2.tolist(),
                  compressions=comps.tolist(), N=N, model=model, solver=solver, rtol=rtol,
                  atol=atol, t1=float(t1), max_steps=int(max_steps), dtype=str(dtype),
                  base=[float(base.R0), float(base.delta0), float(base.r_k),
                        float(base.r_c)], n=base.n,
                  damping_scale=float(damping_scale), chunk_size=int(chunk_size))
    # Entries that a map without them never had: its fingerprint (and chunks on disk) stay valid.
    extra = dict(t_max=float(t_max), contact_stiffness=float(contact_stiffness),
                 thickness=float(thickness), kick_velocity=list(kick_velocity),
                 kick_omega=list(kick_omega))
    config.update({k: v for k, v in extra.items() if v != dict(
        t_max=float(t1), contact_stiffness=0.0, thickness=0.02, kick_velocity=[0.0] * 3,
        kick_omega=[0.0] * 3)[k]})
    fp = _fingerprint(config)
    _check_same(layout, fp)

    # Chunks of `chunk_size` cells whatever the devices (a chunk's content depends on the
    # map's arguments only), each padded to equal shares of the devices, of a bucket size
    # (`_chunk_order`).
    csize = int(min(chunk_size, total))
    ranges = [(s, min(s + csize, total)) for s in range(0, total, csize)]
    outs = dict(label=np.full(total, -1, np.int32), status=np.zeros(total, np.int8),
                inverted=np.zeros(total, bool), y=np.zeros((total, N, S), dtype),
                t=np.zeros(total, dtype), e=np.zeros(total, dtype),
                steps=np.zeros(total, np.int32), rej=np.zeros(total, np.int32))
    keys = tuple(outs)
    like = [(outs[k].shape[1:], outs[k].dtype) for k in keys]

    # Chunks already on disk: read by process 0, handed to the others.
    store = None if out_dir is None else _ChunkStore(out_dir, fp, config)
    on_disk = np.zeros(len(ranges), bool)
    if store is not None:
        error = None
        if layout.writer:
            try:
                store.open()
                for ci, (start, stop) in enumerate(ranges):
                    got = store.read(ci, start, stop, keys)
                    if got is not None:
                        for k in keys:
                            outs[k][start:stop] = got[k]
                        on_disk[ci] = True
            except Exception as err:  # re-raised on every process below
                error = err
        _raise_together(layout, error)
        on_disk = _broadcast(layout, dict(on_disk=on_disk))["on_disk"]
        if np.any(on_disk):
            outs = _broadcast(layout, outs)

    contact = (float(contact_stiffness), float(thickness)) if contact_stiffness > 0 else None
    padded, interleave, deinterleave = _chunk_order(csize, layout.ndev)
    width = int(min(lanes, padded // layout.ndev))
    cfg = _Config(model=model, solver=solver, n=base.n, lanes=width,
                  refill_every=int(refill_every), contact=contact is not None,
                  pool=_choose_pool(pool, model, width, -(-total // layout.ndev)))
    scalars = _Scalars(*(np.asarray(x, dtype) for x in (rtol, atol, t1, t_max)),
                       max_steps=np.asarray(max_steps, np.int32),
                       contact_stiffness=np.asarray(contact_stiffness, dtype),
                       thickness=np.asarray(thickness, dtype))
    runner = _compiled_runner(cfg, partition, layout.devices, layout.multiprocess)

    # The chunk program is traced first and compiled in the background (in one process, with
    # a cache on: `_compile`) on a stand-in chunk of the same shapes, while the statics and
    # initial states of every cell are computed here (one compiled, vmapped computation; with
    # several processes process 0 computes the statics and twists and hands them out, and
    # every process builds all cells from them). On 2 cores a first map's compilations then
    # overlap: about 2 s less. The statics are looked up on the package, so that a caller can
    # hand in precomputed ones.
    t_prep = time.perf_counter()
    compiled = None
    if not np.all(on_disk) and _exported(layout):
        stand_in = _put(layout, _cells_like(padded, N, S, dtype), scalars)
        compiled = _compile(runner, cfg, layout, stand_in, partition, background=True)
    prepare = sys.modules[__package__]._prepare
    share = ((layout.writer, lambda arrays: _broadcast(layout, arrays))
             if layout.multiprocess else None)
    st, cells = prepare(base, damping_scale, grid, params, comps, N, dtype, model=model,
                        kick_velocity=kick_velocity, kick_omega=kick_omega, contact=contact,
                        share=share)
    if compiled is not None:
        compiled.wait()
    prep_time = time.perf_counter() - t_prep  # statics, and the compilation if ahead

    bar = _Progress(total, bool(progress) and not callable(progress) and layout.writer)

    def report(done, computed, wall):
        if callable(progress):
            progress(done, total)
        bar(done, computed, wall)

    compile_time, wall, computed, done = 0.0, 0.0, 0, 0
    for ci, (start, stop) in enumerate(ranges):
        if on_disk[ci]:
            done += stop - start
            report(done, computed, wall)
            continue
        idx = np.minimum(start + interleave, total - 1)
        chunk = jax.tree_util.tree_map(lambda x: x[idx], cells)
        # Padding rows (past the chunk's end) never enter the pool: their results are dropped.
        chunk = eqx.tree_at(lambda c: c.ok, chunk, chunk.ok & (start + interleave < stop))
        args = _put(layout, chunk, scalars)
        if compiled is None:
            t0 = time.perf_counter()
            compiled = _compile(runner, cfg, layout, args, partition)
            _barrier(layout)  # processes compile at their own pace; time the solve alone
            compile_time = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = _fetch(layout, compiled(*args), like)  # gathered from every process
        wall += time.perf_counter() - t0
        res = [r[deinterleave][: stop - start] for r in res]
        got = dict(zip(keys, res))
        _check_integrated(got["status"], got["steps"], np.asarray(cells.ok[start:stop]))
        for k, r in zip(keys, res):
            outs[k][start:stop] = r
        if store is not None:
            error = None
            if layout.writer:
                try:
                    store.write(ci, start, stop, dict(zip(keys, res)))
                except Exception as err:  # re-raised on every process below
                    error = err
            _raise_together(layout, error)
        computed += stop - start
        done += stop - start
        report(done, computed, wall)

    shp = (K, K2, M)
    bm = BasinMap(
        param=param, param2=param2, values=vals, values2=vals2, compressions=comps,
        labels=outs["label"].reshape(shp), status=outs["status"].reshape(shp),
        inverted=outs["inverted"].reshape(shp), final_states=outs["y"].reshape(*shp, N, S),
        t_final=outs["t"].reshape(shp), energy_final=outs["e"].reshape(shp),
        num_steps=outs["steps"].reshape(shp), num_rejected_steps=outs["rej"].reshape(shp),
        region=np.asarray(st["region"]).reshape(K, K2),
        saddle_height=np.asarray(st["h_s"]).reshape(K, K2),
        other_height=np.asarray(st["other_height"]).reshape(K, K2),
        barrier=np.asarray(st["e_s"]).reshape(K, K2),
        other_energy=np.asarray(st["e_o"]).reshape(K, K2),
        ok_statics=np.asarray(st["ok"]).reshape(K, K2),
        model=model, solver=solver, num_modules=N, rtol=float(rtol), atol=float(atol),
        t1=float(t1), wall_time_s=float(wall), compile_time_s=float(compile_time + prep_time),
        cells_computed=int(computed), t_max=float(t_max),
        contact_stiffness=float(contact_stiffness), thickness=float(thickness),
        kick_velocity=kick_velocity, kick_omega=kick_omega,
        base_design=(int(base.n), float(base.R0), float(base.delta0), float(base.r_k),
                     float(base.r_c)),
        damping_scale=float(damping_scale),
    )
    if store is not None and layout.writer:
        store.finish(bm)
    return bm


def _compile(runner, cfg: _Config, layout, args, partition: str, background: bool = False):
    """The chunk program compiled for `args` (placed on the layout's devices): in one process
    on the default backend through `kresling_jax._runtime.programs` (a later process skips tracing the
    pool, seconds; with no cache on it is the jitted runner's own compilation), else the
    runner's. A program over several devices is kept under a name of its own that says how
    many and how it splits the chunk (an exported program runs on as many devices as it was
    exported for). With `background`, an exported program compiles in another thread
    (`kresling_jax._runtime.programs.compiled`); where none is exported (`_exported`, or the pool
    could not be), None, and the caller compiles in its loop."""
    options = split_invariant_options()  # the same bits on every layout
    if _exported(layout):
        if layout.ndev == 1:
            fn = programs.compiled("basin_pool", lambda a: _pool(*a), (cfg, *args),
                                  compiler_options=options, background=background)
        else:
            fn = programs.compiled(f"basin_pool_{partition}{layout.ndev}",
                                  lambda a: runner(*a[1:]), (cfg, *args),
                                  compiler_options=options, background=background)
        if fn is not None:
            return _Chunks(fn, cfg)
    if background:
        return None
    return runner.lower(*args).compile(compiler_options=options)


def _exported(layout) -> bool:
    """Whether the chunk program goes through `kresling_jax._runtime.programs`: one process, devices of
    the default backend, a compilation cache on."""
    return (not layout.multiprocess and programs.program_dir() is not None
            and all(d.platform == jax.default_backend() for d in layout.devices))


class _Chunks:
    """An exported chunk program called on ``(cells, scalars)`` (`_compile`)."""

    def __init__(self, fn, cfg):
        self.fn, self.cfg = fn, cfg

    def wait(self):
        self.fn.wait()

    def __call__(self, *xs):
        return self.fn((self.cfg, *xs))


def _choose_pool(pool: str, model: str, width: int, cells: int) -> str:
    """The pool strategy of a map: `pool` unless ``"auto"``, which takes ``"single"`` (one
    compiled width: fast to compile, slower to solve) for fewer than ``_SINGLE_BELOW[model]``
    `cells` per device (every chunk's share of the call together: the program compiles once
    and solves every chunk) and ``"halving"`` otherwise. A pool too narrow to halve (`width`
    below ``2 × 8`` lanes) is the same program either way: ``"halving"``."""
    if len(_pool_widths(width)) == 1:
        return "halving"
    if pool == "auto":
        return "single" if cells < _SINGLE_BELOW[model] else "halving"
    return pool
