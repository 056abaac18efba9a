"""JointStateObserver: the joint velocities (and a lumped disturbance) from the encoder and
the torque commands, with the nominal model; and the controller's estimator configuration.

Design
------
Per active joint the observer runs the sampled joint model of
:mod:`~drake_rbfn.systems.joint_model` (a double integrator driven by the nominal model's
acceleration ``f = Ma^-1 (tau - Ca v - Ga)`` plus, with ``disturbance``, a lumped
disturbance acceleration ``a`` held constant: friction, loads and the model's error) and
corrects it with the measured position, in the filtered ("current") form: at ``t_k``

    x_k|k   = x_k|k-1 + L (y_k - q_k|k-1)          (the ``estimate`` output)
    x_k+1|k = step(x_k|k, tau_k)                    (the discrete update)

with ``x = [q, v]`` or ``[q, v, a]``. The estimate at ``t_k`` uses ``y_k``; the torque
``tau_k`` it helps compute is read by the update at the same ``t_k`` (the controller's own
output, so there is no algebraic loop: the estimate does not depend on ``tau``). Linearised,
each joint's prediction error obeys ``e+ = Phi (I - L C) e`` with ``Phi`` the chain of
integrators over ``T`` (:func:`integrator_chain`) and ``C = [1, 0(, 0)]``: the same for every
joint and every mechanism, since the model's inertia cancels out of the error in
acceleration units. ``L`` places all the eigenvalues of ``Phi (I - L C)`` at
``z = exp(-2 pi f T)``, ``f`` the joint's ``bandwidth_hz`` (Ackermann's formula,
:func:`observer_gains`): a bandwidth, like the controllers' design, not a noise model. What
that bandwidth costs in noise is :func:`velocity_noise_rad_s` (the steady-state standard
deviation of the velocity estimate for white position noise, e.g. an encoder's
``LSB / sqrt(12)``).

Chosen by measurement (docs/hardware.md, "State estimation and delay compensation"): the
disturbance state is needed (without it the viscous friction the model does not know puts
the velocity off by ~0.2 rad/s); the nonlinear model and the model linearised at rest
(:class:`~drake_rbfn.systems.joint_model.LinearAcceleration`) estimate alike on the shipped
paths (Ma nearly constant there) and the nonlinear one is kept, since it needs no
linearisation point. The default 200 Hz is 2.6 x the sliding loops' crossover (480 rad/s);
on the 16-bit encoder it costs 35 mrad/s of noise (100 Hz: 16 mrad/s), which is what the
loop sees when the motion is slow.

Delay: the measurement of ``t_k`` is the position of ``t_(k-d)`` (``delay_samples = d``, a
delay the controller knows). The observer pairs it with the command of that time, so its
estimate is the state of ``t_(k-d)``; it keeps the ``d`` commands sent since (the commands in
flight, ``[tau_(k-d), ..., tau_(k-1)]``, oldest first) as discrete state and outputs them, for
:class:`~drake_rbfn.systems.delay_predictor.DelayPredictor` to propagate the estimate to
``t_k``. The commands are recorded clipped to the drives' torque limits (what the drives
apply). Before the start the mechanism is taken at rest at the first measurement, held by
``Ga`` (:meth:`JointStateObserver.set_initial_state`).
"""

# (No ``from __future__ import annotations`` here: the YAML loader needs real field types.)

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RealDiscreteLyapunovEquation
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from .joint_model import model_step

ESTIMATOR_KINDS = ("difference", "observer")


@dataclass
class EstimatorConfig:
    """How a sampled controller estimates the joint velocities (and what the delay hides)."""

    # "difference": today's velocity, the (filtered, sensors.velocity_filter_hz) backward
    # difference of the measured position, or a velocity sensor's reading; "observer": the
    # model-based JointStateObserver from the positions and the torque commands (it replaces
    # the difference and its filter; needs sensors.velocity: difference, i.e. no tachometer,
    # and controller.sample_period_s > 0)
    kind: str = "difference"
    # Hz, the observer's error bandwidth per joint (one value or one per active joint): its
    # error poles at z = exp(-2 pi f T)
    bandwidth_hz: list[float] = field(default_factory=lambda: [200.0])
    # estimate a lumped disturbance acceleration per joint (friction, loads, model error)
    disturbance: bool = True
    # propagate the estimate over the known sensors.delay_samples with the commands in
    # flight: the controller acts on the predicted current position and velocity
    predict_delay: bool = False

    def bandwidths(self, num_active: int) -> np.ndarray:
        """``bandwidth_hz`` as Na values, each > 0 (one-line ``ValueError`` otherwise)."""
        values = np.asarray(self.bandwidth_hz, dtype=float)
        if values.shape not in ((1,), (num_active,)) or not np.all(np.isfinite(values)) or \
                np.any(values <= 0):
            raise ValueError(
                f"controller.estimator.bandwidth_hz = {self.bandwidth_hz!r}: expected one value "
                f"or {num_active} (one per active joint), each > 0 Hz"
            )
        return np.broadcast_to(values, (num_active,)).copy()

    def validate(self, num_active: int, sample_period_s: float, velocity: str) -> None:
        """Check the fields against the controller's period and the velocity source
        (``sensors.velocity``)."""
        if self.kind not in ESTIMATOR_KINDS:
            raise ValueError(
                f"controller.estimator.kind = {self.kind!r}: expected one of {ESTIMATOR_KINDS}"
            )
        if self.kind == "difference":
            if self.predict_delay:
                raise ValueError("controller.estimator.predict_delay = true needs the model: "
                                 "set controller.estimator.kind: observer")
            default = EstimatorConfig()
            for name in ("bandwidth_hz", "disturbance"):  # the observer's: silently unused
                if getattr(self, name) != getattr(default, name):
                    raise ValueError(
                        f"controller.estimator.{name} = {getattr(self, name)!r} but kind = "
                        "'difference' does not use it: set controller.estimator.kind: observer "
                        "or remove it")
            return
        self.bandwidths(num_active)
        if not sample_period_s > 0:
            raise ValueError("controller.estimator.kind = 'observer' runs at the controller's "
                             "sample period: set controller.sample_period_s > 0 (e.g. 0.001)")
        if velocity != "difference":
            raise ValueError(
                f"controller.estimator.kind = 'observer' with sensors.velocity = {velocity!r}: "
                "the observer estimates the velocity from the positions; expected "
                "sensors.velocity: difference"
            )


def integrator_chain(period_s: float, order: int) -> np.ndarray:
    """``Phi``: a chain of ``order`` (2: q, v; 3: q, v, a) integrators over one period."""
    T = float(period_s)
    Phi = np.eye(order)
    for i in range(order):
        for j in range(i + 1, order):
            Phi[i, j] = T ** (j - i) / math.factorial(j - i)
    return Phi


def observer_gains(bandwidth_hz: Sequence[float], period_s: float, order: int) -> np.ndarray:
    """``L`` (Na x order): per joint, the filtered-form gain whose error matrix
    ``Phi (I - L C)`` has every eigenvalue at ``exp(-2 pi f T)`` (Ackermann's formula for
    ``Phi - L_p C``, then ``L = Phi^-1 L_p``)."""
    Phi = integrator_chain(period_s, order)
    C = np.eye(order)[:1]
    observability = np.vstack([C @ np.linalg.matrix_power(Phi, k) for k in range(order)])
    last = np.linalg.solve(observability, np.eye(order)[:, -1])
    gains = []
    for f in np.asarray(bandwidth_hz, dtype=float):
        pole = math.exp(-2.0 * math.pi * f * period_s)
        coefficients = np.poly([pole] * order)  # (z - pole)^order, highest power first
        alpha = sum(c * np.linalg.matrix_power(Phi, order - k)
                    for k, c in enumerate(coefficients))
        gains.append(np.linalg.solve(Phi, alpha @ last))
    return np.array(gains)


def error_matrix(gain: np.ndarray, period_s: float) -> np.ndarray:
    """``Phi (I - L C)`` of one joint's gain ``L`` (its prediction error's step)."""
    order = gain.size
    C = np.eye(order)[:1]
    return integrator_chain(period_s, order) @ (np.eye(order) - np.outer(gain, C))


def velocity_noise_rad_s(gain: np.ndarray, period_s: float, noise_rad: float) -> float:
    """The steady-state standard deviation (rad/s) of one joint's velocity estimate for white
    position noise of standard deviation ``noise_rad`` (the linearised observer, exact model):
    ``e_k|k = (I - L C) e_k|k-1 + L n_k``, ``e_k+1|k = Phi e_k|k``."""
    order = gain.size
    A = error_matrix(gain, period_s)
    Phi = integrator_chain(period_s, order)
    B = Phi @ gain
    prediction = RealDiscreteLyapunovEquation(A.T, noise_rad**2 * np.outer(B, B))
    K = np.eye(order) - np.outer(gain, np.eye(order)[0])
    filtered = K @ prediction @ K.T + noise_rad**2 * np.outer(gain, gain)
    return float(math.sqrt(filtered[1, 1]))


class JointStateObserver(LeafSystem):
    """The joint state of ``t_(k-d)`` from the measured positions and the commands sent
    (module docstring: the model, the gains, the delay).

    .. pydrake_system::

        name: JointStateObserver
        input_ports:
        - q_measured
        - tau
        output_ports:
        - estimate
        - v
        - commands_in_flight

    Ports:
        q_measured (Na): rad, the encoder's reading of ``t_(k-d)``.
        tau (Na): N m, the torque command sent at this sample (the controller's output;
            read by the update only).
        estimate (order Na): ``[q; v]`` or ``[q; v; a]`` of ``t_(k-d)`` (rad, rad/s,
            rad/s^2), the filtered estimate; a direct feedthrough of ``q_measured``.
        v (Na): rad/s, its velocity part.
        commands_in_flight (d Na): N m, ``[tau_(k-d); ...; tau_(k-1)]`` (only for d > 0).

    Discrete state, updated every ``period_s`` from t = 0: the prediction ``x_k|k-1``
    (order Na) and, for d > 0, the commands in flight (d Na).

    Args:
        model: the joint model (:mod:`~drake_rbfn.systems.joint_model`), ``num_active`` joints.
        period_s: T, s, the controller's sample period.
        bandwidth_hz: per joint, the error poles' bandwidth (Hz).
        disturbance: with the lumped disturbance acceleration (order 3) or without (2).
        delay_samples: d, the samples by which the measurement is late.
        torque_limit_Nm: per joint, the drives' limits the commands are clipped to (inf:
            none; default none).
    """

    def __init__(self, model, period_s: float, bandwidth_hz: Sequence[float], *,
                 disturbance: bool = True, delay_samples: int = 0,
                 torque_limit_Nm: Sequence[float] | None = None):
        super().__init__()
        if not (np.isfinite(period_s) and period_s > 0):
            raise ValueError(f"JointStateObserver period_s = {period_s!r}: expected a period "
                             "> 0 s")
        if not (isinstance(delay_samples, int | np.integer) and delay_samples >= 0):
            raise ValueError(f"JointStateObserver delay_samples = {delay_samples!r}: expected "
                             "an int >= 0")
        na = self.num_active = model.num_active
        bandwidth = np.broadcast_to(np.asarray(bandwidth_hz, dtype=float), (na,))
        if not np.all(np.isfinite(bandwidth)) or np.any(bandwidth <= 0):
            raise ValueError(f"JointStateObserver bandwidth_hz = {list(bandwidth_hz)!r}: "
                             "expected values > 0 Hz")
        self.model, self.period_s, self.delay_samples = model, float(period_s), int(delay_samples)
        self.order = 3 if disturbance else 2
        self.gains = observer_gains(bandwidth, self.period_s, self.order)  # (na, order)
        limit = np.full(na, np.inf) if torque_limit_Nm is None else np.broadcast_to(
            np.asarray(torque_limit_Nm, dtype=float), (na,))
        self._limit = limit.copy()
        self._q = self.DeclareVectorInputPort("q_measured", na)
        self._tau = self.DeclareVectorInputPort("tau", na)
        self._prediction = self.DeclareDiscreteState(self.order * na)
        tickets = {self._q.ticket(), self.discrete_state_ticket(self._prediction)}
        self.DeclareVectorOutputPort("estimate", BasicVector(self.order * na),
                                     self._calc_estimate, prerequisites_of_calc=tickets)
        self.DeclareVectorOutputPort("v", BasicVector(na), self._calc_v,
                                     prerequisites_of_calc=tickets)
        self._commands = None
        if self.delay_samples > 0:
            self._commands = self.DeclareDiscreteState(self.delay_samples * na)
            self.DeclareStateOutputPort("commands_in_flight", self._commands)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period_s, 0.0, self._update)
        self._workspace = self.DeclareCacheEntry(
            "model_workspace",
            ValueProducer(allocate=lambda: AbstractValue.Make(model.new_workspace()),
                          calc=lambda context, value: None),
            {self.nothing_ticket()},
        ).Eval

    def clip(self, tau) -> np.ndarray:
        """A command as the drives apply it: clipped to their limits."""
        return np.clip(tau, -self._limit, self._limit)

    def set_initial_state(self, context, q0) -> None:
        """A start at rest at ``q0`` (rad), held there before by ``Ga(q0)``: the prediction
        ``[q0, 0(, 0)]`` and every command in flight the holding torque."""
        q0 = np.asarray(q0, dtype=float)
        na = self.num_active
        context.SetDiscreteState(self._prediction,
                                 np.concatenate([q0, np.zeros((self.order - 1) * na)]))
        if self._commands is not None:
            hold = self.clip(self.model.holding_torque(q0, self._workspace(context)))
            context.SetDiscreteState(self._commands, np.tile(hold, self.delay_samples))

    def _filtered(self, context) -> np.ndarray:
        """``x_k|k`` as (order, Na): the prediction corrected by the measurement."""
        x = context.get_discrete_state(self._prediction).get_value().reshape(self.order, -1)
        return x + self.gains.T * (self._q.Eval(context) - x[0])

    def _calc_estimate(self, context, output):
        output.SetFromVector(self._filtered(context).ravel())

    def _calc_v(self, context, output):
        output.SetFromVector(self._filtered(context)[1])

    def _update(self, context, discrete_state):
        x = self._filtered(context)
        tau = self.clip(self._tau.Eval(context))
        if self._commands is not None:
            in_flight = context.get_discrete_state(self._commands).get_value()
            na = self.num_active
            paired = in_flight[:na]  # the command of the measurement's time
            discrete_state.get_mutable_vector(self._commands).SetFromVector(
                np.concatenate([in_flight[na:], tau]))
        else:
            paired = tau
        a = x[2] if self.order == 3 else 0.0
        q, v = model_step(self.model, self._workspace(context), x[0], x[1], a, paired,
                          self.period_s)
        x[0], x[1] = q, v
        discrete_state.get_mutable_vector(self._prediction).SetFromVector(x.ravel())
