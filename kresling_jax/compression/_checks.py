"""Checks of the arguments of a compression test, on concrete values before anything is
compiled: each error names the argument and its allowed range."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from .._checks import is_traced
from .._types import Array, Float
from ..geometry import Chain
from ._results import TWIST_FIXTURES

MAX_HEIGHT_PER_MODULE = 2.0  # top heights are accepted in (0, 2N]


def check_chain(ch) -> None:
    if not isinstance(ch, Chain):
        raise TypeError(f"ch must be a kresling_jax Chain, got {type(ch).__name__}")
    arrays = (ch.k_vertical, ch.k_diagonal)
    if not is_traced(arrays) and not all(
            bool(np.all(np.asarray(a) == np.asarray(a)[:, :1])) for a in arrays):
        raise ValueError("ch must have uniform trusses within each module (a defect on all n "
                         "trusses of a family or none): a one-sided defect tilts the panels, "
                         "which the axisymmetric compression test does not model")


def check_twist(twist) -> None:
    if twist not in TWIST_FIXTURES:
        raise ValueError(f"twist must be one of {TWIST_FIXTURES}, got {twist!r}")


def check_height(name: str, value, N: int) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} (top-panel height) must be a real number, got {value!r}") from None
    top = MAX_HEIGHT_PER_MODULE * N
    if not math.isfinite(v) or not 0.0 < v <= top:
        raise ValueError(f"{name} (top-panel height, in stress-free module heights) must be in "
                         f"(0, {top:g}] for {N} module(s), got {value!r}")
    return v


def check_heights(heights, N: int, dtype) -> Float[Array, " K"]:
    if not is_traced(heights):
        arr = np.asarray(heights, dtype=float)
        if arr.ndim != 1 or arr.size < 2:
            raise ValueError(f"heights must be a 1-D array of at least 2 top heights, got shape "
                             f"{arr.shape}")
        top = MAX_HEIGHT_PER_MODULE * N
        if not np.all(np.isfinite(arr)) or np.any(arr <= 0) or np.any(arr > top):
            raise ValueError(f"heights (top-panel heights) must lie in (0, {top:g}] for {N} "
                             f"module(s), got {arr.min():g} .. {arr.max():g}")
        d = np.diff(arr)
        if not (np.all(d > 0) or np.all(d < 0)):
            raise ValueError("heights must be strictly monotone (the press moves one way)")
    return jnp.asarray(heights, dtype=dtype)


def check_num(num) -> int:
    if isinstance(num, bool) or not isinstance(num, (int, np.integer)):
        raise TypeError(f"num (number of heights) must be an integer >= 2, got {num!r}")
    if num < 2:
        raise ValueError(f"num (number of heights) must be >= 2, got {num}")
    return int(num)
