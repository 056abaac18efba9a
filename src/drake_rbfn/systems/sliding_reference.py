"""SlidingReference: tracking errors, sliding variable and reference motion (paper eq 14-17)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem


def _positive_gains(owner: str, field: str, values: Sequence[float]) -> np.ndarray:
    """Per-joint gains as a 1-D array; ``ValueError`` naming the field unless all are > 0."""
    try:
        gains = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{owner} {field} = {values!r}: expected a sequence of numbers") from None
    if gains.ndim != 1 or gains.size == 0:
        raise ValueError(
            f"{owner} {field} = {values!r}: expected a non-empty sequence of per-joint gains"
        )
    if not np.all(np.isfinite(gains) & (gains > 0.0)):
        raise ValueError(f"{owner} {field} = {gains.tolist()!r}: expected finite gains > 0")
    return gains


class SlidingReference(LeafSystem):
    """Errors, sliding variable and reference velocity/acceleration of the proposed controller.

    .. pydrake_system::

        name: SlidingReference
        input_ports:
        - q
        - v
        - q_d
        - v_d
        - vdot_d
        output_ports:
        - e
        - edot
        - r
        - v_ref
        - vdot_ref

    Ports (Na = ``len(Lambda)`` each):
        q (Na): rad, measured active-joint angles.
        v (Na): rad/s, measured active-joint velocities.
        q_d, v_d, vdot_d (Na): rad, rad/s, rad/s^2, the desired joint motion.
        e (Na): rad, ``e = q - q_d``.
        edot (Na): rad/s, ``edot = v - v_d``.
        r (Na): rad/s, the sliding variable ``r = edot + Lambda e`` (eq 14).
        v_ref (Na): rad/s, reference velocity ``v_d - Lambda e`` (so ``r = v - v_ref``).
        vdot_ref (Na): rad/s^2, reference acceleration ``vdot_d - Lambda edot``.

    ``Lambda`` is diagonal (per-joint gains, 1/s, all > 0). Each output depends only on the
    inputs in its formula.
    """

    def __init__(self, Lambda: Sequence[float]):
        super().__init__()
        self._Lambda = _positive_gains("SlidingReference", "Lambda", Lambda)
        n = self._Lambda.size
        self._q = self.DeclareVectorInputPort("q", n)
        self._v = self.DeclareVectorInputPort("v", n)
        self._q_d = self.DeclareVectorInputPort("q_d", n)
        self._v_d = self.DeclareVectorInputPort("v_d", n)
        self._vdot_d = self.DeclareVectorInputPort("vdot_d", n)
        outputs = (
            ("e", self._calc_e, (self._q, self._q_d)),
            ("edot", self._calc_edot, (self._v, self._v_d)),
            ("r", self._calc_r, (self._q, self._v, self._q_d, self._v_d)),
            ("v_ref", self._calc_v_ref, (self._q, self._q_d, self._v_d)),
            ("vdot_ref", self._calc_vdot_ref, (self._v, self._v_d, self._vdot_d)),
        )
        for name, calc, inputs in outputs:
            self.DeclareVectorOutputPort(
                name,
                BasicVector(n),
                calc,
                prerequisites_of_calc={port.ticket() for port in inputs},
            )

    @property
    def Lambda(self) -> np.ndarray:
        """The per-joint gains (1/s), a copy."""
        return self._Lambda.copy()

    def _e(self, context) -> np.ndarray:
        return self._q.Eval(context) - self._q_d.Eval(context)

    def _edot(self, context) -> np.ndarray:
        return self._v.Eval(context) - self._v_d.Eval(context)

    def _calc_e(self, context, output):
        output.SetFromVector(self._e(context))

    def _calc_edot(self, context, output):
        output.SetFromVector(self._edot(context))

    def _calc_r(self, context, output):
        output.SetFromVector(self._edot(context) + self._Lambda * self._e(context))

    def _calc_v_ref(self, context, output):
        output.SetFromVector(self._v_d.Eval(context) - self._Lambda * self._e(context))

    def _calc_vdot_ref(self, context, output):
        output.SetFromVector(self._vdot_d.Eval(context) - self._Lambda * self._edot(context))
