"""scripts/adaptive_bounds_study.py, shortened: every adapted parameter inside its bound.

The script's 60 s runs go in the docs; here 3 s of each of its cases (SAP, 1 ms), long enough
for every adapted group to move (the Slotine-Li friction and bias estimates leave their
initial values within the first second, the RBFN weights within the first lap).
"""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "adaptive_bounds_study.py"
DURATION_S = 3.0
DRIFT_WINDOW_S = 1.0


def _load():
    spec = importlib.util.spec_from_file_location("adaptive_bounds_study", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


study_module = _load()


@pytest.fixture(scope="module")
def summary():
    return study_module.study(study_module.CASES, DURATION_S, DRIFT_WINDOW_S)


def test_every_group_stays_inside_its_bound(summary):
    # The projections make the bound invariant (zero outward rate on it) and the laws without
    # one have an invariant set (the script's docstring): no sample may leave it. Exactly 0,
    # not a tolerance: the smooth projection stops the outward rate before the bound, and the
    # invariant sets of the unprojected laws are reached only asymptotically.
    for case, entry in summary["cases"].items():
        for g in entry["groups"]:
            assert g["inside"], (case, g["group"], g["max_violation"])
            if g["closest_to_bound_fraction"] is not None:
                assert g["closest_to_bound_fraction"] >= 0.0, (case, g["group"])


def test_the_groups_are_the_controllers_and_they_adapt(summary):
    # The check above is empty if nothing moves or a group is missing.
    cases = summary["cases"]
    assert set(cases) == set(study_module.CASES)
    names = {case: [g["group"] for g in e["groups"]] for case, e in cases.items()}
    assert names["circle_rbfn_tuned"] == ["W_1", "W_2", "c", "sigma"]
    assert names["circle_full"] == ["W_1", "W_2", "c", "sigma"]
    # 10 lumped inertial parameters, then Coulomb, viscous and bias per joint
    assert len(names["circle_slotine_li"]) == 16
    bounds = {case: {g["group"]: g["bound"] for g in e["groups"]} for case, e in cases.items()}
    assert set(bounds["circle_slotine_li"].values()) == {"projection"}
    assert bounds["circle_rbfn_tuned"]["c"] == bounds["circle_rbfn_tuned"]["sigma"] == "fixed"
    assert bounds["circle_full"]["c"] == "law (31)"
    for case, e in cases.items():
        for g in e["groups"]:
            if g["fixed"]:  # not adapted: every sample equals the initial value
                assert g["drift_abs"] == 0.0 and g["max_violation"] == 0.0, (case, g["group"])
            elif case != "circle_full":  # the paper's law barely moves (its output <= 1 N m)
                assert g["max"] - g["min"] > 0.0, (case, g["group"])
    # the Slotine-Li friction estimates start on their lower bound 0 and must rise off it
    coulomb = [g for g in cases["circle_slotine_li"]["groups"] if g["group"].startswith("coul")]
    assert all(g["max"] > 0.01 for g in coulomb)


def test_the_checker_flags_a_parameter_outside_its_bound():
    t = np.linspace(0.0, 2.0, 21)
    values = np.column_stack([np.linspace(0.0, 1.2, 21), np.zeros(21)])
    group = study_module.Group("p", t, values, np.array([0.0, -1.0]), np.array([1.0, 1.0]),
                               "projection", "")
    g = study_module.group_summary(group, 1.0)
    assert not g["inside"]
    assert g["max_violation"] == pytest.approx(0.2, abs=1e-12)
    assert g["closest_to_bound_fraction"] == pytest.approx(-0.2, abs=1e-12)
    # drift over [1, 2] s: 0.6, relative to the width 1 and to the excursion 1.2
    assert g["drift_abs"] == pytest.approx(0.6, abs=1e-12)
    assert g["drift_rel_bound"] == pytest.approx(0.6, abs=1e-12)
    assert g["drift_rel_excursion"] == pytest.approx(0.5, abs=1e-12)
