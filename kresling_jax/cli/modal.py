"""``kresling modal``: lowest axial and off-axis frequencies over a design sweep, both branches."""

from __future__ import annotations

import numpy as np

from .. import _io
from ..modes import modal_sweep
from ..statics import stability_sweep
from ._common import print_json, to_jsonable
from ._sweep import add_sweep_parser, out_dir, region_names, sweep_setup


def register(sub) -> None:
    add_sweep_parser(sub, "modal", "modal frequencies over delta0 or R0 on both branches",
                     "Lowest axial and off-axis natural frequencies about the stress-free state "
                     "(branch A) and the other stable state (branch B) over a sweep of delta0 "
                     "(degrees) or R0. Unstable or missing: null.", _run)


def _branch(freq, valid):
    return [float(f) if v and np.isfinite(f) else None for f, v in zip(freq, valid)]


def _run(args) -> int:
    base, values, shown = sweep_setup(args)
    states = stability_sweep(args.param, values, base)
    ms = modal_sweep(args.param, values, base, states)
    va, vb = np.asarray(ms.valid_A), np.asarray(ms.valid_B)
    data = {
        "param": args.param,
        "units": "deg" if args.param == "delta0" else "1",
        "values": shown,
        "region": region_names(states.region),
        "A": {"axial": _branch(np.asarray(ms.axial_A), va),
              "off_axis": _branch(np.asarray(ms.off_axis_A), va)},
        "B": {"axial": _branch(np.asarray(ms.axial_B), vb),
              "off_axis": _branch(np.asarray(ms.off_axis_B), vb),
              "height": _branch(np.asarray(ms.height_B), vb),
              "stable": np.asarray(ms.stable_B)},
    }
    if args.json:
        print_json(data)
        return 0
    from ..plotting import plot_modal

    out = out_dir(args, "modal")
    _io.save_json(out / "modal.json", to_jsonable(data))
    _io.save_npz(out / "modal.npz", **{k: getattr(ms, k) for k in ms.__dataclass_fields__})
    _io.save_figure(out / "modal.png", plot_modal(ms, args.param, states))
    print(f"{len(shown)} designs -> {out}")
    print(f"{args.param:>10} {'A axial':>9} {'A off':>9} {'B axial':>9} {'B off':>9}")
    step = max(1, len(shown) // 10)
    for i in range(0, len(shown), step):
        row = [data["A"]["axial"][i], data["A"]["off_axis"][i], data["B"]["axial"][i],
               data["B"]["off_axis"][i]]
        cells = " ".join(f"{x:>9.4f}" if x is not None else f"{'-':>9}" for x in row)
        print(f"{shown[i]:>10.3f} {cells}")
    return 0
