"""loop_design: each joint's sampled loop against Drake's own linearisation of the same loop
built from the controller's blocks, against a simulated step response on a continuous plant,
the design against its stated margin, and the scenario's fields, warning and command.

The loop of the checks is the hardware profile's (1 kHz, one sample of delay, the filtered
difference at 100 Hz, a 1 kHz current loop) on one joint of the five-bar's inertia
(0.024 kg m^2, Fv = 2.2 N m s/rad).
"""

import json
import math
import warnings
from dataclasses import replace

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    DiscreteTimeApproximation,
    Simulator,
    SimulatorConfig,
)
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Demultiplexer,
    DiscreteTimeDelay,
    Linearize,
    LinearSystem,
    MatrixGain,
    ZeroOrderHold,
)

from drake_rbfn import cli
from drake_rbfn import loop_design as ld
from drake_rbfn.diagram import build_diagram
from drake_rbfn.plants import current_loop
from drake_rbfn.scenario import load_scenario, scenario_to_yaml, validate_scenario
from drake_rbfn.systems.computed_torque_reference import ComputedTorqueReference
from drake_rbfn.systems.pd_feedback import PdFeedback
from drake_rbfn.systems.rbfn_bank import RbfnBank, RbfnConfig, RbfnInput
from drake_rbfn.systems.sliding_reference import SlidingReference
from drake_rbfn.systems.velocity_estimator import velocity_estimator

T, M, FV, CURRENT_HZ, FILTER_HZ = 1e-3, 0.024, 2.2, 1000.0, 100.0


def joint_loop(delay=1, velocity="difference", filter_hz=FILTER_HZ, inertia=(M, M)):
    make = ld.difference_estimator if velocity == "difference" else ld.sensor_estimator
    estimator = make(T, filter_hz)
    return ld.JointLoop("a1", T, delay, inertia, float(np.mean(inertia)), FV, CURRENT_HZ,
                        lambda m: estimator)


SLIDING = ld.JointGains("sliding", K=3.0, Lambda=100.0, adaptation=150.0)
CTC = ld.JointGains("ctc", Kp=2.0e4, Kv=280.0)


def _continuous_joint():
    """The joint behind its current loop, continuous: the station's ``current_loop`` (its
    continuous form) into ``m qdd = tau - Fv qd``; input the torque command, output (q, v)."""
    b = DiagramBuilder()
    lag = b.AddSystem(current_loop([CURRENT_HZ], 0.0))
    joint = b.AddSystem(LinearSystem(np.array([[0.0, 1.0], [0.0, -FV / M]]),
                                     np.array([[0.0], [1.0 / M]]), np.eye(2), np.zeros((2, 1))))
    b.Connect(lag.get_output_port(), joint.get_input_port())
    b.ExportInput(lag.get_input_port(), "u")
    b.ExportOutput(joint.get_output_port(), "y")
    return b.Build()


def drake_loop(gains: ld.JointGains, *, delay=1, plant="discrete", bank=None):
    """The closed loop built from the controller's own blocks: the delay lines of the
    station (``DiscreteTimeDelay(T, delay - 1)``), the controller's ``velocity_estimator``,
    ``ComputedTorqueReference`` or ``SlidingReference`` + ``PdFeedback``, the model term
    ``Ma^ vdot_ref`` as a gain, the adaptation as a forward-Euler integral of r. ``plant``:
    "discrete" (the continuous joint linearised by Drake and discretised by zero-order hold)
    or "continuous" (the continuous joint behind a ``ZeroOrderHold``, for simulation).
    ``bank``: a sampled one-joint ``RbfnBank`` on the desired velocity (held at 0) in place
    of the integral."""
    b = DiagramBuilder()
    if plant == "discrete":
        joint = _continuous_joint()
        context = joint.CreateDefaultContext()
        joint.get_input_port().FixValue(context, [0.0])
        body = b.AddSystem(DiscreteTimeApproximation(Linearize(joint, context), T))
        u_in, y_out = body.get_input_port(), body.get_output_port()
    else:
        body = b.AddSystem(_continuous_joint())
        hold = b.AddSystem(ZeroOrderHold(T, 1))
        b.Connect(hold.get_output_port(), body.get_input_port())
        u_in, y_out = hold.get_input_port(), body.get_output_port()
    split = b.AddSystem(Demultiplexer(2))
    b.Connect(y_out, split.get_input_port())
    q_port = split.get_output_port(0)
    delays = []
    if delay:
        line = b.AddNamedSystem("position_delay", DiscreteTimeDelay(T, delay - 1, 1))
        b.Connect(q_port, line.get_input_port())
        q_port = line.get_output_port()
        delays.append(line)
    estimator = b.AddNamedSystem("velocity_estimator", velocity_estimator(T, [FILTER_HZ]))
    b.Connect(q_port, estimator.get_input_port())
    zero = b.AddSystem(ConstantVectorSource([0.0]))
    if gains.kind == "ctc":
        ref = b.AddSystem(ComputedTorqueReference(Kp=[gains.Kp], Kv=[gains.Kv]))
    else:
        ref = b.AddSystem(SlidingReference(Lambda=[gains.Lambda]))
    b.Connect(q_port, ref.GetInputPort("q"))
    b.Connect(estimator.get_output_port(), ref.GetInputPort("v"))
    for name in ("q_d", "v_d", "vdot_d"):
        b.Connect(zero.get_output_port(), ref.GetInputPort(name))
    model = b.AddSystem(MatrixGain(np.array([[M]])))  # Ma^ vdot_ref (v_ref's terms: ~0)
    b.Connect(ref.GetOutputPort("vdot_ref"), model.get_input_port())
    parts = [model.get_output_port()]
    if gains.kind == "sliding":
        pd = b.AddSystem(PdFeedback(K=[gains.K]))
        b.Connect(ref.GetOutputPort("r"), pd.get_input_port())
        parts.append(pd.get_output_port())
        if bank is not None:  # the network's output, its weights stepped by its law
            network = b.AddNamedSystem("rbfn_bank", bank)
            b.Connect(zero.get_output_port(), network.GetInputPort("v_d"))
            b.Connect(ref.GetOutputPort("r"), network.GetInputPort("r"))
            parts.append(network.GetOutputPort("y"))
        elif gains.adaptation:  # theta+ = theta - T g r, tau = theta (Y frozen)
            adapt = b.AddNamedSystem("adaptation", LinearSystem(
                [[1.0]], [[-T * gains.adaptation]], [[1.0]], [[0.0]], T))
            b.Connect(ref.GetOutputPort("r"), adapt.get_input_port())
            parts.append(adapt.get_output_port())
    torque = b.AddSystem(Adder(len(parts), 1))
    for k, port in enumerate(parts):
        b.Connect(port, torque.get_input_port(k))
    b.Connect(torque.get_output_port(), u_in)
    return b.Build(), delays, estimator, body


def discrete_jacobian(diagram) -> np.ndarray:
    """d x_(k+1) / d x_k of a discrete Diagram's one periodic update, by Drake's automatic
    differentiation of that update (what ``Linearize`` does, for a Diagram whose discrete
    state comes in several groups, which ``Linearize`` does not take)."""
    ad = diagram.ToAutoDiffXd()
    context = ad.CreateDefaultContext()
    sizes = [context.get_discrete_state(k).size()
             for k in range(context.num_discrete_state_groups())]
    seed = InitializeAutoDiff(np.zeros(sum(sizes))).ravel()
    for k, start in enumerate(np.cumsum([0, *sizes[:-1]])):
        context.SetDiscreteState(k, seed[start:start + sizes[k]])
    update = ad.EvalUniquePeriodicDiscreteUpdate(context)
    return ExtractGradient(np.concatenate([update.get_vector(k).CopyToVector()
                                           for k in range(len(sizes))]))


@pytest.mark.parametrize("gains", [CTC, SLIDING, ld.JointGains("sliding", K=15.0, Lambda=6.0)],
                         ids=["ctc", "sliding_adaptive", "sliding_paper"])
@pytest.mark.parametrize("delay", [1, 2])
def test_closed_loop_poles_are_drakes_linearisation_and_the_roots_of_one_plus_L(gains, delay):
    """The closed loop's poles (loop_design's state-space loop) equal the eigenvalues of
    Drake's linearisation of the loop built from the controller's blocks (to 1e-9: two
    factorisations of the same ~10 x 10 matrix), and 1 + L(p) = 0 at each (relative 1e-7):
    the frequency response and the state-space loop are one model."""
    diagram, *_ = drake_loop(gains, delay=delay)
    drake_poles = np.linalg.eigvals(discrete_jacobian(diagram))
    loop = joint_loop(delay=delay)
    ours = ld.poles(loop, gains, M)
    # Drake's loop has no state for an unused velocity delay line: compare the nonzero poles
    # (the delay lines' are at z = 0, where the sensitivity of a defective eigenvalue makes
    # them ~1e-5 off zero in both)
    big = lambda p: np.sort_complex(p[np.abs(p) > 1e-3])  # noqa: E731
    np.testing.assert_allclose(big(ours), big(drake_poles), atol=1e-9)
    p = big(ours)
    L = ld.loop_gain(loop, gains, M, p)
    np.testing.assert_allclose(1.0 + L, 0.0, atol=1e-7 * np.max(np.abs(L)))
    stable = bool(np.all(np.abs(drake_poles) < 1))
    assert ld.margins(loop, gains, M).stable == stable


def simulated_and_predicted(gains, *, delay=1, duration_s=0.3, q0=1e-3, bank=None):
    """q(t_k) of the loop on the continuous plant (Drake's RK5 at a fixed step of T / 100:
    a local error ~(w h)^6 / 720 ~ 1e-10 for the current loop's w = 6283 1/s), and q_k of
    loop_design's closed-loop matrix iterated from the same state: the plant at rest at q0,
    the delay line and the estimator holding q0, the adaptation zero."""
    diagram, delays, estimator, body = drake_loop(gains, delay=delay, plant="continuous",
                                                  bank=bank)
    simulator = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta5",
                                         max_step_size=T / 100, use_error_control=False),
                         simulator)
    context = simulator.get_mutable_context()
    body.GetMyMutableContextFromRoot(context).SetContinuousState([0.0, q0, 0.0])
    for line in delays:  # filled with the first reading, as the station's
        mine = line.GetMyMutableContextFromRoot(context)
        mine.SetDiscreteState(np.full(mine.get_discrete_state_vector().size(), q0))
    estimator.GetMyMutableContextFromRoot(context).SetDiscreteState([q0, 0.0])
    steps = round(duration_s / T)
    simulated = []
    for k in range(steps):
        simulator.AdvanceTo(k * T)
        simulated.append(body.GetOutputPort("y").Eval(body.GetMyContextFromRoot(context))[0])
    loop = joint_loop(delay=delay)
    A = ld.closed_loop_matrix(loop, gains, M)
    # the state: plant (q, v, tau_a), q's and v's delay lines, estimator, adaptation
    x = np.zeros(A.shape[0])
    x[0] = q0
    x[3:3 + delay] = q0
    x[3 + 2 * delay] = q0
    predicted = []
    for _ in range(steps):
        predicted.append(x[0])
        x = A @ x
    return np.array(simulated), np.array(predicted), loop


def _bandwidth_with_margin(kind, target_deg, delay=1):
    """The bandwidth of the family's gains (zeta = 1) whose phase margin is target_deg."""
    lo, hi = 1.0, math.pi / T
    for _ in range(80):
        mid = math.sqrt(lo * hi)
        g = ld.family_gains(kind, mid, 1.0, M)
        if ld.margins(joint_loop(delay=delay), g, M).phase_margin_deg > target_deg:
            lo = mid
        else:
            hi = mid
    return lo


@pytest.mark.parametrize("target, settles", [(45.0, True), (-10.0, False)])
def test_a_step_response_on_the_continuous_plant_is_the_predicted_one(target, settles):
    """Sliding gains at a phase margin of +45 deg settle, at -10 deg diverge; either way the
    sampled response of the continuous plant (integrated by Drake, not discretised) is the
    one the loop's model predicts, sample by sample (to 1e-6 of its largest value: the
    integrator's accuracy)."""
    w = _bandwidth_with_margin("sliding", target)
    gains = ld.family_gains("sliding", w, 1.0, M)
    assert ld.margins(joint_loop(), gains, M).phase_margin_deg == pytest.approx(target, abs=1e-6)
    simulated, predicted, loop = simulated_and_predicted(gains)
    np.testing.assert_allclose(simulated, predicted, atol=1e-6 * np.abs(predicted).max())
    rho = np.max(np.abs(ld.poles(loop, gains, M)))
    late = np.abs(simulated[-50:]).max()
    if settles:
        assert rho < 1 and late < 1e-3 * 1e-3  # from 1 mrad to below 1 urad
    else:
        assert rho > 1 and late > 1e-2  # from 1 mrad to over 10 mrad


def test_the_network_weight_law_is_the_integral_of_r_the_model_says():
    """The sampled RbfnBank's output in the loop (gradient law, weights only, inputs held: its
    regressor frozen) is the model's integral of r with gain G_W |Psi|^2: the simulated
    response equals the predicted one (to 1e-6 of its largest value, as above)."""
    config = RbfnConfig(law="gradient", inputs=[RbfnInput(signal="v_d", scale=1.0)],
                        num_units=5, centre_grid=[-1.0, -0.5, 0.0, 0.5, 1.0], initial_sigma=0.5,
                        initial_weight=0.0, bias_unit=True, learning_rate_weights=[300.0],
                        learning_rate_centres=[0.0], learning_rate_sigmas=[0.0])
    zero = np.zeros((3, 1))
    g = ld.network_gains(config, False, ld.PathSamples(zero, zero, zero, zero[0])).total[0]
    # Psi at v_d = 0: the bias's 1 and exp(-x^2 / (2 0.5^2)) at x = 0, +-0.5, +-1
    assert g == pytest.approx(300.0 * (2.0 + 2 * math.exp(-1.0) + 2 * math.exp(-4.0)),
                              rel=1e-14)
    gains = replace(ld.family_gains("sliding", 120.0, 1.0, M), adaptation=g)
    bank = RbfnBank(config, 1, False, sample_period_s=T)
    simulated, predicted, _ = simulated_and_predicted(gains, bank=bank)
    np.testing.assert_allclose(simulated, predicted, atol=1e-6 * np.abs(predicted).max())
    without, _, _ = simulated_and_predicted(replace(gains, adaptation=0.0))
    assert np.abs(simulated - without).max() > 1e-2 * np.abs(predicted).max()  # it acts


@pytest.mark.parametrize("kind, gm", [("ctc", 0.0), ("sliding", 0.0), ("sliding", 10.0)])
def test_the_design_meets_its_margins_at_the_highest_bandwidth(kind, gm):
    """The designed gains keep the stated margins at every inertia of the range, recomputed
    on a 20x finer grid without the bisection; 0.1 % more bandwidth misses one of them."""
    loop = joint_loop(inertia=(0.018, 0.025))
    design = ld.design_joint(loop, kind, phase_margin_deg=45.0, gain_margin_db=gm)
    assert design.margins.meets(45.0, gm)
    fine = np.geomspace(1e-5 * math.pi / T, math.pi / T, 40_000)
    for m in loop.inertias():
        L = ld.loop_gain(loop, design.gains, m, np.exp(1j * fine * T))
        near = np.abs(np.abs(L) - 1) < 1e-3
        assert np.degrees(np.angle(-L[near])).min() >= 45.0 - 0.05
    more = ld.family_gains(kind, design.bandwidth_rad_s * 1.001, 1.0, loop.mean_inertia_kgm2)
    assert not ld.worst_margins(loop, more).meets(45.0, gm)


def test_the_adaptation_bound_keeps_the_margin_and_is_the_largest():
    loop = joint_loop(inertia=(0.018, 0.025))
    design = ld.design_joint(loop, "sliding", phase_margin_deg=45.0, adaptation=1e9,
                             adaptation_share=0.2)
    g = design.adaptation_bound
    assert design.gains.adaptation == g and design.pd_margins.phase_margin_deg >= 54.0 - 1e-6
    assert design.margins.meets(45.0)
    assert ld.worst_margins(loop, replace(design.gains, adaptation=1.01 * g)
                            ).phase_margin_deg < 45.0
    # the share of the margin it may take is what it takes, within the bisection's 1e-6
    assert design.margins.phase_margin_deg == pytest.approx(45.0, abs=1e-3)


def test_a_better_loop_allows_a_higher_bandwidth():
    """No delay, or a velocity sensor, raises the designed bandwidth; two samples lower it."""
    def w(**kw):
        return ld.design_joint(joint_loop(**kw), "sliding", phase_margin_deg=45.0).bandwidth_rad_s
    profile = w()
    assert w(delay=0) > 1.3 * profile
    assert profile > 1.15 * w(delay=2)
    assert w(velocity="measured", filter_hz=0.0) > 1.2 * profile


# ------------------------------------------------------------------ the scenario's side
def test_the_design_fields_are_checked_in_one_line():
    s = load_scenario("circle_ctc", profile="hardware")
    for change, message in [
        (dict(phase_margin_deg=95.0), r"phase_margin_deg = 95.0: expected a value in \[0, 90\)"),
        (dict(phase_margin_deg=45.0, bandwidth_rad_s=100.0), "two designs; keep one"),
        (dict(gain_margin_db=-1.0), "gain_margin_db = -1.0"),
        (dict(adaptation_share=1.0), r"adaptation_share = 1.0: expected a value in \(0, 1\)"),
    ]:
        t = load_scenario("linear_ctc", profile="hardware")
        t.controller.Kp, t.controller.Kv = [7000.0, 7000.0], [300.0, 300.0]
        for key, value in change.items():
            setattr(t.controller.design, key, value)
        with pytest.raises(ValueError, match=message) as error:
            validate_scenario(t)
        assert "\n" not in str(error.value)
    s.controller.design.phase_margin_deg = 45.0
    s.controller.sample_period_s = 0.0
    s.sensors = load_scenario("circle_ctc").sensors
    with pytest.raises(ValueError, match="needs a sampled controller"):
        validate_scenario(s)


def test_low_margins_warn_in_one_line_and_the_ideal_loop_does_not():
    """linear_slotine_li under the hardware profile: the paper's K leave 3-8 deg; the
    paper's case in the ideal loop builds without a margin warning (a continuous loop)."""
    with pytest.warns(ld.LoopMarginWarning) as caught:
        handles = build_diagram(load_scenario("linear_slotine_li", profile="hardware"))
    (line,) = [str(w.message) for w in caught if w.category is ld.LoopMarginWarning]
    assert "\n" not in line
    assert line.startswith("linear_slotine_li: the gains leave less than 20 deg of phase "
                           "margin in this sampled loop: a1 +")
    margins = handles.loop_margins
    assert margins["joints"] == ["a1", "a2"] and margins["warning"] == line
    assert all(pm < 20 for pm in margins["phase_margin_deg"])
    with warnings.catch_warnings():
        warnings.simplefilter("error", ld.LoopMarginWarning)
        assert build_diagram(load_scenario("linear_full")).loop_margins is None


def test_design_command_writes_a_scenario_that_runs_as_designed(tmp_path, capsys):
    out = tmp_path / "designed.yaml"
    assert cli.main(["design", "linear_ctc", "--profile", "hardware", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "scenario  Kp 6000 1/s^2, Kv 200 1/s" in text and "designed  Kp " in text
    designed = load_scenario(out)
    assert designed.controller.design.phase_margin_deg == 0  # explicit gains, design off
    assert designed.controller.Kp[0] > 6000.0
    handles = build_diagram(designed)
    assert min(handles.loop_margins["phase_margin_deg"]) == pytest.approx(45.0, abs=1e-3)
    # the same gains from the scenario's own design fields
    own = load_scenario("linear_ctc", profile="hardware")
    defaults = load_scenario("linear_ctc", profile="hardware")
    defaults.controller.Kp, defaults.controller.Kv = [7000.0] * 2, [300.0] * 2
    own.controller.Kp, own.controller.Kv = defaults.controller.Kp, defaults.controller.Kv
    own.controller.design.phase_margin_deg = 45.0
    validate_scenario(own)
    rebuilt = build_diagram(own).scenario
    np.testing.assert_allclose(rebuilt.controller.Kp, designed.controller.Kp, rtol=1e-12)
    assert json.loads(json.dumps(handles.loop_margins))  # JSON-ready
    assert "phase_margin_deg: 0.0" in scenario_to_yaml(designed)


@pytest.mark.parametrize("argv, message", [
    (["design", "linear_full"], "needs a sampled controller"),
    (["design", "linear_ctc", "--profile", "hardware", "--phase-margin", "100"],
     r"--phase-margin 100: expected a value in \(0, 90\) deg"),
    (["design", "no_such_case"], "scenario 'no_such_case' not found"),
])
def test_design_command_bad_input_is_one_line_and_exit_2(argv, message, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("drake-rbfn: error: ")
    assert __import__("re").search(message, err), err


def test_simulate_prints_the_low_margin_in_one_line_and_records_it(tmp_path, capsys):
    """``drake-rbfn simulate`` under the profile: one ``warning:`` line naming the joints,
    their margins and crossovers, and the margins in the metrics JSON."""
    assert cli.main(["simulate", "linear_slotine_li", "--profile", "hardware", "--plant",
                     "reduced", "--duration", "0.02", "--out", str(tmp_path)]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if "LoopMarginWarning" in line]
    assert len(err) == 1 and __import__("re").fullmatch(
        r"warning: LoopMarginWarning: linear_slotine_li: the gains leave less than 20 deg of "
        r"phase margin in this sampled loop: a1 \+\d+\.\d deg at \d+ rad/s, a2 \+\d+\.\d deg at "
        r"\d+ rad/s \(drake-rbfn design .*\)", err[0]), err
    metrics = json.loads((tmp_path / "linear_slotine_li_metrics.json").read_text())
    margins = metrics["loop_margins"]
    assert margins["joints"] == ["a1", "a2"] and err[0].endswith(margins["warning"])
    assert all(0 < pm < 20 for pm in margins["phase_margin_deg"])
