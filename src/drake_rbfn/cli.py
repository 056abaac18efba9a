"""The ``drake-rbfn`` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _cmd_demo(args) -> int:
    import numpy as np
    from pydrake.systems.analysis import SimulatorConfig

    from .demo import run_pd_demo

    print(
        f"PD-driven motion of the five-bar: plant={args.plant}, time step={args.time_step} s, "
        f"duration={args.duration} s ...",
        flush=True,
    )
    result = run_pd_demo(
        plant=args.plant,
        time_step_s=args.time_step,
        duration_s=args.duration,
        simulator_config=SimulatorConfig(),
    )
    q_a = result.q_active
    print(f"  samples: {result.t.size}, wall time: {result.wall_time_s:.2f} s")
    print(f"  final active angles: {np.degrees(q_a[-1]).round(3).tolist()} deg")
    print(f"  max loop-closure error: {result.loop_closure_error_m.max():.3e} m")
    return 0


def _cmd_reproduce(args) -> int:
    from .reproduce import reproduce

    summary = reproduce(args.out, plant=args.plant, jobs=args.jobs, figures=not args.no_figures)
    print(f"total wall time {summary['total_wall_time_s']:.1f} s")
    print((args.out / "summary.md").read_text())
    return 0


def _cmd_simulate(args) -> int:
    import json

    import numpy as np

    from .scenario import load_scenario, validate_scenario
    from .simulate import simulate

    scenario = load_scenario(args.scenario)
    if args.plant:
        scenario.plant.kind = args.plant
    if args.time_step:
        scenario.plant.time_step_s = args.time_step
    if args.duration:
        scenario.duration_s = args.duration
    validate_scenario(scenario)
    print(f"simulating {scenario.name} ({scenario.controller.kind} on the {scenario.plant.kind} "
          f"plant, {scenario.duration_s} s) ...", flush=True)
    result = simulate(scenario, progress=lambda f: print(f"  {100 * f:3.0f} %", flush=True))
    args.out.mkdir(parents=True, exist_ok=True)
    series = {
        name: getattr(result, name)
        for name in ("t", "q", "v", "q_a", "v_a", "q_d", "v_d", "p", "p_d", "tau",
                     "loop_closure_error_m")
    }
    series.update(result.tau_parts)
    if result.rbfn_parameters is not None:
        series["rbfn_t"] = result.rbfn_t
        series["rbfn_parameters"] = result.rbfn_parameters
    np.savez_compressed(args.out / f"{scenario.name}_timeseries.npz", **series)
    metrics = {**result.metrics, "simulator_stats": result.stats, "scenario": scenario.name}
    (args.out / f"{scenario.name}_metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    m = result.metrics
    print(f"  RMS e over window: x {1e3 * m['ee_rms_error_m']['x']:.3f} mm, "
          f"y {1e3 * m['ee_rms_error_m']['y']:.3f} mm; wall {m['wall_time_s']:.1f} s")
    print(f"wrote {args.out / (scenario.name + '_timeseries.npz')} and the metrics JSON")
    return 0


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a value > 0")
    return value


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drake-rbfn",
        description="Adaptive RBFN tracking control of parallel manipulators (Le & Kang 2014).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser(
        "demo", help="run a PD-driven motion of a plant and print the loop-closure error"
    )
    demo.add_argument("--plant", choices=["sap", "reduced"], default="sap")
    demo.add_argument("--time-step", type=_positive_float, default=1e-3, help="SAP step, s")
    demo.add_argument("--duration", type=_positive_float, default=2.0, help="simulated time, s")
    demo.set_defaults(func=_cmd_demo)

    rep = sub.add_parser(
        "reproduce",
        help="run the paper's six cases; write summary.json, summary.md and figures/",
    )
    rep.add_argument("--out", type=Path, default=Path("out/reproduction"), help="output folder")
    rep.add_argument("--plant", choices=["sap", "reduced"], default="sap")
    rep.add_argument("--jobs", type=int, default=None, help="worker processes (default: 2)")
    rep.add_argument("--no-figures", action="store_true", help="skip the figures")
    rep.set_defaults(func=_cmd_reproduce)

    sim = sub.add_parser(
        "simulate", help="run one scenario (a name or a YAML path); write time series + metrics"
    )
    sim.add_argument("scenario", help="scenario name (e.g. circle_full) or YAML file")
    sim.add_argument("--plant", choices=["sap", "reduced"], default=None)
    sim.add_argument("--time-step", type=_positive_float, default=None, help="SAP step, s")
    sim.add_argument("--duration", type=_positive_float, default=None, help="simulated time, s")
    sim.add_argument("--out", type=Path, default=Path("out"), help="output folder")
    sim.set_defaults(func=_cmd_simulate)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as error:  # bad input: one line, no traceback
        print(f"drake-rbfn: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
