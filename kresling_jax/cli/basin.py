"""``kresling basin``: a basin-of-attraction map over a design parameter × initial compression.

Angles are **degrees** here (converted to radians for `kresling_jax.basins.basin_map`). The map's
chunks, its data file ``basin.npz`` (self-describing: entry ``metadata``) and its figure
``basin.png`` go to ``--out``; rerunning the same command there resumes an interrupted map
(finished chunks are never recomputed; it says ``resuming: K of M chunks already in DIR``, and a
Ctrl-C says how many chunks were saved). Cells still undecided at ``--t1`` carry on up to
``--t-max`` (the adaptive horizon); how many cells remain undecided is reported (JSON field
``undecided``, and a line on stderr when there are any).

Several processes (docs/launch.md): ``--coordinator HOST:PORT --num-processes P --process-id I``
(all three, in every process) start `jax.distributed` before anything is computed; without them
it is started only inside a launcher that runs several processes (``srun`` with more than one
task, Open MPI's ``mpirun``, or ``JAX_COORDINATOR_ADDRESS`` set), never on a plain machine. The
map is then split over every process's devices; process 0 alone writes ``--out`` and prints
the result, the other processes print nothing on success. A process that does not reach the
coordinator (or whose peers do not all arrive) within ``--coordinator-timeout`` seconds
(default 120) exits with status 2 and a one-line message.

Cores: on the CPU backend a map is split over one JAX device per core that the process may
use (``--devices``, default: all of them, in a run of one process; the map's cells are
independent, so each device solves its share on its own core). A device count already given
(``XLA_FLAGS=--xla_force_host_platform_device_count=K``, ``jax_num_cpu_devices``) or several
processes keep theirs. The labels do not depend on the count.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import threading
from pathlib import Path

import numpy as np

from .. import _io
from .._checks import check_delta0, check_grid, check_real
from ..basins import (
    BASIN_PARAMS,
    BASIN_POOLS,
    BASIN_SOLVERS,
    CELL_STATUS_NAMES,
    DEFAULT_T_MAX,
    Contact,
    Integrator,
    Kick,
    Pool,
    Storage,
    basin_map,
)
from ..basins._store import _ChunkStore
from . import JSON_HELP, SUMMARIES
from ._common import (
    COMPRESSION,
    FINITE,
    NONNEGATIVE,
    POSITIVE,
    THICKNESS,
    TOLERANCE,
    add_design_options,
    add_units_option,
    check_design,
    convert_output,
    count,
    output_dir,
    print_json,
    units_of,
    warn_if_radians,
)

DEFAULT_COORDINATOR_TIMEOUT = 120.0  # seconds every process may take to reach the coordinator


def register(sub) -> None:
    p = sub.add_parser("basin", help=SUMMARIES["basin"],
                       description="Release every cell of a grid of designs × initial "
                       "compressions from rest and classify where it settles (rigorous energy "
                       "criterion; -1 = undecided by --t-max or failed). Angles in degrees.")
    p.add_argument("--param", choices=BASIN_PARAMS, default="delta0",
                   help="design parameter swept (default delta0): delta0 (degrees), R0 "
                   "(stress-free heights), r_k, damping (scale of the default damping) or "
                   "omega2 (W2 of --kick-omega, rad per unit time)")
    p.add_argument("--start", type=FINITE, required=True,
                   help="first parameter value (degrees for delta0)")
    p.add_argument("--stop", type=FINITE, required=True,
                   help="last parameter value (degrees for delta0)")
    p.add_argument("--num", type=count(1), required=True, help="number of parameter values")
    p.add_argument("--compression-start", type=COMPRESSION, default=0.05,
                   help="first initial height, fraction of the stress-free one, in (0, 2] "
                   "(default 0.05)")
    p.add_argument("--compression-stop", type=COMPRESSION, default=0.95,
                   help="last initial height (default 0.95)")
    p.add_argument("--compression-num", type=count(1), default=100,
                   help="number of initial heights (default 100)")
    p.add_argument("--modules", type=count(1), default=1,
                   help="modules in the chain (default 1)")
    add_design_options(p, delta0_help="stress-free twist in degrees when not swept")
    p.add_argument("--t1", type=POSITIVE, default=1000.0,
                   help="first horizon (default 1000); cells undecided there carry on")
    p.add_argument("--t-max", type=POSITIVE, default=None,
                   help="cap of the adaptive horizon: cells undecided at --t1 run on up to it "
                   f"(default max({DEFAULT_T_MAX:g}, --t1); --t-max equal to --t1 turns it off)")
    p.add_argument("--contact-stiffness", type=NONNEGATIVE, default=0.0,
                   help="panel-contact stiffness k_c (default 0: off; the paper presets use 100)")
    p.add_argument("--thickness", type=THICKNESS, default=0.02,
                   help="panel-contact thickness t0, in (0, 1) (default 0.02)")
    p.add_argument("--kick-velocity", type=FINITE, nargs=3, default=(0.0, 0.0, 0.0),
                   metavar=("V1", "V2", "V3"),
                   help="initial velocity of the top panel (default 0 0 0)")
    p.add_argument("--kick-omega", type=FINITE, nargs=3, default=(0.0, 0.0, 0.0),
                   metavar=("W1", "W2", "W3"),
                   help="initial space-frame angular velocity of the top panel, rad per unit "
                   "time (default 0 0 0; --param omega2 sweeps W2; off-axis kicks use the "
                   "full model)")
    p.add_argument("--model", choices=("auto", "axial", "full"), default="auto",
                   help="auto (default: axial for axisymmetric cells, full with an off-axis "
                   "kick), axial or full")
    p.add_argument("--solver", choices=BASIN_SOLVERS, default="tsit5",
                   help="explicit Runge-Kutta solver (default tsit5)")
    p.add_argument("--rtol", type=TOLERANCE, default=1e-6,
                   help="relative tolerance, in (0, 1) (default 1e-6)")
    p.add_argument("--atol", type=TOLERANCE, default=1e-8,
                   help="absolute tolerance, in (0, 1) (default 1e-8)")
    p.add_argument("--precision", choices=("f64", "f32"), default="f64",
                   help="floating-point precision (default f64)")
    p.add_argument("--chunk-size", type=count(1), default=65536, help="cells per chunk")
    p.add_argument("--lanes", type=count(1), default=None,
                   help="integrator lanes per device (default 512 axial, 64 full)")
    p.add_argument("--pool", choices=BASIN_POOLS, default="auto",
                   help="lane-pool strategy: auto (default: single below 524288 cells per "
                   "device, else halving), halving (narrower pools for "
                   "the slow tail: fastest solve) or single (one width: fastest compile); "
                   "the results are the same")
    p.add_argument("--partition", choices=("shard_map", "auto", "none"), default="shard_map",
                   help="how chunks are split over the JAX devices (default shard_map)")
    p.add_argument("--devices", type=count(1), default=None, metavar="K",
                   help="CPU devices (one core each) to split the map over (default: one per "
                   "core this process may use, unless XLA_FLAGS sets a count or the run has "
                   "several processes)")
    p.add_argument("--out", required=True, help="output directory (resumed if it holds chunks "
                   "of the same map)")
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.add_argument("--progress", action="store_true", help="progress line on stderr")
    add_units_option(p)
    g = p.add_argument_group("several processes (all three or none; docs/launch.md)")
    g.add_argument("--coordinator", metavar="HOST:PORT", default=None,
                   help="address of process 0's coordinator, the same in every process")
    g.add_argument("--num-processes", type=int, default=None, metavar="P",
                   help="number of processes of the run")
    g.add_argument("--process-id", type=int, default=None, metavar="I",
                   help="this process's index, 0 .. P-1 (process 0 writes --out)")
    g.add_argument("--coordinator-timeout", type=float, default=DEFAULT_COORDINATOR_TIMEOUT,
                   metavar="S", help="seconds to wait for every process to reach the "
                   f"coordinator before giving up (default {DEFAULT_COORDINATOR_TIMEOUT:g})")
    p.set_defaults(func=_run)


def cluster_environment() -> str | None:
    """The launcher of a multi-process run this process is part of, or None: ``"slurm"``
    (inside an ``srun`` step of more than one task), ``"openmpi"`` (``mpirun`` of more than
    one rank) or ``"jax"`` (``JAX_COORDINATOR_ADDRESS`` set; the rest as jax reads it). A plain
    machine, or a SLURM allocation outside ``srun``, gives None."""
    env = os.environ

    def count(value):
        try:
            return int(value)
        except (TypeError, ValueError):
            return 1

    # The variables jax's own cluster detection reads (Slurm, Open MPI), and more than one task.
    slurm = ("SLURM_JOB_ID", "SLURM_STEP_NODELIST", "SLURM_NTASKS", "SLURM_PROCID",
             "SLURM_LOCALID")
    if all(k in env for k in slurm) and count(
            env.get("SLURM_STEP_NUM_TASKS", env["SLURM_NTASKS"])) > 1:
        return "slurm"
    if "OMPI_MCA_orte_hnp_uri" in env and count(env.get("OMPI_COMM_WORLD_SIZE")) > 1:
        return "openmpi"
    if env.get("JAX_COORDINATOR_ADDRESS"):
        return "jax"
    return None


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the platform tells it)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def _use_cores(args) -> None:
    """Give JAX's CPU backend `args.devices` devices (default `available_cores`), before it
    starts. Left alone by default where a count is already set (``XLA_FLAGS``,
    ``jax_num_cpu_devices``) or several processes share the run; and where the backend already
    runs in this process (``main`` called from Python after other JAX work), which an explicit
    ``--devices`` that differs from its count reports."""
    import jax

    explicit = args.devices is not None
    if explicit and args.devices < 1:
        raise ValueError(f"--devices must be >= 1, got {args.devices}")
    in_flags = "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", "")
    if explicit and in_flags:
        raise ValueError("--devices and XLA_FLAGS (--xla_force_host_platform_device_count) "
                         "both set the device count: give one of them")
    if not explicit and (in_flags or jax.config.jax_num_cpu_devices >= 0
                         or args.coordinator is not None or cluster_environment() is not None):
        return
    count = args.devices if explicit else available_cores()
    try:
        jax.config.update("jax_num_cpu_devices", count)
    except RuntimeError:  # the backend already runs in this process
        have = len(jax.devices("cpu"))
        if explicit and have != count:
            raise ValueError(f"--devices {count}: JAX's CPU backend already runs in this "
                             f"process with {have} device(s); set the count before any JAX "
                             "computation (or leave --devices out)") from None


def _start_processes(args) -> tuple[bool, int]:
    """Start `jax.distributed` where the arguments or the environment ask for it (before any
    computation). **Returns** whether this run has several processes, and this process's
    index (0 for a run of one)."""
    given = [args.coordinator is not None, args.num_processes is not None,
             args.process_id is not None]
    if any(given) and not all(given):
        raise ValueError("--coordinator, --num-processes and --process-id go together "
                         "(all three or none)")
    if not (args.coordinator_timeout > 0 and math.isfinite(args.coordinator_timeout)):
        raise ValueError(f"--coordinator-timeout must be > 0 seconds, got "
                         f"{args.coordinator_timeout}")
    if all(given):
        host, _, port = args.coordinator.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f"--coordinator must be HOST:PORT, got {args.coordinator!r}")
        if args.num_processes < 1:
            raise ValueError(f"--num-processes must be >= 1, got {args.num_processes}")
        if not 0 <= args.process_id < args.num_processes:
            raise ValueError(f"--process-id must be in 0 .. {args.num_processes - 1}, got "
                             f"{args.process_id}")
        where = f"the coordinator {args.coordinator}"
        # Given explicitly, nothing is detected: in particular every local device stays
        # visible (inside SLURM jax would otherwise keep device SLURM_LOCALID only).
        kw = dict(coordinator_address=args.coordinator, num_processes=args.num_processes,
                  process_id=args.process_id, cluster_detection_method="deactivate")
    else:
        launcher = cluster_environment()
        if launcher is None:
            return False, 0
        where = f"the coordinator of the {launcher} run"
        kw = {}
    _initialize(kw, args.coordinator_timeout, where)
    import jax

    return jax.process_count() > 1, jax.process_index()


def _initialize(kw: dict, timeout: float, where: str) -> None:
    import jax

    if jax.distributed.is_initialized():  # started by whoever calls this command
        return

    # jax gives up after its own timeout by aborting the process with a stack trace; a
    # watchdog that fires first leaves one clear line instead.
    def give_up():
        sys.stderr.write(f"kresling basin: error: could not start the distributed run: "
                         f"{where} did not see every process within {timeout:g} s (start "
                         "every process with the same --coordinator and --num-processes, "
                         "process 0 included; --coordinator-timeout sets the wait)\n")
        sys.stderr.flush()
        os._exit(2)

    watchdog = threading.Timer(timeout, give_up)
    watchdog.daemon = True
    watchdog.start()
    try:
        jax.distributed.initialize(**kw, initialization_timeout=int(math.ceil(timeout)) + 30)
    except (RuntimeError, ValueError) as err:
        raise ValueError(f"could not start the distributed run ({where}): {err}") from None
    finally:
        watchdog.cancel()


@contextlib.contextmanager
def _stdout_to_stderr(active: bool):
    """Send everything written to file descriptor 1 (native libraries included: the CPU
    collectives announce their connections there) to stderr while `active`, so that stdout
    holds the result only."""
    if not active:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _linspace(name, start, stop, num):
    if num < 1:
        raise ValueError(f"--{name}num must be >= 1, got {num}")
    if not (math.isfinite(start) and math.isfinite(stop)) or stop < start:
        raise ValueError(f"--{name}start must be finite and <= --{name}stop, got {start} "
                         f"and {stop}")
    return np.linspace(start, stop, num)


# Bytes per cell of a map in memory: the per-cell results and initial states (three arrays of
# N x S floats) and about 128 bytes of labels, flags, times, counters and design rows.
CELL_FLOATS, CELL_BYTES = 3, 128


def _check_grid(args, shown, comps) -> None:
    """The map's arguments that `basin_map` does not see by their option names: the swept
    values, the fixed design, and the size of the grid (XLA's index range and memory)."""
    check_design(args)
    for name, v in (("--start", args.start), ("--stop", args.stop)):
        if args.param == "delta0":
            check_delta0(f"{name} (delta0)", v, args.n, degrees=True, n_name="--n")
        elif args.param in ("R0", "r_k"):
            check_real(f"{name} ({args.param})", v, low=0.0, low_open=True)
        elif args.param == "damping":
            check_real(f"{name} (damping scale)", v, low=0.0)
    off_axis = args.param == "omega2" or any(args.kick_velocity[:2]) or any(args.kick_omega[:2])
    S = 13 if args.model == "full" or (args.model == "auto" and off_axis) else 4
    state = args.modules * S
    # Every cell's initial state is computed in one program, its results kept in memory.
    check_grid("--num x --compression-num", len(shown) * len(comps),
               per_item_elements=state, per_item_bytes=8 * CELL_FLOATS * state + CELL_BYTES,
               what="cells")
    check_grid("--chunk-size", args.chunk_size, per_item_elements=state, what="cells per chunk")


def _num_chunks(args, total: int) -> int:
    return -(-total // min(args.chunk_size, total))


def _chunk_files(out: Path, num_chunks: int) -> int:
    """Finished chunk files of a map of `num_chunks` chunks in `out`."""
    store = _ChunkStore(out, "", {})
    return sum(store.path(i).is_file() for i in range(num_chunks))


def _say_resuming(args, out: Path, total: int) -> None:
    """``resuming: K of M chunks already in DIR`` on stderr when `out` holds chunks of a map of
    this size (`basin_map` checks that they are this map's)."""
    try:
        config = json.loads((out / "manifest.json").read_text())["config"]
        size = len(config["values"]) * len(config["values2"]) * len(config["compressions"])
        same = size == total and config["chunk_size"] == args.chunk_size
    except (OSError, ValueError, KeyError, TypeError):
        return
    num = _num_chunks(args, total)
    found = _chunk_files(out, num) if same else 0
    if found:
        print(f"kresling basin: resuming: {found} of {num} chunks already in {out}",
              file=sys.stderr)


def _interrupt_note(args, out: Path, total: int):
    def note() -> str:
        num = _num_chunks(args, total)
        done = _chunk_files(out, num)
        again = "rerun the same command to resume (finished chunks are not recomputed)"
        if done:
            return f"{done} of {num} chunks saved in {out}; {again}"
        return f"no chunk was finished (none of {num} saved in {out}); {again}"

    return note


def _run(args) -> int:
    units_of(args)  # a bad --units is an error before anything is computed
    _use_cores(args)
    several, rank = _start_processes(args)
    with _stdout_to_stderr(several):
        bm, shown, comps, out = _compute(args, several, quiet=rank != 0)
    if rank != 0:
        return 0  # process 0 writes and prints the result
    return _report(args, bm, shown, comps, out)


def _compute(args, several: bool, quiet: bool):
    from ..geometry import module

    shown = _linspace("", args.start, args.stop, args.num)
    comps = _linspace("compression-", args.compression_start, args.compression_stop,
                      args.compression_num)
    _check_grid(args, shown, comps)
    if not quiet:
        warn_if_radians("basin", *(("--start/--stop (delta0)", shown)
                                   if args.param == "delta0" else ("--delta0", args.delta0)))
    values = np.radians(shown) if args.param == "delta0" else shown
    dtype = np.float32 if args.precision == "f32" else np.float64
    base = module(n=args.n, R0=dtype(args.R0), delta0=dtype(math.radians(args.delta0)),
                  r_k=dtype(args.rk))
    out = Path(args.out)
    total = len(shown) * len(comps)
    # With several processes only process 0 touches --out (basin_map reports its errors in
    # every process).
    if not several:
        out = output_dir(args, out, resume=True)
        _say_resuming(args, out, total)
        args.interrupt_note = _interrupt_note(args, out, total)
    bm = basin_map(
        args.param, values, comps, base=base, num_modules=args.modules, model=args.model,
        kick=Kick(velocity=tuple(args.kick_velocity), omega=tuple(args.kick_omega)),
        contact=Contact(stiffness=args.contact_stiffness, thickness=args.thickness),
        integrator=Integrator(solver=args.solver, rtol=args.rtol, atol=args.atol, t1=args.t1,
                              t_max=args.t_max),
        pool=Pool(chunk_size=args.chunk_size, lanes=args.lanes, strategy=args.pool,
                  partition=args.partition),
        storage=Storage(out, progress=args.progress), dtype=dtype)
    return bm, shown, comps, out


def _rate_words(bm, out) -> str:
    """How the map's cells were had: computed (and how fast), or read back from `out`."""
    read = bm.num_cells - bm.cells_computed
    back = f"; {read} read back from {out}" if read else ""
    if bm.cells_computed == 0:
        return f"no cell computed: all {bm.num_cells} read back from {out}"
    return (f"{bm.cells_computed} cells computed in {bm.wall_time_s:.2f} s "
            f"({bm.cells_per_second:.0f} decided cells/s; compilation and statics "
            f"{bm.compile_time_s:.2f} s){back}")


def _report(args, bm, shown, comps, out) -> int:
    from ..plotting import plot_basin_map

    u = units_of(args)
    unit = " deg" if args.param == "delta0" else ""
    fig = plot_basin_map(bm, title=f"basin map: {args.modules} module(s), {bm.model} model, "
                         f"{bm.solver} rtol={args.rtol:g}", units=u)
    _io.save_figure(out / "basin.png", fig, dpi=120)
    labels = bm.labels_2d()
    undecided = bm.num_undecided
    if args.json:
        kinds = {"values": {"delta0": "deg", "R0": "length",
                            "omega2": "angular_rate"}.get(args.param, "dimensionless"),
                 "compressions": "length", "t1": "time", "t_max": "time"}
        print_json(convert_output(dict(
            values=shown, compressions=comps, labels=labels,
            cells_per_second=bm.cells_per_second, model=bm.model, solver=bm.solver, t1=bm.t1,
            t_max=bm.t_max, undecided=undecided,
            decided_after_t1=int(np.sum(bm.decided_after_t1))), kinds, u))
    else:
        counts = {int(k): int(v) for k, v in zip(*np.unique(labels, return_counts=True))}
        print(f"basin map {args.param} {shown[0]:g}..{shown[-1]:g}{unit} ({args.num}) x "
              f"compression {comps[0]:g}..{comps[-1]:g} ({args.compression_num}): "
              f"{bm.num_cells} cells, labels {counts}")
        print(f"{_rate_words(bm, out)}; model {bm.model}, solver {bm.solver}")
        print(f"{int(np.sum(bm.decided_after_t1))} cells decided after t1 = {bm.t1:g} "
              f"(adaptive horizon, cap t_max = {bm.t_max:g}); {undecided} undecided")
        print(f"wrote basin.npz, basin.png to {out}")
    if undecided > 0:
        st = np.asarray(bm.status).ravel()
        why = ", ".join(f"{int(np.sum(st == k))} {name}" for k, name in enumerate(CELL_STATUS_NAMES)
                        if k and np.any(st == k))
        print(f"kresling basin: warning: {undecided} of {bm.num_cells} cells remain undecided "
              f"(label -1: {why}); raise --t-max to decide more", file=sys.stderr)
    return 0
