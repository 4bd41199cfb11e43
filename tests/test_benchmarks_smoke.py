"""Physics cross-check of independent code: the NumPy right-hand side of the classical baseline
(`benchmarks/numpy_reference.py`, explicit truss forces and torques written from docs/model.md)
against `kresling_jax.dynamics.full_vector_field` at random states, with damping, a defect and panel
contact active."""

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from kresling_jax import dynamics, scenes

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import numpy_reference as NR  # noqa: E402


@pytest.mark.parametrize("name", ["fig12c", "single55"])
def test_numpy_reference_matches_full_vector_field(name):
    sc = scenes.get_scene(name)
    ch = sc.chain
    N = ch.num_modules
    rng = np.random.default_rng(1)
    # A compressed pose (half height, stress-free twists) plus random positions, tilts and motion.
    z = 0.5 * np.arange(1, N + 1)
    euler = np.stack([np.cumsum(np.asarray(ch.signed_delta0)), np.zeros(N), np.zeros(N)], -1)
    pos = np.stack([np.zeros(N), np.zeros(N), z], -1)
    y = np.asarray(dynamics.full_state(jnp.asarray(pos), jnp.asarray(euler)))
    y = y + 0.05 * rng.standard_normal(y.shape)
    y[:, 3:7] /= np.linalg.norm(y[:, 3:7], axis=1, keepdims=True)
    # Push the bottom module into panel contact (height below the thickness).
    y[0, 2] = 0.01
    par = NR.params_from_chain(ch)
    expected = np.asarray(jax.jit(dynamics.full_vector_field)(0.0, jnp.asarray(y), ch))
    got = NR.vector_field(par, y)
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10 * np.max(np.abs(expected)))
