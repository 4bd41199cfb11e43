"""The runtime wing: how the package's programs are compiled, kept and batched, apart from what
they compute.

The numerics (geometry, energy, dynamics, simulation, statics, modes, compression, loads,
response, the basin integrator) are plain `jax.jit` / `equinox.filter_jit` code and import
nothing from here. The public entry points that a user waits on apply this wing from outside:
`kresling_jax.scenes.run_scene`, `kresling_jax.basins.basin_map`,
`kresling_jax.design.value_and_grad` and the command line.

- `cache`: JAX's persistent compilation cache in a per-user folder (`enable_cache`), held to a
  size cap;
- `programs`: serialized programs (`jax.export`) so that a later process skips tracing too,
  compilation ahead of a call (optionally in another thread), and stored results of
  computations whose inputs repeat between commands;
- `xla`: XLA's faster-compiling CPU emitters (`prefer_fast_compile`);
- `batching`: leading axes padded to a few bucket sizes, and rows computed in fixed-size batches,
  so that nearby sizes share one compiled program.

How much each of these saves is measured in ``benchmarks/latency.py``.
"""

from .cache import cache_dir as cache_dir
from .cache import enable_cache as enable_cache
from .xla import prefer_fast_compile as prefer_fast_compile
