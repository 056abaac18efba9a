"""scripts/plant_agreement_study.py, shortened: SAP tends to the reduced plant as h shrinks.

2 s of linear_rbfn_tuned (metrics over [0.5 s, 2 s]), on the reduced continuous plant and on
SAP at 1 ms and 0.5 ms. SAP's step is first order (semi-implicit step, explicit friction,
torque held over the step), so its difference from the continuous plant should halve with the
step, and the first-order extrapolation ``2 m(h/2) - m(h)`` should land on the reduced plant
up to the second-order remainder. A difference that does not shrink (a modelling difference
between the two plants, e.g. friction, COM or gravity applied differently, or a step that is
not applied) fails the ratio and the extrapolation.
"""


import pytest

from conftest import load_script

CASE = "linear_rbfn_tuned"
DURATION_S = 2.0
STEPS_MS = (1.0, 0.5)

# Measured on this case (norm / x / y): SAP 1 ms differs by +5.2 / +4.2 / +6.0 %, 0.5 ms by
# +2.3 / +1.9 / +2.7 % (ratio 0.44 / 0.45 / 0.45), the first-order extrapolation by -0.5 /
# -0.3 / -0.6 %. The trajectories differ by 14.8 % and 7.4 % (ratio 0.500).
TARGET = 0.10  # the agreement target at 1 ms
# First order: the ratio is 0.5 plus a second-order share (d = a h + b h^2 gives
# (a + b h / 2) / (a + b h)); [0.3, 0.7] admits a second-order term up to ~40 % of the
# first-order one at 1 ms, and rejects no convergence (ratio 1) and second order (0.25).
RATIO_RANGE = (0.3, 0.7)
# The first-order extrapolation leaves the second-order remainder, b h^2 / 2: at the measured
# ratio ~0.45 that is ~0.1 of d(1 ms), ~0.6 %; 2 % is three times that and below the 4-6 %
# difference at 1 ms, so an offset between the plants of that size fails.
EXTRAPOLATION_RTOL = 0.02
# The trajectory difference RMS_t |e_SAP - e_reduced| is the first-order error itself (no
# cancellation between runs' RMS values): its ratio is 0.5 up to the second-order share,
# measured 0.500; 0.4-0.6 admits a second-order term of 20 % of the first-order one.
TRAJECTORY_RATIO_RANGE = (0.4, 0.6)


study_module = load_script("scripts/plant_agreement_study.py")


@pytest.fixture(scope="module")
def entry():
    summary = study_module.study([CASE], STEPS_MS, DURATION_S)
    return summary["cases"][CASE]


@pytest.mark.parametrize("key", ["norm", "x", "y"])
def test_sap_converges_to_the_reduced_plant_at_first_order(entry, key):
    coarse, fine = (entry["sap"][f"{h:g}"]["rel_diff"][key] for h in STEPS_MS)
    assert abs(coarse) <= TARGET, coarse
    assert coarse != 0.0
    assert RATIO_RANGE[0] <= fine / coarse <= RATIO_RANGE[1], (coarse, fine)
    m_coarse, m_fine = (entry["sap"][f"{h:g}"][key] for h in STEPS_MS)
    reduced = entry["reduced"][key]
    assert 2.0 * m_fine - m_coarse == pytest.approx(reduced, rel=EXTRAPOLATION_RTOL)


def test_the_trajectories_converge_at_first_order(entry):
    coarse, fine = (entry["sap"][f"{h:g}"]["rel_diff"]["traj"] for h in STEPS_MS)
    assert coarse > 0.0
    assert TRAJECTORY_RATIO_RANGE[0] <= fine / coarse <= TRAJECTORY_RATIO_RANGE[1], (
        coarse, fine)


def test_fitted_order_and_richardson():
    # the helpers on exact data: d = 0.1 h (first order) and m = 1 + 0.1 h^1.5
    steps = [1.0, 0.5, 0.25]
    assert study_module.fitted_order(steps, [0.1 * h for h in steps]) == pytest.approx(1.0)
    limit, p = study_module.richardson(steps, [1.0 + 0.1 * h**1.5 for h in steps])
    # on the last three of four steps
    assert study_module.richardson([2.0] + steps, [7.0] + [1.0 + 0.1 * h for h in steps]) == (
        pytest.approx(1.0, abs=1e-12), pytest.approx(1.0, abs=1e-12))
    assert limit == pytest.approx(1.0, abs=1e-12)
    assert p == pytest.approx(1.5, abs=1e-12)
    assert study_module.richardson(steps, [1.0, 0.9, 1.0]) == (None, None)  # not monotone
