r"""Hurwitz stability of constant matrices, exactly: characteristic polynomial + Liénard--Chipart.

The double entries of ``A`` are the exact rationals they are. The characteristic polynomial

.. math:: \chi_A(s) = \det(sI - A) = s^n + a_{n-1} s^{n-1} + \dots + a_0

is computed exactly (python-flint ``fmpq_mat.charpoly``), then the Liénard--Chipart
criterion decides, in exact rationals, whether every root has negative real part:

.. math::

   A \text{ Hurwitz} \iff a_k > 0 \ (k = 0 \dots n-1) \ \text{and}\
   \Delta_{n-1} > 0,\ \Delta_{n-3} > 0,\ \dots

with :math:`\Delta_k` the leading principal minors of the Hurwitz matrix
:math:`H_{ij} = a_{n - 2j + i}` (``a_n = 1``, out-of-range coefficients 0). The criterion is
an equivalence, so a violated condition (``<= 0``: Hurwitz is strict, a zero margin never
holds) proves that ``A`` is *not* Hurwitz. :func:`verify_hurwitz` re-checks a certificate
through independent routes: the characteristic polynomial by the Faddeev--LeVerrier
recursion in ``fractions.Fraction``, every Hurwitz minor by fraction-free elimination.
"""
from __future__ import annotations

import hashlib
from fractions import Fraction

import numpy as np

from .arb_backend import flint  # python-flint, imported on first use

__all__ = ["charpoly_exact", "lienard_chipart", "hurwitz_exact", "verify_hurwitz", "HurwitzMatrices"]

#: Exact coefficients are stored in the certificate up to this many characters (else a SHA-256).
MAX_EXACT_CHARS = 4000


def _fracs(A):
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"Hurwitz test: A must be square, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError("Hurwitz test: A has non-finite entries")
    return [[Fraction(float(v)) for v in row] for row in A]


def charpoly_exact(A):
    """Coefficients ``[a_0, ..., a_{n-1}, 1]`` (Fractions) of :math:`\\det(sI - A)` (python-flint)."""
    F = _fracs(A)
    n = len(F)
    M = flint.fmpq_mat(n, n, [flint.fmpq(v.numerator, v.denominator) for row in F for v in row])
    p = M.charpoly()
    return [Fraction(int(c.p), int(c.q)) for c in p.coeffs()]


def _charpoly_leverrier(F):
    """Independent route: Faddeev--LeVerrier in exact rationals, ``[a_0, ..., 1]``."""
    n = len(F)
    coeffs = [Fraction(0)] * (n + 1)
    coeffs[n] = Fraction(1)
    Mk = [[Fraction(0)] * n for _ in range(n)]
    for k in range(1, n + 1):
        # M_k = A M_{k-1} + c_{n-k+1} I ;  c_{n-k} = -tr(A M_k) / k
        AM = [[sum(F[i][l] * Mk[l][j] for l in range(n)) for j in range(n)] for i in range(n)]
        for i in range(n):
            AM[i][i] += coeffs[n - k + 1]
        Mk = AM
        tr = sum(sum(F[i][l] * Mk[l][i] for l in range(n)) for i in range(n))
        coeffs[n - k] = -tr / k
    return coeffs


def _hurwitz_matrix(coeffs, k):
    n = len(coeffs) - 1
    a = lambda m: coeffs[m] if 0 <= m <= n else Fraction(0)  # noqa: E731 - coefficient of s^m
    # H_ij = a_{n - 2j + i} (1-based i, j): first row a_{n-1}, a_{n-3}, ...
    return [[a(n - 2 * (j + 1) + (i + 1)) for j in range(k)] for i in range(k)]


def _det_flint(M):
    k = len(M)
    if k == 0:
        return Fraction(1)
    d = flint.fmpq_mat(k, k, [flint.fmpq(v.numerator, v.denominator) for row in M for v in row]).det()
    return Fraction(int(d.p), int(d.q))


def _det_fraction(M):
    """Gaussian elimination in Fractions (independent of flint)."""
    A = [row[:] for row in M]
    k = len(A)
    det = Fraction(1)
    for c in range(k):
        piv = next((r for r in range(c, k) if A[r][c] != 0), None)
        if piv is None:
            return Fraction(0)
        if piv != c:
            A[c], A[piv] = A[piv], A[c]
            det = -det
        det *= A[c][c]
        for r in range(c + 1, k):
            f = A[r][c] / A[c][c]
            if f:
                A[r] = [x - f * y for x, y in zip(A[r], A[c])]
    return det


def lienard_chipart(coeffs, det=_det_flint):
    """The Liénard--Chipart conditions of the monic polynomial ``coeffs`` (``[a_0, ..., 1]``).

    Returns
    -------
    list of (str, Fraction)
        ``(label, value)``: the polynomial is Hurwitz iff every value is ``> 0``.
    """
    n = len(coeffs) - 1
    out = [(f"a_{k}", coeffs[k]) for k in range(n)]
    for k in range(n - 1, 0, -2):
        out.append((f"Delta_{k}", det(_hurwitz_matrix(coeffs, k))))
    return out


def _exact_str(v):
    return f"{v.numerator}/{v.denominator}" if v.denominator != 1 else str(v.numerator)


def _digest(values):
    return hashlib.sha256(";".join(_exact_str(v) for v in values).encode()).hexdigest()


def hurwitz_exact(A):
    """Decide exactly whether the constant matrix ``A`` is Hurwitz.

    Returns
    -------
    (bool, dict)
        The verdict and the record: the characteristic polynomial (exact coefficients, or
        their SHA-256 when long, plus doubles for reading), the conditions with their exact
        sign and value, and the first violated condition when not Hurwitz.
    """
    coeffs = charpoly_exact(A)
    conds = lienard_chipart(coeffs)
    ok = all(v > 0 for _, v in conds)
    exact = [_exact_str(v) for v in coeffs]
    rec = {
        "n": len(coeffs) - 1,
        "charpoly_float": [float(v) for v in coeffs],
        "conditions": [{"label": lab, "positive": bool(v > 0), "sign": (v > 0) - (v < 0), "value_float": float(v)} for lab, v in conds],
    }
    if sum(len(s) for s in exact) <= MAX_EXACT_CHARS:
        rec["charpoly_exact"] = exact
    else:
        rec["charpoly_sha256"] = _digest(coeffs)
    rec["conditions_sha256"] = _digest([v for _, v in conds])
    if not ok:
        rec["violated"] = next(lab for lab, v in conds if not v > 0)
    return ok, rec


def verify_hurwitz(A, rec):
    """Re-check one matrix's record by independent routes (Faddeev--LeVerrier, Fraction minors)."""
    F = _fracs(A)
    coeffs = _charpoly_leverrier(F)
    if "charpoly_exact" in rec:
        if [_exact_str(v) for v in coeffs] != rec["charpoly_exact"]:
            return False
    elif _digest(coeffs) != rec.get("charpoly_sha256"):
        return False
    conds = lienard_chipart(coeffs, det=_det_fraction)
    if _digest([v for _, v in conds]) != rec.get("conditions_sha256"):
        return False
    signs = [(v > 0) - (v < 0) for _, v in conds]
    return signs == [c["sign"] for c in rec["conditions"]] and all(s > 0 for s in signs)


class HurwitzMatrices:
    """The claim a ``routh-hurwitz`` certificate refers to: one or more constant matrices."""

    kind = "hurwitz"

    def __init__(self, matrices):
        self.matrices = [np.asarray(A, dtype=float) for A in matrices]

    def certificate_claim(self):
        return self

    def verify(self, data):
        recs = data.get("matrices", [])
        if len(recs) != len(self.matrices):
            return False
        return all(verify_hurwitz(A, r) for A, r in zip(self.matrices, recs))


def as_matrices(hurwitz):
    """A ``Cond(hurwitz=...)`` value as a list of square float matrices (one matrix, or a
    sequence of them: the claim's operating points)."""
    if isinstance(hurwitz, (list, tuple)) and hurwitz and np.asarray(hurwitz[0]).ndim == 2:
        return [np.asarray(A, dtype=float) for A in hurwitz]
    a = np.asarray(hurwitz, dtype=float)
    if a.ndim == 3:
        return list(a)
    return [a]
