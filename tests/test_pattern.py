"""The flat crease pattern (`kresling_jax.pattern`, `kresling pattern`): its triangles have the
sides of the stress-free module, it folds back into that module, and its folds are mountains
and valleys where the folded module is convex and concave."""

import itertools
import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import kresling_jax as kj
from kresling_jax.cli import main
from kresling_jax.geometry import panel_nodes, rest_lengths, stress_free_pose
from kresling_jax.pattern import crease_pattern, segments

UNITS = "length_mm=50,stiffness_N_per_m=200,mass_g=2"
DESIGNS = [(6, 0.9, 30.0, 2), (8, 0.917, 55.0, 1), (4, 1.2, 20.0, 3), (8, 1.5, 70.0, 1)]


def _triangles(lines, digits=7):
    """Every 3-cycle of the graph of line segments ``[((x0, y0), (x1, y1)), ...]``: the
    triangles of a strip, as triples of points."""
    key = {}
    pts = []

    def vid(p):
        k = tuple(np.round(p, digits))
        if k not in key:
            key[k] = len(pts)
            pts.append(np.asarray(p, float))
        return key[k]

    adj = {}
    for p, q in lines:
        a, b = vid(p), vid(q)
        adj.setdefault(a, set()).add(b)
        adj.setdefault(b, set()).add(a)
    tris = {tuple(sorted((a, b, c))) for a in adj for b in adj[a] for c in adj[b]
            if c in adj[a] and len({a, b, c}) == 3}
    return [tuple(pts[i] for i in t) for t in sorted(tris)]


def _sides(tri):
    p, q, r = tri
    return sorted([np.linalg.norm(q - p), np.linalg.norm(r - q), np.linalg.norm(p - r)])


def _svg_lines(path):
    root = ET.parse(path).getroot()
    out = []
    for el in root.iter("{http://www.w3.org/2000/svg}line"):
        a = {k: float(el.get(k)) for k in ("x1", "y1", "x2", "y2")}
        out.append((el.get("class"), ((a["x1"], -a["y1"]), (a["x2"], -a["y2"]))))
    return out


@pytest.mark.smoke
def test_cli_svg_triangles_have_the_module_sides_in_mm(tmp_path, capsys):
    n, radius, delta0, N = 6, 45.0, 30.0, 2  # R0 = 45 mm / 50 mm
    out = tmp_path / "p"
    assert main(["pattern", "--n", str(n), "--radius-mm", str(radius), "--delta0",
                 str(delta0), "--modules", str(N), "--units", UNITS, "--out", str(out)]) == 0
    capsys.readouterr()
    svg = out / "pattern.svg"
    root = ET.parse(svg).getroot()
    assert root.get("width").endswith("mm")  # printed at physical size
    lines = _svg_lines(svg)
    R0 = radius / 50.0
    a0, b0 = (50.0 * float(v) for v in rest_lengths(n, R0, math.radians(delta0)))
    side = 50.0 * 2 * R0 * math.sin(math.pi / n)
    tris = _triangles([seg for kind, seg in lines if kind != "tab"])
    assert len(tris) == 2 * n * N
    for tri in tris:
        np.testing.assert_allclose(_sides(tri), sorted([side, a0, b0]), rtol=1e-6)
    kinds = {k for k, _ in lines}
    assert kinds == {"mountain", "valley", "cut", "tab"}
    # The JSON lists the same lines in mm, and annotates the three lengths.
    assert main(["pattern", "--n", str(n), "--radius-mm", str(radius), "--delta0",
                 str(delta0), "--modules", str(N), "--units", UNITS, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["field_units"]["segments.points"] == "mm"
    assert data["side"] == pytest.approx(side, rel=1e-12)
    assert (data["a0"], data["b0"]) == pytest.approx((a0, b0), rel=1e-12)
    assert len(data["segments"]) == len(lines)
    assert "a0 = " in svg.read_text() and "polygon side" in svg.read_text()


@pytest.mark.parametrize("n, R0, delta0, N", DESIGNS)
def test_pattern_folds_into_the_stress_free_module(n, R0, delta0, N):
    """Each flat triangle and the 3D triangle of the stress-free tower it names (`nodes`) have
    the same sides (so an isometry maps one to the other), keep their orientation (the drawing
    is the outside), cover every lateral triangle of the tower once, and triangles adjacent in
    the flat pattern (or across the glued ends) are adjacent in 3D, along the same nodes."""
    mod = kj.module(n=n, R0=R0, delta0=math.radians(delta0))
    pat = crease_pattern(mod, N)
    ch = kj.chain(mod, N)
    z, twist = (np.asarray(v) for v in stress_free_pose(ch))
    body = np.asarray(panel_nodes(n, R0))

    def X(node):
        j, i = node
        c, s = math.cos(twist[j]), math.sin(twist[j])
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ body[i] + [0, 0, z[j]]

    V, nodes, faces = (np.asarray(a) for a in (pat.vertices, pat.nodes, pat.faces))
    seen = set()
    for f in faces:
        flat = [V[k] for k in f]
        space = [X(nodes[k]) for k in f]
        np.testing.assert_allclose(_sides(flat), _sides(space), rtol=1e-9)
        np.testing.assert_allclose(
            [np.linalg.norm(flat[(k + 1) % 3] - flat[k]) for k in range(3)],
            [np.linalg.norm(space[(k + 1) % 3] - space[k]) for k in range(3)], rtol=1e-9)
        e1, e2 = flat[1] - flat[0], flat[2] - flat[0]
        assert e1[0] * e2[1] - e1[1] * e2[0] > 0  # counter-clockwise in the drawing
        normal = np.cross(space[1] - space[0], space[2] - space[0])
        centre = sum(space) / 3
        assert normal @ np.array([centre[0], centre[1], 0.0]) > 0  # faces outwards
        seen.add(frozenset(map(tuple, nodes[f])))
    assert len(seen) == len(faces) == 2 * n * N
    # Adjacent in the pattern -> the same two nodes in 3D; the glued ends meet too.
    by_edge = {}
    for k, f in enumerate(faces):
        for p, q in itertools.combinations(f, 2):
            by_edge.setdefault(frozenset((tuple(nodes[p]), tuple(nodes[q]))), []).append(k)
    inner = [e for e, fs in by_edge.items() if len(fs) == 2]
    # 3n N folds inside the strip (a, b and the sides between modules, the glued end included)
    assert len(inner) == 3 * n * N - n
    assert all(len(fs) <= 2 for fs in by_edge.values())
    s = 2 * R0 * math.sin(math.pi / n)
    assert pat.side == pytest.approx(s, rel=1e-12)
    assert (pat.a0, pat.b0) == pytest.approx((float(mod.a0), float(mod.b0)), rel=1e-12)


@pytest.mark.parametrize("n, R0, delta0, N", DESIGNS)
def test_mountains_stand_out_and_valleys_sink_in(n, R0, delta0, N):
    """Seen from the outside, a fold is a mountain where its crease lies farther from the axis
    than the other diagonal of the two triangles it joins (the folded surface is convex
    there), a valley where it lies nearer: the vertical trusses a and the polygon sides are
    mountains, the diagonals b valleys, for every design."""
    mod = kj.module(n=n, R0=R0, delta0=math.radians(delta0))
    pat = crease_pattern(mod, N)
    faces = [set(f) for f in np.asarray(pat.faces)]
    ch = kj.chain(mod, N)
    z, twist = (np.asarray(v) for v in stress_free_pose(ch))

    def X(k):
        j, i = np.asarray(pat.nodes)[k]
        t = 2 * math.pi * i / n + twist[j]
        return np.array([R0 * math.cos(t), R0 * math.sin(t), z[j]])

    checked = 0
    for (p, q), kind in zip(np.asarray(pat.edges), pat.edge_kinds):
        pair = [f for f in faces if {p, q} <= f]
        if kind not in ("mountain", "valley") or len(pair) != 2:
            continue
        u, w = ((f - {p, q}).pop() for f in pair)
        crease = np.linalg.norm(((X(p) + X(q)) / 2)[:2])
        other = np.linalg.norm(((X(u) + X(w)) / 2)[:2])
        assert (crease > other) == (kind == "mountain")
        checked += 1
    # b and the inner a of every module, the sides between modules (the glued end has one
    # triangle in the flat pattern)
    assert checked == n * N + (n - 1) * N + n * (N - 1)
    assert pat.fold == {"side": "mountain", "a": "mountain", "b": "valley"}


def test_segments_scale_and_bad_input():
    mod = kj.module(n=8, R0=0.917, delta0=math.radians(55.0))
    pat = crease_pattern(mod, 1)
    one, mm = segments(pat), segments(pat, 50.0)
    np.testing.assert_allclose(np.array([s["points"] for s in mm]),
                               50.0 * np.array([s["points"] for s in one]), rtol=1e-14)
    with pytest.raises(ValueError, match="delta0 must be in"):
        crease_pattern(kj.module(delta0=math.radians(150.0)))
    with pytest.raises(ValueError, match="num_modules"):
        crease_pattern(mod, 0)


def test_cli_radius_needs_units(capsys):
    assert main(["pattern", "--radius-mm", "40", "--json"]) == 2
    assert "--radius-mm needs --units" in capsys.readouterr().err
