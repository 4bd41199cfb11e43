"""Serialized programs: the second process skips tracing as well as compilation.

JAX's persistent compilation cache (`kresling_jax.enable_cache`) keeps compiled programs
between processes, but every process still *traces* its functions before it can look the
program up, and for a diffrax solve with events and several saved series, or for the statics
behind the outcome criterion, tracing is most of a warm command's time (seconds). `call` runs a
function through `jax.export` instead: the first call traces and lowers it once, writes the
serialized StableHLO next to the compilation cache, and any later call with arguments of the
same structure, shapes and dtypes (and the same static configuration, package source, jax
version, backend and float policy) reads it back and calls it. Calling an exported program
costs a small wrapper trace; its compilation is then a hit in the compilation cache.

It is used only where it is safe and pays:

- only when a persistent compilation cache is on (`jax.config.jax_compilation_cache_dir` is
  set: the command line always, the Python API after `kresling_jax.enable_cache`); with the
  cache off (``KRESLING_CACHE_DIR=none``) `call` is the plain function and writes nothing;
- only for concrete arguments: under `jax.jit`, `jax.vmap` or `jax.grad` the function is
  traced as usual, so every public function still composes with them;
- only for programs without host callbacks (`jax.export` refuses those; the callers use
  ``throw=False`` solvers and report failures in result codes, and equinox's runtime argument
  checks are traced as NaN substitutions, `runtime_checks_as_nan`). A function that still
  cannot be exported is called the ordinary way.

`compiled` compiles a program ahead of its call, on placeholder arguments of the right shapes,
and with ``background=True`` in another thread: a command that needs two programs, the second
taking the first one's results as inputs, traces the second, leaves XLA compiling it, and
meanwhile traces, compiles and runs the first (Python's global interpreter lock serialises the
tracing, not XLA's compilation). A scene's run overlaps its simulation program with its
outcome criterion's statics, a basin map its chunk program with its cells' statics and
initial twists: on 2 cores a first call is 2 to 3 s shorter.

`stored` keeps a function's *results* the same way, for the few computations whose inputs
repeat between commands and whose outputs are small next to their cost: the statics of a basin
map's designs and the initial twists of its cells do not depend on the tolerances, the
duration or the kicks, so a map computed again with a new ``--rtol`` reads them back instead
of solving them again. Its key adds the bytes of every input array to a program's key (and
``XLA_FLAGS``, which may change the compiled arithmetic).

The key of a program hashes the name its caller gives, the structure and static fields of the
arguments (static fields of equinox modules are part of the tree structure), every leaf's shape,
dtype and weak type, the source of the package (so an edited checkout never runs a stale
program), the jax and jaxlib versions, the backend and ``jax_enable_x64``. Files are written
whole (a temporary file renamed into place), so concurrent processes are safe: the last writer
wins with identical content.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import pickle
import threading
from pathlib import Path

import equinox as eqx
import jax
import jax.export  # a submodule that `import jax` does not load before jax 0.8

from ._cache import evict_oldest, write_atomic

_SUBDIR = "exported"
_RESULTS = "results"
# Size cap of the stored results (`stored`, bytes): least recently used files go first. A
# 50,000-cell basin map stores about 0.5 MB.
MAX_RESULT_BYTES = 256 * 1024**2


@functools.cache
def _source_digest() -> str:
    """Hash of the package's Python sources (computed once per process: about 1 ms)."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def program_dir() -> Path | None:
    """Where serialized programs live: ``exported/`` inside the active compilation cache
    directory, or None when no persistent compilation cache is on (nothing is exported)."""
    cache = jax.config.jax_compilation_cache_dir
    if not cache:
        return None
    return Path(cache) / _SUBDIR


def _leaf_spec(x) -> tuple:
    return (tuple(x.shape), str(x.dtype), bool(getattr(x, "weak_type", False)))


def program_key(name: str, leaves, in_tree, static) -> str:
    """Hex key of a program (see the module docstring for what it covers)."""
    import jaxlib

    parts = (
        name, str(in_tree), [_leaf_spec(x) for x in leaves], repr(static), _source_digest(),
        jax.__version__, jaxlib.__version__, jax.default_backend(),
        bool(jax.config.jax_enable_x64),
    )
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:32]


def _flat(args) -> tuple[list, object, object]:
    """`args` as a program takes them: its array leaves, their tree, and the static rest."""
    dyn, static = eqx.partition(args, eqx.is_array)
    leaves, in_tree = jax.tree_util.tree_flatten(dyn)
    return leaves, in_tree, static


def _flat_key(name: str, args) -> tuple[list, str]:
    """The array leaves of `args` and the key of the program ``name`` would run on them."""
    leaves, in_tree, static = _flat(args)
    return leaves, program_key(name, leaves, in_tree, static)


def args_key(name: str, args) -> str:
    """The key of the program `name` for arguments `args` (`program_key`): arguments with
    equal keys run on one program, whatever their array values."""
    return _flat_key(name, args)[1]


def is_traced(tree) -> bool:
    """Whether any leaf of `tree` is a tracer (the call is inside `jax.jit`, `jax.vmap`,
    `jax.grad`, ...): then nothing is exported and callers take their traced path."""
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


# `runtime_checks_as_nan` switches a process-wide equinox setting: exports and simulations
# traced in several threads at once keep it switched until the last one ends (a count under a
# lock).
_NAN_LOCK = threading.Lock()
_NAN_STATE = {"depth": 0, "saved": None}


@contextlib.contextmanager
def runtime_checks_as_nan():
    """While tracing for export, equinox's runtime checks (`eqx.error_if`, used by diffrax for
    its argument checks such as "saveat.ts must be increasing") substitute NaN instead of
    raising through a host callback, which `jax.export` cannot serialize. A failed check then
    shows as a non-finite result, which every exported caller reports in its status codes.
    Equinox reads the setting (its ``EQX_ON_ERROR``) when a check is traced, so only the
    functions traced inside this block are affected; jax reuses those traces for later calls
    of the same jitted function with the same argument types in this process, which then
    report a failed check in the same way (a non-finite result and its status code) rather than
    raising. A function already traced before the block keeps its raising checks, and its
    export then fails and falls back to a plain call. The setting is process-wide: a function
    that another thread traces (not for export) while an export or `simulate` traces inside
    this block gets NaN checks too.

    `kresling_jax.simulate` traces its solve in this block as well, for a second reason: a
    program holding a host callback is keyed in the persistent compilation cache by the
    callback's pointer (jax keeps it in the hashed IR), which differs in every process, so it
    would be compiled again by every process (a test worker, a notebook kernel, the next
    command) instead of read back."""
    import equinox._errors as errors

    with _NAN_LOCK:
        if _NAN_STATE["depth"] == 0:
            _NAN_STATE["saved"] = errors.EQX_ON_ERROR
            errors.EQX_ON_ERROR = "nan"
        _NAN_STATE["depth"] += 1
    try:
        yield
    finally:
        with _NAN_LOCK:
            _NAN_STATE["depth"] -= 1
            if _NAN_STATE["depth"] == 0:
                errors.EQX_ON_ERROR = _NAN_STATE["saved"]


def _is_spec(x) -> bool:
    return isinstance(x, jax.ShapeDtypeStruct)


def _export(fn, args, leaves, in_tree, static):
    """Trace and lower ``fn(args)`` once; returns ``(exported, skeleton)``: the skeleton is the
    output with every array replaced by its `jax.ShapeDtypeStruct` (picklable: equinox modules
    pickle, their tree definitions do not survive it)."""
    record = {}

    def flat(*xs):
        out = fn(eqx.combine(jax.tree_util.tree_unflatten(in_tree, xs), static))
        record["skeleton"] = jax.tree_util.tree_map(
            lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype) if eqx.is_array(x) else x, out)
        return [x for x in jax.tree_util.tree_leaves(out) if eqx.is_array(x)]

    specs = [jax.ShapeDtypeStruct(x.shape, x.dtype, weak_type=_leaf_spec(x)[2]) for x in leaves]
    with runtime_checks_as_nan():
        exported = jax.export.export(jax.jit(flat))(*specs)
    return exported, record["skeleton"]


def _fill(skeleton, values):
    """The skeleton with its `jax.ShapeDtypeStruct` leaves replaced by `values`, in order."""
    it = iter(values)
    return jax.tree_util.tree_map(lambda x: next(it) if _is_spec(x) else x, skeleton,
                                  is_leaf=_is_spec)


# Programs this process has loaded or exported, by file: a map's chunks or a sweep's batches
# call one program many times, and read and wrap it once. None marks a program that could not
# be exported here (a function traced earlier in this process with raising checks, say): it is
# not traced for export again.
_LOADED: dict[Path, tuple | None] = {}


def _program(name: str, fn, args):
    """``((run, skeleton), leaves, key)`` for ``fn(args)``: `run` a jitted call of the
    serialized program on the array `leaves` of `args`, `skeleton` its output structure, `key`
    the program's (`program_key`); or None where no program is used (no cache on, traced
    arguments, or `fn` cannot be exported)."""
    folder = program_dir()
    leaves, in_tree, static = _flat(args)
    if folder is None or is_traced(leaves):
        return None
    key = program_key(name, leaves, in_tree, static)
    path = folder / f"{name}-{key}.bin"
    if path in _LOADED and _LOADED[path] is None:
        return None
    got = _LOADED.get(path)
    if got is None:
        loaded = None
        if path.exists():
            try:
                blob, skeleton = pickle.loads(path.read_bytes())
                loaded = jax.export.deserialize(blob), skeleton
                with contextlib.suppress(OSError):
                    os.utime(path)  # recently used: evicted last (`_cache.evict_if_due`)
            except Exception:  # a truncated or foreign file: export afresh and overwrite it
                loaded = None
        if loaded is None:
            try:
                loaded = _export(fn, args, leaves, in_tree, static)
                blob = pickle.dumps((loaded[0].serialize(), loaded[1]))
            except Exception:
                # Not exportable (a host callback, say, or no serializer installed): the
                # caller runs it the ordinary way, which raises any genuine error itself.
                _LOADED[path] = None
                return None
            write_atomic(path, blob)
        got = _LOADED[path] = (jax.jit(loaded[0].call), loaded[1])
    return got, leaves, key


def call(name: str, fn, args):
    """``fn(args)``, through a serialized program where possible (module docstring).

    **Arguments:**

    - `name`: a name for the program, unique per function (part of its key).
    - `fn`: a pure function of one pytree argument returning a pytree; everything it does not
      read from `args` must be fixed for a given `name` and argument structure (pass static
      configuration inside `args`, e.g. as static fields of an equinox module or as Python
      scalars).
    - `args`: the argument pytree; its arrays are the program's inputs, everything else is
      static (part of the key).

    **Returns:** what ``fn(args)`` returns (arrays computed by the exported program, static
    fields as `fn` built them).
    """
    got = _program(name, fn, args)
    if got is None:
        return fn(args)
    (run, skeleton), leaves, _ = got
    return _fill(skeleton, run(*leaves))


def serialized(name: str, fn):
    """``f(*args) = fn(*args)`` through `call` under the program name `name`: the form for a
    jitted function of positional arguments (static ones given as Python values)."""
    return lambda *args: call(name, lambda a: fn(*a), args)


class Compiled:
    """A serialized program compiled for arguments like the ones it was made for (`compiled`):
    ``f(args)`` returns what ``fn(args)`` would. Arguments it does not fit (another structure,
    static configuration, shape or dtype, or arrays committed to other devices or shardings
    than it was compiled for) take another program: `call`'s, or with XLA options one compiled
    for them with the same options, kept for later calls like them."""

    def __init__(self, name, fn, program, compiler_options, background):
        (run, self._skeleton), leaves, self._key = program
        self._name, self._fn, self._options = name, fn, compiler_options
        self._others: dict[str, Compiled] = {}
        lowered = run.lower(*leaves)
        self._result: dict = {}

        def compile_():
            try:
                self._result["exe"] = lowered.compile(compiler_options=compiler_options)
            except BaseException as err:  # re-raised in the caller's thread (`wait`)
                self._result["error"] = err

        self._worker = None
        if background:
            # Not a daemon: a process that exits (after an error, say) while XLA compiles
            # waits for the compilation instead of tearing the backend down under it.
            self._worker = threading.Thread(target=compile_, name=f"compile {name}")
            self._worker.start()
        else:
            compile_()

    def wait(self) -> Compiled:
        """Wait for a compilation in the background to end (raising its error, if any)."""
        if self._worker is not None:
            self._worker.join()
        if "error" in self._result:
            raise self._result["error"]
        return self

    def _fits(self, xs) -> bool:
        """Whether every committed array of `xs` is placed as the program's input is."""
        shardings = self._result["exe"].input_shardings[0]
        return all(not (isinstance(x, jax.Array) and x.committed)
                   or x.sharding.is_equivalent_to(s, x.ndim) for x, s in zip(xs, shardings))

    def __call__(self, args):
        xs, key = _flat_key(self._name, args)
        if key == self._key and self.wait()._fits(xs):
            return _fill(self._skeleton, self._result["exe"](*xs))
        if self._options is None:
            return call(self._name, self._fn, args)
        placed = key + repr([getattr(x, "sharding", None) for x in xs])
        if placed not in self._others:
            self._others[placed] = compiled(self._name, self._fn, args,
                                            compiler_options=self._options)
        other = self._others[placed]
        return call(self._name, self._fn, args) if other is None else other(args)


def compiled(name: str, fn, args, *, compiler_options: dict | None = None,
             background: bool = False) -> Compiled | None:
    """Ahead-of-time `call`: the serialized program of ``fn(args)`` compiled for arguments
    like `args`, a `Compiled` ``f(args_like)`` that returns what ``fn(args_like)`` would (for
    arguments with the same structure, static configuration, shapes and dtypes: the array
    values of `args` are not used, placeholders of the right shapes and dtypes will do); or
    None where `call` would call `fn` itself (no cache on, traced arguments, not exportable).
    It lets a caller time compilation apart from the work, as
    ``jax.jit(fn).lower(args).compile()`` does. `compiler_options` go to that compilation (XLA
    options, e.g. `kresling_jax._xla.split_invariant_options`).

    With ``background=True`` this thread traces and lowers the program (or reads it back),
    and XLA compiles it in another thread while the caller goes on with other work: tracing
    and compiling the program whose results the first takes as its inputs, say
    (`kresling_jax.scenes.run_scene`: its outcome criterion's statics; a basin map: its
    designs' statics and initial twists). Tracing holds Python's global interpreter lock,
    XLA's compilation does not, so on two cores the compilations overlap with each other and
    with the other tracing. The first call (or ``f.wait()``) waits for the compilation. The
    compiling thread does not see thread-local jax settings of the caller's (such as
    ``jax.log_compiles()`` as a context manager)."""
    got = _program(name, fn, args)
    if got is None:
        return None
    return Compiled(name, fn, got, compiler_options, background)


def compile_ahead(name: str, fn, args_like):
    """``f(args) = call(name, fn, args)``, compiled in the background for arguments like
    `args_like` (``compiled(..., background=True)``); where nothing can be compiled ahead
    (no cache on, traced arguments, not exportable), `call` itself."""
    ahead = compiled(name, fn, args_like, background=True)
    return ahead if ahead is not None else (lambda args: call(name, fn, args))


def stored(name: str, fn, static, arrays: tuple):
    """``fn(*arrays)``, read back from the cache when the same inputs were computed before.

    For concrete NumPy `arrays` and a `fn` returning a pytree of NumPy arrays that depends on
    nothing but `arrays`, `static` (hashable configuration, part of the key) and the package
    source. The result is written to ``results/`` beside the serialized programs (pickled,
    written whole, as the programs are) and read back by any later call with the same `name`,
    `static`, array bytes, shapes and dtypes, package source, jax version, backend, float
    policy and ``XLA_FLAGS``. With no persistent compilation cache on, `fn` is called and
    nothing is written."""
    folder = program_dir()
    if folder is None:
        return fn(*arrays)
    h = hashlib.sha256(program_key(name, arrays, None, static).encode())
    h.update(os.environ.get("XLA_FLAGS", "").encode())
    for a in arrays:
        h.update(a.tobytes())  # C order whatever the layout
    path = folder.parent / _RESULTS / f"{name}-{h.hexdigest()[:32]}.pkl"
    if path.exists():
        try:
            result = pickle.loads(path.read_bytes())
            os.utime(path)  # recently used: evicted last
            return result
        except Exception:  # a truncated or foreign file: compute afresh and overwrite it
            pass
    result = fn(*arrays)
    write_atomic(path, pickle.dumps(result))
    _evict(path.parent, MAX_RESULT_BYTES, keep=path)
    return result


def _evict(folder: Path, max_bytes: int, keep: Path) -> None:
    """Delete the least recently used files of `folder` (`keep` aside: file times are coarser
    than a quick succession of writes) until it holds at most `max_bytes`."""
    entries = []
    for e in os.scandir(folder):
        with contextlib.suppress(OSError):  # removed meanwhile by another process
            st = e.stat()
            used = float("inf") if e.path == str(keep) else st.st_mtime
            entries.append((used, st.st_size, (e.path,)))
    evict_oldest(entries, max_bytes)
