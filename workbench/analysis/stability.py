"""Small linear-algebra verdicts of the observer design: Routh-Hurwitz, PBH, eigenvalue matching.
"""
from __future__ import annotations

import numpy as np

from .numbers import complex_list, complex_pair

__all__ = ["routh_hurwitz", "pbh_modes", "match_residual"]

_REL = 1e-9  # relative rank tolerance of the PBH tests


def routh_hurwitz(coeffs):
    """Hurwitz test of the monic polynomial with coefficients ``[1, c1, ..., ck]`` by the Routh array.

    Returns
    -------
    dict
        ``hurwitz`` (bool), ``first_column`` (Routh), ``roots``, ``max_real_part``.
    """
    c = np.asarray([1.0] + [float(v) for v in coeffs])
    k = len(c) - 1
    rows = [c[0::2].copy(), c[1::2].copy()]
    width = len(rows[0])
    rows = [np.pad(r, (0, width - len(r))) for r in rows]
    ok = True
    for _ in range(k - 1):
        a, b = rows[-2], rows[-1]
        if b[0] == 0:
            ok = False
            break
        new = np.zeros(width)
        for j in range(width - 1):
            new[j] = (b[0] * a[j + 1] - a[0] * b[j + 1]) / b[0]
        rows.append(new)
    first = [float(r[0]) for r in rows[: k + 1]]
    ok = ok and len(first) == k + 1 and all(v > 0 for v in first)
    roots = np.roots(c)
    return {"hurwitz": bool(ok), "first_column": first, "roots": complex_list(roots),
            "max_real_part": float(np.max(roots.real)) if k else None}


def pbh_modes(A, M, *, dual=False):
    """PBH test: the eigenvalues of ``A`` that ``M`` does not see.

    ``dual=False``: unobservable modes of ``(A, M)`` (rank ``[lambda I - A; M] < n``);
    ``dual=True``: uncontrollable modes of ``(A, M)`` (rank ``[lambda I - A, M] < n``).

    Returns
    -------
    list of dict
        ``{"eigenvalue", "rank", "sigma_min_rel"}`` per mode that fails.
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    bad = []
    lam = np.linalg.eigvals(A)
    scale = max(1.0, np.linalg.norm(A, 2), np.linalg.norm(M, 2))
    seen = []
    for l in lam:
        if any(abs(l - s) < 1e-9 * scale for s in seen):
            continue
        seen.append(l)
        P = np.hstack([l * np.eye(n) - A, M]) if dual else np.vstack([l * np.eye(n) - A, M])
        s = np.linalg.svd(P, compute_uv=False)
        rank = int(np.sum(s > _REL * scale))
        if rank < n:
            bad.append({"eigenvalue": complex_pair(l), "rank": rank, "sigma_min_rel": float(s[min(n, len(s)) - 1] / scale)})
    return bad


def match_residual(a, b):
    """Max distance of the optimal one-to-one matching of two eigenvalue lists."""
    from scipy.optimize import linear_sum_assignment

    a, b = np.asarray(a), np.asarray(b)
    if a.size != b.size:
        return float("inf")
    D = np.abs(a[:, None] - b[None, :])
    r, c = linear_sum_assignment(D)
    return float(D[r, c].max()) if a.size else 0.0
