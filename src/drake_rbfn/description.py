"""A parallel mechanism as data: ``models/NAME.urdf`` plus the description ``models/NAME.yaml``.

(No ``from __future__ import annotations`` here: the YAML loader needs real field types.)

The URDF holds the mechanism's spanning tree (serial chains from the world) and, usually, the
``<drake:ball_constraint>`` elements that close its loops. The YAML beside it
(:class:`MechanismDescription`, loaded with ``pydrake.common.yaml``; unknown keys are an error)
says how to use it:

* ``active_joints``: the actuated joints, in the order of ``q_a``;
* ``task``: the controlled point (a body and a point in its frame) and its coordinates,
  ``[x, y]``, ``[x, y, phi]`` or ``[x, y, z]``;
* ``reference_positions``: joint positions (by joint name; joints not named are 0) that pick
  the working and assembly mode; they need only be close to a closed configuration;
* ``singularity_margins``: the smallest accepted singularity measures
  (:class:`~drake_rbfn.numeric_kinematics.SingularityMeasure`);
* ``loop_closures`` (optional): extra ball constraints as pairs of body frames with offsets,
  for URDFs without Drake tags.

:meth:`Mechanism.load` (``Mechanism.load("delta")`` or a YAML path) returns the description,
the URDF text, the open-chain plant, the loop closures and a
:class:`~drake_rbfn.numeric_kinematics.NumericKinematics`.
"""

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JointIndex

from .dynamics import ActiveJointDynamics
from .mechanism import (
    LoopClosure,
    make_discrete_plant,
    make_open_chain_plant,
    read_loop_closures,
    scaled_urdf_text,
)
from .numeric_kinematics import NumericKinematics, TaskSpec


@dataclass
class TaskDescription:
    """The controlled point and coordinates."""

    body: str = ""  # the body whose point is controlled (its body frame)
    point_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # m, in that frame
    coordinates: list[str] = field(default_factory=lambda: ["x", "y"])  # [x, y](, phi | z)


@dataclass
class LoopClosureDescription:
    """A ball constraint: point ``p_AP_m`` of ``body_A`` on point ``p_BQ_m`` of ``body_B``."""

    body_A: str = ""
    p_AP_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # m, in A's frame
    body_B: str = ""
    p_BQ_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # m, in B's frame


@dataclass
class SingularityMargins:
    """Smallest accepted inverse condition numbers (dimensionless, in [0, 1))."""

    type1: float = 0.0  # of the inverse-kinematics Jacobian [dH/dv; dx/dv]
    type2: float = 0.0  # of dH/dv_p


@dataclass
class MechanismDescription:
    """How to use a mechanism's URDF: actuators, task, working mode, margins."""

    urdf: str = ""  # URDF file relative to the YAML; default: the YAML's stem + ".urdf"
    active_joints: list[str] = field(default_factory=list)  # actuated joints, order of q_a
    task: TaskDescription = field(default_factory=TaskDescription)
    # rad (m for prismatic joints), per joint, num_positions values each; others 0
    reference_positions: dict[str, list[float]] = field(default_factory=dict)
    singularity_margins: SingularityMargins = field(default_factory=SingularityMargins)
    loop_closures: list[LoopClosureDescription] = field(default_factory=list)


def models_dir() -> Path:
    """The installed ``models`` folder (package data)."""
    return Path(str(resources.files("drake_rbfn") / "models"))


def mechanism_names() -> list[str]:
    return sorted(p.stem for p in models_dir().glob("*.yaml"))


def description_path(name_or_path: str | Path) -> Path:
    """The YAML file of a mechanism name (``models/NAME.yaml``) or a path."""
    path = Path(name_or_path)
    if not path.suffix:
        candidate = models_dir() / f"{name_or_path}.yaml"
        if not candidate.exists():
            raise ValueError(
                f"mechanism {str(name_or_path)!r} not found: expected a YAML path or one of "
                f"{', '.join(mechanism_names())}"
            )
        return candidate
    if not path.exists():
        raise ValueError(f"mechanism description {str(path)!r} does not exist")
    return path


def load_description(name_or_path: str | Path, *, text: str | None = None):
    """``(MechanismDescription, yaml_path)``; ``text`` overrides the file's content."""
    path = description_path(name_or_path) if text is None else Path(name_or_path)
    source = {"data": text} if text is not None else {"filename": str(path)}
    try:
        description = yaml_load_typed(
            schema=MechanismDescription, defaults=MechanismDescription(), **source
        )
    except (RuntimeError, ValueError, TypeError) as error:
        raise ValueError(f"{path.name}: {' '.join(str(error).split())}") from None
    return description, path


def _closure(c: LoopClosureDescription, where: str) -> LoopClosure:
    for name in ("p_AP_m", "p_BQ_m"):
        value = getattr(c, name)
        if len(value) != 3:
            raise ValueError(f"{where}.{name} = {value}: expected three numbers [x, y, z] m")
    return LoopClosure(c.body_A, tuple(c.p_AP_m), c.body_B, tuple(c.p_BQ_m))


def _joint_names(plant: MultibodyPlant) -> list[str]:
    return [plant.get_joint(JointIndex(k)).name() for k in range(plant.num_joints())]


class Mechanism:
    """A parallel mechanism loaded from its URDF and description.

    Attributes: ``name``, ``description``, ``description_path``, ``urdf_path``,
    ``urdf_text`` (COM-scaled when ``com_scale != 1``), ``plant`` (open chain, continuous),
    ``loop_closures`` (the URDF's ball constraints, then the description's) and
    ``kinematics`` (:class:`~drake_rbfn.numeric_kinematics.NumericKinematics`).
    """

    def __init__(
        self, description: MechanismDescription, yaml_path: Path, *, com_scale: float = 1.0
    ):
        self.name = yaml_path.stem
        self.description = description
        self.description_path = yaml_path
        where = yaml_path.name
        self.urdf_path = yaml_path.parent / (description.urdf or f"{self.name}.urdf")
        if not self.urdf_path.exists():
            raise ValueError(f"{where}: urdf = {str(self.urdf_path)!r} does not exist")
        self.com_scale = float(com_scale)
        self.urdf_text = scaled_urdf_text(self.urdf_path, self.com_scale)
        self.plant = make_open_chain_plant(self.urdf_text)
        plant = self.plant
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
        q_ref = np.zeros(plant.num_positions())
        for name, values in description.reference_positions.items():
            if name not in joints:
                raise ValueError(
                    f"{where}: reference_positions names {name!r}, not a joint of "
                    f"{self.urdf_path.name} (joints: {', '.join(joints)})"
                )
            joint = plant.GetJointByName(name)
            if len(values) != joint.num_positions():
                raise ValueError(
                    f"{where}: reference_positions.{name} = {values}: expected "
                    f"{joint.num_positions()} value(s)"
                )
            start = joint.position_start()
            q_ref[start : start + joint.num_positions()] = values
        margins = description.singularity_margins
        for key in ("type1", "type2"):
            value = getattr(margins, key)
            if not (0.0 <= value < 1.0):
                raise ValueError(
                    f"{where}: singularity_margins.{key} = {value!r}: expected a value in [0, 1)"
                )
        self.kinematics = NumericKinematics(
            plant,
            self.loop_closures,
            description.active_joints,
            TaskSpec(task.body, tuple(task.point_m), tuple(task.coordinates)),
            q_ref,
            min_type1=margins.type1,
            min_type2=margins.type2,
            name=self.name,
        )

    @classmethod
    def load(cls, name_or_path: str | Path, *, com_scale: float = 1.0) -> "Mechanism":
        """The mechanism ``models/NAME.yaml`` (with ``NAME.urdf``) or a description's path."""
        description, path = load_description(name_or_path)
        return cls(description, path, com_scale=com_scale)

    @property
    def active_joints(self) -> tuple[str, ...]:
        return tuple(self.description.active_joints)

    @property
    def num_active(self) -> int:
        return len(self.description.active_joints)

    @property
    def task_coordinates(self) -> tuple[str, ...]:
        return tuple(self.description.task.coordinates)

    def make_dynamics(self) -> ActiveJointDynamics:
        """Active-joint dynamics on the open-chain plant, the passive joints from the
        numeric forward kinematics (continuing from its last solution)."""
        return ActiveJointDynamics(
            self.plant, self.loop_closures, self.active_joints, self.kinematics.passive_positions
        )

    def add_discrete_plant(self, builder, *, time_step_s: float):
        """The discrete SAP plant (constraints active) in ``builder``: the URDF's ball
        constraints plus the description's, added with ``AddBallConstraint``."""
        return _discrete_plant(builder, self.urdf_text, time_step_s, self.extra_closures)


def _discrete_plant(builder, urdf_text, time_step_s, extra_closures):
    if not extra_closures:
        return make_discrete_plant(builder, urdf_text, time_step_s=time_step_s)
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig

    if not (np.isfinite(time_step_s) and time_step_s > 0):
        raise ValueError(f"time_step_s = {time_step_s!r}: expected a finite step > 0 s")
    config = MultibodyPlantConfig(time_step=time_step_s, discrete_contact_approximation="sap")
    plant, scene_graph = AddMultibodyPlant(config, builder)
    Parser(plant).AddModelsFromString(urdf_text, "urdf")
    for c in extra_closures:
        plant.AddBallConstraint(
            plant.GetBodyByName(c.body_A),
            np.array(c.p_AP),
            plant.GetBodyByName(c.body_B),
            np.array(c.p_BQ),
        )
    plant.Finalize()
    return plant, scene_graph
