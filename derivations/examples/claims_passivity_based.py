"""Stability claims of the library's passivity-based (Slotine-Li non-adaptive) controller.

The law is the library's own (``controllers.passivity_based()`` through
``build_closed_loop(...).controller_fn``, default gains); the plant is the nominal one.
``vr = qrd + Lambda e``, ``s = vr - qd = ed + Lambda e``, ``e = qr - q``.

- ``passivity_based/closed-loop``: ``M sdot + C s + K s = 0``.
- ``passivity_based/Vdot``: ``V = 1/2 s^T M s + e^T Lambda K e`` has
  ``Vdot = -s^T K s + 2 e^T Lambda K ed = -ed^T K ed - e^T Lambda K Lambda e``
  (negative definite in ``(e, ed)``), for any reference.

Run: ``workbench check --source derivations/examples/claims_passivity_based.py``.
"""
import os

import casadi as ca
import numpy as np

import workbench as wb
from workbench.claims import Domain, Identity, LyapunovStep
from workbench.loop.closed_loop import build_closed_loop, forward_dynamics, true_pi
from workbench.components import controllers

ROBOT = os.environ.get("WB_CLAIMS_ROBOT", "thesis-arm")

__all__ = ["claims"]


def claims():
    robot = wb.load_robot(ROBOT)
    n, nb = robot.nv, robot.model.njoints - 1
    cl = build_closed_loop(robot, controllers.passivity_based())
    k = cl.block_values("controller")
    p = cl.block_vector("controller")
    d = Domain(f"{ROBOT}: q, qr in [-pi, pi]^n, qd, qrd in [-2, 2]^n, qrdd in [-4, 4]^n; nominal plant; default gains")
    for nm, v in k.items():
        d.param(nm, v)
    q, qd = d.var("q", n, -np.pi, np.pi), d.var("qd", n, -2, 2)
    qr, qrd, qrdd = d.var("qr", n, -np.pi, np.pi), d.var("qrd", n, -2, 2), d.var("qrdd", n, -4, 4)
    tau = cl.controller_fn(0, q, qd, qr, qrd, qrdd, p)
    qdd = forward_dynamics(robot, q, qd, tau, true_pi(robot, np.zeros(nb)))
    sym = robot.symbolic()
    M, C = sym.M(q), sym.C(q, qd)
    lam, K = np.diag(k["Lambda"]), np.diag(k["K"])
    e, ed = qr - q, qrd - qd
    s = ed + ca.mtimes(lam, e)
    sdot = (qrdd - qdd) + ca.mtimes(lam, ed)
    V = 0.5 * ca.mtimes([s.T, M, s]) + ca.mtimes([e.T, lam @ K, e])
    flow = [(q, qd), (qd, qdd), (qr, qrd), (qrd, qrdd)]
    printed = -ca.mtimes([ed.T, K, ed]) - ca.mtimes([e.T, lam @ K @ lam, e])
    reading = "s = ed + Lambda e, e = qr - q; reference free (qr' = qrd, qrd' = qrdd); nominal plant"
    return [
        Identity("passivity_based/closed-loop", "M sdot + C s + K s = 0", ca.mtimes(M, sdot) + ca.mtimes(C, s) + ca.mtimes(K, s),
                 ca.DM.zeros(n), d, reading=reading, starts=2),
        LyapunovStep("passivity_based/Vdot", "Vdot = -ed^T K ed - e^T Lambda K Lambda e, V = 1/2 s^T M s + e^T Lambda K e",
                     V, flow, printed, "==", d, reading=reading, starts=2),
    ]
