"""Claims on domains beyond boxes, with per-claim tolerances (``workbench check --source`` this file).

* a ball, an annulus and a sublevel set {V <= c} (``Domain.ball``, ``.annulus``, ``.sublevel``);
* a box minus a neighbourhood of a point (``Domain.exclude_ball``);
* "Vdot < 0 for x != 0" by homogeneity (``Domain.punctured``): a strict claim that fails
  trivially at x = 0 in a box is proven on the faces of the box instead;
* a per-claim tolerance (``tol=``) for a bound that is true only up to a stated slack.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from workbench.claims import Domain, Inequality, LyapunovStep

__all__ = ["claims"]


def claims():
    out = []
    # ball: |x|^2 <= 1 inside the unit ball (the box [-2, 2]^2 around it)
    d = Domain("x in the unit ball")
    x = d.var("x", 2, -2, 2)
    d.ball(x, 1.0)
    out.append(Inequality("dom/ball", "x1 + x2 <= 1.5 on the unit ball (max sqrt 2)", x[0] + x[1], 1.5, d))
    # annulus: 1/4 <= |x|^2 on 0.5 <= |x| <= 1
    d = Domain("x in the annulus 0.5 <= |x| <= 1")
    x = d.var("x", 2, -1, 1)
    d.annulus(x, 0.5, 1.0)
    out.append(Inequality("dom/annulus", "|x1| + |x2| >= 0.45 on the annulus (min 0.5)", 0.45, ca.fabs(x[0]) + ca.fabs(x[1]), d))
    # sublevel set of V = x1^2 + 4 x2^2: |x2| <= 1/2 there
    d = Domain("sublevel set {x1^2 + 4 x2^2 <= 1}")
    x = d.var("x", 2, -2, 2)
    V = x[0] ** 2 + 4 * x[1] ** 2
    d.sublevel(V, 1.0)
    out.append(Inequality("dom/sublevel", "x2^2 <= 0.2501 on {V <= 1}", x[1] ** 2, 0.2501, d))
    # box minus a neighbourhood of 0: a lower bound that only holds away from the origin
    d = Domain("box minus the ball |x| < 0.1")
    x = d.var("x", 2, -1, 1)
    d.exclude_ball(x, 0.1)
    out.append(Inequality("dom/excluded", "|x|^2 >= 0.0099 outside |x| < 0.1", 0.0099, ca.sumsqr(x), d))
    # strict except at x = 0, by homogeneity: Vdot = -2 x^T x + 2 x1 x2 < 0 for x != 0
    d = Domain("x in [-1, 1]^2 without 0")
    x = d.var("x", 2, -1, 1)
    d.punctured(x)
    A = np.array([[-1.0, 1.0], [0.0, -1.0]])
    out.append(LyapunovStep("dom/punctured", "Vdot < 0 for x != 0 along xdot = A x, V = |x|^2", ca.sumsqr(x), [(x, ca.mtimes(A, x))], 0, "<", d))
    # per-claim tolerance: max sin t = sin 1 = 0.8414709848 on [-1, 1]; a printed bound 0.84147
    # is off by 1e-6: it holds with tol = 1e-6 (relative), and fails with the default 1e-9
    d = Domain("t in [-1, 1]")
    t = d.var("t", 1, -1, 1)
    out.append(Inequality("dom/tolerance", "sin t <= 0.84147 (relative tolerance 1e-6)", ca.sin(t), 0.84147, d, tol=1e-6))
    out.append(Inequality("dom/tolerance-default", "sin t <= 0.84147 (default tolerance 1e-9)", ca.sin(t), 0.84147, d))
    return out
