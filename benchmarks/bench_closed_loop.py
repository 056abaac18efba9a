"""Benchmark: the closed loop against the plant's own cost, block by block.

Run:  python benchmarks/bench_closed_loop.py [--case circle_full] [--duration 10] [--repeat 3]
      python benchmarks/bench_closed_loop.py --mechanisms [--duration 2] [--repeat 1]

Reports, on this machine, in one run:
* the wall time of the case on the SAP plant (1 ms) and on the reduced plant;
* the floor: the SAP plant stepped for the same time with zero torque (bare, and with its
  friction and disturbance blocks), and the ratio closed loop / floor;
* the floor with continuous state: the same plant run plus a C++ ``Integrator`` as large as the
  case's RBFN state, fed zeros, under the case's error-controlled integrator: what stepping a
  continuous state between the plant's discrete steps costs with no Python at all;
* the hollow loop: the same diagram with every Python callback of the controller replaced by
  one that evaluates the same input ports and writes zeros (the plant's friction and
  disturbance blocks, part of the floor, stay real). It is what the controller's block
  structure costs in pydrake before any arithmetic (Python crossings, input evaluation, the
  integrator's three stages per plant step);
* per Python LeafSystem callback: evaluations per simulated second and exclusive cost per
  evaluation (us; time inside the callback minus the time of other timed callbacks it
  triggers through its input ports), so the hot spots are visible.

With ``--mechanisms``: only the wall time per simulated second of each mechanism's ready
scenarios (:data:`MECHANISM_CASES`: the five-bar's circle, the 3-RRR's circle, the Delta's
helix; CTC and the fully tuned RBFN) on both plants.

The per-block timing wraps the callbacks (class attributes patched before the diagram is
built), which adds ~1 us per call; the wall times above are measured without it.
"""

import argparse
import os
import platform
import time
from collections import defaultdict

import numpy as np

from drake_rbfn.demo import run_pd_demo
from drake_rbfn.scenario import load_scenario
from drake_rbfn.simulate import simulate

MECHANISM_CASES = (
    "circle_ctc", "circle_full",
    "three_rrr_circle_ctc", "three_rrr_circle_full",
    "delta_helix_ctc", "delta_helix_full",
)


def _per_mechanism(duration: float, repeat: int) -> None:
    """Wall time per simulated second of each ready scenario, on both plants (best of
    ``repeat``), with its RMS error over the window (translation, mm)."""
    print(f"\nwall time per simulated second ({duration} s runs, metrics over the last half; "
          f"best of {repeat})")
    print(f"  {'case':24s} {'mechanism':10s} {'SAP s/s':>8s} {'reduced s/s':>12s} "
          f"{'SAP rms mm':>11s} {'red. rms mm':>12s} {'SAP gap m':>10s}")
    for case in MECHANISM_CASES:
        row = {}
        for plant in ("sap", "reduced"):
            best = None
            for _ in range(max(1, repeat)):
                s = load_scenario(case)
                s.plant.kind = plant
                s.duration_s = duration
                s.metric_window_start_s = duration / 2
                r = simulate(s)
                if best is None or r.metrics["wall_time_s"] < best.metrics["wall_time_s"]:
                    best = r
            rms = np.linalg.norm(list(best.metrics["ee_rms_error_m"].values()))
            row[plant] = (best.metrics["wall_time_s"] / duration, 1e3 * rms,
                          best.metrics["max_loop_closure_error_m"])
        print(f"  {case:24s} {s.mechanism:10s} {row['sap'][0]:8.2f} {row['reduced'][0]:12.2f} "
              f"{row['sap'][1]:11.4f} {row['reduced'][1]:12.4f} {row['sap'][2]:10.2e}")


def _wall(case: str, plant: str, duration: float) -> tuple[float, dict]:
    s = load_scenario(case)
    s.plant.kind = plant
    s.duration_s = duration
    r = simulate(s)
    return r.metrics["wall_time_s"], r.stats


def _bare_sap_floor(duration: float) -> float:
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from drake_rbfn import FiveBar
    from drake_rbfn.mechanism import make_discrete_plant
    from drake_rbfn.plants import initial_state

    bar = FiveBar.paper()
    builder = DiagramBuilder()
    plant, _ = make_discrete_plant(builder, bar.urdf_text, time_step_s=1e-3)
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(2)))
    builder.Connect(zero.get_output_port(), plant.get_actuation_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    q, _ = initial_state(bar, [0.066, 0.16])
    plant.SetPositions(plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), q)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    return time.perf_counter() - start


def _integrated_floor(case: str, duration: float) -> float:
    """Wall time of the zero-torque plant run plus a zero-input C++ Integrator of the case's
    RBFN state size, under the case's simulator configuration (no Python in the loop)."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, Integrator

    from drake_rbfn import FiveBar
    from drake_rbfn.plants import add_plant, initial_state

    s = load_scenario(case)
    bar = FiveBar.paper(com_scale=s.plant.com_scale)
    builder = DiagramBuilder()
    plant = add_plant(builder, bar, kind="sap", time_step_s=s.plant.time_step_s,
                      friction=s.plant.friction, disturbance=s.plant.disturbance)
    na = len(plant.active_index)
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(na)))
    builder.Connect(zero.get_output_port(), plant.actuation_port)
    if s.controller.kind != "ctc":  # W, c (two coordinates) and sigma of Na networks
        size = 4 * s.controller.rbfn.num_units * na
        rate = builder.AddSystem(ConstantVectorSource(np.zeros(size)))
        state = builder.AddSystem(Integrator(size))
        builder.Connect(rate.get_output_port(), state.get_input_port())
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(s.simulator, simulator)
    plant.set_initial_state(simulator.get_mutable_context(), *initial_state(bar, s.initial_point_m))
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    return time.perf_counter() - start


class _Timer:
    """Exclusive-time accounting for nested callbacks."""

    def __init__(self):
        self.calls = defaultdict(int)
        self.exclusive = defaultdict(float)
        self._stack = []

    def wrap(self, name, function):
        def timed(*args, **kwargs):
            start = time.perf_counter()
            self._stack.append(0.0)
            try:
                return function(*args, **kwargs)
            finally:
                inner = self._stack.pop()
                elapsed = time.perf_counter() - start
                self.calls[name] += 1
                self.exclusive[name] += elapsed - inner
                if self._stack:
                    self._stack[-1] += elapsed

        return timed


def _callbacks():
    """(class, attribute, function) of every Python output/derivative callback of the blocks."""
    from drake_rbfn.systems import (
        disturbance,
        joint_friction,
        nominal_dynamics,
        pd_feedback,
        rbfn_bank,
        reduced_plant,
        trajectory_source,
    )

    found = []
    for module in (trajectory_source, nominal_dynamics, rbfn_bank, pd_feedback, joint_friction,
                   disturbance, reduced_plant):
        for cls in vars(module).values():
            if not (isinstance(cls, type) and cls.__module__ == module.__name__):
                continue
            for attr, value in list(vars(cls).items()):
                is_callback = attr.startswith("_calc") or attr == "DoCalcTimeDerivatives"
                if callable(value) and is_callback:
                    found.append((cls, attr, value))
    return found


def _hollow(function):
    """A callback with ``function``'s signature that evaluates every input port, writes zeros."""
    derivative = function.__name__ == "DoCalcTimeDerivatives"

    def hollow(self, *args):
        context, output = args[-2], args[-1]
        for k in range(self.num_input_ports()):
            port = self.get_input_port(k)
            if port.HasValue(context):
                port.Eval(context)
        if derivative:
            output.get_mutable_vector().SetZero()
        else:
            output.SetZero()

    return hollow


def _hollow_loop(case: str, duration: float) -> float:
    """Wall time of ``case`` on SAP with every Python callback hollowed (see module doc)."""
    plant_side = ("ReducedPlant", "JointFriction", "StepDisturbance")
    patched = [(cls, attr, value) for cls, attr, value in _callbacks()
               if cls.__name__ not in plant_side]
    for cls, attr, value in patched:
        setattr(cls, attr, _hollow(value))
    try:
        s = load_scenario(case)
        s.plant.kind = "sap"
        s.duration_s = duration
        return simulate(s).metrics["wall_time_s"]
    finally:
        for cls, attr, value in patched:
            setattr(cls, attr, value)


def _per_block(case: str, plant: str, duration: float) -> None:
    timer = _Timer()
    patched = _callbacks()
    for cls, attr, value in patched:
        setattr(cls, attr, timer.wrap(f"{cls.__name__}.{attr}", value))
    try:
        s = load_scenario(case)
        s.plant.kind = plant
        s.duration_s = duration
        r = simulate(s)
    finally:
        for cls, attr, value in patched:
            setattr(cls, attr, value)
    print(f"\nper-block cost, {case} on {plant} ({duration} s simulated; "
          f"{r.stats['integrator_steps']} integrator steps, "
          f"{r.stats['derivative_evaluations']} derivative evaluations)")
    print(f"  {'callback':48s} {'evals/sim s':>12s} {'us/eval':>9s} {'share':>7s}")
    total = sum(timer.exclusive.values())
    for name in sorted(timer.exclusive, key=timer.exclusive.get, reverse=True):
        calls = timer.calls[name]
        print(f"  {name:48s} {calls / duration:12.0f} {1e6 * timer.exclusive[name] / calls:9.1f} "
              f"{timer.exclusive[name] / r.metrics['wall_time_s']:7.1%}")
    print(f"  Python callbacks in total: {total:.2f} s of {r.metrics['wall_time_s']:.2f} s wall")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", default="circle_full")
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--repeat", type=int, default=3,
                        help="rounds of floor / closed loop / hollow loop, interleaved (min kept)")
    parser.add_argument("--no-reduced", action="store_true", help="skip the reduced plant")
    parser.add_argument("--mechanisms", action="store_true",
                        help="only the wall time per simulated second of each mechanism's cases")
    args = parser.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; python "
          f"{platform.python_version()}")
    if args.mechanisms:
        _per_mechanism(args.duration, args.repeat)
        return
    d = args.duration
    runs = defaultdict(list)
    stats = None
    # interleaved rounds, so that a slow phase of the machine hits every measurement alike;
    # each figure is the fastest round (the least disturbed), the spread shows the noise
    for _ in range(max(1, args.repeat)):
        runs["bare"].append(_bare_sap_floor(d))
        runs["floor"].append(run_pd_demo(plant="sap", duration_s=d, zero_torque=True).wall_time_s)
        runs["integrated"].append(_integrated_floor(args.case, d))
        wall, stats = _wall(args.case, "sap", d)
        runs["sap"].append(wall)
        runs["hollow"].append(_hollow_loop(args.case, d))
    best = {k: min(v) for k, v in runs.items()}

    def spread(k):
        return f"(best of {len(runs[k])}; slowest {max(runs[k]):.2f} s)"

    bare, floor, sap, hollow = (best[k] for k in ("bare", "floor", "sap", "hollow"))
    print(f"floor: bare SAP plant, zero torque, {d} s: {bare:.2f} s wall {spread('bare')}")
    print(f"floor: SAP plant + friction + disturbance, zero torque, {d} s: {floor:.2f} s wall "
          f"{spread('floor')}")
    integrated = best["integrated"]
    print(f"floor + a zero-input C++ Integrator of the RBFN state's size under the case's "
          f"integrator, {d} s: {integrated:.2f} s wall {spread('integrated')} "
          f"(x{integrated / floor:.1f} the plant floor)")
    print(f"{args.case} on SAP (1 ms), {d} s: {sap:.2f} s wall {spread('sap')}  "
          f"(x{sap / floor:.1f} the plant floor, x{sap / bare:.1f} the bare plant); {stats}")
    print(f"{args.case} hollowed (same diagram, Python callbacks evaluate their inputs and "
          f"write zeros), {d} s: {hollow:.2f} s wall {spread('hollow')} "
          f"(x{hollow / floor:.1f} the plant floor)")
    if not args.no_reduced:
        reduced, rstats = _wall(args.case, "reduced", d)
        print(f"{args.case} on the reduced plant, {d} s: {reduced:.2f} s wall; {rstats}")
    _per_block(args.case, "sap", d)


if __name__ == "__main__":
    main()
