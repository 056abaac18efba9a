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

PathSample = tuple[np.ndarray, np.ndarray, np.ndarray]
"""(p, pdot, pddot): task coordinates (m; phi rad), their velocity and acceleration, each (n,).

The task coordinates are the mechanism's (``x, y`` for the five-bar, ``x, y, phi`` for the
3-RRR, ``x, y, z`` for the Delta)."""


class TaskSpacePath(Protocol):
    """Anything with ``evaluate(t) -> (p, pdot, pddot)``."""

    def evaluate(self, t: float) -> PathSample: ...

    # Optional: ``evaluate_many(t) -> (P, Pdot, Pddot)``, arrays (N, 2) for times t (N,).
    # TrajectorySource uses it, when present, to tabulate the path in vectorised batches.


def _finite_point(owner: str, name: str, value: Sequence[float]) -> tuple[float, ...]:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1 or not (2 <= arr.size <= 3) or not np.all(np.isfinite(arr)):
        raise ValueError(
            f"{owner}.{name} = {value!r}: expected 2 or 3 finite numbers (m; phi in rad)"
        )
    return tuple(float(x) for x in arr)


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

    start: tuple[float, ...]  # m (phi: rad), task coordinates at t <= 0
    end: tuple[float, ...]  # m (phi: rad), task coordinates at t >= duration_s
    duration_s: float  # s, T > 0

    def __post_init__(self):
        object.__setattr__(self, "start", _finite_point("LinearPath", "start", self.start))
        object.__setattr__(self, "end", _finite_point("LinearPath", "end", self.end))
        if len(self.start) != len(self.end):
            raise ValueError(
                f"LinearPath.end = {list(self.end)}: expected {len(self.start)} numbers, as start"
            )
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
        """:meth:`evaluate` at each time of ``t`` (N,): arrays (N, n), the same formulas."""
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
    """Circle ``p(t) = c + R [cos(phase + w t), sin(phase + w t)]`` in the first two task
    coordinates (x, y); a third coordinate (the 3-RRR's phi, the Delta's z) is held at the
    centre's.

    With ``axis`` (three translation coordinates x, y, z only) the circle lies in the plane
    through ``c`` normal to it: ``p = c + R (cos u e1 + sin u e2)``, ``u = phase + w t``, with
    ``e1`` world x projected on the plane (world y if the axis is along x) and
    ``e2 = axis x e1``; the axis (0, 0, 1) is the default circle in x-y.

    The default phase pi/2 starts at the top of the circle (the paper's convention); a positive
    ``angular_rate_rad_s`` runs counter-clockwise (about the axis).
    """

    center: tuple[float, ...]  # m (phi: rad), circle centre c (2 or 3 task coordinates)
    radius_m: float  # m, R > 0
    angular_rate_rad_s: float  # rad/s, w (any sign; 0 holds the start point)
    phase_rad: float = math.pi / 2  # rad, polar angle of p(0) about c
    axis: tuple[float, float, float] | None = None  # the plane's normal (x, y, z tasks only)

    def __post_init__(self):
        name = type(self).__name__
        object.__setattr__(self, "center", _finite_point(name, "center", self.center))
        object.__setattr__(
            self, "radius_m", _finite(name, "radius_m", self.radius_m, positive=True)
        )
        object.__setattr__(
            self,
            "angular_rate_rad_s",
            _finite(name, "angular_rate_rad_s", self.angular_rate_rad_s),
        )
        object.__setattr__(self, "phase_rad", _finite(name, "phase_rad", self.phase_rad))
        if self.axis is not None:
            n = np.asarray(self.axis, dtype=float)
            if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) == 0:
                raise ValueError(
                    f"{name}.axis = {self.axis!r}: expected three finite numbers, not all 0"
                )
            if len(self.center) != 3:
                raise ValueError(
                    f"{name}.axis needs a centre of 3 coordinates (x, y, z), got "
                    f"{list(self.center)}"
                )
            n = n / np.linalg.norm(n)
            e1 = np.array([1.0, 0.0, 0.0]) - n[0] * n
            if np.linalg.norm(e1) < 1e-6:
                e1 = np.array([0.0, 1.0, 0.0]) - n[1] * n
            e1 /= np.linalg.norm(e1)
            object.__setattr__(self, "axis", tuple(float(x) for x in n))
            object.__setattr__(self, "_basis", (e1, np.cross(n, e1), n))

    def _rise(self, t):
        """(s, sdot, sddot): the motion along the axis (or of the third coordinate): none."""
        return 0.0, 0.0, 0.0

    def evaluate(self, t: float) -> PathSample:
        """(p, pdot, pddot) at time ``t`` (s)."""
        R, w = self.radius_m, self.angular_rate_rad_s
        t = _time(t)
        phi = self.phase_rad + w * t
        if self.axis is not None:
            e1, e2, n = self._basis
            c, s_ = math.cos(phi), math.sin(phi)
            radial, tangent = c * e1 + s_ * e2, -s_ * e1 + c * e2
            a, ad, add = self._rise(t)
            return (np.array(self.center) + R * radial + a * n, (R * w) * tangent + ad * n,
                    (-R * w * w) * radial + add * n)
        radial = np.array([math.cos(phi), math.sin(phi)])
        tangent = np.array([-radial[1], radial[0]])
        p = np.array(self.center[:2]) + R * radial
        pd, pdd = (R * w) * tangent, (-R * w * w) * radial
        if len(self.center) == 2:
            return p, pd, pdd
        a, ad, add = self._rise(t)
        return np.r_[p, self.center[2] + a], np.r_[pd, ad], np.r_[pdd, add]

    def evaluate_many(self, t) -> PathSample:
        """:meth:`evaluate` at each time of ``t`` (N,): arrays (N, n), the same formulas."""
        t = _times(t)
        if self.axis is not None or len(self.center) == 3:
            samples = [self.evaluate(float(tk)) for tk in t]
            return tuple(np.array([sample[k] for sample in samples]) for k in range(3))
        R, w = self.radius_m, self.angular_rate_rad_s
        phi = self.phase_rad + w * t
        radial = np.stack([np.cos(phi), np.sin(phi)], axis=1)
        tangent = np.stack([-radial[:, 1], radial[:, 0]], axis=1)
        return np.array(self.center) + R * radial, (R * w) * tangent, (-R * w * w) * radial


@dataclass(frozen=True)
class HelixPath(CirclePath):
    """Helix: the circle of :class:`CirclePath`, moving along its axis (default: the third
    coordinate) at a constant rate, ``pitch`` per lap: ``s(t) = pitch (w t) / (2 pi)``.

    For the Delta a helix along z (pitch in m per lap); on the 3-RRR the platform turns
    (pitch in rad per lap).
    """

    pitch: float = 0.0  # m per lap (2 pi rad of the circle) along the axis (phi: rad)

    def __post_init__(self):
        super().__post_init__()
        if len(self.center) != 3:
            raise ValueError(
                f"HelixPath.center = {list(self.center)}: expected 3 task coordinates"
            )
        object.__setattr__(self, "pitch", _finite("HelixPath", "pitch", self.pitch))

    def _rise(self, t):
        rate = self.pitch * self.angular_rate_rad_s / (2.0 * math.pi)
        return rate * t, rate, 0.0


class SplinePath:
    """A C2 cubic spline through waypoints at given times, rest to rest.

    Timing law: the waypoint ``k`` is reached at ``times_s[k]`` (strictly increasing, the
    first >= 0); between them each coordinate is the cubic spline with continuous first and
    second derivatives (Drake's ``PiecewisePolynomial.CubicWithContinuousSecondDerivatives``)
    with zero velocity at the first and the last waypoint. The path is held at the first
    waypoint before ``times_s[0]`` and at the last after ``times_s[-1]`` (zero velocity and
    acceleration there; the acceleration jumps at both ends, as a clamped cubic spline's does).
    """

    def __init__(self, waypoints, times_s):
        from pydrake.trajectories import PiecewisePolynomial

        points = np.asarray(waypoints, dtype=float)
        times = np.asarray(times_s, dtype=float)
        if points.ndim != 2 or not (2 <= points.shape[1] <= 3) or points.shape[0] < 2:
            raise ValueError(
                f"SplinePath.waypoints = {np.asarray(waypoints).tolist()}: expected at least 2 "
                "waypoints of 2 or 3 task coordinates each"
            )
        if not np.all(np.isfinite(points)):
            raise ValueError(f"SplinePath.waypoints = {points.tolist()}: not all finite")
        if times.shape != (points.shape[0],) or not np.all(np.isfinite(times)):
            raise ValueError(
                f"SplinePath.times_s = {np.asarray(times_s).tolist()}: expected "
                f"{points.shape[0]} finite times (one a waypoint)"
            )
        if times[0] < 0 or np.any(np.diff(times) <= 0):
            raise ValueError(
                f"SplinePath.times_s = {times.tolist()}: expected strictly increasing times >= 0 s"
            )
        n = points.shape[1]
        self.waypoints = points
        self.times_s = times
        zero = np.zeros((n, 1))
        self._pp = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            times, points.T, zero, zero
        )
        self._d1 = self._pp.derivative(1)
        self._d2 = self._pp.derivative(2)

    def evaluate(self, t: float) -> PathSample:
        """(p, pdot, pddot) at time ``t`` (s)."""
        t = _time(t)
        t0, t1 = self.times_s[0], self.times_s[-1]
        if t <= t0 or t >= t1:
            p = self.waypoints[0 if t <= t0 else -1].copy()
            return p, np.zeros_like(p), np.zeros_like(p)
        return (
            self._pp.value(t).ravel(),
            self._d1.value(t).ravel(),
            self._d2.value(t).ravel(),
        )


def check_path(
    kinematics,
    path: TaskSpacePath,
    duration_s: float,
    *,
    samples_per_s: float = 1000,
) -> None:
    """Raise ``ValueError`` at the first sample of ``[0, duration_s]`` outside the workspace.

    The path is sampled at ``ceil(duration_s * samples_per_s) + 1`` equally spaced times
    (both ends included). A sample fails when ``kinematics.inverse_kinematics`` (a mechanism's
    path kinematics) rejects it: unreachable in the working mode, or nearer a singularity
    than the mechanism's margins. The message names the time, the point and the reason.
    Where the kinematics solve batches (``joint_motion_batch``) and the path evaluates many
    times at once, the samples are solved as one batch first and only those it rejects are
    tried on their own.
    """
    duration_s = _finite("check_path", "duration_s", duration_s)
    if duration_s < 0.0:
        raise ValueError(f"check_path.duration_s = {duration_s!r}: expected a duration >= 0 s")
    samples_per_s = _finite("check_path", "samples_per_s", samples_per_s, positive=True)
    n = math.ceil(duration_s * samples_per_s)
    times = np.linspace(0.0, duration_s, n + 1)
    suspects = times
    if hasattr(kinematics, "joint_motion_batch") and hasattr(path, "evaluate_many"):
        # one batch (vectorised, or the compiled model's), then each sample it rejects on its
        # own: the batch also rejects what only the joint velocities cannot follow
        P, Pd, Pdd = path.evaluate_many(times)
        ok = kinematics.joint_motion_batch(P, Pd, Pdd)[3]
        suspects = times[~np.asarray(ok, dtype=bool)]
    for t in suspects:
        p = path.evaluate(float(t))[0]
        try:
            kinematics.inverse_kinematics(p)
        except ValueError as err:
            point = ", ".join(f"{x:.6g}" for x in p)
            raise ValueError(
                f"path leaves the workspace at t = {t:.6g} s, p = ({point}) m: {err}"
            ) from err


def joint_reference(
    kinematics, path: TaskSpacePath, t: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Desired active-joint motion ``(q_d, v_d, vdot_d)`` (rad, rad/s, rad/s^2) at time ``t``.

    ``q_d`` is the exact inverse kinematics of ``p_d(t)``; differentiating ``p = f(q_a)`` gives
    ``pdot = J_E v_a`` and ``pddot = J_E vdot_a + Jdot_E v_a``, so
    ``v_d = J_E^-1 pdot_d`` and ``vdot_d = J_E^-1 (pddot_d - Jdot_E v_d)``.
    Raises ``ValueError`` (from the inverse kinematics) when ``p_d(t)`` is outside the workspace.
    """
    return kinematics.joint_motion(*path.evaluate(t))
