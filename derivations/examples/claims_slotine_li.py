"""Stability claims of the library's Slotine-Li adaptive controller (base parameters).

The law is the library's own (``controllers.slotine_li()`` built through
:func:`workbench.loop.closed_loop.build_closed_loop`, its ``controller_fn`` called on symbols at
the default gains). The plant is the pipeline's true plant: every body's ten inertial
parameters scaled, ``pi_b (1 + theta_b)`` (``closed_loop.true_pi``), with ``theta`` a domain
variable; its true base parameters are ``beta = G pi`` (``sym.base.grouping``).

- ``slotine_li/Vdot``: ``V = 1/2 s^T M(q) s + 1/2 btilde^T Gamma^{-1} btilde``,
  ``btilde = thetahat - beta``, has ``Vdot = -s^T K s`` along the closed loop (any reference).
- ``slotine_li/decrease``: hence ``Vdot <= 0``.

Run: ``workbench check --source derivations/examples/claims_slotine_li.py``
(``WB_CLAIMS_ROBOT=...`` for another robot).
"""
import os

import casadi as ca
import numpy as np

import workbench as wb
from workbench.claims import Quadratic, Domain, LyapunovStep
from workbench.loop.closed_loop import build_closed_loop, forward_dynamics, true_pi
from workbench.components import controllers

ROBOT = os.environ.get("WB_CLAIMS_ROBOT", "thesis-arm")

__all__ = ["claims"]


def claims():
    robot = wb.load_robot(ROBOT)
    n, nb = robot.nv, robot.model.njoints - 1
    sym = robot.symbolic()
    base = sym.base
    cl = build_closed_loop(robot, controllers.slotine_li())
    k = cl.block_values("controller")
    p = cl.block_vector("controller")
    beta0 = base.values(sym.pi)

    d = Domain(f"{ROBOT}: q, qr in [-pi, pi]^n, qd, qrd in [-2, 2]^n, qrdd in [-4, 4]^n, "
               f"plant theta in [-0.3, 0.3]^nb, thetahat in beta0 +- (0.5 |beta0| + 0.1); default gains")
    for nm, v in k.items():
        d.param(nm, v)
    q = d.var("q", n, -np.pi, np.pi)
    qd = d.var("qd", n, -2, 2)
    qr = d.var("qr", n, -np.pi, np.pi)
    qrd = d.var("qrd", n, -2, 2)
    qrdd = d.var("qrdd", n, -4, 4)
    theta = d.var("theta", nb, -0.3, 0.3)
    width = 0.5 * np.abs(beta0) + 0.1
    th = d.var("thetahat", base.rank, beta0 - width, beta0 + width)

    tau, th_dot = cl.controller_fn(0, q, qd, qr, qrd, qrdd, th, p)
    pi = true_pi(robot, theta)
    qdd = forward_dynamics(robot, q, qd, tau, pi)
    M = robot.symbolic("inertial").M(q, pi)
    beta = ca.mtimes(ca.DM(base.grouping), pi)
    lam, K, G = np.diag(k["Lambda"]), np.diag(k["K"]), np.diag(k["Gamma"])
    e, ed = qr - q, qrd - qd
    s = ed + ca.mtimes(lam, e)
    bt = th - beta
    V = 0.5 * ca.mtimes([s.T, M, s]) + 0.5 * ca.mtimes([bt.T, ca.DM(np.linalg.inv(G)), bt])
    flow = [(q, qd), (qd, qdd), (th, th_dot), (qr, qrd), (qrd, qrdd)]
    Vdot_printed = -ca.mtimes([s.T, K, s])
    reading = ("s = ed + Lambda e, e = qr - q; the true plant is the pipeline's (theta scales each body); "
               "the reference is free (qr' = qrd, qrd' = qrdd)")
    return [
        LyapunovStep("slotine_li/Vdot", "Vdot = -s^T K s, V = 1/2 s^T M s + 1/2 btilde^T Gamma^-1 btilde", V, flow,
                     Vdot_printed, "==", d, reading=reading, starts=2),
        LyapunovStep("slotine_li/decrease", "Vdot <= 0", V, flow, 0, "<=", d, reading=reading + "; K > 0", starts=2,
                     via=Quadratic(s, K)),
    ]
