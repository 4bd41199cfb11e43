"""Scenes: one simulation set-up each (structure, defects, initial state, kicks, duration, record).

A `Scene` is declared in Python (`scene(...)`), loaded from a TOML file (`load_scene`), or taken
from the presets of the paper's dynamic studies (`PRESETS`, `get_scene`). `run_scene` builds the
initial state, picks the model the scene needs (reduced axial model for axisymmetric scenes, the
full 6-DOF model otherwise; automatic, forceable, reported) and integrates it.

Conventions (parameters; the defaults are stated and every preset uses them unless it says so):

- **Initial state** ``twist_rule="min_energy"``: every module at its prescribed height (a fraction
  `compression` of the stress-free height 1) at the twist that minimises its strain energy there,
  all panels at rest. ``"stress_free"`` keeps the stress-free twist ``χ δ0`` instead.
- **Kicks** are initial velocities and **space-frame** angular velocities (radians per unit time)
  of any free panel, added to the rest state.
- **Damping**: the chain's rule (default ``"critical"``, ``ζ = a0/√n`` per module).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._types import Array, Bool, Float
from .dynamics import axial_to_full
from .rotations import quat_to_matrix
from .geometry import DAMPING_RULES, TRUSS_FAMILIES, Chain, chain, module
from .simulation import MODELS, SOLVERS, Solution, simulate
from .statics import min_energy_twist

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

TWIST_RULES = ("min_energy", "stress_free")
MODEL_CHOICES = ("auto", *MODELS)
DEFAULT_SCENE = "fig10a"
# Bounds that keep a scene's arrays in memory (a typo in a TOML file must not exhaust it).
MAX_SAVES = 1_000_000
MAX_SIDES = 1024


class Scene(eqx.Module):
    """One simulation set-up.

    **Fields:**

    - `name`, `description`: static strings.
    - `chain`: the `Chain` (with any defects already applied).
    - `compression`: ``(N,)`` initial height of each module as a fraction of its stress-free
      height (``> 0``; 1 = not compressed).
    - `twist_rule`: static, see the module docstring (default ``"min_energy"``).
    - `velocities`: ``(N, 3)`` initial velocities of the free panels (kicks), default zero.
    - `omegas`: ``(N, 3)`` initial space-frame angular velocities (rad per unit time).
    - `t1`: duration (nondimensional time).
    - `num_saves`: static, number of equally spaced saved times in ``[0, t1]``.
    - `settle_tol`: static, steady-state stop threshold (None = integrate to `t1`).
    """

    name: str = eqx.field(static=True)
    description: str = eqx.field(static=True)
    chain: Chain
    compression: Float[Array, " N"]
    twist_rule: str = eqx.field(static=True)
    velocities: Float[Array, "N 3"]
    omegas: Float[Array, "N 3"]
    t1: Float[Array, ""]
    num_saves: int = eqx.field(static=True)
    settle_tol: float | None = eqx.field(static=True)

    @property
    def ts(self) -> Float[Array, " T"]:
        return jnp.linspace(0.0, self.t1, self.num_saves, dtype=self.compression.dtype)


def scene(
    ch: Chain,
    compression: float | Sequence[float],
    *,
    name: str = "custom",
    description: str = "",
    twist_rule: str = "min_energy",
    kicks: Sequence[dict] = (),
    t1: float = 150.0,
    num_saves: int = 601,
    settle_tol: float | None = None,
) -> Scene:
    """Build a validated `Scene`.

    **Arguments:**

    - `ch`: the `Chain` (apply defects first with `Chain.with_defect`).
    - `compression`: initial module height(s) as fraction(s) of the stress-free height, scalar
      or one per module, each in ``(0, 3]``.
    - `twist_rule`: ``"min_energy"`` (default) or ``"stress_free"``.
    - `kicks`: dicts ``{"panel": j, "velocity": (3,), "omega": (3,)}`` with ``1 <= j <= N`` (the
      top panel is ``N``); omitted vectors are zero; ``omega`` is space-frame, rad per unit time.
    - `t1`: duration ``> 0`` (default 150); `num_saves`: saved times, ``>= 2`` (default 601).
    - `settle_tol`: steady-state stop threshold, or None (default).
    """
    N = ch.num_modules
    dtype = ch.R0.dtype
    comp = _float_array("compression", compression)
    comp = np.broadcast_to(comp, (N,)) if comp.ndim == 0 else comp
    if comp.shape != (N,):
        raise ValueError(f"compression must be a scalar or have {N} entries, got {comp.shape}")
    if not np.all(np.isfinite(comp)) or np.any(comp <= 0) or np.any(comp > 3):
        raise ValueError(f"compression must be in (0, 3] (fraction of height), got {comp}")
    if twist_rule not in TWIST_RULES:
        raise ValueError(f"twist_rule must be one of {TWIST_RULES}, got {twist_rule!r}")
    if not (isinstance(t1, (int, float)) and math.isfinite(t1) and t1 > 0):
        raise ValueError(f"t1 must be a finite number > 0, got {t1!r}")
    if (isinstance(num_saves, bool) or not isinstance(num_saves, int)
            or not 2 <= num_saves <= MAX_SAVES):
        raise ValueError(f"num_saves must be an integer in [2, {MAX_SAVES}], got {num_saves!r}")
    if settle_tol is not None and not (isinstance(settle_tol, (int, float))
                                       and not isinstance(settle_tol, bool)
                                       and 0 < settle_tol < math.inf):
        raise ValueError(f"settle_tol must be None or a finite number > 0, got {settle_tol!r}")
    vel = np.zeros((N, 3))
    om = np.zeros((N, 3))
    for k, kick in enumerate(kicks):
        unknown = set(kick) - {"panel", "velocity", "omega"}
        if unknown:
            raise ValueError(f"kicks[{k}] has unknown keys {sorted(unknown)}; "
                             "allowed: panel, velocity, omega")
        panel = kick.get("panel")
        if isinstance(panel, bool) or not isinstance(panel, int) or not 1 <= panel <= N:
            raise ValueError(f"kicks[{k}].panel must be an integer in [1, {N}], got {panel!r}")
        for key, arr in (("velocity", vel), ("omega", om)):
            v = _float_array(f"kicks[{k}].{key}", kick.get(key, (0.0, 0.0, 0.0)))
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ValueError(f"kicks[{k}].{key} must be 3 finite numbers, got {v.tolist()}")
            arr[panel - 1] += v
    return Scene(
        name=name, description=description, chain=ch, compression=jnp.asarray(comp, dtype),
        twist_rule=twist_rule, velocities=jnp.asarray(vel, dtype), omegas=jnp.asarray(om, dtype),
        t1=jnp.asarray(t1, dtype), num_saves=num_saves, settle_tol=settle_tol,
    )


def _float_array(name: str, value) -> np.ndarray:
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number or a list of numbers, got {value!r}") from None


# --------------------------------------------------------------------------------------------
# Initial state and model selection
# --------------------------------------------------------------------------------------------


def initial_twists(sc: Scene) -> Float[Array, " N"]:
    """Relative twist ``φ_j`` (radians) of each module at ``t = 0`` per the scene's twist rule."""
    ch = sc.chain
    if sc.twist_rule == "stress_free":
        return ch.signed_delta0

    def one(j_params, h):
        delta0, r_k, r_c, chi = j_params
        mod = dataclasses.replace(ch.module(0), delta0=delta0, r_k=r_k, r_c=r_c)
        phi_pos, _ = min_energy_twist(dataclasses.replace(mod, chirality=1), h)
        return chi * phi_pos

    chi = ch.chirality_array.astype(ch.delta0.dtype)
    return jax.vmap(one)((ch.delta0, ch.r_k, ch.r_c, chi), sc.compression)


@eqx.filter_jit
def initial_state(sc: Scene, model: str) -> Float[Array, "N k"]:
    """Initial state of the scene for ``model`` (``"axial"``: ``(N, 4)``, ``"full"``:
    ``(N, 13)``); heights ``cumsum(compression)``, absolute twists ``cumsum(φ)``, kicks added."""
    z = jnp.cumsum(sc.compression)
    g = jnp.cumsum(initial_twists(sc))
    ya = jnp.stack([z, g, sc.velocities[:, 2], sc.omegas[:, 2]], axis=-1)
    if model == "axial":
        return ya
    y = axial_to_full(ya)
    # Off-axis kick components (the axial ones are already in).
    R_w = jnp.einsum("jba,jb->ja", quat_to_matrix(y[:, 3:7]), sc.omegas)
    return y.at[:, 7:9].set(sc.velocities[:, :2]).at[:, 10:13].set(R_w)


def choose_model(sc: Scene, model: str = "auto") -> tuple[str, str]:
    """Pick the model a scene needs. Returns ``(model, reason)``.

    ``"auto"`` gives ``"axial"`` when the scene is axisymmetric (every truss of a family of a
    module alike and no off-axis initial motion: the off-axis coordinates then stay exactly zero)
    and ``"full"`` otherwise. Forcing ``"axial"`` on a non-axisymmetric scene is an error.
    """
    if model not in MODEL_CHOICES:
        raise ValueError(f"model must be one of {MODEL_CHOICES}, got {model!r}")
    uniform = sc.chain.is_uniform
    off_axis = bool(np.any(np.asarray(sc.velocities)[:, :2] != 0)
                    or np.any(np.asarray(sc.omegas)[:, :2] != 0))
    axisymmetric = uniform and not off_axis
    why = []
    if not uniform:
        why.append("trusses differ within a module (defect)")
    if off_axis:
        why.append("off-axis initial motion (kick)")
    if model == "full":
        return "full", "forced by the user"
    if model == "axial":
        if not axisymmetric:
            raise ValueError("model='axial' needs an axisymmetric scene, but this one has "
                             + " and ".join(why) + "; use model='full' or 'auto'")
        return "axial", "forced by the user"
    if axisymmetric:
        return "axial", "axisymmetric scene: off-axis coordinates stay zero"
    return "full", "not axisymmetric: " + " and ".join(why)


class SceneRun(eqx.Module):
    """A scene's simulation: the `Solution` plus what the scene asked for.

    **Fields:** `scene`, `solution`, `model` and `model_reason` (static strings), `solver`,
    `rtol`, `atol` (static), `deployed` ``(N,)`` (each module ended at its extended stress-free
    state: height within `deploy_tol` (default 0.05) of 1 and twist within `deploy_tol` rad of
    ``χ δ0``; a lightly damped chain still ringing inside the extended well counts).
    """

    scene: Scene
    solution: Solution
    model: str = eqx.field(static=True)
    model_reason: str = eqx.field(static=True)
    solver: str = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    deployed: Bool[Array, " N"]


def deployed_modules(ch: Chain, heights, twists, tol: float = 1e-2) -> Bool[Array, " N"]:
    """Which modules sit at their extended stress-free state (height 1, twist ``χ δ0``)."""
    dphi = jnp.angle(jnp.exp(1j * (twists - ch.signed_delta0)))
    return (jnp.abs(heights - 1.0) < tol) & (jnp.abs(dphi) < tol)


def run_scene(
    sc: Scene,
    *,
    model: str = "auto",
    solver: str = "tsit5",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    precision: str | None = None,
    max_steps: int = 65536,
    t1: float | None = None,
    deploy_tol: float = 5e-2,
) -> SceneRun:
    """Simulate a scene.

    **Arguments:**

    - `sc`: the `Scene`.
    - `model`: ``"auto"`` (default), ``"axial"`` or ``"full"``; see `choose_model`.
    - `solver`, `rtol`, `atol`, `max_steps`: passed to `kresling_jax.simulate`.
    - `precision`: ``"f64"``, ``"f32"`` or None (default: the scene's dtype). ``"f64"`` needs
      ``jax_enable_x64``.
    - `t1`: override the scene's duration.
    - `deploy_tol`: tolerance of the `deployed` verdict (height, and twist in radians;
      default 0.05).
    """
    if precision not in (None, "f64", "f32"):
        raise ValueError(f"precision must be 'f64' or 'f32', got {precision!r}")
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {tuple(SOLVERS)}, got {solver!r}")
    if precision == "f64" and not jax.config.jax_enable_x64:
        raise ValueError("precision='f64' needs jax.config.update('jax_enable_x64', True)")
    if t1 is not None:
        if not (isinstance(t1, (int, float)) and math.isfinite(t1) and t1 > 0):
            raise ValueError(f"t1 must be a finite number > 0, got {t1!r}")
        sc = eqx.tree_at(lambda s: s.t1, sc, jnp.asarray(t1, sc.t1.dtype))
    if precision is not None:
        dtype = jnp.float64 if precision == "f64" else jnp.float32
        sc = jax.tree_util.tree_map(
            lambda x: x.astype(dtype) if eqx.is_inexact_array(x) else x, sc)
    chosen, reason = choose_model(sc, model)
    y0 = initial_state(sc, chosen)
    sol = simulate(sc.chain, y0, sc.t1, model=chosen, ts=sc.ts, solver=solver, rtol=rtol,
                   atol=atol, max_steps=max_steps, settle_tol=sc.settle_tol)
    dep = deployed_modules(sc.chain, sol.final_module_heights, sol.final_module_twists,
                           deploy_tol) & ~sol.inverted
    return SceneRun(scene=sc, solution=sol, model=chosen, model_reason=reason, solver=solver,
                    rtol=rtol, atol=atol, deployed=dep)


# --------------------------------------------------------------------------------------------
# TOML scenes
# --------------------------------------------------------------------------------------------

_TOML_KEYS = {
    "name": str, "description": str, "modules": int, "n": int, "R0": float,
    "delta0_deg": (float, list), "r_k": (float, list), "r_c": (float, list),
    "chirality": (int, list), "damping_scale": (float, list), "damping_rule": str,
    "mass": float, "contact_stiffness": float, "thickness": float,
    "compression": (float, list), "twist_rule": str, "t1": float, "num_saves": int,
    "settle_tol": float, "kicks": list, "defects": list,
}
_DEFECT_KEYS = {"module", "family", "trusses", "stiffness", "damping"}


def _per_module(name, value, N):
    if isinstance(value, list):
        if len(value) != N:
            raise ValueError(f"scene key {name!r} must have {N} entries (one per module), "
                             f"got {len(value)}")
        return value
    return [value] * N


def _check_type(key, value, types):
    types = types if isinstance(types, tuple) else (types,)
    ok = any(
        (t is float and isinstance(value, (int, float)) and not isinstance(value, bool))
        or (t is int and isinstance(value, int) and not isinstance(value, bool))
        or (t in (str, list) and isinstance(value, t))
        for t in types
    )
    if not ok:
        allowed = " or ".join("number" if t is float else t.__name__ for t in types)
        raise ValueError(f"scene key {key!r} must be {allowed}, got {value!r}")


def scene_from_dict(data: dict, *, default_name: str = "custom") -> Scene:
    """Build a scene from the dictionary form of a TOML scene (see `load_scene`)."""
    if not isinstance(data, dict):
        raise ValueError("a scene must be a table of keys")
    unknown = set(data) - set(_TOML_KEYS)
    if unknown:
        raise ValueError(f"unknown scene keys {sorted(unknown)}; allowed: {sorted(_TOML_KEYS)}")
    for key, value in data.items():
        _check_type(key, value, _TOML_KEYS[key])
    name = data.get("name", default_name)
    # `kresling run` makes a directory of the name: one plain path component only.
    if not name or name in (".", "..") or any(c in name for c in "/\\\0"):
        raise ValueError(f"scene key 'name' must be a non-empty name without '/', '\\' or "
                         f"NUL (it names the output directory), got {name!r}")
    N = data.get("modules", 1)
    if N < 1 or N > 4096:
        raise ValueError(f"scene key 'modules' must be in [1, 4096], got {N}")
    n = data.get("n", 8)
    if not 3 <= n <= MAX_SIDES:
        raise ValueError(f"scene key 'n' must be an integer in [3, {MAX_SIDES}], got {n}")
    deltas = _per_module("delta0_deg", data.get("delta0_deg", 55.0), N)
    rks = _per_module("r_k", data.get("r_k", 1.0), N)
    rcs = _per_module("r_c", data.get("r_c", 1.0), N)
    chis = _per_module("chirality", data.get("chirality", 1), N)
    for key, vals in (("delta0_deg", deltas), ("r_k", rks), ("r_c", rcs)):
        for v in vals:
            _check_type(key, v, float)
    mods = [
        module(n=n, R0=float(data.get("R0", 0.917)), delta0=math.radians(d),
               r_k=float(rk), r_c=float(rc), chirality=chi)
        for d, rk, rc, chi in zip(deltas, rks, rcs, chis)
    ]
    rule = data.get("damping_rule", "critical")
    if rule not in DAMPING_RULES:
        raise ValueError(f"scene key 'damping_rule' must be one of {DAMPING_RULES}, got {rule!r}")
    damping = data.get("damping_scale", 1.0)
    ch = chain(mods, damping_scale=damping, damping_rule=rule, mass=data.get("mass"),
               contact_stiffness=float(data.get("contact_stiffness", 0.0)),
               thickness=float(data.get("thickness", 0.02)))
    for k, d in enumerate(data.get("defects", [])):
        if not isinstance(d, dict):
            raise ValueError(f"defects[{k}] must be a table")
        unknown = set(d) - _DEFECT_KEYS
        if unknown:
            raise ValueError(f"defects[{k}] has unknown keys {sorted(unknown)}; "
                             f"allowed: {sorted(_DEFECT_KEYS)}")
        fam = d.get("family", "vertical")
        if fam not in TRUSS_FAMILIES:
            raise ValueError(f"defects[{k}].family must be one of {TRUSS_FAMILIES}, got {fam!r}")
        mod_idx = d.get("module", 1)
        if isinstance(mod_idx, bool) or not isinstance(mod_idx, int) or not 1 <= mod_idx <= N:
            raise ValueError(f"defects[{k}].module must be an integer in [1, {N}] (1 = bottom), "
                             f"got {mod_idx!r}")
        ch = ch.with_defect(mod_idx - 1, fam, d.get("trusses", [0]), d.get("stiffness", 1.0),
                            d.get("damping", 1.0))
    kicks = data.get("kicks", [])
    for k, kick in enumerate(kicks):
        if not isinstance(kick, dict):
            raise ValueError(f"kicks[{k}] must be a table")
    return scene(
        ch, data.get("compression", 0.225), name=name,
        description=data.get("description", ""), twist_rule=data.get("twist_rule", "min_energy"),
        kicks=kicks, t1=float(data.get("t1", 150.0)), num_saves=data.get("num_saves", 601),
        settle_tol=data.get("settle_tol"),
    )


def load_scene(path: str | Path) -> Scene:
    """Load a scene from a TOML file.

    Keys (all optional; angles in **degrees**, angular velocities in rad per unit time):
    ``name``, ``description``, ``modules`` (N, default 1), ``n`` (8), ``R0`` (0.917),
    ``delta0_deg`` (55), ``r_k`` (1), ``r_c`` (1), ``chirality`` (1) — each of these four a number
    or a list of N —, ``damping_scale`` (1), ``damping_rule`` ("critical"), ``mass`` (1),
    ``contact_stiffness`` (0), ``thickness`` (0.02), ``compression`` (0.225, number or list),
    ``twist_rule`` ("min_energy"), ``t1`` (150), ``num_saves`` (601), ``settle_tol``, and arrays
    of tables ``[[kicks]]`` (``panel``, ``velocity``, ``omega``) and ``[[defects]]`` (``module``
    1-based, ``family``, ``trusses`` 0-based, ``stiffness``, ``damping`` factors).
    Unknown keys are errors.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"scene file not found: {path}")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"scene file {path} is not valid TOML: {err}") from None
    return scene_from_dict(data, default_name=path.stem)


# --------------------------------------------------------------------------------------------
# Presets: the paper's dynamic scenes (docs/model.md, "The paper's scenes") and a few of our own
# --------------------------------------------------------------------------------------------

# Physical panels cannot interpenetrate: every paper preset carries the panel-contact term
# (inactive until a module is thinner than t0; see fig9-bare for the bare truss model).
_CONTACT = dict(contact_stiffness=100.0, thickness=0.02)
_PAPER = dict(modules=4, n=8, R0=0.917, t1=400.0, settle_tol=1e-6, **_CONTACT)
PRESETS: dict[str, dict] = {
    "fig9": dict(_PAPER, delta0_deg=22.0, compression=0.4, description=(
        "4 modules, δ0 = 22° (monostable), each compressed to 40 % at its min-energy twist, "
        "released from rest; critical damping (the paper's Fig. 9)")),
    "fig10a": dict(_PAPER, delta0_deg=55.0, compression=0.225, description=(
        "4 modules, δ0 = 55° (bistable), compressed to 22.5 %, released from rest "
        "(the paper's Fig. 10)")),
    "fig10b": dict(_PAPER, delta0_deg=55.0, compression=0.25, description=(
        "4 modules, δ0 = 55°, compressed to 25 %, released from rest (the paper's Fig. 10)")),
    "fig10c": dict(_PAPER, delta0_deg=55.0, compression=0.225, damping_scale=0.5,
                   description=("4 modules, δ0 = 55°, compressed to 22.5 %, damping halved "
                                "(ζ = a0/(2√n)) (the paper's Fig. 10)")),
    "fig12a": dict(_PAPER, delta0_deg=55.0, compression=0.225,
                   kicks=[dict(panel=4, velocity=[0.0, 0.0, 0.1], omega=[0.0, 0.3, 0.0])],
                   description=("fig10a with an off-axis kick of the top panel: "
                                "ṗ3 = 0.1, ω2 = 0.3 (the paper's Fig. 12)")),
    "fig12b": dict(_PAPER, delta0_deg=55.0, compression=0.225,
                   kicks=[dict(panel=4, velocity=[0.0, 0.0, 0.1], omega=[0.0, 0.4, 0.0])],
                   description=("fig10a with a larger kick of the top panel: "
                                "ṗ3 = 0.1, ω2 = 0.4 (the paper's Fig. 12)")),
    "fig12c": dict(_PAPER, delta0_deg=55.0, compression=0.225,
                   defects=[dict(module=m, family="vertical", trusses=[0, 1], stiffness=0.5,
                                 damping=0.5) for m in range(1, 5)],
                   description=("fig10a, no kick, vertical trusses 0 and 1 (one side) of every "
                                "module at 50 % stiffness and damping (the paper's Fig. 12; the "
                                "damaged side runs the height of the tube: our choice)")),
    "single55": dict(_PAPER, modules=1, delta0_deg=55.0, compression=0.225,
                     description="one module, δ0 = 55°, compressed to 22.5 %, released"),
    "fig9-bare": dict(_PAPER, delta0_deg=22.0, compression=0.4, contact_stiffness=0.0,
                      description=("fig9 on the bare truss model (no panel contact): a module "
                                   "passes through the flat state and is flagged as inverted")),
}


def list_scenes() -> dict[str, str]:
    """Preset names and their one-line descriptions."""
    return {name: spec["description"] for name, spec in PRESETS.items()}


def get_scene(name: str) -> Scene:
    """A preset by name, or a TOML scene by path (anything ending in ``.toml``)."""
    if name.endswith(".toml") or Path(name).is_file():
        return load_scene(name)
    if name not in PRESETS:
        raise ValueError(f"unknown scene {name!r}; presets: {sorted(PRESETS)} "
                         "(or give a path to a .toml file)")
    return scene_from_dict(dict(PRESETS[name], name=name))
