"""Kinematics of any closed-chain mechanism from its open-chain MultibodyPlant, by Newton.

The mechanism is its spanning tree (the plant, constraints removed) plus loop closures
``H(q) = p_P(q) - p_Q(q) = 0`` (ball constraints: point P of body A on point Q of body B, three
rows each). The generalized positions ``q`` split into active ``q_a`` (the actuated joints, in
the description's order) and passive ``q_p``; the velocities ``v`` likewise into ``v_a`` and
``v_p``. Position and velocity indices are kept apart (``active_q_index`` /
``active_v_index``, ...) and every Newton step is taken in velocity coordinates and mapped
to positions with ``MultibodyPlant.MapVelocityToQDot``, so joints with ``qdot != v`` work too.

* forward kinematics: given ``q_a``, solve ``H(q) = 0`` for ``q_p`` (Newton, rank-aware
  pseudo-inverse of ``J_p = dH/dv_p``: a planar loop closed by a ball constraint has a zero z
  row, a hinge made of two ball constraints a redundant one), continuing from the previous
  solution (and in small steps of ``q_a`` when it jumps) so the assembly mode is kept;
* inverse kinematics: given task coordinates ``x``, solve ``[H(q); x(q) - x] = 0`` for all
  joints, by continuation along a straight task-space line from the reference configuration
  (the working mode) or a given guess;
* ``velocity_map`` ``Psi = dv/dv_a`` (``v_p = -J_p^+ J_a v_a``), the task Jacobian
  ``J_x = J_task Psi`` (``xdot = J_x v_a``) and its rate term ``Jdot_x v_a``
  (``xddot = J_x vdot_a + Jdot_x v_a``);
* singularity measures in [0, 1] (1 = isotropic, 0 = singular):

  - type II (parallel): the inverse condition number ``s_min / s_max`` of ``J_p = dH/dv_p``.
    It vanishes where the passive joints cannot be solved for (an uncontrollable motion with
    the actuators locked);
  - type I (serial): the inverse condition number of the inverse-kinematics Jacobian
    ``K = [dH/dv; dx/dv]`` (all joints). It vanishes where a closed-chain motion leaves the task
    coordinates unchanged (a leg stretched or folded).

  On the five-bar (see :mod:`drake_rbfn.mechanisms.fivebar.kinematics`):
  ``J_p = [l12 n1, -l22 n2]`` with ``n_i`` the normals of the distal links, so with
  ``l12 = l22`` the type II measure is ``tan(delta / 2)`` with ``delta`` the distal links'
  angle folded into [0, pi/2], and the closed form's margin is
  ``|sin(theta_p1 - theta_p2)| = 2 m / (1 + m^2)`` for measure ``m`` (``~ 2 m`` near the
  singularity). ``K`` is block-diagonal in the two serial chains, so
  ``|det K| = l11 l12 |sin p1| l21 l22 |sin p2|``: the type I measure vanishes exactly where
  a margin ``|sin p_i|`` does, and is proportional to the smaller one near it. The measures
  mix units where the coordinates do (rad and m), so the margins that bound them are given
  per mechanism (its description).

Task coordinates are named ``x``, ``y``, ``z`` (the world position of the task point, m) and
``phi`` (the task body's rotation about world z, rad: for planar mechanisms in the xy plane,
``phidot = w_z``).

Errors are one-line ``ValueError``\\s naming the value: an unreachable point, a start at a
singularity, an assembly Newton cannot close.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

from .urdf import LoopClosure

TASK_COORDINATES = {("x", "y"), ("x", "y", "phi"), ("x", "y", "z")}
_AXES = {"x": 0, "y": 1, "z": 2}


IDENTITY_ROTATION = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class TaskSpec:
    """The controlled point: ``point_m`` fixed in ``body``, and which coordinates are tracked.

    The coordinates are those of the task frame T: the point's position in T (``x``, ``y``,
    ``z``, m) and the body's rotation about T's z (``phi``, rad). T is given by its rotation
    ``R_WT`` (row-major, 9 numbers) and origin ``p_WT`` in the world; the default is the world
    frame. A planar mechanism moves in T's x-y plane.
    """

    body: str
    point_m: tuple[float, float, float]
    coordinates: tuple[str, ...]
    frame_rotation: tuple[float, ...] = IDENTITY_ROTATION  # R_WT, row-major
    frame_origin_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # p_WT, m


@dataclass(frozen=True)
class SingularityMeasure:
    """Inverse condition numbers (1 = far from a singularity, 0 = at one)."""

    type1: float  # of the inverse-kinematics Jacobian [dH/dv; dx/dv]
    type2: float  # of dH/dv_p

    @property
    def minimum(self) -> float:
        return min(self.type1, self.type2)


def _pinv_and_measure(A: np.ndarray, rank: int, rcond: float = 1e-10):
    """(pseudo-inverse of A, s_rank / s_1) from one SVD; singular values below ``rcond`` x the
    largest (redundant rows) are dropped from the inverse."""
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    keep = s > rcond * s[0] if s.size and s[0] > 0 else np.zeros(s.shape, bool)
    inv = np.zeros_like(s)
    inv[keep] = 1.0 / s[keep]
    measure = float(s[rank - 1] / s[0]) if len(s) >= rank and s[0] > 0 else 0.0
    return (Vt.T * inv) @ U.T, measure


def _pinv(A: np.ndarray, rcond: float = 1e-10) -> np.ndarray:
    """Pseudo-inverse ignoring singular values below ``rcond`` x the largest (redundant rows)."""
    return np.linalg.pinv(A, rcond=rcond)


def _inverse_condition(A: np.ndarray, rank: int) -> float:
    """s_rank / s_1: the smallest of the ``rank`` expected singular values over the largest."""
    s = np.linalg.svd(A, compute_uv=False)
    if len(s) < rank or s[0] == 0.0:
        return 0.0
    return float(s[rank - 1] / s[0])


def _fmt(x) -> str:
    return "[" + ", ".join(f"{v:.6g}" for v in np.ravel(x)) + "]"


class NumericKinematics:
    """Forward/inverse kinematics, task Jacobian and singularity measures of a closed chain.

    Args:
        plant: finalized open-chain plant (no constraints).
        loop_closures: the ball constraints that close the loops (at least one).
        active_joints: the actuated joints, in the order of ``q_a`` (one DoF each).
        task: the controlled point and coordinates (:data:`TASK_COORDINATES`).
        reference_positions: plant positions (approximately closed) that pick the working
            and assembly mode; assembled by forward kinematics at construction.
        min_type1, min_type2: smallest accepted singularity measures; inverse kinematics
            checks both, forward kinematics the type II measure.
        tolerance_m: residual at which Newton stops (max norm, m); a residual at most 1000
            times larger is accepted when Newton stalls on rounding.
        max_active_step: forward kinematics moves ``q_a`` from the previous solution in
            steps no larger than this (rad or m, max norm), to stay on the branch.
        max_task_step: inverse kinematics moves along the task line in steps no larger than
            this (m or rad, max norm).

    The object keeps the last forward-kinematics solution as the start of the next one; give
    ``guess=`` to start elsewhere.
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        loop_closures: Sequence[LoopClosure],
        active_joints: Sequence[str],
        task: TaskSpec,
        reference_positions,
        *,
        min_type1: float = 0.0,
        min_type2: float = 0.0,
        tolerance_m: float = 1e-14,
        max_iterations: int = 30,
        max_active_step: float = 0.2,
        max_task_step: float = 0.05,
        name: str = "mechanism",
    ):
        self.plant = plant
        self.name = name
        if not loop_closures:
            raise ValueError(
                f"{name}: no loop closure: expected <drake:ball_constraint> elements in the "
                "URDF or loop_closures in the description"
            )
        coordinates = tuple(task.coordinates)
        if coordinates not in TASK_COORDINATES:
            expected = " or ".join(str(list(c)) for c in sorted(TASK_COORDINATES))
            raise ValueError(f"{name}: task coordinates = {list(coordinates)}: expected {expected}")
        self.task = task
        self.coordinates = coordinates
        self.num_task = len(coordinates)
        self.context = plant.CreateDefaultContext()
        self._world = plant.world_frame()
        n_q, n_v = plant.num_positions(), plant.num_velocities()
        self.active_joints = tuple(active_joints)
        self.active_q_index = np.array(
            [self._single_dof(j).position_start() for j in self.active_joints], dtype=int
        )
        self.active_v_index = np.array(
            [self._single_dof(j).velocity_start() for j in self.active_joints], dtype=int
        )
        self.passive_q_index = np.setdiff1d(np.arange(n_q), self.active_q_index)
        self.passive_v_index = np.setdiff1d(np.arange(n_v), self.active_v_index)
        self.num_active = len(self.active_joints)
        self.num_passive_v = len(self.passive_v_index)
        self._closures = [
            (
                self._body(c.body_A).body_frame(),
                np.array(c.p_AP, dtype=float).reshape(3, 1),
                self._body(c.body_B).body_frame(),
                np.array(c.p_BQ, dtype=float).reshape(3, 1),
            )
            for c in loop_closures
        ]
        self.num_closure_rows = 3 * len(self._closures)
        self._task_frame = self._body(task.body).body_frame()
        self._task_point = np.array(task.point_m, dtype=float).reshape(3, 1)
        self._task_rows = [_AXES[c] for c in coordinates if c != "phi"]
        self._has_phi = "phi" in coordinates
        R_WT = np.array(task.frame_rotation, dtype=float).reshape(3, 3)
        if not np.allclose(R_WT @ R_WT.T, np.eye(3), atol=1e-9) or np.linalg.det(R_WT) < 0:
            raise ValueError(f"{name}: task frame rotation {R_WT.tolist()} is not a rotation")
        # R_TW (None for the world's own axes, the common case, which then costs nothing)
        self._R_TW = None if np.array_equal(R_WT, np.eye(3)) else R_WT.T
        self._p_WT = np.array(task.frame_origin_m, dtype=float)
        self.min_type1 = float(min_type1)
        self.min_type2 = float(min_type2)
        self.tolerance_m = float(tolerance_m)
        self.max_iterations = int(max_iterations)
        self.max_active_step = float(max_active_step)
        self.max_task_step = float(max_task_step)
        q_ref = np.asarray(reference_positions, dtype=float)
        if q_ref.shape != (n_q,):
            raise ValueError(
                f"{name}: reference positions of shape {q_ref.shape}: expected ({n_q},)"
            )
        self._last = q_ref.copy()
        self._predictor = None
        self._inverse_checked: tuple[bytes, SingularityMeasure | None] = (b"", None)
        self.reference_positions = self.forward(q_ref[self.active_q_index], guess=q_ref)
        self.reference_task = self.task_coordinates(self.reference_positions)
        self._last = self.reference_positions.copy()
        self._start = (self._predictor, self._inverse_checked)

    # ------------------------------------------------------------------ lookups
    def _body(self, name: str):
        if not self.plant.HasBodyNamed(name):
            raise ValueError(f"{self.name}: no body (frame) named {name!r} in the URDF")
        return self.plant.GetBodyByName(name)

    def _single_dof(self, name: str):
        if not self.plant.HasJointNamed(name):
            raise ValueError(f"{self.name}: active joint {name!r} is not a joint of the URDF")
        joint = self.plant.GetJointByName(name)
        if joint.num_positions() != 1 or joint.num_velocities() != 1:
            raise ValueError(
                f"{self.name}: active joint {name!r} has {joint.num_velocities()} DoF: "
                "expected a one-DoF joint (revolute or prismatic)"
            )
        return joint

    # ------------------------------------------------------------------ residuals
    def _set(self, q) -> None:
        self.plant.SetPositions(self.context, q)

    def _closure_residual(self) -> np.ndarray:
        ctx, out = self.context, []
        for frame_A, p_AP, frame_B, p_BQ in self._closures:
            p_P = self.plant.CalcPointsPositions(ctx, frame_A, p_AP, self._world)
            p_Q = self.plant.CalcPointsPositions(ctx, frame_B, p_BQ, self._world)
            out.append((p_P - p_Q).ravel())
        return np.concatenate(out)

    def _closure_jacobian(self) -> np.ndarray:
        """dH/dv at the context's positions (3 rows per closure x num_velocities)."""
        ctx, rows = self.context, []
        for frame_A, p_AP, frame_B, p_BQ in self._closures:
            J = self.plant.CalcJacobianTranslationalVelocity(
                ctx, JacobianWrtVariable.kV, frame_A, p_AP, self._world, self._world
            )
            J -= self.plant.CalcJacobianTranslationalVelocity(
                ctx, JacobianWrtVariable.kV, frame_B, p_BQ, self._world, self._world
            )
            rows.append(J)
        return np.vstack(rows)

    def _in_task_frame(self, w: np.ndarray) -> np.ndarray:
        """A vector (or the rows of a matrix) re-expressed from world axes in T's."""
        return w if self._R_TW is None else self._R_TW @ w

    def _task_values(self) -> np.ndarray:
        out = []
        if self._task_rows:
            p = self.plant.CalcPointsPositions(
                self.context, self._task_frame, self._task_point, self._world
            ).ravel()
            out.extend(self._in_task_frame(p - self._p_WT)[self._task_rows])
        if self._has_phi:
            R = self._in_task_frame(
                self._task_frame.CalcRotationMatrixInWorld(self.context).matrix()
            )
            out.append(math.atan2(R[1, 0], R[0, 0]))
        return np.array(out)

    def _task_jacobian_full(self) -> np.ndarray:
        """d(task)/dv at the context's positions (num_task x num_velocities)."""
        J = self.plant.CalcJacobianSpatialVelocity(
            self.context,
            JacobianWrtVariable.kV,
            self._task_frame,
            self._task_point,
            self._world,
            self._world,
        )  # rows: w (3), v (3)
        J_w, J_v = self._in_task_frame(J[:3]), self._in_task_frame(J[3:])
        rows = [J_v[k] for k in self._task_rows]
        if self._has_phi:
            rows.append(J_w[2])
        return np.array(rows)

    def planar_motion_ratio(self, q) -> float:
        """For a planar task (``[x, y]`` or ``[x, y, phi]``), how far the closed chain's motion
        at closed positions ``q`` leaves the task frame's x-y plane: the largest out-of-plane
        velocity (the point's along T's z; for ``phi`` also the body's angular velocity about
        T's x and y) over the largest in-plane one, per unit active velocity. 0 for a
        mechanism that moves in the plane; nan for a spatial task."""
        if "z" in self.coordinates:
            return float("nan")
        self._set(np.asarray(q, dtype=float))
        psi = self._velocity_map_here()[0]
        J = self.plant.CalcJacobianSpatialVelocity(
            self.context, JacobianWrtVariable.kV, self._task_frame, self._task_point,
            self._world, self._world,
        )
        J_w, J_v = self._in_task_frame(J[:3]) @ psi, self._in_task_frame(J[3:]) @ psi
        out_of_plane = [J_v[2]] + ([J_w[0], J_w[1]] if self._has_phi else [])
        in_plane = [J_v[0], J_v[1]] + ([J_w[2]] if self._has_phi else [])
        big = max(float(np.abs(r).max()) for r in in_plane)
        return max(float(np.abs(r).max()) for r in out_of_plane) / big if big > 0 else 0.0

    def _task_error(self, x_target) -> np.ndarray:
        e = self._task_values() - x_target
        if self._has_phi:
            e[-1] = (e[-1] + math.pi) % (2.0 * math.pi) - math.pi
        return e

    def _step(self, q, dv_free, free) -> np.ndarray:
        dv = np.zeros(self.plant.num_velocities())
        dv[free] = dv_free
        self._set(q)
        return q + self.plant.MapVelocityToQDot(self.context, dv)

    def _newton(self, q, residual, jacobian, free):
        """Newton from ``q`` on ``residual`` over the velocities ``free``.

        Returns ``(q, |r|, converged, measure)``, ``measure`` the inverse condition number of
        the last Jacobian (over ``len(free)`` singular values). A step that increases the
        residual is halved (up to 8 times).
        """
        tol, floor = self.tolerance_m, 1e3 * self.tolerance_m
        r = residual(q)
        norm = float(np.max(np.abs(r)))
        measure = 0.0
        for _ in range(self.max_iterations):
            J = jacobian(q)
            pinv, measure = _pinv_and_measure(J[:, free], len(free))
            self._newton_last = (J, pinv)
            dv = -pinv @ r
            for _ in range(8):
                q_new = self._step(q, dv, free)
                r_new = residual(q_new)
                norm_new = float(np.max(np.abs(r_new)))
                if norm_new < norm or norm_new <= floor:
                    break
                dv = 0.5 * dv
            stalled = norm_new > 0.5 * norm
            q, r, norm = q_new, r_new, norm_new
            if norm <= tol or (stalled and norm <= floor):
                return q, norm, True, measure
            if not np.isfinite(norm):
                break
        return q, norm, norm <= floor, measure

    def _continuation(self, q, steps, solve):
        """Follow ``solve(q, s) -> (q, |r|, ok, measure)`` from s = 0 to 1 in ``steps`` steps,
        halving a step that fails (down to 1/64 of it).

        Returns ``(q, |r|, s_reached, ok, measure)``.
        """
        s, ds, norm, measure = 0.0, 1.0 / steps, 0.0, 0.0
        while s < 1.0:
            s_new = min(1.0, s + ds)
            q_new, norm, ok, m = solve(q.copy(), s_new)
            if ok:
                q, s, measure = q_new, s_new, m
                ds = min(1.0 / steps, 2.0 * ds)
            else:
                ds *= 0.5
                if ds < 1.0 / (64 * steps):
                    return q, norm, s, False, measure
        return q, norm, 1.0, True, measure

    # ------------------------------------------------------------------ forward kinematics
    def loop_closure_error(self, q) -> np.ndarray:
        """H(q), m: the separation of each closure's two points (3 rows per closure)."""
        self._set(np.asarray(q, dtype=float))
        return self._closure_residual()

    def type2_measure(self, q) -> float:
        """Inverse condition number of dH/dv_p at ``q`` (type II singularity when 0)."""
        self._set(np.asarray(q, dtype=float))
        J_p = self._closure_jacobian()[:, self.passive_v_index]
        return _inverse_condition(J_p, self.num_passive_v)

    def forward(self, q_a, *, guess=None, check: bool = True) -> np.ndarray:
        """Plant positions q of the closed chain at active positions ``q_a``.

        Newton starts from ``guess`` (plant positions) or from the previous solution, moving
        ``q_a`` there in steps of at most ``max_active_step`` so the branch is kept. With
        ``check``, raises if the result is closer to a type II singularity than ``min_type2``.
        """
        q_a = np.asarray(q_a, dtype=float).ravel()
        if q_a.shape != (self.num_active,) or not np.all(np.isfinite(q_a)):
            raise ValueError(
                f"{self.name}: active positions q_a = {q_a.tolist()}: expected "
                f"{self.num_active} finite numbers ({', '.join(self.active_joints)})"
            )
        if guess is None:
            q = self._last.copy()  # a checked solution
        else:
            q = np.asarray(guess, dtype=float).copy()
            start = self.type2_measure(q)
            if start < max(self.min_type2, 1e-9):
                raise ValueError(
                    f"{self.name}: forward kinematics start q = {_fmt(q)} is at a type II "
                    f"singularity (measure {start:.3g} < {max(self.min_type2, 1e-9):g})"
                )
        q_a0 = q[self.active_q_index].copy()
        steps = max(1, math.ceil(float(np.max(np.abs(q_a - q_a0))) / self.max_active_step))
        free = self.passive_v_index

        def residual(q):
            self._set(q)
            return self._closure_residual()

        def jacobian(q):
            self._set(q)
            return self._closure_jacobian()

        predictor = self._predictor if guess is None and steps == 1 else None

        def solve(q, s):
            q[self.active_q_index] = q_a0 + (q_a - q_a0) * s
            if predictor is not None and s == 1.0:
                # first-order prediction from the previous solution's Jacobian:
                # dv_p = -J_p^+ J_a dq_a (active joints are one-DoF, qdot = v)
                J_a, pinv = predictor
                q = self._step(q, -pinv @ (J_a @ (q_a - q_a0)), free)
            return self._newton(q, residual, jacobian, free)

        q, norm, reached, ok, m2 = self._continuation(q, steps, solve)
        J, pinv = self._newton_last
        if not ok:
            raise ValueError(
                f"{self.name}: q_a = {_fmt(q_a)} cannot be assembled: Newton left "
                f"|H| = {norm:.3g} m > {1e3 * self.tolerance_m:g} m at {reached:.3g} of the way "
                f"from q_a = {_fmt(q_a0)}"
            )
        # m2: the type II measure of the last Newton iterate, within the final step (a
        # relative change below ~1e-6) of the solution's
        if check and self.min_type2 > 0.0:
            if m2 < self.min_type2:
                raise ValueError(
                    f"{self.name}: q_a = {_fmt(q_a)} is too near a type II singularity "
                    f"(measure {m2:.3g} < min_type2 {self.min_type2:g})"
                )
        self._last = q.copy()
        self._predictor = (J[:, self.active_v_index], pinv)
        return q

    def reset_continuation(self) -> None:
        """Continue from the reference configuration again, as after construction."""
        self._last = self.reference_positions.copy()
        self._predictor, self._inverse_checked = self._start

    def passive_positions(self, q_a) -> np.ndarray:
        """q_p at ``q_a``, in the plant's position order (the ``ActiveJointDynamics`` callback)."""
        return self.forward(q_a)[self.passive_q_index]

    def task_coordinates(self, q) -> np.ndarray:
        """Task coordinates at plant positions ``q``."""
        self._set(np.asarray(q, dtype=float))
        return self._task_values()

    def forward_task(self, q_a) -> np.ndarray:
        """Task coordinates at active positions ``q_a``."""
        return self.task_coordinates(self.forward(q_a))

    # ------------------------------------------------------------------ inverse kinematics
    def ik_jacobian(self, q) -> np.ndarray:
        """K = [dH/dv; d(task)/dv] at ``q`` (closure rows, then task rows)."""
        self._set(np.asarray(q, dtype=float))
        return np.vstack([self._closure_jacobian(), self._task_jacobian_full()])

    def singularity(self, q) -> SingularityMeasure:
        """Type I and type II measures at plant positions ``q`` (see the module docstring)."""
        K = self.ik_jacobian(q)
        J_p = K[: self.num_closure_rows, self.passive_v_index]
        return SingularityMeasure(
            type1=_inverse_condition(K, self.plant.num_velocities()),
            type2=_inverse_condition(J_p, self.num_passive_v),
        )

    def inverse(self, x, *, guess=None) -> np.ndarray:
        """Plant positions q of the closed chain with task coordinates ``x``.

        Continuation along the straight task line from ``guess`` (plant positions of a closed
        configuration; default: the reference configuration, i.e. the working mode) in steps
        of at most ``max_task_step``. Raises for a point Newton cannot reach in that mode and
        for a result nearer a singularity than the margins.
        """
        x = np.asarray(x, dtype=float).ravel()
        if x.shape != (self.num_task,) or not np.all(np.isfinite(x)):
            raise ValueError(
                f"{self.name}: task point x = {np.ravel(x).tolist()}: expected "
                f"{self.num_task} finite numbers ({', '.join(self.coordinates)})"
            )
        q = self.reference_positions if guess is None else np.asarray(guess, dtype=float)
        q = q.copy()
        checked = self._inverse_checked  # (positions, measures) of the last solution
        start = checked[1] if checked[0] == q.tobytes() else self.singularity(q)
        if start.type1 < max(self.min_type1, 1e-9):
            raise ValueError(
                f"{self.name}: inverse kinematics start q = {_fmt(q)} is at a type I "
                f"singularity (measure {start.type1:.3g} < {max(self.min_type1, 1e-9):g})"
            )
        x0 = self.task_coordinates(q)
        dx = x - x0
        if self._has_phi:
            dx[-1] = (dx[-1] + math.pi) % (2.0 * math.pi) - math.pi
        steps = max(1, math.ceil(float(np.max(np.abs(dx))) / self.max_task_step))
        free = np.arange(self.plant.num_velocities())

        def solve(q, s):
            target = x0 + dx * s

            def residual(q):
                self._set(q)
                return np.concatenate([self._closure_residual(), self._task_error(target)])

            q, norm, ok, type1 = self._newton(q, residual, self.ik_jacobian, free)
            return q, norm, ok and type1 >= self.min_type1, type1

        q, norm, reached, ok, _ = self._continuation(q, steps, solve)
        measure = self.singularity(q)
        if not ok:
            why = (
                f"Newton left a residual {norm:.3g} > {1e3 * self.tolerance_m:g}"
                if norm > 1e3 * self.tolerance_m
                else f"type I measure below min_type1 {self.min_type1:g}"
            )
            raise ValueError(
                f"{self.name}: task point x = {_fmt(x)} is unreachable in the working mode: "
                f"{why} at {reached:.3g} of the way from x = {_fmt(x0)}"
            )
        if measure.type2 < self.min_type2:
            raise ValueError(
                f"{self.name}: task point x = {_fmt(x)} is too near a type II singularity "
                f"(measure {measure.type2:.3g} < min_type2 {self.min_type2:g})"
            )
        # a path's next solve starts here: its start check needs these measures, not new SVDs
        self._inverse_checked = (q.tobytes(), measure)
        return q

    def inverse_active(self, x, *, guess=None) -> np.ndarray:
        """Active positions q_a for task coordinates ``x`` (see :meth:`inverse`)."""
        return self.inverse(x, guess=guess)[self.active_q_index]

    def joint_motion(self, x, xdot, xddot, *, guess=None):
        """Active-joint motion ``(q, v_a, vdot_a)`` of a task motion ``(x, xdot, xddot)``.

        ``q`` (plant positions) from :meth:`inverse`, then ``v_a = J_x^-1 xdot`` and
        ``vdot_a = J_x^-1 (xddot - Jdot_x v_a)``; needs as many task coordinates as actuators.
        """
        if self.num_task != self.num_active:
            raise ValueError(
                f"{self.name}: {self.num_task} task coordinates for {self.num_active} "
                "actuators: joint_motion needs a square task Jacobian"
            )
        q = self.inverse(x, guess=guess)
        self._set(q)
        psi, J_H = self._velocity_map_here()  # once, for J_x and Jdot_x v_a
        J = self._task_jacobian_full() @ psi
        v_a = np.linalg.solve(J, np.asarray(xdot, dtype=float))
        bias = self._task_bias_here(psi, J_H, v_a)
        vdot_a = np.linalg.solve(J, np.asarray(xddot, dtype=float) - bias)
        return q, v_a, vdot_a

    # ------------------------------------------------------------------ velocities
    def _velocity_map_here(self) -> tuple[np.ndarray, np.ndarray]:
        """(Psi, dH/dv) at the context's positions (closed)."""
        J = self._closure_jacobian()
        psi = np.zeros((self.plant.num_velocities(), self.num_active))
        psi[self.active_v_index] = np.eye(self.num_active)
        psi[self.passive_v_index] = -_pinv(J[:, self.passive_v_index]) @ J[:, self.active_v_index]
        return psi, J

    def velocity_map(self, q) -> np.ndarray:
        """Psi = dv/dv_a (num_velocities x num_active) at closed plant positions ``q``."""
        self._set(np.asarray(q, dtype=float))
        return self._velocity_map_here()[0]

    def task_jacobian(self, q) -> np.ndarray:
        """J_x (num_task x num_active): task velocity = J_x v_a, at closed positions ``q``."""
        psi = self.velocity_map(q)
        return self._task_jacobian_full() @ psi

    def task_bias(self, q, v_a) -> np.ndarray:
        """Jdot_x v_a: task acceleration = J_x vdot_a + Jdot_x v_a, at closed ``q``."""
        self._set(np.asarray(q, dtype=float))
        psi, J_H = self._velocity_map_here()
        return self._task_bias_here(psi, J_H, v_a)

    def _task_bias_here(self, psi, J_H, v_a) -> np.ndarray:
        """:meth:`task_bias` at the context's positions, with their Psi and dH/dv."""
        ctx = self.context
        v = psi @ np.asarray(v_a, dtype=float)
        self.plant.SetVelocities(ctx, v)
        a_H = []
        for frame_A, p_AP, frame_B, p_BQ in self._closures:
            a = self.plant.CalcBiasTranslationalAcceleration(
                ctx, JacobianWrtVariable.kV, frame_A, p_AP, self._world, self._world
            )
            a -= self.plant.CalcBiasTranslationalAcceleration(
                ctx, JacobianWrtVariable.kV, frame_B, p_BQ, self._world, self._world
            )
            a_H.append(a.ravel())
        a_H = np.concatenate(a_H)
        bias = self.plant.CalcBiasSpatialAcceleration(
            ctx,
            JacobianWrtVariable.kV,
            self._task_frame,
            self._task_point,
            self._world,
            self._world,
        )
        a_v = self._in_task_frame(bias.translational())
        a_task = [a_v[k] for k in self._task_rows]
        if self._has_phi:
            a_task.append(self._in_task_frame(bias.rotational())[2])
        vdot_p = -_pinv(J_H[:, self.passive_v_index]) @ a_H  # at vdot_a = 0
        J_task_p = self._task_jacobian_full()[:, self.passive_v_index]
        self.plant.SetVelocities(ctx, np.zeros(self.plant.num_velocities()))
        return np.array(a_task) + J_task_p @ vdot_p


class PathKinematics:
    """Inverse kinematics of a task-space path on a :class:`NumericKinematics`.

    A solve starts from the previous solution when the new point is within one continuation
    step (``max_task_step``) of the previous one, as consecutive points of a path are (Newton
    then converges in one or two iterations); otherwise, or if that fails, from the reference
    configuration (the working mode), as :meth:`NumericKinematics.inverse` does by default.
    Either way the result is the working mode's solution to Newton's tolerance (~1e-14).
    """

    # grid times a trajectory source tabulates at once: through MultibodyPlant each is a
    # Newton solve (~1-2 ms on the Delta), so a batch is kept short (50 ms of a 1 ms plant's
    # h/2 grid) to waste little beyond the end of a run; the compiled model solves a batch of
    # 2000 in about 20 ms
    batch_size = 100

    def __init__(self, kinematics: NumericKinematics, compiled=None):
        self.numeric = kinematics
        self.coordinates = kinematics.coordinates
        self.num_task = kinematics.num_task
        self._active = kinematics.active_q_index
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # (x, q) of the last solve
        # () -> the compiled model (CompiledChain) or None: the batches' fast path
        self._compiled = compiled or (lambda: None)

    def _solve(self, x, call):
        x = np.asarray(x, dtype=float)
        last = self._last
        result = None
        if last is not None and x.shape == last[0].shape:
            dx = x - last[0]
            if "phi" in self.coordinates:
                dx[-1] = (dx[-1] + np.pi) % (2.0 * np.pi) - np.pi
            if float(np.max(np.abs(dx))) <= self.numeric.max_task_step:
                try:
                    result = call(last[1])
                except ValueError:
                    result = None
        if result is None:
            result = call(None)
        q = result[0] if isinstance(result, tuple) else result
        self._last = (x.copy(), q)
        return result

    def inverse_positions(self, x) -> np.ndarray:
        """Plant positions of the closed chain with task coordinates ``x``."""
        return self._solve(x, lambda guess: self.numeric.inverse(x, guess=guess))

    def inverse_kinematics(self, x) -> np.ndarray:
        """Active positions for task coordinates ``x`` (raises outside the workspace)."""
        return self.inverse_positions(x)[self._active].copy()

    def forward_kinematics(self, q_a) -> np.ndarray:
        """Task coordinates at active positions ``q_a``."""
        return self.numeric.forward_task(q_a)

    def joint_motion(self, x, xdot, xddot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q_a, v_a, vdot_a)`` of a task motion: IK, ``J_x^-1 xdot``,
        ``J_x^-1 (xddot - Jdot_x v_a)`` (:meth:`NumericKinematics.joint_motion`)."""
        q, v_a, vdot_a = self._solve(
            x, lambda guess: self.numeric.joint_motion(x, xdot, xddot, guess=guess)
        )
        return q[self._active].copy(), v_a, vdot_a

    def joint_motion_batch(
        self, x, xdot, xddot
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`joint_motion` of N task motions (arrays (N, num_task)), solved in order, each
        from the previous solution, as a path's consecutive points are.

        Returns ``(q_a, v_a, vdot_a, ok)``: three (N, Na) arrays and a boolean mask (N,);
        a row that :meth:`joint_motion` rejects has ``ok`` False and zeros (call
        :meth:`joint_motion` on it for the error). The same interface as the five-bar's
        :meth:`~drake_rbfn.mechanisms.fivebar.kinematics.FiveBarKinematics.joint_motion_batch`,
        so the trajectory source tabulates any mechanism's reference on the simulator's grid.
        """
        X, Xd, Xdd = (
            np.asarray(a, dtype=float).reshape(-1, self.num_task) for a in (x, xdot, xddot)
        )
        n, na = len(X), len(self._active)
        chain = self._compiled() if self.num_task == na else None
        if chain is not None and n > 0:
            return self._compiled_batch(chain, X, Xd, Xdd)
        q, v, a = np.zeros((n, na)), np.zeros((n, na)), np.zeros((n, na))
        ok = np.ones(n, dtype=bool)
        for k in range(n):
            try:
                q[k], v[k], a[k] = self.joint_motion(X[k], Xd[k], Xdd[k])
            except ValueError:
                ok[k] = False
        return q, v, a, ok

    def _compiled_batch(self, chain, X, Xd, Xdd):
        """:meth:`joint_motion_batch` by the compiled model: the rows solved in order, each
        from the previous solution (the first from the last solve, or from this class's own
        solve of it), checked against the mechanism's singularity margins."""
        last = self._last
        if last is None or last[0].shape != X[0].shape or float(
            np.max(np.abs(self._task_step(X[0], last[0])))
        ) > self.numeric.max_task_step:
            try:
                self.inverse_positions(X[0])
            except ValueError:  # the first row is rejected; the kernel starts at the mode
                self._last = (self.numeric.reference_task.copy(),
                              self.numeric.reference_positions.copy())
        x_start, q_start = self._last
        Q, V, A, type1, type2, ok = chain.path_motion(X, Xd, Xdd, q_start, x_start)
        ok &= (type1 >= self.numeric.min_type1) & (type2 >= self.numeric.min_type2)
        good = np.flatnonzero(ok)
        if good.size:
            self._last = (X[good[-1]].copy(), Q[good[-1]].copy())
        q = Q[:, self._active]
        q[~ok] = 0.0
        V[~ok] = 0.0
        A[~ok] = 0.0
        return q, V, A, ok

    def _task_step(self, x, x0) -> np.ndarray:
        dx = np.asarray(x, dtype=float) - x0
        if "phi" in self.coordinates:
            dx[-1] = (dx[-1] + np.pi) % (2.0 * np.pi) - np.pi
        return dx
