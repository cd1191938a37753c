"""The robust adaptive tracking controller of Khan (2015), section 5.3, as CasADi Functions.

Equations implemented, as printed (see ``EQUATIONS.md``, chapter 5):

* (5.4) ``S = edot + Lambda e`` with ``e = qr - q``;
* (5.5) ``Sr = qdd_r + Lambda edot`` -- *reading* ``"qdd_r"`` (default). The printed
  (5.5) reads ``Sr = qdd + Lambda edot`` with ``qdd`` the plant acceleration, which a
  controller cannot measure; the stability proof (5.15) substitutes ``M qdd_r``, so the
  default uses the reference acceleration ``qrdd`` in place of ``qdd``. The reading
  ``"printed"`` is available too: it adds an input ``qdd`` (after ``qrdd``) so that the
  claims engine can compare both readings;
* (5.6) ``tau = h0 + M0 Sr + (1/2 M0dot + K) S + tau_a1 + tau_a2``;
* (5.7) ``tau_a1 = ahat S [1/2 + ahat/(||S|| ahat + d/3)
  + ahat Sr^T Sr/(||Sr|| ||S|| ahat + d/3)]``, ``d = delta exp(-sigma t)``;
* (5.8) ``tau_a2 = Phi Thetahat + etahat^2 J^T J S/(||S^T J^T|| etahat + d/3)``;
* (5.9) ``ahat_dot = gamma_a [(||Sr|| + 1) ||S|| + 1/2 S^T S]``;
* (5.10) ``etahat_dot = gamma_eta ||S^T J^T||``;
* (5.11) ``Thetahat_dot = Gamma Phi^T S``.

Choices (documented, not in the thesis):

* ``M0, h0, M0dot`` are the *nominal* model ``robot.symbolic()`` (the URDF's numbers; for
  the thesis arm these are the nominal masses ``m10 = 2, m20 = 1``).
* ``J`` is the 3 x n *linear* (translational) part of the tip Jacobian in world axes
  (rows 0-2 of ``sym.J``, LOCAL_WORLD_ALIGNED); the external force ``Fext`` is the 3-D
  force at the tip in world axes. The thesis's planar force ``[F1, F2]`` (x and vertical)
  of the thesis arm (x-z plane) is ``Fext = [F1, 0, F2]``. ``||S^T J^T|| = ||J S||`` is
  the Euclidean norm of that 3-vector; all norms are Euclidean.
* ``Phi(q, qd)`` (5.3) is *derived*, not copied from (5.52): for the thesis arms the
  masses enter ``h`` linearly, so ``Phi = dh/d(m1, m2)`` of ``robot.symbolic("point-masses")``
  at the URDF's lengths and gravity, and ``Theta = (theta_m1, theta_m2)`` in kg, so that
  ``h(q, qd; m0 + Theta) = h0 + Phi Theta`` exactly. For any other robot ``Theta`` has one
  entry per body, a relative scaling of the body's 10 inertial parameters,
  ``pi_b -> (1 + Theta_b) pi_b``; then ``Phi[:, b] = Y(q, qd, 0)[:, body b] pi_b`` and again
  ``h(q, qd; scaled pi) = h0 + Phi Theta`` exactly (``h`` is linear in ``pi``).
* Norms are evaluated by :func:`norm`, the exact Euclidean norm whose derivative at 0 is
  the subgradient 0 (``casadi.norm_2`` gives NaN there; the simulation needs the exact
  Jacobian).
* Gains vector ``p`` (layout :func:`controller_layout`): diagonal ``K`` (n), diagonal
  ``Lambda`` (n), ``delta``, ``sigma``, ``gamma_a``, ``gamma_eta``, diagonal ``Gamma``
  (ntheta).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from workbench.errors import WorkbenchError

__all__ = [
    "CONTROLLER_LAYOUT",
    "adaptive_terms",
    "controller_layout",
    "split_gains",
    "robust_adaptive_controller",
    "phi_function",
    "theta_size",
    "uses_thesis_masses",
    "force_jacobian",
    "norm",
    "default_gains",
]

READINGS = ("qdd_r", "printed")


def controller_layout(n, ntheta):
    """Layout of the controller gains vector ``p`` as a list of ``(name, size)``.

    Parameters
    ----------
    n : int
        Number of joints.
    ntheta : int
        Number of uncertain parameters ``Theta`` (:func:`theta_size`).

    Returns
    -------
    list of (str, int)
        ``K`` (n, diagonal), ``Lambda`` (n, diagonal), ``delta``, ``sigma``,
        ``gamma_a``, ``gamma_eta``, ``Gamma`` (ntheta, diagonal).
    """
    return [
        ("K", n),
        ("Lambda", n),
        ("delta", 1),
        ("sigma", 1),
        ("gamma_a", 1),
        ("gamma_eta", 1),
        ("Gamma", ntheta),
    ]


#: Layout for the 2-joint thesis arm (n = 2, ntheta = 2).
CONTROLLER_LAYOUT = controller_layout(2, 2)


def split_gains(p, layout):
    """Split a gains vector (casadi or numpy) into ``{name: slice value}`` by ``layout``."""
    out, k = {}, 0
    for name, size in layout:
        out[name] = p[k : k + size]
        k += size
    return out


def uses_thesis_masses(robot):
    """True if ``Theta`` is the thesis's mass offsets (thesis arms), else body scalings."""
    return "point-masses" in robot.parameterizations()


def theta_size(robot):
    """Number of entries of ``Theta``: 2 masses for the thesis arms, else one per body."""
    return 2 if uses_thesis_masses(robot) else robot.model.njoints - 1


def force_jacobian(robot):
    """``J`` of (5.1)/(5.8): the 3 x n linear rows of the tip Jacobian (world axes)."""
    sym = robot.symbolic()
    q = ca.SX.sym("q", robot.nq)
    J = sym.J(q)[0:3, :]
    return ca.Function("Jlin", [q], [J], ["q"], ["J"])


def phi_function(robot):
    """``Phi(q, qd)`` of (5.3) with ``h(q, qd; m0 + Theta) = h0(q, qd) + Phi Theta``.

    Derived from the symbolic model (see the module docstring), never copied from the
    printed (5.52).

    Returns
    -------
    casadi.Function
        ``"Phi"``, inputs ``q, qd``, output ``Phi`` (n x ntheta).
    """
    q = ca.SX.sym("q", robot.nq)
    qd = ca.SX.sym("qd", robot.nv)
    if uses_thesis_masses(robot):
        from workbench.model.point_masses import point_mass_values

        vals = point_mass_values(robot)
        symt = robot.symbolic("point-masses")
        m = ca.SX.sym("m", 2)
        h = symt.h(q, qd, m[0], m[1], vals["l1"], vals["l2"], vals["g"])
        Phi = ca.jacobian(h, m)
        # h is linear in the masses: the Jacobian does not depend on m; substitute to be sure
        Phi = ca.substitute(Phi, m, ca.DM([vals["m1"], vals["m2"]]))
    else:
        sym = robot.symbolic()
        Y = sym.Y(q, qd, ca.DM.zeros(robot.nv))
        pi = sym.pi
        nb = robot.model.njoints - 1
        cols = [ca.mtimes(Y[:, 10 * b : 10 * b + 10], ca.DM(pi[10 * b : 10 * b + 10])) for b in range(nb)]
        Phi = ca.horzcat(*cols)
    return ca.Function("Phi", [q, qd], [Phi], ["q", "qd"], ["Phi"])


def norm(v):
    """Euclidean norm with a finite derivative at ``v = 0`` (the subgradient 0).

    ``casadi.norm_2`` differentiates to ``v/||v|| = NaN`` at ``v = 0``, which happens in the
    thesis's own run: at ``q(0) = [0.5, 0]`` (stretched arm, singular ``J``) the initial
    ``S = [-2, 4]`` lies in the null space of ``J``, so ``||S^T J^T|| = 0``. The value is
    the exact Euclidean norm everywhere.
    """
    ss = ca.dot(v, v)
    pos = ss > 0
    return ca.if_else(pos, ca.sqrt(ca.if_else(pos, ss, 1)), 0)


def robust_adaptive_controller(robot, *, reading="qdd_r"):
    """The robust adaptive controller (5.4)-(5.11) as a ``casadi.Function``.

    Parameters
    ----------
    robot : workbench.Robot
    reading : {"qdd_r", "printed"}
        Reading of (5.5): ``"qdd_r"`` uses ``Sr = qrdd + Lambda edot`` (the proof's
        (5.15)); ``"printed"`` uses ``Sr = qdd + Lambda edot`` and adds an input ``qdd``
        after ``qrdd``.

    Returns
    -------
    casadi.Function
        ``"controller"`` with inputs ``t, q, qd, qr, qrd, qrdd, [qdd,] ahat, etahat,
        Thetahat, p`` and outputs ``tau, ahat_dot, etahat_dot, Thetahat_dot``; ``p`` has
        the layout :func:`controller_layout` ``(n, ntheta)``.
    """
    if reading not in READINGS:
        raise WorkbenchError(f"unknown reading {reading!r} of (5.5); known: {', '.join(READINGS)}")
    n = robot.nv
    if robot.nq != n:
        raise WorkbenchError(f"the controller needs nq == nv, robot '{robot.name}' has nq={robot.nq}, nv={n}")
    nth = theta_size(robot)
    layout = controller_layout(n, nth)
    npar = sum(s for _, s in layout)
    sym = robot.symbolic()
    t = ca.SX.sym("t")
    q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
    qr, qrd, qrdd = ca.SX.sym("qr", n), ca.SX.sym("qrd", n), ca.SX.sym("qrdd", n)
    qdd = ca.SX.sym("qdd", n)
    ahat, etahat = ca.SX.sym("ahat"), ca.SX.sym("etahat")
    Thetahat = ca.SX.sym("Thetahat", nth)
    p = ca.SX.sym("p", npar)
    g = split_gains(p, layout)
    K, Lam, Gam = ca.diag(g["K"]), ca.diag(g["Lambda"]), ca.diag(g["Gamma"])
    delta, sigma, gamma_a, gamma_eta = g["delta"], g["sigma"], g["gamma_a"], g["gamma_eta"]

    e = qr - q
    edot = qrd - qd
    S = edot + ca.mtimes(Lam, e)  # (5.4)
    acc = qrdd if reading == "qdd_r" else qdd
    Sr = acc + ca.mtimes(Lam, edot)  # (5.5)
    M0, h0, M0dot = sym.M(q), sym.h(q, qd), sym.Mdot(q, qd)
    J = sym.J(q)[0:3, :]
    Phi = phi_function(robot)(q, qd)
    nS, nSr = norm(S), norm(Sr)
    JS = ca.mtimes(J, S)
    nJS = norm(JS)  # ||S^T J^T||
    d3 = delta * ca.exp(-sigma * t) / 3
    tau_a1 = ahat * S * (0.5 + ahat / (nS * ahat + d3) + ahat * ca.dot(Sr, Sr) / (nSr * nS * ahat + d3))  # (5.7)
    tau_a2 = ca.mtimes(Phi, Thetahat) + etahat**2 * ca.mtimes(J.T, JS) / (nJS * etahat + d3)  # (5.8)
    tau = h0 + ca.mtimes(M0, Sr) + ca.mtimes(0.5 * M0dot + K, S) + tau_a1 + tau_a2  # (5.6)
    ahat_dot = gamma_a * ((nSr + 1) * nS + 0.5 * ca.dot(S, S))  # (5.9)
    etahat_dot = gamma_eta * nJS  # (5.10)
    Thetahat_dot = ca.mtimes(Gam, ca.mtimes(Phi.T, S))  # (5.11)

    ins = [t, q, qd, qr, qrd, qrdd] + ([qdd] if reading == "printed" else []) + [ahat, etahat, Thetahat, p]
    names = ["t", "q", "qd", "qr", "qrd", "qrdd"] + (["qdd"] if reading == "printed" else [])
    names += ["ahat", "etahat", "Thetahat", "p"]
    return ca.Function(
        "controller",
        ins,
        [tau, ahat_dot, etahat_dot, Thetahat_dot],
        names,
        ["tau", "ahat_dot", "etahat_dot", "Thetahat_dot"],
    )


def default_gains(robot):
    """The thesis's section 5.6 controller gains as a numpy vector (layout :func:`controller_layout`).

    ``K = 2 I``, ``Lambda = diag(5, 8)``, ``delta = 0.2``, ``sigma = 0.1``,
    ``gamma_a = 0.03``, ``Gamma = 0.5 I``; ``gamma_eta`` is not given in the thesis, the
    workbench's default is 0.03 (same as ``gamma_a``, see the scenario files).
    """
    n, nth = robot.nv, theta_size(robot)
    lam = [5.0, 8.0] if n == 2 else [5.0] * n
    return np.concatenate([[2.0] * n, lam, [0.2, 0.1, 0.03, 0.03], [0.5] * nth])


def adaptive_terms(L, d, call, alpha):
    """The robust adaptive law's terms at a domain point, on a claim context ``L`` (chapters 5 and 6).

    Adds the domain variables ``ahat, etahat, Thetahat`` to ``d`` (in that order) and sets on ``L``:
    ``tau`` and the adaptation rates from ``call(ahat, etahat, Thetahat) -> (tau, ahat_dot,
    etahat_dot, Thetahat_dot)``; the law's parts ``tau_a1 = tau - tau(0, etahat, Thetahat)`` and
    ``tau_a2 = tau(0, etahat, Thetahat) - tau(0, 0, 0)``; the closed loop's
    ``qdd = M^{-1} (tau + J^T F - h)`` ((6.14) in chapter 6); the model mismatch ``MD = M - M0``,
    ``MDdot``, ``hD = h - h0 - Phi Theta`` and ``nJS = ||J S||``. With ``alpha``: the bounds'
    constants ``alpha, eta`` as symbols with their admissible values at the point,
    ``alpha >= ||MD||_F, ||MDdot||_F, ||hD||`` and ``eta >= ||F||`` plus the domain's excesses
    (``L.constants``, for ``LyapunovStep(constants=...)``).
    """
    L.ahat = d.var("ahat", 1, 0, 5)
    L.etahat = d.var("etahat", 1, 0, 5)
    L.Thetahat = d.var("Thetahat", 2, -1, 1)
    L.tau, L.ahat_dot, L.etahat_dot, L.Thetahat_dot = call(L.ahat, L.etahat, L.Thetahat)
    tau_0a = call(0, L.etahat, L.Thetahat)[0]
    tau_00 = call(0, 0, ca.DM.zeros(2))[0]
    L.tau_a1 = L.tau - tau_0a
    L.tau_a2 = tau_0a - tau_00
    L.qdd = ca.solve(L.M, L.tau + ca.mtimes(L.J.T, L.F) - L.h)
    L.MD = L.M - L.M0
    L.MDdot = L.Mdot - L.M0dot
    L.hD = L.h - L.h0 - ca.mtimes(L.Phi, ca.DM(L.Theta))
    L.nJS = norm(ca.mtimes(L.J, L.S))
    if alpha:
        L.alpha_excess = d.var("alpha_excess", 1, 0, 2)
        L.eta_excess = d.var("eta_excess", 1, 0, 2)
        # alpha, eta are constants of the proof: symbols while differentiating, then replaced by
        # the admissible values at the point (LyapunovStep constants=)
        L.alpha, L.eta = ca.SX.sym("alpha"), ca.SX.sym("eta")
        a_val = ca.fmax(ca.fmax(norm(ca.vec(L.MD)), norm(ca.vec(L.MDdot))), norm(L.hD)) + L.alpha_excess
        L.constants = [(L.alpha, a_val), (L.eta, norm(L.F) + L.eta_excess)]
