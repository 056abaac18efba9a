"""Regressor of a closed chain's active-joint dynamics, linear in lumped inertial parameters.

The open chain's inverse dynamics are linear in each body's inertial parameters. With the
bilinear (Christoffel) Coriolis form ``C_O(q, v) u`` of :mod:`drake_rbfn.dynamics`,

    M_O(q) a + C_O(q, v) u - tau_g(q) = Y_O(q, v, a, u) theta,

where ``theta`` are the *lumped* parameters: the combinations of masses, first moments and
inertias that the dynamics actually see (e.g. ``m1 Gzz1 + m2 Gzz2`` for two bodies turning
about one axis). ``Y_O`` comes from Drake itself: the plant is converted to
``symbolic.Expression``, each body's spatial inertia is set to Drake's own parameters (mass
``m``, COM ``p`` and unit inertia ``G`` about the body origin, as symbols), the inverse
dynamics (recursive Newton-Euler, which never divides by a mass) are evaluated symbolically and
``symbolic.DecomposeLumpedParameters`` splits them into ``W(q, v, a, u) alpha(m, p, G)``. The
product form ``C_O(v) u = (b(v + u) - b(v - u)) / 4`` is the polarisation of the quadratic
bias term, as in the active-joint dynamics. ``W`` is compiled once into plain Python
arithmetic (:func:`compile_expressions`).

On the closed chain (coordinates ``q_a``, ``q_O = q_O(q_a)``, ``v_O = Psi v_a``) the
Slotine-Li regressor is

    Y_a(q, v, v_r, vdot_r) = Psi^T Y_O(q_O, Psi v; Psi vdot_r + Psidot(v) v_r, Psi v_r),

so that ``Y_a theta = Ma vdot_r + Ca(q, v) v_r + Ga`` with exactly the ``Ma``, ``Ca``, ``Ga``
of :class:`~drake_rbfn.dynamics.ActiveJointDynamics` (``Ca w = Psi^T M_O Psidot w +
Psi^T C_O(Psi v) Psi w``; ``Psidot(v) w`` from the constraint bias acceleration). Nothing here
is specific to the five-bar; gravity is included (zero for the five-bar, which moves in the
horizontal plane).

Optional columns after the inertial ones, per active joint ``i`` (in this order):

* Coulomb friction ``tanh(v_i / eps)`` and viscous friction ``v_i`` (parameters: the
  friction coefficients, N m and N m s/rad, the model of :class:`JointFriction`);
* a constant ``1`` (parameter: a constant torque, N m, e.g. minus a constant disturbance).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake import symbolic
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, MultibodyForces_, SpatialInertia_, UnitInertia_

from .dynamics import ActiveJointDynamics, DynamicsWorkspace


# --------------------------------------------------------------------- expression compiler
def _is_zero(e) -> bool:
    if isinstance(e, symbolic.Expression):
        return e.EqualTo(symbolic.Expression(0.0))
    return float(e) == 0.0


def _is_zero(e) -> bool:
    if isinstance(e, symbolic.Expression):
        return e.EqualTo(symbolic.Expression(0.0))
    return float(e) == 0.0


_UNARY = {
    symbolic.ExpressionKind.Sin: "_m.sin",
    symbolic.ExpressionKind.Cos: "_m.cos",
    symbolic.ExpressionKind.Tan: "_m.tan",
    symbolic.ExpressionKind.Asin: "_m.asin",
    symbolic.ExpressionKind.Acos: "_m.acos",
    symbolic.ExpressionKind.Atan: "_m.atan",
    symbolic.ExpressionKind.Sinh: "_m.sinh",
    symbolic.ExpressionKind.Cosh: "_m.cosh",
    symbolic.ExpressionKind.Tanh: "_m.tanh",
    symbolic.ExpressionKind.Exp: "_m.exp",
    symbolic.ExpressionKind.Log: "_m.log",
    symbolic.ExpressionKind.Sqrt: "_m.sqrt",
    symbolic.ExpressionKind.Abs: "abs",
}


def compile_expressions(
    expressions: np.ndarray, arguments: Sequence[np.ndarray], name: str = "compiled"
):
    """A Python function of ``arguments`` (vectors of Variables) returning ``expressions``.

    The result ``f(*vectors) -> ndarray`` (shape of ``expressions``) evaluates the expressions
    as straight-line float arithmetic (``math`` functions), with every repeated subexpression
    (e.g. ``sin(q(0))``) computed once and the zero entries skipped.
    """
    expressions = np.asarray(expressions, dtype=object)
    names = {}
    for k, vector in enumerate(arguments):
        for j, variable in enumerate(vector):
            names[variable.get_id()] = f"x{k}_{j}"
    lines: list[str] = []
    memo: dict[str, str] = {}

    def emit(e) -> str:
        kind = e.get_kind()
        if kind == symbolic.ExpressionKind.Constant:
            return repr(float(e.Evaluate()))
        if kind == symbolic.ExpressionKind.Var:
            (variable,) = e.GetVariables()
            if variable.get_id() not in names:
                raise ValueError(f"compile_expressions: free variable {variable.get_name()!r}")
            return names[variable.get_id()]
        key = e.to_string()
        if key in memo:
            return memo[key]
        _, args = e.Unapply()
        if kind == symbolic.ExpressionKind.Add:
            text = " + ".join([repr(float(args[0]))] + [f"({emit(t)})" for t in args[1:]])
        elif kind == symbolic.ExpressionKind.Mul:
            text = " * ".join([repr(float(args[0]))] + [f"({emit(f)})" for f in args[1:]])
        elif kind == symbolic.ExpressionKind.Div:
            text = f"({emit(args[0])}) / ({emit(args[1])})"
        elif kind == symbolic.ExpressionKind.Pow:
            text = f"({emit(args[0])}) ** ({emit(args[1])})"
        elif kind == symbolic.ExpressionKind.Atan2:
            text = f"_m.atan2({emit(args[0])}, {emit(args[1])})"
        elif kind in _UNARY:
            text = f"{_UNARY[kind]}({emit(args[0])})"
        else:
            raise ValueError(f"compile_expressions: unsupported expression kind {kind}")
        symbol = f"t{len(memo)}"
        memo[key] = symbol
        lines.append(f"    {symbol} = {text}")
        return symbol

    assignments = []
    for index, e in np.ndenumerate(expressions):
        if not isinstance(e, symbolic.Expression):
            e = symbolic.Expression(float(e))
        if _is_zero(e):
            continue
        assignments.append(f"    out[{index!r}] = {emit(e)}")
    header = [f"def {name}({', '.join(f'x{k}' for k in range(len(arguments)))}):"]
    for k, vector in enumerate(arguments):
        unpack = ", ".join(f"x{k}_{j}" for j in range(len(vector)))
        header.append(f"    {unpack}, = _np.asarray(x{k}, dtype=float).tolist()")
    body = [f"    out = _np.zeros({expressions.shape!r})", *lines, *assignments, "    return out"]
    namespace = {"_m": math, "_np": np}
    exec("\n".join(header + body), namespace)  # noqa: S102 (code generated above, no input)
    return namespace[name]


# --------------------------------------------------------------------- open chain
@dataclass(frozen=True)
class BodyParameters:
    """Drake's inertial parameters of one body, as symbols: m, p (COM), G (unit inertia)."""

    body: str
    mass: symbolic.Variable
    com: np.ndarray  # 3 Variables, p_BoBcm_B
    unit_inertia: np.ndarray  # 6 Variables: Gxx, Gyy, Gzz, Gxy, Gxz, Gyz about Bo, in B


class OpenChainRegressor:
    """``Y_O(q, v, a, u)`` with ``M_O(q) a + C_O(q, v) u - tau_g(q) = Y_O theta``.

    Args:
        plant: finalized open-chain plant (no constraints), q = v. Its gravity field is the
            one the regressor models.

    Attributes:
        lumped_parameters: the lumped parameters as expressions in the bodies' symbols.
        parameter_names: their text (e.g. ``"(m_link12 * p_link12(0))"``).
        num_parameters: p, the number of lumped parameters.
    """

    def __init__(self, plant: MultibodyPlant):
        if plant.num_positions() != plant.num_velocities():
            raise ValueError("OpenChainRegressor needs q = v (revolute or prismatic joints only)")
        symbolic_plant = plant.ToSymbolic()
        context = symbolic_plant.CreateDefaultContext()
        n = symbolic_plant.num_positions()
        self._num_positions = n
        self._bodies: list[BodyParameters] = []
        variables = []
        for k in range(symbolic_plant.num_bodies()):
            body = symbolic_plant.get_body(BodyIndex(k))
            if body.index() == symbolic_plant.world_body().index():
                continue
            name = body.name()
            m = symbolic.Variable(f"m_{name}")
            p = symbolic.MakeVectorVariable(3, f"p_{name}")
            G = symbolic.MakeVectorVariable(6, f"G_{name}")
            self._bodies.append(BodyParameters(name, m, p, G))
            variables += [m, *p, *G]
            inertia = SpatialInertia_[symbolic.Expression](
                m, p, UnitInertia_[symbolic.Expression](*G), skip_validity_check=True
            )
            body.SetSpatialInertiaInBodyFrame(context, inertia)
        q = symbolic.MakeVectorVariable(n, "q")
        v = symbolic.MakeVectorVariable(n, "v")
        a = symbolic.MakeVectorVariable(n, "a")
        u = symbolic.MakeVectorVariable(n, "u")
        symbolic_plant.SetPositions(context, q)
        forces = MultibodyForces_[symbolic.Expression](symbolic_plant)
        zero = np.full(n, symbolic.Expression(0.0))

        def inverse_dynamics(velocity, acceleration):
            symbolic_plant.SetVelocities(context, velocity)
            return symbolic_plant.CalcInverseDynamics(context, acceleration, forces)

        # ID(v, a) = M a + C(v) v (Drake's inverse dynamics without force elements, so
        # without gravity or joint damping: gravity is added here, damping is not modelled).
        # numpy's object loops over Expressions raise spurious floating-point flags.
        with np.errstate(invalid="ignore"):
            f = inverse_dynamics(zero, a) + 0.25 * (
                inverse_dynamics(v + u, zero) - inverse_dynamics(v - u, zero)
            )
            f = f - symbolic_plant.CalcGravityGeneralizedForces(context)
        W, alpha, w0 = symbolic.DecomposeLumpedParameters(f, variables)
        for k, residual in enumerate(w0):
            if not _is_zero(residual):
                raise ValueError(
                    f"OpenChainRegressor: row {k} has a parameter-free part {residual}; the "
                    "plant has forces the regressor does not model"
                )
        self.lumped_parameters = np.asarray(alpha, dtype=object)
        self.parameter_names = [e.to_string() for e in self.lumped_parameters]
        self.num_parameters = len(self.lumped_parameters)
        self._W = compile_expressions(np.asarray(W), [q, v, a, u], "open_chain_regressor")

    @property
    def num_positions(self) -> int:
        return self._num_positions

    @property
    def bodies(self) -> list[BodyParameters]:
        return list(self._bodies)

    def __call__(self, q, v, a, u) -> np.ndarray:
        """Y_O at positions q, velocity v, acceleration a and Coriolis argument u (n x p)."""
        return self._W(q, v, a, u)

    def theta_of(self, plant: MultibodyPlant, context) -> np.ndarray:
        """The lumped parameters of the bodies' inertias in ``context`` of ``plant``.

        ``plant`` must have bodies of the same names (e.g. the same URDF with other inertias).
        """
        env = {}
        for b in self._bodies:
            M = plant.GetBodyByName(b.body).CalcSpatialInertiaInBodyFrame(context)
            G = M.get_unit_inertia()
            values = [M.get_mass(), *M.get_com(), *G.get_moments(), *G.get_products()]
            for variable, value in zip([b.mass, *b.com, *b.unit_inertia], values, strict=True):
                env[variable] = float(value)
        return np.array([e.Evaluate(env) for e in self.lumped_parameters])


# --------------------------------------------------------------------- closed chain
@dataclass(frozen=True)
class RegressorColumns:
    """Which columns the active-joint regressor has beyond the inertial ones."""

    friction: bool = False  # Coulomb tanh(v / eps) and viscous v, per active joint
    friction_sign_width_rad_s: float = 0.01  # rad/s, eps of the Coulomb column's tanh
    bias: bool = False  # a constant 1 per active joint

    def validate(self) -> None:
        w = self.friction_sign_width_rad_s
        if not (np.isfinite(w) and w > 0):
            raise ValueError(
                f"friction_sign_width_rad_s = {w!r}: expected a finite width > 0 rad/s"
            )


class ActiveJointRegressor:
    """``Y_a(q, v, v_r, vdot_r)`` of a closed chain: ``Y_a theta = Ma vdot_r + Ca v_r + Ga``.

    Args:
        dynamics: the active-joint dynamics whose ``Psi`` (kinematics only; its parameters do
            not enter) and open-chain plant the regressor uses.
        columns: the optional friction and bias columns.

    Column layout: the ``p`` lumped inertial parameters of :class:`OpenChainRegressor`, then
    (if ``columns.friction``) Na Coulomb and Na viscous columns, then (if ``columns.bias``)
    Na constant columns; :attr:`parameter_names` names each.
    """

    def __init__(self, dynamics: ActiveJointDynamics, columns: RegressorColumns | None = None):
        self.columns = columns if columns is not None else RegressorColumns()
        self.columns.validate()
        self.dynamics = dynamics
        self.open_chain = OpenChainRegressor(dynamics.plant)
        na = dynamics.num_active
        self.num_active = na
        names = list(self.open_chain.parameter_names)
        self.num_inertial = len(names)
        if self.columns.friction:
            names += [f"coulomb_Nm[{i}]" for i in range(na)]
            names += [f"viscous_Nms[{i}]" for i in range(na)]
        if self.columns.bias:
            names += [f"bias_Nm[{i}]" for i in range(na)]
        self.parameter_names = names
        self.num_parameters = len(names)
        self._eps = float(self.columns.friction_sign_width_rad_s)

    def __call__(
        self, q_a, v_a, v_r, vdot_r, *, ws: DynamicsWorkspace | None = None
    ) -> np.ndarray:
        """Y_a (Na x p) at the state (q_a, v_a) for the reference motion (v_r, vdot_r).

        ``ws``: the dynamics workspace to evaluate in (default: the dynamics' own).
        """
        ws = ws or self.dynamics.default_workspace
        psi, q_O, v_O, psi_dot, Y = self._state_terms(q_a, v_a, ws)
        v_r = np.asarray(v_r, dtype=float)
        a_O = psi @ np.asarray(vdot_r, dtype=float)
        a_O += psi_dot @ v_r
        Y[:, : self.num_inertial] = psi.T @ self.open_chain(q_O, v_O, a_O, psi @ v_r)
        return Y.copy()

    def _state_terms(self, q_a, v_a, ws: DynamicsWorkspace):
        """(Psi, q_O, v_O, Psidot as a matrix, Y with its (q, v)-only columns filled).

        They depend on the state alone (kinematics, no parameters), so they are kept in the
        workspace for repeated calls at one state: the integrator's stages between two steps
        of a discrete plant see the same (q, v) and new (v_r, vdot_r).
        """
        q_a = np.asarray(q_a, dtype=float)
        v_a = np.asarray(v_a, dtype=float)
        key = (id(self), q_a.tobytes() + v_a.tobytes())
        memo = ws.memo.get("regressor_state")
        if memo is not None and memo[0] == key:
            return memo[1]
        dyn = self.dynamics
        psi = dyn.psi(q_a, ws=ws).copy()
        q_O = dyn.set_positions(q_a, ws=ws)
        # Psidot(v) is linear in its argument: one column per active direction
        psi_dot = np.column_stack(
            [dyn.psi_dot_times(q_a, v_a, e, ws=ws) for e in np.eye(self.num_active)]
        )
        Y = np.zeros((self.num_active, self.num_parameters))
        na, k = self.num_active, self.num_inertial
        if self.columns.friction:
            Y[:, k : k + na] = np.diag(np.tanh(v_a / self._eps))
            Y[:, k + na : k + 2 * na] = np.diag(v_a)
            k += 2 * na
        if self.columns.bias:
            Y[:, k : k + na] = np.eye(na)
        value = (psi, q_O, psi @ v_a, psi_dot, Y)
        ws.memo["regressor_state"] = (key, value)
        return value

    def theta_of(
        self,
        model,
        *,
        coulomb_Nm: Sequence[float] | float = 0.0,
        viscous_Nms: Sequence[float] | float = 0.0,
        bias_Nm: Sequence[float] | float = 0.0,
    ) -> np.ndarray:
        """The parameter vector of ``model`` (a FiveBar or an ActiveJointDynamics).

        The inertial part is read from the model's plant context (e.g. the nominal model's
        scaled COMs); the friction and bias parts are the given values (per joint or one for
        all), used only when the regressor has those columns.
        """
        dyn = getattr(model, "dynamics", model)
        theta = [self.open_chain.theta_of(dyn.plant, dyn.context)]
        na = self.num_active
        if self.columns.friction:
            theta += [np.broadcast_to(np.asarray(coulomb_Nm, dtype=float), (na,))]
            theta += [np.broadcast_to(np.asarray(viscous_Nms, dtype=float), (na,))]
        if self.columns.bias:
            theta += [np.broadcast_to(np.asarray(bias_Nm, dtype=float), (na,))]
        return np.concatenate(theta)


def theta_of(model, columns: RegressorColumns | None = None, **values) -> np.ndarray:
    """The lumped parameter vector of ``model`` (e.g. ``FiveBar.paper(com_scale=0.9)``).

    Builds an :class:`ActiveJointRegressor` of the model (a few tens of ms); ``values`` are
    the friction / bias parameters of :meth:`ActiveJointRegressor.theta_of`.
    """
    return ActiveJointRegressor(getattr(model, "dynamics", model), columns).theta_of(
        model, **values
    )
