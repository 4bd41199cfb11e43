"""``kresling compress``: a quasi-static compression test of one module or a chain.

The top panel is moved from ``--start`` to ``--stop`` (top-panel heights in stress-free module
heights ``h0``) under displacement control, its twist free or locked (docs/model.md,
"Quasi-static analysis", "Compression tests"), with panel contact as the paper presets have it
(``--no-contact``: the bare truss model). Angles are **degrees** here. ``--json`` prints
one JSON object; files (``compress.npz``, self-describing, ``compress.json`` and the figure
``compress.png``) go to ``--out`` (default ``runs/compress/TIMESTAMP`` when ``--json`` is not
given).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .. import _io
from .._presets import _CONTACT
from ..compression import TWIST_FIXTURES, compression_test, default_stop
from ..geometry import chain, module
from . import JSON_HELP, SUMMARIES, _diagram
from ._common import (
    FINITE,
    NONNEGATIVE,
    THICKNESS,
    add_design_options,
    add_units_option,
    check_design,
    convert_output,
    count,
    design_radius,
    output_dir,
    print_json,
    radius_option,
    timestamped,
    to_jsonable,
    units_metadata,
    units_of,
    wants_files,
    warn,
    warn_if_radians,
)

NUM = 201  # heights of the stable path
# The kind of every JSON field (kresling_jax.units.KINDS: converted with --units), or its unit.
FIELD_KINDS = {
    "height": "length", "force": "force", "torque": "torque", "energy": "energy",
    "stiffness": "stiffness", "work": "energy", "released": "energy",
    "module_heights": "length", "module_twists_deg": "deg", "top_twist_deg": "deg",
    "locked_top_twist_deg": "deg",
    "snaps.height": "length", "snaps.force": "force", "snaps.force_after": "force",
    "snaps.energy_released": "energy", "snaps.module_heights_before": "length",
    "snaps.module_heights_after": "length", "snaps.module": "1-based module number (1 = bottom)",
    "snaps.tie": "alike modules in the same state: which one snaps is chosen (the lowest)",
    "force_free.height": "length", "force_free.energy": "energy",
    "design.R0": "length", "design.delta0_deg": "deg", "design.r_k": "dimensionless",
    "design.contact_stiffness": "stiffness", "design.thickness": "length",
}
NPZ_UNITS = {
    "height": "h0, shape (K,): prescribed top-panel heights",
    "force": "k_a h0, shape (K,): axial force of the chain on the top panel (F = -dU/dH, "
             "> 0 pushes the panel up)",
    "torque": "k_a h0^2, shape (K,): torque of the chain on the top panel about E3",
    "energy": "k_a h0^2, shape (K,): stored strain + contact energy",
    "stiffness": "k_a, shape (K,): tangent stiffness k_t = -dF/dH along the path",
    "work": "k_a h0^2, shape (K,): work of the press from the start",
    "released": "k_a h0^2, shape (K,): energy released by snaps from the start",
    "module_heights": "h0, shape (K, N): module heights, bottom first",
    "module_twists_rad": "rad, shape (K, N): relative twists phi, bottom first",
    "top_twist_rad": "rad, shape (K,): absolute twist of the top panel",
    "min_eigenvalue": "k_a (mixed units of the free coordinates), shape (K,): least Hessian "
                      "eigenvalue over the free coordinates (> 0: stable)",
    "event": "code, shape (K,): between points i-1 and i, 0 nothing, 1 a snap, 2 a "
             "bifurcation without a jump",
    "event_tie": "bool, shape (K,): that event was a tie between alike modules (the lowest "
                 "went first)",
    "ok": "bool, shape (K,): converged, stable equilibrium",
    "snap_height": "h0, shape (S,): top height of each snap (displacement control)",
    "snap_force_before": "k_a h0, shape (S,)", "snap_force_after": "k_a h0, shape (S,)",
    "snap_energy_released": "k_a h0^2, shape (S,)",
    "snap_module": "0-based module index, shape (S,) (0 = bottom)",
    "limit_height": "h0, shape (L,): limit points of the force (force control)",
    "limit_force": "k_a h0, shape (L,)",
    "limit_kind": "code, shape (L,): +1 snap-through (maximum of F), -1 snap-back (minimum)",
    "limit_module": "0-based module index, shape (L,)",
    "force_free_height": "h0, shape (Z,): zeros of the force along the path",
    "force_free_stable": "bool, shape (Z,)",
}


def register(sub) -> None:
    p = sub.add_parser(
        "compress", help=SUMMARIES["compress"],
        description="Quasi-static compression test under displacement control of the top "
        "panel: the equilibrium path by continuation in the top height (inner panels free, "
        "following the stable branch), with the axial force and torque on the top panel, the "
        "stored energy, every module's height, the snaps where the chain jumps (and which "
        "module), and the snap-through and snap-back points under force control (limit "
        "points of the force). --path full traces the complete equilibrium diagram instead: "
        "every branch connected to the start state by arc-length continuation, stable and "
        "unstable, the number of unstable directions at every point under --control height "
        "or force, its limit points and branch points, and every branch through each branch "
        "point. Panel contact is on by default, as in the paper presets "
        "(k_c = 100, t0 = 0.02: a module stops at the flat state instead of passing through "
        "it); --no-contact gives the bare truss model. Heights in stress-free module heights "
        "h0, forces in k_a h0, angles in degrees.")
    p.add_argument("--modules", type=count(1), default=1,
                   help="modules in the chain (default 1)")
    add_design_options(p)
    p.add_argument("--twist", choices=TWIST_FIXTURES, default="free",
                   help="top-panel fixture: free (it turns freely, default) or locked (its "
                   "twist held at its value at the start height)")
    p.add_argument("--start", type=FINITE, default=None,
                   help="first top-panel height in h0 (default: the number of modules, every "
                   "module stress-free)")
    p.add_argument("--stop", type=FINITE, default=None,
                   help="last top-panel height in h0 (default 0.1 + (N - 1) t0: every module "
                   "but one pressed to the contact thickness, the last to 0.1; with "
                   "--no-contact 0.1 per module)")
    p.add_argument("--num", type=count(2), default=None,
                   help=f"number of heights of --path stable (default {NUM})")
    p.add_argument("--contact-stiffness", type=NONNEGATIVE, default=None, metavar="K",
                   help=f"panel-contact stiffness k_c (default {_CONTACT['contact_stiffness']:g}, "
                   "as the paper presets: the panels never pass through each other)")
    p.add_argument("--thickness", type=THICKNESS, default=_CONTACT["thickness"], metavar="T0",
                   help=f"panel-contact thickness t0 in h0 (default {_CONTACT['thickness']:g})")
    p.add_argument("--no-contact", action="store_true",
                   help="no panel contact (k_c = 0): the bare truss model, in which a module "
                   "can be pressed through the flat state")
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.add_argument("--out", default=None,
                   help="output directory for compress.npz, compress.json and compress.png "
                   "(default runs/compress/TIMESTAMP unless --json)")
    p.add_argument("--force", action="store_true", help="overwrite results already in --out")
    p.add_argument("--precision", choices=("f64", "f32"), default="f64",
                   help="floating-point precision (default f64)")
    add_units_option(p)
    radius_option(p)
    _diagram.add_options(p)
    p.set_defaults(func=_run)


def build_chain(args, u=None):
    """The chain of the arguments (validated by `kresling_jax.module` and `chain`)."""
    if args.modules < 1:
        raise ValueError(f"--modules must be >= 1, got {args.modules}")
    if args.num is not None and args.num < 2:
        raise ValueError(f"--num must be >= 2, got {args.num}")
    check_design(args)
    mod = module(n=args.n, R0=design_radius(args, u), delta0=math.radians(args.delta0),
                 r_k=args.rk)
    if args.precision == "f32":
        mod = jax.tree_util.tree_map(lambda x: x.astype(jnp.float32), mod)
    return chain(mod, args.modules, contact_stiffness=contact_stiffness(args),
                 thickness=args.thickness)


def contact_stiffness(args) -> float:
    """``k_c`` of the arguments: ``--contact-stiffness``, 0 with ``--no-contact``, else the
    paper presets' value."""
    if args.no_contact:
        if args.contact_stiffness is not None:
            raise ValueError("--no-contact and --contact-stiffness exclude each other (give "
                             "--contact-stiffness 0 or leave it out)")
        return 0.0
    return _CONTACT["contact_stiffness"] if args.contact_stiffness is None \
        else args.contact_stiffness


def _check_heights(args, ch) -> tuple[float, float]:
    N = args.modules
    start = float(N) if args.start is None else args.start
    stop = default_stop(ch) if args.stop is None else args.stop
    top = 2.0 * N
    for name, v in (("--start", start), ("--stop", stop)):
        if not math.isfinite(v) or not 0.0 < v <= top:
            raise ValueError(f"{name} (top-panel height in h0) must be in (0, {top:g}] for "
                             f"{N} module(s), got {v:g}")
    if start == stop:
        raise ValueError(f"--start and --stop must differ (the press must move), got {start:g} "
                         "for both")
    return start, stop


def summary(args):
    """``(chain, CompressionTest, JSON-ready dict)`` for the arguments: nondimensional, or in
    the physical units of ``--units`` (`FIELD_KINDS`)."""
    warn_if_radians(args.command, "--delta0", args.delta0)
    u = units_of(args)
    ch = build_chain(args, u)
    start, stop = _check_heights(args, ch)
    t0 = time.perf_counter()
    test = compression_test(ch, start, stop, NUM if args.num is None else args.num,
                            twist=args.twist)
    jax.block_until_ready(test.path)
    wall = time.perf_counter() - t0
    p = test.path.points
    s, lp, ff = test.snaps, test.limit_points, test.force_free
    events = []
    for i in range(len(np.asarray(s.height))):
        events.append({"height": float(s.height[i]), "force": float(s.force_before[i]),
                       "module": int(s.module[i]) + 1, "kind": "snap",
                       "control": "displacement", "force_after": float(s.force_after[i]),
                       "energy_released": float(s.energy_released[i]),
                       "tie": bool(test.path.tie[int(s.interval[i])]),
                       "module_heights_before": np.asarray(s.module_heights_before[i]),
                       "module_heights_after": np.asarray(s.module_heights_after[i])})
    for i in range(len(np.asarray(lp.height))):
        events.append({"height": float(lp.height[i]), "force": float(lp.force[i]),
                       "module": int(lp.module[i]) + 1, "kind": lp.kind_names()[i],
                       "control": "force"})
    # In the order the press meets them.
    events.sort(key=lambda e: (abs(e["height"] - start), e["control"] != "displacement"))
    locked = args.twist == "locked"
    data = {
        "modules": args.modules,
        "design": {"n": args.n, "R0": float(ch.R0), "delta0_deg": args.delta0, "r_k": args.rk,
                   "contact_stiffness": float(ch.contact_stiffness),
                   "thickness": float(ch.thickness)},
        "contact": bool(float(ch.contact_stiffness) > 0),
        "twist": args.twist,
        "locked_top_twist_deg": math.degrees(float(p.top_twist[0])) if locked else None,
        "precision": args.precision,
        "height": np.asarray(p.height),
        "force": np.asarray(p.force),
        "torque": np.asarray(p.torque),
        "energy": np.asarray(p.energy),
        "stiffness": np.asarray(p.stiffness),
        "work": np.asarray(test.work),
        "released": np.asarray(test.released),
        "module_heights": np.asarray(p.module_heights),
        "module_twists_deg": np.degrees(np.asarray(p.module_twists)),
        "top_twist_deg": np.degrees(np.asarray(p.top_twist)),
        "snaps": events,
        "bifurcations": np.asarray(test.bifurcations),
        "force_free": [{"height": float(h), "energy": float(e), "stable": bool(st)}
                       for h, e, st in zip(np.asarray(ff.height), np.asarray(ff.energy),
                                           np.asarray(ff.stable))],
        "ok": bool(np.all(np.asarray(p.ok))),
        "num_failed": int(np.sum(~np.asarray(p.ok))),
        "inverted": bool(np.any(np.asarray(test.path.inverted))),
        "seconds": wall,
    }
    return ch, test, convert_output(data, FIELD_KINDS, u)


def _warnings(args, data) -> None:
    if not data["ok"]:
        warn(args.command, "--num", f"no converged stable equilibrium at {data['num_failed']} "
             f"of {len(data['height'])} heights; try a larger --num (smaller steps)")
    if data["inverted"]:
        warn(args.command, "--stop", "a module passed through the flat state (height <= 0; the "
             "bare truss model lets it invert): leave out --no-contact (or give a positive "
             "--contact-stiffness) to keep the panels apart, or stop higher")


def _save(args, out: Path, ch, test, data, u) -> Path:
    from ..plotting import plot_compression

    p = test.path.points
    s, lp, ff = test.snaps, test.limit_points, test.force_free
    arrays = dict(
        height=p.height, force=p.force, torque=p.torque, energy=p.energy, stiffness=p.stiffness,
        work=test.work, released=test.released, module_heights=p.module_heights,
        module_twists_rad=p.module_twists, top_twist_rad=p.top_twist,
        min_eigenvalue=p.min_eigenvalue, event=test.path.event, event_tie=test.path.tie, ok=p.ok,
        snap_height=s.height, snap_force_before=s.force_before, snap_force_after=s.force_after,
        snap_energy_released=s.energy_released, snap_module=s.module,
        limit_height=lp.height, limit_force=lp.force, limit_kind=lp.kind, limit_module=lp.module,
        force_free_height=ff.height, force_free_stable=ff.stable)
    chain_meta = _io.chain_metadata(ch)
    _io.save_described_npz(
        out / "compress.npz", {k: np.asarray(v) for k, v in arrays.items()}, units=NPZ_UNITS,
        description=f"quasi-static compression test of {ch.num_modules} module(s) under "
        f"displacement control of the top panel, top twist {args.twist} "
        "(kresling_jax.compression.compression_test)",
        twist=args.twist, twist_note=("locked: the top panel's twist relative to the base held "
                                      "at its value in the free-twist equilibrium at the start "
                                      "height"),
        chain=chain_meta, start=float(p.height[0]), stop=float(p.height[-1]),
        precision=args.precision, **units_metadata(u))
    _io.save_json(out / "compress.json", to_jsonable(data))
    _io.save_figure(out / "compress.png", plot_compression(test, units=u), dpi=120)
    return out


def _contact_words(data) -> str:
    d, fu = data["design"], data["field_units"]
    return (f"panel contact k_c = {d['contact_stiffness']:g} {fu['design.contact_stiffness']}, "
            f"t0 = {d['thickness']:g} {fu['design.thickness']}"
            if data["contact"] else "no panel contact")


def _run(args) -> int:
    _diagram.check(args)
    ch = build_chain(args, units_of(args))
    heights = _check_heights(args, ch)  # the arguments, before --out
    out = output_dir(args, timestamped("compress")) if wants_files(args) else None
    if args.path == "full":
        warn_if_radians(args.command, "--delta0", args.delta0)
        return _diagram.run(args, out, ch, *heights, units_of(args))
    ch, test, data = summary(args)
    _warnings(args, data)
    if out is not None:
        _save(args, out, ch, test, data, units_of(args))
    if args.json:
        print_json(data)
        return 0 if data["ok"] else 1
    h, fu = data["height"], data["field_units"]
    print(f"compression test: {args.modules} module(s), n = {args.n}, R0 = "
          f"{data['design']['R0']:g} {fu['design.R0']}, delta0 = {args.delta0:g} deg, r_k = "
          f"{args.rk:g}, top twist {args.twist}, {_contact_words(data)}; H = {h[0]:g} -> "
          f"{h[-1]:g} {fu['height']} in {len(h)} points ({data['seconds']:.2f} s) -> {out}")
    print(f"forces in {fu['force']}, heights in {fu['height']}; modules 1-based (1 = bottom)")
    if data["snaps"]:
        print(f"{'event':>14} {'control':>12} {'height':>10} {'force':>12}  module")
        for e in data["snaps"]:
            after = f" -> {e['force_after']:.6g}" if e["kind"] == "snap" else ""
            print(f"{e['kind']:>14} {e['control']:>12} {e['height']:>10.6f} "
                  f"{e['force']:>12.6g}  {e['module']}{after}")
    else:
        print("no snap and no limit point of the force on this path")
    for z in data["force_free"]:
        state = "stable" if z["stable"] else "unstable"
        print(f"force-free state at H = {z['height']:.6f} {fu['height']} ({state})")
    print(f"force {np.min(data['force']):.6g} .. {np.max(data['force']):.6g} {fu['force']}; wrote "
          "compress.npz, compress.json, compress.png")
    return 0 if data["ok"] else 1
