"""Benchmark: how long Slotine-Li takes to be ready on robots built outside the package.

Run:  python benchmarks/bench_slotine_li_ready.py [--rounds 3] [--no-compile]
          [--robots pick_arm three_loop] [--json OUT.json]

For each robot (the CAD export of ``scripts/make_cad_export.py``, 8 bodies; the test suite's
three-loop linkage with CAD part frames, 8 bodies), a fresh Python process loads the nominal
model and builds a sampled ``SlotineLiController`` (its regressor's route, its parameters and
box) and evaluates its torque once, timing each part:

* ``load_s``: importing drake_rbfn and loading the mechanism (its URDF, description, checks);
* ``kernel_import_s``: importing the compiled model's module (Numba itself: once per process,
  whatever uses a kernel first);
* ``ready_s``: ``SlotineLiController(...)``: the regressor's route built, or read from the
  disk cache (``DRAKE_RBFN_CACHE``, a folder of this benchmark's own), its map onto the
  compiled model, theta_nominal, the box;
* ``first_call_s``: the first regressor evaluation: in a process, the compiled kernel's
  first call loads it (and Numba's own start-up) from its on-disk cache.

Each robot runs twice per round: with the cache folder emptied first (``first run``) and then
with the entry the first run stored (``from the cache``). The Numba kernels are compiled
before the first round (one process that evaluates them), so the figures are those of an
installed package; their one-time compilation after installation is measured apart
(``compile_s``, with Numba's cache emptied) unless ``--no-compile``. Each figure is the
fastest of the rounds.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGETS_S = {"first run": 2.0, "from the cache": 0.2}  # s, ready_s

CHILD = r"""
import json, sys, time, warnings
warnings.simplefilter("ignore")
t0 = time.perf_counter()
import numpy as np
from drake_rbfn import load_mechanism
from drake_rbfn.systems.slotine_li import SlotineLiConfig, SlotineLiController
mech = load_mechanism(sys.argv[1], com_scale=0.9)
t_load = time.perf_counter()
import drake_rbfn.mechanisms.compiled  # Numba's import: once per process, shared by every kernel
t1 = time.perf_counter()
config = SlotineLiConfig(friction_columns=True, bias_column=True)
controller = SlotineLiController(config, mech, sample_period_s=1e-3)
t2 = time.perf_counter()
q_a = mech.numeric_kinematics.reference_positions[mech.active_q_index]
controller.regressor(q_a, q_a * 0, q_a * 0, q_a * 0)
t3 = time.perf_counter()
print(json.dumps({"load_s": t_load - t0, "kernel_import_s": t1 - t_load,
                  "ready_s": t2 - t1, "first_call_s": t3 - t2,
                  "route": controller.regressor.method,
                  "from_cache": controller.regressor.from_cache,
                  "parameters": controller.regressor.num_parameters,
                  "bodies": mech.plant.num_bodies() - 1}))
"""


def robots(folder: Path) -> dict[str, Path]:
    for sub in ("tests", "scripts"):
        sys.path.insert(0, str(ROOT / sub))
    import make_cad_export

    from test_foreign_robots import three_loop

    scenario = make_cad_export.prepare(folder)
    return {"pick_arm (CAD export)": scenario.parent / "pick_arm.yaml",
            "three_loop (CAD frames)": three_loop(folder)}


def child(description: Path, cache: Path) -> dict:
    env = dict(os.environ, DRAKE_RBFN_CACHE=str(cache))
    out = subprocess.run([sys.executable, "-c", CHILD, str(description)], env=env, check=True,
                         capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def numba_cache_files() -> list[Path]:
    src = ROOT / "src" / "drake_rbfn"
    return [*src.rglob("*.nbi"), *src.rglob("*.nbc")]


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--no-compile", action="store_true",
                        help="skip measuring the kernels' one-time compilation")
    parser.add_argument("--robots", nargs="+", default=None,
                        help="the robots to time (default: all; by their first word)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    folder = Path(tempfile.mkdtemp(prefix="bench_ready_"))
    cases = {name: path for name, path in robots(folder).items()
             if args.robots is None or name.split()[0] in args.robots}
    cache = folder / "cache"
    report = {"load_average_1min": os.getloadavg()[0], "robots": {}}
    if not args.no_compile:  # Numba's cache emptied: the first process compiles every kernel
        for path in numba_cache_files():
            path.unlink()
        first = next(iter(cases.values()))
        shutil.rmtree(cache, ignore_errors=True)
        timing = child(first, cache)
        report["compile_s"] = timing["ready_s"] + timing["first_call_s"]
        print(f"one-time compilation of the kernels (after installation): "
              f"{report['compile_s']:.1f} s")
    else:
        child(next(iter(cases.values())), folder / "warm")  # compiled if it was not
    for name, description in cases.items():
        best = {}
        for _ in range(args.rounds):
            shutil.rmtree(cache, ignore_errors=True)
            for label in ("first run", "from the cache"):
                timing = child(description, cache)
                assert timing["from_cache"] == (label == "from the cache"), timing
                kept = best.get(label)
                if kept is None or timing["ready_s"] < kept["ready_s"]:
                    best[label] = timing
        report["robots"][name] = best
        for label, t in best.items():
            print(f"{name:24s} {label:15s} {t['bodies']} bodies, {t['route']} route, "
                  f"{t['parameters']} parameters: ready {t['ready_s']:.3f} s (target "
                  f"{TARGETS_S[label]:g} s), first call {t['first_call_s']:.3f} s, "
                  f"load {t['load_s']:.2f} s, Numba's import {t['kernel_import_s']:.2f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
        print(f"wrote {args.json}")
    return report


if __name__ == "__main__":
    main()
