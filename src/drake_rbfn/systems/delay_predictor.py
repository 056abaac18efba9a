"""DelayPredictor: the joint state of now from an estimate ``d`` samples old and the commands
sent since.

The measurements reach the controller ``d`` samples late (``sensors.delay_samples``, known):
the observer's estimate at ``t_k`` is the state of ``t_(k-d)``
(:class:`~drake_rbfn.systems.joint_observer.JointStateObserver`). The commands
``tau_(k-d), ..., tau_(k-1)`` have acted on the robot since; stepping the joint model
(:func:`~drake_rbfn.systems.joint_model.model_step`, the observer's model, its disturbance
estimate held) through them gives the prediction of the state at ``t_k``, on which the
controller acts (a Smith-predictor-like compensation of a known delay). With the exact
model and no noise the prediction is the state itself (``tests/test_observer.py``).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from .joint_model import model_step


class DelayPredictor(LeafSystem):
    """``(q, v)`` of ``t_k`` from the estimate of ``t_(k-d)`` and the ``d`` commands since.

    .. pydrake_system::

        name: DelayPredictor
        input_ports:
        - estimate
        - commands_in_flight
        output_ports:
        - q
        - v

    Ports:
        estimate (order Na): ``[q; v]`` or ``[q; v; a]`` of ``t_(k-d)`` (rad, rad/s,
            rad/s^2; the observer's).
        commands_in_flight (d Na): N m, ``[tau_(k-d); ...; tau_(k-1)]``, oldest first.
        q (Na): rad, the predicted position of ``t_k``.
        v (Na): rad/s, the predicted velocity of ``t_k``.

    No state: a function of its inputs (one prediction a sample, shared by both outputs
    through a cache entry).

    Args:
        model: the joint model (:mod:`~drake_rbfn.systems.joint_model`).
        period_s: T, s, the controller's sample period.
        delay_samples: d >= 1.
        order: 2 (``[q; v]``) or 3 (with the disturbance acceleration), the estimate's.
    """

    def __init__(self, model, period_s: float, delay_samples: int, order: int = 3):
        super().__init__()
        if not (np.isfinite(period_s) and period_s > 0):
            raise ValueError(f"DelayPredictor period_s = {period_s!r}: expected a period > 0 s")
        if not (isinstance(delay_samples, int | np.integer) and delay_samples >= 1):
            raise ValueError(f"DelayPredictor delay_samples = {delay_samples!r}: expected an "
                             "int >= 1")
        if order not in (2, 3):
            raise ValueError(f"DelayPredictor order = {order!r}: expected 2 or 3")
        na = self.num_active = model.num_active
        self.model, self.period_s = model, float(period_s)
        self.delay_samples, self.order = int(delay_samples), int(order)
        self._estimate = self.DeclareVectorInputPort("estimate", order * na)
        self._commands = self.DeclareVectorInputPort("commands_in_flight", self.delay_samples * na)
        workspace = self.DeclareCacheEntry(
            "model_workspace",
            ValueProducer(allocate=lambda: AbstractValue.Make(model.new_workspace()),
                          calc=lambda context, value: None),
            {self.nothing_ticket()},
        )

        def calc(context, value):
            value.set_value(self.predict(self._estimate.Eval(context),
                                         self._commands.Eval(context), workspace.Eval(context)))

        self._prediction = self.DeclareCacheEntry(
            "prediction",
            ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros((2, na))), calc=calc),
            {self._estimate.ticket(), self._commands.ticket()},
        )
        for k, name in enumerate(("q", "v")):
            self.DeclareVectorOutputPort(
                name, BasicVector(na),
                lambda context, output, k=k: output.SetFromVector(
                    self._prediction.Eval(context)[k]),
                prerequisites_of_calc={self._prediction.ticket()},
            )

    def predict(self, estimate, commands, ws=None) -> np.ndarray:
        """``[q; v]`` (2, Na) after stepping ``estimate`` through ``commands`` (module
        docstring)."""
        na = self.num_active
        x = np.asarray(estimate, dtype=float).reshape(self.order, na)
        q, v = x[0], x[1]
        a = x[2] if self.order == 3 else 0.0
        for tau in np.asarray(commands, dtype=float).reshape(self.delay_samples, na):
            q, v = model_step(self.model, ws, q, v, a, tau, self.period_s)
        return np.array([q, v])
