r"""Standard controllers, each a :class:`workbench.Controller` on the nominal model.

Scalars broadcast to every joint; gains are diagonal (one entry per joint). Every law uses
the context's configuration error on the manifold and the velocity error

.. math::

    e = q_r \ominus q,\qquad \dot e = \dot q_r - \dot q

(``e = q_r - q`` for revolute and prismatic joints), and the nominal model ``c.model``
(``M_0, h_0, g_0, C_0, Y_{sl}``) of the robot the closed loop is built on.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from .base import Controller, Param

__all__ = ["pd_gravity", "computed_torque", "slotine_li", "sliding_mode", "passivity_based"]


def _gain(value, what, strict=True):
    return Param(value, lo=0, strict=strict, size="n", doc=what)


def _reference_velocity(c):
    """``vr = qrd + Lambda e``, ``ar = qrdd + Lambda ed``, ``s = ed + Lambda e = vr - qd``."""
    lam = c.p["Lambda"]
    vr = c.qrd + lam * c.e
    ar = c.qrdd + lam * c.ed
    return vr, ar, c.ed + lam * c.e


def pd_gravity(Kp=30.0, Kd=5.0):
    r"""PD plus gravity compensation.

    .. math::  \tau = g_0(q) + K_p e + K_d \dot e,\qquad e = q_r \ominus q,\ \dot e = \dot q_r - \dot q

    For a constant ``q_r`` and the nominal plant, ``V = 1/2 qd^T M qd + 1/2 e^T Kp e`` has
    ``Vdot = -qd^T Kd qd``.

    Parameters
    ----------
    Kp, Kd : float or array_like
        Diagonal gains (> 0), scalars broadcast to every joint.
    """
    return Controller(
        "pd_gravity",
        lambda c: c.model.g(c.q) + c.p["Kp"] * c.e + c.p["Kd"] * c.ed,
        params={"Kp": _gain(Kp, "proportional gain (diagonal)"), "Kd": _gain(Kd, "derivative gain (diagonal)")},
        doc="tau = g(q) + Kp e + Kd edot",
    )


def computed_torque(Kp=100.0, Kd=20.0):
    r"""Computed torque (feedback linearisation on the nominal model).

    .. math::  \tau = M_0(q)(\ddot q_r + K_d \dot e + K_p e) + h_0(q, \dot q)

    On the nominal plant the error obeys ``edd + Kd ed + Kp e = 0``.

    Parameters
    ----------
    Kp, Kd : float or array_like
        Diagonal gains (> 0), scalars broadcast to every joint.
    """
    return Controller(
        "computed_torque",
        lambda c: ca.mtimes(c.model.M(c.q), c.qrdd + c.p["Kd"] * c.ed + c.p["Kp"] * c.e) + c.model.h(c.q, c.qd),
        params={"Kp": _gain(Kp, "proportional gain (diagonal)"), "Kd": _gain(Kd, "derivative gain (diagonal)")},
        doc="tau = M(q)(qrdd + Kd edot + Kp e) + h(q, qd)",
    )


def _base(model):
    """``(columns, grouping)`` of the base parameters of the nominal model."""
    b = model.base
    return list(b.columns), np.asarray(b.grouping)


def slotine_li(Lambda=5.0, K=10.0, Gamma=1.0, theta0=None):
    r"""Slotine-Li adaptive controller on the base parameters.

    .. math::

        v_r = \dot q_r + \Lambda e,\quad a_r = \ddot q_r + \Lambda \dot e,\quad
        s = \dot e + \Lambda e = v_r - \dot q,

        \tau = Y_{sl,b}(q, \dot q, v_r, a_r)\,\hat\beta + K s,\qquad
        \dot{\hat\beta} = \Gamma\, Y_{sl,b}^T(q, \dot q, v_r, a_r)\, s,

    where ``Y_sl,b`` are the base columns (``sym.base.columns``) of the Slotine-Li regressor,
    ``M(q) a_r + C(q, qd) v_r + g(q) = Y_sl pi = Y_sl,b beta`` with ``beta = G pi``
    (``sym.base.grouping``). With ``V = 1/2 s^T M s + 1/2 btilde^T Gamma^{-1} btilde``,
    ``btilde = betahat - beta_true``, the closed loop gives ``Vdot = -s^T K s``.

    Parameters
    ----------
    Lambda, K : float or array_like
        Diagonal gains (> 0), scalars broadcast to every joint.
    Gamma : float or array_like
        Diagonal adaptation gain (> 0), one entry per base parameter (a scalar broadcasts).
    theta0 : array_like, optional
        Initial estimate ``betahat(0)`` (one per base parameter); default: the nominal base
        parameters ``G pi_0`` of the robot.

    States
    ------
    thetahat : the base-parameter estimate ``betahat``.
    """

    def gamma_default(robot):
        r = robot.symbolic().base.rank
        g = np.atleast_1d(np.asarray(Gamma, dtype=float)).ravel()
        if g.size == 1:
            return np.full(r, float(g[0]))
        if g.size != r:
            raise WorkbenchError(f"controller slotine_li: Gamma must have 1 or {r} entries (base parameters), got {g.size}")
        return g

    def theta_default(robot):
        sym = robot.symbolic()
        beta0 = sym.base.values(sym.pi)
        if theta0 is None:
            return beta0
        t0 = np.atleast_1d(np.asarray(theta0, dtype=float)).ravel()
        if t0.size != beta0.size:
            raise WorkbenchError(f"controller slotine_li: theta0 must have {beta0.size} entries (base parameters), got {t0.size}")
        return t0

    def law(c):
        cols, _ = _base(c.model)
        vr, ar, s = _reference_velocity(c)
        Yb = c.model.Ysl(c.q, c.qd, vr, ar)[:, cols]
        th = c.z["thetahat"]
        if th.numel() != len(cols):
            raise WorkbenchError(f"controller slotine_li: thetahat must have {len(cols)} entries (base parameters), got {th.numel()}")
        tau = ca.mtimes(Yb, th) + c.p["K"] * s
        return tau, {"thetahat": c.p["Gamma"] * ca.mtimes(Yb.T, s)}

    def truth(robot, plant):
        from ..loop.plant import true_pi

        sym = robot.symbolic()
        pi = np.asarray(ca.DM(true_pi(robot, np.asarray(plant["theta"], float),
                                      plant["payload"][0] if "payload" in plant else None))).ravel()
        return {"thetahat": sym.base.values(np.concatenate([pi, sym.pi[sym.nrigid:]]))}  # drive terms as the model's

    return Controller(
        "slotine_li",
        law,
        params={
            "Lambda": _gain(Lambda, "sliding-surface slope (diagonal)"),
            "K": _gain(K, "feedback gain on s (diagonal)"),
            "Gamma": Param(gamma_default, lo=0, strict=True, doc="adaptation gain (diagonal, one per base parameter)"),
        },
        states={"thetahat": theta_default},
        truth=truth,
        doc="tau = Ysl_b(q, qd, vr, ar) thetahat + K s, thetahat' = Gamma Ysl_b^T s",
    )


def sliding_mode(Lambda=5.0, K=10.0, phi=0.05, scaled=True):
    r"""Sliding-mode controller with a boundary layer (``sat(s/phi)`` instead of ``sign(s)``).

    .. math::

        s = \dot e + \Lambda e,\qquad
        \mathrm{sat}(x) = \min(1, \max(-1, x)),

        \tau = M_0(q)\,[\ddot q_r + \Lambda \dot e + K\,\mathrm{sat}(s/\phi)] + h_0(q, \dot q)
        \quad(\text{scaled, default}),

        \tau = M_0(q)\,(\ddot q_r + \Lambda \dot e) + h_0(q, \dot q) + K\,\mathrm{sat}(s/\phi)
        \quad(\text{scaled=False}).

    On the nominal plant the scaled law gives ``sdot = -K sat(s/phi)``, hence the reaching
    condition ``s^T sdot <= -eta ||s||_1`` outside the boundary layer (``eta = min K``);
    the unscaled law gives ``M sdot = -K sat(s/phi)`` (reaching in the metric of ``M``).

    Parameters
    ----------
    Lambda, K : float or array_like
        Diagonal gains (> 0), scalars broadcast to every joint.
    phi : float or array_like
        Boundary-layer width (> 0), per joint.
    scaled : bool
        Whether the switching term goes through ``M_0`` (a factory argument, not a parameter).
    """
    scaled = bool(scaled)

    def law(c):
        lam, k, phi_ = c.p["Lambda"], c.p["K"], c.p["phi"]
        s = c.ed + lam * c.e
        sat = ca.fmin(1, ca.fmax(-1, s / phi_))
        M = c.model.M(c.q)
        if scaled:
            return ca.mtimes(M, c.qrdd + lam * c.ed + k * sat) + c.model.h(c.q, c.qd)
        return ca.mtimes(M, c.qrdd + lam * c.ed) + c.model.h(c.q, c.qd) + k * sat

    return Controller(
        "sliding_mode",
        law,
        params={"Lambda": _gain(Lambda, "sliding-surface slope (diagonal)"), "K": _gain(K, "switching gain (diagonal)"),
                "phi": _gain(phi, "boundary-layer width")},
        doc=("tau = M(q)(qrdd + Lambda edot + K sat(s/phi)) + h(q, qd)" if scaled
             else "tau = M(q)(qrdd + Lambda edot) + h(q, qd) + K sat(s/phi)"),
    )


def passivity_based(Lambda=5.0, K=10.0):
    r"""Passivity-based controller (Slotine-Li, non-adaptive; Paden-Panja form).

    .. math::

        v_r = \dot q_r + \Lambda e,\quad a_r = \ddot q_r + \Lambda \dot e,\quad s = v_r - \dot q,

        \tau = M_0(q)\, a_r + C_0(q, \dot q)\, v_r + g_0(q) + K s.

    On the nominal plant ``M sdot + C s + K s = 0``; with
    ``V = 1/2 s^T M s + e^T Lambda K e``, ``Vdot = -ed^T K ed - e^T Lambda K Lambda e``.

    Parameters
    ----------
    Lambda, K : float or array_like
        Diagonal gains (> 0), scalars broadcast to every joint.
    """

    def law(c):
        vr, ar, s = _reference_velocity(c)
        m = c.model
        return ca.mtimes(m.M(c.q), ar) + ca.mtimes(m.C(c.q, c.qd), vr) + m.g(c.q) + c.p["K"] * s

    return Controller(
        "passivity_based",
        law,
        params={"Lambda": _gain(Lambda, "sliding-surface slope (diagonal)"), "K": _gain(K, "feedback gain on s (diagonal)")},
        doc="tau = M(q) ar + C(q, qd) vr + g(q) + K s",
    )
