"""docs/model.md is the complete reference: its sections, every preset and every symbol the presets
and the command line show, every section and test it is cited by or cites; and the repository
refers to nothing outside itself. Text checks only (no JAX compilation)."""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import unicodedata
from pathlib import Path

import pytest

from kresling_jax import scenes

ROOT = Path(__file__).resolve().parents[1]
DOC_PATH = ROOT / "docs" / "model.md"

SECTIONS = [
    "Units and symbols",
    "Geometry of one module",
    "Energy and forces",
    "Chains of modules",
    "Rigid-panel dynamics",
    "The axial model",
    "Defaults",
    "Quasi-static analysis",
    "Outcome and basin criterion",
    "Modal analysis",
    "Conventions",
    "Corrections to the paper's printed equations",
    "The paper's scenes",
    "Pitfalls",
]
ENERGY_SUBSECTIONS = ["Strain energy", "Panel contact", "Damping"]

# Symbols of the command line's help texts that docs/model.md must explain: the symbol as the
# document writes it, and the spellings that count as a mention in a help text.
CLI_VOCABULARY = {
    "a0": ["a0"],
    "b0": ["b0"],
    "ζ": ["ζ", "zeta"],
    "k_c": ["k_c", "contact_stiffness", "contact-stiffness"],
    "t0": ["t0", "thickness"],
    "r_k": ["r_k", "rk"],
    "r_c": ["r_c", "rc"],
    "p3": ["p3"],
    "χ": ["χ", "chirality"],
    "φ": ["φ", "phi"],
    "γ": ["γ", "gamma"],
    "δ0": ["δ0", "delta0"],
    "R0": ["R0"],
    "η": ["η", "eta"],
    "E_s": ["E_s"],
    "region I": ["region I"],
    "region II": ["region II"],
    "region III": ["region III"],
    "region IV": ["region IV"],
    "regions I–IV": [r"regions I\s*[-–]\s*IV"],
}

# A symbol in running text: a Latin or Greek letter (dotted ones such as ṗ included) with a digit
# or an underscore subscript (δ0, a0, ṗ3, ω2, k_c), or a lone Greek letter (ζ, χ).
_LETTER = "A-Za-z\u1e00-\u1effα-ωΑ-Ω"
_SYMBOL = re.compile(rf"(?<!\w)(?:[{_LETTER}](?:_[A-Za-z]+|\d+)|[α-ωΑ-Ω])(?!\w)")
_ROOT_SYMBOL = re.compile(r"√[A-Za-z]\w*")


def _nfc(text: str) -> str:
    return unicodedata.normalize("NFC", text)


@pytest.fixture(scope="module")
def doc() -> str:
    assert DOC_PATH.is_file(), "docs/model.md is missing"
    return _nfc(DOC_PATH.read_text(encoding="utf-8"))


def _headings(text: str, level: int) -> list[str]:
    marks = "#" * level
    return [m.group(1).strip() for m in re.finditer(rf"^{marks} (?!#)(.+)$", text, re.M)]


def _mentions(pattern: str, text: str) -> bool:
    """`pattern` (a regex) occurs in `text` as a whole symbol (not inside a longer word)."""
    return re.search(rf"(?<!\w){pattern}(?!\w)", text) is not None


def test_sections_are_the_documented_ones_in_order(doc):
    assert _headings(doc, 2) == SECTIONS
    energy = doc.split("## Energy and forces", 1)[1].split("\n## ", 1)[0]
    assert _headings(energy, 3) == ENERGY_SUBSECTIONS


def test_every_preset_is_documented(doc):
    assert scenes.PRESETS, "no presets to check"
    missing = [name for name in scenes.PRESETS if f"`{name}`" not in doc]
    assert not missing, f"presets not described in docs/model.md: {missing}"


def test_preset_description_symbols_are_documented(doc):
    found = {}
    for name, spec in scenes.PRESETS.items():
        text = _nfc(spec["description"])
        for sym in _SYMBOL.findall(text) + _ROOT_SYMBOL.findall(text):
            found.setdefault(sym, name)
    assert found, "the preset descriptions name no symbol: the extraction is broken"
    missing = {sym: name for sym, name in found.items() if sym not in doc}
    assert not missing, f"symbols of preset descriptions missing from docs/model.md: {missing}"


def _help_texts(parser: argparse.ArgumentParser, path: str = "kresling") -> dict[str, str]:
    """Every description, epilog and help string of `parser` and its sub-parsers."""
    texts = {}
    for key, value in ((f"{path} description", parser.description),
                       (f"{path} epilog", parser.epilog)):
        if value:
            texts[key] = value
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                if choice.help:
                    texts[f"{path} {choice.dest} (summary)"] = choice.help
            for name, sub in action.choices.items():
                texts.update(_help_texts(sub, f"{path} {name}"))
        elif action.help and action.help is not argparse.SUPPRESS:
            texts[f"{path} {'/'.join(action.option_strings) or action.dest}"] = action.help
    return texts


def test_cli_help_symbols_are_documented(doc):
    from kresling_jax.cli import _COMMANDS, build_parser

    texts = {k: _nfc(v) for k, v in _help_texts(build_parser()).items()}
    for command in _COMMANDS:
        assert any(k.startswith(f"kresling {command} ") for k in texts), command
    used, missing = set(), {}
    for symbol, spellings in CLI_VOCABULARY.items():
        where = [k for k, t in texts.items() if any(_mentions(s, t) for s in spellings)]
        if where:
            used.add(symbol)
            pattern = spellings[0] if symbol == "regions I–IV" else re.escape(symbol)
            if not _mentions(pattern, doc):
                missing[symbol] = where[0]
    assert used, "no help text names a symbol of the vocabulary: the walk is broken"
    assert not missing, f"symbols of the CLI help missing from docs/model.md: {missing}"


def _repository_files() -> list[Path]:
    """Files git tracks plus untracked files it does not ignore."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            cwd=ROOT, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    paths = [ROOT / p for p in out.decode("utf-8", "replace").split("\0") if p]
    return sorted({p for p in paths if p.is_file()})


def _text_of(path: Path) -> str:
    text = path.read_text(encoding="utf-8", errors="replace")
    if path.suffix == ".ipynb":
        try:
            nb = json.loads(text)
            text = "\n".join("".join(c.get("source", "")) for c in nb.get("cells", []))
        except (ValueError, AttributeError):
            pass
    return _nfc(text)


_CITATION = re.compile(r'docs/model\.md,\s*((?:"[^"\n]+(?:\n[^"\n]*)?"\s*,?\s*)+)')


def test_cited_sections_exist(doc):
    headings = set(_headings(doc, 2)) | set(_headings(doc, 3))
    sources = [p for p in _repository_files()
               if p.suffix in (".py", ".md", ".ipynb", ".toml", ".txt", ".rst")
               and p.resolve() != DOC_PATH.resolve()]
    package = list((ROOT / "kresling_jax").rglob("*.py"))
    cited, missing = 0, {}
    for path in sorted(set(sources) | set(package)):
        for group in _CITATION.findall(_text_of(path)):
            for name in re.findall(r'"([^"]+)"', group):
                name = " ".join(name.split())
                cited += 1
                if name not in headings:
                    missing.setdefault(name, str(path.relative_to(ROOT)))
    assert cited, "no citation of docs/model.md found: the search is broken"
    assert not missing, f"cited sections that docs/model.md lacks: {missing}"


def test_cited_tests_exist(doc):
    cited = set(re.findall(r"tests/(test_\w+\.py)::(test_\w+)", doc))
    assert cited, "docs/model.md names no test"
    missing = []
    for filename, name in sorted(cited):
        path = ROOT / "tests" / filename
        if not path.is_file() or not re.search(rf"^def {name}\(", path.read_text("utf-8"), re.M):
            missing.append(f"tests/{filename}::{name}")
    assert not missing, f"docs/model.md cites tests that do not exist: {missing}"


def test_repository_refers_only_to_itself():
    # Spelled in pieces so that this file does not contain them.
    forbidden = ["MODEL" + ".md", ".." + "/shared"]
    hits = []
    for path in _repository_files():
        data = path.read_bytes()
        for word in forbidden:
            if word.encode() in data:
                hits.append(f"{path.relative_to(ROOT)}: {word}")
    assert not hits, f"the repository refers to files outside itself: {hits}"
