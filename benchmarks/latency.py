"""Latency of the command line and of the import, cold (empty compilation cache) and warm.

    python benchmarks/latency.py              # every row and the test suite's, 3 repeats
    python benchmarks/latency.py --quick      # a 5,000-cell basin map instead of 50,000
    python benchmarks/latency.py --repeat 1   # one cold and one warm call per row
    python benchmarks/latency.py --no-suite   # without the test suite's row

Every command runs as a subprocess in a fresh process, with a compilation-cache directory of
its own (``KRESLING_CACHE_DIR``): "cold" is a first call on an empty cache directory, "warm" a
later call, which finds every compiled program on disk. Each is the median of `--repeat`
calls (cold: each on a new empty directory; warm: one after the other on the last of them),
because a shared 2-core machine varies by a second or two from call to call. The floor is
``python -c "import jax, diffrax"``, measured at the start (median of as many calls, at least
three) and again beside every row that imports jax (one floor call before each of the row's
calls: the machine's speed drifts over minutes, the floor with it); each row's targets are
stated beyond its own floor.

The last row is the test suite: the README's test command (read from the README, so the two
cannot drift apart), run once from the repository root on an empty compilation cache of its
own, with its wall time, the CPU time of it and its subprocesses, and its pass count. The
machine's throughput varies from hour to hour, by a third and at times by half, more than any
one change to the suite, so a reference command is timed before and after it: ``kresling run
single55 --t1 1`` with the cache off (``KRESLING_CACHE_DIR=none``), which imports jax and
compiles one simulation; the suite's time in units of that reference tells a slower suite from
a slower machine. Results go to ``benchmarks/results/latency.md`` and ``latency.json``.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import device_info, md_table, write_results  # noqa: E402

PYTHON_SIMULATE = """
import kresling_jax as kj
kj.prefer_fast_compile()  # before jax starts its backend
import jax, numpy as np
kj.enable_cache()
jax.config.update("jax_enable_x64", True)
from kresling_jax import scenes
sc = scenes.get_scene("fig10a")
sol = kj.simulate(sc.chain, scenes.initial_state(sc, "full"), 50.0, model="full",
                  ts=np.linspace(0.0, 50.0, 101))
assert bool(sol.ok), sol.status_name
"""

# XLA's default CPU emitters, which every command would use without
# `kresling_jax.prefer_fast_compile` (the command line selects faster-compiling ones).
DEFAULT_EMITTERS = {"XLA_FLAGS": "--xla_cpu_use_fusion_emitters=true"}
# Rows timed also with XLA's default emitters, call for call alternating with the row's own
# calls (the machine's speed drifts over minutes: rows run one after the other do not compare).
WITH_BASELINE = ("kresling run (fig10a, figure included)", "kresling grad compaction_ratio")


def baseline_name(name: str) -> str:
    """The result name of row `name` timed with XLA's default CPU emitters."""
    return f"{name.split(' (')[0]}, XLA's default CPU emitters (baseline)"

# (name, arguments, cold target, warm target): targets in seconds beyond the floor, None = none.
# "total" targets (no jax import) are marked by a negative number: |t| is the total wall time.
ROWS = [
    ("import kresling_jax", ["-c", "import kresling_jax"], 0.3, 0.3),
    ("kresling --help", ["-m", "kresling_jax", "--help"], -1.0, -1.0),
    ("kresling scenes", ["-m", "kresling_jax", "scenes"], -1.0, -1.0),
    ("kresling run (fig10a, figure included)", ["-m", "kresling_jax", "run", "--force",
                                                "--out", "{tmp}/run"], 8.0, 3.0),
    ("kresling grad compaction_ratio", ["-m", "kresling_jax", "grad", "compaction_ratio",
                                        "--n", "8", "--R0", "0.917", "--delta0", "55", "--json"],
     6.0, 1.5),
    # The Python API with the cache on (no target is set for it). A second process
    # reads the compiled simulation back and traces it again (`simulate` is not exported).
    ("Python: enable_cache, simulate (fig10a, full model)", ["-c", PYTHON_SIMULATE], None,
     None),
]


ROOT = Path(__file__).resolve().parents[1]
# The suite's target: seconds in all, cold (an empty compilation cache), on 2 cores.
SUITE_TARGET = 480.0
# What the compile machinery no longer does since it uses public APIs only and lives apart from
# the numerics (the rows above measure what is left).
GIVEN_UP = [
    "A cache store of the package's own in place of JAX's (it needed a private API): the cache "
    "is JAX's own store, uncapped (a capped store lists the folder before every write), and "
    "the package deletes the least recently used entries beyond 2 GiB at most once a day.",
    "Export of programs that hold equinox's runtime checks in a process that did not ask for "
    "it: the command line sets equinox's documented `EQX_ON_ERROR=nan` before equinox is "
    "imported, so its programs are exported; from Python, with equinox's default error mode, "
    "`kj.simulate` holds host callbacks, whose addresses enter the compilation cache's key, so "
    "a later process traces and compiles it again (the row \"Python: enable_cache, simulate\", "
    "warm as slow as cold); `run_scene`, `basin_map`, `design.value_and_grad` and the "
    "command line are exported as before.",
    "Bucket padding and export of the stability, energy-map and modal sweeps inside the "
    "library: the command line pads and exports them (`kresling stability`, `kresling "
    "modal`); from Python, `stability_sweep` and `modal_sweep` are plain compiled functions, "
    "and a new grid length compiles again. The frequency response's curves are no longer "
    "padded to bucket sizes.",
]
# The machine-speed reference timed beside the suite (cache off: it compiles every time).
REFERENCE = ["-m", "kresling_jax", "run", "single55", "--t1", "1", "--json",
             "--out", "{tmp}/reference-{call}"]


def readme_test_command() -> list[str]:
    """The README's test command, as arguments of this interpreter: the ``bash`` block after
    "Run the tests" in the README's set-up section."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    found = re.search(r"^Run the tests.*?```bash\n(.+?)\n```", text, flags=re.S | re.M)
    if found is None:
        raise RuntimeError("README.md has no test command after 'Run the tests'")
    argv = shlex.split(found.group(1))
    if argv[0] not in ("python", "python3"):
        raise RuntimeError(f"the README's test command does not start with python: {argv}")
    return argv[1:]


def timed_suite(env: dict, cache: Path) -> dict:
    """One cold run of the README's test command from the repository root, its compilation
    cache the empty folder `cache`: wall time, CPU time (user and system, of the run and every
    process it waited for) and the pass count from pytest's summary line."""
    cmd = [sys.executable, *readme_test_command()]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, env=dict(env, JAX_COMPILATION_CACHE_DIR=str(cache)),
                          capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"the test suite failed ({proc.returncode}):\n{proc.stdout[-3000:]}")
    passed = re.search(r"(\d+) passed", proc.stdout)
    return dict(command="python " + " ".join(cmd[1:]), wall=wall,
                cpu=(after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
                passed=int(passed.group(1)) if passed else None)


def basin_args(quick: bool, rtol: str) -> list[str]:
    num, cnum = (50, 100) if quick else (250, 200)
    return ["-m", "kresling_jax", "basin", "--param", "delta0", "--start", "40", "--stop", "60",
            "--num", str(num), "--compression-start", "0.05", "--compression-stop", "0.95",
            "--compression-num", str(cnum), "--model", "axial", "--rtol", rtol, "--json",
            "--out", "{tmp}/basin-{call}"]


def timed(args: list[str], env: dict, tmp: str) -> float:
    """Wall time of one subprocess; ``{call}`` in `args` is a name new to every call (a
    fresh output directory: a basin map's second call computes it again rather than read the
    chunks of the first)."""
    call = uuid.uuid4().hex[:12]
    argv = [sys.executable] + [a.format(tmp=tmp, call=call) for a in args]
    t = time.perf_counter()
    proc = subprocess.run(argv, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    return wall


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeat", type=int, default=3,
                    help="cold and warm calls per row, of which the median is reported")
    ap.add_argument("--no-suite", dest="suite", action="store_false",
                    help="leave out the test suite's row")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat must be >= 1, got {args.repeat}")
    tmp = tempfile.mkdtemp(prefix="kresling-latency-")
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    env.update(MPLBACKEND="Agg")
    caches = iter(range(10**6))

    def fresh_env():
        return dict(env, KRESLING_CACHE_DIR=str(Path(tmp) / f"cache-{next(caches)}"))

    floor_cmd = ["-c", "import jax, diffrax"]
    floor = statistics.median(timed(floor_cmd, fresh_env(), tmp)
                              for _ in range(max(3, args.repeat)))
    cells = 5_000 if args.quick else 50_000
    rows = ROWS + [
        (f"kresling basin, {cells:,} cells, axial", basin_args(args.quick, "1e-6"), 12.0, 3.0),
    ]
    results = []
    try:
        for name, cmd, cold_target, warm_target in rows:
            # Each variant: (result name, extra environment); a baseline alternates with it,
            # and so does a floor call (the floor drifts with the machine too: each row is
            # stated beyond the floor measured beside it). Rows that import no jax have none.
            variants = [(name, {})]
            if name in WITH_BASELINE:
                variants.append((baseline_name(name), DEFAULT_EMITTERS))
            beside = cold_target is None or cold_target >= 0
            colds = {v: [] for v, _ in variants}
            envs, floors = {}, []
            for _ in range(args.repeat):
                if beside:
                    floors.append(timed(floor_cmd, fresh_env(), tmp))
                for v, extra in variants:
                    envs[v] = dict(fresh_env(), **extra)
                    colds[v].append(timed(cmd, envs[v], tmp))
            warms = {v: [] for v, _ in variants}
            for _ in range(args.repeat):
                if beside:
                    floors.append(timed(floor_cmd, fresh_env(), tmp))
                for v, _ in variants:
                    warms[v].append(timed(cmd, envs[v], tmp))
            env_row = envs[name]
            row_floor = statistics.median(floors) if floors else floor
            for v, _ in variants:
                cold, warm = statistics.median(colds[v]), statistics.median(warms[v])
                own = v == name
                results.append(dict(name=v, cold=cold, warm=warm, floor=row_floor,
                                    cold_target=cold_target if own else None,
                                    warm_target=warm_target if own else None,
                                    colds=colds[v], warms=warms[v], floors=floors))
                print(f"{v}: cold {cold:.2f} s, warm {warm:.2f} s (floor {row_floor:.2f} s)")
        # Same grid (the basin map's cache from the last row), tolerances never used before:
        # tolerances are traced, so nothing compiles anew.
        news, floors = [], []
        for rtol in (f"{k}e-7" for k in range(1, args.repeat + 1)):
            floors.append(timed(floor_cmd, fresh_env(), tmp))
            news.append(timed(basin_args(args.quick, rtol), env_row, tmp))
        new = statistics.median(news)
        results.append(dict(name="kresling basin, same grid, new --rtol", cold=None, warm=new,
                            floor=statistics.median(floors), cold_target=None, warm_target=3.0,
                            warms=news, floors=floors))
        print(f"basin, new rtol: {new:.2f} s (floor {statistics.median(floors):.2f} s)")
        suite = None
        if args.suite:
            ref_env = dict(env, KRESLING_CACHE_DIR="none")
            refs = [timed(REFERENCE, ref_env, tmp)]
            suite = timed_suite(env, Path(tmp) / "suite-cache")
            refs.append(timed(REFERENCE, ref_env, tmp))
            suite.update(references=refs, reference=statistics.median(refs))
            results.append(dict(name=f"test suite (`{suite['command']}`)", cold=suite["wall"],
                                warm=None, floor=floor, cold_target=-SUITE_TARGET,
                                warm_target=None))
            print(f"test suite: {suite['wall']:.0f} s, CPU {suite['cpu']:.0f} s, "
                  f"{suite['passed']} passed; reference {refs[0]:.1f} s before, "
                  f"{refs[1]:.1f} s after")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    def cell(t, target, floor):
        if t is None:
            return "—"
        if target is None:
            return f"{t:.2f} ({t - floor:+.2f})"
        if target < 0:
            return f"{t:.2f} total ({'meets' if t < -target else 'misses'} < {-target:g})"
        beyond = t - floor
        return f"{t:.2f} ({beyond:+.2f}; {'meets' if beyond < target else 'misses'} < {target:g})"

    table = md_table(
        ["command", "floor s beside it", "cold s (beyond floor; target)",
         "warm s (beyond floor; target)"],
        [[r["name"], f"{r['floor']:.2f}" if r.get("floors") else "—",
          cell(r["cold"], r["cold_target"], r["floor"]),
          cell(r["warm"], r["warm_target"], r["floor"])] for r in results])
    # The faster-compiling CPU emitters against XLA's default ones, same commands, same run.
    by_name = {r["name"]: r for r in results}
    ratios = []
    for ours in WITH_BASELINE:
        short = ours.split(" (")[0]
        base = by_name[baseline_name(ours)]
        for when in ("cold", "warm"):
            a, b = by_name[ours][when] - base["floor"], base[when] - base["floor"]
            ratios.append(f"- `{short}`, {when}, beyond the floor: {a:.2f} s against {b:.2f} s "
                          f"with XLA's default CPU emitters ({a / b:.2f}×).")
    suite_md = []
    if suite is not None:
        suite_md = [
            f"The test suite: {suite['passed']} passed in {suite['wall']:.0f} s "
            f"({suite['wall'] / 60:.1f} min; target < {SUITE_TARGET / 60:g} min in all, cold, "
            f"on {os.cpu_count()} cores), {suite['cpu']:.0f} s of CPU time (user and system, "
            "its workers, notebook kernels and subprocesses), on an empty compilation cache. "
            "The machine-speed reference `kresling run single55 --t1 1` with the cache off "
            f"took {suite['references'][0]:.1f} s before it and {suite['references'][1]:.1f} s "
            f"after: the suite took {suite['wall'] / suite['reference']:.0f} times the "
            "reference. On this machine the same work varies from hour to hour, by a third "
            "and at times by half; a slower suite with the same ratio is a slower machine.", ""]
    info = device_info()
    md = "\n".join([
        "# Latency of the command line (wall time of a fresh process)", "",
        f"Floor `python -c \"import jax, diffrax\"`: **{floor:.2f} s** at the start (median "
        f"of {max(3, args.repeat)}), and measured again beside every row that imports jax: "
        "one floor call before each cold and each warm call of the row, whose median is the "
        "row's floor (the machine's speed drifts over minutes). Every entry is the median of "
        f"{args.repeat} call(s). Cold: a first call on an empty compilation cache; warm: a "
        "later call on the same cache (a basin map writes to a new output directory every "
        "call, so its cells are solved again; the statics of its designs and its cells' "
        "initial twists, which no tolerance changes, are read back from the cache). Targets "
        "are seconds beyond the floor, or total where a command imports no jax.", "",
        table, "",
        "The command line compiles with XLA's faster-compiling CPU emitters "
        "(`kresling_jax.prefer_fast_compile`); the baselines are the same commands with "
        "XLA's default ones (`XLA_FLAGS=--xla_cpu_use_fusion_emitters=true`), each call "
        "alternating with one of the command's own:", "",
        *ratios, "",
        *suite_md,
        "Given up to keep the compile machinery on public APIs and out of the numerics:", "",
        *[f"- {line}" for line in GIVEN_UP], "",
        f"Machine: {info.get('cpu_model', info['processor'])}, {info['cpu_count']} cores, "
        f"jax {info['jax']}; {time.strftime('%Y-%m-%d')}; load average at the end "
        f"{os.getloadavg()[0]:.1f}.", ""])
    write_results("latency", md, dict(floor=floor, rows=results, device=info, emitters=ratios,
                                      quick=args.quick, repeat=args.repeat, suite=suite))


if __name__ == "__main__":
    main()
