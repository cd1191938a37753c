"""Example design: Franka panda, PD plus gravity compensation on a quintic point-to-point move.

The arm moves from its ready pose ``Q0`` to ``Q1`` over ``[0, 2]`` s (quintic: zero velocity
and acceleration at both ends) and then holds ``Q1``; the plant is the nominal model.

- ``design()``: the :class:`workbench.Design`.
- ``claims()``: (1) for the constant reference after the move, ``V = 1/2 qd^T M qd +
  1/2 e^T Kp e`` has ``Vdot = -qd^T Kd qd`` at the design's gains (the design's own
  ``controller_fn`` law, evaluated on the same model as the plant), for every arm with the
  panda's kinematic tree: the model is ``robot.symbolic("constants")``, whose placements,
  inertias and gravity are the symbols ``kappa`` (a point box at the URDF's values, so that
  sampling uses the panda; the identity test draws ``kappa`` at random and proves a formal
  identity, which float-constant graphs cannot be, see :mod:`workbench.model.generic`);
  (2) the design's reference is at rest at ``Q1`` after ``t1`` (so (1) applies from then on),
  computed from the closed loop's outputs.
"""
import casadi as ca
import numpy as np

import workbench as wb
from workbench.claims import Domain, Identity, LyapunovStep
from workbench.model.bound import bind

__all__ = ["design", "claims"]

Q0 = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
Q1 = [0.4, -0.4, 0.3, -2.0, 0.2, 1.9, 0.5]
T1 = 2.0


def design():
    return wb.Design(
        "panda",
        wb.controllers.pd_gravity(Kp=60.0, Kd=12.0),
        reference=wb.references.quintic(q0=Q0, q1=Q1, t0=0.0, t1=T1),
        horizon=4.0,
        q0=Q0,
        name="panda_pd_gravity",
        title="panda: PD + gravity on a quintic move",
    )


def claims():
    d0 = design()
    cl = d0.closed_loop()
    robot = d0.robot
    n = robot.nv
    p = cl.block_vector("controller")  # the controller's p input: its parameters in declaration order
    gains = cl.block_values("controller")
    Kp, Kd = gains["Kp"], gains["Kd"]
    sk = robot.symbolic("constants")  # placements, inertias, gravity: the symbols kappa
    kappa0 = sk.parameterization.nominal["kappa"]

    d = Domain("panda's kinematic tree: q in Q1 +- 1 rad, qd in [-1.5, 1.5]^7, qr = Q1 constant; "
               "kappa (placements, inertias, gravity) at the URDF's values for sampling, any value for the identity test; "
               "controller model = plant; design gains")
    d.param("Kp", Kp)
    d.param("Kd", Kd)
    q1 = np.asarray(Q1)
    q = d.var("q", n, q1 - 1.0, q1 + 1.0)
    qd = d.var("qd", n, -1.5, 1.5)
    kappa = d.var("kappa", kappa0.size, kappa0, kappa0)
    z = ca.DM.zeros(n)
    tau = cl.controller_on(bind(sk, kappa=kappa))(0, q, qd, ca.DM(q1), z, z, p, kappa)
    qdd = sk.aba(q, qd, tau, kappa)
    e = q1 - q
    V = 0.5 * ca.mtimes([qd.T, sk.M(q, kappa), qd]) + 0.5 * ca.dot(Kp * e, e)

    dt = Domain(f"t in [t1, t1 + 5] = [{T1}, {T1 + 5}] s")
    t = dt.var("t", 1, T1, T1 + 5.0)
    out = cl.outputs(t, ca.DM.zeros(cl.nx), cl.p0)
    names = cl.outputs.name_out()
    qr, qrd, qrdd = (out[names.index(k)] for k in ("qr", "qrd", "qrdd"))
    return [
        LyapunovStep("panda_pd_gravity/Vdot",
                     "Vdot = -qd^T Kd qd for the constant reference Q1, for every arm with the panda's kinematic tree "
                     "(any placements, inertias and gravity; the design's gains)", V, [(q, qd), (qd, qdd)],
                     -ca.dot(Kd * qd, qd), "==", d,
                     reading="e = Q1 - q; tau from the design's controller law (cl.controller_on) on the constants model "
                             "robot.symbolic('constants'), the plant the same model",
                     samples=60, starts=1),
        Identity("panda_pd_gravity/reference-at-rest", "qr = Q1, qrd = qrdd = 0 for t >= t1",
                 ca.vertcat(qr - q1, qrd, qrdd), ca.DM.zeros(3 * n), dt, reading="the design's quintic reference",
                 samples=50, starts=1),
    ]
