"""The compiled model (drake_rbfn.mechanisms.compiled) against the Drake path, to round-off.

Every quantity the kernel computes is computed again through MultibodyPlant (pydrake), the
reference: on a random open chain with every joint type the kernel models (revolute and
prismatic about arbitrary axes, Drake's universal joint, a weld) in arbitrary frames with
full inertia tensors; on every shipped mechanism (the five-bar, the 3-RRR, the Delta with its
universal joints, the vertical five-bar with its weld); and on the test suite's robots built
outside the package (a small light five-bar; a three-loop linkage with CAD part frames).

Tolerances: the kernel and Drake evaluate the same formulas in another order, so quantities
agree to a few ulps of their own scale per operation: 1e-12 relative (times the scale of the
quantity) leaves a factor of ~1e3 over the round-off seen (<= 5e-15 for the open chain,
<= 1e-13 for the closed-chain terms, whose Newton solves stop at 1e-14 m).
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

from drake_rbfn import load_mechanism
from drake_rbfn.mechanisms import compiled
from drake_rbfn.mechanisms.regressor import (
    ActiveJointRegressor,
    BodyRegressor,
    RegressorColumns,
)
from drake_rbfn.mechanisms.urdf import inertial_parameters, raw_inertial_parameters
from test_foreign_robots import three_loop, tiny_fivebar

RTOL = 1e-12
MECHANISMS = ("fivebar", "three_rrr", "delta", "fivebar_vertical")


def _close(got, want, rtol=RTOL):
    scale = max(float(np.abs(want).max()), 1e-300)
    np.testing.assert_allclose(got, want, rtol=0, atol=rtol * scale)


# --------------------------------------------------------------------- a random open chain
def _inertia(rng) -> str:
    """A full, physically valid inertia tensor (a random rotation of positive moments that
    satisfy the triangle inequality)."""
    moments = rng.uniform(0.5, 1.0, 3) * 1e-3
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    J = (Q @ np.diag(moments) @ Q.T).tolist()
    return (f'<inertia ixx="{J[0][0]!r}" iyy="{J[1][1]!r}" izz="{J[2][2]!r}" '
            f'ixy="{J[0][1]!r}" ixz="{J[0][2]!r}" iyz="{J[1][2]!r}"/>')


def _origin(rng, scale=0.2) -> str:
    xyz = " ".join(repr(float(x)) for x in rng.normal(size=3) * scale)
    rpy = " ".join(repr(float(x)) for x in rng.uniform(-np.pi, np.pi, 3))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def random_chain_urdf(seed: int = 3) -> str:
    """A branched open chain: revolute, prismatic, universal (Drake's) and fixed joints, each
    at a random placement with a random axis, links with random masses, COMs and full
    inertia tensors."""
    rng = np.random.default_rng(seed)
    links = ["base"] + [f"l{k}" for k in range(1, 8)]
    # (joint kind, parent index): a tree with two branches and a weld in the middle
    joints = [("revolute", 0), ("prismatic", 1), ("universal", 2), ("fixed", 3),
              ("revolute", 4), ("revolute", 1), ("prismatic", 6)]
    text = ['<?xml version="1.0"?>', '<robot name="random_chain" '
            'xmlns:drake="http://drake.mit.edu">']
    for name in links:
        com = " ".join(repr(float(x)) for x in rng.normal(size=3) * 0.05)
        text.append(f'<link name="{name}"><inertial><origin xyz="{com}" rpy="0.3 -0.2 0.1"/>'
                    f'<mass value="{float(rng.uniform(0.2, 2.0))!r}"/>{_inertia(rng)}</inertial>'
                    '</link>')
    text.append('<joint name="root" type="fixed"><parent link="world"/><child link="base"/>'
                '</joint>')
    for k, (kind, parent) in enumerate(joints, start=1):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        axis_xml = f'<axis xyz="{" ".join(repr(float(a)) for a in axis)}"/>'
        body = f'<parent link="{links[parent]}"/><child link="{links[k]}"/>{_origin(rng)}'
        if kind == "universal":
            text.append(f'<drake:joint name="j{k}" type="universal">{body}</drake:joint>')
        elif kind == "fixed":
            text.append(f'<joint name="j{k}" type="fixed">{body}</joint>')
        else:
            limit = '<limit lower="-1" upper="1" effort="1" velocity="1"/>'
            text.append(f'<joint name="j{k}" type="{kind}">{body}{axis_xml}{limit}</joint>')
    text.append("</robot>")
    return "\n".join(text)


@pytest.fixture(scope="module")
def chain_plant():
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(random_chain_urdf(), "urdf")
    plant.Finalize()
    return plant


def _drake_forces(plant, context, q, v, a, u):
    """M a + C(v) u - tau_g through MultibodyPlant (C by polarisation of the bias)."""
    plant.SetPositions(context, q)
    M = plant.CalcMassMatrix(context)

    def bias(w):
        plant.SetVelocities(context, w)
        return plant.CalcBiasTerm(context)

    return M, M @ a + 0.25 * (bias(v + u) - bias(v - u)) - plant.CalcGravityGeneralizedForces(
        context)


def test_the_tree_reads_every_supported_joint(chain_plant):
    tree = compiled.tree_of(chain_plant)
    # 6 moving joints, the universal one two links; the weld merges l4 into l3's link
    assert tree.num_coordinates == chain_plant.num_velocities() == 7
    assert len(tree.parent) == 7 and sorted(tree.coordinate) == list(range(7))
    assert tree.body_link[tree.body_names.index("l4")] == tree.body_link[
        tree.body_names.index("l3")]
    assert tree.body_link[tree.body_names.index("base")] == -1  # welded to the world


def test_open_chain_mass_matrix_forces_and_regressor(chain_plant):
    tree = compiled.tree_of(chain_plant)
    T = tree.arrays
    context = chain_plant.CreateDefaultContext()
    pi = raw_inertial_parameters(inertial_parameters(chain_plant, context))
    body_regressor = BodyRegressor(chain_plant)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, v, a, u = rng.normal(size=(4, 7))
        M, forces = _drake_forces(chain_plant, context, q, v, a, u)
        _close(compiled.mass_matrix(*T, q, pi), M)
        _close(compiled.generalized_forces(*T, q, v, a, u, tree.gravity, pi), forces)
        Y = compiled.raw_regressor(*T, q, v, a, u, tree.gravity, len(tree.body_names))
        _close(Y, body_regressor.raw(q, v, a, u))
        _close(Y @ pi.ravel(), forces)


def test_open_chain_point_jacobians_and_their_rates(chain_plant):
    """J and Jdot v of a point on the last body against Drake's Jacobian and bias."""
    tree = compiled.tree_of(chain_plant)
    T = tree.arrays
    context = chain_plant.CreateDefaultContext()
    frame = chain_plant.GetBodyByName("l5").body_frame()
    p_B = np.array([0.03, -0.02, 0.05])
    link, p_L = tree.frame_of("l5", p_B)
    rng = np.random.default_rng(1)
    world = chain_plant.world_frame()
    for _ in range(3):
        q, v = rng.normal(size=(2, 7))
        chain_plant.SetPositions(context, q)
        chain_plant.SetVelocities(context, v)
        J = chain_plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, frame, p_B, world, world)
        bias = chain_plant.CalcBiasTranslationalAcceleration(
            context, JacobianWrtVariable.kV, frame, p_B, world, world).ravel()
        x, Jk, xd, Jd = compiled.point_jacobian(*T, q, v, link, p_L)
        _close(x, chain_plant.CalcPointsPositions(context, frame, p_B, world).ravel())
        _close(Jk, J)
        _close(xd, J @ v)
        _close(Jd @ v, bias)


def test_an_unsupported_joint_is_refused_in_one_line():
    text = random_chain_urdf().replace('type="prismatic"', 'type="planar"', 1)
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(text, "urdf")
    plant.Finalize()
    with pytest.raises(compiled.UnsupportedTreeError, match=r"joint 'j2' of type planar"):
        compiled.tree_of(plant)


# --------------------------------------------------------------------- closed chains
def _robots(tmp_path_factory):
    folder = tmp_path_factory.mktemp("compiled_robots")
    return {"tiny_fivebar": tiny_fivebar(folder), "three_loop": three_loop(folder)}


@pytest.fixture(scope="module")
def foreign(tmp_path_factory):
    return _robots(tmp_path_factory)


def _mechanism(name, foreign):
    return load_mechanism(foreign.get(name, name), com_scale=0.9)


def _near_reference(mech, rng, count, size=0.02):
    q_a0 = mech.numeric_kinematics.reference_positions[mech.active_q_index]
    return [q_a0 + size * rng.normal(size=q_a0.size) for _ in range(count)]


@pytest.mark.parametrize("name", [*MECHANISMS, "tiny_fivebar", "three_loop"])
def test_closed_chain_terms_against_the_drake_path(name, foreign):
    """Psi, Psidot, Ma, Ma vdot + Ca w + Ga and the closed chain's raw regressor at states
    near the reference configuration, against ActiveJointDynamics (MultibodyPlant)."""
    mech = _mechanism(name, foreign)
    chain = compiled.CompiledChain(mech.plant, mech.loop_closures, mech.numeric_kinematics)
    dyn = mech.dynamics
    pi = dyn.default_workspace.raw_parameters
    rng = np.random.default_rng(2)
    na = mech.num_active
    scale = 1e-5 if name == "tiny_fivebar" else 1.0  # its torques are 1e-5 of the paper's
    for q_a in _near_reference(mech, rng, 4):
        v_a, w, vdot = rng.normal(size=(3, na))
        q, psi, psid = chain.chain_terms(q_a, v_a)
        _close(q, dyn.set_positions(q_a))
        _close(psi, dyn.psi(q_a))
        _close(psid, np.column_stack([dyn.psi_dot_times(q_a, v_a, e) for e in np.eye(na)]))
        tau = dyn.inverse_dynamics(q_a, v_a, vdot, w)
        _close(chain.model_torque(q_a, v_a, vdot, w, pi), tau)
        _close(chain.mass_matrix(q_a, pi), dyn.mass_matrix(q_a))
        Y = chain.raw_chain_regressor(q_a, v_a, w, vdot)
        _close(Y @ pi.ravel(), tau)
        assert np.abs(tau).max() > 1e-3 * scale  # a live comparison, not of zeros


@pytest.mark.parametrize("name", ["three_rrr", "delta", "three_loop"])
def test_slotine_li_regressor_on_the_compiled_model(name, foreign):
    """Y_a theta = Ma vdot_r + Ca v_r + Ga with the route's own parameters, the same Y_a as
    the route's own evaluation, the friction and bias columns included."""
    mech = _mechanism(name, foreign)
    columns = RegressorColumns(friction=True, friction_sign_width_rad_s=0.02, bias=True)
    fast = ActiveJointRegressor(mech.dynamics, columns, log=None)
    assert fast.compiled is not None
    slow = ActiveJointRegressor(mech.dynamics, columns, method=fast.method, log=None)
    slow.compiled = None  # the route's own evaluation, through MultibodyPlant
    theta = fast.theta_of(mech)
    rng = np.random.default_rng(3)
    for q_a in _near_reference(mech, rng, 3):
        v_a, v_r, vdot_r = rng.normal(size=(3, mech.num_active))
        Y = fast(q_a, v_a, v_r, vdot_r)
        _close(Y, slow(q_a, v_a, v_r, vdot_r), rtol=1e-10)
        k = fast.num_inertial  # the friction and bias columns: their parameters set to 0
        _close(Y[:, :k] @ theta[:k], mech.dynamics.inverse_dynamics(q_a, v_a, vdot_r, v_r))
        np.testing.assert_allclose(Y[:, k:], slow._extra_columns(v_a)[:, k:], rtol=1e-15)  # tanh


@pytest.mark.parametrize("name", ["three_rrr", "delta", "fivebar_vertical", "three_loop"])
def test_path_motion_is_the_numeric_kinematics(name, foreign):
    """The desired motion of a short path, solved in one batch by the kernel, against the
    Drake path's solves one by one."""
    mech = _mechanism(name, foreign)
    k = mech.numeric_kinematics
    x0 = k.reference_task
    t = np.linspace(0.0, 0.2, 41)
    radius = 0.01 if name != "three_loop" else 0.005
    X = np.tile(x0, (t.size, 1))
    X[:, 0] += radius * (np.cos(2 * np.pi * t) - 1.0)
    X[:, 1] += radius * np.sin(2 * np.pi * t)
    Xd = np.zeros_like(X)
    Xd[:, 0] = -radius * 2 * np.pi * np.sin(2 * np.pi * t)
    Xd[:, 1] = radius * 2 * np.pi * np.cos(2 * np.pi * t)
    Xdd = np.zeros_like(X)
    Xdd[:, 0] = -radius * (2 * np.pi) ** 2 * np.cos(2 * np.pi * t)
    Xdd[:, 1] = -radius * (2 * np.pi) ** 2 * np.sin(2 * np.pi * t)
    q, v, a, ok = mech.kinematics.joint_motion_batch(X, Xd, Xdd)
    assert ok.all()
    for i in (0, 17, 40):
        q_d, v_d, a_d = k.joint_motion(X[i], Xd[i], Xdd[i])
        _close(q[i], q_d[k.active_q_index])
        _close(v[i], v_d)
        _close(a[i], a_d, rtol=1e-10)  # through two solves with J_x


def test_the_type_ii_margin_is_drakes(foreign):
    """Near a type II singularity the kernel refuses as NumericKinematics does, with the
    same measure (the 3-RRR at a configuration measured 0.0087 < its margin 0.01)."""
    mech = _mechanism("three_rrr", foreign)
    chain = compiled.CompiledChain(mech.plant, mech.loop_closures, mech.numeric_kinematics)
    q_a = np.array([-0.544632, 1.549764, 3.644159])
    q = mech.numeric_kinematics.forward(q_a, check=False)
    measure = mech.numeric_kinematics.type2_measure(q)
    assert measure < mech.numeric_kinematics.min_type2
    with pytest.raises(ValueError, match=rf"type II singularity \(measure {measure:.3g} <"):
        chain.configuration(q_a)


def test_each_state_continues_on_its_own(foreign):
    """Two chain states (two system Contexts) stepped alternately at different points give
    each its own configuration: nothing is shared between them."""
    mech = _mechanism("delta", foreign)
    chain = mech.dynamics.compiled
    pi = mech.dynamics.default_workspace.raw_parameters
    rng = np.random.default_rng(4)
    a, b = chain.new_state(), chain.new_state()
    points = _near_reference(mech, rng, 6)
    zero = np.zeros(mech.num_active)
    for k in range(3):
        tau_a = chain.model_torque(points[k], zero, zero + 1, zero, pi, a)
        tau_b = chain.model_torque(points[3 + k], zero, zero + 1, zero, pi, b)
        _close(tau_a, mech.dynamics.inverse_dynamics(points[k], zero, zero + 1, zero))
        _close(tau_b, mech.dynamics.inverse_dynamics(points[3 + k], zero, zero + 1, zero))
    assert not np.allclose(a.q, b.q)


def test_a_far_jump_is_followed_on_the_branch(foreign):
    """A q_a a whole radian from the state's is reached in steps (the working mode kept) and
    agrees with the Drake path's continuation."""
    mech = _mechanism("fivebar_vertical", foreign)
    chain = compiled.CompiledChain(mech.plant, mech.loop_closures, mech.numeric_kinematics)
    q_a0 = mech.numeric_kinematics.reference_positions[mech.active_q_index]
    target = q_a0 + np.array([0.5, -0.5])
    q, _ = chain.configuration(target)
    _close(q, mech.numeric_kinematics.forward(target))
