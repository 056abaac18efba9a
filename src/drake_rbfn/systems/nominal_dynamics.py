"""NominalDynamics: the model-based torque of both controllers, with the nominal model."""

from __future__ import annotations

from pydrake.systems.framework import BasicVector, LeafSystem

from .model_workspace import declare_closed_form_dynamics, declare_dynamics_workspace


class NominalDynamics(LeafSystem):
    """``tau = Ma^(q) vdot_ref + Ca^(q, v) v_ref + Ga^(q)`` with the nominal model.

    One block serves both controllers: the proposed one (eq 16) feeds it the sliding reference
    (v_ref = v_r, vdot_ref = vdot_r), the computed-torque one (eq 57) feeds it v_ref = v and
    vdot_ref = vdot_d + Kv Edot + Kp E. Ma^, Ca^, Ga^ come from the general active-joint dynamics
    of the nominal model (the mechanism's URDF with its COM distances scaled,
    :func:`~drake_rbfn.mechanisms.mechanism.load_mechanism`), through MultibodyPlant; Ga^ is
    the gravity term (zero for a planar mechanism moving in the horizontal plane).

    The nominal model's inertial parameters are a numeric parameter of this system
    (``inertial``, :func:`~drake_rbfn.mechanisms.urdf.inertial_parameters` layout, default the
    nominal model's), and each Context has its own plant context in a cache entry, so
    contexts never share model state.

    Fast paths: a mechanism with a closed form of its dynamics (the five-bar's,
    :meth:`~drake_rbfn.mechanisms.mechanism.Mechanism.closed_form_dynamics`) is evaluated
    through it, in a cache entry per Context built from the ``inertial`` parameter; where the
    closed form does not reproduce the general dynamics for those parameters, the block uses
    the general path. Any other mechanism whose tree the compiled kernel models
    (:mod:`~drake_rbfn.mechanisms.compiled`: revolute, prismatic, universal joints and
    welds) is evaluated by it, one call a step, with the Context's parameters and a
    closed-chain state of its own; the general path through MultibodyPlant otherwise.

    .. pydrake_system::

        name: NominalDynamics
        input_ports:
        - q
        - v
        - v_ref
        - vdot_ref
        output_ports:
        - tau

    Ports:
        q (Na): rad, active joint angles.
        v (Na): rad/s, active joint velocities.
        v_ref (Na): rad/s, reference velocity multiplying Ca^.
        vdot_ref (Na): rad/s^2, reference acceleration multiplying Ma^.
        tau (Na): N m, model torque.
    """

    def __init__(self, nominal):
        super().__init__()
        self._dynamics = nominal.dynamics
        self.inertial_parameter_index, self._workspace = declare_dynamics_workspace(
            self, nominal.dynamics
        )
        self._closed_form = declare_closed_form_dynamics(
            self, nominal, self.inertial_parameter_index
        )
        # no closed form: the compiled model where the kernel models the tree
        self._compiled = (nominal.closed_form is None
                          and nominal.dynamics.compiled is not None)
        na = nominal.dynamics.num_active
        self._q = self.DeclareVectorInputPort("q", na)
        self._v = self.DeclareVectorInputPort("v", na)
        self._v_ref = self.DeclareVectorInputPort("v_ref", na)
        self._vdot_ref = self.DeclareVectorInputPort("vdot_ref", na)
        self.DeclareVectorOutputPort(
            "tau",
            BasicVector(na),
            self._calc_tau,
            prerequisites_of_calc={
                p.ticket() for p in (self._q, self._v, self._v_ref, self._vdot_ref)
            }
            | {self.numeric_parameter_ticket(self.inertial_parameter_index)},
        )

    def uses_closed_form(self, context) -> bool:
        """Whether ``context``'s model is evaluated in closed form (else through the plant)."""
        return self._closed_form(context) is not None

    def _calc_tau(self, context, output):
        args = (
            self._q.Eval(context),
            self._v.Eval(context),
            self._vdot_ref.Eval(context),
            self._v_ref.Eval(context),
        )
        closed = self._closed_form(context)
        if closed is not None:
            tau = closed.inverse_dynamics(*args)
        elif self._compiled:
            tau = self._dynamics.compiled_inverse_dynamics(*args, ws=self._workspace(context))
        else:
            tau = self._dynamics.inverse_dynamics(*args, ws=self._workspace(context))
        output.SetFromVector(tau)
