"""PdFeedback: the robust feedback term ``-K r`` of the proposed controller (paper eq 17)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from .linear_map import positive_gains


class PdFeedback(LeafSystem):
    """Feedback torque ``tau = -K r`` on the sliding variable.

    .. pydrake_system::

        name: PdFeedback
        input_ports:
        - r
        output_ports:
        - tau

    Ports (Na = ``len(K)`` each):
        r (Na): rad/s, the sliding variable ``r = edot + Lambda e``.
        tau (Na): N m, ``-K r``.

    ``K`` is diagonal (per-joint gains, N m s/rad, all > 0). Since ``r = edot + Lambda e``, this
    is a PD law on the joint error with gains ``K Lambda`` and ``K``.
    """

    def __init__(self, K: Sequence[float]):
        super().__init__()
        self._K = positive_gains("PdFeedback", "K", K)
        n = self._K.size
        self._r = self.DeclareVectorInputPort("r", n)
        self.DeclareVectorOutputPort(
            "tau", BasicVector(n), self._calc_tau, prerequisites_of_calc={self._r.ticket()}
        )

    @property
    def K(self) -> np.ndarray:
        """The per-joint gains (N m s/rad), a copy."""
        return self._K.copy()

    def _calc_tau(self, context, output):
        output.SetFromVector(-self._K * self._r.Eval(context))
