"""The leakage bound of law (30): circle_weights with the weight learning rate raised.

Run:  python scripts/learning_rate_study.py [--rates 0.05 5 50 500]

Prints, per Gamma1, the largest network output |y| and the RMS end-effector error; the output
saturates near sum_j R_j^2 <= 1 N m however large Gamma1 is (docs/reproduction.md).
"""

import argparse

import numpy as np

from drake_rbfn.scenario import load_scenario
from drake_rbfn.simulate import simulate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", default="circle_weights")
    parser.add_argument("--rates", type=float, nargs="*", default=[0.05, 5.0, 50.0, 500.0])
    args = parser.parse_args()
    for rate in args.rates:
        s = load_scenario(args.case)
        s.controller.rbfn.learning_rate_weights = [rate, rate]
        r = simulate(s)
        rms = r.metrics["ee_rms_error_m"]
        y = np.abs(r.tau_parts["tau_rbfn"]).max(axis=0)
        print(f"{args.case} Gamma1 = {rate:g}: max |y| = ({y[0]:.3f}, {y[1]:.3f}) N m, "
              f"RMS e = ({1e3 * rms['x']:.3f}, {1e3 * rms['y']:.3f}) mm", flush=True)


if __name__ == "__main__":
    main()
