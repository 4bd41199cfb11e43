"""The most compact release of one module (n = 8, R0 = 0.917, δ0 = 55°) that deploys with
probability at least 0.99 when its twist is made to ±0.2° (one standard deviation) and its
release height to ±0.005, certified by the 95 % interval
(`kresling_jax.problems.reliable_compaction`).

    python examples/reliable_compaction.py
"""

import math

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import kresling_jax as kj  # noqa: E402
from kresling_jax.problems import reliable_compaction  # noqa: E402
from kresling_jax.reliability import Scatter  # noqa: E402

scatter = Scatter(delta0=math.radians(0.2), compression=0.005)
res = reliable_compaction(scatter, base=kj.module(delta0=math.radians(55.0)), target=0.99,
                          num_samples=400, key=0)
for c, p, (lo, hi) in zip(res.compressions, res.probability, res.ci95):
    mark = "  certified" if lo >= res.target else ""
    print(f"release height {c:.2f}: P = {p:.4f}  95 % [{lo:.4f}, {hi:.4f}]{mark}")
print(f"lowest certified release height: {res.height:.2f}" if np.isfinite(res.height)
      else "no release height of the grid is certified")
