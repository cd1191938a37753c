"""The one exception type users see, and the helpers that keep bad input clean.

Every error the workbench raises on bad input is a :class:`WorkbenchError`; the
command line prints its message as one line on stderr and exits non-zero.
"""
from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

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


@contextmanager
def atomic_output_dir(target):
    """Yield a temporary folder beside ``target``; move it into place on success.

    Nothing half-written is left: on any exception the temporary folder is removed
    and ``target`` is untouched.
    """
    target = Path(target).resolve()
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-", dir=parent))
    except OSError as exc:
        raise WorkbenchError(f"cannot write output folder {target}: {exc.strerror or exc}") from None
    try:
        yield tmp
        if target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=parent))
            os.rename(target, old / "x")
            os.rename(tmp, target)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
