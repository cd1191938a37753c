"""Khan (2015), chapter 5: controller, proofs of Theorems 5.1-5.3, simulation model, (5.4)-(5.52).

Printed equations are encoded *as printed* (``EQUATIONS.md`` chapter 5 and the raw text);
the engine computes every derivative itself:

* Theorem 5.1: the closed loop of the true plant (thesis arm, masses ``m0 + Theta``, Theta
  = 20 % of the nominal ``m10 = 2, m20 = 1``) with the controller
  :func:`khan2015.controller.robust_adaptive_controller` (the same CasADi Function the
  simulation and code generation use), true-state feedback, adaptation laws (5.9)-(5.11)
  from that Function's outputs, and ``Fext`` free in a box. ``tau_a1`` and ``tau_a2``
  are isolated from the Function: ``tau_a1 = tau - tau|ahat=0``, ``tau_a2 = tau|ahat=0 -
  tau|ahat=etahat=Thetahat=0``.
* Theorems 5.2, 5.3: the printed error model (5.30)-(5.31) with ``zeta`` a scalar,
  ``phi`` in R^2 and ``w`` in R^2 free at the point (their values enter ``Vdot``, their
  derivatives do not); the observer Functions :func:`khan2015.observers.chgo`/``tvhgo``
  for (5.28)-(5.31).

Gains (section 5.6): ``K = 2 I, Lambda = diag(5, 8), delta = 0.2, sigma = 0.1,
gamma_a = 0.03, Gamma = 0.5 I``; ``gamma_eta`` is not given (workbench default 0.03).
CHGO ``L1 = 1 + lambda/2, L2 = 1, L3 = 50, L4 = 1 + lambda1^4, lambda = lambda1 = 100``;
TVHGO ``L2 = 1 + lambda1(t), L3 = 500, L4 = 1 + lambda1(t)^4, lambda_max = 100,
varsigma = 1``.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

import workbench as wb
from . import controller as control
from . import observers
from workbench.claims import Cond, Condition, Definiteness, Domain, Identity, Inequality, LyapunovStep, derivative
from workbench.model.point_masses import point_mass_values

PI = np.pi
nrm = control.norm

__all__ = ["claims"]


# ---------------------------------------------------------------------------------------
# Theorem 5.1: closed loop
# ---------------------------------------------------------------------------------------
class _Loop:
    """Symbols and expressions of the Theorem 5.1 closed loop on a fresh domain."""

    def __init__(self, desc, qdd_free=False, tau_free=False, controller=True, alpha=False):
        self.robot = r = wb.load_robot("thesis-arm")
        self.p = p = control.default_gains(r)
        self.g = g = control.split_gains(p, control.controller_layout(2, 2))
        self.K = np.diag(g["K"])
        self.Lam = np.diag(g["Lambda"])
        self.Gam = np.diag(g["Gamma"])
        self.gamma_a, self.gamma_eta = float(g["gamma_a"][0]), float(g["gamma_eta"][0])
        self.delta, self.sigma = float(g["delta"][0]), float(g["sigma"][0])
        vals = point_mass_values(r)
        self.Theta = 0.2 * np.array([vals["m1"], vals["m2"]])
        d = self.d = Domain(desc)
        for k in ("K", "Lambda", "delta", "sigma", "gamma_a", "gamma_eta", "Gamma"):
            d.param(k, np.asarray(g[k]).ravel())
        d.param("Theta (true)", self.Theta)
        self.t = d.var("t", 1, 0, 15)
        self.q = d.var("q", 2, -PI, PI)
        self.qd = d.var("qd", 2, -3, 3)
        self.qr = d.var("qr", 2, -0.5, 0.5)
        self.qrd = d.var("qrd", 2, -0.5, 0.5)
        self.qrdd = d.var("qrdd", 2, -0.5, 0.5)
        symt = r.symbolic("point-masses")
        mt = (vals["m1"] + self.Theta[0], vals["m2"] + self.Theta[1], vals["l1"], vals["l2"], vals["g"])
        self.M = symt.M(self.q, *mt)
        self.h = symt.h(self.q, self.qd, *mt)
        self.Mdot = symt.Mdot(self.q, self.qd, *mt)
        sym = r.symbolic()
        self.M0, self.h0, self.M0dot = sym.M(self.q), sym.h(self.q, self.qd), sym.Mdot(self.q, self.qd)
        self.J = control.force_jacobian(r)(self.q)
        self.Phi = control.phi_function(r)(self.q, self.qd)
        self.e = self.qr - self.q
        self.edot = self.qrd - self.qd
        self.S = self.edot + ca.mtimes(self.Lam, self.e)
        self.Sr = self.qrdd + ca.mtimes(self.Lam, self.edot)
        self.dexp = self.delta * ca.exp(-self.sigma * self.t)
        self.flow_ref = [(self.q, self.qd), (self.qr, self.qrd), (self.qrd, self.qrdd)]
        if qdd_free:
            self.qdd = d.var("qdd", 2, -5, 5)
        self.F = None
        if tau_free or controller:
            self.F = d.var("Fext", 3, [-2, 0, -2], [2, 0, 2])
        if tau_free:
            self.tau = d.var("tau", 2, -30, 30)
            self.qdd = ca.solve(self.M, self.tau + ca.mtimes(self.J.T, self.F) - self.h)
        if controller:
            self.ahat = d.var("ahat", 1, 0, 5)
            self.etahat = d.var("etahat", 1, 0, 5)
            self.Thetahat = d.var("Thetahat", 2, -1, 1)
            f = control.robust_adaptive_controller(r)
            args = lambda a, eh, th: f(self.t, self.q, self.qd, self.qr, self.qrd, self.qrdd, a, eh, th, ca.DM(p))  # noqa: E731
            self.tau, self.ahat_dot, self.etahat_dot, self.Thetahat_dot = args(self.ahat, self.etahat, self.Thetahat)
            tau_0a = args(0, self.etahat, self.Thetahat)[0]
            tau_00 = args(0, 0, ca.DM.zeros(2))[0]
            self.tau_a1 = self.tau - tau_0a
            self.tau_a2 = tau_0a - tau_00
            self.qdd = ca.solve(self.M, self.tau + ca.mtimes(self.J.T, self.F) - self.h)
            self.MD = self.M - self.M0
            self.MDdot = self.Mdot - self.M0dot
            self.hD = self.h - self.h0 - ca.mtimes(self.Phi, ca.DM(self.Theta))
            self.nJS = nrm(ca.mtimes(self.J, self.S))
            if alpha:
                # admissible bounds at the point: alpha >= ||MDelta||_F, ||MDeltadot||_F, ||hDelta||; eta >= ||Fext||
                self.alpha_excess = d.var("alpha_excess", 1, 0, 2)
                self.eta_excess = d.var("eta_excess", 1, 0, 2)
                # alpha, eta are constants of the proof: symbols while differentiating, then
                # replaced by the admissible values at the point (LyapunovStep constants=)
                self.alpha, self.eta = ca.SX.sym("alpha"), ca.SX.sym("eta")
                a_val = ca.fmax(ca.fmax(nrm(ca.vec(self.MD)), nrm(ca.vec(self.MDdot))), nrm(self.hD)) + self.alpha_excess
                self.constants = [(self.alpha, a_val), (self.eta, nrm(self.F) + self.eta_excess)]
        self.V = ca.mtimes([self.e.T, self.K, self.e]) + 0.5 * ca.mtimes([self.S.T, self.M, self.S])  # (5.13)

    def flow(self):
        fl = self.flow_ref + [(self.qd, self.qdd)]
        if hasattr(self, "ahat_dot"):
            fl += [(self.ahat, self.ahat_dot), (self.etahat, self.etahat_dot), (self.Thetahat, self.Thetahat_dot)]
        return fl

    def U(self):
        at, et = self.alpha - self.ahat, self.eta - self.etahat
        Tt = ca.DM(self.Theta) - self.Thetahat
        return (
            self.V + at**2 / (2 * self.gamma_a) + et**2 / (2 * self.gamma_eta) + 0.5 * ca.mtimes([Tt.T, np.linalg.inv(self.Gam), Tt])
        )  # (5.12)

    def quad(self, e, edot):
        return -ca.mtimes([e.T, self.K, e]) - ca.mtimes([edot.T, self.K, edot])


def _Q(K, Lam):
    """Matrix of ``2 e^T K edot - S^T K S = [e; edot]^T Q [e; edot]``."""
    K, Lam = ca.SX(K), ca.SX(Lam)
    return ca.blockcat([[-ca.mtimes([Lam, K, Lam]), K - ca.mtimes(Lam, K)], [K - ca.mtimes(K, Lam), -K]])


def _controller_claims():
    out = []
    # (5.4) Lambda positive definite
    L = _Loop("thesis gains", controller=False)
    out.append(Definiteness("5.4", "S = edot + Lambda e with Lambda positive definite (Lambda = diag(5, 8))", ca.DM(L.Lam), "pd", Domain("thesis gains"), reading="Lambda at the section 5.6 value"))
    # (5.5) readings of Sr
    L = _Loop("generic motion (qdd free)", qdd_free=True, controller=False)
    Sdot = derivative(L.S, L.flow())
    out.append(
        Identity(
            "5.5",
            "Sr = qdd + Lambda edot (as printed) is the Sr of the proof (5.15): Sdot + qdd = Sr",
            Sdot + L.qdd,
            L.qdd + ca.mtimes(L.Lam, L.edot),
            L.d,
            reading="as printed: qdd is the plant acceleration; the proof needs Sdot = Sr - qdd",
        )
    )
    out.append(
        Identity(
            "5.5-corrected",
            "Sr = qdd_r + Lambda edot: Sdot = Sr - qdd (engine's Sdot)",
            Sdot,
            L.Sr - L.qdd,
            L.d,
            reading="qdd_r (reference acceleration) in (5.5), as the controller Function's default reading",
        )
    )
    # (5.6)-(5.11): the shared controller Function against the printed formulas
    L = _Loop("closed-loop box, thesis gains")
    nS, nSr = nrm(L.S), nrm(L.Sr)
    d3 = L.dexp / 3
    ta1 = L.ahat * L.S * (0.5 + L.ahat / (nS * L.ahat + d3) + L.ahat * ca.dot(L.Sr, L.Sr) / (nSr * nS * L.ahat + d3))
    ta2 = ca.mtimes(L.Phi, L.Thetahat) + L.etahat**2 * ca.mtimes(L.J.T, ca.mtimes(L.J, L.S)) / (L.nJS * L.etahat + d3)
    tau = L.h0 + ca.mtimes(L.M0, L.Sr) + ca.mtimes(0.5 * L.M0dot + ca.DM(L.K), L.S) + ta1 + ta2
    rd = "printed (5.6)-(5.8) re-encoded here, Sr = qdd_r + Lambda edot, J = 3 x 2 linear tip Jacobian"
    out.append(Identity("5.6", "tau = h0 + M0 Sr + (0.5 M0dot + K) S + tau_a1 + tau_a2 == controller Function's tau", L.tau, tau, L.d, reading=rd, exact=False))
    out.append(Identity("5.7", "tau_a1 = ahat S [1/2 + ahat/(||S|| ahat + d/3) + ahat Sr^T Sr/(||Sr|| ||S|| ahat + d/3)] == tau - tau|ahat=0", L.tau_a1, ta1, L.d, reading=rd, exact=False))
    out.append(Identity("5.8", "tau_a2 = Phi Thetahat + etahat^2 J^T J S/(||S^T J^T|| etahat + d/3) == tau|ahat=0 - tau|ahat=etahat=Thetahat=0", L.tau_a2, ta2, L.d, reading=rd, exact=False))
    out.append(Identity("5.9", "ahat_dot = gamma_a [(||Sr|| + 1) ||S|| + 1/2 S^T S] == controller Function", L.ahat_dot, L.gamma_a * ((nSr + 1) * nS + 0.5 * ca.dot(L.S, L.S)), L.d, reading=rd, exact=False))
    out.append(Identity("5.10", "etahat_dot = gamma_eta ||S^T J^T|| == controller Function", L.etahat_dot, L.gamma_eta * L.nJS, L.d, reading=rd, exact=False))
    out.append(Identity("5.11", "Thetahat_dot = Gamma Phi^T S == controller Function", L.Thetahat_dot, ca.mtimes(L.Gam, ca.mtimes(L.Phi.T, L.S)), L.d, reading=rd, exact=False))
    return out


def _theorem51_claims():
    out = []
    # (5.12)/(5.13) positive definiteness
    L = _Loop("q box, true masses", controller=False)
    d = Domain("q in [-pi, pi]^2, true masses")
    q = d.var("q", 2, -PI, PI)
    r = L.robot
    vals = point_mass_values(r)
    M = r.symbolic("point-masses").M(q, vals["m1"] + L.Theta[0], vals["m2"] + L.Theta[1], vals["l1"], vals["l2"], vals["g"])
    Lam, K = ca.DM(L.Lam), ca.DM(L.K)
    Hs = ca.blockcat([[2 * K + ca.mtimes([Lam, M, Lam]), ca.mtimes(Lam, M)], [ca.mtimes(M, Lam), M]])
    out.append(Definiteness("5.13", "V = e^T K e + 1/2 S^T M S is positive definite in (e, edot): its Hessian is PD", Hs, "pd", d, reading="Hessian of V in (e, edot) at fixed q"))
    out.append(
        Definiteness(
            "5.12",
            "U adds atilde^2/(2 gamma_a) + etatilde^2/(2 gamma_eta) + 1/2 Thetatilde^T Gamma^-1 Thetatilde: PD in the tildes",
            ca.DM(np.diag([1 / L.gamma_a, 1 / L.gamma_eta, *np.diag(np.linalg.inv(L.Gam))])),
            "pd",
            Domain("thesis gains (gamma_eta = 0.03, workbench default)"),
            reading="gamma_eta not given in the thesis: workbench default 0.03",
        )
    )
    # (5.14) generic derivative
    L = _Loop("generic motion (qdd free), true M", qdd_free=True, controller=False)
    edd = L.qrdd - L.qdd
    base = 2 * ca.mtimes([L.e.T, L.K, L.edot]) + 0.5 * ca.mtimes([L.S.T, L.Mdot, L.S])
    out.append(
        LyapunovStep(
            "5.14",
            "Vdot = 2 e^T K edot + S^T (M edd + M edot) + 1/2 S^T Mdot S",
            L.V,
            L.flow(),
            base + ca.mtimes(L.S.T, ca.mtimes(L.M, edd) + ca.mtimes(L.M, L.edot)),
            "==",
            L.d,
            reading="as printed: M edot (no Lambda)",
        )
    )
    out.append(
        LyapunovStep(
            "5.14-corrected",
            "Vdot = 2 e^T K edot + S^T M (edd + Lambda edot) + 1/2 S^T Mdot S",
            L.V,
            L.flow(),
            base + ca.mtimes(L.S.T, ca.mtimes(L.M, edd + ca.mtimes(L.Lam, L.edot))),
            "==",
            L.d,
            reading="Sdot = edd + Lambda edot",
        )
    )
    # (5.15) along the plant, tau free
    L = _Loop("plant (5.1) with tau and Fext free", tau_free=True, controller=False)
    JF = ca.mtimes(L.J.T, L.F)
    base = L.h - L.tau - JF + 0.5 * ca.mtimes(L.Mdot, L.S)
    for eid, acc, rd in (
        ("5.15", L.edot, "as printed: M edot"),
        ("5.15-corrected", ca.mtimes(L.Lam, L.edot), "M Lambda edot, i.e. S^T (M Sr + h - tau - J^T Fext + 1/2 Mdot S), Sr = qdd_r + Lambda edot"),
    ):
        out.append(
            LyapunovStep(
                eid,
                "Vdot = 2 e^T K edot + S^T (M qdd_r + h - tau - J^T Fext + M %s + 1/2 Mdot S) along (5.1)" % ("edot" if eid == "5.15" else "Lambda edot"),
                L.V,
                L.flow(),
                2 * ca.mtimes([L.e.T, L.K, L.edot]) + ca.mtimes(L.S.T, ca.mtimes(L.M, L.qrdd) + base + ca.mtimes(L.M, acc)),
                "==",
                L.d,
                reading=rd,
            )
        )
    # (5.16) closed loop with the controller Function
    L = _Loop("closed loop (5.1)+(5.6)-(5.11), thesis gains, Fext free", alpha=True)
    JF = ca.mtimes(L.J.T, L.F)
    PT = ca.mtimes(L.Phi, ca.DM(L.Theta))
    base = 2 * ca.mtimes([L.e.T, L.K, L.edot]) - ca.mtimes([L.S.T, L.K, L.S])
    rest = 0.5 * ca.mtimes(L.MDdot, L.S) + PT + L.hD - JF - L.tau_a1 - L.tau_a2
    Vdot = derivative(L.V, L.flow())
    for eid, acc, rd in (
        ("5.16", L.qrdd + L.edot, "as printed: MDelta (qdd_r + edot)"),
        ("5.16-corrected", L.Sr, "MDelta Sr, Sr = qdd_r + Lambda edot"),
    ):
        out.append(
            LyapunovStep(
                eid,
                "Vdot = 2 e^T K edot - S^T K S + S^T (MDelta %s + 1/2 MDeltadot S + Phi Theta + hDelta - J^T Fext - tau_a1 - tau_a2)" % ("(qdd_r + edot)" if eid == "5.16" else "Sr"),
                L.V,
                L.flow(),
                base + ca.mtimes(L.S.T, ca.mtimes(L.MD, acc) + rest),
                "==",
                L.d,
                reading=rd + "; MDelta = M - M0, hDelta = h - h0 - Phi Theta",
            )
        )
    nS, nSr = nrm(L.S), nrm(L.Sr)
    a = L.alpha
    SPT = ca.mtimes(L.S.T, PT)
    Sta = ca.mtimes(L.S.T, L.tau_a1) + ca.mtimes(L.S.T, L.tau_a2)
    ra = "alpha (a1 = a2 = a3) = max(||MDelta||_F, ||MDeltadot||_F, ||hDelta||) at the point + alpha_excess >= 0 (any admissible bound); eta = ||Fext|| + eta_excess"
    out.append(
        LyapunovStep(
            "5.17",
            "Vdot <= -e^T K e - edot^T K edot + a1 ||Sr|| ||S|| + 1/2 a1 S^T S + a3 ||S|| + S^T Phi Theta - S^T J^T Fext - S^T tau_a1 - S^T tau_a2",
            L.V,
            L.flow(),
            L.quad(L.e, L.edot) + a * nSr * nS + 0.5 * a * ca.dot(L.S, L.S) + a * nS + SPT - ca.mtimes(L.S.T, JF) - Sta,
            "<=",
            L.d,
            reading=ra,
            constants=L.constants,
        )
    )
    out.append(
        LyapunovStep(
            "5.18",
            "Vdot <= -e^T K e - edot^T K edot + alpha (1/2 S^T S + ||Sr|| ||S|| + ||S||) + S^T Phi Theta + eta ||S^T J^T|| - S^T tau_a1 - S^T tau_a2",
            L.V,
            L.flow(),
            L.quad(L.e, L.edot) + a * (0.5 * ca.dot(L.S, L.S) + nSr * nS + nS) + SPT + L.eta * L.nJS - Sta,
            "<=",
            L.d,
            reading=ra,
            constants=L.constants,
        )
    )
    # (5.17) step and its correction
    d = Domain("e, edot in [-1, 1]^2, thesis K, Lambda")
    e, ed = d.var("e", 2, -1, 1), d.var("edot", 2, -1, 1)
    Sx = ed + ca.mtimes(L.Lam, e)
    lhs = 2 * ca.mtimes([e.T, L.K, ed]) - ca.mtimes([Sx.T, L.K, Sx])
    out.append(Inequality("5.17/step", "2 e^T K edot - S^T K S <= -e^T K e - edot^T K edot (the step from (5.16) to (5.17))", lhs, L.quad(e, ed), d, reading="S = edot + Lambda e, thesis K, Lambda"))
    z = ca.vertcat(e, ed)
    Q = _Q(L.K, L.Lam)
    out.append(Identity("5.17-corrected", "2 e^T K edot - S^T K S = [e; edot]^T Q [e; edot], Q = [[-Lambda K Lambda, K - Lambda K], [K - K Lambda, -K]]", lhs, ca.mtimes([z.T, Q, z]), d, reading="exact expansion of S = edot + Lambda e"))
    out.append(Definiteness("5.17-corrected/Q", "Q is negative definite at the thesis gains K = 2 I, Lambda = diag(5, 8)", ca.DM(ca.evalf(Q)), "nd", Domain("thesis gains"), reading="eigenvalues of Q"))
    dg = Domain("diagonal K, Lambda: k_i in [0.01, 20], lambda_i in [0.51, 20]")
    kk, ll = dg.var("k", 2, 0.01, 20), dg.var("lambda", 2, 0.51, 20)
    out.append(Definiteness("5.17-corrected/condition", "Q is negative definite whenever K > 0 and Lambda > I/2 (diagonal gains)", _Q(ca.diag(kk), ca.diag(ll)), "nd", dg, reading="per joint: Q_i = k_i [[-l_i^2, 1 - l_i], [1 - l_i, -1]], det = k_i^2 (2 l_i - 1)"))
    # (5.19)-(5.20)
    L = _Loop("closed-loop box, ahat, etahat >= 0")
    nS, nSr = nrm(L.S), nrm(L.Sr)
    out.append(
        Inequality(
            "5.19",
            "-S^T tau_a1 <= -1/2 ahat S^T S - ahat ||S|| - ahat ||Sr|| ||S|| + 2/3 delta e^{-sigma t}",
            -ca.mtimes(L.S.T, L.tau_a1),
            -0.5 * L.ahat * ca.dot(L.S, L.S) - L.ahat * nS - L.ahat * nSr * nS + 2.0 / 3.0 * L.dexp,
            L.d,
            reading="tau_a1 from the controller Function (5.7), ahat >= 0",
        )
    )
    out.append(
        Inequality(
            "5.20",
            "-S^T tau_a2 <= -S^T Phi Thetahat - etahat ||S^T J^T|| + 1/3 delta e^{-sigma t}",
            -ca.mtimes(L.S.T, L.tau_a2),
            -ca.mtimes([L.S.T, L.Phi, L.Thetahat]) - L.etahat * L.nJS + L.dexp / 3.0,
            L.d,
            reading="tau_a2 from the controller Function (5.8), etahat >= 0",
        )
    )
    # (5.21)-(5.24) along the closed loop
    L = _Loop("closed loop (5.1)+(5.6)-(5.11), thesis gains, Fext free", alpha=True)
    nS, nSr = nrm(L.S), nrm(L.Sr)
    Vdot = derivative(L.V, L.flow())
    at, et = L.alpha - L.ahat, L.eta - L.etahat
    Tt = ca.DM(L.Theta) - L.Thetahat
    Gi = np.linalg.inv(L.Gam)
    out.append(
        LyapunovStep(
            "5.21",
            "Vdot <= -e^T K e - edot^T K edot + atilde (1/2 S^T S + ||Sr|| ||S|| + ||S||) + etatilde ||S^T J^T|| + S^T Phi Thetatilde",
            L.V,
            L.flow(),
            L.quad(L.e, L.edot) + at * (0.5 * ca.dot(L.S, L.S) + nSr * nS + nS) + et * L.nJS + ca.mtimes([L.S.T, L.Phi, Tt]) + L.dexp,
            "<=",
            L.d,
            reading=ra + "; the delta e^{-sigma t} of (5.19)-(5.20) kept on the right",
            constants=L.constants,
        )
    )
    U = L.U()
    adap = -at * L.ahat_dot / L.gamma_a - et * L.etahat_dot / L.gamma_eta
    out.append(
        LyapunovStep(
            "5.22",
            "Udot <= Vdot - atilde ahat_dot/gamma_a - etatilde etahat_dot/gamma_eta + 1/2 Thetahat_dot^T Gamma^-1 Thetatilde",
            U,
            L.flow(),
            Vdot + adap + 0.5 * ca.mtimes([L.Thetahat_dot.T, Gi, Tt]),
            "<=",
            L.d,
            reading=ra + "; Vdot computed by the engine; true alpha, eta, Theta constant",
            constants=L.constants,
        )
    )
    out.append(
        LyapunovStep(
            "5.22-corrected",
            "Udot = Vdot - atilde ahat_dot/gamma_a - etatilde etahat_dot/gamma_eta - Thetatilde^T Gamma^-1 Thetahat_dot",
            U,
            L.flow(),
            Vdot + adap - ca.mtimes([Tt.T, Gi, L.Thetahat_dot]),
            "==",
            L.d,
            reading=ra,
            constants=L.constants,
        )
    )
    z = ca.vertcat(L.e, L.edot)
    Q = _Q(L.K, L.Lam)
    for eid, rhs, st in (
        ("5.23", L.quad(L.e, L.edot) + L.dexp, "Udot <= -e^T K e - edot^T K edot + delta e^{-sigma t}"),
        ("5.23-corrected", ca.mtimes([z.T, Q, z]) + L.dexp, "Udot <= [e; edot]^T Q [e; edot] + delta e^{-sigma t} (Q of 5.17-corrected, ND iff Lambda > I/2)"),
        ("5.24", -ca.mtimes([L.e.T, L.K, L.e]) + L.dexp, "Udot <= -e^T K e + delta e^{-sigma t}"),
    ):
        out.append(LyapunovStep(eid, st, U, L.flow(), rhs, "<=", L.d, reading=ra, constants=L.constants, samples=400, starts=5))
    # Theorem 5.1
    out.append(
        Condition(
            "T5.1/conditions",
            "Theorem 5.1's conditions at the thesis gains: K > 0, Lambda > 0, delta > 0, sigma > 0, gamma_a, gamma_eta > 0, Gamma > 0",
            [
                Cond("min eig K > 0", float(np.min(np.diag(L.K))), ">", 0.0),
                Cond("min eig Lambda > 0", float(np.min(np.diag(L.Lam))), ">", 0.0),
                Cond("delta > 0", L.delta, ">", 0.0),
                Cond("sigma > 0", L.sigma, ">", 0.0),
                Cond("gamma_a > 0", L.gamma_a, ">", 0.0),
                Cond("gamma_eta > 0", L.gamma_eta, ">", 0.0),
                Cond("min eig Gamma > 0", float(np.min(np.diag(L.Gam))), ">", 0.0),
            ],
            reading="gamma_eta = 0.03 (workbench default; not given)",
        )
    )
    dg = Domain("diagonal K, Lambda > 0: k_i, lambda_i in [0.01, 20]")
    kk, ll = dg.var("k", 2, 0.01, 20), dg.var("lambda", 2, 0.01, 20)
    out.append(
        Definiteness(
            "T5.1/sufficiency",
            "K > 0 and Lambda > 0 (the theorem's conditions) make Q of 5.17-corrected negative definite",
            _Q(ca.diag(kk), ca.diag(ll)),
            "nd",
            dg,
            reading="diagonal gains; Q ND is what the corrected proof needs",
        )
    )
    out.append(
        Definiteness(
            "T5.1",
            "Theorem 5.1 at the thesis gains: Udot <= [e; edot]^T Q [e; edot] + delta e^{-sigma t} with Q negative definite (5.23-corrected)",
            ca.DM(ca.evalf(_Q(L.K, L.Lam))),
            "nd",
            Domain("thesis gains"),
            reading="the conclusion the corrected proof supports; the bound itself is claim 5.23-corrected",
        )
    )
    return out


# ---------------------------------------------------------------------------------------
# Theorems 5.2 / 5.3: observers
# ---------------------------------------------------------------------------------------
CHGO = {"lambda": 100.0, "lambda1": 100.0, "L1": 51.0, "L2": 1.0, "L3": 50.0, "L4": 1.0 + 100.0**4}
TVHGO = {"lambda": 100.0, "lambda_max": 100.0, "varsigma": 1.0, "L3": 500.0}


def _err(d, gains=None):
    e1, e2 = d.var("e1", 2, -1, 1), d.var("e2", 2, -1, 1)
    return e1, e2


def _errdyn(e1, e2, L1, L2, L3, L4, zeta=0, phi=0, w=0):
    """(5.30)-(5.31) as printed (scalar gains)."""
    return e2 - L1 * e1 - L2 * e2, -L3 * e1 - L4 * e2 - zeta * phi + w


def _A(L1, L2, L3, L4, n=2):
    I = np.eye(n)
    return np.block([[-L1 * I, (1 - L2) * I], [-L3 * I, -L4 * I]])


def _poles_cond(label, A):
    def f():
        import control as ct

        sys = ct.ss(A, np.zeros((A.shape[0], 1)), np.eye(A.shape[0]), 0)
        p = ct.poles(sys)
        return float(np.max(p.real)), {"poles": sorted(p.real.tolist())}

    return Cond(label, f, "<", 0.0, hurwitz=A)  # equivalent: A Hurwitz (decided exactly: routh-hurwitz certificate)


def _lyap_cond(label, A):
    def f():
        import control as ct

        P = ct.lyap(A.T, np.eye(A.shape[0]))  # A^T P + P A = -I
        w = np.linalg.eigvalsh(0.5 * (P + P.T))
        res = float(np.max(np.abs(A.T @ P + P @ A + np.eye(A.shape[0]))))
        return float(w[0]), {"eig P": w.tolist(), "residual |A^T P + P A + I|": res}

    return Cond(label, f, ">", 0.0, hurwitz=A)  # P > 0 solving A^T P + P A = -I iff A Hurwitz


def _observer_claims():
    out = []
    r = wb.load_robot("thesis-arm")
    ch, tv = observers.chgo(r), observers.tvhgo(r)
    g = CHGO
    # (5.28)-(5.29) signals: position-only?
    d = Domain("observer inputs, thesis CHGO gains")
    x1h, x2h = d.var("x1hat", 2, -PI, PI), d.var("x2hat", 2, -3, 3)
    y, x2, tau = d.var("y", 2, -PI, PI), d.var("x2", 2, -3, 3), d.var("tau", 2, -30, 30)
    for k, v in g.items():
        d.param(k, v)
    pc = ca.DM([g["L1"], g["L2"], g["L3"], g["L4"]])
    o1, o2 = ch(x1h, x2h, y, x2, tau, pc)
    out.append(
        Identity(
            "5.28-5.29/signals",
            "the observer uses position only: d(x1hat_dot, x2hat_dot)/d x2 = 0 (x2 = qd, the velocity)",
            ca.jacobian(ca.vertcat(o1, o2), x2),
            ca.DM.zeros(4, 2),
            d,
            reading="observers.chgo (5.28)-(5.29) as printed, thesis gains",
        )
    )
    d2 = Domain("TVHGO inputs, thesis gains")
    t = d2.var("t", 1, 0, 15)
    x1h, x2h = d2.var("x1hat", 2, -PI, PI), d2.var("x2hat", 2, -3, 3)
    y, x2, tau = d2.var("y", 2, -PI, PI), d2.var("x2", 2, -3, 3), d2.var("tau", 2, -30, 30)
    o1, o2 = tv(t, x1h, x2h, y, x2, tau, ca.DM([TVHGO["lambda"], TVHGO["lambda_max"], TVHGO["varsigma"], TVHGO["L3"]]))
    out.append(
        Identity(
            "5.29/signals-tvhgo",
            "the TVHGO uses position only: d(x1hat_dot, x2hat_dot)/d x2 = 0",
            ca.jacobian(ca.vertcat(o1, o2), x2),
            ca.DM.zeros(4, 2),
            d2,
            reading="observers.tvhgo, thesis gains",
        )
    )
    # (5.27) y = x1: the observer's output injection uses y with gains L1, L3
    d = Domain("observer inputs, thesis CHGO gains")
    x1h, x2h = d.var("x1hat", 2, -PI, PI), d.var("x2hat", 2, -3, 3)
    y, x2, tau = d.var("y", 2, -PI, PI), d.var("x2", 2, -3, 3), d.var("tau", 2, -30, 30)
    o1, o2 = ch(x1h, x2h, y, x2, tau, pc)
    out.append(
        Identity(
            "5.27",
            "y = x1 is injected with gains L1 (5.28) and L3 (5.29): d(x1hat_dot, x2hat_dot)/dy = [L1 I; L3 I]",
            ca.jacobian(ca.vertcat(o1, o2), y),
            ca.vertcat(g["L1"] * ca.DM.eye(2), g["L3"] * ca.DM.eye(2)),
            d,
            reading="observers.chgo; y is the measured position",
        )
    )
    # (5.30)-(5.31) from the observer Function and the true plant
    d = Domain("plant and observer states, thesis CHGO gains, true masses")
    x1, x2 = d.var("x1", 2, -PI, PI), d.var("x2", 2, -3, 3)
    x1h, x2h = d.var("x1hat", 2, -PI, PI), d.var("x2hat", 2, -3, 3)
    tau, F = d.var("tau", 2, -30, 30), d.var("Fext", 3, [-2, 0, -2], [2, 0, 2])
    vals = point_mass_values(r)
    symt, sym = r.symbolic("point-masses"), r.symbolic()
    mt = (1.2 * vals["m1"], 1.2 * vals["m2"], vals["l1"], vals["l2"], vals["g"])
    J = control.force_jacobian(r)(x1)
    x2dot = ca.solve(symt.M(x1, *mt), tau + ca.mtimes(J.T, F) - symt.h(x1, x2, *mt))
    o1, o2 = ch(x1h, x2h, x1, x2, tau, pc)
    e1, e2 = x1 - x1h, x2 - x2h
    Delta = x2dot - ca.solve(sym.M(x1h), tau - sym.h(x1h, x2h))
    out.append(Identity("5.30", "e1dot = e2 - L1 e1 - L2 e2 for the observer (5.28)", x2 - o1, e2 - g["L1"] * e1 - g["L2"] * e2, d, reading="e1 = x1 - x1hat, x1dot = x2 (5.25)", exact=False))
    out.append(
        Identity(
            "5.31",
            "e2dot = -L3 e1 - L4 e2 - zeta phi(e1, e2) + w(t) with -zeta phi + w = M^-1(x1)(tau + J^T Fext - h(x1, x2)) - M0^-1(x1hat)(tau - h0(x1hat, x2hat))",
            x2dot - o2,
            -g["L3"] * e1 - g["L4"] * e2 + Delta,
            d,
            reading="-zeta phi + w read as the whole model mismatch (it depends on x1, x2, tau, Fext, not on (e1, e2) alone)",
            exact=False,
        )
    )
    out.append(Identity("5.25", "x1dot = x2 for x1 = q, x2 = qd: d/dt x1 along the plant == x2", derivative(ca.sum1(x1 * ca.DM([1.0, 2.0])), [(x1, x2)]), ca.dot(ca.DM([1.0, 2.0]), x2), d, reading="checked on the test function x1_1 + 2 x1_2 (the derivative of each component)"))
    out.append(
        Identity(
            "5.26",
            "x2dot = M^-1(x1) [tau + J^T(x1) Fext - h(x1, x2)]: M(x1) x2dot == tau + J^T Fext - h",
            ca.mtimes(symt.M(x1, *mt), x2dot),
            tau + ca.mtimes(J.T, F) - symt.h(x1, x2, *mt),
            d,
            reading="true plant (masses +20 %), Fext = [F1, 0, F2] at the tip",
            exact=False,
        )
    )
    # linearisation of the actual CHGO error dynamics (observer Function, frozen plant state)
    xs = ca.SX.sym("xhat", 4)
    xh1, xh2 = xs[:2], xs[2:]
    q0, v0 = np.array([0.5, 0.0]), np.zeros(2)
    tau0 = np.asarray(sym.g(q0)).ravel()
    od = ca.vertcat(*ch(xh1, xh2, ca.DM(q0), ca.DM(v0), ca.DM(tau0), pc))
    Ae = np.asarray(ca.Function("Ae", [xs], [ca.jacobian(od, xs)])(ca.DM(np.r_[q0, v0])))
    out.append(
        Condition(
            "5.30-5.31/linearised",
            "the actual CHGO error dynamics (observers.chgo, plant frozen at q(0) = [0.5, 0], qd = 0, tau = g0(q)) linearised at e = 0 are Hurwitz",
            [_poles_cond("max Re(pole) < 0 (python-control)", Ae), _lyap_cond("min eig P > 0 (control.lyap)", Ae)],
            reading="A = d(xhat_dot)/d(xhat) at xhat = x: de/dt = xdot - xhat_dot, x frozen",
        )
    )
    # (5.34)-(5.35) Young and V1
    d = Domain("e1, e2 in [-1, 1]^2, lambda in [0.01, 100]")
    e1, e2 = _err(d)
    lam = d.var("lambda", 1, 0.01, 100)
    young = lam / 2 * ca.dot(e1, e1) + ca.dot(e2, e2) / (2 * lam)
    out.append(Inequality("5.34", "e1^T e2 <= lambda/2 e1^T e1 + 1/(2 lambda) e2^T e2", ca.dot(e1, e2), young, d, reading="Young's inequality, lambda > 0"))
    out.append(Inequality("5.41", "e1^T e2 <= lambda/2 e1^T e1 + 1/(2 lambda) e2^T e2 (Theorem 5.3 proof)", ca.dot(e1, e2), young, d, reading="same as (5.34)"))
    L1, L2 = d.var("L1", 1, 0, 200), d.var("L2", 1, 0, 10)
    L3, L4 = d.param("L3", 50.0), d.param("L4", 1e8)
    e1d, _ = _errdyn(e1, e2, L1, L2, L3, L4)
    V1 = 0.5 * ca.dot(e1, e1)
    bound = -(L1 - lam / 2) * ca.dot(e1, e1) - L2 * ca.dot(e1, e2) + ca.dot(e2, e2) / (2 * lam)
    out.append(LyapunovStep("5.35", "V1dot <= -e1^T (L1 - lambda/2) e1 - e1^T L2 e2 + e2^T e2/(2 lambda), V1 = 1/2 e1^T e1", V1, [(e1, e1d)], bound, "<=", d, reading="along (5.30), scalar gains"))
    out.append(LyapunovStep("5.42", "V1dot <= -e1^T (L1 - lambda/2) e1 - e1^T L2 e2 + e2^T e2/(2 lambda) (Theorem 5.3 proof)", V1, [(e1, e1d)], bound, "<=", d, reading="same as (5.35)"))

    # (5.33), (5.36)-(5.38): CHGO Lyapunov analysis at the thesis gains
    def chgo_domain(desc):
        d = Domain(desc)
        for k, v in g.items():
            d.param(k, v)
        e1, e2 = _err(d)
        zeta = d.var("zeta", 1, -1, 1)
        phi = d.var("phi", 2, -1, 1)
        w = d.var("w", 2, -1, 1)
        return d, e1, e2, zeta, phi, w

    d, e1, e2, zeta, phi, w = chgo_domain("error model (5.30)-(5.31), thesis CHGO gains; zeta scalar, phi, w in R^2")
    l1 = g["lambda1"]
    lam = g["lambda"]
    L1, L2, L3, L4 = g["L1"], g["L2"], g["L3"], g["L4"]
    e1d, e2d = _errdyn(e1, e2, L1, L2, L3, L4, zeta, phi, w)
    s = e2 + l1 * e1
    V2 = ca.dot(s, s) / (2 * l1**4)
    zlaw = ca.dot(phi, s) / (2 * l1**4)  # (5.32)
    flow = [(e1, e1d), (e2, e2d), (zeta, zlaw)]
    V = 0.5 * ca.dot(e1, e1) + V2 + 0.5 * zeta**2  # (5.33)
    Vd = derivative(V, flow)
    out.append(
        Identity(
            "5.32",
            "the adaptive law (5.32) zetahat_dot = phi (e2^T + lambda1 e1^T)/(2 lambda1^4) cancels the zeta terms of Vdot: Vdot - Vdot|zeta=0 = 0",
            Vd - ca.substitute(Vd, zeta, ca.SX(0)),
            0,
            d,
            reading="zeta scalar, phi in R^2; the zeta in V (5.33) is the zeta of (5.31)",
        )
    )
    Vdc = derivative(V, [(e1, e1d), (e2, e2d), (zeta, ca.dot(phi, e2 + l1 * e1) / l1**4)])
    out.append(
        Identity(
            "5.32-corrected",
            "zetahat_dot = phi^T (e2 + lambda1 e1)/lambda1^4 (no factor 1/2) cancels the zeta terms of Vdot",
            Vdc - ca.substitute(Vdc, zeta, ca.SX(0)),
            0,
            d,
            reading="zeta scalar, phi in R^2",
        )
    )
    Hv = ca.hessian(V, ca.vertcat(e1, e2))[0]
    out.append(Definiteness("5.33", "V = 1/2 e1^T e1 + 1/(2 lambda1^4) (e2 + lambda1 e1)^T (e2 + lambda1 e1) + 1/2 zeta^T zeta is positive definite in (e1, e2)", Hv, "pd", d, reading="Hessian in (e1, e2), lambda1 = 100"))
    rd = "zeta scalar, phi in R^2: zeta phi; (5.32) read as zetahat_dot = phi^T (e2 + lambda1 e1)/(2 lambda1^4); the zeta in V and in (5.31) are the same quantity"
    out.append(
        LyapunovStep(
            "5.36",
            "V2dot = 1/(2 lambda1^4) (e2 + lambda1 e1)^T e2dot + 1/(2 lambda1^3) (e2 + lambda1 e1)^T e1dot",
            V2,
            flow,
            ca.dot(s, e2d) / (2 * l1**4) + ca.dot(s, e1d) / (2 * l1**3),
            "==",
            d,
            reading="as printed (factor 1/2 kept)",
        )
    )
    out.append(
        LyapunovStep(
            "5.36-corrected",
            "V2dot = 1/lambda1^4 (e2 + lambda1 e1)^T e2dot + 1/lambda1^3 (e2 + lambda1 e1)^T e1dot",
            V2,
            flow,
            ca.dot(s, e2d) / l1**4 + ca.dot(s, e1d) / l1**3,
            "==",
            d,
            reading="chain rule on V2 = ||e2 + lambda1 e1||^2/(2 lambda1^4)",
        )
    )
    e21, e22, e11 = ca.dot(e2, e1), ca.dot(e2, e2), ca.dot(e1, e1)
    exp537 = (
        -(L3 + l1 * L4 + l1 * L1 - l1**2 + l1**2 * L2) * e21 / (2 * l1**4)
        - (L4 - l1 + l1 * L2) * e22 / (2 * l1**4)
        - (L3 + l1 * L1) * e11 / (2 * l1**3)
        - zeta * ca.dot(phi, s) / (2 * l1**4)
        + ca.dot(w, s) / (2 * l1**4)
    )
    out.append(LyapunovStep("5.37", "V2dot = -1/(2 l1^4) e2^T [L3 + l1 L4 + l1 L1 - l1^2 + l1^2 L2] e1 - 1/(2 l1^4) e2^T [L4 - l1 + l1 L2] e2 - 1/(2 l1^3) e1^T [L3 + l1 L1] e1 - ... (l1 = lambda1)", V2, flow, exp537, "==", d, reading=rd))
    out.append(LyapunovStep("5.37-corrected", "V2dot = twice the printed (5.37) expansion", V2, flow, 2 * exp537, "==", d, reading=rd))
    p538 = (
        -(L3 + l1 * L4 + l1 * L1 - l1**2 + l1**2 * L2 + 2 * l1**4 * L2) * e21 / (2 * l1**4)
        - (L4 - l1 + l1 * L2 - l1**4 / lam) * e22 / (2 * l1**4)
        - (L3 + l1 * L1 + 2 * l1**4 * (L1 - lam / 2)) * e11 / (2 * l1**3)
        - zeta * (ca.dot(phi, s) / (2 * l1**4) - zlaw)
        + ca.dot(w, s) / (2 * l1**4)
    )
    out.append(
        LyapunovStep(
            "5.38",
            "Vdot <= -1/(2 l1^4) e2^T [L3 + l1 L4 + l1 L1 - l1^2 + l1^2 L2 + 2 l1^4 L2] e1 - 1/(2 l1^4) e2^T [L4 - l1 + l1 L2 - l1^4/lambda] e2 - 1/(2 l1^3) e1^T [L3 + l1 L1 + 2 l1^4 (L1 - lambda/2)] e1 - zeta [...] + w [...]",
            V,
            flow,
            p538,
            "<=",
            d,
            reading=rd + "; fraction bars as in EQUATIONS.md's best reading",
        )
    )
    # quadratic form of the printed (5.38): coefficients per joint
    c21 = (L3 + l1 * L4 + l1 * L1 - l1**2 + l1**2 * L2 + 2 * l1**4 * L2) / (2 * l1**4)
    c22 = (L4 - l1 + l1 * L2 - l1**4 / lam) / (2 * l1**4)
    c11 = (L3 + l1 * L1 + 2 * l1**4 * (L1 - lam / 2)) / (2 * l1**3)
    Pm = -np.kron(np.array([[c11, c21 / 2], [c21 / 2, c22]]), np.eye(2))
    out.append(Definiteness("5.38/matrix", "the quadratic form on the right of (5.38) (zeta, w terms aside) is negative definite at the thesis gains", ca.DM(Pm), "nd", Domain("thesis CHGO gains"), reading="cross coefficient split symmetrically; per joint, times I2"))
    # corrected: exact Vdot with the law that cancels zeta; its quadratic form
    zlaw_c = ca.dot(phi, s) / l1**4
    flow_c = [(e1, e1d), (e2, e2d), (zeta, zlaw_c)]

    def qform(L1, L2, L3, L4, l1):
        a11 = -L1 - (L3 + l1 * L1) / l1**3
        a22 = (l1 - l1 * L2 - L4) / l1**4
        a12 = (1 - L2) + (l1 * (l1 - l1 * L2 - L4) - (L3 + l1 * L1)) / l1**4
        return a11, a12, a22

    a11, a12, a22 = qform(L1, L2, L3, L4, l1)
    out.append(
        LyapunovStep(
            "5.38-corrected",
            "with zeta_dot = phi^T (e2 + lambda1 e1)/lambda1^4: Vdot = a11 e1^T e1 + a12 e1^T e2 + a22 e2^T e2 + w^T (e2 + lambda1 e1)/lambda1^4 (exact)",
            V,
            flow_c,
            a11 * e11 + a12 * e21 + a22 * e22 + ca.dot(w, s) / l1**4,
            "==",
            d,
            reading="a11 = -L1 - (L3 + l1 L1)/l1^3, a22 = (l1 - l1 L2 - L4)/l1^4, a12 = 1 - L2 + (l1 (l1 - l1 L2 - L4) - L3 - l1 L1)/l1^4",
        )
    )
    out.append(
        Condition(
            "5.38-corrected/condition",
            "the exact quadratic form is negative definite at the thesis CHGO gains: a11 < 0 and a11 a22 - a12^2/4 > 0",
            [Cond("a11 < 0", a11, "<", 0.0), Cond("a11 a22 - a12^2/4 > 0", a11 * a22 - a12**2 / 4, ">", 0.0)],
            reading="per joint 2x2 form [[a11, a12/2], [a12/2, a22]]",
        )
    )
    out.append(
        Definiteness(
            "5.38-corrected/matrix",
            "the exact quadratic form of Vdot (per joint [[a11, a12/2], [a12/2, a22]] x I2) is negative definite at the thesis CHGO gains",
            ca.DM(np.kron(np.array([[a11, a12 / 2], [a12 / 2, a22]]), np.eye(2))),
            "nd",
            Domain("thesis CHGO gains"),
            reading="coefficients of 5.38-corrected",
        )
    )
    b11, b12, b22 = qform(1 + l1**2, L2, L3, L4, l1)
    out.append(
        Condition(
            "5.38-corrected/alternative-gains",
            "with L1 = 1 + lambda1^2 (other gains as in the thesis) the exact quadratic form is negative definite",
            [Cond("a11 < 0", b11, "<", 0.0), Cond("a11 a22 - a12^2/4 > 0", b11 * b22 - b12**2 / 4, ">", 0.0)],
            reading="L1 = 1 + lambda1^2 = 10001, L2 = 1, L3 = 50, L4 = 1 + lambda1^4, lambda1 = 100",
        )
    )
    out.append(
        Condition(
            "T5.2/conditions",
            "L1 >> lambda/2, L2 > 1, L3 > 1, L4 >> lambda1^4 at L1 = 1 + lambda/2, L2 = 1, L3 = 50, L4 = 1 + lambda1^4, lambda = lambda1 = 100",
            [Cond("L1 >> lambda/2", L1, ">>", lam / 2), Cond("L2 > 1", L2, ">", 1.0), Cond("L3 > 1", L3, ">", 1.0), Cond("L4 >> lambda1^4", L4, ">>", l1**4)],
            reading="'>>' read as at least 10 times",
        )
    )
    d0, e1, e2, zeta, phi, w = chgo_domain("error model, thesis CHGO gains, zeta = w = phi = 0 (no disturbance)")
    d0.vars = [v for v in d0.vars if v.name in ("e1", "e2")]
    e1d, e2d = _errdyn(e1, e2, L1, L2, L3, L4)
    s = e2 + l1 * e1
    V0 = 0.5 * ca.dot(e1, e1) + ca.dot(s, s) / (2 * l1**4)
    out.append(LyapunovStep("T5.2", "Theorem 5.2 at the thesis gains: Vdot of (5.33) <= 0 along (5.30)-(5.31) without disturbance", V0, [(e1, e1d), (e2, e2d)], 0, "<=", d0, reading="zeta = 0, w = 0"))
    A = _A(L1, L2, L3, L4)
    out.append(
        Condition(
            "T5.2/linearised",
            "the error model (5.30)-(5.31) (zeta phi = w = 0) is Hurwitz at the thesis gains; control.lyap gives P > 0 with A^T P + P A = -I",
            [_poles_cond("max Re(pole) < 0 (python-control)", A), _lyap_cond("min eig P > 0 (control.lyap)", A)],
            reading="linear in (e1, e2), gains times I2",
        )
    )

    # Theorem 5.3 (time-varying gains)
    tg = TVHGO
    d = Domain("t in [0, 15], thesis TVHGO gains")
    for k, v in tg.items():
        d.param(k, v)
    t = d.var("t", 1, 0, 15)
    lam1 = observers.lambda1(t, tg["lambda_max"], tg["varsigma"])
    out.append(Inequality("5.39/defined", "V of (5.39) is defined for all t >= 0: lambda1(t)^4 > 0 (1/lambda1^4 finite)", 0, lam1**4, d, strict=True, reading="lambda1(t) = lambda_max (1 - e^{-varsigma t}) (5.40)"))
    lam1dot = ca.jacobian(lam1, t)
    vs, lmax = tg["varsigma"], tg["lambda_max"]
    out.append(
        Identity(
            "5.40",
            "lambda1dot = -lambda_max (varsigma (1 - e^{-varsigma t}) - varsigma) = -varsigma lambda1 + varsigma lambda_max",
            ca.vertcat(lam1dot, lam1dot),
            ca.vertcat(-lmax * (vs * (1 - ca.exp(-vs * t)) - vs), -vs * lam1 + vs * lmax),
            d,
            reading="d/dt by the engine",
        )
    )
    L1t, L2t, L3t, L4t = 1 + tg["lambda"] / 2, 1 + lam1, tg["L3"], 1 + lam1**4
    out.append(
        Condition(
            "T5.3/conditions",
            "L1 >> lambda/2, L2 > 1, L3 > 1, L4 >> lambda1(t)^4 for t in [0, 15] at L1 = 1 + lambda/2, L2 = 1 + lambda1(t), L3 = 500, L4 = 1 + lambda1(t)^4",
            [Cond("L1 >> lambda/2", L1t, ">>", tg["lambda"] / 2), Cond("L2 > 1", L2t, ">", 1.0), Cond("L3 > 1", L3t, ">", 1.0), Cond("L4 >> lambda1^4", L4t, ">>", lam1**4)],
            d,
            reading="'>>' read as at least 10 times; every t in [0, 15]",
        )
    )
    frozen = [0.0, 0.01, 0.1, 1.0, 5.0, 15.0]
    conds = []
    for tf in frozen:
        l1f = lmax * (1 - np.exp(-vs * tf))
        conds.append(_poles_cond(f"max Re(pole) < 0 at t = {tf:g} (python-control)", _A(1 + tg["lambda"] / 2, 1 + l1f, tg["L3"], 1 + l1f**4)))
    out.append(Condition("T5.3/frozen", "TVHGO error model (5.30)-(5.31) Hurwitz at frozen times t = 0, 0.01, 0.1, 1, 5, 15", conds, reading="frozen-time linear analysis (not a proof for time-varying systems)"))

    # (5.43)-(5.48): TVHGO proof with generic gains, t > 0
    d = Domain("t in [0.05, 15], gains L1..L4 in boxes, lambda_max = 100, varsigma = 1")
    t = d.var("t", 1, 0.05, 15)
    e1, e2 = _err(d)
    zeta, phi, w = d.var("zeta", 1, -1, 1), d.var("phi", 2, -1, 1), d.var("w", 2, -1, 1)
    L1, L2 = d.var("L1", 1, 1, 100), d.var("L2", 1, 1, 100)
    L3, L4 = d.var("L3", 1, 1, 1000), d.var("L4", 1, 1, 1e8)
    lamY = d.var("lambda", 1, 1, 100)
    lmax, vs = d.param("lambda_max", 100.0), d.param("varsigma", 1.0)
    l1 = observers.lambda1(t, lmax, vs)
    l1dot = -vs * l1 + vs * lmax
    e1d, e2d = _errdyn(e1, e2, L1, L2, L3, L4, zeta, phi, w)
    s = e2 + l1 * e1
    V2 = ca.dot(s, s) / (2 * l1**4)
    e21, e22, e11 = ca.dot(e2, e1), ca.dot(e2, e2), ca.dot(e1, e1)
    out.append(Identity("5.43", "V2 = e2^T e2/(2 l1^4) + 2 l1 e1^T e2/(2 l1^4) + l1^2 e1^T e1/(2 l1^4)", V2, e22 / (2 * l1**4) + 2 * l1 * e21 / (2 * l1**4) + l1**2 * e11 / (2 * l1**4), d, reading="l1 = lambda1(t)"))
    zlaw = ca.dot(e2 / l1**4 + e1 / l1**3, phi)  # Theorem 5.3 adaptive law
    fl = [(e1, e1d), (e2, e2d), (zeta, zlaw)]
    rq = "generic e1dot, e2dot replaced by (5.30)-(5.31); l1 = lambda1(t), l1dot = -varsigma l1 + varsigma lambda_max"
    p544 = (
        0.5 * (l1**4 * 2 * ca.dot(e2, e2d) - e22 * 4 * l1**3 * l1dot) / l1**8
        + (l1**3 * (ca.dot(e1, e2d) + ca.dot(e1d, e2)) - e21 * 3 * l1**2 * l1dot) / l1**6
        + 0.5 * (l1**2 * 2 * ca.dot(e1, e1d) - e11 * 2 * l1 * l1dot) / l1**4
    )
    Vtl = 0.5 * e11 + V2 + 0.5 * zeta**2
    Vdl = derivative(Vtl, fl, t)
    out.append(
        Identity(
            "T5.3/law",
            "the Theorem 5.3 law zeta_dot^T = [e2^T/lambda1^4 + e1^T/lambda1^3] phi cancels the zeta terms of Vdot",
            Vdl - ca.substitute(Vdl, zeta, ca.SX(0)),
            0,
            d,
            reading="zeta scalar, phi in R^2",
        )
    )
    out.append(LyapunovStep("5.44", "V2dot by the quotient rule, term by term", V2, fl, p544, "==", d, t=t, reading=rq))
    p545 = ca.dot(e2 / l1**4 + e1 / l1**3, e2d) + ca.dot(e2 / l1**3 + e1 / l1**2, e1d) - (2 * e22 / l1**5 + 3 * e21 / l1**4 + e11 / l1**3) * l1dot
    out.append(LyapunovStep("5.45", "V2dot = [e2^T/l1^4 + e1^T/l1^3] e2dot + [e2^T/l1^3 + e1^T/l1^2] e1dot - [2 e2^T e2/l1^5 + 3 e1^T e2/l1^4 + e1^T e1/l1^3] l1dot", V2, fl, p545, "==", d, t=t, reading=rq))
    out.append(LyapunovStep("5.46", "(5.45) with e1dot, e2dot, l1dot substituted", V2, fl, p545, "==", d, t=t, reading=rq + " (same expression as (5.45) after substitution)"))
    p547 = (
        -(L3 + l1 * L4 + l1 * L1 + l1**2 * (L2 - 1) + 3 * vs * (lmax - l1)) * e21 / l1**4
        - (L4 + l1 * (L2 - 1) + 2 * vs * (lmax / l1 - 1)) * e22 / l1**4
        - (L3 + l1 * L1 + vs * (lmax - l1)) * e11 / l1**3
        - ca.dot(e2 / l1**4 + e1 / l1**3, zeta * phi - w)
    )
    out.append(LyapunovStep("5.47", "V2dot = -1/l1^4 e2^T (L3 + l1 L4 + l1 L1 + l1^2 (L2 - 1) + 3 vs (lmax - l1)) e1 - 1/l1^4 e2^T [L4 + l1 (L2 - 1) + 2 vs (lmax/l1 - 1)] e2 - 1/l1^3 e1^T (L3 + l1 L1 + vs (lmax - l1)) e1 - [..](zeta phi - w)", V2, fl, p547, "==", d, t=t, reading=rq))
    Vt = 0.5 * e11 + V2 + 0.5 * zeta**2
    p548 = (
        -(L3 + l1 * L4 + l1 * L1 + l1**2 + l1**2 * (L2 - 1) + l1**4 * L2 + 3 * vs * (lmax - l1)) * e21 / l1**4
        - (L4 + l1 * (L2 - 1) - l1**4 / (2 * lamY) + 2 * vs * (lmax / l1 - 1)) * e22 / l1**4
        - (L3 + l1 * L1 + l1**3 * (L1 - lamY / 2) + vs * (lmax - l1)) * e11 / l1**3
        - zeta * (ca.dot(e2 / l1**4 + e1 / l1**3, phi) - zlaw)
        + ca.dot(e2 / l1**4 + e1 / l1**3, w)
    )
    p548c = p548 + l1**2 * e21 / l1**4
    out.append(LyapunovStep("5.48-corrected", "(5.48) without the extra + l1^2 in the e2^T [..] e1 bracket", Vt, fl, p548c, "<=", d, t=t, reading=rq + "; V1dot bounded with (5.41)-(5.42), V2dot exact (5.47)"))
    out.append(LyapunovStep("5.48", "Vdot <= -1/l1^4 e2^T [L3 + l1 L4 + l1 L1 + l1^2 + l1^2 (L2 - 1) + l1^4 L2 + 3 vs (lmax - l1)] e1 - 1/l1^4 e2^T [L4 + l1 (L2 - 1) - l1^4/(2 lambda) + 2 vs (lmax/l1 - 1)] e2 - 1/l1^3 e1^T [L3 + l1 L1 + l1^3 (L1 - lambda/2) + vs (lmax - l1)] e1 - zeta (...) + [...] w", Vt, fl, p548, "<=", d, t=t, reading=rq + "; zeta_dot^T = [e2^T/l1^4 + e1^T/l1^3] phi; reading of the scrambled brackets per EQUATIONS.md"))

    # Theorem 5.3 at the thesis TVHGO gains, no disturbance
    d = Domain("t in [0.05, 15], thesis TVHGO gains, no disturbance")
    for k, v in tg.items():
        d.param(k, v)
    t = d.var("t", 1, 0.05, 15)
    e1, e2 = _err(d)
    l1 = observers.lambda1(t, tg["lambda_max"], tg["varsigma"])
    e1d, e2d = _errdyn(e1, e2, 1 + tg["lambda"] / 2, 1 + l1, tg["L3"], 1 + l1**4)
    s = e2 + l1 * e1
    Vt = 0.5 * ca.dot(e1, e1) + ca.dot(s, s) / (2 * l1**4)
    out.append(LyapunovStep("T5.3", "Theorem 5.3 at the thesis TVHGO gains: Vdot of (5.39) <= 0 along (5.30)-(5.31) without disturbance, t > 0", Vt, [(e1, e1d), (e2, e2d)], 0, "<=", d, t=t, reading="zeta = 0, w = 0; t >= 0.05 (V undefined at t = 0)"))
    return out


# ---------------------------------------------------------------------------------------
# Simulation model (5.49)-(5.52)
# ---------------------------------------------------------------------------------------
def _model_claims():
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("wb_khan_ch3_helpers", Path(__file__).with_name("ch3.py"))
    ch3 = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ch3)
    out = []
    r = wb.load_robot("thesis-arm")
    symt = r.symbolic("point-masses")
    vals = point_mass_values(r)
    d, s = ch3._dom("thesis arm, symbolic masses and lengths", gravity=True)
    args = (s["m1"], s["m2"], s["l1"], s["l2"], s["g"])
    out.append(Identity("5.49", "M0 as printed (lbar^2 = l1^2 + l1^2 + 2 l1 l2 c2) == M of the URDF", ch3._M_printed(s["q"], s["m1"], s["m2"], s["l1"], s["l2"]), symt.M(s["q"], *args), d, reading="as (3.3)"))
    d2 = Domain("nominal thesis values m10 = 2, m20 = 1, l1 = l2 = 0.5")
    q = d2.var("q", 2, -PI, PI)
    for k, v in vals.items():
        d2.param(k, v)
    out.append(Identity("5.49/thesis-values", "M0 as printed == M0 of the URDF at the thesis values (l1 = l2)", ch3._M_printed(q, vals["m1"], vals["m2"], vals["l1"], vals["l2"]), r.symbolic().M(q), d2, reading="the lbar typo is harmless when l1 = l2"))
    for eid, trig in (("5.50", ca.cos), ("5.50-corrected", ca.sin)):
        out.append(Identity(eid, "h0 = m2 l1 l2 [-(2 qd1 qd2 + qd2^2) %s q2; qd1^2 sin q2] + gravity == h of the URDF" % ("cos" if trig is ca.cos else "sin"), ch3._h_printed(s["q"], s["qd"], *args, trig=trig), symt.h(s["q"], s["qd"], *args), d, reading="as (3.20)" if trig is ca.cos else "sin q2"))
    dj = Domain("thesis arm, symbolic lengths")
    q = dj.var("q", 2, -PI, PI)
    l1, l2 = dj.var("l1", 1, 0.1, 2), dj.var("l2", 1, 0.1, 2)
    J = symt.J(q, 1.0, 1.0, l1, l2, 9.8)
    Jp = ca.vertcat(J[0, :], J[2, :])
    q1, q12 = q[0], q[0] + q[1]
    ent = [-l1 * ca.sin(q1) - l2 * ca.sin(q12), l1 * ca.cos(q1) + l2 * ca.cos(q12), -l2 * ca.sin(q12), l2 * ca.cos(q12)]
    out.append(Identity("5.51", "J = [[-l1 s1 - l2 s12, l1 c1 + l2 c12], [-l2 s12, l2 c12]] (extraction order, row-major) == planar J of the URDF", ca.blockcat([[ent[0], ent[1]], [ent[2], ent[3]]]), Jp, dj, reading="as (3.25)"))
    out.append(Identity("5.51-corrected", "J = [[-l1 s1 - l2 s12, -l2 s12], [l1 c1 + l2 c12, l2 c12]] == planar J of the URDF", ca.blockcat([[ent[0], ent[2]], [ent[1], ent[3]]]), Jp, dj, reading="column layout"))
    dp = Domain("thesis values l1 = l2 = 0.5, g = 9.8")
    q, qd = dp.var("q", 2, -PI, PI), dp.var("qd", 2, -3, 3)
    for k in ("l1", "l2", "g"):
        dp.param(k, vals[k])
    Phi = control.phi_function(r)(q, qd)
    g_, L1_, L2_ = vals["g"], vals["l1"], vals["l2"]
    c1, c12, s2 = ca.cos(q[0]), ca.cos(q[0] + q[1]), ca.sin(q[1])
    for eid, trig in (("5.52", ca.cos), ("5.52-corrected", ca.sin)):
        P = ca.blockcat(
            [
                [g_ * L1_ * c1, g_ * L1_ * c1 + g_ * L2_ * c12 - L1_ * L2_ * (2 * qd[0] * qd[1] + qd[1] ** 2) * trig(q[1])],
                [0, L1_ * L2_ * qd[0] ** 2 * s2 + g_ * L2_ * c12],
            ]
        )
        out.append(Identity(eid, "Phi = [[g l1 c1, g l1 c1 + g l2 c12 - l1 l2 (2 qd1 qd2 + qd2^2) %s q2], [0, l1 l2 qd1^2 s2 + g l2 c12]] == dh/d(m1, m2) (control.phi_function)" % ("cos" if trig is ca.cos else "sin"), P, Phi, dp, reading="Theta = [theta_m1, theta_m2]"))
    return out


def claims():
    """The chapter 5 claims, keyed by equation number."""
    return _controller_claims() + _theorem51_claims() + _observer_claims() + _model_claims()
