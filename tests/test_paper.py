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
    # The paper gives 49° three times and 49.5° once; ours agrees with 49° and quotes both.
    row = rows["boundary_II_III"]
    assert row.verdict == "agrees" and "49.5°" in row.reason and "49°" in row.reason
    assert "h2 = 0" in row.ours
    # The R0 study's regions: the paper's 1.02 and 1.42 against ours (h2 = 0 in closed form
    # for III/II, the flat state's stiffness for II/I).
    r0 = rows["R0_regions"]
    assert r0.verdict == "differs" and "1.02" in r0.claim.paper and "1.42" in r0.claim.paper
    phi2 = math.pi - math.pi / 4 - math.radians(53.0)
    r32 = 1.0 / math.sqrt(2.0 * (math.cos(math.radians(53.0)) - math.cos(phi2)))
    assert f"{r32:.3f}" in r0.ours
    b12, _ = paper._boundary(st["d_bounds"], 1, 2)
    assert abs(math.degrees(b12) - 24.0) < 0.5 and rows["boundary_I_II"].verdict == "agrees"
    # Zero axial stiffness of the stress-free state where the branches merge.
    assert st["axial_merge"] < 1e-3 * st["axial_ref"]
    assert rows["merger"].verdict == "agrees"
    assert rows["delta0_sweep"].verdict == "agrees"


def _fake_entry(outcome, heights=None, tilt=0.0, rate=0.1):
    ts = np.linspace(0.0, 200.0, 201)
    h = np.ones((201, 4)) if heights is None else np.asarray(heights)
    euler = np.zeros((201, 4, 3))
    euler[:, -1, 1] = tilt * np.exp(-rate * ts) * np.cos(ts)
    sol = SimpleNamespace(module_heights=h, ts=ts, euler=euler)
    return dict(outcome=tuple(outcome), decided_at=50.0, run=SimpleNamespace(solution=sol))


def test_dynamic_rows_follow_the_counts_and_cover_every_claim(paper):
    dep, oth = "deployed", "other"
    snap = np.ones((201, 4))
    snap[:5, 0] = [0.2, 0.9, 1.0, 0.6, 0.3]  # module 1 rises past the saddle and falls back
    snap[5:, 0] = 0.3
    rise = np.minimum(1.0, 0.3 + np.linspace(0.0, 200.0, 201)[:, None] * [0.1, 0.3, 0.05, 0.2])
    dyn = {name: _fake_entry([dep] * 4, rise) for name in paper.DYNAMIC_SCENES}
    dyn["fig10b"] = _fake_entry([dep, dep, oth, dep])
    dyn["fig10c"] = _fake_entry([oth, dep, dep, dep], snap)
    dyn["fig12b"] = _fake_entry([oth, dep, dep, dep], tilt=0.2, rate=0.02)
    dyn["fig12a"] = _fake_entry([dep] * 4, tilt=0.1, rate=0.2)
    dyn["fig12c"] = _fake_entry([dep] * 4, tilt=0.15, rate=0.05)
    conv = {"closest": {"conventions": {"damping_rule": "upright"},
                        "deployed": {"fig12b": 1}, "matches": 5}}
    rows = {r.claim.key: r for r in paper.dynamics_rows(dyn, conv, saddle55=0.79)}
    assert rows["fig10a"].verdict == "agrees" and rows["fig10b"].verdict == "agrees"
    assert rows["fig10c"].verdict == "agrees" and "module 1 snaps back" in rows["fig10c"].ours
    assert rows["fig12a"].verdict == "agrees"
    assert rows["fig12b"].verdict == "differs" and rows["fig12b"].convention.startswith("1 of 4")
    assert rows["fig12c"].verdict == "differs"  # all four deploy, the paper says not all
    # Fig. 9: deployed at different times, not in order along the chain, no overshoot here.
    assert rows["fig9_order"].verdict == "agrees"
    # Fig. 10c: module 1 falls back (t = 3) after all four stood above the saddle (t = 1).
    assert rows["fig10c_after"].verdict == "agrees"
    # §4.2: 12a's tilt is the smallest and decays fastest (rates 0.2 against 0.02 and 0.05).
    assert rows["offaxis_decay"].verdict == "agrees"
    dyn["fig12a"] = _fake_entry([dep] * 4, tilt=0.3, rate=0.2)
    again = {r.claim.key: r for r in paper.dynamics_rows(dyn, conv, saddle55=0.79)}
    assert again["offaxis_decay"].verdict == "differs"  # now 12a's tilt is the largest
    # One table row per claim, in the claims' order, with the convention column.
    all_rows = [paper.Row(c, "x", "qualitative") for c in paper.CLAIMS
                if c.key not in rows] + list(rows.values())
    assert len(all_rows) == len(paper.CLAIMS)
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


def _committed_rows():
    text = (ROOT / "docs" / "paper.md").read_text(encoding="utf-8")
    head = next(line for line in text.splitlines() if line.startswith("| figure |"))
    cols = [c.strip() for c in head.strip("|").split("|")]
    rows = []
    for line in text.splitlines():
        if line.startswith("| Fig"):
            cells = [c.strip() for c in line.replace("\\|", "¦").strip("|").split("|")]
            rows.append(dict(zip(cols, cells)))
    return text, rows


def test_committed_table_reads_the_paper():
    """docs/paper.md as committed: the R0 regions with the paper's numbers and ours, both of
    the paper's II/III values, its figure numbers, the Fig. 11 grid, and a reason of its own
    for every row that differs (no two alike, each with a number)."""
    text, rows = _committed_rows()
    r0 = [r for r in rows if r["claim"].startswith("regions over R0")]
    assert len(r0) == 1 and r0[0]["figure"] == "Fig. 8" and r0[0]["verdict"] == "**differs**"
    assert "1.02" in r0[0]["paper (as reported)"] and "1.42" in r0[0]["paper (as reported)"]
    assert "1.040" in r0[0]["ours"] and "1.485" in r0[0]["ours"]
    ii = next(r for r in rows if r["claim"].startswith("boundary of regions II/III"))
    assert "49.5°" in ii["reason"] and "three times" in ii["paper (as reported)"]
    curves = next(r for r in rows if r["claim"].startswith("energy curves"))
    assert curves["figure"] == "Fig. 7"
    assert "- Fig. 7: energy curves" in text and "- Fig. 8: energy along the path over R0" in text
    for k in range(5, 14):
        assert (ROOT / "docs" / "paper" / f"fig{k}.png").is_file()
    grid = next(r for r in rows if r["claim"].startswith("grid steps"))
    assert grid["ours"].startswith("0.02° in δ0") and "0.01 in R0" in grid["ours"]
    assert grid["verdict"] == "**agrees**"
    differs = [r for r in rows if r["verdict"] == "**differs**"]
    reasons = [r["reason"] for r in differs]
    assert differs and len(set(reasons)) == len(reasons)
    assert all(any(ch.isdigit() for ch in reason) for reason in reasons)
