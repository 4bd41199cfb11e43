"""`deployment_probability`: sampled structures (`kresling_jax.reliability.Scatter`) released
through the basin engine (`kresling_jax.basins.basin_cells`), every module's outcome by the
energy criterion, the probability with its interval, and the likelihood-ratio gradient with
respect to the nominal values (docs/model.md, "Deployment probability")."""

from __future__ import annotations

import dataclasses
import math
import time

import equinox as eqx
import jax
import numpy as np

from .._checks import check_compression, check_int
from .._types import Array, Bool, Float, Int
from ..basins import BasinCells, Contact, Integrator, Kick, Pool, Storage, basin_cells
from ..basins._designs import DESIGN_COLUMNS, _float_dtype
from ..geometry import Chain, KreslingModule
from ..rotations import quat_to_matrix
from ..scenes import OUTCOMES, Scene
from ._scatter import GRAD_PARAMS, Nominal, Samples, Scatter, draw, scores
from ._statics import sample_statics

Z95 = 1.959963984540054  # two-sided 95 % normal quantile
_DEPLOYED, _OTHER, _INVERTED, _UNDECIDED = (OUTCOMES.index(k) for k in
                                            ("deployed", "other", "inverted", "undecided"))


def wilson_interval(k, num: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a proportion: `k` successes of `num` trials, at the normal
    quantile `z` (default: 95 %)."""
    if num <= 0:
        return 0.0, 1.0
    p, z2 = k / num, z * z
    centre = (p + z2 / (2 * num)) / (1 + z2 / num)
    half = z * math.sqrt(p * (1 - p) / num + z2 / (4 * num * num)) / (1 + z2 / num)
    return max(0.0, centre - half), min(1.0, centre + half)


def widened_interval(k: int, undecided: int, num: int) -> tuple[float, float]:
    """The 95 % interval of a probability with `k` successes, `undecided` unknown outcomes and
    `num` samples: from the Wilson lower bound with every undecided sample a failure to the
    Wilson upper bound with every one a success."""
    return wilson_interval(k, num)[0], wilson_interval(k + undecided, num)[1]


class Gradient(eqx.Module):
    """The likelihood-ratio estimate of ``∂P/∂θ`` for the nominal values ``θ`` (`GRAD_PARAMS`:
    ``delta0`` per **radian**, every module's nominal twist moved together; ``R0`` per
    stress-free height; ``compression`` per unit of the initial height), and its standard error;
    NaN where the quantity does not scatter (or scatters uniformly), where the estimator has no
    score to weigh the samples with."""

    value: Float[Array, " 3"]
    stderr: Float[Array, " 3"]

    def as_dict(self, degrees: bool = False) -> tuple[dict, dict]:
        """``(value, stderr)`` as dicts keyed by `GRAD_PARAMS` (None for NaN), ``delta0`` per
        degree with `degrees`."""
        scale = np.array([math.pi / 180 if degrees else 1.0, 1.0, 1.0])

        def one(a):
            return {k: (None if not np.isfinite(v) else float(v)) for k, v in
                    zip(GRAD_PARAMS, np.asarray(a) * scale)}

        return one(self.value), one(self.stderr)


class Reliability(eqx.Module):
    """The deployment probability of a structure under scatter (`deployment_probability`):
    ``S`` samples of ``N`` modules.

    **Fields:**

    - `probability`: the estimate that every module deploys (the midpoint of the counts with
      every undecided sample a failure and a success; the fraction deployed when none is
      undecided). `ci95` ``(2,)``: its 95 % interval (Wilson, widened over the undecided).
    - `per_module` ``(N,)``, `per_module_ci95` ``(N, 2)``: the same for each module, bottom
      first.
    - `num_samples`, `num_deployed` (every module deployed and decided), `num_undecided`.
    - `samples`: the sampled structures (`Samples`); `outcomes` ``(S, N)``: every module's
      outcome, positions in `kresling_jax.scenes.OUTCOMES`; `deployed` ``(S,)``: every module
      deployed; `status` ``(S,)``: the basin engine's `kresling_jax.basins.CellStatus` codes.
    - `cells`: the engine's `BasinCells` (final states, times, step counts).
    - `gradient`: a `Gradient`, or None.
    - `nominal`: the nominal structure the samples were drawn about; `contact`: its `Contact`
      or None. `scene(i)` rebuilds sample ``i`` as a scene to run and look at.
    - `model` (static): ``"axial"`` or ``"full"``. `seconds`: wall time of the whole call.
    """

    probability: float
    ci95: tuple
    per_module: Float[Array, " N"]
    per_module_ci95: Float[Array, "N 2"]
    num_samples: int
    num_deployed: int
    num_undecided: int
    samples: Samples
    outcomes: Int[Array, "S N"]
    deployed: Bool[Array, " S"]
    status: Int[Array, " S"]
    cells: BasinCells
    gradient: Gradient | None
    nominal: Nominal
    contact: Contact | None
    model: str = eqx.field(static=True)
    seconds: float = eqx.field(static=True)

    def scene(self, i: int, t1: float = 1000.0) -> Scene:
        """Sample `i` as a `kresling_jax.scenes.Scene` (its chain with every truss factor, its
        release height and top-panel kick, the contact, duration `t1`), to run and look at
        with `kresling_jax.scenes.run_scene`."""
        from ..geometry import chain, module
        from ..scenes import scene

        s, nom, N = self.samples, self.nominal, self.nominal.num_modules
        mods = [module(n=nom.n, R0=float(s.R0[i]), delta0=float(s.delta0[i, j]),
                       r_k=float(s.r_k[i, j]), r_c=float(nom.r_c[j])) for j in range(N)]
        c = self.contact
        ch = chain(mods, damping_scale=list(map(float, nom.damping)),
                   contact_stiffness=0.0 if c is None else c.stiffness,
                   thickness=0.02 if c is None else c.thickness)
        f = np.asarray(s.factors[i])
        ch = eqx.tree_at(lambda c: (c.k_vertical, c.k_diagonal, c.c_vertical, c.c_diagonal),
                         ch, tuple(jax.numpy.asarray(f[k], ch.R0.dtype) for k in range(4)))
        kick = dict(panel=N, velocity=tuple(map(float, s.velocity[i])),
                    omega=tuple(map(float, s.omega[i])))
        return scene(ch, float(s.compression[i]), kicks=[kick], t1=t1,
                     name=f"sample {i}", num_saves=2)

    @property
    def half_width(self) -> float:
        return 0.5 * (self.ci95[1] - self.ci95[0])

    def __repr__(self) -> str:
        lo, hi = self.ci95
        return (f"Reliability(P = {self.probability:.4f}, 95 % [{lo:.4f}, {hi:.4f}], "
                f"{self.num_deployed}/{self.num_samples} deployed, {self.num_undecided} "
                f"undecided, model {self.model}, {self.seconds:.1f} s)")


def nominal_of(design, *, compression=None, num_modules=None, damping=None,
               contact: Contact | None = None, kick: Kick | None = None) -> tuple[Nominal,
                                                                                  Contact | None]:
    """The nominal structure and its contact from a `KreslingModule` (`num_modules` alike), a
    `Chain` or a `Scene` (its chain, compression and top-panel kick), refusing what the basin
    engine does not model (loads, kicks below the top panel, unequal compressions, a damping
    rule other than ``"critical"``, a panel mass other than 1, ring inertia)."""
    scene = None
    if isinstance(design, Scene):
        scene, design = design, design.chain
        if scene.loads is not None:
            raise ValueError("deployment_probability: a scene with loads is not a release "
                             "from rest (the energy criterion needs an unloaded chain)")
        if scene.twist_rule != "min_energy" or scene.kick_frame != "space":
            raise ValueError("deployment_probability: a scene's twist_rule must be "
                             "'min_energy' and its kick_frame 'space' (as the basin engine's)")
    if isinstance(design, KreslingModule):
        N = 1 if num_modules is None else check_int("num_modules", num_modules, low=1)
        n = design.n
        one = lambda v: np.full(N, float(v))  # noqa: E731
        delta0, r_k, r_c = one(design.delta0), one(design.r_k), one(design.r_c)
        R0, factors = float(design.R0), np.ones((4, N, n))
        if int(design.chirality) != 1:
            raise ValueError("deployment_probability: the basin engine's modules are "
                             "right-handed; pass chirality +1 (the mirror image deploys alike)")
        damp = np.ones(N) if damping is None else np.broadcast_to(np.asarray(damping, float),
                                                                  (N,)).copy()
    elif isinstance(design, Chain):
        if num_modules is not None and num_modules != design.delta0.shape[0]:
            raise ValueError(f"num_modules={num_modules} differs from the chain's "
                             f"{design.delta0.shape[0]} modules")
        ch, n = design, design.n
        if ch.damping_rule != "critical" or float(ch.mass) != 1.0 or float(
                ch.inertia_factor) != 0.25:
            raise ValueError("deployment_probability: the basin engine's chain has the "
                             "'critical' damping rule, mass 1 and disk inertia")
        if any(c != 1 for c in ch.chirality):
            raise ValueError("deployment_probability: the basin engine's modules are "
                             "right-handed; pass chirality +1 (the mirror image deploys alike)")
        R0 = float(ch.R0)
        delta0, r_k, r_c = (np.asarray(v, float) for v in (ch.delta0, ch.r_k, ch.r_c))
        damp = np.asarray(ch.damping_scale, float) if damping is None else np.broadcast_to(
            np.asarray(damping, float), delta0.shape).copy()
        factors = np.stack([np.asarray(v, float) for v in (ch.k_vertical, ch.k_diagonal,
                                                           ch.c_vertical, ch.c_diagonal)])
        if contact is None and float(ch.contact_stiffness) > 0:
            contact = Contact(float(ch.contact_stiffness), float(ch.thickness))
    else:
        raise TypeError(f"deployment_probability takes a KreslingModule, a Chain or a Scene, "
                        f"got {type(design).__name__}")
    velocity, omega = np.zeros(3), np.zeros(3)
    if scene is not None:
        comps = np.asarray(scene.compression, float)
        if compression is None:
            if np.any(comps != comps[0]):
                raise ValueError("deployment_probability: the scene's modules start at "
                                 "unequal compressions; the basin engine releases every "
                                 "module of a chain at one height")
            compression = float(comps[0])
        vel, om = np.asarray(scene.velocities, float), np.asarray(scene.omegas, float)
        if np.any(vel[:-1]) or np.any(om[:-1]):
            raise ValueError("deployment_probability: the scene kicks a panel below the top; "
                             "the basin engine kicks the top panel only")
        velocity, omega = vel[-1], om[-1]
    if compression is None:
        raise ValueError("deployment_probability needs compression= (the release height, a "
                         "fraction of the stress-free height in (0, 2]) for a module or chain")
    check_compression("compression", compression)
    if kick is not None:
        velocity = velocity + np.asarray(kick.velocity)
        omega = omega + np.asarray(kick.omega)
    nom = Nominal(n=int(n), R0=R0, delta0=delta0, r_k=r_k, r_c=r_c, damping=damp,
                  compression=float(compression), velocity=velocity, omega=omega,
                  factors=factors)
    return nom, contact


def choose_model(model: str, scatter: Scatter, nom: Nominal) -> str:
    """``"axial"`` where the scatter and the nominal chain stay axisymmetric (no per-truss
    scatter, defects alike within each family of a module, no off-axis kick), ``"full"``
    otherwise; `model` ``"axial"``/``"full"`` forces it (axial only where valid)."""
    if model not in ("auto", "axial", "full"):
        raise ValueError(f"model must be 'auto', 'axial' or 'full', got {model!r}")
    f = nom.factors
    axisym = (scatter.axisymmetric and bool(np.all(f == f[..., :1]))
              and not np.any(nom.velocity[:2]) and not np.any(nom.omega[:2]))
    if model == "axial" and not axisym:
        raise ValueError("model 'axial' needs an axisymmetric scatter and chain (no "
                         "per-truss scatter or defect, no off-axis kick); use 'full' or 'auto'")
    return model if model != "auto" else ("axial" if axisym else "full")


def cells_of(samples: Samples, nom: Nominal, model: str) -> dict:
    """`basin_cells`'s arguments for the samples: design rows (one per module, or one per
    sample of one module), the design index, compressions, per-cell kicks and truss factors.
    On the axial model a module's family factors fold into its rows: ``r_k`` times
    ``k_diagonal/k_vertical`` and the common factor ``k_vertical``, so that the criterion's
    barrier is exact rather than bounded by the weaker family."""
    S, N = samples.num_samples, nom.num_modules
    f = np.array(samples.factors, float)  # (S, 4, N, n)
    r_k = np.array(samples.r_k, float)
    if model == "axial":
        ka, kb = f[:, 0, :, 0], f[:, 1, :, 0]
        r_k = r_k * kb / ka
        f[:, 1] = f[:, 0]
    rows = np.zeros((S, N, len(DESIGN_COLUMNS)), _float_dtype(None))
    rows[..., 0] = samples.R0[:, None]
    rows[..., 1] = samples.delta0
    rows[..., 2] = r_k
    rows[..., 3] = nom.r_c
    rows[..., 4] = nom.damping
    kicks = np.concatenate([samples.velocity, samples.omega], 1)
    factors = None if np.all(f == 1) else f
    index = None if N == 1 else np.arange(S * N).reshape(S, N)
    return dict(designs=rows.reshape(S * N, -1), design_index=index,
                compressions=np.asarray(samples.compression, rows.dtype),
                kicks=kicks if np.any(kicks) else None, truss_factors=factors)


def module_outcomes(cells: BasinCells, statics: dict, index: np.ndarray) -> np.ndarray:
    """Every module's outcome ``(C, N)`` (positions in `OUTCOMES`) from the cells' states
    when decided and the statics of every module's row (`index` ``(C, N)``)."""
    y = np.asarray(cells.final_states, float)
    if cells.model == "axial":
        z = y[..., 0]
        h = np.diff(z, axis=1, prepend=0.0)
    else:
        R = np.asarray(quat_to_matrix(jax.numpy.asarray(y[..., 3:7].reshape(-1, 4))))
        e3 = R.reshape(*y.shape[:2], 3, 3)[..., :, 2]
        e3 = np.concatenate([np.broadcast_to([0.0, 0.0, 1.0], e3[:, :1].shape), e3[:, :-1]],
                            1)
        p = y[..., 0:3]
        h = np.sum(e3 * np.diff(p, axis=1, prepend=0.0), -1)
    h_s, above = np.asarray(statics["h_s"])[index], np.asarray(statics["ext_above"])[index]
    on_ext = np.where(above, np.abs(h) > h_s, np.abs(h) < h_s)
    decided = (np.asarray(cells.labels) >= 0)[:, None]
    out = np.where(on_ext, np.where(h > 0, _DEPLOYED, _INVERTED), _OTHER)
    return np.where(decided, out, _UNDECIDED).astype(np.int32)


def _estimate(k: int, u: int, S: int) -> tuple[float, tuple[float, float]]:
    return (k + 0.5 * u) / S, widened_interval(k, u, S)


def gradient_of(deployed: np.ndarray, undecided: np.ndarray, score: np.ndarray) -> Gradient:
    """The likelihood-ratio gradient ``mean((D - P) s)`` of the outcomes `deployed` ``(S,)``
    (undecided samples count ½) with the scores `score` ``(S, 3)`` and its standard error,
    widened by the most the undecided samples could move it (``Σ |s| / 2S`` over them)."""
    S = deployed.shape[0]
    D = np.where(undecided, 0.5, deployed.astype(float))
    terms = (D - D.mean())[:, None] * score
    value = terms.mean(0)
    stderr = terms.std(0, ddof=1) / math.sqrt(S) if S > 1 else np.full(3, np.inf)
    stderr = stderr + np.sum(np.abs(score) * undecided[:, None], 0) / (2 * S)
    return Gradient(value=value, stderr=stderr)


def _key(key):
    if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
        return jax.random.key(int(key))
    return key


def sample(design, scatter: Scatter, num_samples: int, key, *, compression: float | None = None,
           num_modules: int | None = None, kick: Kick | None = None) -> Samples:
    """The samples `deployment_probability` would draw (same arguments, same key): sample ``i``
    is row ``i`` of one array of uniform numbers drawn from `key`, which with JAX's
    partitionable Threefry (its default) depends on ``i`` alone, so a longer run starts with a
    shorter one's samples. Raises `ValueError` for a scatter that can leave a quantity's
    allowed range without ``truncate=True`` (docs/model.md, "Deployment probability")."""
    S = check_int("num_samples", num_samples, low=1)
    if not isinstance(scatter, Scatter):
        raise TypeError(f"scatter must be a Scatter, got {type(scatter).__name__}")
    nom, _ = nominal_of(design, compression=compression, num_modules=num_modules, kick=kick)
    return draw(scatter, nom, S, _key(key))


def deployment_probability(
    design,
    scatter: Scatter,
    num_samples: int,
    key,
    *,
    compression: float | None = None,
    num_modules: int | None = None,
    damping=None,
    model: str = "auto",
    grad: bool = False,
    kick: Kick | None = None,
    contact: Contact | None = None,
    integrator: Integrator = Integrator(),
    pool: Pool = Pool(),
    storage: Storage = Storage(),
    half_width: float | None = None,
    max_samples: int = 1 << 20,
) -> Reliability:
    """The probability that a structure deploys (every module to its stress-free well) when it
    is built and released with `scatter`, from `num_samples` samples through the basin engine
    (docs/model.md, "Deployment probability").

    **Arguments:**

    - `design`: a `KreslingModule` (a chain of `num_modules` alike, default 1), a `Chain`
      (right-handed, the ``"critical"`` damping rule, mass 1, disk inertia; its defects and
      contact kept) or a `Scene` (its chain, compression and top-panel kick; unloaded).
    - `scatter`: the `Scatter` (its ranges checked before any work).
    - `num_samples`: an integer ``>= 1``.
    - `key`: a `jax.random` key, or an integer seed; the same key gives the same samples.
    - `compression`: nominal initial height, a fraction of the stress-free height in ``(0, 2]``
      (required for a module or chain; a scene's by default).
    - `damping`: damping scale (default 1, the critical damping; a chain's own by default).
    - `model`: ``"auto"`` (default: axial for axisymmetric scatter, else full), ``"axial"`` or
      ``"full"``.
    - `grad`: also estimate ``∂P/∂(δ0, R0, compression)`` (`Gradient`).
    - `kick`: a nominal top-panel `Kick` (added to a scene's). `contact`: panel `Contact`
      (default: the chain's, else none).
    - `integrator`, `pool`, `storage`: the basin engine's options (`basin_cells`); with
      ``storage.out_dir`` the cells' chunks are kept there and a rerun resumes.
    - `half_width`: sequential sampling: double the sample count from `num_samples` until the
      interval's half-width is at most this (in ``(0, 0.5)``), or `max_samples` is reached
      (the result's `num_samples` says where it stopped). A longer run starts with a shorter
      one's samples, so each round adds samples to the last one's.

    **Returns:** a `Reliability`.
    """
    t0 = time.perf_counter()
    S = check_int("num_samples", num_samples, low=1)
    key = _key(key)
    if half_width is not None:
        if not 0 < half_width < 0.5:
            raise ValueError(f"half_width must be in (0, 0.5), got {half_width!r}")
        top = check_int("max_samples", max_samples, low=S)
        kw = dict(compression=compression, num_modules=num_modules, damping=damping,
                  model=model, grad=grad, kick=kick, contact=contact, integrator=integrator,
                  pool=pool, storage=storage)
        while True:
            res = deployment_probability(design, scatter, S, key, **kw)
            if res.half_width <= half_width or S >= top:
                return dataclasses.replace(res, seconds=time.perf_counter() - t0)
            S = min(2 * S, top)
    if not isinstance(scatter, Scatter):
        raise TypeError(f"scatter must be a Scatter, got {type(scatter).__name__}")
    nom, contact = nominal_of(design, compression=compression, num_modules=num_modules,
                              damping=damping, contact=contact, kick=kick)
    model = choose_model(model, scatter, nom)
    samples = draw(scatter, nom, S, key)
    args = cells_of(samples, nom, model)
    statics, _ = sample_statics(args["designs"], nom.n)
    N = nom.num_modules
    cells = basin_cells(**args, n=nom.n, num_modules=N, model=model, contact=contact,
                        integrator=integrator, pool=pool, storage=storage, statics=statics)
    index = np.arange(S * N).reshape(S, N)
    outcomes = module_outcomes(cells, statics, index)
    undecided = outcomes[:, 0] == _UNDECIDED
    deployed = np.all(outcomes == _DEPLOYED, axis=1)
    k, u = int(deployed.sum()), int(undecided.sum())
    prob, ci = _estimate(k, u, S)
    per, per_ci = [], []
    for j in range(N):
        pj, cj = _estimate(int(np.sum(outcomes[:, j] == _DEPLOYED)), u, S)
        per.append(pj)
        per_ci.append(cj)
    gradient = None
    if grad:
        score, _ = scores(scatter, nom, samples)
        gradient = gradient_of(deployed, undecided, score)
    return Reliability(probability=prob, ci95=ci, per_module=np.array(per),
                       per_module_ci95=np.array(per_ci), num_samples=S, num_deployed=k,
                       num_undecided=u, samples=samples, outcomes=outcomes, deployed=deployed,
                       status=np.asarray(cells.status), cells=cells, gradient=gradient,
                       nominal=nom, contact=contact, model=model, seconds=time.perf_counter() - t0)
