"""Serialized programs: a later process skips tracing as well as compilation.

JAX's persistent compilation cache keeps compiled programs between processes, but every
process still traces its functions before it can look a program up, and for a diffrax solve
with events or the statics behind the outcome criterion tracing is most of a warm command's
time. `call` runs a function through `jax.export` instead: the first call traces and lowers it,
writes the serialized program next to the compilation cache, and any later call with arguments
of the same structure, shapes and dtypes (and the same static configuration, package source,
jax version, backend and float policy) reads it back; its compilation is then a hit in the
compilation cache.

It applies only where it is safe:

- only with a persistent compilation cache on (`kresling_jax.enable_cache`; the command line
  always): otherwise `call` is the plain function and writes nothing;
- only for concrete arguments: under `jax.jit`, `jax.vmap` or `jax.grad` the function is traced
  as usual, so every public function composes with them;
- only for programs without host callbacks, which `jax.export` cannot serialize: equinox's
  runtime checks (`eqx.error_if`, diffrax's argument checks) are host callbacks unless equinox
  runs with ``EQX_ON_ERROR=nan`` (its documented environment variable, read when equinox is
  imported; the command line sets it, and each program then reports a failed check as a
  non-finite result in its status codes). A function that cannot be exported is called the
  ordinary way, and is not traced for export again in this process.

`compiled` compiles a program ahead of its call, for arguments or `jax.ShapeDtypeStruct`
placeholders of the right shapes, optionally in another thread: a caller that needs two
programs, the second taking the first one's results, traces the second and leaves XLA compiling
it while it traces, compiles and runs the first (tracing holds Python's interpreter lock, XLA's
compilation does not).

`stored` keeps a function's *results* the same way, for the few computations whose inputs repeat
between commands and whose outputs are small next to their cost (a basin map's design statics
and initial twists do not depend on its tolerances, duration or kicks).

Every file is written whole (`kresling_jax._io.atomic_write_bytes`) with a digest of its
content, so concurrent processes are safe and a damaged file is recomputed, never trusted.
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import equinox as eqx
import jax
from jax import export as jax_export

from .._checks import is_traced
from .._io import atomic_write_bytes
from .cache import active_folder, evict_oldest

_PROGRAMS = "exported"
_RESULTS = "results"
_DIGEST = 32  # bytes of the sha256 digest that heads every file


@functools.cache
def _source_digest() -> str:
    """Hash of the package's Python sources (computed once per process)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def program_dir() -> Path | None:
    """Where serialized programs live: ``exported/`` in the active compilation cache folder,
    or None when no persistent compilation cache is on (nothing is exported)."""
    folder = active_folder()
    return None if folder is None else folder / _PROGRAMS


def _is_leaf_input(x) -> bool:
    """An input of a program: an array, or a placeholder standing for one."""
    return eqx.is_array(x) or isinstance(x, jax.ShapeDtypeStruct)


def _leaf_spec(x) -> tuple:
    return (tuple(x.shape), str(x.dtype), bool(getattr(x, "weak_type", False)))


def _flat(args) -> tuple[list, object, object]:
    """`args` as a program takes them: its input leaves, their tree, and the static rest."""
    dyn, static = eqx.partition(args, _is_leaf_input)
    leaves, in_tree = jax.tree_util.tree_flatten(dyn)
    return leaves, in_tree, static


def program_key(name: str, args) -> str:
    """Hex key of the program `name` for arguments `args`: it hashes `name`, the structure and
    static fields of `args`, every input's shape, dtype and weak type, the package source, the
    jax and jaxlib versions, the backend and ``jax_enable_x64``. Arguments with equal keys run
    on one program, whatever their array values."""
    leaves, in_tree, static = _flat(args)
    return _key(name, leaves, in_tree, static)


def _key(name, leaves, in_tree, static) -> str:
    import jaxlib

    parts = (
        name, str(in_tree), [_leaf_spec(x) for x in leaves], repr(static), _source_digest(),
        jax.__version__, jaxlib.__version__, jax.default_backend(),
        bool(jax.config.jax_enable_x64),
    )
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:32]


def _write(path: Path, payload: bytes) -> None:
    atomic_write_bytes(path, hashlib.sha256(payload).digest() + payload, durable=False)


def _read(path: Path) -> bytes | None:
    """The payload of a file written by `_write`, or None if it is missing or damaged."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    payload = data[_DIGEST:]
    if hashlib.sha256(payload).digest() != data[:_DIGEST]:
        return None
    os.utime(path)  # recently used: evicted last
    return payload


def _export(fn, leaves, in_tree, static):
    """Trace and lower ``fn(args)``; returns ``(exported, skeleton)``, the skeleton being the
    output with every array replaced by its `jax.ShapeDtypeStruct` (picklable)."""
    record = {}

    def flat(*xs):
        out = fn(eqx.combine(jax.tree_util.tree_unflatten(in_tree, xs), static))
        record["skeleton"] = jax.tree_util.tree_map(
            lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype) if eqx.is_array(x) else x, out)
        return [x for x in jax.tree_util.tree_leaves(out) if eqx.is_array(x)]

    specs = [jax.ShapeDtypeStruct(x.shape, x.dtype, weak_type=_leaf_spec(x)[2]) for x in leaves]
    return jax_export.export(jax.jit(flat))(*specs), record["skeleton"]


def _fill(skeleton, values):
    """The skeleton with its `jax.ShapeDtypeStruct` leaves replaced by `values`, in order."""
    it = iter(values)
    spec = lambda x: isinstance(x, jax.ShapeDtypeStruct)  # noqa: E731
    return jax.tree_util.tree_map(lambda x: next(it) if spec(x) else x, skeleton, is_leaf=spec)


class _Program(NamedTuple):
    """A serialized program read back or exported in this process: `run` calls it on the input
    leaves, `skeleton` is its output structure."""

    run: Callable
    skeleton: Any


# Programs this process has loaded or exported, by file (a map's chunks or a sweep's batches
# call one program many times, and read it once); None marks a function that cannot be
# exported (a host callback), which is not traced for export again.
_LOADED: dict[Path, _Program | None] = {}
_LOCK = threading.Lock()


def _program(name: str, fn, leaves, in_tree, static) -> _Program | None:
    """The serialized program of ``fn`` for these inputs, or None where none is used (no cache
    on, traced arguments, `fn` cannot be exported)."""
    folder = program_dir()
    if folder is None or is_traced(leaves):
        return None
    path = folder / f"{name}-{_key(name, leaves, in_tree, static)}.bin"
    with _LOCK:
        if path in _LOADED:
            return _LOADED[path]
    payload = _read(path)
    if payload is not None:
        blob, skeleton = pickle.loads(payload)
        exported = jax_export.deserialize(blob)
    else:
        try:
            exported, skeleton = _export(fn, leaves, in_tree, static)
        except NotImplementedError:  # host callbacks cannot be serialized: call it plainly
            with _LOCK:
                _LOADED[path] = None
            return None
        _write(path, pickle.dumps((exported.serialize(), skeleton)))
    program = _Program(run=jax.jit(exported.call), skeleton=skeleton)
    with _LOCK:
        _LOADED[path] = program
    return program


def call(name: str, fn, args):
    """``fn(args)``, through a serialized program where possible (module docstring).

    **Arguments:**

    - `name`: a name for the program, unique per function (part of its key).
    - `fn`: a pure function of one pytree argument returning a pytree; everything it does not
      read from `args` must be fixed for a given `name` and argument structure (pass static
      configuration inside `args`, as static fields of equinox modules or Python scalars).
    - `args`: the argument pytree; its arrays are the program's inputs, the rest is static.

    **Returns:** what ``fn(args)`` returns.
    """
    leaves, in_tree, static = _flat(args)
    program = _program(name, fn, leaves, in_tree, static)
    if program is None:
        return fn(args)
    return _fill(program.skeleton, program.run(*leaves))


def output_like(name: str, fn, args):
    """The structure, shapes and dtypes of ``fn(args)`` (`jax.ShapeDtypeStruct` leaves), from
    the serialized program `call` would run (read back or exported, not run: a later `call`
    reuses it), or by `jax.eval_shape` where none is used: placeholders for a program that
    takes ``fn(args)`` as an input and is compiled ahead of it (`compiled`)."""
    leaves, in_tree, static = _flat(args)
    program = _program(name, fn, leaves, in_tree, static)
    return jax.eval_shape(fn, args) if program is None else program.skeleton


class Compiled:
    """A program compiled ahead for arguments like the ones it was made for (`compiled`):
    ``f(args)`` returns ``fn(args)``. Arguments it does not fit (another structure, static
    configuration, shape or dtype, or arrays committed to other devices than it was compiled
    for) go through `call` instead, or with XLA options through a program compiled for them
    with the same options, kept for later calls like them."""

    def __init__(self, name, fn, program: _Program, leaves, key, compiler_options, background):
        self._name, self._fn, self._program, self._key = name, fn, program, key
        self._options = compiler_options
        self._others: dict[str, Compiled | None] = {}
        self._result: dict = {}
        lowered = program.run.lower(*leaves)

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
        xs, in_tree, static = _flat(args)
        if _key(self._name, xs, in_tree, static) == self._key and self.wait()._fits(xs):
            return _fill(self._program.skeleton, self._result["exe"](*xs))
        if self._options is None:
            return call(self._name, self._fn, args)
        placed = repr(([_leaf_spec(x) for x in xs], in_tree, static,
                       [getattr(x, "sharding", None) for x in xs]))
        if placed not in self._others:
            self._others[placed] = compiled(self._name, self._fn, args,
                                            compiler_options=self._options)
        other = self._others[placed]
        return call(self._name, self._fn, args) if other is None else other(args)


def compiled(name: str, fn, args, *, compiler_options: dict | None = None,
             background: bool = False) -> Compiled | None:
    """Ahead-of-time `call`: the serialized program of ``fn(args)`` compiled for arguments like
    `args` (their values are not used: `jax.ShapeDtypeStruct` placeholders will do), as a
    `Compiled` ``f(args_like)``; or None where `call` would call `fn` itself (no cache on, traced
    arguments, not exportable). `compiler_options` go to XLA's compilation (e.g.
    `kresling_jax._runtime.xla.split_invariant_options`).

    With ``background=True`` this thread traces and lowers the program (or reads it back) and
    XLA compiles it in another thread while the caller goes on; the first call (or
    ``f.wait()``) waits for it. The compiling thread does not see thread-local jax settings of
    the caller's (such as ``jax.log_compiles()`` used as a context manager)."""
    leaves, in_tree, static = _flat(args)
    program = _program(name, fn, leaves, in_tree, static)
    if program is None:
        return None
    return Compiled(name, fn, program, leaves, _key(name, leaves, in_tree, static),
                    compiler_options, background)


def compile_ahead(name: str, fn, args_like):
    """``f(args) = call(name, fn, args)``, compiled in the background for arguments like
    `args_like` (``compiled(..., background=True)``); where nothing can be compiled ahead,
    `call` itself."""
    ahead = compiled(name, fn, args_like, background=True)
    return ahead if ahead is not None else (lambda args: call(name, fn, args))


# Size cap of the stored results (bytes): least recently used files go first.
MAX_RESULT_BYTES = 256 * 1024**2


def stored(name: str, fn, static, arrays: tuple):
    """``fn(*arrays)``, read back from the cache when the same inputs were computed before.

    For concrete NumPy `arrays` and a `fn` returning a pytree of NumPy arrays that depends on
    nothing but `arrays`, `static` (hashable configuration, part of the key) and the package
    source. The result is written to ``results/`` beside the serialized programs and read back
    by any later call with the same `name`, `static`, array bytes, shapes and dtypes, package
    source, jax version, backend, float policy and ``XLA_FLAGS`` (which may change the compiled
    arithmetic). With no persistent compilation cache on, `fn` is called and nothing is
    written."""
    folder = program_dir()
    if folder is None:
        return fn(*arrays)
    h = hashlib.sha256(_key(name, list(arrays), None, static).encode())
    h.update(os.environ.get("XLA_FLAGS", "").encode())
    for a in arrays:
        h.update(a.tobytes())  # C order whatever the layout
    path = folder.parent / _RESULTS / f"{name}-{h.hexdigest()[:32]}.pkl"
    payload = _read(path)
    if payload is not None:
        return pickle.loads(payload)
    result = fn(*arrays)
    _write(path, pickle.dumps(result))
    _evict(path.parent, MAX_RESULT_BYTES, keep=path)
    return result


def _evict(folder: Path, max_bytes: int, keep: Path) -> None:
    """Delete the least recently used files of `folder` (`keep` aside: file times are coarser
    than a quick succession of writes) until it holds at most `max_bytes`."""
    entries = []
    for e in os.scandir(folder):
        try:
            st = e.stat()
        except FileNotFoundError:  # removed meanwhile by another process
            continue
        used = float("inf") if e.path == str(keep) else st.st_mtime
        entries.append((used, st.st_size, e.path))
    evict_oldest(entries, max_bytes)
