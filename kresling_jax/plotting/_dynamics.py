"""Figures of a simulated trajectory.

Twist labels follow docs/model.md, "Conventions": ``γ_j`` is the **absolute** twist of panel
``j`` (its first 3-2-1 Euler angle, unwrapped along time, so it accumulates the twists of every
module below it), ``φ_j`` the **relative** twist of module ``j`` (upper panel relative to lower).
Tilts ``β``, ``α`` are the second and third Euler angles of a panel.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .._format import axis_label
from ._units import label, relabel, scale

TIME_LABEL = axis_label("time $t$", "time")
_LEGEND = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
               fontsize="small", frameon=False)


def _angle(values, degrees: bool):
    values = np.asarray(values)
    return np.degrees(values) if degrees else values


def _unit(degrees: bool) -> str:
    return "degrees" if degrees else "angle"


def cumulative_twist(solution) -> np.ndarray:
    """Absolute twist ``γ_j`` of every free panel, ``(T, N)`` radians, unwrapped along time
    **and** across the chain: panel ``j`` starts at the sum of the relative twists of the
    modules below it (a full-model solution's Euler angle starts in ``(-π, π]``; it is shifted
    by the multiple of ``2π`` that makes it so; the axial model's twist already is)."""
    g = np.array(np.asarray(solution.euler)[..., 0], dtype=float)
    if solution.model == "full":
        target = np.cumsum(np.asarray(solution.module_twists)[0].astype(float))
        g = g + 2.0 * np.pi * np.round((target - g[0]) / (2.0 * np.pi))
    return g


def _panel_index(solution, panel: int) -> int:
    N = np.shape(solution.positions)[1]
    j = panel if panel >= 0 else N + panel
    if not 0 <= j < N:
        raise ValueError(f"panel must be in [-{N}, {N - 1}] (0 = lowest free panel), got {panel}")
    return j


def _columns(values, panels):
    idx = range(values.shape[1]) if panels is None else [p % values.shape[1] for p in panels]
    return list(idx)


def draw_heights(ax, solution, *, which: str = "panel", panels=None,
                 legend: bool = True) -> None:
    """Draw the height ``p3`` of the free panels (`which="panel"`, absolute, above the base) or
    every module's own height (`which="module"`) against time on `ax`; `panels` (0-based, -1 =
    top) selects some of them (default all)."""
    ts = np.asarray(solution.ts)
    if which == "panel":
        values, name = np.asarray(solution.positions)[..., 2], "panel"
        label = axis_label("height $p_3$", "length")
    elif which == "module":
        values, name = np.asarray(solution.module_heights), "module"
        label = axis_label("module height $h_j$", "length")
    else:
        raise ValueError(f"which must be 'panel' or 'module', got {which!r}")
    _draw_columns(ax, ts, values, panels, name, label, legend)


def _draw_columns(ax, ts, values, panels, name: str, label: str, legend: bool) -> None:
    """One curve per selected column of ``values (T, N)`` against ``ts``, labelled ``name j``."""
    for j in _columns(values, panels):
        ax.plot(ts, values[:, j], color=f"C{j}", label=f"{name} {j + 1}")
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)
    if legend:
        ax.legend(**_LEGEND)


def draw_twists(ax, solution, *, which: str = "panel", panels=None, degrees: bool = True,
                legend: bool = True) -> None:
    """Draw the absolute twist ``γ_j`` of the free panels (`which="panel"`, unwrapped,
    cumulative) or the relative twist ``φ_j`` of every module (`which="module"`) against time;
    `panels` as in `draw_heights`."""
    ts = np.asarray(solution.ts)
    if which == "panel":
        values, name = _angle(cumulative_twist(solution), degrees), "panel"
        label = axis_label("absolute twist $\\gamma_j$", _unit(degrees))
    elif which == "module":
        values, name = _angle(solution.module_twists, degrees), "module"
        label = axis_label("relative twist $\\varphi_j$", _unit(degrees))
    else:
        raise ValueError(f"which must be 'panel' or 'module', got {which!r}")
    _draw_columns(ax, ts, values, panels, name, label, legend)


def draw_lateral(ax, solution, *, panel: int = -1, legend: bool = True) -> None:
    """Draw the lateral position ``p1``, ``p2`` of one free panel (default the top one)."""
    j = _panel_index(solution, panel)
    ts = np.asarray(solution.ts)
    p = np.asarray(solution.positions)[:, j, :2]
    ax.plot(ts, p[:, 0], color="C0", label="$p_1$")
    ax.plot(ts, p[:, 1], color="C3", ls="--", label="$p_2$")
    ax.set_ylabel(axis_label(f"panel {j + 1}: $p_1$, $p_2$", "length"))
    ax.grid(alpha=0.3)
    if legend:
        ax.legend(**_LEGEND)


def draw_tilts(ax, solution, *, panel: int = -1, degrees: bool = True,
               legend: bool = True) -> None:
    """Draw the tilts ``β``, ``α`` (second and third Euler angles) of one free panel."""
    j = _panel_index(solution, panel)
    ts = np.asarray(solution.ts)
    e = _angle(np.asarray(solution.euler)[:, j, 1:], degrees)
    ax.plot(ts, e[:, 0], color="C0", label=r"$\beta$")
    ax.plot(ts, e[:, 1], color="C3", ls="--", label=r"$\alpha$")
    ax.set_ylabel(axis_label(f"panel {j + 1}: tilts", _unit(degrees)))
    ax.grid(alpha=0.3)
    if legend:
        ax.legend(**_LEGEND)


def draw_energy(ax, solution) -> None:
    """Draw the total energy (kinetic + strain + contact) against time (log scale where it
    stays positive)."""
    ts = np.asarray(solution.ts)
    E = np.asarray(solution.energy)
    ax.plot(ts, E, color="k")
    if np.all(E > 0):
        ax.set_yscale("log")
    ax.set_ylabel(axis_label("total energy", "energy"))
    ax.grid(alpha=0.3)


def plot_time_series(solution, title: str | None = None, degrees: bool = True, *,
                     units=None) -> Figure:
    """Trajectory of one simulation against time.

    Axial-model solutions: two stacked axes, the height ``p3`` and the absolute twist ``γ_j``
    (unwrapped) of every free panel. Full-model solutions: five stacked axes, those two, then
    the top panel's lateral position ``p1``, ``p2`` and tilts ``β``, ``α``, and the total
    energy. Legends sit to the right of the axes, outside them.

    **Arguments:** `solution`, a `kresling_jax.Solution` (one run, not a batch); `title`;
    `degrees` (default True) draws angles in degrees, else radians; `units`, a
    `kresling_jax.units.Units` for times in s, heights in mm and energies in mJ (default:
    nondimensional).
    **Returns:** the Figure.
    """
    if np.ndim(solution.ts) != 1:
        raise ValueError("plot_time_series needs the Solution of one run, not a batch")
    full = solution.model == "full"
    rows = 5 if full else 2
    fig = Figure(figsize=(7.5, 1.9 * rows + 1.2), layout="constrained")
    axes = fig.subplots(rows, 1, sharex=True)
    draw_heights(axes[0], solution)
    draw_twists(axes[1], solution, degrees=degrees, legend=False)
    if full:
        draw_lateral(axes[2], solution)
        draw_tilts(axes[3], solution, degrees=degrees)
        draw_energy(axes[4], solution)
    if units is not None:  # the same curves, in physical units
        kinds = ["length", None, "length", None, "energy"][:rows]
        for ax, kind in zip(axes, kinds):
            for line in ax.get_lines():
                line.set_xdata(np.asarray(line.get_xdata()) * scale("time", units))
                if kind is not None:
                    line.set_ydata(np.asarray(line.get_ydata()) * scale(kind, units))
            ax.relim()
            ax.autoscale_view()
            if kind is not None:
                ax.set_ylabel(relabel(ax.get_ylabel(), kind, units))
    axes[-1].set_xlabel(label("time $t$", "time", units))
    if title:
        fig.suptitle(title)
    return fig
