"""XLA's CPU code generation: the emitters that compile the package's programs fastest.

XLA's CPU backend (jaxlib 0.10) emits its fusions through the MLIR "fusion emitters" by
default. For this package's programs (while loops of small element-wise fusions: root finds,
ODE solves) the older emitters compile about 40 % faster and run as fast, with the same
results to round-off. Measured on the 2-core development machine, jaxlib 0.10.2,
alternating the two in one run:

| program | compile, fusion emitters | compile, older emitters | run time |
|---|---|---|---|
| `stable_states` of one design | 2.6–2.7 s | 1.4–1.5 s | 5.6–6.6 ms both |
| full-model fig10a solve (301 saves) | 3.3–3.6 s | 1.8–2.4 s | 0.12–0.19 s both |

`prefer_fast_compile` selects the older emitters with ``--xla_cpu_use_fusion_emitters=false``
in ``XLA_FLAGS``. The command line does so for every command that computes, and
`kresling_jax.enable_cache` does it for the Python API unless told not to. Other backends
(GPU) ignore the flag. A basin map's lane pools compile with XLA's default emitters all the
same (`split_invariant_options`): with them a cell's result does not depend on how its chunk
is split between devices and processes.

XLA reads ``XLA_FLAGS`` once, when the first backend of the process starts, and an XLA that
does not know a flag aborts the process: so the flag is added only before any backend has
started, only for the jaxlib versions known to have it, and never over a choice the user made
(``XLA_FLAGS`` that already name it, e.g. ``--xla_cpu_use_fusion_emitters=true`` to keep XLA's
default). JAX's persistent compilation cache keys its entries by ``XLA_FLAGS`` and by the
compile options, and the package's stored results (`kresling_jax._export.stored`) by
``XLA_FLAGS``, so what is compiled or computed either way never mixes (the serialized
programs are lowered before XLA sees them, and are shared).
"""

from __future__ import annotations

import os
import re
import sys

FLAG = "--xla_cpu_use_fusion_emitters"
# jaxlib releases whose XLA has the flag (checked in the binaries of 0.6.2, 0.7.2, 0.8.2,
# 0.9.2 and 0.10.2); outside this range XLA's default is kept until checked.
TESTED_JAXLIB = ((0, 6), (0, 11))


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
    where this process selected the older ones, else none.

    The older emitters give a batch of cells results that depend, in the last bits, on the
    batch's size (a map's final states split over two devices differed from one device's by
    up to 4e-9 after ``t1 = 600``, against none with the default emitters), and a basin map
    promises the same bits on every layout."""
    if f"{FLAG}=false" in os.environ.get("XLA_FLAGS", ""):
        return {FLAG.lstrip("-"): True}
    return {}


def _backends_started() -> bool:
    bridge = sys.modules.get("jax._src.xla_bridge")
    return bridge is not None and bool(bridge.backends_are_initialized())


def prefer_fast_compile() -> bool:
    """Select XLA's faster-compiling CPU emitters for this process (see the module docstring):
    about 40 % less compile time for the package's programs on CPU, the same speed and the
    same results to round-off once compiled.

    Call it before the first JAX computation of the process; `kresling_jax.enable_cache` calls
    it (``fast_compile=True``, its default) and so does every command-line command. It sets
    ``XLA_FLAGS`` in ``os.environ``, so subprocesses started afterwards inherit it.

    **Returns:** whether the flag was added: False when a JAX backend has already started
    (XLA has read its flags), when ``XLA_FLAGS`` already names the choice (the user's wins), or
    when the installed jaxlib is outside the releases known to have the flag.
    """
    if _backends_started():
        return False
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
