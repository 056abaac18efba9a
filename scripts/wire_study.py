"""The five-bar's circle with each controller on the wire: the numbers and the figure of
docs/hardware.md, "On the wire".

    python scripts/wire_study.py --out out/wire_study [--duration 10] [--rt-priority 50]
        [--cases circle_ctc,circle_full,...] [--figure docs/figures/wire_timing.png] [--reuse]

Runs ``drake-rbfn wire CASE --sample-period 0.001`` for each case, one after the other (each
in its own private network namespace, which needs root), then writes ``OUT/wire_study.md``
(the table), ``OUT/wire_study.json`` and the figure of every case's step times and
lateness (``--figure``; default ``OUT/wire_timing.png``). The load average before and after
is recorded: the machine is shared.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from drake_rbfn.viz.plots import plot_wire_timing

CASES = ("circle_ctc", "circle_weights", "circle_full", "circle_rbfn_tuned",
         "circle_rbfn_tuned_full", "circle_slotine_li")
PERIOD_S = 1e-3


def run_case(case: str, out: Path, duration: float, rt_priority: int) -> dict:
    folder = out / case
    command = [sys.executable, "-m", "drake_rbfn.cli", "wire", case, "--sample-period",
               str(PERIOD_S), "--duration", str(duration), "--rt-priority", str(rt_priority),
               "--out", str(folder)]
    print(" ".join(command[2:]), flush=True)
    done = subprocess.run(command, capture_output=True, text=True)
    (out / f"{case}.out").write_text(done.stdout + done.stderr)
    print("  " + (done.stdout.strip().splitlines() or ["(no output)"])[-1], flush=True)
    if done.returncode not in (0, 1):
        raise SystemExit(f"{case}: drake-rbfn wire exited with {done.returncode}; see "
                         f"{out / (case + '.out')}")
    return json.loads((folder / "wire.json").read_text())


def timing(case: str, out: Path) -> dict:
    series = np.load(out / case / f"{case}_robot_timeseries.npz")
    steps = np.load(out / case / f"{case}_control_steps.npz")
    n = len(series["t"])
    return {"t_step": steps["sequence"] * PERIOD_S, "step_s": steps["step_s"],
            "t_slack": np.arange(1, n - 1) * PERIOD_S,
            "slack_s": (series["applied_s"] - series["arrived_s"])[1:n - 1]}


def near_tabulation(samples) -> np.ndarray:
    """Whether each sample is within 10 of one whose step tabulates the next batch of the
    desired motion (every 2000 grid times with the five-bar's closed form: 2.3-2.8 ms)."""
    return (np.asarray(samples) % 2000) < 10


def row(case: str, report: dict, steps, out: Path) -> str:
    c, r, cmp = report["controller"], report["robot"], report["comparison"]
    us = 1e6
    sequence = steps["sequence"]
    late = sequence[steps["lateness_s"] > 0]
    at_tabulation = int(np.sum(near_tabulation(late)))
    series = np.load(out / case / f"{case}_robot_timeseries.npz")
    n = len(series["command"]) - 1
    stale = np.flatnonzero(series["command"][:n] != np.arange(n))
    stale_at_tabulation = int(np.sum(near_tabulation(stale)))
    return (f"| {case} | {c['step_median_s'] * us:.0f} / {c['step_p99_s'] * us:.0f} / "
            f"{c['step_max_s'] * us:.0f} | {c['late_steps']} ({100 * c['late_fraction']:.2f} %)"
            f" | {at_tabulation} | {c['lateness_max_s'] * us:.0f} | {r['stale_samples']} "
            f"({100 * r['stale_fraction']:.2f} %) | {stale_at_tabulation} | "
            f"{r['wire_delay_median_s'] * us:.0f} / "
            f"{r['wire_delay_p99_s'] * us:.0f} / {r['wire_delay_max_s'] * us:.0f} | "
            f"{cmp['ee_rms_error_norm_m']['wire'] * 1e3:.4f} | "
            f"{cmp['ee_rms_error_norm_m']['in_process'] * 1e3:.4f} | "
            f"{100 * cmp['relative_difference']:+.3f} % | "
            f"{'yes' if report['replay']['identical'] else 'NO'} |")


HEADER = ("| case | step median / p99 / max [us] | late steps | of them at a tabulation | "
          "lateness max [us] | stale samples | of them at a tabulation | wire delay median / "
          "p99 / max [us] | RMS e wire [mm] | RMS e in process [mm] | difference | replay bit "
          "for bit |\n|---|---|---|---|---|---|---|---|---|---|---|---|")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/wire_study"))
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--rt-priority", type=int, default=50)
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--reuse", action="store_true",
                        help="take the runs already in OUT (their wire.json) instead of running")
    parser.add_argument("--figure", type=Path, default=None,
                        help="the figure's stem or PNG (default OUT/wire_timing.png)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    cases = [c for c in args.cases.split(",") if c]
    load_before = os.getloadavg()
    reports = {case: json.loads((args.out / case / "wire.json").read_text()) if args.reuse
               else run_case(case, args.out, args.duration, args.rt_priority) for case in cases}
    load_after = os.getloadavg()
    steps = {case: np.load(args.out / case / f"{case}_control_steps.npz") for case in cases}
    table = "\n".join([HEADER, *(row(c, reports[c], steps[c], args.out) for c in cases)])
    note = (f"{args.duration:g} s each at 1 kHz, --rt-priority {args.rt_priority}; load average "
            f"{load_before[0]:.2f} before, {load_after[0]:.2f} after")
    if args.reuse and (args.out / "wire_study.json").exists():  # the runs' own sitting
        note = json.loads((args.out / "wire_study.json").read_text())["note"]
    (args.out / "wire_study.md").write_text(f"{note}\n\n{table}\n")
    (args.out / "wire_study.json").write_text(json.dumps(
        {"note": note, "reports": reports}, indent=2) + "\n")
    figure = (args.figure or args.out / "wire_timing.png").with_suffix(".png")
    fig = plot_wire_timing({c: timing(c, args.out) for c in cases}, period_s=PERIOD_S,
                           title="the five-bar's circle on the wire, 1 kHz")
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=150)  # PNG only: the docs' figures are PNG
    paths = [figure]
    print(note)
    print(table)
    print("wrote", args.out / "wire_study.md", *paths)
    return 0


if __name__ == "__main__":
    sys.exit(main())
