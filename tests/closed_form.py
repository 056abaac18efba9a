"""Independent test oracle: the paper's closed-form five-bar model (Le & Kang 2014, eq 51-56).

Everything here is written from docs/scenario.md alone (sections geometry-and-frame,
inertial-parameters, dynamics, working-mode; parameters hard-coded, not read from the URDF)
and uses the paper's ABSOLUTE angles ``theta_O = [a1, a2, p1, p2]``:

* open-chain inertia (eq 51-53), per chain i with alpha_i = m_i1 r_i1^2 + Iz_i1 + m_i2 l_i1^2,
  beta_i = m_i2 l_i1 r_i2, delta_i = m_i2 r_i2^2 + Iz_i2:
  ``M_i = [[alpha_i, beta_i cos(a_i - p_i)], [beta_i cos(a_i - p_i), delta_i]]``;
* its Christoffel Coriolis matrix (derived by hand from M_i):
  ``C_i = [[0, beta_i sin(a_i - p_i) pdot_i], [-beta_i sin(a_i - p_i) adot_i, 0]]``;
* loop closure H of eq 56, J = -(dH/dp)^-1 dH/da, Psi = [I; J];
* ``Jdot = -(dH/dp)^-1 (d/dt(dH/da) + d/dt(dH/dp) J)``, differentiated by hand along the motion;
* ``Ma = Psi^T M_O Psi``, ``Ca = Psi^T M_O Psidot + Psi^T C_O Psi`` with ``Psidot = [0; Jdot]``.

The inverse kinematics is the elbows-out formula of docs/scenario.md#working-mode, written out
again here.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import acos, atan2, cos, hypot, sin

import numpy as np

# ---- docs/scenario.md#geometry-and-frame and #inertial-parameters (SI units) --------------
L0 = 0.132
L11 = L21 = 0.102
L12 = L22 = 0.18
M11 = M21 = 1.0
M12 = M22 = 1.2
IZ11 = IZ21 = 0.0033
IZ12 = IZ22 = 0.0072
R11 = R21 = 0.055
R12 = R22 = 0.09


@dataclass(frozen=True)
class ChainConstants:
    alpha: float
    beta: float
    delta: float


def chain_constants(com_scale: float = 1.0) -> tuple[ChainConstants, ChainConstants]:
    """(alpha_i, beta_i, delta_i) of eq 53 for both chains, COM distances scaled by com_scale."""
    out = []
    for m1, m2, iz1, iz2, l1, r1, r2 in (
        (M11, M12, IZ11, IZ12, L11, R11, R12),
        (M21, M22, IZ21, IZ22, L21, R21, R22),
    ):
        r1s, r2s = com_scale * r1, com_scale * r2
        out.append(
            ChainConstants(
                alpha=m1 * r1s**2 + iz1 + m2 * l1**2,
                beta=m2 * l1 * r2s,
                delta=m2 * r2s**2 + iz2,
            )
        )
    return out[0], out[1]


# ---- kinematics ----------------------------------------------------------------------------
def inverse_kinematics(p) -> tuple[np.ndarray, np.ndarray]:
    """Elbows-out IK: (theta_a, theta_p) in absolute angles for end-effector point p.

    theta_a1 = atan2(E - A1) + gamma1, theta_a2 = atan2(E - A2) - gamma2, and
    theta_pi = atan2(E - P_i), shifted by 2 pi so that it is within pi of theta_ai.
    """
    x, y = float(p[0]), float(p[1])
    d1 = hypot(x, y)
    d2 = hypot(x - L0, y)
    g1 = acos((L11**2 + d1**2 - L12**2) / (2.0 * L11 * d1))
    g2 = acos((L21**2 + d2**2 - L22**2) / (2.0 * L21 * d2))
    a1 = atan2(y, x) + g1
    a2 = atan2(y, x - L0) - g2
    p1 = atan2(y - L11 * sin(a1), x - L11 * cos(a1))
    p2 = atan2(y - L21 * sin(a2), x - L0 - L21 * cos(a2))
    p1 += 2.0 * np.pi * round((a1 - p1) / (2.0 * np.pi))
    p2 += 2.0 * np.pi * round((a2 - p2) / (2.0 * np.pi))
    return np.array([a1, a2]), np.array([p1, p2])


def loop_closure(theta_a, theta_p) -> np.ndarray:
    """H of eq 56 (m)."""
    a1, a2 = theta_a
    p1, p2 = theta_p
    return np.array(
        [
            L11 * cos(a1) + L12 * cos(p1) - L0 - L21 * cos(a2) - L22 * cos(p2),
            L11 * sin(a1) + L12 * sin(p1) - L21 * sin(a2) - L22 * sin(p2),
        ]
    )


def constraint_jacobians(theta_a, theta_p) -> tuple[np.ndarray, np.ndarray]:
    """(dH/da, dH/dp) of eq 56, differentiated by hand."""
    a1, a2 = theta_a
    p1, p2 = theta_p
    H_a = np.array([[-L11 * sin(a1), L21 * sin(a2)], [L11 * cos(a1), -L21 * cos(a2)]])
    H_p = np.array([[-L12 * sin(p1), L22 * sin(p2)], [L12 * cos(p1), -L22 * cos(p2)]])
    return H_a, H_p


def passive_jacobian(theta_a, theta_p) -> np.ndarray:
    """J = d theta_p / d theta_a = -(dH/dp)^-1 dH/da."""
    H_a, H_p = constraint_jacobians(theta_a, theta_p)
    return -np.linalg.solve(H_p, H_a)


def passive_jacobian_dot(theta_a, theta_p, v_a) -> np.ndarray:
    """dJ/dt along the motion with active velocity v_a (analytic, no finite differences).

    From H_p J + H_a = 0:  H_p Jdot = -(Hdot_a + Hdot_p J), with Hdot_x the time derivative of
    each column (d/dt of -l sin(x) is -l cos(x) xdot, of l cos(x) is -l sin(x) xdot).
    """
    a1, a2 = theta_a
    p1, p2 = theta_p
    J = passive_jacobian(theta_a, theta_p)
    pd1, pd2 = J @ np.asarray(v_a, dtype=float)
    ad1, ad2 = v_a
    Hdot_a = np.array(
        [[-L11 * cos(a1) * ad1, L21 * cos(a2) * ad2], [-L11 * sin(a1) * ad1, L21 * sin(a2) * ad2]]
    )
    Hdot_p = np.array(
        [[-L12 * cos(p1) * pd1, L22 * cos(p2) * pd2], [-L12 * sin(p1) * pd1, L22 * sin(p2) * pd2]]
    )
    _, H_p = constraint_jacobians(theta_a, theta_p)
    return -np.linalg.solve(H_p, Hdot_a + Hdot_p @ J)


# ---- dynamics ------------------------------------------------------------------------------
def open_chain_mass(theta_O, com_scale: float = 1.0) -> np.ndarray:
    """M_O (4 x 4) in theta_O = [a1, a2, p1, p2]."""
    a1, a2, p1, p2 = theta_O
    k1, k2 = chain_constants(com_scale)
    M = np.zeros((4, 4))
    M[0, 0], M[2, 2], M[0, 2] = k1.alpha, k1.delta, k1.beta * cos(a1 - p1)
    M[1, 1], M[3, 3], M[1, 3] = k2.alpha, k2.delta, k2.beta * cos(a2 - p2)
    M[2, 0], M[3, 1] = M[0, 2], M[1, 3]
    return M


def open_chain_coriolis(theta_O, theta_O_dot, com_scale: float = 1.0) -> np.ndarray:
    """C_O (4 x 4), Christoffel form, in theta_O = [a1, a2, p1, p2]."""
    a1, a2, p1, p2 = theta_O
    ad1, ad2, pd1, pd2 = theta_O_dot
    k1, k2 = chain_constants(com_scale)
    C = np.zeros((4, 4))
    C[0, 2] = k1.beta * sin(a1 - p1) * pd1
    C[2, 0] = -k1.beta * sin(a1 - p1) * ad1
    C[1, 3] = k2.beta * sin(a2 - p2) * pd2
    C[3, 1] = -k2.beta * sin(a2 - p2) * ad2
    return C


def active_dynamics(theta_a, theta_p, v_a, com_scale: float = 1.0):
    """(Ma, Ca) of eq 54-55 at the closed-chain state (theta_a, theta_p, v_a)."""
    theta_a = np.asarray(theta_a, dtype=float)
    theta_p = np.asarray(theta_p, dtype=float)
    v_a = np.asarray(v_a, dtype=float)
    Psi = np.vstack([np.eye(2), passive_jacobian(theta_a, theta_p)])
    Psidot = np.vstack([np.zeros((2, 2)), passive_jacobian_dot(theta_a, theta_p, v_a)])
    theta_O = np.concatenate([theta_a, theta_p])
    theta_O_dot = Psi @ v_a
    M_O = open_chain_mass(theta_O, com_scale)
    C_O = open_chain_coriolis(theta_O, theta_O_dot, com_scale)
    Ma = Psi.T @ M_O @ Psi
    Ca = Psi.T @ M_O @ Psidot + Psi.T @ C_O @ Psi
    return Ma, Ca


def active_dynamics_at_point(p, v_a, com_scale: float = 1.0):
    """(theta_a, Ma, Ca) with the configuration from the oracle's own IK of point p."""
    theta_a, theta_p = inverse_kinematics(p)
    Ma, Ca = active_dynamics(theta_a, theta_p, v_a, com_scale)
    return theta_a, Ma, Ca
