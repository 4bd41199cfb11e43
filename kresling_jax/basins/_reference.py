"""An independent reference route for single-module cells (validation and benchmarks): the
axial equations of motion written from docs/model.md's truss forces on explicit node positions
in NumPy, and `scipy.integrate.solve_ivp` with a terminal event at the energy criterion."""

from __future__ import annotations

import math

import numpy as np


def numpy_axial_rhs(t, y, n, R0, delta0, r_k=1.0, r_c=1.0, damping=1.0):
    """``dy/dt`` of one module's axial motion, ``y = [h, φ, ḣ, φ̇]`` (radians), written from
    docs/model.md's truss forces on explicit node positions in NumPy (independent of the JAX code;
    mass 1, critical damping times `damping`)."""
    del t
    h, phi, hd, phid = y
    theta = 2.0 * np.pi * np.arange(n) / n
    A = np.stack([R0 * np.cos(theta), R0 * np.sin(theta), np.zeros(n)], -1)
    B = np.stack([R0 * np.cos(theta + phi), R0 * np.sin(theta + phi), np.full(n, h)], -1)
    Bd = np.stack([-R0 * np.sin(theta + phi) * phid, R0 * np.cos(theta + phi) * phid,
                   np.full(n, hd)], -1)
    a0 = math.sqrt(1 + 2 * R0**2 * (1 - math.cos(delta0)))
    b0 = math.sqrt(1 + 2 * R0**2 * (1 - math.cos(delta0 + 2 * math.pi / n)))
    zeta = damping * a0 / math.sqrt(n)
    force = np.zeros((n, 3))
    for upper, rest, k, c in ((B, a0, 1.0, 1.0), (np.roll(B, -1, 0), b0, r_k, r_c)):
        vel = Bd if upper is B else np.roll(Bd, -1, 0)
        d = upper - A
        L = np.linalg.norm(d, axis=1)
        e = d / L[:, None]
        f = -(k * (L - rest) + 2 * zeta * c * np.sum(vel * e, 1))[:, None] * e
        force += f if upper is B else np.roll(f, 1, 0)  # force on the upper node it ends at
    Bc = B - np.array([0.0, 0.0, h])
    torque = np.sum(Bc[:, 0] * force[:, 1] - Bc[:, 1] * force[:, 0])
    return np.array([hd, phid, np.sum(force[:, 2]), torque / (0.5 * R0**2)])


def numpy_axial_energy(y, n, R0, delta0, r_k=1.0):
    """Total energy of `numpy_axial_rhs`'s state (NumPy)."""
    h, phi, hd, phid = y
    a0 = math.sqrt(1 + 2 * R0**2 * (1 - math.cos(delta0)))
    b0 = math.sqrt(1 + 2 * R0**2 * (1 - math.cos(delta0 + 2 * math.pi / n)))
    La = math.sqrt(h * h + 2 * R0**2 * (1 - math.cos(phi)))
    Lb = math.sqrt(h * h + 2 * R0**2 * (1 - math.cos(phi + 2 * math.pi / n)))
    U = 0.5 * n * ((La - a0) ** 2 + r_k * (Lb - b0) ** 2)
    return U + 0.5 * hd**2 + 0.25 * R0**2 * phid**2


def scipy_cell(y0, *, n, R0, delta0, saddle_height, barrier, ext_above=True, r_k=1.0,
               r_c=1.0, damping=1.0, t1=1000.0, rtol=1e-6, atol=1e-8):
    """The classical route for one single-module cell: `scipy.integrate.solve_ivp` (RK45, the
    analogue of MATLAB's ``ode45``) of `numpy_axial_rhs` from ``y0 = [h, φ, 0, 0]`` with a
    terminal event at the energy criterion. **Returns** ``(label, t_final, num_fevals)`` with
    label 1 / 0 / -1 as `BasinMap.labels`."""
    from scipy.integrate import solve_ivp

    def label_of(y):
        return int((abs(y[0]) > saddle_height) == ext_above)

    if numpy_axial_energy(y0, n, R0, delta0, r_k) < barrier:
        return label_of(y0), 0.0, 0

    def event(t, y, *args):
        return numpy_axial_energy(y, n, R0, delta0, r_k) - barrier

    event.terminal, event.direction = True, -1
    sol = solve_ivp(numpy_axial_rhs, (0.0, t1), np.asarray(y0, float), method="RK45",
                    rtol=rtol, atol=atol, events=event, args=(n, R0, delta0, r_k, r_c, damping))
    if sol.status != 1:
        return -1, float(sol.t[-1]), int(sol.nfev)
    return label_of(sol.y_events[0][0]), float(sol.t_events[0][0]), int(sol.nfev)
