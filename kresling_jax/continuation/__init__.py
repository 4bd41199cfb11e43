"""Equilibrium paths of a chain: arc-length continuation, stability, bifurcations and branch
switching (docs/model.md, "Equilibrium paths")."""

from ._diagram import equilibrium_diagram as equilibrium_diagram
from ._results import CONTROLS as CONTROLS
from ._results import POINT_KINDS as POINT_KINDS
from ._results import Branch as Branch
from ._results import EquilibriumDiagram as EquilibriumDiagram
from ._results import SpecialPoint as SpecialPoint

__all__ = ["CONTROLS", "POINT_KINDS", "Branch", "EquilibriumDiagram", "SpecialPoint",
           "equilibrium_diagram"]
