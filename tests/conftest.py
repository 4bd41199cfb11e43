"""Test configuration: float64 by default (float32 cases are explicit), as in diffrax."""

import jax

jax.config.update("jax_enable_x64", True)
