"""File exports (`kresling_jax.exchange`): the FOLD complex (topology, orientation, fold angles
against hand-made normals, mirror symmetry), stable states as FOLD frames, STL and glTF meshes
read back by trimesh (panel counts and the regular polygon's area), a run's chain rebuilt from
its metadata, and the errors for missing optional packages and bad arguments."""

import dataclasses
import json
import math
import sys
from collections import Counter

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import kresling_jax as kj
from kresling_jax import _io, exchange, plotting
from kresling_jax.cli import main


def _rest(ch):
    """The stress-free state of a chain, axial form ``(N, 4)``."""
    h, tw = (np.asarray(x) for x in kj.stress_free_pose(ch))
    z = np.zeros_like(h[1:])
    return np.stack([h[1:], tw[1:], z, z], -1)


def _chain(N, chirality=1, delta0=55.0):
    return kj.chain(kj.module(delta0=math.radians(delta0), chirality=chirality), num_modules=N)


@pytest.mark.parametrize("N", [1, 2])
def test_fold_complex_is_the_closed_kresling_surface(N):
    ch = _chain(N)
    doc = exchange.state_fold(ch, _rest(ch))
    n = ch.n
    V, E, F = len(doc["vertices_coords"]), len(doc["edges_vertices"]), len(doc["faces_vertices"])
    assert (V, E, F) == ((N + 1) * n, (N + 1) * n + 2 * n * N, N + 1 + 2 * n * N)
    kinds = Counter(doc["edges_kresling:kind"])
    assert kinds == {"panel": (N + 1) * n, "vertical": n * N, "diagonal": n * N}
    # Every edge bounds faces that run along it in both directions: two for a manifold, three
    # along an intermediate panel (the panel, and the sheet above and below).
    runs = Counter()
    for face in doc["faces_vertices"]:
        for a, b in zip(face, face[1:] + face[:1]):
            runs[a, b] += 1
    for u, v in doc["edges_vertices"]:
        assert runs[u, v] >= 1 and runs[v, u] >= 1 and runs[u, v] + runs[v, u] in (2, 3)
    if N == 1:  # one module is a closed, oriented polyhedron: a sphere
        assert V - E + F == 2 and "manifold" in doc["frame_attributes"]
        assert all(runs[u, v] == 1 and runs[v, u] == 1 for u, v in doc["edges_vertices"])
    else:
        assert "nonManifold" in doc["frame_attributes"]
    # At the stress-free state every truss has its rest length.
    np.testing.assert_allclose(doc["edges_kresling:strain"], 0.0, atol=1e-12)


def test_fold_angles_against_the_faces_normals():
    ch = _chain(1)
    doc = exchange.state_fold(ch, _rest(ch))
    x = np.asarray(doc["vertices_coords"])
    angles = np.asarray(doc["edges_foldAngle"])
    n = ch.n
    # Upper panel edge i joins upper nodes i, i+1; the sheet triangle on it has its apex at
    # lower node i (chirality +1). Outward normals: +z for the top, the triangle's by hand.
    for i in (0, 3):
        lo, u0, u1 = x[i], x[n + i], x[n + (i + 1) % n]
        normal = np.cross(u1 - lo, u0 - lo)
        normal /= np.linalg.norm(normal)
        assert normal[:2] @ (lo + u0 + u1)[:2] > 0  # away from the axis, as the file's faces
        expect = -math.degrees(math.acos(normal[2]))  # a convex edge: a mountain fold
        assert angles[n + i] == pytest.approx(expect, abs=1e-9)
        assert doc["edges_assignment"][n + i] == "M"
    kind = np.asarray(doc["edges_kresling:kind"])
    # Symmetry of the rest state: one angle per family; verticals mountain, diagonals valley.
    for family, sign in (("vertical", -1), ("diagonal", 1)):
        a = angles[kind == family]
        np.testing.assert_allclose(a, a[0], atol=1e-9)
        assert np.sign(a[0]) == sign
    # The mirror image (chirality -1) folds every crease by the same angle.
    mirror = _chain(1, chirality=-1)
    np.testing.assert_allclose(exchange.state_fold(mirror, _rest(mirror))["edges_foldAngle"],
                               angles, atol=1e-9)


def test_fold_frames_inherit_and_read_back(tmp_path):
    ch = _chain(2)
    y = _rest(ch)
    squeezed = y.copy()
    squeezed[:, 0] *= 0.5  # every panel at half its height, twists kept
    p, R = zip(*(plotting.chain_poses(ch, s) for s in (y, squeezed)))
    doc = exchange.fold_document(ch, np.stack(p), np.stack(R), times=[0.0, 1.5],
                                 titles=["rest", "squeezed"], unit="mm", scale=40.0)
    path = exchange.write_fold(tmp_path / "two.fold", doc)
    frames = exchange.read_fold(path)
    assert frames.titles == ["rest", "squeezed"] and list(frames.times) == [0.0, 1.5]
    second = json.loads(path.read_text())["file_frames"][0]
    assert second["frame_inherit"] and "edges_vertices" not in second  # the complex is shared
    assert json.loads(path.read_text())["frame_unit"] == "mm"
    nodes = plotting.chain_poses(ch, squeezed)
    expect = np.asarray(kj.energy.node_positions(ch, *(jnp.asarray(a) for a in nodes)))
    np.testing.assert_allclose(frames.coords[1], 40.0 * expect.reshape(-1, 3), atol=1e-12)
    assert np.all(frames.strains[1][frames.strains[1] != 0] < 0)  # squeezed: trusses shorter
    with pytest.raises(ValueError, match="scale"):
        exchange.fold_document(ch, np.stack(p), np.stack(R), scale=0.0)


def test_stable_states_fold_frames_are_stress_free():
    # δ0 = 55° lies in region III: the second stable state is the closed-form second
    # stress-free state (docs/model.md), phi2 = π - 2π/n - δ0, h2² = 1 + 2 R0² (cos phi2 - cos δ0).
    mod = kj.module(delta0=math.radians(55.0))
    n, R0, d0 = mod.n, float(mod.R0), float(mod.delta0)
    phi2 = math.pi - 2 * math.pi / n - d0
    h2 = math.sqrt(1 + 2 * R0**2 * (math.cos(phi2) - math.cos(d0)))
    values = {f.name: 0.0 for f in dataclasses.fields(kj.StableStates)}
    values.update(extended_height=1.0, extended_phi=d0, other_height=h2, other_phi=phi2,
                  has_other=True, region=3)
    states = kj.StableStates(**{k: jnp.asarray(v) for k, v in values.items()})
    doc = exchange.stable_states_fold(mod, states)
    frames = [doc, *doc["file_frames"]]
    assert len(frames) == 2 and "second stable state" in frames[1]["frame_title"]
    for frame, h, phi in zip(frames, (1.0, h2), (d0, phi2)):
        top = np.asarray(frame["vertices_coords"])[n:]
        np.testing.assert_allclose(top[:, 2], h, atol=1e-12)
        assert math.atan2(top[0, 1], top[0, 0]) == pytest.approx(phi, abs=1e-12)
        # both are stress-free: every truss at its rest length
        np.testing.assert_allclose(frame["edges_kresling:strain"], 0.0, atol=1e-12)


@pytest.mark.parametrize("suffix", [".stl", ".glb", ".gltf"])
def test_mesh_opens_in_trimesh_with_one_part_per_panel(suffix, tmp_path):
    trimesh = pytest.importorskip("trimesh")
    ch = _chain(2)
    n, N = ch.n, ch.num_modules
    path = exchange.write_mesh(tmp_path / f"rest{suffix}", ch, _rest(ch), sheet=suffix != ".stl")
    loaded = trimesh.load(path)
    polygon = 0.5 * n * float(ch.R0) ** 2 * math.sin(2 * math.pi / n)  # regular n-gon's area
    if suffix == ".stl":  # one solid: its pieces are the faces that share edges
        groups = trimesh.graph.connected_components(loaded.face_adjacency, engine="scipy",
                                                    nodes=np.arange(len(loaded.faces)))
        parts = [loaded.submesh([g], append=True) for g in groups]
        assert len(loaded.faces) == (N + 1) * (n - 2) and len(parts) == N + 1
    else:
        names = [f"panel {j}" for j in range(N + 1)]
        assert sorted(loaded.geometry) == sorted(names + [f"sheet of module {j + 1}"
                                                          for j in range(N)])
        parts = [loaded.geometry[k] for k in names]
        assert [len(loaded.geometry[f"sheet of module {j + 1}"].faces) for j in range(N)] == [
            2 * n] * N
    for part in parts:
        assert len(part.faces) == n - 2
        assert part.area == pytest.approx(polygon, rel=1e-6)  # float32 corners
    heights = sorted(float(part.vertices[:, 2].mean()) for part in parts)
    np.testing.assert_allclose(heights, np.arange(N + 1), atol=1e-6)


def test_chain_rebuilt_from_its_metadata():
    ch = kj.chain([kj.module(delta0=0.9), kj.module(delta0=1.0, r_k=1.3, chirality=-1)],
                  damping_scale=[0.5, 2.0], contact_stiffness=100.0, inertia="ring")
    ch = ch.with_defect(module=1, family="diagonal", truss=[2, 5], stiffness=0.25, damping=0.5)
    meta = json.loads(json.dumps(_io.chain_metadata(ch)))
    back = exchange.chain_from_metadata(meta)
    arrays = [eqx.filter(c, eqx.is_array) for c in (back, ch)]  # static fields: the treedef
    assert eqx.tree_equal(*arrays, rtol=1e-15, atol=0)
    assert back.chirality == ch.chirality and back.inertia == "ring"


def test_missing_optional_packages_name_the_extra(monkeypatch, tmp_path, capsys):
    ch = _chain(1)
    monkeypatch.setitem(sys.modules, "plotly", None)
    monkeypatch.setitem(sys.modules, "plotly.graph_objects", None)
    with pytest.raises(ImportError, match=r"pip install 'kresling_jax\[view\]'"):
        plotting.require_plotly()
    # The command line says so before it simulates anything.
    assert main(["run", "single55", "--html", "--out", str(tmp_path / "r")]) == 2
    assert "kresling_jax[view]" in capsys.readouterr().err and not (tmp_path / "r").exists()
    monkeypatch.setitem(sys.modules, "trimesh", None)
    with pytest.raises(ImportError, match=r"pip install 'kresling_jax\[mesh\]'"):
        exchange.write_mesh(tmp_path / "x.glb", ch, _rest(ch))
    exchange.write_mesh(tmp_path / "x.stl", ch, _rest(ch))  # STL needs no package
    with pytest.raises(ValueError, match=r"\.stl, \.glb or \.gltf"):
        exchange.write_mesh(tmp_path / "x.obj", ch, _rest(ch))
