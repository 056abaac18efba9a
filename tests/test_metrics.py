"""metrics.py on synthetic series with answers computed by hand."""

import json
import math

import numpy as np
import pytest

from drake_rbfn.metrics import rms, tracking_metrics


def test_rms_by_hand():
    assert rms(np.array([3.0, -4.0])) == pytest.approx(math.sqrt(12.5), rel=1e-15)
    x = np.array([[1.0, 2.0], [-1.0, 0.0], [1.0, -2.0], [-1.0, 0.0]])
    np.testing.assert_allclose(rms(x), [1.0, math.sqrt(2.0)], rtol=1e-15)  # down the columns
    rows = np.sqrt([2.5, 0.5, 2.5, 0.5])  # along the rows
    np.testing.assert_allclose(rms(x, axis=1), rows, rtol=1e-15)
    np.testing.assert_allclose(rms(np.full(7, -0.3)), 0.3, rtol=1e-15)


# Five samples, the window from 0.5 s: samples 2, 3, 4 (the boundary sample t = 0.5 included).
T = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
E = np.array([[10.0, 1.0], [-10.0, 1.0], [3.0, -2.0], [-4.0, 2.0], [0.0, -2.0]]) * 1e-3  # m
P_D = np.column_stack([0.06 + 0.01 * T, 0.2 - 0.02 * T])
Q_D = np.column_stack([1.0 + T, 2.0 - T])
DQ = np.array([[0.5, 0.0], [0.5, 0.0], [0.1, 0.2], [-0.1, 0.2], [0.1, -0.2]])  # rad
TAU = np.array([[1.0, -9.0], [2.0, 0.0], [-3.0, 0.5], [0.0, 1.0], [2.5, -1.0]])  # N m


def metrics(window_start_s=0.5):
    return tracking_metrics(T, P_D + E, P_D, Q_D + DQ, Q_D, TAU, window_start_s=window_start_s)


def test_tracking_metrics_by_hand():
    m = metrics()
    assert set(m) == {"ee_rms_error_m", "ee_max_error_m", "ee_rms_error_full_m",
                      "ee_max_error_full_m", "joint_rms_error_rad", "peak_torque_Nm"}
    mm = 1e-3
    # window: x errors 3, -4, 0 mm; y errors -2, 2, -2 mm
    assert m["ee_rms_error_m"]["x"] == pytest.approx(math.sqrt(25 / 3) * mm, rel=1e-12)
    assert m["ee_rms_error_m"]["y"] == pytest.approx(2 * mm, rel=1e-12)
    assert m["ee_max_error_m"]["x"] == pytest.approx(4 * mm, rel=1e-12)
    assert m["ee_max_error_m"]["y"] == pytest.approx(2 * mm, rel=1e-12)
    # all samples: x 10, -10, 3, -4, 0; y 1, 1, -2, 2, -2 (mm)
    assert m["ee_rms_error_full_m"]["x"] == pytest.approx(math.sqrt(225 / 5) * mm, rel=1e-12)
    assert m["ee_rms_error_full_m"]["y"] == pytest.approx(math.sqrt(14 / 5) * mm, rel=1e-12)
    assert m["ee_max_error_full_m"]["x"] == pytest.approx(10 * mm, rel=1e-12)
    assert m["ee_max_error_full_m"]["y"] == pytest.approx(2 * mm, rel=1e-12)
    # joints over the window: 0.1, -0.1, 0.1 and 0.2, 0.2, -0.2 rad (the 0.5 rad are outside)
    np.testing.assert_allclose(m["joint_rms_error_rad"], [0.1, 0.2], rtol=1e-12)
    # peak torque over the whole run (the -9 N m at t = 0 is outside the window but counts)
    np.testing.assert_allclose(m["peak_torque_Nm"], [3.0, 9.0], rtol=0, atol=0)
    json.dumps(m)  # plain floats and lists


def test_tracking_metrics_window_boundaries():
    # window from 0: every sample, so window and full metrics coincide
    m = metrics(window_start_s=0.0)
    assert m["ee_rms_error_m"] == m["ee_rms_error_full_m"]
    assert m["ee_max_error_m"] == m["ee_max_error_full_m"]
    # a start just after a sample drops it: from 0.5 + 1e-9 only t = 0.75, 1.0 remain
    m = metrics(window_start_s=0.5 + 1e-9)
    assert m["ee_rms_error_m"]["x"] == pytest.approx(math.sqrt(8) * 1e-3, rel=1e-12)
    # the last sample alone
    m = metrics(window_start_s=1.0)
    assert m["ee_max_error_m"] == {"x": 0.0, "y": pytest.approx(2e-3, rel=1e-12)}


def test_tracking_metrics_rejects_empty_input_and_empty_window():
    with pytest.raises(ValueError, match="no samples"):
        tracking_metrics(np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)),
                         np.zeros((0, 2)), np.zeros((0, 2)), window_start_s=0.0)
    with pytest.raises(ValueError, match=r"t >= 1\.5"):
        metrics(window_start_s=1.5)
