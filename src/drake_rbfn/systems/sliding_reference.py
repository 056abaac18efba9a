"""SlidingReference: tracking errors, sliding variable and reference motion (paper eq 14-17)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .linear_map import LinearMap, positive_gains


class SlidingReference(LinearMap):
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
        r (Na): rad/s, the sliding variable ``r = edot + Lambda e`` (eq 15).
        v_ref (Na): rad/s, reference velocity ``v_d - Lambda e`` (so ``r = v - v_ref``).
        vdot_ref (Na): rad/s^2, reference acceleration ``vdot_d - Lambda edot``.

    ``Lambda`` is diagonal (per-joint gains, 1/s, all > 0). Each output depends only on the
    inputs in its formula. Built from Drake primitives (:class:`LinearMap`), so evaluating it at
    every integrator stage runs no Python.
    """

    def __init__(self, Lambda: Sequence[float]):
        Lambda = positive_gains("SlidingReference", "Lambda", Lambda)
        super().__init__(
            inputs=("q", "v", "q_d", "v_d", "vdot_d"),
            size=Lambda.size,
            outputs=(
                ("e", (("q", 1.0), ("q_d", -1.0))),
                ("edot", (("v", 1.0), ("v_d", -1.0))),
                ("r", (("edot", 1.0), ("e", Lambda))),
                ("v_ref", (("v_d", 1.0), ("e", -Lambda))),
                ("vdot_ref", (("vdot_d", 1.0), ("edot", -Lambda))),
            ),
        )
        self._Lambda = Lambda

    @property
    def Lambda(self) -> np.ndarray:
        """The per-joint gains (1/s), a copy."""
        return self._Lambda.copy()
