"""TrajectorySource: the desired active-joint motion of a task-space path, by exact IK."""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Demultiplexer

from ..mechanisms.paths import TaskSpacePath

OUTPUTS = ("q_d", "v_d", "vdot_d", "p_d")


class TrajectorySource(Diagram):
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

    ``kinematics`` is the mechanism's path kinematics (``mechanism.kinematics``): anything
    with ``joint_motion(p, pdot, pddot) -> (q_a, v_a, vdot_a)`` and ``joint_motion_batch``;
    the five-bar's closed form
    (:class:`~drake_rbfn.mechanisms.fivebar.kinematics.FiveBarKinematics`) vectorises the
    batch, the numeric kinematics of other mechanisms
    (:class:`~drake_rbfn.mechanisms.kinematics.PathKinematics`) solve time by time, each from
    the previous solution.

    Every output is a function of time only (see
    :func:`drake_rbfn.mechanisms.paths.joint_reference`).
    Construction evaluates the path at t = 0, so a path that starts outside the workspace is
    rejected with ``ValueError``; a later excursion raises from the output calculation (run
    :func:`drake_rbfn.mechanisms.paths.check_path` first to catch it before a simulation).

    ``grid_period_s``, when given, is the spacing of the times the simulator will ask for
    (e.g. half the plant step: RK3 evaluates the derivatives at t, t + h/2 and t + h, or
    the sample period of a sampled controller). The exact inverse kinematics is then
    computed ahead (``kinematics.joint_motion_batch``: vectorised for the five-bar; time
    after time from the previous solution for the others, by the compiled model where the
    mechanism has one; needs the path's ``evaluate_many``), and a time within 16 ulps of a
    grid time gets that grid time's values (a difference of ~1e-15 |v_d| rad, i.e.
    rounding). With ``duration_s`` too, every grid time of ``[0, duration_s]`` (and two
    more) is tabulated at construction, before a run starts, so no step of a real-time loop
    computes inverse kinematics, and a grid time the kinematics reject is a one-line
    ``ValueError`` then (the time and the reason). Without it, ``BATCH`` grid times are
    tabulated at a time as they are asked for (the shorter ``batch_size`` of
    :class:`~drake_rbfn.mechanisms.kinematics.PathKinematics` through MultibodyPlant). Any
    other time, and a batch's rejected grid time, is computed on its own as without the grid,
    so the values never depend on whether a time was on the grid beyond rounding.

    Structure: one LeafSystem, :class:`DesiredMotion`, computes all four at a time into one
    output ``[q_d; v_d; vdot_d; p_d]``, which Drake caches per time; a ``Demultiplexer``
    splits it into the named ports. So the simulator crosses into Python once per distinct
    time it asks for (three per plant step under RK3), not once per port.
    """

    def __init__(
        self,
        kinematics,
        path: TaskSpacePath,
        *,
        grid_period_s: float | None = None,
        duration_s: float | None = None,
    ):
        super().__init__()
        motion = DesiredMotion(kinematics, path, grid_period_s=grid_period_s,
                               duration_s=duration_s)
        builder = DiagramBuilder()
        builder.AddNamedSystem("motion", motion)
        split = builder.AddNamedSystem("split", Demultiplexer(list(motion.sizes)))
        builder.Connect(motion.get_output_port(), split.get_input_port())
        for k, name in enumerate(OUTPUTS):
            builder.ExportOutput(split.get_output_port(k), name)
        builder.BuildInto(self)
        self._motion = motion

    def values(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(q_d, v_d, vdot_d, p_d) at time ``t`` (s); copies, safe to modify."""
        return self._motion.values(t)


class DesiredMotion(LeafSystem):
    """The desired motion of :class:`TrajectorySource` as one output ``desired`` =
    ``[q_d; v_d; vdot_d; p_d]`` (sizes :attr:`sizes`), a function of time only."""

    BATCH = 2000  # grid times per vectorised batch (kinematics may ask for fewer: batch_size)

    def __init__(
        self,
        kinematics,
        path: TaskSpacePath,
        *,
        grid_period_s: float | None = None,
        duration_s: float | None = None,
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
        self._batch = int(getattr(kinematics, "batch_size", self.BATCH))  # grid times a batch
        self._batches: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # two newest: rows, ok
        p, pdot, pddot = path.evaluate(0.0)  # raises for a start outside the workspace
        q_d, _, _ = kinematics.joint_motion(p, pdot, pddot)
        na = np.asarray(q_d).size
        self.sizes = (na, na, na, np.asarray(p).size)  # of q_d, v_d, vdot_d, p_d
        self.DeclareVectorOutputPort(
            "desired",
            BasicVector(sum(self.sizes)),
            self._calc,
            prerequisites_of_calc={self.time_ticket()},
        )
        self._whole = False  # True: one batch holds every grid time of the run
        if self._grid_period is not None and duration_s is not None:
            self._tabulate_run(float(duration_s))

    def _tabulate_run(self, duration_s: float) -> None:
        """Every grid time of ``[0, duration_s]`` and two beyond it, as one batch; a rejected
        one is the kinematics' own one-line error, with its time."""
        if not (math.isfinite(duration_s) and duration_s >= 0):
            raise ValueError(f"TrajectorySource duration_s = {duration_s!r}: expected >= 0 s")
        self._batch = int(math.ceil(duration_s / self._grid_period - 1e-9)) + 3
        rows, ok = self._tabulate(0)
        if not ok.all():
            t = float(np.flatnonzero(~ok)[0]) * self._grid_period
            p, pdot, pddot = self._path.evaluate(t)
            try:
                self._kinematics.joint_motion(p, pdot, pddot)
            except ValueError as error:
                raise ValueError(f"the desired motion at t = {t:.6g} s: {error}") from None
            raise ValueError(f"the desired motion at t = {t:.6g} s was rejected by the batch "
                             "but not on its own (a singularity margin at its edge)")
        self._whole = True

    def _row(self, t: float) -> np.ndarray:
        """[q_d, v_d, vdot_d, p_d] at ``t``: a tabulated row (read-only) or a new array."""
        t = float(t)
        row = self._grid_row(t) if self._grid_period is not None else None
        if row is None:
            p, pdot, pddot = self._path.evaluate(t)
            q_d, v_d, vdot_d = self._kinematics.joint_motion(p, pdot, pddot)
            row = np.concatenate([q_d, v_d, vdot_d, np.asarray(p, dtype=float)])
        return row

    def _grid_row(self, t: float):
        """The tabulated row at ``t`` if it is (to 16 ulps) a valid grid time, else None."""
        k = round(t / self._grid_period)
        if k < 0 or abs(t - k * self._grid_period) > 16.0 * math.ulp(t):
            return None
        b, i = divmod(k, self._batch)
        if self._whole and b > 0:  # beyond the run's table: on its own
            return None
        batch = self._batches.get(b)
        if batch is None:
            batch = self._tabulate(b)
        rows, ok = batch
        return rows[i] if ok[i] else None

    def _tabulate(self, b: int) -> tuple[np.ndarray, np.ndarray]:
        """Batch ``b``: rows [q_d, v_d, vdot_d, p_d] at the batch's grid times (``_batch`` of
        them from ``b _batch``)."""
        k = np.arange(b * self._batch, (b + 1) * self._batch)
        P, Pd, Pdd = self._path.evaluate_many(k * self._grid_period)
        q, v, vdot, ok = self._kinematics.joint_motion_batch(P, Pd, Pdd)
        rows = np.concatenate([q, v, vdot, P], axis=1)
        rows.flags.writeable = False  # rows are handed out (SetFromVector copies)
        if len(self._batches) >= 2:  # time moves forward: keep the newest two batches
            del self._batches[min(self._batches)]
        self._batches[b] = (rows, ok)
        return rows, ok

    def values(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(q_d, v_d, vdot_d, p_d) at time ``t`` (s); copies, safe to modify."""
        row = self._row(t)
        ends = np.cumsum(self.sizes)
        return tuple(row[end - n : end].copy() for n, end in zip(self.sizes, ends, strict=True))

    def _calc(self, context, output) -> None:
        output.SetFromVector(self._row(context.get_time()))  # SetFromVector copies
