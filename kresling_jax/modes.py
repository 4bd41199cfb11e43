"""Linear modes about equilibria (docs/model.md, "Modal analysis").

Generalized coordinates of every free panel ``j = 1..N``, in this order:
``(p1, p2, p3, γ, β, α)`` (centre, then 3-2-1 Euler angles in **radians**,
``R = Rz(γ) Ry(β) Rx(α)``). The stiffness matrix ``K`` is the Hessian of
`kresling_jax.energy.potential_energy` in these coordinates (by `jax.hessian`); the mass matrix
is ``blockdiag(m I3, R_ωᵀ I R_ω)`` per panel, the exact kinetic-energy metric of the Euler rates
(``ω = R_ω Θ̇``, ``I = R I_B Rᵀ``). At ``β = 0`` this is ``diag(2 I0, I0, I0)``: ``γ`` carries
the polar inertia. Natural frequencies solve ``K x = ω² M x`` (Cholesky of ``M``, then
`jnp.linalg.eigh`), in the nondimensional time unit of the dynamics.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._format import EIGENVALUE, ENERGY, FREQUENCY, LENGTH, batch_shape, pretty_repr, safe
from ._types import Array, Bool, Float
from .energy import potential_energy, safe_norm
from .geometry import Chain, KreslingModule, chain, panel_nodes
from .rotations import euler_rate_matrix, euler_to_matrix
from .statics import DESIGN_PARAMS, StableStates
from .statics._path import _strong
from .statics._sweeps import _check_values, _set_design

COORDS = ("p1", "p2", "p3", "gamma", "beta", "alpha")
AXIAL_COORDS = (2, 3)  # p3 and γ


def _poses(coords: Float[Array, "N 6"]):
    zero = jnp.zeros((1, 3), coords.dtype)
    positions = jnp.concatenate([zero, coords[:, :3]], axis=0)
    rotations = jnp.concatenate([jnp.eye(3, dtype=coords.dtype)[None],
                                 euler_to_matrix(coords[:, 3:])], axis=0)
    return positions, rotations


def coordinate_energy(ch: Chain, coords: Float[Array, "N 6"]) -> Float[Array, ""]:
    """Potential energy (strain + contact) of a chain as a function of the free panels'
    generalized coordinates ``(p1, p2, p3, γ, β, α)`` (base fixed at the origin, ``R = I``)."""
    return potential_energy(ch, *_poses(coords))


def stiffness_matrix(ch: Chain, coords: Float[Array, "N 6"]) -> Float[Array, "6N 6N"]:
    """``K = ∂²U/∂q²`` at `coords` (autodiff Hessian), flattened panel by panel."""
    n = coords.size
    hess = jax.hessian(lambda q: coordinate_energy(ch, q.reshape(coords.shape)))(coords.ravel())
    return hess.reshape(n, n)


def mass_matrix(ch: Chain, coords: Float[Array, "N 6"]) -> Float[Array, "6N 6N"]:
    """``M = blockdiag_j(m I3, R_ωᵀ R I_B Rᵀ R_ω)`` at `coords` (see the module docstring)."""
    euler = coords[:, 3:]
    R = euler_to_matrix(euler)
    Rw = euler_rate_matrix(euler)
    inertia = jnp.einsum("jab,b,jcb->jac", R, ch.inertia_body.astype(coords.dtype), R)
    rot = jnp.einsum("jba,jbc,jcd->jad", Rw, inertia, Rw)
    trans = jnp.broadcast_to(ch.mass * jnp.eye(3, dtype=coords.dtype), rot.shape)
    N = coords.shape[0]
    blocks = jnp.zeros((N, 6, 6), coords.dtype).at[:, :3, :3].set(trans).at[:, 3:, 3:].set(rot)
    return jax.scipy.linalg.block_diag(*blocks) if N > 1 else blocks[0]


def stress_free_length_jacobian(mod: KreslingModule) -> Float[Array, "2n 6"]:
    """``J = ∂L/∂q`` ``(2n, 6)``: the truss lengths of one module (base fixed; verticals, then
    diagonals) differentiated in the top panel's coordinates ``(p1, p2, p3, γ, β, α)`` at the
    stress-free state ``(0, 0, 1, χ δ0, 0, 0)``. Every truss is at its rest length there, so the
    stiffness and damping matrices are ``Jᵀ diag(k) J`` and ``Jᵀ diag(c) J`` in closed form
    (first derivatives only: cheap to compile and to differentiate in the design)."""
    dtype = jnp.result_type(mod.R0)
    b = panel_nodes(mod.n, mod.R0).astype(dtype)

    def lengths(q):
        upper = q[:3] + b @ euler_to_matrix(q[3:]).T
        diag = jnp.roll(upper, -mod.chirality, axis=0)  # lower i -> upper i + χ
        return jnp.concatenate([safe_norm(upper - b), safe_norm(diag - b)])

    zero = jnp.zeros((), dtype)
    q0 = jnp.stack([zero, zero, zero + 1.0, mod.chirality * mod.delta0, zero, zero])
    return jax.jacfwd(lengths)(q0)


class Modes(eqx.Module):
    """Linear modes about one equilibrium (batched: leading axes).

    **Fields** (``D = 6N`` coordinates, ordered panel by panel ``(p1, p2, p3, γ, β, α)``):

    - `eigenvalues`: ``(D,)`` ascending, ``ω²`` (negative: unstable direction).
    - `frequencies`: ``(D,)`` natural angular frequencies ``sqrt(max(ω², 0))``.
    - `shapes`: ``(D, D)``, column ``k`` the ``M``-normalised shape of mode ``k``.
    - `axial_weight`: ``(D,)``, share of mode ``k``'s kinetic energy in the ``p3, γ`` coordinates.
    - `is_axial`: ``(D,)`` ``axial_weight > 0.5`` (else off-axis: ``p1, p2, β, α``).
    - `stiffness`, `mass`: the ``(D, D)`` matrices.
    - `residual`: ``max |∂U/∂q|`` at the state (0 at an equilibrium).
    - `stable`: every eigenvalue ``> -1e-9 · max |ω²|``.
    """

    eigenvalues: Float[Array, "... D"]
    frequencies: Float[Array, "... D"]
    shapes: Float[Array, "... D D"]
    axial_weight: Float[Array, "... D"]
    is_axial: Bool[Array, "... D"]
    stiffness: Float[Array, "... D D"]
    mass: Float[Array, "... D D"]
    residual: Float[Array, "..."]
    stable: Bool[Array, "..."]

    def __repr__(self) -> str:
        return _repr_modes(self)


def generalized_modes(K: Float[Array, "D D"], M: Float[Array, "D D"]):
    """Solve ``K x = λ M x`` for symmetric ``K`` and s.p.d. ``M``: ``M = L Lᵀ``,
    ``L⁻¹ K L⁻ᵀ v = λ v``, ``x = L⁻ᵀ v``. **Returns** ``(λ ascending, x)`` with ``xᵀ M x = I``."""
    L = jnp.linalg.cholesky(M)
    A = jax.scipy.linalg.solve_triangular(L, K, lower=True)
    A = jax.scipy.linalg.solve_triangular(L, A.T, lower=True)
    lam, v = jnp.linalg.eigh(0.5 * (A + A.T))
    x = jax.scipy.linalg.solve_triangular(L.T, v, lower=False)
    return lam, x


@eqx.filter_jit
def chain_modes(ch: Chain, coords: Float[Array, "N 6"]) -> Modes:
    """Linear modes of a chain about the free panels' coordinates `coords` ``(N, 6)``
    (``(p1, p2, p3, γ, β, α)``, radians; ``γ`` is the absolute twist of each panel)."""
    coords = jnp.asarray(coords)
    if coords.ndim != 2 or coords.shape != (ch.num_modules, 6):
        raise ValueError(f"coords must have shape ({ch.num_modules}, 6), got {coords.shape}")
    K = stiffness_matrix(ch, coords)
    M = mass_matrix(ch, coords)
    lam, x = generalized_modes(K, M)
    share = x * (M @ x)  # per-coordinate kinetic-energy shares; columns sum to 1
    axial = jnp.zeros(6, bool).at[jnp.asarray(AXIAL_COORDS)].set(True)
    axial = jnp.tile(axial, ch.num_modules)
    weight = jnp.sum(jnp.where(axial[:, None], share, 0.0), axis=0)
    grad = jax.grad(coordinate_energy, argnums=1)(ch, coords)
    scale = jnp.max(jnp.abs(lam))
    return Modes(
        eigenvalues=lam,
        frequencies=jnp.sqrt(jnp.maximum(lam, 0.0)),
        shapes=x,
        axial_weight=weight,
        is_axial=weight > 0.5,
        stiffness=K,
        mass=M,
        residual=jnp.max(jnp.abs(grad)),
        stable=jnp.all(lam > -1e-9 * scale),
    )


def axisymmetric_coords(heights: Float[Array, " N"], twists: Float[Array, " N"]):
    """Coordinates ``(N, 6)`` of the free panels at an axisymmetric state: absolute heights and
    absolute twists (radians) of panels ``1..N``, off-axis coordinates zero."""
    heights, twists = jnp.asarray(heights), jnp.asarray(twists)
    z = jnp.zeros_like(heights)
    return jnp.stack([z, z, heights, twists, z, z], axis=-1)


def module_modes(mod: KreslingModule, height, phi, *, mass=None) -> Modes:
    """Linear modes of one module (base fixed) about the axisymmetric state at `height` and
    relative twist `phi` (radians), e.g. a stable state of `kresling_jax.statics.stable_states`.
    `mass`: panel mass (default 1, the paper's). ``D = 6``. One compiled program serves every
    `height` and `phi` (Python numbers, NumPy scalars or arrays)."""
    return _module_modes(mod, _strong(height, mod.R0), _strong(phi, mod.R0), mass=mass)


@eqx.filter_jit
def _module_modes(mod: KreslingModule, height, phi, *, mass=None) -> Modes:
    ch = chain(mod, mass=mass)
    coords = axisymmetric_coords(jnp.asarray(height)[None], jnp.asarray(phi)[None])
    return chain_modes(ch, coords.astype(jnp.result_type(mod.R0, coords)))


def lowest_frequencies(modes: Modes) -> tuple[Float[Array, "..."], Float[Array, "..."]]:
    """``(lowest axial, lowest off-axis)`` natural frequency of `modes`. NaN where the lowest
    mode of that kind is unstable (``ω² < 0``: no frequency; e.g. the tilt of the flat state,
    which the bare truss model lets collapse)."""
    f, lam = modes.frequencies, modes.eigenvalues
    tol = 1e-9 * jnp.max(jnp.abs(lam), axis=-1)

    def lowest(mask):
        k = jnp.argmin(jnp.where(mask, lam, jnp.inf), axis=-1)
        lam_k = jnp.take_along_axis(lam, k[..., None], axis=-1)[..., 0]
        f_k = jnp.take_along_axis(f, k[..., None], axis=-1)[..., 0]
        good = jnp.any(mask, axis=-1) & (lam_k > -tol)
        return jnp.where(good, f_k, jnp.nan)

    return lowest(modes.is_axial), lowest(~modes.is_axial)


class ModalSweep(eqx.Module):
    """Lowest axial and off-axis frequencies along a design sweep, on both stable branches.

    Branch **A** is the stress-free state (``p3 = 1``), branch **B** the other stable state of
    `StableStates`. Where a branch is missing (no other state, or the statics did not converge)
    its frequencies are NaN **and** its `valid_*` flag is False. A frequency is also NaN where
    the lowest mode of its kind is unstable (`stable_*` False): the flat state of region II is
    stable along the path but unstable to tilting in the bare truss model.

    **Fields** (all ``(B,)``): `values`, `axial_A`, `off_axis_A`, `valid_A`, `stable_A`,
    `axial_B`, `off_axis_B`, `valid_B`, `stable_B`, `height_B` (the other state's height).
    """

    values: Float[Array, " B"]
    axial_A: Float[Array, " B"]
    off_axis_A: Float[Array, " B"]
    valid_A: Bool[Array, " B"]
    stable_A: Bool[Array, " B"]
    axial_B: Float[Array, " B"]
    off_axis_B: Float[Array, " B"]
    valid_B: Bool[Array, " B"]
    stable_B: Bool[Array, " B"]
    height_B: Float[Array, " B"]

    def __repr__(self) -> str:
        return _repr_modal_sweep(self)


@eqx.filter_jit
def _modal_sweep(base, which, values, states):
    def one(v, ext_h, ext_phi, h, phi, has, ok):
        mod = _set_design(base, which, v)
        # Both branches in one batch, so the program holds one batched eigenproblem: jaxlib
        # splits a large batch of LAPACK work over XLA's CPU threads and blocks one of them
        # until its parts are done, and two such calls run at once (nothing orders them) can
        # block every thread and hang the process.
        m = jax.vmap(lambda hh, pp: module_modes(mod, hh, pp))(
            jnp.stack([ext_h, h]), jnp.stack([ext_phi, phi]))
        (aa, ab), (oa, ob) = lowest_frequencies(m)
        vb = ok & has
        nan = jnp.nan
        return (jnp.where(ok, aa, nan), jnp.where(ok, oa, nan), ok, m.stable[0] & ok,
                jnp.where(vb, ab, nan), jnp.where(vb, ob, nan), vb, m.stable[1] & vb)

    return jax.vmap(one)(values, states.extended_height, states.extended_phi,
                         states.other_height, states.other_phi, states.has_other, states.ok)


def modal_sweep(
    param: str, values: Float[Array, " B"], base: KreslingModule, states: StableStates
) -> ModalSweep:
    """Lowest axial and off-axis frequencies over a sweep of `param` (``"delta0"`` radians, or
    ``"R0"``) on both stable branches (docs/model.md, "The paper's scenes", scene 7), one
    vmapped computation.

    `states` is `kresling_jax.statics.stability_sweep(param, values, base)` (passed in so that a
    caller computing both pays for the stable states once).
    """
    if param not in DESIGN_PARAMS:
        raise ValueError(f"param must be one of {DESIGN_PARAMS}, got {param!r}")
    values = _check_values(values, jnp.result_type(getattr(base, param)), param)
    if states.region.shape != values.shape:
        raise ValueError(
            f"states must hold one design per value: got {states.region.shape} for "
            f"values of shape {values.shape}"
        )
    aa, oa, va, sa, ab, ob, vb, sb = _modal_sweep(
        base, jnp.asarray(DESIGN_PARAMS.index(param)), values, states)
    return ModalSweep(values=values, axial_A=aa, off_axis_A=oa, valid_A=va, stable_A=sa,
                      axial_B=ab, off_axis_B=ob, valid_B=vb, stable_B=sb,
                      height_B=states.other_height)


# Readable summaries (`__repr__` of the result classes above)

def _repr_modes(m) -> str:
    D = safe(lambda: str(np.shape(m.eigenvalues)[-1]), "?")
    batch = batch_shape(m.residual)
    title = f"Modes ({D} coordinates" + (f", batch {batch})" if batch else ")")

    def low(k):
        return lambda: lowest_frequencies(m)[k]

    fields = [("lowest axial frequency", FREQUENCY, low(0)),
              ("lowest off-axis frequency", FREQUENCY, low(1)),
              ("frequencies", FREQUENCY), ("eigenvalues", EIGENVALUE),
              ("is_axial", None), ("stable", None), ("residual", ENERGY + " per coordinate unit"),
              ("shapes", None), ("stiffness", None), ("mass", None)]
    notes = ["frequencies are angular (rad per time unit); cycles per time unit = / 2π",
             "coordinates per panel: (p1, p2, p3, γ, β, α)"]
    return pretty_repr(m, fields, title=title, notes=notes)


def _repr_modal_sweep(ms) -> str:
    B = safe(lambda: str(np.shape(ms.values)[-1]), "?")
    fields = [("values", "(rad for delta0, h0 for R0)")]
    for branch in ("A", "B"):
        fields += [(f"axial_{branch}", FREQUENCY), (f"off_axis_{branch}", FREQUENCY),
                   (f"valid_{branch}", None), (f"stable_{branch}", None)]
    fields.append(("height_B", LENGTH))
    notes = ["branch A: stress-free state; branch B: the other stable state (NaN: none or "
             "unstable)", "frequencies are angular (rad per time unit); cycles = / 2π"]
    return pretty_repr(ms, fields, title=f"ModalSweep ({B} designs)", notes=notes)
