"""Equal-budget automatic tuning of a controller's gains on Optuna (``drake-rbfn tune``).

A tuning spec (:class:`TuneSpec`, typed YAML loaded like the sweep specs) names one base
scenario, the gains to search (dotted scenario paths with bounds), the objective (a metric of
``simulate`` over the metric window), the constraints and the budget::

    base: circle_rbfn_tuned                # a scenario name or YAML path
    trials: 64                             # the budget: trials with an outcome
    seed: 0                                # the TPE sampler's
    parameters:
      - {path: "controller.K[1]", low: 1.0, high: 100.0, log: true}   # joint 2 only
      - {path: controller.Lambda, low: 1.0, high: 50.0, log: true}    # every joint
      - {path: "controller.rbfn.inputs[1].scale", low: 2.5, high: 40.0, log: true}
      - {path: controller.rbfn.leakage_weights, low: 1.0e-5, high: 0.1, log: true}
    objective: {metric: ee_rms_error_norm_m, direction: minimize}
    constraints:
      peak_applied_torque_Nm: [23.6, 9.784]  # N m per joint over [0, T]
    divergence: {max_ee_error_m: 0.05, check_period_s: 0.1}
    metric_window_start_s: 0.5

A path names a field as in the sweeps; ``[k]`` picks the k-th entry of a list (a per-joint
gain, or a network input; quote such a path in a flow mapping ``{...}``, where YAML reads
``[`` as a list), and a per-joint list named without ``[k]`` gets the one value on every
joint. An ``int`` field needs ``type: int``. Every parameter is checked at both of its bounds
(the others at the base's values) when the spec loads, so a bad path, type or bound is a
one-line ``ValueError`` before anything runs.

The study (:func:`tune`) is Optuna's ask-and-tell: the one process that owns the study asks
for trials, the sweep's executors (:func:`~drake_rbfn.studies.sweep.execute.run_one` in this
process, in local processes or on a Dask cluster) simulate them from the trial's scenario as
YAML text, and the outcomes are told back in the owning process (no concurrent writers to the
storage). Trials are asked in batches of ``batch_size``: a batch is asked, simulated and told
before the next one is asked, and every trial is sampled by a TPE sampler seeded from the seed
and the trial's position in the study, so the trials depend on the seed and the batch size,
never on the workers or the order in which they finish.

Each trial's outcome is stored with it (user attributes ``status``, ``metrics``,
``constraint``, ``infeasible_reason``):

* a finished run is ``COMPLETE`` with the objective; it is feasible when its constraint value
  (``max_j peak_j / bound_j - 1`` for the torque bound, the largest saturated fraction for the
  actuators' limits) is at most 0, and the constraint is also given to the sampler
  (infeasible trials rank below every feasible one);
* a run that diverged or stalled (stopped early), or failed (an exception while building or
  running it: e.g. gains that make the SAP plant's explicit friction step unstable) is
  ``PRUNED``, with the reason: TPE ranks pruned trials below the feasible ones, so it learns to
  avoid them too (a ``FAIL`` trial it would ignore).

A robust study (:mod:`.robust`) names ``conditions`` (each a profile and dotted overrides on
the base) and an ``aggregate``: every trial runs on each condition (one task each, all of a
batch's on the executors at once), its objective is the aggregate of theirs and its constraint
the largest, and a condition that diverged, stalled or failed prunes the trial with its label;
each condition's outcome is stored with the trial (``conditions``) as it finishes.
``held_out`` points, distinct from every condition by content, are run after the study with
the winner's gains and the base's own (``held_out.csv``, ``held_out.md``, ``tuning.json``).

The study lives in SQLite at ``DIR/study.db`` (or any Optuna storage URL). Starting the same
command again resumes it: a trial still ``RUNNING`` (its process was killed) is marked ``FAIL``
without a ``status`` (stale, not counted; no other trial is ``FAIL``) and its parameters are
enqueued again as a new trial (``retry_of``, keeping the conditions the stale trial finished),
so no finished trial is lost or repeated. The outputs (``trials.csv``, ``best.yaml``,
``figures/``, ``summary.md``) are written from the storage at the end.

Optuna is an optional dependency (``pip install 'drake_rbfn[tune]'``).
"""

import concurrent.futures as cf
import copy
import csv
import dataclasses
import fcntl
import hashlib
import json
import math
import os
import re
import time
import typing
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..metrics import torque_metrics, tracking_metrics
from ..scenario import (
    Scenario,
    load_named_yaml,
    load_scenario,
    resolve_mechanism,
    scenario_dir,
    scenario_to_yaml,
    shorten,
    validate_scenario,
)
from .robust import (
    TuneAggregate,
    TunePoint,
    aggregate,
    check_aggregate,
    check_distinct,
    content,
    describe,
    finite,
    point_scenario,
    point_text,
)
from .sweep.execute import _execute, _init_worker, _terminate
from .sweep.spec import DERIVED_METRIC, DivergenceConfig, _field_types
from .sweep.table import _cell, _flatten, metric_columns

STUDY_FILE = "study.db"
TRIALS_FILE = "trials.csv"
BEST_FILE = "best.yaml"
TUNING_FILE = "tuning.json"  # the study's name, its trial count and its best trial (compare)
CONDITIONS_FILE = "conditions.csv"  # a robust study's runs: one row per trial and condition
HELD_OUT_FILE = "held_out.csv"  # the held-out runs: one row per point and gains
HELD_OUT_MARKDOWN = "held_out.md"  # their table
SUMMARY_FILE = "summary.md"
FIGURES_DIR = "figures"
STALE = "stale"
"""The status of a trial that was running when its tune was killed (re-asked, not counted)."""


# ---------------------------------------------------------------------------------- the spec
@dataclass
class TuneParameter:
    """One gain to search: a scenario field and its bounds (both included)."""

    # dotted Scenario field; [k] the k-th entry of a list (controller.K[1]); a per-joint list
    # without [k] takes the value on every joint
    path: str = ""
    low: float = 0.0  # the field's unit
    high: float = 1.0
    log: bool = False  # sampled uniformly in log(value) (low > 0)
    type: str = "float"  # "float" or "int" (an int field; low and high integers)


@dataclass
class TuneObjective:
    """What a trial is judged on: a scalar metric of ``simulate`` over the metric window."""

    # a scalar column of the sweep's results: ee_rms_error_norm_m (m, the RMS of |p - p_d|),
    # ee_rms_error_m.x, ee_max_error_m.y, ...
    metric: str = DERIVED_METRIC
    direction: str = "minimize"  # or "maximize"


@dataclass
class TuneConstraints:
    """What a finished trial must also satisfy to be feasible (a trial that diverged, stalled
    or failed is infeasible whatever these say)."""

    # N m per actuated joint (one value: every joint): the peak |applied torque| over [0, T]
    # at most this; empty: no bound
    peak_applied_torque_Nm: list[float] = field(default_factory=list)
    # under a profile (the spec's or --profile): the actuators' limits instead of the bound
    # above, i.e. no sample of the commanded torque above them (saturated_fraction 0)
    actuator_limits_under_profile: bool = True


@dataclass
class TuneSpec:
    """An equal-budget tuning study (see the module docstring)."""

    name: str = ""  # the study's name; defaults to the file's stem
    base: str = ""  # the scenario tuned: a name or a YAML path (relative to the spec)
    profile: str = ""  # a profile applied to the base (scenarios/profiles/), "" for none
    parameters: list[TuneParameter] = field(default_factory=list)
    objective: TuneObjective = field(default_factory=TuneObjective)
    constraints: TuneConstraints = field(default_factory=TuneConstraints)
    trials: int = 64  # the budget: trials with an outcome (a re-asked stale one not counted)
    batch_size: int = 2  # trials asked together, then simulated in parallel, then told
    seed: int = 0  # the TPE sampler's (each trial's: this and its position in the study)
    startup_trials: int = 10  # trials sampled at random before TPE models the objective
    divergence: DivergenceConfig = field(default_factory=DivergenceConfig)
    metric_window_start_s: float = 0.5  # s, metrics over [this, T] (as reproduce and compare)
    # wall s per simulated s over a stall window above which a trial is stopped as stalled:
    # the five-bar's runs take at most ~1.4 idle and ~4x that under load, a stiff adaptation
    # (Slotine-Li at 1e4 / J on the circle) far more (simulate.StallGuard)
    max_wall_s_per_sim_s: float = 60.0
    # s, every trial's simulated time (shortened as by --duration, which replaces it); 0: the
    # base's duration_s
    duration_s: float = 0.0
    # a robust study (studies/robust.py): every trial runs on each of these points, its
    # objective aggregated over them and its constraint held on each; empty: the base alone
    conditions: list[TunePoint] = field(default_factory=list)
    aggregate: TuneAggregate = field(default_factory=TuneAggregate)  # over the conditions
    # points judged after the study (the winner and the base's own gains on each), distinct
    # from every condition; empty: none
    held_out: list[TunePoint] = field(default_factory=list)


def tuning_dir() -> Path:
    """The packaged tuning specs (``scenarios/tuning/``)."""
    return scenario_dir() / "tuning"


# ------------------------------------------------------------------------------ field paths
_PART = re.compile(r"^([A-Za-z_]\w*)(?:\[(\d+)\])?$")


def _parts(path: str) -> list[tuple[str, int | None]]:
    if not isinstance(path, str) or not path:
        raise ValueError(f"parameter path {path!r}: expected a dotted Scenario field")
    parts = []
    for text in path.split("."):
        match = _PART.match(text)
        if match is None:
            raise ValueError(f"parameter path {path!r}: {text!r} is not a field or field[k]")
        parts.append((match[1], None if match[2] is None else int(match[2])))
    return parts


def _path_type(path: str):
    """``(type, fills)``: the type of the value at ``path`` (float or int) and whether it is a
    per-joint list filled with one value; ``ValueError`` if it cannot be tuned."""
    cls = Scenario
    parts = _parts(path)
    for i, (name, index) in enumerate(parts):
        types = _field_types(cls)
        where = ".".join(p for p, _ in parts[:i]) or "Scenario"
        if types is None:
            raise ValueError(f"parameter path {path!r}: {where} is a value, not a group of fields")
        if name not in types:
            raise ValueError(f"parameter path {path!r}: {where} has no field {name!r} "
                             f"(fields: {', '.join(types)})")
        cls = types[name]
        if index is not None:
            if typing.get_origin(cls) is not list:
                raise ValueError(f"parameter path {path!r}: {name} is not a list, so [{index}] "
                                 "picks nothing")
            cls = typing.get_args(cls)[0]
    if cls in (float, int) and path != "name":
        return cls, False
    if cls == list[float]:
        return float, True
    raise ValueError(f"parameter path {path!r} ({cls}): expected a number, a list of numbers "
                     "or an entry of one")


def _get(obj, path: str):
    for name, index in _parts(path):
        obj = getattr(obj, name)
        if index is not None:
            obj = obj[index]
    return obj


def _set(obj, path: str, value) -> None:
    """Set the value at ``path`` (a list named without ``[k]``: every entry)."""
    *head, (name, index) = _parts(path)
    for part, i in head:
        obj = getattr(obj, part)
        if i is not None:
            obj = obj[i]
    if index is not None:
        getattr(obj, name)[index] = value
    elif isinstance(getattr(obj, name), list):
        setattr(obj, name, [value] * max(1, len(getattr(obj, name))))
    else:
        setattr(obj, name, value)


# ------------------------------------------------------------------------------ validation
def _scalar_metrics(coordinates: tuple[str, ...]) -> list[str]:
    """The metric columns that hold one number (the objective's choices)."""
    t = np.array([0.0, 1.0])
    z = np.zeros((2, len(coordinates)))
    template = tracking_metrics(t, z, z, z, z, z, window_start_s=0.0, coordinates=coordinates)
    template.update(torque_metrics(z, z, np.ones(len(coordinates))))
    template.update(max_loop_closure_error_m=0.0)  # wall_time_s measures the machine
    return [k for k, v in _flatten(template).items() if isinstance(v, float)]


@dataclass
class TuneSetup:
    """A validated spec ready to run: the trials' base scenario (profile, duration and window
    applied) and what the parameters, objective and constraints mean for it."""

    spec: TuneSpec
    base: Scenario  # every trial's scenario before its parameters are set
    base_yaml: str  # the base as YAML (the fingerprint's); "" for a point (its content)
    coordinates: tuple[str, ...]  # the task's translation and orientation coordinates
    num_joints: int
    torque_bound_Nm: list[float]  # per joint; empty: none (or the actuators' limits)
    actuator_limits: bool  # the constraint is the actuators' limits (a profile applies)
    label: str = ""  # a condition's or held-out point's label; "" the study's base
    content: str = ""  # a point's: its scenario without name and profile (robust.content)
    # a robust study's conditions and the held-out points, each a setup of its own (its base
    # the point's scenario, its constraint under the point's profile)
    conditions: list["TuneSetup"] = field(default_factory=list)
    held_out: list["TuneSetup"] = field(default_factory=list)

    @property
    def metric_columns(self) -> list[str]:
        return metric_columns(self.coordinates)

    @property
    def robust(self) -> bool:
        """The trials run on several conditions (the spec names ``conditions``)."""
        return bool(self.conditions)

    @property
    def runs(self) -> list["TuneSetup"]:
        """What each trial runs on: the conditions, or the base alone."""
        return self.conditions or [self]

    def trial_scenario(self, params: dict, name: str) -> Scenario:
        """The base with ``params`` (path -> value) set, not validated (the worker does)."""
        scenario = copy.deepcopy(self.base)
        for p in self.spec.parameters:
            if p.path in params:
                _set(scenario, p.path, int(params[p.path]) if p.type == "int"
                     else float(params[p.path]))
        scenario.name = name
        return scenario

    def base_values(self) -> dict:
        """path -> the base's value (a per-joint list filled by the parameter: the list)."""
        return {p.path: _get(self.base, p.path) for p in self.spec.parameters}

    def constraint(self, metrics: dict) -> tuple[float, str]:
        """``(value, reason)``: the trial's constraint value (feasible at <= 0) and, when it is
        violated, why."""
        if self.actuator_limits:
            fraction = metrics.get("saturated_fraction") or [0.0]
            j = int(np.argmax(fraction))
            value = float(fraction[j])
            reason = (f"commanded torque above the actuators' limit on {100 * value:.3g} % of "
                      f"the samples (joint {j + 1})") if value > 0 else ""
            return value, reason
        if not self.torque_bound_Nm:
            return 0.0, ""
        peak = np.asarray(metrics["peak_applied_torque_Nm"], dtype=float)
        bound = np.asarray(self.torque_bound_Nm, dtype=float)
        ratio = peak / bound
        j = int(np.argmax(ratio))
        value = float(ratio[j] - 1.0)
        reason = (f"peak applied torque {peak[j]:.4g} N m > {bound[j]:.4g} N m on joint {j + 1}"
                  if value > 0 else "")
        return value, reason

    def fingerprint(self) -> str:
        """What a resumed study must share with the stored one: the trials' base scenario,
        the space, the objective, the constraints and the divergence bound (not the budget or
        the sampler's settings)."""
        s = self.spec
        settings = {
            "base": self.base_yaml, "parameters": [asdict(p) for p in s.parameters],
            "objective": asdict(s.objective), "constraints": asdict(s.constraints),
            "divergence": asdict(s.divergence), "stall": s.max_wall_s_per_sim_s,
        }
        if self.robust:  # a single-condition study's fingerprint is what it always was
            settings["conditions"] = [[c.label, c.content, c.actuator_limits]
                                      for c in self.conditions]
            settings["aggregate"] = asdict(s.aggregate)
        text = json.dumps(settings, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def prepare(spec: TuneSpec, *, duration_s: float | None = None,
            profile: str | None = None) -> TuneSetup:
    """Validate ``spec`` and build its :class:`TuneSetup`; ``duration_s`` shortens every trial
    (as ``compare --duration``), ``profile`` replaces the spec's (in the setup's copy of the
    spec: ``spec`` itself is not changed). One-line ``ValueError``s."""
    s = copy.deepcopy(spec)
    if not s.base:
        raise ValueError(f"tune {s.name}: base = '': expected a scenario name or YAML path")
    for name, least in (("trials", 1), ("batch_size", 1), ("startup_trials", 0), ("seed", 0)):
        value = getattr(s, name)
        if not (isinstance(value, int) and value >= least):
            raise ValueError(f"{name} = {value!r}: expected an integer >= {least}")
    if s.seed >= 2**32:
        raise ValueError(f"seed = {s.seed}: expected an integer < 2**32")
    if not (s.divergence.max_ee_error_m > 0 and s.divergence.check_period_s > 0):
        raise ValueError(f"divergence = {s.divergence}: expected values > 0")
    if not s.max_wall_s_per_sim_s > 0:
        raise ValueError(f"max_wall_s_per_sim_s = {s.max_wall_s_per_sim_s!r}: expected > 0")
    if s.objective.direction not in ("minimize", "maximize"):
        raise ValueError(f"objective.direction = {s.objective.direction!r}: expected "
                         "'minimize' or 'maximize'")
    if not (isinstance(s.duration_s, float | int) and s.duration_s >= 0):
        raise ValueError(f"duration_s = {s.duration_s!r}: expected a value >= 0 s (0: the "
                         "base's)")
    check_aggregate(s.aggregate)
    if profile is not None:
        s.profile = profile
    if duration_s is None and s.duration_s > 0:
        duration_s = float(s.duration_s)
    base = load_scenario(s.base, profile=s.profile or None)
    base.metric_window_start_s = s.metric_window_start_s
    if duration_s is not None:
        if not duration_s > 0:
            raise ValueError(f"duration {duration_s!r}: expected a value > 0 s")
        shorten(base, duration_s)
    validate_scenario(base)
    description = resolve_mechanism(base.mechanism)[0]
    coordinates = tuple(description.task.coordinates)
    na = len(description.active_joints)
    scalars = _scalar_metrics(coordinates)
    if s.objective.metric not in scalars:
        raise ValueError(f"objective.metric = {s.objective.metric!r}: expected one of "
                         f"{', '.join(scalars)}")
    bound = [float(b) for b in s.constraints.peak_applied_torque_Nm]
    if bound:
        if len(bound) not in (1, na) or not all(math.isfinite(b) and b > 0 for b in bound):
            raise ValueError(f"constraints.peak_applied_torque_Nm = {bound!r}: expected one "
                             f"value or {na} (one per actuated joint), each > 0 N m")
        bound = bound * na if len(bound) == 1 else bound
    actuator_limits = bool(base.profile) and s.constraints.actuator_limits_under_profile
    setup = TuneSetup(s, base, scenario_to_yaml(base), coordinates, na,
                      [] if actuator_limits else bound, actuator_limits)
    if not s.parameters:
        raise ValueError(f"tune {s.name}: parameters is empty (nothing to tune)")
    paths = [p.path for p in s.parameters]
    for p in s.parameters:
        if paths.count(p.path) > 1:
            raise ValueError(f"parameter path {p.path!r} is given more than once")
        _check_parameter(p, base)
    for p in s.parameters:  # each bound on the base scenario (a kind's unused field, ...)
        for value in (p.low, p.high):
            trial = setup.trial_scenario({p.path: value}, base.name)
            try:
                validate_scenario(trial, description)
            except ValueError as error:
                raise ValueError(f"parameter {p.path} = {value!r} (a bound): {error}") from None
    if s.conditions or s.held_out:
        setup.conditions = _points(setup, s.conditions, "conditions", duration_s, description)
        setup.held_out = _points(setup, s.held_out, "held_out", duration_s, description)
        runs = setup.conditions or [dataclasses.replace(setup, label="the study's base",
                                                        content=content(base))]
        check_distinct([(c.label, c.content) for c in runs],
                       [(h.label, h.content) for h in setup.held_out])
    return setup


def _points(setup: TuneSetup, points: list[TunePoint], kind: str, duration_s: float | None,
            description) -> list[TuneSetup]:
    """Each point's setup: its scenario as the base, validated, and with every parameter at
    its low and then at its high bound; its constraint under its own profile."""
    s = setup.spec
    raw = load_scenario(s.base)
    profiles: dict = {}
    out = []
    for i, point in enumerate(points):
        where = f"{kind}[{i}] {point.label!r}"
        scenario = point_scenario(
            raw, point, where, study_profile=s.profile, window_start_s=s.metric_window_start_s,
            duration_s=duration_s, tuned_paths=[p.path for p in s.parameters],
            profiles=profiles)
        if scenario.mechanism != setup.base.mechanism:
            raise ValueError(f"{where}: mechanism {scenario.mechanism!r}: expected the base's "
                             f"{setup.base.mechanism!r}")
        try:
            validate_scenario(scenario, description)
        except ValueError as error:
            raise ValueError(f"{where}: {error}") from None
        limits = bool(scenario.profile) and s.constraints.actuator_limits_under_profile
        bound = [float(b) for b in s.constraints.peak_applied_torque_Nm]  # checked in prepare
        bound = bound * setup.num_joints if len(bound) == 1 else bound
        one = dataclasses.replace(
            setup, base=scenario, base_yaml="", content=content(scenario), label=point.label,
            torque_bound_Nm=[] if limits else bound, actuator_limits=limits, conditions=[],
            held_out=[])
        for end in ("low", "high"):  # the bounds together (each alone: on the study's base)
            trial = one.trial_scenario({p.path: getattr(p, end) for p in s.parameters},
                                       scenario.name)
            try:
                validate_scenario(trial, description)
            except ValueError as error:
                raise ValueError(f"{where} with every parameter at its {end} bound: "
                                 f"{error}") from None
        out.append(one)
    return out


def _check_parameter(p: TuneParameter, base: Scenario) -> None:
    cls, _fills = _path_type(p.path)
    if p.type not in ("float", "int"):
        raise ValueError(f"parameter {p.path}: type = {p.type!r}: expected 'float' or 'int'")
    if (cls is int) != (p.type == "int"):
        raise ValueError(f"parameter {p.path}: type = {p.type!r} but the field holds "
                         f"{'integers' if cls is int else 'real numbers'}: give type "
                         f"{'int' if cls is int else 'float'}")
    try:
        _get(base, p.path)
    except IndexError:
        raise ValueError(f"parameter path {p.path!r}: the base {base.name} has no such entry "
                         "(the list is shorter)") from None
    if not (math.isfinite(p.low) and math.isfinite(p.high) and p.low < p.high):
        raise ValueError(f"parameter {p.path}: low = {p.low!r}, high = {p.high!r}: expected "
                         "finite bounds with low < high")
    if p.log and not p.low > 0:
        raise ValueError(f"parameter {p.path}: log = true needs low > 0 (low = {p.low!r})")
    if p.type == "int" and not (float(p.low).is_integer() and float(p.high).is_integer()):
        raise ValueError(f"parameter {p.path}: type int needs integer bounds "
                         f"(low = {p.low!r}, high = {p.high!r})")


def load_tune_spec(name_or_path: "str | Path") -> TuneSpec:
    """A spec from a YAML path, or by name from ``scenarios/tuning/`` (e.g. ``circle_ctc``).

    A relative base path is taken relative to the spec file. The spec is validated
    (:func:`prepare`); errors are one-line ``ValueError``.
    """
    spec, path = load_named_yaml(TuneSpec, name_or_path, tuning_dir(), "tuning spec")
    if not spec.name:
        spec.name = path.stem
    base = Path(spec.base)
    if base.suffix and not base.is_absolute() and (path.parent / base).exists():
        spec.base = str(path.parent / base)
    prepare(spec)
    return spec


# ------------------------------------------------------------------------------- the study
def _optuna():
    try:
        import optuna
    except ImportError:
        raise ValueError("drake-rbfn tune needs Optuna: pip install 'drake_rbfn[tune]'") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def _distributions(spec: TuneSpec) -> dict:
    optuna = _optuna()
    d = optuna.distributions
    return {p.path: d.IntDistribution(int(p.low), int(p.high), log=p.log) if p.type == "int"
            else d.FloatDistribution(float(p.low), float(p.high), log=p.log)
            for p in spec.parameters}


def _constraints_func(trial) -> tuple[float]:
    """The constraint a trial was told with (Optuna < 5 reads it through the sampler)."""
    return (float(trial.user_attrs.get("constraint", 0.0)),)


def _sampler(spec: TuneSpec, position: int):
    """The TPE sampler of the trial at ``position`` (0, 1, ...) in the study: seeded from the
    spec's seed and the position, so that a resumed study samples what it would have."""
    optuna = _optuna()
    seed = int(np.random.SeedSequence([spec.seed, position]).generate_state(1)[0])
    kwargs = {"seed": seed, "n_startup_trials": spec.startup_trials, "multivariate": True,
              "constant_liar": True}
    if not hasattr(optuna.trial.Trial, "set_constraint"):  # Optuna < 5
        kwargs["constraints_func"] = _constraints_func
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.samplers.TPESampler(**kwargs)


def _counted(trial) -> bool:
    """A trial with an outcome (counts towards the budget): told with a ``status``."""
    return trial.state.is_finished() and "status" in trial.user_attrs


def _requeue_running(study, log) -> int:
    """Mark the study's RUNNING trials (their process is gone) FAIL and enqueue their
    parameters again (``retry_of``), once each; returns how many."""
    optuna = _optuna()
    trials = study.get_trials(deepcopy=False)
    retried = {t.user_attrs.get("retry_of") for t in trials}
    running = [t for t in trials if t.state == optuna.trial.TrialState.RUNNING]
    for t in running:
        if t.number not in retried:  # enqueued first: a kill in between enqueues nothing twice
            attrs = {"retry_of": t.number}
            if t.user_attrs.get("conditions"):  # a robust trial's finished conditions: kept
                attrs["conditions"] = t.user_attrs["conditions"]
            study.enqueue_trial(t.params, user_attrs=attrs)
        study.tell(t.number, state=optuna.trial.TrialState.FAIL)
    if running:
        log(f"{len(running)} trial(s) were running when the tune stopped: marked failed "
            f"(stale: {', '.join(f'#{t.number}' for t in running)}) and asked again")
    return len(running)


class _Lock:
    """An exclusive lock on ``DIR/tune.lock``: one tune owns the study at a time."""

    def __init__(self, out: Path):
        self.file = open(out / "tune.lock", "w")
        try:
            fcntl.flock(self.file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.file.close()
            raise ValueError(f"another tune is running in {out}") from None

    def close(self) -> None:
        self.file.close()


def _run_task(setup: TuneSetup, params: dict, run_id: str, name: str) -> dict:
    """A task of the sweep's ``run_one``: ``setup``'s base with ``params``, as YAML text."""
    spec = setup.spec
    return {
        "run_id": run_id,
        "base_yaml": scenario_to_yaml(setup.trial_scenario(params, name)),
        "settings": {},
        "name": name,
        "max_ee_error_m": spec.divergence.max_ee_error_m,
        "check_period_s": spec.divergence.check_period_s,
        "stall": {"max_wall_s_per_sim_s": spec.max_wall_s_per_sim_s},
    }


def _tasks(setup: TuneSetup, trial, done: dict) -> list[dict]:
    """The trial's runs not yet ``done`` (label -> record): one, or one per condition
    (run ids ``N`` and ``N/k``)."""
    name = f"{setup.spec.name}-{trial.number}"
    if not setup.robust:
        return [_run_task(setup, trial.params, str(trial.number), name)]
    return [_run_task(c, trial.params, f"{trial.number}/{k}", f"{name}-{k}")
            for k, c in enumerate(setup.conditions) if c.label not in done]


def _record(setup: TuneSetup, outcome: dict) -> tuple[dict, float | None]:
    """``(attrs, value)``: a run's outcome as the user attributes of a trial, and its
    objective (None unless the run finished with a finite one)."""
    status = outcome["status"]
    metrics = {k: v for k, v in _flatten(outcome["metrics"]).items()
               if k in setup.metric_columns}
    value = metrics.get(setup.spec.objective.metric)
    error = outcome.get("error") or ""
    if status == "ok" and not (isinstance(value, float) and math.isfinite(value)):
        status, error = "failed", f"objective {setup.spec.objective.metric} = {value!r}"
    attrs = {"status": status, "metrics": metrics, "error": error,
             "t_reached_s": outcome.get("t_reached_s"),
             "run_wall_time_s": outcome.get("run_wall_time_s")}
    if status == "ok":
        constraint, reason = setup.constraint(metrics)
        attrs.update(constraint=constraint, infeasible_reason=reason)
    else:
        attrs.update(infeasible_reason=f"{status}: {error}")
    return attrs, (value if status == "ok" else None)


def _tell(study, trial, outcome: dict, setup: TuneSetup):
    """Record the outcome of ``run_one`` on ``trial`` and tell the study; the frozen trial."""
    attrs, value = _record(setup, outcome)
    for key, v in attrs.items():
        trial.set_user_attr(key, v)
    return _told(study, trial, attrs, value)


def _told(study, trial, attrs: dict, value: float | None):
    optuna = _optuna()
    if attrs["status"] == "ok":
        if hasattr(trial, "set_constraint"):  # Optuna >= 5; before, the sampler's function
            trial.set_constraint("torque", attrs["constraint"])
        return study.tell(trial, value)
    return study.tell(trial, state=optuna.trial.TrialState.PRUNED)  # FAIL: the stale only


def _condition_record(condition: TuneSetup, outcome: dict) -> dict:
    """A condition's outcome as stored in the trial's ``conditions`` attribute."""
    attrs, value = _record(condition, outcome)
    return {"objective": value, **attrs}


def _tell_robust(study, trial, records: dict, setup: TuneSetup):
    """Tell a robust trial from its conditions' records (label -> :func:`_condition_record`):
    the aggregate of their objectives and the largest of their constraints when every one
    finished, else pruned with the first failed condition's reason and label."""
    ordered = [(c.label, records[c.label]) for c in setup.conditions]
    failed = [(label, r) for label, r in ordered if r["status"] != "ok"]
    walls = [r.get("run_wall_time_s") or 0.0 for _, r in ordered]
    reached = [r["t_reached_s"] for _, r in ordered if r.get("t_reached_s") is not None]
    attrs = {"run_wall_time_s": float(sum(walls)), "t_reached_s": min(reached, default=None)}
    value = None
    if failed:
        label, first = failed[0]
        others = ", ".join(f"{r['status']} on {lb!r}" for lb, r in failed[1:])
        more = f" (also {others})" if others else ""
        attrs.update(status=first["status"], error=first["error"],
                     infeasible_reason=f"{first['status']} on {label!r}: {first['error']}"
                     + more)
    else:
        spec = setup.spec
        value = aggregate([r["objective"] for _, r in ordered], spec.aggregate,
                          spec.objective.direction)
        label, worst = max(ordered, key=lambda item: item[1]["constraint"])
        attrs.update(status="ok", error="", constraint=float(worst["constraint"]),
                     infeasible_reason=(f"on {label!r}: {worst['infeasible_reason']}"
                                        if worst["constraint"] > 0 else ""))
    for key, v in attrs.items():
        trial.set_user_attr(key, v)
    return _told(study, trial, attrs, value)


def _feasible(trial) -> bool:
    return (trial.user_attrs.get("status") == "ok"
            and trial.user_attrs.get("constraint", 0.0) <= 0)


def best_trial(study, direction: str):
    """The best feasible trial (the lower number on a tie), or None."""
    feasible = [t for t in study.get_trials(deepcopy=False) if _feasible(t)]
    if not feasible:
        return None
    sign = 1.0 if direction == "minimize" else -1.0
    return min(feasible, key=lambda t: (sign * t.value, t.number))


@dataclass
class TuneResult:
    """What :func:`tune` did and wrote."""

    setup: TuneSetup
    study: object  # the optuna.Study
    best: object | None  # the best feasible FrozenTrial
    counted: int  # trials with an outcome
    ran: int  # trials simulated by this call
    lost: list = field(default_factory=list)  # (trial number, worker error): asked again
    wall_time_s: float = 0.0  # s, this call
    files: list = field(default_factory=list)
    held_out: dict | None = None  # the held-out report (held_out_report), once judged


def tune(
    spec: "TuneSpec | str | Path",
    *,
    out_dir: "str | Path",
    trials: int | None = None,
    duration_s: float | None = None,
    profile: str | None = None,
    batch_size: int | None = None,
    workers: int = 1,
    executor: cf.Executor | None = None,
    storage: str | None = None,
    figures: bool = True,
    log: Callable[[str], None] | None = None,
) -> TuneResult:
    """Run the study of ``spec`` up to its budget (resuming what ``out_dir`` holds) and write
    ``trials.csv``, ``best.yaml``, ``figures/`` and ``summary.md`` there.

    Args:
        spec: a :class:`TuneSpec`, or a spec name / YAML path (:func:`load_tune_spec`).
        out_dir: the folder of the outputs and, by default, the study (``study.db``).
        trials: the budget instead of the spec's (trials with an outcome, in all).
        duration_s: every trial's simulated time, s (a shortened run, as ``compare``).
        profile: a profile instead of the spec's (the constraint becomes the actuators'
            limits when ``constraints.actuator_limits_under_profile``).
        batch_size: trials asked together instead of the spec's (the trials depend on it).
        workers: local processes (1: this process), when there is no ``executor``.
        executor: any ``concurrent.futures.Executor`` (a Dask ``Client.get_executor()``);
            not shut down here.
        storage: an Optuna storage URL (default ``sqlite:///DIR/study.db``).
        figures: draw the figures.
        log: a function for one-line messages (default: none).

    A ``KeyboardInterrupt`` marks the trials in flight stale (asked again on the next start)
    and propagates.
    """
    start = time.perf_counter()
    log = log or (lambda _line: None)
    if not isinstance(spec, TuneSpec):
        spec = load_tune_spec(spec)
    spec = copy.deepcopy(spec)
    if trials is not None:
        spec.trials = trials
    if batch_size is not None:
        spec.batch_size = batch_size
    setup = prepare(spec, duration_s=duration_s, profile=profile)
    spec = setup.spec  # with the profile
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers = {workers!r}: expected an integer >= 1")
    optuna = _optuna()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lock = _Lock(out)
    own = None
    try:
        url = storage or f"sqlite:///{(out / STUDY_FILE).resolve()}"
        study = optuna.create_study(
            study_name=spec.name, storage=url, load_if_exists=True,
            direction=spec.objective.direction, sampler=_sampler(spec, 0))
        stored = study.user_attrs.get("fingerprint")
        if stored is None:
            study.set_user_attr("fingerprint", setup.fingerprint())
            study.set_user_attr("spec", json.loads(json.dumps(asdict(spec))))
        elif stored != setup.fingerprint():
            raise ValueError(
                f"the study {spec.name!r} in {url} was made with other settings (base scenario, "
                "--duration, --profile, parameters, objective, constraints, conditions or "
                "aggregate): use another --out or --storage, or the same settings")
        _requeue_running(study, log)
        counted = sum(_counted(t) for t in study.get_trials(deepcopy=False))
        todo = max(0, spec.trials - counted)
        log(f"tune {spec.name}: {spec.trials} trials, {counted} done, {todo} to run "
            f"(batches of {spec.batch_size})")
        if executor is None and workers > 1 and (todo > 0 or setup.held_out):
            executor = own = cf.ProcessPoolExecutor(
                max_workers=workers, initializer=_init_worker, initargs=(os.getpid(),))
        distributions = _distributions(spec)
        ran = 0
        lost: list = []
        in_flight: dict = {}  # trial number -> trial
        records: dict = {}  # a robust trial's number -> its conditions' records so far
        try:
            while counted < spec.trials and not lost:
                # the rest of this batch: positions up to the next multiple of batch_size
                size = min(spec.batch_size - counted % spec.batch_size, spec.trials - counted)
                tasks = []
                ready = []  # retries whose every condition finished before a kill
                for k in range(size):
                    study.sampler = _sampler(spec, counted + k)
                    trial = study.ask(distributions)
                    in_flight[trial.number] = trial
                    records[trial.number] = dict(trial.user_attrs.get("conditions", {}))
                    todo_runs = _tasks(setup, trial, records[trial.number])
                    tasks += todo_runs
                    if not todo_runs:
                        ready.append(trial.number)
                outcomes = _execute(tasks, executor, len(tasks), lost)
                try:
                    for number in ready:
                        counted, ran = _finish(study, in_flight.pop(number),
                                               records.pop(number), setup, counted, ran, log)
                    for outcome in outcomes:
                        number, _, k = outcome["run_id"].partition("/")
                        number = int(number)
                        trial = in_flight[number]
                        if setup.robust:
                            condition = setup.conditions[int(k)]
                            records[number][condition.label] = _condition_record(condition,
                                                                                 outcome)
                            trial.set_user_attr("conditions", records[number])
                            if len(records[number]) < len(setup.conditions):
                                continue
                        counted, ran = _finish(study, in_flight.pop(number), records.pop(number),
                                               setup, counted, ran, log, outcome)
                finally:
                    outcomes.close()
                _write_trials(study, setup, out / TRIALS_FILE)
        except KeyboardInterrupt:
            if own is not None:
                _terminate(own)
            raise
        finally:
            if in_flight:  # interrupted or lost: asked again now, not on the next start
                _requeue_running(study, log)
        for run_id, error in lost:
            log(f"trial #{run_id.partition('/')[0]} got no outcome (a run's worker failed: "
                f"{error}); it is asked again on the next start")
        result = TuneResult(setup, study, best_trial(study, spec.objective.direction), counted,
                            ran, lost)
        if setup.held_out and counted >= spec.trials and not lost:
            if result.best is None:
                log("no feasible trial: the held-out points are not judged")
            else:
                try:
                    result.held_out = judge_held_out(study, setup, result.best, executor, lost,
                                                     log)
                except KeyboardInterrupt:
                    if own is not None:
                        _terminate(own)
                    raise
        result.files = write_outputs(result, out, figures=figures, log=log)
        result.wall_time_s = time.perf_counter() - start
        summary = summary_markdown(result)
        (out / SUMMARY_FILE).write_text(summary)
        result.files.append(out / SUMMARY_FILE)
        return result
    finally:
        if own is not None:
            own.shutdown(wait=True, cancel_futures=True)
        lock.close()


def judge_held_out(study, setup: TuneSetup, best, executor, lost: list,
                   log: Callable[[str], None]) -> dict:
    """Run the best trial's gains and the base's own (hand-tuned) gains on every held-out
    point; each outcome is stored in the study's user attribute ``held_out`` as it finishes,
    and what is stored for the same winner and points is not run again. The report
    (:func:`held_out_report`)."""
    points = [[h.label, h.content] for h in setup.held_out]
    key = hashlib.sha256(json.dumps({"trial": best.number, "params": best.params,
                                     "points": points}, sort_keys=True).encode()).hexdigest()
    stored = study.user_attrs.get("held_out") or {}
    runs = dict(stored.get("runs", {})) if stored.get("key") == key[:16] else {}
    gains = {"tuned": best.params, "hand": {}}
    tasks = [_run_task(h, params, f"{k}/{who}", f"{setup.spec.name}-held_out-{k}-{who}")
             for k, h in enumerate(setup.held_out) for who, params in gains.items()
             if f"{k}/{who}" not in runs]
    total = 2 * len(setup.held_out)
    log(f"held out: trial #{best.number}'s gains and the base's on {len(setup.held_out)} "
        f"points, {total - len(tasks)} of {total} runs stored, {len(tasks)} to run")
    scale, unit = _scale(setup.spec.objective.metric)
    outcomes = _execute(tasks, executor, None, lost)
    try:
        for outcome in outcomes:
            k, _, who = outcome["run_id"].partition("/")
            point = setup.held_out[int(k)]
            record = _condition_record(point, outcome)
            runs[outcome["run_id"]] = record
            study.set_user_attr("held_out", {"key": key[:16], "trial": best.number,
                                             "runs": runs})
            what = (f"{scale * record['objective']:.4g}{unit}" if record["status"] == "ok"
                    else record["infeasible_reason"][:120])
            log(f"[held out {len(runs)}/{total}] {point.label!r}, {who} gains: {what}, "
                f"{outcome.get('run_wall_time_s') or 0.0:.1f} s")
    finally:
        outcomes.close()
    return held_out_report(setup, best, runs)


def held_out_report(setup: TuneSetup, best, runs: dict) -> dict:
    """Per held-out point the tuned and the hand-tuned gains' status, objective, constraint
    and the ratio tuned / hand, and the spec's aggregate over the points of each (None when a
    run did not finish)."""
    spec = setup.spec
    points = []
    for k, (h, point) in enumerate(zip(setup.held_out, spec.held_out, strict=True)):
        entry = {"label": h.label, "point": point_text(point, spec.profile)}
        for who in ("tuned", "hand"):
            r = runs.get(f"{k}/{who}")
            entry[who] = None if r is None else {
                "status": r["status"], "objective": r["objective"],
                "constraint": r.get("constraint"),
                "feasible": r["status"] == "ok" and r.get("constraint", 0.0) <= 0,
                "infeasible_reason": r["infeasible_reason"]}
        t, b = entry["tuned"], entry["hand"]
        entry["ratio_to_hand"] = (t["objective"] / b["objective"] if t and b and finite(
            t["objective"]) and finite(b["objective"]) and b["objective"] != 0 else None)
        points.append(entry)
    summary = {"kind": spec.aggregate.kind, "q": spec.aggregate.q, "points": len(points),
               "trial": best.number}
    for who in ("tuned", "hand"):
        values = [p[who]["objective"] for p in points if p[who] and finite(p[who]["objective"])]
        summary[f"unfinished_{who}"] = len(points) - len(values)
        summary[who] = (aggregate(values, spec.aggregate, spec.objective.direction)
                        if values and len(values) == len(points) else None)
    return {"aggregate": summary, "points": points}


def _finish(study, trial, records: dict, setup: TuneSetup, counted: int, ran: int, log,
            outcome: dict | None = None) -> tuple[int, int]:
    """Tell a trial whose runs are all in; the counts after it."""
    if setup.robust:
        frozen = _tell_robust(study, trial, records, setup)
    else:
        frozen = _tell(study, trial, outcome, setup)
    log(_trial_line(frozen, counted + 1, setup.spec, study, setup))
    return counted + 1, ran + 1


def _trial_line(frozen, counted: int, spec: TuneSpec, study, setup: TuneSetup) -> str:
    a = frozen.user_attrs
    metric = spec.objective.metric
    scale, unit = _scale(metric)
    if a["status"] == "ok":
        what = f"{metric} {scale * frozen.value:.4g}{unit}"
        if setup.robust:
            each = ", ".join(f"{c.label} {scale * a['conditions'][c.label]['objective']:.4g}"
                             for c in setup.conditions)
            what = f"{spec.aggregate.kind} {what} ({each})"
        what += "" if a["constraint"] <= 0 else f", infeasible ({a['infeasible_reason']})"
    else:
        what = a["infeasible_reason"][:160]
    best = best_trial(study, spec.objective.direction)
    best_text = f"; best #{best.number} {scale * best.value:.4g}{unit}" if best else ""
    wall = a.get("run_wall_time_s") or 0.0
    return f"[{counted}/{spec.trials}] trial #{frozen.number}: {what}, {wall:.1f} s{best_text}"


def _scale(metric: str) -> tuple[float, str]:
    """Metres shown in mm."""
    return (1e3, " mm") if metric.split(".")[0].endswith("_m") else (1.0, "")


# -------------------------------------------------------------------------------- outputs
def trial_rows(study, setup: TuneSetup) -> tuple[list[str], list[dict]]:
    """``(columns, rows)``: one row per finished trial (stale ones too), by number."""
    spec = setup.spec
    params = [p.path for p in spec.parameters]
    # a robust study: each condition's objective and constraint (its metrics: conditions.csv)
    metrics = [f"{what}[{c.label}]" for what in ("objective", "constraint")
               for c in setup.conditions] or setup.metric_columns
    columns = ["number", "state", "status", "feasible", "objective", "constraint",
               "infeasible_reason", *params, *metrics, "t_reached_s", "run_wall_time_s",
               "retry_of", "error"]
    trials = study.get_trials(deepcopy=False)
    retried = {t.user_attrs["retry_of"]: t.number for t in trials if "retry_of" in t.user_attrs}
    rows = []
    for t in trials:
        if not t.state.is_finished():
            continue
        a = t.user_attrs
        row = {"number": t.number, "state": t.state.name, "status": a.get("status", STALE),
               "feasible": _feasible(t), "objective": t.value,
               "constraint": a.get("constraint"), **t.params, **a.get("metrics", {}),
               **{k: a.get(k) for k in ("t_reached_s", "run_wall_time_s", "retry_of", "error")},
               "infeasible_reason": a.get("infeasible_reason", "")}
        for label, r in a.get("conditions", {}).items():
            row[f"objective[{label}]"] = r.get("objective")
            row[f"constraint[{label}]"] = r.get("constraint")
        if "status" not in a:
            again = retried.get(t.number)
            row["infeasible_reason"] = ("running when the tune stopped; asked again"
                                        + (f" as trial #{again}" if again is not None else ""))
        rows.append(row)
    return columns, rows


def condition_rows(study, setup: TuneSetup) -> tuple[list[str], list[dict]]:
    """``(columns, rows)``: a robust study's runs, one row per trial (stale ones too: the
    conditions they finished) and condition, with every metric."""
    columns = ["number", "condition", "status", "feasible", "objective", "constraint",
               "infeasible_reason", *setup.metric_columns, "t_reached_s", "run_wall_time_s",
               "error"]
    rows = []
    for t in study.get_trials(deepcopy=False):
        records = t.user_attrs.get("conditions", {})
        for c in setup.conditions:
            r = records.get(c.label)
            if r is None:
                continue
            rows.append({"number": t.number, "condition": c.label, **r, **r["metrics"],
                         "feasible": r["status"] == "ok" and r.get("constraint", 0.0) <= 0})
    return columns, rows


def _write_csv(path: Path, columns: list[str], rows: list[dict]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, restval="")
        writer.writeheader()
        writer.writerows({k: _cell(row.get(k)) for k in columns} for row in rows)
    os.replace(tmp, path)


def _write_trials(study, setup: TuneSetup, path: Path) -> None:
    _write_csv(path, *trial_rows(study, setup))
    if setup.robust:
        _write_csv(path.with_name(CONDITIONS_FILE), *condition_rows(study, setup))


def best_scenario(result: TuneResult) -> Scenario | None:
    """The best trial's scenario (as it ran; a robust study's: on its first condition), named
    ``<spec>_best``."""
    if result.best is None:
        return None
    return result.setup.runs[0].trial_scenario(result.best.params,
                                               f"{result.setup.spec.name}_best")


def write_outputs(result: TuneResult, out: Path, *, figures: bool = True,
                  log: Callable[[str], None] = print) -> list[Path]:
    """``trials.csv``, ``best.yaml`` (when a trial is feasible) and ``figures/``."""
    study, setup = result.study, result.setup
    spec = setup.spec
    _write_trials(study, setup, out / TRIALS_FILE)
    files = [out / TRIALS_FILE] + ([out / CONDITIONS_FILE] if setup.robust else [])
    scenario = best_scenario(result)
    if scenario is not None:
        validate_scenario(scenario)
        best = result.best
        scale, unit = _scale(spec.objective.metric)
        value, where = best.value, ""
        if setup.robust:
            first = setup.conditions[0].label
            value = best.user_attrs["conditions"][first]["objective"]
            where = (f" on the condition {first!r} (the study's objective, "
                     f"{describe(spec.aggregate, spec.objective.metric, len(setup.conditions))}"
                     f": {scale * best.value:.6g}{unit})")
        header = (
            f"# The best feasible trial of tune {spec.name}: trial #{best.number}, "
            f"{spec.objective.metric} = {scale * value:.6g}{unit} over "
            f"[{scenario.metric_window_start_s:g} s, {scenario.duration_s:g} s]{where}.\n"
            + "".join(f"#   {k} = {v!r}\n" for k, v in best.params.items())
            + f"# Runs as it was evaluated: drake-rbfn simulate {out / BEST_FILE}\n")
        (out / BEST_FILE).write_text(header + scenario_to_yaml(scenario))
        files.append(out / BEST_FILE)
        counted = [t for t in study.trials if t.state.name in ("COMPLETE", "PRUNED")]
        record = {"study": spec.name, "base": spec.base, "trials": len(counted),
                  "best_trial": best.number, "metric": spec.objective.metric,
                  "value": best.value, "params": best.params,
                  "profile": scenario.profile}
        if setup.robust:
            record["aggregate"] = asdict(spec.aggregate)
            record["conditions"] = {c.label: best.user_attrs["conditions"][c.label]["objective"]
                                    for c in setup.conditions}
        if result.held_out is not None:
            record["held_out"] = result.held_out
        (out / TUNING_FILE).write_text(json.dumps(record, indent=2) + "\n")
        files.append(out / TUNING_FILE)
    else:
        log(f"no feasible trial: {BEST_FILE} not written")
    if result.held_out is not None:
        files += write_held_out(result, out)
    if figures:
        files += draw_figures(study, setup, out / FIGURES_DIR, log=log)
    return files


def write_held_out(result: TuneResult, out: Path) -> list[Path]:
    """``held_out.csv`` (one row per point and gains, every metric, from the study's
    storage) and ``held_out.md`` (the table of :func:`held_out_markdown`)."""
    setup = result.setup
    runs = (result.study.user_attrs.get("held_out") or {}).get("runs", {})
    columns = ["point", "label", "gains", "status", "feasible", "objective", "constraint",
               "infeasible_reason", *setup.metric_columns, "t_reached_s", "run_wall_time_s",
               "error"]
    rows = []
    for k, h in enumerate(setup.held_out):
        for who in ("tuned", "hand"):
            r = runs.get(f"{k}/{who}")
            if r is not None:
                rows.append({"point": k, "label": h.label, "gains": who, **r, **r["metrics"],
                             "feasible": r["status"] == "ok" and r.get("constraint", 0.0) <= 0})
    _write_csv(out / HELD_OUT_FILE, columns, rows)
    (out / HELD_OUT_MARKDOWN).write_text(
        f"# tune {setup.spec.name}: the held-out points\n\n" + held_out_markdown(result))
    return [out / HELD_OUT_FILE, out / HELD_OUT_MARKDOWN]


def held_out_markdown(result: TuneResult) -> str:
    """The held-out table: per point the winner's and the base's (hand-tuned) objective and
    their ratio, then the aggregate of each beside the study's tuned objective."""
    setup, report = result.setup, result.held_out
    spec = setup.spec
    metric = spec.objective.metric
    scale, unit = _scale(metric)
    unit = unit.strip()

    def cell(r) -> str:
        if r is None:
            return "not run"
        if r["status"] != "ok":
            return r["status"]
        return f"{scale * r['objective']:.4g}" + ("" if r["feasible"] else " (infeasible)")

    lines = [f"Trial #{report['aggregate']['trial']}'s gains (tuned) and the base's own "
             f"(hand) on each held-out point; {metric}" + (f" [{unit}]" if unit else "")
             + "; infeasible: the constraint does not hold there.", "",
             "| point | profile; overrides | tuned | hand | tuned / hand |",
             "|---|---|---:|---:|---:|"]
    for p in report["points"]:
        ratio = "-" if p["ratio_to_hand"] is None else f"{p['ratio_to_hand']:.3g}"
        lines.append(f"| {p['label']} | {p['point']} | {cell(p['tuned'])} | {cell(p['hand'])} "
                     f"| {ratio} |")
    a = report["aggregate"]
    what = describe(spec.aggregate, metric, a["points"]).replace("conditions", "points")

    def value(who: str) -> str:
        v = a[who]
        if v is None:
            return f"none ({a[f'unfinished_{who}']} of {a['points']} did not finish)"
        return f"{scale * v:.4g}{' ' + unit if unit else ''}"

    tuned_on = (describe(spec.aggregate, metric, len(setup.conditions)) if setup.robust
                else metric)
    best = result.best
    lines += ["", f"Held out, {what}: tuned {value('tuned')}, hand {value('hand')}; the "
              f"study's objective ({tuned_on}): {scale * best.value:.4g}"
              f"{' ' + unit if unit else ''}.", ""]
    return "\n".join(lines)


def draw_figures(study, setup: TuneSetup, folder: Path, *,
                 log: Callable[[str], None] = print) -> list[Path]:
    """The optimisation history, the parameters' importances and the objective against each
    parameter (``optuna.visualization.matplotlib``), as PNG; a figure that cannot be drawn
    (too few trials, a missing optional dependency) is skipped with one line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    optuna = _optuna()
    vis = optuna.visualization.matplotlib
    folder.mkdir(parents=True, exist_ok=True)
    metric = setup.spec.objective.metric
    log_scale = metric.split(".")[0].endswith("_m")  # errors span decades
    written = []
    for name, draw in (("history", vis.plot_optimization_history),
                       ("importances", vis.plot_param_importances),
                       ("slice", vis.plot_slice)):
        path = folder / f"{name}.png"
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                axes = draw(study, target_name=(f"{setup.spec.aggregate.kind} of {metric}"
                                                if setup.robust else metric))
            for ax in np.atleast_1d(axes).ravel():
                if log_scale and name != "importances" and ax.has_data():
                    ax.set_yscale("log")
            figure = np.atleast_1d(axes).ravel()[0].figure
            figure.savefig(path, dpi=120, bbox_inches="tight")
            plt.close(figure)
            written.append(path)
        except ImportError as error:
            log(f"skipped {path.name}: it needs {error.name or error} (not installed)")
        except Exception as error:  # too few trials for it, ...: the study is still written
            log(f"skipped {path.name}: {type(error).__name__}: {' '.join(str(error).split())}")
        finally:
            plt.close("all")
    return written


def summary_markdown(result: TuneResult) -> str:
    """The one-screen summary: the best trial and its parameters beside the base's, the
    trials by state, the wall time."""
    setup, study = result.setup, result.study
    spec, base = setup.spec, setup.base
    metric = spec.objective.metric
    scale, unit = _scale(metric)
    first = setup.runs[0]
    if first.actuator_limits:
        constraint = f"no torque above the actuators' limits (profile {first.base.profile})"
    elif first.torque_bound_Nm:
        constraint = ("peak applied torque <= "
                      + ", ".join(f"{b:.4g}" for b in first.torque_bound_Nm) + " N m")
    else:
        constraint = "none besides finishing the run"
    objective = metric
    if setup.robust:
        objective = describe(spec.aggregate, metric, len(setup.conditions))
        if len({c.actuator_limits for c in setup.conditions}) > 1:
            constraint = ("no torque above the actuators' limits under a profile, else the "
                          "peak torque bound")
        constraint = f"on every condition, {constraint}"
    lines = [
        f"# tune {spec.name}: {objective} ({spec.objective.direction})", "",
        f"Base {base.name}, {spec.trials} trials of {base.duration_s:g} s (metrics over "
        f"[{base.metric_window_start_s:g} s, {base.duration_s:g} s]), TPE seed {spec.seed}, "
        f"batches of {spec.batch_size}; constraint: {constraint}.", ""]
    best = result.best
    if best is None:
        lines += ["No feasible trial.", ""]
    else:
        lines += [f"Best: trial #{best.number}, {objective} = {scale * best.value:.4g}{unit}.",
                  "", "| parameter | best | base | range |", "|---|---:|---:|---|"]
        base_values = setup.base_values()
        for p in spec.parameters:
            value = best.params[p.path]
            lines.append(f"| {p.path} | {value:.4g} | {_text(base_values[p.path])} "
                         f"| [{p.low:g}, {p.high:g}]{' log' if p.log else ''} |")
        lines.append("")
    if setup.robust:
        lines += [f"Conditions (every trial runs on each){'' if best is None else '; the best'}:",
                  "", "| condition | profile; overrides | best | constraint |",
                  "|---|---|---:|---:|"]
        for c, point in zip(setup.conditions, spec.conditions, strict=True):
            r = best.user_attrs["conditions"][c.label] if best is not None else None
            value = "-" if r is None else f"{scale * r['objective']:.4g}"
            bound = "-" if r is None else f"{r['constraint']:.3g}"
            lines.append(f"| {c.label} | {point_text(point, spec.profile)} | {value} "
                         f"| {bound} |")
        lines.append("")
    if result.held_out is not None:
        lines += ["## Held out", "", held_out_markdown(result)]
    _columns, rows = trial_rows(study, setup)
    counts = {"feasible": 0, "infeasible": 0, "diverged": 0, "stalled": 0, "failed": 0,
              STALE: 0}
    for row in rows:
        key = row["status"]
        if key == "ok":
            key = "feasible" if row["feasible"] else "infeasible"
        counts[key] = counts.get(key, 0) + 1
    lines.append(f"Trials: {result.counted} with an outcome: "
                 + ", ".join(f"{n} {k}" for k, n in counts.items() if k != STALE)
                 + (f"; {counts[STALE]} stale (running when a tune stopped, asked again)"
                    if counts[STALE] else "") + ".")
    run_wall = sum(row.get("run_wall_time_s") or 0.0 for row in rows)
    starts = [t.datetime_start for t in study.get_trials(deepcopy=False) if t.datetime_start]
    ends = [t.datetime_complete for t in study.get_trials(deepcopy=False)
            if t.datetime_complete]
    span = (max(ends) - min(starts)).total_seconds() if starts and ends else 0.0
    lines += ["", f"Wall time: {run_wall:.0f} s of trials, {span:.0f} s from the first trial to "
              f"the last; this call {result.wall_time_s:.0f} s ({result.ran} trials run)."]
    if result.lost:
        lines.append(f"{len(result.lost)} trial(s) got no outcome (worker failure): run the same "
                     "command again.")
    return "\n".join(lines) + "\n"


def _text(value) -> str:
    if isinstance(value, list):
        return ", ".join(f"{v:.4g}" for v in value)
    return f"{value:.4g}"
