"""The thesis's controller and observers as workbench components (public API only).

* :func:`robust_adaptive` -- the robust adaptive controller (5.4)-(5.11), states ``ahat``
  (5.9), ``etahat`` (5.10), ``Thetahat`` (5.11); it records ``S`` (5.4) as it sees it.
* :func:`chgo` -- the constant high-gain observer (5.28)-(5.29), position and velocity measured.
* :func:`tvhgo` -- (5.28)-(5.29) with the time-varying gains (5.40).

Each wraps the CasADi Function of :mod:`.controller` / :mod:`.observers`, so the claims
(``ch5.py``), the simulations and the generated code use one implementation.
"""
from __future__ import annotations

import casadi as ca

import workbench as wb

from . import controller as ctl
from . import observers as obs

__all__ = ["robust_adaptive", "chgo", "tvhgo"]


def robust_adaptive(reading="qdd_r"):
    """The robust adaptive controller (5.4)-(5.11) (see :mod:`.controller` for the readings)."""
    cache = {}

    def fun(robot):  # one Function per robot object (two robots may share a name with other masses)
        if id(robot) not in cache:
            cache[id(robot)] = (robot, ctl.robust_adaptive_controller(robot, reading=reading))
        return cache[id(robot)][1]

    def law(c):
        f = fun(c.robot)
        z, p = c.z, c.p
        pc = ca.vertcat(*[p[k] for k in ("K", "Lambda", "delta", "sigma", "gamma_a", "gamma_eta", "Gamma")])
        tau, ad, ed, thd = f(c.t, c.q, c.qd, c.qr, c.qrd, c.qrdd, z["ahat"], z["etahat"], z["Thetahat"], pc)
        Lam = ca.diag(p["Lambda"])
        c.record("S", (c.qrd - c.qd) + ca.mtimes(Lam, c.qr - c.q))  # (5.4), as the controller sees it
        return tau, {"ahat": ad, "etahat": ed, "Thetahat": thd}

    def lam_default(robot):
        return [5.0, 8.0] if robot.nv == 2 else [5.0] * robot.nv

    return wb.Controller(
        "robust_adaptive",
        law,
        params={
            "K": wb.Param(2.0, lo=0, strict=True, size="n", doc="K (diagonal), thesis 2 I"),
            "Lambda": wb.Param(lam_default, lo=0, strict=True, doc="Lambda (diagonal), thesis diag(5, 8)"),
            "delta": wb.Param(0.2, lo=0, strict=True),
            "sigma": wb.Param(0.1, lo=0),
            "gamma_a": wb.Param(0.03, lo=0),
            "gamma_eta": wb.Param(0.03, lo=0, doc="not given in the thesis (workbench choice)"),
            "Gamma": wb.Param(lambda r: [0.5] * ctl.theta_size(r), lo=0),
        },
        states={"ahat": 0.02, "etahat": 0.0, "Thetahat": lambda r: [0.01] * ctl.theta_size(r)},
        truth=_theta_true,
        doc="robust adaptive controller (5.4)-(5.11)",
    )


def _theta_true(robot, plant):
    """The true ``Theta`` of (5.3) for the plant's relative errors: kg (thesis arms) or body scalings."""
    th = list(plant["theta"])
    if ctl.uses_thesis_masses(robot):
        from workbench.model.point_masses import point_mass_values

        v = point_mass_values(robot)
        return {"Thetahat": [v["m1"] * th[0], v["m2"] * th[1]]}
    return {"Thetahat": th}


def _observer(name, build, params, with_t, doc):
    cache = {}

    def law(c):
        if id(c.robot) not in cache:  # per robot object (keeps it alive, so the id stays its own)
            cache[id(c.robot)] = (c.robot, build(c.robot))
        f = cache[id(c.robot)][1]
        po = ca.vertcat(*[c.p[k] for k in params])
        args = ([c.t] if with_t else []) + [c.z["qhat"], c.z["qdhat"], c.y, c.yd, c.tau, po]
        x1d, x2d = f(*args)
        return {"qhat": x1d, "qdhat": x2d}

    return wb.Observer(name, law, params=params, states={"qhat": "q", "qdhat": "qd"}, measures=("q", "qd"), doc=doc)


def chgo():
    """Constant high-gain observer (5.28)-(5.29), gains of section 5.6.1."""
    return _observer("chgo", obs.chgo, {"L1": wb.Param(51.0, lo=0, strict=True), "L2": wb.Param(1.0, lo=0),
                                        "L3": wb.Param(50.0, lo=0, strict=True), "L4": wb.Param(1.0 + 100.0**4, lo=0)},
                     False, "constant high-gain observer (5.28)-(5.29)")


def tvhgo():
    """Time-varying high-gain observer (5.28)-(5.29) with (5.40), gains of section 5.6.2."""
    return _observer("tvhgo", obs.tvhgo, {"lambda": wb.Param(100.0, lo=0, strict=True), "lambda_max": wb.Param(100.0, lo=0, strict=True),
                                          "varsigma": wb.Param(1.0, lo=0, strict=True), "L3": wb.Param(500.0, lo=0, strict=True)},
                     True, "time-varying high-gain observer (5.28)-(5.29), (5.40)")
