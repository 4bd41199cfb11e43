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
