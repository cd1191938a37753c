"""CasADi SX rigid-body dynamics built by walking a Pinocchio model.

The PyPI wheels of Pinocchio have no ``pinocchio.casadi``, so this module
re-implements, on SX, the algorithms Pinocchio runs on floats, reading the model
itself: the tree (``model.parents``), joint types and axes (``model.joints``),
joint placements (``model.jointPlacements``), spatial inertias
(``model.inertias``), the tip frame (``model.frames``) and gravity
(``model.gravity``). Pinocchio stays the one model truth; the tests prove every
expression equal to its numerics.

Algorithms (Featherstone, *Rigid Body Dynamics Algorithms*, in Pinocchio's
``[linear; angular]`` convention):

* :func:`rnea` -- recursive Newton-Euler, ``tau = M(q) a + h(q, v)`` (3.1);
* :func:`crba` -- composite rigid body, ``M(q)`` (3.3);
* :func:`frame_jacobian` -- ``J(q)`` at a frame, LOCAL_WORLD_ALIGNED (3.25);
* :func:`integrate` / :func:`tangent_map` -- the configuration manifold
  (continuous joints use ``q = (cos th, sin th)``), so that ``dM/dq_k`` in the
  Christoffel form (3.11) is a derivative along the tangent direction ``k``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .errors import WorkbenchError
from .spatial import SE3, force_cross, motion_cross, rodrigues, spatial_inertia

__all__ = [
    "Joint",
    "Kinematics",
    "joints_of",
    "kinematics_of",
    "joint_placement",
    "forward_kinematics",
    "rnea",
    "crba",
    "frame_jacobian",
    "integrate",
    "tangent_map",
]

#: Pinocchio joint short names this layer understands, by kind.
_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
_CONTINUOUS = {
    "JointModelRUBX",
    "JointModelRUBY",
    "JointModelRUBZ",
    "JointModelRevoluteUnboundedUnaligned",
}
_PRISMATIC = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}


@dataclass
class Joint:
    """One 1-DoF joint of the tree, read off the Pinocchio model."""

    id: int
    name: str
    kind: str  # "revolute", "continuous" or "prismatic"
    axis: np.ndarray
    parent: int
    idx_q: int
    idx_v: int
    nq: int
    placement: SE3  # jointPlacements[id]: parent joint frame <- this joint frame at q = 0

    @property
    def S(self):
        """Motion subspace (6 x 1) in the joint frame, ``[v; w]``."""
        if self.kind == "prismatic":
            return ca.DM(np.r_[self.axis, np.zeros(3)])
        return ca.DM(np.r_[np.zeros(3), self.axis])


@dataclass
class Kinematics:
    """Everything the algorithms read: joints, inertias, gravity, the tip frame.

    Entries may be numeric (``DM``) or symbolic (``SX``): placements, the
    10-vector of dynamic parameters of each body, the gravity vector and the tip
    placement. ``pis[i]`` belongs to joint ``i + 1``.
    """

    joints: list
    pis: list
    gravity: object
    tip_joint: int
    tip_placement: SE3
    nq: int
    nv: int
    extra: dict = field(default_factory=dict)


def joints_of(model):
    """Read the joints of ``model``; raise on joint types this layer cannot build."""
    import pinocchio as pin

    q0 = pin.neutral(model)
    joints = []
    for i in range(1, model.njoints):
        jm = model.joints[i]
        short = jm.shortname()
        name = model.names[i]
        if short in _REVOLUTE:
            kind = "revolute"
        elif short in _CONTINUOUS:
            kind = "continuous"
        elif short in _PRISMATIC:
            kind = "prismatic"
        elif "Mimic" in short:
            raise WorkbenchError(f"joint '{name}' is a mimic joint ({short}); mimic joints are not supported yet")
        elif "FreeFlyer" in short or "Planar" in short:
            raise WorkbenchError(f"joint '{name}' is a floating base ({short}); floating-base models are not supported yet")
        else:
            raise WorkbenchError(f"joint '{name}' has unsupported type {short}")
        jd = jm.createData()
        jm.calc(jd, q0)
        S = np.asarray(jd.S).ravel()
        axis = S[0:3] if kind == "prismatic" else S[3:6]
        joints.append(
            Joint(
                id=i,
                name=name,
                kind=kind,
                axis=np.array(axis, dtype=float),
                parent=int(model.parents[i]),
                idx_q=jm.idx_q,
                idx_v=jm.idx_v,
                nq=jm.nq,
                placement=SE3.from_pin(model.jointPlacements[i]),
            )
        )
    return joints


def kinematics_of(model, tip_frame_id):
    """Numeric :class:`Kinematics` of a Pinocchio model (the URDF's values)."""
    joints = joints_of(model)
    pis = [ca.DM(np.asarray(model.inertias[j.id].toDynamicParameters())) for j in joints]
    frame = model.frames[tip_frame_id]
    return Kinematics(
        joints=joints,
        pis=pis,
        gravity=ca.DM(np.asarray(model.gravity.linear)),
        tip_joint=int(frame.parentJoint),
        tip_placement=SE3.from_pin(frame.placement),
        nq=model.nq,
        nv=model.nv,
    )


def joint_placement(j, q):
    """``liMi(q)``: placement of joint frame ``j.id`` in its parent joint frame."""
    qj = q[j.idx_q : j.idx_q + j.nq]
    if j.kind == "revolute":
        X = SE3(rodrigues(j.axis, ca.cos(qj[0]), ca.sin(qj[0])), ca.DM.zeros(3))
    elif j.kind == "continuous":
        X = SE3(rodrigues(j.axis, qj[0], qj[1]), ca.DM.zeros(3))
    else:
        X = SE3(ca.DM.eye(3), ca.DM(j.axis) * qj[0])
    return j.placement * X


def forward_kinematics(kin, q):
    """``(liMi, oMi)`` lists indexed by joint id (index 0 is the universe)."""
    liMi = [None] * (len(kin.joints) + 1)
    oMi = [SE3(ca.DM.eye(3), ca.DM.zeros(3))] + [None] * len(kin.joints)
    for j in kin.joints:
        liMi[j.id] = joint_placement(j, q)
        oMi[j.id] = oMi[j.parent] * liMi[j.id]
    return liMi, oMi


def rnea(kin, q, v, a, *, gravity=True):
    """Recursive Newton-Euler: ``tau = M(q) a + C(q, v) v + g(q)`` (3.1), (3.20).

    .. math::

        v_i = {}^iX_{\\lambda(i)} v_{\\lambda(i)} + S_i \\dot q_i,\\quad
        a_i = {}^iX_{\\lambda(i)} a_{\\lambda(i)} + S_i \\ddot q_i + v_i \\times S_i \\dot q_i,\\\\
        f_i = \\mathcal{I}_i a_i + v_i \\times^* \\mathcal{I}_i v_i,\\quad
        \\tau_i = S_i^T f_i,\\quad f_{\\lambda(i)} \\mathrel{+}= {}^{\\lambda(i)}X_i^* f_i,

    with the base acceleration ``a_0 = -g`` (gravity as a fictitious acceleration).
    """
    n = len(kin.joints)
    liMi, _ = forward_kinematics(kin, q)
    zero6 = ca.DM.zeros(6)
    vel = [zero6] * (n + 1)
    acc = [zero6] * (n + 1)
    if gravity:
        acc[0] = ca.vertcat(-kin.gravity, ca.DM.zeros(3))
    f = [zero6] * (n + 1)
    for j in kin.joints:
        i, p = j.id, j.parent
        S = j.S
        vJ = S * v[j.idx_v]
        vel[i] = liMi[i].act_inv_motion(vel[p]) + vJ
        acc[i] = liMi[i].act_inv_motion(acc[p]) + S * a[j.idx_v] + motion_cross(vel[i], vJ)
        I6 = spatial_inertia(kin.pis[i - 1])
        f[i] = ca.mtimes(I6, acc[i]) + force_cross(vel[i], ca.mtimes(I6, vel[i]))
    tau = [None] * kin.nv
    for j in reversed(kin.joints):
        i, p = j.id, j.parent
        tau[j.idx_v] = ca.dot(j.S, f[i])
        if p > 0:
            f[p] = f[p] + liMi[i].act_force(f[i])
    return ca.vertcat(*tau)


def _act_inv_matrix(M):
    """6 x 6 matrix of ``actInv(M)`` on motions (parent -> child coordinates)."""
    Rt = M.R.T
    top = ca.horzcat(Rt, -ca.mtimes(Rt, _skew(M.p)))
    bot = ca.horzcat(ca.DM.zeros(3, 3), Rt)
    return ca.vertcat(top, bot)


def _skew(p):
    from .spatial import skew

    return skew(p)


def crba(kin, q):
    """Composite rigid body algorithm: the joint-space inertia ``M(q)`` (3.3).

    .. math::

        \\mathcal{I}^c_{\\lambda(i)} \\mathrel{+}= {}^iX_{\\lambda(i)}^T \\mathcal{I}^c_i\\, {}^iX_{\\lambda(i)},\\qquad
        M_{ij} = S_i^T\\, {}^iX_j^*\\, \\mathcal{I}^c_j S_j .
    """
    n = len(kin.joints)
    liMi, _ = forward_kinematics(kin, q)
    Ic = [None] + [spatial_inertia(kin.pis[k]) for k in range(n)]
    for j in reversed(kin.joints):
        if j.parent > 0:
            X = _act_inv_matrix(liMi[j.id])
            Ic[j.parent] = Ic[j.parent] + ca.mtimes([X.T, Ic[j.id], X])
    M = ca.SX.zeros(kin.nv, kin.nv)
    byid = {j.id: j for j in kin.joints}
    for j in kin.joints:
        F = ca.mtimes(Ic[j.id], j.S)
        M[j.idx_v, j.idx_v] = ca.dot(j.S, F)
        k = j
        while k.parent > 0:
            F = liMi[k.id].act_force(F)
            k = byid[k.parent]
            val = ca.dot(k.S, F)
            M[k.idx_v, j.idx_v] = val
            M[j.idx_v, k.idx_v] = val
    return M


def frame_jacobian(kin, q):
    """Jacobian (6 x nv) of the tip frame, LOCAL_WORLD_ALIGNED, linear rows first (3.25).

    Column ``k`` of a joint ``k`` supporting the tip is its motion subspace in
    world axes, with the linear part taken at the tip origin:

    .. math:: J_k = \\begin{bmatrix} v_k + \\omega_k \\times p_{tip} \\\\ \\omega_k \\end{bmatrix},
        \\quad [v_k; \\omega_k] = {}^oX_k S_k .
    """
    _, oMi = forward_kinematics(kin, q)
    J = ca.SX.zeros(6, kin.nv)
    if kin.tip_joint == 0:
        return J
    ptip = (oMi[kin.tip_joint] * kin.tip_placement).p
    byid = {j.id: j for j in kin.joints}
    k = byid[kin.tip_joint]
    while True:
        m = oMi[k.id].act_motion(k.S)
        w = m[3:6]
        J[0:3, k.idx_v] = m[0:3] + ca.cross(w, ptip)
        J[3:6, k.idx_v] = w
        if k.parent == 0:
            break
        k = byid[k.parent]
    return J


def tip_position(kin, q):
    """World position of the tip frame origin."""
    _, oMi = forward_kinematics(kin, q)
    if kin.tip_joint == 0:
        return kin.tip_placement.p
    return (oMi[kin.tip_joint] * kin.tip_placement).p


def integrate(kin, q, dv):
    """``q (+) dv`` on the configuration manifold (Pinocchio's ``integrate``)."""
    out = []
    for j in kin.joints:
        qj = q[j.idx_q : j.idx_q + j.nq]
        d = dv[j.idx_v]
        if j.kind == "continuous":
            c, s = qj[0], qj[1]
            out += [c * ca.cos(d) - s * ca.sin(d), s * ca.cos(d) + c * ca.sin(d)]
        else:
            out.append(qj[0] + d)
    return ca.vertcat(*out)


def tangent_map(kin, q):
    """``T(q) = d integrate(q, dv) / d dv`` at ``dv = 0`` (nq x nv).

    ``dM/dq_k`` in (3.11) is read as ``jacobian(M, q) T(q) e_k``: the derivative
    along the tangent direction ``k``; for revolute and prismatic joints ``T``
    is the identity block.
    """
    T = ca.SX.zeros(kin.nq, kin.nv)
    for j in kin.joints:
        if j.kind == "continuous":
            T[j.idx_q, j.idx_v] = -q[j.idx_q + 1]
            T[j.idx_q + 1, j.idx_v] = q[j.idx_q]
        else:
            T[j.idx_q, j.idx_v] = 1
    return T
