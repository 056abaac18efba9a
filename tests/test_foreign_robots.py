"""Slotine-Li on robots from outside the package: a small light five-bar and a three-loop linkage.

Two robots are generated into ``tmp_path`` in the project's URDF + YAML format, as a user's
converted CAD exports would be:

* ``tiny_fivebar``: the paper's five-bar (``models/fivebar.urdf``) with every length x 0.1 and
  every mass x 1e-3 (inertias x 1e-5); its description's task point and its paths scale too.
* ``three_loop``: a planar 2-DoF linkage of eight links and eleven revolutes with three
  independent loops (a five-bar, a dyad from a third base pivot to the second coupler, a dyad
  from the first coupler to that rocker), loops closed by ``<drake:ball_constraint>``. Its part
  frames are Y-up, as a CAD export writes them: each turned by 1.5708 rad (a rounded 90
  degrees) about x, each joint's axis written in its part's frame (so that it is world z),
  inertias as full tensors in those frames.

Turned part frames leave round-off in the raw regressor's columns that planar motion does not
excite: a lumping that normalises every column by its own norm takes them for independent ones
(54 base parameters instead of 18 with exact 90 degree frames; with the CAD frames its
least-squares fit then misses, "the lumping of the raw columns is not exact").
:class:`~drake_rbfn.mechanisms.regressor.BodyRegressor` tells them apart at the robot's own
scales.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RollPitchYaw, RotationMatrix

from drake_rbfn import load_mechanism
from drake_rbfn.mechanisms import regressor as regressor_module
from drake_rbfn.mechanisms.description import models_dir
from drake_rbfn.mechanisms.regressor import (
    SYMBOLIC_BUDGET_S,
    ActiveJointRegressor,
    BodyRegressor,
    TreeShape,
)
from drake_rbfn.scenario import load_scenario
from drake_rbfn.simulate import simulate
from drake_rbfn.systems.slotine_li import SlotineLiController

# --------------------------------------------------------------------- the small five-bar
LENGTH_SCALE = 0.1  # lengths x this
MASS_SCALE = 1e-3  # masses x this (inertias x MASS_SCALE LENGTH_SCALE^2)
TORQUE_SCALE = MASS_SCALE * LENGTH_SCALE**2  # torques at equal angular motion (1e-5)


def _scaled(text: str, factor: float) -> str:
    return " ".join(repr(factor * float(x)) for x in text.split())


def tiny_fivebar(folder: Path) -> Path:
    """``tiny_fivebar.urdf`` / ``.yaml`` in ``folder`` (see the module docstring); returns
    the description's path."""
    text = (models_dir() / "fivebar.urdf").read_text()
    for pattern in (r'(xyz=)"([^"]*)"', r'(size=)"([^"]*)"', r'(radius=)"([^"]*)"',
                    r'(<drake:ball_constraint_p_(?:AP|BQ) value=)"([^"]*)"'):
        text = re.sub(pattern, lambda m: f'{m.group(1)}"{_scaled(m.group(2), LENGTH_SCALE)}"',
                      text)
    text = re.sub(r'(<mass value=)"([^"]*)"',
                  lambda m: f'{m.group(1)}"{_scaled(m.group(2), MASS_SCALE)}"', text)
    text = re.sub(r'\b(i[xyz]{2}=)"([^"]*)"',
                  lambda m: f'{m.group(1)}"{_scaled(m.group(2), TORQUE_SCALE)}"', text)
    (folder / "tiny_fivebar.urdf").write_text(text)
    description = (models_dir() / "fivebar.yaml").read_text()
    point = "[0.18, 0.0, 0.0]"
    assert point in description  # the task point E, at the tip of link12
    description = description.replace(point, f"[{0.18 * LENGTH_SCALE!r}, 0.0, 0.0]")
    path = folder / "tiny_fivebar.yaml"
    path.write_text(description)
    return path


def tiny_fivebar_scenario(folder: Path) -> Path:
    """``circle_slotine_li`` on the small five-bar: the circle, start point and every torque
    scaled (gains and torque bounds x TORQUE_SCALE, the learning rate per J / TORQUE_SCALE,
    so that every parameter adapts at the paper's relative rate)."""
    description = tiny_fivebar(folder)
    s, t = LENGTH_SCALE, TORQUE_SCALE
    path = folder / "tiny_fivebar_circle_slotine_li.yaml"
    path.write_text(f"""\
mechanism: {description.name}
trajectory:
  kind: circle
  center_m: [{0.066 * s!r}, {0.16 * s!r}]
  radius_m: {0.05 * s!r}
  angular_rate_rad_s: 3.141592653589793
  phase_rad: 1.5707963267948966
initial_point_m: [{0.071 * s!r}, {0.215 * s!r}]
controller:
  kind: slotine_li
  Lambda: [6.0, 6.0]
  K: [{15.0 * t!r}, {8.0 * t!r}]
  slotine_li:
    learning_rate_per_J: {100.0 / t!r}
    friction_columns: true
    friction_sign_width_rad_s: 0.02
    bias_column: true
    projection_zero_half_width: {0.01 * t!r}
    coulomb_max_Nm: {1.0 * t!r}
    viscous_max_Nms: {5.0 * t!r}
    bias_max_Nm: {2.0 * t!r}
plant:
  friction: {{coulomb_Nm: {0.3 * t!r}, viscous_Nms: {2.2 * t!r}}}
  disturbance: {{magnitude_Nm: [{t!r}, {t!r}]}}
""")
    return path


# --------------------------------------------------------------------- the three-loop linkage
# joint points at the reference configuration (m, in the world's x-y plane); every joint
# position is 0 there and the loops are closed
POINTS = {
    "O1": (0.0, 0.0), "O2": (0.30, 0.0), "O3": (0.65, 0.05),  # base pivots
    "A": (0.02, 0.15), "B": (0.33, 0.15),  # crank tips
    "E": (0.17, 0.38),  # the couplers' common joint: the task point (loop 1)
    "G": (0.25, 0.265), "F": (0.60, 0.25),  # rod from coupler2 to the rocker (loop 2)
    "H": (0.095, 0.265), "I": (0.35, 0.50), "J": (0.625, 0.15),  # arm and link (loop 3)
}
# body: its inboard joint's point, then its other joint points
BODIES = {
    "crank1": ("O1", ["A"]), "coupler1": ("A", ["E", "H"]), "arm": ("H", ["I"]),
    "link": ("I", ["J"]), "crank2": ("O2", ["B"]), "coupler2": ("B", ["E", "G"]),
    "rod": ("G", ["F"]), "rocker": ("O3", ["F", "J"]),
}
# the spanning tree: joint -> (parent, child); the other three joints are the cuts
TREE = {
    "a1": ("world", "crank1"), "jA": ("crank1", "coupler1"), "jH": ("coupler1", "arm"),
    "jI": ("arm", "link"), "a2": ("world", "crank2"), "jB": ("crank2", "coupler2"),
    "jG": ("coupler2", "rod"), "r3": ("world", "rocker"),
}
CUTS = [("coupler1", "coupler2", "E"), ("rod", "rocker", "F"), ("link", "rocker", "J")]
LINEAR_DENSITY_KG_M = 2.0  # aluminium bars of ~ 1 cm^2 section (the five-bar's ~ 6-10 kg/m)
FRAMES = ("cad", "aligned", "exact_y_up", "random")


def _part_frames(frames: str) -> dict[str, np.ndarray]:
    if frames == "aligned":
        return {b: np.eye(3) for b in BODIES}
    if frames == "random":
        rng = np.random.default_rng(3)
        return {b: RotationMatrix(RollPitchYaw(rng.uniform(-np.pi, np.pi, 3))).matrix()
                for b in BODIES}
    angle = 1.5708 if frames == "cad" else np.pi / 2
    return {b: RotationMatrix.MakeXRotation(angle).matrix() for b in BODIES}


def three_loop(folder: Path, frames: str = "cad") -> Path:
    """``three_loop.urdf`` / ``.yaml`` in ``folder`` (see the module docstring) with part
    frames ``"cad"`` (Y-up, 1.5708 rad), ``"aligned"`` (world-aligned), ``"exact_y_up"``
    (pi/2) or ``"random"``; returns the description's path. Each link is a bar from its
    inboard joint to each other joint point (slender-rod inertias)."""
    f = lambda values: " ".join(repr(float(x)) for x in values)  # noqa: E731
    R = {"world": np.eye(3), **_part_frames(frames)}
    at = {"world": np.zeros(3)}
    at.update({b: np.array([*POINTS[p], 0.0]) for b, (p, _) in BODIES.items()})
    lines = ['<?xml version="1.0"?>', '<robot name="three_loop" xmlns:drake="http://drake.mit.edu">',
             '  <link name="world"/>']
    for body, (_, others) in BODIES.items():
        bars = [np.array([*POINTS[p], 0.0]) - at[body] for p in others]
        lengths = [float(np.linalg.norm(bar)) for bar in bars]
        masses = [LINEAR_DENSITY_KG_M * length for length in lengths]
        mass = sum(masses)
        com = sum(m * bar / 2 for m, bar in zip(masses, bars, strict=True)) / mass
        inertia = 1e-6 * np.eye(3)  # kg m^2 about the COM, world axes: the bars' thickness
        for m, length, bar in zip(masses, lengths, bars, strict=True):
            u, d = bar / length, bar / 2 - com  # a slender rod along the bar, then Steiner
            inertia += m * length**2 / 12 * (np.eye(3) - np.outer(u, u))
            inertia += m * (d @ d * np.eye(3) - np.outer(d, d))
        I_B = R[body].T @ inertia @ R[body]
        tensor = " ".join(f'{key}="{float(I_B[i, j])!r}"' for key, (i, j) in (
            ("ixx", (0, 0)), ("ixy", (0, 1)), ("ixz", (0, 2)), ("iyy", (1, 1)), ("iyz", (1, 2)),
            ("izz", (2, 2))))
        lines.append(
            f'  <link name="{body}"><inertial><origin xyz="{f(R[body].T @ com)}" rpy="0 0 0"/>'
            f'<mass value="{mass!r}"/><inertia {tensor}/></inertial></link>'
        )
    for joint, (parent, child) in TREE.items():
        rpy = RollPitchYaw(RotationMatrix(R[parent].T @ R[child])).vector()
        if frames == "cad":
            rpy = np.round(rpy, 4)  # as written by the export
        lines.append(
            f'  <joint name="{joint}" type="continuous"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{f(R[parent].T @ (at[child] - at[parent]))}"'
            f' rpy="{f(rpy)}"/><axis xyz="{f(R[child].T @ [0.0, 0.0, 1.0])}"/></joint>'
        )
    for joint in ("a1", "a2"):
        lines.append(
            f'  <transmission name="{joint}_transmission" type="SimpleTransmission">'
            f'<actuator name="{joint}_motor"/><joint name="{joint}"/>'
            "<mechanicalReduction>1</mechanicalReduction></transmission>"
        )
    for a, b, point in CUTS:
        p = np.array([*POINTS[point], 0.0])
        lines.append(
            f'  <drake:ball_constraint><drake:ball_constraint_body_A name="{a}"/>'
            f'<drake:ball_constraint_body_B name="{b}"/>'
            f'<drake:ball_constraint_p_AP value="{f(R[a].T @ (p - at[a]))}"/>'
            f'<drake:ball_constraint_p_BQ value="{f(R[b].T @ (p - at[b]))}"/>'
            "</drake:ball_constraint>"
        )
    lines.append("</robot>")
    (folder / "three_loop.urdf").write_text("\n".join(lines) + "\n")
    e = R["coupler1"].T @ (np.array([*POINTS["E"], 0.0]) - at["coupler1"])
    path = folder / "three_loop.yaml"
    path.write_text(f"""\
active_joints: [a1, a2]
task: {{body: coupler1, point_m: [{f(e).replace(" ", ", ")}], coordinates: [x, y]}}
reference_positions: {{a1: [0.0]}}  # every joint 0: the closed configuration of POINTS
singularity_margins: {{type1: 0.005, type2: 0.01}}
""")
    return path


def three_loop_scenario(folder: Path) -> Path:
    """``circle_slotine_li``'s settings on the three-loop linkage: a 20 mm circle of E about
    (0.17, 0.36) m at the paper's rate (its Ma, 0.018-0.045 kg m^2, is the five-bar's order,
    so the paper's gains serve), from rest 5 mm off p_d(0)."""
    description = three_loop(folder)
    path = folder / "three_loop_circle_slotine_li.yaml"
    path.write_text(f"""\
mechanism: {description.name}
trajectory:
  kind: circle
  center_m: [0.17, 0.36]
  radius_m: 0.02
  angular_rate_rad_s: 3.141592653589793
  phase_rad: 1.5707963267948966
initial_point_m: [0.174, 0.383]
controller:
  kind: slotine_li
  Lambda: [6.0, 6.0]
  K: [15.0, 15.0]
  slotine_li:
    learning_rate_per_J: 100.0
    friction_columns: true
    friction_sign_width_rad_s: 0.02
    bias_column: true
    coulomb_max_Nm: 1.0
    viscous_max_Nms: 5.0
    bias_max_Nm: 2.0
plant:  # the paper five-bar's friction and disturbance: the linkage is of its scale
  friction: {{coulomb_Nm: 0.3, viscous_Nms: 2.2}}
  disturbance: {{magnitude_Nm: [1.0, 1.0]}}
""")
    return path


# --------------------------------------------------------------------- fixtures
SCENARIOS = {"tiny_fivebar": tiny_fivebar_scenario, "three_loop": three_loop_scenario}
# the task discs the identity is checked on: (centre m, radius m), inside the paths' regions
DISCS = {"tiny_fivebar": ((0.0066, 0.016), 0.006), "three_loop": ((0.17, 0.36), 0.02)}
# the route "auto" takes: the small five-bar has the paper's tree (estimated 0.06 s
# symbolic); the three-loop linkage is four deep, its part frames turned (estimated 2e3 s,
# not done in 15 min)
AUTO_ROUTE = {"tiny_fivebar": "symbolic", "three_loop": "per_body"}


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("foreign_robots")


@pytest.fixture(scope="module")
def scenario_path(folder):
    return {name: make(folder) for name, make in SCENARIOS.items()}


@pytest.fixture(scope="module")
def nominal(scenario_path):
    """Each robot's nominal model (0.9 x COMs), loaded from its generated description."""
    return {name: load_mechanism(load_scenario(path).mechanism, com_scale=0.9)
            for name, path in scenario_path.items()}


def _states(model, name, rng, n):
    """n random states (q_a at random points of the robot's disc, v_a uniform in +-3 rad/s)
    and reference motions (v_r +-3 rad/s, vdot_r +-20 rad/s^2, as tests/test_regressor.py)."""
    centre, radius = DISCS[name]
    out = []
    while len(out) < n:
        angle, r = rng.uniform(0.0, 2.0 * np.pi), radius * np.sqrt(rng.uniform())
        q_a = model.inverse_kinematics(np.asarray(centre) + r * np.array([np.cos(angle),
                                                                          np.sin(angle)]))
        v_a, v_r = rng.uniform(-3.0, 3.0, size=(2, 2))
        out.append((q_a, v_a, v_r, rng.uniform(-20.0, 20.0, 2)))
    return out


# --------------------------------------------------------------------- lumping
@pytest.mark.parametrize("frames", FRAMES)
def test_three_loop_lumping_is_the_linkages_not_its_frames(folder, frames):
    """The base parameters are a property of the linkage: 18 whatever its part frames (a
    lumping by normalised columns alone: 18 aligned, 27 random, 54 with exact 90 degree
    frames, a ValueError with the CAD frames). Each other column is a combination of the
    base ones to 1e-7 of its scale at fresh states (checked by the constructor) or
    round-off."""
    (folder / frames).mkdir()
    regressor = BodyRegressor(load_mechanism(three_loop(folder / frames, frames)).plant)
    assert regressor.num_parameters == 18
    # 80 raw columns: 18 base, the rest lumped or round-off (the out-of-plane moments, products
    # and first moments along z, which planar motion does not excite)
    assert regressor.base_columns.size + regressor.zero_columns.size <= 80


def test_tiny_fivebar_lumps_as_the_paper_s(scenario_path, nominal):
    """Scaling lengths and masses changes no dependency: the per-body lumping of the small
    five-bar keeps the paper's five-bar's 8 base columns."""
    tiny = BodyRegressor(nominal["tiny_fivebar"].plant)
    paper = BodyRegressor(load_mechanism("fivebar", com_scale=0.9).plant)
    np.testing.assert_array_equal(tiny.base_columns, paper.base_columns)
    np.testing.assert_array_equal(tiny.zero_columns, paper.zero_columns)


def test_random_states_at_the_robot_s_scales(nominal):
    """The lumping's states follow the robot: ten times smaller, the five-bar's length scale
    is a tenth and its rate sqrt(g / L) sqrt(10) times the paper's (equal gravity and inertia
    terms), so its sampled raw columns are the paper's scaled, not a different regime."""
    paper = TreeShape.of(load_mechanism("fivebar", com_scale=0.9).plant)  # both nominal
    tiny = TreeShape.of(nominal["tiny_fivebar"].plant)
    # one length and its tenth, computed alike: a few ulps
    assert tiny.length_scale_m == pytest.approx(LENGTH_SCALE * paper.length_scale_m, rel=1e-12)
    assert tiny.rate_rad_s == pytest.approx(paper.rate_rad_s / np.sqrt(LENGTH_SCALE), rel=1e-12)
    _, v, a, _ = tiny.random_state(np.random.default_rng(0))
    _, v_paper, a_paper, _ = paper.random_state(np.random.default_rng(0))
    np.testing.assert_allclose(v, v_paper / np.sqrt(LENGTH_SCALE), rtol=1e-12)
    np.testing.assert_allclose(a, a_paper / LENGTH_SCALE, rtol=1e-12)


def test_a_lumping_that_does_not_hold_is_one_line_naming_the_robot_and_column(nominal):
    """One state (8 rows for 80 raw columns) cannot tell the columns apart: the check at
    fresh states finds it and names the worst column."""
    with pytest.raises(ValueError, match=r"^BodyRegressor \(three_loop\): the lumping does not "
                                         r"hold at fresh states: column \S.* is off by [^\n]*$"):
        BodyRegressor(nominal["three_loop"].plant, num_samples=1, name="three_loop")


# --------------------------------------------------------------------- routes
@pytest.mark.parametrize("name", SCENARIOS)
def test_auto_takes_a_route_that_builds_in_seconds(nominal, name):
    model = nominal[name]
    regressor = ActiveJointRegressor(model.dynamics, name=name, log=None)
    assert regressor.method == AUTO_ROUTE[name]
    estimate = TreeShape.of(model.plant).symbolic_build_estimate_s()
    assert (estimate <= SYMBOLIC_BUDGET_S) == (AUTO_ROUTE[name] == "symbolic")
    # measured 0.03 s (symbolic) and 0.3 s (per body) on a shared two-core machine; the
    # symbolic route on the three-loop linkage takes minutes
    assert regressor.build_time_s < 5.0


def test_progress_lines_for_a_long_build(nominal, monkeypatch):
    """A build expected to take longer than PROGRESS_AFTER_S says so when it starts and when
    it ends, with its time; one found to take longer says when it ends; a short one prints
    nothing (builds: the disk cache is off)."""
    dynamics = nominal["tiny_fivebar"].dynamics
    lines: list[str] = []
    ActiveJointRegressor(dynamics, method="symbolic", name="tiny", log=lines.append,
                         cache=False)
    assert lines == []
    # expected long (the estimate x 1e5: 6e3 s), built in 0.03 s
    monkeypatch.setattr(regressor_module, "SYMBOLIC_SECONDS_PER_TERM", 150.0)
    ActiveJointRegressor(dynamics, method="symbolic", name="tiny", log=lines.append,
                         cache=False)
    assert len(lines) == 2
    assert re.fullmatch(r"regressor of tiny: building the symbolic route \(4 bodies, depth 2, "
                        r"planar frames\), estimated 6\.3e\+03 s; regressor: per_body .*",
                        lines[0])
    assert re.fullmatch(r"regressor of tiny: symbolic route built in \d+\.\d s "
                        r"\(10 inertial parameters\)", lines[1])
    # found long (any build is longer than 0 s), not announced
    lines.clear()
    monkeypatch.setattr(regressor_module, "PROGRESS_AFTER_S", 0.0)
    ActiveJointRegressor(dynamics, method="per_body", name="tiny", log=lines.append,
                         cache=False)
    assert len(lines) == 1
    assert re.fullmatch(r"regressor of tiny: per_body route built in \d+\.\d s "
                        r"\(8 inertial parameters\)", lines[0])


# --------------------------------------------------------------------- the identity
# Y_a theta and Ma vdot_r + Ca v_r + Ga (ActiveJointDynamics, Drake's mass matrix and bias
# terms) are the same sums by two routes: they agree to ~1e-15 relative (as on the paper's
# five-bar, tests/test_regressor.py); 1e-10 of the largest torque leaves orders of headroom
# and is far below the 10 % COM change (> 1e-2 relative), on torques ~ 1e-5 N m (tiny) or 1 N m.
IDENTITY_RTOL = 1e-10


@pytest.mark.parametrize(("name", "method"), [("tiny_fivebar", "symbolic"),
                                              ("tiny_fivebar", "per_body"),
                                              ("three_loop", "per_body")])
def test_identity_at_fresh_states(nominal, rng, name, method):
    model = nominal[name]
    regressor = ActiveJointRegressor(model.dynamics, method=method, name=name)
    theta = regressor.theta_of(model)
    for q_a, v_a, v_r, vdot_r in _states(model, name, rng, 20):
        want = model.dynamics.inverse_dynamics(q_a, v_a, vdot_r, v_r)
        got = regressor(q_a, v_a, v_r, vdot_r) @ theta
        np.testing.assert_allclose(got, want, rtol=0, atol=IDENTITY_RTOL * np.abs(want).max())


# --------------------------------------------------------------------- a short run
DURATION_S = 0.3


@pytest.mark.parametrize("name", SCENARIOS)
def test_short_slotine_li_run_tracks(scenario_path, nominal, name):
    """As tests/test_mechanism_slotine_li.py: from rest off the path (0.71 mm on the small
    five-bar, a tenth of the paper's 7.1 mm start; 5 mm on the linkage), with Lambda = 6 /s
    the error halves in ~0.12 s once r is small, so over [0.2, 0.3] s it must lie below 0.6
    of the start offset and still shrink (measured: 0.13 mm and 1.4 mm at 0.3 s); torques
    finite and within 2x the paper's peak (x TORQUE_SCALE on the small five-bar)."""
    s = load_scenario(scenario_path[name])
    s.duration_s, s.metric_window_start_s = DURATION_S, 0.2
    r = simulate(s)
    assert r.t[-1] == pytest.approx(DURATION_S)
    error = np.linalg.norm(r.p - r.p_d, axis=1)
    assert np.all(np.isfinite(error)) and np.all(np.isfinite(r.tau))
    late = r.t >= 0.2
    assert error[late].max() < 0.6 * error[0]
    assert error[-1] < error[late][0]
    assert np.abs(r.tau).max() < 30.0 * (TORQUE_SCALE if name == "tiny_fivebar" else 1.0)
    controller = SlotineLiController(s.controller.slotine_li, nominal[name])
    assert controller.regressor.method == AUTO_ROUTE[name]
    assert np.all(r.theta_hat >= controller.lower - 1e-12 * np.abs(controller.lower).max())
    assert np.all(r.theta_hat <= controller.upper + 1e-12 * np.abs(controller.upper).max())
