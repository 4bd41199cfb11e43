"""``kresling calibrate DATA.csv``: fit the model's stiffnesses (and damping) to measured tests.

A compression test of one module (CSV columns ``height_mm,force_N``, force positive when the
module pushes up, rows in test order, one stroke) gives ``k_a`` (N/m) and ``r_k``, by least
squares through `kresling compress`'s path (panel contact on, as its defaults); a free-decay
record (``--free-decay`` CSV ``time_s,height_mm``, with ``--mass-g``) then gives the damping
scale (`kresling_jax.calibration`). Angles are **degrees** here.
"""

from __future__ import annotations

import math

from . import JSON_HELP_NO_FILES, SUMMARIES
from ._common import print_json, warn_if_radians


def register(sub) -> None:
    p = sub.add_parser(
        "calibrate", help=SUMMARIES["calibrate"],
        description="Fit the vertical truss stiffness k_a (N/m) and r_k = k_b/k_a to a "
        "measured compression test of one module (CSV height_mm,force_N; force > 0 when the "
        "module pushes up; one stroke, rows in test order) by Levenberg-Marquardt least "
        "squares through the compression path of kresling compress (panel contact k_c = 100 "
        "k_a, t0 = 0.02 h0 as its defaults), with standard errors from the Jacobian and the "
        "residual. With --free-decay (CSV time_s,height_mm: the top panel released from rest "
        "at the first row) and --mass-g, also the damping scale of the critical rule.")
    p.add_argument("data", help="compression test CSV (columns height_mm, force_N)")
    p.add_argument("--n", type=int, required=True, help="polygon sides of the module")
    p.add_argument("--delta0", type=float, required=True,
                   help="stress-free twist delta0 in degrees")
    p.add_argument("--radius-mm", type=float, required=True, help="panel circumradius, mm")
    p.add_argument("--h0-mm", type=float, required=True,
                   help="stress-free height of the module, mm")
    p.add_argument("--twist", choices=("free", "locked"), default="free",
                   help="top-panel fixture of the test (default free)")
    p.add_argument("--free-decay", default=None, metavar="DECAY.csv",
                   help="free-decay record (columns time_s, height_mm) for the damping scale")
    p.add_argument("--mass-g", type=float, default=None,
                   help="panel mass in g (needed with --free-decay; printed in the --units "
                   "line)")
    p.add_argument("--json", action="store_true", help=JSON_HELP_NO_FILES)
    p.add_argument("--precision", choices=("f64",), default="f64",
                   help="floating-point precision (f64 only)")
    p.set_defaults(func=_run)


def summary(args) -> dict:
    """The JSON-ready result of the arguments."""
    from .. import calibration as cal

    warn_if_radians(args.command, "--delta0", args.delta0)
    for name in ("radius_mm", "h0_mm"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"--{name.replace('_', '-')} must be a finite number > 0, got {v}")
    if args.free_decay is not None and args.mass_g is None:
        raise ValueError("--free-decay needs --mass-g (the panel mass sets the time scale)")
    if args.mass_g is not None and not (math.isfinite(args.mass_g) and args.mass_g > 0):
        raise ValueError(f"--mass-g must be a finite number > 0, got {args.mass_g}")
    d = cal.design(args.n, args.radius_mm / args.h0_mm, math.radians(args.delta0), args.h0_mm,
                   twist=args.twist)
    H, F = cal.read_record(args.data, cal.COMPRESSION_COLUMNS)
    fit = cal.fit_compression(d, H, F)
    out = {**fit.as_dict(), "residual_N": float(fit.residual_rms),
           "converged": bool(fit.converged), "num_steps": int(fit.num_steps),
           "num_points": int(H.size), "twist": args.twist,
           "contact": {"contact_stiffness": float(d.contact_stiffness),
                       "thickness": float(d.thickness)},
           "design": {"n": args.n, "delta0_deg": args.delta0, "radius_mm": args.radius_mm,
                      "h0_mm": args.h0_mm, "R0": args.radius_mm / args.h0_mm}}
    if args.free_decay is not None:
        t, h = cal.read_record(args.free_decay, cal.DECAY_COLUMNS)
        dec = cal.fit_free_decay(d, t, h, k_a=out["k_a_N_per_m"], r_k=out["r_k"],
                                 mass_g=args.mass_g)
        v = dec.as_dict()
        out.update(damping_scale=v["damping_scale"],
                   release_height_mm=v["release_height_mm"],
                   residual_mm=float(dec.residual_rms),
                   decay_converged=bool(dec.converged))
        out["stderr"].update(v["stderr"])
    if args.mass_g is not None:
        out["units"] = {"length_mm": args.h0_mm, "stiffness_N_per_m": out["k_a_N_per_m"],
                        "mass_g": args.mass_g}
    out["field_units"] = {"k_a_N_per_m": "N/m", "r_k": "1", "residual_N": "N (RMS)",
                          "damping_scale": "1 (zeta = s a0/sqrt(n))",
                          "release_height_mm": "mm", "residual_mm": "mm (RMS)",
                          "design.radius_mm": "mm", "design.h0_mm": "mm",
                          "contact.contact_stiffness": "k_a", "contact.thickness": "h0"}
    return out


def _run(args) -> int:
    out = summary(args)
    ok = out["converged"] and out.get("decay_converged", True)
    if args.json:
        print_json(out)
        return 0 if ok else 1
    e = out["stderr"]
    print(f"compression test {args.data}: {out['num_points']} points, top twist "
          f"{args.twist}, panel contact k_c = {out['contact']['contact_stiffness']:g} k_a")
    print(f"k_a = {out['k_a_N_per_m']:.6g} +- {e['k_a_N_per_m']:.2g} N/m")
    print(f"r_k = {out['r_k']:.6g} +- {e['r_k']:.2g}")
    print(f"residual {out['residual_N']:.3g} N (RMS); "
          f"{'converged' if out['converged'] else 'NOT converged'} in {out['num_steps']} steps")
    if "damping_scale" in out:
        print(f"damping scale s = {out['damping_scale']:.6g} +- {e['damping_scale']:.2g} "
              f"(zeta = s a0/sqrt(n)); release at {out['release_height_mm']:.4f} mm; residual "
              f"{out['residual_mm']:.3g} mm (RMS)")
    if "units" in out:
        spec = ",".join(f"{k}={v:.6g}" for k, v in out["units"].items())
        print(f"for the other commands: --units {spec}")
    return 0 if ok else 1
