"""RbfnBank: ports and sizes, fixed inputs, outputs and derivatives against the paper's
equations (18)-(21), (30)-(32) evaluated by hand, then a short simulation against the
closed-form solution of the weight law."""

import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from drake_rbfn.diagram import build_diagram
from drake_rbfn.scenario import load_scenario, validate_scenario
from drake_rbfn.systems.rbfn_bank import (
    LAWS,
    SIGNALS,
    RbfnBank,
    RbfnConfig,
    RbfnInput,
    activation_gradients,
    activations,
    network_inputs,
    output,
    project_ball,
    project_box,
    taylor_regressor,
    unpack,
)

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


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("bad", [0.0, -0.01, float("nan")])
@pytest.mark.parametrize("port", ["derivatives", "y"])
def test_nonpositive_sigma_raises(bad, port, law):
    bank = RbfnBank(make_config(law=law), NA)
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


# --- general inputs: a port per signal, the scale applied -------------------------------------

SIGNAL_VALUES = {  # joint 1, joint 2 per signal (rad, rad/s or rad/s^2)
    "e": [0.03, -0.02], "edot": [-0.1, 0.2], "q": [1.2, 1.9], "v": [0.8, -1.1],
    "q_d": [1.1, 2.0], "v_d": [-0.7, 0.4], "a_d": [5.0, -3.0],
}


@pytest.mark.parametrize("name", SIGNALS)
def test_each_input_name_feeds_its_signal(name, rng):
    # One input dimension: the bank's ports are that signal and r, and the network sees
    # signal / scale (a 3-point lattice on the normalised axis).
    scale = 2.5
    config = make_config(
        num_units=3, centre_grid=[-0.5, 0.0, 0.5], inputs=[RbfnInput(signal=name, scale=scale)]
    )
    bank = RbfnBank(config, NA)
    assert [bank.get_input_port(k).get_name() for k in range(bank.num_input_ports())] == [
        name, "r"
    ]
    context = bank.CreateDefaultContext()
    W = rng.uniform(-1.0, 1.0, size=(NA, 3))
    c = rng.uniform(-1.0, 1.0, size=(NA, 3, 1))
    sigma = rng.uniform(0.5, 2.0, size=(NA, 3))
    context.SetContinuousState(bank.pack(W, c, sigma))
    value = np.asarray(SIGNAL_VALUES[name])
    bank.GetInputPort(name).FixValue(context, value)
    bank.GetInputPort("r").FixValue(context, np.zeros(NA))
    y = bank.GetOutputPort("y").Eval(context)
    x = value / scale
    expected = [
        sum(W[i, j] * math.exp(-((x[i] - c[i, j, 0]) ** 2) / (2 * sigma[i, j] ** 2))
            for j in range(3))
        for i in range(NA)
    ]
    np.testing.assert_allclose(y, expected, rtol=0, atol=1e-14)  # 3 terms of size <= 1
    # and unscaled it would differ (the check sees the scale)
    assert np.max(np.abs(y - [sum(W[i, j] * math.exp(-((value[i] - c[i, j, 0]) ** 2) / (
        2 * sigma[i, j] ** 2))for j in range(3)) for i in range(NA)])) > 1e-3


def test_several_inputs_share_ports_and_keep_their_order(rng):
    # Inputs [q / 0.5, v_d / 2, q / 4]: ports q, v_d (once each), r; x_i = [q_i/0.5, v_d_i/2,
    # q_i/4] against hand-written Gaussians on the 2 x 2 x 2 lattice.
    inputs = [RbfnInput("q", 0.5), RbfnInput("v_d", 2.0), RbfnInput("q", 4.0)]
    config = make_config(num_units=8, centre_grid=[-1.0, 1.0], inputs=inputs, bias_unit=True)
    bank = RbfnBank(config, NA)
    names = [bank.get_input_port(k).get_name() for k in range(bank.num_input_ports())]
    assert names == ["q", "v_d", "r"]
    context = bank.CreateDefaultContext()
    W = rng.uniform(-1.0, 1.0, size=(NA, 9))  # 8 Gaussians and the bias unit (last)
    c = rng.uniform(-3.0, 3.0, size=(NA, 8, 3))
    sigma = rng.uniform(1.0, 3.0, size=(NA, 8))
    context.SetContinuousState(bank.pack(W, c, sigma))
    q, v_d = np.array([1.2, 1.9]), np.array([-0.7, 0.4])
    bank.GetInputPort("q").FixValue(context, q)
    bank.GetInputPort("v_d").FixValue(context, v_d)
    bank.GetInputPort("r").FixValue(context, np.zeros(NA))
    y = bank.GetOutputPort("y").Eval(context)
    for i in range(NA):
        x = [q[i] / 0.5, v_d[i] / 2.0, q[i] / 4.0]
        want = W[i, 8] + sum(
            W[i, j] * math.exp(-sum((x[k] - c[i, j, k]) ** 2 for k in range(3))
                               / (2 * sigma[i, j] ** 2))
            for j in range(8)
        )
        assert y[i] == pytest.approx(want, abs=1e-14)
    # The lattice: first input slowest.
    _, c0, _ = bank.unpack(bank.initial_state())
    np.testing.assert_array_equal(c0[0, 1], [-1.0, -1.0, 1.0])
    np.testing.assert_array_equal(c0[0, 4], [1.0, -1.0, -1.0])


def test_module_unpack_is_the_bank_layout(rng):
    config = make_config(num_units=8, centre_grid=[-1.0, 1.0],
                         inputs=[RbfnInput("q", 1.0)] * 3, bias_unit=True)
    bank = RbfnBank(config, NA)
    states = np.stack([bank.pack(rng.normal(size=(NA, 9)), rng.normal(size=(NA, 8, 3)),
                                 rng.uniform(0.1, 1, size=(NA, 8))) for _ in range(4)])
    W, c, sigma = unpack(states, NA, 8, 3, True)  # (4, ...) samples, as a log
    for k in range(4):
        for got, want in zip((W[k], c[k], sigma[k]), bank.unpack(states[k]), strict=True):
            np.testing.assert_array_equal(got, want)
    with pytest.raises(ValueError, match="shape"):
        unpack(states, NA, 8, 3, False)


def test_robust_term_saturates_r():
    config = make_config(robust_gain=0.7, robust_width=0.05, initial_weight=0.0)
    bank = RbfnBank(config, NA)
    y = bank.GetOutputPort("y").get_index()
    assert bank.HasDirectFeedthrough(bank.GetInputPort("r").get_index(), y)
    context = bank.CreateDefaultContext()
    fix_inputs(bank, context, [0.0, 0.0], [0.0, 0.0], [0.02, -0.3])
    # y = 0 - k sat(r / phi): -0.7 * 0.4 and +0.7 (saturated)
    np.testing.assert_allclose(bank.GetOutputPort("y").Eval(context), [-0.28, 0.7], atol=1e-15)


# --- the gradient law --------------------------------------------------------------------------


def test_activation_gradients_match_central_differences(rng):
    d, units = 3, 6
    x = rng.uniform(-1.0, 1.0, size=d)
    c = rng.uniform(-1.0, 1.0, size=(units, d))
    sigma = rng.uniform(0.4, 1.0, size=units)
    R, dR_dc, dR_ds = activation_gradients(x, c, sigma)
    np.testing.assert_array_equal(R, activations(x, c, sigma))
    h = 1e-6
    # Central differences err by h^2 / 6 |R'''| (<= ~1e2 for sigma >= 0.4: 2e-11) plus rounding
    # eps / h ~ 2e-10: 1e-9 absolute, on derivatives of size ~1.
    for j in range(units):
        for k in range(d):
            cp, cm = c.copy(), c.copy()
            cp[j, k] += h
            cm[j, k] -= h
            fd = (activations(x, cp, sigma)[j] - activations(x, cm, sigma)[j]) / (2 * h)
            assert dR_dc[j, k] == pytest.approx(fd, abs=1e-9)
            # only unit j depends on c_j
            others = np.delete(activations(x, cp, sigma) - R, j)
            assert np.all(others == 0.0)
        sp, sm = sigma.copy(), sigma.copy()
        sp[j] += h
        sm[j] -= h
        fd = (activations(x, c, sp)[j] - activations(x, c, sm)[j]) / (2 * h)
        assert dR_ds[j] == pytest.approx(fd, abs=1e-9)
    assert np.abs(dR_dc).max() > 0.1 and np.abs(dR_ds).max() > 0.1  # not vacuous


def test_taylor_expansion_behind_the_regressor(rng):
    # y - y* = W~^T Psi + W^T (R'_c c~ + R'_s s~) + W~^T (R'_c c* + R'_s s*) + O(delta^2)
    # (module docstring): the remainder shrinks 4x when the parameter error halves.
    x = rng.uniform(-1.0, 1.0, size=2)
    c = rng.uniform(-1.0, 1.0, size=(5, 2))
    s = rng.uniform(0.5, 1.0, size=5)
    W = rng.uniform(-1.0, 1.0, size=5)
    dirs = rng.normal(size=(5, 2)), rng.normal(size=5), rng.normal(size=5)

    def remainder(delta):
        c_star, s_star, W_star = c - delta * dirs[0], s - delta * dirs[1], W - delta * dirs[2]
        _, dR_dc, dR_ds = activation_gradients(x, c, s)
        Wt, ct, st = W - W_star, c - c_star, s - s_star
        linear = (Wt @ taylor_regressor(x, c, s)
                  + W @ (np.sum(dR_dc * ct, axis=-1) + dR_ds * st)
                  + Wt @ (np.sum(dR_dc * c_star, axis=-1) + dR_ds * s_star))
        exact = W @ activations(x, c, s) - W_star @ activations(x, c_star, s_star)
        return exact - linear

    ratios = [remainder(d) / remainder(d / 2) for d in (2e-3, 1e-3, 5e-4)]
    # second order (a first-order mistake gives 2); the delta^3 term moves it by ~2 %
    np.testing.assert_allclose(ratios, 4.0, rtol=0.05)


def hand_gradient_laws(W, c, sigma, c0, s0, x, r, config, tune):
    """The gradient law unit by unit, from the closed-form Gaussian derivatives."""
    g1, g2, g3 = (np.asarray(getattr(config, f"learning_rate_{n}"))
                  for n in ("weights", "centres", "sigmas"))
    kW, kc, ks = config.leakage_weights, config.leakage_centres, config.leakage_sigmas
    na, L, d = c.shape
    dW, dc, ds = np.zeros_like(W), np.zeros_like(c), np.zeros_like(sigma)
    for i in range(na):
        for j in range(L):
            d2 = sum((x[i][k] - c[i, j, k]) ** 2 for k in range(d))
            Rj = math.exp(-d2 / (2 * sigma[i, j] ** 2))
            dRdc = [Rj * (x[i][k] - c[i, j, k]) / sigma[i, j] ** 2 for k in range(d)]
            dRds = Rj * d2 / sigma[i, j] ** 3
            psi = Rj - sum(dRdc[k] * c[i, j, k] for k in range(d)) - dRds * sigma[i, j]
            if not tune:  # fixed centres and widths: no Taylor terms
                psi = Rj
            dW[i, j] = -g1[i] * (psi * r[i] + kW * abs(r[i]) * W[i, j])
            if tune:
                for k in range(d):
                    dc[i, j, k] = -g2[i] * (W[i, j] * r[i] * dRdc[k]
                                            + kc * abs(r[i]) * (c[i, j, k] - c0[i, j, k]))
                ds[i, j] = -g3[i] * (W[i, j] * r[i] * dRds + ks * abs(r[i]) * (sigma[i, j]
                                                                                 - s0[i, j]))
        if W.shape[1] > L:  # bias unit: Psi = 1
            dW[i, L] = -g1[i] * (r[i] + kW * abs(r[i]) * W[i, L])
    return dW, dc, ds


GRADIENT = dict(law="gradient", leakage_weights=0.02, leakage_centres=0.3, leakage_sigmas=0.1)


@pytest.mark.parametrize("tune", [True, False], ids=["full", "weights_only"])
@pytest.mark.parametrize("bias", [False, True], ids=["gaussians", "with_bias"])
@pytest.mark.parametrize("r", R_GRID)
def test_gradient_law_term_by_term(tune, bias, r, rng):
    config = make_config(bias_unit=bias, **GRADIENT)
    bank = RbfnBank(config, NA, tune_centres_and_sigmas=tune)
    context = bank.CreateDefaultContext()
    W0, c0, s0 = bank.unpack(bank.initial_state())
    W, c, sigma = random_state(bank, rng)
    if bias:
        W = np.concatenate([W, rng.uniform(-1, 1, size=(NA, 1))], axis=1)
    context.SetContinuousState(bank.pack(W, c, sigma))
    e, edot = [0.2, -0.6], [-0.9, 0.45]
    fix_inputs(bank, context, e, edot, r)
    dW, dc, ds = bank.unpack(bank.EvalTimeDerivatives(context).CopyToVector())
    x = np.stack([e, edot], axis=-1)
    want = hand_gradient_laws(W, c, sigma, c0, s0, x, np.asarray(r), config, tune)
    # O(1) terms (|dR| <= ~1/sigma <= 5) times rates <= 0.05, summed in another order.
    for got, expected in zip((dW, dc, ds), want, strict=True):
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-14)
    if not tune:
        assert np.all(dc == 0.0) and np.all(ds == 0.0)
    # The Taylor correction is present when c and sigma adapt (Psi differs from R), and
    # absent when they are fixed (then the weight law is eq 30's with leakage kappa_W).
    R = activations(x, c, sigma)
    g1 = np.asarray(config.learning_rate_weights)[:, None]
    paper_like = -g1 * (R * np.asarray(r)[:, None]
                        + 0.02 * np.abs(r)[:, None] * W[:, : bank.num_units])
    if np.any(np.asarray(r) != 0):
        difference = np.abs(dW[:, : bank.num_units] - paper_like).max()
        assert difference > 1e-4 if tune else difference < 1e-15


def test_centre_and_width_laws_move_y_against_r(rng):
    # Without leakage, at a fixed input the centre and width updates change the output by
    # sum_j w_j (dR_j/dc_j . c_dot_j + dR_j/ds_j s_dot_j) = -r sum_j w_j^2 (G_c |dR_j/dc_j|^2
    # + G_s (dR_j/ds_j)^2): a gradient step on -r y, so its sign is that of -r (a sign
    # mistake in either law flips it).
    config = make_config(law="gradient")
    bank = RbfnBank(config, NA)
    context = bank.CreateDefaultContext()
    W, c, sigma = random_state(bank, rng)
    context.SetContinuousState(bank.pack(W, c, sigma))
    e, edot, r = [0.1, -0.3], [0.2, 0.1], [0.5, -0.5]
    fix_inputs(bank, context, e, edot, r)
    dW, dc, ds = bank.unpack(bank.EvalTimeDerivatives(context).CopyToVector())
    x = np.stack([e, edot], axis=-1)
    R, dR_dc, dR_ds = activation_gradients(x, c, sigma)
    ydot_params = np.sum(W[..., None] * dR_dc * dc, axis=(-1, -2)) + np.sum(W * dR_ds * ds, -1)
    # centre and width updates move y against r (a gradient step on -r y)
    assert np.all(ydot_params * np.asarray(r) < 0)


# --- projection ---------------------------------------------------------------------------------

BOUNDS = dict(sigma_min=0.1, sigma_max=0.5, centre_bound=1.2, weight_bound=3.0,
              projection_layer=0.1, initial_sigma=0.141)


@pytest.mark.parametrize("law", LAWS)
def test_projection_never_points_out_of_the_bounds(law, rng):
    # Adversarial evaluations: states on, inside and beyond every bound; large inputs and r
    # of both signs; large rates. On or past a bound the update never points outward.
    extra = GRADIENT if law == "gradient" else {}
    config = make_config(learning_rate_weights=[50.0, 50.0], learning_rate_centres=[50.0, 50.0],
                         learning_rate_sigmas=[50.0, 50.0], **BOUNDS, **{**extra, "law": law})
    bank = RbfnBank(config, NA)
    context = bank.CreateDefaultContext()
    hits = 0
    for _ in range(200):
        sigma = rng.choice([0.1, 0.5, 0.05, 0.7, 0.3], size=(NA, L))
        c = rng.choice([-1.2, 1.2, -1.5, 1.5, 0.0, 1.15], size=(NA, L, 2))
        W = rng.normal(size=(NA, L))
        W *= rng.choice([3.0, 4.0, 2.95, 1.0], size=(NA, 1)) / np.linalg.norm(W, axis=1)[:, None]
        context.SetContinuousState(bank.pack(W, c, sigma))
        fix_inputs(bank, context, rng.uniform(-2, 2, NA), rng.uniform(-2, 2, NA),
                   rng.choice([-5.0, 5.0], NA))
        dW, dc, ds = bank.unpack(bank.EvalTimeDerivatives(context).CopyToVector())
        assert np.all(ds[sigma >= 0.5] <= 0) and np.all(ds[sigma <= 0.1] >= 0)
        assert np.all((np.sign(c) * dc)[np.abs(c) >= 1.2] <= 0)
        radial = np.sum(W * dW, axis=1)
        on = np.linalg.norm(W, axis=1) >= 3.0 - 1e-12
        assert np.all(radial[on] <= 1e-12 * np.abs(dW[on]).sum())  # zero to rounding
        hits += int(on.sum()) + int(np.count_nonzero(sigma >= 0.5))
    assert hits > 100  # the bounds were reached


def test_projection_is_continuous_and_inactive_inside():
    theta = np.array([0.0, 0.85, 0.9, 0.95, 1.0, 1.1])
    d = np.ones_like(theta)
    # bound 1, layer 0.1: untouched below 0.9, 1 - s^2 (3 - 2 s) in the layer, 0 on and past
    np.testing.assert_allclose(project_box(theta, d, -1.0, 1.0, 0.1),
                               [1.0, 1.0, 1.0, 0.5, 0.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(project_box(theta, -d, -1.0, 1.0, 0.1), -d)  # inward: free
    W = np.array([[3.0, 0.0], [0.0, 1.0]])
    dW = np.array([[1.0, 2.0], [1.0, 1.0]])
    np.testing.assert_allclose(project_ball(W, dW, 3.0, 0.3), [[0.0, 2.0], [1.0, 1.0]],
                               atol=1e-15)


def test_projection_holds_under_adversarial_simulation():
    # Constant large r and inputs drive the parameters outward for 2 s (rates 5, |r| = 2: the
    # widths would cross 0 within ~0.1 s unprojected); the error-controlled integrator keeps
    # the bounds to its accuracy (the update vanishes on the bound, so the parameters approach
    # it; 1e-6 relative allows for the step error).
    rates = [5.0, 5.0]
    config = make_config(learning_rate_weights=rates, learning_rate_centres=rates,
                         learning_rate_sigmas=rates, **BOUNDS, **GRADIENT)
    bank = RbfnBank(config, NA)
    reached = []
    for r in ([2.0, -2.0], [-2.0, 2.0]):
        context = bank.CreateDefaultContext()
        fix_inputs(bank, context, [0.9, -0.8], [-1.0, 0.7], r)
        simulator = Simulator(bank, context)
        ApplySimulatorConfig(SimulatorConfig(accuracy=1e-6, max_step_size=1e-3), simulator)
        simulator.AdvanceTo(2.0)
        W, c, sigma = bank.unpack(context.get_continuous_state_vector().CopyToVector())
        assert np.linalg.norm(W, axis=1).max() <= 3.0 * (1 + 1e-6)
        assert np.abs(c).max() <= 1.2 * (1 + 1e-6)
        assert sigma.min() >= 0.1 * (1 - 1e-6) and sigma.max() <= 0.5 * (1 + 1e-6)
        reached.append([np.linalg.norm(W, axis=1).max() / 3.0, np.abs(c).max() / 1.2,
                        0.1 / sigma.min(), sigma.max() / 0.5])
    # the weight norm and the lower width bound were pressed (else the check would be vacuous;
    # the centres and the upper width stop short as their activations fade; the evaluation
    # test above covers those bounds)
    pressed = np.max(reached, axis=0)
    assert pressed[0] > 0.99 and pressed[2] > 0.95, pressed


# --- configuration: new fields -----------------------------------------------------------------


@pytest.mark.parametrize(
    "changes, match",
    [
        (dict(law="lyapunov"), "law = 'lyapunov'"),
        (dict(inputs=[RbfnInput("e", 1.0), RbfnInput("qdd", 1.0)]), r"inputs\[1\].signal = 'qdd'"),
        (dict(inputs=[RbfnInput("e", 0.0), RbfnInput("edot", 1.0)]), r"inputs\[0\].scale = 0.0"),
        (dict(inputs=[RbfnInput("e", 1.0), RbfnInput("edot", -2.0)]), r"inputs\[1\].scale"),
        (dict(inputs=[]), "inputs"),
        (dict(sigma_min=0.2, sigma_max=0.2, initial_sigma=0.2), "sigma_max = 0.2"),
        (dict(sigma_min=0.3, sigma_max=0.2), "sigma_max"),
        (dict(sigma_min=-0.1), "sigma_min"),
        (dict(sigma_min=0.2), "initial_sigma"),
        (dict(inputs=[RbfnInput("e", 1.0)] * 4), "5 x 5 x 5 x 5 = 625 units per joint.*400"),
        (dict(num_units=401, initial_centres=[[0.0, 0.0]] * 401), "num_units = 401 exceeds"),
        (dict(learning_rate_centres=[-0.01, 0.0]), "learning_rate_centres"),
        (dict(leakage_weights=0.1), "leakage_weights = 0.1: used by law 'gradient' only"),
        (dict(law="gradient", leakage_sigmas=-1.0), "leakage_sigmas = -1.0"),
        (dict(centre_bound=0.5), "centre_bound = 0.5"),
        (dict(weight_bound=0.4), "weight_bound = 0.4"),
        (dict(projection_layer=1.0), "projection_layer"),
        (dict(robust_gain=-1.0), "robust_gain"),
        (dict(robust_width=0.0), "robust_width"),
        (dict(inputs=[RbfnInput("e", 1.0)]), "lattice of 5 = 5 centres but num_units = 25"),
    ],
)
def test_bad_new_config_is_a_one_line_error_naming_the_field(changes, match):
    config = make_config(**changes)
    with pytest.raises(ValueError, match=match) as error:
        RbfnBank(config, NA)
    assert "\n" not in str(error.value)


def test_scenario_rejects_centre_rates_with_weights_only():
    s = load_scenario("circle_weights")
    s.controller.rbfn.learning_rate_sigmas = [0.0, 1e-3]
    with pytest.raises(ValueError, match=r"controller.rbfn.learning_rate_sigmas = \[0.0, 0.001\] "
                       r"but controller.kind = 'rbfn_weights'.*set it to 0 or kind to 'rbfn_full'"):
        validate_scenario(s)
    s.controller.kind = "rbfn_full"
    validate_scenario(s)  # the same settings are consistent when the centres adapt
    s.controller.rbfn.law = "newton"
    with pytest.raises(ValueError, match="controller.rbfn: RbfnConfig law = 'newton'"):
        validate_scenario(s)


def test_diagram_connects_every_signal():
    # A bank on all seven signals (one unit): each of its input ports carries the signal of
    # its name, read from the block that computes it, at a time off the start.
    s = load_scenario("circle_full")
    s.controller.rbfn = RbfnConfig(
        num_units=1, centre_grid=[0.0], inputs=[RbfnInput(n, 1.0) for n in SIGNALS]
    )
    handles = build_diagram(s)
    context = handles.diagram.CreateDefaultContext()
    handles.set_initial_state(context)
    context.SetTime(0.37)
    system = handles.systems
    bank = system["rbfn_bank"]
    where = {"e": ("reference", "e"), "edot": ("reference", "edot"), "r": ("reference", "r"),
             "q_d": ("trajectory", "q_d"), "v_d": ("trajectory", "v_d"),
             "a_d": ("trajectory", "vdot_d"), "q": ("measured_position", 0),
             "v": ("measured_velocity", 0)}  # the controller's inputs
    bank_context = bank.GetMyContextFromRoot(context)
    for name, (block, port) in where.items():
        b = system[block]
        out = b.get_output_port(port) if isinstance(port, int) else b.GetOutputPort(port)
        want = out.Eval(b.GetMyContextFromRoot(context))
        np.testing.assert_array_equal(bank.GetInputPort(name).Eval(bank_context), want)
    values = [bank.GetInputPort(n).Eval(bank_context) for n in SIGNALS]
    assert len({tuple(np.round(v, 12)) for v in values}) == len(SIGNALS)  # all different


# --- closed loop: a constant disturbance is compensated ----------------------------------------


class ToyJoints(LeafSystem):
    """Na unit joints ``m vdot = tau - d`` under ``tau = m vdot_ref + y - K r`` (eq 16 with the
    exact model), tracking ``q_d = A sin(w t)``; outputs e, edot, r, v_d, a_d of the loop."""

    def __init__(self, m, d, K, Lambda, A, w):
        super().__init__()
        self.m, self.d, self.K, self.Lambda, self.A, self.w = m, np.asarray(d), K, Lambda, A, w
        na = self.d.size
        self.y = self.DeclareVectorInputPort("y", na)
        self.DeclareContinuousState(2 * na)  # q, v
        self.na = na
        for name in ("e", "edot", "r", "v_d", "a_d"):
            self.DeclareVectorOutputPort(
                name, na, lambda context, out, name=name: out.SetFromVector(
                    self.signals(context)[name]),
                prerequisites_of_calc={self.time_ticket(), self.xc_ticket()},
            )

    def signals(self, context):
        t = context.get_time()
        x = context.get_continuous_state_vector().CopyToVector()
        q, v = x[: self.na], x[self.na :]
        q_d = self.A * np.sin(self.w * t) * np.ones(self.na)
        v_d = self.A * self.w * np.cos(self.w * t) * np.ones(self.na)
        a_d = -self.A * self.w**2 * np.sin(self.w * t) * np.ones(self.na)
        e, edot = q - q_d, v - v_d
        return {"q": q, "v": v, "e": e, "edot": edot, "r": edot + self.Lambda * e,
                "v_d": v_d, "a_d": a_d}

    def DoCalcTimeDerivatives(self, context, derivatives):
        s = self.signals(context)
        vdot_ref = s["a_d"] - self.Lambda * s["edot"]
        tau = self.m * vdot_ref + self.y.Eval(context) - self.K * s["r"]
        derivatives.get_mutable_vector().SetFromVector(
            np.concatenate([s["v"], (tau - self.d) / self.m]))


DISTURBANCE = [1.0, -0.5]  # N m, resisting: the networks must supply +d


def toy_loop(config, tune, duration_s=5.0):
    """(t, e, y) of the toy loop with ``config``'s bank, from rest at q = 0."""
    builder = DiagramBuilder()
    joints = builder.AddSystem(ToyJoints(m=0.2, d=DISTURBANCE, K=15.0, Lambda=6.0, A=0.3, w=2.0))
    bank = builder.AddSystem(RbfnBank(config, NA, tune_centres_and_sigmas=tune))
    for k in range(bank.num_input_ports()):
        name = bank.get_input_port(k).get_name()
        builder.Connect(joints.GetOutputPort(name), bank.get_input_port(k))
    builder.Connect(bank.GetOutputPort("y"), joints.GetInputPort("y"))
    log_e = LogVectorOutput(joints.GetOutputPort("e"), builder, publish_period=0.01)
    log_y = LogVectorOutput(bank.GetOutputPort("y"), builder, publish_period=0.01)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(accuracy=1e-5, max_step_size=0.01), simulator)
    simulator.AdvanceTo(duration_s)
    ctx = simulator.get_context()
    ye = log_e.FindLog(ctx)
    return ye.sample_times(), ye.data().T, log_y.FindLog(ctx).data().T


TOY = dict(law="gradient", inputs=[RbfnInput("e", 0.05), RbfnInput("edot", 0.3)],
           learning_rate_weights=[30.0, 30.0], learning_rate_centres=[1.0, 1.0],
           learning_rate_sigmas=[1.0, 1.0], leakage_weights=0.01, leakage_centres=0.1,
           leakage_sigmas=0.1, initial_sigma=0.7, centre_grid=[-1.0, 0.0, 1.0], num_units=9,
           initial_weight=0.0, bias_unit=True, sigma_min=0.2, sigma_max=2.0, weight_bound=20.0)


@pytest.fixture(scope="module")
def frozen_toy_loop():
    zero = [0.0, 0.0]
    frozen = RbfnConfig(**{**TOY, "learning_rate_weights": zero, "learning_rate_centres": zero,
                           "learning_rate_sigmas": zero})
    return toy_loop(frozen, True)


@pytest.mark.parametrize("tune", [True, False], ids=["full", "weights_only"])
def test_gradient_law_compensates_a_constant_disturbance(tune, frozen_toy_loop):
    t, e, y = toy_loop(RbfnConfig(**TOY), tune)
    _, e0, y0 = frozen_toy_loop
    late = t >= 4.0
    # Frozen networks (y = 0): the PD term alone leaves e = -d / (K Lambda) = -11 / +5.6 mrad.
    np.testing.assert_allclose(y0, 0.0, atol=1e-15)
    np.testing.assert_allclose(e0[late].mean(axis=0), -np.asarray(DISTURBANCE) / 90.0,
                               rtol=0.05)
    # Adapting: the slow closed-loop pole of the weight integrator is ~G_W / K = 2 1/s, so by
    # t = 4 s the offset is e^-8 of its start: y supplies d to 2 % (the residual is the
    # sinusoid's share of r and the leakage), and the error is 10x lower than frozen.
    np.testing.assert_allclose(y[late].mean(axis=0), DISTURBANCE, rtol=0.02)
    rms = np.sqrt(np.mean(e[late] ** 2, axis=0))
    rms0 = np.sqrt(np.mean(e0[late] ** 2, axis=0))
    assert np.all(rms < rms0 / 10), (rms, rms0)


@pytest.mark.parametrize("name", ["linear_rbfn_tuned", "circle_rbfn_tuned"])
def test_tuned_scenarios_build_with_their_inputs(name):
    s = load_scenario(name)
    assert s.controller.kind == "rbfn_weights" and s.controller.rbfn.law == "gradient"
    bank = build_diagram(s).systems["rbfn_bank"]
    names = [bank.get_input_port(k).get_name() for k in range(bank.num_input_ports())]
    assert names == ["v_d", "a_d", "r"] and not bank.tunes_centres_and_sigmas


# --- the hot paths against the reference formulas ----------------------------------------------


def reference_bank(config, tune, state, signals, r, *, continuous=True):
    """y and the derivatives (W, c, sigma) of the bank as first written, on (Na, L, d) arrays
    with the module's functions: the reference for the bank's flat, fused hot paths.
    ``continuous``: the state put onto the bounds first (a sampled bank takes it as it is)."""
    na = len(r)
    L, d, bias = config.num_units, config.input_dim, config.bias_unit
    W, c, sigma = (a.copy() for a in unpack(state, na, L, d, bias))
    # continuous mode: evaluated at the state put onto the bounds (tests/test_rbfn_width_bound)
    if continuous and math.isfinite(config.weight_bound):
        norms = np.linalg.norm(W, axis=1)
        W *= np.minimum(1.0, config.weight_bound / norms)[:, None]
    if continuous:
        c = np.clip(c, -config.centre_bound, config.centre_bound)
        sigma = np.clip(sigma, config.sigma_min if config.sigma_min > 0 else -np.inf,
                        config.sigma_max)
    c0 = np.broadcast_to(config.initial_centres_array(), c.shape)
    s0 = np.full(sigma.shape, config.initial_sigma)
    x = network_inputs(config, signals)  # (Na, d)
    g1, g2, g3 = (np.asarray(getattr(config, f"learning_rate_{n}"), dtype=float)
                  for n in ("weights", "centres", "sigmas"))
    r = np.asarray(r, dtype=float)
    abs_r = np.abs(r)

    def with_bias(a):
        return np.concatenate([a, np.ones((na, 1))], axis=1) if bias else a

    R = with_bias(np.exp(np.sum((x[:, None, :] - c) ** 2, axis=-1) / (sigma * sigma * -2.0)))
    y = np.sum(W * R, axis=1)
    if config.robust_gain > 0:
        y = y - config.robust_gain * np.clip(r / config.robust_width, -1.0, 1.0)
    if config.law == "paper":  # eq (30)-(32)
        dW = (-g1 * abs_r)[:, None] * W - R * (g1 * r)[:, None]
        dc = (-g2 * abs_r)[:, None, None] * c if tune else np.zeros_like(c)
        ds = (-g3 * abs_r)[:, None] * sigma if tune else np.zeros_like(sigma)
    else:
        _, dR_dc, dR_ds = activation_gradients(x, c, sigma)
        psi = with_bias(taylor_regressor(x, c, sigma) if tune else activations(x, c, sigma))
        dW = -g1[:, None] * (psi * r[:, None] + config.leakage_weights * abs_r[:, None] * W)
        wr = W[:, :L] * r[:, None]
        dc = -g2[:, None, None] * (wr[..., None] * dR_dc + config.leakage_centres
                                   * abs_r[:, None, None] * (c - c0))
        ds = -g3[:, None] * (wr * dR_ds + config.leakage_sigmas * abs_r[:, None] * (sigma - s0))
        if not tune:
            dc, ds = np.zeros_like(c), np.zeros_like(sigma)
    layer = config.projection_layer
    if math.isfinite(config.weight_bound):
        dW = project_ball(W, dW, config.weight_bound, layer * config.weight_bound)
    if tune and math.isfinite(config.centre_bound):
        b = config.centre_bound
        dc = project_box(c, dc, -b, b, layer * b)
    if tune and (math.isfinite(config.sigma_max) or config.sigma_min > 0):
        lo = config.sigma_min if config.sigma_min > 0 else -math.inf
        span = (config.sigma_max - config.sigma_min if math.isfinite(config.sigma_max)
                else config.sigma_min)
        ds = project_box(sigma, ds, lo, config.sigma_max, layer * span)
    return y, np.concatenate([dW.ravel(), dc.ravel(), ds.ravel()])


HOT_INPUTS = {  # (inputs, grid): d = 1, the paper's 2, and 3 sharing a port, with scales
    "d1": ([RbfnInput(signal="v_d", scale=2.0)], [-1.0, -0.5, 0.0, 0.5, 1.0]),
    "paper": (None, PAPER_GRID),
    "d3": ([RbfnInput(signal="e", scale=0.5), RbfnInput(signal="q"),
            RbfnInput(signal="e", scale=1.5)], [-1.0, 0.0, 1.0]),
}
HOT_BOUNDS = {
    "none": {},
    "all": BOUNDS,
    "lower": dict(sigma_min=0.1, centre_bound=1.2, initial_sigma=0.141),
    "upper": dict(sigma_max=0.5, weight_bound=3.0, initial_sigma=0.141),
}


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("tune", [True, False], ids=["full", "weights_only"])
@pytest.mark.parametrize("bias", [False, True], ids=["gaussians", "with_bias"])
@pytest.mark.parametrize("inputs", list(HOT_INPUTS))
@pytest.mark.parametrize("bounds", list(HOT_BOUNDS))
def test_hot_paths_match_the_reference(law, tune, bias, inputs, bounds, rng):
    # Random states on, inside and beyond the bounds (and in their boundary layers), random
    # inputs and r, evaluated again and again on one context: y and the derivatives equal the
    # reference to round-off, and follow every change of the state and inputs.
    entries, grid = HOT_INPUTS[inputs]
    na = 3 if inputs == "d3" else NA
    units = len(grid) ** (len(entries) if entries else 2)
    extra = dict(GRADIENT) if law == "gradient" else {"law": law}
    rates = dict(learning_rate_weights=list(rng.uniform(0.5, 5.0, na)),
                 learning_rate_centres=list(rng.uniform(0.5, 5.0, na)),
                 learning_rate_sigmas=list(rng.uniform(0.5, 5.0, na)))
    config = RbfnConfig(num_units=units, centre_grid=grid, bias_unit=bias, robust_gain=0.3,
                        **({"inputs": entries} if entries else {}), **rates, **extra,
                        **HOT_BOUNDS[bounds])
    bank = RbfnBank(config, na, tune_centres_and_sigmas=tune)
    context = bank.CreateDefaultContext()
    M, d = config.num_weights, config.input_dim
    ports = config.signals()
    for _ in range(20):
        W = rng.normal(size=(na, M))  # rows inside, in the layer of and on the ball of 3
        W *= rng.choice([1.0, 2.8, 2.95, 3.0, 3.1], size=(na, 1)) / np.linalg.norm(W, axis=1)[
            :, None]
        c = rng.choice([-1.5, -1.2, -1.15, -0.3, 0.0, 0.7, 1.1, 1.2, 1.3], size=(na, units, d))
        c += rng.uniform(-0.02, 0.02, size=c.shape)
        sigma = rng.choice([0.05, 0.1, 0.12, 0.3, 0.45, 0.5, 0.7], size=(na, units))
        state = bank.pack(W, c, sigma)
        context.SetContinuousState(state)
        signals = {name: rng.uniform(-2.0, 2.0, na) for name in ports}
        r = rng.choice([-3.0, -0.2, 0.0, 0.004, 1.5], size=na)
        for name in ports:
            bank.GetInputPort(name).FixValue(context, signals[name])
        bank.GetInputPort("r").FixValue(context, r)
        y = bank.GetOutputPort("y").Eval(context).copy()
        derivatives = bank.EvalTimeDerivatives(context).CopyToVector()
        want_y, want_derivatives = reference_bank(config, tune, state, signals, r)
        np.testing.assert_allclose(y, want_y, rtol=1e-14, atol=1e-14)
        scale = np.abs(want_derivatives).max()
        np.testing.assert_allclose(derivatives, want_derivatives, rtol=1e-14, atol=1e-14 * scale)


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("tune", [True, False], ids=["full", "weights_only"])
@pytest.mark.parametrize("bias", [False, True], ids=["gaussians", "with_bias"])
def test_sampled_output_and_update_match_the_reference(law, tune, bias, rng):
    # Sampled at T: y and the periodic update x + T f(x, inputs) against the reference (y and
    # the derivatives f), on one context whose state alone, then inputs alone, change from one
    # evaluation to the next. The output and the update share one evaluation of the networks
    # (a cache entry), so each change must reach both. 1e-14 relative: the reference's
    # (Na, L, d) arithmetic against the flat hot path, as in the continuous test above; T f is
    # ~1e-3 of x, so x + T f carries x's round-off (the scale of the state).
    T = 1e-3
    extra = dict(GRADIENT) if law == "gradient" else {"law": law}
    config = RbfnConfig(num_units=L, centre_grid=PAPER_GRID, bias_unit=bias, robust_gain=0.3,
                        learning_rate_weights=[2.0, 0.5], learning_rate_centres=[1.0, 3.0],
                        learning_rate_sigmas=[0.5, 2.0], **extra, **BOUNDS)
    bank = RbfnBank(config, NA, tune_centres_and_sigmas=tune, sample_period_s=T)
    context = bank.CreateDefaultContext()
    M, d = config.num_weights, config.input_dim
    for k in range(8):
        if k % 2 == 0:  # a new state (after the first: the same inputs)
            W = rng.uniform(-1.0, 1.0, size=(NA, M))
            c = rng.uniform(-1.25, 1.25, size=(NA, L, d))
            sigma = rng.uniform(0.08, 0.55, size=(NA, L))
            state = bank.pack(W, c, sigma)
            context.SetDiscreteState(state)
        if k % 2 == 1 or k == 0:  # new inputs (after the first: the same state)
            signals = {name: rng.uniform(-1.0, 1.0, NA) for name in config.signals()}
            r = rng.uniform(-2.0, 2.0, NA)
            for name in config.signals():
                bank.GetInputPort(name).FixValue(context, signals[name])
            bank.GetInputPort("r").FixValue(context, r)
        y = bank.GetOutputPort("y").Eval(context).copy()
        updated = bank.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).CopyToVector()
        want_y, want_rate = reference_bank(config, tune, state, signals, r, continuous=False)
        np.testing.assert_allclose(y, want_y, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(updated, onto_bounds(bank, state + T * want_rate), rtol=0,
                                   atol=1e-14 * np.abs(state).max())
        assert not np.array_equal(updated, state)  # the update moved the state


def onto_bounds(bank, x):
    """The projection's set (BOUNDS) enforced on a state: W radially onto its ball, c and sigma
    clipped to their box; the reference of the sampled update's last step."""
    W, c, sigma = bank.unpack(x)
    w_max, c_max = BOUNDS["weight_bound"], BOUNDS["centre_bound"]
    norms = np.linalg.norm(W, axis=1)
    W = np.where((norms > w_max)[:, None], W * (w_max / norms)[:, None], W)
    return bank.pack(W, np.clip(c, -c_max, c_max),
                     np.clip(sigma, BOUNDS["sigma_min"], BOUNDS["sigma_max"]))


@pytest.mark.parametrize("law", LAWS)
def test_a_sampled_step_past_a_bound_stops_on_it(law):
    # Rates so large that one Euler step of the (smoothly projected) law carries the widths
    # from inside their box through sigma_min = 0.1 to below zero, the centres past 1.2 and the
    # weights past their ball: the sampled update puts each on the bound it crossed, and
    # leaves what stayed inside as x + T f. Without it the widths go negative (the error of
    # the full network sampled at 1 kHz under the hardware profile).
    T = 1e-3
    extra = dict(GRADIENT) if law == "gradient" else {"law": law}
    big = [1e5, 1e5]
    config = RbfnConfig(num_units=L, centre_grid=PAPER_GRID, learning_rate_weights=big,
                        learning_rate_centres=big, learning_rate_sigmas=big, **extra, **BOUNDS)
    bank = RbfnBank(config, NA, tune_centres_and_sigmas=True, sample_period_s=T)
    context = bank.CreateDefaultContext()
    for name in config.signals():
        bank.GetInputPort(name).FixValue(context, [0.3, -0.2])
    bank.GetInputPort("r").FixValue(context, [2.0, -2.0])
    state = context.get_discrete_state_vector().CopyToVector()
    signals = {name: np.array([0.3, -0.2]) for name in config.signals()}
    euler = state + T * reference_bank(config, True, state, signals, np.array([2.0, -2.0]))[1]
    We, ce, se = bank.unpack(euler)
    # the plain Euler step crosses the bounds (else the test would prove nothing) ...
    assert se.min() < 0 and np.abs(ce).max() > 1.2 and np.linalg.norm(We, axis=1).max() > 3.0
    updated = bank.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).CopyToVector()
    W, c, sigma = bank.unpack(updated)
    assert sigma.min() >= 0.1 and sigma.max() <= 0.5
    assert np.abs(c).max() <= 1.2 and np.linalg.norm(W, axis=1).max() <= 3.0 * (1 + 1e-15)
    # ... and where it did not cross, the update is the Euler step
    np.testing.assert_allclose(updated, onto_bounds(bank, euler), rtol=0,
                               atol=1e-14 * np.abs(euler).max())


# --- the compiled law and activations ----------------------------------------------------------
@pytest.mark.parametrize(("law", "tune", "bias", "bounds"), [
    ("paper", True, False, {}),  # the paper's laws (30)-(32), fully tuned
    ("paper", False, False, {}),  # weights only
    ("gradient", True, True, {}),  # the Lyapunov laws with a bias unit
    ("gradient", True, False, {"sigma_min": 0.3, "sigma_max": 0.9, "initial_sigma": 0.5,
                               "centre_bound": 1.05,
                               "weight_bound": 3.0}),  # every projection, states in its layers
    ("gradient", False, True, {"weight_bound": 3.0}),
])
def test_the_compiled_law_is_the_numpy_law(law, tune, bias, bounds, rng):
    """RbfnBank's law and activations (one compiled call each) against the NumPy forms of the
    same arithmetic (_law_numpy, and the module's activations / output), at random states
    with some parameters in the projection's layers and beyond its bounds: round-off (1e-13
    of each rate's scale: a handful of ulps through the few sums)."""
    config = make_config(law=law, bias_unit=bias, **bounds)
    bank = RbfnBank(config, NA, tune_centres_and_sigmas=tune)
    context = bank.CreateDefaultContext()
    for _ in range(4):
        W, c, sigma = random_state(bank, rng)
        if bias:
            W = np.concatenate([W, rng.uniform(-1, 1, (NA, 1))], axis=1)
        W *= 1.6  # some weights' norms in (and past) the ball's layer
        context.SetContinuousState(bank.pack(W, c, sigma))
        e, edot, r = rng.uniform(-1, 1, (3, NA))
        fix_inputs(bank, context, e, edot, r)
        terms = bank._terms(context)
        want = bank._law_numpy(terms, r)
        np.testing.assert_allclose(bank._law(terms, r), want, rtol=0,
                                   atol=1e-13 * np.abs(want).max())
        # the output of the state as the block evaluates it (continuous mode: put onto the
        # projection's bounds first, RbfnBank._onto_bounds)
        W, c, sigma = bank.unpack(terms[0])
        x_in = np.stack([e, edot], axis=-1)
        R = activations(x_in, c, sigma)
        y = output(W[:, : bank.num_units], R) + (W[:, -1] if bias else 0.0)
        np.testing.assert_allclose(bank.get_output_port(0).Eval(context), y, rtol=1e-13)
