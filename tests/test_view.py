"""A run's 3D view and FOLD file: ``kresling run --html --fold``, ``kresling view RUN_DIR``, the
FOLD frames against the truss nodes, and the HTML page opened in headless Chromium (no script
error, no network request, a picture that is not blank, the slider's frames wired to the plot).

One short run (scene single55) serves every test of the file."""

import json
import os
import shutil

import numpy as np
import pytest

from kresling_jax import exchange, plotting
from kresling_jax.cli import main
from kresling_jax.energy import node_positions
from kresling_jax.plotting._view import frame_indices, view_spec
from kresling_jax.rotations import euler_to_matrix

# The arguments of tests/test_scenes.py's run, so that its compiled programs serve this one.
RUN = ["run", "single55", "--t1", "20", "--no-until-decided", "--rtol", "1e-6", "--atol", "1e-8",
       "--json"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("view") / "run"
    assert main([*RUN, "--out", str(out), "--html", "--fold"]) == 0
    return out


@pytest.fixture(scope="module")
def saved(run_dir):
    return exchange.read_run(run_dir)


def test_run_writes_a_self_contained_view_and_a_fold_file(run_dir, saved):
    page = (run_dir / "trajectory.html").read_text(encoding="utf-8")
    # plotly.js inline (megabytes), no script loaded from elsewhere
    assert len(page) > 2e6 and "<script src=" not in page
    assert f"200 of {len(saved.ts)} saved times" in page
    fold = json.loads((run_dir / "trajectory.fold").read_text(encoding="utf-8"))
    assert fold["file_spec"] == exchange.FOLD_SPEC and "animation" in fold["file_classes"]
    assert 1 + len(fold["file_frames"]) == len(saved.ts)


def test_fold_frames_are_the_truss_nodes_at_every_saved_time(run_dir, saved):
    frames = exchange.read_fold(run_dir / "trajectory.fold")
    ch = saved.chain
    T, n = len(saved.ts), ch.n
    assert frames.coords.shape == (T, (ch.num_modules + 1) * n, 3)
    np.testing.assert_array_equal(frames.times, saved.ts)  # JSON keeps every digit
    # Independently of the exporter: the axial state's Euler angles, the energy's node formula.
    R = np.asarray(euler_to_matrix(saved.euler))
    p = np.concatenate([np.zeros((T, 1, 3)), saved.positions], axis=1)
    R = np.concatenate([np.broadcast_to(np.eye(3), (T, 1, 3, 3)), R], axis=1)
    for k in (0, T // 2, T - 1):
        nodes = np.asarray(node_positions(ch, p[k], R[k])).reshape(-1, 3)
        np.testing.assert_allclose(frames.coords[k], nodes, rtol=0, atol=1e-12)
    # Each truss edge's strain is its length in the file over its rest length, less 1.
    trusses = np.arange((ch.num_modules + 1) * n, len(frames.edges))
    u, v = frames.edges[trusses].T
    length = np.linalg.norm(frames.coords[:, v] - frames.coords[:, u], axis=-1)
    a0, b0 = (np.asarray(x) for x in ch.rest_lengths)
    rest = np.concatenate([np.repeat(a0, n), np.repeat(b0, n)])
    np.testing.assert_allclose(frames.strains[:, trusses], length / rest - 1, atol=1e-12)
    assert np.all(frames.strains[:, :trusses[0]] == 0)  # panel edges are rigid
    # Reading back gives the numbers written, to the last digit.
    doc = exchange.trajectory_fold(saved, ch)
    np.testing.assert_array_equal(frames.coords[-1], doc["file_frames"][-1]["vertices_coords"])
    np.testing.assert_array_equal(frames.fold_angles[0], doc["edges_foldAngle"])


@pytest.mark.smoke
def test_kresling_view_rewrites_the_page_from_the_run_directory(run_dir, saved, tmp_path,
                                                                capsys):
    out = tmp_path / "small.html"
    assert main(["view", str(run_dir), "--out", str(out), "--max-frames", "12", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["frames"] == 12 and report["saved_times"] == len(saved.ts)
    assert out.stat().st_size == report["html_bytes"] and "12 of 601 saved times" in (
        out.read_text(encoding="utf-8"))
    assert main(["view", str(tmp_path / "nothing")]) == 2
    assert "no trajectory.npz" in capsys.readouterr().err
    assert main(["view", str(run_dir), "--max-frames", "1"]) == 2


def test_view_frames_follow_the_trajectory(saved):
    spec = view_spec(saved, saved.chain, max_frames=7)
    idx = frame_indices(len(saved.ts), 7)
    assert idx[0] == 0 and idx[-1] == len(saved.ts) - 1 and len(spec["frames"]) == len(idx)
    N = saved.chain.num_modules
    for frame, k in zip(spec["frames"], idx):
        height_marker, energy_marker = frame["data"][3], frame["data"][4]
        assert frame["traces"] == [0, 1, 2, 3 + N, 5 + N]
        assert energy_marker["x"] == [saved.ts[k]] and energy_marker["y"] == [saved.energy[k]]
        np.testing.assert_array_equal(height_marker["y"], saved.module_heights[k])
        # the top panel's nodes sit at the module's height (axial model: panels stay level)
        np.testing.assert_allclose(frame["data"][0]["z"][-saved.chain.n:],
                                   saved.positions[k, -1, 2], atol=1e-5)
    energy = spec["data"][4 + N]  # the curve: every saved time, to 7 significant digits
    t = energy["x0"] + energy["dx"] * np.arange(len(energy["y"]))
    np.testing.assert_allclose(t, saved.ts, rtol=0, atol=1e-12)
    np.testing.assert_allclose(energy["y"], saved.energy, rtol=1e-6)
    fig = plotting.view_figure(saved, saved.chain, max_frames=3)  # plotly checks every property
    assert len(fig.frames) == 3
    with pytest.raises(ValueError, match="max_frames"):
        frame_indices(10, 1)


def _chromium():
    for name in (os.environ.get("KRESLING_CHROMIUM"), "chromium", "chromium-browser"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


CHROMIUM = _chromium()
# The machine's rules for a headless Chromium; Playwright gives it a new empty profile.
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync"]


def _coloured(shot, box):
    """Pixels of a screenshot box (fractions of the width and height) by colour: strongly red or
    blue (strained trusses) and the panels' tan."""
    h, w = shot.shape[:2]
    x0, x1, y0, y1 = box
    rgb = shot[int(y0 * h):int(y1 * h), int(x0 * w):int(x1 * w), :3].astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return int(np.sum(np.abs(r - b) > 90)), int(np.sum((r > b + 25) & (g > b + 15) & (r < 245)))


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium binary found (chromium or "
                    "chromium-browser on PATH, or KRESLING_CHROMIUM): `apt-get install -y "
                    "chromium` (.ci/run installs it)")
def test_view_opens_offline_in_headless_chromium(run_dir, saved, tmp_path):
    from PIL import Image
    from playwright.sync_api import sync_playwright

    page_path = run_dir / "trajectory.html"
    problems, requests = [], []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1200, "height": 700})
            page.on("pageerror", lambda err: problems.append(f"page error: {err}"))
            page.on("console", lambda m: problems.append(f"console {m.type}: {m.text}") if (
                m.type == "error" or m.text.startswith("WARN:")) else None)

            def route(r):  # nothing leaves the machine, and every request is counted
                requests.append(r.request.url)
                return r.continue_() if r.request.url.startswith("file:") else r.abort()

            page.route("**/*", route)
            # A 5 MB page of script on a busy 2-core machine: allow minutes.
            page.goto(page_path.as_uri(), wait_until="load", timeout=240_000)
            page.wait_for_function("() => { const gd = document.querySelector("
                                   "'.plotly-graph-div'); return gd && gd._fullLayout && "
                                   "gd.querySelector('canvas'); }", timeout=120_000)
            page.wait_for_timeout(500)
            first = np.asarray(Image.open(_shot(page, tmp_path / "first.png")))
            moved = page.evaluate("""async (n) => {
                const gd = document.querySelector('.plotly-graph-div');
                const names = gd._transitionData._frames.map(f => f.name);
                await Plotly.animate(gd, [names[names.length - 1]], {mode: 'immediate',
                    frame: {duration: 0, redraw: true}, transition: {duration: 0}});
                const e = gd.data[gd.data.length - 1];
                return {frames: names.length, t: e.x[0], energy: e.y[0],
                        top: Array.from(gd.data[0].z).slice(-n)};
            }""", saved.chain.n)
        finally:
            browser.close()
    assert not problems, problems
    assert requests and all(u.startswith("file:") for u in requests), requests
    assert first.std() > 20  # not a blank page
    trusses, panels = _coloured(first, (0.12, 0.58, 0.15, 0.85))  # the 3D scene, not the bar
    assert trusses > 100 and panels > 1000, (trusses, panels)
    assert moved["frames"] == 200
    assert moved["t"] == saved.ts[-1] and moved["energy"] == saved.energy[-1]
    np.testing.assert_allclose(moved["top"], saved.positions[-1, -1, 2], atol=1e-5)


def _shot(page, path):
    page.screenshot(path=str(path))
    return path
