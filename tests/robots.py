"""Test robots: the packaged five-bar (``models/fivebar.*``) edited as text.

Traps of a description written by hand (docs/mechanisms.md, "Checking and starting a
description"), one each: each function returns ``(urdf_text, yaml_text)``; :func:`write_robot`
puts a pair in a folder as ``NAME.urdf`` + ``NAME.yaml`` (the description then finds its URDF
by its stem).

Foreign-style geometry, written into a folder beside a copy of ``models/fivebar.yaml``:

* :func:`write_mesh_fivebar` - the link boxes replaced by a unit-cube mesh scaled to each box
  (so the robot looks exactly like the five-bar), referenced four ways: a path relative to the
  URDF, ``package://`` through the URDF's folder name, through a ``package.xml`` above it
  (three OBJ files), and through the description's ``packages:`` (a binary STL); plus one
  elbow sphere replaced by a mesh that does not exist;
* :func:`write_bare_fivebar` - no visual geometry at all;
* :func:`write_collision_fivebar` - collision boxes around every link, overlapping at the
  elbows and where the loop closes at E, and one collision mesh that does not exist.
"""

from __future__ import annotations

import math
import re
import struct
from pathlib import Path

import numpy as np

from drake_rbfn.mechanisms.description import models_dir

FIVEBAR_URDF = (models_dir() / "fivebar.urdf").read_text()
FIVEBAR_YAML = (models_dir() / "fivebar.yaml").read_text()

FOREIGN_FIVEBAR = Path(__file__).parent / "data" / "robots" / "foreign_fivebar" / (
    "foreign_fivebar.urdf")
"""The five-bar as another project's CAD export writes it (see its header): for ``init``."""

BASE_LINK = """  <link name="base">
    <inertial><mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
"""


def _replace(text: str, old: str, new: str, count: int = 1) -> str:
    assert text.count(old) >= count, f"{old!r} is not in the text {count} time(s)"
    return text.replace(old, new, count)


def unwelded_root() -> tuple[str, str]:
    """Both chains mounted on a link ``base`` that no joint attaches to the world: Drake makes
    it a floating body."""
    urdf = _replace(FIVEBAR_URDF, '<link name="world"/>\n', BASE_LINK)
    urdf = urdf.replace('<parent link="world"/>', '<parent link="base"/>')
    return urdf, FIVEBAR_YAML


def loop_marker_hinge() -> tuple[str, str]:
    """A CAD export's loop marker: a link ``marker1`` hinged (joint ``m1``) at link12's tip
    carries the ball constraint's point, on the hinge axis, so no closure determines ``m1``."""
    marker = """  <link name="marker1">
    <inertial><mass value="0.001"/>
      <inertia ixx="1e-9" ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9"/></inertial>
  </link>
  <joint name="m1" type="continuous">
    <parent link="link12"/>
    <child link="marker1"/>
    <origin xyz="0.18 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
"""
    urdf = _replace(FIVEBAR_URDF, '  <link name="link21">', marker + '  <link name="link21">')
    urdf = _replace(urdf, '<drake:ball_constraint_body_A name="link12"/>',
                    '<drake:ball_constraint_body_A name="marker1"/>')
    urdf = _replace(urdf, '<drake:ball_constraint_p_AP value="0.18 0 0"/>',
                    '<drake:ball_constraint_p_AP value="0 0 0"/>')
    return urdf, FIVEBAR_YAML


def split_distal_link() -> tuple[str, str]:
    """link22 cut in two at its middle by a revolute joint ``h2`` (link22 -> link22b): with the
    actuators locked, the passive joints p1, p2, h2 form a four-bar, one motion undetermined."""
    urdf = re.sub(r'(<link name="link22">.*?</link>)', lambda m: m.group(1) + """
  <link name="link22b">
    <inertial><origin xyz="0.045 0 0"/><mass value="0.1"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
  </link>
  <joint name="h2" type="continuous">
    <parent link="link22"/>
    <child link="link22b"/>
    <origin xyz="0.09 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>""", FIVEBAR_URDF, count=1, flags=re.S)
    urdf = _replace(urdf, '<drake:ball_constraint_body_B name="link22"/>',
                    '<drake:ball_constraint_body_B name="link22b"/>')
    urdf = _replace(urdf, '<drake:ball_constraint_p_BQ value="0.18 0 0"/>',
                    '<drake:ball_constraint_p_BQ value="0.09 0 0"/>')
    return urdf, FIVEBAR_YAML


def missing_transmission() -> tuple[str, str]:
    """a2 listed in active_joints, but its <transmission> is gone: no JointActuator."""
    urdf = re.sub(r'\s*<transmission name="a2_transmission".*?</transmission>', "",
                  FIVEBAR_URDF, count=1, flags=re.S)
    return urdf, FIVEBAR_YAML


def effort_limits() -> tuple[str, str]:
    """a1 limited to 1.5 N m and 8 rad/s by a URDF <limit> (a revolute joint's, as exported)."""
    urdf = _replace(
        FIVEBAR_URDF,
        '<joint name="a1" type="continuous">',
        '<joint name="a1" type="revolute">\n    <limit lower="-3.2" upper="3.2" effort="1.5" '
        'velocity="8"/>',
    )
    return urdf, FIVEBAR_YAML


def task_count_mismatch() -> tuple[str, str]:
    """Three task coordinates (x, y, phi) for two actuators."""
    return FIVEBAR_URDF, _replace(FIVEBAR_YAML, "coordinates: [x, y]", "coordinates: [x, y, phi]")


def unknown_task_key() -> tuple[str, str]:
    """A misspelt key in the task section (``pointm`` for ``point_m``)."""
    return FIVEBAR_URDF, _replace(FIVEBAR_YAML, "  point_m: [0.18, 0.0, 0.0]",
                                  "  pointm: [0.18, 0.0, 0.0]")


def over_actuated() -> tuple[str, str]:
    """p1 actuated too (a <transmission>, in active_joints, a third task coordinate): three
    actuators on a closed chain of two DoF."""
    transmission = """  <transmission name="p1_transmission" type="SimpleTransmission">
    <actuator name="p1_motor"/>
    <joint name="p1"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
"""
    urdf = _replace(FIVEBAR_URDF, "  <!-- Loop closure", transmission + "  <!-- Loop closure")
    yaml = _replace(FIVEBAR_YAML, "active_joints: [a1, a2]", "active_joints: [a1, a2, p1]")
    return urdf, _replace(yaml, "coordinates: [x, y]", "coordinates: [x, y, phi]")


def swapped_actuators() -> tuple[str, str]:
    """active_joints [a2, a1], the <transmission> elements in the order a1, a2: not a trap
    any more (the torques are permuted into the plant's actuator order), kept to show it."""
    yaml = _replace(FIVEBAR_YAML, "active_joints: [a1, a2]", "active_joints: [a2, a1]")
    return FIVEBAR_URDF, yaml


def collision_geometry() -> tuple[str, str]:
    """A collision sphere at each distal link's tip: they touch at E."""
    sphere = '<collision><origin xyz="0.18 0 0"/><geometry><sphere radius="0.005"/></geometry>'
    urdf = FIVEBAR_URDF
    for link in ("link12", "link22"):
        urdf = _replace(urdf, f'<link name="{link}">', f'<link name="{link}">\n    {sphere}'
                        "</collision>")
    return urdf, FIVEBAR_YAML


def singular_reference() -> tuple[str, str]:
    """A reference at a type II singularity that is no structural one: both elbows at
    B = (0.066, sqrt(0.102^2 - 0.066^2)), the distal links on each other (pointing up)."""
    bx, by = 0.066, math.sqrt(0.102**2 - 0.066**2)
    a1, a2 = math.atan2(by, bx), math.atan2(by, bx - 0.132)
    reference = (f"reference_positions:\n  a1: [{a1!r}]\n  p1: [{math.pi / 2 - a1!r}]\n"
                 f"  a2: [{a2!r}]\n  p2: [{math.pi / 2 - a2!r}]\n")
    yaml = re.sub(r"reference_positions:\n(  .*\n)+", reference, FIVEBAR_YAML)
    return FIVEBAR_URDF, yaml.replace("closed_form: fivebar\n", "")


def unwelded_unactuated() -> tuple[str, str]:
    """Two traps at once: the unwelded base of :func:`unwelded_root` and a2 without its
    <transmission> (:func:`missing_transmission`)."""
    urdf = unwelded_root()[0]
    urdf = re.sub(r'\s*<transmission name="a2_transmission".*?</transmission>', "", urdf,
                  count=1, flags=re.S)
    return urdf, FIVEBAR_YAML.replace("closed_form: fivebar\n", "")


TRAPS = {
    "unwelded_root": unwelded_root,
    "loop_marker_hinge": loop_marker_hinge,
    "split_distal_link": split_distal_link,
    "missing_transmission": missing_transmission,
    "effort_limits": effort_limits,
    "task_count_mismatch": task_count_mismatch,
    "unknown_task_key": unknown_task_key,
    "over_actuated": over_actuated,
    "swapped_actuators": swapped_actuators,
    "collision_geometry": collision_geometry,
    "singular_reference": singular_reference,
    "unwelded_unactuated": unwelded_unactuated,
}


def write_robot(folder: Path, name: str, urdf_text: str, yaml_text: str) -> Path:
    """``folder/NAME.urdf`` and ``folder/NAME.yaml``; returns the YAML's path."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.urdf").write_text(urdf_text)
    path = folder / f"{name}.yaml"
    path.write_text(yaml_text)
    return path


LOADER_ERRORS = {  # trap -> a regular expression of its one-line message (after "NAME.yaml: ")
    "unwelded_root": "link base: no joint attaches it to the world, so Drake makes it a "
    "floating body .* add a fixed joint from world to base \\(or the joint that mounts it\\)",
    "loop_marker_hinge": "joint m1: no loop closure and no actuator determines it: .*"
    "\\(1 motion; the closed chain has 3 DoF \\(nv 5 - rank\\(dH/dv\\) 2\\) for 2 active "
    "joints\\), so the type II measure is 0 at every pose: make m1 fixed",
    "split_distal_link": "joints p1, h2, p2: no loop closure and no actuator determines them: "
    ".* make 1 of them fixed \\(type=\"fixed\"\\), e.g. h2, or actuate it",
    "missing_transmission": "joint a2: is in active_joints but has no <transmission>, so "
    "Drake gives it no actuator .* add <transmission name=\"a2_transmission\" "
    "type=\"SimpleTransmission\"><actuator name=\"a2_motor\"/><joint name=\"a2\"/>",
    "task_count_mismatch": "task.coordinates: \\[x, y, phi\\] are 3 task coordinates for 2 "
    "active_joints \\[a1, a2\\]: expected as many as the actuated joints",
    "unknown_task_key": "task.pointm is not a key of task \\(expected body, point_m, "
    "coordinates, frame\\)",
    "over_actuated": "active_joints: over-constrained: the closed chain has 2 DoF .* for 3 "
    "active joints, so a1, a2, p1 cannot move independently \\(redundant actuation\\)",
}


# ---------------------------------------------------------------------- foreign-style geometry
CUBE_VERTICES = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5)
                          for z in (-0.5, 0.5)])  # vertex k = 4 x + 2 y + z (x, y, z in {0, 1})
CUBE_FACES = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                       [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
CUBE_TRIANGLES = CUBE_VERTICES[CUBE_FACES]  # 12 x 3 x 3, m: two a face, outward normals
UNIT_CUBE_OBJ = "\n".join([f"v {x} {y} {z}" for x, y, z in CUBE_VERTICES]
                          + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in CUBE_FACES]) + "\n"
# The same cube as a binary STL (80-byte header, count, 50 bytes a triangle), a CAD tool's
# usual export, which Drake's Meshcat does not draw: the loader gives Drake an OBJ copy.
UNIT_CUBE_STL = b"binary STL: unit cube".ljust(80) + struct.pack("<I", 12) + b"".join(
    struct.pack("<12fH", *np.cross(t[1] - t[0], t[2] - t[0]), *t.ravel(), 0)
    for t in CUBE_TRIANGLES
)

# The five-bar's link boxes (fivebar.urdf): (link, box size) in file order.
BOX = re.compile(r'<box size="([^"]*)"/>')


def _write(folder: Path, name: str, urdf: str, yaml_extra: str = "") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.urdf").write_text(urdf.replace('<robot name="fivebar">',
                                                      f'<robot name="{name}">'))
    yaml = folder / f"{name}.yaml"
    yaml.write_text(FIVEBAR_YAML + yaml_extra)
    return yaml


def write_mesh_fivebar(root: Path) -> Path:
    """``root/fivebar_meshes/fivebar_meshes.{urdf,yaml}`` with its meshes; returns the YAML."""
    folder = root / "fivebar_meshes"
    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    (folder / "meshes" / "box.obj").write_text(UNIT_CUBE_OBJ)
    (root / "parts").mkdir(exist_ok=True)
    (root / "parts" / "box.stl").write_bytes(UNIT_CUBE_STL)
    (root / "package.xml").write_text(
        '<?xml version="1.0"?>\n<package format="2"><name>cad_export</name></package>\n'
    )
    uris = iter([
        "meshes/box.obj",  # link11: relative to the URDF
        "package://fivebar_meshes/meshes/box.obj",  # link12: the URDF's folder is the package
        "package://parts_pkg/box.stl",  # link21: the description's packages:, an STL
        "package://cad_export/fivebar_meshes/meshes/box.obj",  # link22: root/package.xml
    ])
    urdf = BOX.sub(lambda m: f'<mesh filename="{next(uris)}" scale="{m.group(1)}"/>',
                   FIVEBAR_URDF)
    # link22's elbow sphere (its third visual: the distal tip) becomes a mesh that is missing
    tip = '<geometry><sphere radius="0.005"/></geometry>'
    last = urdf.rindex(tip)
    urdf = urdf[:last] + '<geometry><mesh filename="meshes/missing.obj"/></geometry>' + \
        urdf[last + len(tip):]
    return _write(folder, "fivebar_meshes", urdf, "packages:\n  parts_pkg: ../parts\n")


def write_bare_fivebar(root: Path) -> Path:
    """``root/fivebar_bare.{urdf,yaml}``: the five-bar without any <visual>; returns the YAML."""
    urdf = re.sub(r"\s*<visual>.*?</visual>", "", FIVEBAR_URDF, flags=re.DOTALL)
    assert "<visual" not in urdf
    return _write(root, "fivebar_bare", urdf)


def write_collision_fivebar(root: Path) -> Path:
    """``root/fivebar_collisions.{urdf,yaml}``: overlapping collision boxes; returns the YAML.

    Each link gets a 3 cm thick box along it, 2 cm longer than the link at each end, so the
    two distal links' boxes interpenetrate around E and each elbow's two boxes overlap; and
    link11 a collision mesh whose file does not exist.
    """
    lengths = {"link11": 0.102, "link12": 0.18, "link21": 0.102, "link22": 0.18}

    def add_collision(match: re.Match) -> str:
        link, length = match.group(1), lengths[match.group(1)]
        box = (f'\n    <collision name="{link}_box">\n'
               f'      <origin xyz="{length / 2} 0 0" rpy="0 0 0"/>\n'
               f'      <geometry><box size="{length + 0.04} 0.03 0.03"/></geometry>\n'
               '    </collision>')
        if link == "link11":
            box += ('\n    <collision><geometry><mesh filename="meshes/cad_hull.stl"/>'
                    '</geometry></collision>')
        return match.group(0) + box

    urdf = re.sub(r'<link name="(link\d\d)">', add_collision, FIVEBAR_URDF)
    return _write(root, "fivebar_collisions", urdf)
