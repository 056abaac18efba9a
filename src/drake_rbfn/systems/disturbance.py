"""StepDisturbance: the paper's external disturbance d_a(t) on the active joints."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial


class StepDisturbance(Diagram):
    """A step disturbance ``d_a(t) = d`` for ``t >= t0`` (0 before), which stays on.

    .. pydrake_system::

        name: StepDisturbance
        output_ports:
        - generalized_force

    Ports:
        generalized_force (n): N m, applied to the plant: ``-d_a(t)`` at the active velocity
            indices (the disturbance enters the plant equation on the friction side,
            ``Ma qdd + Ca qd + f_a + d_a = tau``), 0 elsewhere.

    The output depends on time only. It is evaluated in C++: a Drake ``TrajectorySource`` of a
    zero-order-hold ``PiecewisePolynomial`` with breaks ``t0 - 1, t0, t0 + 1`` and values
    ``0, -d, -d`` (held beyond its breaks, so 0 for every t < t0 and -d for every t >= t0),
    inside a Diagram that names its port.
    """

    def __init__(
        self,
        *,
        num_positions: int,
        active_velocity_index: Sequence[int],
        magnitude_Nm: Sequence[float],
        start_time_s: float,
    ):
        super().__init__()
        d = np.asarray(magnitude_Nm, dtype=float)
        idx = np.asarray(active_velocity_index, dtype=int)
        if d.shape != idx.shape or not np.all(np.isfinite(d)):
            raise ValueError(
                f"StepDisturbance magnitude_Nm = {list(magnitude_Nm)!r}: expected "
                f"{idx.size} finite values"
            )
        if not np.isfinite(start_time_s):
            raise ValueError(f"StepDisturbance start_time_s = {start_time_s!r}: expected finite")
        self._n = int(num_positions)
        self._on = np.zeros(self._n)
        self._on[idx] = -d
        self._t0 = float(start_time_s)
        t0 = self._t0
        step = PiecewisePolynomial.ZeroOrderHold(
            [t0 - 1.0, t0, t0 + 1.0], np.column_stack([np.zeros(self._n), self._on, self._on])
        )
        builder = DiagramBuilder()
        source = builder.AddNamedSystem("step", TrajectorySource(step))
        builder.ExportOutput(source.get_output_port(), "generalized_force")
        builder.BuildInto(self)

    def value(self, t: float) -> np.ndarray:
        """The applied generalized force at time ``t`` (N m)."""
        return self._on.copy() if t >= self._t0 else np.zeros(self._n)
