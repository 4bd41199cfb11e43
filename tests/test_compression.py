"""Quasi-static compression tests (docs/model.md, "Quasi-static analysis", "Compression tests").

Every path below shares one set of top heights per chain size, so that the continuation and
the evaluation are compiled once per size and dtype (both fixtures share a program)."""

import json
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from kresling_jax import _io, chain, module
from kresling_jax.cli import main
from kresling_jax.compression import (
    EVENT_KINDS,
    LIMIT_KINDS,
    LimitKind,
    PathEvent,
    compression_path,
    compression_test,
    path_events,
)
from kresling_jax.compression._system import energy, equilibrium_system, free_mask
from kresling_jax.energy import module_energy
from kresling_jax.statics import second_stress_free_state

# One module from just above the stress-free height (so that H = 1 is crossed, not started at)
# to a small height; the locked test starts at H = 1, where the held twist is exactly δ0.
START, STOP, NUM = 1.1, 0.2, 61
HEIGHTS = np.linspace(START, STOP, NUM)
PAIR = dict(start=2.0, stop=1.3, num=71)  # two modules: localisation, then a snap
# statics.stable_states at δ0 = 55° (the saddle between the two wells and its energy E_s).
SADDLE_55, BARRIER_55 = 0.8172273013, 1.9827824e-4


@pytest.fixture(scope="module")
def single():
    return compression_test(chain(module(), 1), START, STOP, NUM)


@pytest.fixture(scope="module")
def single_locked():
    return compression_test(chain(module(), 1), 1.0, STOP, NUM, twist="locked")


@pytest.fixture(scope="module")
def pair():
    return compression_test(chain(module(), 2), **PAIR)


def test_free_twist_force_vanishes_at_the_stable_states(single):
    # What `kresling stability` reports at δ0 = 55° (region III): the stress-free state, the
    # second stress-free state h2 (closed form) and the saddle between them.
    _, h2sq = second_stress_free_state(module())
    h2 = math.sqrt(float(h2sq))
    ff = single.force_free
    assert bool(np.all(single.path.ok)) and not bool(np.any(single.path.event))
    assert ff.height.shape == (3,), ff
    heights, stable = np.asarray(ff.height), np.asarray(ff.stable)
    # Compressing from 1.1: the stress-free state, the saddle (unstable), the second state.
    np.testing.assert_allclose(heights[[0, 2]], [1.0, h2], atol=1e-4)
    np.testing.assert_allclose(heights, [1.0, SADDLE_55, 0.5721970], atol=1e-6)
    assert stable.tolist() == [True, False, True]
    # Their energies: zero at both stable states, the barrier E_s at the saddle.
    np.testing.assert_allclose(np.asarray(ff.energy), [0.0, BARRIER_55, 0.0], atol=1e-8)
    # Twist free: no torque on the top panel.
    assert float(np.max(np.abs(np.asarray(single.path.torque)))) < 1e-10


def test_force_integral_is_the_energy_difference(single):
    p = single.path
    E, F, H = np.asarray(p.energy), np.asarray(p.force), np.asarray(p.height)
    W = np.asarray(single.work)
    # The press's work, with the path's own quadrature, equals the stored energy at every point.
    assert abs((E[-1] - E[0]) - W[-1]) < 1e-6
    assert float(np.max(np.abs((E - E[0]) - W))) < 1e-6
    assert float(np.max(np.abs(np.asarray(single.released)))) == 0.0
    # Sign convention, checked by finite differences of the energy: F = -dU/dH (F > 0 pushes
    # the top panel up just below the stress-free height).
    dEdH = (E[2:] - E[:-2]) / (H[2:] - H[:-2])
    np.testing.assert_allclose(-dEdH, F[1:-1], atol=0.02 * np.max(np.abs(F)))
    below = (H < 1.0) & (H > 0.95)
    assert np.all(F[below] > 0)
    # The plain trapezoid on this grid is far less accurate (what the quadrature buys).
    trap = -np.sum(0.5 * (F[1:] + F[:-1]) * np.diff(H))
    assert abs((E[-1] - E[0]) - trap) > 10 * abs((E[-1] - E[0]) - W[-1])


def _truss_force_and_torque(mod, h, phi):
    """Closed form at fixed twist: from L_a² = h² + 2R0²(1 - cos φ),
    L_b² = h² + 2R0²(1 - cos(φ + 2π/n)) and U = ½ n (L_a - a0)² + ½ n r_k (L_b - b0)²,
    F = -∂U/∂h = -n h [(1 - a0/L_a) + r_k (1 - b0/L_b)], τ = -∂U/∂φ."""
    n, R0, rk = mod.n, float(mod.R0), float(mod.r_k)
    a0 = math.sqrt(1 + 2 * R0**2 * (1 - math.cos(float(mod.delta0))))
    b0 = math.sqrt(1 + 2 * R0**2 * (1 - math.cos(float(mod.delta0) + 2 * math.pi / n)))
    La = np.sqrt(h**2 + 2 * R0**2 * (1 - np.cos(phi)))
    Lb = np.sqrt(h**2 + 2 * R0**2 * (1 - np.cos(phi + 2 * np.pi / n)))
    force = -n * h * ((1 - a0 / La) + rk * (1 - b0 / Lb))
    torque = -n * R0**2 * ((La - a0) * np.sin(phi) / La
                           + rk * (Lb - b0) * np.sin(phi + 2 * np.pi / n) / Lb)
    return force, torque


def test_locked_twist_matches_the_closed_form_truss_force(single_locked):
    mod = module()
    p = single_locked.path
    H = np.asarray(p.height)
    # Locked at the start height H = 1: the twist stays δ0 throughout.
    np.testing.assert_allclose(np.asarray(p.top_twist), float(mod.delta0), atol=1e-14)
    force, torque = _truss_force_and_torque(mod, H, float(mod.delta0))
    np.testing.assert_allclose(np.asarray(p.force), force, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(np.asarray(p.torque), torque, rtol=1e-10, atol=1e-13)
    assert abs(float(p.force[0])) < 1e-13 and float(p.force[1]) > 0
    # The tangent stiffness is -dF/dH of that closed form (central differences).
    eps = 1e-6
    fd = -(_truss_force_and_torque(mod, H + eps, float(mod.delta0))[0]
           - _truss_force_and_torque(mod, H - eps, float(mod.delta0))[0]) / (2 * eps)
    np.testing.assert_allclose(np.asarray(p.stiffness), fd, rtol=1e-6, atol=1e-8)
    # Locked, the module is far stiffer than with its twist free.
    assert float(p.stiffness[1]) > 20 * abs(float(compression_path(
        chain(module(), 1), HEIGHTS).stiffness[11]))
    W, E = np.asarray(single_locked.work), np.asarray(p.energy)
    assert float(np.max(np.abs((E - E[0]) - W))) < 1e-6


def test_two_module_chain_snaps_one_module_at_a_time(pair, single):
    p = pair.path
    assert bool(np.all(p.ok)) and not bool(np.any(p.inverted))
    # One snap under displacement control: the top module collapses, the bottom one (already
    # in its other well) springs back; the per-module heights jump there.
    s = pair.snaps
    assert s.height.shape == (1,), pair
    assert int(s.module[0]) == 1
    before, after = np.asarray(s.module_heights_before[0]), np.asarray(s.module_heights_after[0])
    assert after[1] < before[1] - 0.1 and after[0] > before[0] + 0.1
    i = int(s.interval[0])
    assert float(p.height[i - 1]) > float(s.height[0]) > float(p.height[i])
    jump = np.asarray(p.module_heights[i]) - np.asarray(p.module_heights[i - 1])
    assert jump[1] < -0.1 and jump[0] > 0.1
    assert float(s.force_after[0]) < float(s.force_before[0])
    assert float(s.energy_released[0]) > 0
    # Before it, the uniform chain localised without a jump where one module's force peaks
    # (twice the single module's snap-through height), the bottom module first.
    fmax_single = float(single.limit_points.height[0])
    np.testing.assert_allclose(np.asarray(pair.bifurcations), [2 * fmax_single], atol=2e-5)
    k = int(np.searchsorted(-np.asarray(p.height), -1.7))
    assert p.module_heights[k, 0] < 0.8 < p.module_heights[k, 1]
    # Under force control the modules snap through one after the other: bottom, then top,
    # each at the single module's peak force.
    lp = pair.limit_points
    through = np.asarray(lp.kind) == 1
    assert np.asarray(lp.module)[through].tolist() == [0, 1]
    np.testing.assert_allclose(np.asarray(lp.force)[through],
                               float(single.limit_points.force[0]), rtol=1e-4)
    # In series, each module carries the chain's force: -∂u/∂h of its own energy at its own
    # height and twist equals F at every point (a check independent of the chain solver).
    own = jax.vmap(jax.grad(lambda h, phi: -module_energy(module(), h, phi)))
    H, F = np.asarray(p.height), np.asarray(p.force)
    for j in range(2):
        fj = own(p.module_heights[:, j], p.module_twists[:, j])
        np.testing.assert_allclose(np.asarray(fj), F, atol=1e-11)
    # Energy balance through the snap: stored energy = work of the press - energy released.
    E, W, D = np.asarray(p.energy), np.asarray(pair.work), np.asarray(pair.released)
    assert abs(D[-1] - float(s.energy_released[0])) < 1e-15
    assert float(np.max(np.abs((E - E[0]) - (W - D)))) < 2e-6
    assert np.all(np.diff(H) < 0)


def _force_at(delta0, R0, locked, index):
    path = compression_path(chain(module(delta0=delta0, R0=R0), 1), HEIGHTS,
                            twist="locked" if locked else "free")
    return path.force[index]


@pytest.mark.parametrize("locked", [False, True], ids=["free", "locked"])
def test_force_gradient_matches_finite_differences(single, locked):
    d0, r0 = math.radians(55.0), 0.917
    index = 20  # H = 0.8, between the saddle and the peak of the force
    grad = jax.grad(_force_at, argnums=(0, 1))(jnp.asarray(d0), jnp.asarray(r0), locked, index)
    eps = 1e-6
    fd = [(_force_at(d0 + eps, r0, locked, index) - _force_at(d0 - eps, r0, locked, index))
          / (2 * eps),
          (_force_at(d0, r0 + eps, locked, index) - _force_at(d0, r0 - eps, locked, index))
          / (2 * eps)]
    np.testing.assert_allclose(np.asarray(grad), np.asarray(fd), rtol=1e-5, atol=1e-9)
    assert all(abs(float(g)) > 1e-4 for g in grad)


def test_float32_agrees_with_float64(single):
    mod32 = jax.tree_util.tree_map(lambda x: x.astype(jnp.float32), module())
    ch32 = chain(mod32, 1)
    p32 = compression_path(ch32, HEIGHTS.astype(np.float32))
    p64 = single.path
    assert p32.force.dtype == p32.energy.dtype == jnp.float32
    assert bool(np.all(p32.ok))
    # Round-off in float32 leaves the twist equilibrium ~1e-5 rad off: forces agree to ~1 % of
    # their scale, energies and the force-free heights closely.
    np.testing.assert_allclose(np.asarray(p32.force), np.asarray(p64.force), atol=3e-5)
    np.testing.assert_allclose(np.asarray(p32.energy), np.asarray(p64.energy), atol=2e-7)
    np.testing.assert_allclose(np.asarray(p32.module_twists), np.asarray(p64.module_twists),
                               atol=1e-4)
    ff32 = path_events(ch32, p32).force_free
    np.testing.assert_allclose(np.asarray(ff32.height), np.asarray(single.force_free.height),
                               atol=1e-3)


@pytest.mark.parametrize("kwargs, words", [
    (dict(num=1), "num"),
    (dict(start=0.5, stop=0.5), "start and stop"),
    (dict(start=0.0), "start"),
    (dict(stop=2.5), "stop"),
    (dict(stop=float("nan")), "stop"),
    (dict(twist="glued"), "twist"),
])
def test_bad_input_names_the_parameter(kwargs, words):
    with pytest.raises((ValueError, TypeError), match=words):
        compression_test(chain(module(), 1), **kwargs)


def test_bad_paths_and_chains_are_refused():
    with pytest.raises(ValueError, match="monotone"):
        compression_path(chain(module(), 1), [1.0, 0.8, 0.9])
    with pytest.raises(ValueError, match="heights"):
        compression_path(chain(module(), 1), [1.0])
    with pytest.raises(ValueError, match="uniform"):
        compression_path(chain(module(), 1).with_defect(0, "vertical", 0, 0.5), HEIGHTS)


@pytest.mark.parametrize("argv, option", [
    (["--num", "1"], "--num"),
    (["--start", "1", "--stop", "1"], "--start and --stop"),
    (["--stop", "0"], "--stop"),
    (["--modules", "2", "--start", "4.5"], "--start"),
    (["--no-contact", "--contact-stiffness", "5"], "--no-contact"),
    (["--contact-stiffness", "-1"], "--contact-stiffness"),
])
def test_cli_bad_input_names_the_option(capsys, argv, option):
    assert main(["compress", *argv, "--json"]) == 2
    err = capsys.readouterr().err
    assert "kresling compress: error:" in err and option in err


@pytest.mark.smoke
def test_cli_json_and_out(single, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["compress", "--start", str(START), "--stop", str(STOP), "--num", str(NUM), "--json",
            "--out", str(out)]
    assert main(argv) == 0
    data = json.loads(capsys.readouterr().out)
    for key in ("height", "force", "torque", "energy", "module_heights", "snaps"):
        assert key in data, key
    assert len(data["height"]) == NUM and len(data["module_heights"][0]) == 1
    np.testing.assert_allclose(data["force"], np.asarray(single.path.force), rtol=1e-12,
                               atol=1e-15)
    np.testing.assert_allclose(data["energy"], np.asarray(single.path.energy), atol=1e-15)
    kinds = [(e["kind"], e["module"]) for e in data["snaps"]]
    assert kinds == [("snap-through", 1), ("snap-back", 1), ("snap-through", 1)]
    assert all({"height", "force", "module"} <= set(e) for e in data["snaps"])
    assert data["snaps"][0]["height"] == pytest.approx(float(single.limit_points.height[0]))
    assert [z["stable"] for z in data["force_free"]] == [True, False, True]
    meta = _io.load_metadata(out / "compress.npz")
    with np.load(out / "compress.npz") as f:
        assert set(f.files) - {"metadata"} == set(meta["units"])
        np.testing.assert_allclose(f["force"], data["force"])
    assert meta["twist"] == "free" and meta["chain"]["num_modules"] == 1
    assert (out / "compress.png").stat().st_size > 10_000


def test_path_events_are_typed_and_their_codes_agree(pair, single):
    # The enumerations name what the codes (npz files, `EVENT_KINDS`, `LIMIT_KINDS`) number.
    assert len(PathEvent) == len(EVENT_KINDS) and EVENT_KINDS == ("none", "snap", "bifurcation")
    assert len(LimitKind) == len(LIMIT_KINDS)
    p = pair.path
    for code, member in enumerate((PathEvent.none, PathEvent.snap, PathEvent.bifurcation)):
        np.testing.assert_array_equal(np.asarray(p.event == code),
                                      np.asarray(p.event_kind == member))
    # One snap and one bifurcation without a jump on this path, where the events say.
    assert int(np.sum(np.asarray(p.event_kind == PathEvent.snap))) == pair.snaps.height.shape[0]
    assert int(np.sum(np.asarray(p.event_kind == PathEvent.bifurcation))) == 1
    assert int(p.event[int(pair.snaps.interval[0])]) == EVENT_KINDS.index("snap")
    lp = single.limit_points
    through = np.asarray(lp.limit_kind == LimitKind.snap_through)
    np.testing.assert_array_equal(through, np.asarray(lp.kind) == 1)
    assert lp.kind_names() == ["snap-through", "snap-back", "snap-through"]


def test_equilibrium_system_matches_finite_differences():
    """The equilibrium system the continuation is built on: gradient, Hessian and mixed
    derivatives of U(x, H) over the free coordinates agree with central differences of the
    energy, with panel contact active (the bottom module thinner than t0) and the top twist
    free or held."""
    ch = chain(module(), 2, contact_stiffness=100.0, thickness=0.02)
    x = jnp.asarray([0.015, 0.9, 1.7])  # z_1, γ_1, γ_2: module 1 in contact
    H = jnp.asarray(0.6)
    f = eqx.filter_jit(equilibrium_system)
    eps = 1e-6
    fx = jax.jit(energy)
    for locked in (False, True):
        mask = free_mask(2, locked, x.dtype)
        sys = f(ch, mask, x, H)
        assert float(sys.energy) == pytest.approx(float(fx(ch, x, H)), rel=1e-14)
        e = np.eye(3) * eps
        grad_fd = np.array([(fx(ch, x + e[i], H) - fx(ch, x - e[i], H)) / (2 * eps)
                            for i in range(3)])
        np.testing.assert_allclose(np.asarray(sys.gradient_all), grad_fd, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(np.asarray(sys.gradient), grad_fd * np.asarray(mask),
                                   rtol=1e-6, atol=1e-9)
        dU_dH = (fx(ch, x, H + eps) - fx(ch, x, H - eps)) / (2 * eps)
        assert float(sys.dU_dH) == pytest.approx(float(dU_dH), rel=1e-6)
        grad = jax.jit(jax.grad(energy, argnums=(1, 2)))
        hess_fd = np.array([(np.asarray(grad(ch, x + e[i], H)[0])
                             - np.asarray(grad(ch, x - e[i], H)[0])) / (2 * eps)
                            for i in range(3)])
        cross_fd = (np.asarray(grad(ch, x, H + eps)[0]) - np.asarray(grad(ch, x, H - eps)[0])) / (
            2 * eps)
        free = np.asarray(mask) > 0
        K = np.asarray(sys.hessian)
        np.testing.assert_allclose(K[np.ix_(free, free)], hess_fd[np.ix_(free, free)],
                                   rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(np.asarray(sys.cross), cross_fd * np.asarray(mask), rtol=1e-5,
                                   atol=1e-6)
        hh_fd = (grad(ch, x, H + eps)[1] - grad(ch, x, H - eps)[1]) / (2 * eps)
        assert float(sys.d2U_dH2) == pytest.approx(float(hh_fd), rel=1e-5)
        if locked:
            # The held twist: decoupled, and its eigenvalue above every free one.
            assert np.all(K[-1, :-1] == 0) and np.all(K[:-1, -1] == 0)
            assert K[-1, -1] > np.max(np.linalg.eigvalsh(K[:-1, :-1]))


def test_cli_default_press_keeps_every_module_above_the_flat_state(capsys):
    """`kresling compress --modules 3` with its defaults has panel contact (k_c = 100,
    t0 = 0.02, as the paper presets): no module height reaches 0, and the chain ends
    compacted. The bare truss model (`--no-contact`) presses a module through the flat state
    and finds the second stable state of one module there, which only an inverted module
    reaches."""

    def run(*extra):
        assert main(["compress", "--modules", "3", "--num", "41", "--json", *extra]) == 0
        return json.loads(capsys.readouterr().out)

    data = run()
    assert data["contact"] and data["design"]["contact_stiffness"] == 100.0
    assert data["design"]["thickness"] == 0.02
    H, heights = np.asarray(data["height"]), np.asarray(data["module_heights"])
    assert H[0] == 3.0 and H[-1] == pytest.approx(0.1 + 2 * 0.02)  # the default --stop
    ends = [e[k] for e in data["snaps"] if e["kind"] == "snap"
            for k in ("module_heights_before", "module_heights_after")]
    assert data["ok"] and not data["inverted"]
    assert float(np.min(heights)) > 0 and float(np.min(ends)) > 0
    # Compacted: two modules pressed against the contact (an overlap of k_c-scale forces
    # only), the last at 0.1 h0.
    np.testing.assert_allclose(np.sort(heights[-1]), [0.02, 0.02, 0.1], atol=1e-4)
    h2 = math.sqrt(float(second_stress_free_state(module())[1]))
    assert all(abs(z["height"] - h2) > 1e-2 for z in data["force_free"])
    bare = run("--no-contact")
    assert not bare["contact"] and bare["inverted"] and np.min(bare["module_heights"]) < 0
    assert any(abs(z["height"] - h2) < 1e-4 for z in bare["force_free"])
