"""Shared helpers of the benchmark scripts: timing, device description, result files.

Not part of the package; imported by the scripts in this folder (run them from the repository
root, e.g. ``python benchmarks/work_precision.py``).
"""

from __future__ import annotations

import json
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp

jax.config.update("jax_enable_x64", True)

# Results folder; `gpu.sh` points it at results/gpu/ with KRESLING_BENCH_RESULTS.
RESULTS = Path(os.environ.get("KRESLING_BENCH_RESULTS",
                              Path(__file__).resolve().parent / "results")).resolve()

# Stages per step of diffrax's explicit solvers with first-same-as-last reuse: a step (accepted
# or rejected) costs this many right-hand-side evaluations, plus one at the start. Checked against
# a counting callback by `work_precision.py --check-fevals` (exact to the one initial evaluation).
EXPLICIT_STAGES = {"tsit5": 6, "dopri5": 6, "dopri8": 13, "bosh3": 3}


def device_info() -> dict:
    d = jax.devices()[0]
    info = {
        "backend": jax.default_backend(),
        "device": str(d),
        "device_kind": getattr(d, "device_kind", "?"),
        "num_devices": jax.device_count(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "jax": jax.__version__,
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
    }
    try:
        import diffrax

        info["diffrax"] = diffrax.__version__
    except Exception:  # pragma: no cover
        pass
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    info["cpu_model"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return info


def device_line() -> str:
    i = device_info()
    return (f"device: {i['backend']} {i['device_kind']} ({i.get('cpu_model', i['processor'])}, "
            f"{i['cpu_count']} cores), jax {i['jax']}, diffrax {i.get('diffrax', '?')}")


def device_peak_mb():
    """Peak device memory in use (MiB) where the backend reports it (GPU), else None."""
    try:
        st = jax.devices()[0].memory_stats()
    except Exception:
        return None
    if not st or "peak_bytes_in_use" not in st:
        return None
    return st["peak_bytes_in_use"] / 2**20


def block(x):
    return jax.block_until_ready(x)


def time_call(fn, *, min_repeats: int = 3, max_repeats: int = 15, min_total: float = 0.3,
              max_total: float = 3.0):
    """Time ``fn()`` (which must block): the first call separately (compile + run), then repeats
    until `min_repeats` and `min_total` seconds are reached (but stop after `max_total` seconds
    of repeats: slow runs get fewer). Returns ``(first_s, median_s, min_s, repeats, result)``."""
    t = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t
    times = []
    total = 0.0
    while len(times) < max_repeats and (len(times) < min_repeats or total < min_total):
        t = time.perf_counter()
        out = fn()
        dt = time.perf_counter() - t
        times.append(dt)
        total += dt
        if total > max_total:
            break
    return first, statistics.median(times), min(times), len(times), out


def fevals(solver: str, num_steps: int, counted: int | None = None) -> int:
    """Right-hand-side evaluations of one run (formula for explicit solvers, else counted)."""
    if solver in EXPLICIT_STAGES:
        return EXPLICIT_STAGES[solver] * int(num_steps) + 1
    return -1 if counted is None else int(counted)


def fmt(x, spec: str = ".3g") -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float) and (math.isnan(x) or math.isinf(x)):
        return "–"
    if isinstance(x, float):
        return format(x, spec)
    return str(x)


def md_table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(fmt(c) for c in r) + " |")
    return "\n".join(lines)


def _json_default(o):
    if hasattr(o, "tolist"):
        return o.tolist()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return str(o)


def _clean(o):
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    return o


def write_results(name: str, markdown: str, data: dict, fig=None, outdir: Path | None = None):
    """Write ``NAME.md``, ``NAME.json`` and (if `fig`) ``NAME.png`` into `outdir` (default
    ``benchmarks/results``); print the Markdown."""
    outdir = RESULTS if outdir is None else Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    head = f"<!-- generated by benchmarks/{name}.py on {stamp} -->\n\n{device_line()}\n\n"
    (outdir / f"{name}.md").write_text(head + markdown + "\n")
    payload = {"benchmark": name, "generated": stamp, "device": device_info(), **data}
    (outdir / f"{name}.json").write_text(
        json.dumps(_clean(payload), indent=1, default=_json_default) + "\n")
    if fig is not None:
        fig.savefig(outdir / f"{name}.png", dpi=110, bbox_inches="tight")
    print(head + markdown)
    print(f"\nwrote {outdir}/{name}.md, .json" + (", .png" if fig is not None else ""))


def as_dtype(tree, dtype):
    return jax.tree_util.tree_map(
        lambda x: x.astype(dtype) if hasattr(x, "dtype") and jnp.issubdtype(x.dtype, jnp.floating)
        else x, tree)
