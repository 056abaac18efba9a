"""The robot and the controller on the wire, in one process over ``memq://``, a sample at a
time (the robot on its sample clock, the messages delivered between samples).

The wire is the in-process sampled loop with one sample of delay, bit for bit; its log
replays bit for bit; and each fault is seen and said: the controller gone (the watchdog),
the robot gone (the controller stops in one line, its log intact), a burst of dropped
statuses (counted, the last command held), a malformed message (one line, ignored).
"""

from __future__ import annotations

import lcm
import numpy as np
import pytest

from drake_rbfn import cli
from drake_rbfn.scenario import load_scenario
from drake_rbfn.simulate import simulate
from drake_rbfn.studies.wire import reference_scenario
from drake_rbfn.wire.control import WireController, run_controller
from drake_rbfn.wire.lcmtypes import lcmt_rbfn_status
from drake_rbfn.wire.messages import COMMAND_CHANNEL, STATUS_CHANNEL, encode_command
from drake_rbfn.wire.realtime import pump
from drake_rbfn.wire.replay import replay
from drake_rbfn.wire.robot import Robot

T = 1e-3  # s, the controller's period
DURATION_S = 0.1  # s: 100 samples


def scenario(name: str):
    """``name`` at 1 kHz for DURATION_S; ``NAME+PROFILE`` applies a profile."""
    name, _, profile = name.partition("+")
    s = load_scenario(name, profile=profile or None)
    s.controller.sample_period_s = T
    s.duration_s, s.metric_window_start_s = DURATION_S, DURATION_S / 2
    return s


class Tap:
    """One side's view of the wire: ``drop(channel, data)`` messages it publishes are lost on
    the way, and once ``alive`` is False it neither hears nor says anything (a dead process)."""

    def __init__(self, lc, drop=None):
        self.lc, self.drop, self.alive = lc, drop or (lambda channel, data: False), True

    def subscribe(self, channel, handler):
        self.lc.subscribe(channel, lambda c, d: handler(c, d) if self.alive else None)

    def publish(self, channel, data):
        if self.alive and not self.drop(channel, data):
            self.lc.publish(channel, data)

    def fileno(self):
        return self.lc.fileno()

    def handle(self):
        self.lc.handle()


def status_sequence(channel, data) -> int | None:
    """The sequence number of a status message (None for another channel)."""
    return lcmt_rbfn_status.decode(data).sequence if channel == STATUS_CHANNEL else None


def lockstep(s, *, robot_drop=None, log=None, before_sample=None):
    """Robot and controller of ``s`` on one memq:// wire, one sample at a time; every
    message is delivered before the next sample. ``before_sample(k, lc, controller_wire)``
    runs before sample k. Returns (robot, controller, lines, lc, controller_wire)."""
    lc = lcm.LCM("memq://")
    lines = []
    robot = Robot(s, Tap(lc, robot_drop), clock=None, say=lines.append)
    wire = Tap(lc)
    # the controller's clock stands still: in lock step its deadlines mean nothing
    controller = WireController(s, wire, log=log, say=lines.append, clock=lambda: 0.0)
    robot.start()
    pump(lc)
    while not robot.done:
        if before_sample is not None:
            before_sample(robot.k, lc, wire)
        robot.sample()
        pump(lc)
    robot.finish()
    return robot, controller, lines, lc, wire


@pytest.fixture(scope="module")
def in_process():
    """name -> the in-process sampled loop with one more sample of delay (its reference)."""
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = simulate(reference_scenario(scenario(name)))
        return cache[name]

    return get


# ------------------------------------------------------------------ the loop on the wire
@pytest.mark.parametrize("name", ["circle_full", "circle_slotine_li",
                                  "circle_ctc+hardware"])
def test_the_wire_is_the_in_process_loop_with_one_sample_of_delay(name, in_process):
    """Each command answers its own status, the controller steps once a status at the
    status's sample time, the robot applies it at that sample: the robot's ground truth and
    torques are the in-process loop's with ``sensors.delay_samples + 1``, bit for bit (also
    under the hardware profile: encoders, differenced velocity, its own sample of delay, the
    SAP plant at a quarter period, current loops)."""
    robot, controller, lines, _, _ = lockstep(scenario(name))
    reference = in_process(name)
    series = robot.result()["series"]
    np.testing.assert_array_equal(series["t"], reference.t)
    np.testing.assert_array_equal(series["q"], reference.q)
    np.testing.assert_array_equal(series["v"], reference.v)
    np.testing.assert_array_equal(series["tau"], reference.tau)
    np.testing.assert_array_equal(series["tau_applied"], reference.tau_applied)
    n = robot.num_samples
    assert robot.counts.fresh == robot.counts.samples == n
    np.testing.assert_array_equal(series["command"], np.arange(n + 1))
    # one step a status: statuses 0..n, each stepped once, at its own sample time
    assert controller.summary()["steps"] == n + 1 == robot.newest_status + 1
    assert controller.stepper.context.get_time() == n * T
    assert lines == []
    metrics = robot.result()["metrics"]
    assert metrics["ee_rms_error_m"] == reference.metrics["ee_rms_error_m"]


def test_a_continuous_controller_is_refused_in_one_line(capsys):
    s = load_scenario("circle_ctc")
    with pytest.raises(ValueError, match=r"^circle_ctc: controller.sample_period_s = 0: the wire "
                       "needs a sampled controller .* --sample-period 0.001"):
        Robot(s, Tap(lcm.LCM("memq://")))
    for command in ("robot", "control"):
        assert cli.main([command, "circle_ctc", "--lcm", "memq://"]) == 2
        err = capsys.readouterr().err
        assert err.startswith("drake-rbfn: error: circle_ctc: controller.sample_period_s = 0")
        assert err.count("\n") == 1


@pytest.mark.parametrize("options, message", [
    (["--lcm", "bogus://"], "--lcm 'bogus://': LCM cannot open it"),
    (["--lcm", "memq://", "--rt-priority", "100"], "--rt-priority 100: expected 0"),
    (["--lcm", "memq://", "--watchdog-periods", "0"], "watchdog periods 0: expected an integer"),
])
def test_bad_wire_options_are_one_line_errors(options, message, capsys):
    assert cli.main(["robot", "circle_ctc", "--sample-period", "0.001", *options]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


# -------------------------------------------------------------------------------- faults
def test_the_controller_gone_the_robot_applies_zero_torque_after_the_watchdog_time():
    """The controller answers statuses 0..30 and then nothing: the robot holds command 30
    while it waits, and at sample 40, 10 periods after command 30 came, applies zero torque
    from then on and says so in one line."""
    def die(k, lc, wire):
        if k == 30:  # status 30 (published by sample 29) has been answered
            wire.alive = False

    robot, _, lines, _, _ = lockstep(scenario("circle_full"), before_sample=die)
    series = robot.result()["series"]
    assert robot.counts.watchdog_time_s == 40 * T
    watchdog = [line for line in lines if "watchdog" in line]
    assert watchdog == ["robot: watchdog at t = 0.04 s: no fresh command for 10 ms and 10 samples "
                        "(its limit: 10 periods, 10 ms; the newest answered status 30): applying "
                        "zero torque from now on"]
    tau = series["tau"]
    np.testing.assert_array_equal(tau[31:40], np.repeat(tau[30:31], 9, axis=0))  # held
    assert np.all(tau[30] != 0)
    np.testing.assert_array_equal(tau[40:], 0.0)
    np.testing.assert_array_equal(series["tau_applied"][40:], 0.0)
    assert robot.counts.stale == 9
    assert robot.summary()["missing_commands"] == robot.num_samples - 31  # 31..N-1


def test_a_pause_of_the_whole_machine_is_not_a_dead_controller():
    """Both processes stopped for 15 ms at once (seen on a loaded VM): the robot's wall clock
    jumps at sample 50 and statuses 50..51 reach the controller only at sample 52. The robot
    finds 16 ms gone since the last command but only one or two samples applied: it holds
    the last command, counts the stale samples and goes on (no watchdog)."""
    lc = lcm.LCM("memq://")
    lines = []
    s = scenario("circle_full")
    holder = {}
    robot = Robot(s, Tap(lc), say=lines.append,
                  clock=lambda: holder["robot"].k * T + (0.015 if holder["robot"].k >= 50 else 0))
    holder["robot"] = robot
    held = []

    class Paused(Tap):
        def subscribe(self, channel, handler):
            def deliver(c, d):
                if status_sequence(c, d) in (50, 51):
                    held.append((c, d))
                    return
                for message in held:  # the controller resumes: the waiting ones first
                    handler(*message)
                held.clear()
                handler(c, d)
            self.lc.subscribe(channel, deliver)

    WireController(s, Paused(lc), say=lines.append, clock=lambda: 0.0)
    robot.start()
    pump(lc)
    while not robot.done:
        robot.sample()
        pump(lc)
    assert robot.counts.watchdog_time_s is None, lines
    assert robot.counts.stale == 2  # samples 50 and 51 held command 49
    assert lines[0].startswith("robot: sample 50 (t = 0.05 s): its command has not arrived")


def test_the_robot_gone_the_controller_stops_in_one_line_with_its_log_intact(tmp_path):
    """Statuses stop after the run: the controller's loop ends with one line once none has
    come for stop_after_s, and its log replays bit for bit."""
    path = tmp_path / "control.lcmlog"
    log = lcm.EventLog(str(path), "w", overwrite=True)
    s = scenario("circle_ctc")
    robot, controller, _, lc, _ = lockstep(s, log=log)
    line = run_controller(controller, lc, stop_after_s=0.05)
    log.close()
    assert line == ("control: status stopped arriving (none for 0.05 s after status 100, t = "
                    "0.1 s): stopped")
    result = replay(path, s)
    assert result.identical and result.replayed_commands == 101, result.line()


def test_a_burst_of_dropped_statuses_is_counted_and_the_last_command_held(in_process):
    """Statuses 50..54 are lost on the way: the controller counts the burst in one line and
    steps the next status it gets; the robot holds command 49 over samples 50..54."""
    def lost(channel, data):
        return status_sequence(channel, data) in range(50, 55)

    robot, controller, lines, _, _ = lockstep(scenario("circle_full"), robot_drop=lost)
    assert (controller.dropped, controller.bursts) == (5, 1)
    assert "control: statuses 50..54 did not arrive (5 dropped); the robot holds the last " \
           "command meanwhile" in lines
    assert robot.counts.stale == 5 and robot.counts.watchdog_time_s is None
    tau = robot.result()["series"]["tau"]
    np.testing.assert_array_equal(tau[50:55], np.repeat(tau[49:50], 5, axis=0))
    np.testing.assert_array_equal(tau[:50], in_process("circle_full").tau[:50])
    assert controller.summary()["steps"] == robot.num_samples + 1 - 5


def test_a_malformed_message_is_one_line_and_ignored(in_process):
    """Garbage on the status channel and a command with a NaN on the command channel: each
    side says it in one line, counts it and goes on; the run is the clean one bit for bit."""
    def garble(k, lc, wire):
        if k == 20:
            lc.publish(STATUS_CHANNEL, b"not a status")
        if k == 30:
            lc.publish(COMMAND_CHANNEL, encode_command(30, 0.03, [np.nan, 1.0]))

    robot, controller, lines, _, _ = lockstep(scenario("circle_full"), before_sample=garble)
    assert lines == [
        "control: ignored a malformed status: status of 12 bytes: not a lcmt_rbfn_status",
        "robot: ignored a malformed command: command answering status 30: torque_Nm = "
        "[nan, 1.0]: expected finite values",
    ]
    assert controller.malformed == 1 and robot.counts.malformed == 1
    reference = in_process("circle_full")
    np.testing.assert_array_equal(robot.result()["series"]["q"], reference.q)


# -------------------------------------------------------------------------------- replay
def test_the_log_replays_bit_for_bit_and_a_changed_command_is_named(tmp_path):
    """A log with a malformed status and a dropped burst in it replays bit for bit; the same
    log with one command's torque changed in its last bit gives that command's first
    difference in one line; another scenario is refused in one line."""
    path = tmp_path / "control.lcmlog"
    log = lcm.EventLog(str(path), "w", overwrite=True)
    s = scenario("circle_full")

    def disturb(k, lc, wire):
        if k == 10:
            lc.publish(STATUS_CHANNEL, b"junk")

    robot, controller, _, _, _ = lockstep(
        s, log=log, before_sample=disturb,
        robot_drop=lambda channel, data: status_sequence(channel, data) in range(20, 23))
    log.close()
    result = replay(path, s)
    assert result.identical, result.line()
    # statuses 0..100 but 20..22, and the junk; a command for each but the junk
    assert (result.statuses, result.replayed_commands) == (99, 98)
    assert result.line() == ("replay: 98 commands from 99 statuses, every one the logged "
                             "command bit for bit")

    events = list(lcm.EventLog(str(path), "r"))
    changed = tmp_path / "changed.lcmlog"
    out = lcm.EventLog(str(changed), "w", overwrite=True)
    n = 0
    for event in events:
        data = event.data
        if event.channel == COMMAND_CHANNEL:
            if n == 57:
                data = data[:-1] + bytes([data[-1] ^ 1])  # the last bit of the last torque
            n += 1
        out.write_event(event.timestamp, event.channel, data)
    out.close()
    result = replay(changed, s)
    assert not result.identical
    assert result.line().startswith("replay: command 57 differs: answering status 60, torque [")
    assert "first at joint 1: " in result.line() and "\n" not in result.line()

    other = scenario("circle_full")
    other.controller.K = [16.0, 15.0]
    with pytest.raises(ValueError, match=r"ran another scenario than the one given: first "
                       r"difference at line \d+: .*15\.0.* in the log"):
        replay(path, other)



def test_a_failing_step_or_plant_stops_its_process_in_one_line():
    """A controller step that raises (e.g. the robot fallen out of the workspace) and a
    plant step that fails (e.g. driven into a singularity after the watchdog) each stop
    their process with one line naming the sample, not a traceback."""
    from drake_rbfn.wire.realtime import WireError

    s = scenario("circle_ctc")
    lc = lcm.LCM("memq://")
    robot = Robot(s, Tap(lc), clock=None, say=lambda line: None)
    controller = WireController(s, Tap(lc), say=lambda line: None, clock=lambda: 0.0)
    robot.start()
    pump(lc)

    def fails(*args):
        raise ValueError("active angles q_a = (0.4, 1.1) rad is not in the working mode")

    controller.stepper.step = fails
    with pytest.raises(WireError, match=r"^control: step 1 \(t = 0.001 s\) failed: active angles "
                       r"q_a = \(0.4, 1.1\) rad is not in the working mode; stopped \(the robot's "
                       r"watchdog takes over\)$"):
        robot.sample()
        pump(lc)

    class Broken:
        def AdvanceTo(self, t):
            raise RuntimeError("The initial guess for line search is NaN.\n(more)")

    robot.simulator = Broken()
    with pytest.raises(WireError, match=r"^robot: the plant failed between t = 0.001 and 0.002 s "
                       r"\(with the controller's commands\): The initial guess for line search "
                       r"is NaN. \(more\)$"):
        robot.sample()


def test_without_a_private_network_wire_asks_for_a_url_in_one_line(monkeypatch, capsys):
    """Where unshare(CLONE_NEWNET) is refused (not root), ``drake-rbfn wire`` sends nothing
    and asks, in one line, for an explicit --lcm URL."""
    import errno

    from drake_rbfn.studies import wire

    class Refusing:
        def unshare(self, flags):
            wire.ctypes.set_errno(errno.EPERM)
            return -1

    monkeypatch.setattr(wire.ctypes, "CDLL", lambda *args, **kwargs: Refusing())
    assert cli.main(["wire", "circle_ctc", "--sample-period", "0.001", "--duration", "0.1"]) == 2
    err = capsys.readouterr().err
    assert err == ("drake-rbfn: error: wire: cannot make a private network namespace (unshare: "
                   "Operation not permitted; it needs root): give --lcm URL for a network where "
                   "the robot and the controller may talk (e.g. --lcm "
                   "'udpm://239.255.76.67:7667?ttl=0' on a host whose multicast stays local)\n")
