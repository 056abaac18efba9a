"""Write notebooks/data/pick_arm/: a five-bar as a CAD export with its usual traps, for the
traps section of docs/your_robot.md (and tests/test_cad_export.py).

A desk-top pick arm, not the paper's robot nor docs/your_robot.md's: a five-bar standing in
the world y-z plane (its joints turn about the world x axis; base joints 0.12 m apart, upper
arms 0.22 m, forearms 0.30 m, 0.45 / 0.35 kg, a 3 kg frame), exported as a CAD tool for
another library exports it, with every trap such an export has:

* the base part ``frame`` is not welded to the world (the export has no world link, so Drake
  makes the frame a floating body);
* no ``<transmission>`` elements (the other library names its motors elsewhere);
* the loop is cut at the tool point with a marker link on each forearm's tip, ``closing_L``
  and ``closing_R``, each hinged to its forearm (``closing_L``, ``closing_R``) and joined by
  a ``<drake:ball_constraint>`` at their origins, on the hinges' axes: no closure determines
  the hinges;
* the markers are 5 mm spheres whose exported mass is 4.1e5 kg each (their density in the
  wrong unit; their inertia computed from it);
* placeholder limits on every joint: ``<limit effort="1" velocity="1"/>``;
* STL meshes referenced beside the URDF (``meshes/*.stl``) but not exported;
* a tool frame ``tool`` of 1e-9 kg welded at the left forearm's tip (harmless: a light body);
* the zero pose open and singular (every part along +y).

    python scripts/make_cad_export.py        # rewrites the folder

:func:`fixed_urdf` is the URDF after the edits docs/your_robot.md makes; :func:`prepare` makes
them in a copy and writes the description with ``mechanism init`` and the scenarios.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "notebooks" / "data" / "pick_arm"

SPACING_M = 0.12  # the two shoulders, along world y
UPPER = {"length": 0.22, "mass": 0.45}
FORE = {"length": 0.30, "mass": 0.35}
SECTION_M = 0.02  # the arms' square section
MARKER_RADIUS_M = 0.005
MARKER_MASS_KG = 4.1e5  # as exported: 7 850 kg/m^3 x 5.2e-7 m^3 = 4.1e-3 kg, x 1e8
LIMIT = '<limit effort="1" velocity="1"/>'  # the export's placeholder


def _box_inertia(mass: float, length: float) -> str:
    """A bar along y of the arms' section: ixx = izz across it, iyy along it."""
    across = mass * (length**2 + SECTION_M**2) / 12
    along = mass * 2 * SECTION_M**2 / 12
    return f'ixx="{across:.6g}" ixy="0" ixz="0" iyy="{along:.6g}" iyz="0" izz="{across:.6g}"'


def _arm(name: str, part: dict, mesh: str) -> str:
    length, mass = part["length"], part["mass"]
    return f"""  <link name="{name}">
    <inertial>
      <origin xyz="0 {length / 2} 0" rpy="0 0 0"/>
      <mass value="{mass}"/>
      <inertia {_box_inertia(mass, length)}/>
    </inertial>
    <visual>
      <origin xyz="0 {length / 2} 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/{mesh}"/></geometry>
    </visual>
  </link>
"""


def _marker(name: str) -> str:
    i = 0.4 * MARKER_MASS_KG * MARKER_RADIUS_M**2
    return f"""  <link name="{name}">
    <inertial>
      <mass value="{MARKER_MASS_KG:g}"/>
      <inertia ixx="{i:.6g}" ixy="0" ixz="0" iyy="{i:.6g}" iyz="0" izz="{i:.6g}"/>
    </inertial>
    <visual><geometry><sphere radius="{MARKER_RADIUS_M}"/></geometry></visual>
  </link>
"""


def _joint(name: str, parent: str, child: str, y: float, kind: str = "continuous") -> str:
    limit = f"\n    {LIMIT}" if kind != "fixed" else ""
    return f"""  <joint name="{name}" type="{kind}">
    <parent link="{parent}"/>
    <child link="{child}"/>
    <origin xyz="0 {y} 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>{limit}
  </joint>
"""


def urdf() -> str:
    """The export as written (every trap of the module docstring)."""
    links = [f"""  <link name="frame">
    <inertial>
      <origin xyz="0 {SPACING_M / 2} -0.03" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.006" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.006"/>
    </inertial>
    <visual>
      <origin xyz="0 {SPACING_M / 2} -0.03" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/frame.stl"/></geometry>
    </visual>
  </link>
"""]
    joints = []
    for side, y in (("L", 0.0), ("R", SPACING_M)):
        links.append(_arm(f"upper_arm_{side}", UPPER, "upper_arm.stl"))
        links.append(_arm(f"forearm_{side}", FORE, "forearm.stl"))
        links.append(_marker(f"closing_link_{side}"))
        joints.append(_joint(f"shoulder_{side}", "frame", f"upper_arm_{side}", y))
        joints.append(_joint(f"elbow_{side}", f"upper_arm_{side}", f"forearm_{side}",
                             UPPER["length"]))
        joints.append(_joint(f"closing_{side}", f"forearm_{side}", f"closing_link_{side}",
                             FORE["length"]))
    links.append("""  <link name="tool">
    <inertial>
      <mass value="1e-09"/>
      <inertia ixx="1e-15" ixy="0" ixz="0" iyy="1e-15" iyz="0" izz="1e-15"/>
    </inertial>
  </link>
""")
    joints.append(_joint("tool_frame", "forearm_L", "tool", FORE["length"], "fixed"))
    return f"""<?xml version="1.0"?>
<!-- Exported from the CAD assembly "PickArm_v2" (scripts/make_cad_export.py writes this
     copy). Units: m, kg. Loop closure at the closing_* frames. -->
<robot name="pick_arm" xmlns:drake="http://drake.mit.edu">
{''.join(links)}{''.join(joints)}  <drake:ball_constraint>
    <drake:ball_constraint_body_A name="closing_link_L"/>
    <drake:ball_constraint_body_B name="closing_link_R"/>
    <drake:ball_constraint_p_AP value="0 0 0"/>
    <drake:ball_constraint_p_BQ value="0 0 0"/>
  </drake:ball_constraint>
</robot>
"""


# The edits docs/your_robot.md makes, each as the check's "what to do next" asks.
WELD = ('  <joint name="frame_weld" type="fixed"><parent link="world"/>'
        '<child link="frame"/></joint>\n')
TRANSMISSIONS = "".join(
    f'  <transmission name="shoulder_{side}_transmission" type="SimpleTransmission">'
    f'<actuator name="shoulder_{side}_motor"/><joint name="shoulder_{side}"/>'
    "<mechanicalReduction>1</mechanicalReduction></transmission>\n"
    for side in ("L", "R"))
MARKER_FIX = ('<mass value="0.0041"/>\n      <inertia ixx="4.1e-08" ixy="0" ixz="0" '
              'iyy="4.1e-08" iyz="0" izz="4.1e-08"/>')  # a 5 mm steel ball's


def fixed_urdf(text: str | None = None) -> str:
    """The export with the four edits of the check's "what to do next": the frame welded,
    the closing hinges fixed, a transmission on each shoulder, the markers' inertia a 5 mm
    steel ball's (4.1 g)."""
    text = urdf() if text is None else text
    for side in ("L", "R"):
        text = text.replace(f'<joint name="closing_{side}" type="continuous">',
                            f'<joint name="closing_{side}" type="fixed">')
    text = re.sub(r'<mass value="410000"/>\s*<inertia [^>]*/>', MARKER_FIX, text)
    return text.replace("  <drake:ball_constraint>", WELD + TRANSMISSIONS
                        + "  <drake:ball_constraint>", 1)


INIT = ["--active", "shoulder_L,shoulder_R", "--task", "closing_link_L:0,0,0", "--plane", "yz",
        "--guess", "shoulder_L=-3.21", "elbow_L=-1.85", "shoulder_R=1.34", "elbow_R=1.52"]
"""``mechanism init``'s arguments after the URDF, as the first check's "what to do next" gives
them (docs/your_robot.md)."""

SCENARIO = """mechanism: pick_arm.yaml
trajectory: {kind: circle, center_m: [-0.118, 0.297], radius_m: 0.03,
             angular_rate_rad_s: 3.14159, phase_rad: 1.5708}
initial_point_m: [-0.118, 0.327]
duration_s: 4.0
controller:
  kind: ctc
  design: {bandwidth_rad_s: 60.0}
plant:
  friction: {coulomb_Nm: 0.05, viscous_Nms: 0.02}
  disturbance: {magnitude_Nm: 0.2, start_time_s: 2.0}
actuators: {torque_limit_Nm: .inf}   # the URDF's 1 N m are placeholders
"""
"""The computed-torque scenario of docs/your_robot.md (one value for both joints where it is
one per joint)."""


def prepare(folder: Path, *, init: bool = True) -> Path:
    """docs/your_robot.md's steps in ``folder``: the export copied, its edits made, the
    description by ``mechanism init`` (unless ``init`` is False) and the scenario; returns the
    scenario's path."""
    from drake_rbfn import cli

    robot = Path(folder) / "pick_arm"
    shutil.rmtree(robot, ignore_errors=True)
    robot.mkdir(parents=True)
    (robot / "pick_arm.urdf").write_text(fixed_urdf())
    if init and cli.main(["mechanism", "init", str(robot / "pick_arm.urdf"), *INIT,
                          "--samples", "0"]) != 0:
        raise RuntimeError(f"mechanism init of {robot / 'pick_arm.urdf'} failed")
    (robot / "my_ctc.yaml").write_text(SCENARIO)
    return robot / "my_ctc.yaml"


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "pick_arm.urdf").write_text(urdf())
    print(f"wrote {OUT / 'pick_arm.urdf'} (its meshes/ folder deliberately not)")


if __name__ == "__main__":
    main()
