"""Safe, self-describing file output.

Every result file is written atomically (temporary file, then rename), so an interrupted run
never leaves a half-written file that a later run would trust. Data files (``.npz``) carry a
``metadata`` entry, a JSON string (`save_described_npz`, read back with `load_metadata`): the
package version, what the file holds, the unit of every array, the conventions behind the
numbers, and whatever set-up the writer adds (`scene_metadata`, `chain_metadata`,
`module_metadata` turn the package's parameter objects into readable dictionaries, angles in
degrees).
"""

from __future__ import annotations

import contextlib
import functools
import io
import json
import math
import os
import secrets
from pathlib import Path

import numpy as np

from ._version import __version__


def atomic_write_bytes(path: str | Path, data: bytes, *, durable: bool = True) -> Path:
    """Write `data` to `path` whole: to a temporary file in the same folder, renamed into place,
    so that a concurrent reader finds the old file, the new one or none, never part of one, and
    an interrupted write leaves no half-written file. The folder is created if missing; the
    file gets the permissions `open` gives (the umask applies). With `durable` (default) the
    data reach the disk before the rename (`os.fsync`); caches, which can be rebuilt, skip it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(6)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            if durable:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:  # re-raised once the temporary file is gone
        tmp.unlink(missing_ok=True)
        raise
    return path


def save_npz(path: str | Path, **arrays) -> Path:
    """`numpy.savez` written atomically."""
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    return atomic_write_bytes(path, buf.getvalue())


def save_json(path: str | Path, obj) -> Path:
    return atomic_write_bytes(path, (json.dumps(obj, indent=2) + "\n").encode())


def save_figure(path: str | Path, fig, **kwargs) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format=Path(path).suffix.lstrip(".") or "png", **kwargs)
    return atomic_write_bytes(path, buf.getvalue())


def prepare_out_dir(out: str | Path, force: bool, *, resume: bool = False) -> Path:
    """Create the output directory `out` (``--out``) and check that it takes files: one probe
    file is written and deleted, so that a directory that cannot be written is found before
    any computation, not after it. A directory that already holds files is refused unless
    `force` (overwrite them) or `resume` (a computation that picks up what is there). Errors
    are `ValueError`s naming ``--out``; a directory this call created is removed again when
    the probe fails."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not (force or resume):
        raise ValueError(f"--out {out} already holds results; pass --force to overwrite them")
    made = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"--out {out} cannot be created: {err.strerror or err}") from None
    probe = out / f".kresling-write-probe-{os.getpid()}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        if made:
            with contextlib.suppress(OSError):
                out.rmdir()
        raise ValueError(f"--out {out} is not writable ({err.strerror or err}); choose "
                         "another directory") from None
    return out


def remove_if_empty(out: str | Path) -> bool:
    """Remove the directory `out` if it exists and is empty; **returns** whether it did."""
    out = Path(out)
    try:
        out.rmdir()
    except OSError:  # absent, not empty, or not ours to remove
        return False
    return True


# --------------------------------------------------------------------------------------------
# Self-describing data files
# --------------------------------------------------------------------------------------------

# Units of the nondimensional model (docs/model.md, "Units and symbols").
UNITS_NOTE = ("nondimensional: lengths in stress-free module heights h0, energies in k_a h0^2 "
              "(k_a the vertical truss stiffness), time in sqrt(m/k_a) (m the panel mass), "
              "angles in radians unless a key ends in _deg")

CONVENTIONS = {
    "frame": "space frame: z along the chain axis; the base panel (panel 0) is fixed at the "
             "origin with R = I; free panels are 1..N, bottom first",
    "nodes": "node i of a panel sits at R0 (cos 2 pi i/n, sin 2 pi i/n, 0) in the panel's body "
             "frame; vertical truss i joins lower node i to upper node i, diagonal truss i "
             "joins lower node i to upper node i + chirality",
    "euler_angles": "3-2-1 (z, then y', then x''), stored in the order (gamma, beta, alpha), "
                    "R = Rz(gamma) Ry(beta) Rx(alpha), radians; gamma unwrapped along time",
    "quaternion": "unit quaternion (w, x, y, z), scalar first, rotating body to space "
                  "(a body vector b sits at p + R b)",
    "twist": "a module's relative twist phi is the upper panel's twist minus the lower one's; "
             "phi = chirality * delta0 at rest",
    "compression": "initial height of a module as a fraction of its stress-free height "
                   "(1 = not compressed, > 1 = extended)",
}

AXIAL_STATE_LAYOUT = ("per free panel j = 1..N (bottom first): [z, twist, z rate, twist rate]: "
                      "absolute height of panel j's centre (h0), absolute twist of panel j "
                      "(rad), their time derivatives (h0 and rad per time unit)")
FULL_STATE_LAYOUT = ("per free panel j = 1..N (bottom first), 13 entries: [p (3): centre (h0), "
                     "q (4): unit quaternion (w, x, y, z) body to space, v (3): velocity of the "
                     "centre (h0 per time unit), omega_B (3): body-frame angular velocity (rad "
                     "per time unit)]")


def package_info() -> dict:
    """``{"package": "kresling_jax", "version": ...}``."""
    return {"package": "kresling_jax", "version": __version__}


def _jsonable(x):
    """Arrays and NumPy scalars as JSON values (lists, numbers; NaN/Inf become None)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (str, bool, int)) or x is None:
        return x
    if isinstance(x, float):
        return x if np.isfinite(x) else None
    arr = np.asarray(x)
    if arr.dtype.kind in "biu":
        return arr.tolist()
    if arr.dtype.kind == "f":
        return _jsonable(np.where(np.isfinite(arr), arr, np.nan).tolist()) if arr.ndim else (
            float(arr) if np.isfinite(arr) else None)
    return str(x)


def module_metadata(mod) -> dict:
    """A `KreslingModule` as a readable dict (``delta0_deg`` in degrees)."""
    return {"n": int(mod.n), "R0": float(mod.R0), "delta0_deg": math.degrees(float(mod.delta0)),
            "r_k": float(mod.r_k), "r_c": float(mod.r_c), "chirality": int(mod.chirality)}


def _degrees(x):
    return np.degrees(np.asarray(x, float))


@functools.cache
def _derived_program():
    import equinox as eqx

    def derived(ch):
        return {"zeta": ch.zeta, "inertia_body": ch.inertia_body}

    return eqx.filter_jit(derived)


def _derived_chain_values(ch) -> dict:
    """The chain's damping coefficients ``zeta`` and panel inertia ``inertia_body``, as NumPy
    arrays, computed in one compiled program (operation by operation, each
    would compile on its own on a cold cache)."""
    import jax

    return jax.device_get(_derived_program()(ch))


def chain_metadata(ch) -> dict:
    """A `Chain` as a readable dict: every field (``delta0`` as ``delta0_deg``, degrees), the
    damping coefficient ``zeta`` of each module, the panel inertia, and its defects (trusses
    whose stiffness or damping factor is not 1)."""
    import dataclasses

    out = {}
    for f in dataclasses.fields(ch):
        v = getattr(ch, f.name)
        if f.name in ("k_vertical", "k_diagonal", "c_vertical", "c_diagonal"):
            continue
        if f.name == "delta0":
            out["delta0_deg"] = _jsonable(_degrees(v))
        else:
            out[f.name] = _jsonable(v)
    out["num_modules"] = int(ch.num_modules)
    out.update({k: _jsonable(v) for k, v in _derived_chain_values(ch).items()})
    defects = []
    for fam in ("vertical", "diagonal"):
        k, c = np.asarray(getattr(ch, f"k_{fam}")), np.asarray(getattr(ch, f"c_{fam}"))
        for j, i in zip(*np.nonzero((k != 1) | (c != 1))):
            defects.append({"module": int(j) + 1, "family": fam, "truss": int(i),
                            "stiffness": float(k[j, i]), "damping": float(c[j, i])})
    out["defects"] = defects
    out["defects_note"] = "module 1 = bottom; trusses 0-based; factors of the intact values"
    return out


def scene_metadata(sc) -> dict:
    """A `Scene` as a readable dict: every field (the chain by `chain_metadata`), kicks as
    ``velocities`` (h0 per time unit) and ``omegas`` (rad per time unit)."""
    import dataclasses

    out = {}
    for f in dataclasses.fields(sc):
        v = getattr(sc, f.name)
        out[f.name] = chain_metadata(v) if f.name == "chain" else _jsonable(v)
    out["units"] = {k: u for k, u in SCENE_UNITS.items() if k in out or k in out["chain"]}
    return out


# Units of the scene and chain fields `scene_metadata` writes.
SCENE_UNITS = {
    "R0": "h0", "delta0_deg": "degrees", "compression": "fraction of the stress-free height",
    "velocities": "h0 per time unit (initial panel velocities, kicks)",
    "omegas": "rad per time unit (initial panel angular velocities, kicks; frame: kick_frame "
              "where given, else space frame)",
    "t1": "time units sqrt(m/k_a)", "settle_tol": "max |dy/dt| of the steady-state stop",
    "mass": "panel mass m (the unit of mass)", "zeta": "damping coefficient per module",
    "inertia_body": "m h0^2 (principal moments of a panel, body frame)",
    "contact_stiffness": "k_a (panel-contact stiffness)", "thickness": "h0 (contact thickness)",
    "r_k": "dimensionless (k_b/k_a)", "r_c": "dimensionless (c_b/c_a)",
    "damping_scale": "dimensionless (factor of the damping rule)",
}


def save_described_npz(path: str | Path, arrays: dict, *, units: dict, description: str,
                       **metadata) -> Path:
    """Write `arrays` to an ``.npz`` file (atomically) with a ``metadata`` entry: a JSON string
    holding `description`, `units` (one entry for every array: a missing one is an error),
    the package version, the unit system, and the keyword arguments `metadata` (any
    JSON-serialisable values; arrays are converted). Read it back with `load_metadata`."""
    if "metadata" in arrays:
        raise ValueError("'metadata' is reserved for the description entry")
    missing = sorted(set(arrays) - set(units))
    extra = sorted(set(units) - set(arrays))
    if missing or extra:
        raise ValueError(f"units must name every array exactly: missing {missing}, "
                         f"unknown {extra}")
    meta = {**package_info(), "description": description, "unit_system": UNITS_NOTE,
            "units": dict(units), **metadata}
    text = json.dumps(_jsonable(meta), indent=1, allow_nan=False, ensure_ascii=False)
    return save_npz(path, metadata=np.asarray(text), **arrays)


def load_metadata(path: str | Path) -> dict:
    """The ``metadata`` dict of a file written by `save_described_npz`."""
    with np.load(path, allow_pickle=False) as f:
        if "metadata" not in f:
            raise ValueError(f"{path} has no metadata entry")
        return json.loads(str(f["metadata"]))
