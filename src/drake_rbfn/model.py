"""The model object of a mechanism that the plants, the diagram and the simulations use.

One factory, :func:`load_model` (``load_model(scenario.mechanism, com_scale)``), gives

* for ``"fivebar"``: :class:`~drake_rbfn.fivebar.FiveBar`, with the closed-form kinematics
  (the fast path, and the paper's numbers bit for bit);
* for any other mechanism (a name in ``models/`` or a description's path):
  :class:`MechanismModel`, which wraps :class:`~drake_rbfn.description.Mechanism` (its
  URDF, loop closures, :class:`~drake_rbfn.numeric_kinematics.NumericKinematics` and
  :class:`~drake_rbfn.dynamics.ActiveJointDynamics`).

Both have the same interface: ``name``, ``com_scale``, ``urdf_text``, ``plant`` (open chain),
``loop_closures``, ``active_joints``, ``active_q_index`` / ``active_v_index`` (the actuated
joints' position and velocity indices, kept apart), ``num_positions``, ``num_velocities``,
``task_coordinates`` (e.g. ``("x", "y", "phi")``), ``translation_index`` (which task
coordinates are positions in m), ``kinematics`` (``joint_motion(x, xdot, xddot)`` and
``inverse_kinematics_full(x)`` for the trajectory source and the path check), ``dynamics``,
``inverse_kinematics``, ``plant_positions``, ``plant_positions_for_point``,
``plant_velocities``, ``end_effector`` (task coordinates of a plant configuration),
``loop_closure_error``, ``add_discrete_plant`` and ``assembly_mode`` (for messages).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from .description import Mechanism, description_path, load_description
from .numeric_kinematics import NumericKinematics

FIVEBAR = "fivebar"
"""The mechanism with the closed-form fast path (:class:`~drake_rbfn.fivebar.FiveBar`)."""


class PathKinematics:
    """Inverse kinematics of a task-space path on a :class:`NumericKinematics`.

    A solve starts from the previous solution when the new point is within one continuation
    step (``max_task_step``) of the previous one, as consecutive points of a path are (Newton
    then converges in one or two iterations); otherwise, or if that fails, from the reference
    configuration (the working mode), as :meth:`NumericKinematics.inverse` does by default.
    Either way the result is the working mode's solution to Newton's tolerance (~1e-14).
    """

    # grid times a trajectory source tabulates at once: each is a Newton solve (~1-2 ms on the
    # Delta), so a batch is kept short (50 ms of a 1 ms plant's h/2 grid) to waste little
    # beyond the end of a run
    batch_size = 100

    def __init__(self, kinematics: NumericKinematics):
        self.numeric = kinematics
        self.coordinates = kinematics.coordinates
        self.num_task = kinematics.num_task
        self._active = kinematics.active_q_index
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # (x, q) of the last solve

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

    def inverse_kinematics_full(self, x) -> tuple[np.ndarray, np.ndarray]:
        """``(q_a, q)``: active and plant positions at ``x`` (raises outside the workspace)."""
        q = self.inverse_positions(x)
        return q[self._active].copy(), q.copy()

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
        :meth:`~drake_rbfn.kinematics.FiveBarKinematics.joint_motion_batch`, so the trajectory
        source tabulates any mechanism's reference on the simulator's grid.
        """
        X, Xd, Xdd = (
            np.asarray(a, dtype=float).reshape(-1, self.num_task) for a in (x, xdot, xddot)
        )
        n, na = len(X), len(self._active)
        q, v, a = np.zeros((n, na)), np.zeros((n, na)), np.zeros((n, na))
        ok = np.ones(n, dtype=bool)
        for k in range(n):
            try:
                q[k], v[k], a[k] = self.joint_motion(X[k], Xd[k], Xdd[k])
            except ValueError:
                ok[k] = False
        return q, v, a, ok


class MechanismModel:
    """Any mechanism of :class:`~drake_rbfn.description.Mechanism` with the pipeline's
    interface (see the module docstring)."""

    assembly_mode = "reference-mode"

    def __init__(self, mechanism: Mechanism):
        self.mechanism = mechanism
        self.name = mechanism.name
        self.com_scale = mechanism.com_scale
        self.urdf_text = mechanism.urdf_text
        self.plant = mechanism.plant
        self.loop_closures = mechanism.loop_closures
        self.active_joints = mechanism.active_joints
        k = mechanism.kinematics
        self.numeric_kinematics = k
        self.active_q_index = k.active_q_index.copy()
        self.active_v_index = k.active_v_index.copy()
        self.active_index = self.active_q_index
        self.task_coordinates = tuple(k.coordinates)
        self.translation_index = np.array(
            [i for i, c in enumerate(self.task_coordinates) if c != "phi"], dtype=int
        )
        self.kinematics = PathKinematics(k)
        self.dynamics = mechanism.make_dynamics()

    @classmethod
    def load(cls, name_or_path: str | Path, *, com_scale: float = 1.0) -> MechanismModel:
        return cls(Mechanism.load(name_or_path, com_scale=com_scale))

    @property
    def num_positions(self) -> int:
        return self.plant.num_positions()

    @property
    def num_velocities(self) -> int:
        return self.plant.num_velocities()

    @property
    def num_active(self) -> int:
        return len(self.active_joints)

    # ------------------------------------------------------------------ kinematics
    def inverse_kinematics(self, x) -> np.ndarray:
        """Active positions for task coordinates ``x``."""
        return self.kinematics.inverse_kinematics(x)

    def forward_kinematics(self, q_a) -> np.ndarray:
        """Task coordinates at active positions ``q_a``."""
        return self.kinematics.forward_kinematics(q_a)

    def plant_positions(self, q_a) -> np.ndarray:
        """Plant configuration of the closed chain at ``q_a`` (numeric forward kinematics,
        continuing from its last solution)."""
        return self.dynamics.full_positions(q_a)

    def plant_positions_for_point(self, x) -> np.ndarray:
        """Plant configuration for task coordinates ``x``, in the working mode (inverse
        kinematics from the reference configuration); the forward kinematics continues from
        it."""
        k = self.numeric_kinematics
        q = k.inverse(x)
        k.forward(q[self.active_q_index], guess=q)
        return q

    def plant_velocities(self, q_a, v_a) -> np.ndarray:
        """Plant velocities ``Psi v_a`` of the closed chain."""
        return self.dynamics.psi(q_a) @ np.asarray(v_a, dtype=float)

    def end_effector(self, q_O) -> np.ndarray:
        """Task coordinates (m; phi in rad, in (-pi, pi]) of a plant configuration."""
        return self.numeric_kinematics.task_coordinates(np.asarray(q_O, dtype=float))

    def loop_closure_error(self, q_O) -> float:
        """The largest distance (m) between the two points of a loop closure."""
        gaps = self.numeric_kinematics.loop_closure_error(q_O).reshape(-1, 3)
        return float(np.linalg.norm(gaps, axis=1).max())

    # ------------------------------------------------------------------ dynamics, plants
    def active_dynamics(self, q_a, v_a) -> tuple[np.ndarray, np.ndarray]:
        """(Ma, Ca) at (q_a, v_a)."""
        return self.dynamics.active_dynamics(q_a, v_a)

    def add_discrete_plant(self, builder, *, time_step_s: float):
        """The SAP plant of the (COM-scaled) URDF with its loop closures, in ``builder``."""
        return self.mechanism.add_discrete_plant(builder, time_step_s=time_step_s)


def _is_fivebar(mechanism: str) -> bool:
    return str(mechanism) == FIVEBAR


def load_model(mechanism: str = FIVEBAR, com_scale: float = 1.0):
    """The model of ``mechanism`` (a name in ``models/`` or a description's path) with every
    COM distance x ``com_scale``: :class:`~drake_rbfn.fivebar.FiveBar` for ``"fivebar"``,
    otherwise :class:`MechanismModel`. Raises a one-line ``ValueError`` for an unknown name."""
    if _is_fivebar(mechanism):
        from .fivebar import FiveBar

        return FiveBar.paper(com_scale=com_scale)
    return MechanismModel.load(mechanism, com_scale=com_scale)


@functools.lru_cache(maxsize=64)
def _sizes(path: str) -> tuple[int, tuple[str, ...]]:
    description, _ = load_description(path)
    return len(description.active_joints), tuple(description.task.coordinates)


def mechanism_sizes(mechanism: str) -> tuple[int, tuple[str, ...]]:
    """``(Na, task coordinates)`` of ``mechanism`` from its description (cheap: the YAML only).

    Raises a one-line ``ValueError`` naming the value for an unknown mechanism."""
    try:
        path = description_path(mechanism)
    except ValueError as error:
        raise ValueError(f"mechanism = {str(mechanism)!r}: {error}") from None
    return _sizes(str(path.resolve()))
