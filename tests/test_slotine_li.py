"""SlotineLiController: ports, model torque, adaptation law, projection, configuration."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_rbfn.systems.sliding_reference import SlidingReference
from drake_rbfn.systems.slotine_li import SlotineLiConfig, SlotineLiController, project

INPUTS = ("q", "v", "v_ref", "vdot_ref", "r")


@pytest.fixture(scope="module")
def controller(nominal):
    return SlotineLiController(SlotineLiConfig(), nominal)


def _fix_inputs(system, context, values):
    for name in INPUTS:
        system.GetInputPort(name).FixValue(context, values[name])


def _inputs(state, rng):
    return {
        "q": state.q,
        "v": state.v,
        "v_ref": rng.uniform(-3.0, 3.0, size=2),
        "vdot_ref": rng.uniform(-20.0, 20.0, size=2),
        "r": rng.uniform(-1.0, 1.0, size=2),
    }


# --------------------------------------------------------------------- ports and sizes
def test_ports_and_sizes(controller):
    p = controller.regressor.num_parameters
    assert p == 10  # the five-bar's lumped parameters (horizontal, no optional columns)
    assert [controller.get_input_port(k).get_name() for k in range(5)] == list(INPUTS)
    for name in INPUTS:
        assert controller.GetInputPort(name).size() == 2
    assert controller.GetOutputPort("tau").size() == 2
    assert controller.GetOutputPort("parameters").size() == p
    context = controller.CreateDefaultContext()
    assert context.num_continuous_states() == p
    # theta_hat(0) = the nominal model's parameters, inside the box
    np.testing.assert_array_equal(
        context.get_continuous_state_vector().CopyToVector(), controller.theta_nominal
    )
    assert np.all(controller.lower < controller.theta_nominal)
    assert np.all(controller.theta_nominal < controller.upper)
    # tau does not depend on r (no algebraic loop through PdFeedback's input)
    assert not controller.HasDirectFeedthrough(
        controller.GetInputPort("r").get_index(), controller.GetOutputPort("tau").get_index()
    )


def test_optional_columns_size_the_state(nominal):
    config = SlotineLiConfig(friction_columns=True, bias_column=True)
    c = SlotineLiController(config, nominal)
    assert c.regressor.num_parameters == 10 + 3 * 2
    assert c.CreateDefaultContext().num_continuous_states() == 16
    # friction starts at 0 (its lower bound), bias at 0 (the box's centre)
    np.testing.assert_array_equal(c.theta_nominal[10:], 0.0)
    np.testing.assert_array_equal(c.lower[10:14], 0.0)


# --------------------------------------------------------------------- fixed inputs
def test_tau_at_nominal_parameters_is_the_nominal_model_torque(
    controller, nominal, workspace_states, rng
):
    context = controller.CreateDefaultContext()
    for s in workspace_states(20):
        values = _inputs(s, rng)
        _fix_inputs(controller, context, values)
        tau = controller.GetOutputPort("tau").Eval(context)
        want = nominal.dynamics.inverse_dynamics(s.q, s.v, values["vdot_ref"], values["v_ref"])
        # see test_regressor (IDENTITY_RTOL)
        np.testing.assert_allclose(tau, want, rtol=0, atol=1e-10 * np.abs(want).max())


def test_tau_is_linear_in_the_state(controller, workspace_states, rng):
    context = controller.CreateDefaultContext()
    (s,) = workspace_states(1)
    values = _inputs(s, rng)
    _fix_inputs(controller, context, values)
    theta = rng.uniform(0.5, 1.5, size=controller.regressor.num_parameters)
    context.SetContinuousState(theta)
    tau = controller.GetOutputPort("tau").Eval(context)
    # the block's own Y_a (its cache entry; a regressor call of the test's own would close the
    # loops from another start, equal only to Newton's tolerance)
    Y = controller._regressor(context)
    np.testing.assert_allclose(Y, controller.regressor(s.q, s.v, values["v_ref"],
                                                       values["vdot_ref"]), rtol=1e-10)
    np.testing.assert_allclose(tau, Y @ theta, rtol=1e-14, atol=0)


def test_derivatives_are_minus_gamma_y_transpose_r(controller, workspace_states, rng):
    context = controller.CreateDefaultContext()
    for s in workspace_states(20):
        values = _inputs(s, rng)
        _fix_inputs(controller, context, values)
        # inside the box, away from its boundary layer: the law unprojected
        derivatives = controller.EvalTimeDerivatives(context).CopyToVector()
        Y = controller._regressor(context)  # the block's own Y_a (see above)
        want = -controller.gamma * (Y.T @ values["r"])
        np.testing.assert_allclose(derivatives, want, rtol=1e-14, atol=1e-300)
        assert np.abs(want).max() > 0  # non-vacuous


def test_gamma_is_the_scalar_times_squared_half_widths(nominal):
    config = SlotineLiConfig(learning_rate_per_J=3.0)
    c = SlotineLiController(config, nominal)
    half = 0.5 * (c.upper - c.lower)
    np.testing.assert_allclose(c.gamma, 3.0 * half**2, rtol=1e-15)
    explicit = list(np.arange(1.0, 11.0))
    c2 = SlotineLiController(SlotineLiConfig(learning_rates=explicit), nominal)
    np.testing.assert_array_equal(c2.gamma, explicit)


def test_signals_from_sliding_reference(nominal, workspace_states, rng):
    """The controller fed by SlidingReference: tau = Y(v_d - L e, vdot_d - L edot) theta_hat,
    theta_hat_dot = -Gamma Y^T (edot + L e), written out from the convention."""
    Lambda = np.array([6.0, 4.0])
    builder = DiagramBuilder()
    reference = builder.AddSystem(SlidingReference(Lambda=Lambda))
    controller = builder.AddSystem(SlotineLiController(SlotineLiConfig(), nominal))
    (s,) = workspace_states(1)
    q_d = s.q + rng.uniform(-0.05, 0.05, size=2)
    v_d, vdot_d = rng.uniform(-2.0, 2.0, size=2), rng.uniform(-10.0, 10.0, size=2)
    for name, value in (("q", s.q), ("v", s.v), ("q_d", q_d), ("v_d", v_d), ("vdot_d", vdot_d)):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), reference.GetInputPort(name))
    q_src = builder.AddSystem(ConstantVectorSource(s.q))
    v_src = builder.AddSystem(ConstantVectorSource(s.v))
    builder.Connect(q_src.get_output_port(), controller.GetInputPort("q"))
    builder.Connect(v_src.get_output_port(), controller.GetInputPort("v"))
    for name in ("v_ref", "vdot_ref", "r"):
        builder.Connect(reference.GetOutputPort(name), controller.GetInputPort(name))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    e, edot = s.q - q_d, s.v - v_d
    v_r, vdot_r, r = v_d - Lambda * e, vdot_d - Lambda * edot, edot + Lambda * e
    Y = controller.regressor(s.q, s.v, v_r, vdot_r)
    sub = controller.GetMyContextFromRoot(context)
    # the same arithmetic in two orders: rounding only
    np.testing.assert_allclose(
        controller.GetOutputPort("tau").Eval(sub), Y @ controller.theta_nominal, rtol=1e-13
    )
    np.testing.assert_allclose(
        diagram.EvalTimeDerivatives(context).CopyToVector(),
        -controller.gamma * (Y.T @ r),
        rtol=1e-12,
    )


def test_the_compiled_law_is_the_projected_formula(controller):
    """The block's law (one compiled call) against its NumPy form, project(theta, -Gamma Y^T
    r), at random parameters inside, in the layers and beyond the bounds: the same terms,
    the sum Y^T r in another order (1e-14 of the rate's scale)."""
    rng = np.random.default_rng(5)
    lo, hi, layer = controller.lower, controller.upper, controller.layer
    p = lo.size
    for where in (0.5, 0.02, -0.02, 1.02):  # inside, in a lower layer, beyond each bound
        theta = lo + where * (hi - lo) + 0.01 * (hi - lo) * rng.normal(size=p)
        na = controller.get_input_port(0).size()
        Y, r = rng.normal(size=(na, p)), rng.normal(size=na)
        want = project(theta, -controller.gamma * (Y.T @ r), lo, hi, layer)
        np.testing.assert_allclose(controller.rate(theta, Y, r), want, rtol=0,
                                   atol=1e-14 * np.abs(want).max())


# --------------------------------------------------------------------- projection
def test_projection_blocks_outward_rates_at_the_bounds(controller):
    lo, hi, layer = controller.lower, controller.upper, controller.layer
    phi = np.linspace(-1.0, 1.0, lo.size) + 0.05  # mixed signs, none zero
    for theta in (lo, hi, lo - layer, hi + layer):
        rate = project(theta, phi, lo, hi, layer)
        outward = (phi > 0) & (theta >= hi) | (phi < 0) & (theta <= lo)
        np.testing.assert_array_equal(rate[outward], 0.0)
    # inward components and the interior pass unchanged
    np.testing.assert_array_equal(project(hi, -np.abs(phi), lo, hi, layer), -np.abs(phi))
    np.testing.assert_array_equal(project(0.5 * (lo + hi), phi, lo, hi, layer), phi)
    # half-way through the layer: smoothstep(1/2) = 1/2 (hi - layer / 2 is rounded: the
    # fraction (hi - theta) / layer is 1/2 to ~1e-15 for theta ~ 1e2 layer)
    np.testing.assert_allclose(
        project(hi - 0.5 * layer, np.abs(phi), lo, hi, layer), 0.5 * np.abs(phi), rtol=1e-12
    )


def test_projection_is_continuous_in_theta(controller):
    lo, hi, layer = controller.lower, controller.upper, controller.layer
    phi = np.ones(lo.size)
    thetas = hi[None, :] - np.linspace(-0.2, 1.5, 2001)[:, None] * layer[None, :]
    rates = np.array([project(t, phi, lo, hi, layer) for t in thetas])
    # smoothstep has slope <= 1.5 per layer: steps of 1.7/2000 layers change s by <= 1.3e-3
    assert np.abs(np.diff(rates, axis=0)).max() <= 1.5 * 1.7 / 2000 + 1e-15


def test_projection_holds_the_box_under_adversarial_inputs(nominal, workspace_states, rng):
    """A large constant r drives every parameter towards a bound for a long time."""
    c = SlotineLiController(SlotineLiConfig(learning_rate_per_J=1e3), nominal)
    (s,) = workspace_states(1)
    for r in ([5.0, -5.0], [-5.0, -5.0]):
        context = c.CreateDefaultContext()
        values = _inputs(s, rng)
        values["r"] = np.array(r)
        _fix_inputs(c, context, values)
        Y = c.regressor(s.q, s.v, values["v_ref"], values["vdot_ref"])
        simulator = Simulator(c, context)
        simulator.get_mutable_integrator().set_target_accuracy(1e-8)
        simulator.AdvanceTo(5.0)
        theta = context.get_continuous_state_vector().CopyToVector()
        # the parameters the law pushes (Y^T r != 0) reached their layer (non-vacuous) ...
        pushed = np.abs(Y.T @ values["r"]) > 1e-9
        assert pushed.sum() >= 4
        near = (theta >= c.upper - c.layer) | (theta <= c.lower + c.layer)
        assert np.all(near[pushed]), theta
        # ... and none left the box: smoothstep stops them at the bound with zero slope, so
        # they approach it only asymptotically (the integrator's error is ~1e-8 of a width)
        width = c.upper - c.lower
        assert np.all(theta <= c.upper + 1e-6 * width) and np.all(theta >= c.lower - 1e-6 * width)


def test_a_sampled_step_past_the_box_stops_on_it(nominal, workspace_states, rng):
    """Sampled at 1 kHz with a rate so large that one Euler step of the (smoothly projected)
    law jumps past the box: the update puts each parameter that crossed on its bound and
    leaves the others at theta + T rate."""
    T = 1e-3
    c = SlotineLiController(SlotineLiConfig(learning_rate_per_J=1e7), nominal,
                            sample_period_s=T)
    (s,) = workspace_states(1)
    context = c.CreateDefaultContext()
    values = _inputs(s, rng)
    values["r"] = np.array([5.0, -5.0])
    _fix_inputs(c, context, values)
    theta = context.get_discrete_state(0).CopyToVector()
    euler = theta + T * c.rate(theta, c.regressor(s.q, s.v, values["v_ref"], values["vdot_ref"]),
                               values["r"])
    crossed = (euler > c.upper) | (euler < c.lower)
    assert crossed.sum() >= 2  # the plain Euler step leaves the box (else this proves nothing)
    updated = c.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).CopyToVector()
    np.testing.assert_array_equal(updated, np.clip(euler, c.lower, c.upper))
    assert np.all(updated[~crossed] == euler[~crossed])


def test_mass_matrix_positive_definite_over_the_box(nominal, workspace_states):
    """Ma is linear in theta: positive definite at the box's corners means inside it too."""
    c = SlotineLiController(SlotineLiConfig(), nominal)
    p = c.regressor.num_parameters
    corners = np.array(list(itertools.product((0, 1), repeat=p)), dtype=float)
    thetas = c.lower + corners * (c.upper - c.lower)
    basis = np.eye(p)
    worst = np.inf
    for s in workspace_states(20):
        Ma_k = np.array([c.mass_matrix_at(s.q, b) for b in basis])  # p x 2 x 2
        np.testing.assert_allclose(
            np.tensordot(c.theta_nominal, Ma_k, axes=1),
            nominal.dynamics.mass_matrix(s.q), rtol=1e-12, atol=0,
        )
        Ma = np.tensordot(thetas, Ma_k, axes=1)
        Ma = 0.5 * (Ma + np.swapaxes(Ma, 1, 2))
        worst = min(worst, np.linalg.eigvalsh(Ma)[:, 0].min())
    print(f"smallest eigenvalue of Ma over the box corners: {worst:.3e} kg m^2")
    # measured 3.3e-3 kg m^2 (the nominal model's is ~1.4e-2); a 30 % box goes indefinite
    assert worst > 0


def test_true_parameters_inside_the_shrunk_box(controller, bar):
    """The Lyapunov argument with projection needs theta inside the box minus its layer."""
    theta = controller.regressor.theta_of(bar)
    assert np.all(theta >= controller.lower + controller.layer)
    assert np.all(theta <= controller.upper - controller.layer)
    assert np.abs(theta - controller.theta_nominal).max() > 1e-3  # the models differ


# --------------------------------------------------------------------- configuration
@pytest.mark.parametrize(
    "field, value",
    [
        ("learning_rate_per_J", -1.0),
        ("learning_rate_per_J", float("nan")),
        ("learning_rates", [1.0, -2.0]),
        ("projection_relative_width", 1.0),
        ("projection_relative_width", 0.0),
        ("projection_zero_half_width", 0.0),
        ("projection_boundary_layer", 1.5),
        ("coulomb_max_Nm", -0.1),
        ("viscous_max_Nms", 0.0),
        ("bias_max_Nm", float("inf")),
        ("friction_sign_width_rad_s", 0.0),
        ("regressor", "numeric"),
    ],
)
def test_bad_configuration_names_the_field(nominal, field, value):
    config = SlotineLiConfig(**{field: value})
    with pytest.raises(ValueError, match=f"SlotineLiConfig {field} = ") as info:
        SlotineLiController(config, nominal)
    assert "\n" not in str(info.value)


def test_per_body_regressor_gives_the_same_model_torque(controller, nominal, workspace_states,
                                                        rng):
    """regressor: per_body (8 base parameters on the five-bar) and the default symbolic
    regressor (10 lumped ones) give the same tau at theta_hat(0)."""
    per_body = SlotineLiController(SlotineLiConfig(regressor="per_body"), nominal)
    assert per_body.regressor.num_parameters == 8
    contexts = [c.CreateDefaultContext() for c in (controller, per_body)]
    for s in workspace_states(10):
        values = _inputs(s, rng)
        taus = []
        for c, context in zip((controller, per_body), contexts, strict=True):
            _fix_inputs(c, context, values)
            taus.append(c.GetOutputPort("tau").Eval(context))
        np.testing.assert_allclose(taus[1], taus[0], rtol=0, atol=1e-12 * np.abs(taus[0]).max())


def test_learning_rates_of_the_wrong_length(nominal):
    with pytest.raises(ValueError, match="learning_rates .* 10 values"):
        SlotineLiController(SlotineLiConfig(learning_rates=[1.0, 2.0]), nominal)


def test_yaml_loads_and_rejects_unknown_fields():
    config = yaml_load_typed(
        schema=SlotineLiConfig,
        data="learning_rate_per_J: 2.5\nfriction_columns: true\n",
        defaults=SlotineLiConfig(),
    )
    assert config.learning_rate_per_J == 2.5 and config.friction_columns
    with pytest.raises(RuntimeError, match="learning_rate_per_s"):
        yaml_load_typed(
            schema=SlotineLiConfig, data="learning_rate_per_s: 2.5\n", defaults=SlotineLiConfig()
        )


# --------------------------------------------------------------------- closed loop
def _exact_model_run(*, duration_s, log_period_s, learning_rate_per_J, accuracy):
    """Slotine-Li on the reduced plant: no friction, no disturbance, from rest on the circle."""
    import math

    from pydrake.systems.analysis import ApplySimulatorConfig

    from drake_rbfn.diagram import build_diagram
    from drake_rbfn.scenario import load_scenario

    s = load_scenario("circle_slotine_li")
    s.duration_s = duration_s
    s.metric_window_start_s = 0.0
    t = s.trajectory
    # p_d(0) at rest: a velocity error only (r(0) = -v_d(0), e(0) = 0)
    s.initial_point_m = [t.center_m[0] + t.radius_m * math.cos(t.phase_rad),
                         t.center_m[1] + t.radius_m * math.sin(t.phase_rad)]
    s.plant.kind = "reduced"
    s.plant.friction.coulomb_Nm = 0.0
    s.plant.friction.viscous_Nms = 0.0
    s.plant.disturbance.magnitude_Nm = [0.0, 0.0]
    s.controller.nominal_com_scale = 1.0  # theta_hat(0) = theta_true
    c = s.controller.slotine_li
    c.friction_columns, c.bias_column = False, False
    c.learning_rate_per_J = learning_rate_per_J
    s.log_period_s = s.parameter_log_period_s = log_period_s
    s.simulator.accuracy = accuracy
    s.simulator.max_step_size = log_period_s
    handles = build_diagram(s)
    simulator = Simulator(handles.diagram)
    ApplySimulatorConfig(s.simulator, simulator)
    handles.set_initial_state(simulator.get_mutable_context())
    simulator.AdvanceTo(s.duration_s)
    context = simulator.get_context()

    def log(name):
        data = handles.loggers[name].FindLog(context)
        times, index = np.unique(data.sample_times(), return_index=True)
        return times, data.data().T[index]

    t, x = log("state")
    n = handles.true_model.num_positions
    active = handles.plant.active_index
    return {
        "handles": handles,
        "t": t,
        "q": x[:, active],
        "v": x[:, n + active],
        "q_d": log("q_d")[1],
        "v_d": log("v_d")[1],
        "p_d": log("p_d")[1],
        "theta": log("adaptive_parameters")[1],
    }


def _tracking_error_m(run):
    model = run["handles"].true_model
    p = np.array([model.forward_kinematics(q) for q in run["q"]])
    return np.linalg.norm(p - run["p_d"], axis=1)


def test_exact_model_tracks_to_a_micrometre():
    # accuracy 1e-5 and 1e-7 give the same late error to 3e-10 m (measured)
    run = _exact_model_run(
        duration_s=1.5, log_period_s=1e-3, learning_rate_per_J=10.0, accuracy=1e-5
    )
    error = _tracking_error_m(run)
    late = run["t"] >= 1.0
    print(f"exact model: max error {error.max():.2e} m, after 1 s {error[late].max():.2e} m")
    assert error.max() > 1e-4  # the start at rest is a real transient
    # r decays at ~K / lambda(Ma) ~ 300-700 1/s, e then at Lambda = 6 1/s: the ~1 mm peak
    # is down by e^-6 ~ 2.5e-3 after 1 s; the brief's bound 1e-6 m
    assert error[late].max() < 1e-6


def test_lyapunov_function_decreases_by_the_dissipated_power():
    """V(T) - V(0) = -int r^T K r dt with an exact parametrisation and no disturbance."""
    lr = 1e3  # 1/J: fast adaptation, so the parameter term of V is not negligible
    run = _exact_model_run(
        duration_s=0.2, log_period_s=1e-4, learning_rate_per_J=lr, accuracy=1e-6
    )
    handles = run["handles"]
    s = handles.scenario
    Lambda, K = np.array(s.controller.Lambda), np.array(s.controller.K)
    r = (run["v"] - run["v_d"]) + Lambda * (run["q"] - run["q_d"])
    controller = handles.systems["slotine_li"]
    theta_true = controller.regressor.theta_of(handles.true_model)
    theta_tilde = run["theta"] - theta_true
    kinetic = np.array(
        [0.5 * rk @ handles.true_model.dynamics.mass_matrix(qk) @ rk
         for qk, rk in zip(run["q"], r, strict=True)]
    )
    parameter = 0.5 * np.sum(theta_tilde**2 / controller.gamma, axis=1)
    V = kinetic + parameter
    power = np.sum(K * r * r, axis=1)
    t = run["t"]
    h = t[1] - t[0]
    assert (len(t) - 1) % 2 == 0 and np.allclose(np.diff(t), h, rtol=1e-9, atol=0)
    dissipated = h / 3 * (power[0] + power[-1] + 4 * power[1:-1:2].sum() + 2 * power[2:-1:2].sum())
    change = V[-1] - V[0]
    print(f"V(0) = {V[0]:.6e} J, V(T) - V(0) = {change:.6e} J, -int r'Kr = {-dissipated:.6e} J, "
          f"parameter term at T {parameter[-1]:.3e} J (max {parameter.max():.3e} J)")
    # non-vacuous: the transient dissipates most of V(0), and adaptation stores a part of it
    assert -change > 0.5 * V[0]
    # Simpson on 1e-4 s samples of a signal decaying with a time constant >= ~1.5 ms:
    # (h / tau)^4 / 180 ~ 1e-7 relative. Measured: |V(T) - V(0) + int| = 3.5e-8 J
    # (1.2e-6 V(0)), the same at integrator accuracies 1e-6 and 1e-8; 1e-5 V(0) leaves ~8x.
    tolerance = 1e-5 * V[0]
    # the parameter term is well above the tolerance: a wrong sign of the law (which would
    # add 2 theta_tilde^T Gamma^-1 theta_hat_dot to Vdot) or a wrong Gamma in V shows up
    assert parameter[-1] > 5 * tolerance
    np.testing.assert_allclose(change, -dissipated, rtol=0, atol=tolerance)


# --------------------------------------------------------------------- scenario and diagram
def test_scenarios_load_and_wire_the_controller():
    from drake_rbfn.diagram import build_diagram
    from drake_rbfn.scenario import load_scenario

    for name in ("circle_slotine_li", "linear_slotine_li"):
        s = load_scenario(name)
        assert s.controller.kind == "slotine_li"
        assert s.controller.slotine_li.friction_columns and s.controller.slotine_li.bias_column
    handles = build_diagram(s)
    assert "slotine_li" in handles.systems and "pd_feedback" in handles.systems
    assert "nominal_dynamics" not in handles.systems and "rbfn_bank" not in handles.systems
    for logger in ("adaptive_parameters", "tau_model", "tau_pd"):
        assert logger in handles.loggers
    controller = handles.systems["slotine_li"]
    assert controller.GetOutputPort("parameters").size() == 16  # 10 inertial + 2 x 3 optional
    # theta_hat(0) from the mismatched nominal model (COM x 0.9), not the true one
    np.testing.assert_array_equal(
        controller.theta_nominal, controller.regressor.theta_of(handles.nominal_model)
    )
    assert handles.nominal_model.com_scale == 0.9


def test_scenario_rejects_a_bad_slotine_li_field(tmp_path):
    from drake_rbfn.scenario import load_scenario

    path = tmp_path / "bad.yaml"
    path.write_text("controller:\n  kind: slotine_li\n  slotine_li:\n"
                    "    projection_relative_width: 2.0\n")
    with pytest.raises(ValueError, match="SlotineLiConfig projection_relative_width = 2.0"):
        load_scenario(path)
    path.write_text("controller:\n  kind: slotine_li\n  slotine_li:\n    learning_rate: 2.0\n")
    with pytest.raises(ValueError, match="learning_rate") as info:
        load_scenario(path)
    assert "\n" not in str(info.value)
