"""Robust tuning (``conditions``, ``aggregate``, ``held_out`` in a tuning spec): the points'
one-line errors, a held-out point that is a condition caught by content, a tiny robust tune
(the aggregate of the conditions' recorded objectives, a trial infeasible on one condition
infeasible, a failing condition pruning with its label, the held-out report), resume after
SIGKILL in mid-trial, compare --tuned, and the packaged robust specs.

Every study tunes circle_ctc's gains in the ideal loop with runs of 0.3 s (metric window
[0.15 s, 0.3 s]); a run takes ~0.5 s. The runs are deterministic (SAP, bit for bit), so a
condition's stored record and a rerun of it are equal exactly.
"""

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import require_module
from drake_rbfn import cli, load_scenario
from drake_rbfn.simulate import simulate
from drake_rbfn.studies.robust import TuneAggregate, aggregate, content
from drake_rbfn.studies.tune import (
    BEST_FILE,
    CONDITIONS_FILE,
    HELD_OUT_FILE,
    HELD_OUT_MARKDOWN,
    STUDY_FILE,
    SUMMARY_FILE,
    TRIALS_FILE,
    TUNING_FILE,
    load_tune_spec,
    prepare,
    tune,
    tuning_dir,
)

optuna = require_module("optuna", hint="pip install 'drake_rbfn[tune]'")

HEAD = """\
name: robust_tiny
base: circle_ctc
duration_s: 0.3
trials: 5
batch_size: 2
startup_trials: 2
parameters:
  - {path: controller.Kp, low: 1000.0, high: 100000.0, log: true}
  - {path: "controller.Kv[1]", low: 20.0, high: 2000.0, log: true}
constraints:
  peak_applied_torque_Nm: [23.60, 9.784]
"""
# push: 8 N m on joint 2 from the start, which some gains hold under the 9.784 N m bound and
# others do not (the same gains feasible on nominal, where joint 2 peaks at 2-8 N m)
CONDITIONS = """\
conditions:
  - {label: nominal}
  - label: push
    overrides: {plant.disturbance.magnitude_Nm: [0.0, 8.0], plant.disturbance.start_time_s: 0.0}
"""
HELD_OUT = """\
held_out:
  - {label: COM 1.1, overrides: {controller.nominal_com_scale: 1.1}}
  - label: friction x2
    overrides: {plant.friction.coulomb_Nm: 0.6, plant.friction.viscous_Nms: 4.4}
"""
SPEC = HEAD + CONDITIONS + "aggregate: {kind: mean}\n" + HELD_OUT


def write(tmp_path: Path, text: str, name: str = "spec.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def finished(study) -> list:
    return [t for t in study.get_trials() if t.state.is_finished() and "status" in t.user_attrs]


def load(out: Path, name: str = "robust_tiny"):
    return optuna.load_study(study_name=name, storage=f"sqlite:///{out / STUDY_FILE}")


def read_csv(path: Path) -> list[dict]:
    import csv

    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def robust(tmp_path_factory):
    """The 5-trial tune on two conditions, judged on two held-out points, in this process."""
    out = tmp_path_factory.mktemp("robust")
    lines = []
    result = tune(write(out, SPEC), out_dir=out / "run", figures=False, log=lines.append)
    return out / "run", result, lines


# ------------------------------------------------------------------------------------ specs
def test_a_spec_without_conditions_is_a_single_condition_tune(tmp_path):
    setup = prepare(load_tune_spec(write(tmp_path, HEAD)))
    assert not setup.robust and setup.runs == [setup] and setup.held_out == []


def test_points_take_the_profile_the_window_the_duration_then_the_overrides(tmp_path):
    text = HEAD + """\
conditions:
  - {label: ideal}
  - {label: profile, profile: hardware}
held_out:
  - {label: delay 3, profile: hardware, overrides: {sensors.delay_samples: 3, duration_s: 0.5}}
"""
    setup = prepare(load_tune_spec(write(tmp_path, text)))
    (ideal, profile), (delay,) = setup.conditions, setup.held_out
    assert ideal.base.profile == "" and ideal.base.controller.sample_period_s == 0.0
    assert not ideal.actuator_limits and ideal.torque_bound_Nm == [23.60, 9.784]
    assert profile.base.profile == "hardware" and profile.actuator_limits
    assert profile.torque_bound_Nm == []  # the constraint is the actuators' limits there
    assert profile.base.controller.sample_period_s == 0.001 and profile.base.duration_s == 0.3
    # the override comes last: it wins over the study's duration
    assert delay.base.sensors.delay_samples == 3 and delay.base.duration_s == 0.5
    assert delay.base.metric_window_start_s == 0.15  # the window of the shortened base
    assert delay.base.controller.sample_period_s == 0.001


LEAKS = [  # a held-out point equal to a condition, written differently
    ({"sensors.encoder_counts_per_rev": "[16384]"}, {"sensors.encoder_counts_per_rev": "16384"}),
    ({"controller.sample_period_s": "0.0005"}, {"controller.sample_period_s": "5.0e-4"}),
    ({}, {"sensors.delay_samples": "1"}),  # the profile's own value
    ({"plant.disturbance.magnitude_Nm": "[2.0, 2.0]"}, {"plant.disturbance.magnitude_Nm": "2"}),
]


def _point(label: str, overrides: dict) -> str:
    inner = ", ".join(f'"{k}": {v}' for k, v in overrides.items())
    return f"  - {{label: {label}, overrides: {{{inner}}}}}\n"


@pytest.mark.parametrize("condition, held", LEAKS)
def test_a_held_out_point_equal_to_a_condition_is_a_one_line_error(tmp_path, condition, held):
    text = (HEAD + "profile: hardware\nconditions:\n  - {label: base}\n"
            + _point("tuned on", condition) + "held_out:\n" + _point("leak", held))
    if not condition:  # the condition "base" itself
        text = text.replace(_point("tuned on", condition), "")
    path = write(tmp_path, text)
    with pytest.raises(ValueError) as info:
        load_tune_spec(path)
    message = str(info.value)
    assert "held_out 'leak' is the same scenario as condition" in message, message
    assert "\n" not in message
    distinct = text.replace(_point("leak", held), _point("leak", {"sensors.delay_samples": 3}))
    prepare(load_tune_spec(write(tmp_path, distinct, "distinct.yaml")))  # and no false alarm


@pytest.mark.parametrize("text, message", [
    (SPEC.replace("aggregate: {kind: mean}", "aggregate: {kind: median}"),
     "aggregate.kind = 'median': expected one of mean, worst, quantile"),
    (SPEC.replace("aggregate: {kind: mean}", "aggregate: {kind: quantile, q: 1.5}"),
     "aggregate.q = 1.5"),
    (SPEC.replace("aggregate: {kind: mean}", "aggregate: {kind: mean, p: 2}"), "p"),
    (SPEC.replace("{label: nominal}", "{label: nominal, overides: {}}"), "overides"),
    (SPEC.replace("{label: nominal}", "{overrides: {}}"), "conditions[0] '': label = ''"),
    (SPEC.replace("{label: nominal}", "{label: push}"), "label 'push' is given twice"),
    (SPEC.replace("{label: nominal}", "{label: nominal}\n  - {label: same, overrides: "
                  "{plant.com_scale: 1.0}}"),  # the base's own value: the base again
     "conditions 'same' is the same scenario as 'nominal'"),
    (SPEC.replace("{label: nominal}", "{label: x, overrides: {plant.com_scal: 1.1}}"),
     "conditions[0] 'x': overrides: parameter path 'plant.com_scal'"),
    (SPEC.replace("{label: nominal}", "{label: x, overrides: {sensors.delay_samples: 1.5}}"),
     "conditions[0] 'x': overrides sensors.delay_samples = 1.5: expected int"),
    (SPEC.replace("{label: nominal}", "{label: x, overrides: {controller.Kp: [1.0, 1.0]}}"),
     "overrides controller.Kp, a tuned parameter"),
    (SPEC.replace("{label: nominal}", "{label: x, overrides: {profile: hardware}}"),
     "overrides profile: expected a scenario field other than name and profile"),
    (SPEC.replace("{label: nominal}", "{label: x, profile: hardwar}"), "profile 'hardwar' not"),
    (SPEC.replace("{label: nominal}", "{label: x, overrides: {sensors.delay_samples: 2}}"),
     "conditions[0] 'x': sensors.delay_samples"),  # a delay needs a sample period
    (SPEC.replace("duration_s: 0.3", "duration_s: -1.0"), "duration_s = -1.0"),
])
def test_bad_points_are_one_line_errors(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(ValueError) as info:
        load_tune_spec(path)
    assert message in str(info.value) and "\n" not in str(info.value), str(info.value)


def test_the_cli_stops_a_leaking_spec_with_exit_2(tmp_path, capsys):
    text = (HEAD + CONDITIONS  # circle_ctc's model is 0.9 (the default): nominal again
            + "held_out:\n  - {label: leak, overrides: {controller.nominal_com_scale: 0.9}}\n")
    status = cli.main(["tune", str(write(tmp_path, text)), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert status == 2 and not (tmp_path / "out" / STUDY_FILE).exists()
    assert "held_out 'leak' is the same scenario as condition 'nominal'" in err
    assert len(err.splitlines()) == 1


def test_the_aggregates():
    x = [3.0, 1.0, 2.0, 10.0]
    assert aggregate(x, TuneAggregate("mean"), "minimize") == 4.0
    assert aggregate(x, TuneAggregate("worst"), "minimize") == 10.0
    assert aggregate(x, TuneAggregate("worst"), "maximize") == 1.0
    # numpy's linear interpolation: sorted 1, 2, 3, 10 at position q (n - 1)
    assert aggregate(x, TuneAggregate("quantile", 0.5), "minimize") == 2.5
    assert aggregate(x, TuneAggregate("quantile", 0.75), "minimize") == pytest.approx(4.75,
                                                                                      abs=1e-12)
    assert aggregate(x, TuneAggregate("quantile", 0.75), "maximize") == pytest.approx(1.75,
                                                                                      abs=1e-12)
    assert aggregate(x, TuneAggregate("quantile", 1.0), "minimize") == 10.0


# ----------------------------------------------------------------------- a tiny robust tune
def test_the_objective_is_the_mean_of_the_conditions_recorded(robust):
    out, result, lines = robust
    trials = finished(load(out))
    assert len(trials) == 5 and result.counted == 5
    rows = read_csv(out / TRIALS_FILE)
    per_run = read_csv(out / CONDITIONS_FILE)
    assert len(per_run) == 2 * 5
    for t, row in zip(trials, rows, strict=True):
        records = t.user_attrs["conditions"]
        assert list(records) == ["nominal", "push"]
        values = [records[label]["objective"] for label in ("nominal", "push")]
        # the mean of two floats, as numpy computes it: exact
        assert t.value == np.mean(values) == float(row["objective"])
        assert [float(row["objective[nominal]"]), float(row["objective[push]"])] == values
        for label in ("nominal", "push"):
            r = next(r for r in per_run if int(r["number"]) == t.number and r["condition"] == label)
            assert float(r["objective"]) == float(r["ee_rms_error_norm_m"]) == records[label][
                "objective"]
    assert any("mean ee_rms_error_norm_m" in line and "(nominal " in line for line in lines)


def test_a_trial_infeasible_on_one_condition_is_infeasible(robust):
    out, result, _ = robust
    trials = finished(load(out))
    bound = np.array([23.60, 9.784])
    mixed = 0
    for t in trials:
        records = t.user_attrs["conditions"]
        each = {label: float(np.max(np.array(r["metrics"]["peak_applied_torque_Nm"]) / bound)
                             - 1.0) for label, r in records.items()}
        for label, value in each.items():  # each condition's constraint from its own peak
            np.testing.assert_allclose(records[label]["constraint"], value, atol=1e-12)
        assert t.user_attrs["constraint"] == max(r["constraint"] for r in records.values())
        if each["nominal"] <= 0 < each["push"]:
            mixed += 1
            assert t.user_attrs["infeasible_reason"].startswith("on 'push': peak applied torque")
    assert mixed >= 1  # seed 0 draws gains that hold the bound on nominal only
    feasible = [t for t in trials if t.user_attrs["constraint"] <= 0]
    assert feasible and result.best.number == min(feasible, key=lambda t: t.value).number


@pytest.mark.filterwarnings("ignore:.*plant.disturbance.magnitude_Nm = 2e\\+03")
def test_a_failing_condition_prunes_the_trial_with_its_label(tmp_path):
    # 2000 N m on both joints throws the end-effector off the path (> 0.05 m) whatever the gains
    text = (HEAD.replace("trials: 5", "trials: 2") + CONDITIONS.replace(
        "[0.0, 8.0]", "[2000.0, 2000.0]").replace("label: push", "label: shove")
        + "aggregate: {kind: worst}\n" + HELD_OUT)
    lines = []
    result = tune(write(tmp_path, text), out_dir=tmp_path / "out", figures=False,
                  log=lines.append)
    trials = finished(load(tmp_path / "out"))
    assert len(trials) == 2 and result.best is None and result.held_out is None
    for t in trials:
        assert t.state == optuna.trial.TrialState.PRUNED
        assert t.user_attrs["status"] == "diverged"
        assert t.user_attrs["infeasible_reason"].startswith("diverged on 'shove': ")
        records = t.user_attrs["conditions"]  # the other condition's result kept
        assert records["nominal"]["status"] == "ok" and records["nominal"]["objective"] > 0
    rows = read_csv(tmp_path / "out" / CONDITIONS_FILE)
    assert sorted((r["condition"], r["status"]) for r in rows) == [
        ("nominal", "ok"), ("nominal", "ok"), ("shove", "diverged"), ("shove", "diverged")]
    assert "not judged" in " ".join(lines)
    assert not (tmp_path / "out" / HELD_OUT_FILE).exists()


def test_the_held_out_report(robust):
    out, result, _ = robust
    best = result.best
    record = json.loads((out / TUNING_FILE).read_text())
    assert record["conditions"] == {k: r["objective"]
                                    for k, r in best.user_attrs["conditions"].items()}
    report = record["held_out"]
    assert [p["label"] for p in report["points"]] == ["COM 1.1", "friction x2"]
    rows = read_csv(out / HELD_OUT_FILE)
    assert [(r["label"], r["gains"]) for r in rows] == [
        ("COM 1.1", "tuned"), ("COM 1.1", "hand"), ("friction x2", "tuned"),
        ("friction x2", "hand")]
    for p in report["points"]:
        tuned, hand = p["tuned"]["objective"], p["hand"]["objective"]
        assert p["ratio_to_hand"] == tuned / hand
        assert {float(r["objective"]) for r in rows if r["label"] == p["label"]} == {tuned, hand}
    agg = report["aggregate"]
    assert agg["tuned"] == np.mean([p["tuned"]["objective"] for p in report["points"]])
    assert agg["hand"] == np.mean([p["hand"]["objective"] for p in report["points"]])
    # the winner on a held-out point is the winner's scenario with the point's override
    s = load_scenario(out / BEST_FILE)
    s.controller.nominal_com_scale = 1.1
    rms = simulate(s).metrics["ee_rms_error_m"]
    assert np.hypot(rms["x"], rms["y"]) == pytest.approx(report["points"][0]["tuned"][
        "objective"], rel=1e-14)  # the same run; hypot against the sweep's hypot
    summary = (out / SUMMARY_FILE).read_text()
    assert "## Held out" in summary and "| COM 1.1 |" in summary
    assert (out / HELD_OUT_MARKDOWN).read_text().count("| friction x2 |") == 1
    # best.yaml is the winner on the first condition, as it ran
    assert f"= {1e3 * record['conditions']['nominal']:.6g} mm" in (out / BEST_FILE).read_text(
        ).splitlines()[0]


def test_compare_shows_the_tuned_objective_beside_the_held_out_aggregate(robust, tmp_path):
    from drake_rbfn.studies.compare import compare

    out, result, _ = robust
    summary = compare(tmp_path, cases=(), tuned=[out], jobs=1, figures=False,
                      log=lambda _: None)
    record = summary["cases"]["robust_tiny_tuned"]["tuning"]
    assert record["held_out"]["aggregate"]["tuned"] == result.held_out["aggregate"]["tuned"]
    text = (tmp_path / "comparison.md").read_text()
    agg = result.held_out["aggregate"]
    row = next(line for line in text.splitlines()
               if line.startswith("| robust_tiny_tuned | robust_tiny |"))
    assert f"| {1e3 * result.best.value:.4g} (mean over 2 conditions) " in row
    assert f"| {1e3 * agg['tuned']:.4g} | {1e3 * agg['hand']:.4g} | mean over 2 |" in row
    assert f"{out}/{HELD_OUT_MARKDOWN}" in row


# ---------------------------------------------------------------------------------- resume
def _states(db: Path) -> list[tuple[str, bool]]:
    """(state, has a conditions record) per trial, read-only."""
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=0.1) as connection:
            return list(connection.execute(
                "SELECT state, EXISTS (SELECT 1 FROM trial_user_attributes a WHERE "
                "a.trial_id = t.trial_id AND a.key = 'conditions') FROM trials t"))
    except sqlite3.OperationalError:
        return []


def test_resume_after_sigkill_mid_trial_keeps_its_finished_condition(tmp_path):
    """Killed with one condition of a trial done: the trial is stale, its retry keeps that
    condition's record (not run again) and runs the other; the budget is met, nothing lost or
    repeated; with the worst aggregate, each value the larger of its conditions'."""
    text = HEAD.replace("trials: 5", "trials: 4") + CONDITIONS + "aggregate: {kind: worst}\n"
    spec = write(tmp_path, text)
    out = tmp_path / "out"
    command = ["tune", str(spec), "--out", str(out), "--workers", "1", "--no-figures"]
    process = subprocess.Popen([sys.executable, "-m", "drake_rbfn.cli", *command],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                               env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and process.poll() is None:
            states = _states(out / STUDY_FILE)
            if sum(s in ("COMPLETE", "PRUNED") for s, _ in states) >= 1 and (
                    ("RUNNING", 1) in states):
                process.send_signal(signal.SIGKILL)
                break
            time.sleep(0.02)
    finally:
        process.kill()
        process.communicate(timeout=60)
    assert process.returncode == -signal.SIGKILL
    study = load(out)
    before = finished(study)
    stale = [t for t in study.get_trials() if t.state == optuna.trial.TrialState.RUNNING]
    # a batch is asked in full: the other trial of the batch may be running without a record
    (partial,) = [t for t in stale if t.user_attrs.get("conditions")]
    assert 1 <= len(before) < 4
    kept = partial.user_attrs["conditions"]
    assert list(kept) == ["nominal"]  # killed in mid-trial: one condition of two done

    assert cli.main(command) == 0
    study = load(out)
    after = finished(study)
    assert len(after) == 4
    by_number = {t.number: t for t in after}
    for t in before:
        assert by_number[t.number].params == t.params and by_number[t.number].value == t.value
    assert len({json.dumps(t.params, sort_keys=True) for t in after}) == 4
    (retry,) = [t for t in after if t.user_attrs.get("retry_of") == partial.number]
    assert retry.params == partial.params
    assert retry.user_attrs["conditions"]["nominal"] == kept["nominal"]  # reused, wall time too
    for t in after:
        records = t.user_attrs["conditions"]
        if t.user_attrs["status"] == "ok":
            assert t.value == max(r["objective"] for r in records.values())
    rows = read_csv(out / TRIALS_FILE)
    assert [r["status"] for r in rows].count("stale") == len(stale)
    # the stale trial's finished condition is in conditions.csv, beside its retry's
    assert sum(int(r["number"]) == partial.number for r in read_csv(out / CONDITIONS_FILE)) == 1


# ------------------------------------------------------------------- the packaged studies
ROBUST = sorted(p.stem for p in (tuning_dir() / "robust").glob("*.yaml"))


def test_the_robust_specs_share_budget_conditions_and_held_out_set():
    kinds = ("ctc", "rbfn_tuned", "rbfn_tuned_full", "slotine_li")
    assert ROBUST == sorted(f"{path}_{k}" for path in ("circle", "linear") for k in kinds)
    specs = {name: load_tune_spec(f"robust/{name}") for name in ROBUST}
    first = specs[ROBUST[0]]
    for name, spec in specs.items():
        ideal = load_tune_spec(name)
        assert spec.name == f"robust_{name}" and spec.base == ideal.base == name
        assert spec.parameters == ideal.parameters  # the equal-budget spaces
        assert (spec.objective, spec.constraints) == (ideal.objective, ideal.constraints)
        assert (spec.trials, spec.seed, spec.batch_size, spec.startup_trials) == (64, 0, 2, 10)
        assert (spec.profile, spec.duration_s, spec.metric_window_start_s) == (
            "hardware_observer", 3.0, 0.5)
        assert (spec.conditions, spec.aggregate, spec.held_out) == (
            first.conditions, first.aggregate, first.held_out), name
    assert len(first.conditions) == 5 and len(first.held_out) >= 12


def test_the_held_out_set_is_disjoint_from_the_conditions_and_harsher():
    """Recomputed here from the points' scenarios (not the loader's check): no held-out point
    has a condition's content, for a CTC and an adaptive base; and the set is harsher than
    the profile on rate, delay and encoder, off-nominal on model, friction and disturbance."""
    for name in ("circle_ctc", "linear_slotine_li"):
        setup = prepare(load_tune_spec(f"robust/{name}"))
        conditions = {content(c.base) for c in setup.conditions}
        assert len(conditions) == len(setup.conditions)
        leaks = [h.label for h in setup.held_out if content(h.base) in conditions]
        assert leaks == [], name
    profile = load_scenario("circle_ctc", profile="hardware")
    bases = [h.base for h in setup.held_out]
    nominal = profile.plant
    assert any(b.controller.sample_period_s > profile.controller.sample_period_s for b in bases)
    assert any(b.sensors.delay_samples >= 2 for b in bases)
    assert any(b.sensors.delay_samples >= 3 for b in bases)
    assert any(b.sensors.encoder_counts_per_rev[0] <= 2**12 for b in bases)
    assert {0.8, 1.1} <= {b.controller.nominal_com_scale for b in bases}
    friction = {b.plant.friction.coulomb_Nm / nominal.friction.coulomb_Nm for b in bases}
    assert {0.5, 2.0} <= {round(f, 12) for f in friction}
    assert any(b.plant.disturbance.magnitude_Nm[0] == 2 * nominal.disturbance.magnitude_Nm[0]
               for b in bases)
    assert any(b.plant.disturbance.start_time_s != nominal.disturbance.start_time_s
               for b in bases)
