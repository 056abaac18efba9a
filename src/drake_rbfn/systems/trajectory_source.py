"""TrajectorySource: the desired active-joint motion of a task-space path, by exact IK."""

from __future__ import annotations

import functools

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from ..kinematics import FiveBarKinematics
from ..trajectories import TaskSpacePath


class TrajectorySource(LeafSystem):
    """Desired joint position, velocity and acceleration of an end-effector path.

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
        p_d (2): m, the end-effector point ``p_d(t)`` of the path.

    Every output is a function of time only (see :func:`drake_rbfn.trajectories.joint_reference`).
    Construction evaluates the path at t = 0, so a path that starts outside the workspace is
    rejected with ``ValueError``; a later excursion raises from the output calculation (run
    :func:`drake_rbfn.trajectories.check_path` first to catch it before a simulation).
    """

    def __init__(self, kinematics: FiveBarKinematics, path: TaskSpacePath):
        super().__init__()
        self._kinematics = kinematics
        self._path = path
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
            p, pdot, pddot = self._path.evaluate(t)
            q_d, v_d, vdot_d = self._kinematics.joint_motion(p, pdot, pddot)
            cache = (t, (q_d, v_d, vdot_d, np.asarray(p, dtype=float)))
            self._cache = cache
        return cache[1]

    def values(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(q_d, v_d, vdot_d, p_d) at time ``t`` (s); copies, safe to modify."""
        return tuple(x.copy() for x in self._values(t))

    def _calc(self, index: int, context, output) -> None:
        output.SetFromVector(self._values(context.get_time())[index])  # SetFromVector copies
