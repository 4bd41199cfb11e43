"""Every tutorial notebook runs top to bottom in QUICK mode (``KRESLING_QUICK=1``).

The notebooks are executed in a fresh kernel each (``nbclient``), from the ``notebooks/``
folder, under a per-notebook timeout. They are also checked to be committed with their outputs
stripped and to match their generator ``notebooks/_build.py``.
"""

import os
import sys
import time
from pathlib import Path

import nbformat
import pytest

nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
PATHS = sorted(NOTEBOOKS.glob("[0-9][0-9]_*.ipynb"))
TIMEOUT_S = 240  # per cell; the whole QUICK notebook takes well under a minute


def _build_module():
    sys.path.insert(0, str(NOTEBOOKS))
    try:
        import _build
    finally:
        sys.path.remove(str(NOTEBOOKS))
    return _build


def test_every_topic_has_a_notebook():
    names = {p.stem for p in PATHS}
    assert names == set(_build_module().NOTEBOOKS), names


@pytest.mark.parametrize("path", PATHS, ids=[p.stem for p in PATHS])
def test_notebook_is_stripped_and_generated(path):
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, (
                f"{path.name}: commit notebooks with outputs stripped")
    cells = _build_module().NOTEBOOKS[path.stem]
    assert [c.source for c in nb.cells] == [c.source for c in cells], (
        f"{path.name} differs from notebooks/_build.py: run `python notebooks/_build.py`")


@pytest.mark.parametrize("path", PATHS, ids=[p.stem for p in PATHS])
def test_notebook_runs_in_quick_mode(path, monkeypatch):
    # The kernel inherits this process's environment.
    monkeypatch.setenv("KRESLING_QUICK", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=TIMEOUT_S, kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOKS)}},
    )
    t0 = time.perf_counter()
    client.execute()
    print(f"{path.name}: {time.perf_counter() - t0:.1f} s")
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if o.output_type == "error"]
    assert not errors
