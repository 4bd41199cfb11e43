"""``kresling scenes``: list the preset scenes."""

from __future__ import annotations

import json
import sys

from .._presets import DEFAULT_SCENE, PRESET_CONVENTIONS, list_scenes
from . import JSON_HELP_NO_FILES, SUMMARIES


def register(sub) -> None:
    p = sub.add_parser("scenes", help=SUMMARIES["scenes"])
    p.add_argument("--json", action="store_true", help=JSON_HELP_NO_FILES)
    p.set_defaults(func=_run)


def _run(args) -> int:
    scenes = list_scenes()
    if args.json:
        # Plain data only: no jax, no NumPy (this command must stay light).
        json.dump({"default": DEFAULT_SCENE, "conventions": PRESET_CONVENTIONS,
                   "scenes": scenes}, sys.stdout)
        sys.stdout.write("\n")
        return 0
    width = max(len(k) for k in scenes)
    for name, desc in scenes.items():
        mark = " (default)" if name == DEFAULT_SCENE else ""
        print(f"{name:<{width}}  {desc}{mark}")
    print(f"\nconventions of every preset: {PRESET_CONVENTIONS} (docs/model.md, \"Conventions\")")
    return 0
