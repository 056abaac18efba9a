"""scripts/adaptive_bounds_study.py, shortened: every adapted parameter inside its bound.

The script's 60 s runs go in the docs; here 3 s of each of its cases (SAP, 1 ms), long enough
for every adapted group to move (the Slotine-Li friction and bias estimates leave their
initial values within the first second, the RBFN weights within the first lap).
"""


import numpy as np
import pytest

from conftest import load_script

DURATION_S = 3.0
DRIFT_WINDOW_S = 1.0


study_module = load_script("scripts/adaptive_bounds_study.py")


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


COULOMB_MAX_NM = 0.05  # N m, tight bounds for the Slotine-Li run
BIAS_MAX_NM = 0.3  # N m
WEIGHT_BOUND_NM = 1.0  # N m, ||W_i|| for the RBFN run


def _tight(case: str):
    """``case`` for 1.5 s with bounds the run presses against (measured without them: the
    Slotine-Li Coulomb estimates rise to 0.09-0.13 N m and the constant torques reach
    -0.43 / +0.88 N m in 1.5 s; the circle_rbfn_tuned weights reach entries of 1.9-2.4 N m
    in 3 s). Slotine-Li's rates are kept at the nominal box's (Gamma scales with the box
    otherwise), so that only the bounds change."""
    s = study_module.load_scenario(case)
    s.plant.kind = "sap"
    s.duration_s = 1.5
    if s.controller.kind == "slotine_li":
        gamma = study_module.build_diagram(s).systems["slotine_li"].gamma
        s.controller.slotine_li.learning_rates = gamma.tolist()
        s.controller.slotine_li.coulomb_max_Nm = COULOMB_MAX_NM
        s.controller.slotine_li.bias_max_Nm = BIAS_MAX_NM
    else:
        s.controller.rbfn.weight_bound = WEIGHT_BOUND_NM
    return s


@pytest.mark.parametrize("case", ["circle_slotine_li", "circle_rbfn_tuned"])
def test_the_projection_holds_bounds_the_run_presses_against(case):
    # On the nominal cases the projections are never needed (the bounds are far); here they
    # are: the parameters run into the bound and must stop there.
    groups = {g["group"]: g for g in study_module.case_summary(_tight(case), 0.5)["groups"]}
    for name, g in groups.items():
        assert g["inside"], (name, g["max_violation"])
    if case == "circle_slotine_li":
        pressed = [groups["coulomb_Nm[0]"], groups["coulomb_Nm[1]"]]
        pressed += [groups["bias_Nm[0]"], groups["bias_Nm[1]"]]
    else:
        pressed = [groups["||W_1||"], groups["||W_2||"]]
    # pressed hard: each comes within 1 % of the bound's width of its upper bound (measured
    # 0.2 % for the Coulomb estimates, 0.07 % for the constant torques, 3e-5 of ||W||'s bound):
    # without the projection they would pass it (unbounded, they reach twice these bounds)
    for g in pressed:
        width = g["upper"] - (g["lower"] or 0.0)  # a ball's norm has no lower bound: 0
        assert g["upper"] - g["max"] < 0.01 * width, (g["group"], g["max"])
