"""Axis units of the figures: nondimensional by default, physical with a
`kresling_jax.units.Units` (values scaled by `scale`, labels by `label`)."""

from __future__ import annotations

from .._format import AXIS_UNITS, axis_label
from ..units import unit_name


def scale(kind: str, units) -> float:
    """The factor from nondimensional values of `kind` to the axis's (1 without `units`)."""
    return 1.0 if units is None else units.factor(kind)


def label(text: str, kind: str, units) -> str:
    """``"TEXT (UNIT)"``: the physical unit of `kind` with `units`, else its nondimensional
    one as `kresling_jax._format.AXIS_UNITS` writes it (`axis_label`)."""
    if units is not None:
        return axis_label(text, unit_name(kind, units))
    return axis_label(text, kind if kind in AXIS_UNITS else unit_name(kind, None))


def relabel(text: str, kind: str, units) -> str:
    """An axis label ``"QUANTITY (UNIT)"`` with its unit replaced by that of `kind` in
    `units` (`label`)."""
    quantity = text.rsplit(" (", 1)[0] if text.endswith(")") else text
    return label(quantity, kind, units)
