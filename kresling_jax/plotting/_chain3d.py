"""3D drawings of a chain: panels as polygons, trusses coloured by strain; snapshot strips and
animations of a trajectory.

Strain is ``ΔL/L0 = L/L0 - 1`` of every truss (vertical ``a``, diagonal ``b``), drawn with a
diverging colormap centred at 0 (default `STRAIN_CMAP`: blue compressed, grey unstrained, red
stretched). Drawings use `matplotlib.figure.Figure` (no pyplot state).

A **pose** of the chain is any form that `chain_poses` reads: panel centres and rotations, a
full or axial state, or generalized coordinates.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Colormap, LinearSegmentedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator, NullFormatter
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

from .._format import axis_label
from .._poses import chain_geometry as _geometry
from .._poses import chain_poses, solution_poses

_PANEL_COLOUR = "#c8b98a"
STRAIN_LABEL = axis_label(r"truss strain $\Delta L/L_0$", "dimensionless")
# Diverging blue (compressed) - grey (unstrained) - red (stretched): a grey centre keeps
# unstrained trusses visible on a white background, unlike "coolwarm" or "RdBu". An odd number
# of entries puts round-off strains (±1e-16) in the one central, exactly grey entry.
STRAIN_CMAP = LinearSegmentedColormap.from_list(
    "kresling_strain", ["#08306b", "#2171b5", "#7f7f7f", "#cb181d", "#67000d"], N=255)


def _cmap(cmap) -> Colormap:
    if cmap is None:
        return STRAIN_CMAP
    return cmap if isinstance(cmap, Colormap) else colormaps[cmap]


class ChainArtists(NamedTuple):
    """What `draw_chain` drew: `panels` (one polygon per panel, ``N+1``), `trusses` (``2nN``
    segments: all verticals, module by module, then all diagonals), `strains` ``(2nN,)`` in the
    same order, and `mappable` (norm and colormap, for a colorbar)."""

    panels: Poly3DCollection
    trusses: Line3DCollection
    strains: np.ndarray
    mappable: ScalarMappable


def truss_strains(chain, pose) -> np.ndarray:
    """Strains ``ΔL/L0`` ``(2nN,)`` of every truss (verticals first, as `draw_chain` orders
    them) at a pose."""
    return _geometry(chain, *chain_poses(chain, pose))[2]


def _norm(strain_limit, strains) -> Normalize:
    lim = float(np.max(np.abs(strains))) if strain_limit is None else float(strain_limit)
    lim = lim if lim > 1e-12 else 1e-3
    return Normalize(vmin=-lim, vmax=lim)


def _set_limits(ax, chain, zmax):
    r = 1.1 * float(chain.R0)
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_zlim(0.0, zmax)
    ax.set_box_aspect((2 * r, 2 * r, zmax))
    ax.set_xlabel(axis_label("$x$", "length"))
    ax.set_ylabel(axis_label("$y$", "length"))
    ax.set_zlabel(axis_label("$z$", "length"))
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(3))


def draw_chain(
    ax,
    chain,
    pose,
    *,
    cmap=None,
    strain_limit: float | None = None,
    colorbar: bool = False,
    panel_color: str = _PANEL_COLOUR,
    panel_alpha: float = 0.55,
    linewidth: float = 2.0,
    limits: bool = True,
    zmax: float | None = None,
) -> ChainArtists:
    """Draw a chain on a 3D axes (``projection="3d"``).

    **Arguments:**

    - `ax`: a 3D `Axes`.
    - `chain`: the `Chain`.
    - `pose`: any pose form of the module docstring (a state, coordinates, or poses).
    - `cmap`: diverging colormap (name or `Colormap`) of the truss strain, centred at 0
      (default `STRAIN_CMAP`: blue compressed, grey unstrained, red stretched).
    - `strain_limit`: strain at the ends of the colour scale (default: the largest ``|strain|``
      of this pose; pass one value to compare drawings).
    - `colorbar`: add a colorbar of the strain to the axes' figure.
    - `panel_color`, `panel_alpha`, `linewidth`: styling.
    - `limits`: set the axis limits and an equal aspect (default True); `zmax` the top of the
      box (default: the highest node plus a margin).

    **Returns:** a `ChainArtists`.
    """
    p, R = chain_poses(chain, pose)
    nodes, segments, strains = _geometry(chain, p, R)
    norm = _norm(strain_limit, strains)
    cm = _cmap(cmap)
    panels = Poly3DCollection(list(nodes), facecolors=panel_color, edgecolors="k",
                              linewidths=0.6, alpha=panel_alpha)
    trusses = Line3DCollection(list(segments), colors=cm(norm(strains)), linewidths=linewidth)
    ax.add_collection3d(panels)
    ax.add_collection3d(trusses)
    mappable = ScalarMappable(norm=norm, cmap=cm)
    mappable.set_array(strains)
    if limits:
        top = float(np.max(nodes[..., 2])) if zmax is None else float(zmax)
        _set_limits(ax, chain, max(top * 1.05, 0.1) if zmax is None else top)
    if colorbar:
        ax.get_figure().colorbar(mappable, ax=ax, shrink=0.6, pad=0.15,
                                 label=STRAIN_LABEL)
    return ChainArtists(panels, trusses, strains, mappable)


def plot_chain(chain, pose, *, title: str | None = None, elev: float = 18.0,
               azim: float = -60.0, figsize=(5, 5), **kwargs) -> Figure:
    """A Figure with one 3D drawing of `chain` at `pose` and a strain colorbar. Keyword
    arguments go to `draw_chain`."""
    fig = Figure(figsize=figsize, layout="constrained")
    ax = fig.add_subplot(projection="3d")
    ax.view_init(elev=elev, azim=azim)
    kwargs.setdefault("colorbar", True)
    draw_chain(ax, chain, pose, **kwargs)
    if title:
        ax.set_title(title)
    return fig


def _indices(ts, times):
    ts = np.asarray(ts)
    return [int(np.argmin(np.abs(ts - t))) for t in np.atleast_1d(times)]


def _trajectory_limits(solution, chain, indices):
    strains, tops = [], []
    for k in indices:
        nodes, _, s = _geometry(chain, *solution_poses(solution, k))
        strains.append(s)
        tops.append(float(np.max(nodes[..., 2])))
    return float(np.max(np.abs(strains))), max(max(tops) * 1.05, 0.1)


def plot_snapshots(solution, chain, times, *, title: str | None = None, cmap=None,
                   strain_limit: float | None = None, elev: float = 18.0, azim: float = -60.0,
                   panel_size: float = 2.6) -> Figure:
    """A strip of 3D snapshots of a trajectory at the saved times nearest to `times`, one
    shared strain colour scale (default: the largest ``|strain|`` over the snapshots).

    **Arguments:** `solution` (one run of `kresling_jax.simulate`, full or axial model), `chain`,
    `times` (a sequence), `title`, `cmap`, `strain_limit`, the view (`elev`, `azim`, degrees)
    and `panel_size` (inches per snapshot).
    """
    idx = _indices(solution.ts, times)
    lim, zmax = _trajectory_limits(solution, chain, idx)
    if strain_limit is not None:
        lim = strain_limit
    fig = Figure(figsize=(panel_size * len(idx) + 1.0, panel_size * 1.5), layout="constrained")
    ts = np.asarray(solution.ts)
    art = None
    axes = []
    for j, k in enumerate(idx):
        ax = fig.add_subplot(1, len(idx), j + 1, projection="3d")
        ax.view_init(elev=elev, azim=azim)
        art = draw_chain(ax, chain, solution_poses(solution, k), cmap=cmap, strain_limit=lim,
                         zmax=zmax)
        ax.set_title(f"$t = {ts[k]:.1f}$")
        # Ticks without labels. (Empty tick labels, `set_xticklabels([])`, collapse the
        # constrained layout of 3D axes before matplotlib 3.11.2.)
        ax.xaxis.set_major_formatter(NullFormatter())
        ax.yaxis.set_major_formatter(NullFormatter())
        axes.append(ax)
    fig.colorbar(art.mappable, ax=axes, shrink=0.6, label=STRAIN_LABEL)
    if title:
        fig.suptitle(title)
    return fig


def animate(solution, chain, path, *, fps: int = 20, every: int = 1, dpi: int = 80,
            figsize=(4.0, 4.5), cmap=None, strain_limit: float | None = None,
            elev: float = 18.0, azim: float = -60.0, title: str | None = None,
            t_max: float | None = None, writer: str = "auto",
            progress: Callable[[int, int], None] | None = None) -> Path:
    """Write an animation of a trajectory: every `every`-th saved time is one frame.

    **Arguments:**

    - `solution`, `chain`: the run (full or axial model) and its `Chain`.
    - `path`: output file; ``.gif`` (matplotlib's `PillowWriter`) or ``.mp4`` (needs ``ffmpeg``
      on the PATH; `FFMpegWriter`).
    - `fps`, `every`, `dpi`, `figsize`: frame rate, frame stride, resolution, size (inches).
    - `cmap`, `strain_limit`: strain colours (default scale: the largest ``|strain|`` over the
      frames); `elev`, `azim`: view (degrees); `title`: prefix of the per-frame title.
    - `t_max`: only saved times up to `t_max` (default: all).
    - `writer`: ``"auto"`` (by suffix), ``"pillow"`` or ``"ffmpeg"``.
    - `progress`: called as ``progress(k, K)`` after frame ``k`` of ``K`` is drawn (default:
      nothing).

    **Returns:** the path written. The file is written to a temporary name next to `path` and
    renamed when complete.
    """
    from matplotlib.animation import FFMpegWriter, PillowWriter

    path = Path(path)
    if not isinstance(every, int) or every < 1:
        raise ValueError(f"every must be a positive integer, got {every!r}")
    if writer == "auto":
        writer = "ffmpeg" if path.suffix.lower() in (".mp4", ".m4v", ".mov") else "pillow"
    if writer == "ffmpeg":
        if shutil.which("ffmpeg") is None:
            raise RuntimeError("writing MP4 needs ffmpeg on the PATH; write a .gif instead")
        mw = FFMpegWriter(fps=fps)
    elif writer == "pillow":
        mw = PillowWriter(fps=fps)
    else:
        raise ValueError(f"writer must be 'auto', 'pillow' or 'ffmpeg', got {writer!r}")
    ts = np.asarray(solution.ts)
    last = len(ts) if t_max is None else max(1, int(np.searchsorted(ts, t_max, side="right")))
    idx = list(range(0, last, every))
    lim, zmax = _trajectory_limits(solution, chain, idx)
    if strain_limit is not None:
        lim = strain_limit
    norm = Normalize(-lim, lim)
    cm = _cmap(cmap)
    fig = Figure(figsize=figsize, layout="constrained")
    ax = fig.add_subplot(projection="3d")
    ax.view_init(elev=elev, azim=azim)
    art = draw_chain(ax, chain, solution_poses(solution, idx[0]), cmap=cmap, strain_limit=lim,
                     zmax=zmax)
    fig.colorbar(art.mappable, ax=ax, shrink=0.6, pad=0.15, label=STRAIN_LABEL)
    head = f"{title}: " if title else ""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        with mw.saving(fig, str(tmp), dpi):
            for done, k in enumerate(idx, start=1):
                nodes, segments, strains = _geometry(chain, *solution_poses(solution, k))
                art.panels.set_verts(list(nodes))
                art.trusses.set_segments(list(segments))
                art.trusses.set_color(cm(norm(strains)))
                ax.set_title(f"{head}$t = {ts[k]:.1f}$")
                mw.grab_frame()
                if progress is not None:
                    progress(done, len(idx))
        tmp.replace(path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path
