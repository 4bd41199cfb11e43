"""Basin-of-attraction map figure (docs/model.md, "The paper's scenes", scene 5)."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.figure import Figure

from .._format import axis_label
from ._statics import HALO
from ._units import label as unit_label
from ._units import scale

_UNDECIDED = "#9e9e9e"
_PALETTE = ("#1f4e79", "#f4a300", "#2e8b57", "#c0392b", "#8e44ad", "#17becf", "#7f6000")


def plot_basin_map(bm, *, title: str | None = None, degrees: bool = True,
                   index2: int = 0, units=None) -> Figure:
    """Basin map in the style of the paper: categorical colour per final state over the design
    parameter (x) × initial compression (y), with the heights of the quasi-static analysis
    overlaid as the paper draws them: the second stable state's height over the design parameter
    as a red dashed line (bistable designs), the saddle's as a black dotted one.

    **Arguments:** `bm`, a `kresling_jax.basins.BasinMap`; `title`; `degrees` (default True)
    draws ``delta0`` in degrees (radians otherwise); `index2` selects the slice of a second
    design axis (default 0); `units`, a `kresling_jax.units.Units` for the initial module
    height (and ``R0``) in mm (default: in stress-free heights).
    **Returns:** the Figure. Colours: grey = undecided or failed (label -1; in the colour bar
    only when the map has such cells); one module: blue =
    other stable state (0), amber = deployed (1); chains: one colour per number deployed.
    A line outside the compression range is left out (and from the legend).
    """
    labels = np.asarray(bm.labels)[:, index2, :]  # (K, M)
    x = np.asarray(bm.values, float)
    if bm.param == "delta0" and degrees:
        x = np.degrees(x)
    cl = scale("length", units)
    if bm.param == "R0":
        x = x * cl
    # Only R0 and the heights take physical units; the kick stays in rad per time unit.
    xlabel = {"delta0": axis_label("$\\delta_0$", "degrees" if degrees else "angle"),
              "R0": unit_label("$R_0$", "length", units),
              "r_k": axis_label("$r_k = k_b/k_a$", "dimensionless"),
              "damping": axis_label("damping scale", "dimensionless"),
              "omega2": axis_label("top-panel kick $\\omega_2(0)$", "angular_rate")}[bm.param]
    y = np.asarray(bm.compressions, float) * cl
    N = bm.num_modules
    # Grey only where the map has undecided cells (and then in the colour bar too).
    low = -1 if np.any(labels < 0) else 0
    colors = [_UNDECIDED] * (low < 0) + [_PALETTE[k % len(_PALETTE)] for k in range(N + 1)]
    cmap = ListedColormap(colors)
    norm = BoundaryNorm(np.arange(low - 0.5, N + 1.5), cmap.N)

    def edges(v):
        if v.size == 1:
            return np.array([v[0] - 0.5, v[0] + 0.5])
        mid = 0.5 * (v[1:] + v[:-1])
        return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])

    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    mesh = ax.pcolormesh(edges(x), edges(y), labels.T, cmap=cmap, norm=norm, shading="flat")
    region = np.asarray(bm.region)[:, index2]
    bistable = region > 1
    y_lo, y_hi = edges(y)[0], edges(y)[-1]
    shown = False
    for field, style in (("other_height", dict(color="#d62728", lw=1.6, ls="--",
                                                label="second stable state")),
                         ("saddle_height", dict(color="k", lw=1.2, ls=":", path_effects=HALO,
                                                 label="saddle"))):
        line = np.where(bistable, np.asarray(getattr(bm, field))[:, index2], np.nan) * cl
        if np.any((line >= y_lo) & (line <= y_hi)):
            ax.plot(x, line, **style)
            shown = True
    if shown:
        ax.legend(loc="upper left", fontsize="small", framealpha=0.8)
    ax.set_xlim(edges(x)[0], edges(x)[-1])
    ax.set_ylim(y_lo, y_hi)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(unit_label("initial height $p_3(0)$" if N == 1 else
                             "initial height of each module", "length", units))
    ticks = np.arange(low, N + 1)
    cbar = fig.colorbar(mesh, ax=ax, ticks=ticks)
    names = ["undecided"] * (low < 0) + (["other state", "deployed"] if N == 1 else
                                         [f"{k} deployed" for k in range(N + 1)])
    cbar.ax.set_yticklabels(names)
    if title:
        ax.set_title(title)
    return fig
