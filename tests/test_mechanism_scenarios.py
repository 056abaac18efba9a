"""The 3-RRR and the Delta through the five-bar's pipeline: scenarios, plants, metrics.

Each ready scenario is run for 1 s (metrics over [0.5, 1] s) on both plants. Bounds:

* CTC tracks. The computed-torque error obeys ``edd + Kv ed + Kp e = Ma^-1 dtau`` with
  ``dtau`` the torque the nominal model misses: friction (Fc + Fv |v_a|) and the 10 % COM
  error. The initial error decays with the slow pole ``150 - sqrt(150^2 - 7000) = 25 /s``
  (3e-6 of it left at 0.5 s), so over the window ``|e| <~ |dtau| / (lambda_min(Ma) Kp)``.
  3-RRR: |v_a| <= 1.5 rad/s on the circle, dtau <~ 0.3 + 2.2 x 1.5 + 1 = 4.6 N m,
  lambda_min(Ma) = 0.019 kg m^2: e <~ 0.035 rad at the joints, <~ 7 mm at the 0.2 m links;
  bound 5 mm in x, y (measured ~1.1 mm) and 0.035 rad in phi. Delta: |v_a| ~ 0.6 rad/s,
  dtau <~ 1.6 N m friction + 0.8 N m model error, lambda_min(Ma) = 0.18 kg m^2:
  e <~ 1.9e-3 rad, ~1 mm at the 0.524 m arms; bound 1 mm (measured ~0.3 mm; a nominal model
  without its gravity term Ga^ gives 1.6 mm in z).
* The loop closure on SAP at 1 ms: the target 1e-6 m holds on the 3-RRR (measured ~5e-7 m);
  on the Delta SAP's ball constraints (compliant, regularised) open by ~3e-5 m under its
  gravity and CTC torques of ~50 N m: asserted <= 5e-5 m, the measured value, not the target.
* SAP vs reduced (CTC): both simulate the same robot, so their RMS errors agree within 2 %
  on the 3-RRR; on the Delta SAP's configuration differs from a closed chain by the loop
  gap (~3e-5 m, a tenth of the ~2e-4 m errors), so the difference is bounded by 2 % plus
  SAP's largest gap.
"""

import math

import numpy as np
import pytest

from drake_rbfn import Mechanism, load_mechanism
from drake_rbfn.diagram import build_diagram, make_path
from drake_rbfn.mechanisms.description import load_description
from drake_rbfn.mechanisms.paths import CirclePath, HelixPath, SplinePath
from drake_rbfn.metrics import tracking_metrics
from drake_rbfn.scenario import load_scenario, scenario_from_yaml, validate_scenario
from drake_rbfn.simulate import simulate
from drake_rbfn.systems.trajectory_source import TrajectorySource

DURATION_S = 1.0
WINDOW_S = 0.5
SCENARIOS = ("three_rrr_circle_ctc", "three_rrr_circle_full", "delta_helix_ctc",
             "delta_helix_full")
_RUNS = {}


def short(name: str, kind: str):
    s = load_scenario(name)
    s.plant.kind = kind
    s.duration_s = DURATION_S
    s.metric_window_start_s = WINDOW_S
    return s


def result(name: str, kind: str):
    if (name, kind) not in _RUNS:
        _RUNS[(name, kind)] = simulate(short(name, kind))
    return _RUNS[(name, kind)]


@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("kind", ["sap", "reduced"])
def test_scenario_runs_with_metrics_by_task_coordinate(name, kind):
    r = result(name, kind)
    m = r.metrics
    mechanism = r.scenario.mechanism
    description, _ = load_description(mechanism)
    na, coordinates = len(description.active_joints), tuple(description.task.coordinates)
    assert r.q_a.shape[1] == r.q_d.shape[1] == r.tau.shape[1] == na == 3
    assert r.p.shape[1] == r.p_d.shape[1] == len(coordinates) == 3
    translation = [c for c in coordinates if c != "phi"]
    for key in ("ee_rms_error_m", "ee_max_error_m", "ee_rms_error_full_m", "ee_max_error_full_m"):
        assert list(m[key]) == translation
    if "phi" in coordinates:
        for key in ("ee_rms_error_rad", "ee_max_error_rad", "ee_rms_error_full_rad",
                    "ee_max_error_full_rad"):
            assert list(m[key]) == ["phi"]
    else:
        assert "ee_rms_error_rad" not in m
    assert len(m["joint_rms_error_rad"]) == len(m["peak_torque_Nm"]) == na
    values = [v for key in m if key.startswith("ee_") for v in m[key].values()]
    assert np.all(np.isfinite(values))
    # the logged task coordinates are the plant's (same computation), not the reference's
    model = load_mechanism(mechanism)
    assert np.allclose(r.p[-1], model.end_effector(r.q[-1]), atol=1e-12)
    # the networks keep the error bounded (no divergence): below the 7-9 mm start offset
    assert max(m["ee_rms_error_m"].values()) < 7e-3


# CTC tracking bounds over [0.5, 1] s (module docstring): per translation coordinate (m), phi (rad)
CTC_BOUND = {"three_rrr_circle_ctc": (5e-3, 0.035), "delta_helix_ctc": (1e-3, None)}


@pytest.mark.parametrize("name", sorted(CTC_BOUND))
@pytest.mark.parametrize("kind", ["sap", "reduced"])
def test_ctc_tracks_each_mechanism(name, kind):
    m = result(name, kind).metrics
    bound_m, bound_rad = CTC_BOUND[name]
    assert max(m["ee_rms_error_m"].values()) < bound_m
    if bound_rad is not None:
        assert m["ee_rms_error_rad"]["phi"] < bound_rad


# the largest loop-closure gap on SAP at 1 ms (module docstring)
SAP_GAP_M = {"three_rrr": 1e-6, "delta": 5e-5}


@pytest.mark.parametrize("name", SCENARIOS)
def test_loop_closure_on_sap_and_reduced(name):
    sap, reduced = result(name, "sap"), result(name, "reduced")
    assert sap.metrics["max_loop_closure_error_m"] <= SAP_GAP_M[sap.scenario.mechanism]
    assert reduced.metrics["max_loop_closure_error_m"] < 1e-12  # Newton's closure, ~1e-16 m


@pytest.mark.parametrize("name", sorted(CTC_BOUND))
def test_ctc_sap_and_reduced_agree(name):
    sap, reduced = result(name, "sap"), result(name, "reduced")
    gap = sap.metrics["max_loop_closure_error_m"] if sap.scenario.mechanism == "delta" else 0.0
    for unit in ("m", "rad"):
        a, b = sap.metrics.get(f"ee_rms_error_{unit}"), reduced.metrics.get(f"ee_rms_error_{unit}")
        if a is None:
            continue
        for c in a:
            assert abs(a[c] - b[c]) <= 0.02 * b[c] + (gap if unit == "m" else 0.0), (c, a[c], b[c])


def test_reference_velocities_are_the_derivatives_of_the_reference():
    # v_d = J_x^-1 pdot_d and vdot_d = J_x^-1 (pddot_d - Jdot_x v_d), exact: compare with
    # central differences of q_d and v_d (error O(h^2) ~ 1e-7 of the values at h = 1e-4 s)
    for name in ("three_rrr_circle_ctc", "delta_helix_ctc"):
        s = load_scenario(name)
        model = load_mechanism(s.mechanism)
        source = TrajectorySource(model.kinematics, make_path(s))
        h = 1e-4
        for t in (0.3, 1.1):
            q_m, v_m, _, _ = source.values(t - h)
            q_p, v_p, _, _ = source.values(t + h)
            _, v, vdot, _ = source.values(t)
            scale_v, scale_a = np.abs(v).max(), np.abs(vdot).max()
            assert np.allclose((q_p - q_m) / (2 * h), v, atol=1e-6 * scale_v, rtol=0)
            assert np.allclose((v_p - v_m) / (2 * h), vdot, atol=1e-5 * scale_a, rtol=0)


def test_helix_and_spline_derivatives():
    helix = HelixPath(center=(0.0, 0.0, -1.0), radius_m=0.1, angular_rate_rad_s=math.pi,
                      phase_rad=0.5, pitch=-0.05)
    p, pd, pdd = helix.evaluate(1.0)
    assert p[2] == pytest.approx(-1.0 - 0.05 * 0.5, abs=1e-15)  # half a lap: half the pitch
    assert pd[2] == pytest.approx(-0.05 * math.pi / (2 * math.pi), abs=1e-15)
    P, Pd, Pdd = helix.evaluate_many(np.array([0.2, 1.0]))
    assert np.allclose(P[1], p, atol=1e-15) and np.allclose(Pd[1], pd, atol=1e-15)
    assert np.allclose(Pdd[1], pdd, atol=1e-15)
    points = [[0.0, 0.0, -1.0], [0.1, 0.05, -1.05], [0.0, 0.1, -1.1], [-0.05, 0.0, -1.0]]
    spline = SplinePath(points, [0.0, 0.6, 1.2, 2.0])
    for k, t in enumerate([0.0, 0.6, 1.2, 2.0]):
        assert np.allclose(spline.evaluate(t)[0], points[k], atol=1e-12)
    assert np.allclose(spline.evaluate(0.0)[1], 0.0) and np.allclose(spline.evaluate(2.0)[1], 0.0)
    assert np.allclose(spline.evaluate(2.5)[0], points[-1]) and np.allclose(spline.evaluate(-1)[0],
                                                                            points[0])
    h = 1e-5
    for path in (helix, spline):
        for t in (0.3, 0.9, 1.5):
            p, pd, pdd = path.evaluate(t)
            pm, pdm, _ = path.evaluate(t - h)
            pp, pdp, _ = path.evaluate(t + h)
            assert np.allclose((pp - pm) / (2 * h), pd, atol=1e-8)
            assert np.allclose((pdp - pdm) / (2 * h), pdd, atol=1e-6)
    with pytest.raises(ValueError, match=r"SplinePath.times_s = \[0.0, 0.5, 0.5\]"):
        SplinePath(points[:3], [0.0, 0.5, 0.5])
    # a circle about an axis: (0, 0, 1) is the default x-y circle; a vertical one by differences
    flat = CirclePath(center=(0.0, 0.0, -1.0), radius_m=0.1, angular_rate_rad_s=2.0)
    about_z = CirclePath(center=(0.0, 0.0, -1.0), radius_m=0.1, angular_rate_rad_s=2.0,
                         axis=(0.0, 0.0, 2.0))
    vertical = HelixPath(center=(0.0, 0.0, -1.0), radius_m=0.1, angular_rate_rad_s=2.0,
                         axis=(0.0, 1.0, 0.0), pitch=0.02)
    for t in (0.0, 0.4, 1.3):
        for a, b in zip(flat.evaluate(t), about_z.evaluate(t), strict=True):
            assert np.allclose(a, b, atol=1e-15, rtol=0)
        p, pd, pdd = vertical.evaluate(t)
        assert abs(np.linalg.norm(p - [0.0, p[1], -1.0]) - 0.1) < 1e-15  # on the x-z circle
        assert p[1] == pytest.approx(0.02 * 2.0 * t / (2 * math.pi), abs=1e-15)  # along y
        pm, pdm, _ = vertical.evaluate(t - h)
        pp, pdp, _ = vertical.evaluate(t + h)
        assert np.allclose((pp - pm) / (2 * h), pd, atol=1e-8)
        assert np.allclose((pdp - pdm) / (2 * h), pdd, atol=1e-6)
    with pytest.raises(ValueError, match=r"CirclePath.axis = \(0, 0, 0\)"):
        CirclePath(center=(0.0, 0.0, -1.0), radius_m=0.1, angular_rate_rad_s=1.0, axis=(0, 0, 0))


def test_a_spline_scenario_builds_on_the_delta():
    s = load_scenario("delta_helix_ctc")
    s.trajectory.kind = "spline"
    s.trajectory.waypoints_m = [[0.0, 0.1, -1.0], [0.1, 0.0, -1.05], [0.0, -0.1, -1.1]]
    s.trajectory.waypoint_times_s = [0.0, 1.0, 2.0]
    s.duration_s = 2.5
    handles = build_diagram(s)
    assert np.allclose(handles.path.evaluate(1.0)[0], [0.1, 0.0, -1.05], atol=1e-12)


def test_a_vertical_circle_on_the_delta_and_axis_errors():
    s = load_scenario("delta_helix_ctc")
    s.trajectory.kind = "circle"
    s.trajectory.axis = [0.0, 1.0, 0.0]  # in the x-z plane
    s.trajectory.center_m = [0.0, 0.0, -1.05]
    s.trajectory.radius_m = 0.05
    s.initial_point_m = [0.0, 0.0, -1.0]
    s.duration_s = 2.0
    handles = build_diagram(s)
    p = np.array([handles.path.evaluate(t)[0] for t in np.linspace(0, 2, 9)])
    assert np.allclose(p[:, 1], 0.0, atol=1e-15)
    assert np.allclose(np.hypot(p[:, 0], p[:, 2] + 1.05), 0.05, atol=1e-15)
    s = load_scenario("three_rrr_circle_ctc")
    s.trajectory.axis = [0.0, 0.0, 1.0]
    with pytest.raises(ValueError, match=r"trajectory.axis = \[0.0, 0.0, 1.0\]: needs a task"):
        validate_scenario(s)


def test_orientation_error_is_wrapped_and_kept_apart():
    t = np.linspace(0.0, 1.0, 11)
    p = np.zeros((11, 3))
    p_d = np.zeros((11, 3))
    p[:, 0] = 1e-3  # 1 mm in x
    p[:, 2] = math.pi - 0.01  # phi just below pi; desired just above -pi: 0.02 rad apart
    p_d[:, 2] = -math.pi + 0.01
    q = np.zeros((11, 3))
    m = tracking_metrics(t, p, p_d, q, q, q, window_start_s=0.0, coordinates=("x", "y", "phi"))
    assert m["ee_rms_error_m"] == {"x": pytest.approx(1e-3, rel=1e-12), "y": 0.0}
    assert m["ee_rms_error_rad"]["phi"] == pytest.approx(0.02, rel=1e-9)
    with pytest.raises(ValueError, match="coordinates"):
        tracking_metrics(t, p, p_d, q, q, q, window_start_s=0.0)


def test_models_have_position_and_velocity_indices_apart():
    for name in ("fivebar", "three_rrr", "delta"):
        model = load_mechanism(name)
        assert len(model.active_q_index) == len(model.active_v_index) == model.num_active
        for joint, iq, iv in zip(model.active_joints, model.active_q_index,
                                 model.active_v_index, strict=True):
            j = model.plant.GetJointByName(joint)
            assert (j.position_start(), j.velocity_start()) == (iq, iv)
    assert isinstance(load_mechanism("delta"), Mechanism)


# ---------------------------------------------------------------------------- bad input
def _yaml(text: str):
    return scenario_from_yaml(text)


def test_unknown_mechanism_is_a_one_line_error():
    with pytest.raises(ValueError, match=r"^mechanism = 'tripod': mechanism 'tripod' not found")\
            as error:
        _yaml("mechanism: tripod\n")
    assert "\n" not in str(error.value)


def test_gains_sized_by_the_mechanism():
    s = load_scenario("delta_helix_ctc")
    s.controller.Kp = [7000.0, 7000.0]
    with pytest.raises(ValueError,
                       match=r"controller.Kp = \[7000.0, 7000.0\]: expected one value or 3"):
        validate_scenario(s)
    s = load_scenario("three_rrr_circle_ctc")
    s.initial_point_m = [0.0, 0.05]
    with pytest.raises(ValueError, match=r"initial_point_m = \[0.0, 0.05\]: expected three "
                                         r"finite numbers \(x, y, phi\)"):
        validate_scenario(s)
    s = load_scenario("three_rrr_circle_full")
    s.controller.rbfn.learning_rate_weights = [0.005, 0.005]
    with pytest.raises(ValueError, match=r"learning_rate_weights = \[0.005, 0.005\]: expected 3"):
        validate_scenario(s)
    s = load_scenario("circle_ctc")
    s.trajectory.kind = "helix"
    with pytest.raises(ValueError, match="'helix' needs 3 task coordinates"):
        validate_scenario(s)


def test_unreachable_path_is_a_one_line_error():
    s = short("delta_helix_ctc", "sap")
    s.trajectory.radius_m = 1.5  # the arms (0.524 + 1.244 m) do not reach
    with pytest.raises(ValueError, match=r"^path leaves the workspace at t = 0 s, p = \(.*, 1.5, "
                                         r"-1\) m: delta: task point") as error:
        build_diagram(s)
    assert "\n" not in str(error.value)


def test_diagram_ports_and_animation_sized_by_the_mechanism():
    from drake_rbfn.viz.visualization import desired_path_points, mechanism_points, record_animation

    s = short("delta_helix_ctc", "sap")
    handles = build_diagram(s)
    source = handles.systems["trajectory"]
    assert [source.GetOutputPort(n).size() for n in ("q_d", "v_d", "vdot_d", "p_d")] == [3] * 4
    assert handles.systems["nominal_dynamics"].GetInputPort("q").size() == 3
    path = desired_path_points(handles, samples=5)
    assert path.shape == (5, 3) and np.allclose(path[0], [0.0, 0.1, -1.0], atol=1e-12)
    points = mechanism_points(handles.true_model, handles.initial_state[0])
    centre = points["platform"] + [0.04387862046, 0.0, 0.0]  # the task point in the frame
    assert np.allclose(centre, s.initial_point_m, atol=1e-9)
    s = short("three_rrr_circle_ctc", "reduced")
    s.duration_s, s.metric_window_start_s = 0.2, 0.1
    animation = record_animation(s)
    assert animation.result.p.shape[1] == 3 and len(animation.html) > 10_000
    view = animation.view  # the top-down window (aspect 4:3) holds every body of the start
    for point in mechanism_points(load_mechanism("three_rrr"), animation.result.q[0]).values():
        assert abs(point[1] - view.centre_m[1]) < view.half_height_m
        assert abs(point[0] - view.centre_m[0]) < view.half_height_m * 4 / 3


def test_a_sweep_over_both_new_mechanisms(tmp_path):
    import csv

    from drake_rbfn.cli import main

    spec = tmp_path / "spec.yaml"
    spec.write_text(
        "bases: [three_rrr_circle_ctc, delta_helix_ctc]\n"
        "grid:\n  - path: plant.disturbance.magnitude_Nm\n    values: [0.0]\n"
        "fixed:\n  - path: duration_s\n    value: 0.3\n"
        "  - path: metric_window_start_s\n    value: 0.1\n"
    )
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--workers", "1",
                 "--no-plot"]) == 0
    with open(tmp_path / "out" / "results.csv") as f:
        rows = {row["base"]: row for row in csv.DictReader(f)}
    assert {row["status"] for row in rows.values()} == {"ok"}
    delta, rrr = rows["delta_helix_ctc"], rows["three_rrr_circle_ctc"]
    assert delta["ee_rms_error_m.z"] and not delta["ee_rms_error_rad.phi"]
    assert rrr["ee_rms_error_rad.phi"] and not rrr["ee_rms_error_m.z"]
    rms = [float(delta[f"ee_rms_error_m.{c}"]) for c in "xyz"]
    assert float(delta["ee_rms_error_norm_m"]) == pytest.approx(math.hypot(*rms), rel=1e-12)


def test_a_mechanism_path_is_relative_to_the_scenario_file(tmp_path):
    import shutil

    from drake_rbfn.mechanisms.description import models_dir

    (tmp_path / "robots").mkdir()
    for suffix in (".urdf", ".yaml"):
        shutil.copy(models_dir() / f"three_rrr{suffix}", tmp_path / "robots" / f"mine{suffix}")
    source = scenario_file("three_rrr_circle_ctc").read_text().replace(
        "mechanism: three_rrr", "mechanism: robots/mine.yaml")
    (tmp_path / "case.yaml").write_text(source)
    s = load_scenario(tmp_path / "case.yaml")
    assert s.mechanism == str((tmp_path / "robots" / "mine.yaml").resolve())
    model = load_mechanism(s.mechanism)
    assert isinstance(model, Mechanism) and model.name == "mine"
    handles = build_diagram(s)  # the model's name follows the description's file
    assert handles.true_model.name == "mine"


def scenario_file(name):
    from drake_rbfn.scenario import scenario_dir

    return scenario_dir() / f"{name}.yaml"


def test_spline_waypoints_from_a_csv_file(tmp_path):
    (tmp_path / "pick.csv").write_text(
        "t_s, x, y, z\n0.0, 0.0, 0.1, -1.0\n0.8, 0.1, 0.0, -1.05\n1.6, 0.0, -0.1, -1.1\n")
    source = scenario_file("delta_helix_ctc").read_text().replace(
        "kind: helix", "kind: spline\n  waypoints_csv: pick.csv")
    (tmp_path / "case.yaml").write_text(source)
    s = load_scenario(tmp_path / "case.yaml")
    s.duration_s = 2.0
    path = build_diagram(s).path
    assert np.allclose(path.evaluate(0.8)[0], [0.1, 0.0, -1.05], atol=1e-12)
    assert np.allclose(path.evaluate(1.6)[1], 0.0, atol=1e-12)  # rest at the last waypoint
    (tmp_path / "pick.csv").write_text("t_s, x, y\n0.0, 0.0, 0.1\n1.0, 0.1, 0.0\n")
    with pytest.raises(ValueError, match=r"waypoints_csv '.*pick.csv'\[0\] = \[0.0, 0.1\]: "
                                         r"expected three finite numbers \(x, y, z\)"):
        validate_scenario(s)
    s.trajectory.waypoints_m = [[0.0, 0.1, -1.0], [0.1, 0.0, -1.0]]
    with pytest.raises(ValueError, match="are both given: expected one of them"):
        validate_scenario(s)


def test_cli_simulate_and_diagram_on_the_new_mechanisms(tmp_path, capsys):
    import json

    from drake_rbfn.cli import main

    assert main(["simulate", "three_rrr_circle_ctc", "--duration", "0.6", "--out",
                 str(tmp_path)]) == 0
    line = [x for x in capsys.readouterr().out.splitlines() if "RMS e over window" in x][0]
    assert " mm, y " in line and " mrad;" in line and "phi" in line
    metrics = json.loads((tmp_path / "three_rrr_circle_ctc_metrics.json").read_text())
    assert set(metrics["ee_rms_error_rad"]) == {"phi"}
    series = np.load(tmp_path / "three_rrr_circle_ctc_timeseries.npz")
    assert series["p"].shape[1] == 3 and series["q_a"].shape[1] == 3
    out = tmp_path / "delta.dot"
    assert main(["diagram", "delta_helix_full", "--out", str(out)]) == 0
    assert "RbfnBank" in out.read_text()
