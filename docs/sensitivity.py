"""Sensitivity of the paper's four-module scenes: how far each sits from a stripe boundary.

    python docs/sensitivity.py            # both maps (minutes on a laptop CPU)
    python docs/sensitivity.py --quick    # coarse grids, a quick look (into runs/)

Every cell is the chain of the paper presets (`kresling_jax.scenes.PRESETS`: four modules,
``n = 8``, ``R0 = 0.917``, ``δ0 = 55°``, critical damping, panel contact ``k_c = 100``,
``t0 = 0.02``, released at the minimum-energy twist), labelled by the number of modules
deployed with the rigorous energy criterion of `kresling_jax.basins` (adaptive horizon
``t1 = 1000``, cap ``t_max = 3e5``; never a guess):

- ``sensitivity_damping.png``: initial compression × damping scale (axial model, exact for these
  axisymmetric cells), with the points of fig10a (22.5 %, 1), fig10b (25 %, 1) and fig10c
  (22.5 %, 0.5);
- ``sensitivity_kick.png``: initial compression × top-panel kick ``ω2(0)`` (space frame, about
  E2) with ``ṗ3(0) = 0.1`` of the top panel (full 6-DOF model), with fig12a (``ω2 = 0.3``) and
  fig12b (``ω2 = 0.4``);
- ``sensitivity.json``: the grids, labels and cell status codes, and for every paper point its
  label and the distance to the nearest cell with another label along each axis (in both
  directions; ``null`` when none within the grid).

The full model's criterion is the axisymmetric barrier (docs/model.md, "Outcome and basin
criterion", off-axis scenes); each kick cell's label is checked against `simulate` in
``tests/test_basins_chain.py``.
"""

from __future__ import annotations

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
PRESET = dict(num_modules=4, contact=basins.Contact(stiffness=100.0, thickness=0.02),
              integrator=basins.Integrator(t1=1000.0, t_max=3.0e5),
              storage=basins.Storage(progress=True))
DAMPING_POINTS = {"fig10a": (1.0, 0.225), "fig10b": (1.0, 0.25), "fig10c": (0.5, 0.225)}
KICK_POINTS = {"fig12a": (0.3, 0.225), "fig12b": (0.4, 0.225)}
KICK_VELOCITY = (0.0, 0.0, 0.1)


def grids(quick: bool):
    """(damping scales, their compressions, ω2 values, their compressions); every paper point
    is a grid point."""
    if quick:
        return (np.arange(0.25, 1.5 + 1e-9, 0.125), np.arange(0.1, 0.5 + 1e-9, 0.025),
                np.arange(0.0, 0.6 + 1e-9, 0.1), np.arange(0.15, 0.35 + 1e-9, 0.025))
    return (np.arange(0.25, 1.5 + 1e-9, 0.025), np.arange(0.1, 0.5 + 1e-9, 0.005),
            np.arange(0.0, 0.6 + 1e-9, 0.025), np.arange(0.15, 0.35 + 1e-9, 0.0125))


def _index(values, v) -> int:
    i = int(np.argmin(np.abs(np.asarray(values) - v)))
    assert abs(values[i] - v) < 1e-9, (v, values[i])
    return i


def boundary_distances(bm: basins.BasinMap, x: float, c: float) -> dict:
    """Label of the cell at (parameter `x`, compression `c`) and the distance to the nearest
    cell with another label along each axis and direction (None: none in the grid)."""
    lab = np.asarray(bm.labels)[:, 0, :]
    xs, cs = np.asarray(bm.values), np.asarray(bm.compressions)
    i, j = _index(xs, x), _index(cs, c)
    own = int(lab[i, j])

    def scan(line, k, axis_vals):
        out = {}
        for name, rng in (("down", range(k - 1, -1, -1)), ("up", range(k + 1, len(line)))):
            hit = next((m for m in rng if line[m] != own), None)
            out[name] = None if hit is None else float(abs(axis_vals[hit] - axis_vals[k]))
        return out

    return {"label": own, "status": str(bm.status_names[i, 0, j]),
            "param": float(xs[i]), "compression": float(cs[j]),
            "other_label_along_param": scan(lab[:, j], i, xs),
            "other_label_along_compression": scan(lab[i, :], j, cs)}


def _figure(bm, points, title, path):
    fig = plotting.plot_basin_map(bm, title=title)
    ax = fig.axes[0]
    for label, (x, c) in points.items():
        ax.plot([x], [c], marker="o", ms=7, mfc="white", mec="k", mew=1.4, ls="none")
        ax.annotate(label, (x, c), xytext=(6, 6), textcoords="offset points", fontsize=9,
                    fontweight="bold", color="k",
                    bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8))
    _io.save_figure(path, fig, dpi=130, bbox_inches="tight")
    print(f"wrote {path}")


def _grid_json(bm):
    return {"param": bm.param, "values": np.asarray(bm.values).tolist(),
            "compressions": np.asarray(bm.compressions).tolist(),
            "labels": np.asarray(bm.labels)[:, 0, :].tolist(),
            "status": np.asarray(bm.status)[:, 0, :].tolist(),
            "model": bm.model, "undecided": bm.num_undecided,
            "decided_after_t1": int(np.sum(bm.decided_after_t1)),
            "wall_time_s": bm.wall_time_s}


def main(argv) -> None:
    quick = "--quick" in argv
    scales, comps_d, omegas, comps_k = grids(quick)
    base = kj.module(n=8, R0=0.917, delta0=math.radians(55.0))
    t0 = time.perf_counter()
    damp = basins.basin_map("damping", scales, comps_d, base=base, **PRESET)
    print(f"damping map: {damp.num_cells} cells, {damp.num_undecided} undecided, "
          f"{time.perf_counter() - t0:.0f} s")
    t0 = time.perf_counter()
    kick = basins.basin_map("omega2", omegas, comps_k, base=base,
                            kick=basins.Kick(velocity=KICK_VELOCITY), **PRESET)
    print(f"kick map: {kick.num_cells} cells, {kick.num_undecided} undecided, "
          f"{time.perf_counter() - t0:.0f} s")
    result = {
        "description": "Modules deployed (0-4) of the paper presets' 4-module chain (n = 8, "
                       "R0 = 0.917, delta0 = 55 deg, critical damping, panel contact k_c = 100, "
                       "t0 = 0.02) over initial compression x damping scale (axial model) and "
                       "over initial compression x top-panel kick omega2 (rad per unit time, "
                       "space frame, with top-panel p3 rate 0.1; full model); -1 undecided. "
                       "Rigorous energy criterion, adaptive horizon t1 = 1000, t_max = 3e5.",
        "package_version": kj.__version__,
        "quick": quick,
        "damping": dict(_grid_json(damp), points={
            k: boundary_distances(damp, *v) for k, v in DAMPING_POINTS.items()}),
        "kick": dict(_grid_json(kick), kick_velocity=list(KICK_VELOCITY), points={
            k: boundary_distances(kick, *v) for k, v in KICK_POINTS.items()}),
    }
    for group in ("damping", "kick"):
        for k, v in result[group]["points"].items():
            print(f"{k}: {v['label']} deployed; other label along compression "
                  f"{v['other_label_along_compression']}, along {group} "
                  f"{v['other_label_along_param']}")
    out = DOCS.parent / "runs" / "sensitivity_quick" if quick else DOCS
    _io.save_json(out / "sensitivity.json", result)
    print(f"wrote {out / 'sensitivity.json'}")
    _figure(damp, DAMPING_POINTS, "4 modules, δ0 = 55° (presets' chain): damping sensitivity",
            out / "sensitivity_damping.png")
    _figure(kick, KICK_POINTS, "4 modules, δ0 = 55°, top panel ṗ3(0) = 0.1: kick sensitivity",
            out / "sensitivity_kick.png")


if __name__ == "__main__":
    main(sys.argv[1:])
