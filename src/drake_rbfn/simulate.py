"""Run a scenario: build its diagram, simulate it, return the time series and the metrics."""

from __future__ import annotations

import math
import sys
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import EventStatus

from .diagram import DiagramHandles, build_diagram
from .metrics import torque_metrics, tracking_metrics
from .scenario import Scenario, scenario_from_yaml, scenario_to_yaml
from .systems.rbfn_bank import unpack


@dataclass
class SimulationResult:
    """Time series (plant-rate samples, rows = time) and metrics of one run."""

    scenario: Scenario
    t: np.ndarray  # (N,) s
    q: np.ndarray  # (N, nq) rad, plant positions (URDF joints)
    v: np.ndarray  # (N, nv) rad/s
    q_a: np.ndarray  # (N, Na) rad, active joints
    v_a: np.ndarray  # (N, Na) rad/s
    q_d: np.ndarray  # (N, Na) rad
    v_d: np.ndarray  # (N, Na) rad/s
    p: np.ndarray  # (N, nt) task coordinates (m; phi rad), e.g. the five-bar's end-effector
    p_d: np.ndarray  # (N, nt) desired
    tau: np.ndarray  # (N, Na) N m, total actuation commanded by the controller
    tau_parts: dict  # name -> (N, Na) N m: tau_nominal, tau_rbfn, tau_model, tau_pd
    loop_closure_error_m: np.ndarray  # (N,)
    rbfn_t: np.ndarray | None = None  # (M,) s, parameter samples
    rbfn_parameters: np.ndarray | None = None  # (M, size) the RbfnBank state
    theta_t: np.ndarray | None = None  # (M,) s, Slotine-Li parameter samples
    theta_hat: np.ndarray | None = None  # (M, p) the SlotineLiController state
    # (N, Na) N m, the actuation applied to the plant (tau saturated at the torque limits)
    tau_applied: np.ndarray | None = None
    metrics: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)
    # a sampled loop's margins per joint (loop_design; DiagramHandles.loop_margins), else None
    loop_margins: dict | None = None

    def __getstate__(self):
        # SimulatorConfig (inside the scenario) does not pickle; carry the scenario as YAML.
        state = dict(self.__dict__)
        state["scenario"] = scenario_to_yaml(self.scenario)
        return state

    def __setstate__(self, state):
        state = dict(state)
        state["scenario"] = scenario_from_yaml(state["scenario"])
        self.__dict__.update(state)

    def rbfn_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(W, c, sigma) over the parameter samples: (M, Na, L'), (M, Na, L, d), (M, Na, L).

        The RbfnBank state layout (:func:`drake_rbfn.systems.rbfn_bank.unpack`); L' = L, plus
        one with the bias unit (last column).
        """
        if self.rbfn_parameters is None:
            raise ValueError(f"{self.scenario.name}: the controller has no RBFN bank")
        config = self.scenario.controller.rbfn
        return unpack(
            self.rbfn_parameters, self.q_a.shape[1], config.num_units, config.input_dim,
            config.bias_unit,
        )


    def adapted_parameters(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The controller's adapted parameters over time: ``{name: (t (M,), values (M, ...))}``.

        RBFN banks give ``W``, ``c`` and ``sigma``, Slotine-Li ``theta_hat``; a controller
        without adaptation none.
        """
        if self.theta_hat is not None:
            return {"theta_hat": (self.theta_t, self.theta_hat)}
        if self.rbfn_parameters is None:
            return {}
        W, c, sigma = self.rbfn_arrays()
        return {"W": (self.rbfn_t, W), "c": (self.rbfn_t, c), "sigma": (self.rbfn_t, sigma)}


def _aligned(log, t_ref: np.ndarray) -> np.ndarray:
    """Logged samples at the times ``t_ref`` (duplicates at equal times: keep the last)."""
    t = log.sample_times()
    data = log.data().T
    # VectorLogSink may record a time twice (initialisation and first publish).
    keep = np.r_[t[1:] != t[:-1], True]
    t, data = t[keep], data[keep]
    index = np.searchsorted(t, t_ref)
    if not np.allclose(t[np.minimum(index, t.size - 1)], t_ref, atol=1e-12, rtol=0):
        raise RuntimeError("logged signals are not sampled at the same times")
    return data[index]


class SimulationAbortedError(RuntimeError):
    """Raised by :func:`run` when its ``abort_if`` check gives a reason to stop the run."""

    def __init__(self, reason: str, time_s: float):
        super().__init__(f"{reason} (stopped at t = {time_s:.6g} s)")
        self.reason = reason
        self.time_s = time_s

    def __reduce__(self):  # picklable across worker processes
        return (type(self), (self.reason, self.time_s))


class SimulationDivergedError(RuntimeError):
    """Raised by :func:`run` when the simulation fails mid-run (an exception while advancing,
    e.g. the kinematics near a singularity, or a non-finite state): where it last was good."""

    def __init__(self, time_s: float, ee_error_m: float, cause: str = ""):
        message = f"diverged at t = {time_s:.6g} s (end-effector error {ee_error_m:.3g} m)"
        super().__init__(message + (f"; then {cause}" if cause else ""))
        self.time_s = time_s  # s, the last logged time with a finite state
        self.ee_error_m = ee_error_m  # m, |p - p_d| then
        self.cause = cause

    def __reduce__(self):  # picklable across worker processes
        return (type(self), (self.time_s, self.ee_error_m, self.cause))


STALL_CAUSE = (
    "likely a stiff closed loop: a wrong sign in an adaptation law, gains far above the "
    "mechanism's inertia scale, or an integrator accuracy too tight"
)


class SimulationStalledError(RuntimeError):
    """Raised by :func:`run` when its :class:`StallGuard` finds the run no longer advancing:
    the integrator's mean step over a window below ``min_step_s``, or the window's wall time
    per simulated second above ``max_wall_s_per_sim_s``."""

    def __init__(self, time_s: float, mean_step_s: float, last_step_s: float,
                 wall_s_per_sim_s: float, window_wall_s: float, limit: str):
        super().__init__(
            f"stalled at t = {time_s:.9g} s: mean integrator step {mean_step_s:.3g} s over the "
            f"last {window_wall_s:.3g} s of wall time (last step {last_step_s:.3g} s), "
            f"{wall_s_per_sim_s:.3g} wall s per simulated s ({limit}); {STALL_CAUSE}"
        )
        self.time_s = time_s  # s, simulated time when the guard stopped the run
        self.mean_step_s = mean_step_s  # s, integrator steps over the window, on average
        self.last_step_s = last_step_s  # s, the last simulator step
        self.wall_s_per_sim_s = wall_s_per_sim_s  # wall s per simulated s over the window
        self.window_wall_s = window_wall_s  # s, the window's wall time
        self.limit = limit  # the limit that was crossed, e.g. "< min_step_s = 1e-06 s"

    def __reduce__(self):  # picklable across worker processes
        return (type(self), (self.time_s, self.mean_step_s, self.last_step_s,
                             self.wall_s_per_sim_s, self.window_wall_s, self.limit))


@dataclass(frozen=True)
class StallGuard:
    """When :func:`run` gives up on a run that has stopped advancing.

    A run whose closed loop has turned stiff (e.g. an adaptation law with a flipped sign)
    does not diverge: the error-controlled integrator shrinks its steps towards zero and the
    run would go on for hours. The guard is a simulator monitor (called after every step)
    that reads the wall clock every ``check_every`` calls. After ``grace_wall_s`` of wall
    time it opens a window; each window of at least ``window_wall_s`` is judged on its mean
    integrator step (simulated time advanced / integrator steps taken) and its wall time per
    simulated second. Crossing either limit stops the run with
    :class:`SimulationStalledError`. Monitoring only reads the context: the results are
    unchanged, bit for bit.

    The defaults never fire on a healthy run. The slowest shipped scenario
    (``delta_helix_slotine_li``) runs at ~7.5 wall s per simulated s on an idle machine, 31
    on a loaded one, with windows of up to 68; the shipped runs' mean steps over a window are
    5e-4 s or more (1e-3 s: the SAP plant's step), 500 times the step limit. A stalled run
    (the gradient law's weight update with its sign flipped, circle_rbfn_tuned) takes mean
    steps of 5e-8 s (1.5e-7 s on a loaded machine) and 1e4 wall s per simulated s in its
    second 2 s window, and ever smaller steps later: the defaults stop it about 7 s into the
    run. A simulator paced by ``target_realtime_rate`` takes ``1 / rate`` wall s per
    simulated s: the rate limit is then at least ``10 / rate``.
    """

    max_wall_s_per_sim_s: float = 1000.0  # wall s per simulated s over a window (15x 68)
    min_step_s: float = 1e-6  # s, the integrator's mean step over a window
    grace_wall_s: float = 5.0  # s of wall time from the start before the first window
    window_wall_s: float = 2.0  # s, a window's least wall time
    check_every: int = 100  # simulator steps between reads of the wall clock

    def __post_init__(self):
        for name in ("max_wall_s_per_sim_s", "min_step_s", "grace_wall_s", "window_wall_s"):
            value = getattr(self, name)
            if not value >= 0:  # also catches NaN
                raise ValueError(f"StallGuard {name} = {value}: expected a value >= 0")
        if not (isinstance(self.check_every, int) and self.check_every >= 1):
            raise ValueError(
                f"StallGuard check_every = {self.check_every!r}: expected an integer >= 1")


DEFAULT_STALL_GUARD = StallGuard()


LONG_RUN_REPORT_S = 30.0
"""A run without a progress callback prints a line every this many seconds of wall time."""


def _stall_monitor(guard: StallGuard, simulator: Simulator, system, found: list, report=None,
                   duration_s: float = 0.0, name: str = ""):
    """The simulator monitor of ``guard``; on a stall it puts the error into ``found``. With
    ``report`` (a callable taking a line), a run longer than :data:`LONG_RUN_REPORT_S` of wall
    time reports its progress every as many seconds."""
    integrator = simulator.get_integrator()
    target = simulator.get_target_realtime_rate()
    max_rate = max(guard.max_wall_s_per_sim_s, 10.0 / target) if target > 0 else (
        guard.max_wall_s_per_sim_s)
    every = guard.check_every
    ok = EventStatus.Succeeded()
    start = time.perf_counter()
    calls = 0
    t_before = 0.0  # the time at the call before the last check (the last step's start)
    window = None  # (wall s, t s, integrator steps) at the open window's start
    next_report = start + LONG_RUN_REPORT_S

    def monitor(context):
        nonlocal calls, t_before, window, next_report
        calls += 1
        k = calls % every
        if k:
            if k == every - 1:
                t_before = context.get_time()
            return ok
        wall = time.perf_counter()
        t = context.get_time()
        last_step = t - t_before
        t_before = t
        if report is not None and wall >= next_report and t > 0:
            next_report = wall + LONG_RUN_REPORT_S
            rate = (wall - start) / t
            report(f"{name}: t = {t:.4g} of {duration_s:g} s after {wall - start:.0f} s of wall "
                   f"time ({rate:.3g} wall s per simulated s, ~{rate * (duration_s - t):.0f} s "
                   "to go)")
        if window is None:
            if wall - start >= guard.grace_wall_s:
                window = (wall, t, integrator.get_num_steps_taken())
            return ok
        wall_0, t_0, steps_0 = window
        if wall - wall_0 < guard.window_wall_s:
            return ok
        steps = integrator.get_num_steps_taken()
        window = (wall, t, steps)
        mean_step = (t - t_0) / max(steps - steps_0, 1)
        rate = (wall - wall_0) / (t - t_0) if t > t_0 else math.inf
        if mean_step < guard.min_step_s:
            limit = f"< min_step_s = {guard.min_step_s:g} s"
        elif rate > max_rate:
            limit = f"> max_wall_s_per_sim_s = {max_rate:g}"
        else:
            return ok
        found.append(SimulationStalledError(t, mean_step, last_step, rate, wall - wall_0, limit))
        return EventStatus.Failed(system, str(found[-1]))

    return monitor


def _diverged(handles: DiagramHandles, context, cause: str) -> SimulationDivergedError:
    """The error for a run that failed mid-simulation, from its last finite logged state."""
    log = handles.loggers["state"].FindLog(context)
    t, x = log.sample_times(), log.data().T
    good = np.flatnonzero(np.all(np.isfinite(x), axis=1))
    model = handles.true_model
    t_k, q = (t[good[-1]], x[good[-1], : model.num_positions]) if good.size else (
        0.0, handles.initial_state[0])
    e = model.end_effector(q) - handles.path.evaluate(float(t_k))[0]
    error = np.linalg.norm(e[model.translation_index])  # translation only (m)
    return SimulationDivergedError(float(t_k), float(error), cause + _early_hint(handles, t_k))


EARLY_STEPS = 20
"""A run that fails within this many log periods failed in its start transient."""


def _early_hint(handles: DiagramHandles, t_k: float) -> str:
    """The likely cause of a run that fails in its first steps, with the fix."""
    s = handles.scenario
    if t_k > EARLY_STEPS * s.log_period_s:
        return ""
    q0 = handles.initial_state[0]
    model = handles.nominal_model
    Ma = model.dynamics.mass_matrix(q0[model.active_q_index])
    lam = float(np.linalg.eigvalsh(0.5 * (Ma + Ma.T))[0])
    c = s.controller
    gains = f"Kp = {c.Kp}, Kv = {c.Kv}" if c.kind == "ctc" else f"K = {c.K} N m s/rad"
    return (
        f" (in its first {EARLY_STEPS} steps: gains or learning rates far outside this robot's "
        f"inertia scale are the likely cause; lambda_min(Ma) = {lam:.3g} kg m^2 at the start, "
        f"{gains}; the paper five-bar's is ~0.015 kg m^2: size the gains with "
        "controller.design.bandwidth_rad_s and scale the learning rates and the friction with "
        "the inertia)"
    )


def run(
    handles: DiagramHandles,
    *,
    progress=None,
    abort_if=None,
    check_period_s: float | None = None,
    stall: StallGuard | None = DEFAULT_STALL_GUARD,
    report=None,
) -> SimulationResult:
    """Simulate a built diagram from its initial state to the scenario's duration.

    Without ``progress`` and ``abort_if`` the simulator advances in one call. Otherwise it
    advances in equal chunks (10, or ``ceil(duration / check_period_s)``) and after each one
    calls ``abort_if(root_context) -> str | None`` (a non-empty string stops the run with
    :class:`SimulationAbortedError`) and then ``progress(fraction)``. Chunks that end on plant steps
    leave the SAP plant's results unchanged (bit for bit, measured). A failure while advancing
    (an exception, or a non-finite plant state after a chunk) raises
    :class:`SimulationDivergedError`.

    ``stall`` (default :data:`DEFAULT_STALL_GUARD`: a mean integrator step below 1e-6 s or
    more than 1000 wall s per simulated s, over windows of 2 s of wall time after a grace of
    5 s) stops a run that no longer advances with :class:`SimulationStalledError`; ``None``
    turns the guard off. The guard never changes the results.

    ``report`` (a callable taking a line; default: print to stderr when there is neither a
    ``progress`` nor an ``abort_if`` callback, as a sweep's runs have) gets a progress line
    every :data:`LONG_RUN_REPORT_S` of wall time once a run has taken that long (the guard's
    monitor reads the clock; with ``stall=None`` nothing is reported).
    """
    s = handles.scenario
    simulator = Simulator(handles.diagram)
    ApplySimulatorConfig(s.simulator, simulator)
    stalled: list[SimulationStalledError] = []
    if report is None and progress is None and abort_if is None:  # a plain run, not a sweep's
        def report(line):
            print(line, file=sys.stderr, flush=True)
    if stall is not None:
        simulator.set_monitor(_stall_monitor(stall, simulator, handles.diagram, stalled, report,
                                             s.duration_s, s.name or "scenario"))
    context = simulator.get_mutable_context()
    # every random element (the sensors' noise) drawn from the scenario's seed: a seeded run
    # is reproducible bit for bit; then the initial state (the random draw resets the plant's)
    handles.diagram.SetRandomContext(context, RandomGenerator(s.sensors.seed))
    handles.set_initial_state(context)
    start = time.perf_counter()
    simulator.Initialize()
    plant_context = handles.plant.plant.GetMyContextFromRoot(context)

    def advance(t_end: float) -> None:
        try:
            simulator.AdvanceTo(t_end)
        except (RuntimeError, ValueError) as error:
            if stalled:
                raise stalled[-1] from None  # the guard's own stop: its line, no traceback
            cause = f"{type(error).__name__}: {' '.join(str(error).split())}"
            raise _diverged(handles, context, cause) from error
        if not np.all(np.isfinite(handles.plant.state_port.Eval(plant_context))):
            raise _diverged(handles, context, "non-finite state")

    if progress is None and abort_if is None:
        advance(s.duration_s)
    else:
        chunks = 10 if check_period_s is None else max(
            1, math.ceil(s.duration_s / check_period_s - 1e-9)
        )
        for t_next in np.linspace(0, s.duration_s, chunks + 1)[1:]:
            advance(t_next)
            reason = abort_if(context) if abort_if is not None else None
            if reason:
                raise SimulationAbortedError(reason, context.get_time())
            if progress is not None:
                progress(t_next / s.duration_s)
    wall = time.perf_counter() - start

    def log(name):
        return handles.loggers[name].FindLog(simulator.get_context())

    state_log = log("state")
    t = state_log.sample_times()
    t = t[np.r_[t[1:] != t[:-1], True]]
    x = _aligned(state_log, t)
    model = handles.true_model
    n = model.num_positions
    q, v = x[:, :n], x[:, n:]
    active_q = handles.plant.active_q_index
    active_v = handles.plant.active_v_index
    q_d = _aligned(log("q_d"), t)
    p_d = _aligned(log("p_d"), t)
    tau = _aligned(log("tau"), t)
    tau_applied = _aligned(log("tau_applied"), t) if "tau_applied" in handles.loggers else tau
    parts = {
        name: _aligned(log(name), t)
        for name in ("tau_nominal", "tau_rbfn", "tau_model", "tau_pd")
        if name in handles.loggers
    }
    p = np.array([model.end_effector(qk) for qk in q])
    gaps = np.array([model.loop_closure_error(qk) for qk in q])
    result = SimulationResult(
        scenario=s,
        t=t,
        q=q,
        v=v,
        q_a=q[:, active_q],
        v_a=v[:, active_v],
        q_d=q_d,
        v_d=_aligned(log("v_d"), t),
        p=p,
        p_d=p_d,
        tau=tau,
        tau_applied=tau_applied,
        tau_parts=parts,
        loop_closure_error_m=gaps,
        loop_margins=handles.loop_margins,
    )
    if "rbfn_parameters" in handles.loggers:
        rlog = log("rbfn_parameters")
        result.rbfn_t = rlog.sample_times()
        result.rbfn_parameters = rlog.data().T
    if "adaptive_parameters" in handles.loggers:
        alog = log("adaptive_parameters")
        result.theta_t = alog.sample_times()
        result.theta_hat = alog.data().T
    integrator = simulator.get_integrator()
    result.stats = {
        "steps": int(simulator.get_num_steps_taken()),
        "derivative_evaluations": int(integrator.get_num_derivative_evaluations()),
        "integrator_steps": int(integrator.get_num_steps_taken()),
    }
    result.metrics = {
        **tracking_metrics(t, p, p_d, result.q_a, q_d, tau, window_start_s=s.metric_window_start_s,
                           coordinates=model.task_coordinates),
        **torque_metrics(tau, tau_applied, handles.plant.torque_limits),
        "max_loop_closure_error_m": float(gaps.max()),
        "wall_time_s": wall,
    }
    _warn_if_saturated(result, handles)
    return result


class TorqueSaturationWarning(UserWarning):
    """A run whose commanded torque exceeded the actuators' limits (its metrics record it)."""


def _warn_if_saturated(result: SimulationResult, handles: DiagramHandles) -> None:
    fraction = np.asarray(result.metrics["saturated_fraction"])
    if not np.any(fraction > 0):
        return
    limits = handles.plant.torque_limits
    joints = handles.true_model.active_joints
    worst = int(np.argmax(fraction))
    peak = result.metrics["peak_torque_Nm"][worst]
    warnings.warn(
        f"{result.scenario.name or 'scenario'}: the torque saturated on "
        + ", ".join(f"{j} {100 * f:.3g} %" for j, f in zip(joints, fraction, strict=True) if f > 0)
        + f" of the samples (peak commanded {peak:.3g} against the limit {limits[worst]:.3g} "
        f"on {joints[worst]}); the errors are those of the saturated plant",
        TorqueSaturationWarning,
        stacklevel=3,
    )


def simulate(
    scenario: Scenario, *, progress=None, abort_if=None, check_period_s: float | None = None,
    stall: StallGuard | None = DEFAULT_STALL_GUARD,
) -> SimulationResult:
    """Build and run ``scenario``; see :class:`SimulationResult` and :func:`run`."""
    return run(
        build_diagram(scenario), progress=progress, abort_if=abort_if,
        check_period_s=check_period_s, stall=stall,
    )
