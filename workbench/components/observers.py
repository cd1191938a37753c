r"""Standard state observers on the nominal model ``M0, h0`` (position measured).

Both observers estimate ``(qhat, qdhat)`` from the measured position ``y = q`` and the applied
torque; ``M0^{-1}(tau - h0)`` is the nominal forward dynamics by the articulated-body algorithm. The position
error is taken on the configuration manifold, ``e = difference(qhat, y)``.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from .base import Observer, Param

__all__ = ["luenberger", "high_gain"]


def _acc(c):
    """``M0^{-1}(qhat) [tau - h0(qhat, qdhat)]``: the nominal forward dynamics by the articulated-body
    algorithm (O(n), no symbolic factorisation of ``M0``)."""
    return c.model.aba(c.z["qhat"], c.z["qdhat"], c.tau)


def luenberger(L=None, measures=("q",)):
    r"""Matrix-gain Luenberger observer with the nominal dynamics.

    .. math::

        \dot{\hat q} = \hat{\dot q} + L_1 e,\qquad
        \dot{\hat{\dot q}} = M_0^{-1}(\hat q)[\tau - h_0(\hat q, \hat{\dot q})] + L_2 e,
        \qquad e = y \ominus \hat q \quad\text{or}\quad e = [y \ominus \hat q;\ y_d - \hat{\dot q}],

    ``L = [L_1; L_2]`` is ``2n x n`` (position measured) or ``2n x 2n`` (``measures=("q", "qd")``:
    position and velocity measured), parameter ``L`` its column-major vector. Default (position
    only): ``L_1 = 200 I``, ``L_2 = 10^4 I`` (error poles at -100, -100 per joint); with the
    velocity measured the default adds no velocity correction. For a continuous joint ``e`` is
    taken on the manifold and ``qhat`` integrates through ``T(qhat)``.

    Parameters
    ----------
    L : array_like, shape (2n, n) or (2n, 2n), optional
        The gain matrix (checked against the robot when the closed loop is built).
    measures : ("q",) or ("q", "qd")

    States
    ------
    qhat (starts at the plant's ``q``), qdhat (starts at the plant's ``qd``).
    """
    measures = tuple(measures)
    m = 2 if measures == ("q", "qd") else 1

    def default(robot):
        n = robot.nv
        if L is not None:
            return np.asarray(L, float).ravel(order="F")
        base = np.vstack([200.0 * np.eye(n), 1e4 * np.eye(n)])
        return (base if m == 1 else np.hstack([base, np.zeros((2 * n, n))])).ravel(order="F")

    def law(c):
        n = c.n
        if c.p["L"].numel() != 2 * n * n * m:
            raise WorkbenchError(f"observer luenberger: L must be 2n x {'2n' if m == 2 else 'n'} = {2 * n} x {m * n} "
                                 f"({2 * n * n * m} entries, column-major), got {c.p['L'].numel()} entries")
        Lm = ca.reshape(c.p["L"], 2 * n, m * n)
        e = c.difference(c.z["qhat"], c.y)
        if m == 2:
            e = ca.vertcat(e, c.yd - c.z["qdhat"])
        corr = ca.mtimes(Lm, e)
        return {"qhat": c.qdot(c.z["qhat"], c.z["qdhat"] + corr[:n]), "qdhat": _acc(c) + corr[n:]}

    return Observer("luenberger", law, params={"L": Param(default, doc=f"vec(L), L = [L1; L2] (2n x {'2n' if m == 2 else 'n'})")},
                    states={"qhat": "q", "qdhat": "qd"}, measures=measures, doc="Luenberger observer, full gain matrix")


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
