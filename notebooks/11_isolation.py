# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 11 · Loads, payloads and vibration isolation
#
# The paper deploys its modules from a fixed base with nothing on them. Here the same simulator
# carries loads (`docs/model.md`, "External loads"): gravity and a payload on a deploying boom,
# then a module whose base is shaken. Linearised about a stable state, the transmissibility
# `|T(Ω)|` from base motion to the payload (`docs/model.md`, "Frequency response") shows what
# designs near the zero-stiffness point `δ0 = π/2 − π/n = 67.5°` buy: an isolation band that
# starts at far lower frequencies than the paper's default `δ0 = 55°`. Simulated steady states
# check it and show where it stops being linear (a softening resonance, jumps, snap-through into
# the other well). Last, a worked optimisation designs an isolator for a target frequency.

# %%
import jax

jax.config.update("jax_enable_x64", True)

import io
import math
import os
import time

import numpy as np
from IPython.display import Image, display
from matplotlib.figure import Figure

import kresling_jax as kj
from kresling_jax import plotting

QUICK = os.environ.get("KRESLING_QUICK", "0") == "1"  # small grids and short runs (CI)


def show(fig, dpi=90):
    """Display a matplotlib Figure (the package never touches pyplot)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    display(Image(buf.getvalue()))


print("QUICK =", QUICK, "| JAX", jax.__version__, "on", jax.devices()[0].platform)

# %% [markdown]
# ## A boom deploys a payload under gravity
#
# The preset `boom-payload`: four monostable modules (`δ0 = 22°`) compressed to half their
# height and released under gravity `g = 0.003` with a payload `m_p = 1` on the top panel. The
# loads are scene keys (`gravity`, `payload_mass`; in TOML the same) and travel to the
# integrator as `simulate(..., loads=sc.loads)`; `scenes.run_scene` and `kresling run
# boom-payload` do the same. The run integrates the work of the loads and the dissipated
# energy with the state, so the energy balance `E(t) − E(0) = W(t) − W_d(t)` can be checked at
# every saved time; gravity is potential energy inside `E`.

# %%
from kresling_jax import scenes

sc = scenes.get_scene("boom-payload")
print(sc.loads)
model, why = scenes.choose_model(sc)
t1 = 120.0 if QUICK else float(sc.t1)
t0 = time.perf_counter()
sol = kj.simulate(sc.chain, scenes.initial_state(sc, model), t1, model=model,
                  ts=np.linspace(0.0, t1, sc.num_saves), settle_tol=sc.settle_tol,
                  loads=sc.loads)
print(f"{model} model ({why}); {sol.status_name} at t = {float(sol.t_final):.1f} "
      f"({time.perf_counter() - t0:.1f} s); "
      f"final module heights {np.round(np.asarray(sol.final_module_heights), 4)}")
e, w, d = (np.asarray(a) for a in (sol.energy, sol.work, sol.dissipated))
print(f"energy balance: max |E - E0 - (W - W_d)| = {np.max(np.abs(e - e[0] - (w - d))):.2e} "
      f"(E0 = {e[0]:.4f}, dissipated {d[-1]:.4f})")
show(plotting.plot_time_series(sol, title="boom-payload: deployment under gravity"))

# %% [markdown]
# Each module settles where its quasi-static force `−dE/dp3` carries the weight above it (the
# panels above plus the payload): the bottom module carries the most and sags the most. (A
# settled loaded run is classified by its final state, `scenes.loaded_outcome`: the energy
# criterion of the unloaded runs does not hold under loads.)

# %%
masses = np.asarray(sc.loads.panel_masses(sc.chain))
carried = float(sc.loads.gravity) * np.cumsum(masses[::-1])[::-1]
for j, (h, f) in enumerate(zip(np.asarray(sol.final_module_heights), carried), start=1):
    print(f"module {j}: height {h:.4f}, carries {f:.4f} k_a h0")

# %% [markdown]
# ## Transmissibility: the paper's design against designs near 67.5°
#
# One module with a payload `m_p = 1`, damping by the critical rule (`ζ = a0/√n`), about its
# stress-free state. Below the first axial resonance the payload follows the base (`|T| = 1`);
# above `√2` times it, roughly, `|T| < 1`: isolation. That first resonance is the folding mode
# (height and twist together), whose stiffness vanishes at `δ0 = 67.5°`: the closer the
# design, the lower the isolation starts. Above the fold the transmissibility dips to an
# antiresonance and settles on a plateau near 0.27 until the truss modes near `Ω ≈ 3.5`: the
# fold couples the payload's height to the panels' twist, and that lever passes a part of the
# base motion whatever the fold stiffness (less with wider panels: 0.14 at `R0 = 1.4`, the
# optimum of the last section).

# %%
from kresling_jax import loads as kl
from kresling_jax import response

designs = (55.0, 60.0, 63.0, 65.0, 66.0)
freqs = np.geomspace(0.004, 8.0, 200 if QUICK else 800)
payload = kl.loads(1, payload_mass=1.0)
curves = {}
for d0 in designs:
    ch = response.module_chain(kj.module(delta0=math.radians(d0)), damping_scale=1.0)
    q0 = response.equilibrium_coords(ch, "A")
    curves[d0] = {dirn: response.transmissibility(ch, q0, freqs, direction=dirn, loads=payload)
                  for dirn in ("axial", "off_axis")}


def onset(tr):
    """First frequency above the highest resonance below 1 where |T| < 1."""
    T, w = np.asarray(tr.transmissibility), np.asarray(tr.frequencies)
    k = int(np.argmax(T[w < 1.0]))
    below = np.nonzero(T[k:] < 1.0)[0]
    return float(w[k + below[0]]) if below.size else math.nan


print(" delta0   fold freq   isolation from   |T(0.3)|   |T(1.0)|")
for d0, c in curves.items():
    tr = c["axial"]
    fold = float(tr.excited_frequencies().min())
    T = np.asarray(tr.transmissibility)
    print(f"{d0:6.1f}   {fold:9.4f}   {onset(tr):14.4f}   {np.interp(0.3, freqs, T):8.4f}"
          f"   {np.interp(1.0, freqs, T):8.4f}")

fig = Figure(figsize=(11, 4.2))
axes = fig.subplots(1, 2, sharey=True)
for ax, dirn in zip(axes, ("axial", "off_axis")):
    for k, d0 in enumerate(designs):
        tr = curves[d0][dirn]
        ax.loglog(freqs, np.asarray(tr.transmissibility), color=f"C{k}",
                  lw=2.0 if d0 == 55.0 else 1.2,
                  label=f"δ0 = {d0:g}°" + (" (paper)" if d0 == 55.0 else ""))
    ax.axhline(1.0, color="0.5", lw=0.8)
    ax.set_xlabel("angular frequency Ω (rad per time unit)")
    ax.set_title(f"{dirn.replace('_', '-')} base motion, payload m_p = 1")
    ax.grid(alpha=0.3, which="both")
axes[0].set_ylabel("|T| (payload / base)")
axes[0].legend(frameon=False, fontsize="small")
fig.tight_layout()
show(fig)

# %% [markdown]
# Off-axis the designs hardly differ: the tilt and sideways modes (near `Ω ≈ 0.4` with the
# payload) are set by the trusses' spread, not by the fold, so a near-zero-stiffness design
# isolates axially only. One curve with its natural frequencies, as `kresling response` plots
# it:

# %%
show(plotting.plot_response(curves[65.0]["axial"], title="δ0 = 65°, payload m_p = 1, axial"))

# %% [markdown]
# ## The simulated steady state: linear at small amplitude, softening and jumps at large
#
# `response.nonlinear_response` integrates the module under harmonic base motion for every
# frequency and amplitude in one batched program and takes the first harmonic of the payload's
# absolute displacement over the last periods. Stepping the frequency up and then down, each
# run continuing from the previous one's final state, shows the paper's bistable design
# (`δ0 = 55°`, damping halved) leaving the linear curve as the amplitude grows: its extended
# well softens towards the saddle, so the resonance bends to lower frequencies, up and down
# sweeps part (hysteresis), and at the largest amplitude the up sweep throws the module over the
# saddle into its other stable state (height 0.57), where it stays: the response collapses.

# %%
ch55 = response.module_chain(kj.module(delta0=math.radians(55.0)), damping_scale=0.5)
q55 = response.equilibrium_coords(ch55, "A")
w_nl = np.linspace(0.08, 0.22, 6 if QUICK else 29)
amps = (0.002, 0.02) if QUICK else (0.002, 0.01, 0.02)
cycles = 4 if QUICK else 14
lin55 = response.transmissibility(ch55, q55, np.linspace(0.08, 0.22, 300), loads=payload)
t0 = time.perf_counter()
sweeps = {s: response.nonlinear_response(ch55, q55, w_nl, amps, sweep=s, cycles=cycles,
                                         loads=payload, rtol=1e-7, atol=1e-9)
          for s in ("up", "down")}
print(f"{2 * len(amps) * len(w_nl)} simulations in {time.perf_counter() - t0:.1f} s "
      f"({sweeps['up'].model} model)")
for s, nl in sweeps.items():
    h_end = np.asarray(nl.final_states[:, -1 if s == "up" else 0, 0, 0])
    print(f"{s:>4} sweep: final heights at its last frequency {np.round(h_end, 3)}; largest "
          f"drift {float(np.max(nl.drift)):.2f}")

fig = Figure(figsize=(7.5, 4.5))
ax = fig.subplots()
ax.plot(np.asarray(lin55.frequencies), np.asarray(lin55.transmissibility), "k-", lw=1,
        label="linear")
for i, a in enumerate(amps):
    for s, mk in (("up", "^-"), ("down", "v--")):
        ax.plot(w_nl, np.asarray(sweeps[s].amplitude_ratio[i]), mk, color=f"C{i}", ms=4,
                lw=0.8, label=f"amplitude {a:g}, sweep {s}")
ax.set_xlabel("angular frequency Ω (rad per time unit)")
ax.set_ylabel("amplitude ratio (first harmonic)")
ax.set_title("δ0 = 55°, payload m_p = 1, damping scale 0.5")
ax.grid(alpha=0.3)
ax.legend(frameon=False, fontsize="small")
show(fig)

# %% [markdown]
# The near-zero-stiffness design `δ0 = 63°` over its isolation band, each frequency on its own
# from its linear steady state (`sweep="independent"`; a stepped sweep would ring for a long
# time after every step: its fold decays over some 800 time units). At the smallest amplitude
# the simulated ratios sit on the linear curve; as the amplitude grows they leave it near the
# fold first, and sooner than for the stiffer paper design: a small linear stiffness leaves the
# nonlinear terms in charge at small displacements.

# %%
ch63 = response.module_chain(kj.module(delta0=math.radians(63.0)), damping_scale=1.0)
q63 = response.equilibrium_coords(ch63, "A")
w63 = np.array([0.08, 0.15, 0.3] if QUICK else [0.08, 0.1, 0.15, 0.2, 0.3, 0.5, 0.8])
amps63 = (0.0005, 0.005) if QUICK else (0.0005, 0.002, 0.005)
nl63 = response.nonlinear_response(ch63, q63, w63, amps63, cycles=4 if QUICK else 12,
                                   loads=payload)
lin63 = np.asarray(response.transmissibility(ch63, q63, w63, loads=payload).transmissibility)
print("Ω:          " + " ".join(f"{x:8.2f}" for x in w63))
print("linear |T|: " + " ".join(f"{x:8.4f}" for x in lin63))
for a, row, drift in zip(amps63, np.asarray(nl63.amplitude_ratio), np.asarray(nl63.drift)):
    print(f"A = {a:<7g} " + " ".join(f"{x / y - 1:+8.2%}" for x, y in zip(row, lin63))
          + f"   (largest drift {drift.max():.1%})")

# %% [markdown]
# ## The preset `isolator`, in time
#
# `δ0 = 65°`, a payload, its base shaken along `E3` at `Ω = 0.3` (eleven times its axial natural
# frequency), the base motion switched on over 600 time units so that the soft, lightly damped
# module is not set ringing. Positions are relative to the base (the state is held in the frame
# that moves with it); the payload's absolute displacement is that plus the base's.

# %%
iso = scenes.get_scene("isolator")
t1_iso = 700.0 if QUICK else float(iso.t1)
ts = np.linspace(0.0, t1_iso, 701 if QUICK else int(iso.num_saves))
y0 = scenes.initial_state(iso, "axial")
sol_iso = kj.simulate(iso.chain, y0, t1_iso, model="axial", ts=ts, loads=iso.loads)
base = np.asarray(iso.loads.base.displacement(ts))[:, 2]
payload_abs = np.asarray(sol_iso.positions[:, 0, 2]) - 1.0 + base
late = ts > t1_iso - 4 * 2 * math.pi / 0.3
ratio = np.ptp(payload_abs[late]) / np.ptp(base[late])
lin_iso = response.transmissibility(
    iso.chain, response.equilibrium_coords(iso.chain, "A"), [0.3],
    loads=iso.loads).transmissibility[0]
print(f"payload / base peak-to-peak over the last four periods: {ratio:.3f} "
      f"(linear |T(0.3)| = {float(lin_iso):.3f})")
fig = Figure(figsize=(9, 3.5))
ax = fig.subplots()
ax.plot(ts, base, color="0.6", lw=0.8, label="base u_b")
ax.plot(ts, payload_abs, color="C3", lw=1.2, label="payload (absolute, from its rest height)")
ax.set_xlabel("time (sqrt(m/k_a))")
ax.set_ylabel("displacement along E3 (h0)")
ax.legend(frameon=False, loc="upper left")
ax.grid(alpha=0.3)
show(fig)

# %% [markdown]
# ## Designing an isolator for a target frequency (outside QUICK)
#
# `problems.isolation_frequency`: among designs `(δ0, R0)` (`δ0` up to 66°, short of the
# zero-stiffness point, which carries nothing), the laterally stiffest one (largest off-axis
# frequency with the payload) that passes at most half of an axial base motion at `Ω_t = 0.1`
# to the payload. A softer fold isolates lower frequencies but softens the module off-axis
# too, so the optimum puts the fold resonance just low enough for `|T(Ω_t)| = 0.5`. The same
# problem runs from `examples/isolation_frequency.toml` (`kresling optimize`). Its compilation
# takes longer than QUICK mode allows.

# %%
from kresling_jax import problems

if not QUICK:
    t0 = time.perf_counter()
    opt = problems.isolation_frequency(target_frequency=0.1, transmissibility_max=0.5)
    print(opt)
    print(f"({time.perf_counter() - t0:.1f} s)")
    d_opt, r_opt = (float(v) for v in opt.optimum)
    best = kj.module(delta0=d_opt, R0=r_opt)
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    for m, name in ((best, f"optimum δ0 = {math.degrees(d_opt):.2f}°, R0 = {r_opt:.3f}"),
                    (kj.module(), "paper δ0 = 55°, R0 = 0.917")):
        T = response.stress_free_transmissibility(m, freqs, payload_mass=1.0)
        ax.loglog(freqs, np.asarray(T), label=name)
    ax.plot([0.1], [0.5], "ko", label="target |T(0.1)| <= 0.5")
    ax.axhline(1.0, color="0.5", lw=0.8)
    ax.set_xlabel("angular frequency Ω (rad per time unit)")
    ax.set_ylabel("|T| (axial, payload m_p = 1)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(frameon=False, fontsize="small")
    show(fig)
else:
    print("QUICK: skipped")
