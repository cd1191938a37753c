"""The one exception type users see, and the helpers that keep bad input clean.

Every error the workbench raises on bad input is a :class:`WorkbenchError`; the
command line prints its message as one line on stderr and exits non-zero.
"""
from __future__ import annotations


__all__ = ["WorkbenchError", "atomic_output_dir", "check_vector"]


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


def atomic_output_dir(target, *, command=None, merge=False):
    """Yield a staging folder; move it into ``target`` on success (see :mod:`workbench.output`).

    The name of earlier releases, kept: the folder follows the rules of
    :func:`workbench.output.output_dir` (a user's files are never deleted or
    overwritten; every written folder holds a ``.workbench-output.json`` manifest).
    """
    from .io.output import output_dir

    return output_dir(target, command=command, merge=merge)
