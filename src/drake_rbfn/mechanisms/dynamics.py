"""Dynamics of a closed-chain mechanism in its active joints, computed from MultibodyPlant.

Paper section 2, done generally. The mechanism is cut into an open chain with coordinates
``q_O`` (the plant's generalized positions; here revolute joints, so ``v_O = qdot_O``), split into
active (actuated) joints ``q_a`` and passive joints ``q_p``. Each loop closure is
``H(q_O) = p_P(q_O) - p_Q(q_O) = 0`` (the two points of a ball constraint). Then

* ``Psi = dq_O/dq_a``: identity rows at the active joints, ``J = -(dH/dq_p)^+ dH/dq_a`` at the
  passive ones (least squares, so spatial mechanisms with redundant rows work too);
* ``Ma = Psi^T M_O Psi``;
* ``Ca(q, v) w = Psi^T M_O Psidot(v) w + Psi^T C_O(q, Psi v) Psi w``, where ``C_O(q, v) w`` is the
  Christoffel-form Coriolis matrix of the open chain applied to ``w``. Its bilinear form is
  symmetric, so it follows from Drake's quadratic bias term by polarisation,
  ``C_O(v) w = (b(v + w) - b(v - w)) / 4``; likewise ``Hdot_q(v) u`` from the bias acceleration
  of the constraint points. ``Ma_dot - 2 Ca`` is then skew-symmetric, as the Slotine-Li reference
  velocity of the controller needs;
* ``Ga = -Psi^T tau_g`` (Drake's gravity generalized force is on the right-hand side).

The passive coordinates for given active ones come from a closed-form (or numerical) forward
kinematics supplied by the caller (``passive_positions``).

Every evaluation works in a :class:`DynamicsWorkspace`: a plant context (positions, velocities
and the model's parameters) plus the position-dependent terms cached at its last configuration.
The object keeps a default one for direct calls; a LeafSystem keeps one per system Context
(:func:`drake_rbfn.systems.model_workspace.declare_dynamics_workspace`: a cache entry, with the
model's inertial parameters as a numeric parameter of the system), so two contexts, two
simulators or Monte Carlo runs never share mutable model state.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, JointIndex

from .urdf import (
    LoopClosure,
    inertial_parameters,
    raw_inertial_parameters,
    set_inertial_parameters,
)

VISCOUS_DAMPING_JOINT_TYPES = frozenset(
    {"revolute", "prismatic", "screw", "universal", "ball_rpy", "planar", "rpy_floating"}
)
"""Joint types (``Joint.type_name()``) whose Drake damping is ``-d * v`` in the joint's own
generalized velocities, ``d`` its ``default_damping_vector()`` (Drake's documentation of each
type's ``DoAddInDamping``):

* revolute (URDF ``revolute`` and ``continuous``) and screw: ``tau = -d thetadot``;
* prismatic: ``f = -d xdot``;
* universal: ``tau = -d [thetadot_1, thetadot_2]``;
* ball_rpy (``<drake:joint type="ball">``): ``tau = -d w_FM``, its velocities being the
  angular velocity w_FM in the parent frame (not the rpy rates);
* planar: ``f = -d_t [vx, vy]``, ``tau = -d_r wz`` (damping vector ``[d_t, d_t, d_r]``);
* rpy_floating (built in code; a URDF's free body gets a quaternion joint):
  ``tau = -d_r w_FM``, ``f = -d_t v_FM``, its velocities being ``[w_FM; v_FM]``.

Drake's SAP plant damps every joint by the same diagonal ``-diag(d) v``, implicitly in its
step. A weld has no velocity; a free body's quaternion joint has ``num_positions !=
num_velocities`` and is refused by :class:`ActiveJointDynamics` anyway.
"""


def viscous_joint_damping(plant: MultibodyPlant) -> np.ndarray:
    """The joint damping ``d`` per generalized velocity (N m s/rad; N s/m on translations):
    the plant's damping force is ``-d * v``.

    Every velocity of every joint (``default_damping_vector()``). Raises a one-line
    ``ValueError`` naming a damped joint whose type is not one of
    :data:`VISCOUS_DAMPING_JOINT_TYPES` (its damping law is not known to be ``-d * v``).
    """
    d = np.zeros(plant.num_velocities())
    for k in range(plant.num_joints()):
        joint = plant.get_joint(JointIndex(k))
        damping = np.asarray(joint.default_damping_vector(), dtype=float)
        if not damping.any():
            continue
        if joint.type_name() not in VISCOUS_DAMPING_JOINT_TYPES:
            raise ValueError(
                f"joint {joint.name()!r} of type {joint.type_name()} has damping "
                f"{damping.tolist()}: expected no damping on this type (damping is modelled on "
                f"{', '.join(sorted(VISCOUS_DAMPING_JOINT_TYPES))} joints)"
            )
        start = joint.velocity_start()
        d[start : start + joint.num_velocities()] = damping
    return d


class DynamicsWorkspace:
    """A plant context and the terms cached at its last closed-chain configuration.

    ``context`` holds the model's parameters; positions and velocities are scratch, set by each
    evaluation.
    """

    def __init__(self, context, raw_parameters: np.ndarray):
        self.context = context
        self.config: _Configuration | None = None
        # terms of the workspace's user at its last state (e.g. a regressor's), keyed by it
        self.memo: dict = {}
        # the same parameters for the compiled model: pi = (m, m p, m G) per body (nb x 10)
        self.raw_parameters = raw_parameters
        # where the compiled model's closed chain was last (its ChainState), made on first use
        self.chain_state = None


class ActiveJointDynamics:
    """Ma, Ca, Ga of a closed chain in its active joints, from an open-chain MultibodyPlant.

    Args:
        plant: finalized open-chain plant (no constraints), as many positions as velocities
            (revolute, prismatic, universal joints); a damped joint must be of a type in
            :data:`VISCOUS_DAMPING_JOINT_TYPES` (else a one-line ``ValueError``).
        loop_closures: the ball constraints that close the loops.
        active_joints: names of the actuated joints, in the order of ``q_a``.
        passive_positions: ``q_a -> q_p``, the passive joint positions of the closed chain,
            in the order of the plant's remaining positions.

    The model's parameters are the plant's defaults (parse a COM-scaled model from its URDF
    text, :func:`~drake_rbfn.mechanisms.urdf.scaled_urdf_text`); a workspace may carry others.
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        loop_closures: Sequence[LoopClosure],
        active_joints: Sequence[str],
        passive_positions: Callable[[np.ndarray], np.ndarray],
    ):
        if plant.num_positions() != plant.num_velocities():
            raise ValueError("ActiveJointDynamics needs q = v (revolute or prismatic joints only)")
        if not loop_closures:
            raise ValueError("ActiveJointDynamics needs at least one loop closure")
        # d per velocity, N m s/rad (N s/m on translations), every joint's velocities
        self.joint_damping = viscous_joint_damping(plant)
        self.plant = plant
        self._default_inertial = inertial_parameters(plant, plant.CreateDefaultContext())
        self._default_raw = raw_inertial_parameters(self._default_inertial)
        self._compiled_factory = None
        self._compiled = None
        self.default_workspace = self.new_workspace()
        n = plant.num_positions()
        self.active_index = np.array(
            [plant.GetJointByName(name).position_start() for name in active_joints]
        )
        self.passive_index = np.array([i for i in range(n) if i not in set(self.active_index)])
        self.num_active = len(self.active_index)
        self._passive_positions = passive_positions
        world = plant.world_frame()
        self._points = [
            (
                plant.GetBodyByName(c.body_A).body_frame(),
                np.array(c.p_AP, dtype=float).reshape(3, 1),
                plant.GetBodyByName(c.body_B).body_frame(),
                np.array(c.p_BQ, dtype=float).reshape(3, 1),
            )
            for c in loop_closures
        ]
        self._world = world
        self.actuation_matrix = plant.MakeActuationMatrix()  # B: actuators -> velocities
        self._active_then_passive = np.concatenate([self.active_index, self.passive_index])
        self._positions_from_active_then_passive = np.argsort(self._active_then_passive)
        self._psi_template = np.zeros((n, self.num_active))
        self._psi_template[self.active_index] = np.eye(self.num_active)

    @property
    def context(self):
        """The default workspace's plant context."""
        return self.default_workspace.context

    def default_inertial_parameters(self) -> np.ndarray:
        """The model's inertial parameters (the plant's defaults), 10 per body."""
        return self._default_inertial.copy()

    def new_workspace(self, inertial=None) -> DynamicsWorkspace:
        """A workspace of its own: a default plant context, with ``inertial`` parameters if given
        (:func:`~drake_rbfn.mechanisms.urdf.inertial_parameters` layout)."""
        workspace = DynamicsWorkspace(self.plant.CreateDefaultContext(), self._default_raw)
        if inertial is not None:
            self.set_workspace_parameters(workspace, inertial)
        return workspace

    def set_workspace_parameters(self, workspace: DynamicsWorkspace, inertial) -> None:
        """Write the inertial parameters into ``workspace`` (and drop its cached terms).

        Parameters equal to the model's defaults are left as parsed, bit for bit.
        """
        inertial = np.asarray(inertial, dtype=float)
        if np.array_equal(inertial, self._default_inertial):
            workspace.context = self.plant.CreateDefaultContext()
            workspace.raw_parameters = self._default_raw
        else:
            set_inertial_parameters(self.plant, workspace.context, inertial)
            workspace.raw_parameters = raw_inertial_parameters(inertial)
        workspace.config = None
        workspace.memo.clear()

    # ------------------------------------------------------------------ compiled model
    def attach_compiled(self, factory: Callable[[], object]) -> None:
        """Give the dynamics a compiled model of the same chain, built by ``factory()`` on
        first use (a :class:`~drake_rbfn.mechanisms.compiled.CompiledChain`, or None where
        the kernel does not model the tree): :attr:`compiled`."""
        self._compiled_factory = factory

    @property
    def compiled(self):
        """The compiled model of this chain (the controller's fast path), or None: none
        attached, or a tree the kernel does not model. The Drake path above is the
        reference it is checked against (``tests/test_compiled.py``)."""
        if self._compiled_factory is not None:
            self._compiled = self._compiled_factory()
            self._compiled_factory = None
        return self._compiled

    def compiled_chain_state(self, ws: DynamicsWorkspace):
        """The compiled model's chain state of workspace ``ws`` (made on first use)."""
        if ws.chain_state is None:
            ws.chain_state = self.compiled.new_state()
        return ws.chain_state

    def compiled_inverse_dynamics(
        self, q_a, v_a, vdot_ref, v_ref, *, ws: DynamicsWorkspace | None = None
    ) -> np.ndarray:
        """:meth:`inverse_dynamics` by the compiled model (requires :attr:`compiled`), with
        the workspace's parameters, continuing from its chain state."""
        ws = ws or self.default_workspace
        return self.compiled.model_torque(q_a, v_a, vdot_ref, v_ref, ws.raw_parameters,
                                          self.compiled_chain_state(ws))

    # ------------------------------------------------------------------ configuration
    def full_positions(self, q_a) -> np.ndarray:
        """Open-chain positions q_O of the closed chain at active positions ``q_a``."""
        q_a = np.asarray(q_a, dtype=float)
        q = np.concatenate((q_a, self._passive_positions(q_a)))
        return q[self._positions_from_active_then_passive]

    def set_positions(self, q_a, *, ws: DynamicsWorkspace | None = None) -> np.ndarray:
        """Set the workspace's context to the closed-chain configuration at ``q_a``; returns q_O."""
        return self._configuration(q_a, ws or self.default_workspace).q_O.copy()

    # ------------------------------------------------------------------ constraint terms
    def constraint_jacobian(self, *, ws: DynamicsWorkspace | None = None) -> np.ndarray:
        """dH/dq_O at the workspace context's positions, (3 * num_loops) x n."""
        context = (ws or self.default_workspace).context
        rows = []
        for frame_A, p_AP, frame_B, p_BQ in self._points:
            J_P = self.plant.CalcJacobianTranslationalVelocity(
                context, JacobianWrtVariable.kV, frame_A, p_AP, self._world, self._world
            )
            J_Q = self.plant.CalcJacobianTranslationalVelocity(
                context, JacobianWrtVariable.kV, frame_B, p_BQ, self._world, self._world
            )
            J_P -= J_Q
            rows.append(J_P)
        return rows[0] if len(rows) == 1 else np.vstack(rows)

    def loop_closure_error(self, q_O, *, ws: DynamicsWorkspace | None = None) -> np.ndarray:
        """H(q_O), m: the separation of each ball constraint's two points (3 per loop)."""
        context = (ws or self.default_workspace).context
        self.plant.SetPositions(context, q_O)
        errors = []
        for frame_A, p_AP, frame_B, p_BQ in self._points:
            p_P = self.plant.CalcPointsPositions(context, frame_A, p_AP, self._world)
            p_Q = self.plant.CalcPointsPositions(context, frame_B, p_BQ, self._world)
            errors.append((p_P - p_Q).ravel())
        return np.concatenate(errors)

    # The hot path evaluates H's derivatives only on the closed chain: at positions where each
    # P coincides with its Q, and at velocities with Hdot = J_H v = 0. There the motion of P
    # measured in Q's body frame B is the difference of the two points' motions in the world:
    # v_P/B = v_P - v_Q - w_B x (p_P - p_Q) = v_P - v_Q, and
    # a_P/B = a_P - a_Q - 2 w_B x v_P/B - (terms in p_P - p_Q) = a_P - a_Q,
    # so one Drake call per loop gives what two calls and a subtraction give in general.
    def _closed_constraint_jacobian(self, context) -> np.ndarray:
        """dH/dq_O at the context's positions, which must close every loop (P = Q)."""
        rows = [
            self.plant.CalcJacobianTranslationalVelocity(
                context, JacobianWrtVariable.kV, frame_A, p_AP, frame_B, self._world
            )
            for frame_A, p_AP, frame_B, _ in self._points
        ]
        return rows[0] if len(rows) == 1 else np.vstack(rows)

    def _constraint_bias(self, context, v_O) -> np.ndarray:
        """Jdot_H(q, v) v at velocity ``v_O`` (set in ``context``).

        The context's positions must close the loops and ``v_O`` must be a velocity of the
        closed chain (``Psi v_a``; the polarised evaluations at ``Psi (v_a +- w)`` are too), so
        that J_H v_O = 0.
        """
        self.plant.SetVelocities(context, v_O)
        out = [
            self.plant.CalcBiasTranslationalAcceleration(
                context, JacobianWrtVariable.kV, frame_A, p_AP, frame_B, self._world
            ).ravel()
            for frame_A, p_AP, frame_B, _ in self._points
        ]
        return out[0] if len(out) == 1 else np.concatenate(out)

    def _bias_terms(self, context, v_O) -> tuple[np.ndarray, np.ndarray]:
        """(b(v), Jdot_H v) = (C_O(v) v, constraint bias acceleration) at velocity ``v_O``
        (see :meth:`_constraint_bias` for what ``v_O`` must be)."""
        a = self._constraint_bias(context, v_O)
        return self.plant.CalcBiasTerm(context), a

    # ------------------------------------------------------------------ main quantities
    def _configuration(self, q_a, ws: DynamicsWorkspace) -> _Configuration:
        """Position-dependent terms at ``q_a`` in workspace ``ws``, cached for repeated calls.

        The cache is checked against the context's positions too, so a caller that set other
        positions on the workspace's context in between never gets stale terms.
        """
        q_a = np.asarray(q_a, dtype=float)
        key = q_a.tobytes()
        context = ws.context
        c = ws.config
        if c is not None and c.key == key and np.array_equal(
            self.plant.GetPositions(context), c.q_O
        ):
            return c
        q_O = self.full_positions(q_a)
        self.plant.SetPositions(context, q_O)
        G = self._closed_constraint_jacobian(context)[:, self._active_then_passive]
        na = self.num_active
        H_a, H_p = G[:, :na], G[:, na:]
        # Least-squares left inverse of H_p (full column rank away from type II singularities);
        # the rows of a planar mechanism's z components are zero and drop out.
        H_p_pinv = _left_inverse(H_p)
        psi = self._psi_template.copy()
        psi[self.passive_index] = -(H_p_pinv @ H_a)
        M_O = self.plant.CalcMassMatrix(context)
        psiT_M = psi.T @ M_O
        tau_g = self.plant.CalcGravityGeneralizedForces(context)
        c = _Configuration(
            key=key,
            q_O=q_O,
            psi=psi,
            M_O=M_O,
            H_p_pinv=H_p_pinv,
            psiT_M_Hdot=psiT_M[:, self.passive_index] @ H_p_pinv,
            Ma=psiT_M @ psi,
            Ga=-psi.T @ tau_g,
        )
        for array in (q_O, psi, M_O, H_p_pinv, c.psiT_M_Hdot, c.Ma, c.Ga):
            array.flags.writeable = False  # shared by every call at this configuration
        ws.config = c
        return c

    def psi(self, q_a, *, ws: DynamicsWorkspace | None = None) -> np.ndarray:
        """Psi = dq_O/dq_a at ``q_a`` (n x num_active); sets the workspace's positions."""
        return self._configuration(q_a, ws or self.default_workspace).psi

    def terms(
        self,
        q_a,
        v_a,
        w_list: Sequence[np.ndarray] = (),
        *,
        with_Ca_v: bool = True,
        ws: DynamicsWorkspace | None = None,
    ) -> dict:
        """Everything at one state: Psi, M_O, Ma, Ga, ``Ca v_a`` and ``Ca w`` for each w.

        Returns a dict with keys ``psi``, ``M_O``, ``Ma``, ``Ga``, ``v_O``, ``Ca_v``
        (= Ca(q, v) v; None when ``with_Ca_v`` is False) and ``Ca_w`` (list, Ca(q, v) w for each
        w in ``w_list``).
        """
        ws = ws or self.default_workspace
        c = self._configuration(q_a, ws)
        psi = c.psi
        v_O = psi @ np.asarray(v_a, dtype=float)
        # Psi^T M_O Psidot w = (Psi^T M_O)[:, passive] (-H_p^+ Hdot_q(v) Psi w)
        Ca_v = None
        if with_Ca_v:
            b, a = self._bias_terms(ws.context, v_O)
            Ca_v = psi.T @ b - c.psiT_M_Hdot @ a
        Ca_w = [
            self._coriolis_times(ws.context, c, v_O, np.asarray(w, dtype=float)) for w in w_list
        ]
        return {
            "psi": psi,
            "M_O": c.M_O,
            "Ma": c.Ma,
            "Ga": c.Ga,
            "Ca_v": Ca_v,
            "Ca_w": Ca_w,
            "v_O": v_O,
        }

    def _coriolis_times(
        self, context, c: _Configuration, v_O: np.ndarray, w: np.ndarray
    ) -> np.ndarray:
        """Ca(q, v) w at configuration ``c`` and open-chain velocity ``v_O``.

        Polarisation of the quadratic bias terms: C_O(v) u and Hdot_q(v) u with u = Psi w.
        """
        u = c.psi @ w
        b_plus, a_plus = self._bias_terms(context, v_O + u)
        b_minus, a_minus = self._bias_terms(context, v_O - u)
        b_plus -= b_minus
        a_plus -= a_minus
        Ca_w = c.psi.T @ b_plus
        Ca_w -= c.psiT_M_Hdot @ a_plus
        Ca_w *= 0.25
        return Ca_w

    def mass_matrix(self, q_a, *, ws: DynamicsWorkspace | None = None) -> np.ndarray:
        """Ma(q_a) = Psi^T M_O Psi."""
        return self._configuration(q_a, ws or self.default_workspace).Ma.copy()

    def active_dynamics(
        self, q_a, v_a, *, ws: DynamicsWorkspace | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(Ma, Ca) at the state (q_a, v_a); Ca's columns are Ca e_k."""
        t = self.terms(q_a, v_a, list(np.eye(self.num_active)), with_Ca_v=False, ws=ws)
        return t["Ma"], np.column_stack(t["Ca_w"])

    def inverse_dynamics(
        self, q_a, v_a, vdot_ref, v_ref, *, ws: DynamicsWorkspace | None = None
    ) -> np.ndarray:
        """Ma(q) vdot_ref + Ca(q, v) v_ref + Ga(q): the model torque of the controllers."""
        ws = ws or self.default_workspace
        c = self._configuration(q_a, ws)
        v_O = c.psi @ np.asarray(v_a, dtype=float)
        tau = self._coriolis_times(ws.context, c, v_O, np.asarray(v_ref, dtype=float))
        tau += c.Ma @ np.asarray(vdot_ref, dtype=float)
        tau += c.Ga
        return tau

    def forward_dynamics(
        self, q_a, v_a, u, generalized_force=None, *, ws: DynamicsWorkspace | None = None
    ) -> np.ndarray:
        """vdot_a of the closed chain under actuation ``u`` and open-chain forces.

        ``Ma vdot_a = Psi^T (B u + Q_O - d v_O) - Ca v_a - Ga`` with ``B`` the actuation matrix,
        ``Q_O`` the applied generalized force of the open chain and ``d`` the joint damping of
        every velocity, multi-DoF joints' too (:func:`viscous_joint_damping`), as the SAP
        plant applies it.
        """
        t = self.terms(q_a, v_a, ws=ws)
        tau_O = self.actuation_matrix @ np.asarray(u, dtype=float) - self.joint_damping * t["v_O"]
        if generalized_force is not None:
            tau_O = tau_O + np.asarray(generalized_force, dtype=float)
        rhs = t["psi"].T @ tau_O - t["Ca_v"] - t["Ga"]
        return np.linalg.solve(t["Ma"], rhs)

    def kinetic_energy(self, q_a, v_a, *, ws: DynamicsWorkspace | None = None) -> float:
        M = self.mass_matrix(q_a, ws=ws)
        v_a = np.asarray(v_a, dtype=float)
        return 0.5 * float(v_a @ M @ v_a)

    def psi_dot_times(
        self, q_a, v_a, w, *, ws: DynamicsWorkspace | None = None
    ) -> np.ndarray:
        """Psidot(q, v) w (n): the rate of Psi along the closed-chain motion, applied to ``w``.

        Zero at the active rows; ``-H_p^+ Hdot_q(Psi v) Psi w`` at the passive ones (from
        ``H_q Psi = 0``), with ``Hdot_q(v) u`` by polarisation of the constraint bias
        acceleration, as in ``Ca``.
        """
        ws = ws or self.default_workspace
        c = self._configuration(q_a, ws)
        v_O = c.psi @ np.asarray(v_a, dtype=float)
        u = c.psi @ np.asarray(w, dtype=float)
        a = self._constraint_bias(ws.context, v_O + u)
        a -= self._constraint_bias(ws.context, v_O - u)
        out = np.zeros(len(c.q_O))
        out[self.passive_index] = -0.25 * (c.H_p_pinv @ a)
        return out


@dataclass(frozen=True)
class _Configuration:
    """Position-dependent terms of ActiveJointDynamics at one q_a."""

    key: bytes
    q_O: np.ndarray
    psi: np.ndarray
    M_O: np.ndarray
    H_p_pinv: np.ndarray  # left inverse of dH/dq_p
    # (Psi^T M_O)[:, passive] H_p^+; times Hdot_q(v) Psi w it gives -Psi^T M_O Psidot w
    psiT_M_Hdot: np.ndarray
    Ma: np.ndarray
    Ga: np.ndarray


def _left_inverse(A: np.ndarray) -> np.ndarray:
    """(A^T A)^-1 A^T for a full-column-rank A; closed form for two columns (the hot path)."""
    if A.shape[1] == 2:
        (a, b), (_, d) = (A.T @ A).tolist()
        det = a * d - b * b
        return np.array([[d / det, -b / det], [-b / det, a / det]]) @ A.T
    return np.linalg.solve(A.T @ A, A.T)
