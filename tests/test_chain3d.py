"""3D drawings of a chain (`kresling_jax.plotting._chain3d`): artists, strain colours,
snapshot strips, GIF animation and ``kresling run --animate``."""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

import kresling_jax as kj
from kresling_jax import plotting
from kresling_jax.cli import build_parser, main
from kresling_jax.dynamics import axial_to_full
from kresling_jax.plotting._chain3d import STRAIN_CMAP


def _chain(N=2, delta0=55.0):
    return kj.chain(kj.module(delta0=math.radians(delta0)), num_modules=N)


def _rest_axial(ch):
    h, tw = kj.stress_free_pose(ch)
    z = jnp.zeros_like(h[1:])
    return jnp.stack([h[1:], tw[1:], z, z], -1)


@pytest.fixture(scope="module")
def runs():
    """A 1-module release (axial and full model), 3 saved times."""
    ch = _chain(1)
    y0 = _rest_axial(ch).at[:, 0].set(0.6)
    ts = jnp.linspace(0.0, 2.0, 3)
    out = {}
    for model in ("axial", "full"):
        y = y0 if model == "axial" else axial_to_full(y0)
        out[model] = kj.simulate(ch, y, 2.0, model=model, ts=ts, rtol=1e-6, atol=1e-8)
    return ch, out


def test_draw_chain_counts_polygons_and_lines():
    ch = _chain(3)
    fig = Figure()
    ax = fig.add_subplot(projection="3d")
    art = plotting.draw_chain(ax, ch, _rest_axial(ch), colorbar=True)
    fig.draw_without_rendering()  # 3D collections project their paths at draw time
    assert len(art.panels.get_paths()) == ch.num_modules + 1
    assert len(art.trusses.get_segments()) == 2 * ch.n * ch.num_modules
    assert art.strains.shape == (2 * ch.n * ch.num_modules,)
    assert len(fig.axes) == 2  # the 3D axes and the colorbar


@pytest.mark.parametrize("form", ["axial", "full", "coords", "poses", "free_poses"])
def test_strain_is_zero_and_colour_centred_at_stress_free_state(form):
    ch = _chain(2)
    ya = _rest_axial(ch)
    z = jnp.zeros_like(ya[:, 0])
    coords = jnp.stack([z, z, ya[:, 0], ya[:, 1], z, z], -1)
    if form == "axial":
        pose = ya
    elif form == "full":
        pose = axial_to_full(ya)
    elif form == "coords":
        pose = coords
    else:
        p, R = plotting.chain_poses(ch, coords)
        pose = (p, R) if form == "poses" else (p[1:], R[1:])
    fig = Figure()
    ax = fig.add_subplot(projection="3d")
    art = plotting.draw_chain(ax, ch, pose, strain_limit=0.1)
    np.testing.assert_allclose(art.strains, 0.0, atol=1e-12)
    centre = np.asarray(STRAIN_CMAP(0.5))
    np.testing.assert_allclose(art.trusses.get_colors(), np.tile(centre, (len(art.strains), 1)),
                               atol=1e-6)


def test_strain_sign_under_compression():
    ch = _chain(1)
    ya = _rest_axial(ch).at[0, 0].set(0.5)  # compressed at the stress-free twist
    s = plotting.truss_strains(ch, ya)
    assert np.all(s < 0)
    a0, _ = ch.rest_lengths
    La = math.sqrt(0.25 + 2 * float(ch.R0) ** 2 * (1 - math.cos(float(ch.delta0[0]))))
    np.testing.assert_allclose(s[: ch.n], La / float(a0[0]) - 1.0, rtol=1e-12)


def test_bad_pose_shape_is_a_clear_error():
    ch = _chain(2)
    with pytest.raises(ValueError, match="state must have shape"):
        plotting.chain_poses(ch, np.zeros((2, 5)))


@pytest.mark.parametrize("model", ["axial", "full"])
def test_snapshots_and_gif(runs, model, tmp_path):
    ch, sols = runs
    sol = sols[model]
    fig = plotting.plot_snapshots(sol, ch, [0.0, 1.0, 2.0], title=model)
    assert len([a for a in fig.axes if a.name == "3d"]) == 3
    fig.savefig(tmp_path / "snap.png", dpi=40)
    path = plotting.animate(sol, ch, tmp_path / "a.gif", fps=5, dpi=30, figsize=(2, 2))
    with Image.open(path) as im:
        assert im.format == "GIF"
        assert im.n_frames == 3
    assert not list(tmp_path.glob(".*partial*"))
    if model == "axial":
        path = plotting.animate(sol, ch, tmp_path / "b.gif", dpi=30, figsize=(2, 2), t_max=1.0)
        with Image.open(path) as im:
            assert im.n_frames == 2  # t = 0 and t = 1 only


def test_animate_rejects_bad_arguments(runs, tmp_path):
    ch, sols = runs
    with pytest.raises(ValueError, match="every"):
        plotting.animate(sols["axial"], ch, tmp_path / "a.gif", every=0)
    with pytest.raises(ValueError, match="writer"):
        plotting.animate(sols["axial"], ch, tmp_path / "a.gif", writer="nope")


def test_plot_chain_returns_figure():
    ch = _chain(1)
    fig = plotting.plot_chain(ch, _rest_axial(ch), title="rest")
    assert isinstance(fig, Figure)


def test_cli_run_animate_writes_gif(tmp_path, capsys):
    toml = tmp_path / "tiny.toml"
    toml.write_text("modules = 1\ndelta0_deg = 55.0\ncompression = 0.5\nt1 = 2.0\n"
                    "num_saves = 3\n")
    out_dir = tmp_path / "run"
    code = main(["run", str(toml), "--out", str(out_dir), "--json", "--animate",
                 "--frame-size", "200x180", "--rtol", "1e-6", "--atol", "1e-8"])
    assert code == 0
    captured = capsys.readouterr()
    json.loads(captured.out)
    with Image.open(out_dir / "animation.gif") as im:
        assert im.format == "GIF" and im.n_frames == 3 and im.size == (200, 180)
    # Progress on stderr (not a terminal here: a line per tenth of the frames, each of 3).
    frames = [ln for ln in captured.err.splitlines() if "animation frame" in ln]
    assert frames == [f"kresling run: animation frame {k}/3" for k in (1, 2, 3)]
    # --json without --out writes no file, so there is nowhere to put the animation.
    assert main(["run", str(toml), "--json", "--animate"]) == 2
    assert "--animate writes animation.gif into --out" in capsys.readouterr().err


@pytest.mark.parametrize("text", ["200", "200x", "10x100", "200x5000", "axb"])
def test_cli_frame_size_is_checked_while_parsing(text, capsys):
    with pytest.raises(SystemExit):
        build_parser("run").parse_args(["run", "--animate", "--frame-size", text])
    assert "argument --frame-size: must be WxH" in capsys.readouterr().err
