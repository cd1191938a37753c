"""Standard references: joint trajectories ``qr(t)`` with their derivatives.

Every factory returns a :class:`workbench.Reference`; values given to a factory become the
parameter defaults (and can still be overridden per run: ``reference={"omega": 2.0}``).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .base import Param, Reference

__all__ = ["sinusoid"]


def sinusoid(amplitude=0.5, omega=1.0, phase=0.0, offset=0.0):
    r"""Per-joint sinusoid.

    .. math::

        q_{r,i}(t) = \mathrm{offset}_i + A_i \sin(\omega_i t + \varphi_i)

    with its exact derivatives. Scalars broadcast to every joint.
    """

    def law(c):
        A, w, ph, off = c.p["amplitude"], c.p["omega"], c.p["phase"], c.p["offset"]
        arg = w * c.t + ph
        return off + A * ca.sin(arg), A * w * ca.cos(arg), -A * w**2 * ca.sin(arg)

    return Reference(
        "sinusoid",
        law,
        params={
            "amplitude": Param(amplitude, size="n", doc="A (rad or m)"),
            "omega": Param(omega, size="n", doc="omega (rad/s)"),
            "phase": Param(phase, size="n", doc="phi (rad)"),
            "offset": Param(offset, size="n", doc="offset (rad or m)"),
        },
        doc="qr = offset + A sin(omega t + phi)",
    )
