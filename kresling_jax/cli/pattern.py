"""``kresling pattern``: the flat crease pattern of a module or tower, to cut and fold.

Writes ``pattern.svg`` (at physical size with ``--units``: 1 unit = 1 mm; else in stress-free
heights ``h0``), ``pattern.dxf`` where ``ezdxf`` is installed (the ``fab`` extra) and
``pattern.json`` into ``--out``; ``--json`` prints the JSON (``segments``: every line with its
kind and end points). Angles are **degrees** here.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

from .. import _io
from . import JSON_HELP, SUMMARIES
from ._common import (
    add_units_option,
    design_radius,
    print_json,
    radius_option,
    units_of,
    warn_if_radians,
)


def register(sub) -> None:
    p = sub.add_parser(
        "pattern", help=SUMMARIES["pattern"],
        description="The flat crease pattern of one module or a tower of equal modules: a strip "
        "of 2n triangles per module with sides the polygon side 2 R0 sin(pi/n), a0 and b0 of "
        "the stress-free module, seen from the outside of the folded tube: mountain folds red "
        "dash-dot (the vertical trusses a, and the polygon sides between modules), valley folds "
        "blue dashed (the diagonals b), cut lines black, a glue tab green. With --units the "
        "drawing is at physical size in mm.")
    p.add_argument("--n", type=int, default=8, help="polygon sides (default 8)")
    p.add_argument("--R0", type=float, default=0.917,
                   help="panel radius in stress-free heights (default 0.917)")
    radius_option(p)
    p.add_argument("--delta0", type=float, default=55.0,
                   help="stress-free twist delta0 in degrees (default 55)")
    p.add_argument("--modules", type=int, default=1, help="modules in the tower (default 1)")
    add_units_option(p)
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.add_argument("--out", default=None, help="output directory for pattern.svg, pattern.dxf "
                   "and pattern.json (required unless --json)")
    p.add_argument("--force", action="store_true", help="overwrite results already in --out")
    p.set_defaults(func=_run)


def summary(args):
    """``(CreasePattern, scale, JSON-ready dict)`` of the arguments."""
    from ..geometry import module
    from ..pattern import crease_pattern, segments

    warn_if_radians(args.command, "--delta0", args.delta0)
    u = units_of(args)
    mod = module(n=args.n, R0=design_radius(args, u), delta0=math.radians(args.delta0))
    pat = crease_pattern(mod, args.modules)
    scale = 1.0 if u is None else u.length_mm
    unit = "h0" if u is None else "mm"
    data = {
        "design": {"n": args.n, "R0": float(mod.R0), "delta0_deg": args.delta0,
                   "modules": args.modules},
        "side": pat.side * scale, "a0": pat.a0 * scale, "b0": pat.b0 * scale,
        "offset": pat.offset * scale, "rise": pat.rise * scale,
        "folds": pat.fold,
        "view": "seen from the outside of the folded tube",
        "segments": segments(pat, scale),
        "units": "nondimensional" if u is None else u.as_dict(),
        "field_units": {k: unit for k in ("side", "a0", "b0", "offset", "rise",
                                          "segments.points")} | {"design.R0": "h0",
                                                                 "design.delta0_deg": "deg"},
    }
    return pat, scale, data


def _run(args) -> int:
    from ..pattern import pattern_svg, write_dxf

    if args.out is None and not args.json:
        raise ValueError("give --out DIR (where pattern.svg goes) or --json")
    pat, scale, data = summary(args)
    if args.out is not None:
        out = _io.prepare_out_dir(Path(args.out), args.force)
        unit = data["field_units"]["side"]
        title = (f"Kresling n = {args.n}, R0 = {data['design']['R0']:.4g} h0, delta0 = "
                 f"{args.delta0:g} deg, {args.modules} module(s)")
        _io.atomic_write_bytes(out / "pattern.svg", pattern_svg(
            pat, scale, unit=unit, title=title).encode())
        files = ["pattern.svg"]
        if importlib.util.find_spec("ezdxf") is not None:
            write_dxf(pat, out / "pattern.dxf", scale)
            files.append("pattern.dxf")
        _io.save_json(out / "pattern.json", data)
        data["files"] = files
        data["out"] = str(out)
    if args.json:
        print_json(data)
        return 0
    u = data["field_units"]["side"]
    print(f"crease pattern: {args.modules} module(s), n = {args.n}, delta0 = {args.delta0:g} "
          f"deg, {2 * args.n * args.modules} triangles")
    print(f"polygon side {data['side']:.4f} {u}, a0 = {data['a0']:.4f} {u}, b0 = "
          f"{data['b0']:.4f} {u}; seen from the outside: a {pat.fold['a']}, b "
          f"{pat.fold['b']}, polygon sides between modules {pat.fold['side']}")
    print(f"wrote {', '.join(data['files'])} to {data['out']}")
    return 0
