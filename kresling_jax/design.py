"""Differentiable design quantities of one Kresling module.

Every quantity is a pure function ``f(mod, **options) -> Quantity`` of a `KreslingModule` whose
``value`` `jax.grad` / `jax.jacfwd` go through (with respect to the module's array fields
``delta0`` [radians], ``R0``, ``r_k``; ``n`` is static). Equilibria are differentiated
implicitly (optimistix, inside `kresling_jax.statics`), the deployment through diffrax
(forward mode, see `deployed_height`).

A quantity that does not exist for a design (no second stable state, an unstable mode, a failed
solve) is **flagged**: ``Quantity.defined`` is False and ``value`` is NaN, and
`value_and_grad` (the front end the CLI uses) raises a `ValueError` naming the quantity and the
reason instead of returning it. Nothing returns a silent NaN.

Conventions: heights ``p3`` in stress-free heights (docs/model.md); `compression` is the initial
height of a module as a fraction of its stress-free height (as in `kresling_jax.scenes`);
frequencies in the nondimensional time unit of the dynamics; energies in units of
``k_a h0²``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._checks import check_compression, check_duration, check_tolerance
from ._format import (
    DIMENSIONLESS,
    ENERGY,
    FREQUENCY,
    LENGTH,
    batch_shape,
    concrete,
    gradient_unit,
    pretty_repr,
)
from ._runtime import programs
from ._types import Array, Bool, Float
from .energy import module_energy
from .geometry import KreslingModule, chain
from .modes import lowest_frequencies, module_modes, stress_free_length_jacobian
from .simulation import Status, simulate
from .statics import StableStates, min_energy_twist, stable_states

DESIGN_PARAMS = ("delta0", "R0", "r_k")
DEFAULT_T1 = 30.0


class Quantity(eqx.Module):
    """A design quantity and whether it is defined for the design.

    **Fields:** `value` (scalar; NaN exactly where `defined` is False), `defined` (bool scalar).
    """

    value: Float[Array, ""]
    defined: Bool[Array, ""]

    def __repr__(self) -> str:
        return _repr_quantity(self)


def _flag(value, defined) -> Quantity:
    defined = jnp.asarray(defined, bool) & jnp.isfinite(value)
    # The `where` on both sides keeps NaN out of the gradient of the defined branch.
    safe = jnp.where(defined, value, 0.0)
    return Quantity(value=jnp.where(defined, safe, jnp.nan), defined=defined)


# --------------------------------------------------------------------------------------------
# Statics (stable states, barriers, compaction; docs/model.md "Quasi-static analysis")
# --------------------------------------------------------------------------------------------


def _bistable(s: StableStates):
    return s.has_other & s.ok


def compaction_ratio(mod: KreslingModule, *, states: StableStates | None = None) -> Quantity:
    """``η = h_c / h_d`` (compressed over deployed stable height, docs/model.md). Defined where the
    design is bistable (regions II-IV; 0 in region II, whose compressed state is flat)."""
    s = stable_states(mod) if states is None else states
    return _flag(s.compaction_ratio, _bistable(s))


def _barriers(s: StableStates):
    # (up, down): from the lower stable state over the saddle, and from the higher one.
    low_is_other = s.other_height < s.extended_height
    up = jnp.where(low_is_other, s.barrier_deploy, s.barrier_collapse)
    down = jnp.where(low_is_other, s.barrier_collapse, s.barrier_deploy)
    return up, down


def energy_barrier_deploy(mod: KreslingModule, *, states: StableStates | None = None) -> Quantity:
    """Energy barrier from the compressed (lower) to the deployed (higher) stable state,
    ``E_saddle - E_compressed`` (in region IV the stress-free state is the lower one).
    Defined where bistable."""
    s = stable_states(mod) if states is None else states
    return _flag(_barriers(s)[0], _bistable(s))


def energy_barrier_collapse(mod: KreslingModule, *,
                            states: StableStates | None = None) -> Quantity:
    """Energy barrier from the deployed (higher) to the compressed (lower) stable state.
    Defined where bistable."""
    s = stable_states(mod) if states is None else states
    return _flag(_barriers(s)[1], _bistable(s))


def stable_height_compressed(mod: KreslingModule, *,
                             states: StableStates | None = None) -> Quantity:
    """Height of the lower of the two stable states (``p3``). Defined where bistable."""
    s = stable_states(mod) if states is None else states
    return _flag(jnp.minimum(s.other_height, s.extended_height), _bistable(s))


def stable_height_deployed(mod: KreslingModule, *,
                           states: StableStates | None = None) -> Quantity:
    """Height of the higher stable state (1 in regions I-III). Defined where `stable_states`
    converged."""
    s = stable_states(mod) if states is None else states
    h = jnp.where(s.has_other, jnp.maximum(s.other_height, s.extended_height),
                  s.extended_height)
    return _flag(h, s.ok)


def stored_energy(mod: KreslingModule, *, compression=0.5) -> Quantity:
    """Strain energy ``E(p3)`` on the minimum-energy path at height ``p3 = compression``
    (fraction of the stress-free height, ``> 0``). Defined where the twist minimisation
    converged."""
    h = jnp.asarray(compression, jnp.result_type(mod.R0))
    phi, ok = min_energy_twist(mod, h)
    return _flag(module_energy(mod, h, phi), ok)


# --------------------------------------------------------------------------------------------
# Modal quantities (docs/model.md "Modal analysis")
# --------------------------------------------------------------------------------------------


def stress_free_stiffness(mod: KreslingModule) -> Float[Array, "6 6"]:
    """Stiffness matrix ``K`` ``(6, 6)`` of one module (base fixed) at its stress-free state in
    the coordinates ``(p1, p2, p3, γ, β, α)`` of `kresling_jax.modes`. Every truss is unstrained
    there, so the Hessian of ``U`` is exactly ``Jᵀ diag(k) J`` with ``J = ∂L/∂q`` (first
    derivatives only: cheap to compile and to differentiate in the design)."""
    dtype = jnp.result_type(mod.R0)
    J = stress_free_length_jacobian(mod)
    k = jnp.concatenate([jnp.ones(mod.n, dtype), jnp.broadcast_to(mod.r_k, (mod.n,))])
    return J.T @ (k[:, None] * J)


def stress_free_frequencies(mod: KreslingModule, *, mass=1.0):
    """Lowest axial and off-axis natural frequencies ``(ω_axial, ω_off)`` at the stress-free
    state (panel mass `mass`, default 1 as the paper's, thin-disk inertia ``m R0²/4 diag(1, 1,
    2)``). The axial ``(p3, γ)`` and off-axis ``(p1, p2, β, α)`` blocks decouple there.
    **Returns** also ``(λ_axial, λ_off)``, the eigenvalues ``ω²`` (``<= 0``: no frequency)."""
    K = stress_free_stiffness(mod)
    i0 = mass * mod.R0**2 / 4.0
    minv = 1.0 / jnp.sqrt(jnp.stack([mass + 0 * i0, mass + 0 * i0, mass + 0 * i0, 2 * i0, i0,
                                     i0]))
    A = K * minv[:, None] * minv[None, :]
    a, c, d = A[2, 2], A[2, 3], A[3, 3]
    lam_ax = 0.5 * (a + d) - jnp.sqrt(0.25 * (a - d) ** 2 + c**2)
    off = jnp.asarray([0, 1, 4, 5])
    lam_off = jnp.linalg.eigvalsh(A[off][:, off])[0]
    safe = lambda lam: jnp.sqrt(jnp.where(lam > 0, lam, 1.0))  # noqa: E731
    return safe(lam_ax), safe(lam_off), lam_ax, lam_off


def axial_frequency(mod: KreslingModule) -> Quantity:
    """Lowest axial natural frequency at the stress-free state (``p3 = 1``, ``φ = χ δ0``).
    Undefined (flagged) where it vanishes: the zero-stiffness point ``δ0 = π/2 - π/n``."""
    w, _, lam, _ = stress_free_frequencies(mod)
    return _flag(w, lam > 1e-12)


def off_axis_frequency(mod: KreslingModule) -> Quantity:
    """Lowest off-axis natural frequency at the stress-free state."""
    _, w, _, lam = stress_free_frequencies(mod)
    return _flag(w, lam > 1e-12)


def _other_frequencies(mod, s: StableStates):
    modes = module_modes(mod, s.other_height, s.other_phi)
    axial, off = lowest_frequencies(modes)
    valid = _bistable(s) & modes.stable
    return _flag(axial, valid & (axial > 0)), _flag(off, valid & (off > 0))


def axial_frequency_other(mod: KreslingModule, *,
                          states: StableStates | None = None) -> Quantity:
    """Lowest axial natural frequency at the other stable state (`kresling_jax.modes`).
    Undefined where the design is monostable or the state is unstable (e.g. the tilt of region
    II's flat state, which the bare truss model lets collapse)."""
    s = stable_states(mod) if states is None else states
    return _other_frequencies(mod, s)[0]


def off_axis_frequency_other(mod: KreslingModule, *,
                             states: StableStates | None = None) -> Quantity:
    """Lowest off-axis natural frequency at the other stable state (see
    `axial_frequency_other`)."""
    s = stable_states(mod) if states is None else states
    return _other_frequencies(mod, s)[1]


# --------------------------------------------------------------------------------------------
# Dynamics (docs/model.md "Rigid-panel dynamics"; axial model, one module or a uniform chain)
# --------------------------------------------------------------------------------------------


def chain_release_state(mod: KreslingModule, num_modules: int, compression):
    """Axial-model initial state ``(N, 4)`` of ``N`` identical modules each compressed to height
    `compression` at its minimum-energy twist, at rest (absolute heights and twists)."""
    h = jnp.asarray(compression, jnp.result_type(mod.R0))
    phi, _ = min_energy_twist(mod, h)
    k = jnp.arange(1, num_modules + 1, dtype=h.dtype)
    z = jnp.zeros_like(k)
    return jnp.stack([k * h, k * phi, z, z], axis=-1)


def release(mod: KreslingModule, compression, *, num_modules: int = 1, t1=DEFAULT_T1,
            rtol: float = 1e-10, atol: float = 1e-12,
            adjoint: diffrax.AbstractAdjoint | None = None):
    """Simulate ``num_modules`` identical modules released from rest at height `compression`
    each (axial model, base fixed) up to `t1`. `adjoint` defaults to ``diffrax.ForwardMode()``
    (exact forward-mode gradients for `jax.jacfwd`; pass ``diffrax.RecursiveCheckpointAdjoint()``
    to use `jax.grad`). **Returns:** a `kresling_jax.Solution`."""
    ch = chain(mod, num_modules)
    y0 = chain_release_state(mod, num_modules, compression)
    adjoint = diffrax.ForwardMode() if adjoint is None else adjoint
    return simulate(ch, y0, t1, model="axial", rtol=rtol, atol=atol, adjoint=adjoint,
                    max_steps=8192)


def deployed_height(mod: KreslingModule, *, compression=0.5, t1=DEFAULT_T1, rtol=1e-10,
                    atol=1e-12, adjoint=None) -> Quantity:
    """Height at time `t1` (default 30) of one module released from rest at height
    `compression` (a smooth "how deployed" measure: near 1 deployed, near the compressed stable
    height not). Defined where the integration completed without inverting the module. See
    `release` for `adjoint`."""
    sol = release(mod, compression, t1=t1, rtol=rtol, atol=atol, adjoint=adjoint)
    ok = (sol.status == Status.completed) | (sol.status == Status.settled)
    return _flag(sol.final_module_heights[0], ok & ~sol.inverted[0])


# --------------------------------------------------------------------------------------------
# Registry and gradient front end
# --------------------------------------------------------------------------------------------

QUANTITIES: dict[str, Callable[..., Quantity]] = {
    "compaction_ratio": compaction_ratio,
    "energy_barrier_deploy": energy_barrier_deploy,
    "energy_barrier_collapse": energy_barrier_collapse,
    "stable_height_compressed": stable_height_compressed,
    "stable_height_deployed": stable_height_deployed,
    "stored_energy": stored_energy,
    "axial_frequency": axial_frequency,
    "off_axis_frequency": off_axis_frequency,
    "axial_frequency_other": axial_frequency_other,
    "off_axis_frequency_other": off_axis_frequency_other,
    "deployed_height": deployed_height,
}
# Quantities that take a `compression` option.
USES_COMPRESSION = ("stored_energy", "deployed_height")


STATIC_QUANTITIES = tuple(q for q in QUANTITIES if q != "deployed_height")


def static_quantities(mod: KreslingModule, *, compression=0.5) -> dict[str, Quantity]:
    """Every quantity of `QUANTITIES` but `deployed_height` (``STATIC_QUANTITIES`` order),
    sharing one `stable_states` and one modal analysis per state."""
    s = stable_states(mod)
    out = {name: QUANTITIES[name](mod, states=s) for name in (
        "compaction_ratio", "energy_barrier_deploy", "energy_barrier_collapse",
        "stable_height_compressed", "stable_height_deployed")}
    out["stored_energy"] = stored_energy(mod, compression=compression)
    out["axial_frequency"] = axial_frequency(mod)
    out["off_axis_frequency"] = off_axis_frequency(mod)
    out["axial_frequency_other"], out["off_axis_frequency_other"] = _other_frequencies(mod, s)
    return {name: out[name] for name in STATIC_QUANTITIES}


class DesignJacobian(eqx.Module):
    """Values, flags and gradients of the ``Q`` quantities `names` w.r.t. ``(δ0 [rad], R0,
    r_k)``. **Fields:** `names` (static), `value` ``(Q,)`` (NaN where undefined), `defined`
    ``(Q,)``, `grad` ``(Q, 3)`` (0 where undefined)."""

    names: tuple[str, ...] = eqx.field(static=True)
    value: Float[Array, " Q"]
    defined: Bool[Array, " Q"]
    grad: Float[Array, "Q 3"]

    def __repr__(self) -> str:
        return _repr_design_jacobian(self)


ALL_PARAMS = ("delta0", "R0", "r_k")


def _canonical(mod: KreslingModule) -> KreslingModule:
    # Strongly typed arrays of one dtype: Python floats and weak types would each compile anew.
    dtype = jnp.result_type(float)
    fields = ("R0", "delta0", "r_k", "r_c")
    return eqx.tree_at(lambda m: tuple(getattr(m, f) for f in fields), mod,
                       tuple(jnp.asarray(getattr(mod, f), dtype).astype(dtype) for f in fields))


def design_jacobian(mod: KreslingModule, compression=0.5) -> DesignJacobian:
    """Every static quantity and its gradient w.r.t. ``(δ0, R0, r_k)`` in one compiled
    forward-mode pass (shared by `value_and_grad`, the CLI and the tests: one compilation per
    ``n`` and chirality). `compression`: height fraction for `stored_energy`."""
    mod = _canonical(mod)
    return _design_jacobian(mod, jnp.asarray(compression, mod.R0.dtype))


@eqx.filter_jit
def _design_jacobian(mod, compression):
    x = jnp.stack([jnp.asarray(getattr(mod, p), jnp.result_type(mod.R0)) for p in ALL_PARAMS])

    def f(x):
        q = static_quantities(with_params(mod, ALL_PARAMS, x), compression=compression)
        v = jnp.stack([q[k].value for k in STATIC_QUANTITIES])
        d = jnp.stack([q[k].defined for k in STATIC_QUANTITIES])
        return jnp.where(d, v, 0.0), (v, d)

    jac, (v, d) = jax.jacfwd(f, has_aux=True)(x)
    return DesignJacobian(names=STATIC_QUANTITIES, value=v, defined=d, grad=jac)


def deployed_height_jacobian(mod: KreslingModule, compression=0.5, t1=DEFAULT_T1,
                             rtol: float = 1e-10, atol: float = 1e-12):
    """`deployed_height` and its gradient w.r.t. ``(δ0, R0, r_k)`` (forward mode through the
    simulation; the program of `value_and_grad`, with every option traced). **Returns**
    ``(value, grad (3,), defined)``."""
    mod = _canonical(mod)
    dtype = mod.R0.dtype
    opts = _GradOptions(name="deployed_height", params=ALL_PARAMS,
                        compression=jnp.asarray(compression, dtype), t1=jnp.asarray(t1, dtype),
                        rtol=jnp.asarray(rtol, dtype), atol=jnp.asarray(atol, dtype))
    return _value_and_jacobian((mod, opts))


def with_params(base: KreslingModule, params: Sequence[str], x) -> KreslingModule:
    """`base` with its design parameters `params` (names of ``DESIGN_PARAMS``; ``delta0`` in
    radians) set to the entries of `x` ``(P,)`` (traced values allowed)."""
    x = jnp.asarray(x)
    leaves = tuple(x[i].astype(jnp.result_type(getattr(base, p))) for i, p in enumerate(params))
    return eqx.tree_at(lambda m: tuple(getattr(m, p) for p in params), base, leaves)


def check_params(params: Sequence[str]) -> tuple[str, ...]:
    params = tuple(params)
    bad = [p for p in params if p not in DESIGN_PARAMS]
    if bad or not params or len(set(params)) != len(params):
        raise ValueError(f"params must be distinct names from {DESIGN_PARAMS}, got {params}")
    return params


def _quantity_fn(name):
    if name not in QUANTITIES:
        raise ValueError(f"unknown quantity {name!r}; known: {', '.join(QUANTITIES)}")
    return QUANTITIES[name]


class QuantityGrad(eqx.Module):
    """Value and gradient of a design quantity.

    **Fields:** `name` (static), `params` (static tuple of parameter names), `value` (scalar),
    `grad` ``(P,)`` (per unit of each parameter: per **radian** for ``delta0``), `defined`.
    """

    name: str = eqx.field(static=True)
    params: tuple[str, ...] = eqx.field(static=True)
    value: Float[Array, ""]
    grad: Float[Array, " P"]
    defined: Bool[Array, ""]

    def __repr__(self) -> str:
        return _repr_quantity_grad(self)


class _GradOptions(eqx.Module):
    """What `value_and_grad`'s program differentiates: static choices, traced options (one
    program serves every compression, duration and tolerance)."""

    name: str = eqx.field(static=True)
    params: tuple[str, ...] = eqx.field(static=True)
    compression: Float[Array, ""]
    t1: Float[Array, ""]
    rtol: Float[Array, ""]
    atol: Float[Array, ""]


@eqx.filter_jit
def _value_and_jacobian(args: tuple[KreslingModule, _GradOptions]):
    mod, opt = args
    x = jnp.stack([jnp.asarray(getattr(mod, p), mod.R0.dtype) for p in opt.params])

    def f(x):
        m = with_params(mod, opt.params, x)
        if opt.name == "deployed_height":
            q = deployed_height(m, compression=opt.compression, t1=opt.t1, rtol=opt.rtol,
                                atol=opt.atol)
        elif opt.name in USES_COMPRESSION:
            q = QUANTITIES[opt.name](m, compression=opt.compression)
        else:
            q = QUANTITIES[opt.name](m)
        return jnp.where(q.defined, q.value, 0.0), (q.value, q.defined)

    jac, (v, d) = jax.jacfwd(f, has_aux=True)(x)
    return v, jac, d


def value_and_grad(name: str, mod: KreslingModule, *, params: Sequence[str] = ("delta0", "R0"),
                   throw: bool = True, **options) -> QuantityGrad:
    """Value and gradient (forward mode, `jax.jacfwd`) of the quantity `name` of `QUANTITIES`
    with respect to `params` of `mod` (``delta0`` radians), in one compiled program for that
    quantity and parameter set (for ``deployed_height`` the program of
    `deployed_height_jacobian`; the static quantities are those `design_jacobian`
    differentiates all at once).

    **Arguments:** `name`; `mod` a `KreslingModule`; `params` (default ``("delta0", "R0")``);
    `throw` (default True): raise a `ValueError` where the quantity is undefined; `options`: the
    quantity's keyword options (e.g. ``compression``, ``t1``).

    **Returns:** a `QuantityGrad`.
    """
    _quantity_fn(name)
    params = check_params(params)
    for key in options:
        if key not in ("compression", "t1", "rtol", "atol"):
            raise ValueError(f"unknown option {key!r} for quantity {name!r}")
    if "compression" in options and name not in USES_COMPRESSION:
        raise ValueError(f"quantity {name!r} takes no compression")
    if "compression" in options:
        check_compression("compression", options["compression"])
    if name != "deployed_height" and ("t1" in options or "rtol" in options
                                      or "atol" in options):
        raise ValueError(f"quantity {name!r} takes no t1/rtol/atol")
    for key in ("rtol", "atol"):
        if key in options:
            check_tolerance(key, options[key])
    if "t1" in options:
        check_duration("t1", options["t1"])
    mod = _canonical(mod)
    dtype = mod.R0.dtype
    opts = _GradOptions(
        name=name, params=params,
        compression=jnp.asarray(options.get("compression", 0.5), dtype),
        t1=jnp.asarray(options.get("t1", DEFAULT_T1), dtype),
        rtol=jnp.asarray(options.get("rtol", 1e-10), dtype),
        atol=jnp.asarray(options.get("atol", 1e-12), dtype))
    # One program per quantity and parameter set, kept serialized between processes when the
    # compilation cache is on (`kresling_jax._runtime.programs`).
    value, jac, defined = programs.call("value_and_grad", _value_and_jacobian, (mod, opts))
    if throw and not bool(defined):
        raise ValueError(
            f"quantity {name!r} is undefined at delta0 = {math.degrees(float(mod.delta0)):.6g} "
            f"deg, R0 = {float(mod.R0):.6g}, r_k = {float(mod.r_k):.6g}: "
            + _why_undefined(name))
    return QuantityGrad(name=name, params=params, value=value, grad=jac, defined=defined)


def _why_undefined(name: str) -> str:
    if name in ("axial_frequency", "off_axis_frequency"):
        return "the mode has no positive frequency (zero-stiffness point or unstable)"
    if name == "stored_energy":
        return "the twist minimisation did not converge"
    if name == "deployed_height":
        return "the simulation did not complete or the module inverted"
    if name == "stable_height_deployed":
        return "the stable-state search did not converge"
    return ("the design is not bistable (no second stable state, region I), the state is "
            "unstable, or the stable-state search did not converge")


def quantity_names() -> list[str]:
    """Names of `QUANTITIES`, in registry order."""
    return list(QUANTITIES)


# Readable summaries (`__repr__` of the result classes above)

# Design quantities of `kresling_jax.design.QUANTITIES`: (one-line description, unit of value).
QUANTITY_INFO: dict[str, tuple[str, str]] = {
    "compaction_ratio": (
        "compaction ratio h_c/h_d: lower over higher stable height (bistable designs)",
        DIMENSIONLESS),
    "energy_barrier_deploy": (
        "energy barrier from the compressed to the deployed stable state", ENERGY),
    "energy_barrier_collapse": (
        "energy barrier from the deployed to the compressed stable state", ENERGY),
    "stable_height_compressed": ("height of the lower stable state (bistable designs)", LENGTH),
    "stable_height_deployed": ("height of the higher stable state", LENGTH),
    "stored_energy": (
        "strain energy on the minimum-energy path at height = compression", ENERGY),
    "axial_frequency": (
        "lowest axial angular frequency (rad per time unit) at the stress-free state",
        FREQUENCY),
    "off_axis_frequency": (
        "lowest off-axis angular frequency (rad per time unit) at the stress-free state",
        FREQUENCY),
    "axial_frequency_other": (
        "lowest axial angular frequency (rad per time unit) at the other stable state",
        FREQUENCY),
    "off_axis_frequency_other": (
        "lowest off-axis angular frequency (rad per time unit) at the other stable state",
        FREQUENCY),
    "deployed_height": (
        "height at t1 of one module released from rest at height = compression", LENGTH),
}


def _repr_quantity(q) -> str:
    return pretty_repr(q, [("value", None), ("defined", None)],
                       notes=["(the unit is the quantity's: see kresling_jax.design)"])


def _repr_quantity_grad(g) -> str:
    desc, unit = QUANTITY_INFO.get(g.name, ("", None))
    fields = [("value", unit)]
    for i, p in enumerate(g.params):
        fields.append((f"d/d({p})", gradient_unit(unit, p),
                       lambda i=i: np.asarray(concrete(g.grad))[..., i]
                       if concrete(g.grad) is not None else g.grad))
    fields.append(("defined", None))
    batch = batch_shape(g.value)
    title = f"QuantityGrad {g.name}" + (f", batch {batch}" if batch else "")
    d = concrete(g.defined)
    if d is not None and not bool(np.all(d)):
        title += " (UNDEFINED where defined is False: value NaN, gradient 0)"
    return pretty_repr(g, fields, title=title, notes=[desc] if desc else [])


def _repr_design_jacobian(dj) -> str:
    params = ("delta0", "R0", "r_k")
    fields = []
    for k, name in enumerate(dj.names):
        unit = QUANTITY_INFO.get(name, ("", None))[1]
        fields.append((name, unit, lambda k=k: np.asarray(concrete(dj.value))[..., k]))
        for i, p in enumerate(params):
            fields.append((f"  d/d({p})", gradient_unit(unit, p),
                           lambda k=k, i=i: np.asarray(concrete(dj.grad))[..., k, i]))
        fields.append(("  defined", None, lambda k=k: np.asarray(concrete(dj.defined))[..., k]))
    return pretty_repr(dj, fields, title="DesignJacobian (value, then its gradient)")


__all__ = [
    "ALL_PARAMS", "DESIGN_PARAMS", "DesignJacobian", "QUANTITIES", "STATIC_QUANTITIES",
    "deployed_height_jacobian", "design_jacobian", "static_quantities", "stress_free_frequencies",
    "stress_free_stiffness", "Quantity", "QuantityGrad", "axial_frequency",
    "axial_frequency_other", "chain_release_state", "check_params", "compaction_ratio",
    "deployed_height", "energy_barrier_collapse", "energy_barrier_deploy", "off_axis_frequency",
    "off_axis_frequency_other", "quantity_names", "release", "stable_height_compressed",
    "stable_height_deployed", "stored_energy", "value_and_grad", "with_params",
]
