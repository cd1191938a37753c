"""The articulated-body algorithm on SX: forward dynamics ``qdd = M^{-1} (tau - h)`` in O(n)
without a symbolic factorisation of ``M``, and ``M^{-1}(q)`` by the same recursion on unit torques."""
from __future__ import annotations

import casadi as ca

from .kinematics import forward_kinematics
from .spatial import force_cross, motion_cross

__all__ = ["ArticulatedBodies", "aba", "aba_solve", "minv", "sym3", "rot_sym"]


def sym3(f):
    """Symmetric 3 x 3 SX with entries ``f(i, j)`` computed for ``i <= j`` only."""
    e = {}
    for i in range(3):
        for j in range(i, 3):
            e[i, j] = f(i, j)
    return ca.vertcat(*[ca.horzcat(*[e[min(i, j), max(i, j)] for j in range(3)]) for i in range(3)])


def rot_sym(R, A):
    """``R A R^T`` for a symmetric ``A`` (upper triangle computed)."""
    T = ca.mtimes(R, A)
    return sym3(lambda i, j: ca.dot(T[i, :].T, R[j, :].T))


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
    Ar = rot_sym(R, A)
    Br = ca.mtimes([R, B, R.T])
    Cr = rot_sym(R, C)
    P = skew(p)
    AP = ca.mtimes(Ar, P)
    PB = ca.mtimes(P, Br)
    PAP = ca.mtimes(P, AP)
    Bn = Br - AP
    Cn = sym3(lambda i, j: Cr[i, j] + PB[i, j] + PB[j, i] - PAP[i, j])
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
        sym3(lambda i, j: A[i, j] - ul[i] * U[j]),
        B - ca.mtimes(ul, ua.T),
        sym3(lambda i, j: C[i, j] - ua[i] * Dinv * ua[j]),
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
            if kin.armature is not None:  # Pinocchio's ABA: D_i = S_i^T U_i + armature_i
                D = D + kin.armature[j.idx_v]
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
