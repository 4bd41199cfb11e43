"""Compare every quantitative claim of Kidambi & Wang, "On the Dynamics of Kresling Origami
Deployment", with this project, and draw the paper's Figs. 5-13.

    python docs/paper.py                # docs/paper.md and docs/paper/fig5.png ... fig13.png
    python docs/paper.py --quick        # coarse grids and short checks (a smoke test)
    python docs/paper.py --out DIR      # write DIR/paper.md and DIR/paper/*.png instead

Every "ours" value is computed here with the package's public API: the statics
(`stability_sweep`, `region_boundaries`, `stable_states`, `energy_map`), the paper's scenes
(`scenes.run_scene` on each preset, outcome by the energy criterion of docs/model.md, "Outcome
and basin criterion"), `basins.basin_map` (at the paper's grid steps, 0.02° in δ0 and 0.01 in
R0) and `modes.module_modes`. The "paper" column holds the values as the paper reports them
(`CLAIMS`). Where ``docs/conventions.json`` exists (the study of the conventions the paper leaves
open, ``benchmarks/conventions.py``), the dynamic rows gain the outcome of the convention set that
matches the paper best, and every dynamic row that differs gets a reason measured for that scene:
the single factors that flip it, panel contact, the integrator alone, its own readings, and
(from ``docs/sensitivity.json``) how far it sits from a stripe boundary.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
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
    Claim("boundary_II_III", "Fig. 6", "boundary of regions II/III in δ0: where the second "
          "stress-free state reaches p3 = 0 (the bifurcation point)",
          "49° three times, 49.5° once"),
    Claim("boundary_III_IV", "Fig. 6", "boundary of regions III/IV in δ0", "67.5°"),
    Claim("merger", "Fig. 6", "the two stable branches meet at p3 = 1, a locally zero-stiffness "
          "point, at δ0 = π/2 − π/n", "δ0 ≈ 67.5°"),
    Claim("delta0_sweep", "Fig. 6", "energy along the path over δ0 = 10°–85°: regions in order",
          "I, II, III, IV"),
    Claim("compaction", "Fig. 6", "compaction ratio η = h_c/h_d of the bistable designs over δ0",
          "drawn (no value stated)"),
    Claim("compact_energy", "Fig. 6", "regions I and IV store a large strain energy in the "
          "compact (flat) state", "large (no value stated)"),
    Claim("energy_curves", "Fig. 7", "energy curves δ0 = 20°, 32°, 49°, 53°, 67°, 80°: regions "
          "(from the reported boundaries) and, at 49°, the caption's \"the configuration at "
          "p3 = 0 is a second global energy minimum\"", "I, II, p3 = 0 a second global minimum, "
          "III, III, IV"),
    Claim("R0_regions", "Fig. 8", "regions over R0 = 0.6–1.8 at δ0 = 53°",
          "III for R0 < 1.02, II for 1.02 < R0 < 1.42, I for R0 > 1.42"),
    Claim("R0_compaction", "Fig. 8", "compaction ratio over R0 at δ0 = 53°",
          "drawn (no value stated)"),
    Claim("fig9", "Fig. 9", "δ0 = 22°, 4 modules compressed to 40 %, released: modules deployed",
          "4 of 4"),
    Claim("fig9_order", "Fig. 9", "the modules deploy \"not necessarily … simultaneous or "
          "sequential\"", "neither"),
    Claim("fig9_overshoot", "Fig. 9", "a small overshoot past the stress-free height",
          "small (no value stated)"),
    Claim("fig10a", "Fig. 10a", "δ0 = 55°, 22.5 %: modules deployed", "4 of 4"),
    Claim("fig10b", "Fig. 10b", "δ0 = 55°, 25 %: modules deployed",
          "3 of 4 (one stays compressed)"),
    Claim("fig10c", "Fig. 10c", "δ0 = 55°, 22.5 %, damping halved: modules deployed",
          "3 of 4 (the first layer snaps back)"),
    Claim("fig10c_after", "Fig. 10c", "the first layer snaps back \"after all modules are "
          "deployed\"", "after all deploy"),
    Claim("basins_striped", "Fig. 11", "basin maps striped: deploy / not alternates with the "
          "compression and with δ0", "striped"),
    Claim("basins_lines", "Fig. 11", "stable-state heights drawn over the maps",
          "red dashed lines"),
    Claim("basins_grid", "Fig. 11", "grid steps of the maps", "0.02° in δ0, 0.01 in R0"),
    Claim("fig12a", "Fig. 12a", "fig10a with a kick ṗ3 = 0.1, ω2 = 0.3 of the top panel: "
          "modules deployed", "4 of 4"),
    Claim("fig12b", "Fig. 12b", "kick ṗ3 = 0.1, ω2 = 0.4: modules deployed",
          "1 of 4 (three stay compressed)"),
    Claim("fig12c", "Fig. 12c", "vertical trusses of one side at 50 %: modules deployed",
          "not all"),
    Claim("offaxis_decay", "Fig. 12 (§4.2)", "off-axis oscillations of the top panel: in 12a "
          "they \"diminish rather quickly\", in 12b they last \"much longer\"; 12a's are "
          "smaller and die out faster than 12b's and 12c's",
          "12a smallest and fastest to decay"),
    Claim("modal_crossover", "Fig. 13", "lowest axial and lowest off-axis frequency of the "
          "stress-free branch A cross", "below δ0 = 28°"),
    Claim("modal_order", "Fig. 13", "branch A (stress-free) above branch B (other state) for "
          "δ0 < 67°", "A above B"),
    Claim("modal_B_II", "Fig. 13", "off-axis frequencies of branch B over region II "
          "(24°–49°)", "drawn as real frequencies"),
    Claim("modal_zero", "Fig. 13", "axial frequency vanishes (zero stiffness)", "at δ0 ≈ 67°"),
    Claim("modal_decoupling", "Fig. 13", "the three lowest modes (one axial, two off-axis) "
          "decouple", "decoupled"),
)
PAPER_DEPLOYED = {name: count for name, (count, _) in PAPER_OUTCOMES.items() if count is not None}
DYNAMIC_SCENES = ("fig9", "fig10a", "fig10b", "fig10c", "fig12a", "fig12b", "fig12c")
ENERGY_CURVE_DEG = (20.0, 32.0, 49.0, 53.0, 67.0, 80.0)


@dataclasses.dataclass(frozen=True)
class Resolution:
    """Grid sizes of one run (full or quick)."""

    delta0_num: int = 151           # 10°..85° sweep
    R0_num: int = 151               # 0.6..1.8 sweep (as many as delta0: one compiled sweep)
    heights_num: int = 121          # energy maps
    modal_num: int = 121            # 20°..80°
    basin_delta0: tuple = (40.0, 70.0, 1501)   # the paper's step, 0.02°
    basin_R0: tuple = (0.6, 1.5, 91)            # the paper's step, 0.01
    basin_compressions: tuple = (0.02, 0.98, 49)
    basin_t1: float = 1000.0
    scene_t1: float | None = None   # None: each preset's own duration
    rtol_check: bool = True         # rerun the kicked scenes at 100x tighter rtol


FULL = Resolution()
QUICK = Resolution(delta0_num=31, R0_num=31, heights_num=41, modal_num=25,
                   basin_delta0=(44.0, 64.0, 11), basin_R0=(0.8, 1.2, 5),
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
    # The second state's height at the paper's II/III values, and the radius that would put
    # h2 = 0 there (closed form in R0): at 49° and 49.5° (R0 = 0.917), at R0 = 1.02 (53°).
    h2_paper = {d: _h2(d, R0_PAPER) for d in (49.0, 49.5)}
    R0_for = {d: _R0_flat(d) for d in (49.0, 49.5, 53.0)}
    h2_R0_paper = _h2(53.0, 1.02)
    d_for_R0_paper = math.degrees(brentq(lambda d: 1.0 + 2 * 1.02**2 * (
        math.cos(math.pi - 2 * math.pi / N_SIDES - d) - math.cos(d)), math.radians(40.0),
        math.radians(60.0), xtol=1e-14))
    # The flat state's well near the paper's II/I value of the R0 study.
    r_flat_well = {r: kj.stable_states(statics.with_design(base53, "R0", r))
                   for r in (1.42, 1.45)}
    merger = math.pi / 2 - math.pi / N_SIDES
    near = [kj.stable_states(kj.module(n=N_SIDES, R0=R0_PAPER, delta0=merger + s))
            for s in (-math.radians(0.2), math.radians(0.2))]
    m_merge = kj.module(n=N_SIDES, R0=R0_PAPER, delta0=merger)
    axial_merge, _ = modes.lowest_frequencies(modes.module_modes(m_merge, 1.0, merger))
    m_ref = kj.module(n=N_SIDES, R0=R0_PAPER, delta0=math.radians(55.0))
    axial_ref, _ = modes.lowest_frequencies(modes.module_modes(m_ref, 1.0, m_ref.delta0))
    return dict(base=base, d_vals=d_vals, d_sweep=d_sweep, d_bounds=d_bounds, base53=base53,
                r_vals=r_vals, r_sweep=r_sweep, r_bounds=r_bounds, curves=curves,
                curve_states=curve_states, d_flat=d_flat, h2_paper=h2_paper, R0_for=R0_for,
                h2_R0_paper=h2_R0_paper, d_for_R0_paper=d_for_R0_paper,
                r_flat_well=r_flat_well, merger=merger, near_merger=near,
                axial_merge=float(axial_merge), axial_ref=float(axial_ref))


def _h2(delta0_deg: float, R0: float) -> float:
    """Height of the second stress-free state (closed form; 0 where it does not exist)."""
    d = math.radians(delta0_deg)
    phi2 = math.pi - 2 * math.pi / N_SIDES - d
    return math.sqrt(max(1.0 + 2 * R0**2 * (math.cos(phi2) - math.cos(d)), 0.0))


def _R0_flat(delta0_deg: float) -> float:
    """The radius at which the second stress-free state stands at p3 = 0 (h2 = 0)."""
    d = math.radians(delta0_deg)
    phi2 = math.pi - 2 * math.pi / N_SIDES - d
    return 1.0 / math.sqrt(2.0 * (math.cos(d) - math.cos(phi2)))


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
        c["boundary_II_III"], f"{d23:.2f}° (bracket {_deg(w23):.0e}°; h2 = 0 at {flat:.3f}°)",
        "agrees" if abs(d23 - 49.0) <= 0.5 else "differs",
        f"The paper contradicts itself: 49° three times (\"δ0 = 49° represents a bifurcation "
        f"point\"; \"region (III), where 49° < δ0 < 67.5°\"; Fig. 7's caption: at 49° \"the "
        f"configuration at p3 = 0 is a second global energy minimum\") and 49.5° once "
        f"(\"24° < δ0 < 49.5°\"). Ours, {abs(d23 - 49.0):.2f}° from 49°, is where the "
        f"closed-form second stress-free state reaches p3 = 0 (the bifurcation point the "
        f"paper names: below it the other minimum is the strained flat state, II; above it a "
        f"zero-energy state at h2 > 0, III). At 49° that state stands at h2 = "
        f"{st['h2_paper'][49.0]:.3f}, at 49.5° at h2 = {st['h2_paper'][49.5]:.3f}; h2 = 0 "
        f"would need R0 = {st['R0_for'][49.0]:.3f} at 49° and {st['R0_for'][49.5]:.3f} at "
        f"49.5° instead of 0.917."))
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
    # Strain energy of the compact (flat) state by region.
    e0 = np.asarray(st["d_sweep"].flat_energy)
    by = {name: e0[reg == k + 1] for k, name in enumerate(statics.REGION_NAMES)}
    rng = {k: (float(v.min()), float(v.max()), float(np.median(v))) for k, v in by.items()
           if v.size}
    # "Large": the median of I and of IV against the larger median of II and III.
    mid = max(rng[k][2] for k in ("II", "III") if k in rng)
    ratio = min(rng[k][2] for k in ("I", "IV") if k in rng) / mid
    big = all(k in rng for k in ("I", "IV")) and ratio >= 3.0
    rows.append(Row(c["compact_energy"], "E(0) on the δ0 grid (min–max, median): " + "; ".join(
        f"{k} {a:.3g}–{b:.3g} ({m:.3g})" for k, (a, b, m) in rng.items()),
        "agrees" if big else "differs",
        f"the medians of I and IV are at least {ratio:.1f} times the larger median of II and "
        f"III; E(0) is continuous across the I/II boundary, so the designs of II next to it "
        f"store as much as those of I" if big else
        f"the medians of I and IV are only {ratio:.1f} times the larger median of II and III"))
    rb = st["r_bounds"]
    r_bounds = {(statics.REGION_NAMES[int(a) - 1], statics.REGION_NAMES[int(b) - 1]): float(v)
                for v, a, b in zip(np.asarray(rb.value), np.asarray(rb.from_region),
                                   np.asarray(rb.to_region))}
    r32, r21 = r_bounds.get(("III", "II"), float("nan")), r_bounds.get(("II", "I"),
                                                                        float("nan"))
    ok = abs(r32 - 1.02) <= 0.005 and abs(r21 - 1.42) <= 0.005
    w142, w145 = st["r_flat_well"][1.42], st["r_flat_well"][1.45]
    rows.append(Row(
        c["R0_regions"], f"III for R0 < {r32:.3f}, II for {r32:.3f} < R0 < {r21:.3f}, I for "
        f"R0 > {r21:.3f}", "agrees" if ok else "differs",
        "" if ok else
        f"III/II differs by {r32 - 1.02:+.3f}: ours is h2 = 0 in closed form (R0 = "
        f"{st['R0_for'][53.0]:.4f} at 53°); at the paper's 1.02 our second state still stands "
        f"at h2 = {st['h2_R0_paper']:.3f} (h2 = 0 at R0 = 1.02 needs δ0 = "
        f"{st['d_for_R0_paper']:.2f}°). The paper's 49.5° of the δ0 study sits at h2 = "
        f"{st['h2_paper'][49.5]:.3f}: both of its values lie where our second state is "
        f"0.19–0.20 high. II/I differs by {r21 - 1.42:+.3f}: ours is where the flat state stops "
        f"being a minimum (d²E/dp3² = 0 at p3 = 0); its well is "
        f"{float(w142.barrier_deploy):.1e} deep at R0 = 1.42 "
        f"({100 * float(w142.barrier_deploy) / float(w142.saddle_energy):.1f} % of its saddle "
        f"energy, saddle at p3 = {float(w142.saddle_height):.2f}) and "
        f"{float(w145.barrier_deploy):.1e} at 1.45, a well too shallow to see on a drawn "
        f"curve."))
    r = np.asarray(st["r_vals"])
    eta_r = np.asarray(st["r_sweep"].compaction_ratio)
    reg_r = np.asarray(st["r_sweep"].region)
    iii = np.nonzero(reg_r == 3)[0]
    rows.append(Row(c["R0_compaction"],
                    f"η = h_o falls through III from {eta_r[iii[0]]:.2f} at R0 = "
                    f"{r[iii[0]]:.2f} to {eta_r[iii[-1]]:.2f} at {r[iii[-1]]:.2f}, is 0 in II "
                    f"(flat other state) and undefined in I" if iii.size else "see Fig. 8",
                    "qualitative"))
    ours = [statics.REGION_NAMES[int(s.region) - 1] for s in st["curve_states"]]
    k49 = ENERGY_CURVE_DEG.index(49.0)
    s49 = st["curve_states"][k49]
    paper = ["I", "II", None, "III", "III", "IV"]
    diff = [f"{ENERGY_CURVE_DEG[i]:.0f}°" for i in range(len(ours))
            if paper[i] is not None and ours[i] != paper[i]]
    e49, h49 = float(s49.flat_energy), float(s49.other_height)
    near = abs(d23 - 49.0) <= 0.5
    text = ", ".join(ours[:k49] + [f"{ours[k49]} (second minimum at p3 = {h49:.3f}, the flat "
                                   f"state {e49:.1e} above it)"] + ours[k49 + 1:])
    rows.append(Row(
        c["energy_curves"], text, "agrees" if not diff and near else "differs",
        f"regions of {', '.join(diff)} differ" if diff else
        f"at 49°, {49.0 - d23:.2f}° past our bifurcation point ({d23:.2f}°), the flat state "
        f"lies {e49:.1e} above the global minimum ({100 * e49 / float(s49.saddle_energy):.1f} % "
        f"of the barrier {float(s49.saddle_energy):.1e}): flat to the eye, as the caption says; "
        f"the paper's one 49.5° would make 49° region II, against its caption"))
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


def dynamics_results(res: Resolution, conventions: dict | None = None) -> dict:
    """Every dynamic preset's run, outcome and (for the kicked or damaged scenes, if
    `res.rtol_check`) the outcome at 100× tighter rtol; and fig10c under the convention
    study's closest set (for when its first layer snaps back)."""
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
    closest = ((conventions or {}).get("closest") or {}).get("conventions")
    if closest:
        study = _conventions_study()
        sc = study.build_scene("fig10c", closest)
        model = closest.get("model", "axial")
        y0 = study.initial_state_for(sc, closest, model)
        solver, rtol, atol, control = study.SOLVER_SETTINGS[closest["solver"]]
        sol = kj.simulate(sc.chain, jnp.asarray(y0), float(sc.t1), model=model, ts=sc.ts,
                          solver=solver, rtol=rtol, atol=atol, max_steps=65536,
                          settle_tol=sc.settle_tol, step_control=control)
        out["fig10c_closest"] = dict(solution=sol, conventions=closest)
    return out


def _conventions_study():
    """benchmarks/conventions.py as a module (its scene builder and settings)."""
    path = DOCS.parent / "benchmarks" / "conventions.py"
    spec = importlib.util.spec_from_file_location("conventions_study", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def load_json(path: Path) -> dict | None:
    """A JSON results file (``docs/conventions.json``, ``docs/sensitivity.json``), or None if
    absent."""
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


def snap_back_timing(sol, saddle: float) -> tuple[float, float]:
    """(first time every module stands above the saddle height, last time module 1 falls
    below it); NaN where that never happens."""
    ts, h = np.asarray(sol.ts), np.asarray(sol.module_heights)
    n = min(ts.size, h.shape[0])
    ts, h = ts[:n], h[:n]
    up = np.all(h > saddle, axis=1)
    t_all = float(ts[np.argmax(up)]) if up.any() else float("nan")
    down = np.nonzero((h[:-1, 0] > saddle) & (h[1:, 0] <= saddle))[0]
    t_back = float(ts[down[-1] + 1]) if down.size else float("nan")
    return t_all, t_back


def deploy_times(sol, level: float = 0.95) -> np.ndarray:
    """First time each module's height reaches `level` (NaN if never)."""
    ts, h = np.asarray(sol.ts), np.asarray(sol.module_heights)
    n = min(ts.size, h.shape[0])
    hit = h[:n] >= level
    return np.where(hit.any(0), ts[:n][np.argmax(hit, 0)], np.nan)


def off_axis_decay(ts, amplitude) -> tuple[float, float]:
    """Peak of an off-axis amplitude and its decay rate: the slope of ``−log`` of its envelope
    (the running maximum from the end) while the envelope falls from 50 % to 5 % of the peak
    (NaN if it never falls that far)."""
    ts, a = np.asarray(ts), np.abs(np.asarray(amplitude))
    env = np.maximum.accumulate(a[::-1])[::-1]
    peak = float(env[0])
    k = int(np.argmax(a))
    sel = (np.arange(ts.size) >= k) & (env <= 0.5 * peak) & (env >= 0.05 * peak)
    if np.sum(sel) < 3:
        return peak, float("nan")
    return peak, float(-np.polyfit(ts[sel], np.log(env[sel]), 1)[0])


def top_tilt(sol) -> tuple[np.ndarray, np.ndarray]:
    """Saved times and the top panel's tilt sqrt(β² + α²) (radians)."""
    ts, e = np.asarray(sol.ts), np.asarray(sol.euler)
    n = min(ts.size, e.shape[0])
    return ts[:n], np.hypot(e[:n, -1, 1], e[:n, -1, 2])


def study_index(conventions: dict | None) -> tuple[dict, dict]:
    """The convention study's runs by (scene, conventions) and its default set."""
    if not conventions:
        return {}, {}
    default = (conventions.get("default") or {}).get("conventions") or {}
    idx = {(r["scene"], tuple(sorted(r["conventions"].items()))): r
           for r in conventions.get("runs", [])}
    return idx, default


def _study_run(idx, default, scene, **change):
    keys = _scene_keys(idx, scene)
    if any(k not in keys for k in change):
        return None
    conv = {k: change.get(k, default.get(k)) for k in keys}
    return idx.get((scene, tuple(sorted(conv.items()))))


def _scene_keys(idx, scene) -> list[str]:
    for s, conv in idx:
        if s == scene:
            return [k for k, _ in conv]
    return []


def single_factor_flips(conventions: dict | None, scene: str) -> tuple[list, int]:
    """Runs of `scene` that differ from the default set in one factor and match the paper:
    ``[(factor, level, deployed)]``, and how many one-factor neighbours were run."""
    idx, default = study_index(conventions)
    want = PAPER_OUTCOMES[scene][0]
    base = {k: default.get(k) for k in _scene_keys(idx, scene)}
    flips, tried = [], 0
    for (s, conv), r in idx.items():
        if s != scene:
            continue
        diff = [(k, v) for k, v in conv if base.get(k) != v]
        if len(diff) != 1:
            continue
        tried += 1
        d = r["deployed"]
        if d is not None and (d < 4 if want is None else d == want):
            flips.append((*diff[0], d))
    return sorted(flips), tried


def _sensitivity_text(sens: dict | None, name: str) -> str:
    """Distance of a scene to the nearest cell with another count on docs/sensitivity.py's
    maps."""
    if not sens:
        return ""
    for group, axis in (("damping", "damping scale"), ("kick", "ω2")):
        pt = (sens.get(group) or {}).get("points", {}).get(name)
        if pt is None:
            continue

        def fmt(d):
            parts = [f"{v:.3g} {way}" for way, v in (("below", d["down"]), ("above", d["up"]))
                     if v is not None]
            return " and ".join(parts) or "none on the grid"

        return (f"on the {group} map (presets' chain, {pt['label']} deployed there) the nearest "
                f"cell with another count lies {fmt(pt['other_label_along_param'])} in {axis}, "
                f"{fmt(pt['other_label_along_compression'])} in compression")
    return "no sensitivity map covers this scene"


def _count(r) -> str:
    return "–" if r is None else ("?" if r["deployed"] is None else str(r["deployed"]))


def dynamic_reason(name: str, conventions: dict | None, sens: dict | None, e: dict) -> str:
    """Why the scene differs under the defaults, measured for that scene: the single factors
    that flip it, panel contact (on in every preset, absent from the paper), the integrator
    alone, the scene's own readings, and its distance from a stripe boundary."""
    idx, default = study_index(conventions)
    parts = []
    if idx:
        def at(**change):
            return _count(_study_run(idx, default, name, **change))

        flips, tried = single_factor_flips(conventions, name)
        parts.append(("single factors that reproduce it from the defaults: "
                      + ", ".join(f"{k} = {v} ({d})" for k, v, d in flips)) if flips else
                     f"none of the {tried} one-factor changes of the defaults reproduces it")
        parts.append(f"panel contact (on in every preset, absent from the paper) off: "
                     f"{at(contact='off')}")
        parts.append(f"the integrator alone: ode45 route {at(solver='ode45')}, with ode45's "
                     f"step control {at(solver='ode45_max')}")
        if name in ("fig12a", "fig12b"):
            parts.append(f"kick in the paper's body frame {at(kick_frame='paper_body')}, from "
                         f"the compressed stable state {at(compression='stable')}")
        if name == "fig12c":
            parts.append(f"the preset weakens trusses 0 and 1 of every module, which lie on a "
                         f"helix; the pair nearest one azimuth in every module "
                         f"{at(defect='side')}, the bottom module's pair {at(defect='bottom')}, "
                         f"the top module's {at(defect='top')}")
        if name in AXIAL_ROWS:
            parts.append(f"full 6-DOF model {at(model='full')}")
    closest = ((conventions or {}).get("closest") or {}).get("conventions") or {}
    for r in ((conventions or {}).get("timing") or {}).get("reruns") or []:
        if r["scene"] == name and all(closest.get(k) == v for k, v in r["conventions"].items()):
            a, b = r["first"].count("deployed"), r["again"].count("deployed")
            if a != b:
                parts.append(f"the closest set's {a} is fragile: the same run in another batch "
                             f"(other round-off only) gives {b}")
    if "outcome_tight" in e:
        same = tuple(e["outcome_tight"]) == tuple(e["outcome"])
        parts.append("rtol = 1e-10: " + ("the same count" if same else
                     f"{sum(o == 'deployed' for o in e['outcome_tight'])} deployed"))
    parts.append(_sensitivity_text(sens, name))
    return "; ".join(p for p in parts if p)


AXIAL_ROWS = ("fig9", "fig10a", "fig10b", "fig10c")


def dynamics_rows(dyn: dict, conventions: dict | None, saddle55: float,
                  sens: dict | None = None) -> list[Row]:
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
        reason = ""
        if verdict == "differs":
            reason = dynamic_reason(name, conventions, sens, e)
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
        rows.append(Row(c[name], text, verdict, reason, conv))
    rows += extra_dynamic_rows(dyn, saddle55)
    return rows


def extra_dynamic_rows(dyn: dict, saddle55: float) -> list[Row]:
    """The order and overshoot of Fig. 9, the timing of Fig. 10c's snap-back, and the decay of
    Fig. 12's off-axis oscillations."""
    c = {cl.key: cl for cl in CLAIMS}
    rows = []
    sol9 = dyn["fig9"]["run"].solution
    t = deploy_times(sol9)
    spread = float(np.nanmax(t) - np.nanmin(t))
    order = [int(k) + 1 for k in np.argsort(t)]
    simultaneous = spread < 0.1 * float(np.nanmean(t))
    sequential = order in (sorted(order), sorted(order, reverse=True))
    rows.append(Row(c["fig9_order"], "modules reach 95 % of their height at t = "
                    + ", ".join(f"{x:.1f}" for x in t) + f" (bottom first; order "
                    f"{', '.join(map(str, order))}, spread {spread:.1f})",
                    "agrees" if not (simultaneous or sequential) else "differs",
                    "" if not (simultaneous or sequential) else
                    (f"all within 10 % of the mean time (spread {spread:.1f})" if simultaneous
                     else f"they deploy in order along the chain ({', '.join(map(str, order))})")))
    peak = np.max(np.asarray(sol9.module_heights), axis=0) - 1.0
    small = 0.0 < float(np.max(peak)) < 0.1
    rows.append(Row(c["fig9_overshoot"], "peak height above 1: " + ", ".join(
        f"{x:.3f}" for x in peak) + " (bottom first)", "agrees" if small else "differs",
        "" if small else f"largest overshoot {float(np.max(peak)):.3f}"))
    t_all, t_back = snap_back_timing(dyn["fig10c"]["run"].solution, saddle55)
    text = (f"presets: no snap-back (every module above the saddle h_s = {saddle55:.3f} from "
            f"t = {t_all:.1f} on)" if math.isnan(t_back) else
            f"presets: module 1 falls back at t = {t_back:.1f}, all four above h_s from "
            f"t = {t_all:.1f}")
    verdict, reason = ("differs", "") if math.isnan(t_back) else (
        ("agrees", "") if t_back > t_all else
        ("differs", f"module 1 falls back at t = {t_back:.1f}, before all four stood above "
                    f"h_s = {saddle55:.3f} (t = {t_all:.1f})"))
    cl = dyn.get("fig10c_closest")
    if cl is not None:
        ca, cb = snap_back_timing(cl["solution"], saddle55)
        text += (f"; closest conventions: module 1 falls back at t = {cb:.1f}, all four above "
                 f"h_s from t = {ca:.1f}" if not math.isnan(cb) else
                 "; closest conventions: no snap-back")
        if math.isnan(t_back):
            reason = (f"under the presets no module falls back (all four above h_s = "
                      f"{saddle55:.3f} from t = {t_all:.0f}); under the closest conventions "
                      + (f"module 1 falls back at t = {cb:.0f}, {cb - ca:.0f} after all four "
                         f"stood above h_s, as the paper says" if not math.isnan(cb) and cb > ca
                         else "the timing differs too"))
    rows.append(Row(c["fig10c_after"], text, verdict, reason))
    amp = {}
    for name in ("fig12a", "fig12b", "fig12c"):
        ts, tilt = top_tilt(dyn[name]["run"].solution)
        amp[name] = off_axis_decay(ts, tilt)
    a, b, cc = amp["fig12a"], amp["fig12b"], amp["fig12c"]
    smaller = a[0] < b[0] and a[0] < cc[0]
    faster = all(np.isfinite([a[1], b[1], cc[1]])) and a[1] > b[1] and a[1] > cc[1]
    rows.append(Row(
        c["offaxis_decay"], "top-panel tilt: peak (deg) and decay rate of its envelope: "
        + "; ".join(f"{k[-1]} {math.degrees(p):.2f}°, {r:.3g}" for k, (p, r) in amp.items()),
        "agrees" if smaller and faster else "differs",
        "" if smaller and faster else
        (f"12a's peak tilt {math.degrees(a[0]):.1f}° is not the smallest (12b "
         f"{math.degrees(b[0]):.1f}°, 12c {math.degrees(cc[0]):.1f}°)" if not smaller else
         f"12a's envelope decays at {a[1]:.3g}, not faster than 12b's {b[1]:.3g} and 12c's "
         f"{cc[1]:.3g}")
        + f"; these are our runs, whose outcomes differ from the paper's (12a: "
          f"{sum(o == 'deployed' for o in dyn['fig12a']['outcome'])} deployed, not "
          f"{PAPER_DEPLOYED['fig12a']})"))
    return rows


# --------------------------------------------------------------------------------------------
# Basins (Fig. 11)
# --------------------------------------------------------------------------------------------


def basin_results(res: Resolution) -> dict:
    """One-module basin maps over δ0 (R0 = 0.917) and over R0 at δ0 = 53° (the design of the
    paper's R0 study) and at 55° (that of its chain scenes)."""
    comps = np.linspace(*res.basin_compressions)
    d0, d1, dk = res.basin_delta0
    horizon = basins.Integrator(t1=res.basin_t1)
    bm_d = basins.basin_map("delta0", np.radians(np.linspace(d0, d1, dk)), comps,
                            integrator=horizon)
    r0, r1, rk = res.basin_R0
    out = dict(delta0=bm_d)
    for deg in (53, 55):
        out[f"R0_{deg}"] = basins.basin_map("R0", np.linspace(r0, r1, rk), comps,
                                            integrator=horizon,
                                            base=kj.module(delta0=math.radians(float(deg))))
    return out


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


def basin_rows(bas: dict, res: Resolution) -> list[Row]:
    c = {cl.key: cl for cl in CLAIMS}
    bm = bas["delta0"]
    lab = bm.labels_2d()
    along_c, along_d = stripes(lab)
    undecided = float(np.mean(lab < 0))
    r53, r55 = (stripes(bas[k].labels_2d()) for k in ("R0_53", "R0_55"))
    ours = (f"δ0 map: up to {along_c} alternations along the compression at fixed δ0, "
            f"{along_d} along δ0 at fixed compression ({100 * undecided:.1f} % undecided); "
            f"R0 maps: {r53[0]} and {r53[1]} at δ0 = 53°, {r55[0]} and {r55[1]} at 55°")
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
    d0, d1, dk = res.basin_delta0
    r0, r1, rk = res.basin_R0
    step_d, step_r = (d1 - d0) / (dk - 1), (r1 - r0) / (rk - 1)
    c0, c1, ck = res.basin_compressions
    step_c = (c1 - c0) / (ck - 1)
    fine = step_d <= 0.02 + 1e-9 and step_r <= 0.01 + 1e-9
    cells = sum(int(bas[k].num_cells) for k in ("delta0", "R0_53", "R0_55"))
    wall = sum(float(bas[k].wall_time_s) for k in ("delta0", "R0_53", "R0_55"))
    rows.append(Row(c["basins_grid"], f"{step_d:.2f}° in δ0 ({d0:.0f}°–{d1:.0f}°), {step_r:.2f} "
                    f"in R0 ({r0:.1f}–{r1:.1f}), compression step {step_c:.2f}; "
                    f"{cells} cells in {wall:.0f} s", "agrees" if fine else "differs",
                    "" if fine else "coarser than the paper's grid (quick mode)"))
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

    def mixing(d, h, p, lam_B_h, lam_B_p):
        # Largest share of a mode's kinetic energy outside its own group (axial: p3, γ;
        # off-axis: p1, p2, β, α), over every mode of the stress-free state; and the least
        # off-axis eigenvalue of the other state.
        mod = statics.with_design(base, "delta0", d)
        w = modes.module_modes(mod, h, p).axial_weight
        mB = modes.module_modes(mod, lam_B_h, lam_B_p)
        return (jnp.max(jnp.minimum(w, 1.0 - w)),
                jnp.min(jnp.where(mB.is_axial, jnp.inf, mB.eigenvalues)))

    mix, lamB = jax.jit(jax.vmap(mixing))(vals, st.extended_height, st.extended_phi,
                                          st.other_height, st.other_phi)
    return dict(values=np.degrees(np.asarray(vals)), A=np.asarray(fa), B=np.asarray(fb),
                states=st, ring_crossings=inertia_crossings("ring"), mixing=np.asarray(mix),
                lam_B_off=np.asarray(lamB))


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
    reg = np.asarray(md["states"].region)
    ii = reg == 2
    lam = md["lam_B_off"]
    unstable = ii & (lam < 0)
    rows.append(Row(
        c["modal_B_II"], f"unstable (no real frequency) at {int(np.sum(unstable))} of "
        f"{int(np.sum(ii))} region II designs ({x[ii].min():.1f}°–{x[ii].max():.1f}° on the "
        f"grid); least off-axis eigenvalue {float(np.min(lam[ii])):.3g} to "
        f"{float(np.max(lam[ii])):.3g}" if ii.any() else "no region II design on the grid",
        "differs" if unstable.any() else "agrees",
        f"a qualitative difference: the flat state of region II is stable along the path but "
        f"tilts in the bare truss model (a negative off-axis eigenvalue of the Hessian at "
        f"{int(np.sum(unstable))} of {int(np.sum(ii))} designs, docs/model.md, \"Modal "
        f"analysis\"), so branch B has no off-axis frequency there; the paper's figure draws "
        f"one" if unstable.any() else ""))
    k = int(np.nanargmin(A[:, 0]))
    split = np.nanmax(np.abs(A[:, 1] - A[:, 2]) / A[:, 1])
    rows.append(Row(c["modal_zero"], f"minimum of the axial A frequency on the grid "
                    f"{A[k, 0]:.3f} at {x[k]:.1f}° (0 at π/2 − π/n = 67.5°, see above)",
                    "agrees" if abs(x[k] - 67.5) < 2.0 * (x[1] - x[0]) else "differs",
                    f"the two lowest off-axis modes are a degenerate pair (relative split "
                    f"{split:.0e}), by the n-fold symmetry"))
    mix = float(np.nanmax(md["mixing"]))
    rows.append(Row(c["modal_decoupling"], f"largest share of a mode's kinetic energy outside "
                    f"its group (axial p3, γ / off-axis p1, p2, β, α), every mode of branch A "
                    f"over the grid: {mix:.0e}", "agrees" if mix < 1e-8 else "differs",
                    "" if mix < 1e-8 else "the modes mix"))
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
        missed = closest.get("misses") or []
        text += [f"The column \"closest conventions\" gives the modules deployed under the "
                 f"convention set that matches the paper in the most scenes ({cset}; "
                 f"{closest.get('matches', '?')} of {len(closest.get('deployed') or {})}"
                 + (f"; it gets {', '.join(missed)} wrong, so it is no reading under which "
                    f"the paper reproduces" if missed else "")
                 + "), from [conventions.md](conventions.md). Each \"differs\" row of a "
                 "dynamic scene gives its own measured reason: the single factors that flip "
                 "it from the defaults, panel contact, the integrator alone, the scene's own "
                 "readings, and how far it sits from a stripe boundary of the sensitivity "
                 "maps ([sensitivity.json](sensitivity.json)).", ""]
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
        7: "energy curves E(p3) for δ0 = 20°, 32°, 49°, 53°, 67°, 80°",
        8: "energy along the path over R0 at δ0 = 53° with the stable branches and regions "
           "(a), compaction ratio (b)",
        9: "four modules, δ0 = 22°, released from 40 %: module heights and relative twists",
        10: "δ0 = 55°: (a) 22.5 %, (b) 25 %, (c) 22.5 % with the damping halved",
        11: "basin maps of one module at the paper's steps (0.02° in δ0, 0.01 in R0): over "
            "δ0 at R0 = 0.917 (a), over R0 at δ0 = 53° (b, the design of the paper's R0 study) "
            "and at 55° (c, that of its chain scenes)",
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
    figs[7] = P.plot_energy_curves(st["curves"], states=st["curve_states"])
    figs[8] = P.tile_figures([
        P.plot_energy_vs_design(st["r_vals"], hr, Er, st["r_sweep"], "R0", st["r_bounds"]),
        P.plot_compaction(st["r_vals"], st["r_sweep"], "R0")], dpi=DPI)
    figs[9] = P.plot_deployment([dyn["fig9"]["run"].solution], ["fig9: δ0 = 22°, 40 %"])
    figs[10] = P.plot_deployment(
        [dyn[k]["run"].solution for k in ("fig10a", "fig10b", "fig10c")],
        ["(a) fig10a: 22.5 %", "(b) fig10b: 25 %", "(c) fig10c: 22.5 %, damping halved"])
    figs[11] = P.tile_figures([
        P.plot_basin_map(bas["delta0"], title="one module, n = 8, R0 = 0.917"),
        P.plot_basin_map(bas["R0_53"], title="one module, n = 8, δ0 = 53°"),
        P.plot_basin_map(bas["R0_55"], title="one module, n = 8, δ0 = 55°")], dpi=DPI)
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
    conventions = load_json(conventions_path or DOCS / "conventions.json")
    sens = load_json(DOCS / "sensitivity.json")
    print("statics ...", flush=True)
    st = statics_results(res)
    print("dynamics ...", flush=True)
    dyn = dynamics_results(res, conventions)
    print("basins ...", flush=True)
    bas = basin_results(res)
    print("modes ...", flush=True)
    md = modal_results(res)
    saddle55 = float(kj.stable_states(kj.module(delta0=math.radians(55.0))).saddle_height)
    rows = (statics_rows(st) + dynamics_rows(dyn, conventions, saddle55, sens)
            + basin_rows(bas, res) + modal_rows(md))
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
