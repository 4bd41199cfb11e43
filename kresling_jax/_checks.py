"""Argument checks shared by the public functions: whether values are traced, and the allowed
ranges of the physical parameters (checked wherever a value is concrete, before compiling)."""

from __future__ import annotations

import jax


def is_traced(tree) -> bool:
    """Whether any leaf of `tree` is a tracer: the call is inside `jax.jit`, `jax.vmap`,
    `jax.grad`, ..., so its values cannot be checked on the host (the caller checked them)."""
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))
