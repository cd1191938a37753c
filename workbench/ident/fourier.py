r"""Finite Fourier series joint trajectories (Swevers et al. 1997, Gaz et al. 2019).

Per joint ``k``, with :math:`\omega_f = 2\pi f_0` (``base_frequency`` :math:`f_0`) and ``L``
harmonics,

.. math::

    q_k(t) = q_{0,k} + \sum_{l=1}^{L} \frac{a_{k,l}}{l\omega_f}\sin(l\omega_f t)
                                   - \frac{b_{k,l}}{l\omega_f}\cos(l\omega_f t),

    \dot q_k(t) = \sum_l a_{k,l}\cos(l\omega_f t) + b_{k,l}\sin(l\omega_f t),\qquad
    \ddot q_k(t) = \sum_l l\omega_f\,(b_{k,l}\cos(l\omega_f t) - a_{k,l}\sin(l\omega_f t)).

The trajectory is periodic with period :math:`T = 1/f_0` and linear in the coefficients
``x_k = (a_k, b_k, q_{0,k})``: ``q_k(t) = P(t) x_k`` with the rows of :func:`basis`.
Starting (and, by periodicity, ending every period) at rest is the pair of linear
constraints :math:`\sum_l a_{k,l} = 0` and :math:`\sum_l l\, b_{k,l} = 0`
(:func:`rest_constraints`).
"""
from __future__ import annotations

import numpy as np

__all__ = ["basis", "rest_constraints", "evaluate", "random_coefficients", "scale_to_limits", "limit_ratio"]


def basis(t, harmonics, base_frequency):
    """``(P, Pd, Pdd)``: each ``len(t) x (2 L + 1)``, so that ``q = P x``, ``qd = Pd x``, ``qdd = Pdd x``
    for one joint's coefficients ``x = (a_1..a_L, b_1..b_L, q0)``."""
    t = np.asarray(t, dtype=float).ravel()
    L = int(harmonics)
    w = 2 * np.pi * float(base_frequency) * np.arange(1, L + 1)
    s, c = np.sin(np.outer(t, w)), np.cos(np.outer(t, w))
    one, zero = np.ones((t.size, 1)), np.zeros((t.size, 1))
    P = np.hstack([s / w, -c / w, one])
    Pd = np.hstack([c, s, zero])
    Pdd = np.hstack([-s * w, c * w, zero])
    return P, Pd, Pdd


def rest_constraints(harmonics):
    """``E`` (2 x (2 L + 1)) with ``E x = 0`` iff the joint is at rest at ``t = 0`` (so at every period)."""
    L = int(harmonics)
    E = np.zeros((2, 2 * L + 1))
    E[0, :L] = 1.0
    E[1, L:2 * L] = np.arange(1, L + 1)
    return E


def evaluate(X, t, harmonics, base_frequency):
    """``(q, qd, qdd)`` (each ``len(t) x n``) of the coefficients ``X`` ((2 L + 1) x n, one column per joint)."""
    P, Pd, Pdd = basis(t, harmonics, base_frequency)
    X = np.asarray(X, dtype=float)
    return P @ X, Pd @ X, Pdd @ X


def random_coefficients(n, harmonics, rng):
    """Random coefficients ((2 L + 1) x n) at rest at ``t = 0`` (projected onto :func:`rest_constraints`),
    with ``q0 = 0``; scale them with :func:`scale_to_limits`."""
    L = int(harmonics)
    E = rest_constraints(L)[:, :2 * L]
    N = np.eye(2 * L) - np.linalg.pinv(E) @ E
    X = np.zeros((2 * L + 1, n))
    X[:2 * L] = N @ rng.standard_normal((2 * L, n))
    return X


def scale_to_limits(X, grid, harmonics, base_frequency, lower, upper, vmax, amax, fraction=1.0):
    """Scale each joint's harmonic coefficients (and centre its offset) so that over ``grid`` the
    position stays within ``fraction`` of the half-range about the middle of ``[lower, upper]`` and
    ``|qd| <= fraction vmax``, ``|qdd| <= fraction amax``. Infinite bounds do not constrain."""
    X = np.array(X, dtype=float)
    X[-1] = 0.0
    q, qd, qdd = evaluate(X, grid, harmonics, base_frequency)
    for k in range(X.shape[1]):
        mid = 0.5 * (lower[k] + upper[k]) if np.isfinite(lower[k]) and np.isfinite(upper[k]) else 0.0
        dq = q[:, k] - 0.5 * (q[:, k].max() + q[:, k].min())
        ratios = [np.abs(qd[:, k]).max() / vmax[k], np.abs(qdd[:, k]).max() / amax[k]]
        if np.isfinite(upper[k] - lower[k]):
            ratios.append(np.abs(dq).max() / (0.5 * (upper[k] - lower[k])))
        s = fraction / max(max(ratios), 1e-300)
        X[:-1, k] *= s
        X[-1, k] = mid - s * 0.5 * (q[:, k].max() + q[:, k].min())
    return X


def limit_ratio(X, t, harmonics, base_frequency, lower, upper, vmax, amax):
    """Per joint, the largest of ``|qd| / vmax``, ``|qdd| / amax`` and the position's excursion past its bounds
    as a ratio of the harmonic part (> 1: a limit is crossed somewhere on ``t``)."""
    q, qd, qdd = evaluate(X, t, harmonics, base_frequency)
    out = np.maximum(np.abs(qd).max(0) / vmax, np.abs(qdd).max(0) / amax)
    q0 = np.asarray(X)[-1]
    for k in range(q.shape[1]):
        h = q[:, k] - q0[k]
        with np.errstate(divide="ignore", invalid="ignore"):
            up = np.where(h > 0, (upper[k] - q0[k]) / h, np.inf).min()
            dn = np.where(h < 0, (lower[k] - q0[k]) / h, np.inf).min()
        out[k] = max(out[k], 1.0 / max(min(up, dn), 1e-300))
    return out
