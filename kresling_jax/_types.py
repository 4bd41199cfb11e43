"""Shape aliases and shared types (one place, as in diffrax's `_custom_types.py`).

Shape names used across the package:

- ``N``: number of modules in a chain (``N + 1`` panels, panel 0 is the fixed base);
- ``n``: number of polygon corners (nodes) of every panel;
- ``T``: number of saved times;
- ``B``: a batch axis.
"""

from collections.abc import Sequence
from typing import Any

import jax
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

Scalar = Float[Array, ""]
ScalarLike = float | int | ArrayLike
PyTree = Any
RealLike = float | int | np.floating | jax.Array



def member_names(enumeration, names: Sequence[str], item) -> np.ndarray:
    """The member names of a concrete `equinox.Enumeration` item, elementwise for a batched one
    (shape of the batch; a string array). `names` lists the enumeration's members in their
    order (each result-code enumeration of the package keeps such a tuple beside it)."""
    hits = np.stack([np.asarray(item == getattr(enumeration, n)) for n in names], axis=-1)
    if not np.all(np.any(hits, axis=-1)):
        raise ValueError(f"{names} does not list every member of {enumeration.__name__}")
    return np.asarray(names)[np.argmax(hits, axis=-1)]


__all__ = [
    "Array",
    "ArrayLike",
    "Bool",
    "Float",
    "Int",
    "PyTree",
    "RealLike",
    "Scalar",
    "ScalarLike",
    "member_names",
]
