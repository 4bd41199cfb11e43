"""``kresling response``: frequency response of one module to harmonic base motion.

The linear transmissibility ``|T(Ω)|`` (base displacement to the top panel centre's absolute
displacement, along ``E3`` or ``E1``) about a stable state, from the linearised model with the
chain's truss damping (`kresling_jax.response.transmissibility`); with ``--amplitude``, also
the nonlinear steady-state amplitude ratio from simulations of the base motion
(`kresling_jax.response.nonlinear_response`). Frequencies are **angular** ``Ω`` (radians per
time unit) in units of ``sqrt(k_a/m)``, as ``kresling modal`` reports them.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from .. import _io
from . import JSON_HELP, SUMMARIES
from ._common import (
    add_design_options,
    add_solver_options,
    add_units_option,
    check_design,
    convert_output,
    design_radius,
    output_dir,
    print_json,
    radius_option,
    to_jsonable,
    units_metadata,
    units_of,
    warn,
    warn_if_radians,
)

FREQUENCY_UNIT = ("angular frequency Omega (rad per time unit) in units of sqrt(k_a/m), "
                  "nondimensional; cycles per time unit = Omega / (2 pi)")
MAX_ROWS = 40
# The kind of every JSON field (kresling_jax.units.KINDS: converted with --units), or its unit.
FIELD_KINDS = {
    "design.delta0": "deg", "design.R0": "length", "frequency": "frequency",
    "natural_frequencies.axial": "frequency", "natural_frequencies.off_axis": "frequency",
    "peak.frequency": "frequency", "peak.transmissibility": "dimensionless",
    "transmissibility": "top panel displacement amplitude per base amplitude",
    "phase_deg": "deg", "state_height": "length", "amplitude": "length", "zeta": "damping",
    "payload_mass": "mass", "amplitude_ratio": "dimensionless", "peak_ratio": "dimensionless",
}


def register(sub) -> None:
    p = sub.add_parser(
        "response", help=SUMMARIES["response"],
        description="Transmissibility of one module from harmonic base motion to its top panel "
        "(linear, about stable state A or B, with the truss damping of the critical rule "
        "zeta = SCALE a0/sqrt(n)); with --amplitude also the nonlinear steady state from "
        "simulations. Frequencies are angular (rad per time unit) in units of sqrt(k_a/m), as "
        "kresling modal reports them; log-spaced from --freq-start to --freq-stop.")
    add_design_options(p)
    p.add_argument("--damping", type=float, default=1.0,
                   help="damping scale SCALE >= 0 of the critical rule, zeta = SCALE a0/sqrt(n) "
                   "(default 1; 0.05 is lightly damped)")
    p.add_argument("--payload-mass", type=float, default=0.0,
                   help="payload mass m_p on the top panel, in panel masses (default 0)")
    p.add_argument("--state", choices=("A", "B"), default="A",
                   help="A: the stress-free state (default); B: the other stable state")
    p.add_argument("--direction", choices=("axial", "off_axis"), default="axial",
                   help="axial: base motion and response along E3 (default); off_axis: along E1")
    p.add_argument("--freq-start", type=float, default=None,
                   help="lowest angular frequency (default: a tenth of the lowest natural "
                   "frequency of the excited modes)")
    p.add_argument("--freq-stop", type=float, default=None,
                   help="highest angular frequency (default: twice the highest natural "
                   "frequency of the excited modes)")
    p.add_argument("--num", type=int, default=400, help="number of frequencies (default 400)")
    p.add_argument("--amplitude", type=float, default=None,
                   help="base displacement amplitude (h0) of the nonlinear simulations (default: "
                   "linear response only)")
    p.add_argument("--sweep", choices=("independent", "up", "down"), default="independent",
                   help="nonlinear runs: each frequency on its own (default), or stepped up or "
                   "down in frequency from the previous run's final state")
    p.add_argument("--cycles", type=int, default=10,
                   help="periods simulated per frequency (default 10)")
    p.add_argument("--measure-cycles", type=int, default=2,
                   help="last periods measured, even (default 2)")
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.add_argument("--out", default=None,
                   help="write response.npz (self-describing), response.png and response.json "
                   "into this directory")
    p.add_argument("--force", action="store_true", help="overwrite results already in --out")
    add_solver_options(p)
    add_units_option(p)
    radius_option(p)
    p.set_defaults(func=_run)


def _check(args) -> None:
    if args.num < 2:
        raise ValueError(f"--num must be an integer >= 2, got {args.num}")
    if not (math.isfinite(args.damping) and args.damping >= 0):
        raise ValueError(f"--damping must be a finite number >= 0, got {args.damping}")
    if not (math.isfinite(args.payload_mass) and args.payload_mass >= 0):
        raise ValueError(f"--payload-mass must be a finite number >= 0, got {args.payload_mass}")
    for name in ("freq_start", "freq_stop", "amplitude"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise ValueError(f"--{name.replace('_', '-')} must be a finite number > 0, got {v}")
    if (args.freq_start is not None and args.freq_stop is not None
            and not args.freq_stop > args.freq_start):
        raise ValueError(f"--freq-stop must be > --freq-start, got {args.freq_stop} <= "
                         f"{args.freq_start}")
    if args.cycles < 2 or args.measure_cycles < 2 or args.measure_cycles % 2 or (
            args.cycles < args.measure_cycles):
        raise ValueError(f"--measure-cycles must be even and >= 2 and --cycles >= "
                         f"--measure-cycles, got {args.measure_cycles} and {args.cycles}")


def _run(args) -> int:
    import jax.numpy as jnp

    from ..geometry import module
    from ..loads import loads as make_loads
    from ..response import (
        equilibrium_coords,
        linear_system,
        module_chain,
        nonlinear_response,
        transmissibility,
    )

    _check(args)
    check_design(args)
    warn_if_radians("response", "--delta0", args.delta0)
    out = None if args.out is None else output_dir(args, args.out)
    u = units_of(args)
    mod = module(n=args.n, R0=design_radius(args, u), delta0=math.radians(args.delta0),
                 r_k=args.rk)
    ch = module_chain(mod, damping_scale=args.damping)
    if args.precision == "f32":
        import jax

        ch = jax.tree_util.tree_map(
            lambda x: x.astype(jnp.float32) if hasattr(x, "dtype") and jnp.issubdtype(
                x.dtype, jnp.floating) else x, ch)
    coords = equilibrium_coords(ch, args.state)
    lo = make_loads(1, payload_mass=args.payload_mass, dtype=coords.dtype) if (
        args.payload_mass > 0) else None
    sys = linear_system(ch, coords, lo)
    if not bool(sys.stable):
        raise ValueError(f"--state {args.state}: the state is unstable (a negative stiffness "
                         "eigenvalue), it has no steady-state response")
    nat = np.asarray(sys.natural_frequencies)
    axial = np.asarray(sys.is_axial)
    excited = nat[axial] if args.direction == "axial" else nat[~axial]
    excited = excited[excited > 0]
    start = args.freq_start if args.freq_start is not None else 0.1 * float(excited.min())
    stop = args.freq_stop if args.freq_stop is not None else 2.0 * float(excited.max())
    if not stop > start:
        raise ValueError(f"--freq-stop ({stop:g}) must be > --freq-start ({start:g})")
    freqs = np.geomspace(start, stop, args.num)
    t0 = time.perf_counter()
    tr = transmissibility(ch, coords, freqs, direction=args.direction, loads=lo, system=sys)
    T = np.asarray(tr.transmissibility)
    k = tr.peak_index
    data = {
        "design": {"n": args.n, "R0": float(mod.R0), "delta0": args.delta0, "r_k": args.rk},
        "damping_scale": args.damping,
        "zeta": float(ch.zeta[0]),
        "payload_mass": args.payload_mass,
        "state": args.state,
        "state_height": float(coords[0, 2]),
        "direction": args.direction,
        "natural_frequencies": {"axial": nat[axial], "off_axis": nat[~axial]},
        "frequency": freqs,
        "transmissibility": T,
        "phase_deg": np.degrees(np.asarray(tr.phase)),
        "peak": {"frequency": float(freqs[k]), "transmissibility": float(T[k])},
    }
    nl = None
    if args.amplitude is not None:
        nl = nonlinear_response(ch, coords, freqs, args.amplitude, direction=args.direction,
                                sweep=args.sweep, cycles=args.cycles,
                                measure_cycles=args.measure_cycles, loads=lo,
                                solver=args.solver, rtol=args.rtol, atol=args.atol)
        data.update({
            "amplitude": args.amplitude, "sweep": args.sweep, "cycles": args.cycles,
            "measure_cycles": args.measure_cycles, "model": nl.model,
            "amplitude_ratio": np.asarray(nl.amplitude_ratio[0]),
            "peak_ratio": np.asarray(nl.peak_ratio[0]), "drift": np.asarray(nl.drift[0]),
            "ok": np.asarray(nl.ok[0]),
        })
        bad = int(np.sum(~np.asarray(nl.ok[0])))
        if bad:
            warn("response", "--amplitude", f"{bad} of {len(freqs)} simulations did not "
                 "complete (their amplitude_ratio is null in JSON)")
        drifting = int(np.sum(np.asarray(nl.drift[0]) > 0.01))
        if drifting:
            warn("response", "--cycles", f"at {drifting} frequencies the response still "
                 "changes by more than 1 % between the halves of the measuring window: raise "
                 "--cycles for a steady state")
    data["wall_time_s"] = time.perf_counter() - t0
    if out is not None:
        _write(out, args, data, tr, nl, mod, u)
        data["out"] = args.out
    data = convert_output(data, FIELD_KINDS, u)
    if args.json:
        if nl is not None:
            data["amplitude_ratio"] = np.where(data["ok"], data["amplitude_ratio"], np.nan)
        print_json(data)
    else:
        _print(data)
    return 0


def _write(out: Path, args, data: dict, tr, nl, mod, u) -> None:
    from ..plotting import plot_response

    arrays = {"frequency": data["frequency"], "transmissibility": data["transmissibility"],
              "phase_rad": np.asarray(tr.phase),
              "natural_frequencies": np.asarray(tr.system.natural_frequencies),
              "is_axial": np.asarray(tr.system.is_axial)}
    units = {"frequency": FREQUENCY_UNIT, "transmissibility": FIELD_KINDS["transmissibility"],
             "phase_rad": "rad, arg T (the top panel lags by -phase)",
             "natural_frequencies": "undamped natural frequencies of the state, " + FREQUENCY_UNIT,
             "is_axial": "bool: the mode is axial (p3, gamma), else off-axis"}
    if nl is not None:
        arrays.update(amplitude_ratio=np.asarray(nl.amplitude_ratio[0]),
                      peak_ratio=np.asarray(nl.peak_ratio[0]), drift=np.asarray(nl.drift[0]),
                      ok=np.asarray(nl.ok[0]))
        units.update(amplitude_ratio="first harmonic of the top panel's absolute displacement "
                     "per base amplitude (simulated)",
                     peak_ratio="half the peak-to-peak displacement per base amplitude",
                     drift="relative change of the first harmonic between the halves of the "
                     "measuring window", ok="bool: the simulation completed")
    meta = {k: data[k] for k in ("damping_scale", "zeta", "payload_mass", "state",
                                 "state_height", "direction", "peak")}
    if nl is not None:
        meta.update({k: data[k] for k in ("amplitude", "sweep", "cycles", "measure_cycles",
                                          "model")})
    _io.save_described_npz(
        out / "response.npz", arrays, units=units,
        description=f"transmissibility from {args.direction} base motion to the top panel of one "
        f"module about state {args.state}" + (" with simulated amplitude ratios"
                                               if nl is not None else ""),
        module=_io.module_metadata(mod), **meta, **units_metadata(u))
    title = (f"δ0 = {args.delta0:g}°, R0 = {args.R0:g}, state {args.state}, "
             f"damping {args.damping:g}, {args.direction}")
    _io.save_figure(out / "response.png", plot_response(tr, nl, title=title, units=u), dpi=110)
    _io.save_json(out / "response.json", to_jsonable(convert_output(data, FIELD_KINDS, u)))


def _print(d: dict) -> None:
    des, fu = d["design"], d["field_units"]
    print(f"module n = {des['n']}, R0 = {des['R0']:g} {fu['design.R0']}, delta0 = "
          f"{des['delta0']:g} deg, r_k = {des['r_k']:g}; state {d['state']} (height "
          f"{d['state_height']:.4f} {fu['state_height']}); damping scale "
          f"{d['damping_scale']:g} (zeta = {d['zeta']:.4g} {fu['zeta']}); payload "
          f"{d['payload_mass']:g} {fu['payload_mass']}; {d['direction']} base motion")
    nat = ", ".join(f"{f:.4f}" for f in d["natural_frequencies"][
        "axial" if d["direction"] == "axial" else "off_axis"])
    physical = d["units"] != "nondimensional"
    print(f"frequencies: {fu['frequency'] if physical else FREQUENCY_UNIT}")
    print(f"natural frequencies of the excited modes: {nat}")
    print(f"peak |T| = {d['peak']['transmissibility']:.4g} at {d['peak']['frequency']:.5g}")
    nl = "amplitude_ratio" in d
    head = f"{'frequency':>12} {'|T| linear':>12}" + (f" {'simulated':>12}" if nl else "")
    print(head)
    n = len(d["frequency"])
    step = 1 if n <= MAX_ROWS else -(-n // MAX_ROWS)
    for i in range(0, n, step):
        row = f"{d['frequency'][i]:>12.5g} {d['transmissibility'][i]:>12.5g}"
        if nl:
            row += (f" {d['amplitude_ratio'][i]:>12.5g}" if d["ok"][i] else f" {'-':>12}")
        print(row)
    if step > 1:
        print(f"(showed one row every {step} frequencies; --json or --out give every one)")
    if "out" in d:
        print(f"wrote response.npz, response.png, response.json to {d['out']}")
