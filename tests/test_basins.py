"""Basin maps: the batched integrator against `simulate` and scipy (panel contact included),
the adaptive horizon, chunked and resumed runs, sharding, determinism, save/load (self-describing
files), CLI, figure.

Every map here has the same small shape so that each xdist worker compiles the statics and the
lane pool once (JIT compilation dominates: tiny grids, module-scoped fixtures).
"""

import dataclasses
import functools
import json
import math
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kresling_jax as kj
from kresling_jax import basins, dynamics, rotations
from kresling_jax._runtime import programs
from kresling_jax.basins import Contact, Integrator, Kick, Pool, Storage
from kresling_jax.basins._axial import _axial_augment, _axial_energy, _axial_reduce, _axial_rhs
from kresling_jax.basins._designs import prepare_cells
from kresling_jax.basins._full import _full_energy, _full_rhs
from kresling_jax.basins._result import _ARRAY_FIELDS
from kresling_jax.basins._solve import _Cells, _cells_like
from kresling_jax.simulation import simulate
from kresling_jax.statics import min_energy_twist

DEG = np.array([50.0, 56.0, 59.0])
VALUES = np.radians(DEG)
COMPS = np.linspace(0.05, 0.95, 8)
INTEGRATOR = Integrator(t1=600.0, rtol=1e-6, atol=1e-8)


def _pool(chunk_size, **kw):
    return Pool(chunk_size=chunk_size, lanes=8, partition="none", **kw)


def _boundary_free(labels):
    """Cells whose neighbours along both axes share their label (not next to a boundary)."""
    lab = np.asarray(labels)
    ok = np.ones(lab.shape, bool)
    for ax in range(lab.ndim):
        for shift in (1, -1):
            nb = np.roll(lab, shift, axis=ax)
            edge = [slice(None)] * lab.ndim
            edge[ax] = 0 if shift == 1 else -1
            same = nb == lab
            same[tuple(edge)] = True
            ok &= same
    return ok


def _lane_params(mod, ch, damping):
    """One lane's physics parameters (the integrator's `_Cells` without criterion fields)."""
    a0, b0 = kj.rest_lengths(8, mod.R0, mod.delta0)
    one = lambda x: jnp.asarray(x)[None]  # noqa: E731
    return _Cells(R0=one(mod.R0), delta0=one(mod.delta0), r_k=one(mod.r_k),
                         r_c=one(mod.r_c), damping=one(damping), a0=one(a0), b0=one(b0),
                         zeta=ch.zeta[:1], h_s=None, e_s=None, e_o=None, ext_above=None,
                         y0=None, ok=None)


@pytest.fixture(scope="module")
def bm():
    return basins.basin_map("delta0", VALUES, COMPS, pool=_pool(24), integrator=INTEGRATOR)


def test_closed_form_axial_rhs_matches_autodiff_dynamics():
    mod = kj.module(delta0=math.radians(50), r_k=1.3, r_c=0.7)
    ch = kj.chain(mod, num_modules=3, damping_scale=0.8)
    y = jnp.array([[0.5, 0.6, 0.1, -0.2], [1.1, 1.3, 0.3, 0.2], [1.4, 2.0, -0.1, 0.5]])
    p = _lane_params(mod, ch, 0.8)
    yl = _axial_augment(jnp.transpose(y[None], (2, 1, 0)))
    f = _axial_reduce(_axial_rhs(8, p, yl))[..., 0].T
    np.testing.assert_allclose(f, jax.jit(dynamics.axial_vector_field)(0.0, y, ch), rtol=1e-12,
                               atol=1e-12)
    e, h = _axial_energy(8, p, yl)
    np.testing.assert_allclose(e[0], jax.jit(dynamics.axial_total_energy)(ch, y), rtol=1e-12)
    np.testing.assert_allclose(h[:, 0], np.diff(np.concatenate([[0.0], y[:, 0]])))
    # The integrator's last stage returns the same energy and heights with the derivative.
    f2, e2, h2 = _axial_rhs(8, p, yl, with_energy=True)
    np.testing.assert_allclose(_axial_reduce(f2)[..., 0].T, f, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(e2, e, rtol=1e-14)
    np.testing.assert_allclose(h2, h, rtol=1e-14)
    # The independent NumPy route of the benchmarks, too.
    ys = np.array([0.6, 0.5, 0.3, -0.4])
    ch1 = kj.chain(mod, damping_scale=0.8)
    np.testing.assert_allclose(
        basins.numpy_axial_rhs(0.0, ys, 8, 0.917, float(mod.delta0), 1.3, 0.7, 0.8),
        jax.jit(dynamics.axial_vector_field)(0.0, jnp.asarray(ys)[None], ch1)[0], rtol=1e-10)


def test_closed_form_full_rhs_matches_autodiff_dynamics():
    mod = kj.module(delta0=math.radians(50), r_k=1.3, r_c=0.7)
    ch = kj.chain(mod, num_modules=3, damping_scale=0.8)
    k1, k2, k3, k4 = jax.random.split(jax.random.PRNGKey(1), 4)
    pos = jnp.stack([jnp.zeros(3), jnp.zeros(3), 0.7 * jnp.arange(1, 4)], -1)
    pos = pos + 0.1 * jax.random.normal(k1, (3, 3))
    eul = jnp.stack([jnp.cumsum(ch.signed_delta0), jnp.zeros(3), jnp.zeros(3)], -1)
    eul = eul + 0.2 * jax.random.normal(k2, (3, 3))
    y = dynamics.full_state(pos, eul, 0.2 * jax.random.normal(k3, (3, 3)),
                            0.2 * jax.random.normal(k4, (3, 3)))
    p = _lane_params(mod, ch, 0.8)
    yl = jnp.transpose(y[None], (2, 1, 0))
    f = jax.jit(_full_rhs, static_argnums=0)(8, p, yl)[..., 0].T
    np.testing.assert_allclose(f, jax.jit(dynamics.full_vector_field)(0.0, y, ch), rtol=1e-12,
                               atol=1e-12)
    e, h = jax.jit(_full_energy, static_argnums=0)(8, p, yl)
    np.testing.assert_allclose(e[0], jax.jit(dynamics.full_total_energy)(ch, y), rtol=1e-12)
    # Module heights along the lower panel's axis (the base panel's axis is e_z).
    Rs = jnp.concatenate([jnp.eye(3)[None], rotations.quat_to_matrix(y[:, 3:7])])
    pos0 = jnp.concatenate([jnp.zeros((1, 3)), y[:, 0:3]])
    np.testing.assert_allclose(h[:, 0], jnp.sum(Rs[:-1, :, 2] * jnp.diff(pos0, axis=0), -1),
                               rtol=1e-12)
    f2, e2, h2 = jax.jit(_full_rhs, static_argnums=(0, 3))(8, p, yl, True)
    np.testing.assert_allclose(f2[..., 0].T, f, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(e2, e, rtol=1e-14)
    np.testing.assert_allclose(h2, h, rtol=1e-14)


def test_contact_forces_match_autodiff_dynamics():
    """The panel contact of both lane right-hand sides against `kresling_jax.dynamics` (whose
    forces are `jax.grad` of `kresling_jax.energy.potential_energy`), with the contact active:
    thickness 0.9 above module heights near 0.7, tilted panels in the full model."""
    mod = kj.module(delta0=math.radians(50), r_k=1.3, r_c=0.7)
    ch = kj.chain(mod, num_modules=3, damping_scale=0.8, contact_stiffness=100.0,
                  thickness=0.9)
    contact = (100.0, 0.9)
    p = _lane_params(mod, ch, 0.8)
    ya = jnp.array([[0.5, 0.6, 0.1, -0.2], [1.1, 1.3, 0.3, 0.2], [1.9, 2.0, -0.1, 0.5]])
    yl = _axial_augment(jnp.transpose(ya[None], (2, 1, 0)))
    f = _axial_reduce(_axial_rhs(8, p, yl, contact=contact))[..., 0].T
    np.testing.assert_allclose(f, jax.jit(dynamics.axial_vector_field)(0.0, ya, ch),
                               rtol=1e-12, atol=1e-12)
    e, _ = _axial_energy(8, p, yl, contact=contact)
    np.testing.assert_allclose(e[0], jax.jit(dynamics.axial_total_energy)(ch, ya), rtol=1e-12)
    k1, k2, k3, k4 = jax.random.split(jax.random.PRNGKey(2), 4)
    pos = jnp.stack([jnp.zeros(3), jnp.zeros(3), 0.7 * jnp.arange(1, 4)], -1)
    pos = pos + 0.05 * jax.random.normal(k1, (3, 3))
    eul = jnp.stack([jnp.cumsum(ch.signed_delta0), jnp.zeros(3), jnp.zeros(3)], -1)
    eul = eul + 0.1 * jax.random.normal(k2, (3, 3))
    y = dynamics.full_state(pos, eul, 0.2 * jax.random.normal(k3, (3, 3)),
                            0.2 * jax.random.normal(k4, (3, 3)))
    yl = jnp.transpose(y[None], (2, 1, 0))
    rhs = jax.jit(functools.partial(_full_rhs, 8, contact=contact))
    f = rhs(p, yl)[..., 0].T
    ref = jax.jit(dynamics.full_vector_field)(0.0, y, ch)
    np.testing.assert_allclose(f, ref, rtol=1e-11, atol=1e-11)
    # The contact is active: without it the accelerations differ.
    bare = jax.jit(dynamics.full_vector_field)(0.0, y, dataclasses.replace(
        ch, contact_stiffness=jnp.zeros(())))
    assert np.max(np.abs(np.asarray(ref - bare))) > 1.0
    e, _ = jax.jit(functools.partial(_full_energy, 8, contact=contact))(p, yl)
    np.testing.assert_allclose(e[0], jax.jit(dynamics.full_total_energy)(ch, y), rtol=1e-12)


def test_map_is_complete_and_rigorous(bm):
    assert bm.labels.shape == (3, 1, 8) and bm.final_states.shape == (3, 1, 8, 1, 4)
    assert np.all(bm.status_names == "decided") and set(np.unique(bm.labels)) <= {0, 1}
    # Decided means below the barrier, on the side of the saddle the label says.
    assert np.all(bm.energy_final < bm.barrier[..., None])
    h = np.abs(bm.final_states[..., 0, 0])
    np.testing.assert_array_equal(bm.labels, (h > bm.saddle_height[..., None]).astype(int))
    assert np.all(np.isfinite(bm.final_states)) and bm.cells_computed == 24


def test_labels_agree_with_simulate(bm):
    """Each sampled cell run by `simulate` (diffrax Tsit5) to the cell's decision time ends
    in the same well, below the barrier."""
    ok = _boundary_free(bm.labels[:, 0])
    agree = []
    for i, j in [(0, 2), (0, 7), (1, 1), (1, 4), (2, 3), (2, 6)]:
        ch = kj.chain(kj.module(delta0=VALUES[i]))
        phi, _ = min_energy_twist(ch.module(0), COMPS[j])
        y0 = jnp.array([[COMPS[j], phi, 0.0, 0.0]])
        t_end = max(float(bm.t_final[i, 0, j]), 1e-3)
        sol = simulate(ch, y0, t_end, model="axial", rtol=1e-6, atol=1e-8)
        h = float(sol.final_module_heights[0])
        label = int(abs(h) > bm.saddle_height[i, 0])
        agree.append(label == bm.labels[i, 0, j] or not ok[i, j])
        np.testing.assert_allclose(float(sol.energy[-1]), bm.energy_final[i, 0, j], rtol=1e-3)
    assert all(agree)


def test_labels_agree_with_scipy_rk45(bm):
    """The classical route (independent NumPy right-hand side, scipy RK45) on a tiny map."""
    ok = _boundary_free(bm.labels[:, 0])
    for i, j in [(0, 1), (1, 3), (2, 4), (2, 7)]:
        phi, _ = min_energy_twist(kj.module(delta0=VALUES[i]), COMPS[j])
        lab, _, _ = basins.scipy_cell([COMPS[j], float(phi), 0.0, 0.0], n=8, R0=0.917,
                                      delta0=VALUES[i],
                                      saddle_height=float(bm.saddle_height[i, 0]),
                                      barrier=float(bm.barrier[i, 0]), t1=600.0)
        assert lab == bm.labels[i, 0, j] or not ok[i, j]


def test_chunked_interrupted_resumed_equals_one_go(bm, tmp_path):
    class Interrupt(Exception):
        pass

    calls = []

    def stop_after_two(done, total):
        calls.append(done)
        if len(calls) == 2:
            raise Interrupt

    with pytest.raises(Interrupt):
        basins.basin_map("delta0", VALUES, COMPS, pool=_pool(8),
                         storage=Storage(tmp_path, progress=stop_after_two), integrator=INTEGRATOR)
    assert sorted(p.name for p in tmp_path.glob("chunk_*.npz")) == ["chunk_00000.npz",
                                                                     "chunk_00001.npz"]
    resumed = basins.basin_map("delta0", VALUES, COMPS, pool=_pool(8), storage=Storage(tmp_path),
                               integrator=INTEGRATOR)
    assert resumed.cells_computed == 8  # only the missing chunk
    for f in ("labels", "status", "final_states", "t_final", "num_steps"):
        np.testing.assert_array_equal(getattr(resumed, f), getattr(bm, f))
    again = basins.basin_map("delta0", VALUES, COMPS, pool=_pool(8), storage=Storage(tmp_path),
                               integrator=INTEGRATOR)
    assert again.cells_computed == 0  # a finished map is never recomputed
    loaded = basins.load(tmp_path / "basin.npz")
    np.testing.assert_array_equal(loaded.labels, bm.labels)
    assert loaded.param == "delta0" and loaded.model == "axial" and loaded.num_modules == 1
    with pytest.raises(ValueError, match="different map"):
        basins.basin_map("delta0", VALUES, COMPS[::-1], pool=_pool(8),
                         storage=Storage(tmp_path), integrator=INTEGRATOR)


def test_deterministic(bm):
    again = basins.basin_map("delta0", VALUES, COMPS, pool=_pool(24), integrator=INTEGRATOR)
    for f in ("labels", "final_states", "t_final", "energy_final", "num_steps"):
        np.testing.assert_array_equal(getattr(again, f), getattr(bm, f))


def test_save_load_roundtrip(bm, tmp_path):
    path = basins.save(tmp_path / "m.npz", bm)
    back = basins.load(path)
    for f in _ARRAY_FIELDS:
        np.testing.assert_array_equal(getattr(back, f), getattr(bm, f))
    assert back.rtol == bm.rtol and back.solver == bm.solver


@pytest.mark.smoke
def test_sharded_over_two_host_devices_equals_unsharded(bm, tmp_path):
    designs = basins.design_rows(len(VALUES), np.float64, delta0=VALUES)
    st, cells = prepare_cells(designs, np.tile(COMPS, len(VALUES)),
                              np.repeat(np.arange(len(VALUES)), len(COMPS)), n=8, num_modules=1)
    # A map's chunk program compiles ahead on a stand-in of the cells' structure.
    like = _cells_like(len(VALUES) * len(COMPS), 1, 4, np.float64)
    assert programs.program_key("chunk", like) == programs.program_key("chunk", cells)
    script = textwrap.dedent(f"""
        import jax, numpy as np
        jax.config.update("jax_enable_x64", True)
        from kresling_jax import basins, enable_cache
        from kresling_jax.basins import Integrator, Pool
        from kresling_jax._runtime import programs
        enable_cache()  # the suite's cache folder
        assert jax.device_count() == 2
        m = basins.basin_map("delta0", np.radians({DEG.tolist()}), np.linspace(0.05, 0.95, 8),
                             integrator=Integrator(t1=600.0, rtol=1e-6, atol=1e-8),
                             pool=Pool(chunk_size=24, lanes=8, partition="shard_map"))
        np.savez("{tmp_path}/sharded.npz", labels=m.labels, y=m.final_states)
        # A program compiled ahead for the default device runs arguments committed to
        # another device through a program of their own, there.
        ahead = programs.compiled("toy_placed", lambda a: a[0] * 2.0, (np.zeros(3),),
                                  background=True)
        x = jax.device_put(np.arange(3.0), jax.devices()[1])
        assert ahead((x,)).devices() == {{jax.devices()[1]}}
        assert np.array_equal(ahead((np.arange(3.0),)), [0.0, 2.0, 4.0])
    """)
    # Two host devices, and the suite's own XLA flags (its CPU emitters) kept: same compiler.
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2"
    env = dict(os.environ, XLA_FLAGS=flags.strip(), JAX_PLATFORMS="cpu")
    subprocess.run([sys.executable, "-c", script], check=True, env=env, timeout=300)
    with np.load(tmp_path / "sharded.npz") as f:
        np.testing.assert_array_equal(f["labels"], bm.labels)
        np.testing.assert_allclose(f["y"], bm.final_states, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(st["region"], bm.region.ravel())


@pytest.mark.smoke
def test_cli_basin_json(bm, tmp_path, capsys):
    from kresling_jax.cli import main

    argv = ["basin", "--param", "delta0", "--start", "50", "--stop", "59", "--num", "3",
            "--compression-start", "0.05", "--compression-stop", "0.95",
            "--compression-num", "8", "--t1", "600", "--out", str(tmp_path), "--json",
            "--partition", "none", "--chunk-size", "24", "--lanes", "8"]
    # Same shapes as the fixture; --num 3 over 50..59 is 50, 54.5, 59 degrees.
    assert main(argv) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res) == {"values", "compressions", "labels", "cells_per_second", "model",
                        "solver", "t1", "t_max", "undecided", "decided_after_t1", "units",
                        "field_units"}
    assert res["undecided"] == 0 and res["t_max"] == basins.DEFAULT_T_MAX
    assert res["model"] == "axial" and res["solver"] == "tsit5"
    labels = np.asarray(res["labels"])
    assert labels.shape == (3, 8)
    np.testing.assert_array_equal(labels[[0, 2]], bm.labels[[0, 2], 0])
    assert (tmp_path / "basin.npz").exists() and (tmp_path / "basin.png").exists()



@pytest.mark.smoke
def test_cells_never_integrated_are_an_error():
    # Zero steps is what a cell decided at t = 0 shows (it never enters the pool), and what a
    # cell the pool skipped (statics failed, or padding) shows; a cell handed to the pool that
    # comes back with zero steps and no decision was dropped by the compiled program.
    code = basins.CELL_STATUS_NAMES.index
    status = np.array([code("decided"), code("undecided_by_t_max"), code("statics_failed"),
                       code("decided")])
    steps = np.array([0, 0, 0, 12])
    basins._result._check_integrated(status, steps, np.array([True, False, False, True]))
    with pytest.raises(RuntimeError, match=rf"1 of 3 .* jax {jax.__version__} "):
        basins._result._check_integrated(status, steps, np.array([True, True, False, True]))
    steps[3] = 0
    status[3] = code("max_steps")
    with pytest.raises(RuntimeError, match="2 of 2 "):
        basins._result._check_integrated(status, steps, np.array([False, True, False, True]))


@pytest.mark.smoke
def test_map_refuses_a_chunk_with_a_dropped_cell(bm, monkeypatch):
    # The map's own program, with one integrated cell's result replaced by what a dropped one
    # shows (no steps, not decided): `basin_map` raises instead of calling it undecided.
    fetch = basins._chunks._fetch

    def drop_one(layout, outputs, like):
        res = [np.array(r) for r in fetch(layout, outputs, like)]
        i = int(np.flatnonzero(res[6] > 0)[0])  # outputs: label, status, ..., steps, rej
        res[1][i], res[6][i] = basins.CELL_STATUS_NAMES.index("undecided_by_t_max"), 0
        return res

    monkeypatch.setattr(basins._chunks, "_fetch", drop_one)
    with pytest.raises(RuntimeError, match="1 of 24 .* never integrated"):
        basins.basin_map("delta0", VALUES, COMPS, pool=_pool(24), integrator=INTEGRATOR)

def test_cli_basin_devices_are_checked_before_any_work(tmp_path, capsys, monkeypatch):
    from kresling_jax.cli import main

    argv = ["basin", "--start", "50", "--stop", "60", "--num", "2", "--compression-num", "2",
            "--out", str(tmp_path)]
    assert main(argv + ["--devices", "0"]) == 2
    assert "argument --devices: must be an integer >= 1, got '0'" in capsys.readouterr().err
    with monkeypatch.context() as m:
        m.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
        assert main(argv + ["--devices", "2"]) == 2
    assert "--devices and XLA_FLAGS" in capsys.readouterr().err
    # Here JAX's backend already runs (with its devices): another count cannot be had.
    have = len(jax.devices("cpu"))
    assert main(argv + ["--devices", str(have + 1)]) == 2
    assert f"already runs in this process with {have} device" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


# Adaptive horizon: near δ0 = 67.5° the barrier vanishes (module docstring); at 62° and 64°
# cells take 700-1700 time units to decide, so t1 = 200 leaves most of them undecided.
H_DEG = np.array([62.0, 64.0])
H_COMPS = np.array([0.1, 0.35, 0.6, 0.85])
H_POOL = Pool(lanes=8, partition="none")


@pytest.fixture(scope="module")
def horizon_maps():
    short = basins.basin_map("delta0", np.radians(H_DEG), H_COMPS, pool=H_POOL,
                             integrator=Integrator(t1=200.0, t_max=200.0))
    adaptive = basins.basin_map("delta0", np.radians(H_DEG), H_COMPS, pool=H_POOL,
                                integrator=Integrator(t1=200.0, t_max=2500.0))
    return short, adaptive


def test_adaptive_horizon_decides_slow_cells(horizon_maps):
    short, adaptive = horizon_maps
    undecided = short.status_names == "undecided_by_t_max"
    assert 2 <= np.sum(undecided) < undecided.size and np.all(short.labels[undecided] == -1)
    assert np.all(adaptive.decided) and np.all(adaptive.decided_after_t1 == undecided)
    assert np.all(adaptive.t_final[undecided] > 200.0)
    # Decided before t1: bit-identical whatever the cap.
    d = short.decided
    for f in ("labels", "t_final", "energy_final", "final_states", "num_steps"):
        np.testing.assert_array_equal(np.asarray(getattr(adaptive, f))[d],
                                      np.asarray(getattr(short, f))[d])
    # Still rigorous: below the barrier, on the side of the saddle the label says.
    assert np.all(adaptive.energy_final < adaptive.barrier[..., None])


def test_adaptive_horizon_labels_agree_with_long_simulate(horizon_maps):
    """Cells decided after t1 keep their well in a long `simulate` run (to 1.3× the decision
    time): once below the barrier, no module can cross the saddle."""
    _, adaptive = horizon_maps
    checked = 0
    for i, j in zip(*np.nonzero(adaptive.decided_after_t1[:, 0])):
        if checked == 3:
            break
        ch = kj.chain(kj.module(delta0=math.radians(H_DEG[i])))
        phi, _ = min_energy_twist(ch.module(0), H_COMPS[j])
        y0 = jnp.array([[H_COMPS[j], phi, 0.0, 0.0]])
        t_dec = float(adaptive.t_final[i, 0, j])
        sol = simulate(ch, y0, 1.3 * t_dec, model="axial", rtol=1e-8, atol=1e-10,
                       ts=jnp.array([t_dec, 1.3 * t_dec]), max_steps=200_000)
        h = np.abs(np.asarray(sol.module_heights)[:, 0])
        assert np.all((h > adaptive.saddle_height[i, 0]) == bool(adaptive.labels[i, 0, j]))
        assert float(sol.energy[0]) < float(adaptive.barrier[i, 0])
        checked += 1
    assert checked == 3


def test_cli_reports_undecided(horizon_maps, tmp_path, capsys):
    from kresling_jax.cli import main

    short, _ = horizon_maps
    argv = ["basin", "--param", "delta0", "--start", "62", "--stop", "64", "--num", "2",
            "--compression-start", "0.1", "--compression-stop", "0.85",
            "--compression-num", "4", "--t1", "200", "--t-max", "200", "--out", str(tmp_path),
            "--json", "--partition", "none", "--lanes", "8"]
    assert main(argv) == 0
    cap = capsys.readouterr()
    res = json.loads(cap.out)
    assert res["undecided"] == short.num_undecided > 0 and res["t_max"] == 200.0
    assert f"{short.num_undecided} of 8 cells remain undecided" in cap.err
    np.testing.assert_array_equal(res["labels"], short.labels[:, 0])
    from kresling_jax._io import load_metadata

    meta = load_metadata(tmp_path / "basin.npz")  # self-describing: units of every array
    assert meta["param"] == "delta0" and meta["units"]["values"] == "rad"
    with np.load(tmp_path / "basin.npz") as f:
        assert set(meta["units"]) == set(f.files) - {"metadata"}
    assert "[z, twist, z rate, twist rate]" in meta["final_states_layout"]
    assert meta["map"]["t_max"] == 200.0 and meta["version"] == kj.__version__


def test_plot_basin_map(bm, horizon_maps):
    from matplotlib.figure import Figure

    from kresling_jax.plotting import plot_basin_map

    assert isinstance(plot_basin_map(bm, title="t"), Figure)
    # Grey (and its colour-bar entry) only where the map has undecided cells.
    for m, grey in ((horizon_maps[0], True), (horizon_maps[1], False)):
        fig = plot_basin_map(m)
        names = [t.get_text() for t in fig.axes[1].get_yticklabels()]
        assert names == ["undecided"] * grey + ["other state", "deployed"]
        mesh = fig.axes[0].collections[0]
        assert (mesh.cmap.colors[0] == "#9e9e9e") == grey
    # The second stable height is drawn red dashed where it lies in the compression range.
    lines = {ln.get_label(): ln for ln in plot_basin_map(bm).axes[0].get_lines()}
    assert lines["second stable state"].get_linestyle() == "--"


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(param="n"), "param must be one of"),
        (dict(values=[]), "values must be a non-empty"),
        (dict(compressions=[0.0, 0.5]), "compressions must be in"),
        (dict(param="R0", values=[-1.0]), "values for R0 must be > 0"),
        (dict(param2="delta0", values2=[0.5]), "param2 must differ"),
        (dict(param="omega2", values=[0.3], model="axial"), "model 'axial' cannot take"),
        (dict(kick=Kick(omega=(0.3, 0.0, 0.0)), model="axial"), "model 'axial' cannot take"),
        (dict(num_modules=0), "num_modules must be an integer >= 1"),
        (dict(damping_scale=-1.0), "damping_scale must be >= 0"),
        (dict(values=[55.0]), "values is in radians, and 55 rad is beyond pi"),
        (dict(compressions=[0.5, 2.5]), r"compressions must be in \(0, 2\]"),
    ],
)
def test_validation_names_the_parameter(kwargs, match):
    args = dict(param="delta0", values=VALUES, compressions=COMPS)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        basins.basin_map(args.pop("param"), args.pop("values"), args.pop("compressions"),
                         **args)


@pytest.mark.parametrize(
    "build, match",
    [
        (lambda: Integrator(solver="kvaerno5"), r"Integrator.solver must be one of \('tsit5'"),
        (lambda: Integrator(rtol=2.0), r"Integrator.rtol must be in \(0, 1\), got 2"),
        (lambda: Integrator(atol=0.0), r"Integrator.atol must be in \(0, 1\), got 0"),
        (lambda: Integrator(t1=-1.0), "Integrator.t1 must be > 0"),
        (lambda: Integrator(t1=100.0, t_max=50.0),
         r"Integrator.t_max must be >= 100 \(at least t1\), got 50"),
        (lambda: Integrator(max_steps=0), r"Integrator.max_steps must be an integer >= 1"),
        (lambda: Integrator(max_steps=2**31), r"Integrator.max_steps must be an integer in"),
        (lambda: Contact(stiffness=-1.0), "Contact.stiffness must be >= 0"),
        (lambda: Contact(thickness=0.0), r"Contact.thickness must be in \(0, 1\)"),
        (lambda: Contact(thickness=1.0), r"Contact.thickness must be in \(0, 1\)"),
        (lambda: Kick(omega=(0.0, 0.3)), r"Kick.omega must be 3 finite numbers"),
        (lambda: Kick(velocity=(0.0, 0.0, np.nan)), r"Kick.velocity must be finite"),
        (lambda: Pool(chunk_size=0), "Pool.chunk_size must be an integer >= 1"),
        (lambda: Pool(lanes=0), "Pool.lanes must be None or a positive integer"),
        (lambda: Pool(strategy="quartering"), "Pool.strategy must be one of"),
        (lambda: Pool(partition="pmap"), "Pool.partition must be one of"),
        (lambda: Storage(out_dir=3), "Storage.out_dir must be None or a path"),
        (lambda: Storage(progress="yes"), "Storage.progress must be a bool or a callable"),
    ],
)
def test_option_groups_name_the_field_and_its_range(build, match):
    with pytest.raises(ValueError, match=match):
        build()


def test_option_groups_are_checked_by_type():
    with pytest.raises(TypeError, match="Pool.refill_every must be an integer >= 1, got 1.5"):
        Pool(refill_every=1.5)
    with pytest.raises(TypeError, match="integrator must be an Integrator, got"):
        basins.basin_map("delta0", VALUES, COMPS, integrator=dict(t1=600.0))
    with pytest.raises(TypeError, match="unexpected keyword argument 'tolerance'"):
        basins.basin_map("delta0", VALUES, COMPS, tolerance=1e-6)


def test_flat_keywords_are_deprecated_and_give_the_same_map(bm):
    """The previous release's flat keywords: each warns with its group and field, and the map
    is the grouped call's, bit for bit."""
    with pytest.warns(DeprecationWarning) as seen:
        old = basins.basin_map("delta0", VALUES, COMPS, t1=600.0, rtol=1e-6, atol=1e-8,
                               lanes=8, partition="none", chunk_size=24)
    text = {str(w.message) for w in seen}
    for old_kw, new in (("t1", "integrator=Integrator(t1=...)"),
                        ("lanes", "pool=Pool(lanes=...)"),
                        ("chunk_size", "pool=Pool(chunk_size=...)")):
        assert f"basin_map({old_kw}=...) is deprecated and will be removed in the next " \
               f"release: use {new}" in text
    for name in _ARRAY_FIELDS:
        a, b = np.asarray(getattr(old, name)), np.asarray(getattr(bm, name))
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
    assert (old.t_max, old.contact_stiffness, old.kick_omega) == (
        bm.t_max, bm.contact_stiffness, bm.kick_omega)


def test_flat_keywords_map_onto_their_groups():
    from kresling_jax.basins._options import _with_flat

    groups = dict(kick=Kick(), contact=None, integrator=Integrator(t1=50.0), pool="single",
                  storage=Storage())
    with pytest.warns(DeprecationWarning, match=r"basin_map\(pool='single'\) is deprecated"):
        got = _with_flat("basin_map", groups, dict(
            kick_omega=(0.0, 0.0, 0.5), thickness=0.05, rtol=1e-5, refill_every=4,
            out_dir="x", progress=True))
    assert got["kick"] == Kick(omega=(0.0, 0.0, 0.5))
    # Contact off as before (k_c = 0) with the flat thickness; the given Integrator kept.
    assert got["contact"] == Contact(stiffness=0.0, thickness=0.05)
    assert got["integrator"] == Integrator(t1=50.0, rtol=1e-5)
    assert got["pool"] == Pool(strategy="single", refill_every=4)
    assert got["storage"] == Storage("x", progress=True)
    with pytest.warns(DeprecationWarning, match="use CELL_STATUS_NAMES.index"):
        assert basins.UNDECIDED == 1 and basins.CELL_STATUS_NAMES[basins.UNDECIDED] == \
            "undecided_by_t_max"
    with pytest.warns(DeprecationWarning, match="use CELL_STATUS_NAMES"):
        assert basins.CELL_STATUS == basins.CELL_STATUS_NAMES


def test_cell_status_codes_are_the_pools():
    """A cell's int8 status is its `CellStatus` member's position in `CELL_STATUS_NAMES`, and
    the lane pool's result codes are those positions."""
    from kresling_jax._types import member_names
    from kresling_jax.basins import _lanes
    from kresling_jax.basins._result import _LANE_STATUS

    for k, name in enumerate(basins.CELL_STATUS_NAMES):
        assert member_names(basins.CellStatus, basins.CELL_STATUS_NAMES,
                            getattr(basins.CellStatus, name)) == name
    assert _LANE_STATUS == {_lanes.EVENT: "decided", _lanes.HORIZON: "undecided_by_t_max",
                            _lanes.MAX_STEPS: "max_steps", _lanes.NONFINITE: "nonfinite",
                            _lanes.SKIPPED: "statics_failed"}
    for code, name in _LANE_STATUS.items():
        assert basins.CELL_STATUS_NAMES[code] == name


def test_pool_strategies_give_bit_identical_maps(bm):
    # 16 lanes: the halving pool has two widths (16, 8), the single one a width of 16. Every
    # lane integrates its own cell: the same bits. (The module's map, compiled for 8 lanes,
    # has the same labels and steps; its floats differ in the last bits, another program.)
    from kresling_jax.basins import _lanes

    assert _lanes._pool_widths(16) == [16, 8] and _lanes._pool_widths(16, "single") == [16]
    halving, single = (basins.basin_map("delta0", VALUES, COMPS, integrator=INTEGRATOR,
                                        pool=Pool(lanes=16, partition="none", strategy=s))
                       for s in ("halving", "single"))
    assert np.all(halving.decided) and len(np.unique(halving.labels)) == 2
    for name in ("labels", "status", "inverted", "final_states", "t_final", "energy_final",
                 "num_steps", "num_rejected_steps"):
        a, b, c = (np.asarray(getattr(m, name)) for m in (halving, single, bm))
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
        if a.dtype.kind == "f":
            np.testing.assert_allclose(a, c, rtol=1e-6, atol=1e-8, err_msg=name)
        else:
            np.testing.assert_array_equal(a, c, err_msg=name)


CELL_FIELDS = ("labels", "status", "inverted", "final_states", "t_final", "energy_final",
               "num_steps", "num_rejected_steps")
DESIGN_FIELDS = ("region", "saddle_height", "other_height", "barrier", "other_energy",
                 "ok_statics")


def test_cells_of_design_rows_are_the_map(bm, tmp_path):
    """`basin_cells` on the map's design rows (one per design, a design index per cell) is the
    map bit for bit; on one row per cell in another order (as sampled designs come) every cell
    gets its own label, status and steps, and a rerun reads its chunks back."""
    designs = basins.design_rows(len(VALUES), np.float64, delta0=VALUES)
    index, comps = np.repeat(np.arange(len(VALUES)), len(COMPS)), np.tile(COMPS, len(VALUES))
    cells = basins.basin_cells(designs, comps, design_index=index, integrator=INTEGRATOR,
                               pool=_pool(24))
    assert cells.model == "axial" and cells.num_cells == 24 and cells.cells_computed == 24
    for name in CELL_FIELDS:
        a = np.asarray(getattr(cells, name))
        b = np.asarray(getattr(bm, name)).reshape(a.shape)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
    for name in DESIGN_FIELDS:
        np.testing.assert_array_equal(getattr(cells, name), np.ravel(getattr(bm, name)))

    perm = np.random.default_rng(0).permutation(24)
    run = functools.partial(basins.basin_cells, designs[index][perm], comps[perm],
                            integrator=INTEGRATOR, pool=_pool(8), storage=Storage(tmp_path))
    shuffled = run()
    for name in ("labels", "status", "inverted", "num_steps", "num_rejected_steps"):
        np.testing.assert_array_equal(getattr(shuffled, name), getattr(cells, name)[perm])
    np.testing.assert_allclose(shuffled.final_states, cells.final_states[perm], rtol=1e-12,
                               atol=1e-14)
    np.testing.assert_array_equal(shuffled.barrier, cells.barrier[index][perm])
    again = run()
    assert again.cells_computed == 0 and len(list(tmp_path.glob("chunk_*.npz"))) == 3
    np.testing.assert_array_equal(again.final_states, shuffled.final_states)
    assert not (tmp_path / "basin.npz").exists()
    with pytest.raises(ValueError, match="different map"):  # another map's chunks
        basins.basin_cells(designs[index], comps, integrator=INTEGRATOR, pool=_pool(8),
                           storage=Storage(tmp_path))


def test_design_rows_fill_from_the_base_design():
    base = kj.module(R0=1.1, delta0=math.radians(52.0), r_k=1.2, r_c=0.5)
    rows = basins.design_rows(3, np.float64, base=base, delta0=[0.8, 0.9, 1.0], damping=0.5)
    np.testing.assert_array_equal(rows, [[1.1, d, 1.2, 0.5, 0.5, 0.0] for d in (0.8, 0.9, 1.0)])
    default = basins.design_rows(1, np.float32)
    assert default.dtype == np.float32 and default[0, 4] == 1.0 and default[0, 0] == np.float32(
        0.917)
    with pytest.raises(ValueError, match="design_rows takes the columns"):
        basins.design_rows(1, np.float64, chirality=1)


@pytest.mark.parametrize(
    "designs, comps, index, match",
    [
        (np.ones((2, 5)), [0.5, 0.5], None, r"designs must be design rows \(D, 6\)"),
        (basins.design_rows(2, np.float64, R0=[1.0, -1.0]), [0.5, 0.5], None,
         "designs column R0 must be > 0"),
        (basins.design_rows(2, np.float64), [0.5, 0.5, 0.5], None,
         "designs .2 rows. and compressions .3. must have one row per cell"),
        (basins.design_rows(2, np.float64), [0.5, 2.5], None,
         r"compressions must be in \(0, 2\]"),
        (basins.design_rows(1, np.float64, delta0=2.4), [0.5], None,
         r"designs column delta0 must be in \[0, 2.35619\) rad"),
        (basins.design_rows(2, np.float64), [0.5], [2],
         r"design_index must be 1 integers in \[0, 2\)"),
    ],
)
def test_basin_cells_checks_its_rows(designs, comps, index, match):
    with pytest.raises(ValueError, match=match):
        basins.basin_cells(designs, comps, design_index=index)
