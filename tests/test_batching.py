"""Sweeps padded to bucket sizes: one program for nearby lengths, the same numbers."""

import jax.numpy as jnp
import numpy as np
import pytest

import kresling_jax as kj
from kresling_jax import _export, modes, statics
from kresling_jax._batching import bucket_size, pad_leading, take_leading


@pytest.mark.parametrize("n", [1, 15, 16, 17, 33, 100, 1000, 5001, 70_000])
def test_bucket_sizes(n):
    size = bucket_size(n)
    assert size >= n and (size == 16 or size <= 1.25 * n)
    assert bucket_size(size) == size  # a bucket is its own bucket


def test_pad_and_take_round_trip():
    tree = {"a": jnp.arange(5.0), "b": jnp.ones((5, 2)), "s": jnp.asarray(3.0), "name": "x"}
    padded = pad_leading(tree, 8)
    assert padded["a"].shape == (8,) and padded["b"].shape == (8, 2)
    assert float(padded["a"][-1]) == 4.0 and padded["s"].shape == () and padded["name"] == "x"
    back = take_leading(padded, 5)
    assert np.array_equal(back["a"], tree["a"]) and np.array_equal(back["b"], tree["b"])


def test_sweeps_of_one_bucket_agree():
    base = kj.module()
    # Bucket 64, the statics and modes tests' 60-design sweep's (and the README's): the
    # suite compiles it once.
    values = jnp.radians(jnp.linspace(10.0, 85.0, 61))
    long = statics.stability_sweep("delta0", values, base)
    short = statics.stability_sweep("delta0", values[:57], base)  # same bucket (64)
    assert bucket_size(61) == bucket_size(57) == bucket_size(60) == 64
    assert long.region.shape == (61,) and short.region.shape == (57,)
    for name in ("region", "other_height", "saddle_energy", "barrier_deploy"):
        assert np.array_equal(np.asarray(getattr(long, name))[:57],
                              np.asarray(getattr(short, name)), equal_nan=True), name
    # Against the unpadded computation, traced and compiled the ordinary way (the sweeps
    # above ran as serialized programs: the suite runs with a compilation cache): equal to
    # rounding.
    direct = statics._sweep_program(base, jnp.asarray(0), values, statics.DEFAULT_HEIGHT_GRID,
                                    statics.DEFAULT_TWIST_GRID)
    np.testing.assert_array_equal(long.region, direct.region)
    np.testing.assert_allclose(long.saddle_energy, direct.saddle_energy, rtol=1e-12,
                               atol=1e-15)
    ms = modes.modal_sweep("delta0", values[:57], base, short)
    assert ms.axial_A.shape == (57,) and bool(jnp.all(ms.valid_A))
    # This process ran both sweeps as serialized programs (a later one skips their tracing).
    for name in ("stability_sweep", "modal_sweep"):
        assert any(p.name.startswith(f"{name}-") and got is not None
                   for p, got in _export._LOADED.items()), name
