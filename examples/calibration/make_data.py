"""Make the synthetic measured tests of this folder from known parameters, with noise.

    python examples/calibration/make_data.py

One module of n = 6 sides, panel radius 45 mm, stress-free height 50 mm, delta0 = 30 deg, with
k_a = 200 N/m, r_k = 1.3, panel mass 2 g and damping scale 0.1 (the "critical" rule):

- compression_test.csv: `kresling compress`'s test (top twist free, panel contact k_c = 100
  k_a, t0 = 0.02 h0) from 50 mm down to 15 mm in 101 heights, Gaussian noise of 2 mN on the
  force;
- free_decay.csv: the top panel released from rest at 35 mm, its height sampled at 2 kHz for
  0.15 s, Gaussian noise of 0.05 mm.

Seed 12 of NumPy's default generator; the same files come out every time.
"""

import math
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

from kresling_jax import calibration as cal  # noqa: E402

HERE = Path(__file__).resolve().parent
TRUTH = dict(n=6, radius_mm=45.0, h0_mm=50.0, delta0_deg=30.0, k_a_N_per_m=200.0, r_k=1.3,
             mass_g=2.0, damping_scale=0.1)
NOISE = dict(force_N=2e-3, height_mm=0.05)
SEED = 12


def main() -> None:
    t = TRUTH
    d = cal.design(t["n"], t["radius_mm"] / t["h0_mm"], math.radians(t["delta0_deg"]),
                   t["h0_mm"])
    rng = np.random.default_rng(SEED)
    heights = np.linspace(50.0, 15.0, 101)
    force = np.asarray(cal.compression_force(d, heights, t["k_a_N_per_m"], t["r_k"]))
    force = force + rng.normal(0.0, NOISE["force_N"], force.shape)
    times = np.arange(301) / 2000.0
    decay = np.asarray(cal.free_decay(d, times, t["damping_scale"], 35.0,
                                      k_a=t["k_a_N_per_m"], r_k=t["r_k"], mass_g=t["mass_g"]))
    decay = decay + rng.normal(0.0, NOISE["height_mm"], decay.shape)
    head = ("# synthetic, from examples/calibration/make_data.py: " + ", ".join(
        f"{k} = {v:g}" for k, v in t.items()) + "; noise " + ", ".join(
        f"{k} {v:g}" for k, v in NOISE.items()) + f"; seed {SEED}\n")
    (HERE / "compression_test.csv").write_text(
        head + "height_mm,force_N\n" + "".join(f"{h:.4f},{f:.6f}\n"
                                               for h, f in zip(heights, force)))
    (HERE / "free_decay.csv").write_text(
        head + "time_s,height_mm\n" + "".join(f"{s:.5f},{h:.4f}\n" for s, h in zip(times, decay)))


if __name__ == "__main__":
    main()
