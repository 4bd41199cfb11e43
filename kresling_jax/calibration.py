"""Calibration of the model to measured tests of one module (docs/model.md, "Calibration"):
the vertical truss stiffness ``k_a`` (N/m) and ``r_k`` from a compression test
(`fit_compression`, through `kresling_jax.compression.compression_path`), the damping scale
from a free decay (`fit_free_decay`, through `kresling_jax.simulate`), both by
Levenberg–Marquardt least squares (optimistix) with standard errors ``σ² (JᵀJ)⁻¹``.
Lengths in mm, forces in N, times in s; angles in **radians**.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ._presets import _CONTACT
from ._types import Array, Float
from .compression import TWIST_FIXTURES, compression_path
from .geometry import chain, module
from .simulation import simulate
from .statics import min_energy_twist

COMPRESSION_COLUMNS = ("height_mm", "force_N")
DECAY_COLUMNS = ("time_s", "height_mm")
# Panel contact of the press, as `kresling compress` has it (k_c in k_a, t0 in h0).
CONTACT_STIFFNESS, THICKNESS = _CONTACT["contact_stiffness"], _CONTACT["thickness"]


class Design(eqx.Module):
    """The geometry of the tested module: `n` sides (static), `R0` (panel radius over the
    stress-free height), `delta0` (radians), `h0_mm` (its stress-free height, mm), the top
    fixture `twist` (static, ``"free"`` or ``"locked"``) and panel contact ``k_c``
    (`contact_stiffness`, in ``k_a``) and ``t0`` (`thickness`, in ``h0``), by default those of
    `kresling compress`."""

    n: int = eqx.field(static=True)
    R0: Float[Array, ""]
    delta0: Float[Array, ""]
    h0_mm: Float[Array, ""]
    twist: str = eqx.field(static=True, default="free")
    contact_stiffness: Float[Array, ""] = eqx.field(default=CONTACT_STIFFNESS)
    thickness: Float[Array, ""] = eqx.field(default=THICKNESS)


def design(n: int, R0, delta0, h0_mm, *, twist: str = "free",
           contact_stiffness=CONTACT_STIFFNESS, thickness=THICKNESS) -> Design:
    """A validated `Design` (``R0 > 0``, ``h0_mm > 0``, finite ``delta0`` in radians, `twist`
    one of ``"free"``, ``"locked"``, ``k_c >= 0``, ``t0 > 0``); the error names the bad one."""
    module(n=n, R0=R0, delta0=delta0)  # checks n, R0, delta0
    for name, v, low in (("h0_mm", h0_mm, 0.0), ("thickness", thickness, 0.0)):
        if not (math.isfinite(float(v)) and float(v) > low):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    if not (math.isfinite(float(contact_stiffness)) and float(contact_stiffness) >= 0):
        raise ValueError(f"contact_stiffness must be a finite number >= 0, got "
                         f"{contact_stiffness!r}")
    if twist not in TWIST_FIXTURES:
        raise ValueError(f"twist must be one of {TWIST_FIXTURES}, got {twist!r}")
    f = jnp.asarray
    return Design(n=int(n), R0=f(float(R0)), delta0=f(float(delta0)), h0_mm=f(float(h0_mm)),
                  twist=twist, contact_stiffness=f(float(contact_stiffness)),
                  thickness=f(float(thickness)))


def _chain(d: Design, r_k, damping_scale=1.0):
    mod = module(n=d.n, R0=d.R0, delta0=d.delta0, r_k=r_k)
    return chain(mod, 1, damping_scale=damping_scale, contact_stiffness=d.contact_stiffness,
                 thickness=d.thickness)


def compression_force(d: Design, height_mm, k_a, r_k) -> Float[Array, " K"]:
    """The force (N, > 0 when the module pushes the press up) of the compression test of
    `kresling compress` at the top heights `height_mm` (``(K,)``, strictly monotone, in test
    order): ``F = k_a h0 F̂(H/h0; r_k)``, ``F̂`` the nondimensional force of
    `compression_path`, `k_a` in N/m. Differentiable in `k_a` and `r_k`."""
    H = jnp.asarray(height_mm) / d.h0_mm
    F = compression_path(_chain(d, r_k), H, twist=d.twist).points.force
    return k_a * d.h0_mm / 1000.0 * F


def release_twist(d: Design, release_mm, r_k) -> Float[Array, ""]:
    """The relative twist (radians) of the module at rest at height `release_mm`: its
    minimum-energy twist there (`kresling_jax.statics.min_energy_twist`)."""
    return min_energy_twist(_chain(d, r_k).module(0), release_mm / d.h0_mm)[0]


def free_decay(d: Design, time_s, damping_scale, release_mm, *, k_a, r_k, mass_g,
               twist=None, rtol: float = 1e-8, atol: float = 1e-10, max_steps: int = 16384):
    """Height (mm) of the top panel of one module, base fixed, released from rest at height
    `release_mm` at ``time_s[0]``, at the saved times `time_s` (``(T,)``, s, non-decreasing):
    the axial model with the ``"critical"`` damping rule scaled by `damping_scale`
    (``ζ = s a0/√n``), panel mass `mass_g` (g), trusses `k_a` (N/m), `r_k`, and `d`'s contact;
    its twist at release `twist` (radians; default `release_twist`: at rest at its
    minimum-energy twist, as a press lets go of it). Differentiable in `damping_scale`
    (forward mode)."""
    ch = _chain(d, r_k, damping_scale)
    c = release_mm / d.h0_mm
    phi = release_twist(d, release_mm, r_k) if twist is None else twist
    y0 = jnp.stack([c, phi, jnp.zeros_like(c), jnp.zeros_like(c)])[None]
    unit = jnp.sqrt(mass_g / 1000.0 / k_a)  # s per nondimensional time unit
    ts = (jnp.asarray(time_s) - time_s[0]) / unit
    sol = simulate(ch, y0, ts[-1], model="axial", ts=ts, rtol=rtol, atol=atol,
                   max_steps=max_steps, adjoint=diffrax.ForwardMode())
    return sol.module_heights[:, 0] * d.h0_mm


class Fit(eqx.Module):
    """A least-squares fit of the model to a record.

    **Fields:** `names` (static: the parameters, in order), `value` ``(P,)`` (their fitted
    values, in the units their names say), `stderr` ``(P,)`` (standard errors,
    ``√diag(σ² (JᵀJ)⁻¹)`` with ``σ² = |r|²/(M − P)``), `covariance` ``(P, P)``, `residual_rms`
    (``√(|r|²/M)``, in the record's unit), `model` ``(M,)`` (the fitted curve at the record's
    points), `num_steps` and `converged` (the solver's).
    """

    names: tuple = eqx.field(static=True)
    value: Float[Array, " P"]
    stderr: Float[Array, " P"]
    covariance: Float[Array, "P P"]
    residual_rms: Float[Array, ""]
    model: Float[Array, " M"]
    num_steps: Array
    converged: Array

    def as_dict(self) -> dict:
        """``{name: value}`` and ``"stderr": {name: error}`` as Python floats."""
        v, e = np.asarray(self.value), np.asarray(self.stderr)
        return {**{k: float(x) for k, x in zip(self.names, v)},
                "stderr": {k: float(x) for k, x in zip(self.names, e)}}


def _least_squares(residual, y0, args, scale, names, rtol, atol, max_steps) -> Fit:
    """Levenberg–Marquardt on ``residual(y, args)`` over ``y = θ/scale`` from `y0`, then the
    covariance of ``θ`` from the Jacobian at the optimum (forward mode)."""
    solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol)
    sol = optx.least_squares(residual, solver, y0, args=args, max_steps=max_steps, throw=False)
    y = sol.value
    r = residual(y, args)
    J = jax.jacfwd(residual)(y, args) / scale[None, :]
    M, P = r.shape[0], y.shape[0]
    sigma2 = jnp.sum(r**2) / max(M - P, 1)
    cov = sigma2 * jnp.linalg.inv(J.T @ J)
    return Fit(names=names, value=y * scale, stderr=jnp.sqrt(jnp.diag(cov)), covariance=cov,
               residual_rms=jnp.sqrt(jnp.mean(r**2)), model=r + args[-1],
               num_steps=sol.stats["num_steps"], converged=sol.result == optx.RESULTS.successful)


@eqx.filter_jit
def _fit_compression(d, height_mm, force_N, y0, scale, rtol, atol, max_steps):
    def residual(y, args):
        H, F = args
        th = y * scale
        return compression_force(d, H, th[0], th[1]) - F

    return _least_squares(residual, y0, (height_mm, force_N), scale, ("k_a_N_per_m", "r_k"),
                          rtol, atol, max_steps)


def fit_compression(d: Design, height_mm, force_N, *, k_a0: float = 100.0, r_k0: float = 1.0,
                    rtol: float = 1e-9, atol: float = 1e-12, max_steps: int = 200) -> Fit:
    """Fit ``k_a`` (N/m) and ``r_k`` to a measured compression test of one module of design
    `d`: least squares of `compression_force` against `force_N` (N, ``(K,)``, positive when
    the module pushes up) at `height_mm` (mm, ``(K,)``, strictly monotone, in test order;
    ``K >= 3``), Levenberg–Marquardt from ``(k_a0, r_k0)`` (both ``> 0``; ``k_a`` enters
    linearly, so its start matters little).

    **Returns:** a `Fit` with names ``("k_a_N_per_m", "r_k")``, its `model` the fitted force
    (N) and `residual_rms` in N."""
    H, F = _record(height_mm, force_N, COMPRESSION_COLUMNS, 3)
    if not (np.all(np.diff(H) > 0) or np.all(np.diff(H) < 0)):
        raise ValueError("height_mm must be strictly monotone (one stroke of the press, in "
                         "test order); split a loading-unloading record into its strokes")
    h = H / float(d.h0_mm)
    if h.min() <= 0 or h.max() > 2.0:
        raise ValueError(f"height_mm must lie in (0, 2 h0_mm] = (0, {2 * float(d.h0_mm):g}] "
                         f"mm, got {H.min():g} .. {H.max():g}")
    for name, v in (("k_a0", k_a0), ("r_k0", r_k0)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    scale = jnp.asarray([k_a0, r_k0])
    return _fit_compression(d, jnp.asarray(H), jnp.asarray(F), jnp.ones(2), scale,
                            jnp.asarray(rtol), jnp.asarray(atol), max_steps)


@eqx.filter_jit
def _fit_decay(d, time_s, height_mm, y0, scale, k_a, r_k, mass_g, twist, rtol, atol,
               max_steps):
    phi0, dphi = twist  # the release twist at the first height, and its rate per mm

    def residual(y, args):
        t, h = args
        s, release = y * scale
        return free_decay(d, t, s, release, k_a=k_a, r_k=r_k, mass_g=mass_g,
                          twist=phi0 + dphi * (release - h[0])) - h

    return _least_squares(residual, y0, (time_s, height_mm), scale,
                          ("damping_scale", "release_height_mm"), rtol, atol, max_steps)


def fit_free_decay(d: Design, time_s, height_mm, *, k_a, r_k, mass_g,
                   damping_scale0: float = 0.3, rtol: float = 1e-9, atol: float = 1e-12,
                   max_steps: int = 100) -> Fit:
    """Fit the damping scale ``s`` (``ζ = s a0/√n``, the ``"critical"`` rule) and the release
    height (mm) to a free-decay record of one module of design `d` (`time_s` s, non-decreasing,
    starting at the release; `height_mm` the top panel's height, mm), with `k_a` (N/m), `r_k`
    (from `fit_compression`) and the panel mass `mass_g` (g) known: least squares of
    `free_decay` from ``(damping_scale0, height_mm[0])``. The module is released from rest at
    its minimum-energy twist (`release_twist`), linearised about the first recorded height:
    exact to second order in the change of the release height, which the noise of one sample
    bounds.

    **Returns:** a `Fit` with names ``("damping_scale", "release_height_mm")``, its `model` the
    fitted height (mm) and `residual_rms` in mm."""
    t, h = _record(time_s, height_mm, DECAY_COLUMNS, 3)
    if np.any(np.diff(t) < 0):
        raise ValueError("time_s must be non-decreasing (the record in time order)")
    for name, v in (("k_a", k_a), ("r_k", r_k), ("mass_g", mass_g),
                    ("damping_scale0", damping_scale0)):
        if not (math.isfinite(float(v)) and float(v) > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    if not 0 < h[0] / float(d.h0_mm) <= 2.0:
        raise ValueError(f"the record's first height must lie in (0, 2 h0_mm], got {h[0]:g} mm")
    f = jnp.asarray
    twist = jax.jvp(lambda x: release_twist(d, x, f(float(r_k))), (f(h[0]),), (f(1.0),))
    return _fit_decay(d, f(t), f(h), jnp.ones(2), f([damping_scale0, h[0]]), f(float(k_a)),
                      f(float(r_k)), f(float(mass_g)), twist, f(rtol), f(atol), max_steps)


def _record(x, y, columns, least: int):
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.ndim != 1 or x.shape != y.shape or x.size < least:
        raise ValueError(f"{columns[0]} and {columns[1]} must be 1-D of one length >= {least}, "
                         f"got shapes {x.shape} and {y.shape}")
    for name, v in zip(columns, (x, y)):
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be finite (row {int(np.argmin(np.isfinite(v))) + 1})")
    return x, y


def read_record(path: str | Path, columns=COMPRESSION_COLUMNS) -> tuple[np.ndarray, np.ndarray]:
    """The two `columns` of a CSV file with a header row naming them (other columns are
    ignored; lines starting with ``#`` are comments), as float arrays in file order. Errors
    name the file, the column and the row."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"record not found: {path}")
    rows = [line for line in path.read_text().splitlines()
            if line.strip() and not line.lstrip().startswith("#")]
    reader = csv.reader(rows)
    header = [h.strip() for h in next(reader, [])]
    missing = [c for c in columns if c not in header]
    if missing:
        raise ValueError(f"{path}: missing column(s) {missing} (header {header}; expected "
                         f"{', '.join(columns)})")
    idx = [header.index(c) for c in columns]
    out = [[], []]
    for k, row in enumerate(reader, start=2):
        for j, (c, i) in enumerate(zip(columns, idx)):
            try:
                out[j].append(float(row[i]))
            except (ValueError, IndexError):
                raise ValueError(f"{path}: row {k} column {c}: not a number: "
                                 f"{row[i] if i < len(row) else ''!r}") from None
    return np.asarray(out[0]), np.asarray(out[1])
