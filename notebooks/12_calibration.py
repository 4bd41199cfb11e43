# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 12 · Calibration to a bench test
#
# The model is nondimensional; a lab measures millimetres, newtons and seconds. Three numbers
# fix the physical scale (`docs/model.md`, "Physical units"): the stress-free module height
# `h0`, the vertical truss stiffness `k_a` and the panel mass `m`. The first and the last are
# measured with a ruler and a balance; `k_a`, the stiffness ratio `r_k` and the damping are
# fitted here (`docs/model.md`, "Calibration") to two tests of one module, shipped as
# synthetic records made from known parameters with noise (`examples/calibration/`):
#
# - a compression test, `height_mm,force_N`, under displacement control with the top twist
#   free, as `kresling compress` runs it;
# - a free decay, `time_s,height_mm`, the top panel released from rest.
#
# The same in one command:
# `kresling calibrate examples/calibration/compression_test.csv --n 6 --delta0 30
# --radius-mm 45 --h0-mm 50 --free-decay examples/calibration/free_decay.csv --mass-g 2`.

# %%
import jax

jax.config.update("jax_enable_x64", True)

import io
import math
import os
from pathlib import Path

import numpy as np
from IPython.display import Image, display
from matplotlib.figure import Figure

from kresling_jax import calibration as cal
from kresling_jax.units import units

QUICK = os.environ.get("KRESLING_QUICK", "0") == "1"  # small grids and short runs (CI)
DATA = Path("..") / "examples" / "calibration"


def show(fig, dpi=90):
    """Display a matplotlib Figure (the package never touches pyplot)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    display(Image(buf.getvalue()))


print("QUICK =", QUICK, "| JAX", jax.__version__, "on", jax.devices()[0].platform)
print((DATA / "compression_test.csv").read_text().splitlines()[0])

# %% [markdown]
# ## The compression test: `k_a` and `r_k`
#
# The measured force is `F = k_a h0 F̂(H/h0; r_k)`, with `F̂` the nondimensional force of the
# compression path (panel contact as `kresling compress` has it). `k_a` enters linearly, `r_k`
# through the path; Levenberg–Marquardt (optimistix) fits both, and the covariance
# `σ² (JᵀJ)⁻¹` of the Jacobian at the optimum gives their standard errors.

# %%
design = cal.design(n=6, R0=45.0 / 50.0, delta0=math.radians(30.0), h0_mm=50.0)
H, F = cal.read_record(DATA / "compression_test.csv")
fit = cal.fit_compression(design, H, F)
v = fit.as_dict()
print(f"k_a = {v['k_a_N_per_m']:.3f} ± {v['stderr']['k_a_N_per_m']:.3f} N/m   (truth 200)")
print(f"r_k = {v['r_k']:.4f} ± {v['stderr']['r_k']:.4f}       (truth 1.3)")
print(f"residual {float(fit.residual_rms) * 1e3:.3f} mN RMS (noise 2 mN); "
      f"converged {bool(fit.converged)} in {int(fit.num_steps)} steps")
corr = np.asarray(fit.covariance)
print(f"correlation of k_a and r_k: {corr[0, 1] / math.sqrt(corr[0, 0] * corr[1, 1]):.3f}")

# %%
fig = Figure(figsize=(7, 4.2), layout="constrained")
ax, res = fig.subplots(2, 1, sharex=True, gridspec_kw=dict(height_ratios=(3, 1)))
ax.plot(H, F, ".", color="0.5", ms=4, label="measured (synthetic)")
ax.plot(H, np.asarray(fit.model), "C3-", label="fit")
ax.axhline(0.0, color="k", lw=0.5)
ax.set_ylabel("force F (N)")
ax.legend()
res.plot(H, (F - np.asarray(fit.model)) * 1e3, ".", color="C0", ms=3)
res.set_ylabel("residual (mN)")
res.set_xlabel("top-panel height H (mm)")
res.invert_xaxis()
for a in (ax, res):
    a.grid(alpha=0.3)
show(fig)

# %% [markdown]
# ## The free decay: the damping scale
#
# With `k_a`, `r_k` and the panel mass known, a free decay fixes the damping: the axial model
# of the module (base fixed) released from rest at its minimum-energy twist, the damping rule
# `"critical"` scaled by `s` (`ζ = s a0/√n`), fitted for `s` and the release height. The time
# scale is `√(m/k_a)`: with `m = 2 g` and `k_a ≈ 200 N/m`, 3.16 ms.

# %%
t, h = cal.read_record(DATA / "free_decay.csv", cal.DECAY_COLUMNS)
dec = cal.fit_free_decay(design, t, h, k_a=v["k_a_N_per_m"], r_k=v["r_k"], mass_g=2.0)
w = dec.as_dict()
print(f"s = {w['damping_scale']:.5f} ± {w['stderr']['damping_scale']:.5f}   (truth 0.1)")
print(f"release at {w['release_height_mm']:.3f} ± {w['stderr']['release_height_mm']:.3f} mm "
      f"(truth 35); residual {float(dec.residual_rms):.3f} mm RMS (noise 0.05 mm)")
u = units(50.0, v["k_a_N_per_m"], 2.0)
print(f"time unit {u.time(1.0) * 1e3:.3f} ms; for the other commands: --units {u.spec()}")

# %%
fig = Figure(figsize=(7, 3.2), layout="constrained")
ax = fig.subplots()
ax.plot(t * 1e3, h, ".", color="0.5", ms=3, label="measured (synthetic)")
ax.plot(t * 1e3, np.asarray(dec.model), "C3-", lw=1, label="fit")
ax.set_xlabel("time (ms)")
ax.set_ylabel("height (mm)")
ax.legend()
ax.grid(alpha=0.3)
show(fig)

# %% [markdown]
# Every fitted value lies within about one standard error of the value the records were made
# with (`examples/calibration/make_data.py`), and the residuals are those of the noise added.
# The standard errors assume the model is right and the noise independent; the damping's is
# conditional on `k_a` and `r_k`, whose own errors it does not carry.
