"""The events of a compression path, read off on the host: snaps, bifurcations, limit points of
the force and force-free states by cubic Hermite interpolation, and the work of the press by
the matching quadrature (docs/model.md, "Compression tests": its events).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from ..geometry import Chain
from ._checks import check_chain, check_height, check_num, check_twist
from ._path import trace_path
from ._results import (
    _LIMITS,
    CompressionPath,
    CompressionTest,
    EquilibriumPoints,
    ForceFreeStates,
    LimitKind,
    LimitPoints,
    PathEvent,
    Snaps,
)
from ._system import tolerances

STOP_PER_MODULE = 0.1  # h0: the default stop height per module (one module: 0.1)


def default_stop(ch: Chain) -> float:
    """The default last top height of `compression_test`: ``0.1 N``; with panel contact
    (``k_c > 0``) ``0.1 + (N - 1) t0``, every module but one pressed to the contact thickness
    ``t0`` and the last to ``0.1``, as one module is (the chain compacted)."""
    N = ch.num_modules
    if float(ch.contact_stiffness) > 0:
        return STOP_PER_MODULE + (N - 1) * float(ch.thickness)
    return STOP_PER_MODULE * N


def _hermite(h0, h1, y0, y1, d0, d1):
    """The cubic Hermite interpolant on ``[h0, h1]`` of values ``y`` and derivatives ``d``."""
    w = h1 - h0

    def y(H):
        s = (H - h0) / w
        return ((2 * s**3 - 3 * s**2 + 1) * y0 + (s**3 - 2 * s**2 + s) * w * d0
                + (-2 * s**3 + 3 * s**2) * y1 + (s**3 - s**2) * w * d1)

    return y


def _hermite_root(h0, h1, y0, y1, d0, d1) -> float:
    """A root of the Hermite cubic in ``[h0, h1]``, between end values of opposite sign."""
    y = _hermite(h0, h1, y0, y1, d0, d1)
    lo, hi, ylo = h0, h1, y0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        ym = y(mid)
        if ym == 0:
            return mid
        if (ym > 0) == (ylo > 0):
            lo, ylo = mid, ym
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _hermite_extremum(h0, h1, y0, y1, d0, d1) -> float:
    """Where the Hermite cubic's derivative vanishes in ``[h0, h1]``, its end derivatives of
    opposite sign (the root of a quadratic; linear interpolation of ``d`` if it has none)."""
    w = h1 - h0
    # y'(s)·w = A s² + B s + C on s ∈ [0, 1].
    A = 6 * (y0 - y1) + 3 * w * (d0 + d1)
    B = 6 * (y1 - y0) - 2 * w * (2 * d0 + d1)
    C = w * d0
    roots = np.roots([A, B, C]) if abs(A) > 1e-300 or abs(B) > 1e-300 else np.array([])
    inside = [float(r.real) for r in np.atleast_1d(roots)
              if abs(r.imag) <= 1e-12 and -1e-12 <= r.real <= 1 + 1e-12]
    s = min(inside, key=lambda r: abs(r - d0 / (d0 - d1))) if inside else d0 / (d0 - d1)
    return h0 + min(max(s, 0.0), 1.0) * w


def _fold_integral(Ha, Fa, ka, Hf, Ff) -> float:
    """``∫ F dH`` from ``Ha`` to a limit point of the branch at ``Hf``, where ``F`` goes as
    ``F_f + β u + γ u²`` in ``u = √|H_f - H|`` (the square-root shape of a fold; a Hermite cubic
    cannot follow its infinite slope), ``β``, ``γ`` fitted to ``F`` and ``k_t = -dF/dH`` at
    ``Ha``."""
    sigma = math.copysign(1.0, Hf - Ha)
    u2 = abs(Hf - Ha)
    u = math.sqrt(u2)
    gamma = 2.0 * sigma * ka - (Fa - Ff) / u2
    beta = 2.0 * sigma * u * ka - 2.0 * gamma * u
    return 2.0 * sigma * (Ff * u2 / 2.0 + beta * u**3 / 3.0 + gamma * u2**2 / 4.0)


def _branch_integral(Hb, Fb, kb, He, Fe, ke) -> float:
    """``∫ F dH`` along a branch that leaves a bifurcation at ``Hb``, from ``Hb`` to ``He``: its
    state moves as ``√|H - H_b|``, and ``F`` goes as ``F_b + p2 u² + p3 u³ + p4 u⁴`` in
    ``u = √|H - H_b|``, fitted to ``k_t = -dF/dH`` at ``Hb`` and to ``F``, ``k_t`` at ``He``."""
    sigma = math.copysign(1.0, He - Hb)
    v = abs(He - Hb)
    u = math.sqrt(v)
    p2 = -sigma * kb
    # F_e - F_b - p2 v = p3 u³ + p4 u⁴;  -σ k_e - p2 = 1.5 p3 u + 2 p4 u².
    A = np.array([[u**3, u**4], [1.5 * u, 2.0 * u**2]])
    p3, p4 = np.linalg.solve(A, [Fe - Fb - p2 * v, -sigma * ke - p2])
    return sigma * (Fb * v + p2 * v**2 / 2.0 + p3 * 0.4 * v**2.5 + p4 * v**3 / 3.0)


class _Node(NamedTuple):
    """One equilibrium of the path in path order: a prescribed point or an end of an event
    (host values). `snap_module` ``>= 0``: the old branch's end at a snap, and the module that
    snaps; `flat_end`: the old branch ends at an extremum of ``F`` (alike modules peaking
    together); `bifurcation`: the old branch's end at a bifurcation without a jump, with the
    module height rates `next_rates` of the new branch; `branch_start`: the new branch's start
    there."""

    height: float
    force: float
    stiffness: float
    energy: float
    module_heights: np.ndarray
    module_twists: np.ndarray
    module_height_rates: np.ndarray
    snap_module: int = -1
    flat_end: bool = False
    bifurcation: bool = False
    branch_start: bool = False
    next_rates: np.ndarray | None = None

    @property
    def snap(self) -> bool:
        return self.snap_module >= 0


class _Snap(NamedTuple):
    before: _Node
    after: _Node
    module: int
    interval: int


class _Limit(NamedTuple):
    height: float
    force: float
    kind: LimitKind
    module: int


class _Zero(NamedTuple):
    height: float
    energy: float
    stable: bool


def _nodes(points: EquilibriumPoints) -> list[_Node]:
    keys = _Node._fields[:7]
    arrays = [np.asarray(getattr(points, k), float) for k in keys]
    return [_Node(*(a[i] for a in arrays)) for i in range(arrays[0].shape[0])]


def _at_fold(a: _Node, b: _Node) -> bool:
    """Whether ``b`` ends its branch at a limit point of ``H`` seen from ``a``: the stiffness there
    is far beyond what the force change over the interval allows (it is infinite at a fold)."""
    w = abs(b.height - a.height)
    return b.snap and bool(abs(b.stiffness) * w > 10.0 * abs(b.force - a.force))


def _limit_code(kind: LimitKind) -> int:
    return next(code for code, item in _LIMITS.items() if bool(kind == item))


def _maximum(stiffness_above: float) -> LimitKind:
    """A maximum of ``F(H)`` where ``k_t = -dF/dH`` is positive on its larger-``H`` side."""
    return LimitKind.snap_through if stiffness_above > 0 else LimitKind.snap_back


def compression_test(
    ch: Chain,
    start=None,
    stop=None,
    num: int = 201,
    *,
    twist: str = "free",
) -> CompressionTest:
    """A quasi-static compression test with its snaps, limit points and force-free states.

    Runs `compression_path` on ``num`` equally spaced top heights from `start` to `stop`, then
    reads off the events (docs/model.md, "Compression tests"): snaps and bifurcations from the
    path's events, limit points of the force and its zeros from cubic Hermite interpolation on
    each smooth piece, and the work of the press from the matching quadrature.

    **Arguments:**

    - `ch`: the `Chain` (uniform trusses in each module).
    - `start`: first top-panel height (default ``N``: every module stress-free).
    - `stop`: last top-panel height (default ``0.1 N``; with panel contact ``0.1 + (N - 1) t0``:
      every module but the last pressed to the contact thickness); both in ``(0, 2N]`` and
      different.
    - `num`: number of heights, ``>= 2`` (default 201).
    - `twist`: ``"free"`` (default) or ``"locked"`` (`TWIST_FIXTURES`).

    **Returns:** a `CompressionTest` (concrete arrays; not jittable: the number of events is
    data-dependent). Raises `ValueError`/`TypeError` naming a bad argument.
    """
    check_chain(ch)
    check_twist(twist)
    N = ch.num_modules
    num = check_num(num)
    start = check_height("start", float(N) if start is None else start, N)
    stop = check_height("stop", default_stop(ch) if stop is None else stop, N)
    if start == stop:
        raise ValueError(f"start and stop must differ (the press must move), got {start:g} for "
                         "both")
    heights = jnp.linspace(start, stop, num, dtype=jnp.result_type(ch.R0))
    path = trace_path(ch, jnp.asarray(twist == "locked"), heights)
    return path_events(ch, path, twist)


def _path_nodes(path: CompressionPath):
    """The path's points with the two ends of every event, in path order. **Returns**
    ``(nodes, cut, where, snaps, bifurcations)``: ``cut[k]`` a jump between nodes ``k`` and
    ``k + 1``, ``where[i]`` the node of point ``i``."""
    pts, before, after = _nodes(path.points), _nodes(path.before), _nodes(path.after)
    snap = np.asarray(path.event_kind == PathEvent.snap)
    bifurcation = np.asarray(path.event_kind == PathEvent.bifurcation)
    ties = np.asarray(path.tie)
    kscale = max(float(np.max(np.abs(np.asarray(path.points.stiffness)))), 1e-300)
    H = np.asarray(path.points.height, float)
    direction = np.sign(H[-1] - H[0])
    nodes, cut, where, snaps, bifurcations = [], [], [], [], []
    for i, pt in enumerate(pts):
        if snap[i] or bifurcation[i]:
            b, a = before[i], after[i]
            # Alike modules that all reach their peak force together: the old branch ends with
            # zero stiffness, at an extremum of F (round-off aside).
            if bool(ties[i]) and abs(b.stiffness) <= 1e-3 * kscale:
                b = b._replace(flat_end=True, stiffness=0.0)
            if snap[i]:
                dh = (a.module_heights - b.module_heights) * (direction or -1.0)
                b = b._replace(snap_module=int(np.argmax(dh)))
                snaps.append(_Snap(before=b, after=a, module=b.snap_module, interval=i))
            else:
                bifurcations.append(b.height)
                b = b._replace(bifurcation=True, next_rates=pt.module_height_rates)
                a = a._replace(branch_start=True)
            nodes += [b, a]
            cut += [bool(snap[i]), False]
        where.append(len(nodes))
        nodes.append(pt)
        cut.append(False)
    return nodes, cut, where, snaps, bifurcations


def _work(nodes: list[_Node], cut: list[bool]) -> tuple[np.ndarray, np.ndarray]:
    """The work of the press ``-∫ F dH`` and the energy released by snaps, at every node."""
    W = np.zeros(len(nodes))
    D = np.zeros(len(nodes))
    for k in range(len(nodes) - 1):
        a, b = nodes[k], nodes[k + 1]
        W[k + 1], D[k + 1] = W[k], D[k]
        if cut[k]:
            D[k + 1] += a.energy - b.energy
            continue
        w = b.height - a.height
        if _at_fold(a, b):
            W[k + 1] -= _fold_integral(a.height, a.force, a.stiffness, b.height, b.force)
            continue
        if a.branch_start and w != 0:
            W[k + 1] -= _branch_integral(a.height, a.force, a.stiffness, b.height, b.force,
                                         b.stiffness)
            continue
        # ∫F dH by the trapezoid with the end-derivative correction (F' = -k): exact for cubics.
        W[k + 1] -= w * 0.5 * (a.force + b.force) + w**2 / 12.0 * (b.stiffness - a.stiffness)
    return W, D


def _limits_and_zeros(nodes: list[_Node], cut: list[bool], eps: float):
    """The limit points of the force (`_Limit`) and its zeros (`_Zero`) on the smooth pieces."""
    fscale = max(float(np.max(np.abs([nd.force for nd in nodes]))), 1e-300)
    ftol = 1e4 * eps * fscale
    for k in (0, -1):  # a zero within round-off at an end is that end
        if abs(nodes[k].force) <= ftol:
            nodes[k] = nodes[k]._replace(force=0.0)
    zeros, limits = [], []
    if nodes[0].force == 0.0:
        zeros.append(_Zero(nodes[0].height, nodes[0].energy, nodes[0].stiffness > 0))
    for k in range(len(nodes) - 1):
        a, b = nodes[k], nodes[k + 1]
        if cut[k] or a.height == b.height:
            continue
        ha, hb = a.height, b.height
        if a.force * b.force < 0:
            hz = _hermite_root(ha, hb, a.force, b.force, -a.stiffness, -b.stiffness)
            s = (hz - ha) / (hb - ha)
            e = _hermite(ha, hb, a.energy, b.energy, -a.force, -b.force)(hz)
            zeros.append(_Zero(hz, e, (1 - s) * a.stiffness + s * b.stiffness > 0))
        if b.flat_end and a.stiffness != 0:
            # The old branch ends at an extremum of F: a maximum where k_t > 0 on its larger-H
            # side (the approach, when compressing).
            kind = _maximum(a.stiffness if ha > hb else -a.stiffness)
            module = b.snap_module if b.snap else int(np.argmax(b.next_rates))
            limits.append(_Limit(hb, b.force, kind, module))
            continue
        if a.stiffness * b.stiffness < 0 and not _at_fold(a, b):
            if a.bifurcation or b.bifurcation:
                # The old branch's stiffness vanishes at the bifurcation itself.
                end = a if a.bifurcation else b
                hl, fl = end.height, end.force
            else:
                hl = _hermite_extremum(ha, hb, a.force, b.force, -a.stiffness, -b.stiffness)
                fl = _hermite(ha, hb, a.force, b.force, -a.stiffness, -b.stiffness)(hl)
            kind = _maximum(a.stiffness if ha > hb else b.stiffness)
            through = kind == LimitKind.snap_through
            beyond = fl - max(a.force, b.force) if through else min(a.force, b.force) - fl
            if beyond < -1e-6 * fscale:
                continue  # k changed sign through a pole, not a zero: no extremum of F
            rates = 0.5 * (a.module_height_rates + b.module_height_rates)
            module = int(np.argmax(rates))
            if a.bifurcation or b.bifurcation:
                # Which module goes is seen on the new branch (the ends' rates are singular).
                module = int(np.argmax((a if a.bifurcation else b).next_rates))
            elif b.snap:
                module = b.snap_module  # F peaks where the branch ends: the snapping module
            limits.append(_Limit(hl, fl, kind, module))
    if len(nodes) > 1 and nodes[-1].force == 0.0:
        zeros.append(_Zero(nodes[-1].height, nodes[-1].energy, nodes[-1].stiffness > 0))
    return limits, zeros


def path_events(ch: Chain, path: CompressionPath, twist: str = "free") -> CompressionTest:
    """The events, work and released energy of a `CompressionPath` of `ch` (what
    `compression_test` adds to the path; concrete). `twist` names the fixture the path used."""
    check_twist(twist)
    N = ch.num_modules
    dtype = path.points.height.dtype
    nodes, cut, where, snaps, bifurcations = _path_nodes(path)
    W, D = _work(nodes, cut)
    limits, zeros = _limits_and_zeros(nodes, cut, tolerances(dtype).eps)

    def arr(values, integer=False):
        a = np.asarray(values, dtype=np.int32 if integer else float)
        return jnp.asarray(a, jnp.int32 if integer else dtype)

    def ends(side, key):
        return arr([getattr(getattr(sn, side), key) for sn in snaps]).reshape((len(snaps), N))

    return CompressionTest(
        path=path,
        snaps=Snaps(
            height=arr([sn.before.height for sn in snaps]),
            force_before=arr([sn.before.force for sn in snaps]),
            force_after=arr([sn.after.force for sn in snaps]),
            energy_released=arr([sn.before.energy - sn.after.energy for sn in snaps]),
            module=arr([sn.module for sn in snaps], integer=True),
            module_heights_before=ends("before", "module_heights"),
            module_heights_after=ends("after", "module_heights"),
            module_twists_before=ends("before", "module_twists"),
            module_twists_after=ends("after", "module_twists"),
            interval=arr([sn.interval for sn in snaps], integer=True)),
        limit_points=LimitPoints(height=arr([lp.height for lp in limits]),
                                 force=arr([lp.force for lp in limits]),
                                 kind=arr([_limit_code(lp.kind) for lp in limits], integer=True),
                                 module=arr([lp.module for lp in limits], integer=True)),
        force_free=ForceFreeStates(height=arr([z.height for z in zeros]),
                                   energy=arr([z.energy for z in zeros]),
                                   stable=jnp.asarray(np.asarray([z.stable for z in zeros], bool))),
        bifurcations=arr(bifurcations),
        work=arr(W[where]),
        released=arr(D[where]),
        twist=twist,
    )
