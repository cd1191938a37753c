r"""Standard state observers on the nominal model ``M0, h0`` (position measured).

Both observers estimate ``(qhat, qdhat)`` from the measured position ``y = q`` and the applied
torque; ``M0^{-1}(.)`` is applied with ``casadi.solve`` (no explicit inverse). The position
error is taken on the configuration manifold, ``e = difference(qhat, y)``.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from .base import Observer, Param

__all__ = ["luenberger", "high_gain"]


def _acc(c):
    x1, x2 = c.z["qhat"], c.z["qdhat"]
    return ca.solve(c.model.M(x1), c.tau - c.model.h(x1, x2))


def luenberger(L=None):
    r"""Matrix-gain Luenberger observer with the nominal dynamics.

    .. math::

        \dot{\hat q} = \hat{\dot q} + L_1 e,\qquad
        \dot{\hat{\dot q}} = M_0^{-1}(\hat q)[\tau - h_0(\hat q, \hat{\dot q})] + L_2 e,
        \qquad e = y \ominus \hat q,

    ``L = [L_1; L_2]`` is ``2n x n``, parameter ``L`` its column-major vector. Default:
    ``L_1 = 200 I``, ``L_2 = 10^4 I`` (error poles at -100, -100 per joint). For a continuous
    joint ``e`` is taken on the manifold and ``qhat`` integrates through ``T(qhat)``.

    Parameters
    ----------
    L : array_like, shape (2n, n), optional
        The gain matrix (checked against the robot when the closed loop is built).

    States
    ------
    qhat (starts at the plant's ``q``), qdhat (starts at the plant's ``qd``).
    """

    def default(robot):
        n = robot.nv
        return np.vstack([200.0 * np.eye(n), 1e4 * np.eye(n)]).ravel(order="F") if L is None else np.asarray(L, float).ravel(order="F")

    def law(c):
        n = c.n
        if c.p["L"].numel() != 2 * n * n:
            raise WorkbenchError(f"observer luenberger: L must be 2n x n = {2 * n} x {n} ({2 * n * n} entries, "
                                 f"column-major), got {c.p['L'].numel()} entries")
        Lm = ca.reshape(c.p["L"], 2 * n, n)
        e = c.difference(c.z["qhat"], c.y)
        corr = ca.mtimes(Lm, e)
        return {"qhat": c.qdot(c.z["qhat"], c.z["qdhat"] + corr[:n]), "qdhat": _acc(c) + corr[n:]}

    return Observer("luenberger", law, params={"L": Param(default, doc="vec(L), L = [L1; L2] (2n x n)")},
                    states={"qhat": "q", "qdhat": "qd"}, doc="Luenberger observer, full gain matrix")


def high_gain(alpha1=2.0, alpha2=1.0, eps=0.01):
    r"""High-gain observer (position only).

    .. math::

        \dot{\hat q} = \hat{\dot q} + \frac{\alpha_1}{\varepsilon} e,\qquad
        \dot{\hat{\dot q}} = M_0^{-1}(\hat q)[\tau - h_0(\hat q, \hat{\dot q})] + \frac{\alpha_2}{\varepsilon^2} e,

    error poles at the roots of ``s^2 + alpha1 s + alpha2`` divided by ``eps``.

    Parameters
    ----------
    alpha1, alpha2 : float
        Coefficients of the error polynomial (> 0).
    eps : float
        Small parameter (s), > 0.
    """

    def law(c):
        a1, a2, eps_ = c.p["alpha1"], c.p["alpha2"], c.p["eps"]
        e = c.difference(c.z["qhat"], c.y)
        return {"qhat": c.qdot(c.z["qhat"], c.z["qdhat"] + (a1 / eps_) * e), "qdhat": _acc(c) + (a2 / eps_**2) * e}

    return Observer(
        "high_gain",
        law,
        params={"alpha1": Param(alpha1, lo=0, strict=True), "alpha2": Param(alpha2, lo=0, strict=True),
                "eps": Param(eps, lo=0, strict=True, doc="epsilon (s)")},
        states={"qhat": "q", "qdhat": "qd"},
        doc="high-gain observer (position measured)",
    )
