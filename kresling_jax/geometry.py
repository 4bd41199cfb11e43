"""Geometry of Kresling modules and chains (docs/model.md, "Geometry of one module", "Chains of
modules").

Everything is nondimensional: the stress-free module height is ``h0 = 1``, the vertical truss
stiffness ``k_a = 1`` and, by default, the panel mass ``m = 1``. **Angles are in radians** in the
whole Python API (only the CLI and TOML scene files speak degrees, and say so).

Conventions (each one is a parameter; the default is stated):

- Node ``i`` (``i = 0 .. n-1``) of every panel sits, in that panel's body frame, at
  ``R0 (cos 2πi/n, sin 2πi/n, 0)``. A panel's pose is its centre ``p`` and rotation ``R``.
  (docs/model.md writes the upper panel's nodes with the twist ``δ0`` built in and ``R = I`` at
  rest; here the twist lives in the pose instead, so that one body frame serves both modules a
  panel belongs to. docs/model.md's twist ``γ`` of one module is our ``twist - δ0``.)
- **Chirality** ``χ = +1`` (default): the upper panel of a module is twisted by ``+δ0`` at rest and
  the diagonal truss joins lower node ``i`` to upper node ``i + 1``. ``χ = -1`` is the mirror image
  (twist ``-δ0``, diagonal to node ``i - 1``). A chain may alternate chiralities.
- **Damping rule**: readings of "a module held only by its vertical trusses is critically damped"
  (`DAMPING_RULES`; ``s = damping_scale``):

  - ``"critical"`` (default): ``ζ = s · a0 / √n``. The ``n`` vertical trusses of rest length
    ``a0`` are inclined; in linearised axial motion with the twist held their stiffness is
    ``n/a0²`` and their damping ``2ζ n/a0²``, critical at ``ζ = a0/√n`` (docs/model.md,
    "Defaults"; derived in ``tests/test_geometry.py``).
  - ``"upright"``: ``ζ = s / √n``, the same with the trusses taken as upright (``a0 = 1``).
  - ``"axial_mode"`` and ``"folding_mode"``: critical damping of one of the two axisymmetric modes
    of one intact module at its stress-free state with the twist free (all ``2n`` trusses, height
    and twist coupled). There, with no pre-stress, ``K = n Σ_f k_f ∇L_f ∇L_fᵀ`` and the Rayleigh
    matrix ``C = 2ζ n Σ_f c_f ∇L_f ∇L_fᵀ`` (``f`` the two truss families, ``∇`` over
    ``(h, φ)``, ``k = (1, r_k)``, ``c = (1, r_c)``), so for ``r_c = r_k`` ``C = 2ζ K`` and mode
    ``i`` of ``(K, M)``, ``M = diag(m, I_zz)``, is critically damped at ``ζ = 1/ω_i``.
    ``"axial_mode"`` takes the upper frequency (the truss-stretching mode, the one that becomes
    the axial mode of ``"critical"`` as the twist is held, ``I_zz → ∞``): ``ζ = s/ω_axial``;
    ``"folding_mode"`` the lower one (the folding motion of the module, near a mechanism in the
    bistable range): ``ζ = s/ω_fold``. For ``r_c ≠ r_k`` the modes do not decouple and these
    values are the same formulas, no longer exactly critical.
  - ``"absolute"``: ``ζ = s``.
- **Mass** ``m = (ρ/ρ0) π R0²``; the default ``ρ/ρ0 = 1/(π R0²)`` gives ``m = 1`` (the paper's).
  **Inertia** (`INERTIA_RULES`): ``"disk"`` (default), a thin uniform disk of radius ``R0``,
  ``I_B = m R0²/4 · diag(1, 1, 2)``; ``"ring"``, the mass at the rim (at the nodes),
  ``I_B = m R0²/2 · diag(1, 1, 2)``.
- **Panel contact** is off by default (``contact_stiffness = 0``). When on, a module whose panels
  come closer than ``thickness`` is pushed apart by ``½ k_c Σ max(t0 - d, 0)²`` over its nodes'
  distances ``d`` to the other panel's plane (see `kresling_jax.energy.contact_energy`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._checks import check_delta0, check_real, check_sides, is_traced
from ._types import Array, Float, Int, RealLike

DAMPING_RULES = ("critical", "upright", "axial_mode", "folding_mode", "absolute")
# I_B = factor · m R0² · diag(1, 1, 2)
INERTIA_FACTORS = {"disk": 0.25, "ring": 0.5}
INERTIA_RULES = tuple(INERTIA_FACTORS)
TRUSS_FAMILIES = ("vertical", "diagonal")


# --------------------------------------------------------------------------------------------
# Validation (runs on concrete Python/NumPy values only, before anything is compiled)
# --------------------------------------------------------------------------------------------


def _check_real(name: str, value, *, low=None, high=None, low_open=False, allow_array=True):
    """Raise a ValueError naming ``name`` if a concrete value is non-finite or out of range."""
    check_real(name, value, low=low, high=high, low_open=low_open, scalar=not allow_array)


def _check_chirality(c) -> int:
    if c not in (1, -1) or isinstance(c, bool):
        raise ValueError(f"chirality must be +1 or -1, got {c!r}")
    return int(c)


def _as_float(x, dtype) -> Array:
    """`x` as an array of the floating `dtype`, never weakly typed: a parameter given as a
    Python float and the same value given as a NumPy float build identical pytrees, so they
    share every compiled program."""
    return jnp.asarray(x, dtype)


# --------------------------------------------------------------------------------------------
# One module
# --------------------------------------------------------------------------------------------


class KreslingModule(eqx.Module):
    """One Kresling module: two rigid regular ``n``-gon panels joined by ``2n`` trusses.

    Build it with `kresling_jax.module` (which validates its input).

    **Fields:**

    - `n`: number of polygon sides (static ``int >= 3``).
    - `R0`: circumradius of the panels, in units of the stress-free height (scalar, ``> 0``).
    - `delta0`: stress-free relative twist of the panels, **radians** (scalar, finite).
    - `r_k`: diagonal-over-vertical truss stiffness ratio ``k_b / k_a`` (scalar, ``> 0``).
    - `r_c`: diagonal-over-vertical damping ratio ``c_b / c_a`` (scalar, ``>= 0``).
    - `chirality`: ``+1`` or ``-1`` (static).
    """

    n: int = eqx.field(static=True)
    R0: Float[Array, ""]
    delta0: Float[Array, ""]
    r_k: Float[Array, ""]
    r_c: Float[Array, ""]
    chirality: int = eqx.field(static=True, default=1)

    @property
    def a0(self) -> Float[Array, ""]:
        """Rest length of a vertical truss, ``a0² = 1 + 2R0²(1 - cos δ0)``."""
        return rest_lengths(self.n, self.R0, self.delta0)[0]

    @property
    def b0(self) -> Float[Array, ""]:
        """Rest length of a diagonal truss, ``b0² = 1 + 2R0²(1 - cos(δ0 + 2π/n))``."""
        return rest_lengths(self.n, self.R0, self.delta0)[1]


def module(
    n: int = 8,
    R0: RealLike = 0.917,
    delta0: RealLike = math.radians(55.0),
    r_k: RealLike = 1.0,
    r_c: RealLike = 1.0,
    chirality: int = 1,
) -> KreslingModule:
    """Build a validated `KreslingModule`.

    **Arguments:** (defaults: the paper's tote, ``n = 8``, ``R0 = 0.917``, ``δ0 = 55°``)

    - `n`: number of polygon sides, integer in ``[3, 1024]``.
    - `R0`: panel circumradius (in stress-free heights), finite, ``> 0``.
    - `delta0`: stress-free twist in **radians**, in ``[0, π − 2π/n)`` (``[0, 135°)`` for
      ``n = 8``): 0 is the untwisted prism; at ``π − 2π/n`` a diagonal truss spans the panels'
      diameter (docs/model.md, "Allowed ranges"); the sign of the twist is `chirality`. A value
      beyond ``π`` is refused as degrees given for radians (pass ``np.radians(55.0)``).
    - `r_k`: stiffness ratio ``k_b/k_a``, finite, ``> 0``.
    - `r_c`: damping ratio ``c_b/c_a``, finite, ``>= 0`` (0: undamped diagonals).
    - `chirality`: ``+1`` (default) or ``-1``.

    **Returns:** a `KreslingModule` whose parameters share one dtype, that of the floating
    inputs (Python numbers take JAX's default float: float64 under x64; one float32 input makes
    a float32 module), never weakly typed, so a design given as Python or as NumPy numbers
    compiles the same programs. Raises `ValueError`/`TypeError` naming the bad parameter.
    """
    n = check_sides("n", n)
    _check_real("R0", R0, low=0.0, low_open=True)
    check_delta0("delta0", delta0, n)
    _check_real("r_k", r_k, low=0.0, low_open=True)
    _check_real("r_c", r_c, low=0.0)
    chirality = _check_chirality(chirality)
    # One dtype for the module: that of its floating inputs (Python numbers take the default
    # float: float64 under x64), so that one float32 input makes a float32 module.
    dtype = jnp.result_type(float, R0, delta0, r_k, r_c)
    return KreslingModule(
        n=n,
        R0=_as_float(R0, dtype),
        delta0=_as_float(delta0, dtype),
        r_k=_as_float(r_k, dtype),
        r_c=_as_float(r_c, dtype),
        chirality=chirality,
    )


def rest_lengths(n: int, R0, delta0) -> tuple[Array, Array]:
    """Closed-form rest lengths ``(a0, b0)`` of the vertical and diagonal trusses.

    Works elementwise on arrays of `R0`, `delta0` (radians). Chirality does not change them.
    """
    a0 = jnp.sqrt(1.0 + 2.0 * R0**2 * (1.0 - jnp.cos(delta0)))
    b0 = jnp.sqrt(1.0 + 2.0 * R0**2 * (1.0 - jnp.cos(delta0 + 2.0 * jnp.pi / n)))
    return a0, b0


def panel_nodes(n: int, R0) -> Float[Array, "n 3"]:
    """Body-frame node positions ``R0 (cos 2πi/n, sin 2πi/n, 0)``, ``i = 0..n-1``."""
    theta = 2.0 * jnp.pi * jnp.arange(n) / n
    R0 = jnp.asarray(R0)
    return jnp.stack(
        [R0 * jnp.cos(theta), R0 * jnp.sin(theta), jnp.zeros_like(theta, dtype=R0.dtype)], axis=-1
    )


# --------------------------------------------------------------------------------------------
# A chain of modules
# --------------------------------------------------------------------------------------------


class Chain(eqx.Module):
    """``N`` Kresling modules stacked in series; panel 0 is the fixed base, panel ``N`` is free.

    All modules share the panel polygon (``n`` and ``R0``), because neighbours share a panel.
    Build it with `kresling_jax.chain` (validated); add defects with `with_defect`.

    **Fields** (shapes with ``N`` modules and ``n`` nodes per panel):

    - `n`: polygon sides (static).
    - `R0`: panel circumradius, scalar.
    - `delta0`: ``(N,)`` stress-free twists, **radians** (magnitudes; the sign is `chirality`).
    - `r_k`, `r_c`: ``(N,)`` stiffness and damping ratios of the diagonals.
    - `chirality`: static tuple of ``N`` values ``±1``.
    - `k_vertical`, `k_diagonal`: ``(N, n)`` per-truss stiffness factors (1 = intact). Truss
      ``i`` of module ``j`` joins lower node ``i`` to upper node ``i`` (vertical) or ``i + χ``
      (diagonal).
    - `c_vertical`, `c_diagonal`: ``(N, n)`` per-truss damping factors (1 = intact).
    - `damping_scale`: ``(N,)``, see `damping_rule`.
    - `damping_rule`: static, one of `DAMPING_RULES` (module docstring): ``"critical"``
      (``ζ = damping_scale · a0/√n``, default), ``"upright"`` (``damping_scale/√n``),
      ``"axial_mode"`` / ``"folding_mode"`` (``damping_scale/ω`` of the module's axisymmetric
      modes, see `axisymmetric_frequencies`) or ``"absolute"`` (``ζ = damping_scale``).
    - `mass`: panel mass ``m = (ρ/ρ0) π R0²`` (scalar, default 1).
    - `contact_stiffness`: ``k_c`` of the panel-contact repulsion (scalar, 0 = off, default).
    - `thickness`: contact thickness ``t0`` (scalar).
    - `inertia_factor`: ``I_B = inertia_factor · m R0² · diag(1, 1, 2)`` (scalar; 1/4 for the
      thin disk, default, 1/2 for the ring; see `inertia`).
    """

    n: int = eqx.field(static=True)
    R0: Float[Array, ""]
    delta0: Float[Array, " N"]
    r_k: Float[Array, " N"]
    r_c: Float[Array, " N"]
    chirality: tuple[int, ...] = eqx.field(static=True)
    k_vertical: Float[Array, "N n"]
    k_diagonal: Float[Array, "N n"]
    c_vertical: Float[Array, "N n"]
    c_diagonal: Float[Array, "N n"]
    damping_scale: Float[Array, " N"]
    damping_rule: str = eqx.field(static=True)
    mass: Float[Array, ""]
    contact_stiffness: Float[Array, ""]
    thickness: Float[Array, ""]
    inertia_factor: Float[Array, ""]

    @property
    def num_modules(self) -> int:
        return len(self.chirality)

    @property
    def chirality_array(self) -> Int[Array, " N"]:
        return jnp.asarray(self.chirality)

    @property
    def rest_lengths(self) -> tuple[Float[Array, " N"], Float[Array, " N"]]:
        """``(a0, b0)``, each ``(N,)``."""
        return rest_lengths(self.n, self.R0, self.delta0)

    @property
    def zeta(self) -> Float[Array, " N"]:
        """Damping coefficient ``ζ`` of each module (docs/model.md, "Energy and forces"), per
        `damping_rule` (module docstring)."""
        if self.damping_rule == "critical":
            return self.damping_scale * self.rest_lengths[0] / math.sqrt(self.n)
        if self.damping_rule == "upright":
            return self.damping_scale / math.sqrt(self.n)
        if self.damping_rule == "axial_mode":
            return self.damping_scale / self.axisymmetric_frequencies[1]
        if self.damping_rule == "folding_mode":
            return self.damping_scale / self.axisymmetric_frequencies[0]
        return self.damping_scale

    @property
    def axisymmetric_frequencies(self) -> tuple[Float[Array, " N"], Float[Array, " N"]]:
        """``(ω_fold, ω_axial)``, each ``(N,)``: the two natural frequencies of each module alone
        (base fixed, intact trusses) in axisymmetric motion ``(h, φ)`` about its stress-free
        state, lower first. ``K = n (∇L_a ∇L_aᵀ + r_k ∇L_b ∇L_bᵀ)`` with
        ``∇L_a = (1, R0² sin δ0)/a0``, ``∇L_b = (1, R0² sin(δ0 + 2π/n))/b0`` (chirality only
        flips the sign of the off-diagonal entry), ``M = diag(m, I_zz)``; in units of the
        nondimensional time."""
        a0, b0 = self.rest_lengths
        r2 = self.R0**2
        ga = jnp.stack([1.0 / a0, r2 * jnp.sin(self.delta0) / a0])
        gb = jnp.stack([1.0 / b0, r2 * jnp.sin(self.delta0 + 2.0 * jnp.pi / self.n) / b0])
        K = self.n * (ga[:, None] * ga[None] + self.r_k * gb[:, None] * gb[None])  # (2, 2, N)
        s = jnp.stack([jnp.sqrt(self.mass), jnp.sqrt(self.inertia_body[2])])
        A = K / (s[:, None] * s[None, :])[..., None]
        mean = 0.5 * (A[0, 0] + A[1, 1])
        disc = jnp.sqrt(0.25 * (A[0, 0] - A[1, 1]) ** 2 + A[0, 1] ** 2)
        return jnp.sqrt(mean - disc), jnp.sqrt(mean + disc)

    @property
    def inertia_body(self) -> Float[Array, " 3"]:
        """Principal moments of a panel in its body frame,
        ``inertia_factor · m R0² · (1, 1, 2)`` (disk: factor 1/4, ring: 1/2)."""
        i0 = self.inertia_factor * self.mass * self.R0**2
        return jnp.stack([i0, i0, 2.0 * i0])

    @property
    def inertia(self) -> str:
        """Name of the inertia rule (``"disk"``, ``"ring"``, or ``"custom"`` for another
        factor; concrete check, ``"custom"`` under tracing)."""
        if not is_traced(self.inertia_factor):
            for name, f in INERTIA_FACTORS.items():
                if np.all(np.asarray(self.inertia_factor) == f):
                    return name
        return "custom"

    @property
    def is_uniform(self) -> bool:
        """True when every module's trusses of one family are identical (concrete check).

        Uniform trusses are what the reduced axial model needs (with no off-axis motion).
        Under tracing the answer cannot be known and ``False`` is returned.
        """
        arrays = (self.k_vertical, self.k_diagonal, self.c_vertical, self.c_diagonal)
        if is_traced(arrays):
            return False
        return all(bool(np.all(np.asarray(a) == np.asarray(a)[:, :1])) for a in arrays)

    @property
    def signed_delta0(self) -> Float[Array, " N"]:
        return self.chirality_array * self.delta0

    def module(self, j: int) -> KreslingModule:
        """Module ``j`` (0-based, bottom first) as a `KreslingModule` (defects not included)."""
        return KreslingModule(
            n=self.n,
            R0=self.R0,
            delta0=self.delta0[j],
            r_k=self.r_k[j],
            r_c=self.r_c[j],
            chirality=self.chirality[j],
        )

    def with_defect(
        self,
        module: int,
        family: str,
        truss: int | Sequence[int],
        stiffness: RealLike = 1.0,
        damping: RealLike = 1.0,
    ) -> Chain:
        """Return a copy with trusses scaled (a manufacturing defect or damage).

        **Arguments:**

        - `module`: module index, **0-based**, ``0 <= module < N`` (0 is the bottom module; TOML
          scenes count from 1).
        - `family`: ``"vertical"`` or ``"diagonal"``.
        - `truss`: truss index or indices, **0-based**, ``0 <= i < n`` (truss ``i`` starts at
          lower node ``i``; TOML scenes count from 1).
        - `stiffness`, `damping`: factors applied to those trusses (``>= 0``).
        """
        N = self.num_modules
        if isinstance(module, bool) or not isinstance(module, (int, np.integer)):
            raise TypeError(f"module must be an integer index (0-based: 0 is the bottom module), "
                            f"got {module!r}")
        if not 0 <= module < N:
            raise ValueError(f"module must be in [0, {N - 1}] (0-based: 0 is the bottom "
                             f"module), got {module}")
        if family not in TRUSS_FAMILIES:
            raise ValueError(f"family must be one of {TRUSS_FAMILIES}, got {family!r}")
        if isinstance(truss, (int, np.integer)):
            idx = [truss]
        elif isinstance(truss, (str, bytes)) or not isinstance(truss, (Sequence, np.ndarray)):
            raise TypeError(f"truss must be an integer index or a sequence of them, got {truss!r}")
        else:
            idx = list(truss)
        if not idx:
            raise ValueError("truss must name at least one truss index, got an empty sequence")
        for i in idx:
            if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < self.n:
                raise ValueError(f"truss index must be an integer in [0, {self.n - 1}] (0-based),"
                                 f" got {i!r}")
        for name, factor in (("stiffness", stiffness), ("damping", damping)):
            _check_real(name, factor, low=0.0)
            if not is_traced(factor) and np.ndim(factor) not in (0,) and np.shape(factor) != (
                    len(idx),):
                raise ValueError(f"{name} must be a scalar or have one entry per truss "
                                 f"({len(idx)}), got shape {np.shape(factor)}")
        k_name, c_name = f"k_{family}", f"c_{family}"
        k = getattr(self, k_name).at[module, jnp.asarray(idx)].multiply(stiffness)
        c = getattr(self, c_name).at[module, jnp.asarray(idx)].multiply(damping)
        return eqx.tree_at(lambda ch: (getattr(ch, k_name), getattr(ch, c_name)), self, (k, c))


def _broadcast_param(name: str, value, N: int, dtype) -> Array:
    arr = _as_float(value, dtype)
    if arr.ndim == 0:
        return jnp.broadcast_to(arr, (N,))
    if arr.shape != (N,):
        raise ValueError(f"{name} must be a scalar or have shape ({N},), got shape {arr.shape}")
    return arr


def chain(
    modules: KreslingModule | Sequence[KreslingModule] | None = None,
    num_modules: int | None = None,
    *,
    damping_scale: RealLike | Sequence[RealLike] = 1.0,
    damping_rule: str = "critical",
    mass: RealLike | None = None,
    density: RealLike | None = None,
    contact_stiffness: RealLike = 0.0,
    thickness: RealLike = 0.02,
    inertia: str = "disk",
) -> Chain:
    """Build a validated `Chain`.

    **Arguments:**

    - `modules`: one `KreslingModule` (repeated `num_modules` times) or a sequence of them, bottom
      first. Default: `module()` (the paper's ``n = 8``, ``R0 = 0.917``, ``δ0 = 55°``).
    - `num_modules`: number of modules when `modules` is a single module (default 1).
    - `damping_scale`: scalar or ``(N,)``, ``>= 0``: the multiple of the rule's damping.
    - `damping_rule`: one of `DAMPING_RULES` (module docstring): ``"critical"`` (default,
      ``ζ = damping_scale · a0/√n``, 1 = the paper's critical value), ``"upright"``
      (``damping_scale/√n``), ``"axial_mode"`` (``damping_scale/ω_axial``), ``"folding_mode"``
      (``damping_scale/ω_fold``), ``"absolute"`` (``ζ = damping_scale``).
    - `mass`: panel mass (default 1, the paper's). Give at most one of `mass` or `density`.
    - `density`: planar density ``ρ/ρ0``; then ``m = ρ/ρ0 · π R0²``.
    - `contact_stiffness`: panel-contact stiffness ``k_c >= 0`` (0 = no contact, default).
    - `thickness`: panel-contact thickness ``t0`` in ``(0, 1)`` (default 0.02).
    - `inertia`: ``"disk"`` (default, ``I_B = m R0²/4 · diag(1, 1, 2)``) or ``"ring"`` (mass
      at the rim, ``m R0²/2 · diag(1, 1, 2)``).
    """
    if modules is None:
        modules = module()
    if isinstance(modules, KreslingModule):
        if num_modules is None:
            num_modules = 1
        if isinstance(num_modules, bool) or not isinstance(num_modules, (int, np.integer)):
            raise TypeError(f"num_modules must be a positive integer, got {num_modules!r}")
        if num_modules < 1:
            raise ValueError(f"num_modules must be >= 1, got {num_modules}")
        modules = [modules] * int(num_modules)
    else:
        modules = list(modules)
        if not modules:
            raise ValueError("modules must contain at least one KreslingModule")
        if num_modules is not None and num_modules != len(modules):
            raise ValueError(
                f"num_modules={num_modules} contradicts the {len(modules)} modules given"
            )
    for j, m in enumerate(modules):
        if not isinstance(m, KreslingModule):
            raise TypeError(f"modules[{j}] must be a KreslingModule, got {type(m).__name__}")
    first = modules[0]
    for j, m in enumerate(modules[1:], start=1):
        if m.n != first.n:
            raise ValueError(
                f"modules[{j}] has n={m.n} but modules[{j - 1}] has n={modules[j - 1].n}: "
                "neighbouring modules share a panel, so n must match"
            )
        if not is_traced(m.R0) and not is_traced(first.R0) and not np.allclose(m.R0, first.R0):
            raise ValueError(
                f"modules[{j}] has R0={float(m.R0)} but modules[0] has R0={float(first.R0)}: "
                "neighbouring modules share a panel, so R0 must match"
            )
    if damping_rule not in DAMPING_RULES:
        raise ValueError(f"damping_rule must be one of {DAMPING_RULES}, got {damping_rule!r}")
    if not isinstance(inertia, str) or inertia not in INERTIA_FACTORS:
        raise ValueError(f"inertia must be one of {INERTIA_RULES}, got {inertia!r}")
    _check_real("damping_scale", damping_scale, low=0.0)
    _check_real("contact_stiffness", contact_stiffness, low=0.0)
    check_real("thickness", thickness, low=0.0, high=1.0, low_open=True, high_open=True,
               why="a module at its stress-free height 1 is clear of contact")
    if mass is not None and density is not None:
        raise ValueError("give at most one of mass and density")
    R0 = first.R0
    dtype = R0.dtype
    N = len(modules)
    if density is not None:
        _check_real("density", density, low=0.0, low_open=True)
        mass_arr = _as_float(density, dtype) * jnp.pi * R0**2
    else:
        if mass is not None:
            _check_real("mass", mass, low=0.0, low_open=True)
        mass_arr = _as_float(1.0 if mass is None else mass, dtype)
    ones = jnp.ones((N, first.n), dtype)
    return Chain(
        n=first.n,
        R0=R0,
        delta0=jnp.stack([m.delta0 for m in modules]).astype(dtype),
        r_k=jnp.stack([m.r_k for m in modules]).astype(dtype),
        r_c=jnp.stack([m.r_c for m in modules]).astype(dtype),
        chirality=tuple(m.chirality for m in modules),
        k_vertical=ones,
        k_diagonal=ones,
        c_vertical=ones,
        c_diagonal=ones,
        damping_scale=_broadcast_param("damping_scale", damping_scale, N, dtype),
        damping_rule=damping_rule,
        mass=mass_arr,
        contact_stiffness=_as_float(contact_stiffness, dtype),
        thickness=_as_float(thickness, dtype),
        inertia_factor=jnp.asarray(INERTIA_FACTORS[inertia], dtype),
    )


def stress_free_pose(ch: Chain) -> tuple[Float[Array, " N+1"], Float[Array, " N+1"]]:
    """Heights and absolute twists (radians) of all ``N + 1`` panels at the stress-free state.

    Panel ``j`` sits at height ``j`` and twist ``Σ_{k<=j} χ_k δ0_k`` (panel 0 is the base).
    """
    zero = jnp.zeros((1,), ch.delta0.dtype)
    heights = jnp.arange(ch.num_modules + 1, dtype=ch.delta0.dtype)
    twists = jnp.concatenate([zero, jnp.cumsum(ch.signed_delta0)])
    return heights, twists


def strongly_typed(ch: Chain) -> Chain:
    """`ch` with every floating-point leaf a strongly typed array in the dtype of its panel
    radius (`chain` keeps a Python float it was given weakly typed, which would compile a
    program once more, or promote float32)."""
    dtype = jnp.result_type(ch.R0)
    return jax.tree_util.tree_map(
        lambda a: jnp.asarray(a, dtype=dtype if jnp.issubdtype(a.dtype, jnp.floating) else a.dtype),
        ch)
