"""Calibration to measured tests (`kresling calibrate`, `kresling_jax.calibration`): the
shipped synthetic records, made from known parameters with noise
(examples/calibration/make_data.py), give those parameters back within their standard errors."""

import json
import math
from pathlib import Path

import pytest

from kresling_jax import calibration as cal
from kresling_jax.cli import main

DATA = Path(__file__).resolve().parents[1] / "examples" / "calibration"
ARGS = ["--n", "6", "--delta0", "30", "--radius-mm", "45", "--h0-mm", "50"]
TRUTH = {"k_a_N_per_m": 200.0, "r_k": 1.3, "damping_scale": 0.1}


def test_shipped_records_say_how_they_were_made():
    for name in ("compression_test.csv", "free_decay.csv"):
        head = (DATA / name).read_text().splitlines()[0]
        assert head.startswith("#") and "k_a_N_per_m = 200" in head and "seed" in head


@pytest.mark.smoke
def test_calibrate_recovers_the_generating_parameters(capsys):
    assert main(["calibrate", str(DATA / "compression_test.csv"), *ARGS, "--free-decay",
                 str(DATA / "free_decay.csv"), "--mass-g", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["converged"] and out["decay_converged"]
    for key, truth in TRUTH.items():
        fit, err = out[key], out["stderr"][key]
        assert fit == pytest.approx(truth, rel=0.01), key
        assert 0 < err < 0.01 * truth, key
        assert abs(fit - truth) <= 3 * err, (key, fit, err)  # the standard error covers it
    # The residuals are those of the noise the records were made with (2 mN, 0.05 mm).
    assert out["residual_N"] == pytest.approx(2e-3, rel=0.2)
    assert out["residual_mm"] == pytest.approx(0.05, rel=0.2)
    assert out["units"] == {"length_mm": 50.0, "stiffness_N_per_m": out["k_a_N_per_m"],
                            "mass_g": 2.0}


@pytest.mark.parametrize("argv, match", [
    (["--h0-mm", "0"], "--h0-mm must be"),
    (["--free-decay", "x.csv"], "needs --mass-g"),
])
def test_calibrate_bad_input_names_the_option(capsys, argv, match):
    base = {a: b for a, b in zip(ARGS[::2], ARGS[1::2])}
    base.update({a: b for a, b in zip(argv[::2], argv[1::2])})
    flat = [x for kv in base.items() for x in kv]
    assert main(["calibrate", str(DATA / "compression_test.csv"), *flat, "--json"]) == 2
    assert match in capsys.readouterr().err


def test_records_are_checked(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("height_mm,force\n1,2\n")
    with pytest.raises(ValueError, match="missing column"):
        cal.read_record(bad)
    bad.write_text("height_mm,force_N\n50,0.1\n40,x\n")
    with pytest.raises(ValueError, match="row 3 column force_N"):
        cal.read_record(bad)
    d = cal.design(6, 0.9, math.radians(30.0), 50.0)
    with pytest.raises(ValueError, match="strictly monotone"):
        cal.fit_compression(d, [50.0, 40.0, 45.0], [0.0, 0.1, 0.2])
    with pytest.raises(ValueError, match="twist must be"):
        cal.design(6, 0.9, 0.5, 50.0, twist="clamped")
