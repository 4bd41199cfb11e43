"""Test configuration: float64 by default (float32 cases are explicit), as in diffrax.

JIT compilation dominates the suite's time, and the same programs (statics sweeps, basin
integrators, simulations of one shape) are compiled by several test files in several xdist
workers and notebook kernels. A persistent compilation cache shared by all of them (a folder in
the checkout, ignored by git; override with ``JAX_COMPILATION_CACHE_DIR``) turns every compile
after the first into a disk read, and the programs `kresling_jax._runtime.programs` serializes
there spare the later processes their tracing too. It changes no result: the cache key is the
compiled program. JAX's store writes entries in place, so a process may read one another is
still writing: JAX then warns and compiles the program again (the warning is filtered).

The suite compiles with the CPU emitters that the command line selects
(`kresling_jax.prefer_fast_compile`, set before any backend starts; the subprocesses inherit
it through ``XLA_FLAGS``); `test_runtime.py` checks a run with XLA's default emitters against it.
"""

import atexit
import gc
import os
import sys
from pathlib import Path

import pytest

from kresling_jax import prefer_fast_compile

prefer_fast_compile()  # before any backend starts; no jax import

# Equinox's runtime checks as the command line runs them (`EQX_ON_ERROR=nan`, its documented
# switch, read when equinox is imported): a failed check gives non-finite values instead of a
# host callback that raises. Programs with host callbacks carry the callbacks' addresses into
# their compilation-cache key, so every process compiled every simulation again; without them
# the suite's processes share their compiled programs through the cache (a cold suite ran
# about a seventh faster). The checks that raise in equinox's default mode, the mode of the
# Python API, run in a process of their own (`test_simulation.py`,
# `test_runtime_checks_raise_in_equinox_default_mode`); tests that see a failed check read
# the mode from `EQX_ON_ERROR`. A mode already set is kept.
if "equinox" in sys.modules:
    raise pytest.UsageError("equinox was imported before tests/conftest.py set its error mode")
os.environ.setdefault("EQX_ON_ERROR", "nan")

_CACHE = os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".jax_cache")
)
# Every program, however quick to compile: the suite's processes (two workers, notebook kernels,
# command-line subprocesses) compile the same small programs many times over, and a cache read
# is cheaper than the compile. The environment variable carries it into the subprocesses.
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")


def pytest_configure(config):
    """JAX's configuration for every process that runs tests. xdist's controller runs none
    (with ``-n 2`` it only hands tests to the two workers), so it does not import jax at all
    and starts the workers seconds sooner."""
    worker = hasattr(config, "workerinput")
    if getattr(config.option, "numprocesses", None) and not worker:
        return
    import jax

    from kresling_jax import enable_cache

    jax.config.update("jax_compilation_cache_dir", _CACHE)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_enable_x64", True)
    enable_cache()
    if worker and "coverage" not in sys.modules:
        # Registered after jax's own exit handler, so it runs first (handlers run last-in
        # first-out) and jax's teardown of its backends is skipped with the rest. Where
        # coverage is measuring, the worker ends as usual: coverage saves its data in an exit
        # handler of its own.
        atexit.register(_exit_now)


# The late tests, slowest first (the README's tour, then the QUICK-mode notebooks, kept
# together so that a worker's notebooks share its kernel; measured on 2 cores: 18 s for the
# tour, 23 s for 11_isolation down to 6 s for 03): the two workers then finish within a few
# seconds of each other rather than one waiting for the other's last long notebook.
LATE = ("test_readme.py::", "12_calibration", "11_isolation", "07_design", "05_off_axis",
        "10_compression", "02_stability", "09_conventions", "01_geometry", "06_modes", "08_speed",
        "04_basins", "03_deployment")


def pytest_collection_modifyitems(config, items):
    """Run the notebooks and the README's code last: they call the package the way the tests
    do, so by then most of their programs are in the compilation cache (a program compiled by
    two processes at once is compiled twice)."""

    def rank(item):
        if "test_readme.py::" not in item.nodeid and (
                "test_notebooks.py::test_notebook_runs_in_quick_mode" not in item.nodeid):
            return 0
        return 1 + next((k for k, key in enumerate(LATE) if key in item.nodeid), len(LATE))

    items.sort(key=rank)


def _exit_now():
    """A test worker's last exit handler: end the process without the interpreter's teardown.

    By then the worker has sent its last report and its channel to the controller is closed;
    what is left is freeing what the tests built (thousands of compiled programs, their traces
    and JAX's backend), which took several seconds at the end of every run, with the controller
    waiting. Output is flushed first; the persistent compilation cache and the serialized
    programs are written when they are made, so nothing is lost."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_teardown(item, nextitem):
    """After each test's teardown: collect its garbage, then freeze what is left (`gc.freeze`).

    A worker's heap grows over the run (every traced and compiled program stays cached), and
    each of the garbage collector's full passes walked all of it: about 20 of them per worker,
    0.8 s each on 2 cores. Frozen objects are skipped, so a full pass walks only what was made
    since the last test; the collection before the freeze still finalizes the test's own
    garbage (so unraisable exceptions in finalizers are reported, at the next test). Measured
    with `gc.callbacks` over a cold run: 64 s of collections in all processes, 30 s with this
    and the same freeze in the notebook kernels (`notebooks/run.py`'s reset cell). Cyclic
    garbage of objects frozen earlier is not collected; a worker's memory grows a little."""
    yield
    gc.collect()
    gc.freeze()
