"""The lane pool's strategies (`basin_map`'s `pool`): ``"auto"`` picks by the number of cells per
device; the argument is checked and reaches the CLI. That the strategies give bit-identical maps
is tested in ``test_basins.py`` (it shares that file's compiled statics)."""

import pytest

from kresling_jax import basins
from kresling_jax.basins import _chunks, _lanes
from kresling_jax.cli import build_parser


def test_auto_picks_single_for_small_maps_and_halving_for_large_ones():
    choose = _chunks._choose_pool
    # A quick-mode notebook map (120 cells, one device) and a small full-model map.
    assert choose("auto", "axial", 120, 120) == "single"
    assert choose("auto", "full", 64, 64) == "single"
    # The latency benchmark's 50,000-cell map is compile-bound; many chunks of a call together
    # are solve-bound (the single pool's loss is a tail per chunk).
    assert choose("auto", "axial", 512, 50_000) == "single"
    assert choose("auto", "axial", 512, 16 * 65536) == "halving"
    assert choose("auto", "full", 64, 16 * 65536) == "halving"
    for model, n in _chunks._SINGLE_BELOW.items():
        assert choose("auto", model, 512, n - 1) == "single"
        assert choose("auto", model, 512, n) == "halving"
    # An explicit choice is kept; a pool too narrow to halve is one program either way.
    assert choose("halving", "axial", 120, 120) == "halving"
    assert choose("single", "axial", 512, 10**6) == "single"
    assert choose("single", "axial", 8, 8) == "halving"


def test_pool_argument_is_checked_and_reaches_the_cli():
    with pytest.raises(ValueError, match="Pool.strategy must be one of"):
        basins.basin_map("delta0", [1.0], [0.5], pool=basins.Pool(strategy="quartering"))
    with pytest.raises(ValueError, match="pool must be one of"):
        _lanes._pool_widths(64, "auto")
    common = ["basin", "--start", "50", "--stop", "59", "--num", "3", "--out", "x"]
    parser = build_parser()
    assert parser.parse_args(common).pool == "auto"
    assert parser.parse_args(common + ["--pool", "single"]).pool == "single"
    with pytest.raises(SystemExit):
        parser.parse_args(common + ["--pool", "quartering"])
