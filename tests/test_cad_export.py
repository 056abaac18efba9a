"""A CAD export with every usual trap, from the raw file to a tracked trajectory.

The robot is ``scripts/make_cad_export.py``'s pick arm (a five-bar standing in the world y-z
plane, 0.12 / 0.22 / 0.30 m): its base not welded, no transmissions, marker links hinged at
the loop cut, the markers' mass 4.1e5 kg each, 1 N m placeholder effort limits, its meshes
missing. The first ``mechanism check`` of the URDF names every trap and the fixes in order
(docs/your_robot.md, "A CAD export's usual traps"); with those fixes ``init`` writes a clean
description and a short computed-torque run tracks without saturating. A description of the
five-bar with two traps at once (an unwelded base, a missing transmission) is checked as far
as the singularity measures, with the fixes assumed.
"""

from __future__ import annotations

import re
import shlex

import numpy as np
import pytest

import robots
from conftest import load_script
from drake_rbfn import cli, load_scenario, simulate
from drake_rbfn.mechanisms.check import check_mechanism
from drake_rbfn.mechanisms.description import models_dir
from drake_rbfn.simulate import TorqueSaturationWarning

export = load_script("scripts/make_cad_export.py")


@pytest.fixture(scope="module")
def raw(tmp_path_factory):
    """The export as written, alone in a folder."""
    path = tmp_path_factory.mktemp("export") / "pick_arm.urdf"
    path.write_text(export.urdf())
    return path


def test_the_first_check_names_every_trap(raw):
    report = check_mechanism(raw, samples=0)
    lines = [p.line for p in report.problems]
    assert [p.element for p in report.errors] == ["link frame", "joints closing_L, closing_R"]
    # the mobility analysed with the weld assumed and the joints on the base as the motors
    assert report.assumed == ["frame welded to the world"]
    assert report.base_joints == ["shoulder_L", "shoulder_R"] and report.plane == "yz"
    m = report.mobility
    assert (m.dof, m.num_active, m.locked_motions) == (4, 2, 2)
    assert m.to_fix == ("closing_L", "closing_R")
    expected = [  # the traps, each one line
        r"ERROR link frame: no joint attaches it to the world",
        r"ERROR joints closing_L, closing_R: no loop closure and no actuator determines them",
        r"WARNING link closing_link_L: mass 4\.1e\+05 kg, 9\.1e\+05 times the median of the "
        r"other 7 bodies' \(0\.45 kg\), within 0\.00387 m RMS of its COM .* 7\.8e\+11 kg/m\^3",
        r"WARNING link closing_link_R: mass 4\.1e\+05 kg",
        r"WARNING actuators: none: .* here the joints on the base, shoulder_L and shoulder_R",
        r"WARNING joint shoulder_L: the URDF limits its actuator to 1 N m",
        r"WARNING joint shoulder_R: the URDF limits its actuator to 1 N m",
        r"WARNING visuals: pick_arm\.urdf: 5 visuals not found: .* \(the folder '.*meshes' does "
        r"not exist\); those visuals are dropped",
    ]
    for pattern in expected:
        assert sum(bool(re.match(pattern, line)) for line in lines) == 1, (pattern, lines)
    # the tool frame (1e-9 kg) is light, not an error; nothing else is reported
    assert len(lines) == len(expected) + 1 and lines[0].startswith("WARNING description")
    assert report.exit_status == 2


def test_what_to_do_next_lists_the_fixes_in_order(raw, capsys, monkeypatch):
    monkeypatch.chdir(raw.parent)
    assert cli.main(["mechanism", "check", "pick_arm.urdf", "--samples", "0"]) == 2
    out = capsys.readouterr().out.splitlines()
    steps = out[out.index("what to do next, in this order:") + 1:]
    starts = [
        '1. pick_arm.urdf: weld frame to the world, e.g. <joint name="frame_weld"',
        '2. pick_arm.urdf: make closing_L and closing_R type="fixed"',
        "3. pick_arm.urdf: a <transmission> on shoulder_L and shoulder_R, e.g.",
        "4. pick_arm.urdf: correct the <inertial> of closing_link_L and closing_link_R",
        "5. optional: the missing mesh files",
        "6. drake-rbfn mechanism init pick_arm.urdf " + " ".join(export.INIT) + " (the task: "
        "a point the loop closures join, or any BODY:X,Y,Z; the guess: the closed pose found "
        "farthest from a singularity (measures 0.14 or more), or the pose you want;",
        "7. each scenario: actuators: {torque_limit_Nm: .inf} (no limit)",
    ]
    assert len(steps) == len(starts), steps
    for step, start in zip(steps, starts, strict=True):
        assert step.startswith(f"  {start}"), (step, start)


def test_with_the_fixes_init_writes_a_clean_description_and_the_circle_tracks(tmp_path, capsys):
    """docs/your_robot.md's edits, ``init`` as the first check says, then 0.5 s of its
    computed-torque circle from rest (metrics over [0.25, 0.5] s: the start's transient has
    decayed at 60 rad/s). What is left is the nominal model's error, its COMs x 0.9: ~10 % of
    ~1 N m of gravity over Ma Kp ~ 0.03 kg m^2 x 3600 /s^2, ~1 mrad, ~0.3 mm at the 0.3 m
    forearms; asserted 0.5 mm (measured 0.11 / 0.08 mm; the same run saturated at the URDF's
    1 N m is 180 mm off). No saturation with the 1 N m lifted (.inf, one value for both
    joints); with them the run saturates (it needs 1.7 N m) and one warning says so."""
    scenario = export.prepare(tmp_path)
    printed = capsys.readouterr().out.splitlines()
    assert "0 errors, 3 warnings" in printed  # the meshes (optional), the two placeholders
    report = check_mechanism(scenario.parent / "pick_arm.yaml", samples=0)
    assert not report.errors and report.assumed == []
    # the guess the first check offered (export.INIT): closed as guessed, well clear of the
    # singularities (init's own measures; the check's 0.14 was the smaller, type I)
    np.testing.assert_allclose(report.reference_task, [-0.1179, 0.2973], atol=1e-4)
    assert report.reference_singularity.minimum == pytest.approx(0.145, abs=5e-4)
    s = load_scenario(scenario)
    assert s.actuators.torque_limit_Nm == [np.inf] and s.plant.disturbance.magnitude_Nm == [
        0.2, 0.2]
    s.duration_s, s.metric_window_start_s = 0.5, 0.25
    with pytest.warns(UserWarning, match="5 visuals not found"):
        result = simulate(s)
    rms = result.metrics["ee_rms_error_m"]
    assert max(rms.values()) < 5e-4, rms
    assert result.metrics["saturated_fraction"] == [0.0, 0.0]
    s.actuators.torque_limit_Nm = []  # the URDF's
    with pytest.warns(TorqueSaturationWarning, match="against the limit 1 on shoulder_"), \
            pytest.warns(UserWarning, match="5 visuals not found"):
        simulate(s)


@pytest.fixture(scope="module")
def two_traps(tmp_path_factory):
    folder = tmp_path_factory.mktemp("two_traps")
    return robots.write_robot(folder, "unwelded_unactuated", *robots.unwelded_unactuated())


def test_a_description_with_two_traps_is_checked_to_its_singularities(two_traps):
    """The five-bar on an unwelded base with a2's transmission missing: both errors, and the
    mobility and the singularity measures as if they were fixed, which are the packaged
    five-bar's (the base welded at the world's origin: the same robot; to Newton's 1e-12)."""
    report = check_mechanism(two_traps, samples=0)
    assert [p.element for p in report.errors] == ["link base", "joint a2"]
    assert report.assumed == ["base welded to the world", "a <transmission> on a2"]
    assert report.mobility.dof == 2 and report.mobility.undetermined == ()
    packaged = check_mechanism("fivebar", samples=0)
    for key in ("type1", "type2"):
        assert getattr(report.reference_singularity, key) == pytest.approx(
            getattr(packaged.reference_singularity, key), abs=1e-12)
    assert report.mechanism is None  # loaded with the fixes assumed only
    text = "\n".join(report.lines())
    assert "assumed below, as the ERRORs ask: base welded to the world; a <transmission> on " \
        "a2" in text
    assert text.endswith(f"drake-rbfn mechanism check {two_traps} again")


def test_init_on_the_raw_export_points_to_the_check(raw, capsys, monkeypatch):
    """init stops at the first of the file's errors; its line says where all of them are."""
    monkeypatch.chdir(raw.parent)
    assert cli.main(["mechanism", "init", "pick_arm.urdf", *export.INIT,
                     "--out", str(raw.parent / "x.yaml")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(
        "drake-rbfn: error: pick_arm.urdf: link frame: no joint attaches it to the world")
    assert err[0].endswith("(drake-rbfn mechanism check pick_arm.urdf names every problem of "
                           "the file, the fixes in order)")
    assert not (raw.parent / "x.yaml").exists()


def test_the_init_step_of_a_urdf_alone_runs_as_printed(tmp_path, capsys, monkeypatch):
    """The packaged 3-RRR's URDF alone (three motors on the base, three loops, a platform):
    the check's init step (the platform's point, x, y, phi, a start it closed) runs as
    printed and writes a description that checks without an error."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "three_rrr.urdf").write_text((models_dir() / "three_rrr.urdf").read_text())
    assert cli.main(["mechanism", "check", "three_rrr.urdf", "--samples", "0"]) == 0
    out = capsys.readouterr().out.splitlines()
    (step,) = [line for line in out if line.startswith("  1. drake-rbfn mechanism init")]
    argv = shlex.split(step.removeprefix("  1. drake-rbfn ").split(" (")[0])
    assert argv[:7] == ["mechanism", "init", "three_rrr.urdf", "--active", "a1,a2,a3", "--task",
                        "platform:-0.0866025,-0.15,0"] and "x,y,phi" in argv
    assert cli.main([*argv, "--samples", "0"]) == 0
    assert check_mechanism(tmp_path / "three_rrr.yaml", samples=0).errors == []
