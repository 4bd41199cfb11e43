"""Figure of a quasi-static compression test (docs/model.md, "Quasi-static analysis",
"Compression tests").

Returns a `matplotlib.figure.Figure` (no pyplot state). The horizontal axis is the top-panel
height ``H``, drawn decreasing to the right for a compression (the test reads left to right).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..compression import LIMIT_KINDS, PathEvent
from ._units import label, scale


def _pieces(path):
    """Index ranges of the path between snaps (the curve is drawn broken at each)."""
    snap = np.asarray(path.event_kind == PathEvent.snap)
    cuts = [i for i in range(1, snap.size) if snap[i]]
    edges = [0, *cuts, snap.size]
    return [(a, b) for a, b in zip(edges[:-1], edges[1:])]


def plot_compression(test, *, title: str | None = None, units=None) -> Figure:
    """Force, stored energy and module heights of a `CompressionTest` against the top height
    (for one module, whose height is ``H``, its relative twist ``φ`` in degrees instead).

    Each smooth piece of the path is drawn with its event ends (the old branch up to a snap, the
    new one from it); a snap under displacement control is a dashed vertical jump, limit points
    of the force (snap-through ``▼``, snap-back ``▲``, under force control) and force-free states
    (``●`` stable, ``○`` unstable) are marked. With the twist locked a fourth panel shows the
    torque the fixture holds.

    **Arguments:** `test`, a `kresling_jax.compression.CompressionTest`; `title` (default: the
    number of modules and the fixture); `units`, a `kresling_jax.units.Units` for axes in mm,
    N, mJ and N mm (default None: nondimensional).
    """
    path = test.path
    pts, before, after = path.points, path.before, path.after
    cl, cf, ce, ct = (scale(k, units) for k in ("length", "force", "energy", "torque"))
    H = np.asarray(pts.height) * cl
    N = pts.module_heights.shape[-1]
    locked = test.twist == "locked"
    rows = 4 if locked else 3
    fig = Figure(figsize=(7.0, 2.3 * rows + 0.6), layout="constrained")
    axes = fig.subplots(rows, 1, sharex=True)
    ax_f, ax_h, ax_e = axes[:3]
    snap = np.asarray(path.event_kind == PathEvent.snap)
    bifurcation = np.asarray(path.event_kind == PathEvent.bifurcation)

    def series(get, a, b):
        """A quantity on points a..b-1, with the event ends that bound the piece."""
        hs, ys = [], []
        if a > 0 and snap[a]:  # starts with the new branch of a snap
            hs.append(float(after.height[a]) * cl)
            ys.append(np.asarray(get(after))[a])
        for i in range(a, b):
            if i > a and bifurcation[i]:  # a bifurcation inside the piece: its end is a point
                hs.append(float(before.height[i]) * cl)
                ys.append(np.asarray(get(before))[i])
            hs.append(H[i])
            ys.append(np.asarray(get(pts))[i])
        if b < snap.size and snap[b]:  # ends with the old branch of a snap
            hs.append(float(before.height[b]) * cl)
            ys.append(np.asarray(get(before))[b])
        return np.asarray(hs), np.asarray(ys)

    colours = [f"C{j % 10}" for j in range(N)]
    for k, (a, b) in enumerate(_pieces(path)):
        hs, f = series(lambda p: p.force * cf, a, b)
        ax_f.plot(hs, f, "k-", lw=1.5, label="force $F$" if k == 0 else None)
        _, e = series(lambda p: p.energy * ce, a, b)
        ax_e.plot(hs, e, "k-", lw=1.5, label="stored energy $U$" if k == 0 else None)
        if N > 1:
            _, mh = series(lambda p: p.module_heights * cl, a, b)
        else:  # one module: its height is H; show its twist instead
            _, mh = series(lambda p: np.degrees(np.asarray(p.module_twists)), a, b)
        for j in range(N):
            ax_h.plot(hs, mh[:, j], "-", color=colours[j],
                      label=f"module {j + 1}" if k == 0 else None)
        if locked:
            _, tq = series(lambda p: p.torque * ct, a, b)
            axes[3].plot(hs, tq, "k-", lw=1.5)
    s = test.snaps
    for j, (hs, fb, fa) in enumerate(zip(np.asarray(s.height) * cl,
                                         np.asarray(s.force_before) * cf,
                                         np.asarray(s.force_after) * cf)):
        ax_f.plot([hs, hs], [fb, fa], "r--", lw=1, label="snap (displacement control)"
                  if j == 0 else None)
        for jj in range(N):
            ax_h.plot([hs, hs], [float(s.module_heights_before[j, jj]) * cl,
                                 float(s.module_heights_after[j, jj]) * cl], "--",
                      color=colours[jj],
                      lw=0.8)
    lp = test.limit_points
    for kind, marker in ((1, "v"), (-1, "^")):
        sel = np.asarray(lp.kind) == kind
        if np.any(sel):
            ax_f.plot(np.asarray(lp.height)[sel] * cl, np.asarray(lp.force)[sel] * cf, marker,
                      color="C3",
                      ms=7, ls="none", label=f"{LIMIT_KINDS[kind]} (force control)")
    ff = test.force_free
    stable = np.asarray(ff.stable, bool)
    for sel, face, name in ((stable, "C2", "force-free, stable"),
                            (~stable, "none", "force-free, unstable")):
        if np.any(sel):
            ax_f.plot(np.asarray(ff.height)[sel] * cl, np.zeros(int(np.sum(sel))), "o", mfc=face,
                      mec="C2", ls="none", label=name)
    ax_e.plot(H, ce * (np.asarray(pts.energy)[0] + np.asarray(test.work)
                       - np.asarray(test.released)),
              ":", color="C1", label="$U_0$ + work of the press − released in snaps")
    ax_f.axhline(0.0, color="k", lw=0.5)
    ax_f.set_ylabel(label("force $F$", "force", units))
    ax_h.set_ylabel(label("module height $h_j$", "length", units) if N > 1
                    else r"relative twist $\phi$ (deg)")
    ax_e.set_ylabel(label("energy", "energy", units))
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize="small", loc="best")
    if locked:
        axes[3].axhline(0.0, color="k", lw=0.5)
        axes[3].set_ylabel(label(r"torque $\tau$", "torque", units))
    axes[-1].set_xlabel(label("top-panel height $H$", "length", units))
    if H[-1] < H[0]:
        axes[-1].invert_xaxis()
    fig.suptitle(title or f"compression test: {N} module(s), top twist {test.twist}")
    return fig
