"""Figures of a simulated trajectory."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure


def plot_time_series(solution, title: str | None = None, degrees: bool = True) -> Figure:
    """Height ``p3`` and twist ``γ`` of every free panel over time.

    **Arguments:** `solution`, a `kresling_jax.Solution` (one run, not a batch); `title`;
    `degrees` (default True) draws twists in degrees, else radians.
    **Returns:** the Figure (two stacked axes).
    """
    ts = np.asarray(solution.ts)
    p3 = np.asarray(solution.positions[..., 2])
    gamma = np.asarray(solution.euler[..., 0])
    if degrees:
        gamma = np.degrees(gamma)
    fig = Figure(figsize=(7, 5), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for j in range(p3.shape[1]):
        ax1.plot(ts, p3[:, j], label=f"panel {j + 1}")
        ax2.plot(ts, gamma[:, j], label=f"panel {j + 1}")
    ax1.set_ylabel("height $p_3$")
    ax2.set_ylabel("twist $\\gamma$ " + ("(deg)" if degrees else "(rad)"))
    ax2.set_xlabel("time $t$")
    ax1.legend(loc="best", fontsize="small", ncol=2)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig
