"""Each joint's sampled control loop, linearised: its margins, and gains designed for a margin.

The joint alone (the other joints held by their own loops), its loop opened at the torque
command. Every block is the discrete-time system the code runs, at the controller's period
T, evaluated exactly on ``z = exp(j w T)`` up to Nyquist (w = pi / T):

* **plant**: ``m qdd = tau_a - Fv qd`` with the current loop ``tau_a' = w_a (u - tau_a)``
  (``plants.current_loop``; none with ``actuators.bandwidth_hz = 0``), the torque command u
  held over each period: the continuous model discretised by zero-order hold
  (``DiscreteTimeApproximation``, exact), output the sampled q and v. ``m`` is the joint's
  inertia, over its range along the path (below); ``Fv`` the plant's viscous friction (the
  Coulomb term's slope is zero away from velocity reversals).
* **sensors**: ``delay_samples`` d, the measurements of t_(k-d) read at t_k (``z^-d``;
  the encoder's rounding is left out).
* **estimator**: what the controller makes of them, a linear system from the measured
  position, the measured velocity and its own torque command to the estimated position and
  velocity (:class:`Estimator`): the filtered backward difference of
  ``systems/velocity_estimator.py`` (its own LinearSystem), or a velocity sensor through the
  same first-order filter. A model-based observer is another :class:`Estimator` (the
  ``estimator`` argument of :func:`joint_loops`).
* **control law**, linearised about the desired motion (e = q - q_d = 0, r = 0), from the
  code's laws and signs (``ComputedTorqueReference``, ``SlidingReference``, ``PdFeedback``,
  ``NominalDynamics``, ``SlotineLiController``, ``RbfnBank``), with ê, v̂ the estimated
  position and velocity errors and ``r̂ = v̂ + Lambda ê``:

  - computed torque: ``u = Ma^ (vdot_d - Kv v̂ - Kp ê) + ...``, so ``u = -m (Kp ê + Kv v̂)``
    (m the model's inertia, taken equal to the plant's: the design knows the nominal model);
  - the sliding controllers: ``u = Ma^ (vdot_d - Lambda v̂) - K r̂ + y + ...``, so
    ``u = -(K r̂ + m Lambda v̂) - g T/(z - 1) r̂`` (+ the network's slope, below). The
    model term's ``m Lambda v̂`` is part of the loop (``K (s V + Lambda)`` alone misses it):
    with it and no delay the loop is ``((K/m + Lambda) s + K Lambda / m) / s^2``, poles at
    ``-Lambda`` and ``-K/m``;
  - the adaptation, linearised about r = 0 with the regressor frozen (it moves with the
    path, far slower than the crossover): Slotine-Li's ``tau = Y theta``,
    ``theta' = -Gamma Y^T r`` gives ``tau' = -(Y Gamma Y^T) r``, an integral of r with gain
    ``g = (Y Gamma Y^T)_jj``; a network's weight law ``W' = -G_W Psi r`` gives
    ``g = G_W |Psi|^2`` (Psi = R, or the gradient law's Taylor-corrected regressor), and the
    gradient law's centres and widths ``G_c sum_k w_k^2 |dR_k/dc_k|^2`` and
    ``G_s sum_k w_k^2 (dR_k/ds_k)^2``, which grow with the weights: bounded here with
    ``||W|| <= weight_bound`` (none without it). The |r| leakage terms have no linear part.
    The sampled law steps by forward Euler, the torque reading the state before the step:
    the integral is ``T / (z - 1)``. Each gain is the largest along the path;
  - a network whose inputs include e, edot (q, v) adds its output's slope at the initial
    weights (zero for the paper's symmetric lattice); the robust term ``-k_s sat(r/phi)``
    adds ``k_s / phi`` to K.

  The Coriolis and gravity terms' gradients (``Ca v`` about the desired motion) are left
  out: a few 1e-2 N m s/rad against feedback gains of 1-10 N m s/rad.

The loop gain is ``L(z) = k(z)^T E_y(z) z^-d G(z) / (1 + k(z)^T E_u(z))`` with
``k = [c_e + g T Lambda/(z - 1), c_v + g T/(z - 1)]`` on [ê, v̂], E_y, E_u the estimator's
responses to the measurements and to the command, G the plant's (q, v). The closed loop's
poles are those of the whole state-space loop (:func:`closed_loop_matrix`); the margins:

* crossovers: every frequency in (0, pi/T] where |L| = 1 (a log grid, then regula falsi to
  1e-12 relative); the phase margin is the smallest ``180 deg + arg L`` over them (wrapped to
  (-180, 180]);
* the gain margin: the smallest ``-20 log10 |L|`` over the phase crossings (arg L = 180 deg,
  Nyquist included) where |L| < 1, inf without one;
* each over the joint's inertia: from ``1 / (Ma^-1)_jj`` (the other joints free) to
  ``Ma_jj`` (held), the nominal model's along the path and at the start; the worst of
  :data:`INERTIA_POINTS` values (geometric) across that range is reported, and the loop
  counts as stable only if it is at every one.

The design (:func:`design_joint`) takes computed torque's ``Kp = w^2, Kv = 2 zeta w`` and
the sliding controllers' closed-loop pair ``Lambda = w (zeta - sqrt(zeta^2 - 1))``,
``K/m_ref = w (zeta + sqrt(zeta^2 - 1))`` (``K Lambda / m = w^2``, zeta >= 1; zeta = 1 is
:class:`~drake_rbfn.scenario.DesignConfig`'s bandwidth design), m_ref the mean of Ma_jj along
the path, and finds the highest w for which every lower one meets the stated phase margin
(plus the adaptation's share) and gain margin, stable, over the inertia range. Then the
adaptation: the largest integral gain g_max with which the loop keeps the stated margins;
the scenario's rates are kept if their gain is within it, else scaled down together to it.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.systems.analysis import DiscreteTimeApproximation
from pydrake.systems.primitives import LinearSystem

from .systems.rbfn_bank import activation_gradients, network_inputs, taylor_regressor
from .systems.slotine_li import SlotineLiController
from .systems.velocity_estimator import filter_gains, velocity_estimator

LOW_MARGIN_DEG = 20.0
"""``simulate`` and ``compare`` warn when a joint's loop keeps less phase margin than this."""

INERTIA_POINTS = 7
"""Inertias evaluated across each joint's range (geometric, both ends included)."""

GRID_POINTS = 2000
"""Log-spaced frequencies from ``GRID_LOW * pi / T`` to Nyquist, where crossings are bracketed."""

GRID_LOW = 1e-5


class LoopMarginWarning(UserWarning):
    """A sampled loop whose gains leave less than :data:`LOW_MARGIN_DEG` of phase margin."""


# ---------------------------------------------------------------------------- the blocks
@dataclass(frozen=True)
class StateSpace:
    """A discrete-time linear system ``x+ = A x + B u, y = C x + D u`` (at the loop's T)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @classmethod
    def of(cls, system: LinearSystem) -> StateSpace:
        return cls(*(np.atleast_2d(np.asarray(M(), dtype=float))
                     for M in (system.A, system.B, system.C, system.D)))

    @property
    def num_states(self) -> int:
        return self.A.shape[0]

    def response(self, z: np.ndarray) -> np.ndarray:
        """``C (z I - A)^-1 B + D`` at each ``z`` (N,): shape (N, outputs, inputs)."""
        z = np.asarray(z, dtype=complex).ravel()
        n = self.num_states
        if n == 0:
            return np.broadcast_to(self.D, (z.size, *self.D.shape)).astype(complex)
        M = z[:, None, None] * np.eye(n) - self.A
        X = np.linalg.solve(M, np.broadcast_to(self.B, (z.size, *self.B.shape)))
        return self.C @ X + self.D


@dataclass(frozen=True)
class Estimator(StateSpace):
    """A joint's estimator as a discrete linear system: inputs (measured position, measured
    velocity, torque command), outputs (estimated position, estimated velocity). An input it
    does not read has a zero column."""


def difference_estimator(period_s: float, cutoff_hz: float) -> Estimator:
    """The filtered backward difference of the measured position (the controller's own
    ``velocity_estimator`` LinearSystem) and the measured position itself."""
    v = StateSpace.of(velocity_estimator(period_s, [cutoff_hz]))
    n = v.num_states
    B = np.hstack([v.B, np.zeros((n, 2))])
    C = np.vstack([np.zeros((1, n)), v.C])
    D = np.array([[1.0, 0.0, 0.0], [v.D[0, 0], 0.0, 0.0]])
    return Estimator(v.A, B, C, D)


def sensor_estimator(period_s: float, cutoff_hz: float) -> Estimator:
    """A velocity sensor's reading through the controller's first-order filter (none at 0 Hz;
    ``controller._velocity_filter``, discretised exactly at T), the measured position as is."""
    if cutoff_hz <= 0:
        return Estimator(np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((2, 0)),
                         np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    a = float(filter_gains([cutoff_hz], period_s)[0])
    return Estimator(np.array([[1.0 - a]]), np.array([[0.0, a, 0.0]]),
                     np.array([[0.0], [1.0 - a]]), np.array([[1.0, 0.0, 0.0], [0.0, a, 0.0]]))


def plant_model(inertia_kgm2: float, viscous_Nms: float, current_loop_hz: float,
                period_s: float) -> StateSpace:
    """The joint from the held torque command to its sampled (q, v): ``m qdd = tau_a - Fv
    qd`` behind the current loop, discretised by zero-order hold at ``period_s``."""
    m, Fv = float(inertia_kgm2), float(viscous_Nms)
    if current_loop_hz > 0:
        w = 2.0 * math.pi * current_loop_hz
        A = np.array([[0.0, 1.0, 0.0], [0.0, -Fv / m, 1.0 / m], [0.0, 0.0, -w]])
        B = np.array([[0.0], [0.0], [w]])
    else:
        A = np.array([[0.0, 1.0], [0.0, -Fv / m]])
        B = np.array([[0.0], [1.0 / m]])
    C = np.eye(2, A.shape[0])
    continuous = LinearSystem(A, B, C, np.zeros((2, 1)))
    return StateSpace.of(DiscreteTimeApproximation(continuous, period_s))


# ------------------------------------------------------------------------- gains and laws
@dataclass(frozen=True)
class JointGains:
    """One joint's controller, as the linear analysis sees it.

    ``kind`` "ctc" (``Kp`` 1/s^2, ``Kv`` 1/s, scaled by the model's inertia) or "sliding"
    (``K`` N m s/rad, ``Lambda`` 1/s; the model term's inertia times Lambda on the velocity).
    ``adaptation``: the integral gain on r (N m/rad), 0 for none; ``slope_e``, ``slope_v``:
    a network output's slope in the position (N m/rad) and velocity (N m s/rad) errors."""

    kind: str
    Kp: float = 0.0
    Kv: float = 0.0
    K: float = 0.0
    Lambda: float = 0.0
    adaptation: float = 0.0
    slope_e: float = 0.0
    slope_v: float = 0.0

    def law(self, inertia_kgm2: float) -> tuple[float, float, float, float]:
        """``(c_e, c_v, Lambda, g)``: ``u = -(c_e ê + c_v v̂) - g T/(z - 1) (v̂ + Lambda ê)``."""
        m = inertia_kgm2
        if self.kind == "ctc":
            return m * self.Kp, m * self.Kv, 0.0, 0.0
        return (self.K * self.Lambda - self.slope_e, self.K + m * self.Lambda - self.slope_v,
                self.Lambda, self.adaptation)

    def label(self) -> str:
        if self.kind == "ctc":
            return f"Kp {self.Kp:.4g} 1/s^2, Kv {self.Kv:.4g} 1/s"
        return f"K {self.K:.4g} N m s/rad, Lambda {self.Lambda:.4g} 1/s"


@dataclass(frozen=True)
class JointLoop:
    """Everything of one joint's loop but its controller."""

    joint: str
    period_s: float  # s, T
    delay_samples: int
    inertia_kgm2: tuple[float, float]  # (lowest, highest) over the path
    mean_inertia_kgm2: float  # mean Ma_jj over the path: the design's reference inertia
    viscous_Nms: float
    current_loop_hz: float  # 0: ideal
    estimator: Callable[[float], Estimator]  # inertia -> the estimator (a model-based one
    # depends on it; the difference does not)

    def inertias(self) -> np.ndarray:
        lo, hi = self.inertia_kgm2
        return np.geomspace(lo, hi, INERTIA_POINTS) if hi > lo else np.array([lo])


@dataclass(frozen=True)
class Margins:
    """The margins of one loop (the worst over the inertia range for :func:`worst_margins`)."""

    crossover_rad_s: float  # where the (worst) phase margin is; nan without a crossover
    phase_margin_deg: float  # inf without a crossover
    gain_margin_db: float  # inf without a phase crossing below |L| = 1
    stable: bool  # every closed-loop pole inside the unit circle
    crossovers_rad_s: tuple[float, ...] = ()  # all gain crossovers (at the worst inertia)

    def meets(self, phase_margin_deg: float, gain_margin_db: float = 0.0) -> bool:
        return (self.stable and self.phase_margin_deg >= phase_margin_deg
                and self.gain_margin_db >= gain_margin_db)

    def as_dict(self) -> dict:
        return {"crossover_rad_s": self.crossover_rad_s,
                "phase_margin_deg": self.phase_margin_deg,
                "gain_margin_db": self.gain_margin_db, "stable": self.stable}


# ------------------------------------------------------------------- the loop and margins
@dataclass(frozen=True)
class _Blocks:
    """A loop's blocks at one inertia, and their responses on the frequency grid (the gains
    change, the blocks do not: a design evaluates many gains on the same blocks)."""

    plant: StateSpace
    estimator: Estimator
    w: np.ndarray  # rad/s, the grid
    G: np.ndarray  # (N, 2, 1) the plant's (q, v) response on it
    E: np.ndarray  # (N, 2, 3) the estimator's

    def responses(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.plant.response(z), self.estimator.response(z)


@functools.lru_cache(maxsize=512)
def _blocks(loop: JointLoop, inertia_kgm2: float) -> _Blocks:
    T = loop.period_s
    plant = plant_model(inertia_kgm2, loop.viscous_Nms, loop.current_loop_hz, T)
    estimator = loop.estimator(inertia_kgm2)
    nyquist = math.pi / T
    w = np.geomspace(GRID_LOW * nyquist, nyquist, GRID_POINTS)
    z = np.exp(1j * w * T)
    return _Blocks(plant, estimator, w, plant.response(z), estimator.response(z))


def loop_gain(loop: JointLoop, gains: JointGains, inertia_kgm2: float, z, *,
              responses=None) -> np.ndarray:
    """``L(z)`` (module docstring) at each complex ``z``: the loop opened at the torque
    command, negative feedback (the closed loop's poles are the roots of ``1 + L``).
    ``responses``: the plant's and the estimator's at ``z``, if already known."""
    z = np.asarray(z, dtype=complex).ravel()
    T = loop.period_s
    c_e, c_v, lam, g = gains.law(inertia_kgm2)
    if responses is None:
        responses = _blocks(loop, float(inertia_kgm2)).responses(z)
    G, E = responses  # (N, 2, 1), (N, 2, 3)
    integral = g * T / (z - 1.0)
    k = np.stack([c_e + integral * lam, c_v + integral], axis=-1)  # (N, 2)
    measured = z[:, None] ** (-loop.delay_samples) * G[:, :, 0]  # (N, 2): q, v
    through = np.einsum("ni,nij,nj->n", k, E[:, :, :2], measured)
    own = np.einsum("ni,ni->n", k, E[:, :, 2])
    return through / (1.0 + own)


def closed_loop_matrix(loop: JointLoop, gains: JointGains, inertia_kgm2: float) -> np.ndarray:
    """The closed loop's discrete state matrix: plant, delay lines (position, velocity),
    estimator and the adaptation's integrator, the torque command eliminated. Its
    eigenvalues are the loop's poles."""
    T, d = loop.period_s, loop.delay_samples
    c_e, c_v, lam, g = gains.law(inertia_kgm2)
    blocks = _blocks(loop, float(inertia_kgm2))
    P, E = blocks.plant, blocks.estimator
    n_p, n_e = P.num_states, E.num_states
    n = n_p + 2 * d + n_e + 1
    ip, idl, ie, ii = 0, n_p, n_p + 2 * d, n_p + 2 * d + n_e
    # the measurements as rows of the state: the plant's (q, v) delayed d samples
    meas = np.zeros((2, n))
    if d == 0:
        meas[:, ip:ip + n_p] = P.C
    else:
        meas[0, idl + d - 1] = 1.0
        meas[1, idl + 2 * d - 1] = 1.0
    k = np.array([c_e, c_v])
    # u = -k (E.C xe + E.Dy meas + E.Du u) - g xi   =>   u = row x
    row = np.zeros(n)
    row[ie:ie + n_e] = -k @ E.C
    row -= k @ E.D[:, :2] @ meas
    row[ii] = -g
    row /= 1.0 + k @ E.D[:, 2]
    A = np.zeros((n, n))
    A[ip:ip + n_p, ip:ip + n_p] = P.A
    A[ip:ip + n_p] += np.outer(P.B[:, 0], row)
    for s in range(2):  # delay line s: first cell takes the plant's output, then shifts
        base = idl + s * d
        if d:
            A[base, ip:ip + n_p] = P.C[s]
            for cell in range(1, d):
                A[base + cell, base + cell - 1] = 1.0
    A[ie:ie + n_e, ie:ie + n_e] = E.A
    A[ie:ie + n_e] += E.B[:, :2] @ meas + np.outer(E.B[:, 2], row)
    # xi+ = xi + T r̂, r̂ = v̂ + Lambda ê, [ê, v̂] = E.C xe + E.Dy meas + E.Du u
    estimate = np.zeros((2, n))
    estimate[:, ie:ie + n_e] = E.C
    estimate += E.D[:, :2] @ meas + np.outer(E.D[:, 2], row)
    A[ii] = T * (estimate[1] + lam * estimate[0])
    A[ii, ii] += 1.0
    return A


def poles(loop: JointLoop, gains: JointGains, inertia_kgm2: float) -> np.ndarray:
    """The closed loop's poles (the integrator's own pole at z = 1 stays when g = 0)."""
    A = closed_loop_matrix(loop, gains, inertia_kgm2)
    if gains.law(inertia_kgm2)[3] == 0:  # no adaptation: drop its decoupled state
        A = A[:-1, :-1]
    return np.linalg.eigvals(A)


def _refine(f, lo: np.ndarray, hi: np.ndarray, tolerance: float = 1e-12) -> np.ndarray:
    """The roots of ``f`` in the brackets [lo, hi] (arrays, a sign change in each), in
    log w: regula falsi with the Illinois step (superlinear, the bracket kept), until every
    bracket is within ``tolerance`` (relative) or 60 steps."""
    a, b = np.log(lo), np.log(hi)
    fa, fb = f(lo), f(hi)
    side = np.zeros(a.shape)
    for _ in range(60):
        c = np.where(fb != fa, b - fb * (b - a) / np.where(fb != fa, fb - fa, 1.0),
                     0.5 * (a + b))
        c = np.clip(c, np.minimum(a, b), np.maximum(a, b))
        fc = f(np.exp(c))
        same = np.sign(fc) == np.sign(fb)
        # the endpoint kept twice in a row has its value halved (Illinois)
        fa = np.where(same, np.where(side == 1, 0.5 * fa, fa), fb)
        a = np.where(same, a, b)
        side = np.where(same, 1, -1)
        b, fb = c, fc
        if np.all(np.abs(b - a) <= tolerance) or np.all(fc == 0):
            break
    return np.exp(b)


def margins(loop: JointLoop, gains: JointGains, inertia_kgm2: float) -> Margins:
    """The crossovers and margins of the loop at one inertia (module docstring)."""
    T = loop.period_s
    blocks = _blocks(loop, float(inertia_kgm2))
    w = blocks.w

    def L(omega):
        return loop_gain(loop, gains, inertia_kgm2, np.exp(1j * np.asarray(omega) * T))

    values = loop_gain(loop, gains, inertia_kgm2, np.exp(1j * w * T),
                       responses=(blocks.G, blocks.E))
    log_mag = np.log(np.abs(values))
    cross = np.nonzero(np.sign(log_mag[:-1]) != np.sign(log_mag[1:]))[0]
    crossovers = _refine(lambda x: np.log(np.abs(L(x))), w[cross], w[cross + 1]) \
        if cross.size else np.array([])
    # phase crossings: Im L changes sign where Re L < 0 (arg L = 180 deg)
    im = values.imag
    pc = np.nonzero((np.sign(im[:-1]) != np.sign(im[1:])) &
                    ((values.real[:-1] < 0) | (values.real[1:] < 0)))[0]
    phase_cross = _refine(lambda x: L(x).imag, w[pc], w[pc + 1]) if pc.size else np.array([])
    at = L(phase_cross) if phase_cross.size else np.array([])
    gm_values = [-20.0 * math.log10(abs(v)) for v in at if v.real < 0 and abs(v) < 1]
    end = values[-1]  # at Nyquist L is real
    if end.real < 0 and abs(end) < 1:
        gm_values.append(-20.0 * math.log10(abs(end)))
    if crossovers.size:
        at_c = L(crossovers)
        pm = np.degrees(np.angle(-at_c))  # 180 deg + arg L, in (-180, 180]
        worst = int(np.argmin(pm))
        wc, phase_margin = float(crossovers[worst]), float(pm[worst])
    else:
        wc, phase_margin = math.nan, math.inf
    stable = bool(np.all(np.abs(poles(loop, gains, inertia_kgm2)) < 1.0 - 1e-12))
    return Margins(wc, phase_margin, min(gm_values) if gm_values else math.inf, stable,
                   tuple(float(x) for x in crossovers))


def worst_margins(loop: JointLoop, gains: JointGains) -> Margins:
    """The smallest phase and gain margins over the joint's inertia range (each at its own
    worst inertia; the crossover is the worst phase margin's), stable if it is everywhere."""
    found = [margins(loop, gains, m) for m in loop.inertias()]
    by_pm = min(found, key=lambda x: x.phase_margin_deg)
    return Margins(by_pm.crossover_rad_s, by_pm.phase_margin_deg,
                   min(x.gain_margin_db for x in found), all(x.stable for x in found),
                   by_pm.crossovers_rad_s)


# ------------------------------------------------------------------------------ design
@dataclass(frozen=True)
class JointDesign:
    """One joint's design: the gains, the bandwidth w (rad/s) and the loop's margins with
    the adaptation at its bound (``margins``) and without it (``pd_margins``)."""

    gains: JointGains
    bandwidth_rad_s: float
    margins: Margins
    pd_margins: Margins
    adaptation_bound: float  # N m/rad, g_max (nan: not computed)


def family_gains(kind: str, bandwidth_rad_s: float, damping_ratio: float,
                 reference_inertia_kgm2: float) -> JointGains:
    """The gains of bandwidth w and damping ratio zeta (module docstring)."""
    w, zeta = bandwidth_rad_s, damping_ratio
    if kind == "ctc":
        return JointGains("ctc", Kp=w * w, Kv=2.0 * zeta * w)
    root = math.sqrt(max(zeta * zeta - 1.0, 0.0))
    return JointGains("sliding", K=reference_inertia_kgm2 * w * (zeta + root),
                      Lambda=w * (zeta - root))


def _largest(feasible: Callable[[float], bool], low: float, high: float,
             step: float = 2.0, tolerance: float = 1e-6) -> float:
    """The largest x in [low, high] such that x and every x / step^k >= low are feasible
    (a search up from ``low`` by factors ``step``), refined by bisection to ``tolerance``
    (relative); 0 if ``low`` is not feasible."""
    if not feasible(low):
        return 0.0
    x = low
    while True:
        nxt = min(x * step, high)
        if not feasible(nxt):
            break
        if nxt >= high:
            return float(high)
        x = nxt
    lo, hi = x, nxt
    while hi / lo - 1.0 > tolerance:
        mid = math.sqrt(lo * hi)
        if feasible(mid):
            lo = mid
        else:
            hi = mid
    return lo


def design_joint(loop: JointLoop, kind: str, *, phase_margin_deg: float,
                 gain_margin_db: float = 0.0, damping_ratio: float = 1.0,
                 adaptation: float = 0.0, adaptation_share: float = 0.0,
                 network: tuple[float, float] = (0.0, 0.0)) -> JointDesign:
    """The highest bandwidth whose gains keep ``phase_margin_deg`` (plus
    ``adaptation_share`` of it, left for the adaptation) and ``gain_margin_db`` over the
    joint's inertia range; then the adaptation's bound g_max (with ``adaptation_share > 0``).

    ``kind``: "ctc" or "sliding"; ``adaptation`` (N m/rad) the scenario's integral gain, kept
    in the returned gains if within g_max, else g_max; ``network``: a network's slopes
    (``JointGains.slope_e``, ``slope_v``). One-line ``ValueError`` if no bandwidth meets the
    margins (too much delay, or a margin above what the loop can give)."""
    if kind == "sliding" and damping_ratio < 1.0:
        raise ValueError(f"damping_ratio = {damping_ratio:g}: the sliding controllers' pair is "
                         "real (Lambda and K/m), expected >= 1")
    pd_target = phase_margin_deg * (1.0 + adaptation_share)
    nyquist = math.pi / loop.period_s
    m_ref = loop.mean_inertia_kgm2

    def gains_at(w, g=0.0):
        base = family_gains(kind, w, damping_ratio, m_ref)
        return replace(base, adaptation=g, slope_e=network[0], slope_v=network[1])

    def pd_ok(w):
        return worst_margins(loop, gains_at(w)).meets(pd_target, gain_margin_db)

    w = _largest(pd_ok, 1e-3 * nyquist, nyquist)
    if w == 0.0:
        raise ValueError(
            f"joint {loop.joint}: no bandwidth keeps a phase margin of {pd_target:.3g} deg and "
            f"a gain margin of {gain_margin_db:g} dB in this loop (T = {loop.period_s:g} s, "
            f"{loop.delay_samples} samples of delay): ask for less"
        )
    pd = gains_at(w)
    pd_margins = worst_margins(loop, pd)
    bound = math.nan
    final = pd
    if kind == "sliding" and adaptation_share > 0:
        bound = adaptation_bound(loop, pd, phase_margin_deg, gain_margin_db)
        final = replace(pd, adaptation=min(adaptation, bound))
    return JointDesign(final, w, worst_margins(loop, final), pd_margins, bound)


def adaptation_bound(loop: JointLoop, gains: JointGains, phase_margin_deg: float,
                     gain_margin_db: float = 0.0) -> float:
    """g_max (N m/rad): the largest adaptation gain with which every smaller one keeps the
    margins over the inertia range (0 if the gains alone do not)."""
    def ok(g):
        return worst_margins(loop, replace(gains, adaptation=g)).meets(phase_margin_deg,
                                                                        gain_margin_db)

    if not ok(0.0):
        return 0.0
    scale = gains.K * gains.Lambda if gains.kind == "sliding" else 1.0
    return _largest(ok, 1e-6 * scale, 1e6 * scale, step=4.0)


# ------------------------------------------------------------------- a scenario's loops
@dataclass(frozen=True)
class PathSamples:
    """The desired joint motion along the path (N, Na each) and the start at rest."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    q_start: np.ndarray


def path_samples(nominal, path, duration_s: float, initial_point, count: int = 101
                 ) -> PathSamples:
    """``count`` samples of the desired motion over [0, duration_s] (the nominal model's
    exact inverse kinematics) and the start point's joint angles."""
    motion = [nominal.kinematics.joint_motion(*path.evaluate(t))
              for t in np.linspace(0.0, duration_s, count)]
    q, v, a = (np.array([m[k] for m in motion]) for k in range(3))
    return PathSamples(q, v, a, np.asarray(nominal.inverse_kinematics(initial_point)))


def estimator_for(scenario, joint: int, num_active: int) -> Callable[[float], Estimator]:
    """The scenario's estimator of joint ``joint`` (its sensors' velocity source and filter)
    as a function of the inertia. The place to add a model-based observer's."""
    T = scenario.controller.sample_period_s
    f = float(scenario.sensors.per_joint("velocity_filter_hz", num_active)[joint])
    made = (difference_estimator(T, f) if scenario.sensors.velocity == "difference"
            else sensor_estimator(T, f))
    return lambda inertia_kgm2: made


def joint_loops(scenario, nominal, samples: PathSamples, *, estimator=None) -> list[JointLoop]:
    """Each active joint's loop (not its controller) in ``scenario``, a sampled one
    (``controller.sample_period_s > 0``), with the ``nominal`` model's inertia over
    ``samples``. ``estimator(scenario, joint, Na)`` replaces :func:`estimator_for`."""
    s = scenario
    T = s.controller.sample_period_s
    if not T > 0:
        raise ValueError(
            f"controller.sample_period_s = {T!r}: the loop model needs a sampled controller "
            "(> 0 s, e.g. --profile hardware)")
    na = nominal.num_active
    dynamics = nominal.dynamics
    Ma = np.array([dynamics.mass_matrix(q) for q in [samples.q_start, *samples.q]])
    diagonal = np.diagonal(Ma, axis1=1, axis2=2)
    free = 1.0 / np.diagonal(np.linalg.inv(Ma), axis1=1, axis2=2)
    current = s.actuators.bandwidths(na)
    make = estimator or estimator_for
    return [
        JointLoop(
            joint=nominal.active_joints[j], period_s=T, delay_samples=s.sensors.delay_samples,
            inertia_kgm2=(float(free[:, j].min()), float(diagonal[:, j].max())),
            mean_inertia_kgm2=float(diagonal[:, j].mean()),
            viscous_Nms=s.plant.friction.viscous_Nms, current_loop_hz=float(current[j]),
            estimator=make(s, j, na),
        )
        for j in range(na)
    ]


def slotine_li_gains(controller, samples: PathSamples) -> np.ndarray:
    """Per joint the largest ``(Y Gamma Y^T)_jj`` (N m/rad) along the path of a
    :class:`~drake_rbfn.systems.slotine_li.SlotineLiController` (its regressor and Gamma)."""
    gamma = np.asarray(controller.gamma, dtype=float)
    worst = np.zeros(samples.q.shape[1])
    for q, v, a in zip(samples.q, samples.v, samples.a, strict=True):
        Y = np.asarray(controller.regressor(q, v, v, a))
        worst = np.maximum(worst, (Y * Y) @ gamma)
    return worst


@dataclass(frozen=True)
class NetworkGains:
    """The RBFN bank's linearised terms per joint (N m/rad; the slopes N m/rad, N m s/rad)."""

    weights: np.ndarray  # G_W |Psi|^2
    centres: np.ndarray  # G_c ||W||^2 max |dR/dc|^2 with ||W|| <= weight_bound (0: not adapting)
    sigmas: np.ndarray  # G_s ||W||^2 max (dR/ds)^2
    slope_e: np.ndarray
    slope_v: np.ndarray
    bounded: bool  # whether the centres' and widths' terms are bounded (a finite weight_bound)

    @property
    def total(self) -> np.ndarray:
        return self.weights + self.centres + self.sigmas


def network_gains(config, tune_centres_and_sigmas: bool, samples: PathSamples) -> NetworkGains:
    """The bank's adaptation gains and output slopes along the path, at its initial
    centres, widths and weights (module docstring)."""
    na = samples.q.shape[1]
    zero = np.zeros_like(samples.q)
    signals = {"e": zero, "edot": zero, "q": samples.q, "v": samples.v, "q_d": samples.q,
               "v_d": samples.v, "a_d": samples.a}
    x = network_inputs(config, signals)  # (N, Na, d)
    c = np.broadcast_to(config.initial_centres_array(), (na, config.num_units, config.input_dim))
    sigma = np.full((na, config.num_units), float(config.initial_sigma))
    R, dR_dc, dR_ds = activation_gradients(x, c, sigma)
    full = tune_centres_and_sigmas and config.law == "gradient"
    psi = taylor_regressor(x, c, sigma) if full else R
    squares = np.sum(psi * psi, axis=-1) + (1.0 if config.bias_unit else 0.0)  # (N, Na)
    weights = np.asarray(config.learning_rate_weights, dtype=float) * squares.max(axis=0)
    centres = np.zeros(na)
    sigmas = np.zeros(na)
    bounded = True
    if full:
        bounded = math.isfinite(config.weight_bound)
        if bounded:
            B2 = config.weight_bound ** 2
            dc2 = np.sum(dR_dc * dR_dc, axis=-1).max(axis=(0, 2))
            ds2 = (dR_ds * dR_ds).max(axis=(0, 2))
            centres = np.asarray(config.learning_rate_centres, dtype=float) * B2 * dc2
            sigmas = np.asarray(config.learning_rate_sigmas, dtype=float) * B2 * ds2
    # the output's slope in the errors at the initial weights: dy/dx_k = -sum_j w dR_j/dc_jk
    w0 = float(config.initial_weight)
    slope = -w0 * np.sum(dR_dc, axis=-2)  # (N, Na, d)
    slope_e, slope_v = np.zeros(na), np.zeros(na)
    for k, entry in enumerate(config.inputs):
        per = slope[..., k] / entry.scale
        worst = per[np.argmax(np.abs(per), axis=0), np.arange(na)]
        if entry.signal in ("e", "q"):
            slope_e += worst
        elif entry.signal in ("edot", "v"):
            slope_v += worst
    return NetworkGains(weights, centres, sigmas, slope_e, slope_v, bounded)


def controller_gains(scenario, samples: PathSamples, *, adaptive=None) -> list[JointGains]:
    """Each joint's :class:`JointGains` of ``scenario``'s controller (its explicit gains;
    design off). ``adaptive``: the built ``SlotineLiController`` (its regressor and Gamma)
    for kind slotine_li; the RBFN bank's terms come from the config."""
    c = scenario.controller
    na = samples.q.shape[1]
    if c.kind == "ctc":
        return [JointGains("ctc", Kp=c.Kp[j], Kv=c.Kv[j]) for j in range(na)]
    g = np.zeros(na)
    slope_e, slope_v = np.zeros(na), np.zeros(na)
    robust = 0.0
    if c.kind == "slotine_li":
        if adaptive is None:
            raise ValueError("controller_gains: kind slotine_li needs its SlotineLiController")
        g = slotine_li_gains(adaptive, samples)
    else:
        n = network_gains(c.rbfn, c.kind == "rbfn_full", samples)
        g, slope_e, slope_v = n.total, n.slope_e, n.slope_v
        robust = c.rbfn.robust_gain / c.rbfn.robust_width
    return [JointGains("sliding", K=c.K[j] + robust, Lambda=c.Lambda[j], adaptation=float(g[j]),
                       slope_e=float(slope_e[j]), slope_v=float(slope_v[j]))
            for j in range(na)]


@dataclass
class LoopReport:
    """A scenario's loops: per joint the scenario's gains and margins, and (``design``) the
    designed ones, with the designed scenario."""

    scenario_name: str
    loops: list[JointLoop]
    gains: list[JointGains]
    margins: list[Margins]
    designs: list[JointDesign] = field(default_factory=list)
    designed: object | None = None  # the designed Scenario (design off, gains explicit)
    notes: list[str] = field(default_factory=list)

    def low_margin_warning(self, threshold_deg: float = LOW_MARGIN_DEG) -> str | None:
        """One line naming the joints whose loops keep less than ``threshold_deg``."""
        low = [(lp, m) for lp, m in zip(self.loops, self.margins, strict=True)
               if not m.phase_margin_deg >= threshold_deg or not m.stable]
        if not low:
            return None
        parts = [(f"{lp.joint} {m.phase_margin_deg:+.1f} deg at {m.crossover_rad_s:.0f} rad/s"
                  if not math.isnan(m.crossover_rad_s) else f"{lp.joint} no crossover")
                 + ("" if m.stable else " (unstable)") for lp, m in low]
        return (f"{self.scenario_name}: the gains leave less than {threshold_deg:g} deg of "
                f"phase margin in this sampled loop: {', '.join(parts)} (drake-rbfn design "
                "designs gains for a stated margin; docs/hardware.md#designed-for-the-loop)")

    def as_dict(self) -> dict:
        """The margins per joint, for a run's metrics JSON."""
        return {
            "joints": [lp.joint for lp in self.loops],
            **{key: [m.as_dict()[key] for m in self.margins]
               for key in ("crossover_rad_s", "phase_margin_deg", "gain_margin_db", "stable")},
            "warning": self.low_margin_warning(),
        }


def loop_report(scenario, nominal, samples: PathSamples, *, adaptive=None) -> LoopReport:
    """The margins of ``scenario``'s own gains (design resolved) in its sampled loop.
    ``adaptive``: its built SlotineLiController (kind slotine_li; made here if None)."""
    loops = joint_loops(scenario, nominal, samples)
    c = scenario.controller
    if c.kind == "slotine_li" and adaptive is None:
        adaptive = SlotineLiController(c.slotine_li, nominal, sample_period_s=c.sample_period_s)
    gains = controller_gains(scenario, samples, adaptive=adaptive)
    return LoopReport(scenario.name or "scenario", loops, gains,
                      [worst_margins(lp, g) for lp, g in zip(loops, gains, strict=True)])


def warn_if_low(report: LoopReport | None) -> None:
    """A :class:`LoopMarginWarning` (one line) when a joint keeps less than
    :data:`LOW_MARGIN_DEG`."""
    line = report.low_margin_warning() if report is not None else None
    if line:
        warnings.warn(line, LoopMarginWarning, stacklevel=3)


def design(scenario, nominal, samples: PathSamples, *, phase_margin_deg: float | None = None,
           gain_margin_db: float | None = None, adaptive=None) -> LoopReport:
    """Design ``scenario``'s gains for its loop: its ``controller.design`` targets (or the
    given ones), every joint, and the adaptation's rates bounded (``design.adaptation``).

    The report holds the scenario's own gains' margins beside the designed ones, and
    ``designed``, a copy of the scenario with the designed gains (design off; so it runs as
    designed). ``adaptive``: the built SlotineLiController of a slotine_li scenario."""
    from .scenario import scenario_from_yaml, scenario_to_yaml

    report = loop_report(scenario, nominal, samples, adaptive=adaptive)
    s = scenario_from_yaml(scenario_to_yaml(scenario), validate=False)
    d, c = s.controller.design, s.controller
    pm = d.phase_margin_deg if phase_margin_deg is None else phase_margin_deg
    gm = d.gain_margin_db if gain_margin_db is None else gain_margin_db
    if not (0 < pm < 90):
        raise ValueError(f"phase margin = {pm!r} deg: expected a value in (0, 90)")
    kind = "ctc" if c.kind == "ctc" else "sliding"
    share = d.adaptation_share if d.adaptation and kind == "sliding" else 0.0
    designs = []
    for lp, g in zip(report.loops, report.gains, strict=True):
        designs.append(design_joint(
            lp, kind, phase_margin_deg=pm, gain_margin_db=gm, damping_ratio=d.damping_ratio,
            adaptation=g.adaptation, adaptation_share=share, network=(g.slope_e, g.slope_v)))
    robust = c.rbfn.robust_gain / c.rbfn.robust_width if c.kind in (
        "rbfn_weights", "rbfn_full") else 0.0
    if kind == "ctc":
        c.Kp = [x.gains.Kp for x in designs]
        c.Kv = [x.gains.Kv for x in designs]
    else:
        for lp, x in zip(report.loops, designs, strict=True):
            if x.gains.K <= robust:
                raise ValueError(
                    f"joint {lp.joint}: the designed K = {x.gains.K:.3g} N m s/rad is below the "
                    f"network's robust term's slope robust_gain / robust_width = {robust:.3g}: "
                    "lower controller.rbfn.robust_gain")
        c.K = [x.gains.K - robust for x in designs]
        c.Lambda = [x.gains.Lambda for x in designs]
        if share > 0:  # the rates scaled to the bounds, and the margins with them
            factors, note = _bound_rates(s, report.gains, designs)
            report.notes.append(note)
            for k, (lp, g, f) in enumerate(zip(report.loops, report.gains, factors,
                                               strict=True)):
                gains = replace(designs[k].gains, adaptation=g.adaptation * f)
                designs[k] = replace(designs[k], gains=gains, margins=worst_margins(lp, gains))
    d.phase_margin_deg = 0.0
    d.bandwidth_rad_s = 0.0
    report.designs = designs
    report.designed = s
    if c.kind == "rbfn_full" and c.rbfn.law == "gradient" and not math.isfinite(
            c.rbfn.weight_bound):
        report.notes.append(
            "the centres' and widths' rates are not bounded: their term grows with the weights "
            "and controller.rbfn.weight_bound is inf")
    return report


def _bound_rates(s, gains: Sequence[JointGains], designs: Sequence[JointDesign]
                 ) -> tuple[np.ndarray, str]:
    """Scale the scenario's adaptation rates down to each joint's bound, in place:
    ``(the factor each joint's adaptation gain got, a note)``."""
    c = s.controller
    factor = np.array([min(1.0, x.adaptation_bound / g.adaptation) if g.adaptation > 0 else 1.0
                       for g, x in zip(gains, designs, strict=True)])
    if np.all(factor >= 1.0):
        return factor, "the adaptation rates are within their bounds: kept"
    if c.kind == "slotine_li":
        f = float(factor.min())  # one Gamma for every joint
        sl = c.slotine_li
        if len(sl.learning_rates):
            sl.learning_rates = [f * x for x in sl.learning_rates]
        else:
            sl.learning_rate_per_J *= f
        return np.full(factor.size, f), (f"Slotine-Li's rates scaled by {f:.3g} to the "
                                         "adaptation's bound")
    r = c.rbfn
    for name in ("learning_rate_weights", "learning_rate_centres", "learning_rate_sigmas"):
        setattr(r, name, [f * x for f, x in zip(factor, getattr(r, name), strict=True)])
    return factor, ("the network's rates scaled by " + ", ".join(f"{f:.3g}" for f in factor)
                    + " (per joint) to the adaptation's bound")


def report_lines(report: LoopReport) -> list[str]:
    """The ``drake-rbfn design`` table: per joint the scenario's gains and the designed ones,
    with crossover, phase and gain margins."""
    lp0 = report.loops[0]
    lines = [f"{report.scenario_name}: T = {1e3 * lp0.period_s:g} ms, {lp0.delay_samples} "
             f"sample(s) of delay, Fv = {lp0.viscous_Nms:g} N m s/rad; margins the worst over "
             "each joint's inertia range"]
    head = (f"{'joint':<8} {'inertia [kg m^2]':<17} {'':<9} {'gains':<40} {'g [N m/rad]':>11} "
            f"{'wc [rad/s]':>10} {'PM [deg]':>9} {'GM [dB]':>8}")
    lines += [head, "-" * len(head)]

    def row(label, gains, m):
        if math.isnan(m.crossover_rad_s):  # |L| > 1 (or < 1) up to Nyquist
            wc, pm = "none", "-" + ("" if m.stable else "!")
        else:
            wc, pm = f"{m.crossover_rad_s:.0f}", f"{m.phase_margin_deg:+.1f}" + (
                "" if m.stable else "!")
        return (f"{label:<9} {gains.label():<40} {gains.adaptation:>11.3g} "
                f"{wc:>10} {pm:>9} {m.gain_margin_db:>8.1f}")

    for k, (lp, g, m) in enumerate(zip(report.loops, report.gains, report.margins, strict=True)):
        inertia = f"{lp.inertia_kgm2[0]:.4g}-{lp.inertia_kgm2[1]:.4g}"
        lines.append(f"{lp.joint:<8} {inertia:<17} " + row("scenario", g, m))
        if report.designs:
            x = report.designs[k]
            lines.append(f"{'':<8} {'':<17} " + row("designed", x.gains, x.margins))
            if x.gains.adaptation > 0 or not math.isnan(x.adaptation_bound):
                lines.append(
                    f"{'':<8} {'':<17} {'':<9} bandwidth {x.bandwidth_rad_s:.4g} rad/s; "
                    f"without adaptation PM {x.pd_margins.phase_margin_deg:+.1f} deg; "
                    f"adaptation bound g_max {x.adaptation_bound:.3g} N m/rad")
            else:
                lines.append(f"{'':<8} {'':<17} {'':<9} bandwidth {x.bandwidth_rad_s:.4g} rad/s")
    everything = [*report.margins, *(x.margins for x in report.designs)]
    if not all(m.stable for m in everything):
        lines.append("!: the linear closed loop is unstable")
    lines += report.notes
    return lines
