"""End to end: the six paper cases (shortened) on both plants, and the exact-model CTC check.

Shortened runs last 2 s with the disturbance step moved from 2.5 s to 1 s, so that the
transient, the metric window [0.5 s, T] and the disturbance all fall inside.
"""

import numpy as np
import pytest

from drake_rbfn.scenario import PAPER_CASES, load_scenario
from drake_rbfn.simulate import simulate

SHORT_S = 2.0


def shortened(name, plant="sap"):
    s = load_scenario(name)
    s.duration_s = SHORT_S
    s.plant.kind = plant
    s.plant.disturbance.start_time_s = 1.0
    return s


@pytest.fixture(scope="module")
def runs():
    """Each case on both plants, simulated once for the tests below."""
    return {
        (name, plant): simulate(shortened(name, plant))
        for name in PAPER_CASES
        for plant in ("sap", "reduced")
    }


@pytest.mark.parametrize("name", PAPER_CASES)
def test_case_runs_with_the_loop_closed(runs, name):
    r = runs[(name, "sap")]
    n = r.t.size
    assert r.t[0] == 0.0 and r.t[-1] == pytest.approx(SHORT_S, abs=1e-9)
    # one sample per plant step (1 ms)
    assert n == int(round(SHORT_S / r.scenario.plant.time_step_s)) + 1
    for series in (r.q_a, r.q_d, r.p, r.p_d, r.tau):
        assert series.shape[0] == n and np.all(np.isfinite(series))
    # SAP's ball constraint: <= 1e-6 m required (measured <= 3e-7 m on the paper's runs).
    assert r.metrics["max_loop_closure_error_m"] <= 1e-6
    # The controller converges from the start offset: after 0.5 s the error stays below the
    # initial distance to the path (1.4 mm linear, 5 mm circle).
    offset = np.linalg.norm(r.p[0] - r.p_d[0])
    window = r.t >= 0.5
    assert np.abs(r.p - r.p_d)[window].max() < offset
    # the torque parts add up to the applied torque (same samples, algebra)
    np.testing.assert_allclose(sum(r.tau_parts.values()), r.tau, atol=1e-12)


@pytest.mark.parametrize("name", ["linear_weights", "circle_weights"])
def test_weights_only_keeps_centres_and_variances(runs, name):
    r = runs[(name, "sap")]
    W, c, sigma = r.rbfn_arrays()
    np.testing.assert_array_equal(c, np.broadcast_to(c[0], c.shape))
    np.testing.assert_array_equal(sigma, np.full(sigma.shape, 0.141))
    assert np.abs(W - 0.1).max() > 0  # the weights do adapt


@pytest.mark.parametrize("name", PAPER_CASES)
def test_sap_agrees_with_reduced_plant(runs, name):
    sap, red = runs[(name, "sap")], runs[(name, "reduced")]
    for axis in ("x", "y"):
        a = sap.metrics["ee_rms_error_m"][axis]
        b = red.metrics["ee_rms_error_m"][axis]
        # SAP is first order in its step: the plant convergence study gives ~2e-4 rad worst-case
        # joint difference at 1 ms, and on the paper's runs the RMS errors of the two plants
        # differ by <= 0.12 %. 1 % leaves margin while a wrong friction, disturbance or model
        # term (each > 10 % of the RMS error) fails.
        assert a == pytest.approx(b, rel=1e-2), (axis, a, b)
    assert red.metrics["max_loop_closure_error_m"] <= 1e-14  # closed by construction


def test_ctc_with_exact_model_tracks_exactly():
    s = load_scenario("circle_ctc")
    s.duration_s = 2.0
    s.plant.kind = "reduced"
    s.controller.nominal_com_scale = 1.0
    s.plant.friction.coulomb_Nm = 0.0
    s.plant.friction.viscous_Nms = 0.0
    s.plant.disturbance.magnitude_Nm = [0.0, 0.0]
    r = simulate(s)
    error = np.linalg.norm(r.p - r.p_d, axis=1)
    # Exact cancellation: E'' + Kv E' + Kp E = 0, so after the transient (slowest pole
    # 7000/300 ~ 23 1/s: e^-23 ~ 1e-10 after 1 s) only integrator error remains
    # (measured 4e-10 m with RK3 at accuracy 1e-4).
    assert error[r.t >= 1.0].max() < 1e-6
    assert error[0] > 1e-3  # it did start 5 mm off the path
