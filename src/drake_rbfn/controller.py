"""The controller: what runs on the robot's computer. Measurements in, a torque command out.

A named Diagram that sees only the station's measurements (and the desired motion it makes
itself), so it can be built alone and driven from recorded or live measurements::

    measured_position --+--> [velocity_estimator]  (sensors.velocity: difference)
    measured_velocity --+
      or measured_position --> state_observer (JointStateObserver) --> [delay_predictor]
         (controller.estimator.kind: observer; it reads the torque command back)
    trajectory (q_d, v_d, vdot_d) --+--> [input_hold (SampleAndHold | ZeroOrderHold)]
        --> reference (SlidingReference | ComputedTorqueReference)
        --> NominalDynamics | SlotineLiController, RbfnBank, PdFeedback
        --> torque (Adder) --> [output_hold] --> torque_command

Continuous (``controller.sample_period_s = 0``, the default): no holds; the adaptive states
are continuous states, integrated by the simulator's error-controlled integrator.

Sampled (``sample_period_s = T > 0``): the controller reads its inputs at ``t_k = k T``, holds
its torque over ``[t_k, t_{k+1})`` and steps its adaptive state once a period, by forward
Euler of the same law (``x+ = x + T f(x, u_k)``: first order in T; the law's formula is the
continuous mode's, :meth:`RbfnBank._law`, :meth:`SlotineLiController.rate`). Beside the
discrete SAP plant the holds are :class:`~drake_rbfn.systems.sample_hold.SampleAndHold` on
the inputs and on the torque (the sample of t_k reaches the plant's update at t_k: no delay
but the sensors' ``delay_samples``); beside the continuous reduced plant, one Drake
``ZeroOrderHold`` on the torque, whose input is read live at its sample times (the
integrator stops at each t_k; two holds in series would add a period of delay there). At
``T`` equal to the SAP plant's step, the sampled computed-torque controller is the continuous
one bit for bit (its inputs change only at the plant's steps anyway).

No holds (``hold="none"``) where nothing evaluates the controller between its sample
times: stepped one sample at a time (:class:`ControllerStepper`: the inputs are the sample's,
the torque is read once), and beside a SAP plant that steps at ``T`` whose loggers sample at
multiples of ``T`` (:func:`drake_rbfn.diagram.build_diagram` checks it). Every evaluation
then happens at a sample time, before that time's updates, where a hold outputs its live
input: the same values, bit for bit, without the holds' Python callbacks
(``tests/test_sampled_loop.py``).

With ``controller.estimator.kind: observer`` the velocity is the model-based observer's
(:mod:`~drake_rbfn.systems.joint_observer`), from the measured positions and the torque
command of each sample (the Adder's output, the value every hold latches at that sample time:
the command actually sent); with ``predict_delay`` the position and the velocity the
reference and the control law see are the :class:`DelayPredictor`'s, of the current time.

Ports:
    measured_position (Na): rad.
    measured_velocity (Na): rad/s (absent with ``sensors.velocity: difference``).
    torque_command (Na): N m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    Demultiplexer,
    FirstOrderLowPassFilter,
    LinearSystem,
    MatrixGain,
    Multiplexer,
    ZeroOrderHold,
)

from .systems.computed_torque_reference import ComputedTorqueReference
from .systems.delay_predictor import DelayPredictor
from .systems.joint_model import MechanismAcceleration
from .systems.joint_observer import JointStateObserver
from .systems.nominal_dynamics import NominalDynamics
from .systems.pd_feedback import PdFeedback
from .systems.rbfn_bank import RbfnBank
from .systems.sample_hold import SampleAndHold
from .systems.sliding_reference import SlidingReference
from .systems.slotine_li import SlotineLiController
from .systems.trajectory_source import TrajectorySource
from .systems.velocity_estimator import filter_gains, velocity_estimator

HOLDS = ("zero_delay", "zoh", "none")


@dataclass
class ControllerHandles:
    """The controller Diagram, its blocks by name and the ports the loggers read."""

    diagram: Diagram
    systems: dict  # name -> System (inside the controller Diagram)
    torque_parts: dict  # name -> output port of a block inside (tau_nominal, tau_rbfn, ...)
    # the velocity estimator (sampled, velocity: difference) or the JointStateObserver
    estimator: object | None
    sample_period_s: float

    def set_initial_state(self, root_context, q_a0) -> None:
        """Start the velocity estimator at the first measurement, at rest."""
        if self.estimator is None:
            return
        context = self.estimator.GetMyMutableContextFromRoot(root_context)
        if isinstance(self.estimator, JointStateObserver):
            self.estimator.set_initial_state(context, q_a0)
            return
        context.SetDiscreteState(np.concatenate([q_a0, np.zeros_like(q_a0)]))


def make_controller(
    scenario,
    nominal,
    path,
    *,
    hold: str = "zero_delay",
    grid_period_s: float | None = None,
) -> ControllerHandles:
    """The controller of ``scenario`` with the ``nominal`` model (a Mechanism) tracking
    ``path``. ``hold``: ``"zero_delay"`` beside a discrete plant, ``"zoh"`` beside a
    continuous one, ``"none"`` where nothing reads the controller but at its sample times
    (module docstring); ``grid_period_s``: the times the simulator will ask
    the desired motion for, tabulated ahead (:class:`TrajectorySource`)."""
    if hold not in HOLDS:
        raise ValueError(f"hold = {hold!r}: expected one of {HOLDS}")
    s, c = scenario, scenario.controller
    na = nominal.num_active
    T = float(c.sample_period_s)
    builder = DiagramBuilder()
    systems = {}

    def add(name, system):
        systems[name] = builder.AddNamedSystem(name, system)
        return systems[name]

    def make_hold(size):
        return SampleAndHold(size, T) if hold == "zero_delay" else ZeroOrderHold(T, size)

    source = add("trajectory", TrajectorySource(nominal.kinematics, path,
                                                grid_period_s=T if T > 0 else grid_period_s,
                                                duration_s=s.duration_s))
    builder.ExportInput(_fan_out(add, "measured_position", na), "measured_position")
    q_port = systems["measured_position"].get_output_port()
    estimator = None
    if c.estimator.kind == "observer":
        estimator, q_port, v_port = _state_observer(builder, add, s, nominal, q_port, T)
    elif s.sensors.velocity == "difference":
        estimator = add("velocity_estimator", velocity_estimator(
            T, s.sensors.per_joint("velocity_filter_hz", na)))
        builder.Connect(q_port, estimator.get_input_port())
        v_port = estimator.get_output_port()
    else:
        builder.ExportInput(_fan_out(add, "measured_velocity", na), "measured_velocity")
        v_port = systems["measured_velocity"].get_output_port()
        cutoff = s.sensors.per_joint("velocity_filter_hz", na)
        if np.any(cutoff > 0):
            v_port = _velocity_filter(builder, add, v_port, cutoff, T)
    signals = {"q": q_port, "v": v_port, **{n: source.GetOutputPort(n)
                                            for n in ("q_d", "v_d", "vdot_d")}}
    if T > 0 and hold == "zero_delay":  # every input read at the sample times
        mux = add("inputs", Multiplexer([na] * len(signals)))
        for k, port in enumerate(signals.values()):
            builder.Connect(port, mux.get_input_port(k))
        held = add("input_hold", make_hold(na * len(signals)))
        split = add("held_inputs", Demultiplexer([na] * len(signals)))
        builder.Connect(mux.get_output_port(), held.get_input_port())
        builder.Connect(held.get_output_port(), split.get_input_port())
        signals = {name: split.get_output_port(k) for k, name in enumerate(signals)}
    q_port, v_port = signals["q"], signals["v"]

    if c.kind == "ctc":
        reference = add("reference", ComputedTorqueReference(Kp=c.Kp, Kv=c.Kv))
    else:
        reference = add("reference", SlidingReference(Lambda=c.Lambda))
    for name in ("q_d", "v_d", "vdot_d", "q", "v"):
        builder.Connect(signals[name], reference.GetInputPort(name))

    if c.kind == "slotine_li":
        # Slotine-Li: the adaptive model torque Y_a theta_hat replaces NominalDynamics
        adaptive = add("slotine_li", SlotineLiController(c.slotine_li, nominal,
                                                         sample_period_s=T))
        pd = add("pd_feedback", PdFeedback(K=c.K))
        builder.Connect(q_port, adaptive.GetInputPort("q"))
        builder.Connect(v_port, adaptive.GetInputPort("v"))
        for name in ("v_ref", "vdot_ref", "r"):
            builder.Connect(reference.GetOutputPort(name), adaptive.GetInputPort(name))
        builder.Connect(reference.GetOutputPort("r"), pd.GetInputPort("r"))
        torque_parts = {"tau_model": adaptive.GetOutputPort("tau"),
                        "tau_pd": pd.GetOutputPort("tau")}
    else:
        model = add("nominal_dynamics", NominalDynamics(nominal))
        builder.Connect(q_port, model.GetInputPort("q"))
        builder.Connect(v_port, model.GetInputPort("v"))
        builder.Connect(reference.GetOutputPort("v_ref"), model.GetInputPort("v_ref"))
        builder.Connect(reference.GetOutputPort("vdot_ref"), model.GetInputPort("vdot_ref"))
        torque_parts = {"tau_nominal": model.GetOutputPort("tau")}
    if c.kind in ("rbfn_weights", "rbfn_full"):
        bank = add("rbfn_bank", RbfnBank(c.rbfn, na, c.kind == "rbfn_full", sample_period_s=T))
        pd = add("pd_feedback", PdFeedback(K=c.K))
        bank_signals = {name: reference.GetOutputPort(name) for name in ("e", "edot", "r")}
        bank_signals.update(q=q_port, v=v_port, a_d=signals["vdot_d"])
        bank_signals.update({name: signals[name] for name in ("q_d", "v_d")})
        for name, port in bank_signals.items():  # the bank has ports for the signals it uses
            if bank.HasInputPort(name):
                builder.Connect(port, bank.GetInputPort(name))
        builder.Connect(reference.GetOutputPort("r"), pd.GetInputPort("r"))
        torque_parts["tau_rbfn"] = bank.GetOutputPort("y")
        torque_parts["tau_pd"] = pd.GetOutputPort("tau")
    torque = add("torque", Adder(len(torque_parts), na))
    for k, port in enumerate(torque_parts.values()):
        builder.Connect(port, torque.get_input_port(k))
    out = torque.get_output_port()
    if isinstance(estimator, JointStateObserver):  # the command of this sample, read back
        builder.Connect(out, estimator.GetInputPort("tau"))
    if T > 0 and hold != "none":
        output_hold = add("output_hold", make_hold(na))
        builder.Connect(out, output_hold.get_input_port())
        out = output_hold.get_output_port()
    builder.ExportOutput(out, "torque_command")
    for name in ("q_d", "v_d", "p_d"):  # the desired motion, for logging
        builder.ExportOutput(source.GetOutputPort(name), name)
    for name, port in torque_parts.items():
        builder.ExportOutput(port, name)
    for name in ("rbfn_bank", "slotine_li"):
        if name in systems:
            builder.ExportOutput(systems[name].GetOutputPort("parameters"), f"{name}_parameters")
    diagram = builder.Build()
    diagram.set_name("controller")
    return ControllerHandles(diagram=diagram, systems=systems, torque_parts=torque_parts,
                             estimator=estimator, sample_period_s=T)


def _fan_out(add, name: str, size: int):
    """An identity gain named ``name`` whose input the Diagram exports (so the input can feed
    several blocks and be found by name); returns its input port."""
    return add(name, MatrixGain(np.eye(size))).get_input_port()


def _state_observer(builder, add, s, nominal, q_port, T: float):
    """The observer of ``controller.estimator`` on the measured positions (and, with
    ``predict_delay``, the delay predictor after it): ``(observer, q_port, v_port)``, the
    position and the velocity the controller acts on."""
    e, na, d = s.controller.estimator, nominal.num_active, s.sensors.delay_samples
    model = MechanismAcceleration(nominal)
    observer = add("state_observer", JointStateObserver(
        model, T, e.bandwidths(na), disturbance=e.disturbance, delay_samples=d,
        torque_limit_Nm=s.actuators.limits(nominal)))
    builder.Connect(q_port, observer.GetInputPort("q_measured"))
    if not (e.predict_delay and d > 0):
        return observer, q_port, observer.GetOutputPort("v")
    predictor = add("delay_predictor", DelayPredictor(model, T, d, observer.order))
    for name in ("estimate", "commands_in_flight"):
        builder.Connect(observer.GetOutputPort(name), predictor.GetInputPort(name))
    return observer, predictor.GetOutputPort("q"), predictor.GetOutputPort("v")


def _velocity_filter(builder, add, port, cutoff_hz, T: float):
    """The first-order low-pass of the measured velocity: discrete (exact for a held
    signal) when sampled, continuous otherwise."""
    if T > 0:
        a = filter_gains(cutoff_hz, T)
        system = LinearSystem(np.diag(1.0 - a), np.diag(a), np.diag(1.0 - a), np.diag(a),
                              time_period=T)
    else:
        f = np.asarray(cutoff_hz, dtype=float)
        if np.any(f == 0):  # FirstOrderLowPassFilter needs a time constant per joint
            w = 2.0 * np.pi * f
            system = LinearSystem(np.diag(-w), np.diag(w), np.diag((f > 0).astype(float)),
                                  np.diag((f == 0).astype(float)))
        else:
            system = FirstOrderLowPassFilter(1.0 / (2.0 * np.pi * f))
    filt = add("velocity_filter", system)
    builder.Connect(port, filt.get_input_port())
    return filt.get_output_port()


class ControllerStepper:
    """Drive a sampled controller Diagram one sample at a time, as a real-time loop does.

    Each :meth:`step` sets the context's time to the sample time, overwrites the
    measurement inputs in place (``FixedInputPortValue.GetMutableData``: fixed once, then
    written, which invalidates what depends on them), evaluates ``torque_command`` (the
    inputs of ``t_k`` and the adaptive state ``x_k``) and then applies the Diagram's one
    periodic discrete update (``EvalUniquePeriodicDiscreteUpdate``: the adaptive states'
    forward-Euler step, the holds' and estimators' latches). That is what the closed loop's
    simulator does with the controller at ``t_k``; ``CalcForcedDiscreteVariableUpdate``
    would skip the blocks' periodic updates, and a ``Simulator`` advanced a period at a time
    does the same arithmetic more slowly.

    Args:
        handles: the controller (:func:`make_controller`, or
            :func:`drake_rbfn.diagram.build_controller`); its ``sample_period_s`` must be > 0.
        q_a0: the first measured positions (rad): the velocity estimator starts there, at rest.
    """

    def __init__(self, handles: ControllerHandles, q_a0):
        if not handles.sample_period_s > 0:
            raise ValueError(
                "ControllerStepper: the controller is continuous (controller.sample_period_s = "
                "0); expected a sampled controller (sample_period_s > 0 s)"
            )
        self.handles = handles
        self.diagram = diagram = handles.diagram
        self.period_s = handles.sample_period_s
        self.context = diagram.CreateDefaultContext()
        handles.set_initial_state(self.context, np.asarray(q_a0, dtype=float))
        q_a0 = np.asarray(q_a0, dtype=float)
        self._position = diagram.GetInputPort("measured_position").FixValue(self.context, q_a0)
        self.has_velocity_input = diagram.HasInputPort("measured_velocity")
        self._velocity = (
            diagram.GetInputPort("measured_velocity").FixValue(self.context, np.zeros_like(q_a0))
            if self.has_velocity_input else None
        )
        self._torque = diagram.GetOutputPort("torque_command")
        self.num_active = q_a0.size
        # a controller with no discrete state (computed torque on ideal sensors) has no update
        self._updates = diagram.GetUniquePeriodicDiscreteUpdateAttribute() is not None
        # Warm-up: the Context's own model workspaces and caches are made on its first
        # evaluation (milliseconds: a plant context, a closed form checked for its
        # parameters), so the first real step would miss its deadline. The torque at t = 0
        # with the first measurements makes them now; no state changes (the update is not
        # applied), and the first step recomputes that torque from the same inputs. The update
        # is evaluated too, and discarded.
        self._torque.Eval(self.context)
        if self._updates:
            diagram.EvalUniquePeriodicDiscreteUpdate(self.context)

    def step(self, t: float, q_a, v_a=None) -> np.ndarray:
        """The torque command (N m) for the measurements of time ``t`` (s), then the update
        to the next sample. ``v_a`` (rad/s) is required when the controller reads measured
        velocities (``sensors.velocity: measured``) and ignored otherwise."""
        context = self.context
        context.SetTime(t)
        self._position.GetMutableData().get_mutable_value().SetFromVector(q_a)
        if self._velocity is not None:
            if v_a is None:
                raise ValueError("ControllerStepper.step: this controller reads measured "
                                 "velocities; expected v_a")
            self._velocity.GetMutableData().get_mutable_value().SetFromVector(v_a)
        tau = self._torque.Eval(context)
        if self._updates:
            context.SetDiscreteState(self.diagram.EvalUniquePeriodicDiscreteUpdate(context))
        return tau
