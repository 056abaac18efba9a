"""PdFeedback: ports, outputs at a grid of inputs against eq 17, and a closed loop."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Integrator, LogVectorOutput

from drake_rbfn.systems.pd_feedback import PdFeedback


def tau(system, r):
    context = system.CreateDefaultContext()
    system.GetInputPort("r").FixValue(context, np.asarray(r, dtype=float))
    return system.GetOutputPort("tau").Eval(context).copy()


@pytest.mark.parametrize("K", [[15.0, 15.0], [1.0, 2.0, 3.0]])
def test_ports_and_sizes(K):
    system = PdFeedback(K)
    assert system.num_input_ports() == 1 and system.num_output_ports() == 1
    assert system.GetInputPort("r").size() == len(K)
    assert system.GetOutputPort("tau").size() == len(K)
    assert system.HasDirectFeedthrough(0, 0)
    np.testing.assert_array_equal(system.K, K)


@pytest.mark.parametrize("K", [[15.0, 0.0], [-15.0, 15.0], [np.nan, 1.0], []])
def test_bad_gains_name_the_field(K):
    with pytest.raises(ValueError, match=r"PdFeedback K = "):
        PdFeedback(K)


def test_hand_worked_case():
    # K = diag(15, 2), r = (0.2, -3) -> tau = (-3, 6) N m; one rounding of 15 * 0.2
    np.testing.assert_allclose(tau(PdFeedback([15.0, 2.0]), [0.2, -3.0]), [-3.0, 6.0], atol=1e-15)


@pytest.mark.parametrize("r1", [-2.0, -0.1, 0.0, 0.7, 5.0])
@pytest.mark.parametrize("r2", [-1.0, 0.0, 3.0])
def test_output_is_minus_K_r(r1, r2):
    K = np.array([15.0, 4.5])
    # one product per entry, as in eq 17: rounding only
    np.testing.assert_allclose(tau(PdFeedback(K), [r1, r2]), -K * [r1, r2], rtol=0, atol=1e-14)


def test_closed_loop_decays_at_rate_K():
    # r' = tau = -K r, so r(t) = r0 exp(-K t): the sign and size of the gain, end to end
    K, r0 = np.array([15.0, 3.0]), np.array([1.0, -2.0])
    builder = DiagramBuilder()
    feedback = builder.AddSystem(PdFeedback(K))
    integrator = builder.AddSystem(Integrator(2))
    builder.Connect(feedback.GetOutputPort("tau"), integrator.get_input_port())
    builder.Connect(integrator.get_output_port(), feedback.GetInputPort("r"))
    log = LogVectorOutput(integrator.get_output_port(), builder, publish_period=0.05)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    integrator.set_integral_value(integrator.GetMyMutableContextFromRoot(context), r0)
    simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    simulator.AdvanceTo(0.5)
    t = log.FindLog(context).sample_times()
    assert t[-1] == pytest.approx(0.5, abs=1e-12)
    # error-controlled RK3 at target accuracy 1e-8 on O(1) signals; a wrong sign grows as
    # exp(+K t) and a wrong gain is off by O(0.1) within 0.05 s
    exact = r0[:, None] * np.exp(-K[:, None] * t)
    np.testing.assert_allclose(log.FindLog(context).data(), exact, rtol=0, atol=1e-7)
