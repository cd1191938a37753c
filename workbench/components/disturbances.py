"""Standard disturbances: external forces at the tip (world axes) or joint torques.

Every factory returns a :class:`workbench.Disturbance`; its arguments become the parameter
defaults.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .base import Disturbance, Param

__all__ = ["sinusoid"]


def _active(p):
    return [float(p["t_on"][0])] if any(abs(a) > 0 for a in p["amplitude"]) else []


def sinusoid(amplitude=(0.0, 0.0, 0.0), phase=(0.0, 0.0, 0.0), omega=1.0, t_on=0.0):
    r"""A sinusoidal tip force switched on at ``t_on`` (world axes, 3-D).

    .. math::

        F_i(t) = [t \ge t_\mathrm{on}]\; A_i \sin(\omega (t - t_\mathrm{on}) + \varphi_i)

    ``t_on`` is an integration break when the amplitude is not zero.
    """

    def law(c):
        A, ph, w, ton = c.p["amplitude"], c.p["phase"], c.p["omega"], c.p["t_on"]
        return ca.if_else(c.t >= ton, A * ca.sin(w * (c.t - ton) + ph), ca.DM.zeros(3))

    return Disturbance(
        "sinusoid",
        law,
        params={
            "amplitude": Param(list(np.broadcast_to(amplitude, 3)), doc="A (N), world x, y, z"),
            "phase": Param(list(np.broadcast_to(phase, 3)), doc="phi (rad)"),
            "omega": Param(omega, lo=0.0, doc="omega (rad/s)"),
            "t_on": Param(t_on, lo=0.0, doc="onset (s)"),
        },
        breaks=_active,
        doc="F = [t >= t_on] A sin(omega (t - t_on) + phi)",
    )
