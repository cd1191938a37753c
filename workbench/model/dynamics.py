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
* :func:`aba` -- articulated body, forward dynamics ``qdd = M^{-1} (tau - h)`` in
  O(n), without a symbolic factorisation of ``M``; :func:`minv` -- ``M^{-1}(q)`` by
  the same recursion on unit torques;
* :func:`rnea_derivatives` / :func:`aba_derivatives` -- partial derivatives of
  inverse and forward dynamics, on the tangent space for continuous joints;
* :func:`frame_jacobian` -- ``J(q)`` at a frame, LOCAL_WORLD_ALIGNED (3.25);
* :func:`integrate` / :func:`tangent_map` -- the configuration manifold
  (continuous joints use ``q = (cos th, sin th)``), so that ``dM/dq_k`` in the
  Christoffel form (3.11) is a derivative along the tangent direction ``k``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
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
    "aba",
    "minv",
    "aba_solve",
    "rnea_derivatives",
    "aba_derivatives",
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


def crba(kin, q):
    """Composite rigid body algorithm: the joint-space inertia ``M(q)`` (3.3).

    .. math::

        \\mathcal{I}^c_{\\lambda(i)} \\mathrel{+}= {}^iX_{\\lambda(i)}^T \\mathcal{I}^c_i\\, {}^iX_{\\lambda(i)},\\qquad
        M_{ij} = S_i^T\\, {}^iX_j^*\\, \\mathcal{I}^c_j S_j .

    Built by :func:`workbench.model.composite.crba_local` (inertias as 10 numbers, the
    transforms as elementary steps, structural zeros of unit joint axes kept out of the graph).
    """
    from .composite import crba_local

    return crba_local(kin, q)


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


# ---------------------------------------------------------------------------
# Articulated-body algorithm
# ---------------------------------------------------------------------------
# Spatial inertias (and articulated inertias) are kept as blocks
# ``[[A, B], [B^T, C]]`` (A, C symmetric 3 x 3, B 3 x 3) acting on ``[v; w]``;
# symmetric blocks are built from their upper triangles only, so the SX graph
# holds each entry once.


def _sym3(f):
    """Symmetric 3 x 3 SX with entries ``f(i, j)`` computed for ``i <= j`` only."""
    e = {}
    for i in range(3):
        for j in range(i, 3):
            e[i, j] = f(i, j)
    return ca.vertcat(*[ca.horzcat(*[e[min(i, j), max(i, j)] for j in range(3)]) for i in range(3)])


def _rot_sym(R, A):
    """``R A R^T`` for a symmetric ``A`` (upper triangle computed)."""
    T = ca.mtimes(R, A)
    return _sym3(lambda i, j: ca.dot(T[i, :].T, R[j, :].T))


def _blocks(pi):
    """Blocks ``(A, B, C)`` of the spatial inertia of the 10 parameters ``pi``."""
    from .spatial import skew

    m = pi[0]
    A = ca.diag(ca.vertcat(m, m, m))
    B = -skew(pi[1:4])
    C = ca.vertcat(
        ca.horzcat(pi[4], pi[5], pi[7]),
        ca.horzcat(pi[5], pi[6], pi[8]),
        ca.horzcat(pi[7], pi[8], pi[9]),
    )
    return A, B, C


def _inertia_times(I, m):
    """``I m`` for blocks ``I = (A, B, C)`` and a motion ``m = [v; w]``."""
    A, B, C = I
    v, w = m[0:3], m[3:6]
    return ca.vertcat(ca.mtimes(A, v) + ca.mtimes(B, w), ca.mtimes(B.T, v) + ca.mtimes(C, w))


def _inertia_to_parent(X, I):
    """``X^T I X`` with ``X = actInv(liMi)``: a child inertia expressed in the parent frame.

    .. math::

        A' = R A R^T,\\; B' = R B R^T,\\; C' = R C R^T,\\qquad
        \\begin{bmatrix} A' & B' - A'[p]_\\times \\\\ \\cdot &
        C' + [p]_\\times B' + ([p]_\\times B')^T - [p]_\\times A' [p]_\\times \\end{bmatrix}
    """
    from .spatial import skew

    A, B, C = I
    R, p = X.R, X.p
    Ar = _rot_sym(R, A)
    Br = ca.mtimes([R, B, R.T])
    Cr = _rot_sym(R, C)
    P = skew(p)
    AP = ca.mtimes(Ar, P)
    PB = ca.mtimes(P, Br)
    PAP = ca.mtimes(P, AP)
    Bn = Br - AP
    Cn = _sym3(lambda i, j: Cr[i, j] + PB[i, j] + PB[j, i] - PAP[i, j])
    return Ar, Bn, Cn


def _add_inertia(I, J):
    return tuple(a + b for a, b in zip(I, J))


def _joint_u(j, I):
    """``U = I S`` of a 1-DoF joint (6-vector)."""
    A, B, C = I
    a = ca.DM(j.axis)
    if j.kind == "prismatic":
        return ca.vertcat(ca.mtimes(A, a), ca.mtimes(B.T, a))
    return ca.vertcat(ca.mtimes(B, a), ca.mtimes(C, a))


def _rank1_down(I, U, Dinv):
    """``I - U D^{-1} U^T`` in blocks."""
    A, B, C = I
    ul, ua = U[0:3] * Dinv, U[3:6]
    return (
        _sym3(lambda i, j: A[i, j] - ul[i] * U[j]),
        B - ca.mtimes(ul, ua.T),
        _sym3(lambda i, j: C[i, j] - ua[i] * Dinv * ua[j]),
    )


class ArticulatedBodies:
    """The configuration-dependent part of ABA: ``liMi``, ``U_i``, ``D_i^{-1}`` and the
    articulated inertias ``I^A_i`` (all symbolic in ``q``).

    .. math::

        U_i = I^A_i S_i,\\quad D_i = S_i^T U_i,\\quad
        I^A_{\\lambda(i)} \\mathrel{+}= {}^iX_{\\lambda(i)}^T
        \\left(I^A_i - U_i D_i^{-1} U_i^T\\right) {}^iX_{\\lambda(i)}

    Built once per ``q``; :func:`aba_solve` then applies ``M(q)^{-1}`` to any number
    of right-hand sides in O(n) each, and :func:`aba` adds the velocity and gravity
    terms.
    """

    def __init__(self, kin, q):
        n = len(kin.joints)
        self.kin = kin
        self.liMi, _ = forward_kinematics(kin, q)
        IA = [None] + [_blocks(kin.pis[k]) for k in range(n)]
        self.Ia = [None] * (n + 1)  # I^A_i - U D^-1 U^T (what the parent receives)
        self.IA = [None] * (n + 1)
        self.U = [None] * (n + 1)
        self.Dinv = [None] * (n + 1)
        for j in reversed(kin.joints):
            i = j.id
            self.IA[i] = IA[i]
            U = _joint_u(j, IA[i])
            D = ca.dot(j.S, U)
            Dinv = 1 / D
            self.U[i], self.Dinv[i] = U, Dinv
            Ia = _rank1_down(IA[i], U, Dinv)
            self.Ia[i] = Ia
            if j.parent > 0:
                IA[j.parent] = _add_inertia(IA[j.parent], _inertia_to_parent(self.liMi[i], Ia))


def aba_solve(ab, B):
    """``M(q)^{-1} B`` for an ``nv x m`` matrix ``B`` by the ABA recursions on zero
    velocity and no gravity (O(n) per column), reusing the factorisation ``ab``.

    .. math::

        u_i = b_i - S_i^T p_i,\\quad
        p_{\\lambda(i)} \\mathrel{+}= {}^{\\lambda(i)}X_i^* (p_i + U_i D_i^{-1} u_i);\\qquad
        \\ddot q_i = D_i^{-1} (u_i - U_i^T a_i'),\\quad a_i = a_i' + S_i \\ddot q_i,\\;
        a_i' = {}^iX_{\\lambda(i)} a_{\\lambda(i)}
    """
    kin = ab.kin
    n = len(kin.joints)
    m = B.shape[1]
    out = ca.SX.zeros(kin.nv, m)
    for c in range(m):
        col = B[:, c]
        out[:, c] = _aba_pass23(ab, [ca.DM.zeros(6)] * (n + 1), [None] * (n + 1), col, ca.DM.zeros(6))
    return out


def _aba_pass23(ab, pA, cbias, tau, a0):
    """Passes 2 and 3 of ABA given the bias forces ``pA`` (list by joint id, updated
    in place), the velocity-product accelerations ``cbias`` (or ``None``) and the base
    acceleration ``a0``."""
    kin = ab.kin
    n = len(kin.joints)
    u = [None] * (n + 1)
    pA = list(pA)
    for j in reversed(kin.joints):
        i = j.id
        u[i] = tau[j.idx_v] - ca.dot(j.S, pA[i])
        if j.parent > 0:
            pa = pA[i] + ab.U[i] * (ab.Dinv[i] * u[i])
            if cbias[i] is not None:
                pa = pa + _inertia_times(ab.Ia[i], cbias[i])
            pA[j.parent] = pA[j.parent] + ab.liMi[i].act_force(pa)
    acc = [None] * (n + 1)
    acc[0] = a0
    qdd = [None] * kin.nv
    for j in kin.joints:
        i = j.id
        ai = ab.liMi[i].act_inv_motion(acc[j.parent])
        if cbias[i] is not None:
            ai = ai + cbias[i]
        qdd[j.idx_v] = ab.Dinv[i] * (u[i] - ca.dot(ab.U[i], ai))
        acc[i] = ai + j.S * qdd[j.idx_v]
    return ca.vertcat(*qdd)


def aba(kin, q, v, tau, *, gravity=True, bodies=None):
    """Forward dynamics by the articulated-body algorithm: ``qdd = M^{-1} (tau - h)``.

    O(n): three passes over the tree, no factorisation of ``M``.

    .. math::

        v_i = {}^iX_{\\lambda(i)} v_{\\lambda(i)} + S_i \\dot q_i,\\quad
        c_i = v_i \\times S_i \\dot q_i,\\quad p^A_i = v_i \\times^* \\mathcal{I}_i v_i;\\\\
        u_i = \\tau_i - S_i^T p^A_i,\\quad
        p^A_{\\lambda(i)} \\mathrel{+}= {}^{\\lambda(i)}X_i^*\\left(p^A_i + I^a_i c_i
        + U_i D_i^{-1} u_i\\right);\\\\
        \\ddot q_i = D_i^{-1}\\left(u_i - U_i^T ({}^iX_{\\lambda(i)} a_{\\lambda(i)} + c_i)\\right),
        \\quad a_0 = -g,

    with ``U_i, D_i, I^a_i`` from :class:`ArticulatedBodies` (``bodies``, built here
    if not given).
    """
    ab = bodies if bodies is not None else ArticulatedBodies(kin, q)
    n = len(kin.joints)
    zero6 = ca.DM.zeros(6)
    vel = [zero6] * (n + 1)
    pA = [zero6] * (n + 1)
    cb = [None] * (n + 1)
    for j in kin.joints:
        i = j.id
        vJ = j.S * v[j.idx_v]
        vel[i] = ab.liMi[i].act_inv_motion(vel[j.parent]) + vJ
        cb[i] = motion_cross(vel[i], vJ)
        pA[i] = force_cross(vel[i], _inertia_times(_blocks(kin.pis[i - 1]), vel[i]))
    a0 = ca.vertcat(-kin.gravity, ca.DM.zeros(3)) if gravity else zero6
    return _aba_pass23(ab, pA, cb, tau, a0)


def minv(kin, q, *, bodies=None):
    """``M(q)^{-1}`` by ABA on unit torques (:func:`aba_solve` of the identity).

    .. math:: M^{-1} = \\left[\\mathrm{ABA}(q, 0, e_1)\\; \\cdots\\; \\mathrm{ABA}(q, 0, e_n)\\right]_{g = 0}
    """
    ab = bodies if bodies is not None else ArticulatedBodies(kin, q)
    Mi = aba_solve(ab, ca.DM.eye(kin.nv))
    # exactly symmetric: keep the upper triangle, mirror it
    n = kin.nv
    out = ca.SX.zeros(n, n)
    for c in range(n):
        for r in range(c + 1):
            out[r, c] = Mi[r, c]
            out[c, r] = Mi[r, c]
    return out


def _tangent(kin, q, Jq):
    """``Jq T(q)``: a Jacobian w.r.t. ``q`` mapped to the tangent space (nv columns)."""
    if all(j.kind != "continuous" for j in kin.joints):
        return Jq
    return ca.mtimes(Jq, tangent_map(kin, q))


def rnea_derivatives(kin, q, v, a):
    r"""Partial derivatives of inverse dynamics ``tau = RNEA(q, v, a)`` (3.1).

    Returns ``(dtau_dq, dtau_dv, dtau_da)``, each ``nv x nv``, by the analytic
    world-frame recursions of :func:`rnea_derivatives_analytic` (half the operations of
    AD of the SX RNEA graph, see :func:`rnea_derivatives_ad`); ``dtau_dq`` is taken along
    the tangent directions (Pinocchio's convention) and ``dtau_da = M(q)``.

    .. math::

        \frac{\partial \tau}{\partial q} = \frac{\partial\, \mathrm{RNEA}}{\partial q} T(q),\quad
        \frac{\partial \tau}{\partial \dot q},\quad
        \frac{\partial \tau}{\partial \ddot q} = M(q)
    """
    return rnea_derivatives_analytic(kin, q, v, a)


def rnea_derivatives_ad(kin, q, v, a):
    """``(dtau_dq, dtau_dv, dtau_da)`` by CasADi AD of the SX RNEA graph (the reference
    route: ``jacobian(RNEA, q) T(q)``, ``jacobian(RNEA, v)``, CRBA)."""
    tau = rnea(kin, q, v, a)
    dq = _tangent(kin, q, ca.jacobian(tau, q))
    dv = ca.jacobian(tau, v)
    return dq, dv, crba(kin, q)


def aba_derivatives(kin, q, v, tau):
    r"""Partial derivatives of forward dynamics ``qdd = ABA(q, v, tau)``.

    From the RNEA derivatives at ``(q, v, qdd)`` (Carpentier and Mansard, 2018):

    .. math::

        \frac{\partial \ddot q}{\partial q} = -M^{-1} \frac{\partial \tau}{\partial q}\Big|_{a = \ddot q},\quad
        \frac{\partial \ddot q}{\partial \dot q} = -M^{-1} \frac{\partial \tau}{\partial \dot q}\Big|_{a = \ddot q},\quad
        \frac{\partial \ddot q}{\partial \tau} = M^{-1}

    Returns ``(qdd, dqdd_dq, dqdd_dv, dqdd_dtau)``. ``M^{-1}`` comes from
    :func:`minv`, sharing the articulated inertias with ``qdd``; the RNEA derivatives
    are the analytic ones evaluated at the expression ``qdd`` (no differentiation
    through it).
    """
    ab = ArticulatedBodies(kin, q)
    qdd = aba(kin, q, v, tau, bodies=ab)
    Mi = minv(kin, q, bodies=ab)
    dq, dv, _ = rnea_derivatives_analytic(kin, q, v, qdd)
    return qdd, -ca.mtimes(Mi, dq), -ca.mtimes(Mi, dv), Mi


# ---------------------------------------------------------------------------
# Analytic RNEA derivatives (world frame)
# ---------------------------------------------------------------------------
def _rigid_inertia_to(X, pi):
    r"""Blocks ``(A, B, C)`` of the rigid-body inertia ``pi`` (10 parameters, frame ``b``)
    expressed in frame ``a`` with ``X = aMb = (R, p)``; ``A = m I_3`` stays diagonal.

    .. math::

        h' = R h + m p,\quad
        I_o' = R I_o R^T - \left([Rh]_\times [p]_\times + [p]_\times [Rh]_\times\right)
        - m [p]_\times^2
    """
    from .spatial import skew

    m = pi[0]
    R, p = X.R, X.p
    Rh = ca.mtimes(R, pi[1:4])
    hn = Rh + m * p
    Io = ca.vertcat(
        ca.horzcat(pi[4], pi[5], pi[7]),
        ca.horzcat(pi[5], pi[6], pi[8]),
        ca.horzcat(pi[7], pi[8], pi[9]),
    )
    RI = _rot_sym(R, Io)
    K = ca.mtimes(skew(Rh), skew(p))
    P2 = ca.mtimes(skew(p), skew(p))
    C = _sym3(lambda i, j: RI[i, j] - K[i, j] - K[j, i] - m * P2[i, j])
    return ca.diag(ca.vertcat(m, m, m)), -skew(hn), C


def _full6(I):
    A, B, C = I
    return ca.vertcat(ca.horzcat(A, B), ca.horzcat(B.T, C))


def _sym6(f):
    """Symmetric 6 x 6 SX with entries ``f(r, c)`` computed for ``r <= c`` only."""
    e = {(r, c): f(r, c) for r in range(6) for c in range(r, 6)}
    return ca.vertcat(*[ca.horzcat(*[e[min(r, c), max(r, c)] for c in range(6)]) for r in range(6)])


def _motion_cross_matrix(m):
    """6 x 6 matrix of ``x -> m x x`` (motions)."""
    from .spatial import skew

    V, W = skew(m[0:3]), skew(m[3:6])
    return ca.vertcat(ca.horzcat(W, V), ca.horzcat(ca.SX(3, 3), W))


def _force_cross_matrix(m):
    """6 x 6 matrix of ``f -> m x* f`` (forces), ``-(m x)^T``."""
    from .spatial import skew

    V, W = skew(m[0:3]), skew(m[3:6])
    return ca.vertcat(ca.horzcat(W, ca.SX(3, 3)), ca.horzcat(V, W))


def _cross_force_matrix(h):
    """6 x 6 matrix of ``x -> x x* h`` for a fixed force ``h`` (acting on motions ``x``)."""
    from .spatial import skew

    Hf, Hn = skew(h[0:3]), skew(h[3:6])
    return ca.vertcat(ca.horzcat(ca.SX(3, 3), -Hf), ca.horzcat(-Hf, -Hn))


def rnea_derivatives_analytic(kin, q, v, a):
    """``(dtau_dq, dtau_dv, dtau_da)`` of RNEA by the world-frame recursions of Carpentier
    and Mansard (2018), O(n^2) with small constants (no AD of the RNEA graph).

    With world-frame joint columns ``J_i = {}^oX_i S_i``, velocities and accelerations
    ``v_i = v_{\\lambda(i)} + J_i \\dot q_i``, ``a_i = a_{\\lambda(i)} + J_i \\ddot q_i + \\Psi_i \\dot q_i``
    (``a_0 = -g``), body inertias ``I_i``, ``h_i = I_i v_i``,
    ``f_i = I_i a_i + v_i \\times^* h_i`` and, per joint,

    .. math::

        \\Psi_j = v_{\\lambda(j)} \\times J_j,\\quad
        A_j = a_{\\lambda(j)} \\times J_j + v_{\\lambda(j)} \\times \\Psi_j,\\quad
        D_j = 2 \\Psi_j,\\quad
        B_i = (v_i \\times^*) I_i - I_i (v_i \\times) + (\\cdot \\times^* h_i),

    composite sums over subtrees ``I^c_k, B^c_k, F_k`` give, for ``j`` an ancestor of
    ``k`` or ``k`` itself,

    .. math::

        \\frac{\\partial \\tau_k}{\\partial q_j} = J_k^T (I^c_k A_j + B^c_k \\Psi_j),\\quad
        \\frac{\\partial \\tau_k}{\\partial \\dot q_j} = J_k^T (I^c_k D_j + B^c_k J_j),\\quad
        M_{kj} = J_k^T I^c_k J_j,

    and for ``k`` a strict ancestor of ``j``:
    ``d tau_k / d q_j = J_k^T (J_j x* F_j + I^c_j A_j + B^c_j Psi_j)``,
    ``d tau_k / d qd_j = J_k^T (I^c_j D_j + B^c_j J_j)``. Derivatives w.r.t. ``q`` are
    along the tangent directions (Pinocchio's convention for continuous joints).
    """
    n = len(kin.joints)
    _, oMi = forward_kinematics(kin, q)
    zero6 = ca.DM.zeros(6)
    vel = [zero6] * (n + 1)
    acc = [zero6] * (n + 1)
    acc[0] = ca.vertcat(-kin.gravity, ca.DM.zeros(3))
    J, Psi, Aq, Dv = [None] * (n + 1), [None] * (n + 1), [None] * (n + 1), [None] * (n + 1)
    Ic, Sc, Hc, F = [None] * (n + 1), [None] * (n + 1), [None] * (n + 1), [None] * (n + 1)
    for j in kin.joints:
        i, p = j.id, j.parent
        Ji = oMi[i].act_motion(j.S)
        J[i] = Ji
        Psi[i] = motion_cross(vel[p], Ji)
        Aq[i] = motion_cross(acc[p], Ji) + motion_cross(vel[p], Psi[i])
        Dv[i] = 2 * Psi[i]
        vel[i] = vel[p] + Ji * v[j.idx_v]
        acc[i] = acc[p] + Ji * a[j.idx_v] + Psi[i] * v[j.idx_v]
        I6 = _full6(_rigid_inertia_to(oMi[i], kin.pis[i - 1]))
        h = ca.mtimes(I6, vel[i])
        F[i] = ca.mtimes(I6, acc[i]) + force_cross(vel[i], h)
        Ic[i] = I6
        # B_i = (v x*) I - I (v x) + (. x* h) = -(T + T^T) + (. x* h), T = I (v x): the
        # symmetric part is summed over subtrees, the antisymmetric one through h.
        T = ca.mtimes(I6, _motion_cross_matrix(vel[i]))
        Sc[i] = _sym6(lambda r, c: T[r, c] + T[c, r])
        Hc[i] = h
    for j in reversed(kin.joints):
        i, p = j.id, j.parent
        if p > 0:
            Ic[p] = Ic[p] + Ic[i]
            Sc[p] = Sc[p] + Sc[i]
            Hc[p] = Hc[p] + Hc[i]
            F[p] = F[p] + F[i]

    def Bc(k, x):  # B^c_k x
        return -ca.mtimes(Sc[k], x) + force_cross(x, Hc[k])

    byid = {j.id: j for j in kin.joints}
    nv = kin.nv
    dq = ca.SX.zeros(nv, nv)
    dv = ca.SX.zeros(nv, nv)
    M = ca.SX.zeros(nv, nv)
    for jk in kin.joints:
        k = jk.id
        P = ca.mtimes(Ic[k], J[k])
        ScJ = ca.mtimes(Sc[k], J[k])
        JH = force_cross(J[k], Hc[k])
        Q = -ScJ - JH  # (B^c_k)^T J_k
        G = force_cross(J[k], F[k]) + ca.mtimes(Ic[k], Aq[k]) + Bc(k, Psi[k])
        H = 2 * ca.mtimes(Ic[k], Psi[k]) - ScJ + JH  # I^c_k D_k + B^c_k J_k
        r = jk.idx_v
        # j = k and the ancestors j of k
        jj = jk
        while True:
            c = jj.idx_v
            dq[r, c] = ca.dot(P, Aq[jj.id]) + ca.dot(Q, Psi[jj.id])
            dv[r, c] = ca.dot(P, Dv[jj.id]) + ca.dot(Q, J[jj.id])
            m = ca.dot(P, J[jj.id])
            M[r, c] = m
            M[c, r] = m
            if jj.id != k:  # row of the ancestor jj, column k
                dq[c, r] = ca.dot(J[jj.id], G)
                dv[c, r] = ca.dot(J[jj.id], H)
            if jj.parent == 0:
                break
            jj = byid[jj.parent]
    return dq, dv, M
