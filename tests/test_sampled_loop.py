"""Station and controller, sampled-data controllers, sensors and actuators.

Unit tests of each new block against its formula (exact, to round-off), then the closed loop:
the split into a station and a controller changes no number; the controller Diagram runs
alone on recorded measurements and gives the closed loop's torques; a sampled computed-torque
controller at the SAP plant's step is today's, bit for bit; sampled adaptive controllers
converge to the continuous ones at first order (forward Euler) as the period shrinks.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_rbfn import build_diagram, load_mechanism, load_scenario, simulate
from drake_rbfn import diagram as diagram_module
from drake_rbfn.controller import ControllerStepper
from drake_rbfn.diagram import build_controller
from drake_rbfn.plants import current_loop, initial_state
from drake_rbfn.station import make_station
from drake_rbfn.systems.encoder import EncoderQuantizer
from drake_rbfn.systems.sample_hold import SampleAndHold
from drake_rbfn.systems.velocity_estimator import velocity_estimator


def short(name: str, duration_s: float = 0.3, **controller):
    s = load_scenario(name)
    s.duration_s, s.metric_window_start_s = duration_s, duration_s / 2
    for key, value in controller.items():
        setattr(s.controller, key, value)
    return s


def _run_open_loop(system, signal, t_end, *, period):
    """Drive ``system`` (one input, one output) with ``signal(t)`` (a cubic spline of it) and
    log its output every ``period`` s; returns (t, y)."""
    builder = DiagramBuilder()
    ts = np.linspace(0.0, t_end, 2001)
    source = builder.AddSystem(TrajectorySource(
        PiecewisePolynomial.FirstOrderHold(ts, np.array([signal(t) for t in ts]).T)))
    block = builder.AddSystem(system)
    builder.Connect(source.get_output_port(), block.get_input_port())
    logger = LogVectorOutput(block.get_output_port(), builder, publish_period=period)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(t_end)
    log = logger.FindLog(simulator.get_context())
    return log.sample_times(), log.data().T


# ------------------------------------------------------------------------------- blocks
def test_sample_and_hold_outputs_the_sample_of_t_k_from_t_k():
    """Read every 0.25 ms: the output is u(t_k) on [t_k, t_k + 1 ms), u at t_k itself."""
    hold = SampleAndHold(2, 1e-3)
    t, y = _run_open_loop(hold, lambda t: np.array([t, -2 * t]), 0.01, period=2.5e-4)
    t_k = np.floor(t / 1e-3 + 1e-9) * 1e-3
    np.testing.assert_allclose(y, np.column_stack([t_k, -2 * t_k]), rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="period_s = 0.0: expected a period > 0 s"):
        SampleAndHold(2, 0.0)


def test_encoder_rounds_to_its_counts():
    encoder = EncoderQuantizer([4096, 0])
    delta = 2 * math.pi / 4096
    q = np.array([0.1234567, -0.7654321])
    got = encoder.quantize(q)
    assert got[1] == q[1]  # 0 counts: exact
    assert abs(got[0] - q[0]) <= delta / 2
    assert got[0] / delta == pytest.approx(round(got[0] / delta), abs=1e-9)
    # to the nearest count on both sides of zero, not towards zero or minus infinity
    fractions = np.array([80.3, 80.7, -80.3, -80.7])
    for f, count in zip(fractions, [80, 81, -80, -81], strict=True):
        assert EncoderQuantizer([4096]).quantize(np.array([f * delta]))[0] == \
            pytest.approx(count * delta, abs=1e-15)
    np.testing.assert_allclose(encoder.resolution_rad, [delta, 0.0])
    with pytest.raises(ValueError, match="expected counts >= 0"):
        EncoderQuantizer([-1])


@pytest.mark.parametrize("cutoff_hz", [0.0, 50.0])
def test_velocity_estimator_is_the_filtered_backward_difference(cutoff_hz):
    """Its samples against the recursion v_k = (q_k - q_{k-1}) / T, vf_k = vf_{k-1} +
    a (v_k - vf_{k-1}), a = 1 - exp(-2 pi f T), from q_{-1} = q_0 (a start at rest)."""
    T = 1e-3
    q = lambda t: np.array([np.sin(7 * t)])  # noqa: E731
    estimator = velocity_estimator(T, [cutoff_hz])
    builder = DiagramBuilder()
    ts = np.arange(0, 51) * T
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
        np.append(ts, ts[-1] + T), np.array([q(t) for t in np.append(ts, ts[-1] + T)]).T)))
    block = builder.AddSystem(estimator)
    builder.Connect(source.get_output_port(), block.get_input_port())
    hold = builder.AddSystem(SampleAndHold(1, T))  # read at the sample times, as a controller
    builder.Connect(block.get_output_port(), hold.get_input_port())
    logger = LogVectorOutput(hold.get_output_port(), builder, publish_period=T)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = block.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    context.SetDiscreteState(np.array([q(0.0)[0], 0.0]))
    simulator.AdvanceTo(ts[-1])
    y = logger.FindLog(simulator.get_context()).data()[0]
    a = 1 - math.exp(-2 * math.pi * cutoff_hz * T) if cutoff_hz else 1.0
    expected, previous, vf = [], q(0.0)[0], 0.0
    for t in ts:
        v = (q(t)[0] - previous) / T
        vf, previous = vf + a * (v - vf), q(t)[0]
        expected.append(vf)
    np.testing.assert_allclose(y[-len(ts):], expected, rtol=0, atol=1e-9)


def test_current_loop_is_a_first_order_lag_exact_at_the_plant_step():
    """A step of 1 N m through a 100 Hz loop: 1 - exp(-w t) continuously; discrete, the
    output at t_k (which the plant applies over [t_k, t_k + h]) is the continuous lag's mean
    over that step, 1 - (exp(-w t_k) - exp(-w (t_k + h))) / (w h), exactly; a 0 Hz joint
    passes its command."""
    w, h = 2 * math.pi * 100.0, 1e-3
    for period in (0.0, h):
        builder = DiagramBuilder()
        command = builder.AddSystem(ConstantVectorSource(np.array([1.0, 2.0])))
        lag = builder.AddSystem(current_loop([100.0, 0.0], period))
        builder.Connect(command.get_output_port(), lag.get_input_port())
        logger = LogVectorOutput(lag.get_output_port(), builder, publish_period=h)
        simulator = Simulator(builder.Build())
        simulator.get_mutable_integrator().set_target_accuracy(1e-10)
        simulator.AdvanceTo(0.02)
        log = logger.FindLog(simulator.get_context())
        t, y = log.sample_times(), log.data().T
        np.testing.assert_allclose(y[:, 1], 2.0, rtol=0, atol=0)
        expected = 1 - np.exp(-w * t) if period == 0 else \
            1 - (np.exp(-w * t) - np.exp(-w * (t + h))) / (w * h)
        np.testing.assert_allclose(y[:, 0], expected, rtol=0, atol=1e-8)


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_the_stations_delay_gives_the_reading_of_delay_samples_before(delay):
    """The station alone (five-bar, SAP at 1 ms, a constant torque so that it moves), read
    every 1 ms: measured_position and measured_velocity at t_k are the plant's active joints
    at t_(k - delay) exactly, and the start reading before that (the delay lines are filled
    with it)."""
    s = short("circle_ctc", sample_period_s=1e-3)
    s.sensors.delay_samples = delay
    bar = load_mechanism("fivebar")
    station = make_station(bar, s, sample_period_s=1e-3)
    builder = DiagramBuilder()
    builder.AddSystem(station.diagram)
    torque = builder.AddSystem(ConstantVectorSource([0.4, -0.3]))
    builder.Connect(torque.get_output_port(), station.diagram.GetInputPort("torque_command"))
    logs = {name: LogVectorOutput(station.diagram.GetOutputPort(name), builder,
                                  publish_period=1e-3)
            for name in ("measured_position", "measured_velocity", "state")}
    diagram = builder.Build()
    simulator = Simulator(diagram)
    q_O, v_O = initial_state(bar, s.initial_point_m)
    station.set_initial_state(simulator.get_mutable_context(), q_O, v_O)
    simulator.AdvanceTo(0.02)
    data = {name: log.FindLog(simulator.get_context()).data().T for name, log in logs.items()}
    plant = station.plant
    n = len(q_O)  # nq = nv: revolute joints
    q_a, v_a = data["state"][:, plant.active_q_index], data["state"][:, n + plant.active_v_index]
    assert np.ptp(q_a[:, 0]) > 1e-4  # it moves
    for measured, truth in ((data["measured_position"], q_a), (data["measured_velocity"], v_a)):
        want = np.vstack([np.repeat(truth[:1], delay, axis=0), truth[:len(truth) - delay]])
        np.testing.assert_array_equal(measured, want)


# ------------------------------------------------------------------------------- closed loop
def test_the_station_holds_what_the_hardware_knows_and_the_controller_only_measurements():
    handles = build_diagram(short("circle_full"))
    station, controller = handles.station.diagram, handles.controller.diagram
    assert {station.get_input_port(k).get_name() for k in range(station.num_input_ports())} == {
        "torque_command"}
    assert {controller.get_input_port(k).get_name()
            for k in range(controller.num_input_ports())} == {"measured_position",
                                                              "measured_velocity"}
    outputs = {station.get_output_port(k).get_name() for k in range(station.num_output_ports())}
    assert {"measured_position", "measured_velocity", "state", "applied_torque"} <= outputs
    names = {s.get_name() for s in controller.GetSystems()}
    assert {"trajectory", "reference", "nominal_dynamics", "rbfn_bank", "pd_feedback"} <= names
    assert "plant" not in names and "plant" in {s.get_name() for s in station.GetSystems()}


def test_the_controller_alone_on_recorded_measurements_gives_the_loops_torques():
    """The sampled CTC of a 0.1 s closed-loop run, rebuilt alone and fed the run's recorded
    measurements (the station's, at the plant rate): the same torque commands."""
    s = short("circle_ctc", 0.1, sample_period_s=1e-3)
    s.metric_window_start_s = 0.0
    run = simulate(s)
    controller = build_controller(s).diagram  # alone: nothing shared with the run
    builder = DiagramBuilder()
    builder.AddSystem(controller)
    times = np.append(run.t, run.t[-1] + 1e-3)
    for name, data in (("measured_position", run.q_a), ("measured_velocity", run.v_a)):
        data = np.vstack([data, data[-1]])
        source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times,
                                                                                      data.T)))
        builder.Connect(source.get_output_port(), controller.GetInputPort(name))
    logger = LogVectorOutput(controller.GetOutputPort("torque_command"), builder,
                             publish_period=1e-3)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(run.t[-1])
    log = logger.FindLog(simulator.get_context())
    tau = log.data().T[np.r_[log.sample_times()[1:] != log.sample_times()[:-1], True]]
    # the run logs each sample after the plant's update at that time: the plant state, and so
    # the measurement, of the next step; the torques then belong one sample later
    np.testing.assert_allclose(tau[1:], run.tau[1:len(tau)], rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", ["circle_full", "circle_slotine_li"])
def test_the_stepper_driven_by_a_runs_measurements_gives_its_torques(name):
    """ControllerStepper, one step a sample from the run's log (one row a period, time k T):
    the torque commands of the closed loop that produced the log, to round-off."""
    s = short(name, 0.05, sample_period_s=1e-3)
    s.metric_window_start_s, s.log_period_s = 0.0, 1e-3
    run = simulate(s)
    stepper = ControllerStepper(build_controller(s), run.q_a[0])
    tau = np.array([stepper.step(t, q, v) for t, q, v in zip(run.t, run.q_a, run.v_a,
                                                               strict=True)])
    np.testing.assert_allclose(tau, run.tau, rtol=0, atol=1e-12)


@pytest.mark.parametrize(("name", "profile", "time_step_s", "expected"), [
    ("circle_full", None, 1e-3, "none"),  # the plant steps at the sample period
    ("circle_slotine_li", "hardware", 1e-3, "none"),  # sensors, delay, estimator, drives
    ("circle_rbfn_tuned", "hardware", 2.5e-4, "zero_delay"),  # four plant steps a sample
])
def test_the_loops_holds_are_dropped_only_where_nothing_reads_between_samples(
        name, profile, time_step_s, expected, monkeypatch):
    """loop_hold's choice gives the same run, bit for bit, as the zero-delay holds: holds are
    left out only where every evaluation falls on a sample time (the plant steps at T, the
    loggers at multiples of it). With four plant steps a sample they must stay: without them
    the plant would read the torque of the updated adaptive state and of later inputs."""
    s = load_scenario(name, profile=profile)
    s.controller.sample_period_s, s.plant.time_step_s = 1e-3, time_step_s
    s.sensors.position_noise_rad = [1e-5]  # seeded: the same noise in both runs
    s.duration_s, s.metric_window_start_s = 0.2, 0.1
    assert diagram_module.loop_hold(s) == expected
    chosen = simulate(s)
    monkeypatch.setattr(diagram_module, "loop_hold", lambda scenario: "zero_delay")
    held = simulate(s)
    for key in ("q", "v", "tau", "q_a", "v_a"):
        np.testing.assert_array_equal(getattr(chosen, key), getattr(held, key))


def test_the_stepper_refuses_a_continuous_controller():
    with pytest.raises(ValueError, match="continuous"):
        ControllerStepper(build_controller(short("circle_ctc")), np.zeros(2))


def test_sampled_ctc_at_the_plant_step_is_the_continuous_one_bit_for_bit():
    continuous = simulate(short("circle_ctc"))
    sampled = simulate(short("circle_ctc", sample_period_s=1e-3))
    np.testing.assert_array_equal(sampled.q, continuous.q)
    np.testing.assert_array_equal(sampled.tau, continuous.tau)


@pytest.mark.parametrize("name", ["circle_rbfn_tuned", "circle_slotine_li"])
def test_sampled_adaptive_controllers_converge_at_first_order(name):
    """On the continuous reduced plant (any period works there), 0.2 s: the sampled run's
    deviation from the continuous one shrinks by ~2 when the period halves (forward Euler of
    the adaptation law and a zero-order hold of the torque: both first order). Fitted order
    over T = 1, 0.5, 0.25 ms: in [0.8, 1.3]."""
    def run(T):
        s = short(name, 0.2, sample_period_s=T)
        s.plant.kind = "reduced"
        s.simulator.accuracy = 1e-6
        return simulate(s)

    reference = run(0.0)
    periods = np.array([1e-3, 5e-4, 2.5e-4])
    deviation = []
    for T in periods:
        r = run(T)
        deviation.append(float(np.abs(r.q_a - reference.q_a).max()))
    order = np.polyfit(np.log(periods), np.log(deviation), 1)[0]
    assert 0.8 <= order <= 1.3, (deviation, order)


# ------------------------------------------------------------------------------- profiles
def test_the_hardware_profile_applies_over_any_scenario():
    plain, hw = load_scenario("circle_rbfn_tuned"), load_scenario("circle_rbfn_tuned",
                                                                  profile="hardware")
    assert hw.profile == "hardware" and plain.profile == ""
    assert hw.controller.sample_period_s == 1e-3 and hw.sensors.velocity == "difference"
    assert hw.sensors.encoder_counts_per_rev == [65536.0] and hw.sensors.delay_samples == 1
    assert hw.actuators.torque_limit_Nm == [25.0] and hw.plant.time_step_s == 2.5e-4
    # what the profile does not name is the scenario's
    assert hw.controller.rbfn == plain.controller.rbfn and hw.trajectory == plain.trajectory
    with pytest.raises(ValueError, match="profile 'hardwear' not found: expected a YAML path "
                                         "or one of hardware"):
        load_scenario("circle_ctc", profile="hardwear")


@pytest.mark.parametrize(("change", "message"), [
    ({"velocity": "difference"}, "sensors.velocity: difference needs a sampled controller"),
    ({"delay_samples": 2}, "sensors.delay_samples: 2 needs a sampled controller"),
    ({"velocity": "tachometer"}, "sensors.velocity = 'tachometer': expected one of"),
    ({"encoder_counts_per_rev": [1.0, 2.0, 3.0]}, "sensors.encoder_counts_per_rev = "
                                                  r"\[1.0, 2.0, 3.0\]: expected one value or 2"),
])
def test_bad_sensors_are_one_line_errors(change, message):
    from drake_rbfn.scenario import validate_scenario

    s = load_scenario("circle_ctc")
    for key, value in change.items():
        setattr(s.sensors, key, value)
    with pytest.raises(ValueError, match=message):
        validate_scenario(s)


def test_a_sample_period_off_the_plant_steps_is_refused():
    from drake_rbfn.scenario import validate_scenario

    s = load_scenario("circle_ctc")
    s.controller.sample_period_s = 1.5e-3
    with pytest.raises(ValueError, match=r"controller.sample_period_s = 0.0015 s: expected a "
                                         r"multiple of the SAP plant's step"):
        validate_scenario(s)
    s.plant.kind = "reduced"  # continuous: any period
    validate_scenario(s)


def test_seeded_noise_is_reproducible_and_has_its_deviation():
    """Position noise of 1e-3 rad sampled every 1 ms from the scenario's seed: two runs with
    one seed are equal bit for bit, another seed differs; the measured minus the true
    position over 0.2 s has the deviation asked for (200 samples per joint: within 15 %)."""
    from pydrake.common import RandomGenerator

    s = short("circle_ctc", 0.2, sample_period_s=1e-3)
    s.sensors.position_noise_rad = [1e-3]

    def measured(seed):
        h = build_diagram(s)
        simulator = Simulator(h.diagram)
        context = simulator.get_mutable_context()
        h.diagram.SetRandomContext(context, RandomGenerator(seed))  # as simulate() does
        h.set_initial_state(context)
        samples, truth = [], []
        port = h.station.diagram.GetOutputPort("measured_position")
        state = h.station.diagram.GetOutputPort("state")
        station_context = h.station.diagram.GetMyContextFromRoot(context)
        for k in range(1, 201):
            simulator.AdvanceTo(k * 1e-3)
            samples.append(port.Eval(station_context).copy())
            truth.append(state.Eval(station_context)[h.plant.active_q_index].copy())
        return np.array(samples) - np.array(truth)

    a, b, c = measured(0), measured(0), measured(7)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.std(a) == pytest.approx(1e-3, rel=0.15)
