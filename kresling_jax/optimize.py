"""Gradient-based design optimisation with box bounds and inequality constraints.

Problem: minimise ``f(x)`` subject to ``g(x) <= 0`` (``M`` constraints) and
``lo <= x <= hi``, where ``x`` are design parameters of a `KreslingModule` (``delta0`` in
**radians**, ``R0``, ``r_k``) and ``f, g`` are written in terms of `kresling_jax.design`
quantities.

Method: an augmented-Lagrangian outer loop (Powell-Hestenes-Rockafellar for inequalities,
``L = f + (1/2μ) Σ [max(0, λ + μ g)² - λ²]``, ``λ ← max(0, λ + μ g)``, ``μ ← 10 μ`` while the
violation does not shrink by 4) around an optimistix BFGS inner solve in the unbounded variable
``z`` of the smooth reparametrisation ``x = lo + (hi - lo)(1 + sin z)/2``. The design never
leaves the box (so the statics are only evaluated where they were set up), and an optimum on a
bound is a regular stationary point in ``z``. Starting points are solved together (`vmap`), one
compilation per problem. Scale ``f`` and ``g`` to order 1 (e.g. ``g = barrier / B_max - 1``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ._checks import check_delta0, check_real
from ._format import ANGLE, DIMENSIONLESS, LENGTH, concrete, pretty_repr
from ._types import Array, Bool, Float
from .design import check_params, with_params
from .geometry import KreslingModule


class OptimizeResult(eqx.Module):
    """Result of `optimize`, one row per starting point (``S`` starts, ``P`` parameters,
    ``M`` constraints, ``K`` outer iterations; ``delta0`` in radians).

    **Fields:**

    - `params`: parameter names (static).
    - `x`: ``(S, P)`` optimum per start; `objective` ``(S,)``; `constraints` ``(S, M)``
      (``<= 0`` feasible); `multipliers` ``(S, M)``.
    - `history_x` ``(K+1, S, P)``, `history_objective` ``(K+1, S)``,
      `history_constraints` ``(K+1, S, M)``: the start and every outer iteration.
    - `converged` ``(S,)``: feasible within `ctol`, the design moved less than `xtol`, and
      the last inner BFGS solve converged.
    - `num_inner_steps` ``(S,)``: BFGS steps in all.
    - `best`: index of the best converged start (lowest objective; ``-1`` if none).
    - `message`: what happened, in words (static).
    """

    params: tuple[str, ...] = eqx.field(static=True)
    x: Float[Array, "S P"]
    objective: Float[Array, " S"]
    constraints: Float[Array, "S M"]
    multipliers: Float[Array, "S M"]
    history_x: Float[Array, "K S P"]
    history_objective: Float[Array, "K S"]
    history_constraints: Float[Array, "K S M"]
    converged: Bool[Array, " S"]
    num_inner_steps: Array
    best: int = eqx.field(static=True)
    message: str = eqx.field(static=True)

    @property
    def optimum(self) -> Float[Array, " P"]:
        """``x`` of the best converged start (raises if none converged)."""
        if self.best < 0:
            raise ValueError(f"no start converged: {self.message}")
        return self.x[self.best]

    @property
    def num_iterations(self) -> int:
        return int(self.history_x.shape[0] - 1)

    def __repr__(self) -> str:
        return _repr_optimize_result(self)


def _to_x(z, lo, hi):
    return lo + (hi - lo) * 0.5 * (1.0 + jnp.sin(z))


def _to_z(x, lo, hi):
    u = jnp.clip(2.0 * (x - lo) / (hi - lo) - 1.0, -1.0, 1.0)
    return jnp.arcsin(u)


def _evaluate(fn, base, params, args, x):
    f, g = fn(with_params(base, params, x), args)
    return jnp.asarray(f), jnp.atleast_1d(jnp.asarray(g))


@eqx.filter_jit
def _inner(fn, base, params, args, z0, lam, mu, lo, hi, rtol, atol, max_steps):
    def lagrangian(z, multipliers):
        lam, mu = multipliers
        f, g = _evaluate(fn, base, params, args, _to_x(z, lo, hi))
        shifted = jax.nn.relu(lam + mu * g)
        return f + jnp.sum(shifted**2 - lam**2) / (2.0 * mu)

    def one(z0, lam, mu):
        solver = optx.BFGS(rtol=rtol, atol=atol)
        sol = optx.minimise(lagrangian, solver, z0, args=(lam, mu), throw=False,
                            max_steps=max_steps)
        return sol.value, sol.result == optx.RESULTS.successful, sol.stats["num_steps"]

    z, ok, steps = jax.vmap(one)(z0, lam, mu)
    x = _to_x(z, lo, hi)
    f, g = jax.vmap(lambda x: _evaluate(fn, base, params, args, x))(x)
    return z, x, f, g, ok, steps


def optimize(
    fn: Callable[[KreslingModule, object], tuple],
    *,
    x0: Sequence[Sequence[float]] | Float[Array, "S P"],
    bounds: Sequence[tuple[float, float]],
    base: KreslingModule,
    params: Sequence[str] = ("delta0", "R0"),
    args=None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    ctol: float = 1e-6,
    xtol: float = 1e-6,
    mu0: float = 10.0,
    max_outer: int = 12,
    max_inner_steps: int = 200,
) -> OptimizeResult:
    """Minimise ``f`` subject to ``g <= 0`` and box bounds, from one or more starts.

    **Arguments:**

    - `fn`: ``fn(mod, args) -> (f, g)``, the objective (scalar) and the constraint values
      ``(M,)`` (``g <= 0`` feasible; ``M = 0`` allowed: return ``jnp.zeros(0)``) of the module
      `mod` (the `base` with `params` set). Pass problem data through `args` (a pytree of
      arrays), not by closure, so that one compilation serves every value.
    - `x0`: ``(S, P)`` starting points (or ``(P,)`` for one), strictly inside `bounds`.
    - `bounds`: ``P`` pairs ``(lo, hi)`` with ``lo < hi`` (radians for ``delta0``), within the
      parameter's allowed range (docs/model.md, "Allowed ranges": ``δ0`` in ``[0, π − 2π/n)``,
      ``R0``, ``r_k`` ``> 0``, ``r_c >= 0``).
    - `base`: the module whose other fields are held fixed (``n`` is always fixed).
    - `params`: names of the design parameters, default ``("delta0", "R0")``.
    - `rtol`, `atol`: BFGS tolerances (inner solve); `ctol`: feasibility tolerance on ``g``;
      `xtol`: outer-iteration step tolerance on ``x`` relative to the bound widths; `mu0`:
      initial penalty; `max_outer`, `max_inner_steps`: iteration budgets.

    **Returns:** an `OptimizeResult`; `converged` False (and `message` saying why) where a start
    did not converge. Nothing is thrown.
    """
    params = check_params(params)
    P = len(params)
    dtype = jnp.result_type(base.R0)
    b = np.asarray(bounds, dtype=float)
    if b.shape != (P, 2):
        raise ValueError(f"bounds must have shape ({P}, 2) for params {params}, got {b.shape}")
    if not np.all(np.isfinite(b)) or np.any(b[:, 0] >= b[:, 1]):
        raise ValueError(f"bounds must be finite with lo < hi, got {b.tolist()}")
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    if x0.shape[1] != P:
        raise ValueError(f"x0 must have {P} columns (params {params}), got shape {x0.shape}")
    for i, name in enumerate(params):  # the box within each parameter's allowed range
        if name == "delta0":
            check_delta0("bounds (delta0)", b[i], base.n)
        elif name in ("R0", "r_k"):
            check_real(f"bounds ({name})", b[i], low=0.0, low_open=True)
        elif name == "r_c":
            check_real(f"bounds ({name})", b[i], low=0.0)
    if np.any(x0 <= b[:, 0]) or np.any(x0 >= b[:, 1]):
        raise ValueError(f"x0 must lie strictly inside bounds {b.tolist()}, got {x0.tolist()}")
    for name, v in (("rtol", rtol), ("atol", atol), ("ctol", ctol), ("xtol", xtol),
                    ("mu0", mu0)):
        if not v > 0:
            raise ValueError(f"{name} must be > 0, got {v!r}")
    lo, hi = jnp.asarray(b[:, 0], dtype), jnp.asarray(b[:, 1], dtype)
    S = x0.shape[0]
    x = jnp.asarray(x0, dtype)
    z = jax.vmap(lambda x: _to_z(x, lo, hi))(x)
    f, g = jax.vmap(lambda x: _evaluate(fn, base, params, args, x))(x)
    M = g.shape[1]
    lam = jnp.zeros((S, M), dtype)
    mu = jnp.full((S,), mu0, dtype)
    hx, hf, hg = [np.asarray(x)], [np.asarray(f)], [np.asarray(g)]
    done = np.zeros(S, bool)
    steps_total = np.zeros(S, int)
    inner_ok = np.zeros(S, bool)
    width = np.asarray(hi - lo)
    viol_prev = np.full(S, np.inf)
    for _ in range(max_outer):
        z_new, x_new, f_new, g_new, ok, steps = _inner(
            fn, base, params, args, z, lam, mu, lo, hi, jnp.asarray(rtol, dtype),
            jnp.asarray(atol, dtype), max_inner_steps)
        keep = jnp.asarray(done)
        z = jnp.where(keep[:, None], z, z_new)
        dx = np.max(np.abs(np.asarray(x_new - x)) / width, axis=1)
        x = jnp.where(keep[:, None], x, x_new)
        f = jnp.where(keep, f, f_new)
        g = jnp.where(keep[:, None], g, g_new)
        steps_total += np.where(done, 0, np.asarray(steps))
        inner_ok = np.where(done, inner_ok, np.asarray(ok))
        hx.append(np.asarray(x))
        hf.append(np.asarray(f))
        hg.append(np.asarray(g))
        gn = np.asarray(g)
        viol = np.max(np.maximum(gn, 0.0), axis=1, initial=0.0)
        done = done | ((viol <= ctol) & (dx <= xtol) & inner_ok)
        if np.all(done):
            break
        lam_new = jax.nn.relu(lam + mu[:, None] * g)
        lam = jnp.where(jnp.asarray(done)[:, None], lam, lam_new)
        grow = (viol > 0.25 * viol_prev) & (viol > ctol) & ~done
        mu = jnp.where(jnp.asarray(grow), 10.0 * mu, mu)
        viol_prev = np.where(done, viol_prev, viol)
    fv = np.asarray(f)
    best = int(np.argmin(np.where(done, fv, np.inf))) if np.any(done) else -1
    if np.all(done):
        message = f"all {S} starts converged"
    else:
        bad = np.nonzero(~done)[0].tolist()
        why = []
        for s in bad:
            gs = np.asarray(g)[s]
            reason = ("infeasible" if np.max(gs, initial=-np.inf) > ctol else
                      "inner BFGS did not converge" if not inner_ok[s] else
                      "still moving")
            why.append(f"start {s}: {reason}")
        message = (f"{S - len(bad)} of {S} starts converged after {max_outer} outer "
                   f"iterations; " + "; ".join(why))
    return OptimizeResult(
        params=params, x=x, objective=f, constraints=g, multipliers=lam,
        history_x=jnp.asarray(np.stack(hx)), history_objective=jnp.asarray(np.stack(hf)),
        history_constraints=jnp.asarray(np.stack(hg)), converged=jnp.asarray(done),
        num_inner_steps=jnp.asarray(steps_total), best=best, message=message)


# Readable summaries (`__repr__` of the result classes above)

def _repr_optimize_result(r) -> str:
    title = f"OptimizeResult (params {', '.join(r.params)}): {r.message}"
    fields = []
    for i, p in enumerate(r.params):
        fields.append((f"x[{p}]", ANGLE if p == "delta0" else
                       (LENGTH if p == "R0" else DIMENSIONLESS),
                       lambda i=i: np.asarray(concrete(r.x))[..., i]))
    fields += [("objective", None), ("constraints", "(<= 0 feasible)"), ("multipliers", None),
               ("converged", None), ("best", None, lambda: r.best),
               ("num_iterations", None, lambda: int(np.shape(r.history_x)[0]) - 1),
               ("num_inner_steps", None)]
    notes = ["one row per starting point"]
    return pretty_repr(r, fields, title=title, notes=notes)
