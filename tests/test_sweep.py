"""Sweeps: spec expansion and validation, failures recorded, identical metrics in this process,
in 2 local workers and on a Dask LocalCluster, interrupt and resume without duplicates.

The runs are the circle cases shortened to 0.6 s (metric window [0.3 s, T]) so that a run
takes ~1-2 s; the disturbance, when a test needs it, starts at 0.1 s.
"""

import concurrent.futures as cf
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import require_module
from drake_rbfn import cli, load_scenario
from drake_rbfn.simulate import SimulationAbortedError, simulate
from drake_rbfn.studies.sweep import (
    RESULTS_FILE,
    TIMING_COLUMNS,
    Axis,
    ProgressBar,
    expand,
    field_type,
    load_sweep_spec,
    plot_sweep,
    sweep,
)

SHORT = """\
fixed:
  - {path: duration_s, value: 0.6}
  - {path: metric_window_start_s, value: 0.3}
"""
SMALL = (
    "name: small\nbases: [circle_ctc, circle_full]\n" + SHORT
    + "grid:\n  - path: controller.nominal_com_scale\n    values: [0.8, 1.1]\n"
)


def write_spec(tmp_path: Path, text: str, name: str = "spec.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def comparable(table) -> list[dict]:
    """Every column but the ones timing the machine, keyed by run."""
    return sorted(
        ({k: v for k, v in row.items() if k not in TIMING_COLUMNS} for row in table.rows),
        key=lambda row: row["run_id"],
    )


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def small_spec(tmp_path_factory) -> Path:
    return write_spec(tmp_path_factory.mktemp("spec"), SMALL)


@pytest.fixture(scope="module")
def reference(small_spec, tmp_path_factory):
    """The small sweep run in this process, written to a folder."""
    out = tmp_path_factory.mktemp("reference")
    return sweep(load_sweep_spec(small_spec), out_dir=out)


# ------------------------------------------------------------------------- spec and expansion
def test_expansion_crosses_bases_grid_zip_and_seeded_samples(tmp_path):
    spec = load_sweep_spec(write_spec(tmp_path, """\
bases: [circle_ctc, circle_full]
fixed:
  - {path: duration_s, value: 2}
grid:
  - path: plant.com_scale
    range: {start: 0.5, stop: 1.5, num: 3}
  - path: controller.rbfn.learning_rate_weights
    range: {start: 1.0e-3, stop: 1.0e-1, num: 3, spacing: log}
  - path: controller.rbfn.num_units
    values: [9, 25]
    zip_with:
      - {path: controller.rbfn.centre_grid, values: [[-1, 0, 1], [-1, -0.5, 0, 0.5, 1]]}
random:
  num: 2
  seed: 7
  parameters:
    - {path: plant.friction.coulomb_Nm, distribution: uniform, low: 0.0, high: 0.6}
    - {path: plant.disturbance.magnitude_Nm, distribution: normal, mean: 1, std: 0.1, size: 2}
    - {path: plant.kind, distribution: choice, values: [sap, reduced]}
"""))
    runs = expand(spec)
    assert len(runs) == 2 * 3 * 3 * 2 * 2  # samples x com x rates x units x bases
    assert len({r.run_id for r in runs}) == len(runs)
    assert [r.run_id for r in expand(spec)] == [r.run_id for r in runs]  # deterministic
    first = runs[0]
    assert first.base == "circle_ctc" and runs[1].base == "circle_full"  # bases fastest
    assert list(first.params) == [
        "plant.com_scale", "controller.rbfn.learning_rate_weights", "controller.rbfn.num_units",
        "controller.rbfn.centre_grid", "plant.friction.coulomb_Nm",
        "plant.disturbance.magnitude_Nm", "plant.kind",
    ]
    assert sorted({r.params["plant.com_scale"] for r in runs}) == [0.5, 1.0, 1.5]
    assert sorted({r.params["controller.rbfn.learning_rate_weights"] for r in runs}) == [
        1e-3, 1e-2, 1e-1]
    s = first.scenario()
    assert s.duration_s == 2.0  # fixed
    assert s.controller.rbfn.learning_rate_weights == [1e-3, 1e-3]  # a number fills the joints
    assert s.controller.rbfn.num_units == 9 and s.controller.rbfn.centre_grid == [-1, 0, 1]
    # seeded draws: the same per sample across the grid, different between samples
    frictions = {r.params["plant.friction.coulomb_Nm"] for r in runs}
    assert len(frictions) == 2 and all(0 <= f <= 0.6 for f in frictions)
    rng = np.random.default_rng(7)
    assert runs[0].params["plant.friction.coulomb_Nm"] == rng.uniform(0.0, 0.6)
    magnitude = runs[0].params["plant.disturbance.magnitude_Nm"]
    assert len(magnitude) == 2 and magnitude == rng.normal(1, 0.1, 2).tolist()
    assert s.plant.disturbance.magnitude_Nm == magnitude


def test_identical_runs_appear_once_and_run_ids_follow_the_scenario(tmp_path):
    spec = load_sweep_spec(write_spec(tmp_path, SHORT + """\
grid:
  - path: plant.com_scale
    values: [1.0, 1, 0.9]
"""))
    runs = expand(spec)
    assert [r.params["plant.com_scale"] for r in runs] == [1.0, 0.9]
    spec.divergence.max_ee_error_m = 0.1  # the bound is part of a run's identity
    assert {r.run_id for r in expand(spec)}.isdisjoint(r.run_id for r in runs)


@pytest.mark.parametrize(
    "grid, message",
    [
        ("[{path: plant.com_scal, values: [1.0]}]", "plant has no field 'com_scal'"),
        ("[{path: plant.friction, values: [1.0]}]", "is a group of fields"),
        ("[{path: plant.com_scale.x, values: [1.0]}]", "plant.com_scale is a value"),
        ("[{path: plant.com_scale, values: [fast]}]", "plant.com_scale = 'fast': expected float"),
        ("[{path: plant.com_scale, values: [-1.0]}]", "plant.com_scale = -1.0: expected finite"),
        ("[{path: controller.kind, values: [pid]}]", "controller.kind = 'pid'"),
        ("[{path: controller.rbfn.num_units, values: [2.5]}]", "num_units = 2.5: expected int"),
        ("[{path: plant.disturbance.magnitude_Nm, values: [[1, 2, 3]]}]",
         "magnitude_Nm = [1.0, 2.0, 3.0]: expected two finite numbers"),
        ("[{path: plant.com_scale, values: [1.0]}, {path: plant.com_scale, values: [2.0]}]",
         "'plant.com_scale' is set more than once"),
        ("[{path: duration_s, values: [1.0]}]", "'duration_s' is set more than once"),
        ("[{path: plant.com_scale, values: [1, 2],"
         " zip_with: [{path: plant.time_step_s, values: [1]}]}]", "zip_with needs as many values"),
        ("[{path: plant.com_scale, range: {start: 0, stop: 1, num: 3, spacing: log}}]",
         "a log range needs start and stop > 0"),
        ("[{path: plant.com_scale}]", "no values"),
        ("[{path: plant.com_scale, value: [1.0]}]", "grid[0].value is not a key of grid[0] "
         "(expected path, values, range, relative, zip_with)"),
        ("[{path: plant.com_scale, values: [1.0]}]\nplot: {y: ee_rms}",
         "plot.y = 'ee_rms': expected a column of the results"),
    ],
)
def test_bad_specs_are_one_line_errors_naming_the_field(tmp_path, grid, message):
    path = write_spec(tmp_path, SHORT + f"grid: {grid}\n")
    with pytest.raises(ValueError, match=None) as error:
        load_sweep_spec(path)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_field_types_reach_into_the_simulator_config():
    assert field_type("simulator.integration_scheme") is str
    assert field_type("simulator.accuracy") is float
    assert field_type("controller.rbfn.bias_unit") is bool
    with pytest.raises(ValueError, match="cannot be swept"):
        field_type("controller.rbfn.initial_centres")


def test_ready_sweeps_load(tmp_path):
    mismatch = expand(load_sweep_spec("mismatch"))
    assert len(mismatch) == 33
    assert {r.base for r in mismatch} == {"circle_ctc", "circle_weights", "circle_full"}
    assert mismatch[0].params == {"controller.nominal_com_scale": 0.5}
    assert len(expand(load_sweep_spec("disturbance"))) == 36
    with pytest.raises(ValueError, match="mismatch, disturbance|disturbance, mismatch"):
        load_sweep_spec("no_such_sweep")


# ----------------------------------------------------------------------------------- runs
def test_simulate_abort_hook_stops_early_and_chunks_do_not_change_sap_results():
    s = load_scenario("circle_ctc")
    s.duration_s = 0.3
    s.metric_window_start_s = 0.1
    times = []

    def stop_late(context):
        times.append(context.get_time())
        return "enough" if context.get_time() >= 0.2 - 1e-12 else None

    with pytest.raises(SimulationAbortedError, match="enough") as error:
        simulate(s, abort_if=stop_late, check_period_s=0.1)
    assert error.value.time_s == pytest.approx(0.2, abs=1e-9)
    np.testing.assert_allclose(times, [0.1, 0.2], atol=1e-12)
    plain = simulate(s).metrics
    chunked = simulate(s, abort_if=lambda context: None, check_period_s=0.05).metrics
    for key in ("ee_rms_error_m", "peak_torque_Nm", "max_loop_closure_error_m"):
        assert chunked[key] == plain[key]  # bit for bit on the SAP plant


def test_failing_runs_are_recorded_and_the_others_complete(tmp_path):
    spec = load_sweep_spec(write_spec(tmp_path, SHORT + """\
  - {path: plant.disturbance.start_time_s, value: 0.1}
bases: [circle_full]
grid:
  - path: plant.disturbance.magnitude_Nm
    values: [1.0, 300.0]
  - path: trajectory.radius_m
    values: [0.05, 0.3]
"""))
    table = sweep(spec, out_dir=tmp_path / "out")
    assert len(table) == table.total == 4
    by = {(r["plant.disturbance.magnitude_Nm"], r["trajectory.radius_m"]): r for r in table.rows}
    ok = by[(1.0, 0.05)]
    assert ok["status"] == "ok" and ok["error"] == "" and ok["t_reached_s"] == 0.6
    assert 1e-4 < ok["ee_rms_error_norm_m"] < 1e-2
    assert ok["ee_rms_error_norm_m"] == pytest.approx(
        np.hypot(ok["ee_rms_error_m.x"], ok["ee_rms_error_m.y"]), rel=1e-15)
    assert len(ok["peak_torque_Nm"]) == 2
    # 300 N m from 0.1 s throws the arm off the path: stopped at the first check past 5 cm
    diverged = by[(300.0, 0.05)]
    assert diverged["status"] == "diverged"
    assert "end-effector error" in diverged["error"] and "> max_ee_error_m = 0.05 m" in (
        diverged["error"])
    assert 0.1 < diverged["t_reached_s"] < 0.6 and diverged["ee_rms_error_m.x"] is None
    for magnitude in (1.0, 300.0):  # a circle of 0.3 m leaves the workspace: not built
        failed = by[(magnitude, 0.3)]
        assert failed["status"] == "failed" and failed["t_reached_s"] is None
        assert failed["error"].startswith("ValueError: path leaves the workspace at t = 0 s")
    log = (tmp_path / "out" / "failures.log").read_text()
    assert log.count("=== run ") == 3 and "Traceback" in log
    # a re-run records nothing new; --retry-failed runs the three again, rows replaced
    assert len(read_csv(tmp_path / "out" / RESULTS_FILE)) == 4
    again = sweep(spec, out_dir=tmp_path / "out", retry_failed=True)
    assert comparable(again) == comparable(table)
    assert len(read_csv(tmp_path / "out" / RESULTS_FILE)) == 4


def test_two_local_workers_give_identical_metrics(reference, small_spec, tmp_path):
    assert len(reference) == 4 and reference.counts()["ok"] == 4
    with cf.ProcessPoolExecutor(max_workers=2) as pool:
        table = sweep(load_sweep_spec(small_spec), executor=pool, out_dir=tmp_path)
    assert comparable(table) == comparable(reference)
    # the workers= shortcut builds its own pool (in memory: no folder)
    assert comparable(sweep(load_sweep_spec(small_spec), workers=2)) == comparable(reference)


def test_dask_local_cluster_gives_identical_metrics(reference, small_spec, tmp_path):
    distributed = require_module("distributed", hint="pip install '.[dask]'; .ci/run does")
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address=":0", silence_logs=40,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        table = sweep(load_sweep_spec(small_spec), executor=client.get_executor(),
                      out_dir=tmp_path / "api")
        assert comparable(table) == comparable(reference)
        # the command line on the same cluster: resumes the API's folder (nothing to run)
        # and fills a new one
        for out in ("api", "cli"):
            args = ["sweep", str(small_spec), "--out", str(tmp_path / out), "--no-plot",
                    "--scheduler", cluster.scheduler_address]
            assert cli.main(args) == 0
        rows = read_csv(tmp_path / "cli" / RESULTS_FILE)
        assert sorted(r["run_id"] for r in rows) == [r["run_id"] for r in comparable(reference)]


class InterruptingExecutor(cf.Executor):
    """Runs each call when submitted; Ctrl-C (KeyboardInterrupt) after ``limit`` calls."""

    def __init__(self, limit: int):
        self.limit = limit
        self.calls = 0

    def submit(self, fn, /, *args, **kwargs):
        if self.calls == self.limit:
            raise KeyboardInterrupt
        self.calls += 1
        future = cf.Future()
        future.set_result(fn(*args, **kwargs))
        return future


def test_interrupt_and_resume_complete_without_duplicates(reference, small_spec, tmp_path):
    spec = load_sweep_spec(small_spec)
    with pytest.raises(KeyboardInterrupt):
        sweep(spec, executor=InterruptingExecutor(2), out_dir=tmp_path, max_in_flight=1)
    assert len(read_csv(tmp_path / RESULTS_FILE)) == 2  # written as they finished
    table = sweep(spec, out_dir=tmp_path)  # the same command again: the other two run
    ids = [r["run_id"] for r in read_csv(tmp_path / RESULTS_FILE)]
    assert len(ids) == len(set(ids)) == 4
    assert comparable(table) == comparable(reference)
    # a crash in the middle of a line: that run is done again, the rest is kept
    path = tmp_path / RESULTS_FILE
    text = path.read_text()
    lines = text.splitlines(keepends=True)
    path.write_text("".join(lines[:-1]) + lines[-1][:40])
    table = sweep(spec, out_dir=tmp_path)
    rows = read_csv(path)
    assert sorted(r["run_id"] for r in rows) == sorted(ids)
    assert comparable(table) == comparable(reference)


def default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_on_the_command_line_then_resume(reference, small_spec, tmp_path):
    """A real SIGINT to `drake-rbfn sweep --workers 2`, then the same command again."""
    spec = small_spec.read_text().replace("value: 0.6", "value: 1.2")
    spec_path = write_spec(tmp_path, spec)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "drake_rbfn.cli", "sweep", str(spec_path), "--out",
               str(out), "--workers", "2", "--no-plot"]
    # (a child of a non-interactive shell may inherit SIGINT ignored: restore the default)
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, preexec_fn=default_sigint)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None:
        if (out / RESULTS_FILE).exists() and len(read_csv(out / RESULTS_FILE)) >= 1:
            break
        time.sleep(0.05)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    done = len(read_csv(out / RESULTS_FILE))
    assert process.returncode == 130, stderr
    assert "interrupted" in stderr and "run the same command again" in stderr
    assert 1 <= done < 4
    rerun = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert f"{done} already done" in rerun.stdout
    ids = [r["run_id"] for r in read_csv(out / RESULTS_FILE)]
    assert len(ids) == len(set(ids)) == 4
    assert all(r["status"] == "ok" for r in read_csv(out / RESULTS_FILE))


class FlakyExecutor(cf.Executor):
    """Runs each call when submitted, but the second call's future fails as a lost worker's."""

    def __init__(self):
        self.calls = 0

    def submit(self, fn, /, *args, **kwargs):
        self.calls += 1
        future = cf.Future()
        if self.calls == 2:
            future.set_exception(RuntimeError("worker died"))
        else:
            future.set_result(fn(*args, **kwargs))
        return future


def test_a_lost_worker_leaves_its_run_for_the_next_sweep(tmp_path):
    # circles too large to build: each run fails at once, which is all this test needs
    spec = load_sweep_spec(write_spec(tmp_path, SHORT + """\
grid:
  - path: trajectory.radius_m
    values: [0.3, 0.31, 0.32]
"""))
    runs = expand(spec)
    table = sweep(spec, executor=FlakyExecutor(), out_dir=tmp_path / "out")
    assert table.lost == [(runs[1].run_id, "RuntimeError: worker died")]
    assert [r["run_id"] for r in table.rows] == [runs[0].run_id, runs[2].run_id]
    assert all(r["status"] == "failed" for r in table.rows)  # the runs' own outcome
    again = sweep(spec, out_dir=tmp_path / "out")
    assert again.lost == [] and [r["run_id"] for r in again.rows] == [r.run_id for r in runs]
    assert len(read_csv(tmp_path / "out" / RESULTS_FILE)) == 3


def test_a_second_sweep_into_the_same_folder_is_refused(small_spec, tmp_path):
    from drake_rbfn.studies.sweep import ResultsFile

    spec = load_sweep_spec(small_spec)
    holder = ResultsFile(tmp_path / RESULTS_FILE, ["run_id", "status"])
    try:
        with pytest.raises(ValueError, match="another sweep is writing"):
            sweep(spec, out_dir=tmp_path)
    finally:
        holder.close()


# ---------------------------------------------------------------------- plot and progress
def test_summary_plot_and_progress_line(reference, tmp_path):
    path = tmp_path / "summary.png"
    fig = plot_sweep(reference, path)
    assert path.stat().st_size > 10_000
    ax = fig.axes[0]
    assert ax.get_xlabel() == "controller.nominal_com_scale"
    assert ax.get_ylabel() == "ee_rms_error_norm_m [mm]"
    assert sorted(t.get_text() for t in ax.get_legend().get_texts()) == [
        "circle_ctc", "circle_full"]
    import io

    stream = io.StringIO()
    bar = ProgressBar(4, done_before=2, stream=stream, label="small")
    bar.update("ok")
    bar.update("failed")
    lines = stream.getvalue().splitlines()
    # not a terminal: a line per update, no carriage returns or escapes
    assert len(lines) == 2 and "\r" not in stream.getvalue() and "\x1b" not in stream.getvalue()
    assert lines[0].startswith("small:  25%|##5") and " 1/4 [" in lines[0]
    assert lines[1].startswith("small:  50%|#####") and " 2/4 [" in lines[1]
    assert lines[1].endswith("ok 1 diverged 0 stalled 0 failed 1, 2 done before]")

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    terminal = Terminal()
    bar = ProgressBar(2, stream=terminal, label="small")
    bar.update()
    bar.update("diverged")
    bar.close()
    # a terminal: one line redrawn in place (carriage returns), ended by a newline
    text = terminal.getvalue()
    assert text.count("\n") == 1 and text.endswith("\n") and text.count("\r") >= 2
    assert "1/2 [" in text.split("\r")[-1] and "ok 0 diverged 1 stalled 0 failed 0]" in text


def test_cli_sweep_reports_progress_on_stderr(tmp_path, capsys):
    spec = write_spec(tmp_path, "name: two\nbases: [circle_ctc]\n" + SHORT + """\
grid:
  - {path: controller.nominal_com_scale, values: [0.8, 1.1]}
""")
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--workers", "1",
                     "--no-plot"]) == 0
    captured = capsys.readouterr()
    progress = captured.err.splitlines()
    assert [line.split("|")[0] for line in progress] == ["two:   0%", "two:  50%", "two: 100%"]
    assert " 2/2 [" in progress[-1] and "run" in progress[-1].split(" 2/2 [")[1]  # time, rate
    assert progress[-1].endswith(", ok 2 diverged 0 stalled 0 failed 0]")
    assert "%|" not in captured.out  # the progress is on stderr only


def test_cli_dry_run_and_bad_spec(small_spec, tmp_path, capsys):
    assert cli.main(["sweep", str(small_spec), "--out", str(tmp_path), "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "sweep small: 4 runs (validated)" and len(lines) == 5
    assert json.loads(lines[1].split("  ", 3)[-1]) == {"controller.nominal_com_scale": 0.8}
    bad = write_spec(tmp_path, "grid: [{path: plant.mass, values: [1]}]\n", "bad.yaml")
    assert cli.main(["sweep", str(bad), "--out", str(tmp_path)]) == 2
    assert "plant has no field 'mass'" in capsys.readouterr().err
    assert not os.path.exists(tmp_path / RESULTS_FILE)


# ---------------------------------------------------------------------- one at a time
ALONE = """\
one_at_a_time:
  - {path: controller.nominal_com_scale, values: [0.8, 0.9, 1.1]}
  - {path: plant.friction.coulomb_Nm, values: [0.0, 0.3]}
"""


def test_one_at_a_time_varies_each_axis_alone_with_the_nominal_once(tmp_path):
    spec = load_sweep_spec(write_spec(tmp_path, "bases: [circle_ctc, circle_full]\n" + SHORT
                                      + ALONE))
    runs = expand(spec)
    # per base: 3 + 2 points, the nominal (0.9, 0.3: the bases' own values) in both axes once
    assert len(runs) == 2 * (3 + 2 - 1) and len({r.run_id for r in runs}) == len(runs)
    assert [r.run_id for r in expand(spec)] == [r.run_id for r in runs]
    com, coulomb = "controller.nominal_com_scale", "plant.friction.coulomb_Nm"
    assert [(r.base, r.params[com], r.params[coulomb], r.axes) for r in runs] == [
        ("circle_ctc", 0.8, 0.3, (com,)), ("circle_full", 0.8, 0.3, (com,)),
        ("circle_ctc", 0.9, 0.3, (com, coulomb)), ("circle_full", 0.9, 0.3, (com, coulomb)),
        ("circle_ctc", 1.1, 0.3, (com,)), ("circle_full", 1.1, 0.3, (com,)),
        ("circle_ctc", 0.9, 0.0, (coulomb,)), ("circle_full", 0.9, 0.0, (coulomb,)),
    ]
    for r in runs:  # a field at the base's value is no setting
        s = r.scenario()
        assert (s.controller.nominal_com_scale, s.plant.friction.coulomb_Nm) == (
            r.params[com], r.params[coulomb])
        assert set(r.settings) - {"duration_s", "metric_window_start_s"} == {
            p for p, base_value in ((com, 0.9), (coulomb, 0.3)) if r.params[p] != base_value}
    # crossed with a grid axis: every grid point gets every one-at-a-time point
    crossed = load_sweep_spec(write_spec(tmp_path, "bases: [circle_ctc, circle_full]\n" + SHORT
                                         + ALONE + "grid: [{path: plant.com_scale, "
                                         "values: [1.0, 1.1]}]\n", "crossed.yaml"))
    runs = expand(crossed)
    assert len(runs) == 2 * 2 * 4
    assert [r.params["plant.com_scale"] for r in runs[:8]] == [1.0] * 8  # the grid outside


def test_one_at_a_time_ids_stay_when_values_or_axes_are_added(tmp_path):
    spec = load_sweep_spec(write_spec(tmp_path, "bases: [circle_ctc]\n" + SHORT + ALONE))
    before = {r.run_id: r for r in expand(spec)}
    spec.one_at_a_time[0].values.append(1.3)
    spec.one_at_a_time.append(Axis(path="plant.disturbance.magnitude_Nm", values=[0.0, 1.0]))
    after = {r.run_id: r for r in expand(spec)}
    assert len(after) == len(before) + 2 and set(before) < set(after)
    (nominal,) = [r for r in after.values() if len(r.axes) == 3]
    assert nominal.run_id in before and len(before[nominal.run_id].axes) == 2
    # the base's per-joint list [1, 1] is recorded as the number a spec gives for it
    assert nominal.params["plant.disturbance.magnitude_Nm"] == 1.0


def test_relative_values_multiply_each_bases_own_value(tmp_path):
    spec = load_sweep_spec(write_spec(tmp_path, """\
bases: [circle_ctc, linear_ctc]
one_at_a_time:
  - path: trajectory.speed_factor
    values: [0.5, 1.0, 2.0]
    zip_with:
      - {path: duration_s, values: [2.0, 1.0, 0.5], relative: true}
  - {path: controller.Kp, values: [0.5, [1.0, 2.0]], relative: true}
"""))
    runs = expand(spec)
    assert len(runs) == 2 * (3 + 2)
    durations = {(r.base, r.params["trajectory.speed_factor"]): r.scenario().duration_s
                 for r in runs}
    assert durations == {("circle_ctc", 0.5): 20.0, ("circle_ctc", 1.0): 10.0,
                         ("circle_ctc", 2.0): 5.0, ("linear_ctc", 0.5): 16.0,
                         ("linear_ctc", 1.0): 8.0, ("linear_ctc", 2.0): 4.0}
    assert all(r.params["duration_s"] == durations[r.base, r.params["trajectory.speed_factor"]]
               for r in runs)  # the table records the product
    gains = [(r.base, r.params["controller.Kp"], r.scenario().controller.Kp) for r in runs
             if r.axes == ("controller.Kp",)]
    assert gains == [("circle_ctc", 3500.0, [3500.0, 3500.0]),
                     ("linear_ctc", 3000.0, [3000.0, 3000.0]),
                     ("circle_ctc", [7000.0, 14000.0], [7000.0, 14000.0]),
                     ("linear_ctc", [6000.0, 12000.0], [6000.0, 12000.0])]


@pytest.mark.parametrize(
    "alone, message",
    [
        ("[{path: controller.kind, values: [ctc], relative: true}]",
         "controller.kind: relative values need a numeric field"),
        ("[{path: controller.Kp, values: [[1, 2, 3]], relative: true}]",
         "a relative list needs 2 factors"),
        ("[{path: plant.com_scale, values: [-1.0], relative: true}]",
         "plant.com_scale = -1.0: expected finite"),
        ("[{path: plant.com_scale}]", "one_at_a_time plant.com_scale: no values"),
        ("[{path: plant.com_scale, values: [1, 2], zip_with: [{path: plant.time_step_s, "
         "values: [1]}]}]", "one_at_a_time plant.com_scale: zip_with needs as many values"),
        ("[{path: duration_s, values: [1.0]}]", "'duration_s' is set more than once"),
        ("[{path: plant.com_scale, values: [1.0]}]\n"
         "grid: [{path: plant.com_scale, values: [2.0]}]", "'plant.com_scale' is set more"),
    ],
)
def test_bad_one_at_a_time_specs_are_one_line_errors(tmp_path, alone, message):
    path = write_spec(tmp_path, SHORT + f"one_at_a_time: {alone}\n")
    with pytest.raises(ValueError) as error:
        load_sweep_spec(path)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_one_at_a_time_sweep_resumes_when_extended(tmp_path):
    text = "name: alone\nbases: [circle_ctc]\n" + SHORT + ALONE
    messages = []
    first = sweep(load_sweep_spec(write_spec(tmp_path, text)), out_dir=tmp_path / "out",
                  log=messages.append)
    assert first.counts()["ok"] == 4 and len(first.axes) == 4
    extended = load_sweep_spec(write_spec(tmp_path, text.replace("0.9, 1.1]", "0.9, 1.1, 1.3]"),
                                          "extended.yaml"))
    second = sweep(extended, out_dir=tmp_path / "out", log=messages.append)
    assert messages[-1] == "sweep alone: 5 runs, 4 already done, 1 to run"
    ids = [row["run_id"] for row in read_csv(tmp_path / "out" / RESULTS_FILE)]
    assert len(ids) == len(set(ids)) == 5
    assert all(row in comparable(second) for row in comparable(first))  # kept as they were
