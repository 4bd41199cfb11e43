"""The tutorial notebooks: sources and committed notebooks agree, and every source runs.

Each notebook is a pair ``notebooks/NN_name.py`` (jupytext percent source) and
``notebooks/NN_name.ipynb`` (the same cells with their full-mode outputs, written by
``python notebooks/run.py``). The committed ``.ipynb`` files are checked by parsing them only:
same cells as their source, deterministic ids, no volatile metadata, every code cell executed
without error, at least one figure. Every source is executed in QUICK mode
(``KRESLING_QUICK=1``: small grids, short runs) in a fresh kernel from ``notebooks/`` by the
same runner, one after the other in one kernel per test worker, whose namespace, float policy
and working directory are reset before each notebook (what the notebooks before it imported
and compiled stays, frozen out of the garbage collector's passes: 4 notebooks took 25 s
instead of 39 s in fresh kernels); the kernels share the suite's persistent JAX compilation
cache (the environment variable set by ``tests/conftest.py``). ``python notebooks/run.py``
runs each in a fresh kernel.
"""

import importlib.util
import time
from pathlib import Path

import nbformat
import pytest

pytest.importorskip("nbclient")
pytest.importorskip("jupytext")

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
SOURCES = sorted(NOTEBOOKS.glob("[0-9][0-9]_*.py"))
TIMEOUT_S = 240  # per cell; a whole QUICK notebook takes well under a minute
IMAGE_TYPES = ("image/png", "image/gif", "image/jpeg", "image/svg+xml")


def _runner():
    spec = importlib.util.spec_from_file_location("notebooks_run", NOTEBOOKS / "run.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


run = _runner()


def test_every_source_has_its_notebook():
    sources = {p.stem for p in SOURCES}
    notebooks = {p.stem for p in NOTEBOOKS.glob("[0-9][0-9]_*.ipynb")}
    assert sources and sources == notebooks, (
        f"unpaired: {sorted(sources ^ notebooks)}; run `python notebooks/run.py NN`")


@pytest.mark.parametrize("source", SOURCES, ids=[p.stem for p in SOURCES])
def test_committed_notebook_matches_source_with_outputs(source):
    path = source.with_suffix(".ipynb")
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    expected = run.read_source(source)
    assert [(c.cell_type, c.source) for c in nb.cells] == [
        (c.cell_type, c.source) for c in expected.cells
    ], f"{path.name} differs from {source.name}: run `python notebooks/run.py {source.stem[:2]}`"
    assert [c.id for c in nb.cells] == [f"cell-{k:02d}" for k in range(len(nb.cells))]
    assert set(nb.metadata) == {"kernelspec", "language_info"}, nb.metadata
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(c.metadata == {} for c in nb.cells), "volatile cell metadata: use notebooks/run.py"
    assert all(c.execution_count is not None for c in code), (
        f"{path.name}: commit the notebook executed (`python notebooks/run.py`)")
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1)), (
        f"{path.name}: cells executed out of order")
    errors = [o for c in code for o in c.outputs if o.output_type == "error"]
    assert not errors, f"{path.name}: committed with an error output"
    outputs = " ".join(o.get("text", "") for c in code for o in c.outputs)
    assert "QUICK = True" not in outputs, f"{path.name}: committed with QUICK-mode outputs"


@pytest.mark.parametrize("source", SOURCES, ids=[p.stem for p in SOURCES])
def test_committed_notebook_shows_a_figure(source):
    nb = nbformat.read(source.with_suffix(".ipynb"), as_version=4)
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if any(t in o.get("data", {}) for t in IMAGE_TYPES)]
    assert images, f"{source.with_suffix('.ipynb').name} holds no image output"


@pytest.fixture(scope="module")
def quick_kernel():
    km = run.start_kernel(quick=True)
    yield km
    km.shutdown_kernel(now=True)


@pytest.mark.parametrize("source", SOURCES, ids=[p.stem for p in SOURCES])
def test_notebook_runs_in_quick_mode(source, quick_kernel):
    t0 = time.perf_counter()
    # Raises on a failing cell.
    nb = run.execute(source, quick=True, timeout=TIMEOUT_S, km=quick_kernel)
    print(f"{source.name}: {time.perf_counter() - t0:.1f} s")
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if any(t in o.get("data", {}) for t in IMAGE_TYPES)]
    assert images, f"{source.name} showed no figure in QUICK mode"
