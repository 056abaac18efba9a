"""Input handling of the command line and the library: YAML syntax errors, a plant step above
the explicit friction step's limit, runs that blow up mid-simulation, worker counts < 1."""

import io
import math
import pickle
import re
import subprocess
import sys
import warnings

import numpy as np
import pytest
import yaml

import robots
from drake_rbfn import cli, load_mechanism, load_scenario, load_sweep_spec, simulate
from drake_rbfn.diagram import build_diagram
from drake_rbfn.plants import DisturbanceConfig, FrictionConfig
from drake_rbfn.simulate import SimulationDivergedError
from drake_rbfn.studies.demo import CIRCLE_START, run_pd_demo
from drake_rbfn.studies.sweep import sweep
from drake_rbfn.systems.joint_friction import check_explicit_step, explicit_step_limit_s


def _write(tmp_path, text, name="case.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


# ------------------------------------------------------------------------ YAML syntax errors
@pytest.mark.parametrize(
    "text, line, column, problem",
    [
        # an unclosed flow mapping: found on line 3, where the next key starts
        ("duration_s: 1.0\nplant: {time_step_s: 0.001\ncontroller:\n  kind: ctc\n", 3, 11,
         "expected ',' or '}', but got ':' (while parsing a flow mapping from line 2, column 8)"),
        ("duration_s: 1.0\n  plant: x\n", 2, 8, "mapping values are not allowed here"),
        ("duration_s: \"abc\n", 2, 1, "found unexpected end of stream"),
    ],
)
def test_yaml_syntax_error_names_file_line_and_column(tmp_path, text, line, column, problem):
    path = _write(tmp_path, text)
    expected = f"{path}: YAML syntax error at line {line}, column {column}: {problem}"
    with pytest.raises(ValueError) as info:
        load_scenario(path)
    assert str(info.value).startswith(expected) and "\n" not in str(info.value)
    with pytest.raises(ValueError) as info:  # a sweep spec goes through the same loader
        load_sweep_spec(path)
    assert str(info.value).startswith(expected)


def test_cli_yaml_syntax_error_is_one_line_exit_2(tmp_path):
    path = _write(tmp_path, "duration_s: 1.0\n  plant: x\n")
    for command in (["simulate", str(path), "--out", str(tmp_path)],
                    ["sweep", str(path), "--out", str(tmp_path / "sweep")]):
        proc = subprocess.run([sys.executable, "-m", "drake_rbfn.cli", *command],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.splitlines() == [
            f"drake-rbfn: error: {path}: YAML syntax error at line 2, column 8: "
            "mapping values are not allowed here"]


# ------------------------------------------------------------- the explicit friction step
def test_explicit_step_limit_is_the_linearised_bound():
    # h (Fc / eps + Fv) / lambda = 2 at the limit: 2 * 0.02 / (0.3 / 0.02 + 2.2)
    limit = explicit_step_limit_s(coulomb_Nm=0.3, viscous_Nms=2.2, sign_width_rad_s=0.02,
                                  min_inertia_kgm2=0.02)
    assert limit == pytest.approx(0.04 / 17.2, rel=1e-12)
    assert explicit_step_limit_s(coulomb_Nm=0.0, viscous_Nms=0.0, sign_width_rad_s=0.02,
                                 min_inertia_kgm2=0.02) == math.inf


def test_the_limit_separates_settling_from_chatter_on_the_sap_plant():
    """At rest under a load below Coulomb friction, the SAP plant at 0.9 and 1.1 times the
    limit for Ma at its rest point. Linearised, a step multiplies the velocity's deviation by
    1 - 2 h / limit: -0.8 (decays; over the ~145 steps after 0.3 s, 0.8^145 ~ 1e-14 of the
    ~6e-4 rad/s transient; measured 2e-13 rad/s) and -1.2 (grows until tanh saturates: a
    velocity flipping sign every step; measured jumps of 2e-2 rad/s)."""
    bar = load_mechanism("fivebar")
    lam = np.linalg.eigvalsh(bar.dynamics.mass_matrix(bar.inverse_kinematics(CIRCLE_START)))[0]
    friction = FrictionConfig()
    limit = explicit_step_limit_s(
        coulomb_Nm=friction.coulomb_Nm, viscous_Nms=friction.viscous_Nms,
        sign_width_rad_s=friction.sign_width_rad_s, min_inertia_kgm2=lam)
    load = DisturbanceConfig(magnitude_Nm=[0.01, -0.01], start_time_s=0.0)
    jumps, flips = {}, {}
    for factor in (0.9, 1.1):
        r = run_pd_demo(plant="sap", time_step_s=factor * limit, duration_s=0.5,
                        zero_torque=True, friction=friction, disturbance=load, bar=bar)
        v = r.v[:, r.active_index][r.t > 0.3]
        jumps[factor] = np.abs(np.diff(v, axis=0)).max()
        flips[factor] = np.mean(np.sign(v[1:]) != np.sign(v[:-1]))
    assert jumps[0.9] < 1e-9 and flips[0.9] == 0
    assert jumps[1.1] > 1e-3 and flips[1.1] > 0.5


def test_check_names_the_step_the_limit_and_the_fix():
    Ma = [np.diag([0.02, 0.05]), np.array([[0.03, 0.01], [0.01, 0.03]])]  # lambda_min 0.02
    friction = FrictionConfig()  # Fc 0.3 N m, Fv 2.2 N m s/rad, eps 0.02 rad/s: limit 2.33 ms
    check_explicit_step(2.3e-3, friction, Ma)  # below: no error
    with pytest.raises(ValueError) as info:
        check_explicit_step(5e-3, friction, Ma)
    message = str(info.value)
    assert message.startswith("plant.time_step_s = 0.005 s: the explicit friction step is "
                              "unstable above 0.00233 s (h (Fc/eps + Fv)/lambda_min(Ma) = 4.3 >= 2")
    # the width offered makes 5 ms stable: eps = Fc / (2 lambda / h - Fv) = 0.3 / 5.8
    width = float(re.search(r"sign_width_rad_s > ([0-9.e-]+) rad/s", message).group(1))
    # and the friction scaled to this robot: Fc and Fv x 2 lambda / (h (Fc / eps + Fv)) = 0.465
    assert re.search(r"a friction sized for this robot \(Fc and Fv x < 0.465;", message)
    assert width == pytest.approx(0.3 / 5.8, rel=1e-3)  # printed to 3 digits
    assert explicit_step_limit_s(coulomb_Nm=0.3, viscous_Nms=2.2, sign_width_rad_s=0.3 / 5.8,
                                 min_inertia_kgm2=0.02) == pytest.approx(5e-3, rel=1e-12)
    with pytest.raises(ValueError, match="the viscous part alone is over the limit"):
        check_explicit_step(0.5, friction, Ma)  # h Fv / lambda = 55: no width helps


def test_build_diagram_refuses_a_step_over_the_limit_before_running(tmp_path):
    scenario = load_scenario(_write(tmp_path, "plant: {time_step_s: 0.5}\n"))
    with pytest.raises(ValueError, match=r"plant.time_step_s = 0.5 s: the explicit friction step"
                                         r" is unstable above 0.00179 s .* lambda_min\(Ma\) = "
                                         r"0.0154 kg m\^2"):
        build_diagram(scenario)
    scenario.plant.kind = "reduced"  # continuous: its time step is not used
    build_diagram(scenario)
    # the default circle at 1 ms is within the limit (h (Fc/eps + Fv)/lambda_min = 1.12)
    build_diagram(load_scenario("circle_full"))


def test_cli_step_over_the_limit_is_one_line_exit_2(tmp_path, capsys):
    path = _write(tmp_path, "plant: {time_step_s: 0.5}\n")
    assert cli.main(["simulate", str(path), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "use plant.time_step_s < 0.00179 s" in err[0]


# ------------------------------------------------------------------- a run that blows up
def _blow_up():
    """circle_full with +-300 N m from 0.1 s: the arm is thrown near a serial singularity
    (the kinematics raise at ~0.15 s); 0.6 s."""
    s = load_scenario("circle_full")
    s.duration_s, s.metric_window_start_s = 0.6, 0.0
    s.plant.disturbance.magnitude_Nm = [300.0, -300.0]
    s.plant.disturbance.start_time_s = 0.1
    return s


def test_a_run_that_blows_up_reports_where_it_diverged():
    s = _blow_up()
    with pytest.raises(SimulationDivergedError) as info:
        simulate(s)
    error = info.value
    assert isinstance(error, RuntimeError)
    assert re.fullmatch(r"diverged at t = 0\.15 s \(end-effector error 0\.0689 m\); then "
                        r"ValueError: active angles .* singularity .*", str(error))
    assert 0.1 < error.time_s < 0.6 and "singularity" in error.cause
    # the time and the error are the last logged state's (the step that reaches 0.15 s is the
    # one the kinematics fail on): the same run to 0.149 s, its error extrapolated one log
    # period (1 ms). The error grows by ~0.47 mm per ms there and its growth changes by
    # ~0.02 mm per ms; 0.1 mm tells a sample off (or the path at another time) from the right one.
    assert error.time_s == pytest.approx(0.15, abs=1e-12)
    s.duration_s = 0.149
    good = simulate(s)
    e = np.linalg.norm(good.p - good.p_d, axis=1)
    assert good.t[-1] == pytest.approx(0.149, abs=1e-12)
    assert abs(error.ee_error_m - (2 * e[-1] - e[-2])) < 1e-4
    again = pickle.loads(pickle.dumps(error))  # from worker processes
    assert str(again) == str(error) and again.time_s == error.time_s


def test_a_sweep_records_the_blow_up_as_diverged(tmp_path):
    spec = load_sweep_spec(_write(tmp_path, """\
bases: [circle_full]
fixed:
  - {path: duration_s, value: 0.6}
  - {path: metric_window_start_s, value: 0.3}
  - {path: plant.disturbance.start_time_s, value: 0.1}
grid:
  - {path: plant.disturbance.magnitude_Nm, values: [[300.0, -300.0]]}
""", "spec.yaml"))
    (row,) = sweep(spec).rows  # checked every 0.1 s: at 0.1 s fine, blown up before 0.2 s
    assert row["status"] == "diverged" and row["t_reached_s"] == 0.15
    assert row["error"].startswith("diverged at t = 0.15 s (end-effector error 0.0689 m); then")


def test_cli_blow_up_is_one_line_exit_1(tmp_path, capsys):
    path = _write(tmp_path, """\
duration_s: 0.6
metric_window_start_s: 0.0
plant: {disturbance: {magnitude_Nm: [300.0, -300.0], start_time_s: 0.1}}
""")
    assert cli.main(["simulate", str(path), "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err.splitlines()
    # the 300 N m were warned of before the run (one line), the divergence is one line
    assert len(err) == 2 and err[1].startswith("drake-rbfn: error: diverged at t = 0.15 s")
    assert err[0].startswith("warning: TorqueScaleWarning: case: plant.disturbance.magnitude_Nm"
                             " = 300 is 293 x the paper's 1"), err[0]


# --------------------------------------------------------------------------- worker counts
@pytest.mark.parametrize(
    "command, expected",
    [
        (["reproduce", "--jobs", "0"], "--jobs 0: expected at least 1"),
        (["reproduce", "--jobs", "-2"], "--jobs -2: expected at least 1"),
        (["compare", "--jobs", "0"], "--jobs 0: expected at least 1"),
        (["sweep", "mismatch", "--workers", "0"], "--workers 0: expected at least 1"),
    ],
)
def test_worker_counts_below_one_are_refused(command, expected, tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main([*command, "--out", str(out)]) == 2
    assert capsys.readouterr().err.splitlines() == [f"drake-rbfn: error: {expected}"]
    assert not out.exists()  # nothing ran



# ------------------------------------------------------------------- the bad-input list
# Every bad input a user may give, run as the command line runs it: one line on stderr naming
# the field (or option), the value and what was expected, exit status 2, nothing written.
# Each entry: (files to write: name -> text, the command, a regular expression of the line
# after "drake-rbfn: error: "). {tmp} in a command or a file is the test's folder.
SCENARIO = "circle_ctc.yaml"  # a copy of the packaged scenario, then the bad line
BAD_INPUTS = [
    # an empty file is a mistake, not a run of every default
    ({"case.yaml": ""}, ["simulate", "case.yaml"],
     r"case\.yaml: the file is empty: expected a scenario$"),
    # a string where a number is expected: the field, not Python's float()
    ({"case.yaml": "sensors: {position_noise_rad: lots}\n"}, ["simulate", "case.yaml"],
     r"case\.yaml: sensors\.position_noise_rad = 'lots': expected a number or a list of "
     r"numbers$"),
    ({"case.yaml": "duration_s: ten\n"}, ["simulate", "case.yaml"],
     r"case\.yaml: duration_s = 'ten': expected a number$"),
    ({"case.yaml": "controller: ctc\n"}, ["simulate", "case.yaml"],
     r"case\.yaml: controller = 'ctc': expected a mapping of keys$"),
    ({"case.yaml": "controler: {kind: ctc}\n"}, ["simulate", "case.yaml"],
     r"case\.yaml: controler is not a key of a scenario \(expected name, profile, mechanism, "
     r"trajectory, .*\)$"),
    ({"case.yaml": "sensors: {delay_samples: 1.5}\n"}, ["simulate", "case.yaml"],
     r"case\.yaml: sensors\.delay_samples = 1\.5: expected an integer$"),
    ({"case.yaml": "controller: {rbfn: {bias_unit: 3}}\n"}, ["simulate", "case.yaml"],
     r"case\.yaml: controller\.rbfn\.bias_unit = 3: expected true or false$"),
    # per-joint fields: one value for all joints, or one per joint; else said in one line
    ({"case.yaml": "controller: {Kp: [1.0, 2.0, 3.0]}\n"}, ["simulate", "case.yaml"],
     r"controller\.Kp = \[1\.0, 2\.0, 3\.0\]: expected one value or 2 \(one per actuated "
     r"joint of fivebar\)$"),
    ({"case.yaml": "actuators: {torque_limit_Nm: -1}\n"}, ["simulate", "case.yaml"],
     r"actuators\.torque_limit_Nm = \[-1\.0\]: expected one value or 2 \(one per actuated "
     r"joint\), each > 0 \(\.inf for no limit; empty: the URDF's\)$"),
    ({"case.yaml": "plant: {disturbance: {magnitude_Nm: [1, 2, 3]}}\n"},
     ["simulate", "case.yaml"],
     r"plant\.disturbance\.magnitude_Nm = \[1\.0, 2\.0, 3\.0\]: expected two finite numbers "
     r"\(or one for all joints\)$"),
    ({"case.yaml": "sensors: {velocity_filter_hz: [-5]}\n"}, ["simulate", "case.yaml"],
     r"sensors\.velocity_filter_hz = \[-5\.0\]: expected one value or 2 \(one per active "
     r"joint\), each >= 0$"),
    # periods
    ({"case.yaml": "controller: {sample_period_s: 0.0015}\n"}, ["simulate", "case.yaml"],
     r"controller\.sample_period_s = 0\.0015 s: expected a multiple of the SAP plant's step "
     r"plant\.time_step_s = 0\.001 s$"),
    ({"case.yaml": "log_period_s: 0\n"}, ["simulate", "case.yaml"],
     r"log_period_s = 0\.0: expected finite value\(s\) > 0$"),
    # names and files
    ({}, ["simulate", "circle_fulll"],
     r"scenario 'circle_fulll' not found: expected a YAML path or one of .*circle_full.*$"),
    ({}, ["simulate", "circle_ctc", "--profile", "hardwar"],
     r"profile 'hardwar' not found: expected a YAML path or one of hardware, hardware_observer$"),
    ({"fast.yaml": "actuators: {torque_limt_Nm: 5}\n"},
     ["simulate", "circle_ctc", "--profile", "fast.yaml"],
     r"fast\.yaml: actuators\.torque_limt_Nm is not a key of actuators \(expected "
     r"torque_limit_Nm, bandwidth_hz\)$"),
    ({}, ["compare", "--tuned", "{tmp}/MISSING_DIR"],
     r"--tuned .*MISSING_DIR: the folder does not exist: expected the --out folder of a "
     r"finished drake-rbfn tune \(with best\.yaml and tuning\.json\)$"),
    ({}, ["compare", "--cases", "circle_ctc,nosuch"],
     r"scenario 'nosuch' not found: expected a YAML path or one of .*$"),
    # specs
    ({"spec.yaml": "bases: [circle_ctc]\ngrid: [{path: plant.com_scale, values: [fast]}]\n"},
     ["sweep", "spec.yaml", "--dry-run"],
     r"plant\.com_scale = 'fast': expected float.*$"),
    ({"spec.yaml": "base: circle_ctc\nparameters: [{path: controller.Kp, low: 2, high: 1}]\n"},
     ["tune", "spec.yaml"], r".*controller\.Kp.* low < high.*$"),
    # mechanism init
    ({"broken.urdf": "<robot name='x'><link name='a'></robot>"},
     ["mechanism", "init", "broken.urdf", "--active", "a1,a2", "--task", "a"],
     r"broken\.urdf: Drake cannot parse it: .*$"),
    ({}, ["mechanism", "init", "{foreign}", "--active", "motor_left,motr", "--task", "rod_left"],
     r"--active names 'motr', not a moving joint of foreign_fivebar\.urdf \(joints: .*\)$"),
    ({}, ["mechanism", "init", "{foreign}", "--active", "motor_left,motor_right", "--task",
          "rod"], r"--task names body 'rod', not a link of foreign_fivebar\.urdf \(links: .*\)$"),
]


def _type_errors():
    """One wrong-typed value for every field of the scenario, sweep-spec and tuning-spec
    schemas, so the list grows with each field added: (files, command, expected line)."""
    from drake_rbfn.mechanisms.description import _fields
    from drake_rbfn.scenario import Scenario
    from drake_rbfn.studies.sweep.spec import SweepSpec
    from drake_rbfn.studies.tune import TuneSpec

    wrong = {float: "lots", int: 1.5, bool: 3, str: [1, 2]}

    def leaves(schema, where=""):
        for key, kind in _fields(schema).items():
            name = f"{where}.{key}" if where else key
            if _fields(kind) is not None:
                yield from leaves(kind, name)
            else:
                yield name, kind

    cases = []
    for schema, command in ((Scenario, ["simulate"]), (SweepSpec, ["sweep"]),
                            (TuneSpec, ["tune"])):
        for name, kind in leaves(schema):
            value = wrong.get(kind, "lots")  # a list: a string is no list
            data = value
            for part in reversed(name.split(".")):
                data = {part: data}
            cases.append(({"typed.yaml": yaml.safe_dump(data)}, [*command, "typed.yaml"],
                          f"typed\\.yaml: {re.escape(name)} = {re.escape(repr(value))}: "
                          "expected .+$"))
    return cases


@pytest.mark.parametrize(("files", "command", "line"), BAD_INPUTS + _type_errors(),
                         ids=lambda v: None)
def test_every_bad_input_is_one_line_naming_field_value_and_expectation(
        files, command, line, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    argv = [c.replace("{tmp}", str(tmp_path)).replace(
        "{foreign}", str(robots.FOREIGN_FIVEBAR)) for c in command]
    if argv[0] in ("sweep", "tune", "compare"):
        argv += ["--out", str(tmp_path / "out")]
    if argv[0] == "simulate":  # were it to run after all: briefly
        argv += ["--duration", "0.01", "--out", str(tmp_path / "out")]
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("drake-rbfn: error: "), err[0]
    assert re.match(line, err[0].removeprefix("drake-rbfn: error: ")), err[0]
    assert not (tmp_path / "out").exists()  # nothing ran, nothing written


# ---------------------------------------------------------------- warnings, one line each
def test_warnings_are_one_line_each_and_repeats_are_grouped():
    """Whitespace collapsed, the category named when it is not UserWarning, a repeat not
    printed again; two warnings that differ only at their end are two."""
    from drake_rbfn.simulate import TorqueSaturationWarning

    stream = io.StringIO()
    long = "robot.urdf: 5 visuals not found: link 'a' mesh meshes/a.stl, link 'b' mesh "
    saturated = "case: the torque saturated"
    with cli.WarningLines(stream):
        for message, category in [
            *[(long + "meshes/b.stl", UserWarning)] * 3,
            (long + "meshes/c.stl", UserWarning),
            ("a second,\n    distinct warning", UserWarning),
            (saturated, TorqueSaturationWarning), (saturated, TorqueSaturationWarning),
            (saturated, UserWarning),  # another category: another warning
        ]:
            warnings.warn(message, category, stacklevel=1)
    assert stream.getvalue().splitlines() == [
        f"warning: {long}meshes/b.stl",
        f"warning: {long}meshes/c.stl",
        "warning: a second, distinct warning",
        "warning: TorqueSaturationWarning: case: the torque saturated",
        "warning: case: the torque saturated",
    ]
    with warnings.catch_warnings(record=True) as caught:  # the filters are restored
        warnings.simplefilter("always")
        warnings.warn("after", stacklevel=1)
    assert [str(w.message) for w in caught] == ["after"]


def test_a_run_s_warnings_are_lines_not_python_s_two(tmp_path, capsys):
    """A robot whose four visual meshes are missing and whose torque saturates (1 N m; the
    circle's start needs ~19 N m): 0.05 s print two warning lines, no line of source."""
    urdf = re.sub(r'<box size="[^"]*"/>', lambda m: '<mesh filename="meshes/part.stl"/>',
                  robots.FIVEBAR_URDF)
    description = robots.write_robot(tmp_path, "meshless", urdf, robots.FIVEBAR_YAML)
    case = _write(tmp_path, f"mechanism: {description}\nduration_s: 0.05\n"
                  "metric_window_start_s: 0.0\nactuators: {torque_limit_Nm: 1}\n"
                  "plant: {friction: {coulomb_Nm: 0.3, viscous_Nms: 2.2}, "
                  "disturbance: {magnitude_Nm: 1.0}}\n")
    assert cli.main(["simulate", str(case), "--out", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2, err
    assert re.fullmatch(r"warning: meshless\.urdf: 4 visuals not found: link 'link11' mesh "
                        r"meshes/part\.stl, .*, link 'link22' mesh meshes/part\.stl \(the "
                        r"folder '.*meshes' does not exist\); those visuals are dropped", err[0]), \
        err[0]
    assert err[1].startswith("warning: TorqueSaturationWarning: case: the torque saturated on "
                             "a1 "), err[1]
