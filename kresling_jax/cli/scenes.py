"""``kresling scenes``: list the preset scenes."""

from __future__ import annotations

from . import SUMMARIES

from ..scenes import DEFAULT_SCENE, list_scenes
from ._common import print_json


def register(sub) -> None:
    p = sub.add_parser("scenes", help=SUMMARIES["scenes"])
    p.add_argument("--json", action="store_true", help="print a JSON object instead")
    p.set_defaults(func=_run)


def _run(args) -> int:
    scenes = list_scenes()
    if args.json:
        print_json({"default": DEFAULT_SCENE, "scenes": scenes})
        return 0
    width = max(len(k) for k in scenes)
    for name, desc in scenes.items():
        mark = " (default)" if name == DEFAULT_SCENE else ""
        print(f"{name:<{width}}  {desc}{mark}")
    return 0
