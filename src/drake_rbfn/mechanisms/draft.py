"""``drake-rbfn mechanism init``: a first description of a URDF, its loops closed from a guess.

:func:`draft_description` parses the URDF into the open-chain plant, refuses what the loader
would refuse in the URDF itself (:mod:`.structure`: an unwelded root, a missing transmission,
a joint no closure determines) and unknown names, and closes the loops of the
``<drake:ball_constraint>`` elements from the zero pose (each joint's default: 0, a ball
joint's identity) with the given guesses applied: the active joints are held at their values
and the passive ones found by the Newton homotopy of :func:`~.assembly.close_loops`. The
result is a :class:`Draft`: the closed pose, its singularity measures, and the description's
YAML text - ``reference_positions`` keyed by joint name in the URDF's joint order with a
comment per joint, the task, and ``singularity_margins`` at :data:`MARGIN_FRACTION` of the
measures found.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.math import RollPitchYaw
from pydrake.multibody.tree import BodyIndex

from .assembly import Closures, close_loops, mobility
from .kinematics import TASK_COORDINATES, NumericKinematics, SingularityMeasure, TaskSpec
from .mechanism import PLANAR_TOLERANCE
from .structure import (
    PLANES,
    Problem,
    actuator_problems,
    joints,
    mobility_problems,
    unwelded_problems,
)
from .urdf import joint_names_in_file, make_open_chain_plant, read_loop_closures

MARGIN_FRACTION = 0.25
"""The margins written: this fraction of each singularity measure at the closed pose."""



@dataclass(frozen=True)
class Draft:
    """What :func:`draft_description` found and wrote."""

    yaml_text: str
    q: np.ndarray  # the closed pose, plant positions (rad, m)
    gap_m: float  # m, the largest closure gap there
    measures: SingularityMeasure  # at that pose
    task_point: np.ndarray  # the task coordinates there (m; phi rad)


def _refuse(problems: Sequence[Problem], urdf_name: str) -> None:
    for p in problems:
        if p.severity == "ERROR":
            raise ValueError(f"{urdf_name}: {p.message} (drake-rbfn mechanism check {urdf_name} "
                             "names every problem of the file, the fixes in order)")


def _number(v: float) -> str:
    return f"{v:.12g}" if v != 0 else "0.0"


def _list(values) -> str:
    return "[" + ", ".join(_number(float(v)) for v in values) + "]"


def _round_down(value: float) -> float:
    """Two significant digits, rounded toward zero."""
    if value <= 0:
        return 0.0
    scale = 10 ** (math.floor(math.log10(value)) - 1)
    return math.floor(value / scale) * scale


def draft_description(
    urdf_path: str | Path,
    *,
    active_joints: Sequence[str],
    task_body: str,
    point_m: Sequence[float] = (0.0, 0.0, 0.0),
    coordinates: Sequence[str] | None = None,
    frame_rpy_rad: Sequence[float] = (0.0, 0.0, 0.0),
    guesses: dict[str, Sequence[float]] | None = None,
    yaml_path: str | Path | None = None,
    command: str = "",
) -> Draft:
    """A first description of ``urdf_path`` (see the module docstring).

    Args:
        active_joints: the actuated joints (one DoF each), in the order of the URDF's
            ``<transmission>`` elements.
        task_body, point_m: the controlled point, m in that body's frame.
        coordinates: ``[x, y]``, ``[x, y, phi]`` or ``[x, y, z]`` (default ``[x, y]`` for two
            active joints; required otherwise).
        frame_rpy_rad: the task frame's roll-pitch-yaw in the world (rad, :data:`PLANES`).
        guesses: joint -> positions (rad or m, one per position) replacing the zero pose's.
        yaml_path: where the description goes (its ``urdf:`` is relative to it; default the
            URDF's path with ``.yaml``).
        command: the command line, written in the header.

    Raises a one-line ``ValueError`` for an unknown joint or body, a bad guess, a URDF the
    loader would refuse, loops Newton cannot close from the guess (which closure and by how
    much), a closed pose at a singularity or out of the task frame's plane.
    """
    urdf_path = Path(urdf_path)
    name = urdf_path.name
    if not urdf_path.exists():
        raise ValueError(f"URDF {str(urdf_path)!r} does not exist")
    yaml_path = Path(yaml_path) if yaml_path is not None else urdf_path.with_suffix(".yaml")
    text = urdf_path.read_text()
    try:
        plant = make_open_chain_plant(text)
        closures = read_loop_closures(urdf_path)
    except (RuntimeError, ValueError) as error:
        raise ValueError(f"{name}: Drake cannot parse it: {' '.join(str(error).split())}") from None
    _refuse(unwelded_problems(plant), name)
    moving = [j for j in joints(plant) if j.num_positions()]
    names = [j.name() for j in moving]
    listing = f"(joints: {', '.join(names)})"
    active = list(active_joints)
    if not active:
        raise ValueError("--active is empty: expected the actuated joints, e.g. --active a1,a2")
    for j in active:
        if j not in names:
            raise ValueError(f"--active names {j!r}, not a moving joint of {name} {listing}")
        if plant.GetJointByName(j).num_velocities() != 1:
            raise ValueError(f"--active names {j!r}, a joint of "
                             f"{plant.GetJointByName(j).num_velocities()} DoF: expected one-DoF "
                             "joints (revolute or prismatic)")
    if len(set(active)) != len(active):
        raise ValueError(f"--active {','.join(active)}: expected distinct joints")
    if not plant.HasBodyNamed(task_body):
        bodies = [plant.get_body(BodyIndex(k)).name() for k in range(1, plant.num_bodies())]
        raise ValueError(f"--task names body {task_body!r}, not a link of {name} "
                         f"(links: {', '.join(bodies)})")
    point = [float(v) for v in point_m]
    if len(point) != 3 or not all(math.isfinite(v) for v in point):
        raise ValueError(f"--task point {point_m}: expected three finite numbers X,Y,Z (m)")
    if coordinates is None:
        if len(active) != 2:
            raise ValueError(f"--coordinates: expected x,y,phi or x,y,z for {len(active)} "
                             "active joints (x,y is the default for two)")
        coordinates = ("x", "y")
    coordinates = tuple(coordinates)
    if coordinates not in TASK_COORDINATES:
        raise ValueError(f"--coordinates {','.join(coordinates)}: expected x,y or x,y,phi or "
                         "x,y,z")
    if len(coordinates) != len(active):
        raise ValueError(f"--coordinates {','.join(coordinates)}: {len(coordinates)} task "
                         f"coordinates for {len(active)} active joints; expected as many")
    _refuse(actuator_problems(plant, active), name)
    if not closures:
        raise ValueError(f"{name} has no <drake:ball_constraint>: expected one per loop "
                         "(see docs/mechanisms.md)")
    q0 = plant.GetDefaultPositions().copy()
    guessed = {}
    for joint, values in (guesses or {}).items():
        if joint not in names:
            raise ValueError(f"--guess names {joint!r}, not a moving joint of {name} {listing}")
        j = plant.GetJointByName(joint)
        values = [float(v) for v in values]
        if len(values) != j.num_positions() or not all(math.isfinite(v) for v in values):
            raise ValueError(f"--guess {joint}={','.join(map(str, values))}: expected "
                             f"{j.num_positions()} finite value(s) (rad or m)")
        q0[j.position_start() : j.position_start() + j.num_positions()] = values
        guessed[joint] = values
    active_v = [plant.GetJointByName(j).velocity_start() for j in active]
    passive_v = np.setdiff1d(np.arange(plant.num_velocities()), active_v)
    loops = Closures(plant, closures)
    closing = close_loops(loops, q0, passive_v)
    if not closing.closed:
        k = int(np.argmax(closing.gaps_m))
        c = closures[k]
        held = ", ".join(f"{j}={_number(q0[plant.GetJointByName(j).position_start()])}"
                         for j in active)
        passive = [n for n in names if n not in active]
        raise ValueError(
            f"{name}: Newton cannot close the loops from the guess (active joints held at "
            f"{held}): closure #{k} ({c.body_A} {list(c.p_AP)} = {c.body_B} {list(c.p_BQ)}) "
            f"stayed open by {closing.gaps_m[k]:.3g} m: give --guess J=VALUE (rad or m) for "
            f"the active joints and, if needed, the passive ones ({', '.join(passive)}) near a "
            "closed pose")
    q = closing.q
    found = mobility(loops, active, q)
    if found is not None:
        _refuse(mobility_problems(found), name)
    R_WT = RollPitchYaw(list(frame_rpy_rad)).ToRotationMatrix().matrix()
    task = TaskSpec(task_body, tuple(point), coordinates, frame_rotation=tuple(R_WT.ravel()))
    try:
        k = NumericKinematics(plant, closures, active, task, q, name=urdf_path.stem)
    except ValueError as error:
        raise ValueError(f"{name}: the closed pose found is unusable ({error}): give --guess "
                         "for the joints to start from another pose") from None
    if "z" not in coordinates:
        ratio = k.planar_motion_ratio(k.reference_positions)
        if ratio > PLANAR_TOLERANCE:
            fits = []
            for plane, rpy in PLANES.items():
                R = RollPitchYaw(list(rpy)).ToRotationMatrix().matrix()
                probe = NumericKinematics(
                    plant, closures, active,
                    TaskSpec(task_body, tuple(point), coordinates, frame_rotation=tuple(R.ravel())),
                    q, name=urdf_path.stem)
                if probe.planar_motion_ratio(probe.reference_positions) <= PLANAR_TOLERANCE:
                    fits.append(plane)
            hint = f"--plane {fits[0]}" if fits else "--frame-rpy R,P,Y (rad) of its plane"
            raise ValueError(
                f"{name}: the task point moves out of the task frame's x-y plane ({ratio:.3g} "
                f"of its in-plane velocity at the closed pose): use {hint}")
    measures = k.singularity(k.reference_positions)
    if min(measures.type1, measures.type2) < 1e-6:
        raise ValueError(
            f"{name}: the closed pose found is at a singularity (type I {measures.type1:.3g}, "
            f"type II {measures.type2:.3g}): give --guess for the joints to start from "
            "another pose")
    q = k.reference_positions
    x = k.reference_task
    gap = float(loops.gaps(q).max())
    yaml_text = _yaml(
        urdf_path=urdf_path, yaml_path=yaml_path, plant=plant, urdf_text=text, active=active,
        task=task, frame_rpy=frame_rpy_rad, q=q, q0=q0, guessed=guessed, measures=measures,
        x=x, gap=gap, command=command,
    )
    return Draft(yaml_text, q, gap, measures, x)


def _yaml(*, urdf_path, yaml_path, plant, urdf_text, active, task, frame_rpy, q, q0, guessed,
          measures, x, gap, command) -> str:
    rel = os.path.relpath(urdf_path.resolve(), yaml_path.resolve().parent)
    if Path(rel).parts.count("..") > 2:  # far apart: the absolute path reads better
        rel = str(urdf_path.resolve())
    lines = [
        f"# A first description of {urdf_path.name}, written by drake-rbfn mechanism init"
        + (f":\n#   {command}" if command else "."),
        "# Check it with drake-rbfn mechanism check (docs/mechanisms.md).",
    ]
    if Path(rel).name != f"{yaml_path.stem}.urdf" or Path(rel).parent != Path("."):
        lines.append(f"urdf: {rel}")
    lines.append(f"active_joints: [{', '.join(active)}]  # the order of q_a and of the "
                 "URDF's <transmission> elements")
    coords = ", ".join(task.coordinates)
    lines += [
        "task:",
        f"  body: {task.body}",
        f"  point_m: {_list(task.point_m)}  # m, in {task.body}'s frame",
        f"  coordinates: [{coords}]  # at the reference: {_list(np.round(x, 12) + 0.0)}",
    ]
    if any(frame_rpy):
        plane = next((p for p, rpy in PLANES.items() if np.allclose(rpy, frame_rpy)), None)
        what = f"its x-y plane is the world's {plane} plane" if plane else "the task frame"
        lines += [
            "  frame:",
            "    xyz_m: [0.0, 0.0, 0.0]",
            f"    rpy_rad: [{', '.join(repr(float(v)) for v in frame_rpy)}]  # {what}",
        ]
    order = [n for n in joint_names_in_file(urdf_text) if plant.HasJointNamed(n)
             and plant.GetJointByName(n).num_positions()]
    positions = "; ".join(
        f"{n} q[{plant.GetJointByName(n).position_start()}]" for n in order)
    lines += [
        f"# The loops closed by Newton from the zero pose{' and the guesses' if guessed else ''}"
        f" (largest closure gap {gap:.2g} m),",
        "# active joints held. In the URDF's joint order; the plant's position order is",
        f"# {positions}.",
        "reference_positions:",
    ]
    width = max((len(n) for n in order), default=0)
    for n in order:
        j = plant.GetJointByName(n)
        s = j.position_start()
        values = q[s : s + j.num_positions()]
        role = "active" if n in active else "passive"
        was = q0[s : s + j.num_positions()]
        if n in guessed:
            origin = "as guessed" if np.allclose(values, was, atol=1e-12) else \
                f"from the guess {_list(was)}"
        else:
            origin = "the zero pose's" if np.allclose(values, was, atol=1e-12) else \
                f"closed from {_list(was)}"
        unit = "m" if j.type_name() == "prismatic" else "rad"
        entry = f"  {n}: {_list(values)}"
        lines.append(f"{entry:<{width + 24}}# {j.type_name()}, {role}, {unit}: {origin}")
    m1, m2 = _round_down(MARGIN_FRACTION * measures.type1), \
        _round_down(MARGIN_FRACTION * measures.type2)
    lines += [
        f"# {MARGIN_FRACTION:g} of the singularity measures at the reference (type I "
        f"{measures.type1:.3g}, type II {measures.type2:.3g}):",
        "# the kinematics refuse poses nearer a singularity; set them to the workspace you need.",
        "singularity_margins:",
        f"  type1: {m1:g}",
        f"  type2: {m2:g}",
    ]
    return "\n".join(lines) + "\n"
