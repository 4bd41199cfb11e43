"""Matplotlib figures. Every function returns the `matplotlib.figure.Figure` it drew, so that
notebooks can compose and save them; none calls `plt.show()`."""

from ._dynamics import plot_time_series as plot_time_series
from ._statics import plot_compaction as plot_compaction
from ._statics import plot_energy_vs_design as plot_energy_vs_design
from ._statics import plot_landscape as plot_landscape
from ._statics import plot_modal as plot_modal
from ._statics import plot_strains as plot_strains
from ._basins import plot_basin_map as plot_basin_map
from ._chain3d import ChainArtists as ChainArtists
from ._chain3d import animate as animate
from ._chain3d import chain_poses as chain_poses
from ._chain3d import draw_chain as draw_chain
from ._chain3d import plot_chain as plot_chain
from ._chain3d import plot_snapshots as plot_snapshots
from ._chain3d import solution_poses as solution_poses
from ._chain3d import truss_strains as truss_strains
