"""User derivation example: PD plus gravity compensation on the thesis arm (by URDF).

Controller ``tau = g(q) + Kp e - Kd qd`` with ``e = q_des - q`` (constant ``q_des``),
candidate ``V = 1/2 qd^T M qd + 1/2 e^T Kp e``. Along the closed loop
``M qdd + h = tau`` the derivative is exactly ``Vdot = -qd^T Kd qd`` (the skew symmetry
of ``Mdot - 2C`` cancels the Coriolis terms), so ``V`` is non-increasing.

Run: ``workbench check --source derivations/examples/pd_gravity.py``. Another robot:
set ``WB_PD_ROBOT=ur5`` (or a URDF path), or change ``ROBOT``.
"""
import casadi as ca
import numpy as np

import workbench as wb
from workbench.claims import Quadratic, Definiteness, Domain, LyapunovStep

import os

ROBOT = os.environ.get("WB_PD_ROBOT", "thesis-arm")


__all__ = ["claims"]

def claims():
    robot = wb.load_robot(ROBOT)
    sym = robot.symbolic()  # URDF's numbers
    n = robot.nv
    Kp, Kd = np.diag([30.0] * n), np.diag([5.0] * n)

    d = Domain(f"{ROBOT}: q, q_des in [-pi, pi]^n, qd in [-3, 3]^n; Kp = 30 I, Kd = 5 I")
    d.param("Kp", np.diag(Kp))
    d.param("Kd", np.diag(Kd))
    q = d.var("q", n, -np.pi, np.pi)
    qd = d.var("qd", n, -3, 3)
    qdes = d.var("q_des", n, -np.pi, np.pi)
    e = qdes - q
    tau = sym.g(q) + ca.mtimes(Kp, e) - ca.mtimes(Kd, qd)
    qdd = ca.solve(sym.M(q), tau - sym.h(q, qd))  # closed loop
    V = 0.5 * ca.mtimes([qd.T, sym.M(q), qd]) + 0.5 * ca.mtimes([e.T, Kp, e])
    flow = [(q, qd), (qd, qdd)]  # q_des constant
    return [
        LyapunovStep(
            "pd/Vdot",
            "Vdot = -qd^T Kd qd along M qdd + h = g + Kp e - Kd qd",
            V,
            flow,
            -ca.mtimes([qd.T, Kd, qd]),
            "==",
            d,
            reading="e = q_des - q, q_des constant",
        ),
        LyapunovStep("pd/decrease", "Vdot <= 0", V, flow, 0, "<=", d, reading="follows from pd/Vdot, Kd > 0",
                     via=Quadratic(qd, Kd)),
        Definiteness("pd/Kd", "Kd is positive definite", ca.DM(Kd), "pd", Domain("gains"), reading=""),
    ]
