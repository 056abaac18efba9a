"""The controller's side of the wire: the controller Diagram stepped once a status, its
command published, a deadline monitor, the LCM log.

::

    status (LCM) --> decode, check --> ControllerStepper(build_controller(scenario))
        --> torque_command --> command (LCM)

The controller Diagram is :func:`drake_rbfn.diagram.build_controller`'s, the one
``simulate`` runs, stepped by :class:`drake_rbfn.controller.ControllerStepper` exactly as the
closed loop's simulator steps it (torque, then the periodic update). Status ``k`` is
stepped at the controller's own time ``k T`` (the sample the robot applies its answer at;
:mod:`drake_rbfn.wire.messages`), once: a status not newer than the last one stepped is a
repeat and is ignored; a gap in the sequence numbers is a burst of dropped statuses,
counted (the robot holds the last command meanwhile).

The deadline: the robot applies the command answering status ``k`` one period after it
published the status. On the controller's clock a step's deadline is its status's arrival
plus one period (at the robot's real-time rate). The arrival is when the wait for it ended;
a status that was already waiting when the previous step ended (the controller behind) is
dated one period after the previous status's arrival, or its own arrival if earlier. A step
is late when its command is published after its deadline; its lateness is by how much.
Status 0, the start handshake (the robot waits for its answer), has no deadline.
"""

from __future__ import annotations

import select
import time
from array import array

import numpy as np

from ..controller import ControllerStepper
from ..diagram import build_controller
from ..scenario import Scenario, scenario_to_yaml
from .messages import (
    COMMAND_CHANNEL,
    SCENARIO_CHANNEL,
    STATUS_CHANNEL,
    MalformedMessageError,
    decode_status,
    encode_command,
    utime,
)
from .realtime import WireError, no_collector_pauses
from .robot import LINES_PER_KIND, require_sampled

WARM_UP_STEPS = 20
"""Steps the controller takes with status 0's reading before it steps status 0, its Context
then put back to the start: a fresh process's first steps took 700-1000 us instead of ~150
(circle_ctc: a new Context's caches, code run for the first time), missing the first
deadlines."""

BLOCKED_S = 20e-6
"""s: a wait for a status that lasted longer than this had none waiting (it arrived then)."""


class StepRecord:
    """Per stepped status (one entry each, status 0 aside): what the deadline monitor
    measured (s), in typed arrays (8 bytes an entry: a long run stays small)."""

    def __init__(self):
        self.sequence = array("q")
        self.step_s = array("d")  # ControllerStepper.step alone
        self.response_s = array("d")  # status taken -> command published
        self.lateness_s = array("d")  # published - deadline (> 0: late)
        self.taken_s = array("d")  # the clock when the status was taken
        self.published_s = array("d")  # the clock when the command was sent


class WireController:
    """The controller of ``scenario`` on the wire ``lc`` (an ``lcm.LCM``, or anything with
    ``publish(channel, data)`` and ``subscribe(channel, handler)``).

    Driven by :func:`run_controller` (blocking on the next status), or by a caller that
    delivers the messages (the tests over ``memq://``, :func:`drake_rbfn.wire.replay.replay`).

    Args:
        scenario: a scenario with a sampled controller.
        log: an ``lcm.EventLog`` open for writing, or None: every status received (as it
            came, malformed ones too) and every command published, after the scenario's
            YAML on ``RBFN_SCENARIO``.
        realtime_rate: the robot's (its periods last ``T / rate`` of wall time).
        say: where the one-line reports go.
        clock: the wall clock (s), ``time.perf_counter``.
        warm_up_steps: steps with status 0's reading before status 0 is stepped
            (:data:`WARM_UP_STEPS`), the Context's time, state and parameters then put back
            (``SetTimeStateAndParametersFrom``): the commands are the same with or without.
    """

    def __init__(self, scenario: Scenario, lc, *, log=None, realtime_rate: float = 1.0,
                 say=print, clock=time.perf_counter, warm_up_steps: int = WARM_UP_STEPS):
        if not realtime_rate > 0:
            raise ValueError(f"realtime rate {realtime_rate!r}: expected a rate > 0")
        self.scenario = scenario
        self.period_s = require_sampled(scenario)
        self.handles = build_controller(scenario)
        self.warm_up_steps = warm_up_steps
        diagram = self.handles.diagram
        self.num_joints = diagram.GetInputPort("measured_position").size()
        self.needs_velocity = diagram.HasInputPort("measured_velocity")
        self.deadline_period_s = self.period_s / realtime_rate
        self.stepper: ControllerStepper | None = None
        self._lc, self._log, self._say, self._clock = lc, log, say, clock
        self.last: int | None = None  # the last status stepped
        self._arrival_s = 0.0  # of the last status stepped
        self.blocked = True  # whether the wait for the next status blocked (set by the loop)
        self.malformed = self.repeated = self.dropped = self.bursts = self.late_steps = 0
        self.steps = StepRecord()
        self._lines: dict[str, int] = {}
        if log is not None:
            log.write_event(_wall_utime(), SCENARIO_CHANNEL, scenario_to_yaml(scenario).encode())
        lc.subscribe(STATUS_CHANNEL, self._on_status)

    def _report(self, kind: str, line: str) -> None:
        said = self._lines.get(kind, 0)
        self._lines[kind] = said + 1
        if said < LINES_PER_KIND:
            more = " (further ones counted only)" if said == LINES_PER_KIND - 1 else ""
            self._say(f"control: {line}{more}")

    def _on_status(self, channel, data) -> None:
        taken = self._clock()
        if self._log is not None:
            self._log.write_event(_wall_utime(), STATUS_CHANNEL, data)
        T = self.period_s
        try:
            k, stamp_us, q, v, _ = decode_status(data, self.num_joints, self.needs_velocity)
            expected = utime(max(k - 1, 0) * T)
            if abs(stamp_us - expected) > 1:
                raise MalformedMessageError(
                    f"status {k} read at utime {stamp_us} us: expected {expected} us at this "
                    f"controller's period {T:g} s (does the robot run another period?)")
        except MalformedMessageError as error:
            self.malformed += 1
            self._report("malformed", f"ignored a malformed status: {error}")
            return
        last = self.last
        if last is None and k != 0:
            raise WireError(f"control: the first status is number {k} (read at t = "
                            f"{stamp_us * 1e-6:.6g} s): the robot was already running; start the "
                            "controller first, or restart the robot")
        if last is not None and k <= last:
            self.repeated += 1
            if k != 0:  # status 0 is repeated by design until the robot hears its answer
                self._report("repeated", f"ignored status {k}: not newer than the last stepped "
                             f"({last})")
            return
        if last is not None and k > last + 1:
            self.dropped += k - last - 1
            self.bursts += 1
            self._report("dropped", f"statuses {last + 1}..{k - 1} did not arrive ({k - last - 1} "
                         "dropped); the robot holds the last command meanwhile")
        if self.stepper is None:
            self.stepper = stepper = ControllerStepper(self.handles, q)
            start = stepper.context.Clone()
            for j in range(self.warm_up_steps):
                stepper.step(j * T, q, v)
            stepper.context.SetTimeStateAndParametersFrom(start)
        begin = self._clock()
        try:
            torque = self.stepper.step(k * T, q, v)
        except (RuntimeError, ValueError) as error:  # e.g. the robot fallen out of its workspace
            cause = " ".join(str(error).split())
            raise WireError(f"control: step {k} (t = {k * T:.6g} s) failed: {cause[:300]}; "
                            "stopped (the robot's watchdog takes over)") from None
        stepped = self._clock()
        command = encode_command(k, k * T, torque)
        self._lc.publish(COMMAND_CHANNEL, command)
        published = self._clock()
        if self._log is not None:
            self._log.write_event(_wall_utime(), COMMAND_CHANNEL, command)
        if last in (None, 0) or self.blocked:  # status 1 starts the periodic stream
            arrival = taken
        else:
            arrival = min(taken, self._arrival_s + (k - last) * self.deadline_period_s)
        self._arrival_s = arrival
        self.last = k
        if k == 0:
            return
        record = self.steps
        record.sequence.append(k)
        record.step_s.append(stepped - begin)
        record.response_s.append(published - taken)
        record.taken_s.append(taken)
        record.published_s.append(published)
        lateness = published - (arrival + self.deadline_period_s)
        record.lateness_s.append(lateness)
        if lateness > 0:
            self.late_steps += 1
            self._report("late", f"step {k} (t = {k * T:.6g} s) late by {lateness * 1e6:.0f} us "
                         f"(its step took {(stepped - begin) * 1e6:.0f} us)")

    def summary(self) -> dict:
        """The deadline monitor's figures and the counts (JSON-ready; times in s)."""
        r = self.steps
        lateness = np.asarray(r.lateness_s)
        late = lateness[lateness > 0]
        out = {
            "period_s": self.period_s,
            "deadline_period_s": self.deadline_period_s,
            "steps": len(r.sequence) + (1 if self.last is not None else 0),
            "last_status": self.last,
            "late_steps": int(late.size),
            "late_fraction": float(late.size / lateness.size) if lateness.size else 0.0,
            "lateness_max_s": float(late.max()) if late.size else 0.0,
            "lateness_median_s": float(np.median(late)) if late.size else 0.0,
            "dropped_statuses": self.dropped,
            "dropped_bursts": self.bursts,
            "malformed_statuses": self.malformed,
            "repeated_statuses": self.repeated,
        }
        for name, values in (("step", r.step_s), ("response", r.response_s)):
            values = np.asarray(values)
            if values.size:
                out[f"{name}_median_s"] = float(np.median(values))
                out[f"{name}_p99_s"] = float(np.percentile(values, 99))
                out[f"{name}_max_s"] = float(values.max())
        return out

    def summary_line(self) -> str:
        s = self.summary()
        if "step_median_s" not in s:
            return f"control: {s['steps']} steps"
        return (f"control: {s['steps']} steps, {s['late_steps']} late "
                f"({100 * s['late_fraction']:.3g} %, at most {s['lateness_max_s'] * 1e6:.0f} us); "
                f"step median {s['step_median_s'] * 1e6:.0f} us, p99 {s['step_p99_s'] * 1e6:.0f} "
                f"us, max {s['step_max_s'] * 1e6:.0f} us; {s['dropped_statuses']} statuses "
                f"dropped, {s['malformed_statuses']} malformed")


def _wall_utime() -> int:
    """us since the epoch: the timestamps of an LCM log (as lcm-logger writes them)."""
    return time.time_ns() // 1000


def run_controller(controller: WireController, lc, *, startup_timeout_s: float = 60.0,
                   stop_after_s: float = 0.5, progress_every_s: float = 1.0) -> str:
    """Step ``controller`` on ``lc`` once per status until none arrives for
    ``stop_after_s``; returns the stop's one line (:class:`WireError` when no status came
    within ``startup_timeout_s``). A progress line every ``progress_every_s`` of the robot's
    time."""
    fd = lc.fileno()
    clock = controller._clock
    every = max(1, int(round(progress_every_s / controller.period_s)))
    next_report = every
    with no_collector_pauses():
        while True:
            timeout = startup_timeout_s if controller.last is None else stop_after_s
            began = clock()
            if not select.select([fd], [], [], timeout)[0]:
                break
            controller.blocked = clock() - began > BLOCKED_S
            lc.handle()
            last = controller.last
            if last is not None and last >= next_report:  # counts only: no statistics here
                next_report = last + every
                controller._say(f"control: t = {last * controller.period_s:.4g} s, "
                                f"{len(controller.steps.sequence) + 1} steps, "
                                f"{controller.late_steps} late, {controller.dropped} statuses "
                                "dropped")
    if controller.last is None:
        raise WireError(f"control: no status within {startup_timeout_s:g} s: is the robot running "
                        "on the same LCM URL?")
    return (f"control: status stopped arriving (none for {stop_after_s:g} s after status "
            f"{controller.last}, t = {controller.last * controller.period_s:.6g} s): stopped")


def write_controller_outputs(controller: WireController, out_dir, *, stop: str = "") -> list:
    """``NAME_control.json`` (the deadline monitor's figures and counts, the stop's line)
    and ``NAME_control_steps.npz`` (per step: sequence, step, response and lateness, s) in
    ``out_dir``; their paths."""
    import json
    from pathlib import Path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = controller.scenario.name or "scenario"
    r = controller.steps
    steps_path = out / f"{name}_control_steps.npz"
    np.savez_compressed(steps_path, sequence=np.asarray(r.sequence, dtype=np.int64),
                        step_s=np.asarray(r.step_s), response_s=np.asarray(r.response_s),
                        lateness_s=np.asarray(r.lateness_s), taken_s=np.asarray(r.taken_s),
                        published_s=np.asarray(r.published_s))
    json_path = out / f"{name}_control.json"
    report = {"scenario": name, **controller.summary(), "stop": stop,
              "last_line": controller.summary_line()}
    json_path.write_text(json.dumps(report, indent=2) + "\n")
    return [json_path, steps_path]
