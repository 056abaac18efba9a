"""The robust tuning studies of docs/tuning.md#robust-tuning: every packaged robust spec
(``scenarios/tuning/robust/``), one after the other, then their summary table.

    python scripts/robust_tuning_studies.py                   # the kept studies, 2 workers
    python scripts/robust_tuning_studies.py --trials 8 --duration 1 \\
        --condition profile --condition "delay 2" \\
        --held-out "500 Hz" --held-out "COM 1.1" --held-out "friction x2" \\
        --held-out "disturbance at 1 s" --work out/robust_small --keep out/robust_small/kept

Each study runs through ``drake-rbfn tune``'s own :func:`~drake_rbfn.studies.tune.tune` (2 local
workers, or ``--scheduler`` for a Dask cluster) in ``WORK/NAME`` (``study.db`` and every output;
the same command again resumes every study where it stopped), and its outputs but the study
itself are copied to ``KEEP/NAME`` (default ``docs/tuning/robust/``). ``KEEP/summary.md``:
per study the trials by outcome, the tuned objective, each condition's and the held-out
aggregates; per path, computed torque against the best adaptive controller on the profile
condition and on every held-out point, against the targets (>= 10x under the profile, >= 3x at
every held-out point).

``--condition`` and ``--held-out`` (repeated, by label) keep only those points of every spec,
``--trials`` and ``--duration`` shrink the budget and the runs: a small validation of the whole
pipeline (its studies are named ``robust_NAME_small``; give it a ``--work`` and ``--keep`` of
its own).

Cost of the kept studies at this machine's speed (a 3-s run under the hardware profile takes
~5-10 s of wall time): 64 trials x 5 conditions / 2 workers, 15-30 min a study, plus 26 held-out
runs (~2 min); the eight about 2.5-4 hours, longer when trials stall (Slotine-Li on the circle).
Run it on an otherwise idle machine (``uptime``: the stall guard measures wall time).
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import shlex
import shutil
import sys
from pathlib import Path

from drake_rbfn.studies.tune import (
    BEST_FILE,
    CONDITIONS_FILE,
    FIGURES_DIR,
    HELD_OUT_FILE,
    HELD_OUT_MARKDOWN,
    SUMMARY_FILE,
    TRIALS_FILE,
    TUNING_FILE,
    load_tune_spec,
    tune,
    tuning_dir,
)

KINDS = ("ctc", "rbfn_tuned", "rbfn_tuned_full", "slotine_li")
PATHS = ("circle", "linear")
KEPT = (BEST_FILE, TRIALS_FILE, CONDITIONS_FILE, HELD_OUT_FILE, HELD_OUT_MARKDOWN, TUNING_FILE,
        SUMMARY_FILE, f"{FIGURES_DIR}/history.png")
REPO = Path(__file__).resolve().parents[1]


def selected(points: list, labels: list[str] | None, what: str) -> list:
    if not labels:
        return points
    known = [p.label for p in points]
    missing = [label for label in labels if label not in known]
    if missing:
        raise SystemExit(f"--{what} {missing[0]!r}: expected one of {', '.join(known)}")
    return [p for p in points if p.label in labels]


def study_name(name: str, args) -> str:
    small = bool(args.condition or args.held_out or args.trials or args.duration)
    return f"robust_{name}" + ("_small" if small else "")


def run_studies(args) -> None:
    executor = None
    if args.scheduler:
        from dask.distributed import Client

        executor = Client(args.scheduler).get_executor()
    for name in args.specs:
        spec = copy.deepcopy(load_tune_spec(f"robust/{name}"))
        spec.conditions = selected(spec.conditions, args.condition, "condition")
        spec.held_out = selected(spec.held_out, args.held_out, "held-out")
        spec.name = study_name(name, args)
        work, keep = args.work / name, args.keep / name
        print(f"=== {spec.name}: {len(spec.conditions)} conditions, {len(spec.held_out)} held "
              f"out, into {work}", flush=True)
        tune(spec, out_dir=work, trials=args.trials, duration_s=args.duration,
             workers=args.workers, executor=executor, log=lambda line: print(line, flush=True))
        keep.mkdir(parents=True, exist_ok=True)
        for file in KEPT:
            if (work / file).is_file():
                (keep / file).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(work / file, keep / file)


def load_records(args) -> dict[str, dict]:
    """name -> a kept study's tuning.json with its trials' counts and its wall time (the first
    trial's start to the last one's end, from the study in WORK)."""
    import optuna

    records = {}
    for name in (f"{p}_{k}" for p in PATHS for k in KINDS):
        keep = args.keep / name
        if not (keep / TUNING_FILE).is_file():
            continue
        record = json.loads((keep / TUNING_FILE).read_text())
        record["counts"] = counts(keep / TRIALS_FILE)
        record["wall_s"] = None
        db = args.work / name / "study.db"
        if db.is_file():
            trials = optuna.load_study(study_name=record["study"],
                                       storage=f"sqlite:///{db}").get_trials(deepcopy=False)
            starts = [t.datetime_start for t in trials if t.datetime_start]
            ends = [t.datetime_complete for t in trials if t.datetime_complete]
            if starts and ends:
                record["wall_s"] = (max(ends) - min(starts)).total_seconds()
        records[name] = record
    return records


def counts(path: Path) -> dict[str, int]:
    out = dict.fromkeys(("feasible", "infeasible", "diverged", "stalled", "failed"), 0)
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            status = row["status"]
            if status == "ok":
                status = "feasible" if row["feasible"] == "True" else "infeasible"
            if status in out:
                out[status] += 1
    return out


def mm(value) -> str:
    return "-" if value is None else f"{1e3 * value:.4g}"


def held_out_value(record: dict, k: int) -> float | None:
    """The tuned gains' objective on the k-th held-out point (None: not run or not finished)."""
    points = record.get("held_out", {}).get("points", [])
    tuned = points[k]["tuned"] if k < len(points) else None
    return tuned["objective"] if tuned and tuned["status"] == "ok" else None


def path_table(ctc: dict, adaptive: dict[str, dict]) -> tuple[list[str], float | None, list]:
    """The rows of one path's table, the ratio under the profile and at each held-out point
    (CTC's error over the best adaptive one's; None where a side did not finish)."""
    rows = [(f"condition: {label}", value,
             {k: a.get("conditions", {}).get(label) for k, a in adaptive.items()})
            for label, value in ctc.get("conditions", {}).items()]
    rows += [(f"held out: {p['label']}", held_out_value(ctc, k),
              {name: held_out_value(a, k) for name, a in adaptive.items()})
             for k, p in enumerate(ctc.get("held_out", {}).get("points", []))]
    lines, profile, held = [], None, []
    for label, c, values in rows:
        finished = {k: v for k, v in values.items() if v is not None}
        best = min(finished, key=finished.get) if finished else None
        x = c / finished[best] if c is not None and best else None
        if label == "condition: profile":
            profile = x
        if label.startswith("held out"):
            held.append(x)
        lines.append(f"| {label} | {mm(c)} | " + " | ".join(mm(v) for v in values.values())
                     + f" | {best or '-'} | {'-' if x is None else f'{x:.3g}x'} |")
    return lines, profile, held


def summary_markdown(records: dict[str, dict], command: str) -> str:
    lines = ["# Robust tuning: the studies", "", f"`{command}`", "",
             "RMS error norm over [0.5 s, T] in mm; the tuned objective is the mean over the "
             "conditions; trials: feasible / infeasible / diverged / stalled / failed; held "
             "out: the mean over the points of the winner's (tuned) and the base's (hand) "
             "gains.", "",
             "| study | trials | tuned objective | per condition | held out: tuned | hand "
             "| wall |", "|---|---|---:|---|---:|---:|---:|"]
    for name, r in records.items():
        each = ", ".join(f"{k} {mm(v)}" for k, v in r.get("conditions", {}).items())
        held = r.get("held_out", {}).get("aggregate", {})
        wall = "-" if r["wall_s"] is None else f"{r['wall_s']:.0f} s"
        lines.append(f"| {name} | {' / '.join(str(v) for v in r['counts'].values())} "
                     f"| {mm(r.get('value'))} | {each} | {mm(held.get('tuned'))} "
                     f"| {mm(held.get('hand'))} | {wall} |")
    for path in PATHS:
        ctc = records.get(f"{path}_ctc")
        adaptive = {k: records[f"{path}_{k}"] for k in KINDS[1:] if f"{path}_{k}" in records}
        if ctc is None or not adaptive:
            continue
        rows, profile, held = path_table(ctc, adaptive)
        if held and None not in held:
            verdict = f"at least {min(held):.3g}x ({'met' if min(held) >= 3 else 'missed'})"
        else:
            verdict = "a point where one side did not finish (missed)"
        lines += ["", f"## The {path} path", "",
                  "Each study's winner; ratio: computed torque's error over the best adaptive "
                  "controller's.", "",
                  "| point | ctc | " + " | ".join(adaptive) + " | best adaptive | ratio |",
                  "|---|---:|" + "---:|" * len(adaptive) + "---|---:|", *rows, "",
                  "Targets: under the profile >= 10x: "
                  + ("-" if profile is None else f"{profile:.3g}x "
                     f"({'met' if profile >= 10 else 'missed'})")
                  + f"; at every held-out point >= 3x: {verdict}."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--work", type=Path, default=REPO / "out" / "tuning_robust",
                        help="the studies (study.db and every output)")
    parser.add_argument("--keep", type=Path, default=REPO / "docs" / "tuning" / "robust",
                        help="the kept outputs and summary.md")
    parser.add_argument("--specs", default=",".join(f"{p}_{k}" for p in PATHS for k in KINDS),
                        help="comma-separated names in scenarios/tuning/robust/")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scheduler", default=None, help="a Dask scheduler's address")
    parser.add_argument("--trials", type=int, default=None, help="the budget (default 64)")
    parser.add_argument("--duration", type=float, default=None, help="s per run (default 3)")
    parser.add_argument("--condition", action="append", help="keep this condition (repeat)")
    parser.add_argument("--held-out", action="append", help="keep this held-out point (repeat)")
    args = parser.parse_args(argv)
    args.argv = list(argv) if argv is not None else sys.argv[1:]
    args.specs = [s for s in args.specs.split(",") if s]
    unknown = [s for s in args.specs if not (tuning_dir() / "robust" / f"{s}.yaml").is_file()]
    if unknown:
        raise SystemExit(f"--specs {unknown[0]!r}: not in {tuning_dir() / 'robust'}")
    run_studies(args)
    args.keep.mkdir(parents=True, exist_ok=True)
    command = shlex.join(["python", "scripts/robust_tuning_studies.py", *args.argv])
    (args.keep / "summary.md").write_text(summary_markdown(load_records(args), command))
    print((args.keep / "summary.md").read_text())


if __name__ == "__main__":
    main()
