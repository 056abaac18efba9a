"""Regressor of a closed chain's active-joint dynamics, linear in lumped inertial parameters.

The open chain's inverse dynamics are linear in each body's inertial parameters. With the
bilinear (Christoffel) Coriolis form ``C_O(q, v) u`` of :mod:`drake_rbfn.mechanisms.dynamics`,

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
of :class:`~drake_rbfn.mechanisms.dynamics.ActiveJointDynamics` (``Ca w = Psi^T M_O Psidot w +
Psi^T C_O(Psi v) Psi w``; ``Psidot(v) w`` from the constraint bias acceleration). Nothing here
is specific to the five-bar; gravity is included (zero for the five-bar, which moves in the
horizontal plane).

Optional columns after the inertial ones, per active joint ``i`` (in this order):

* Coulomb friction ``tanh(v_i / eps)`` and viscous friction ``v_i`` (parameters: the
  friction coefficients, N m and N m s/rad, the model of :class:`JointFriction`);
* a constant ``1`` (parameter: a constant torque, N m, e.g. minus a constant disturbance).

For deep or branched chains (the Delta) the symbolic expressions swell beyond use (their
build time grows about twenty-fold with each level of the tree: :class:`TreeShape`);
:class:`BodyRegressor` computes the same ``Y_O theta`` numerically, body by body, with
numerically lumped (base) parameters. ``ActiveJointRegressor(method="auto")`` takes the
symbolic route where its estimated build time is within :data:`SYMBOLIC_BUDGET_S`.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake import symbolic
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    BodyIndex,
    JacobianWrtVariable,
    JointIndex,
    ModelInstanceIndex,
    MultibodyForces_,
    SpatialInertia_,
    UnitInertia_,
)

from . import regressor_cache
from .dynamics import ActiveJointDynamics, DynamicsWorkspace


# --------------------------------------------------------------------- expression compiler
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
    return compile_source("\n".join(header + body), name)


def compile_source(source: str, name: str):
    """The function ``name`` defined by ``source`` (straight-line float arithmetic written
    by :func:`compile_expressions`, kept as ``function.source`` so it can be stored)."""
    namespace = {"_m": math, "_np": np}
    exec(source, namespace)  # noqa: S102 (code generated by compile_expressions, no input)
    function = namespace[name]
    function.source = source
    return function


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
        # theta(m, p, G): the lumped parameters as compiled arithmetic of the bodies' values
        # (m, p, G per body, in plant order), the same code whether built or read back
        self._theta = compile_expressions(self.lumped_parameters, [np.array(variables)],
                                          "lumped_parameters")

    @classmethod
    def from_cache(cls, plant: MultibodyPlant, data: dict) -> OpenChainRegressor:
        """The route rebuilt from :meth:`to_cache`'s data without the symbolic build: ``W``
        and ``theta(m, p, G)`` compiled from their stored source (the code a build makes)."""
        self = cls.__new__(cls)
        self._num_positions = plant.num_positions()
        self._bodies = None
        self.lumped_parameters = None
        self.parameter_names = list(data["parameter_names"])
        self.num_parameters = len(self.parameter_names)
        self._W = compile_source(str(data["source"]), "open_chain_regressor")
        self._theta = compile_source(str(data["theta_source"]), "lumped_parameters")
        return self

    def to_cache(self, plant: MultibodyPlant) -> dict:
        """What :meth:`from_cache` needs: the names and the two compiled functions' source."""
        return {"parameter_names": list(self.parameter_names), "source": self._W.source,
                "theta_source": self._theta.source}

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
        world = plant.world_body().index()
        values = []
        for k in range(plant.num_bodies()):
            if k == world:
                continue
            M = plant.get_body(BodyIndex(k)).CalcSpatialInertiaInBodyFrame(context)
            G = M.get_unit_inertia()
            values += [M.get_mass(), *M.get_com(), *G.get_moments(), *G.get_products()]
        return self._theta(np.array(values, dtype=float))


# --------------------------------------------------------------------- the open chain's tree
def robot_name(plant: MultibodyPlant) -> str:
    """The plant's model instance names (the URDFs' robot names), for messages."""
    names = [
        plant.GetModelInstanceName(ModelInstanceIndex(k))
        for k in range(2, plant.num_model_instances())  # 0, 1: world, default
    ]
    return ", ".join(names) or "the plant"


# The symbolic route's build time, estimated from the tree: each body costs a term that grows
# geometrically with its depth (velocities between it and the world), since the expanded
# Newton-Euler expressions multiply one sine/cosine pair per joint below it, and the faster
# the fewer exact zeros the frames keep (TreeShape.frames). Calibrated by timing
# OpenChainRegressor (one core, Drake 1.x): "planar" serial chains of depth 1-4 took 0.006,
# 0.026, 0.58, 11 s (x20 a level); "spatial" ones (axes z, y, x) of depth 2, 3 0.08, 2.5 s
# (x40); "turned" ones (Y-up part frames, turned 1.5708 rad about x) of depth 2, 3 0.04,
# 19 s (x110 at depth 3); the five-bar 0.03 s (estimated 0.06 s), the 3-RRR 0.38 s (0.69 s),
# the three-loop linkage of tests/test_foreign_robots.py (depth 4) 12 s with world-aligned
# part frames (13 s) and not done in 15 min with its CAD frames (2e3 s); the Delta (depth 5,
# turned) not done in 10 min (2e5 s). The estimate ranks trees; it is no stopwatch.
SYMBOLIC_SECONDS_PER_TERM = 1.5e-3  # s, a body at depth 1
SYMBOLIC_GROWTH = {"planar": 20.0, "spatial": 40.0, "turned": 110.0}  # per level of depth


def _frames_class(motions, translational, rotations) -> str:
    """``"planar"``: every revolute axis exactly along one world axis, every translation
    normal to it, every body frame turned about it only; ``"spatial"``: every axis and frame
    along world axes (entries exactly 0 or +-1); ``"turned"``: otherwise. Exact zeros are
    what keeps the symbolic expressions small: a frame turned by a rounded 90 degrees keeps
    its 6e-17 cosine as a term."""
    for k in range(3):
        others = [i for i in range(3) if i != k]
        if all((motion[k] == 0.0) if slides else not np.any(motion[others])
               for motion, slides in zip(motions, translational, strict=True)) and all(
                not np.any(R[k, others]) and not np.any(R[others, k]) for R in rotations):
            return "planar"
    unit = [np.count_nonzero(m) == 1 for m in motions]
    signed = [np.all(np.isin(R, (-1.0, 0.0, 1.0))) for R in rotations]
    return "spatial" if all(unit) and all(signed) else "turned"


@dataclass(frozen=True)
class TreeShape:
    """What the regressor routes need of an open chain's tree: its shape and its scales.

    Attributes:
        depths: per body (world excluded, plant order), the velocities between it and the
            world.
        frames: ``"planar"``, ``"spatial"`` or ``"turned"``, the joint axes and body frames
            at the default positions (:func:`_frames_class`).
        translational: per velocity, True where it translates its body (m, m/s) rather than
            turning it (rad, rad/s).
        length_scale_m: the robot's size: the largest distance between two of the world
            origin, the body origins and the centres of mass at the default positions (1 m if
            all coincide).
        rate_rad_s: the rate of its random states: ``sqrt(|g| / length_scale_m)`` (gravity
            and inertia terms of one size), 1 rad/s without gravity.
    """

    depths: tuple[int, ...]
    frames: str
    translational: np.ndarray
    length_scale_m: float
    rate_rad_s: float

    @classmethod
    def of(cls, plant: MultibodyPlant) -> TreeShape:
        context = plant.CreateDefaultContext()
        world = plant.world_body().index()
        inboard = {}  # body index -> (parent body index, its inboard joint)
        for k in range(plant.num_joints()):
            joint = plant.get_joint(JointIndex(k))
            inboard[joint.child_body().index()] = (joint.parent_body().index(), joint)
        depth_of = {world: 0}

        def depth(index) -> int:
            if index not in depth_of:
                parent, joint = inboard[index]
                depth_of[index] = depth(parent) + joint.num_velocities()
            return depth_of[index]

        bodies = [plant.get_body(BodyIndex(k)) for k in range(plant.num_bodies()) if k != world]
        depths = tuple(depth(b.index()) for b in bodies)
        n = plant.num_velocities()
        translational = np.zeros(n, dtype=bool)
        motions = []  # per velocity: the unit axis (revolute) or direction (translational)
        frame_W = plant.world_frame()
        for _, joint in inboard.values():
            if joint.num_velocities() == 0:
                continue
            J = plant.CalcJacobianSpatialVelocity(
                context, JacobianWrtVariable.kV, joint.child_body().body_frame(), np.zeros(3),
                frame_W, frame_W,
            )
            for i in range(joint.velocity_start(), joint.velocity_start() + joint.num_velocities()):
                w, v = J[:3, i], J[3:, i]
                translational[i] = not np.any(w)
                motions.append(v if translational[i] else w)
        rotations = [plant.EvalBodyPoseInWorld(context, b).rotation().matrix() for b in bodies]
        frames = _frames_class(motions, translational, rotations)
        points = [np.zeros(3)]
        for b in bodies:
            X_WB = plant.EvalBodyPoseInWorld(context, b)
            points += [X_WB.translation(), X_WB @ b.CalcCenterOfMassInBodyFrame(context)]
        points = np.array(points)
        size = max(np.linalg.norm(points - point, axis=1).max() for point in points)
        size = float(size) if size > 0 else 1.0
        g = float(np.linalg.norm(plant.gravity_field().gravity_vector()))
        rate = math.sqrt(g / size) if g > 0 else 1.0
        return cls(depths, frames, translational, size, rate)

    @property
    def max_depth(self) -> int:
        return max(self.depths, default=0)

    def symbolic_build_estimate_s(self) -> float:
        """Estimated seconds for :class:`OpenChainRegressor` (see the calibration above)."""
        growth = SYMBOLIC_GROWTH[self.frames]
        terms = sum(growth ** (d - 1) for d in self.depths if d > 0)
        return SYMBOLIC_SECONDS_PER_TERM * terms

    def describe(self) -> str:
        return f"{len(self.depths)} bodies, depth {self.max_depth}, {self.frames} frames"

    def random_state(self, rng: np.random.Generator):
        """``(q, v, a, u)`` at the robot's scales: angles uniform in [-pi, pi], translations in
        [-L, L]; rates N(0, w), accelerations N(0, w^2) (times L where translational)."""
        n = self.translational.size
        unit = np.where(self.translational, self.length_scale_m, 1.0)
        q = np.where(self.translational, self.length_scale_m, np.pi) * rng.uniform(-1.0, 1.0, n)
        w = self.rate_rad_s
        v, a, u = rng.normal(size=(3, n)) * unit * np.array([[w], [w * w], [w]])
        return q, v, a, u


# --------------------------------------------------------------------- open chain, per body
RAW_PARAMETERS_PER_BODY = 10  # m, m p (3), m G (6): the entries of the spatial inertia


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _inertia_times(w: np.ndarray) -> np.ndarray:
    """L(w) (3 x 6) with J w = L(w) (Jxx, Jyy, Jzz, Jxy, Jxz, Jyz) for a symmetric J."""
    x, y, z = w
    return np.array(
        [[x, 0.0, 0.0, y, z, 0.0], [0.0, y, 0.0, x, 0.0, z], [0.0, 0.0, z, 0.0, x, y]]
    )


def body_wrench_regressor(V: np.ndarray, A: np.ndarray) -> np.ndarray:
    """K (6 x 10) with the wrench ``[n; f] = K pi`` a body needs for the motion (V, A).

    V = [w; v_o] and A = [alpha; a_o] are the body's spatial velocity and acceleration in the
    world, expressed in the body frame B; pi = (m, m p, m G) its inertia about Bo in B (G's
    moments then products, Drake's order); the wrench is about Bo, in B (Newton-Euler):
    ``n = J alpha + w x (J w) + h x a_o``, ``f = m a_o + alpha x h + w x (w x h)``.
    """
    w, alpha, a_o = V[:3], A[:3], A[3:]
    K = np.zeros((6, RAW_PARAMETERS_PER_BODY))
    K[3:, 0] = a_o
    K[:3, 1:4] = -_skew(a_o)
    sw = _skew(w)
    K[3:, 1:4] = _skew(alpha) + sw @ sw
    K[:3, 4:] = _inertia_times(alpha) + sw @ _inertia_times(w)
    return K


class BodyRegressor:
    """``Y_O(q, v, a, u)`` of :class:`OpenChainRegressor` computed numerically, body by body.

    The open chain's generalized force is ``sum_b J_b^T K_b(V_b, A_b) pi_b`` with each body's
    Jacobian ``J_b``, Newton-Euler wrench regressor ``K_b`` (:func:`body_wrench_regressor`)
    and raw parameters ``pi_b = (m, m p, m G)``: the products that the symbolic route's
    lumped parameters are sums of. The terms: ``M a`` from ``A = J a``, ``-tau_g`` from the
    gravity acceleration ``-g`` added to ``A`` (d'Alembert), ``C_O(v) u`` by the polarisation
    ``(b(v + u) - b(v - u)) / 4`` of the bias terms at ``V = J w``, ``A = Jdot(w) w``.

    The raw columns are linearly dependent (parameters the dynamics do not see, or see only in
    sums). They are lumped numerically (:func:`lump_columns`) from the raw regressor at
    ``num_samples`` random states drawn at the robot's own scales (:class:`TreeShape`): the
    columns that are round-off (structurally zero) are dropped, the others normalised, and a
    QR of them in a fixed order (bodies by depth, proximal first; each body's m, m p, m G)
    keeps the first independent ("base") columns; every other column is their combination,
    ``Y_rest = Y_base beta``. The base set follows from the structure, not from the sampled
    values, so the parameters keep their meaning (names, learning rates) across seeds. Then
    ``Y_raw pi = Y_base theta`` with ``theta = pi_base + beta pi_rest``: the base parameters
    (the fewest that the open chain's dynamics determine; the symbolic route's may be more,
    and differ). The lumping is then checked at as many fresh states (seed ``seed + 1``),
    each dependent column to :data:`LUMPING_CHECK_TOLERANCE` of its own terms' scale; a
    failure is a one-line ``ValueError`` naming the robot and the worst column.

    The columns do not depend on the inertias (light bodies change nothing) but on lengths
    and rates: the states are drawn at the robot's scales and the round-off test is made on
    columns over their length powers (m: L^2, m p: L, m G: 1), rows in N m. Round-off columns
    appear where a body frame is turned by a non-exact angle (a Delta arm at 120 degrees,
    CAD frames at 90): normalised by their own norms they would look independent.

    Evaluation uses one plant context of its own (not for concurrent use). Built in 0.1 s on
    the 13-DoF Delta (59 base parameters of 90), whose symbolic expressions take minutes to
    add and longer to decompose; an evaluation costs Drake's Jacobians (kept per q) and two
    bias-acceleration passes.

    Args:
        plant: finalized open-chain plant (no constraints), q = v.
        num_samples: states to lump at (default ``2 (10 bodies // n + 1)``, about twice as
            many rows as raw columns), and as many to check at.
        seed: of the lumping's states (the check's: ``seed + 1``).
        name: the robot's name in messages (default: the plant's model instance names).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        *,
        num_samples: int | None = None,
        seed: int = 0,
        name: str = "",
    ):
        self._setup(plant, name)
        n = self._num_positions
        shape = self.shape
        raw_names = self.raw_parameter_names
        p_raw = len(raw_names)
        if num_samples is None:
            num_samples = 2 * (p_raw // n + 1)
        if num_samples < 1:
            raise ValueError(f"BodyRegressor num_samples = {num_samples}: expected >= 1")
        # rows in N m (a translational joint's force x the length scale); each column over
        # its length power (m: L^2, m p: L, m G: 1), so that round-off columns show as such
        row_scale = np.where(shape.translational, shape.length_scale_m, 1.0)
        length_power = np.array([2.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        column_scale = shape.length_scale_m ** np.tile(length_power, len(self._bodies))

        def sample(seed_k: int) -> np.ndarray:
            rng = np.random.default_rng(seed_k)
            rows = [row_scale[:, None] * self.raw(*shape.random_state(rng))
                    for _ in range(num_samples)]
            return np.vstack(rows)

        # proximal bodies first: a distal body's parameters that the dynamics see only in
        # sums with a proximal one's are lumped into the proximal one's (the classical base
        # parameters' regrouping), whatever the sampled states
        by_depth = sorted(range(len(self._bodies)), key=lambda k: shape.depths[k])
        order = [RAW_PARAMETERS_PER_BODY * k + i for k in by_depth
                 for i in range(RAW_PARAMETERS_PER_BODY)]
        base, self.lumping, zero = lump_columns(sample(seed), column_scale, order)
        ratio = lumping_errors(sample(seed + 1), column_scale, base, self.lumping, zero)
        worst = int(np.argmax(ratio))
        if ratio[worst] > 1.0:
            what = "round-off" if zero[worst] else "a combination of the base columns"
            tolerance = LUMPING_CHECK_ZERO if zero[worst] else LUMPING_CHECK_TOLERANCE
            raise ValueError(
                f"BodyRegressor ({self.name}): the lumping does not hold at fresh states: "
                f"column {raw_names[worst]} was taken for {what} but is off by "
                f"{ratio[worst] * tolerance:.1e} of its scale (tolerance {tolerance:.0e}); "
                f"the {num_samples} sampled states may not excite the dynamics (num_samples)"
            )
        self.base_columns = np.array(base)
        self.zero_columns = np.flatnonzero(zero)
        self.parameter_names = [
            " + ".join(
                (raw_names[j] if c == 1.0 else f"{float(c)!r} * {raw_names[j]}")
                for j, c in enumerate(row)
                if c != 0.0
            )
            for row in self.lumping
        ]
        self.num_parameters = len(base)

    def _setup(self, plant: MultibodyPlant, name: str) -> None:
        """What evaluation needs (the plant, a context of its own, the bodies, the raw
        parameters' names, the tree's shape); the lumping comes after."""
        if plant.num_positions() != plant.num_velocities():
            raise ValueError("BodyRegressor needs q = v (revolute or prismatic joints only)")
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._frames_memo = None  # (q bytes, per-body Jacobians and rotations)
        self._num_positions = plant.num_positions()
        self.name = name or robot_name(plant)
        world = plant.world_body().index()
        self._bodies = [
            plant.get_body(BodyIndex(k)) for k in range(plant.num_bodies()) if k != world
        ]
        self._body_indices = [int(b.index()) for b in self._bodies]
        self._gravity = np.concatenate([np.zeros(3), plant.gravity_field().gravity_vector()])
        raw_names = []
        for b in self._bodies:
            m = f"m_{b.name()}"
            raw_names += [m] + [f"({m} * p_{b.name()}({i}))" for i in range(3)]
            raw_names += [f"({m} * G_{b.name()}({i}))" for i in range(6)]
        self.raw_parameter_names = raw_names
        self.shape = TreeShape.of(plant)

    @property
    def num_positions(self) -> int:
        return self._num_positions

    def raw(self, q, v, a, u) -> np.ndarray:
        """The raw regressor (n x 10 per body): ``Y_raw pi = M a + C_O(v) u - tau_g``."""
        plant, context = self._plant, self._context
        q = np.asarray(q, dtype=float)
        v, a, u = (np.asarray(x, dtype=float) for x in (v, a, u))
        frames = self._frames_at(q)
        biases = []
        for w in (v + u, v - u):
            plant.SetVelocities(context, w)
            accelerations = plant.CalcSpatialAccelerationsFromVdot(context, np.zeros(len(v)))
            biases.append((w, accelerations))
        Y = np.zeros((self._num_positions, RAW_PARAMETERS_PER_BODY * len(self._bodies)))
        for k, (JB, RT6) in enumerate(frames):
            K = body_wrench_regressor(np.zeros(6), JB @ a - RT6 @ self._gravity)
            for sign, (w, accelerations) in zip((0.25, -0.25), biases, strict=True):
                A = RT6 @ accelerations[self._body_indices[k]].get_coeffs()
                K += sign * body_wrench_regressor(JB @ w, A)
            Y[:, RAW_PARAMETERS_PER_BODY * k : RAW_PARAMETERS_PER_BODY * (k + 1)] = JB.T @ K
        return Y

    def _frames_at(self, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per body at positions q (kept for repeated calls at one q): the Jacobian of V_WB
        expressed in B (6 x n) and blockdiag(R_WB^T, R_WB^T), which re-expresses W in B."""
        key = q.tobytes()
        if self._frames_memo is not None and self._frames_memo[0] == key:
            return self._frames_memo[1]
        plant, context = self._plant, self._context
        plant.SetPositions(context, q)
        world = plant.world_frame()
        frames = []
        for b in self._bodies:
            J = plant.CalcJacobianSpatialVelocity(
                context, JacobianWrtVariable.kV, b.body_frame(), np.zeros(3), world, world
            )
            RT6 = np.zeros((6, 6))
            RT6[:3, :3] = RT6[3:, 3:] = plant.EvalBodyPoseInWorld(context, b).rotation().matrix().T
            frames.append((RT6 @ J, RT6))
        self._frames_memo = (key, frames)
        return frames

    def __call__(self, q, v, a, u) -> np.ndarray:
        """Y_O at positions q, velocity v, acceleration a and Coriolis argument u (n x p)."""
        return self.raw(q, v, a, u)[:, self.base_columns]

    def raw_parameters(self, plant: MultibodyPlant, context) -> np.ndarray:
        """pi of the bodies' inertias in ``context`` of ``plant`` (bodies of the same names)."""
        return raw_parameters_of(plant, context, [b.name() for b in self._bodies])

    @classmethod
    def from_cache(cls, plant: MultibodyPlant, data: dict, *, name: str = "") -> BodyRegressor:
        """The route rebuilt from :meth:`to_cache`'s data without sampling the lumping."""
        self = cls.__new__(cls)
        self._setup(plant, name)
        self.base_columns = np.asarray(data["base_columns"], dtype=int)
        self.lumping = np.asarray(data["lumping"], dtype=float)
        self.zero_columns = np.asarray(data["zero_columns"], dtype=int)
        self.parameter_names = list(data["parameter_names"])
        self.num_parameters = len(self.base_columns)
        return self

    def to_cache(self, plant: MultibodyPlant) -> dict:
        """What :meth:`from_cache` needs: the base columns, the lumping, the names."""
        return {"base_columns": self.base_columns, "lumping": self.lumping,
                "zero_columns": self.zero_columns, "parameter_names": list(self.parameter_names)}

    def theta_of(self, plant: MultibodyPlant, context) -> np.ndarray:
        """The lumped parameters of the bodies' inertias in ``context`` of ``plant``."""
        return self.lumping @ self.raw_parameters(plant, context)


def raw_parameters_of(plant: MultibodyPlant, context, body_names=None) -> np.ndarray:
    """pi = (m, m p, m G) of each body (world excluded, plant order, or ``body_names``) in
    ``context``, concatenated: the raw parameters of :class:`BodyRegressor`."""
    if body_names is None:
        world = plant.world_body().index()
        body_names = [plant.get_body(BodyIndex(k)).name() for k in range(plant.num_bodies())
                      if k != world]
    rows = []
    for name in body_names:
        M = plant.GetBodyByName(name).CalcSpatialInertiaInBodyFrame(context)
        G = M.get_unit_inertia()
        m = M.get_mass()
        rows.append(m * np.concatenate([[1.0], M.get_com(), G.get_moments(), G.get_products()]))
    return np.concatenate(rows)


# --------------------------------------------------------------------- lumping
# Thresholds of the per-body lumping (dimensionless), each in a gap of many decades. On the
# shipped robots and the test robots of tests/test_foreign_robots.py, exact dependencies
# leave |R_jj| <= 5e-15 of the normalised columns and the kept ones have >= 0.2; round-off
# columns are <= 1e-17 of the largest (L-scaled), live ones >= 3e-12 (a CAD frame's cos^2 of
# a rounded 90 degrees, 1.3e-11; otherwise >= 5e-4). A direction below the rank tolerance is
# lumped, which changes Y theta by at most that fraction of the column's share; the checks
# at fresh states are 100 times looser than the decisions, so no borderline column fails.
LUMPING_RANK_TOLERANCE = 1e-9  # |R_kk| / |R_00| of the normalised columns' QR
LUMPING_ZERO_TOLERANCE = 1e-12  # RMS of a column (L-scaled) / the largest: round-off, zero
LUMPING_CHECK_TOLERANCE = 1e-7  # a dependent column's residual at fresh states / its scale
LUMPING_CHECK_ZERO = 1e-10  # a zero column's RMS at fresh states / the largest


def independent_columns(A: np.ndarray, order: Sequence[int], tolerance: float) -> list[int]:
    """The columns of ``A`` (each of unit norm) that a QR in the given column order keeps.

    Column ``j`` is kept when its distance from the span of the columns kept before it (the
    ``|R_jj|`` of a QR of those columns; Gram-Schmidt twice, which is orthogonal to working
    precision) exceeds ``tolerance`` (times ``|R_00| = 1``), else it is a combination of
    them. The order, not the sampled values, decides which of several interchangeable
    columns is kept.
    """
    A = np.asarray(A, dtype=float)
    Q = np.zeros((A.shape[0], 0))
    chosen: list[int] = []
    for j in order:
        r = A[:, j] - Q @ (Q.T @ A[:, j])
        r -= Q @ (Q.T @ r)
        size = float(np.linalg.norm(r))
        if size > tolerance:
            chosen.append(int(j))
            Q = np.column_stack([Q, r / size])
    return chosen


def lump_columns(
    samples: np.ndarray,
    column_scale: np.ndarray,
    order: Sequence[int] | None = None,
    *,
    rank_tolerance: float = LUMPING_RANK_TOLERANCE,
    zero_tolerance: float = LUMPING_ZERO_TOLERANCE,
) -> tuple[list[int], np.ndarray, np.ndarray]:
    """``(base, L, zero)`` with ``samples ~= samples[:, base] @ L`` (base parameters
    ``theta = L pi``).

    ``samples`` (rows x p) are a regressor at random states; ``column_scale`` (p) the factor
    that makes each column dimensionless (e.g. a length power). A column whose RMS over that
    factor is at most ``zero_tolerance`` times the largest is round-off (``zero``; its column
    of ``L`` is 0). The others are divided by their own norms and a QR in ``order`` (default
    the columns' own; :func:`independent_columns`, ``rank_tolerance``) picks the base, the
    first independent columns in that order; each remaining column is the least-squares
    combination ``beta`` of the base ones (``L[:, base] = I``,
    ``L[:, rest] = beta``, coefficients below 1e-12 of the normalised columns' set to 0: the
    round-off of structurally absent terms).
    """
    samples = np.asarray(samples, dtype=float)
    p = samples.shape[1]
    rms = np.sqrt(np.mean((samples / column_scale) ** 2, axis=0))
    zero = rms <= zero_tolerance * rms.max()
    live = np.flatnonzero(~zero)
    if live.size == 0:  # no column at all: nothing to lump
        return [], np.zeros((0, p)), np.ones(p, dtype=bool)
    norms = np.linalg.norm(samples[:, live], axis=0)
    A = samples[:, live] / norms
    position = {j: k for k, j in enumerate(live)}
    order = range(p) if order is None else order
    chosen = sorted(independent_columns(A, [position[j] for j in order if j in position],
                                        rank_tolerance))
    base = live[chosen]
    rest_local = np.setdiff1d(np.arange(live.size), chosen)
    beta = np.linalg.lstsq(A[:, chosen], A[:, rest_local], rcond=None)[0]
    beta[np.abs(beta) < 1e-12] = 0.0
    beta *= norms[rest_local][None, :] / norms[chosen][:, None]  # back to the raw columns
    L = np.zeros((len(base), p))
    L[:, base] = np.eye(len(base))
    L[:, live[rest_local]] = beta
    return base.tolist(), L, zero


def lumping_errors(
    samples: np.ndarray,
    column_scale: np.ndarray,
    base: Sequence[int],
    L: np.ndarray,
    zero: np.ndarray,
) -> np.ndarray:
    """Per column, how far ``samples ~= samples[:, base] @ L`` misses, over its tolerance
    (> 1: the lumping does not hold at these states).

    A dependent column's residual is measured against its terms' scale,
    ``|y_j| + sum_i |L_ij| |y_base_i|`` (so a small column that is a difference of large
    ones is not judged by its own size), over :data:`LUMPING_CHECK_TOLERANCE`; a zero column's
    RMS (over ``column_scale``) against the largest, over :data:`LUMPING_CHECK_ZERO`; a base
    column is exact (0).
    """
    samples = np.asarray(samples, dtype=float)
    Y_base = samples[:, list(base)]
    norms = np.linalg.norm(samples, axis=0)
    residual = np.linalg.norm(samples - Y_base @ L, axis=0)
    scale = norms + np.abs(L).T @ norms[list(base)]
    ratio = np.where(scale > 0, residual / np.where(scale > 0, scale, 1.0), 0.0)
    ratio /= LUMPING_CHECK_TOLERANCE
    rms = np.sqrt(np.mean((samples / column_scale) ** 2, axis=0))
    ratio[zero] = rms[zero] / (rms.max() * LUMPING_CHECK_ZERO) if rms.max() > 0 else 0.0
    ratio[list(base)] = 0.0
    return ratio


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


# "symbolic": OpenChainRegressor (Drake's lumped parameters, compiled expressions; 0.02 ms a
# call on the five-bar); "per_body": BodyRegressor (numeric, base parameters; 0.8 ms a call
# on the Delta); "auto": symbolic where TreeShape's estimate of its build is within
# SYMBOLIC_BUDGET_S (five-bar 0.06 s, 3-RRR 0.7 s), per body elsewhere (the Delta 2e5 s, deep
# or branched trees, turned frames; see the calibration above TreeShape).
REGRESSOR_METHODS = ("auto", "symbolic", "per_body")
_SOURCE = Path(__file__).read_text()  # this module's code: part of every cache entry's key
SYMBOLIC_BUDGET_S = 2.0  # s, estimated symbolic build up to which "auto" takes that route
PROGRESS_AFTER_S = 5.0  # s, a build expected or found to take longer prints progress lines


RAW_TO_LUMPED_TOLERANCE = 1e-9
"""Largest residual of ``Y_raw R = Y_O`` at fresh states, relative to the largest entry of
``Y_O`` there, for the compiled model's raw regressor to stand for an open-chain route
(round-off is ~1e-14)."""


def raw_to_lumped(open_chain, chain, shape: TreeShape, *, seed: int = 0) -> np.ndarray | None:
    """``R`` (10 nb x p) with ``Y_raw R = Y_O``: the compiled model's raw regressor onto the
    parameters of ``open_chain`` (:class:`BodyRegressor`: its base columns; the symbolic
    route: fitted by least squares over random states at the robot's scales, since
    ``Y_O L = Y_raw`` with L the lumping of the raw parameters). Checked at as many fresh
    states (:data:`RAW_TO_LUMPED_TOLERANCE`); None where it misses (a symbolic lumping that
    is not linear in the raw parameters: the route's own evaluation then serves)."""
    from .compiled import raw_regressor  # the kernel (Numba) only where a chain has one

    n = open_chain.num_positions
    nb = chain.num_bodies
    T = chain.tree.arrays

    def sample(seed_k: int, count: int):
        rng = np.random.default_rng(seed_k)
        raw, lumped = [], []
        for _ in range(count):
            q, v, a, u = shape.random_state(rng)
            raw.append(raw_regressor(*T, q, v, a, u, chain.gravity, nb))
            lumped.append(open_chain(q, v, a, u))
        return np.vstack(raw), np.vstack(lumped)

    if isinstance(open_chain, BodyRegressor):
        R = np.zeros((10 * nb, open_chain.num_parameters))
        R[open_chain.base_columns, np.arange(open_chain.num_parameters)] = 1.0
    else:
        count = 2 * (10 * nb // n + 1)
        Y_raw, Y_O = sample(seed, count)
        R = np.linalg.lstsq(Y_raw, Y_O, rcond=None)[0]
    Y_raw, Y_O = sample(seed + 1, 4)
    scale = float(np.abs(Y_O).max()) or 1.0
    if float(np.abs(Y_raw @ R - Y_O).max()) > RAW_TO_LUMPED_TOLERANCE * scale:
        return None
    return R


def print_progress(line: str) -> None:
    """A progress line on stderr (the default ``log`` of :class:`ActiveJointRegressor`)."""
    print(line, file=sys.stderr, flush=True)


class ActiveJointRegressor:
    """``Y_a(q, v, v_r, vdot_r)`` of a closed chain: ``Y_a theta = Ma vdot_r + Ca v_r + Ga``.

    Args:
        dynamics: the active-joint dynamics whose ``Psi`` (kinematics only; its parameters do
            not enter) and open-chain plant the regressor uses.
        columns: the optional friction and bias columns.
        method: the open-chain regressor, ``"symbolic"`` (:class:`OpenChainRegressor`),
            ``"per_body"`` (:class:`BodyRegressor`) or ``"auto"``: symbolic where its
            estimated build time (:meth:`TreeShape.symbolic_build_estimate_s`, from the
            tree's depth, branching and planarity) is within :data:`SYMBOLIC_BUDGET_S`,
            per body elsewhere.
        closed_form: optional, an object whose ``chain_terms(q_a, v_a)`` gives the closed
            chain's ``(q_O, Psi, Psidot)`` in the plant's layout faster than the plant does
            (the five-bar's
            :class:`~drake_rbfn.mechanisms.fivebar.dynamics.FiveBarClosedForm`); they are
            kinematic, so a closed form of any parameters serves.
        name: the robot's name in messages (default: the plant's model instance names).
        log: where a build expected (or found) to take longer than :data:`PROGRESS_AFTER_S`
            reports its start and its end with the time, and where the cache reports an
            entry it could not use (default: stderr); None: silent.
        cache: read the route from the disk cache and store it there
            (:mod:`~drake_rbfn.mechanisms.regressor_cache`; :attr:`from_cache` says which).

    Column layout: the ``p`` lumped inertial parameters of :class:`OpenChainRegressor`, then
    (if ``columns.friction``) Na Coulomb and Na viscous columns, then (if ``columns.bias``)
    Na constant columns; :attr:`parameter_names` names each. :attr:`method` is the route
    taken, :attr:`build_time_s` its build's wall time.
    """

    def __init__(
        self,
        dynamics: ActiveJointDynamics,
        columns: RegressorColumns | None = None,
        method: str = "auto",
        closed_form=None,
        *,
        name: str = "",
        log: Callable[[str], None] | None = print_progress,
        cache: bool = True,
    ):
        self._closed_form = closed_form
        self.columns = columns if columns is not None else RegressorColumns()
        self.columns.validate()
        self.dynamics = dynamics
        if method not in REGRESSOR_METHODS:
            raise ValueError(f"regressor method {method!r}: expected one of {REGRESSOR_METHODS}")
        plant = dynamics.plant
        self.name = name or robot_name(plant)
        self.shape = TreeShape.of(plant)
        estimate = self.shape.symbolic_build_estimate_s()
        if method == "auto":
            method = "symbolic" if estimate <= SYMBOLIC_BUDGET_S else "per_body"
        log = log or (lambda line: None)
        start = time.perf_counter()
        announced = method == "symbolic" and estimate > PROGRESS_AFTER_S
        key = regressor_cache.entry_key(plant, method, _SOURCE) if cache else None
        cached = self._cached_route(plant, method, key, log) if cache else None
        self.from_cache = cached is not None
        if cached is not None:
            self.open_chain = cached[0]
        else:
            if announced:
                log(
                    f"regressor of {self.name}: building the symbolic route "
                    f"({self.shape.describe()}), estimated {estimate:.3g} s; regressor: "
                    "per_body builds in about a second"
                )
            if method == "symbolic":
                self.open_chain = OpenChainRegressor(plant)
            else:
                self.open_chain = BodyRegressor(plant, name=self.name)
        self.build_time_s = time.perf_counter() - start
        if cached is None and (announced or self.build_time_s > PROGRESS_AFTER_S):
            log(
                f"regressor of {self.name}: {method} route built in {self.build_time_s:.1f} s "
                f"({self.open_chain.num_parameters} inertial parameters)"
            )
        self.method = method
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
        # the compiled model's raw regressor mapped onto the route's parameters (one call a
        # step; the closed form's Psi and Psidot with the route's own evaluation took 1.3 x
        # longer on the five-bar); None: the route's own evaluation, below
        self.compiled = None
        self._raw_to_lumped = None
        chain = getattr(dynamics, "compiled", None)
        if chain is not None:
            R = cached[1] if cached is not None else None
            if R is None or R.shape != (10 * chain.num_bodies, self.num_inertial):
                R = raw_to_lumped(self.open_chain, chain, self.shape)
            self._raw_to_lumped = None if R is None else np.ascontiguousarray(R, dtype=float)
            if R is not None:
                self.compiled = chain
        if cache and (cached is None or (cached[1] is None and self._raw_to_lumped is not None)):
            data = self.open_chain.to_cache(plant)
            if data is not None:
                if self._raw_to_lumped is not None:
                    data["raw_to_lumped"] = self._raw_to_lumped
                regressor_cache.store(key, method, data, log)

    def _cached_route(self, plant, method, key, log):
        """(route, raw-to-lumped map or None) from the disk cache, or None: no entry, or one
        that does not reproduce the plant's dynamics (said in one line; rebuilt)."""
        data = regressor_cache.load(key, method, log)
        if data is None:
            return None
        try:
            if method == "symbolic":
                route = OpenChainRegressor.from_cache(plant, data)
            else:
                route = BodyRegressor.from_cache(plant, data, name=self.name)
            error = regressor_cache.check_entry(route, plant, self.shape)
        except (KeyError, ValueError, IndexError, SyntaxError) as failure:
            log(f"regressor cache entry for {self.name} ({method}) is corrupt "
                f"({type(failure).__name__}: {failure}); rebuilt")
            return None
        if not error <= regressor_cache.CHECK_TOLERANCE:
            log(f"regressor cache entry for {self.name} ({method}) does not reproduce its "
                f"dynamics (error {error:.1e} of the forces); rebuilt")
            return None
        R = data.get("raw_to_lumped")
        return route, (np.asarray(R, dtype=float) if R is not None else None)

    def __call__(
        self, q_a, v_a, v_r, vdot_r, *, ws: DynamicsWorkspace | None = None
    ) -> np.ndarray:
        """Y_a (Na x p) at the state (q_a, v_a) for the reference motion (v_r, vdot_r).

        ``ws``: the dynamics workspace to evaluate in (default: the dynamics' own).
        """
        ws = ws or self.dynamics.default_workspace
        if self.compiled is not None:  # one compiled call, the optional columns in it
            return self.compiled.slotine_li_regressor(
                q_a, v_a, v_r, vdot_r, self._raw_to_lumped, self.columns,
                self.dynamics.compiled_chain_state(ws))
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
        if self._closed_form is not None:
            q_O, psi, psi_dot = self._closed_form.chain_terms(q_a, v_a)
        else:
            psi = dyn.psi(q_a, ws=ws).copy()
            q_O = dyn.set_positions(q_a, ws=ws)
            # Psidot(v) is linear in its argument: one column per active direction
            psi_dot = np.column_stack(
                [dyn.psi_dot_times(q_a, v_a, e, ws=ws) for e in np.eye(self.num_active)]
            )
        value = (psi, q_O, psi @ v_a, psi_dot, self._extra_columns(v_a))
        ws.memo["regressor_state"] = (key, value)
        return value

    def _extra_columns(self, v_a: np.ndarray) -> np.ndarray:
        """Y (Na x p) with the friction and bias columns filled, the inertial ones zero."""
        Y = np.zeros((self.num_active, self.num_parameters))
        na, k = self.num_active, self.num_inertial
        rows = np.arange(na)
        if self.columns.friction:
            Y[rows, k + rows] = np.tanh(v_a / self._eps)
            Y[rows, k + na + rows] = v_a
            k += 2 * na
        if self.columns.bias:
            Y[rows, k + rows] = 1.0
        return Y

    def theta_of(
        self,
        model,
        *,
        coulomb_Nm: Sequence[float] | float = 0.0,
        viscous_Nms: Sequence[float] | float = 0.0,
        bias_Nm: Sequence[float] | float = 0.0,
    ) -> np.ndarray:
        """The parameter vector of ``model`` (a Mechanism or its ActiveJointDynamics).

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
    """The lumped parameter vector of ``model`` (e.g. ``load_mechanism("fivebar", 0.9)``).

    Builds an :class:`ActiveJointRegressor` of the model (a few tens of ms); ``values`` are
    the friction / bias parameters of :meth:`ActiveJointRegressor.theta_of`.
    """
    regressor = ActiveJointRegressor(
        getattr(model, "dynamics", model), columns, name=getattr(model, "name", "")
    )
    return regressor.theta_of(model, **values)
