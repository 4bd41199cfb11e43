"""What a user sees: every figure names the quantity and the nondimensional unit of each axis
(`kresling_jax._format.AXIS_UNITS`), `--json` follows one rule in every command (one JSON
object on stdout, files only into an ``--out`` given), `kresling modal`'s table marks what its
JSON calls unstable, and the library's errors reach the command line in its options' words.

The commands run with the inputs other test files give them (the same shapes, so the same
compiled programs)."""

import contextlib
import io
import json
import math
import re

import jax.numpy as jnp
import numpy as np
import pytest

import kresling_jax as kj
from kresling_jax import _io, plotting
from kresling_jax._format import AXIS_UNITS
from kresling_jax.cli import JSON_HELP, JSON_HELP_NO_FILES, SUMMARIES, build_parser, main
from kresling_jax.dynamics import axial_to_full
from kresling_jax.units import KINDS
from kresling_jax.units import units as physical_units

_UNIT = re.compile(r"\(([^()]+)\)$")


PHYSICAL = {physical for _, physical in KINDS.values()} | {"deg"}


def _has_unit(label: str, units=AXIS_UNITS.values()) -> bool:
    """`label` ends with ``(UNIT)``, UNIT one of `units` (default: the model's units as axes
    write them), and holds no other unit before it."""
    found = _UNIT.search(label.strip())
    if found is None or found.group(1) not in units:
        return False
    rest = label.strip()[:found.start()].rstrip()
    return _UNIT.search(rest) is None or _UNIT.search(rest).group(1) not in (
        set(AXIS_UNITS.values()) | PHYSICAL)


def _number(text: str) -> bool:
    try:
        float(text.replace("\N{MINUS SIGN}", "-"))
    except ValueError:
        return False
    return True


def unlabelled(fig, units=AXIS_UNITS.values()) -> list[str]:
    """The axes of `fig` (``"axes K x: LABEL"``) whose label names none of `units` (`_has_unit`).
    Hidden axes (a tile of rendered figures) are skipped, an x axis shared with a labelled one
    (stacked panels) is labelled, and a colour bar of category names (the basin map's) needs no
    unit."""
    bad = []
    for k, ax in enumerate(fig.axes):
        if not (ax.get_visible() and ax.axison):
            continue
        if ax.get_label() == "<colorbar>":
            label = ax.get_ylabel() or ax.get_xlabel()
            ticks = [t.get_text() for t in ax.get_yticklabels() + ax.get_xticklabels()]
            if any(t and not _number(t) for t in ticks):
                continue  # categories
            if not _has_unit(label, units):
                bad.append(f"axes {k} colour bar: {label!r}")
            continue
        names = ("x", "y", "z") if hasattr(ax, "get_zlabel") else ("x", "y")
        for name in names:
            label = getattr(ax, f"get_{name}label")()
            if name == "x" and not label:
                siblings = ax.get_shared_x_axes().get_siblings(ax)
                label = next((s.get_xlabel() for s in siblings if s.get_xlabel()), "")
            if not _has_unit(label, units):
                bad.append(f"axes {k} {name}: {label!r}")
    return bad


def test_unlabelled_finds_an_axis_without_a_unit():
    from matplotlib.figure import Figure

    fig = Figure()
    ax = fig.subplots()
    ax.set_xlabel("time $t$ ($\\sqrt{m/k_a}$)")
    ax.set_ylabel("|T| (axial, top panel / base)")  # words in parentheses, no unit
    assert unlabelled(fig) == ["axes 0 y: '|T| (axial, top panel / base)'"]
    ax.set_ylabel("energy ($k_a h_0^2$)")
    assert unlabelled(fig) == []
    ax.set_xlabel("time $t$ (s)")
    ax.set_ylabel("energy ($k_a h_0^2$) (mJ)")  # a unit converted twice
    assert unlabelled(fig, PHYSICAL) == ["axes 0 y: 'energy ($k_a h_0^2$) (mJ)'"]


# --------------------------------------------------------------------------------------------
# The figures the command line writes, and the rule of --json
# --------------------------------------------------------------------------------------------

# Per command, arguments that other test files run (test_readable, test_statics, test_modes,
# test_compression, test_response, test_basins): their compiled programs are shared.
COMMANDS = {
    "run": ["run", "single55", "--t1", "5", "--no-until-decided"],
    "stability": ["stability", "--num", "60", "--start", "10", "--stop", "85"],
    "modal": ["modal", "--num", "60", "--start", "10", "--stop", "85"],
    "compress": ["compress", "--start", "1.1", "--stop", "0.2", "--num", "61"],
    "response": ["response", "--damping", "0.05", "--freq-start", "0.17", "--freq-stop", "0.2",
                 "--num", "301"],
    "basin": ["basin", "--param", "delta0", "--start", "50", "--stop", "59", "--num", "3",
              "--compression-start", "0.05", "--compression-stop", "0.95",
              "--compression-num", "8", "--t1", "600", "--partition", "none", "--chunk-size",
              "24", "--lanes", "8"],
}
FIGURES = {"run": {"trajectory.png"}, "stability": {"energy_vs_design.png", "compaction.png"},
           "modal": {"modal.png"}, "compress": {"compress.png"}, "response": {"response.png"},
           "basin": {"basin.png"}}


def _cli(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """Every command once with ``--json --out DIR``: its exit code, the JSON object on stdout,
    the files in DIR and the figures it saved (`kresling_jax._io.save_figure` records them)."""
    figures = {}
    real = _io.save_figure

    def record(path, fig, **kwargs):
        figures.setdefault(current, {})[path.name] = fig
        return real(path, fig, **kwargs)

    done = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_io, "save_figure", record)
        for current, argv in COMMANDS.items():
            out = tmp_path_factory.mktemp(current)
            code, stdout, _ = _cli([*argv, "--json", "--out", str(out)])
            done[current] = dict(code=code, stdout=stdout, out=out,
                                 files={p.name for p in out.iterdir()})
    for name in done:
        done[name]["figures"] = figures.get(name, {})
    return done


@pytest.mark.parametrize("command", list(COMMANDS))
def test_json_with_out_prints_one_object_and_writes_the_files(written, command):
    res = written[command]
    assert res["code"] == 0
    lines = res["stdout"].splitlines()
    assert len(lines) == 1 and isinstance(json.loads(lines[0]), dict)  # nothing else on stdout
    assert FIGURES[command] <= res["files"]
    assert any(f.endswith((".npz", ".json")) for f in res["files"])


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_figure_of_the_command_line_labels_its_axes_with_units(written, command):
    figures = written[command]["figures"]
    assert set(figures) == FIGURES[command]
    for name, fig in figures.items():
        assert unlabelled(fig) == [], name


@pytest.mark.parametrize("command", [c for c in COMMANDS if c != "basin"])
def test_json_without_out_writes_nothing(written, command, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # where a default runs/CMD/TIMESTAMP would go
    code, stdout, _ = _cli([*COMMANDS[command], "--json"])
    assert code == 0 and isinstance(json.loads(stdout), dict)
    assert list(tmp_path.iterdir()) == []
    if command == "run":
        assert json.loads(stdout)["out"] is None
        assert json.loads((written["run"]["out"] / "summary.json").read_text())["out"] == str(
            written["run"]["out"])


@pytest.mark.parametrize("argv", [["scenes", "--json"], ["grad", "--list", "--json"]])
def test_commands_without_files_print_json_and_write_nothing(argv, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, stdout, _ = _cli(argv)
    assert code == 0 and json.loads(stdout)
    assert list(tmp_path.iterdir()) == []


def test_every_json_option_states_the_rule():
    parser = build_parser()
    subs = parser._subparsers._group_actions[0].choices
    assert set(subs) == set(SUMMARIES)
    for name, sub in subs.items():
        options = {o: a for a in sub._actions for o in a.option_strings}
        assert "--json" in options, name
        if name == "view":  # its files (into RUN_DIR, or --out) are what it is for
            assert options["--json"].help.startswith(JSON_HELP_NO_FILES.split(" (")[0])
            continue
        expected = JSON_HELP if "--out" in options else JSON_HELP_NO_FILES
        assert options["--json"].help == expected, name


def test_basin_needs_its_out_with_json_too():
    with pytest.raises(SystemExit) as done, contextlib.redirect_stderr(io.StringIO()) as err:
        build_parser("basin").parse_args([*COMMANDS["basin"], "--json"])
    assert done.value.code == 2 and "--out" in err.getvalue()


def test_modal_table_marks_what_its_json_calls_unstable(written, tmp_path):
    out = tmp_path / "modal"
    code, stdout, _ = _cli([*COMMANDS["modal"], "--out", str(out)])
    assert code == 0
    data = json.loads((out / "modal.json").read_text())
    assert data == json.loads(written["modal"]["stdout"])  # the same object, --json or not
    lines = stdout.splitlines()
    header = next(k for k, ln in enumerate(lines) if ln.endswith("B state"))
    rows = [ln.split() for ln in lines[header + 1:] if not ln.startswith("(showed")]
    assert len(rows) == 30  # 60 designs: one row in two (every one is in modal.json)
    B = data["B"]
    for row in rows:
        i = int(np.argmin(np.abs(np.asarray(data["values"]) - float(row[0]))))
        assert float(row[0]) == pytest.approx(data["values"][i], abs=1e-4)
        expected = ("none" if B["height"][i] is None else
                    "stable" if B["stable"][i] else "unstable")
        assert row[5] == expected, row
        for cell, value in zip(row[1:5], (data["A"]["axial"][i], data["A"]["off_axis"][i],
                                          B["axial"][i], B["off_axis"][i])):
            assert (cell == "-") == (value is None)
    states = [r[5] for r in rows]
    # Region II's flat state is stable along the path, unstable to tilting: a frequency in the
    # table, B.stable false in the JSON.
    assert {"none", "stable", "unstable"} == set(states)
    assert all(r[3] != "-" for r in rows if r[5] == "unstable")


# --------------------------------------------------------------------------------------------
# Every figure function of kresling_jax.plotting
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def runs():
    """A one-module release, axial and full model, 3 saved times (as tests/test_chain3d.py)."""
    ch = kj.chain(kj.module(delta0=math.radians(55.0)), num_modules=1)
    h, tw = kj.stress_free_pose(ch)
    z = jnp.zeros_like(h[1:])
    y0 = jnp.stack([h[1:], tw[1:], z, z], -1).at[:, 0].set(0.6)
    ts = jnp.linspace(0.0, 2.0, 3)
    sols = {model: kj.simulate(ch, y0 if model == "axial" else axial_to_full(y0), 2.0,
                               model=model, ts=ts, rtol=1e-6, atol=1e-8)
            for model in ("axial", "full")}
    return ch, y0, sols


def _statics_figures():
    mod = kj.module()
    heights, twists = jnp.linspace(0.0, 1.5, 7), jnp.linspace(-math.pi, math.pi, 9)
    return {"landscape": plotting.plot_landscape(mod, heights, twists),
            "strains": plotting.plot_strains(kj.energy_path(mod, heights)),
            "energy_curves": plotting.plot_energy_curves([mod], heights=heights)}


def test_every_plotting_function_labels_its_axes_with_units(runs, written):
    ch, y0, sols = runs
    figures = _statics_figures()
    figures.update(
        time_series_full=plotting.plot_time_series(sols["full"]),
        deployment=plotting.plot_deployment([sols["axial"], sols["full"]], ["axial", "full"]),
        panel_motion=plotting.plot_panel_motion([sols["full"]], ["full"]),
        snapshots=plotting.plot_snapshots(sols["axial"], ch, [0.0, 1.0, 2.0]),
        chain=plotting.plot_chain(ch, y0))
    modal = json.loads(written["modal"]["stdout"])

    def freqs(branch):
        return np.array([[np.nan if v is None else v for v in modal[branch][kind]]
                         for kind in ("axial", "off_axis")], float).T

    figures["modal_branches"] = plotting.plot_modal_branches(modal["values"], freqs("A"),
                                                             freqs("B"))
    for name, fig in figures.items():
        assert unlabelled(fig) == [], name
    # In physical units: each axis says its unit once (the nondimensional one replaced).
    u = physical_units(length_mm=50.0, stiffness_N_per_m=200.0, mass_g=5.0)
    fig = plotting.plot_time_series(sols["full"], units=u)
    assert unlabelled(fig, PHYSICAL) == []
    assert [ax.get_ylabel().rsplit("(", 1)[1] for ax in fig.axes] == [
        "mm)", "deg)", "mm)", "deg)", "mJ)"]


def test_energy_colour_bar_ticks_are_distinct_and_the_saddle_is_dark(written):
    fig = written["stability"]["figures"]["energy_vs_design.png"]
    fig.draw_without_rendering()
    cbar = next(ax for ax in fig.axes if ax.get_label() == "<colorbar>")
    labels = [t.get_text() for t in cbar.get_yticklabels()]
    assert len(labels) >= 4 and len(set(labels)) == len(labels)
    # Quantile levels crowd near the minimum: at three decimals they repeated 0.000 there.
    (saddle,) = [ln for ln in fig.axes[0].get_lines() if ln.get_label() == "saddle"]
    assert saddle.get_color() == "k" and saddle.get_path_effects()


def test_modal_legend_stands_beside_the_region_names(written):
    fig = written["modal"]["figures"]["modal.png"]
    fig.draw_without_rendering()
    ax = fig.axes[0]
    legend = ax.get_legend().get_window_extent()
    names = [t.get_window_extent() for t in ax.texts]  # the regions I..IV
    assert len(names) == 4 and all(not legend.overlaps(n) for n in names)
    assert legend.x0 >= ax.get_window_extent().x1 - 1


# --------------------------------------------------------------------------------------------
# The library's errors, in the options' words
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("extra, words, python", [
    (["--t1", "100", "--t-max", "50"], "--t-max must be >= 100 (at least --t1)", "t_max"),
    (["--model", "axial", "--kick-omega", "0", "0.3", "0"],
     "--model axial cannot take an off-axis kick", "kick_omega"),
    ([], "holds chunks of a different map", "out_dir"),
])
def test_basin_errors_name_its_options(tmp_path, extra, words, python):
    out = tmp_path / "map"
    if not extra:  # chunks of another map in --out
        out.mkdir()
        (out / "manifest.json").write_text(json.dumps({"fingerprint": "other", "config": {}}))
    code, _, err = _cli([*COMMANDS["basin"][:9], *extra, "--out", str(out)])
    line = err.strip().splitlines()[-1]
    assert code == 2 and line.startswith("kresling basin: error: ")
    assert words in line and python not in line
    if not extra:
        assert f"--out {out}" in line


def test_run_and_response_errors_name_their_options(tmp_path):
    code, _, err = _cli(["run", "fig12a", "--model", "axial", "--out", str(tmp_path / "r")])
    line = err.strip().splitlines()[-1]
    assert code == 2 and "--model axial needs an axisymmetric scene" in line
    assert "model=" not in line and not (tmp_path / "r").exists()
    code, _, err = _cli(["response", "--state", "B", "--delta0", "20", "--num", "4"])
    line = err.strip().splitlines()[-1]
    assert code == 2 and line.startswith("kresling response: error: --state B: ")
    assert "use --state A" in line


def test_every_help_text_reads_as_written():
    # argparse %-formats the options' help but not a description: a "%%" there shows as typed.
    subs = build_parser()._subparsers._group_actions[0].choices
    for name, sub in subs.items():
        text = sub.format_help()
        assert "%%" not in text and "%(" not in text, name
