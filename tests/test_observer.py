"""JointStateObserver, DelayPredictor and the controller's estimator (controller.estimator).

In order: ports and sizes; the gains' algebra (the error poles where the bandwidth puts them,
the noise formula against the recursion it solves); the observer on a known linear plant
(its exact discrete model: the estimate's error is the designed error recursion, to
round-off, and dies out in the designed time); the predictor over a known delay (the
current state to round-off); the five-bar under the hardware profile (the velocity error
against the filtered difference's, a short closed loop that tracks); every controller family
and every mechanism; the default keeps today's numbers; bad configuration.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    AffineSystem,
    DiscreteTimeDelay,
    LogVectorOutput,
    MatrixGain,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from drake_rbfn import diagram as diagram_module
from drake_rbfn import load_mechanism, load_scenario, simulate
from drake_rbfn.controller import ControllerStepper
from drake_rbfn.diagram import build_controller
from drake_rbfn.scenario import scenario_from_yaml
from drake_rbfn.studies.estimation import shadow_estimates, velocity_rms
from drake_rbfn.systems.delay_predictor import DelayPredictor
from drake_rbfn.systems.joint_model import LinearAcceleration, MechanismAcceleration
from drake_rbfn.systems.joint_observer import (
    JointStateObserver,
    error_matrix,
    integrator_chain,
    observer_gains,
    velocity_noise_rad_s,
)

T = 1e-3  # s, the controllers' sample period under the hardware profile
RECORD = Path(__file__).parent / "data" / "difference_estimator_record.json"


def ports(system, kind: str) -> dict:
    count, get = ((system.num_input_ports(), system.get_input_port) if kind == "input"
                  else (system.num_output_ports(), system.get_output_port))
    return {get(k).get_name(): get(k).size() for k in range(count)}


# ------------------------------------------------------------------------ ports and sizes
def test_ports_and_sizes_come_from_the_mechanism_and_the_delay():
    delta = MechanismAcceleration(load_mechanism("delta", com_scale=0.9))  # Na = 3
    observer = JointStateObserver(delta, T, [200.0], disturbance=True, delay_samples=2)
    assert ports(observer, "input") == {"q_measured": 3, "tau": 3}
    assert ports(observer, "output") == {"estimate": 9, "v": 3, "commands_in_flight": 6}
    plain = JointStateObserver(delta, T, [100.0, 150.0, 200.0], disturbance=False)
    assert ports(plain, "output") == {"estimate": 6, "v": 3}  # no delay: nothing in flight
    predictor = DelayPredictor(delta, T, 2, order=3)
    assert ports(predictor, "input") == {"estimate": 9, "commands_in_flight": 6}
    assert ports(predictor, "output") == {"q": 3, "v": 3}
    # the estimate is a feedthrough of the measurement, never of the torque it helps compute
    q_in, tau_in = (observer.GetInputPort(n).get_index() for n in ("q_measured", "tau"))
    for name in ("estimate", "v"):
        out = observer.GetOutputPort(name).get_index()
        assert observer.HasDirectFeedthrough(q_in, out)
        assert not observer.HasDirectFeedthrough(tau_in, out)


# ------------------------------------------------------------------------ the gains
@pytest.mark.parametrize("order", [2, 3])
@pytest.mark.parametrize("bandwidth_hz", [25.0, 100.0, 200.0, 400.0])
def test_the_error_poles_are_where_the_bandwidth_puts_them(order, bandwidth_hz):
    """Phi (I - L C) has the characteristic polynomial (z - exp(-2 pi f T))^order (its
    coefficients, to round-off: a repeated root itself is ill-conditioned)."""
    L = observer_gains([bandwidth_hz], T, order)[0]
    pole = math.exp(-2 * math.pi * bandwidth_hz * T)
    np.testing.assert_allclose(np.poly(error_matrix(L, T)), np.poly([pole] * order),
                               rtol=0, atol=1e-12)


def test_the_noise_formula_is_the_recursion_it_solves():
    """velocity_noise_rad_s against 100 000 steps of the error recursion it solves, driven by
    white noise (the sample standard deviation's relative error is ~1/sqrt(2 N) = 0.2 %;
    with the samples' correlation a few times that: 2 % is far from both)."""
    L = observer_gains([200.0], T, 3)[0]
    sigma = 2 * math.pi / 65536 / math.sqrt(12)  # the 16-bit encoder's LSB / sqrt(12)
    A, K = error_matrix(L, T), np.eye(3) - np.outer(L, [1.0, 0.0, 0.0])
    noise = np.random.default_rng(7).normal(0.0, sigma, 100_000)
    e, v = np.zeros(3), []
    Phi = integrator_chain(T, 3)
    for n in noise:
        filtered = K @ e + L * n
        v.append(filtered[1])
        e = Phi @ filtered
    assert A.shape == (3, 3)
    np.testing.assert_allclose(np.std(v[1000:]), velocity_noise_rad_s(L, T, sigma), rtol=0.02)


# ------------------------------------------------------------------------ a known linear plant
M = np.array([[0.024, 0.001], [0.001, 0.022]])  # kg m^2, coupled
OFFSET = np.array([0.1, -0.05])  # N m, a torque the model knows (a gravity-like term)


def linear_loop(*, delay: int, a0, predict: bool, x0_error, bandwidth_hz=100.0,
                t_end=0.2):
    """The exact discrete plant of the linear model (q, v and a constant disturbance
    acceleration a0, driven by held torques), its positions through ``delay`` samples of
    DiscreteTimeDelay (as the station's), the observer (and predictor). Returns the logged
    true state, the estimate and (with ``predict``) the prediction, one row a sample."""
    na, order = 2, 3
    Phi, I2 = integrator_chain(T, order), np.eye(na)
    gamma = np.array([T * T / 2, T, 0.0])
    M_inv = np.linalg.inv(M)
    A, B = np.kron(Phi, I2), np.kron(gamma[:, None], M_inv)
    builder = DiagramBuilder()
    plant = builder.AddSystem(AffineSystem(A, B, -B @ OFFSET, np.eye(3 * na),
                                           np.zeros((3 * na, na)), np.zeros(3 * na), T))
    ts = np.arange(0, t_end + 2 * T, T)
    torques = np.array([OFFSET + [0.3 * math.sin(9 * t), -0.2 * math.cos(5 * t) + 0.2]
                        for t in ts])
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(ts,
                                                                                  torques.T)))
    position = builder.AddSystem(MatrixGain(np.eye(na, 3 * na)))
    model = LinearAcceleration(M, OFFSET)
    observer = builder.AddSystem(JointStateObserver(model, T, [bandwidth_hz], disturbance=True,
                                                    delay_samples=delay))
    builder.Connect(source.get_output_port(), plant.get_input_port())
    builder.Connect(source.get_output_port(), observer.GetInputPort("tau"))
    builder.Connect(plant.get_output_port(), position.get_input_port())
    measured = position.get_output_port()
    line = None
    if delay > 0:
        line = builder.AddSystem(DiscreteTimeDelay(T, delay - 1, na))
        builder.Connect(measured, line.get_input_port())
        measured = line.get_output_port()
    builder.Connect(measured, observer.GetInputPort("q_measured"))
    logs = {"state": LogVectorOutput(plant.get_output_port(), builder, publish_period=T),
            "estimate": LogVectorOutput(observer.GetOutputPort("estimate"), builder,
                                        publish_period=T)}
    if predict:
        predictor = builder.AddSystem(DelayPredictor(model, T, delay, order))
        for name in ("estimate", "commands_in_flight"):
            builder.Connect(observer.GetOutputPort(name), predictor.GetInputPort(name))
        for name in ("q", "v"):
            logs[name] = LogVectorOutput(predictor.GetOutputPort(name), builder,
                                         publish_period=T)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    q0, v0 = np.array([0.3, -0.2]), np.zeros(na)
    plant.GetMyMutableContextFromRoot(context).SetDiscreteState(np.concatenate([q0, v0, a0]))
    if line is not None:  # the start reading fills the delay line (the station's convention)
        delay_context = line.GetMyMutableContextFromRoot(context)
        for k in range(delay_context.num_discrete_state_groups()):
            size = delay_context.get_discrete_state(k).size()
            delay_context.SetDiscreteState(k, np.resize(q0, size))
    observer_context = observer.GetMyMutableContextFromRoot(context)
    observer.set_initial_state(observer_context, q0)  # at rest at q0, held by OFFSET
    x = observer_context.get_discrete_state(0).get_value().copy()
    observer_context.SetDiscreteState(0, x + np.asarray(x0_error, dtype=float))
    start_error = x + x0_error - np.concatenate([q0, v0, a0])  # joint-minor: q, v, a
    simulator.AdvanceTo(t_end)
    out = {name: log.FindLog(context).data().T for name, log in logs.items()}
    return observer, out, start_error


def test_the_observer_converges_on_the_exact_model_in_its_designed_time():
    """No delay, a wrong start (q, v and a off) and a constant disturbance acceleration: the
    filtered estimate's error is (I - L C) (Phi (I - L C))^k e_0 per joint, to round-off, and
    falls below 1e-6 of its start within the designed time."""
    e0 = np.array([0.01, -0.02, 0.5, 1.0, 30.0, -20.0])  # rad, rad/s, rad/s^2; joint-minor
    observer, out, e0 = linear_loop(delay=0, a0=np.array([8.0, -5.0]), predict=False,
                                    x0_error=e0)
    error = out["estimate"] - out["state"]
    L = observer.gains
    expected = []
    for j in range(2):
        K = np.eye(3) - np.outer(L[j], [1.0, 0.0, 0.0])
        A = error_matrix(L[j], T)
        expected.append([K @ np.linalg.matrix_power(A, k) @ e0[j::2] for k in range(len(error))])
    expected = np.stack(expected, axis=2).reshape(len(error), 6)
    np.testing.assert_allclose(error, expected, rtol=0, atol=1e-9)
    # in rad throughout (q, T v, T^2 a), the designed time is the first k from which the
    # designed recursion shrinks every start by 1e-6: 35 samples at 100 Hz (the triple pole
    # at z = 0.53, a 1.6 ms time constant, decays like k^2 0.53^k)
    S = np.diag([1.0, T, T * T])
    A = S @ error_matrix(L[0], T) @ np.linalg.inv(S)  # both joints: the same bandwidth
    norms = [np.linalg.norm(np.linalg.matrix_power(A, k), 2) for k in range(len(error))]
    designed = next(k for k in range(len(error)) if max(norms[k:]) < 1e-6)
    assert designed == 35
    K = np.linalg.norm(S @ (np.eye(3) - np.outer(L[0], [1.0, 0.0, 0.0])) @ np.linalg.inv(S), 2)
    for j in range(2):
        size = np.linalg.norm(error[:, j::2] @ S, axis=1)
        start = np.linalg.norm(S @ e0[j::2])
        assert np.all(size[designed:] <= 1e-6 * K * start)
        assert size[designed // 2] > 1e-4 * start  # not long before: a real transient


@pytest.mark.parametrize("delay", [1, 3])
def test_the_predictor_recovers_the_current_state_over_a_known_delay(delay):
    """The exact model, no noise, a start at rest held by the known torque: the observer's
    estimate is the state of t_(k-d), and the predictor's is the state of t_k, to round-off
    (1e-12 rad, rad/s), while the unpredicted estimate lags it by ~ v d T."""
    _, out, _ = linear_loop(delay=delay, a0=np.zeros(2), predict=True, x0_error=np.zeros(6))
    q, v = out["state"][:, :2], out["state"][:, 2:4]
    np.testing.assert_allclose(out["q"], q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out["v"], v, rtol=0, atol=1e-12)
    lagged = out["estimate"][:, 2:4]
    np.testing.assert_allclose(lagged[delay:], v[:-delay], rtol=0, atol=1e-12)
    assert np.abs(lagged - v).max() > 1e-3 * delay


# ------------------------------------------------------------------------ the five-bar
def profile_run(name: str, duration_s: float, **estimator):
    s = load_scenario(name, profile="hardware")
    s.duration_s, s.metric_window_start_s = duration_s, duration_s / 2
    for key, value in estimator.items():
        setattr(s.controller.estimator, key, value)
    return s


def test_the_observers_velocity_error_is_below_the_filtered_differences():
    """circle_slotine_li under the hardware profile, 1 s, the loop as it runs today (the
    filtered difference in it): the estimators on the same run (shadows,
    :mod:`drake_rbfn.studies.estimation`), RMS error against the true velocity of the sample
    time over [0.5, 1] s. Its sliding loop rings near its crossover (~480 rad/s), where the
    difference lags by 66 deg (the late measurement, the half sample, the 100 Hz filter).
    Measured: the difference 232, 171 mrad/s; the observer (200 Hz, the default) 116, 80
    (its estimate is of the measurement's time: one sample late); with the predictor 76, 71.
    (On a calm loop, computed torque's, the encoder's noise dominates instead: 19, 18 mrad/s
    for the difference, 35 for the observer at 200 Hz, docs/hardware.md.)"""
    run = shadow_estimates(profile_run("circle_slotine_li", 1.0), {
        "difference": {"kind": "difference", "filter_hz": 100.0},
        "observer": {"kind": "observer", "bandwidth_hz": 200.0},
        "predicted": {"kind": "observer", "bandwidth_hz": 200.0, "predict": True},
    })
    rms = velocity_rms(run, ("difference", "observer", "predicted"), 0.5)
    assert np.all(rms["observer"] < 0.6 * rms["difference"])
    assert np.all(rms["predicted"] < 0.5 * rms["difference"])


def test_the_network_tracks_under_the_profile_with_the_observer():
    """linear_rbfn_tuned under the hardware profile: with the filtered difference its sliding
    loop oscillates against the 25 N m limits (0.75 mm over 4 s, saturated 68 % of the time:
    its linear margin at 1 kHz with a sample of delay and the 100 Hz filter is ~14 deg). The
    observer's velocity has no filter lag (the margin rises to ~40 deg), and the network
    tracks: 0.021 mm over 4 s, never saturated. Over 1 s the bound is computed torque's error
    on this path (0.62 mm) / 10, and no saturation."""
    result = simulate(profile_run("linear_rbfn_tuned", 1.0, kind="observer"))
    rms = np.hypot(*result.metrics["ee_rms_error_m"].values())
    assert rms < 0.062e-3
    assert max(result.metrics["saturated_fraction"]) == 0.0


# ------------------------------------------------------------------------ every family, mechanism
def sensed(name: str, duration_s: float, *, ideal: bool = False, **estimator):
    """``name`` sampled at 1 kHz beside its SAP plant at 1 ms: a 16-bit encoder, velocity by
    the controller, one sample of delay (``ideal``: exact positions and velocities, no
    delay: the ideal sampled loop)."""
    s = load_scenario(name)
    s.duration_s, s.metric_window_start_s = duration_s, 0.0
    s.controller.sample_period_s, s.plant.time_step_s = T, T
    if not ideal:
        s.sensors.encoder_counts_per_rev = [65536.0]
        s.sensors.velocity, s.sensors.velocity_filter_hz = "difference", [100.0]
        s.sensors.delay_samples = 1
    for key, value in estimator.items():
        setattr(s.controller.estimator, key, value)
    return s


@pytest.mark.parametrize("name", [
    "circle_ctc", "circle_rbfn_tuned", "circle_rbfn_tuned_full", "circle_slotine_li",  # families
    "three_rrr_circle_full", "delta_helix_slotine_li", "fivebar_vertical_circle_ctc",  # robots
])
def test_every_family_and_mechanism_tracks_with_the_predicted_estimate(name):
    """The observer and the predictor reconstruct the current state up to the encoder's
    noise and the nominal model's error: over a 0.2 s start (the error's transient from rest,
    the same in both) the loop on the encoder with a sample of delay tracks like the ideal
    sampled loop (exact state, no delay): its joint RMS error within 25 % of the ideal's
    plus 10 encoder counts (the estimate's noise and the model's error)."""
    count = 2 * math.pi / 65536
    ideal = simulate(sensed(name, 0.2, ideal=True)).metrics["joint_rms_error_rad"]
    got = simulate(sensed(name, 0.2, kind="observer", predict_delay=True)).metrics[
        "joint_rms_error_rad"]
    assert np.all(np.asarray(got) <= 1.25 * np.asarray(ideal) + 10 * count), (got, ideal)


# ------------------------------------------------------------------------ the default
@pytest.mark.parametrize("name", json.loads(RECORD.read_text()) if RECORD.exists() else [])
def test_the_default_estimator_keeps_todays_numbers(name):
    """The default (``estimator.kind: difference``) under the hardware profile, 0.3 s: the
    values recorded from the code before the observer existed (tests/data/
    difference_estimator_record.json), to 1e-12 relative (the runs are deterministic:
    a rerun is bit for bit; 1e-12 leaves only a platform's last-bit differences), and the
    controller has no observer block."""
    record = json.loads(RECORD.read_text())[name]
    s = load_scenario(name, profile="hardware")
    s.duration_s, s.metric_window_start_s = 0.3, 0.1
    assert s.controller.estimator.kind == "difference"
    names = {system.get_name() for system in build_controller(s).diagram.GetSystems()}
    assert "velocity_estimator" in names and not {"state_observer", "delay_predictor"} & names
    r = simulate(s)
    got = {"tau_last": r.tau[-1], "q_a_last": r.q_a[-1], "tau_sum": r.tau.sum(axis=0),
           "v_a_sum": r.v_a.sum(axis=0)}
    for key, value in got.items():
        np.testing.assert_allclose(value, record[key], rtol=1e-12, atol=0, err_msg=key)


# ------------------------------------------------------------------------ bad configuration
SAMPLED = ("controller: {{sample_period_s: 0.001, estimator: {estimator}}}\n"
           "sensors: {{velocity: {velocity}}}\n")


@pytest.mark.parametrize(("text", "message"), [
    (SAMPLED.format(estimator="{kind: kalman}", velocity="difference"),
     r"^controller.estimator.kind = 'kalman': expected one of \('difference', 'observer'\)$"),
    (SAMPLED.format(estimator="{kind: observer, bandwidth_hz: [0.0]}", velocity="difference"),
     r"^controller.estimator.bandwidth_hz = \[0.0\]: expected one value or 2 \(one per active "
     r"joint\), each > 0 Hz$"),
    (SAMPLED.format(estimator="{kind: observer, bandwidth_hz: [1, 2, 3]}", velocity="difference"),
     r"bandwidth_hz = \[1.0, 2.0, 3.0\]: expected one value or 2"),
    ("controller: {estimator: {kind: observer}}\n",
     r"kind = 'observer' runs at the controller's sample period: set "
     r"controller.sample_period_s > 0"),
    (SAMPLED.format(estimator="{kind: observer}", velocity="measured"),
     r"sensors.velocity = 'measured': the observer estimates the velocity from the positions; "
     r"expected sensors.velocity: difference$"),
    (SAMPLED.format(estimator="{predict_delay: true}", velocity="difference"),
     r"predict_delay = true needs the model: set controller.estimator.kind: observer$"),
    (SAMPLED.format(estimator="{bandwidth_hz: [50.0]}", velocity="difference"),
     r"^controller.estimator.bandwidth_hz = \[50.0\] but kind = 'difference' does not use it"),
    (SAMPLED.format(estimator="{kind: observer, gain: 3}", velocity="difference"), r"gain"),
])
def test_bad_estimator_settings_are_one_line_errors(text, message):
    with pytest.raises(ValueError, match=message) as error:
        scenario_from_yaml(text)
    assert "\n" not in str(error.value)


# ------------------------------------------------------------------------ holds and the stepper
def test_the_observer_reads_back_the_command_sent_in_every_hold_mode(monkeypatch):
    """Beside a SAP plant stepping at the sample period the loop drops its holds; the
    observer must then read the command of each sample exactly as through the zero-delay
    holds: the two runs agree bit for bit (noise seeded, the predictor on)."""
    s = load_scenario("circle_slotine_li", profile="hardware")
    s.plant.time_step_s, s.duration_s, s.metric_window_start_s = T, 0.2, 0.1
    s.sensors.position_noise_rad = [1e-5]
    s.controller.estimator.kind, s.controller.estimator.predict_delay = "observer", True
    assert diagram_module.loop_hold(s) == "none"
    chosen = simulate(s)
    monkeypatch.setattr(diagram_module, "loop_hold", lambda scenario: "zero_delay")
    held = simulate(s)
    for key in ("q", "v", "tau"):
        np.testing.assert_array_equal(getattr(chosen, key), getattr(held, key))


def test_the_stepper_drives_the_observer_as_the_loop_does():
    """ControllerStepper on a run's measurements (exact positions at the sample times, the
    velocity estimated by the observer) gives the run's torques, to round-off."""
    s = load_scenario("circle_rbfn_tuned_full")
    s.controller.sample_period_s, s.plant.time_step_s = T, T
    s.sensors.velocity = "difference"
    s.controller.estimator.kind = "observer"
    s.duration_s, s.metric_window_start_s, s.log_period_s = 0.05, 0.0, T
    run = simulate(s)
    stepper = ControllerStepper(build_controller(s), run.q_a[0])
    tau = np.array([stepper.step(t, q) for t, q in zip(run.t, run.q_a, strict=True)])
    np.testing.assert_allclose(tau, run.tau, rtol=0, atol=1e-12)


def test_the_loop_margins_are_not_guessed_for_the_observer():
    """The sampled loop's model has no observer: an observer run says so in one line and its
    metrics record no margins, instead of the filtered difference's (which it does not run)."""
    s = load_scenario("circle_ctc", profile="hardware_observer")
    s.duration_s, s.metric_window_start_s = 0.02, 0.0
    with pytest.warns(UserWarning, match="loop margins not computed: .* not the state observer"):
        result = simulate(s)
    assert result.loop_margins == {"modelled": False, "reason": result.loop_margins["reason"]}
