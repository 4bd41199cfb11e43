"""Batches padded to a few fixed sizes, so that nearby sweep lengths share one compiled program.

A vmapped sweep compiles once per batch length. Padding the batch (repeating its last entry) to
the next *bucket* size — 16, then sizes ``m · 2^k`` with ``m`` in 4..8, so at most 25 % extra
work — lets ``--num 41`` and ``--num 47`` run the same program. Every entry of a sweep is
computed independently, so the padded entries are simply dropped; the kept ones agree with an
unpadded sweep to rounding (XLA's vectorised kernels depend on the batch length: measured
within 1e-17 on energies of order 1), and are identical for every length of one bucket.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp

MIN_BUCKET = 16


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
