"""MkDocs hook: the home page from README.md, and the tutorial notebooks as pages.

- ``index.md`` is the repository's README.md with its repository-relative links rewritten for
  the site (``docs/X`` -> ``X``; ``notebooks/`` -> the notebooks' overview page; a link to a
  file that is not on the site becomes plain text naming the file), so that the site's home page
  and the README cannot drift apart.
- The notebooks live next to their sources in ``notebooks/`` (outside the docs folder): this
  hook adds ``notebooks/README.md`` and every ``notebooks/NN_name.ipynb`` to the site's files
  before mkdocs-jupyter converts the notebooks (it renders their committed outputs; nothing is
  executed at build time).
- The benchmark figures ``benchmarks/results/NAME.png`` are served at the same path for the
  benchmarks page (which includes the result tables themselves as snippets).
"""

from __future__ import annotations

import re
from pathlib import Path

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File, Files

_ROOT = Path(__file__).resolve().parents[2]
_NOTEBOOKS = _ROOT / "notebooks"
_IMAGE = re.compile(r"(!\[[^\]]*\]\(|src=\")([^)\"\s]+)")
_LINK = re.compile(r"(?<!!)\[([^\]]*)\]\(([^)\s]+)\)")


def _served(path: str) -> bool:
    """Whether a repository path outside ``docs/`` is on the site (see `on_files`)."""
    p = Path(path)
    return (path == "notebooks/README.md"
            or (p.parent.as_posix() == "notebooks" and p.suffix == ".ipynb")
            or (p.parent.as_posix() == "benchmarks/results" and p.suffix == ".png"))


def _site_target(target: str) -> str | None:
    """The site-relative form of a README link target; None if it is not on the site."""
    if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith(("#", "/")):
        return target
    path, sep, anchor = target.partition("#")
    if path.startswith("docs/"):
        return path[len("docs/"):] + sep + anchor
    if path.rstrip("/") == "notebooks":
        return "notebooks/README.md" + sep + anchor
    return target if _served(path) else None


def readme_as_home(text: str) -> str:
    """README.md's Markdown with its links rewritten relative to the docs folder.

    Links to repository files that are not on the site become their text followed by the path.
    """
    text = _IMAGE.sub(lambda m: m.group(1) + (_site_target(m.group(2)) or m.group(2)), text)

    def link(m: re.Match) -> str:
        label, target = m.group(1), m.group(2)
        site = _site_target(target)
        if site is not None:
            return f"[{label}]({site})"
        return label if target in label else f"{label} (`{target}`)"

    return _LINK.sub(link, text)


@event_priority(100)  # before mkdocs-jupyter's on_files
def on_files(files: Files, config) -> Files:
    if files.get_file_from_path("index.md") is None:
        home = readme_as_home((_ROOT / "README.md").read_text(encoding="utf-8"))
        files.append(File.generated(config, "index.md", content=home))
    paths = [_NOTEBOOKS / "README.md", *sorted(_NOTEBOOKS.glob("[0-9][0-9]_*.ipynb")),
             *sorted((_ROOT / "benchmarks" / "results").glob("*.png"))]
    for path in paths:
        # A file of the checkout at the same relative path on the site (mkdocs-jupyter needs a
        # real source file, not a generated one).
        uri = path.relative_to(_ROOT).as_posix()
        if files.get_file_from_path(uri) is None:
            files.append(File(uri, src_dir=str(_ROOT), dest_dir=config.site_dir,
                              use_directory_urls=config.use_directory_urls))
    return files
