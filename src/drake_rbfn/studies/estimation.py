"""The estimators side by side on one closed-loop run: "shadow" estimators.

The loop runs as its scenario says (its own estimator in the controller). Beside it, each
shadow estimator listens to the same measurements (the station's ``measured_position``) and
the same commands (the controller's ``torque_command``, the command of each sample: the
zero-delay hold passes it at the sample times) and is logged at the sample times with the
station's true state. Every estimator then sees the same data, and its error against the
true joint velocity is measured on the same motion (``scripts/estimator_study.py``,
``tests/test_observer.py``, docs/hardware.md).

A shadow is a dict: ``kind`` ``"difference"`` (``filter_hz``: the filtered backward
difference, :func:`~drake_rbfn.systems.velocity_estimator.velocity_estimator`) or
``"observer"`` (``bandwidth_hz``, ``disturbance``, ``predict`` (the delay predictor after
it), ``model``: ``"nonlinear"`` (:class:`~drake_rbfn.systems.joint_model.MechanismAcceleration`,
the default) or ``"linear"`` (the nominal model linearised at rest at the start,
:class:`~drake_rbfn.systems.joint_model.LinearAcceleration`)).
"""

from __future__ import annotations

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from ..controller import make_controller
from ..diagram import loop_hold, make_path
from ..mechanisms.mechanism import Mechanism
from ..plants import initial_state
from ..scenario import Scenario, resolve_mechanism, validate_scenario
from ..station import make_station
from ..systems.delay_predictor import DelayPredictor
from ..systems.joint_model import LinearAcceleration, MechanismAcceleration
from ..systems.joint_observer import JointStateObserver
from ..systems.velocity_estimator import initial_estimator_state, velocity_estimator


def shadow_estimates(s: Scenario, shadows: dict) -> dict:
    """Run the closed loop of ``s`` (a sampled controller beside the SAP plant) with the
    shadow estimators ``shadows`` (name -> dict, module docstring). Returns arrays, one row a
    sample time: ``t`` (s), the true active ``q`` (rad) and ``v`` (rad/s), ``q_measured``,
    ``tau`` (the commands, N m), and for each shadow ``name`` its velocity estimate (rad/s),
    and ``name + " q"`` its position for a predicting shadow."""
    description, description_file = resolve_mechanism(s.mechanism)
    validate_scenario(s, description)
    T, d = s.controller.sample_period_s, s.sensors.delay_samples
    if not (T > 0 and s.plant.kind == "sap"):
        raise ValueError(f"{s.name}: shadow estimators need a sampled controller beside the "
                         f"SAP plant (controller.sample_period_s = {T:g}, plant.kind = "
                         f"{s.plant.kind!r})")
    true_model = Mechanism(description, description_file, com_scale=s.plant.com_scale)
    nominal = Mechanism(description, description_file, com_scale=s.controller.nominal_com_scale)
    na = nominal.num_active
    q0, v0 = initial_state(true_model, s.initial_point_m)
    station = make_station(true_model, s, sample_period_s=T)
    controller = make_controller(s, nominal, make_path(s), hold=loop_hold(s))
    builder = DiagramBuilder()
    builder.AddSystem(station.diagram)
    builder.AddSystem(controller.diagram)
    builder.Connect(controller.diagram.GetOutputPort("torque_command"),
                    station.diagram.GetInputPort("torque_command"))
    for name in ("measured_position", "measured_velocity"):
        if controller.diagram.HasInputPort(name):
            builder.Connect(station.diagram.GetOutputPort(name),
                            controller.diagram.GetInputPort(name))
    q_measured = station.diagram.GetOutputPort("measured_position")
    tau = controller.diagram.GetOutputPort("torque_command")
    q_a0 = q0[station.plant.active_q_index]
    logs, starts = {}, []

    def log(name, port):
        logs[name] = LogVectorOutput(port, builder, publish_period=T)

    for name, spec in shadows.items():
        if spec["kind"] == "difference":
            system = builder.AddSystem(velocity_estimator(T, [spec["filter_hz"]] * na))
            builder.Connect(q_measured, system.get_input_port())
            starts.append((system, lambda context: context.SetDiscreteState(
                initial_estimator_state(q_a0))))
            log(name, system.get_output_port())
            continue
        if spec.get("model", "nonlinear") == "linear":
            zero = np.zeros(na)
            model = LinearAcceleration(nominal.dynamics.mass_matrix(q_a0),
                                       nominal.dynamics.inverse_dynamics(q_a0, zero, zero, zero))
        else:
            model = MechanismAcceleration(nominal)
        observer = builder.AddSystem(JointStateObserver(
            model, T, [spec["bandwidth_hz"]] * na, disturbance=spec.get("disturbance", True),
            delay_samples=d, torque_limit_Nm=s.actuators.limits(nominal)))
        builder.Connect(q_measured, observer.GetInputPort("q_measured"))
        builder.Connect(tau, observer.GetInputPort("tau"))
        starts.append((observer, lambda context, o=observer: o.set_initial_state(context, q_a0)))
        if spec.get("predict") and d > 0:
            predictor = builder.AddSystem(DelayPredictor(model, T, d, observer.order))
            for port in ("estimate", "commands_in_flight"):
                builder.Connect(observer.GetOutputPort(port), predictor.GetInputPort(port))
            log(name, predictor.GetOutputPort("v"))
            log(name + " q", predictor.GetOutputPort("q"))
        else:
            log(name, observer.GetOutputPort("v"))
    log("state", station.diagram.GetOutputPort("state"))
    log("q_measured", q_measured)
    log("tau", tau)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(s.simulator, simulator)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(s.sensors.seed))
    station.set_initial_state(context, q0, v0)
    controller.set_initial_state(context, q_a0)
    for system, start in starts:
        start(system.GetMyMutableContextFromRoot(context))
    simulator.Initialize()
    simulator.AdvanceTo(s.duration_s)
    out = {name: logger.FindLog(context).data().T for name, logger in logs.items()}
    state = out.pop("state")
    out["t"] = logs["state"].FindLog(context).sample_times()
    out["q"] = state[:, station.plant.active_q_index]
    out["v"] = state[:, true_model.num_positions + station.plant.active_v_index]
    return out


def velocity_rms(run: dict, names, start_s: float) -> dict:
    """Per shadow, the RMS error (rad/s, per joint) of its velocity estimate against the
    true velocity of the sample time, over ``t >= start_s``."""
    keep = run["t"] >= start_s
    return {name: np.sqrt(np.mean((run[name][keep] - run["v"][keep]) ** 2, axis=0))
            for name in names}
