"""Basin-of-attraction maps: where does a released module (or chain) settle?

`basin_map` labels every cell of a grid of designs × initial compressions, `basin_cells` the
cells of any design rows, by the rigorous energy criterion (never a guess), in one compiled,
chunked, resumable program over every device and process. The criterion, the adaptive horizon,
the lane pool and the chunks are explained in docs/model.md ("Outcome and basin criterion" and
"Basin maps"); how to run a map over several processes in docs/launch.md.
"""

import warnings as _warnings

from ._designs import DESIGN_COLUMNS as DESIGN_COLUMNS
from ._designs import design_rows as design_rows
from ._map import BASIN_MODELS as BASIN_MODELS
from ._map import BASIN_PARAMS as BASIN_PARAMS
from ._map import basin_cells as basin_cells
from ._map import basin_map as basin_map
from ._options import BASIN_POOLS as BASIN_POOLS
from ._options import BASIN_SOLVERS as BASIN_SOLVERS
from ._options import DEFAULT_T_MAX as DEFAULT_T_MAX
from ._options import Contact as Contact
from ._options import Integrator as Integrator
from ._options import Kick as Kick
from ._options import Pool as Pool
from ._options import Storage as Storage
from ._partition import PARTITIONS as PARTITIONS
from ._reference import numpy_axial_energy as numpy_axial_energy
from ._reference import numpy_axial_rhs as numpy_axial_rhs
from ._reference import scipy_cell as scipy_cell
from ._result import CELL_STATUS_NAMES as CELL_STATUS_NAMES
from ._result import AbstractBasinResult as AbstractBasinResult
from ._result import BasinCells as BasinCells
from ._result import BasinMap as BasinMap
from ._result import CellStatus as CellStatus
from ._result import load as load
from ._result import save as save

# The status names of the previous release, kept for one release: `CELL_STATUS` is
# `CELL_STATUS_NAMES`, the ints are positions in it.
_DEPRECATED = {"CELL_STATUS": ("CELL_STATUS_NAMES", CELL_STATUS_NAMES),
               **{old: (f"CELL_STATUS_NAMES.index({name!r})", CELL_STATUS_NAMES.index(name))
                  for old, name in (("DECIDED", "decided"), ("UNDECIDED", "undecided_by_t_max"),
                                    ("MAX_STEPS", "max_steps"), ("NONFINITE", "nonfinite"),
                                    ("STATICS_FAILED", "statics_failed"))}}


def __getattr__(name: str):
    if name in _DEPRECATED:
        new, value = _DEPRECATED[name]
        _warnings.warn(f"kresling_jax.basins.{name} is deprecated and will be removed in the "
                       f"next release: use {new} (and `CellStatus`)", DeprecationWarning,
                       stacklevel=2)
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "BASIN_MODELS", "BASIN_PARAMS", "BASIN_POOLS", "BASIN_SOLVERS", "CELL_STATUS_NAMES",
    "DEFAULT_T_MAX", "DESIGN_COLUMNS", "PARTITIONS", "AbstractBasinResult", "BasinCells",
    "BasinMap", "CellStatus", "Contact", "Integrator", "Kick", "Pool", "Storage", "basin_cells",
    "basin_map", "design_rows", "load", "numpy_axial_energy", "numpy_axial_rhs", "save",
    "scipy_cell",
]
