"""Deployment-probability figures: the samples of one structure by outcome
(`plot_reliability`), and a probability map beside the deterministic basin map
(`plot_probability_map`) (docs/model.md, "Deployment probability")."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from .._format import axis_label
from ..scenes import OUTCOMES
from ._units import label as unit_label
from ._units import scale

_DEPLOYED, _FAILED, _UNDECIDED = "#f4a300", "#1f4e79", "#9e9e9e"
CONTOURS = (0.5, 0.9, 0.99)


_QUANTITIES = ("delta0", "compression", "R0", "r_k", "weakest_truss", "kick_v3")


def _quantity(res, name: str | None, units=None):
    """A sampled quantity ``(values, axis label)``: `name` (one of `_QUANTITIES`), or the
    scattered one that best tells the deployed samples from the others (largest difference of
    the two groups' means over its standard deviation). Lengths and velocities in the units
    of `units` (a `kresling_jax.units.Units`) where given."""
    s = res.samples
    mm, speed = scale("length", units), scale("velocity", units)
    candidates = dict(
        delta0=(np.degrees(s.delta0[:, 0]), axis_label("$\\delta_0$ of the bottom module",
                                                        "degrees")),
        compression=(s.compression * mm,
                     unit_label("initial height $p_3(0)$", "length", units)),
        R0=(s.R0 * mm, unit_label("$R_0$", "length", units)),
        r_k=(s.r_k[:, 0], axis_label("$r_k$ of the bottom module", "dimensionless")),
        weakest_truss=(s.factors[:, :2].min(axis=(1, 2, 3)),
                       axis_label("weakest truss stiffness factor", "dimensionless")),
        kick_v3=(s.velocity[:, 2] * speed,
                 unit_label("top-panel kick $v_3(0)$", "velocity", units)))
    if name is not None:
        if name not in candidates:
            raise ValueError(f"quantity must be one of {_QUANTITIES}, got {name!r}")
        return candidates[name]
    dep = np.asarray(res.deployed)

    def score(v):
        if np.ptp(v) == 0:  # not scattered (its std is round-off of the mean, not zero)
            return -1.0
        sd = np.std(v)
        if dep.all() or not dep.any():
            return sd / max(abs(np.mean(v)), 1e-12)
        return abs(v[dep].mean() - v[~dep].mean()) / sd

    best = max(candidates, key=lambda k: score(candidates[k][0]))
    return candidates[best]


def plot_reliability(res, *, quantity: str | None = None, title: str | None = None,
                     units=None) -> Figure:
    """The samples of a `kresling_jax.reliability.Reliability` by outcome: a stacked histogram
    over one sampled quantity (deployed amber, not deployed blue, undecided grey), with the
    probability and its 95 % interval in the title.

    **Arguments:** `res`; `quantity`: ``"delta0"`` (degrees), ``"compression"``, ``"R0"``,
    ``"r_k"``, ``"weakest_truss"`` or ``"kick_v3"`` (default: the scattered one that best
    separates the deployed samples from the others); `title` (default: the probability and
    interval); `units`, a `kresling_jax.units.Units` for heights, ``R0`` and the kick in mm
    and mm/s (default None: nondimensional).
    **Returns:** the Figure.
    """
    values, xlabel = _quantity(res, quantity, units)
    undecided = np.asarray(res.outcomes)[:, 0] == OUTCOMES.index("undecided")
    deployed = np.asarray(res.deployed) & ~undecided
    failed = ~deployed & ~undecided
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    bins = np.histogram_bin_edges(values, bins=min(60, max(10, values.size // 20)))
    ax.hist([values[deployed], values[failed], values[undecided]], bins=bins, stacked=True,
            color=[_DEPLOYED, _FAILED, _UNDECIDED],
            label=["deployed", "not deployed", "undecided"])
    ax.set_xlabel(xlabel)
    ax.set_ylabel(axis_label("samples", "dimensionless"))
    ax.legend(fontsize="small")
    lo, hi = res.ci95
    ax.set_title(title or f"P(deploy) = {res.probability:.3f}, 95 % [{lo:.3f}, {hi:.3f}], "
                 f"{res.num_samples} samples ({res.model} model)")
    return fig


def plot_probability_map(pm, basin=None, *, title: str | None = None, units=None) -> Figure:
    """A probability map (`kresling_jax.reliability.probability_map`): P(deploy) over the
    design parameter × initial compression, with contour lines at 0.5, 0.9 and 0.99, beside
    the deterministic basin map `basin` (a `kresling_jax.basins.BasinMap`) where given.

    **Arguments:** `pm`; `basin` (optional); `title`; `units`, a `kresling_jax.units.Units`
    for the heights and ``R0`` in mm (default None: nondimensional).
    **Returns:** the Figure.
    """
    mm = scale("length", units)
    xscale = {"delta0": 180.0 / np.pi, "R0": mm}.get(pm.param, 1.0)
    x = np.asarray(pm.values, float) * xscale
    xlabel = {"delta0": axis_label("$\\delta_0$", "degrees"),
              "R0": unit_label("$R_0$", "length", units)}.get(
        pm.param, axis_label(pm.param, "dimensionless"))
    ylabel = unit_label("initial height $p_3(0)$", "length", units)
    y = np.asarray(pm.compressions, float) * mm
    P = np.asarray(pm.probability, float)  # (K, M)
    fig = Figure(figsize=(12 if basin is not None else 7, 4.5), layout="constrained")
    axes = fig.subplots(1, 2 if basin is not None else 1, squeeze=False)[0]
    ax = axes[-1]
    mesh = ax.pcolormesh(x, y, P.T, cmap="cividis", vmin=0.0, vmax=1.0, shading="nearest")
    if P.shape[0] > 1 and P.shape[1] > 1:
        cs = ax.contour(x, y, P.T, levels=CONTOURS, colors=["w", "#f4a300", "#c0392b"],
                        linewidths=1.2)
        ax.clabel(cs, fmt="%.2f", fontsize="small")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    fig.colorbar(mesh, ax=ax, label=axis_label("P(deploy)", "dimensionless"))
    ax.set_title(title or f"P(deploy), {pm.num_samples} samples per cell")
    if basin is not None:
        lab = np.asarray(basin.labels)[:, 0, :]
        shown = np.where(lab < 0, np.nan, ((lab == basin.num_modules)
                                           & ~np.asarray(basin.inverted)[:, 0, :]).astype(float))
        bx = np.asarray(basin.values, float) * xscale
        axes[0].pcolormesh(bx, np.asarray(basin.compressions, float) * mm, shown.T,
                           cmap=ListedColormap([_FAILED, _DEPLOYED]), vmin=0, vmax=1,
                           shading="nearest")
        axes[0].set_xlabel(xlabel)
        axes[0].set_ylabel(ylabel)
        axes[0].set_title("deterministic map (amber: deployed, blue: not; no scatter)")
    return fig
