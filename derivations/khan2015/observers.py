"""State observers of Khan (2015), section 5.5.

Both are ``casadi.Function`` objects on the nominal model ``M0, h0`` of
``robot.symbolic()``; ``M0^{-1}(.)`` is applied with ``casadi.solve`` (no explicit inverse).
Every gain ``L_i`` is a scalar times the identity.

``observer_chgo`` -- constant high-gain observer, (5.28)-(5.29) as printed::

    x1hat_dot = x2hat + L1 (y - x1hat) + L2 (x2 - x2hat)                     (5.28)
    x2hat_dot = M0^{-1}(x1hat) [tau - h0(x1hat, x2hat)] + L3 (y - x1hat) + L4 (x2 - x2hat)   (5.29)

  with ``y = x1`` the measured position. The printed equations also use the *measured
  velocity* ``x2`` (through ``L2`` and ``L4``) although section 5.5 says only the
  position is measured; the input ``x2`` makes that explicit. ``h`` in (5.29) is the
  nominal ``h0`` (the true ``h`` is unknown to the observer). Gains
  ``p = [L1, L2, L3, L4]``; section 5.6.1 uses ``L1 = 1 + lambda/2, L2 = 1, L3 = 50,
  L4 = 1 + lambda1^4``, ``lambda = lambda1 = 100``.

``observer_tvhgo`` -- time-varying gains (section 5.6.2 / 6.8, (5.40))::

    lambda1(t) = lambda_max (1 - exp(-varsigma t))                              (5.40)
    L1 = 1 + lambda/2,  L2 = 1 + lambda1(t),  L3 = L3const,  L4 = 1 + lambda1(t)^4

  in the same equations (5.28)-(5.29); gains ``p = [lambda, lambda_max, varsigma, L3]``.

The workbench's own position-only observers (high-gain (4.41), matrix-gain Luenberger) are
standard components: :mod:`workbench.components.observers`.
"""
from __future__ import annotations

import casadi as ca

from workbench.errors import WorkbenchError

__all__ = ["chgo", "tvhgo", "OBSERVER_LAYOUTS", "observer_layout", "lambda1"]

#: Gains vector layouts of the observers, ``[(name, size), ...]``.
OBSERVER_LAYOUTS = {
    "chgo": [("L1", 1), ("L2", 1), ("L3", 1), ("L4", 1)],
    "tvhgo": [("lambda", 1), ("lambda_max", 1), ("varsigma", 1), ("L3", 1)],
}


def observer_layout(kind, n=None):
    """The gains layout ``[(name, size), ...]`` of observer ``kind``.

    ``"luenberger"`` (the workbench's matrix-gain observer) needs the number of
    joints ``n``: its single entry ``L`` holds the ``2n x n`` gain matrix, column-major.
    """
    if kind == "luenberger":
        if n is None:
            raise ValueError("observer_layout('luenberger') needs n")
        return [("L", 2 * n * n)]
    return list(OBSERVER_LAYOUTS[kind])


def lambda1(t, lambda_max, varsigma):
    """``lambda1(t) = lambda_max (1 - exp(-varsigma t))`` (5.40)."""
    return lambda_max * (1 - ca.exp(-varsigma * t))


def _model_terms(robot):
    if robot.nq != robot.nv:
        raise WorkbenchError(
            f"the observers need nq == nv (x1 = q, x2 = qd), robot '{robot.name}' has nq={robot.nq}, nv={robot.nv}"
        )
    sym = robot.symbolic()
    n = robot.nv
    x1hat, x2hat = ca.SX.sym("x1hat", n), ca.SX.sym("x2hat", n)
    y, x2, tau = ca.SX.sym("y", n), ca.SX.sym("x2", n), ca.SX.sym("tau", n)
    acc = ca.solve(sym.M(x1hat), tau - sym.h(x1hat, x2hat))  # M0^{-1}(x1hat)[tau - h0(x1hat, x2hat)]
    return x1hat, x2hat, y, x2, tau, acc


def _printed_form(x1hat, x2hat, y, x2, acc, L1, L2, L3, L4):
    """(5.28)-(5.29) with scalar gains."""
    e1, e2 = y - x1hat, x2 - x2hat
    x1hat_dot = x2hat + L1 * e1 + L2 * e2  # (5.28)
    x2hat_dot = acc + L3 * e1 + L4 * e2  # (5.29)
    return x1hat_dot, x2hat_dot


def chgo(robot):
    """Constant high-gain observer (5.28)-(5.29) as printed.

    Returns
    -------
    casadi.Function
        ``"observer_chgo"``, inputs ``x1hat, x2hat, y, x2, tau, p`` (``p = [L1, L2, L3,
        L4]``), outputs ``x1hat_dot, x2hat_dot``.
    """
    x1hat, x2hat, y, x2, tau, acc = _model_terms(robot)
    p = ca.SX.sym("p", 4)
    out = _printed_form(x1hat, x2hat, y, x2, acc, p[0], p[1], p[2], p[3])
    return ca.Function(
        "observer_chgo",
        [x1hat, x2hat, y, x2, tau, p],
        list(out),
        ["x1hat", "x2hat", "y", "x2", "tau", "p"],
        ["x1hat_dot", "x2hat_dot"],
    )


def tvhgo(robot):
    """Time-varying high-gain observer: (5.28)-(5.29) with the gains of (5.40) / section 6.8.

    Returns
    -------
    casadi.Function
        ``"observer_tvhgo"``, inputs ``t, x1hat, x2hat, y, x2, tau, p``
        (``p = [lambda, lambda_max, varsigma, L3]``), outputs ``x1hat_dot, x2hat_dot``.
    """
    x1hat, x2hat, y, x2, tau, acc = _model_terms(robot)
    t = ca.SX.sym("t")
    p = ca.SX.sym("p", 4)
    lam, lam_max, vs, L3 = p[0], p[1], p[2], p[3]
    l1 = lambda1(t, lam_max, vs)  # (5.40)
    out = _printed_form(x1hat, x2hat, y, x2, acc, 1 + lam / 2, 1 + l1, L3, 1 + l1**4)
    return ca.Function(
        "observer_tvhgo",
        [t, x1hat, x2hat, y, x2, tau, p],
        list(out),
        ["t", "x1hat", "x2hat", "y", "x2", "tau", "p"],
        ["x1hat_dot", "x2hat_dot"],
    )
