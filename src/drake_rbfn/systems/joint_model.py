"""The joint model of the estimators: accelerations from torques, and one sampled step.

The observer (:class:`~drake_rbfn.systems.joint_observer.JointStateObserver`) and the delay
predictor (:class:`~drake_rbfn.systems.delay_predictor.DelayPredictor`) step the same model:
per active joint, a double integrator driven by the model's acceleration and a lumped
disturbance acceleration ``a`` (held between samples),

    qdd = f(q, v, tau) + a,
    q+ = q + T v + T^2/2 qdd,    v+ = v + T qdd,    a+ = a,

with ``f`` and ``tau`` held over the period: the exact zero-order-hold discretisation of a
double integrator whose acceleration is constant over the period (exact for the linear
model, first order in T for the nonlinear one, where ``f`` moves with the state).

Two models give ``f``:

* :class:`MechanismAcceleration`: the nominal model's closed-chain dynamics, the model the
  controllers use (:class:`~drake_rbfn.systems.nominal_dynamics.NominalDynamics`),
  ``f = Ma^(q)^-1 (tau - Ca^(q, v) v - Ga^(q))``, through the mechanism's closed form where
  it has one, else its compiled model, else MultibodyPlant;
* :class:`LinearAcceleration`: ``f = M^-1 (tau - g)`` with a constant M and g (the nominal
  model linearised at rest at a configuration, or a known linear test plant).

A model's ``new_workspace()`` is scratch for one system Context (a plant context, the
compiled chain's state); the systems keep one per Context in a cache entry.
"""

from __future__ import annotations

import numpy as np


class MechanismAcceleration:
    """``f(q, v, tau) = Ma^-1 (tau - Ca v - Ga)`` of a Mechanism (its model parameters).

    The closed form (the five-bar's: Ma from its ``inverse_dynamics`` at unit accelerations,
    gravity zero) where the mechanism has one for its parameters; the compiled kernel
    (``Ma`` and ``Ca v + Ga``, two calls) where it models the tree; else MultibodyPlant
    (:meth:`~drake_rbfn.mechanisms.dynamics.ActiveJointDynamics.terms`, one call).
    """

    def __init__(self, mechanism):
        self.num_active = mechanism.num_active
        self._dynamics = mechanism.dynamics
        self._closed = mechanism.closed_form_dynamics()
        self._compiled = self._closed is None and self._dynamics.compiled is not None
        self._eye = np.eye(self.num_active)
        self._zero = np.zeros(self.num_active)

    def new_workspace(self):
        return self._dynamics.new_workspace()

    def acceleration(self, q, v, tau, ws) -> np.ndarray:
        q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        if self._closed is not None:
            closed, zero = self._closed, self._zero
            h = closed.inverse_dynamics(q, v, zero, v)  # Ca v (Ga = 0)
            Ma = np.column_stack([closed.inverse_dynamics(q, v, e, zero) for e in self._eye])
        elif self._compiled:
            compiled = self._dynamics.compiled
            h = self._dynamics.compiled_inverse_dynamics(q, v, self._zero, v, ws=ws)
            Ma = compiled.mass_matrix(q, ws.raw_parameters, self._dynamics.compiled_chain_state(ws))
        else:
            t = self._dynamics.terms(q, v, ws=ws)
            h, Ma = t["Ca_v"] + t["Ga"], t["Ma"]
        return np.linalg.solve(Ma, np.asarray(tau, dtype=float) - h)

    def holding_torque(self, q, ws) -> np.ndarray:
        """``Ga(q)``, N m: the torque that holds the mechanism at rest at ``q``."""
        zero = self._zero
        if self._closed is not None:
            return self._closed.inverse_dynamics(q, zero, zero, zero)
        if self._compiled:
            return self._dynamics.compiled_inverse_dynamics(q, zero, zero, zero, ws=ws)
        return self._dynamics.inverse_dynamics(q, zero, zero, zero, ws=ws)


class LinearAcceleration:
    """``f(q, v, tau) = M^-1 (tau - g)``: constant inertia ``M`` (Na x Na, kg m^2) and
    torque offset ``g`` (Na, N m; default zero)."""

    def __init__(self, mass_matrix, offset_Nm=None):
        M = np.atleast_2d(np.asarray(mass_matrix, dtype=float))
        if M.shape[0] != M.shape[1] or not np.all(np.isfinite(M)):
            raise ValueError(f"LinearAcceleration mass_matrix = {M.tolist()!r}: expected a "
                             "finite square matrix")
        self.num_active = M.shape[0]
        self._M_inv = np.linalg.inv(M)
        self._g = np.zeros(self.num_active) if offset_Nm is None else np.asarray(
            offset_Nm, dtype=float)

    def new_workspace(self):
        return None

    def acceleration(self, q, v, tau, ws) -> np.ndarray:
        return self._M_inv @ (np.asarray(tau, dtype=float) - self._g)

    def holding_torque(self, q, ws) -> np.ndarray:
        return self._g.copy()


def model_step(model, ws, q, v, a, tau, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(q+, v+)``: one period of the model (module docstring) from ``(q, v)`` with the
    disturbance acceleration ``a`` and the torque ``tau`` held."""
    qdd = model.acceleration(q, v, tau, ws) + a
    return q + period_s * v + (0.5 * period_s * period_s) * qdd, v + period_s * qdd
