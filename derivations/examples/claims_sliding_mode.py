"""Claims of the library's sliding-mode controller with a boundary layer.

The laws are the library's own (``controllers.sliding_mode()`` and ``sliding_mode(scaled=False)``
through ``build_closed_loop(...).controller_fn``, default gains); the plant is the nominal one
(``closed_loop.forward_dynamics`` with ``theta = 0``). ``s = ed + Lambda e``, ``e = qr - q``.

- ``sliding_mode/sdot``: the (default, scaled) law gives ``sdot = -K sat(s/phi)``.
- ``sliding_mode/reaching``: ``s^T sdot <= -eta (||s||_1 - n phi)``, ``eta = min K``: outside
  the boundary layer (``||s||_1 > n phi``) ``s^T sdot < 0`` and ``|s|`` decreases at rate
  ``eta``. Proven by composition (``via=Reduction(s, w, form)``): ``lhs - rhs`` is
  ``sum_i (-K_i w_i sat(w_i/phi_i) + eta |w_i|) - eta n phi`` at ``w = s``, bounded in ``n``
  one-variable problems.
- ``sliding_mode/unscaled``: the unscaled law (``K sat(s/phi)`` added to the torque) gives
  ``M sdot = -K sat(s/phi)``.

Run: ``workbench check --source derivations/examples/claims_sliding_mode.py``.
"""
import os

import casadi as ca
import numpy as np

import workbench as wb
from workbench.claims import Domain, Identity, Inequality, Reduction
from workbench.loop.closed_loop import build_closed_loop, forward_dynamics, true_pi
from workbench.components import controllers

ROBOT = os.environ.get("WB_CLAIMS_ROBOT", "thesis-arm")

__all__ = ["claims"]


def _law(robot, comp):
    cl = build_closed_loop(robot, comp)
    return cl.controller_fn, cl.block_vector("controller"), cl.block_values("controller")


def claims():
    robot = wb.load_robot(ROBOT)
    n, nb = robot.nv, robot.model.njoints - 1
    pi0 = true_pi(robot, np.zeros(nb))
    out = []
    for scaled in (True, False):
        f, p, k = _law(robot, controllers.sliding_mode(scaled=scaled))
        d = Domain(f"{ROBOT}: q, qr in [-pi, pi]^n, qd, qrd in [-2, 2]^n, qrdd in [-4, 4]^n; nominal plant; default gains")
        for nm, v in k.items():
            d.param(nm, v)
        q, qd = d.var("q", n, -np.pi, np.pi), d.var("qd", n, -2, 2)
        qr, qrd, qrdd = d.var("qr", n, -np.pi, np.pi), d.var("qrd", n, -2, 2), d.var("qrdd", n, -4, 4)
        tau = f(0, q, qd, qr, qrd, qrdd, p)
        qdd = forward_dynamics(robot, q, qd, tau, pi0)
        lam, K, phi = (ca.DM(k[nm]) for nm in ("Lambda", "K", "phi"))
        e, ed = qr - q, qrd - qd
        s = ed + lam * e
        sdot = (qrdd - qdd) + lam * ed
        sat = ca.fmin(1, ca.fmax(-1, s / phi))
        if scaled:
            eta = float(np.min(k["K"]))
            out.append(Identity("sliding_mode/sdot", "sdot = -K sat(s/phi) on the nominal plant", sdot, -K * sat, d,
                                reading="s = ed + Lambda e, e = qr - q", starts=2))
            # lhs - rhs is, identically, a function of s alone (sdot = -K sat(s/phi), proven above):
            # proven by composition, the bound part in n independent one-variable problems
            w = ca.SX.sym("w", n)
            form = ca.dot(w, -K * ca.fmin(1, ca.fmax(-1, w / phi))) + eta * (ca.sum1(ca.fabs(w)) - ca.sum1(phi))
            out.append(Inequality("sliding_mode/reaching", "s^T sdot <= -eta (||s||_1 - n phi), eta = min K",
                                  ca.dot(s, sdot), -eta * (ca.sum1(ca.fabs(s)) - ca.sum1(phi)), d,
                                  reading="reaching condition outside the boundary layer ||s||_1 > n phi (nominal plant)",
                                  starts=2, via=Reduction(s, w, form)))
        else:
            M = robot.symbolic().M(q)
            out.append(Identity("sliding_mode/unscaled", "M sdot = -K sat(s/phi) (sliding_mode(scaled=False))",
                                ca.mtimes(M, sdot), -K * sat, d, reading="s = ed + Lambda e, e = qr - q", starts=2))
    return out
