"""RbfnBank in continuous mode: the widths' projection bound held under the simulator's
error-controlled integrator.

The fully tuned network's equal-budget tuning (docs/tuning/ideal/circle_rbfn_tuned_full,
trials.csv) lost 10 of 64 trials at the start with ``RbfnBank variance sigma[...] < 0``:
an explicit Runge-Kutta stage of a large step evaluated the law at a trial state whose width
had jumped through its lower bound (sigma_min = 0.2) to a negative value, and the bank
raised there, although the projected flow itself never leaves the bounds. The bank now
evaluates its output and its law at the state projected onto the bounds (the identity inside
them), so every width the networks use lies inside [sigma_min, sigma_max] and the step is
left to the integrator's error control.
"""

import numpy as np
import pytest

from drake_rbfn.scenario import load_scenario
from drake_rbfn.simulate import simulate
from drake_rbfn.systems.rbfn_bank import RbfnBank, RbfnConfig


def trial_4():
    """Trial 4 of that study (its parameters from trials.csv), its first 0.5 s, logged every
    millisecond. On the code before the fix it stopped at t = 1 ms with
    ``sigma[joint 0, unit 18] = -0.132``."""
    s = load_scenario("circle_rbfn_tuned_full")
    c, r = s.controller, s.controller.rbfn
    c.Lambda = [6.354203216989102] * 2
    c.K = [1.6893430518426304, 1.020071779925048]
    r.learning_rate_weights = [1048.138193331658] * 2
    r.leakage_weights = 9.832953580348993e-05
    r.initial_sigma = 0.5880560788551351
    r.inputs[0].scale = 1.0299462487866997
    r.inputs[1].scale = 2.8389795981574952
    r.learning_rate_centres = [1445.5890397615738] * 2
    r.learning_rate_sigmas = [288.78290538511345] * 2
    r.leakage_centres = 0.0015284548790514562
    r.leakage_sigmas = 0.027422146952889564
    s.duration_s, s.metric_window_start_s = 0.5, 0.0
    s.parameter_log_period_s = 1e-3
    return s


def test_the_tuned_network_that_stopped_with_a_negative_width_runs_inside_its_bounds():
    s = trial_4()
    result = simulate(s, stall=None)
    assert result.t[-1] == pytest.approx(s.duration_s)
    _, _, sigma = result.rbfn_arrays()
    lo, hi = s.controller.rbfn.sigma_min, s.controller.rbfn.sigma_max
    # The widths move (the law is active), and the state stays on the bounds to within the
    # integrator's error: the evaluated widths are clipped exactly, the state itself is what
    # the error-controlled step accepted (relative accuracy 1e-4 by default; 1e-3 of the
    # bound is ten times that).
    assert np.ptp(sigma) > 0.1
    assert sigma.min() >= lo * (1 - 1e-3)
    assert sigma.max() <= hi * (1 + 1e-3)
    layer = s.controller.rbfn.projection_layer * (hi - lo)
    assert sigma.min() < lo + layer  # some width entered its lower bound's boundary layer


def _bank(**kw) -> tuple[RbfnBank, object]:
    config = RbfnConfig(law="gradient", learning_rate_weights=[10.0, 10.0],
                        learning_rate_centres=[5.0, 5.0], learning_rate_sigmas=[5.0, 5.0],
                        initial_sigma=0.5, sigma_min=0.2, sigma_max=1.0, **kw)
    bank = RbfnBank(config, 2, True)
    context = bank.CreateDefaultContext()
    for name in ("e", "edot", "r"):
        bank.GetInputPort(name).FixValue(context, np.array([0.3, -0.2]))
    return bank, context


def test_a_state_past_a_bound_is_evaluated_on_it():
    """Output and derivatives at a width beyond sigma_min (or below zero) are those at the
    width on the bound: continuous in the state (the projection is Lipschitz), defined
    everywhere, and the identity inside the bounds."""
    bank, context = _bank()
    W, c, sigma = bank.unpack(bank.initial_state())
    W[:] = np.linspace(-2.0, 2.0, W.size).reshape(W.shape)

    def evaluate(s):
        context.SetContinuousState(bank.pack(W, c, s))
        d = bank.EvalTimeDerivatives(context).CopyToVector()
        return bank.GetOutputPort("y").Eval(context).copy(), d

    on = sigma.copy()
    on[0, 3] = 0.2
    for past in (0.15, 0.0, -0.13):
        beyond = sigma.copy()
        beyond[0, 3] = past
        y_on, d_on = evaluate(on)
        y_past, d_past = evaluate(beyond)
        np.testing.assert_array_equal(y_past, y_on)
        np.testing.assert_array_equal(d_past, d_on)
    inside = sigma.copy()
    inside[0, 3] = 0.21
    y_in, _ = evaluate(inside)
    assert not np.array_equal(y_in, evaluate(on)[0])  # inside: the state's own width


def test_without_a_lower_bound_a_non_positive_width_still_stops_the_run():
    """sigma_min = 0 sets no bound to hold: a width <= 0 is an error, as before."""
    config = RbfnConfig(law="gradient", learning_rate_weights=[10.0, 10.0],
                        learning_rate_centres=[5.0, 5.0], learning_rate_sigmas=[5.0, 5.0],
                        initial_sigma=0.5, sigma_max=1.0)
    bank = RbfnBank(config, 2, True)
    context = bank.CreateDefaultContext()
    for name in ("e", "edot", "r"):
        bank.GetInputPort(name).FixValue(context, np.zeros(2))
    W, c, sigma = bank.unpack(bank.initial_state())
    sigma[1, 0] = -0.1
    context.SetContinuousState(bank.pack(W, c, sigma))
    with pytest.raises(RuntimeError, match=r"sigma\[joint 1, unit 0\] = .*-0\.1"):
        bank.EvalTimeDerivatives(context)
