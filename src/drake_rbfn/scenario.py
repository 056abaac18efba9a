"""Simulation cases as typed dataclasses, loaded from YAML with ``pydrake.common.yaml``.

(No ``from __future__ import annotations`` here: the YAML loader needs real field types.)

A scenario file gives only what differs from the defaults below; unknown keys are an error.
The paper's six cases live in ``scenarios/*.yaml`` (installed with the package):

    linear_ctc, linear_weights, linear_full, circle_ctc, circle_weights, circle_full
    (+ linear_full_printed_start: the linear case from the start point as printed, see
    docs/scenario.md#linear-path; linear_rbfn_tuned, circle_rbfn_tuned: networks on the desired
    motion with the gradient law, see their comments)

``load_scenario("circle_full")`` or ``load_scenario("path/to/case.yaml")``.
"""


import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump_typed
from pydrake.systems.analysis import SimulatorConfig

from .mechanisms.description import (
    MechanismDescription,
    load_description,
    load_typed,
    yaml_syntax,
)
from .plants import PLANT_KINDS, ActuatorConfig, DisturbanceConfig, FrictionConfig
from .station import SensorsConfig
from .systems.joint_observer import EstimatorConfig
from .systems.rbfn_bank import RbfnConfig
from .systems.slotine_li import SlotineLiConfig

TRAJECTORY_KINDS = ("linear", "circle", "helix", "spline")
CONTROLLER_KINDS = ("ctc", "rbfn_weights", "rbfn_full", "slotine_li")
PAPER_CASES = (
    "linear_ctc",
    "linear_weights",
    "linear_full",
    "circle_ctc",
    "circle_weights",
    "circle_full",
)


@dataclass
class TrajectoryConfig:
    """The desired path in the mechanism's task coordinates (m; the 3-RRR's phi in rad).

    Points have one value per task coordinate: (x, y) for the five-bar, (x, y, phi) for the
    3-RRR, (x, y, z) for the Delta.
    """

    kind: str = "circle"  # "linear" (quintic timing), "circle", "helix" or "spline"
    # linear
    start_m: list[float] = field(default_factory=lambda: [0.04, 0.2])  # m
    end_m: list[float] = field(default_factory=lambda: [0.088, 0.136])  # m
    travel_time_s: float = 8.0  # s, quintic time scaling over [0, travel_time]
    # circle (in x, y; a third coordinate held at the centre's) and helix
    center_m: list[float] = field(default_factory=lambda: [0.066, 0.16])  # m
    radius_m: float = 0.05  # m
    angular_rate_rad_s: float = math.pi  # rad/s
    phase_rad: float = math.pi / 2  # rad, angle of p_d(0) about the centre
    # circle and helix on an (x, y, z) task: the normal of the circle's plane (and the helix's
    # axis); empty: the x-y plane, the third coordinate held (circle) or moving (helix)
    axis: list[float] = field(default_factory=list)
    # helix: the circle, its third coordinate moving by pitch per lap (m/lap; phi: rad/lap)
    pitch_m: float = 0.0
    # spline: C2 cubic spline through the waypoints (one point each) reached at the times,
    # rest to rest, held before the first and after the last (trajectories.SplinePath)
    waypoints_m: list[list[float]] = field(default_factory=list)
    waypoint_times_s: list[float] = field(default_factory=list)  # s, strictly increasing
    # or a CSV file of them (relative to the scenario file): a header line, then one row a
    # waypoint, "t_s, x, y[, z | phi]" (time, then one value per task coordinate)
    waypoints_csv: str = ""
    # path speed f > 0: the same path run f times as fast, p_f(t) = p_1(f t) (the circle's
    # angular rate x f, the line's travel time / f). duration_s, the simulated time, is not
    # changed: to run the same motion time-scaled, set duration_s / f with it (the robustness
    # sweep does, scenarios/sweeps/robustness.yaml)
    speed_factor: float = 1.0


@dataclass
class DesignConfig:
    """Gains from a closed-loop bandwidth, sized by the nominal model's inertia.

    With ``bandwidth_rad_s`` = omega > 0 the diagram sets (per active joint) computed torque's
    ``Kp = omega^2`` and ``Kv = 2 zeta omega`` (its error obeys ``edd + Kv ed + Kp e = 0``
    whatever the inertia), and the sliding controllers' ``Lambda = omega`` and
    ``K_i = omega * mean(Ma_ii)`` over the path (``Ma rdot = -K r`` then decays at ~omega too: a
    double pole at omega, critically damped, on any robot's scale). The resolved gains are
    written into the run's scenario. 0 (the default): the gains as given.

    With ``phase_margin_deg`` > 0 instead (a sampled controller), the gains are designed for
    the loop they run in (:mod:`drake_rbfn.loop_design`, ``drake-rbfn design``): each joint's
    discrete-time loop with the sample period, the delay, the velocity estimate and the current
    loop, over the joint's inertia range along the path; the highest bandwidth omega whose
    gains keep the margins (computed torque's ``Kp = omega^2``, ``Kv = 2 zeta omega``; the
    sliding controllers' ``K Lambda / Ma = omega^2`` with the damping ratio zeta >= 1, zeta =
    1 the double pole above), and the adaptation's rates bounded so that the loop keeps them
    with the adaptation in it (``adaptation``).
    """

    bandwidth_rad_s: float = 0.0  # rad/s, omega; 0: off
    damping_ratio: float = 1.0  # zeta of computed torque's error dynamics (the margin design:
    # of every controller's pair; >= 1 for the sliding controllers)
    phase_margin_deg: float = 0.0  # deg, the margin the designed loop keeps; 0: off
    gain_margin_db: float = 0.0  # dB, the gain margin it keeps too (0: none asked)
    # bound the adaptation rates (Slotine-Li's Gamma, the network's learning rates) so that the
    # loop keeps the margins with the adaptation's integral action in it
    adaptation: bool = True
    # the share of phase_margin_deg the adaptation may take: the feedback gains are designed
    # for phase_margin_deg x (1 + this), the rates bounded to keep phase_margin_deg
    adaptation_share: float = 0.2


@dataclass
class ControllerConfig:
    """Which controller and its gains (per active joint)."""

    kind: str = "rbfn_full"  # "ctc", "rbfn_weights", "rbfn_full" or "slotine_li"
    nominal_com_scale: float = 0.9  # nominal model: every COM distance x this factor
    Kp: list[float] = field(default_factory=lambda: [7000.0, 7000.0])  # 1/s^2, CTC (eq 57)
    Kv: list[float] = field(default_factory=lambda: [300.0, 300.0])  # 1/s, CTC (eq 57)
    Lambda: list[float] = field(default_factory=lambda: [6.0, 6.0])  # 1/s, r = edot + Lambda e
    K: list[float] = field(default_factory=lambda: [15.0, 15.0])  # N m s/rad, tau_PD = -K r
    # the gains above from a bandwidth and the robot's inertia instead (leave them unset then)
    design: DesignConfig = field(default_factory=DesignConfig)
    # s, 0: a continuous controller (its adaptive states integrated with error control); > 0:
    # sampled, inputs read and torque held over each period, adaptive states stepped once a
    # period (forward Euler of the same law; controller.py). On the SAP plant a multiple of
    # plant.time_step_s
    sample_period_s: float = 0.0
    # the velocity estimate (and delay prediction) of a sampled controller; default the
    # filtered difference (systems/joint_observer.py, docs/hardware.md)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    rbfn: RbfnConfig = field(default_factory=RbfnConfig)
    slotine_li: SlotineLiConfig = field(default_factory=SlotineLiConfig)  # kind slotine_li


@dataclass
class PlantConfig:
    """The simulated (true) plant."""

    kind: str = "sap"  # "sap" (discrete MultibodyPlant) or "reduced" (continuous)
    time_step_s: float = 1e-3  # s, SAP step (ignored by the reduced plant)
    com_scale: float = 1.0  # true model's COM distances x this factor (1 = the URDF)
    friction: FrictionConfig = field(default_factory=FrictionConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)


@dataclass
class Scenario:
    """One simulation case."""

    name: str = ""  # defaults to the file's stem
    # the profile applied on top of the file (scenarios/profiles/NAME.yaml), "" for none; a
    # record: its values are in the fields below
    profile: str = ""
    # models/NAME.yaml (fivebar, three_rrr, delta) or a mechanism description's path
    # (relative to the scenario file)
    mechanism: str = "fivebar"
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    # task coordinates (m; phi rad) of the start, at rest
    initial_point_m: list[float] = field(default_factory=lambda: [0.071, 0.215])
    duration_s: float = 10.0  # s
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    # the torque limits and current loops in front of the plant (default: the URDF's limits)
    actuators: ActuatorConfig = field(default_factory=ActuatorConfig)
    # the joint sensors the controller reads (default: ideal)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    simulator: SimulatorConfig = field(default_factory=SimulatorConfig)
    log_period_s: float = 1e-3  # s, sampling of the logged signals (the plant rate)
    parameter_log_period_s: float = 1e-2  # s, sampling of the RBFN parameters
    metric_window_start_s: float = 0.5  # s, metrics over [this, duration] (and over [0, T])


def scenario_dir() -> Path:
    return Path(str(resources.files("drake_rbfn") / "scenarios"))


def scenario_names() -> list[str]:
    return sorted(p.stem for p in scenario_dir().glob("*.yaml"))


def load_scenario(name_or_path: str | Path, *, profile: str | Path | None = None) -> Scenario:
    """Load a scenario by name (``scenarios/NAME.yaml``) or from a YAML file path.

    ``profile`` (a name in ``scenarios/profiles/``, e.g. ``"hardware"``, or a YAML path) is
    applied on top: the fields it gives replace the scenario's (:func:`apply_profile`).
    Raises ``ValueError`` with a one-line message for a missing file, unknown keys, wrong
    types or invalid values.
    """
    scenario, path = load_named_yaml(Scenario, name_or_path, scenario_dir(), "scenario")
    if not scenario.name:
        scenario.name = path.stem
    mechanism = Path(scenario.mechanism)
    if mechanism.suffix and not mechanism.is_absolute() and (path.parent / mechanism).exists():
        # a description path is relative to the scenario file, and so is a waypoint file
        scenario.mechanism = str((path.parent / mechanism).resolve())
    csv = Path(scenario.trajectory.waypoints_csv)
    if scenario.trajectory.waypoints_csv and not csv.is_absolute() and (
            path.parent / csv).exists():
        scenario.trajectory.waypoints_csv = str((path.parent / csv).resolve())
    _require_plant_loads(scenario, path)
    if profile:
        scenario = apply_profile(scenario, profile)
    validate_scenario(scenario)
    return scenario


def shorten(scenario: Scenario, duration_s: float) -> None:
    """Run ``scenario`` for ``duration_s``; a metric window that would start at or after the
    end starts at half of it instead."""
    scenario.duration_s = duration_s
    if scenario.metric_window_start_s >= duration_s:
        scenario.metric_window_start_s = duration_s / 2


def profile_dir() -> Path:
    return scenario_dir() / "profiles"


def apply_profile(scenario: Scenario, profile: str | Path, _seen: tuple = ()) -> Scenario:
    """``scenario`` with the profile's fields set (the rest kept): a partial scenario YAML,
    ``scenarios/profiles/NAME.yaml`` or a path, loaded onto it as defaults (pydrake's
    ``yaml_load_typed(defaults=...)``, the pattern of Drake's hardware_sim). A profile may
    build on another: its own ``profile: NAME`` is applied first. The result records the
    profile's name in ``profile``."""
    name = str(profile)
    path = Path(name) if Path(name).suffix else profile_dir() / f"{name}.yaml"
    if not path.exists():
        names = ", ".join(sorted(p.stem for p in profile_dir().glob("*.yaml")))
        raise ValueError(f"profile {name!r} not found: expected a YAML path or one of {names}")
    if path.resolve() in _seen:
        raise ValueError(f"profile {name!r} builds on itself (through {[p.stem for p in _seen]})")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise ValueError(f"{path}: {yaml_syntax(error)}") from None
    if isinstance(data, dict) and data.get("profile"):  # the profile it builds on, first
        scenario = apply_profile(scenario, data["profile"], (*_seen, path.resolve()))
    try:
        loaded = load_typed(Scenario, path=path, root="a profile",
                            defaults=scenario_from_yaml(scenario_to_yaml(scenario),
                                                        validate=False))
    except yaml.YAMLError as error:
        raise ValueError(f"{path}: {yaml_syntax(error)}") from None
    except ValueError as error:
        raise ValueError(f"{path.name}: {error}") from None
    loaded.profile = path.stem
    return loaded


PAPER_MECHANISM = "fivebar"
"""The mechanism whose numbers the friction and disturbance defaults are (the paper's)."""


def _require_plant_loads(scenario: Scenario, path: Path) -> None:
    """A scenario file for another mechanism must state its friction and disturbance: their
    defaults (N m) are the paper five-bar's, a 1 kg robot's, and would be silently wrong on a
    robot of another scale."""
    if Path(scenario.mechanism).stem == PAPER_MECHANISM:
        return
    raw = yaml.safe_load(path.read_text()) or {}
    plant = raw.get("plant") or {}
    missing = [
        f"plant.{section}.{key}"
        for section, keys in (("friction", ("coulomb_Nm", "viscous_Nms")),
                              ("disturbance", ("magnitude_Nm",)))
        for key in keys
        if key not in (plant.get(section) or {})
    ]
    if missing:
        f, d = FrictionConfig(), DisturbanceConfig()
        raise ValueError(
            f"{path.name}: {', '.join(missing)} not given: the defaults (Fc = {f.coulomb_Nm:g} "
            f"N m, Fv = {f.viscous_Nms:g} N m s/rad, d = {d.magnitude_Nm} N m) are the paper "
            f"five-bar's; state them for mechanism {Path(scenario.mechanism).stem!r} (0 for none)"
        )


def load_named_yaml(schema, name_or_path, folder: Path, what: str, *, text: str | None = None):
    """``(object, path)``: an instance of the dataclass ``schema`` from YAML.

    ``name_or_path`` is a file path or the stem of a file in ``folder``; with ``text`` the YAML
    is read from that string instead (path None). Unknown keys, wrong types, a missing file
    raise a one-line ``ValueError`` naming the file and the field.
    """
    path = None
    if text is None:
        path = Path(name_or_path)
        if not path.suffix:
            candidate = folder / f"{name_or_path}.yaml"
            if not candidate.exists():
                names = ", ".join(sorted(p.stem for p in folder.glob("*.yaml")))
                raise ValueError(
                    f"{what} {str(name_or_path)!r} not found: expected a YAML path or one of "
                    f"{names}"
                )
            path = candidate
        if not path.exists():
            raise ValueError(f"{what} file {str(path)!r} does not exist")
    try:
        loaded = load_typed(schema, path=path, text=text, root=f"a {what}")
    except yaml.YAMLError as error:  # a syntax error (pydrake reads the YAML with PyYAML)
        raise ValueError(f"{path or 'YAML text'}: {yaml_syntax(error)}") from None
    except ValueError as error:
        raise ValueError(f"{path.name}: {error}" if path else str(error)) from None
    return loaded, path


def scenario_to_yaml(scenario: Scenario) -> str:
    """The scenario as YAML text (every field); :func:`scenario_from_yaml` reads it back."""
    return yaml_dump_typed(scenario)


def scenario_from_yaml(text: str, *, validate: bool = True) -> Scenario:
    """A scenario from YAML text (as written by :func:`scenario_to_yaml`), validated."""
    scenario, _ = load_named_yaml(Scenario, None, scenario_dir(), "scenario", text=text)
    if validate:
        validate_scenario(scenario)
    return scenario


def paper_scenarios() -> dict[str, Scenario]:
    """The paper's six cases, keyed by name."""
    return {name: load_scenario(name) for name in PAPER_CASES}


def _positive(value, where: str) -> None:
    values = np.atleast_1d(np.asarray(value, dtype=float))
    if values.size == 0 or not np.all(np.isfinite(values)) or np.any(values <= 0):
        raise ValueError(f"{where} = {value!r}: expected finite value(s) > 0")


_COUNT = {1: "one", 2: "two", 3: "three", 4: "four", 5: "five", 6: "six"}


def _sized(value, n: int, where: str, what: str = "") -> None:
    values = np.asarray(value, dtype=float)
    if values.shape != (n,) or not np.all(np.isfinite(values)):
        raise ValueError(
            f"{where} = {value!r}: expected {_COUNT.get(n, n)} finite numbers{what}"
        )


def spline_waypoints(t: TrajectoryConfig) -> tuple[list[list[float]], list[float]]:
    """``(waypoints, times)`` of a spline path: ``waypoints_m`` and ``waypoint_times_s``, or
    the rows of ``waypoints_csv`` (one-line ``ValueError`` for a missing or malformed file)."""
    if not t.waypoints_csv:
        return [list(p) for p in t.waypoints_m], list(t.waypoint_times_s)
    if len(t.waypoints_m) > 0 or len(t.waypoint_times_s) > 0:
        raise ValueError(
            f"trajectory.waypoints_csv = {t.waypoints_csv!r} and waypoints_m / waypoint_times_s "
            "are both given: expected one of them"
        )
    path = Path(t.waypoints_csv)
    if not path.exists():
        raise ValueError(f"trajectory.waypoints_csv = {t.waypoints_csv!r}: no such file")
    try:
        rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as error:
        raise ValueError(
            f"trajectory.waypoints_csv = {t.waypoints_csv!r}: {' '.join(str(error).split())} "
            "(expected a header line, then rows 't_s, x, y[, z | phi]')"
        ) from None
    return rows[:, 1:].tolist(), rows[:, 0].tolist()


def resolve_mechanism(mechanism: str) -> tuple[MechanismDescription, Path]:
    """``(description, its file)`` of a scenario's ``mechanism`` (a name in ``models/`` or a
    description's path); a one-line ``ValueError`` naming the value for an unknown one."""
    try:
        return load_description(mechanism)
    except ValueError as error:
        raise ValueError(f"mechanism = {str(mechanism)!r}: {error}") from None


PER_JOINT_FIELDS = (
    "controller.Kp", "controller.Kv", "controller.Lambda", "controller.K",
    "controller.rbfn.learning_rate_weights", "controller.rbfn.learning_rate_centres",
    "controller.rbfn.learning_rate_sigmas", "plant.disturbance.magnitude_Nm",
)
"""The per-joint lists that :func:`validate_scenario` fills from one value (the sensors' and
actuators' lists take one value for all joints where they are used)."""


def _one_value_for_all_joints(s: Scenario, na: int) -> None:
    for path in PER_JOINT_FIELDS:
        *parents, name = path.split(".")
        owner = s
        for part in parents:
            owner = getattr(owner, part)
        value = getattr(owner, name)
        if len(value) == 1 and na > 1:
            setattr(owner, name, list(value) * na)


def _validate_margin_design(s: Scenario) -> None:
    """The margin design's fields (DesignConfig): ranges, and a loop it applies to."""
    d = s.controller.design
    pm = d.phase_margin_deg
    if not (np.isfinite(pm) and 0 <= pm < 90):
        raise ValueError(
            f"controller.design.phase_margin_deg = {pm!r}: expected a value in [0, 90) deg "
            "(0: off)")
    if not (np.isfinite(d.gain_margin_db) and d.gain_margin_db >= 0):
        raise ValueError(
            f"controller.design.gain_margin_db = {d.gain_margin_db!r}: expected a value >= 0 dB")
    if not (0 < d.adaptation_share < 1):
        raise ValueError(
            f"controller.design.adaptation_share = {d.adaptation_share!r}: expected a value in "
            "(0, 1)")
    if pm == 0:
        return
    if d.bandwidth_rad_s > 0:
        raise ValueError(
            f"controller.design.phase_margin_deg = {pm:g} and bandwidth_rad_s = "
            f"{d.bandwidth_rad_s:g} are both given: two designs; keep one")
    if not s.controller.sample_period_s > 0:
        raise ValueError(
            f"controller.design.phase_margin_deg = {pm:g} needs a sampled controller: set "
            "controller.sample_period_s > 0 (the continuous loop with ideal sensors has no "
            "sampling, delay or velocity filter to design for)")
    if s.controller.kind != "ctc" and d.damping_ratio < 1:
        raise ValueError(
            f"controller.design.damping_ratio = {d.damping_ratio:g} with phase_margin_deg: the "
            f"sliding controllers' pair (Lambda, K / Ma) is real; expected >= 1 for kind "
            f"{s.controller.kind!r}")


def validate_scenario(s: Scenario, mechanism: MechanismDescription | None = None) -> None:
    """Check every field's range (not yet the path against the workspace: see diagram).

    Sizes follow the mechanism (its ``description``, read from ``s.mechanism`` unless given):
    gains, friction-free per-joint lists and the disturbance have one value per actuated
    joint (Na), points one per task coordinate. A per-joint list of one value
    (:data:`PER_JOINT_FIELDS`; a number in the file is such a list) is made that value for
    every joint first, in place.
    """
    description = mechanism if mechanism is not None else resolve_mechanism(s.mechanism)[0]
    na, coordinates = len(description.active_joints), tuple(description.task.coordinates)
    _one_value_for_all_joints(s, na)
    nt = len(coordinates)
    of_task = "" if s.mechanism == "fivebar" else f" ({', '.join(coordinates)})"
    if s.trajectory.kind not in TRAJECTORY_KINDS:
        raise ValueError(
            f"trajectory.kind = {s.trajectory.kind!r}: expected one of {TRAJECTORY_KINDS}"
        )
    if s.controller.kind not in CONTROLLER_KINDS:
        raise ValueError(
            f"controller.kind = {s.controller.kind!r}: expected one of {CONTROLLER_KINDS}"
        )
    if s.plant.kind not in PLANT_KINDS:
        raise ValueError(f"plant.kind = {s.plant.kind!r}: expected one of {PLANT_KINDS}")
    t = s.trajectory
    used = {"linear": ("start_m", "end_m"), "circle": ("center_m",), "helix": ("center_m",),
            "spline": ()}[t.kind]
    for name in ("start_m", "end_m", "center_m"):
        value = getattr(t, name)
        # a field the path does not use may keep its (five-bar) default of two numbers
        n = nt if name in used or len(value) != 2 else 2
        _sized(value, n, f"trajectory.{name}", of_task)
    _sized(s.initial_point_m, nt, "initial_point_m", of_task)
    if t.kind == "helix" and nt != 3:
        raise ValueError(
            f"trajectory.kind = 'helix' needs 3 task coordinates; mechanism {s.mechanism!r} "
            f"has {nt} ({', '.join(coordinates)})"
        )
    if len(t.axis) > 0:
        if tuple(coordinates) != ("x", "y", "z"):
            raise ValueError(
                f"trajectory.axis = {t.axis!r}: needs a task in (x, y, z); mechanism "
                f"{s.mechanism!r} has ({', '.join(coordinates)})"
            )
        _sized(t.axis, 3, "trajectory.axis")
        if not np.any(np.asarray(t.axis, dtype=float) != 0):
            raise ValueError(f"trajectory.axis = {t.axis!r}: expected a nonzero direction")
    if not np.isfinite(t.pitch_m):
        raise ValueError(f"trajectory.pitch_m = {t.pitch_m!r}: not finite")
    if t.kind == "spline":
        points, times = spline_waypoints(t)
        where = f"trajectory.waypoints_csv {t.waypoints_csv!r}" if t.waypoints_csv else ""
        if len(points) < 2:
            raise ValueError(
                f"{where or 'trajectory.waypoints_m'} = {points!r}: expected at least 2 waypoints"
            )
        for k, point in enumerate(points):
            _sized(point, nt, f"{where or 'trajectory.waypoints_m'}[{k}]", of_task)
        times = np.asarray(times, dtype=float)
        if (times.shape != (len(points),) or not np.all(np.isfinite(times))
                or times[0] < 0 or np.any(np.diff(times) <= 0)):
            raise ValueError(
                f"{where + ' times' if where else 'trajectory.waypoint_times_s'} = "
                f"{times.tolist()!r}: expected {len(points)} strictly increasing times >= 0 s "
                "(one a waypoint)"
            )
    _positive(t.travel_time_s, "trajectory.travel_time_s")
    _positive(t.radius_m, "trajectory.radius_m")
    _positive(t.speed_factor, "trajectory.speed_factor")
    if not np.isfinite(t.angular_rate_rad_s):
        raise ValueError(f"trajectory.angular_rate_rad_s = {t.angular_rate_rad_s!r}: not finite")
    _positive(s.duration_s, "duration_s")
    _positive(s.log_period_s, "log_period_s")
    _positive(s.parameter_log_period_s, "parameter_log_period_s")
    if not (0 <= s.metric_window_start_s < s.duration_s):
        raise ValueError(
            f"metric_window_start_s = {s.metric_window_start_s!r}: expected a value in "
            f"[0, duration_s = {s.duration_s})"
        )
    c = s.controller
    _positive(c.nominal_com_scale, "controller.nominal_com_scale")
    d = c.design
    if not (np.isfinite(d.bandwidth_rad_s) and d.bandwidth_rad_s >= 0):
        raise ValueError(
            f"controller.design.bandwidth_rad_s = {d.bandwidth_rad_s!r}: expected a value >= 0"
            " rad/s (0: off)"
        )
    _positive(d.damping_ratio, "controller.design.damping_ratio")
    _validate_margin_design(s)
    designed = ("bandwidth_rad_s", d.bandwidth_rad_s) if d.bandwidth_rad_s > 0 else (
        ("phase_margin_deg", d.phase_margin_deg) if d.phase_margin_deg > 0 else None)
    defaults = ControllerConfig()
    for name in ("Kp", "Kv", "Lambda", "K"):
        if designed:  # the design sets them: they must not be given too
            if getattr(c, name) != getattr(defaults, name):
                raise ValueError(
                    f"controller.{name} = {getattr(c, name)!r} and controller.design."
                    f"{designed[0]} = {designed[1]:g} are both given: the design sets "
                    "Kp, Kv, Lambda and K; remove one"
                )
            continue
        _positive(getattr(c, name), f"controller.{name}")
        if len(getattr(c, name)) != na:
            raise ValueError(
                f"controller.{name} = {getattr(c, name)!r}: expected one value or {na} (one "
                f"per actuated joint of {s.mechanism})"
            )
    if c.kind in ("rbfn_weights", "rbfn_full"):
        try:
            c.rbfn.validate(na)
        except ValueError as error:
            raise ValueError(f"controller.rbfn: {error}") from None
    if c.kind == "rbfn_weights":
        # the kind decides what adapts: a centre or width setting would be silently unused
        for name in ("learning_rate_centres", "learning_rate_sigmas", "leakage_centres",
                     "leakage_sigmas"):
            value = getattr(c.rbfn, name)
            if np.any(np.asarray(value, dtype=float) != 0):
                raise ValueError(
                    f"controller.rbfn.{name} = {value!r} but controller.kind = 'rbfn_weights' "
                    "fixes the centres and widths: set it to 0 or kind to 'rbfn_full'"
                )
    if c.kind == "slotine_li":
        c.slotine_li.validate()
    p = s.plant
    _positive(p.time_step_s, "plant.time_step_s")
    _positive(p.com_scale, "plant.com_scale")
    f = p.friction
    for name in ("coulomb_Nm", "viscous_Nms"):
        value = getattr(f, name)
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"plant.friction.{name} = {value!r}: expected a finite value >= 0")
    _positive(f.sign_width_rad_s, "plant.friction.sign_width_rad_s")
    _sized(p.disturbance.magnitude_Nm, na, "plant.disturbance.magnitude_Nm",
           " (or one for all joints)")
    if not np.isfinite(p.disturbance.start_time_s):
        raise ValueError(
            f"plant.disturbance.start_time_s = {p.disturbance.start_time_s!r}: not finite"
        )
    limits = np.asarray(s.actuators.torque_limit_Nm, dtype=float)
    if limits.size and (limits.shape not in ((1,), (na,)) or np.any(np.isnan(limits))
                        or np.any(limits <= 0)):
        raise ValueError(
            f"actuators.torque_limit_Nm = {s.actuators.torque_limit_Nm!r}: expected one value "
            f"or {na} (one per actuated joint), each > 0 (.inf for no limit; empty: the URDF's)"
        )
    s.actuators.bandwidths(na)
    T = c.sample_period_s
    if not (np.isfinite(T) and T >= 0):
        raise ValueError(
            f"controller.sample_period_s = {T!r}: expected a period >= 0 s (0: continuous)"
        )
    if T > 0 and p.kind == "sap":
        steps = T / p.time_step_s
        if abs(steps - round(steps)) > 1e-9 * steps or round(steps) < 1:
            raise ValueError(
                f"controller.sample_period_s = {T:g} s: expected a multiple of the SAP "
                f"plant's step plant.time_step_s = {p.time_step_s:g} s"
            )
    s.sensors.validate(na, T)
    c.estimator.validate(na, T, s.sensors.velocity)
    _positive(s.simulator.accuracy, "simulator.accuracy")
    _positive(s.simulator.max_step_size, "simulator.max_step_size")
