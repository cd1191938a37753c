"""Khan (2015), chapter 5: controller, proofs of Theorems 5.1-5.3, simulation model, (5.4)-(5.52).

Printed equations are encoded *as printed* (``EQUATIONS.md`` chapter 5 and the raw text);
the engine computes every derivative itself:

* Theorem 5.1: the closed loop of the true plant (thesis arm, masses ``m0 + Theta``, Theta
  = 20 % of the nominal ``m10 = 2, m20 = 1``) with the controller
  :func:`khan2015.controller.robust_adaptive_controller` (the same CasADi Function the
  simulation and code generation use), true-state feedback, adaptation laws (5.9)-(5.11)
  from that Function's outputs, and ``Fext`` free in a box. ``tau_a1`` and ``tau_a2``
  are isolated from the Function: ``tau_a1 = tau - tau|ahat=0``, ``tau_a2 = tau|ahat=0 -
  tau|ahat=etahat=Thetahat=0``.
* Theorems 5.2, 5.3: the printed error model (5.30)-(5.31) with ``zeta`` a scalar,
  ``phi`` in R^2 and ``w`` in R^2 free at the point (their values enter ``Vdot``, their
  derivatives do not); the observer Functions :func:`khan2015.observers.chgo`/``tvhgo``
  for (5.28)-(5.31).

Gains (section 5.6): ``K = 2 I, Lambda = diag(5, 8), delta = 0.2, sigma = 0.1,
gamma_a = 0.03, Gamma = 0.5 I``; ``gamma_eta`` is not given (workbench default 0.03).
CHGO ``L1 = 1 + lambda/2, L2 = 1, L3 = 50, L4 = 1 + lambda1^4, lambda = lambda1 = 100``;
TVHGO ``L2 = 1 + lambda1(t), L3 = 500, L4 = 1 + lambda1(t)^4, lambda_max = 100,
varsigma = 1``.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

import workbench as wb
from workbench.claims import Domain, Identity
from workbench.model.point_masses import point_mass_values

from . import controller as control
from .ch5_loop import controller_claims, theorem51_claims
from .ch5_observers import observer_claims

PI = np.pi

__all__ = ["claims"]


# ---------------------------------------------------------------------------------------
# Simulation model (5.49)-(5.52)
# ---------------------------------------------------------------------------------------
def _model_claims():
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("wb_khan_ch3_helpers", Path(__file__).with_name("ch3.py"))
    ch3 = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ch3)
    out = []
    r = wb.load_robot("thesis-arm")
    symt = r.symbolic("point-masses")
    vals = point_mass_values(r)
    d, s = ch3._dom("thesis arm, symbolic masses and lengths", gravity=True)
    args = (s["m1"], s["m2"], s["l1"], s["l2"], s["g"])
    out.append(Identity("5.49", "M0 as printed (lbar^2 = l1^2 + l1^2 + 2 l1 l2 c2) == M of the URDF", ch3._M_printed(s["q"], s["m1"], s["m2"], s["l1"], s["l2"]), symt.M(s["q"], *args), d, reading="as (3.3)"))
    d2 = Domain("nominal thesis values m10 = 2, m20 = 1, l1 = l2 = 0.5")
    q = d2.var("q", 2, -PI, PI)
    for k, v in vals.items():
        d2.param(k, v)
    out.append(Identity("5.49/thesis-values", "M0 as printed == M0 of the URDF at the thesis values (l1 = l2)", ch3._M_printed(q, vals["m1"], vals["m2"], vals["l1"], vals["l2"]), r.symbolic().M(q), d2, reading="the lbar typo is harmless when l1 = l2"))
    for eid, trig in (("5.50", ca.cos), ("5.50-corrected", ca.sin)):
        out.append(Identity(eid, "h0 = m2 l1 l2 [-(2 qd1 qd2 + qd2^2) %s q2; qd1^2 sin q2] + gravity == h of the URDF" % ("cos" if trig is ca.cos else "sin"), ch3._h_printed(s["q"], s["qd"], *args, trig=trig), symt.h(s["q"], s["qd"], *args), d, reading="as (3.20)" if trig is ca.cos else "sin q2"))
    dj = Domain("thesis arm, symbolic lengths")
    q = dj.var("q", 2, -PI, PI)
    l1, l2 = dj.var("l1", 1, 0.1, 2), dj.var("l2", 1, 0.1, 2)
    J = symt.J(q, 1.0, 1.0, l1, l2, 9.8)
    Jp = ca.vertcat(J[0, :], J[2, :])
    q1, q12 = q[0], q[0] + q[1]
    ent = [-l1 * ca.sin(q1) - l2 * ca.sin(q12), l1 * ca.cos(q1) + l2 * ca.cos(q12), -l2 * ca.sin(q12), l2 * ca.cos(q12)]
    out.append(Identity("5.51", "J = [[-l1 s1 - l2 s12, l1 c1 + l2 c12], [-l2 s12, l2 c12]] (extraction order, row-major) == planar J of the URDF", ca.blockcat([[ent[0], ent[1]], [ent[2], ent[3]]]), Jp, dj, reading="as (3.25)"))
    out.append(Identity("5.51-corrected", "J = [[-l1 s1 - l2 s12, -l2 s12], [l1 c1 + l2 c12, l2 c12]] == planar J of the URDF", ca.blockcat([[ent[0], ent[2]], [ent[1], ent[3]]]), Jp, dj, reading="column layout"))
    dp = Domain("thesis values l1 = l2 = 0.5, g = 9.8")
    q, qd = dp.var("q", 2, -PI, PI), dp.var("qd", 2, -3, 3)
    for k in ("l1", "l2", "g"):
        dp.param(k, vals[k])
    Phi = control.phi_function(r)(q, qd)
    g_, L1_, L2_ = vals["g"], vals["l1"], vals["l2"]
    c1, c12, s2 = ca.cos(q[0]), ca.cos(q[0] + q[1]), ca.sin(q[1])
    for eid, trig in (("5.52", ca.cos), ("5.52-corrected", ca.sin)):
        P = ca.blockcat(
            [
                [g_ * L1_ * c1, g_ * L1_ * c1 + g_ * L2_ * c12 - L1_ * L2_ * (2 * qd[0] * qd[1] + qd[1] ** 2) * trig(q[1])],
                [0, L1_ * L2_ * qd[0] ** 2 * s2 + g_ * L2_ * c12],
            ]
        )
        out.append(Identity(eid, "Phi = [[g l1 c1, g l1 c1 + g l2 c12 - l1 l2 (2 qd1 qd2 + qd2^2) %s q2], [0, l1 l2 qd1^2 s2 + g l2 c12]] == dh/d(m1, m2) (control.phi_function)" % ("cos" if trig is ca.cos else "sin"), P, Phi, dp, reading="Theta = [theta_m1, theta_m2]"))
    return out


def claims():
    """The chapter 5 claims, keyed by equation number: the controller and Theorem 5.1
    (:mod:`.ch5_loop`), the observers and Theorems 5.2, 5.3 (:mod:`.ch5_observers`), the
    simulation model (5.49)-(5.52)."""
    return controller_claims() + theorem51_claims() + observer_claims() + _model_claims()
