"""Files for other origami and CAD tools: FOLD (the JSON format of Origami Simulator and the
FOLD tools) for a state, the stable states of a module or a whole trajectory; binary STL and
glTF meshes of the panels; and the run directory that ``kresling run`` writes, read back.

The numbering of vertices, edges and faces, the fold angles and the custom ``kresling:``
fields are set out in docs/exchange.md. Writing glTF needs ``trimesh``
(``pip install 'kresling_jax[mesh]'``); FOLD and STL need nothing beyond NumPy.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import NamedTuple

import equinox as eqx
import numpy as np

from . import _io
from ._poses import chain_geometry, chain_poses, trajectory_poses
from ._version import __version__
from .geometry import INERTIA_FACTORS, Chain, chain, module

FOLD_SPEC = 1.2
MESH_INSTALL = "pip install 'kresling_jax[mesh]'"
# A fold angle smaller than this (degrees) is a flat crease, "F".
_FLAT_DEG = 1e-9


# --------------------------------------------------------------------------------------------
# The chain as a polyhedral complex
# --------------------------------------------------------------------------------------------


class _Complex(NamedTuple):
    edges: np.ndarray  # (E, 2): panel edges, then verticals, then diagonals
    kinds: list  # (E,) "panel", "vertical" or "diagonal"
    panels: np.ndarray  # (N+1, n): panel faces, counterclockwise seen from outside the tube
    sheet: np.ndarray  # (2nN, 3): the triangles between panels, module by module
    left: np.ndarray  # (E,) face of the closed surface that runs along edge u -> v
    right: np.ndarray  # (E,) the face that runs along v -> u


def _complex(ch: Chain) -> _Complex:
    """Vertex ``j n + i`` is node ``i`` of panel ``j``. The closed surface (the sheet of
    triangles, the base and the top panel) is oriented outward; its faces are numbered
    sheet first, then the base, then the top panel."""
    n, N = ch.n, ch.num_modules
    i = np.arange(n)
    j = np.arange(N + 1)[:, None]
    m = np.arange(N)[:, None]
    chi = np.asarray(ch.chirality)[:, None]
    panel_edges = np.stack([j * n + i, j * n + (i + 1) % n], -1).reshape(-1, 2)
    vertical = np.stack([m * n + i, (m + 1) * n + i], -1).reshape(-1, 2)
    diagonal = np.stack([m * n + i + 0 * chi, (m + 1) * n + (i + chi) % n], -1).reshape(-1, 2)
    edges = np.concatenate([panel_edges, vertical, diagonal])
    kinds = ["panel"] * len(panel_edges) + ["vertical"] * len(vertical) + ["diagonal"] * len(
        diagonal)
    panels = j * n + i
    panels[0] = panels[0, (-i) % n]  # the base seen from below
    s = (chi + 1) // 2  # the diagonal of module m joins lower node i to upper node i + chi

    def lower(k):
        return m * n + k % n

    def upper(k):
        return (m + 1) * n + k % n

    below = np.stack([lower(i), lower(i + 1), upper(i + s)], -1)  # on a lower panel edge
    above = np.stack([lower(i), upper(i + s), upper(i + s - 1)], -1)  # on an upper panel edge
    sheet = np.concatenate([below, above], axis=1).reshape(-1, 3)
    runs = {}
    for f, face in enumerate([*sheet, panels[0], panels[-1]]):
        for a, b in zip(face, np.roll(face, -1)):
            runs[int(a), int(b)] = f
    left = np.array([runs[int(u), int(v)] for u, v in edges])
    right = np.array([runs[int(v), int(u)] for u, v in edges])
    return _Complex(edges, kinds, panels, sheet, left, right)


def _normals(points):
    """Unit normals ``(..., 3)`` of polygons ``(..., k, 3)`` (Newell's formula: the right-hand
    normal of the counterclockwise order)."""
    nrm = np.sum(np.cross(points, np.roll(points, -1, axis=-2)), axis=-2)
    return nrm / np.linalg.norm(nrm, axis=-1, keepdims=True)


def fold_angles(ch: Chain, nodes) -> np.ndarray:
    """Fold angle (degrees, FOLD's sign: positive valley, negative mountain) of every FOLD edge
    ``(..., E)`` at nodes ``(..., N+1, n, 3)``: the signed angle between the outward normals
    of the two faces of the closed surface (sheet, base and top panel) that meet there, 0 where
    they are coplanar, negative where the edge is convex seen from outside. An edge of an
    intermediate panel takes the angle between the sheet triangles above and below it."""
    return _fold_angles(_complex(ch), nodes)


def _fold_angles(cx: _Complex, nodes) -> np.ndarray:
    x = np.asarray(nodes, float).reshape(*np.shape(nodes)[:-3], -1, 3)
    faces = np.concatenate([_normals(x[..., cx.sheet, :]),
                            _normals(x[..., cx.panels[[0, -1]], :])], axis=-2)
    na, nb = faces[..., cx.left, :], faces[..., cx.right, :]
    d = x[..., cx.edges[:, 1], :] - x[..., cx.edges[:, 0], :]
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    sin = np.sum(np.cross(na, nb) * d, axis=-1)
    return -np.degrees(np.arctan2(sin, np.sum(na * nb, axis=-1)))


# --------------------------------------------------------------------------------------------
# FOLD
# --------------------------------------------------------------------------------------------


def _assignment(angles) -> list:
    return np.where(angles < -_FLAT_DEG, "M", np.where(angles > _FLAT_DEG, "V", "F")).tolist()


def fold_document(ch: Chain, positions, rotations, *, times=None, titles=None, energies=None,
                  title: str = "Kresling chain", classes=("singleModel",), unit: str = "unit",
                  scale: float = 1.0) -> dict:
    """A FOLD document (a dict to write with `write_fold`) of ``K`` poses of a chain, one frame
    each (frame 0 at the top level, the others in ``file_frames``, inheriting the complex).

    **Arguments:**

    - `ch`: the `Chain`.
    - `positions`, `rotations`: poses ``(K, N+1, 3)``, ``(K, N+1, 3, 3)``, base first.
    - `times`: ``(K,)`` times of the frames (``frame_kresling:time``), or None.
    - `titles`: ``K`` frame titles; `energies`: ``(K,)`` energies (``frame_kresling:energy``).
    - `title`, `classes`: ``file_title`` and ``file_classes``.
    - `unit`, `scale`: coordinates are node positions times `scale` (in stress-free module
      heights ``h0`` at the default 1), in `unit` (``frame_unit``; default ``"unit"``: no
      physical unit).

    **Returns:** the document; docs/exchange.md sets out its fields.
    """
    p, R = np.asarray(positions, float), np.asarray(rotations, float)
    if p.ndim != 3 or R.ndim != 4 or len(p) != len(R) or len(p) == 0:
        raise ValueError(f"positions and rotations must be (K, N+1, 3) and (K, N+1, 3, 3) with "
                         f"K >= 1, got {p.shape} and {R.shape}")
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a positive finite number, got {scale!r}")
    nodes, _, strains = chain_geometry(ch, p, R)
    bad = np.nonzero(~np.all(np.isfinite(nodes), axis=(1, 2, 3)))[0]
    if bad.size:
        raise ValueError(f"frame {int(bad[0])} has non-finite node positions (a failed run?)")
    cx = _complex(ch)
    angles = _fold_angles(cx, nodes)
    coords = (nodes * scale).reshape(len(p), -1, 3)
    zero = np.zeros((len(p), len(cx.edges) - strains.shape[-1]))
    strains = np.concatenate([zero, strains], axis=-1)  # panel edges are rigid
    N = ch.num_modules
    doc = {
        "file_spec": FOLD_SPEC,
        "file_creator": f"kresling_jax {__version__}",
        "file_title": title,
        "file_classes": list(classes),
        "kresling:design": {"n": ch.n, "R0": float(ch.R0), "num_modules": N,
                            "delta0_deg": np.degrees(np.asarray(ch.delta0, float)).tolist(),
                            "chirality": list(ch.chirality)},
        "frame_classes": ["foldedForm"],
        "frame_attributes": ["3D", "manifold" if N == 1 else "nonManifold", "convexFaces",
                             "noCuts", "noJoins"],
        "frame_unit": unit,
        "edges_vertices": cx.edges.tolist(),
        "edges_kresling:kind": cx.kinds,
        "faces_vertices": [*cx.panels.tolist(), *cx.sheet.tolist()],
        "faces_kresling:kind": ["panel"] * (N + 1) + ["sheet"] * len(cx.sheet),
    }
    first = _assignment(angles[0])
    frames = []
    for k in range(len(p)):
        frame = {} if k == 0 else {"frame_parent": 0, "frame_inherit": True}
        if titles is not None:
            frame["frame_title"] = str(titles[k])
        if times is not None:
            frame["frame_kresling:time"] = float(times[k])
        if energies is not None:
            frame["frame_kresling:energy"] = float(energies[k])
        frame["vertices_coords"] = coords[k].tolist()
        assignment = _assignment(angles[k])
        if k == 0 or assignment != first:
            frame["edges_assignment"] = assignment
        frame["edges_foldAngle"] = angles[k].tolist()
        frame["edges_kresling:strain"] = strains[k].tolist()
        frames.append(frame)
    doc.update(frames[0])
    if len(frames) > 1:
        doc["file_frames"] = frames[1:]
    return doc


def state_fold(ch: Chain, pose, *, title: str = "Kresling chain", **kwargs) -> dict:
    """A one-frame FOLD document of one pose (any form of `kresling_jax.plotting.chain_poses`:
    centres and rotations, a full or axial state, generalized coordinates). Keyword arguments
    go to `fold_document` (`unit`, `scale`)."""
    p, R = chain_poses(ch, pose)
    return fold_document(ch, p[None], R[None], title=title, **kwargs)


def trajectory_fold(solution, ch: Chain, *, every: int = 1, title: str | None = None,
                    **kwargs) -> dict:
    """A FOLD animation of a trajectory: one frame per saved time (every `every`-th one), its
    time in ``frame_kresling:time``, its total energy in ``frame_kresling:energy``.

    **Arguments:** `solution` (a `Solution`, full or axial model, or a `SavedRun`), `ch` its
    `Chain`, `every` (a positive integer, default 1: every saved time), `title`; keyword
    arguments go to `fold_document` (`unit`, `scale`).
    """
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ValueError(f"every must be a positive integer, got {every!r}")
    idx = np.arange(0, len(np.asarray(solution.ts)), every)
    p, R = trajectory_poses(solution, idx)
    ts = np.asarray(solution.ts, float)[idx]
    return fold_document(ch, p, R, times=ts, energies=np.asarray(solution.energy, float)[idx],
                         titles=[f"t = {t:.6g}" for t in ts], classes=("singleModel",
                                                                        "animation"),
                         title=title or f"Kresling chain of {ch.num_modules} modules", **kwargs)


def stable_states_fold(mod, states=None, **kwargs) -> dict:
    """A FOLD document of the stable states of one module (`kresling_jax.stable_states`): the
    stress-free state, then the second stable state where there is one, each at rest, its
    strain energy in ``frame_kresling:energy``.

    **Arguments:** `mod` (a `KreslingModule`), `states` (its `StableStates`; computed when
    None); keyword arguments go to `fold_document` (`unit`, `scale`).
    """
    from .statics import stable_states

    s = stable_states(mod) if states is None else states
    rows = [("stress-free state", s.extended_height, s.extended_phi, s.extended_energy)]
    if bool(s.has_other):
        rows.append(("second stable state", s.other_height, s.other_phi, s.other_energy))
    ch = chain(mod)
    poses = [chain_poses(ch, np.array([[float(h), float(phi), 0.0, 0.0]])) for _, h, phi, _ in
             rows]
    titles = [f"{name}: height {float(h):.6g}, twist {math.degrees(float(phi)):.6g} deg"
              for name, h, phi, _ in rows]
    return fold_document(ch, np.stack([q[0] for q in poses]), np.stack([q[1] for q in poses]),
                         titles=titles, energies=[float(e) for *_, e in rows],
                         title="stable states of a Kresling module", **kwargs)


def write_fold(path, document: dict) -> Path:
    """Write a FOLD document (compact JSON, written whole: `kresling_jax._io`)."""
    text = json.dumps(document, allow_nan=False, separators=(",", ":"), ensure_ascii=False)
    return _io.atomic_write_bytes(path, (text + "\n").encode())


class FoldFrames(NamedTuple):
    """The frames of a FOLD file, as read by `read_fold` (``K`` frames, ``V`` vertices, ``E``
    edges): `coords` ``(K, V, 3)``, `times` ``(K,)`` (NaN where a frame has no
    ``frame_kresling:time``), `fold_angles` and `strains` ``(K, E)`` (NaN where absent),
    `assignment` ``(K, E)`` strings, `edges` ``(E, 2)``, `faces` (lists of vertex indices)
    and `titles` (``K``)."""

    coords: np.ndarray
    times: np.ndarray
    fold_angles: np.ndarray
    strains: np.ndarray
    assignment: np.ndarray
    edges: np.ndarray
    faces: list
    titles: list


def read_fold(path) -> FoldFrames:
    """Read the frames of a FOLD file (frame 0 at the top level, the others in
    ``file_frames``; a frame with ``frame_inherit`` takes what it lacks from its
    ``frame_parent``)."""
    doc = json.loads(Path(path).read_text(encoding="utf-8"))
    raw = [{k: v for k, v in doc.items() if k != "file_frames"}, *doc.get("file_frames", [])]

    def resolved(k, seen=()):
        frame = raw[k]
        if not frame.get("frame_inherit") or k in seen:
            return frame
        return {**resolved(int(frame.get("frame_parent", 0)), (*seen, k)), **frame}

    frames = [resolved(k) for k in range(len(raw))]
    if "vertices_coords" not in frames[0] or "edges_vertices" not in frames[0]:
        raise ValueError(f"{path}: not a FOLD file with vertices_coords and edges_vertices")
    num_edges = len(frames[0]["edges_vertices"])

    def column(key):
        return np.array([f.get(key, [math.nan] * num_edges) for f in frames], float)

    return FoldFrames(
        coords=np.array([f["vertices_coords"] for f in frames], float),
        times=np.array([f.get("frame_kresling:time", math.nan) for f in frames], float),
        fold_angles=column("edges_foldAngle"), strains=column("edges_kresling:strain"),
        assignment=np.array([f.get("edges_assignment", ["U"] * num_edges) for f in frames]),
        edges=np.array(frames[0]["edges_vertices"], int),
        faces=frames[0].get("faces_vertices", []), titles=[f.get("frame_title") for f in frames])


# --------------------------------------------------------------------------------------------
# Meshes: STL and glTF
# --------------------------------------------------------------------------------------------


class Mesh(NamedTuple):
    """Triangles of a pose: `vertices` ``(N+1) n × 3`` (the nodes, vertex ``j n + i`` node
    ``i`` of panel ``j``), `triangles` ``(F, 3)`` (counterclockwise seen from outside the
    tube), `part` ``(F,)`` the index in `names` of each triangle's part: panel ``j`` (its
    ``n - 2`` triangles, a fan from node 0) is part ``j``, the sheet of module ``j`` part
    ``N + 1 + j``."""

    vertices: np.ndarray
    triangles: np.ndarray
    part: np.ndarray
    names: list


def panel_mesh(ch: Chain, pose, *, sheet: bool = False, scale: float = 1.0) -> Mesh:
    """The panels of a pose (any form of `kresling_jax.plotting.chain_poses`) as triangles,
    with the ``2n`` triangles of each module's sheet when `sheet`; coordinates times
    `scale`."""
    p, R = chain_poses(ch, pose)
    nodes = chain_geometry(ch, p, R)[0]
    cx = _complex(ch)
    n, N = ch.n, ch.num_modules
    k = np.arange(1, n - 1)
    fans = np.stack([np.broadcast_to(cx.panels[:, :1], (N + 1, n - 2)), cx.panels[:, k],
                     cx.panels[:, k + 1]], -1)
    tris, part = [fans.reshape(-1, 3)], [np.repeat(np.arange(N + 1), n - 2)]
    names = [f"panel {j}" for j in range(N + 1)]
    if sheet:
        tris.append(cx.sheet)
        part.append(N + 1 + np.repeat(np.arange(N), 2 * n))
        names += [f"sheet of module {j + 1}" for j in range(N)]
    return Mesh(nodes.reshape(-1, 3) * scale, np.concatenate(tris), np.concatenate(part), names)


def stl_bytes(mesh: Mesh) -> bytes:
    """A binary STL of a `Mesh`: an 80-byte header, the triangle count, then per triangle its
    unit normal and three corners (float32, little-endian)."""
    corners = mesh.vertices[mesh.triangles]
    record = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])
    data = np.zeros(len(corners), record)
    data["normal"] = _normals(corners)
    data["corners"] = corners
    header = f"kresling_jax {__version__} binary STL".encode().ljust(80, b" ")
    return header + np.uint32(len(corners)).tobytes() + data.tobytes()


def write_mesh(path, ch: Chain, pose, *, sheet: bool = False, scale: float = 1.0) -> Path:
    """Write the panels of a pose (`panel_mesh`) as a binary STL (``.stl``, one solid) or as
    glTF (``.glb`` binary, or ``.gltf`` with its buffers embedded), one named mesh per panel
    (and per module's sheet). glTF needs ``trimesh``; its unit is the metre, so set `scale` to
    ``h0`` in metres for a real size. Returns the path written."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".stl", ".glb", ".gltf"):
        raise ValueError(f"path must end in .stl, .glb or .gltf, got {path.name!r}")
    mesh = panel_mesh(ch, pose, sheet=sheet, scale=scale)
    if suffix == ".stl":
        return _io.atomic_write_bytes(path, stl_bytes(mesh))
    try:
        import trimesh
    except ImportError as err:
        raise ImportError(f"writing glTF needs trimesh: {MESH_INSTALL}") from err
    scene = trimesh.Scene()
    colours = {"panel": (200, 185, 138, 255), "sheet": (120, 150, 190, 160)}
    for k, name in enumerate(mesh.names):
        tris = mesh.triangles[mesh.part == k]
        used, local = np.unique(tris, return_inverse=True)
        part = trimesh.Trimesh(mesh.vertices[used], local.reshape(-1, 3), process=False)
        part.visual.face_colors = colours[name.split()[0]]
        scene.add_geometry(part, geom_name=name, node_name=name)
    if suffix == ".glb":
        data = scene.export(file_type="glb")
    else:
        files = trimesh.exchange.gltf.export_gltf(scene, embed_buffers=True)
        data = files["model.gltf"]
    return _io.atomic_write_bytes(path, data)


# --------------------------------------------------------------------------------------------
# Run directories
# --------------------------------------------------------------------------------------------


def chain_from_metadata(meta: dict) -> Chain:
    """The `Chain` that `kresling_jax._io.chain_metadata` described (a run's
    ``trajectory.npz`` holds it under ``scene.chain``): modules, damping, mass, contact,
    inertia and defects."""
    N = int(meta["num_modules"])
    per = {k: np.broadcast_to(np.asarray(meta[k], float), (N,)) for k in
           ("delta0_deg", "r_k", "r_c", "damping_scale")}
    chis = np.broadcast_to(np.asarray(meta["chirality"], int), (N,))
    mods = [module(n=int(meta["n"]), R0=float(meta["R0"]),
                   delta0=math.radians(per["delta0_deg"][j]), r_k=float(per["r_k"][j]),
                   r_c=float(per["r_c"][j]), chirality=int(chis[j])) for j in range(N)]
    factor = float(meta["inertia_factor"])
    rule = next((k for k, v in INERTIA_FACTORS.items() if v == factor), "disk")
    ch = chain(mods, damping_scale=[float(x) for x in per["damping_scale"]],
               damping_rule=str(meta["damping_rule"]), mass=float(meta["mass"]),
               contact_stiffness=float(meta["contact_stiffness"]),
               thickness=float(meta["thickness"]), inertia=rule)
    if INERTIA_FACTORS[rule] != factor:
        ch = eqx.tree_at(lambda c: c.inertia_factor, ch, np.asarray(factor, ch.R0.dtype))
    for d in meta.get("defects", []):
        ch = ch.with_defect(module=int(d["module"]) - 1, family=d["family"],
                            truss=int(d["truss"]), stiffness=d["stiffness"],
                            damping=d["damping"])
    return ch


class SavedRun(eqx.Module):
    """A run read back from its directory (`read_run`): its `chain`, its trajectory in the
    fields of a `Solution` that the views and exports read (`model`, `ts`, `ys`, `positions`,
    `euler`, `module_heights`, `energy`; NumPy arrays) and the scene's `name`,
    `description` and `outcome` (one word per module; empty when the run wrote no
    ``summary.json``)."""

    chain: Chain
    ts: np.ndarray
    ys: np.ndarray
    positions: np.ndarray
    euler: np.ndarray
    module_heights: np.ndarray
    energy: np.ndarray
    model: str = eqx.field(static=True)
    name: str = eqx.field(static=True)
    description: str = eqx.field(static=True)
    outcome: tuple = eqx.field(static=True)


def read_run(run_dir) -> SavedRun:
    """Read a ``kresling run`` directory: ``trajectory.npz`` (with its metadata) and, where
    present, ``summary.json``."""
    run_dir = Path(run_dir)
    npz = run_dir / "trajectory.npz"
    if not npz.is_file():
        raise ValueError(f"{run_dir} holds no trajectory.npz (a directory `kresling run` "
                         "wrote)")
    meta = _io.load_metadata(npz)
    with np.load(npz, allow_pickle=False) as f:
        arrays = {k: np.asarray(f[k]) for k in ("ts", "states", "positions", "euler_rad",
                                                "module_heights", "energy", "model")}
    summary_path = run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    scene = meta["scene"]
    return SavedRun(chain=chain_from_metadata(scene["chain"]), ts=arrays["ts"],
                    ys=arrays["states"], positions=arrays["positions"],
                    euler=arrays["euler_rad"], module_heights=arrays["module_heights"],
                    energy=arrays["energy"], model=str(arrays["model"]),
                    name=str(scene.get("name", run_dir.name)),
                    description=str(scene.get("description", "")),
                    outcome=tuple(summary.get("outcome", ())))
