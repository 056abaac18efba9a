"""Batch simulations: parameter sweeps over scenario fields, on local processes or Dask.

(No ``from __future__ import annotations`` here: the YAML loader needs real field types.)

A sweep spec (:class:`SweepSpec`, typed YAML loaded like the scenarios) starts from one or
more base scenarios and varies scenario fields named by dotted paths into
:class:`~drake_rbfn.scenario.Scenario`::

    name: mismatch
    bases: [circle_ctc, circle_weights, circle_full]  # names or YAML paths; crossed with all
    fixed:                                             # set in every run, not varied
      - {path: duration_s, value: 5.0}
    grid:                                              # the Cartesian product of the axes
      - path: controller.nominal_com_scale             # the controllers' model (the plant's
        range: {start: 0.5, stop: 1.5, num: 11}        # own is plant.com_scale)
      - path: plant.disturbance.magnitude_Nm
        values: [0.0, 1.0, [2.0, 0.0]]                 # a number fills a per-joint list
      - path: controller.rbfn.num_units                # zip_with: varied together with it
        values: [9, 25]
        zip_with:
          - {path: controller.rbfn.centre_grid, values: [[-1, 0, 1], [-1, -0.5, 0, 0.5, 1]]}
    random:                                            # seeded joint samples, x the grid
      num: 20
      seed: 1
      parameters:
        - {path: plant.friction.coulomb_Nm, distribution: uniform, low: 0.0, high: 0.6}
        - {path: controller.rbfn.learning_rate_weights, distribution: log_uniform,
           low: 1.0e-3, high: 1.0e-1}
    divergence: {max_ee_error_m: 0.05, check_period_s: 0.1}
    plot: {x: controller.nominal_com_scale, y: ee_rms_error_norm_m}

Every run is the base scenario with the fixed and varied values set, validated before
anything runs (``ValueError`` naming the field and value). Its ``run_id`` is a hash of its
base scenario (every field), its values and the divergence bound, so a re-run of the same spec
(or of an extended one) into the same folder skips what is already in ``results.csv``.

:func:`sweep` runs the runs through a ``concurrent.futures`` executor (in this process when
there is none; :class:`~concurrent.futures.ProcessPoolExecutor` or a Dask
``Client.get_executor()`` otherwise). Each worker builds its own diagram from the scenario as
YAML text (diagrams and ``SimulatorConfig`` do not pickle). A run that fails - an exception
while building or simulating (unreachable path, integrator failure, non-positive RBFN
variance) or a divergence (non-finite state or end-effector error above the bound, checked
every ``check_period_s`` and stopping that run early) - is a row with its status and error;
the sweep goes on. Rows are appended to ``results.csv`` and flushed as each run finishes.
"""

import concurrent.futures as cf
import copy
import csv
import dataclasses
import fcntl
import hashlib
import io
import itertools
import json
import math
import os
import sys
import time
import traceback
import typing
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .metrics import tracking_metrics
from .scenario import (
    Scenario,
    load_named_yaml,
    load_scenario,
    scenario_dir,
    scenario_from_yaml,
    scenario_to_yaml,
    validate_scenario,
)

Value = list[float] | float | int | str | bool
"""A parameter value in a spec: a number, a string, a boolean or a list of numbers."""

STATUSES = ("ok", "diverged", "failed")
RESULTS_FILE = "results.csv"
FAILURES_FILE = "failures.log"
PLOT_FILE = "summary.png"
RUN_COLUMNS = ("run_id", "status", "base")
TAIL_COLUMNS = ("t_reached_s", "run_wall_time_s", "error")
TIMING_COLUMNS = ("wall_time_s", "run_wall_time_s")
"""Columns that measure the machine, not the run (they differ between executions)."""
DERIVED_METRIC = "ee_rms_error_norm_m"
"""RMS of the end-effector error's norm over the window: hypot of the x and y RMS errors."""
_SWEEPABLE = (float, int, str, bool, list[float])
_MAX_ERROR_CHARS = 2000


# ---------------------------------------------------------------------------------- the spec
@dataclass
class Range:
    """``num`` values from ``start`` to ``stop`` (both included)."""

    start: float = 0.0
    stop: float = 1.0
    num: int = 2  # >= 1
    spacing: str = "linear"  # "linear" or "log" (geometric; start and stop > 0)


@dataclass
class Parameter:
    """One scenario field and its values: ``values``, or a ``range``."""

    path: str = ""  # dotted Scenario field, e.g. plant.com_scale
    values: list[Value] = field(default_factory=list)
    range: Range | None = None


@dataclass
class Axis(Parameter):
    """A grid axis; ``zip_with`` fields take their k-th value together with this one's."""

    zip_with: list[Parameter] = field(default_factory=list)


@dataclass
class Setting:
    """A field set to one value in every run."""

    path: str = ""
    value: Value = 0.0


@dataclass
class RandomParameter:
    """A field drawn per sample: uniform or log_uniform in [low, high], normal(mean, std), or
    choice among ``values``. ``size`` = 0 draws one number (filling a per-joint list), n > 0 a
    list of n independent draws."""

    path: str = ""
    distribution: str = "uniform"  # "uniform", "log_uniform", "normal" or "choice"
    low: float = 0.0
    high: float = 1.0
    mean: float = 0.0
    std: float = 1.0
    values: list[Value] = field(default_factory=list)  # choice
    size: int = 0


@dataclass
class RandomSamples:
    """``num`` joint draws of ``parameters`` from a generator seeded with ``seed``."""

    num: int = 0
    seed: int = 0
    parameters: list[RandomParameter] = field(default_factory=list)


@dataclass
class DivergenceConfig:
    """When to stop a run early and record it as diverged."""

    max_ee_error_m: float = 0.05  # m, |p - p_d| bound (the paper's errors are ~1-5 mm)
    check_period_s: float = 0.1  # s; a multiple of the plant step keeps SAP results unchanged


@dataclass
class PlotConfig:
    """The summary plot: ``y`` against ``x``, one line per value of ``group``."""

    x: str = ""  # a varied parameter (default: the first numeric one)
    y: str = DERIVED_METRIC  # a metric column
    group: str = ""  # a column (default: base when there are several, else none)


@dataclass
class SweepSpec:
    """A batch of runs: bases x random samples x the grid (see the module docstring)."""

    name: str = ""  # defaults to the file's stem
    bases: list[str] = field(default_factory=lambda: ["circle_full"])  # names or YAML paths
    fixed: list[Setting] = field(default_factory=list)
    grid: list[Axis] = field(default_factory=list)
    random: RandomSamples = field(default_factory=RandomSamples)
    divergence: DivergenceConfig = field(default_factory=DivergenceConfig)
    plot: PlotConfig = field(default_factory=PlotConfig)


def sweep_dir() -> Path:
    """The packaged ready sweeps (``scenarios/sweeps/``)."""
    return scenario_dir() / "sweeps"


def load_sweep_spec(name_or_path: "str | Path") -> SweepSpec:
    """A spec from a YAML path, or by name from ``scenarios/sweeps/`` (e.g. ``mismatch``).

    Relative base paths are taken relative to the spec file. The spec is validated (see
    :func:`expand`); errors are one-line ``ValueError``.
    """
    spec, path = load_named_yaml(SweepSpec, name_or_path, sweep_dir(), "sweep spec")
    if not spec.name:
        spec.name = path.stem
    spec.bases = [_resolve_base(b, path.parent) for b in spec.bases]
    expand(spec)  # validate now
    return spec


def _resolve_base(base: str, spec_dir: Path) -> str:
    p = Path(base)
    if p.suffix and not p.is_absolute() and (spec_dir / p).exists():
        return str(spec_dir / p)
    return base


# ------------------------------------------------------------------------------ field paths
def _field_types(cls) -> dict | None:
    """Field name -> type of a dataclass or a Drake serialisable struct; None for a value."""
    if dataclasses.is_dataclass(cls):
        return typing.get_type_hints(cls)
    fields = getattr(cls, "__fields__", None)
    if isinstance(fields, tuple) and all(hasattr(f, "name") for f in fields):
        return {f.name: f.type for f in fields}
    return None


def field_type(path: str) -> type:
    """The type of the Scenario field at the dotted ``path``; ``ValueError`` if it has none."""
    if not isinstance(path, str) or not path:
        raise ValueError(f"parameter path {path!r}: expected a dotted Scenario field")
    cls = Scenario
    parts = path.split(".")
    for i, part in enumerate(parts):
        types = _field_types(cls)
        where = ".".join(parts[:i]) or "Scenario"
        if types is None:
            raise ValueError(f"parameter path {path!r}: {where} is a value, not a group of fields")
        if part not in types:
            raise ValueError(
                f"parameter path {path!r}: {where} has no field {part!r} "
                f"(fields: {', '.join(types)})"
            )
        cls = types[part]
    types = _field_types(cls)
    if types is not None:
        raise ValueError(
            f"parameter path {path!r} is a group of fields: name one of {', '.join(types)}"
        )
    if path == "name" or cls not in _SWEEPABLE:
        raise ValueError(f"parameter path {path!r} ({cls}) cannot be swept")
    return cls


def _get(obj, path: str):
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def _set(obj, path: str, value) -> None:
    *head, last = path.split(".")
    for part in head:
        obj = getattr(obj, part)
    setattr(obj, last, value)


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _coerce(path: str, cls: type, value, current):
    """``value`` as the field's type (a number fills a per-joint list); ValueError if not."""
    if isinstance(value, np.generic):
        value = value.item()
    bad = ValueError(f"{path} = {value!r}: expected {getattr(cls, '__name__', cls)}")
    if cls is float:
        if not _is_number(value):
            raise bad
        return float(value)
    if cls is int:
        if _is_number(value) and float(value).is_integer():
            return int(value)
        raise bad
    if cls is bool or cls is str:
        if not isinstance(value, cls):
            raise bad
        return value
    # list[float]
    if _is_number(value):
        return [float(value)] * max(1, len(current))
    if isinstance(value, list | tuple) and all(_is_number(v) for v in value) and value:
        return [float(v) for v in value]
    raise ValueError(f"{path} = {value!r}: expected a number or a list of numbers")


def _normalised(path: str, cls: type, value):
    """A varied value as recorded in the table: checked, numbers as the field's type."""
    if cls == list[float] and _is_number(value):
        return float(value)
    return _coerce(path, cls, value, [0.0])


def _plain(value):
    """A JSON/YAML-ready copy of a parameter value (numpy scalars to Python)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, list | tuple | np.ndarray):
        return [_plain(v) for v in value]
    return value


# ------------------------------------------------------------------------------ expansion
@dataclass(frozen=True)
class Run:
    """One run of a sweep: its base, varied values (the table's columns) and scenario: the
    base (as YAML, every field) with ``settings`` (fixed and varied, as the fields' types)."""

    run_id: str
    base: str  # the base scenario's name
    params: dict  # varied path -> value as recorded
    base_yaml: str
    settings: dict  # path -> value set on the base
    name: str = ""  # the scenario's name: ``<sweep>-<run_id>``

    def scenario(self) -> Scenario:
        return _scenario(self.base_yaml, self.settings, self.name)


def _scenario(base_yaml: str, settings: dict, name: str) -> Scenario:
    scenario = scenario_from_yaml(base_yaml)
    for path, value in settings.items():
        _set(scenario, path, copy.copy(value))
    scenario.name = name
    validate_scenario(scenario)
    return scenario


def _values(p: Parameter, where: str) -> list:
    if p.range is not None:
        if p.values:
            raise ValueError(f"{where} {p.path}: give values or range, not both")
        r = p.range
        if not (isinstance(r.num, int) and r.num >= 1):
            raise ValueError(f"{where} {p.path}: range.num = {r.num!r}: expected an int >= 1")
        if not (math.isfinite(r.start) and math.isfinite(r.stop)):
            raise ValueError(f"{where} {p.path}: range start/stop must be finite")
        if r.spacing == "linear":
            raw = np.linspace(r.start, r.stop, r.num)
        elif r.spacing == "log":
            if not (r.start > 0 and r.stop > 0):
                raise ValueError(f"{where} {p.path}: a log range needs start and stop > 0")
            raw = np.geomspace(r.start, r.stop, r.num)
        else:
            raise ValueError(
                f"{where} {p.path}: range.spacing = {r.spacing!r}: expected 'linear' or 'log'"
            )
        return [float(f"{v:.12g}") for v in raw]  # 0.6, not 0.6000000000000001
    if not p.values:
        raise ValueError(f"{where} {p.path}: no values (give values or range)")
    return [_plain(v) for v in p.values]


def _draw(p: RandomParameter, rng: np.random.Generator):
    size = None if p.size == 0 else p.size
    if not (isinstance(p.size, int) and p.size >= 0):
        raise ValueError(f"random {p.path}: size = {p.size!r}: expected an int >= 0")
    if p.distribution == "uniform":
        if not p.low <= p.high:
            raise ValueError(f"random {p.path}: low = {p.low!r} > high = {p.high!r}")
        x = rng.uniform(p.low, p.high, size)
    elif p.distribution == "log_uniform":
        if not (0 < p.low <= p.high):
            raise ValueError(f"random {p.path}: log_uniform needs 0 < low <= high")
        x = np.exp(rng.uniform(math.log(p.low), math.log(p.high), size))
    elif p.distribution == "normal":
        if not p.std >= 0:
            raise ValueError(f"random {p.path}: std = {p.std!r}: expected >= 0")
        x = rng.normal(p.mean, p.std, size)
    elif p.distribution == "choice":
        if not p.values:
            raise ValueError(f"random {p.path}: choice needs values")
        if size is not None:
            raise ValueError(f"random {p.path}: choice draws one value (size must be 0)")
        return _plain(p.values[int(rng.integers(len(p.values)))])
    else:
        raise ValueError(
            f"random {p.path}: distribution = {p.distribution!r}: expected uniform, "
            "log_uniform, normal or choice"
        )
    return _plain(x)


def _base_scenarios(spec: SweepSpec) -> dict[str, Scenario]:
    if not spec.bases:
        raise ValueError("sweep bases: expected at least one base scenario")
    bases = {}
    for b in spec.bases:
        s = load_scenario(b)
        if s.name in bases:
            raise ValueError(f"sweep bases: two bases named {s.name!r}")
        bases[s.name] = s
    return bases


def varied_paths(spec: SweepSpec) -> list[str]:
    """The varied fields, in column order: grid axes (and their zips), then random ones."""
    paths = []
    for axis in spec.grid:
        paths.append(axis.path)
        paths.extend(z.path for z in axis.zip_with)
    paths.extend(p.path for p in spec.random.parameters)
    return paths


def run_id(base_yaml: str, settings: dict, divergence: DivergenceConfig) -> str:
    """12 hex digits of the SHA-256 of a run's base scenario (as YAML, every field, without
    its name), its settings and its divergence bound."""
    text = json.dumps(
        {"base": base_yaml, "settings": settings, "divergence": dataclasses.asdict(divergence)},
        sort_keys=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def expand(spec: SweepSpec) -> list[Run]:
    """The spec's runs, validated: sample-major, then the grid (last axis fastest), then the
    bases. Identical runs (equal scenarios) appear once. ``ValueError`` names a bad path,
    value or scenario field."""
    paths = varied_paths(spec)
    fixed = [s.path for s in spec.fixed]
    for path in dict.fromkeys(paths + fixed):
        if (paths + fixed).count(path) > 1:
            raise ValueError(f"parameter path {path!r} is set more than once in the sweep")
    types = {path: field_type(path) for path in paths + fixed}
    divergence = spec.divergence
    if not (divergence.max_ee_error_m > 0 and divergence.check_period_s > 0):
        raise ValueError(f"divergence = {divergence}: expected values > 0")
    result_columns = columns_for(spec)
    for name in ("x", "y", "group"):
        value = getattr(spec.plot, name)
        if value and value not in result_columns:
            raise ValueError(
                f"plot.{name} = {value!r}: expected a column of the results "
                f"({', '.join(result_columns[2:-1])})"
            )

    axes = []
    for axis in spec.grid:
        columns = [_values(axis, "grid")] + [_values(z, "grid zip") for z in axis.zip_with]
        if any(len(c) != len(columns[0]) for c in columns):
            raise ValueError(
                f"grid {axis.path}: zip_with needs as many values as the axis "
                f"({[len(c) for c in columns]})"
            )
        names = [axis.path] + [z.path for z in axis.zip_with]
        axes.append([dict(zip(names, point, strict=True)) for point in zip(*columns, strict=True)])
    rs = spec.random
    if not (isinstance(rs.num, int) and rs.num >= 0):
        raise ValueError(f"random.num = {rs.num!r}: expected an int >= 0")
    if rs.parameters and rs.num == 0:
        raise ValueError("random: parameters given but num = 0")
    samples = [{}]
    if rs.num > 0:
        rng = np.random.default_rng(rs.seed)
        samples = [{p.path: _draw(p, rng) for p in rs.parameters} for _ in range(rs.num)]

    bases = {}
    for base_name, base in _base_scenarios(spec).items():
        unnamed = copy.deepcopy(base)
        unnamed.name = ""
        bases[base_name] = (base, scenario_to_yaml(unnamed), unnamed)
    runs: dict[str, Run] = {}
    for sample in samples:
        for point in itertools.product(*axes) if axes else [()]:
            params = dict(sample)
            for part in point:
                params.update(part)
            # column order; numbers as their field's type (a number for a list field stays one)
            params = {path: _normalised(path, types[path], params[path]) for path in paths}
            for base_name, (base, base_yaml, scratch) in bases.items():
                settings = {
                    s.path: _coerce(s.path, types[s.path], _plain(s.value), _get(base, s.path))
                    for s in spec.fixed
                }
                for path, value in params.items():
                    settings[path] = _coerce(path, types[path], value, _get(base, path))
                # every run sets the same fields: the scratch copy holds no earlier run's value
                for path, value in settings.items():
                    _set(scratch, path, copy.copy(value))
                try:
                    validate_scenario(scratch)
                except ValueError as error:
                    raise ValueError(f"run {base_name} {json.dumps(params)}: {error}") from None
                rid = run_id(base_yaml, settings, divergence)
                name = f"{spec.name or 'sweep'}-{rid}"
                runs.setdefault(rid, Run(rid, base_name, params, base_yaml, settings, name))
    return list(runs.values())


# ---------------------------------------------------------------------------- running one
def divergence_check(handles, max_ee_error_m: float, reached: list | None = None) -> Callable:
    """``abort_if(root_context)`` for :func:`~drake_rbfn.simulate.run`: a reason when a state
    is not finite or the end-effector is more than ``max_ee_error_m`` from the path. Writes
    the last healthy time into ``reached[0]``."""
    plant = handles.plant
    model = handles.true_model
    n = model.num_positions

    def check(context) -> str | None:
        t = context.get_time()
        x = plant.state_port.Eval(plant.plant.GetMyContextFromRoot(context))
        xc = context.get_continuous_state_vector().CopyToVector()
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(xc))):
            return "divergence: non-finite state"
        error = float(np.linalg.norm(model.end_effector(x[:n]) - handles.path.evaluate(t)[0]))
        if not error <= max_ee_error_m:
            return (
                f"divergence: end-effector error {error:.4g} m > max_ee_error_m = "
                f"{max_ee_error_m:g} m"
            )
        if reached is not None:
            reached[0] = t
        return None

    return check


def _tidy(t: float | None) -> float | None:
    return None if t is None else float(f"{t:.12g}")  # 0.1, not 0.09999999999999999


def _one_line(error: BaseException) -> str:
    text = f"{type(error).__name__}: {' '.join(str(error).split())}"
    return text if len(text) <= _MAX_ERROR_CHARS else text[: _MAX_ERROR_CHARS - 3] + "..."


def run_one(task: dict) -> dict:
    """Simulate one run (in any process) and return its outcome; a failure of the run itself
    (any ``Exception``) is an outcome, not an exception. ``task``: run_id, base_yaml,
    settings, name, max_ee_error_m, check_period_s."""
    from .diagram import build_diagram
    from .simulate import SimulationAbortedError, run

    start = time.perf_counter()
    out = {"run_id": task["run_id"], "status": "ok", "error": "", "traceback": "",
           "metrics": {}, "t_reached_s": None}
    reached = [None]  # the last time a divergence check passed
    try:
        scenario = _scenario(task["base_yaml"], task["settings"], task["name"])
        handles = build_diagram(scenario)
        check = divergence_check(handles, task["max_ee_error_m"], reached)
        result = run(handles, abort_if=check, check_period_s=task["check_period_s"])
        out["metrics"] = result.metrics
        out["t_reached_s"] = _tidy(float(result.t[-1]))
    except SimulationAbortedError as error:
        out.update(status="diverged", error=str(error), t_reached_s=_tidy(error.time_s))
    except Exception as error:  # the run's failure is data: record it, go on
        out.update(status="failed", error=_one_line(error), t_reached_s=_tidy(reached[0]),
                   traceback=traceback.format_exc())
    out["run_wall_time_s"] = time.perf_counter() - start
    return out


def _task(r: Run, spec: SweepSpec) -> dict:
    return {
        "run_id": r.run_id,
        "base_yaml": r.base_yaml,
        "settings": r.settings,
        "name": r.name,
        "max_ee_error_m": spec.divergence.max_ee_error_m,
        "check_period_s": spec.divergence.check_period_s,
    }


# ---------------------------------------------------------------------------------- columns
def _flatten(metrics: dict) -> dict:
    flat = {}
    for key, value in metrics.items():
        if isinstance(value, dict):
            for sub, v in value.items():
                flat[f"{key}.{sub}"] = v
        else:
            flat[key] = value
    rms = metrics.get("ee_rms_error_m")
    if isinstance(rms, dict) and {"x", "y"} <= set(rms):
        flat[DERIVED_METRIC] = math.hypot(rms["x"], rms["y"])
    return flat


def metric_columns() -> list[str]:
    """The metric columns: :func:`~drake_rbfn.metrics.tracking_metrics` flattened (``a.x``,
    lists as JSON), the run-level metrics of ``simulate`` and ``ee_rms_error_norm_m``."""
    t = np.array([0.0, 1.0])
    z = np.zeros((2, 2))
    template = tracking_metrics(t, z, z, z, z, z, window_start_s=0.0)
    template.update(max_loop_closure_error_m=0.0, wall_time_s=0.0)
    return list(_flatten(template))


def columns_for(spec: SweepSpec) -> list[str]:
    """The results table's columns for ``spec``."""
    return [*RUN_COLUMNS, *varied_paths(spec), *metric_columns(), *TAIL_COLUMNS]


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, list | tuple | dict):
        return json.dumps(value)
    return str(value)  # floats as repr: they read back exactly


def _parse(text: str, cls=None):
    if cls is str:
        return text
    if text == "":
        return None
    if cls is bool:
        return text == "True"
    if text[0] in "[{":
        return json.loads(text)
    if cls is int:
        return int(text)
    try:
        return float(text)
    except ValueError:
        return text


# ----------------------------------------------------------------------------- results file
class ResultsFile:
    """``results.csv``: append-only, one flushed line per run; locked while a sweep runs.

    Opening it drops a partial last line (a crash mid-write) and, when the columns changed
    (an edited spec), rewrites it once with the union of the columns.
    """

    def __init__(self, path: Path, columns: list[str]):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = open(self.path.with_name(self.path.name + ".lock"), "w")
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lock.close()
            raise ValueError(f"another sweep is writing {self.path}") from None
        text = self.path.read_text() if self.path.exists() else ""
        if text and not text.endswith("\n"):
            text = text[: text.rfind("\n") + 1]  # a partial last line: the run is redone
        reader = csv.DictReader(io.StringIO(text))
        header = list(reader.fieldnames or [])
        self.rows = [row for row in reader if row.get("status") in STATUSES]
        self.columns = list(columns) + [c for c in header if c not in columns]
        if header != self.columns or len(text) != self._size():
            self._rewrite(self.rows)
        self._file = open(self.path, "a", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=self.columns, restval="")

    def _size(self) -> int:
        return len(self.path.read_text()) if self.path.exists() else 0

    def _rewrite(self, rows: list[dict]) -> None:
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=self.columns, restval="")
            writer.writeheader()
            writer.writerows({k: row.get(k, "") for k in self.columns} for row in rows)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)

    def drop(self, run_ids: set[str]) -> None:
        """Remove the rows of ``run_ids`` (to run them again)."""
        self._file.close()
        self.rows = [row for row in self.rows if row["run_id"] not in run_ids]
        self._rewrite(self.rows)
        self._file = open(self.path, "a", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=self.columns, restval="")

    def append(self, row: dict) -> None:
        cells = {k: _cell(row.get(k)) for k in self.columns}
        self._writer.writerow(cells)
        self._file.flush()
        os.fsync(self._file.fileno())
        self.rows.append(cells)

    def close(self) -> None:
        self._file.close()
        self._lock.close()


class _MemoryResults:
    """The same interface as :class:`ResultsFile`, kept in memory (no ``out_dir``)."""

    def __init__(self, columns):
        self.columns = list(columns)
        self.rows = []

    def drop(self, run_ids):
        self.rows = [row for row in self.rows if row["run_id"] not in run_ids]

    def append(self, row):
        self.rows.append({k: _cell(row.get(k)) for k in self.columns})

    def close(self):
        pass


# ------------------------------------------------------------------------------------ table
@dataclass
class SweepTable:
    """One row per run of the spec that has an outcome (in expansion order).

    Values are typed: parameters as their field's type, metrics as floats (lists for the
    per-joint ones), ``None`` where a failed run has no metric. ``lost`` lists runs that got
    no outcome because their worker failed (they run again on the next sweep).
    """

    spec: SweepSpec
    columns: list[str]
    rows: list[dict]
    lost: list[tuple[str, str]] = field(default_factory=list)  # (run_id, error)
    total: int = 0  # runs in the spec
    path: Path | None = None  # results.csv, when written

    @property
    def params(self) -> list[str]:
        return varied_paths(self.spec)

    def column(self, name: str) -> list:
        return [row.get(name) for row in self.rows]

    def select(self, **equal) -> list[dict]:
        """Rows whose columns equal the given values (``status="ok"``)."""
        return [row for row in self.rows if all(row.get(k) == v for k, v in equal.items())]

    def counts(self) -> dict[str, int]:
        return {s: sum(row["status"] == s for row in self.rows) for s in STATUSES}

    def to_pandas(self):
        """A ``pandas.DataFrame`` (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self.rows, columns=self.columns)

    def __len__(self) -> int:
        return len(self.rows)


def _table(spec: SweepSpec, runs: list[Run], store, lost, path) -> SweepTable:
    types = {p: field_type(p) for p in varied_paths(spec)}
    types.update(run_id=str, status=str, base=str, error=str)
    latest = {row["run_id"]: row for row in store.rows}
    rows = []
    for r in runs:
        if r.run_id in latest:
            raw = latest[r.run_id]
            rows.append({k: _parse(raw.get(k, ""), types.get(k)) for k in store.columns})
    return SweepTable(spec, list(store.columns), rows, lost, len(runs), path)


# -------------------------------------------------------------------------------- execution
class ProgressBar:
    """One stderr line updated in place (a line per run when not a terminal), with ETA."""

    def __init__(self, total: int, *, done_before: int = 0, stream=None, label: str = "sweep"):
        self.total = total
        self.done_before = done_before
        self.stream = stream if stream is not None else sys.stderr
        self.label = label
        self.counts = dict.fromkeys(STATUSES, 0)
        self.start = time.perf_counter()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    @staticmethod
    def _clock(seconds: float) -> str:
        seconds = int(round(seconds))
        h, rest = divmod(seconds, 3600)
        return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"

    def line(self) -> str:
        n = sum(self.counts.values())
        elapsed = time.perf_counter() - self.start
        frac = n / self.total if self.total else 1.0
        width = 24
        filled = int(round(width * frac))
        eta = "--:--" if n == 0 else self._clock(elapsed / n * (self.total - n))
        c = self.counts
        before = f" (+{self.done_before} done before)" if self.done_before else ""
        return (
            f"{self.label} [{'#' * filled}{'.' * (width - filled)}] {n}/{self.total}{before} "
            f"ok {c['ok']} diverged {c['diverged']} failed {c['failed']} | "
            f"{60 * n / elapsed if elapsed > 0 and n else 0:.1f} runs/min | "
            f"elapsed {self._clock(elapsed)} ETA {eta}"
        )

    def update(self, status: str | None = None) -> None:
        if status is not None:
            self.counts[status] = self.counts.get(status, 0) + 1
        if self.tty:
            self.stream.write("\r" + self.line() + "\x1b[K")
        else:
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _width(executor) -> int:
    """How many runs to keep submitted: twice the executor's workers (or the cores)."""
    client = getattr(executor, "_client", None)  # dask.distributed ClientExecutor
    if client is not None:
        try:
            return 2 * max(1, sum(client.nthreads().values()))
        except Exception:  # any failure: fall back to the cores
            pass
    workers = getattr(executor, "_max_workers", None) or os.cpu_count() or 1
    return 2 * workers


def _execute(tasks: list[dict], executor, max_in_flight: int | None, lost: list) -> Iterator:
    """Yield each task's outcome as it finishes; a task whose future raises (a worker
    failure, not the run's) goes to ``lost`` instead. Cancels what is pending on exit."""
    if executor is None:
        for task in tasks:
            yield run_one(task)
        return
    window = max_in_flight or _width(executor)
    queue = iter(tasks)
    pending: dict = {}
    broken = None
    try:
        while True:
            while broken is None and len(pending) < window:
                task = next(queue, None)
                if task is None:
                    break
                try:
                    pending[executor.submit(run_one, task)] = task
                except Exception as error:  # e.g. a broken process pool
                    broken = error
                    lost.append((task["run_id"], _one_line(error)))
            if not pending:
                break
            done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for future in done:
                task = pending.pop(future)
                try:
                    outcome = future.result()
                except Exception as error:  # worker lost, not a run failure
                    lost.append((task["run_id"], _one_line(error)))
                    continue
                yield outcome
        if broken is not None:
            lost.extend((task["run_id"], _one_line(broken)) for task in queue)
    finally:
        for future in pending:
            future.cancel()


def sweep(
    spec: "SweepSpec | str | Path",
    *,
    executor: cf.Executor | None = None,
    workers: int = 1,
    out_dir: "str | Path | None" = None,
    retry_failed: bool = False,
    progress: "bool | ProgressBar" = False,
    max_in_flight: int | None = None,
    plot: bool = False,
    log: Callable[[str], None] | None = None,
) -> SweepTable:
    """Run every run of ``spec`` not yet recorded; return the table of the spec's runs.

    Args:
        spec: a :class:`SweepSpec`, or a spec name / YAML path (:func:`load_sweep_spec`).
        executor: any ``concurrent.futures.Executor`` (a ``ProcessPoolExecutor``, or a Dask
            ``Client(...).get_executor()``); it is not shut down here. ``None``: ``workers``
            local processes, or this process when ``workers`` is 1.
        out_dir: where ``results.csv`` (and ``failures.log``, ``summary.png``) go. Runs
            already in ``results.csv`` are skipped (a re-run resumes). ``None``: in memory.
        retry_failed: run the spec's failed and diverged runs again (their rows replaced).
        progress: a progress bar with ETA on stderr (or a :class:`ProgressBar`).
        max_in_flight: runs submitted at once (default: twice the executor's workers).
        plot: write ``summary.png`` into ``out_dir`` at the end.
        log: a function for one-line messages (default: none).

    A ``KeyboardInterrupt`` cancels the pending runs and propagates; what finished is in
    ``results.csv``.
    """
    if not isinstance(spec, SweepSpec):
        spec = load_sweep_spec(spec)
    log = log or (lambda _message: None)
    runs = expand(spec)
    columns = columns_for(spec)
    out = Path(out_dir) if out_dir is not None else None
    store = ResultsFile(out / RESULTS_FILE, columns) if out else _MemoryResults(columns)
    own = None
    lost: list[tuple[str, str]] = []
    try:
        ids = {r.run_id for r in runs}
        if retry_failed:
            store.drop({row["run_id"] for row in store.rows
                        if row["run_id"] in ids and row["status"] != "ok"})
        done = {row["run_id"] for row in store.rows}
        todo = [r for r in runs if r.run_id not in done]
        log(f"sweep {spec.name}: {len(runs)} runs, {len(runs) - len(todo)} already done, "
            f"{len(todo)} to run")
        if executor is None and workers > 1 and len(todo) > 1:
            executor = own = cf.ProcessPoolExecutor(
                max_workers=workers, initializer=_init_worker, initargs=(os.getpid(),)
            )
        bar = progress if isinstance(progress, ProgressBar) else (
            ProgressBar(len(todo), done_before=len(runs) - len(todo), label=spec.name)
            if progress else None)
        by_id = {r.run_id: r for r in todo}
        if bar is not None and todo:
            bar.update()
        outcomes = _execute([_task(r, spec) for r in todo], executor, max_in_flight, lost)
        try:
            for outcome in outcomes:
                r = by_id[outcome["run_id"]]
                row = {"run_id": r.run_id, "base": r.base, **r.params,
                       **_flatten(outcome["metrics"]),
                       **{k: outcome.get(k) for k in ("status", *TAIL_COLUMNS)}}
                store.append(row)
                if outcome["status"] != "ok" and out is not None:
                    _log_failure(out / FAILURES_FILE, r, outcome)
                if bar is not None:
                    bar.update(outcome["status"])
        except KeyboardInterrupt:
            if own is not None:  # stop the runs in flight now: their work is not kept
                _terminate(own)
            raise
        finally:
            outcomes.close()  # cancels the pending runs
            if bar is not None:
                bar.close()
        for rid, error in lost:
            log(f"run {rid} got no outcome (worker failure: {error}); it runs on the next sweep")
    finally:
        if own is not None:
            own.shutdown(wait=True, cancel_futures=True)
        store.close()
    table = _table(spec, runs, store, lost, out / RESULTS_FILE if out else None)
    if plot and out is not None and table.rows:
        plot_sweep(table, out / PLOT_FILE)
    return table


def _init_worker(parent_pid: int) -> None:
    """A local worker leaves Ctrl-C to the parent (which stops it) and exits when the parent
    is gone (killed: its pool would otherwise wait for work forever)."""
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _terminate(executor: cf.ProcessPoolExecutor) -> None:
    terminate = getattr(executor, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    for process in list((getattr(executor, "_processes", None) or {}).values()):
        process.terminate()


def _log_failure(path: Path, r: Run, outcome: dict) -> None:
    with open(path, "a") as f:
        f.write(
            f"=== run {r.run_id} ({r.base} {json.dumps(r.params)}): {outcome['status']} at "
            f"t = {outcome.get('t_reached_s')} s\n{outcome['error']}\n"
            f"{outcome.get('traceback') or ''}\n"
        )


# ------------------------------------------------------------------------------------- plot
def _default_x(table: SweepTable) -> str:
    for path in table.params:
        values = [v for v in table.column(path) if v is not None]
        if values and all(_is_number(v) for v in values) and len(set(values)) > 1:
            return path
    return table.params[0] if table.params else "base"


def plot_sweep(
    table: SweepTable,
    path: "str | Path | None" = None,
    *,
    x: str | None = None,
    y: str | None = None,
    group: str | None = None,
):
    """``y`` against ``x``, one line per value of ``group``; the other varied parameters are
    summarised by the median (line) and their min-max (band). Failed and diverged runs are
    marked with crosses at the top. Metrics in metres are shown in mm. Returns the Figure
    (and writes it to ``path`` when given)."""
    import matplotlib.pyplot as plt

    cfg = table.spec.plot
    x = x or cfg.x or _default_x(table)
    y = y or cfg.y
    group = group or cfg.group or ("base" if len(set(table.column("base"))) > 1 else None)
    for name in (x, y, group):
        if name is not None and name not in table.columns:
            raise ValueError(f"plot: {name!r} is not a column of the results")
    xs = table.column(x)
    numeric = all(_is_number(v) for v in xs if v is not None)
    categories = [] if numeric else list(dict.fromkeys(json.dumps(v) for v in xs))

    def xpos(v):
        return v if numeric else categories.index(json.dumps(v))

    scale, unit = (1e3, " [mm]") if y.split(".")[0].endswith("_m") else (1.0, "")
    fig, ax = plt.subplots(figsize=(7.0, 4.5), layout="constrained")
    groups = list(dict.fromkeys(table.column(group))) if group else [None]
    positive = True
    for k, g in enumerate(groups):
        rows = [r for r in table.rows if group is None or r.get(group) == g]
        color = f"C{k % 10}"
        by_x: dict = {}
        for r in rows:
            if r["status"] == "ok" and isinstance(r.get(y), int | float):
                by_x.setdefault(xpos(r[x]), []).append(scale * r[y])
        if by_x:
            px = sorted(by_x)
            med = [float(np.median(by_x[p])) for p in px]
            lo = [min(by_x[p]) for p in px]
            hi = [max(by_x[p]) for p in px]
            positive = positive and min(lo) > 0
            # markers and dashes differ too, so that lines on top of each other still show
            ax.plot(px, med, color=color, marker="os^Dv"[k % 5], markersize=7 - k % 3,
                    linestyle=("-", "--", "-.", ":")[k % 4],
                    label=str(g) if g is not None else y)
            if any(len(v) > 1 for v in by_x.values()):
                ax.fill_between(px, lo, hi, color=color, alpha=0.2, linewidth=0)
        bad = [xpos(r[x]) for r in rows if r["status"] != "ok"]
        if bad:
            ax.plot(bad, [0.97] * len(bad), "x", color=color, markersize=9, mew=2,
                    transform=ax.get_xaxis_transform(), clip_on=False,
                    label=f"{g} failed/diverged" if g is not None else "failed/diverged")
    if positive and ax.has_data():
        ax.set_yscale("log")
    ax.margins(y=0.12)  # headroom: the failure marks sit at the top
    if not numeric:
        ax.set_xticks(range(len(categories)), categories, rotation=30, ha="right")
    ax.set_xlabel(x)
    ax.set_ylabel(y + unit)
    counts = table.counts()
    ax.set_title(f"{table.spec.name}: {len(table)} runs, {counts['ok']} ok, "
                 f"{counts['diverged']} diverged, {counts['failed']} failed", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig
