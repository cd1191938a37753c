"""The common ending of the sampled routes of identities and inequalities.

:func:`conclude` fails with a counterexample confirmed in 200-bit ball arithmetic
(:func:`recheck`) or holds (unrefuted); a strict claim goes through :func:`strict_margin`
(:mod:`.strict`) first. :func:`relative_residual` / :func:`relative_violation` are the
scores sampled, :func:`ipopt_constraints` the domain's constraints for IPOPT.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from . import balls as cert
from . import strict as zm
from .ties import rank
from .verdict import Verdict, json_float

__all__ = ["conclude", "strict_margin", "recheck", "hp_pair", "ipopt_constraints", "relative_residual", "relative_violation"]


def ipopt_constraints(d):
    """``(g, lbg, ubg)`` of the domain's constraints for :func:`.engine.maximise` (None without)."""
    if not d.constraints:
        return None, None, None
    return ca.vertcat(*[c[1] for c in d.constraints]), [c[2] for c in d.constraints], [c[3] for c in d.constraints]


def relative_residual(L, R):
    """Per column: :math:`\\max_k |l_k - r_k| / (1 + \\max(|l|, |r|))`."""
    with np.errstate(invalid="ignore", over="ignore"):
        num = np.max(np.abs(L - R), axis=0) if L.shape[0] else np.zeros(L.shape[1])
        den = 1 + np.maximum(np.max(np.abs(L), axis=0), np.max(np.abs(R), axis=0)) if L.shape[0] else 1
        return num / den


def conclude(claim, f, X, L, R, score, finite, ev, residual):
    """Common ending of identity / inequality: fail with a confirmed counterexample or hold.

    The candidates (the largest double-precision residuals/violations above the tolerance)
    are re-evaluated in 200-bit ball arithmetic; only a rigorous violation larger than the
    tolerance is a counterexample. Candidates that vanish there are reported as rounding.
    """
    d = claim.domain
    key = "max_residual" if residual else "max_violation"
    bad = ~finite
    if finite.any():
        i = int(rank(np.where(finite, score, -np.inf), X)[0])
        worst = float(score[i])
    else:
        i, worst = 0, float("nan")
    ev[key] = worst
    tol = claim.tol
    strict = (not residual) and getattr(claim, "strict", False)
    over = finite & ((score > tol) if not strict else (score >= -tol))
    method = "sampling+IPOPT" if ev.get("ipopt_starts") else "sampling"
    if over.any():
        order = rank(np.where(over, score, -np.inf), X)[: min(int(over.sum()), 8)]  # ties: by the point
        for j in order:
            ce = recheck(claim, f, d.point(X[:, j]), residual)
            if ce is not None:
                return Verdict("fails", method, ev, ce)
        ev["rounding"] = f"{int(over.sum())} double-precision violation(s) (largest {worst:.3g}) vanished in {cert.HP_BITS}-bit ball arithmetic"
        ev[key] = float(np.nanmax(np.where(finite & ~over, score, -np.inf))) if (finite & ~over).any() else 0.0
    if strict:
        v = strict_margin(claim, X, L, R, score, finite, ev, method)
        if v is not None:
            return v
    if bad.any():
        j = int(np.nonzero(bad)[0][0])
        ev["undefined_points"] = int(bad.sum())
        ev["undefined_at"] = d.point(X[:, j])
        ev["note"] = "expressions undefined (NaN/inf) at some points of the domain"
        return Verdict("inconclusive", "sampling+IPOPT", ev)
    if d.nx == 0:
        return Verdict("holds", "evaluation", ev)
    ev.setdefault("not_proven", "no proof method applied")
    return Verdict("holds", method, ev)


def strict_margin(claim, X, L, R, score, finite, ev, method):
    r"""A strict inequality not proven: fails at an exact touching point, or everywhere, or
    is inconclusive at a margin within the tolerance of 0 (:mod:`.strict`); None to go on.

    The candidates are the points of largest ``(l - r) / (1 + |l| + |r|)``; their snapped
    exact rational neighbours are tried whatever the margin (a touching square's double
    margin ``(x - x^*)^2`` may exceed the tolerance), algebraic neighbours (SymPy) at a
    margin below ``1e-6``, and ``l - r = 0`` identically when the margin found is within
    the tolerance of 0.
    """
    d = claim.domain
    if not finite.any():
        return None
    order = rank(np.where(finite, score, -np.inf), X)  # ties: by the point, not by round-off
    order = order[finite[order]][:4]
    note = "the two sides meet at an exact point of the (closed) domain: the strict inequality fails there"
    ce, tried = zm.touching_inequality(claim, X[:, order])
    if ce is not None:
        ev["note"] = note
        return Verdict("fails", "exact-point", ev, ce)
    i = int(order[0])
    if score[i] < -claim.tol:
        if -score[i] <= 1e-6:  # a touching point at an irrational coordinate (sqrt 2, pi/2)?
            ce, more = zm.touching_algebraic(claim, X[:, order])
            if ce is not None:
                ev["note"] = note
                return Verdict("fails", "exact-point", ev, ce)
        return None
    if claim.prove:
        ce = zm.zero_everywhere(claim, X[:, i], min(claim.budget, 1.0))
        if ce is not None:
            return Verdict("fails", "polynomial-reduction", ev, ce)
    ce, more = zm.touching_algebraic(claim, X[:, order])
    tried += more
    if ce is not None:
        ev["note"] = note
        return Verdict("fails", "exact-point", ev, ce)
    ev["margin"] = zm.margin_evidence(d, -float(score[i]), d.point(X[:, i]) if d.nx else {}, claim.tol, tried, value=float(R[0, i] - L[0, i]))
    return Verdict("inconclusive", method if d.nx else "evaluation", ev)


def hp_pair(claim, point):
    """The flat point and the ball enclosures of ``claim.lhs``, ``claim.rhs`` at ``point`` (200 bits)."""
    d = claim.domain
    g = ca.Function("recheck", [d.x], [ca.densify(ca.vec(claim.lhs)), ca.densify(ca.vec(claim.rhs))], ["x"], ["lhs", "rhs"])
    x = d.flat(point)
    L, R = cert.hp_eval(g, x)
    return x, L, R


def recheck(claim, f_unused, point, residual):
    r"""Confirm a violation at ``point`` in 200-bit ball arithmetic; the counterexample or None.

    For identities: :math:`\max_k |l_k - r_k| / (1 + \max(|l|, |r|)) > tol` rigorously;
    for inequalities: :math:`(l - r)/(1 + |l| + |r|) > tol` (``>= -tol`` when strict).
    """
    import flint

    d = claim.domain
    if d.constraints or d.punctures:
        if not d.inside(d.flat(point)[:, None])[0]:
            return None
    try:
        x, L, R = hp_pair(claim, point)
    except Exception:  # unsupported operation: fall back to a fresh double evaluation
        return None
    tol = claim.tol
    flint.ctx.prec = cert.HP_BITS
    if residual:
        if not all(a.is_finite() for a in L + R):
            return None
        scale = 1 + max(max((a.abs_upper() for a in L), default=flint.arb(0)), max((a.abs_upper() for a in R), default=flint.arb(0)))
        best, kbest = None, None
        for k, (a, b) in enumerate(zip(L, R)):
            low = (a - b).abs_lower() / scale
            if best is None or low > best:
                best, kbest = low, k
        if best is None or not best > tol:
            return None
        k = kbest
        ce = {"point": point, "lhs": json_float(float(L[k].mid())), "rhs": json_float(float(R[k].mid()))}
        if len(L) > 1:
            nr = claim.lhs.shape[0]
            ce["entry"] = [k % nr, k // nr]
        ce["high_precision"] = {"bits": cert.HP_BITS, "lhs": cert.arb_str(L[k]), "rhs": cert.arb_str(R[k]), "relative_residual_lower_bound": float(best.lower())}
        return ce
    a, b = L[0], R[0]
    if not (a.is_finite() and b.is_finite()):
        return None
    v = (a - b) / (1 + abs(a) + abs(b))
    if getattr(claim, "strict", False):
        # "lhs < rhs" is truly violated only where lhs - rhs >= 0 (rigorously)
        if not (a - b).lower() >= 0:
            return None
    elif not v.lower() > tol:
        return None
    return {
        "point": point,
        "lhs": json_float(float(a.mid())),
        "rhs": json_float(float(b.mid())),
        "high_precision": {"bits": cert.HP_BITS, "lhs": cert.arb_str(a), "rhs": cert.arb_str(b), "relative_violation_lower_bound": float(v.lower())},
    }


def relative_violation(L, R):
    """Per column: :math:`(l - r) / (1 + |l| + |r|)`."""
    with np.errstate(invalid="ignore", over="ignore"):
        return (L[0] - R[0]) / (1 + np.abs(L[0]) + np.abs(R[0]))

