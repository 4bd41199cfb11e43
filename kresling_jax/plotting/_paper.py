"""Figures in the layout of the paper's Figs. 5-13 (docs/model.md, "The paper's scenes").

The single-panel figures of `kresling_jax.plotting` are reused as they are: `tile_figures`
renders several of them side by side with panel letters. The figures that have no single-panel
counterpart (energy curves of several designs, deployment histories of several scenes, the top
panel's six coordinates, three modal branches) are drawn here. Every function returns its
`matplotlib.figure.Figure`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .._format import axis_label
from ..statics import REGION_NAMES, energy_path, stable_states
from ._dynamics import TIME_LABEL, draw_heights, draw_lateral, draw_tilts, draw_twists
from ._statics import _shade_regions


def _rgba(fig: Figure, dpi: float) -> np.ndarray:
    canvas = FigureCanvasAgg(fig)
    fig.set_dpi(dpi)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())


def tile_figures(figures, *, ncols: int | None = None, labels=None, dpi: float = 110.0,
                 title: str | None = None) -> Figure:
    """Several figures as the panels of one: each is rendered at `dpi` and placed on a grid of
    `ncols` columns (default: all in one row), with a panel letter (`labels`, default
    ``(a)``, ``(b)``, ...) at its top left.

    **Returns:** the Figure (size chosen so that one panel pixel is one output pixel at `dpi`).
    """
    figures = list(figures)
    if not figures:
        raise ValueError("figures must not be empty")
    ncols = len(figures) if ncols is None else ncols
    if ncols < 1:
        raise ValueError(f"ncols must be >= 1, got {ncols}")
    labels = [f"({chr(97 + k)})" for k in range(len(figures))] if labels is None else labels
    images = [_rgba(f, dpi) for f in figures]
    pad = int(0.25 * dpi)  # a strip above each panel for its letter
    H = max(im.shape[0] for im in images) + pad
    W = max(im.shape[1] for im in images)
    nrows = -(-len(images) // ncols)
    top = 0.35 * dpi if title else 0.0
    total_h = nrows * H + top
    out = Figure(figsize=(ncols * W / dpi, total_h / dpi), dpi=dpi)
    for k, im in enumerate(images):
        r, c = divmod(k, ncols)
        ax = out.add_axes((c / ncols, 1.0 - (top + (r + 1) * H) / total_h,
                           1.0 / ncols, H / total_h))
        canvas = np.full((H, W, 4), 255, np.uint8)
        canvas[pad: pad + im.shape[0], : im.shape[1]] = im
        ax.imshow(canvas, interpolation="none")
        ax.set_axis_off()
        if labels[k]:
            ax.text(0.01, 1.0, labels[k], transform=ax.transAxes, ha="left", va="top",
                    fontsize=12, weight="bold")
    if title:
        out.suptitle(title, y=1.0 - 0.05 * top / total_h, va="top")
    return out


def plot_energy_curves(mods, *, heights=None, states=None, ncols: int = 3) -> Figure:
    """Energy ``E(p3)`` along the minimum-energy path of several designs, one panel each, with
    the stable states (filled) and the saddle (open) of `kresling_jax.statics.stable_states`.

    **Arguments:** `mods`, a sequence of `KreslingModule`; `heights` ``(H,)`` (default
    ``[0, max(1.3, 1.1 × the highest stable state)]``; the energy axis is scaled to the wells
    below ``p3 = 1``); `states`, their `StableStates` (computed
    if omitted); `ncols` panels per row.
    """
    mods = list(mods)
    if states is None:
        states = [stable_states(m) for m in mods]
    nrows = -(-len(mods) // ncols)
    fig = Figure(figsize=(3.3 * ncols, 2.7 * nrows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    for ax, mod, st in zip(axes, mods, states):
        top = max(1.3, 1.1 * float(st.other_height)) if heights is None else None
        h = np.linspace(0.0, top, 161) if heights is None else np.asarray(heights)
        E = np.asarray(energy_path(mod, h).energy)
        ax.plot(h, E, "k-")
        # Scale to the wells: the energy up to p3 = 1 (flat state, saddle) sets the range.
        low = E[h <= 1.0] if np.any(h <= 1.0) else E
        ymax = 1.3 * max(float(np.max(low)), float(st.saddle_energy), 1e-12)
        ax.set_ylim(-0.05 * ymax, ymax)
        stable = [float(st.extended_height)]
        if bool(st.has_other):
            stable.append(float(st.other_height))
            ax.plot([float(st.saddle_height)], [float(st.saddle_energy)], "o", mfc="white",
                    mec="C3", label="saddle")
        e_stable = [float(st.extended_energy), float(st.other_energy)][: len(stable)]
        ax.plot(stable, e_stable, "o", color="C0", label="stable")
        region = REGION_NAMES[int(st.region) - 1]
        ax.set_title(f"$\\delta_0 = {np.degrees(float(mod.delta0)):.0f}°$: region {region}",
                     fontsize=10)
        ax.set_xlabel(axis_label("height $p_3$", "length"))
        ax.set_ylabel(axis_label("energy $E(p_3)$", "energy"))
        ax.grid(alpha=0.3)
    for ax in axes[len(mods):]:
        ax.set_axis_off()
    return fig


def plot_deployment(solutions, titles, *, degrees: bool = True) -> Figure:
    """Deployment histories of several runs side by side (one column each): every module's
    own height (top row) and relative twist ``φ_j`` (bottom row) against time.

    **Arguments:** `solutions`, a sequence of `Solution`; `titles`, one per column.
    """
    solutions = list(solutions)
    k = len(solutions)
    fig = Figure(figsize=(3.6 * k + 1.2, 5.0), layout="constrained")
    axes = fig.subplots(2, k, squeeze=False, sharex="col")
    for c, (sol, name) in enumerate(zip(solutions, titles)):
        last = c == k - 1
        draw_heights(axes[0, c], sol, which="module", legend=last)
        draw_twists(axes[1, c], sol, which="module", degrees=degrees, legend=False)
        axes[0, c].set_title(name, fontsize=10)
        axes[1, c].set_xlabel(TIME_LABEL)
    return fig


def plot_panel_motion(solutions, titles, *, panel: int = -1, degrees: bool = True) -> Figure:
    """The three displacement components ``p1``, ``p2``, ``p3`` and three Euler angles
    ``γ, β, α`` of one free panel (default the top one) against time, one column per run:
    rows ``p3``; ``p1, p2``; absolute twist ``γ``; tilts ``β, α``.

    **Arguments:** `solutions`, a sequence of full-model `Solution`; `titles`, one per column;
    `panel` (0-based, -1 = top).
    """
    solutions = list(solutions)
    k = len(solutions)
    fig = Figure(figsize=(3.6 * k + 0.8, 8.0), layout="constrained")
    axes = fig.subplots(4, k, squeeze=False, sharex="col")
    for c, (sol, name) in enumerate(zip(solutions, titles)):
        last = c == k - 1
        draw_heights(axes[0, c], sol, panels=[panel], legend=False)
        draw_lateral(axes[1, c], sol, panel=panel, legend=last)
        draw_twists(axes[2, c], sol, panels=[panel], degrees=degrees, legend=False)
        draw_tilts(axes[3, c], sol, panel=panel, degrees=degrees, legend=last)
        axes[0, c].set_title(name, fontsize=10)
        axes[-1, c].set_xlabel(TIME_LABEL)
    return fig


def plot_modal_branches(values_deg, freqs_A, freqs_B, *, names=None, states=None) -> Figure:
    """Natural frequencies of a few modes on both stable branches over ``δ0``.

    **Arguments:** `values_deg` ``(B,)``, ``δ0`` in degrees; `freqs_A`, `freqs_B` ``(B, k)``:
    ``k`` frequencies per design on branch A (the stress-free state) and B (the other stable
    state; NaN where it does not exist or is unstable); `names` ``(k,)`` mode names (default
    ``mode 1..k``); `states`, a batched `StableStates` to shade the regions. Later modes are
    drawn thinner on top of earlier ones, so that degenerate pairs stay visible.
    """
    x = np.asarray(values_deg)
    fa, fb = np.asarray(freqs_A), np.asarray(freqs_B)
    names = names or [f"mode {i + 1}" for i in range(fa.shape[1])]
    styles = ["-", "--", ":", "-."]
    fig = Figure(figsize=(8.0, 4.6), layout="constrained")
    ax = fig.subplots()
    if states is not None:
        _shade_regions(ax, x, states.region)
    for i, name in enumerate(names):
        # Later modes drawn thinner on top, so that coinciding (degenerate) curves stay visible.
        style = dict(ls=styles[i % len(styles)], lw=max(3.0 - 0.9 * i, 1.0),
                     alpha=1.0 if i == 0 else 0.8)
        ax.plot(x, fa[:, i], color="C0", label=f"A: {name}", **style)
        ax.plot(x, fb[:, i], color="C3", label=f"B: {name}", **style)
    ax.set_xlabel(r"$\delta_0$ (deg)")
    ax.set_ylabel(axis_label(r"angular natural frequency $\omega$", "frequency"))
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    return fig
