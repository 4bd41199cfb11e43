"""The package's store for JAX's persistent compilation cache: atomic writes, no lock, no scan.

JAX's own store (`jax._src.lru_cache.LRUCache`) either has no size cap, and then writes each
entry in place (a process reading it meanwhile, another test worker or the other process of a
distributed basin map, gets a torn entry: JAX warns and compiles the program again), or has a
cap, and then takes a file lock around every read and write and, before each write, lists the
whole folder and reads every entry's access-time file to decide what to evict: a write's cost
grows with the number of entries (`benchmarks/cache_store.py`, 2 cores: 36 ms per write at
1,000 entries, 0.16 s at 5,000, 0.67 s at 20,000; a cold command writes 10-20 programs, and the
package's entries average about 12 kB, so a 2 GiB cap would allow some 170,000 of them).

`FileCache` keeps JAX's file layout (``<key>-cache``, and ``<key>-atime`` holding the last use
in nanoseconds) so that JAX's own store, and older versions of this package, can share the
folder, and changes how entries are written and evicted:

- an entry is written to a temporary file and renamed into place (`kresling_jax._cache.
  write_atomic`), so a reader sees the whole entry or none, and no lock is needed; a write
  replaces what is there (JAX writes only after a miss, or after an entry failed to load: a
  truncated one, say, left by a writer killed mid-write, is replaced rather than kept);
- its access-time file is written before the rename and again after it, so that an entry JAX's
  capped store lists has one even where an eviction ran in between; a read refreshes it (what
  eviction orders by);
- eviction is not done here, per write, but by `kresling_jax._cache.evict_if_due`, once a day
  (`kresling_jax.enable_cache`).

JAX has no public interface for a custom store: `install` sets the store of JAX's compilation
cache module, as JAX's own lazy initialisation does, and only where that has not happened yet;
`active_folder` reads it. Every use of that module's internals is in this file.
"""

from __future__ import annotations

import contextlib
import time
from pathlib import Path

from jax._src import compilation_cache as _jax_cache
from jax._src.compilation_cache_interface import CacheInterface

from ._cache import ATIME_SUFFIX, CACHE_SUFFIX, write_atomic


def _stamp(path: Path) -> None:
    """Write the current time to an access-time file, in JAX's format (nanoseconds, 8 bytes,
    little-endian). A failed write (a read-only cache) costs only the entry's place in the
    eviction order."""
    with contextlib.suppress(OSError):
        path.write_bytes(time.time_ns().to_bytes(8, "little"))


class FileCache(CacheInterface):
    """A folder of compiled programs, written atomically (module docstring).

    **Arguments:**

    - `path`: the folder (created if missing).
    """

    def __init__(self, path: str | Path):
        self._path = Path(path)  # the attribute JAX's cache module reads
        self._path.mkdir(parents=True, exist_ok=True)

    @property
    def path(self) -> Path:
        """The folder."""
        return self._path

    def get(self, key: str) -> bytes | None:
        """The entry stored under `key`, or None."""
        if not key:
            raise ValueError("key cannot be empty")
        try:
            value = (self._path / f"{key}{CACHE_SUFFIX}").read_bytes()
        except FileNotFoundError:
            return None
        _stamp(self._path / f"{key}{ATIME_SUFFIX}")
        return value

    def put(self, key: str, value: bytes) -> None:
        """Store `value` under `key`, whole, replacing what is there (module docstring)."""
        if not key:
            raise ValueError("key cannot be empty")
        atime = self._path / f"{key}{ATIME_SUFFIX}"
        _stamp(atime)
        write_atomic(self._path / f"{key}{CACHE_SUFFIX}", value)
        _stamp(atime)


def install(path: str | Path) -> bool:
    """Make a `FileCache` at `path` the store of JAX's persistent compilation cache in this
    process.

    **Returns:** True when it is in use (installed now, or already: a store of this package
    installed earlier for another folder is moved to `path`, since it holds nothing but its
    folder); False where JAX has set up a store of its own (a program was compiled with a cache
    on before this call), where JAX is asked to check cache contents against fresh
    compilations (its checking store wraps its own), or where this JAX's compilation cache
    module is not laid out as expected. The caller then keeps JAX's own store."""
    import jax

    if getattr(jax.config, "jax_compilation_cache_check_contents", False):
        return False
    path = Path(path)
    try:
        with _jax_cache._cache_initialized_mutex:
            current = _jax_cache._cache
            if isinstance(current, FileCache):
                if current.path != path:
                    _jax_cache._cache = FileCache(path)
                return True
            if current is not None or _jax_cache._cache_initialized:
                return False
            _jax_cache._cache = FileCache(path)
            _jax_cache._cache_initialized = True
    except AttributeError:
        return False
    return True


def active_folder() -> Path | None:
    """The folder of the store JAX's compilation cache has started with in this process (this
    package's or JAX's own), or None before it has."""
    folder = getattr(getattr(_jax_cache, "_cache", None), "_path", None)
    return None if folder is None else Path(str(folder))
