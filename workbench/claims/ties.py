"""Deterministic order of candidate points (counterexamples, IPOPT starts, worst points).

Two candidates whose scores agree to :data:`TIE_DIGITS` significant digits are a tie:
the last bits of a floating-point score depend on the BLAS kernel and the CPU's vector
instructions, so they must not decide which point is reported. Ties are broken by the
point itself, compared lexicographically on its coordinates rounded to the same digits
(the smallest first). The order is then the same on every machine unless a score or a
coordinate lies within round-off of a rounding boundary at the 10th digit.
"""
from __future__ import annotations

import numpy as np

__all__ = ["TIE_DIGITS", "round_sig", "rank", "canonical_eigvec"]

#: Significant digits at which scores (and coordinates) are compared; equal there is a tie.
TIE_DIGITS = 10


def round_sig(a, digits=TIE_DIGITS):
    """``a`` (array) rounded to ``digits`` significant digits (decimal, correctly rounded);
    NaN and infinities unchanged, ``-0.0`` becomes ``0.0``."""
    a = np.asarray(a, dtype=float)
    flat = [float(f"{v:.{digits}g}") + 0.0 if np.isfinite(v) else float(v) for v in a.ravel()]
    return np.array(flat, dtype=float).reshape(a.shape)


def rank(score, X, *, descending=True, digits=TIE_DIGITS):
    """Indices of the columns of ``X`` (points, one per column) ordered by ``score``.

    ``descending``: the largest score first (else the smallest). Scores are compared at
    ``digits`` significant digits; ties go to the lexicographically smallest point (its
    coordinates rounded to ``digits``). Non-finite scores (NaN, and -inf / +inf used to
    mask points out) come last, in the same rule among themselves.
    """
    s = round_sig(np.asarray(score, dtype=float).ravel(), digits)
    key = -s if descending else s
    key = np.where(np.isnan(key), np.inf, key)
    X = np.asarray(X, dtype=float)
    if X.ndim == 1:
        X = X[None, :]
    Xr = round_sig(X, digits) if X.size else X
    # np.lexsort: the last key is the primary one; the point's first coordinate before its second
    keys = [np.nan_to_num(Xr[k], nan=np.inf) for k in range(Xr.shape[0] - 1, -1, -1)] + [key]
    return np.lexsort(keys)


def canonical_eigvec(w, U, k=0, rel=1e-9):
    """A unit vector of the eigenspace of ``w[k]`` that does not depend on round-off.

    ``w, U = numpy.linalg.eigh(P)``. LAPACK's eigenvectors carry an arbitrary sign, and for a
    repeated eigenvalue (eigenvalues within ``rel (1 + max |w|)`` of ``w[k]``) an arbitrary
    basis: both differ between BLAS kernels. The eigenspace's projector ``Q Q^T`` does not;
    the vector returned is its column ``j`` normalised, ``j`` the first index whose diagonal
    entry exceeds half the average ``m / n`` (``m`` the eigenspace's dimension), with ``u_j > 0``.
    """
    w = np.asarray(w, dtype=float)
    U = np.asarray(U, dtype=float)
    n = U.shape[0]
    close = np.nonzero(np.abs(w - w[k]) <= rel * (1.0 + np.max(np.abs(w))))[0]
    Q = U[:, close]
    Pr = Q @ Q.T
    diag = np.diag(Pr)
    j = int(np.nonzero(diag > 0.5 * close.size / n)[0][0])
    u = Pr[:, j] / np.sqrt(diag[j])
    return u / np.linalg.norm(u)
