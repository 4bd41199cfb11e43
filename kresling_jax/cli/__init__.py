"""The ``kresling`` command line (sits on top of the numerics; never imported by them).

Each subcommand lives in its own module of this package and exposes
``register(subparsers) -> None``, which adds an argparse sub-parser whose ``func`` attribute is
called with the parsed arguments and returns the exit code. Angles at the CLI are **degrees**.

Float policy: the CLI runs in float64 unless ``--precision f32`` is given (JAX's x64 flag is
set once here, before anything is traced).
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Subcommand modules, in the order `kresling --help` lists them.
_COMMANDS = ("run", "scenes", "stability", "modal", "basin", "optimize", "grad")


def _precision_from_argv(argv: list[str]) -> str:
    for i, a in enumerate(argv):
        if a == "--precision" and i + 1 < len(argv):
            return argv[i + 1]
        if a.startswith("--precision="):
            return a.split("=", 1)[1]
    return "f64"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="kresling",
        description="Kresling origami deployment: dynamics, statics, modes, basins, design.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _COMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    import jax

    jax.config.update("jax_enable_x64", _precision_from_argv(argv) != "f32")
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, TypeError, OSError, KeyError) as err:
        print(f"kresling {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
