"""The flat crease pattern of a Kresling module or tower (docs/model.md, "The crease pattern"):
a strip of ``2n`` triangles per module with sides the polygon side ``2 R0 sin(π/n)``, ``a0`` and
``b0``, drawn as seen from the outside of the folded tube, with the mountain and valley folds
its stress-free shape has, cut lines and a glue tab. `crease_pattern` lays it out, `segments`
lists its lines, `pattern_svg` and `write_dxf` draw it at physical size.
"""

from __future__ import annotations

import math
from pathlib import Path

import equinox as eqx
import numpy as np

from ._types import Array, Float, Int
from .geometry import KreslingModule, rest_lengths

KINDS = ("mountain", "valley", "cut", "tab")
# Edge families of the strip: the polygon sides (between modules), the vertical trusses a and
# the diagonals b.
FAMILIES = ("side", "a", "b")
# SVG and DXF styles: colour, dash pattern (in units of the line width; "" solid).
STYLES = {"mountain": ("#d62728", "8 3 2 3"), "valley": ("#1f77b4", "5 3"),
          "cut": ("#000000", ""), "tab": ("#2ca02c", "")}
TAB_FRACTION = 0.35  # width of the glue tab, a fraction of the polygon side
MAX_MODULES = 1000


class CreasePattern(eqx.Module):
    """A flat Kresling crease pattern (lengths in stress-free heights ``h0``; `segments` and
    `pattern_svg` scale them).

    **Fields** (``N`` modules, ``V = (N + 1)(n + 1)`` vertices, ``F = 2nN`` triangles):

    - `n`, `num_modules`: static ints.
    - `vertices`: ``(V, 2)`` flat positions; row ``j`` (panel ``j``, 0 = base) runs from
      ``j (n + 1)`` to ``j (n + 1) + n``, column ``i`` (node ``i``; ``i = n`` is node 0 again,
      the glued edge).
    - `nodes`: ``(V, 2)`` the 3D node of each vertex, ``(panel j, node i mod n)``.
    - `faces`: ``(F, 3)`` vertex indices of the triangles, counter-clockwise.
    - `edges`: ``(E, 2)`` vertex indices of every line between two vertices.
    - `edge_kinds`: static tuple of `KINDS`, one per edge; `edge_families`: static tuple, the
      family of each edge (`FAMILIES`, or ``"end"`` for the two ends of the strip).
    - `tab`: ``(4, 2)`` outline of the glue tab, from the strip's right end outwards and back.
    - `side`, `a0`, `b0`: the three side lengths; `offset`, `rise`: the shift ``(o, y)`` of
      one row of vertices over the row below (``o² + y² = a0²``).
    - `fold_kinds`: static, the fold kind (mountain or valley, seen from the outside) of each
      family of `FAMILIES`, derived from the stress-free 3D module; `fold` as a dict.
    """

    n: int = eqx.field(static=True)
    num_modules: int = eqx.field(static=True)
    vertices: Float[Array, "V 2"]
    nodes: Int[Array, "V 2"]
    faces: Int[Array, "F 3"]
    edges: Int[Array, "E 2"]
    edge_kinds: tuple = eqx.field(static=True)
    edge_families: tuple = eqx.field(static=True)
    tab: Float[Array, "4 2"]
    side: float
    a0: float
    b0: float
    offset: float
    rise: float
    fold_kinds: tuple = eqx.field(static=True)

    @property
    def fold(self) -> dict:
        """``{"side": ..., "a": ..., "b": ...}``: mountain or valley, seen from the outside."""
        return dict(zip(FAMILIES, self.fold_kinds))


def stress_free_nodes(n: int, R0: float, delta0: float, num_modules: int) -> np.ndarray:
    """``(N + 1, n, 3)`` the nodes of every panel of a tower of `num_modules` equal modules
    (chirality +1) at its stress-free state: panel ``j`` at height ``j`` turned by ``j δ0``
    (docs/model.md, "Geometry of one module")."""
    j = np.arange(num_modules + 1)[:, None]
    theta = 2.0 * np.pi * np.arange(n)[None, :] / n + j * delta0
    return np.stack([R0 * np.cos(theta), R0 * np.sin(theta), np.broadcast_to(j, theta.shape)
                     .astype(float)], axis=-1)


def _fold_kinds(n: int, R0: float, delta0: float) -> dict:
    """Mountain or valley, seen from the outside, for each family: the crease between two
    triangles of the stress-free tower is a mountain where the surface is convex there (the
    far corner of one triangle lies inside the plane of the other, whose normal points
    away from the axis)."""
    X = stress_free_nodes(n, R0, delta0, 2)

    def kind(e0, e1, u, w):
        normal = np.cross(e1 - e0, u - e0)
        radial = np.array([*((e0 + e1 + u) / 3)[:2], 0.0])
        normal = normal if normal @ radial > 0 else -normal
        return "mountain" if (w - e0) @ normal < 0 else "valley"

    return {"a": kind(X[0, 1], X[1, 1], X[0, 0], X[1, 2 % n]),
            "b": kind(X[0, 0], X[1, 1], X[0, 1], X[1, 0]),
            "side": kind(X[1, 0], X[1, 1], X[2, 1], X[0, 0])}


def crease_pattern(mod: KreslingModule, num_modules: int = 1) -> CreasePattern:
    """The flat crease pattern of `num_modules` modules of design `mod` stacked with one
    chirality (a tower of equal modules; chirality -1 is the mirror image of the drawing).

    Triangles ``(P_i, P_{i+1}, Q_{i+1})`` and ``(P_i, Q_{i+1}, Q_i)`` of every module, ``P`` its
    lower row of vertices and ``Q = P + (o, y)`` its upper one, ``P_{i+1} = P_i + (s, 0)``: with
    ``|Q_i − P_i| = a0`` and ``|Q_{i+1} − P_i| = b0``,
    ``o = (b0² − a0² − s²)/(2s)`` and ``y = √(a0² − o²)`` (docs/model.md, "The crease pattern").

    **Arguments:** `mod`, a concrete `KreslingModule` (its ``n``, ``R0``, ``δ0`` radians, with
    ``0 < δ0 < π − 2π/n`` so that the lateral surface does not cross itself); `num_modules`, an
    integer in ``[1, 1000]``.

    **Returns:** a `CreasePattern` (lengths in ``h0``).
    """
    if not isinstance(mod, KreslingModule):
        raise TypeError(f"mod must be a KreslingModule, got {type(mod).__name__}")
    if isinstance(num_modules, bool) or not isinstance(num_modules, (int, np.integer)) or not (
            1 <= num_modules <= MAX_MODULES):
        raise ValueError(f"num_modules must be an integer in [1, {MAX_MODULES}], got "
                         f"{num_modules!r}")
    n, N = mod.n, int(num_modules)
    R0, delta0 = float(mod.R0), abs(float(mod.delta0))
    if not 0.0 < delta0 < math.pi - 2.0 * math.pi / n:
        raise ValueError(f"delta0 must lie in (0, {math.degrees(math.pi - 2 * math.pi / n):g}) "
                         f"deg for n = {n} (a flat strip of the lateral surface), got "
                         f"{math.degrees(delta0):g} deg")
    s = 2.0 * R0 * math.sin(math.pi / n)
    a0, b0 = (float(v) for v in rest_lengths(n, R0, delta0))
    o = (b0**2 - a0**2 - s**2) / (2.0 * s)
    y = math.sqrt(max(a0**2 - o**2, 0.0))
    rows, cols = np.meshgrid(np.arange(N + 1), np.arange(n + 1), indexing="ij")
    vertices = np.stack([cols * s + rows * o, rows * y], axis=-1).reshape(-1, 2)
    nodes = np.stack([rows, cols % n], axis=-1).reshape(-1, 2)

    def v(j, i):
        return j * (n + 1) + i

    faces, edges, kinds, families = [], [], [], []
    fold = _fold_kinds(n, R0, delta0)

    def edge(p, q, kind, family):
        edges.append((p, q))
        kinds.append(kind)
        families.append(family)

    for j in range(N + 1):  # polygon sides: cut at the two ends of the tower, else folds
        for i in range(n):
            edge(v(j, i), v(j, i + 1), "cut" if j in (0, N) else fold["side"], "side")
    for j in range(N):
        for i in range(n):
            faces += [(v(j, i), v(j, i + 1), v(j + 1, i + 1)), (v(j, i), v(j + 1, i + 1),
                                                              v(j + 1, i))]
            edge(v(j, i), v(j + 1, i + 1), fold["b"], "b")
        for i in range(n + 1):  # the left end is cut (glued onto the tab), the right end folds
            edge(v(j, i), v(j + 1, i), "cut" if i == 0 else fold["a"], "a" if 0 < i < n
                 else "end")
    # The tab: a band along the right end (from node n of the base row to node n of the top
    # row), as wide as TAB_FRACTION of a side, its corners cut at 45 degrees.
    p0, p1 = vertices[v(0, n)], vertices[v(N, n)]
    along = (p1 - p0) / np.linalg.norm(p1 - p0)
    out = np.array([along[1], -along[0]])  # to the right of the strip
    w = TAB_FRACTION * s
    tab = np.stack([p0, p0 + w * out + w * along, p1 + w * out - w * along, p1])
    return CreasePattern(
        n=n, num_modules=N, vertices=vertices, nodes=nodes, faces=np.asarray(faces),
        edges=np.asarray(edges), edge_kinds=tuple(kinds), edge_families=tuple(families),
        tab=tab, side=s, a0=a0, b0=b0, offset=o, rise=y,
        fold_kinds=tuple(fold[f] for f in FAMILIES))


def segments(pattern: CreasePattern, scale: float = 1.0) -> list[dict]:
    """Every line of the pattern as ``{"kind": KIND, "points": [[x, y], [x, y]]}`` (`KINDS`),
    lengths times `scale` (``h0`` in mm for a pattern at physical size; 1: in ``h0``): the
    folds and cuts between vertices, then the tab's three free edges."""
    V = np.asarray(pattern.vertices) * scale
    out = [{"kind": k, "points": [V[p].tolist(), V[q].tolist()]}
           for (p, q), k in zip(np.asarray(pattern.edges), pattern.edge_kinds)]
    T = np.asarray(pattern.tab) * scale
    out += [{"kind": "tab", "points": [T[k].tolist(), T[k + 1].tolist()]} for k in range(3)]
    return out


def _bounds(pattern: CreasePattern, scale: float, margin: float):
    pts = np.concatenate([np.asarray(pattern.vertices), np.asarray(pattern.tab)]) * scale
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    return lo, hi


def pattern_svg(pattern: CreasePattern, scale: float = 1.0, *, unit: str = "mm",
                title: str = "") -> str:
    """The pattern as an SVG document: 1 user unit = 1 `unit` (``width`` and ``height`` in
    that unit, so that ``unit="mm"`` prints at physical size; a unit SVG does not know, such
    as ``"h0"``, leaves them in user units and labels the text), lengths times `scale`; every
    line a ``<line>`` with ``class`` its kind and ``data-family`` its family, styled by
    `STYLES` (mountain red dash-dot, valley blue dashed, cut black, tab green), and a legend
    that annotates the polygon side, ``a0`` and ``b0``. The drawing is seen from the outside
    of the folded tube; ``y`` points up in the pattern and down in SVG."""
    margin = 0.25 * pattern.side * scale
    lo, hi = _bounds(pattern, scale, margin)
    legend_h = 6.0 * 0.09 * pattern.side * scale + margin
    width, height = hi[0] - lo[0], hi[1] - lo[1] + legend_h
    stroke = max(0.004 * max(width, height), 1e-3)

    def xy(k, p):
        return f'x{k}="{p[0] - lo[0]:.6f}" y{k}="{hi[1] - p[1]:.6f}"'

    lines = []
    V = np.asarray(pattern.vertices) * scale
    T = np.asarray(pattern.tab) * scale
    items = [(V[p], V[q], k, f) for (p, q), k, f in
             zip(np.asarray(pattern.edges), pattern.edge_kinds, pattern.edge_families)]
    items += [(T[k], T[k + 1], "tab", "tab") for k in range(3)]
    for p, q, kind, family in items:
        colour, dash = STYLES[kind]
        dashes = " ".join(f"{float(d) * stroke:.4g}" for d in dash.split())
        dashes = f' stroke-dasharray="{dashes}"' if dash else ""
        lines.append(f'<line class="{kind}" data-family="{family}" {xy(1, p)} {xy(2, q)} '
                     f'stroke="{colour}" stroke-width="{stroke:.4g}"{dashes}/>')
    size = 0.09 * pattern.side * scale
    words = [title] if title else []
    fold = pattern.fold
    look = {"mountain": "mountain, red dash-dot", "valley": "valley, blue dashed"}
    words += [f"polygon side {pattern.side * scale:.4f} {unit} (cut at the ends, "
              f"{look[fold['side']]} between modules)",
              f"a0 = {pattern.a0 * scale:.4f} {unit} ({look[fold['a']]})",
              f"b0 = {pattern.b0 * scale:.4f} {unit} ({look[fold['b']]})",
              "seen from the outside; cut black, glue tab green (glue the left end onto it)"]
    text = [f'<text x="{margin:.4f}" y="{hi[1] - lo[1] + (k + 1.2) * 1.3 * size:.4f}" '
            f'font-size="{size:.4g}" font-family="sans-serif">{_escape(w)}</text>'
            for k, w in enumerate(words)]
    suffix = unit if unit in ("mm", "cm", "in", "pt", "pc", "px") else ""
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n'
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{width:.4f}{suffix}" '
            f'height="{height:.4f}{suffix}" viewBox="0 0 {width:.6f} {height:.6f}">\n'
            + "\n".join(lines + text) + "\n</svg>\n")


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def write_dxf(pattern: CreasePattern, path: str | Path, scale: float = 1.0) -> Path:
    """The pattern as a DXF drawing (``ezdxf``, the ``fab`` extra), lengths times `scale` in
    millimetres: one layer per kind (``MOUNTAIN``, ``VALLEY``, ``CUT``, ``TAB``), coloured and
    dashed as `STYLES`. Raises `ImportError` naming the extra if ``ezdxf`` is missing."""
    try:
        import ezdxf
    except ImportError:
        raise ImportError("write_dxf needs ezdxf: pip install 'kresling_jax[fab]'") from None
    doc = ezdxf.new("R2010", setup=True)
    doc.units = ezdxf.units.MM
    aci = {"mountain": 1, "valley": 5, "cut": 7, "tab": 3}
    linetype = {"mountain": "DASHDOT", "valley": "DASHED", "cut": "CONTINUOUS",
                "tab": "CONTINUOUS"}
    for kind in KINDS:
        doc.layers.add(kind.upper(), color=aci[kind], linetype=linetype[kind])
    msp = doc.modelspace()
    for seg in segments(pattern, scale):
        (x0, y0), (x1, y1) = seg["points"]
        msp.add_line((x0, y0), (x1, y1), dxfattribs={"layer": seg["kind"].upper()})
    path = Path(path)
    doc.saveas(path)
    return path
