"""simulate.run's stall guard: a stiff closed loop stops with one line naming t and the step,
a healthy run is untouched bit for bit, a sweep records the stall, the CLI prints it.

The stiff loop is circle_rbfn_tuned with its gradient law's weight update sign-flipped
(``dW = +G_W (Psi r + kappa_W |r| W)``): the weights then grow with the error instead of
cancelling it, the RBFN bank's state turns stiff and the error-controlled integrator's steps
shrink from the plant's 1 ms to ~1e-5 s within 0.03 s of simulated time and ~1e-9 s later,
without any state becoming large (measured: at t = 0.027 s, a mean step of 7.7e-6 s over the
first 2 s of wall time, 5e-8 s over the next 2 s). Under the default guard the adaptive-bounds
study's case stops after ~7.5 s of wall time (grace 5 s + one 2 s window; measured once, not
kept as a test); here a tight guard stops it within a couple of seconds.
"""

import importlib
import io
import math
import pickle
import re
import time

import numpy as np
import pytest

from drake_rbfn import cli, load_scenario
from drake_rbfn.diagram import build_diagram
from drake_rbfn.simulate import (
    SimulationDivergedError,
    SimulationStalledError,
    StallGuard,
    run,
    simulate,
)
from drake_rbfn.studies.sweep import ProgressBar, SweepSpec, sweep
from drake_rbfn.studies.sweep.spec import Setting
from drake_rbfn.systems.rbfn_bank import RbfnBank

# the module (the package's attribute of that name is the function simulate)
simulate_module = importlib.import_module("drake_rbfn.simulate")

# A guard that fires in seconds: judged from the start, over windows of 0.5 s of wall time.
# Healthy runs here take the SAP plant's 1 ms steps at 1-5 wall s per simulated s (loaded
# machine), so 1e-5 s and 50 leave a factor of 100 and 10; the stiff run crosses 1e-5 s
# within ~1 s of wall time and reaches 76 wall s per simulated s in its first 2 s.
TIGHT = StallGuard(max_wall_s_per_sim_s=50.0, min_step_s=1e-5, grace_wall_s=0.0,
                   window_wall_s=0.5, check_every=10)
STALL_LINE = re.compile(
    r"stalled at t = (?P<t>\S+) s: mean integrator step (?P<mean>\S+) s over the last \S+ s of "
    r"wall time \(last step (?P<last>\S+) s\), \S+ wall s per simulated s "
    r"\((< min_step_s = 1e-05 s|> max_wall_s_per_sim_s = 50)\); likely a stiff closed loop: "
    r"a wrong sign in an adaptation law, gains far above the mechanism's inertia scale, or an "
    r"integrator accuracy too tight"
)


@pytest.fixture
def flipped_weight_law(monkeypatch):
    """Every RbfnBank built in the test gets the gradient law's weight rate sign-flipped."""
    init = RbfnBank.__init__

    def flipped(self, *args, **kwargs):
        init(self, *args, **kwargs)
        # -G_W per weight, the factor of (Psi r + ...): flipped in place, since the compiled
        # law holds the block's arrays
        self._neg_g1_w *= -1.0

    monkeypatch.setattr(RbfnBank, "__init__", flipped)


def circle(duration_s: float, name: str = "circle_rbfn_tuned"):
    s = load_scenario(name)
    s.plant.kind = "sap"
    s.duration_s = duration_s
    s.metric_window_start_s = duration_s / 2
    return s


def test_guard_settings_are_checked():
    for kwargs, message in [
        ({"min_step_s": -1.0}, "StallGuard min_step_s = -1.0: expected a value >= 0"),
        ({"max_wall_s_per_sim_s": float("nan")},
         "StallGuard max_wall_s_per_sim_s = nan: expected a value >= 0"),
        ({"check_every": 0}, "StallGuard check_every = 0: expected an integer >= 1"),
        ({"check_every": 2.5}, "StallGuard check_every = 2.5: expected an integer >= 1"),
    ]:
        with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
            StallGuard(**kwargs)


@pytest.mark.timeout(120)  # ~1.5 s expected; a guard that never fires: hours, stop at 2 min
def test_a_stiff_loop_stops_in_seconds_naming_t_and_the_step(flipped_weight_law):
    handles = build_diagram(circle(3.0))
    start = time.perf_counter()
    with pytest.raises(SimulationStalledError) as info:
        run(handles, stall=TIGHT)
    wall = time.perf_counter() - start
    error = info.value
    assert not isinstance(error, SimulationDivergedError)
    # the first window closes after 0.5 s of wall time; the mean step crosses 1e-5 s before
    # 2 s (measured 1.2 s here, idle). 30 s: a machine 10x slower still passes, a guard that
    # never fires (the run's 3 s would take hours) does not.
    assert wall < 30.0, wall
    text = str(error)
    match = STALL_LINE.fullmatch(text)
    assert match, text
    assert float(match["t"]) == pytest.approx(error.time_s, rel=1e-8)
    assert float(match["mean"]) == pytest.approx(error.mean_step_s, rel=1e-2)  # 3 digits
    # stalled long before the plant's 3 s: the steps collapse by t = 0.03 s (measured 0.027)
    assert 0.0 < error.time_s < 0.05
    assert error.mean_step_s < TIGHT.min_step_s or error.wall_s_per_sim_s > 50.0
    # the last step too is far below the plant's 1 ms (a healthy step)
    assert 0.0 < error.last_step_s < 1e-4
    again = pickle.loads(pickle.dumps(error))  # from worker processes
    assert type(again) is SimulationStalledError and str(again) == text
    assert (again.time_s, again.mean_step_s, again.last_step_s) == (
        error.time_s, error.mean_step_s, error.last_step_s)


def test_a_healthy_run_is_untouched_bit_for_bit():
    s = circle(1.0)  # 1-2 s of wall time: the tight guard judges at least one window
    plain = run(build_diagram(s), stall=None)
    guarded = run(build_diagram(s), stall=TIGHT)
    for name in ("t", "q", "v", "q_d", "p", "tau", "loop_closure_error_m", "rbfn_t",
                 "rbfn_parameters"):
        assert np.array_equal(getattr(guarded, name), getattr(plain, name)), name
    for name, value in plain.tau_parts.items():
        assert np.array_equal(guarded.tau_parts[name], value), name
    assert guarded.stats == plain.stats
    assert {k: v for k, v in guarded.metrics.items() if k != "wall_time_s"} == {
        k: v for k, v in plain.metrics.items() if k != "wall_time_s"}
    # the same windows do judge this run: a limit it crosses stops it, each limit alone (its
    # 1 ms steps are below 1 s; it takes more than 0.01 wall s per simulated s, ~1 idle)
    for limits, crossed in [({"min_step_s": 1.0, "max_wall_s_per_sim_s": math.inf},
                             "< min_step_s = 1 s"),
                            ({"min_step_s": 0.0, "max_wall_s_per_sim_s": 0.01},
                             "> max_wall_s_per_sim_s = 0.01")]:
        guard = StallGuard(grace_wall_s=0.0, window_wall_s=0.5, check_every=10, **limits)
        with pytest.raises(SimulationStalledError, match=re.escape(crossed)):
            run(build_diagram(s), stall=guard)


def test_a_paced_run_is_not_a_stall():
    # target_realtime_rate 0.25: 4 wall s per simulated s by design, over the guard's 2; the
    # rate limit becomes 10 / 0.25 = 40 (and the 1 ms steps stay above 1e-5 s)
    s = circle(0.5)
    s.simulator.target_realtime_rate = 0.25
    guard = StallGuard(max_wall_s_per_sim_s=2.0, min_step_s=1e-5, grace_wall_s=0.0,
                       window_wall_s=0.5, check_every=10)
    result = run(build_diagram(s), stall=guard)
    assert result.t[-1] == pytest.approx(0.5, abs=1e-12)
    assert result.metrics["wall_time_s"] > 1.5  # it was paced (2 s of wall time)


def test_a_sweep_records_the_stall_and_completes_its_other_runs(flipped_weight_law,
                                                                 monkeypatch, tmp_path):
    # the sweep's runs under the tight guard (run_one looks run up when it runs)
    monkeypatch.setattr(simulate_module, "run",
                        lambda handles, **kwargs: run(handles, **{**kwargs, "stall": TIGHT}))
    spec = SweepSpec(name="stall", bases=["circle_ctc", "circle_rbfn_tuned"],
                     fixed=[Setting("duration_s", 0.6), Setting("metric_window_start_s", 0.3)])
    stream = io.StringIO()
    table = sweep(spec, out_dir=tmp_path, progress=ProgressBar(2, stream=stream, label="stall"))
    assert table.counts() == {"ok": 1, "diverged": 0, "stalled": 1, "failed": 0}
    by = {row["base"]: row for row in table.rows}
    ok = by["circle_ctc"]  # no RBFN bank: the flipped law does not touch it
    assert ok["status"] == "ok" and ok["t_reached_s"] == 0.6 and ok["error"] == ""
    stalled = by["circle_rbfn_tuned"]
    assert stalled["status"] == "stalled" and STALL_LINE.fullmatch(stalled["error"])
    assert 0.0 < stalled["t_reached_s"] < 0.05 and stalled["ee_rms_error_norm_m"] is None
    assert stream.getvalue().splitlines()[-1].endswith("ok 1 diverged 0 stalled 1 failed 0]")
    assert "=== run " in (tmp_path / "failures.log").read_text()
    assert "stalled at t = " in (tmp_path / "failures.log").read_text()


def test_cli_prints_the_stall_in_one_line_and_exits_1(flipped_weight_law, monkeypatch,
                                                      tmp_path, capsys):
    # the command's simulate() under the tight guard (the command looks it up when it runs)
    monkeypatch.setattr(simulate_module, "simulate",
                        lambda scenario, **kwargs: simulate(scenario, stall=TIGHT, **kwargs))
    assert cli.main(["simulate", "circle_rbfn_tuned", "--duration", "3",
                     "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("drake-rbfn: error: stalled at t = "), err
    assert STALL_LINE.fullmatch(err[0].removeprefix("drake-rbfn: error: "))
    assert not list(tmp_path.iterdir())  # nothing written for a run that did not finish
