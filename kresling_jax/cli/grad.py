"""``kresling grad QUANTITY``: value and gradient of a differentiable design quantity."""

from __future__ import annotations

import math

import numpy as np

from .._format import DIMENSIONLESS, ENERGY, FREQUENCY, LENGTH, gradient_unit
from ..design import QUANTITIES, QUANTITY_INFO, USES_COMPRESSION, value_and_grad
from ..geometry import module
from . import JSON_HELP_NO_FILES, SUMMARIES
from ._common import (
    COMPRESSION,
    POSITIVE,
    add_design_options,
    add_units_option,
    check_design,
    design_radius,
    print_json,
    radius_option,
    units_of,
    warn_if_radians,
)

# Gradient units at the CLI (which speaks degrees): d(value)/d(param) per unit of the parameter.
GRAD_UNITS = {"delta0": "per_degree", "R0": "per_unit_R0", "r_k": "per_unit_r_k"}
# The quantity kind (kresling_jax.units.KINDS) of each unit of `QUANTITY_INFO`.
_KINDS = {DIMENSIONLESS: "dimensionless", ENERGY: "energy", LENGTH: "length",
          FREQUENCY: "frequency"}


def quantity_table() -> list[dict]:
    """``{"name", "description", "unit"}`` of every quantity, in registry order."""
    return [{"name": q, "description": QUANTITY_INFO[q][0], "unit": _unit(q)}
            for q in QUANTITIES]


def _unit(quantity: str) -> str:
    u = QUANTITY_INFO[quantity][1]
    return u[1:-1] if u.startswith("(") and u.endswith(")") else u.split(" (", 1)[0]


def register(sub) -> None:
    p = sub.add_parser(
        "grad", help=SUMMARIES["grad"],
        description="Value and gradient w.r.t. delta0 (per DEGREE) and R0 (and r_k with "
        "--wrt-rk) of a design quantity of one module (implicit differentiation of equilibria, "
        "forward mode through the deployment simulation). Undefined quantities (e.g. no "
        "second stable state) are an error, exit code 2.")
    p.add_argument("quantity", nargs="?", help="quantity name (see --list)")
    p.add_argument("--list", action="store_true",
                   help="print one line per quantity (name, description, unit) and exit")
    add_design_options(p)
    p.add_argument("--wrt-rk", action="store_true", help="also differentiate w.r.t. r_k")
    p.add_argument("--compression", type=COMPRESSION, default=None,
                   help=f"initial/prescribed height fraction for {', '.join(USES_COMPRESSION)}, "
                   "in (0, 2] (default 0.5)")
    p.add_argument("--t1", type=POSITIVE, default=None, help="deployed_height: final time, "
                   "> 0 (default 30)")
    p.add_argument("--json", action="store_true", help=JSON_HELP_NO_FILES)
    p.add_argument("--precision", choices=("f64", "f32"), default="f64",
                   help="floating-point precision (default f64)")
    add_units_option(p)
    radius_option(p)
    p.set_defaults(func=_run)


def _run(args) -> int:
    if args.list:
        table = quantity_table()
        if args.json:
            print_json(table)
        else:
            width = max(len(q["name"]) for q in table)
            for q in table:
                print(f"{q['name']:<{width}}  {q['description']}  [{q['unit']}]")
        return 0
    if args.quantity is None:
        raise ValueError("give a QUANTITY (or --list)")
    if args.quantity not in QUANTITIES:
        raise ValueError(f"unknown quantity {args.quantity!r}; known: {', '.join(QUANTITIES)}")
    check_design(args)
    warn_if_radians(args.command, "--delta0", args.delta0)
    u = units_of(args)
    mod = module(n=args.n, R0=design_radius(args, u), delta0=math.radians(args.delta0),
                 r_k=args.rk)
    opts = {}
    if args.quantity in USES_COMPRESSION:
        opts["compression"] = 0.5 if args.compression is None else args.compression
    elif args.compression is not None:
        raise ValueError(f"quantity {args.quantity!r} takes no --compression")
    if args.t1 is not None:
        if args.quantity != "deployed_height":
            raise ValueError("--t1 applies to deployed_height only")
        if not args.t1 > 0:
            raise ValueError(f"--t1 must be > 0, got {args.t1}")
        opts["t1"] = args.t1
    params = ("delta0", "R0", "r_k") if args.wrt_rk else ("delta0", "R0")
    res = value_and_grad(args.quantity, mod, params=params, **opts)
    grad = dict(zip(params, np.asarray(res.grad).tolist()))
    grad["delta0"] *= math.pi / 180.0  # per degree at the CLI
    desc, unit = QUANTITY_INFO[args.quantity][0], _unit(args.quantity)
    value, grad_units = float(res.value), {k: GRAD_UNITS[k] for k in grad}
    R0 = float(mod.R0)
    if u is not None:  # physical: the value's unit, per degree, per mm of R0, per unit r_k
        from ..units import unit_name

        kind = _KINDS[QUANTITY_INFO[args.quantity][1]]
        f = u.factor(kind)
        value, unit = value * f, unit_name(kind, u)
        grad = {k: v * f / (u.length_mm if k == "R0" else 1.0) for k, v in grad.items()}
        head = "" if kind == "dimensionless" else f"{unit}_"
        grad_units = {k: head + (GRAD_UNITS[k] if k != "R0" else "per_mm_of_R0") for k in grad}
        R0 *= u.length_mm
    out = {"quantity": args.quantity, "description": desc, "value": value,
           "unit": unit, "grad": grad, "grad_units": grad_units,
           "design": {"n": args.n, "R0": R0, "delta0_deg": args.delta0, "r_k": args.rk},
           "units": "nondimensional" if u is None else u.as_dict(),
           "field_units": {"value": unit, **{f"grad.{k}": v for k, v in grad_units.items()},
                           "design.R0": "h0" if u is None else "mm",
                           "design.delta0_deg": "deg"},
           **({"options": opts} if opts else {})}
    if args.json:
        print_json(out)
    else:
        print(f"{args.quantity} = {out['value']:.12g} {unit}  ({desc})")
        for k, v in grad.items():
            per = (gradient_unit(QUANTITY_INFO[args.quantity][1], k, degrees=True) if u is None
                   else grad_units[k].replace("_", " "))
            print(f"  d/d({k}) = {v:.12g} {per}")
    return 0
