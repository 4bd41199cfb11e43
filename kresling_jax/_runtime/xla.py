"""XLA's CPU code generation: the emitters that compile the package's programs fastest.

XLA's CPU backend emits its fusions through the MLIR "fusion emitters" by default. For this
package's programs (while loops of small element-wise fusions: root finds, ODE solves) the
older emitters compile markedly faster and run as fast, with the same results to round-off
(``benchmarks/latency.py`` measures both). `prefer_fast_compile` selects them with
``--xla_cpu_use_fusion_emitters=false`` in ``XLA_FLAGS``; the command line does so for every
command that computes. Other backends (GPU) ignore the flag. A basin map's lane pools compile
with XLA's default emitters all the same (`split_invariant_options`): with them a cell's result
does not depend on how its chunk is split between devices and processes.

XLA reads ``XLA_FLAGS`` once, when the first backend of the process starts, and an XLA that
does not know a flag aborts the process: so the flag is added only for the jaxlib versions
known to have it, and never over a choice the user made (``XLA_FLAGS`` that already name it,
e.g. ``--xla_cpu_use_fusion_emitters=true`` to keep XLA's default).
"""

from __future__ import annotations

import os
import re

FLAG = "--xla_cpu_use_fusion_emitters"
# jaxlib releases whose XLA has the flag (checked in the binaries of 0.7.2, 0.8.2, 0.9.2 and
# 0.10.2); outside this range XLA's default is kept.
TESTED_JAXLIB = ((0, 7), (0, 11))


def _version_tuple(version: str) -> tuple[int, int]:
    """``(major, minor)`` of a version string such as ``"0.10.2"`` or ``"0.11.0.dev2026"``."""
    major, minor = re.match(r"(\d+)\.(\d+)", version).groups()
    return int(major), int(minor)


def flags_with_fast_compile(xla_flags: str, jaxlib_version: str) -> str | None:
    """The ``XLA_FLAGS`` value with the faster-compiling CPU emitters selected, or None where
    it must stay as it is (the flags already name the emitter choice, or this jaxlib is not
    known to have the flag). Pure: reads nothing from the environment."""
    if FLAG in xla_flags:
        return None
    low, high = TESTED_JAXLIB
    if not low <= _version_tuple(jaxlib_version) < high:
        return None
    return f"{xla_flags} {FLAG}=false".strip()


def split_invariant_options() -> dict:
    """Compile options for the programs whose results must not depend on how a batch is split
    between devices and processes (the lane pools of a basin map): XLA's default emitters
    where this process selected the older ones, else none. (With the older emitters the last
    bits of a batch's results depend on the batch's size.)"""
    if f"{FLAG}=false" in os.environ.get("XLA_FLAGS", ""):
        return {FLAG.lstrip("-"): True}
    return {}


def prefer_fast_compile() -> bool:
    """Select XLA's faster-compiling CPU emitters for this process (module docstring): less
    compile time for the package's programs on CPU, the same speed and the same results to
    round-off once compiled.

    It sets ``XLA_FLAGS`` in ``os.environ`` (subprocesses started afterwards inherit it), which
    XLA reads when its first backend starts: call it before the first JAX computation of the
    process (the command line does so first thing); called later it changes nothing in this
    process.

    **Returns:** whether ``XLA_FLAGS`` was changed: False when it already names the choice (the
    user's wins) or the installed jaxlib is outside the releases known to have the flag.
    """
    from importlib import metadata

    try:
        version = metadata.version("jaxlib")
    except metadata.PackageNotFoundError:
        return False
    value = flags_with_fast_compile(os.environ.get("XLA_FLAGS", ""), version)
    if value is None:
        return False
    os.environ["XLA_FLAGS"] = value
    return True
