"""A persistent compilation cache: compiled programs kept on disk between processes.

JAX's own persistent cache (`jax_compilation_cache_dir`) in a per-user directory. Its keys hash
the lowered program together with the jax and jaxlib versions, the backend and the compile
options, so a new jax never loads a stale program; each jax version also gets its own
subdirectory, so that old entries age out of the eviction order first.

Where the cache lives:

- ``$KRESLING_CACHE_DIR`` if set (``none``, ``off``, ``0`` or the empty string disable it);
- else ``$XDG_CACHE_HOME/kresling_jax``;
- else ``~/.cache/kresling_jax``.

The command line turns it on for every command; the Python API does so once a user calls
`enable_cache` (before the first compilation of the process). With it on, the package also keeps
its programs already traced (``exported/``, `kresling_jax._export`) and the few results whose
inputs repeat between calls (``results/``, at most 256 MiB: the statics of the designs of a
basin map or of a scene's chain, and the initial twists of a map's cells), beside JAX's entries.

Concurrent processes share one directory safely: every file is written whole, to a temporary
file renamed into place (`write_atomic`; JAX's entries through the package's store,
`kresling_jax._filecache`), so a reader sees a whole file or none, and no lock is taken. The
compiled and serialized programs are held to `MAX_CACHE_BYTES` (the stored results have their
own cap) by `evict_if_due`, which deletes the least recently used ones and runs at most once a
day (`EVICT_EVERY_SECONDS`), when a process turns the cache on: a write costs the same however
many entries the cache holds, and the check lists every entry (about 30 ms per thousand on
2 cores).
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import re
import secrets
import time
from pathlib import Path

_OFF = ("", "none", "off", "0", "false")
# Size cap of the cache directory's compiled programs and serialized programs (bytes, every
# jax version's together; the stored results have their own cap, `_export.MAX_RESULT_BYTES`):
# `evict_if_due` deletes the least recently used beyond it.
MAX_CACHE_BYTES = 2 * 1024**3
# How often a process that turns the cache on checks its size (seconds).
EVICT_EVERY_SECONDS = 86400.0
# The file whose modification time is the last check (in the cache directory).
_EVICTED = ".last-eviction"
# JAX's file names for an entry and for its last use (`kresling_jax._filecache`), and the lock
# file of its own size-capped store.
CACHE_SUFFIX = "-cache"
ATIME_SUFFIX = "-atime"
_JAX_LOCK = ".lockfile"
# The subdirectories `enable_cache` makes (one per jax version), and the temporary files
# `write_atomic` makes for an entry or a serialized program.
_VERSION_DIR = re.compile(r"jax-\d+\.\d+\S*")
_ENTRY_TMP = re.compile(r".*(-cache|\.bin).*\.tmp")
# A temporary file this old is a writer's leftover (a process killed mid-write), not a write
# in progress, and an access-time file this old without its entry is an orphan (seconds).
_STALE_SECONDS = 3600.0


def write_atomic(path: Path, data: bytes) -> None:
    """Write `data` to `path` whole: to a temporary file in the same folder, renamed into
    place, so that a concurrent reader finds the old file, the new one or none, never part of
    one. The folder is created if missing; the file's permissions are those `open` gives (the
    umask applies; `tempfile.mkstemp` would make it owner-only)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}{os.getpid()}-{secrets.token_hex(6)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def evict_oldest(entries: list[tuple[float, int, tuple[str, ...]]], max_bytes: int) -> int:
    """Delete entries, least recently used first, until the others hold at most `max_bytes`.

    **Arguments:**

    - `entries`: ``(last_use, size, paths)`` per entry: a time (any clock, only its order
      counts; ``inf`` keeps an entry), its size in bytes, and its files, deleted in this
      order (an entry's main file first).
    - `max_bytes`: the size to get down to.

    **Returns:** the number of entries deleted. A file another process removed meanwhile
    counts as deleted."""
    total = sum(size for _, size, _ in entries)
    deleted = 0
    for last_use, size, paths in sorted(entries):
        if total <= max_bytes or last_use == float("inf"):
            break
        for name in paths:
            with contextlib.suppress(OSError):
                os.remove(name)
        total -= size
        deleted += 1
    return deleted


def _version_dirs(root: Path) -> list[Path]:
    """The per-jax-version subdirectories of the cache directory `root`."""
    with contextlib.suppress(OSError):
        return sorted(p for p in root.iterdir()
                      if _VERSION_DIR.fullmatch(p.name) and p.is_dir())
    return []


def _entries(root: Path, now: float) -> list[tuple[float, int, tuple[str, ...]]]:
    """Every entry of the cache directory `root` (see `evict_oldest`): JAX's entries (their
    last use is their access-time file's, else their own modification time) and the
    serialized programs of each jax version's subdirectory. Stored results are left to their
    own cap (`kresling_jax._export.stored`). Writers' leftover temporary files and orphaned
    access-time files are deleted."""
    out = []
    for folder in _version_dirs(root):
        for sub in (folder, folder / "exported"):
            stats: dict[str, os.stat_result] = {}
            with contextlib.suppress(OSError):
                for e in os.scandir(sub):
                    with contextlib.suppress(OSError):  # removed meanwhile
                        if e.is_file(follow_symlinks=False):
                            stats[e.name] = e.stat(follow_symlinks=False)
            for name, st in stats.items():
                path = os.path.join(sub, name)
                stale = now - st.st_mtime > _STALE_SECONDS
                if name.endswith(CACHE_SUFFIX):
                    atime_name = name[: -len(CACHE_SUFFIX)] + ATIME_SUFFIX
                    used = stats[atime_name].st_mtime if atime_name in stats else st.st_mtime
                    out.append((used, st.st_size, (path, os.path.join(sub, atime_name))))
                elif name.endswith(".bin"):
                    out.append((st.st_mtime, st.st_size, (path,)))
                elif stale and (_ENTRY_TMP.fullmatch(name) or (
                        name.endswith(ATIME_SUFFIX)
                        and name[: -len(ATIME_SUFFIX)] + CACHE_SUFFIX not in stats)):
                    with contextlib.suppress(OSError):
                        os.remove(path)
    return out


@contextlib.contextmanager
def _jax_locks(root: Path):
    """Hold the lock of JAX's own capped store in every subdirectory where it has been used
    (it lists its folder and reads every entry's access-time file before a write, and fails on
    a pair deleted meanwhile). Without the `filelock` package no such store can have run."""
    try:
        import filelock
    except ImportError:
        yield
        return
    with contextlib.ExitStack() as stack:
        for folder in _version_dirs(root):
            if (folder / _JAX_LOCK).exists():
                stack.enter_context(filelock.FileLock(folder / _JAX_LOCK, timeout=10))
        yield


def evict_if_due(root: str | os.PathLike, *, max_bytes: int = MAX_CACHE_BYTES,
                 every: float = EVICT_EVERY_SECONDS) -> int | None:
    """Hold the cache directory `root` to `max_bytes`, if its last check is older than
    `every` seconds (default a day; a check lists every entry, about 30 ms per thousand on 2
    cores).

    **Returns:** the number of entries deleted, or None when no check was due (or the cache is
    read-only, or JAX's own store held its lock for 10 s). The least recently used go first
    (see `evict_oldest`), across every jax version's subdirectory: entries of a jax no longer
    installed are never used again, and age out."""
    root = Path(root)
    stamp = root / _EVICTED
    now = time.time()
    with contextlib.suppress(OSError):
        if now - stamp.stat().st_mtime < every:
            return None
    try:
        stamp.touch()
        with _jax_locks(root):
            return evict_oldest(_entries(root, now), max_bytes)
    except (OSError, TimeoutError):  # read-only, or a lock held too long: next time
        return None


def cache_dir() -> Path | None:
    """The cache directory this process would use (see the module docstring), or None when
    ``KRESLING_CACHE_DIR`` disables it. Nothing is created."""
    env = os.environ.get("KRESLING_CACHE_DIR")
    if env is not None:
        return None if env.strip().lower() in _OFF else Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "kresling_jax"


def enable_cache(path: str | os.PathLike | None = None, *,
                 min_compile_time: float = 0.0, fast_compile: bool = True) -> Path | None:
    """Turn on JAX's persistent compilation cache for this process.

    **Arguments:**

    - `path`: the cache directory; default `cache_dir()` (which honours
      ``KRESLING_CACHE_DIR``, including ``KRESLING_CACHE_DIR=none`` to disable it).
    - `min_compile_time`: programs that compiled faster than this (seconds) are not stored
      (default 0: every program).
    - `fast_compile`: also select XLA's faster-compiling CPU emitters
      (`kresling_jax.prefer_fast_compile`, about 40 % less compile time; default True). It
      takes effect only before the first JAX computation of the process, and a choice already
      made in ``XLA_FLAGS`` is kept.

    **Returns:** the directory in use (a subdirectory per jax version), or None when the cache
    is disabled (then nothing is written anywhere).

    Call it before the first compilation; a process whose programs were already compiled keeps
    them in memory either way, and keeps JAX's own way of writing the cache if it was on by
    then. An explicit ``JAX_COMPILATION_CACHE_DIR`` in the environment takes precedence over
    both `path` and `cache_dir()`: its settings are left as they are and nothing in it is
    evicted, but its entries are written whole too (the test suite uses it for a cache of its
    own), except where it is not a local folder or JAX has a size cap set for it (then JAX's
    own store enforces the cap). Turning the cache on also deletes its least recently used
    entries beyond `MAX_CACHE_BYTES` (`evict_if_due`, at most once a day).
    """
    if fast_compile:
        from ._xla import prefer_fast_compile

        prefer_fast_compile()
    import jax

    managed = os.environ.get("JAX_COMPILATION_CACHE_DIR")
    if managed:
        # A cache managed by whoever set it (jax reads the variable itself): its settings are
        # theirs and nothing is evicted. Its entries go through the package's store, unless it
        # is not a local folder (JAX reaches remote ones through etils) or it has a size cap
        # (JAX's store enforces it).
        if "://" not in managed and jax.config.jax_compilation_cache_max_size == -1:
            _use_package_store(Path(managed))
        return _active_folder() or Path(managed)
    root = cache_dir() if path is None else Path(path).expanduser()
    if root is None:
        return None
    sub = root / f"jax-{jax.__version__}"
    sub.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(sub))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_time))
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    if _use_package_store(sub):
        evict_if_due(root)
        return sub
    started = _active_folder()
    if started is None and importlib.util.find_spec("filelock") is not None:
        # JAX's own store, not started yet: with a size cap it locks every read and write
        # (with the `filelock` package) and evicts by itself. Without `filelock` it has no
        # cap: it writes entries in place and never evicts.
        jax.config.update("jax_compilation_cache_max_size", MAX_CACHE_BYTES)
    return started or sub


def _active_folder() -> Path | None:
    """The folder of the store JAX's compilation cache has started with in this process
    (`kresling_jax._filecache.active_folder`), or None."""
    try:
        from ._filecache import active_folder
    except ImportError:  # a jax laid out otherwise
        return None
    return active_folder()


def _use_package_store(folder: Path) -> bool:
    """Whether JAX's compilation cache writes through the package's store
    (`kresling_jax._filecache.install`) in this process."""
    try:
        from ._filecache import install
    except ImportError:  # a jax laid out otherwise
        return False
    return install(folder)
