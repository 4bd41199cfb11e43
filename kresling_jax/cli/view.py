"""``kresling view RUN_DIR``: the 3D view (and the FOLD file) of a run that `kresling run` wrote,
from its trajectory.npz and summary.json."""

from __future__ import annotations

from pathlib import Path

from . import JSON_HELP_NO_FILES, SUMMARIES
from ._common import count, print_json


def register(sub) -> None:
    p = sub.add_parser("view", help=SUMMARIES["view"],
                       description="Write RUN_DIR/trajectory.html, a self-contained 3D view of "
                       "a run to turn in a browser (panels, trusses coloured by strain, a time "
                       "slider with a play button, heights and energy linked to it), from the "
                       "trajectory.npz and summary.json that kresling run wrote there.")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a directory written by kresling run")
    p.add_argument("--out", default=None,
                   help="HTML file to write (default RUN_DIR/trajectory.html)")
    p.add_argument("--max-frames", type=count(2), default=200,
                   help="at most this many saved times on the slider, evenly spread "
                   "(default 200, >= 2; the curves keep every saved time)")
    p.add_argument("--fold", action="store_true",
                   help="also write RUN_DIR/trajectory.fold (FOLD format, one frame per saved "
                   "time; docs/exchange.md)")
    p.add_argument("--json", action="store_true",
                   help=JSON_HELP_NO_FILES.split(" (")[0] + " (the view is written as without "
                   "--json: into RUN_DIR, or --out; its files are what this command is for)")
    p.set_defaults(func=_view)


def _view(args) -> int:
    from ..exchange import read_run, trajectory_fold, write_fold
    from ..plotting import require_plotly, write_view
    from ..plotting._view import frame_indices

    require_plotly()
    run_dir = Path(args.run_dir)
    run = read_run(run_dir)
    out = run_dir / "trajectory.html" if args.out is None else Path(args.out)
    outcome = f", outcome {' '.join(run.outcome)}" if run.outcome else ""
    write_view(out, run, run.chain, max_frames=args.max_frames,
               title=f"{run.name}: {run.model} model{outcome}")
    report = {"html": str(out), "html_bytes": out.stat().st_size,
              "frames": len(frame_indices(len(run.ts), args.max_frames)),
              "saved_times": len(run.ts)}
    if args.fold:
        fold = write_fold(run_dir / "trajectory.fold",
                          trajectory_fold(run, run.chain, title=f"kresling_jax: {run.name}"))
        report.update(fold=str(fold), fold_bytes=fold.stat().st_size)
    if args.json:
        print_json(report)
    else:
        print(f"wrote {out} ({report['html_bytes'] / 1e6:.1f} MB: {report['frames']} frames of "
              f"{report['saved_times']} saved times)")
        if args.fold:
            print(f"wrote {report['fold']} ({report['fold_bytes'] / 1e6:.1f} MB: every saved "
                  "time)")
    return 0
