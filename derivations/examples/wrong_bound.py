"""User derivation example with a deliberately wrong bound (must fail with a counterexample).

Same PD plus gravity compensation loop as ``pd_gravity.py``; the claimed bound
``Vdot <= -qd^T Kd qd - 0.1 e^T e`` is wrong: at ``qd = 0`` the exact derivative is 0
while the bound is negative for every ``e != 0``.
"""
import casadi as ca
import numpy as np

import workbench as wb
from workbench.claims import Domain, LyapunovStep


__all__ = ["claims"]

def claims():
    robot = wb.load_robot("thesis-arm")
    sym = robot.symbolic()
    n = robot.nv
    Kp, Kd = np.diag([30.0] * n), np.diag([5.0] * n)
    d = Domain("thesis arm: q, q_des in [-pi, pi]^2, qd in [-3, 3]^2")
    q = d.var("q", n, -np.pi, np.pi)
    qd = d.var("qd", n, -3, 3)
    qdes = d.var("q_des", n, -np.pi, np.pi)
    e = qdes - q
    tau = sym.g(q) + ca.mtimes(Kp, e) - ca.mtimes(Kd, qd)
    qdd = ca.solve(sym.M(q), tau - sym.h(q, qd))
    V = 0.5 * ca.mtimes([qd.T, sym.M(q), qd]) + 0.5 * ca.mtimes([e.T, Kp, e])
    return [
        LyapunovStep(
            "wrong/bound",
            "Vdot <= -qd^T Kd qd - 0.1 e^T e (wrong: no e term in Vdot)",
            V,
            [(q, qd), (qd, qdd)],
            -ca.mtimes([qd.T, Kd, qd]) - 0.1 * ca.dot(e, e),
            "<=",
            d,
        )
    ]
