"""A controller's LCM log driven through the same controller offline: are the commands the
logged ones, bit for bit?

The log (``drake-rbfn control --log FILE``, the format ``lcm-logger`` writes and
``lcm-logplayer`` plays) holds the scenario the controller ran (``RBFN_SCENARIO``), every
status as it arrived (malformed ones too) and every command as it was published. The replay
builds the scenario's controller, hands it the logged statuses in their order through the
same :class:`~drake_rbfn.wire.control.WireController` (the same checks, the same
ControllerStepper), and compares each command it publishes with the logged one, byte for
byte: the first that differs is named in one line.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..scenario import Scenario, scenario_to_yaml
from .control import WireController
from .messages import (
    COMMAND_CHANNEL,
    SCENARIO_CHANNEL,
    STATUS_CHANNEL,
    MalformedMessageError,
    decode_command,
    describe,
)
from .realtime import WireError


class _Capture:
    """The wire of a replay: what the controller publishes is kept, nothing is sent."""

    def __init__(self):
        self.published: list[bytes] = []
        self.handlers: dict = {}

    def subscribe(self, channel, handler):
        self.handlers[channel] = handler

    def publish(self, channel, data):
        if channel == COMMAND_CHANNEL:
            self.published.append(bytes(data))


@dataclass
class ReplayResult:
    statuses: int  # status messages in the log
    logged_commands: int
    replayed_commands: int
    identical: bool  # every logged command replayed byte for byte
    first_difference: str | None  # the one line naming it
    lines: list  # what the controller said during the replay (malformed, dropped, ...)

    def line(self) -> str:
        if self.identical:
            return (f"replay: {self.replayed_commands} commands from {self.statuses} statuses, "
                    "every one the logged command bit for bit")
        return f"replay: {self.first_difference}"


def read_log(path: str | Path) -> list:
    """The events of an LCM log (``lcm.EventLog``); a truncated last event is left out (the
    reader stops there). ``ValueError`` in one line for a file that is not one."""
    import lcm

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such log file")
    try:
        return list(lcm.EventLog(str(path), "r"))
    except (OSError, ValueError) as error:
        raise ValueError(f"{path}: not an LCM log ({error})") from None


def logged_scenario(events) -> str | None:
    """The scenario's YAML text in a log (its ``RBFN_SCENARIO`` event), None if none."""
    for event in events:
        if event.channel == SCENARIO_CHANNEL:
            return event.data.decode()
    return None


def _first_line_difference(a: str, b: str) -> str:
    for number, (x, y) in enumerate(zip(a.splitlines(), b.splitlines(), strict=False), 1):
        if x != y:
            return f"line {number}: {x.strip()!r} in the log, {y.strip()!r} given"
    return "in length"


def replay(path: str | Path, scenario: Scenario) -> ReplayResult:
    """Replay the log at ``path`` through the controller of ``scenario`` (which must be the
    log's own: a one-line ``ValueError`` naming the first differing line otherwise)."""
    events = read_log(path)
    logged = logged_scenario(events)
    if logged is None:
        raise ValueError(f"{path}: no {SCENARIO_CHANNEL} event: not a log of drake-rbfn control")
    given = scenario_to_yaml(scenario)
    if logged != given:
        raise ValueError(f"{path} ran another scenario than the one given: first difference at "
                         f"{_first_line_difference(logged, given)}")
    wire = _Capture()
    lines: list[str] = []
    controller = WireController(scenario, wire, say=lines.append)
    on_status = wire.handlers[STATUS_CHANNEL]
    commands = [bytes(e.data) for e in events if e.channel == COMMAND_CHANNEL]
    statuses = 0
    for event in events:
        if event.channel == STATUS_CHANNEL:
            statuses += 1
            try:
                on_status(STATUS_CHANNEL, event.data)
            except WireError as error:  # the logged run stopped there too (a failed step)
                lines.append(str(error))
                break
    replayed = wire.published
    first = None
    for n, (ours, theirs) in enumerate(zip(replayed, commands, strict=False)):
        if ours != theirs:
            first = f"command {n} differs: " + _describe_difference(ours, theirs,
                                                                    controller.num_joints)
            break
    if first is None and len(replayed) < len(commands):
        first = (f"the log has {len(commands)} commands, the replay gave {len(replayed)}: the "
                 f"first missing answered the log's command {len(replayed)}")
    # a log may end between a status and its command (a controller killed): more replayed
    # commands than logged ones by one is that, not a difference
    if first is None and len(replayed) > len(commands) + 1:
        first = (f"the replay gave {len(replayed)} commands, the log has {len(commands)}")
    return ReplayResult(statuses=statuses, logged_commands=len(commands),
                        replayed_commands=min(len(replayed), len(commands)),
                        identical=first is None, first_difference=first, lines=lines)


def _describe_difference(ours: bytes, theirs: bytes, num_joints: int) -> str:
    try:
        k_ours, _, tau_ours = decode_command(ours, num_joints)
        k_theirs, _, tau_theirs = decode_command(theirs, num_joints)
    except MalformedMessageError as error:
        return f"{error}"
    if k_ours != k_theirs:
        return f"it answers status {k_ours} in the replay, status {k_theirs} in the log"
    joint = int(np.flatnonzero(np.asarray(tau_ours) != np.asarray(tau_theirs))[0]) \
        if np.any(np.asarray(tau_ours) != np.asarray(tau_theirs)) else None
    where = f" (first at joint {joint}: {tau_ours[joint] - tau_theirs[joint]:.3g} N m)" \
        if joint is not None else " (its time stamp)"
    return (f"answering status {k_ours}, torque {describe(tau_ours)} replayed against "
            f"{describe(tau_theirs)} logged{where}")
