"""Matplotlib figures, and a 3D view to turn in a browser. Every `plot_*` function returns the
`matplotlib.figure.Figure` it drew, so that notebooks can compose and save them; none calls
`plt.show()`. `view_figure` returns a plotly figure and `write_view` a self-contained HTML file
(both need ``pip install 'kresling_jax[view]'``)."""

from ._basins import plot_basin_map as plot_basin_map
from ._chain3d import ChainArtists as ChainArtists
from ._chain3d import animate as animate
from ._chain3d import chain_poses as chain_poses
from ._chain3d import draw_chain as draw_chain
from ._chain3d import plot_chain as plot_chain
from ._chain3d import plot_snapshots as plot_snapshots
from ._chain3d import solution_poses as solution_poses
from ._chain3d import truss_strains as truss_strains
from ._compression import plot_compression as plot_compression
from ._continuation import plot_equilibrium_diagram as plot_equilibrium_diagram
from ._dynamics import cumulative_twist as cumulative_twist
from ._dynamics import draw_energy as draw_energy
from ._dynamics import draw_heights as draw_heights
from ._dynamics import draw_lateral as draw_lateral
from ._dynamics import draw_tilts as draw_tilts
from ._dynamics import draw_twists as draw_twists
from ._dynamics import plot_time_series as plot_time_series
from ._paper import plot_deployment as plot_deployment
from ._paper import plot_energy_curves as plot_energy_curves
from ._paper import plot_modal_branches as plot_modal_branches
from ._paper import plot_panel_motion as plot_panel_motion
from ._paper import tile_figures as tile_figures
from ._reliability import plot_probability_map as plot_probability_map
from ._reliability import plot_reliability as plot_reliability
from ._response import plot_response as plot_response
from ._statics import plot_compaction as plot_compaction
from ._statics import plot_energy_vs_design as plot_energy_vs_design
from ._statics import plot_landscape as plot_landscape
from ._statics import plot_modal as plot_modal
from ._statics import plot_strains as plot_strains
from ._view import require_plotly as require_plotly
from ._view import view_figure as view_figure
from ._view import view_html as view_html
from ._view import write_view as write_view
