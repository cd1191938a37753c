"""Conditions that use the domain's parameters symbolically (``workbench check --source`` this file).

"For all gains with Lambda > I/2": the gains are domain variables and the theorem's
hypothesis is a domain constraint (``Domain.require``); the conclusion -- here, that
the matrix Q of 5.17-corrected is negative definite -- is then proven for every admissible
gain at once (interval branch-and-bound with an interval LDL^T certificate).
"""
from __future__ import annotations

import casadi as ca

from workbench.claims import Cond, Condition, Definiteness, Domain

__all__ = ["claims"]


def _Q(k, lam):
    """Per joint: 2 e K edot - S K S = [e; edot]^T Q [e; edot], S = edot + lambda e."""
    return ca.blockcat([[-k * lam**2, k * (1 - lam)], [k * (1 - lam), -k]])


def claims():
    d = Domain("gains k in [0.5, 20], lambda in [0, 10] with lambda >= 0.6")
    k, lam = d.var("k", 1, 0.5, 20), d.var("lambda", 1, 0.0, 10)
    d.require(lam, 0.6, label="lambda >= 0.6 (the hypothesis)")
    dc = Domain("the same gains: determinant condition")
    kc, lc = dc.var("k", 1, 0.5, 20), dc.var("lambda", 1, 0.0, 10)
    dc.require(lc, 0.6, label="lambda >= 0.6")
    return [
        Definiteness("param/Q-nd", "Q(k, lambda) is negative definite for all k > 0 and lambda >= 0.6", _Q(k, lam), "nd", d),
        Condition(
            "param/det",
            "det Q = k^2 (2 lambda - 1) > 0 for every admissible gain (the symbolic condition)",
            [Cond("k^2 (2 lambda - 1) > 0", kc**2 * (2 * lc - 1), ">", 0.0)],
            dc,
        ),
    ]
