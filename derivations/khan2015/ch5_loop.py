"""Khan (2015), chapter 5: the controller (5.4)-(5.11) and the proof of Theorem 5.1, (5.12)-(5.24).

The closed loop of the true plant (thesis arm, masses ``m0 + Theta``, Theta = 20 % of the
nominal ``m10 = 2, m20 = 1``) with the controller
:func:`khan2015.controller.robust_adaptive_controller`, true-state feedback, adaptation laws
(5.9)-(5.11) from that Function's outputs and ``Fext`` free in a box (:class:`_Loop`); the
claims are collected by ``ch5.claims()`` (:mod:`.ch5`), keyed by equation number.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

import workbench as wb
from workbench.claims import Cond, Condition, Definiteness, Domain, Identity, Inequality, LyapunovStep, derivative
from workbench.model.point_masses import point_mass_values

from . import controller as control

PI = np.pi
nrm = control.norm

__all__ = ["controller_claims", "theorem51_claims"]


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
            f = control.robust_adaptive_controller(r)
            # the law (5.4)-(5.11), the closed loop and the mismatch bounds at the point
            control.adaptive_terms(self, d, lambda a, eh, th: f(self.t, self.q, self.qd, self.qr, self.qrd, self.qrdd,
                                                                a, eh, th, ca.DM(p)), alpha)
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


def controller_claims():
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


def theorem51_claims():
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


