"""The five-bar parallel manipulator: model, kinematics and active-joint dynamics in one object.

``FiveBar`` reads everything from the URDF (link lengths from the joint frames and the ball
constraint, inertias from the links), so ``models/fivebar.urdf`` is the single source of the
model's numbers. The nominal model of the controllers is the same URDF with every COM distance
scaled (``FiveBar.paper(com_scale=0.9)``): the scaled text (:attr:`FiveBar.urdf_text`) is parsed,
so the scaled inertias are the plant's default parameters and every context holds them.

Plant coordinates (the URDF's joints): ``q_O = [a1, p1, a2, p2]`` in the plant's position order,
where ``a_i`` are the active angles and ``p_i = theta_pi - theta_ai`` the relative elbow angles.
Use :attr:`FiveBar.position_index` rather than assuming the order.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .dynamics import ActiveJointDynamics
from .fivebar_dynamics import FiveBarClosedForm
from .kinematics import DEFAULT_MIN_MARGIN, FiveBarGeometry, FiveBarKinematics
from .mechanism import (
    fivebar_urdf,
    inertial_parameter_rows,
    make_discrete_plant,
    make_open_chain_plant,
    read_loop_closures,
    scaled_urdf_text,
)

ACTIVE_JOINTS = ("a1", "a2")
PASSIVE_JOINTS = ("p1", "p2")


def geometry_from_plant(plant, closures) -> FiveBarGeometry:
    """Link lengths of the five-bar from its joint frames and its loop closure."""

    def offset(joint_name):
        joint = plant.GetJointByName(joint_name)
        return joint.frame_on_parent().GetFixedPoseInBodyFrame().translation()

    if len(closures) != 1:
        raise ValueError(f"a five-bar has one loop closure, the URDF has {len(closures)}")
    closure = closures[0]
    return FiveBarGeometry(
        l0=float(np.linalg.norm(offset("a2") - offset("a1"))),
        l11=float(np.linalg.norm(offset("p1"))),
        l12=float(np.linalg.norm(closure.p_AP)),
        l21=float(np.linalg.norm(offset("p2"))),
        l22=float(np.linalg.norm(closure.p_BQ)),
    )


class FiveBar:
    """Five-bar model: closed-form kinematics plus general (MultibodyPlant) dynamics.

    It has the interface of every mechanism model (:mod:`drake_rbfn.model`): the closed form
    is the five-bar's fast path.
    """

    name = "fivebar"
    active_joints = ACTIVE_JOINTS
    task_coordinates = ("x", "y")
    translation_index = np.array([0, 1])
    assembly_mode = "elbows-out"

    def __init__(
        self,
        urdf_path: str | Path | None = None,
        *,
        com_scale: float = 1.0,
        min_margin: float = DEFAULT_MIN_MARGIN,
    ):
        self.urdf_path = Path(urdf_path) if urdf_path is not None else fivebar_urdf()
        self.com_scale = float(com_scale)
        self.urdf_text = scaled_urdf_text(self.urdf_path, self.com_scale)
        self.plant = make_open_chain_plant(self.urdf_text)
        self.loop_closures = read_loop_closures(self.urdf_path)
        self.geometry = geometry_from_plant(self.plant, self.loop_closures)
        self.kinematics = FiveBarKinematics(self.geometry, min_margin=min_margin)
        self.position_index = {
            name: self.plant.GetJointByName(name).position_start()
            for name in ACTIVE_JOINTS + PASSIVE_JOINTS
        }
        self.active_index = np.array([self.position_index[n] for n in ACTIVE_JOINTS])
        self.passive_index = np.array([self.position_index[n] for n in PASSIVE_JOINTS])
        self.active_q_index = self.active_index
        self.active_v_index = np.array(
            [self.plant.GetJointByName(n).velocity_start() for n in ACTIVE_JOINTS]
        )
        self._passive_order = np.argsort(self.passive_index)
        self.dynamics = ActiveJointDynamics(
            self.plant,
            self.loop_closures,
            ACTIVE_JOINTS,
            self.passive_relative_angles,
        )
        if not np.array_equal(self.dynamics.passive_index, np.sort(self.passive_index)):
            raise ValueError("unexpected joint layout in the five-bar URDF")

    @classmethod
    def paper(cls, com_scale: float = 1.0, **kwargs) -> FiveBar:
        """The paper's five-bar from the packaged URDF; ``com_scale=0.9`` is the nominal model."""
        return cls(com_scale=com_scale, **kwargs)

    @property
    def num_positions(self) -> int:
        return self.plant.num_positions()

    @property
    def num_velocities(self) -> int:
        return self.plant.num_velocities()

    @property
    def num_active(self) -> int:
        return len(ACTIVE_JOINTS)

    def add_discrete_plant(self, builder, *, time_step_s: float):
        """The SAP plant of the (COM-scaled) URDF, loop closed by its ball constraint."""
        return make_discrete_plant(builder, self.urdf_text, time_step_s=time_step_s)

    # ------------------------------------------------------------------ kinematics
    def inverse_kinematics(self, p) -> np.ndarray:
        """Active angles (rad) for the end-effector point ``p`` (m)."""
        return self.kinematics.inverse_kinematics(p)

    def forward_kinematics(self, q_a) -> np.ndarray:
        """End-effector point (m) for the active angles ``q_a`` (rad)."""
        return self.kinematics.forward_kinematics(q_a)

    def passive_relative_angles(self, q_a) -> np.ndarray:
        """Relative elbow angles (p1, p2) of the closed chain, ordered as the plant's positions."""
        _, theta_p = self.kinematics.forward_kinematics_full(q_a)
        rel = theta_p - np.asarray(q_a, dtype=float)
        return rel[self._passive_order]

    def plant_positions(self, q_a) -> np.ndarray:
        """Full plant configuration q_O (URDF joint angles) of the closed chain at ``q_a``."""
        return self.dynamics.full_positions(q_a)

    def plant_positions_for_point(self, p) -> np.ndarray:
        """Full plant configuration q_O for the end-effector point ``p`` (m)."""
        return self.plant_positions(self.inverse_kinematics(p))

    def plant_velocities(self, q_a, v_a) -> np.ndarray:
        """Full plant velocity v_O = Psi v_a of the closed chain."""
        return self.dynamics.psi(q_a) @ np.asarray(v_a, dtype=float)

    def end_effector(self, q_O) -> np.ndarray:
        """End-effector point (m) from a plant configuration (through chain 1)."""
        q_O = np.asarray(q_O, dtype=float)
        g = self.geometry
        a1 = q_O[self.position_index["a1"]]
        p1 = a1 + q_O[self.position_index["p1"]]
        return np.array(
            [g.l11 * np.cos(a1) + g.l12 * np.cos(p1), g.l11 * np.sin(a1) + g.l12 * np.sin(p1)]
        )

    def loop_closure_error(self, q_O) -> float:
        """Distance (m) between the two tips that the ball constraint joins."""
        return float(np.linalg.norm(self.dynamics.loop_closure_error(q_O)))

    # ------------------------------------------------------------------ dynamics
    def active_dynamics(self, q_a, v_a) -> tuple[np.ndarray, np.ndarray]:
        """(Ma, Ca) at (q_a, v_a), from the open-chain MultibodyPlant."""
        return self.dynamics.active_dynamics(q_a, v_a)

    # Agreement the closed form must show with the general computation at the check state,
    # relative to the torque's size: round-off is ~1e-15; a model outside the closed form's
    # assumptions (a COM off its link's axis) differs at the size of that offset.
    CLOSED_FORM_TOLERANCE = 1e-10

    def closed_form_dynamics(self, inertial=None) -> FiveBarClosedForm | None:
        """The closed-form dynamics (:mod:`drake_rbfn.fivebar_dynamics`) of this five-bar with
        ``inertial`` parameters (:func:`~drake_rbfn.mechanism.inertial_parameters` layout;
        default the model's), or None where it does not reproduce the general
        (MultibodyPlant) dynamics to :attr:`CLOSED_FORM_TOLERANCE` at a check state (the
        configuration above the base's midpoint, with velocities and accelerations of 1 to
        3 rad/s, rad/s^2).
        """
        dynamics = self.dynamics
        inertial = dynamics.default_inertial_parameters() if inertial is None else inertial
        rows = inertial_parameter_rows(self.plant, inertial)
        g = self.geometry
        chains = []
        for chain, (a, p) in enumerate((("a1", "p1"), ("a2", "p2")), start=1):
            prox = rows[self.plant.GetJointByName(a).child_body().name()]
            dist = rows[self.plant.GetJointByName(p).child_body().name()]
            m1, x1, y1, iz1 = (float(prox[k]) for k in (0, 1, 2, 6))
            m2, r2, iz2 = (float(dist[k]) for k in (0, 1, 6))
            chains.append(
                FiveBarClosedForm.chain_constants(
                    g, (m1, iz1 + m1 * (x1 * x1 + y1 * y1)), (m2, r2, iz2), chain
                )
            )
        plant = (self.position_index, dynamics.actuation_matrix, dynamics.joint_damping)
        closed = FiveBarClosedForm(self.kinematics, tuple(chains), plant)
        try:
            q_a = self.kinematics.inverse_kinematics((0.5 * g.l0, 0.75 * (g.l11 + g.l12)))
        except ValueError:
            return None
        ws = dynamics.new_workspace(inertial)
        v, u, w = np.array([1.0, -2.0]), np.array([3.0, 1.5]), np.array([-1.0, 2.5])
        Q = np.array([0.5, -1.0, 2.0, 0.25])  # an open-chain generalized force, N m
        checks = (
            (
                closed.inverse_dynamics(q_a, v, u, w),
                dynamics.inverse_dynamics(q_a, v, u, w, ws=ws),
            ),
            (
                closed.forward_dynamics(q_a, v, u, Q)[0],
                dynamics.forward_dynamics(q_a, v, u, Q, ws=ws),
            ),
        )
        for got, expected in checks:
            if not np.all(
                np.abs(got - expected) <= self.CLOSED_FORM_TOLERANCE * np.abs(expected).max()
            ):
                return None
        return closed
