"""The encoder-quantisation floor of the tracking error, per path: what a controller holding
the measured angles cannot beat.

    python scripts/encoder_floor.py [--bits 16] [--cases circle_ctc linear_ctc]

An encoder of N bits reads each active joint to within a count, 2 pi / 2^N rad: its rounding
error is uniform over a count, of standard deviation LSB / sqrt(12), independent from joint
to joint. A controller acts on the measured angles, so the angles it holds are off by that
error at best, and the task point by ``J_x dq`` (``J_x`` the task Jacobian, ``x = J_x q_a``
to first order): its RMS over the path is

    floor = LSB / sqrt(12) * sqrt(mean over the path of trace(J_x J_x^T))

(the path sampled at 1001 times, the task coordinates in m). Printed per case in mm, beside
the computed-torque RMS a 10x advantage would need to be measurable: ten times the floor
(docs/hardware.md, "Against the targets"). An estimator that averages counts over the motion
can go below it; none of ours is designed to.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from drake_rbfn import load_mechanism, load_scenario
from drake_rbfn.diagram import make_path


def floor_m(scenario, bits: int, samples: int = 1001) -> float:
    """The floor (m) of ``scenario``'s path for an encoder of ``bits`` bits."""
    mech = load_mechanism(scenario.mechanism)
    path = make_path(scenario)
    lsb = 2.0 * math.pi / 2**bits
    traces = []
    for t in np.linspace(0.0, scenario.duration_s, samples):
        q = mech.plant_positions_for_point(path.evaluate(float(t))[0])
        J = mech.numeric_kinematics.task_jacobian(q)[mech.translation_index]
        traces.append(float(np.trace(J @ J.T)))
    return lsb / math.sqrt(12.0) * math.sqrt(float(np.mean(traces)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bits", type=int, default=16)
    parser.add_argument("--cases", nargs="+", default=["circle_ctc", "linear_ctc"])
    args = parser.parse_args()
    for case in args.cases:
        s = load_scenario(case)
        floor = floor_m(s, args.bits)
        print(f"{case}: {args.bits}-bit encoder floor {1e3 * floor:.4g} mm RMS over the path "
              f"({s.duration_s:g} s); a 10x advantage needs computed torque above "
              f"{1e4 * floor:.4g} mm")


if __name__ == "__main__":
    main()
