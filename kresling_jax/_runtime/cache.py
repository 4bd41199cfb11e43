"""A persistent compilation cache: compiled programs kept on disk between processes.

JAX's own persistent cache (its documented ``jax_compilation_cache_dir`` options) in a per-user
folder, one subfolder per jax version (its keys already cover the jax version, the backend and
the compile options; the subfolders let an old version's entries age out first):

- ``$KRESLING_CACHE_DIR`` if set (``none``, ``off``, ``0``, ``false`` or the empty string turn
  it off);
- else ``$XDG_CACHE_HOME/kresling_jax``;
- else ``~/.cache/kresling_jax``.

The command line turns it on for every command that computes; the Python API once a user calls
`enable_cache`. Beside JAX's entries the package keeps its serialized programs and stored
results (`kresling_jax._runtime.programs`). JAX's store writes without a size cap (a capped
store would list the whole folder before every write); `evict_if_due` holds the folder to
`MAX_CACHE_BYTES`, least recently used first, at most once a day, when a process turns the
cache on.
"""

from __future__ import annotations

import contextlib
import os
import re
import time
from pathlib import Path

_OFF = ("", "none", "off", "0", "false")
# Size cap of the cache folder (bytes, every jax version's subfolder together, stored results
# included): `evict_if_due` deletes the least recently used files beyond it.
MAX_CACHE_BYTES = 2 * 1024**3
# How often a process that turns the cache on checks the folder's size (seconds).
EVICT_EVERY_SECONDS = 86400.0
# The file whose modification time is the last check (in the cache folder).
_EVICTED = ".last-eviction"
# The subfolders `enable_cache` makes (one per jax version).
_VERSION_DIR = re.compile(r"jax-\d+\.\d+\S*")
# A writer's temporary file (`kresling_jax._io.atomic_write_bytes`) older than this is a
# leftover of a process killed mid-write, not a write in progress (seconds).
_STALE_SECONDS = 3600.0


def cache_dir() -> Path | None:
    """The cache folder this process would use (module docstring), or None when
    ``KRESLING_CACHE_DIR`` turns the cache off. Nothing is created."""
    env = os.environ.get("KRESLING_CACHE_DIR")
    if env is not None:
        return None if env.strip().lower() in _OFF else Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "kresling_jax"


def enable_cache(path: str | os.PathLike | None = None, *,
                 min_compile_time: float = 0.0) -> Path | None:
    """Turn on JAX's persistent compilation cache for this process.

    **Arguments:**

    - `path`: the cache folder; default `cache_dir()` (which honours ``KRESLING_CACHE_DIR``,
      including ``KRESLING_CACHE_DIR=none`` to turn the cache off).
    - `min_compile_time`: programs that compiled faster than this (seconds) are not stored
      (default 0: every program).

    **Returns:** the folder in use (a subfolder per jax version), or None when the cache is
    off (then nothing is written anywhere).

    Call it before the first compilation of the process. An explicit
    ``JAX_COMPILATION_CACHE_DIR`` in the environment wins over both `path` and `cache_dir()`:
    that cache is its owner's, so its settings are left as they are and nothing in it is
    evicted. Turning the cache on deletes the least recently used files beyond
    `MAX_CACHE_BYTES` (`evict_if_due`, at most once a day). For the fastest first compilations
    on CPU call `kresling_jax.prefer_fast_compile` before anything else too.
    """
    import jax

    managed = os.environ.get("JAX_COMPILATION_CACHE_DIR")
    if managed:
        return Path(managed)
    root = cache_dir() if path is None else Path(path).expanduser()
    if root is None:
        return None
    sub = root / f"jax-{jax.__version__}"
    sub.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(sub))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_time))
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    evict_if_due(root)
    return sub


def active_folder() -> Path | None:
    """The folder of the persistent compilation cache this process uses, or None."""
    import jax

    folder = jax.config.jax_compilation_cache_dir
    return Path(folder) if folder else None


def evict_oldest(entries: list[tuple[float, int, str]], max_bytes: int) -> int:
    """Delete files, least recently used first, until the rest hold at most `max_bytes`.

    **Arguments:**

    - `entries`: ``(last_use, size, path)`` per file: a time (any clock, only its order counts;
      ``inf`` keeps a file), its size in bytes and its path.
    - `max_bytes`: the size to get down to.

    **Returns:** the number of files deleted (one another process removed meanwhile counts).
    """
    total = sum(size for _, size, _ in entries)
    deleted = 0
    for last_use, size, path in sorted(entries):
        if total <= max_bytes or last_use == float("inf"):
            break
        with contextlib.suppress(OSError):
            os.remove(path)
        total -= size
        deleted += 1
    return deleted


def _entries(root: Path, now: float) -> list[tuple[float, int, str]]:
    """Every file of the jax-version subfolders of `root` (recursively), its last use the later
    of its access and modification times. Writers' leftover temporary files are deleted."""
    out = []
    for folder in sorted(p for p in root.iterdir() if _VERSION_DIR.fullmatch(p.name)):
        for dirpath, _, names in os.walk(folder):
            for name in names:
                path = os.path.join(dirpath, name)
                with contextlib.suppress(OSError):  # removed meanwhile
                    st = os.stat(path, follow_symlinks=False)
                    if name.endswith(".tmp"):
                        if now - st.st_mtime > _STALE_SECONDS:
                            os.remove(path)
                        continue
                    out.append((max(st.st_atime, st.st_mtime), st.st_size, path))
    return out


def evict_if_due(root: str | os.PathLike, *, max_bytes: int = MAX_CACHE_BYTES,
                 every: float = EVICT_EVERY_SECONDS) -> int | None:
    """Hold the cache folder `root` to `max_bytes` if its last check is older than `every`
    seconds (default a day).

    **Returns:** the number of files deleted, or None when no check was due or the folder is
    read-only. The least recently used go first, across every jax version's subfolder: entries
    of a jax no longer installed are never used again, and age out. A file deleted while
    another process reads it costs that process a recompilation (JAX warns and compiles)."""
    root = Path(root)
    stamp = root / _EVICTED
    now = time.time()
    with contextlib.suppress(OSError):
        if now - stamp.stat().st_mtime < every:
            return None
    try:
        stamp.touch()
        return evict_oldest(_entries(root, now), max_bytes)
    except OSError:  # read-only: next time
        return None
