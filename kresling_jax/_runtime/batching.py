"""Batches of a few fixed sizes, so that nearby sizes share one compiled program.

A vmapped sweep compiles once per batch length. Padding the batch (repeating its last entry) to
the next *bucket* size — 16, then sizes ``m · 2^k`` with ``m`` in 4..8, so at most 25 % extra
work — lets ``--num 41`` and ``--num 47`` run the same program (`sweep`). Every entry of a
sweep is computed independently, so the padded entries are simply dropped; the kept ones agree
with an unpadded sweep to rounding (XLA's vectorised kernels depend on the batch length) and are
identical for every length of one bucket. Rows of a table computed in fixed-size batches
(`in_batches`) share one program whatever the table's length.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import programs

MIN_BUCKET = 16
# Entries per program call of `sweep`: a longer sweep runs in batches of this size, so that its
# working arrays stay within memory and within XLA's index range (2**31 - 1 elements: a
# stability sweep scatters into ~128 entries per design, past it above ~16.7M designs).
MAX_BATCH = 2**16


def bucket_size(n: int, minimum: int = MIN_BUCKET) -> int:
    """The smallest bucket ``>= n``: `minimum`, or ``ceil(n / 2^k) · 2^k`` with
    ``k = floor(log2 n) - 2`` (at most 25 % above ``n``)."""
    if n <= minimum:
        return minimum
    step = 2 ** (int(math.log2(n)) - 2)
    return -(-n // step) * step


def pad_leading(tree, size: int):
    """Every array leaf of `tree` padded along axis 0 to `size` by repeating its last row."""

    def pad(x):
        if not eqx.is_array(x) or x.ndim == 0 or x.shape[0] == size:
            return x
        extra = jnp.broadcast_to(x[-1:], (size - x.shape[0], *x.shape[1:]))
        return jnp.concatenate([x, extra], axis=0)

    return jax.tree_util.tree_map(pad, tree)


def take_leading(tree, n: int):
    """Every array leaf of `tree` cut to its first `n` rows."""
    return jax.tree_util.tree_map(lambda x: x[:n] if eqx.is_array(x) and x.ndim else x, tree)


def sweep(name: str, fn, batched, *rest):
    """``fn(batched, *rest)`` for a `fn` whose every output leaf runs along the leading axis of
    `batched` (a pytree of arrays ``(B, ...)``): computed on `batched` padded to
    ``bucket_size(B)`` through the serialized program `name`
    (`kresling_jax._runtime.programs.call`), and cut back to ``B``; above `MAX_BATCH` entries, in
    batches of `MAX_BATCH` (one program), concatenated. `rest` holds the other arguments:
    arrays, and static configuration as Python values (part of the program's key).
    """
    n = jax.tree_util.tree_leaves(batched)[0].shape[0]
    run = lambda a: fn(a[0], *a[1:])  # noqa: E731
    if n <= MAX_BATCH:
        return take_leading(programs.call(name, run, (pad_leading(batched, bucket_size(n)),
                                                      *rest)), n)
    parts = []
    for s0 in range(0, n, MAX_BATCH):
        part = jax.tree_util.tree_map(lambda x: x[s0:s0 + MAX_BATCH], batched)
        size = min(MAX_BATCH, n - s0)
        parts.append(take_leading(programs.call(name, run, (pad_leading(part, MAX_BATCH),
                                                            *rest)), size))
    return jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs), *parts)


def in_batches(name: str, fn, static, batch: int, *arrays: np.ndarray):
    """``fn(*arrays, static)`` for a jitted row-wise `fn` of NumPy `arrays` (one leading axis of
    rows), computed in batches of `batch` rows (the last one padded by repeating its last row),
    so that every table length shares one program, each batch through the serialized program
    `name`. Returns the pytree of NumPy results, one row per input row.

    The results depend on `arrays` and `static` only, so with a compilation cache on they are
    kept too (`kresling_jax._runtime.programs.stored`): a later call with the same rows reads
    them back."""
    n_rows = arrays[0].shape[0]
    run = lambda a: fn(*a[0], a[1])  # noqa: E731

    def compute(*arrays):
        outs = []
        for s0 in range(0, n_rows, batch):
            idx = np.minimum(np.arange(s0, s0 + batch), n_rows - 1)
            res = jax.device_get(programs.call(name, run, (tuple(a[idx] for a in arrays),
                                                           static)))
            outs.append(jax.tree_util.tree_map(lambda x: x[: min(batch, n_rows - s0)], res))
        return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *outs)

    return programs.stored(name, compute, (static, n_rows, batch),
                           tuple(map(np.asarray, arrays)))
