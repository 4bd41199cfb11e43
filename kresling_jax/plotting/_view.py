"""A 3D view of a trajectory to turn in a browser: panels and strain-coloured trusses, a time
slider with a play button, and the module heights and the energy beside it with a marker at
the slider's time. Built on plotly (``pip install 'kresling_jax[view]'``); the HTML file
carries plotly's JavaScript inline and opens offline."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import _io
from .._poses import chain_geometry, trajectory_poses
from ._chain3d import _PANEL_COLOUR, _cmap

VIEW_INSTALL = "pip install 'kresling_jax[view]'"
MAX_FRAMES = 200  # frames of the slider: the file grows by a few kB per frame and module


def require_plotly():
    """Import ``plotly.graph_objects``; an `ImportError` naming
    ``pip install 'kresling_jax[view]'`` where plotly is missing."""
    try:
        import plotly.graph_objects as go
    except ImportError as err:
        raise ImportError(f"the 3D view needs plotly: {VIEW_INSTALL}") from err
    return go


def frame_indices(num_saved: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Indices of the saved times a view shows: all of them when there are at most
    `max_frames`, else `max_frames` of them evenly spread, first and last included."""
    if isinstance(max_frames, bool) or not isinstance(max_frames, (int, np.integer)) or (
            max_frames < 2):
        raise ValueError(f"max_frames must be an integer >= 2, got {max_frames!r}")
    if num_saved <= max_frames:
        return np.arange(num_saved)
    return np.unique(np.round(np.linspace(0, num_saved - 1, max_frames)).astype(int))


def _colorscale(cmap, steps: int = 11) -> list:
    cm = _cmap(cmap)
    return [[float(x), "rgb({:.0f},{:.0f},{:.0f})".format(*(255 * np.asarray(cm(x))[:3]))]
            for x in np.linspace(0.0, 1.0, steps)]


def _polylines(points, decimals: int = 5):
    """Point lists ``(..., m, k, 3)`` as one ``(x, y, z)`` line each, NaN between them, as
    lists of numbers rounded to `decimals` (for a compact page)."""
    gap = np.full((*points.shape[:-2], 1, 3), np.nan)
    flat = np.concatenate([points, gap], axis=-2).reshape(*points.shape[:-3], -1, 3)
    return _xyz(flat, decimals)


def _xyz(points, decimals: int = 5):
    """``(..., V, 3)`` points as per-frame lists ``x, y, z`` (each ``(...)`` lists of ``V``)."""
    r = np.round(points, decimals)
    return r[..., 0].tolist(), r[..., 1].tolist(), r[..., 2].tolist()


def _significant(values, digits: int = 7) -> list:
    """Numbers rounded to `digits` significant digits (a curve needs no more)."""
    return [float(f"{v:.{digits}g}") for v in np.asarray(values, float).ravel()]


def _time_axis(ts) -> dict:
    """The abscissa of a curve: ``x0`` and ``dx`` where the saved times are evenly spaced (as
    `kresling_jax.simulate` saves them), else every time."""
    if len(ts) > 1:
        dx = (ts[-1] - ts[0]) / (len(ts) - 1)
        if np.allclose(ts, ts[0] + dx * np.arange(len(ts)), rtol=0, atol=1e-9 * abs(dx)):
            return dict(x0=float(ts[0]), dx=float(dx))
    return dict(x=ts.tolist())


def view_spec(solution, chain, *, max_frames: int = MAX_FRAMES, title: str | None = None,
              strain_limit: float | None = None, cmap=None, frame_ms: int = 60) -> dict:
    """The view of `view_figure` as a plain plotly figure dictionary (``data``, ``layout``,
    ``frames``; arguments as `view_figure`'s). Needs no plotly."""
    if not frame_ms > 0:
        raise ValueError(f"frame_ms must be a positive number of milliseconds, got {frame_ms!r}")
    ts = np.asarray(solution.ts, float)
    idx = frame_indices(len(ts), max_frames)
    p, R = trajectory_poses(solution, idx)
    nodes, segments, strains = chain_geometry(chain, p, R)
    lim = float(np.max(np.abs(strains))) if strain_limit is None else float(strain_limit)
    lim = lim if lim > 1e-12 else 1e-3
    heights = np.asarray(solution.module_heights, float)
    energy = np.asarray(solution.energy, float)
    n, N = chain.n, chain.num_modules
    fan = np.arange(1, n - 1)
    tri = np.concatenate([np.stack([np.full(n - 2, j * n), j * n + fan, j * n + fan + 1])
                          for j in range(N + 1)], axis=1).tolist()
    verts = _xyz(nodes.reshape(len(idx), -1, 3))
    outline = _polylines(np.concatenate([nodes, nodes[..., :1, :]], axis=-2))
    truss = _polylines(segments)
    colour = np.round(np.repeat(strains, 3, axis=-1), 7).tolist()  # both ends and the gap
    t_now = ts[idx].tolist()
    h_now, e_now = heights[idx].tolist(), energy[idx].tolist()
    scene, plot = dict(scene="scene"), dict(xaxis="x", yaxis="y")
    plot2 = dict(xaxis="x2", yaxis="y2")
    marker = dict(mode="markers", marker=dict(color="black", size=8), name="now",
                  showlegend=False, hoverinfo="x+y")

    def moving(f):
        return [dict(type="mesh3d", x=verts[0][f], y=verts[1][f], z=verts[2][f]),
                dict(type="scatter3d", x=outline[0][f], y=outline[1][f], z=outline[2][f]),
                dict(type="scatter3d", x=truss[0][f], y=truss[1][f], z=truss[2][f],
                     line=dict(color=colour[f])),
                dict(type="scatter", x=[t_now[f]] * N, y=h_now[f]),
                dict(type="scatter", x=[t_now[f]], y=[e_now[f]])]

    first = moving(0)
    first[0].update(**scene, i=tri[0], j=tri[1], k=tri[2], color=_PANEL_COLOUR, opacity=0.6,
                    flatshading=True, hoverinfo="skip", name="panels", showlegend=False)
    first[1].update(**scene, mode="lines", line=dict(color="black", width=2), hoverinfo="skip",
                    name="panel edges", showlegend=False)
    bar = dict(title=dict(text="strain ΔL/L0"), x=0.0, len=0.6, thickness=14)
    first[2].update(**scene, mode="lines", hoverinfo="skip", name="trusses", showlegend=False,
                    line=dict(color=colour[0], colorscale=_colorscale(cmap), cmin=-lim,
                              cmax=lim, width=6, showscale=True, colorbar=bar))
    first[3].update(**plot, **marker)
    first[4].update(**plot2, **marker)
    time = _time_axis(ts)
    curves = [dict(type="scatter", y=_significant(heights[:, j]), mode="lines",
                   name=f"module {j + 1}", showlegend=N > 1, **time, **plot) for j in range(N)]
    curves.append(dict(type="scatter", y=_significant(energy), mode="lines", **time,
                       line=dict(color="#444"), name="energy", showlegend=False, **plot2))
    data = [*first[:3], *curves[:N], first[3], curves[N], first[4]]
    traces = [0, 1, 2, 3 + N, 5 + N]  # the moving ones
    names = [str(f) for f in range(len(idx))]
    frames = [dict(name=names[f], traces=traces, data=moving(f)) for f in range(len(idx))]

    still = dict(mode="immediate", frame=dict(duration=0, redraw=True),
                 transition=dict(duration=0))
    steps = [dict(method="animate", label=f"{t:.4g}", args=[[names[f]], still])
             for f, t in enumerate(t_now)]
    play = dict(frame=dict(duration=int(frame_ms), redraw=True), fromcurrent=True,
                transition=dict(duration=0))
    r = 1.15 * float(chain.R0)
    zlo = min(0.0, float(np.min(nodes[..., 2])))
    zhi = max(float(np.max(nodes[..., 2])) * 1.05, 0.1)
    span = max(2 * r, zhi - zlo)
    shown = (f"all {len(ts)} saved times" if len(idx) == len(ts)
             else f"{len(idx)} of {len(ts)} saved times")
    model = getattr(solution, "model", "")
    head = title or f"{N} module{'s' * (N > 1)}, {model} model"
    layout = dict(
        title=dict(text=f"{head} ({shown})", x=0.5), height=640, uirevision="kresling",
        margin=dict(l=10, r=10, t=60, b=10),
        legend=dict(orientation="h", x=0.68, y=1.0, yanchor="bottom"),
        scene=dict(domain=dict(x=[0.0, 0.6], y=[0.0, 1.0]),
                   xaxis=dict(range=[-r, r], title=dict(text="x")),
                   yaxis=dict(range=[-r, r], title=dict(text="y")),
                   zaxis=dict(range=[zlo, zhi], title=dict(text="z")), aspectmode="manual",
                   aspectratio=dict(x=2 * r / span, y=2 * r / span, z=(zhi - zlo) / span),
                   camera=dict(eye=dict(x=1.5, y=-1.5, z=0.8))),
        xaxis=dict(domain=[0.68, 1.0], anchor="y", matches="x2", showticklabels=False),
        yaxis=dict(domain=[0.56, 1.0], anchor="x", title=dict(text="module height")),
        xaxis2=dict(domain=[0.68, 1.0], anchor="y2", title=dict(text="t")),
        yaxis2=dict(domain=[0.0, 0.44], anchor="x2", title=dict(text="energy")),
        updatemenus=[dict(type="buttons", direction="left", x=0.0, y=0.0, xanchor="left",
                          yanchor="top", pad=dict(t=30), showactive=False, buttons=[
                              dict(label="Play", method="animate", args=[None, play]),
                              dict(label="Pause", method="animate", args=[[None], still])])],
        # Step labels are transparent (a few hundred would overlap); the current one shows.
        sliders=[dict(active=0, steps=steps, x=0.12, len=0.86, y=0.0, yanchor="top",
                      pad=dict(t=30), ticklen=3, font=dict(color="rgba(0,0,0,0)"),
                      currentvalue=dict(prefix="t = ", font=dict(color="#222", size=14)))],
    )
    return dict(data=data, layout=layout, frames=frames)


def view_figure(solution, chain, **kwargs):
    """A plotly `Figure` of a trajectory: the chain in 3D (panels filled, trusses coloured by
    their strain ``ΔL/L0`` on a diverging scale, blue compressed, red stretched, with a colour
    bar), a time slider and a play button, and the module heights and the total energy
    against time with a marker that follows the slider.

    **Arguments:**

    - `solution`: a `Solution` (full or axial model) or a `kresling_jax.exchange.SavedRun`.
    - `chain`: its `Chain`.
    - `max_frames`: at most this many saved times on the slider, evenly spread (default 200;
      the curves keep every saved time). The title says how many of how many it shows.
    - `title`: the title's head (default: the number of modules and the model).
    - `strain_limit`: strain at the ends of the colour scale (default: the largest
      ``|strain|`` over the frames shown).
    - `cmap`: a matplotlib colormap or its name (default `STRAIN_CMAP`).
    - `frame_ms`: milliseconds per frame when playing (default 60).

    **Returns:** a `plotly.graph_objects.Figure` (checked by plotly, property by property).
    Raises `ImportError` naming ``pip install 'kresling_jax[view]'`` when plotly is missing.
    """
    go = require_plotly()
    fig = go.Figure(view_spec(solution, chain, **kwargs))
    return fig.update_layout(template="none")  # plotly.js's own look, as in `view_html`


def view_html(solution, chain, **kwargs) -> str:
    """The view of `view_figure` (keyword arguments go to it) as one self-contained HTML
    page: plotly's JavaScript inline, no request to the network when it opens. (The page is
    written from `view_spec` without plotly's property checks, which `view_figure` makes.)"""
    require_plotly()
    import plotly.io as pio

    return pio.to_html(view_spec(solution, chain, **kwargs), validate=False,
                       include_plotlyjs=True, full_html=True, auto_play=False,
                       config=dict(displaylogo=False, responsive=True))


def write_view(path, solution, chain, **kwargs) -> Path:
    """Write `view_html` (keyword arguments go to `view_figure`) to `path` (written whole).
    Returns the path."""
    return _io.atomic_write_bytes(path, view_html(solution, chain, **kwargs).encode())
