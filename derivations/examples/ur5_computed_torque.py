"""Example design: UR5, computed torque with a Luenberger observer, 10 % model error.

The true plant's bodies are 10 % heavier than the nominal model the controller and the
observer use (``uncertainty = 0.1``: every body's ten inertial parameters scaled by 1.1);
only the joint positions are measured. The reference is a modest sinusoid about a bent
pose (0.2 rad per joint, 1 rad/s).

- ``design()``: the :class:`workbench.Design` (``workbench simulate --design FILE``,
  ``workbench codegen --design FILE --out DIR``, ``wb.simulate(design())``).
- ``claims()``: (1) the error dynamics ``edd + Kd ed + Kp e = 0`` of the nominal closed loop
  at the design's gains (fed by the true state), for every arm with the UR5's kinematic tree:
  the design's controller law and the plant on ``robot.symbolic("constants")`` (placements,
  inertias and gravity the symbols ``kappa``, at the URDF's values for sampling, drawn at
  random by the identity test, see :mod:`workbench.model.generic`), (2) the observer's linearised estimation-error
  dynamics are Hurwitz at the design's gains along the reference (``workbench check --source FILE``).
"""
import casadi as ca
import numpy as np

import workbench as wb
from workbench.claims import Cond, Condition, Domain, Identity
from workbench.model.bound import bind

__all__ = ["design", "claims"]

OFFSET = [0.0, -1.2, 1.4, -1.6, -1.57, 0.0]
GAINS = {"Kp": 100.0, "Kd": 20.0}


def design():
    return wb.Design(
        "ur5",
        wb.controllers.computed_torque(**GAINS),
        observer=wb.observers.luenberger(),
        reference=wb.references.sinusoid(amplitude=0.2, omega=1.0, offset=OFFSET),
        uncertainty=0.1,
        horizon=5.0,
        name="ur5_computed_torque",
        title="UR5: computed torque + Luenberger observer, 10 % heavier plant",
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

    d = Domain("UR5's kinematic tree: q, qr in [-pi, pi]^6, qd, qrd in [-2, 2]^6, qrdd in [-4, 4]^6; "
               "kappa (placements, inertias, gravity) at the URDF's values for sampling, any value for the identity test; "
               "controller model = plant; design gains")
    d.param("Kp", Kp)
    d.param("Kd", Kd)
    q, qd = d.var("q", n, -np.pi, np.pi), d.var("qd", n, -2, 2)
    qr, qrd, qrdd = d.var("qr", n, -np.pi, np.pi), d.var("qrd", n, -2, 2), d.var("qrdd", n, -4, 4)
    kappa = d.var("kappa", kappa0.size, kappa0, kappa0)
    tau = cl.controller_on(bind(sk, kappa=kappa))(0, q, qd, qr, qrd, qrdd, p, kappa)
    qdd = sk.aba(q, qd, tau, kappa)
    residual = (qrdd - qdd) + Kd * (qrd - qd) + Kp * (qr - q)

    def along_reference():
        """(matrices, points): the observer's error Jacobian at points of the design's reference."""
        import importlib.util
        from pathlib import Path

        spec = importlib.util.spec_from_file_location("wb_example_claims_observers", Path(__file__).with_name("claims_observers.py"))
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        pts = []
        names = cl.outputs.name_out()
        x = np.zeros(cl.nx)
        for t in np.linspace(0.0, d0.horizon, 51):
            o = cl.outputs(t, x, cl.p0)
            qr_, qrd_, qrdd_ = (np.asarray(o[names.index(k)]).ravel() for k in ("qr", "qrd", "qrdd"))
            tau_ = np.asarray(cl.controller_fn(t, qr_, qrd_, qr_, qrd_, qrdd_, p)).ravel()
            pts.append((qr_, qrd_, tau_))
        return mod.linearised_error_matrices(robot, d0.observer, samples=0, points=pts), mod.spectrum_of

    (mats, pts), spectrum_of = along_reference()
    return [
        Identity("ur5_computed_torque/error-dynamics",
                 "edd + Kd ed + Kp e = 0 (nominal plant, true state), for every arm with the UR5's kinematic tree "
                 "(any placements, inertias and gravity; the design's gains)",
                 residual, ca.DM.zeros(n), d,
                 reading="e = qr - q; tau from the design's controller law (cl.controller_on) on the constants model "
                         "robot.symbolic('constants'), the plant the same model",
                 samples=100, starts=1),
        Condition("ur5_computed_torque/observer-Hurwitz",
                  "the Luenberger observer's linearised error dynamics are Hurwitz along the reference",
                  [Cond("max Re eig(dz'/dz) < 0", lambda: spectrum_of(mats, pts), "<", 0.0, hurwitz=mats)],
                  Domain("ur5: 51 points of the reference over the horizon (plus the rest point)"),
                  reading="A = d zdot / d z at z = x = (qr, qrd), tau = the controller's torque there"),
    ]
