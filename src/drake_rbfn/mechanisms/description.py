"""The description of a mechanism (``models/NAME.yaml`` beside ``models/NAME.urdf``): its schema.

(No ``from __future__ import annotations`` here: the YAML loader needs real field types.)

The URDF holds the mechanism's spanning tree (serial chains from the world) and, usually, the
``<drake:ball_constraint>`` elements that close its loops. The YAML beside it
(:class:`MechanismDescription`, loaded with ``pydrake.common.yaml``; unknown keys are an error)
says how to use it:

* ``active_joints``: the actuated joints, in the order of ``q_a``;
* ``task``: the controlled point (a body and a point in its frame) and its coordinates,
  ``[x, y]``, ``[x, y, phi]`` or ``[x, y, z]``, measured in the task ``frame`` (default the
  world's; a planar mechanism moves in that frame's x-y plane, whatever its orientation in the
  world, and gravity is the world's, -z);
* ``reference_positions``: joint positions (by joint name; joints not named are 0) that pick
  the working and assembly mode; they need only be close to a closed configuration;
* ``singularity_margins``: the smallest accepted singularity measures
  (:class:`~drake_rbfn.mechanisms.kinematics.SingularityMeasure`);
* ``loop_closures`` (optional): extra ball constraints as pairs of body frames with offsets,
  for URDFs without Drake tags;
* ``closed_form`` (optional): the name of a closed form that accelerates the general
  computation where it reproduces it (``fivebar``: :mod:`drake_rbfn.mechanisms.fivebar`);
* ``packages`` (optional): the folders (relative to the YAML) of the packages the URDF's
  ``package://NAME/...`` mesh URIs name, where neither a ``package.xml`` above the URDF nor a
  folder NAME among the URDF's folder and its parents gives them
  (:func:`~drake_rbfn.mechanisms.urdf.prepare_urdf_text`).

:func:`~drake_rbfn.mechanisms.mechanism.load_mechanism` (``load_mechanism("delta")`` or a YAML
path) loads the description and builds the :class:`~drake_rbfn.mechanisms.mechanism.Mechanism`.

Every typed YAML file of the project (descriptions, scenarios, profiles, sweep and tuning specs)
is read by :func:`load_typed`: :func:`yaml_problems` first names each wrong key or type in one
line (the key's dotted path, the value, what was expected), and a number where a list of
numbers is expected is that list of one value.
"""

import copy
import dataclasses
import types
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump, yaml_load, yaml_load_typed


@dataclass
class TaskFrameDescription:
    """The task frame T in the world: the task coordinates are measured in it."""

    xyz_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # m, origin in world
    # rad, roll-pitch-yaw of T's axes in the world (Drake's RollPitchYaw: R = Rz(y) Ry(p) Rx(r));
    # a planar mechanism moves in T's x-y plane: [1.5708, 0, 0] for one standing in the world
    # x-z plane (T's y is world z, up)
    rpy_rad: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class TaskDescription:
    """The controlled point and coordinates."""

    body: str = ""  # the body whose point is controlled (its body frame)
    point_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # m, in that frame
    coordinates: list[str] = field(default_factory=lambda: ["x", "y"])  # [x, y](, phi | z)
    frame: TaskFrameDescription = field(default_factory=TaskFrameDescription)  # default: world


@dataclass
class LoopClosureDescription:
    """A ball constraint: point ``p_AP_m`` of ``body_A`` on point ``p_BQ_m`` of ``body_B``."""

    body_A: str = ""
    p_AP_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # m, in A's frame
    body_B: str = ""
    p_BQ_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # m, in B's frame


@dataclass
class SingularityMargins:
    """Smallest accepted inverse condition numbers (dimensionless, in [0, 1))."""

    type1: float = 0.0  # of the inverse-kinematics Jacobian [dH/dv; dx/dv]
    type2: float = 0.0  # of dH/dv_p


@dataclass
class MechanismDescription:
    """How to use a mechanism's URDF: actuators, task, working mode, margins."""

    urdf: str = ""  # URDF file relative to the YAML; default: the YAML's stem + ".urdf"
    active_joints: list[str] = field(default_factory=list)  # actuated joints, order of q_a
    task: TaskDescription = field(default_factory=TaskDescription)
    # rad (m for prismatic joints), per joint, num_positions values each; others 0
    reference_positions: dict[str, list[float]] = field(default_factory=dict)
    singularity_margins: SingularityMargins = field(default_factory=SingularityMargins)
    loop_closures: list[LoopClosureDescription] = field(default_factory=list)
    # a closed form used where it reproduces the general computation ("fivebar"), or ""
    closed_form: str = ""
    # package name -> its folder, relative to the YAML: for the URDF's package://NAME/... meshes
    packages: dict[str, str] = field(default_factory=dict)


class ClosedFormMismatchError(ValueError):
    """A closed form (``closed_form:``) that does not describe the mechanism (the message says
    how); the loader then uses the general computation."""


def models_dir() -> Path:
    """The installed ``models`` folder (package data)."""
    return Path(str(resources.files("drake_rbfn") / "models"))


def mechanism_names() -> list[str]:
    return sorted(p.stem for p in models_dir().glob("*.yaml"))


def description_path(name_or_path: str | Path) -> Path:
    """The YAML file of a mechanism name (``models/NAME.yaml``) or a path."""
    path = Path(name_or_path)
    if not path.suffix:
        candidate = models_dir() / f"{name_or_path}.yaml"
        if not candidate.exists():
            raise ValueError(
                f"mechanism {str(name_or_path)!r} not found: expected a YAML path or one of "
                f"{', '.join(mechanism_names())}"
            )
        return candidate
    if not path.exists():
        raise ValueError(f"mechanism description {str(path)!r} does not exist")
    return path


def _fields(schema) -> dict | None:
    """Field name -> type of a dataclass or of a pybind11 class with ``__fields__`` (Drake's
    ``SimulatorConfig``); None for other types."""
    if dataclasses.is_dataclass(schema):
        return typing.get_type_hints(schema)
    fields = getattr(schema, "__fields__", None)
    if isinstance(schema, type) and fields is not None:
        return {f.name: f.type for f in fields}
    return None


def _expected(kind) -> str:
    """What a value of the type ``kind`` is, in words."""
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_expected(a) for a in args if a is not type(None))
    if origin is list:
        item = args[0]
        if item in (float, int):
            return "a number or a list of numbers"
        if typing.get_origin(item) is list:
            return "a list of lists of numbers"
        return "a list of mappings" if _fields(item) is not None else \
            f"a list of {_expected(item).removeprefix('a ').removeprefix('an ')}s"
    if origin is dict or _fields(kind) is not None:
        return "a mapping of keys"
    return {float: "a number", int: "an integer", bool: "true or false",
            str: "a string"}.get(kind, f"a {getattr(kind, '__name__', kind)}")


def _scalar_ok(value, kind) -> bool:
    """Whether pydrake's loader takes the YAML scalar ``value`` for the type ``kind``."""
    if isinstance(value, bool):
        return kind is bool
    if kind is float:
        if isinstance(value, int | float):
            return True
    elif kind is int:
        if isinstance(value, int) or (isinstance(value, float) and value.is_integer()):
            return True
    elif kind is bool:
        return value in ("true", "false")
    elif kind is str:
        return isinstance(value, str)
    if kind in (float, int) and isinstance(value, str):
        try:
            kind(value)
        except ValueError:
            return False
        return True
    return False


class _Checker:
    """:func:`yaml_problems`' walk: the problems found, and whether a value was changed."""

    def __init__(self, root: str):
        self.root, self.problems, self.changed = root, [], False

    def value(self, value, kind, name: str, *, nested: bool = False):
        """``value`` as the type ``kind`` takes it (a number wrapped into a list, unless the
        list is ``nested`` in another)."""
        origin, args = typing.get_origin(kind), typing.get_args(kind)
        what = "a list of numbers" if nested and origin is list else _expected(kind)
        bad = f"{name} = {value!r}: expected {what}"
        if origin in (typing.Union, types.UnionType):
            if not any(_Checker(self.root).accepts(value, option) for option in args):
                self.problems.append(bad)
        elif origin is list:
            item = args[0]
            if item in (float, int) and not nested and not isinstance(value, list | dict) \
                    and _scalar_ok(value, item):
                self.changed = True
                return [value]
            if not isinstance(value, list):
                self.problems.append(bad)
            else:
                value[:] = [self.value(v, item, f"{name}[{k}]", nested=True)
                            for k, v in enumerate(value)]
        elif origin is dict or _fields(kind) is not None:
            if not isinstance(value, dict):
                self.problems.append(bad)
            elif origin is dict:
                for key in value:
                    value[key] = self.value(value[key], args[1], f"{name}.{key}")
            else:
                self.section(value, kind, name)
        elif not (value is None and kind is type(None)) and not _scalar_ok(value, kind):
            self.problems.append(bad)
        return value

    def accepts(self, value, kind) -> bool:
        """Whether ``kind`` takes ``value`` as it is."""
        self.value(copy.deepcopy(value), kind, "")
        return not self.problems and not self.changed

    def section(self, data: dict, schema, where: str) -> None:
        fields = _fields(schema)
        for key in data:
            name = f"{where}.{key}" if where else str(key)
            if key not in fields:
                of = f"of {where}" if where else f"of {self.root}"
                self.problems.append(f"{name} is not a key {of} (expected {', '.join(fields)})")
            else:
                data[key] = self.value(data[key], fields[key], name)


def yaml_problems(data, schema, *, root: str = "a description") -> tuple[list[str], bool]:
    """``(problems, changed)``: what in the untyped YAML ``data`` (mappings, lists, scalars, as
    ``pydrake.common.yaml.yaml_load`` reads them) the typed ``schema`` (a dataclass) cannot
    take, one line each naming the key, the value and what was expected, depth first; an
    unknown key is named with its section's keys (``task.pointm is not a key of task
    (expected body, point_m, coordinates, frame)``; ``root`` names the top section).

    A number where a list of numbers is expected is taken as that list of one value (a
    per-joint field then holds it for every joint): ``data`` is changed in place so, and
    ``changed`` says whether it was.
    """
    checker = _Checker(root)
    if data is None:  # an empty file: every default
        return [], False
    if not isinstance(data, dict):
        return [f"{data!r}: expected a mapping of keys ({root})"], False
    checker.section(data, schema, "")
    return checker.problems, checker.changed


def load_typed(schema, *, path: Path | None = None, text: str | None = None, defaults=None,
               root: str = "a description"):
    """An instance of the dataclass ``schema`` from the YAML file ``path`` or ``text``, over
    ``defaults`` (default ``schema()``): :func:`yaml_problems` first, so a wrong key or type
    is one line naming it; then ``yaml_load_typed``. Raises ``ValueError`` (the problems,
    ``; ``-joined) and lets ``yaml.YAMLError`` (a syntax error) through."""
    data = yaml_load(data=text) if text is not None else yaml_load(filename=str(path))
    problems, changed = yaml_problems(data, schema, root=root)
    if problems:
        raise ValueError("; ".join(problems))
    if data is None:
        if path is not None:  # an empty file is a mistake, not "all defaults"
            raise ValueError(f"the file is empty: expected {root}")
        data, changed = {}, True
    source = {"data": yaml_dump(data)} if changed else (
        {"data": text} if text is not None else {"filename": str(path)})
    try:
        return yaml_load_typed(schema=schema, defaults=defaults if defaults is not None
                               else schema(), **source)
    except (RuntimeError, ValueError, TypeError, AssertionError) as error:
        raise ValueError(" ".join(str(error).split())) from None


def yaml_syntax(error: yaml.YAMLError) -> str:
    """A YAML syntax error as one line: where, what, and what it was in."""
    mark = getattr(error, "problem_mark", None)
    if mark is None:
        return "YAML syntax error: " + " ".join(str(error).split())
    text = f"YAML syntax error at line {mark.line + 1}, column {mark.column + 1}: {error.problem}"
    context, start = getattr(error, "context", None), getattr(error, "context_mark", None)
    if context and start is not None:
        text += f" ({context} from line {start.line + 1}, column {start.column + 1})"
    return text


def load_description(name_or_path: str | Path, *, text: str | None = None):
    """``(MechanismDescription, yaml_path)``; ``text`` overrides the file's content.

    A wrong key or type is one line naming it (:func:`yaml_problems`)."""
    path = description_path(name_or_path) if text is None else Path(name_or_path)
    try:
        description = load_typed(MechanismDescription, path=path, text=text)
    except yaml.YAMLError as error:
        raise ValueError(f"{path.name}: {yaml_syntax(error)}") from None
    except ValueError as error:
        raise ValueError(f"{path.name}: {error}") from None
    return description, path
