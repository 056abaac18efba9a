"""What Drake makes of a mechanism's URDF, and the traps the loader refuses by name.

A URDF written for another library, or by hand, can parse into a plant this project cannot
use, and the failure then shows up far from its cause (a zero quaternion, a type II
singularity at every pose, mismatched port sizes at simulation time). Each function here
finds one such trap on the open-chain plant and returns :class:`Problem`\\ s: one line each,
naming the element and the fix. The loader (:class:`~.mechanism.Mechanism`) raises the first
ERROR before any kinematics runs; ``drake-rbfn mechanism check`` (:mod:`.check`) reports
them all.

* :func:`unwelded_roots` - links no joint attaches to the world (Drake makes them floating);
* :func:`actuator_problems` - active joints without a ``<transmission>``, actuators on other
  joints (their order may differ from ``active_joints``': the plants' front blocks permute
  the torques, :meth:`~drake_rbfn.mechanisms.mechanism.Mechanism.actuation_selection`);
* :func:`task_count_problems` - as many task coordinates as actuated joints;
* :func:`mobility_problems` - joints no closure and no actuator determines, or fewer degrees
  of freedom than actuators (:func:`~.assembly.mobility`);
* :func:`limit_warnings`, :func:`collision_warnings` - what the URDF says that the two plants
  treat differently (effort, velocity and position limits; collision geometry);
* :func:`inertia_warnings` - a body whose mass or inertia is orders of magnitude off the rest of
  the robot, or denser than any material for its inertia (a CAD export's unit or placeholder
  error far more often than a design);
* :func:`with_assumed_fixes` - the URDF's text with the welds and transmissions the errors
  ask for, so that ``mechanism check`` analyses the rest as if they were made;
  :func:`base_joints` and :func:`plane_of_motion` - the likely motors and ``--plane`` of a URDF
  that has no description yet.

May import: pydrake, NumPy and the modules of this package below :mod:`.mechanism`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, JointActuatorIndex, JointIndex

from .assembly import Mobility

FIX_ORDER = ("parse", "weld", "joints", "actuators", "closures", "inertia", "limits",
             "collisions", "visuals", "description", "load", "scenario")
"""The kinds of :class:`Problem`, in the order their fixes are best made: the URDF's structure
first (a later analysis rests on it), then its numbers, the description, the scenario."""


@dataclass(frozen=True)
class Problem:
    """One finding: ``severity`` ``"ERROR"`` (the mechanism cannot be used) or ``"WARNING"``,
    the ``element`` it is about (``"link base"``, ``"joint a2"``, ``"task.coordinates"``),
    ``text``: what is wrong and the fix, and its ``kind`` (one of :data:`FIX_ORDER`; ``""``
    for a finding whose fix is in its text alone)."""

    severity: str
    element: str
    text: str
    kind: str = ""

    @property
    def line(self) -> str:
        return f"{self.severity} {self.element}: {self.text}"

    @property
    def message(self) -> str:
        """The loader's error text (after the description's file name)."""
        return f"{self.element}: {self.text}"


def _names(values: Sequence[str]) -> str:
    return "[" + ", ".join(values) + "]"


def joints(plant: MultibodyPlant) -> list:
    return [plant.get_joint(JointIndex(k)) for k in range(plant.num_joints())]


def actuated_joints(plant: MultibodyPlant) -> list[str]:
    """The joints of the plant's actuators, in actuator order (the order of ``u``)."""
    return [
        plant.get_joint_actuator(JointActuatorIndex(k)).joint().name()
        for k in range(plant.num_actuators())
    ]


def unwelded_roots(plant: MultibodyPlant) -> list[str]:
    """Links that Drake made floating bodies: no joint attaches them (or their tree) to the
    world."""
    return [
        plant.get_body(BodyIndex(k)).name()
        for k in range(1, plant.num_bodies())
        if plant.get_body(BodyIndex(k)).is_floating_base_body()
    ]


def weld_xml(link: str) -> str:
    """The URDF element that welds ``link`` to the world at the world's origin."""
    return (f'<joint name="{link}_weld" type="fixed"><parent link="world"/>'
            f'<child link="{link}"/></joint>')


def unwelded_problems(plant: MultibodyPlant) -> list[Problem]:
    return [
        Problem(
            "ERROR",
            f"link {name}",
            "no joint attaches it to the world, so Drake makes it a floating body (a free "
            "joint of 7 positions that the description cannot set): add a fixed joint from "
            f"world to {name} (or the joint that mounts it), e.g. {weld_xml(name)}",
            "weld",
        )
        for name in unwelded_roots(plant)
    ]


def with_assumed_fixes(urdf_text: str, *, welds: Sequence[str] = (),
                       transmissions: Sequence[str] = (), fixed: Sequence[str] = ()) -> str:
    """``urdf_text`` with :func:`weld_xml` for each link of ``welds`` and
    :func:`transmission_xml` for each joint of ``transmissions`` (before its ``</robot>``), and
    each joint of ``fixed`` made ``type="fixed"``."""
    for joint in fixed:
        def make_fixed(match: re.Match) -> str:
            return re.sub(r'\btype\s*=\s*(["\'])[^"\']*\1', 'type="fixed"', match.group(0), count=1)

        urdf_text = re.sub(rf'<joint\b[^>]*\bname\s*=\s*(["\']){re.escape(joint)}\1[^>]*>',
                           make_fixed, urdf_text, count=1)
    added = "".join(f"  {weld_xml(link)}\n" for link in welds) + "".join(
        f"  {transmission_xml(joint)}\n" for joint in transmissions)
    if not added:
        return urdf_text
    end = urdf_text.rindex("</robot>")
    return urdf_text[:end] + added + urdf_text[end:]


PLANES = {
    "xy": (0.0, 0.0, 0.0),  # the world's x-y plane (the task frame is the world's)
    "xz": (math.pi / 2, 0.0, 0.0),  # T's x = world x, T's y = world z (up)
    "yz": (math.pi / 2, 0.0, math.pi / 2),  # T's x = world y, T's y = world z (up)
}
"""``--plane``: the task frame's roll-pitch-yaw (rad) whose x-y plane is that world plane."""


def base_joints(plant: MultibodyPlant) -> list[str]:
    """The moving joints mounted on the world or on a body welded to it, in joint order: a
    parallel mechanism's usual motors."""
    fixed = {plant.world_body().index()}
    grew = True
    while grew:  # the bodies welded to the world, through chains of fixed joints
        grew = False
        for joint in joints(plant):
            if joint.num_velocities() == 0 and joint.parent_body().index() in fixed and \
                    joint.child_body().index() not in fixed:
                fixed.add(joint.child_body().index())
                grew = True
    return [j.name() for j in joints(plant)
            if j.num_velocities() and j.parent_body().index() in fixed]


def plane_of_motion(plant: MultibodyPlant) -> str | None:
    """``"xy"``, ``"xz"`` or ``"yz"``: the world plane of a mechanism whose moving joints are
    all revolute about one world axis at the default pose (z, y or x); else None."""
    context = plant.CreateDefaultContext()
    normals = set()
    for joint in joints(plant):
        if not joint.num_velocities():
            continue
        if joint.type_name() != "revolute":
            return None
        R = joint.frame_on_parent().CalcPoseInWorld(context).rotation().matrix()
        axis = R @ joint.revolute_axis()
        k = int(np.argmax(np.abs(axis)))
        if abs(abs(axis[k]) - 1.0) > 1e-9:
            return None
        normals.add(k)
    return {0: "yz", 1: "xz", 2: "xy"}.get(normals.pop()) if len(normals) == 1 else None


def transmission_xml(joint: str) -> str:
    """The URDF element that gives ``joint`` an actuator (Drake's JointActuator)."""
    return (
        f'<transmission name="{joint}_transmission" type="SimpleTransmission">'
        f'<actuator name="{joint}_motor"/><joint name="{joint}"/>'
        "<mechanicalReduction>1</mechanicalReduction></transmission>"
    )


def actuator_problems(plant: MultibodyPlant, active_joints: Sequence[str]) -> list[Problem]:
    """The plants take one torque per actuator, and the controllers give one per active joint:
    the two must be the same joints (in any order: the torques are permuted into the
    plant's actuator order in front of either plant)."""
    actuated = actuated_joints(plant)
    problems = []
    for name in active_joints:
        if name not in actuated:
            problems.append(Problem(
                "ERROR",
                f"joint {name}",
                "is in active_joints but has no <transmission>, so Drake gives it no actuator "
                f"(the plants' actuation input would take {len(actuated)} torque(s) for "
                f"{len(active_joints)} active joints): add {transmission_xml(name)} to the URDF",
                "actuators",
            ))
    for name in actuated:
        if name not in active_joints:
            problems.append(Problem(
                "ERROR",
                f"joint {name}",
                "has a <transmission> (an actuator) but is not in active_joints: the plants "
                "take one torque per actuator; add it to active_joints or remove its "
                "<transmission>",
                "actuators",
            ))
    return problems


def task_count_problems(
    coordinates: Sequence[str], active_joints: Sequence[str]
) -> list[Problem]:
    if len(coordinates) == len(active_joints):
        return []
    return [Problem(
        "ERROR",
        "task.coordinates",
        f"{_names(coordinates)} are {len(coordinates)} task coordinates for "
        f"{len(active_joints)} active_joints {_names(active_joints)}: expected as many as "
        "the actuated joints (the controllers invert a square task Jacobian)",
        "description",
    )]


def mobility_problems(m: Mobility) -> list[Problem]:
    """Joints that no closure and no actuator determines; fewer DoF than actuators."""
    problems = []
    counts = (
        f"the closed chain has {m.dof} DoF (nv {m.num_velocities} - rank(dH/dv) {m.rank}) "
        f"for {m.num_active} active joints"
    )
    if m.locked_motions:
        free = m.undetermined
        what = f"joint {free[0]}" if len(free) == 1 else f"joints {', '.join(free)}"
        motions = f"{m.locked_motions} motion{'s' if m.locked_motions > 1 else ''}"
        if len(free) == len(m.to_fix):
            fix = f"make {' and '.join(m.to_fix)} fixed (type=\"fixed\") or actuate "
            fix += "it" if len(free) == 1 else "them"
        else:
            fix = (
                f"make {len(m.to_fix)} of them fixed (type=\"fixed\"), e.g. "
                f"{', '.join(m.to_fix)}, or actuate {'it' if len(m.to_fix) == 1 else 'them'}"
            )
        problems.append(Problem(
            "ERROR",
            what,
            f"no loop closure and no actuator determines {'it' if len(free) == 1 else 'them'}: "
            f"with the actuators locked {'it moves' if len(free) == 1 else 'they move'} "
            f"({motions}; {counts}), so the type II measure is 0 at every pose: {fix} "
            "(active_joints and a <transmission>)",
            "joints",
        ))
    if m.dof < m.num_active:
        tied = ", ".join(m.tied_active) or "the active joints"
        problems.append(Problem(
            "ERROR",
            "active_joints",
            f"over-constrained: {counts}, so {tied} cannot move independently (redundant "
            f"actuation): actuate {m.dof} joint{'s' if m.dof != 1 else ''} or remove a "
            "closure",
            "joints",
        ))
    return problems


def _finite(values) -> list[float]:
    return [float(v) for v in values if math.isfinite(v)]


@dataclass(frozen=True)
class JointLimits:
    """What a joint's URDF ``<limit>`` became in the plant (inf where none)."""

    joint: str
    effort: float  # N m (N), the actuator's effort limit; inf for none or no actuator
    velocity: float  # rad/s (m/s), the largest |upper velocity limit|
    position: tuple[float, float] | None  # rad (m), (lower, upper) of a one-DoF joint


def joint_limits(plant: MultibodyPlant) -> list[JointLimits]:
    """Every moving joint's limits, in joint order."""
    effort = {
        plant.get_joint_actuator(JointActuatorIndex(k)).joint().name():
        plant.get_joint_actuator(JointActuatorIndex(k)).effort_limit()
        for k in range(plant.num_actuators())
    }
    out = []
    for joint in joints(plant):
        if not joint.num_velocities():
            continue
        velocity = max(abs(v) for v in joint.velocity_upper_limits())
        lower, upper = joint.position_lower_limits(), joint.position_upper_limits()
        position = None
        if joint.num_positions() == 1 and (_finite(lower) or _finite(upper)):
            position = (float(lower[0]), float(upper[0]))
        out.append(JointLimits(joint.name(), effort.get(joint.name(), math.inf),
                               velocity, position))
    return out


def limit_warnings(limits: Sequence[JointLimits]) -> list[Problem]:
    """The URDF's limits a run meets: effort limits (both plants apply them unless the
    scenario overrides them) and position limits (the SAP plant enforces them, the reduced
    plant does not)."""
    problems = []
    for lim in limits:
        if math.isfinite(lim.effort):
            problems.append(Problem(
                "WARNING",
                f"joint {lim.joint}",
                f"the URDF limits its actuator to {lim.effort:g} N m (<limit effort>): both "
                "plants clamp the torque there (a run that saturates says so) unless the "
                "scenario's actuators.torque_limit_Nm says otherwise (.inf: no limit)",
                "scenario",
            ))
        if lim.position is not None:
            problems.append(Problem(
                "WARNING",
                f"joint {lim.joint}",
                f"the URDF limits its position to [{lim.position[0]:g}, {lim.position[1]:g}] "
                "(<limit lower upper>), which the SAP plant enforces and the reduced plant "
                "does not: make it type=\"continuous\" unless the limit is meant",
                "limits",
            ))
    return problems


def collision_warnings(counts: dict[str, int]) -> list[Problem]:
    """``counts``: link -> its number of ``<collision>`` elements."""
    return [
        Problem(
            "WARNING",
            f"link {link}",
            f"has {n} <collision> geometr{'y' if n == 1 else 'ies'}: the project simulates no "
            "contact (the SAP plant would compute contact with it, the reduced plant would "
            "not): remove the <collision> elements",
            "collisions",
        )
        for link, n in counts.items()
        if n
    ]


OUTLIER_RATIO = 1e3
"""A body's mass, or its largest principal moment of inertia, more than this many times the
median of the other bodies' is orders of magnitude off the rest of the robot. (A light body,
a marker's usual 1e-9 kg, is not flagged: it adds nothing to the dynamics.)"""

DENSEST_MATERIAL_KG_M3 = 22590.0
"""kg/m^3, osmium's density, the densest of the elements (tungsten 19 300, steel 7 850)."""

DENSITY_LIMIT_KG_M3 = 1e5
"""kg/m^3: a body whose inertia needs a density above this somewhere (:func:`least_density`)
is denser than any material: 4.4 x osmium's, a margin for idealised inertias (a hand-written
model's small inertia on a light part). A real part's bound is at most its density (a uniform
ball's equals it: steel's 7 850); the packaged models' bounds are at most 1.9e3 kg/m^3."""


def least_density(mass_kg: float, moments_kgm2) -> float:
    """kg/m^3: the least peak density of a body of this mass and these principal moments of
    inertia about its COM.

    Its polar moment ``J = (I1 + I2 + I3) / 2`` is ``m k^2``, ``k`` the RMS distance of its
    mass from the COM. Of all bodies of mass ``m`` whose density nowhere exceeds ``rho``, the
    uniform ball of that density has the least ``J`` (its mass nearest the COM), ``3/5 m
    R^2`` with ``m = rho 4/3 pi R^3``; so a body of ``J = m k^2`` reaches at least the density
    of the uniform ball of radius ``R = sqrt(5/3) k``. Infinite for a point mass (k = 0)."""
    k2 = float(np.sum(moments_kgm2)) / (2.0 * mass_kg)
    radius = math.sqrt(5.0 / 3.0 * k2)
    return math.inf if radius == 0.0 else mass_kg / (4.0 / 3.0 * math.pi * radius**3)


def inertia_warnings(plant: MultibodyPlant) -> list[Problem]:
    """Bodies (of nonzero mass) with a mass or largest principal moment of inertia more than
    :data:`OUTLIER_RATIO` times the median of the other bodies', or whose inertia needs a
    density above :data:`DENSITY_LIMIT_KG_M3` (a point mass, zero inertia, is taken as meant):
    one WARNING each, naming its values and the rest of the robot's."""
    context = plant.CreateDefaultContext()
    bodies = {}
    for k in range(1, plant.num_bodies()):
        body = plant.get_body(BodyIndex(k))
        M = body.CalcSpatialInertiaInBodyFrame(context)
        if M.get_mass() > 0:
            moments = M.Shift(M.get_com()).CalcRotationalInertia().CalcPrincipalMomentsOfInertia()
            bodies[body.name()] = (M.get_mass(), np.maximum(moments, 0.0))
    problems = []
    for name, (mass, moments) in bodies.items():
        others = [v for n, v in bodies.items() if n != name]
        found = []
        if len(others) >= 2:
            for what, value, unit, rest in (
                ("mass", mass, "kg", [m for m, _ in others]),
                ("largest principal moment of inertia", float(np.max(moments)), "kg m^2",
                 [float(np.max(i)) for _, i in others]),
            ):
                median = float(np.median(rest))
                if median > 0 and value > OUTLIER_RATIO * median and not found:
                    found.append(f"{what} {value:.3g} {unit}, {value / median:.2g} times the "
                                 f"median of the other {len(rest)} bodies' ({median:.3g} {unit})")
        density = least_density(mass, moments)
        if np.any(moments > 0) and density > DENSITY_LIMIT_KG_M3:
            k = math.sqrt(float(np.sum(moments)) / (2 * mass))
            what = "" if found and found[0].startswith("mass") else f"mass {mass:.3g} kg "
            found.append(f"{what}within {k:.3g} m RMS of its COM (its inertia), so at least "
                         f"{density:.2g} kg/m^3 somewhere: denser than any material (osmium "
                         f"{DENSEST_MATERIAL_KG_M3:.0f} kg/m^3)")
        if found:
            problems.append(Problem(
                "WARNING",
                f"link {name}",
                ", ".join(found) + ": a CAD export's unit or placeholder error far more often "
                "than a design: correct its <inertial> (mass in kg, inertia in kg m^2 about the "
                "COM; a marker body's: a few grams)",
                "inertia",
            ))
    return problems
