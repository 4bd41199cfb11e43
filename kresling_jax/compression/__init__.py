"""Quasi-static compression tests of a chain (docs/model.md, "Compression tests").

A press holds the top panel at a prescribed height and moves it slowly (displacement control),
its twist free or locked (`TWIST_FIXTURES`); the chain follows its stable equilibria, snapping
where the followed branch ends. `compression_path` traces the path (jitted, differentiable in
the design where it is smooth); `compression_test` adds the snaps, limit points of the force,
force-free states and the work of the press (concrete). Angles in **radians**.
"""

from ._checks import MAX_HEIGHT_PER_MODULE as MAX_HEIGHT_PER_MODULE
from ._events import compression_test as compression_test
from ._events import default_stop as default_stop
from ._events import path_events as path_events
from ._path import compression_path as compression_path
from ._results import EVENT_KINDS as EVENT_KINDS
from ._results import LIMIT_KINDS as LIMIT_KINDS
from ._results import TWIST_FIXTURES as TWIST_FIXTURES
from ._results import CompressionPath as CompressionPath
from ._results import CompressionTest as CompressionTest
from ._results import EquilibriumPoints as EquilibriumPoints
from ._results import ForceFreeStates as ForceFreeStates
from ._results import LimitKind as LimitKind
from ._results import LimitPoints as LimitPoints
from ._results import PathEvent as PathEvent
from ._results import Snaps as Snaps

__all__ = [
    "EVENT_KINDS", "LIMIT_KINDS", "MAX_HEIGHT_PER_MODULE", "TWIST_FIXTURES", "CompressionPath",
    "CompressionTest", "EquilibriumPoints", "ForceFreeStates", "LimitKind", "LimitPoints",
    "PathEvent", "Snaps", "compression_path", "compression_test", "default_stop", "path_events",
]
