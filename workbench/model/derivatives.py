"""Partial derivatives of inverse and forward dynamics on SX (on the tangent space for continuous joints):
by automatic differentiation of the SX graph and by the analytic recursion of Carpentier and Mansard."""
from __future__ import annotations

import casadi as ca

from .articulated import ArticulatedBodies, aba, minv, rot_sym, sym3
from .kinematics import forward_kinematics, tangent_map
from .rnea import crba, rnea
from .spatial import force_cross, motion_cross

__all__ = ["rnea_derivatives", "rnea_derivatives_ad", "rnea_derivatives_analytic", "aba_derivatives"]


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
    RI = rot_sym(R, Io)
    K = ca.mtimes(skew(Rh), skew(p))
    P2 = ca.mtimes(skew(p), skew(p))
    C = sym3(lambda i, j: RI[i, j] - K[i, j] - K[j, i] - m * P2[i, j])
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
    if kin.armature is not None:
        M = M + ca.diag(kin.armature)
    return dq, dv, M
