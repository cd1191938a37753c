"""The one exception type users see, and the helpers that keep bad input clean.

Every error the workbench raises on bad input is a :class:`WorkbenchError`; the
command line prints its message as one line on stderr and exits non-zero.
"""
from __future__ import annotations


__all__ = ["WorkbenchError", "check_vector"]


class WorkbenchError(Exception):
    """Bad input or a failed computation, with a one-line message."""


def check_vector(name, value, size):
    """Return ``value`` as a float vector of length ``size`` or raise.

    The message names the argument and the expected shape, as python-control does.
    """
    import numpy as np

    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise WorkbenchError(f"{name} must be a numeric vector of size {size}: {exc}") from None
    if arr.ndim == 2 and 1 in arr.shape:
        arr = arr.ravel()
    if arr.shape != (size,):
        raise WorkbenchError(f"{name} must have shape ({size},), got {arr.shape}")
    return arr

