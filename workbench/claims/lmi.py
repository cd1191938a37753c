r"""Lyapunov LMIs and eigenvalue enclosures: :func:`lyapunov_lmi`, :func:`check_lyapunov_certificate`, :func:`hurwitz_refute`.

Existence of :math:`P \succ 0` with :math:`A^T P + P A \prec 0`: solved by cvxpy
(Clarabel), then re-verified *exactly* (rational :math:`LDL^T` of :math:`P` and
:math:`-(A^T P + P A)`).
"""
from __future__ import annotations

import numpy as np

from .arb_backend import flint  # python-flint, imported on first use
from .exact import frac, ldl_frac

__all__ = ["lyapunov_lmi", "check_lyapunov_certificate", "hurwitz_refute"]


def lyapunov_lmi(A, decay=0.0):
    """Find :math:`P \\succ 0` with :math:`A^T P + P A + 2\\,\\mathrm{decay}\\,P \\prec 0` (cvxpy + Clarabel).

    Returns ``(True, certificate)`` with ``P`` verified exactly (rational ``LDL^T``), or
    ``(None, reason)``.
    """
    import cvxpy as cp

    A = np.asarray(A, float)
    n = A.shape[0]
    # scale A for conditioning; P for the scaled problem is a P for A (same sign pattern)
    sc = max(1.0, float(np.max(np.abs(A))))
    As = A / sc
    P = cp.Variable((n, n), symmetric=True)
    cons = [P >> np.eye(n), As.T @ P + P @ As + 2 * decay / sc * P << -np.eye(n) * 1e-3]
    prob = cp.Problem(cp.Minimize(cp.trace(P)), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except Exception as exc:  # pragma: no cover - solver failure
        return None, f"SDP solver failed ({type(exc).__name__})"
    if P.value is None or prob.status not in ("optimal", "optimal_inaccurate"):
        return None, f"SDP status {prob.status}"
    Pv = 0.5 * (P.value + P.value.T)
    Pv = Pv / np.max(np.abs(Pv))
    Pv = 0.5 * (Pv + Pv.T)
    ok, why = check_lyapunov_certificate(A, Pv, decay)
    if not ok:
        return None, f"the SDP's P does not verify exactly ({why})"
    return True, {"method": "lmi", "data": {"P": Pv.tolist(), "A": A.tolist(), "decay": decay, "verified": "exact rational LDL^T of P and -(A^T P + P A + 2 decay P)"}}


def check_lyapunov_certificate(A, P, decay=0.0):
    """Exact check: :math:`P \\succ 0` and :math:`-(A^T P + P A + 2\\,\\mathrm{decay}\\,P) \\succ 0` in rationals."""
    A = np.asarray(A, float)
    P = np.asarray(P, float)
    n = A.shape[0]
    Af = [[frac(A[i, j]) for j in range(n)] for i in range(n)]
    Pf = [[frac(P[i, j]) for j in range(n)] for i in range(n)]
    for i in range(n):
        for j in range(i):
            Pf[i][j] = Pf[j][i]
    dec = frac(decay)
    Q = [[-(sum(Af[k][i] * Pf[k][j] for k in range(n)) + sum(Pf[i][k] * Af[k][j] for k in range(n)) + 2 * dec * Pf[i][j]) for j in range(n)] for i in range(n)]
    ok1, _ = ldl_frac(Pf)
    ok2, _ = ldl_frac(Q)
    if not ok1:
        return False, "P not positive definite"
    if not ok2:
        return False, "A^T P + P A not negative definite"
    return True, ""


def hurwitz_refute(A, decay=0.0):
    """A rigorous eigenvalue enclosure of ``A`` with real part >= -decay, or None (python-flint ``acb_mat``)."""
    A = np.asarray(A, float)
    n = A.shape[0]
    M = flint.acb_mat([[flint.acb(float(A[i, j])) for j in range(n)] for i in range(n)])
    try:
        ev = M.eig(multiple=True)
    except Exception:  # pragma: no cover - enclosure failed
        return None
    for lam in ev:
        if lam.real.lower() >= -decay:
            return {"eigenvalue": lam.str(15, radius=True), "real_part_lower_bound": float(lam.real.lower())}
    return None

