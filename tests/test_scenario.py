"""Scenarios: the paper's files load with the numbers of docs/scenario.md#the-six-cases; bad input
gives one-line errors."""

import math
import subprocess
import sys

import pytest

from drake_rbfn.diagram import build_diagram
from drake_rbfn.scenario import (
    PAPER_CASES,
    load_scenario,
    paper_scenarios,
    scenario_from_yaml,
    scenario_names,
    scenario_to_yaml,
)


def test_paper_cases_exist_and_carry_the_paper_numbers():
    cases = paper_scenarios()
    assert list(cases) == list(PAPER_CASES)
    assert "linear_full_printed_start" in scenario_names()
    assert {"three_rrr_circle_slotine_li", "delta_helix_slotine_li"} <= set(scenario_names())
    lin, cir = cases["linear_full"], cases["circle_full"]
    assert lin.trajectory.kind == "linear" and lin.duration_s == 8.0
    assert lin.trajectory.start_m == [0.04, 0.2] and lin.trajectory.end_m == [0.088, 0.136]
    assert lin.initial_point_m == [0.039, 0.201]
    assert load_scenario("linear_full_printed_start").initial_point_m == [0.039, 0.251]
    assert cir.trajectory.radius_m == 0.05 and cir.trajectory.center_m == [0.066, 0.16]
    assert cir.trajectory.angular_rate_rad_s == pytest.approx(math.pi, abs=1e-15)
    assert cir.initial_point_m == [0.071, 0.215] and cir.duration_s == 10.0
    assert cases["linear_ctc"].controller.Kp == [6000.0] * 2
    assert cases["linear_ctc"].controller.Kv == [200.0] * 2
    assert cases["circle_ctc"].controller.Kp == [7000.0] * 2
    assert cases["circle_ctc"].controller.Kv == [300.0] * 2
    rb = cases["linear_weights"].controller.rbfn
    assert rb.learning_rate_weights == [0.01, 0.009]
    rb = lin.controller.rbfn
    assert (rb.learning_rate_weights, rb.learning_rate_centres, rb.learning_rate_sigmas) == (
        [0.05] * 2, [0.05] * 2, [0.01] * 2)
    assert cases["circle_weights"].controller.rbfn.learning_rate_weights == [0.05] * 2
    rb = cir.controller.rbfn
    assert (rb.learning_rate_weights, rb.learning_rate_centres, rb.learning_rate_sigmas) == (
        [0.005] * 2, [0.02] * 2, [0.0005] * 2)
    for s in cases.values():
        assert s.controller.Lambda == [6.0] * 2 and s.controller.K == [15.0] * 2
        assert s.controller.nominal_com_scale == 0.9
        assert s.plant.friction.coulomb_Nm == 0.3 and s.plant.friction.viscous_Nms == 2.2
        assert s.plant.disturbance.magnitude_Nm == [1.0, 1.0]
        assert s.plant.disturbance.start_time_s == 2.5
        assert s.plant.time_step_s == 1e-3 and s.plant.kind == "sap"
        assert s.controller.rbfn.num_units == 25 and s.controller.rbfn.initial_sigma == 0.141
        assert s.controller.rbfn.initial_weight == 0.1


def test_yaml_round_trip():
    s = load_scenario("circle_full")
    assert scenario_to_yaml(scenario_from_yaml(scenario_to_yaml(s))) == scenario_to_yaml(s)


def _write(tmp_path, text, name="case.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "text, expected",
    [
        ("duration_s: 10\ncontroler: {kind: ctc}\n", "controler"),
        ("plant: {time_stepp_s: 0.001}\n", "time_stepp_s"),
        ("duration_s: ten\n", "ten"),
        ("duration_s: -1\n", "duration_s = -1"),
        ("plant: {time_step_s: 0}\n", "plant.time_step_s = 0"),
        ("controller: {Kp: [6000, -1]}\n", "controller.Kp"),
        ("controller: {K: [15, 15, 15]}\n", "controller.K"),
        ("controller: {kind: pid}\n", "controller.kind = 'pid'"),
        ("plant: {kind: ode}\n", "plant.kind = 'ode'"),
        ("plant: {friction: {sign_width_rad_s: 0}}\n", "sign_width_rad_s"),
        ("controller: {rbfn: {initial_sigma: -0.1}}\n", "initial_sigma"),
        ("controller: {rbfn: {learning_rate_weights: [0.1, 0.1, 0.1]}}\n",
         "learning_rate_weights"),
        ("trajectory: {radius_m: 0}\n", "trajectory.radius_m"),
        ("initial_point_m: [0.07]\n", "initial_point_m"),
        ("simulator: {accuracy: 0}\n", "simulator.accuracy"),
    ],
)
def test_bad_input_names_the_field(tmp_path, text, expected):
    with pytest.raises(ValueError, match=expected.replace("[", r"\[").replace("(", r"\(")) as info:
        load_scenario(_write(tmp_path, text))
    assert "\n" not in str(info.value)  # one line


def test_unknown_scenario_name():
    with pytest.raises(ValueError, match="not found.*circle_full"):
        load_scenario("circle_fulll")


def test_path_leaving_the_workspace_is_rejected_before_simulating(tmp_path):
    # A 0.12 m circle starting to the right leaves chain 1's reach (0.282 m) early on.
    path = _write(tmp_path, "trajectory: {radius_m: 0.12, phase_rad: 0.0}\n")
    with pytest.raises(ValueError, match=r"path leaves the workspace at t = [0-9.]+ s, p = \("):
        build_diagram(load_scenario(path))


def test_unreachable_initial_point_is_rejected(tmp_path):
    path = _write(tmp_path, "initial_point_m: [0.066, 0.40]\n")
    with pytest.raises(ValueError, match="unreachable"):
        build_diagram(load_scenario(path))


def test_cli_bad_input_exits_2_without_traceback(tmp_path):
    path = _write(tmp_path, "duration_s: 10\nfoo: 1\n")
    proc = subprocess.run(
        [sys.executable, "-m", "drake_rbfn.cli", "simulate", str(path), "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "foo" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("command", [[], ["demo"], ["reproduce"], ["simulate"]])
def test_cli_help(command):
    proc = subprocess.run(
        [sys.executable, "-m", "drake_rbfn.cli", *command, "--help"],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0 and "usage: drake-rbfn" in proc.stdout


def test_every_per_joint_field_takes_one_value_for_all_joints(tmp_path):
    """A number (or a list of one) where a per-joint list is expected holds for every joint:
    the profile's one-element lists and what the effort-limit warning suggests (.inf). The
    sensors' and actuators' lists keep their one value and broadcast it where used."""
    from drake_rbfn.scenario import PER_JOINT_FIELDS

    for path in PER_JOINT_FIELDS:
        *parents, name = path.split(".")
        text = "controller: {kind: rbfn_full}\n" if "rbfn" in path else ""
        nested = f"{{{name}: 2.5}}"
        for part in reversed(parents):
            nested = f"{{{part}: {nested}}}"
        s = load_scenario(_write(tmp_path, text + nested[1:-1] + "\n"))
        owner = s
        for part in parents:
            owner = getattr(owner, part)
        assert getattr(owner, name) == [2.5, 2.5], path
    s = load_scenario(_write(tmp_path, "actuators: {torque_limit_Nm: .inf, bandwidth_hz: 500}\n"
                             "sensors: {position_noise_rad: 1e-4, velocity_filter_hz: [50]}\n"))
    assert s.actuators.torque_limit_Nm == [math.inf] and s.actuators.bandwidth_hz == [500.0]
    assert s.actuators.bandwidths(2).tolist() == [500.0, 500.0]
    assert s.sensors.per_joint("position_noise_rad", 2).tolist() == [1e-4, 1e-4]
    assert s.sensors.per_joint("velocity_filter_hz", 2).tolist() == [50.0, 50.0]


def test_a_profile_builds_on_another(tmp_path):
    """hardware_observer is the hardware profile (its loop: rate, delay, encoders, drives,
    plant step) with the observer and the delay predictor, nothing else; a profile that
    builds on itself is a one-line error."""
    from drake_rbfn.scenario import scenario_to_yaml

    base = load_scenario("circle_slotine_li", profile="hardware")
    observed = load_scenario("circle_slotine_li", profile="hardware_observer")
    assert observed.profile == "hardware_observer"
    assert observed.controller.estimator.kind == "observer"
    assert observed.controller.estimator.predict_delay
    observed.profile, observed.controller.estimator = base.profile, base.controller.estimator
    assert scenario_to_yaml(observed) == scenario_to_yaml(base)
    loop = tmp_path / "loop.yaml"
    loop.write_text(f"profile: {loop}\ncontroller: {{sample_period_s: 0.001}}\n")
    with pytest.raises(ValueError, match=r"^profile '.*loop.yaml' builds on itself"):
        load_scenario("circle_ctc", profile=loop)
