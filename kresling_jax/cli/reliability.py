"""``kresling reliability [SCENE|file.toml]``: the probability that a structure deploys when it is
built and released with manufacturing scatter (`kresling_jax.reliability`).

Angles are **degrees** here (``--delta0``, ``--delta0-sd``; the gradient's ``delta0`` is per
degree). The structure is a preset or TOML scene, or a module (``--n --R0 --delta0 --rk``, a
chain of ``--modules`` alike) released at ``--compression``. ``--out`` receives
``reliability.npz`` (self-describing: entry ``metadata``; every sample and its outcome) and
``reliability.png``; the basin engine's chunks go to ``--out``'s ``chunks`` folder, so that a
rerun of the same command resumes. With ``--units`` the release heights and ``R0`` print in mm
and the gradients per mm (``--radius-mm`` gives ``R0``); the other inputs stay nondimensional.
"""

from __future__ import annotations

import argparse
import math
import re
from pathlib import Path

import numpy as np

from .. import _io
from .._checks import check_delta0
from ..basins import DEFAULT_T_MAX, Contact, Integrator, Storage
from . import JSON_HELP, SUMMARIES
from ._common import (
    COMPRESSION,
    FINITE,
    NONNEGATIVE,
    POSITIVE,
    SIDES,
    THICKNESS,
    TOLERANCE,
    add_units_option,
    convert_output,
    count,
    design_radius,
    number,
    output_dir,
    print_json,
    radius_option,
    timestamped,
    units_metadata,
    units_of,
    wants_files,
)

CV = number(0.0, 1.0, high_open=True)  # a coefficient of variation
_DESIGN = ("n", "R0", "delta0", "rk", "modules")


def register(sub) -> None:
    p = sub.add_parser("reliability", help=SUMMARIES["reliability"],
                       description="Sample a structure's manufacturing and release scatter and "
                       "release every sample through the basin engine: the probability that "
                       "every module deploys, with a 95 % interval (Wilson, widened over the "
                       "undecided samples). Angles in degrees.")
    p.add_argument("scene", nargs="?", default=None,
                   help="preset name (see: kresling scenes) or a .toml scene file; default: "
                   "the module of --n --R0 --delta0 --rk")
    p.add_argument("--n", type=SIDES, default=None, help="polygon sides (default 8)")
    p.add_argument("--R0", type=POSITIVE, default=None,
                   help="panel radius in stress-free heights (default 0.917)")
    p.add_argument("--delta0", type=FINITE, default=None,
                   help="stress-free twist in degrees, in [0, 180 - 360/n) (default 55)")
    radius_option(p)
    p.add_argument("--rk", type=POSITIVE, default=None, help="stiffness ratio (default 1)")
    p.add_argument("--modules", type=count(1), default=None,
                   help="modules of the chain (default 1)")
    p.add_argument("--compression", type=COMPRESSION, default=None,
                   help="release height, fraction of the stress-free height, in (0, 2] "
                   "(default 0.3; a scene's own)")
    g = p.add_argument_group("scatter (standard deviations; CV = coefficient of variation)")
    g.add_argument("--delta0-sd", type=NONNEGATIVE, default=0.0, metavar="DEG",
                   help="delta0, degrees, one draw per module (default 0)")
    g.add_argument("--delta0-per-structure", action="store_true",
                   help="one delta0 draw for the whole structure instead of one per module")
    g.add_argument("--R0-sd", type=NONNEGATIVE, default=0.0, metavar="S",
                   help="R0, stress-free heights, one draw per structure (default 0)")
    g.add_argument("--rk-cv", type=CV, default=0.0, metavar="V", help="r_k, per module")
    g.add_argument("--truss-cv", type=CV, default=0.0, metavar="V",
                   help="every truss's stiffness factor (both families)")
    g.add_argument("--damping-cv", type=CV, default=0.0, metavar="V",
                   help="every truss's damping factor (both families)")
    g.add_argument("--truss-scope", choices=("truss", "module"), default="truss",
                   help="one truss factor per truss (default: the full model) or per module "
                   "and family (axisymmetric: the axial model)")
    g.add_argument("--compression-sd", type=NONNEGATIVE, default=0.0, metavar="S",
                   help="release height, one draw per structure (default 0)")
    g.add_argument("--kick-velocity-sd", type=NONNEGATIVE, nargs=3, default=(0.0, 0.0, 0.0),
                   metavar=("VX", "VY", "VZ"), help="top panel's initial velocity")
    g.add_argument("--kick-omega-sd", type=NONNEGATIVE, nargs=3, default=(0.0, 0.0, 0.0),
                   metavar=("WX", "WY", "WZ"),
                   help="top panel's initial angular velocity, rad per unit time")
    g.add_argument("--distribution", choices=("normal", "lognormal", "uniform"),
                   default="normal", help="of every scattered quantity but the kicks "
                   "(default normal; mean at the nominal value)")
    g.add_argument("--truncate", action="store_true",
                   help="confine draws to the allowed ranges (the distribution conditioned on "
                   "them); without it a scatter that can leave a range is refused")
    m = p.add_argument_group("map mode (P over a design parameter × release height)")
    m.add_argument("--param", choices=("delta0", "R0", "r_k"), default=None,
                   help="swept design parameter (delta0 in degrees); with --start --stop --num "
                   "and --compression-start --compression-stop --compression-num")
    m.add_argument("--start", type=FINITE, default=None, help="first parameter value")
    m.add_argument("--stop", type=FINITE, default=None, help="last parameter value")
    m.add_argument("--num", type=count(1), default=None, help="number of parameter values")
    m.add_argument("--compression-start", type=COMPRESSION, default=0.1,
                   help="first release height (default 0.1)")
    m.add_argument("--compression-stop", type=COMPRESSION, default=0.9,
                   help="last release height (default 0.9)")
    m.add_argument("--compression-num", type=count(1), default=9,
                   help="number of release heights (default 9)")
    p.add_argument("--samples", type=count(1), default=1000,
                   help="samples (default 1000; per cell in map mode)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--grad", action="store_true",
                   help="also dP/d(delta0, R0, compression) of the nominal values "
                   "(likelihood ratio) with standard errors")
    p.add_argument("--model", choices=("auto", "axial", "full"), default="auto",
                   help="auto (default: axial for axisymmetric scatter, else full)")
    p.add_argument("--t1", type=POSITIVE, default=1000.0, help="first horizon (default 1000)")
    p.add_argument("--t-max", type=POSITIVE, default=None,
                   help=f"cap of the adaptive horizon (default max({DEFAULT_T_MAX:g}, --t1))")
    p.add_argument("--rtol", type=TOLERANCE, default=1e-6, help="default 1e-6")
    p.add_argument("--atol", type=TOLERANCE, default=1e-8, help="default 1e-8")
    p.add_argument("--contact-stiffness", type=NONNEGATIVE, default=None,
                   help="panel-contact stiffness (default: the scene's, else 0: off)")
    p.add_argument("--thickness", type=THICKNESS, default=0.02,
                   help="panel-contact thickness (default 0.02)")
    p.add_argument("--precision", choices=("f64", "f32"), default="f64",
                   help="floating-point precision (default f64)")
    p.add_argument("--devices", type=count(1), default=None, metavar="K",
                   help="CPU devices (one core each) the samples are split over (default: "
                   "one per core, as kresling basin)")
    p.add_argument("--out", default=None, help="output directory (default "
                   "runs/reliability/TIMESTAMP; with --json only if given)")
    p.add_argument("--force", action="store_true", help="overwrite files in --out")
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.add_argument("--progress", action="store_true", help="progress line on stderr")
    add_units_option(p)
    p.set_defaults(func=_run)


def _design(args):
    import kresling_jax as kj

    from ..scenes import get_scene

    given = [f"--{k}" for k in _DESIGN if getattr(args, k) is not None] + (
        ["--radius-mm"] if args.radius_mm is not None else [])
    if args.scene is not None:
        if given:
            raise ValueError(f"give a scene or the design options, not both: {given} with "
                             f"scene {args.scene!r}")
        return get_scene(args.scene), None
    n = 8 if args.n is None else args.n
    delta0 = 55.0 if args.delta0 is None else args.delta0
    check_delta0("--delta0", delta0, n, degrees=True, n_name="--n")
    R0 = design_radius(args, units_of(args))
    mod = kj.module(n=n, R0=0.917 if R0 is None else R0,
                    delta0=math.radians(delta0), r_k=1.0 if args.rk is None else args.rk)
    return mod, (1 if args.modules is None else args.modules)


def _scatter(args):
    from ..reliability import Scatter, Spread

    def sp(sd):
        return Spread(float(sd), args.distribution, args.truncate)

    return Scatter(delta0=sp(math.radians(args.delta0_sd)), R0=sp(args.R0_sd),
                   r_k=sp(args.rk_cv), compression=sp(args.compression_sd),
                   k_vertical=sp(args.truss_cv), k_diagonal=sp(args.truss_cv),
                   c_vertical=sp(args.damping_cv), c_diagonal=sp(args.damping_cv),
                   kick_velocity=tuple(args.kick_velocity_sd),
                   kick_omega=tuple(args.kick_omega_sd),
                   delta0_per_module=not args.delta0_per_structure,
                   truss_scope=args.truss_scope)


# A problem file's [scatter] table (`kresling optimize`, problem "reliable_compaction"): its
# keys, the options above they stand for, and their defaults.
SCATTER_TABLE = {"delta0_sd_deg": 0.0, "delta0_per_structure": False, "R0_sd": 0.0,
                 "rk_cv": 0.0, "truss_cv": 0.0, "damping_cv": 0.0, "truss_scope": "truss",
                 "compression_sd": 0.0, "kick_velocity_sd": [0.0, 0.0, 0.0],
                 "kick_omega_sd": [0.0, 0.0, 0.0], "distribution": "normal", "truncate": False}


def scatter_from_table(table, where: str):
    """The `Scatter` of a TOML table with the keys of `SCATTER_TABLE` (each optional; angles
    in degrees), or a `ValueError` that names `where` and the key."""
    from .._checks import check_real

    if not isinstance(table, dict):
        raise ValueError(f"{where} must be a table of {', '.join(SCATTER_TABLE)}, got {table!r}")
    for key in table:
        if key not in SCATTER_TABLE:
            raise ValueError(f"unknown key {key!r} in {where}; allowed: "
                             f"{', '.join(SCATTER_TABLE)}")
    v = dict(SCATTER_TABLE, **table)
    choices = {"truss_scope": ("truss", "module"),
               "distribution": ("normal", "lognormal", "uniform")}
    for key, allowed in choices.items():
        if v[key] not in allowed:
            raise ValueError(f"{where} {key} must be one of {allowed}, got {v[key]!r}")
    for key in ("delta0_per_structure", "truncate"):
        if not isinstance(v[key], bool):
            raise ValueError(f"{where} {key} must be true or false, got {v[key]!r}")
    for key in ("kick_velocity_sd", "kick_omega_sd"):
        if not (isinstance(v[key], list) and len(v[key]) == 3):
            raise ValueError(f"{where} {key} must be a list of three numbers, got {v[key]!r}")
    try:
        for key in ("delta0_sd_deg", "R0_sd", "rk_cv", "truss_cv", "damping_cv",
                    "compression_sd"):
            check_real(f"{where} {key}", v[key], low=0.0, scalar=True)
        for key in ("kick_velocity_sd", "kick_omega_sd"):
            check_real(f"{where} {key}", v[key], low=0.0)
        return _scatter(argparse.Namespace(
            delta0_sd=v["delta0_sd_deg"], R0_sd=v["R0_sd"], rk_cv=v["rk_cv"],
            compression_sd=v["compression_sd"], truss_cv=v["truss_cv"],
            damping_cv=v["damping_cv"], kick_velocity_sd=v["kick_velocity_sd"],
            kick_omega_sd=v["kick_omega_sd"], delta0_per_structure=v["delta0_per_structure"],
            truss_scope=v["truss_scope"], distribution=v["distribution"],
            truncate=v["truncate"]))
    except (TypeError, ValueError) as err:
        msg = in_table_words(str(err)).replace("[scatter] ", "")
        if not msg.startswith(where):
            msg = f"{where}: {msg}"
        raise ValueError(msg) from None


# The scatter's fields, and the command-line option and problem-file [scatter] key that set
# each (for its errors in the user's words).
_SCATTER_WORDS = {"delta0": ("--delta0-sd", "delta0_sd_deg"), "R0": ("--R0-sd", "R0_sd"),
                  "r_k": ("--rk-cv", "rk_cv"),
                  "compression": ("--compression-sd", "compression_sd"),
                  "k_vertical": ("--truss-cv", "truss_cv"),
                  "k_diagonal": ("--truss-cv", "truss_cv"),
                  "c_vertical": ("--damping-cv", "damping_cv"),
                  "c_diagonal": ("--damping-cv", "damping_cv")}
_TRUNCATE = ("pass --truncate (or --distribution lognormal for a factor)",
             "set truncate = true in [scatter] (or distribution = \"lognormal\" for a factor)")


def _in_words(text: str, table: bool) -> str:
    """A scatter's error in the words of the command line, or of a problem file's [scatter]
    table (`table`)."""
    text = re.sub(r"Scatter\.(\w+)", lambda m: (
        ("[scatter] " if table else "") + _SCATTER_WORDS[m[1]][table]
        if m[1] in _SCATTER_WORDS else m[0]), text)
    return re.sub(r"pass Spread\([^)]*\)", _TRUNCATE[table], text)


def in_table_words(text: str) -> str:
    """A scatter's error in the words of a problem file's [scatter] table."""
    return _in_words(text, table=True)


def _checked_sample(*a, **kw) -> None:
    """`kresling_jax.reliability.sample` of one sample, before any work: the scatter's range
    errors in the command line's words."""
    from ..reliability import sample

    try:
        sample(*a, **kw)
    except ValueError as err:
        raise ValueError(_in_words(str(err), table=False)) from None


def _run(args) -> int:
    from ..reliability import deployment_probability
    from .basin import _use_cores

    units_of(args)  # a bad --units is an error before anything is computed
    _use_cores(argparse.Namespace(devices=args.devices, coordinator=None))
    if args.param is not None:
        return _run_map(args)
    design, modules = _design(args)
    scatter = _scatter(args)
    compression = args.compression if args.compression is not None or modules is None else 0.3
    _checked_sample(design, scatter, 1, args.seed, compression=compression,
                    num_modules=modules)
    contact = (None if args.contact_stiffness is None or args.contact_stiffness == 0
               else Contact(args.contact_stiffness, args.thickness))
    out = output_dir(args, timestamped("reliability"), resume=True) if wants_files(
        args) else None
    storage = Storage(out_dir=None if out is None else out / "chunks",
                      progress=bool(args.progress))
    res = deployment_probability(
        design, scatter, args.samples, args.seed, compression=compression,
        num_modules=modules, model=args.model, grad=args.grad, contact=contact,
        integrator=Integrator(t1=args.t1, t_max=args.t_max, rtol=args.rtol, atol=args.atol),
        storage=storage)
    summary = dict(probability=res.probability, ci95=list(res.ci95),
                   num_samples=res.num_samples, num_deployed=res.num_deployed,
                   num_undecided=res.num_undecided, per_module=np.asarray(res.per_module),
                   model=res.model, seconds=res.seconds, seed=args.seed,
                   out=None if out is None else str(out))
    if compression is not None:
        summary["compression"] = compression
    if res.gradient is not None:
        summary["grad"], summary["grad_stderr"] = res.gradient.as_dict(degrees=True)
    summary = _in_units(summary, units_of(args))
    if out is not None:
        _save(out, res, summary, args)
    if args.json:
        print_json(summary)
    else:
        _print(summary)
    return 0


# Per unit of each gradient parameter at the command line (delta0 in degrees; R0 and the
# release height in h0, or mm with --units).
_PER = {"delta0": "per deg", "R0": "per h0", "compression": "per h0"}


def _in_units(summary: dict, u) -> dict:
    """The point-mode summary with ``units`` and ``field_units``: the release height in mm and
    the gradients per mm of ``R0`` and of the release height with `u`, else as computed."""
    out = convert_output(summary, {"compression": "length"}, u)
    if "grad" in out:
        for key in ("grad", "grad_stderr"):
            out[key] = {k: v if v is None or u is None or k == "delta0" else v / u.length_mm
                        for k, v in out[key].items()}
            for k in _PER:
                out["field_units"][f"{key}.{k}"] = (
                    _PER[k] if u is None or k == "delta0" else _PER[k].replace("h0", "mm"))
    return out


def _save(out: Path, res, summary: dict, args) -> None:
    from ..plotting import plot_reliability
    from ..scenes import OUTCOMES

    s = res.samples
    arrays = dict(delta0_deg=np.degrees(s.delta0), R0=s.R0, r_k=s.r_k,
                  compression=s.compression, truss_factors=s.factors, kick_velocity=s.velocity,
                  kick_omega=s.omega, outcomes=res.outcomes, deployed=res.deployed,
                  status=res.status, t_final=np.asarray(res.cells.t_final))
    units = dict(delta0_deg="degrees, (samples, modules)", R0="stress-free heights",
                 r_k="dimensionless, (samples, modules)",
                 compression="fraction of the stress-free height",
                 truss_factors="dimensionless, (samples, 4, modules, n): stiffness factors of "
                 "the vertical and diagonal trusses, then damping factors of both",
                 kick_velocity="stress-free heights per time unit, space frame",
                 kick_omega="radians per time unit, space frame",
                 outcomes=f"index into {list(OUTCOMES)}, (samples, modules), bottom first",
                 deployed="bool: every module deployed", status="basin CellStatus code",
                 t_final="time units sqrt(m/k_a): when decided (or stopped)")
    _io.save_described_npz(out / "reliability.npz", arrays, units=units,
                           description="deployment probability under scatter: every sample "
                           "and its outcome", summary={k: v for k, v in summary.items()
                                                        if k != "per_module"} | dict(
                               per_module=list(map(float, summary["per_module"]))),
                           command={k: v for k, v in vars(args).items()
                                    if k not in ("func", "created_out")},
                           **units_metadata(units_of(args)))
    _io.save_figure(out / "reliability.png", plot_reliability(res, units=units_of(args)),
                    dpi=120)


def _print(s: dict) -> None:
    lo, hi = s["ci95"]
    print(f"P(deploy) = {s['probability']:.4f}, 95 % interval [{lo:.4f}, {hi:.4f}] "
          f"({s['num_deployed']} of {s['num_samples']} samples deployed, "
          f"{s['num_undecided']} undecided; {s['model']} model, {s['seconds']:.1f} s)")
    if len(s["per_module"]) > 1:
        print("per module (bottom first): " + ", ".join(f"{p:.4f}" for p in s["per_module"]))
    if "grad" in s:
        for k in ("delta0", "R0", "compression"):
            v, e = s["grad"][k], s["grad_stderr"][k]
            unit = s["field_units"][f"grad.{k}"]
            print(f"dP/d{k} = " + ("not estimable (not scattered)" if v is None
                                    else f"{v:.4g} ± {e:.2g} {unit}"))
    if s["out"]:
        print(f"wrote {s['out']}/reliability.npz and reliability.png")


def _run_map(args) -> int:
    """Map mode: `kresling_jax.reliability.probability_map` beside the deterministic map."""
    from ..basins import basin_map
    from ..plotting import plot_probability_map
    from ..reliability import probability_map

    if None in (args.start, args.stop, args.num):
        raise ValueError("--param needs --start, --stop and --num")
    if args.scene is not None or args.grad:
        raise ValueError("map mode (--param) takes a module design, and no --grad")
    args.delta0 = args.start if args.param == "delta0" and args.delta0 is None else args.delta0
    base, modules = _design(args)
    values = np.linspace(args.start, args.stop, args.num)
    if args.param == "delta0":
        for v in (args.start, args.stop):
            check_delta0("--start/--stop", v, base.n, degrees=True, n_name="--n")
        values = np.radians(values)
    elif np.any(values <= 0):
        raise ValueError(f"--start/--stop for {args.param} must be > 0")
    comps = np.linspace(args.compression_start, args.compression_stop, args.compression_num)
    scatter = _scatter(args)
    for c in (comps.min(), comps.max()):
        _checked_sample(base, scatter, 1, args.seed, compression=float(c), num_modules=modules)
    contact = (None if not args.contact_stiffness
               else Contact(args.contact_stiffness, args.thickness))
    out = output_dir(args, timestamped("reliability")) if wants_files(args) else None
    integrator = Integrator(t1=args.t1, t_max=args.t_max, rtol=args.rtol, atol=args.atol)
    pm = probability_map(args.param, values, comps, scatter, args.samples, args.seed, base=base,
                         num_modules=modules, contact=contact, integrator=integrator,
                         storage=Storage(progress=bool(args.progress)))
    shown = np.linspace(args.start, args.stop, args.num)  # as given (degrees for delta0)
    summary = dict(param=args.param, values=shown, compressions=comps,
                   probability=np.asarray(pm.probability), ci95=np.asarray(pm.ci95),
                   num_undecided=np.asarray(pm.num_undecided), num_samples=pm.num_samples,
                   model=pm.model, seconds=pm.seconds, seed=args.seed,
                   out=None if out is None else str(out))
    if out is not None:
        bm = basin_map(args.param, values, comps, base=base, num_modules=modules,
                       contact=contact, integrator=integrator)
        _io.save_described_npz(
            out / "reliability_map.npz",
            dict(values=shown, compressions=comps, probability=np.asarray(pm.probability),
                 ci95=np.asarray(pm.ci95), num_deployed=np.asarray(pm.num_deployed),
                 num_undecided=np.asarray(pm.num_undecided), basin_labels=np.asarray(
                     bm.labels)[:, 0, :]),
            units=dict(values="degrees" if args.param == "delta0" else "design units",
                       compressions="fraction of the stress-free height",
                       probability="P(every module deploys), (values, compressions)",
                       ci95="95 % interval, (values, compressions, 2)",
                       num_deployed="count", num_undecided="count",
                       basin_labels="deterministic map's labels (modules deployed; -1 "
                       "undecided)"),
            description="deployment probability map under scatter",
            command={k: v for k, v in vars(args).items() if k not in ("func", "created_out")},
            **units_metadata(units_of(args)))
        _io.save_figure(out / "reliability_map.png",
                        plot_probability_map(pm, bm, units=units_of(args)), dpi=120)
    summary = convert_output(summary, {
        "values": {"delta0": "deg", "R0": "length"}.get(args.param, "dimensionless"),
        "compressions": "length"}, units_of(args))
    if args.json:
        print_json(summary)
    else:
        print(f"P(deploy) over {args.param} × release height: {pm.probability.shape[0]} × "
              f"{pm.probability.shape[1]} cells, {pm.num_samples} samples each, {pm.model} "
              f"model, {pm.seconds:.1f} s; P from {pm.probability.min():.3f} to "
              f"{pm.probability.max():.3f}")
        if out is not None:
            print(f"wrote {out}/reliability_map.npz and reliability_map.png")
    return 0
