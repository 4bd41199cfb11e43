"""kresling_jax: a JAX-accelerated, differentiable simulator of Kresling origami deployment.

Angles are radians throughout the Python API; the CLI and TOML files use degrees.
See README.md for a tour.
"""

from . import dynamics, energy, geometry, rotations, simulation, statics
from .geometry import Chain, KreslingModule, chain, module, rest_lengths, stress_free_pose
from .simulation import Solution, Status, simulate
from .statics import PathPoint, energy_path, min_energy_twist
from .statics import StableStates, region_boundaries, stability_sweep, stable_states
from . import modes  # noqa: E402  (statics -> modes)
from . import scenes  # noqa: E402
from . import basins, design, optimize, problems  # noqa: E402  (on top of the above)

__version__ = "0.1.0"
