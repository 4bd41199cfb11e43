"""``kresling run [SCENE]``: simulate a scene, write its trajectory and plot, print a summary."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import numpy as np

from .. import _io
from ..scenes import DEFAULT_SCENE, MODEL_CHOICES, get_scene, run_scene
from . import JSON_HELP, SUMMARIES
from ._common import (
    POSITIVE,
    add_solver_options,
    add_units_option,
    convert_output,
    count,
    output_dir,
    print_json,
    to_jsonable,
    units_metadata,
    units_of,
    wants_files,
    warn,
    warn_if_radians,
)

# The kind of every summary field (kresling_jax.units.KINDS: converted with --units), or its unit.
FIELD_KINDS = {"final_heights": "length", "final_twists": "deg", "decided_at": "time",
               "t_final": "time", "t1": "time", "scene_t1": "time", "rtol": "dimensionless",
               "wall_time_s": "s (wall clock)",
               "final_max_rate": "max |dy/dt| of the solver state (nondimensional)"}


def register(sub) -> None:
    p = sub.add_parser("run", help=SUMMARIES["run"],
                       description="Simulate a preset scene or a TOML scene file. Angles are "
                       "printed in degrees.")
    p.add_argument("scene", nargs="?", default=DEFAULT_SCENE,
                   help=f"preset name (see: kresling scenes) or path to a .toml scene "
                   f"(default {DEFAULT_SCENE})")
    p.add_argument("--out", default=None,
                   help="output directory (default: a new runs/SCENE/TIMESTAMP directory)")
    p.add_argument("--force", action="store_true", help="overwrite results already in --out")
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.add_argument("--model", choices=MODEL_CHOICES, default="auto",
                   help="auto (default: axial when the scene is axisymmetric), axial or full")
    p.add_argument("--t1", type=POSITIVE, default=None,
                   help="override the scene's duration, > 0 (time units sqrt(m/k_a))")
    p.add_argument("--max-steps", type=count(1), default=65536, help="solver step budget")
    p.add_argument("--until-decided", action=argparse.BooleanOptionalAction, default=True,
                   help="if the outcome is still undecided at t1, run again with the duration "
                   "doubled until it is decided or the duration would pass --t-max (default "
                   "on; --no-until-decided stops at t1)")
    p.add_argument("--t-max", type=POSITIVE, default=1e4,
                   help="cap on the duration with --until-decided (default 10000)")
    p.add_argument("--animate", action="store_true",
                   help="also write animation.gif, a 3D animation of the trajectory (at most "
                   "about 100 frames; trusses coloured by strain; a frame k/K line on stderr "
                   "while it draws)")
    p.add_argument("--frame-size", type=frame_size, default=DEFAULT_FRAME, metavar="WxH",
                   help="size of the animation's frames in pixels, e.g. 960x1080 (default "
                   f"{DEFAULT_FRAME[0]}x{DEFAULT_FRAME[1]}; the drawing scales with the height)")
    p.add_argument("--html", action="store_true",
                   help="also write trajectory.html, a 3D view to turn in a browser, with a "
                   "time slider (self-contained, opens offline; at most 200 frames; needs "
                   "pip install 'kresling_jax[view]')")
    p.add_argument("--fold", action="store_true",
                   help="also write trajectory.fold, the trajectory in the FOLD format of "
                   "origami tools, one frame per saved time (docs/exchange.md)")
    add_solver_options(p)
    add_units_option(p)
    p.set_defaults(func=_run)


DEFAULT_FRAME = (320, 360)  # pixels of an animation frame (4 x 4.5 inches at 80 dpi)
FRAME_HEIGHT_INCHES = 4.5  # the frame's drawing is laid out at this height, then scaled
MAX_FRAME_PIXELS = 4096


def frame_size(text: str) -> tuple[int, int]:
    """An argparse type: ``WxH``, two pixel counts in ``[16, 4096]``."""
    w, sep, h = text.lower().partition("x")
    try:
        size = (int(w), int(h)) if sep else None
    except ValueError:
        size = None
    if size is None or not all(16 <= v <= MAX_FRAME_PIXELS for v in size):
        raise argparse.ArgumentTypeError(f"must be WxH, two pixel counts in [16, "
                                         f"{MAX_FRAME_PIXELS}] (e.g. 960x1080), got {text!r}")
    return size


def _frame_progress(stream=None):
    """``progress(k, K)`` for `kresling_jax.plotting.animate`: on a terminal one line
    ``kresling run: animation frame k/K`` rewritten in place, elsewhere a line at every tenth
    of the frames."""
    stream = sys.stderr if stream is None else stream
    tty = stream.isatty()

    def report(k: int, total: int) -> None:
        line = f"kresling run: animation frame {k}/{total}"
        if tty:
            stream.write(f"\r{line}" + ("\n" if k == total else ""))
        elif k == total or 10 * k // total > 10 * (k - 1) // total:
            stream.write(line + "\n")
        stream.flush()

    return report


def _run(args) -> int:
    from ..scenes import scene_units

    sc = get_scene(args.scene)
    if args.html:
        from ..plotting import require_plotly

        require_plotly()  # before the run, not after it
    # --units, else the scene file's [units] table, else nondimensional.
    u = units_of(args) or scene_units(args.scene)
    _warn_scene(args, sc)
    asked = {f"--{k}": f for k, f in (("animate", "animation.gif"), ("html", "trajectory.html"),
                                        ("fold", "trajectory.fold")) if getattr(args, k)}
    if asked and not wants_files(args):
        raise ValueError(f"{', '.join(asked)} write{'s' if len(asked) == 1 else ''} "
                         f"{', '.join(asked.values())} into --out: with --json, give --out DIR")
    out = None
    if wants_files(args):
        out = output_dir(args, Path("runs") / sc.name / time.strftime("%Y%m%d-%H%M%S"))
    t0 = time.perf_counter()
    res = run_scene(sc, model=args.model, solver=args.solver, rtol=args.rtol, atol=args.atol,
                    precision=args.precision, max_steps=args.max_steps, t1=args.t1,
                    until_decided=args.until_decided, t_max=args.t_max)
    jax.block_until_ready(res)
    wall = time.perf_counter() - t0
    sol = res.solution
    facts = _run_facts(res)
    summary = {
        "scene": sc.name,
        "description": sc.description,
        "model": res.model,
        "model_reason": res.model_reason,
        "status": sol.status_name,
        "ok": bool(facts["ok"]),
        "final_heights": facts["final_heights"],
        "final_twists": np.degrees(facts["final_twists"]),
        "outcome": list(res.outcome),
        "decided_at": float(res.decided_at) if res.decided else None,
        "loaded": sc.loads is not None,
        "deployed": np.asarray(res.deployed),
        "inverted": facts["inverted"],
        "t_final": float(sol.t_final),
        "t1": float(res.scene.t1),
        "scene_t1": float(sc.t1 if args.t1 is None else args.t1),
        "num_steps": int(sol.num_steps),
        "num_accepted_steps": int(sol.num_accepted_steps),
        "num_rejected_steps": int(sol.num_rejected_steps),
        "solver": args.solver,
        "rtol": res.rtol,
        "atol": res.atol,
        "precision": args.precision,
        "until_decided": bool(args.until_decided),
        "wall_time_s": wall,
        "out": None if out is None else str(out),
    }
    rate = float(facts["final_max_rate"])
    summary["final_max_rate"] = rate
    meta = _trajectory_metadata(args, res, summary)  # nondimensional, as the arrays
    summary = convert_output(summary, FIELD_KINDS, u)
    if out is not None:
        _save(args, out, res, summary, meta, u)
    if args.json:
        print_json(summary)
    else:
        _print_summary(summary)
    _warn_unsettled(args, res, rate)
    if not summary["ok"]:
        print(f"kresling run: error: {_failure_advice(summary, args)}", file=sys.stderr)
        return 1
    return 0


def _save(args, out: Path, res, summary: dict, meta: dict, u) -> None:
    """trajectory.npz, trajectory.png, and with --animate, --html, --fold animation.gif,
    trajectory.html, trajectory.fold; then summary.json."""
    sc, sol = res.scene, res.solution
    arrays = dict(ts=sol.ts, positions=sol.positions, euler_rad=sol.euler,
                  velocities=sol.velocities, omegas=sol.omegas,
                  module_heights=sol.module_heights, module_twists_rad=sol.module_twists,
                  energy=sol.energy, states=sol.ys, model=np.asarray(res.model))
    units = dict(TRAJECTORY_UNITS)
    if sol.work is not None:  # a loaded run: its energy balance travels with it
        arrays.update(work=sol.work, dissipated=sol.dissipated)
        units.update(LOADED_UNITS)
    _io.save_described_npz(out / "trajectory.npz", arrays, units=units,
                           description=f"trajectory of scene {sc.name!r} ({res.model} model)",
                           **meta, **units_metadata(u))
    from ..plotting import plot_time_series

    fig = plot_time_series(sol, title=f"{sc.name}: {res.model} model, {args.solver}", units=u)
    _io.save_figure(out / "trajectory.png", fig, dpi=120)
    if args.animate:
        from ..plotting import animate

        w, h = args.frame_size
        dpi = h / FRAME_HEIGHT_INCHES
        animate(sol, sc.chain, out / "animation.gif", every=max(1, len(sol.ts) // 100),
                title=sc.name, dpi=dpi, figsize=(w / dpi, FRAME_HEIGHT_INCHES),
                progress=_frame_progress())
    if args.html:
        from ..plotting import write_view

        write_view(out / "trajectory.html", sol, sc.chain,
                   title=f"{sc.name}: {res.model} model")
    if args.fold:
        from ..exchange import trajectory_fold, write_fold

        write_fold(out / "trajectory.fold", trajectory_fold(sol, sc.chain,
                                                            title=f"kresling_jax: {sc.name}"))
    _io.save_json(out / "summary.json", to_jsonable(summary))


def _failure_advice(s: dict, args) -> str:
    """What a failed run's status means and which option can help."""
    at = f"at t = {s['t_final']:.4g} after {s['num_steps']} steps"
    if s["status"] == "max_steps":
        tol = (f"--rtol {s['rtol']:g}/--atol {s['atol']:g}"
               + (" (float32 cannot resolve tolerances much below 1e-6)"
                  if args.precision == "f32" else ""))
        return (f"max_steps: the solver used its --max-steps {args.max_steps} {at}; raise "
                f"--max-steps or loosen {tol}")
    if s["status"] == "nonfinite":
        return (f"nonfinite: the state became NaN or Inf {at} (a kick or load too large for "
                "the model, or a tolerance too loose: try a smaller --rtol)")
    return (f"{s['status']}: the solver failed {at} (its step size collapsed); try "
            "--solver kvaerno5 for a stiff design or a smaller --rtol")


def _print_summary(s: dict) -> None:
    print(f"scene {s['scene']}: {s['description']}")
    print(f"model {s['model']} ({s['model_reason']}); solver {s['solver']} rtol={s['rtol']:g} "
          f"atol={s['atol']:g} {s['precision']}")
    fu = s["field_units"]
    print(f"status {s['status']} at t = {s['t_final']:.4g} {fu['t_final']} after "
          f"{s['num_steps']} steps ({s['wall_time_s']:.2f} s incl. compilation)")
    if s["decided_at"] is not None:
        when = f"final from t = {s['decided_at']:.4g} {fu['decided_at']}"
    elif s.get("loaded"):
        when = ("undecided: a loaded scene is decided only once it has settled (driven scenes "
                "never are)")
    else:
        when = ("undecided: the energy criterion has not decided it by --t-max (try a larger "
                "--t-max)" if s["until_decided"] else "undecided: the energy criterion has not "
                "decided it yet (drop --no-until-decided)")
    print(f"outcome {when}")
    if s["t1"] > s["scene_t1"]:
        print(f"ran on to t1 = {s['t1']:.4g} {fu['t1']} to decide it (the scene's t1 = "
              f"{s['scene_t1']:.4g} {fu['scene_t1']}; --no-until-decided stops there)")
    print(f"module  height ({fu['final_heights']})  twist(deg)  outcome")
    for j, (h, g, o) in enumerate(zip(s["final_heights"], s["final_twists"], s["outcome"]),
                                  start=1):
        print(f"{j:>6}  {h:11.4f}  {g:10.3f}  {o}")
    extra = "".join(f", {name}" for name in ("animation.gif", "trajectory.html",
                                               "trajectory.fold") if Path(s["out"], name).is_file())
    print(f"wrote trajectory.npz, trajectory.png{extra}, summary.json to {s['out']}")


# --------------------------------------------------------------------------------------------
# trajectory.npz description and warnings
# --------------------------------------------------------------------------------------------

TRAJECTORY_UNITS = {
    "ts": "time units sqrt(m/k_a), shape (T,): saved times",
    "positions": "h0, shape (T, N, 3): centres of the free panels 1..N, space frame",
    "euler_rad": "rad, shape (T, N, 3): Euler angles (gamma, beta, alpha) of the free panels, "
                 "3-2-1 order, R = Rz(gamma) Ry(beta) Rx(alpha); gamma unwrapped along time",
    "velocities": "h0 per time unit, shape (T, N, 3): velocities of the panel centres",
    "omegas": "rad per time unit, shape (T, N, 3): space-frame angular velocities",
    "module_heights": "h0, shape (T, N): height of each module (upper centre above the lower "
                      "panel's plane)",
    "module_twists_rad": "rad, shape (T, N): relative twist phi of each module",
    "energy": "k_a h0^2, shape (T,): total energy (kinetic + strain + contact, and the "
              "potential of gravity under loads)",
    "states": "raw solver states, shape (T, N, S): see states_layout",
    "model": "string: 'axial' or 'full'",
}
# Arrays of a loaded run: energy - energy[0] = work - dissipated.
LOADED_UNITS = {
    "work": "k_a h0^2, shape (T,): work done by the applied loads and the base motion since t = 0",
    "dissipated": "k_a h0^2, shape (T,): energy dissipated by damping since t = 0",
}
# The final state still moves if max |dy/dt| exceeds this (when the scene has no steady-state
# stop of its own).
UNSETTLED_RATE = 1e-3


def _run_facts(res) -> dict:
    """What the summary derives from a run, as NumPy values read on the host (operation by
    operation on device arrays, each would compile a program of its own on a cold cache):
    `ok`, the final module heights and twists (radians), `inverted`, and ``final_max_rate``
    (`SceneRun.final_max_rate`, computed in the run's own program)."""
    from ..simulation import OK_STATUSES

    sol = res.solution
    return dict(ok=sol.status_name in OK_STATUSES,
                final_heights=np.asarray(sol.final_module_heights),
                final_twists=np.asarray(sol.final_module_twists),
                inverted=np.asarray(sol.inverted), final_max_rate=np.asarray(res.final_max_rate))


def _trajectory_metadata(args, res, summary: dict) -> dict:
    from ..simulation import Status

    sol = res.solution
    layout = _io.AXIAL_STATE_LAYOUT if res.model == "axial" else _io.FULL_STATE_LAYOUT
    return dict(
        scene=_io.scene_metadata(res.scene),
        model=res.model, model_reason=res.model_reason,
        states_layout=layout,
        euler_angles=_io.CONVENTIONS["euler_angles"],
        conventions=_io.CONVENTIONS,
        solver=dict(name=args.solver, rtol=res.rtol, atol=res.atol,
                    precision=args.precision, max_steps=args.max_steps,
                    settle_tol=res.scene.settle_tol),
        status=summary["status"], status_message=Status[sol.status],
        t_final=float(sol.t_final), final_max_rate=summary["final_max_rate"],
        num_steps=int(sol.num_steps),
    )


def _is_toml(name: str) -> bool:
    return name.endswith(".toml") or Path(name).is_file()


def _warn_scene(args, sc) -> None:
    """Probable mistakes in the scene itself (before it runs)."""
    key = "delta0_deg" if _is_toml(args.scene) else "delta0"
    warn_if_radians("run", f"scene key {key}", np.degrees(np.asarray(sc.chain.delta0)))
    comp = np.asarray(sc.compression)
    ext = np.nonzero(comp > 1.0)[0]
    if ext.size:
        mods = ", ".join(str(int(j) + 1) for j in ext)
        vals = ", ".join(f"{comp[j]:g}" for j in ext)
        warn("run", "scene key compression",
             f"module(s) {mods} start at {vals} of the stress-free height (> 1): an extension, "
             "not a compression (allowed)")


def _warn_unsettled(args, res, rate: float) -> None:
    """Warn when a run that completed is still moving at its end with its outcome undecided."""
    sol = res.solution
    if sol.status_name != "completed":
        return  # settled, or failed (reported as an error)
    if res.scene.loads is not None and res.scene.loads.periodic:
        return  # driven (harmonic load or base motion): it never comes to rest
    t = float(sol.t_final)
    tol = res.scene.settle_tol
    if tol is not None:
        why = (f"the scene's steady-state stop (max |dy/dt| < {tol:g}) was not reached; "
               f"max |dy/dt| = {rate:.3g} at the end")
    elif rate > UNSETTLED_RATE:
        why = f"max |dy/dt| = {rate:.3g} at the end (above {UNSETTLED_RATE:g})"
    else:
        return
    if res.decided:
        # The outcome is final (energy criterion); the state still rings inside its wells,
        # which `final_max_rate` in the summary reports. Nothing for the user to fix.
        return
    decided = ", and the outcome is still undecided"
    advice = ("a larger --t-max" if args.until_decided
              else "dropping --no-until-decided, or a longer --t1")
    warn("run", "--t1", f"the run did not settle: still moving at t1 = {t:g} ({why}){decided}; "
         f"try {advice} (e.g. --t-max {4 * t:g})")
