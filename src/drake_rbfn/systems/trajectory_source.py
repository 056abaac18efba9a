"""TrajectorySource: the desired active-joint motion of a task-space path, by exact IK."""

from __future__ import annotations

import functools
import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from ..trajectories import TaskSpacePath


class TrajectorySource(LeafSystem):
    """Desired joint position, velocity and acceleration of a task-space path.

    .. pydrake_system::

        name: TrajectorySource
        output_ports:
        - q_d
        - v_d
        - vdot_d
        - p_d

    Ports:
        q_d (Na): rad, active-joint angles, the exact inverse kinematics of ``p_d(t)``.
        v_d (Na): rad/s, ``J_E^-1 pdot_d``.
        vdot_d (Na): rad/s^2, ``J_E^-1 (pddot_d - Jdot_E v_d)``.
        p_d (n): the task coordinates ``p_d(t)`` of the path (m; phi in rad): n = 2 for the
            five-bar (x, y), 3 for the 3-RRR (x, y, phi) and the Delta (x, y, z).

    ``kinematics`` is the mechanism model's (``model.kinematics``): anything with
    ``joint_motion(p, pdot, pddot) -> (q_a, v_a, vdot_a)``; the five-bar's closed form
    (:class:`~drake_rbfn.kinematics.FiveBarKinematics`) also has ``joint_motion_batch``, the
    numeric kinematics of other mechanisms (:class:`~drake_rbfn.model.PathKinematics`) solve
    time by time, each from the previous solution.

    Every output is a function of time only (see :func:`drake_rbfn.trajectories.joint_reference`).
    Construction evaluates the path at t = 0, so a path that starts outside the workspace is
    rejected with ``ValueError``; a later excursion raises from the output calculation (run
    :func:`drake_rbfn.trajectories.check_path` first to catch it before a simulation).

    ``grid_period_s``, when given, is the spacing of the times the simulator will ask for
    (e.g. half the plant step: RK3 evaluates the derivatives at t, t + h/2 and t + h). The
    exact inverse kinematics is then computed ahead, in vectorised batches of ``BATCH`` grid
    times (:meth:`~drake_rbfn.kinematics.FiveBarKinematics.joint_motion_batch`, needs the path's
    ``evaluate_many``), and a time within 16 ulps of a grid time gets that grid time's values
    (a difference of ~1e-15 |v_d| rad, i.e. rounding). Any other time, and a grid time the
    batch rejects, is computed on its own as without the grid, so the values never depend on
    whether a time was on the grid beyond rounding.
    """

    BATCH = 2000  # grid times per vectorised batch

    def __init__(
        self,
        kinematics,
        path: TaskSpacePath,
        *,
        grid_period_s: float | None = None,
    ):
        super().__init__()
        self._kinematics = kinematics
        self._path = path
        if grid_period_s is not None and not (
            math.isfinite(grid_period_s) and grid_period_s > 0
        ):
            raise ValueError(
                f"TrajectorySource grid_period_s = {grid_period_s!r}: expected a period > 0 s"
            )
        use_grid = (
            grid_period_s is not None
            and hasattr(path, "evaluate_many")
            and hasattr(kinematics, "joint_motion_batch")
        )
        self._grid_period = float(grid_period_s) if use_grid else None
        self._batches: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # two newest: rows, ok
        # The four outputs are pure functions of time, so values computed for one time are
        # valid for any context at that time. Keeping the last (t, values) lets the four output
        # calculations of one time step share one inverse kinematics solve instead of four.
        # (t, values) is one attribute, replaced in a single assignment, so a reader never
        # sees the values of one time paired with another time.
        self._cache: tuple[float, tuple[np.ndarray, ...]] | None = None
        q_d, _, _, p_d = self.values(0.0)
        na, nt = q_d.size, p_d.size
        for name, size, index in (
            ("q_d", na, 0),
            ("v_d", na, 1),
            ("vdot_d", na, 2),
            ("p_d", nt, 3),
        ):
            self.DeclareVectorOutputPort(
                name,
                BasicVector(size),
                functools.partial(self._calc, index),
                prerequisites_of_calc={self.time_ticket()},
            )

    def _values(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        t = float(t)
        cache = self._cache
        if cache is None or cache[0] != t:
            values = self._grid_values(t) if self._grid_period is not None else None
            if values is None:
                p, pdot, pddot = self._path.evaluate(t)
                q_d, v_d, vdot_d = self._kinematics.joint_motion(p, pdot, pddot)
                values = (q_d, v_d, vdot_d, np.asarray(p, dtype=float))
            cache = (t, values)
            self._cache = cache
        return cache[1]

    def _grid_values(self, t: float):
        """The tabulated values at ``t`` if it is (to 16 ulps) a valid grid time, else None."""
        k = round(t / self._grid_period)
        if k < 0 or abs(t - k * self._grid_period) > 16.0 * math.ulp(t):
            return None
        b, i = divmod(k, self.BATCH)
        batch = self._batches.get(b)
        if batch is None:
            batch = self._tabulate(b)
        rows, ok = batch
        if not ok[i]:
            return None
        row = rows[i]
        return tuple(row[part] for part in self._slices)

    def _tabulate(self, b: int) -> tuple[np.ndarray, np.ndarray]:
        """Batch ``b``: rows [q_d, v_d, vdot_d, p_d] at grid times b BATCH ... (b + 1) BATCH - 1."""
        k = np.arange(b * self.BATCH, (b + 1) * self.BATCH)
        P, Pd, Pdd = self._path.evaluate_many(k * self._grid_period)
        q, v, vdot, ok = self._kinematics.joint_motion_batch(P, Pd, Pdd)
        na, nt = q.shape[1], P.shape[1]
        self._slices = (slice(0, na), slice(na, 2 * na), slice(2 * na, 3 * na),
                        slice(3 * na, 3 * na + nt))
        rows = np.concatenate([q, v, vdot, P], axis=1)
        rows.flags.writeable = False  # rows are shared by the outputs (SetFromVector copies)
        if len(self._batches) >= 2:  # time moves forward: keep the newest two batches
            del self._batches[min(self._batches)]
        self._batches[b] = (rows, ok)
        return rows, ok

    def values(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(q_d, v_d, vdot_d, p_d) at time ``t`` (s); copies, safe to modify."""
        return tuple(x.copy() for x in self._values(t))

    def _calc(self, index: int, context, output) -> None:
        output.SetFromVector(self._values(context.get_time())[index])  # SetFromVector copies
