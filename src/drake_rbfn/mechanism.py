"""Load a closed-chain mechanism from URDF into a MultibodyPlant, with its loop closures.

A parallel mechanism is described by a URDF of its spanning tree (serial chains from the world)
plus ``<drake:ball_constraint>`` elements that close the loops. pydrake does not expose the
constraint specifications of a parsed plant, so the loop closures are read from the URDF text
here (:func:`read_loop_closures`) and the plant is built from the same file.

* :func:`make_discrete_plant` - the reference plant: discrete (SAP), constraints active.
* :func:`make_open_chain_plant` - the same model cut open (constraints removed), continuous;
  used for the active-joint dynamics (mass matrix, bias terms, Jacobians), which do not
  depend on the time step.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    DiscreteContactApproximation,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import BodyIndex, SpatialInertia

DRAKE_NS = "http://drake.mit.edu"


def fivebar_urdf() -> Path:
    """Path of the installed ``fivebar.urdf`` (package data, independent of the cwd)."""
    path = resources.files("drake_rbfn") / "models" / "fivebar.urdf"
    return Path(str(path))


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


def read_loop_closures(urdf_path: str | Path) -> list[LoopClosure]:
    """The ``<drake:ball_constraint>`` elements of a URDF, in file order."""
    text = Path(urdf_path).read_text()
    # URDF files rarely declare the drake namespace; register it so ElementTree can parse.
    if "xmlns:drake" not in text:
        text = text.replace("<robot ", f'<robot xmlns:drake="{DRAKE_NS}" ', 1)
    root = ET.fromstring(text)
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


def make_open_chain_plant(urdf_path: str | Path) -> MultibodyPlant:
    """Continuous, finalized MultibodyPlant of the URDF with its loop constraints removed."""
    plant = MultibodyPlant(time_step=0.0)
    Parser(plant).AddModels(str(urdf_path))
    for constraint_id in plant.GetConstraintIds():
        plant.RemoveConstraint(constraint_id)
    plant.Finalize()
    return plant


def make_discrete_plant(builder, urdf_path: str | Path, *, time_step_s: float):
    """Add the discrete SAP MultibodyPlant (constraints active) to ``builder``.

    Returns ``(plant, scene_graph)``. Drake supports the ball constraint only in discrete
    SAP plants.
    """
    if not (np.isfinite(time_step_s) and time_step_s > 0):
        raise ValueError(f"time_step_s = {time_step_s!r}: expected a finite step > 0 s")
    config = MultibodyPlantConfig(time_step=time_step_s, discrete_contact_approximation="sap")
    plant, scene_graph = AddMultibodyPlant(config, builder)
    Parser(plant).AddModels(str(urdf_path))
    plant.Finalize()
    assert plant.get_discrete_contact_approximation() == DiscreteContactApproximation.kSap
    return plant, scene_graph


def scale_com_distances(plant: MultibodyPlant, context, com_scale: float) -> None:
    """Scale every link's COM offset from its frame origin by ``com_scale``, in ``context``.

    Mass and rotational inertia about the COM are kept, as in the paper's nominal model
    (r_ij -> 0.9 r_ij, everything else equal).
    """
    if not (np.isfinite(com_scale) and com_scale > 0):
        raise ValueError(f"com_scale = {com_scale!r}: expected a finite factor > 0")
    for k in range(plant.num_bodies()):
        body = plant.get_body(BodyIndex(k))
        if body.index() == plant.world_body().index():
            continue
        M = body.default_spatial_inertia()
        p_com = M.get_com()
        I_com = M.Shift(p_com).CalcRotationalInertia()  # about the COM, body frame
        M_new = SpatialInertia.MakeFromCentralInertia(M.get_mass(), com_scale * p_com, I_com)
        body.SetSpatialInertiaInBodyFrame(context, M_new)
