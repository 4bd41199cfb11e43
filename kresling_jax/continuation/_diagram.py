"""The complete equilibrium diagram of a chain: the branches traced from the start state,
generation by generation, with branch switching at every branch point met; branches related by
permutations of alike modules traced once (docs/model.md, "Equilibrium paths").
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import check_int, check_real
from ..compression import MAX_HEIGHT_PER_MODULE, compression_path, default_stop
from ..compression._checks import check_chain, check_height, check_twist
from ..geometry import Chain, stress_free_pose, strongly_typed
from ._results import CONTROLS, Branch, EquilibriumDiagram, SpecialPoint
from ._space import Space
from ._switch import analyse, kink_candidates, smooth_candidates
from ._system import MODELS, Problem, coordinate_count, embed_axial, padded, problem, slots
from ._trace import (
    BOUNDARY,
    BRANCH,
    CLOSED,
    FAILED,
    FOLD,
    FULL,
    KINK,
    KINKED,
    Settings,
    columns,
    kink_tolerance,
    trace,
)

START_STEP = 1e-3  # arc length from a branch point to the first point of a branch leaving it
_SINGULAR = 1e-7  # a singular value this small relative to the largest is a null direction
_MIN_CAP = 1.0 / 600  # the smallest step cap of a continuation, relative to ds_max
_CONTINUED = -1  # status of a piece cut and continued by another
# A piece's fields with one entry per point.
_POINT_FIELDS = ("y", "counts_before", "counts_after", "tests_before", "tests_after", "tangent",
                 "force", "energy", "flags")
_REASONS = {BOUNDARY: "boundary", BRANCH: "branch point", KINK: "branch point",
            CLOSED: "closed", FULL: "point limit", FAILED: "step below minimum"}


@dataclasses.dataclass
class _Start:
    y: np.ndarray
    t: np.ndarray
    ds: float
    origin: int  # the branch point it leaves (-1: none)
    half: int = -1  # which of its half-branches
    parent: int = -1  # the piece it continues, with a smaller step (-1: none)
    ds_max: float = math.inf


@dataclasses.dataclass
class _Half:
    u: np.ndarray  # unit direction in module coordinates
    d: np.ndarray  # unit direction of y (arc-length metric)
    piece: int | None = None  # the piece that traced it (from either end)
    queued: bool = False


@dataclasses.dataclass
class _BranchPoint:
    y: np.ndarray
    m: np.ndarray
    on_kink: np.ndarray
    multiplicity: int
    force: float
    energy: float
    eigenvectors: np.ndarray | None = None
    halves: list = dataclasses.field(default_factory=list)
    pieces: set = dataclasses.field(default_factory=set)


def _start_state(ch: Chain, start: float, stop: float, locked: bool, model: str, dtype):
    """``y`` of the start state: the stress-free state at ``H = N``, else the stable
    equilibrium `kresling_jax.compression.compression_path` starts from."""
    N = ch.num_modules
    if abs(start - N) < 1e-12:
        z, g = stress_free_pose(ch)
        ya = jnp.concatenate([z[1:-1], g[1:], z[-1:]]).astype(dtype)
    else:
        step = math.copysign(min(1e-3, abs(stop - start)), stop - start)
        path = compression_path(ch, jnp.asarray([start, start + step], dtype),
                                twist="locked" if locked else "free")
        ya = jnp.concatenate([path.coords[0], jnp.asarray([start], dtype)])
    return ya if model == "axial" else embed_axial(N, ya)


class _Diagram:
    """The state of `equilibrium_diagram` between generations: the traced pieces, the branch
    points with their half-branches, the queue."""

    def __init__(self, p: Problem, s: Settings, space: Space, num_points: int):
        self.p, self.s, self.space, self.num_points = p, s, space, num_points
        self.dtype = p.weights.dtype
        self.pieces: list[dict] = []
        self.bps: list[_BranchPoint] = []

    def trace(self, starts: list[_Start]) -> list[dict]:
        out = []
        cols = columns(starts[0].y.shape[0]) if starts else {}
        for st in starts:
            piece = trace(self.p, self.s, jnp.asarray(st.y, self.dtype),
                          jnp.asarray(st.t, self.dtype), jnp.asarray(st.ds, self.dtype),
                          jnp.asarray(st.ds_max, self.dtype), jnp.asarray(st.origin >= 0),
                          self.num_points)
            table = np.asarray(piece.table)[:int(piece.num)]
            pc = {name: np.array(table[:, sl]) for name, sl in cols.items()}
            for name in ("force", "energy", "flags"):
                pc[name] = pc[name][:, 0]
            for name in ("counts_before", "counts_after", "flags"):
                pc[name] = np.rint(pc[name]).astype(int)
            pc.update(start=st, status=int(piece.status), end=None, dropped=False)
            out.append(pc)
        return out

    def switching(self, y) -> np.ndarray:
        """``h_j - t0`` of every slot (``inf`` for an inert module, or without contact)."""
        ch = self.p.chain
        h = self.space.slot_modules(y)[0]
        live = np.asarray(self.p.active) > 0
        if float(ch.contact_stiffness) <= 0:
            return np.full(h.shape, np.inf)
        return np.where(live, h - float(ch.thickness), np.inf)

    def register(self, y, on_kink, m, force, energy) -> tuple[int, np.ndarray]:
        """The registered branch point at `y` or at a copy of it with alike modules permuted:
        ``(index, permutation onto it)``; registered (not yet analysed) if new."""
        mv = self.space.of(y)
        for i, bp in enumerate(self.bps):
            q = self.space.match(mv, bp.m)
            if q is not None:
                return i, q
        self.bps.append(_BranchPoint(y=np.asarray(y), m=mv, on_kink=np.asarray(on_kink, bool),
                                     multiplicity=int(m), force=float(force),
                                     energy=float(energy)))
        return len(self.bps) - 1, self.space.perms[0]

    def analyse(self, y, on_kink, near):
        """`analyse` at one point (host arrays), refined within the symmetry of the point
        `near` on the branch that arrived there."""
        M = int(min(max(self.space.S - 1, 2), self.p.size))
        an = analyse(self.p, jnp.asarray(y, self.dtype), jnp.asarray(on_kink),
                     jnp.asarray(self.space.projector(near), self.dtype), M)
        return jax.tree_util.tree_map(np.asarray, an)

    def halves(self, bp: _BranchPoint, an) -> None:
        """The half-branches of `bp` from its `Analysis`: the directions of every branch
        through it, deduplicated over the permutations that fix it."""
        M = an.left.shape[0]
        if np.any(bp.on_kink):
            dirs, _ = kink_candidates(an, bp.on_kink, self.space.w)
            bp.eigenvectors = np.zeros((0, bp.y.shape[0]))
        else:
            m = int(min(max(bp.multiplicity, 1), M))
            lines = smooth_candidates(an, m)
            dirs = np.concatenate([lines, -lines]) if lines.size else lines
            left = an.left[M - m:]
            bp.eigenvectors = np.concatenate([left, np.zeros((m, 1))], axis=1)
        for d in dirs:
            u = self.space.direction(d)
            if self.half_of(bp, u, 1e-6) is None:
                bp.halves.append(_Half(u=u, d=d))

    def half_of(self, bp: _BranchPoint, u, tol=0.05):
        """The half-branch of `bp` along direction `u` (module coordinates), up to the
        permutations that fix `bp`, or None."""
        best, arg = -1.0, None
        for q in self.space.stabiliser(bp.m):
            v = self.space.act(q, u)
            for k, h in enumerate(bp.halves):
                c = float(v @ h.u)
                if c > best:
                    best, arg = c, k
        return arg if best > 1 - tol else None

    def arrive(self, pieces: list[dict], offset: int) -> list[_Start]:
        """Register the branch point each piece ended at and mark the half-branch it arrived
        along as traced (a piece that a piece from the other end traced already is dropped).
        A piece that ended at no branch point (the step jumped between two branches, which
        the counts took for one) is cut at its last regular point: **returns** the
        continuations to trace, with a smaller step."""
        ends = [k for k, pc in enumerate(pieces) if pc["status"] in (BRANCH, KINK)]
        ys = [pieces[k]["y"][-1] for k in ends]
        tol = kink_tolerance(self.dtype)
        kinks = [(np.abs(self.switching(y)) <= tol) & (pieces[k]["status"] == KINK)
                 for k, y in zip(ends, ys)]
        analyses = [self.analyse(y, on, pieces[k]["y"][max(len(pieces[k]["y"]) - 2, 0)])
                    for k, y, on in zip(ends, ys, kinks)]
        again = []
        arrived = []
        for k, y, on, an in zip(ends, ys, kinks, analyses):
            pc = pieces[k]
            y = np.asarray(an.y)  # refined
            pc["y"][-1] = y
            if pc["status"] == BRANCH:
                S = an.singular_values
                m = int(np.sum(S < _SINGULAR * S[0]))
                if m == 0 or float(an.refined) > 1e-8:
                    cap = min(pc["start"].ds_max, float(self.s.ds_max)) / 8.0
                    for name in _POINT_FIELDS:
                        pc[name] = pc[name][:-1]
                    pc["status"] = _CONTINUED
                    if cap >= _MIN_CAP * float(self.s.ds_max) and len(pc["y"]):
                        again.append(_Start(y=pc["y"][-1], t=pc["tangent"][-1], ds=cap,
                                            origin=-1, parent=offset + k, ds_max=cap))
                    else:
                        pc["status"] = FAILED
                    continue
            else:
                m = int(np.sum(on))
            pc["force"][-1], pc["energy"][-1] = float(an.force), float(an.energy)
            pc["end"] = self.register(y, on, m, an.force, an.energy)
            bp = self.bps[pc["end"][0]]
            if bp.eigenvectors is None:
                self.halves(bp, an)
            arrived.append(k)
        for k in arrived:
            pc = pieces[k]
            i, q = pc["end"]
            bp = self.bps[i]
            back = pc["y"][-2] - pc["y"][-1] if len(pc["y"]) >= 2 else -pc["tangent"][-1]
            u = self.space.act(q, self.space.direction(back))
            cls = self.half_of(bp, u, tol=0.1)
            index = offset + k
            if cls is None:
                bp.halves.append(_Half(u=u, d=np.zeros_like(bp.y), piece=index))
            else:
                half = bp.halves[cls]
                other = half.piece
                if other is not None and other not in (index, -1) and not (
                        self.piece(other, pieces, offset)["dropped"]):
                    # The same piece from its other end, traced in the same generation.
                    pc["dropped"] = True
                    continue
                half.piece = index
            bp.pieces.add(index)
        for k, pc in enumerate(pieces):
            st = pc["start"]
            if st.origin >= 0 and not pc["dropped"]:
                self.bps[st.origin].pieces.add(offset + k)
        return again

    def piece(self, k: int, pieces: list[dict], offset: int) -> dict:
        return self.pieces[k] if k < offset else pieces[k - offset]

    def queue(self) -> list[_Start]:
        """The half-branches of every branch point still to trace."""
        out = []
        for i, bp in enumerate(self.bps):
            for k, h in enumerate(bp.halves):
                if h.piece is None and not h.queued:
                    h.queued = True
                    out.append(_Start(y=bp.y, t=h.d, ds=START_STEP, origin=i, half=k))
        return out

    def claim(self, starts: list[_Start], pieces: list[dict], offset: int) -> None:
        """The half-branches the queued `starts` traced (their pieces)."""
        for k, (st, pc) in enumerate(zip(starts, pieces)):
            if st.origin >= 0:
                # A half-branch whose first step did not land is none (-1).
                landed = pc["status"] != FAILED or len(pc["y"]) > 1
                self.bps[st.origin].halves[st.half].piece = offset + k if landed else -1


def equilibrium_diagram(
    ch: Chain,
    start=None,
    stop=None,
    *,
    control: str = "height",
    twist: str = "free",
    model: str = "auto",
    deduplicate: bool = True,
    ds_max: float = 0.05,
    max_points: int = 400,
    max_branches: int = 2000,
) -> EquilibriumDiagram:
    """The complete equilibrium diagram of a chain pressed between two top heights.

    Pseudo-arc-length continuation of the equilibria of `ch` (docs/model.md, "Equilibrium
    paths") from the start state at `start` towards `stop`, passing every limit point; at every
    branch point met, every branch through it is followed in turn (branch switching), until
    none is left: every branch connected to the start state within the range of heights. Each
    point carries its number of unstable directions under either control; the limit points of
    `control` and the branch points are located by bisection on their test functions.

    **Arguments:**

    - `ch`: the `Chain` (the axial model needs uniform trusses in each module).
    - `start`, `stop`: the range of top heights (``h0``, in ``(0, 2N]``); default ``N`` (the
      stress-free state) and `kresling_jax.compression.default_stop`. The start state is the
      stress-free state at ``H = N``, elsewhere the one `compression_path` starts from.
    - `control`: ``"height"`` (displacement control, default) or ``"force"``: which Hessian
      decides stability (over ``x``, or over ``x`` and ``H``) and which folds are limit points
      (of ``H``, or of ``F``). The curve itself is the same.
    - `twist`: ``"free"`` (default) or ``"locked"`` (the top twist held at its start value).
    - `model`: ``"auto"`` (default: ``"axial"`` for uniform trusses in each module, else
      ``"full"``), ``"axial"`` (heights and twists of the panels) or ``"full"`` (every panel's
      six coordinates, the top panel free to shift and tilt: off-axis branch points, such as
      tilting, appear; a chain with one-sided defects starts at ``H = N``).
    - `deduplicate`: trace one branch of every set of copies with alike modules permuted
      (default True; the axial model only).
    - `ds_max`: the largest step in arc length (default 0.05; ``h0``, twists times ``R0``);
      `max_points`: points per branch at most (default 400); `max_branches`: branches at most
      (default 2000; `EquilibriumDiagram.complete` is False where it was reached).

    **Returns:** an `EquilibriumDiagram` (concrete; not jittable; float64 only). Raises
    `ValueError` or `TypeError` naming a bad argument.
    """
    if not isinstance(ch, Chain):
        raise TypeError(f"ch must be a kresling_jax Chain, got {type(ch).__name__}")
    if model not in MODELS + ("auto",):
        raise ValueError(f"model must be one of {MODELS + ('auto',)}, got {model!r}")
    uniform = ch.is_uniform
    model = ("axial" if uniform else "full") if model == "auto" else model
    if model == "axial":
        check_chain(ch)
    check_twist(twist)
    if control not in CONTROLS:
        raise ValueError(f"control must be one of {CONTROLS}, got {control!r}")
    ds_max = float(check_real("ds_max", ds_max, low=0.0, low_open=True, scalar=True,
                              unit="h0"))
    max_points = check_int("max_points", max_points, low=3)
    max_branches = check_int("max_branches", max_branches, low=1)
    N = ch.num_modules
    start = check_height("start", float(N) if start is None else start, N)
    stop = check_height("stop", default_stop(ch) if stop is None else stop, N)
    if start == stop:
        raise ValueError(f"start and stop must differ (the press must move), got {start:g} for "
                         "both")
    if not uniform and start != N:
        raise ValueError(f"start must be {N} (the stress-free state) for a chain with one-sided "
                         f"defects, got {start:g}")
    dtype = jnp.result_type(ch.R0)
    if dtype != jnp.float64:
        raise ValueError(f"ch must be in float64 (jax_enable_x64), got {dtype}: in float32 the "
                         "branch points and the unstable directions drown in round-off")
    ch = strongly_typed(ch)
    locked = twist == "locked"
    y_own = _start_state(ch, start, stop, locked, model, dtype)
    # Padded with inert modules to a few sizes: chains of up to four modules share one program.
    big, active = padded(ch, slots(N))
    space = Space(problem(big, model, jnp.asarray(locked), jnp.zeros(
        coordinate_count(big.num_modules, model), dtype), active), N, deduplicate)
    y0 = jnp.asarray(space.pad_y(np.asarray(y_own)), dtype)
    p = problem(big, model, jnp.asarray(locked), y0[:-1], active)
    s = Settings(ds_max=jnp.asarray(ds_max, dtype), ds_min=jnp.asarray(1e-10, dtype),
                 lo=jnp.asarray(min(start, stop), dtype), hi=jnp.asarray(max(start, stop), dtype),
                 h_max=jnp.asarray(MAX_HEIGHT_PER_MODULE, dtype),
                 control=jnp.asarray(CONTROLS.index(control), jnp.int32))
    dg = _Diagram(p, s, space, int(max_points))
    direction = np.zeros(y0.shape[0])
    direction[-1] = math.copysign(1.0, stop - start)
    queue = [_Start(y=np.asarray(y0), t=direction, ds=0.2 * ds_max, origin=-1)]
    complete = True
    while queue:
        room = int(max_branches) - len(dg.pieces)
        if len(queue) > room:
            complete = False
            queue = queue[:max(room, 0)]
            if not queue:
                break
        pieces = dg.trace(queue)
        offset = len(dg.pieces)
        dg.claim(queue, pieces, offset)
        again = dg.arrive(pieces, offset)
        dg.pieces.extend(pieces)
        queue = again + dg.queue()
    return _assemble(dg, control, twist, complete)


def _merged(dg: _Diagram) -> tuple[list[dict], dict[int, int]]:
    """The pieces with every continuation appended to the piece it continues (its first point,
    the parent's last, left out); **returns** them and the map from a raw piece to its merged
    one."""
    child = {pc["start"].parent: k for k, pc in enumerate(dg.pieces) if pc["start"].parent >= 0}
    out, where = [], {}
    for k, pc in enumerate(dg.pieces):
        if pc["start"].parent >= 0 or pc["dropped"]:
            continue
        run = [k]
        while run[-1] in child:
            run.append(child[run[-1]])
        last = dg.pieces[run[-1]]
        if last["dropped"] or (last["status"] == FAILED and len(run) == 1 and len(pc["y"]) <= 1):
            continue
        merged = dict(pc)
        for f in _POINT_FIELDS:
            merged[f] = np.concatenate([pc[f]] + [dg.pieces[j][f][1:] for j in run[1:]])
        merged.update(status=last["status"], end=last["end"])
        for j in run:
            where[j] = len(out)
        out.append(merged)
    return out, where


def _assemble(dg: _Diagram, control: str, twist: str, complete: bool) -> EquilibriumDiagram:
    space, dtype = dg.space, dg.dtype
    N = space.N
    pieces, where = _merged(dg)

    def arr(a, kind=None):
        return jnp.asarray(a, kind or dtype)

    points: list[SpecialPoint] = []
    bp_index = {}
    for i, bp in enumerate(dg.bps):
        members = sorted({where[k] for k in bp.pieces if k in where})
        if not members:
            continue
        bp_index[i] = len(points)
        h, g = space.modules(bp.y)
        own = space.unpad(bp.y)
        vecs = bp.eigenvectors if bp.eigenvectors is not None else np.zeros((0, bp.y.size))
        mod = np.array([np.concatenate(space.modules(v)) for v in vecs]).reshape(-1, 2 * N)
        vecs = np.array([space.unpad(v) for v in vecs]).reshape(-1, own.size)
        points.append(SpecialPoint(
            kind="branch", height=arr(bp.y[-1]), force=arr(bp.force), energy=arr(bp.energy),
            coords=arr(own), module_heights=arr(h), module_twists=arr(g),
            eigenvectors=arr(vecs), module_eigenvectors=arr(mod), branches=tuple(members),
            multiplicity=int(bp.multiplicity), on_kink=bool(np.any(bp.on_kink)),
            unfollowed=sum(h.piece == -1 for h in bp.halves)))
    c = CONTROLS.index(control)
    branches = []
    for pc in pieces:
        bi = len(branches)
        flags = pc["flags"]
        counts = pc["counts_before"].copy()
        counts[0] = pc["counts_after"][0]
        for j in range(len(flags)):
            kink_fold = bool(flags[j] & KINKED) and (
                np.sign(pc["tests_before"][j, c]) != np.sign(pc["tests_after"][j, c]))
            if not (flags[j] & FOLD or kink_fold):
                continue
            if flags[j] & FOLD:  # its arriving side is the step's start
                counts[j] = pc["counts_after"][j - 1]
            y = pc["y"][j]
            h, g = space.modules(y)
            own = space.unpad(y)
            points.append(SpecialPoint(
                kind="limit", height=arr(y[-1]), force=arr(pc["force"][j]),
                energy=arr(pc["energy"][j]), coords=arr(own), module_heights=arr(h),
                module_twists=arr(g), eigenvectors=arr(np.zeros((0, own.size))),
                module_eigenvectors=arr(np.zeros((0, 2 * N))), branches=(bi,),
                multiplicity=1, on_kink=bool(kink_fold), unfollowed=0))
        hs, gs = zip(*(space.modules(y) for y in pc["y"]))
        st = pc["start"]
        start = -1 if st.origin < 0 else bp_index.get(st.origin, -1)
        end = -1 if pc["end"] is None else bp_index.get(pc["end"][0], -1)
        branches.append(Branch(
            coords=arr(np.stack([space.unpad(y) for y in pc["y"]])),
            height=arr(pc["y"][:, -1]), force=arr(pc["force"]),
            energy=arr(pc["energy"]), module_heights=arr(np.stack(hs)),
            module_twists=arr(np.stack(gs)), unstable_height=arr(counts[:, 0], jnp.int32),
            unstable_force=arr(counts[:, 1], jnp.int32),
            kink=arr((flags & KINKED) > 0, bool), start=start, end=end,
            end_reason=_REASONS.get(pc["status"], "running"), control=control))
    return EquilibriumDiagram(branches=tuple(branches), points=tuple(points), control=control,
                              twist=twist, model=space.model, permutations=len(space.perms),
                              complete=complete)
