"""Quasi-static analysis (docs/model.md, "Quasi-static analysis").

- the minimum-energy deployment path ``φ*(p3)``, ``E(p3)`` (`min_energy_twist`, `energy_path`)
  and the energy landscape over ``(p3, φ)`` (`energy_landscape`, `energy_map` over designs);
- the stable states of a design with barriers, region I-IV and compaction ratio
  (`stable_states`, fixed-size results that `vmap` and differentiate);
- one-parameter design sweeps (`stability_sweep`) and their region boundaries
  (`region_boundaries`).

Twists here are **radians**. ``φ`` is a module's relative twist (upper panel relative to lower,
``φ = χ δ0`` at rest); docs/model.md's ``γ`` is ``φ - χ δ0`` (zero at the stress-free state).
"""

from ._path import DEFAULT_TWIST_GRID as DEFAULT_TWIST_GRID
from ._path import PathPoint as PathPoint
from ._path import energy_path as energy_path
from ._path import min_energy_twist as min_energy_twist
from ._states import DEFAULT_HEIGHT_GRID as DEFAULT_HEIGHT_GRID
from ._states import DESIGN_PARAMS as DESIGN_PARAMS
from ._states import MAX_STATIONARY as MAX_STATIONARY
from ._states import NUM_NEAR_ONE as NUM_NEAR_ONE
from ._states import REGION_NAMES as REGION_NAMES
from ._states import StableStates as StableStates
from ._states import WellCriterion as WellCriterion
from ._states import classify_region as classify_region
from ._states import energy_landscape as energy_landscape
from ._states import path_stiffness as path_stiffness
from ._states import second_stress_free_state as second_stress_free_state
from ._states import stable_states as stable_states
from ._states import well_criterion as well_criterion
from ._sweeps import RegionBoundaries as RegionBoundaries
from ._sweeps import energy_map as energy_map
from ._sweeps import region_boundaries as region_boundaries
from ._sweeps import stability_sweep as stability_sweep
from ._sweeps import with_design as with_design

__all__ = [
    "DEFAULT_HEIGHT_GRID",
    "DEFAULT_TWIST_GRID",
    "DESIGN_PARAMS",
    "MAX_STATIONARY",
    "NUM_NEAR_ONE",
    "PathPoint",
    "REGION_NAMES",
    "RegionBoundaries",
    "StableStates",
    "WellCriterion",
    "classify_region",
    "energy_landscape",
    "energy_map",
    "energy_path",
    "min_energy_twist",
    "path_stiffness",
    "region_boundaries",
    "second_stress_free_state",
    "stability_sweep",
    "stable_states",
    "well_criterion",
    "with_design",
]
