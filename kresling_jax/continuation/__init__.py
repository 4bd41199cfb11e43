"""Equilibrium diagrams of a chain (docs/model.md, "Equilibrium paths"): pseudo-arc-length
continuation of every branch connected to the start state, the number of unstable directions
under displacement or force control at every point, limit points and branch points located
by bisection, branch switching at every branch point (`equilibrium_diagram`), and limit
points differentiable in the design by the implicit function theorem (`limit_point`,
`module_limit_loads`, `module_snap_through`). Angles in **radians**.
"""

from ._diagram import equilibrium_diagram as equilibrium_diagram
from ._limits import LimitLoads as LimitLoads
from ._limits import LimitPoint as LimitPoint
from ._limits import limit_point as limit_point
from ._limits import module_limit_loads as module_limit_loads
from ._limits import module_snap_through as module_snap_through
from ._results import CONTROLS as CONTROLS
from ._results import POINT_KINDS as POINT_KINDS
from ._results import Branch as Branch
from ._results import EquilibriumDiagram as EquilibriumDiagram
from ._results import SpecialPoint as SpecialPoint
from ._system import MODELS as MODELS

__all__ = ["CONTROLS", "MODELS", "POINT_KINDS", "Branch", "EquilibriumDiagram", "LimitLoads",
           "LimitPoint", "SpecialPoint", "equilibrium_diagram", "limit_point",
           "module_limit_loads", "module_snap_through"]
