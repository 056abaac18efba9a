"""RbfnBank: one adaptive Gaussian RBF network per active joint, tuned online (paper eq 18-32)."""

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

INPUT_DIM = 2  # each network's input x_i = [e_i, edot_i]


@dataclass
class RbfnConfig:
    """The RBFN bank's structure, initial parameters and learning rates (one network a joint).

    The initial centres are the Cartesian square of ``centre_grid`` in the (e, edot) plane,
    row-major with e varying slowest: unit ``j = a * G + b`` (G = len(centre_grid)) starts at
    ``(centre_grid[a], centre_grid[b])``. ``initial_centres``, when not empty, replaces the grid.
    The same initial centres, variance and weight are used for every joint.

    The learning rates are per joint (the paper's diagonal Gamma_1i, Gamma_2i, Gamma_3i with one
    value per network). Their unit is 1/rad: ``Gamma |r|`` is a rate (1/s); the weight law puts
    r (rad/s) where the torque error (N m) stood, so its units are the paper's, not consistent.
    The defaults are the paper's circle, fully tuned case
    (docs/scenario.md#adaptation-laws-and-learning-rates).
    """

    num_units: int = 25  # L, hidden units per network (must match the grid or initial_centres)
    centre_grid: list[float] = field(
        default_factory=lambda: [-1.0, -0.5, 0.0, 0.5, 1.0]
    )  # rad along e, rad/s along edot: initial centres are this grid squared (see above)
    initial_centres: list[list[float]] = field(
        default_factory=list
    )  # [rad, rad/s] per unit (L x 2), overrides centre_grid when not empty
    initial_sigma: float = 0.141  # s_ij at t = 0, in the input's units (rad ~ rad/s, as printed)
    initial_weight: float = 0.1  # N m, every entry of W_i at t = 0
    learning_rate_weights: list[float] = field(
        default_factory=lambda: [0.005, 0.005]
    )  # 1/rad, Gamma_1 per joint (eq 30)
    learning_rate_centres: list[float] = field(
        default_factory=lambda: [0.02, 0.02]
    )  # 1/rad, Gamma_2 per joint (eq 31)
    learning_rate_sigmas: list[float] = field(
        default_factory=lambda: [0.0005, 0.0005]
    )  # 1/rad, Gamma_3 per joint (eq 32)
    tune_centres_and_sigmas: bool = True  # False: the paper's "weights only" variant

    def initial_centres_array(self) -> np.ndarray:
        """The initial centres, shape (L, 2): ``initial_centres`` or the grid squared."""
        if len(self.initial_centres) > 0:
            return np.asarray(self.initial_centres, dtype=float).reshape(-1, INPUT_DIM)
        grid = np.asarray(self.centre_grid, dtype=float)
        e, edot = np.meshgrid(grid, grid, indexing="ij")  # e varies slowest in ravel order
        return np.stack([e.ravel(), edot.ravel()], axis=-1)

    def validate(self, num_joints: int) -> None:
        """Raise ``ValueError`` naming the field and its value if the config is inconsistent."""
        if not (isinstance(num_joints, int | np.integer) and num_joints >= 1):
            raise ValueError(f"RbfnConfig num_joints = {num_joints!r}: expected an int >= 1")
        if not (isinstance(self.num_units, int | np.integer) and self.num_units >= 1):
            raise ValueError(f"RbfnConfig num_units = {self.num_units!r}: expected an int >= 1")
        if len(self.initial_centres) > 0:
            rows = [list(row) for row in self.initial_centres]
            if len(rows) != self.num_units or any(len(row) != INPUT_DIM for row in rows):
                raise ValueError(
                    f"RbfnConfig initial_centres = {self.initial_centres!r}: expected "
                    f"num_units = {self.num_units} rows of {INPUT_DIM} values"
                )
            if not np.all(np.isfinite(np.asarray(rows, dtype=float))):
                raise ValueError(
                    f"RbfnConfig initial_centres = {self.initial_centres!r}: not all finite"
                )
        else:
            grid = np.asarray(self.centre_grid, dtype=float)
            if grid.ndim != 1 or grid.size == 0 or not np.all(np.isfinite(grid)):
                raise ValueError(
                    f"RbfnConfig centre_grid = {self.centre_grid!r}: expected finite values"
                )
            if grid.size**INPUT_DIM != self.num_units:
                raise ValueError(
                    f"RbfnConfig centre_grid = {self.centre_grid!r} gives {grid.size}^2 = "
                    f"{grid.size**INPUT_DIM} centres but num_units = {self.num_units}"
                )
        if not (np.isfinite(self.initial_sigma) and self.initial_sigma > 0):
            raise ValueError(
                f"RbfnConfig initial_sigma = {self.initial_sigma!r}: expected a finite value > 0"
            )
        if not np.isfinite(self.initial_weight):
            raise ValueError(f"RbfnConfig initial_weight = {self.initial_weight!r}: not finite")
        for name in ("learning_rate_weights", "learning_rate_centres", "learning_rate_sigmas"):
            value = getattr(self, name)
            rates = np.asarray(value, dtype=float)
            if rates.shape != (num_joints,):
                raise ValueError(
                    f"RbfnConfig {name} = {value!r}: expected {num_joints} values (one a joint)"
                )
            if not np.all(np.isfinite(rates)) or np.any(rates < 0):
                raise ValueError(f"RbfnConfig {name} = {value!r}: expected finite values >= 0")


def activations(x: np.ndarray, c: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Gaussian activations ``R_j = exp(-||x - c_j||^2 / (2 s_j^2))`` (paper eq 21).

    Shapes broadcast over leading axes: ``x (..., 2)``, ``c (..., L, 2)``, ``sigma (..., L)``
    give ``R (..., L)``; e.g. the whole bank at once with ``x (Na, 2)``. ``sigma`` must be > 0
    (not checked here; :class:`RbfnBank` checks its state).
    """
    x = np.asarray(x, dtype=float)
    c = np.asarray(c, dtype=float)
    sigma = np.asarray(sigma, dtype=float)
    d2 = np.sum((x[..., np.newaxis, :] - c) ** 2, axis=-1)
    return np.exp(-d2 / (2.0 * sigma**2))


def output(W: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Network output by the weighted sum ``y = W^T R`` (paper eq 12), over the last axis."""
    return np.sum(np.asarray(W, dtype=float) * np.asarray(R, dtype=float), axis=-1)


class RbfnBank(LeafSystem):
    """A bank of Na Gaussian RBF networks, ``y_i = W_i^T R_i(x_i)``, ``x_i = [e_i, edot_i]``.

    .. pydrake_system::

        name: RbfnBank
        input_ports:
        - e
        - edot
        - r
        output_ports:
        - y
        - parameters

    Ports:
        e (Na): rad, joint error e = q - q_d.
        edot (Na): rad/s, its rate.
        r (Na): rad/s, the filtered error r = edot + Lambda e; drives the adaptation only.
        y (Na): N m, the networks' outputs; depends on e, edot and the state (not on r, so
            there is no direct feedthrough from r).
        parameters (4 Na L): the continuous state, in the layout below.

    Continuous state (size 4 Na L), flattened C-order in this order:
        W (Na, L): output weights, N m; ``W[i, j]`` at ``i L + j``.
        c (Na, L, 2): centres [rad, rad/s]; ``c[i, j, k]`` at ``Na L + 2 (i L + j) + k``.
        sigma (Na, L): variances (widths), input units; ``sigma[i, j]`` at ``3 Na L + i L + j``.
    Use :meth:`unpack` and :meth:`pack` rather than indices.

    Time derivatives: the adaptation laws (paper eq 30-32), per joint i,
        dW_i = -G1_i R_i r_i - G1_i |r_i| W_i,
        dc_i = -G2_i |r_i| c_i,
        ds_i = -G3_i |r_i| s_i.
    In weights-only mode (``tune_centres_and_sigmas = False``) c and sigma stay in the state
    with zero derivative, so the state layout and the logs are the same in both modes.

    The variances must stay positive (the law ``ds = -G3 |r| s`` keeps them positive in exact
    arithmetic). If any sigma in the state is <= 0 or NaN when y or the derivatives are
    evaluated, a ``RuntimeError`` names the joint, unit and value, and a simulation stops there
    instead of producing NaN.
    """

    def __init__(self, config: RbfnConfig, num_joints: int):
        super().__init__()
        config.validate(num_joints)
        self._config = config
        self._na = int(num_joints)
        self._L = int(config.num_units)
        self._g1 = np.asarray(config.learning_rate_weights, dtype=float)
        self._g2 = np.asarray(config.learning_rate_centres, dtype=float)
        self._g3 = np.asarray(config.learning_rate_sigmas, dtype=float)
        self._tune = bool(config.tune_centres_and_sigmas)
        # Per state entry: its joint, and minus its law's learning rate. Every law has the
        # leakage term -G |r_i| (entry), so all of them are one product over the state; the
        # weights add -G1 R r_i. Weights-only mode has rate 0 on the centres and variances.
        na, L = self._na, self._L
        per_joint = np.arange(na)
        self._joint_of_entry = np.concatenate(
            [np.repeat(per_joint, L), np.repeat(per_joint, 2 * L), np.repeat(per_joint, L)]
        )
        g2, g3 = (self._g2, self._g3) if self._tune else (0.0 * self._g2, 0.0 * self._g3)
        self._minus_rate = -np.concatenate(
            [np.repeat(self._g1, L), np.repeat(g2, 2 * L), np.repeat(g3, L)]
        )

        self._e = self.DeclareVectorInputPort("e", self._na)
        self._edot = self.DeclareVectorInputPort("edot", self._na)
        self._r = self.DeclareVectorInputPort("r", self._na)
        state_index = self.DeclareContinuousState(BasicVector(self.initial_state()))
        self.DeclareVectorOutputPort(
            "y",
            BasicVector(self._na),
            self._calc_y,
            prerequisites_of_calc={self._e.ticket(), self._edot.ticket(), self.xc_ticket()},
        )
        self.DeclareStateOutputPort("parameters", state_index)

    @property
    def num_joints(self) -> int:
        """Na, the number of networks (active joints)."""
        return self._na

    @property
    def num_units(self) -> int:
        """L, hidden units per network."""
        return self._L

    @property
    def config(self) -> RbfnConfig:
        return self._config

    def state_size(self) -> int:
        """4 Na L: W, c (two coordinates) and sigma."""
        return 4 * self._na * self._L

    def initial_state(self) -> np.ndarray:
        """The state at t = 0: W = initial_weight, c = the initial centres, s = initial_sigma."""
        W = np.full((self._na, self._L), float(self._config.initial_weight))
        c = np.broadcast_to(self._config.initial_centres_array(), (self._na, self._L, INPUT_DIM))
        sigma = np.full((self._na, self._L), float(self._config.initial_sigma))
        return self.pack(W, c, sigma)

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Split a state vector (or a logged sample) into W (Na, L), c (Na, L, 2), sigma (Na, L)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.state_size(),):
            raise ValueError(f"RbfnBank state has shape {x.shape}: expected ({self.state_size()},)")
        n = self._na * self._L
        W = x[:n].reshape(self._na, self._L).copy()
        c = x[n : 3 * n].reshape(self._na, self._L, INPUT_DIM).copy()
        sigma = x[3 * n :].reshape(self._na, self._L).copy()
        return W, c, sigma

    def pack(self, W: np.ndarray, c: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        """The state vector of ``W (Na, L), c (Na, L, 2), sigma (Na, L)``; inverse of unpack."""
        shapes = {
            "W": (np.asarray(W).shape, (self._na, self._L)),
            "c": (np.asarray(c).shape, (self._na, self._L, INPUT_DIM)),
            "sigma": (np.asarray(sigma).shape, (self._na, self._L)),
        }
        for name, (got, expected) in shapes.items():
            if got != expected:
                raise ValueError(f"RbfnBank {name} has shape {got}: expected {expected}")
        return np.concatenate([np.ravel(W), np.ravel(c), np.ravel(sigma)]).astype(float)

    def _parameters(self, context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Views (W, c, sigma) of one copy of the state; raises if a variance is not > 0."""
        return self._split(context, context.get_continuous_state_vector().CopyToVector())

    def _split(self, context, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Views (W, c, sigma) of the state vector ``x``; raises if a variance is not > 0."""
        n = self._na * self._L
        sigma = x[3 * n :].reshape(self._na, self._L)
        if not sigma.min() > 0:  # also catches NaN
            self._raise_bad_sigma(context, sigma)
        W = x[:n].reshape(self._na, self._L)
        c = x[n : 3 * n].reshape(self._na, self._L, INPUT_DIM)
        return W, c, sigma

    @staticmethod
    def _raise_bad_sigma(context, sigma: np.ndarray) -> None:
        bad = ~(sigma > 0)
        i, j = np.argwhere(bad)[0]
        raise RuntimeError(
            f"RbfnBank variance sigma[joint {i}, unit {j}] = {sigma[i, j]!r} at "
            f"t = {context.get_time()!r} s: variances must stay > 0 "
            f"({int(np.count_nonzero(bad))} non-positive)"
        )

    def _activations(self, context, c, sigma) -> np.ndarray:
        # activations() for x = [e, edot] per joint, without building x (hot path).
        de = self._e.Eval(context)[:, None] - c[..., 0]
        dv = self._edot.Eval(context)[:, None] - c[..., 1]
        de *= de
        dv *= dv
        de += dv
        de /= sigma * sigma * -2.0
        return np.exp(de, out=de)

    def _calc_y(self, context, y):
        W, c, sigma = self._parameters(context)
        R = self._activations(context, c, sigma)
        R *= W
        y.SetFromVector(R.sum(axis=1))

    def DoCalcTimeDerivatives(self, context, derivatives):
        x = context.get_continuous_state_vector().CopyToVector()
        _, c, sigma = self._split(context, x)
        R = self._activations(context, c, sigma)
        r = self._r.Eval(context)
        # (30)-(32) leakage: -G |r_i| times each entry (W, c, sigma), in one product
        out = self._minus_rate * np.abs(r)[self._joint_of_entry]
        out *= x
        # (30): the weights also get -G1 R r_i
        R *= (self._g1 * r)[:, None]
        out[: R.size] -= R.ravel()
        derivatives.get_mutable_vector().SetFromVector(out)
