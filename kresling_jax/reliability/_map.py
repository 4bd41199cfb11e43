"""`probability_map`: the deployment probability under a scatter over a grid of designs ×
release heights, every cell's samples drawn about its own nominal values and all of them
released through one call of the basin engine (docs/model.md, "Deployment probability")."""

from __future__ import annotations

import time

import equinox as eqx
import numpy as np

from .._checks import check_compression, check_int
from .._types import Array, Float, Int
from ..basins import Contact, Integrator, Pool, Storage, basin_cells
from ..geometry import KreslingModule, module
from ._probability import (
    _DEPLOYED,
    _UNDECIDED,
    _estimate,
    _key,
    cells_of,
    choose_model,
    module_outcomes,
    nominal_of,
)
from ._scatter import Scatter, draw
from ._statics import sample_statics

MAP_PARAMS = ("delta0", "R0", "r_k")


class ProbabilityMap(eqx.Module):
    """P(deploy) over a design parameter × release height (`probability_map`).

    **Fields:** `param` (static), `values` ``(K,)`` (``delta0`` in **radians**),
    `compressions` ``(M,)``, `probability` ``(K, M)`` (every module deployed; the midpoint over
    the undecided), `ci95` ``(K, M, 2)`` (Wilson, widened over the undecided),
    `num_deployed`, `num_undecided` ``(K, M)``, `num_samples` (per cell), `model` (static),
    `seconds`.
    """

    param: str = eqx.field(static=True)
    values: Float[Array, " K"]
    compressions: Float[Array, " M"]
    probability: Float[Array, "K M"]
    ci95: Float[Array, "K M 2"]
    num_deployed: Int[Array, "K M"]
    num_undecided: Int[Array, "K M"]
    num_samples: int
    model: str = eqx.field(static=True)
    seconds: float = eqx.field(static=True)


def probability_map(param: str, values, compressions, scatter: Scatter, num_samples: int, key,
                    *, base: KreslingModule | None = None, num_modules: int = 1,
                    model: str = "auto", contact: Contact | None = None,
                    integrator: Integrator = Integrator(), pool: Pool = Pool(),
                    storage: Storage = Storage()) -> ProbabilityMap:
    """The deployment probability of every cell of a grid: the module `base` (default
    `kresling_jax.module()`, a chain of `num_modules` alike) with `param` at each of `values`,
    released at each of `compressions`, under `scatter`, from `num_samples` samples per cell.

    **Arguments:**

    - `param`: ``"delta0"`` (**radians**), ``"R0"`` or ``"r_k"``. `values`: ``(K,)``.
    - `compressions`: ``(M,)`` nominal release heights in ``(0, 2]``.
    - `scatter`, `num_samples`, `key`: as `deployment_probability`'s. Every cell draws from the
      same key (common random numbers: the cells' samples differ only by their nominal
      values, so the map is smooth where the physics is).
    - `model`, `contact`, `integrator`, `pool`, `storage`: as `deployment_probability`'s.

    **Returns:** a `ProbabilityMap`.
    """
    t0 = time.perf_counter()
    if param not in MAP_PARAMS:
        raise ValueError(f"param must be one of {MAP_PARAMS}, got {param!r}")
    S = check_int("num_samples", num_samples, low=1)
    values = np.asarray(values, float).ravel()
    comps = np.asarray(compressions, float).ravel()
    if values.size < 1 or comps.size < 1:
        raise ValueError("values and compressions must be non-empty")
    check_compression("compressions", comps)
    base = module() if base is None else base
    key = _key(key)
    nominal = dict(n=base.n, R0=float(base.R0), delta0=float(base.delta0),
                   r_k=float(base.r_k), r_c=float(base.r_c))
    args, models, sizes = [], set(), []
    statics = []
    for v in values:
        design = module(**{**nominal, param: float(v)})
        rows_v = []
        for c in comps:
            nom, contact_c = nominal_of(design, compression=float(c),
                                        num_modules=num_modules, contact=contact)
            m = choose_model(model, scatter, nom)
            models.add(m)
            cell = cells_of(draw(scatter, nom, S, key), nom, m)
            rows_v.append(cell)
        # One statics call per design value: its samples span a narrow lattice. Drawn from the
        # same key, the cells of one value share their design rows (only the release heights
        # differ), whose statics are then computed once.
        first = rows_v[0]["designs"]
        if all(np.array_equal(a["designs"], first) for a in rows_v[1:]):
            st, _ = sample_statics(first, nom.n)
            st = {k: np.concatenate([np.asarray(x)] * len(rows_v)) for k, x in st.items()}
        else:
            st, _ = sample_statics(np.concatenate([a["designs"] for a in rows_v]), nom.n)
        statics.append(st)
        args.extend(rows_v)
        sizes.append(len(rows_v))
    (model,) = models
    N = nom.num_modules
    merged = dict(designs=np.concatenate([a["designs"] for a in args]),
                  compressions=np.concatenate([a["compressions"] for a in args]))
    C = merged["compressions"].shape[0]
    merged["design_index"] = None if N == 1 else np.arange(C * N).reshape(C, N)
    for k in ("kicks", "truss_factors"):
        parts = [a[k] for a in args]
        merged[k] = None if all(p is None for p in parts) else np.concatenate(
            [p if p is not None else _ones_like(a, k) for p, a in zip(parts, args)])
    st = {k: np.concatenate([s[k] for s in statics]) for k in statics[0]}
    cells = basin_cells(**merged, n=nom.n, num_modules=N, model=model, contact=contact_c,
                        integrator=integrator, pool=pool, storage=storage, statics=st)
    out = module_outcomes(cells, st, np.arange(C * N).reshape(C, N)).reshape(
        values.size, comps.size, S, N)
    deployed = np.all(out == _DEPLOYED, axis=-1)
    undecided = out[..., 0] == _UNDECIDED
    k, u = deployed.sum(-1), undecided.sum(-1)
    P = np.zeros(k.shape)
    ci = np.zeros((*k.shape, 2))
    for idx in np.ndindex(k.shape):
        P[idx], ci[idx] = _estimate(int(k[idx]), int(u[idx]), S)
    return ProbabilityMap(param=param, values=values, compressions=comps, probability=P,
                          ci95=ci, num_deployed=k, num_undecided=u, num_samples=S, model=model,
                          seconds=time.perf_counter() - t0)


def _ones_like(a: dict, k: str) -> np.ndarray:
    """Neutral per-cell kicks (zeros) or truss factors (ones) for a cell batch without them."""
    C = a["compressions"].shape[0]
    if k == "kicks":
        return np.zeros((C, 6), a["designs"].dtype)
    raise ValueError("cells of one map share their truss-factor layout")
