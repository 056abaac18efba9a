"""Record the hardware-profile runs that tests/test_observer.py checks the default estimator by.

    PYTHONPATH=src python tests/data/record_difference_estimator.py

Runs each case under the hardware profile for 0.3 s (the metric window from 0.1 s) with the
default estimator (the filtered difference) and writes
``tests/data/difference_estimator_record.json``: per case the last torque and position and
the sums of the torques and velocities. Record it from the code before a change of the
estimators (so that the test shows the default untouched), and re-record only for a
deliberate change of the numbers, saying why in the commit.
"""

from __future__ import annotations

import json
from pathlib import Path

from drake_rbfn import load_scenario, simulate

OUT = Path(__file__).resolve().parent / "difference_estimator_record.json"
CASES = ("circle_ctc", "linear_rbfn_tuned", "circle_rbfn_tuned_full", "circle_slotine_li",
         "fivebar_vertical_circle_ctc")


def main() -> None:
    record = {}
    for name in CASES:
        s = load_scenario(name, profile="hardware")
        s.duration_s, s.metric_window_start_s = 0.3, 0.1
        r = simulate(s)
        record[name] = {"tau_last": r.tau[-1].tolist(), "q_a_last": r.q_a[-1].tolist(),
                        "tau_sum": r.tau.sum(axis=0).tolist(),
                        "v_a_sum": r.v_a.sum(axis=0).tolist()}
    OUT.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
