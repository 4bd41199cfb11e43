"""The minimum-energy deployment path of one module: the twist that minimises the strain energy
at a prescribed height (`min_energy_twist`) and the path `energy_path` (radians)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from .._format import (
    ANGLE,
    DIMENSIONLESS,
    ENERGY,
    LENGTH,
    UNITS_LEGEND,
    batch_shape,
    pretty_repr,
)
from .._types import Array, Bool, Float
from ..energy import axial_lengths, module_energy
from ..geometry import KreslingModule

DEFAULT_TWIST_GRID = 361


def _as_positive(mod: KreslingModule) -> KreslingModule:
    # E(φ; χ) = E(χ φ; +1): solve in the right-handed convention and map back.
    return KreslingModule(n=mod.n, R0=mod.R0, delta0=mod.delta0, r_k=mod.r_k, r_c=mod.r_c,
                          chirality=1)


def _strong(x, like):
    """`x` as a strongly typed array of ``result_type(like, x)``: a Python number, a NumPy
    scalar and an array of one value then reach a jitted function alike (equinox's
    `filter_jit` keeps Python numbers static, so each value would compile a program of its
    own, and a weak type another). The dtype is the one the function computes in anyway."""
    return jnp.asarray(x, dtype=jnp.result_type(like, x))


def min_energy_twist(
    mod: KreslingModule, height, *, num_grid: int = DEFAULT_TWIST_GRID, rtol: float | None = None
) -> tuple[Float[Array, ""], Bool[Array, ""]]:
    """Relative twist ``φ*`` (radians) minimising a module's strain energy at height ``h``.

    A global search on a grid of `num_grid` twists over ``(-π, π]`` picks the deepest well (the
    energy can have several local minima in ``φ``), then Newton's method on ``∂E/∂φ = 0``
    (optimistix) refines it. Differentiable in the design and in ``h`` by implicit
    differentiation. Scalar `height`; `jax.vmap` it for many heights.

    **Returns:** ``(phi, ok)``: the twist and whether the refinement converged to a minimum in the
    grid cell's neighbourhood (``ok = False`` means ``phi`` is not to be trusted).

    One compiled program serves every height (Python number, NumPy scalar or array).
    """
    return _min_energy_twist(mod, _strong(height, mod.R0), num_grid=num_grid, rtol=rtol)


@eqx.filter_jit
def _min_energy_twist(mod: KreslingModule, height, *, num_grid: int, rtol: float | None):
    pos = _as_positive(mod)
    height = jnp.asarray(height, dtype=jnp.result_type(mod.R0, height))
    dtype = height.dtype
    if rtol is None:
        rtol = 1e-12 if dtype == jnp.float64 else 1e-6
    grid = jnp.linspace(-jnp.pi, jnp.pi, num_grid, dtype=dtype)
    e_grid = module_energy(jax.lax.stop_gradient(pos), jax.lax.stop_gradient(height), grid)
    psi0 = jax.lax.stop_gradient(grid[jnp.argmin(e_grid)])

    def dE(psi, args):
        m, h = args
        return jax.grad(module_energy, argnums=2)(m, h, psi)

    sol = optx.root_find(dE, optx.Newton(rtol=rtol, atol=rtol), psi0, args=(pos, height),
                         throw=False, max_steps=64)
    psi = sol.value
    spacing = 2 * jnp.pi / (num_grid - 1)
    curvature = jax.grad(jax.grad(module_energy, argnums=2), argnums=2)(pos, height, psi)
    ok = (sol.result == optx.RESULTS.successful) & (jnp.abs(psi - psi0) <= 2 * spacing)
    ok = ok & (curvature >= 0) & jnp.isfinite(psi)
    return mod.chirality * psi, ok


class PathPoint(eqx.Module):
    """A point (or, batched, points) of the minimum-energy path of one module.

    **Fields** (shape ``(...)`` of the heights given):

    - `height`: prescribed height ``p3``.
    - `phi`: minimising relative twist ``φ*`` (radians).
    - `gamma`: ``φ* - χ δ0`` (radians; docs/model.md's ``γ``, 0 at the stress-free state).
    - `energy`: strain energy ``E(p3)``.
    - `strain_vertical`, `strain_diagonal`: ``Δa/a0`` and ``Δb/b0``.
    - `ok`: the minimisation converged.
    """

    height: Float[Array, "..."]
    phi: Float[Array, "..."]
    gamma: Float[Array, "..."]
    energy: Float[Array, "..."]
    strain_vertical: Float[Array, "..."]
    strain_diagonal: Float[Array, "..."]
    ok: Bool[Array, "..."]

    def __repr__(self) -> str:
        return _repr_path_point(self)


def energy_path(mod: KreslingModule, heights: Float[Array, "..."], **kwargs) -> PathPoint:
    """The minimum-energy path ``φ*(p3)``, ``E(p3)`` and truss strains at the given heights
    (any shape). Keyword arguments go to `min_energy_twist`."""
    heights = jnp.asarray(heights)
    flat = heights.reshape(-1)
    phi, ok = jax.vmap(lambda h: min_energy_twist(mod, h, **kwargs))(flat)
    phi, ok = phi.reshape(heights.shape), ok.reshape(heights.shape)
    La, Lb = axial_lengths(mod.n, mod.R0, mod.chirality, heights, phi)
    return PathPoint(
        height=heights,
        phi=phi,
        gamma=phi - mod.chirality * mod.delta0,
        energy=module_energy(mod, heights, phi),
        strain_vertical=La / mod.a0 - 1.0,
        strain_diagonal=Lb / mod.b0 - 1.0,
        ok=ok,
    )


def _repr_path_point(p) -> str:
    batch = batch_shape(p.height)
    title = "PathPoint (minimum-energy path)" + (f", shape {batch}" if batch else "")
    fields = [("height", LENGTH), ("phi", ANGLE), ("gamma", ANGLE), ("energy", ENERGY),
              ("strain_vertical", DIMENSIONLESS), ("strain_diagonal", DIMENSIONLESS),
              ("ok", None)]
    return pretty_repr(p, fields, title=title, notes=[UNITS_LEGEND])
