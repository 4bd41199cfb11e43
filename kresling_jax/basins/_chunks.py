"""The chunk loop shared by `basin_map` and `basin_cells`: cells in chunks of a fixed size, each
split over the devices, solved in the lane pool (computed, or read back from the output
directory), on any number of devices and processes (docs/model.md, "Basin maps: chunks,
devices, processes")."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import equinox as eqx
import jax
import numpy as np

from .._runtime import programs
from .._runtime.xla import split_invariant_options
from ._lanes import _pool_widths
from ._options import Contact, Integrator, Pool, Storage
from ._partition import (
    _barrier,
    _broadcast,
    _check_same,
    _chunk_order,
    _compiled_runner,
    _fetch,
    _Layout,
    _layout,
    _put,
    _raise_together,
)
from ._progress import _Progress
from ._result import _check_integrated
from ._solve import _cells_like, _Config, _pool, _Scalars
from ._store import _ChunkStore, _fingerprint

# `Pool.strategy="auto"`: a "single" pool below this many cells per device, "halving" from
# there (the break-even of `benchmarks/basin_pools.py`: 8 chunks of the default size).
_SINGLE_BELOW = dict(axial=2**19, full=2**19)
# Default pool width per device (`Pool.lanes`): cache-sized, measured on CPU
# (``benchmarks/basin_throughput.py``).
_DEFAULT_LANES = dict(axial=512, full=64)
# The per-cell outputs of the pool (`kresling_jax.basins._solve._pool`), in its order.
_KEYS = ("label", "status", "inverted", "y", "t", "e", "steps", "rej")


class _Solved(eqx.Module):
    """What the chunk loop hands back: the per-cell outputs `outs` (NumPy, leading axis ``C``,
    keys `_KEYS`), the design statics (`kresling_jax.basins._designs.prepare_cells`), the solve
    time of the computed chunks, the time to prepare the cells and compile the pool, and how
    many cells this call computed."""

    outs: dict
    statics: dict
    wall: float = eqx.field(static=True)
    prep: float = eqx.field(static=True)
    computed: int = eqx.field(static=True)


class _Plan(eqx.Module):
    """Where and how the chunks run: the layout, the chunks' cell ranges, the padded chunk size
    and its device interleaving (`_chunk_order`), the pool program's configuration and traced
    scalars."""

    layout: _Layout
    ranges: list = eqx.field(static=True)
    padded: int = eqx.field(static=True)
    interleave: np.ndarray
    deinterleave: np.ndarray
    cfg: _Config
    scalars: _Scalars


def solve_cells(prepare: Callable, total: int, config: dict, *, n: int, num_modules: int,
                model: str, dtype, integrator: Integrator, contact: Contact, pool: Pool,
                storage: Storage, assemble: Callable[[_Solved], Any],
                write: Callable[[Path, Any], Any] | None = None, per_module: bool = False,
                factors: tuple | None = None):
    """Solve `total` cells in chunks and return ``assemble(solved)``.

    `prepare(share)` returns ``(statics, cells)`` of all cells (`prepare_cells`, `share` as
    there); it runs while the chunk program compiles in the background. `contact`: the panel
    contact (on where its stiffness is positive). `config` (JSON-able)
    fixes every cell and the chunk boundaries: its fingerprint keys the chunks on disk. With
    ``storage.out_dir`` finished chunks are written there and read back by a rerun, and
    ``write(out_dir, result)`` stores the finished result (process 0 only). `per_module`,
    `factors`: the cells' layout (`kresling_jax.basins._solve._cells_like`)."""
    layout = _layout(pool.devices, pool.partition)
    fp = _fingerprint(config)
    _check_same(layout, fp)
    plan = _plan(layout, total, num_modules, model, dtype, n, integrator, contact, pool)
    S = 4 if model == "axial" else 13
    outs = dict(label=np.full(total, -1, np.int32), status=np.zeros(total, np.int8),
                inverted=np.zeros(total, bool), y=np.zeros((total, num_modules, S), dtype),
                t=np.zeros(total, dtype), e=np.zeros(total, dtype),
                steps=np.zeros(total, np.int32), rej=np.zeros(total, np.int32))
    store = None if storage.out_dir is None else _ChunkStore(storage.out_dir, fp, config)
    on_disk = _read_chunks(store, layout, plan.ranges, outs)
    if np.any(on_disk):
        outs = _broadcast(layout, outs)

    runner = _compiled_runner(plan.cfg, pool.partition, layout.devices, layout.multiprocess)
    t_prep = time.perf_counter()
    compiled = None
    # The chunk program is traced first and compiled in the background (in one process, with a
    # cache on: `_compile`) on a stand-in chunk of the same shapes, while the statics and
    # initial states of every cell are computed (one compiled, vmapped computation; with
    # several processes process 0 computes them and hands them out).
    if not np.all(on_disk) and _exported(layout):
        stand_in = _put(layout, _cells_like(plan.padded, num_modules, S, dtype, per_module,
                                              factors), plan.scalars)
        compiled = _compile(runner, plan.cfg, layout, stand_in, pool.partition, background=True)
    share = ((layout.writer, lambda arrays: _broadcast(layout, arrays))
             if layout.multiprocess else None)
    statics, cells = prepare(share)
    if compiled is not None:
        compiled.wait()
    prep = time.perf_counter() - t_prep  # statics, and the compilation if ahead

    wall, compile_time, computed = _chunk_loop(plan, runner, compiled, cells, outs, on_disk,
                                               store, pool.partition, storage.progress)
    result = assemble(_Solved(outs=outs, statics=statics, wall=wall,
                              prep=prep + compile_time, computed=computed))
    if store is not None and write is not None and layout.writer:
        write(store.out_dir, result)
    return result


def _plan(layout, total, N, model, dtype, n, integrator, contact, pool) -> _Plan:
    """Chunks of ``pool.chunk_size`` cells whatever the devices (a chunk's content depends on
    the cells only), each padded to equal shares of the devices, of a bucket size
    (`_chunk_order`); the pool program's configuration and its traced scalars."""
    csize = int(min(pool.chunk_size, total))
    ranges = [(s, min(s + csize, total)) for s in range(0, total, csize)]
    padded, interleave, deinterleave = _chunk_order(csize, layout.ndev)
    lanes = _DEFAULT_LANES[model] if pool.lanes is None else pool.lanes
    width = int(min(lanes, padded // layout.ndev))
    cfg = _Config(model=model, solver=integrator.solver, n=n, lanes=width,
                  refill_every=pool.refill_every, contact=contact.stiffness > 0,
                  pool=_choose_pool(pool.strategy, model, width, -(-total // layout.ndev)))
    scalars = _Scalars(*(np.asarray(x, dtype) for x in (integrator.rtol, integrator.atol,
                                                        integrator.t1, integrator.horizon)),
                       max_steps=np.asarray(integrator.step_budget, np.int32),
                       contact_stiffness=np.asarray(contact.stiffness, dtype),
                       thickness=np.asarray(contact.thickness, dtype))
    return _Plan(layout=layout, ranges=ranges, padded=padded, interleave=interleave,
                 deinterleave=deinterleave, cfg=cfg, scalars=scalars)


def _read_chunks(store, layout, ranges, outs) -> np.ndarray:
    """Which chunks are on disk (read into `outs` by process 0, which alone touches files; the
    flags are handed to every process, the caller broadcasts the outputs)."""
    on_disk = np.zeros(len(ranges), bool)
    if store is None:
        return on_disk
    error = None
    if layout.writer:
        try:
            store.open()
            for ci, (start, stop) in enumerate(ranges):
                got = store.read(ci, start, stop, _KEYS)
                if got is not None:
                    for k in _KEYS:
                        outs[k][start:stop] = got[k]
                    on_disk[ci] = True
        except Exception as err:  # re-raised on every process below
            error = err
    _raise_together(layout, error)
    return _broadcast(layout, dict(on_disk=on_disk))["on_disk"]


def _chunk_loop(plan: _Plan, runner, compiled, cells, outs, on_disk, store, partition,
                progress) -> tuple[float, float, int]:
    """Solve every chunk not on disk into `outs` (written to `store` as it finishes);
    returns the solve time, the compile time (where the program was not compiled ahead) and
    the cells computed."""
    layout, total = plan.layout, outs["label"].shape[0]
    like = [(outs[k].shape[1:], outs[k].dtype) for k in _KEYS]
    bar = _Progress(total, bool(progress) and not callable(progress) and layout.writer)

    def report(done, computed, wall):
        if callable(progress):
            progress(done, total)
        bar(done, computed, wall)

    compile_time, wall, computed, done = 0.0, 0.0, 0, 0
    for ci, (start, stop) in enumerate(plan.ranges):
        if on_disk[ci]:
            done += stop - start
            report(done, computed, wall)
            continue
        idx = np.minimum(start + plan.interleave, total - 1)
        chunk = jax.tree_util.tree_map(lambda x: x[idx], cells)
        # Padding rows (past the chunk's end) never enter the pool: their results are dropped.
        chunk = eqx.tree_at(lambda c: c.ok, chunk, chunk.ok & (start + plan.interleave < stop))
        args = _put(layout, chunk, plan.scalars)
        if compiled is None:
            t0 = time.perf_counter()
            compiled = _compile(runner, plan.cfg, layout, args, partition)
            _barrier(layout)  # processes compile at their own pace; time the solve alone
            compile_time = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = _fetch(layout, compiled(*args), like)  # gathered from every process
        wall += time.perf_counter() - t0
        res = [r[plan.deinterleave][: stop - start] for r in res]
        got = dict(zip(_KEYS, res))
        _check_integrated(got["status"], got["steps"], np.asarray(cells.ok[start:stop]))
        for k, r in zip(_KEYS, res):
            outs[k][start:stop] = r
        if store is not None:
            error = None
            if layout.writer:
                try:
                    store.write(ci, start, stop, dict(zip(_KEYS, res)))
                except Exception as err:  # re-raised on every process below
                    error = err
            _raise_together(layout, error)
        computed += stop - start
        done += stop - start
        report(done, computed, wall)
    return wall, compile_time, computed


def _compile(runner, cfg: _Config, layout, args, partition: str, background: bool = False):
    """The chunk program compiled for `args` (placed on the layout's devices): in one process
    on the default backend through `kresling_jax._runtime.programs` (a later process skips
    tracing the pool; with no cache on it is the jitted runner's own compilation), else the
    runner's. A program over several devices is kept under a name of its own that says how
    many and how it splits the chunk (an exported program runs on as many devices as it was
    exported for). With `background`, an exported program compiles in another thread
    (`kresling_jax._runtime.programs.compiled`); where none is exported (`_exported`, or the
    pool could not be), None, and the caller compiles in its loop."""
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
    """Whether the chunk program goes through `kresling_jax._runtime.programs`: one process,
    devices of the default backend, a compilation cache on."""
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
