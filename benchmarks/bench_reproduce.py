"""Benchmark: wall time and peak memory of `drake-rbfn reproduce`, plus plant-only runs.

Run:  python benchmarks/bench_reproduce.py [--plant sap|reduced] [--jobs N]

Prints the machine, the wall time of the whole `reproduce` command (a subprocess, as a user
runs it), its peak resident memory, and the wall time of a 10 s plant-only run (zero torque
and PD-driven) at the default 1 ms step: the floor the closed loop is compared with.
"""

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plant", default="sap", choices=["sap", "reduced"])
    parser.add_argument("--jobs", type=int, default=None)
    args = parser.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.processor() or ''}")
    print(f"python {platform.python_version()}")

    from drake_rbfn.demo import run_pd_demo

    for zero in (True, False):
        result = run_pd_demo(plant="sap", time_step_s=1e-3, duration_s=10.0, zero_torque=zero)
        label = "zero torque" if zero else "PD-driven"
        print(f"SAP plant only, 10 s at 1 ms, {label}: {result.wall_time_s:.2f} s wall, "
              f"max loop-closure error {result.loop_closure_error_m.max():.2e} m")

    with tempfile.TemporaryDirectory() as out:
        command = [sys.executable, "-m", "drake_rbfn.cli", "reproduce", "--out", out,
                   "--plant", args.plant]
        if args.jobs:
            command += ["--jobs", str(args.jobs)]
        start = time.perf_counter()
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - start
    peak_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    print(f"drake-rbfn reproduce --plant {args.plant}: {wall:.1f} s wall, "
          f"peak RSS of the largest process {peak_kib / 1024:.0f} MiB")


if __name__ == "__main__":
    main()
