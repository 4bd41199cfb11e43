"""Figures of the quasi-static and modal analysis (docs/model.md, "The paper's scenes",
scenes 1, 2 and 7).

Every function returns a `matplotlib.figure.Figure` (no pyplot state). Twists and ``δ0`` are
drawn in degrees.
"""

from __future__ import annotations

import numpy as np
from matplotlib import patheffects
from matplotlib.figure import Figure

from .._format import axis_label
from ..statics import REGION_NAMES, energy_landscape, energy_path
from ._units import label as unit_label
from ._units import scale

_REGION_COLOURS = ("#dddddd", "#fde0c5", "#c6e2f5", "#d4f0c0")


def _design_axis(values, param: str, units=None):
    values = np.asarray(values)
    if param == "delta0":
        return np.degrees(values), axis_label(r"$\delta_0$", "degrees")
    return values * scale("length", units), unit_label("$R_0$", "length", units)


# A dark line with a white rim: visible on the light and on the dark end of a colour map.
HALO = [patheffects.withStroke(linewidth=3.0, foreground="white")]


def _level_colorbar(fig, cs, ax, label: str, max_ticks: int = 7):
    """A colour bar of filled contours whose ticks are at most `max_ticks` of the levels,
    evenly spread along the bar, each label (two significant digits) distinct from its
    neighbours: quantile levels crowd near the minimum, and every level at three decimals
    repeated ``0.000`` there."""
    cbar = fig.colorbar(cs, ax=ax, label=label)
    levels = np.asarray(cs.levels, float)
    biggest = float(np.max(np.abs(levels))) or 1.0
    ticks, labels = [], []
    for k in np.unique(np.round(np.linspace(0, len(levels) - 1, max_ticks)).astype(int)):
        v = float(levels[k])
        text = "0" if abs(v) < 1e-9 * biggest else f"{v:.2g}"
        if labels and text == labels[-1]:
            continue
        ticks.append(v)
        labels.append(text)
    cbar.set_ticks(ticks, labels=labels)
    return cbar


def plot_landscape(mod, heights=None, twists=None, *, path_heights=None) -> Figure:
    """Energy contour over ``(p3, γ)`` (``γ = φ - χ δ0``, degrees) with the minimum-energy path.

    **Arguments:** `mod`, a `KreslingModule`; `heights` ``(H,)`` and relative twists `twists`
    ``(T,)`` in radians (defaults: ``p3 ∈ [0, 1.6]``, ``γ ∈ [-δ0 - 60°, 90°]``); `path_heights`
    where the path is drawn (default: `heights`).
    """
    d0 = float(mod.chirality * mod.delta0)
    if heights is None:
        heights = np.linspace(0.0, 1.6, 121)
    if twists is None:
        twists = d0 + np.radians(np.linspace(-abs(np.degrees(d0)) - 60.0, 90.0, 151))
    heights, twists = np.asarray(heights), np.asarray(twists)
    E = np.asarray(energy_landscape(mod, heights, twists))
    path = energy_path(mod, heights if path_heights is None else np.asarray(path_heights))
    fig = Figure(figsize=(6.5, 4.5), layout="constrained")
    ax = fig.subplots()
    levels = np.quantile(E, np.linspace(0.0, 0.9, 30))
    cs = ax.contourf(heights, np.degrees(twists - d0), E.T, levels=np.unique(levels),
                     cmap="viridis", extend="max")
    _level_colorbar(fig, cs, ax, axis_label("strain energy $U$", "energy"))
    ax.plot(np.asarray(path.height), np.degrees(np.asarray(path.gamma)), "w-", lw=2,
            label=r"minimum-energy path $\gamma^*(p_3)$")
    ax.set_xlabel(axis_label("height $p_3$", "length"))
    ax.set_ylabel(axis_label(r"twist $\gamma$", "degrees"))
    ax.set_title(rf"$n={mod.n}$, $R_0={float(mod.R0):.3g}$, $\delta_0={np.degrees(d0):.1f}°$")
    ax.legend(loc="upper right", fontsize="small")
    return fig


def plot_strains(path) -> Figure:
    """Vertical and diagonal truss strains ``Δa/a0``, ``Δb/b0`` along a `PathPoint` path."""
    h = np.asarray(path.height)
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.subplots()
    ax.plot(h, np.asarray(path.strain_vertical), label=r"vertical $\Delta a/a_0$")
    ax.plot(h, np.asarray(path.strain_diagonal), label=r"diagonal $\Delta b/b_0$")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel(axis_label("height $p_3$", "length"))
    ax.set_ylabel(axis_label("truss strain", "dimensionless"))
    ax.legend()
    ax.grid(alpha=0.3)
    return fig


def _region_spans(x, region):
    """``(start, stop, region)`` index spans of equal region along a sweep, and whether each is
    wide enough (2 % of the axis) to carry a label: a sliver such as the single degenerate
    design at the III/IV merger point is shaded but not named."""
    region = np.asarray(region)
    edges = np.concatenate([[0], np.nonzero(np.diff(region))[0] + 1, [len(x)]])
    mids = np.concatenate([[x[0]], 0.5 * (x[1:] + x[:-1]), [x[-1]]])
    span = abs(x[-1] - x[0]) or 1.0
    return [(a, b, int(region[a]), abs(mids[b] - mids[a]) >= 0.02 * span)
            for a, b in zip(edges[:-1], edges[1:])]


def _shade_regions(ax, x, region):
    edges = np.concatenate([[x[0]], 0.5 * (x[1:] + x[:-1]), [x[-1]]])
    for a, b, r, wide in _region_spans(x, region):
        ax.axvspan(edges[a], edges[b], color=_REGION_COLOURS[r - 1], alpha=0.5, lw=0)
        if wide:
            ax.text(0.5 * (edges[a] + edges[b]), 0.98, REGION_NAMES[r - 1],
                    transform=ax.get_xaxis_transform(), ha="center", va="top")


def plot_energy_vs_design(values, heights, energies, states, param: str = "delta0",
                          boundaries=None, *, units=None) -> Figure:
    """Energy along the path ``E(p3)`` over a design sweep (contour), with the stable branches
    and the regions I-IV labelled.

    **Arguments:** `values` ``(B,)`` (radians for ``delta0``), `heights` ``(H,)``, `energies`
    ``(B, H)`` (`kresling_jax.statics.energy_map`), `states` (a batched `StableStates`),
    `param`, optional `boundaries` (`RegionBoundaries`) drawn as dashed lines; `units`, a
    `kresling_jax.units.Units` for heights in mm and energies in mJ (default: nondimensional).
    """
    x, label = _design_axis(values, param, units)
    cl, ce = scale("length", units), scale("energy", units)
    E = np.asarray(energies) * ce
    heights = np.asarray(heights) * cl
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    levels = np.unique(np.quantile(E, np.linspace(0.0, 0.95, 30)))
    cs = ax.contourf(x, np.asarray(heights), E.T, levels=levels, cmap="magma_r", extend="max")
    _level_colorbar(fig, cs, ax, unit_label(r"energy on the path $E(p_3)$", "energy", units))
    ax.plot(x, np.asarray(states.extended_height) * cl, "b-", lw=2, label="stress-free state")
    other = np.where(np.asarray(states.has_other), np.asarray(states.other_height), np.nan) * cl
    ax.plot(x, other, "c-", lw=2, label="other stable state")
    saddle = np.where(np.asarray(states.has_other), np.asarray(states.saddle_height),
                      np.nan) * cl
    ax.plot(x, saddle, "k--", lw=1.4, path_effects=HALO, label="saddle")
    if boundaries is not None:
        bx, _ = _design_axis(boundaries.value, param, units)
        for b in np.atleast_1d(bx):
            ax.axvline(b, color="k", ls=":", lw=1)
    for a, b, r, wide in _region_spans(x, states.region):
        if not wide:
            continue
        ax.text(0.5 * (x[a] + x[b - 1]), 0.97, REGION_NAMES[r - 1],
                transform=ax.get_xaxis_transform(), ha="center", va="top", weight="bold",
                bbox=dict(boxstyle="round", fc="white", alpha=0.8, lw=0))
    ax.set_xlabel(label)
    ax.set_ylabel(unit_label("height $p_3$", "length", units))
    ax.legend(loc="lower left", fontsize="small")
    return fig


def plot_compaction(values, states, param: str = "delta0", *, units=None) -> Figure:
    """Compaction ratio ``η = h_c/h_d`` over a design sweep (bistable designs only), regions
    shaded (`units`: ``R0`` in mm on the axis of an ``R0`` sweep)."""
    x, label = _design_axis(values, param, units)
    eta = np.where(np.asarray(states.has_other), np.asarray(states.compaction_ratio), np.nan)
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.subplots()
    _shade_regions(ax, x, states.region)
    ax.plot(x, eta, "k.-")
    ax.set_xlabel(label)
    ax.set_ylabel(axis_label(r"compaction ratio $\eta = h_c/h_d$", "dimensionless"))
    ax.set_ylim(-0.02, 1.05)
    return fig


def plot_modal(sweep, param: str = "delta0", states=None, *, units=None) -> Figure:
    """Lowest axial and off-axis frequencies over a design sweep on both stable branches
    (a `kresling_jax.modes.ModalSweep`; docs/model.md, "The paper's scenes", scene 7). Regions
    shaded if `states`; `units` (a `kresling_jax.units.Units`): frequencies in Hz. Where a
    branch's state is unstable (`stable_A`/`stable_B` False: the flat state of region II
    tilts), its axial frequency is drawn dotted and thin (its off-axis one is NaN there). The
    legend sits to the right of the axes, clear of the region names."""
    x, label = _design_axis(sweep.values, param, units)
    cf = scale("frequency", units)
    fig = Figure(figsize=(8.2, 4.5), layout="constrained")
    ax = fig.subplots()
    if states is not None:
        _shade_regions(ax, x, states.region)
    for branch, colour, name in (("A", "b", "A (stress-free)"), ("B", "r", "B (other state)")):
        axial = np.asarray(getattr(sweep, f"axial_{branch}")) * cf
        stable = np.asarray(getattr(sweep, f"stable_{branch}"), bool)
        unstable = np.asarray(getattr(sweep, f"valid_{branch}"), bool) & ~stable
        ax.plot(x, np.where(stable, axial, np.nan), f"{colour}-", label=f"{name}, axial")
        ax.plot(x, np.asarray(getattr(sweep, f"off_axis_{branch}")) * cf, f"{colour}--",
                label=f"{branch}, off-axis")
        if np.any(unstable):
            ax.plot(x, np.where(unstable, axial, np.nan), f"{colour}:", lw=1.2,
                    label=f"{branch}, axial: {branch} unstable (tilts)")
    ax.set_xlabel(label)
    ax.set_ylabel(unit_label(r"angular natural frequency $\omega$", "frequency", units)
                  if units is None else unit_label("natural frequency", "frequency", units))
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    ax.grid(alpha=0.3)
    return fig
