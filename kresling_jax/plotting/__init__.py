"""Matplotlib figures. Every function returns the `matplotlib.figure.Figure` it drew, so that
notebooks can compose and save them; none calls `plt.show()`."""

from ._dynamics import plot_time_series as plot_time_series
