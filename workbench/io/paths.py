"""Portable names for files in outputs: no machine path in any report, manifest or summary.

A file inside the project is named relative to the project root
(``urdf/my_arm.urdf``); a URDF shipped by a ROS-style package (for example
example-robot-data's ``.../share/example-robot-data/robots/ur_description/urdf/ur5.urdf``)
is named by its package, ``package://ur_description/urdf/ur5.urdf``; anything
else by its file name only.
"""
from __future__ import annotations

from pathlib import Path

__all__ = ["PROJECT_ROOT", "portable_path"]

#: The checkout (the folder holding ``workbench/``, ``urdf/``, ``derivations/``).
PROJECT_ROOT = Path(__file__).resolve().parents[2]


def portable_path(path):
    """The name of ``path`` to put into an output.

    .. math::

        \\mathrm{name}(p) = \\begin{cases} p - \\mathrm{root} & p \\subset \\mathrm{root} \\\\
        \\texttt{package://}\\,pkg/\\ldots & p \\text{ under a package folder } pkg \\\\
        \\mathrm{basename}(p) & \\text{otherwise} \\end{cases}

    Parameters
    ----------
    path : str or pathlib.Path or None
        A file path (absolute or relative to the working folder).

    Returns
    -------
    str or None
        The project-relative path, ``package://`` name, or bare file name
        (``None`` stays ``None``).
    """
    if path is None:
        return None
    p = Path(path)
    try:
        p = p.resolve()
    except OSError:
        return p.name
    parts = p.parts
    installed = "site-packages" in parts or "dist-packages" in parts  # a package's file, even in a venv inside the project
    if not installed:
        try:
            return p.relative_to(PROJECT_ROOT).as_posix()
        except ValueError:
            pass
    for marker in ("robots", "share"):
        if marker in parts[:-1]:
            k = len(parts) - 1 - parts[::-1].index(marker)  # the last such folder
            rest = parts[k + 1:]
            if len(rest) >= 2:
                return "package://" + "/".join(rest)
    for k in range(len(parts) - 2, 0, -1):  # a ROS package: the folder above urdf/
        if parts[k] == "urdf":
            return "package://" + "/".join(parts[k - 1:])
    return p.name
