"""The runtime wing (`kresling_jax._runtime`): the persistent compilation cache, serialized
programs, stored results, XLA's emitters, bucket padding, and light imports (subprocesses with
their own environment)."""

import json
import os
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kresling_jax as kj
from kresling_jax import basins, modes, statics
from kresling_jax._runtime import batching, cache, programs, xla
from kresling_jax.basins._designs import prepare_cells
from kresling_jax.cli.basin import available_cores


def _env(tmp_path, **extra):
    env = {k: v for k, v in os.environ.items()
           if k not in ("JAX_COMPILATION_CACHE_DIR", "KRESLING_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(HOME=str(tmp_path / "home"), **extra)
    return env


def _entries(path):
    return sorted(p.name for p in path.rglob("*") if p.is_file() and "lock" not in p.name)


def test_cache_dir_resolution(monkeypatch, tmp_path):
    monkeypatch.delenv("KRESLING_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_dir() == tmp_path / "xdg" / "kresling_jax"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "h"))
    assert cache.cache_dir() == tmp_path / "h" / ".cache" / "kresling_jax"
    monkeypatch.setenv("KRESLING_CACHE_DIR", str(tmp_path / "mine"))
    assert cache.cache_dir() == tmp_path / "mine"
    for off in ("none", "NONE", "off", ""):
        monkeypatch.setenv("KRESLING_CACHE_DIR", off)
        assert cache.cache_dir() is None


def _json_objects(text):
    """The JSON objects printed one after the other in `text`."""
    decoder, objects, k = json.JSONDecoder(), [], 0
    while text[k:].strip():
        k += len(text[k:]) - len(text[k:].lstrip())
        obj, k = decoder.raw_decode(text, k)
        objects.append(obj)
    return objects


def test_disabled_cache_writes_nothing_and_default_emitters_agree(tmp_path):
    # The command runs with XLA's default CPU emitters (its XLA_FLAGS name the choice, so the
    # command keeps it); the suite compiles with the faster-compiling ones. Same physics.
    env = _env(tmp_path, KRESLING_CACHE_DIR="none", XLA_FLAGS=f"{xla.FLAG}=true")
    cmd = [sys.executable, "-m", "kresling_jax", "run", "single55", "--t1", "1",
           "--no-until-decided", "--json", "--out", str(tmp_path / "run")]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True, timeout=600)
    assert not list(tmp_path.rglob("kresling_jax"))
    assert not [p for p in tmp_path.rglob("*-cache") if p.is_file()]  # no JAX cache entry

    import numpy as np

    from kresling_jax import scenes

    here = scenes.run_scene(scenes.get_scene("single55"), t1=1.0)
    there = json.loads(out.stdout)
    assert there["status"] == here.solution.status_name == "completed"
    np.testing.assert_allclose(there["final_heights"],
                               np.asarray(here.solution.final_module_heights), rtol=1e-9)


def test_fast_compile_flag_is_added_only_where_safe():
    add = xla.flags_with_fast_compile
    assert add("", "0.10.2") == f"{xla.FLAG}=false"
    assert add("--xla_force_host_platform_device_count=2", "0.7.2") == (
        f"--xla_force_host_platform_device_count=2 {xla.FLAG}=false")
    # The user's choice wins; an XLA not known to have the flag would abort on it.
    assert add(f"{xla.FLAG}=true", "0.10.2") is None
    assert add("", "0.6.2") is None and add("", "0.11.0.dev20270101") is None
    # The basin pools compile with XLA's default emitters where the faster ones are selected.
    before = os.environ.get("XLA_FLAGS", "")
    assert xla.split_invariant_options() == (
        {xla.FLAG.lstrip("-"): True} if f"{xla.FLAG}=false" in before else {})


@pytest.mark.parametrize("argv", [["--help"], ["scenes"], ["scenes", "--json"]])
def test_light_commands_do_not_import_jax(argv, tmp_path):
    code = ("import sys\nfrom kresling_jax.cli import main\n"
            f"try:\n    main({argv!r})\nexcept SystemExit:\n    pass\n"
            "assert 'jax' not in sys.modules, sorted(m for m in sys.modules if 'jax' in m)\n")
    subprocess.run([sys.executable, "-c", code], env=_env(tmp_path), check=True,
                   capture_output=True, timeout=120)


def test_package_import_is_lazy(tmp_path):
    code = ("import sys\nimport kresling_jax as kj\nassert 'jax' not in sys.modules\n"
            "assert kj.module(n=8).n == 8 and 'jax' in sys.modules\n"
            "assert kj.scenes.DEFAULT_SCENE == 'fig10a'\n"
            "for name in kj.__all__:\n    getattr(kj, name)  # every advertised name resolves\n")
    subprocess.run([sys.executable, "-c", code], env=_env(tmp_path), check=True,
                   capture_output=True, timeout=120)


_TRACED_TWICE = """
import gc
import sys
from kresling_jax.cli import main


def kresling(*argv):
    # As the `kresling` program calls it: `main` reads sys.argv, and so freezes the objects
    # alive once a computing command has imported what it needs (`gc.freeze`).
    sys.argv = ["kresling", *argv]
    assert main() == 0


if sys.argv[1] == "second":
    # The second process must not trace the gradient's quantity, the design statics (of the
    # basin map), the scene's criterion and run, the basin map's initial twists or lane pool
    # again: it runs their serialized programs (both routes to the pool are patched: the
    # serialized one and the plain runner a failed export would fall back to).
    from kresling_jax import design, scenes
    from kresling_jax.basins import _chunks, _designs, _partition
    from kresling_jax.scenes import _run

    def traced_again(*args, **kwargs):
        raise AssertionError("a program was traced again")

    design.QUANTITIES["stored_energy"] = traced_again
    _designs.design_statics = _designs._initial_twists = traced_again
    _run._run_program = _run.chain_criterion = traced_again
    _chunks._pool = _partition._pool = traced_again
# The basin map comes first, while JAX's backend has not started: it splits the map over one
# CPU device per core. The second map differs in its tolerance only: its statics and initial
# twists are read back (stored results), and its pool is the same program (tolerances are
# traced arguments).
which, out = sys.argv[1:3]
kresling("basin", "--start", "50", "--stop", "66", "--num", "3", "--compression-num", "4",
         "--rtol", "1e-6" if which == "first" else "1e-7", "--json", "--out", out)
kresling("run", "single55", "--t1", "2", "--no-until-decided", "--json", "--out", out + "-run")
kresling("grad", "stored_energy", "--compression", "0.6", "--json")
assert gc.get_freeze_count() > 0
"""


@pytest.mark.smoke
def test_second_process_skips_tracing(tmp_path):
    cache_root = tmp_path / "cache"
    # The command line's error mode, set before equinox is imported (the second process
    # imports the package before it calls `main`).
    env = _env(tmp_path, KRESLING_CACHE_DIR=str(cache_root), EQX_ON_ERROR="nan")
    runs, stored = [], []
    for which in ("first", "second"):
        runs.append(subprocess.run([sys.executable, "-c", _TRACED_TWICE, which,
                                    str(tmp_path / which)], env=env, check=True,
                                   capture_output=True, text=True, timeout=600))
        stored.append(_entries(cache_root))
    # The first process stores its compiled programs (in a folder per jax version); the
    # second reads every program back and stores nothing new.
    assert stored[0] and stored[1] == stored[0]
    assert all(p.is_relative_to(cache_root / f"jax-{jax.__version__}")
               for p in cache_root.rglob("*") if p.is_file() and p.name != ".last-eviction")
    assert (cache_root / ".last-eviction").exists()
    (basin1, run1, grad1), (basin2, run2, grad2) = (_json_objects(r.stdout) for r in runs)
    for key in ("final_heights", "outcome", "num_steps", "status"):
        assert run2[key] == run1[key]
    assert grad2 == grad1 and "value" in grad1
    assert len(basin1["labels"]) == 3 and basin1["undecided"] == 0
    for key in ("labels", "values", "compressions", "undecided"):  # timings differ
        assert basin2[key] == basin1[key]
    exported = sorted(p.name.split("-")[0] for p in cache_root.rglob("exported/*.bin"))
    cores = available_cores()  # the pool over one device per core, exported as one program
    pool = "basin_pool" if cores == 1 else f"basin_pool_shard_map{cores}"
    assert exported == sorted([pool, "basin_twists", "chain_criterion", "design_statics",
                               "run_scene", "value_and_grad"])
    # Stored results: the statics of the map's three designs and its initial twists, written
    # by the first process only.
    results = sorted(p.name.split("-")[0] for p in cache_root.rglob("results/*.pkl"))
    assert results == ["basin_twists", "design_statics"]


def test_exported_call_composes_with_transforms():
    assert programs.program_dir() is not None  # the suite runs with a compilation cache

    def f(args):
        x, scale = args
        return {"y": scale * jnp.sin(x), "name": "toy"}

    x = jnp.linspace(0.0, 1.0, 5)
    out = programs.call("toy_program", f, (x, 2.0))
    assert out["name"] == "toy" and jnp.allclose(out["y"], 2.0 * jnp.sin(x))
    assert list(programs.program_dir().glob("toy_program-*.bin"))
    # Under jit, vmap and grad the function is traced as usual.
    jitted = jax.jit(lambda x: programs.call("toy_program", f, (x, 2.0))["y"])(x)
    mapped = jax.vmap(lambda x: programs.call("toy_program", f, (x, 2.0))["y"])(x)
    slope = jax.grad(lambda x: programs.call("toy_program", f, (x, 2.0))["y"])(0.3)
    assert jnp.allclose(jitted, out["y"]) and jnp.allclose(mapped, out["y"])
    assert jnp.allclose(slope, 2.0 * jnp.cos(0.3))


def test_a_function_with_a_host_callback_is_called_plainly():
    def f(args):
        (x,) = args
        return jax.pure_callback(np.cos, jax.ShapeDtypeStruct(x.shape, x.dtype), x)

    x = jnp.linspace(0.0, 1.0, 3)
    np.testing.assert_allclose(programs.call("toy_callback", f, (x,)), np.cos(x))
    assert not list(programs.program_dir().glob("toy_callback-*.bin"))
    assert programs.compiled("toy_callback", f, (x,)) is None


def test_compile_ahead_returns_what_call_does():
    def f(args):
        x, scale = args
        return {"y": scale * jnp.cos(x), "n": x.shape[0]}

    x = jnp.linspace(0.0, 1.0, 4)
    # Compiled on a placeholder of the same shape and dtype, called on the data.
    ahead = programs.compile_ahead("toy_ahead", f, (jax.ShapeDtypeStruct((4,), x.dtype), 3.0))
    out = ahead((x, 3.0))
    assert out["n"] == 4 and jnp.allclose(out["y"], 3.0 * jnp.cos(x))
    assert list(programs.program_dir().glob("toy_ahead-*.bin"))
    # Arguments unlike the placeholders (another shape, another static value) take `call`.
    longer = jnp.linspace(0.0, 1.0, 6)
    assert jnp.allclose(ahead((longer, 3.0))["y"], 3.0 * jnp.cos(longer))
    assert jnp.allclose(ahead((x, 2.0))["y"], 2.0 * jnp.cos(x))


def test_stored_results_are_keyed_by_the_input_bytes(monkeypatch, tmp_path):
    monkeypatch.setattr(programs, "program_dir", lambda: tmp_path / "exported")
    calls = []

    def f(x, y):
        calls.append(1)
        return {"sum": x + y, "max": np.maximum(x, y)}

    x, y = np.linspace(0.0, 1.0, 4), np.full(4, 0.5)
    first = programs.stored("toy", f, 3, (x, y))
    again = programs.stored("toy", f, 3, (x.copy(), y.copy()))  # same bytes: read back
    assert len(calls) == 1 and set(again) == {"sum", "max"}
    assert all(np.array_equal(first[k], again[k]) for k in first)
    files = list((tmp_path / "results").glob("toy-*.pkl"))
    assert len(files) == 1
    # Another input value, dtype or static configuration is another result.
    programs.stored("toy", f, 3, (x, y + 1e-12))
    programs.stored("toy", f, 3, (x.astype(np.float32), y))
    programs.stored("toy", f, 4, (x, y))
    assert len(calls) == 4 and len(list((tmp_path / "results").glob("toy-*.pkl"))) == 4
    # A damaged file (truncated, or one byte changed) is computed again and overwritten.
    data = files[0].read_bytes()
    for damaged in (data[:-3], data[:-1] + bytes([data[-1] ^ 1])):
        files[0].write_bytes(damaged)
        assert np.array_equal(programs.stored("toy", f, 3, (x, y))["sum"], x + y)
    assert len(calls) == 6
    # Beyond the size cap the least recently used files go first.
    monkeypatch.setattr(programs, "MAX_RESULT_BYTES", 2 * files[0].stat().st_size)
    newest = programs.stored("toy", f, 5, (x, y))
    assert len(list((tmp_path / "results").glob("toy-*.pkl"))) == 2
    kept = programs.stored("toy", f, 5, (x, y))  # the file just written is never evicted
    assert np.array_equal(kept["sum"], newest["sum"]) and len(calls) == 7
    # With no compilation cache on, nothing is stored.
    monkeypatch.setattr(programs, "program_dir", lambda: None)
    programs.stored("toy", f, 3, (x, y))
    programs.stored("toy", f, 3, (x, y))
    assert len(calls) == 9


def test_basin_statics_and_twists_are_read_back_across_damping_and_kicks(monkeypatch,
                                                                         tmp_path):
    monkeypatch.setattr(programs, "program_dir", lambda: tmp_path / "exported")
    grid, comps = np.radians([50.0, 60.0])[:, None], np.array([0.3, 0.6])

    def prepare(damping, omega2=0.0, comps=comps):
        designs = basins.design_rows(len(grid), np.float64, delta0=grid[:, 0], damping=damping,
                                     omega2=omega2)
        return prepare_cells(designs, np.tile(comps, len(grid)),
                             np.repeat(np.arange(len(grid)), len(comps)), n=8, num_modules=1)

    def stored():
        return sorted(p.name.split("-")[0] for p in (tmp_path / "results").glob("*.pkl"))

    st1, cells1 = prepare(1.0)
    assert stored() == ["basin_twists", "design_statics"]
    # Another damping scale and kick: the same statics and twists, read back.
    st2, cells2 = prepare(0.5, omega2=0.01)
    assert stored() == ["basin_twists", "design_statics"]
    assert all(np.array_equal(st1[k], st2[k]) for k in st1)
    np.testing.assert_array_equal(cells2.y0, cells1.y0)
    np.testing.assert_array_equal(cells2.damping, 0.5)
    # Another compression: new twists, the same statics.
    prepare(1.0, comps=np.array([0.3, 0.7]))
    assert stored() == ["basin_twists", "basin_twists", "design_statics"]


def test_eviction_holds_the_cap_least_recently_used_first(tmp_path):
    root = tmp_path / "cache"

    def entry(path, size, used):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"x" * size)
        os.utime(path, (used, used))
        return path

    now = time.time() - 100.0
    old, cur = root / "jax-0.1.0", root / "jax-9.9.9"
    stale = entry(old / "a-cache", 1000, now - 50)  # a jax no longer used: oldest
    recent = entry(cur / "b-cache", 1000, now - 9)
    unused = entry(cur / "exported" / "p-0.bin", 1000, now - 40)
    kept = entry(cur / "exported" / "q-0.bin", 1000, now - 2)
    result = entry(cur / "results" / "r-0.pkl", 500, now - 5)
    # Not the package's: a folder of another name, and one that only looks like a version's.
    elsewhere = [entry(root / "notes" / "z-cache", 5000, now - 90),
                 entry(root / "jax-notes" / "z-cache", 5000, now - 90)]
    leftover = entry(cur / ".c-cache.123-abc.tmp", 10, now - 7200)  # a killed writer's
    writing = entry(cur / ".d-cache.456-def.tmp", 10, now)  # a write in progress
    assert cache.evict_if_due(root, max_bytes=2600) == 2
    assert not stale.exists() and not unused.exists() and not leftover.exists()
    assert recent.exists() and kept.exists() and result.exists() and writing.exists()
    assert all(p.exists() for p in elsewhere)
    # The next check is due a day later.
    entry(cur / "e-cache", 1000, now)
    assert cache.evict_if_due(root, max_bytes=0) is None
    assert cache.evict_if_due(root, max_bytes=1500, every=0.0) == 3
    assert {p.name for p in cur.rglob("*") if p.is_file()} == {"e-cache",
                                                               ".d-cache.456-def.tmp"}


@pytest.mark.parametrize("n", [1, 15, 16, 17, 33, 100, 1000, 5001, 70_000])
def test_bucket_sizes(n):
    size = batching.bucket_size(n)
    assert size >= n and (size == 16 or size <= 1.25 * n)
    assert batching.bucket_size(size) == size  # a bucket is its own bucket


def test_pad_and_take_round_trip():
    tree = {"a": jnp.arange(5.0), "b": jnp.ones((5, 2)), "s": jnp.asarray(3.0), "name": "x"}
    padded = batching.pad_leading(tree, 8)
    assert padded["a"].shape == (8,) and padded["b"].shape == (8, 2)
    assert float(padded["a"][-1]) == 4.0 and padded["s"].shape == () and padded["name"] == "x"
    back = batching.take_leading(padded, 5)
    assert np.array_equal(back["a"], tree["a"]) and np.array_equal(back["b"], tree["b"])


def test_sweeps_of_one_bucket_agree():
    from kresling_jax.cli._sweep import modes_of, states_of

    base = kj.module()
    # Bucket 64, the statics and modes tests' 61-design sweep's (and the README's).
    values = jnp.radians(jnp.linspace(10.0, 85.0, 61))
    long = states_of("delta0", values, base)
    short = states_of("delta0", values[:57], base)  # same bucket (64)
    assert batching.bucket_size(61) == batching.bucket_size(57) == 64
    assert long.region.shape == (61,) and short.region.shape == (57,)
    for name in ("region", "other_height", "saddle_energy", "barrier_deploy"):
        assert np.array_equal(np.asarray(getattr(long, name))[:57],
                              np.asarray(getattr(short, name)), equal_nan=True), name
    # Against the unpadded sweep of the Python API: equal to rounding.
    direct = statics.stability_sweep("delta0", values, base)
    np.testing.assert_array_equal(long.region, direct.region)
    np.testing.assert_allclose(long.saddle_energy, direct.saddle_energy, rtol=1e-12,
                               atol=1e-15)
    ms = modes_of("delta0", values[:57], base, short)
    assert ms.axial_A.shape == (57,) and bool(jnp.all(ms.valid_A))
    np.testing.assert_allclose(ms.axial_A, modes.modal_sweep("delta0", values[:57], base,
                                                             short).axial_A, rtol=1e-12)
