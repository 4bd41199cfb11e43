"""Basin maps over several processes, on this machine's CPUs: two processes with one CPU device
each and a coordinator on localhost (`jax.distributed`; CPU collectives over gloo) give the
one-process map bit for bit, write one result (process 0 alone writes; the other process prints
nothing), and a run killed after its first chunk resumes in one process without recomputing
that chunk. A process that cannot reach its coordinator fails with one line, in time.

The same small map as ``tests/test_basins.py`` (3 designs × 8 compressions, chunks of 8): the
one-process reference compiles the same pool program as its resume test.
"""

import json
import os
import socket
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from kresling_jax import basins
from kresling_jax.basins import Integrator, Pool, Storage
from kresling_jax.cli import main
from kresling_jax.cli.basin import cluster_environment

DEG = np.array([50.0, 54.5, 59.0])  # what --start 50 --stop 59 --num 3 gives
VALUES = np.radians(DEG)
COMPS = np.linspace(0.05, 0.95, 8)
INTEGRATOR = Integrator(t1=600.0, rtol=1e-6, atol=1e-8)
POOL = Pool(chunk_size=8, lanes=8, partition="none")
CLI = ["basin", "--param", "delta0", "--start", "50", "--stop", "59", "--num", "3",
       "--compression-start", "0.05", "--compression-stop", "0.95", "--compression-num", "8",
       "--t1", "600", "--json", "--chunk-size", "8", "--lanes", "8"]
FIELDS = ("labels", "status", "inverted", "final_states", "t_final", "energy_final",
          "num_steps", "num_rejected_steps")

# Each worker process runs `kresling basin` (the command's entry point, in-process) on a fresh
# directory, then, in the same two processes, the Python API on another directory, killed
# (os._exit, no clean-up) once the first chunk is done.
WORKER = textwrap.dedent("""
    import os, sys
    import numpy as np
    from kresling_jax.cli import main

    i, port, cli_out, api_out = int(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4]
    argv = {cli} + ["--out", cli_out, "--coordinator", "127.0.0.1:" + port,
                    "--num-processes", "2", "--process-id", str(i)]
    rc = main(argv)
    sys.stdout.flush()
    if rc:
        sys.exit(rc)
    os.dup2(2, 1)  # the command's output is complete; keep later chatter off stdout
    from kresling_jax import basins
    from kresling_jax.basins import Integrator, Pool, Storage

    def kill_after_first_chunk(done, total):
        if done >= 8:
            os._exit(0)

    basins.basin_map("delta0", np.radians({deg}), np.linspace(0.05, 0.95, 8),
                     integrator=Integrator(t1=600.0, rtol=1e-6, atol=1e-8),
                     pool=Pool(chunk_size=8, lanes=8),
                     storage=Storage(api_out, progress=kill_after_first_chunk))
    sys.exit(3)  # not reached: the run is killed after its first chunk
""").format(cli=CLI, deg=DEG.tolist())


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env():
    # One CPU device per process, and the suite's own XLA flags (its CPU emitters) kept, so
    # that the processes compile what the reference computed here does.
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=1"
    return dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS=flags.strip())


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The two worker processes, and the one-process reference computed while they run."""
    tmp = tmp_path_factory.mktemp("two")
    cli_out, api_out = tmp / "cli", tmp / "api"
    port = str(_free_port())
    procs = [subprocess.Popen([sys.executable, "-c", WORKER, str(i), port, str(cli_out),
                               str(api_out)], env=_env(), stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for i in range(2)]
    try:
        reference = basins.basin_map("delta0", VALUES, COMPS, integrator=INTEGRATOR, pool=POOL)
        outs = [p.communicate(timeout=300) for p in procs]
    finally:
        for p in procs:
            p.kill()
    return reference, cli_out, api_out, outs


def test_two_processes_equal_one_and_process_0_alone_writes(runs):
    reference, cli_out, _, outs = runs
    (out0, err0), (out1, err1) = outs
    # Process 0 prints the JSON (and nothing else on stdout), process 1 nothing at all.
    res = json.loads(out0)
    assert out1 == "", out1
    np.testing.assert_array_equal(res["labels"], reference.labels[:, 0])
    # One result in the output directory: the map, its figure, the manifest, three chunks.
    assert sorted(p.name for p in cli_out.iterdir()) == [
        "basin.npz", "basin.png", "chunk_00000.npz", "chunk_00001.npz", "chunk_00002.npz",
        "manifest.json"], (err0, err1)
    bm = basins.load(cli_out / "basin.npz")
    for f in FIELDS:  # bit-identical to the one-process run
        np.testing.assert_array_equal(getattr(bm, f), getattr(reference, f), err_msg=f)
    assert bm.cells_computed == 24


def test_killed_run_resumes_in_one_process_without_recompute(runs):
    reference, _, api_out, _ = runs
    # Killed after the first chunk: that chunk is on disk (whole), nothing else.
    assert sorted(p.name for p in api_out.iterdir()) == ["chunk_00000.npz", "manifest.json"]
    first = (api_out / "chunk_00000.npz").read_bytes()
    resumed = basins.basin_map("delta0", VALUES, COMPS, integrator=INTEGRATOR, pool=POOL,
                               storage=Storage(api_out))
    assert resumed.cells_computed == 16  # the two missing chunks only
    assert (api_out / "chunk_00000.npz").read_bytes() == first
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(resumed, f), getattr(reference, f), err_msg=f)
    again = basins.basin_map("delta0", VALUES, COMPS, integrator=INTEGRATOR, pool=POOL,
                             storage=Storage(api_out))
    assert again.cells_computed == 0


def test_unreachable_coordinator_fails_in_time_with_one_line(tmp_path):
    argv = CLI + ["--out", str(tmp_path / "m"), "--coordinator", f"127.0.0.1:{_free_port()}",
                  "--num-processes", "2", "--process-id", "1", "--coordinator-timeout", "2"]
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "kresling_jax", *argv], env=_env(),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ""
    assert "kresling basin: error: could not start the distributed run" in proc.stderr
    assert "within 2 s" in proc.stderr
    assert time.perf_counter() - t0 < 60
    assert not (tmp_path / "m").exists()


def test_process_flags_go_together(tmp_path, capsys):
    assert main(CLI + ["--out", str(tmp_path), "--coordinator", "127.0.0.1:1"]) == 2
    assert "all three or none" in capsys.readouterr().err
    assert main(CLI + ["--out", str(tmp_path), "--coordinator", "nohost", "--num-processes",
                       "2", "--process-id", "0"]) == 2
    assert "HOST:PORT" in capsys.readouterr().err
    assert main(CLI + ["--out", str(tmp_path), "--coordinator", "127.0.0.1:1",
                       "--num-processes", "2", "--process-id", "2"]) == 2
    assert "--process-id must be in 0 .. 1" in capsys.readouterr().err


@pytest.mark.parametrize("env, expected", [
    ({}, None),
    ({"SLURM_JOB_ID": "7"}, None),  # an allocation, not a step of several tasks
    ({"SLURM_JOB_ID": "7", "SLURM_STEP_NODELIST": "n1", "SLURM_NTASKS": "4",
      "SLURM_STEP_NUM_TASKS": "1", "SLURM_PROCID": "0", "SLURM_LOCALID": "0"}, None),
    ({"SLURM_JOB_ID": "7", "SLURM_STEP_NODELIST": "n[1-2]", "SLURM_NTASKS": "4",
      "SLURM_STEP_NUM_TASKS": "4", "SLURM_PROCID": "2", "SLURM_LOCALID": "0"}, "slurm"),
    ({"OMPI_MCA_orte_hnp_uri": "1.0;tcp://10.0.0.1:1", "OMPI_COMM_WORLD_SIZE": "1"}, None),
    ({"OMPI_MCA_orte_hnp_uri": "1.0;tcp://10.0.0.1:1", "OMPI_COMM_WORLD_SIZE": "2"}, "openmpi"),
    ({"JAX_COORDINATOR_ADDRESS": "10.0.0.1:1234"}, "jax"),
])
def test_cluster_environment_only_inside_a_launcher(monkeypatch, env, expected):
    for k in list(os.environ):
        if k.startswith(("SLURM_", "OMPI_", "JAX_COORDINATOR")):
            monkeypatch.delenv(k)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    assert cluster_environment() == expected
