"""Numbers of the observer-design reports: JSON-ready lists and the short printed forms.

Complex values are ``[re, im]`` pairs; printed values drop round-off (:data:`ZERO_REL`).
"""
from __future__ import annotations

import numpy as np

__all__ = [
    "ZERO_REL", "complex_pair", "complex_list", "sorted_complex", "float_list", "float_rows", "format_pole",
    "format_poles", "format_small", "format_reals",
]


def complex_pair(z):
    """``[re, im]`` of one complex number (JSON-ready)."""
    return [float(np.real(z)), float(np.imag(z))]


def complex_list(a):
    """``[[re, im], ...]`` of every entry of ``a`` (JSON-ready)."""
    return [complex_pair(z) for z in np.asarray(a).ravel()]


def sorted_complex(a):
    """``a`` sorted by real part, then imaginary part (a deterministic order of eigenvalues)."""
    a = np.asarray(a)
    return a[np.lexsort((a.imag, a.real))]


def float_list(a):
    """The entries of ``a`` as a flat list of floats (JSON-ready)."""
    return [float(v) for v in np.asarray(a).ravel()]


def float_rows(M):
    """``M`` (at least 2-D) as a list of rows of floats (JSON-ready)."""
    return [[float(v) for v in row] for row in np.atleast_2d(np.asarray(M, dtype=float))]


def format_pole(z, tol=None):
    """A pole: the imaginary part is dropped when within ``tol`` (default ``1e-12 max(1, abs(z))``) of zero."""
    z = complex(z)
    tol = 1e-12 * max(1.0, abs(z)) if tol is None else tol
    return f"{z.real:.4g}" if abs(z.imag) <= tol else f"{z.real:.4g}{z.imag:+.4g}j"


def format_poles(a, tol=None):
    """``[p1, p2, ...]``: every entry of ``a`` by :func:`format_pole`."""
    return "[" + ", ".join(format_pole(z, tol) for z in np.asarray(a).ravel()) + "]"


#: Relative size below which a printed number is round-off of the computation and shown as 0
#: (e.g. 0.5 cos(pi/2) = 3.062e-17): 100 machine epsilons of the vector's largest entry.
ZERO_REL = 100 * np.finfo(float).eps


def format_small(v, scale=1.0):
    """``v`` to 4 digits, or ``0`` when ``|v| <= ZERO_REL * max(1, scale)`` (round-off, not a value)."""
    if v is None:
        return "None"
    v = float(v)
    return "0" if abs(v) <= ZERO_REL * max(1.0, abs(scale)) else f"{v:.4g}"


def format_reals(a):
    """``[v1, v2, ...]`` to 4 digits, entries within :data:`ZERO_REL` of the largest printed as 0
    (:func:`format_small`)."""
    a = np.asarray(a, dtype=float).ravel()
    scale = float(np.abs(a).max()) if a.size else 1.0
    return "[" + ", ".join(format_small(v, scale) for v in a) + "]"
