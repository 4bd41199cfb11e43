"""A persistent compilation cache: compiled programs kept on disk between processes.

JAX's own persistent cache (`jax_compilation_cache_dir`) in a per-user directory. Its keys hash
the lowered program together with the jax and jaxlib versions, the backend and the compile
options, so a new jax never loads a stale program; each jax version also gets its own
subdirectory, so that old entries can simply be deleted. Entries are written whole under a file
lock (the `filelock` package, used by JAX's cache when a size cap is set), so concurrent
processes share one directory safely.

Where the cache lives:

- ``$KRESLING_CACHE_DIR`` if set (``none``, ``off``, ``0`` or the empty string disable it);
- else ``$XDG_CACHE_HOME/kresling_jax``;
- else ``~/.cache/kresling_jax``.

The command line turns it on for every command; the Python API does so once a user calls
`enable_cache` (before the first compilation of the process). With it on, the package also keeps
its programs already traced (``exported/``, `kresling_jax._export`) and the few results whose
inputs repeat between calls (``results/``, at most 256 MiB: the statics of the designs of a
basin map or of a scene's chain, and the initial twists of a map's cells), beside JAX's entries.
"""

from __future__ import annotations

import os
from pathlib import Path

_OFF = ("", "none", "off", "0", "false")
# Size cap of the cache (bytes): JAX evicts least-recently-used entries beyond it.
MAX_CACHE_BYTES = 2 * 1024**3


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
    them in memory either way. An explicit ``JAX_COMPILATION_CACHE_DIR`` in the environment
    takes precedence over both `path` and `cache_dir()`, and its settings are left as they are
    (the test suite uses it for a cache of its own).
    """
    if fast_compile:
        from ._xla import prefer_fast_compile

        prefer_fast_compile()
    import jax

    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        # A cache managed by whoever set it (jax reads the variable itself): leave its
        # settings alone. Turning on eviction there would trip over entries written without
        # access-time files.
        return Path(os.environ["JAX_COMPILATION_CACHE_DIR"])
    root = cache_dir() if path is None else Path(path).expanduser()
    if root is None:
        return None
    sub = root / f"jax-{jax.__version__}"
    sub.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(sub))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_time))
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    # With a size cap JAX locks every read and write of the cache (filelock, a dependency).
    jax.config.update("jax_compilation_cache_max_size", MAX_CACHE_BYTES)
    return sub
