"""Manufacturing scatter: independent distributions about a nominal structure (`Spread`,
`Scatter`), their checks against the parameters' allowed ranges, the samples drawn from a
user's key (`draw`), and the score of a sample with respect to the nominal values (for the
likelihood-ratio gradient). The rules are in docs/model.md, "Deployment probability"."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr, ndtri

from .._checks import COMPRESSION_MAX, delta0_max
from .._types import Array, Float

DISTRIBUTIONS = ("normal", "lognormal", "uniform")
TRUSS_SCOPES = ("truss", "module")
# A distribution "can cross" a bound when more than this much of its mass lies beyond it
# (about 7 standard deviations of a normal): below it no run of any size sees a crossing.
NEGLIGIBLE_MASS = 1e-12
class Spread(eqx.Module):
    """One scattered quantity: a distribution whose mean is the nominal value.

    **Fields:**

    - `sd`: its spread, ``>= 0``: the standard deviation, in the quantity's unit (**radians**
      for ``delta0``) for additive quantities (``delta0``, ``R0``, ``compression``, kicks), or
      the coefficient of variation (standard deviation over the nominal value), in ``[0, 1)``,
      for factors (``r_k``, truss stiffness and damping). 0: not scattered.
    - `kind`: static, ``"normal"`` (default), ``"lognormal"`` (positive, mean at the nominal
      value) or ``"uniform"`` (the interval of that standard deviation about the nominal value,
      half-width ``√3 sd``).
    - `truncate`: static; True confines the draws to the quantity's allowed range (the
      distribution conditioned on the range: its mean then moves off the nominal value by what
      the range cuts). False (default) refuses a distribution that can cross the range.
    """

    sd: float = eqx.field(static=True)
    kind: str = eqx.field(static=True, default="normal")
    truncate: bool = eqx.field(static=True, default=False)

    def __check_init__(self):
        if self.kind not in DISTRIBUTIONS:
            raise ValueError(f"Spread.kind must be one of {DISTRIBUTIONS}, got {self.kind!r}")
        sd = float(self.sd)
        if not math.isfinite(sd) or sd < 0:
            raise ValueError(f"Spread.sd must be finite and >= 0, got {self.sd!r}")


def _spread(value) -> Spread:
    if isinstance(value, Spread):
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise TypeError(f"a scatter must be a number (a normal's standard deviation) or a "
                        f"Spread, got {value!r}")
    return Spread(float(value))


def _vector3(value) -> tuple[float, float, float]:
    v = tuple(float(x) for x in np.broadcast_to(np.asarray(value, float), (3,)))
    if not all(math.isfinite(x) and x >= 0 for x in v):
        raise ValueError(f"kick standard deviations must be three finite numbers >= 0, got "
                         f"{value!r}")
    return v


class Scatter(eqx.Module):
    """Independent manufacturing and release scatter about a nominal structure; each field a
    `Spread` (a number ``s`` is ``Spread(s)``, a normal of that standard deviation).

    **Fields** (defaults: no scatter):

    - `delta0`: stress-free twist, standard deviation in **radians**; one draw per module, or
      one per structure with ``delta0_per_module=False``.
    - `R0`: panel circumradius, standard deviation in stress-free heights; one draw per
      structure (neighbouring modules share a panel, so a chain has one ``R0``).
    - `r_k`: diagonal-to-vertical stiffness ratio, coefficient of variation, per module.
    - `compression`: initial height (fraction of the stress-free height), standard deviation;
      one draw per structure (every module released at the same height).
    - `k_vertical`, `k_diagonal`: stiffness factors of the vertical and the diagonal trusses,
      coefficients of variation; one draw per truss (``truss_scope="truss"``, default: the full
      model) or one per module and family (``"module"``: the chain stays axisymmetric).
    - `c_vertical`, `c_diagonal`: damping factors of the two truss families, likewise.
    - `kick_velocity`, `kick_omega`: ``(3,)`` standard deviations (normal, about the nominal
      kick) of the top panel's initial velocity and space-frame angular velocity (radians per
      time unit); nonzero E1 or E2 components need the full model.
    - `delta0_per_module`, `truss_scope`: static, as above.
    """

    delta0: Spread = eqx.field(default=0.0, converter=_spread)
    R0: Spread = eqx.field(default=0.0, converter=_spread)
    r_k: Spread = eqx.field(default=0.0, converter=_spread)
    compression: Spread = eqx.field(default=0.0, converter=_spread)
    k_vertical: Spread = eqx.field(default=0.0, converter=_spread)
    k_diagonal: Spread = eqx.field(default=0.0, converter=_spread)
    c_vertical: Spread = eqx.field(default=0.0, converter=_spread)
    c_diagonal: Spread = eqx.field(default=0.0, converter=_spread)
    kick_velocity: tuple = eqx.field(static=True, default=(0.0, 0.0, 0.0), converter=_vector3)
    kick_omega: tuple = eqx.field(static=True, default=(0.0, 0.0, 0.0), converter=_vector3)
    delta0_per_module: bool = eqx.field(static=True, default=True)
    truss_scope: str = eqx.field(static=True, default="truss")

    def __check_init__(self):
        if self.truss_scope not in TRUSS_SCOPES:
            raise ValueError(f"Scatter.truss_scope must be one of {TRUSS_SCOPES}, got "
                             f"{self.truss_scope!r}")
        for name in RELATIVE:
            cv = getattr(self, name).sd
            if cv >= 1:
                raise ValueError(f"Scatter.{name}: a coefficient of variation must be in "
                                 f"[0, 1), got {cv:g}")

    @property
    def truss_scattered(self) -> bool:
        """Whether any truss family's stiffness or damping scatters."""
        return any(getattr(self, k).sd > 0 for k in TRUSSES)

    @property
    def axisymmetric(self) -> bool:
        """Whether the scatter keeps a chain axisymmetric (the axial model suffices): no
        per-truss scatter and no off-axis kick scatter."""
        per_truss = self.truss_scattered and self.truss_scope == "truss"
        return not per_truss and not any(self.kick_velocity[:2]) and not any(
            self.kick_omega[:2])


RELATIVE = ("r_k", "k_vertical", "k_diagonal", "c_vertical", "c_diagonal")
TRUSSES = ("k_vertical", "k_diagonal", "c_vertical", "c_diagonal")


class Nominal(eqx.Module):
    """The nominal structure a scatter is drawn about (built by `deployment_probability` from a
    module, chain or scene): ``n``, ``R0``, per-module ``delta0`` (radians), ``r_k``, ``r_c``,
    ``damping`` ``(N,)``, the release ``compression``, the top panel's kick ``velocity`` and
    ``omega`` ``(3,)``, and the chain's own truss ``factors`` ``(4, N, n)`` (stiffness of the
    vertical, diagonal trusses, damping of both; all 1 when intact)."""

    n: int = eqx.field(static=True)
    R0: float
    delta0: np.ndarray
    r_k: np.ndarray
    r_c: np.ndarray
    damping: np.ndarray
    compression: float
    velocity: np.ndarray
    omega: np.ndarray
    factors: np.ndarray

    @property
    def num_modules(self) -> int:
        return int(np.shape(self.delta0)[0])


def allowed_ranges(n: int) -> dict[str, tuple[float, float, bool, bool]]:
    """``(low, high, low_open, high_open)`` of every scattered quantity (docs/model.md,
    "Allowed ranges"): ``delta0`` in ``[0, π - 2π/n)``, ``R0 > 0``, ``compression`` in
    ``(0, 2]``, factors ``> 0`` (stiffness, ``r_k``) or ``>= 0`` (damping)."""
    inf = math.inf
    return dict(delta0=(0.0, delta0_max(n), False, True), R0=(0.0, inf, True, False),
                compression=(0.0, COMPRESSION_MAX, True, False), r_k=(0.0, inf, True, False),
                k_vertical=(0.0, inf, True, False), k_diagonal=(0.0, inf, True, False),
                c_vertical=(0.0, inf, False, False), c_diagonal=(0.0, inf, False, False))


def _params(sp: Spread, mean, sd=None):
    """The distribution's own parameters at `mean` (spread `sd`, default ``sp.sd``):
    ``(loc, scale)`` of the normal (of ``log x`` for the lognormal), or the interval ``(a, b)``
    of the uniform."""
    sd = sp.sd if sd is None else sd
    if sp.kind == "normal":
        return mean, sd
    if sp.kind == "uniform":
        half = math.sqrt(3.0) * sd
        return mean - half, mean + half
    s2 = jnp.log1p((sd / mean) ** 2)
    return jnp.log(mean) - 0.5 * s2, jnp.sqrt(s2)


def _cdf(sp: Spread, mean, x, sd=None):
    """The distribution's CDF at `x` (bounds may be ±inf)."""
    p, q = _params(sp, mean, sd)
    if sp.kind == "uniform":
        return jnp.clip((x - p) / (q - p), 0.0, 1.0)
    if sp.kind == "lognormal":
        x = jnp.where(x > 0, jnp.log(jnp.where(x > 0, x, 1.0)), -jnp.inf)
    return ndtr((x - p) / q)


def _icdf(sp: Spread, mean, u, sd):
    p, q = _params(sp, mean, sd)
    if sp.kind == "uniform":
        return p + (q - p) * u
    z = p + q * ndtri(u)
    return jnp.exp(z) if sp.kind == "lognormal" else z


def _mass_outside(sp: Spread, mean: float, low: float, high: float) -> float:
    """The distribution's mass below `low` and above `high` (host arithmetic, no program)."""
    if sp.kind == "uniform":
        a, b = mean - math.sqrt(3.0) * sp.sd, mean + math.sqrt(3.0) * sp.sd
        return (max(0.0, min(low, b) - a) + max(0.0, b - max(high, a))) / (b - a)
    if sp.kind == "lognormal":
        s = math.sqrt(math.log1p((sp.sd / mean) ** 2))
        loc = math.log(mean) - 0.5 * s * s
        z_lo = (math.log(low) - loc) / s if low > 0 else -math.inf
        z_hi = (math.log(high) - loc) / s if math.isfinite(high) else math.inf
    else:
        z_lo, z_hi = (low - mean) / sp.sd, (high - mean) / sp.sd
    tail = lambda z: 0.5 * math.erfc(z / math.sqrt(2.0))  # noqa: E731  P(Z > z)
    return tail(-z_lo) + tail(z_hi)


def check_spread(name: str, sp: Spread, nominal, bounds, unit: str = "") -> None:
    """Refuse a spread that can cross the quantity's allowed range `bounds` (`allowed_ranges`)
    about the values `nominal` without ``truncate=True``, naming the quantity and the mass
    beyond the range."""
    if sp.sd == 0:
        return
    low, high, _, _ = bounds
    mean = np.asarray(nominal, float)
    relative = name in RELATIVE
    if not relative and sp.kind == "lognormal" and np.any(mean <= 0):
        raise ValueError(f"Scatter.{name}: a lognormal needs a positive nominal value")
    worst = max(_mass_outside(sp, 1.0 if relative else float(m), low, high)
                for m in np.ravel(mean))
    if worst > NEGLIGIBLE_MASS and not sp.truncate:
        what = "coefficient of variation" if relative else f"standard deviation ({unit})"
        raise ValueError(
            f"Scatter.{name}: a {sp.kind} of {what} {sp.sd:g} puts {worst:.2g} of its mass "
            f"outside the allowed range [{low:g}, {high:g}] "
            f"{'(a factor of the nominal value) ' if relative else ''}(docs/model.md, "
            f"\"Allowed ranges\"); pass Spread({sp.sd:g}, {sp.kind!r}, truncate=True) to draw "
            f"from it conditioned on the range, or narrow it")
    if sp.truncate and worst >= 1 - 1e-9:
        raise ValueError(f"Scatter.{name}: no mass of the {sp.kind} lies in the allowed range")


def _draw(sp: Spread, sd, mean, v, bounds):
    """Draws with mean `mean` and spread `sd` (traced: one program for every spread of a kind)
    from uniforms `v` in ``(0, 1)`` (all broadcast together), truncated to `bounds` where
    ``sp.truncate`` (inverse CDF of a uniform on the range's part of ``[0, 1]``). A zero spread
    gives `mean`."""
    dtype = v.dtype
    mean = jnp.asarray(mean, dtype)
    on = sd > 0
    sd = jnp.where(on, sd, 1.0)  # a stand-in: zero spreads take the mean below
    lo, hi = 0.0, 1.0
    if sp.truncate:
        lo, hi = _cdf(sp, mean, bounds[0], sd), _cdf(sp, mean, bounds[1], sd)
    x = _icdf(sp, mean, lo + (hi - lo) * v, sd)
    if sp.truncate:  # open bounds stay open under rounding
        eps = jnp.finfo(dtype).eps
        a, b, a_open, b_open = bounds
        x = jnp.clip(x, a + (eps * max(abs(a), 1.0) if a_open else 0.0),
                     b - (eps * max(abs(b), 1.0) if b_open and math.isfinite(b) else 0.0))
    return jnp.where(on, x, mean)


class Samples(eqx.Module):
    """Sampled structures, leading axis ``S`` (one per sample; ``N`` modules, ``n`` sides).

    **Fields:** `delta0` ``(S, N)`` (**radians**), `R0` ``(S,)``, `r_k` ``(S, N)``,
    `compression` ``(S,)``, `factors` ``(S, 4, N, n)`` (stiffness factors of the vertical and
    the diagonal trusses, then damping factors of both, `kresling_jax.Chain`'s layout, the
    chain's own defects included), `velocity`, `omega` ``(S, 3)`` (the top panel's kick,
    nominal included).
    """

    delta0: Float[Array, "S N"]
    R0: Float[Array, " S"]
    r_k: Float[Array, "S N"]
    compression: Float[Array, " S"]
    factors: Float[Array, "S 4 N n"]
    velocity: Float[Array, "S 3"]
    omega: Float[Array, "S 3"]

    @property
    def num_samples(self) -> int:
        return int(self.R0.shape[0])


def check_scatter(scatter: Scatter, nom: Nominal) -> None:
    """`check_spread` of every scattered quantity of `scatter` about `nom`."""
    ranges = allowed_ranges(nom.n)
    nominal = dict(delta0=nom.delta0, R0=nom.R0, compression=nom.compression)
    for name in ("delta0", "R0", "compression", *RELATIVE):
        unit = "radians" if name == "delta0" else "stress-free heights"
        check_spread(name, getattr(scatter, name), nominal.get(name, 1.0), ranges[name], unit)


def _columns(N: int, n: int) -> dict[str, tuple[int, int]]:
    """Every quantity's columns ``[start, stop)`` of one sample's uniforms, in a fixed order:
    the draws of one quantity never depend on the spread of another."""
    sizes = dict(delta0=N, R0=1, compression=1, r_k=N, **{t: N * n for t in TRUSSES},
                 velocity=3, omega=3)
    out, start = {}, 0
    for name, size in sizes.items():
        out[name] = (start, start + size)
        start += size
    return out


_BUCKET = 256  # the fewest samples one compiled draw makes (counts round up to 2^k of them)
_SCALAR = ("delta0", "R0", "compression")


def draw(scatter: Scatter, nom: Nominal, num_samples: int, key) -> Samples:
    """`num_samples` samples of `scatter` about `nom` from `key`: one uniform array
    ``(S, M)`` of `jax.random.uniform` (``M`` numbers per sample in the fixed columns of
    `_columns`), each column mapped through its distribution's inverse CDF. The same key gives
    the same samples; with JAX's partitionable Threefry (its default) row ``i`` depends on
    ``i`` alone, so a longer run starts with a shorter one's samples."""
    check_scatter(scatter, nom)
    padded = max(_BUCKET, 1 << (num_samples - 1).bit_length())
    sd = {name: jnp.asarray(getattr(scatter, name).sd) for name in (*_SCALAR, *RELATIVE)}
    sd.update(kick_velocity=jnp.asarray(scatter.kick_velocity),
              kick_omega=jnp.asarray(scatter.kick_omega))
    # The program depends on the kinds, truncations and scopes, not on the spreads' values.
    skeleton = Scatter(**{name: Spread(0.0, getattr(scatter, name).kind,
                                       getattr(scatter, name).truncate)
                          for name in (*_SCALAR, *RELATIVE)},
                       delta0_per_module=scatter.delta0_per_module,
                       truss_scope=scatter.truss_scope)
    nom = jax.tree_util.tree_map(jnp.asarray, nom)
    out = _draw_all(skeleton, nom, key, padded, sd)
    return jax.tree_util.tree_map(lambda x: np.asarray(x)[:num_samples], out)


@eqx.filter_jit
def _draw_all(scatter: Scatter, nom: Nominal, key, S: int, sd) -> Samples:
    ranges = allowed_ranges(nom.n)
    N, n = nom.num_modules, nom.n
    cols = _columns(N, n)
    dtype = jnp.result_type(float)
    u = jax.random.uniform(key, (S, max(b for _, b in cols.values())), dtype,
                           minval=jnp.finfo(dtype).tiny, maxval=1.0)

    def one(name, mean, shape=None):
        a, b = cols[name]
        v = u[:, a:b] if shape is None else u[:, a:b].reshape(S, *shape)
        return _draw(getattr(scatter, name), sd[name], mean, v, ranges[name])

    if scatter.delta0_per_module:
        delta0 = one("delta0", nom.delta0)
    else:  # one uniform per structure: every module's twist moves together
        a = cols["delta0"][0]
        delta0 = _draw(scatter.delta0, sd["delta0"], nom.delta0, u[:, a:a + 1],
                       ranges["delta0"])
    R0 = one("R0", nom.R0)[:, 0]
    comp = one("compression", nom.compression)[:, 0]
    r_k = nom.r_k * one("r_k", 1.0)
    f = []
    for t in TRUSSES:
        if scatter.truss_scope == "truss":
            f.append(one(t, 1.0, (N, n)))
        else:  # the first truss's uniform serves its whole family in the module
            f.append(jnp.broadcast_to(one(t, 1.0, (N, n))[..., :1], (S, N, n)))
    a, b = cols["velocity"]
    vel = nom.velocity + sd["kick_velocity"] * ndtri(u[:, a:b])
    a, b = cols["omega"]
    om = nom.omega + sd["kick_omega"] * ndtri(u[:, a:b])
    return Samples(delta0=delta0, R0=R0, r_k=r_k, compression=comp,
                   factors=nom.factors * jnp.stack(f, 1), velocity=vel, omega=om)


def _log_density(sp: Spread, mean, x, bounds):
    """Log density of draws `x` at `mean` (truncated to `bounds` where ``sp.truncate``), up to
    terms free of `mean`."""
    p, q = _params(sp, mean)
    if sp.kind == "lognormal":
        z = (jnp.log(x) - p) / q
        logp = -0.5 * z**2 - jnp.log(q)
    else:
        z = (x - p) / q
        logp = -0.5 * z**2
    if sp.truncate:
        logp = logp - jnp.log(_cdf(sp, mean, bounds[1]) - _cdf(sp, mean, bounds[0]))
    return logp


GRAD_PARAMS = ("delta0", "R0", "compression")


def scores(scatter: Scatter, nom: Nominal, samples: Samples) -> tuple[np.ndarray, np.ndarray]:
    """The score ``∂/∂θ log p(sample; θ)`` of every sample with respect to the nominal values
    ``θ`` = (``delta0`` (radians, every module's mean shifted together), ``R0``,
    ``compression``), at the nominal values: ``(S, 3)``, and ``(3,)`` whether each is defined
    (scattered, and not uniform, whose support moves with its mean)."""
    ranges = allowed_ranges(nom.n)
    sp = [scatter.delta0, scatter.R0, scatter.compression]
    ok = np.array([s.sd > 0 and s.kind != "uniform" for s in sp])

    def logp(theta, d, R, c):
        out = []
        if ok[0]:
            if scatter.delta0_per_module:
                out.append(jnp.sum(_log_density(sp[0], nom.delta0 + theta[0], d,
                                                ranges["delta0"])))
            else:
                out.append(_log_density(sp[0], nom.delta0[0] + theta[0], d[0],
                                        ranges["delta0"]))
        if ok[1]:
            out.append(_log_density(sp[1], nom.R0 + theta[1], R, ranges["R0"]))
        if ok[2]:
            out.append(_log_density(sp[2], nom.compression + theta[2], c,
                                    ranges["compression"]))
        return sum(out) if out else jnp.zeros(())

    g = jax.jit(jax.vmap(jax.grad(logp), in_axes=(None, 0, 0, 0)))(
        jnp.zeros(3), jnp.asarray(samples.delta0), jnp.asarray(samples.R0),
        jnp.asarray(samples.compression))
    return np.where(ok, np.asarray(g), np.nan), ok

