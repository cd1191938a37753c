"""The tree of a Pinocchio model on CasADi SX: joints, placements, forward kinematics and the configuration manifold.

Read from the model itself: the tree (``model.parents``), joint types and axes
(``model.joints``), joint placements (``model.jointPlacements``), spatial inertias
(``model.inertias``), the tip frame and gravity. :func:`integrate` / :func:`tangent_map`:
the configuration manifold (continuous joints use ``q = (cos th, sin th)``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from .spatial import SE3, rodrigues

__all__ = ["Joint", "Kinematics", "joints_of", "kinematics_of", "joint_placement", "forward_kinematics", "integrate", "tangent_map"]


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
    placement. ``pis[i]`` belongs to joint ``i + 1``. ``armature`` (nv, or None: none) is
    the joints' rotor inertia, added to ``M``'s diagonal as Pinocchio does
    (:mod:`workbench.model.drive`).
    """

    joints: list
    pis: list
    gravity: object
    tip_joint: int
    tip_placement: SE3
    nq: int
    nv: int
    extra: dict = field(default_factory=dict)
    armature: object = None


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
        armature=ca.DM(np.asarray(model.armature, dtype=float)) if np.any(np.asarray(model.armature) != 0) else None,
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


# ---------------------------------------------------------------------------
# Articulated-body algorithm
# ---------------------------------------------------------------------------
# Spatial inertias (and articulated inertias) are kept as blocks
# ``[[A, B], [B^T, C]]`` (A, C symmetric 3 x 3, B 3 x 3) acting on ``[v; w]``;
# symmetric blocks are built from their upper triangles only, so the SX graph
# holds each entry once.
