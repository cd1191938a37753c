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

import casadi as ca

from workbench.errors import WorkbenchError
from workbench.loop.coupling import coupling_table, is_uniform, laplacian_apply, loop_condition, loop_matrix, solve_structured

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
    "controller_ch6_layout",
    "laplacian_apply",
    "FORCE_LAYOUT",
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
# coupling (6.18)-(6.20): the gains K_ij and their Laplacian are workbench.loop.coupling's
# ---------------------------------------------------------------------------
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
    Lq, Lv = laplacian_apply(K, q), laplacian_apply(K, v)
    qr = [qd - Lq[i] for i in range(len(q))]  # (6.18)
    qrd = [qdd_d - Lv[i] for i in range(len(q))]  # (6.19)
    if a is None:
        return qr, qrd, None
    La = laplacian_apply(K, a)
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
# the loop (its structured solve is workbench.loop.coupling.solve_structured; the closed
# loop of p arms is sync_loop.build_sync_loop)
# ---------------------------------------------------------------------------
def check_well_posed(A, T, K, *, max_cond=1e12):
    """Check that the linearised loop of (6.20) is well posed; return its condition number.

    Parameters
    ----------
    A, T : lists of p numpy (n x n) arrays
        Values of the loop blocks (e.g. from :func:`khan2015.sync_loop.loop_blocks`).
    K : numpy.ndarray (p, p, n)

    Raises
    ------
    WorkbenchError
        If the matrix is singular or its 2-norm condition number exceeds ``max_cond``
        (:func:`workbench.loop.coupling.loop_condition`).
    """
    try:
        cond, smin = loop_condition(A, T, K)
    except WorkbenchError:
        raise WorkbenchError("algebraic loop of (6.20) is not well posed: loop matrix not finite") from None
    if not cond <= max_cond:
        raise WorkbenchError(
            f"algebraic loop of (6.20) is not well posed: loop matrix condition number {cond:.3g} "
            f"(smallest singular value {smin:.3g}) exceeds {max_cond:.3g}"
        )
    return cond
