"""``kresling modal``: lowest axial and off-axis frequencies over a design sweep, both branches.

Frequencies are **angular** natural frequencies ``ω`` (``K x = ω² M x``, radians per time unit)
in units of ``sqrt(k_a/m)`` (nondimensional); cycles per time unit are ``ω / 2π``. With
``--units`` they are printed and written in Hz, ``ω/(2π) · √(k_a/m)``, heights in mm.
"""

from __future__ import annotations

import numpy as np

from .. import _io
from . import SUMMARIES
from ._common import (
    convert_output,
    print_json,
    to_jsonable,
    units_metadata,
    units_of,
    wants_files,
)
from ._sweep import (
    add_sweep_parser,
    modes_of,
    out_dir,
    region_names,
    states_of,
    sweep_setup,
    warn_if_undefined,
)

FREQUENCY_UNIT = ("angular frequency omega (rad per time unit) in units of sqrt(k_a/m), "
                  "nondimensional; cycles per time unit = omega / (2 pi)")
MAX_ROWS = 40  # the text table shows every row up to this many designs
# The kind of every JSON field (kresling_jax.units.KINDS: converted with --units), or its unit.
FIELD_KINDS = {"A.axial": "frequency", "A.off_axis": "frequency", "B.axial": "frequency",
               "B.off_axis": "frequency", "B.height": "length"}


def register(sub) -> None:
    add_sweep_parser(sub, "modal", SUMMARIES["modal"],
                     "Lowest axial and off-axis natural frequencies about the stress-free state "
                     "(branch A) and the other stable state (branch B) over a sweep of delta0 "
                     "(degrees) or R0. Frequencies are angular (rad per time unit) in units of "
                     "sqrt(k_a/m), nondimensional; divide by 2 pi for cycles. Unstable or "
                     "missing: null.", _run)


def _branch(freq, valid):
    return [float(f) if v and np.isfinite(f) else None for f, v in zip(freq, valid)]


def branch_states(data: dict) -> list[str]:
    """Per design, what the JSON says of branch B: ``"stable"``, ``"unstable"`` (a state with
    ``B.stable`` false: stable along the path, unstable to tilting; its off-axis frequency is
    null) or ``"none"`` (no other state, ``B.height`` null)."""
    return ["none" if h is None else "stable" if st else "unstable"
            for h, st in zip(data["B"]["height"], data["B"]["stable"])]


def _run(args) -> int:
    base, values, shown = sweep_setup(args)
    out = out_dir(args, "modal") if wants_files(args) else None
    states = states_of(args.param, values, base)
    ms = modes_of(args.param, values, base, states)
    va, vb = np.asarray(ms.valid_A), np.asarray(ms.valid_B)
    warn_if_undefined(args, va, "stable-state search or modal analysis")
    u = units_of(args)
    data = {
        "param": args.param,
        "values": shown,
        "region": region_names(states.region),
        "A": {"axial": _branch(np.asarray(ms.axial_A), va),
              "off_axis": _branch(np.asarray(ms.off_axis_A), va)},
        "B": {"axial": _branch(np.asarray(ms.axial_B), vb),
              "off_axis": _branch(np.asarray(ms.off_axis_B), vb),
              "height": _branch(np.asarray(ms.height_B), vb),
              "stable": np.asarray(ms.stable_B)},
    }
    kinds = {"values": "deg" if args.param == "delta0" else "length", **FIELD_KINDS}
    data = convert_output(data, kinds, u)
    unit = FREQUENCY_UNIT if u is None else ("Hz (cycles per second, omega/(2 pi) "
                                             "sqrt(k_a/m))")
    data["frequency_unit"] = unit
    if out is not None:
        _save(args, out, base, ms, states, data, u)
    if args.json:
        print_json(data)
        return 0
    print(f"{len(shown)} designs -> {out}")
    print(f"frequencies: {unit}; A = stress-free state, B = other stable state, "
          "- = none or unstable; B state: stable, none, or unstable (stable along the path, "
          "unstable to tilting: B.stable false in modal.json)")
    shown = data["values"]
    name = f"{args.param} ({data['field_units']['values']})"
    print(f"{name:>12} {'A axial':>9} {'A off':>9} {'B axial':>9} {'B off':>9}  B state")
    step = 1 if len(shown) <= MAX_ROWS else -(-len(shown) // MAX_ROWS)
    rows = range(0, len(shown), step)
    marks = branch_states(data)
    for i in rows:
        row = [data["A"]["axial"][i], data["A"]["off_axis"][i], data["B"]["axial"][i],
               data["B"]["off_axis"][i]]
        cells = " ".join(f"{x:>9.4f}" if x is not None else f"{'-':>9}" for x in row)
        print(f"{shown[i]:>12.4f} {cells}  {marks[i]}")
    if len(rows) < len(shown):
        print(f"(showed {len(rows)} of {len(shown)} rows, one every {step} designs; "
              f"{len(shown) - len(rows)} left out: every row is in modal.json)")
    return 0


def _save(args, out, base, ms, states, data, u) -> None:
    """modal.json, modal.npz and modal.png."""
    from ..plotting import plot_modal

    _io.save_json(out / "modal.json", to_jsonable(data))
    arrays = {k: getattr(ms, k) for k in ms.__dataclass_fields__}
    units = {k: ("bool" if k.startswith(("valid", "stable")) else
                 "h0" if k == "height_B" else FREQUENCY_UNIT) for k in arrays}
    units["values"] = "rad" if args.param == "delta0" else "h0"
    _io.save_described_npz(
        out / "modal.npz", arrays, units=units,
        description=f"lowest axial and off-axis frequencies over a sweep of {args.param}: "
        "branch A the stress-free state, branch B the other stable state (NaN: none or "
        "unstable)", param=args.param, base=_io.module_metadata(base), **units_metadata(u))
    _io.save_figure(out / "modal.png", plot_modal(ms, args.param, states, units=u))
