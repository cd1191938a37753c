"""Khan (2015), chapter 5: the observers (5.28)-(5.31), (5.40) and the proofs of Theorems 5.2 and 5.3, (5.25)-(5.48).

The printed error model (5.30)-(5.31) with ``zeta`` a scalar, ``phi`` in R^2 and ``w`` in
R^2 free at the point; the observer Functions :func:`khan2015.observers.chgo` / ``tvhgo``
for (5.28)-(5.31). The claims are collected by ``ch5.claims()`` (:mod:`.ch5`).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

import workbench as wb
from workbench.claims import Cond, Condition, Definiteness, Domain, Identity, Inequality, LyapunovStep, derivative
from workbench.claims.linear_conds import lyapunov_cond, poles_cond
from workbench.model.point_masses import point_mass_values

from . import controller as control
from . import observers

PI = np.pi
nrm = control.norm

__all__ = ["CHGO", "TVHGO", "observer_claims"]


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


def observer_claims():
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
            [poles_cond("max Re(pole) < 0 (python-control)", Ae), lyapunov_cond("min eig P > 0 (control.lyap)", Ae)],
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
            [poles_cond("max Re(pole) < 0 (python-control)", A), lyapunov_cond("min eig P > 0 (control.lyap)", A)],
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
        conds.append(poles_cond(f"max Re(pole) < 0 at t = {tf:g} (python-control)", _A(1 + tg["lambda"] / 2, 1 + l1f, tg["L3"], 1 + l1f**4)))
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


