"""Figures of the frequency response to base motion (`kresling_jax.response`)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .._format import axis_label
from ._units import label as unit_label
from ._units import scale


def plot_response(transmissibility, nonlinear=None, *, title: str | None = None,
                  label: str = "linear", fig: Figure | None = None, units=None) -> Figure:
    """Transmissibility ``|T(Ω)|`` (log-log) and its phase against the angular frequency ``Ω``,
    with the natural frequencies of the excited modes (dotted) and ``|T| = 1`` (grey).

    **Arguments:**

    - `transmissibility`: a `kresling_jax.response.Transmissibility`.
    - `nonlinear`: a `kresling_jax.response.NonlinearResponse` (optional): its amplitude ratio
      (first harmonic) is drawn as markers, one series per base amplitude.
    - `title`, `label` (legend entry of the linear curve); `fig`: draw into this figure.
    - `units`: a `kresling_jax.units.Units` for frequencies in Hz, ``Ω/(2π) · √(k_a/m)``
      (default: angular, nondimensional).

    **Returns:** the `matplotlib.figure.Figure`.
    """
    tr = transmissibility
    fig = Figure(figsize=(7.5, 5.5)) if fig is None else fig
    ax, axp = fig.subplots(2, 1, sharex=True, gridspec_kw=dict(height_ratios=(3, 1.2)))
    cf = scale("frequency", units)
    w = np.asarray(tr.frequencies) * cf
    T = np.asarray(tr.transmissibility)
    ax.loglog(w, T, color="C0", label=label)
    axp.semilogx(w, np.degrees(np.unwrap(np.asarray(tr.phase))), color="C0")
    ax.axhline(1.0, color="0.6", lw=0.8)
    lo, hi = w.min(), w.max()
    for k, f in enumerate(f * cf for f in tr.excited_frequencies() if lo <= f * cf <= hi):
        for a in (ax, axp):
            a.axvline(f, color="0.4", ls=":", lw=0.9,
                      label=("natural frequencies" if k == 0 and a is ax else None))
    if nonlinear is not None:
        wn = np.asarray(nonlinear.frequencies) * cf
        ratio = np.asarray(nonlinear.amplitude_ratio)
        ok = np.asarray(nonlinear.ok)
        for i, amp in enumerate(np.asarray(nonlinear.amplitudes)):
            sel = ok[i]
            amp = f"{amp * scale('length', units):.3g}" + (" mm" if units is not None else "")
            ax.loglog(wn[sel], ratio[i][sel], "o", ms=4, mfc="none", color=f"C{i + 1}",
                      label=f"simulated, amplitude {amp} ({nonlinear.sweep})")
    ax.set_ylabel(axis_label(f"|T|, {tr.direction.replace('_', '-')}: top panel / base",
                             "dimensionless"))
    axp.set_ylabel(axis_label("phase", "degrees"))
    axp.set_xlabel(unit_label("angular frequency Ω", "frequency", None) if units is None
                   else unit_label("frequency Ω/2π", "frequency", units))
    for a in (ax, axp):
        a.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small", frameon=False)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return fig
