"""Closed-form kinematics of the five-bar parallel manipulator (Le & Kang 2014, Fig. 5).

Conventions (see ``models/fivebar.urdf`` and SCENARIO.md):

* Base joints A1 = (0, 0) and A2 = (l0, 0); all angles absolute, from +x, counter-clockwise.
* ``q_a = (theta_a1, theta_a2)``: angles of the proximal links (the actuated joints).
* ``theta_p = (theta_p1, theta_p2)``: absolute angles of the distal links (the paper's passive
  coordinates). The URDF uses the relative angles ``p_i = theta_pi - theta_ai`` instead.
* Working mode "elbows out": elbow P1 lies counter-clockwise of the ray A1->E and elbow P2
  clockwise of the ray A2->E, i.e. ``theta_a1 = atan2(E - A1) + gamma1`` and
  ``theta_a2 = atan2(E - A2) - gamma2``. In this mode the relative elbow angle of chain 1 lies
  in (-pi, 0) and that of chain 2 in (0, pi).
* Assembly mode (the forward-kinematics branch): E lies to the left of the vector P1 -> P2.

Angle ranges do not wrap inside the workspace: ``theta_a1`` is returned in (0, 2 pi) (it reaches
~178 deg on the paper's circle) and ``theta_a2`` in (-pi, pi).

Singularities are measured by dimensionless margins in [0, 1]:

* type I (serial, a chain fully stretched or folded): ``|sin(theta_pi - theta_ai)|``;
* type II (parallel, the two distal links aligned): ``|sin(theta_p1 - theta_p2)|``.

Every function raises ``ValueError`` naming the point and the reason for a point that is not
finite, not reachable in the working mode, or closer to a singularity than ``min_margin``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_MIN_MARGIN = 0.05
"""Smallest accepted singularity margin |sin(.)| (about 2.9 deg from a singular pose)."""


@dataclass(frozen=True)
class FiveBarGeometry:
    """Link lengths of the five-bar, metres."""

    l0: float  # base length A1A2
    l11: float  # proximal link of chain 1, A1P1
    l12: float  # distal link of chain 1, P1E
    l21: float  # proximal link of chain 2, A2P2
    l22: float  # distal link of chain 2, P2E

    def __post_init__(self):
        for name in ("l0", "l11", "l12", "l21", "l22"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(
                    f"FiveBarGeometry.{name} = {value!r}: expected a finite length > 0 m"
                )

    @property
    def A1(self) -> np.ndarray:
        return np.array([0.0, 0.0])

    @property
    def A2(self) -> np.ndarray:
        return np.array([self.l0, 0.0])


@dataclass(frozen=True)
class SingularityMargin:
    """Distance to the singular configurations, as |sin| of the critical angles (1 = far)."""

    type1: tuple[float, float]  # per chain: |sin(theta_pi - theta_ai)|
    type2: float  # |sin(theta_p1 - theta_p2)|

    @property
    def minimum(self) -> float:
        return float(min(min(self.type1), self.type2))


def _as_vector2(x, what: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.shape != (2,):
        raise ValueError(f"{what} = {x!r}: expected 2 numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} = {arr.tolist()}: expected finite numbers (no NaN or inf)")
    return arr


def _u(theta: float) -> np.ndarray:
    return np.array([np.cos(theta), np.sin(theta)])


def _du(theta: float) -> np.ndarray:
    return np.array([-np.sin(theta), np.cos(theta)])


def _wrap(angle: float) -> float:
    """Wrap to (-pi, pi]."""
    return float(np.pi - np.mod(np.pi - angle, 2.0 * np.pi))


class FiveBarKinematics:
    """Forward/inverse kinematics and Jacobians of the five-bar in the elbows-out mode."""

    def __init__(self, geometry: FiveBarGeometry, *, min_margin: float = DEFAULT_MIN_MARGIN):
        if not (0.0 <= min_margin < 1.0):
            raise ValueError(f"min_margin = {min_margin!r}: expected a value in [0, 1)")
        self.geometry = geometry
        self.min_margin = float(min_margin)

    # ----------------------------------------------------------------------------- margins
    def singularity_margin(self, q_a, theta_p) -> SingularityMargin:
        a1, a2 = _as_vector2(q_a, "q_a")
        p1, p2 = _as_vector2(theta_p, "theta_p")
        return SingularityMargin(
            type1=(abs(np.sin(p1 - a1)), abs(np.sin(p2 - a2))), type2=abs(np.sin(p1 - p2))
        )

    def _check_margin(self, q_a, theta_p, what: str) -> None:
        m = self.singularity_margin(q_a, theta_p)
        if min(m.type1) < self.min_margin:
            chain = 1 + int(np.argmin(m.type1))
            raise ValueError(
                f"{what}: too near a type I (serial) singularity of chain {chain} "
                f"(margin |sin| = {min(m.type1):.3g} < {self.min_margin:g})"
            )
        if m.type2 < self.min_margin:
            raise ValueError(
                f"{what}: too near a type II (parallel) singularity "
                f"(margin |sin| = {m.type2:.3g} < {self.min_margin:g})"
            )

    # ---------------------------------------------------------------------------- inverse
    def inverse_kinematics(self, p) -> np.ndarray:
        """Active angles (theta_a1, theta_a2), rad, for the end-effector point ``p`` (m)."""
        q_a, _ = self.inverse_kinematics_full(p)
        return q_a

    def inverse_kinematics_full(self, p) -> tuple[np.ndarray, np.ndarray]:
        """(q_a, theta_p) for the end-effector point ``p``: active and absolute passive angles."""
        g = self.geometry
        E = _as_vector2(p, "end-effector point p")
        what = f"end-effector point p = ({E[0]:.6g}, {E[1]:.6g}) m"
        angles = []
        chains = ((g.A1, g.l11, g.l12, +1.0, 1), (g.A2, g.l21, g.l22, -1.0, 2))
        for A, l1, l2, sign, chain in chains:
            d_vec = E - A
            d = float(np.hypot(*d_vec))
            if d >= l1 + l2 or d <= abs(l1 - l2):
                raise ValueError(
                    f"{what} is unreachable: distance {d:.6g} m from A{chain} outside "
                    f"({abs(l1 - l2):.6g}, {l1 + l2:.6g}) m"
                )
            cos_gamma = (l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d)
            gamma = float(np.arccos(np.clip(cos_gamma, -1.0, 1.0)))
            theta_a = float(np.arctan2(d_vec[1], d_vec[0])) + sign * gamma
            P = A + l1 * _u(theta_a)
            theta_p_rel = _wrap(float(np.arctan2(*(E - P)[::-1])) - theta_a)
            angles.append((theta_a, theta_a + theta_p_rel))
        q_a = np.array([angles[0][0], angles[1][0]])
        # theta_a1 in (0, 2 pi): atan2 of a point above the base is in (0, pi) and gamma in (0, pi).
        if q_a[0] <= 0.0:
            q_a[0] += 2.0 * np.pi
            angles[0] = (q_a[0], angles[0][1] + 2.0 * np.pi)
        theta_p = np.array([angles[0][1], angles[1][1]])
        self._check_margin(q_a, theta_p, what)
        return q_a, theta_p

    # ---------------------------------------------------------------------------- forward
    def forward_kinematics(self, q_a) -> np.ndarray:
        """End-effector point (m) for the active angles ``q_a`` (rad)."""
        p, _ = self.forward_kinematics_full(q_a)
        return p

    def forward_kinematics_full(self, q_a) -> tuple[np.ndarray, np.ndarray]:
        """(p, theta_p): end-effector point and absolute passive angles for ``q_a``.

        The assembly mode (E to the left of P1 -> P2) is the branch of the elbows-out working
        mode; the passive angles are returned continuous with the active ones (the relative
        elbow angle of chain 1 in (-pi, 0), of chain 2 in (0, pi)).
        """
        g = self.geometry
        a = _as_vector2(q_a, "q_a")
        what = f"active angles q_a = ({a[0]:.6g}, {a[1]:.6g}) rad"
        P1 = g.A1 + g.l11 * _u(a[0])
        P2 = g.A2 + g.l21 * _u(a[1])
        w = P2 - P1
        d = float(np.hypot(*w))
        if d >= g.l12 + g.l22 or d <= abs(g.l12 - g.l22):
            raise ValueError(
                f"{what} cannot be assembled: elbow distance |P1P2| = {d:.6g} m outside "
                f"({abs(g.l12 - g.l22):.6g}, {g.l12 + g.l22:.6g}) m"
            )
        along = (g.l12**2 - g.l22**2 + d * d) / (2.0 * d)
        h = float(np.sqrt(max(g.l12**2 - along * along, 0.0)))
        e_w = w / d
        E = P1 + along * e_w + h * np.array([-e_w[1], e_w[0]])
        rel1 = _wrap(float(np.arctan2(*(E - P1)[::-1])) - a[0])
        rel2 = _wrap(float(np.arctan2(*(E - P2)[::-1])) - a[1])
        theta_p = np.array([a[0] + rel1, a[1] + rel2])
        self._check_margin(a, theta_p, what)
        if not (rel1 < 0.0 < rel2):
            raise ValueError(f"{what} is not in the elbows-out working mode")
        return E, theta_p

    # --------------------------------------------------------------------------- Jacobians
    def constraint_jacobians(self, q_a, theta_p) -> tuple[np.ndarray, np.ndarray]:
        """(dH/dq_a, dH/dtheta_p) of the loop-closure function H (paper eq 56)."""
        g = self.geometry
        a1, a2 = q_a
        p1, p2 = theta_p
        H_a = np.column_stack([g.l11 * _du(a1), -g.l21 * _du(a2)])
        H_p = np.column_stack([g.l12 * _du(p1), -g.l22 * _du(p2)])
        return H_a, H_p

    def passive_jacobian(self, q_a, theta_p) -> np.ndarray:
        """J = d theta_p / d q_a = -(dH/dtheta_p)^-1 dH/dq_a (2 x 2)."""
        H_a, H_p = self.constraint_jacobians(q_a, theta_p)
        return -np.linalg.solve(H_p, H_a)

    def end_effector_jacobian(self, q_a, theta_p) -> np.ndarray:
        """J_E = dp/dq_a (2 x 2), m/rad, along the closed chain (through chain 1)."""
        g = self.geometry
        J = self.passive_jacobian(q_a, theta_p)
        return np.column_stack([g.l11 * _du(q_a[0]), np.zeros(2)]) + np.outer(
            g.l12 * _du(theta_p[0]), J[0]
        )

    def hessian_terms(self, q_a, theta_p, v_a) -> tuple[np.ndarray, np.ndarray]:
        """(theta_p_dot, Jdot_E v_a) for active velocity ``v_a``: the velocity-product terms.

        ``p_ddot = J_E vdot_a + Jdot_E v_a``; returned for trajectory generation (exact
        accelerations from the analytic second derivative of the loop closure).
        """
        g = self.geometry
        a1, a2 = q_a
        p1, p2 = theta_p
        J = self.passive_jacobian(q_a, theta_p)
        vp = J @ v_a
        # d/dt of H_a v_a + H_p v_p = 0 gives H_p vdot_p = -H_a vdot_a - c with
        # c = -(l11 u(a1) wa1^2 - l21 u(a2) wa2^2) - (l12 u(p1) wp1^2 - l22 u(p2) wp2^2).
        c = -(g.l11 * _u(a1) * v_a[0] ** 2 - g.l21 * _u(a2) * v_a[1] ** 2) - (
            g.l12 * _u(p1) * vp[0] ** 2 - g.l22 * _u(p2) * vp[1] ** 2
        )
        _, H_p = self.constraint_jacobians(q_a, theta_p)
        vdot_p_bias = -np.linalg.solve(H_p, c)  # passive acceleration for vdot_a = 0
        # E = A1 + l11 u(a1) + l12 u(p1)
        bias_E = (
            -g.l11 * _u(a1) * v_a[0] ** 2
            - g.l12 * _u(p1) * vp[0] ** 2
            + g.l12 * _du(p1) * vdot_p_bias[0]
        )
        return vp, bias_E
