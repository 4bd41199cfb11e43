"""The ``kresling`` command line (sits on top of the numerics; never imported by them).

Each subcommand lives in its own module of this package and exposes
``register(subparsers) -> None``, which adds an argparse sub-parser whose ``func`` attribute is
called with the parsed arguments and returns the exit code. Angles at the CLI are **degrees**.

Float policy: the CLI runs in float64 unless ``--precision f32`` is given (JAX's x64 flag is
set once here, before anything is traced). Every command that computes applies the runtime wing
(`kresling_jax._runtime`) first: XLA's faster-compiling CPU emitters, equinox's runtime checks
as NaN results (``EQX_ON_ERROR=nan``, so that its programs can be serialized; every result
reports a non-finite value in its status) and the persistent compilation cache
(``KRESLING_CACHE_DIR=none`` turns it off). A choice already made in ``XLA_FLAGS`` or
``EQX_ON_ERROR`` is kept.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import os
import sys
import threading

# Subcommand modules, in the order `kresling --help` lists them, with their one-line summaries
# (kept here, free of jax, so that `kresling --help` and `kresling scenes` never import it).
SUMMARIES = {
    "run": "simulate a scene (default: fig10a)",
    "scenes": "list the preset scenes",
    "stability": "stable states and regions over delta0 or R0",
    "modal": "modal frequencies over delta0 or R0 on both branches",
    "basin": "basin-of-attraction map (design × initial compression)",
    "reliability": "probability of deploying under manufacturing scatter",
    "optimize": "solve a declarative design problem (TOML)",
    "grad": "value and gradient of a design quantity",
    "compress": "quasi-static compression test: force-displacement curve and snaps",
    "response": "frequency response of one module to base motion (transmissibility)",
    "view": "a run's 3D view to turn in a browser (trajectory.html), or its FOLD file",
    "calibrate": "fit k_a and r_k (and the damping) to a measured test of one module",
    "pattern": "flat crease pattern to cut and fold (SVG, DXF), at physical size with --units",
}
# The rule of --json, the same in every command: stdout holds one JSON object (warnings and
# progress go to stderr), and files are written only where the command line names a place
# (--out; kresling view's RUN_DIR), never into a default runs/CMD/TIMESTAMP.
JSON_HELP = ("print one JSON object on stdout instead of the text report; with --json, files "
             "are written only into a directory given with --out")
JSON_HELP_NO_FILES = ("print one JSON object on stdout instead of the text report (this "
                      "command writes no files)")
_COMMANDS = tuple(SUMMARIES)
# Subcommands that run no numerics (no jax import, no compilation cache).
_LIGHT = ("scenes",)


def _precision_from_argv(argv: list[str]) -> str:
    for i, a in enumerate(argv):
        if a == "--precision" and i + 1 < len(argv):
            return argv[i + 1]
        if a.startswith("--precision="):
            return a.split("=", 1)[1]
    return "f64"


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser. With `only` (a subcommand name, or ``""`` for none) the other
    subcommands are one-line entries without options, and only the modules that `only` needs
    are imported; by default every subcommand is complete (and every module imported)."""
    parser = argparse.ArgumentParser(
        prog="kresling",
        description="Kresling origami deployment: dynamics, statics, modes, basins, design.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _COMMANDS:
        if only is None or name == only:
            importlib.import_module(f"{__name__}.{name}").register(sub)
        else:
            sub.add_parser(name, help=SUMMARIES[name])
    return parser


def _runtime_setup(precision: str) -> None:
    """Before a computing command imports jax: the emitters and the error mode (both read when
    XLA and equinox start, so only where they have not started in this process), the float
    policy and the compilation cache."""
    from .._runtime import enable_cache, prefer_fast_compile

    if "jax" not in sys.modules:
        prefer_fast_compile()
    if "equinox" not in sys.modules:
        os.environ.setdefault("EQX_ON_ERROR", "nan")
    import jax

    jax.config.update("jax_enable_x64", precision != "f32")
    enable_cache()


def main(argv: list[str] | None = None) -> int:
    """Run the ``kresling`` command line on `argv` (default: ``sys.argv[1:]``); returns the
    exit code: 0, 1 (the command ran and reports a failure), 2 (bad input: one line
    ``kresling CMD: error: ...``, and nothing created) or 130 (interrupted: one line saying what
    was saved and how to resume).

    Run as the program (`argv` None: the ``kresling`` script and ``python -m kresling_jax``),
    a command that computes moves every object alive once it has imported what it needs out of
    the garbage collector's way (`gc.freeze`), so that the collections made while it traces its
    programs scan only what it creates; and it runs in a worker thread while the main thread
    waits for it, so that Ctrl-C is acted on at once, even while XLA compiles or runs a program
    (calls that cannot be interrupted): the line is printed and the process exits at once
    (`os._exit`) without waiting for them. A caller that passes `argv` from its own process
    keeps its collector as it was, and the command runs in its thread (a Ctrl-C is then acted
    on once the XLA call in progress returns)."""
    as_program = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    args = None
    command = next((a for a in argv if not a.startswith("-")), "")
    command = command if command in SUMMARIES else ""
    try:
        computes = bool(command) and command not in _LIGHT
        if computes:
            _runtime_setup(_precision_from_argv(argv))
        parser = build_parser(only=command)
        try:  # bad options: status 2 (argparse prints the error), before anything computes
            args = parser.parse_args(argv)
        except SystemExit as done:  # --help (0) or an error (2): returned, as every code
            return done.code if isinstance(done.code, int) else int(done.code is not None)
        if computes and as_program:
            gc.freeze()
            return _in_worker(args)
        return _call(args)
    except KeyboardInterrupt:
        return _interrupted(args, command, as_program)


def _call(args) -> int:
    try:
        return int(args.func(args) or 0)
    except (ValueError, TypeError, OSError, KeyError, ImportError) as err:
        from ._words import in_option_words

        _discard_empty_out(args)
        print(f"kresling {args.command}: error: {in_option_words(args.command, str(err))}",
              file=sys.stderr)
        return 2


def _in_worker(args) -> int:
    """`_call` in a worker thread, the main thread waiting (and taking Ctrl-C) meanwhile."""
    result: dict = {}

    def work():
        try:
            result["code"] = _call(args)
        except BaseException as err:  # re-raised in the main thread
            result["error"] = err

    worker = threading.Thread(target=work, name=f"kresling {args.command}")
    worker.start()
    while worker.is_alive():
        worker.join(0.1)
    if "error" in result:
        raise result["error"]
    return result["code"]


def _discard_empty_out(args) -> None:
    """Remove the ``--out`` directory a failed or interrupted command created, if it is still
    empty (`kresling_jax.cli._common.output_dir` records it)."""
    from .._io import remove_if_empty

    made = getattr(args, "created_out", None)
    if made is not None:
        remove_if_empty(made)


def _interrupted(args, command: str, as_program: bool) -> int:
    """One line on stderr for a Ctrl-C: what was saved and how to resume; exit status 130."""
    if args is None:  # while starting up
        print(f"kresling{' ' + command if command else ''}: interrupted before it started: "
              "nothing was saved", file=sys.stderr)
    else:
        _discard_empty_out(args)
        note = getattr(args, "interrupt_note", None)
        saved = note() if callable(note) else (
            "nothing was saved (results are written when the command completes)")
        print(f"kresling {args.command}: interrupted: {saved}", file=sys.stderr)
    if as_program:
        # Without waiting for XLA calls in progress (they cannot be interrupted) or for the
        # threads that compile in the background.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
