"""Convention study: the paper's chain scenes under every reading of what the paper leaves open.

For each chain scene of the paper (fig9, fig10a-c: axial model; fig12a-c: full model), the outcome
of every module (`kresling_jax.scenes.outcome_of`: deployed / other / inverted / undecided) is
measured under combinations of these conventions (`FACTORS`):

- ``chirality``: ``same`` (all ``+1``) or ``alternating`` (``+1, -1, +1, -1``);
- ``damping``: the chain's `damping_rule`, ``critical`` (``ζ = a0/√n``, default), ``upright``
  (``1/√n``), ``axial_mode`` (critical damping of the truss-stretching axisymmetric mode with the
  twist free), ``folding_mode`` (of the folding mode) or ``absolute`` (``ζ = 1``: Eq. 11's
  ``2ζ`` read literally), times the scene's damping scale;
- ``initial``: the scene's `twist_rule`, ``min_energy``, ``stress_free``, ``constrained_free``,
  ``constrained_held``, or the end of a quasi-static press (`kresling_jax.compression`, modules
  snapping one at a time), ``press_free`` / ``press_locked`` (top twist free / locked; not for
  fig12c, whose damaged chain the press refuses);
- ``contact``: panel contact ``on`` (``k_c = 100``, ``t0 = 0.02``, as the presets) or ``off``;
- ``inertia``: ``disk`` or ``ring``;
- ``solver``: ``ode45`` (Dopri5, rtol 1e-3, atol 1e-6: MATLAB's defaults), ``ode45_max`` (the
  same with ode45's step control, `kresling_jax.simulate`'s ``step_control="ode45"``) or
  ``tight`` (Tsit5, rtol 1e-8, atol 1e-10);
- axial scenes only: ``model``, ``axial`` or ``full`` (the 6-DOF model, where round-off may
  break the symmetry);
- fig12a/b only: ``kick_frame`` (``space``, ``body``, ``euler``, or ``paper_body``: the paper's
  body frame, unturned at the stress-free state), ``kick_panel`` (``top``: panel N, or
  ``bottom``: panel 1) and ``compression`` (``preset`` 22.5 %, ``stable``: every module at its
  second stable height, the kick the only energy, or ``0.25``);
- fig12c only: ``defect``, which two vertical trusses are "along one side" (`_readings`:
  ``helix`` trusses 0 and 1 of every module, the preset; ``bottom`` / ``top`` those of one
  module; ``side`` the pair nearest one azimuth in every module).

Every run also records the modules deployed by the final state at the end of plotted windows
(`WINDOWS`), as a reader of the paper's time series would count them.

A combination is one value of every factor; a factor that a scene lacks leaves it alone. The
first study (`FIRST_LEVELS`) ran the axial scenes as the full factorial and the full-model
scenes as a fractional design (`--factorial`: the full factorial of the named factors with the
others at their defaults, plus every level of every factor one at a time around the default)
and the convention tuples that already match most axial scenes (`--candidates-from`). Since
only a combination matching all four axial scenes could match all seven, the axial full
factorial settles whether any combination of those levels reproduces the paper. The later
levels run in a targeted design (`--targeted`, `targeted_design`).

Runs of one (model, chirality, solver) group go in vmapped, compiled `simulate` calls of a
fixed size (`CHUNK`; chain parameters and initial states are batched), one compilation per
group. Every run: ``t1 = 400``, 201 saved times, steady-state stop at ``1e-6``,
``max_steps = 65536``; a run still undecided then goes on from its last state for up to three
more legs of the same length.

The script writes ``docs/conventions.md`` (tables, closest combinations, whether any combination
reproduces all seven outcomes, the later readings) and ``docs/conventions.json``.

The committed results: the first study's three runs (about 20 minutes of one CPU core; the
full factorial of the full-model scenes, about 2,300 runs at some 5 s each, would take about
three hours), the targeted run, and a merge; each run also writes its own partial tables to
``--out``:

    python benchmarks/conventions.py --scenes fig9 fig10a fig10b fig10c \\
        --records axial.json --out /tmp/conv_axial
    python benchmarks/conventions.py --scenes fig12a fig12b fig12c \\
        --factorial initial contact kick_frame kick_panel --records full.json --out /tmp/conv_full
    python benchmarks/conventions.py --scenes fig12a fig12b fig12c \\
        --candidates-from axial.json --min-matches 3 --records candidates.json \\
        --out /tmp/conv_candidates
    python benchmarks/conventions.py --targeted default --records targeted.json \\
        --out /tmp/conv_targeted
    python benchmarks/conventions.py --merge axial.json full.json candidates.json targeted.json

(``docs/conventions.json`` is itself a records file: ``--merge docs/conventions.json
targeted.json`` adds a later run to the committed ones.) A tiny run (one scene, two
combinations):

    python benchmarks/conventions.py --scenes fig10a --only chirality=same \\
        --only damping=critical --only initial=min_energy --only contact=on \\
        --only inertia=disk,ring --only solver=tight --out /tmp/conv
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402

import kresling_jax as kj  # noqa: E402
from kresling_jax import scenes  # noqa: E402
from kresling_jax.scenes import PAPER_OUTCOMES  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _readings  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent

# The paper's outcomes (modules deployed of 4; fig12c: fewer than 4).
PAPER = {name: dict(deployed="<4" if count is None else count, text=text)
         for name, (count, text) in PAPER_OUTCOMES.items()}
AXIAL_SCENES = ("fig9", "fig10a", "fig10b", "fig10c")
FULL_SCENES = ("fig12a", "fig12b", "fig12c")
KICKED = ("fig12a", "fig12b")

FACTORS = {
    "chirality": ("same", "alternating"),
    "damping": ("critical", "upright", "axial_mode", "folding_mode", "absolute"),
    "initial": ("min_energy", "stress_free", "constrained_free", "constrained_held",
                "press_free", "press_locked"),
    "contact": ("on", "off"),
    "inertia": ("disk", "ring"),
    "solver": ("ode45", "tight", "ode45_max"),
    "kick_frame": ("space", "body", "euler", "paper_body"),
    "kick_panel": ("top", "bottom"),
    "compression": ("preset", "stable", "0.25"),
    "defect": ("helix", "bottom", "top", "side"),
    "model": ("axial", "full"),
}
# Factors that only some scenes have; every other factor applies to every scene.
SCENE_FACTORS = {"kick_frame": KICKED, "kick_panel": KICKED, "compression": KICKED,
                 "defect": ("fig12c",), "model": AXIAL_SCENES}
KICK_FACTORS = ("kick_frame", "kick_panel")
# The levels of the first study (full factorial of the axial scenes, fractional design of the
# full-model ones); the later levels were run in the targeted design of `targeted_design`.
FIRST_LEVELS = {
    "chirality": ("same", "alternating"),
    "damping": ("critical", "upright", "axial_mode", "folding_mode"),
    "initial": ("min_energy", "stress_free", "constrained_free", "constrained_held"),
    "contact": ("on", "off"), "inertia": ("disk", "ring"), "solver": ("ode45", "tight"),
    "kick_frame": ("space", "body", "euler"), "kick_panel": ("top", "bottom"),
    "compression": ("preset",), "defect": ("helix",), "model": ("axial",),
}
DEFAULT = dict(chirality="same", damping="critical", initial="min_energy", contact="on",
               inertia="disk", solver="tight", kick_frame="space", kick_panel="top",
               compression="preset", defect="helix", model="axial")
# The closest combination of the first study (6 of 7 scenes; it misses fig10a).
CLOSEST_FIRST = dict(chirality="alternating", damping="axial_mode", initial="stress_free",
                     contact="on", inertia="disk", solver="tight", kick_frame="space",
                     kick_panel="bottom", compression="preset", defect="helix", model="axial")
# (diffrax solver, rtol, atol, step control of `kresling_jax.simulate`)
SOLVER_SETTINGS = {"ode45": ("dopri5", 1e-3, 1e-6, "diffrax"),
                   "tight": ("tsit5", 1e-8, 1e-10, "diffrax"),
                   "ode45_max": ("dopri5", 1e-3, 1e-6, "ode45")}
T1, NUM_SAVES, SETTLE_TOL, MAX_STEPS = 400.0, 201, 1e-6, 65536
# Ends of the plotted windows at which the final state is read (the paper's text gives no
# time axis for Figs. 9, 10 and 12; docs/conventions.md, "Readings added later").
WINDOWS = (50.0, 100.0, 150.0, 200.0, 300.0, 400.0)
CONTINUATIONS = 3  # legs of T1 more for runs still undecided
CHUNK = {"axial": 16, "full": 8}  # runs per compiled call


def paper_match(scene: str, deployed: int | None) -> bool:
    if deployed is None:
        return False
    want = PAPER[scene]["deployed"]
    return deployed < 4 if want == "<4" else deployed == want


def scene_keys(name: str) -> list[str]:
    """The factors that apply to scene `name` (every factor but those of `SCENE_FACTORS` that
    name other scenes)."""
    return [k for k in FACTORS if k not in SCENE_FACTORS or name in SCENE_FACTORS[k]]


def complete(record: dict) -> dict:
    """A record with the factors added after it was measured set to their defaults (a run of
    the first study is a run at the default of every later factor)."""
    conv = {k: record["conventions"].get(k, DEFAULT[k]) for k in scene_keys(record["scene"])}
    return dict(record, conventions=conv)


def applies(name: str, conv: dict) -> bool:
    """Whether the convention tuple can be run on scene `name`: the quasi-static press needs
    uniform trusses (not fig12c's damaged side)."""
    return not (name == "fig12c" and conv["initial"].startswith("press"))


def build_scene(name: str, conv: dict) -> scenes.Scene:
    """The preset `name` under the conventions `conv` (damping turned into ``"absolute"`` ζ
    values, so that chains of one group differ in arrays only and batch under vmap). The
    readings of `_readings` (compression, defect, the press and the paper's body frame) are
    applied here and in `initial_state_for`."""
    spec = dict(scenes.PRESETS[name])
    N = spec["modules"]
    chis = [1] * N if conv["chirality"] == "same" else [(-1) ** j for j in range(N)]
    mods = [kj.module(n=spec["n"], R0=spec["R0"], delta0=math.radians(spec["delta0_deg"]),
                      chirality=c) for c in chis]
    on = conv["contact"] == "on"
    ch = kj.chain(mods, damping_scale=spec.get("damping_scale", 1.0), damping_rule=conv["damping"],
                  contact_stiffness=spec["contact_stiffness"] if on else 0.0,
                  thickness=spec["thickness"], inertia=conv["inertia"])
    ch = kj.chain(mods, damping_scale=np.asarray(ch.zeta), damping_rule="absolute",
                  contact_stiffness=ch.contact_stiffness, thickness=ch.thickness,
                  inertia=conv["inertia"])
    defects = spec.get("defects", [])
    if defects and "defect" in conv:
        d0 = defects[0]
        defects = _readings.defects_for(conv["defect"], ch, d0["stiffness"], d0["damping"])
    for d in defects:
        ch = ch.with_defect(d["module"] - 1, d["family"], d["trusses"], d["stiffness"],
                            d["damping"])
    kicks = []
    for k in spec.get("kicks", []):
        panel = k["panel"] if conv.get("kick_panel", "top") == "top" else 1
        kicks.append(dict(k, panel=panel))
    comp = _readings.start_compression(conv.get("compression", "preset"), spec)
    initial = conv["initial"] if conv["initial"] in scenes.TWIST_RULES else "min_energy"
    frame = conv.get("kick_frame", "space")
    return scenes.scene(ch, comp, name=name, twist_rule=initial, kicks=kicks, t1=T1,
                        num_saves=NUM_SAVES, settle_tol=SETTLE_TOL,
                        kick_frame="space" if frame == "paper_body" else frame)


_PRESSED: dict = {}  # press poses by (chirality, contact, δ0, compression, fixture)


def initial_state_for(sc: scenes.Scene, conv: dict, model: str) -> np.ndarray:
    """The scene's initial state under `conv`: `kresling_jax.scenes.initial_state`, except for
    the press (`_readings.press_pose`) and the paper's body frame of a kick
    (`_readings.paper_body_to_space`)."""
    press = conv["initial"].startswith("press")
    frame = conv.get("kick_frame", "space")
    if not press and frame != "paper_body":
        return np.asarray(scenes.initial_state(sc, model))
    if press:
        key = (conv["chirality"], conv["contact"], float(sc.chain.delta0[0]),
               float(sc.compression[0]), conv["initial"])
        if key not in _PRESSED:
            _PRESSED[key] = _readings.press_pose(
                sc.chain, float(sc.compression[0]),
                "locked" if conv["initial"] == "press_locked" else "free")
        pose = _PRESSED[key]
    else:
        pose = np.asarray(scenes.initial_pose(sc, sc.chain.is_uniform))
    if frame == "paper_body":
        omega = _readings.paper_body_to_space(sc.omegas, pose, sc.chain)
    else:
        omega = np.asarray(scenes.kick_to_space(sc.omegas, jnp.asarray(pose[:, 3:6]), frame))
    return _readings.state_from_pose(pose, sc.velocities, omega, model)


def _stack(trees):
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *trees)


_RUNNERS: dict = {}


def _runner(model, solver, rtol, atol, step_control="diffrax"):
    key = (model, solver, rtol, atol, step_control)
    if key not in _RUNNERS:
        @eqx.filter_jit
        def run(chains, y0s, t1):
            def one(ch, y0):
                ts = jnp.linspace(0.0, t1, NUM_SAVES)
                sol = kj.simulate(ch, y0, t1, model=model, ts=ts, solver=solver,
                                  rtol=rtol, atol=atol, max_steps=MAX_STEPS,
                                  settle_tol=SETTLE_TOL, step_control=step_control)
                outcomes, decided_at = scenes.outcome_of(ch, sol)
                windows = _readings.window_deployed(ch, sol.module_heights, ts, WINDOWS)
                return (scenes.outcome_codes(outcomes), decided_at, sol.final_module_heights,
                        sol.num_steps, sol.t_final, sol.y_final, windows)

            return jax.vmap(one)(chains, y0s)

        _RUNNERS[key] = run
    return _RUNNERS[key]


def axial_candidates(path: Path, min_matches: int) -> list[dict]:
    """Convention tuples (no kick factors) under which the axial scenes of a saved records file
    match the paper in at least `min_matches` scenes."""
    by = {}
    for r in json.loads(Path(path).read_text())["runs"]:
        if r["scene"] in AXIAL_SCENES:
            r = complete(r)
            shared = {k: v for k, v in r["conventions"].items() if k not in SCENE_FACTORS}
            by.setdefault(tuple(sorted(shared.items())), []).append(
                paper_match(r["scene"], r["deployed"]))
    return [dict(k) for k, v in by.items() if sum(v) >= min_matches]


def scene_conventions(name: str, levels: dict, factorial: list[str] | None = None,
                      candidates: list[dict] | None = None,
                      targeted: dict | None = None) -> list[dict]:
    """The distinct convention tuples that matter for scene `name`: the full factorial of
    `levels`; with `factorial` (a fractional design) the full factorial of those factors with
    the others at their defaults plus every other level of every factor one at a time around
    the default; with `candidates` those tuples crossed with the kick factors; with `targeted`
    (the keywords of `targeted_design`) that design."""
    keys = scene_keys(name)
    if targeted is not None:
        return [c for c in targeted_design(name, levels, **targeted) if applies(name, c)]
    if candidates is not None:  # the given tuples, crossed with the kick factors' levels
        kick = [k for k in keys if k in KICK_FACTORS]
        rest = {k: DEFAULT[k] for k in keys if k in SCENE_FACTORS and k not in KICK_FACTORS}
        return [dict(c, **rest, **dict(zip(kick, vals))) for c in candidates
                for vals in itertools.product(*(levels[k] for k in kick))]
    if factorial is None:
        out = [dict(zip(keys, vals)) for vals in itertools.product(*(levels[k] for k in keys))]
        return [c for c in out if applies(name, c)]
    base = {k: DEFAULT[k] for k in keys}
    chosen = [k for k in keys if k in factorial]
    out = [dict(base, **dict(zip(chosen, vals)))
           for vals in itertools.product(*(levels[k] for k in chosen))]
    for k in keys:
        for v in levels[k]:
            c = dict(base, **{k: v})
            if c not in out:
                out.append(c)
    return [c for c in out if applies(name, c)]


REFERENCE_SETS = {"default": DEFAULT, "closest": CLOSEST_FIRST}


def targeted_design(name: str, levels: dict, refs=("default",),
                    crossings: bool = False) -> list[dict]:
    """The design of the later readings (the levels not in `FIRST_LEVELS`) for scene `name`:
    each reference set of `refs` (`REFERENCE_SETS`: the defaults, the first study's closest
    combination), and every later level of every factor one at a time around it. With
    `crossings` also: for the axial scenes the full factorial of the first study's levels with
    the damping at ``absolute`` and with each press; for fig12a/b the compressions crossed with
    every kick frame and kicked panel around each reference set; for fig12c the defects
    crossed with the first study's initial states around the defaults."""
    keys = scene_keys(name)
    refs = [{k: REFERENCE_SETS[r][k] for k in keys} for r in refs]
    new = {k: [v for v in levels[k] if v not in FIRST_LEVELS[k]] for k in keys}
    out = []

    def add(c):
        if c not in out:
            out.append(c)

    for ref in refs:
        add(ref)
        for k in keys:
            for v in new[k]:
                add(dict(ref, **{k: v}))
    if not crossings:
        return out
    first = {k: [v for v in levels[k] if v in FIRST_LEVELS[k]] for k in keys}
    if name in AXIAL_SCENES:
        for k, extra in (("damping", ["absolute"]), ("initial", ["press_free", "press_locked"])):
            extra = [v for v in extra if v in levels[k]]
            grid = dict(first, **{k: extra, "model": ["axial"]})
            for vals in itertools.product(*(grid[q] for q in keys)):
                add(dict(zip(keys, vals)))
    if name in KICKED:
        for ref in refs:
            for comp, frame, panel in itertools.product(levels["compression"],
                                                         levels["kick_frame"],
                                                         levels["kick_panel"]):
                add(dict(ref, compression=comp, kick_frame=frame, kick_panel=panel))
    if name == "fig12c":
        for d, init in itertools.product(levels["defect"], first["initial"]):
            add(dict(refs[0], defect=d, initial=init))
    return out


def measure(scene_names, levels, log=print, factorial=None, candidates=None,
            targeted=None) -> list[dict]:
    """Run every (scene, convention) of the study; returns one record per run."""
    jobs = []  # (group key, scene name, conventions, y0, chain)
    t0 = time.perf_counter()
    y0_cache, pose_cache = {}, {}
    for name in scene_names:
        for conv in scene_conventions(name, levels, factorial, candidates, targeted):
            model = conv.get("model", "axial") if name in AXIAL_SCENES else "full"
            sc = build_scene(name, conv)
            # The initial state does not depend on damping, inertia or solver.
            pkey = (name, model, *sorted((k, v) for k, v in conv.items()
                                         if k not in ("damping", "inertia", "solver")))
            if pkey not in pose_cache:
                pose_cache[pkey] = initial_state_for(sc, conv, model)
            y0 = pose_cache[pkey]
            jobs.append(dict(scene=name, model=model, conv=conv, y0=y0, chain=sc.chain))
            if conv.get("kick_frame") in ("body", "euler"):
                other = dict(conv, kick_frame="euler" if conv["kick_frame"] == "body" else "body")
                key = (name, tuple(sorted(other.items())))
                y0_cache[(name, tuple(sorted(conv.items())))] = y0
                if key in y0_cache:
                    diff = float(np.max(np.abs(y0_cache[key] - y0)))
                    jobs[-1]["frame_diff"] = diff
    log(f"built {len(jobs)} initial states in {time.perf_counter() - t0:.1f} s")
    # Euler-rate and body-frame kicks give the same initial state at zero tilt: run one of them.
    records, pending = [], []
    for job in jobs:
        if job["conv"].get("kick_frame") == "euler" and job.get("frame_diff", 1.0) < 1e-12:
            job["same_as_body"] = True
        pending.append(job)
    # One compiled program per (model, chirality, solver): the damping, inertia, contact and
    # defects are arrays of the chain. Every call runs a chunk of a fixed size (the last one
    # padded with repeats of a run), so each program compiles once.
    groups: dict = {}
    for job in pending:
        if job.get("same_as_body"):
            continue
        c = job["conv"]
        groups.setdefault((job["model"], c["chirality"], c["solver"]), []).append(job)
    results = {}
    for gkey, group in sorted(groups.items()):
        model, _, solver_name = gkey
        run = _runner(model, *SOLVER_SETTINGS[solver_name])
        size = CHUNK[model]
        for start in range(0, len(group), size):
            members = group[start:start + size]
            t = time.perf_counter()
            fill = [members[i] if i < len(members) else members[0] for i in range(size)]
            chains = _stack([m["chain"] for m in fill])
            y0s = jnp.asarray(np.stack([m["y0"] for m in fill]))
            codes, decided_at, heights, steps, t_final, y_final, windows = (
                np.array(x) for x in jax.device_get(run(chains, y0s, jnp.asarray(T1))))
            t_start = np.zeros(size)
            # Undecided runs (still ringing, or out of steps) go on from where they stopped, up
            # to CONTINUATIONS more times; the energy never rises, so a later decision is as
            # final. The window counts are the first leg's (every window lies in it).
            for _ in range(CONTINUATIONS):
                todo = np.flatnonzero(~np.isfinite(decided_at[:len(members)]))
                if todo.size == 0:
                    break
                t_start[todo] += t_final[todo]
                pad = np.concatenate([todo, np.full(size - todo.size, todo[0])])
                sub = jax.tree_util.tree_map(lambda x: x[pad] if eqx.is_array(x) else x, chains)
                out = [np.array(x) for x in
                       jax.device_get(run(sub, jnp.asarray(y_final[pad]), jnp.asarray(T1)))]
                for arr, new in zip((codes, decided_at, heights, steps, t_final, y_final), out):
                    arr[todo] = new[:todo.size]
            decided_at = decided_at + t_start
            n_m = len(members)
            log(f"group {gkey}, runs {start + 1}-{start + n_m} of {len(group)}: "
                f"{time.perf_counter() - t:.1f} s, max steps {int(np.max(steps[:n_m]))}, "
                f"undecided {int(np.sum(~np.isfinite(decided_at[:n_m])))}")
            for i, m in enumerate(members):
                results[id(m)] = dict(codes=codes[i], decided_at=float(decided_at[i]),
                                      heights=heights[i], windows=[int(w) for w in windows[i]],
                                      steps=int(steps[i]),
                                      t_final=float(t_start[i] + t_final[i]))
    body_of = {}
    for job in pending:
        if job["conv"].get("kick_frame") == "body":
            body_of[(job["scene"], tuple(sorted((k, v) for k, v in job["conv"].items()
                                                 if k != "kick_frame")))] = job
    for job in pending:
        if job.get("same_as_body"):
            key = (job["scene"], tuple(sorted((k, v) for k, v in job["conv"].items()
                                              if k != "kick_frame")))
            res = dict(results[id(body_of[key])], same_as="body")
        else:
            res = results[id(job)]
        codes = [scenes.OUTCOMES[int(c)] for c in res["codes"]]
        decided = "undecided" not in codes
        records.append(dict(scene=job["scene"], conventions=job["conv"], outcome=codes,
                            deployed=codes.count("deployed") if decided else None,
                            decided_at=res["decided_at"] if decided else None,
                            final_heights=[round(float(h), 4) for h in res["heights"]],
                            window_deployed=res["windows"],
                            steps=res["steps"], t_final=res["t_final"],
                            same_as=res.get("same_as")))
    return records


def combine(records, scene_names, levels) -> list[dict]:
    """Global combinations (one value of every factor) with their outcome in every scene: the
    measured tuples of the scene with the fewest runs, extended by every level of the factors
    it lacks, kept where every scene was run under the combination."""
    index = {(r["scene"], tuple(sorted(r["conventions"].items()))): r for r in records}
    keys = [k for k in FACTORS if any(k in scene_keys(s) for s in scene_names)]
    runs_of = {s: [r for r in records if r["scene"] == s] for s in scene_names}
    seed = min(scene_names, key=lambda s: len(runs_of[s]))
    lacking = [k for k in keys if k not in scene_keys(seed)]
    combos, seen = [], set()
    for r in runs_of[seed]:
        for vals in itertools.product(*(levels[k] for k in lacking)):
            conv = {k: (r["conventions"][k] if k in r["conventions"] else
                        dict(zip(lacking, vals))[k]) for k in keys}
            ckey = tuple(conv.values())
            if ckey in seen:
                continue
            seen.add(ckey)
            dep, out = {}, {}
            for name in scene_names:
                sub = {k: conv[k] for k in scene_keys(name)}
                hit = index.get((name, tuple(sorted(sub.items()))))
                if hit is None:  # not measured (fractional design)
                    break
                dep[name], out[name] = hit["deployed"], hit["outcome"]
            if len(dep) < len(scene_names):
                continue
            matches = sum(paper_match(s, dep[s]) for s in scene_names)
            combos.append(dict(conventions=conv, deployed=dep, outcome=out, matches=matches))
    return combos


def _fmt_dep(d):
    return "?" if d is None else str(d)


def first_study(r) -> bool:
    """A run of the first study's levels (the designs whose balance `sensitivity` needs)."""
    return all(v in FIRST_LEVELS[k] for k, v in r["conventions"].items())


def sensitivity(records, scene_names, levels):
    """For each factor and level of the first study: the fraction of its runs (over all other
    factors) matching the paper, per scene group."""
    out = {}
    for k in FACTORS:
        lv = [v for v in levels[k] if v in FIRST_LEVELS[k]]
        scope = SCENE_FACTORS.get(k, AXIAL_SCENES)
        if len(lv) < 2 or not any(s in scope for s in scene_names):
            continue
        row = {}
        for v in lv:
            # Balanced designs only: the axial scenes' full factorial for the shared factors,
            # the kicked scenes for the kick factors.
            rs = [r for r in records if first_study(r) and r["conventions"].get(k) == v
                  and r["scene"] in (KICKED if k in KICK_FACTORS else AXIAL_SCENES)]
            if rs:
                row[v] = sum(paper_match(r["scene"], r["deployed"]) for r in rs) / len(rs)
        out[k] = row
    return out


LATER = tuple((k, v) for k in FACTORS for v in FACTORS[k] if v not in FIRST_LEVELS[k])
READING_TEXT = {
    ("damping", "absolute"): "ζ = 1 (times the damping scale) per truss: Eq. 11's 2ζ read "
                             "literally",
    ("initial", "press_free"): "the end of the quasi-static press (`kresling_jax.compression`), "
                               "top twist free: modules snap one at a time",
    ("initial", "press_locked"): "the same, top twist locked",
    ("solver", "ode45_max"): "Dopri5 at MATLAB's rtol/atol with ode45's step control (max "
                             "norm, safety 0.8, factors 0.1-5)",
    ("kick_frame", "paper_body"): "the paper's body frame (unturned at the stress-free state; "
                                  "ours differs by the accumulated δ0)",
    ("compression", "stable"): "every module at its second stable height, at rest: the kick is "
                               "the only energy",
    ("compression", "0.25"): "every module at 25 %",
    ("defect", "bottom"): "trusses 0 and 1 of the bottom module only",
    ("defect", "top"): "trusses 0 and 1 of the top module only",
    ("defect", "side"): "in every module the pair nearest one azimuth of the stress-free tube",
    ("model", "full"): "the full 6-DOF model for an axisymmetric scene (round-off can break the "
                       "symmetry)",
}


def rerun_section(reruns) -> list[str]:
    """docs/conventions.md's section on runs measured twice (the reference sets of the later
    design repeat runs of the first study, in other batches: the same equations, the same
    tolerances, other round-off)."""
    if not reruns:
        return []
    changed = [r for r in reruns if r["first"] != r["again"]]
    count = [r for r in changed if r["first"].count("deployed") != r["again"].count("deployed")]
    L = ["", "## The same run twice", "",
         f"The later design's reference sets repeat {len(reruns)} runs of the first study, with "
         f"the same conventions, equations and tolerances but other batch companions in the "
         f"vmapped solve (so other round-off). {len(changed)} end with other modules deployed, "
         f"{len(count)} with another count. The tables above keep the first measurement.", "",
         "| scene | conventions (changed from the defaults) | first | again | steps |",
         "|---|---|---|---|---|"]
    for r in reruns:
        diff = ", ".join(f"{k} = {v}" for k, v in r["conventions"].items() if DEFAULT[k] != v)
        L.append(f"| {r['scene']} | {diff or 'defaults'} | {', '.join(r['first'])} | "
                 f"{', '.join(r['again'])} | {r['first_steps']}, {r['again_steps']} |")
    return L


def _crit(r):
    """The energy criterion's count of the run that gave a record's window counts (a rerun's,
    where the merge kept the first measurement)."""
    return r.get("window_criterion", r["deployed"])


def _key(scene, conv):
    return (scene, tuple(sorted(conv.items())))


def later_readings(records, scene_names) -> list[str]:
    """docs/conventions.md's section on the readings added after the first study: what each
    does to each scene around the two reference sets, and the outcome read off a plotted
    window."""
    idx = {_key(r["scene"], r["conventions"]): r for r in records}
    refs = (DEFAULT, CLOSEST_FIRST)
    rows = []
    for k, v in LATER:
        for s in scene_names:
            if k not in scene_keys(s):
                continue
            rs = [r for r in records if r["scene"] == s and r["conventions"].get(k) == v]
            if not rs:
                continue
            cells = []
            for ref in refs:
                base = {q: ref[q] for q in scene_keys(s)}
                hit, old = idx.get(_key(s, dict(base, **{k: v}))), idx.get(_key(s, base))
                was = _fmt_dep(old and old["deployed"])
                cells.append("–" if hit is None else f"{_fmt_dep(hit['deployed'])} (was {was})")
            good = sum(paper_match(s, r["deployed"]) for r in rs)
            rows.append(f"| {k} = {v} | {s} | {len(rs)} | {good} | " + " | ".join(cells) + " |")
    if not rows:
        return []
    later_runs = [r for r in records if r.get("window_deployed") is not None]
    L = ["", "## Readings added later", "",
         f"Readings of the paper that the first study had not tried, run in the targeted "
         f"design of `targeted_design` ({len(later_runs)} runs: each later level one at a time "
         f"around the default set and around the first study's closest set, and both sets "
         f"themselves, whose counts repeat the first study's; its crossings, `--crossings`, "
         f"were not run). The readings:", ""]
    L += [f"- `{k} = {v}`: {text}." for (k, v), text in READING_TEXT.items()]
    L += ["", "Per reading and scene: the runs with that level, how many match the paper, and "
          "the modules deployed with only that factor changed from the default set and from "
          "the first study's closest set (in brackets: the reference set's own count).", "",
          "| reading | scene | runs | match the paper | around the defaults | around the "
          "closest set |", "|---|---|---|---|---|---|"]
    L += rows
    # The outcome read off a plotted window.
    wr = [r for r in records if r.get("window_deployed") is not None and r["scene"] in scene_names]
    if wr:
        L += ["", "## The final state in a plotted window", "",
              "The paper classifies its runs from plotted time series; none of its passages "
              "we have gives the time axis of Figs. 9, 10 or 12, so the window's end is "
              "unknown. Here a module counts as deployed in a window of length `t_w` when at "
              f"`t_w` it stands on the extended side of its saddle height, upright; windows "
              f"{', '.join(f'{w:g}' for w in WINDOWS)}. Runs with window data: {len(wr)} (the "
              "later design). Per scene: how often the window's count equals the energy "
              "criterion's (of the same run), how often it matches the paper, and the two "
              "reference sets' counts per window (energy criterion in brackets).", "",
              "| scene | runs | window equals criterion | window matches the paper | "
              "defaults | closest set |", "|---|---|---|---|---|---|"]
        for s in scene_names:
            rs = [r for r in wr if r["scene"] == s]
            if not rs:
                continue
            eq = ", ".join(f"{w:g}: {sum(r['window_deployed'][i] == _crit(r) for r in rs)}"
                           for i, w in enumerate(WINDOWS))
            pm = ", ".join(f"{w:g}: {sum(paper_match(s, r['window_deployed'][i]) for r in rs)}"
                           for i, w in enumerate(WINDOWS))
            cells = []
            for ref in refs:
                hit = idx.get(_key(s, {q: ref[q] for q in scene_keys(s)}))
                cells.append("–" if hit is None or hit.get("window_deployed") is None else
                             "/".join(str(x) for x in hit["window_deployed"])
                             + f" ({_fmt_dep(_crit(hit))})")
            L.append(f"| {s} | {len(rs)} | {eq} | {pm} | " + " | ".join(cells) + " |")
    return L


def design_text(records, scene_names, designs) -> str:
    """The designs the scenes were run in, scenes with the same designs named together:
    "fig9, fig10a (266 runs each): full factorial; ...". ``designs[scene]`` is the list of the
    designs of the parts merged (one string from a single run)."""
    groups: dict = {}
    for s in scene_names:
        d = designs.get(s, ["full factorial"])
        d = [d] if isinstance(d, str) else d
        runs = sum(r["scene"] == s for r in records)
        groups.setdefault((tuple(d), runs), []).append(s)
    return " ".join(
        f"{', '.join(names)} ({runs} runs{' each' if len(names) > 1 else ''}): "
        + "; ".join(d) + "." for (d, runs), names in groups.items())


def write(records, combos, scene_names, levels, out_dir: Path, timing: dict):
    out_dir.mkdir(parents=True, exist_ok=True)
    best = max(c["matches"] for c in combos)
    closest = [c for c in combos if c["matches"] == best]
    default = next((c for c in combos
                    if c["conventions"] == {k: DEFAULT[k] for k in c["conventions"]}), None)
    n_sc = len(scene_names)

    def misses(c):
        return [s for s in scene_names if not paper_match(s, c["deployed"][s])]

    # The axial scenes' own best (their design is the full factorial of the shared factors).
    axial = [s for s in scene_names if s in AXIAL_SCENES]
    by = {}
    for r in records:
        if r["scene"] in axial:
            by.setdefault(tuple(sorted(r["conventions"].items())), 0)
            by[tuple(sorted(r["conventions"].items()))] += paper_match(r["scene"], r["deployed"])
    axial_best = max(by.values()) if by else None
    js = {
        "axial_best": None if axial_best is None else dict(
            scenes=axial, matches=axial_best,
            num_tied=sum(v == axial_best for v in by.values()), num_tuples=len(by)),
        "scenes": {s: {"paper": PAPER[s]["text"], "paper_deployed": PAPER[s]["deployed"],
                       "model": "axial" if s in AXIAL_SCENES else "full"} for s in scene_names},
        "factors": {k: list(levels[k]) for k in FACTORS},
        "settings": dict(t1=T1, num_saves=NUM_SAVES, settle_tol=SETTLE_TOL, max_steps=MAX_STEPS,
                         solvers={k: dict(solver=v[0], rtol=v[1], atol=v[2], step_control=v[3])
                                  for k, v in SOLVER_SETTINGS.items()}),
        "timing": timing,
        "runs": records,
        "combinations": combos,
        "closest": dict(conventions=closest[0]["conventions"], deployed=closest[0]["deployed"],
                        matches=best, misses=misses(closest[0]), num_tied=len(closest)),
        "default": (None if default is None else
                    dict(conventions=default["conventions"], deployed=default["deployed"],
                         matches=default["matches"], misses=misses(default))),
        "all_reproduced": best == n_sc,
        "sensitivity": sensitivity(records, scene_names, levels),
    }

    L = ["# Convention study: the paper's chain scenes under every open convention", "",
         "Written by `benchmarks/conventions.py` (the conventions are described there and in "
         "docs/model.md, \"Conventions\"). Outcome of each module by "
         "`kresling_jax.scenes.outcome_of`; a scene counts as reproduced when the number of "
         "deployed modules equals the paper's (fig12c: fewer than four) and every module is "
         "decided.", "",
         f"Runs: {len(records)} (scene, convention) simulations, {len(combos)} combinations of "
         f"all factors; wall time {timing.get('total_s', float('nan')):.0f} s on "
         f"{timing.get('device', '?')}"
         + ("" if not timing.get("parts") else " (" + "; ".join(
             f"{p['runs']} runs in {p['total_s']:.0f} s" for p in timing["parts"])
            + ", a run measured twice counted once)") + ".", "",
         "Design per scene: " + design_text(records, scene_names, timing.get("design", {}))
         + " A combination counts only where every scene was run under it.", "",
         "Default conventions: " + ", ".join(f"{k} {v}" for k, v in DEFAULT.items()) + ".", ""]
    L += ["## Verdict", ""]
    if best == n_sc:
        L.append(f"**{len(closest)} combination(s) reproduce all {n_sc} outcomes.**")
    else:
        L.append(f"**No combination reproduces all {n_sc} outcomes.**")
    if axial_best is not None and len(axial) == 4:
        first = sum(all(v in FIRST_LEVELS[k] for k, v in key) for key in by)
        L += ["", f"The axial scenes ({', '.join(axial)}) were run under {len(by)} "
              f"combinations of their factors: all {first} of the first study's levels, and "
              f"{len(by) - first} with a later reading; the best of them matches {axial_best} "
              f"of 4 ({js['axial_best']['num_tied']} tie)."
              + (" So no combination of the first study's levels can reproduce all seven "
                 "outcomes, whatever the full-model scenes do; the later readings were run "
                 "around two reference sets only (see \"Readings added later\")."
                 if axial_best < 4 else "")]
    L += ["", f"The closest combination measured on all {n_sc} scenes matches {best} of {n_sc} "
          f"({len(closest)} combination(s) tie); the first of them:"]
    c0 = closest[0]
    L += ["", "| factor | value |", "|---|---|"]
    L += [f"| {k} | {v} |" for k, v in c0["conventions"].items()]
    L += ["", "| scene | paper | this combination |", "|---|---|---|"]
    for s in scene_names:
        L.append(f"| {s} | {PAPER[s]['deployed']} ({PAPER[s]['text']}) | "
                 f"{_fmt_dep(c0['deployed'][s])}: {', '.join(c0['outcome'][s])} |")
    if best < n_sc:
        L += ["", f"It gets wrong: {', '.join(misses(c0))}."]
    if default is not None:
        L += ["", f"The default conventions match {default['matches']} of {n_sc} "
              f"(deployed: " + ", ".join(f"{s} {_fmt_dep(default['deployed'][s])}"
                                          for s in scene_names) + ")."]
    # Distribution of matches
    hist = {}
    for c in combos:
        hist[c["matches"]] = hist.get(c["matches"], 0) + 1
    L += ["", "## How many scenes the combinations match", "",
          "| scenes matched | combinations |", "|---|---|"]
    L += [f"| {m} | {hist[m]} |" for m in sorted(hist, reverse=True)]
    L += ["", "## Which factor matters", "",
          "Fraction of runs matching the paper with the factor at each level, averaged over "
          "all other factors: for the shared factors over the axial scenes (fig9, fig10a-c, "
          "whose design is the full factorial), for the kick factors over fig12a/b:", "",
          "| factor | level: fraction |", "|---|---|"]
    for k, row in js["sensitivity"].items():
        L.append(f"| {k} | " + ", ".join(f"{v}: {f:.2f}" for v, f in row.items()) + " |")
    ckeys = list(combos[0]["conventions"])
    L += ["", "## Closest combinations", "",
          "| matches | " + " | ".join(ckeys) + " | " + " | ".join(scene_names) + " |",
          "|" + "---|" * (1 + len(ckeys) + n_sc)]
    ranked = sorted(combos, key=lambda c: -c["matches"])
    for c in ranked[:25]:
        L.append(f"| {c['matches']} | " + " | ".join(c["conventions"].values()) + " | "
                 + " | ".join(_fmt_dep(c["deployed"][s]) for s in scene_names) + " |")
    # How often the integration route alone changes the outcome.
    pairs = {}
    for r in records:
        key = (r["scene"], tuple(sorted((k, v) for k, v in r["conventions"].items()
                                        if k != "solver")))
        pairs.setdefault(key, {})[r["conventions"]["solver"]] = r["deployed"]
    both = [(k, v) for k, v in pairs.items() if "ode45" in v and "tight" in v]
    if both:
        L += ["", "## How much the integration route alone changes", "",
              "Pairs of runs that differ only in the solver (ode45 route against tight "
              "tolerances) and disagree in the number of deployed modules:", "",
              "| scene | pairs | disagree |", "|---|---|---|"]
        for s in scene_names:
            ps = [v for k, v in both if k[0] == s]
            if ps:
                dis = sum(v["ode45"] != v["tight"] for v in ps)
                L.append(f"| {s} | {len(ps)} | {dis} ({100 * dis / len(ps):.0f} %) |")
        js["solver_disagreement"] = {
            s: [len([1 for k, v in both if k[0] == s]),
                sum(v["ode45"] != v["tight"] for k, v in both if k[0] == s)]
            for s in scene_names}
        ranked_best = [c for c in combos if c["matches"] == best]
        L += ["", "Neighbours of the closest combination (one factor changed):", "",
              "| changed | matches | " + " | ".join(scene_names) + " |",
              "|" + "---|" * (2 + n_sc)]
        for c in combos:
            diff = {k: v for k, v in c["conventions"].items()
                    if v != ranked_best[0]["conventions"][k]}
            if len(diff) == 1:
                L.append("| " + ", ".join(f"{k} = {v}" for k, v in diff.items())
                         + f" | {c['matches']} | "
                         + " | ".join(_fmt_dep(c["deployed"][s]) for s in scene_names) + " |")
    if "constrained_free" in levels["initial"] or "constrained_held" in levels["initial"]:
        L += ["", "## The constrained initial states", "",
              "The chain pressed to its total prescribed height (`scenes."
              "constrained_equilibrium`): module heights (bottom first), and the least "
              "eigenvalue of the Hessian over every free coordinate (> 0: stable; a negative "
              "one with all heights equal to the uniform state's means the uniform state is a "
              "saddle; with the descent kept axisymmetric, a negative value is an off-axis "
              "instability). Scenes with the same compression and δ0 share their state "
              "(fig10a, fig10c, fig12a-c: 22.5 %, δ0 = 55°; fig10b: 25 %; fig9: 40 %, δ0 = 22°). "
              "Without panel contact the bare truss model lets a pressed module pass through "
              "the flat state: a negative height is a module inverted before the release (its "
              "runs start from a state no physical chain reaches).",
              "", "| scene | chirality | contact | initial | heights | least eigenvalue | "
              "stable |", "|---|---|---|---|---|---|---|"]
        for name in [s for s in ("fig9", "fig10a", "fig10b") if s in scene_names]:
            for chir in levels["chirality"]:
                for contact in levels["contact"]:
                    for init in ("constrained_free", "constrained_held"):
                        if init not in levels["initial"]:
                            continue
                        sc = build_scene(name, dict(DEFAULT, chirality=chir, contact=contact,
                                                    initial=init))
                        eq = scenes.constrained_equilibrium(
                            sc.chain, sc.compression, hold_twist=init.endswith("held"))
                        h = np.diff(np.asarray(eq.coords[:, 2]), prepend=0.0)
                        L.append(f"| {name} | {chir} | {contact} | {init} | "
                                 + ", ".join(f"{x:.3f}" for x in h)
                                 + f" | {float(eq.min_eigenvalue):.3g} | "
                                 f"{'yes' if bool(eq.stable) else 'no'} |")
    L += later_readings(records, scene_names)
    L += rerun_section(timing.get("reruns") or [])
    if any(s in KICKED for s in scene_names):
        L += ["", "## Notes on the kick readings", "",
              "At zero tilt a body-frame `ω2` and an Euler rate `β̇` are the same kick "
              "(`tests/test_conventions.py`), so the `euler` runs reuse the `body` runs. A "
              "body-frame kick is the space-frame one turned by the panel's twist `γ_j`; the "
              "chain is unchanged by a turn of `2π/n` about its axis, so only `γ_j` modulo "
              f"`2π/n` = {360 / scenes.PRESETS['fig12a']['n']:.0f}° tells the two apart. "
              "The kicked panels' twists at the "
              "start (chirality same, contact on):", "",
              "| initial | γ of panel 1 (deg) | γ of panel N (deg) | modulo 2π/n: panel 1, N |",
              "|---|---|---|---|"]
        for init in [v for v in levels["initial"] if v in scenes.TWIST_RULES]:
            sc = build_scene("fig12a", dict(DEFAULT, initial=init))
            g = np.degrees(np.asarray(scenes.initial_pose(sc)[:, 3]))
            step = 360.0 / scenes.PRESETS["fig12a"]["n"]
            m = (g + step / 2) % step - step / 2
            L.append(f"| {init} | {g[0]:.2f} | {g[-1]:.2f} | {m[0]:+.2f}, {m[-1]:+.2f} |")
    L += ["", "## Every run: modules deployed (of 4) per scene and convention", "",
          "`?` = some module undecided at t1. Paper: "
          + ", ".join(f"{s} {PAPER[s]['deployed']}" for s in scene_names) + ".", ""]
    for s in scene_names:
        rs = [r for r in records if r["scene"] == s]
        keys = scene_keys(s)
        L += [f"### {s} (paper: {PAPER[s]['text']})", "",
              "| " + " | ".join(keys) + " | deployed | outcome (bottom first) | matches |",
              "|" + "---|" * (len(keys) + 3)]
        for r in rs:
            L.append("| " + " | ".join(r["conventions"][k] for k in keys) + f" | "
                     f"{_fmt_dep(r['deployed'])} | {', '.join(r['outcome'])} | "
                     f"{'yes' if paper_match(s, r['deployed']) else ''} |")
        L.append("")
    (out_dir / "conventions.md").write_text("\n".join(L) + "\n")
    (out_dir / "conventions.json").write_text(json.dumps(js, default=float) + "\n")
    return js


def rewrite(path: Path, out_dir: Path) -> dict:
    """The results written again from a conventions.json: its runs, design and timing as
    stored."""
    js = json.loads(path.read_text())
    return write_runs(js["runs"], js["timing"], out_dir)


def write_runs(records, timing: dict, out_dir: Path) -> dict:
    """`write` of runs measured before (their scenes and levels read from the runs)."""
    scene_names = [s for s in PAPER if any(r["scene"] == s for r in records)]
    levels = {k: [v for v in FACTORS[k] if any(r["conventions"].get(k) == v for r in records)]
              for k in FACTORS}
    combos = combine(records, scene_names, levels)
    out = write(records, combos, scene_names, levels, out_dir, timing)
    print(f"best {out['closest']['matches']} of {len(scene_names)}; "
          f"{len(combos)} complete combinations")
    return out


def main(argv=None):
    global T1
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", nargs="+", default=list(PAPER), choices=list(PAPER))
    ap.add_argument("--only", action="append", default=[],
                    help="restrict a factor: FACTOR=LEVEL[,LEVEL...] (repeatable)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs", help="folder of the results")
    ap.add_argument("--factorial", nargs="+", choices=list(FACTORS),
                    help="fractional design: the full factorial of these factors (others at "
                         "their defaults) plus one-at-a-time variations around the default")
    ap.add_argument("--candidates-from", type=Path,
                    help="run only the convention tuples under which the axial scenes of this "
                         "--records file match the paper in at least --min-matches scenes "
                         "(crossed with the kick factors)")
    ap.add_argument("--min-matches", type=int, default=3)
    ap.add_argument("--targeted", nargs="+", choices=list(REFERENCE_SETS),
                    help="the targeted design of the later readings (targeted_design) around "
                         "these reference sets instead of a factorial")
    ap.add_argument("--crossings", action="store_true",
                    help="with --targeted: also the crossings of targeted_design")
    ap.add_argument("--t1", type=float, default=T1, help=f"duration of every run (default {T1})")
    ap.add_argument("--records", type=Path, help="also save the runs to this JSON file")
    ap.add_argument("--rewrite", type=Path, metavar="JSON",
                    help="no runs: write the results again from a conventions.json this script "
                         "wrote (after a change to how they are written)")
    ap.add_argument("--merge", type=Path, nargs="+",
                    help="no runs: write the results from saved --records files")
    args = ap.parse_args(argv)
    if args.rewrite:
        return rewrite(args.rewrite, args.out)
    if args.merge:
        records, timing, stored_reruns = [], dict(total_s=0.0, design={}), []
        for f in args.merge:
            part = json.loads(f.read_text())
            records += part["runs"]
            timing["total_s"] += part["timing"]["total_s"]
            # A file merged before (docs/conventions.json) keeps its parts and reruns.
            timing.setdefault("parts", []).extend(part["timing"].get("parts") or [dict(
                runs=len(part["runs"]), total_s=part["timing"]["total_s"],
                device=part["timing"]["device"])])
            stored_reruns += part["timing"].get("reruns", [])
            timing["device"] = part["timing"]["device"]
            for sc_name, text in part["timing"].get("design", {}).items():
                texts = timing["design"].setdefault(sc_name, [])
                texts += [t for t in ([text] if isinstance(text, str) else text)
                          if t not in texts]
        unique, reruns = {}, []
        records = [complete(r) for r in records]
        for r in records:  # a run measured by two designs counts once: the first measurement
            key = (r["scene"], tuple(sorted(r["conventions"].items())))
            if key in unique:
                old = unique[key]
                reruns.append(dict(scene=r["scene"], conventions=r["conventions"],
                                   first=old["outcome"], again=r["outcome"],
                                   first_steps=old["steps"], again_steps=r["steps"]))
                # The later run's window counts join the first measurement.
                unique[key] = dict(old, window_deployed=r.get("window_deployed"),
                                   window_criterion=r["deployed"])
            else:
                unique[key] = r
        records = list(unique.values())
        timing["reruns"] = stored_reruns + reruns
        return write_runs(records, timing, args.out)
    # The plain designs run the first study's levels; the targeted one adds the later ones.
    levels = {k: list(FACTORS[k] if args.targeted else FIRST_LEVELS[k]) for k in FACTORS}
    for item in args.only:
        k, _, vals = item.partition("=")
        if k not in FACTORS:
            ap.error(f"--only: unknown factor {k!r}; factors: {list(FACTORS)}")
        vs = vals.split(",")
        bad = [v for v in vs if v not in FACTORS[k]]
        if bad:
            ap.error(f"--only {k}: unknown levels {bad}; levels: {list(FACTORS[k])}")
        levels[k] = vs
    T1 = args.t1
    t0 = time.perf_counter()
    candidates = (None if args.candidates_from is None
                  else axial_candidates(args.candidates_from, args.min_matches))
    targeted = (None if args.targeted is None else
                dict(refs=tuple(args.targeted), crossings=args.crossings))
    records = measure(args.scenes, levels, factorial=args.factorial, candidates=candidates,
                      targeted=targeted)
    combos = combine(records, args.scenes, levels)
    d = jax.devices()[0]
    if candidates is not None:
        design = (f"the {len(candidates)} convention tuples under which at least "
                  f"{args.min_matches} of the 4 axial scenes match the paper, crossed with the "
                  "kick factors")
    elif targeted is not None:
        design = ("the later readings, each level one at a time around "
                  + " and ".join({"default": "the defaults", "closest":
                                  "the first study's closest set"}[r] for r in args.targeted)
                  + (", and the crossings of `targeted_design`" if args.crossings else ""))
    elif args.factorial is None:
        design = "full factorial"
    else:
        design = ("fractional: full factorial of " + ", ".join(args.factorial)
                  + " (other factors at their defaults), plus every other level of every "
                    "factor one at a time around the default")
    timing = dict(total_s=time.perf_counter() - t0, device=f"{d.platform} ({d.device_kind})",
                  design={s: design for s in args.scenes})
    if args.records:
        args.records.write_text(json.dumps(dict(runs=records, timing=timing), default=float))
    js = write(records, combos, args.scenes, levels, args.out, timing)
    print(f"best {js['closest']['matches']} of {len(args.scenes)}; default "
          f"{None if js['default'] is None else js['default']['matches']}; "
          f"{timing['total_s']:.0f} s")
    return js


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
