"""TrajectorySource: ports, outputs against joint_reference, self-consistency over time, a run."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from drake_rbfn import load_mechanism
from drake_rbfn.mechanisms.paths import CirclePath, LinearPath, joint_reference
from drake_rbfn.systems.trajectory_source import TrajectorySource

LINEAR = LinearPath(start=(0.04, 0.2), end=(0.088, 0.136), duration_s=8.0)
CIRCLE = CirclePath(center=(0.066, 0.16), radius_m=0.05, angular_rate_rad_s=math.pi)
OUTPUTS = ("q_d", "v_d", "vdot_d", "p_d")


@pytest.fixture(scope="module")
def kinematics():
    return load_mechanism("fivebar").kinematics


class CountingKinematics:
    """Delegates to the real kinematics and counts the inverse kinematics solves."""

    def __init__(self, kinematics):
        self._k = kinematics
        self.ik_calls = 0

    def inverse_kinematics_full(self, p):
        self.ik_calls += 1
        return self._k.inverse_kinematics_full(p)

    def joint_motion(self, p, pdot, pddot):  # one IK solve per call
        self.ik_calls += 1
        return self._k.joint_motion(p, pdot, pddot)

    def __getattr__(self, name):
        return getattr(self._k, name)


def _outputs(system, context, t):
    context.SetTime(t)
    return {name: system.GetOutputPort(name).Eval(context).copy() for name in OUTPUTS}


def test_ports_and_sizes(kinematics):
    system = TrajectorySource(kinematics, CIRCLE)
    assert system.num_input_ports() == 0
    assert system.num_output_ports() == 4
    for name in OUTPUTS:
        assert system.GetOutputPort(name).size() == 2


def test_start_outside_the_workspace_is_rejected(kinematics):
    far = CirclePath(center=(0.066, 0.16), radius_m=0.12, angular_rate_rad_s=1.0)
    with pytest.raises(ValueError, match="unreachable"):
        TrajectorySource(kinematics, far)  # p(0) = (0.066, 0.28) m, beyond reach of chain 1


@pytest.mark.parametrize("path", [LINEAR, CIRCLE], ids=["linear", "circle"])
@pytest.mark.parametrize("t", [0.0, 0.25, 1.3, 4.0, 7.99, 9.5])
def test_outputs_equal_joint_reference(kinematics, path, t):
    system = TrajectorySource(kinematics, path)
    out = _outputs(system, system.CreateDefaultContext(), t)
    q_d, v_d, vdot_d = joint_reference(kinematics, path, t)
    # the same function of time: identical floating-point results
    np.testing.assert_array_equal(out["q_d"], q_d)
    np.testing.assert_array_equal(out["v_d"], v_d)
    np.testing.assert_array_equal(out["vdot_d"], vdot_d)
    np.testing.assert_array_equal(out["p_d"], path.evaluate(t)[0])


def test_outputs_follow_time_back_and_forth(kinematics):
    # the internal cache is keyed on time: revisiting an earlier time gives its own values
    system = TrajectorySource(kinematics, CIRCLE)
    context = system.CreateDefaultContext()
    first = _outputs(system, context, 0.3)
    second = _outputs(system, context, 0.8)
    again = _outputs(system, context, 0.3)
    for name in OUTPUTS:
        np.testing.assert_array_equal(again[name], first[name])
        # p_d moves R w 0.5 s = 0.079 m of arc between the two times; every output changes
        assert np.abs(second[name] - first[name]).max() > 1e-3


def test_one_ik_solve_per_time(kinematics):
    counting = CountingKinematics(kinematics)
    system = TrajectorySource(counting, CIRCLE)
    assert counting.ik_calls == 1  # construction evaluates t = 0
    context = system.CreateDefaultContext()
    for i, t in enumerate((0.1, 0.2, 0.35)):
        _outputs(system, context, t)  # all four outputs
        assert counting.ik_calls == 2 + i


# ---------------------------------------------------------------- tabulated on a time grid
GRID = 5e-4  # s, half the paper's 1 ms plant step


class NoBatchPath:
    """CIRCLE without ``evaluate_many``: a user path the source cannot tabulate."""

    def evaluate(self, t):
        return CIRCLE.evaluate(t)


@pytest.mark.parametrize("path", [LINEAR, CIRCLE], ids=["linear", "circle"])
def test_grid_values_equal_direct_values_to_rounding(kinematics, path):
    direct = TrajectorySource(kinematics, path)
    gridded = TrajectorySource(kinematics, path, grid_period_s=GRID)
    c_direct, c_grid = direct.CreateDefaultContext(), gridded.CreateDefaultContext()
    # grid times as the simulator forms them (t0 + h/2, accumulated sums) and, across a batch
    # boundary (k = 2000 at 1 s), plus off-grid times, which are computed directly
    times = [0.0, 0.0005, 0.001 + 0.0005, 0.9995, 1.0, 1.0005, 3 * 0.1 + 0.0005, 7.9995]
    times += [0.00025, 0.123456, 1.0 + 1e-9]
    for t in times:
        a, b = _outputs(direct, c_direct, t), _outputs(gridded, c_grid, t)
        for name in OUTPUTS:
            # a grid time's values come from the batch (the same formulas vectorised, and
            # the grid time k h differs from t by <= 16 ulps): rounding, scaled by the size
            scale = 1.0 + np.abs(a[name]).max()
            np.testing.assert_allclose(b[name], a[name], rtol=0, atol=1e-12 * scale)
    off_grid = _outputs(gridded, c_grid, 0.123456)
    np.testing.assert_array_equal(off_grid["q_d"], joint_reference(kinematics, path, 0.123456)[0])


def test_grid_times_are_solved_in_batches(kinematics):
    counting = CountingKinematics(kinematics)
    system = TrajectorySource(counting, CIRCLE, grid_period_s=GRID)
    context = system.CreateDefaultContext()
    calls = counting.ik_calls
    for k in range(1, 50):
        _outputs(system, context, k * GRID)
    assert counting.ik_calls == calls  # no scalar solve on the grid
    _outputs(system, context, 0.0123456)
    assert counting.ik_calls == calls + 1  # an off-grid time is solved on its own


def test_grid_falls_back_where_the_batch_rejects(kinematics):
    # leaves the workspace at ~0.3 s: the batch marks those rows, and asking for one gives the
    # scalar code's error instead of a tabulated value
    leaving = LinearPath(start=(0.066, 0.16), end=(0.066, 0.40), duration_s=1.0)
    system = TrajectorySource(kinematics, leaving, grid_period_s=GRID)
    context = system.CreateDefaultContext()
    _outputs(system, context, 0.1)
    with pytest.raises(ValueError, match="unreachable"):
        _outputs(system, context, 0.9)


def test_grid_needs_a_positive_period_and_a_batch_path(kinematics):
    for bad in (0.0, -1e-3, math.nan, math.inf):
        with pytest.raises(ValueError, match="grid_period_s"):
            TrajectorySource(kinematics, CIRCLE, grid_period_s=bad)
    counting = CountingKinematics(kinematics)
    system = TrajectorySource(counting, NoBatchPath(), grid_period_s=GRID)
    context = system.CreateDefaultContext()
    calls = counting.ik_calls
    _outputs(system, context, 10 * GRID)
    assert counting.ik_calls == calls + 1  # no evaluate_many: every time solved directly


def d1(f, t, h):
    """Fourth-order central first derivative: error h^4/30 |f^(5)| + ~1.5 eps |f| / h."""
    return (f(t - 2 * h) - 8 * f(t - h) + 8 * f(t + h) - f(t + 2 * h)) / (12 * h)


def d2(f, t, h):
    """Fourth-order central second derivative: error h^4/90 |f^(6)| + ~5 eps |f| / h^2."""
    return (-f(t - 2 * h) + 16 * f(t - h) - 30 * f(t) + 16 * f(t + h) - f(t + 2 * h)) / (12 * h**2)


@pytest.mark.parametrize("path", [LINEAR, CIRCLE], ids=["linear", "circle"])
@pytest.mark.parametrize("t", [0.4, 1.1, 2.75, 6.2])
def test_velocity_and_acceleration_are_derivatives_of_position_output(kinematics, path, t):
    system = TrajectorySource(kinematics, path)
    context = system.CreateDefaultContext()

    def output_at(name):
        def f(s):
            context.SetTime(s)
            return system.GetOutputPort(name).Eval(context).copy()

        return f

    q = output_at("q_d")
    h = 1e-3  # s
    v_d, vdot_d = output_at("v_d")(t), output_at("vdot_d")(t)
    # Bounds as in test_trajectories: on the circle |q^(5)| ~ 3e2 rad/s^5, |q^(6)| ~ 1e3, so the
    # velocity stencil errs by ~1e-11 (truncation) + ~1e-12 (rounding), the acceleration
    # stencil by ~1e-11 + ~1e-8 (rounding of the IK angles over h^2 = 1e-6 s^2).
    np.testing.assert_allclose(d1(q, t, h), v_d, rtol=0, atol=1e-9)
    np.testing.assert_allclose(d2(q, t, h), vdot_d, rtol=0, atol=1e-7)
    # and the task-space output: p_d is the forward kinematics of q_d (closed form, rounding)
    np.testing.assert_allclose(
        kinematics.forward_kinematics(q(t)), output_at("p_d")(t), rtol=0, atol=1e-15
    )


def test_simulator_run_of_the_source(kinematics):
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("source", TrajectorySource(kinematics, CIRCLE))
    loggers = {
        name: LogVectorOutput(source.GetOutputPort(name), builder, publish_period=0.1)
        for name in OUTPUTS
    }
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(1.0)
    context = simulator.get_context()
    assert context.get_time() == 1.0
    for name, logger in loggers.items():
        log = logger.FindLog(context)
        times, data = log.sample_times(), log.data()
        # periodic publishing every 0.1 s, both ends included
        np.testing.assert_allclose(times, np.linspace(0.0, 1.0, 11), rtol=0, atol=1e-14)
        index = OUTPUTS.index(name)
        for k in range(len(times)):
            q_d, v_d, vdot_d = joint_reference(kinematics, CIRCLE, times[k])
            expected = (q_d, v_d, vdot_d, CIRCLE.evaluate(times[k])[0])[index]
            # the logged value is the output at the logged time, bit for bit
            np.testing.assert_array_equal(data[:, k], expected)
    # after half a lap (w t = pi) p_d is at the bottom of the circle
    p_end = loggers["p_d"].FindLog(context).data()[:, -1]
    np.testing.assert_allclose(p_end, [0.066, 0.11], rtol=0, atol=1e-15)


def test_a_sap_run_asks_for_no_time_off_the_grid(monkeypatch):
    """The speed-up holds only if RK3's stage times fall on the h/2 grid: count direct solves."""
    from drake_rbfn.mechanisms.fivebar.kinematics import FiveBarKinematics
    from drake_rbfn.scenario import load_scenario
    from drake_rbfn.simulate import simulate

    calls = {"n": 0}
    direct = FiveBarKinematics.joint_motion

    def counted(self, *args):
        calls["n"] += 1
        return direct(self, *args)

    monkeypatch.setattr(FiveBarKinematics, "joint_motion", counted)
    solved = {}
    for plant in ("sap", "reduced"):
        s = load_scenario("circle_full")
        s.plant.kind, s.duration_s, s.metric_window_start_s = plant, 0.05, 0.0
        calls["n"] = 0
        simulate(s)
        solved[plant] = calls["n"]
    # SAP: every stage time is a grid time, none is solved directly (the one solve is the
    # construction's check of t = 0); the reduced plant's variable steps are not on a grid,
    # so it solves its ~3 stage times per step directly
    assert solved["sap"] == 1 and solved["reduced"] > 100, solved


def test_any_mechanism_is_tabulated_on_the_grid(monkeypatch):
    """PathKinematics.joint_motion_batch: the values of joint_motion time after time, a
    rejected row flagged; and a SAP run of the 3-RRR solves no stage time on its own."""
    from drake_rbfn import load_mechanism
    from drake_rbfn.diagram import make_path
    from drake_rbfn.mechanisms.kinematics import PathKinematics
    from drake_rbfn.scenario import load_scenario
    from drake_rbfn.simulate import simulate

    s = load_scenario("three_rrr_circle_full")
    model, path = load_mechanism(s.mechanism, 1.0), make_path(s)
    t = np.arange(20) * 5e-4
    P, Pd, Pdd = (np.array(a) for a in path.evaluate_many(t))
    P[7] = 10.0  # far outside the workspace
    q, v, a, ok = model.kinematics.joint_motion_batch(P, Pd, Pdd)
    assert ok.tolist() == [k != 7 for k in range(20)]
    fresh = load_mechanism(s.mechanism, 1.0).kinematics
    for k in np.flatnonzero(ok):
        expected = fresh.joint_motion(P[k], Pd[k], Pdd[k])
        for got, want in zip((q[k], v[k], a[k]), expected, strict=True):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * max(1.0, np.abs(want).max()))

    calls = {"direct": 0, "in_batch": False, "tabulated": 0}
    direct, batch = PathKinematics.joint_motion, PathKinematics.joint_motion_batch

    def counted(self, *args):  # a solve of its own, not one of a batch's
        calls["direct"] += not calls["in_batch"]
        return direct(self, *args)

    def batched(self, *args):
        calls["in_batch"] = True
        try:
            out = batch(self, *args)
            calls["tabulated"] += len(out[3])
            return out
        finally:
            calls["in_batch"] = False

    monkeypatch.setattr(PathKinematics, "joint_motion", counted)
    monkeypatch.setattr(PathKinematics, "joint_motion_batch", batched)
    # 50 plant steps, tabulated before the run in one batch: the RBFN controller's RK3 asks
    # for the h/2 grid (100 intervals: 103 times, the ends and two beyond), the
    # computed-torque controller, with no continuous state, for the plant's steps (53 times);
    # before them the path's check solves its 51 samples (1 kHz) as one batch
    for name, tabulated in (("three_rrr_circle_full", 51 + 103),
                            ("three_rrr_circle_ctc", 51 + 53)):
        s = load_scenario(name)
        s.duration_s, s.metric_window_start_s = 0.05, 0.0
        calls.update(direct=0, tabulated=0)
        simulate(s)
        # one direct solve: the construction's check of t = 0; every other time is on the grid
        assert calls["direct"] == 1 and calls["tabulated"] == tabulated, (name, calls)
