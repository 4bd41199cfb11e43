"""What an equilibrium diagram reports: its branches, point by point, with their stability, and
the limit and branch points that join them (docs/model.md, "Equilibrium paths"). Heights in
``h0``, forces in ``k_a h0`` (``> 0``: the chain pushes the press up), energies in
``k_a h0²``, twists in **radians**.
"""

from __future__ import annotations

import equinox as eqx
import numpy as np

from .._types import Array, Bool, Float, Int

CONTROLS = ("height", "force")  # displacement control, force control
POINT_KINDS = ("limit", "branch")


class Branch(eqx.Module):
    """One branch of an equilibrium diagram: a smooth piece of the equilibrium curve (contact
    kinks aside) between two special points of it, or a special point and an end of the
    height range (``P`` points, in the order traced).

    **Fields:**

    - `coords` ``(P, D + 1)``: the free coordinates and the top height, ``y = (x, H)``
      (`kresling_jax.compression` ``x`` in the axial model; every free panel's
      ``(p1, p2, p3, γ, β, α)`` but the top height in the full model).
    - `height`, `force`, `energy` ``(P,)``: ``H``, ``F = -∂U/∂H`` and ``U``.
    - `module_heights`, `module_twists` ``(P, N)``: ``h_j`` and relative twists ``φ_j``,
      bottom first.
    - `unstable_height`, `unstable_force` ``(P,)``: the number of unstable directions (negative
      eigenvalues of the Hessian) under displacement control (over ``x``) and under force
      control (over ``x`` and ``H``), on the side the branch arrives at each point from (the
      first point: the side it leaves to). At a branch point the null eigenvalues do not
      count.
    - `kink` ``(P,)``: the point lies on a contact kink (a module at ``h = t0``).
    - `start`, `end` (static): the indices of the special points (`EquilibriumDiagram.points`)
      the branch starts and ends at, ``-1`` for the start state or an end that is none.
    - `end_reason` (static): why the branch ends (``"boundary"``: an end of the height range or
      ``|h_j| = 2``; ``"branch point"``; ``"closed"``: back at its start; ``"point limit"``).
    - `control` (static): the diagram's control, which `unstable_directions` reports.
    """

    coords: Float[Array, "P D1"]
    height: Float[Array, " P"]
    force: Float[Array, " P"]
    energy: Float[Array, " P"]
    module_heights: Float[Array, "P N"]
    module_twists: Float[Array, "P N"]
    unstable_height: Int[Array, " P"]
    unstable_force: Int[Array, " P"]
    kink: Bool[Array, " P"]
    start: int = eqx.field(static=True)
    end: int = eqx.field(static=True)
    end_reason: str = eqx.field(static=True)
    control: str = eqx.field(static=True)

    @property
    def unstable_directions(self) -> Int[Array, " P"]:
        """The unstable directions under the diagram's control (0: stable)."""
        return self.unstable_height if self.control == "height" else self.unstable_force

    def __repr__(self) -> str:
        H = np.asarray(self.height)
        u = np.asarray(self.unstable_directions)
        return (f"Branch({H.size} points, H {H[0]:.4g} -> {H[-1]:.4g}, unstable directions "
                f"{int(u.min())}..{int(u.max())}, points {self.start} -> {self.end}, "
                f"{self.end_reason})")


class SpecialPoint(eqx.Module):
    """A limit point (a fold of the control: ``dH/ds = 0`` under displacement control,
    ``dF/ds = 0`` under force control) or a branch point (several branches cross) of an
    equilibrium diagram.

    **Fields:** `kind` (static, `POINT_KINDS`); `height`, `force`, `energy`; `coords`
    ``(D + 1,)``; `module_heights`, `module_twists` ``(N,)``; `branches` (static): the indices
    of the branches through it (for a branch point, those that start or end at it or at a copy
    of it with alike modules permuted); `multiplicity` (static): the number of null directions
    of the control's Hessian there; `eigenvectors` ``(m, D + 1)``: those null directions in the
    coordinates ``y`` (unit in the arc-length metric; a branch point's in the displacement
    control's Hessian, whose ``H`` entry is 0); `module_eigenvectors` ``(m, 2N)``: the same as
    changes of ``(h_1 … h_N, φ_1 … φ_N)``; `on_kink` (static): the point lies on a contact
    kink (one-sided derivatives; no eigenvectors); `unfollowed` (static): half-branches through
    a branch point whose first step off it did not converge (the continuum of tilted branches
    an off-axis branch point of an axisymmetric chain has; docs/model.md).
    """

    kind: str = eqx.field(static=True)
    height: Float[Array, ""]
    force: Float[Array, ""]
    energy: Float[Array, ""]
    coords: Float[Array, " D1"]
    module_heights: Float[Array, " N"]
    module_twists: Float[Array, " N"]
    eigenvectors: Float[Array, "m D1"]
    module_eigenvectors: Float[Array, "m 2N"]
    branches: tuple[int, ...] = eqx.field(static=True)
    multiplicity: int = eqx.field(static=True)
    on_kink: bool = eqx.field(static=True)
    unfollowed: int = eqx.field(static=True)

    def __repr__(self) -> str:
        return (f"SpecialPoint({self.kind}, H = {float(self.height):.6g}, F = "
                f"{float(self.force):.6g}, multiplicity {self.multiplicity}, branches "
                f"{list(self.branches)}{', on a contact kink' if self.on_kink else ''})")


class EquilibriumDiagram(eqx.Module):
    """The equilibrium diagram of a chain under a top-panel constraint (`equilibrium_diagram`):
    every branch connected to the start state through the branch points met, in the range of
    top heights, with its stability under the control.

    **Fields:**

    - `branches`: tuple of `Branch`.
    - `points`: tuple of `SpecialPoint` (limit points of the control and branch points).
    - `control`, `twist`, `model` (static): ``"height"`` (displacement control) or
      ``"force"``; ``"free"`` or ``"locked"``; ``"axial"`` or ``"full"``.
    - `permutations` (static): the number of permutations of alike modules that the branches
      were deduplicated by (1: none; a branch stands for every copy of it with alike modules
      permuted, which has the same height and force everywhere).
    - `complete` (static): every branch found was traced (no limit on their number was met).
    """

    branches: tuple[Branch, ...]
    points: tuple[SpecialPoint, ...]
    control: str = eqx.field(static=True)
    twist: str = eqx.field(static=True)
    model: str = eqx.field(static=True)
    permutations: int = eqx.field(static=True)
    complete: bool = eqx.field(static=True)

    def limit_points(self) -> list[SpecialPoint]:
        return [pt for pt in self.points if pt.kind == "limit"]

    def branch_points(self) -> list[SpecialPoint]:
        return [pt for pt in self.points if pt.kind == "branch"]

    def __repr__(self) -> str:
        nb = len(self.branch_points())
        nl = len(self.limit_points())
        pts = sum(int(np.asarray(b.height).size) for b in self.branches)
        dedup = (f", deduplicated over {self.permutations} permutations of alike modules"
                 if self.permutations > 1 else "")
        return (f"EquilibriumDiagram({len(self.branches)} branches, {pts} points, {nb} branch "
                f"point(s), {nl} limit point(s) under {self.control} control, twist "
                f"{self.twist}, {self.model} model{dedup}"
                f"{'' if self.complete else ', INCOMPLETE'})")
