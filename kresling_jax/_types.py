"""Shape aliases and shared types (one place, as in diffrax's `_custom_types.py`).

Shape names used across the package:

- ``N``: number of modules in a chain (``N + 1`` panels, panel 0 is the fixed base);
- ``n``: number of polygon corners (nodes) of every panel;
- ``T``: number of saved times;
- ``B``: a batch axis.
"""

from typing import Any

import jax
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

Scalar = Float[Array, ""]
ScalarLike = float | int | ArrayLike
PyTree = Any
RealLike = float | int | np.floating | jax.Array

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
]
