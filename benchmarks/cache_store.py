"""The persistent compilation cache's store: cost of a write and a read against the number of
entries, for JAX's size-capped store and the package's (`kresling_jax._filecache`), and what a
cold command pays for it.

JAX's capped store (`jax._src.lru_cache.LRUCache`, with the package's 2 GiB cap) takes a file
lock around every read and write and, before each write, lists the folder and reads every
entry's access-time file. The package's store writes each entry whole (a temporary file renamed
into place) with no lock and no listing, and leaves eviction to `kresling_jax._cache.
evict_if_due`, which lists the folder at most once a day.

Part 1, in this process: a folder filled with N entries of 12 kB (the mean size of the
package's compiled programs) and their access-time files; each store writes W new entries and
reads W existing ones; median per call. The eviction check is one `evict_if_due` over the same
folder (nothing to evict: the folder is below the cap).

Part 2, subprocesses: a cold `kresling run` (the default scene, figure included: no programs of
its own in the cache) with an empty cache and with one holding 5,000 entries, under each store
(the baseline process is told to keep JAX's store), the arms alternating; besides its wall time
(which drifts by seconds on a shared machine) each process times its own calls of the store.

    python benchmarks/cache_store.py [--quick] [--no-commands] [--repeats K]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
from _common import device_line, md_table, write_results
from jax._src.lru_cache import LRUCache

from kresling_jax import _cache
from kresling_jax._filecache import FileCache

ENTRY_BYTES = 12_000
WRITES = 20
SIZES = (0, 1_000, 5_000, 20_000)
QUICK_SIZES = (0, 1_000, 5_000)
COMMAND_ENTRIES = 5_000
STORE_HEADER = ["entries", "write ms, JAX capped", "write ms, package", "write JAX / package",
                "read ms, JAX capped", "read ms, package", "eviction check ms (daily)"]
# A cold command in a process of its own, under one store (argv[1]: "jax" keeps JAX's capped
# store, "package" the package's), timing every call of the store; the totals go to the file
# named by $STORE_TIMES.
_CHILD = """
import json, os, sys, time
from jax._src.lru_cache import LRUCache
from kresling_jax import _cache, _filecache
if sys.argv[1] == "jax":
    _cache._use_package_store = lambda folder: False
cls = LRUCache if sys.argv[1] == "jax" else _filecache.FileCache
spent = {"put_s": 0.0, "get_s": 0.0, "puts": 0, "gets": 0}
def timed(name, fn):
    def call(self, *args):
        t = time.perf_counter()
        try:
            return fn(self, *args)
        finally:
            spent[name + "_s"] += time.perf_counter() - t
            spent[name + "s"] += 1
    return call
cls.put, cls.get = timed("put", cls.put), timed("get", cls.get)
from kresling_jax.cli import main
rc = main(sys.argv[2:])
with open(os.environ["STORE_TIMES"], "w") as f:
    json.dump(spent, f)
sys.exit(rc)
"""


def fill(folder: Path, n: int, prefix: str = "jit_filler") -> None:
    """`n` entries of `ENTRY_BYTES` with access-time files, as JAX lays them out."""
    folder.mkdir(parents=True, exist_ok=True)
    value = os.urandom(ENTRY_BYTES)
    stamp = time.time_ns().to_bytes(8, "little")
    for k in range(n):
        (folder / f"{prefix}{k}-cache").write_bytes(value)
        (folder / f"{prefix}{k}-atime").write_bytes(stamp)


def per_call(fn, keys) -> float:
    """Median seconds of ``fn(key)`` over `keys`."""
    times = []
    for key in keys:
        t = time.perf_counter()
        fn(key)
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def store_costs(root: Path, n: int) -> dict:
    folder = root / f"jax-{jax.__version__}"  # a folder the eviction check lists
    fill(folder, n)
    fill(folder, WRITES, prefix="jit_existing")
    value = os.urandom(ENTRY_BYTES)
    out = {}
    for name, store in (("jax", LRUCache(str(folder), max_size=_cache.MAX_CACHE_BYTES)),
                        ("package", FileCache(folder))):
        new = [f"jit_new_{name}{k}" for k in range(WRITES)]
        out[f"{name}_write_ms"] = 1e3 * per_call(lambda key: store.put(key, value), new)
        out[f"{name}_read_ms"] = 1e3 * per_call(
            store.get, [f"jit_existing{k}" for k in range(WRITES)])
    (root / _cache._EVICTED).unlink(missing_ok=True)
    t = time.perf_counter()
    _cache.evict_if_due(root, every=0.0)
    out["eviction_check_ms"] = 1e3 * (time.perf_counter() - t)
    shutil.rmtree(folder)
    return out


def cold_command(root: Path, entries: int, store: str) -> dict:
    """A cold `kresling run` with a cache holding `entries` fillers, under `store`: its wall
    seconds and the time its process spent in the store's reads and writes."""
    shutil.rmtree(root, ignore_errors=True)
    fill(root / f"jax-{jax.__version__}", entries)
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    env.update(KRESLING_CACHE_DIR=str(root), STORE_TIMES=str(root / "times.json"))
    cmd = [sys.executable, "-c", _CHILD, store, "run", "--out", str(root / "out")]
    t = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, capture_output=True, timeout=900)
    wall = time.perf_counter() - t
    return dict(wall_s=wall, **json.loads((root / "times.json").read_text()))


def _ratio(x: float):
    return round(x) if x >= 100 else round(x, 1)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="up to 5,000 entries, one call each")
    ap.add_argument("--no-commands", action="store_true", help="skip part 2 (cold commands)")
    ap.add_argument("--repeats", type=int, default=3,
                    help="cold commands per arm (default 3; 1 with --quick)")
    args = ap.parse_args(argv)
    print(device_line())
    sizes = QUICK_SIZES if args.quick else SIZES
    rows, data = [], {"stores": [], "commands": []}
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            c = store_costs(Path(tmp) / f"n{n}", n)
            data["stores"].append(dict(entries=n, **c))
            rows.append([n, round(c["jax_write_ms"], 2), round(c["package_write_ms"], 2),
                         _ratio(c["jax_write_ms"] / c["package_write_ms"]),
                         round(c["jax_read_ms"], 2), round(c["package_read_ms"], 2),
                         round(c["eviction_check_ms"], 1)])
            print(md_table(STORE_HEADER, rows[-1:]))
        command_rows = []
        if not args.no_commands:
            repeats = 1 if args.quick else args.repeats
            runs = {}
            for _ in range(repeats):
                for store in ("jax", "package"):
                    for entries in (0, COMMAND_ENTRIES):
                        runs.setdefault((store, entries), []).append(
                            cold_command(Path(tmp) / "cmd", entries, store))
            for (store, entries), rs in runs.items():
                med = {k: statistics.median(r[k] for r in rs) for k in rs[0]}
                command_rows.append([store, f"{entries:,}", round(med["wall_s"], 1),
                                     round(max(r["wall_s"] for r in rs)
                                           - min(r["wall_s"] for r in rs), 1),
                                     int(med["puts"]), round(med["put_s"], 3),
                                     int(med["gets"]), round(med["get_s"], 3)])
                data["commands"].append(dict(store=store, entries=entries, runs=rs))
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    parts = ["## Compilation-cache store: JAX's capped store against the package's", "",
             f"Per call, median of {WRITES}; entries of {ENTRY_BYTES // 1000} kB.", "",
             md_table(STORE_HEADER, rows), ""]
    if command_rows:
        parts += ["Cold `kresling run` (default scene) in a process of its own, with an empty "
                  f"cache and with {COMMAND_ENTRIES:,} entries, under each store; medians of "
                  "the calls (arms alternating), the wall time's spread (largest minus "
                  "smallest) and the time the process spent in the store's writes and reads:",
                  "", md_table(["store", "entries", "wall s", "wall spread s", "writes",
                                "in writes s", "reads", "in reads s"], command_rows), ""]
    parts.append(f"Load average at the end: {load} (2 cores).")
    md = "\n".join(parts)
    print(md)
    write_results("cache_store", md, dict(data, quick=args.quick, writes=WRITES,
                                          entry_bytes=ENTRY_BYTES))


if __name__ == "__main__":
    main()
