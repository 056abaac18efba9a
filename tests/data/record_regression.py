"""Record the metrics of the shortened paper cases for tests/test_regression.py.

    PYTHONPATH=src python tests/data/record_regression.py

Simulates the six cases of ``tests/paper_runs.py`` (3 s) on both plants and writes
``tests/data/regression_metrics.json``. Re-record only for a deliberate change of the
numbers (model, controller, integrator or Drake version), and say why in the commit.
"""

from __future__ import annotations

import json
import sys
from importlib.metadata import version
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # tests/, for paper_runs

from paper_runs import CASES, PLANTS, SHORT_S, recorded_metrics, shortened_run  # noqa: E402

OUT = HERE / "regression_metrics.json"


def main() -> None:
    cases = {
        name: {plant: recorded_metrics(shortened_run(name, plant)) for plant in PLANTS}
        for name in CASES
    }
    record = {
        "command": "PYTHONPATH=src python tests/data/record_regression.py",
        "duration_s": SHORT_S,
        "drake": version("drake"),
        "cases": cases,
    }
    OUT.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
