"""Conditions on a constant system matrix ``A`` (:class:`~workbench.claims.condition.Cond` items).

- :func:`poles_cond`: the largest real part of the poles of ``A`` is negative;
- :func:`lyapunov_cond`: the solution ``P`` of ``A^T P + P A = -I`` is positive definite.

Both are equivalent to ``A`` Hurwitz, so both carry ``hurwitz=A``: the claims engine decides
them exactly (Routh-Hurwitz on rationals, :mod:`.hurwitz`); the floating-point value (from
python-control) is the evidence shown next to the verdict.
"""
from __future__ import annotations

import numpy as np

from .condition import Cond

__all__ = ["poles_cond", "lyapunov_cond"]


def poles_cond(label, A):
    """``Cond``: ``max Re(poles of A) < 0``, with the poles' real parts as evidence.

    Parameters
    ----------
    label : str
        The condition's label in the claim's evidence.
    A : numpy.ndarray (n, n)
        The system matrix (constant).

    Returns
    -------
    Cond
        Its value is ``max Re(p)`` of ``control.poles(control.ss(A, 0, I, 0))``; ``hurwitz=A``.
    """
    def f():
        import control as ct

        sys = ct.ss(A, np.zeros((A.shape[0], 1)), np.eye(A.shape[0]), 0)
        p = ct.poles(sys)
        return float(np.max(p.real)), {"poles": sorted(p.real.tolist())}

    return Cond(label, f, "<", 0.0, hurwitz=A)  # equivalent: A Hurwitz (decided exactly: routh-hurwitz certificate)


def lyapunov_cond(label, A):
    """``Cond``: the smallest eigenvalue of ``P`` solving ``A^T P + P A = -I`` is positive.

    Parameters
    ----------
    label : str
        The condition's label in the claim's evidence.
    A : numpy.ndarray (n, n)
        The system matrix (constant).

    Returns
    -------
    Cond
        Its value is ``min eig(P)`` (``P = control.lyap(A^T, I)``), its evidence the eigenvalues
        and the residual ``max |A^T P + P A + I|``; ``hurwitz=A``.
    """
    def f():
        import control as ct

        P = ct.lyap(A.T, np.eye(A.shape[0]))  # A^T P + P A = -I
        w = np.linalg.eigvalsh(0.5 * (P + P.T))
        res = float(np.max(np.abs(A.T @ P + P @ A + np.eye(A.shape[0]))))
        return float(w[0]), {"eig P": w.tolist(), "residual |A^T P + P A + I|": res}

    return Cond(label, f, ">", 0.0, hurwitz=A)  # P > 0 solving A^T P + P A = -I iff A Hurwitz
