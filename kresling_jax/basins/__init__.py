"""Basin-of-attraction maps: where does a released module settle? (docs/model.md, "The
paper's scenes", scene 5.)

A map is a grid of **designs** (one or two parameters: ``delta0``, ``R0``, ``r_k``, the damping
scale, or the top panel's initial angular velocity ``omega2``) × **initial compressions**. Every
cell is one module (or a chain of ``N`` identical modules) released from rest at height
``p3_0 = compression`` (every module), at its minimum-energy twist, with the chain's default
damping (docs/model.md, "Defaults"), optionally with panel contact (``contact_stiffness``,
``thickness``: as `kresling_jax.chain`; the paper presets use ``k_c = 100``, ``t0 = 0.02``) and a
kick of the top panel (``kick_velocity``, ``kick_omega``, space frame, as a
`kresling_jax.scenes` kick; ``omega2`` sweeps its E2 component). A chain map with contact and
``damping_scale = 1`` is the physics of the paper presets (same initial state, same forces:
tested against `kresling_jax.dynamics` and `kresling_jax.scenes.initial_state`).

**Classification (rigorous energy criterion).** Let ``h_s`` be the saddle height of the design's
minimum-energy path ``E(p3)`` and ``E_s = E(h_s)`` its energy (from
`kresling_jax.statics.stable_states`; for a monostable design the flat state ``p3 = 0`` plays the
saddle, it separates the stress-free state from its mirror image). Any axisymmetric state at
height ``h_s`` has strain energy ``U ≥ E_s`` (``E`` is the minimum of ``U`` over the twist), and
the total energy of the damped motion never rises, so once a cell's total energy is below
``E_s`` no module can cross ``h_s`` any more (``E`` is even in ``p3``, so ``|p3|`` is used, and
the mirror side counts as the same well; `inverted` flags it). For a chain with ``S`` modules
on the other side of the saddle, crossing needs ``E_s + (S - 1) E_o`` at least (every other
module on that side holds at least the other state's energy ``E_o``), which is the threshold
used. A cell is **decided** at the first accepted step below the threshold and its run stops
there; its label is the number of modules on the stress-free side of ``h_s`` (one module:
``1`` = deployed, the well of the stress-free state ``p3 = 1``; ``0`` = the other stable state).
Cells not decided by the horizon, or whose solve failed, are labelled ``-1`` and get a
per-cell `status` code (`CELL_STATUS`): never a guess. With panel contact the barrier includes
the contact energy at the saddle height (a monostable design's flat state: ``½ k_c n t0²``).

**Adaptive horizon.** Each lane's horizon is `t1` first; a cell still undecided there carries on
in its lane up to `t_max` (default 3e5), while decided cells have already left the pool, so only
the slow cells pay. The steps up to `t1` are the same, so cells decided by `t1` are bit-identical
to a map with ``t_max = t1``. **Why cells are slow:** near ``δ0 = 67.5°`` (``n = 8``,
``R0 = 0.917``) the second stable state merges with the stress-free one (the zero-stiffness
point). There the minimum-energy path is an almost-mechanism: the truss lengths are stationary
along it to first order, so the strain energy grows only as the fourth power of the distance
``s`` along the path, and the Rayleigh damping, which acts on truss length rates
``L̇ = (dL/ds) ṡ ∝ s ṡ``, vanishes to the same order. A released cell first loses its energy
fast, then keeps swinging along the path over both wells and the saddle between them (at
``t = 1000`` and ``δ0 = 67°``: ``p3`` between 0.92 and 1.04 around wells at 0.986 and 1, rates
``ṗ3 ≈ 2e-3``): a quartic oscillator with damping ``∝ s² ṡ²`` whose energy decays only
algebraically, ``dE/dt ∝ -E^{3/2}``, ``E ∝ t^-2`` (measured: exponent 2.2), while the barrier
vanishes as ``E_s ∝ d⁴`` with ``d = 67.5° - δ0`` (4.5e-10 at 67°, 3.7e-8 at 66°). The decision
time is then ``∝ d^-2``: measured ``t ≈ 1.9e4 / d²`` (``d`` in degrees: 1.7e3 at 64°, 8.7e3 at
66°, 7.7e4 at 67°; the same for every compression of a design, so it is the design, not cells
starting near the saddle). The default cap decides every cell with ``d ≳ 0.26°`` (the region-IV
side, ``δ0 > 67.5°``, is the mirror image); closer to 67.5° a rigorous label needs
``t ≈ 1.9e4 / d²``, which `t_max` may be raised to. Exactly at the merge the design is
monostable and every cell is decided at once.

The criterion bounds ``U`` on axisymmetric states; with the full 6-DOF model a path through
off-axis states could in principle pass lower, so there it is the axisymmetric barrier.

**Integration.** A purpose-built batched explicit Runge-Kutta integrator (the Butcher tableaux of
diffrax's Tsit5, Dopri5, Bosh3, Dopri8; the same error norm and I-controller as
`diffrax.PIDController`; ``_lanes.py``, free of Kresling physics: the system, its observables and
its stopping event are its arguments) advances a pool of ``W`` lanes in one compiled program (a
`lax.while_loop` per pool width: once the queue is empty the pool halves whenever half of its lanes
are idle; or one width throughout, see "Pool"). Every lane holds one cell; a lane whose cell is
decided (or fails, or reaches ``t_max``) writes its result and is refilled from the chunk's queue
every few steps, so decided cells stop costing work and the loop runs until the queue is empty.
Cells decided at ``t = 0`` never enter the pool. Both right-hand sides take their forces from
`jax.grad` of a lane-wise potential energy and Rayleigh function (the axial one with all ``n``
trusses of a family alike and ``cos φ``, ``sin φ`` carried as states; tested against the dynamics of
`kresling_jax.dynamics`).

**Pool** (`pool` of `basin_map`). Every pool width is a `lax.while_loop` of its own, with its
own copy of the Runge-Kutta step (the stages of a step loop over one copy of the right-hand
side), and compiling them dominates a small map. ``"halving"`` runs the chunk's slow tail on ever
narrower pools (``W, W/2, ...`` down to 8 lanes: 512 → 8 is 7 loops for the axial model, 64 → 8
is 4 for the full one); ``"single"`` keeps the full width to the end (one loop), and pays for it
only in the tail, where the idle lanes of a wide pool are still stepped. Measured in one process
on a 2-core CPU (`benchmarks/basin_pools.py`; compile s including the design statics, solve s;
halving / single):

| map | cells | lanes | compile | solve |
|---|---|---|---|---|
| axial, 12 δ0 × 10 compressions (a notebook's quick map) | 120 | 128 | 12.8 / 6.8 | 0.14 / 0.29 |
| axial, 250 δ0 40..60° × 200 compressions | 50,000 | 512 | 17.4 / 8.1 | 1.64 / 1.65 |
| axial, δ0 60..70° × 100, t_max 2e4 (slow cells) | 2,000 | 512 | 14.9 / 7.1 | 9.85 / 9.72 |
| full, 20 δ0 × 20 compressions, one module, t1 600 | 400 | 64 | 15.4 / 7.8 | 0.97 / 1.34 |
| full, δ0 60..70° × 25, t_max 2e4 (slow cells) | 200 | 64 | 12.8 / 11.9 | 9.94 / 10.6 |

The solve time a single pool loses is spent in the chunk's tail, where its idle lanes are still
stepped, not in every cell: 0.01 s on the 50,000-cell map, none measurable on the axial map of
slow cells, 0.4 to 0.9 s on the full-model maps. Over three runs of the benchmark halving's
longer compile (6 to 11 s, once 1 s: compile times varied by up to 2× from run to run on that
machine) paid back after 39 chunks at the earliest for the axial model, and after 12 to 30
chunks for the full one (once after 1). ``"auto"`` takes ``"single"`` below 524,288 cells per
device (8 chunks of the default size), every chunk's share of the call together (the program
compiles once and solves every chunk), and ``"halving"`` from there on. A pool narrower than 16
lanes has one width either way. The results are bit-identical (every lane integrates its own
cell with its own step size; tested, and checked on the maps above: labels), so the strategy
is not part of the chunks' fingerprint.

**Scale.** Cells are processed in chunks of `chunk_size` cells (one compiled program per chunk
shape; each device's share is padded to a bucket size, 16 rows or at most 25 % more, rows that
never enter the pool, so nearby map sizes share the program); with `out_dir` every finished
chunk is written atomically and a rerun resumes from the chunks on disk (a finished map is
never recomputed). Each chunk is split over all
`jax.devices()`: with ``partition="shard_map"`` (default) every device runs its own pool on its
share (no communication inside the solve); ``"auto"`` instead hands one global pool to XLA's
automatic partitioner (reported far slower for adaptive while-loops,
https://github.com/patrick-kidger/diffrax/issues/407; measured in
``benchmarks/basin_throughput.py``). The tolerances, horizons, step budget and contact
parameters are traced arguments of that program: a new ``rtol`` or ``t_max`` does not recompile.
With a compilation cache on, the pool (in one process, on any number of its devices) and the
design statics and initial twists are serialized programs (`kresling_jax._export`): a later
process neither traces nor compiles them. On a CPU the cells run fastest over one device per
core (``jax.config.update("jax_num_cpu_devices", os.cpu_count())`` before any JAX work; the
``kresling basin`` command does it itself, ``--devices``): on 2 cores a 50,000-cell map solves
at about 49,000 cells per second against 23,000 on one device. The statics of the map's designs
and its cells' initial twists are kept as results too (they depend on the designs and
compressions only): a map computed again, or with a new tolerance, horizon, damping scale or
kick, reads them back and solves its cells only.

**Several processes** (several hosts, or one process per GPU): call
`jax.distributed.initialize` in every process before anything else (the ``kresling basin``
command does, see docs/launch.md), then call `basin_map` with the same arguments in every
process. `jax.devices()` then lists every process's devices and every chunk is split over all
of them: each process builds its part of the chunk from its own rows (every process computes
the same statics, so no input crosses between hosts), the pools run as on one host, and the
per-cell results are gathered to every process after each chunk. Only process 0 reads and
writes `out_dir` (the chunk files and ``basin.npz``; the other processes need no access to it),
so there is no race on a shared file system; every process returns the same `BasinMap`. The
chunks do not depend on the number of devices or processes, so a map started on one layout
resumes on any other, and the labels are bit-identical to a one-process run on as many
devices.

**Package layout.** `basin_map` (``_map.py``) and its result `BasinMap`, `save`, `load`
(``_result.py``) are the public face; behind them: the physics-free lane-pool Runge-Kutta
integrator (``_lanes.py``), the lane-wise physics of the axial and the full model
(``_axial.py``, ``_full.py``), the energy criterion and one chunk through the pool
(``_solve.py``), the design statics and initial states (``_designs.py``), the chunk store with
fingerprints and resume (``_store.py``), the partitioning over devices and processes
(``_partition.py``), the progress line (``_progress.py``), and the independent NumPy/scipy
reference route (``_reference.py``).
"""

from ._axial import _axial_augment as _axial_augment
from ._axial import _axial_energy as _axial_energy
from ._axial import _axial_reduce as _axial_reduce
from ._axial import _axial_rhs as _axial_rhs
from ._designs import _prepare as _prepare
from ._full import _full_energy as _full_energy
from ._full import _full_rhs as _full_rhs
from ._map import BASIN_MODELS as BASIN_MODELS
from ._map import BASIN_PARAMS as BASIN_PARAMS
from ._map import BASIN_POOLS as BASIN_POOLS
from ._map import BASIN_SOLVERS as BASIN_SOLVERS
from ._map import basin_map as basin_map
from ._partition import PARTITIONS as PARTITIONS
from ._reference import numpy_axial_energy as numpy_axial_energy
from ._reference import numpy_axial_rhs as numpy_axial_rhs
from ._reference import scipy_cell as scipy_cell
from ._result import _ARRAY_FIELDS as _ARRAY_FIELDS
from ._result import CELL_STATUS as CELL_STATUS
from ._result import DECIDED as DECIDED
from ._result import DEFAULT_T_MAX as DEFAULT_T_MAX
from ._result import MAX_STEPS as MAX_STEPS
from ._result import NONFINITE as NONFINITE
from ._result import STATICS_FAILED as STATICS_FAILED
from ._result import UNDECIDED as UNDECIDED
from ._result import BasinMap as BasinMap
from ._result import load as load
from ._result import save as save
from ._solve import _Cells as _Cells

# The public face; the private names above are kept importable for the tests, benchmarks and
# notebooks that reach into the integrator's physics and the design statics.
__all__ = [
    "BASIN_MODELS", "BASIN_PARAMS", "BASIN_POOLS", "BASIN_SOLVERS", "CELL_STATUS", "DECIDED",
    "DEFAULT_T_MAX", "MAX_STEPS", "NONFINITE", "PARTITIONS", "STATICS_FAILED", "UNDECIDED",
    "BasinMap", "basin_map", "load", "numpy_axial_energy", "numpy_axial_rhs", "save", "scipy_cell",
]
