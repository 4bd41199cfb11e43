"""The complete equilibrium diagram of a chain (`kresling_jax.continuation.equilibrium_diagram`):
time to trace every branch of 1 to 4 equal modules (δ0 = 55°, twist free, panel contact as
`kresling compress` presses, displacement control), compile and run separately.

    python benchmarks/continuation.py            # 4 modules, then 1, 2 and 3 (a few minutes)
    python benchmarks/continuation.py --quick    # 4 modules only

Chains of up to four modules share one compiled continuation (padded with inert modules), so
the 4-module diagram is traced first, in a fresh process with no compilation cache: its first
call is compile and run, its later calls (median of `--repeat`) the run alone; the compile time
is their difference. The smaller chains then reuse its programs. Each row also reports the
largest equilibrium residual ``|∂U/∂x|`` over every point of every branch. The CPU emitters
are those the command line selects (`kresling_jax.prefer_fast_compile`). Results go to
``benchmarks/results/continuation.md`` and ``.json``, the 4-module figure to
``docs/equilibrium_diagram.png``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import kresling_jax as kj

kj.prefer_fast_compile()  # before jax starts its backend, as the command line does

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from _common import md_table, write_results  # noqa: E402

from kresling_jax import _io, chain, module  # noqa: E402
from kresling_jax.compression._system import energy  # noqa: E402
from kresling_jax.continuation import equilibrium_diagram  # noqa: E402
from kresling_jax.plotting import plot_equilibrium_diagram  # noqa: E402

FIGURE = Path(__file__).resolve().parents[1] / "docs" / "equilibrium_diagram.png"
CONTACT = dict(contact_stiffness=100.0, thickness=0.02)  # as `kresling compress` presses
_residual = jax.jit(jax.grad(energy, argnums=1))


def _worst_residual(ch, d) -> float:
    worst = 0.0
    for b in d.branches:
        for y in np.asarray(b.coords):
            g = _residual(ch, jnp.asarray(y[:-1]), jnp.asarray(y[-1]))
            worst = max(worst, float(np.max(np.abs(np.asarray(g)))))
    return worst


def _row(N: int, first: float | None, runs: list[float], d, worst: float) -> dict:
    return {
        "modules": N, "first_call_s": first, "run_s": statistics.median(runs),
        "compile_s": None if first is None else first - statistics.median(runs),
        "branches": len(d.branches),
        "points": int(sum(np.asarray(b.height).size for b in d.branches)),
        "branch_points": len(d.branch_points()), "limit_points": len(d.limit_points()),
        "permutations": d.permutations, "complete": d.complete, "worst_residual": worst,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="the 4-module chain only")
    ap.add_argument("--repeat", type=int, default=3, help="warm runs per chain (default 3)")
    args = ap.parse_args()
    rows = []
    diagrams = {}
    for N in (4,) if args.quick else (4, 1, 2, 3):
        ch = chain(module(), N, **CONTACT)
        first = None
        if N == 4:
            t = time.perf_counter()
            d = equilibrium_diagram(ch)
            first = time.perf_counter() - t
        runs = []
        for _ in range(max(args.repeat, 1)):
            t = time.perf_counter()
            d = equilibrium_diagram(ch)
            runs.append(time.perf_counter() - t)
        diagrams[N] = d
        rows.append(_row(N, first, runs, d, _worst_residual(ch, d)))
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig = plot_equilibrium_diagram(
        diagrams[4], title="4 equal modules (δ0 = 55°, twist free, panel contact), "
        "displacement control\n(copies with alike modules permuted drawn once)")
    _io.save_figure(FIGURE, fig, dpi=110)
    table = md_table(
        ["modules", "first call (s)", "compile (s)", "run (s)", "branches", "points",
         "branch points", "limit points", "permutations", "complete", "max |∂U/∂x|"],
        [[r["modules"], r["first_call_s"], r["compile_s"], r["run_s"], r["branches"],
          r["points"], r["branch_points"], r["limit_points"], r["permutations"], r["complete"],
          f"{r['worst_residual']:.1e}"] for r in rows])
    md = ("# Complete equilibrium diagrams\n\n"
          "Every branch connected to the stress-free state of N equal modules (δ0 = 55°, "
          "R0 = 0.917, n = 8, twist free, k_c = 100, t0 = 0.02), pressed from H = N to the "
          "default stop under displacement control (`equilibrium_diagram` defaults). One fresh "
          "process without a compilation cache: the first call of the 4-module chain compiles "
          "the programs every chain of up to four modules shares; 'run' is the median of "
          f"{max(args.repeat, 1)} later calls. Branches related by a permutation of alike "
          "modules are traced once ('permutations': how many each stands for).\n\n"
          f"{table}\n\nThe 4-module figure: `docs/equilibrium_diagram.png`.")
    write_results("continuation", md, {"rows": rows, "figure": str(FIGURE.name)})


if __name__ == "__main__":
    main()
