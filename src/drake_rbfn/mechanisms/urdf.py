"""Load a closed-chain mechanism from URDF into a MultibodyPlant, with its loop closures.

A parallel mechanism is described by a URDF of its spanning tree (serial chains from the world)
plus ``<drake:ball_constraint>`` elements that close the loops. pydrake does not expose the
constraint specifications of a parsed plant, so the loop closures are read from the URDF text
here (:func:`read_loop_closures`) and the plant is built from the same file.

* :func:`make_discrete_plant` - the reference plant: discrete (SAP), constraints active.
* :func:`make_open_chain_plant` - the same model cut open (constraints removed), continuous;
  used for the active-joint dynamics (mass matrix, bias terms, Jacobians), which do not
  depend on the time step.
* :func:`scaled_urdf_text` - the URDF with every link's COM offset scaled (the paper's nominal
  model, or a mismatched true robot). The model's parameters are the parsed plant's *defaults*,
  so every context the plant (or a diagram holding it) creates simulates that model.
* :func:`prepare_urdf_text` - the text made parseable from a string and contact-free: every
  visual mesh's ``filename`` (a path relative to the URDF, an absolute path, ``package://`` or
  ``model://``) rewritten to an absolute ``file://`` URI (an STL visual to an OBJ copy,
  :func:`stl_as_obj`: Drake's Meshcat draws OBJ, glTF and DAE only), visuals whose mesh is
  missing dropped, and every ``<collision>`` dropped (the project simulates no contact; a CAD
  export's collision meshes overlap at the joints, and SAP would push the links apart there).
* :func:`inertial_parameters` / :func:`set_inertial_parameters` - every body's inertial data as
  one vector, for systems that keep a model's parameters in their own Context.
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape, unescape

import numpy as np
from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    AddMultibodyPlantSceneGraph,
    DiscreteContactApproximation,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import BodyIndex, RotationalInertia, SpatialInertia

DRAKE_NS = "http://drake.mit.edu"


@dataclass(frozen=True)
class LoopClosure:
    """A ball constraint: point P of body A coincides with point Q of body B."""

    body_A: str
    p_AP: tuple[float, float, float]  # m, in body A's frame
    body_B: str
    p_BQ: tuple[float, float, float]  # m, in body B's frame


def _vector3(element: ET.Element, where: str) -> tuple[float, float, float]:
    text = element.get("value")
    try:
        values = tuple(float(x) for x in text.split())
    except (AttributeError, ValueError):
        values = ()
    if len(values) != 3:
        raise ValueError(f"{where}: value={text!r}, expected three numbers 'x y z'")
    return values  # type: ignore[return-value]


def _parse(text: str) -> ET.Element:
    # URDF files rarely declare the drake namespace; register it so ElementTree can parse.
    if "xmlns:drake" not in text:
        text = text.replace("<robot ", f'<robot xmlns:drake="{DRAKE_NS}" ', 1)
    return ET.fromstring(text)


def joint_names_in_file(urdf_text: str) -> list[str]:
    """The names of a URDF's ``<joint>`` and ``<drake:joint>`` elements, in file order (the
    plant's position order follows the tree instead)."""
    return [
        node.get("name")
        for node in _parse(urdf_text)
        if node.tag in ("joint", f"{{{DRAKE_NS}}}joint")
    ]


def collision_counts(urdf_text: str) -> dict[str, int]:
    """Link name -> its number of ``<collision>`` elements, for every link."""
    return {
        link.get("name"): len(link.findall("collision"))
        for link in _parse(urdf_text).iter("link")
    }


def read_loop_closures(urdf_path: str | Path) -> list[LoopClosure]:
    """The ``<drake:ball_constraint>`` elements of a URDF, in file order."""
    root = _parse(Path(urdf_path).read_text())
    closures = []
    for k, node in enumerate(root.iter(f"{{{DRAKE_NS}}}ball_constraint")):
        where = f"{urdf_path}: ball_constraint #{k}"

        def child(tag, node=node, where=where):
            el = node.find(f"{{{DRAKE_NS}}}{tag}")
            if el is None:
                raise ValueError(f"{where}: missing <drake:{tag}>")
            return el

        closures.append(
            LoopClosure(
                body_A=child("ball_constraint_body_A").get("name"),
                p_AP=_vector3(child("ball_constraint_p_AP"), where),
                body_B=child("ball_constraint_body_B").get("name"),
                p_BQ=_vector3(child("ball_constraint_p_BQ"), where),
            )
        )
    return closures


def _add_model(plant: MultibodyPlant, urdf_text: str) -> None:
    Parser(plant).AddModelsFromString(urdf_text, "urdf")


def scaled_urdf_text(urdf_path: str | Path, com_scale: float = 1.0) -> str:
    """The URDF's text with every link's COM offset (``<inertial><origin xyz>``) x ``com_scale``.

    Mass and rotational inertia about the COM are kept, as in the paper's nominal model
    (r_ij -> 0.9 r_ij, everything else equal). ``com_scale = 1`` returns the file unchanged.
    """
    if not (np.isfinite(com_scale) and com_scale > 0):
        raise ValueError(f"com_scale = {com_scale!r}: expected a finite factor > 0")
    text = Path(urdf_path).read_text()
    if com_scale == 1.0:
        return text

    def scale_origin(match: re.Match) -> str:
        inertial = match.group(0)
        origin = re.search(r'<origin\b[^>]*\bxyz="([^"]*)"', inertial)
        if origin is None:  # COM at the link frame's origin: nothing to scale
            return inertial
        xyz = " ".join(repr(com_scale * float(x)) for x in origin.group(1).split())
        start, end = origin.span(1)
        return inertial[:start] + xyz + inertial[end:]

    return re.sub(r"<inertial>.*?</inertial>", scale_origin, text, flags=re.DOTALL)


# ------------------------------------------------------------------ meshes and collisions
@dataclass(frozen=True)
class DroppedGeometry:
    """A ``<visual>`` or ``<collision>`` element removed from a URDF's text, and why."""

    link: str  # the link it belonged to
    kind: str  # "visual" or "collision"
    geometry: str  # e.g. "box", "mesh rod.stl"
    reason: str = ""  # for a visual: why its mesh could not be used


@dataclass(frozen=True)
class PreparedUrdf:
    """:func:`prepare_urdf_text`'s result: the text to parse, and what it left out."""

    text: str
    dropped_collisions: tuple[DroppedGeometry, ...] = ()
    dropped_visuals: tuple[DroppedGeometry, ...] = ()  # their mesh is missing


_FLAGS = re.DOTALL
_COMMENT = r"(?P<comment><!--.*?-->)"
_LINKS = re.compile(_COMMENT + r"|<link\b[^>]*?/>|<link\b[^>]*>.*?</link>", re.DOTALL)
_GEOMETRY_ELEMENTS = re.compile(
    _COMMENT + r"|<(?P<empty>visual|collision)\b[^>]*?/>"
    r"|<(?P<kind>visual|collision)\b[^>]*>.*?</(?P=kind)>", re.DOTALL
)
_MESH_FILENAME = r"""(<mesh\b[^>]*?\bfilename\s*=\s*)(["'])(.*?)\2"""
_SHAPES = r"<(box|cylinder|sphere|capsule|ellipsoid|mesh|drake:capsule|drake:ellipsoid)\b"
_URI_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*)://(.*)$")


def _attribute(tag_text: str, name: str) -> str | None:
    match = re.search(rf"""\b{name}\s*=\s*(["'])(.*?)\1""", tag_text, _FLAGS)
    return unescape(match.group(2), {"&quot;": '"', "&apos;": "'"}) if match else None


def _geometry_summary(element: str) -> str:
    shape = re.search(_SHAPES, element)
    if shape is None:
        return "no geometry"
    mesh = re.search(_MESH_FILENAME, element, _FLAGS)
    return f"mesh {unescape(mesh.group(3))}" if mesh else shape.group(1)


def mesh_package_map(urdf_path: str | Path, packages: dict[str, str | Path] | None = None
                     ) -> PackageMap:
    """The packages a URDF's ``package://NAME/...`` mesh URIs may name.

    ``packages`` (``NAME -> folder``, absolute) first, then every ``package.xml`` in the URDF's
    folder or above it (the nearest wins). :func:`resolve_mesh_uri` falls back on a folder
    named NAME among the URDF's folder and its parents.
    """
    package_map = PackageMap.MakeEmpty()
    for name, folder in (packages or {}).items():
        package_map.Add(name, str(Path(folder).resolve()))
    folder = Path(urdf_path).resolve().parent
    for directory in (folder, *folder.parents):
        xml = directory / "package.xml"
        if not xml.is_file():
            continue
        single = PackageMap.MakeEmpty()
        try:
            single.AddPackageXml(str(xml))
        except RuntimeError:  # unreadable or without a <name>: not a package
            continue
        for name in single.GetPackageNames():
            if not package_map.Contains(name):
                package_map.Add(name, single.GetPath(name))
    return package_map


def resolve_mesh_uri(uri: str, urdf_path: str | Path, package_map: PackageMap
                     ) -> tuple[str | None, str]:
    """``(file URI or None, reason)`` for a mesh ``filename`` of the URDF at ``urdf_path``.

    A relative path is taken from the URDF's folder (as Drake does when it parses a file);
    ``package://NAME/REST`` and ``model://NAME/REST`` from NAME's folder in ``package_map``,
    else the nearest folder named NAME among the URDF's folder and its parents; a package
    Drake itself knows (``drake``, ``drake_models``) is left to Drake (the URI is returned
    unchanged). The result is None where the file does not exist, with the reason.
    """
    folder = Path(urdf_path).resolve().parent
    match = _URI_SCHEME.match(uri)
    if match is None:
        path = Path(uri) if Path(uri).is_absolute() else folder / uri
    else:
        scheme, rest = match.group(1).lower(), match.group(2)
        if scheme == "file":
            path = Path(rest)
        elif scheme in ("package", "model"):
            name, _, inside = rest.partition("/")
            if package_map.Contains(name):
                path = Path(package_map.GetPath(name)) / inside
            else:
                named = [d for d in (folder, *folder.parents) if d.name == name]
                if named:
                    path = named[0] / inside
                elif PackageMap().Contains(name):
                    return uri, ""
                else:
                    return None, (
                        f"package {name!r} unknown: add packages: {{{name}: FOLDER}} to the "
                        "description, or a package.xml naming it above the URDF"
                    )
        else:
            return None, f"URI scheme {scheme!r}: expected a path, file://, package:// or model://"
    if not path.is_file():
        return None, f"{str(path)!r} does not exist"
    return "file://" + str(path.resolve()), ""


MESH_CACHE_DIR = Path(tempfile.gettempdir()) / "drake_rbfn_meshes"
"""Where :func:`stl_as_obj` writes its OBJ copies (named by the STL's content)."""


def read_stl(data: bytes) -> np.ndarray:
    """The triangles (N x 3 x 3, the file's units) of an STL file's bytes, binary or ASCII."""
    if len(data) >= 84:
        count = int(np.frombuffer(data, "<u4", 1, 80)[0])
        if len(data) == 84 + 50 * count:  # binary: a record of 12 float32 and 2 bytes each
            records = np.frombuffer(data, np.dtype([("f", "<f4", 12), ("a", "<u2")]), count, 84)
            return records["f"][:, 3:].astype(float).reshape(count, 3, 3)
    text = data.decode("ascii", errors="replace")
    number = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
    vertices = re.findall(rf"vertex\s+({number})\s+({number})\s+({number})", text)
    if not text.lstrip().startswith("solid") or not vertices or len(vertices) % 3:
        raise ValueError("not an STL file (binary or ASCII)")
    return np.array(vertices, dtype=float).reshape(-1, 3, 3)


def stl_as_obj(path: str | Path) -> Path:
    """An OBJ copy of the STL file ``path`` (same triangles, flat normals), in
    :data:`MESH_CACHE_DIR`, written once per content. Raises ``ValueError`` for a file that
    is not STL."""
    data = Path(path).read_bytes()
    out = MESH_CACHE_DIR / f"{Path(path).stem}-{hashlib.sha256(data).hexdigest()[:16]}.obj"
    if out.is_file():
        return out
    triangles = read_stl(data)
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    lengths = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.divide(normals, lengths, out=np.zeros_like(normals), where=lengths > 0)
    lines = [f"# {Path(path).name} ({len(triangles)} triangles)"]
    lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in triangles.reshape(-1, 3).tolist()]
    lines += [f"vn {x!r} {y!r} {z!r}" for x, y, z in normals.tolist()]
    lines += [f"f {3 * k + 1}//{k + 1} {3 * k + 2}//{k + 1} {3 * k + 3}//{k + 1}"
              for k in range(len(triangles))]
    MESH_CACHE_DIR.mkdir(parents=True, exist_ok=True)
    partial = out.with_suffix(f".{os.getpid()}.part")
    partial.write_text("\n".join(lines) + "\n")
    partial.replace(out)  # atomic: a concurrent loader sees the whole file or none
    return out


def dropped_visuals_message(urdf_name: str, dropped) -> str:
    """One line for the visuals :func:`prepare_urdf_text` dropped (``dropped``, not empty)."""
    if len(dropped) == 1:
        (d,) = dropped
        return (f"{urdf_name}: link {d.link!r}: visual {d.geometry} not found ({d.reason}); "
                "that visual is dropped")
    reasons = dict.fromkeys(d.reason for d in dropped)
    missing = [re.fullmatch(r"'(.*)' does not exist", r) for r in reasons]
    folders = {Path(m.group(1)).parent for m in missing if m}
    if all(missing) and len(folders) == 1 and not next(iter(folders)).exists():
        reasons = [f"the folder {str(folders.pop())!r} does not exist"]
    return (f"{urdf_name}: {len(dropped)} visuals not found: "
            + ", ".join(f"link {d.link!r} {d.geometry}" for d in dropped)
            + f" ({'; '.join(reasons)}); those visuals are dropped")


def prepare_urdf_text(text: str, urdf_path: str | Path,
                      packages: dict[str, str | Path] | None = None) -> PreparedUrdf:
    """A URDF's text made ready to parse from a string (see the module docstring).

    In every ``<link>``: each ``<collision>`` is removed; each ``<visual>`` mesh's ``filename``
    becomes an absolute ``file://`` URI (:func:`resolve_mesh_uri`, with
    :func:`mesh_package_map`'s packages; an STL file's OBJ copy, :func:`stl_as_obj`), and a
    ``<visual>`` whose mesh file is missing (or is no STL though named so) is removed. Nothing
    else changes: a URDF without meshes and collisions is returned as is.
    """
    package_map = mesh_package_map(urdf_path, packages)
    collisions: list[DroppedGeometry] = []
    visuals: list[DroppedGeometry] = []

    def geometry_element(match: re.Match, link: str) -> str:
        if match.group("comment") is not None:
            return match.group(0)
        element = match.group(0)
        kind = match.group("empty") or match.group("kind")
        if kind == "collision":
            collisions.append(DroppedGeometry(link, kind, _geometry_summary(element)))
            return ""
        mesh = re.search(_MESH_FILENAME, element, _FLAGS)
        if mesh is None:
            return element
        uri = unescape(mesh.group(3), {"&quot;": '"', "&apos;": "'"})
        resolved, reason = resolve_mesh_uri(uri, urdf_path, package_map)
        if resolved is not None and resolved.startswith("file://") and \
                resolved.lower().endswith(".stl"):
            try:
                resolved = "file://" + str(stl_as_obj(resolved[len("file://"):]))
            except ValueError as error:
                resolved, reason = None, f"{resolved[len('file://'):]!r}: {error}"
        if resolved is None:
            visuals.append(DroppedGeometry(link, kind, f"mesh {uri}", reason))
            return ""
        quote = mesh.group(2)
        value = escape(resolved, {quote: "&quot;" if quote == '"' else "&apos;"})
        start, end = mesh.span(3)
        return element[:start] + value + element[end:]

    def link_element(match: re.Match) -> str:
        if match.group("comment") is not None:
            return match.group(0)
        element = match.group(0)
        name = _attribute(element[: element.index(">") + 1], "name") or "?"
        return _GEOMETRY_ELEMENTS.sub(lambda m: geometry_element(m, name), element)

    prepared = _LINKS.sub(link_element, text)
    return PreparedUrdf(prepared, tuple(collisions), tuple(visuals))


def make_open_chain_plant(urdf_text: str, *, builder=None):
    """Continuous, finalized MultibodyPlant of the URDF text with its loop constraints removed.

    With ``builder``, the plant is added to it with a SceneGraph (e.g. to draw a recorded
    motion) and ``(plant, scene_graph)`` is returned; otherwise the plant alone.
    """
    scene_graph = None
    if builder is None:
        plant = MultibodyPlant(time_step=0.0)
    else:
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    _add_model(plant, urdf_text)
    for constraint_id in plant.GetConstraintIds():
        plant.RemoveConstraint(constraint_id)
    plant.Finalize()
    return plant if builder is None else (plant, scene_graph)


def make_discrete_plant(builder, urdf_text: str, *, time_step_s: float, extra_closures=()):
    """Add the discrete SAP MultibodyPlant (constraints active) of the URDF text to ``builder``.

    ``extra_closures`` (:class:`LoopClosure`) are added as ball constraints beside the URDF's
    own. The actuators' effort limits are lifted (the scenario's limits are applied in front
    of the plant, the same for either plant). Returns ``(plant, scene_graph)``. Drake supports
    the ball constraint only in discrete SAP plants.
    """
    if not (np.isfinite(time_step_s) and time_step_s > 0):
        raise ValueError(f"time_step_s = {time_step_s!r}: expected a finite step > 0 s")
    # Unsampled output ports: the step is a plain discrete update (nothing here reads the
    # sampled contact or reaction outputs), so the simulator need not redetermine the
    # diagram's witness functions after every step, as it does after unrestricted updates.
    config = MultibodyPlantConfig(
        time_step=time_step_s, discrete_contact_approximation="sap", use_sampled_output_ports=False
    )
    plant, scene_graph = AddMultibodyPlant(config, builder)
    _add_model(plant, urdf_text)
    # The scenario decides the torque limits and applies them in front of either plant
    # (plants.add_plant): the URDF's effort limits must not clamp a second time here.
    plant.RemoveAllJointActuatorEffortLimits()
    for c in extra_closures:
        plant.AddBallConstraint(
            plant.GetBodyByName(c.body_A), np.array(c.p_AP),
            plant.GetBodyByName(c.body_B), np.array(c.p_BQ),
        )
    plant.Finalize()
    assert plant.get_discrete_contact_approximation() == DiscreteContactApproximation.kSap
    return plant, scene_graph


INERTIAL_PARAMETERS_PER_BODY = 10
"""[m (kg), p_com (3, m, body frame), I about the COM (Ixx, Iyy, Izz, Ixy, Ixz, Iyz; kg m^2)]."""


def _bodies(plant: MultibodyPlant):
    world = plant.world_body().index()
    return [plant.get_body(BodyIndex(k)) for k in range(plant.num_bodies()) if k != world]


def inertial_parameters(plant: MultibodyPlant, context) -> np.ndarray:
    """Every body's inertial data in ``context``, body by body (world excluded), as one vector.

    See :data:`INERTIAL_PARAMETERS_PER_BODY` for each body's 10 entries.
    """
    rows = []
    for body in _bodies(plant):
        M = body.CalcSpatialInertiaInBodyFrame(context)
        p = M.get_com()
        I_com = M.Shift(p).CalcRotationalInertia()  # about the COM, body frame
        rows.append(np.concatenate([[M.get_mass()], p, I_com.get_moments(), I_com.get_products()]))
    return np.concatenate(rows)


def raw_inertial_parameters(inertial) -> np.ndarray:
    """Each body's raw parameters ``pi = (m, m p, m G)`` (nb x 10: the mass, its first
    moment and its inertia about the body origin, moments then products, in the body
    frame; :class:`~drake_rbfn.mechanisms.regressor.BodyRegressor`'s layout) from
    :func:`inertial_parameters`' vector (m, p_com, the inertia about the COM)."""
    rows = np.asarray(inertial, dtype=float).reshape(-1, INERTIAL_PARAMETERS_PER_BODY)
    m, p = rows[:, 0], rows[:, 1:4]
    out = np.empty_like(rows)
    out[:, 0] = m
    out[:, 1:4] = m[:, None] * p
    # parallel axes: I_o = I_com + m (|p|^2 1 - p p^T)
    pp = np.einsum("bi,bi->b", p, p)
    out[:, 4:7] = rows[:, 4:7] + m[:, None] * (pp[:, None] - p * p)
    out[:, 7] = rows[:, 7] - m * p[:, 0] * p[:, 1]
    out[:, 8] = rows[:, 8] - m * p[:, 0] * p[:, 2]
    out[:, 9] = rows[:, 9] - m * p[:, 1] * p[:, 2]
    return out


def inertial_parameter_rows(plant: MultibodyPlant, theta) -> dict[str, np.ndarray]:
    """:func:`inertial_parameters`' vector ``theta`` as one 10-entry row per body name."""
    bodies = _bodies(plant)
    theta = np.asarray(theta, dtype=float).reshape(len(bodies), INERTIAL_PARAMETERS_PER_BODY)
    return {body.name(): row for body, row in zip(bodies, theta, strict=True)}


def set_inertial_parameters(plant: MultibodyPlant, context, theta) -> None:
    """Write :func:`inertial_parameters`' vector ``theta`` into ``context``."""
    bodies = _bodies(plant)
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (INERTIAL_PARAMETERS_PER_BODY * len(bodies),):
        raise ValueError(
            f"inertial parameters of shape {theta.shape}: expected "
            f"({INERTIAL_PARAMETERS_PER_BODY * len(bodies)},), 10 per body"
        )
    for body, row in zip(bodies, theta.reshape(len(bodies), -1), strict=True):
        m, p, moments, products = row[0], row[1:4], row[4:7], row[7:10]
        I_com = RotationalInertia(*moments, *products)
        body.SetSpatialInertiaInBodyFrame(
            context, SpatialInertia.MakeFromCentralInertia(m, p, I_com)
        )
