"""The energy criterion's inputs of many nearby designs, cheaply: exact statics
(`kresling_jax.statics.stable_states`) on a small lattice of designs spanning the samples, and
every sample's own saddle and other state by Newton's method on ``∇U(h, φ) = 0`` from the
lattice's interpolated states (docs/model.md, "Deployment probability: the statics")."""

from __future__ import annotations

import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np

from .._runtime.batching import in_batches
from ..basins._designs import design_statics
from ..energy import module_energy
from ..geometry import KreslingModule, rest_lengths
from ..statics import min_energy_twist, stable_states

# Nodes of the lattice per scattered design parameter (R0, δ0, r_k): 1, 2 or 3 of them.
_NODES = {1: 17, 2: 9, 3: 6}
_NEWTON_STEPS = 12
_BATCH = 1024  # samples per compiled refinement call
_NODE_BATCH = 8


@functools.partial(jax.jit, static_argnums=1)
def _node_states(designs, n: int):
    """Saddle, other and flat states ``(h, φ)`` and the flags of lattice designs ``(K, 3)``
    (``R0, δ0, r_k``), by `stable_states` (one design after another)."""

    def one(d):
        mod = KreslingModule(n=n, R0=d[0], delta0=d[1], r_k=d[2], r_c=1.0)
        st = stable_states(mod)
        phi0, ok0 = min_energy_twist(mod, jnp.zeros((), d.dtype))
        return dict(h_s=st.saddle_height, phi_s=st.saddle_phi, h_o=st.other_height,
                    phi_o=st.other_phi, phi_f=phi0, region=st.region, has_other=st.has_other,
                    ext_above=st.extended_height > st.saddle_height, ok=st.ok & ok0)

    return jax.lax.map(one, designs)


def _newton(mod: KreslingModule, h, phi, fixed_h):
    """A stationary point of ``U(h, φ)`` from ``(h, φ)`` (``h`` held at 0 where `fixed_h`):
    ``(h, φ, |∇U|, det ∇²U, U_φφ)``."""
    grad = jax.grad(lambda x: module_energy(mod, x[0], x[1]))
    hess = jax.hessian(lambda x: module_energy(mod, x[0], x[1]))

    def step(_, x):
        g, H = grad(x), hess(x)
        det = H[0, 0] * H[1, 1] - H[0, 1] * H[1, 0]
        safe = jnp.where(det != 0, det, 1.0)
        dh = jnp.where(fixed_h, 0.0, (H[1, 1] * g[0] - H[0, 1] * g[1]) / safe)
        dp = jnp.where(fixed_h, g[1] / jnp.where(H[1, 1] != 0, H[1, 1], 1.0),
                       (H[0, 0] * g[1] - H[1, 0] * g[0]) / safe)
        return x - jnp.stack([dh, dp])

    x = jax.lax.fori_loop(0, _NEWTON_STEPS, step, jnp.stack([h, phi]))
    g, H = grad(x), hess(x)
    gn = jnp.where(fixed_h, jnp.abs(g[1]), jnp.sqrt(g[0] ** 2 + g[1] ** 2))
    return x[0], x[1], gn, H[0, 0] * H[1, 1] - H[0, 1] * H[1, 0], H[1, 1]


@functools.partial(jax.jit, static_argnums=2)
def _refine(designs, guess, n: int):
    """Every sample's saddle and other state from its interpolated `guess` ``(S, 5)``
    (``h_s, φ_s, h_o, φ_o, φ_flat``) and its region's flags; returns the criterion fields and
    whether the refinement is trusted."""

    def one(d, g):
        mod = KreslingModule(n=n, R0=d[0], delta0=d[1], r_k=d[2], r_c=1.0)
        bist, flat_other = d[3] > 0.5, d[4] > 0.5  # has_other; other state is the flat one
        tol = 1e-9 * (1.0 + d[2])
        h_s, p_s, gs, det_s, _ = _newton(mod, jnp.where(bist, g[0], 0.0),
                                         jnp.where(bist, g[1], g[4]), ~bist)
        h_o, p_o, go, det_o, uo = _newton(mod, jnp.where(flat_other, 0.0, g[2]),
                                          jnp.where(flat_other, g[4], g[3]), flat_other)
        e_s = module_energy(mod, h_s, p_s)
        e_o = module_energy(mod, h_o, p_o)
        near = lambda a, b: jnp.abs(a - b) < 0.05  # noqa: E731
        # A saddle of U (max of E along the path) for a bistable design; a minimum of U in φ at
        # the flat state otherwise; the other state a minimum; each near its guess.
        ok_s = (gs < tol) & near(h_s, jnp.where(bist, g[0], 0.0)) & near(p_s, jnp.where(
            bist, g[1], g[4])) & jnp.where(bist, det_s < 0, True)
        ok_o = (go < tol) & near(h_o, jnp.where(flat_other, 0.0, g[2])) & near(
            p_o, jnp.where(flat_other, g[4], g[3])) & jnp.where(flat_other, uo > 0, det_o > 0)
        ok_o = jnp.where(bist, ok_o, True)
        return h_s, e_s, h_o, e_o, ok_s & ok_o & jnp.isfinite(e_s) & jnp.isfinite(e_o)

    return jax.vmap(one)(designs, guess)


class _Lattice:
    """A lattice over the scattered columns of `geometry` ``(D, 3)`` (``R0, δ0, r_k``)."""

    def __init__(self, geometry: np.ndarray):
        lo, hi = geometry.min(0), geometry.max(0)
        self.dims = [k for k in range(3) if hi[k] > lo[k]]
        count = _NODES.get(len(self.dims), 2)
        self.axes = [np.linspace(lo[k], hi[k], count) if k in self.dims else lo[k:k + 1]
                     for k in range(3)]
        self.shape = tuple(len(a) for a in self.axes)
        self.nodes = np.stack(np.meshgrid(*self.axes, indexing="ij"), -1).reshape(-1, 3)

    def corners(self, geometry: np.ndarray):
        """Every row's lattice cell: corner node indices ``(D, 2^d)`` and weights."""
        D = geometry.shape[0]
        base = np.zeros((D, 3), int)
        frac = np.zeros((D, 3))
        for k in self.dims:
            ax = self.axes[k]
            i = np.clip(np.searchsorted(ax, geometry[:, k], side="right") - 1, 0, len(ax) - 2)
            base[:, k] = i
            frac[:, k] = (geometry[:, k] - ax[i]) / (ax[i + 1] - ax[i])
        idx, wts = [], []
        for bits in itertools.product((0, 1), repeat=len(self.dims)):
            off = np.zeros(3, int)
            w = np.ones(D)
            for b, k in zip(bits, self.dims):
                off[k] = b
                w = w * (frac[:, k] if b else 1.0 - frac[:, k])
            idx.append(np.ravel_multi_index((base + off).T, self.shape))
            wts.append(w)
        return np.stack(idx, 1), np.stack(wts, 1)


def sample_statics(designs: np.ndarray, n: int) -> tuple[dict, dict]:
    """`kresling_jax.basins._designs.design_statics` of design rows ``(D, 6)``, the fast way:
    exact statics on a lattice of at most ``17`` (one scattered parameter), ``81`` (two) or
    ``216`` (three) designs spanning the rows, then every row's saddle and other state refined
    by Newton from the lattice's interpolated states. A row whose lattice cell mixes regions or
    failed statics, or whose refinement does not converge near its guess, gets the exact
    statics (`design_statics`) instead.

    **Returns:** ``(statics, info)``: the statics dict (``(D,)`` arrays, the keys of
    `design_statics`) and ``info`` (``lattice``: lattice designs, ``exact``: rows computed
    exactly)."""
    dtype = designs.dtype
    geometry = designs[:, :3].astype(np.float64)
    lat = _Lattice(geometry)
    nodes = in_batches("reliability_nodes", _node_states, n, _NODE_BATCH,
                       lat.nodes.astype(dtype))
    idx, w = lat.corners(geometry)
    same = np.ones(len(geometry), bool)
    for key in ("region", "has_other", "ext_above"):
        v = np.asarray(nodes[key])[idx]
        same &= np.all(v == v[:, :1], axis=1)
    same &= np.all(np.asarray(nodes["ok"])[idx], axis=1)
    guess = np.stack([np.sum(np.asarray(nodes[k])[idx] * w, 1)
                      for k in ("h_s", "phi_s", "h_o", "phi_o", "phi_f")], -1)
    region = np.asarray(nodes["region"])[idx[:, 0]]
    bist = np.asarray(nodes["has_other"])[idx[:, 0]]
    flags = np.stack([bist, region == 2], -1).astype(np.float64)
    rows = np.concatenate([geometry, flags], 1).astype(dtype)
    h_s, e_s, h_o, e_o, ok = in_batches("reliability_refine", _refine, n, _BATCH, rows,
                                        guess.astype(dtype))
    trusted = same & np.asarray(ok)
    a0, b0 = rest_lengths(n, jnp.asarray(designs[:, 0]), jnp.asarray(designs[:, 1]))
    ext = np.asarray(nodes["ext_above"])[idx[:, 0]]
    st = dict(h_s=np.where(bist, h_s, 0.0).astype(dtype), e_s=np.array(e_s, dtype),
              e_o=np.where(bist, e_o, 0.0).astype(dtype), ext_above=np.where(bist, ext, True),
              ok=trusted.copy(), region=region.astype(np.int32),
              other_height=np.where(bist, h_o, 1.0).astype(dtype), a0=np.array(a0, dtype),
              b0=np.array(b0, dtype))
    st = {k: np.array(v) for k, v in st.items()}  # writable copies
    exact = np.flatnonzero(~trusted)
    if exact.size:
        ex = in_batches("design_statics", design_statics, n, 8, designs[exact, :4])
        for k in st:
            st[k][exact] = np.asarray(ex[k]).astype(st[k].dtype)
    return st, dict(lattice=lat.nodes.shape[0], exact=int(exact.size))


