"""``drake-rbfn wire``: the robot and the controller as two processes over LCM, in one command,
compared with the in-process sampled simulation of the same loop.

``run_wire(scenario, out_dir)``:

1. makes a private network namespace for the two processes (``unshare(CLONE_NEWNET)``, as
   root; then ``ip link set lo up`` and ``ip route add 224.0.0.0/4 dev lo``), so that their
   UDP multicast never reaches the machine's network; without one (not root, no ``ip``) it
   stops with one line asking for an explicit ``--lcm URL``;
2. writes the scenario to ``OUT/NAME.yaml`` and starts ``drake-rbfn control`` (with
   ``--log OUT/control.lcmlog``) and ``drake-rbfn robot`` on it, relaying their lines;
3. replays the log through the controller offline (bit for bit, or the first difference);
4. simulates the same scenario in process with the wire's delay as the station's
   (``sensors.delay_samples`` + 1: the robot applies a command at the sample after the
   status it answers) and compares the tracking errors;
5. writes ``OUT/wire.json`` and ``OUT/wire_timing.png`` (the step times and the lateness).
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np

from ..scenario import Scenario, scenario_from_yaml, scenario_to_yaml
from ..simulate import simulate
from ..viz.plots import plot_wire_timing, save_figure
from ..wire.realtime import WireError
from ..wire.replay import replay
from ..wire.robot import require_sampled

PRIVATE_URL = "udpm://239.255.76.67:7667?ttl=0"
"""The LCM URL inside the private namespace (LCM's default group; ttl 0: this host only)."""

CLONE_NEWNET = 0x40000000


def private_network() -> None:
    """Move this process (and the children it starts from now on) into a new network
    namespace with only the loopback, up, and multicast routed on it. A one-line
    ``ValueError`` when it cannot (it needs root and the ``ip`` tool)."""
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.unshare(CLONE_NEWNET) != 0:
        reason = os.strerror(ctypes.get_errno())
        raise ValueError(
            f"wire: cannot make a private network namespace (unshare: {reason}; it needs root): "
            "give --lcm URL for a network where the robot and the controller may talk "
            f"(e.g. --lcm '{PRIVATE_URL}' on a host whose multicast stays local)")
    ip = shutil.which("ip")
    if ip is None:
        raise ValueError("wire: the private network namespace needs the ip tool (iproute2) to "
                         "bring its loopback up; install it or give --lcm URL")
    for command in ([ip, "link", "set", "lo", "up"],
                    [ip, "route", "add", "224.0.0.0/4", "dev", "lo"]):
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            raise ValueError(f"wire: {' '.join(command[1:])} failed in the private network "
                             f"namespace: {done.stderr.strip()}")


def _relay(process, log_path: Path, say) -> threading.Thread:
    """A thread passing ``process``'s lines to ``say`` and into ``log_path``."""

    def run():
        with log_path.open("w") as log:
            for line in process.stdout:
                log.write(line)
                log.flush()
                say(line.rstrip("\n"))

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def _start(args: list[str], log_path: Path, say):
    process = subprocess.Popen([sys.executable, "-m", "drake_rbfn.cli", *args],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               bufsize=1)
    return process, _relay(process, log_path, say)


def reference_scenario(scenario: Scenario, delay_samples: int = 1) -> Scenario:
    """The in-process loop of the wire: ``scenario`` with ``delay_samples`` more samples of
    delay in its station (the wire's own, one when every command comes in time)."""
    s = scenario_from_yaml(scenario_to_yaml(scenario))
    s.sensors.delay_samples += delay_samples
    return s


def _rms_norm(metrics: dict) -> float:
    return float(np.hypot.reduce(list(metrics["ee_rms_error_m"].values())))


def run_wire(scenario: Scenario, out_dir, *, lcm_url: str | None = None,
             realtime_rate: float = 1.0, rt_priority: int = 50, say=print) -> dict:
    """Run ``scenario`` on the wire (module docstring); returns what ``OUT/wire.json`` holds.
    ``WireError`` in one line when a process fails."""
    s = scenario
    require_sampled(s)
    name = s.name or "scenario"
    if lcm_url is None:
        private_network()
        lcm_url = PRIVATE_URL
        where = "a private network namespace"
    else:
        where = "the network given"
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scenario_file = out / f"{name}.yaml"
    scenario_file.write_text(scenario_to_yaml(s))
    log = out / "control.lcmlog"
    common = [str(scenario_file), "--lcm", lcm_url, "--realtime", f"{realtime_rate!r}",
              "--rt-priority", str(rt_priority), "--out", str(out)]
    say(f"wire: {name}, {s.duration_s:g} s at {realtime_rate:g} x real time, the controller "
        f"every {s.controller.sample_period_s * 1e3:g} ms, on {lcm_url} in {where}"
        + (f", both processes at SCHED_FIFO priority {rt_priority}" if rt_priority else ""))
    control, control_thread = _start(["control", *common[:-2], "--log", str(log), "--out",
                                      str(out)], out / "control.out", say)
    robot, robot_thread = _start(["robot", *common], out / "robot.out", say)
    robot_status = robot.wait()
    robot_thread.join()
    if robot_status != 0:
        control.terminate()
    control_status = control.wait()
    control_thread.join()
    exits = f"the robot exited with {robot_status}, the controller with {control_status}"
    if not (out / f"{name}_robot.json").exists() or not (out / f"{name}_control.json").exists():
        raise WireError(f"wire: {exits} before writing their outputs (their lines above, and "
                        f"in {out}/robot.out, {out}/control.out)")
    if robot_status != 0 or control_status != 0:
        say(f"wire: {exits}; comparing what they ran")

    robot_report = json.loads((out / f"{name}_robot.json").read_text())
    control_report = json.loads((out / f"{name}_control.json").read_text())
    series = np.load(out / f"{name}_robot_timeseries.npz")
    steps = np.load(out / f"{name}_control_steps.npz")

    replayed = replay(log, scenario_from_yaml(scenario_file.read_text()))
    say(replayed.line())

    say("wire: the same loop in process (sensors.delay_samples + 1) ...")
    reference = simulate(reference_scenario(s))
    t = series["t"]
    same_times = np.array_equal(reference.t, t)
    identical = bool(same_times and np.array_equal(reference.q, series["q"]))
    wire_rms, reference_rms = _rms_norm(robot_report["metrics"]), _rms_norm(reference.metrics)
    difference = wire_rms / reference_rms - 1.0
    comparison = {
        "reference_delay_samples": s.sensors.delay_samples + 1,
        "ee_rms_error_norm_m": {"wire": wire_rms, "in_process": reference_rms},
        "relative_difference": difference,
        "identical_to_in_process": identical,
    }
    if same_times:
        comparison["max_state_difference"] = float(np.abs(reference.q - series["q"]).max())
    say(f"wire: RMS error norm {wire_rms * 1e3:.4f} mm on the wire, {reference_rms * 1e3:.4f} mm "
        f"in process with {comparison['reference_delay_samples']} sample(s) of delay: "
        f"{100 * difference:+.3g} %" + (" (the same run bit for bit)" if identical else ""))

    period = s.controller.sample_period_s
    T = series["t"]
    slack = (series["applied_s"] - series["arrived_s"])[1:len(T) - 1]
    timing = {"t_step": steps["sequence"] * period, "step_s": steps["step_s"],
              "t_slack": np.arange(1, len(T) - 1) * period, "slack_s": slack}
    figure = save_figure(plot_wire_timing({name: timing}, period_s=period,
                                          title=f"{name} on the wire"), out / "wire_timing")
    report = {
        "scenario": name,
        "lcm_url": lcm_url,
        "realtime_rate": realtime_rate,
        "rt_priority": rt_priority,
        "controller": control_report,
        "robot": robot_report["wire"],
        "metrics": robot_report["metrics"],
        "in_process_metrics": reference.metrics,
        "comparison": comparison,
        "replay": {"identical": replayed.identical, "line": replayed.line(),
                   "commands": replayed.replayed_commands},
        "exit_status": {"robot": robot_status, "control": control_status},
        "files": [str(p) for p in (scenario_file, log, *figure)],
    }
    (out / "wire.json").write_text(json.dumps(report, indent=2) + "\n")
    say(f"wrote {out / 'wire.json'}, {figure[0]}")
    return report
