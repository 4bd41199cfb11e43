"""Partitioning of a chunk over devices and processes.

One process: a chunk's cells are dealt out round-robin over the devices (device ``d`` gets
cells ``d, d + D, ...``: neighbouring cells cost about the same, so every device's pool gets an
even share of the long transients), and ``partition="shard_map"`` runs one pool per device with
no communication inside the solve.

Several processes (`jax.distributed.initialize` called first, ``jax.process_count() > 1``): the
mesh is every process's devices, grouped by process; each process builds its part of the global
input from its own rows of the chunk (`jax.make_array_from_process_local_data`; every process
holds all cells, built from the statics process 0 hands out, so no chunk moves between hosts),
the solve runs as in one process, and the per-cell results are gathered to every process
(packed into one byte array per chunk: one all-gather, as
`jax.experimental.multihost_utils.process_allgather` does) before anything is written. Files
are read and written by process 0 only (`_Layout.writer`); what it read or what went wrong
there is broadcast, so every process returns the same map or raises the same error.
"""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._runtime.batching import bucket_size
from ._solve import _pool

PARTITIONS = ("shard_map", "auto", "none")
_MESSAGE_BYTES = 2048  # room for an error message broadcast from process 0


class _Layout(eqx.Module):
    """Where a map's chunks run: `partition`, `devices` (the mesh order: grouped by process),
    `process_index` and `process_count`, and `local_slots` ``(lo, hi)``: the positions in the
    mesh of this process's devices."""

    partition: str = eqx.field(static=True)
    devices: tuple = eqx.field(static=True)
    process_index: int = eqx.field(static=True)
    process_count: int = eqx.field(static=True)
    local_slots: tuple = eqx.field(static=True)

    @property
    def ndev(self) -> int:
        return len(self.devices)

    @property
    def writer(self) -> bool:
        """Whether this process reads and writes the map's files (process 0)."""
        return self.process_index == 0

    @property
    def multiprocess(self) -> bool:
        return self.process_count > 1


def _layout(devices, partition: str) -> _Layout:
    """The `_Layout` of `devices` (default `jax.devices()`: every process's) under
    `partition`. With several processes every process must own one of the devices at least
    and ``partition="none"`` (one device) is refused."""
    nproc, me = jax.process_count(), jax.process_index()
    devices = tuple(jax.devices() if devices is None else devices)
    if not devices:
        raise ValueError("devices must name one device at least")
    if nproc > 1:
        if partition == "none":
            raise ValueError("partition 'none' runs on one device; with several processes "
                             f"({nproc}) use 'shard_map' or 'auto'")
        owners = {d.process_index for d in devices}
        if owners != set(range(nproc)):
            raise ValueError(f"with {nproc} processes every process must own one of the "
                             f"devices; devices belong to processes {sorted(owners)}")
        devices = tuple(sorted(devices, key=lambda d: d.process_index))  # stable: keeps order
    elif partition == "none":
        devices = devices[:1]
    mine = [k for k, d in enumerate(devices) if d.process_index == me]
    return _Layout(partition=partition, devices=devices, process_index=me,
                   process_count=nproc, local_slots=(mine[0], mine[-1] + 1))


def _chunk_order(csize: int, ndev: int) -> tuple[int, np.ndarray, np.ndarray]:
    """A chunk of `csize` cells padded to `ndev` equal shares, each of a bucket size
    (`kresling_jax._runtime.batching.bucket_size`: 16 rows or at most 25 % more, so that nearby
    map sizes share one compiled program; the caller marks the padding rows as cells that never
    enter the pool, so they cost no integration): ``(padded size, interleave, deinterleave)``; row
    ``d * share + k`` of the interleaved chunk is cell ``k * ndev + d`` (rows past `csize` are
    padding), and ``deinterleave`` undoes it."""
    share = bucket_size(-(-csize // ndev))
    padded = share * ndev
    interleave = np.arange(padded).reshape(share, ndev).T.reshape(-1)
    return padded, interleave, np.argsort(interleave)


@functools.lru_cache(maxsize=32)
def _compiled_runner(cfg, partition: str, devices: tuple, packed: bool = False):
    """A jitted function ``(cells, scalars) -> outputs`` for a chunk, split over `devices`;
    with `packed` the outputs come as one byte array (`_pack`)."""
    fn = functools.partial(_pool, cfg)
    if packed:
        fn = lambda cells, scalars: _pack(_pool(cfg, cells, scalars))  # noqa: E731
    if len(devices) == 1:
        return jax.jit(fn)
    mesh = jax.sharding.Mesh(np.asarray(devices), ("cells",))
    spec, rep = jax.sharding.PartitionSpec("cells"), jax.sharding.PartitionSpec()
    if partition == "shard_map":
        return jax.jit(jax.shard_map(fn, mesh=mesh, in_specs=(spec, rep), out_specs=spec,
                                     check_vma=False))
    return jax.jit(fn, in_shardings=(jax.sharding.NamedSharding(mesh, spec),
                                     jax.sharding.NamedSharding(mesh, rep)),
                   out_shardings=jax.sharding.NamedSharding(mesh, spec))


def _pack(outputs) -> jax.Array:
    """Per-cell outputs (leading axis ``C``) as the bytes of one ``(C, bytes)`` uint8 array:
    across processes one all-gather of it costs a fraction of one per output
    (benchmarks/README.md, "Basin engine internals")."""
    cols = []
    for x in outputs:
        x = x.astype(jnp.uint8) if x.dtype == jnp.bool_ else x
        cols.append(jax.lax.bitcast_convert_type(x, jnp.uint8).reshape(x.shape[0], -1))
    return jnp.concatenate(cols, axis=1)


def _unpack(packed: np.ndarray, like) -> list[np.ndarray]:
    """Undo `_pack` on the host: `like` lists the outputs' ``(shape per cell, dtype)``."""
    out, k = [], 0
    for shape, dtype in like:
        dtype = np.dtype(dtype)
        width = math.prod(shape) * dtype.itemsize  # bool: one byte, 0 or 1
        col = np.ascontiguousarray(packed[:, k:k + width]).view(dtype)
        k += width
        out.append(col.reshape(packed.shape[0], *shape))
    return out


def _put(layout: _Layout, chunk, scalars):
    """Place a padded, interleaved chunk (a pytree of host arrays, leading cell axis) and the
    traced scalars on the layout's devices. With several processes each process supplies its
    own devices' rows only."""
    if layout.ndev == 1:
        return jax.device_put((chunk, scalars), layout.devices[0])
    mesh = jax.sharding.Mesh(np.asarray(layout.devices), ("cells",))
    cells = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("cells"))
    rep = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
    if not layout.multiprocess:
        return jax.device_put(chunk, cells), jax.device_put(scalars, rep)
    lo, hi = layout.local_slots

    def local(x):
        share = x.shape[0] // layout.ndev
        return jax.make_array_from_process_local_data(cells, x[lo * share:hi * share], x.shape)

    return (jax.tree_util.tree_map(local, chunk),
            jax.tree_util.tree_map(
                lambda x: jax.make_array_from_process_local_data(rep, np.asarray(x)), scalars))


@functools.lru_cache(maxsize=8)
def _replicate(devices: tuple):
    """A jitted identity whose outputs are whole on every device of `devices`: one program
    (one all-gather per output) for all of a chunk's outputs."""
    mesh = jax.sharding.Mesh(np.asarray(devices), ("cells",))
    return jax.jit(lambda *xs: xs,
                   out_shardings=jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec()))


def _fetch(layout: _Layout, outputs, like) -> list[np.ndarray]:
    """A chunk's outputs as host arrays, whole on every process. With several processes
    `outputs` is the packed byte array of the runner (`_pack`), gathered from every process (an
    all-gather, what `jax.experimental.multihost_utils.process_allgather` does) and unpacked
    after `like` (``(shape per cell, dtype)`` of every output)."""
    if layout.multiprocess:
        (whole,) = _replicate(layout.devices)(outputs)
        return _unpack(np.asarray(whole.addressable_data(0)), like)
    return [np.asarray(r) for r in jax.block_until_ready(outputs)]


def _barrier(layout: _Layout) -> None:
    """Wait until every process gets here (no-op for one process)."""
    if layout.multiprocess:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices("kresling_jax.basins")


def _as_bits(x: np.ndarray) -> np.ndarray:
    # Summing a value with zeros (how the broadcast works) is exact on integers, not on every
    # float (-0.0 + 0.0 = +0.0): floats travel as their bit patterns.
    x = np.asarray(x)
    if x.dtype == bool:
        return x.astype(np.uint8)
    if np.issubdtype(x.dtype, np.floating):
        return x.view(np.dtype(f"int{8 * x.dtype.itemsize}"))
    return x


def _broadcast(layout: _Layout, tree: dict) -> dict:
    """`tree` (a dict of host arrays of the same shapes everywhere) as process 0 holds it."""
    if not layout.multiprocess:
        return tree
    from jax.experimental import multihost_utils

    got = multihost_utils.broadcast_one_to_all({k: _as_bits(v) for k, v in tree.items()})
    return {k: np.asarray(got[k]).view(np.asarray(v).dtype) if np.asarray(v).dtype != bool
            else np.asarray(got[k]).astype(bool) for k, v in tree.items()}


def _raise_together(layout: _Layout, error: BaseException | None) -> None:
    """Raise `error` (caught on process 0, the only one that touches files, or None) on every
    process: process 0 re-raises it, the others raise a `ValueError` with its message."""
    if not layout.multiprocess:
        if error is not None:
            raise error
        return
    msg = np.zeros(_MESSAGE_BYTES, np.uint8)
    if error is not None:
        text = f"{type(error).__name__}: {error}".encode()[:_MESSAGE_BYTES - 1]
        msg[:len(text)] = np.frombuffer(text, np.uint8)
    flag = np.array([error is not None], np.int32)
    got = _broadcast(layout, dict(flag=flag, msg=msg))
    if layout.writer:
        if error is not None:
            raise error
    elif got["flag"][0]:
        text = bytes(got["msg"]).rstrip(b"\0").decode(errors="replace")
        raise ValueError(f"process 0 failed: {text}")


def _check_same(layout: _Layout, fingerprint: str) -> None:
    """Every process must compute the same map (same arguments): compare the fingerprints."""
    if not layout.multiprocess:
        return
    from jax.experimental import multihost_utils

    mine = np.frombuffer(fingerprint.encode(), np.uint8)
    every = np.asarray(multihost_utils.process_allgather(mine)).reshape(layout.process_count, -1)
    if not np.all(every == every[:1]):
        differ = [k for k in range(layout.process_count) if np.any(every[k] != every[0])]
        raise ValueError(f"the processes were given different maps: processes {differ} "
                         "differ from process 0 (every process needs the same arguments)")
