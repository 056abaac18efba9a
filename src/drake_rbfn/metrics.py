"""Tracking-error metrics of a run (docs/scenario.md#metrics)."""

from __future__ import annotations

import numpy as np


def rms(x: np.ndarray, axis: int = 0) -> np.ndarray:
    return np.sqrt(np.mean(np.square(x), axis=axis))


def tracking_metrics(
    t: np.ndarray,
    p: np.ndarray,
    p_d: np.ndarray,
    q_a: np.ndarray,
    q_d: np.ndarray,
    tau: np.ndarray,
    *,
    window_start_s: float,
) -> dict:
    """End-effector and joint tracking metrics.

    Args:
        t: (N,) s; p, p_d: (N, 2) m; q_a, q_d: (N, Na) rad; tau: (N, Na) N m.
        window_start_s: metrics marked "window" use samples with t >= this.

    Returns a dict of plain floats/lists (JSON-ready): ``ee_rms_error_m``, ``ee_max_error_m``
    (window), ``ee_rms_error_full_m``, ``ee_max_error_full_m`` (all of [0, T]), each
    ``{"x": .., "y": ..}``; ``joint_rms_error_rad`` (window); ``peak_torque_Nm``.
    """
    if t.size == 0:
        raise ValueError("tracking_metrics: no samples")
    window = t >= window_start_s
    if not np.any(window):
        raise ValueError(f"tracking_metrics: no samples at t >= {window_start_s} s")
    e = p - p_d

    def xy(values):
        return {"x": float(values[0]), "y": float(values[1])}

    return {
        "ee_rms_error_m": xy(rms(e[window])),
        "ee_max_error_m": xy(np.abs(e[window]).max(axis=0)),
        "ee_rms_error_full_m": xy(rms(e)),
        "ee_max_error_full_m": xy(np.abs(e).max(axis=0)),
        "joint_rms_error_rad": rms((q_a - q_d)[window]).tolist(),
        "peak_torque_Nm": np.abs(tau).max(axis=0).tolist(),
    }
