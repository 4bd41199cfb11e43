"""Conventions the paper leaves open: damping rules, panel inertia, constrained initial states,
kick frames, their TOML keys, and the convention-study script."""

import importlib.util
import json
import math
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kresling_jax as kj
from kresling_jax import dynamics, scenes
from kresling_jax.modes import coordinate_energy
from kresling_jax.rotations import euler_to_matrix

ROOT = Path(__file__).resolve().parents[1]
MOD55 = kj.module(delta0=math.radians(55.0))


@eqx.filter_jit
def _axial_jacobian(y, ch):
    return jax.jacfwd(lambda y: dynamics.axial_vector_field(0.0, y, ch))(y)


def _axial_eigenvalues(ch):
    """Eigenvalues of the axial model of one module linearised about its stress-free state."""
    y = jnp.asarray([[1.0, ch.signed_delta0[0], 0.0, 0.0]])
    J = _axial_jacobian(y, ch).reshape(4, 4)
    return np.linalg.eigvals(np.asarray(J))


@pytest.mark.parametrize("rule,pair", [("axial_mode", "fast"), ("folding_mode", "slow")])
@pytest.mark.parametrize("inertia", ["disk", "ring"])
def test_mode_damping_rules_are_critical(rule, pair, inertia):
    """ζ = 1/ω_i makes axisymmetric mode i of one module (twist free, all 2n trusses) critically
    damped: a double real root, complex just below, two distinct real roots just above."""

    ch = kj.chain(MOD55, inertia=inertia)
    omega = float(ch.axisymmetric_frequencies[1 if pair == "fast" else 0][0])

    def roots(scale):
        lam = _axial_eigenvalues(kj.chain(MOD55, damping_rule=rule, damping_scale=scale,
                                          inertia=inertia))
        return lam[np.argsort(np.abs(lam + omega))[:2]]  # the mode's pair, near -ω

    at = roots(1.0)
    scale = np.max(np.abs(at))
    # A defective double root: rounding splits it by about sqrt(eps) relative.
    assert np.all(np.abs(at.imag) < 1e-5 * scale)
    assert abs(at[0] - at[1]) < 1e-5 * scale and at[0].real < 0
    below, above = roots(0.98), roots(1.02)
    assert np.all(np.abs(below.imag) > 1e-3 * scale)
    assert np.all(np.abs(above.imag) < 1e-9 * scale)
    assert abs(above[0] - above[1]) > 1e-2 * scale


def test_damping_rule_values():
    n = MOD55.n
    by_rule = {r: float(kj.chain(MOD55, damping_rule=r).zeta[0]) for r in kj.geometry.DAMPING_RULES}
    assert by_rule["critical"] == pytest.approx(float(MOD55.a0) / math.sqrt(n), rel=1e-14)
    assert by_rule["upright"] == pytest.approx(1.0 / math.sqrt(n), rel=1e-14)
    assert by_rule["absolute"] == 1.0
    # ω_fold, ω_axial are the generalized eigenvalues of (K, M) of the (h, φ) Hessian.
    ch = kj.chain(MOD55)
    K = jax.jit(jax.hessian(lambda x: kj.energy.module_energy(MOD55, x[0], x[1])))(
        jnp.asarray([1.0, MOD55.delta0]))
    M = np.diag([1.0, float(ch.inertia_body[2])])
    w = np.sqrt(np.sort(np.linalg.eigvals(np.linalg.solve(M, np.asarray(K))).real))
    assert by_rule["folding_mode"] == pytest.approx(1.0 / w[0], rel=1e-10)
    assert by_rule["axial_mode"] == pytest.approx(1.0 / w[1], rel=1e-10)
    with pytest.raises(ValueError, match="damping_rule"):
        kj.chain(MOD55, damping_rule="modal")


def test_inertia_rules():
    """Disk: m R0²/4 (1, 1, 2); ring: the panel mass shared by its n nodes, m R0²/2 (1, 1, 2)."""
    disk = kj.chain(MOD55, mass=2.0)
    ring = kj.chain(MOD55, mass=2.0, inertia="ring")
    m, R0 = 2.0, float(MOD55.R0)
    np.testing.assert_allclose(disk.inertia_body, m * R0**2 / 4 * np.array([1, 1, 2]), rtol=1e-14)
    b = np.asarray(kj.geometry.panel_nodes(MOD55.n, MOD55.R0))
    point_masses = (m / MOD55.n) * (np.sum(b**2) * np.eye(3) - b.T @ b)
    np.testing.assert_allclose(ring.inertia_body, np.diag(point_masses), rtol=1e-12)
    assert (disk.inertia, ring.inertia) == ("disk", "ring")
    with pytest.raises(ValueError, match="inertia"):
        kj.chain(MOD55, inertia="sphere")


@pytest.fixture(scope="module")
def two_modules():
    return kj.chain(MOD55, num_modules=2, contact_stiffness=100.0, thickness=0.02)


def _two(chirality):
    mods = [kj.module(delta0=MOD55.delta0, chirality=c) for c in (1, chirality)]
    return kj.chain(mods, contact_stiffness=100.0, thickness=0.02)


@pytest.mark.parametrize("hold,chirality", [(False, 1), (True, -1), (True, 1)])
def test_constrained_equilibrium(hold, chirality):
    """The inner panel is in equilibrium (gradient 0 over every free coordinate), the top panel
    sits at N·compression (held: at the stress-free twist Σ χ δ0). At 22.5 % the path energy is
    concave, so the uniform state is an unstable equilibrium and the chain localises into a
    stable one (unless the held twist ties mirror modules together); pressed with the top twist
    held far from the modules' preferred twists (equal chiralities), the axisymmetric
    equilibrium is unstable off-axis (it would buckle)."""
    ch, c = _two(chirality), 0.225
    eq = scenes.constrained_equilibrium(ch, jnp.full(2, c), hold_twist=hold)
    coords = np.asarray(eq.coords)
    assert coords[-1, 2] == pytest.approx(2 * c, abs=1e-14)
    if hold:
        assert coords[-1, 3] == pytest.approx(float(jnp.sum(ch.signed_delta0)), abs=1e-14)
    free = np.ones((2, 6), bool)
    free[-1, 2] = False
    if hold:
        free[-1, 3] = False
    g = eqx.filter_jit(jax.grad(coordinate_energy, argnums=1))(ch, jnp.asarray(coords))
    assert np.max(np.abs(np.asarray(g)[free])) < 1e-9
    if hold and chirality == 1:
        assert float(eq.min_eigenvalue) < 0 and not bool(eq.stable)
        return
    assert bool(eq.stable) and float(eq.min_eigenvalue) > 0
    h = np.diff(coords[:, 2], prepend=0.0)
    phi, _ = kj.min_energy_twist(MOD55, c)
    phis = phi * ch.chirality_array
    uni = jnp.zeros((2, 6)).at[:, 2].set(c * jnp.arange(1, 3)).at[:, 3].set(jnp.cumsum(phis))
    if hold:
        # Mirror modules with the top twist held at Σ χ δ0 = 0 must keep φ2 = -φ1: that rules
        # out the localising mode (one module shorter and more twisted), and the uniform state
        # (which meets the held twist, Σ χ φ* = 0) is the stable equilibrium.
        np.testing.assert_allclose(coords, uni, atol=1e-8)
        return
    assert abs(h[0] - h[1]) > 0.1  # localised
    # The uniform state is an equilibrium, but an unstable one.
    f = lambda x: coordinate_energy(ch, uni.at[0, 2].set(x[0]).at[:, 3].set(x[1:]))  # noqa: E731
    x0 = jnp.stack([uni[0, 2], uni[0, 3], uni[1, 3]])
    assert np.max(np.abs(np.asarray(jax.jit(jax.grad(f))(x0)))) < 1e-12
    assert np.min(np.linalg.eigvalsh(np.asarray(jax.jit(jax.hessian(f))(x0)))) < 0
    assert float(eq.energy) < float(coordinate_energy(ch, uni))


@pytest.mark.parametrize("num_iter", [0, -3, 2.5])
def test_constrained_equilibrium_rejects_bad_iteration_counts(num_iter):
    with pytest.raises(ValueError, match="num_iter"):
        scenes.constrained_equilibrium(_two(1), jnp.full(2, 0.225), num_iter=num_iter)


def test_constrained_initial_state_in_scene(two_modules):
    sc = scenes.scene(two_modules, 0.225, twist_rule="constrained_free")
    y0 = scenes.initial_state(sc, "axial")
    eq = scenes.constrained_equilibrium(two_modules, sc.compression)
    np.testing.assert_allclose(y0[:, 0], eq.coords[:, 2], atol=1e-14)
    np.testing.assert_allclose(y0[:, 1], eq.coords[:, 3], atol=1e-14)
    np.testing.assert_allclose(scenes.initial_twists(sc), np.diff(eq.coords[:, 3], prepend=0.0),
                               atol=1e-14)


def test_default_initial_state_unchanged():
    """min_energy with space-frame kicks: heights cumsum(compression), twists cumsum(φ*),
    kicks as space-frame angular velocities."""
    sc = scenes.get_scene("fig12a")
    phi, _ = kj.min_energy_twist(MOD55, 0.225)
    k = jnp.arange(1, 5)
    z = jnp.zeros(4)
    expect = dynamics.full_state(jnp.stack([z, z, 0.225 * k], -1), jnp.stack([phi * k, z, z], -1),
                                 sc.velocities, sc.omegas)
    np.testing.assert_allclose(scenes.initial_state(sc, "full"), expect, atol=1e-14)


def test_kick_frames():
    rng = np.random.default_rng(0)
    omega = jnp.asarray(rng.normal(size=(3, 3)))
    flat = jnp.asarray(np.stack([rng.normal(size=3), np.zeros(3), np.zeros(3)], -1))
    # At zero tilt the body-frame components are the Euler rates (α̇, β̇, γ̇) ...
    body = scenes.kick_to_space(omega, flat, "body")
    np.testing.assert_allclose(scenes.kick_to_space(omega, flat, "euler"), body, atol=1e-14)
    # ... and the space-frame vector is the body one turned by the twist γ.
    np.testing.assert_allclose(body, jnp.einsum("jab,jb->ja", euler_to_matrix(flat), omega),
                               atol=1e-14)
    assert np.max(np.abs(np.asarray(body - omega))) > 0.1
    # With tilt, "euler" is the angular velocity of R(Θ + t Θ̇) (Θ̇ = (ω3, ω2, ω1)).
    tilt = jnp.asarray(rng.normal(size=(3, 3)))
    for j in range(3):
        R = lambda t: euler_to_matrix(tilt[j] + t * omega[j, ::-1])  # noqa: E731
        W = jax.jacfwd(R)(0.0) @ R(0.0).T
        np.testing.assert_allclose(scenes.kick_to_space(omega, tilt, "euler")[j],
                                   [W[2, 1], W[0, 2], W[1, 0]], atol=1e-12)
    with pytest.raises(ValueError, match="kick_frame"):
        scenes.scene(kj.chain(MOD55), 0.5, kick_frame="lab")


def test_body_kick_in_scene():
    sc = scenes.get_scene("fig12a")
    sb = scenes.scene(sc.chain, sc.compression, kicks=[dict(panel=4, omega=[0.0, 0.3, 0.0])],
                      kick_frame="body")
    y = scenes.initial_state(sb, "full")
    np.testing.assert_allclose(y[3, 10:13], [0.0, 0.3, 0.0], atol=1e-14)  # ω_B as given


def test_toml_keys(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('modules = 2\ninertia = "ring"\nkick_frame = "euler"\n'
                 'twist_rule = "constrained_held"\ndamping_rule = "upright"\n'
                 '[[kicks]]\npanel = 2\nomega = [0.0, 0.1, 0.0]\n')
    sc = scenes.load_scene(f)
    assert sc.chain.inertia == "ring" and sc.kick_frame == "euler"
    assert sc.twist_rule == "constrained_held" and sc.chain.damping_rule == "upright"
    np.testing.assert_allclose(sc.chain.zeta, 1 / math.sqrt(8))
    for key, bad in (("inertia", '"sphere"'), ("kick_frame", '"lab"')):
        f.write_text(f"{key} = {bad}\n")
        with pytest.raises(ValueError, match=key):
            scenes.load_scene(f)


def test_study_script_tiny_run(tmp_path):
    spec = importlib.util.spec_from_file_location("conventions_study",
                                                  ROOT / "benchmarks" / "conventions.py")
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    js = study.main(["--scenes", "fig10a", "--only", "chirality=same", "--only",
                     "damping=critical", "--only", "initial=min_energy", "--only", "contact=on",
                     "--only", "inertia=disk,ring", "--only", "solver=tight", "--t1", "60",
                     "--out", str(tmp_path)])
    data = json.loads((tmp_path / "conventions.json").read_text())
    assert data["scenes"]["fig10a"]["paper_deployed"] == 4
    assert len(data["combinations"]) == 2
    for c in data["combinations"]:
        assert set(c) >= {"conventions", "deployed", "outcome", "matches"}
        assert len(c["outcome"]["fig10a"]) == 4
        assert c["matches"] == int(study.paper_match("fig10a", c["deployed"]["fig10a"]))
    assert set(data["closest"]) >= {"conventions", "deployed", "matches", "misses"}
    assert data["default"]["conventions"]["inertia"] == "disk"
    assert js["all_reproduced"] == (data["closest"]["matches"] == 1)
    assert "Verdict" in (tmp_path / "conventions.md").read_text()


@pytest.fixture(scope="module")
def study():
    spec = importlib.util.spec_from_file_location("conventions_study_readings",
                                                  ROOT / "benchmarks" / "conventions.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_one_side_of_the_tube(study):
    """"The two vertical trusses along one side": the pair nearest one azimuth in every module
    is within half a pair spacing (π/n) of it at the stress-free state, whereas the preset's
    trusses 0 and 1 of every module wind round the tube (a helix: module 4's pair stands
    3·δ0 = 165° further round)."""
    R = study._readings
    for chirality in ("same", "alternating"):
        ch = study.build_scene("fig12c", dict(study.DEFAULT, chirality=chirality)).chain
        n = ch.n
        _, g = (np.asarray(x) for x in kj.geometry.stress_free_pose(ch))
        mid = 0.5 * (g[:-1] + g[1:])
        target = math.pi / n + mid[0]

        def gap(j, i):
            c = 2 * math.pi * i / n + math.pi / n + mid[j]
            return abs((c - target + math.pi) % (2 * math.pi) - math.pi)

        pairs = R.side_trusses(ch)
        assert pairs[0] == [0, 1]
        for j, (i, k) in enumerate(pairs):
            assert k == (i + 1) % n and gap(j, i) <= math.pi / n + 1e-12
        if chirality == "same":
            assert gap(3, 0) > 2 * math.pi / n
        defects = R.defects_for("side", ch)
        assert [d["trusses"] for d in defects] == pairs and len(defects) == ch.num_modules
    assert [d["module"] for d in R.defects_for("bottom", ch)] == [1]
    assert [d["module"] for d in R.defects_for("top", ch)] == [4]


def test_paper_body_frame_kick(study):
    """The paper's body frame is unturned at the stress-free state (its nodes carry δ0): there
    a kick in it is the space-frame kick; elsewhere it is the project's body-frame kick turned
    back by the panel's stress-free twist."""
    R = study._readings
    ch = scenes.get_scene("fig12a").chain
    _, g = (np.asarray(x) for x in kj.geometry.stress_free_pose(ch))
    omega = np.tile([0.0, 0.3, 0.0], (4, 1))
    pose = np.zeros((4, 6))
    pose[:, 2], pose[:, 3] = np.arange(1, 5), g[1:]
    np.testing.assert_allclose(R.paper_body_to_space(omega, pose, ch), omega, atol=1e-15)
    pose[:, 3] = g[1:] + np.radians([10.0, 20.0, 30.0, 95.0])
    body = np.asarray(scenes.kick_to_space(jnp.asarray(omega), jnp.asarray(pose[:, 3:6]), "body"))
    c, s = np.cos(-g[1:]), np.sin(-g[1:])
    turned = np.stack([c * body[:, 0] - s * body[:, 1], s * body[:, 0] + c * body[:, 1],
                       body[:, 2]], -1)
    np.testing.assert_allclose(R.paper_body_to_space(omega, pose, ch), turned, atol=1e-14)


def test_targeted_design(study):
    """Around the defaults every later level appears once, alone; the press is not run on the
    damaged chain (it needs uniform trusses)."""
    levels = {k: list(v) for k, v in study.FACTORS.items()}
    for name in study.PAPER:
        design = study.scene_conventions(name, levels, targeted=dict(refs=("default",)))
        base = {k: study.DEFAULT[k] for k in study.scene_keys(name)}
        assert design[0] == base
        changed = [tuple((k, v) for k, v in c.items() if base[k] != v) for c in design[1:]]
        assert all(len(d) == 1 for d in changed) and len(set(changed)) == len(changed)
        later = {(k, v) for k, v in study.LATER if k in base}
        if name == "fig12c":
            later -= {("initial", "press_free"), ("initial", "press_locked")}
        assert {d[0] for d in changed} == later
