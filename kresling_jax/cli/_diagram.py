"""``kresling compress --path full``: the complete equilibrium diagram of the press (every
branch connected to the start state, stable and unstable, its limit and branch points) by
arc-length continuation (docs/model.md, "Equilibrium paths"). Angles are **degrees** here;
``--units`` converts the JSON and the figure's axes as for the stable path.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .. import _io
from ..continuation import CONTROLS, MODELS, equilibrium_diagram
from ._common import (
    POSITIVE,
    convert_output,
    print_json,
    to_jsonable,
    units_metadata,
    warn,
)

DS_MAX = 0.05  # the largest continuation step by default (h0)
# The kind of every JSON field (kresling_jax.units.KINDS: converted with --units), or its unit.
FIELD_KINDS = {
    "start": "length", "stop": "length",
    "branches.height": "length", "branches.force": "force",
    "branches.module_heights": "length", "branches.module_twists_deg": "deg",
    "branches.unstable_directions": "count, per point: negative eigenvalues of the Hessian "
                                    "under the control (0: stable)",
    "branch_ends.start": "index into bifurcations of the point the branch starts at (-1: the "
                         "start state)",
    "branch_ends.end": "index into bifurcations of the point the branch ends at (-1: none)",
    "bifurcations.height": "length", "bifurcations.force": "force",
    "bifurcations.kind": "limit (a fold of the control) or branch (branches cross)",
    "bifurcations.branches": "indices into branches of those through the point",
    "bifurcation_details.multiplicity": "count: null directions of the control's Hessian",
    "bifurcation_details.module_heights": "length",
    "design.R0": "length", "design.delta0_deg": "deg", "design.r_k": "dimensionless",
    "design.contact_stiffness": "stiffness", "design.thickness": "length",
}
NPZ_UNITS = {
    "height": "h0, shape (P,): top-panel height of every point of every branch",
    "force": "k_a h0, shape (P,): force of the chain on the top panel (> 0 pushes it up)",
    "energy": "k_a h0^2, shape (P,): stored strain + contact energy",
    "module_heights": "h0, shape (P, N): module heights, bottom first",
    "module_twists_rad": "rad, shape (P, N): relative twists, bottom first",
    "unstable_directions": "count, shape (P,): unstable directions under the control",
    "unstable_height": "count, shape (P,): unstable directions under displacement control",
    "unstable_force": "count, shape (P,): unstable directions under force control",
    "branch": "index, shape (P,): the branch each point belongs to",
    "point_height": "h0, shape (B,): limit and branch points",
    "point_force": "k_a h0, shape (B,)",
    "point_kind": "code, shape (B,): 0 a limit point of the control, 1 a branch point",
    "point_branches": "index, shape (B, M): the branches through each point (-1: none)",
    "point_multiplicity": "count, shape (B,): null directions of the Hessian there",
}


def add_options(p) -> None:
    p.add_argument("--path", choices=("stable", "full"), default="stable",
                   help="stable (default): follow the stable branch the press follows, "
                   "jumping at snaps; full: the complete equilibrium diagram by arc-length "
                   "continuation, every branch connected to the start state, stable (solid) "
                   "and unstable (dashed), with its limit and branch points")
    p.add_argument("--control", choices=CONTROLS, default=None,
                   help="with --path full: height (default; displacement control: stability "
                   "over the inner panels, limit points where H folds) or force (force "
                   "control: stability with the top height free too, limit points at the "
                   "extrema of F)")
    p.add_argument("--model", choices=MODELS, default=None,
                   help="with --path full: axial (default; heights and twists) or full (six "
                   "coordinates per panel: off-axis branch points such as tilting appear)")
    p.add_argument("--ds-max", type=POSITIVE, default=None, metavar="DS",
                   help="with --path full: the largest continuation step in arc length "
                   f"(default {DS_MAX:g} h0)")


def check(args) -> None:
    """Options of ``--path full`` given without it are errors."""
    if args.path == "full":
        if args.num is not None:
            raise ValueError("--num sets the heights of --path stable; --path full steps in "
                             "arc length (see --ds-max)")
        if args.precision != "f64":
            raise ValueError("--path full needs --precision f64: in float32 the branch points "
                             "and the counts of unstable directions drown in round-off")
        return
    for name in ("control", "model", "ds_max"):
        if getattr(args, name) is not None:
            raise ValueError(f"--{name.replace('_', '-')} needs --path full")


def summary(args, ch, start: float, stop: float, u=None):
    """``(EquilibriumDiagram, JSON-ready dict)`` for the arguments: nondimensional, or in the
    physical units of ``--units`` (`FIELD_KINDS`)."""
    control = args.control or "height"
    t0 = time.perf_counter()
    dg = equilibrium_diagram(ch, start, stop, control=control, twist=args.twist,
                             model=args.model or "axial",
                             ds_max=DS_MAX if args.ds_max is None else args.ds_max)
    wall = time.perf_counter() - t0
    branches = [{
        "height": np.asarray(b.height), "force": np.asarray(b.force),
        "module_heights": np.asarray(b.module_heights),
        "module_twists_deg": np.degrees(np.asarray(b.module_twists)),
        "unstable_directions": np.asarray(b.unstable_directions),
    } for b in dg.branches]
    # The special points in the order the press meets them; the branches' ends index them.
    order = sorted(range(len(dg.points)), key=lambda i: (
        abs(float(dg.points[i].height) - start), dg.points[i].kind))
    rank = {i: k for k, i in enumerate(order)}
    ends = [{"start": rank.get(b.start, -1), "end": rank.get(b.end, -1),
             "end_reason": b.end_reason} for b in dg.branches]
    points = [dg.points[i] for i in order]
    bifurcations = [{"height": float(pt.height), "force": float(pt.force), "kind": pt.kind,
                     "branches": list(pt.branches)} for pt in points]
    details = [{"multiplicity": pt.multiplicity, "on_contact_kink": pt.on_kink,
                "module_heights": np.asarray(pt.module_heights)} for pt in points]
    data = {
        "modules": args.modules,
        "path": "full",
        "control": control,
        "model": dg.model,
        "twist": args.twist,
        "design": {"n": args.n, "R0": float(ch.R0), "delta0_deg": args.delta0, "r_k": args.rk,
                   "contact_stiffness": float(ch.contact_stiffness),
                   "thickness": float(ch.thickness)},
        "contact": bool(float(ch.contact_stiffness) > 0),
        "start": start, "stop": stop,
        "branches": branches,
        "branch_ends": ends,
        "bifurcations": bifurcations,
        "bifurcation_details": details,
        "permutations": dg.permutations,
        "complete": dg.complete,
        "precision": args.precision,
        "seconds": wall,
    }
    return dg, convert_output(data, FIELD_KINDS, u)


def save(args, out: Path, ch, dg, data, u=None) -> Path:
    from ..plotting import plot_equilibrium_diagram

    cat = {key: np.concatenate([np.asarray(getattr(b, key)) for b in dg.branches])
           for key in ("height", "force", "energy", "module_heights", "module_twists",
                       "unstable_directions", "unstable_height", "unstable_force")}
    width = max([len(pt.branches) for pt in dg.points] + [1])
    arrays = dict(
        height=cat["height"], force=cat["force"], energy=cat["energy"],
        module_heights=cat["module_heights"], module_twists_rad=cat["module_twists"],
        unstable_directions=cat["unstable_directions"], unstable_height=cat["unstable_height"],
        unstable_force=cat["unstable_force"],
        branch=np.concatenate([np.full(np.asarray(b.height).size, i)
                               for i, b in enumerate(dg.branches)]),
        point_height=np.asarray([float(pt.height) for pt in dg.points]),
        point_force=np.asarray([float(pt.force) for pt in dg.points]),
        point_kind=np.asarray([int(pt.kind == "branch") for pt in dg.points], np.int32),
        point_branches=np.asarray([list(pt.branches) + [-1] * (width - len(pt.branches))
                                   for pt in dg.points], np.int64).reshape(-1, width),
        point_multiplicity=np.asarray([pt.multiplicity for pt in dg.points], np.int32))
    _io.save_described_npz(
        out / "compress.npz", arrays, units=NPZ_UNITS,
        description=f"equilibrium diagram of {ch.num_modules} module(s) pressed at the top "
        f"panel, {data['control']} control, top twist {args.twist}, {data['model']} model "
        "(kresling_jax.continuation.equilibrium_diagram)",
        chain=_io.chain_metadata(ch), control=data["control"], model=data["model"],
        twist=args.twist, start=data["start"], stop=data["stop"],
        permutations=dg.permutations, precision=args.precision, **units_metadata(u))
    _io.save_json(out / "compress.json", to_jsonable(data))
    _io.save_figure(out / "compress.png", plot_equilibrium_diagram(dg, units=u), dpi=120)
    return out


def run(args, out: Path | None, ch, start: float, stop: float, u=None) -> int:
    """The diagram of the arguments: files into `out` (None: none), the JSON or the report."""
    dg, data = summary(args, ch, start, stop, u)
    if not dg.complete:
        warn(args.command, "--path full", "the diagram met its limit on the number of branches "
             "and is incomplete")
    if out is not None:
        save(args, out, ch, dg, data, u)
    if args.json:
        print_json(data)
        return 0
    control = "displacement" if data["control"] == "height" else "force"
    fu = data["field_units"]
    print(f"equilibrium diagram: {args.modules} module(s), n = {args.n}, R0 = "
          f"{data['design']['R0']:g} {fu['design.R0']}, delta0 = {args.delta0:g} deg, r_k = "
          f"{args.rk:g}, top twist {args.twist}, {control} control, {data['model']} model; H = "
          f"{data['start']:g} -> {data['stop']:g} {fu['start']}: "
          f"{len(dg.branches)} branches, {sum(b['height'].size for b in data['branches'])} "
          f"points ({data['seconds']:.2f} s) -> {out}")
    if dg.permutations > 1:
        print(f"branches related by a permutation of alike modules are traced once "
              f"({dg.permutations} permutations)")
    print(f"heights in {fu['bifurcations.height']}, forces in {fu['bifurcations.force']}")
    print(f"{'point':>7} {'height':>10} {'force':>12}  multiplicity  branches   module heights")
    for e, more in zip(data["bifurcations"], data["bifurcation_details"]):
        hs = " ".join(f"{h:.4f}" for h in more["module_heights"])
        print(f"{e['kind']:>7} {e['height']:>10.6f} {e['force']:>12.6g}  "
              f"{more['multiplicity']:>12}  {','.join(map(str, e['branches'])):<9}  {hs}"
              f"{'  (contact kink)' if more['on_contact_kink'] else ''}")
    print("wrote compress.npz, compress.json, compress.png")
    return 0
