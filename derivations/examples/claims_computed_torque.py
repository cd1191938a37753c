"""Stability claims of the library's computed-torque controller (and PD + gravity).

The control laws are the library's own: built through :func:`workbench.loop.closed_loop.build_closed_loop`
and called as its ``controller_fn`` on symbols, at the components' default gains; the plant is
the pipeline's nominal forward dynamics (``closed_loop.forward_dynamics`` with ``theta = 0``).

- ``computed_torque/error-dynamics``: on the nominal plant ``edd + Kd ed + Kp e = 0``
  (``e = qr - q``) for every state and reference.
- ``computed_torque/companion-Hurwitz``: ``A = [[0, I], [-Kp, -Kd]]`` is Hurwitz at the gains.
- ``pd_gravity/Vdot``: for a constant ``qr``, ``V = 1/2 qd^T M qd + 1/2 e^T Kp e`` has
  ``Vdot = -qd^T Kd qd``.

Run: ``workbench check --source derivations/examples/claims_computed_torque.py``; another robot:
``WB_CLAIMS_ROBOT=ur5``.
"""
import os

import casadi as ca
import numpy as np

import workbench as wb
from workbench.claims import Cond, Condition, Domain, Identity, LyapunovStep
from workbench.loop.closed_loop import build_closed_loop, forward_dynamics, true_pi
from workbench.components import controllers

ROBOT = os.environ.get("WB_CLAIMS_ROBOT", "thesis-arm")

__all__ = ["claims", "controller_law"]


def controller_law(robot, controller):
    """``(f, p, gains)``: the component's ``controller_fn``, its default parameter block, and
    ``{name: default}``."""
    cl = build_closed_loop(robot, controller)
    return cl.controller_fn, cl.block_vector("controller"), cl.block_values("controller")


def _state_domain(robot, d, qr_free=True):
    n = robot.nv
    q = d.var("q", n, -np.pi, np.pi)
    qd = d.var("qd", n, -2, 2)
    if not qr_free:
        return q, qd
    return q, qd, d.var("qr", n, -np.pi, np.pi), d.var("qrd", n, -2, 2), d.var("qrdd", n, -4, 4)


def hurwitz(A, what):
    """``(max Re eig(A), evidence)`` for a Condition."""
    ev = np.linalg.eigvals(np.asarray(A, dtype=float))
    return float(np.max(ev.real)), {"matrix": what, "eigenvalues": sorted([f"{z.real:.6g}{z.imag:+.6g}j" for z in ev])}


def claims():
    robot = wb.load_robot(ROBOT)
    n = robot.nv
    nb = robot.model.njoints - 1
    pi0 = true_pi(robot, np.zeros(nb))  # the nominal plant

    # computed torque -------------------------------------------------------
    f, p, k = controller_law(robot, controllers.computed_torque())
    d = Domain(f"{ROBOT}: q, qr in [-pi, pi]^n, qd, qrd in [-2, 2]^n, qrdd in [-4, 4]^n; nominal plant; default gains")
    d.param("Kp", k["Kp"])
    d.param("Kd", k["Kd"])
    q, qd, qr, qrd, qrdd = _state_domain(robot, d)
    tau = f(0, q, qd, qr, qrd, qrdd, p)
    qdd = forward_dynamics(robot, q, qd, tau, pi0)
    e, ed, edd = qr - q, qrd - qd, qrdd - qdd
    Kp, Kd = np.diag(k["Kp"]), np.diag(k["Kd"])
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Kp, -Kd]])
    out = [
        Identity("computed_torque/error-dynamics", "edd + Kd ed + Kp e = 0 on the nominal plant",
                 edd + ca.mtimes(Kd, ed) + ca.mtimes(Kp, e), ca.DM.zeros(n), d,
                 reading="e = qr - q (revolute/prismatic joints); tau from the library's computed_torque()", starts=2),
        Condition("computed_torque/companion-Hurwitz", "A = [[0, I], [-Kp, -Kd]] is Hurwitz",
                  [Cond("max Re eig(A) < 0", lambda: hurwitz(A, "[[0, I], [-Kp, -Kd]]"), "<", 0.0, hurwitz=A)],
                  Domain("computed_torque default gains"), reading="the error (e, ed) obeys d/dt (e, ed) = A (e, ed)"),
    ]

    # PD + gravity, constant reference ----------------------------------------
    f, p, k = controller_law(robot, controllers.pd_gravity())
    d = Domain(f"{ROBOT}: q, qr in [-pi, pi]^n, qd in [-2, 2]^n, qr constant; nominal plant; default gains")
    d.param("Kp", k["Kp"])
    d.param("Kd", k["Kd"])
    q, qd = _state_domain(robot, d, qr_free=False)
    qr = d.var("qr", n, -np.pi, np.pi)
    z = ca.DM.zeros(n)
    tau = f(0, q, qd, qr, z, z, p)
    qdd = forward_dynamics(robot, q, qd, tau, pi0)
    M = robot.symbolic().M(q)
    e = qr - q
    Kp, Kd = np.diag(k["Kp"]), np.diag(k["Kd"])
    V = 0.5 * ca.mtimes([qd.T, M, qd]) + 0.5 * ca.mtimes([e.T, Kp, e])
    out.append(LyapunovStep("pd_gravity/Vdot", "Vdot = -qd^T Kd qd for constant qr", V, [(q, qd), (qd, qdd)],
                            -ca.mtimes([qd.T, Kd, qd]), "==", d, reading="tau from the library's pd_gravity()", starts=2))
    return out
