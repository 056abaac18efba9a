"""The robot's side of the wire: the station Diagram stepped a sample at a time in real time,
its status published once a sample, the newest command applied, a watchdog.

::

    commands (LCM) --> newest command --> [watchdog] --> station.torque_command
    station (plant, friction, disturbance, actuators, sensors; station.py)
        measured_position, measured_velocity, applied_torque --> status (LCM)
        state, applied_torque --> the ground truth, logged here

Sample ``k`` (time ``t_k = k T``, at the wall time ``start + t_k / rate``): apply the newest
command (the one answering status ``k`` when it has arrived; else the newest older one, held:
a *stale* sample), publish status ``k + 1`` (the reading of ``t_k``), then step the
station's Simulator to ``t_(k+1)`` and wait for that sample's wall time while handling the
commands as they arrive (each one timestamped: the wire's delay is its arrival minus its
status's publication, both on this process's clock). Before the clock starts the robot
publishes status 0 (the start reading) every 0.2 s until its command arrives: the
controller process may start later.

The watchdog: a command is *fresh* when it is newer than every command before it. At a
sample when no fresh command has arrived for ``watchdog_periods`` periods, on both clocks
(that much wall time, and that many samples applied since the newest command's own), the
robot applies zero torque from then on and says so in one line; like the drivers of Drake's
arms it does not resume by itself. A controller that answers, but late (its commands arriving
after their samples), is not a dead one: its commands are applied one sample late, and every
such sample is a stale one, counted and said. Both clocks, because each alone mistakes the
robot's own hiccups for a dead controller: after a pause of its own process (or of the whole
machine: both processes were seen stopped for 14-17 ms at once on a loaded 2-core VM) the
robot finds much wall time gone without commands, and then runs the missed samples back to
back to catch up, faster than any controller can answer.

The robot paces itself: :meth:`Simulator.set_target_realtime_rate` would sleep inside
``AdvanceTo`` without handling messages, and pydrake's ``DrakeLcm.HandleSubscriptions``
waits in whole milliseconds (an empty wait of 1 ms lasts 1.08 ms), so the wait is a
``select`` on the LCM file descriptor of the ``lcm`` package (the library under
``DrakeLcm``, the same URLs).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from ..diagram import CHECK_PATH_SAMPLES, check_log_memory, make_path
from ..mechanisms.mechanism import Mechanism
from ..mechanisms.paths import check_path
from ..metrics import torque_metrics, tracking_metrics
from ..plants import initial_state
from ..scenario import Scenario, resolve_mechanism, validate_scenario
from ..station import StationHandles, make_station
from ..systems.joint_friction import check_explicit_step
from ..systems.trajectory_source import TrajectorySource
from .messages import (
    COMMAND_CHANNEL,
    STATUS_CHANNEL,
    MalformedMessageError,
    decode_command,
    encode_status,
)
from .realtime import WireError, no_collector_pauses, wait_until

DEFAULT_WATCHDOG_PERIODS = 10
"""Samples without a fresh command after which the robot applies zero torque."""

WARM_UP_SAMPLES = 20
"""Samples the robot runs before the handshake, its Context then put back to the start: a
fresh process's first samples took up to 7 ms (the plant's first steps in a new Context,
code run for the first time), which the controller cannot answer in time."""

STARTUP_REPEAT_S = 0.2
"""s, how often the robot repeats status 0 while it waits for the controller."""

LINES_PER_KIND = 5
"""Lines said for each kind of fault (malformed, stale, ...); the rest are counted only."""


def require_sampled(scenario: Scenario) -> float:
    """The controller's sample period (s); a one-line ``ValueError`` for a continuous one."""
    T = float(scenario.controller.sample_period_s)
    if not T > 0:
        raise ValueError(
            f"{scenario.name or 'scenario'}: controller.sample_period_s = {T:g}: the wire needs "
            "a sampled controller (its sensors' rate is the controller's period): give "
            "--sample-period 0.001 (1 kHz) or a profile that sets it (e.g. --profile hardware)"
        )
    return T


@dataclass
class StationAlone:
    """The station of a scenario built alone (the robot's process), and what it needs."""

    station: StationHandles
    true_model: Mechanism
    path: object
    initial_state: tuple[np.ndarray, np.ndarray]  # (q_O, v_O)


def build_station(scenario: Scenario) -> StationAlone:
    """The station Diagram of ``scenario`` (:func:`drake_rbfn.station.make_station`) with
    the checks :func:`drake_rbfn.diagram.build_diagram` makes of the robot's side: the
    scenario, the path over its whole span, the start, the explicit friction step."""
    s = scenario
    T = require_sampled(s)
    description, description_file = resolve_mechanism(s.mechanism)
    validate_scenario(s, description)
    true_model = Mechanism(description, description_file, com_scale=s.plant.com_scale)
    check_log_memory(s, true_model)  # the ground truth is logged, as simulate logs it
    path = make_path(s)
    check_path(true_model.kinematics, path, s.duration_s,
               samples_per_s=min(1000.0, CHECK_PATH_SAMPLES / s.duration_s))
    q0, v0 = initial_state(true_model, s.initial_point_m)
    if s.plant.kind == "sap":  # the friction's explicit step (the controller's gain aside)
        points = [s.initial_point_m] + [path.evaluate(t)[0]
                                        for t in np.linspace(0, s.duration_s, 101)]
        Ma = [true_model.dynamics.mass_matrix(true_model.inverse_kinematics(p)) for p in points]
        check_explicit_step(s.plant.time_step_s, s.plant.friction, Ma, None)
    station = make_station(true_model, s, sample_period_s=T)
    return StationAlone(station=station, true_model=true_model, path=path,
                        initial_state=(q0, v0))


@dataclass
class _Command:
    sequence: int
    torque: np.ndarray
    arrived_s: float


@dataclass
class RobotCounts:
    """What the robot saw of the commands (every count in the run's JSON)."""

    samples: int = 0  # samples applied (the clock's ticks)
    fresh: int = 0  # samples that applied the command answering their own status
    stale: int = 0  # samples that held an older command (theirs had not arrived)
    late_commands: int = 0  # commands that arrived after their sample had been applied
    malformed: int = 0  # command messages ignored as malformed
    repeated: int = 0  # commands ignored: not newer than the newest (a repeat, out of order)
    watchdog_time_s: float | None = None  # s, when the watchdog applied zero torque
    robot_overruns: int = 0  # samples the robot itself started a period or more late


class RobotLog:
    """The ground truth, one row a sample (times t_k), in arrays sized for the whole run."""

    def __init__(self, rows: int, state_size: int, num_joints: int):
        self.rows = 0  # filled so far
        self._t = np.empty(rows)  # s
        self._x = np.empty((rows, state_size))  # the plant state [q_O; v_O]
        self._tau = np.empty((rows, num_joints))  # N m, the command applied over [t_k, t_k+1)
        self._tau_applied = np.empty((rows, num_joints))  # N m, what reached the joints
        self._command = np.empty(rows, dtype=np.int64)  # the status it answered (-1: zero)

    def add(self, t, x, tau, tau_applied, command) -> None:
        k = self.rows
        self._t[k], self._x[k], self._tau[k] = t, x, tau
        self._tau_applied[k], self._command[k] = tau_applied, command
        self.rows = k + 1

    # the rows filled, each column by name
    t = property(lambda self: self._t[: self.rows])
    x = property(lambda self: self._x[: self.rows])
    tau = property(lambda self: self._tau[: self.rows])
    tau_applied = property(lambda self: self._tau_applied[: self.rows])
    command = property(lambda self: self._command[: self.rows])


class Robot:
    """The station of ``scenario`` on the wire ``lc`` (an ``lcm.LCM``, or anything with
    ``publish(channel, data)`` and ``subscribe(channel, handler)``).

    Driven by :func:`run_robot` in real time, or one :meth:`sample` at a time by a caller
    that delivers the messages in between (the tests, over ``memq://``).

    Args:
        scenario: a scenario with a sampled controller (its period is the sensors' rate).
        watchdog_periods: periods without a fresh command before zero torque (>= 1).
        realtime_rate: simulated s per wall s (a period lasts ``T / rate`` of wall time).
        say: where the one-line reports go (``print`` by default).
        clock: the wall clock (s), ``time.perf_counter``; None: the robot's own sample time
            (``k T / rate``), for a caller that delivers the messages itself.
    """

    def __init__(self, scenario: Scenario, lc, *, watchdog_periods: int = DEFAULT_WATCHDOG_PERIODS,
                 realtime_rate: float = 1.0, say=print, clock=time.perf_counter):
        if not (isinstance(watchdog_periods, int) and watchdog_periods >= 1):
            raise ValueError(f"watchdog periods {watchdog_periods!r}: expected an integer >= 1 "
                             "(periods without a fresh command before zero torque)")
        if not realtime_rate > 0:
            raise ValueError(f"realtime rate {realtime_rate!r}: expected a rate > 0 (simulated s "
                             "per wall s)")
        self.scenario = s = scenario
        self.period_s = T = require_sampled(s)
        self.num_samples = int(round(s.duration_s / T))
        self.alone = alone = build_station(s)
        station = alone.station
        diagram = station.diagram
        self.watchdog_periods = watchdog_periods
        self.realtime_rate = realtime_rate
        self.wall_clock = clock is not None
        self._say = say
        self._clock = clock if clock is not None else (lambda: self.k * T / realtime_rate)
        self._lc = lc
        self.simulator = Simulator(diagram)
        ApplySimulatorConfig(s.simulator, self.simulator)
        self.simulator.set_target_realtime_rate(0.0)  # paced by run_robot, not inside AdvanceTo
        context = self.context = self.simulator.get_mutable_context()
        diagram.SetRandomContext(context, RandomGenerator(s.sensors.seed))
        q0, v0 = alone.initial_state
        station.set_initial_state(context, q0, v0)
        self.num_joints = na = alone.true_model.num_active
        self._torque = diagram.GetInputPort("torque_command").FixValue(context, np.zeros(na))
        self.simulator.Initialize()
        self._position = diagram.GetOutputPort("measured_position")
        self._velocity = (diagram.GetOutputPort("measured_velocity") if station.has_velocity
                          else None)
        self._applied = diagram.GetOutputPort("applied_torque")
        self._state = diagram.GetOutputPort("state")
        self._warm_up(WARM_UP_SAMPLES)
        self.k = 0  # the next sample to apply
        self.newest: _Command | None = None
        self.counts = RobotCounts()
        plant = alone.station.plant
        self.log = RobotLog(self.num_samples + 1,
                            plant.num_positions + alone.true_model.num_velocities, na)
        self._lines: dict[str, int] = {}
        n = self.num_samples + 2
        self.published_s = np.full(n, np.nan)  # wall time status k was published
        self.applied_s = np.full(n, np.nan)  # wall time sample k was applied
        self.arrived_s = np.full(n, np.nan)  # wall time the command for sample k arrived
        self.tripped = False
        self.failed = False  # the plant's step failed (the run stopped there)
        self.newest_status = -1  # the newest status published
        self._fresh_s = -np.inf  # wall time the last fresh command arrived
        lc.subscribe(COMMAND_CHANNEL, self._on_command)

    def _warm_up(self, samples: int) -> None:
        """What :meth:`sample` computes, ``samples`` times with zero torque and nothing
        published; then the Context's time, state and parameters are put back to the start
        (``SetTimeStateAndParametersFrom``) and the Simulator initialised again, so the run
        is the same bit for bit, with its caches and code warm."""
        context, zero = self.context, np.zeros(self.num_joints)
        start = context.Clone()
        for j in range(samples):
            self._torque.GetMutableData().get_mutable_value().SetFromVector(zero)
            velocity = self._velocity.Eval(context) if self._velocity is not None else None
            encode_status(j, context.get_time(), self._position.Eval(context), velocity,
                          self._applied.Eval(context))
            self._state.Eval(context).copy()
            self.simulator.AdvanceTo((j + 1) * self.period_s)
        context.SetTimeStateAndParametersFrom(start)
        self.simulator.Initialize()

    # ----------------------------------------------------------------------- messages
    def _report(self, kind: str, line: str) -> None:
        said = self._lines.get(kind, 0)
        self._lines[kind] = said + 1
        if said < LINES_PER_KIND:
            more = " (further ones counted only)" if said == LINES_PER_KIND - 1 else ""
            self._say(f"robot: {line}{more}")

    def publish_status(self, sequence: int) -> None:
        """Status ``sequence``: the sensors' reading at the context's time, now."""
        context = self.context
        velocity = self._velocity.Eval(context) if self._velocity is not None else None
        data = encode_status(sequence, context.get_time(), self._position.Eval(context),
                             velocity, self._applied.Eval(context))
        self._lc.publish(STATUS_CHANNEL, data)
        self.published_s[sequence] = self._clock()
        self.newest_status = max(self.newest_status, sequence)

    def _on_command(self, channel, data) -> None:
        arrived = self._clock()
        try:
            sequence, _, torque = decode_command(data, self.num_joints)
            if not 0 <= sequence <= self.newest_status:
                raise MalformedMessageError(
                    f"command answering status {sequence}: no such status was sent (the newest "
                    f"is {self.newest_status})")
        except MalformedMessageError as error:
            self.counts.malformed += 1
            self._report("malformed", f"ignored a malformed command: {error}")
            return
        if self.newest is not None and sequence <= self.newest.sequence:
            self.counts.repeated += 1
            self._report("repeated", f"ignored a command answering status {sequence}: not newer "
                         f"than the newest (status {self.newest.sequence})")
            return
        self.newest = _Command(sequence, torque, arrived)
        self.arrived_s[sequence] = arrived
        self._fresh_s = arrived
        if sequence < self.k:  # its sample has been applied already
            self.counts.late_commands += 1

    # ------------------------------------------------------------------------ samples
    def start(self) -> None:
        """Publish status 0, the start reading (again every call until a command came)."""
        self.publish_status(0)

    @property
    def started(self) -> bool:
        return self.newest is not None

    @property
    def done(self) -> bool:
        return self.k >= self.num_samples

    def _torque_for(self, k: int) -> np.ndarray:
        newest, W = self.newest, self.watchdog_periods
        limit = W * self.period_s / self.realtime_rate
        quiet = self._clock() - self._fresh_s
        samples = k - newest.sequence  # samples applied since the newest command's own
        if not self.tripped and quiet >= limit * (1.0 - 1e-9) and samples >= W:
            self.tripped = True
            self.counts.watchdog_time_s = k * self.period_s
            self._say(f"robot: watchdog at t = {k * self.period_s:.6g} s: no fresh command for "
                      f"{quiet * 1e3:.3g} ms and {samples} samples (its limit: {W} periods, "
                      f"{limit * 1e3:.3g} ms; the newest answered status {newest.sequence}): "
                      "applying zero torque from now on")
        if self.tripped:
            return np.zeros(self.num_joints)
        if newest.sequence == k:
            self.counts.fresh += 1
        else:
            self.counts.stale += 1
            self._report("stale", f"sample {k} (t = {k * self.period_s:.6g} s): its command has "
                         f"not arrived; holding the command of sample {newest.sequence}")
        return newest.torque

    def sample(self) -> None:
        """Sample ``k``: apply the newest command, publish status ``k + 1`` (the reading of
        ``t_k``), log the ground truth at ``t_k`` and step the station to ``t_(k+1)``."""
        k, context = self.k, self.context
        if not self.started:
            raise WireError("robot: no command answered status 0; sample() before the start")
        torque = self._torque_for(k)
        self._torque.GetMutableData().get_mutable_value().SetFromVector(torque)
        self.applied_s[k] = self._clock()
        self.publish_status(k + 1)
        self.log.add(context.get_time(), self._state.Eval(context), torque,
                     self._applied.Eval(context), -1 if self.tripped else self.newest.sequence)
        self.counts.samples += 1
        self.k = k + 1
        try:
            self.simulator.AdvanceTo((k + 1) * self.period_s)
        except (RuntimeError, ValueError) as error:  # e.g. the plant driven to a singularity
            self.failed = True
            after = ("after the watchdog's zero torque from t = "
                     f"{self.counts.watchdog_time_s:.6g} s" if self.tripped
                     else "with the controller's commands")
            cause = " ".join(str(error).split())
            raise WireError(f"robot: the plant failed between t = {k * self.period_s:.6g} and "
                            f"{(k + 1) * self.period_s:.6g} s ({after}): {cause[:300]}") from None

    def finish(self) -> None:
        """Log the last sample, ``t_N``: its state and the command for it if it came (as
        ``simulate`` logs the controller's torque at ``t_N``), else the one held."""
        log, context, k = self.log, self.context, self.k
        newest, torque = self.newest, log.tau[-1].copy()
        if not self.tripped and newest.sequence == k:
            torque = newest.torque
            self._torque.GetMutableData().get_mutable_value().SetFromVector(torque)
        log.add(context.get_time(), self._state.Eval(context), torque,
                self._applied.Eval(context), -1 if self.tripped else newest.sequence)

    # ------------------------------------------------------------------------ results
    def wire_delays_s(self) -> np.ndarray:
        """s, per command that arrived: its arrival minus its status's publication."""
        delay = (self.arrived_s - self.published_s)[1:]  # status 0: the start handshake
        return delay[np.isfinite(delay)]

    def summary(self) -> dict:
        """The counts, the wire's delay and the commands' slack (JSON-ready)."""
        c = self.counts
        T = self.period_s
        delay = self.wire_delays_s()
        n = self.k
        slack = (self.applied_s - self.arrived_s)[1:n]  # > 0: arrived before its sample
        slack = slack[np.isfinite(slack)]
        missing = int(np.sum(np.isnan(self.arrived_s[1:n])))
        out = {
            "period_s": T,
            "samples": c.samples,
            "fresh_samples": c.fresh,
            "stale_samples": c.stale,
            "stale_fraction": c.stale / c.samples if c.samples else 0.0,
            "late_commands": c.late_commands,
            "missing_commands": missing,
            "malformed_commands": c.malformed,
            "repeated_commands": c.repeated,
            "watchdog_periods": self.watchdog_periods,
            "watchdog_time_s": c.watchdog_time_s,
            "robot_overruns": c.robot_overruns,
        }
        for name, values in (("wire_delay", delay), ("command_slack", slack)):
            if values.size:
                out[f"{name}_median_s"] = float(np.median(values))
                out[f"{name}_p99_s"] = float(np.percentile(values, 99))
                out[f"{name}_max_s"] = float(values.max())
                out[f"{name}_min_s"] = float(values.min())
        return out

    def result(self) -> dict:
        """The ground truth as arrays and the tracking metrics, as :func:`simulate` gives
        them (p, p_d, the errors over the scenario's metric window)."""
        s, log = self.scenario, self.log
        model = self.alone.true_model
        t = np.asarray(log.t)
        window_start = min(s.metric_window_start_s, float(t[-1]))  # a run stopped early
        x = np.asarray(log.x)
        n = model.num_positions
        q, v = x[:, :n], x[:, n:]
        plant = self.alone.station.plant
        source = TrajectorySource(model.kinematics, self.alone.path, grid_period_s=self.period_s)
        q_d, v_d, _, p_d = (np.array(a) for a in zip(*(source.values(tk) for tk in t),
                                                       strict=True))
        p = np.array([model.end_effector(qk) for qk in q])
        tau, tau_applied = np.asarray(log.tau), np.asarray(log.tau_applied)
        metrics = {
            **tracking_metrics(t, p, p_d, q[:, plant.active_q_index], q_d, tau,
                               window_start_s=window_start,
                               coordinates=model.task_coordinates),
            **torque_metrics(tau, tau_applied, plant.torque_limits),
            "max_loop_closure_error_m": float(max(model.loop_closure_error(qk) for qk in q)),
        }
        series = {"t": t, "q": q, "v": v, "q_a": q[:, plant.active_q_index],
                  "v_a": v[:, plant.active_v_index], "q_d": q_d, "v_d": v_d, "p": p, "p_d": p_d,
                  "tau": tau, "tau_applied": tau_applied, "command": np.asarray(log.command),
                  "published_s": self.published_s, "applied_s": self.applied_s,
                  "arrived_s": self.arrived_s}
        return {"series": series, "metrics": metrics}


def run_robot(robot: Robot, lc, *, startup_timeout_s: float = 60.0,
              progress_every_s: float = 1.0) -> None:
    """Run ``robot`` on ``lc`` in real time (at its ``realtime_rate``): status 0 until the
    controller answers (:class:`WireError` after ``startup_timeout_s``), then one sample a
    period to the scenario's duration; a progress line every ``progress_every_s`` of
    simulated time."""
    if not robot.wall_clock:
        raise ValueError("run_robot: the robot runs on its sample clock (clock=None); expected "
                         "a wall clock")
    clock = robot._clock
    period = robot.period_s / robot.realtime_rate
    every = max(1, int(round(progress_every_s / robot.period_s)))
    with no_collector_pauses():  # from before the handshake: the clock starts at its end
        began = clock()
        while not robot.started:
            robot.start()
            if clock() - began > startup_timeout_s:
                raise WireError(f"robot: no command answered status 0 within "
                                f"{startup_timeout_s:g} s: is the controller running on the "
                                "same LCM URL?")
            wait_until(lc, min(clock() + STARTUP_REPEAT_S, began + startup_timeout_s + 1e-3),
                       clock)
        start = clock()
        robot._fresh_s = max(robot._fresh_s, start)  # the watchdog counts from the clock's start
        while not robot.done:
            k = robot.k
            due = start + k * period
            wait_until(lc, due, clock)
            if clock() - due >= period:
                robot.counts.robot_overruns += 1
            robot.sample()
            if robot.k % every == 0 and robot.k < robot.num_samples:
                c = robot.counts
                robot._say(f"robot: t = {robot.k * robot.period_s:.4g} of "
                           f"{robot.scenario.duration_s:g} s, {c.stale} stale samples, "
                           f"{c.malformed} malformed commands"
                           + (", watchdog tripped" if robot.tripped else ""))
        wait_until(lc, start + robot.k * period, clock)  # the last commands in
    robot.finish()


def summary_line(robot: Robot) -> str:
    """The robot's last line: the samples, the stale ones, the wire's delay, the watchdog."""
    s = robot.summary()
    delay = (f"wire delay median {s['wire_delay_median_s'] * 1e6:.0f} us, p99 "
             f"{s['wire_delay_p99_s'] * 1e6:.0f} us, max {s['wire_delay_max_s'] * 1e6:.0f} us"
             if "wire_delay_median_s" in s else "no command timed")
    watchdog = ("watchdog tripped at t = " + f"{s['watchdog_time_s']:.6g} s"
                if s["watchdog_time_s"] is not None else "watchdog not tripped")
    return (f"robot: {s['samples']} samples, {s['stale_samples']} stale "
            f"({100 * s['stale_fraction']:.3g} %), {s['late_commands']} commands late, "
            f"{s['malformed_commands']} malformed; {delay}; {watchdog}")


def write_robot_outputs(robot: Robot, out_dir) -> list:
    """``NAME_robot_timeseries.npz`` (the ground truth) and ``NAME_robot.json`` (its
    metrics and the wire's counts and delays) in ``out_dir``; their paths."""
    import json
    from pathlib import Path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = robot.scenario.name or "scenario"
    result = robot.result()
    series_path = out / f"{name}_robot_timeseries.npz"
    np.savez_compressed(series_path, **result["series"])
    report = {"scenario": name, "metrics": result["metrics"], "wire": robot.summary()}
    json_path = out / f"{name}_robot.json"
    json_path.write_text(json.dumps(report, indent=2) + "\n")
    return [series_path, json_path]
