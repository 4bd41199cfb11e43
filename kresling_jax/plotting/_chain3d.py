"""3D drawings of a chain: panels as polygons, trusses coloured by strain; snapshot strips and
animations of a trajectory.

Strain is ``ΔL/L0 = L/L0 - 1`` of every truss (vertical ``a``, diagonal ``b``), drawn with a
diverging colormap centred at 0 (default `STRAIN_CMAP`: blue compressed, grey unstrained, red
stretched). Drawings use `matplotlib.figure.Figure` (no pyplot state).

A **pose** of the chain can be given as

- a pair ``(positions, rotations)`` of shapes ``(N+1, 3)``, ``(N+1, 3, 3)`` (base included) or
  ``(N, 3)``, ``(N, 3, 3)`` (free panels; the base is added at the origin with ``R = I``);
- a full state ``(N, 13)`` or an axial state ``(N, 4)`` (`kresling_jax.dynamics`);
- generalized coordinates ``(N, 6)`` = ``(p1, p2, p3, γ, β, α)`` (radians; `kresling_jax.modes`).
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
from matplotlib.ticker import MaxNLocator
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

from .._format import DIMENSIONLESS, LENGTH, axis_label
from ..energy import node_positions, truss_lengths
from ..rotations import euler_to_matrix, quat_to_matrix

_PANEL_COLOUR = "#c8b98a"
STRAIN_LABEL = axis_label(r"truss strain $\Delta L/L_0$", DIMENSIONLESS)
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


def chain_poses(chain, pose) -> tuple[np.ndarray, np.ndarray]:
    """Centres ``(N+1, 3)`` and rotations ``(N+1, 3, 3)`` of every panel (base first) from any
    pose form listed in the module docstring."""
    N = chain.num_modules
    if isinstance(pose, (tuple, list)):
        p, R = np.asarray(pose[0], float), np.asarray(pose[1], float)
    else:
        y = np.asarray(pose, float)
        if y.ndim != 2 or y.shape[0] != N or y.shape[1] not in (4, 6, 13):
            raise ValueError(f"a state must have shape ({N}, 13), ({N}, 4) or ({N}, 6) for this "
                             f"{N}-module chain, got {y.shape}")
        k = y.shape[1]
        if k == 13:
            p, R = y[:, 0:3], np.asarray(quat_to_matrix(y[:, 3:7]))
        elif k == 4:
            z = np.zeros(N)
            p = np.stack([z, z, y[:, 0]], -1)
            R = np.asarray(euler_to_matrix(np.stack([y[:, 1], z, z], -1)))
        else:
            p, R = y[:, 0:3], np.asarray(euler_to_matrix(y[:, 3:6]))
    if p.shape[0] == N:
        p = np.concatenate([np.zeros((1, 3)), p])
        R = np.concatenate([np.eye(3)[None], R])
    if p.shape != (N + 1, 3) or R.shape != (N + 1, 3, 3):
        raise ValueError(f"poses must be ({N + 1}, 3) and ({N + 1}, 3, 3) (or without the base), "
                         f"got {p.shape} and {R.shape}")
    return p, R


def solution_poses(solution, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Poses ``(N+1, 3)``, ``(N+1, 3, 3)`` at saved time `index` of a `Solution` (full or axial
    model; the full model's rotations come from its quaternions, exact at any tilt)."""
    p = np.asarray(solution.positions)[index].astype(float)
    if solution.model == "full":
        R = np.asarray(quat_to_matrix(np.asarray(solution.ys)[index][:, 3:7]))
    else:
        R = np.asarray(euler_to_matrix(np.asarray(solution.euler)[index].astype(float)))
    return (np.concatenate([np.zeros((1, 3)), p]), np.concatenate([np.eye(3)[None], R]))


def _geometry(chain, p, R):
    """Panel polygons ``(N+1, n, 3)``, truss segments ``(2nN, 2, 3)`` and strains ``(2nN,)``."""
    nodes = np.asarray(node_positions(chain, np.asarray(p), np.asarray(R)))
    lower, upper = nodes[:-1], nodes[1:]
    chi = np.asarray(chain.chirality)[:, None, None]
    diag_upper = np.where(chi > 0, np.roll(upper, -1, axis=1), np.roll(upper, 1, axis=1))
    vert = np.stack([lower, upper], axis=-2).reshape(-1, 2, 3)
    diag = np.stack([lower, diag_upper], axis=-2).reshape(-1, 2, 3)
    La, Lb = (np.asarray(x) for x in truss_lengths(chain, nodes))
    a0, b0 = (np.asarray(x) for x in chain.rest_lengths)
    strains = np.concatenate([(La / a0[:, None] - 1.0).ravel(), (Lb / b0[:, None] - 1.0).ravel()])
    return nodes, np.concatenate([vert, diag]), strains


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
    ax.set_xlabel(axis_label("$x$", LENGTH))
    ax.set_ylabel(axis_label("$y$", LENGTH))
    ax.set_zlabel(axis_label("$z$", LENGTH))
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
        ax.set_xticklabels([])
        ax.set_yticklabels([])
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
