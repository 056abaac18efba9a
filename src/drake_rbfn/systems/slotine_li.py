"""SlotineLiController: adaptive model torque ``Y_a theta_hat`` with the Slotine-Li law.

Sign convention (the same signals as :class:`SlidingReference`):

    e = q - q_d,   v_r = v_d - Lambda e,   vdot_r = vdot_d - Lambda edot,
    r = v - v_r = edot + Lambda e,
    tau = Y_a(q, v, v_r, vdot_r) theta_hat - K r        (-K r is the PdFeedback block),
    theta_hat_dot = -Gamma Y_a^T r                       (before the projection below).

With the plant ``Ma vdot + Ca(q, v) v + Ga + F(v) = tau`` and an exact parametrisation
``Y_a theta = Ma vdot_r + Ca v_r + Ga + F(v)`` (F: the optional friction columns), writing
``vdot = rdot + vdot_r``, ``v = r + v_r`` gives the error dynamics

    Ma rdot + Ca r + K r = Y_a theta_tilde,    theta_tilde = theta_hat - theta.

Then ``V = 1/2 r^T Ma r + 1/2 theta_tilde^T Gamma^-1 theta_tilde`` has

    Vdot = r^T (Y_a theta_tilde - K r - Ca r) + 1/2 r^T Ma_dot r
           + theta_tilde^T Gamma^-1 theta_hat_dot
         = -r^T K r + theta_tilde^T (Y_a^T r + Gamma^-1 theta_hat_dot) = -r^T K r,

using the skew symmetry of ``Ma_dot - 2 Ca`` (Christoffel form, which the regressor shares
with :class:`ActiveJointDynamics`) and the law above. ``V`` is in joules when ``Gamma`` has the
units of ``theta_i^2 / J`` per parameter (e.g. (kg m^2)^2 / J for an inertia).

Projection. ``theta_hat`` is kept inside a box ``[lower, upper]`` by scaling each component
of the law that points outwards by ``s = smoothstep(distance to the bound / layer)`` inside a
boundary layer of width ``layer_i = projection_boundary_layer (upper_i - lower_i) / 2``
(``smoothstep(x) = 3 x^2 - 2 x^3`` on [0, 1]); inward components pass unchanged. The law is
thus C^1 in theta_hat, stops at the bound (zero outward rate there) and, with a diagonal
Gamma, only adds ``theta_tilde_i (proj_i - phi_i) / gamma_i <= 0`` to ``Vdot`` while the true
parameter lies in the box shrunk by the layer, so the Lyapunov argument survives.

The box (the simplest honest version): each lumped inertial parameter within
``+- projection_relative_width |theta_nominal_i|`` of the nominal model's value (or
``+- projection_zero_half_width`` where the nominal value is 0, e.g. a first moment off the
link axis); Coulomb and viscous coefficients in ``[0, max]``; constant torques in
``[-bias_max_Nm, bias_max_Nm]``. With a relative width below 1, every lumped parameter keeps
the sign of the nominal one (masses and inertias stay positive); that the mass matrix stays
positive definite over the whole box is a property of the box, to be checked at its corners
(Ma is linear in theta, so positive definiteness at the corners holds inside; see
:meth:`SlotineLiController.mass_matrix_at`). For the five-bar the default 20 % box passes
(smallest eigenvalue 3.3e-3 kg m^2 over sampled workspace points, against ~1.4e-2 for the
nominal model) and contains the true parameters of the 0.9 x COM nominal model (which differ
by 10-12 %); a 30 % box does not keep Ma positive definite. It is not a full
physical-consistency projection (per-body pseudo-inertia constraints).
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from ..mechanisms.regressor import REGRESSOR_METHODS, ActiveJointRegressor, RegressorColumns


@dataclass
class SlotineLiConfig:
    """Learning rates, optional regressor columns and the projection box of Slotine-Li.

    Gamma is diagonal. With ``learning_rates`` empty (the default), it is the scalar
    ``learning_rate_per_J`` times the squared half-widths of the box,
    ``Gamma_ii = learning_rate_per_J ((upper_i - lower_i) / 2)^2``, so that one number in 1/J
    sets every parameter's rate relative to its own range. ``learning_rates`` (one value per
    regressor column, in the order of ``ActiveJointRegressor.parameter_names``, units
    ``theta_i^2 / J``) replaces it.
    """

    learning_rate_per_J: float = 10.0  # 1/J, Gamma = this x diag(half-width^2)
    learning_rates: list[float] = field(default_factory=list)  # theta_i^2 / J, per column
    friction_columns: bool = False  # Coulomb tanh(v / eps) and viscous v columns per joint
    friction_sign_width_rad_s: float = 0.01  # rad/s, eps of the Coulomb column
    bias_column: bool = False  # a constant torque column per joint
    projection_relative_width: float = 0.2  # box half-width / |theta_nominal_i| (< 1)
    projection_zero_half_width: float = 0.01  # parameter's unit, half-width where nominal = 0
    projection_boundary_layer: float = 0.1  # layer width / box half-width, in (0, 1]
    coulomb_max_Nm: float = 1.0  # N m, upper bound of the Coulomb coefficients
    viscous_max_Nms: float = 1.0  # N m s/rad, upper bound of the viscous coefficients
    bias_max_Nm: float = 1.0  # N m, bound of the constant torques
    regressor: str = "auto"  # "symbolic", "per_body" or "auto" (ActiveJointRegressor's method)

    def columns(self) -> RegressorColumns:
        return RegressorColumns(
            friction=self.friction_columns,
            friction_sign_width_rad_s=self.friction_sign_width_rad_s,
            bias=self.bias_column,
        )

    def validate(self, num_parameters: int | None = None) -> None:
        """Raise a one-line ``ValueError`` naming the field if a value is out of range."""

        def fail(name, expected):
            raise ValueError(
                f"SlotineLiConfig {name} = {getattr(self, name)!r}: expected {expected}"
            )

        def positive(name):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                fail(name, "a finite value > 0")

        if not (np.isfinite(self.learning_rate_per_J) and self.learning_rate_per_J >= 0):
            fail("learning_rate_per_J", "a finite value >= 0")
        rates = np.asarray(self.learning_rates, dtype=float)
        if rates.ndim != 1 or not np.all(np.isfinite(rates)) or np.any(rates < 0):
            fail("learning_rates", "finite values >= 0")
        if rates.size and num_parameters is not None and rates.size != num_parameters:
            fail("learning_rates", f"{num_parameters} values (one per regressor column) or none")
        for name in ("friction_sign_width_rad_s", "projection_zero_half_width",
                     "coulomb_max_Nm", "viscous_max_Nms", "bias_max_Nm"):
            positive(name)
        if not (0 < self.projection_relative_width < 1):
            fail("projection_relative_width", "a value in (0, 1) (keeps the nominal signs)")
        if self.regressor not in REGRESSOR_METHODS:
            fail("regressor", f"one of {REGRESSOR_METHODS}")
        if not (0 < self.projection_boundary_layer <= 1):
            fail("projection_boundary_layer", "a value in (0, 1]")


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def project(theta, phi, lower, upper, layer) -> np.ndarray:
    """The projected law: ``phi`` with its outward components scaled down near the bounds.

    Component i pointing up (``phi_i > 0``) is scaled by ``smoothstep((upper_i - theta_i) /
    layer_i)``, pointing down by ``smoothstep((theta_i - lower_i) / layer_i)``; zero outward
    rate at or beyond a bound.
    """
    theta, phi = np.asarray(theta, dtype=float), np.asarray(phi, dtype=float)
    up = _smoothstep((upper - theta) / layer)
    down = _smoothstep((theta - lower) / layer)
    return phi * np.where(phi > 0, up, down)


class SlotineLiController(LeafSystem):
    """Slotine-Li adaptive model torque ``tau = Y_a(q, v, v_r, vdot_r) theta_hat``.

    .. pydrake_system::

        name: SlotineLiController
        input_ports:
        - q
        - v
        - v_ref
        - vdot_ref
        - r
        output_ports:
        - tau
        - parameters

    Ports (Na active joints, p regressor columns):
        q (Na): rad, active joint angles.
        v (Na): rad/s, active joint velocities.
        v_ref (Na): rad/s, the reference velocity v_r = v_d - Lambda e.
        vdot_ref (Na): rad/s^2, its rate vdot_r = vdot_d - Lambda edot.
        r (Na): rad/s, the sliding variable r = v - v_r; drives the adaptation only.
        tau (Na): N m, ``Y_a theta_hat`` (no direct feedthrough from r).
        parameters (p): theta_hat, the continuous state (units per column, see
            :attr:`parameter_names`).

    Continuous state: theta_hat (p), starting at the nominal model's parameters (zero friction
    and bias). Derivatives: ``project(theta_hat, -Gamma Y_a^T r)`` (module docstring).

    Args:
        config: rates, columns, projection box.
        nominal: the nominal model (a :class:`~drake_rbfn.mechanisms.mechanism.Mechanism`):
            its kinematics give the regressor, its inertias theta_hat(0) and the centre of the
            box.
    """

    def __init__(self, config: SlotineLiConfig, nominal, *, sample_period_s: float = 0.0):
        super().__init__()
        if not (np.isfinite(sample_period_s) and sample_period_s >= 0):
            raise ValueError(
                f"SlotineLiController sample_period_s = {sample_period_s!r}: expected >= 0 s "
                "(0: continuous)"
            )
        self._period = float(sample_period_s)
        from . import adaptive_kernels  # the law in compiled code (Numba: loaded on use)

        self._kernels = adaptive_kernels
        config.validate()
        self._config = config
        dynamics = nominal.dynamics
        # a closed form (the five-bar's) gives Psi and Psidot (kinematics only) without the
        # plant
        self.regressor = ActiveJointRegressor(
            dynamics, config.columns(), config.regressor,
            closed_form=nominal.closed_form_dynamics(), name=getattr(nominal, "name", ""),
        )
        config.validate(self.regressor.num_parameters)
        na, p = dynamics.num_active, self.regressor.num_parameters
        self._na, self._p = na, p
        self.theta_nominal = self.regressor.theta_of(nominal)
        self.lower, self.upper = self._box()
        half = 0.5 * (self.upper - self.lower)
        self.layer = config.projection_boundary_layer * half
        if len(config.learning_rates):
            self.gamma = np.asarray(config.learning_rates, dtype=float)
        else:
            self.gamma = config.learning_rate_per_J * half**2
        self._q = self.DeclareVectorInputPort("q", na)
        self._v = self.DeclareVectorInputPort("v", na)
        self._v_ref = self.DeclareVectorInputPort("v_ref", na)
        self._vdot_ref = self.DeclareVectorInputPort("vdot_ref", na)
        self._r = self.DeclareVectorInputPort("r", na)
        if self._period > 0:  # sampled: the law stepped by forward Euler once a period
            state_index = self.DeclareDiscreteState(BasicVector(self.theta_nominal.copy()))
            self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
            state_ticket = self.xd_ticket()
        else:
            state_index = self.DeclareContinuousState(BasicVector(self.theta_nominal.copy()))
            state_ticket = self.xc_ticket()
        # Per Context: a scratch dynamics workspace (kinematics only; its positions and
        # velocities are set by each evaluation) and Y_a, recomputed when an input changes, so
        # the output and the derivatives at one integrator stage share one evaluation.
        workspace = self.DeclareCacheEntry(
            "dynamics_workspace",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(dynamics.new_workspace()),
                calc=lambda context, value: None,
            ),
            {self.nothing_ticket()},
        )
        inputs = (self._q, self._v, self._v_ref, self._vdot_ref)

        def calc_Y(context, value):
            args = tuple(port.Eval(context) for port in inputs)
            value.set_value(self.regressor(*args, ws=workspace.Eval(context)))

        self._Y = self.DeclareCacheEntry(
            "regressor",
            ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros((na, p))), calc=calc_Y),
            {port.ticket() for port in inputs},
        )
        self.DeclareVectorOutputPort(
            "tau",
            BasicVector(na),
            self._calc_tau,
            prerequisites_of_calc={self._Y.ticket(), state_ticket},
        )
        self.DeclareStateOutputPort("parameters", state_index)

    @property
    def config(self) -> SlotineLiConfig:
        return self._config

    @property
    def parameter_names(self) -> list[str]:
        return list(self.regressor.parameter_names)

    def _box(self) -> tuple[np.ndarray, np.ndarray]:
        c, reg, na = self._config, self.regressor, self._na
        nominal = self.theta_nominal[: reg.num_inertial]
        half = c.projection_relative_width * np.abs(nominal)
        half[nominal == 0] = c.projection_zero_half_width
        lower, upper = [nominal - half], [nominal + half]
        if c.friction_columns:
            lower += [np.zeros(2 * na)]
            upper += [np.full(na, c.coulomb_max_Nm), np.full(na, c.viscous_max_Nms)]
        if c.bias_column:
            lower += [np.full(na, -c.bias_max_Nm)]
            upper += [np.full(na, c.bias_max_Nm)]
        return np.concatenate(lower), np.concatenate(upper)

    def _regressor(self, context) -> np.ndarray:
        return self._Y.Eval(context)

    def _theta(self, context) -> np.ndarray:
        if self._period > 0:
            return context.get_discrete_state(0).CopyToVector()
        return context.get_continuous_state_vector().CopyToVector()

    def _calc_tau(self, context, output):
        output.SetFromVector(self._regressor(context) @ self._theta(context))

    def rate(self, theta, Y, r) -> np.ndarray:
        """theta_hat_dot = project(theta, -Gamma Y^T r) at given theta, Y (Na x p), r (one
        compiled call, :func:`~drake_rbfn.systems.adaptive_kernels.slotine_li_rate`; the
        NumPy form is :func:`project`)."""
        return self._kernels.slotine_li_rate(
            np.asarray(theta, dtype=float), np.asarray(Y, dtype=float),
            np.asarray(r, dtype=float), self.gamma, self.lower, self.upper, self.layer)

    def DoCalcTimeDerivatives(self, context, derivatives):
        if self._period > 0:
            return
        theta = context.get_continuous_state_vector().CopyToVector()
        rate = self.rate(theta, self._regressor(context), self._r.Eval(context))
        derivatives.get_mutable_vector().SetFromVector(rate)

    def _update(self, context, discrete_state):
        """The sampled mode's step: forward Euler of the same law onto the projection's box,
        ``theta+ = clip(theta + T rate, lower, upper)`` (the smooth projection keeps the
        continuous flow in the box, but one Euler step of a large rate can jump past a bound;
        inside the box the clip is the identity)."""
        theta = self._kernels.slotine_li_step(
            context.get_discrete_state(0).CopyToVector(), self._regressor(context),
            self._r.Eval(context), self.gamma, self.lower, self.upper, self.layer,
            self._period)
        discrete_state.get_mutable_vector(0).SetFromVector(theta)

    def mass_matrix_at(self, q_a, theta) -> np.ndarray:
        """Ma(q_a) of the parameters ``theta``: column k is ``Y_a(vdot_r = e_k) - Y_a(0)``
        times theta, at v = v_r = 0 (so friction, bias and gravity columns drop out)."""
        zero = np.zeros(self._na)
        base = self.regressor(q_a, zero, zero, zero) @ theta
        return np.column_stack(
            [self.regressor(q_a, zero, zero, e) @ theta - base for e in np.eye(self._na)]
        )
