"""kresling_jax: a JAX-accelerated, differentiable simulator of Kresling origami deployment.

Angles are radians throughout the Python API; the CLI and TOML files use degrees.
See README.md for a tour and docs/model.md for the theory.

Submodules and the names below are imported on first use (PEP 562), so ``import kresling_jax``
itself costs next to nothing and the command line can list scenes without importing jax.
"""

from __future__ import annotations

import importlib

from ._runtime.cache import cache_dir as cache_dir
from ._runtime.cache import enable_cache as enable_cache
from ._runtime.xla import prefer_fast_compile as prefer_fast_compile
from ._version import __version__ as __version__

_SUBMODULES = (
    "basins", "compression", "design", "dynamics", "energy", "exchange", "geometry", "loads",
    "modes", "optimize", "plotting", "problems", "reliability", "response", "rotations",
    "scenes", "simulation", "statics",
)
_NAMES = {
    "Chain": "geometry", "KreslingModule": "geometry", "chain": "geometry",
    "module": "geometry", "rest_lengths": "geometry", "stress_free_pose": "geometry",
    "Solution": "simulation", "Status": "simulation", "simulate": "simulation",
    "PathPoint": "statics", "energy_path": "statics", "min_energy_twist": "statics",
    "StableStates": "statics", "region_boundaries": "statics", "stability_sweep": "statics",
    "stable_states": "statics", "compression_test": "compression",
}

__all__ = sorted({*_NAMES, *_SUBMODULES, "cache_dir", "enable_cache", "prefer_fast_compile",
                  "__version__"})


def __getattr__(name: str):
    if name in _SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    if name in _NAMES:
        value = getattr(importlib.import_module(f"{__name__}.{_NAMES[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return __all__
