"""Every controller on the same scenarios: ``drake-rbfn compare``.

``compare(out_dir)`` runs :data:`COMPARISON_CASES` (computed torque, the paper's two RBFN
variants and the controllers beyond the paper, on the linear and the circular path) on one
plant, in worker processes, and writes

* ``comparison.json`` - per case: the path, the controller (kind, law, inputs), the plant and
  its step, the metric window, the end-effector RMS errors and their norm, the max error, the
  peak torque per joint over [0, T], the loop-closure error and the adapted parameters' range at
  T; plus each path's baseline (its computed-torque case) and every case's error ratio to it,
* ``comparison.md`` - the table,
* ``figures/compare_<path>.png|svg`` - each path's error norm over time of every controller,
  and ``figures/compare_rms.png|svg`` - the RMS error norm per controller.

Which case belongs to which path, and which is the baseline, is read from the scenarios'
fields (``trajectory.kind``, ``controller.kind == "ctc"``), never from their names.
"""

from __future__ import annotations

import json
import math
import os
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ..loop_design import LoopMarginWarning
from ..scenario import PAPER_CASES
from ..simulate import SimulationResult
from ..viz.plots import save_figure
from .reproduce import drake_version, load_cases, run_cases
from .tune import BEST_FILE, TUNING_FILE

COMPARISON_CASES = (
    "linear_ctc",
    "linear_weights",
    "linear_full",
    "linear_rbfn_tuned",
    "linear_rbfn_tuned_full",
    "linear_slotine_li",
    "circle_ctc",
    "circle_weights",
    "circle_full",
    "circle_rbfn_tuned",
    "circle_rbfn_tuned_full",
    "circle_slotine_li",
)
"""The scenarios ``compare`` runs (names of ``scenarios/*.yaml``)."""


def _controller(scenario) -> dict:
    c = scenario.controller
    if c.kind in ("rbfn_weights", "rbfn_full"):
        inputs = [{"signal": i.signal, "scale": i.scale} for i in c.rbfn.inputs]
        return {"kind": c.kind, "law": c.rbfn.law, "inputs": inputs}
    if c.kind == "slotine_li":
        return {"kind": c.kind, "law": "slotine_li", "inputs": ["q", "v", "v_r", "vdot_r"]}
    return {"kind": c.kind, "law": None, "inputs": ["q", "v", "q_d", "v_d", "vdot_d"]}


def adapted_final(result: SimulationResult) -> dict:
    """``{state name: [min, max]}`` of the controller's adapted parameters at the last sample."""
    out = {}
    for name, (_, values) in result.adapted_parameters().items():
        final = np.asarray(values[-1], dtype=float)
        out[name] = [float(final.min()), float(final.max())]
    return out


def case_entry(result: SimulationResult, tuning="hand") -> dict:
    """The comparison.json entry of one run; ``tuning``: ``"paper"``, ``"hand"`` or the
    study's record (``{"study": name, "trials": N, ...}``, a tune's ``tuning.json``)."""
    s = result.scenario
    m = result.metrics
    rms = m["ee_rms_error_m"]
    return {
        "tuning": tuning,
        "trajectory": s.trajectory.kind,
        "controller": _controller(s),
        "plant": s.plant.kind,
        "time_step_s": s.plant.time_step_s,
        "metric_window_s": [s.metric_window_start_s, s.duration_s],
        "ee_rms_error_m": rms,
        "ee_rms_error_norm_m": float(math.hypot(*rms.values())),
        "ee_max_error_m": m["ee_max_error_m"],
        "peak_torque_Nm": m["peak_torque_Nm"],
        "peak_applied_torque_Nm": m["peak_applied_torque_Nm"],
        "saturated_fraction": m["saturated_fraction"],
        "profile": s.profile,
        "max_loop_closure_error_m": m["max_loop_closure_error_m"],
        "adapted_final": adapted_final(result),
        "wall_time_s": m["wall_time_s"],
        # a sampled loop's margins per joint (none for a continuous controller)
        **({"loop_margins": result.loop_margins} if result.loop_margins is not None else {}),
    }


def _warn_low_margin(name: str, result: SimulationResult) -> None:
    line = (result.loop_margins or {}).get("warning")
    if line:
        warnings.warn(line, LoopMarginWarning, stacklevel=2)


def tuning_of(name: str) -> str:
    """How a shipped case was tuned: the paper's six ``"paper"``, the others ``"hand"``."""
    return "paper" if name in PAPER_CASES else "hand"


def comparison(results: dict[str, SimulationResult], failures: dict | None = None,
               tuning: dict | None = None) -> dict:
    """The comparison.json content of ``results`` (name -> run). ``tuning``: name -> how a
    case was tuned (default :func:`tuning_of`). The baseline of a path is its computed-torque
    case (the paper's when there are several); a tuned computed-torque case gives each case a
    second ratio, ``error_ratio_to_tuned_ctc``."""
    tuning = tuning or {}
    cases = {name: case_entry(r, tuning.get(name, tuning_of(name)))
             for name, r in results.items()}
    baseline, tuned_ctc = {}, {}
    for name, r in results.items():
        if r.scenario.controller.kind != "ctc":
            continue
        path = r.scenario.trajectory.kind
        if isinstance(cases[name]["tuning"], dict):
            tuned_ctc.setdefault(path, name)
            continue
        if path in baseline and cases[baseline[path]]["tuning"] == cases[name]["tuning"]:
            raise ValueError(
                f"two computed-torque cases on the {path} path ({baseline[path]}, {name}): "
                "expected one baseline per path"
            )
        if path not in baseline or cases[name]["tuning"] == "paper":
            baseline[path] = name
    for path, name in tuned_ctc.items():
        baseline.setdefault(path, name)
    for entry in cases.values():
        base = baseline.get(entry["trajectory"])
        entry["error_ratio_to_baseline"] = (
            entry["ee_rms_error_norm_m"] / cases[base]["ee_rms_error_norm_m"] if base else None
        )
        tuned = tuned_ctc.get(entry["trajectory"])
        entry["error_ratio_to_tuned_ctc"] = (
            entry["ee_rms_error_norm_m"] / cases[tuned]["ee_rms_error_norm_m"] if tuned else None
        )
        entry["peak_torque_ratio_to_baseline"] = (
            [a / b for a, b in zip(entry["peak_torque_Nm"], cases[base]["peak_torque_Nm"],
                                   strict=True)] if base else None
        )
    return {
        "drake_version": drake_version(),
        "baseline": baseline,
        "tuned_ctc": tuned_ctc,
        "cases": cases,
        "failed": dict(failures or {}),
    }


def comparison_table(summary: dict) -> str:
    """Markdown table of a comparison (errors in mm, ratios to the path's baseline)."""
    lines = [
        "| case | path | controller | law | tuning | RMS e_X [mm] | RMS e_Y [mm] "
        "| RMS norm [mm] | / baseline | / tuned CTC | peak tau [N m] | / baseline "
        "| peak applied [N m] | saturated | wall [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, c in summary["cases"].items():
        rms = c["ee_rms_error_m"]
        ratio = c["error_ratio_to_baseline"]
        tuned = c.get("error_ratio_to_tuned_ctc")
        peak_ratio = c["peak_torque_ratio_to_baseline"]
        how = c.get("tuning", "hand")
        how = f"{how['study']} ({how['trials']} trials)" if isinstance(how, dict) else how
        lines.append(
            f"| {name} | {c['trajectory']} | {c['controller']['kind']} "
            f"| {c['controller']['law'] or '-'} | {how} | {1e3 * rms['x']:.4f} "
            f"| {1e3 * rms['y']:.4f} | {1e3 * c['ee_rms_error_norm_m']:.4f} "
            f"| {'-' if ratio is None else f'{ratio:.3g}'} "
            f"| {'-' if tuned is None else f'{tuned:.3g}'} "
            f"| {', '.join(f'{x:.2f}' for x in c['peak_torque_Nm'])} "
            f"| {'-' if peak_ratio is None else ', '.join(f'{x:.2f}' for x in peak_ratio)} "
            f"| {', '.join(f'{x:.2f}' for x in c['peak_applied_torque_Nm'])} "
            f"| {', '.join(f'{100 * x:.0f} %' for x in c['saturated_fraction'])} "
            f"| {c['wall_time_s']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def tuned_table(summary: dict) -> str:
    """The tuned cases whose study ran on several conditions or was judged on held-out points:
    the study's objective beside the held-out aggregate (the winner's and the base's own
    gains), from each study's ``tuning.json``; "" when there are none. Errors in mm."""
    lines = []
    for name, c in summary["cases"].items():
        how = c.get("tuning")
        if not isinstance(how, dict) or not ({"conditions", "held_out"} & set(how)):
            continue
        metres = how["metric"].split(".")[0].endswith("_m")

        def text(v, metres=metres) -> str:
            return "-" if v is None else f"{(1e3 if metres else 1.0) * v:.4g}"

        over = (f"{how['aggregate']['kind']} over {len(how['conditions'])} conditions"
                if "conditions" in how else "the base")
        held = how.get("held_out", {}).get("aggregate", {})
        lines.append(
            f"| {name} | {how['study']} | {how['trials']} | {how['metric']} "
            f"| {text(how['value'])} ({over}) | {text(held.get('tuned'))} "
            f"| {text(held.get('hand'))} | {held.get('kind', '-')} over "
            f"{held.get('points', 0)} | {how.get('folder', '')}/held_out.md |")
    if not lines:
        return ""
    return ("\nTuned cases: the study's objective (over the conditions it was tuned on) beside "
            "its held-out aggregate, in the study's own runs (errors in mm); the per-point "
            "table is in the study's folder.\n\n"
            "| case | study | trials | metric | tuned objective | held out, tuned "
            "| held out, hand | held-out aggregate | per point |\n"
            "|---|---|---:|---|---:|---:|---:|---|---|\n" + "\n".join(lines) + "\n")


def comparison_figures(results: dict[str, SimulationResult], out_dir: Path) -> list[Path]:
    """Each path's error norm over time of every controller, and the RMS per controller."""
    written = []
    paths = sorted({r.scenario.trajectory.kind for r in results.values()})
    for path in paths:
        fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
        for name, r in results.items():
            if r.scenario.trajectory.kind != path:
                continue
            error = np.linalg.norm(r.p - r.p_d, axis=1)
            ax.semilogy(r.t, np.maximum(1e3 * error, 1e-6), label=name, linewidth=1.0)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("end-effector error norm [mm]")
        ax.set_title(f"{path} path: every controller")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=3, fontsize="small")
        written += save_figure(fig, out_dir / f"compare_{path}")
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    names = list(results)
    values = [1e3 * math.hypot(*results[n].metrics["ee_rms_error_m"].values()) for n in names]
    colours = ["tab:red" if results[n].scenario.controller.kind == "ctc" else "tab:blue"
               for n in names]
    ax.bar(range(len(names)), values, color=colours)
    ax.set_yscale("log")
    ax.set_xticks(range(len(names)), names, rotation=45, ha="right")
    ax.set_ylabel("RMS end-effector error norm [mm]")
    ax.set_title("RMS error over the metric window (computed torque in red)")
    ax.grid(True, axis="y", which="both", alpha=0.3)
    written += save_figure(fig, out_dir / "compare_rms")
    plt.close(fig)
    return written


def compare(
    out_dir: str | Path,
    *,
    cases=COMPARISON_CASES,
    plant: str = "sap",
    jobs: int | None = None,
    duration_s: float | None = None,
    figures: bool = True,
    profile: str | None = None,
    tuned: Sequence[str | Path] = (),
    log: Callable[[str], None] = print,
) -> dict:
    """Run ``cases`` on ``plant`` (under ``profile``, e.g. ``"hardware"``); write
    comparison.json, comparison.md and figures/.

    A case that fails does not stop the others: it is listed under ``"failed"`` and a
    ``RuntimeError`` naming it is raised once everything is written.
    """
    out_dir = Path(out_dir)
    jobs = jobs if jobs is not None else min(2, os.cpu_count() or 1)
    for folder in tuned:  # before anything runs or is written
        missing = [name for name in (TUNING_FILE, BEST_FILE) if not (Path(folder) / name).is_file()]
        if missing:
            what = "does not exist" if not Path(folder).is_dir() else \
                f"has no {' and no '.join(missing)}"
            raise ValueError(f"--tuned {folder}: the folder {what}: expected the --out folder of "
                             f"a finished drake-rbfn tune (with {BEST_FILE} and {TUNING_FILE})")
    scenarios = load_cases(cases, plant=plant, duration_s=duration_s, profile=profile)
    tuning = {}
    for folder in tuned:  # a tune's winner beside the paper's and the hand-tuned cases
        folder = Path(folder)
        record = json.loads((folder / TUNING_FILE).read_text())
        record["folder"] = str(folder)
        s = load_cases([folder / BEST_FILE], plant=plant, duration_s=duration_s,
                       profile=profile)[folder / BEST_FILE]
        s.name = f"{record['study']}_tuned"
        scenarios[s.name] = s
        tuning[s.name] = record
    out_dir.mkdir(parents=True, exist_ok=True)
    log(f"Comparing {len(scenarios)} cases on the {plant} plant"
        + (f" under the {profile} profile" if profile else "") + f", {jobs} jobs")
    start = time.perf_counter()
    failures = {}
    # a sampled loop's low margins: warned by the run itself in this process, from the
    # results of worker processes (which leave it to this one)
    results = run_cases(scenarios, jobs=jobs, log=log, failures=failures,
                        on_result=_warn_low_margin if jobs > 1 else None)
    summary = comparison(results, failures, tuning)
    summary["plant"] = plant
    summary["profile"] = profile or ""
    summary["total_wall_time_s"] = time.perf_counter() - start
    (out_dir / "comparison.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out_dir / "comparison.md").write_text(
        f"# Controller comparison ({plant} plant"
        + (f", {profile} profile" if profile else "")
        + f", Drake {summary['drake_version']})\n\n"
        "End-effector errors e = p - p_d over the metric window; ratios to the path's "
        "computed-torque case; peak torque over [0, T]: commanded (peak tau) and applied "
        "(after the actuators' limits); saturated: the share of samples at which a joint's "
        "command exceeded its limit.\n\n"
        + comparison_table(summary)
        + tuned_table(summary)
        + "".join(f"\nFAILED {name}: {why}\n" for name, why in failures.items())
    )
    if figures and results:
        written = comparison_figures(results, out_dir / "figures")
        log(f"wrote {len(written)} figure files to {out_dir / 'figures'}")
    log(f"wrote {out_dir / 'comparison.json'} and {out_dir / 'comparison.md'}")
    if failures:
        raise RuntimeError(
            f"{len(failures)} of {len(scenarios)} cases failed (the others are in "
            f"{out_dir / 'comparison.json'}): "
            + "; ".join(f"{name}: {why}" for name, why in failures.items())
        )
    summary["results"] = results
    return summary
