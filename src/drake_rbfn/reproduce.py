"""The paper's simulation study: six cases, their table and Figs 7-16.

``reproduce(out_dir)`` runs ``PAPER_CASES`` (in worker processes when ``jobs > 1``; each
worker builds its own diagram, diagrams do not pickle) and writes

* ``summary.json`` - metrics per case (see :func:`case_summary`),
* ``summary.md`` - the table,
* ``analysis.json`` - diagnostics of the RBFN cases (:func:`~drake_rbfn.analysis.rbfn_diagnostics`),
* ``figures/`` - the paper's Figs 7-16 as PNG and SVG,
* ``animations/`` (with ``animate=True``) - ``CASE.html``, a self-contained Meshcat recording
  of each run (:func:`~drake_rbfn.visualization.write_case_animations`).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import pydrake

from .analysis import rbfn_diagnostics
from .fivebar import FiveBar
from .scenario import PAPER_CASES, load_scenario, scenario_from_yaml, scenario_to_yaml
from .simulate import SimulationResult, simulate


def drake_version() -> str:
    try:
        from importlib.metadata import version

        return version("drake")
    except Exception:  # pragma: no cover - non-pip installs
        return getattr(pydrake, "__version__", "unknown")


def case_summary(result: SimulationResult) -> dict:
    """The summary.json entry of one case."""
    s = result.scenario
    m = result.metrics
    return {
        "trajectory": s.trajectory.kind,
        "controller": s.controller.kind,
        "plant": s.plant.kind,
        "time_step_s": s.plant.time_step_s,
        "duration_s": s.duration_s,
        "metric_window_s": [s.metric_window_start_s, s.duration_s],
        **{k: m[k] for k in (
            "ee_rms_error_m", "ee_max_error_m", "ee_rms_error_full_m", "ee_max_error_full_m",
            "joint_rms_error_rad", "peak_torque_Nm", "max_loop_closure_error_m", "wall_time_s",
        )},
        "simulator_stats": result.stats,
    }


def summary_table(cases: dict) -> str:
    """Markdown table of the summary's cases (errors in mm)."""
    lines = [
        "| case | plant | RMS e_X [mm] | RMS e_Y [mm] | max abs e_X [mm] | max abs e_Y [mm] "
        "| RMS e_X, e_Y over [0, T] [mm] | peak abs tau [N m] | loop closure [m] | wall [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, c in cases.items():
        rms, mx, full = c["ee_rms_error_m"], c["ee_max_error_m"], c["ee_rms_error_full_m"]
        lines.append(
            f"| {name} | {c['plant']} | {1e3 * rms['x']:.3f} | {1e3 * rms['y']:.3f} "
            f"| {1e3 * mx['x']:.3f} | {1e3 * mx['y']:.3f} "
            f"| {1e3 * full['x']:.3f}, {1e3 * full['y']:.3f} "
            f"| {c['peak_torque_Nm'][0]:.2f}, {c['peak_torque_Nm'][1]:.2f} "
            f"| {c['max_loop_closure_error_m']:.1e} | {c['wall_time_s']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def _run_case(scenario_yaml: str) -> SimulationResult:
    return simulate(scenario_from_yaml(scenario_yaml))


def run_cases(
    scenarios: dict,
    *,
    jobs: int = 1,
    log: Callable[[str], None] = print,
) -> dict[str, SimulationResult]:
    """Simulate each scenario; results keyed like ``scenarios`` (in that order)."""
    results = {}
    start = time.perf_counter()
    total = len(scenarios)

    def report(name, result):
        m = result.metrics
        log(
            f"[{len(results)}/{total}] {name}: RMS e = "
            f"({1e3 * m['ee_rms_error_m']['x']:.3f}, {1e3 * m['ee_rms_error_m']['y']:.3f}) mm, "
            f"{m['wall_time_s']:.1f} s (elapsed {time.perf_counter() - start:.0f} s)"
        )

    if jobs <= 1:
        for name, scenario in scenarios.items():
            results[name] = simulate(scenario)
            report(name, results[name])
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {
                pool.submit(_run_case, scenario_to_yaml(s)): name for name, s in scenarios.items()
            }
            for future in as_completed(futures):
                name = futures[future]
                results[name] = future.result()
                report(name, results[name])
    return {name: results[name] for name in scenarios}


def reproduce(
    out_dir: str | Path,
    *,
    plant: str = "sap",
    jobs: int | None = None,
    log: Callable[[str], None] = print,
    figures: bool = True,
    duration_s: float | None = None,
    animate: bool = False,
) -> dict:
    """Run the paper's six cases on ``plant``; write summary.json, summary.md, figures/."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = jobs if jobs is not None else min(2, os.cpu_count() or 1)
    scenarios = {}
    for name in PAPER_CASES:
        s = load_scenario(name)
        s.plant.kind = plant
        if duration_s is not None:
            s.duration_s = duration_s
        scenarios[name] = s
    log(f"Reproducing Le & Kang 2014 on the {plant} plant: {len(scenarios)} cases, {jobs} jobs")
    start = time.perf_counter()
    results = run_cases(scenarios, jobs=jobs, log=log)
    summary = {
        "drake_version": drake_version(),
        "plant": plant,
        "total_wall_time_s": time.perf_counter() - start,
        "cases": {name: case_summary(r) for name, r in results.items()},
    }
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out_dir / "summary.md").write_text(
        f"# Le & Kang 2014 reproduction ({plant} plant, Drake {summary['drake_version']})\n\n"
        "End-effector errors e = p - p_d; RMS and max over [0.5 s, T] unless noted.\n\n"
        + summary_table(summary["cases"])
    )
    analysis = {}
    models = {}
    for name, r in results.items():
        if r.rbfn_parameters is None:
            continue
        scales = (r.scenario.plant.com_scale, r.scenario.controller.nominal_com_scale)
        if scales not in models:
            models[scales] = tuple(FiveBar.paper(com_scale=k) for k in scales)
        analysis[name] = rbfn_diagnostics(r, *models[scales])
    (out_dir / "analysis.json").write_text(json.dumps(analysis, indent=2) + "\n")
    if figures:
        from .plots import paper_figures

        written = paper_figures(results, out_dir / "figures")
        log(f"wrote {len(written)} figure files to {out_dir / 'figures'}")
    if animate:  # the runs above, replayed in Meshcat recordings (no new simulation)
        from .visualization import write_case_animations

        write_case_animations(results, out_dir / "animations", log=log)
    log(f"wrote {out_dir / 'summary.json'}, {out_dir / 'summary.md'} and analysis.json")
    summary["results"] = results
    return summary
