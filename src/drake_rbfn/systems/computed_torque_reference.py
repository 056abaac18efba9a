"""ComputedTorqueReference: the reference motion of the computed-torque controller (paper eq 57)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .linear_map import LinearMap, positive_gains


class ComputedTorqueReference(LinearMap):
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
    on the inputs in its formula. Built from Drake primitives (:class:`LinearMap`), so
    evaluating it runs no Python.
    """

    def __init__(self, Kp: Sequence[float], Kv: Sequence[float]):
        Kp = positive_gains("ComputedTorqueReference", "Kp", Kp)
        Kv = positive_gains("ComputedTorqueReference", "Kv", Kv)
        if Kv.size != Kp.size:
            raise ValueError(
                f"ComputedTorqueReference Kv = {Kv.tolist()!r}: expected {Kp.size} gains, "
                f"one per joint as in Kp"
            )
        # E = q_d - q = -e and Edot = -edot
        super().__init__(
            inputs=("q", "v", "q_d", "v_d", "vdot_d"),
            size=Kp.size,
            outputs=(
                ("v_ref", (("v", 1.0),)),
                ("e", (("q", 1.0), ("q_d", -1.0))),
                ("edot", (("v", 1.0), ("v_d", -1.0))),
                ("vdot_ref", (("vdot_d", 1.0), ("edot", -Kv), ("e", -Kp))),
            ),
        )
        self._Kp, self._Kv = Kp, Kv

    @property
    def Kp(self) -> np.ndarray:
        """The per-joint position gains (1/s^2), a copy."""
        return self._Kp.copy()

    @property
    def Kv(self) -> np.ndarray:
        """The per-joint velocity gains (1/s), a copy."""
        return self._Kv.copy()
