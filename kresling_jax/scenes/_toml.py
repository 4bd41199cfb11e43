"""Scenes from TOML files and dictionaries (`load_scene`, `scene_from_dict`), and the presets by
name (`get_scene`)."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

from .._checks import check_compression, check_delta0, check_duration, check_real, check_sides
from .._presets import PRESETS
from ..geometry import DAMPING_RULES, INERTIA_RULES, TRUSS_FAMILIES, chain, module
from ..units import Units, units_from_table
from ._scene import Scene, scene

_TOML_KEYS = {
    "name": str, "description": str, "modules": int, "n": int, "R0": float,
    "delta0_deg": (float, list), "r_k": (float, list), "r_c": (float, list),
    "chirality": (int, list), "damping_scale": (float, list), "damping_rule": str,
    "mass": float, "contact_stiffness": float, "thickness": float,
    "compression": (float, list), "twist_rule": str, "t1": float, "num_saves": int,
    "settle_tol": float, "kicks": list, "defects": list, "inertia": str, "kick_frame": str,
    "gravity": float, "payload_mass": float, "payload_inertia": (float, list),
    "panel_loads": list, "base_motion": dict, "units": dict,
}
_DEFECT_KEYS = {"module", "family", "trusses", "stiffness", "damping"}
# Ranges of the numeric keys (docs/model.md, "Allowed ranges"): (low, high, low open, high open).
_RANGES = {
    "R0": (0.0, None, True, False), "r_k": (0.0, None, True, False),
    "r_c": (0.0, None, False, False), "damping_scale": (0.0, None, False, False),
    "mass": (0.0, None, True, False), "contact_stiffness": (0.0, None, False, False),
    "thickness": (0.0, 1.0, True, True), "settle_tol": (0.0, None, True, False),
}
# Angles of the tables: degrees under `KEY_deg`; the bare key is refused.
_ANGLE_KEYS = ("phase",)


def _key(name) -> str:
    return f"scene key {name!r}"


def _check_range(name, value):
    low, high, low_open, high_open = _RANGES[name]
    check_real(_key(name), value, low=low, high=high, low_open=low_open, high_open=high_open)


def _per_module(name, value, N):
    if isinstance(value, list):
        if len(value) != N:
            raise ValueError(f"scene key {name!r} must have {N} entries (one per module), "
                             f"got {len(value)}")
        return value
    return [value] * N


def _check_type(key, value, types):
    types = types if isinstance(types, tuple) else (types,)
    ok = any(
        (t is float and isinstance(value, (int, float)) and not isinstance(value, bool))
        or (t is int and isinstance(value, int) and not isinstance(value, bool))
        or (t in (str, list, dict) and isinstance(value, t))
        for t in types
    )
    if not ok:
        allowed = " or ".join("number" if t is float else t.__name__ for t in types)
        raise ValueError(f"scene key {key!r} must be {allowed}, got {value!r}")


def scene_from_dict(data: dict, *, default_name: str = "custom") -> Scene:
    """Build a scene from the dictionary form of a TOML scene (see `load_scene`)."""
    if not isinstance(data, dict):
        raise ValueError("a scene must be a table of keys")
    unknown = set(data) - set(_TOML_KEYS)
    if unknown:
        raise ValueError(f"unknown scene keys {sorted(unknown)}; allowed: {sorted(_TOML_KEYS)}")
    for key, value in data.items():
        _check_type(key, value, _TOML_KEYS[key])
    if "units" in data:  # checked here, read by `scene_units`: a scene itself is nondimensional
        units_from_table(data["units"], where="scene table [units]")
    name = data.get("name", default_name)
    # `kresling run` makes a directory of the name: one plain path component only.
    if not name or name in (".", "..") or any(c in name for c in "/\\\0"):
        raise ValueError(f"scene key 'name' must be a non-empty name without '/', '\\' or "
                         f"NUL (it names the output directory), got {name!r}")
    N = data.get("modules", 1)
    if N < 1 or N > 4096:
        raise ValueError(f"scene key 'modules' must be in [1, 4096], got {N}")
    n = check_sides(_key("n"), data.get("n", 8))
    deltas = _per_module("delta0_deg", data.get("delta0_deg", 55.0), N)
    rks = _per_module("r_k", data.get("r_k", 1.0), N)
    rcs = _per_module("r_c", data.get("r_c", 1.0), N)
    chis = _per_module("chirality", data.get("chirality", 1), N)
    for key, vals in (("delta0_deg", deltas), ("r_k", rks), ("r_c", rcs)):
        for v in vals:
            _check_type(key, v, float)
    check_delta0(_key("delta0_deg"), deltas, n, degrees=True)
    for key, vals in (("r_k", rks), ("r_c", rcs)):
        _check_range(key, vals)
    for key in _RANGES:
        if key in data and key not in ("r_k", "r_c"):
            _check_range(key, data[key])
    if "compression" in data:
        check_compression(_key("compression"), data["compression"])
    if "t1" in data:
        check_duration(_key("t1"), data["t1"])
    mods = [
        module(n=n, R0=float(data.get("R0", 0.917)), delta0=math.radians(d),
               r_k=float(rk), r_c=float(rc), chirality=chi)
        for d, rk, rc, chi in zip(deltas, rks, rcs, chis)
    ]
    rule = data.get("damping_rule", "critical")
    if rule not in DAMPING_RULES:
        raise ValueError(f"scene key 'damping_rule' must be one of {DAMPING_RULES}, got {rule!r}")
    damping = data.get("damping_scale", 1.0)
    inertia = data.get("inertia", "disk")
    if inertia not in INERTIA_RULES:
        raise ValueError(f"scene key 'inertia' must be one of {INERTIA_RULES}, got {inertia!r}")
    ch = chain(mods, damping_scale=damping, damping_rule=rule, mass=data.get("mass"),
               contact_stiffness=float(data.get("contact_stiffness", 0.0)),
               thickness=float(data.get("thickness", 0.02)), inertia=inertia)
    for k, d in enumerate(data.get("defects", [])):
        if not isinstance(d, dict):
            raise ValueError(f"defects[{k}] must be a table")
        unknown = set(d) - _DEFECT_KEYS
        if unknown:
            raise ValueError(f"defects[{k}] has unknown keys {sorted(unknown)}; "
                             f"allowed: {sorted(_DEFECT_KEYS)}")
        fam = d.get("family", "vertical")
        if fam not in TRUSS_FAMILIES:
            raise ValueError(f"defects[{k}].family must be one of {TRUSS_FAMILIES}, got {fam!r}")
        mod_idx = d.get("module", 1)
        if isinstance(mod_idx, bool) or not isinstance(mod_idx, int) or not 1 <= mod_idx <= N:
            raise ValueError(f"defects[{k}].module must be an integer in [1, {N}] (1-based: 1 "
                             f"is the bottom module), got {mod_idx!r}")
        trusses = _trusses(f"defects[{k}].trusses", d.get("trusses", [1]), n)
        ch = ch.with_defect(mod_idx - 1, fam, trusses, d.get("stiffness", 1.0),
                            d.get("damping", 1.0))
    kicks = data.get("kicks", [])
    for k, kick in enumerate(kicks):
        if not isinstance(kick, dict):
            raise ValueError(f"kicks[{k}] must be a table")
    panel_loads = [_angles_in_degrees(f"panel_loads[{k}]", load)
                   for k, load in enumerate(data.get("panel_loads", []))]
    base_motion = data.get("base_motion")
    if base_motion is not None:
        base_motion = _angles_in_degrees("base_motion", base_motion)
    return scene(
        ch, data.get("compression", 0.225), name=name,
        description=data.get("description", ""), twist_rule=data.get("twist_rule", "min_energy"),
        kicks=kicks, t1=float(data.get("t1", 150.0)), num_saves=data.get("num_saves", 601),
        settle_tol=data.get("settle_tol"), kick_frame=data.get("kick_frame", "space"),
        gravity=data.get("gravity", 0.0), payload_mass=data.get("payload_mass", 0.0),
        payload_inertia=data.get("payload_inertia"), panel_loads=panel_loads,
        base_motion=base_motion,
    )


def _trusses(name: str, value, n: int) -> list[int]:
    """TOML truss numbers (1-based: truss ``i`` starts at lower node ``i - 1``) as the 0-based
    indices of `kresling_jax.Chain.with_defect`."""
    items = value if isinstance(value, list) else [value]
    if not items:
        raise ValueError(f"{name} must name at least one truss, got an empty list")
    for i in items:
        if isinstance(i, bool) or not isinstance(i, int) or not 1 <= i <= n:
            raise ValueError(f"{name} must be integers in [1, {n}] (1-based: truss 1 starts "
                             f"at node 1 of the lower panel; {n} trusses per family), got "
                             f"{i!r}")
    return [i - 1 for i in items]


def _angles_in_degrees(name: str, table):
    """A load table with its angles read from ``KEY_deg`` (degrees) into ``KEY`` (radians,
    as `kresling_jax.loads.loads` takes them); a bare ``KEY`` is an error."""
    if not isinstance(table, dict):
        raise ValueError(f"{name} must be a table")
    out = dict(table)
    for key in _ANGLE_KEYS:
        if key in out:
            raise ValueError(f"{name}.{key} is no TOML key: angles in TOML files are in "
                             f"degrees, under keys ending in _deg; write {key}_deg (degrees, "
                             f"e.g. {key}_deg = 90 for a quarter period)")
        if f"{key}_deg" in out:
            deg = out.pop(f"{key}_deg")
            check_real(f"{name}.{key}_deg", deg, scalar=True, unit="degrees")
            out[key] = math.radians(float(deg))
    return out


def load_scene(path: str | Path) -> Scene:
    """Load a scene from a TOML file.

    Keys (all optional; angles in **degrees**, angular velocities in rad per unit time):
    ``name``, ``description``, ``modules`` (N, default 1), ``n`` (8), ``R0`` (0.917),
    ``delta0_deg`` (55), ``r_k`` (1), ``r_c`` (1), ``chirality`` (1) — each of these four a number
    or a list of N —, ``damping_scale`` (1), ``damping_rule`` ("critical"), ``mass`` (1),
    ``contact_stiffness`` (0), ``thickness`` (0.02), ``inertia`` ("disk" or "ring"),
    ``compression`` (0.225, number or list), ``twist_rule`` ("min_energy", "stress_free",
    "constrained_free", "constrained_held"), ``t1`` (150), ``num_saves`` (601), ``settle_tol``,
    ``kick_frame`` ("space", "body" or "euler": how every kick's ``omega`` is read), and arrays
    of tables ``[[kicks]]`` (``panel``, ``velocity``, ``omega``) and ``[[defects]]`` (``module``
    and ``trusses`` counted from 1, ``family``, ``stiffness``, ``damping`` factors).
    Loads (docs/model.md, "External loads"; all absent: none): ``gravity`` (``g >= 0`` along
    ``-E3``), ``payload_mass`` (``m_p`` on the top panel), ``payload_inertia`` (a number or 3,
    body frame), arrays of tables ``[[panel_loads]]`` (``panel`` 1..N, ``force``, ``torque``
    (3 numbers each, space frame), ``profile`` "constant", "ramp" or "harmonic",
    ``frequency``, ``phase_deg`` (degrees), ``ramp_time``) and a table ``[base_motion]``
    (``amplitude``: a number along ``E3`` or 3 numbers, ``frequency``, ``phase_deg``).
    A table ``[units]`` (``length_mm``, ``stiffness_N_per_m``, ``mass_g``; `kresling_jax.units`)
    says how the results are to be shown in physical units: it is checked here but not stored
    on the `Scene`, whose values stay nondimensional (so that scenes with and without it share
    their compiled programs); `scene_units` reads it. Modules, panels and trusses are counted
    from 1 (panel 0 is the fixed base). Ranges: docs/model.md, "Allowed ranges". Unknown keys
    are errors.
    """
    path = Path(path)
    return scene_from_dict(_read(path), default_name=path.stem)


def _read(path: Path) -> dict:
    """The table of a TOML scene file (errors name the file)."""
    if not path.is_file():
        raise FileNotFoundError(f"scene file not found: {path}")
    try:
        return tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"scene file {path} is not valid TOML: {err}") from None


def scene_units(source: str | Path) -> Units | None:
    """The physical units of a TOML scene's ``[units]`` table (`load_scene`), or None where it
    has none or `source` names a preset (nondimensional)."""
    path = Path(source)
    if not (str(source).endswith(".toml") or path.is_file()):
        return None
    data = _read(path)
    if "units" not in data:
        return None
    return units_from_table(data["units"], where=f"scene file {path} [units]")


def get_scene(name: str) -> Scene:
    """A preset by name, or a TOML scene by path (anything ending in ``.toml``)."""
    if name.endswith(".toml") or Path(name).is_file():
        return load_scene(name)
    if name not in PRESETS:
        raise ValueError(f"unknown scene {name!r}; presets: {sorted(PRESETS)} "
                         "(or give a path to a .toml file)")
    return scene_from_dict(dict(PRESETS[name], name=name))
