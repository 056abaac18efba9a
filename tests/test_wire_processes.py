"""The robot and the controller as two real-time processes over UDP multicast, each test in a
private network namespace of its own (``unshare -n``, as root; loopback up, multicast routed
on it), so that no packet reaches the machine's network.

Skipped, with the reason, where no namespace can be made (not root, no ``unshare`` or ``ip``,
or a container that forbids it). The processes run under SCHED_FIFO where the system allows
it (``--rt-priority 50``): on a machine shared with other work, a process of ordinary
priority can wait 10 ms for a core, which the robot's watchdog rightly takes for a dead
controller.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import signal
import subprocess
import sys

import numpy as np
import pytest

URL = "udpm://239.255.76.67:7667?ttl=0"
NAMESPACE = "ip link set lo up && ip route add 224.0.0.0/4 dev lo"


@pytest.fixture(scope="module")
def private_network() -> str:
    """Skip unless this process may make network namespaces; the ``--rt-priority`` to run
    the processes at ("50" where SCHED_FIFO is allowed, else "0")."""
    if os.geteuid() != 0:
        pytest.skip("two-process wire tests need root (unshare -n makes the private network)")
    for tool in ("unshare", "ip"):
        if shutil.which(tool) is None:
            pytest.skip(f"two-process wire tests need {tool} (util-linux, iproute2)")
    done = subprocess.run(["unshare", "-n", "sh", "-c", NAMESPACE], capture_output=True,
                          text=True)
    if done.returncode != 0:
        pytest.skip(f"no private network namespace here: {done.stderr.strip()}")
    try:
        allowed = subprocess.run([sys.executable, "-c", "import os; os.sched_setscheduler(0, "
                                  "os.SCHED_FIFO, os.sched_param(50))"]).returncode == 0
    except OSError:
        allowed = False
    return "50" if allowed else "0"


def drake_rbfn(*args: str) -> list[str]:
    return [sys.executable, "-m", "drake_rbfn.cli", *args]


def test_one_command_starts_both_processes_and_compares_with_the_in_process_loop(
        private_network, tmp_path):
    """``drake-rbfn wire`` from nothing: its own namespace, both processes, the log replayed
    bit for bit, the in-process loop beside it, wire.json and the figure written."""
    done = subprocess.run(drake_rbfn("wire", "circle_ctc", "--sample-period", "0.001",
                                     "--duration", "0.5", "--rt-priority", private_network, "--out",
                                     str(tmp_path)),
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    report = json.loads((tmp_path / "wire.json").read_text())
    assert report["lcm_url"] == URL
    assert report["replay"]["identical"]
    assert "replay: 501 commands from 501 statuses, every one the logged command bit for bit" \
        in done.stdout
    assert report["robot"]["samples"] == 500 and report["controller"]["steps"] == 501
    assert report["robot"]["stale_fraction"] < 0.2, report["robot"]
    assert report["comparison"]["reference_delay_samples"] == 1
    assert (tmp_path / "wire_timing.png").stat().st_size > 0
    assert done.stdout.splitlines()[-1].startswith("wire: ")


def test_the_controller_killed_the_robot_applies_zero_torque_within_the_watchdog_time(
        private_network, tmp_path):
    """Both processes in one namespace; the controller is killed (SIGKILL) when the robot
    reports t = 1 s: the robot says so in one line and applies zero torque from the first
    sample at least 10 periods (the watchdog's time) after the last command came, and within
    one period more (plus that sample's own lateness on the robot's schedule)."""
    control_out, pid_file = tmp_path / "control.out", tmp_path / "control.pid"

    common = ["circle_ctc", "--sample-period", "0.001", "--lcm", URL, "--out", str(tmp_path),
              "--rt-priority", private_network]
    script = (f"{NAMESPACE} && {shlex.join(drake_rbfn('control', *common))} "
              f"> {shlex.quote(str(control_out))} 2>&1 & echo $! > {shlex.quote(str(pid_file))}; "
              f"exec {shlex.join(drake_rbfn('robot', *common, '--duration', '1.5'))}")
    robot = subprocess.Popen(["unshare", "-n", "sh", "-c", script], stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
    try:
        lines = []
        while not lines or not lines[-1].startswith("robot: t = 1 of 1.5 s"):
            lines.append(robot.stdout.readline())
            assert lines[-1], ("the robot stopped before t = 1 s", lines)
        os.kill(int(pid_file.read_text()), signal.SIGKILL)
        out, _ = robot.communicate(timeout=60)
    finally:
        robot.kill()
    lines += out.splitlines()
    assert robot.returncode == 0, lines
    watchdog = [line for line in lines if "watchdog at" in line]
    assert len(watchdog) == 1 and "applying zero torque from now on" in watchdog[0], lines
    report = json.loads((tmp_path / "circle_ctc_robot.json").read_text())["wire"]
    series = np.load(tmp_path / "circle_ctc_robot_timeseries.npz")
    k = round(report["watchdog_time_s"] / 1e-3)  # the sample that applied zero torque first
    assert 1.0 < report["watchdog_time_s"] < 1.5
    arrived = series["arrived_s"][:k]
    quiet = series["applied_s"][k] - np.nanmax(arrived)  # since the last command came
    behind = series["applied_s"][k] - (series["applied_s"][0] + k * 1e-3)  # on its schedule
    assert 10e-3 <= quiet <= 10e-3 + 1e-3 + max(behind, 0.0) + 0.2e-3, (quiet, behind)
    np.testing.assert_array_equal(series["tau"][k:], 0.0)
    assert np.all(series["tau"][k - 1] != 0)
