"""What a compression test reports: the path's equilibria, its events, and the snaps, limit
points and force-free states read off them (docs/model.md, "Compression tests"). Forces in
``k_a h0``, torques and energies in ``k_a h0²``, heights in ``h0``, twists in **radians**.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._types import Array, Bool, Float, Int

TWIST_FIXTURES = ("free", "locked")


class PathEvent(eqx.Enumeration):
    """What happened between two points of a compression path (`CompressionPath.event_kind`).

    - `none`: the followed branch went on.
    - `snap`: the branch ended (a limit point of ``H``, or a loss of stability) and the chain
      jumped to another stable state at that top height.
    - `bifurcation`: the branch lost stability, but the new stable branch starts from the same
      state (a bifurcation without a jump: equal modules localising continuously).
    """

    none = "none"
    snap = "snap"
    bifurcation = "bifurcation"


class LimitKind(eqx.Enumeration):
    """The kind of a limit point of the force (`LimitPoints.limit_kind`).

    - `snap_through`: a local maximum of ``F``; a press that prescribed the force would see the
      chain snap towards smaller heights there.
    - `snap_back`: a local minimum of ``F``; on unloading the chain snaps back towards larger
      heights.
    """

    snap_through = "snap-through"
    snap_back = "snap-back"


# The members in code order: `CompressionPath.event` holds the position of `event_kind` here.
_EVENTS = (PathEvent.none, PathEvent.snap, PathEvent.bifurcation)
EVENT_KINDS = tuple(PathEvent[item] for item in _EVENTS)  # ("none", "snap", "bifurcation")
# `LimitPoints.kind` codes and the names the CLI prints (+1 snap-through, -1 snap-back).
_LIMITS = {1: LimitKind.snap_through, -1: LimitKind.snap_back}
LIMIT_KINDS = {code: LimitKind[item] for code, item in _LIMITS.items()}


def _codes(item, members) -> Int[Array, "*batch"]:
    """The position in `members` of each element of an enumeration item (batched or not)."""
    code = jnp.zeros(jnp.shape(item == members[0]), jnp.int32)
    for i, member in enumerate(members[1:], 1):
        code = jnp.where(item == member, i, code)
    return code


def _items(enum, codes, members):
    """The enumeration item whose elements are ``members[codes]`` (a concrete 1-D `codes`)."""
    codes = jnp.asarray(codes, jnp.int32)

    def one(code):
        item = members[0]
        for i, member in enumerate(members[1:], 1):
            item = enum.where(code == i, member, item)
        return item

    return jax.vmap(one)(codes)


class EquilibriumPoints(eqx.Module):
    """Equilibria of a compression test, one per top height (the path's own points, or the two
    ends of its events). Shapes ``(K,)`` or ``(K, N)`` (``N`` modules); forces in ``k_a h0``,
    torques and energies in ``k_a h0²``, heights in ``h0``, twists in **radians**.

    **Fields:**

    - `height`: top-panel height ``H``.
    - `force`: axial force of the chain on the top panel, ``F = -∂U/∂H`` (``> 0``: it pushes the
      panel up; the press pushes down).
    - `stiffness`: tangent stiffness ``k_t = -dF/dH`` along the branch (``> 0``: it resists
      compression; ``< 0``: negative stiffness, unstable under force control).
    - `torque`: torque of the chain on the top panel about ``E3``, ``τ = -∂U/∂γ_N`` (zero with
      the twist free; the locked fixture holds ``-τ``).
    - `energy`: stored potential energy ``U`` (strain + contact).
    - `module_heights`, `module_twists`: ``(K, N)`` heights ``h_j`` and relative twists ``φ_j``,
      bottom first.
    - `module_height_rates`: ``(K, N)`` ``dh_j/dH`` along the branch.
    - `top_twist`: absolute twist of the top panel ``γ_N``.
    - `coords`: ``(K, 2N-1)`` the free coordinates ``(z_1 … z_{N-1}, γ_1 … γ_N)``.
    - `min_eigenvalue`: least eigenvalue of the Hessian over the free coordinates (``> 0``:
      stable; ``inf`` where nothing is free: one module with its twist locked).
    - `ok`: a converged, stable equilibrium.
    """

    height: Float[Array, " K"]
    force: Float[Array, " K"]
    stiffness: Float[Array, " K"]
    torque: Float[Array, " K"]
    energy: Float[Array, " K"]
    module_heights: Float[Array, "K N"]
    module_twists: Float[Array, "K N"]
    module_height_rates: Float[Array, "K N"]
    top_twist: Float[Array, " K"]
    coords: Float[Array, "K D"]
    min_eigenvalue: Float[Array, " K"]
    ok: Bool[Array, " K"]


class CompressionPath(eqx.Module):
    """The equilibrium path of a compression test at ``K`` prescribed top heights
    (`compression_path`).

    **Fields:**

    - `points`: `EquilibriumPoints` at the prescribed heights, the path itself (also reachable
      as attributes: ``path.force`` is ``path.points.force``, and so on).
    - `event_kind`: a `PathEvent` item of shape ``(K,)``: what happened between points
      ``i - 1`` and ``i`` (``path.event_kind == PathEvent.snap`` is a ``(K,)`` bool array).
      `event` gives the same as integer codes, the positions in `EVENT_KINDS`: 0 nothing,
      1 a snap, 2 a bifurcation without a jump.
    - `tie`: ``(K,)`` bool: that event was a tie between alike modules in the same state (which
      one goes is then chosen: the lowest).
    - `before`, `after`: `EquilibriumPoints` ``(K,)``: where there was an event, the last state
      of the old branch (at the end height, located by bisection) and the first of the new one
      (followed back to the end height); elsewhere copies of the path's points.
    - `inverted`: ``(K,)`` bool: some module height is ``≤ 0`` (through the flat state).
    - `locked`: bool scalar, the twist fixture (``True``: ``"locked"``).
    """

    points: EquilibriumPoints
    event_kind: PathEvent
    tie: Bool[Array, " K"]
    before: EquilibriumPoints
    after: EquilibriumPoints
    inverted: Bool[Array, " K"]
    locked: Bool[Array, ""]

    @property
    def event(self) -> Int[Array, " K"]:
        """``(K,)`` int32 codes of `event_kind`: 0 nothing, 1 a snap, 2 a bifurcation
        (`EVENT_KINDS`)."""
        return _codes(self.event_kind, _EVENTS)

    def __getattr__(self, name):
        # Convenience: the path's own points' fields.
        if name in EquilibriumPoints.__dataclass_fields__:
            return getattr(self.points, name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def __repr__(self) -> str:
        h, f = np.asarray(self.points.height), np.asarray(self.points.force)
        if h.ndim != 1:
            return f"CompressionPath(batched, height shape {h.shape})"
        snaps = np.asarray(self.event_kind == PathEvent.snap)
        return (f"CompressionPath({h.size} top heights {h[0]:.4g} -> {h[-1]:.4g} h0, "
                f"{self.points.module_heights.shape[-1]} module(s), twist "
                f"{'locked' if bool(self.locked) else 'free'}, force {np.nanmin(f):.4g} .. "
                f"{np.nanmax(f):.4g} k_a h0, {int(np.sum(snaps))} snap(s), ok "
                f"{int(np.sum(np.asarray(self.points.ok)))}/{h.size})")


class Snaps(eqx.Module):
    """Snaps under displacement control: where the followed stable branch ends and the chain
    jumps, at that top height, to another stable state (``S`` of them, concrete, in path order).

    **Fields:** `height` ``(S,)`` (``h0``); `force_before`, `force_after` ``(S,)`` (``k_a h0``);
    `energy_released` ``(S,)`` (``U_before - U_after``, ``k_a h0²``: dissipated by the snap);
    `module` ``(S,)``, 0-based: the module whose height changes most in the direction of the test
    (shortens most while compressing, lengthens most while extending); `module_heights_before`,
    `module_heights_after`, `module_twists_before`, `module_twists_after` ``(S, N)``; `interval`
    ``(S,)``: the snap lies between path points ``interval - 1`` and ``interval``.
    """

    height: Float[Array, " S"]
    force_before: Float[Array, " S"]
    force_after: Float[Array, " S"]
    energy_released: Float[Array, " S"]
    module: Int[Array, " S"]
    module_heights_before: Float[Array, "S N"]
    module_heights_after: Float[Array, "S N"]
    module_twists_before: Float[Array, "S N"]
    module_twists_after: Float[Array, "S N"]
    interval: Int[Array, " S"]


class LimitPoints(eqx.Module):
    """Limit points of the force along the path: the snap points under force control (``L`` of
    them, concrete, in path order).

    **Fields:** `height`, `force` ``(L,)``; `kind` ``(L,)`` int32: ``+1`` a local maximum of
    ``F`` (snap-through), ``-1`` a local minimum (snap-back) (`LIMIT_KINDS`; `limit_kind` gives
    the same as a `LimitKind` item, `kind_names` as strings); `module` ``(L,)``, 0-based: the
    module whose height moves fastest with ``H`` there (the one whose own stiffness vanishes).
    """

    height: Float[Array, " L"]
    force: Float[Array, " L"]
    kind: Int[Array, " L"]
    module: Int[Array, " L"]

    @property
    def limit_kind(self) -> LimitKind:
        """`kind` as a `LimitKind` item of shape ``(L,)``."""
        return _items(LimitKind, jnp.asarray(self.kind) < 0, (LimitKind.snap_through,
                                                                LimitKind.snap_back))

    def kind_names(self) -> list[str]:
        """``"snap-through"`` or ``"snap-back"`` for each limit point (concrete values)."""
        return [LIMIT_KINDS[int(k)] for k in np.asarray(self.kind)]


class ForceFreeStates(eqx.Module):
    """Zeros of the force along the path: equilibria of the chain with the press taken away (the
    top twist as the fixture holds it). **Fields:** `height`, `energy` ``(Z,)``; `stable`
    ``(Z,)`` bool (tangent stiffness ``k_t > 0``)."""

    height: Float[Array, " Z"]
    energy: Float[Array, " Z"]
    stable: Bool[Array, " Z"]


class CompressionTest(eqx.Module):
    """A quasi-static compression test with its events (`compression_test`).

    **Fields:**

    - `path`: the `CompressionPath` at the prescribed heights.
    - `snaps`: `Snaps` under displacement control.
    - `limit_points`: `LimitPoints` of the force (snap-through and snap-back under force
      control).
    - `force_free`: `ForceFreeStates` met on the path.
    - `bifurcations`: ``(B,)`` top heights where the followed branch lost stability without a
      jump (``h0``).
    - `work`: ``(K,)`` work done on the chain by the press from the start, ``W = -∫ F dH``
      (``k_a h0²``; Hermite quadrature on each smooth piece, snaps resolved).
    - `released`: ``(K,)`` strain energy released by the snaps since the start (``k_a h0²``);
      ``energy - energy[0] = work - released``.
    - `twist`: static, the fixture (`TWIST_FIXTURES`).
    """

    path: CompressionPath
    snaps: Snaps
    limit_points: LimitPoints
    force_free: ForceFreeStates
    bifurcations: Float[Array, " B"]
    work: Float[Array, " K"]
    released: Float[Array, " K"]
    twist: str = eqx.field(static=True)

    def __repr__(self) -> str:
        p = self.path.points
        h = np.asarray(p.height)
        lines = [f"CompressionTest: {p.module_heights.shape[-1]} module(s), twist {self.twist}, "
                 f"top height {h[0]:.4g} -> {h[-1]:.4g} h0 ({h.size} points, ok "
                 f"{int(np.sum(np.asarray(p.ok)))}/{h.size}); forces in k_a h0"]
        s = self.snaps
        for hs, fb, fa, m in zip(np.asarray(s.height), np.asarray(s.force_before),
                                 np.asarray(s.force_after), np.asarray(s.module)):
            lines.append(f"  snap (displacement control) at H = {hs:.6g}: module {m + 1}, "
                         f"force {fb:.6g} -> {fa:.6g}")
        for hb in np.asarray(self.bifurcations):
            lines.append(f"  bifurcation without a jump at H = {hb:.6g}")
        lp = self.limit_points
        for hl, fl, name, m in zip(np.asarray(lp.height), np.asarray(lp.force), lp.kind_names(),
                                   np.asarray(lp.module)):
            lines.append(f"  {name} (force control) at H = {hl:.6g}: module {m + 1}, force "
                         f"{fl:.6g}")
        for hz, st in zip(np.asarray(self.force_free.height), np.asarray(self.force_free.stable)):
            lines.append(f"  force-free state at H = {hz:.6g} ({'stable' if st else 'unstable'})")
        return "\n".join(lines)
