"""Persistent compilation cache and light imports (subprocesses with their own environment)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from kresling_jax import _cache, _xla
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
    assert _cache.cache_dir() == tmp_path / "xdg" / "kresling_jax"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "h"))
    assert _cache.cache_dir() == tmp_path / "h" / ".cache" / "kresling_jax"
    monkeypatch.setenv("KRESLING_CACHE_DIR", str(tmp_path / "mine"))
    assert _cache.cache_dir() == tmp_path / "mine"
    for off in ("none", "NONE", "off", ""):
        monkeypatch.setenv("KRESLING_CACHE_DIR", off)
        assert _cache.cache_dir() is None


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
    env = _env(tmp_path, KRESLING_CACHE_DIR="none", XLA_FLAGS=f"{_xla.FLAG}=true")
    cmd = [sys.executable, "-m", "kresling_jax", "run", "single55", "--t1", "1", "--json",
           "--out", str(tmp_path / "run")]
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
    add = _xla.flags_with_fast_compile
    assert add("", "0.10.2") == f"{_xla.FLAG}=false"
    assert add("--xla_force_host_platform_device_count=2", "0.6.2") == (
        f"--xla_force_host_platform_device_count=2 {_xla.FLAG}=false")
    # The user's choice wins; an XLA not known to have the flag would abort on it.
    assert add(f"{_xla.FLAG}=true", "0.10.2") is None
    assert add("", "0.5.3") is None and add("", "0.11.0.dev20270101") is None
    # This process: the suite set it before its backend started, and once a backend has
    # started XLA_FLAGS is left alone (XLA has read them).
    import jax

    jax.numpy.zeros(1).block_until_ready()
    before = os.environ.get("XLA_FLAGS", "")
    assert not _xla.prefer_fast_compile() and os.environ.get("XLA_FLAGS", "") == before
    from importlib import metadata

    if add("", metadata.version("jaxlib")):  # a jaxlib that has the flag: the suite's
        assert _xla.FLAG in before  # choice is in force, or the one its caller made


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
    # scene's outcome and of the basin map), the scene's run, the basin map's initial twists
    # or lane pool again: it runs their serialized programs.
    # (Both routes to the pool are patched: the serialized one and the plain runner a failed
    # export would fall back to.)
    from kresling_jax import _design_batch, design, scenes
    from kresling_jax.basins import _designs, _map, _partition

    def traced_again(*args, **kwargs):
        raise AssertionError("a program was traced again")

    design.QUANTITIES["stored_energy"] = traced_again
    _design_batch.design_statics = _designs._initial_twists = traced_again
    scenes._run_program = traced_again
    _map._pool = _partition._pool = traced_again
# The basin map comes first, while JAX's backend has not started: it splits the map over one
# CPU device per core. The second map differs in its tolerance only: its statics and initial
# twists are read back (`_export.stored`), and its pool is the same program (tolerances are
# traced arguments).
which, out = sys.argv[1:3]
kresling("basin", "--start", "50", "--stop", "66", "--num", "3", "--compression-num", "4",
         "--rtol", "1e-6" if which == "first" else "1e-7", "--json", "--out", out)
kresling("run", "single55", "--t1", "2", "--json", "--out", out + "-run")
kresling("grad", "stored_energy", "--compression", "0.6", "--json")
assert gc.get_freeze_count() > 0
"""


@pytest.mark.smoke
def test_second_process_skips_tracing(tmp_path):
    import jax

    cache = tmp_path / "cache"
    env = _env(tmp_path, KRESLING_CACHE_DIR=str(cache))
    runs, stored = [], []
    for which in ("first", "second"):
        runs.append(subprocess.run([sys.executable, "-c", _TRACED_TWICE, which,
                                    str(tmp_path / which)], env=env, check=True,
                                   capture_output=True, text=True, timeout=600))
        stored.append([e for e in _entries(cache) if not e.endswith("-atime")])
    # The first process stores its compiled programs (in a folder per jax version); the
    # second reads every program back and stores nothing new.
    assert stored[0] and stored[1] == stored[0]
    assert all(p.is_relative_to(cache / f"jax-{jax.__version__}")
               for p in cache.rglob("*") if p.is_file() and p.name != ".last-eviction")
    # Every entry written whole by the package's store: JAX's own lock is never taken, and
    # each entry has the access-time file that JAX's capped store needs to share the folder.
    assert not list(cache.rglob("*lock*")) and (cache / ".last-eviction").exists()
    compiled = [p for p in cache.rglob("*-cache") if p.parent.name != "exported"]
    assert compiled and all(p.with_name(p.name.removesuffix("-cache") + "-atime").exists()
                        for p in compiled)
    (basin1, run1, grad1), (basin2, run2, grad2) = (_json_objects(r.stdout) for r in runs)
    for key in ("final_heights", "outcome", "num_steps", "status"):
        assert run2[key] == run1[key]
    assert grad2 == grad1 and "value" in grad1
    assert len(basin1["labels"]) == 3 and basin1["undecided"] == 0
    for key in ("labels", "values", "compressions", "undecided"):  # timings differ
        assert basin2[key] == basin1[key]
    programs = sorted(p.name.split("-")[0] for p in cache.rglob("exported/*.bin"))
    cores = available_cores()  # the pool over one device per core, exported as one program
    pool = "basin_pool" if cores == 1 else f"basin_pool_shard_map{cores}"
    assert programs == sorted([pool, "basin_twists", "design_statics", "run_scene",
                               "value_and_grad"])
    # Stored results: the statics of the scene's design and of the map's three, and the map's
    # initial twists, written by the first process only.
    results = sorted(p.name.split("-")[0] for p in cache.rglob("results/*.pkl"))
    assert results == ["basin_twists", "design_statics", "design_statics"]


def test_exported_call_composes_with_transforms():
    import jax
    import jax.numpy as jnp

    from kresling_jax import _export

    assert _export.program_dir() is not None  # the suite runs with a compilation cache

    def f(args):
        x, scale = args
        return {"y": scale * jnp.sin(x), "name": "toy"}

    x = jnp.linspace(0.0, 1.0, 5)
    out = _export.call("toy_program", f, (x, 2.0))
    assert out["name"] == "toy" and jnp.allclose(out["y"], 2.0 * jnp.sin(x))
    assert list(_export.program_dir().glob("toy_program-*.bin"))
    # Under jit, vmap and grad the function is traced as usual.
    jitted = jax.jit(lambda x: _export.call("toy_program", f, (x, 2.0))["y"])(x)
    mapped = jax.vmap(lambda x: _export.call("toy_program", f, (x, 2.0))["y"])(x)
    slope = jax.grad(lambda x: _export.call("toy_program", f, (x, 2.0))["y"])(0.3)
    assert jnp.allclose(jitted, out["y"]) and jnp.allclose(mapped, out["y"])
    assert jnp.allclose(slope, 2.0 * jnp.cos(0.3))


def test_compile_ahead_returns_what_call_does():
    import jax.numpy as jnp
    import numpy as np

    from kresling_jax import _export

    def f(args):
        x, scale = args
        return {"y": scale * jnp.cos(x), "n": x.shape[0]}

    x = jnp.linspace(0.0, 1.0, 4)
    # Compiled on placeholders (NumPy zeros of the same shape and dtype), called on the data.
    ahead = _export.compile_ahead("toy_ahead", f, (np.zeros(4, x.dtype), 3.0))
    out = ahead((x, 3.0))
    assert out["n"] == 4 and jnp.allclose(out["y"], 3.0 * jnp.cos(x))
    assert list(_export.program_dir().glob("toy_ahead-*.bin"))
    # Arguments unlike the placeholders (another shape, another static value) take `call`.
    longer = jnp.linspace(0.0, 1.0, 6)
    assert jnp.allclose(ahead((longer, 3.0))["y"], 3.0 * jnp.cos(longer))
    assert jnp.allclose(ahead((x, 2.0))["y"], 2.0 * jnp.cos(x))


def test_stored_results_are_keyed_by_the_input_bytes(monkeypatch, tmp_path):
    import numpy as np

    from kresling_jax import _export

    monkeypatch.setattr(_export, "program_dir", lambda: tmp_path / "exported")
    calls = []

    def f(x, y):
        calls.append(1)
        return {"sum": x + y, "max": np.maximum(x, y)}

    x, y = np.linspace(0.0, 1.0, 4), np.full(4, 0.5)
    first = _export.stored("toy", f, 3, (x, y))
    again = _export.stored("toy", f, 3, (x.copy(), y.copy()))  # same bytes: read back
    assert len(calls) == 1 and set(again) == {"sum", "max"}
    assert all(np.array_equal(first[k], again[k]) for k in first)
    files = list((tmp_path / "results").glob("toy-*.pkl"))
    assert len(files) == 1
    # Another input value, dtype or static configuration is another result.
    _export.stored("toy", f, 3, (x, y + 1e-12))
    _export.stored("toy", f, 3, (x.astype(np.float32), y))
    _export.stored("toy", f, 4, (x, y))
    assert len(calls) == 4 and len(list((tmp_path / "results").glob("toy-*.pkl"))) == 4
    # A truncated file is computed again and overwritten.
    files[0].write_bytes(b"\x80")
    assert np.array_equal(_export.stored("toy", f, 3, (x, y))["sum"], x + y) and len(calls) == 5
    # Beyond the size cap the least recently used files go first.
    monkeypatch.setattr(_export, "MAX_RESULT_BYTES", 2 * files[0].stat().st_size)
    newest = _export.stored("toy", f, 5, (x, y))
    assert len(list((tmp_path / "results").glob("toy-*.pkl"))) == 2
    kept = _export.stored("toy", f, 5, (x, y))  # the file just written is never evicted
    assert np.array_equal(kept["sum"], newest["sum"]) and len(calls) == 6
    # With no compilation cache on, nothing is stored.
    monkeypatch.setattr(_export, "program_dir", lambda: None)
    _export.stored("toy", f, 3, (x, y))
    _export.stored("toy", f, 3, (x, y))
    assert len(calls) == 8


def test_basin_statics_and_twists_are_read_back_across_damping_and_kicks(monkeypatch,
                                                                         tmp_path):
    import numpy as np

    import kresling_jax as kj
    from kresling_jax import _export, basins

    monkeypatch.setattr(_export, "program_dir", lambda: tmp_path / "exported")
    grid, comps = np.radians([50.0, 60.0])[:, None], np.array([0.3, 0.6])

    def prepare(damping, omega2=0.0, comps=comps):
        return basins._prepare(kj.module(), damping, grid, ("delta0",), comps, 1, np.float64,
                               kick_omega=(0.0, omega2, 0.0))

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


def test_store_writes_entries_whole_in_jaxs_layout(tmp_path):
    import threading

    from jax._src.lru_cache import LRUCache

    from kresling_jax._filecache import FileCache

    store = FileCache(tmp_path / "c")
    assert store.get("k") is None
    store.put("k", b"first")
    atime = tmp_path / "c" / "k-atime"
    assert len(atime.read_bytes()) == 8  # JAX's access-time format, written with the entry
    mode = (tmp_path / "c" / "k-cache").stat().st_mode & 0o777
    umask = os.umask(0o022)
    os.umask(umask)
    assert mode == 0o666 & ~umask  # as `open` would create it, not owner-only
    # JAX writes after a miss or after an entry failed to load: a truncated entry (left by a
    # writer killed mid-write) is replaced.
    (tmp_path / "c" / "k-cache").write_bytes(b"fi")
    store.put("k", b"first")
    assert store.get("k") == b"first"
    os.utime(atime, (0, 0))
    store.get("k")  # a read is a use
    assert atime.stat().st_mtime > 1e9
    # A reader never finds part of an entry: one thread writes large entries while another
    # reads each one as soon as its name appears (a file written in place is seen empty or
    # short in between).
    big = [bytes([k]) * (4 << 20) for k in range(24)]
    seen, done = [], threading.Event()

    def read():
        while True:
            last = done.is_set()  # one whole pass after the writer has finished
            for k in range(len(big)):
                got = store.get(f"big{k}")
                if got is not None:
                    seen.append(got == big[k])
            if last:
                return

    reader = threading.Thread(target=read)
    reader.start()
    for k, value in enumerate(big):
        store.put(f"big{k}", value)
    done.set()
    reader.join()
    assert seen and all(seen)
    assert not list((tmp_path / "c").glob("*.tmp"))
    # JAX's own capped store shares the folder: it reads these entries, and evicts them
    # (every entry has its access-time file) to make room.
    jax_store = LRUCache(str(tmp_path / "c"), max_size=6 << 20)
    assert jax_store.get("k") == b"first"
    jax_store.put("new", b"x" * (5 << 20))
    assert jax_store.get("new") is not None and store.get("big0") is None


def test_eviction_holds_the_cap_least_recently_used_first(tmp_path):
    import time

    from kresling_jax import _cache

    root = tmp_path / "cache"

    def entry(path, size, used):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"x" * size)
        os.utime(path, (used, used))
        return path

    now = time.time() - 100.0
    old, cur = root / "jax-0.1.0", root / "jax-9.9.9"
    stale = entry(old / "a-cache", 1000, now - 50)  # a jax no longer used: oldest
    entry(old / "a-atime", 8, now - 50)
    recent = entry(cur / "b-cache", 1000, now - 99)  # its access-time file says: used late
    entry(cur / "b-atime", 8, now - 1)
    unused = entry(cur / "exported" / "p-0.bin", 1000, now - 40)
    kept = entry(cur / "exported" / "q-0.bin", 1000, now - 2)
    results = entry(cur / "results" / "r-0.pkl", 5000, now - 90)  # its own cap
    # Not the package's: a folder of another name, and one that only looks like a version's.
    elsewhere = [entry(root / "notes" / "z-cache", 5000, now - 90),
                 entry(root / "jax-notes" / "z-cache", 5000, now - 90)]
    leftover = entry(cur / "c-cache0123.tmp", 10, now - 7200)  # a killed writer's
    writing = entry(cur / "d-cache4567.tmp", 10, now)  # a write in progress
    orphan = entry(cur / "f-atime", 8, now - 7200)  # its entry deleted under a reader
    foreign = entry(cur / "draft.tmp", 10, now - 7200)  # not a temporary file of the cache
    assert _cache.evict_if_due(root, max_bytes=2500) == 2
    assert not stale.exists() and not (old / "a-atime").exists() and not unused.exists()
    assert recent.exists() and (cur / "b-atime").exists() and kept.exists()
    assert results.exists() and all(p.exists() for p in elsewhere)
    assert not leftover.exists() and not orphan.exists()
    assert writing.exists() and foreign.exists()
    # The next check is due a day later.
    entry(cur / "e-cache", 1000, now)
    assert _cache.evict_if_due(root, max_bytes=0) is None
    assert _cache.evict_if_due(root, max_bytes=1500, every=0.0) == 2
    assert {p.name for p in cur.rglob("*") if p.is_file()} == {
        "e-cache", "r-0.pkl", "d-cache4567.tmp", "draft.tmp"}


def test_store_installation(monkeypatch, tmp_path):
    import jax
    from jax._src import compilation_cache
    from jax._src.lru_cache import LRUCache

    from kresling_jax import _cache, _filecache

    store = compilation_cache._cache
    assert isinstance(store, _filecache.FileCache)  # the suite's processes use the store
    try:  # installed again for another folder: the store moves there
        assert _filecache.install(tmp_path / "other")
        assert compilation_cache._cache.path == tmp_path / "other"
        # Where JAX's own store has started, it stays, and is reported as the one in use.
        with compilation_cache._cache_initialized_mutex:
            compilation_cache._cache = LRUCache(str(tmp_path / "jax"), max_size=-1)
        assert not _filecache.install(tmp_path / "mine")
        assert _cache._active_folder() == tmp_path / "jax"
    finally:
        with compilation_cache._cache_initialized_mutex:
            compilation_cache._cache = store
    # A cache another tool manages (`JAX_COMPILATION_CACHE_DIR`) keeps JAX's store where it is
    # remote or capped: the package's store neither follows a URL nor enforces a cap.
    import kresling_jax as kj

    for managed, cap in (("gs://bucket/cache", -1), (str(tmp_path / "capped"), 1 << 30)):
        monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", managed)
        jax.config.update("jax_compilation_cache_max_size", cap)
        try:
            assert kj.enable_cache(fast_compile=False) == store.path
            assert compilation_cache._cache is store
        finally:
            jax.config.update("jax_compilation_cache_max_size", -1)
    assert not (tmp_path / "capped").exists() and not Path("gs:").exists()
    # JAX's content check (an option of later jax releases than the floor) wraps a store of
    # its own.
    if hasattr(jax.config, "jax_compilation_cache_check_contents"):
        jax.config.update("jax_compilation_cache_check_contents", True)
        try:
            assert not _filecache.install(tmp_path / "checked")
        finally:
            jax.config.update("jax_compilation_cache_check_contents", False)
