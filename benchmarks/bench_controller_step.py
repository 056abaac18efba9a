"""Benchmark: one control step of each controller Diagram alone, sampled at 1 kHz.

Run:  python benchmarks/bench_controller_step.py [--cases circle_full ...] [--steps 1000]
          [--rounds 3] [--no-blocks] [--foreign] [--json OUT.json]

For every shipped mechanism x controller (:data:`CASES`: the five-bar's circle, the 3-RRR's
circle, the Delta's helix, the vertical five-bar's circle), the controller Diagram of the
scenario (:func:`drake_rbfn.diagram.build_controller`) with ``controller.sample_period_s =
1 ms`` is driven the way a real-time loop would drive it, from measurements recorded first:

1. Record: the scenario's closed loop, sampled at the same period on its own plant (SAP at
   1 ms), simulated for ``--steps`` periods; its log (one sample a period) gives the active
   joints' ``q_a``, ``v_a`` at ``t_k = k T`` and the torque the loop commanded there. With the
   shipped scenarios' ideal sensors these are the station's measurements.
2. Replay, one control step ``k`` timed at a time: set the
   controller context's time to ``t_k`` and its input ports to the recorded measurements
   (``FixedInputPortValue.GetMutableData``: the values fixed once at the start, overwritten in
   place, which invalidates what depends on them), evaluate ``torque_command`` (the sampled
   hold outputs the torque of the inputs of ``t_k`` and the adaptive state ``x_k``), then
   evaluate the Diagram's one periodic discrete update (``EvalUniquePeriodicDiscreteUpdate``:
   the adaptive state's forward-Euler step ``x_{k+1} = x_k + T f(x_k, u_k)``, the holds'
   latches) and write it into the context (``SetDiscreteState``). That is read inputs,
   compute the torque, update the adaptive state: what the closed loop's simulator does with
   the controller at ``t_k``. The replayed torques are compared with the recorded ones (the
   JSON's ``torque_max_abs_diff_Nm``; 0 when the replay is the loop's controller bit for bit).
   Not used: ``CalcForcedDiscreteVariableUpdate`` (it runs the *forced* discrete events only,
   so it skips the blocks' periodic updates, e.g. the RBFN bank's: wrong torques), and a
   ``Simulator`` advanced one period at a time (the same arithmetic, but its event scheduling
   adds its own cost to every step: measured slower).

The loop runs as the wire's controller process runs its own (``drake-rbfn control``): the
objects made so far frozen out of the garbage collector's way and collection off
(:func:`drake_rbfn.wire.realtime.no_collector_pauses`). Each step is timed on two clocks:
the wall clock (``time.perf_counter_ns``), what a
real-time deadline sees, and the thread's CPU time (``time.thread_time_ns``), which leaves out
the time the thread was not running. On a shared machine the wall clock's tail is the other
jobs' time slices (a step preempted waits milliseconds), not the controller; the CPU time's
tail is the controller's own (and a busy machine's slower caches). Each round builds every
controller afresh (its desired-motion tables start empty, as in a run) and replays it from
``t = 0``; the cases' order rotates from round to round. Reported per case and clock: the
median, p99 and max of the step time (us) over the steps, each figure from the fastest round
(the slowest round's in the JSON; p99's printed beside it), against the targets
(:data:`TARGETS_US`). The load average at the start and the end is printed and kept.

The desired motion is tabulated when the controller is built, before the loop (every grid
time of the run: :class:`~drake_rbfn.systems.trajectory_source.DesiredMotion`); a step that
still computed a batch would be counted (``tabulating_steps``, expected 0) and the
``steady_*`` figures leave such steps out (with none, they are the figures themselves; they
stay in the JSON for its format). The stepper's construction evaluates the torque and the
update once (its warm-up: the Context's workspaces and caches), so the first step is a step
like the others; ``max_over_p99`` is the largest step over the p99 of the same round
(target at most :data:`MAX_OVER_P99`). ``--foreign`` adds the robots built outside the
package (:data:`FOREIGN`), written into a temporary folder by the test suite's builders.

Without ``--no-blocks``, one more replay per case with every Python callback of the
controller's blocks wrapped in a timer (class attributes patched before the Diagram is built;
about 1 us per call added): per callback its calls per step and exclusive cost (us per call
and per step; time inside it minus that of the timed callbacks it triggers). The rest of the
step is Drake's framework: C++ evaluation, caching, the event dispatch and the crossings into
Python (``DesiredMotion._tabulate``: the batches above). And one replay with every such
callback hollowed (it evaluates its block's inputs and writes zeros, or leaves the discrete
state): the median step of the Diagram's structure alone, before any arithmetic.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from drake_rbfn.controller import ControllerStepper
from drake_rbfn.diagram import build_controller
from drake_rbfn.scenario import load_scenario
from drake_rbfn.simulate import simulate
from drake_rbfn.wire.realtime import no_collector_pauses

if str(Path(__file__).resolve().parent) not in sys.path:  # run as a script or loaded by path
    sys.path.insert(0, str(Path(__file__).resolve().parent))
from callback_timer import CallbackTimer  # noqa: E402  (the sibling module)

CASES = (
    "circle_ctc", "circle_full", "circle_rbfn_tuned", "circle_slotine_li",
    "three_rrr_circle_ctc", "three_rrr_circle_full", "three_rrr_circle_slotine_li",
    "delta_helix_ctc", "delta_helix_full", "delta_helix_slotine_li",
    "fivebar_vertical_circle_ctc", "fivebar_vertical_circle_full",
    "fivebar_vertical_circle_rbfn_tuned", "fivebar_vertical_circle_slotine_li",
    "fivebar_vertical_circle_weights",
)

# Robots built outside the package (the test suite's own, written into a temporary folder
# by --foreign): the small light five-bar and the three-loop linkage with CAD part frames
# (tests/test_foreign_robots.py, Slotine-Li), and the CAD export of scripts/make_cad_export.py
# (computed torque and Slotine-Li).
FOREIGN = ("tiny_fivebar_circle_slotine_li", "three_loop_circle_slotine_li", "pick_arm_ctc",
           "pick_arm_slotine_li")

PERIOD_S = 1e-3  # s, the controller's sample period (1 kHz)

TARGETS_US = {"fivebar": 150.0}  # us, p99 of a control step, by mechanism
DEFAULT_TARGET_US = 250.0  # us: every other mechanism's controllers, foreign ones included
MAX_OVER_P99 = 3.0  # no step above this many times its case's p99 (CPU clock)

CLOCKS = ("wall", "cpu")  # time.perf_counter_ns, time.thread_time_ns


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected an integer >= 1")
    return value


def write_foreign(folder: Path) -> dict[str, Path]:
    """The :data:`FOREIGN` robots' scenarios written into ``folder``: name -> scenario path."""
    root = Path(__file__).resolve().parents[1]
    for sub in ("tests", "scripts"):
        if str(root / sub) not in sys.path:
            sys.path.insert(0, str(root / sub))
    import make_cad_export

    from test_foreign_robots import three_loop_scenario, tiny_fivebar_scenario

    ctc = make_cad_export.prepare(folder)
    sl = ctc.with_name("pick_arm_slotine_li.yaml")
    sl.write_text(ctc.read_text().replace(
        "  kind: ctc\n", "  kind: slotine_li\n  slotine_li: {friction_columns: true, "
        "bias_column: true, coulomb_max_Nm: 0.1, viscous_max_Nms: 0.05, bias_max_Nm: 0.4}\n"))
    return {"tiny_fivebar_circle_slotine_li": tiny_fivebar_scenario(folder),
            "three_loop_circle_slotine_li": three_loop_scenario(folder),
            "pick_arm_ctc": ctc, "pick_arm_slotine_li": sl}


def record(case: str, steps: int, path=None) -> dict:
    """The closed loop of ``case`` sampled at :data:`PERIOD_S`, ``steps`` periods long: the
    scenario and, per period (rows), ``q_a`` (rad), ``v_a`` (rad/s) and ``tau`` (N m)."""
    s = load_scenario(path or case)
    s.name = case
    s.controller.sample_period_s = PERIOD_S
    s.duration_s = steps * PERIOD_S
    s.metric_window_start_s = 0.0
    s.log_period_s = PERIOD_S
    start = time.perf_counter()
    run = simulate(s)
    wall = time.perf_counter() - start
    if not np.allclose(run.t[:steps], np.arange(steps) * PERIOD_S, rtol=0, atol=1e-12):
        raise ValueError(f"{case}: the log's times {run.t[:3]}...: expected one a period from 0")
    return {"scenario": s, "q_a": run.q_a[:steps], "v_a": run.v_a[:steps],
            "tau": run.tau[:steps], "wall_s": wall}


def replay(recorded: dict, on_ready=None) -> dict:
    """Drive a fresh controller Diagram of the recorded scenario from the recorded
    measurements, one control step a period (module docstring). Returns per step (rows):
    ``wall`` and ``cpu``, its wall and CPU time (s), ``tau`` the torque (N m), and
    ``tabulated``, whether the desired motion computed a batch of its table in that step."""
    from drake_rbfn.systems.trajectory_source import DesiredMotion

    batches = []  # one entry per batch tabulated (the wrapper runs only when one is)
    tabulate = DesiredMotion._tabulate

    def counted(self, b):
        batches.append(b)
        return tabulate(self, b)

    s = recorded["scenario"]
    stepper = ControllerStepper(build_controller(s), recorded["q_a"][0])
    if on_ready is not None:  # built and warmed up: what follows is the loop
        on_ready()
    q_a, v_a = recorded["q_a"], recorded["v_a"]
    steps = len(q_a)
    wall, cpu = np.empty(steps), np.empty(steps)
    taus = np.empty((steps, stepper.num_active))
    tabulated = np.zeros(steps, dtype=bool)
    clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
    step = stepper.step
    DesiredMotion._tabulate = counted
    try:
        # as the wire's controller process runs its loop (drake-rbfn control): the objects
        # made so far frozen and the garbage collector off, so no collection lands in a step
        with no_collector_pauses():
            for k in range(steps):
                before = len(batches)
                cpu_start = cpu_clock()
                start = clock()
                tau = step(k * PERIOD_S, q_a[k], v_a[k])
                wall[k] = clock() - start
                cpu[k] = cpu_clock() - cpu_start
                taus[k] = tau
                tabulated[k] = len(batches) > before
    finally:
        DesiredMotion._tabulate = tabulate
    return {"wall": 1e-9 * wall, "cpu": 1e-9 * cpu, "tau": taus, "tabulated": tabulated}


STATISTICS = ("median_us", "p99_us", "max_us", "first_step_us", "steady_median_us",
              "steady_p99_us", "steady_max_us")


def step_statistics(times_s: np.ndarray, tabulated: np.ndarray) -> dict:
    """Median, p99 and max (us) of the step times, and the first step's; ``steady_*``: the
    same over the steps that tabulated no batch of the desired motion (None if none is left)."""
    us = 1e6 * np.asarray(times_s)
    figures = {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
               "max_us": float(us.max()), "first_step_us": float(us[0])}
    steady = us[~np.asarray(tabulated)]
    for key, value in (("median_us", np.median), ("p99_us", lambda a: np.percentile(a, 99)),
                       ("max_us", np.max)):
        figures[f"steady_{key}"] = float(value(steady)) if steady.size else None
    return figures


CALLBACK_PREFIXES = ("_calc", "_update", "_latch", "_tabulate")


def _callbacks():
    """(class, attribute, function) of every Python callback of the controller's blocks (and
    the desired motion's batch tabulation, the Slotine-Li regressor)."""
    from drake_rbfn.mechanisms.regressor import ActiveJointRegressor
    from drake_rbfn.systems import (
        nominal_dynamics,
        rbfn_bank,
        sample_hold,
        slotine_li,
        trajectory_source,
    )

    found = [(ActiveJointRegressor, "__call__", ActiveJointRegressor.__call__)]
    for module in (trajectory_source, sample_hold, nominal_dynamics, rbfn_bank, slotine_li):
        for cls in vars(module).values():
            if not (isinstance(cls, type) and cls.__module__ == module.__name__):
                continue
            for attr, value in list(vars(cls).items()):
                if callable(value) and attr.startswith(CALLBACK_PREFIXES):
                    found.append((cls, attr, value))
    return found


def per_block(recorded: dict) -> dict:
    """One replay with the blocks' callbacks timed: per callback its calls per step and
    exclusive us per call and per step; the rest of the step is the framework's."""
    timer = CallbackTimer()
    patched = _callbacks()
    for cls, attr, value in patched:
        setattr(cls, attr, timer.wrap(f"{cls.__name__}.{attr}", value))
    try:
        times = replay(recorded, on_ready=timer.reset)["wall"]
    finally:
        for cls, attr, value in patched:
            setattr(cls, attr, value)
    steps = len(times)
    blocks = {}
    for name in sorted(timer.exclusive, key=timer.exclusive.get, reverse=True):
        calls = timer.calls[name]
        blocks[name] = {"calls_per_step": calls / steps,
                        "us_per_call": 1e6 * timer.exclusive[name] / calls,
                        "us_per_step": 1e6 * timer.exclusive[name] / steps}
    step_us = 1e6 * float(np.sum(times)) / steps
    python_us = sum(b["us_per_step"] for b in blocks.values())
    return {"blocks": blocks, "step_mean_us": step_us, "python_us_per_step": python_us,
            "framework_us_per_step": step_us - python_us}


def _hollow(function):
    """A callback with ``function``'s signature that evaluates every input port of its block
    and writes zeros (an output) or leaves the discrete state as it is (an update)."""
    update = not function.__name__.startswith("_calc")

    def hollow(self, context, output):
        for k in range(self.num_input_ports()):
            port = self.get_input_port(k)
            if port.HasValue(context):
                port.Eval(context)
        if not update:
            output.SetZero()

    return hollow


def hollow_step(recorded: dict) -> float:
    """The median step time (us, wall) of a replay with every Python callback of the blocks
    hollowed (:func:`_hollow`): what the Diagram's structure costs before any arithmetic
    (the crossings into Python, the input evaluations, the framework)."""
    patched = [(cls, attr, value) for cls, attr, value in _callbacks()
               if attr.startswith(("_calc", "_update", "_latch"))]
    for cls, attr, value in patched:
        setattr(cls, attr, _hollow(value))
    try:
        wall = replay(recorded)["wall"]
    finally:
        for cls, attr, value in patched:
            setattr(cls, attr, value)
    return 1e6 * float(np.median(wall))


def _print_blocks(case: str, b: dict) -> None:
    print(f"\nper-block cost, {case} (mean step {b['step_mean_us']:.0f} us with the timers; "
          f"hollowed, median {b['hollow_median_us']:.0f} us)")
    print(f"  {'callback':44s} {'calls/step':>10s} {'us/call':>9s} {'us/step':>9s} {'share':>7s}")
    for name, row in b["blocks"].items():
        print(f"  {name:44s} {row['calls_per_step']:10.2f} {row['us_per_call']:9.1f} "
              f"{row['us_per_step']:9.1f} {row['us_per_step'] / b['step_mean_us']:7.1%}")
    print(f"  {'Drake framework (C++, caching, events, crossings)':44s} {'':10s} {'':9s} "
          f"{b['framework_us_per_step']:9.1f} "
          f"{b['framework_us_per_step'] / b['step_mean_us']:7.1%}")


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=list(CASES), help="scenario names")
    parser.add_argument("--steps", type=_positive_int, default=1000,
                        help="control steps recorded and replayed per case (one a period)")
    parser.add_argument("--rounds", type=_positive_int, default=3,
                        help="interleaved rounds of replays (each figure: the fastest round)")
    parser.add_argument("--no-blocks", action="store_true", help="skip the per-block table")
    parser.add_argument("--json", default=None, help="write the figures to this JSON file")
    parser.add_argument("--foreign", action="store_true",
                        help="add the robots built outside the package (FOREIGN)")
    args = parser.parse_args(argv)
    paths = {}
    if args.foreign:
        import tempfile
        import warnings

        warnings.filterwarnings("ignore", message=".*visuals? not found")  # the export's meshes
        paths = write_foreign(Path(tempfile.mkdtemp(prefix="bench_foreign_")))
        args.cases = list(args.cases) + [c for c in FOREIGN if c not in args.cases]
    load_before = os.getloadavg()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; python "
          f"{platform.python_version()}; load average {load_before[0]:.2f} (1 min) at the start",
          flush=True)
    recorded = {}
    for case in args.cases:
        recorded[case] = record(case, args.steps, paths.get(case))
        print(f"recorded {case}: {args.steps} steps of the closed loop sampled at "
              f"{1e3 * PERIOD_S:g} ms in {recorded[case]['wall_s']:.1f} s", flush=True)
    rounds = {clock: defaultdict(list) for clock in CLOCKS}
    torque_diff, tabulating = {}, {}
    # interleaved rounds: a slow phase of the shared machine hits every case alike; the order
    # rotates so that none always runs first
    for k in range(args.rounds):
        order = args.cases[k % len(args.cases):] + args.cases[: k % len(args.cases)]
        for case in order:
            run = replay(recorded[case])
            for clock in CLOCKS:
                rounds[clock][case].append(step_statistics(run[clock], run["tabulated"]))
            tabulating[case] = int(run["tabulated"].sum())
            diff = float(np.abs(run["tau"] - recorded[case]["tau"]).max())
            torque_diff[case] = max(torque_diff.get(case, 0.0), diff)
    load_after = os.getloadavg()
    report = {"machine": platform.machine(), "cores": os.cpu_count(),
              "python": platform.python_version(), "period_s": PERIOD_S, "steps": args.steps,
              "rounds": args.rounds,
              "load_average_1min": {"start": load_before[0], "end": load_after[0]},
              "method": "FixedInputPortValue.GetMutableData, torque_command.Eval, "
                        "EvalUniquePeriodicDiscreteUpdate + SetDiscreteState",
              "cases": {}}
    print(f"\none control step (read inputs, torque, adaptive update), {args.steps} steps a "
          f"case, us; each figure the fastest of {args.rounds} rounds, the slowest in brackets; "
          f"median on the CPU clock; 'max/p99': the largest CPU step over the p99 (target "
          f"<= {MAX_OVER_P99:g}); 'tab.': steps that tabulated the desired motion; load average "
          f"{load_after[0]:.2f} at the end")
    print(f"  {'case':36s} {'median':>6s} {'p99 wall':>14s} {'p99 CPU':>14s} "
          f"{'max/p99':>7s} {'max wall':>8s} {'tab.':>4s} {'target':>6s}  ok? "
          "wall/CPU/max")
    for case in args.cases:
        s = recorded[case]["scenario"]
        target = TARGETS_US.get(s.mechanism, DEFAULT_TARGET_US)
        entry = {"mechanism": s.mechanism, "controller": s.controller.kind,
                 "target_p99_us": target, "record_wall_s": recorded[case]["wall_s"],
                 "torque_max_abs_diff_Nm": torque_diff[case],
                 "tabulating_steps": tabulating[case]}
        for clock in CLOCKS:
            figures = {}
            for key in STATISTICS:
                values = [r[key] for r in rounds[clock][case] if r[key] is not None]
                figures[key] = min(values) if values else None
                figures[key.replace("_us", "_slowest_us")] = max(values) if values else None
            figures["meets_target"] = figures["p99_us"] <= target
            steady = figures["steady_p99_us"]
            figures["meets_target_steady"] = steady is not None and steady <= target
            # the round of the fastest p99: its largest step against that p99
            figures["max_over_p99"] = min(r["max_us"] / r["p99_us"] for r in rounds[clock][case])
            entry[clock] = figures
        report["cases"][case] = entry
        w, c = entry["wall"], entry["cpu"]
        ok = "/".join("yes" if v else "MISS" for v in (
            w["meets_target"], c["meets_target"], c["max_over_p99"] <= MAX_OVER_P99))
        print(f"  {case:36s} {c['median_us']:6.0f} {w['p99_us']:6.0f} ({w['p99_slowest_us']:5.0f})"
              f" {c['p99_us']:6.0f} ({c['p99_slowest_us']:5.0f}) {c['max_over_p99']:7.1f} "
              f"{w['max_us']:8.0f} {tabulating[case]:4d} {target:6.0f}  {ok}")
    worst = max(torque_diff.values())
    print(f"replayed torques against the closed loop's: largest difference {worst:.3g} N m")
    if not args.no_blocks:
        for case in args.cases:
            report["cases"][case]["per_block"] = per_block(recorded[case])
            report["cases"][case]["per_block"]["hollow_median_us"] = hollow_step(recorded[case])
            _print_blocks(case, report["cases"][case]["per_block"])
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)
        print(f"wrote {args.json}")
    return report


if __name__ == "__main__":
    main()
