"""Physical units for the nondimensional model (docs/model.md, "Units and symbols", "Physical
units"): three numbers fix them, the stress-free module height ``length_mm`` (``h0``), the
vertical truss stiffness ``stiffness_N_per_m`` (``k_a``) and the panel mass ``mass_g`` (``m``).
`Units` converts every quantity kind of `KINDS` both ways; `parse_units` reads the command
line's ``length_mm=L,stiffness_N_per_m=K,mass_g=M`` or a TOML file, `units_from_table` a
``[units]`` table.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import equinox as eqx
import numpy as np

from ._checks import is_traced

UNIT_KEYS = ("length_mm", "stiffness_N_per_m", "mass_g")
NONDIMENSIONAL = "nondimensional"

# Every quantity kind: (its nondimensional unit, its physical unit). Angular frequencies go to
# cycles per second ("frequency": Ω/(2π)·√(k_a/m)); "angular_rate" keeps radians.
KINDS = {
    "length": ("h0", "mm"),
    "force": ("k_a h0", "N"),
    "torque": ("k_a h0^2", "N mm"),
    "energy": ("k_a h0^2", "mJ"),
    "stiffness": ("k_a", "N/m"),
    "time": ("sqrt(m/k_a)", "s"),
    "frequency": ("sqrt(k_a/m) (angular frequency, rad per time unit)", "Hz"),
    "angular_rate": ("rad per time unit sqrt(m/k_a)", "rad/s"),
    "eigenvalue": ("k_a/m (squared angular frequency)", "rad^2/s^2"),
    "velocity": ("h0 per time unit", "mm/s"),
    "acceleration": ("k_a h0/m", "mm/s^2"),
    "mass": ("m", "g"),
    "inertia": ("m h0^2", "g mm^2"),
    "damping": ("sqrt(k_a m) (damping coefficient)", "N s/m"),
    "dimensionless": ("1", "1"),
}


class Units(eqx.Module):
    """The physical scale of the model: a module `length_mm` high at rest (``h0``), vertical
    trusses of stiffness `stiffness_N_per_m` (``k_a``) and panels of mass `mass_g` (``m``).
    Build it with `units` (or directly: each field is checked to be a finite number > 0).

    **Fields:** `length_mm` (mm), `stiffness_N_per_m` (N/m), `mass_g` (g), scalars.

    Derived scales: time ``√(m/k_a)`` (s), force ``k_a h0`` (N), energy ``k_a h0²`` (mJ),
    frequency ``Ω/(2π) · √(k_a/m)`` (Hz, from an angular ``Ω``); `factor` gives every kind's.
    """

    length_mm: float
    stiffness_N_per_m: float
    mass_g: float

    def __check_init__(self):
        for key in UNIT_KEYS:
            _check_positive(key, getattr(self, key))

    def factor(self, kind: str):
        """The physical value of one nondimensional unit of `kind` (one of `KINDS`), in that
        kind's physical unit (`physical_unit`)."""
        L, K, M = self.length_mm, self.stiffness_N_per_m, self.mass_g
        rate = (1000.0 * K / M) ** 0.5  # √(k_a/m) in rad/s (m in kg)
        table = {
            "length": L, "force": K * L / 1000.0, "torque": K * L * L / 1000.0,
            "energy": K * L * L / 1000.0, "stiffness": K, "time": 1.0 / rate,
            "frequency": rate / (2.0 * math.pi), "angular_rate": rate, "eigenvalue": rate**2,
            "velocity": L * rate, "acceleration": L * rate**2, "mass": M, "inertia": M * L * L,
            "damping": (K * M / 1000.0) ** 0.5, "dimensionless": 1.0,
        }
        check_kind(kind)
        return table[kind]

    def to_physical(self, kind: str, value):
        """`value` (nondimensional, a number or an array) in physical units of `kind`."""
        return _scaled(value, self.factor(kind))

    def from_physical(self, kind: str, value):
        """`value` given in the physical unit of `kind` as a nondimensional number."""
        return _scaled(value, 1.0 / self.factor(kind))

    def length(self, x):
        """Heights and lengths, ``h0`` to mm."""
        return self.to_physical("length", x)

    def force(self, x):
        """Forces, ``k_a h0`` to N."""
        return self.to_physical("force", x)

    def torque(self, x):
        """Torques, ``k_a h0²`` to N·mm."""
        return self.to_physical("torque", x)

    def energy(self, x):
        """Energies, ``k_a h0²`` to mJ."""
        return self.to_physical("energy", x)

    def time(self, x):
        """Times, ``√(m/k_a)`` to s."""
        return self.to_physical("time", x)

    def frequency(self, x):
        """Angular frequencies ``Ω`` (units of ``√(k_a/m)``) to cycles per second, Hz."""
        return self.to_physical("frequency", x)

    def stiffness(self, x):
        """Stiffnesses, ``k_a`` to N/m."""
        return self.to_physical("stiffness", x)

    def velocity(self, x):
        """Velocities, ``h0`` per time unit to mm/s."""
        return self.to_physical("velocity", x)

    def as_dict(self) -> dict:
        """``{"length_mm": L, "stiffness_N_per_m": K, "mass_g": M}`` as Python floats."""
        return {key: float(getattr(self, key)) for key in UNIT_KEYS}

    def spec(self) -> str:
        """The command line's form, ``length_mm=L,stiffness_N_per_m=K,mass_g=M``."""
        return ",".join(f"{k}={v:.12g}" for k, v in self.as_dict().items())


def units(length_mm, stiffness_N_per_m, mass_g) -> Units:
    """A validated `Units` (each argument a finite number > 0; the error names it)."""
    return Units(length_mm=_number("length_mm", length_mm),
                 stiffness_N_per_m=_number("stiffness_N_per_m", stiffness_N_per_m),
                 mass_g=_number("mass_g", mass_g))


def check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise ValueError(f"unknown quantity kind {kind!r}; known: {', '.join(KINDS)}")


def unit_name(kind: str, u: Units | None) -> str:
    """The unit of `kind`: physical with `u`, nondimensional without (None)."""
    check_kind(kind)
    return KINDS[kind][0 if u is None else 1]


def physical_unit(kind: str) -> str:
    """The physical unit of `kind` (``"mm"``, ``"N"``, ``"Hz"``...)."""
    return unit_name(kind, _ANY)


def describe(u: Units | None):
    """What a result file says of its unit system: ``"nondimensional"`` or `Units.as_dict`."""
    return NONDIMENSIONAL if u is None else u.as_dict()


def units_from_table(table, *, where: str = "[units]") -> Units:
    """`Units` from a table (a dict, e.g. a TOML ``[units]`` table) with exactly the keys
    ``length_mm``, ``stiffness_N_per_m`` and ``mass_g``; unknown or missing keys are errors
    naming them and `where`."""
    if not isinstance(table, dict):
        raise ValueError(f"{where} must be a table with keys {', '.join(UNIT_KEYS)}, got "
                         f"{table!r}")
    unknown = sorted(set(table) - set(UNIT_KEYS))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; allowed: {', '.join(UNIT_KEYS)}")
    missing = [k for k in UNIT_KEYS if k not in table]
    if missing:
        raise ValueError(f"{where}: missing key(s) {missing}; give all of {', '.join(UNIT_KEYS)}")
    return units(*(_number(f"{where} {k}", table[k]) for k in UNIT_KEYS))


def load_units(path: str | Path) -> Units:
    """`Units` from a TOML file: a ``[units]`` table, or the three keys at its top level."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"units file not found: {path}")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"units file {path} is not valid TOML: {err}") from None
    if "units" in data:
        extra = sorted(set(data) - {"units"})
        if extra and set(extra) & set(UNIT_KEYS):
            raise ValueError(f"units file {path}: give the keys either in [units] or at the top "
                             "level, not both")
        return units_from_table(data["units"], where=f"{path} [units]")
    return units_from_table(data, where=str(path))


def parse_units(spec: str) -> Units:
    """`Units` from the command line: ``length_mm=L,stiffness_N_per_m=K,mass_g=M`` (in any
    order, each key once) or the path of a TOML file (`load_units`)."""
    spec = spec.strip()
    if spec.endswith(".toml") or ("=" not in spec and Path(spec).is_file()):
        return load_units(spec)
    table = {}
    for item in filter(None, (s.strip() for s in spec.split(","))):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq:
            raise ValueError(f"--units: {item!r} is not KEY=VALUE (give length_mm=L,"
                             "stiffness_N_per_m=K,mass_g=M or a .toml file)")
        if key in table:
            raise ValueError(f"--units: {key} given twice")
        try:
            table[key] = float(value)
        except ValueError:
            raise ValueError(f"--units: {key} must be a number, got {value.strip()!r}") from None
    return units_from_table(table, where="--units")


def _number(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    value = float(value)
    _check_positive(name, value)
    return value


def _check_positive(name: str, value) -> None:
    if is_traced(value):
        return
    arr = np.asarray(value, dtype=float)
    if arr.ndim or not math.isfinite(float(arr)) or not float(arr) > 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _scaled(value, factor):
    if value is None:
        return None
    if isinstance(value, (list, tuple)):
        return [_scaled(v, factor) for v in value]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return value * factor
    return np.asarray(value) * factor if not is_traced(value) else value * factor


_ANY = Units(length_mm=1.0, stiffness_N_per_m=1.0, mass_g=1.0)
