"""Compare every quantitative claim of Kidambi & Wang, "On the Dynamics of Kresling Origami
Deployment", with this project, and draw the paper's Figs. 5-13.

    python docs/paper.py                # docs/paper.md and docs/paper/fig5.png ... fig13.png
    python docs/paper.py --quick        # coarse grids and short checks (a smoke test)
    python docs/paper.py --out DIR      # write DIR/paper.md and DIR/paper/*.png instead

Every "ours" value is computed here with the package's public API: the statics
(`stability_sweep`, `region_boundaries`, `stable_states`, `energy_map`), the paper's scenes
(`scenes.run_scene` on each preset, outcome by the energy criterion of docs/model.md, "Outcome
and basin criterion"), `basins.basin_map` and `modes.module_modes`. The "paper" column holds the
values as the paper reports them (`CLAIMS`). Where ``docs/conventions.json`` exists (the study of
the conventions the paper leaves open, ``benchmarks/conventions.py``), the dynamic rows gain the
outcome of the convention set that matches the paper best.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import json
import math
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.optimize import brentq  # noqa: E402

import kresling_jax as kj  # noqa: E402
from kresling_jax import _io, basins, modes, plotting, scenes, statics  # noqa: E402
from kresling_jax.scenes import PAPER_OUTCOMES  # noqa: E402

DOCS = Path(__file__).resolve().parent
DPI = 110
N_SIDES, R0_PAPER = 8, 0.917


# --------------------------------------------------------------------------------------------
# The paper's claims, as it reports them
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Claim:
    key: str
    figure: str
    text: str
    paper: str


CLAIMS: tuple[Claim, ...] = (
    Claim("boundary_I_II", "Fig. 6", "boundary of regions I/II in δ0 (n = 8, R0 = 0.917, r_k = 1)",
          "24°"),
    Claim("boundary_II_III", "Fig. 6", "boundary of regions II/III in δ0", "49.5°"),
    Claim("boundary_III_IV", "Fig. 6", "boundary of regions III/IV in δ0", "67.5°"),
    Claim("merger", "Fig. 6", "the two stable branches meet at p3 = 1, a locally zero-stiffness "
          "point, at δ0 = π/2 − π/n", "δ0 ≈ 67.5°"),
    Claim("delta0_sweep", "Fig. 6", "energy along the path over δ0 = 10°–85°: regions in order",
          "I, II, III, IV"),
    Claim("compaction", "Fig. 6", "compaction ratio η = h_c/h_d of the bistable designs over δ0",
          "drawn (no value stated)"),
    Claim("R0_sweep", "Fig. 7", "regions over R0 = 0.6–1.8 at δ0 = 53°",
          "drawn (no value stated)"),
    Claim("energy_curves", "Fig. 8", "regions of the energy curves δ0 = 20°, 32°, 49°, 53°, 67°, "
          "80° (from the reported boundaries)", "I, II, II, III, III, IV"),
    Claim("fig9", "Fig. 9", "δ0 = 22°, 4 modules compressed to 40 %, released: modules deployed",
          "4 of 4"),
    Claim("fig10a", "Fig. 10a", "δ0 = 55°, 22.5 %: modules deployed", "4 of 4"),
    Claim("fig10b", "Fig. 10b", "δ0 = 55°, 25 %: modules deployed",
          "3 of 4 (one stays compressed)"),
    Claim("fig10c", "Fig. 10c", "δ0 = 55°, 22.5 %, damping halved: modules deployed",
          "3 of 4 (the first layer snaps back)"),
    Claim("basins_striped", "Fig. 11", "basin maps striped: deploy / not alternates with the "
          "compression and with δ0", "striped"),
    Claim("basins_lines", "Fig. 11", "stable-state heights drawn over the maps",
          "red dashed lines"),
    Claim("fig12a", "Fig. 12a", "fig10a with a kick ṗ3 = 0.1, ω2 = 0.3 of the top panel: "
          "modules deployed", "4 of 4"),
    Claim("fig12b", "Fig. 12b", "kick ṗ3 = 0.1, ω2 = 0.4: modules deployed",
          "1 of 4 (three stay compressed)"),
    Claim("fig12c", "Fig. 12c", "vertical trusses of one side at 50 %: modules deployed",
          "not all"),
    Claim("modal_crossover", "Fig. 13", "lowest axial and lowest off-axis frequency of the "
          "stress-free branch A cross", "below δ0 = 28°"),
    Claim("modal_order", "Fig. 13", "branch A (stress-free) above branch B (other state) for "
          "δ0 < 67°", "A above B"),
    Claim("modal_zero", "Fig. 13", "axial frequency vanishes (zero stiffness)", "at δ0 ≈ 67°"),
)
PAPER_DEPLOYED = {name: count for name, (count, _) in PAPER_OUTCOMES.items() if count is not None}
DYNAMIC_SCENES = ("fig9", "fig10a", "fig10b", "fig10c", "fig12a", "fig12b", "fig12c")
ENERGY_CURVE_DEG = (20.0, 32.0, 49.0, 53.0, 67.0, 80.0)
# What a preset had to choose where the paper's description leaves it open.
SCENE_NOTES = {"fig12c": "the preset weakens the same side of every module (the paper does not "
                         "say which modules); "}


@dataclasses.dataclass(frozen=True)
class Resolution:
    """Grid sizes of one run (full or quick)."""

    delta0_num: int = 151           # 10°..85° sweep
    R0_num: int = 151               # 0.6..1.8 sweep (as many as delta0: one compiled sweep)
    heights_num: int = 121          # energy maps
    modal_num: int = 121            # 20°..80°
    basin_delta0: tuple = (40.0, 70.0, 121)
    basin_R0: tuple = (0.7, 1.1, 41)
    basin_compressions: tuple = (0.02, 0.98, 49)
    basin_t1: float = 1000.0
    scene_t1: float | None = None   # None: each preset's own duration
    rtol_check: bool = True         # rerun the kicked scenes at 100x tighter rtol


FULL = Resolution()
QUICK = Resolution(delta0_num=31, R0_num=31, heights_num=41, modal_num=25,
                   basin_delta0=(44.0, 64.0, 11), basin_R0=(0.8, 1.0, 5),
                   basin_compressions=(0.05, 0.95, 10), basin_t1=300.0, scene_t1=None,
                   rtol_check=False)


@dataclasses.dataclass
class Row:
    claim: Claim
    ours: str
    verdict: str                    # "agrees", "differs", "qualitative"
    reason: str = ""
    convention: str = ""            # closest convention set's outcome (dynamic rows)


def _deg(x) -> float:
    return math.degrees(float(x))


# --------------------------------------------------------------------------------------------
# Statics (Figs. 5-8)
# --------------------------------------------------------------------------------------------


def statics_results(res: Resolution) -> dict:
    """Sweeps over δ0 (10°–85°) and R0 (0.6–1.8 at δ0 = 53°), their region boundaries, the
    stable states of the six energy-curve designs, and where the closed-form second stress-free
    state reaches the flat state."""
    base = kj.module(n=N_SIDES, R0=R0_PAPER)
    d_vals = np.radians(np.linspace(10.0, 85.0, res.delta0_num))
    d_sweep = kj.stability_sweep("delta0", d_vals, base)
    d_bounds = kj.region_boundaries("delta0", d_vals, base, sweep=d_sweep)
    base53 = kj.module(n=N_SIDES, R0=R0_PAPER, delta0=math.radians(53.0))
    r_vals = np.linspace(0.6, 1.8, res.R0_num)
    r_sweep = kj.stability_sweep("R0", r_vals, base53)
    r_bounds = kj.region_boundaries("R0", r_vals, base53, sweep=r_sweep)
    curves = [kj.module(n=N_SIDES, R0=R0_PAPER, delta0=math.radians(d)) for d in ENERGY_CURVE_DEG]
    curve_states = [kj.stable_states(m) for m in curves]

    def h2sq(d):
        return float(statics.second_stress_free_state(kj.module(n=N_SIDES, R0=R0_PAPER,
                                                                delta0=d))[1])

    d_flat = brentq(h2sq, math.radians(30.0), math.radians(60.0), xtol=1e-14)
    h2_at_paper = math.sqrt(max(h2sq(math.radians(49.5)), 0.0))
    # The radius at which h2 = 0 would fall on the paper's 49.5° (closed form in R0).
    phi2 = math.pi - 2 * math.pi / N_SIDES - math.radians(49.5)
    R0_for_paper = 1.0 / math.sqrt(2.0 * (math.cos(math.radians(49.5)) - math.cos(phi2)))
    merger = math.pi / 2 - math.pi / N_SIDES
    near = [kj.stable_states(kj.module(n=N_SIDES, R0=R0_PAPER, delta0=merger + s))
            for s in (-math.radians(0.2), math.radians(0.2))]
    m_merge = kj.module(n=N_SIDES, R0=R0_PAPER, delta0=merger)
    axial_merge, _ = modes.lowest_frequencies(modes.module_modes(m_merge, 1.0, merger))
    m_ref = kj.module(n=N_SIDES, R0=R0_PAPER, delta0=math.radians(55.0))
    axial_ref, _ = modes.lowest_frequencies(modes.module_modes(m_ref, 1.0, m_ref.delta0))
    return dict(base=base, d_vals=d_vals, d_sweep=d_sweep, d_bounds=d_bounds, base53=base53,
                r_vals=r_vals, r_sweep=r_sweep, r_bounds=r_bounds, curves=curves,
                curve_states=curve_states, d_flat=d_flat, h2_at_paper=h2_at_paper,
                R0_for_paper=R0_for_paper, merger=merger, near_merger=near,
                axial_merge=float(axial_merge), axial_ref=float(axial_ref))


def _boundary(bounds, lo: int, hi: int):
    """The boundary value (and width) between regions `lo` and `hi` (either direction)."""
    for v, a, b, w in zip(np.asarray(bounds.value), np.asarray(bounds.from_region),
                          np.asarray(bounds.to_region), np.asarray(bounds.width)):
        if {int(a), int(b)} == {lo, hi}:
            return float(v), float(w)
    return None, None


def _region_sequence(regions) -> list[str]:
    seq = []
    for r in np.asarray(regions):
        name = statics.REGION_NAMES[int(r) - 1]
        if not seq or seq[-1] != name:
            seq.append(name)
    return seq


def statics_rows(st: dict) -> list[Row]:
    """Rows of the statics claims (Figs. 6-8) from `statics_results`."""
    c = {cl.key: cl for cl in CLAIMS}
    rows = []
    b12, w12 = _boundary(st["d_bounds"], 1, 2)
    b23, w23 = _boundary(st["d_bounds"], 2, 3)
    # The III/IV boundary passes through the merger point, where the design is region I.
    vals = np.asarray(st["d_bounds"].value)
    frm, to = np.asarray(st["d_bounds"].from_region), np.asarray(st["d_bounds"].to_region)
    k34 = [i for i in range(len(vals)) if frm[i] == 3 or to[i] == 4]
    b34 = float(np.mean(vals[k34])) if k34 else None

    d12 = _deg(b12) if b12 is not None else float("nan")
    rows.append(Row(c["boundary_I_II"], f"{d12:.2f}° (bracket {_deg(w12):.0e}°)",
                    "agrees" if abs(d12 - 24.0) <= 0.5 else "differs",
                    "" if abs(d12 - 24.0) <= 0.5 else "not reproduced"))
    d23 = _deg(b23) if b23 is not None else float("nan")
    flat = _deg(st["d_flat"])
    rows.append(Row(
        c["boundary_II_III"], f"{d23:.2f}° (bracket {_deg(w23):.0e}°)",
        "agrees" if abs(d23 - 49.5) <= 0.1 else "differs",
        f"Our boundary is where the closed-form second stress-free state reaches the flat "
        f"state: h2 = 0 at δ0 = {flat:.3f}° ({abs(d23 - flat):.1e}° from our boundary). Below "
        f"it the second minimum is the flat state, strained (II); above it a zero-energy state "
        f"at h2 > 0 (III), so this is the II/III boundary by the paper's own definition of the "
        f"regions. At the paper's 49.5° that state already stands at h2 = "
        f"{st['h2_at_paper']:.3f} (compaction ratio {st['h2_at_paper']:.2f}); h2 = 0 at 49.5° "
        f"would need R0 = {st['R0_for_paper']:.3f} instead of 0.917. The reported values do not "
        f"say how the paper placed its line; ours is not tunable."))
    d34 = _deg(b34) if b34 is not None else float("nan")
    exact = _deg(st["merger"])
    rows.append(Row(c["boundary_III_IV"], f"{d34:.3f}° (π/2 − π/n = {exact:.3f}°)",
                    "agrees" if abs(d34 - 67.5) <= 0.05 else "differs"))
    lo, hi = st["near_merger"]
    gap_lo, gap_hi = abs(float(lo.other_height) - 1.0), abs(float(hi.other_height) - 1.0)
    zero = st["axial_merge"] < 1e-3 * st["axial_ref"]
    rows.append(Row(
        c["merger"], f"second state at |p3 − 1| = {gap_lo:.3f} (67.3°) and {gap_hi:.3f} "
        f"(67.7°); lowest axial frequency of p3 = 1 at {exact:.1f}°: {st['axial_merge']:.1e} "
        f"({st['axial_ref']:.3f} at 55°)", "agrees" if zero and max(gap_lo, gap_hi) < 0.05
        else "differs"))
    seq = _region_sequence(st["d_sweep"].region)
    seq_core = [s for k, s in enumerate(seq)
                if not (s == "I" and 0 < k < len(seq) - 1)]  # the single merger point
    rows.append(Row(c["delta0_sweep"], ", ".join(seq_core) + " (plus region I at the single "
                    "merger point)" if len(seq_core) < len(seq) else ", ".join(seq),
                    "agrees" if seq_core == ["I", "II", "III", "IV"] else "differs"))
    d = np.degrees(np.asarray(st["d_vals"]))
    eta = np.asarray(st["d_sweep"].compaction_ratio)
    reg = np.asarray(st["d_sweep"].region)
    ii = reg == 2
    iv = np.nonzero(reg == 4)[0]
    rows.append(Row(c["compaction"],
                    f"η = 0 in II (flat state, {d[ii].min():.0f}°–{d[ii].max():.0f}° on the "
                    f"grid), rises through III to 1 at {exact:.1f}°, falls in IV to "
                    f"{eta[iv[-1]]:.2f} at {d[iv[-1]]:.0f}°" if iv.size and ii.any() else
                    "see Fig. 6", "qualitative"))
    rb = st["r_bounds"]
    parts = [f"{statics.REGION_NAMES[int(a) - 1]}→{statics.REGION_NAMES[int(b) - 1]} at "
             f"R0 = {float(v):.3f}" for v, a, b in zip(np.asarray(rb.value),
                                                     np.asarray(rb.from_region),
                                                     np.asarray(rb.to_region))]
    rows.append(Row(c["R0_sweep"], "; ".join(parts) or "one region", "qualitative"))
    ours = [statics.REGION_NAMES[int(s.region) - 1] for s in st["curve_states"]]
    paper = [x.strip() for x in c["energy_curves"].paper.split(",")]
    diff = [f"{ENERGY_CURVE_DEG[i]:.0f}°" for i in range(len(ours)) if ours[i] != paper[i]]
    rows.append(Row(c["energy_curves"], ", ".join(ours), "differs" if diff else "agrees",
                    (f"at {', '.join(diff)}: between our II/III boundary ({d23:.2f}°) and the "
                     f"paper's (49.5°), see above") if diff else ""))
    return rows


# --------------------------------------------------------------------------------------------
# Dynamics (Figs. 9, 10, 12)
# --------------------------------------------------------------------------------------------


def _run(name: str, res: Resolution, **kwargs):
    sc = scenes.get_scene(name)
    params = inspect.signature(scenes.run_scene).parameters
    if "until_decided" in params:
        kwargs.setdefault("until_decided", True)
    if res.scene_t1 is not None:
        kwargs["t1"] = res.scene_t1
    return scenes.run_scene(sc, **kwargs)


def outcome(run) -> tuple[tuple[str, ...], float]:
    """Per-module outcome (bottom module first) and the time it was decided (NaN if not, or
    if the package does not report it)."""
    if hasattr(run, "outcome"):
        at = getattr(run, "decided_at", float("nan"))
        return tuple(run.outcome), float(at)
    dep = np.asarray(run.deployed)
    inv = np.asarray(run.solution.inverted)
    return tuple("deployed" if d else ("inverted" if i else "other")
                 for d, i in zip(dep, inv)), float("nan")


def dynamics_results(res: Resolution) -> dict:
    """Every dynamic preset's run, outcome and (for the kicked or damaged scenes, if
    `res.rtol_check`) the outcome at 100× tighter rtol."""
    out = {}
    for name in DYNAMIC_SCENES:
        t0 = time.perf_counter()
        run = _run(name, res)
        oc, at = outcome(run)
        entry = dict(run=run, outcome=oc, decided_at=at, wall=time.perf_counter() - t0)
        if res.rtol_check and run.model == "full":
            tight = _run(name, res, rtol=1e-10, atol=1e-12)
            entry["outcome_tight"] = outcome(tight)[0]
        out[name] = entry
        print(f"  {name}: {run.model} model, {oc} ({entry['wall']:.1f} s)", flush=True)
    return out


def load_conventions(path: Path) -> dict | None:
    """The convention study's results (``docs/conventions.json``), or None if absent."""
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _first_snap_back(sol, saddle: float) -> bool:
    """Module 1 rose above the saddle height and ended below it."""
    h = np.asarray(sol.module_heights[:, 0])
    return bool(np.max(h) > saddle and h[-1] < saddle)


def dynamics_rows(dyn: dict, conventions: dict | None, saddle55: float) -> list[Row]:
    """Rows of Figs. 9, 10 and 12 from `dynamics_results`; `saddle55` is the saddle height of
    δ0 = 55° (for "the first layer snaps back")."""
    c = {cl.key: cl for cl in CLAIMS}
    closest = (conventions or {}).get("closest") or {}
    rows = []
    for name in DYNAMIC_SCENES:
        e = dyn[name]
        oc = e["outcome"]
        count = sum(o == "deployed" for o in oc)
        undecided = any(o == "undecided" for o in oc)
        text = f"{count} of {len(oc)} ({', '.join(oc)})"
        if not math.isnan(e["decided_at"]):
            text += f", decided at t = {e['decided_at']:.0f}"
        if "outcome_tight" in e:
            same = tuple(e["outcome_tight"]) == tuple(oc)
            text += ("; same at rtol = 1e-10" if same else
                     f"; at rtol = 1e-10: {sum(o == 'deployed' for o in e['outcome_tight'])} "
                     "deployed (sensitive to the tolerance)")
        if name == "fig10c":
            text += ("; module 1 snaps back" if _first_snap_back(e["run"].solution, saddle55)
                     else "; module 1 does not snap back")
        if undecided:
            verdict = "differs"
        elif name == "fig12c":
            verdict = "agrees" if count < len(oc) else "differs"
        else:
            verdict = "agrees" if count == PAPER_DEPLOYED[name] else "differs"
        reason = SCENE_NOTES.get(name, "") if verdict == "differs" else ""
        if verdict == "differs":
            reason += ("not reproduced with the default conventions (docs/model.md, "
                      "\"Conventions\"); the paper leaves the damping rule, inertia, initial "
                      "twist and kick frame open, see [conventions.md](conventions.md)")
            if undecided:
                reason = "a module was still undecided at the end of the run; " + reason
        conv = ""
        deployed = closest.get("deployed") or {}
        if name in deployed:
            dep = deployed[name]
            if dep is None:
                conv = "undecided"
            else:
                if "misses" in closest:  # the study's own match rule
                    ok = name not in closest["misses"]
                else:
                    ok = (dep < len(oc)) if name == "fig12c" else (dep == PAPER_DEPLOYED[name])
                conv = f"{dep} of {len(oc)} ({'matches' if ok else 'differs'})"
                if verdict == "differs" and ok:
                    reason += "; the closest convention set reproduces it"
        rows.append(Row(c[name], text, verdict, reason, conv))
    return rows


# --------------------------------------------------------------------------------------------
# Basins (Fig. 11)
# --------------------------------------------------------------------------------------------


def basin_results(res: Resolution) -> dict:
    """One-module basin maps over δ0 (R0 = 0.917) and over R0 (δ0 = 55°)."""
    comps = np.linspace(*res.basin_compressions)
    d0, d1, dk = res.basin_delta0
    horizon = basins.Integrator(t1=res.basin_t1)
    bm_d = basins.basin_map("delta0", np.radians(np.linspace(d0, d1, dk)), comps,
                            integrator=horizon)
    r0, r1, rk = res.basin_R0
    bm_r = basins.basin_map("R0", np.linspace(r0, r1, rk), comps, integrator=horizon,
                            base=kj.module(delta0=math.radians(55.0)))
    return dict(delta0=bm_d, R0=bm_r)


def stripes(labels) -> tuple[int, int]:
    """Most label changes along the compression axis (at fixed design) and along the design
    axis (at fixed compression) of a ``(K, M)`` label array, counting decided cells only."""
    labels = np.asarray(labels)

    def changes(seq):
        seq = seq[seq >= 0]
        return int(np.sum(seq[1:] != seq[:-1])) if seq.size > 1 else 0

    along_c = max((changes(labels[k]) for k in range(labels.shape[0])), default=0)
    along_d = max((changes(labels[:, m]) for m in range(labels.shape[1])), default=0)
    return along_c, along_d


def basin_rows(bas: dict) -> list[Row]:
    c = {cl.key: cl for cl in CLAIMS}
    bm = bas["delta0"]
    lab = bm.labels_2d()
    along_c, along_d = stripes(lab)
    undecided = float(np.mean(lab < 0))
    rc, rd = stripes(bas["R0"].labels_2d())
    ours = (f"δ0 map: up to {along_c} alternations along the compression at fixed δ0, "
            f"{along_d} along δ0 at fixed compression ({100 * undecided:.1f} % undecided); "
            f"R0 map: {rc} and {rd}")
    rows = [Row(c["basins_striped"], ours,
                "agrees" if along_c >= 2 and along_d >= 2 else "differs",
                "" if along_c >= 2 and along_d >= 2 else "maps not striped at this resolution")]
    drawn = overlay_styles(plotting.plot_basin_map(bm))
    other = drawn.get("second stable state")
    text = "; ".join(f"{k}: {v}" for k, v in drawn.items()) or "no line drawn"
    red_dashed = other is not None and other.startswith("red dashed")
    rows.append(Row(c["basins_lines"], text, "agrees" if red_dashed else "differs",
                    "" if red_dashed else "the second stable state is not drawn as a red "
                    "dashed line"))
    return rows


def overlay_styles(fig) -> dict[str, str]:
    """Label -> "colour style" of every labelled line on a basin-map figure's first axes."""
    from matplotlib.colors import to_rgb

    names = {(0.839, 0.153, 0.157): "red", (0.0, 0.0, 0.0): "black"}
    styles = {"--": "dashed", ":": "dotted", "-": "solid", "-.": "dash-dotted"}
    out = {}
    for line in fig.axes[0].get_lines():
        label = line.get_label()
        if label.startswith("_"):
            continue
        rgb = tuple(round(v, 3) for v in to_rgb(line.get_color()))
        colour = names.get(rgb, "red" if rgb[0] > 0.6 and max(rgb[1:]) < 0.4 else str(rgb))
        out[label] = f"{colour} {styles.get(line.get_linestyle(), line.get_linestyle())}"
    return out


# --------------------------------------------------------------------------------------------
# Modes (Fig. 13)
# --------------------------------------------------------------------------------------------


def modal_results(res: Resolution) -> dict:
    """Lowest axial and the two lowest off-axis frequencies of one module on both stable
    branches over δ0 = 20°–80° (`modes.module_modes`, vmapped)."""
    base = kj.module(n=N_SIDES, R0=R0_PAPER)
    vals = jnp.radians(jnp.linspace(20.0, 80.0, res.modal_num))
    st = kj.stability_sweep("delta0", vals, base)

    def three(m):
        f, lam, ax = m.frequencies, m.eigenvalues, m.is_axial
        tol = 1e-9 * jnp.max(jnp.abs(lam))
        f = jnp.where(lam > -tol, f, jnp.nan)
        fa = jnp.where(ax, f, jnp.inf)
        fo = jnp.sort(jnp.where(~ax, lam, jnp.inf))
        off = jnp.sort(jnp.where(~ax, f, jnp.inf))
        unstable = fo[:2] < -tol
        off2 = jnp.where(unstable, jnp.nan, off[:2])
        return jnp.concatenate([jnp.min(fa)[None], off2])

    def one(d, hA, pA, hB, pB, has, ok):
        mod = statics.with_design(base, "delta0", d)
        a = three(modes.module_modes(mod, hA, pA))
        b = three(modes.module_modes(mod, hB, pB))
        return jnp.where(ok, a, jnp.nan), jnp.where(ok & has, b, jnp.nan)

    fa, fb = jax.jit(jax.vmap(one))(vals, st.extended_height, st.extended_phi, st.other_height,
                                    st.other_phi, st.has_other, st.ok)
    return dict(values=np.degrees(np.asarray(vals)), A=np.asarray(fa), B=np.asarray(fb),
                states=st, ring_crossings=inertia_crossings("ring"))


def inertia_crossings(inertia: str, num: int = 121) -> list[float]:
    """δ0 (degrees, 15°–45°) where the lowest axial and lowest off-axis frequencies of the
    stress-free state cross, for panels of the given inertia rule (`kresling_jax.chain`)."""
    base = kj.module(n=N_SIDES, R0=R0_PAPER)
    vals = jnp.radians(jnp.linspace(15.0, 45.0, num))

    def one(d):
        ch = kj.chain(statics.with_design(base, "delta0", d), inertia=inertia)
        q = modes.axisymmetric_coords(jnp.ones((1,), vals.dtype), d[None])
        return jnp.stack(modes.lowest_frequencies(modes.chain_modes(ch, q)))

    f = np.asarray(jax.jit(jax.vmap(one))(vals))
    return _crossings(np.degrees(np.asarray(vals)), f[:, 0], f[:, 1])


def _crossings(x, f, g):
    d = np.asarray(f) - np.asarray(g)
    out = []
    for i in range(len(x) - 1):
        if np.isfinite(d[i]) and np.isfinite(d[i + 1]) and d[i] * d[i + 1] < 0:
            out.append(x[i] + (x[i + 1] - x[i]) * d[i] / (d[i] - d[i + 1]))
    return out


def modal_rows(md: dict) -> list[Row]:
    c = {cl.key: cl for cl in CLAIMS}
    x, A, B = md["values"], md["A"], md["B"]
    cross = _crossings(x, A[:, 0], A[:, 1])
    ok = bool(cross) and all(v < 28.0 for v in cross)
    ring = md.get("ring_crossings") or []
    reason = "" if ok else (
        "with the paper's thin-disk panels (I_B = m R0²/4 diag(1, 1, 2)) the crossing lies "
        "just above 28°; it moves with the panels' rotary inertia: "
        + (f"{', '.join(f'{v:.1f}°' for v in ring)} for ring panels (m R0²/2)" if ring else
           "no crossing in 15°–45° for ring panels")
        + " (docs/model.md, \"Conventions\")")
    rows = [Row(c["modal_crossover"],
                ", ".join(f"{v:.1f}°" for v in cross) or "no crossing",
                "agrees" if ok else "differs", reason)]
    below = x < 67.0
    comp = []
    for i, name in enumerate(("axial", "off-axis")):
        both = below & np.isfinite(A[:, i]) & np.isfinite(B[:, i])
        comp.append((name, int(np.sum(both)), int(np.sum(A[both, i] > B[both, i]))))
    holds = all(n == k for _, n, k in comp) and comp[0][1] > 0
    text = "; ".join(f"{name}: A > B at {k} of {n} designs" for name, n, k in comp)
    stableB_off = np.isfinite(B[:, 1])
    text += (f" (B's off-axis modes are unstable on the flat state of region II, so compared "
             f"from {x[below & stableB_off].min():.0f}°)" if np.any(below & stableB_off) else "")
    rows.append(Row(c["modal_order"], text, "agrees" if holds else "differs"))
    k = int(np.nanargmin(A[:, 0]))
    split = np.nanmax(np.abs(A[:, 1] - A[:, 2]) / A[:, 1])
    rows.append(Row(c["modal_zero"], f"minimum of the axial A frequency on the grid "
                    f"{A[k, 0]:.3f} at {x[k]:.1f}° (0 at π/2 − π/n = 67.5°, see above)",
                    "agrees" if abs(x[k] - 67.5) < 2.0 * (x[1] - x[0]) else "differs",
                    f"the two lowest off-axis modes are a degenerate pair (relative split "
                    f"{split:.0e}), by the n-fold symmetry"))
    return rows


# --------------------------------------------------------------------------------------------
# Table and figures
# --------------------------------------------------------------------------------------------


def table(rows: list[Row], conventions: dict | None) -> str:
    """The Markdown table, one row per claim."""
    conv = conventions is not None and any(r.convention for r in rows)
    head = ["figure", "claim", "paper (as reported)", "ours", "verdict", "reason"]
    if conv:
        head.insert(4, "closest conventions")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r.claim.figure, r.claim.text, r.claim.paper, r.ours, f"**{r.verdict}**",
                 r.reason]
        if conv:
            cells.insert(4, r.convention or "–")
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines)


def markdown(rows: list[Row], conventions: dict | None, *, quick: bool, wall: float) -> str:
    counts = {v: sum(r.verdict == v for r in rows) for v in ("agrees", "differs", "qualitative")}
    differs = [r for r in rows if r.verdict == "differs"]
    text = [
        "# The paper's claims against this project",
        "",
        "Kidambi & Wang, \"On the Dynamics of Kresling Origami Deployment\": every quantitative "
        "claim, as the paper reports it, next to the value this project computes (generated by "
        "`python docs/paper.py`"
        + (", quick mode: coarse grids" if quick else "") + f", {wall:.0f} s). Designs: n = 8, "
        "R0 = 0.917, r_k = r_c = 1 unless stated; dynamics with the presets of "
        "`kresling_jax.scenes` (docs/model.md, \"The paper's scenes\") and their defaults "
        "(docs/model.md, \"Defaults\", \"Conventions\"); outcome by the energy criterion "
        "(docs/model.md, \"Outcome and basin criterion\").",
        "",
        f"**{counts['agrees']} agree, {counts['differs']} differ, {counts['qualitative']} are "
        f"qualitative** (the paper draws them without a number).",
        "",
        "What does not reproduce:" if differs else "Every quantitative claim reproduces.",
        "",
    ]
    text += [f"- {r.claim.figure}, {r.claim.text}: the paper reports {r.claim.paper}, we get "
             f"{r.ours}." for r in differs]
    text += [""] if differs else []
    if conventions is not None and conventions.get("closest"):
        closest = conventions["closest"]
        cset = ", ".join(f"{k} = {v}" for k, v in (closest.get("conventions") or {}).items())
        text += [f"The column \"closest conventions\" gives the modules deployed under the "
                 f"convention set that matches the paper in the most scenes ({cset}; "
                 f"{closest.get('matches', '?')} matches), from "
                 f"[conventions.md](conventions.md).", ""]
    else:
        text += ["The conventions the paper leaves open (damping rule, inertia, initial "
                 "twist, kick frame) are studied in [conventions.md](conventions.md) where "
                 "that study has been run.", ""]
    text += [table(rows, conventions), "",
             "## Figures", "",
             "In the paper's layout, from the same computations as the table "
             "(`kresling_jax.plotting`):", ""]
    captions = {
        5: "energy landscape of δ0 = 32° over (p3, γ) with the minimum-energy path (a), truss "
           "strains along it (b)",
        6: "energy along the path over δ0 with the stable branches and regions (a), "
           "compaction ratio (b)",
        7: "the same over R0 at δ0 = 53°",
        8: "energy curves E(p3) for δ0 = 20°, 32°, 49°, 53°, 67°, 80°",
        9: "four modules, δ0 = 22°, released from 40 %: module heights and relative twists",
        10: "δ0 = 55°: (a) 22.5 %, (b) 25 %, (c) 22.5 % with the damping halved",
        11: "basin maps of one module over δ0 (a) and over R0 at δ0 = 55° (b)",
        12: "top panel's p1, p2, p3 and Euler angles γ, β, α: (a) kick ω2 = 0.3, (b) 0.4, "
            "(c) one side's vertical trusses at 50 %",
        13: "lowest axial and the two lowest off-axis frequencies on branch A (stress-free "
            "state) and B (other stable state)",
    }
    for k, cap in captions.items():
        text.append(f"- Fig. {k}: {cap}. ![fig{k}](paper/fig{k}.png)")
    return "\n".join(text) + "\n"


def figures(st: dict, dyn: dict, bas: dict, md: dict, res: Resolution) -> dict[int, object]:
    """Figs. 5-13 as Figures (keyed by figure number)."""
    P = plotting
    figs = {}
    m32 = kj.module(n=N_SIDES, R0=R0_PAPER, delta0=math.radians(32.0))
    heights = np.linspace(0.0, 1.6, res.heights_num)
    figs[5] = P.tile_figures([P.plot_landscape(m32, heights=heights),
                              P.plot_strains(kj.energy_path(m32, heights))], dpi=DPI)
    E = statics.energy_map("delta0", st["d_vals"], st["base"], heights)
    figs[6] = P.tile_figures([
        P.plot_energy_vs_design(st["d_vals"], heights, E, st["d_sweep"], "delta0",
                                st["d_bounds"]),
        P.plot_compaction(st["d_vals"], st["d_sweep"], "delta0")], dpi=DPI)
    hr = np.linspace(0.0, 1.8, res.heights_num)
    Er = statics.energy_map("R0", st["r_vals"], st["base53"], hr)
    figs[7] = P.tile_figures([
        P.plot_energy_vs_design(st["r_vals"], hr, Er, st["r_sweep"], "R0", st["r_bounds"]),
        P.plot_compaction(st["r_vals"], st["r_sweep"], "R0")], dpi=DPI)
    figs[8] = P.plot_energy_curves(st["curves"], states=st["curve_states"])
    figs[9] = P.plot_deployment([dyn["fig9"]["run"].solution], ["fig9: δ0 = 22°, 40 %"])
    figs[10] = P.plot_deployment(
        [dyn[k]["run"].solution for k in ("fig10a", "fig10b", "fig10c")],
        ["(a) fig10a: 22.5 %", "(b) fig10b: 25 %", "(c) fig10c: 22.5 %, damping halved"])
    figs[11] = P.tile_figures([
        P.plot_basin_map(bas["delta0"], title="one module, n = 8, R0 = 0.917"),
        P.plot_basin_map(bas["R0"], title="one module, n = 8, δ0 = 55°")], dpi=DPI)
    figs[12] = P.plot_panel_motion(
        [dyn[k]["run"].solution for k in ("fig12a", "fig12b", "fig12c")],
        ["(a) fig12a: ω2 = 0.3", "(b) fig12b: ω2 = 0.4", "(c) fig12c: one side at 50 %"])
    figs[13] = P.plot_modal_branches(md["values"], md["A"], md["B"],
                                     names=["axial", "off-axis 1", "off-axis 2"],
                                     states=md["states"])
    return figs


def build(res: Resolution, out: Path, *, conventions_path: Path | None = None,
          quick: bool = False) -> list[Row]:
    """Compute everything, write ``out/paper.md`` and ``out/paper/fig5.png ... fig13.png``.

    **Returns:** the table's rows (one per claim of `CLAIMS`).
    """
    t0 = time.perf_counter()
    conventions = load_conventions(conventions_path or DOCS / "conventions.json")
    print("statics ...", flush=True)
    st = statics_results(res)
    print("dynamics ...", flush=True)
    dyn = dynamics_results(res)
    print("basins ...", flush=True)
    bas = basin_results(res)
    print("modes ...", flush=True)
    md = modal_results(res)
    saddle55 = float(kj.stable_states(kj.module(delta0=math.radians(55.0))).saddle_height)
    rows = (statics_rows(st) + dynamics_rows(dyn, conventions, saddle55) + basin_rows(bas)
            + modal_rows(md))
    order = {cl.key: i for i, cl in enumerate(CLAIMS)}
    rows.sort(key=lambda r: order[r.claim.key])
    print("figures ...", flush=True)
    for k, fig in figures(st, dyn, bas, md, res).items():
        _io.save_figure(out / "paper" / f"fig{k}.png", fig, dpi=DPI, bbox_inches="tight")
    _io.atomic_write_bytes(out / "paper.md", markdown(
        rows, conventions, quick=quick, wall=time.perf_counter() - t0).encode())
    print(f"wrote {out / 'paper.md'} and {out / 'paper'}/fig5-13.png "
          f"({time.perf_counter() - t0:.0f} s)")
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="coarse grids, for a smoke test")
    ap.add_argument("--out", type=Path, default=DOCS,
                    help="directory for paper.md and paper/ (default docs/)")
    args = ap.parse_args(argv)
    build(QUICK if args.quick else FULL, args.out, quick=args.quick)
    return 0


if __name__ == "__main__":
    sys.exit(main())
