"""The measurement that chose the compiled model: one model step three ways, per mechanism.

    pip install pin      # Pinocchio (not a dependency: only this comparison uses it)
    python scripts/compiled_model_choice.py [--steps 3000]

The controller's model step on a mechanism without a closed form: close the loops at the
measured q_a (Newton from the last step's solution), Psi and Psidot, then
``tau = Ma vdot_r + Ca(q, v) v_r + Ga``. Timed on the CPU clock, per step along a slow
oscillation of q_a about the reference configuration (as consecutive control steps are):

* ``pydrake``: :class:`~drake_rbfn.mechanisms.dynamics.ActiveJointDynamics` (MultibodyPlant
  through pydrake, the reference path);
* ``pinocchio``: the same mathematics written on Pinocchio (the field's C++ rigid-body
  library) from Python: its model built from the Drake plant (joints depth first, universal
  joints as Pinocchio's universal, inertias and frames moved over), ``computeJointJacobians``
  and frame Jacobians for the closures, ``computeJointJacobiansTimeVariation`` for Psidot,
  three ``rnea`` calls (``M a + g`` and the polarised Coriolis term), NumPy for the small
  solves; written to be fast (one Newton iteration typical, the solve on the normal
  equations);
* ``numba``: :class:`~drake_rbfn.mechanisms.compiled.CompiledChain` (one compiled call).

Each result is checked against the pydrake path (relative difference printed): the Pinocchio
variant agrees to round-off on the planar mechanisms; on the Delta it is 3e-4 off in Ca v
(the Jacobian rate of its universal joints from ``computeJointJacobiansTimeVariation`` is not
Drake's; not pursued: it is a timing prototype, and the compiled kernel, which agrees with
Drake everywhere, was chosen). A Pinocchio
call from Python costs about a microsecond, but a step needs tens of them plus NumPy's small
dense solves (10-20 us each through its gufunc machinery), so the glue, not the dynamics,
sets its cost; the compiled kernel has no glue.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from drake_rbfn import load_mechanism

MECHANISMS = ("three_rrr", "delta", "fivebar_vertical")


class PinocchioStep:
    """The model step on Pinocchio from Python (module docstring)."""

    def __init__(self, mech):
        import pinocchio as pin
        from pydrake.multibody.tree import BodyIndex, JointIndex

        self.pin = pin
        plant = mech.plant
        self.mech = mech

        def se3(X):
            return pin.SE3(X.rotation().matrix(), X.translation())

        model = pin.Model()
        world = plant.world_body().index()
        where = {world: (0, pin.SE3.Identity())}
        joints = [plant.get_joint(JointIndex(k)) for k in range(plant.num_joints())]
        children = {}
        for joint in joints:
            children.setdefault(joint.parent_body().index(), []).append(joint)
        order = []

        def depth_first(body):
            for joint in children.get(body, []):
                order.append(joint)
                depth_first(joint.child_body().index())

        depth_first(world)
        pairs = []  # (Drake v index, Pinocchio v index)
        for joint in order:
            parent, X_JP = where[joint.parent_body().index()]
            placement = X_JP * se3(joint.frame_on_parent().GetFixedPoseInBodyFrame())
            X_MC = se3(joint.frame_on_child().GetFixedPoseInBodyFrame()).inverse()
            kind = joint.type_name()
            if kind == "weld":
                where[joint.child_body().index()] = (parent, placement * se3(joint.X_FM()) * X_MC)
                continue
            if kind == "revolute":
                jm = pin.JointModelRevoluteUnaligned(np.asarray(joint.revolute_axis()))
            elif kind == "prismatic":
                jm = pin.JointModelPrismaticUnaligned(np.asarray(joint.translation_axis()))
            elif kind == "universal":
                jm = pin.JointModelUniversal(np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
            else:
                raise ValueError(f"{kind} joints are not mapped here")
            jid = model.addJoint(parent, jm, placement, joint.name())
            pairs += [(joint.velocity_start() + i, model.idx_vs[jid] + i)
                      for i in range(joint.num_velocities())]
            where[joint.child_body().index()] = (jid, X_MC)
        context = mech.dynamics.context
        for k in range(plant.num_bodies()):
            if k == world:
                continue
            body = plant.get_body(BodyIndex(k))
            jid, X_JB = where[body.index()]
            M = body.CalcSpatialInertiaInBodyFrame(context)
            p = M.get_com()
            inertia = pin.Inertia(M.get_mass(), p,
                                  M.Shift(p).CalcRotationalInertia().CopyToFullMatrix3())
            if jid:
                model.appendBodyToJoint(jid, inertia, X_JB)
        model.gravity.linear = plant.gravity_field().gravity_vector()
        self.frames = []
        for c in mech.loop_closures:
            pair = []
            for name, p in ((c.body_A, c.p_AP), (c.body_B, c.p_BQ)):
                jid, X_JB = where[plant.GetBodyByName(name).index()]
                placement = X_JB * pin.SE3(np.eye(3), np.array(p))
                pair.append(model.addFrame(pin.Frame(f"{name}_{len(self.frames)}", jid,
                                                     placement, pin.FrameType.OP_FRAME)))
            self.frames.append(pair)
        self.model, self.data = model, model.createData()
        perm = np.array([p for _, p in sorted(pairs)])
        self.perm = perm
        self.active = perm[mech.active_q_index]
        self.passive = perm[mech.passive_q_index]
        q = np.empty(model.nv)
        q[perm] = mech.numeric_kinematics.reference_positions
        self.q = q
        self.psi_last = None
        self.lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def _closures(self, q):
        pin, model, data = self.pin, self.model, self.data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        H, J = [], []
        for a, b in self.frames:
            H.append(data.oMf[a].translation - data.oMf[b].translation)
            J.append(pin.getFrameJacobian(model, data, a, self.lwa)[:3]
                     - pin.getFrameJacobian(model, data, b, self.lwa)[:3])
        return np.concatenate(H), np.vstack(J)

    def torque(self, q_a, v_a, vdot_r, v_r):
        pin, model, data = self.pin, self.model, self.data
        q = self.q.copy()
        if self.psi_last is not None:  # first-order prediction from the last step
            q += self.psi_last @ (q_a - q[self.active])
        q[self.active] = q_a
        for _ in range(20):
            H, J = self._closures(q)
            if np.abs(H).max() <= 1e-14:
                break
            Jp = J[:, self.passive]
            q[self.passive] -= np.linalg.solve(Jp.T @ Jp, Jp.T @ H)
        Jp, Ja = J[:, self.passive], J[:, self.active]
        pinv = np.linalg.solve(Jp.T @ Jp, Jp.T)
        psi = np.zeros((model.nv, q_a.size))
        psi[self.active] = np.eye(q_a.size)
        psi[self.passive] = -pinv @ Ja
        v = psi @ v_a
        pin.computeJointJacobiansTimeVariation(model, data, q, v)
        Jd = np.vstack([pin.getFrameJacobianTimeVariation(model, data, a, self.lwa)[:3]
                        - pin.getFrameJacobianTimeVariation(model, data, b, self.lwa)[:3]
                        for a, b in self.frames])
        psid = np.zeros_like(psi)
        psid[self.passive] = -pinv @ (Jd @ psi)
        u, zero = psi @ v_r, np.zeros(model.nv)
        tau = pin.rnea(model, data, q, zero, psi @ vdot_r + psid @ v_r)  # M a + g
        tau = tau + 0.25 * (pin.rnea(model, data, q, v + u, zero)
                            - pin.rnea(model, data, q, v - u, zero))
        self.q, self.psi_last = q, psi
        return psi.T @ tau


def cpu_per_step(step, q_a0, steps: int) -> tuple[float, np.ndarray]:
    na = q_a0.size
    v = np.linspace(0.3, -0.2, na)
    out = None
    start = time.thread_time()
    for k in range(steps):
        q_a = q_a0 + 0.02 * np.sin(k / 200.0 + np.arange(na))
        out = step(q_a, v, v, v)
    return 1e6 * (time.thread_time() - start) / steps, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args()
    try:
        import pinocchio  # noqa: F401
    except ImportError:
        pinocchio = None
        print("pinocchio is not installed (pip install pin): its column is left out")
    print(f"{'mechanism':18s} {'pydrake':>10s} {'pinocchio':>10s} {'numba':>10s}  us per step "
          "(CPU); relative difference to pydrake")
    for name in MECHANISMS:
        mech = load_mechanism(name, com_scale=0.9)
        q_a0 = mech.numeric_kinematics.reference_positions[mech.active_q_index]
        dyn = mech.dynamics
        ws = dyn.new_workspace()

        def drake(q, v, a, w, dyn=dyn, ws=ws):
            return dyn.inverse_dynamics(q, v, a, w, ws=ws)

        ref_us, ref = cpu_per_step(drake, q_a0, max(200, args.steps // 10))
        cells = [f"{ref_us:10.1f}"]
        if pinocchio is not None:
            pin_step = PinocchioStep(mech)
            cpu_per_step(pin_step.torque, q_a0, 10)
            us, out = cpu_per_step(pin_step.torque, q_a0, args.steps // 10 * 10)
            _, check = cpu_per_step(drake, q_a0, args.steps // 10 * 10)
            cells.append(f"{us:10.1f} ({np.abs(out - check).max() / np.abs(check).max():.0e})")
        chain = dyn.compiled
        state = chain.new_state()
        pi = dyn.default_workspace.raw_parameters

        def kernel(q, v, a, w, chain=chain, state=state, pi=pi):
            return chain.model_torque(q, v, a, w, pi, state)

        cpu_per_step(kernel, q_a0, 10)
        us, out = cpu_per_step(kernel, q_a0, args.steps)
        _, check = cpu_per_step(drake, q_a0, args.steps)
        cells.append(f"{us:10.1f} ({np.abs(out - check).max() / np.abs(check).max():.0e})")
        print(f"{name:18s} " + " ".join(cells))


if __name__ == "__main__":
    main()
