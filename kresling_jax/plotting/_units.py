"""Axis units of the figures: nondimensional by default, physical with a
`kresling_jax.units.Units` (values scaled by `scale`, labels by `label`)."""

from __future__ import annotations

from ..units import unit_name

# Nondimensional units as the axis labels write them (mathtext).
_TEX = {"length": r"$h_0$", "force": r"$k_a h_0$", "torque": r"$k_a h_0^2$",
        "energy": r"$k_a h_0^2$", "stiffness": r"$k_a$", "time": r"$\sqrt{m/k_a}$",
        "frequency": r"$\sqrt{k_a/m}$, angular", "velocity": r"$h_0\sqrt{k_a/m}$"}


def scale(kind: str, units) -> float:
    """The factor from nondimensional values of `kind` to the axis's (1 without `units`)."""
    return 1.0 if units is None else units.factor(kind)


def label(text: str, kind: str, units) -> str:
    """``"TEXT (UNIT)"``: the physical unit with `units`, else the nondimensional one."""
    unit = _TEX.get(kind, unit_name(kind, None)) if units is None else unit_name(kind, units)
    return f"{text} ({unit})"
