# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 09 · Conventions the paper leaves open
#
# The paper states its model but leaves several choices to the reader: the chirality of the
# modules in a stack, what "critically damped" is measured on, the initial state of a compressed
# chain, whether panels may pass through each other, the panels' inertia, in which frame the
# kick `ω2` of Fig. 12 is given and which panel is "the last", and how accurately `ode45`
# integrates. `benchmarks/conventions.py` runs the paper's chain scenes (Figs. 9, 10a–c, 12a–c)
# under every combination of these readings and writes `docs/conventions.md` and
# `docs/conventions.json`; this notebook explains that table (`docs/model.md`, "Conventions";
# outcomes by the energy criterion of `docs/model.md`, "Outcome and basin criterion").
#
# The paper's outcomes (modules deployed of four): Fig. 9: 4; Fig. 10a: 4; Fig. 10b: 3 (one
# stays compressed); Fig. 10c: 3 (the first layer snaps back); Fig. 12a: 4; Fig. 12b: 1;
# Fig. 12c: not all.

# %%
import jax

jax.config.update("jax_enable_x64", True)

import io
import json
import math
import os
from pathlib import Path

import numpy as np
from IPython.display import Image, Markdown, display
from matplotlib.figure import Figure

import kresling_jax as kj
from kresling_jax import scenes

QUICK = os.environ.get("KRESLING_QUICK", "0") == "1"  # small grids and short runs (CI)


def show(fig, dpi=90):
    """Display a matplotlib Figure (the package never touches pyplot)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    display(Image(buf.getvalue()))


print("QUICK =", QUICK, "| JAX", jax.__version__, "on", jax.devices()[0].platform)

# %% [markdown]
# ## The readings of "critically damped"
#
# The paper damps each module "critically" with only its vertical trusses holding it. Four
# readings (`kresling_jax.geometry`, `DAMPING_RULES`): `critical` (the inclined vertical trusses,
# twist held: `ζ = a0/√n`, the default), `upright` (the trusses taken as vertical: `ζ = 1/√n`),
# and two that keep all `2n` trusses with the twist free. There the stiffness and the Rayleigh
# damping matrices of the axisymmetric motion `(h, φ)` are proportional (`C = 2ζK` for
# `r_c = r_k`), so each of the two modes is critically damped at `ζ = 1/ω_i`: `axial_mode` (the
# truss-stretching mode, the one that becomes the `critical` mode as the twist is held) and
# `folding_mode` (the slow folding motion, near a mechanism in the bistable range). They differ
# by more than a factor of twenty:

# %%
for d in (22.0, 55.0):
    mod = kj.module(delta0=math.radians(d))
    row = {r: float(kj.chain(mod, damping_rule=r).zeta[0])
           for r in ("critical", "upright", "axial_mode", "folding_mode")}
    w_fold, w_ax = (float(w[0]) for w in kj.chain(mod).axisymmetric_frequencies)
    print(f"δ0 = {d:4.1f}°: " + ", ".join(f"{k} ζ = {v:.3f}" for k, v in row.items())
          + f"   (ω_fold = {w_fold:.3f}, ω_axial = {w_ax:.3f})")

# %% [markdown]
# ## The initial state of a compressed chain
#
# "Each module compressed to 22.5 %" can mean each module at that height at its minimum-energy
# twist (`min_energy`, the default), at its stress-free twist (`stress_free`), or the chain as a
# press would leave it: the top panel at `N × 22.5 %` and every inner panel in equilibrium
# (`constrained_free`, top twist free; `constrained_held`, top twist held at its stress-free
# value). At 22.5 % the path energy `E(h)` of a `δ0 = 55°` module is concave, so the uniform
# state is an unstable equilibrium under the height constraint and the chain localises:

# %%
mod = kj.module(delta0=math.radians(55.0))
E2 = jax.jit(jax.vmap(jax.grad(jax.grad(lambda h: kj.energy.module_energy(
    mod, h, kj.min_energy_twist(mod, h)[0])))))  # one compiled program (eager: op by op)
hs = np.linspace(0.05, 1.0, 40 if QUICK else 96)
fig = Figure(figsize=(10, 3.4))
ax1, ax2 = fig.subplots(1, 2)
ax1.plot(hs, np.asarray(E2(hs)))
ax1.axhline(0, color="k", lw=0.6)
ax1.axvline(0.225, ls="--", color="C3", label="22.5 %")
ax1.axvline(0.25, ls=":", color="C3", label="25 %")
ax1.set(xlabel="module height h", ylabel="E''(h) along the path", title="δ0 = 55°")
ax1.legend()
NM = 2 if QUICK else 4  # modules of the pressed chain
same, alternating = (1,) * NM, (1, -1) * (NM // 2)
for k, (chis, rule) in enumerate([(same, "constrained_free"), (same, "constrained_held"),
                                  (alternating, "constrained_held")]):
    ch = kj.chain([kj.module(delta0=mod.delta0, chirality=c) for c in chis],
                  contact_stiffness=100.0, thickness=0.02)
    eq = scenes.constrained_equilibrium(ch, np.full(NM, 0.225), hold_twist=rule.endswith("held"))
    h = np.diff(np.asarray(eq.coords[:, 2]), prepend=0.0)
    label = f"{rule}, {'same' if chis[1] == 1 else 'alternating'}"
    ax2.bar(np.arange(1, NM + 1) + 0.27 * (k - 1), h, width=0.27, label=label)
    print(f"{label}: heights {np.round(h, 3)}, least Hessian eigenvalue "
          f"{float(eq.min_eigenvalue):.3g} ({'stable' if bool(eq.stable) else 'unstable'})")
ax2.axhline(0.225, ls="--", color="k", lw=0.8)
ax2.set(xlabel="module (1 = bottom)", ylabel="height", title=f"chain pressed to {NM} × 22.5 %")
ax2.legend(fontsize=7)
show(fig)

# %% [markdown]
# Pressed with its top twist free, the chain splits into flattened modules (at the contact
# thickness) and modules near `0.43`. Holding the top twist at its stress-free value twists
# modules of equal chirality far from their preferred twist: the axisymmetric equilibrium is
# then unstable off-axis (a negative Hessian eigenvalue; the real chain would buckle sideways).
# For alternating chiralities the held twist (zero) ties mirror modules together and the uniform
# state is the stable equilibrium.
#
# ## The study's table

# %%
ROOT = Path.cwd().parent if Path.cwd().name == "notebooks" else Path.cwd()
study = json.loads((ROOT / "docs" / "conventions.json").read_text())
scene_names = list(study["scenes"])
combos = study["combinations"]
print(f"{len(study['runs'])} runs, {len(combos)} combinations measured on all "
      f"{len(scene_names)} scenes")
print("paper:  ", {s: study["scenes"][s]["paper_deployed"] for s in scene_names})
if study["default"]:
    print("default:", study["default"]["deployed"], "matches", study["default"]["matches"])
print("closest:", study["closest"]["deployed"], "matches", study["closest"]["matches"],
      "misses", study["closest"]["misses"], f"({study['closest']['num_tied']} tied)")
print("closest conventions:", study["closest"]["conventions"])
print("any combination reproduces all seven:", study["all_reproduced"])

# %% [markdown]
# How many scenes each combination matches, and how often each level of each factor matches
# the paper (over every run where that factor has that level):

# %%
matches = np.array([c["matches"] for c in combos])
sens = study["sensitivity"]
fig = Figure(figsize=(11, 3.6))
ax1, ax2 = fig.subplots(1, 2, gridspec_kw=dict(width_ratios=[1, 2.4]))
vals, counts = np.unique(matches, return_counts=True)
ax1.bar(vals, counts)
ax1.set(xlabel=f"scenes matched (of {len(scene_names)})", ylabel="combinations")
x = 0
ticks, labels = [], []
for k, (factor, row) in enumerate(sens.items()):
    for level, frac in row.items():
        ax2.bar(x, frac, color=f"C{k}")
        ticks.append(x)
        labels.append(f"{factor}\n{level}")
        x += 1
    x += 0.6
ax2.set_xticks(ticks, labels, rotation=90, fontsize=7)
ax2.set(ylabel="fraction of runs matching")
show(fig)

# %% [markdown]
# The deployed count of each scene against the two factors that move it most, the initial
# state and panel contact (other factors at their defaults where the design has them):

# %%
runs = study["runs"]
defaults = dict(chirality="same", damping="critical", inertia="disk", solver="tight",
                kick_frame="space", kick_panel="top", compression="preset", defect="helix",
                model="axial")
inits = study["factors"]["initial"]
fig = Figure(figsize=(12, 2.6))
axes = fig.subplots(1, len(scene_names))
for ax, s in zip(axes, scene_names):
    M = np.full((len(inits), 2), np.nan)
    for r in runs:
        c = r["conventions"]
        if r["scene"] != s or any(c.get(k, v) != v for k, v in defaults.items()):
            continue
        M[inits.index(c["initial"]), ["on", "off"].index(c["contact"])] = (
            np.nan if r["deployed"] is None else r["deployed"])
    ax.imshow(M, vmin=0, vmax=4, cmap="viridis")
    for (i, j), v in np.ndenumerate(M):
        ax.text(j, i, "?" if np.isnan(v) else int(v), ha="center", va="center",
                color="k" if v >= 3 else "w")
    ax.set_xticks([0, 1], ["contact on", "off"], fontsize=7)
    ax.set_yticks(range(len(inits)), inits if s == scene_names[0] else [], fontsize=7)
    ax.set_title(f"{s} (paper {study['scenes'][s]['paper_deployed']})", fontsize=8)
show(fig)

# %% [markdown]
# ## How robust an outcome is
#
# Two runs that differ only in the integration route (MATLAB's `ode45` defaults, rtol `1e-3`,
# against Tsit5 at rtol `1e-8`) often disagree: a chain released near the barrier of several
# modules at once ends in one of many nearby outcomes, and a small integration error picks
# another. The closest combination's neighbours (one factor changed) show the same fragility:

# %%
for s, (n_pairs, n_dis) in study.get("solver_disagreement", {}).items():
    print(f"{s:7s}: ode45 and tight disagree in {n_dis:3d} of {n_pairs:3d} paired runs "
          f"({100 * n_dis / max(n_pairs, 1):.0f} %)")
best = study["closest"]["conventions"]
for c in combos:
    diff = {k: v for k, v in c["conventions"].items() if v != best[k]}
    if len(diff) <= 1:
        print(diff or "closest", "->", c["matches"], "matches", c["deployed"])

# %% [markdown]
# ## Reading the result
#
# No reading of the open conventions reproduces all seven outcomes: already the four
# axisymmetric scenes, run under every combination, never match together (the verdict and its
# argument are at the top of `docs/conventions.md`). Among the shared factors the initial
# state and panel contact move the outcomes most; the readings of the damping, the inertia and
# the chirality matter less on average but flip single scenes; the kick frame matters only
# through the kicked panel's twist modulo `2π/n` (the table's notes). Because a sizeable
# fraction of outcomes changes with the integration tolerance alone, a match of the paper's
# counts by one combination is weak evidence for that combination.
#
# A live check of one cell of the table (Fig. 10b at the default conventions, through
# `run_scene`):

# %%
sc = scenes.get_scene("fig10b")
run = scenes.run_scene(sc, t1=60.0 if QUICK else 400.0, until_decided=not QUICK)
print(run)
rec = next((r for r in runs if r["scene"] == "fig10b"
            and all(r["conventions"].get(k, v) == v
                    for k, v in dict(defaults, initial="min_energy", contact="on").items())),
           None)
print("study:", None if rec is None else rec["outcome"])
