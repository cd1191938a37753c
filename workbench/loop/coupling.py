"""Coupling between p identical agents (arms): gain tables, their Laplacian, and the structured loop solve.

The agents ``i = 1..p`` of n joints each are coupled by diagonal gains ``K_ij`` (an array
``(p, p, n)``, :func:`coupling_table`; ``K_ii`` unused). The coupling enters through its
weighted Laplacian ``(L X)_i = sum_{j != i} K_ij (X_i - X_j)`` (:func:`laplacian_apply`,
:func:`weighted_sums`). A loop in which every agent's unknown ``a_i`` feeds the others through
``L`` leads to the linear system ``(blockdiag(A_i) + blockdiag(T_i) L) a = r``:
:func:`solve_structured` solves it in ``O(p n^3)`` for a uniform all-to-all coupling
(:func:`is_uniform`), densely otherwise; :func:`loop_matrix` assembles the dense matrix and
:func:`loop_condition` its condition number. Every function takes CasADi SX or numpy values.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import WorkbenchError, check_vector

__all__ = ["coupling_table", "is_uniform", "laplacian_apply", "weighted_sums", "solve_structured", "loop_matrix",
           "loop_condition"]


def coupling_table(p, n, spec=None):
    """The coupling gains ``K_ij`` between p agents of n joints as an array ``(p, p, n)`` (diagonals).

    Parameters
    ----------
    p, n : int
        Number of arms and of joints.
    spec : None, float, dict or array_like
        ``None``: all-to-all with gain 0.5. A number ``g`` or a dict ``{"kind": "all-to-all", "gain": g}``: ``K_ij = g I``
        (``g`` may be a list of n per-joint gains); ``"total": c`` instead of ``"gain"`` sets every
        arm's total coupling ``sum_j K_ij = c I`` (``K_ij = c/(p - 1)`` all-to-all, ``c/2`` ring).
        ``{"kind": "ring", "gain": g}``: arm
        ``i`` coupled to ``i +- 1 (mod p)``. ``{"kind": "table", "table": T}`` or an array:
        ``T`` of shape ``(p, p)`` (scalar gains) or ``(p, p, n)``. ``K_ii`` is set to 0 (unused).

    Raises
    ------
    WorkbenchError
        Bad shape, non-finite or negative gains (each ``K_ij`` a positive semi-definite diagonal).
    """
    if p < 1 or n < 1:
        raise WorkbenchError(f"coupling needs p >= 1 arms and n >= 1 joints, got p={p}, n={n}")
    if spec is None:
        spec = {"kind": "all-to-all", "gain": 0.5}
    if isinstance(spec, (int, float, list, tuple, np.ndarray)) and np.ndim(spec) <= 1:
        spec = {"kind": "all-to-all", "gain": spec}
    elif not isinstance(spec, dict):
        spec = {"kind": "table", "table": spec}
    kind = spec.get("kind", "all-to-all")
    unknown = set(spec) - {"kind", "gain", "table", "total"}
    if unknown:
        raise WorkbenchError(f"coupling: unknown key(s) {', '.join(sorted(unknown))}")

    if "total" in spec and "gain" in spec:
        raise WorkbenchError("coupling: give 'gain' (per pair) or 'total' (per arm), not both")

    def gain():
        if "total" in spec:  # every arm's total coupling sum_j K_ij = total: K_ij = total / (number of neighbours)
            nb = (p - 1) if kind == "all-to-all" else min(2, p - 1)
            tot = np.atleast_1d(np.asarray(spec["total"], dtype=float))
            g = tot / max(nb, 1)
        else:
            g = np.atleast_1d(np.asarray(spec.get("gain", 0.5), dtype=float))
        if g.size == 1:
            g = np.full(n, float(g[0]))
        return check_vector("coupling gain", g, n)

    if kind == "all-to-all":
        K = np.broadcast_to(gain(), (p, p, n)).copy()
    elif kind == "ring":
        g = gain()
        K = np.zeros((p, p, n))
        for i in range(p):
            for j in ((i + 1) % p, (i - 1) % p):
                if j != i:
                    K[i, j] = g
    elif kind == "table":
        try:
            T = np.asarray(spec.get("table"), dtype=float)
        except (TypeError, ValueError):
            raise WorkbenchError("coupling table must be numeric") from None
        if T.shape == (p, p):
            T = np.repeat(T[:, :, None], n, axis=2)
        if T.shape != (p, p, n):
            raise WorkbenchError(f"coupling table must have shape ({p}, {p}) or ({p}, {p}, {n}), got {T.shape}")
        K = T.copy()
    else:
        raise WorkbenchError(f"unknown coupling kind {kind!r}; known: all-to-all, ring, table")
    if not np.all(np.isfinite(K)):
        raise WorkbenchError("coupling gains must be finite")
    for i in range(p):
        K[i, i] = 0.0
    if np.any(K < 0):
        raise WorkbenchError("coupling gains K_ij must be >= 0 (a positive semi-definite diagonal)")
    return K


def is_uniform(K):
    """``(True, G)`` if every off-diagonal ``K_ij`` equals one diagonal ``G`` (all-to-all), else ``(False, None)``."""
    p = K.shape[0]
    if p == 1:
        return True, np.zeros(K.shape[2])
    G = K[0, 1] if p > 1 else K[0, 0]
    off = ~np.eye(p, dtype=bool)
    return (bool(np.all(K[off] == G)), G.copy()) if np.all(K[off] == G) else (False, None)


def laplacian_apply(K, X):
    """The weighted Laplacian of the coupling applied to one n-vector per agent.

    .. math::

        (L X)_i = \\sum_{j \\ne i} K_{ij} (X_i - X_j) = d_i X_i - w_i,
        \\qquad d_i = \\sum_{j \\ne i} K_{ij}

    Parameters
    ----------
    K : numpy.ndarray (p, p, n)
        Coupling gains (:func:`coupling_table`).
    X : list of p n-vectors
        CasADi SX or numpy.

    Returns
    -------
    list of p n-vectors
        ``(L X)_i``, with ``w`` of :func:`weighted_sums`.
    """
    p = len(X)
    w = weighted_sums(K, X)
    deg = [sum(K[i, j] for j in range(p) if j != i) for i in range(p)]
    return [_scaled(deg[i], X[i]) - w[i] for i in range(p)]


def _scaled(k, x):
    """``diag(k) x`` for an SX or numpy vector ``x``."""
    return k * x if isinstance(x, np.ndarray) else ca.DM(k) * x


def weighted_sums(K, X):
    """The coupling-weighted sums ``w_i = sum_{j != i} K_ij X_j`` of one n-vector per agent.

    Parameters
    ----------
    K : numpy.ndarray (p, p, n)
        Coupling gains (:func:`coupling_table`).
    X : list of p n-vectors
        CasADi SX or numpy.

    Returns
    -------
    list of p n-vectors
        For a uniform coupling ``K_ij = G`` computed as ``G (s - X_i)`` with ``s = sum_j X_j``
        (``O(p)`` terms instead of ``O(p^2)``).
    """
    p = len(X)
    uni, G = is_uniform(K)
    if uni:
        s = X[0]
        for j in range(1, p):
            s = s + X[j]
        return [_scaled(G, s - X[i]) for i in range(p)]
    out = []
    for i in range(p):
        acc = 0 * X[i]
        for j in range(p):
            if j != i and np.any(K[i, j]):
                acc = acc + _scaled(K[i, j], X[j])
        out.append(acc)
    return out


def solve_structured(A, T, r, K):
    """Solve ``(blockdiag(A_i) + blockdiag(T_i) L) x = r`` with the structure of ``L``.

    Parameters
    ----------
    A, T : lists of p (n x n) SX/DM matrices
    r : list of p n-vectors
    K : numpy.ndarray (p, p, n)
        Coupling gains; ``(L x)_i = sum_{j != i} K_ij (x_i - x_j)``.

    Returns
    -------
    list of p n-vectors

    Notes
    -----
    Uniform all-to-all ``K_ij = G``: ``B_i = A_i + p T_i G``, ``x_i = B_i^{-1} (r_i + T_i G s)``,
    ``(I - sum_i B_i^{-1} T_i G) s = sum_i B_i^{-1} r_i`` -- ``p`` solves of size ``n`` and
    one capacitance solve (``O(p n^3)``). Otherwise the dense ``pn x pn`` matrix is
    assembled and solved (``O((pn)^3)``).
    """
    p = len(r)
    n = r[0].shape[0]
    uni, G = is_uniform(K)
    if uni:
        Gd = ca.diag(ca.DM(G))
        if p == 1:
            return [ca.solve(A[0], r[0])]
        ys, Cs = [], []
        Csum = ca.SX.zeros(n, n)
        ysum = ca.SX.zeros(n, 1)
        for i in range(p):
            Bi = A[i] + p * ca.mtimes(T[i], Gd)
            sol = ca.solve(Bi, ca.horzcat(r[i], T[i]))
            ys.append(sol[:, 0])
            Cs.append(sol[:, 1:])
            ysum = ysum + sol[:, 0]
            Csum = Csum + sol[:, 1:]
        s = ca.solve(ca.DM.eye(n) - ca.mtimes(Csum, Gd), ysum)
        Gs = ca.mtimes(Gd, s)
        return [ys[i] + ca.mtimes(Cs[i], Gs) for i in range(p)]
    big = loop_matrix(A, T, K)
    x = ca.solve(big, ca.vertcat(*r))
    return [x[i * n : (i + 1) * n] for i in range(p)]


def loop_matrix(A, T, K):
    """The dense ``pn x pn`` loop matrix ``blockdiag(A_i) + blockdiag(T_i) L`` (SX or numpy)."""
    p, n = K.shape[0], K.shape[2]
    numeric = isinstance(A[0], np.ndarray)
    Lbig = np.zeros((p * n, p * n))
    for i in range(p):
        for j in range(p):
            if i != j:
                Lbig[i * n : (i + 1) * n, i * n : (i + 1) * n] += np.diag(K[i, j])
                Lbig[i * n : (i + 1) * n, j * n : (j + 1) * n] -= np.diag(K[i, j])
    if numeric:
        from scipy.linalg import block_diag

        return block_diag(*A) + block_diag(*T) @ Lbig
    return ca.diagcat(*A) + ca.mtimes(ca.diagcat(*T), ca.DM(Lbig))


def loop_condition(A, T, K):
    """The 2-norm condition number of the dense loop matrix at numeric blocks (``inf`` if singular).

    Parameters
    ----------
    A, T : lists of p numpy (n x n) arrays
    K : numpy.ndarray (p, p, n)

    Returns
    -------
    cond : float
        ``inf`` when the smallest singular value is 0.
    sigma_min : float
        The smallest singular value.

    Raises
    ------
    WorkbenchError
        If the matrix has a non-finite entry.
    """
    M = loop_matrix([np.asarray(a, float) for a in A], [np.asarray(b, float) for b in T], K)
    if not np.all(np.isfinite(M)):
        raise WorkbenchError("loop matrix not finite")
    sv = np.linalg.svd(M, compute_uv=False)
    return (float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")), float(sv[-1])
