"""SAP against the reduced continuous plant, and SAP's convergence as its step shrinks.

Run:  python scripts/plant_agreement_study.py [--steps-ms 1 0.5 0.25] [--duration T]
          [--cases linear_rbfn_tuned circle_rbfn_tuned linear_slotine_li circle_slotine_li]
          [--jobs N] [--json OUT.json]
      python scripts/plant_agreement_study.py --table-from OUT.json   (reprint, no run)

For each case (its own duration unless ``--duration``), runs the reduced continuous plant
(the scenario's error-controlled integrator) and the SAP plant at each step, and prints the
end-effector RMS errors over the metric window [0.5 s, T] (x, y and their norm) and the
relative difference ``(SAP - reduced) / reduced`` of each. The target: within 10 % at 1 ms.
Since a difference of RMS values can pass through zero, it also prints the difference of the
trajectories, ``traj = RMS_t |e_SAP(t) - e_reduced(t)| / RMS_t |e_reduced(t)|`` over the
window (e the end-effector error vector, both logged at the same 1 ms instants), a norm that
shrinks only if the runs approach each other.

The reduced plant is the reference: its error-controlled integrator (RK3 at the scenario's
accuracy 1e-4) gives the same RMS errors to ~1e-7 relative as at accuracy 1e-5 and 1e-6
(measured on all four cases), so its own integration error is far below the differences here.

Convergence: SAP's step is first order in h (the discrete plant's semi-implicit step, the
plant's explicit friction and the zero-order hold of the torque over a step), so if SAP tends
to the reduced plant the difference should shrink like h: "order" is the least-squares slope
of log |difference| against log h over the steps (1 for first-order convergence, 0 for an
offset that does not shrink). From the three largest steps (a ratio of 2 between them) the
script also extrapolates the SAP metric to h -> 0 (Richardson, with the order measured from
the three values) and states the extrapolated difference from the reduced plant.
"""

from __future__ import annotations

import argparse
import json
import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from drake_rbfn.scenario import load_scenario
from drake_rbfn.simulate import simulate

CASES = ("linear_rbfn_tuned", "circle_rbfn_tuned", "linear_slotine_li", "circle_slotine_li")
STEPS_MS = (1.0, 0.5, 0.25)
TARGET = 0.10  # the issue's agreement target at 1 ms, relative
KEYS = ("norm", "x", "y")
ORDER_KEYS = KEYS + ("traj",)


def run_case(case: str, plant: str, step_s: float | None, duration_s: float | None) -> dict:
    """The window RMS end-effector errors (m) of one run."""
    s = load_scenario(case)
    s.plant.kind = plant
    if step_s is not None:
        s.plant.time_step_s = step_s
    if duration_s is not None:
        s.duration_s = duration_s
    r = simulate(s)
    rms = r.metrics["ee_rms_error_m"]
    window = r.t >= s.metric_window_start_s
    return {"x": rms["x"], "y": rms["y"], "norm": math.hypot(rms["x"], rms["y"]),
            "wall_time_s": r.metrics["wall_time_s"], "duration_s": s.duration_s,
            "t": r.t[window], "e": (r.p - r.p_d)[window]}


def trajectory_difference(run: dict, reference: dict) -> float:
    """RMS over the window of |e_run - e_reference|, relative to the reference's RMS |e|."""
    if run["t"].shape != reference["t"].shape or not np.allclose(
        run["t"], reference["t"], rtol=0, atol=1e-9
    ):
        raise RuntimeError("the runs are not logged at the same instants")
    diff = np.sqrt(np.mean(np.sum((run["e"] - reference["e"]) ** 2, axis=1)))
    return float(diff / np.sqrt(np.mean(np.sum(reference["e"] ** 2, axis=1))))


def _job(args):
    return args, run_case(*args)


def fitted_order(steps: list[float], differences: list[float]) -> float | None:
    """Least-squares slope of log |difference| against log step (None if any is 0)."""
    d = np.abs(np.asarray(differences, dtype=float))
    if d.size < 2 or np.any(d == 0):
        return None
    return float(np.polyfit(np.log(steps), np.log(d), 1)[0])


def richardson(steps: list[float], values: list[float]) -> tuple[float | None, float | None]:
    """(limit, order) from the last three values, at steps h, h/2, h/4 (None if not so)."""
    if len(steps) < 3 or not np.allclose(np.diff(np.log2(steps[-3:])), -1.0):
        return None, None
    a, b, c = values[-3:]
    if (a - b) * (b - c) <= 0:  # not monotone: no asymptotic regime to extrapolate
        return None, None
    p = math.log2((a - b) / (b - c))
    return c - (b - c) / (2.0**p - 1.0), p


def study(cases=CASES, steps_ms=STEPS_MS, duration_s=None, jobs: int = 1) -> dict:
    """Run the reduced plant and SAP at each step for every case; differences and orders."""
    tasks = [(case, "reduced", None, duration_s) for case in cases]
    tasks += [(case, "sap", 1e-3 * h, duration_s) for case in cases for h in steps_ms]
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as pool:
            done = dict(pool.map(_job, tasks))
    else:
        done = dict(_job(task) for task in tasks)
    out = {"steps_ms": list(steps_ms), "target_rel": TARGET, "cases": {}}
    for case in cases:
        reduced = done[(case, "reduced", None, duration_s)]
        sap = [done[(case, "sap", 1e-3 * h, duration_s)] for h in steps_ms]
        entry = {"duration_s": reduced["duration_s"], "reduced": reduced, "sap": {}}
        for h, m in zip(steps_ms, sap, strict=True):
            m = {k: v for k, v in m.items() if k not in ("t", "e")}
            m["rel_diff"] = {k: (m[k] - reduced[k]) / reduced[k] for k in KEYS}
            m["rel_diff"]["traj"] = trajectory_difference(
                done[(case, "sap", 1e-3 * h, duration_s)], reduced)
            entry["sap"][f"{h:g}"] = m
        entry["reduced"] = {k: v for k, v in reduced.items() if k not in ("t", "e")}
        entry["order"] = {
            k: fitted_order(list(steps_ms), [entry["sap"][f"{h:g}"]["rel_diff"][k]
                                             for h in steps_ms])
            for k in ORDER_KEYS
        }
        limits = {}
        for k in KEYS:
            limit, p = richardson(list(steps_ms), [m[k] for m in sap])
            limits[k] = {"sap_limit": limit, "order": p,
                         "rel_diff": None if limit is None
                         else (limit - reduced[k]) / reduced[k]}
        entry["extrapolated"] = limits
        first = entry["sap"][f"{steps_ms[0]:g}"]["rel_diff"]
        entry["missed_at_largest_step"] = [k for k in KEYS if abs(first[k]) > TARGET]
        out["cases"][case] = entry
    return out


def _pct(value) -> str:
    return "-" if value is None else f"{100 * value:+.1f}%"


def table(summary: dict) -> str:
    steps = summary["steps_ms"]
    lines = [
        "end-effector RMS error over [0.5 s, T]: reduced continuous plant against SAP at each "
        "step; difference (SAP - reduced) / reduced",
        f"{'case':18s} {'plant':13s} {'RMS x [um]':>11s} {'RMS y [um]':>11s} "
        f"{'norm [um]':>10s} {'d x':>8s} {'d y':>8s} {'d norm':>8s} {'traj':>7s} "
        f"{'wall [s]':>8s}",
    ]
    for case, e in summary["cases"].items():
        r = e["reduced"]
        lines.append(f"{case:18s} {'reduced':13s} {1e6 * r['x']:11.2f} {1e6 * r['y']:11.2f} "
                     f"{1e6 * r['norm']:10.2f} {'':8s} {'':8s} {'':8s} {'':7s} "
                     f"{r['wall_time_s']:8.1f}")
        for h in steps:
            m = e["sap"][f"{h:g}"]
            d = m["rel_diff"]
            lines.append(
                f"{'':18s} {f'SAP {h:g} ms':13s} {1e6 * m['x']:11.2f} {1e6 * m['y']:11.2f} "
                f"{1e6 * m['norm']:10.2f} {_pct(d['x']):>8s} {_pct(d['y']):>8s} "
                f"{_pct(d['norm']):>8s} {100 * d['traj']:6.1f}% {m['wall_time_s']:8.1f}"
            )
        o, x = e["order"], e["extrapolated"]
        lines.append(
            f"{'':18s} {'order':13s} "
            + " ".join(f"{k} {o[k]:.2f}" if o[k] is not None else f"{k} -"
                       for k in ORDER_KEYS)
            + "  (slope of log|d| vs log h)"
        )
        limits = []
        for k in KEYS:
            if x[k]["sap_limit"] is None:
                limits.append(f"{k} - (not monotone)")
            else:
                limits.append(f"{k} {1e6 * x[k]['sap_limit']:.2f} um "
                              f"({_pct(x[k]['rel_diff'])}, p {x[k]['order']:.2f})")
        lines.append(f"{'':18s} {'SAP h -> 0':13s} " + "  ".join(limits))
        missed = e["missed_at_largest_step"]
        verdict = (f"MISSES the {100 * TARGET:.0f} % target on {', '.join(missed)}" if missed
                   else f"within the {100 * TARGET:.0f} % target (norm and both components)")
        lines.append(f"{'':18s} SAP {steps[0]:g} ms {verdict}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="*", default=list(CASES))
    parser.add_argument("--steps-ms", type=float, nargs="*", default=list(STEPS_MS))
    parser.add_argument("--duration", type=float, default=None,
                        help="s, override every case's duration")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes")
    parser.add_argument("--json", default=None, help="write the summary to this JSON file")
    parser.add_argument("--table-from", default=None,
                        help="print the table of a JSON file written by --json; run nothing")
    args = parser.parse_args()
    if args.table_from:
        with open(args.table_from) as f:
            print(table(json.load(f)))
        return
    summary = study(args.cases, args.steps_ms, args.duration, args.jobs)
    print(table(summary))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(summary, f, indent=1)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
