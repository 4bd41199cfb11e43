"""Shared test helpers: tolerances per dtype and tree comparison."""

import jax
import jax.numpy as jnp
import numpy as np

TOLS = {jnp.float64: dict(rtol=1e-10, atol=1e-12), jnp.float32: dict(rtol=1e-4, atol=1e-6)}


def tree_allclose(a, b, *, rtol=1e-10, atol=1e-12) -> bool:
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    if len(la) != len(lb):
        return False
    return all(np.allclose(np.asarray(x), np.asarray(y), rtol=rtol, atol=atol) for x, y in zip(la, lb))


def central_difference(f, x, eps):
    """Central finite difference of a scalar function of a scalar."""
    return (f(x + eps) - f(x - eps)) / (2 * eps)
