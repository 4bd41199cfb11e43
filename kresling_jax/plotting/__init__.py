"""Matplotlib figures. Every function returns the `matplotlib.figure.Figure` it drew, so that
notebooks can compose and save them; none calls `plt.show()`."""

from ._dynamics import plot_time_series as plot_time_series
from ._statics import plot_compaction as plot_compaction
from ._statics import plot_energy_vs_design as plot_energy_vs_design
from ._statics import plot_landscape as plot_landscape
from ._statics import plot_modal as plot_modal
from ._statics import plot_strains as plot_strains
from ._basins import plot_basin_map as plot_basin_map
