"""docs/paper.py (the paper-comparison table) and the trajectory figures it and `kresling run`
draw: statics claims against closed forms, the verdict rules of the table, and the panels of
the full-model time-series figure."""

import dataclasses
import importlib.util
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import jax.numpy as jnp
import numpy as np
import pytest

import kresling_jax as kj
from kresling_jax import plotting, scenes, statics

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def paper():
    spec = importlib.util.spec_from_file_location("paper_script", ROOT / "docs" / "paper.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses resolve annotations through sys.modules
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def statics_rows(paper):
    res = dataclasses.replace(paper.QUICK, delta0_num=16, R0_num=16)  # one compiled sweep
    st = paper.statics_results(res)
    return st, {r.claim.key: r for r in paper.statics_rows(st)}


def test_statics_claims_against_closed_forms(paper, statics_rows):
    st, rows = statics_rows
    merger = math.pi / 2 - math.pi / 8
    b34 = [float(v) for v, a, b in zip(st["d_bounds"].value, st["d_bounds"].from_region,
                                       st["d_bounds"].to_region) if int(a) == 3 or int(b) == 4]
    assert b34 and abs(np.mean(b34) - merger) < math.radians(0.02)
    assert rows["boundary_III_IV"].verdict == "agrees"
    # The II/III boundary is where the closed-form second stress-free state reaches p3 = 0.
    b23, _ = paper._boundary(st["d_bounds"], 2, 3)
    _, h2sq = statics.second_stress_free_state(kj.module(delta0=b23))
    assert abs(float(h2sq)) < 1e-3
    assert abs(b23 - st["d_flat"]) < math.radians(0.02)
    assert rows["boundary_II_III"].verdict == "differs" and "h2 = 0" in rows[
        "boundary_II_III"].reason
    b12, _ = paper._boundary(st["d_bounds"], 1, 2)
    assert abs(math.degrees(b12) - 24.0) < 0.5 and rows["boundary_I_II"].verdict == "agrees"
    # Zero axial stiffness of the stress-free state where the branches merge.
    assert st["axial_merge"] < 1e-3 * st["axial_ref"]
    assert rows["merger"].verdict == "agrees"
    assert rows["delta0_sweep"].verdict == "agrees"


def _fake_entry(outcome, heights=None):
    h = np.ones((5, 4)) if heights is None else np.asarray(heights)
    sol = SimpleNamespace(module_heights=h)
    return dict(outcome=tuple(outcome), decided_at=50.0, run=SimpleNamespace(solution=sol))


def test_dynamic_rows_follow_the_counts_and_cover_every_claim(paper):
    dep, oth = "deployed", "other"
    snap = np.ones((5, 4))
    snap[:, 0] = [0.2, 0.9, 1.0, 0.6, 0.3]  # module 1 rises past the saddle and falls back
    dyn = {name: _fake_entry([dep] * 4) for name in paper.DYNAMIC_SCENES}
    dyn["fig10b"] = _fake_entry([dep, dep, oth, dep])
    dyn["fig10c"] = _fake_entry([oth, dep, dep, dep], snap)
    dyn["fig12b"] = _fake_entry([oth, dep, dep, dep])
    conv = {"closest": {"conventions": {"damping_rule": "upright"},
                        "deployed": {"fig12b": 1}, "matches": 5}}
    rows = {r.claim.key: r for r in paper.dynamics_rows(dyn, conv, saddle55=0.79)}
    assert rows["fig10a"].verdict == "agrees" and rows["fig10b"].verdict == "agrees"
    assert rows["fig10c"].verdict == "agrees" and "module 1 snaps back" in rows["fig10c"].ours
    assert rows["fig12a"].verdict == "agrees"
    assert rows["fig12b"].verdict == "differs" and rows["fig12b"].convention.startswith("1 of 4")
    assert rows["fig12c"].verdict == "differs"  # all four deploy, the paper says not all
    # One table row per claim, in the claims' order, with the convention column.
    all_rows = [paper.Row(c, "x", "qualitative") for c in paper.CLAIMS
                if c.key not in rows] + list(rows.values())
    text = paper.table(all_rows, conv)
    body = text.splitlines()[2:]
    assert len(body) == len(paper.CLAIMS) and "closest conventions" in text.splitlines()[0]
    assert "closest conventions" not in paper.table(all_rows, None)


def test_stripe_count(paper):
    labels = np.array([[0, 1, 0, 1, -1, 1], [1, 1, 1, 1, 1, 1], [0, 0, 0, 0, 0, 0]])
    assert paper.stripes(labels) == (3, 2)


def test_full_model_time_series_panels():
    # fig10a's chain with the top panel kicked off-axis, simulated as the README's tour
    # simulates fig10a (same chain, duration and saved times: one compiled program).
    fig10a = scenes.get_scene("fig10a")
    sc = scenes.scene(fig10a.chain, 0.225, kicks=[dict(panel=4, omega=[0.0, 0.2, 0.0])])
    ts = jnp.linspace(0, 50, 101)
    full = kj.simulate(sc.chain, scenes.initial_state(sc, "full"), 50.0, model="full", ts=ts)
    fig = plotting.plot_time_series(full, title="four modules")
    axes = fig.axes
    assert len(axes) == 5
    labels = [ax.get_ylabel() for ax in axes]
    assert "p_3" in labels[0] and "absolute twist" in labels[1] and "gamma" in labels[1]
    assert "p_1" in labels[2] and "p_2" in labels[2] and "tilts" in labels[3]
    assert "panel 4" in labels[2] and "panel 4" in labels[3] and "energy" in labels[4]
    # Every curve: p3 and γ of the four panels, the top panel's p1, p2 and β, α, the energy.
    assert [len(ax.get_lines()) for ax in axes] == [4, 4, 2, 2, 1]
    assert np.ptp(axes[3].get_lines()[0].get_ydata()) > 0.1  # the kick tilts the top panel
    # The twist is cumulative up the chain (no wrap into (-180°, 180°]): at t = 0 panel j sits
    # at the sum of the initial relative twists below it (about 4 × 90° at the top).
    start = [line.get_ydata()[0] for line in axes[1].get_lines()]
    np.testing.assert_allclose(start, np.degrees(np.cumsum(scenes.initial_twists(sc))),
                               atol=1e-6)
    assert start[-1] > 180.0
    for ax in axes:  # legends outside the axes
        leg = ax.get_legend()
        if leg is not None:
            assert leg.get_bbox_to_anchor().x0 >= ax.get_window_extent().x1 - 1

    ya = scenes.initial_state(sc, "axial")
    axial = kj.simulate(sc.chain, ya, 50.0, model="axial", ts=ts)
    fig = plotting.plot_time_series(axial)
    assert len(fig.axes) == 2 and "absolute twist" in fig.axes[1].get_ylabel()
    np.testing.assert_allclose([ln.get_ydata()[0] for ln in fig.axes[1].get_lines()], start,
                               atol=1e-6)
