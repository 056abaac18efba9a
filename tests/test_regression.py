"""Regression of the paper's six cases (shortened to 3 s) on both plants, and their ranking.

The recorded values are in ``tests/data/regression_metrics.json``, written by
``PYTHONPATH=src python tests/data/record_regression.py`` from the runs of ``paper_runs.py``.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from paper_runs import CASES, METRIC_KEYS, PLANTS, SHORT_S, recorded_metrics, shortened_run

RECORD = Path(__file__).parent / "data" / "regression_metrics.json"

# Relative tolerance on every recorded metric. The runs are deterministic (fixed SAP step;
# error-controlled steps that depend continuously on the state), so a rerun differs only by
# round-off, ~1e-15 relative. Physical changes move the metrics by far more: on these runs a
# 0.1 % change of K, Kp, the viscous friction or the disturbance moves them by 4e-4 to 1.6e-3,
# the unscaled nominal model by 1.5e-4 (linear_full) to 5e-2 (linear_ctc), and even a 0.1 %
# change of the nominal COM scale (0.9 -> 0.901) moves linear_full by 1.4e-6. 1e-7 fails all of
# these and leaves 1e8 times the round-off. (Tightening the reduced plant's integrator accuracy
# from 1e-4 to 1e-5 moves its metrics by 8e-7, so that fails too: re-record on purpose.)
RTOL = 1e-7


def leaves(metrics: dict) -> dict:
    """``{"ee_rms_error_m.x": value, "joint_rms_error_rad[0]": value, ...}``."""
    out = {}
    for key in METRIC_KEYS:
        value = metrics[key]
        if isinstance(value, dict):
            out.update({f"{key}.{axis}": v for axis, v in value.items()})
        else:
            out.update({f"{key}[{i}]": v for i, v in enumerate(value)})
    return out


@pytest.fixture(scope="module")
def record():
    return json.loads(RECORD.read_text())


def test_record_covers_the_cases_as_run(record):
    assert record["duration_s"] == SHORT_S  # re-record when the shortened runs change
    assert sorted(record["cases"]) == sorted(CASES)
    for name in CASES:
        assert sorted(record["cases"][name]) == sorted(PLANTS)
        for plant in PLANTS:
            assert sorted(record["cases"][name][plant]) == sorted(METRIC_KEYS)


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("name", CASES)
def test_metrics_match_the_record(record, name, plant):
    got = leaves(recorded_metrics(shortened_run(name, plant)))
    expected = leaves(record["cases"][name][plant])
    assert got.keys() == expected.keys()
    bad = {
        k: (got[k], expected[k])
        for k in expected
        if not abs(got[k] - expected[k]) <= RTOL * abs(expected[k])
    }
    assert not bad, f"{name} on {plant}: (got, recorded) beyond rtol {RTOL:g}: {bad}"


def ee_rms_norm(name: str, plant: str) -> float:
    """Norm of the (x, y) end-effector RMS errors over [0.5 s, T], m."""
    m = shortened_run(name, plant).metrics["ee_rms_error_m"]
    return float(np.hypot(m["x"], m["y"]))


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("path", ["linear", "circle"])
def test_ctc_ahead_of_both_rbfn_variants(path, plant):
    # docs/reproduction.md, point 3: the paper's claim that the proposed controllers beat CTC
    # does not reproduce. Measured at 3 s: CTC / best RBFN = 0.73 (line), 0.66 (circle).
    ctc = ee_rms_norm(f"{path}_ctc", plant)
    for variant in ("weights", "full"):
        rbfn = ee_rms_norm(f"{path}_{variant}", plant)
        assert ctc < rbfn, (variant, ctc, rbfn)


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("path", ["linear", "circle"])
def test_weights_only_about_equal_to_fully_tuned(path, plant):
    # docs/reproduction.md, point 4: the networks stay near their initial output, so tuning
    # the centres and variances changes the error by little: measured 0.28 % (line) and 0.02 %
    # (circle) at 3 s, < 0.5 % on the full runs. 1 % fails a bank whose centre or variance laws
    # do anything substantial (e.g. a sign error that grows them instead of shrinking them).
    weights = ee_rms_norm(f"{path}_weights", plant)
    full = ee_rms_norm(f"{path}_full", plant)
    assert weights == pytest.approx(full, rel=1e-2)
