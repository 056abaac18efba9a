"""benchmarks/bench_controller_step.py in a tiny configuration: its JSON report.

No timing is asserted (the machine is shared); the figures must be there, be positive and be
ordered, and the replay must be the closed loop's controller: the same torques.
"""

import importlib.util
import json
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_controller_step.py"
STEPS = 6


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    spec = importlib.util.spec_from_file_location("bench_controller_step", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    out = tmp_path_factory.mktemp("bench") / "step.json"
    try:
        module.main(["--cases", "circle_ctc", "--steps", str(STEPS), "--rounds", "2",
                     "--json", str(out)])
    finally:
        sys.modules.pop(spec.name, None)
    return json.loads(out.read_text())


def test_the_report_has_the_run_and_the_machine(report):
    assert report["steps"] == STEPS and report["rounds"] == 2
    assert report["period_s"] == 1e-3
    assert set(report["load_average_1min"]) == {"start", "end"}
    assert set(report["cases"]) == {"circle_ctc"}


def test_each_clock_gives_positive_ordered_figures(report):
    case = report["cases"]["circle_ctc"]
    assert case["mechanism"] == "fivebar" and case["controller"] == "ctc"
    assert case["target_p99_us"] == 150.0
    for clock in ("wall", "cpu"):
        f = case[clock]
        for key in ("median", "p99", "max", "first_step"):
            assert f[f"{key}_us"] > 0
            assert f[f"{key}_us"] <= f[f"{key}_slowest_us"]  # fastest round <= slowest
        assert f["median_us"] <= f["p99_us"] <= f["max_us"]
        assert f["meets_target"] == (f["p99_us"] <= case["target_p99_us"])
        # without the steps that tabulated the desired motion: a subset of the steps
        assert 0 < f["steady_median_us"] <= f["steady_p99_us"] <= f["steady_max_us"]
        assert f["steady_max_us"] <= f["max_us"]


def test_no_step_tabulates_the_desired_motion(report):
    # the desired motion is tabulated when the controller is built, before the loop
    assert report["cases"]["circle_ctc"]["tabulating_steps"] == 0


def test_the_replay_commands_the_closed_loops_torques(report):
    # the sampled computed-torque controller is evaluated in closed form from the same
    # measurements at the same times: exactly the recorded torques
    assert report["cases"]["circle_ctc"]["torque_max_abs_diff_Nm"] == 0.0


def test_the_per_block_table_counts_the_callbacks_of_a_step(report):
    b = report["cases"]["circle_ctc"]["per_block"]
    blocks = b["blocks"]
    # once a step: the model torque, the desired motion; no holds (stepped, nothing reads
    # the controller between samples) and no tabulation in the loop
    assert blocks["NominalDynamics._calc_tau"]["calls_per_step"] == 1.0
    assert blocks["DesiredMotion._calc"]["calls_per_step"] == 1.0
    assert not any(name.startswith(("SampleAndHold", "DesiredMotion._tabulate"))
                   for name in blocks)
    assert all(row["us_per_call"] > 0 for row in blocks.values())
    assert b["python_us_per_step"] < b["step_mean_us"]
    assert b["hollow_median_us"] > 0
