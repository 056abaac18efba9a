"""The paper's simulation study: six cases, their table and Figs 7-16.

``reproduce(out_dir)`` runs ``PAPER_CASES`` (in worker processes when ``jobs > 1``; each
worker builds its own diagram, diagrams do not pickle) and writes

* ``summary.json`` - metrics per case (see :func:`case_summary`),
* ``summary.md`` - the table,
* ``analysis.json`` - diagnostics of the RBFN cases
  (:func:`~drake_rbfn.studies.analysis.rbfn_diagnostics`),
* ``figures/`` - the paper's Figs 7-16 as PNG and SVG,
* ``animations/`` (with ``animate=True``) - ``CASE.html``, a self-contained Meshcat recording
  of each run (:func:`~drake_rbfn.viz.visualization.write_case_animations`).
"""

from __future__ import annotations

import json
import os
import time
import warnings
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from pathlib import Path

import pydrake

from ..loop_design import LoopMarginWarning
from ..mechanisms.mechanism import load_mechanism
from ..scenario import (  # shorten: re-exported, it lived here
    PAPER_CASES,
    load_scenario,
    scenario_from_yaml,
    scenario_to_yaml,
    shorten,
)
from ..simulate import SimulationResult, simulate
from ..viz.plots import PAPER_FIGURES, family_cases, family_figures
from .analysis import rbfn_diagnostics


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


def load_cases(names, *, plant: str, duration_s: float | None = None,
               profile: str | None = None) -> dict:
    """The scenarios ``names`` (name -> Scenario) on ``plant``, with ``profile`` applied
    (e.g. ``"hardware"``), shortened to ``duration_s`` (the metric window too, when it would
    start after the end: to the second half of the run)."""
    scenarios = {}
    for name in names:
        s = load_scenario(name, profile=profile)
        s.plant.kind = plant
        if duration_s is not None:
            shorten(s, duration_s)
        scenarios[name] = s
    return scenarios


def _run_case(scenario_yaml: str) -> SimulationResult:
    with warnings.catch_warnings():  # in a worker: the parent warns from the result's record
        warnings.simplefilter("ignore", LoopMarginWarning)
        return simulate(scenario_from_yaml(scenario_yaml))


def expected_cost(scenario) -> float:
    """A relative cost estimate of simulating ``scenario``, for longest-first scheduling.

    Simulated seconds, doubled for the RBFN controllers (their continuous state costs three
    derivative evaluations per plant step): in the table's wall column of ``reproduce`` an
    RBFN run takes 1.9-2.1x the computed-torque run of the same path.
    """
    return scenario.duration_s * (1.0 if scenario.controller.kind == "ctc" else 2.0)


def run_cases(
    scenarios: dict,
    *,
    jobs: int = 1,
    log: Callable[[str], None] = print,
    pool: Executor | None = None,
    on_result: Callable[[str, SimulationResult], None] | None = None,
    failures: dict[str, str] | None = None,
) -> dict[str, SimulationResult]:
    """Simulate each scenario; results keyed like ``scenarios`` (in that order).

    With ``jobs > 1`` (or a given process ``pool``) the cases run in worker processes, the
    most expensive first (:func:`expected_cost`) so that the workers finish together.
    ``on_result(name, result)`` is called in this process as each case completes.

    A case that raises does not stop the others. With a ``failures`` dict, it is recorded
    there (name -> "ErrorType: message") and left out of the results; without one, a
    ``RuntimeError`` naming every failed case is raised once all cases have run.
    """
    failed = failures if failures is not None else {}
    results = {}
    start = time.perf_counter()
    total = len(scenarios)

    def report(name, result):
        results[name] = result
        m = result.metrics
        log(
            f"[{len(results)}/{total}] {name}: RMS e = "
            f"({1e3 * m['ee_rms_error_m']['x']:.3f}, {1e3 * m['ee_rms_error_m']['y']:.3f}) mm, "
            f"{m['wall_time_s']:.1f} s (elapsed {time.perf_counter() - start:.0f} s)"
        )
        if on_result is not None:
            on_result(name, result)

    def fail(name, error):
        failed[name] = f"{type(error).__name__}: {error}"
        log(f"[failed] {name}: {failed[name]}")

    if pool is None and jobs <= 1:
        for name, scenario in scenarios.items():
            try:
                result = simulate(scenario)
            except Exception as error:  # recorded; the other cases still run
                fail(name, error)
                continue
            report(name, result)
    else:
        own_pool = pool is None
        pool = pool if pool is not None else ProcessPoolExecutor(max_workers=jobs)
        try:
            order = sorted(scenarios, key=lambda name: -expected_cost(scenarios[name]))
            futures = {pool.submit(_run_case, scenario_to_yaml(scenarios[n])): n for n in order}
            for future in as_completed(futures):
                try:
                    result = future.result()
                except Exception as error:  # recorded; the other cases still run
                    fail(futures[future], error)
                    continue
                report(futures[future], result)
        finally:
            if own_pool:
                pool.shutdown()
    if failed and failures is None:
        raise RuntimeError(
            f"{len(failed)} of {total} cases failed: "
            + "; ".join(f"{name}: {why}" for name, why in failed.items())
        )
    return {name: results[name] for name in scenarios if name in results}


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
    """Run the paper's six cases on ``plant``; write summary.json, summary.md, figures/.

    With ``jobs > 1`` the cases run in worker processes, and each path's five figures are
    drawn in a worker as soon as that path's three cases are done, while the others still run.
    A case that fails does not stop the others: the summary holds the cases that ran (and the
    failures, under ``"failed"``), a path with a failed case gets no figures, and a
    ``RuntimeError`` naming the failed cases is raised at the end.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = jobs if jobs is not None else min(2, os.cpu_count() or 1)
    scenarios = load_cases(PAPER_CASES, plant=plant, duration_s=duration_s)
    log(f"Reproducing Le & Kang 2014 on the {plant} plant: {len(scenarios)} cases, {jobs} jobs")
    start = time.perf_counter()
    figure_dir = out_dir / "figures"
    figure_jobs = []
    pool = ProcessPoolExecutor(max_workers=jobs) if jobs > 1 else None
    try:
        done = {}

        def complete(prefix):  # the path's cases have all run
            return all(k in done for k in family_cases(scenarios, prefix))

        def on_result(name, result):
            done[name] = result
            if figures and pool is not None:
                for prefix in PAPER_FIGURES:
                    if name in family_cases(scenarios, prefix) and complete(prefix):
                        subset = family_cases(done, prefix)
                        figure_jobs.append(pool.submit(family_figures, prefix, subset, figure_dir))

        failures = {}
        results = run_cases(
            scenarios, log=log, pool=pool, on_result=on_result, failures=failures
        )
        run_time = time.perf_counter() - start
        summary = write_summary(out_dir, plant, results, run_time, failures)  # figures drawn
        if figures and pool is None:
            written = [
                path
                for prefix in PAPER_FIGURES
                if complete(prefix)
                for path in family_figures(prefix, family_cases(done, prefix), figure_dir)
            ]
        else:
            written = [path for job in figure_jobs for path in job.result()]
    finally:
        if pool is not None:
            pool.shutdown()
    if figures:
        log(f"wrote {len(written)} figure files to {figure_dir}")
    if animate:  # the runs above, replayed in Meshcat recordings (no new simulation)
        from ..viz.visualization import write_case_animations

        write_case_animations(results, out_dir / "animations", log=log)
    log(f"wrote {out_dir / 'summary.json'}, {out_dir / 'summary.md'} and analysis.json")
    if failures:
        raise RuntimeError(
            f"{len(failures)} of {len(scenarios)} cases failed (the others are in "
            f"{out_dir / 'summary.json'}): "
            + "; ".join(f"{name}: {why}" for name, why in failures.items())
        )
    summary["results"] = results
    return summary


def write_summary(
    out_dir: Path, plant: str, results: dict, run_time_s: float, failures: dict | None = None
) -> dict:
    """Write summary.json, summary.md and analysis.json of ``results``; returns the summary.

    ``failures`` (name -> reason) are listed under ``"failed"`` and below the table.
    """
    summary = {
        "drake_version": drake_version(),
        "plant": plant,
        "total_wall_time_s": run_time_s,
        "cases": {name: case_summary(r) for name, r in results.items()},
        "failed": dict(failures or {}),
    }
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out_dir / "summary.md").write_text(
        f"# Le & Kang 2014 reproduction ({plant} plant, Drake {summary['drake_version']})\n\n"
        "End-effector errors e = p - p_d; RMS and max over [0.5 s, T] unless noted.\n\n"
        + summary_table(summary["cases"])
        + "".join(f"\nFAILED {name}: {why}\n" for name, why in summary["failed"].items())
    )
    analysis = {}
    models = {}
    for name, r in results.items():
        if r.rbfn_parameters is None:
            continue
        key = (r.scenario.mechanism, r.scenario.plant.com_scale,
               r.scenario.controller.nominal_com_scale)
        if key not in models:
            models[key] = tuple(load_mechanism(key[0], com_scale=k) for k in key[1:])
        analysis[name] = rbfn_diagnostics(r, *models[key])
    (out_dir / "analysis.json").write_text(json.dumps(analysis, indent=2) + "\n")
    return summary
