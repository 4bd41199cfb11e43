"""The persistent compilation cache's store: cost of a write and a read against the number of
entries, for JAX's size-capped store and the package's (`kresling_jax._filecache`), and what a
cold command pays for it.

JAX's capped store (`jax._src.lru_cache.LRUCache`, with the package's 2 GiB cap) takes a file
lock around every read and write and, before each write, lists the folder and reads every
entry's access-time file. The package's store writes each entry whole (a temporary file renamed
into place) with no lock and no listing, and leaves eviction to `kresling_jax._cache.
evict_if_due`, which lists the folder at most once an hour.

Part 1, in this process: a folder filled with N entries of 12 kB (the mean size of the
package's compiled programs) and their access-time files; each store writes W new entries and
reads W existing ones; median per call. The eviction check is one `evict_if_due` over the same
folder (nothing to evict: the folder is below the cap).

Part 2, subprocesses: a cold `kresling run` (the default scene, figure included: no programs of
its own in the cache) with an empty cache and with one holding N entries, under each store (the
baseline process is told to keep JAX's store), the arms alternating.

    python benchmarks/cache_store.py [--quick] [--no-commands]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import device_line, md_table, write_results
from jax._src.lru_cache import LRUCache

from kresling_jax import _cache
from kresling_jax._filecache import FileCache

ENTRY_BYTES = 12_000
WRITES = 20
SIZES = (0, 1_000, 5_000, 20_000)
QUICK_SIZES = (0, 1_000, 5_000)
COMMAND_ENTRIES = 5_000
# A process of the baseline arm: the command line with JAX's own (capped) store.
_JAX_STORE = ("import sys\nfrom kresling_jax import _cache\n"
              "_cache._use_package_store = lambda folder: False\n"
              "from kresling_jax.cli import main\nsys.exit(main(sys.argv[1:]))\n")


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
    folder = root / "jax-bench"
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


def cold_command(root: Path, entries: int, package_store: bool) -> float:
    """Wall seconds of a cold `kresling run` with a cache holding `entries` fillers."""
    import jax

    shutil.rmtree(root, ignore_errors=True)
    fill(root / f"jax-{jax.__version__}", entries)
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    env["KRESLING_CACHE_DIR"] = str(root)
    head = ["-m", "kresling_jax"] if package_store else ["-c", _JAX_STORE]
    cmd = [sys.executable, *head, "run", "--out", str(root / "out")]
    t = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, capture_output=True, timeout=900)
    return time.perf_counter() - t


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="up to 5,000 entries, one call each")
    ap.add_argument("--no-commands", action="store_true", help="skip part 2 (cold commands)")
    args = ap.parse_args(argv)
    print(device_line())
    sizes = QUICK_SIZES if args.quick else SIZES
    rows, data = [], {"stores": [], "commands": []}
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            c = store_costs(Path(tmp) / f"n{n}", n)
            data["stores"].append(dict(entries=n, **c))
            rows.append([n, round(c["jax_write_ms"], 2), round(c["package_write_ms"], 2),
                         round(c["jax_write_ms"] / c["package_write_ms"], 1),
                         round(c["jax_read_ms"], 2), round(c["package_read_ms"], 2),
                         round(c["eviction_check_ms"], 1)])
            print(md_table(STORE_HEADER, rows[-1:]))
        command_rows = []
        if not args.no_commands:
            repeats = 1 if args.quick else 2
            times = {}
            for _ in range(repeats):
                for store in ("jax", "package"):
                    for entries in (0, COMMAND_ENTRIES):
                        wall = cold_command(Path(tmp) / "cmd", entries, store == "package")
                        times.setdefault((store, entries), []).append(wall)
            for store in ("jax", "package"):
                empty = min(times[(store, 0)])
                full = min(times[(store, COMMAND_ENTRIES)])
                command_rows.append([store, round(empty, 2), round(full, 2),
                                     round(full - empty, 2)])
                data["commands"].append(dict(store=store, empty_s=times[(store, 0)],
                                             filled_s=times[(store, COMMAND_ENTRIES)]))
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    parts = ["## Compilation-cache store: JAX's capped store against the package's", "",
             f"Per call, median of {WRITES}; entries of {ENTRY_BYTES // 1000} kB.", "",
             md_table(STORE_HEADER, rows), ""]
    if command_rows:
        parts += [f"Cold `kresling run` (default scene), empty cache against {COMMAND_ENTRIES:,} "
                  "entries, best of the calls (arms alternating):", "",
                  md_table(["store", "empty s", f"{COMMAND_ENTRIES:,} entries s", "extra s"],
                           command_rows), ""]
    parts.append(f"Load average at the end: {load} (2 cores).")
    md = "\n".join(parts)
    print(md)
    write_results("cache_store", md, dict(data, quick=args.quick, writes=WRITES,
                                          entry_bytes=ENTRY_BYTES))


STORE_HEADER = ["entries", "write ms, JAX capped", "write ms, package", "write JAX / package",
                "read ms, JAX capped", "read ms, package", "eviction check ms (hourly)"]


if __name__ == "__main__":
    main()
