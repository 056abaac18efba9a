"""Where the hardware profile leaves the controllers: each joint's loop margin, and the sensing
sweep's changes of the profile.

A thin report on :mod:`drake_rbfn.loop_design` (the model: its docstring and
docs/hardware.md, "Designed for the loop"): each joint's discrete-time loop with the
sampling, the delay, the velocity estimate and the current loop, over the joint's inertia
range along the path, with the adaptive terms in it (Slotine-Li's estimate and the network's
weights act as an integral of r). For each case and joint: the crossover (rad/s) and the
phase margin under the profile, and the margin for the sweep's changes of it (delay 0 and 2,
4 kHz, a 400 Hz filter, a velocity sensor); in brackets the margin without the adaptation. A
negative margin, or a "!", means the linear loop is unstable: on the plant the torque limits
turn it into a saturated oscillation. ``drake-rbfn design`` designs gains for a margin.

    python scripts/loop_margin.py [--profile hardware] [--cases circle_ctc,...]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from drake_rbfn import loop_design
from drake_rbfn.diagram import loop_margins, make_path
from drake_rbfn.mechanisms.mechanism import Mechanism
from drake_rbfn.scenario import load_scenario, resolve_mechanism, validate_scenario

CASES = ("circle_ctc", "circle_rbfn_tuned", "circle_slotine_li", "linear_ctc",
         "linear_rbfn_tuned", "linear_slotine_li")
# (label, changes to the profile's scenario: (section, field, value))
VARIANTS = (
    ("profile", ()),
    ("delay 0", (("sensors", "delay_samples", 0),)),
    ("delay 2", (("sensors", "delay_samples", 2),)),
    ("4 kHz", (("controller", "sample_period_s", 2.5e-4),)),
    ("400 Hz filter", (("sensors", "velocity_filter_hz", [400.0]),)),
    ("velocity sensor", (("sensors", "velocity", "measured"),)),
)


def cell(report: loop_design.LoopReport, joint: int) -> str:
    m = report.margins[joint]
    pd = loop_design.worst_margins(report.loops[joint],
                                   replace(report.gains[joint], adaptation=0.0))
    flag = "" if m.stable else "!"
    return (f"{m.crossover_rad_s:4.0f}, {m.phase_margin_deg:+6.1f}{flag} "
            f"({pd.phase_margin_deg:+.0f})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--profile", default="hardware")
    parser.add_argument("--cases", default=",".join(CASES))
    args = parser.parse_args()
    print(f"{'case':<18} {'joint':<5} | " + " | ".join(f"{label:>21}" for label, _ in VARIANTS))
    for name in args.cases.split(","):
        base = load_scenario(name, profile=args.profile)
        description, file = resolve_mechanism(base.mechanism)
        nominal = Mechanism(description, file, com_scale=base.controller.nominal_com_scale)
        path = make_path(base)
        reports = []
        for _, changes in VARIANTS:
            s = load_scenario(name, profile=args.profile)
            for section, field, value in changes:
                setattr(getattr(s, section), field, value)
            if s.plant.kind == "sap" and s.controller.sample_period_s < s.plant.time_step_s:
                s.plant.time_step_s = s.controller.sample_period_s
            validate_scenario(s)
            reports.append(loop_margins(s, nominal, path))
        for j, joint in enumerate(nominal.active_joints):
            print(f"{name:<18} {joint:<5} | "
                  + " | ".join(f"{cell(r, j):>21}" for r in reports))


if __name__ == "__main__":
    main()
