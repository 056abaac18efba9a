"""The one type of a parallel mechanism: :class:`Mechanism`, its URDF and its description.

Everything above this layer (the plants, the diagram, the controllers, the studies) takes a
:class:`Mechanism`: ``load_mechanism("fivebar")``, ``load_mechanism("delta", com_scale=0.9)``
or ``load_mechanism("path/to/robot.yaml")``. It holds

* the data: ``name``, ``description`` (:class:`~.description.MechanismDescription`),
  ``description_path``, ``urdf_path``, ``urdf_text`` (COM-scaled when ``com_scale != 1``;
  mesh files as absolute ``file://`` URIs, collisions removed:
  :func:`~.urdf.prepare_urdf_text`), ``dropped_collisions`` and ``dropped_visuals`` (what
  that left out; :attr:`Mechanism.geometry_note` says it in one line), ``loop_closures``
  (the URDF's ball constraints, then the description's);
* the open-chain ``plant`` (continuous, constraints removed) and the joint layout:
  ``active_joints``, ``active_q_index`` / ``active_v_index`` (position and velocity indices
  of the actuated joints, kept apart), ``passive_q_index``, ``num_positions``,
  ``num_velocities``, ``num_active``, ``task_coordinates`` (e.g. ``("x", "y", "phi")``),
  ``translation_index`` (which task coordinates are positions in m);
* the general kinematics ``numeric_kinematics``
  (:class:`~.kinematics.NumericKinematics`: Newton on the loop closures) and the path
  kinematics the pipeline uses, ``kinematics`` (``inverse_kinematics``,
  ``forward_kinematics``, ``joint_motion``, ``joint_motion_batch``);
* the active-joint ``dynamics`` (:class:`~.dynamics.ActiveJointDynamics`, MultibodyPlant);
* ``closed_form``: the accelerator named by the description's ``closed_form`` (the five-bar's,
  :mod:`.fivebar`), or None. It is used only after it has been checked to reproduce the
  general kinematics; its dynamics are checked per set of inertial parameters
  (:meth:`Mechanism.closed_form_dynamics`). A closed form that does not fit is one warning
  line and the general path.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
from pydrake.math import RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JointActuatorIndex, JointIndex

from .assembly import Closures, mobility
from .description import (
    ClosedFormMismatchError,
    LoopClosureDescription,
    MechanismDescription,
    load_description,
)
from .dynamics import ActiveJointDynamics
from .fivebar.accelerator import fivebar_accelerator
from .kinematics import IDENTITY_ROTATION, NumericKinematics, PathKinematics, TaskSpec
from .structure import (
    Problem,
    actuator_problems,
    mobility_problems,
    task_count_problems,
    unwelded_problems,
)
from .urdf import (
    LoopClosure,
    dropped_visuals_message,
    make_discrete_plant,
    make_open_chain_plant,
    prepare_urdf_text,
    read_loop_closures,
    scaled_urdf_text,
)

PLANAR_TOLERANCE = 1e-9
"""Largest out-of-plane velocity of a planar task's point, relative to its in-plane one
(round-off is ~1e-16; a plane off by 1e-3 rad gives ~1e-3)."""

COMPILED_ENVIRONMENT = "DRAKE_RBFN_COMPILED"
"""Set to ``0`` to keep every mechanism on the Drake path (A/B runs, debugging)."""


def compiled_model_enabled() -> bool:
    """Whether mechanisms get the compiled model (:data:`COMPILED_ENVIRONMENT` unset or
    not ``0``)."""
    return os.environ.get(COMPILED_ENVIRONMENT, "1").strip() != "0"


def _compiled_chain(plant, loop_closures, numeric):
    """The compiled model of a chain or None (its tree outside the kernel); the kernel's
    module (and Numba) is imported only here, when a controller first asks for it."""
    from .compiled import compiled_chain_or_none

    return compiled_chain_or_none(plant, loop_closures, numeric)


CLOSED_FORMS = {"fivebar": fivebar_accelerator}
"""The closed forms a description may name: ``name -> factory(plant, loop_closures,
active_joints, numeric_kinematics)``, raising ``ClosedFormMismatchError`` where it does not fit."""


def _closure(c: LoopClosureDescription, where: str) -> LoopClosure:
    for name in ("p_AP_m", "p_BQ_m"):
        value = getattr(c, name)
        if len(value) != 3:
            raise ValueError(f"{where}.{name} = {value}: expected three numbers [x, y, z] m")
    return LoopClosure(c.body_A, tuple(c.p_AP_m), c.body_B, tuple(c.p_BQ_m))


def _raise_first_error(where: str, problems: list[Problem]) -> None:
    for problem in problems:
        if problem.severity == "ERROR":
            raise ValueError(f"{where}: {problem.message}")


def _joint_names(plant: MultibodyPlant) -> list[str]:
    return [plant.get_joint(JointIndex(k)).name() for k in range(plant.num_joints())]


def reference_configuration(
    plant: MultibodyPlant, positions: dict[str, list[float]], where: str, urdf_name: str
) -> np.ndarray:
    """Plant positions from ``{joint: values}`` (rad or m; joints not named 0), or a one-line
    ``ValueError`` (``where`` its first words) naming a joint that is not the URDF's or has
    another number of positions."""
    joints = _joint_names(plant)
    q = np.zeros(plant.num_positions())
    for name, values in positions.items():
        if name not in joints:
            raise ValueError(
                f"{where} names {name!r}, not a joint of {urdf_name} "
                f"(joints: {', '.join(joints)})"
            )
        joint = plant.GetJointByName(name)
        if len(values) != joint.num_positions():
            raise ValueError(
                f"{where}.{name} = {values}: expected {joint.num_positions()} value(s)"
            )
        start = joint.position_start()
        q[start : start + joint.num_positions()] = values
    return q


class Mechanism:
    """A parallel mechanism loaded from its URDF and description (see the module docstring).

    Args:
        description: the description (:func:`~.description.load_description`).
        yaml_path: its file; the URDF and the mechanism's name are found from it.
        com_scale: every link's COM offset x this factor (the paper's nominal model is 0.9).
        urdf_text: the URDF's text instead of its file's (``mechanism check`` loads it with
            the fixes its errors ask for made: :func:`~.structure.with_assumed_fixes`); its
            loop closures are still read from the file. With ``com_scale`` 1 only.
    """

    def __init__(
        self, description: MechanismDescription, yaml_path: Path, *, com_scale: float = 1.0,
        urdf_text: str | None = None,
    ):
        self.name = yaml_path.stem
        self.description = description
        self.description_path = yaml_path
        where = yaml_path.name
        self.urdf_path = yaml_path.parent / (description.urdf or f"{self.name}.urdf")
        if not self.urdf_path.exists():
            raise ValueError(f"{where}: urdf = {str(self.urdf_path)!r} does not exist")
        self.com_scale = float(com_scale)
        packages = {}
        for package, folder in description.packages.items():
            packages[package] = yaml_path.parent / folder
            if not packages[package].is_dir():
                raise ValueError(
                    f"{where}: packages.{package} = {folder!r}: expected a folder relative to "
                    f"the description ({str(packages[package])!r} is none)"
                )
        if urdf_text is not None and self.com_scale != 1.0:
            raise ValueError(f"com_scale = {com_scale!r} with urdf_text: expected 1")
        prepared = prepare_urdf_text(
            scaled_urdf_text(self.urdf_path, self.com_scale) if urdf_text is None else urdf_text,
            self.urdf_path, packages,
        )
        self.urdf_text = prepared.text
        self.dropped_collisions = prepared.dropped_collisions
        self.dropped_visuals = prepared.dropped_visuals
        if self.dropped_visuals:
            warnings.warn(dropped_visuals_message(self.urdf_path.name, self.dropped_visuals),
                          stacklevel=3)
        self.plant = plant = make_open_chain_plant(self.urdf_text)
        _raise_first_error(where, unwelded_problems(plant))
        joints = _joint_names(plant)
        if not description.active_joints:
            raise ValueError(f"{where}: active_joints is empty: expected the actuated joints")
        if len(set(description.active_joints)) != len(description.active_joints):
            raise ValueError(
                f"{where}: active_joints = {description.active_joints}: expected distinct joints"
            )
        for name in description.active_joints:
            if name not in joints:
                raise ValueError(
                    f"{where}: active_joints names {name!r}, not a joint of "
                    f"{self.urdf_path.name} (joints: {', '.join(joints)})"
                )
        _raise_first_error(where, actuator_problems(plant, description.active_joints))
        for k, c in enumerate(description.loop_closures):
            for body in (c.body_A, c.body_B):
                if not plant.HasBodyNamed(body):
                    raise ValueError(
                        f"{where}: loop_closures[{k}] names body {body!r}, not a link of "
                        f"{self.urdf_path.name}"
                    )
        self.extra_closures = [
            _closure(c, f"{where}: loop_closures[{k}]")
            for k, c in enumerate(description.loop_closures)
        ]
        self.loop_closures = read_loop_closures(self.urdf_path) + self.extra_closures
        if not self.loop_closures:
            raise ValueError(
                f"{where}: {self.urdf_path.name} has no loop closure: expected "
                "<drake:ball_constraint> elements in the URDF or loop_closures in the description"
            )
        task = description.task
        if not plant.HasBodyNamed(task.body):
            raise ValueError(
                f"{where}: task.body = {task.body!r} is not a link of {self.urdf_path.name}"
            )
        if len(task.point_m) != 3:
            raise ValueError(f"{where}: task.point_m = {task.point_m}: expected [x, y, z] m")
        _raise_first_error(where, task_count_problems(task.coordinates, description.active_joints))
        for key in ("xyz_m", "rpy_rad"):
            value = getattr(task.frame, key)
            if len(value) != 3 or not np.all(np.isfinite(value)):
                raise ValueError(
                    f"{where}: task.frame.{key} = {value}: expected three finite numbers"
                )
        R_WT = RollPitchYaw(task.frame.rpy_rad).ToRotationMatrix().matrix()
        q_ref = reference_configuration(
            plant, description.reference_positions, f"{where}: reference_positions",
            self.urdf_path.name,
        )
        margins = description.singularity_margins
        for key in ("type1", "type2"):
            value = getattr(margins, key)
            if not (0.0 <= value < 1.0):
                raise ValueError(
                    f"{where}: singularity_margins.{key} = {value!r}: expected a value in [0, 1)"
                )
        if description.closed_form and description.closed_form not in CLOSED_FORMS:
            raise ValueError(
                f"{where}: closed_form = {description.closed_form!r}: expected one of "
                f"{', '.join(CLOSED_FORMS)} or none"
            )
        # a joint that no closure or actuator determines makes every pose a type II
        # singularity: named here, from the closed reference (and, to tell a structural
        # null motion from a singular reference, random closed configurations around it)
        closures = Closures(plant, self.loop_closures)
        found = mobility(closures, description.active_joints, q_ref, samples=0)
        if found is not None and mobility_problems(found):
            found = mobility(closures, description.active_joints, q_ref)
            _raise_first_error(where, mobility_problems(found) if found is not None else [])
        numeric = NumericKinematics(
            plant,
            self.loop_closures,
            description.active_joints,
            TaskSpec(
                task.body,
                tuple(task.point_m),
                tuple(task.coordinates),
                frame_rotation=tuple(R_WT.ravel()) if np.any(task.frame.rpy_rad) else
                IDENTITY_ROTATION,
                frame_origin_m=tuple(task.frame.xyz_m),
            ),
            q_ref,
            min_type1=margins.type1,
            min_type2=margins.type2,
            name=self.name,
        )
        self.numeric_kinematics = numeric
        ratio = numeric.planar_motion_ratio(numeric.reference_positions)
        if ratio > PLANAR_TOLERANCE:
            raise ValueError(
                f"{where}: task coordinates {list(task.coordinates)} are planar, in the task "
                f"frame's x-y plane, but the task point moves out of it ({ratio:.3g} of its "
                "in-plane velocity at the reference configuration): set task.frame.rpy_rad so "
                "that its x-y plane is the mechanism's plane of motion (e.g. [1.5708, 0, 0] "
                "for a mechanism standing in the world x-z plane)"
            )
        self.active_joints = tuple(description.active_joints)
        self.num_active = len(self.active_joints)
        self.active_q_index = numeric.active_q_index.copy()
        self.active_v_index = numeric.active_v_index.copy()
        self.passive_q_index = numeric.passive_q_index.copy()
        self.task_coordinates = tuple(numeric.coordinates)
        self.translation_index = np.array(
            [i for i, c in enumerate(self.task_coordinates) if c != "phi"], dtype=int
        )
        self.closed_form = None
        if description.closed_form:
            try:
                self.closed_form = CLOSED_FORMS[description.closed_form](
                    plant, self.loop_closures, self.active_joints, numeric
                )
            except ClosedFormMismatchError as error:
                warnings.warn(
                    f"{where}: closed_form {description.closed_form!r} does not describe "
                    f"{self.name} ({error}); using the general computation",
                    stacklevel=2,
                )
        if self.closed_form is not None:
            self.kinematics = self.closed_form.kinematics
            self.assembly_mode = self.closed_form.assembly_mode
            passive_positions = self.closed_form.passive_positions
            self._task_of = self.closed_form.end_effector
        else:
            self.kinematics = PathKinematics(numeric, compiled=lambda: self.dynamics.compiled)
            self.assembly_mode = "reference-mode"
            passive_positions = numeric.passive_positions
            self._task_of = numeric.task_coordinates
        try:
            self.dynamics = ActiveJointDynamics(
                plant, self.loop_closures, self.active_joints, passive_positions
            )
        except ValueError as error:  # e.g. a damped joint of a type without a damping model
            raise ValueError(f"{where}: {error}") from None
        if compiled_model_enabled():
            self.dynamics.attach_compiled(
                lambda: _compiled_chain(plant, self.loop_closures, numeric))

    @classmethod
    def load(cls, name_or_path: str | Path, *, com_scale: float = 1.0) -> Mechanism:
        """The mechanism ``models/NAME.yaml`` (with ``NAME.urdf``) or a description's path."""
        description, path = load_description(name_or_path)
        return cls(description, path, com_scale=com_scale)

    @property
    def geometry_note(self) -> str:
        """One line on the geometry :func:`~.urdf.prepare_urdf_text` left out, or ``""``."""
        notes = []
        if self.dropped_collisions:
            links = sorted({d.link for d in self.dropped_collisions})
            notes.append(
                f"{len(self.dropped_collisions)} <collision> element(s) dropped (links "
                f"{', '.join(links)}): no contact is simulated"
            )
        if self.dropped_visuals:
            notes.append(
                f"{len(self.dropped_visuals)} visual(s) dropped, their mesh missing ("
                + "; ".join(f"{d.link}: {d.geometry}" for d in self.dropped_visuals) + ")"
            )
        return f"{self.urdf_path.name}: " + "; ".join(notes) if notes else ""

    @property
    def num_positions(self) -> int:
        return self.plant.num_positions()

    @property
    def num_velocities(self) -> int:
        return self.plant.num_velocities()

    # ------------------------------------------------------------------ kinematics
    def inverse_kinematics(self, x) -> np.ndarray:
        """Active positions for task coordinates ``x`` (raises outside the workspace)."""
        return self.kinematics.inverse_kinematics(x)

    def forward_kinematics(self, q_a) -> np.ndarray:
        """Task coordinates at active positions ``q_a``."""
        return self.kinematics.forward_kinematics(q_a)

    def plant_positions(self, q_a) -> np.ndarray:
        """Plant configuration q_O of the closed chain at ``q_a`` (the dynamics' forward
        kinematics: closed form, or Newton continuing from its last solution)."""
        return self.dynamics.full_positions(q_a)

    def plant_positions_for_point(self, x) -> np.ndarray:
        """Plant configuration q_O for task coordinates ``x``, in the working mode."""
        if self.closed_form is not None:
            return self.plant_positions(self.inverse_kinematics(x))
        k = self.numeric_kinematics
        q = k.inverse(x)
        k.forward(q[self.active_q_index], guess=q)  # the forward kinematics continues here
        return q

    def plant_velocities(self, q_a, v_a) -> np.ndarray:
        """Plant velocities ``v_O = Psi v_a`` of the closed chain."""
        return self.dynamics.psi(q_a) @ np.asarray(v_a, dtype=float)

    def end_effector(self, q_O) -> np.ndarray:
        """Task coordinates (m; phi in rad, in (-pi, pi]) of a plant configuration."""
        return self._task_of(np.asarray(q_O, dtype=float))

    def loop_closure_error(self, q_O) -> float:
        """The largest distance (m) between the two points of a loop closure."""
        gaps = self.numeric_kinematics.loop_closure_error(q_O).reshape(-1, 3)
        return float(np.linalg.norm(gaps, axis=1).max())

    # ------------------------------------------------------------------ dynamics, plants
    def active_dynamics(self, q_a, v_a) -> tuple[np.ndarray, np.ndarray]:
        """(Ma, Ca) at (q_a, v_a), from the open-chain MultibodyPlant."""
        return self.dynamics.active_dynamics(q_a, v_a)

    def closed_form_dynamics(self, inertial=None):
        """The closed form's dynamics with ``inertial`` parameters (default the model's), or
        None: no closed form, or one that does not reproduce the general dynamics for those
        parameters (the five-bar's:
        :meth:`~.fivebar.accelerator.FiveBarAccelerator.closed_form_dynamics`)."""
        if self.closed_form is None:
            return None
        return self.closed_form.closed_form_dynamics(self.dynamics, inertial)

    def actuation_selection(self) -> np.ndarray:
        """S (num_actuators x Na): the plant's actuation vector ``u = S tau_a`` of active-joint
        torques ``tau_a`` (the description's order; the plant orders its actuators as the URDF
        lists the transmissions). One-line ``ValueError`` for an active joint without an
        actuator or an actuator on a joint that is not active."""
        B = self.dynamics.actuation_matrix  # velocities x actuators
        S = np.zeros((B.shape[1], self.num_active))
        for i, (name, v) in enumerate(zip(self.active_joints, self.active_v_index, strict=True)):
            (k,) = np.flatnonzero(B[v]) if np.count_nonzero(B[v]) == 1 else (None,)
            if k is None:
                raise ValueError(
                    f"{self.urdf_path.name}: active joint {name!r} has no actuator: add "
                    f'<transmission type="SimpleTransmission"><actuator name="{name}_motor"/>'
                    f'<joint name="{name}"/></transmission>'
                )
            S[k, i] = 1.0
        unused = [k for k in range(B.shape[1]) if not S[k].any()]
        if unused:
            joints = [self.plant.get_joint_actuator(JointActuatorIndex(k)).joint().name()
                      for k in unused]
            raise ValueError(
                f"{self.urdf_path.name}: joint(s) {', '.join(joints)} have an actuator "
                f"(<transmission>) but are not in active_joints {list(self.active_joints)}"
            )
        return S

    def effort_limits(self) -> np.ndarray:
        """The URDF's effort limits of the active joints' actuators (N m, or N for a prismatic
        joint; inf where the URDF gives none), in the order of ``q_a``."""
        actuator_of = np.argmax(self.actuation_selection(), axis=0)  # per active joint
        return np.array([self.plant.get_joint_actuator(JointActuatorIndex(int(k))).effort_limit()
                         for k in actuator_of])

    def add_discrete_plant(self, builder, *, time_step_s: float):
        """The discrete SAP plant of the (COM-scaled) URDF in ``builder``, its loops closed by
        the URDF's ball constraints and the description's. Returns ``(plant, scene_graph)``."""
        return make_discrete_plant(
            builder, self.urdf_text, time_step_s=time_step_s, extra_closures=self.extra_closures
        )

    def __repr__(self) -> str:
        closed = f", closed_form={self.closed_form.name!r}" if self.closed_form else ""
        return f"Mechanism({self.name!r}, com_scale={self.com_scale:g}{closed})"


def load_mechanism(name_or_path: str | Path, com_scale: float = 1.0) -> Mechanism:
    """The mechanism ``models/NAME.yaml`` or a description's path, every COM distance x
    ``com_scale``. Raises a one-line ``ValueError`` for an unknown name or a bad description."""
    return Mechanism.load(name_or_path, com_scale=com_scale)
