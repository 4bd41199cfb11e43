"""Soak test of the command line: every command run many times in a row, a few at a time, each
under a timeout, counting the runs that hang or fail.

    python benchmarks/soak.py                                  # every command, 8 runs, 2 at a time
    python benchmarks/soak.py --runs 20 --commands modal compress
    python benchmarks/soak.py --runs 4 --parallel 2 --timeout 120 --max-minutes 20
    python benchmarks/soak.py --cache none --busy 1 --stacks /tmp/stacks   # harsher conditions

Every run is a fresh ``python -m kresling_jax`` process with a small problem (a few seconds
warm). With ``--cache private`` (the default) the soak gets a compilation-cache folder of its
own, which one warm-up run of every command fills first, so the soak times warm calls; with
``--cache none`` (``KRESLING_CACHE_DIR=none``) every run traces and compiles afresh. The runs of
one command follow each other, `--parallel` at once; `--busy N` keeps N CPU-bound processes
spinning beside them. A run past `--timeout` is a hang: its stacks are written to `--stacks`
(where given and gdb is installed) and it is killed; a nonzero exit is a failure. No new run
starts after `--max-minutes`.

The sizes are chosen where a command's batched LAPACK work is large enough for jaxlib to split
it over XLA's CPU threads (``kresling modal --num 192``: 192 designs, two branches of 6 × 6
eigenproblems; ``kresling compress --modules 4``: 603 points of 7 × 7 systems), which is where
two such calls at once could hang a process. Results go to ``benchmarks/results/soak.md`` and
``soak.json``: per command its runs, hangs, failures and the median wall time of the runs that
returned, with the machine, the date, the load and the command lines.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import md_table, write_results  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

# name -> arguments of `kresling`; {out} is a folder new to every run.
COMMANDS = {
    "run": ["run", "fig10a", "--json", "--out", "{out}"],
    "stability": ["stability", "--num", "61", "--json"],
    "modal": ["modal", "--num", "192", "--json"],
    "basin": ["basin", "--start", "50", "--stop", "66", "--num", "4", "--compression-num", "6",
              "--t1", "200", "--out", "{out}"],
    "grad": ["grad", "off_axis_frequency_other", "--json"],
    "compress": ["compress", "--modules", "4", "--json"],
    "response": ["response", "--json"],
    "optimize": ["optimize", "examples/frequency_ratio.toml", "--json"],
    "calibrate": ["calibrate", "examples/calibration/compression_test.csv", "--n", "6",
                  "--delta0", "30", "--radius-mm", "45", "--h0-mm", "50", "--json"],
}
BUSY = "while True: pass"


def command_line(name: str) -> str:
    return "kresling " + " ".join(a if a != "{out}" else "TMP" for a in COMMANDS[name])


def _argv(name: str, out: Path) -> list[str]:
    return [sys.executable, "-m", "kresling_jax",
            *(str(out) if a == "{out}" else a for a in COMMANDS[name])]


def _dump_stacks(pid: int, path: Path) -> bool:
    if shutil.which("gdb") is None:
        return False
    with open(path, "w") as fh:
        subprocess.run(["gdb", "-p", str(pid), "-batch", "-ex", "thread apply all bt"],
                       stdout=fh, stderr=subprocess.STDOUT, timeout=120)
    return True


def soak(jobs: list[str], env: dict, tmp: Path, parallel: int, timeout: float, deadline: float,
         stacks: Path | None) -> list[dict]:
    """Run `jobs` (command names, in order) `parallel` at a time; one record per started run:
    name, outcome (``ok``, ``hang`` or ``fail``), wall time, the end of stderr of a failure."""
    tmp.mkdir(parents=True, exist_ok=True)
    queue, running, done = list(enumerate(jobs)), {}, []
    while queue or running:
        while queue and len(running) < parallel and time.monotonic() < deadline:
            i, name = queue.pop(0)
            out = tmp / f"{name}-{i}"
            with open(tmp / f"{name}-{i}.err", "w") as err:  # a file: a pipe could fill up
                proc = subprocess.Popen(_argv(name, out), cwd=ROOT, env=env,
                                        stdout=subprocess.DEVNULL, stderr=err,
                                        start_new_session=True)
            running[i] = (name, proc, time.monotonic())
        if not running:
            break  # past the deadline with runs left unstarted
        time.sleep(0.1)
        for i, (name, proc, t0) in list(running.items()):
            wall = time.monotonic() - t0
            if proc.poll() is not None:
                err = (tmp / f"{name}-{i}.err").read_text(errors="replace")
                outcome = "ok" if proc.returncode == 0 else "fail"
                done.append(dict(name=name, outcome=outcome, wall=wall, rc=proc.returncode,
                                 stderr=err[-400:] if outcome == "fail" else ""))
            elif wall > timeout:
                note = ""
                if stacks is not None:
                    path = stacks / f"{name}-{i}-{proc.pid}.txt"
                    if _dump_stacks(proc.pid, path):
                        note = f" (stacks: {path})"
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
                done.append(dict(name=name, outcome="hang", wall=wall, rc=None, stderr=""))
                print(f"  {name} run {i}: no result after {timeout:g} s, killed{note}",
                      flush=True)
            else:
                continue
            del running[i]
            rec = done[-1]
            if rec["outcome"] != "hang":
                print(f"  {name} run {i}: {rec['outcome']} in {wall:.1f} s", flush=True)
    return done


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=8, help="runs of each command (default 8)")
    p.add_argument("--parallel", type=int, default=2, help="runs at once (default 2)")
    p.add_argument("--timeout", type=float, default=120.0,
                   help="seconds after which a run counts as a hang and is killed (default 120)")
    p.add_argument("--commands", nargs="+", choices=sorted(COMMANDS), default=list(COMMANDS),
                   help="commands to soak (default: all)")
    p.add_argument("--cache", choices=("private", "none"), default="private",
                   help="a warmed compilation cache of the soak's own (default), or none")
    p.add_argument("--busy", type=int, default=0,
                   help="CPU-bound processes kept spinning beside the runs (default 0)")
    p.add_argument("--max-minutes", type=float, default=60.0,
                   help="start no run after this many minutes (default 60)")
    p.add_argument("--stacks", type=Path, default=None,
                   help="folder for the gdb stacks of hung runs (default: none written)")
    args = p.parse_args()
    if args.runs < 1 or args.parallel < 1 or args.timeout <= 0 or args.busy < 0:
        p.error("--runs and --parallel must be >= 1, --timeout > 0 and --busy >= 0")
    if args.stacks is not None:
        args.stacks.mkdir(parents=True, exist_ok=True)

    tmp = Path(tempfile.mkdtemp(prefix="kresling-soak-"))
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    env["KRESLING_CACHE_DIR"] = "none" if args.cache == "none" else str(tmp / "cache")
    start = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    load_before = os.getloadavg()
    warm = {}
    if args.cache == "private":
        print("warm-up: one run of every command, one at a time", flush=True)
        for rec in soak(args.commands, env, tmp / "warm", 1, 2 * args.timeout,
                        float("inf"), args.stacks):
            warm[rec["name"]] = rec
    busy = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(args.busy)]
    t0 = time.monotonic()
    try:
        jobs = [name for name in args.commands for _ in range(args.runs)]
        print(f"soak: {len(jobs)} runs, {args.parallel} at a time, {args.busy} busy "
              f"process(es) beside them, timeout {args.timeout:g} s", flush=True)
        done = soak(jobs, env, tmp, args.parallel, args.timeout,
                    t0 + 60.0 * args.max_minutes, args.stacks)
    finally:
        for b in busy:
            b.kill()
            b.wait()
    elapsed = time.monotonic() - t0
    load_after = os.getloadavg()
    shutil.rmtree(tmp, ignore_errors=True)

    rows, per = [], {}
    for name in args.commands:
        recs = [r for r in done if r["name"] == name]
        ok = [r["wall"] for r in recs if r["outcome"] == "ok"]
        w = warm.get(name)
        per[name] = dict(
            command=command_line(name), runs=len(recs),
            hangs=sum(r["outcome"] == "hang" for r in recs),
            failures=sum(r["outcome"] == "fail" for r in recs),
            median_s=statistics.median(ok) if ok else None, max_s=max(ok) if ok else None,
            warmup_s=w["wall"] if w else None, warmup=w["outcome"] if w else None,
            failed_stderr=[r["stderr"] for r in recs if r["outcome"] == "fail"][:3])
        d = per[name]
        rows.append([name, d["runs"], d["hangs"], d["failures"], d["median_s"], d["max_s"],
                     d["warmup_s"], f"`{d['command']}`"])
    table = md_table(["command", "runs", "hangs", "failures", "median wall (s)",
                      "max wall (s)", "warm-up (s)", "command line"], rows)
    conditions = (
        f"Soak started {start}: {args.runs} runs of each command, {args.parallel} at a time, "
        f"each under a {args.timeout:g} s timeout; compilation cache: "
        + ("a private folder, warmed by one run of every command (warm-up column)"
           if args.cache == "private" else "off (`KRESLING_CACHE_DIR=none`: every run compiles)")
        + f"; {args.busy} CPU-bound process(es) beside the runs. Load average (1, 5, 15 min) "
        f"{', '.join(f'{x:.1f}' for x in load_before)} before, "
        f"{', '.join(f'{x:.1f}' for x in load_after)} after; the soak took {elapsed:.0f} s. "
        "A hang is a run killed at the timeout, a failure a nonzero exit; the wall times are "
        "those of the runs that returned. Run from the repository root (`TMP`: a new temporary "
        "folder per run).")
    write_results("soak", conditions + "\n\n" + table,
                  dict(args=dict(runs=args.runs, parallel=args.parallel, timeout=args.timeout,
                                 cache=args.cache, busy=args.busy,
                                 max_minutes=args.max_minutes),
                       started=start, load_before=load_before, load_after=load_after,
                       elapsed_s=elapsed, commands=per))


if __name__ == "__main__":
    main()
