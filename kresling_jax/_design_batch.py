"""Statics of many designs in fixed-size compiled batches, shared by the basin maps and by
`kresling_jax.scenes.run_scene`: the energy criterion's inputs of every design
(`kresling_jax.statics.stable_states`, `kresling_jax.statics.well_criterion`) and its rest
lengths. One program per side count and float dtype serves every map size and every chain,
and is kept serialized between processes when a compilation cache is on (`_export`)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from . import _export
from .geometry import KreslingModule, rest_lengths
from .statics import WellCriterion, stable_states, well_criterion

# Columns of a design row (`design_statics`, `design_rows`): the first four enter the statics;
# the basin maps carry each cell's damping scale and initial E2 angular velocity in the last
# two. Every caller builds its rows with `design_rows`, so that all share one program.
DESIGN_COLUMNS = ("R0", "delta0", "r_k", "r_c", "damping", "omega2")


def geometry_of(rows: np.ndarray) -> np.ndarray:
    """The four columns of design rows ``(..., len(DESIGN_COLUMNS))`` that enter the statics
    and the initial twists, ``(R0, delta0, r_k, r_c)``: what their programs take, so that rows
    differing in damping or kick share a program's input and its stored results."""
    return rows[..., :4]

# Designs per compiled statics call: fixed, so that every caller shares one program. The cost
# per design is flat from 8 rows up (about 2 ms each on a 2-core CPU), and a single chain with
# one design pays for 8 rows only (about 18 ms).
STATICS_BATCH = 8


def batched(name: str, fn, n: int, n_rows: int, batch: int, *arrays):
    """Apply a jitted row-wise ``fn(*arrays, n=n)`` to NumPy `arrays` (leading axis `n_rows`)
    in fixed-size batches (padding repeats the last row), so that every size shares one
    compilation; through `kresling_jax._export` under the program name `name` (a later
    process skips the tracing as well). Returns the pytree of NumPy results, `n_rows` long.

    The results depend on `arrays` and `n` only, so with a compilation cache on they are kept
    too (`kresling_jax._export.stored`): a later call with the same rows (a basin map run
    again with new tolerances, a longer duration, another damping scale or kick) reads them
    back."""
    run = lambda a: fn(*a[0], n=a[1])  # noqa: E731

    def compute(*arrays):
        outs = []
        for s0 in range(0, n_rows, batch):
            idx = np.minimum(np.arange(s0, s0 + batch), n_rows - 1)
            res = jax.device_get(_export.call(name, run, (tuple(a[idx] for a in arrays), n)))
            outs.append(jax.tree_util.tree_map(lambda x: x[: min(batch, n_rows - s0)], res))
        return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *outs)

    return _export.stored(name, compute, (n, n_rows, batch), tuple(map(np.asarray, arrays)))


@functools.partial(jax.jit, static_argnames=("n",))
def design_statics(designs, *, n):
    """Criterion inputs of design rows ``(D, K)`` (`DESIGN_COLUMNS`: the first four, ``(R0,
    delta0, r_k, r_c)`` with ``delta0`` in radians, enter; the others do not): a dict of
    ``(D,)`` arrays ``h_s``, ``e_s``, ``e_o``, ``ext_above``, ``ok`` (the `WellCriterion`
    fields), ``region``, ``other_height`` (`StableStates`) and the rest lengths ``a0``,
    ``b0``."""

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
    # batch gain nothing from running in lockstep (measured on 2 cores, 8 designs: tracing 0.7 s
    # instead of 1.1 s, compiling 1.45 s instead of 1.75 s, the same 19 ms per call).
    return jax.lax.map(one, designs)


def design_rows(n_rows: int, dtype, **columns) -> np.ndarray:
    """Design rows ``(n_rows, len(DESIGN_COLUMNS))`` of `dtype`: each column named in
    `columns` set to its value (a scalar or ``(n_rows,)``; ``delta0`` in radians), the others
    zero."""
    rows = np.zeros((n_rows, len(DESIGN_COLUMNS)), dtype)
    for name, value in columns.items():
        rows[:, DESIGN_COLUMNS.index(name)] = value
    return rows


def well_criterion_of(st: dict, index=slice(None)) -> WellCriterion:
    """The `WellCriterion` fields of `design_statics` results `st` (rows `index`), as arrays."""
    return WellCriterion(saddle_height=jnp.asarray(st["h_s"][index]),
                         barrier=jnp.asarray(st["e_s"][index]),
                         other_energy=jnp.asarray(st["e_o"][index]),
                         extended_above=jnp.asarray(st["ext_above"][index]),
                         ok=jnp.asarray(st["ok"][index]))


def statics_of(designs: np.ndarray, n: int) -> dict:
    """`design_statics` of NumPy design rows ``(D, len(DESIGN_COLUMNS))`` (`design_rows`), in
    batches of `STATICS_BATCH` through one shared program (per side count `n` and dtype), on
    their `geometry_of` columns."""
    return batched("design_statics", design_statics, n, designs.shape[0], STATICS_BATCH,
                   geometry_of(designs))
