"""JointFriction: ports and sizes, then outputs at a grid of velocities against the formula."""

import numpy as np
import pytest

from drake_rbfn.systems.joint_friction import JointFriction, coulomb_width_for_step

N = 4
ACTIVE = [0, 2]


def make(**kw):
    args = dict(
        num_positions=N,
        active_velocity_index=ACTIVE,
        coulomb_Nm=0.3,
        viscous_Nms=2.2,
        sign_width_rad_s=0.02,
    )
    args.update(kw)
    return JointFriction(**args)


def test_ports_and_sizes():
    system = make()
    assert system.num_input_ports() == 1 and system.num_output_ports() == 1
    assert system.GetInputPort("state").size() == 2 * N
    assert system.GetOutputPort("generalized_force").size() == N


@pytest.mark.parametrize("v1", [-3.0, -0.05, -0.01, 0.0, 0.004, 0.02, 1.5])
@pytest.mark.parametrize("v2", [-1.0, 0.0, 0.3])
def test_output_matches_formula(v1, v2):
    system = make()
    context = system.CreateDefaultContext()
    v = np.array([v1, 7.0, v2, -5.0])  # passive velocities must not matter
    system.GetInputPort("state").FixValue(context, np.concatenate([np.ones(N), v]))
    out = system.GetOutputPort("generalized_force").Eval(context)
    expected = np.zeros(N)
    for i in ACTIVE:
        expected[i] = -(0.3 * np.tanh(v[i] / 0.02) + 2.2 * v[i])
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-15)  # same arithmetic


def test_far_from_zero_is_coulomb_plus_viscous():
    # tanh(v/eps) = sign(v) to 1e-40 for |v| = 2 rad/s >> eps.
    system = make()
    np.testing.assert_allclose(system.friction([2.0, -2.0]), [0.3 + 4.4, -0.3 - 4.4], atol=1e-14)


@pytest.mark.parametrize(
    "field, value",
    [("coulomb_Nm", -0.1), ("viscous_Nms", float("nan")), ("sign_width_rad_s", 0.0)],
)
def test_bad_parameters_name_the_value(field, value):
    with pytest.raises(ValueError, match=field):
        make(**{field: value})


def test_width_for_step():
    # h Fc / (eps lambda) = gain at the returned eps.
    eps = coulomb_width_for_step(0.3, 1e-3, 0.02, gain=1.0)
    assert eps == pytest.approx(0.015, rel=1e-12)
