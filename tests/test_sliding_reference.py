"""SlidingReference: ports, a hand-worked case, a grid against eq 14-17, and a closed loop."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, Integrator, LogVectorOutput, MatrixGain, Sine

from drake_rbfn.systems.sliding_reference import SlidingReference

INPUTS = ("q", "v", "q_d", "v_d", "vdot_d")
OUTPUTS = ("e", "edot", "r", "v_ref", "vdot_ref")
# the inputs each output may depend on (its formula); no others
USES = {
    "e": {"q", "q_d"},
    "edot": {"v", "v_d"},
    "r": {"q", "v", "q_d", "v_d"},
    "v_ref": {"q", "q_d", "v_d"},
    "vdot_ref": {"v", "v_d", "vdot_d"},
}


def evaluate(system, **inputs):
    context = system.CreateDefaultContext()
    for name, value in inputs.items():
        system.GetInputPort(name).FixValue(context, np.asarray(value, dtype=float))
    return {name: system.GetOutputPort(name).Eval(context).copy() for name in OUTPUTS}


# ------------------------------------------------------------------------ ports and sizes
@pytest.mark.parametrize("Lambda", [[6.0, 6.0], [1.0, 2.0, 3.0]])
def test_ports_and_sizes(Lambda):
    system = SlidingReference(Lambda)
    n = len(Lambda)
    assert system.num_input_ports() == 5 and system.num_output_ports() == 5
    for name in INPUTS:
        assert system.GetInputPort(name).size() == n
    for name in OUTPUTS:
        assert system.GetOutputPort(name).size() == n
    np.testing.assert_array_equal(system.Lambda, Lambda)


def test_each_output_depends_only_on_its_inputs():
    system = SlidingReference([6.0, 6.0])
    for out in OUTPUTS:
        o = system.GetOutputPort(out).get_index()
        used = {
            i for i in INPUTS if system.HasDirectFeedthrough(system.GetInputPort(i).get_index(), o)
        }
        assert used == USES[out], out


@pytest.mark.parametrize(
    "Lambda", [[], [6.0, 0.0], [6.0, -1.0], [6.0, np.nan], [[6.0, 0.0], [0.0, 6.0]], "6"]
)
def test_bad_gains_name_the_field(Lambda):
    with pytest.raises(ValueError, match="Lambda"):
        SlidingReference(Lambda)


# ---------------------------------------------------------------------------- fixed inputs
def test_hand_worked_case():
    # Lambda = diag(6, 2); q = (1, 2), q_d = (0.5, 2.5), v = (0.1, -0.2), v_d = (0.3, 0.3),
    # vdot_d = (1, -1):
    #   e = (0.5, -0.5), edot = (-0.2, -0.5), r = edot + Lambda e = (2.8, -1.5),
    #   v_ref = v_d - Lambda e = (-2.7, 1.3), vdot_ref = vdot_d - Lambda edot = (2.2, 0.0)
    out = evaluate(
        SlidingReference([6.0, 2.0]),
        q=[1.0, 2.0],
        v=[0.1, -0.2],
        q_d=[0.5, 2.5],
        v_d=[0.3, 0.3],
        vdot_d=[1.0, -1.0],
    )
    # values of O(1) with one or two roundings each
    np.testing.assert_allclose(out["e"], [0.5, -0.5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(out["edot"], [-0.2, -0.5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(out["r"], [2.8, -1.5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(out["v_ref"], [-2.7, 1.3], rtol=0, atol=1e-15)
    np.testing.assert_allclose(out["vdot_ref"], [2.2, 0.0], rtol=0, atol=1e-15)


def test_zero_error_passes_the_reference_through():
    out = evaluate(
        SlidingReference([6.0, 6.0]),
        q=[0.4, -1.0],
        v=[2.0, 3.0],
        q_d=[0.4, -1.0],
        v_d=[2.0, 3.0],
        vdot_d=[-5.0, 7.0],
    )
    for name in ("e", "edot", "r"):
        np.testing.assert_array_equal(out[name], 0.0)  # x - x is exactly 0
    np.testing.assert_array_equal(out["v_ref"], [2.0, 3.0])
    np.testing.assert_array_equal(out["vdot_ref"], [-5.0, 7.0])


# ------------------------------------------------------------------------- grid of inputs
@pytest.mark.parametrize("seed", range(20))
def test_outputs_match_eq_14_to_17(seed):
    rng = np.random.default_rng(seed)
    Lambda = rng.uniform(0.5, 10.0, size=3)
    q, v, q_d, v_d, vdot_d = rng.uniform(-3.0, 3.0, size=(5, 3))
    out = evaluate(SlidingReference(Lambda), q=q, v=v, q_d=q_d, v_d=v_d, vdot_d=vdot_d)
    e, edot = q - q_d, v - v_d
    # same formulas, same operation order: rounding of O(10) values only
    np.testing.assert_allclose(out["e"], e, rtol=0, atol=1e-14)
    np.testing.assert_allclose(out["edot"], edot, rtol=0, atol=1e-14)
    np.testing.assert_allclose(out["r"], edot + Lambda * e, rtol=0, atol=1e-13)
    np.testing.assert_allclose(out["v_ref"], v_d - Lambda * e, rtol=0, atol=1e-13)
    np.testing.assert_allclose(out["vdot_ref"], vdot_d - Lambda * edot, rtol=0, atol=1e-13)
    # identity: r = v - v_ref (eq 14 and 15 together); O(30) values, a few roundings
    np.testing.assert_allclose(out["r"], v - out["v_ref"], rtol=0, atol=1e-13)


# ---------------------------------------------------------------------------- closed loop
def test_closed_loop_on_a_double_integrator():
    """q'' = vdot_ref - K r makes r' = -K r exactly, so r and e have closed-form solutions.

    With e' = -Lambda e + r and r = r0 exp(-K t):
    e(t) = e0 exp(-Lambda t) + r0 (exp(-K t) - exp(-Lambda t)) / (Lambda - K).
    """
    Lambda, K = np.array([6.0, 6.0]), np.array([15.0, 15.0])  # the paper's gains
    amplitude, omega, phase = np.array([0.3, 0.5]), np.array([2.0, 3.0]), np.array([0.1, 0.7])
    q0, v0 = np.array([0.2, -0.4]), np.array([0.0, 1.0])

    builder = DiagramBuilder()
    desired = builder.AddSystem(Sine(amplitude, omega, phase))  # y0, y1, y2 = q_d, v_d, vdot_d
    ref = builder.AddSystem(SlidingReference(Lambda))
    feedback = builder.AddSystem(MatrixGain(-np.diag(K)))
    total = builder.AddSystem(Adder(2, 2))
    int_v = builder.AddSystem(Integrator(2))
    int_q = builder.AddSystem(Integrator(2))
    for port, name in zip(("y0", "y1", "y2"), ("q_d", "v_d", "vdot_d"), strict=True):
        builder.Connect(desired.GetOutputPort(port), ref.GetInputPort(name))
    builder.Connect(ref.GetOutputPort("r"), feedback.get_input_port())
    builder.Connect(ref.GetOutputPort("vdot_ref"), total.get_input_port(0))
    builder.Connect(feedback.get_output_port(), total.get_input_port(1))
    builder.Connect(total.get_output_port(), int_v.get_input_port())
    builder.Connect(int_v.get_output_port(), int_q.get_input_port())
    builder.Connect(int_v.get_output_port(), ref.GetInputPort("v"))
    builder.Connect(int_q.get_output_port(), ref.GetInputPort("q"))
    e_log = LogVectorOutput(ref.GetOutputPort("e"), builder, publish_period=0.05)
    r_log = LogVectorOutput(ref.GetOutputPort("r"), builder, publish_period=0.05)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    int_q.set_integral_value(int_q.GetMyMutableContextFromRoot(context), q0)
    int_v.set_integral_value(int_v.GetMyMutableContextFromRoot(context), v0)
    simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    simulator.AdvanceTo(1.0)

    e0 = q0 - amplitude * np.sin(phase)
    r0 = v0 - amplitude * omega * np.cos(phase) + Lambda * e0
    t = e_log.FindLog(context).sample_times()
    assert t[-1] == pytest.approx(1.0, abs=1e-12)
    r_exact = r0[:, None] * np.exp(-K[:, None] * t)
    e_exact = e0[:, None] * np.exp(-Lambda[:, None] * t) + (r0 / (Lambda - K))[:, None] * (
        np.exp(-K[:, None] * t) - np.exp(-Lambda[:, None] * t)
    )
    # error-controlled RK3 at target accuracy 1e-8 on O(1) signals: measured global error
    # ~4e-9, so 1e-7 leaves headroom (a sign error in any output is off by O(0.1) in 0.1 s)
    np.testing.assert_allclose(r_log.FindLog(context).data(), r_exact, rtol=0, atol=1e-7)
    np.testing.assert_allclose(e_log.FindLog(context).data(), e_exact, rtol=0, atol=1e-7)
    # and the error has converged: |e(1 s)| ~ |e0| exp(-6) + ... < 1e-2 rad
    assert np.abs(e_log.FindLog(context).data()[:, -1]).max() < 1e-2
