"""Figure of an equilibrium diagram (docs/model.md, "Equilibrium paths").

Returns a `matplotlib.figure.Figure` (no pyplot state). The horizontal axis is the top-panel
height ``H``, drawn decreasing to the right for a compression (the test reads left to right).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ._units import label, scale


def _runs(unstable: np.ndarray):
    """Index ranges ``[a, b]`` (points) of a branch over which the stability is constant: the
    interval from point ``i`` to ``i + 1`` has the count of point ``i + 1`` (the side the
    branch arrives at it from)."""
    if unstable.size < 2:
        return []
    stable = unstable[1:] == 0
    edges = [0] + [i for i in range(1, stable.size) if stable[i] != stable[i - 1]] + [stable.size]
    return [(a, b, bool(stable[a])) for a, b in zip(edges[:-1], edges[1:])]


def plot_equilibrium_diagram(diagram, *, title: str | None = None, heights: bool = True,
                             units=None) -> Figure:
    """The force–displacement diagram of an `EquilibriumDiagram`: every branch, solid where it
    is stable under the diagram's control and dashed where it is not (the colour says how many
    unstable directions), branch points ``●`` and limit points of the control ``▼``; below it
    (`heights`, default True) every module's height along the same branches.

    **Arguments:** `diagram`, a `kresling_jax.continuation.EquilibriumDiagram`; `title`
    (default: the number of modules, the control and the fixture); `heights`; `units`, a
    `kresling_jax.units.Units` for axes in mm and N (default None: nondimensional).
    """
    cl, cf = scale("length", units), scale("force", units)
    branches = diagram.branches
    N = int(np.asarray(branches[0].module_heights).shape[1]) if branches else 1
    rows = 2 if heights and N > 1 else 1
    fig = Figure(figsize=(7.5, 3.6 * rows + 0.5), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, 1, sharex=True))
    ax_f = axes[0]
    shades = ["k", "C1", "C3", "C4", "C5", "C6"]
    most = 0
    for b in branches:
        H, F = cl * np.asarray(b.height), cf * np.asarray(b.force)
        u = np.asarray(b.unstable_directions)
        mh = cl * np.asarray(b.module_heights)
        for a, e, stable in _runs(u):
            k = 0 if stable else int(u[e])
            most = max(most, k)
            style = dict(color=shades[min(k, len(shades) - 1)], lw=1.4 if stable else 1.0,
                         ls="-" if stable else "--")
            ax_f.plot(H[a:e + 1], F[a:e + 1], **style)
            if rows > 1:
                for j in range(N):
                    axes[1].plot(H[a:e + 1], mh[a:e + 1, j], alpha=0.8, **style)
    for kind, marker, face in (("branch", "o", "C0"), ("limit", "v", "C3")):
        pts = [pt for pt in diagram.points if pt.kind == kind]
        if pts:
            ax_f.plot([cl * float(pt.height) for pt in pts], [cf * float(pt.force) for pt in pts],
                      marker,
                      ms=6, mfc=face, mec="k", mew=0.6, ls="none", zorder=5)
            if rows > 1:
                for pt in pts:
                    hs = cl * np.asarray(pt.module_heights)
                    axes[1].plot([cl * float(pt.height)] * hs.size, hs, marker, ms=4, mfc=face,
                                 mec="k", mew=0.4, ls="none", zorder=5)
    handles = [Line2D([], [], color="k", lw=1.4, label="stable"),
               *[Line2D([], [], color=shades[min(k, len(shades) - 1)], ls="--",
                        label=f"{k} unstable direction{'s' if k > 1 else ''}")
                 for k in range(1, most + 1)],
               Line2D([], [], marker="o", mfc="C0", mec="k", ls="none", label="branch point"),
               Line2D([], [], marker="v", mfc="C3", mec="k", ls="none",
                      label=f"limit point ({diagram.control} control)")]
    ax_f.legend(handles=handles, fontsize="small", loc="best")
    ax_f.axhline(0.0, color="k", lw=0.5)
    ax_f.set_ylabel(label("force $F$", "force", units))
    if rows > 1:
        axes[1].set_ylabel(label("module heights $h_j$", "length", units))
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel(label("top-panel height $H$", "length", units))
    if branches and float(branches[0].height[-1]) < float(branches[0].height[0]):
        axes[-1].invert_xaxis()
    control = "displacement" if diagram.control == "height" else "force"
    dedup = ("\n(copies with alike modules permuted drawn once)"
             if diagram.permutations > 1 else "")
    fig.suptitle(title or f"{N} module(s), {control} control, top twist {diagram.twist}, "
                 f"{diagram.model} model{dedup}", fontsize="medium")
    return fig
