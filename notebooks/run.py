"""Execute the tutorial notebooks and write their outputs into the ``.ipynb`` files.

Each notebook's source is its jupytext percent script ``notebooks/NN_name.py``; this script
reads it, executes it top to bottom in a fresh ``python3`` kernel started in ``notebooks/``, and
writes ``notebooks/NN_name.ipynb`` with the outputs (figures included), deterministic cell ids
(``cell-00``, ``cell-01``, ...) and no volatile metadata (no execution timings, no interpreter
or kernel versions), so that re-executing a notebook changes only what its outputs change.

Usage (from the repository root)::

    python notebooks/run.py                  # every notebook, full mode, .ipynb written
    python notebooks/run.py 03 04            # only the notebooks whose name starts with 03 or 04
    python notebooks/run.py --quick --check  # QUICK mode (KRESLING_QUICK=1), nothing written

The kernel inherits this process's environment, plus ``MPLBACKEND=Agg`` and a persistent JAX
compilation cache (``.jax_cache/`` in the checkout unless ``JAX_COMPILATION_CACHE_DIR`` is set).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import jupytext
import nbformat
from nbclient import NotebookClient

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

#: Notebook-level metadata kept in the ``.ipynb`` (everything else is dropped).
KERNELSPEC = {"display_name": "Python 3", "language": "python", "name": "python3"}


def sources(prefixes: list[str] | None = None) -> list[Path]:
    """The notebook sources ``notebooks/NN_*.py``, sorted; only those starting with a prefix."""
    paths = sorted(HERE.glob("[0-9][0-9]_*.py"))
    if prefixes:
        paths = [p for p in paths if any(p.stem.startswith(x) for x in prefixes)]
    return paths


def read_source(path: Path) -> nbformat.NotebookNode:
    """Read a percent-format source as a notebook with deterministic cell ids and no outputs."""
    nb = jupytext.read(path, fmt="py:percent")
    for k, cell in enumerate(nb.cells):
        cell.id = f"cell-{k:02d}"
        cell.metadata = {}
    nb.metadata = {"kernelspec": dict(KERNELSPEC), "language_info": {"name": "python"}}
    return nb


def strip_volatile(nb: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """Drop what changes from one execution to the next without the outputs changing."""
    nb.metadata = {"kernelspec": dict(KERNELSPEC), "language_info": {"name": "python"}}
    for cell in nb.cells:
        cell.metadata = {}
        for out in cell.get("outputs", []):
            if "metadata" in out:
                out.metadata = {k: v for k, v in out.metadata.items() if k != "execution"}
    return nb


def _environment(quick: bool) -> dict[str, str]:
    """What a kernel's environment adds to this process's: QUICK mode or not, the Agg backend
    and a persistent JAX compilation cache."""
    return {"KRESLING_QUICK": "1" if quick else "0", "MPLBACKEND": "Agg",
            "JAX_COMPILATION_CACHE_DIR": os.environ.get("JAX_COMPILATION_CACHE_DIR",
                                                        str(ROOT / ".jax_cache"))}


# The first cell of a notebook run in a shared kernel (`execute` with `km`): the previous
# notebook's names are gone, jax's float policy is back to its default (every notebook sets
# its own), and the working directory is notebooks/ again. The previous notebook's garbage is
# collected and what lives on (imports, compiled programs) frozen (`gc.freeze`), so that the
# collector's full passes during this notebook skip it (the kernel that ran most notebooks
# spent twice as long in full passes without the freeze). The kernel's compilation cache is
# the test workers' folder.
_RESET = ("%reset -f\nimport os\nos.chdir({here!r})\nimport jax\n"
          "jax.config.update('jax_enable_x64', False)\nimport gc\ngc.collect()\ngc.freeze()\n"
          "import kresling_jax\nkresling_jax.enable_cache()\ndel os, jax, gc, kresling_jax")


def start_kernel(*, quick: bool):
    """A started ``python3`` kernel in ``notebooks/`` for `execute`'s `km`, to run several
    notebooks one after the other (the caller shuts it down: ``km.shutdown_kernel()``)."""
    km = _kernel_manager()
    km.start_kernel(cwd=str(HERE), env={**os.environ, **_environment(quick)})
    return km


def _kernel_manager():
    """A kernel manager whose kernel talks over local sockets in a private temporary folder
    (IPC transport), not unencrypted TCP."""
    import atexit
    import shutil
    import tempfile

    from jupyter_client.manager import KernelManager

    folder = tempfile.mkdtemp(prefix="kresling-kernel-")
    atexit.register(shutil.rmtree, folder, True)
    return KernelManager(kernel_name="python3", transport="ipc", ip=os.path.join(folder, "k"))


def execute(path: Path, *, quick: bool, timeout: int | None,
            km=None) -> nbformat.NotebookNode:
    """Execute the source ``path`` in a fresh kernel, or in the running kernel `km`
    (`start_kernel`, with the same `quick`) after clearing its namespace; return the notebook
    with its outputs.

    A shared kernel keeps what the notebooks before imported and compiled (imports, JIT
    caches): the tests run every notebook's QUICK mode that way, in one kernel per test
    worker. The committed outputs come from fresh kernels (`main`)."""
    nb = read_source(path)
    resources = {"metadata": {"path": str(HERE)}}
    if km is not None:
        nb.cells.insert(0, nbformat.v4.new_code_cell(_RESET.format(here=str(HERE))))
        client = NotebookClient(nb, timeout=timeout, km=km, resources=resources)
        try:
            client.execute()
        finally:  # the kernel runs on; this client's channels close
            if client.kc is not None:
                client.kc.stop_channels()
        nb.cells.pop(0)
        return strip_volatile(nb)
    env = os.environ
    saved = {k: env.get(k) for k in _environment(quick)}
    env.update(_environment(quick))
    try:
        km = _kernel_manager()
        client = NotebookClient(nb, timeout=timeout, km=km, resources=resources)
        try:
            client.execute()
        finally:
            if km.has_kernel:
                km.shutdown_kernel(now=True)
    finally:
        for k, v in saved.items():
            if v is None:
                env.pop(k, None)
            else:
                env[k] = v
    return strip_volatile(nb)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("prefixes", nargs="*", help="run only notebooks whose name starts so")
    parser.add_argument("--quick", action="store_true",
                        help="QUICK mode (KRESLING_QUICK=1: small grids, short runs); also "
                             "when KRESLING_QUICK=1 is set in the environment")
    parser.add_argument("--check", action="store_true",
                        help="execute only; do not write the .ipynb files")
    parser.add_argument("--timeout", type=int, default=3600,
                        help="seconds allowed per cell (default 3600)")
    args = parser.parse_args(argv)
    quick = args.quick or os.environ.get("KRESLING_QUICK", "0") == "1"
    paths = sources(args.prefixes)
    if not paths:
        parser.error(f"no notebook source matches {args.prefixes}")
    if quick and not args.check:
        print("note: QUICK mode outputs are being written; the committed notebooks carry "
              "full-mode outputs", file=sys.stderr)
    failed = []
    for path in paths:
        t0 = time.perf_counter()
        try:
            nb = execute(path, quick=quick, timeout=args.timeout)
        except Exception as err:  # a failing cell or a timeout: report, go on with the others
            failed.append(path.stem)
            print(f"{path.stem}: FAILED after {time.perf_counter() - t0:.0f} s "
                  f"({type(err).__name__}); its .ipynb is left as it was\n{err}",
                  file=sys.stderr, flush=True)
            continue
        wall = time.perf_counter() - t0
        if not args.check:
            nbformat.validate(nb)
            nbformat.write(nb, path.with_suffix(".ipynb"))
        print(f"{path.stem}: {'quick' if quick else 'full'} mode, {wall:.0f} s"
              f"{'' if args.check else ', wrote ' + path.with_suffix('.ipynb').name}",
              flush=True)
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
