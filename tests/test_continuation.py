"""Equilibrium diagrams by arc-length continuation (docs/model.md, "Equilibrium paths").

One diagram per chain size (1, 2 and 3 modules at the defaults, δ0 = 55°, twist free, panel
contact as `kresling compress` presses) is traced once and shared: the tracer and the
branch-point analysis compile once per size (the control and the fixture are traced
arguments)."""

import contextlib
import io
import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

from kresling_jax import _io, chain, module, problems
from kresling_jax.cli import main
from kresling_jax.compression import compression_path
from kresling_jax.compression._system import energy, free_mask, newton, tolerances
from kresling_jax.continuation import equilibrium_diagram, module_limit_loads
from kresling_jax.energy import axial_potential_energy
from kresling_jax.statics import path_stiffness, second_stress_free_state

CONTACT = dict(contact_stiffness=100.0, thickness=0.02)  # as `kresling compress` presses


def _chain(N, **kw):
    return chain(module(), N, **CONTACT, **kw)


@pytest.fixture(scope="module")
def diagrams():
    return {N: equilibrium_diagram(_chain(N)) for N in (1, 2, 3)}


@pytest.fixture(scope="module")
def single_force():
    """One module under force control: its limit points are the extrema of F (same programs
    as the displacement-control diagram of one module)."""
    return equilibrium_diagram(_chain(1), control="force")


def _snap_through(d0, r0):
    loads = module_limit_loads(module(delta0=d0, R0=r0))
    return loads.snap_through.force, loads


# One compiled program for the value, its gradient and the finite differences around it.
_snap_through_and_grad = jax.value_and_grad(_snap_through, argnums=(0, 1), has_aux=True)
D0, R0 = math.radians(55.0), 0.917


@pytest.fixture(scope="module")
def snap_through():
    (_, loads), grad = _snap_through_and_grad(jnp.asarray(D0), jnp.asarray(R0))
    return loads, grad


@pytest.fixture(scope="module")
def limits(snap_through):
    return snap_through[0]


_residual = jax.jit(jax.grad(energy, argnums=1))


@pytest.mark.parametrize("N", [1, 2, 3])
def test_every_point_is_an_equilibrium(diagrams, N):
    d = diagrams[N]
    assert d.complete and d.model == "axial" and len(d.branches) >= N
    assert d.permutations == math.factorial(N)
    ch = _chain(N)
    worst = 0.0
    for b in d.branches:
        for y in np.asarray(b.coords):
            g = _residual(ch, jnp.asarray(y[:-1]), jnp.asarray(y[-1]))
            worst = max(worst, float(np.max(np.abs(np.asarray(g)))))
        # Module heights add up to the top height; twists are those of the coordinates.
        np.testing.assert_allclose(np.sum(np.asarray(b.module_heights), axis=1),
                                   np.asarray(b.height), atol=1e-12)
    assert worst < 1e-8, worst


def _module_stiffnesses(hs, phis):
    """Each module's own axial stiffness k_j = ∂²u/∂h² - (∂²u/∂h∂φ)²/∂²u/∂φ² (its twist
    relaxed) and twist stiffness c_j = ∂²u/∂φ², from the energy of one module alone."""
    one = _chain(1)
    u = lambda h, phi: axial_potential_energy(one, jnp.stack([0.0, h]),  # noqa: E731
                                              jnp.stack([0.0, phi]))
    hess = jax.vmap(jax.hessian(u, argnums=(0, 1)))(hs, phis)
    a, b, c = hess[0][0], hess[0][1], hess[1][1]
    return a - b * b / c, c


_stiffnesses = jax.jit(_module_stiffnesses)


def _expected_counts(hs, phis):
    """The unstable directions of N modules in series from their own stiffnesses (docs/model.md,
    "Equilibrium paths"): under force control every module's negative stiffnesses; under
    displacement control (Σ h_j fixed) one fewer where Σ 1/k_j < 0, i.e. where the constraint
    removes one, counted by the inertia of the bordered form. **Returns** ``(height, force,
    margin)``, the margin the distance from an ambiguous count."""
    k, c = (np.asarray(a) for a in _stiffnesses(jnp.asarray(hs), jnp.asarray(phis)))
    if np.min(np.abs(k)) < 1e-12:  # a module at its limit point exactly
        return 0, 0, 0.0
    twist = int(np.sum(c < 0))
    force = twist + int(np.sum(k < 0))
    inv = float(np.sum(1.0 / k))
    height = twist + int(np.sum(k < 0)) + int(inv > 0) - 1
    margin = min(float(np.min(np.abs(k))), abs(inv) * float(np.min(np.abs(k))),
                 float(np.min(np.abs(c))))
    return height, force, margin


@pytest.mark.parametrize("N", [1, 2, 3])
def test_unstable_directions_match_the_modules_own_stiffnesses(diagrams, N):
    d = diagrams[N]
    special = np.array([np.asarray(pt.coords) for pt in d.points])
    checked = 0
    for b in d.branches:
        hs, phis = np.asarray(b.module_heights), np.asarray(b.module_twists)
        uh, uf = np.asarray(b.unstable_height), np.asarray(b.unstable_force)
        kink = np.asarray(b.kink)
        for i, y in enumerate(np.asarray(b.coords)):
            on_special = special.size and np.min(np.max(np.abs(special - y), axis=1)) < 1e-9
            at_contact = np.any(np.abs(hs[i] - CONTACT["thickness"]) < 1e-9)
            if on_special or kink[i] or at_contact:
                continue
            height, force, margin = _expected_counts(hs[i], phis[i])
            if margin < 1e-6:
                continue
            assert (uh[i], uf[i]) == (height, force), (b, i, hs[i])
            checked += 1
    assert checked > 20 * N
    # Both controls' counts are seen on the path: stable and unstable pieces.
    allh = np.concatenate([np.asarray(b.unstable_height) for b in d.branches])
    assert allh.min() == 0 and (N == 1 or allh.max() >= 1)


def test_single_module_limit_points_are_the_extrema_of_its_force(single_force, limits):
    lp = single_force.limit_points()
    assert [pt.kind for pt in lp] == ["limit"] * 3
    H = np.array([float(pt.height) for pt in lp])
    F = np.array([float(pt.force) for pt in lp])
    np.testing.assert_allclose(H, [0.932449, 0.697016, 0.270842], atol=1e-6)
    # The extended-system refinement of the first two (module_limit_loads) agrees with the
    # bisection on dF/ds along the diagram.
    st, sb = limits.snap_through, limits.snap_back
    assert bool(st.converged) and bool(sb.converged)
    np.testing.assert_allclose([float(st.height), float(sb.height)], H[:2], atol=1e-9)
    np.testing.assert_allclose([float(st.force), float(sb.force)], F[:2], rtol=1e-9)
    # The snap-through force is the maximum of the force curve F(h) = -h q(h) of the
    # minimum-energy path (statics, independent of the continuation), to 1e-8.
    res = scipy.optimize.minimize_scalar(
        lambda h: float(h * path_stiffness(module(), h)[0]), bounds=(0.85, 0.99),
        method="bounded", options=dict(xatol=1e-10))
    assert abs(float(st.force) + res.fun) <= 1e-8 * abs(res.fun)
    assert abs(float(st.height) - res.x) < 1e-4  # F is flat at its maximum
    # Under displacement control one module has no limit point: H is its own height.
    assert not single_force.branch_points()


@pytest.mark.parametrize("N", [2, 3])
def test_symmetric_branch_points_lie_at_n_times_the_modules_limit_heights(diagrams,
                                                                         single_force, N):
    """The uniform chain branches wherever one module alone has a limit point of the force:
    any module may go on past it (or every module but one), at the same force."""
    d = diagrams[N]
    lim = single_force.limit_points()
    symmetric = [pt for pt in d.branch_points()
                 if np.ptp(np.asarray(pt.module_heights)) < 1e-7]
    assert len(symmetric) == 3, symmetric  # the contact kink at N t0 lies below the stop
    for pt, single in zip(symmetric, lim):
        assert abs(float(pt.height) - N * float(single.height)) < 1e-7
        assert abs(float(pt.force) - float(single.force)) < 1e-9
        assert pt.multiplicity == N - 1
        # Its null vectors change the module heights only against each other (Σ dh_j = 0).
        ev = np.asarray(pt.module_eigenvectors)
        assert ev.shape == (N - 1, 2 * N)
        np.testing.assert_allclose(np.sum(ev[:, :N], axis=1), 0.0, atol=1e-8)
        # Branches through it: the path on both sides and every way of letting k of the N
        # modules go on (k = 1 .. N-1, up to permutations).
        assert len(pt.branches) == 2 + (N - 1)


def test_two_and_three_module_diagrams(diagrams):
    """Two modules: the symmetric path with a branch point at each of the module's three
    limit heights, a loop joining the first two (one module past the peak, then the other),
    and a branch into contact; the stable path's snap under displacement control is the fold
    of H at 1.38883. Three modules: seven branch points, one on a contact kink."""
    d2, d3 = diagrams[2], diagrams[3]
    assert len(d2.branches) == 6 and len(d2.branch_points()) == 3
    folds = [float(pt.height) for pt in d2.limit_points() if not pt.on_kink]
    np.testing.assert_allclose(folds, [1.388832], atol=1e-6)
    assert len(d3.branch_points()) == 7
    assert sum(pt.on_kink for pt in d3.branch_points()) == 1
    # The fold of H at which three modules snap under displacement control (201 heights of
    # the stable path put it at 1.8948; coarse grids miss it).
    assert any(abs(float(pt.height) - 1.894841) < 1e-5 for pt in d3.limit_points())
    # Each branch ends where its neighbours say: its end point is a branch point it is listed
    # at.
    for d in (d2, d3):
        for i, b in enumerate(d.branches):
            for end in (b.start, b.end):
                if end >= 0:
                    assert i in d.points[end].branches


_newton = jax.jit(newton, static_argnames="tol")


def _stable_state_at(d, ch, H, mask, tol):
    """The stable (displacement control) state of the diagram at top height `H`: every
    stable piece that spans `H`, interpolated and corrected there by Newton's method;
    sorted module heights and twists of each."""
    N = ch.num_modules
    out = []
    for b in d.branches:
        h, u = np.asarray(b.height), np.asarray(b.unstable_height)
        for i in range(h.size - 1):
            if (h[i] - H) * (h[i + 1] - H) > 0 or u[i + 1] != 0 or h[i] == h[i + 1]:
                continue
            s = (H - h[i]) / (h[i + 1] - h[i])
            y = (1 - s) * np.asarray(b.coords[i]) + s * np.asarray(b.coords[i + 1])
            x, stable, _ = _newton(ch, mask, jnp.asarray(y[:-1]), jnp.asarray(H), tol=tol)
            if bool(stable):
                z = np.concatenate([[0.0], np.asarray(x[:N - 1]), [H]])
                g = np.concatenate([[0.0], np.asarray(x[N - 1:])])
                out.append(np.sort(np.stack([np.diff(z), np.diff(g)]), axis=1))
    return out


def test_stable_parts_coincide_with_the_stable_path(diagrams):
    """Where the stable path `kresling compress` follows (natural-parameter continuation,
    jumping at snaps) has a stable state, the diagram has it on a stable piece, and every
    snap or bifurcation of the stable path is a limit or branch point of the diagram."""
    # On the compression tests' heights (tests/test_compression.py: the same programs).
    for N, heights in ((1, np.linspace(1.1, 0.2, 61)), (2, np.linspace(2.0, 1.3, 71))):
        ch = _chain(N)
        d = diagrams[N]
        path = compression_path(ch, heights)
        mask = free_mask(N, False, jnp.float64)
        tol = tolerances(jnp.float64)
        checked = 0
        for k in range(0, heights.size, 3):
            if not bool(path.ok[k]) or int(path.event[k]) != 0 or heights[k] > N:
                continue
            want = np.sort(np.stack([np.asarray(path.module_heights[k]),
                                     np.asarray(path.module_twists[k])]), axis=1)
            states = _stable_state_at(d, ch, float(heights[k]), mask, tol)
            assert min(np.max(np.abs(s - want)) for s in states) < 1e-8, (N, heights[k])
            checked += 1
        assert checked > 8
        specials = np.array([float(pt.height) for pt in d.points])
        events = np.asarray(path.before.height)[np.asarray(path.event) != 0]
        for H in events:
            assert np.min(np.abs(specials - H)) < 1e-6, (N, H)


def test_snap_through_gradient_matches_finite_differences(snap_through):
    """`jax.grad` of the snap-through force (the implicit function theorem on the extended
    system of the fold) against central differences of the force itself."""
    _, grad = snap_through

    def f(d0, r0):
        (value, _), _ = _snap_through_and_grad(jnp.asarray(d0), jnp.asarray(r0))
        return float(value)

    eps = 1e-6
    fd = [(f(D0 + eps, R0) - f(D0 - eps, R0)) / (2 * eps),
          (f(D0, R0 + eps) - f(D0, R0 - eps)) / (2 * eps)]
    np.testing.assert_allclose(np.asarray(grad, float), fd, rtol=1e-5)
    assert all(abs(float(g)) > 1e-4 for g in grad)


def test_locked_twist_single_module_is_the_truss_force(diagrams):
    """Twist locked, one module has no free coordinate: its curve is the truss force at the
    held twist δ0, F = -n h [(1 - a0/L_a) + r_k (1 - b0/L_b)], unstable under force control
    where F falls with compression."""
    d = equilibrium_diagram(_chain(1), 1.0, 0.3, twist="locked", control="force")
    (b,) = d.branches
    mod = module()
    n, R0, d0 = mod.n, float(mod.R0), float(mod.delta0)
    a0 = math.sqrt(1 + 2 * R0**2 * (1 - math.cos(d0)))
    b0 = math.sqrt(1 + 2 * R0**2 * (1 - math.cos(d0 + 2 * math.pi / n)))
    h = np.asarray(b.height)
    La = np.sqrt(h**2 + 2 * R0**2 * (1 - math.cos(d0)))
    Lb = np.sqrt(h**2 + 2 * R0**2 * (1 - math.cos(d0 + 2 * math.pi / n)))
    F = -n * h * ((1 - a0 / La) + (1 - b0 / Lb))
    np.testing.assert_allclose(np.asarray(b.force), F, rtol=1e-10, atol=1e-13)
    (top,) = d.limit_points()
    assert abs(float(top.height) - 0.506491) < 1e-6 and abs(float(top.force) - 1.955847) < 1e-6
    u = np.asarray(b.unstable_force)
    assert np.all(u[h > 0.51] == 0) and np.all(u[h < 0.5] == 1)
    assert np.all(np.asarray(b.unstable_height) == 0)


BRANCH_KEYS = {"height", "force", "module_heights", "module_twists_deg", "unstable_directions"}
BIFURCATION_KEYS = {"height", "force", "kind", "branches"}


def test_cli_full_path_json_and_out(diagrams, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["compress", "--path", "full", "--json", "--out", str(out)]) == 0
    data = json.loads(capsys.readouterr().out)
    d = diagrams[1]
    assert data["path"] == "full" and data["control"] == "height" and data["contact"]
    assert len(data["branches"]) == len(d.branches)
    assert all(set(b) == BRANCH_KEYS for b in data["branches"])
    assert all(set(p) == BIFURCATION_KEYS for p in data["bifurcations"])
    b = data["branches"][0]
    for key in BRANCH_KEYS:
        assert len(b[key]) == len(b["height"]), key
    np.testing.assert_array_equal(b["unstable_directions"],
                                  np.asarray(d.branches[0].unstable_height))
    np.testing.assert_allclose(b["force"], np.asarray(d.branches[0].force), rtol=1e-12,
                               atol=1e-16)
    np.testing.assert_allclose(b["module_twists_deg"],
                               np.degrees(np.asarray(d.branches[0].module_twists)), atol=1e-9)
    assert b["height"][0] == 1.0 and b["height"][-1] == pytest.approx(0.1)
    meta = _io.load_metadata(out / "compress.npz")
    with np.load(out / "compress.npz") as f:
        assert set(f.files) - {"metadata"} == set(meta["units"])
        np.testing.assert_allclose(f["force"], np.concatenate(
            [np.asarray(x["force"]) for x in data["branches"]]))
    assert meta["control"] == "height" and meta["chain"]["num_modules"] == 1
    assert (out / "compress.png").stat().st_size > 10_000


def test_cli_two_modules_under_force_control_in_physical_units(diagrams, single_force, capsys):
    """The JSON of two modules under force control, with --units (heights in mm, forces in N):
    the same curve as under displacement control (its extreme forces), every limit and branch
    point off a contact kink at a limit force of one module alone, and the branches' ends
    indexing the bifurcations they are listed at."""
    mm, k = 40.0, 250.0  # h0 in mm, k_a in N/m: k_a h0 = 10 N
    assert main(["compress", "--path", "full", "--modules", "2", "--control", "force",
                 "--units", f"length_mm={mm},stiffness_N_per_m={k},mass_g=1", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    fu = data["field_units"]
    assert data["control"] == "force" and fu["branches.force"] == "N"
    assert fu["branches.height"] == "mm"
    assert all(set(b) == BRANCH_KEYS for b in data["branches"])
    newton = mm * 1e-3 * k
    F = np.concatenate([b["force"] for b in data["branches"]]) / newton
    want = np.concatenate([np.asarray(b.force) for b in diagrams[2].branches])
    np.testing.assert_allclose([F.max(), F.min()], [want.max(), want.min()], rtol=1e-8)
    H = np.concatenate([b["height"] for b in data["branches"]]) / mm
    assert H.max() == pytest.approx(2.0) and H.min() == pytest.approx(0.12)
    single = np.array([float(pt.force) for pt in single_force.limit_points()])
    kinds = set()
    for p, more in zip(data["bifurcations"], data["bifurcation_details"]):
        if not more["on_contact_kink"]:
            kinds.add(p["kind"])
            assert np.min(np.abs(p["force"] / newton - single) / np.abs(single)) < 1e-7, p
    assert kinds == {"limit", "branch"}
    for i, end in enumerate(data["branch_ends"]):
        for j in (end["start"], end["end"]):
            if j >= 0:
                assert i in data["bifurcations"][j]["branches"]


@pytest.mark.parametrize("kwargs, words", [
    (dict(control="speed"), "control"),
    (dict(model="beam"), "model"),
    (dict(twist="glued"), "twist"),
    (dict(ds_max=0.0), "ds_max"),
    (dict(start=0.5, stop=0.5), "start and stop"),
    (dict(stop=3.0), "stop"),
    (dict(max_points=1), "max_points"),
])
def test_bad_input_names_the_parameter(kwargs, words):
    with pytest.raises((ValueError, TypeError), match=words):
        equilibrium_diagram(_chain(1), **kwargs)


def test_float32_chain_is_refused():
    ch = jax.tree_util.tree_map(lambda a: a.astype(jnp.float32), _chain(1))
    with pytest.raises(ValueError, match="float64"):
        equilibrium_diagram(ch)


@pytest.mark.parametrize("argv, option", [
    (["--control", "force"], "--control"),
    (["--path", "full", "--control", "torque"], "--control"),
    (["--path", "full", "--model", "beam"], "--model"),
    (["--path", "stable", "--ds-max", "0.01"], "--ds-max"),
    (["--path", "full", "--num", "11"], "--num"),
    (["--path", "full", "--ds-max", "-1"], "--ds-max"),
    (["--path", "full", "--precision", "f32"], "--precision"),
])
def test_cli_bad_input_names_the_option(capsys, argv, option):
    try:
        assert main(["compress", *argv, "--json"]) == 2
    finally:  # the command line sets the process's precision from --precision
        jax.config.update("jax_enable_x64", True)
    err = capsys.readouterr().err
    assert "kresling compress: error:" in err and option in err


def test_target_snap_through_force_at_the_smallest_compaction_ratio():
    """The worked design problem: the smallest compaction ratio of a module whose
    snap-through force is 1e-3 k_a h0. Its optimum has that force on the module's own
    equilibrium diagram under force control (located by bisection on dF/ds, independent of the
    extended system the optimiser differentiates), and it is the lowest compressed height the
    problem allows: a stronger module folds flatter."""
    target, rtol, h_min = 1e-3, 1e-3, 0.05
    res = problems.target_snap_through(force=target, force_rtol=rtol, min_height=h_min)
    assert res.best >= 0 and bool(res.converged[res.best]), res.message
    d0, r0 = (float(v) for v in res.optimum)
    assert math.radians(45.0) < d0 < math.radians(66.0) and 0.6 < r0 < 1.5
    best = float(res.objective[res.best])
    assert all(float(f) >= best - 1e-9 for f, ok in zip(res.objective, res.converged) if ok)
    mod = module(delta0=d0, R0=r0)
    _, h2sq = second_stress_free_state(mod)
    assert abs(math.sqrt(float(h2sq)) - best) < 1e-9 and abs(best - h_min) < 1e-5, res
    d = equilibrium_diagram(chain(mod, 1, **CONTACT), control="force")
    first = d.limit_points()[0]
    assert float(first.height) > 0.5
    assert abs(float(first.force) / target - 1.0) <= rtol * (1 + 1e-4)
    # The same problem from its file (examples/target_snap_through.toml, the defaults above):
    # the same optimum, and the constraints in their own terms.
    code, out = _optimize("target_snap_through.toml")
    assert code == 0 and out["converged"]
    assert out["optimum"]["delta0"] == pytest.approx(math.degrees(d0), abs=1e-9)
    assert out["optimum"]["R0"] == pytest.approx(r0, abs=1e-9)
    assert out["objective"] == pytest.approx(best, abs=1e-12)
    cons = {(c["name"], c["relation"]): c for c in out["constraints"]}
    force = cons["snap_through_force", "<="]
    assert force["unit"] == "k_a h0" and force["satisfied"]
    assert abs(force["value"] / target - 1.0) <= rtol * (1 + 1e-4)
    assert cons["snap_through_force", ">="]["satisfied"]
    assert cons["stable_height_compressed", ">="]["value"] == pytest.approx(best, rel=1e-6)


def _optimize(name: str):
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["optimize", str(Path(__file__).parents[1] / "examples" / name), "--json"])
    return code, json.loads(buf.getvalue())
