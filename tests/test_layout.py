"""The package's layout: imports flow one way, modules do one job, dependencies are used through
their public APIs only (read from the sources, nothing imported)."""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "kresling_jax"

# Layers, lowest first: a module imports from its own layer or below, never from above. The
# runtime wing sits above the numerics, which never import it; the entry points apply it.
LAYERS = (
    ("_types", "_checks", "_format", "_io", "_version", "_presets"),
    ("geometry", "rotations"),
    ("energy", "loads", "_poses"),
    ("dynamics",),
    ("simulation", "statics", "compression"),
    ("modes", "response", "continuation"),
    ("_runtime",),
    ("scenes", "design", "basins", "optimize", "problems", "reliability", "exchange", "units",
     "calibration", "pattern"),
    ("plotting", "cli", "__main__"),
)
# The basin map's integrator and physics are numerics too: they never meet the runtime wing.
BASIN_NUMERICS = ("basins._lanes", "basins._axial", "basins._full", "basins._solve")


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str) -> set[str]:
    """The package modules that module `name` imports (relative and absolute imports)."""
    path = MODULES[name]
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    package = [p for p in package if p]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        targets = []
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
            elif (node.module or "").startswith("kresling_jax"):
                base = []
            else:
                continue
            mod = (node.module or "").removeprefix("kresling_jax").lstrip(".")
            stem = ".".join([*base, *([mod] if mod else [])])
            targets = [stem] + [f"{stem}.{a.name}" if stem else a.name for a in node.names]
        elif isinstance(node, ast.Import):
            targets = [a.name.removeprefix("kresling_jax").lstrip(".") for a in node.names
                       if a.name.startswith("kresling_jax")]
        found.update(t for t in targets if t in MODULES and t != name)
    # A module importing its own package's __init__ (or an ancestor's) is not an arrow.
    return {t for t in found if not (t == "" or name.startswith(t + "."))}


def _layer(name: str) -> int:
    top = name.split(".")[0]
    for k, layer in enumerate(LAYERS):
        if top in layer:
            return k
    raise AssertionError(f"kresling_jax.{name} is in no layer of tests/test_layout.py: add it")


def test_every_module_is_in_a_layer():
    for name in MODULES:
        if name:
            _layer(name)


def test_imports_never_run_back_up():
    arrows = []
    for name in MODULES:
        if not name:
            continue
        for target in _imports(name):
            if _layer(target) > _layer(name):
                arrows.append(f"{name} -> {target}")
            if name.startswith(BASIN_NUMERICS) and target.startswith("_runtime"):
                arrows.append(f"{name} -> {target} (basin numerics use the runtime wing)")
    assert not arrows, arrows


def test_the_import_graph_has_no_circle():
    graph = {name: _imports(name) for name in MODULES if name}
    done, path = set(), []

    def visit(node):
        if node in path:
            raise AssertionError("import circle: " + " -> ".join(path[path.index(node):]
                                                                   + [node]))
        if node in done:
            return
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            visit(nxt)
        path.pop()
        done.add(node)

    for node in sorted(graph):
        visit(node)


@pytest.mark.parametrize("name", sorted(n for n in MODULES if n))
def test_no_module_is_over_600_lines(name):
    assert len(MODULES[name].read_text().splitlines()) <= 600


def test_dependencies_are_used_through_their_public_apis():
    private = re.compile(r"^\s*(from|import)\s+(jax\._src|jaxlib\._|equinox\._|diffrax\._|"
                         r"optimistix\._|lineax\._)", re.M)
    offenders = [str(p.relative_to(ROOT)) for p in PACKAGE.rglob("*.py")
                 if private.search(p.read_text())]
    assert not offenders


def test_one_is_traced():
    # Whether a value is traced is asked in one place (`kresling_jax._checks.is_traced`).
    offenders = [str(p.relative_to(ROOT)) for p in PACKAGE.rglob("*.py")
                 if "Tracer" in p.read_text() and p.name != "_checks.py"]
    assert not offenders


def test_no_broad_except_around_a_computation():
    # A repr must not raise, and a chunk's error is re-raised on every process: those two
    # are the only places a broad except may stand, each saying so.
    broad = re.compile(r"except (Exception|BaseException)\b[^\n]*")
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        for m in broad.finditer(path.read_text()):
            text = m.group(0)
            if "repr must not raise" not in text and "re-raised" not in text:
                offenders.append(f"{path.relative_to(ROOT)}: {text.strip()}")
    assert not offenders, offenders
