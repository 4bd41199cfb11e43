"""The documentation site builds with ``mkdocs build --strict`` (no broken link, no missing page,
no docstring mkdocstrings cannot render), and its pages hold what they are for."""

import html
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("mkdocs", reason="mkdocs is not installed (it is in the `test` extra)")

ROOT = Path(__file__).resolve().parents[1]
API_MODULES = ("geometry", "energy", "dynamics", "loads", "rotations", "simulation", "scenes",
               "statics", "compression", "modes", "response", "basins", "design", "optimize",
               "problems", "plotting", "exchange")


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"),
         "-d", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    log = proc.stdout + proc.stderr
    problems = [line for line in log.splitlines() if line.startswith(("WARNING", "ERROR"))]
    assert proc.returncode == 0, "mkdocs build --strict failed:\n" + "\n".join(problems or [log])
    return out


def _article(site, page):
    html = (site / page / "index.html").read_text(encoding="utf-8")
    return html[html.find("<article"):html.find("</article>")]


def test_api_pages_render_every_module(site):
    for name in API_MODULES:
        body = _article(site, f"api/{name}")
        headings = re.findall(rf'id="kresling_jax\.{name}\.([A-Za-z]\w*)"', body)
        assert headings, f"api/{name}: no documented member rendered"
    plotting = _article(site, "api/plotting")
    assert 'id="kresling_jax.plotting.plot_time_series"' in plotting  # re-exported functions
    assert 'id="kresling_jax.geometry.module"' in _article(site, "api/geometry")


def test_home_page_is_the_readme(site):
    text = html.unescape(re.sub(r"<[^>]+>", "", _article(site, "")))
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    headings = re.findall(r"^#{1,3} (.+)$", readme, flags=re.M)
    assert headings
    for heading in headings:
        assert heading.replace("`", "").replace("*", "").strip() in text, heading


def test_notebook_pages_show_their_outputs(site):
    for path in sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb")):
        body = _article(site, f"notebooks/{path.stem}")
        assert "<img" in body, f"notebooks/{path.stem}: no figure rendered"
