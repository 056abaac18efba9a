"""benchmarks/bench_slotine_li_ready.py in a tiny configuration: its report (no timing is
asserted: the machine is shared). The first run builds the route and stores it; the second
reads it back; both give a route and its parameters."""

import importlib.util
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_slotine_li_ready.py"


def test_the_report_has_both_runs_of_the_robot():
    spec = importlib.util.spec_from_file_location("bench_slotine_li_ready", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
        report = module.main(["--rounds", "1", "--no-compile", "--robots", "three_loop"])
    finally:
        sys.modules.pop(spec.name, None)
    (robot,) = report["robots"].values()
    first, cached = robot["first run"], robot["from the cache"]
    assert not first["from_cache"] and cached["from_cache"]
    assert first["route"] == cached["route"] == "per_body"
    assert first["parameters"] == cached["parameters"] > 0 and first["bodies"] == 8
    for timing in (first, cached):
        assert all(timing[k] > 0 for k in ("load_s", "kernel_import_s", "ready_s",
                                           "first_call_s"))
