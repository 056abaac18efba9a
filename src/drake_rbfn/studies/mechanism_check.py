"""``drake-rbfn mechanism check --scenario``: a scenario's first fraction of a second on both
plants, added to a :class:`~drake_rbfn.mechanisms.check.CheckReport`.

The SAP plant simulates the URDF as Drake reads it (effort and position limits, contact of
collision geometry, compliant loop closures); the reduced plant integrates the exact
closed-chain dynamics and ignores the rest. Their tracking errors over a short run agree to a
few per cent on the packaged mechanisms (a part of SAP's loop-closure separation,
docs/mechanisms.md), so a larger difference points at something the URDF says that only one
plant applies.
"""

from __future__ import annotations

from pathlib import Path

from ..mechanisms.check import CheckReport, PlantComparison
from ..mechanisms.structure import Problem
from ..scenario import load_scenario, validate_scenario
from ..simulate import simulate

CHECK_DURATION_S = 0.2
"""s: the run's length (the scenario's ``duration_s`` is overridden)."""

PLANT_RMS_TOLERANCE = 0.10
"""Largest accepted relative difference of a coordinate's RMS error between the plants."""


def add_plant_comparison(
    report: CheckReport, scenario_name_or_path: str | Path, *,
    duration_s: float = CHECK_DURATION_S,
) -> None:
    """Run the scenario for ``duration_s`` on the SAP and the reduced plant, on the checked
    mechanism (the scenario's ``mechanism`` replaced by the report's description), and record
    the RMS errors over the whole run in ``report.plants``; a coordinate whose errors differ
    by more than :data:`PLANT_RMS_TOLERANCE` is a WARNING line, a run that fails an ERROR
    line. Nothing is run when the mechanism did not load."""
    if report.mechanism is None or report.assumed:
        report.add([Problem("WARNING", f"scenario {scenario_name_or_path}",
                            "not run: the mechanism does not load (the errors above)",
                            "scenario")])
        return
    try:
        scenario = load_scenario(scenario_name_or_path)
        scenario.mechanism = str(report.description_path)
        scenario.duration_s = duration_s
        scenario.metric_window_start_s = 0.0  # the whole run: it is too short for a window
        validate_scenario(scenario)
    except ValueError as error:
        report.add([Problem("ERROR", f"scenario {scenario_name_or_path}", str(error),
                            "scenario")])
        return
    rms = {}
    for kind in ("sap", "reduced"):
        scenario.plant.kind = kind
        try:
            metrics = simulate(scenario).metrics
        except (ValueError, RuntimeError) as error:
            report.add([Problem("ERROR", f"scenario {scenario.name} on the {kind} plant",
                                " ".join(str(error).split()), "scenario")])
            return
        rms[kind] = {**metrics["ee_rms_error_full_m"], **metrics.get("ee_rms_error_full_rad", {})}
    report.plants = PlantComparison(scenario.name, duration_s, rms)
    for coordinate, sap in rms["sap"].items():
        reduced = rms["reduced"][coordinate]
        difference = abs(sap - reduced) / max(sap, reduced) if max(sap, reduced) > 0 else 0.0
        if difference > PLANT_RMS_TOLERANCE:
            unit, scale = ("mrad", 1e3) if coordinate == "phi" else ("mm", 1e3)
            report.add([Problem(
                "WARNING",
                f"scenario {scenario.name}",
                f"the RMS error of {coordinate} differs by {100 * difference:.0f} % between the "
                f"plants (sap {scale * sap:.3g} {unit}, reduced {scale * reduced:.3g} {unit}, "
                f"over {duration_s:g} s): look for what only the SAP plant applies (the URDF's "
                "limits and collision geometry above) or try a smaller plant.time_step_s",
                "scenario",
            )])
