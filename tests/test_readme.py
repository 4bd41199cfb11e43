"""The README's Python tour runs as written (a README that drifts from the code fails here), and
its test command is the one CI runs."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_blocks_run():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "the README has a Python tour"
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, str(README), "exec"), namespace)


def test_ci_and_the_latency_benchmark_run_the_readmes_test_command():
    """CI (`.ci/run`) runs exactly the README's test command, then the same command on the
    smoke subset (``-m smoke``, last, in the environment of the dependency floors); the latency
    benchmark's suite row times the command it reads from the README."""
    import shlex
    import sys

    root = README.parent
    sys.path.insert(0, str(root / "benchmarks"))
    try:
        import latency
    finally:
        sys.path.remove(str(root / "benchmarks"))
    argv = latency.readme_test_command()
    assert argv[:2] == ["-m", "pytest"]
    lines = (root / ".ci" / "run").read_text(encoding="utf-8").strip().splitlines()
    runs = [shlex.split(line) for line in lines if line.startswith("python -m pytest")]
    assert runs == [["python", *argv], ["python", *argv, "-m", "smoke"]]
    assert lines[-1] == shlex.join(runs[-1])
    floor = lines.index("python -m pip install --quiet -c constraints-floor.txt -e '.[test]'")
    assert lines.index(shlex.join(runs[0])) < floor < len(lines) - 1


def _section(title: str) -> str:
    text = README.read_text(encoding="utf-8")
    start = text.index(f"## {title}\n")
    end = text.find("\n## ", start + 1)
    return text[start:end if end >= 0 else None]


def test_readme_is_a_landing_page():
    """Short, in short paragraphs: the reference lives in docs/ (cli.md, speed.md, model.md)."""
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) < 300
    prose, fenced = [], False
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
            prose.append("")
        elif not fenced:  # a table, heading or image is no paragraph; a list item is one
            if line.startswith("- "):
                prose += ["", line]
            else:
                prose.append("" if line.startswith(("|", "#", "!", "<")) else line)
    paragraphs = "\n".join(prose).split("\n\n")
    longest = max(len([ln for ln in p.splitlines() if ln.strip()]) for p in paragraphs)
    assert longest <= 10
    root = README.parent
    for link in re.findall(r"\]\(([^)#\s]+)\)", text):
        if not re.match(r"^[a-z]+:", link):
            assert (root / link).exists(), f"README links to a missing {link}"


def test_readme_links_every_notebook_and_names_every_module():
    root = README.parent
    text = README.read_text(encoding="utf-8")
    for nb in sorted((root / "notebooks").glob("[0-9][0-9]_*.ipynb")):
        assert f"](notebooks/{nb.name})" in text, f"the README does not link {nb.name}"
    layout = _section("Layout")
    package = root / "kresling_jax"
    public = {p.stem for p in package.glob("[a-z]*.py")} | {
        p.name for p in package.iterdir() if p.is_dir() and (p / "__init__.py").exists()
        and not p.name.startswith("_")}
    missing = sorted(name for name in public if f"`{name}`" not in layout)
    assert not missing, f"the README's layout does not name {missing}"


def test_readme_names_every_problem_of_kresling_optimize():
    from kresling_jax.cli.optimize import KEYS as PROBLEMS

    text = README.read_text(encoding="utf-8")
    for name in PROBLEMS:
        assert f"`{name}`" in text, f"the README does not name the problem {name}"
