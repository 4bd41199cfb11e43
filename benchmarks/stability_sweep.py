"""Time a δ0 sweep of stable states and regions (docs/model.md, "The paper's scenes", scene 2) as
one batched computation.

    python benchmarks/stability_sweep.py [NUM_DESIGNS]

Compilation is timed separately; the run time is the median of 5 repeats.
"""

import math
import statistics
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

from kresling_jax import module  # noqa: E402
from kresling_jax.statics import region_boundaries, stability_sweep  # noqa: E402


def main(num: int = 300) -> None:
    base = module(n=8, R0=0.917, delta0=math.radians(55.0))
    values = jnp.radians(jnp.linspace(10.0, 85.0, num))
    print(f"device: {jax.devices()[0]}, {num} designs, float64")
    t0 = time.perf_counter()
    states = jax.block_until_ready(stability_sweep("delta0", values, base))
    print(f"first call (compile + run): {time.perf_counter() - t0:.2f} s")
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        states = jax.block_until_ready(stability_sweep("delta0", values, base))
        times.append(time.perf_counter() - t0)
    print(f"sweep: median {statistics.median(times):.3f} s, min {min(times):.3f} s")
    t0 = time.perf_counter()
    b = region_boundaries("delta0", values, base, sweep=states)
    print(f"boundaries (first call, incl. compile): {time.perf_counter() - t0:.2f} s:",
          ", ".join(f"{math.degrees(v):.3f}°" for v in b.value))


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 300)
