"""The ``drake-rbfn`` command line."""

from __future__ import annotations

import argparse
import sys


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
