"""The paper's six cases shortened to 3 s, on both plants, each simulated once per session.

3 s keeps what the full runs show: the start transient, the metric window [0.5 s, T] and
half a second of the disturbance step at 2.5 s. At 3 s the ranking of the full runs holds
(docs/reproduction.md): CTC ahead of both RBFN variants on both paths and both plants,
weights-only within 0.3 % of fully tuned. ``tests/data/record_regression.py`` records these
runs' metrics in ``tests/data/regression_metrics.json``.
"""

from __future__ import annotations

import functools

from drake_rbfn import load_scenario, simulate
from drake_rbfn.scenario import PAPER_CASES

SHORT_S = 3.0  # s, every case (linear: 3 of 8 s, circle: 3 of 10 s)
PLANTS = ("sap", "reduced")
CASES = PAPER_CASES
# Keys of the metrics recorded and compared (tracking_metrics; not the wall time, not SAP's
# loop-closure residual, which test_end_to_end bounds).
METRIC_KEYS = (
    "ee_rms_error_m",
    "ee_max_error_m",
    "ee_rms_error_full_m",
    "ee_max_error_full_m",
    "joint_rms_error_rad",
    "peak_torque_Nm",
)


def shortened(name: str, plant: str):
    """The paper case ``name`` cut to ``SHORT_S`` on ``plant`` ("sap" or "reduced")."""
    s = load_scenario(name)
    s.duration_s = SHORT_S
    s.plant.kind = plant
    return s


@functools.cache
def shortened_run(name: str, plant: str):
    """``simulate(shortened(name, plant))``, cached: tests must not modify the result."""
    return simulate(shortened(name, plant))


def recorded_metrics(result) -> dict:
    """The metrics of ``result`` that the regression file records (plain floats and lists)."""
    return {key: result.metrics[key] for key in METRIC_KEYS}
