"""Full-resolution one-module basin maps (the paper's Fig. 11) into ``docs/``.

    python docs/basin_maps.py              # both maps (tens of minutes on a laptop CPU)
    python docs/basin_maps.py delta0       # only the δ0 map
    python docs/basin_maps.py --quick      # coarse grids (a minute), for a look
    python docs/basin_maps.py delta0 --coarse-tail   # δ0 ≥ 66° in 0.1° steps only (cheaper)

``basin_delta0.png``: δ0 over 40°–70° in 0.02° steps (``n = 8``, ``R0 = 0.917``; 0.1° steps
within 0.5° of the zero-stiffness point 67.5°, where cells are slow to decide, see `compute`);
``basin_R0.png``: R0 over 0.6–1.8 in 0.01 steps (``n = 8``, ``δ0 = 55°``); both over initial
compressions 0.02–0.70 in 0.01 steps, released from rest at the minimum-energy twist, bare truss
model, critical damping, with the adaptive horizon of `kresling_jax.basins.basin_map`
(``t1 = 1000``, cap ``t_max = 3e5``). The red dashed line is the second stable height over the
design parameter, the dotted one the saddle. Cells are computed in chunks under
``runs/basin_maps/`` (a rerun resumes; a finished map is read back from there); the joined
maps are saved there as ``basin_delta0.npz`` and ``basin_R0.npz`` (`kresling_jax.basins.load`;
self-describing, entry ``metadata``).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import kresling_jax as kj  # noqa: E402
from kresling_jax import _io, basins, plotting  # noqa: E402

DOCS = Path(__file__).resolve().parent
RUNS = DOCS.parent / "runs" / "basin_maps"
T1, T_MAX = 1000.0, 3.0e5


def grids(quick: bool):
    if quick:
        return (np.radians(np.arange(40.0, 70.0 + 1e-9, 0.5)), np.arange(0.6, 1.8 + 1e-9, 0.05),
                np.linspace(0.02, 0.7, 18))
    return (np.radians(np.arange(40.0, 70.0 + 1e-9, 0.02)), np.arange(0.6, 1.8 + 1e-9, 0.01),
            np.linspace(0.02, 0.7, 69))


_K_FIELDS = ("values", "labels", "status", "inverted", "final_states", "t_final",
             "energy_final", "num_steps", "num_rejected_steps", "region", "saddle_height",
             "other_height", "barrier", "other_energy", "ok_statics")


def join(a: basins.BasinMap, b: basins.BasinMap) -> basins.BasinMap:
    """Two maps of the same compressions and settings side by side (``a``'s values first)."""
    return dataclasses.replace(
        a, **{f: np.concatenate([np.asarray(getattr(a, f)), np.asarray(getattr(b, f))])
              for f in _K_FIELDS},
        wall_time_s=a.wall_time_s + b.wall_time_s,
        compile_time_s=a.compile_time_s + b.compile_time_s,
        cells_computed=a.cells_computed + b.cells_computed)


def _run(out: Path, *args, chunk_size: int = 65536, **kw) -> basins.BasinMap:
    t0 = time.perf_counter()
    bm = basins.basin_map(*args, integrator=basins.Integrator(t1=T1, t_max=T_MAX),
                          pool=basins.Pool(chunk_size=chunk_size),
                          storage=basins.Storage(out, progress=True), **kw)
    print(f"{out.name}: {bm.num_cells} cells, {bm.num_undecided} undecided "
          f"({100 * bm.num_undecided / bm.num_cells:.2f} %), "
          f"{int(np.sum(bm.decided_after_t1))} decided after t1; "
          f"{time.perf_counter() - t0:.0f} s ({bm.cells_computed} computed)")
    return bm


def _slice(bm: basins.BasinMap, keep) -> basins.BasinMap:
    return dataclasses.replace(bm, **{f: np.asarray(getattr(bm, f))[keep] for f in _K_FIELDS})


def compute(name: str, quick: bool = False, fine: bool = True) -> basins.BasinMap:
    """The map `name`. The δ0 map is computed in parts: below 66° (every cell decided within
    a few thousand time units), 66°–70° in 0.1° steps, and with `fine` (default) 66°–67° and
    68°–70° in 0.02° steps as well: the joined map is then in 0.02° steps except within 0.5° of
    the zero-stiffness point ``δ0 = 67.5°`` (0.1° steps there), where a cell takes
    ``t ≈ 1.9e4 / d²`` to decide (docs/model.md, "Basin maps: adaptive horizon"; ``d`` in
    degrees from 67.5°) and those within ``d < 0.26°`` stay undecided by ``t_max = 3e5`` at
    any step."""
    d_vals, r_vals, comps = grids(quick)
    sfx = "_quick" if quick else ""
    if name == "R0":
        return _run(RUNS / f"R0{sfx}", "R0", r_vals, comps,
                    base=kj.module(delta0=math.radians(55.0)))
    deg = np.degrees(d_vals)
    head = _run(RUNS / f"delta0{sfx}_below66", "delta0", d_vals[deg < 66.0 - 1e-6], comps,
                chunk_size=32768)
    if quick:
        return join(head, _run(RUNS / "delta0_quick_from66", "delta0",
                               d_vals[deg > 66.0 - 1e-6], comps))
    coarse = _run(RUNS / "delta0_from66_step0.10", "delta0", d_vals[deg > 66.0 - 1e-6][::5],
                  comps, chunk_size=2048)
    if not fine:
        return join(head, coarse)
    left = _run(RUNS / "delta0_66_to_67", "delta0",
                d_vals[(deg > 66.0 - 1e-6) & (deg < 67.0 - 1e-6)], comps, chunk_size=2048)
    right = _run(RUNS / "delta0_68_to_70", "delta0", d_vals[deg > 68.0 + 1e-6], comps,
                 chunk_size=2048)
    cdeg = np.degrees(np.asarray(coarse.values))
    inner = _slice(coarse, (cdeg > 67.0 - 1e-6) & (cdeg < 68.0 + 1e-6))
    return join(join(join(head, left), inner), right)


def figure(name: str, bm: basins.BasinMap, fine: bool = True) -> None:
    title = {"delta0": "one module, n = 8, $R_0$ = 0.917",
             "R0": "one module, n = 8, $\\delta_0$ = 55°"}[name]
    if name == "delta0":
        title += (" (0.1° steps within 0.5° of 67.5°)" if fine else
                  " (0.1° steps from 66°)")
    fig = plotting.plot_basin_map(bm, title=title)
    _io.save_figure(DOCS / f"basin_{name}.png", fig, dpi=130, bbox_inches="tight")
    print(f"wrote docs/basin_{name}.png")


def main(argv) -> None:
    quick = "--quick" in argv
    fine = "--coarse-tail" not in argv
    names = [a for a in argv if not a.startswith("--")] or ["R0", "delta0"]
    for name in names:
        if name not in ("delta0", "R0"):
            raise SystemExit(f"unknown map {name!r}; choose delta0 or R0")
        bm = compute(name, quick, fine)
        if not quick:
            basins.save(RUNS / f"basin_{name}.npz", bm)
            print(f"{name}: {bm.num_cells} cells, {bm.num_undecided} undecided "
                  f"({100 * bm.num_undecided / bm.num_cells:.2f} %)")
            figure(name, bm, fine)


if __name__ == "__main__":
    main(sys.argv[1:])
