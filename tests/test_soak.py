"""Soak check: the programs with large batches of LAPACK work return, call after call, in one
process.

jaxlib 0.10 splits a large batch of LAPACK work (a batched eigenproblem or LU factorisation)
over XLA's CPU threads and blocks the calling thread until the parts are done; two such calls
that XLA runs at once (nothing orders them) can block every thread of a 2-core machine, and
the process then waits for ever. A hang shows here as a subprocess timeout. The check runs at
a size where the batch is split; `benchmarks/soak.py` soaks every command at length, several
processes at a time.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# Seconds per subprocess: a warm call takes a few, a cold one (empty compilation cache, on a
# loaded 2-core machine) under a minute.
TIMEOUT = 150

# Calls repeated in one process: 320 designs' modes (6 x 6 eigenproblems), and a 4-module
# compression path (603 points of 7 x 7 systems: a tangent solve and an eigenproblem each).
REPEATED = """
import sys
import jax, jax.numpy as jnp, numpy as np
jax.config.update("jax_enable_x64", True)
from kresling_jax import chain, module
from kresling_jax.compression import compression_path
from kresling_jax.modes import modal_sweep
from kresling_jax.statics import stability_sweep

base = module(n=8, R0=0.917, delta0=np.radians(55.0))
values = jnp.radians(jnp.linspace(10.0, 85.0, 320))
states = stability_sweep("delta0", values, base)
first = jax.block_until_ready(modal_sweep("delta0", values, base, states))
for _ in range(int(sys.argv[1])):
    again = jax.block_until_ready(modal_sweep("delta0", values, base, states))
    assert all(bool(jnp.array_equal(a, b, equal_nan=True))
               for a, b in zip(jax.tree_util.tree_leaves(first), jax.tree_util.tree_leaves(again)))
ch = chain(module(n=8, R0=0.917, delta0=np.radians(55.0)), 4, contact_stiffness=100.0)
heights = jnp.linspace(4.0, 0.16, 201)
first = jax.block_until_ready(compression_path(ch, heights).points.force)
for _ in range(int(sys.argv[2])):
    again = jax.block_until_ready(compression_path(ch, heights).points.force)
    assert bool(jnp.array_equal(first, again, equal_nan=True))
print("ok")
"""


def _run(argv: list[str], what: str) -> subprocess.CompletedProcess:
    try:
        proc = subprocess.run([sys.executable, *argv], cwd=ROOT, capture_output=True,
                              text=True, timeout=TIMEOUT, env=dict(os.environ))
    except subprocess.TimeoutExpired:
        pytest.fail(f"{what} did not return within {TIMEOUT} s: the process hung (two batched "
                    "LAPACK calls at once can block every XLA CPU thread)")
    assert proc.returncode == 0, f"{what} failed ({proc.returncode}):\n{proc.stderr[-2000:]}"
    return proc


@pytest.mark.smoke
def test_batched_lapack_programs_repeat_without_hanging():
    """The modal sweep 30 times and the 4-module compression path 12 times in one process, each
    call's result identical to the first."""
    proc = _run(["-c", REPEATED, "30", "12"], "repeated modal sweeps and compression paths")
    assert proc.stdout.strip().endswith("ok")
