r"""Rigorous checks of a confidence ellipsoid's data, shared by region proofs and their replay.

The ellipsoid is :math:`E = \{\beta : (\beta - \hat\beta)^T \Sigma^{-1} (\beta - \hat\beta) \le r^2\}`.
A proof over it is sound only if the radius it uses covers the level, and the helpers it uses
(a whitening, a float inverse as a constraint, a bounding box) contain :math:`E`. Each check
below is done in ball arithmetic (python-flint ``arb``) or in 50-digit arithmetic (mpmath) on
the float data as given, so that a certificate's region can be re-checked from its numbers:

- :func:`radius_covers`: :math:`P(\chi^2_p \le r^2) \ge` level (regularised lower incomplete gamma);
- :func:`whitening_covers`: :math:`\lambda_{max}(\Sigma - L L^T) \le e` (Gershgorin on the exact residual),
  so :math:`c^T \Sigma c \le \lVert L^T c\rVert^2 + e \lVert c\rVert^2`;
- :func:`constraint_covers`: :math:`E \subseteq \{d^T P d \le h\}` for a float :math:`P \approx \Sigma^{-1}`
  (:math:`d^T P d \le \rho(P\Sigma)\, d^T \Sigma^{-1} d` and :math:`\rho \le \lVert P\Sigma\rVert_\infty`);
- :func:`box_covers`: the box contains :math:`E` (:math:`(hi_i - \hat\beta_i)^2 \ge r^2 \Sigma_{ii}`).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

__all__ = ["radius2_upper", "radius_covers", "whitening", "whitening_covers", "constraint_bound", "constraint_covers",
           "ellipsoid_expr", "covering_box", "box_covers", "record", "same_region"]


def _arb_mat(A):
    import flint

    return flint.arb_mat([[float(a) for a in row] for row in np.atleast_2d(np.asarray(A, float))])


def radius_covers(level, p, r2):
    """True iff :math:`P(\\chi^2_p \\le r^2) \\ge` ``level`` (50 digits, with a 1e-40 guard)."""
    import mpmath as mp

    if not (0 < float(level) < 1) or not (float(r2) > 0) or int(p) != p or p < 1:
        return False
    with mp.workdps(50):
        cdf = mp.gammainc(mp.mpf(p) / 2, 0, mp.mpf(float(r2)) / 2, regularized=True)
        return bool(cdf >= mp.mpf(float(level)) + mp.mpf(10) ** -40)


def radius2_upper(level, p):
    """The float :math:`\\chi^2_p` quantile at ``level`` (scipy), raised until :func:`radius_covers` holds."""
    from scipy.stats import chi2

    r2 = float(chi2.ppf(level, p))
    for _ in range(200):
        if radius_covers(level, p, r2):
            return r2
        r2 = r2 * (1 + 4 * np.finfo(float).eps) + np.finfo(float).tiny
    raise ArithmeticError(f"no covering chi2 radius found for level {level}, {p} parameters")


def whitening(covariance, L):
    r"""The smallest float ``e`` that :func:`whitening_covers` accepts for ``L`` (a float square root of
    :math:`\Sigma`): the Gershgorin bound of :math:`\Sigma - L L^T` in ball arithmetic, rounded up."""
    import flint

    old = flint.ctx.prec
    try:
        flint.ctx.prec = 200
        S = _arb_mat(covariance)
        return _gershgorin_upper((S + S.transpose()) / 2 - _arb_mat(L) * _arb_mat(L).transpose())
    finally:
        flint.ctx.prec = old


def _gershgorin_upper(E):
    import flint

    best = flint.arb(0)
    for i in range(E.nrows()):
        row = flint.arb(0)
        for j in range(E.ncols()):
            row += abs(E[i, j])
        best = best.max(row)
    return math.nextafter(float(best.upper()), math.inf) if best.is_finite() else math.inf


def whitening_covers(covariance, L, e):
    """True iff :math:`\\lambda_{max}(\\Sigma - L L^T) \\le e` is shown (Gershgorin, ball arithmetic)."""
    if np.shape(covariance) != np.shape(L) or not float(e) >= 0:
        return False
    return bool(whitening(covariance, L) <= float(e))


def constraint_bound(covariance, P, r2):
    r"""A float ``h`` with :math:`E \subseteq \{d^T P d \le h\}`: :math:`r^2 \lVert P \Sigma\rVert_\infty`, rounded up."""
    import flint

    old = flint.ctx.prec
    try:
        flint.ctx.prec = 200
        G = _gershgorin_upper(_arb_mat(P) * _arb_mat(covariance))
        return math.nextafter(float((flint.arb(G) * flint.arb(float(r2))).upper()), math.inf)
    finally:
        flint.ctx.prec = old


def constraint_covers(covariance, P, r2, h):
    """True iff :math:`E \\subseteq \\{d^T P d \\le h\\}` is shown (``P`` exactly symmetric)."""
    P = np.asarray(P, float)
    return bool(np.array_equal(P, P.T) and constraint_bound(covariance, P, r2) <= float(h))


def ellipsoid_expr(beta, centre, P):
    """:math:`(\\beta - \\hat\\beta)^T P (\\beta - \\hat\\beta)` as SX (built the same way by a domain and a replay)."""
    dlt = beta - ca.DM(np.asarray(centre, float))
    return ca.mtimes(dlt.T, ca.mtimes(ca.DM(np.asarray(P, float)), dlt))


def covering_box(centre, covariance, r2):
    """``(lo, hi)``: the bounding box of :math:`E`, widened until :func:`box_covers` holds."""
    c = np.asarray(centre, float)
    h = np.sqrt(r2 * np.maximum(np.diag(covariance), 0.0)) * (1 + 1e-13) + np.finfo(float).tiny
    lo, hi = np.nextafter(c - h, -np.inf), np.nextafter(c + h, np.inf)
    for _ in range(60):
        if box_covers(c, covariance, r2, lo, hi):
            return lo, hi
        h = 2 * h
        lo, hi = c - h, c + h
    raise ArithmeticError("no covering box found")


def box_covers(centre, covariance, r2, lo, hi):
    """True iff the box ``[lo, hi]`` contains :math:`E` (ball arithmetic)."""
    import flint

    old = flint.ctx.prec
    try:
        flint.ctx.prec = 200
        R2 = flint.arb(float(r2))
        for c, s, a, b in zip(np.asarray(centre, float), np.diag(covariance), np.asarray(lo, float), np.asarray(hi, float)):
            need = R2 * flint.arb(float(s))
            for w in (flint.arb(float(b)) - flint.arb(float(c)), flint.arb(float(c)) - flint.arb(float(a))):
                if not (w >= 0 and w * w >= need):
                    return False
        return True
    finally:
        flint.ctx.prec = old


def record(region, r2):
    """The region as a certificate stores it: level, centre, covariance, the radius the proof used."""
    return {"level": float(region.level), "parameters": int(len(region.centre)), "radius2": float(r2),
            "centre": [float(a) for a in region.centre], "covariance": [[float(a) for a in row] for row in region.covariance]}


def same_region(rec, region):
    """True iff a certificate's region record is ``region`` (same floats) and its radius covers its level."""
    try:
        C, S = np.asarray(rec["centre"], float), np.asarray(rec["covariance"], float)
        ok = (float(rec["level"]) == float(region.level) and C.shape == region.centre.shape
              and S.shape == region.covariance.shape and np.array_equal(C, region.centre)
              and np.array_equal(S, region.covariance))
    except (KeyError, TypeError, ValueError):
        return False
    return bool(ok and radius_covers(rec["level"], len(C), rec["radius2"]))
