"""A design's closed loop linearized about its reference state (rate limits, python-control).

:class:`Linearizer` holds the CasADi Jacobians of one design, :func:`linearizer` the design's
(cached on it), :func:`reference_state` the state ``x_r(t)`` and :func:`linearize` the
``control.StateSpace``; the definitions are in :mod:`workbench.analysis.rates`. (The plant
linearised for observer design is :mod:`workbench.analysis.observer_linearisation`.)
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..errors import WorkbenchError

__all__ = ["Linearizer", "linearizer", "reference_state", "linearize"]


class Linearizer:
    """The casadi Jacobian Functions of one design (built once per design object).

    ``gravity="robot"`` (:mod:`workbench.codegen.limits`): the torque the plant gets is the step's
    command, the law's torque minus the model's :math:`g(q_c)`, plus the robot's own gravity
    compensation :math:`g(y)`, as in a sampled-data run. The other limits are inactive about the
    reference (a small signal inside them) and do not enter the linearization."""

    def __init__(self, design, gravity="model"):
        from ..loop.closed_loop import true_model

        self.design = design
        cl = self.cl = design.closed_loop()
        from ..codegen.discrete import discretize

        dc = self.dc = discretize(design, "euler")  # the law's step (no safety layer: inactive about the reference)
        self.p = design.parameter_values()
        self.pz = dc.p0
        robot = cl.robot
        self.nq, self.nv, self.nz = robot.nq, robot.nv, dc.nz
        self.nzo = sum(s for k, s in dc.z_layout[: len(cl.components["observer"].state_layout)]) \
            if "observer" in cl.components else 0
        lay = [k for k, _ in cl.state_layout]
        want = ["q", "qd"] + [k for k, _ in dc.z_layout]
        if lay != want:
            raise WorkbenchError(f"design {design.name}: rate limits need the closed-loop state (q, qd, observer, "
                                 f"controller states); this one also has {', '.join(k for k in lay if k not in want)}")
        self.npl = self.nq + self.nv
        names = cl.outputs.name_out()
        self.ix = {k: names.index(k) for k in ("tau", "qr", "qrd", "qrdd", "qhat", "qdhat")}
        # the design's Jacobians
        f = dc.f
        t, z = ca.SX.sym("t"), ca.SX.sym("z", self.nz)
        y, yd, tau = ca.SX.sym("y", self.nq), ca.SX.sym("yd", self.nv), ca.SX.sym("tau", self.nv)
        qr, qrd, qrdd = ca.SX.sym("qr", self.nq), ca.SX.sym("qrd", self.nv), ca.SX.sym("qrdd", self.nv)
        pz = ca.SX.sym("p", dc.p0.size)
        zd = f(t, z, y, yd, tau, qr, qrd, qrdd, pz)
        self.f_jac = ca.Function("f_jac", [t, z, y, yd, tau, qr, qrd, qrdd, pz],
                                 [ca.jacobian(zd, v) for v in (z, y, yd, tau)])
        tk = dc.function(0.0, t, y, yd, qr, qrd, qrdd, z, pz)[0]
        self.gravity = gravity
        if gravity == "robot":  # the command excludes g(q_c); the robot adds g(y)
            g = robot.symbolic().g
            tk = tk - g(dc.estimates(t, z, y, yd, pz)[0]) + g(y)
        self.tau_jac = ca.Function("tau_jac", [t, y, yd, qr, qrd, qrdd, z, pz],
                                   [ca.jacobian(tk, v) for v in (z, y, yd)])
        qc, qdc = dc.estimates(t, z, y, yd, pz)
        self.est_jac = ca.Function("est_jac", [t, z, y, yd, pz], [ca.jacobian(qdc, z), ca.jacobian(qdc, y)])
        X, P = ca.SX.sym("x", cl.nx), ca.SX.sym("p", cl.np)
        tau_cl = cl.outputs(t, X, P)[self.ix["tau"]]
        self.tau_x = ca.Function("tau_x", [t, X, P], [ca.jacobian(tau_cl, X)])
        sl = cl.param_slices()
        q = ca.SX.sym("q", self.nq)
        theta = P[sl["plant.theta"]]
        payload = P[sl["plant.payload"]] if "plant.payload" in sl else None
        probot = cl.plant_robot if cl.plant_robot is not None else robot
        if "plant.dpi" in sl:  # an identified region's plant: (1 + theta) pi + dpi (workbench.loop.plant)
            from ..loop.plant import true_pi

            Mq = probot.symbolic("inertial").M(q, true_pi(probot, theta, payload) + P[sl["plant.dpi"]])
            if "plant.armature" in sl:  # the region's armature replaces the plant robot's (loop.plant)
                Mq = Mq + ca.diag(P[sl["plant.armature"]] - ca.DM(probot.drive.armature))
        else:
            M, _ = true_model(probot, theta, payload)  # the true plant's
            Mq = M(q)
        self.M_true = ca.Function("M_true", [q, P], [Mq])
        # the estimation and configuration errors as functions of x (linearize)
        from ..loop.closed_loop import difference

        o = cl.outputs(t, X, P)
        xs = {k: X[s] for k, s in cl.state_slices().items()}
        err = [difference(robot, xs["q"], o[self.ix["qr"]])]
        if "observer" in cl.components:
            err += [difference(robot, o[self.ix["qhat"]], xs["q"]), xs["qd"] - o[self.ix["qdhat"]]]
        self.err_jac = ca.Function("err_jac", [t, X, P], [ca.jacobian(ca.vertcat(*err), X)])

    # ------------------------------------------------------------------
    def reference(self, t):
        o = self.cl.outputs(t, np.zeros(self.cl.nx), self.p)
        return tuple(np.asarray(o[self.ix[k]], dtype=float).ravel() for k in ("qr", "qrd", "qrdd"))

    def reference_state(self, t):
        cl, d = self.cl, self.design
        qr, qrd, _ = self.reference(t)
        states = {k: v for k, v in d.initial.items() if not k.endswith("_offset")}
        vals = cl.unpack_params(self.p)
        rc = cl.components["controller"]
        if rc.component.truth is not None:
            states.update({k: v for k, v in rc.component.truth(d.robot, vals["plant"]).items()
                           if k in dict(rc.state_layout)})
        return cl.initial_state(qr, qrd, states, where=f"design {d.name}: reference state")

    def at(self, t, x=None):
        """Every matrix of the frozen linearization at sample ``t`` (about ``x``, default x_r(t))."""
        x = self.reference_state(t) if x is None else np.asarray(x, dtype=float)
        qr, qrd, qrdd = self.reference(t)
        npl = self.npl
        q, qd, z = x[: self.nq], x[self.nq : npl], x[npl:]
        J = np.asarray(self.cl.jac(t, x, self.p))
        Tx = np.asarray(self.tau_x(t, x, self.p))
        tau = np.asarray(self.cl.outputs(t, x, self.p)[self.ix["tau"]]).ravel()
        Minv = np.linalg.inv(np.asarray(self.M_true(q, self.p)))
        Bp = np.vstack([np.zeros((self.nq, self.nv)), Minv])
        Ap = J[:npl, :npl] - Bp @ Tx[:, :npl]
        Fz, Fy, Fyd, Ft = (np.asarray(m) for m in self.f_jac(t, z, q, qd, tau, qr, qrd, qrdd, self.pz))
        Tz, Ty, Tyd = (np.asarray(m) for m in self.tau_jac(t, q, qd, qr, qrd, qrdd, z, self.pz))
        Ez, Ey = (np.asarray(m) for m in self.est_jac(t, z, q, qd, self.pz))
        return dict(t=t, x=x, J=J, Ap=Ap, Bp=Bp, Fz=Fz, Fy=Fy, Fyd=Fyd, Ft=Ft, Tz=Tz, Ty=Ty, Tyd=Tyd, Ez=Ez, Ey=Ey)


def linearizer(design, gravity="model"):
    """The design's :class:`Linearizer` (rebuilt when its closed loop changed; parameters
    always re-read, so a changed ``design.params`` is seen); ``gravity="robot"``: the loop with the
    robot's gravity compensation (:class:`Linearizer`)."""
    key = "rates_linearizer" if gravity == "model" else "rates_linearizer_robot_gravity"
    lz = design.cached(key, lambda: Linearizer(design, gravity))
    if lz.cl is not design.closed_loop():  # the design's closed loop was rebuilt
        design.clear_cache(key)
        lz = design.cached(key, lambda: Linearizer(design, gravity))
    else:
        lz.p = design.parameter_values()
        lz.pz = np.concatenate([lz.cl.block_vector("controller", lz.p)]
                               + ([lz.cl.block_vector("observer", lz.p)] if "observer" in lz.cl.components else []))
    return lz


def reference_state(design, t):
    """The closed-loop state ``x_r(t)`` about which the loop is linearized (:mod:`workbench.analysis.rates`)."""
    return linearizer(design).reference_state(float(t))


def _names(base, size):
    return [base] if size == 1 else [f"{base}[{i}]" for i in range(size)]


def linearize(design, t=0.0, x=None):
    """The continuous closed loop linearized about ``x`` (default the reference state
    ``x_r(t)``) as a ``control.StateSpace`` (:mod:`workbench.analysis.rates`).

    Inputs ``tau_d[i]`` (a torque disturbance, nv), outputs ``e_q[i]`` (``qr (-) q``) and, with
    an observer, ``e_qhat[i]`` (``q (-) qhat``) and ``e_qdhat[i]`` (``qd - qdhat``); states
    named after the closed loop's state layout.
    """
    import control

    try:
        t = float(t)
    except (TypeError, ValueError):
        raise WorkbenchError(f"t must be a number, got {t!r}") from None
    if not math.isfinite(t):
        raise WorkbenchError(f"t must be finite, got {t}")
    lz = linearizer(design)
    cl = lz.cl
    if x is None:
        x = lz.reference_state(t)
    else:
        x = np.asarray(x, dtype=float).ravel()
        if x.size != cl.nx or not np.all(np.isfinite(x)):
            raise WorkbenchError(f"x must be {cl.nx} finite numbers (the closed-loop state), got {x.size}")
    A = np.asarray(cl.jac(t, x, lz.p))
    nv, nq = lz.nv, lz.nq
    Minv = np.linalg.inv(np.asarray(lz.M_true(x[:nq], lz.p)))
    B = np.zeros((cl.nx, nv))
    B[nq : nq + nv, :] = Minv
    C = np.asarray(lz.err_jac(t, x, lz.p))
    D = np.zeros((C.shape[0], nv))
    outs = _names("e_q", nv)
    if "observer" in cl.components:
        outs += _names("e_qhat", nv) + _names("e_qdhat", nv)
    states = [s for k, n in cl.state_layout for s in _names(k, n)]
    return control.ss(A, B, C, D, inputs=_names("tau_d", nv), outputs=outs, states=states,
                      name=f"{design.name}_linearized")
