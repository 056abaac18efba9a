"""RbfnBank: ports and sizes, fixed inputs, outputs and derivatives against the paper's
equations (18)-(21), (30)-(32) evaluated by hand, then a short simulation against the
closed-form solution of the weight law."""

import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig

from drake_rbfn.systems.rbfn_bank import RbfnBank, RbfnConfig, activations, output

NA = 2  # the five-bar's active joints
L = 25  # the paper's 5 x 5 grid
PAPER_GRID = [-1.0, -0.5, 0.0, 0.5, 1.0]


def make_config(**kw) -> RbfnConfig:
    args = dict(
        learning_rate_weights=[0.05, 0.009],
        learning_rate_centres=[0.05, 0.02],
        learning_rate_sigmas=[0.01, 0.0005],
    )
    args.update(kw)
    return RbfnConfig(**args)


def random_state(bank: RbfnBank, rng: np.random.Generator):
    """W, c, sigma of moderate size, sigma in [0.2, 1] so activations are not all ~0."""
    W = rng.uniform(-2.0, 2.0, size=(bank.num_joints, bank.num_units))
    c = rng.uniform(-1.0, 1.0, size=(bank.num_joints, bank.num_units, 2))
    sigma = rng.uniform(0.2, 1.0, size=(bank.num_joints, bank.num_units))
    return W, c, sigma


def fix_inputs(bank, context, e, edot, r):
    bank.GetInputPort("e").FixValue(context, np.asarray(e, dtype=float))
    bank.GetInputPort("edot").FixValue(context, np.asarray(edot, dtype=float))
    bank.GetInputPort("r").FixValue(context, np.asarray(r, dtype=float))


def hand_activation(e: float, edot: float, centre, s: float) -> float:
    """Eq (21) for one unit, written out: exp(-((e - c1)^2 + (edot - c2)^2) / (2 s^2))."""
    return math.exp(-((e - centre[0]) ** 2 + (edot - centre[1]) ** 2) / (2.0 * s * s))


# --- ports and sizes --------------------------------------------------------------------------


@pytest.mark.parametrize("num_joints, grid", [(2, PAPER_GRID), (3, [-0.5, 0.0, 0.5])])
def test_ports_and_sizes(num_joints, grid):
    units = len(grid) ** 2
    rates = [0.1] * num_joints
    config = RbfnConfig(
        num_units=units,
        centre_grid=grid,
        learning_rate_weights=rates,
        learning_rate_centres=rates,
        learning_rate_sigmas=rates,
    )
    bank = RbfnBank(config, num_joints)
    assert bank.num_input_ports() == 3 and bank.num_output_ports() == 2
    for name in ("e", "edot", "r"):
        assert bank.GetInputPort(name).size() == num_joints
    assert bank.GetOutputPort("y").size() == num_joints
    assert bank.GetOutputPort("parameters").size() == 4 * num_joints * units
    context = bank.CreateDefaultContext()
    assert context.num_continuous_states() == 4 * num_joints * units
    assert context.num_discrete_state_groups() == 0 and context.num_abstract_states() == 0


def test_feedthrough_y_from_errors_only():
    # y = W^T R(e, edot): feedthrough from e and edot, none from r (it only drives the laws),
    # and the parameter port is the state.
    bank = RbfnBank(make_config(), NA)
    idx = {name: bank.GetInputPort(name).get_index() for name in ("e", "edot", "r")}
    y = bank.GetOutputPort("y").get_index()
    p = bank.GetOutputPort("parameters").get_index()
    assert bank.HasDirectFeedthrough(idx["e"], y)
    assert bank.HasDirectFeedthrough(idx["edot"], y)
    assert not bank.HasDirectFeedthrough(idx["r"], y)
    assert not any(bank.HasDirectFeedthrough(i, p) for i in idx.values())


def test_initial_state_is_the_paper_grid():
    bank = RbfnBank(make_config(), NA)
    x0 = bank.CreateDefaultContext().get_continuous_state_vector().CopyToVector()
    W, c, sigma = bank.unpack(x0)
    # The 5 x 5 grid written out, e varying slowest.
    expected = np.array([[a, b] for a in PAPER_GRID for b in PAPER_GRID])
    assert expected[1].tolist() == [-1.0, -0.5] and expected[5].tolist() == [-0.5, -1.0]
    for i in range(NA):
        np.testing.assert_array_equal(c[i], expected)  # exact: the same decimal literals
    np.testing.assert_array_equal(W, np.full((NA, L), 0.1))
    np.testing.assert_array_equal(sigma, np.full((NA, L), 0.141))


def test_explicit_initial_centres_override_the_grid():
    centres = [[0.1 * j, -0.2 * j] for j in range(4)]
    bank = RbfnBank(make_config(num_units=4, initial_centres=centres), NA)
    _, c, _ = bank.unpack(bank.initial_state())
    for i in range(NA):
        np.testing.assert_array_equal(c[i], np.asarray(centres))


def test_state_layout_pack_unpack(rng):
    bank = RbfnBank(make_config(), NA)
    W, c, sigma = random_state(bank, rng)
    x = bank.pack(W, c, sigma)
    assert x.shape == (4 * NA * L,)
    # Documented indices: W[i, j] at i L + j; c[i, j, k] at Na L + 2 (i L + j) + k;
    # sigma[i, j] at 3 Na L + i L + j.
    i, j = 1, 7
    assert x[i * L + j] == W[i, j]
    assert x[NA * L + 2 * (i * L + j) + 1] == c[i, j, 1]
    assert x[3 * NA * L + i * L + j] == sigma[i, j]
    for got, want in zip(bank.unpack(x), (W, c, sigma), strict=True):
        np.testing.assert_array_equal(got, want)
    with pytest.raises(ValueError, match="shape"):
        bank.unpack(x[:-1])
    with pytest.raises(ValueError, match="sigma"):
        bank.pack(W, c, sigma[:, :-1])


def test_parameters_port_is_the_state(rng):
    bank = RbfnBank(make_config(), NA)
    context = bank.CreateDefaultContext()
    x = bank.pack(*random_state(bank, rng))
    context.SetContinuousState(x)
    np.testing.assert_array_equal(bank.GetOutputPort("parameters").Eval(context), x)


# --- fixed inputs: outputs against the paper's equations ---------------------------------------


@pytest.mark.parametrize("e", [(-0.7, 0.0), (0.0, 0.3), (0.25, -1.2)])
@pytest.mark.parametrize("edot", [(0.0, 0.0), (-0.5, 0.9), (1.5, -0.1)])
def test_output_is_weighted_sum(e, edot, rng):
    bank = RbfnBank(make_config(), NA)
    context = bank.CreateDefaultContext()
    W, c, sigma = random_state(bank, rng)
    context.SetContinuousState(bank.pack(W, c, sigma))
    fix_inputs(bank, context, e, edot, r=[0.4, -0.2])
    y = bank.GetOutputPort("y").Eval(context)
    expected = [
        sum(W[i, j] * hand_activation(e[i], edot[i], c[i, j], sigma[i, j]) for j in range(L))
        for i in range(NA)
    ]
    np.testing.assert_allclose(y, expected, rtol=0, atol=1e-13)  # 25-term sums of |W R| <= 2
    # r drives the adaptation only.
    bank.GetInputPort("r").FixValue(context, np.array([-3.0, 5.0]))
    np.testing.assert_array_equal(bank.GetOutputPort("y").Eval(context), y)


def test_pure_functions_match_the_definition(rng):
    c = rng.uniform(-1.0, 1.0, size=(L, 2))
    sigma = rng.uniform(0.1, 1.0, size=L)
    W = rng.uniform(-1.0, 1.0, size=L)
    x = np.array([0.3, -0.4])
    R = activations(x, c, sigma)
    expected = [hand_activation(x[0], x[1], c[j], sigma[j]) for j in range(L)]
    np.testing.assert_allclose(R, expected, rtol=1e-15, atol=0)  # one exp of the same sum
    assert output(W, R) == pytest.approx(float(np.dot(W, R)), abs=1e-15)
    # The unit at x has activation exactly 1; at one sigma away, exp(-1/2).
    np.testing.assert_allclose(
        activations(x, [x, x + [0.2, 0.0]], [0.5, 0.2]), [1.0, math.exp(-0.5)], rtol=1e-15
    )


# --- derivatives: the adaptation laws (30)-(32) -----------------------------------------------

ERROR_GRID = [(0.0, 0.0), (0.2, -0.6), (-0.9, 0.45)]  # (joint 1, joint 2), rad or rad/s
R_GRID = [(0.0, 0.0), (0.5, -0.3), (-1.1, 0.0), (-0.05, 2.0)]  # rad/s, with r = 0 and r < 0


def hand_laws(W, c, sigma, e, edot, r, g1, g2, g3, tune):
    """Eq (30)-(32) unit by unit: dW = -G1 R r - G1 |r| W, dc = -G2 |r| c, ds = -G3 |r| s."""
    dW = np.zeros_like(W)
    dc = np.zeros_like(c)
    ds = np.zeros_like(sigma)
    for i in range(W.shape[0]):
        for j in range(W.shape[1]):
            Rij = hand_activation(e[i], edot[i], c[i, j], sigma[i, j])
            dW[i, j] = -g1[i] * Rij * r[i] - g1[i] * abs(r[i]) * W[i, j]
            if tune:
                dc[i, j, 0] = -g2[i] * abs(r[i]) * c[i, j, 0]
                dc[i, j, 1] = -g2[i] * abs(r[i]) * c[i, j, 1]
                ds[i, j] = -g3[i] * abs(r[i]) * sigma[i, j]
    return dW, dc, ds


@pytest.mark.parametrize("tune", [True, False], ids=["full", "weights_only"])
@pytest.mark.parametrize("e, edot", [(a, b) for a in ERROR_GRID for b in ERROR_GRID])
@pytest.mark.parametrize("r", R_GRID)
def test_derivatives_match_laws(tune, e, edot, r, rng):
    config = make_config()
    bank = RbfnBank(config, NA, tune_centres_and_sigmas=tune)
    context = bank.CreateDefaultContext()
    W, c, sigma = random_state(bank, rng)
    context.SetContinuousState(bank.pack(W, c, sigma))
    fix_inputs(bank, context, e, edot, r)
    xdot = bank.EvalTimeDerivatives(context).CopyToVector()
    dW, dc, ds = bank.unpack(xdot)
    want_dW, want_dc, want_ds = hand_laws(
        W,
        c,
        sigma,
        e,
        edot,
        r,
        config.learning_rate_weights,
        config.learning_rate_centres,
        config.learning_rate_sigmas,
        tune,
    )
    # Products of O(1) numbers with rates <= 0.05, differing only in summation order.
    np.testing.assert_allclose(dW, want_dW, rtol=0, atol=1e-15)
    if tune:
        np.testing.assert_allclose(dc, want_dc, rtol=0, atol=1e-15)
        np.testing.assert_allclose(ds, want_ds, rtol=0, atol=1e-15)
    else:
        assert np.all(dc == 0.0) and np.all(ds == 0.0)  # fixed, exactly
    for i in range(NA):
        if r[i] == 0.0:  # no adaptation without error, in either mode
            assert np.all(dW[i] == 0.0) and np.all(dc[i] == 0.0) and np.all(ds[i] == 0.0)


def test_weight_law_drives_output_against_r():
    # With c, sigma fixed, d(y_i)/dt = R_i . dW_i = -G1 r |R|^2 - G1 |r| y_i: at y = 0 the
    # output moves against r (sign convention of r in eq 14-15).
    bank = RbfnBank(make_config(initial_weight=0.0), NA, tune_centres_and_sigmas=False)
    context = bank.CreateDefaultContext()
    fix_inputs(bank, context, e=[0.0, 0.5], edot=[0.0, 0.0], r=[0.3, -0.4])
    dW, _, _ = bank.unpack(bank.EvalTimeDerivatives(context).CopyToVector())
    _, c, sigma = bank.unpack(bank.initial_state())
    R = activations(np.array([[0.0, 0.0], [0.5, 0.0]]), c, sigma)
    dy = np.sum(R * dW, axis=-1)
    assert dy[0] < 0 < dy[1]


@pytest.mark.parametrize("bad", [0.0, -0.01, float("nan")])
@pytest.mark.parametrize("port", ["derivatives", "y"])
def test_nonpositive_sigma_raises(bad, port):
    bank = RbfnBank(make_config(), NA)
    context = bank.CreateDefaultContext()
    W, c, sigma = bank.unpack(bank.initial_state())
    sigma[1, 7] = bad
    context.SetContinuousState(bank.pack(W, c, sigma))
    fix_inputs(bank, context, [0.1, 0.1], [0.0, 0.0], [0.2, 0.2])
    with pytest.raises(RuntimeError, match=r"sigma\[joint 1, unit 7\] = .*must stay > 0"):
        if port == "derivatives":
            bank.EvalTimeDerivatives(context)
        else:
            bank.GetOutputPort("y").Eval(context)


# --- configuration ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("num_units", 24, "num_units = 24"),
        ("num_units", 0, "num_units"),
        ("centre_grid", [], "centre_grid"),
        ("centre_grid", [0.0, 1.0, 2.0], "centre_grid"),
        ("initial_centres", [[0.0, 0.0]] * 24, "initial_centres"),
        ("initial_centres", [[0.0, 0.0, 0.0]] * 25, "initial_centres"),
        ("initial_sigma", 0.0, "initial_sigma = 0.0"),
        ("initial_sigma", -0.141, "initial_sigma"),
        ("initial_weight", float("inf"), "initial_weight"),
        ("learning_rate_weights", [-0.01, 0.01], "learning_rate_weights"),
        ("learning_rate_centres", [0.05], "learning_rate_centres"),
        ("learning_rate_sigmas", [0.01, float("nan")], "learning_rate_sigmas"),
        ("learning_rate_sigmas", [0.01, 0.01, 0.01], "learning_rate_sigmas"),
    ],
)
def test_bad_config_names_the_field(field, value, match):
    config = make_config(**{field: value})
    with pytest.raises(ValueError, match=match):
        config.validate(NA)
    with pytest.raises(ValueError, match=match):
        RbfnBank(config, NA)


def test_defaults_are_valid_and_load_from_yaml():
    RbfnConfig().validate(2)  # the paper's circle, fully tuned case
    config = yaml_load_typed(
        schema=RbfnConfig,
        data="""
num_units: 2
initial_centres: [[0.0, 0.1], [-0.2, 0.3]]
learning_rate_weights: [0.01, 0.009]
law: gradient
inputs: [{signal: v_d, scale: 2.0}, {signal: a_d, scale: 20.0}]
""",
    )
    config.validate(2)
    assert config.initial_centres == [[0.0, 0.1], [-0.2, 0.3]]
    assert config.learning_rate_weights == [0.01, 0.009] and config.law == "gradient"
    assert [(i.signal, i.scale) for i in config.inputs] == [("v_d", 2.0), ("a_d", 20.0)]
    assert config.initial_sigma == 0.141  # untouched fields keep their defaults
    default = RbfnConfig()
    assert default.law == "paper" and not default.bias_unit
    assert [(i.signal, i.scale) for i in default.inputs] == [("e", 1.0), ("edot", 1.0)]


# --- a short simulation -----------------------------------------------------------------------


def simulate(bank: RbfnBank, e, edot, r, duration_s: float, config: SimulatorConfig):
    context = bank.CreateDefaultContext()
    fix_inputs(bank, context, e, edot, r)
    simulator = Simulator(bank, context)
    ApplySimulatorConfig(config, simulator)
    simulator.AdvanceTo(duration_s)
    return bank.unpack(context.get_continuous_state_vector().CopyToVector())


E, EDOT, R_IN = [0.2, -0.45], [-0.3, 0.1], [0.5, -0.8]
G1 = [2.0, 1.5]  # 1/rad: G1 |r| = 1.0 and 1.2 per second, so W moves O(1) within 1 s
STEP_S = 1e-3  # s, fixed RK3 step
FIXED_RK3 = SimulatorConfig(
    integration_scheme="runge_kutta3", max_step_size=STEP_S, use_error_control=False
)


def test_weights_only_simulation_matches_closed_form():
    # x and c are fixed, so R is constant and dW = -G1 (R r + |r| W) is linear:
    # W(t) = W_inf + (W0 - W_inf) exp(-G1 |r| t), W_inf = -R r / |r|.
    config = make_config(learning_rate_weights=G1, initial_weight=0.1)
    bank = RbfnBank(config, NA, tune_centres_and_sigmas=False)
    T = 1.0
    W, c, sigma = simulate(
        bank,
        E,
        EDOT,
        R_IN,
        T,
        FIXED_RK3,
    )
    W0, c0, s0 = bank.unpack(bank.initial_state())
    np.testing.assert_array_equal(c, c0)
    np.testing.assert_array_equal(sigma, s0)
    R = activations(np.stack([E, EDOT], axis=-1), c0, s0)
    r = np.asarray(R_IN)
    rate = (np.asarray(G1) * np.abs(r))[:, None]
    W_inf = -R * np.sign(r)[:, None]
    expected = W_inf + (W0 - W_inf) * np.exp(-rate * T)
    # A third-order step is exact for the constant W_inf and errs by (kh)^4 / 4! on the
    # deviation, so the global error is <= T k^4 h^3 / 24 |W0 - W_inf| = 8.6e-11 x 1.1
    # for k = 1.2 1/s, h = 1e-3 s; 1e-9 leaves a margin of ~10.
    np.testing.assert_allclose(W, expected, rtol=0, atol=1e-9)
    assert np.max(np.abs(W - W0)) > 0.3  # the weights did move: the check is not vacuous


def test_full_simulation_centres_and_sigmas_decay():
    # dc = -G2 |r| c and ds = -G3 |r| s with constant r: c(t) = c0 exp(-G2 |r| t), same for s.
    G2, G3 = [0.8, 0.5], [0.4, 1.0]
    config = make_config(
        learning_rate_weights=G1, learning_rate_centres=G2, learning_rate_sigmas=G3
    )
    bank = RbfnBank(config, NA)
    T = 1.0
    _, c, sigma = simulate(
        bank,
        E,
        EDOT,
        R_IN,
        T,
        FIXED_RK3,
    )
    _, c0, s0 = bank.unpack(bank.initial_state())
    r = np.abs(np.asarray(R_IN))
    # Same RK3 bound as above with k <= 0.8 1/s and |c0|, s0 <= 1: <= 1.7e-11.
    np.testing.assert_allclose(
        c, c0 * np.exp(-(np.asarray(G2) * r)[:, None, None] * T), rtol=0, atol=1e-9
    )
    np.testing.assert_allclose(
        sigma, s0 * np.exp(-(np.asarray(G3) * r)[:, None] * T), rtol=0, atol=1e-9
    )


def test_simulation_stops_on_nonpositive_sigma():
    bank = RbfnBank(make_config(), NA)
    context = bank.CreateDefaultContext()
    W, c, sigma = bank.unpack(bank.initial_state())
    sigma[0, 3] = -1e-3
    context.SetContinuousState(bank.pack(W, c, sigma))
    fix_inputs(bank, context, E, EDOT, R_IN)
    simulator = Simulator(bank, context)
    with pytest.raises(RuntimeError, match=r"sigma\[joint 0, unit 3\]"):
        simulator.AdvanceTo(0.1)
