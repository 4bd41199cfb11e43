"""Write the README gallery figures into ``docs/``.

    python docs/make_figures.py            # every figure (a few minutes on a laptop CPU)
    python docs/make_figures.py landscape modes   # only those

Figures: ``landscape.png`` (scene 1), ``stability_delta0.png`` (scene 2), ``fig10a_snapshots.png``
and ``fig10a.gif`` (scene 4), ``basin_delta0.png`` and ``basin_R0.png`` (scene 5),
``fig12c_tilt.png`` (scene 6), ``modes.png`` and ``modes_vs_delta0.png`` (scene 7); scenes as
in docs/model.md, "The paper's scenes". The basin maps come from ``docs/basin_maps.py`` (full
resolution: 0.02° in δ0, 0.01 in R0, adaptive horizon).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import kresling_jax as kj  # noqa: E402
from kresling_jax import _io, modes, plotting, statics  # noqa: E402
from kresling_jax.scenes import get_scene, run_scene  # noqa: E402

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
DPI = 110


def _save(fig, name: str) -> None:
    _io.save_figure(DOCS / name, fig, dpi=DPI, bbox_inches="tight")
    print(f"wrote docs/{name}")


def landscape() -> None:
    mod = kj.module(delta0=math.radians(32.0))
    _save(plotting.plot_landscape(mod), "landscape.png")


def stability_delta0() -> None:
    base = kj.module()
    vals = np.radians(np.linspace(10.0, 85.0, 151))
    heights = np.linspace(0.0, 1.6, 121)
    st = statics.stability_sweep("delta0", vals, base)
    rb = statics.region_boundaries("delta0", vals, base, sweep=st)
    E = statics.energy_map("delta0", vals, base, heights)
    _save(plotting.plot_energy_vs_design(vals, heights, E, st, "delta0", rb),
          "stability_delta0.png")


def fig10a() -> None:
    r = run_scene(get_scene("fig10a"))
    sol, ch = r.solution, r.scene.chain
    t_end = float(sol.t_final)
    _save(plotting.plot_snapshots(sol, ch, np.linspace(0.0, min(t_end, 60.0), 6),
                                  title="fig10a: four modules, δ0 = 55°, released from 22.5 %"),
          "fig10a_snapshots.png")
    # ~75 frames over the first 75 time units, where the snap-through happens.
    ts = np.asarray(sol.ts)
    every = max(1, int(round(1.0 / (ts[1] - ts[0]))))
    plotting.animate(sol, ch, DOCS / "fig10a.gif", fps=15, every=every, dpi=55,
                     figsize=(3.6, 4.2), title="fig10a", t_max=75.0)
    print(f"wrote docs/fig10a.gif ({(DOCS / 'fig10a.gif').stat().st_size / 1e6:.2f} MB)")


def basin_maps() -> None:
    # The full-resolution maps (the paper's Fig. 11) are docs/basin_maps.py's; it resumes from
    # its chunks under runs/basin_maps/, so a second call only redraws.
    import subprocess

    subprocess.run([sys.executable, str(Path(__file__).with_name("basin_maps.py"))], check=True)


def fig12c_tilt() -> None:
    r = run_scene(get_scene("fig12c"), t1=150.0)
    sol = r.solution
    ts = np.asarray(sol.ts)
    fig = Figure(figsize=(7, 3.6), layout="constrained")
    ax = fig.subplots()
    tilt = np.degrees(np.asarray(sol.euler[..., 1:]))
    for j in range(tilt.shape[1]):
        ax.plot(ts, tilt[:, j, 0], color=f"C{j}", label=f"panel {j + 1}: β")
        ax.plot(ts, tilt[:, j, 1], color=f"C{j}", ls="--")
    ax.set_xlabel("time $t$")
    ax.set_ylabel("tilts β (solid), α (dashed) (deg)")
    ax.set_title("fig12c: one side of every module at 50 % stiffness and damping")
    ax.legend(fontsize="small", ncol=2)
    ax.grid(alpha=0.3)
    _save(fig, "fig12c_tilt.png")


def modes_figure() -> None:
    mod = kj.module(delta0=math.radians(55.0))
    ch = kj.chain(mod, num_modules=4)
    h, tw = kj.stress_free_pose(ch)
    q0 = np.asarray(modes.axisymmetric_coords(h[1:], tw[1:]))
    m = modes.chain_modes(ch, q0)
    vals = np.radians(np.linspace(20.0, 80.0, 121))
    st = statics.stability_sweep("delta0", vals, mod)
    ms = modes.modal_sweep("delta0", vals, mod, st)
    fig = Figure(figsize=(9, 4.4), layout="constrained")
    axes = []
    for k in range(4):
        shape = np.asarray(m.shapes[:, k]).reshape(4, 6)
        ax = fig.add_subplot(1, 4, k + 1, projection="3d")
        ax.view_init(elev=12.0, azim=-60.0)
        art = plotting.draw_chain(ax, ch, q0 + 0.35 / np.max(np.abs(shape)) * shape,
                                  strain_limit=0.05, zmax=4.4)
        kind = "axial" if bool(m.is_axial[k]) else "off-axis"
        ax.set_title(f"mode {k + 1}\nω = {float(m.frequencies[k]):.3f} ({kind})", fontsize=9)
        ax.set_xticklabels([])
        ax.set_yticklabels([])
        axes.append(ax)
    fig.colorbar(art.mappable, ax=axes, shrink=0.5, label=r"strain $\Delta L/L_0$")
    modal = plotting.plot_modal(ms, "delta0", states=st)
    _save(fig, "modes.png")
    _save(modal, "modes_vs_delta0.png")


FIGURES = {
    "landscape": landscape,
    "stability": stability_delta0,
    "fig10a": fig10a,
    "basin": basin_maps,
    "fig12c": fig12c_tilt,
    "modes": modes_figure,
}


def main(names) -> None:
    for name in names or FIGURES:
        if name not in FIGURES:
            raise SystemExit(f"unknown figure {name!r}; choose from {sorted(FIGURES)}")
        t0 = time.perf_counter()
        FIGURES[name]()
        print(f"  ({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main(sys.argv[1:])
