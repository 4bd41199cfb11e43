"""``kresling stability``: stable states, regions I-IV and their boundaries over a design sweep."""

from __future__ import annotations

import time

import jax
import numpy as np

from .. import _io
from ..statics import region_boundaries
from . import SUMMARIES
from ._common import (
    convert_output,
    print_json,
    to_jsonable,
    units_metadata,
    units_of,
    wants_files,
    warn,
)
from ._sweep import (
    ENERGY_HEIGHTS,
    add_sweep_parser,
    energies_of,
    out_dir,
    region_names,
    shown_value,
    states_of,
    sweep_setup,
    warn_if_undefined,
)


def register(sub) -> None:
    add_sweep_parser(sub, "stability", SUMMARIES["stability"],
                     "Stable states, barriers, compaction ratio and regions I-IV (docs/model.md, "
                     "\"Quasi-static analysis\") "
                     "over a sweep of delta0 (degrees) or R0; region boundaries by bisection.",
                     _run)


def summary(args, setup=None):
    """The sweep, its boundaries and the JSON-ready summary (`setup`: what `sweep_setup`
    returned for `args`, when it has run)."""
    base, values, shown = sweep_setup(args) if setup is None else setup
    t0 = time.perf_counter()
    states = states_of(args.param, values, base)
    jax.block_until_ready(states)
    wall = time.perf_counter() - t0
    bounds = region_boundaries(args.param, values, base, sweep=states)
    has = np.asarray(states.has_other)
    ext_h, oth_h = np.asarray(states.extended_height), np.asarray(states.other_height)
    ext_e, oth_e = np.asarray(states.extended_energy), np.asarray(states.other_energy)
    data = {
        "param": args.param,
        "values": shown,
        "region": region_names(states.region),
        "stable_heights": [[ext_h[i], oth_h[i]] if has[i] else [ext_h[i]]
                           for i in range(len(shown))],
        "energies": [[ext_e[i], oth_e[i]] if has[i] else [ext_e[i]] for i in range(len(shown))],
        "compaction_ratio": np.where(has, np.asarray(states.compaction_ratio), np.nan),
        "barrier_deploy": np.where(has, np.asarray(states.barrier_deploy), np.nan),
        "ok": np.asarray(states.ok),
        "boundaries": [
            {"value": shown_value(v, args.param), "from": region_names([a])[0],
             "to": region_names([b])[0]}
            for v, a, b in zip(np.asarray(bounds.value), np.asarray(bounds.from_region),
                               np.asarray(bounds.to_region))
        ],
        "sweep_seconds": wall,
    }
    design = "deg" if args.param == "delta0" else "length"
    kinds = {"values": design, "stable_heights": "length", "energies": "energy",
             "compaction_ratio": "dimensionless", "barrier_deploy": "energy",
             "boundaries.value": design}
    return base, values, states, bounds, convert_output(data, kinds, units_of(args))


def _warnings(args, states, data) -> None:
    if warn_if_undefined(args, states.ok):
        return
    if not data["boundaries"]:
        regions = sorted(set(data["region"]))
        warn(args.command, f"--param {args.param}",
             f"no region boundary between --start {data['values'][0]:g} and --stop "
             f"{data['values'][-1]:g}: the sweep stays in region {', '.join(regions)} (the "
             "boundary table is empty); widen the range to find one")


def _run(args) -> int:
    setup = sweep_setup(args)
    out = out_dir(args, "stability") if wants_files(args) else None
    base, values, states, bounds, data = summary(args, setup)
    _warnings(args, states, data)
    if out is not None:
        _save(args, out, base, values, states, bounds, data)
    if args.json:
        print_json(data)
        return 0
    unit = data["field_units"]["values"]
    print(f"{len(data['values'])} designs in {data['sweep_seconds']:.2f} s -> {out}")
    print(f"{'boundary (' + args.param + ')':>20}  from  to")
    for b in data["boundaries"]:
        print(f"{b['value']:>17.3f} {unit:<3} {b['from']:>4}  {b['to']}")
    return 0


def _save(args, out, base, values, states, bounds, data) -> None:
    """stability.json, stability.npz, energy_vs_design.png and compaction.png."""
    from ..plotting import plot_compaction, plot_energy_vs_design

    u = units_of(args)
    hmax = max(2.0, 1.2 * float(np.max(np.asarray(states.other_height))))
    heights = np.linspace(0.0, hmax, ENERGY_HEIGHTS)
    energies = energies_of(args.param, values, base, heights)
    _io.save_json(out / "stability.json", to_jsonable(data))
    arrays = dict(values=values, heights=heights, energies=energies,
                  **{k: getattr(states, k) for k in states.__dataclass_fields__})
    units = {k: ("h0" if k.endswith("height") or k == "heights" else
                 "rad" if k.endswith("phi") else
                 "k_a h0^2" if k.endswith("energy") or k.startswith("barrier") else
                 "k_a (d2E/dp3^2)" if k == "flat_stiffness" else
                 "dimensionless" if k == "compaction_ratio" else "count or flag")
             for k in arrays}
    units.update(values="rad" if args.param == "delta0" else "h0",
                 energies="k_a h0^2, shape (designs, heights): E on the minimum-energy path",
                 region="1..4 for regions I..IV")
    _io.save_described_npz(
        out / "stability.npz", arrays, units=units,
        description=f"stable states and regions over a sweep of {args.param} "
        "(kresling_jax.statics.StableStates fields, one entry per design)",
        param=args.param, base=_io.module_metadata(base), **units_metadata(u))
    _io.save_figure(out / "energy_vs_design.png",
                    plot_energy_vs_design(values, heights, energies, states, args.param, bounds,
                                          units=u))
    _io.save_figure(out / "compaction.png", plot_compaction(values, states, args.param,
                                                             units=u))
