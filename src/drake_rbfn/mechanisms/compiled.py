"""The closed chain's model in compiled code: one Numba kernel per model step.

What the controller needs of a mechanism at every step (the loop closures solved for the
passive joints, ``Psi``, ``Psidot``, the model torque ``Ma vdot_r + Ca v_r + Ga``, the
Slotine-Li regressor ``Y_a``) and what the desired motion needs at every grid time (the
inverse kinematics of a task point with ``J_x`` and ``Jdot_x v_a``), each computed in one call
of compiled code. The same quantities come from Drake's ``MultibodyPlant`` through pydrake
(:mod:`~drake_rbfn.mechanisms.dynamics`, :mod:`~drake_rbfn.mechanisms.kinematics`,
:mod:`~drake_rbfn.mechanisms.regressor`); a single pydrake call is cheap (about 2 us), but a
model step takes tens of them plus small dense solves through NumPy (10-20 us each), about
1 ms in all. Here the whole step is one call (docs/hardware.md, "Real-time budget", has the
measurements that chose this over Pinocchio from Python).

The kernel works on :class:`Tree`, arrays read once from the open-chain ``MultibodyPlant``:
its joints as one-DoF *links* in topological order (a revolute or prismatic joint is one
link, Drake's universal joint two: a rotation about x of its frame F, then about the
rotated y; a weld merges its child into its parent's link), each with its parent link, its
fixed placement in the parent's frame, its axis and its generalized coordinate's index in
Drake's ``q`` (= ``v``); every Drake body on its link with its fixed pose there. Joint types
outside these raise :class:`UnsupportedTreeError` (the callers then keep the Drake path).

Conventions are Drake's: ``M(q) vdot + C(q, v) v = tau_g(q) + tau``; the Coriolis term in the
Christoffel form, applied to another vector by polarisation of the bias,
``C(v) u = (b(v + u) - b(v - u)) / 4``; each body's raw inertial parameters
``pi = (m, m p, m G)`` about its origin in its frame (G's moments then products, the layout
of :class:`~drake_rbfn.mechanisms.regressor.BodyRegressor`). The generalized forces are
sums over the bodies of ``J_b^T w_b`` with each body's Newton-Euler wrench ``w_b`` (or its
regressor, :func:`~drake_rbfn.mechanisms.regressor.body_wrench_regressor`).

Every quantity is cross-checked against the Drake path to round-off
(``tests/test_compiled.py``: every shipped mechanism and the test robots, universal joints
included). Numba compiles the kernel on first use and caches it on disk beside this file (or
in ``NUMBA_CACHE_DIR``): a few seconds once after installation, then about half a second to
load per process.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, JointIndex

REVOLUTE, PRISMATIC = 0, 1
TASK_INDEX = {"x": 0, "y": 1, "z": 2, "phi": 3}  # the kernel's task rows (phi: about T's z)
SUPPORTED_JOINT_TYPES = ("revolute", "prismatic", "universal", "weld")


class UnsupportedTreeError(ValueError):
    """The plant has a joint the compiled kernel does not model (the Drake path does)."""


# ---------------------------------------------------------------------------- the tree
@dataclass(frozen=True)
class Tree:
    """An open-chain plant's kinematic tree as arrays (module docstring).

    Links (one-DoF joints) ``l``: ``parent[l]`` (-1: the world), ``kind[l]`` (REVOLUTE or
    PRISMATIC), ``axis[l]`` (unit, in the joint's frame), ``place_R[l]``, ``place_p[l]`` (the
    joint's frame in its parent link's frame), ``coordinate[l]`` (its index in q and v),
    ``ancestors[l, k]`` (link k is l or lies between l and the world). Bodies ``b`` (Drake's
    bodies but the world, in plant order): ``body_link[b]`` (-1: welded to the world),
    ``body_R[b]``, ``body_p[b]`` (the body frame in its link's frame). ``gravity`` (m/s^2).
    """

    parent: np.ndarray
    kind: np.ndarray
    axis: np.ndarray
    place_R: np.ndarray
    place_p: np.ndarray
    coordinate: np.ndarray
    ancestors: np.ndarray
    body_link: np.ndarray
    body_R: np.ndarray
    body_p: np.ndarray
    gravity: np.ndarray
    body_names: tuple[str, ...]
    num_coordinates: int

    @property
    def arrays(self) -> tuple:
        """The arrays the kernels take, in their order."""
        return (self.parent, self.kind, self.axis, self.place_R, self.place_p,
                self.coordinate, self.ancestors, self.body_link, self.body_R, self.body_p)

    def frame_of(self, body_name: str, p_body=(0.0, 0.0, 0.0)) -> tuple[int, np.ndarray]:
        """(link, position in the link's frame) of a point fixed in a body."""
        b = self.body_names.index(body_name)
        p = self.body_R[b] @ np.asarray(p_body, dtype=float) + self.body_p[b]
        return int(self.body_link[b]), p


def _pose(transform) -> tuple[np.ndarray, np.ndarray]:
    return transform.rotation().matrix().copy(), transform.translation().copy()


def tree_of(plant: MultibodyPlant) -> Tree:
    """The :class:`Tree` of a finalized open-chain plant (no constraints, q = v).

    Raises :class:`UnsupportedTreeError` naming a joint of another type than
    :data:`SUPPORTED_JOINT_TYPES`, or a plant whose positions are not its velocities.
    """
    if plant.num_positions() != plant.num_velocities():
        raise UnsupportedTreeError(
            f"{plant.num_positions()} positions and {plant.num_velocities()} velocities: the "
            "compiled model needs q = v (revolute, prismatic, universal joints)"
        )
    world = plant.world_body().index()
    joints = [plant.get_joint(JointIndex(k)) for k in range(plant.num_joints())]
    children: dict = {}
    for joint in joints:
        children.setdefault(joint.parent_body().index(), []).append(joint)
    links: list[tuple] = []  # (parent, kind, axis, R, p, coordinate)
    where = {world: (-1, np.eye(3), np.zeros(3))}  # body -> (link, R_LB, p_LB)
    stack = [world]
    while stack:  # depth first from the world: parents before children
        body = stack.pop()
        for joint in reversed(children.get(body, [])):
            link, R_LP, p_LP = where[body]
            R_PF, p_PF = _pose(joint.frame_on_parent().GetFixedPoseInBodyFrame())
            R_CM, p_CM = _pose(joint.frame_on_child().GetFixedPoseInBodyFrame())
            R_MC, p_MC = R_CM.T, -R_CM.T @ p_CM
            R, p = R_LP @ R_PF, R_LP @ p_PF + p_LP  # the joint's frame F in link L
            kind = joint.type_name()
            if kind == "weld":
                R_FM, p_FM = _pose(joint.X_FM())
                R, p = R @ R_FM, R @ p_FM + p
                child_pose = (link, R @ R_MC, R @ p_MC + p)
            elif kind in ("revolute", "prismatic"):
                if joint.position_start() != joint.velocity_start():
                    raise UnsupportedTreeError(f"joint {joint.name()!r}: q and v indices differ")
                axis = joint.revolute_axis() if kind == "revolute" else joint.translation_axis()
                links.append((link, REVOLUTE if kind == "revolute" else PRISMATIC,
                              np.asarray(axis, dtype=float), R, p, joint.velocity_start()))
                child_pose = (len(links) - 1, R_MC, p_MC)
            elif kind == "universal":
                # R_FM = R_x(q0) R_y(q1): a link turning about F's x, then one about its y
                start = joint.velocity_start()
                links.append((link, REVOLUTE, np.array([1.0, 0.0, 0.0]), R, p, start))
                links.append((len(links) - 1, REVOLUTE, np.array([0.0, 1.0, 0.0]), np.eye(3),
                              np.zeros(3), start + 1))
                child_pose = (len(links) - 1, R_MC, p_MC)
            else:
                raise UnsupportedTreeError(
                    f"joint {joint.name()!r} of type {kind}: the compiled model covers "
                    f"{', '.join(SUPPORTED_JOINT_TYPES)} joints"
                )
            where[joint.child_body().index()] = child_pose
            stack.append(joint.child_body().index())
    n_links = len(links)
    ancestors = np.zeros((max(n_links, 1), max(n_links, 1)), dtype=np.bool_)
    for k in range(n_links):
        j = k
        while j >= 0:
            ancestors[k, j] = True
            j = links[j][0]
    bodies = [plant.get_body(BodyIndex(k)) for k in range(plant.num_bodies()) if k != world]
    missing = [b.name() for b in bodies if b.index() not in where]
    if missing:
        raise UnsupportedTreeError(f"bodies {missing} are not connected to the world")
    coordinates = sorted(link[5] for link in links)
    if coordinates != list(range(plant.num_velocities())):
        raise UnsupportedTreeError("the links do not cover the plant's velocities once each")

    def stacked(k, shape):
        return (np.array([link[k] for link in links], dtype=float).reshape((-1, *shape))
                if links else np.zeros((0, *shape)))

    return Tree(
        parent=np.array([link[0] for link in links], dtype=np.int64),
        kind=np.array([link[1] for link in links], dtype=np.int64),
        axis=stacked(2, (3,)),
        place_R=stacked(3, (3, 3)),
        place_p=stacked(4, (3,)),
        coordinate=np.array([link[5] for link in links], dtype=np.int64),
        ancestors=ancestors,
        body_link=np.array([where[b.index()][0] for b in bodies], dtype=np.int64),
        body_R=np.array([where[b.index()][1] for b in bodies], dtype=float).reshape(-1, 3, 3),
        body_p=np.array([where[b.index()][2] for b in bodies], dtype=float).reshape(-1, 3),
        gravity=np.asarray(plant.gravity_field().gravity_vector(), dtype=float).copy(),
        body_names=tuple(b.name() for b in bodies),
        num_coordinates=plant.num_velocities(),
    )


# ---------------------------------------------------------------------------- kernels
_jit = nb.njit(cache=True, fastmath=False, nogil=True)


@_jit
def _mm(A, B):
    """A B (loops: small matrices, no BLAS)."""
    n, k = A.shape
    m = B.shape[1]
    C = np.zeros((n, m))
    for i in range(n):
        for t in range(k):
            a = A[i, t]
            if a != 0.0:
                for j in range(m):
                    C[i, j] += a * B[t, j]
    return C


@_jit
def _mv(A, x):
    """A x."""
    n, k = A.shape
    y = np.zeros(n)
    for i in range(n):
        s = 0.0
        for t in range(k):
            s += A[i, t] * x[t]
        y[i] = s
    return y


@_jit
def _tm(A, B):
    """A^T B."""
    k, n = A.shape
    m = B.shape[1]
    C = np.zeros((n, m))
    for t in range(k):
        for i in range(n):
            a = A[t, i]
            if a != 0.0:
                for j in range(m):
                    C[i, j] += a * B[t, j]
    return C


@_jit
def _tv(A, x):
    """A^T x."""
    k, n = A.shape
    y = np.zeros(n)
    for t in range(k):
        xt = x[t]
        if xt != 0.0:
            for i in range(n):
                y[i] += A[t, i] * xt
    return y


@_jit
def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@_jit
def _cross_into(a, b, out):
    """out = a x b (out must not alias a or b)."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@_jit
def _cross_add(a, b, scale, out):
    """out += scale (a x b)."""
    out[0] += scale * (a[1] * b[2] - a[2] * b[1])
    out[1] += scale * (a[2] * b[0] - a[0] * b[2])
    out[2] += scale * (a[0] * b[1] - a[1] * b[0])


@_jit
def _mat3_into(A, B, out):
    """out = A B (3 x 3)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@_jit
def _vec3_into(A, x, out):
    """out = A x (3 x 3 times 3)."""
    for i in range(3):
        out[i] = A[i, 0] * x[0] + A[i, 1] * x[1] + A[i, 2] * x[2]


@_jit
def _tvec3_into(A, x, out):
    """out = A^T x (3 x 3 times 3)."""
    for i in range(3):
        out[i] = A[0, i] * x[0] + A[1, i] * x[1] + A[2, i] * x[2]


@_jit
def _rotation_into(axis, angle, out):
    """Rodrigues: the rotation by ``angle`` about the unit ``axis``."""
    c, s = math.cos(angle), math.sin(angle)
    x, y, z = axis[0], axis[1], axis[2]
    t = 1.0 - c
    out[0, 0] = c + x * x * t
    out[0, 1] = x * y * t - z * s
    out[0, 2] = x * z * t + y * s
    out[1, 0] = y * x * t + z * s
    out[1, 1] = c + y * y * t
    out[1, 2] = y * z * t - x * s
    out[2, 0] = z * x * t - y * s
    out[2, 1] = z * y * t + x * s
    out[2, 2] = c + z * z * t


@_jit
def _forward(tree, q, v, a, a_world, velocities):
    """Link kinematics at (q, v, a): per link its frame's rotation R and origin p in the
    world; its angular velocity w, its origin's velocity vo, angular acceleration al and
    its origin's acceleration ao (classical; the world accelerates at ``a_world``, e.g.
    ``-g`` for gravity); its joint's world axis z, the joint origin o, o's velocity vz and
    ``w_parent x z`` (wz). Without ``velocities`` only R, p, z, o are filled."""
    parent, kind, axis, place_R, place_p, coordinate = tree[:6]
    n = parent.shape[0]
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    z = np.empty((n, 3))
    o = np.empty((n, 3))
    w = np.zeros((n, 3))
    vo = np.zeros((n, 3))
    al = np.zeros((n, 3))
    ao = np.zeros((n, 3))
    vz = np.zeros((n, 3))
    wz = np.zeros((n, 3))
    eye = np.eye(3)
    zero = np.zeros(3)
    RF = np.empty((3, 3))
    Rq = np.empty((3, 3))
    r = np.empty(3)
    t1 = np.empty(3)
    t2 = np.empty(3)
    for j in range(n):
        k = parent[j]
        if k < 0:
            RP, pP, wP, vP, alP, aP = eye, zero, zero, zero, zero, a_world
        else:
            RP, pP, wP, vP, alP, aP = R[k], p[k], w[k], vo[k], al[k], ao[k]
        _mat3_into(RP, place_R[j], RF)
        _vec3_into(RP, place_p[j], r)  # o - p_parent
        for i in range(3):
            o[j, i] = pP[i] + r[i]
        _vec3_into(RF, axis[j], z[j])
        qj = q[coordinate[j]]
        if kind[j] == REVOLUTE:
            _rotation_into(axis[j], qj, Rq)
            _mat3_into(RF, Rq, R[j])
            for i in range(3):
                p[j, i] = o[j, i]
        else:
            R[j] = RF
            for i in range(3):
                p[j, i] = o[j, i] + z[j, i] * qj
        if not velocities:
            continue
        qd, qdd = v[coordinate[j]], a[coordinate[j]]
        zj = z[j]
        _cross_into(wP, zj, wz[j])
        # the joint origin, fixed in the parent: velocity and acceleration
        _cross_into(wP, r, t1)  # w x r
        _cross_into(wP, t1, t2)  # w x (w x r)
        for i in range(3):
            vz[j, i] = vP[i] + t1[i]
            ao[j, i] = aP[i] + t2[i]
        _cross_add(alP, r, 1.0, ao[j])
        if kind[j] == REVOLUTE:
            for i in range(3):
                w[j, i] = wP[i] + zj[i] * qd
                al[j, i] = alP[i] + zj[i] * qdd + wz[j, i] * qd
                vo[j, i] = vz[j, i]
        else:
            # the link's origin is s = z q along the axis from o
            for i in range(3):
                w[j, i] = wP[i]
                al[j, i] = alP[i]
                r[i] = zj[i] * qj
            _cross_into(wP, r, t1)
            _cross_into(wP, t1, t2)
            for i in range(3):
                vo[j, i] = vz[j, i] + t1[i] + zj[i] * qd
                ao[j, i] += t2[i] + 2.0 * wz[j, i] * qd + zj[i] * qdd
            _cross_add(alP, r, 1.0, ao[j])
    return R, p, z, o, w, vo, al, ao, vz, wz


@_jit
def _point(R, p, link, p_link):
    """World position of a point fixed in ``link`` (-1: the world)."""
    x = p_link.copy()
    if link >= 0:
        _vec3_into(R[link], p_link, x)
        for i in range(3):
            x[i] += p[link, i]
    return x


@_jit
def _point_jacobian(tree, kin, link, p_link, nv, with_rate):
    """(x, J, xdot, Jdot) of a point fixed in ``link``: its world position, the Jacobian
    of its velocity (3 x nv) and, ``with_rate``, its velocity and the Jacobian's rate."""
    kind, coordinate, ancestors = tree[1], tree[5], tree[6]
    R, p, z, o, w, vo, al, ao, vz, wz = kin
    x = _point(R, p, link, p_link)
    J = np.zeros((3, nv))
    Jd = np.zeros((3, nv))
    xd = np.zeros(3)
    if link < 0:
        return x, J, xd, Jd
    d = np.empty(3)
    e = np.empty(3)
    if with_rate:
        for i in range(3):
            d[i] = x[i] - p[link, i]
        _cross_into(w[link], d, xd)
        for i in range(3):
            xd[i] += vo[link, i]
    for j in range(link + 1):
        if not ancestors[link, j]:
            continue
        c = coordinate[j]
        if kind[j] == REVOLUTE:
            for i in range(3):
                d[i] = x[i] - o[j, i]
            J[0, c] = z[j, 1] * d[2] - z[j, 2] * d[1]
            J[1, c] = z[j, 2] * d[0] - z[j, 0] * d[2]
            J[2, c] = z[j, 0] * d[1] - z[j, 1] * d[0]
            if with_rate:
                for i in range(3):
                    e[i] = xd[i] - vz[j, i]
                Jd[0, c] = (wz[j, 1] * d[2] - wz[j, 2] * d[1]) + (z[j, 1] * e[2] - z[j, 2] * e[1])
                Jd[1, c] = (wz[j, 2] * d[0] - wz[j, 0] * d[2]) + (z[j, 2] * e[0] - z[j, 0] * e[2])
                Jd[2, c] = (wz[j, 0] * d[1] - wz[j, 1] * d[0]) + (z[j, 0] * e[1] - z[j, 1] * e[0])
        else:
            for i in range(3):
                J[i, c] = z[j, i]
                if with_rate:
                    Jd[i, c] = wz[j, i]
    return x, J, xd, Jd


@_jit
def _angular_jacobian(tree, kin, link, nv, with_rate):
    """(R_link, J_w, Jdot_w): the link's rotation and the Jacobian of its angular velocity
    (3 x nv) with its rate."""
    kind, coordinate, ancestors = tree[1], tree[5], tree[6]
    R, z, wz = kin[0], kin[2], kin[9]
    J = np.zeros((3, nv))
    Jd = np.zeros((3, nv))
    if link < 0:
        return np.eye(3), J, Jd
    for j in range(link + 1):
        if ancestors[link, j] and kind[j] == REVOLUTE:
            for i in range(3):
                J[i, coordinate[j]] = z[j, i]
                if with_rate:
                    Jd[i, coordinate[j]] = wz[j, i]
    return R[link].copy(), J, Jd


@_jit
def _wrench_regressor_into(w, alpha, a, K):
    """K (6 x 10), ``[n; f] = K pi``: the wrench about the body origin, in the body frame,
    for the body's angular velocity ``w``, angular acceleration ``alpha`` and origin
    acceleration ``a`` (body frame); pi = (m, m p, m G: xx, yy, zz, xy, xz, yz)
    (:func:`~drake_rbfn.mechanisms.regressor.body_wrench_regressor`)."""
    K[:, :] = 0.0
    # f = m a + alpha x h + w x (w x h);  n = J alpha + w x (J w) + h x a
    K[3, 0], K[4, 0], K[5, 0] = a[0], a[1], a[2]
    # n += h x a = -a x h
    K[0, 2], K[0, 3] = a[2], -a[1]
    K[1, 1], K[1, 3] = -a[2], a[0]
    K[2, 1], K[2, 2] = a[1], -a[0]
    # f += (skew(alpha) + skew(w)^2) h
    wx, wy, wz = w[0], w[1], w[2]
    K[3, 1] = -(wy * wy + wz * wz)
    K[3, 2] = wx * wy - alpha[2]
    K[3, 3] = wx * wz + alpha[1]
    K[4, 1] = wx * wy + alpha[2]
    K[4, 2] = -(wx * wx + wz * wz)
    K[4, 3] = wy * wz - alpha[0]
    K[5, 1] = wx * wz - alpha[1]
    K[5, 2] = wy * wz + alpha[0]
    K[5, 3] = -(wx * wx + wy * wy)
    # n += J alpha + w x (J w), with J w = L(w) (Jxx, Jyy, Jzz, Jxy, Jxz, Jyz):
    # L(w) columns: (wx,0,0), (0,wy,0), (0,0,wz), (wy,wx,0), (wz,0,wx), (0,wz,wy)
    ax, ay, az = alpha[0], alpha[1], alpha[2]
    # column Jxx: L = (wx, 0, 0); w x L = (0, wz wx, -wy wx)
    K[0, 4], K[1, 4], K[2, 4] = ax, wz * wx, -wy * wx
    # Jyy: L = (0, wy, 0); w x L = (-wz wy, 0, wx wy)
    K[0, 5], K[1, 5], K[2, 5] = -wz * wy, ay, wx * wy
    # Jzz: L = (0, 0, wz); w x L = (wy wz, -wx wz, 0)
    K[0, 6], K[1, 6], K[2, 6] = wy * wz, -wx * wz, az
    # Jxy: L = (wy, wx, 0); w x L = (-wz wx, wz wy, wx wx - wy wy)
    K[0, 7], K[1, 7], K[2, 7] = ay - wz * wx, ax + wz * wy, wx * wx - wy * wy
    # Jxz: L = (wz, 0, wx); w x L = (wy wx, wz wz - wx wx, -wy wz)
    K[0, 8], K[1, 8], K[2, 8] = az + wy * wx, wz * wz - wx * wx, ax - wy * wz
    # Jyz: L = (0, wz, wy); w x L = (wy wy - wz wz, -wx wy, wx wz)
    K[0, 9], K[1, 9], K[2, 9] = wy * wy - wz * wz, az - wx * wy, ay + wx * wz


@_jit
def _accumulate(tree, kin, Y, weight, pi, nv):
    """Add ``weight`` x the bodies' generalized forces ``sum_b J_b^T K_b`` to ``Y``: the
    raw regressor's columns (``pi`` empty; Y is nv x 10 nb) or, with ``pi`` (nb x 10), the
    forces themselves (Y is nv x 1)."""
    kind, coordinate, ancestors, body_link, body_R, body_p = (
        tree[1], tree[5], tree[6], tree[7], tree[8], tree[9])
    R, p, z, o, w, vo, al, ao = kin[:8]
    with_parameters = pi.shape[0] > 0
    R_b = np.empty((3, 3))
    r = np.empty(3)
    x_b = np.empty(3)
    a_b = np.empty(3)
    t1 = np.empty(3)
    wB = np.empty(3)
    alB = np.empty(3)
    aB = np.empty(3)
    K = np.empty((6, 10))
    W = np.empty((6, 10))  # the columns' wrenches in the world (n about x_b; f)
    zd = np.empty(3)
    d = np.empty(3)
    for b in range(body_link.shape[0]):
        link = body_link[b]
        if link < 0:
            continue
        _mat3_into(R[link], body_R[b], R_b)
        _vec3_into(R[link], body_p[b], r)
        for i in range(3):
            x_b[i] = p[link, i] + r[i]
        wl, all_ = w[link], al[link]
        _cross_into(wl, r, t1)
        _cross_into(wl, t1, a_b)
        for i in range(3):
            a_b[i] += ao[link, i]
        _cross_add(all_, r, 1.0, a_b)
        _tvec3_into(R_b, wl, wB)
        _tvec3_into(R_b, all_, alB)
        _tvec3_into(R_b, a_b, aB)
        _wrench_regressor_into(wB, alB, aB, K)
        m = 1 if with_parameters else 10
        if with_parameters:
            for i in range(6):
                s = 0.0
                for c in range(10):
                    s += K[i, c] * pi[b, c]
                K[i, 0] = s
        for c in range(m):  # to the world: n_W = R_b n_B, f_W = R_b f_B
            for i in range(3):
                W[i, c] = R_b[i, 0] * K[0, c] + R_b[i, 1] * K[1, c] + R_b[i, 2] * K[2, c]
                W[3 + i, c] = R_b[i, 0] * K[3, c] + R_b[i, 1] * K[4, c] + R_b[i, 2] * K[5, c]
        col0 = 0 if with_parameters else 10 * b
        for j in range(link + 1):
            if not ancestors[link, j]:
                continue
            row = coordinate[j]
            zj = z[j]
            if kind[j] == REVOLUTE:
                # z . (n + d x f) = z . n + (z x d) . f, d = x_b - o_j
                for i in range(3):
                    d[i] = x_b[i] - o[j, i]
                _cross_into(zj, d, zd)
                for c in range(m):
                    Y[row, col0 + c] += weight * (
                        zj[0] * W[0, c] + zj[1] * W[1, c] + zj[2] * W[2, c]
                        + zd[0] * W[3, c] + zd[1] * W[4, c] + zd[2] * W[5, c])
            else:
                for c in range(m):
                    Y[row, col0 + c] += weight * (zj[0] * W[3, c] + zj[1] * W[4, c]
                                                  + zj[2] * W[5, c])


@_jit
def _generalized_forces(tree, q, v, a, u, gravity, pi, nv, nb):
    """``M a + C(v) u - tau_g`` (``pi`` nb x 10, a column nv x 1) or its raw regressor
    (``pi`` empty: nv x 10 nb), the Coriolis term by polarisation."""
    cols = 1 if pi.shape[0] > 0 else 10 * nb
    Y = np.zeros((nv, cols))
    zero = np.zeros(nv)
    kin = _forward(tree, q, zero, a, -gravity, True)
    _accumulate(tree, kin, Y, 1.0, pi, nv)
    if np.any(u != 0.0):
        no_gravity = np.zeros(3)
        kin = _forward(tree, q, v + u, zero, no_gravity, True)
        _accumulate(tree, kin, Y, 0.25, pi, nv)
        kin = _forward(tree, q, v - u, zero, no_gravity, True)
        _accumulate(tree, kin, Y, -0.25, pi, nv)
    return Y


@_jit
def generalized_forces(parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link,
        body_R, body_p,
        q, v, a, u, gravity, pi):
    """``M(q) a + C(q, v) u - tau_g(q)`` (nv) with raw parameters ``pi`` (nb x 10)."""
    tree = (parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link, body_R,
            body_p)
    nv = q.shape[0]
    return _generalized_forces(tree, q, v, a, u, gravity, pi, nv, pi.shape[0])[:, 0]


@_jit
def raw_regressor(parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link,
        body_R, body_p,
        q, v, a, u, gravity, nb):
    """The raw regressor (nv x 10 nb): ``Y pi = M a + C(v) u - tau_g``."""
    tree = (parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link, body_R,
            body_p)
    return _generalized_forces(tree, q, v, a, u, gravity, np.zeros((0, 10)), q.shape[0], nb)


@_jit
def mass_matrix(parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link,
        body_R, body_p,
        q, pi):
    """M(q) (nv x nv): column k is the generalized force of a unit acceleration k."""
    tree = (parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link, body_R,
            body_p)
    nv = q.shape[0]
    M = np.empty((nv, nv))
    zero = np.zeros(nv)
    for k in range(nv):
        e = np.zeros(nv)
        e[k] = 1.0
        M[:, k] = _generalized_forces(tree, q, zero, e, zero, np.zeros(3), pi, nv,
                                      pi.shape[0])[:, 0]
    return 0.5 * (M + M.T)


@_jit
def point_jacobian(parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link,
        body_R, body_p,
                   q, v, link, p_link):
    """(x, J, xdot, Jdot) of a point fixed in ``link`` at (q, v): its world position, the
    Jacobian of its velocity (3 x nv), its velocity and the Jacobian's rate."""
    tree = (parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link, body_R,
            body_p)
    nv = q.shape[0]
    kin = _forward(tree, q, v, np.zeros(nv), np.zeros(3), True)
    return _point_jacobian(tree, kin, link, p_link, nv, True)


# ---------------------------------------------------------------------------- dense algebra
@_jit
def _cholesky_solve(A, B):
    """A^-1 B for a symmetric positive definite A (Cholesky); (X, ok)."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return np.zeros(B.shape), False
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    X = B.copy()
    for c in range(X.shape[1]):
        for i in range(n):
            s = X[i, c]
            for k in range(i):
                s -= L[i, k] * X[k, c]
            X[i, c] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = X[i, c]
            for k in range(i + 1, n):
                s -= L[k, i] * X[k, c]
            X[i, c] = s / L[i, i]
    return X, True


@_jit
def _solve(A, b):
    """A^-1 b for a square A (LU with partial pivoting); zeros if A is singular."""
    n = A.shape[0]
    LU = A.copy()
    x = b.copy()
    for k in range(n):
        pivot = k
        for i in range(k + 1, n):
            if abs(LU[i, k]) > abs(LU[pivot, k]):
                pivot = i
        if LU[pivot, k] == 0.0:
            return np.zeros(n)
        if pivot != k:
            for j in range(n):
                LU[k, j], LU[pivot, j] = LU[pivot, j], LU[k, j]
            x[k], x[pivot] = x[pivot], x[k]
        for i in range(k + 1, n):
            f = LU[i, k] / LU[k, k]
            LU[i, k] = f
            for j in range(k + 1, n):
                LU[i, j] -= f * LU[k, j]
            x[i] -= f * x[k]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for j in range(i + 1, n):
            s -= LU[i, j] * x[j]
        x[i] = s / LU[i, i]
    return x


@_jit
def _left_inverse(A):
    """(A^T A)^-1 A^T for a full-column-rank A; (X, ok)."""
    return _cholesky_solve(_tm(A, A), np.ascontiguousarray(A.T))


@_jit
def _symmetric_eigenvalues(A):
    """Eigenvalues of a symmetric matrix (cyclic Jacobi, to round-off), ascending."""
    A = A.copy()
    n = A.shape[0]
    for _ in range(60):
        off = 0.0
        for i in range(n):
            for j in range(i + 1, n):
                off += A[i, j] * A[i, j]
        scale = 0.0
        for i in range(n):
            scale += A[i, i] * A[i, i]
        if off <= 1e-34 * scale or off == 0.0:
            break
        for i in range(n):
            for j in range(i + 1, n):
                if A[i, j] == 0.0:
                    continue
                theta = (A[j, j] - A[i, i]) / (2.0 * A[i, j])
                t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    aki, akj = A[k, i], A[k, j]
                    A[k, i] = c * aki - s * akj
                    A[k, j] = s * aki + c * akj
                for k in range(n):
                    aik, ajk = A[i, k], A[j, k]
                    A[i, k] = c * aik - s * ajk
                    A[j, k] = s * aik + c * ajk
    return np.sort(np.diag(A).copy())


@_jit
def inverse_condition(A):
    """s_min / s_max of A (columns), 0 for a zero matrix."""
    ev = _symmetric_eigenvalues(_tm(A, A))
    if ev[-1] <= 0.0:
        return 0.0
    return math.sqrt(max(ev[0], 0.0) / ev[-1])


# ---------------------------------------------------------------------------- loop closures
@_jit
def _closures(tree, kin, closures, nv, with_rate):
    """(H, J_H, Jdot_H) of the loop closures (3 rows each): ``closures`` rows are
    (link_A, p_A (3), link_B, p_B (3)) as floats."""
    m = closures.shape[0]
    H = np.empty(3 * m)
    J = np.empty((3 * m, nv))
    Jd = np.zeros((3 * m, nv))
    for k in range(m):
        c = closures[k]
        xa, Ja, _, Jda = _point_jacobian(tree, kin, int(c[0]), c[1:4], nv, with_rate)
        xb, Jb, _, Jdb = _point_jacobian(tree, kin, int(c[4]), c[5:8], nv, with_rate)
        for i in range(3):
            H[3 * k + i] = xa[i] - xb[i]
            for j in range(nv):
                J[3 * k + i, j] = Ja[i, j] - Jb[i, j]
                if with_rate:
                    Jd[3 * k + i, j] = Jda[i, j] - Jdb[i, j]
    return H, J, Jd


@_jit
def _newton(tree, closures, q, free, tol, max_iterations):
    """Newton on the closures over the coordinates ``free`` from ``q`` (in place).

    Returns (|H|, ok, J_H at q). A step that increases the residual is halved (up to 8
    times); a residual within 1000 tol is accepted when Newton stalls (rounding), as
    :meth:`~drake_rbfn.mechanisms.kinematics.NumericKinematics._newton` does."""
    nv = q.shape[0]
    zero = np.zeros(nv)
    floor = 1e3 * tol
    kin = _forward(tree, q, zero, zero, zero[:3], False)
    H, J, _ = _closures(tree, kin, closures, nv, False)
    norm = np.max(np.abs(H))
    for _ in range(max_iterations):
        if norm <= tol:
            return norm, True, J
        X, ok = _left_inverse(np.ascontiguousarray(J[:, free]))
        if not ok:
            return norm, False, J
        dq = -_mv(X, H)
        q_new = q.copy()
        norm_new = norm
        H_new, J_new = H, J
        for _ in range(9):
            q_new[:] = q
            q_new[free] += dq
            kin = _forward(tree, q_new, zero, zero, zero[:3], False)
            H_new, J_new, _ = _closures(tree, kin, closures, nv, False)
            norm_new = np.max(np.abs(H_new))
            if norm_new < norm or norm_new <= floor:
                break
            dq = 0.5 * dq
        stalled = norm_new > 0.5 * norm
        q[:] = q_new
        H, J, norm = H_new, J_new, norm_new
        if stalled and norm <= floor:
            return norm, True, J
        if not np.isfinite(norm):
            return norm, False, J
    return norm, norm <= floor, J


@_jit
def _jacobi_sweeps(B, V, max_sweeps):
    """Diagonalise the symmetric ``B`` in place by cyclic Jacobi rotations, accumulating
    them into ``V`` (B_in = V_rot B_out V_rot^T); stops at round-off."""
    n = B.shape[0]
    for _ in range(max_sweeps):
        off = 0.0
        diag = 0.0
        for i in range(n):
            diag += B[i, i] * B[i, i]
            for j in range(i + 1, n):
                off += B[i, j] * B[i, j]
        if off <= 1e-32 * diag:
            return
        for i in range(n):
            for j in range(i + 1, n):
                if B[i, j] == 0.0:
                    continue
                theta = (B[j, j] - B[i, i]) / (2.0 * B[i, j])
                t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    bki, bkj = B[k, i], B[k, j]
                    B[k, i] = c * bki - s * bkj
                    B[k, j] = s * bki + c * bkj
                for k in range(n):
                    bik, bjk = B[i, k], B[j, k]
                    B[i, k] = c * bik - s * bjk
                    B[j, k] = s * bik + c * bjk
                for k in range(n):
                    vki, vkj = V[k, i], V[k, j]
                    V[k, i] = c * vki - s * vkj
                    V[k, j] = s * vki + c * vkj


@_jit
def _inverse_condition_warm(Jp, V):
    """Inverse condition number (s_min / s_max) of a full-column-rank matrix (J_p) from
    the eigenvalues of its normal matrix A = J_p^T J_p, by Jacobi rotations on V^T A V, V
    the last call's eigenvectors (updated in place): nearly diagonal already, so a sweep or
    two reach round-off."""
    A = _tm(Jp, Jp)
    B = _tm(V, _mm(A, V))
    _jacobi_sweeps(B, V, 60)
    n = B.shape[0]
    small, big = B[0, 0], B[0, 0]
    for i in range(1, n):
        small = min(small, B[i, i])
        big = max(big, B[i, i])
    # re-orthonormalise V (Gram-Schmidt) so that round-off does not accumulate over calls
    for j in range(n):
        for k in range(j):
            d = 0.0
            for i in range(n):
                d += V[i, j] * V[i, k]
            for i in range(n):
                V[i, j] -= d * V[i, k]
        d = 0.0
        for i in range(n):
            d += V[i, j] * V[i, j]
        d = math.sqrt(d)
        for i in range(n):
            V[i, j] /= d
    return math.sqrt(max(small, 0.0) / big) if big > 0.0 else 0.0


@_jit
def _psi(J, active, passive, psi):
    """Psi (nv x na, into ``psi``) from dH/dq at a closed q; (J_p^+, ok)."""
    na = active.shape[0]
    X, ok = _left_inverse(np.ascontiguousarray(J[:, passive]))
    psi[:, :] = 0.0
    for i in range(na):
        psi[active[i], i] = 1.0
    if ok:
        rows = -_mm(X, np.ascontiguousarray(J[:, active]))
        for k in range(passive.shape[0]):
            psi[passive[k]] = rows[k]
    return X, ok


@_jit
def _close(tree, closures, active, passive, q_a, state_q, state_psi, eigenvectors, tol,
           max_iterations, max_active_step):
    """Close the chain at ``q_a`` from the state (q, Psi: a closed configuration and its
    Psi, updated in place): a first-order prediction with the state's Psi, then Newton on
    the closures for the passive joints, following ``q_a`` in steps of at most
    ``max_active_step`` (the branch is kept).

    Returns (status, |H|, type II measure, J_p^+, Jp); status 0: closed; 1: Newton failed;
    2: a singular J_p."""
    nv = state_q.shape[0]
    na = active.shape[0]
    q = state_q.copy()
    q_a0 = q[active].copy()
    jump = 0.0
    for i in range(na):
        jump = max(jump, abs(q_a[i] - q_a0[i]))
    steps = max(1, int(math.ceil(jump / max_active_step)))
    norm = 0.0
    J = np.zeros((3 * closures.shape[0], nv))
    for s in range(1, steps + 1):
        target = q_a0 + (q_a - q_a0) * (s / steps)
        if steps == 1 and state_psi.shape[0] == nv:
            q += _mv(state_psi, target - q[active])
        q[active] = target
        norm, ok, J = _newton(tree, closures, q, passive, tol, max_iterations)
        if not ok:
            return 1, norm, 0.0, np.zeros((0, 0)), np.zeros((0, 0))
    X, ok = _psi(J, active, passive, state_psi)
    if not ok:
        return 2, norm, 0.0, X, np.zeros((0, 0))
    state_q[:] = q
    Jp = np.ascontiguousarray(J[:, passive])
    return 0, norm, _inverse_condition_warm(Jp, eigenvectors), X, Jp


@_jit
def _psi_dot(tree, closures, passive, q, psi, X, v_a):
    """Psidot(v) (nv x na) at a closed q with its Psi and J_p^+ (X):
    ``-J_p^+ Jdot_H(v) Psi`` at the passive rows, v = Psi v_a."""
    nv, na = psi.shape
    v = _mv(psi, v_a)
    zero = np.zeros(nv)
    kin = _forward(tree, q, v, zero, np.zeros(3), True)
    _, _, Jd = _closures(tree, kin, closures, nv, True)
    out = np.zeros((nv, na))
    rows = -_mm(X, _mm(Jd, psi))
    for k in range(passive.shape[0]):
        out[passive[k]] = rows[k]
    return out


@_jit
def chain_step(parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link,
        body_R, body_p,
               closures, active, passive, q_a, v_a, state_q, state_psi, eigenvectors, tol,
               max_iterations, max_active_step, want):
    """One call for the closed chain at (q_a, v_a), continuing from the state (q, Psi;
    updated in place) and the type II measure's eigenvectors (updated).

    Returns (status, |H|, type II measure, Psidot): status as in :func:`_close`; Psidot
    (nv x na) only with ``want`` (else empty)."""
    tree = (parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link, body_R,
            body_p)
    status, norm, measure, X, _ = _close(tree, closures, active, passive, q_a, state_q,
                                         state_psi, eigenvectors, tol, max_iterations,
                                         max_active_step)
    if status != 0 or not want:
        return status, norm, measure, np.zeros((0, 0))
    return status, norm, measure, _psi_dot(tree, closures, passive, state_q, state_psi, X, v_a)


@_jit
def chain_torque(parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link,
        body_R, body_p,
                 closures, active, passive, q_a, v_a, vdot_r, v_r, gravity, pi, state_q,
                 state_psi, eigenvectors, tol, max_iterations, max_active_step):
    """``Ma vdot_r + Ca(q, v) v_r + Ga`` at (q_a, v_a) with raw parameters ``pi``:
    ``Psi^T (M a_O + C_O(Psi v_a) Psi v_r - tau_g)``, ``a_O = Psi vdot_r + Psidot v_r``.
    Returns (tau, status, |H|, type II measure); the state as in :func:`chain_step`."""
    tree = (parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link, body_R,
            body_p)
    status, norm, measure, X, _ = _close(tree, closures, active, passive, q_a, state_q,
                                         state_psi, eigenvectors, tol, max_iterations,
                                         max_active_step)
    na = active.shape[0]
    if status != 0:
        return np.zeros(na), status, norm, measure
    q, psi = state_q, state_psi
    psid = _psi_dot(tree, closures, passive, q, psi, X, v_a)
    a_o = _mv(psi, vdot_r) + _mv(psid, v_r)
    nv = q.shape[0]
    tau = _generalized_forces(tree, q, _mv(psi, v_a), a_o, _mv(psi, v_r), gravity, pi, nv,
                              pi.shape[0])[:, 0]
    return _tv(psi, tau), status, norm, measure


@_jit
def chain_regressor(parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link,
        body_R, body_p,
                    closures, active, passive, q_a, v_a, v_r, vdot_r, gravity, nb, state_q,
                    state_psi, eigenvectors, tol, max_iterations, max_active_step):
    """``Psi^T Y_raw(q, Psi v_a, Psi vdot_r + Psidot v_r, Psi v_r)`` (na x 10 nb): the
    closed chain's raw Slotine-Li regressor, ``Y pi = Ma vdot_r + Ca v_r + Ga``.
    Returns (Y, status, |H|, type II measure); the state as in :func:`chain_step`."""
    tree = (parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link, body_R,
            body_p)
    status, norm, measure, X, _ = _close(tree, closures, active, passive, q_a, state_q,
                                         state_psi, eigenvectors, tol, max_iterations,
                                         max_active_step)
    na = active.shape[0]
    if status != 0:
        return np.zeros((na, 10 * nb)), status, norm, measure
    q, psi = state_q, state_psi
    psid = _psi_dot(tree, closures, passive, q, psi, X, v_a)
    a_o = _mv(psi, vdot_r) + _mv(psid, v_r)
    nv = q.shape[0]
    Y = _generalized_forces(tree, q, _mv(psi, v_a), a_o, _mv(psi, v_r), gravity,
                            np.zeros((0, 10)), nv, nb)
    return _tm(psi, Y), status, norm, measure


@_jit
def slotine_li_regressor(parent, kind, axis, place_R, place_p, coordinate, ancestors,
                         body_link, body_R, body_p, closures, active, passive, q_a, v_a, v_r,
                         vdot_r, gravity, nb, R, eps, friction, bias, state_q, state_psi,
                         eigenvectors, tol, max_iterations, max_active_step):
    """Slotine-Li's ``Y_a`` (na x p) in one call: the closed chain's raw regressor mapped
    onto the route's parameters (``Psi^T Y_raw R``), then the optional columns per joint i:
    Coulomb ``tanh(v_i / eps)`` and viscous ``v_i`` (``friction``), a constant 1 (``bias``).
    Returns (Y, status, |H|, type II measure); the state as in :func:`chain_step`."""
    tree = (parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link, body_R,
            body_p)
    na = active.shape[0]
    p_inertial = R.shape[1]
    p = p_inertial + (2 * na if friction else 0) + (na if bias else 0)
    Y = np.zeros((na, p))
    status, norm, measure, X, _ = _close(tree, closures, active, passive, q_a, state_q,
                                         state_psi, eigenvectors, tol, max_iterations,
                                         max_active_step)
    if status != 0:
        return Y, status, norm, measure
    q, psi = state_q, state_psi
    psid = _psi_dot(tree, closures, passive, q, psi, X, v_a)
    a_o = _mv(psi, vdot_r) + _mv(psid, v_r)
    nv = q.shape[0]
    Y_raw = _generalized_forces(tree, q, _mv(psi, v_a), a_o, _mv(psi, v_r), gravity,
                                np.zeros((0, 10)), nv, nb)
    Y[:, :p_inertial] = _mm(_tm(psi, Y_raw), R)
    k = p_inertial
    if friction:
        for i in range(na):
            Y[i, k + i] = math.tanh(v_a[i] / eps)
            Y[i, k + na + i] = v_a[i]
        k += 2 * na
    if bias:
        for i in range(na):
            Y[i, k + i] = 1.0
    return Y, status, norm, measure


# ---------------------------------------------------------------------------- task space
@_jit
def _task(tree, kin, task, R_TW, p_WT, coords, nv, with_rate):
    """(x, J_x, Jdot_x) of the task (rows per coordinate: 0, 1, 2 the point's x, y, z in T;
    3 the body's rotation about T's z): ``task`` = (link, p (3))."""
    link = int(task[0])
    x_w, Jp, _, Jpd = _point_jacobian(tree, kin, link, task[1:4], nv, with_rate)
    R, Jw, Jwd = _angular_jacobian(tree, kin, link, nv, with_rate)
    m = coords.shape[0]
    x = np.empty(m)
    J = np.empty((m, nv))
    Jd = np.empty((m, nv))
    xt = _mv(R_TW, x_w - p_WT)
    Jpt, Jpdt = _mm(R_TW, Jp), _mm(R_TW, Jpd)
    Jwt, Jwdt = _mm(R_TW, Jw), _mm(R_TW, Jwd)
    for i in range(m):
        c = coords[i]
        if c < 3:
            x[i] = xt[c]
            J[i] = Jpt[c]
            Jd[i] = Jpdt[c]
        else:
            RT = _mm(R_TW, R)
            x[i] = math.atan2(RT[1, 0], RT[0, 0])
            J[i] = Jwt[2]
            Jd[i] = Jwdt[2]
    return x, J, Jd


@_jit
def _wrap_phi(e, coords):
    for i in range(coords.shape[0]):
        if coords[i] == 3:
            e[i] = (e[i] + math.pi) % (2.0 * math.pi) - math.pi
    return e


@_jit
def _ik_residual(tree, closures, task, R_TW, p_WT, coords, q, x_target):
    """([H; x - x_target], [J_H; J_x]) at q."""
    nv = q.shape[0]
    zero = np.zeros(nv)
    kin = _forward(tree, q, zero, zero, zero[:3], False)
    H, JH, _ = _closures(tree, kin, closures, nv, False)
    x, Jx, _ = _task(tree, kin, task, R_TW, p_WT, coords, nv, False)
    r = np.concatenate((H, _wrap_phi(x - x_target, coords)))
    K = np.empty((r.shape[0], nv))
    K[:H.shape[0]] = JH
    K[H.shape[0]:] = Jx
    return r, K


@_jit
def inverse_kinematics(parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link,
        body_R, body_p,
        closures, task, R_TW, p_WT, coords, q_guess, x_target, tol,
                       max_iterations):
    """Plant positions closing the loops with task coordinates ``x_target``: Newton on
    ``[H; x - x_target]`` over every coordinate from ``q_guess`` (a closed configuration
    near the target, e.g. the previous point of a path). Returns (q, |r|, ok)."""
    tree = (parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link, body_R,
            body_p)
    q = q_guess.copy()
    floor = 1e3 * tol
    r, K = _ik_residual(tree, closures, task, R_TW, p_WT, coords, q, x_target)
    norm = np.max(np.abs(r))
    for _ in range(max_iterations):
        if norm <= tol:
            return q, norm, True
        X, ok = _left_inverse(K)
        if not ok:
            return q, norm, False
        dq = -_mv(X, r)
        for _ in range(9):
            q_new = q + dq
            r_new, K_new = _ik_residual(tree, closures, task, R_TW, p_WT, coords, q_new,
                                        x_target)
            norm_new = np.max(np.abs(r_new))
            if norm_new < norm or norm_new <= floor:
                break
            dq = 0.5 * dq
        stalled = norm_new > 0.5 * norm
        q, r, K, norm = q_new, r_new, K_new, norm_new
        if stalled and norm <= floor:
            return q, norm, True
        if not np.isfinite(norm):
            return q, norm, False
    return q, norm, norm <= floor


@_jit
def _joint_motion(tree, closures, task, R_TW, p_WT, coords, active, passive, q, xdot, xddot,
                  V1, V2):
    """At a closed q: ``(v_a, vdot_a, type I, type II)`` of the task motion
    ``(xdot, xddot)``: ``v_a = J_x^-1 xdot``, ``vdot_a = J_x^-1 (xddot - Jdot_x v_a)``, with
    ``J_x = J_task Psi`` and ``Jdot_x v_a = Jdot_task v + J_task Psidot v_a``; the measures
    of :class:`~drake_rbfn.mechanisms.kinematics.SingularityMeasure` (type I of
    ``K = [J_H; J_task]``, type II of ``J_p``), from the eigenvectors V1, V2 (updated)."""
    nv = q.shape[0]
    na = active.shape[0]
    zero = np.zeros(nv)
    kin = _forward(tree, q, zero, zero, zero[:3], False)
    H, JH, _ = _closures(tree, kin, closures, nv, False)
    Jp = np.ascontiguousarray(JH[:, passive])
    X, _ = _left_inverse(Jp)
    psi = np.zeros((nv, na))
    for i in range(na):
        psi[active[i], i] = 1.0
    rows = -_mm(X, np.ascontiguousarray(JH[:, active]))
    for k in range(passive.shape[0]):
        psi[passive[k]] = rows[k]
    _, Jt, _ = _task(tree, kin, task, R_TW, p_WT, coords, nv, False)
    Jx = _mm(Jt, psi)
    v_a = _solve(Jx, xdot)
    v = _mv(psi, v_a)
    kin = _forward(tree, q, v, zero, zero[:3], True)
    _, _, JHd = _closures(tree, kin, closures, nv, True)
    _, _, Jtd = _task(tree, kin, task, R_TW, p_WT, coords, nv, True)
    vdot_p = -_mv(X, _mv(JHd, v))  # Psidot v_a at the passive rows
    bias = _mv(Jtd, v)
    for k in range(passive.shape[0]):
        bias += Jt[:, passive[k]] * vdot_p[k]
    vdot_a = _solve(Jx, xddot - bias)
    K = np.empty((JH.shape[0] + Jt.shape[0], nv))
    K[:JH.shape[0]] = JH
    K[JH.shape[0]:] = Jt
    return v_a, vdot_a, _inverse_condition_warm(K, V1), _inverse_condition_warm(Jp, V2)


@_jit
def path_motion(parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link,
        body_R, body_p,
                closures, task, R_TW, p_WT, coords, active, passive, q_start, x_start, X, Xd,
                Xdd, tol, max_iterations, max_task_step):
    """The active-joint motion of N task motions (rows of X, Xd, Xdd) along a path, each
    solved from the previous solution (the first from ``q_start``, a closed configuration
    at task point ``x_start``), in task-space steps of at most ``max_task_step``.

    Returns (Q (N x nv), V (N x na), A (N x na), type I (N), type II (N), ok (N)); a row
    whose Newton fails is not ok, and the next continues from the last good solution."""
    tree = (parent, kind, axis, place_R, place_p, coordinate, ancestors, body_link, body_R,
            body_p)
    n = X.shape[0]
    nv = q_start.shape[0]
    na = active.shape[0]
    Q = np.zeros((n, nv))
    V = np.zeros((n, na))
    A = np.zeros((n, na))
    t1 = np.zeros(n)
    t2 = np.zeros(n)
    ok = np.zeros(n, dtype=np.bool_)
    q = q_start.copy()
    x_prev = x_start.copy()
    V1 = np.eye(nv)
    V2 = np.eye(passive.shape[0])
    for k in range(n):
        dx = _wrap_phi(X[k] - x_prev, coords)
        steps = max(1, int(math.ceil(np.max(np.abs(dx)) / max_task_step)))
        trial = q.copy()
        good = True
        for s in range(1, steps + 1):
            target = x_prev + dx * (s / steps)
            trial, norm, good = inverse_kinematics(*tree, closures, task, R_TW, p_WT, coords,
                                                   trial, target, tol, max_iterations)
            if not good:
                break
        if not good:
            continue
        q = trial
        x_prev = X[k].copy()
        Q[k] = q
        V[k], A[k], t1[k], t2[k] = _joint_motion(tree, closures, task, R_TW, p_WT, coords,
                                                 active, passive, q, Xd[k], Xdd[k], V1, V2)
        ok[k] = True
    return Q, V, A, t1, t2, ok


# ---------------------------------------------------------------------------- the closed chain
class ChainState:
    """Where the closed chain was last (a closed configuration q, its Psi, and the type II
    measure's extreme eigenvectors), to continue from; each caller keeps its own (a
    dynamics workspace: one per system Context). The kernels update it in place; a zero
    Psi predicts nothing."""

    def __init__(self, q: np.ndarray, num_active: int, num_passive: int):
        self.q = np.array(q, dtype=float)
        self.psi = np.zeros((self.q.size, num_active))
        self.eigenvectors = np.eye(num_passive)


class CompiledChain:
    """A mechanism's closed chain evaluated by the kernel: the controller's model step.

    Args:
        plant: the open-chain plant (:class:`Tree` is read from it once).
        loop_closures: its ball constraints.
        kinematics: the mechanism's :class:`~drake_rbfn.mechanisms.kinematics.NumericKinematics`
            (active and passive indices, the reference configuration, the Newton tolerance
            and steps, the type II margin). Where the kernel's Newton fails it is asked
            instead: it continues from farther (and the kernel resumes from its solution)
            or raises its one-line error.

    Raises :class:`UnsupportedTreeError` for a plant the kernel does not model.
    """

    def __init__(self, plant: MultibodyPlant, loop_closures, kinematics):
        self.tree = tree = tree_of(plant)
        self._T = tree.arrays
        rows = []
        for c in loop_closures:
            link_a, p_a = tree.frame_of(c.body_A, c.p_AP)
            link_b, p_b = tree.frame_of(c.body_B, c.p_BQ)
            rows.append([link_a, *p_a, link_b, *p_b])
        self._closures = np.array(rows, dtype=float).reshape(-1, 8)
        self.kinematics = kinematics
        self.name = kinematics.name
        self.active = np.asarray(kinematics.active_q_index, dtype=np.int64)
        self.passive = np.asarray(kinematics.passive_q_index, dtype=np.int64)
        self.num_active = self.active.size
        self.num_bodies = len(tree.body_names)
        self._newton = (float(kinematics.tolerance_m), int(kinematics.max_iterations),
                        float(kinematics.max_active_step))
        self.min_type2 = float(kinematics.min_type2)
        self.min_type1 = float(kinematics.min_type1)
        self.max_task_step = float(kinematics.max_task_step)
        self.gravity = tree.gravity
        task = kinematics.task
        link, point = tree.frame_of(task.body, task.point_m)
        self._task = np.array([link, *point], dtype=float)
        R_WT = np.array(task.frame_rotation, dtype=float).reshape(3, 3)
        self._task_frame = (np.ascontiguousarray(R_WT.T), np.array(task.frame_origin_m,
                                                                   dtype=float))
        self._coords = np.array([TASK_INDEX[c] for c in kinematics.coordinates],
                                dtype=np.int64)
        self.default_state = self.new_state()

    def new_state(self) -> ChainState:
        """A state at the mechanism's reference configuration (its working mode)."""
        return ChainState(self.kinematics.reference_positions, self.num_active,
                          self.passive.size)

    def _run(self, q_a, state: ChainState, call):
        """``call()`` (a kernel's result, ending in status, |H|, measure); where Newton
        failed, the state restarts from the Drake path's solution (or its one-line error)
        and ``call`` runs again. Raises for a type II measure below the margin."""
        result = call()
        status, norm, measure = result[-3:]
        if status != 0:
            state.q[:] = self.kinematics.forward(q_a, guess=state.q, check=False)
            state.psi[:] = 0.0
            result = call()
            status, norm, measure = result[-3:]
            if status != 0:
                raise ValueError(f"{self.name}: q_a = {np.round(q_a, 6).tolist()} cannot be "
                                 f"assembled: Newton left |H| = {norm:.3g} m")
        if measure < self.min_type2:
            raise ValueError(
                f"{self.name}: q_a = {np.round(q_a, 6).tolist()} is too near a type II "
                f"singularity (measure {measure:.3g} < min_type2 {self.min_type2:g})"
            )
        return result

    def chain_terms(self, q_a, v_a, state: ChainState | None = None):
        """``(q_O, Psi, Psidot(v))`` at ``(q_a, v_a)`` (the interface of a closed form's
        ``chain_terms``); q_O and Psi are copies."""
        state = state or self.default_state
        q_a, v_a = _vector(q_a), _vector(v_a)

        def call():
            status, norm, measure, psid = chain_step(
                *self._T, self._closures, self.active, self.passive, q_a, v_a, state.q,
                state.psi, state.eigenvectors, *self._newton, True)
            return psid, status, norm, measure

        psid = self._run(q_a, state, call)[0]
        return state.q.copy(), state.psi.copy(), psid

    def configuration(self, q_a, state: ChainState | None = None):
        """``(q_O, Psi)`` of the closed chain at ``q_a`` (copies)."""
        state = state or self.default_state
        q_a = _vector(q_a)

        def call():
            status, norm, measure, _ = chain_step(
                *self._T, self._closures, self.active, self.passive, q_a, q_a, state.q,
                state.psi, state.eigenvectors, *self._newton, False)
            return status, norm, measure

        self._run(q_a, state, call)
        return state.q.copy(), state.psi.copy()

    def model_torque(self, q_a, v_a, vdot_r, v_r, pi, state: ChainState | None = None):
        """``Ma vdot_r + Ca(q, v) v_r + Ga`` (N m) with raw parameters ``pi`` (nb x 10)."""
        state = state or self.default_state
        args = (_vector(q_a), _vector(v_a), _vector(vdot_r), _vector(v_r), self.gravity, pi)

        def call():
            return chain_torque(*self._T, self._closures, self.active, self.passive, *args,
                                state.q, state.psi, state.eigenvectors, *self._newton)

        return self._run(args[0], state, call)[0]

    def raw_chain_regressor(self, q_a, v_a, v_r, vdot_r, state: ChainState | None = None):
        """``Psi^T Y_raw`` (na x 10 nb): ``Y pi = Ma vdot_r + Ca v_r + Ga`` for raw
        parameters ``pi`` (bodies in plant order)."""
        state = state or self.default_state
        args = (_vector(q_a), _vector(v_a), _vector(v_r), _vector(vdot_r), self.gravity,
                self.num_bodies)

        def call():
            return chain_regressor(*self._T, self._closures, self.active, self.passive,
                                   *args, state.q, state.psi, state.eigenvectors,
                                   *self._newton)

        return self._run(args[0], state, call)[0]

    def path_motion(self, X, Xd, Xdd, q_start, x_start):
        """``(q_O, v_a, vdot_a, type I, type II, ok)`` of N task motions along a path (rows
        of X, Xd, Xdd), each solved from the previous solution, the first from ``q_start``
        (a closed configuration at task point ``x_start``): :func:`path_motion`."""
        X, Xd, Xdd = (np.ascontiguousarray(np.asarray(a, dtype=float).reshape(len(X), -1))
                      for a in (X, Xd, Xdd))
        return path_motion(*self._T, self._closures, self._task, *self._task_frame,
                           self._coords, self.active, self.passive, _vector(q_start),
                           _vector(x_start), X, Xd, Xdd, self._newton[0], self._newton[1],
                           self.max_task_step)

    def slotine_li_regressor(self, q_a, v_a, v_r, vdot_r, R, columns, state: ChainState):
        """Slotine-Li's ``Y_a`` with the raw regressor mapped by ``R`` (10 nb x p) and the
        optional columns of ``columns`` (a :class:`~drake_rbfn.mechanisms.regressor.
        RegressorColumns`): :func:`slotine_li_regressor`."""
        args = (_vector(q_a), _vector(v_a), _vector(v_r), _vector(vdot_r), self.gravity,
                self.num_bodies, R, float(columns.friction_sign_width_rad_s),
                bool(columns.friction), bool(columns.bias))

        def call():
            return slotine_li_regressor(*self._T, self._closures, self.active, self.passive,
                                        *args, state.q, state.psi, state.eigenvectors,
                                        *self._newton)

        return self._run(args[0], state, call)[0]

    def mass_matrix(self, q_a, pi, state: ChainState | None = None):
        """Ma (na x na) with raw parameters ``pi``."""
        q, psi = self.configuration(q_a, state)
        return psi.T @ mass_matrix(*self._T, q, pi) @ psi


_NO_PSI = np.zeros((0, 0))


def _vector(x) -> np.ndarray:
    """A writable, contiguous float64 copy (Numba's dispatcher takes those fastest)."""
    return np.array(x, dtype=float)


def compiled_chain_or_none(plant, loop_closures, kinematics) -> CompiledChain | None:
    """The :class:`CompiledChain` of a mechanism, or None where the kernel does not model
    its tree (a joint of another type: the Drake path serves)."""
    try:
        return CompiledChain(plant, loop_closures, kinematics)
    except UnsupportedTreeError:
        return None
