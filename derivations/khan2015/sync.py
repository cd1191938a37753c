"""Cooperative synchronization of p manipulators, Khan (2015) chapter 6, as CasADi Functions.

Every arm ``i = 1..p`` is the same robot (identical arms, as in section 6.8) with its own
state (layout :data:`ARM_STATE`)::

    q_i, qd_i            true plant (6.14)
    x1hat_i, x2hat_i     its time-varying high-gain observer (6.49)-(6.50)
    ahat_i, etahat_i     adaptive bounds (6.26), (6.27)
    Thetahat_i           parameter estimates (6.28)

and the stacked state is ``x = [arm_1; arm_2; ...; arm_p]``.

Equations implemented, as printed (``EQUATIONS.md``, chapter 6):

* (6.18)-(6.20) references with the coupling gains ``K_ij`` (Remark 6.3: ``Kcp = Kcv = Kca =
  K_ij``, diagonal, positive semi-definite; ``K_ii`` unused)::

      qr_i    = qd    - sum_{j != i} K_ij (q_i   - q_j)        (6.18)
      qrdot_i = qd'   - sum_{j != i} K_ij (qd_i  - qd_j)       (6.19)
      qrdd_i  = qd''  - sum_{j != i} K_ij (qdd_i - qdd_j)      (6.20)

  ``qd(t)`` is the common desired trajectory (``offset + amplitude sin(omega t + phase)``,
  the thesis's ``0.5 [sin t, cos t]``). The controller is fed by the observers' estimates
  (output feedback, as in chapter 5), so ``q_j, qd_j`` in (6.18)-(6.19) are ``x1hat_j,
  x2hat_j``;
* (6.21) ``S_i = epsdot_i + Lambda eps_i``, (6.22) ``Sr_i = qrdd_i + Lambda epsdot_i``,
  ``eps_i = qr_i - q_i`` (6.17);
* (6.23) ``tau_i = h0_i + M0_i Sr_i + (1/2 M0dot_i + 2 Kp_i) S_i + tau_a1_i + tau_a2_i
  - Kp_i epsdot_i - Kd_i eps_i`` with ``Kp_i = Lambda Kd_i``; the sub-controllers and
  adaptation laws (6.24)-(6.28) are (5.7)-(5.11) per arm. The implementation calls the
  chapter-5 controller :func:`khan2015.controller.robust_adaptive_controller` with ``K = 2 Kp``
  and adds ``- Kp epsdot - Kd eps``; the section 6.8 ``K = 2 I`` is read as ``Kd`` (choice);
* (6.49)-(6.50) one TVHGO per arm, **as printed in (6.50)**: the corrections sit inside the
  ``M0^{-1}`` bracket::

      x1hat_dot = x2hat + L1 (x1 - x1hat) + L2 (x2 - x2hat)                       (6.49)
      x2hat_dot = M0^{-1}(x1hat) [-h0(x1hat, x2hat) + tau + L3 (x1 - x1hat) + L4 (x2 - x2hat)]   (6.50)

  with ``L1 = 1 + lambda/2, L2 = 1 + lambda1(t), L3, L4 = 1 + lambda1(t)^4`` and
  ``lambda1(t) = lambda_max (1 - exp(-varsigma t))`` (6.54). ``observer_form="5.29"`` puts
  the corrections outside the bracket as in chapter 5 (for the audit's comparison).

The algebraic loop of (6.20)
----------------------------
(6.20) feeds accelerations into the reference, and (6.23) feeds the reference into the
torque, which sets the accelerations: the printed law is an algebraic loop. It is *not*
affine in the stacked accelerations: ``tau_a1`` (6.24) contains ``Sr^T Sr / (||Sr|| ...)``.
Writing ``a`` for the stacked accelerations, ``tau_i = F_i(Sr_i)``, ``Sr_i = sigma_i - (L a)_i``
with ``(L a)_i = sum_{j != i} K_ij (a_i - a_j)``, the loop is ``R(a) = 0`` with::

    R_i(a) = A_i a_i - F_i(sigma_i - (L a)_i) - c_i

and two honest resolutions (``loop=``):

``"exact"``
    ``a`` are the plants' true accelerations: ``A_i = M_i(q_i)`` (true inertia),
    ``c_i = J_i^T Fext - h_i(q_i, qd_i)`` (6.14). This is what (6.20) literally says; it is an
    oracle (the controller would need the true model and force).
``"estimated"``
    ``a`` are the observers' acceleration estimates ``x2hat_dot_i`` of (6.50): ``A_i =
    M0_i(x1hat_i)``, ``c_i = -h0_i(x1hat_i, x2hat_i) + L3 e1_i + L4 e2_i`` (implementable:
    only the controller's own model and signals).

Both are solved by Newton's method, unrolled ``newton`` times in the SX graph, from ``a =
0``. The Newton matrix is ``blockdiag(A_i) + blockdiag(T_i) L`` with ``T_i = dF_i/dSr_i``
(``M0_i`` plus a rank-one term from ``tau_a1``); :func:`solve_structured` solves it with
its structure: for a uniform all-to-all coupling (``K_ij = G`` for all ``i != j``, the
default) ``(L a)_i = G (p a_i - s)`` with ``s = sum_j a_j``, so the solve needs ``p``
``n x n`` solves plus one ``n x n`` capacitance solve (``O(p n^3)``); any other table is
solved densely (``O((pn)^3)``, documented). The loop residual ``||R(a)||_inf`` after the
iterations is an output (``loop_residual``), and :func:`loop_matrix` /
:func:`check_well_posed` check that the linearised loop is well posed (finite condition
number of the dense ``pn x pn`` matrix).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from workbench.loop.closed_loop import ParameterVector, true_model
from workbench.errors import WorkbenchError, check_vector

from . import controller as control
from . import observers

__all__ = [
    "LOOPS",
    "OBSERVER_FORMS",
    "ARM_STATE",
    "coupling_table",
    "is_uniform",
    "sync_reference",
    "arm_controller",
    "sync_controller",
    "tvhgo_ch6",
    "observer_affine",
    "solve_structured",
    "loop_matrix",
    "check_well_posed",
    "SyncLoop",
    "build_sync_loop",
    "controller_ch6_layout",
]

LOOPS = ("exact", "estimated")
OBSERVER_FORMS = ("6.50", "5.29")
ARM_STATE = ("q", "qd", "x1hat", "x2hat", "ahat", "etahat", "Thetahat")
FORCE_LAYOUT = [("amplitude", 3), ("phase", 3), ("omega", 1), ("t_on", 1)]


def controller_ch6_layout(n, ntheta):
    """Gains of (6.23)-(6.28): ``Kd`` (n, diagonal), ``Lambda`` (n), ``delta``, ``sigma``,
    ``gamma_a``, ``gamma_eta``, ``Gamma`` (ntheta, diagonal); ``Kp = Lambda Kd``."""
    return [("Kd", n), ("Lambda", n), ("delta", 1), ("sigma", 1), ("gamma_a", 1), ("gamma_eta", 1), ("Gamma", ntheta)]


# ---------------------------------------------------------------------------
# coupling
# ---------------------------------------------------------------------------
def coupling_table(p, n, spec=None):
    """The coupling gains ``K_ij`` of (6.18)-(6.20) as an array ``(p, p, n)`` (diagonals).

    Parameters
    ----------
    p, n : int
        Number of arms and of joints.
    spec : None, float, dict or array_like
        ``None``: all-to-all with gain 0.5 (the workbench's default; the thesis gives no
        value). A number ``g`` or a dict ``{"kind": "all-to-all", "gain": g}``: ``K_ij = g I``
        (``g`` may be a list of n per-joint gains); ``"total": c`` instead of ``"gain"`` sets every
        arm's total coupling ``sum_j K_ij = c I`` (``K_ij = c/(p - 1)`` all-to-all, ``c/2`` ring).
        ``{"kind": "ring", "gain": g}``: arm
        ``i`` coupled to ``i +- 1 (mod p)``. ``{"kind": "table", "table": T}`` or an array:
        ``T`` of shape ``(p, p)`` (scalar gains) or ``(p, p, n)``. ``K_ii`` is set to 0 (unused).

    Raises
    ------
    WorkbenchError
        Bad shape, non-finite or negative gains (Remark 6.3: positive semi-definite).
    """
    if p < 1 or n < 1:
        raise WorkbenchError(f"coupling needs p >= 1 arms and n >= 1 joints, got p={p}, n={n}")
    if spec is None:
        spec = {"kind": "all-to-all", "gain": 0.5}
    if isinstance(spec, (int, float, list, tuple, np.ndarray)) and np.ndim(spec) <= 1:
        spec = {"kind": "all-to-all", "gain": spec}
    elif not isinstance(spec, dict):
        spec = {"kind": "table", "table": spec}
    kind = spec.get("kind", "all-to-all")
    unknown = set(spec) - {"kind", "gain", "table", "total"}
    if unknown:
        raise WorkbenchError(f"coupling: unknown key(s) {', '.join(sorted(unknown))}")

    if "total" in spec and "gain" in spec:
        raise WorkbenchError("coupling: give 'gain' (per pair) or 'total' (per arm), not both")

    def gain():
        if "total" in spec:  # every arm's total coupling sum_j K_ij = total: K_ij = total / (number of neighbours)
            nb = (p - 1) if kind == "all-to-all" else min(2, p - 1)
            tot = np.atleast_1d(np.asarray(spec["total"], dtype=float))
            g = tot / max(nb, 1)
        else:
            g = np.atleast_1d(np.asarray(spec.get("gain", 0.5), dtype=float))
        if g.size == 1:
            g = np.full(n, float(g[0]))
        return check_vector("coupling gain", g, n)

    if kind == "all-to-all":
        K = np.broadcast_to(gain(), (p, p, n)).copy()
    elif kind == "ring":
        g = gain()
        K = np.zeros((p, p, n))
        for i in range(p):
            for j in ((i + 1) % p, (i - 1) % p):
                if j != i:
                    K[i, j] = g
    elif kind == "table":
        try:
            T = np.asarray(spec.get("table"), dtype=float)
        except (TypeError, ValueError):
            raise WorkbenchError("coupling table must be numeric") from None
        if T.shape == (p, p):
            T = np.repeat(T[:, :, None], n, axis=2)
        if T.shape != (p, p, n):
            raise WorkbenchError(f"coupling table must have shape ({p}, {p}) or ({p}, {p}, {n}), got {T.shape}")
        K = T.copy()
    else:
        raise WorkbenchError(f"unknown coupling kind {kind!r}; known: all-to-all, ring, table")
    if not np.all(np.isfinite(K)):
        raise WorkbenchError("coupling gains must be finite")
    for i in range(p):
        K[i, i] = 0.0
    if np.any(K < 0):
        raise WorkbenchError("coupling gains K_ij must be >= 0 (Remark 6.3: positive semi-definite diagonal)")
    return K


def is_uniform(K):
    """``(True, G)`` if every off-diagonal ``K_ij`` equals one diagonal ``G`` (all-to-all), else ``(False, None)``."""
    p = K.shape[0]
    if p == 1:
        return True, np.zeros(K.shape[2])
    G = K[0, 1] if p > 1 else K[0, 0]
    off = ~np.eye(p, dtype=bool)
    return (bool(np.all(K[off] == G)), G.copy()) if np.all(K[off] == G) else (False, None)


def _laplacian_apply(K, X):
    """``(L X)_i = sum_{j != i} K_ij (X_i - X_j) = d_i X_i - w_i`` for a list ``X`` of p n-vectors
    (SX or numpy), with the degrees ``d_i = sum_{j != i} K_ij`` and :func:`_weighted_sums` ``w``."""
    p = len(X)
    w = _weighted_sums(K, X)
    deg = [sum(K[i, j] for j in range(p) if j != i) for i in range(p)]
    return [_scaled(deg[i], X[i]) - w[i] for i in range(p)]


def _scaled(k, x):
    """``diag(k) x`` for an SX or numpy vector ``x``."""
    return k * x if isinstance(x, np.ndarray) else ca.DM(k) * x


def sync_reference(K, qd, qdd_d, qddd_d, q, v, a=None):
    """The references (6.18)-(6.20) of every arm.

    Parameters
    ----------
    K : numpy.ndarray (p, p, n)
        Coupling gains (:func:`coupling_table`).
    qd, qdd_d, qddd_d :
        Desired position, velocity and acceleration (n-vectors).
    q, v : list of p n-vectors
        Positions and velocities of the arms (estimates in the closed loop).
    a : list of p n-vectors, optional
        Accelerations for (6.20); ``None`` returns ``qrdd = None``.

    Returns
    -------
    qr, qrd, qrdd : lists of p n-vectors
    """
    Lq, Lv = _laplacian_apply(K, q), _laplacian_apply(K, v)
    qr = [qd - Lq[i] for i in range(len(q))]  # (6.18)
    qrd = [qdd_d - Lv[i] for i in range(len(q))]  # (6.19)
    if a is None:
        return qr, qrd, None
    La = _laplacian_apply(K, a)
    qrdd = [qddd_d - La[i] for i in range(len(q))]  # (6.20)
    return qr, qrd, qrdd


# ---------------------------------------------------------------------------
# controller (6.23)-(6.28)
# ---------------------------------------------------------------------------
def arm_controller(robot):
    """The controller (6.23)-(6.28) of one arm, given its references.

    Returns
    -------
    casadi.Function
        ``"sync_arm_controller"`` with inputs ``t, q, qd, qr, qrd, qrdd, ahat, etahat,
        Thetahat, p`` (``p``: :func:`controller_ch6_layout`) and outputs ``tau, dtau_dqrdd``
        (``n x n``, the loop's ``T_i``), ``ahat_dot, etahat_dot, Thetahat_dot``. ``q, qd``
        are what the controller sees (the observer's estimates in the closed loop).
    """
    n, nth = robot.nv, control.theta_size(robot)
    lay = controller_ch6_layout(n, nth)
    npar = sum(s for _, s in lay)
    ctrl5 = control.robust_adaptive_controller(robot)
    t = ca.SX.sym("t")
    q, qd, qr, qrd, qrdd = (ca.SX.sym(s, n) for s in ("q", "qd", "qr", "qrd", "qrdd"))
    ahat, etahat, Th = ca.SX.sym("ahat"), ca.SX.sym("etahat"), ca.SX.sym("Thetahat", nth)
    p = ca.SX.sym("p", npar)
    g = control.split_gains(p, lay)
    Kd, Lam = g["Kd"], g["Lambda"]
    Kp = Lam * Kd  # Kp = Lambda Kd (diagonal)
    p5 = ca.vertcat(2 * Kp, Lam, g["delta"], g["sigma"], g["gamma_a"], g["gamma_eta"], g["Gamma"])
    tau5, ad, ed, Td = ctrl5(t, q, qd, qr, qrd, qrdd, ahat, etahat, Th, p5)
    eps, epsd = qr - q, qrd - qd  # (6.17)
    tau = tau5 - Kp * epsd - Kd * eps  # (6.23): (5.6) with K = 2 Kp, minus Kp epsdot + Kd eps
    T = ca.jacobian(tau, qrdd)
    return ca.Function(
        "sync_arm_controller",
        [t, q, qd, qr, qrd, qrdd, ahat, etahat, Th, p],
        [tau, T, ad, ed, Td],
        ["t", "q", "qd", "qr", "qrd", "qrdd", "ahat", "etahat", "Thetahat", "p"],
        ["tau", "dtau_dqrdd", "ahat_dot", "etahat_dot", "Thetahat_dot"],
    )


def sync_controller(robot, p, coupling=None):
    """The p-arm controller (6.18)-(6.28) with the accelerations of (6.20) as an input.

    Returns
    -------
    casadi.Function
        ``"sync_controller"`` with inputs ``t, q, qd, qdd`` (n x p: column i is arm i; what
        the controller sees), ``qd_des, qd_des_dot, qd_des_ddot`` (n), ``ahat, etahat`` (1 x p),
        ``Thetahat`` (ntheta x p), ``p`` (:func:`controller_ch6_layout`) and outputs ``tau``
        (n x p), ``qr, qrd, qrdd, S`` (n x p), ``ahat_dot, etahat_dot`` (1 x p),
        ``Thetahat_dot`` (ntheta x p).
    """
    n, nth = robot.nv, control.theta_size(robot)
    K = coupling_table(p, n, coupling)
    lay = controller_ch6_layout(n, nth)
    npar = sum(s for _, s in lay)
    ctrl = arm_controller(robot)
    t = ca.SX.sym("t")
    Q, V, A = ca.SX.sym("q", n, p), ca.SX.sym("qd", n, p), ca.SX.sym("qdd", n, p)
    d0, d1, d2 = ca.SX.sym("qd_des", n), ca.SX.sym("qd_des_dot", n), ca.SX.sym("qd_des_ddot", n)
    ah, eh, Th = ca.SX.sym("ahat", 1, p), ca.SX.sym("etahat", 1, p), ca.SX.sym("Thetahat", nth, p)
    par = ca.SX.sym("p", npar)
    qs, vs, as_ = [Q[:, i] for i in range(p)], [V[:, i] for i in range(p)], [A[:, i] for i in range(p)]
    qr, qrd, qrdd = sync_reference(K, d0, d1, d2, qs, vs, as_)
    Lam = control.split_gains(par, lay)["Lambda"]
    outs = {k: [] for k in ("tau", "S", "ad", "ed", "Td")}
    for i in range(p):
        tau, _T, ad, ed, Td = ctrl(t, qs[i], vs[i], qr[i], qrd[i], qrdd[i], ah[i], eh[i], Th[:, i], par)
        outs["tau"].append(tau)
        outs["S"].append((qrd[i] - vs[i]) + Lam * (qr[i] - qs[i]))  # (6.21)
        outs["ad"].append(ad)
        outs["ed"].append(ed)
        outs["Td"].append(Td)
    return ca.Function(
        "sync_controller",
        [t, Q, V, A, d0, d1, d2, ah, eh, Th, par],
        [ca.horzcat(*outs["tau"]), ca.horzcat(*qr), ca.horzcat(*qrd), ca.horzcat(*qrdd), ca.horzcat(*outs["S"]),
         ca.horzcat(*outs["ad"]), ca.horzcat(*outs["ed"]), ca.horzcat(*outs["Td"])],
        ["t", "q", "qd", "qdd", "qd_des", "qd_des_dot", "qd_des_ddot", "ahat", "etahat", "Thetahat", "p"],
        ["tau", "qr", "qrd", "qrdd", "S", "ahat_dot", "etahat_dot", "Thetahat_dot"],
    )


# ---------------------------------------------------------------------------
# observer (6.49)-(6.50)
# ---------------------------------------------------------------------------
def _gains_tv(t, po):
    lam, lam_max, vs, L3 = po[0], po[1], po[2], po[3]
    l1 = observers.lambda1(t, lam_max, vs)  # (6.54)
    return 1 + lam / 2, 1 + l1, L3, 1 + l1**4


def observer_affine(robot, t, x1hat, x2hat, y, x2, po, form="6.50"):
    """``(A, c, x1hat_dot)`` with ``A x2hat_dot = tau + c`` for the TVHGO of (6.49)-(6.50).

    ``form="6.50"``: ``A = M0(x1hat)``, ``c = -h0(x1hat, x2hat) + L3 e1 + L4 e2`` (as printed).
    ``form="5.29"``: ``A = M0(x1hat)``, ``c = -h0 + M0(x1hat) (L3 e1 + L4 e2)`` (chapter 5).
    """
    if form not in OBSERVER_FORMS:
        raise WorkbenchError(f"unknown observer form {form!r}; known: {', '.join(OBSERVER_FORMS)}")
    sym = robot.symbolic()
    L1, L2, L3, L4 = _gains_tv(t, po)
    e1, e2 = y - x1hat, x2 - x2hat
    x1hat_dot = x2hat + L1 * e1 + L2 * e2  # (6.49)
    A = sym.M(x1hat)
    corr = L3 * e1 + L4 * e2
    c = -sym.h(x1hat, x2hat) + (corr if form == "6.50" else ca.mtimes(A, corr))  # (6.50) / (5.29)
    return A, c, x1hat_dot


def tvhgo_ch6(robot, form="6.50"):
    """The time-varying high-gain observer (6.49)-(6.50) of one arm.

    Returns
    -------
    casadi.Function
        ``"observer_tvhgo_ch6"``, inputs ``t, x1hat, x2hat, y, x2, tau, p`` (``p = [lambda,
        lambda_max, varsigma, L3]``), outputs ``x1hat_dot, x2hat_dot``.
    """
    n = robot.nv
    t = ca.SX.sym("t")
    x1hat, x2hat, y, x2, tau = (ca.SX.sym(s, n) for s in ("x1hat", "x2hat", "y", "x2", "tau"))
    po = ca.SX.sym("p", 4)
    A, c, x1d = observer_affine(robot, t, x1hat, x2hat, y, x2, po, form)
    x2d = ca.solve(A, tau + c)  # (6.50)
    return ca.Function("observer_tvhgo_ch6", [t, x1hat, x2hat, y, x2, tau, po], [x1d, x2d],
                       ["t", "x1hat", "x2hat", "y", "x2", "tau", "p"], ["x1hat_dot", "x2hat_dot"])


# ---------------------------------------------------------------------------
# the loop
# ---------------------------------------------------------------------------
def solve_structured(A, T, r, K):
    """Solve ``(blockdiag(A_i) + blockdiag(T_i) L) x = r`` with the structure of ``L``.

    Parameters
    ----------
    A, T : lists of p (n x n) SX/DM matrices
    r : list of p n-vectors
    K : numpy.ndarray (p, p, n)
        Coupling gains; ``(L x)_i = sum_{j != i} K_ij (x_i - x_j)``.

    Returns
    -------
    list of p n-vectors

    Notes
    -----
    Uniform all-to-all ``K_ij = G``: ``B_i = A_i + p T_i G``, ``x_i = B_i^{-1} (r_i + T_i G s)``,
    ``(I - sum_i B_i^{-1} T_i G) s = sum_i B_i^{-1} r_i`` -- ``p`` solves of size ``n`` and
    one capacitance solve (``O(p n^3)``). Otherwise the dense ``pn x pn`` matrix is
    assembled and solved (``O((pn)^3)``).
    """
    p = len(r)
    n = r[0].shape[0]
    uni, G = is_uniform(K)
    if uni:
        Gd = ca.diag(ca.DM(G))
        if p == 1:
            return [ca.solve(A[0], r[0])]
        ys, Cs = [], []
        Csum = ca.SX.zeros(n, n)
        ysum = ca.SX.zeros(n, 1)
        for i in range(p):
            Bi = A[i] + p * ca.mtimes(T[i], Gd)
            sol = ca.solve(Bi, ca.horzcat(r[i], T[i]))
            ys.append(sol[:, 0])
            Cs.append(sol[:, 1:])
            ysum = ysum + sol[:, 0]
            Csum = Csum + sol[:, 1:]
        s = ca.solve(ca.DM.eye(n) - ca.mtimes(Csum, Gd), ysum)
        Gs = ca.mtimes(Gd, s)
        return [ys[i] + ca.mtimes(Cs[i], Gs) for i in range(p)]
    big = loop_matrix(A, T, K)
    x = ca.solve(big, ca.vertcat(*r))
    return [x[i * n : (i + 1) * n] for i in range(p)]


def loop_matrix(A, T, K):
    """The dense ``pn x pn`` loop matrix ``blockdiag(A_i) + blockdiag(T_i) L`` (SX or numpy)."""
    p, n = K.shape[0], K.shape[2]
    numeric = isinstance(A[0], np.ndarray)
    Lbig = np.zeros((p * n, p * n))
    for i in range(p):
        for j in range(p):
            if i != j:
                Lbig[i * n : (i + 1) * n, i * n : (i + 1) * n] += np.diag(K[i, j])
                Lbig[i * n : (i + 1) * n, j * n : (j + 1) * n] -= np.diag(K[i, j])
    if numeric:
        from scipy.linalg import block_diag

        return block_diag(*A) + block_diag(*T) @ Lbig
    return ca.diagcat(*A) + ca.mtimes(ca.diagcat(*T), ca.DM(Lbig))


def check_well_posed(A, T, K, *, max_cond=1e12):
    """Check that the linearised loop is well posed; return its condition number.

    Parameters
    ----------
    A, T : lists of p numpy (n x n) arrays
        Values of the loop blocks (e.g. from ``SyncLoop.loop_blocks``).
    K : numpy.ndarray (p, p, n)

    Raises
    ------
    WorkbenchError
        If the matrix is singular or its 2-norm condition number exceeds ``max_cond``.
    """
    Mbig = loop_matrix([np.asarray(a, float) for a in A], [np.asarray(b, float) for b in T], K)
    if not np.all(np.isfinite(Mbig)):
        raise WorkbenchError("algebraic loop of (6.20) is not well posed: loop matrix not finite")
    sv = np.linalg.svd(Mbig, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    if not cond <= max_cond:
        raise WorkbenchError(
            f"algebraic loop of (6.20) is not well posed: loop matrix condition number {cond:.3g} "
            f"(smallest singular value {sv[-1]:.3g}) exceeds {max_cond:.3g}"
        )
    return cond


# ---------------------------------------------------------------------------
# closed loop
# ---------------------------------------------------------------------------
@dataclass
class SyncLoop(ParameterVector):
    """The p-arm closed loop (module docstring).

    Attributes
    ----------
    rhs, jac : casadi.Function
        ``"sync_rhs"(t, x, p) -> xdot`` and ``"sync_jac"(t, x, p) -> J``.
    outputs : casadi.Function
        ``"sync_outputs"(t, x, p) -> tau, fext, qr, qrd, qrdd, qdd, xhat_ddot, S,
        loop_residual, loop_blocks`` (``n x p`` matrices, ``loop_residual`` scalar,
        ``loop_blocks`` the values ``[A_1..A_p, T_1..T_p]`` as ``n x 2pn``).
    """

    robot: object
    p: int
    loop: str
    observer_form: str
    K: np.ndarray
    newton: int
    rhs: object
    jac: object
    outputs: object
    arm_layout: list
    param_layout: list
    p0: np.ndarray
    n: int
    ntheta: int
    blocks: dict = field(default_factory=dict)
    jacobian: str = "exact"
    residual: object = None
    loop_solution: object = None

    def theta_true(self, p=None):
        """The true ``Theta`` of (5.3): kg offsets ``m_i0 theta_i`` (thesis arms) or body scalings."""
        th = ParameterVector.theta_true(self, p)
        if control.uses_thesis_masses(self.robot):
            from workbench.model.point_masses import point_mass_values

            v = point_mass_values(self.robot)
            return np.array([v["m1"], v["m2"]]) * th
        return th

    @property
    def nx_arm(self):
        return sum(s for _, s in self.arm_layout)

    @property
    def nx(self):
        return self.p * self.nx_arm

    def split_state(self, x):
        """``{name: array (..., p, size)}`` of a state vector or rows of states."""
        x = np.asarray(x, dtype=float)
        X = x.reshape(x.shape[:-1] + (self.p, self.nx_arm))
        out, k = {}, 0
        for name, s in self.arm_layout:
            out[name] = X[..., k : k + s]
            k += s
        return out

    def initial_state(self, q, qd, *, x1hat=None, x2hat=None, ahat=0.02, etahat=0.0, Thetahat=None):
        """Stacked state from per-arm arrays ``q, qd`` of shape ``(p, n)``."""
        p, n, nth = self.p, self.n, self.ntheta
        q = np.asarray(q, dtype=float).reshape(p, n)
        qd = np.asarray(qd, dtype=float).reshape(p, n)
        x1 = q if x1hat is None else np.asarray(x1hat, dtype=float).reshape(p, n)
        x2 = qd if x2hat is None else np.asarray(x2hat, dtype=float).reshape(p, n)
        th = np.full(nth, 0.01) if Thetahat is None else check_vector("initial Thetahat", Thetahat, nth)
        rows = [np.concatenate([q[i], qd[i], x1[i], x2[i], [float(ahat)], [float(etahat)], th]) for i in range(p)]
        return np.concatenate(rows)


def _defaults(robot):
    n, nth = robot.nv, control.theta_size(robot)
    lam = [5.0, 8.0] if n == 2 else [5.0] * n
    ph = [0.0, np.pi / 2] if n == 2 else [0.0] * n
    return {
        "controller": {"Kd": [2.0] * n, "Lambda": lam, "delta": [0.2], "sigma": [0.1], "gamma_a": [0.03],
                       "gamma_eta": [0.03], "Gamma": [0.5] * nth},
        "observer": {"lambda": [100.0], "lambda_max": [100.0], "varsigma": [1.0], "L3": [500.0]},
        "force": {"amplitude": [0.0] * 3, "phase": [0.0] * 3, "omega": [1.0], "t_on": [0.0]},
        "reference": {"amplitude": [0.5] * n, "omega": [1.0] * n, "phase": ph, "offset": [0.0] * n},
        "plant": {"theta": [0.2] * nth},
    }


def _weighted_sums(K, X):
    """``w_i = sum_{j != i} K_ij X_j`` for a list ``X`` of p n-vectors, SX or numpy (uniform: ``G (s - X_i)``)."""
    p = len(X)
    uni, G = is_uniform(K)
    if uni:
        s = X[0]
        for j in range(1, p):
            s = s + X[j]
        return [_scaled(G, s - X[i]) for i in range(p)]
    out = []
    for i in range(p):
        acc = 0 * X[i]
        for j in range(p):
            if j != i and np.any(K[i, j]):
                acc = acc + _scaled(K[i, j], X[j])
        out.append(acc)
    return out


def _arm_eval(robot, loop, observer_form, blocks, arm_layout):
    """One arm's closed loop given the coupling aggregates (an SX Function, inlined per arm).

    Inputs ``t, xi, p, d, w1, w2, a, wa``: the arm's state, the parameters, its coupling
    degree ``d_i = sum_j K_ij``, ``w1_i = sum_j K_ij x1hat_j``, ``w2_i = sum_j K_ij x2hat_j``,
    the loop unknown ``a_i`` and ``wa_i = sum_j K_ij a_j`` (so ``(L a)_i = d_i a_i - wa_i``).
    Outputs: ``xdot`` (torque (6.23) evaluated at ``a``), the loop residual ``R = A a - tau -
    c``, the blocks ``A, T`` and the signals ``tau, qr, qrd, qrdd, qdd, x2hat_dot, S, fext``.
    """
    n, nth = robot.nv, control.theta_size(robot)
    param_layout = [(f"{b}.{nm}", s) for b, lay in blocks.items() for nm, s in lay]
    npar = sum(s for _, s in param_layout)
    nxa = sum(s for _, s in arm_layout)
    t, xi, par = ca.SX.sym("t"), ca.SX.sym("xi", nxa), ca.SX.sym("p", npar)
    d, w1, w2, a, wa = (ca.SX.sym(s, n) for s in ("d", "w1", "w2", "a", "wa"))
    ps, k = {}, 0
    for nm, s in param_layout:
        ps[nm] = par[k : k + s]
        k += s
    xs, k = {}, 0
    for nm, s in arm_layout:
        xs[nm] = xi[k : k + s]
        k += s
    A_, w, ph, off = (ps[f"reference.{k}"] for k in ("amplitude", "omega", "phase", "offset"))
    arg = w * t + ph
    d0, d1, d2 = off + A_ * ca.sin(arg), A_ * w * ca.cos(arg), -A_ * w**2 * ca.sin(arg)
    Fa, Fph, Fw, Fon = (ps[f"force.{k}"] for k in ("amplitude", "phase", "omega", "t_on"))
    fext = ca.if_else(t >= Fon, Fa * ca.sin(Fw * (t - Fon) + Fph), ca.DM.zeros(3))
    pc = ca.vertcat(*[ps[f"controller.{nm}"] for nm, _ in blocks["controller"]])
    po = ca.vertcat(*[ps[f"observer.{nm}"] for nm, _ in blocks["observer"]])
    q, qd, x1, x2 = xs["q"], xs["qd"], xs["x1hat"], xs["x2hat"]
    qr = d0 - (d * x1 - w1)  # (6.18) on the estimates
    qrd = d1 - (d * x2 - w2)  # (6.19)
    qrdd = d2 - (d * a - wa)  # (6.20)
    tau, T, ad, ed, Td = arm_controller(robot)(t, x1, x2, qr, qrd, qrdd, xs["ahat"], xs["etahat"], xs["Thetahat"], pc)
    Ao, co, x1d = observer_affine(robot, t, x1, x2, q, qd, po, observer_form)
    Mt, ht = true_model(robot, ps["plant.theta"])
    Mq = Mt(q)
    cp = ca.mtimes(robot.symbolic().J(q)[0:3, :].T, fext) - ht(q, qd)  # (6.14): M qdd = tau + J^T Fext - h
    qdd = ca.solve(Mq, tau + cp)
    x2d = ca.solve(Ao, tau + co)  # (6.50)
    A, c = (Mq, cp) if loop == "exact" else (Ao, co)
    R = ca.mtimes(A, a) - tau - c
    xdot = ca.vertcat(qd, qdd, x1d, x2d, ad, ed, Td)
    S = (qrd - x2) + ps["controller.Lambda"] * (qr - x1)  # (6.21) as the controller sees it
    return ca.Function(
        "sync_arm",
        [t, xi, par, d, w1, w2, a, wa],
        [xdot, R, A, T, tau, qr, qrd, qrdd, qdd, x2d, S, fext],
        ["t", "xi", "p", "d", "w1", "w2", "a", "wa"],
        ["xdot", "R", "A", "T", "tau", "qr", "qrd", "qrdd", "qdd", "x2hat_dot", "S", "fext"],
    )


def build_sync_loop(robot, p, *, coupling=None, loop="exact", observer_form="6.50", newton=5, jacobian="exact",
                    params=None):
    """Build the p-arm closed loop of chapter 6 (module docstring) as CasADi SX Functions.

    Parameters
    ----------
    robot : workbench.Robot
        The arm (every arm is this robot).
    p : int
        Number of arms (>= 1; synchronization needs >= 2).
    coupling : see :func:`coupling_table`
    loop : {"exact", "estimated"}
        Resolution of the algebraic loop of (6.20) (module docstring).
    observer_form : {"6.50", "5.29"}
    newton : int
        Global Newton iterations on the loop, unrolled in the graph, from ``a = 0``.
    jacobian : {"exact", "block"}
        The Jacobian ``rhs`` reports to CVODES (``custom_jacobian``): ``"exact"`` is the
        exact Jacobian with the loop differentiated by the implicit function theorem
        (``O(p^2)`` entries: the all-to-all coupling makes it dense); ``"block"`` keeps only
        the arms' diagonal blocks with the coupling aggregates frozen (``O(p)``; CVODES then
        runs a modified Newton: same solution within tolerances, more iterations). The
        value of ``rhs`` is the same either way.
    params : dict, optional
        ``{block: {name: value}}`` over the defaults (blocks ``controller``, ``observer``,
        ``force``, ``reference``, ``plant``).

    Returns
    -------
    SyncLoop
    """
    if loop not in LOOPS:
        raise WorkbenchError(f"unknown loop resolution {loop!r}; known: {', '.join(LOOPS)}")
    if observer_form not in OBSERVER_FORMS:
        raise WorkbenchError(f"unknown observer form {observer_form!r}; known: {', '.join(OBSERVER_FORMS)}")
    if jacobian not in ("exact", "block"):
        raise WorkbenchError(f"unknown jacobian {jacobian!r}; known: exact, block")
    if not isinstance(p, (int, np.integer)) or isinstance(p, bool) or p < 1:
        raise WorkbenchError(f"number of arms must be a positive integer, got {p!r}")
    if not isinstance(newton, (int, np.integer)) or newton < 1:
        raise WorkbenchError(f"newton iterations must be a positive integer, got {newton!r}")
    p = int(p)
    n, nth = robot.nv, control.theta_size(robot)
    if robot.nq != n:
        raise WorkbenchError(f"the synchronization loop needs nq == nv, robot '{robot.name}' has nq={robot.nq}, nv={n}")
    K = coupling_table(p, n, coupling)
    blocks = {
        "controller": controller_ch6_layout(n, nth),
        "observer": observers.observer_layout("tvhgo"),
        "force": list(FORCE_LAYOUT),
        "reference": [("amplitude", n), ("omega", n), ("phase", n), ("offset", n)],
        "plant": [("theta", nth)],
    }
    param_layout = [(f"{b}.{nm}", s) for b, lay in blocks.items() for nm, s in lay]
    arm_layout = [("q", n), ("qd", n), ("x1hat", n), ("x2hat", n), ("ahat", 1), ("etahat", 1), ("Thetahat", nth)]
    nxa = sum(s for _, s in arm_layout)
    npar = sum(s for _, s in param_layout)
    arm = _arm_eval(robot, loop, observer_form, blocks, arm_layout)
    deg = [ca.DM(K[i].sum(axis=0)) for i in range(p)]  # d_i = sum_j K_ij (diagonal)

    t = ca.SX.sym("t")
    x = ca.SX.sym("x", p * nxa)
    par = ca.SX.sym("p", npar)
    xi = [x[i * nxa : (i + 1) * nxa] for i in range(p)]
    o1, o2 = 2 * n, 3 * n
    w1 = _weighted_sums(K, [v[o1 : o1 + n] for v in xi])
    w2 = _weighted_sums(K, [v[o2 : o2 + n] for v in xi])

    def evaluate(acc):
        wa = _weighted_sums(K, acc)
        return [arm(t, xi[i], par, deg[i], w1[i], w2[i], acc[i], wa[i]) for i in range(p)], wa

    def newton_step(acc):
        ev, _ = evaluate(acc)
        step = solve_structured([e[2] for e in ev], [e[3] for e in ev], [e[1] for e in ev], K)
        return [acc[i] - step[i] for i in range(p)]

    acc = [ca.SX.zeros(n, 1) for _ in range(p)]
    for _ in range(newton):
        acc = newton_step(acc)
    ev, wa = evaluate(acc)
    xdot = ca.vertcat(*[e[0] for e in ev])
    resid = ca.mmax(ca.fabs(ca.vertcat(*[e[1] for e in ev])))
    astar = ca.vertcat(*acc)

    # Jacobian reported to CVODES
    if jacobian == "exact":
        a_in = ca.SX.sym("a_star", p * n)
        acc2 = newton_step([a_in[i * n : (i + 1) * n] for i in range(p)])  # one step from a*: IFT derivative
        ev2, _ = evaluate(acc2)
        core = ca.vertcat(*[e[0] for e in ev2])
        jt, jx, jp = ca.jacobian(core, t), ca.jacobian(core, x), ca.jacobian(core, par)
        subs = [ca.substitute(m, a_in, astar) for m in (jt, jx, jp)]
    else:
        xs_, as_, was_ = ca.SX.sym("xi", nxa), ca.SX.sym("a", n), ca.SX.sym("wa", n)
        ds_, w1s, w2s = ca.SX.sym("d", n), ca.SX.sym("w1", n), ca.SX.sym("w2", n)
        e0 = arm(t, xs_, par, ds_, w1s, w2s, as_, was_)
        a_loc = as_ - ca.solve(e0[2] + ca.mtimes(e0[3], ca.diag(ds_)), e0[1])  # local Newton step, aggregates frozen
        e1 = arm(t, xs_, par, ds_, w1s, w2s, a_loc, was_)
        bj = ca.Function("sync_arm_block_jac", [t, xs_, par, ds_, w1s, w2s, as_, was_],
                         [ca.jacobian(e1[0], xs_), ca.jacobian(e1[0], t), ca.jacobian(e1[0], par)])
        parts = [bj(t, xi[i], par, deg[i], w1[i], w2[i], acc[i], wa[i]) for i in range(p)]
        subs = [ca.vertcat(*[pp[1] for pp in parts]), ca.diagcat(*[pp[0] for pp in parts]),
                ca.vertcat(*[pp[2] for pp in parts])]
    xdot_out = ca.SX.sym("out_xdot", xdot.shape[0])
    jac_full = ca.Function("jac_sync_rhs", [t, x, par, xdot_out], subs,
                           ["t", "x", "p", "out_xdot"], ["jac_xdot_t", "jac_xdot_x", "jac_xdot_p"])
    rhs = ca.Function("sync_rhs", [t, x, par], [xdot], ["t", "x", "p"], ["xdot"],
                      {"custom_jacobian": jac_full, "jac_penalty": 0})
    jac = ca.Function("sync_jac", [t, x, par], [subs[1]], ["t", "x", "p"], ["J"])

    def cat(k):
        return ca.horzcat(*[e[k] for e in ev])

    blocks_val = ca.horzcat(cat(2), cat(3))
    outputs = ca.Function(
        "sync_outputs",
        [t, x, par],
        [cat(4), ev[0][11], cat(5), cat(6), cat(7), cat(8), cat(9), cat(10), resid, blocks_val],
        ["t", "x", "p"],
        ["tau", "fext", "qr", "qrd", "qrdd", "qdd", "xhat_ddot", "S", "loop_residual", "loop_blocks"],
    )
    a_sym = ca.SX.sym("a", p * n)
    ev_a, _ = evaluate([a_sym[i * n : (i + 1) * n] for i in range(p)])
    residual = ca.Function("sync_loop_residual", [t, x, par, a_sym],
                           [ca.vertcat(*[e[1] for e in ev_a]), ca.jacobian(ca.vertcat(*[e[1] for e in ev_a]), a_sym)],
                           ["t", "x", "p", "a"], ["R", "dR_da"])
    sl = SyncLoop(robot=robot, p=p, loop=loop, observer_form=observer_form, K=K, newton=int(newton), rhs=rhs, jac=jac,
                  outputs=outputs, arm_layout=arm_layout, param_layout=param_layout, p0=np.zeros(npar), n=n,
                  ntheta=nth, blocks=blocks)
    sl.jacobian = jacobian
    sl.residual = residual
    sl.loop_solution = ca.Function("sync_loop_solution", [t, x, par], [astar], ["t", "x", "p"], ["a"])
    sl.p0 = sl.pack_params(_defaults(robot), base=np.zeros(npar))
    sl.p0 = sl.pack_params(params or {})
    return sl


def loop_blocks(sl, t, x, p):
    """Numeric ``(A, T)`` lists of the linearised loop at ``(t, x, p)`` (for :func:`check_well_posed`)."""
    B = np.asarray(sl.outputs(t, x, p)[9])
    n, P = sl.n, sl.p
    A = [B[:, i * n : (i + 1) * n] for i in range(P)]
    T = [B[:, (P + i) * n : (P + i + 1) * n] for i in range(P)]
    return A, T


__all__.append("loop_blocks")
