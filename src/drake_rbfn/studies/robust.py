"""Robust tuning: a study's trials run on a set of conditions and are judged on held-out points.

A tuning spec (:class:`~.tune.TuneSpec`) may name ``conditions``, each a profile and dotted
overrides applied to its base scenario, and how the objective aggregates over them::

    profile: hardware                    # the study's profile: a point's when it names none
    conditions:
      - {label: profile}                 # the base under the profile, as it is
      - {label: delay 2, overrides: {sensors.delay_samples: 2}}
      - {label: 14 bit, overrides: {"sensors.encoder_counts_per_rev": [16384]}}
    aggregate: {kind: quantile, q: 0.75}  # mean, worst, or a quantile (q = 1: the worst)
    held_out:                            # judged after the study, never tuned on
      - {label: 500 Hz, overrides: {controller.sample_period_s: 0.002}}

Each trial runs on every condition; its objective is the aggregate of the conditions'
objectives and its constraint the largest of theirs (the worst condition decides
feasibility). A point's scenario is the base under its profile (or the study's), with the
study's metric window and duration, then its overrides (so an override of ``duration_s``
wins over ``--duration``); its content is that scenario without its name and profile record.
No two conditions, no two held-out points and no condition and held-out point may have the
same content: a held-out point that the study tuned on would not be held out.

This module holds the spec's point and aggregate types and the functions on them; the study
itself is :func:`~.tune.tune`.

(No ``from __future__ import annotations`` here: the YAML loader needs real field types.)
"""

import copy
import dataclasses
import json
import math
import re
from dataclasses import dataclass, field

import numpy as np

from ..scenario import Scenario, apply_profile, shorten
from .sweep.spec import Value, _coerce, _get, _set, field_type

AGGREGATES = ("mean", "worst", "quantile")


@dataclass
class TunePoint:
    """A condition of a robust study, or a held-out point: the base scenario under a profile,
    with dotted overrides."""

    label: str = ""  # its name in the outputs; unique among the spec's conditions and held_out
    # a profile applied to the base: a name in scenarios/profiles/ or a YAML path; "" the
    # study's (the spec's profile, or --profile)
    profile: str = ""
    # dotted Scenario field -> value, each in the field's unit (s, samples, counts per rev,
    # N m, ...; a number fills a per-joint list), set after the profile and the duration
    overrides: dict[str, Value] = field(default_factory=dict)


@dataclass
class TuneAggregate:
    """How a trial's objective is made of its conditions' objectives."""

    kind: str = "mean"  # "mean", "worst" or "quantile"
    # quantile: the q-quantile towards the worst, in [0, 1] (0.5 the median, 1 the worst; for
    # an objective to maximise, the (1 - q)-quantile), linearly interpolated (numpy)
    q: float = 0.75


def check_aggregate(a: TuneAggregate) -> None:
    """One-line ``ValueError`` for a bad kind or q."""
    if a.kind not in AGGREGATES:
        raise ValueError(f"aggregate.kind = {a.kind!r}: expected one of {', '.join(AGGREGATES)}")
    if a.kind == "quantile" and not (isinstance(a.q, float | int) and 0.0 <= a.q <= 1.0):
        raise ValueError(f"aggregate.q = {a.q!r}: expected a number in [0, 1]")


def aggregate(values: list[float], a: TuneAggregate, direction: str) -> float:
    """The aggregate of ``values`` (one per condition) for an objective to ``direction``."""
    x = np.asarray(values, dtype=float)
    if a.kind == "mean":
        return float(np.mean(x))
    worst_max = direction == "minimize"
    if a.kind == "worst":
        return float(np.max(x) if worst_max else np.min(x))
    return float(np.quantile(x, a.q if worst_max else 1.0 - a.q))


def describe(a: TuneAggregate, metric: str, count: int) -> str:
    """``the mean of M over N conditions``, ``the 0.75-quantile of ...``."""
    what = {"mean": "the mean", "worst": "the worst"}.get(a.kind, f"the {a.q:g}-quantile")
    return f"{what} of {metric} over {count} conditions"


# ------------------------------------------------------------------------------- the points
_INDEX = re.compile(r"\[\d+\]")


def point_scenario(base: Scenario, point: TunePoint, where: str, *, study_profile: str,
                   window_start_s: float, duration_s: float | None,
                   tuned_paths: list[str], profiles: dict) -> Scenario:
    """The scenario of ``point`` on ``base`` (the base as loaded, no profile): its profile (or
    the study's), the metric window, the duration, then its overrides; not validated here.
    ``profiles`` caches the base under each profile. One-line ``ValueError`` naming ``where``
    (e.g. ``conditions[1] 'delay 2'``) for a bad override."""
    if not point.label or not isinstance(point.label, str):
        raise ValueError(f"{where}: label = {point.label!r}: expected a non-empty name")
    name = point.profile or study_profile
    if name not in profiles:
        try:
            profiles[name] = apply_profile(base, name) if name else copy.deepcopy(base)
        except ValueError as error:
            raise ValueError(f"{where}: {error}") from None
    scenario = copy.deepcopy(profiles[name])
    scenario.metric_window_start_s = window_start_s
    if duration_s is not None:
        shorten(scenario, duration_s)
    tuned = {_INDEX.sub("", p) for p in tuned_paths}
    for path, value in point.overrides.items():
        if path in ("profile", "name"):
            raise ValueError(f"{where}: overrides {path}: expected a scenario field other than "
                             "name and profile (give the point's profile instead)")
        try:
            cls = field_type(path)
        except ValueError as error:
            raise ValueError(f"{where}: overrides: {error}") from None
        if path in tuned:
            raise ValueError(f"{where}: overrides {path}, a tuned parameter (the trial's value "
                             "would replace it): expected a field the study does not tune")
        try:
            _set(scenario, path, _coerce(path, cls, value, _get(scenario, path)))
        except ValueError as error:
            raise ValueError(f"{where}: overrides {error}") from None
    scenario.name = f"{scenario.name} [{point.label}]"
    return scenario


def content(scenario: Scenario) -> str:
    """What a point is: every field of its scenario but the name and the profile's name (the
    profile's values are in the fields), as canonical JSON, so that equal overrides written
    differently (``16384`` or ``[16384.0]``, ``5e-4`` or ``0.0005``, a profile's own value)
    are equal."""
    tree = _tree(scenario)
    tree["name"] = tree["profile"] = ""
    return json.dumps(tree, sort_keys=True)


def _tree(value):
    """A dataclass or a Drake struct (``__fields__``) as nested dicts and lists."""
    if dataclasses.is_dataclass(value):
        return {f.name: _tree(getattr(value, f.name)) for f in dataclasses.fields(value)}
    fields = getattr(type(value), "__fields__", None)
    if isinstance(fields, tuple):
        return {f.name: _tree(getattr(value, f.name)) for f in fields}
    if isinstance(value, list | tuple):
        return [_tree(v) for v in value]
    if isinstance(value, dict):
        return {k: _tree(v) for k, v in value.items()}
    return value


def check_distinct(conditions: list, held_out: list) -> None:
    """``conditions`` and ``held_out``: ``(label, content)`` pairs (:func:`content`).
    One-line ``ValueError`` for a repeated label, two conditions (or two held-out points) with
    the same content, or a held-out point with a condition's content (it would not be held
    out)."""
    labels: dict[str, str] = {}
    for kind, points in (("conditions", conditions), ("held_out", held_out)):
        for label, _ in points:
            if label in labels:
                raise ValueError(f"{kind}: label {label!r} is given twice (also in "
                                 f"{labels[label]}): expected unique labels")
            labels[label] = kind
    for kind, points in (("conditions", conditions), ("held_out", held_out)):
        seen: dict[str, str] = {}
        for label, key in points:
            if key in seen:
                raise ValueError(f"{kind} {label!r} is the same scenario as {seen[key]!r} "
                                 "(after the profile and the overrides): expected distinct "
                                 "points")
            seen[key] = label
    tuned_on = {key: label for label, key in conditions}
    for label, key in held_out:
        if key in tuned_on:
            raise ValueError(f"held_out {label!r} is the same scenario as condition "
                             f"{tuned_on[key]!r} (after the profile and the overrides): a "
                             "held-out point must differ from every condition")


def point_text(point: TunePoint, study_profile: str) -> str:
    """The point's profile and overrides in one line (``hardware; sensors.delay_samples 2``)."""
    parts = [f"{path} {_value_text(v)}" for path, v in point.overrides.items()]
    head = point.profile or study_profile or "no profile"
    return f"{head}; " + ", ".join(parts) if parts else head


def _value_text(value) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:g}" for v in value) + "]"
    return f"{value:g}" if isinstance(value, float) else str(value)


def finite(value) -> bool:
    return isinstance(value, float | int) and math.isfinite(value)
