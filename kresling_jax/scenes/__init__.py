"""Scenes: one simulation set-up each (structure, defects, initial state, kicks, loads, duration,
what to record), declared in Python (`scene`), loaded from TOML (`load_scene`) or taken from the
presets of the paper's dynamic studies (`PRESETS`, `get_scene`); `run_scene` simulates one and
classifies the outcome of every module.

The conventions a scene leaves open are parameters, each with a stated default (docs/model.md,
"Conventions"): the initial-state rule (`TWIST_RULES`, default ``"min_energy"``), the frame of a
kick's angular velocity (`KICK_FRAMES`, default ``"space"``) and the chain's damping rule
(default ``"critical"``).
"""

from .._checks import MAX_SIDES as MAX_SIDES
from .._presets import DEFAULT_SCENE as DEFAULT_SCENE
from .._presets import PAPER_OUTCOMES as PAPER_OUTCOMES
from .._presets import PRESET_CONVENTIONS as PRESET_CONVENTIONS
from .._presets import PRESETS as PRESETS
from .._presets import list_scenes as list_scenes
from ._equilibrium import Equilibrium as Equilibrium
from ._equilibrium import constrained_equilibrium as constrained_equilibrium
from ._initial import MODEL_CHOICES as MODEL_CHOICES
from ._initial import choose_model as choose_model
from ._initial import initial_pose as initial_pose
from ._initial import initial_state as initial_state
from ._initial import initial_twists as initial_twists
from ._initial import kick_to_space as kick_to_space
from ._outcome import OUTCOMES as OUTCOMES
from ._outcome import ChainCriterion as ChainCriterion
from ._outcome import Outcome as Outcome
from ._outcome import chain_criterion as chain_criterion
from ._outcome import loaded_outcome as loaded_outcome
from ._outcome import outcome_codes as outcome_codes
from ._outcome import outcome_names as outcome_names
from ._outcome import outcome_of as outcome_of
from ._outcome import settled_outcome as settled_outcome
from ._run import SceneRun as SceneRun
from ._run import run_scene as run_scene
from ._scene import KICK_FRAMES as KICK_FRAMES
from ._scene import MAX_SAVES as MAX_SAVES
from ._scene import TWIST_RULES as TWIST_RULES
from ._scene import Scene as Scene
from ._scene import scene as scene
from ._toml import get_scene as get_scene
from ._toml import load_scene as load_scene
from ._toml import scene_from_dict as scene_from_dict
from ._toml import scene_units as scene_units

__all__ = [
    "ChainCriterion",
    "DEFAULT_SCENE",
    "Equilibrium",
    "KICK_FRAMES",
    "MAX_SAVES",
    "MAX_SIDES",
    "MODEL_CHOICES",
    "OUTCOMES",
    "Outcome",
    "PAPER_OUTCOMES",
    "PRESETS",
    "PRESET_CONVENTIONS",
    "Scene",
    "SceneRun",
    "TWIST_RULES",
    "chain_criterion",
    "choose_model",
    "constrained_equilibrium",
    "get_scene",
    "initial_pose",
    "initial_state",
    "initial_twists",
    "kick_to_space",
    "list_scenes",
    "load_scene",
    "loaded_outcome",
    "outcome_codes",
    "outcome_names",
    "outcome_of",
    "run_scene",
    "scene",
    "scene_from_dict",
    "scene_units",
    "settled_outcome",
]
