"""ComputedTorqueReference: ports, a hand-worked case, a grid against eq 57, and a closed loop."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Integrator, LogVectorOutput, Sine

from drake_rbfn.systems.computed_torque_reference import ComputedTorqueReference

INPUTS = ("q", "v", "q_d", "v_d", "vdot_d")
OUTPUTS = ("v_ref", "vdot_ref", "e", "edot")
USES = {
    "v_ref": {"v"},
    "vdot_ref": {"q", "v", "q_d", "v_d", "vdot_d"},
    "e": {"q", "q_d"},
    "edot": {"v", "v_d"},
}
KP, KV = [6000.0, 7000.0], [200.0, 300.0]  # the paper's linear-path and circle gains


def evaluate(system, **inputs):
    context = system.CreateDefaultContext()
    for name, value in inputs.items():
        system.GetInputPort(name).FixValue(context, np.asarray(value, dtype=float))
    return {name: system.GetOutputPort(name).Eval(context).copy() for name in OUTPUTS}


# ------------------------------------------------------------------------ ports and sizes
@pytest.mark.parametrize("Kp, Kv", [(KP, KV), ([1.0, 2.0, 3.0], [4.0, 5.0, 6.0])])
def test_ports_and_sizes(Kp, Kv):
    system = ComputedTorqueReference(Kp, Kv)
    n = len(Kp)
    assert system.num_input_ports() == 5 and system.num_output_ports() == 4
    for name in INPUTS:
        assert system.GetInputPort(name).size() == n
    for name in OUTPUTS:
        assert system.GetOutputPort(name).size() == n
    np.testing.assert_array_equal(system.Kp, Kp)
    np.testing.assert_array_equal(system.Kv, Kv)


def test_each_output_depends_only_on_its_inputs():
    system = ComputedTorqueReference(KP, KV)
    for out in OUTPUTS:
        o = system.GetOutputPort(out).get_index()
        used = {
            i for i in INPUTS if system.HasDirectFeedthrough(system.GetInputPort(i).get_index(), o)
        }
        assert used == USES[out], out


@pytest.mark.parametrize(
    "Kp, Kv, field",
    [
        ([6000.0, 0.0], KV, "Kp"),
        ([6000.0, -1.0], KV, "Kp"),
        (KP, [200.0, np.inf], "Kv"),
        (KP, [200.0, -300.0], "Kv"),
        (KP, [200.0], "Kv"),  # one gain per joint of Kp
        ([], [], "Kp"),
    ],
)
def test_bad_gains_name_the_field(Kp, Kv, field):
    with pytest.raises(ValueError, match=field):
        ComputedTorqueReference(Kp, Kv)


# ---------------------------------------------------------------------------- fixed inputs
def test_hand_worked_case():
    # Kp = diag(100, 4), Kv = diag(20, 4); q = (1, 2), q_d = (0.5, 2.5), v = (0.1, -0.2),
    # v_d = (0.3, 0.3), vdot_d = (1, -1):
    #   E = q_d - q = (-0.5, 0.5), Edot = v_d - v = (0.2, 0.5),
    #   vdot_ref = vdot_d + Kv Edot + Kp E = (1 + 4 - 50, -1 + 2 + 2) = (-45, 3),
    #   v_ref = v, e = -E, edot = -Edot
    out = evaluate(
        ComputedTorqueReference([100.0, 4.0], [20.0, 4.0]),
        q=[1.0, 2.0],
        v=[0.1, -0.2],
        q_d=[0.5, 2.5],
        v_d=[0.3, 0.3],
        vdot_d=[1.0, -1.0],
    )
    # values of O(1..50) with a few roundings each
    np.testing.assert_allclose(out["vdot_ref"], [-45.0, 3.0], rtol=0, atol=1e-13)
    np.testing.assert_array_equal(out["v_ref"], [0.1, -0.2])  # a copy of the input
    np.testing.assert_allclose(out["e"], [0.5, -0.5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(out["edot"], [-0.2, -0.5], rtol=0, atol=1e-15)


# ------------------------------------------------------------------------- grid of inputs
@pytest.mark.parametrize("seed", range(20))
def test_outputs_match_eq_57(seed):
    rng = np.random.default_rng(seed)
    Kp, Kv = rng.uniform(100.0, 8000.0, size=3), rng.uniform(10.0, 300.0, size=3)
    q, v, q_d, v_d, vdot_d = rng.uniform(-3.0, 3.0, size=(5, 3))
    out = evaluate(ComputedTorqueReference(Kp, Kv), q=q, v=v, q_d=q_d, v_d=v_d, vdot_d=vdot_d)
    E, Edot = q_d - q, v_d - v
    # vdot_ref terms reach Kp |E| ~ 5e4: rounding ~1e-11 relative to that scale
    np.testing.assert_allclose(out["vdot_ref"], vdot_d + Kv * Edot + Kp * E, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(out["v_ref"], v)
    # O(6) differences, one rounding
    np.testing.assert_allclose(out["e"], -E, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out["edot"], -Edot, rtol=0, atol=1e-15)


# ---------------------------------------------------------------------------- closed loop
def test_closed_loop_on_a_double_integrator():
    """Exact computed torque on q'' = u gives E'' + Kv E' + Kp E = 0 (eq 57 with Ma = I, Ca = 0).

    Both joints are overdamped with the paper's gains (Kv^2 > 4 Kp), so
    E(t) = c1 exp(s1 t) + c2 exp(s2 t) with s1,2 = (-Kv +- sqrt(Kv^2 - 4 Kp)) / 2.
    """
    Kp, Kv = np.array(KP), np.array(KV)
    amplitude, omega, phase = np.array([0.3, 0.5]), np.array([2.0, 3.0]), np.array([0.1, 0.7])
    q0, v0 = np.array([0.2, -0.4]), np.array([0.0, 1.0])

    builder = DiagramBuilder()
    desired = builder.AddSystem(Sine(amplitude, omega, phase))  # y0, y1, y2 = q_d, v_d, vdot_d
    ref = builder.AddSystem(ComputedTorqueReference(Kp, Kv))
    int_v = builder.AddSystem(Integrator(2))
    int_q = builder.AddSystem(Integrator(2))
    for port, name in zip(("y0", "y1", "y2"), ("q_d", "v_d", "vdot_d"), strict=True):
        builder.Connect(desired.GetOutputPort(port), ref.GetInputPort(name))
    builder.Connect(ref.GetOutputPort("vdot_ref"), int_v.get_input_port())
    builder.Connect(int_v.get_output_port(), int_q.get_input_port())
    builder.Connect(int_v.get_output_port(), ref.GetInputPort("v"))
    builder.Connect(int_q.get_output_port(), ref.GetInputPort("q"))
    e_log = LogVectorOutput(ref.GetOutputPort("e"), builder, publish_period=0.01)
    v_log = LogVectorOutput(ref.GetOutputPort("v_ref"), builder, publish_period=0.01)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    int_q.set_integral_value(int_q.GetMyMutableContextFromRoot(context), q0)
    int_v.set_integral_value(int_v.GetMyMutableContextFromRoot(context), v0)
    simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    simulator.AdvanceTo(0.2)

    E0 = amplitude * np.sin(phase) - q0
    Edot0 = amplitude * omega * np.cos(phase) - v0
    root = np.sqrt(Kv**2 - 4.0 * Kp)
    s1, s2 = (-Kv + root) / 2.0, (-Kv - root) / 2.0
    c1 = (Edot0 - s2 * E0) / (s1 - s2)
    c2 = E0 - c1
    t = e_log.FindLog(context).sample_times()
    assert t[-1] == pytest.approx(0.2, abs=1e-12)
    E_exact = c1[:, None] * np.exp(s1[:, None] * t) + c2[:, None] * np.exp(s2[:, None] * t)
    # error-controlled RK3 at target accuracy 1e-8 on O(0.1) signals; a wrong sign or a swapped
    # gain would be off by O(1e-2) within 10 ms
    np.testing.assert_allclose(e_log.FindLog(context).data(), -E_exact, rtol=0, atol=1e-7)
    # v_ref is the measured velocity: q_d' - E' (Sine derivative minus the error rate)
    E_rate = c1[:, None] * s1[:, None] * np.exp(s1[:, None] * t) + c2[:, None] * s2[
        :, None
    ] * np.exp(s2[:, None] * t)
    v_exact = (amplitude * omega)[:, None] * np.cos(omega[:, None] * t + phase[:, None]) - E_rate
    np.testing.assert_allclose(v_log.FindLog(context).data(), v_exact, rtol=0, atol=1e-6)
