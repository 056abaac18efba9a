"""``drake-rbfn mechanism check``: what a mechanism's files say, and every problem, on one screen.

:func:`check_mechanism` reads a description (a name of ``models/`` or a YAML path; or a URDF
alone, before ``init``) stage by stage - the description, its URDF as Drake parses it, the
structure, the loader's traps (:mod:`.structure`), the bodies' masses and inertias, the
loaded :class:`~.mechanism.Mechanism`, its singularity measures at the reference and over a
sampled workspace - and returns a :class:`CheckReport`. A stage that fails is one ``ERROR``
line and the report keeps what the stages before it read, so a mechanism that does not load
is reported, not a traceback. An unwelded root or a missing transmission does not stop it:
the mobility, the loader's later checks and the singularity measures are found with the weld
and the transmissions those errors ask for (:func:`~.structure.with_assumed_fixes`; a URDF
alone with the joints on its base as the motors), and the report says so, so that the first
report names every trap of the file. :func:`next_steps` orders the fixes.
:meth:`CheckReport.lines` is the text the command prints, the fixes last ("what to do next");
``exit_status`` is 2 with an ERROR, else 0.

The scenario part (``--scenario``: a short run on both plants) needs the pipeline, a layer
above this one: :mod:`drake_rbfn.studies.mechanism_check` fills :attr:`CheckReport.plants`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.math import RollPitchYaw
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import DiagramBuilder

from .assembly import Closures, Mobility, close_loops, mobility
from .description import LoopClosureDescription, description_path, load_description
from .kinematics import NumericKinematics, SingularityMeasure, TaskSpec
from .mechanism import Mechanism, reference_configuration
from .structure import (
    FIX_ORDER,
    PLANES,
    JointLimits,
    Problem,
    actuated_joints,
    actuator_problems,
    base_joints,
    collision_warnings,
    inertia_warnings,
    joint_limits,
    joints,
    limit_warnings,
    mobility_problems,
    plane_of_motion,
    task_count_problems,
    transmission_xml,
    unwelded_problems,
    unwelded_roots,
    weld_xml,
    with_assumed_fixes,
)
from .urdf import (
    LoopClosure,
    collision_counts,
    dropped_visuals_message,
    joint_names_in_file,
    make_discrete_plant,
    make_open_chain_plant,
    prepare_urdf_text,
    read_loop_closures,
)

SAMPLE_FRACTION = 0.25
"""The sampled workspace's default radius: this fraction of the reach (the largest distance from
the task point to a joint at the reference). The five-bar's: 0.043 m around (0.066, 0.16) m,
close to the paper's 0.05 m circle."""

PHI_SPREAD_RAD = 0.25
"""rad: a sampled point's ``phi`` within this of the reference's."""

MIN_START_MEASURE = 1e-3
"""A start offered for ``init`` has both singularity measures above this (none is offered
otherwise: the task the check guessed is then not the mechanism's)."""

CLOSING_TRIES = 20
"""Random poses (every velocity coordinate uniform in [-pi, pi]) from which a URDF without a
description has its loops closed for the mobility analysis, after its zero pose."""


@dataclass(frozen=True)
class JointRow:
    """One joint of the plant, in the URDF's order."""

    name: str
    type: str  # Drake's type name (a URDF "continuous" joint is "revolute")
    dof: int  # velocities
    position_start: int  # its first index in the plant's positions q
    actuated: bool


@dataclass(frozen=True)
class Extremes:
    """The smallest and largest of a quantity over the bodies, and which bodies."""

    smallest: float
    smallest_body: str
    largest: float
    largest_body: str


@dataclass(frozen=True)
class SampledSingularities:
    """Singularity measures over task points sampled around the reference."""

    samples: int  # task points tried
    reached: int  # of them, solved by inverse kinematics (in the working mode)
    radius_m: float  # m, the translations' radius around the reference point
    type1: float  # smallest type I measure found
    type1_at: tuple[float, ...]  # the task point where
    type2: float  # smallest type II measure found
    type2_at: tuple[float, ...]
    below_margins: int  # reached points nearer a singularity than the description's margins


@dataclass(frozen=True)
class PlantComparison:
    """A scenario run briefly on both plants (``--scenario``)."""

    scenario: str
    duration_s: float  # s
    rms: dict[str, dict[str, float]]  # plant kind -> coordinate -> RMS error (m; phi rad)


@dataclass
class CheckReport:
    """What :func:`check_mechanism` found; :meth:`lines` prints it."""

    target: str  # the name or path checked
    description_path: Path | None = None
    urdf_path: Path | None = None
    bodies: list[str] = field(default_factory=list)  # world excluded
    joints: list[JointRow] = field(default_factory=list)
    num_positions: int = 0
    num_velocities: int = 0
    loop_closures: list[LoopClosure] = field(default_factory=list)
    actuators: list[str] = field(default_factory=list)  # their joints, in actuator order
    active_joints: list[str] = field(default_factory=list)
    limits: list[JointLimits] = field(default_factory=list)
    mass_kg: Extremes | None = None
    inertia_kgm2: Extremes | None = None  # principal moments about the COM
    collisions: dict[str, int] = field(default_factory=dict)  # link -> <collision> count
    unwelded_roots: list[str] = field(default_factory=list)
    missing_transmissions: list[str] = field(default_factory=list)
    # what the analyses from the mobility on assume made (the fixes the ERRORs ask for)
    assumed: list[str] = field(default_factory=list)
    base_joints: list[str] = field(default_factory=list)  # a URDF alone: the likely motors
    plane: str | None = None  # a URDF alone: the world plane its joints turn in (--plane)
    mobility: Mobility | None = None
    mobility_note: str = ""  # why the mobility was not analysed
    # a URDF alone: a closed pose for init's --guess (joint -> positions, rad or m), and its
    # smaller singularity measure
    start: dict[str, list[float]] = field(default_factory=dict)
    start_measure: float = 0.0
    task: str = ""  # the task and its frame, as a line
    task_plane: str = ""  # a planar task's plane in the world, as a line
    reference_task: tuple[float, ...] | None = None
    reference_singularity: SingularityMeasure | None = None
    margins: tuple[float, float] | None = None  # the description's (type1, type2)
    sampled: SampledSingularities | None = None
    plants: PlantComparison | None = None
    problems: list[Problem] = field(default_factory=list)
    mechanism: Mechanism | None = None  # the loaded mechanism, if it loads

    @property
    def errors(self) -> list[Problem]:
        return [p for p in self.problems if p.severity == "ERROR"]

    @property
    def warnings(self) -> list[Problem]:
        return [p for p in self.problems if p.severity == "WARNING"]

    @property
    def exit_status(self) -> int:
        return 2 if self.errors else 0

    def add(self, problems) -> None:
        for p in problems:
            if p not in self.problems:
                self.problems.append(p)

    def lines(self) -> list[str]:
        """The report as the command prints it."""
        return _format(self)


def _fmt(values, digits: int = 4) -> str:
    return "[" + ", ".join(f"{v:.{digits}g}" for v in values) + "]"


def _named(values) -> str:
    return ", ".join(values) if values else "none"


def _extremes(values: dict[str, float]) -> Extremes | None:
    if not values:
        return None
    small = min(values, key=values.get)
    big = max(values, key=values.get)
    return Extremes(values[small], small, values[big], big)


def _closure_line(c: LoopClosure) -> str:
    return f"{c.body_A} {_fmt(c.p_AP)} = {c.body_B} {_fmt(c.p_BQ)}"


def _read_structure(report: CheckReport, plant, urdf_text: str) -> None:
    order = {name: k for k, name in enumerate(joint_names_in_file(urdf_text))}
    actuated = actuated_joints(plant)
    rows = [
        JointRow(j.name(), j.type_name(), j.num_velocities(), j.position_start(),
                 j.name() in actuated)
        for j in joints(plant)
    ]
    report.joints = sorted(rows, key=lambda r: order.get(r.name, len(order)))
    report.num_positions, report.num_velocities = plant.num_positions(), plant.num_velocities()
    report.actuators = actuated
    report.limits = joint_limits(plant)
    context = plant.CreateDefaultContext()
    masses, smallest, largest = {}, {}, {}
    for k in range(1, plant.num_bodies()):
        body = plant.get_body(BodyIndex(k))
        report.bodies.append(body.name())
        M = body.CalcSpatialInertiaInBodyFrame(context)
        masses[body.name()] = M.get_mass()
        moments = M.Shift(M.get_com()).CalcRotationalInertia().CalcPrincipalMomentsOfInertia()
        smallest[body.name()], largest[body.name()] = float(np.min(moments)), float(np.max(moments))
    report.mass_kg = _extremes(masses)
    if masses:
        low, high = _extremes(smallest), _extremes(largest)
        report.inertia_kgm2 = Extremes(low.smallest, low.smallest_body, high.largest,
                                       high.largest_body)
    report.collisions = {k: v for k, v in collision_counts(urdf_text).items() if v}
    report.unwelded_roots = unwelded_roots(plant)


def _reach_m(mech: Mechanism, q) -> float:
    """The largest distance (m) from the task point to a joint's frame, at ``q``."""
    plant, task = mech.plant, mech.description.task
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    p = plant.CalcPointsPositions(
        context, plant.GetBodyByName(task.body).body_frame(),
        np.reshape(task.point_m, (3, 1)), plant.world_frame(),
    ).ravel()
    distances = [
        np.linalg.norm(j.frame_on_child().CalcPoseInWorld(context).translation() - p)
        for j in joints(plant)
        if j.num_velocities()
    ]
    return float(max(distances, default=0.0))


def _sample(mech: Mechanism, samples: int, radius_m: float | None, seed: int):
    """Singularity measures at ``samples`` task points around the reference (zero margins,
    so the smallest measures are found, not refused)."""
    k = mech.numeric_kinematics
    probe = NumericKinematics(
        mech.plant, mech.loop_closures, mech.active_joints, k.task, k.reference_positions,
        name=mech.name,
    )
    x_ref = probe.reference_task
    radius = SAMPLE_FRACTION * _reach_m(mech, probe.reference_positions) if radius_m is None \
        else float(radius_m)
    translations = [i for i, c in enumerate(probe.coordinates) if c != "phi"]
    rng = np.random.default_rng(seed)
    best1 = best2 = (math.inf, tuple(x_ref))
    reached = below = 0
    margins = (k.min_type1, k.min_type2)
    for _ in range(samples):
        direction = rng.normal(size=len(translations))
        direction /= np.linalg.norm(direction)
        x = x_ref.copy()
        x[translations] += radius * rng.uniform() ** (1 / len(translations)) * direction
        if "phi" in probe.coordinates:
            x[-1] += rng.uniform(-PHI_SPREAD_RAD, PHI_SPREAD_RAD)
        try:
            q = probe.inverse(x)
        except ValueError:
            continue
        reached += 1
        m = probe.singularity(q)
        below += m.type1 < margins[0] or m.type2 < margins[1]
        point = tuple(float(v) for v in x)
        best1 = min(best1, (m.type1, point))
        best2 = min(best2, (m.type2, point))
    return SampledSingularities(
        samples=samples, reached=reached, radius_m=radius,
        type1=best1[0], type1_at=best1[1], type2=best2[0], type2_at=best2[1],
        below_margins=below,
    )


def _task_lines(mech: Mechanism) -> tuple[str, str]:
    task = mech.description.task
    frame = task.frame
    world = not any(frame.xyz_m) and not any(frame.rpy_rad)
    where = "the world frame" if world else (
        f"the task frame (origin {_fmt(frame.xyz_m)} m, rpy {_fmt(frame.rpy_rad)} rad)"
    )
    line = f"{task.body} point {_fmt(task.point_m)} m, [{', '.join(task.coordinates)}] in {where}"
    if "z" in task.coordinates:
        return line, "spatial task (x, y, z): no plane"
    normal = RollPitchYaw(frame.rpy_rad).ToRotationMatrix().matrix()[:, 2]
    ratio = mech.numeric_kinematics.planar_motion_ratio(mech.numeric_kinematics.reference_positions)
    return line, (
        f"planar: the motion in the frame's x-y plane, normal {_fmt(np.round(normal, 12))} in "
        f"the world (out-of-plane velocity ratio {ratio:.2g} at the reference)"
    )


def check_mechanism(
    name_or_path: str | Path, *, samples: int = 50, radius_m: float | None = None, seed: int = 0
) -> CheckReport:
    """Check the mechanism ``name_or_path`` (see the module docstring).

    Args:
        samples: task points sampled around the reference for the singularity measures.
        radius_m: m, their radius (default :data:`SAMPLE_FRACTION` of the reach).
        seed: of the samples and of the mobility analysis' random configurations.
    """
    report = CheckReport(str(name_or_path))
    try:
        path = description_path(name_or_path)
    except ValueError as error:
        report.add([Problem("ERROR", "description", str(error), "description")])
        return report
    description = None
    if path.suffix.lower() == ".urdf":  # a URDF alone: what Drake makes of it, before init
        urdf_path = path.resolve()
        report.add([Problem(
            "WARNING", "description",
            f"none for {path.name} yet: write one with drake-rbfn mechanism init {path} "
            "--active J1,J2 --task BODY:X,Y,Z (docs/your_robot.md), then check it",
            "description",
        )])
    else:
        report.description_path = path
        try:
            description, _ = load_description(path)
        except ValueError as error:
            report.add([Problem("ERROR", "description", str(error), "description")])
        urdf_name = description.urdf if description is not None and description.urdf else \
            f"{path.stem}.urdf"
        urdf_path = (path.parent / urdf_name).resolve()
    report.urdf_path = urdf_path
    if not urdf_path.exists():
        report.add([Problem("ERROR", "urdf", f"{str(urdf_path)!r} does not exist: expected the "
                            "URDF beside the description (or its name under urdf:)", "parse")])
        return report
    packages = None
    if description is not None and description.packages:
        packages = {name: report.description_path.parent / folder
                    for name, folder in description.packages.items()}
    raw_text = urdf_path.read_text()
    try:  # as the loader prepares it: meshes resolved, collisions dropped
        prepared = prepare_urdf_text(raw_text, urdf_path, packages)
    except ValueError as error:
        report.add([Problem("ERROR", f"urdf {urdf_path.name}", str(error), "parse")])
        return report
    urdf_text = prepared.text
    if prepared.dropped_visuals:  # as the loader says it
        report.add([Problem("WARNING", "visuals", " ".join(dropped_visuals_message(
            urdf_path.name, prepared.dropped_visuals).split()), "visuals")])
    try:
        plant = make_open_chain_plant(urdf_text)
        report.loop_closures = read_loop_closures(urdf_path)
    except (RuntimeError, ValueError) as error:
        report.add([Problem("ERROR", f"urdf {urdf_path.name}",
                            f"Drake cannot parse it: {' '.join(str(error).split())}", "parse")])
        return report
    try:  # with a SceneGraph, as the SAP plant parses it: geometry (meshes) is read too
        make_discrete_plant(DiagramBuilder(), urdf_text, time_step_s=1e-3)
    except (RuntimeError, ValueError) as error:
        report.add([Problem("ERROR", f"urdf {urdf_path.name}", "Drake cannot parse it for the "
                            f"SAP plant: {' '.join(str(error).split())}", "parse")])
    _read_structure(report, plant, raw_text)
    report.add(unwelded_problems(plant))
    report.add(inertia_warnings(plant))
    # From here on the analyses assume the weld and the actuation the errors ask for, so that
    # one report names every problem of the file (and says what it assumed).
    analysis = plant
    if report.unwelded_roots:
        analysis = make_open_chain_plant(with_assumed_fixes(urdf_text,
                                                            welds=report.unwelded_roots))
        report.assumed.append(f"{_and(report.unwelded_roots)} welded to the world")
    if description is None:
        report.base_joints = base_joints(analysis)
        report.plane = plane_of_motion(analysis)
        motors = report.base_joints
    else:
        motors = [j for j in description.active_joints if plant.HasJointNamed(j)]
    unactuated = [j for j in motors if j not in report.actuators
                  and plant.GetJointByName(j).num_velocities() == 1]
    if unactuated:  # their <limit effort> apply once they have an actuator
        report.limits = joint_limits(make_open_chain_plant(with_assumed_fixes(
            urdf_text, welds=report.unwelded_roots, transmissions=unactuated)))
    if not report.loop_closures and (description is None or not description.loop_closures):
        report.add([Problem(
            "WARNING", "loop closures",
            "none in the URDF: a parallel mechanism's loops are closed by one "
            "<drake:ball_constraint> per cut (<drake:ball_constraint_body_A name=\"A\"/> "
            "<drake:ball_constraint_body_B name=\"B\"/> <drake:ball_constraint_p_AP "
            "value=\"x y z\"/> <drake:ball_constraint_p_BQ value=\"x y z\"/>) or the "
            "description's loop_closures",
            "closures",
        )])
    if not report.actuators:
        motors = report.base_joints or ["J1"]
        hint = f"; here the joints on the base, {_and(motors)}, " if report.base_joints else ""
        report.add([Problem(
            "WARNING", "actuators",
            f"none: give each motor joint a <transmission>{hint}e.g. "
            f"{transmission_xml(motors[0])}",
            "actuators",
        )])
    if description is not None:
        _check_description(report, plant, analysis, description, seed)
        if report.missing_transmissions:
            report.assumed.append(f"a <transmission> on {_and(report.missing_transmissions)}")
    elif report.loop_closures:
        _urdf_mobility(report, analysis, urdf_text, seed)
    report.add(limit_warnings(report.limits))
    report.add(collision_warnings(report.collisions))
    if description is None:
        return report
    assumed_text = with_assumed_fixes(raw_text, welds=report.unwelded_roots,
                                      transmissions=report.missing_transmissions)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mech = _load(report, description, path, None)
        if mech is None and report.assumed:  # the rest of the loader's checks, and the
            mech = _load(report, description, path, assumed_text)  # singularities
    for w in caught:
        message = " ".join(str(w.message).split())
        visuals = message.endswith(("that visual is dropped", "those visuals are dropped"))
        report.add([Problem("WARNING", "visuals" if visuals else "closed_form", message,
                            "visuals" if visuals else "description")])
    if mech is None:
        return report
    if not report.errors:  # loaded as the files are, not with the fixes assumed
        report.mechanism = mech
    k = mech.numeric_kinematics
    report.task, report.task_plane = _task_lines(mech)
    report.reference_task = tuple(float(v) for v in k.reference_task)
    report.reference_singularity = k.singularity(k.reference_positions)
    report.margins = (k.min_type1, k.min_type2)
    for key, value in zip(("type1", "type2"), report.margins, strict=True):
        if value == 0.0:
            measure = getattr(report.reference_singularity, key)
            report.add([Problem(
                "WARNING", f"singularity_margins.{key}",
                f"is 0, so the kinematics accept poses at a singularity: set it to a fraction "
                f"of the measure at the reference ({measure:.3g}), e.g. {measure / 4:.2g}",
                "description",
            )])
    if samples > 0:
        report.sampled = _sample(mech, samples, radius_m, seed)
    return report


def _and(names) -> str:
    names = list(names)
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} and {names[-1]}"


def _load(report: CheckReport, description, path: Path, urdf_text: str | None):
    """The Mechanism (None when it does not load: its error is added unless it is one the
    report has)."""
    try:
        return Mechanism(description, path, urdf_text=urdf_text)
    except (ValueError, RuntimeError) as error:
        message = " ".join(str(error).split())
        if not any(message.endswith(p.message) for p in report.errors):
            report.add([Problem("ERROR", "load", message, "load")])
        return None


def _closed_poses(closures: Closures, seed: int, free_v=None) -> list[np.ndarray]:
    """Closed poses of the open chain, moving the velocities ``free_v`` (default all): from
    its zero pose and from :data:`CLOSING_TRIES` random ones (those velocities only)."""
    plant = closures.plant
    q0 = plant.GetDefaultPositions()
    free = np.arange(plant.num_velocities()) if free_v is None else np.asarray(free_v, int)
    rng = np.random.default_rng(seed)
    poses = []
    for k in range(CLOSING_TRIES + 1):
        dv = np.zeros(plant.num_velocities())
        if k:
            dv[free] = rng.uniform(-math.pi, math.pi, free.size)
        closing = close_loops(closures, closures.step(q0, dv), free, tolerance_m=1e-10)
        if closing.closed:
            poses.append(closing.q)
    return poses


def _urdf_mobility(report: CheckReport, plant, urdf_text: str, seed: int) -> None:
    """A URDF without a description: its mobility with the joints on the base taken as the
    motors (the joints no closure determines then; not an over-actuation, which only the
    description's choice of motors can be), and a start for ``init`` (:func:`_start`)."""
    names = set()
    for c in report.loop_closures:
        names.update((c.body_A, c.body_B))
    if not all(plant.HasBodyNamed(n) for n in names):
        return  # Drake's parser names the body
    closures = Closures(plant, report.loop_closures)
    poses = _closed_poses(closures, seed)
    if not poses:
        report.mobility_note = (f"not analysed: the loops close neither from the zero pose nor "
                                f"from {CLOSING_TRIES} random ones")
        return
    m = report.mobility = mobility(closures, report.base_joints, poses[0], seed=seed)
    if m is None:
        return
    report.add([p for p in mobility_problems(m) if p.element != "active_joints"])
    if m.dof - len(m.to_fix) == len(report.base_joints) and len(m.to_fix) == m.locked_motions:
        _start(report, make_open_chain_plant(with_assumed_fixes(
            urdf_text, welds=report.unwelded_roots, fixed=m.to_fix)), seed)


def _task_point(closures) -> tuple[str, tuple[float, ...]]:
    """The body most loop closures name (a platform; of one closure, its body A) and its
    point in the first of them: ``init``'s task offered."""
    bodies = [b for c in closures for b in (c.body_A, c.body_B)]
    body = max(dict.fromkeys(bodies), key=bodies.count)
    c = next(c for c in closures if body in (c.body_A, c.body_B))
    return body, tuple(c.p_AP if c.body_A == body else c.p_BQ)


def _coordinates(report: CheckReport) -> tuple[str, ...] | None:
    """The task coordinates ``init`` is offered: x, y for two motors in a plane; x, y, phi for
    three; x, y, z for three in space."""
    return {(2, True): ("x", "y"), (3, True): ("x", "y", "phi"), (3, False): ("x", "y", "z")
            }.get((len(report.base_joints), report.plane is not None))


def _start(report: CheckReport, plant, seed: int) -> None:
    """``report.start``: of the closed poses found (:func:`_closed_poses`) on ``plant`` (the
    joints to fix fixed), the one farthest from a singularity (the larger smaller measure),
    with the base joints as the motors and :func:`_task_point` as the task (init's
    default coordinates, in the plane of motion)."""
    active, (body, point) = report.base_joints, _task_point(report.loop_closures)
    planar = report.plane is not None
    coordinates = _coordinates(report)
    if coordinates is None:
        return
    R = RollPitchYaw(PLANES[report.plane] if planar else (0.0, 0.0, 0.0)).ToRotationMatrix()
    task = TaskSpec(body, point, coordinates, frame_rotation=tuple(R.matrix().ravel()))
    best, best_measure = None, 0.0
    for q in _closed_poses(Closures(plant, report.loop_closures), seed):
        try:
            measure = NumericKinematics(plant, report.loop_closures, active, task, q,
                                        name="start").singularity(q).minimum
        except ValueError:  # not a start the kinematics take
            continue
        if measure > best_measure:
            best, best_measure = q, measure
    if best is not None and best_measure >= MIN_START_MEASURE:
        report.start = {
            j.name(): [float(v) for v in best[j.position_start():
                                               j.position_start() + j.num_positions()]]
            for j in joints(plant) if j.num_positions()}
        report.start_measure = best_measure


def _check_description(report: CheckReport, plant, analysis, description, seed: int) -> None:
    """The loader's traps that need the description (all of them, not just the first); the
    mobility on ``analysis``, the plant with the weld the errors ask for."""
    active = list(description.active_joints)
    report.active_joints = active
    names = {r.name for r in report.joints}
    known = [j for j in active if j in names]
    problems = actuator_problems(plant, known)
    report.missing_transmissions = [j for j in known if j not in report.actuators]
    report.add(problems)
    report.add(task_count_problems(description.task.coordinates, active))
    extra = []
    for c in description.loop_closures:
        if isinstance(c, LoopClosureDescription) and plant.HasBodyNamed(c.body_A) and \
                plant.HasBodyNamed(c.body_B) and len(c.p_AP_m) == len(c.p_BQ_m) == 3:
            extra.append(LoopClosure(c.body_A, tuple(c.p_AP_m), c.body_B, tuple(c.p_BQ_m)))
    report.loop_closures = report.loop_closures + extra
    if not report.loop_closures or len(known) != len(active):
        return  # the loader's own message says why
    try:
        q_ref = reference_configuration(analysis, description.reference_positions, "", "")
    except ValueError:
        return
    report.mobility = mobility(Closures(analysis, report.loop_closures), active, q_ref,
                               seed=seed)
    if report.mobility is not None:
        report.add(mobility_problems(report.mobility))


def _shown(path: Path) -> str:
    """``path`` relative to the working directory when it is below it."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _format(r: CheckReport) -> list[str]:
    urdf = "-" if r.urdf_path is None else _shown(r.urdf_path)
    if r.urdf_path is not None and r.description_path is not None and \
            r.urdf_path.parent == r.description_path.resolve().parent:
        urdf = r.urdf_path.name  # beside the description
    out = [f"mechanism {r.target}: description {r.description_path or '-'}, URDF {urdf}"]
    if r.joints:
        mass, inertia = r.mass_kg, r.inertia_kgm2
        out.append(f"bodies ({len(r.bodies)}): {', '.join(r.bodies)}")
        if mass is not None:
            out.append(f"  mass {mass.smallest:.3g} kg ({mass.smallest_body}) to "
                       f"{mass.largest:.3g} kg ({mass.largest_body}); principal inertia about "
                       f"the COM {inertia.smallest:.3g} ({inertia.smallest_body}) to "
                       f"{inertia.largest:.3g} kg m^2 ({inertia.largest_body})")
        out.append(f"joints ({len(r.joints)}, URDF order; nq {r.num_positions}, nv "
                   f"{r.num_velocities}; q[i]: its first position in the plant's q):")
        limits = {lim.joint: lim for lim in r.limits}
        for j in r.joints:
            text = f"  {j.name:<14} {j.type:<10} {j.dof} DoF"
            if j.dof:
                text += f"  q[{j.position_start}]"
            if j.name in r.active_joints:
                text += "  active"
            if j.actuated:
                lim = limits[j.name]
                force, speed = ("N", "m/s") if j.type == "prismatic" else ("N m", "rad/s")
                effort = "none" if math.isinf(lim.effort) else f"{lim.effort:g} {force}"
                velocity = "none" if math.isinf(lim.velocity) else f"{lim.velocity:g} {speed}"
                text += f"  actuator (URDF limits: effort {effort}, velocity {velocity})"
            out.append(text)
        out.append(f"loop closures ({len(r.loop_closures)}): P of body A = Q of body B, m"
                   if r.loop_closures else "loop closures: none")
        out.extend(f"  {_closure_line(c)}" for c in r.loop_closures)
        out.append(f"actuators ({len(r.actuators)}, the order of u): {_named(r.actuators)}; "
                   f"active_joints: {_named(r.active_joints)}")
        if r.assumed:
            out.append(f"assumed below, as the ERRORs ask: {'; '.join(r.assumed)}")
        m = r.mobility
        if m is not None:
            which = f"{m.num_active} active joints" if r.description_path is not None else (
                f"the {m.num_active} joints on the base taken as the motors "
                f"({_named(r.base_joints)}; no description yet)")
            start = "the reference" if r.description_path is not None else "a closed pose"
            out.append(f"mobility after closure: {m.dof} DoF (nv {m.num_velocities} - rank(dH/dv) "
                       f"{m.rank} of {m.closure_rows} rows; {start} and "
                       f"{m.configurations - 1} random closed configurations) for {which}")
            out.append(f"undetermined joints: {_named(m.undetermined)}; unwelded roots: "
                       f"{_named(r.unwelded_roots)}; missing transmissions: "
                       f"{_named(r.missing_transmissions)}")
        else:
            out.append(f"mobility: {r.mobility_note or 'not analysed'}; unwelded roots: "
                       f"{_named(r.unwelded_roots)}; missing transmissions: "
                       f"{_named(r.missing_transmissions)}")
        if r.plane is not None:
            out.append(f"plane of motion: every joint turns about the world's "
                       f"{ {'yz': 'x', 'xz': 'y', 'xy': 'z'}[r.plane]} axis, so the task is in "
                       f"its {r.plane} plane (mechanism init --plane {r.plane})")
        out.append(f"collision geometry: {_named([f'{k} ({v})' for k, v in r.collisions.items()])}"
                   " (the project simulates no contact)")
    if r.task:
        out.append(f"task: {r.task}")
        out.append(f"  {r.task_plane}")
    if r.reference_singularity is not None:
        s, (m1, m2) = r.reference_singularity, r.margins
        out.append(f"reference: task point {_fmt(np.round(r.reference_task, 9) + 0.0)}; "
                   "singularity measures "
                   f"type I {s.type1:.3g}, type II {s.type2:.3g} (margins {m1:g}, {m2:g})")
    if r.sampled is not None:
        s = r.sampled
        if s.reached:
            out.append(f"sampled workspace: {s.reached} of {s.samples} task points within "
                       f"{s.radius_m:.3g} m of the reference reached; smallest type I "
                       f"{s.type1:.3g} at {_fmt(s.type1_at)}, type II {s.type2:.3g} at "
                       f"{_fmt(s.type2_at)}; {s.below_margins} below the margins")
        else:
            out.append(f"sampled workspace: none of {s.samples} task points within "
                       f"{s.radius_m:.3g} m of the reference reached")
    if r.plants is not None:
        p = r.plants
        parts = []
        for kind, errors in p.rms.items():
            parts.append(f"{kind} " + ", ".join(
                f"{c} {1e3 * v:.3g} {'mrad' if c == 'phi' else 'mm'}" for c, v in errors.items()))
        out.append(f"scenario {p.scenario} for {p.duration_s:g} s, RMS errors: {'; '.join(parts)}")
    out.extend(p.line for p in r.problems)
    n_e, n_w = len(r.errors), len(r.warnings)
    out.append("OK: no problems found" if not r.problems else
               f"{n_e} error{'s' if n_e != 1 else ''}, {n_w} warning{'s' if n_w != 1 else ''}")
    steps = next_steps(r)
    if steps:
        out.append("what to do next, in this order:")
        out.extend(f"  {k}. {step}" for k, step in enumerate(steps, 1))
    return out


def next_steps(r: CheckReport) -> list[str]:
    """The fixes of the report's problems, one line per kind (:data:`~.structure.FIX_ORDER`:
    the URDF's structure, its numbers, the description, the scenario), then the command to
    run next."""
    found: dict[str, list[Problem]] = {}
    for p in r.problems:
        found.setdefault(p.kind or "load", []).append(p)
    urdf = "the URDF" if r.urdf_path is None else r.urdf_path.name

    def names(kind: str) -> list[str]:
        return list(dict.fromkeys(p.element.split(" ", 1)[-1] for p in found[kind]))

    steps = []
    for kind in FIX_ORDER:
        if kind not in found:
            continue
        if kind == "parse":
            steps.append(f"{urdf}: make Drake parse it (the ERROR urdf line)")
        elif kind == "weld":
            roots = names(kind)
            steps.append(f"{urdf}: weld {_and(roots)} to the world, e.g. {weld_xml(roots[0])}")
        elif kind == "joints":
            m = r.mobility
            if m is not None and m.locked_motions:
                them = "it" if len(m.to_fix) == 1 else "them"
                steps.append(f"{urdf}: make {_and(m.to_fix)} type=\"fixed\" (no closure and no "
                             f"motor determines {them})")
            if m is not None and m.dof < m.num_active:
                steps.append(f"description: actuate {m.dof} joints, or remove a closure (the "
                             "ERROR active_joints line)")
        elif kind == "actuators":
            extra = [j for j in r.actuators if r.active_joints and j not in r.active_joints]
            motors = r.missing_transmissions or ([] if r.actuators else r.base_joints)
            if motors:
                steps.append(f"{urdf}: a <transmission> on {_and(motors)}, e.g. "
                             f"{transmission_xml(motors[0])}")
            elif not r.actuators:
                steps.append(f"{urdf}: a <transmission> on each motor joint, e.g. "
                             f"{transmission_xml('J1')}")
            if extra:
                steps.append(f"description: {_and(extra)} in active_joints, or no "
                             "<transmission> on them")
        elif kind == "closures":
            steps.append(f"{urdf}: close each loop by a <drake:ball_constraint> at its cut "
                         "(docs/your_robot.md)")
        elif kind == "inertia":
            steps.append(f"{urdf}: correct the <inertial> of {_and(names(kind))} (mass in kg, "
                         "inertia in kg m^2)")
        elif kind == "limits":
            steps.append(f"{urdf}: make {_and(names(kind))} type=\"continuous\" unless their "
                         "position limits are meant")
        elif kind == "collisions":
            steps.append(f"{urdf}: remove the <collision> elements of {_and(names(kind))}")
        elif kind == "visuals":
            steps.append("optional: the missing mesh files where the URDF names them (they "
                         "only draw the robot)")
        elif kind == "description" and r.description_path is None:
            plane = f" --plane {r.plane}" if r.plane not in (None, "xy") else ""
            motors = ",".join(r.base_joints) if r.base_joints else "J1,J2"
            task = "BODY:X,Y,Z"
            if r.loop_closures:
                body, point = _task_point(r.loop_closures)
                task = f"{body}:{','.join(f'{v:g}' for v in point)}"
            guess = " ".join(f"{n}={','.join(f'{v:.2f}' for v in values)}"
                             for n, values in r.start.items())
            guess = f" --guess {guess}" if guess else ""
            notes = ["the task: a point the loop closures join, or any BODY:X,Y,Z"] if \
                r.loop_closures else []
            notes.append(f"the guess: the closed pose found farthest from a singularity "
                         f"(measures {r.start_measure:.2g} or more), or the pose you want" if guess
                         else "--guess J=VALUE for the pose you want")
            coordinates = _coordinates(r)
            if coordinates not in (None, ("x", "y")):
                plane += f" --coordinates {','.join(coordinates)}"
            steps.append(f"drake-rbfn mechanism init {_shown(r.urdf_path)} --active {motors} "
                         f"--task {task}{plane}{guess} ({'; '.join(notes)}; it checks the "
                         "description it writes)")
        elif kind == "description":
            fields = [n for n in names(kind) if n != "closed_form"]
            if "closed_form" in names(kind):
                steps.append("description: remove closed_form (it does not describe this "
                             "mechanism: the general computation is used)")
            if fields:
                steps.append(f"description: {_and(fields)} (the lines above)")
        elif kind == "load":
            steps.append(f"{_and(names(kind))}: the fix its line names")
        elif kind == "scenario":
            joints_ = [n for n in names(kind) if n in {lim.joint for lim in r.limits}]
            others = [n for n in names(kind) if n not in joints_]
            if joints_:
                steps.append(f"each scenario: actuators: {{torque_limit_Nm: .inf}} (no limit) "
                             f"or the motors' own, unless the URDF's effort limits of "
                             f"{_and(joints_)} are the motors'")
            if others:
                steps.append(f"{_and(others)}: the fix its line names")
    if steps and r.description_path is not None and (r.errors or "weld" in found):
        steps.append(f"drake-rbfn mechanism check {r.target} again")
    return steps
