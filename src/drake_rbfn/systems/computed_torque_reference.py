"""ComputedTorqueReference: the reference motion of the computed-torque controller (paper eq 57)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from .sliding_reference import _positive_gains


class ComputedTorqueReference(LeafSystem):
    """Reference velocity and acceleration that turn ``NominalDynamics`` into eq 57.

    With ``v_ref = v`` and ``vdot_ref = vdot_d + Kv Edot + Kp E`` (``E = q_d - q``), the nominal
    inverse dynamics ``Ma^ vdot_ref + Ca^ v_ref`` is the paper's computed-torque law
    ``tau = Ma^ (qdd_d + Kv Edot + Kp E) + Ca^ qd``.

    .. pydrake_system::

        name: ComputedTorqueReference
        input_ports:
        - q
        - v
        - q_d
        - v_d
        - vdot_d
        output_ports:
        - v_ref
        - vdot_ref
        - e
        - edot

    Ports (Na = ``len(Kp)`` each):
        q (Na): rad, measured active-joint angles.
        v (Na): rad/s, measured active-joint velocities.
        q_d, v_d, vdot_d (Na): rad, rad/s, rad/s^2, the desired joint motion.
        v_ref (Na): rad/s, ``v`` (the Coriolis term acts on the measured velocity).
        vdot_ref (Na): rad/s^2, ``vdot_d + Kv (v_d - v) + Kp (q_d - q)``.
        e (Na): rad, ``q - q_d`` (for logging; the same sign as ``SlidingReference``).
        edot (Na): rad/s, ``v - v_d`` (for logging).

    ``Kp`` (1/s^2) and ``Kv`` (1/s) are diagonal, per joint, all > 0. Each output depends only
    on the inputs in its formula.
    """

    def __init__(self, Kp: Sequence[float], Kv: Sequence[float]):
        super().__init__()
        self._Kp = _positive_gains("ComputedTorqueReference", "Kp", Kp)
        self._Kv = _positive_gains("ComputedTorqueReference", "Kv", Kv)
        n = self._Kp.size
        if self._Kv.size != n:
            raise ValueError(
                f"ComputedTorqueReference Kv = {self._Kv.tolist()!r}: expected {n} gains, "
                f"one per joint as in Kp"
            )
        self._q = self.DeclareVectorInputPort("q", n)
        self._v = self.DeclareVectorInputPort("v", n)
        self._q_d = self.DeclareVectorInputPort("q_d", n)
        self._v_d = self.DeclareVectorInputPort("v_d", n)
        self._vdot_d = self.DeclareVectorInputPort("vdot_d", n)
        outputs = (
            ("v_ref", self._calc_v_ref, (self._v,)),
            (
                "vdot_ref",
                self._calc_vdot_ref,
                (self._q, self._v, self._q_d, self._v_d, self._vdot_d),
            ),
            ("e", self._calc_e, (self._q, self._q_d)),
            ("edot", self._calc_edot, (self._v, self._v_d)),
        )
        for name, calc, inputs in outputs:
            self.DeclareVectorOutputPort(
                name,
                BasicVector(n),
                calc,
                prerequisites_of_calc={port.ticket() for port in inputs},
            )

    @property
    def Kp(self) -> np.ndarray:
        """The per-joint position gains (1/s^2), a copy."""
        return self._Kp.copy()

    @property
    def Kv(self) -> np.ndarray:
        """The per-joint velocity gains (1/s), a copy."""
        return self._Kv.copy()

    def _e(self, context) -> np.ndarray:
        return self._q.Eval(context) - self._q_d.Eval(context)

    def _edot(self, context) -> np.ndarray:
        return self._v.Eval(context) - self._v_d.Eval(context)

    def _calc_v_ref(self, context, output):
        output.SetFromVector(self._v.Eval(context))

    def _calc_vdot_ref(self, context, output):
        # E = q_d - q = -e and Edot = -edot
        output.SetFromVector(
            self._vdot_d.Eval(context)
            - self._Kv * self._edot(context)
            - self._Kp * self._e(context)
        )

    def _calc_e(self, context, output):
        output.SetFromVector(self._e(context))

    def _calc_edot(self, context, output):
        output.SetFromVector(self._edot(context))
