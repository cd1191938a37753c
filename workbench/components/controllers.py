r"""Standard controllers, each a :class:`workbench.Controller` on the nominal model.

Scalars broadcast to every joint; gains are diagonal (one entry per joint).
"""
from __future__ import annotations

import casadi as ca

from .base import Controller, Param

__all__ = ["pd_gravity", "computed_torque"]


def pd_gravity(Kp=30.0, Kd=5.0):
    r"""PD plus gravity compensation.

    .. math::  \tau = g_0(q) + K_p e + K_d \dot e,\qquad e = q_r \ominus q,\ \dot e = \dot q_r - \dot q
    """
    return Controller(
        "pd_gravity",
        lambda c: c.model.g(c.q) + c.p["Kp"] * c.e + c.p["Kd"] * c.ed,
        params={"Kp": Param(Kp, lo=0, strict=True, size="n"), "Kd": Param(Kd, lo=0, strict=True, size="n")},
        doc="tau = g(q) + Kp e + Kd edot",
    )


def computed_torque(Kp=100.0, Kd=20.0):
    r"""Computed torque (feedback linearisation on the nominal model).

    .. math::  \tau = M_0(q)(\ddot q_r + K_d \dot e + K_p e) + h_0(q, \dot q)
    """
    return Controller(
        "computed_torque",
        lambda c: ca.mtimes(c.model.M(c.q), c.qrdd + c.p["Kd"] * c.ed + c.p["Kp"] * c.e) + c.model.h(c.q, c.qd),
        params={"Kp": Param(Kp, lo=0, strict=True, size="n"), "Kd": Param(Kd, lo=0, strict=True, size="n")},
        doc="tau = M(q)(qrdd + Kd edot + Kp e) + h(q, qd)",
    )
