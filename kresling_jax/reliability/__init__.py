"""Deployment probability under manufacturing scatter: will the structure that is built deploy?

A `Scatter` of independent distributions about a nominal module, chain or scene (twists,
radius, stiffness ratio, every truss's stiffness and damping, release height, kicks) is sampled
from a user's key, and `deployment_probability` releases every sample through the basin engine
(`kresling_jax.basins.basin_cells`), on the axial model where the scatter keeps the chain
axisymmetric and on the full model otherwise. The estimator, its interval, the undecided
samples, the truncation rule and the gradient are explained in docs/model.md, "Deployment
probability".
"""

from ._map import MAP_PARAMS as MAP_PARAMS
from ._map import ProbabilityMap as ProbabilityMap
from ._map import probability_map as probability_map
from ._probability import Gradient as Gradient
from ._probability import Reliability as Reliability
from ._probability import deployment_probability as deployment_probability
from ._probability import sample as sample
from ._probability import widened_interval as widened_interval
from ._probability import wilson_interval as wilson_interval
from ._scatter import DISTRIBUTIONS as DISTRIBUTIONS
from ._scatter import GRAD_PARAMS as GRAD_PARAMS
from ._scatter import TRUSS_SCOPES as TRUSS_SCOPES
from ._scatter import Samples as Samples
from ._scatter import Scatter as Scatter
from ._scatter import Spread as Spread

__all__ = [
    "DISTRIBUTIONS", "GRAD_PARAMS", "MAP_PARAMS", "TRUSS_SCOPES", "Gradient",
    "ProbabilityMap", "Reliability", "Samples", "Scatter", "Spread", "deployment_probability",
    "probability_map", "sample", "widened_interval", "wilson_interval",
]
