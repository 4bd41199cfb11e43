"""``kresling run [SCENE]``: simulate a scene, write its trajectory and plot, print a summary."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import jax
import numpy as np

from .. import _io
from ..scenes import DEFAULT_SCENE, MODEL_CHOICES, get_scene, run_scene
from ._common import add_solver_options, print_json


def register(sub) -> None:
    p = sub.add_parser("run", help="simulate a scene (default: %s)" % DEFAULT_SCENE,
                       description="Simulate a preset scene or a TOML scene file. Angles are "
                       "printed in degrees.")
    p.add_argument("scene", nargs="?", default=DEFAULT_SCENE,
                   help=f"preset name (see `kresling scenes`) or path to a .toml scene "
                   f"(default {DEFAULT_SCENE})")
    p.add_argument("--out", default=None,
                   help="output directory (default: a new runs/SCENE/TIMESTAMP directory)")
    p.add_argument("--force", action="store_true", help="overwrite results already in --out")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--model", choices=MODEL_CHOICES, default="auto",
                   help="auto (default: axial when the scene is axisymmetric), axial or full")
    p.add_argument("--t1", type=float, default=None, help="override the scene's duration")
    p.add_argument("--max-steps", type=int, default=65536, help="solver step budget")
    p.add_argument("--animate", action="store_true",
                   help="also write animation.gif, a 3D animation of the trajectory (at most "
                   "about 100 frames; trusses coloured by strain)")
    add_solver_options(p)
    p.set_defaults(func=_run)


def _run(args) -> int:
    sc = get_scene(args.scene)
    if args.out is None:
        out = Path("runs") / sc.name / time.strftime("%Y%m%d-%H%M%S")
    else:
        out = Path(args.out)
    out = _io.prepare_out_dir(out, args.force)
    t0 = time.perf_counter()
    res = run_scene(sc, model=args.model, solver=args.solver, rtol=args.rtol, atol=args.atol,
                    precision=args.precision, max_steps=args.max_steps, t1=args.t1)
    jax.block_until_ready(res)
    wall = time.perf_counter() - t0
    sol = res.solution
    summary = {
        "scene": sc.name,
        "description": sc.description,
        "model": res.model,
        "model_reason": res.model_reason,
        "status": sol.status_name,
        "ok": bool(sol.ok),
        "final_heights": np.asarray(sol.final_module_heights),
        "final_twists": np.degrees(np.asarray(sol.final_module_twists)),
        "deployed": np.asarray(res.deployed),
        "inverted": np.asarray(sol.inverted),
        "t_final": float(sol.t_final),
        "num_steps": int(sol.num_steps),
        "num_accepted_steps": int(sol.num_accepted_steps),
        "num_rejected_steps": int(sol.num_rejected_steps),
        "solver": args.solver,
        "rtol": args.rtol,
        "atol": args.atol,
        "precision": args.precision,
        "wall_time_s": wall,
        "out": str(out),
    }
    _io.save_npz(
        out / "trajectory.npz", ts=sol.ts, positions=sol.positions, euler_rad=sol.euler,
        velocities=sol.velocities, omegas=sol.omegas, module_heights=sol.module_heights,
        module_twists_rad=sol.module_twists, energy=sol.energy, states=sol.ys,
        model=np.asarray(res.model),
    )
    from ..plotting import plot_time_series

    fig = plot_time_series(sol, title=f"{sc.name}: {res.model} model, {args.solver}")
    _io.save_figure(out / "trajectory.png", fig, dpi=120)
    if args.animate:
        from ..plotting import animate

        animate(sol, res.scene.chain, out / "animation.gif",
                every=max(1, len(sol.ts) // 100), title=sc.name)
    from ._common import to_jsonable

    _io.save_json(out / "summary.json", to_jsonable(summary))
    if args.json:
        print_json(summary)
    else:
        _print_summary(summary)
    if not summary["ok"]:
        print(f"kresling run: error: {summary['status']}", file=sys.stderr)
        return 1
    return 0


def _print_summary(s: dict) -> None:
    print(f"scene {s['scene']}: {s['description']}")
    print(f"model {s['model']} ({s['model_reason']}); solver {s['solver']} rtol={s['rtol']:g} "
          f"atol={s['atol']:g} {s['precision']}")
    print(f"status {s['status']} at t = {s['t_final']:.2f} after {s['num_steps']} steps "
          f"({s['wall_time_s']:.2f} s incl. compilation)")
    print("module  height   twist(deg)  deployed  inverted")
    for j, (h, g, d, inv) in enumerate(zip(s["final_heights"], s["final_twists"], s["deployed"],
                                           s["inverted"]), start=1):
        print(f"{j:>6}  {h:7.4f}  {g:10.3f}  {str(bool(d)):>8}  {str(bool(inv)):>8}")
    extra = ", animation.gif" if Path(s["out"], "animation.gif").is_file() else ""
    print(f"wrote trajectory.npz, trajectory.png{extra}, summary.json to {s['out']}")
