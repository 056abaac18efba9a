"""Task-space paths of the end-effector with exact analytic derivatives, and their joint reference.

The paper's two desired paths (Le & Kang 2014, section 5; docs/scenario.md#trajectories):

* :class:`LinearPath`: a straight segment with the quintic time scaling
  ``s(u) = 10 u^3 - 15 u^4 + 6 u^5``, ``u = clip(t / T, 0, 1)`` (rest to rest, held outside
  ``[0, T]``);
* :class:`CirclePath`: ``p(t) = c + R [cos(phase + w t), sin(phase + w t)]``.

Both return ``(p, pdot, pddot)`` (m, m/s, m/s^2) from ``evaluate(t)``. :func:`joint_reference`
maps a path to the desired active-joint motion ``(q_d, v_d, vdot_d)`` through the exact inverse
kinematics and the kinematic Jacobians (no finite differences), and :func:`check_path` rejects a
path that leaves the working mode's singularity-free workspace.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .kinematics import FiveBarKinematics

PathSample = tuple[np.ndarray, np.ndarray, np.ndarray]
"""(p, pdot, pddot): end-effector point (m), velocity (m/s) and acceleration (m/s^2), each (2,)."""


class TaskSpacePath(Protocol):
    """Anything with ``evaluate(t) -> (p, pdot, pddot)``."""

    def evaluate(self, t: float) -> PathSample: ...

    # Optional: ``evaluate_many(t) -> (P, Pdot, Pddot)``, arrays (N, 2) for times t (N,).
    # TrajectorySource uses it, when present, to tabulate the path in vectorised batches.


def _finite_point(owner: str, name: str, value: Sequence[float]) -> tuple[float, float]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{owner}.{name} = {value!r}: expected 2 finite numbers (m)")
    return (float(arr[0]), float(arr[1]))


def _finite(owner: str, name: str, value: float, *, positive: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name} = {value!r}: expected a number") from None
    if not math.isfinite(x) or (positive and x <= 0.0):
        expected = "a finite number > 0" if positive else "a finite number"
        raise ValueError(f"{owner}.{name} = {value!r}: expected {expected}")
    return x


def _times(t) -> np.ndarray:
    t = np.asarray(t, dtype=float).reshape(-1)
    if not np.all(np.isfinite(t)):
        raise ValueError(f"t = {t[~np.isfinite(t)][0]!r}: expected finite times (s)")
    return t


def _time(t: float) -> float:
    t = float(t)
    if not math.isfinite(t):
        raise ValueError(f"t = {t!r}: expected a finite time (s)")
    return t


@dataclass(frozen=True)
class LinearPath:
    """Straight line ``start -> end``, quintic rest-to-rest time scaling over ``duration_s``.

    ``p(t) = start + (end - start) s(u)``, ``s = 10 u^3 - 15 u^4 + 6 u^5``,
    ``u = clip(t / T, 0, 1)``: zero velocity and acceleration at both ends, held at ``start``
    for ``t < 0`` and at ``end`` for ``t > T``.
    """

    start: tuple[float, float]  # m, end-effector point at t <= 0
    end: tuple[float, float]  # m, end-effector point at t >= duration_s
    duration_s: float  # s, T > 0

    def __post_init__(self):
        object.__setattr__(self, "start", _finite_point("LinearPath", "start", self.start))
        object.__setattr__(self, "end", _finite_point("LinearPath", "end", self.end))
        object.__setattr__(
            self, "duration_s", _finite("LinearPath", "duration_s", self.duration_s, positive=True)
        )

    def evaluate(self, t: float) -> PathSample:
        """(p, pdot, pddot) at time ``t`` (s)."""
        T = self.duration_s
        u = min(max(_time(t) / T, 0.0), 1.0)
        s = u**3 * (10.0 + u * (-15.0 + 6.0 * u))
        ds = 30.0 * u**2 * (1.0 - u) ** 2  # ds/du
        dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)  # d^2 s/du^2
        a = np.array(self.start)
        d = np.array(self.end) - a
        return a + d * s, d * (ds / T), d * (dds / T**2)

    def evaluate_many(self, t) -> PathSample:
        """:meth:`evaluate` at each time of ``t`` (N,): arrays (N, 2), the same formulas."""
        T = self.duration_s
        u = np.clip(_times(t) / T, 0.0, 1.0)[:, None]
        s = u**3 * (10.0 + u * (-15.0 + 6.0 * u))
        ds = 30.0 * u**2 * (1.0 - u) ** 2
        dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
        a = np.array(self.start)
        d = np.array(self.end) - a
        return a + d * s, d * (ds / T), d * (dds / T**2)


@dataclass(frozen=True)
class CirclePath:
    """Circle ``p(t) = c + R [cos(phase + w t), sin(phase + w t)]``.

    The default phase pi/2 starts at the top of the circle (the paper's convention); a positive
    ``angular_rate_rad_s`` runs counter-clockwise.
    """

    center: tuple[float, float]  # m, circle centre c
    radius_m: float  # m, R > 0
    angular_rate_rad_s: float  # rad/s, w (any sign; 0 holds the start point)
    phase_rad: float = math.pi / 2  # rad, polar angle of p(0) about c

    def __post_init__(self):
        object.__setattr__(self, "center", _finite_point("CirclePath", "center", self.center))
        object.__setattr__(
            self, "radius_m", _finite("CirclePath", "radius_m", self.radius_m, positive=True)
        )
        object.__setattr__(
            self,
            "angular_rate_rad_s",
            _finite("CirclePath", "angular_rate_rad_s", self.angular_rate_rad_s),
        )
        object.__setattr__(self, "phase_rad", _finite("CirclePath", "phase_rad", self.phase_rad))

    def evaluate(self, t: float) -> PathSample:
        """(p, pdot, pddot) at time ``t`` (s)."""
        R, w = self.radius_m, self.angular_rate_rad_s
        phi = self.phase_rad + w * _time(t)
        radial = np.array([math.cos(phi), math.sin(phi)])
        tangent = np.array([-radial[1], radial[0]])
        return np.array(self.center) + R * radial, (R * w) * tangent, (-R * w * w) * radial

    def evaluate_many(self, t) -> PathSample:
        """:meth:`evaluate` at each time of ``t`` (N,): arrays (N, 2), the same formulas."""
        R, w = self.radius_m, self.angular_rate_rad_s
        phi = self.phase_rad + w * _times(t)
        radial = np.stack([np.cos(phi), np.sin(phi)], axis=1)
        tangent = np.stack([-radial[:, 1], radial[:, 0]], axis=1)
        return np.array(self.center) + R * radial, (R * w) * tangent, (-R * w * w) * radial


def check_path(
    kinematics: FiveBarKinematics,
    path: TaskSpacePath,
    duration_s: float,
    *,
    samples_per_s: float = 1000,
) -> None:
    """Raise ``ValueError`` at the first sample of ``[0, duration_s]`` outside the workspace.

    The path is sampled at ``ceil(duration_s * samples_per_s) + 1`` equally spaced times
    (both ends included). A sample fails when ``kinematics.inverse_kinematics_full`` rejects
    it: unreachable in the working mode, or a singularity margin below
    ``kinematics.min_margin``. The message names the time, the point and the reason.
    """
    duration_s = _finite("check_path", "duration_s", duration_s)
    if duration_s < 0.0:
        raise ValueError(f"check_path.duration_s = {duration_s!r}: expected a duration >= 0 s")
    samples_per_s = _finite("check_path", "samples_per_s", samples_per_s, positive=True)
    n = math.ceil(duration_s * samples_per_s)
    for t in np.linspace(0.0, duration_s, n + 1):
        p = path.evaluate(float(t))[0]
        try:
            kinematics.inverse_kinematics_full(p)
        except ValueError as err:
            raise ValueError(
                f"path leaves the workspace at t = {t:.6g} s, p = ({p[0]:.6g}, {p[1]:.6g}) m: {err}"
            ) from err


def joint_reference(
    kinematics: FiveBarKinematics, path: TaskSpacePath, t: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Desired active-joint motion ``(q_d, v_d, vdot_d)`` (rad, rad/s, rad/s^2) at time ``t``.

    ``q_d`` is the exact inverse kinematics of ``p_d(t)``; differentiating ``p = f(q_a)`` gives
    ``pdot = J_E v_a`` and ``pddot = J_E vdot_a + Jdot_E v_a``, so
    ``v_d = J_E^-1 pdot_d`` and ``vdot_d = J_E^-1 (pddot_d - Jdot_E v_d)``.
    Raises ``ValueError`` (from the inverse kinematics) when ``p_d(t)`` is outside the workspace.
    """
    return kinematics.joint_motion(*path.evaluate(t))
