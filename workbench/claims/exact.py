r"""Exact rational linear algebra: :func:`ldl_exact` (with a witness), :func:`ldl_frac`, :func:`psd_exact`.

A constant symmetric matrix (its doubles are exact rationals) factorised :math:`P = L D L^T`
in ``fractions.Fraction``; all pivots :math:`d_k > 0` proves :math:`P \succ 0` (with
symmetric pivoting for ``psd``).
"""
from __future__ import annotations

from fractions import Fraction

import numpy as np

__all__ = ["frac", "ldl_exact", "ldl_frac", "psd_exact"]


def frac(v):
    """``v`` as an exact ``Fraction`` (a double is the rational it is)."""
    return v if isinstance(v, Fraction) else Fraction(float(v))


def ldl_exact(P, sense="pd"):
    """Exact symmetric :math:`LDL^T` (with symmetric pivoting) of a constant matrix.

    Parameters
    ----------
    P : array (n, n) or list of lists of Fraction
        Doubles (read as the exact rationals they are), or exact rationals (a matrix
        evaluated exactly at a rational point, :mod:`.strict`); must be symmetric.
    sense : {"pd", "psd", "nd", "nsd"}

    Returns
    -------
    (bool, dict)
        Whether the sense holds exactly, and ``{"pivots": [...], "order": [...]}`` (pivots as
        ``"p/q"`` strings) or, when it fails, the exact witness vector ``u`` with
        :math:`u^T s P u` (``s = -1`` for the negative senses).
    """
    A = P if isinstance(P, list) else np.asarray(P, dtype=float)
    n = len(A)
    s = 1 if sense in ("pd", "psd") else -1
    strict = sense in ("pd", "nd")
    M = [[s * frac(A[i][j]) for j in range(n)] for i in range(n)]
    orig = [row[:] for row in M]
    for i in range(n):
        for j in range(n):
            if M[i][j] != M[j][i]:
                raise ValueError("ldl_exact: matrix is not symmetric")
    perm = list(range(n))
    pivots = []
    L = [[Fraction(0)] * n for _ in range(n)]
    k = 0
    active = list(range(n))
    while active:
        # choose the largest diagonal among the active indices (symmetric pivoting)
        j = max(active, key=lambda a: M[a][a])
        d = M[j][j]
        if d <= 0:
            if d < 0 or strict or any(M[j][b] != 0 for b in active):
                u = _witness(orig, M, j, active, L, perm[:k], strict)
                return False, {"witness_u": [str(x) for x in u], "uPu": str(_qf(orig, u) * s), "pivots": [str(p) for p in pivots]}
            # psd: zero pivot with a zero row, drop it
            active.remove(j)
            pivots.append(d)
            perm[k] = j
            k += 1
            continue
        pivots.append(d)
        perm[k] = j
        k += 1
        active.remove(j)
        for a in active:
            L[a][j] = M[a][j] / d
        for a in active:
            for b in active:
                M[a][b] -= L[a][j] * M[j][b]
    return True, {"pivots": [str(p) for p in pivots], "order": perm}


def _qf(A, u):
    n = len(u)
    return sum(u[i] * A[i][j] * u[j] for i in range(n) for j in range(n))


def _witness(orig, M, j, active, L, done, strict):
    """A rational vector u with u^T A u <= 0 from the failed elimination (exact)."""
    n = len(orig)
    # solve for u with unit weight on j and the eliminated coordinates back-substituted
    best = None
    cands = [j] + [b for b in active if b != j]
    for jj in cands:
        for extra in [None] + [b for b in active if b != jj]:
            e = [Fraction(0)] * n
            e[jj] = Fraction(1)
            if extra is not None:
                # direction mixing two active coordinates: pick t minimising the 2x2 form
                b, c = M[jj][extra], M[extra][extra]
                if c > 0:
                    e[extra] = -b / c
                else:
                    e[extra] = Fraction(1) if b <= 0 else Fraction(-1)
            # back-substitute eliminated variables in reverse order: u_p = -sum L[i][p] u_i
            u = e[:]
            for p in reversed(done):
                u[p] = -sum(L[i][p] * u[i] for i in range(n) if i != p and L[i][p] != 0)
            q = _qf(orig, u)
            if best is None or q < best[0]:
                best = (q, u)
            if q < 0 or (strict and q == 0 and any(x != 0 for x in u)):
                return u
    return best[1]


def ldl_frac(M):
    """Plain LDL^T on a Fraction matrix: (all pivots > 0, pivots)."""
    n = len(M)
    A = [row[:] for row in M]
    piv = []
    for k in range(n):
        d = A[k][k]
        piv.append(d)
        if d <= 0:
            return False, piv
        for i in range(k + 1, n):
            l = A[i][k] / d
            for j in range(k + 1, n):
                A[i][j] -= l * A[k][j]
    return True, piv



def _psd_frac(M):
    """Exact PSD test of a symmetric Fraction matrix (symmetric pivoting; zero pivots need zero rows)."""
    n = len(M)
    A = [row[:] for row in M]
    active = list(range(n))
    while active:
        j = max(active, key=lambda a: A[a][a])
        d = A[j][j]
        if d < 0:
            return False
        active.remove(j)
        if d == 0:
            if any(A[j][b] != 0 for b in active):
                return False
            continue
        for a in active:
            l = A[a][j] / d
            if l:
                for b in active:
                    A[a][b] -= l * A[j][b]
    return True


def psd_exact(M):
    """Exact PSD test of a symmetric matrix of Fractions (symmetric pivoting; zero pivots need zero rows)."""
    return _psd_frac(M)

