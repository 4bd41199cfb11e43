# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 06 · Linear modes
#
# The paper's Fig. 13 (`docs/model.md`, "The paper's scenes"). Linearised about a stable state,
# the stiffness matrix is the Hessian of the strain energy in the free panels' coordinates
# `(p1, p2, p3, γ, β, α)` and the mass matrix is the panels' translational and rotational inertia;
# natural frequencies solve `K x = ω² M x`. Mode shapes separate into axial modes (`p3`, `γ`) and
# off-axis modes (`p1`, `p2`, `β`, `α`).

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

# %%
import equinox as eqx

from kresling_jax import modes, statics

mod = kj.module(delta0=math.radians(55.0))
vals = np.radians(np.linspace(20.0, 80.0, 61 if QUICK else 121))  # contains 55°
st = statics.stability_sweep("delta0", vals, mod)
ms = modes.modal_sweep("delta0", vals, mod, st)
k55 = int(np.argmin(np.abs(vals - math.radians(55.0))))
print(f"δ0 = 55°: branch A (p3 = {float(st.extended_height[k55]):.4f}): axial ω = "
      f"{float(ms.axial_A[k55]):.4f}, off-axis ω = {float(ms.off_axis_A[k55]):.4f}")
print(f"          branch B (p3 = {float(st.other_height[k55]):.4f}): axial ω = "
      f"{float(ms.axial_B[k55]):.4f}, off-axis ω = {float(ms.off_axis_B[k55]):.4f}")

# %% [markdown]
# ## Frequencies over `δ0` on both stable branches
#
# `modes.modal_sweep` computes the lowest axial and off-axis frequency of each design on branch A
# (the stress-free state) and branch B (the second stable state, where it exists), one vmapped
# computation. NaN where a branch is missing or the lowest mode of its kind is unstable.

# %%
show(plotting.plot_modal(ms, "delta0", states=st))

# %% [markdown]
# ## Mode shapes in 3D
#
# A chain of four modules at its deployed state: the four lowest modes, each drawn at a finite
# amplitude (trusses coloured by the strain of the displaced shape), and the full spectrum.

# %%
ch4 = kj.chain(mod, num_modules=4)
h4, tw4 = kj.stress_free_pose(ch4)
q0 = np.asarray(modes.axisymmetric_coords(h4[1:], tw4[1:]))
m4 = eqx.filter_jit(modes.chain_modes)(ch4, q0)  # compiled once: faster than op by op
kinds = np.where(np.asarray(m4.is_axial), "axial", "off-axis")
print("ω =", ", ".join(f"{w:.3f} ({k})" for w, k in zip(np.asarray(m4.frequencies), kinds)))
fig = Figure(figsize=(12, 4.2), layout="constrained")
axes = []
for k in range(4):
    shape = np.asarray(m4.shapes[:, k]).reshape(4, 6)
    amp = 0.35 / np.max(np.abs(shape))
    ax = fig.add_subplot(1, 4, k + 1, projection="3d")
    ax.view_init(elev=12.0, azim=-60.0)
    art = plotting.draw_chain(ax, ch4, q0 + amp * shape, strain_limit=0.05, zmax=4.4)
    ax.set_title(f"mode {k + 1}: ω = {float(m4.frequencies[k]):.3f} ({kinds[k]})")
    ax.set_xticklabels([])
    ax.set_yticklabels([])
    axes.append(ax)
fig.colorbar(art.mappable, ax=axes, shrink=0.6, label=r"truss strain $\Delta L/L_0$")
show(fig, dpi=70)
