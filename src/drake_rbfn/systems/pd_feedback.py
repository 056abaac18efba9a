"""PdFeedback: the robust feedback term ``-K r`` of the proposed controller (paper eq 17)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .linear_map import LinearMap, positive_gains


class PdFeedback(LinearMap):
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
    is a PD law on the joint error with gains ``K Lambda`` and ``K``. A Drake ``MatrixGain``
    (:class:`LinearMap`), so evaluating it runs no Python.
    """

    def __init__(self, K: Sequence[float]):
        K = positive_gains("PdFeedback", "K", K)
        super().__init__(inputs=("r",), size=K.size, outputs=(("tau", (("r", -K),)),))
        self._K = K

    @property
    def K(self) -> np.ndarray:
        """The per-joint gains (N m s/rad), a copy."""
        return self._K.copy()
