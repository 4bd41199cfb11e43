"""The chunk store of a map's output directory: a manifest with the map's fingerprint, one file
per finished chunk, the finished map.

A chunk is keyed by its content, not by who computed it: the fingerprint of the map's arguments
(which fix every cell and the chunk boundaries) and its cell range ``[start, stop)``. A chunk
written by a run on any number of devices or processes is therefore valid for any other run of
the same map. Every file is written atomically (temporary file and rename), so a run killed at
any point leaves only whole files; an unreadable or foreign chunk file is recomputed.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path

import numpy as np

from .. import _io


def _fingerprint(config: dict) -> str:
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:16]


class _ChunkStore:
    """The files of a map in `out_dir`: ``manifest.json`` (fingerprint and arguments) and
    ``chunk_NNNNN.npz`` (per-cell results of the cells ``[start, stop)``, with the
    fingerprint); `basin_map` adds ``basin.npz`` (the finished map, `save`)."""

    def __init__(self, out_dir: str | Path, fingerprint: str, config: dict):
        self.out_dir, self.fingerprint, self.config = Path(out_dir), fingerprint, config

    def open(self) -> None:
        """Create the directory and its manifest, or check that the manifest there is this
        map's (`ValueError` otherwise)."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        manifest = self.out_dir / "manifest.json"
        if manifest.exists():
            old = json.loads(manifest.read_text())
            if old.get("fingerprint") != self.fingerprint:
                raise ValueError(f"out_dir {self.out_dir} holds chunks of a different map "
                                 "(other arguments); use a new directory")
        else:
            _io.save_json(manifest, dict(fingerprint=self.fingerprint, config=self.config))

    def path(self, index: int) -> Path:
        return self.out_dir / f"chunk_{index:05d}.npz"

    def read(self, index: int, start: int, stop: int, keys) -> dict | None:
        """The arrays `keys` of chunk `index` (cells ``[start, stop)``) if its file holds this
        map's chunk, else None. Files written before the cell range was recorded are taken
        when their length matches."""
        path = self.path(index)
        if not path.exists():
            return None
        try:
            with np.load(path, allow_pickle=False) as f:
                if str(f["fingerprint"]) != self.fingerprint:
                    return None
                if "start" in f.files and (int(f["start"]), int(f["stop"])) != (start, stop):
                    return None
                if f["label"].shape[0] != stop - start:
                    return None
                return {k: f[k] for k in keys}
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
            return None  # unreadable chunk (truncated, empty, foreign): recompute it

    def write(self, index: int, start: int, stop: int, arrays: dict) -> None:
        _io.save_npz(self.path(index), fingerprint=np.asarray(self.fingerprint),
                     start=np.asarray(start), stop=np.asarray(stop), **arrays)
