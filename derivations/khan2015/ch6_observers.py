"""Khan (2015), chapter 6: the TVHGO of each arm (6.49)-(6.50) and its analysis (6.46)-(6.70).

The error model (6.51)-(6.52) with ``zeta`` scalar, ``phi, w`` free, per arm (the sum over
arms is termwise); the observer itself is :func:`khan2015.sync.tvhgo_ch6` as printed. The
claims are collected by ``ch6.claims()`` (:mod:`.ch6`), keyed by equation number.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

import workbench as wb
from workbench.claims import Cond, Condition, Definiteness, Domain, Identity, LyapunovStep, derivative
from workbench.claims.linear_conds import poles_cond
from workbench.model.point_masses import point_mass_values

from . import controller as control
from . import observers, sync

PI = np.pi
nrm = control.norm

__all__ = ["TVHGO", "observer_claims"]

#: The TVHGO gains of section 6.8.
TVHGO = {"lambda": 100.0, "lambda_max": 100.0, "varsigma": 1.0, "L3": 500.0}


def _form_metric():
    def f():
        a = wb.run_scenario("ch6-sync", backend="vm", compare_loops=False)
        b = wb.run_scenario("ch6-sync", backend="vm", compare_loops=False, observer_form="5.29")
        dq = float(np.max(np.abs(a.x["q"] - b.x["q"])))
        ev = {"max |q(6.50) - q(5.29)| (rad)": dq,
              "max |q - qhat| (6.50) / (5.29)": [a.summary["max_abs_position_estimation_error"], b.summary["max_abs_position_estimation_error"]],
              "max |qd - qdhat| (6.50) / (5.29)": [a.summary["max_abs_velocity_estimation_error"], b.summary["max_abs_velocity_estimation_error"]],
              "peak |tau| per arm (6.50) / (5.29)": [a.summary["peak_abs_tau_per_arm"], b.summary["peak_abs_tau_per_arm"]]}
        return dq, ev

    return f


# ---------------------------------------------------------------------------------------
# observer (6.46)-(6.70)
# ---------------------------------------------------------------------------------------
def _errdyn(e1, e2, L1, L2, L3, L4, zeta=0, phi=0, w=0):
    """(6.51)-(6.52) as printed (scalar gains)."""
    return e2 - L1 * e1 - L2 * e2, -L3 * e1 - L4 * e2 - zeta * phi + w


def observer_claims():
    out = []
    r = wb.load_robot("thesis-arm")
    obs = sync.tvhgo_ch6(r, "6.50")
    tg = TVHGO
    po = ca.DM([tg["lambda"], tg["lambda_max"], tg["varsigma"], tg["L3"]])
    vals = point_mass_values(r)
    symt, sym = r.symbolic("point-masses"), r.symbolic()
    mt = (1.2 * vals["m1"], 1.2 * vals["m2"], vals["l1"], vals["l2"], vals["g"])
    d = Domain("plant and observer states, section 6.8 TVHGO gains, true masses (+20 %)")
    for k, v in tg.items():
        d.param(k, v)
    t = d.var("t", 1, 0.05, 5)
    x1, x2 = d.var("x1", 2, -PI, PI), d.var("x2", 2, -3, 3)
    x1h, x2h = d.var("x1hat", 2, -PI, PI), d.var("x2hat", 2, -3, 3)
    tau, F = d.var("tau", 2, -50, 50), d.var("Fext", 3, [-4, 0, -4], [4, 0, 4])
    J = control.force_jacobian(r)(x1)
    x2dot = ca.solve(symt.M(x1, *mt), tau + ca.mtimes(J.T, F) - symt.h(x1, x2, *mt))  # (6.47)
    o1, o2 = obs(t, x1h, x2h, x1, x2, tau, po)
    e1, e2 = x1 - x1h, x2 - x2h
    l1 = observers.lambda1(t, tg["lambda_max"], tg["varsigma"])
    L1, L2, L3, L4 = 1 + tg["lambda"] / 2, 1 + l1, tg["L3"], 1 + l1**4
    out.append(Identity("6.49-6.50/signals", "the observer uses the position only: d(x1hat_dot, x2hat_dot)/d x2 = 0 (x2 = qd)",
                        ca.jacobian(ca.vertcat(o1, o2), x2), ca.DM.zeros(4, 2), d, reading="sync.tvhgo_ch6, (6.49)-(6.50) as printed"))
    out.append(Identity("6.51", "e1dot = e2 - L1 e1 - L2 e2 for the observer (6.49)", x2 - o1, e2 - L1 * e1 - L2 * e2, d, exact=False,
                        reading="e1 = x1 - x1hat, x1dot = x2 (6.46)"))
    Delta = x2dot - ca.solve(sym.M(x1h), tau - sym.h(x1h, x2h))  # -zeta phi + w: the model mismatch
    out.append(Identity("6.52", "e2dot = -L3 e1 - L4 e2 - zeta phi + w for the observer (6.50) as printed, -zeta phi + w = M^-1(x1)(tau + J^T F - h) - M0^-1(x1hat)(tau - h0(x1hat, x2hat))",
                        x2dot - o2, -L3 * e1 - L4 * e2 + Delta, d, exact=False,
                        reading="(6.50) puts L3 e1 + L4 e2 inside M0^-1(x1hat)[...]; -zeta phi + w read as the whole model mismatch"))
    out.append(Identity("6.52-corrected", "for (6.50) as printed: e2dot = -M0^-1(x1hat) (L3 e1 + L4 e2) + (-zeta phi + w)",
                        x2dot - o2, -ca.solve(sym.M(x1h), L3 * e1 + L4 * e2) + Delta, d, exact=False,
                        reading="the corrections are filtered by M0^-1(x1hat): (6.51)-(6.52) hold for the (5.29) form, not for (6.50)"))
    out.append(Condition("6.50/simulation", "in the ch6-sync run, (6.50) as printed and the chapter-5 form (5.29) give the same arm motion within 0.01 rad",
                         [Cond("max |q(6.50) - q(5.29)| over arms, joints, t in [0, 5] s (rad)", _form_metric(), "<", 0.01)],
                         reading="two runs of run_scenario('ch6-sync', backend='vm'), loop exact; the evidence lists the estimation errors of both forms"))
    dm = Domain("x1hat in [-pi, pi]^2")
    xq = dm.var("x1hat", 2, -PI, PI)
    out.append(Definiteness("6.50/M0inv", "the gain M0^-1(x1hat) that (6.50) puts on L3 e1 + L4 e2 is symmetric positive definite (the corrections keep their sign)",
                            ca.inv(sym.M(xq)), "pd", dm, reading="nominal M0 of the thesis arm; its eigenvalues scale the effective L3, L4"))
    # linearised error dynamics of (6.50) vs (5.29) at frozen times
    xs = ca.SX.sym("xhat", 4)
    q0, v0 = np.array([0.5, 0.0]), np.zeros(2)
    tau0 = np.asarray(sym.g(q0)).ravel()
    conds = []
    for form in ("6.50", "5.29"):
        f = sync.tvhgo_ch6(r, form)
        for tf in (0.01, 1.0, 5.0):
            od = ca.vertcat(*f(tf, xs[:2], xs[2:], ca.DM(q0), ca.DM(v0), ca.DM(tau0), po))
            A = np.asarray(ca.Function("A", [xs], [ca.jacobian(od, xs)])(ca.DM(np.r_[q0, v0])))
            conds.append(poles_cond(f"({form} form) max Re(pole) < 0 at t = {tf:g}", A))
    out.append(Condition("6.50/linearised", "the TVHGO error dynamics (plant frozen at q = [0.5, 0], qd = 0, tau = g0(q)) linearised at e = 0 are Hurwitz for (6.50) and for (5.29), at t = 0.01, 1, 5",
                         conds, reading="A_e = d(xhat_dot)/d(xhat) (= d(edot)/de with the plant frozen); poles from python-control; frozen-time analysis"))

    # (6.53)-(6.70) error model, generic gains
    d = Domain("t in [0.05, 5], error model (6.51)-(6.52), gains L1..L4 in boxes, lambda_max = 100, varsigma = 1")
    t = d.var("t", 1, 0.05, 5)
    e1, e2 = d.var("e1", 2, -1, 1), d.var("e2", 2, -1, 1)
    zeta, phi, w = d.var("zeta", 1, -1, 1), d.var("phi", 2, -1, 1), d.var("w", 2, -1, 1)
    L1, L2 = d.var("L1", 1, 1, 100), d.var("L2", 1, 1, 100)
    L3, L4 = d.var("L3", 1, 1, 1000), d.var("L4", 1, 1, 1e8)
    lamY = d.var("lambda", 1, 1, 100)
    lmax, vs = d.param("lambda_max", 100.0), d.param("varsigma", 1.0)
    l1 = observers.lambda1(t, lmax, vs)  # (6.54)
    l1dot = ca.jacobian(l1, t)
    out.append(Identity("6.55", "lambda1dot = -lambda_max (varsigma (1 - e^{-varsigma t}) - varsigma)", l1dot, -lmax * (vs * (1 - ca.exp(-vs * t)) - vs), d,
                        reading="d/dt of (6.54) by the engine"))
    out.append(Identity("6.56", "lambda1dot = -varsigma lambda1 + varsigma lambda_max", l1dot, -vs * l1 + vs * lmax, d, reading="d/dt of (6.54)"))
    e1d, e2d = _errdyn(e1, e2, L1, L2, L3, L4, zeta, phi, w)
    s = e2 + l1 * e1
    V1 = 0.5 * ca.dot(e1, e1)  # (6.57)
    V2 = ca.dot(s, s) / (2 * l1**4)  # (6.61)
    V3 = 0.5 * zeta**2  # (6.67)
    zlaw = ca.dot(e2 / l1**4 + e1 / l1**3, phi)  # the law of (6.70)
    fl = [(e1, e1d), (e2, e2d), (zeta, zlaw)]
    rq = "per arm (the sum over i is termwise); l1 = lambda1(t); zeta scalar, phi, w in R^2"
    Hv = ca.hessian(V1 + V2 + V3, ca.vertcat(e1, e2))[0]
    out.append(Definiteness("6.53", "V_i = 1/2 e1^T e1 + 1/(2 lambda1^4) (e2 + lambda1 e1)^T (e2 + lambda1 e1) + 1/2 zeta^T zeta is positive definite in (e1, e2) for t > 0",
                            Hv, "pd", d, reading=rq))
    out.append(LyapunovStep("6.59", "V1dot = e1^T (e2 - L1 e1 - L2 e2)", V1, fl, ca.dot(e1, e2 - L1 * e1 - L2 * e2), "==", d, reading=rq))
    young = lamY / 2 * ca.dot(e1, e1) + ca.dot(e2, e2) / (2 * lamY)
    out.append(LyapunovStep("6.60", "V1dot <= -e1^T (L1 - lambda/2) e1 - e1^T L2 e2 + e2^T e2/(2 lambda)", V1, fl,
                            -(L1 - lamY / 2) * ca.dot(e1, e1) - L2 * ca.dot(e1, e2) + ca.dot(e2, e2) / (2 * lamY), "<=", d, reading=rq + "; Young with lambda > 0"))
    e21, e22, e11 = ca.dot(e2, e1), ca.dot(e2, e2), ca.dot(e1, e1)
    out.append(Identity("6.62", "V2 = e2^T e2/(2 l1^4) + 2 l1 e1^T e2/(2 l1^4) + l1^2 e1^T e1/(2 l1^4)", V2,
                        e22 / (2 * l1**4) + 2 * l1 * e21 / (2 * l1**4) + l1**2 * e11 / (2 * l1**4), d, reading=rq))
    p663 = (0.5 * (l1**4 * 2 * ca.dot(e2, e2d) - e22 * 4 * l1**3 * l1dot) / l1**8
            + (l1**3 * (ca.dot(e1, e2d) + ca.dot(e1d, e2)) - e21 * 3 * l1**2 * l1dot) / l1**6
            + 0.5 * (l1**2 * 2 * ca.dot(e1, e1d) - e11 * 2 * l1 * l1dot) / l1**4)
    out.append(LyapunovStep("6.63", "V2dot by the quotient rule, term by term", V2, fl, p663, "==", d, t=t, reading=rq))
    p664 = ca.dot(e2 / l1**4 + e1 / l1**3, e2d) + ca.dot(e2 / l1**3 + e1 / l1**2, e1d) - (2 * e22 / l1**5 + 3 * e21 / l1**4 + e11 / l1**3) * l1dot
    out.append(LyapunovStep("6.64", "V2dot = [e2^T/l1^4 + e1^T/l1^3] e2dot + [e2^T/l1^3 + e1^T/l1^2] e1dot - [2 e2^T e2/l1^5 + 3 e1^T e2/l1^4 + e1^T e1/l1^3] l1dot",
                            V2, fl, p664, "==", d, t=t, reading=rq))
    p665 = (ca.dot(e2 / l1**4 + e1 / l1**3, -L3 * e1 - L4 * e2 - zeta * phi + w) + ca.dot(e2 / l1**3 + e1 / l1**2, e2 - L1 * e1 - L2 * e2)
            - (2 * e22 / l1**5 + 3 * e21 / l1**4 + e11 / l1**3) * (-vs * l1 + vs * lmax))
    out.append(LyapunovStep("6.65", "(6.64) with e1dot, e2dot (6.51)-(6.52) and lambda1dot (6.56) substituted", V2, fl, p665, "==", d, t=t, reading=rq))
    p666 = (-(L3 + l1 * L4 + l1 * L1 + l1**2 * (L2 - 1) + 3 * vs * (lmax - l1)) * e21 / l1**4
            - (L4 + l1 * (L2 - 1) + 2 * vs * (lmax / l1 - 1)) * e22 / l1**4
            - (L3 + l1 * L1 + vs * (lmax - l1)) * e11 / l1**3
            - ca.dot(e2 / l1**4 + e1 / l1**3, zeta * phi - w))
    out.append(LyapunovStep("6.66", "V2dot = -1/l1^4 e2^T (L3 + l1 L4 + l1 L1 + l1^2 (L2 - 1) + 3 vs (lmax - l1)) e1 - 1/l1^4 e2^T (L4 + l1 (L2 - 1) + 2 vs (lmax/l1 - 1)) e2 - 1/l1^3 e1^T (L3 + l1 L1 + vs (lmax - l1)) e1 - [e2^T/l1^4 + e1^T/l1^3] (zeta phi - w)",
                            V2, fl, p666, "==", d, t=t, reading=rq + "; reading of the scrambled brackets as for (5.47)"))
    out.append(LyapunovStep("6.68", "V3dot = zeta_dot^T zeta", V3, fl, zlaw * zeta, "==", d, t=t, reading=rq))
    Vt = V1 + V2 + V3
    p670 = (-(L3 + l1 * L4 + l1 * L1 + l1**2 + l1**2 * (L2 - 1) + l1**4 * L2 + 3 * vs * (lmax - l1)) * e21 / l1**4
            - (L4 + l1 * (L2 - 1) - l1**4 / (2 * lamY) + 2 * vs * (lmax / l1 - 1)) * e22 / l1**4
            - (L3 + l1 * L1 + l1**3 * (L1 - lamY / 2) + vs * (lmax - l1)) * e11 / l1**3
            - zeta * (ca.dot(e2 / l1**4 + e1 / l1**3, phi) - zlaw)
            + ca.dot(e2 / l1**4 + e1 / l1**3, w))
    out.append(LyapunovStep("6.70", "Vdot <= -1/l1^4 e2^T [L3 + l1 L4 + l1 L1 + l1^2 + l1^2 (L2 - 1) + l1^4 L2 + 3 vs (lmax - l1)] e1 - 1/l1^4 e2^T [L4 + l1 (L2 - 1) - l1^4/(2 lambda) + 2 vs (lmax/l1 - 1)] e2 - 1/l1^3 e1^T [L3 + l1 L1 + l1^3 (L1 - lambda/2) + vs (lmax - l1)] e1 - zeta (...) + (...) w",
                            Vt, fl, p670, "<=", d, t=t, reading=rq + "; zeta_dot^T = [e2^T/l1^4 + e1^T/l1^3] phi"))
    p670c = p670 + l1**2 * e21 / l1**4
    out.append(LyapunovStep("6.70-corrected", "(6.70) without the extra l1^2 in the e2^T [..] e1 bracket (not in (6.66))",
                            Vt, fl, p670c, "<=", d, t=t, reading=rq + "; V1dot bounded by (6.60), V2dot exact (6.66-corrected)"))
    flr = [(e1, e1d), (e2, e2d), (zeta, ca.dot(phi, e2 + l1 * e1) / (2 * l1**4))]
    Vr = derivative(Vt, flr, t)
    out.append(Identity("R6.6", "zeta_dot^T = 1/(2 lambda1^4) phi (e2 + lambda1 e1)^T (Remark 6.6) removes zeta from Vdot: Vdot - Vdot|zeta=0 = 0",
                        Vr - ca.substitute(Vr, zeta, ca.SX(0)), 0, d, reading=rq))
    Vl = derivative(Vt, fl, t)
    out.append(Identity("6.70/law", "the law of (6.70), zeta_dot^T = [e2^T/lambda1^4 + e1^T/lambda1^3] phi, removes zeta from Vdot",
                        Vl - ca.substitute(Vl, zeta, ca.SX(0)), 0, d, reading=rq))

    # at the section 6.8 gains: Remark 6.5 and the negativity the section claims
    d = Domain("t in [0.05, 5], section 6.8 TVHGO gains")
    for k, v in tg.items():
        d.param(k, v)
    t = d.var("t", 1, 0.05, 5)
    l1 = observers.lambda1(t, tg["lambda_max"], tg["varsigma"])
    out.append(Condition("R6.5", "Remark 6.5: L1 >> lambda/2, L2 >> 1, L4 >> lambda1^4 at L1 = 1 + lambda/2, L2 = 1 + lambda1(t), L4 = 1 + lambda1(t)^4, t in [0.05, 5]",
                         [Cond("L1 >> lambda/2", 1 + tg["lambda"] / 2, ">>", tg["lambda"] / 2), Cond("L2 >> 1", 1 + l1, ">>", 1.0),
                          Cond("L4 >> lambda1^4", 1 + l1**4, ">>", l1**4)], d, reading="'>>' read as at least 10 times"))
    e1, e2 = d.var("e1", 2, -1, 1), d.var("e2", 2, -1, 1)
    e1d, e2d = _errdyn(e1, e2, 1 + tg["lambda"] / 2, 1 + l1, tg["L3"], 1 + l1**4)
    s = e2 + l1 * e1
    V0 = 0.5 * ca.dot(e1, e1) + ca.dot(s, s) / (2 * l1**4)
    out.append(LyapunovStep("6.70/negativity", "at the section 6.8 gains the right side of (6.70) is negative: Vdot of (6.53) <= 0 along (6.51)-(6.52) without disturbance, t in [0.05, 5]",
                            V0, [(e1, e1d), (e2, e2d)], 0, "<=", d, t=t, reading="zeta = 0, w = 0 (exact Vdot, not the printed bound)"))
    return out
