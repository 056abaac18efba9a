"""RbfnBank: one adaptive Gaussian RBF network per active joint, tuned online.

Two adaptation laws:

* ``paper``: the laws (30)-(32) of Le & Kang (2014) as printed (the default; reproduces the
  paper's cases bit for bit).
* ``gradient``: the Lyapunov-derived full-tuning laws (Lewis, Yesildirek & Liu, IEEE TNN 1996;
  Ge, Hang, Lee & Zhang 2002), derived below for this project's sign convention.

Derivation of the ``gradient`` law
----------------------------------
Convention (paper eq 14-17, :class:`~drake_rbfn.systems.sliding_reference.SlidingReference`):
``e = q - q_d``, ``r = edot + Lambda e = v - v_ref``, ``v_ref = v_d - Lambda e``, and the
torque ``tau = Ma^ vdot_ref + Ca^ v_ref + y - K r``. The true active-joint dynamics are
``Ma vdot + Ca v + f + d = tau`` (friction f and disturbance d resist the motion; the
disturbance block applies ``-d``). Subtracting ``Ma vdot_ref + Ca v_ref`` from both sides,

    Ma rdot = -Ca r - K r + (y - Delta),
    Delta = (Ma - Ma^) vdot_ref + (Ca - Ca^) v_ref + f + d            (the paper's eq 10),

so the networks must learn ``y -> Delta``: for a constant disturbance d, ``y -> d``, the
torque that cancels it. Joint by joint (one network each; below for joint i, dropping the
index: scalar r, Delta, y), let ``Delta = W*^T R(x; c*, sigma*) + eps`` with ideal parameters
W*, c*, sigma* and a bounded approximation error eps. Expanding the Gaussians about the
current centres and widths (Taylor, first order; ``~`` is estimate minus ideal),

    y - Delta = W^T R - W*^T R* - eps
              = W~^T (R - R'_c c - R'_s sigma) + W^T (R'_c c~ + R'_s sigma~) + d_u,

where ``(R'_c c)_j = dR_j/dc_j . c_j``, ``(R'_s sigma)_j = dR_j/dsigma_j sigma_j`` (unit j's
activation depends on its own centre and width only) and the residual
``d_u = W~^T (R'_c c* + R'_s sigma*) + O(|c~|^2 + |sigma~|^2) - eps`` is bounded on the
bounded parameter set. With the Lyapunov function (r the vector of all joints, the parameter
terms summed over the joints' networks)

    V = 1/2 r^T Ma r + sum_i [ W~^T W~ / G_W + sum_j (|c~_j|^2 / G_c + sigma~_j^2 / G_s) ] / 2,

and ``Ma_dot - 2 Ca`` skew-symmetric (the property the paper uses), ``r^T Ma rdot +
1/2 r^T Ma_dot r = -r^T K r + r^T (y - Delta)``, and joint i's share of the derivative is

    V_dot_i = -K_i r_i^2 + r_i d_u + W~^T (r_i Psi + W_dot / G_W)
              + sum_j c~_j . (r_i w_j dR_j/dc_j + c_dot_j / G_c)
              + sum_j sigma~_j (r_i w_j dR_j/dsigma_j + sigma_dot_j / G_s),
    Psi = R - R'_c c - R'_s sigma   (the Taylor-corrected regressor).

The laws cancel the bracketed cross terms and add an e-modification leakage (Narendra and
Annaswamy) with small constants kappa, towards 0 for W and towards the initial values for c
and sigma:

    W_dot       = -G_W [ Psi r + kappa_W |r| W ],
    c_dot_j     = -G_c [ w_j r dR_j/dc_j + kappa_c |r| (c_j - c_j(0)) ],
    sigma_dot_j = -G_s [ w_j r dR_j/dsigma_j + kappa_s |r| (sigma_j - sigma_j(0)) ],

(r = r_i): the signs of the printed laws. When only the weights adapt (``controller.kind =
rbfn_weights``) the ideal weights are taken for the fixed centres and widths, c~ = sigma~ = 0,
the Taylor terms drop out of the decomposition and the regressor is ``Psi = R``: the weight law
is then the paper's (30) with a leakage constant of its own. What remains is
``V_dot = -K r^2 + r d_u - |r| (kappa_W W~^T W + kappa_c sum c~ . (c - c0) + ...)``; each
leakage product is bounded below by (|estimate error|^2 - |ideal - anchor|^2) / 2, so V_dot < 0
outside a compact set: r and the parameters are uniformly ultimately bounded, and the
leakage keeps the parameters from drifting where r carries no information (the role of
``kappa``: too large and the equilibrium output shrinks: for a frozen input with fixed centres
the weights settle at ``W = -sign(r) R / kappa_W``, ``|y| = |R|^2 / kappa_W``, the bound that
limits the paper's law, whose kappa is 1). The paper's (31)-(32) keep only the leakage terms
(no gradient, anchored at 0), so they can only shrink c and sigma.

Projection (either law, when a bound is finite): ``sigma_min <= sigma <= sigma_max``,
``|c_jk| <= centre_bound`` (each normalised coordinate) and ``||W_i|| <= weight_bound``. In a
boundary layer of relative width ``projection_layer`` inside each bound, the component of the
update that points outward is scaled by ``1 - s^2 (3 - 2 s)`` (s from 0 at the layer's inner
edge to 1 at the bound and beyond), so it vanishes on the bound: the set is invariant and the
update is continuous (Lipschitz), which the error-controlled integrator needs. In continuous
mode the output and the law are evaluated at the state projected onto the bounds (the
identity inside them): an integrator's trial stage past a bound (a width through sigma_min to
a negative value) is evaluated on the bound, where the outward rate is zero, instead of
stopping the run (:meth:`RbfnBank._onto_bounds`). Removing an
outward component of the update can only lower V when the ideal parameters lie inside the
layer's inner edge (convex sets, scalar gains), so the derivation above still holds.

Robust term (optional): ``y_i = W_i^T R_i - k_s sat(r_i / phi)`` adds
``-k_s r sat(r / phi) <= 0`` to V_dot.

Network inputs
--------------
Each network sees ``x_i = [s_1i / scale_1, ..., s_di / scale_d]``, the configured signals of its
own joint i (errors ``e``, ``edot``; measured ``q``, ``v``; desired ``q_d``, ``v_d``, ``a_d``),
normalised so that the Gaussians (centres on a lattice in x, widths of the order of its
spacing) sit where the signals are. The paper's input is ``[e, edot]`` with scale 1.
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

SIGNALS = ("e", "edot", "q", "v", "q_d", "v_d", "a_d")  # the signals a network can see
SIGNAL_UNITS = {
    "e": "rad", "edot": "rad/s", "q": "rad", "v": "rad/s", "q_d": "rad", "v_d": "rad/s",
    "a_d": "rad/s^2",
}
LAWS = ("paper", "gradient")
MAX_UNITS = 400  # Gaussian units per joint: bounds the state (4 Na L for d = 2) and the cost


@dataclass
class RbfnInput:
    """One input dimension of every network: joint i's ``signal`` divided by ``scale``."""

    signal: str = "e"  # one of SIGNALS, joint i's own signal
    scale: float = 1.0  # the signal's unit (rad, rad/s or rad/s^2): x = signal / scale
    grid: list[float] = field(
        default_factory=list
    )  # lattice values along this (normalised) input; empty: RbfnConfig.centre_grid


def _default_inputs() -> list[RbfnInput]:
    return [RbfnInput(signal="e", scale=1.0), RbfnInput(signal="edot", scale=1.0)]


@dataclass
class RbfnConfig:
    """The RBFN bank's structure, initial parameters, adaptation law and learning rates.

    Each network's input is ``x = [signal / scale for each entry of inputs]`` (d = len(inputs)
    dimensions, dimensionless). The initial centres are the lattice of the per-input grids
    (``RbfnInput.grid``, or ``centre_grid`` for each input), row-major with the first input
    varying slowest: for the paper's two inputs, unit ``j = a * G + b`` starts at
    ``(centre_grid[a], centre_grid[b])``. ``initial_centres``, when not empty, replaces the
    lattice. The same initial centres, width and weight are used for every joint. With
    ``bias_unit`` each network has one more weight, on a constant activation 1 (last column
    of W; no centre or width).

    What adapts (weights only, or also centres and widths) is the controller's choice
    (``controller.kind``), passed to :class:`RbfnBank` as ``tune_centres_and_sigmas``.

    The learning rates are per joint (the paper's diagonal Gamma_1i, Gamma_2i, Gamma_3i). With
    the paper's law their unit is 1/rad: ``Gamma |r|`` is a rate (1/s); the weight law puts
    r (rad/s) where the torque error (N m) stood, so its units are the paper's, not consistent.
    The leakage constants ``leakage_*`` (kappa, gradient law only) are dimensionless factors of
    the e-modification. The defaults are the paper's circle, fully tuned case
    (docs/scenario.md#adaptation-laws-and-learning-rates).
    """

    num_units: int = 25  # L, Gaussian units per network (must match the lattice or centres)
    inputs: list[RbfnInput] = field(
        default_factory=_default_inputs
    )  # the network input, one entry per dimension (the paper's: e and edot, scale 1)
    centre_grid: list[float] = field(
        default_factory=lambda: [-1.0, -0.5, 0.0, 0.5, 1.0]
    )  # normalised input units: the lattice along every input without its own grid
    initial_centres: list[list[float]] = field(
        default_factory=list
    )  # normalised input units, per unit (L x d); overrides the lattice when not empty
    initial_sigma: float = 0.141  # s_ij at t = 0, normalised input units
    initial_weight: float = 0.1  # N m, every entry of W_i at t = 0
    bias_unit: bool = False  # one more weight per network, on a constant activation 1
    law: str = "paper"  # "paper" (eq 30-32 as printed) or "gradient" (see the module)
    learning_rate_weights: list[float] = field(
        default_factory=lambda: [0.005, 0.005]
    )  # Gamma_1 (G_W) per joint (eq 30)
    learning_rate_centres: list[float] = field(
        default_factory=lambda: [0.02, 0.02]
    )  # Gamma_2 (G_c) per joint (eq 31)
    learning_rate_sigmas: list[float] = field(
        default_factory=lambda: [0.0005, 0.0005]
    )  # Gamma_3 (G_s) per joint (eq 32)
    leakage_weights: float = 0.0  # kappa_W (gradient law), -, towards W = 0
    leakage_centres: float = 0.0  # kappa_c (gradient law), -, towards c(0)
    leakage_sigmas: float = 0.0  # kappa_s (gradient law), -, towards sigma(0)
    sigma_min: float = 0.0  # normalised input units, projection bound (0: none)
    sigma_max: float = math.inf  # normalised input units, projection bound (inf: none)
    centre_bound: float = math.inf  # normalised input units, |c_jk| <= this (inf: none)
    weight_bound: float = math.inf  # N m, ||W_i|| <= this (inf: none)
    projection_layer: float = 0.1  # -, boundary layer width relative to each bound, in (0, 1)
    robust_gain: float = 0.0  # N m, k_s of the term -k_s sat(r / phi) added to y (0: none)
    robust_width: float = 0.01  # rad/s, phi

    @property
    def input_dim(self) -> int:
        """d, the dimension of each network's input."""
        return len(self.inputs)

    @property
    def num_weights(self) -> int:
        """Weights per network: L, plus one with the bias unit."""
        return int(self.num_units) + int(bool(self.bias_unit))

    def signals(self) -> list[str]:
        """The distinct signals the inputs use, in order of first use (the bank's ports)."""
        return list(dict.fromkeys(entry.signal for entry in self.inputs))

    def lattice_sizes(self) -> list[int]:
        """Grid points along each input (the lattice has their product of units)."""
        return [len(entry.grid) if len(entry.grid) > 0 else len(self.centre_grid)
                for entry in self.inputs]

    def initial_centres_array(self) -> np.ndarray:
        """The initial centres, shape (L, d): ``initial_centres`` or the lattice."""
        d = self.input_dim
        if len(self.initial_centres) > 0:
            return np.asarray(self.initial_centres, dtype=float).reshape(-1, d)
        grids = [np.asarray(entry.grid if len(entry.grid) > 0 else self.centre_grid, dtype=float)
                 for entry in self.inputs]
        axes = np.meshgrid(*grids, indexing="ij")  # the first input varies slowest
        return np.stack([a.ravel() for a in axes], axis=-1)

    def validate(self, num_joints: int) -> None:
        """Raise ``ValueError`` naming the field and its value if the config is inconsistent."""
        if not (isinstance(num_joints, int | np.integer) and num_joints >= 1):
            raise ValueError(f"RbfnConfig num_joints = {num_joints!r}: expected an int >= 1")
        if self.law not in LAWS:
            raise ValueError(f"RbfnConfig law = {self.law!r}: expected one of {LAWS}")
        if len(self.inputs) == 0:
            raise ValueError("RbfnConfig inputs = []: expected at least one input signal")
        for k, entry in enumerate(self.inputs):
            if entry.signal not in SIGNALS:
                raise ValueError(
                    f"RbfnConfig inputs[{k}].signal = {entry.signal!r}: expected one of {SIGNALS}"
                )
            if not (math.isfinite(entry.scale) and entry.scale > 0):
                raise ValueError(
                    f"RbfnConfig inputs[{k}].scale = {entry.scale!r}: expected a finite value > 0"
                    f" ({SIGNAL_UNITS[entry.signal]})"
                )
            grid = np.asarray(entry.grid, dtype=float)
            if grid.ndim != 1 or not np.all(np.isfinite(grid)):
                raise ValueError(
                    f"RbfnConfig inputs[{k}].grid = {entry.grid!r}: expected finite values"
                )
        d = self.input_dim
        if not (isinstance(self.num_units, int | np.integer) and self.num_units >= 1):
            raise ValueError(f"RbfnConfig num_units = {self.num_units!r}: expected an int >= 1")
        if self.num_units > MAX_UNITS:
            raise ValueError(
                f"RbfnConfig num_units = {self.num_units} exceeds {MAX_UNITS} units per joint"
            )
        if len(self.initial_centres) > 0:
            rows = [list(row) for row in self.initial_centres]
            if len(rows) != self.num_units or any(len(row) != d for row in rows):
                raise ValueError(
                    f"RbfnConfig initial_centres = {self.initial_centres!r}: expected "
                    f"num_units = {self.num_units} rows of {d} values (one per input)"
                )
            if not np.all(np.isfinite(np.asarray(rows, dtype=float))):
                raise ValueError(
                    f"RbfnConfig initial_centres = {self.initial_centres!r}: not all finite"
                )
        else:
            grid = np.asarray(self.centre_grid, dtype=float)
            if grid.ndim != 1 or not np.all(np.isfinite(grid)) or (
                grid.size == 0 and any(len(entry.grid) == 0 for entry in self.inputs)
            ):
                raise ValueError(
                    f"RbfnConfig centre_grid = {self.centre_grid!r}: expected finite values"
                )
            sizes = self.lattice_sizes()
            count = math.prod(sizes)
            shape = " x ".join(str(n) for n in sizes)
            if count > MAX_UNITS:
                raise ValueError(
                    f"RbfnConfig centre_grid / inputs[].grid give a lattice of {shape} = "
                    f"{count} units per joint, which exceeds {MAX_UNITS}: use fewer grid points"
                )
            if count != self.num_units:
                raise ValueError(
                    f"RbfnConfig centre_grid = {self.centre_grid!r} gives a lattice of {shape} = "
                    f"{count} centres but num_units = {self.num_units}"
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
                    f"RbfnConfig {name} = {value!r}: expected {num_joints} values (one a joint; "
                    "a scenario's one value is for all joints)"
                )
            if not np.all(np.isfinite(rates)) or np.any(rates < 0):
                raise ValueError(f"RbfnConfig {name} = {value!r}: expected finite values >= 0")
        for name in ("leakage_weights", "leakage_centres", "leakage_sigmas"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"RbfnConfig {name} = {value!r}: expected a finite value >= 0")
            if self.law == "paper" and value != 0:
                raise ValueError(
                    f"RbfnConfig {name} = {value!r}: used by law 'gradient' only (the paper's "
                    "leakage is its learning rate): set it to 0 or law to 'gradient'"
                )
        if not (math.isfinite(self.sigma_min) and self.sigma_min >= 0):
            raise ValueError(f"RbfnConfig sigma_min = {self.sigma_min!r}: expected a value >= 0")
        if not (self.sigma_max > self.sigma_min):  # also NaN
            raise ValueError(
                f"RbfnConfig sigma_max = {self.sigma_max!r}: expected a value > sigma_min = "
                f"{self.sigma_min!r}"
            )
        if not (self.sigma_min <= self.initial_sigma <= self.sigma_max):
            raise ValueError(
                f"RbfnConfig initial_sigma = {self.initial_sigma!r}: expected a value in "
                f"[sigma_min, sigma_max] = [{self.sigma_min!r}, {self.sigma_max!r}]"
            )
        for name in ("centre_bound", "weight_bound"):
            value = getattr(self, name)
            if not value > 0:
                raise ValueError(f"RbfnConfig {name} = {value!r}: expected a value > 0 (or inf)")
        if np.abs(self.initial_centres_array()).max() > self.centre_bound:
            raise ValueError(
                f"RbfnConfig centre_bound = {self.centre_bound!r}: the initial centres reach "
                f"{float(np.abs(self.initial_centres_array()).max())!r}, expected them inside"
            )
        if abs(self.initial_weight) * math.sqrt(self.num_weights) > self.weight_bound:
            raise ValueError(
                f"RbfnConfig weight_bound = {self.weight_bound!r}: the initial weights have "
                f"norm {abs(self.initial_weight) * math.sqrt(self.num_weights)!r}, expected "
                "them inside"
            )
        if not (0 < self.projection_layer < 1):
            raise ValueError(
                f"RbfnConfig projection_layer = {self.projection_layer!r}: expected a value in "
                "(0, 1)"
            )
        if not (math.isfinite(self.robust_gain) and self.robust_gain >= 0):
            raise ValueError(
                f"RbfnConfig robust_gain = {self.robust_gain!r}: expected a finite value >= 0"
            )
        if not (math.isfinite(self.robust_width) and self.robust_width > 0):
            raise ValueError(
                f"RbfnConfig robust_width = {self.robust_width!r}: expected a finite value > 0"
            )


# --- the network's definitions (shared with simulate.py and analysis.py) -----------------------


def state_size(num_joints: int, num_units: int, input_dim: int, bias_unit: bool = False) -> int:
    """Na (L + bias) weights, Na L d centre coordinates and Na L widths."""
    return num_joints * (num_units + int(bias_unit) + num_units * input_dim + num_units)


def unpack(
    x: np.ndarray, num_joints: int, num_units: int, input_dim: int, bias_unit: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split RbfnBank states (last axis) into W (..., Na, M), c (..., Na, L, d), sigma (..., Na, L).

    ``M = L + bias_unit``. The layout is [W, c, sigma], each row-major; the leading axes of
    ``x`` (e.g. samples of a log, (N, size)) are kept. Returns views when ``x`` is an array.
    """
    x = np.asarray(x, dtype=float)
    size = state_size(num_joints, num_units, input_dim, bias_unit)
    if x.ndim == 0 or x.shape[-1] != size:
        raise ValueError(f"RbfnBank state has shape {x.shape}: expected (..., {size})")
    lead = x.shape[:-1]
    nw = num_joints * (num_units + int(bias_unit))
    nc = nw + num_joints * num_units * input_dim
    W = x[..., :nw].reshape(*lead, num_joints, num_units + int(bias_unit))
    c = x[..., nw:nc].reshape(*lead, num_joints, num_units, input_dim)
    sigma = x[..., nc:].reshape(*lead, num_joints, num_units)
    return W, c, sigma


def network_inputs(config: RbfnConfig, signals: dict) -> np.ndarray:
    """The networks' inputs ``x (..., Na, d)`` from named signals (each (..., Na)).

    ``signals`` maps the names of :data:`SIGNALS` the config uses to arrays; ``x[..., i, k]``
    is joint i's ``signals[inputs[k].signal]`` divided by ``inputs[k].scale``.
    """
    columns = []
    for entry in config.inputs:
        value = np.asarray(signals[entry.signal], dtype=float)
        columns.append(value if entry.scale == 1.0 else value / entry.scale)
    return np.stack(columns, axis=-1)


def activations(x: np.ndarray, c: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Gaussian activations ``R_j = exp(-||x - c_j||^2 / (2 s_j^2))`` (paper eq 21).

    Shapes broadcast over leading axes: ``x (..., d)``, ``c (..., L, d)``, ``sigma (..., L)``
    give ``R (..., L)``; e.g. the whole bank at once with ``x (Na, d)``. ``sigma`` must be > 0
    (not checked here; :class:`RbfnBank` checks its state).
    """
    x = np.asarray(x, dtype=float)
    c = np.asarray(c, dtype=float)
    sigma = np.asarray(sigma, dtype=float)
    d2 = np.sum((x[..., np.newaxis, :] - c) ** 2, axis=-1)
    return np.exp(-d2 / (2.0 * sigma**2))


def activation_gradients(
    x: np.ndarray, c: np.ndarray, sigma: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``R (..., L)``, ``dR_j/dc_j (..., L, d)`` and ``dR_j/dsigma_j (..., L)``.

    ``dR_j/dc_j = R_j (x - c_j) / s_j^2`` and ``dR_j/ds_j = R_j ||x - c_j||^2 / s_j^3``
    (shapes as in :func:`activations`).
    """
    x = np.asarray(x, dtype=float)
    c = np.asarray(c, dtype=float)
    sigma = np.asarray(sigma, dtype=float)
    diff = x[..., np.newaxis, :] - c
    d2 = np.sum(diff * diff, axis=-1)
    inv_s2 = 1.0 / (sigma * sigma)
    R = np.exp(-0.5 * d2 * inv_s2)
    dR_dc = (R * inv_s2)[..., np.newaxis] * diff
    dR_dsigma = R * d2 * inv_s2 / sigma
    return R, dR_dc, dR_dsigma


def taylor_regressor(x: np.ndarray, c: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """``Psi = R - R'_c c - R'_s sigma`` (..., L): the gradient law's weight regressor."""
    R, dR_dc, dR_dsigma = activation_gradients(x, c, sigma)
    return R - np.sum(dR_dc * np.asarray(c, dtype=float), axis=-1) - dR_dsigma * sigma


def output(W: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Network output by the weighted sum ``y = W^T R`` (paper eq 12), over the last axis."""
    return np.sum(np.asarray(W, dtype=float) * np.asarray(R, dtype=float), axis=-1)


def _ramp(s: np.ndarray) -> np.ndarray:
    """Smoothstep ``s^2 (3 - 2 s)`` of s clipped to [0, 1]: 0 inside, 1 on and past a bound."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def project_box(theta, dtheta, lower: float, upper: float, layer: float) -> np.ndarray:
    """``dtheta`` with its outward part scaled by ``1 - ramp`` near ``lower`` / ``upper``.

    ``layer`` (> 0) is the width of each boundary layer; an infinite bound is not applied
    (the bank passes ``-inf`` for the widths' lower bound when ``sigma_min = 0``).
    Elementwise on arrays.
    """
    out = np.array(dtheta, dtype=float, copy=True)
    theta = np.asarray(theta, dtype=float)
    if math.isfinite(upper):
        scale = 1.0 - _ramp((theta - (upper - layer)) / layer)
        out = np.where(out > 0, out * scale, out)
    if math.isfinite(lower):
        scale = 1.0 - _ramp(((lower + layer) - theta) / layer)
        out = np.where(out < 0, out * scale, out)
    return out


def project_ball(W, dW, bound: float, layer: float) -> np.ndarray:
    """``dW (..., M)``, its outward radial part scaled by ``1 - ramp`` near ``||W|| = bound``."""
    W = np.asarray(W, dtype=float)
    dW = np.asarray(dW, dtype=float)
    norm2 = np.sum(W * W, axis=-1, keepdims=True)
    radial = np.sum(W * dW, axis=-1, keepdims=True)
    lam = _ramp((np.sqrt(norm2) - (bound - layer)) / layer)
    lam = np.where(radial > 0, lam, 0.0)
    return dW - lam * radial / np.where(norm2 > 0, norm2, 1.0) * W


class RbfnBank(LeafSystem):
    """A bank of Na Gaussian RBF networks, ``y_i = W_i^T R_i(x_i)`` (module docstring).

    .. pydrake_system::

        name: RbfnBank
        input_ports:
        - e
        - edot
        - r
        output_ports:
        - y
        - parameters

    (The ports of the paper's inputs. In general the bank has one input port per distinct
    signal of ``config.inputs``, named after it, in order of first use, and then ``r``.)

    Ports (Na = num_joints):
        e (Na): rad, joint error e = q - q_d.
        edot (Na): rad/s, its rate.
        q (Na): rad, measured active-joint angles.
        v (Na): rad/s, measured active-joint velocities.
        q_d (Na): rad, desired active-joint angles.
        v_d (Na): rad/s, desired active-joint velocities.
        a_d (Na): rad/s^2, desired active-joint accelerations (the trajectory's vdot_d).
        r (Na): rad/s, the filtered error r = edot + Lambda e; drives the adaptation (and the
            robust term, when ``robust_gain > 0``).
        y (Na): N m, the networks' outputs; depends on the input signals and the state (no
            direct feedthrough from r, except through the robust term).
        parameters (size): the continuous state, in the layout below.

    Continuous state, flattened C-order in this order (d = len(inputs), M = L + bias_unit):
        W (Na, M): output weights, N m; ``W[i, j]`` at ``i M + j`` (bias unit last).
        c (Na, L, d): centres, normalised input units; ``c[i, j, k]`` at
            ``Na M + d (i L + j) + k``.
        sigma (Na, L): widths, normalised input units; ``sigma[i, j]`` at
            ``Na M + Na L d + i L + j``.
    Use :meth:`unpack` (or the module's :func:`unpack`) and :meth:`pack` rather than indices.

    Time derivatives, per joint i: the ``paper`` law (eq 30-32),
        dW_i = -G1_i R_i r_i - G1_i |r_i| W_i,
        dc_i = -G2_i |r_i| c_i,
        ds_i = -G3_i |r_i| s_i,
    or the ``gradient`` law of the module docstring; then the projection onto the configured
    bounds. With ``tune_centres_and_sigmas = False`` (the controller's ``rbfn_weights``) c and
    sigma stay in the state with zero derivative, so the state layout and the logs are the
    same in both modes.

    The widths must stay positive. If any sigma in the state is <= 0 or NaN when y or the
    derivatives are evaluated, a ``RuntimeError`` names the joint, unit and value, and a
    simulation stops there instead of producing NaN.
    """

    def __init__(
        self,
        config: RbfnConfig,
        num_joints: int,
        tune_centres_and_sigmas: bool = True,
        *,
        sample_period_s: float = 0.0,
    ):
        super().__init__()
        if not (np.isfinite(sample_period_s) and sample_period_s >= 0):
            raise ValueError(
                f"RbfnBank sample_period_s = {sample_period_s!r}: expected >= 0 s (0: continuous)"
            )
        self._period = float(sample_period_s)
        config.validate(num_joints)
        self._config = config
        self._na = int(num_joints)
        self._L = int(config.num_units)
        self._d = config.input_dim
        self._bias = bool(config.bias_unit)
        self._M = config.num_weights
        self._g1 = np.asarray(config.learning_rate_weights, dtype=float)
        self._g2 = np.asarray(config.learning_rate_centres, dtype=float)
        self._g3 = np.asarray(config.learning_rate_sigmas, dtype=float)
        self._tune = bool(tune_centres_and_sigmas)
        self._gradient = config.law == "gradient"
        self._scales = [float(entry.scale) for entry in config.inputs]
        self._project = any(
            math.isfinite(b) for b in (config.sigma_max, config.centre_bound, config.weight_bound)
        ) or config.sigma_min > 0
        self._robust = config.robust_gain > 0
        # continuous mode with a bound: the output and the law see the state on the bounds
        # (_onto_bounds); sampled, the update's step puts the state there (_clip_to_bounds)
        self._hold_bounds = self._project and self._period == 0
        # Paper law: per state entry, its joint and minus its law's learning rate. Every law has
        # the leakage term -G |r_i| (entry), so all of them are one product over the state; the
        # weights add -G1 R r_i. Weights-only mode has rate 0 on the centres and variances.
        na, L, d, M = self._na, self._L, self._d, self._M
        self._offsets = (na * M, na * M + na * L * d)  # where c and sigma start in the state
        per_joint = np.arange(na)
        self._joint_of_entry = np.concatenate(
            [np.repeat(per_joint, M), np.repeat(per_joint, d * L), np.repeat(per_joint, L)]
        )
        g2, g3 = (self._g2, self._g3) if self._tune else (0.0 * self._g2, 0.0 * self._g3)
        self._minus_rate = -np.concatenate(
            [np.repeat(self._g1, M), np.repeat(g2, d * L), np.repeat(g3, L)]
        )
        # Hot-path constants (the callbacks run thousands of times per simulated second on
        # arrays of a few dozen entries, where each numpy call costs about a microsecond).
        self._scaled = any(scale != 1.0 for scale in self._scales)
        self._box_bounds = self._segment_bounds()
        # The paper-form activations on the flat state: for each centre coordinate c[i, j, k]
        # (flat, C order), the index of x_ik in the inputs stacked as (d, Na) and flattened;
        # for each weight, its joint; and where the Gaussian units' weights are in W (flat).
        ijk = np.indices((na, L, d)).reshape(3, -1)
        self._input_of_c = ijk[2] * na + ijk[0]
        self._joint_of_w = self._joint_of_entry[: na * M]
        self._scale_flat = np.repeat(np.asarray(self._scales, dtype=float), na)
        self._gauss_of_w = (np.arange(na)[:, None] * M + np.arange(L)).ravel()
        # the gradient law on the flat state: per centre coordinate its unit (Na L) and joint,
        # per unit its joint, and minus each parameter's learning rate
        self._unit_of_c = np.arange(na * L * d) // d
        self._joint_of_c = np.repeat(per_joint, L * d)
        self._joint_of_unit = np.repeat(per_joint, L)
        self._neg_g1_w = -np.repeat(self._g1, M)
        self._neg_g2_c = -np.repeat(self._g2, L * d)
        self._neg_g3_u = -np.repeat(self._g3, L)
        # the law and the activations run compiled (adaptive_kernels: one call each; Numba
        # loaded here, when a bank is built)
        from . import adaptive_kernels

        self._kernels = adaptive_kernels

        self._signal_ports = {
            name: self.DeclareVectorInputPort(name, self._na) for name in config.signals()
        }
        self._inputs = [self._signal_ports[entry.signal] for entry in config.inputs]
        self._r = self.DeclareVectorInputPort("r", self._na)
        x0 = self.initial_state()
        self._W0, self._c0, self._s0 = (a.copy() for a in self.unpack(x0))
        self._c0_flat, self._s0_flat = self._c0.ravel(), self._s0.ravel()
        box = self._box_bounds if self._box_bounds is not None else (np.zeros(0),) * 3
        self._law_constants = (
            self._offsets[0], self._offsets[1], self._d, self._gradient, self._tune,
            self._bias, self._minus_rate, self._joint_of_entry, self._joint_of_w,
            np.asarray(self._g1, dtype=float) * np.ones(self._na), self._gauss_of_w,
            self._unit_of_c, self._joint_of_c, self._joint_of_unit, self._neg_g1_w,
            self._neg_g2_c, self._neg_g3_u,
            np.array([config.leakage_weights, config.leakage_centres, config.leakage_sigmas],
                     dtype=float),
            self._c0_flat, self._s0_flat,
            np.array([config.weight_bound, config.projection_layer * config.weight_bound]),
            *box)
        if self._period > 0:  # sampled: the law stepped by forward Euler once a period
            state_index = self.DeclareDiscreteState(BasicVector(x0))
            self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
            state_ticket = self.xd_ticket()
        else:
            state_index = self.DeclareContinuousState(BasicVector(x0))
            state_ticket = self.xc_ticket()
        tickets = {port.ticket() for port in self._signal_ports.values()} | {state_ticket}
        if self._period > 0:
            # sampled: the output and the update at t_k see one state and one input sample, so
            # they share one evaluation of the networks (a cache entry). Continuous, the output
            # and the derivatives rarely see the same state and inputs (beside the SAP plant
            # never: its step changes q between the two), so each computes its own and no
            # cache entry adds its overhead
            entry = self.DeclareCacheEntry(
                "networks",
                ValueProducer(allocate=lambda: AbstractValue.Make(None),
                              calc=lambda context, value: value.set_value(self._terms(context))),
                set(tickets),
            )
            self._shared_terms = lambda context: entry.Eval(context)
        else:
            self._shared_terms = self._terms
        if self._robust:
            tickets.add(self._r.ticket())
        self.DeclareVectorOutputPort(
            "y", BasicVector(self._na), self._calc_y, prerequisites_of_calc=tickets
        )
        self.DeclareStateOutputPort("parameters", state_index)

    @property
    def num_joints(self) -> int:
        """Na, the number of networks (active joints)."""
        return self._na

    @property
    def num_units(self) -> int:
        """L, Gaussian units per network."""
        return self._L

    @property
    def input_dim(self) -> int:
        """d, each network's input dimension."""
        return self._d

    @property
    def tunes_centres_and_sigmas(self) -> bool:
        return self._tune

    @property
    def config(self) -> RbfnConfig:
        return self._config

    def state_size(self) -> int:
        """Na (M + L d + L): W, c (d coordinates) and sigma."""
        return state_size(self._na, self._L, self._d, self._bias)

    def initial_state(self) -> np.ndarray:
        """The state at t = 0: W = initial_weight, c = the initial centres, s = initial_sigma."""
        W = np.full((self._na, self._M), float(self._config.initial_weight))
        c = np.broadcast_to(self._config.initial_centres_array(), (self._na, self._L, self._d))
        sigma = np.full((self._na, self._L), float(self._config.initial_sigma))
        return self.pack(W, c, sigma)

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Split a state vector (or a logged sample) into W (Na, M), c (Na, L, d), sigma (Na, L)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.state_size(),):
            raise ValueError(f"RbfnBank state has shape {x.shape}: expected ({self.state_size()},)")
        return tuple(a.copy() for a in unpack(x, self._na, self._L, self._d, self._bias))

    def pack(self, W: np.ndarray, c: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        """The state vector of ``W (Na, M), c (Na, L, d), sigma (Na, L)``; inverse of unpack."""
        shapes = {
            "W": (np.asarray(W).shape, (self._na, self._M)),
            "c": (np.asarray(c).shape, (self._na, self._L, self._d)),
            "sigma": (np.asarray(sigma).shape, (self._na, self._L)),
        }
        for name, (got, expected) in shapes.items():
            if got != expected:
                raise ValueError(f"RbfnBank {name} has shape {got}: expected {expected}")
        return np.concatenate([np.ravel(W), np.ravel(c), np.ravel(sigma)]).astype(float)

    @staticmethod
    def _raise_bad_sigma(context, sigma: np.ndarray) -> None:
        bad = ~(sigma > 0)
        i, j = np.argwhere(bad)[0]
        raise RuntimeError(
            f"RbfnBank variance sigma[joint {i}, unit {j}] = {sigma[i, j]!r} at "
            f"t = {context.get_time()!r} s: variances must stay > 0 "
            f"({int(np.count_nonzero(bad))} non-positive)"
        )

    def _check_sigma(self, context, x) -> None:
        """Raise if a variance in the state vector ``x`` is not > 0 (or NaN)."""
        sigma = x[self._offsets[1]:]
        if not sigma.min() > 0:  # also catches NaN
            self._raise_bad_sigma(context, sigma.reshape(self._na, self._L))

    def _input_minus_centres(self, context, x) -> np.ndarray:
        """``x_ik - c_ijk`` (Na L d,), flat like c: the normalised inputs minus the centres."""
        X = np.array([port.Eval(context) for port in self._inputs]).ravel()  # x_ik at k Na + i
        if self._scaled:
            X /= self._scale_flat  # x = signal / scale (a scale of 1 is exact)
        nw, nc = self._offsets
        return X[self._input_of_c] - x[nw:nc]

    def _sum_over_inputs(self, a: np.ndarray) -> np.ndarray:
        """``sum_k a_ijk`` (Na L,) of ``a`` flat like c, input by input in order (what np.sum
        does over so short an axis); for d = 1 a view of ``a``."""
        d = self._d
        acc = a[0::d]
        for k in range(1, d):
            acc = acc + a[k::d]
        return acc

    def _activations(self, x, d2) -> np.ndarray:
        """Activations (Na M,), flat like W (bias unit's 1 last per joint), of the state ``x``
        and the squared distances ``d2 = ||x_i - c_ij||^2`` (Na L,).

        Eq (21) as ``exp(d2 / (-2 s^2))``, on flat arrays (fewer numpy calls than the (Na, L, d)
        shapes; the same arithmetic, input by input, as :func:`activations` up to round-off).
        """
        nw, nc = self._offsets
        sigma = x[nc:]
        R = d2 / (sigma * sigma * -2.0)
        np.exp(R, out=R)  # R is this call's own temporary
        if not self._bias:
            return R
        with_bias = np.ones(nw)
        with_bias[self._gauss_of_w] = R
        return with_bias

    def _terms(self, context, *, activations: bool = True) -> tuple:
        """What the output and the law use at ``context``: the state vector x (its variances
        checked), ``x_ik - c_ijk`` (flat like c), ``d2 = ||x_i - c_ij||^2`` (Na L,) and the
        activations (:meth:`_activations`'s; one compiled call,
        :func:`~drake_rbfn.systems.adaptive_kernels.rbfn_terms`). Read-only: the sampled mode
        shares them between the output and the update. (``activations``: unused, kept for
        the callers that need no activations; the call computes them at no extra cost.)"""
        x = self._state(context)
        if self._hold_bounds:
            self._onto_bounds(x)
        self._check_sigma(context, x)
        X = np.concatenate([port.Eval(context) for port in self._inputs])  # x_ik at k Na + i
        if self._scaled:
            X /= self._scale_flat  # x = signal / scale (a scale of 1 is exact)
        nw, nc = self._offsets
        diff, d2, R = self._kernels.rbfn_terms(x, X, self._input_of_c, nw, nc, self._d,
                                               self._gauss_of_w, self._bias)
        return x, diff, d2, R

    def _onto_bounds(self, x) -> None:
        """Continuous mode: the state ``x`` (a copy) put onto the projection's bounds, in place,
        before the output and the law use it.

        The projected flow never leaves the bounds, but an explicit Runge-Kutta stage of the
        error-controlled integrator evaluates the law at a trial state ``x + h k``, which a
        large rate can carry through a bound (a width past sigma_min to a negative value,
        where the networks are undefined). Evaluating at the projected state makes the law
        ``f(P(x))``: the same inside the bounds (P is the identity there, bit for bit),
        defined and Lipschitz everywhere (P is), and with zero outward rate at and beyond a
        bound (the smooth projection's), so the integrator's error control sees the clipped
        stage and shortens the step instead of the run stopping. The state itself is the
        accepted steps', inside the bounds up to the integrator's error. The widths are held
        from below only by a positive ``sigma_min`` (sigma = 0 is no bound: a non-positive
        width there still stops the run, :meth:`_check_sigma`).
        """
        cfg = self._config
        nw, nc = self._offsets
        if math.isfinite(cfg.weight_bound):
            W = x[:nw].reshape(self._na, self._M)
            norms = np.sqrt(np.sum(W * W, axis=-1))
            over = norms > cfg.weight_bound
            W[over] *= (cfg.weight_bound / norms[over])[:, None]
        if math.isfinite(cfg.centre_bound):
            np.clip(x[nw:nc], -cfg.centre_bound, cfg.centre_bound, out=x[nw:nc])
        lower = cfg.sigma_min if cfg.sigma_min > 0 else -math.inf
        if lower > -math.inf or math.isfinite(cfg.sigma_max):
            np.clip(x[nc:], lower, cfg.sigma_max, out=x[nc:])

    def _state(self, context) -> np.ndarray:
        """The parameters' state vector, continuous or (sampled) discrete."""
        if self._period > 0:
            return context.get_discrete_state(0).CopyToVector()
        return context.get_continuous_state_vector().CopyToVector()

    def _calc_y(self, context, y):
        x, _, _, R = self._shared_terms(context)
        out = self._kernels.rbfn_output(x, R, self._na)  # sum_j w_ij R_ij
        if self._robust:
            k, phi = self._config.robust_gain, self._config.robust_width
            out -= k * np.clip(self._r.Eval(context) / phi, -1.0, 1.0)
        y.SetFromVector(out)

    def DoCalcTimeDerivatives(self, context, derivatives):
        if self._period > 0:
            return
        terms = self._terms(context, activations=not self._gradient)
        derivatives.get_mutable_vector().SetFromVector(self._law(terms, self._r.Eval(context)))

    def _update(self, context, discrete_state):
        """The sampled mode's step: ``x+ = P(x + T f(x, inputs))``, f the law of continuous mode
        (forward Euler on the period; first order in T) and P the projection's set.

        The smooth projection of f keeps the continuous flow inside the bounds, but one Euler
        step of a large rate can still jump past them (a width through sigma_min to a negative
        value); P puts such a step back on the bound it crossed: W radially onto its ball, c
        and sigma onto their box. Inside the bounds P is the identity.
        """
        terms = self._shared_terms(context)
        rate = self._law(terms, self._r.Eval(context))
        x = terms[0] + self._period * rate
        if self._project:
            self._clip_to_bounds(x)
        discrete_state.get_mutable_vector(0).SetFromVector(x)

    def _clip_to_bounds(self, x) -> None:
        """Each finite bound of the projection enforced on the state ``x``, in place."""
        cfg = self._config
        nw, nc = self._offsets
        if math.isfinite(cfg.weight_bound):
            W = x[:nw].reshape(self._na, self._M)
            norms = np.sqrt(np.sum(W * W, axis=-1))
            over = norms > cfg.weight_bound
            W[over] *= (cfg.weight_bound / norms[over])[:, None]
        if math.isfinite(cfg.centre_bound):
            np.clip(x[nw:nc], -cfg.centre_bound, cfg.centre_bound, out=x[nw:nc])
        if cfg.sigma_min > 0 or math.isfinite(cfg.sigma_max):
            np.clip(x[nc:], cfg.sigma_min, cfg.sigma_max, out=x[nc:])

    def _law(self, terms, r) -> np.ndarray:
        """The adaptation law's rate at the :meth:`_terms` of a state (either mode) and the
        sliding variable ``r``, projection included: one compiled call
        (:func:`~drake_rbfn.systems.adaptive_kernels.rbfn_rate`), the arithmetic of
        :meth:`_law_numpy`."""
        x, diff, d2, R = terms
        return self._kernels.rbfn_rate(x, diff, d2, R, np.asarray(r, dtype=float),
                                       *self._law_constants)

    def _law_numpy(self, terms, r) -> np.ndarray:
        """:meth:`_law` in NumPy: the reference the compiled law is tested against
        (``tests/test_rbfn_bank.py``)."""
        x, _, _, R = terms
        x = x.copy()  # _project_in_place reads x; the terms are shared read-only
        if self._gradient:
            out = self._gradient_law(terms, r)
        else:
            # (30)-(32) leakage: -G |r_i| times each entry (W, c, sigma), in one product
            out = self._minus_rate * np.abs(r)[self._joint_of_entry]
            out *= x
            # (30): the weights also get -G1 R r_i
            out[: R.size] -= R * (self._g1 * r)[self._joint_of_w]
        if self._project:
            self._project_in_place(x, out)
        return out

    def _gradient_law(self, terms, r) -> np.ndarray:
        """The gradient law's derivatives at the :meth:`_terms` of a state (its flat layout).

        :func:`activation_gradients` and the laws of the module docstring inlined on flat
        arrays, the same operations in the same order, into one output array.
        """
        cfg = self._config
        nw, nc = self._offsets
        x, diff, d2, _ = terms  # diff = x - c, flat like c
        W, c, sigma = x[:nw], x[nw:nc], x[nc:]
        inv_s2 = 1.0 / (sigma * sigma)
        R = np.exp(-0.5 * d2 * inv_s2)
        abs_r = np.abs(r)
        out = np.empty(x.size)
        if self._tune:
            dR_dc = (R * inv_s2)[self._unit_of_c] * diff
            dR_ds = R * d2 * inv_s2 / sigma
            # Psi = R - R'_c c - R'_s sigma, the Taylor-corrected regressor
            psi = R - self._sum_over_inputs(dR_dc * c) - dR_ds * sigma
        else:
            # weights only: the ideal weights are those of the fixed c, sigma (c~ = sigma~ = 0),
            # so the Taylor terms vanish and the regressor is R itself
            psi = R
        if self._bias:
            psi_w = np.ones(nw)
            psi_w[self._gauss_of_w] = psi
        else:
            psi_w = psi
        # dW = -G_W (Psi r + kappa_W |r| W)
        t = psi_w * r[self._joint_of_w]
        t += (cfg.leakage_weights * abs_r)[self._joint_of_w] * W
        np.multiply(self._neg_g1_w, t, out=out[:nw])
        if not self._tune:
            out[nw:] = 0.0
            return out
        wr = (W[self._gauss_of_w] if self._bias else W) * r[self._joint_of_unit]  # w_ij r_i
        # dc = -G_c (w r dR/dc + kappa_c |r| (c - c0))
        t = wr[self._unit_of_c] * dR_dc
        t += (cfg.leakage_centres * abs_r)[self._joint_of_c] * (c - self._c0_flat)
        np.multiply(self._neg_g2_c, t, out=out[nw:nc])
        # dsigma = -G_s (w r dR/dsigma + kappa_s |r| (sigma - sigma0))
        t = wr * dR_ds
        t += (cfg.leakage_sigmas * abs_r)[self._joint_of_unit] * (sigma - self._s0_flat)
        np.multiply(self._neg_g3_u, t, out=out[nc:])
        return out

    def _segment_bounds(self):
        """Per entry of the state after W (c, then sigma): where the box projection's upper and
        lower boundary layers start and their width, or None without a finite box bound.

        An entry without an upper (lower) bound gets ``+inf`` (``-inf``) and width 1, so its
        ramp argument is ``-inf`` and its update is multiplied by exactly 1.
        """
        cfg, layer = self._config, self._config.projection_layer
        na, L, d = self._na, self._L, self._d
        parts = []  # (count, upper start, lower start, width) for c and sigma
        if math.isfinite(cfg.centre_bound):
            b = cfg.centre_bound
            width = layer * b
            parts.append((na * L * d, b - width, -b + width, width))
        else:
            parts.append((na * L * d, math.inf, -math.inf, 1.0))
        if math.isfinite(cfg.sigma_max) or cfg.sigma_min > 0:
            lo = cfg.sigma_min if cfg.sigma_min > 0 else -math.inf
            span = cfg.sigma_max - cfg.sigma_min if math.isfinite(cfg.sigma_max) else cfg.sigma_min
            width = layer * span
            parts.append((na * L, cfg.sigma_max - width, lo + width, width))
        else:
            parts.append((na * L, math.inf, -math.inf, 1.0))
        if all(math.isinf(upper) and math.isinf(lower) for _, upper, lower, _ in parts):
            return None
        upper, lower, width = (
            np.concatenate([np.full(n, part[k]) for n, *part in parts]) for k in range(3)
        )
        return upper, lower, width

    @staticmethod
    def _one_minus_ramp(s: np.ndarray) -> np.ndarray:
        """``1 - _ramp(s)``, ``s`` overwritten."""
        np.clip(s, 0.0, 1.0, out=s)
        return 1.0 - s * s * (3.0 - 2.0 * s)

    def _project_in_place(self, x, out) -> None:
        """:func:`project_ball` on the weights, :func:`project_box` on c and sigma, in ``out``.

        The same arithmetic, skipped where it cannot change the update: a joint whose weights
        are inside the ball's boundary layer, the box while no parameter is in a layer (a NaN
        parameter counts as in one), and the centres and widths when they do not adapt (zero
        update).
        """
        cfg = self._config
        nw = self._offsets[0]
        if math.isfinite(cfg.weight_bound):
            width = cfg.projection_layer * cfg.weight_bound
            inner = cfg.weight_bound - width
            W = x[:nw].reshape(self._na, self._M)
            dW = out[:nw].reshape(self._na, self._M)
            for i, norm2 in enumerate(np.sum(W * W, axis=-1).tolist()):
                # Na scalars: plain floats are cheaper than arrays (the same IEEE arithmetic)
                if math.sqrt(norm2) <= inner:
                    continue  # inside the layer: lam = 0
                radial = float(np.sum(W[i] * dW[i]))
                if not radial > 0:
                    continue  # moving inward: lam = 0
                s = min(max((math.sqrt(norm2) - inner) / width, 0.0), 1.0)
                lam = s * s * (3.0 - 2.0 * s)
                dW[i] -= lam * radial / (norm2 if norm2 > 0 else 1.0) * W[i]
        if self._box_bounds is None or not self._tune:
            return
        upper, lower, width = self._box_bounds
        theta, dtheta = x[nw:], out[nw:]  # c and sigma, flat
        if not (theta - upper).max() <= 0:  # some parameter in an upper layer
            s = (theta - upper) / width
            np.multiply(dtheta, self._one_minus_ramp(s), out=dtheta, where=dtheta > 0)
        if not (lower - theta).max() <= 0:  # some parameter in a lower layer
            s = (lower - theta) / width
            np.multiply(dtheta, self._one_minus_ramp(s), out=dtheta, where=dtheta < 0)
