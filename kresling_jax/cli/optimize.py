"""``kresling optimize PROBLEM.toml``: solve a declarative design problem.

TOML keys (angles in **degrees**; every key optional except ``problem``; any other key is an
error naming it):

- ``problem``: ``"max_compaction"``, ``"frequency_ratio"``, ``"isolation_frequency"``,
  ``"target_snap_through"``, ``"most_robust_deployment"`` or ``"reliable_compaction"``.
- Base module: ``n`` (8), ``R0`` (0.917; the fixed ``R0`` of ``most_robust_deployment``),
  ``r_k`` (1), ``r_c`` (1).
- ``max_compaction``: ``barrier_max`` (2e-4), ``min_height`` (0.05).
  ``frequency_ratio``: ``ratio_max`` (0.3).
  ``isolation_frequency``: ``target_frequency`` (0.1, angular), ``transmissibility_max``
  (0.5), ``damping_scale`` (1), ``payload_mass`` (1).
  ``target_snap_through``: ``force`` (1e-3, the snap-through force, k_a h0),
  ``force_rtol`` (1e-3), ``min_height`` (0.05, below 1).
  These four: ``starts`` (list of ``[delta0_deg, R0]``), ``delta0_bounds_deg``,
  ``R0_bounds`` (``[lo, hi]``), and the optimiser's ``rtol``, ``atol``, ``ctol``,
  ``max_outer``.
- ``most_robust_deployment``: ``brackets_deg`` (list of ``[lo, hi]``), ``num_modules`` (4),
  ``tol_deg`` (0.02), ``compression_bracket`` (``[lo, hi]`` height fractions), ``t1`` (30).
- ``reliable_compaction`` (the lowest release height certified to deploy under scatter):
  ``delta0_deg`` (55), ``num_modules`` (1), ``target`` (0.99, for the lower end of the 95 %
  interval), ``compressions`` (release heights tried; default 0.05 to 0.95 in steps of
  0.05), ``num_samples`` (400 per height), ``seed`` (0), ``contact_stiffness`` (0: no panel
  contact), ``t1`` (1000, the integrator's first horizon) and a table ``[scatter]`` with the
  spreads of ``kresling reliability``: ``delta0_sd_deg``, ``delta0_per_structure``,
  ``R0_sd``, ``rk_cv``, ``truss_cv``, ``damping_cv``, ``truss_scope``, ``compression_sd``,
  ``kick_velocity_sd``, ``kick_omega_sd`` (lists of three), ``distribution``, ``truncate``
  (every spread 0 unless given).
- Any problem: a table ``[units]`` (``length_mm``, ``stiffness_N_per_m``, ``mass_g``) prints
  the results in physical units (``R0`` in mm, frequencies in Hz, energies in mJ); the keys
  above stay nondimensional.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np

from .. import problems
from .._checks import (
    COMPRESSION_MAX,
    check_compression,
    check_delta0,
    check_int,
    check_real,
    check_sides,
)
from ..geometry import module
from . import JSON_HELP_NO_FILES, SUMMARIES
from ._common import convert_output, plain, print_json, warn

_BASE = ("problem", "n", "R0", "r_k", "r_c", "units")
_OPT = ("starts", "delta0_bounds_deg", "R0_bounds", "rtol", "atol", "ctol", "max_outer")
KEYS = {
    "max_compaction": _BASE + _OPT + ("barrier_max", "min_height"),
    "frequency_ratio": _BASE + _OPT + ("ratio_max",),
    "isolation_frequency": _BASE + _OPT + ("target_frequency", "transmissibility_max",
                                           "damping_scale", "payload_mass"),
    "target_snap_through": _BASE + _OPT + ("force", "force_rtol", "min_height"),
    "most_robust_deployment": _BASE + ("brackets_deg", "num_modules", "tol_deg",
                                       "compression_bracket", "t1"),
    "reliable_compaction": _BASE + ("delta0_deg", "num_modules", "target", "compressions",
                                    "num_samples", "seed", "contact_stiffness", "t1",
                                    "scatter"),
}


def register(sub) -> None:
    p = sub.add_parser("optimize", help=SUMMARIES["optimize"],
                       description=plain(__doc__.split("\n\n", 1)[1]),
                       formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    p.add_argument("problem", help="path to a problem .toml (see examples/)")
    p.add_argument("--json", action="store_true", help=JSON_HELP_NO_FILES)
    p.add_argument("--precision", choices=("f64", "f32"), default="f64",
                   help="floating-point precision (default f64)")
    p.set_defaults(func=_run)


def load_problem(path) -> dict:
    """Parse and validate a problem file; **returns** its dict (unknown keys raise)."""
    from pathlib import Path

    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"problem file {path} is not valid TOML: {err}") from None
    name = data.get("problem")
    if not isinstance(name, str) or name not in KEYS:
        raise ValueError(f"problem must be one of {sorted(KEYS)}, got {name!r}")
    for key in data:
        if key not in KEYS[name]:
            raise ValueError(f"unknown key {key!r} for problem {name!r}; allowed: "
                             f"{', '.join(KEYS[name])}")
    if "units" in data:
        from ..units import units_from_table

        data["units"] = units_from_table(data["units"], where=f"problem file {path} [units]")
    check_problem(data)
    return data


# Ranges of the numeric keys of a problem file (docs/model.md, "Allowed ranges"):
# (low, high, low open, high open).
_RANGES = {
    "R0": (0.0, None, True, False), "r_k": (0.0, None, True, False),
    "r_c": (0.0, None, False, False), "rtol": (0.0, 1.0, True, True),
    "atol": (0.0, 1.0, True, True), "ctol": (0.0, 1.0, True, True),
    "barrier_max": (0.0, None, True, False), "min_height": (0.0, COMPRESSION_MAX, True, False),
    "ratio_max": (0.0, None, True, False), "target_frequency": (0.0, None, True, False),
    "transmissibility_max": (0.0, None, True, False), "damping_scale": (0.0, None, False, False),
    "payload_mass": (0.0, None, False, False), "tol_deg": (0.0, None, True, False),
    "t1": (0.0, None, True, False), "force": (0.0, None, True, False),
    "force_rtol": (0.0, 1.0, True, True), "target": (0.0, 1.0, True, True),
    "contact_stiffness": (0.0, None, False, False),
}


def _key(name: str) -> str:
    return f"problem key {name!r}"


def _pair_in(name: str, v, check) -> None:
    """`v` is ``[lo, hi]``, two numbers with ``lo < hi``, each passing `check(name, x)`."""
    if not (isinstance(v, list) and len(v) == 2):
        raise ValueError(f"{_key(name)} must be a list [lo, hi] of two numbers, got {v!r}")
    for x in v:
        check(_key(name), x)
    if not v[0] < v[1]:
        raise ValueError(f"{_key(name)} must have lo < hi, got {v!r}")


def check_problem(data: dict) -> None:
    """The values of a problem file's keys: types and ranges, each a `ValueError` naming its
    key (the keys themselves are checked by `load_problem`). Angles are in degrees
    (``*_deg``). A ``[scatter]`` table becomes its `kresling_jax.reliability.Scatter`."""
    try:
        _check_values(data)
    except TypeError as err:  # a value of the wrong type: the same error as a bad value
        raise ValueError(str(err)) from None


def _check_values(data: dict) -> None:
    n = check_sides(_key("n"), data.get("n", 8))

    def delta0(name, x):
        check_delta0(name, x, n, degrees=True)

    def positive(name, x):
        check_real(name, x, low=0.0, low_open=True, scalar=True)

    def height(name, x):
        check_compression(name, x)

    for key, (low, high, low_open, high_open) in _RANGES.items():
        if key in data:
            check_real(_key(key), data[key], low=low, high=high, low_open=low_open,
                       high_open=high_open, scalar=True)
    if "max_outer" in data:
        check_int(_key("max_outer"), data["max_outer"], low=1, high=10_000)
    if data["problem"] == "target_snap_through" and "min_height" in data:
        check_real(_key("min_height"), data["min_height"], low=0.0, high=1.0, low_open=True,
                   high_open=True, scalar=True, why="a compressed height of one module")
    if "delta0_deg" in data:
        delta0(_key("delta0_deg"), data["delta0_deg"])
    if "num_samples" in data:
        check_int(_key("num_samples"), data["num_samples"], low=1, high=MAX_SAMPLES)
    if "seed" in data:
        check_int(_key("seed"), data["seed"], low=0, high=2**32 - 1)
    if "compressions" in data:
        c = data["compressions"]
        if not (isinstance(c, list) and c and len(c) <= 1000):
            raise ValueError(f"{_key('compressions')} must be a list of 1 to 1000 release "
                             f"heights, got {c!r}")
        for x in c:
            height(_key("compressions"), x)
    if "scatter" in data:
        from .reliability import scatter_from_table

        data["scatter"] = scatter_from_table(data["scatter"], "problem table [scatter]")
    if "num_modules" in data:
        check_int(_key("num_modules"), data["num_modules"], low=1, high=4096)
    if "delta0_bounds_deg" in data:
        _pair_in("delta0_bounds_deg", data["delta0_bounds_deg"], delta0)
    if "R0_bounds" in data:
        _pair_in("R0_bounds", data["R0_bounds"], positive)
    if "compression_bracket" in data:
        _pair_in("compression_bracket", data["compression_bracket"], height)
    if "brackets_deg" in data:
        brackets = data["brackets_deg"]
        if not isinstance(brackets, list) or not brackets:
            raise ValueError(f"{_key('brackets_deg')} must be a non-empty list of [lo, hi], "
                             f"got {brackets!r}")
        for b in brackets:
            _pair_in("brackets_deg", b, delta0)
    if "starts" in data:
        starts = data["starts"]
        if not isinstance(starts, list) or not starts or not all(
                isinstance(x, list) and len(x) == 2 for x in starts):
            raise ValueError(f"{_key('starts')} must be a non-empty list of [delta0_deg, R0], "
                             f"got {starts!r}")
        for d, r in starts:
            delta0(_key("starts") + " delta0_deg", d)
            positive(_key("starts") + " R0", r)


MAX_SAMPLES = 10_000_000  # samples per release height of reliable_compaction


def _pair(data, key, default, deg=False):
    v = data.get(key, default)
    if not (isinstance(v, list) and len(v) == 2 and all(isinstance(u, (int, float)) for u in v)):
        raise ValueError(f"{key} must be a list [lo, hi] of two numbers, got {v!r}")
    return tuple(math.radians(u) if deg else float(u) for u in v)


def solve(data: dict) -> dict:
    """Solve a validated problem dict; **returns** the JSON-ready summary."""
    name = data["problem"]
    base = module(n=data.get("n", 8), R0=data.get("R0", 0.917), r_k=data.get("r_k", 1.0),
                  r_c=data.get("r_c", 1.0))
    if name == "most_robust_deployment":
        brackets = data.get("brackets_deg", [[63.0, 66.0], [63.5, 65.5], [64.0, 66.25]])
        if not isinstance(brackets, list) or not brackets:
            raise ValueError(f"brackets_deg must be a list of [lo, hi], got {brackets!r}")
        br = [_pair({"brackets_deg": b}, "brackets_deg", None, deg=True) for b in brackets]
        opts = dict(bracket=_pair(data, "compression_bracket", [0.05, 0.99]),
                    t1=float(data.get("t1", 30.0)))
        res = problems.most_robust_deployment(
            br, R0=float(data.get("R0", 0.917)), base=base,
            num_modules=int(data.get("num_modules", 4)),
            delta0_tol=math.radians(float(data.get("tol_deg", 0.02))), **opts)
        conv = np.asarray(res.converged)
        k = int(np.argmin(np.asarray(res.threshold)))
        d_opt = math.degrees(float(res.delta0[k]))
        lo, hi = (math.degrees(v) for v in br[k])
        at_edge = min(d_opt - lo, hi - d_opt) <= 2 * math.degrees(float(res.width[k]))
        return {
            "problem": name,
            "optimum": {"delta0": d_opt, "R0": data.get("R0", 0.917)},
            "objective": float(res.threshold[k]),
            "objective_name": "deploy_threshold (lowest initial height fraction that deploys)",
            "constraints": [],
            "bounds": {"delta0": {"lower": lo, "upper": hi, "at_bound": (
                "lower" if at_edge and d_opt - lo < hi - d_opt else
                "upper" if at_edge else None)}},
            "on_bound": ["delta0"] if at_edge else [],
            "starts": [{"delta0": math.degrees(float(d)), "threshold": float(t)}
                       for d, t in zip(np.asarray(res.delta0), np.asarray(res.threshold))],
            "history_length": int(res.history_delta0.shape[0]),
            "converged": bool(np.all(conv)),
            "message": res.message,
        }
    if name == "reliable_compaction":
        return _reliable(data)
    opts = {k: data[k] for k in ("rtol", "atol", "ctol") if k in data}
    if "max_outer" in data:
        opts["max_outer"] = int(data["max_outer"])
    d_default = [40.0, 66.0] if name in ("frequency_ratio", "isolation_frequency") else [45.0, 66.0]
    r_default = {"max_compaction": [0.6, 1.2], "target_snap_through": [0.6, 1.5]}.get(
        name, [0.6, 1.6])
    opts["delta0_bounds"] = _pair(data, "delta0_bounds_deg", d_default, deg=True)
    opts["R0_bounds"] = _pair(data, "R0_bounds", r_default)
    if "starts" in data:
        starts = np.asarray(data["starts"], float)
        if starts.ndim != 2 or starts.shape[1] != 2:
            raise ValueError(f"starts must be a list of [delta0_deg, R0], got {data['starts']!r}")
        opts["x0"] = np.c_[np.radians(starts[:, 0]), starts[:, 1]]
    if name == "max_compaction":
        res = problems.max_compaction(barrier_max=float(data.get("barrier_max", 2e-4)),
                                      min_height=float(data.get("min_height", 0.05)),
                                      base=base, **opts)
    elif name == "target_snap_through":
        res = problems.target_snap_through(
            force=float(data.get("force", 1e-3)), force_rtol=float(data.get("force_rtol", 1e-3)),
            min_height=float(data.get("min_height", 0.05)), base=base, **opts)
    elif name == "isolation_frequency":
        res = problems.isolation_frequency(
            target_frequency=float(data.get("target_frequency", 0.1)),
            transmissibility_max=float(data.get("transmissibility_max", 0.5)),
            damping_scale=float(data.get("damping_scale", 1.0)),
            payload_mass=float(data.get("payload_mass", 1.0)), base=base, **opts)
    else:
        res = problems.frequency_ratio(ratio_max=float(data.get("ratio_max", 0.3)), base=base,
                                       **opts)
    x = np.asarray(res.x)
    k = res.best if res.best >= 0 else 0
    ctol = float(opts.get("ctol", 1e-6))
    bounds = {"delta0": [math.degrees(v) for v in opts["delta0_bounds"]],
              "R0": list(opts["R0_bounds"])}
    optimum = {"delta0": math.degrees(x[k, 0]), "R0": float(x[k, 1])}
    bound_info = {p: _bound_info(optimum[p], *bounds[p]) for p in optimum}
    return {
        "problem": name,
        "optimum": optimum,
        "objective": float(res.objective[k]),
        "objective_name": OBJECTIVES[name][0],
        "constraints": _constraints(name, data, np.asarray(res.constraints[k]), ctol),
        "bounds": bound_info,
        "on_bound": [p for p, b in bound_info.items() if b["at_bound"]],
        "starts": [{"delta0": math.degrees(a), "R0": float(b), "objective": float(f)}
                   for (a, b), f in zip(x, np.asarray(res.objective))],
        "history_length": res.num_iterations + 1,
        "converged": bool(np.all(np.asarray(res.converged))),
        "message": res.message,
    }


def _reliable(data: dict) -> dict:
    """`problems.reliable_compaction` of a validated problem dict: the summary."""
    from ..basins import Contact, Integrator
    from ..reliability import Scatter
    from .reliability import in_table_words

    base = module(n=data.get("n", 8), R0=data.get("R0", 0.917), r_k=data.get("r_k", 1.0),
                  r_c=data.get("r_c", 1.0), delta0=math.radians(data.get("delta0_deg", 55.0)))
    target = float(data.get("target", 0.99))
    k_c = float(data.get("contact_stiffness", 0.0))
    try:
        res = problems.reliable_compaction(
            data.get("scatter", Scatter()), base=base,
            num_modules=int(data.get("num_modules", 1)), target=target,
            compressions=data.get("compressions"), num_samples=int(data.get("num_samples", 400)),
            key=int(data.get("seed", 0)), contact=Contact(k_c) if k_c > 0 else None,
            integrator=Integrator(t1=float(data.get("t1", 1000.0))))
    except ValueError as err:
        raise ValueError(in_table_words(str(err))) from None
    comps, P, ci = (np.asarray(a) for a in (res.compressions, res.probability, res.ci95))
    found = not math.isnan(res.height)
    k = int(np.flatnonzero(comps == res.height)[0]) if found else int(np.argmax(ci[:, 0]))
    return {
        "problem": "reliable_compaction",
        "optimum": {"height": res.height if found else None,
                    "delta0": math.degrees(float(base.delta0))},
        "objective": res.height if found else None,
        "objective_name": "lowest release height whose 95 % interval of P(every module "
                          "deploys) lies at or above target",
        "constraints": [{
            "name": "deployment_probability", "description": "lower end of the 95 % interval "
            "of the probability that every module deploys >= target",
            "value": float(ci[k, 0]), "relation": ">=", "bound": target, "unit": "dimensionless",
            "g": target - float(ci[k, 0]), "tolerance": 0.0, "satisfied": found}],
        "bounds": {}, "on_bound": [],
        "heights": [{"compression": float(c), "probability": float(p), "ci95": [float(a), float(b)]}
                    for c, p, (a, b) in zip(comps, P, ci)],
        "num_samples": res.num_samples, "num_modules": int(data.get("num_modules", 1)),
        "model": res.model, "converged": found,
        "message": (f"certified at height {res.height:g}" if found else
                    f"no height of the grid is certified (the highest lower end is "
                    f"{float(ci[k, 0]):.4f} at {float(comps[k]):g}, below target {target:g}): "
                    "more samples or other heights"),
    }


# Objective of each optimisation problem: (name, unit).
OBJECTIVES = {
    "max_compaction": ("compaction_ratio (minimised)", "dimensionless"),
    "target_snap_through": ("compaction_ratio (minimised)", "dimensionless"),
    "frequency_ratio": ("minus off_axis_frequency (minimised, i.e. the off-axis frequency "
                        "maximised)", "sqrt(k_a/m), angular frequency"),
    "isolation_frequency": ("minus off_axis_frequency with the payload (minimised, i.e. the "
                            "off-axis frequency maximised)", "sqrt(k_a/m), angular frequency"),
}
BOUND_RTOL = 1e-4  # a parameter within this fraction of its bound width ends on the bound


def _bound_info(value: float, lo: float, hi: float) -> dict:
    tol = BOUND_RTOL * (hi - lo)
    at = "lower" if value - lo <= tol else "upper" if hi - value <= tol else None
    return {"lower": lo, "upper": hi, "at_bound": at}


def _constraints(name: str, data: dict, g: np.ndarray, ctol: float) -> list[dict]:
    """Every constraint of the problem in its own terms, from the scaled ``g <= 0`` values:
    name, value, relation and bound (in the constraint's unit), ``g`` and whether it holds
    (``g <= tolerance``, the optimiser's feasibility tolerance ``ctol``)."""
    if name == "max_compaction":
        b_max = float(data.get("barrier_max", 2e-4))
        h_min = float(data.get("min_height", 0.05))
        specs = [("energy_barrier_deploy", "<=", b_max, (g[0] + 1.0) * b_max, "k_a h0^2",
                  "barrier from the compressed to the deployed state <= barrier_max"),
                 ("stable_height_compressed", ">=", h_min,
                  h_min * math.sqrt(max(1.0 - g[1], 0.0)), "h0",
                  "compressed stable height >= min_height")]
    elif name == "target_snap_through":
        f_t, rtol = float(data.get("force", 1e-3)), float(data.get("force_rtol", 1e-3))
        h_min = float(data.get("min_height", 0.05))
        # g = ±(F/F_t - 1)/rtol - 1: the force from the upper inequality.
        specs = [("snap_through_force", "<=", f_t * (1 + rtol), f_t * (1 + (g[0] + 1) * rtol),
                  "k_a h0", "snap-through force <= force (1 + force_rtol)"),
                 ("snap_through_force", ">=", f_t * (1 - rtol), f_t * (1 + (g[0] + 1) * rtol),
                  "k_a h0", "snap-through force >= force (1 - force_rtol)"),
                 ("stable_height_compressed", ">=", h_min,
                  h_min * math.sqrt(max(1.0 - g[2], 0.0)), "h0",
                  "compressed stable height >= min_height")]
    elif name == "isolation_frequency":
        t_max = float(data.get("transmissibility_max", 0.5))
        specs = [("transmissibility", "<=", t_max, (g[0] + 1.0) * t_max, "dimensionless",
                  "axial transmissibility from base to payload at target_frequency <= "
                  "transmissibility_max")]
    else:
        r_max = float(data.get("ratio_max", 0.3))
        specs = [("frequency_ratio", "<=", r_max, (g[0] + 1.0) * r_max, "dimensionless",
                  "axial / off-axis frequency at the stress-free state <= ratio_max")]
    return [{"name": n, "description": d, "value": v, "relation": rel, "bound": b, "unit": u,
             "g": float(gi), "tolerance": ctol, "satisfied": bool(gi <= ctol)}
            for (n, rel, b, v, u, d), gi in zip(specs, g)]


# The kind of the output's fields (kresling_jax.units.KINDS: converted by a [units] table), or
# their unit; the objective's kind per problem.
FIELD_KINDS = {"optimum.delta0": "deg", "optimum.R0": "length", "bounds.delta0.lower": "deg",
               "bounds.delta0.upper": "deg", "bounds.R0.lower": "length",
               "bounds.R0.upper": "length", "starts.delta0": "deg", "starts.R0": "length"}
OBJECTIVE_KINDS = {"max_compaction": "dimensionless", "frequency_ratio": "frequency",
                   "isolation_frequency": "frequency", "target_snap_through": "dimensionless",
                   "most_robust_deployment": "fraction of the stress-free height",
                   "reliable_compaction": "fraction of the stress-free height"}
# The kind of a constraint's unit.
_CONSTRAINT_KINDS = {"k_a h0^2": "energy", "k_a h0": "force", "h0": "length",
                     "dimensionless": "dimensionless"}


def physical(out: dict, u) -> dict:
    """`solve`'s summary with ``units`` and ``field_units`` (every field in physical units
    with `u`, a `kresling_jax.units.Units`; the frequency objectives in Hz, as maximised)."""
    from ..units import unit_name

    kinds = dict(FIELD_KINDS, objective=OBJECTIVE_KINDS[out["problem"]])
    if out["problem"] == "reliable_compaction":
        kinds.update({"optimum.height": kinds["objective"],
                      "heights.compression": kinds["objective"]})
    kinds["starts.objective"] = kinds["objective"]
    out = convert_output(out, kinds, u)
    for c in out["constraints"]:
        kind = _CONSTRAINT_KINDS[c["unit"]]
        if u is not None:
            c["value"], c["bound"] = (v * u.factor(kind) for v in (c["value"], c["bound"]))
        c["unit"] = unit_name(kind, u)
    return out


def _run(args) -> int:
    data = load_problem(args.problem)
    out = physical(solve(data), data.get("units"))
    if args.json:
        print_json(out)
    elif out["problem"] == "reliable_compaction":
        print(f"reliable_compaction: delta0 = {out['optimum']['delta0']:g} deg, "
              f"{out['num_modules']} module(s), {out['num_samples']} samples per height "
              f"({out['model']} model): {out['message']}")
        for h in out["heights"]:
            print(f"  height {h['compression']:.4g}: P = {h['probability']:.4f}, 95 % "
                  f"[{h['ci95'][0]:.4f}, {h['ci95'][1]:.4f}]")
    else:
        o, fu = out["optimum"], out["field_units"]
        print(f"{out['problem']}: delta0 = {o['delta0']:.6f} deg, R0 = {o['R0']:.6f} "
              f"{fu['optimum.R0']}, objective = {out['objective']:.9g} {fu['objective']}")
        print(f"converged: {out['converged']} ({out['message']}); "
              f"history {out['history_length']} iterations")
        for c in out["constraints"]:
            print(f"constraint {c['name']}: {c['value']:.6g} {c['relation']} {c['bound']:.6g} "
                  f"{c['unit']}: {'satisfied' if c['satisfied'] else 'VIOLATED'}")
    for p in out["on_bound"]:
        b = out["bounds"][p]
        key = {"delta0": "delta0_bounds_deg", "R0": "R0_bounds"}.get(p, p)
        if out["problem"] == "most_robust_deployment":
            key = "brackets_deg"
        warn("optimize", key, f"{p} ends on its {b['at_bound']} bound ({b[b['at_bound']]:g}"
             f"{' deg' if p == 'delta0' else ''}): the optimum may lie outside the box; "
             "widen it to check")
    return 0 if out["converged"] else 1
