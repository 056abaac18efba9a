"""Wire the closed loop of a scenario: a station and a controller in one named Diagram.

::

    controller (measurements in, torque out; controller.py)      station (station.py)
      trajectory --> [input_hold] --> reference                    torque_command
        --> NominalDynamics | SlotineLiController, RbfnBank,   ---->  [torque_limits]
            PdFeedback --> torque --> [output_hold]                   [current_loop]
                                      torque_command                  [actuator_order]
      measured_position, measured_velocity  <----------------------   plant (SAP | reduced)
                                                                      + friction, disturbance
                                                                      sensors: [encoder],
                                                                      [noise], [delay]

The computed-torque controller uses only NominalDynamics (with v_ref = v); the proposed
controllers add the RBFN bank and the PD term (eq 16); the bank's inputs are those its
``rbfn.inputs`` use (the paper's e, edot; also q, v, q_d, v_d or a_d = vdot_d), plus r.
Slotine-Li (``slotine_li``) replaces NominalDynamics by SlotineLiController
(``tau_model = Y_a theta_hat``, parameters logged as ``adaptive_parameters``) beside the PD
term. The controller sees the station's measurements only; the loggers (at the top level,
sampled at ``log_period_s``) read the station's ground truth and the controller's signals.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from . import loop_design
from .controller import ControllerHandles, make_controller
from .mechanisms.mechanism import Mechanism
from .mechanisms.paths import CirclePath, HelixPath, LinearPath, SplinePath, check_path
from .plants import DisturbanceConfig, FrictionConfig, PlantHandles, initial_state
from .scenario import (
    ControllerConfig,
    Scenario,
    resolve_mechanism,
    scenario_from_yaml,
    scenario_to_yaml,
    spline_waypoints,
    validate_scenario,
)
from .station import StationHandles, make_station
from .systems.joint_friction import check_explicit_step
from .systems.rbfn_bank import RbfnConfig
from .systems.slotine_li import SlotineLiConfig


@dataclass
class DiagramHandles:
    """The built diagram and what simulations need to reach inside it."""

    diagram: object
    scenario: Scenario
    plant: PlantHandles  # inside the station
    station: StationHandles  # the "station" Diagram: plant, friction, disturbance, sensors
    controller: ControllerHandles  # the "controller" Diagram: measurements in, torque out
    true_model: Mechanism  # the simulated robot (plant.com_scale)
    nominal_model: Mechanism  # the controllers' model (controller.nominal_com_scale)
    path: object  # LinearPath | CirclePath | HelixPath | SplinePath
    systems: dict  # name -> LeafSystem
    loggers: dict  # name -> VectorLogSink
    initial_state: tuple[np.ndarray, np.ndarray]  # (q_O, v_O) of the plant
    # a sampled loop's margins per joint (loop_design.LoopReport.as_dict); None: continuous
    loop_margins: dict | None = None

    def set_initial_state(self, root_context) -> None:
        q_O, v_O = self.initial_state
        self.station.set_initial_state(root_context, q_O, v_O)
        self.controller.set_initial_state(root_context, q_O[self.plant.active_q_index])


def make_path(scenario: Scenario):
    t = scenario.trajectory
    f = t.speed_factor  # p_f(t) = p_1(f t)
    if t.kind == "linear":
        return LinearPath(start=t.start_m, end=t.end_m, duration_s=t.travel_time_s / f)
    if t.kind == "spline":
        points, times = spline_waypoints(t)
        return SplinePath(points, [time / f for time in times])
    axis = {"axis": tuple(t.axis)} if len(t.axis) > 0 else {}
    if t.kind == "helix":
        return HelixPath(
            center=t.center_m,
            radius_m=t.radius_m,
            angular_rate_rad_s=t.angular_rate_rad_s * f,
            phase_rad=t.phase_rad,
            pitch=t.pitch_m,
            **axis,
        )
    return CirclePath(
        center=t.center_m,
        radius_m=t.radius_m,
        angular_rate_rad_s=t.angular_rate_rad_s * f,
        phase_rad=t.phase_rad,
        **axis,
    )


def designed_gains(scenario: Scenario, nominal, points, *, path=None) -> Scenario:
    """A copy of ``scenario`` with the gains of its ``controller.design`` (see
    :class:`~drake_rbfn.scenario.DesignConfig`), the nominal model's Ma averaged over the task
    ``points``; the copy's design is off, its gains explicit (so it reruns as it ran). The
    margin design (``phase_margin_deg``) needs the ``path``: :func:`loop_design.design`."""
    if scenario.controller.design.phase_margin_deg > 0:
        samples = loop_design.path_samples(nominal, path, scenario.duration_s,
                                           scenario.initial_point_m)
        return loop_design.design(scenario, nominal, samples).designed
    s = scenario_from_yaml(scenario_to_yaml(scenario))
    d, c = s.controller.design, s.controller
    w, na = d.bandwidth_rad_s, nominal.num_active
    Ma = np.mean([nominal.dynamics.mass_matrix(nominal.inverse_kinematics(p)) for p in points],
                 axis=0)
    c.Kp, c.Kv = [w * w] * na, [2.0 * d.damping_ratio * w] * na
    c.Lambda, c.K = [w] * na, (w * np.diag(Ma)).tolist()
    d.bandwidth_rad_s = 0.0
    return s


class TorqueScaleWarning(UserWarning):
    """A torque setting (N m) far from what the robot's inertia calls for."""


PAPER_INERTIA_KGM2 = 0.0223
"""The paper five-bar's inertia scale: trace(Ma) / Na of its nominal model (COM x 0.9),
averaged over the circle scenario's path (tests/test_robot_scale.py recomputes it)."""

SCALE_FACTOR = 10.0
"""A torque setting this many times the paper's default, relative to the robot's inertia, is
'sized for another robot'."""


def inertia_scale(nominal, points) -> float:
    """trace(Ma) / Na (kg m^2) of the nominal model, averaged over task ``points``."""
    return float(np.mean([np.trace(nominal.dynamics.mass_matrix(nominal.inverse_kinematics(p)))
                          for p in points])) / nominal.num_active


def torque_scale_warnings(s: Scenario, inertia_kgm2: float) -> list[str]:
    """One line for each torque setting of ``s`` (N m) that is more than
    :data:`SCALE_FACTOR` times the paper's default relative to the robot's inertia: a setting
    ``T`` against its default ``T_0`` (the paper five-bar's) when
    ``(T / T_0) / (inertia / PAPER_INERTIA_KGM2) > SCALE_FACTOR``. The defaults are N m values
    for the paper's 1 kg robot; on a robot of another scale they are silently wrong."""
    c, f, d = s.controller, s.plant.friction, s.plant.disturbance
    ratio = inertia_kgm2 / PAPER_INERTIA_KGM2
    settings = {  # name: (value, the paper's default)
        "plant.friction.coulomb_Nm": (f.coulomb_Nm, FrictionConfig().coulomb_Nm),
        "plant.friction.viscous_Nms": (f.viscous_Nms, FrictionConfig().viscous_Nms),
        "plant.disturbance.magnitude_Nm": (max(np.abs(d.magnitude_Nm)),
                                           max(DisturbanceConfig().magnitude_Nm)),
    }
    if c.kind != "ctc":
        settings["controller.K"] = (max(c.K), max(ControllerConfig().K))
    if c.kind in ("rbfn_weights", "rbfn_full"):
        settings["controller.rbfn.initial_weight"] = (abs(c.rbfn.initial_weight),
                                                      RbfnConfig().initial_weight)
    if c.kind == "slotine_li":
        for name in ("coulomb_max_Nm", "bias_max_Nm"):
            settings[f"controller.slotine_li.{name}"] = (getattr(c.slotine_li, name),
                                                         getattr(SlotineLiConfig(), name))
    return [
        f"{s.name or 'scenario'}: {name} = {value:.3g} is {value / default / ratio:.3g} x the "
        f"paper's {default:.3g} relative to this robot's inertia ({ratio:.3g} x the paper "
        f"five-bar's, trace(Ma)/Na = {inertia_kgm2:.3g} kg m^2): sized for another robot? scale "
        "it with the inertia (controller.design.bandwidth_rad_s sizes the gains)"
        for name, (value, default) in settings.items()
        if default > 0 and value / default / ratio > SCALE_FACTOR
    ]


CHECK_PATH_SAMPLES = 100_000
"""The most path samples checked against the workspace before a run (1 ms apart up to 100 s)."""


def log_memory_bytes(s: Scenario, mechanism: Mechanism) -> float:
    """The memory (bytes) the run's loggers will hold: per log sample the plant state, the
    desired motion, the torque and its parts; per parameter sample the adaptive state."""
    n, na, nt = mechanism.num_positions + mechanism.num_velocities, mechanism.num_active, len(
        mechanism.task_coordinates)
    per_sample = n + 7 * na + nt  # state, q_d, v_d, p_d, tau, applied, <= 3 parts
    c = s.controller
    parameters = 0
    if c.kind in ("rbfn_weights", "rbfn_full"):
        r = c.rbfn
        parameters = na * (r.num_weights + r.num_units * (r.input_dim + 1))
    elif c.kind == "slotine_li":
        parameters = 20 * mechanism.num_positions + 3 * na  # at most ~10 per body, plus columns
    samples = s.duration_s / s.log_period_s + 1
    return 8.0 * (samples * per_sample
                  + (s.duration_s / s.parameter_log_period_s + 1) * parameters)


def check_log_memory(s: Scenario, mechanism: Mechanism, budget_bytes: float | None = None) -> None:
    """One-line ``ValueError`` before a run whose logs would not fit in half this machine's
    memory (or ``budget_bytes``), naming the estimate and the fix."""
    if budget_bytes is None:
        import os

        budget_bytes = 0.5 * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    need = log_memory_bytes(s, mechanism)
    if need > budget_bytes:
        raise ValueError(
            f"duration_s = {s.duration_s:g} s: the run would log ~{need / 2**30:.3g} GiB "
            f"({s.duration_s / s.log_period_s:.3g} samples at log_period_s = "
            f"{s.log_period_s:g} s), more than {budget_bytes / 2**30:.3g} GiB (half this "
            "machine's memory): shorten the run or raise log_period_s and parameter_log_period_s"
        )


def loop_hold(s: Scenario) -> str:
    """The controller's holds in the closed loop (:func:`~drake_rbfn.controller.make_controller`):
    none where every evaluation of the controller falls on its sample times (a SAP plant
    stepping at the sample period, loggers at multiples of it), else a zero-delay hold beside
    the SAP plant and a zero-order hold beside the continuous one."""
    T = s.controller.sample_period_s
    if s.plant.kind != "sap":
        return "zoh"
    if T > 0 and all(_multiple(p, T) for p in (s.plant.time_step_s, s.log_period_s,
                                                s.parameter_log_period_s)) and _multiple(
            T, s.plant.time_step_s):
        return "none"
    return "zero_delay"


def _multiple(period: float, base: float) -> bool:
    """Whether ``period`` is a whole multiple of ``base`` (to 1e-9 of it)."""
    k = round(period / base)
    return k >= 1 and abs(period - k * base) <= 1e-9 * base


def build_controller(scenario: Scenario, *, hold: str | None = None) -> ControllerHandles:
    """The controller Diagram of ``scenario`` alone (its nominal model and desired path), to
    drive from recorded or live measurements (:func:`drake_rbfn.controller.make_controller`).

    ``hold`` default: none for a sampled controller (driven one sample at a time, e.g. by
    :class:`~drake_rbfn.controller.ControllerStepper`, nothing reads it between samples),
    else the one its plant kind calls for."""
    s = scenario
    description, description_file = resolve_mechanism(s.mechanism)
    validate_scenario(s, description)
    nominal = Mechanism(description, description_file, com_scale=s.controller.nominal_com_scale)
    path = make_path(s)
    if s.controller.design.bandwidth_rad_s > 0 or s.controller.design.phase_margin_deg > 0:
        points = [s.initial_point_m] + [path.evaluate(t)[0]
                                        for t in np.linspace(0, s.duration_s, 101)]
        s = designed_gains(s, nominal, points, path=path)
    if hold is None:
        hold = ("none" if s.controller.sample_period_s > 0 else
                "zero_delay" if s.plant.kind == "sap" else "zoh")
    return make_controller(s, nominal, path, hold=hold)


def build_diagram(scenario: Scenario, *, meshcat=None) -> DiagramHandles:
    """Build the closed loop of ``scenario`` (validated first, the path along its whole span).

    The mechanism's description is read once; the true model (``plant.com_scale``) and the
    controllers' nominal model (``controller.nominal_com_scale``) are built from it once each
    (:class:`~drake_rbfn.mechanisms.mechanism.Mechanism`).
    """
    s = scenario
    description, description_file = resolve_mechanism(s.mechanism)
    validate_scenario(s, description)
    true_model = Mechanism(description, description_file, com_scale=s.plant.com_scale)
    nominal_model = Mechanism(
        description, description_file, com_scale=s.controller.nominal_com_scale
    )
    check_log_memory(s, true_model)
    path = make_path(s)
    # every millisecond of the path, but at most CHECK_PATH_SAMPLES over a long run
    check_path(true_model.kinematics, path, s.duration_s,
               samples_per_s=min(1000.0, CHECK_PATH_SAMPLES / s.duration_s))
    q0, v0 = initial_state(true_model, s.initial_point_m)
    # the initial point and 101 points of the path: where the gains are sized and the explicit
    # step checked
    points = [s.initial_point_m] + [path.evaluate(t)[0] for t in np.linspace(0, s.duration_s, 101)]
    if s.controller.design.bandwidth_rad_s > 0 or s.controller.design.phase_margin_deg > 0:
        s = designed_gains(s, nominal_model, points, path=path)
    for line in torque_scale_warnings(s, inertia_scale(nominal_model, points)):
        warnings.warn(line, TorqueScaleWarning, stacklevel=2)
    if s.plant.kind == "sap":  # the explicit step's limits, with Ma along the run (IK)
        Ma = [true_model.dynamics.mass_matrix(true_model.inverse_kinematics(p)) for p in points]
        feedback = s.controller.K if s.controller.kind != "ctc" else None
        check_explicit_step(s.plant.time_step_s, s.plant.friction, Ma, feedback)

    # On the discrete plant, the simulator asks a continuous controller for the reference at
    # multiples of half the plant step (RK3's stages at t, t + h/2, t + h between plant steps)
    # when it has a continuous state, else at the plant's steps only: tabulate those ahead.
    c = s.controller
    grid = None
    if s.plant.kind == "sap":
        grid = s.plant.time_step_s if c.kind == "ctc" else s.plant.time_step_s / 2
    station = make_station(true_model, s, sample_period_s=c.sample_period_s)
    controller = make_controller(s, nominal_model, path, grid_period_s=grid,
                                 hold=loop_hold(s))
    margins = None
    if c.sample_period_s > 0 and c.estimator.kind == "observer":
        # the loop model knows the filtered difference and a velocity sensor, not the
        # model-based observer: no margins rather than the wrong ones
        margins = {"modelled": False, "reason": OBSERVER_NOT_MODELLED}
        warnings.warn(OBSERVER_NOT_MODELLED, UserWarning, stacklevel=2)
    elif c.sample_period_s > 0:  # the sampled loop's margins, a warning when they are low
        report = loop_margins(s, nominal_model, path,
                              adaptive=controller.systems.get("slotine_li"))
        loop_design.warn_if_low(report)
        margins = report.as_dict()
    builder = DiagramBuilder()
    builder.AddSystem(station.diagram)
    builder.AddSystem(controller.diagram)
    builder.Connect(controller.diagram.GetOutputPort("torque_command"),
                    station.diagram.GetInputPort("torque_command"))
    for name in ("measured_position", "measured_velocity"):
        if controller.diagram.HasInputPort(name):
            builder.Connect(station.diagram.GetOutputPort(name),
                            controller.diagram.GetInputPort(name))

    loggers = {}

    def log(name, port, period):
        logger = LogVectorOutput(port, builder, publish_period=period)
        logger.set_name(f"log_{name}")
        loggers[name] = logger

    h = s.log_period_s
    log("state", station.diagram.GetOutputPort("state"), h)
    for name in ("q_d", "v_d", "p_d", *controller.torque_parts):
        log(name, controller.diagram.GetOutputPort(name), h)
    log("tau", controller.diagram.GetOutputPort("torque_command"), h)
    if station.plant.applied_torque_port is not None:
        log("tau_applied", station.diagram.GetOutputPort("applied_torque"), h)
    for name, key in (("rbfn_bank", "rbfn_parameters"), ("slotine_li", "adaptive_parameters")):
        if name in controller.systems:
            log(key, controller.diagram.GetOutputPort(f"{name}_parameters"),
                s.parameter_log_period_s)

    if meshcat is not None:
        if station.plant.scene_graph is None:
            raise ValueError("meshcat visualisation needs the SAP plant (plant.kind = 'sap')")
        from pydrake.geometry import MeshcatVisualizer

        MeshcatVisualizer.AddToBuilder(
            builder, station.diagram.GetOutputPort("query_object"), meshcat
        )

    diagram = builder.Build()
    diagram.set_name(f"closed_loop_{s.name or 'scenario'}")
    return DiagramHandles(
        diagram=diagram,
        scenario=s,
        plant=station.plant,
        station=station,
        controller=controller,
        true_model=true_model,
        nominal_model=nominal_model,
        path=path,
        systems=controller.systems,
        loggers=loggers,
        initial_state=(q0, v0),
        loop_margins=margins,
    )


def design_for_loop(scenario: Scenario, *, phase_margin_deg: float | None = None,
                    gain_margin_db: float | None = None) -> loop_design.LoopReport:
    """``drake-rbfn design``: the gains of ``scenario`` (its own design resolved) and those
    designed for its sampled loop (:func:`loop_design.design`), with the designed scenario.
    The targets: the given ones, else the scenario's ``controller.design`` (45 deg if off)."""
    s = scenario
    description, description_file = resolve_mechanism(s.mechanism)
    validate_scenario(s, description)
    nominal = Mechanism(description, description_file, com_scale=s.controller.nominal_com_scale)
    path = make_path(s)
    d = s.controller.design
    pm = phase_margin_deg or d.phase_margin_deg or 45.0
    gm = d.gain_margin_db if gain_margin_db is None else gain_margin_db
    if d.bandwidth_rad_s > 0 or d.phase_margin_deg > 0:
        points = [s.initial_point_m] + [path.evaluate(t)[0]
                                        for t in np.linspace(0, s.duration_s, 101)]
        s = designed_gains(s, nominal, points, path=path)
    samples = loop_design.path_samples(nominal, path, s.duration_s, s.initial_point_m)
    return loop_design.design(s, nominal, samples, phase_margin_deg=pm, gain_margin_db=gm)


OBSERVER_NOT_MODELLED = (
    "loop margins not computed: the sampled loop's model has the filtered difference and a "
    "velocity sensor, not the state observer (controller.estimator.kind: observer)")


def loop_margins(scenario: Scenario, nominal, path, *, adaptive=None
                 ) -> loop_design.LoopReport:
    """The margins of a sampled ``scenario``'s gains (its design resolved) in its loop
    (:func:`loop_design.loop_report`), with the ``nominal`` model along ``path``;
    ``adaptive``: its SlotineLiController if built (else made here)."""
    samples = loop_design.path_samples(nominal, path, scenario.duration_s,
                                       scenario.initial_point_m)
    return loop_design.loop_report(scenario, nominal, samples, adaptive=adaptive)
