"""Khan (2015), chapter 6: synchronization of p arms, Theorem 6.1 (6.18)-(6.45), TVHGO (6.46)-(6.70).

Printed equations are encoded *as printed* (``EQUATIONS.md`` chapter 6 and the raw text);
the engine computes every derivative itself:

* (6.18)-(6.20): three arms (the references' sums over ``j != i``) with free positions,
  velocities and accelerations and a constant coupling table.
* Theorem 6.1 is a sum over arms of one arm's terms (``V = sum_i V_i``, every term of
  (6.31)-(6.44) is per arm; the coupling enters only through ``qr_i, qrd_i, qrdd_i``). The
  claims therefore use one arm -- the thesis arm, true masses ``m0 + Theta`` (Theta = 20 %) --
  with its references ``qr, qrd, qrdd`` free in a box (``qrdd`` is whatever the loop of
  (6.20) resolves to) and the controller :func:`khan2015.sync.arm_controller` ((6.23)-(6.28),
  the same Function the simulation and the C bundle use), true-state feedback as in the
  proof. ``tau_a1 = tau - tau|ahat=0``, ``tau_a2 = tau|ahat=0 - tau|ahat=etahat=Thetahat=0``.
* The observer analysis (6.53)-(6.70) is the error model (6.51)-(6.52) with ``zeta``
  scalar, ``phi, w`` free, per arm (the sum over arms is termwise); the observer itself is
  :func:`khan2015.sync.tvhgo_ch6` (6.49)-(6.50) as printed.

Gains (section 6.8): ``K = 2 I`` read as ``Kd`` (``Kp = Lambda Kd``), ``Lambda = diag(5, 8),
delta = 0.2, sigma = 0.1``, and the chapter-5 ``gamma_a = 0.03, Gamma = 0.5 I``,
``gamma_eta = 0.03`` (not given); TVHGO ``L1 = 1 + lambda/2, L2 = 1 + lambda1(t), L3 = 500,
L4 = 1 + lambda1(t)^4``, ``lambda = lambda_max = 100, varsigma = 1``.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

import workbench as wb
from workbench.claims import Cond, Condition, Definiteness, Domain, Identity, Inequality, LyapunovStep, derivative
from workbench.model.point_masses import point_mass_values

from . import controller as control
from . import sync, sync_loop
from .ch6_observers import observer_claims

PI = np.pi
nrm = control.norm

__all__ = ["claims"]

GAINS = {"Kd": [2.0, 2.0], "Lambda": [5.0, 8.0], "delta": 0.2, "sigma": 0.1, "gamma_a": 0.03, "gamma_eta": 0.03,
         "Gamma": [0.5, 0.5]}


def _pvec(g=GAINS):
    return ca.DM(np.r_[g["Kd"], g["Lambda"], g["delta"], g["sigma"], g["gamma_a"], g["gamma_eta"], g["Gamma"]])


class _Arm:
    """One arm of Theorem 6.1 on a fresh domain (module docstring)."""

    def __init__(self, desc, qdd_free=False, tau_free=False, controller=True, alpha=False):
        self.robot = r = wb.load_robot("thesis-arm")
        g = GAINS
        self.Kd, self.Lam = np.diag(g["Kd"]), np.diag(g["Lambda"])
        self.Kp = self.Lam @ self.Kd  # (6.23): Kp = Lambda Kd
        self.Gam = np.diag(g["Gamma"])
        self.gamma_a, self.gamma_eta, self.delta, self.sigma = g["gamma_a"], g["gamma_eta"], g["delta"], g["sigma"]
        vals = point_mass_values(r)
        self.Theta = 0.2 * np.array([vals["m1"], vals["m2"]])
        d = self.d = Domain(desc)
        for k, v in g.items():
            d.param(k, v)
        d.param("Theta (true)", self.Theta)
        self.t = d.var("t", 1, 0, 5)
        self.q = d.var("q", 2, -PI, PI)
        self.qd = d.var("qd", 2, -3, 3)
        self.qr = d.var("qr", 2, -1, 1)
        self.qrd = d.var("qrd", 2, -1, 1)
        self.qrdd = d.var("qrdd", 2, -2, 2)
        symt = r.symbolic("point-masses")
        mt = (vals["m1"] + self.Theta[0], vals["m2"] + self.Theta[1], vals["l1"], vals["l2"], vals["g"])
        self.M, self.h, self.Mdot = symt.M(self.q, *mt), symt.h(self.q, self.qd, *mt), symt.Mdot(self.q, self.qd, *mt)
        sym = r.symbolic()
        self.M0, self.h0, self.M0dot = sym.M(self.q), sym.h(self.q, self.qd), sym.Mdot(self.q, self.qd)
        self.J = control.force_jacobian(r)(self.q)
        self.Phi = control.phi_function(r)(self.q, self.qd)
        self.eps = self.qr - self.q  # (6.17)
        self.epsd = self.qrd - self.qd
        self.S = self.epsd + ca.mtimes(self.Lam, self.eps)  # (6.21)
        self.Sr = self.qrdd + ca.mtimes(self.Lam, self.epsd)  # (6.22)
        self.dexp = self.delta * ca.exp(-self.sigma * self.t)
        self.flow_ref = [(self.q, self.qd), (self.qr, self.qrd), (self.qrd, self.qrdd)]
        if qdd_free:
            self.qdd = d.var("qdd", 2, -5, 5)
        if tau_free or controller:
            self.F = d.var("Fext", 3, [-4, 0, -4], [4, 0, 4])
        if tau_free:
            self.tau = d.var("tau", 2, -50, 50)
            self.qdd = ca.solve(self.M, self.tau + ca.mtimes(self.J.T, self.F) - self.h)
        if controller:
            f = sync.arm_controller(r)

            def call(a, eh, th):
                tau, _, ad, ed, thd = f(self.t, self.q, self.qd, self.qr, self.qrd, self.qrdd, a, eh, th, _pvec())
                return tau, ad, ed, thd

            # the law, the closed loop qdd (6.14) and the mismatch bounds at the point
            control.adaptive_terms(self, d, call, alpha)
        self.V = ca.mtimes([self.eps.T, ca.DM(self.Kd), self.eps]) + 0.5 * ca.mtimes([self.S.T, self.M, self.S])  # (6.30)

    def flow(self):
        fl = self.flow_ref + [(self.qd, self.qdd)]
        if hasattr(self, "ahat_dot"):
            fl += [(self.ahat, self.ahat_dot), (self.etahat, self.etahat_dot), (self.Thetahat, self.Thetahat_dot)]
        return fl

    def U(self):
        at, et = self.alpha - self.ahat, self.eta - self.etahat
        Tt = ca.DM(self.Theta) - self.Thetahat
        return self.V + at**2 / (2 * self.gamma_a) + et**2 / (2 * self.gamma_eta) + 0.5 * ca.mtimes([Tt.T, np.linalg.inv(self.Gam), Tt])  # (6.29)

    def quad(self, e, ed):
        Kd = ca.DM(self.Kd)
        return -ca.mtimes([e.T, Kd, e]) - ca.mtimes([ed.T, Kd, ed])


def _Q6(Kd, Lam):
    """Matrix of ``2 eps^T Kd epsd - 2 S^T Kp S + S^T (Kp epsd + Kd eps) = z^T Q z``, ``z = [eps; epsd]``.

    With ``S = epsd + Lambda eps``, ``Kp = Lambda Kd`` (diagonal): ``Q = [[Lambda Kd - 2 Lambda^3 Kd,
    (3 - 3 Lambda^2) Kd / 2], [same, -Lambda Kd]]``.
    """
    Kd, Lam = ca.SX(Kd), ca.SX(Lam)
    I = ca.SX.eye(Kd.shape[0])
    L2, L3 = ca.mtimes(Lam, Lam), ca.mtimes([Lam, Lam, Lam])
    off = 0.5 * ca.mtimes(3 * I - 3 * L2, Kd)
    return ca.blockcat([[ca.mtimes(Lam - 2 * L3, Kd), off], [off, -ca.mtimes(Lam, Kd)]])


# ---------------------------------------------------------------------------------------
# references and controller (6.17)-(6.28)
# ---------------------------------------------------------------------------------------
def _reference_claims():
    out = []
    p, n = 3, 2
    d = Domain("three arms, free q, qd, qdd, desired trajectory derivatives; constant coupling table")
    Q = [d.var(f"q{i + 1}", n, -PI, PI) for i in range(p)]
    V = [d.var(f"qd{i + 1}", n, -3, 3) for i in range(p)]
    A = [d.var(f"qdd{i + 1}", n, -5, 5) for i in range(p)]
    Jrk = [d.var(f"qddd{i + 1}", n, -5, 5) for i in range(p)]
    x0, x1, x2, x3 = (d.var(nm, n, -1, 1) for nm in ("qdes", "qdes_d", "qdes_dd", "qdes_ddd"))
    K = sync.coupling_table(p, n, {"kind": "table", "table": [[0, 0.3, 0.8], [0.5, 0, 0.2], [1.1, 0.4, 0]]})
    d.param("K_ij (scalar x I)", K[:, :, 0])
    qr, qrd, qrdd = sync.sync_reference(K, x0, x1, x2, Q, V, A)
    flow = [(Q[i], V[i]) for i in range(p)] + [(V[i], A[i]) for i in range(p)] + [(A[i], Jrk[i]) for i in range(p)]
    flow += [(x0, x1), (x1, x2), (x2, x3)]
    out.append(Identity("6.19", "qrdot_i (6.19) is the time derivative of qr_i (6.18) (Kcp = Kcv, Remark 6.3)",
                        ca.vertcat(*[derivative(ca.dot(ca.DM([1.0, 2.0]), qr[i]), flow) for i in range(p)]),
                        ca.vertcat(*[ca.dot(ca.DM([1.0, 2.0]), qrd[i]) for i in range(p)]), d,
                        reading="checked on the test functions qr_i,1 + 2 qr_i,2; khan2015.sync.sync_reference"))
    out.append(Identity("6.20", "qrdd_i (6.20) is the time derivative of qrdot_i (6.19): the arms' accelerations enter the reference",
                        ca.vertcat(*[derivative(ca.dot(ca.DM([1.0, 2.0]), qrd[i]), flow) for i in range(p)]),
                        ca.vertcat(*[ca.dot(ca.DM([1.0, 2.0]), qrdd[i]) for i in range(p)]), d,
                        reading="Kcv = Kca (Remark 6.3)"))
    # the algebraic loop: is tau affine in the accelerations?
    r = wb.load_robot("thesis-arm")
    f = sync.arm_controller(r)
    dl = Domain("one arm of three: state, references without the acceleration term, accelerations of the arms")
    t = dl.var("t", 1, 0, 5)
    q, qd = dl.var("q", 2, -PI, PI), dl.var("qd", 2, -3, 3)
    qr_, qrd_, s0 = dl.var("qr", 2, -1, 1), dl.var("qrd", 2, -1, 1), dl.var("sigma0", 2, -2, 2)
    ah, eh, th = dl.var("ahat", 1, 0, 5), dl.var("etahat", 1, 0, 5), dl.var("Thetahat", 2, -1, 1)
    a = [dl.var(f"qdd{i + 1}", 2, -20, 20) for i in range(3)]
    Kc = sync.coupling_table(3, 2, 0.5)
    La = sync.laplacian_apply(Kc, a)[0]
    tau = lambda acc: f(t, q, qd, qr_, qrd_, s0 - acc, ah, eh, th, _pvec())[0]  # noqa: E731
    zero = ca.SX.zeros(2, 1)
    lin = tau(zero) + ca.mtimes(ca.substitute(ca.jacobian(tau(La), ca.vertcat(*a)), ca.vertcat(*a), ca.SX.zeros(6, 1)), ca.vertcat(*a))
    out.append(Identity("6.20/loop-affine", "tau_1 of (6.23) with (6.20) is affine in the stacked accelerations: tau(a) = tau(0) + (dtau/da)(0) a",
                        tau(La), lin, dl, exact=False,
                        reading="all-to-all K_ij = 0.5 I, arm 1 of 3; qrdd_1 = sigma0 - sum_j K_1j (qdd_1 - qdd_j); tau_a1 (6.24) holds Sr^T Sr/(||Sr|| ...)"))
    out.append(Condition("6.20/loop-solvable", "the algebraic loop (6.14)+(6.20)+(6.23) (loop 'exact', 4 arms, all-to-all K_ij = 0.5 I) has a solution at a state with ahat = 0.7: max_i |R_i(a)| = 0 is reached",
                         [Cond("smallest max |R(a)| found (N m): Newton (5 steps) + 20 least-squares starts", _loop_search(), "<", 1e-8)],
                         reading="seeded state (seed 20150407: q1 in [0.3, 0.8], q2 in [-0.5, 0.5], qd in [-1, 1], estimate errors 0.01/0.05 rad, ahat = 0.7, etahat = 0.4, t = 1.3 s, "
                                 "Fext on); 'fails' means no solution was found by the search, not a proof that none exists"))
    return out


def _loop_search():
    def f():
        from scipy.optimize import least_squares

        r = wb.load_robot("thesis-arm")
        p, n = 4, 2
        force = {"amplitude": [3.0, 0.0, 2.0], "phase": [0.1, 0.0, 0.4], "omega": [2.0], "t_on": [0.5]}
        sl = sync_loop.build_sync_loop(r, p, coupling=0.5, loop="exact", params={"force": force})
        rng = np.random.default_rng(20150407)
        Q = np.column_stack([rng.uniform(0.3, 0.8, p), rng.uniform(-0.5, 0.5, p)])
        V = rng.uniform(-1, 1, (p, n))
        x0 = sl.initial_state(Q, V, x1hat=Q + 0.01 * rng.normal(size=(p, n)), x2hat=V + 0.05 * rng.normal(size=(p, n)),
                              ahat=0.7, etahat=0.4, Thetahat=[0.1, -0.05])
        t = 1.3
        R = lambda a: np.asarray(sl.residual(t, x0, sl.p0, a)[0]).ravel()  # noqa: E731
        J = lambda a: np.asarray(sl.residual(t, x0, sl.p0, a)[1])  # noqa: E731
        a_newton = np.asarray(sl.loop_solution(t, x0, sl.p0)).ravel()
        best = float(np.max(np.abs(R(a_newton))))
        rs = np.random.default_rng(0)
        starts = [a_newton] + [rs.normal(scale=10 ** rs.uniform(0, 4), size=p * n) for _ in range(19)]
        for a0 in starts:
            sol = least_squares(R, a0, jac=J, xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=200)
            best = min(best, float(np.max(np.abs(R(sol.x)))))
        return best, {"newton_residual": float(np.max(np.abs(R(a_newton)))), "starts": len(starts), "smallest_residual": best}

    return f


def _controller_claims():
    out = []
    L = _Arm("closed-loop box, section 6.8 gains")
    nS, nSr = nrm(L.S), nrm(L.Sr)
    d3 = L.dexp / 3
    ta1 = L.ahat * L.S * (0.5 + L.ahat / (nS * L.ahat + d3) + L.ahat * ca.dot(L.Sr, L.Sr) / (nSr * nS * L.ahat + d3))
    ta2 = ca.mtimes(L.Phi, L.Thetahat) + L.etahat**2 * ca.mtimes(L.J.T, ca.mtimes(L.J, L.S)) / (L.nJS * L.etahat + d3)
    Kp, Kd = ca.DM(L.Kp), ca.DM(L.Kd)
    tau = (L.h0 + ca.mtimes(L.M0, L.Sr) + ca.mtimes(0.5 * L.M0dot + 2 * Kp, L.S) + ta1 + ta2 - ca.mtimes(Kp, L.epsd)
           - ca.mtimes(Kd, L.eps))
    rd = "printed (6.23)-(6.25) re-encoded here; Kd = K = 2 I, Kp = Lambda Kd; J = 3 x 2 linear tip Jacobian"
    out.append(Identity("6.23", "tau = h0 + M0 Sr + (1/2 M0dot + 2 Kp) S + tau_a1 + tau_a2 - Kp epsdot - Kd eps == sync.arm_controller",
                        L.tau, tau, L.d, reading=rd, exact=False))
    out.append(Identity("6.24", "tau_a1 = ahat S [1/2 + ahat/(||S|| ahat + d/3) + ahat Sr^T Sr/(||Sr|| ||S|| ahat + d/3)]",
                        L.tau_a1, ta1, L.d, reading=rd, exact=False))
    out.append(Identity("6.25", "tau_a2 = Phi Thetahat + etahat^2 J^T J S/(||S^T J^T|| etahat + d/3)", L.tau_a2, ta2, L.d,
                        reading=rd, exact=False))
    out.append(Identity("6.26", "ahat_dot = gamma_a ((||Sr|| + 1) ||S|| + 1/2 S^T S)", L.ahat_dot,
                        L.gamma_a * ((nSr + 1) * nS + 0.5 * ca.dot(L.S, L.S)), L.d, reading=rd, exact=False))
    out.append(Identity("6.27", "etahat_dot = gamma_eta ||S^T J^T||", L.etahat_dot, L.gamma_eta * L.nJS, L.d, reading=rd, exact=False))
    out.append(Identity("6.28", "Thetahat_dot = Gamma Phi^T S", L.Thetahat_dot, ca.mtimes(ca.DM(L.Gam), ca.mtimes(L.Phi.T, L.S)),
                        L.d, reading=rd, exact=False))
    out.append(Definiteness("6.23/Kp", "Kp = Lambda Kd is positive definite (Lambda = diag(5, 8), Kd = 2 I)", ca.DM(L.Kp), "pd",
                            Domain("section 6.8 gains"), reading="Kd read as the printed K = 2 I"))
    L = _Arm("generic motion (qdd free)", qdd_free=True, controller=False)
    Sdot = derivative(L.S, L.flow())
    out.append(Identity("6.22", "Sr = qrdd + Lambda epsdot is the Sr of the proof: Sdot = Sr - qdd", Sdot, L.Sr - L.qdd, L.d,
                        reading="qrdd of (6.20), eps = qr - q"))
    return out


# ---------------------------------------------------------------------------------------
# Theorem 6.1 (6.29)-(6.45)
# ---------------------------------------------------------------------------------------
def _theorem61_claims():
    out = []
    L = _Arm("q box, true masses", controller=False)
    d = Domain("q in [-pi, pi]^2, true masses")
    q = d.var("q", 2, -PI, PI)
    vals = point_mass_values(L.robot)
    M = L.robot.symbolic("point-masses").M(q, vals["m1"] + L.Theta[0], vals["m2"] + L.Theta[1], vals["l1"], vals["l2"], vals["g"])
    Lam, Kd = ca.DM(L.Lam), ca.DM(L.Kd)
    Hs = ca.blockcat([[2 * Kd + ca.mtimes([Lam, M, Lam]), ca.mtimes(Lam, M)], [ca.mtimes(M, Lam), M]])
    out.append(Definiteness("6.30", "V_i = eps^T Kd eps + 1/2 S^T M S is positive definite in (eps, epsdot): Hessian PD", Hs, "pd", d,
                            reading="Hessian of V_i in (eps, epsdot) at fixed q"))
    out.append(Definiteness("6.29", "U adds atilde^2/(2 gamma_a) + etatilde^2/(2 gamma_eta) + 1/2 Thetatilde^T Gamma^-1 Thetatilde: PD in the tildes",
                            ca.DM(np.diag([1 / L.gamma_a, 1 / L.gamma_eta, *np.diag(np.linalg.inv(L.Gam))])), "pd",
                            Domain("section 6.8 / 5.6 gains (gamma_eta = 0.03, not given)"), reading="gamma_eta = 0.03 (workbench default)"))
    # (6.31)-(6.33) generic motion
    L = _Arm("generic motion (qdd free), true M", qdd_free=True, controller=False)
    Kd = ca.DM(L.Kd)
    base = 2 * ca.mtimes([L.eps.T, Kd, L.epsd]) + 0.5 * ca.mtimes([L.S.T, L.Mdot, L.S])
    Sdot = L.qrdd - L.qdd + ca.mtimes(L.Lam, L.epsd)
    out.append(LyapunovStep("6.31", "Vdot = epsd^T Kd eps + eps^T Kd epsd + 1/2 Sdot^T M S + 1/2 S^T Mdot S + 1/2 S^T M Sdot", L.V, L.flow(),
                            ca.mtimes([L.epsd.T, Kd, L.eps]) + ca.mtimes([L.eps.T, Kd, L.epsd]) + 0.5 * ca.mtimes([Sdot.T, L.M, L.S])
                            + 0.5 * ca.mtimes([L.S.T, L.Mdot, L.S]) + 0.5 * ca.mtimes([L.S.T, L.M, Sdot]), "==", L.d,
                            reading="Sdot = qrdd - qdd + Lambda epsdot"))
    out.append(LyapunovStep("6.32", "Vdot = 2 eps^T Kd epsd + S^T M Sdot + 1/2 S^T Mdot S", L.V, L.flow(),
                            base + ca.mtimes([L.S.T, L.M, Sdot]), "==", L.d, reading="M symmetric"))
    out.append(LyapunovStep("6.33", "Vdot = 2 eps^T Kd epsd + S^T (M qrdd - M qdd + M Lambda epsd) + 1/2 S^T Mdot S", L.V, L.flow(),
                            base + ca.mtimes(L.S.T, ca.mtimes(L.M, L.qrdd) - ca.mtimes(L.M, L.qdd) + ca.mtimes(L.M, ca.mtimes(L.Lam, L.epsd))),
                            "==", L.d, reading="as printed"))
    L = _Arm("plant (6.14) with tau and Fext free", tau_free=True, controller=False)
    Kd = ca.DM(L.Kd)
    JF = ca.mtimes(L.J.T, L.F)
    out.append(LyapunovStep("6.34", "Vdot = 2 eps^T Kd epsd + S^T (M qrdd + h - tau - J^T Fext + M Lambda epsd + 1/2 Mdot S) along (6.14)",
                            L.V, L.flow(), 2 * ca.mtimes([L.eps.T, Kd, L.epsd]) + ca.mtimes(L.S.T, ca.mtimes(L.M, L.qrdd) + L.h - L.tau - JF
                                                                                           + ca.mtimes(L.M, ca.mtimes(L.Lam, L.epsd)) + 0.5 * ca.mtimes(L.Mdot, L.S)),
                            "==", L.d, reading="M qdd = tau + J^T Fext - h"))
    # (6.35)-(6.38) closed loop
    L = _Arm("closed loop (6.14)+(6.23)-(6.28), section 6.8 gains, Fext free", alpha=True)
    Kd, Kp = ca.DM(L.Kd), ca.DM(L.Kp)
    JF = ca.mtimes(L.J.T, L.F)
    PT = ca.mtimes(L.Phi, ca.DM(L.Theta))
    two = 2 * ca.mtimes([L.eps.T, Kd, L.epsd])
    p635 = two + ca.mtimes(L.S.T, ca.mtimes(L.M, L.qrdd) + L.h - L.h0 - ca.mtimes(L.M0, L.Sr) - ca.mtimes(0.5 * L.M0dot + 2 * Kp, L.S)
                           - L.tau_a1 - L.tau_a2 + ca.mtimes(Kp, L.epsd) + ca.mtimes(Kd, L.eps) - JF
                           + ca.mtimes(L.M, ca.mtimes(L.Lam, L.epsd)) + 0.5 * ca.mtimes(L.Mdot, L.S))
    out.append(LyapunovStep("6.35", "Vdot with tau of (6.23) substituted (as printed)", L.V, L.flow(), p635, "==", L.d,
                            reading="tau_a1, tau_a2 isolated from sync.arm_controller", constants=L.constants))
    rest = 0.5 * ca.mtimes(L.MDdot, L.S) + PT + L.hD - JF - L.tau_a1 - L.tau_a2
    out.append(LyapunovStep("6.36", "Vdot = 2 eps^T Kd epsd - S^T Kp S + S^T (MDelta (qrdd + epsd) + 1/2 MDeltadot S + Phi Theta + hDelta - J^T Fext - tau_a1 - tau_a2)",
                            L.V, L.flow(), two - ca.mtimes([L.S.T, Kp, L.S]) + ca.mtimes(L.S.T, ca.mtimes(L.MD, L.qrdd + L.epsd) + rest),
                            "==", L.d, reading="as printed; MDelta = M - M0, hDelta = h - h0 - Phi Theta", constants=L.constants))
    out.append(LyapunovStep("6.36-corrected", "Vdot = 2 eps^T Kd epsd - 2 S^T Kp S + S^T (Kp epsd + Kd eps) + S^T (MDelta Sr + 1/2 MDeltadot S + Phi Theta + hDelta - J^T Fext - tau_a1 - tau_a2)",
                            L.V, L.flow(), two - 2 * ca.mtimes([L.S.T, Kp, L.S]) + ca.mtimes(L.S.T, ca.mtimes(Kp, L.epsd) + ca.mtimes(Kd, L.eps))
                            + ca.mtimes(L.S.T, ca.mtimes(L.MD, L.Sr) + rest), "==", L.d,
                            reading="the M0dot terms cancel; -2 Kp S + Kp epsd + Kd eps kept as they are", constants=L.constants))
    nS, nSr = nrm(L.S), nrm(L.Sr)
    a = L.alpha
    SPT = ca.mtimes(L.S.T, PT)
    Sta = ca.mtimes(L.S.T, L.tau_a1) + ca.mtimes(L.S.T, L.tau_a2)
    ra = ("alpha (a1 = a2 = a3) = max(||MDelta||_F, ||MDeltadot||_F, ||hDelta||) at the point + alpha_excess >= 0; "
          "eta = ||Fext|| + eta_excess")
    out.append(LyapunovStep("6.37", "Vdot <= -eps^T Kd eps - epsd^T Kd epsd + a1 ||Sr|| ||S|| + 1/2 a2 S^T S + a3 ||S|| + S^T Phi Theta - S^T J^T Fext - S^T tau_a1 - S^T tau_a2",
                            L.V, L.flow(), L.quad(L.eps, L.epsd) + a * nSr * nS + 0.5 * a * ca.dot(L.S, L.S) + a * nS + SPT
                            - ca.mtimes(L.S.T, JF) - Sta, "<=", L.d, reading=ra, constants=L.constants))
    out.append(LyapunovStep("6.38", "Vdot <= -eps^T Kd eps - epsd^T Kd epsd + alpha (1/2 S^T S + ||Sr|| ||S|| + ||S||) + S^T Phi Theta + eta ||S^T J^T|| - S^T tau_a1 - S^T tau_a2",
                            L.V, L.flow(), L.quad(L.eps, L.epsd) + a * (0.5 * ca.dot(L.S, L.S) + nSr * nS + nS) + SPT + L.eta * L.nJS - Sta,
                            "<=", L.d, reading=ra, constants=L.constants))
    # the quadratic part
    d = Domain("eps, epsd in [-1, 1]^2, section 6.8 Kd, Lambda")
    e, ed = d.var("eps", 2, -1, 1), d.var("epsd", 2, -1, 1)
    Lm, Kdm, Kpm = ca.DM(np.diag(GAINS["Lambda"])), ca.DM(np.diag(GAINS["Kd"])), ca.DM(np.diag(GAINS["Lambda"]) @ np.diag(GAINS["Kd"]))
    Sx = ed + ca.mtimes(Lm, e)
    lhs = 2 * ca.mtimes([e.T, Kdm, ed]) - 2 * ca.mtimes([Sx.T, Kpm, Sx]) + ca.mtimes(Sx.T, ca.mtimes(Kpm, ed) + ca.mtimes(Kdm, e))
    quad = -ca.mtimes([e.T, Kdm, e]) - ca.mtimes([ed.T, Kdm, ed])
    out.append(Inequality("6.37/step", "2 eps^T Kd epsd - 2 S^T Kp S + S^T (Kp epsd + Kd eps) <= -eps^T Kd eps - epsd^T Kd epsd (the step (6.36)-corrected -> (6.37))",
                          lhs, quad, d, reading="S = epsd + Lambda eps, Kp = Lambda Kd"))
    out.append(Inequality("6.37/step-as-printed", "2 eps^T Kd epsd - S^T Kp S <= -eps^T Kd eps - epsd^T Kd epsd (the step printed (6.36) -> (6.37))",
                          2 * ca.mtimes([e.T, Kdm, ed]) - ca.mtimes([Sx.T, Kpm, Sx]), quad, d, reading="as printed"))
    z = ca.vertcat(e, ed)
    Q = _Q6(Kdm, Lm)
    out.append(Identity("6.37-corrected", "2 eps^T Kd epsd - 2 S^T Kp S + S^T (Kp epsd + Kd eps) = z^T Q z, Q = [[Lambda Kd - 2 Lambda^3 Kd, 3 (I - Lambda^2) Kd/2], [., -Lambda Kd]]",
                        lhs, ca.mtimes([z.T, Q, z]), d, reading="exact expansion, z = [eps; epsd]"))
    out.append(Definiteness("6.37-corrected/Q", "Q is negative definite at the section 6.8 gains Kd = 2 I, Lambda = diag(5, 8)", ca.DM(ca.evalf(Q)), "nd",
                            Domain("section 6.8 gains"), reading="eigenvalues of Q"))
    dg = Domain("diagonal Kd in [0.01, 20], Lambda in [0.83, 3.6] (per joint det > 0 iff lambda^2 in (7 - sqrt(40), 7 + sqrt(40)))")
    kk, ll = dg.var("kd", 2, 0.01, 20), dg.var("lambda", 2, 0.83, 3.6)
    out.append(Definiteness("6.37-corrected/condition", "Q is negative definite for 0.83 <= lambda_i <= 3.6 (any kd_i > 0)", _Q6(ca.diag(kk), ca.diag(ll)), "nd", dg,
                            reading="per joint Q_i = kd [[l - 2 l^3, 3 (1 - l^2)/2], [3 (1 - l^2)/2, -l]], det = kd^2 (-l^4/4 + 7 l^2/2 - 9/4)"))
    dg2 = Domain("diagonal Kd in [0.01, 20], Lambda in [0.01, 20]")
    kk, ll = dg2.var("kd", 2, 0.01, 20), dg2.var("lambda", 2, 0.01, 20)
    out.append(Definiteness("T6.1/sufficiency", "Kd > 0 and Lambda > 0 (the theorem's hypotheses) make Q negative definite", _Q6(ca.diag(kk), ca.diag(ll)), "nd", dg2,
                            reading="diagonal gains"))
    # (6.39)-(6.40)
    L = _Arm("closed-loop box, ahat, etahat >= 0")
    nS, nSr = nrm(L.S), nrm(L.Sr)
    out.append(Inequality("6.39", "-S^T tau_a1 <= -1/2 ahat S^T S - ahat ||S|| - ahat ||Sr|| ||S|| + 2/3 delta e^{-sigma t}", -ca.mtimes(L.S.T, L.tau_a1),
                          -0.5 * L.ahat * ca.dot(L.S, L.S) - L.ahat * nS - L.ahat * nSr * nS + 2.0 / 3.0 * L.dexp, L.d, reading="tau_a1 of sync.arm_controller, ahat >= 0"))
    out.append(Inequality("6.40", "-S^T tau_a2 <= -S^T Phi Thetahat - etahat ||S^T J^T|| + 1/3 delta e^{-sigma t}", -ca.mtimes(L.S.T, L.tau_a2),
                          -ca.mtimes([L.S.T, L.Phi, L.Thetahat]) - L.etahat * L.nJS + L.dexp / 3.0, L.d, reading="tau_a2 of sync.arm_controller, etahat >= 0"))
    # (6.41) step: (6.38) with (6.39)-(6.40) -> (6.41)
    d = Domain("the quantities of (6.38)-(6.41) as free scalars")
    qf, nS_, nSr_, nJS_ = d.var("quad", 1, -5, 0), d.var("||S||", 1, 0, 3), d.var("||Sr||", 1, 0, 3), d.var("||S^T J^T||", 1, 0, 3)
    al, ah_, et, eh_ = d.var("alpha", 1, 0, 3), d.var("ahat", 1, 0, 3), d.var("eta", 1, 0, 3), d.var("etahat", 1, 0, 3)
    spt, spth, tt = d.var("S^T Phi Theta", 1, -3, 3), d.var("S^T Phi Thetahat", 1, -3, 3), d.var("t", 1, 0, 5)
    de = GAINS["delta"] * ca.exp(-GAINS["sigma"] * tt)
    brk = 0.5 * nS_**2 + nSr_ * nS_ + nS_
    after = qf + al * brk + spt + et * nJS_ - ah_ * brk - spth - eh_ * nJS_ + de  # (6.38) with (6.39), (6.40)
    p641 = qf + (al - ah_) * brk + (et - eh_) * nJS_ + (spt - spth)
    out.append(Inequality("6.41/step", "(6.38) with the bounds (6.39)-(6.40) implies (6.41) (no delta e^{-sigma t} term)", after, p641, d,
                          reading="S^T S = ||S||^2; the two bounds add 2/3 + 1/3 delta e^{-sigma t}"))
    # (6.41)-(6.44) along the closed loop
    L = _Arm("closed loop (6.14)+(6.23)-(6.28), section 6.8 gains, Fext free", alpha=True)
    nS, nSr = nrm(L.S), nrm(L.Sr)
    at, et = L.alpha - L.ahat, L.eta - L.etahat
    Tt = ca.DM(L.Theta) - L.Thetahat
    Gi = np.linalg.inv(L.Gam)
    out.append(LyapunovStep("6.41", "Vdot <= -eps^T Kd eps - epsd^T Kd epsd + atilde (1/2 S^T S + ||Sr|| ||S|| + ||S||) + etatilde ||S^T J^T|| + S^T Phi Thetatilde",
                            L.V, L.flow(), L.quad(L.eps, L.epsd) + at * (0.5 * ca.dot(L.S, L.S) + nSr * nS + nS) + et * L.nJS + ca.mtimes([L.S.T, L.Phi, Tt]),
                            "<=", L.d, reading=ra + "; as printed (no delta term)", constants=L.constants))
    U = L.U()
    Vdot = derivative(L.V, L.flow())
    adap = -at * L.ahat_dot / L.gamma_a - et * L.etahat_dot / L.gamma_eta
    out.append(LyapunovStep("6.42", "Udot = Vdot - atilde ahat_dot/gamma_a - etatilde etahat_dot/gamma_eta - Thetahat_dot^T Gamma^-1 Thetatilde",
                            U, L.flow(), Vdot + adap - ca.mtimes([L.Thetahat_dot.T, Gi, Tt]), "==", L.d, reading=ra, constants=L.constants))
    z = ca.vertcat(L.eps, L.epsd)
    Q = _Q6(ca.DM(L.Kd), ca.DM(L.Lam))
    for eid, rhs, st in (
        ("6.43", L.quad(L.eps, L.epsd) + L.dexp, "Udot <= -eps^T Kd eps - epsd^T Kd epsd + delta e^{-sigma t}"),
        ("6.43-corrected", ca.mtimes([z.T, Q, z]) + L.dexp, "Udot <= z^T Q z + delta e^{-sigma t} (Q of 6.37-corrected)"),
        ("6.44", -ca.mtimes([L.eps.T, ca.DM(L.Kd), L.eps]) + L.dexp, "Udot <= -eps^T Kd eps + delta e^{-sigma t}"),
    ):
        out.append(LyapunovStep(eid, st, U, L.flow(), rhs, "<=", L.d, reading=ra, constants=L.constants, samples=400, starts=5))
    # (6.45): integral of delta e^{-sigma t}
    dq = Domain("T in [0, 20], delta in [0.01, 1], sigma in [0.01, 1]")
    T, de_, sg = dq.var("T", 1, 0, 20), dq.var("delta", 1, 0.01, 1), dq.var("sigma", 1, 0.01, 1)
    # integral_0^T f = F(T) for every T >= 0 iff F' = f and F(0) = 0 (fundamental theorem of calculus): an exact
    # identity of the antiderivative (it replaced a 40-point Gauss-Legendre quadrature, only approximate)
    F = de_ / sg * (1 - ca.exp(-sg * T))
    out.append(Identity("6.45", "integral_0^T delta e^{-sigma t} dt = delta/sigma (1 - e^{-sigma T}) (the constant of (6.45))",
                        ca.vertcat(ca.jacobian(F, T), ca.substitute(F, T, 0)), ca.vertcat(de_ * ca.exp(-sg * T), 0), dq, exact=False,
                        reading="F(T) = delta/sigma (1 - e^{-sigma T}): dF/dT = delta e^{-sigma T} and F(0) = 0 (fundamental theorem of calculus)"))
    # Theorem 6.1
    out.append(Condition("T6.1/conditions", "Theorem 6.1's hypotheses at the section 6.8 gains: Kd, Kp, Lambda > 0, delta, sigma, gamma_a, gamma_eta > 0, Gamma > 0, K_ij >= 0",
                         [Cond("min eig Kd > 0", float(min(GAINS["Kd"])), ">", 0.0),
                          Cond("min eig Kp > 0", float(np.min(np.diag(np.diag(GAINS["Lambda"]) @ np.diag(GAINS["Kd"])))), ">", 0.0),
                          Cond("min eig Lambda > 0", float(min(GAINS["Lambda"])), ">", 0.0), Cond("delta > 0", GAINS["delta"], ">", 0.0),
                          Cond("sigma > 0", GAINS["sigma"], ">", 0.0), Cond("gamma_a > 0", GAINS["gamma_a"], ">", 0.0),
                          Cond("gamma_eta > 0", GAINS["gamma_eta"], ">", 0.0), Cond("min eig Gamma > 0", float(min(GAINS["Gamma"])), ">", 0.0),
                          Cond("min K_ij >= 0 (ch6-sync: K_ij = I/(p - 1))", float(np.min(sync.coupling_table(3, 2, {"kind": "all-to-all", "total": 1.0}))), ">=", 0.0)],
                         reading="Kd = K = 2 I; gamma_eta = 0.03 (not given)"))
    out.append(Definiteness("T6.1", "Theorem 6.1 at the section 6.8 gains: Udot <= z^T Q z + delta e^{-sigma t} with Q negative definite (what the corrected proof needs)",
                            ca.DM(ca.evalf(_Q6(ca.DM(np.diag(GAINS["Kd"])), ca.DM(np.diag(GAINS["Lambda"]))))), "nd", Domain("section 6.8 gains"),
                            reading="the bound itself is claim 6.43-corrected"))
    out.append(Condition("T6.1/simulation", "the ch6-sync run (3 arms, 5 s, loop exact) synchronises: max |q_i - q_j| over the last second < 1e-3 rad and the loop residual < 1e-8",
                         [Cond("max |q_i - q_j|, t in [4, 5] s (rad)", _sim_metric("max_abs_sync_error_last_1s"), "<", 1e-3),
                          Cond("max loop residual of (6.20) (N m)", _sim_metric("max_loop_residual"), "<", 1e-8)],
                         reading="simulation evidence (workbench.run_scenario('ch6-sync', backend='vm')), not a proof"))
    return out


_SIM = {}


def _sim_metric(key):
    def f():
        if "res" not in _SIM:
            _SIM["res"] = wb.run_scenario("ch6-sync", backend="vm", compare_loops=False)
        s = _SIM["res"].summary
        v = s[key]
        val = float(np.max(v)) if isinstance(v, list) else float(v)
        return val, {key: v, "loop": s["loop"], "arms": s["arms"], "peak_abs_tau_per_arm": s["peak_abs_tau_per_arm"]}

    return f


def claims():
    """The chapter 6 claims, keyed by equation number (the observer's, (6.46)-(6.70), from :mod:`.ch6_observers`)."""
    return _reference_claims() + _controller_claims() + _theorem61_claims() + observer_claims()
