"""Does full tuning (centres and widths adapting) pay beside the tuned weights-only network?

Runs ``{path}_rbfn_tuned`` (weights only) and ``{path}_rbfn_tuned_full`` with the centre and
width learning rates set to each value of ``--rates`` (the same for both), on the SAP plant,
and prints the end-effector RMS error norm over [0.5 s, T], the peak torques and the wall time.
Every other setting is the scenario's.

    python scripts/full_tuning_study.py [--duration 10] [--rates 0.1 1 10] [--paths circle linear]
"""

from __future__ import annotations

import argparse
import json
import math

from drake_rbfn import load_scenario, simulate


def row(name: str, result) -> dict:
    m = result.metrics
    return {
        "case": name,
        "ee_rms_error_norm_mm": 1e3 * math.hypot(*m["ee_rms_error_m"].values()),
        "peak_torque_Nm": m["peak_torque_Nm"],
        "wall_time_s": m["wall_time_s"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=None, help="s (default: scenario's)")
    parser.add_argument("--rates", type=float, nargs="+", default=[0.1, 1.0, 10.0])
    parser.add_argument("--paths", nargs="+", default=["circle", "linear"])
    parser.add_argument("--json", default=None, help="also write the rows to this file")
    args = parser.parse_args()
    rows = []
    for path in args.paths:
        cases = [(f"{path}_rbfn_tuned", None)]
        cases += [(f"{path}_rbfn_tuned_full", rate) for rate in args.rates]
        for name, rate in cases:
            s = load_scenario(name)
            if args.duration is not None:
                s.duration_s = args.duration
            label = name
            if rate is not None:
                s.controller.rbfn.learning_rate_centres = [rate, rate]
                s.controller.rbfn.learning_rate_sigmas = [rate, rate]
                label = f"{name} (Gamma_c = Gamma_sigma = {rate:g})"
            try:
                r = row(label, simulate(s))
            except Exception as error:  # a diverged or failed variant is a result too
                r = {"case": label, "error": f"{type(error).__name__}: {error}"}
            rows.append(r)
            if "error" in r:
                print(f"{label}: {r['error']}", flush=True)
            else:
                print(f"{label}: RMS norm {r['ee_rms_error_norm_mm']:.4f} mm, peak torque "
                      f"{', '.join(f'{x:.2f}' for x in r['peak_torque_Nm'])} N m, "
                      f"wall {r['wall_time_s']:.1f} s", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
