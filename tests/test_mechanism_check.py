"""``drake-rbfn mechanism check`` and ``drake-rbfn mechanism init``.

``check`` reports each trap robot's loader message (tests/robots.py,
tests/test_mechanism_traps.py) as its one ERROR line (exit status 2) beside what it could read,
the URDF's limits and collision geometry as WARNINGs, and the packaged mechanisms clean; with a
scenario, it flags plants that disagree. ``init`` on a five-bar written the way another
project's CAD export writes it (tests/data/robots/foreign_fivebar) closes its loops from the
motors' guesses and writes a description that loads, checks clean and simulates the paper's
circle exactly as the packaged five-bar does.
"""

from __future__ import annotations

import json
import re
import warnings

import numpy as np
import pytest
import yaml

import robots
from drake_rbfn import cli, load_mechanism
from drake_rbfn.mechanisms.check import check_mechanism
from drake_rbfn.mechanisms.description import mechanism_names, models_dir
from drake_rbfn.scenario import scenario_dir


def _one_line(text: str) -> str:
    assert "\n" not in text
    return text


@pytest.fixture(scope="module")
def trap_paths(tmp_path_factory):
    folder = tmp_path_factory.mktemp("robots")
    return {name: robots.write_robot(folder, name, *make()) for name, make in robots.TRAPS.items()}


# ------------------------------------------------------------------------ check
@pytest.mark.parametrize("trap", sorted(robots.LOADER_ERRORS))
def test_check_reports_the_trap_as_its_error_line(trap, trap_paths, capsys):
    report = check_mechanism(trap_paths[trap], samples=0)
    errors = [p.line for p in report.errors]
    assert len(errors) == 1, errors
    assert errors[0].startswith("ERROR "), errors[0]
    assert re.search(robots.LOADER_ERRORS[trap], errors[0]), errors[0]
    assert report.exit_status == 2
    assert cli.main(["mechanism", "check", str(trap_paths[trap]), "--samples", "0"]) == 2
    printed = capsys.readouterr().out.splitlines()
    assert errors[0] in printed
    end = printed.index("what to do next, in this order:")  # the fixes follow the count
    # the unwelded root's: with the weld, the five-bar's closed form no longer fits (one
    # warning), the base link being between the world and the chains
    assert printed[end - 1] == ("1 error, 1 warning" if trap == "unwelded_root" else
                                "1 error, 0 warnings")
    assert printed[-1].endswith(f"drake-rbfn mechanism check {trap_paths[trap]} again")


def test_check_reads_what_it_can_before_the_error(trap_paths):
    """The unwelded root fails to load, but its structure is read: Drake's floating joint is
    listed (7 positions, 6 velocities), and the rest of the chain."""
    report = check_mechanism(trap_paths["unwelded_root"], samples=0)
    assert report.bodies == ["base", "link11", "link12", "link21", "link22"]
    assert report.unwelded_roots == ["base"]
    assert (report.num_positions, report.num_velocities) == (11, 10)
    assert [j.name for j in report.joints] == ["a1", "p1", "a2", "p2", "base"]
    assert report.actuators == ["a1", "a2"] and report.mechanism is None


def test_a_singular_reference_is_not_taken_for_a_structural_one(trap_paths):
    """Both elbows at one point, the distal links on each other: dH/dv_p loses rank at the
    reference only. The random closed configurations show the generic rank, so the loader
    keeps the kinematics' own message (the start is at a type II singularity)."""
    report = check_mechanism(trap_paths["singular_reference"], samples=0)
    assert report.mobility.locked_motions == 0 and report.mobility.dof == 2
    (error,) = report.errors
    assert error.element == "load" and "is at a type II singularity" in error.text


def test_limits_and_collision_geometry_are_warnings(trap_paths):
    report = check_mechanism(trap_paths["effort_limits"], samples=0)
    assert report.exit_status == 0 and not report.errors
    lines = [p.line for p in report.warnings]
    assert lines[0].startswith("WARNING joint a1: the URDF limits its actuator to 1.5 N m")
    assert "actuators.torque_limit_Nm" in lines[0]
    assert lines[1].startswith("WARNING joint a1: the URDF limits its position to [-3.2, 3.2]")
    a1 = next(lim for lim in report.limits if lim.joint == "a1")
    assert (a1.effort, a1.velocity, a1.position) == (1.5, 8.0, (-3.2, 3.2))
    report = check_mechanism(trap_paths["collision_geometry"], samples=0)
    assert report.collisions == {"link12": 1, "link22": 1}
    assert [p.element for p in report.warnings] == ["link link12", "link link22"]


def test_sampled_singularity_measures_are_where_the_report_says():
    """The five-bar's 20 task points within 0.03 m of the reference: the smallest measures
    found are at most the reference's, and the inverse kinematics at the reported points
    gives them again (the same Newton from the same reference: to round-off, 1e-12)."""
    report = check_mechanism("fivebar", samples=20, radius_m=0.03)
    s, ref = report.sampled, report.reference_singularity
    assert (s.samples, s.reached, s.radius_m) == (20, 20, 0.03)
    assert s.type1 <= ref.type1 and s.type2 <= ref.type2
    k = report.mechanism.numeric_kinematics
    for point, key, value in ((s.type1_at, "type1", s.type1), (s.type2_at, "type2", s.type2)):
        assert np.linalg.norm(np.subtract(point, report.reference_task)) <= 0.03
        measure = getattr(k.singularity(k.inverse(point)), key)
        assert measure == pytest.approx(value, abs=1e-12)


def test_check_of_a_name_or_a_mesh_that_does_not_exist(tmp_path):
    report = check_mechanism("fourbar")
    assert [p.element for p in report.errors] == ["description"]
    assert "'fourbar' not found" in report.errors[0].text
    path = robots.write_robot(tmp_path, "mesh", robots.FIVEBAR_URDF.replace(
        '<geometry><sphere radius="0.007"/></geometry>',
        '<geometry><mesh filename="package://cad/rod.stl"/></geometry>', 1),
        robots.FIVEBAR_YAML)
    report = check_mechanism(path)  # a visual mesh that cannot be found: dropped, said once
    assert report.errors == []
    (warning,) = report.warnings
    assert warning.element == "visuals"
    assert "package://cad/rod.stl not found" in warning.text and "package 'cad' unknown" in \
        warning.text
    _one_line(warning.line)


# ------------------------------------------------------------------------ packaged models
@pytest.mark.parametrize("name", mechanism_names())
def test_packaged_mechanisms_load_without_a_warning_and_check_clean(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_mechanism(name)
    report = check_mechanism(name, samples=5)
    assert report.problems == [] and report.exit_status == 0
    assert report.lines()[-1] == "OK: no problems found"
    m = report.mobility
    assert m.dof == m.num_active == len(report.active_joints)
    assert m.undetermined == () and m.locked_motions == 0
    assert report.sampled.reached == 5


# ------------------------------------------------------------------------ init
INIT = ["mechanism", "init", str(robots.FOREIGN_FIVEBAR), "--active", "motor_left,motor_right",
        "--task", "rod_left:0.18,0,0"]
GUESS = ["--guess", "motor_left=2.522957", "motor_right=0.618636"]


@pytest.fixture(scope="module")
def foreign(tmp_path_factory):
    """The foreign five-bar's description, written by init from the motors' guesses."""
    out = tmp_path_factory.mktemp("foreign") / "foreign_fivebar.yaml"
    assert cli.main([*INIT, *GUESS, "--out", str(out), "--samples", "10"]) == 0
    return out


def test_init_refuses_loops_it_cannot_close(tmp_path, capsys):
    out = tmp_path / "robot.yaml"
    assert cli.main([*INIT, "--out", str(out)]) == 2
    err = _one_line(capsys.readouterr().err.rstrip("\n"))
    assert err == (
        "drake-rbfn: error: foreign_fivebar.urdf: Newton cannot close the loops from the guess "
        "(active joints held at motor_left=0.0, motor_right=0.0): closure #0 (rod_left "
        "[0.18, 0.0, 0.0] = rod_right [0.18, 0.0, 0.0]) stayed open by 0.132 m: give --guess "
        "J=VALUE (rad or m) for the active joints and, if needed, the passive ones "
        "(elbow_right, elbow_left) near a closed pose")
    assert not out.exists()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"--active": "motor_left,motr_right"}, "--active names 'motr_right', not a moving "
         "joint of foreign_fivebar.urdf (joints: elbow_right, motor_right, elbow_left, "
         "motor_left)"),
        ({"--task": "rod:0.18,0,0"}, "--task names body 'rod', not a link of "
         "foreign_fivebar.urdf (links: base, crank_right, rod_right, crank_left, rod_left)"),
        ({"--guess": "elbow=1.0"}, "--guess names 'elbow', not a moving joint of "
         "foreign_fivebar.urdf"),
        ({"--guess": "motor_left=1.0,2.0"}, "--guess motor_left=1.0,2.0: expected 1 finite "
         "value(s) (rad or m)"),
    ],
)
def test_init_refuses_unknown_names_in_one_line(change, message, tmp_path, capsys):
    argv = [*INIT, *GUESS, "--out", str(tmp_path / "r.yaml")]
    for option, value in change.items():
        if option == "--guess":
            argv = argv[: argv.index("--guess")] + ["--guess", value] + argv[
                argv.index("--guess") + 3 :]
        else:
            argv[argv.index(option) + 1] = value
    assert cli.main(argv) == 2
    err = _one_line(capsys.readouterr().err.rstrip("\n"))
    assert err.startswith(f"drake-rbfn: error: {message}"), err


def test_init_writes_a_description_that_loads_and_checks_clean(foreign):
    data = yaml.safe_load(foreign.read_text())
    # in the URDF's joint order, which is not the plant's (q[1], q[0], q[3], q[2])
    assert list(data["reference_positions"]) == [
        "elbow_right", "motor_right", "elbow_left", "motor_left"]
    assert "# elbow_right q[1]; motor_right q[0]; elbow_left q[3]; motor_left q[2]." in \
        foreign.read_text()
    assert data["active_joints"] == ["motor_left", "motor_right"]
    assert data["task"] == {"body": "rod_left", "point_m": [0.18, 0.0, 0.0],
                            "coordinates": ["x", "y"]}
    report = check_mechanism(foreign, samples=10)
    assert report.problems == [] and report.exit_status == 0
    # the same closed pose as the packaged five-bar's reference: the elbows-out mode (the
    # motors as guessed; the passive angles closed to ~1e-12 against fivebar.yaml's 6 digits)
    bar = load_mechanism("fivebar").numeric_kinematics.reference_positions  # a1, p1, a2, p2
    ref = data["reference_positions"]
    got = [ref["motor_left"][0], ref["elbow_left"][0], ref["motor_right"][0],
           ref["elbow_right"][0]]
    np.testing.assert_allclose(got, bar, atol=1e-9)
    # margins: a quarter of the measures there, rounded down to two digits
    measures = report.reference_singularity
    assert data["singularity_margins"]["type1"] == pytest.approx(measures.type1 / 4, rel=0.1)
    assert data["singularity_margins"]["type1"] <= measures.type1 / 4
    assert data["singularity_margins"]["type2"] <= measures.type2 / 4


def test_init_finds_the_plane_of_a_standing_five_bar(tmp_path, capsys):
    """models/fivebar_vertical.urdf stands in the world x-z plane: with the default task frame
    (the world's x-y plane) init refuses and names the plane that fits; with --plane xz the
    frame's y is world z, so the task point is fivebar_vertical.yaml's (0.066, 0.16) m in its
    base frame, 0.3 m above the world origin: (0.066, 0.46) m (to the 1e-6 rad of the yaml's
    angles x the 0.28 m chain)."""
    urdf = models_dir() / "fivebar_vertical.urdf"
    argv = ["mechanism", "init", str(urdf), "--active", "a1,a2", "--task", "link12:0.18,0,0",
            "--guess", "a1=2.522957", "a2=0.618636", "--samples", "0",
            "--out", str(tmp_path / "standing.yaml")]
    assert cli.main(argv) == 2
    assert capsys.readouterr().err.rstrip().endswith("at the closed pose): use --plane xz")
    assert cli.main([*argv, "--plane", "xz"]) == 0
    data = yaml.safe_load((tmp_path / "standing.yaml").read_text())
    assert data["task"]["frame"] == {"xyz_m": [0.0, 0.0, 0.0], "rpy_rad": [np.pi / 2, 0.0, 0.0]}
    report = check_mechanism(tmp_path / "standing.yaml", samples=0)
    assert report.problems == []
    np.testing.assert_allclose(report.reference_task, [0.066, 0.46], atol=1e-6)


def test_init_refuses_to_overwrite(foreign, capsys):
    assert cli.main([*INIT, *GUESS, "--out", str(foreign)]) == 2
    assert "exists: give another --out or --force" in capsys.readouterr().err


def test_a_ctc_circle_on_the_initialised_robot_tracks_as_the_packaged_one(foreign, tmp_path):
    """0.2 s of the paper's CTC circle (metrics over [0.1, 0.2] s) on the foreign five-bar and
    on the packaged one: the same robot parametrised differently (joint order and names, a
    base link, no closed form), so the runs agree to round-off (measured: end-effector 4e-16
    m, torque 8e-12 N m; asserted 1e-10 m and 1e-8 N m). Both track: from rest 5 mm off p_d
    in x and y (7.1 mm), the error falls to 2.5 mm at 0.2 s, toward the error the uncompensated
    friction leaves (dtau / (lambda_min(Ma) Kp) ~ 2.5 N m / (0.02 kg m^2 x 7000 /s^2) ~ 0.018
    rad, ~3 mm at the 0.18 m links); asserted: below half the start's."""
    # a scenario file off the paper's five-bar states its friction and disturbance
    circle = (scenario_dir() / "circle_ctc.yaml").read_text() + (
        "metric_window_start_s: 0.1\n"
        "plant: {friction: {coulomb_Nm: 0.3, viscous_Nms: 2.2},"
        " disturbance: {magnitude_Nm: [1.0, 1.0]}}\n")
    runs = {}
    for name, mechanism in (("foreign", str(foreign)), ("packaged", "fivebar")):
        scenario = tmp_path / f"{name}.yaml"
        scenario.write_text(f"mechanism: {mechanism}\n{circle}")
        out = tmp_path / name
        assert cli.main(["simulate", str(scenario), "--duration", "0.2", "--out", str(out)]) == 0
        runs[name] = np.load(out / f"{name}_timeseries.npz")
        assert json.loads((out / f"{name}_metrics.json").read_text())["scenario"] == name
    foreign_run, packaged = runs["foreign"], runs["packaged"]
    np.testing.assert_allclose(foreign_run["p"], packaged["p"], atol=1e-10)
    np.testing.assert_allclose(foreign_run["tau"], packaged["tau"], atol=1e-8)
    e = np.linalg.norm(foreign_run["p"] - foreign_run["p_d"], axis=1)
    assert e[0] == pytest.approx(np.hypot(5e-3, 5e-3), abs=1e-9)
    assert e[-1] < 0.5 * e[0]


def test_scenario_on_both_plants_flags_a_disagreement(trap_paths, capsys, monkeypatch):
    """circle_ctc for 0.2 s: on the five-bar the two plants' RMS errors agree within 3 %
    (measured 2 %: SAP's compliant loop closure). With a1's URDF effort limit of 1.5 N m (the
    start needs ~19 N m) both plants now apply the same limit (it used to be SAP alone, with
    errors 3-5 times the reduced plant's): they agree within the 10 % tolerance, no warning.
    A tolerance below the measured difference flags each coordinate."""
    from drake_rbfn.studies import mechanism_check
    from drake_rbfn.studies.mechanism_check import add_plant_comparison

    report = check_mechanism("fivebar", samples=0)
    add_plant_comparison(report, "circle_ctc")
    rms = report.plants.rms
    for c in ("x", "y"):
        assert abs(rms["sap"][c] - rms["reduced"][c]) <= 0.03 * rms["reduced"][c]
    assert report.problems == []
    argv = ["mechanism", "check", str(trap_paths["effort_limits"]), "--samples", "0",
            "--scenario", "circle_ctc"]

    def flagged():
        out = capsys.readouterr().out.splitlines()
        found = [re.match(r"WARNING scenario circle_ctc: the RMS error of (\w+) differs by", line)
                 for line in out]
        return [m.group(1) for m in found if m]

    assert cli.main(argv) == 0 and flagged() == []
    monkeypatch.setattr(mechanism_check, "PLANT_RMS_TOLERANCE", 1e-4)
    assert cli.main(argv) == 0 and flagged() == ["x", "y"]
