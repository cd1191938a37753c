"""Recursive Newton-Euler (3.1), the composite-rigid-body ``M(q)`` (3.3) and the frame Jacobian (3.25), on SX."""
from __future__ import annotations

import casadi as ca

from .kinematics import forward_kinematics
from .spatial import force_cross, motion_cross, spatial_inertia

__all__ = ["rnea", "crba", "frame_jacobian", "tip_position"]


def rnea(kin, q, v, a, *, gravity=True):
    """Recursive Newton-Euler: ``tau = M(q) a + C(q, v) v + g(q)`` (3.1), (3.20).

    .. math::

        v_i = {}^iX_{\\lambda(i)} v_{\\lambda(i)} + S_i \\dot q_i,\\quad
        a_i = {}^iX_{\\lambda(i)} a_{\\lambda(i)} + S_i \\ddot q_i + v_i \\times S_i \\dot q_i,\\\\
        f_i = \\mathcal{I}_i a_i + v_i \\times^* \\mathcal{I}_i v_i,\\quad
        \\tau_i = S_i^T f_i,\\quad f_{\\lambda(i)} \\mathrel{+}= {}^{\\lambda(i)}X_i^* f_i,

    with the base acceleration ``a_0 = -g`` (gravity as a fictitious acceleration), plus
    ``armature * a`` when the joints have an armature (Pinocchio's ``rnea``).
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
    out = ca.vertcat(*tau)
    return out + kin.armature * a if kin.armature is not None else out


def crba(kin, q):
    """Composite rigid body algorithm: the joint-space inertia ``M(q)`` (3.3).

    .. math::

        \\mathcal{I}^c_{\\lambda(i)} \\mathrel{+}= {}^iX_{\\lambda(i)}^T \\mathcal{I}^c_i\\, {}^iX_{\\lambda(i)},\\qquad
        M_{ij} = S_i^T\\, {}^iX_j^*\\, \\mathcal{I}^c_j S_j .

    Built by :func:`workbench.model.composite.crba_local` (inertias as 10 numbers, the
    transforms as elementary steps, structural zeros of unit joint axes kept out of the graph),
    plus ``diag(armature)`` when the joints have one (Pinocchio's ``crba``).
    """
    from .composite import crba_local

    M = crba_local(kin, q)
    return M + ca.diag(kin.armature) if kin.armature is not None else M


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
