"""Frequency response of a chain to base motion, linear (`transmissibility` about a stable
state) and nonlinear (`nonlinear_response`, simulated steady states); docs/model.md, "Frequency
response". Frequencies are angular, ``Ω`` in units of ``sqrt(k_a/m)`` (rad per time unit), as in
`kresling_jax.modes`."""

from ..simulation import STATUS_NAMES as STATUS_NAMES
from ._linear import DIRECTIONS as DIRECTIONS
from ._linear import STATES as STATES
from ._linear import SWEEPS as SWEEPS
from ._linear import LinearSystem as LinearSystem
from ._linear import Transmissibility as Transmissibility
from ._linear import coords_from_state as coords_from_state
from ._linear import damping_matrix as damping_matrix
from ._linear import equilibrium_coords as equilibrium_coords
from ._linear import linear_system as linear_system
from ._linear import loaded_mass_matrix as loaded_mass_matrix
from ._linear import stress_free_system as stress_free_system
from ._linear import stress_free_transmissibility as stress_free_transmissibility
from ._linear import transmissibility as transmissibility
from ._nonlinear import NonlinearResponse as NonlinearResponse
from ._nonlinear import module_chain as module_chain
from ._nonlinear import nonlinear_response as nonlinear_response

__all__ = [
    "DIRECTIONS",
    "LinearSystem",
    "NonlinearResponse",
    "STATES",
    "STATUS_NAMES",
    "SWEEPS",
    "Transmissibility",
    "coords_from_state",
    "damping_matrix",
    "equilibrium_coords",
    "linear_system",
    "loaded_mass_matrix",
    "module_chain",
    "nonlinear_response",
    "stress_free_system",
    "stress_free_transmissibility",
    "transmissibility",
]
