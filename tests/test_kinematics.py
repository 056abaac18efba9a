"""Closed-form kinematics of the five-bar: round trips, Jacobians, margins and bad inputs."""

from __future__ import annotations

import re

import numpy as np
import pytest

import closed_form as cf
from conftest import CIRCLE_CENTRE, CIRCLE_RADIUS

N_STATES = 100
FD_STEP = 1e-6  # rad, central differences of first derivatives in q
FD_STEP_ALONG = 1e-5  # s, central differences along q(t) = q0 + v t with |v| <= 3 rad/s
# Central FD error: truncation h^2/6 |f'''| plus rounding ~eps |f| / h. With h = 1e-6 rad and
# |f|, |f'''| = O(1..10) at margins >= 0.5 this is ~1e-12 + ~1e-9, so 1e-7 (relative to the
# largest entry) leaves two orders of headroom. Along a motion the effective step is |v| h
# (<= 3e-5 rad) and f''' grows like |v|^3: truncation ~(3e-5)^2 / 6 * O(10) ~ 1e-9, rounding
# ~eps / 1e-5 ~ 2e-11; again 1e-7 relative leaves two orders of headroom.
FD_RTOL = 1e-7


def _fk_full(bar, q):
    return bar.kinematics.forward_kinematics_full(q)


def _central(f, x, direction, h):
    return (f(x + h * direction) - f(x - h * direction)) / (2.0 * h)


# --------------------------------------------------------------------------- round trips
def test_fk_of_ik_is_identity(bar, workspace_states):
    errs = []
    for s in workspace_states(N_STATES):
        errs.append(np.abs(bar.forward_kinematics(bar.inverse_kinematics(s.p)) - s.p).max())
    # closed-form algebra (atan2, acos, sqrt) on O(0.1 m) values, condition number
    # <= 1/margin ~ 2: rounding ~1e-16 m, so 1e-12 m leaves huge headroom but catches any
    # wrong branch (which would be off by millimetres)
    np.testing.assert_allclose(errs, 0.0, atol=1e-12, rtol=0)


def test_ik_of_fk_is_identity(bar, rng):
    q_centre = bar.inverse_kinematics(CIRCLE_CENTRE)
    checked = 0
    max_err = 0.0
    while checked < N_STATES:
        q = q_centre + rng.uniform(-0.4, 0.4, size=2)
        try:
            p = bar.forward_kinematics(q)
        except ValueError:
            continue
        q_back = bar.inverse_kinematics(p)
        max_err = max(max_err, float(np.abs(q_back - q).max()))
        checked += 1
    # same closed-form algebra in reverse; angles O(1) rad, rounding ~1e-15 rad
    assert max_err <= 1e-12, f"max |IK(FK(q)) - q| = {max_err:.3g} rad"


def test_ik_matches_oracle(bar, workspace_states):
    for s in workspace_states(N_STATES):
        q_a, theta_p = bar.kinematics.inverse_kinematics_full(s.p)
        ref_a, ref_p = cf.inverse_kinematics(s.p)
        # same formula written twice; differences are rounding only (~1e-15 rad). Compared
        # without wrapping, so the package's angle ranges must equal the formula's as well.
        np.testing.assert_allclose(q_a, ref_a, atol=1e-12, rtol=0)
        np.testing.assert_allclose(theta_p, ref_p, atol=1e-12, rtol=0)


def test_fk_passive_angles_match_ik(bar, workspace_states):
    for s in workspace_states(N_STATES):
        _, theta_p_ik = bar.kinematics.inverse_kinematics_full(s.p)
        p, theta_p_fk = _fk_full(bar, s.q)
        # both closed forms, rounding only (see test_fk_of_ik_is_identity)
        np.testing.assert_allclose(theta_p_fk, theta_p_ik, atol=1e-12, rtol=0)
        # the oracle's loop closure (eq 56) holds at the package's configuration
        np.testing.assert_allclose(cf.loop_closure(s.q, theta_p_fk), 0.0, atol=1e-12, rtol=0)


# --------------------------------------------------------------------------- Jacobians
def test_passive_jacobian_vs_finite_differences(bar, workspace_states):
    for s in workspace_states(N_STATES):
        _, theta_p = _fk_full(bar, s.q)
        J = bar.kinematics.passive_jacobian(s.q, theta_p)
        J_fd = np.column_stack(
            [_central(lambda q: _fk_full(bar, q)[1], s.q, e, FD_STEP) for e in np.eye(2)]
        )
        # central FD with h = 1e-6 rad: error ~1e-9 relative (see FD_RTOL)
        np.testing.assert_allclose(J, J_fd, rtol=0, atol=FD_RTOL * np.abs(J).max())
        # and against the oracle's J = -(dH/dp)^-1 dH/da: same algebra, rounding only
        np.testing.assert_allclose(J, cf.passive_jacobian(s.q, theta_p), rtol=1e-12, atol=1e-12)


def test_end_effector_jacobian_vs_finite_differences(bar, workspace_states):
    for s in workspace_states(N_STATES):
        _, theta_p = _fk_full(bar, s.q)
        J_E = bar.kinematics.end_effector_jacobian(s.q, theta_p)
        J_fd = np.column_stack(
            [_central(bar.forward_kinematics, s.q, e, FD_STEP) for e in np.eye(2)]
        )
        # central FD with h = 1e-6 rad: error ~1e-9 relative (see FD_RTOL)
        np.testing.assert_allclose(J_E, J_fd, rtol=0, atol=FD_RTOL * np.abs(J_E).max())


def _end_effector_jacobian_at(bar, q):
    return bar.kinematics.end_effector_jacobian(q, _fk_full(bar, q)[1])


def test_hessian_terms_vs_finite_differences_of_jacobian(bar, workspace_states):
    for s in workspace_states(N_STATES):
        _, theta_p = _fk_full(bar, s.q)
        vp, bias = bar.kinematics.hessian_terms(s.q, theta_p, s.v)
        # theta_p_dot: derivative of theta_p along the motion q(t) = q + v t
        vp_fd = _central(lambda q: _fk_full(bar, q)[1], s.q, s.v, FD_STEP_ALONG)
        # central FD along the motion, effective step |v| h: error ~1e-9 relative (FD_RTOL)
        np.testing.assert_allclose(vp, vp_fd, rtol=0, atol=FD_RTOL * np.abs(vp).max())
        # bias = Jdot_E v with Jdot_E = dJ_E/dt along the motion
        Jdot_E = _central(lambda q: _end_effector_jacobian_at(bar, q), s.q, s.v, FD_STEP_ALONG)
        # same FD error bound, relative to the largest term of Jdot_E v
        np.testing.assert_allclose(
            bias, Jdot_E @ s.v, rtol=0, atol=FD_RTOL * np.abs(Jdot_E).max() * np.abs(s.v).max()
        )


def test_end_effector_acceleration_vs_second_difference(bar, workspace_states, rng):
    """p_ddot = J_E vdot + bias against a second difference of FK along an accelerated motion."""
    h = 1e-4  # s
    for s in workspace_states(N_STATES // 2):
        a = rng.uniform(-10.0, 10.0, size=2)  # rad/s^2
        _, theta_p = _fk_full(bar, s.q)
        J_E = bar.kinematics.end_effector_jacobian(s.q, theta_p)
        _, bias = bar.kinematics.hessian_terms(s.q, theta_p, s.v)
        pddot = J_E @ a + bias

        def p_at(t, s=s, a=a):
            return bar.forward_kinematics(s.q + s.v * t + 0.5 * a * t * t)

        fd = (p_at(h) - 2.0 * p_at(0.0) + p_at(-h)) / (h * h)
        # second difference: truncation h^2/12 |p''''| ~ 1e-9 * O(1e2) m/s^2, rounding
        # ~eps * 0.3 m / h^2 ~ 1e-8 m/s^2, against accelerations of O(1) m/s^2
        np.testing.assert_allclose(pddot, fd, rtol=0, atol=1e-5 * max(1.0, np.abs(pddot).max()))


# --------------------------------------------------------------------------- singularity margin
def test_margin_in_unit_interval_and_above_threshold(bar, workspace_states):
    k = bar.kinematics
    for s in workspace_states(N_STATES):
        _, theta_p = _fk_full(bar, s.q)
        m = k.singularity_margin(s.q, theta_p)
        values = np.array([*m.type1, m.type2])
        assert np.all((values >= 0.0) & (values <= 1.0)), values
        assert m.minimum == values.min()
        # an accepted point is at least min_margin from every singularity
        assert m.minimum >= k.min_margin


def _chain2_elbows_out(E):
    """Active and absolute passive angle of chain 2 reaching E (docs/scenario.md#working-mode)."""
    d_vec = np.asarray(E) - np.array([cf.L0, 0.0])
    d = np.hypot(*d_vec)
    gamma = np.arccos((cf.L21**2 + d * d - cf.L22**2) / (2.0 * cf.L21 * d))
    a2 = np.arctan2(d_vec[1], d_vec[0]) - gamma
    P2 = np.array([cf.L0, 0.0]) + cf.L21 * np.array([np.cos(a2), np.sin(a2)])
    return a2, np.arctan2(*(E - P2)[::-1])


def test_margin_zero_at_type1_singular_pose(bar):
    theta = np.radians(60.0)  # chain 1 fully stretched along 60 deg
    E = (cf.L11 + cf.L12) * np.array([np.cos(theta), np.sin(theta)])
    a2, p2 = _chain2_elbows_out(E)
    q_a, theta_p = np.array([theta, a2]), np.array([theta, p2])
    # the constructed pose closes the loop (a genuine configuration), rounding only
    np.testing.assert_allclose(cf.loop_closure(q_a, theta_p), 0.0, atol=1e-15)
    m = bar.kinematics.singularity_margin(q_a, theta_p)
    assert m.type1[0] == 0.0  # sin(0) exactly
    assert m.minimum == 0.0
    assert m.type1[1] > 0.1 and m.type2 > 0.1  # the other margins are not singular


def test_margin_zero_at_type2_singular_pose(bar):
    # l12 = l22, so the distal links align only when the elbows coincide: P1 = P2 above the
    # base midpoint, both distal links along the same direction phi.
    y = np.sqrt(cf.L11**2 - (cf.L0 / 2.0) ** 2)
    a1 = np.arctan2(y, cf.L0 / 2.0)
    q_a = np.array([a1, np.pi - a1])
    phi = np.radians(-90.0)
    theta_p = np.array([phi, phi])
    np.testing.assert_allclose(cf.loop_closure(q_a, theta_p), 0.0, atol=1e-15)
    m = bar.kinematics.singularity_margin(q_a, theta_p)
    assert m.type2 == 0.0
    assert m.minimum == 0.0
    assert min(m.type1) > 0.1


# --------------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(
    "p, pattern",
    [
        ([np.nan, 0.16], r"\[nan, 0\.16\].*finite"),
        ([0.066, np.inf], r"\[0\.066, inf\].*finite"),
        ([0.066, -np.inf], r"\[0\.066, -inf\].*finite"),
        ([0.066, 0.16, 0.0], r"\[0\.066, 0\.16, 0\.0\].*shape \(3,\)"),
        ([[0.066, 0.16]], r"shape \(1, 2\)"),
        (0.16, r"0\.16.*shape \(\)"),
        ([0.066, 0.40], r"\(0\.066, 0\.4\) m is unreachable.*0\.405408 m from A1"),
        ([0.066, 0.0], r"\(0\.066, 0\) m is unreachable"),
        # below the base, elbows nearly coincide: distal links nearly aligned
        ([0.066, -0.1], r"\(0\.066, -0\.1\) m.*type II"),
    ],
    ids=["nan", "inf", "-inf", "3-vector", "1x2", "scalar", "far", "too-near", "type-II"],
)
def test_ik_rejects_bad_points(bar, p, pattern):
    with pytest.raises(ValueError, match=pattern):
        bar.inverse_kinematics(p)


@pytest.mark.parametrize("chain", [1, 2])
def test_ik_rejects_point_near_type1_singularity(bar, chain):
    # At distance l1 + l2 - eps from the base joint the elbow is bent by
    # ~sqrt(2 (l1 + l2) eps / (l1 l2)) rad: eps = 1e-5 m gives |sin| ~ 0.0175 < 0.05.
    # (eps = 1e-4 m gives 0.0554, which is still accepted at the default min_margin 0.05.)
    eps = 1e-5
    base = np.array([0.0, 0.0]) if chain == 1 else np.array([cf.L0, 0.0])
    direction = np.radians(60.0 if chain == 1 else 120.0)
    E = base + (cf.L11 + cf.L12 - eps) * np.array([np.cos(direction), np.sin(direction)])
    point = re.escape(f"({E[0]:.6g}, {E[1]:.6g})")
    with pytest.raises(ValueError, match=rf"{point} m.*type I \(serial\).*chain {chain}"):
        bar.inverse_kinematics(E)


def test_margin_near_stretched_chain_matches_estimate(bar):
    """At l11 + l12 - 1e-4 the package accepts the point, with margin ~0.0554 (>= 0.05)."""
    eps = 1e-4
    E = (cf.L11 + cf.L12 - eps) * np.array([np.cos(np.radians(60.0)), np.sin(np.radians(60.0))])
    q_a, theta_p = bar.kinematics.inverse_kinematics_full(E)
    m = bar.kinematics.singularity_margin(q_a, theta_p)
    # law of cosines, exact: interior elbow angle phi, margin = sin(phi)
    d = cf.L11 + cf.L12 - eps
    cos_phi = (cf.L11**2 + cf.L12**2 - d * d) / (2.0 * cf.L11 * cf.L12)
    # closed form vs closed form, rounding amplified by 1/sin(phi) ~ 20
    np.testing.assert_allclose(m.type1[0], np.sqrt(1.0 - cos_phi**2), rtol=1e-9)


@pytest.mark.parametrize(
    "q, pattern",
    [
        ([np.nan, 0.6], r"q_a = \[nan, 0\.6\].*finite"),
        ([2.5, np.inf], r"q_a = \[2\.5, inf\].*finite"),
        ([2.5, 0.6, 0.0], r"q_a = \[2\.5, 0\.6, 0\.0\].*shape \(3,\)"),
        ([1.0, 2.0], r"\(1, 2\) rad is not in the elbows-out working mode"),
    ],
    ids=["nan", "inf", "3-vector", "wrong-mode"],
)
def test_fk_rejects_bad_angles(bar, q, pattern):
    with pytest.raises(ValueError, match=pattern):
        bar.forward_kinematics(q)


def test_fk_rejects_type2_singular_angles(bar):
    # elbows coincide (P1 = P2): the closure cannot be assembled or is type II singular
    y = np.sqrt(cf.L11**2 - (cf.L0 / 2.0) ** 2)
    a1 = np.arctan2(y, cf.L0 / 2.0)
    with pytest.raises(ValueError, match=r"active angles q_a = .*(cannot be assembled|type II)"):
        bar.forward_kinematics([a1, np.pi - a1])


# --------------------------------------------------------------------------- no wrapping
def test_ik_along_paper_circle_is_continuous(bar):
    phi = np.linspace(0.0, 2.0 * np.pi, 2000)
    points = CIRCLE_CENTRE + CIRCLE_RADIUS * np.column_stack([np.cos(phi), np.sin(phi)])
    q = np.array([bar.inverse_kinematics(p) for p in points])
    jumps = np.abs(np.diff(q, axis=0)).max(axis=0)
    a1_max = np.degrees(q[:, 0].max())
    print(f"max theta_a1 on the circle = {a1_max:.4f} deg; max |jump| = {jumps} rad")
    # arc step 2 pi R / 2000 = 1.6e-4 m, |J_E^-1| = O(10) rad/m: steps are ~2e-3 rad; a wrap
    # would be a 2 pi jump, so 0.05 rad separates the two by orders of magnitude
    assert jumps.max() < 0.05, jumps
    # the paper's circle takes theta_a1 close to (but below) 180 deg
    assert 170.0 < a1_max < 185.0, a1_max
    # closed loop: the last sample is the first one again
    np.testing.assert_allclose(q[-1], q[0], atol=1e-12)


# ------------------------------------------------------------------------------ batches
def test_joint_motion_batch_matches_joint_motion(bar, rng):
    # points over a disc wider than the workspace, so some rows are rejected by the scalar
    # code (unreachable, near a singularity) and the mask must say which
    n = 400
    radius = 0.2 * np.sqrt(rng.uniform(size=n))
    angle = rng.uniform(0.0, 2.0 * np.pi, size=n)
    P = CIRCLE_CENTRE + radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    Pd = rng.uniform(-0.3, 0.3, size=(n, 2))
    Pdd = rng.uniform(-3.0, 3.0, size=(n, 2))
    P[0] = [np.nan, 0.16]  # a non-finite row
    q, v, vdot, ok = bar.kinematics.joint_motion_batch(P, Pd, Pdd)
    accepted = 0
    for i in range(n):
        try:
            expected = bar.kinematics.joint_motion(P[i], Pd[i], Pdd[i])
        except ValueError:
            assert not ok[i], (i, P[i])
            continue
        assert ok[i], (i, P[i])
        accepted += 1
        # the same formulas in the same order, vectorised: numpy's and math's sin, cos, atan2
        # may differ in the last bit, amplified at most by the 2 x 2 solves (margins >= 0.05)
        for got, want in zip((q[i], v[i], vdot[i]), expected, strict=True):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * (1 + np.abs(want).max()))
    assert 50 < accepted < n - 50  # both kinds of rows were exercised
