r"""An identification's confidence region from its ``identification.json``: ``wb.load_region``.

``workbench identify --out DIR`` (and :meth:`workbench.ident.identify.Identification.write`)
records, besides the issue's fields, what a region needs (:func:`region_record`):

- ``"covariance"``: its ``"matrix"`` (the full base-parameter covariance, the one of
  ``ident.region(level)``, in the order of ``"base"``) and ``"names"``, beside the existing
  ``"method"``, ``"bandwidth"`` and ``"rows"``;
- ``"robot_source"``: the robot as given to identify (``"kind"``: ``"name"`` or ``"urdf"``; the
  URDF's absolute path and its path relative to the JSON's folder), its gravity, tip and drive
  terms (the nominal robot's, so that the robot loads again as it was);
- ``"kinematics"``: every joint's placement (4x4) in its parent, to refuse another robot;
- ``"options"``: the friction kinds and whether the armature was identified;
- ``"base_set"``: the base parameters' columns and the full grouping matrix ``beta = G x``
  (``"base"``'s ``"combination"`` is rounded to 12 digits);

and the existing ``"base"`` values (the centre) and ``"standard"`` (the consistent fit's standard
parameters, where every draw starts from). Floats are written with Python's shortest round-trip
``repr``, so :func:`load_region` rebuilds a :class:`~workbench.ident.estimate.Region` equal to
``ident.region(level)`` of the run that wrote the file, bit for bit.

**The robot.** Unless ``robot=`` is given, :func:`load_region` loads the recorded robot: a name
by name; a URDF at its path relative to the JSON's folder (a folder moved together with its
URDF), else at its recorded absolute path. Either way the robot must have the recorded joints
and joint placements (the inertial parameters may differ: ``robot="DIR/identified.urdf"`` is
accepted): another robot is one :class:`~workbench.errors.WorkbenchError` line, as is a missing or
garbled file, a level outside (0, 1) or a covariance that is not positive semidefinite.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..errors import WorkbenchError

__all__ = ["FILE", "region_record", "load_region"]

#: The file :func:`load_region` reads in an identify output folder.
FILE = "identification.json"


def _placements(robot):
    m = robot.model
    return [np.asarray(m.jointPlacements[i].homogeneous, float).tolist() for i in range(1, m.njoints)]


def _source(ident, folder):
    from ..model.robots import known_robots, load_robot

    rb, given = ident.robot_nominal, ident.robot_source
    urdf = Path(rb.urdf).resolve()
    if given is not None:
        kind = "urdf" if (given.endswith(".urdf") or "/" in given) else "name"
    else:  # a Robot: by name if that name loads this very URDF
        kind = "urdf"
        if rb.name in known_robots():
            try:
                kind = "name" if Path(load_robot(rb.name).urdf).resolve() == urdf else "urdf"
            except WorkbenchError:
                pass
    rel = None
    if folder is not None and kind == "urdf":
        try:
            rel = os.path.relpath(urdf, Path(folder).resolve())
        except ValueError:  # another drive (Windows)
            rel = None
    d = rb.drive
    return {"given": given if given is not None else (rb.name if kind == "name" else str(urdf)), "kind": kind,
            "name": rb.name, "urdf": str(urdf), "urdf_relative": rel,
            "gravity": [float(x) for x in rb.model.gravity.linear], "tip": rb.tip,
            "drive": {"armature": d.armature.tolist(), "viscous": d.viscous.tolist(), "coulomb": d.coulomb.tolist(),
                      "offset": d.offset.tolist(), "coulomb_velocity": d.smoothing}}


def region_record(ident, folder=None):
    """The fields of ``identification.json`` that :func:`load_region` needs (module docstring), for the
    :class:`~workbench.ident.identify.Identification` ``ident`` written into ``folder``."""
    from .columns import FRICTION_KINDS

    terms = list(ident.columns.terms)
    return {
        "covariance": {"matrix": np.asarray(ident.fit.cov, float).tolist(), "names": list(ident.base.names)},
        "robot_source": _source(ident, folder),
        "kinematics": {"joint_placements": _placements(ident.robot_nominal)},
        "options": {"friction": [k for k, t in FRICTION_KINDS.items() if t in terms], "armature": "Ia" in terms,
                    "drive_terms": terms},
        "base_set": {"columns": [int(c) for c in ident.base.columns],
                     "grouping": np.asarray(ident.base.grouping, float).tolist()},
    }


def _read(path):
    p = Path(path)
    f = p / FILE if p.is_dir() else p
    if not f.is_file():
        raise WorkbenchError(f"region file not found: {f}" + ("" if p.is_dir() or p.suffix == ".json" else
                                                             f" (give an identify output folder or its {FILE})"))
    try:
        data = json.loads(f.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise WorkbenchError(f"region file {f} is not valid JSON: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise WorkbenchError(f"region file {f} is not an identification.json (not a JSON object)")
    return f, data


def _get(data, f, *keys):
    cur = data
    for k in keys:
        if not isinstance(cur, dict) or k not in cur:
            raise WorkbenchError(f"region file {f} has no '{'.'.join(keys)}' (written by an older workbench? "
                                 "re-run workbench identify)")
        cur = cur[k]
    return cur


def _array(value, f, what, ndim):
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise WorkbenchError(f"region file {f}: '{what}' is not a numeric array") from None
    if a.ndim != ndim:
        raise WorkbenchError(f"region file {f}: '{what}' must be a {ndim}-d array, got shape {a.shape}")
    return a


def _recorded_robot(data, f):
    from ..model.robots import load_robot

    src = _get(data, f, "robot_source")
    if not isinstance(src, dict) or src.get("kind") not in ("name", "urdf"):
        raise WorkbenchError(f"region file {f}: 'robot_source' is not a robot record")
    kw = {"gravity": src.get("gravity"), "tip": src.get("tip"), "drive": src.get("drive")}
    if src["kind"] == "name":
        return load_robot(str(src.get("given") or src.get("name")), **kw)
    tried = []
    for cand in (src.get("urdf_relative"), src.get("urdf")):
        if not cand:
            continue
        path = Path(cand) if Path(cand).is_absolute() else f.parent / cand
        if path.is_file():
            return load_robot(path, **kw)
        tried.append(str(path))
    raise WorkbenchError(f"region file {f}: the identified robot's URDF is not found ({' nor '.join(tried) or 'no path'}); "
                         "give robot=")


def _check_robot(data, robot, f):
    joints = _get(data, f, "joints")
    name = data.get("robot", "?")
    if not (isinstance(joints, list) and all(isinstance(j, str) for j in joints)):
        raise WorkbenchError(f"region file {f}: 'joints' is not a list of joint names")
    if list(joints) != list(robot.joint_names):
        raise WorkbenchError(f"the region in {f} is of robot '{name}' ({', '.join(map(str, joints))}), "
                             f"not of robot '{robot.name}' ({', '.join(robot.joint_names)})")
    rec = _array(_get(data, f, "kinematics", "joint_placements"), f, "kinematics.joint_placements", 3)
    have = np.asarray(_placements(robot))
    if rec.shape != have.shape or not np.allclose(rec, have, rtol=1e-9, atol=1e-12):
        raise WorkbenchError(f"the region in {f} is of robot '{name}', whose joint placements differ from robot "
                             f"'{robot.name}'")


def load_region(path, level=0.95, *, robot=None):
    """The confidence region recorded by ``workbench identify --out DIR`` (module docstring).

    Parameters
    ----------
    path : str or pathlib.Path
        The identify output folder, or its ``identification.json``.
    level : float
        Probability content, in (0, 1).
    robot : workbench.Robot or str, optional
        The robot (a name or URDF path) instead of the recorded one; it must have the recorded
        joints and joint placements.

    Returns
    -------
    workbench.ident.estimate.Region
        Equal to ``ident.region(level)`` of the identification that wrote the file.
    """
    from ..model.robots import Robot, load_robot
    from .columns import BaseSet, columns
    from .estimate import Region

    if isinstance(level, bool) or not isinstance(level, (int, float, np.floating, np.integer)) or not 0 < float(level) < 1:
        raise WorkbenchError(f"region: level must be in (0, 1), got {level!r}")
    f, data = _read(path)
    base = _get(data, f, "base")
    if not isinstance(base, list) or not all(isinstance(b, dict) and "name" in b and "value" in b for b in base):
        raise WorkbenchError(f"region file {f}: 'base' is not a list of {{name, value, ...}}")
    names = [str(b["name"]) for b in base]
    centre = _array([b["value"] for b in base], f, "base.value", 1)
    cov = _array(_get(data, f, "covariance", "matrix"), f, "covariance.matrix", 2)
    opts = _get(data, f, "options")
    std = _get(data, f, "standard")
    bcols = _get(data, f, "base_set", "columns")
    if not (isinstance(opts, dict) and isinstance(opts.get("friction", []), list)):
        raise WorkbenchError(f"region file {f}: 'options' is not {{friction: [...], armature: ...}}")
    if not (isinstance(bcols, list) and all(isinstance(c, int) and not isinstance(c, bool) for c in bcols)):
        raise WorkbenchError(f"region file {f}: 'base_set.columns' is not a list of column indices")
    G = _array(_get(data, f, "base_set", "grouping"), f, "base_set.grouping", 2)
    if robot is None:
        rb = _recorded_robot(data, f)
    else:
        rb = robot if isinstance(robot, Robot) else load_robot(robot)
    _check_robot(data, rb, f)
    cols = columns(rb, opts.get("friction", ()), bool(opts.get("armature", False)))
    if not isinstance(std, dict) or list(std) != cols.names:
        raise WorkbenchError(f"region file {f}: 'standard' does not name the {cols.n} standard parameters of robot "
                             f"'{rb.name}' with drive terms {', '.join(cols.terms) or 'none'}")
    if G.shape != (len(names), cols.n) or len(bcols) != len(names) or not all(0 <= c < cols.n for c in bcols):
        raise WorkbenchError(f"region file {f}: 'base_set' is not {len(names)} x {cols.n}")
    x = _array(list(std.values()), f, "standard", 1)
    region = Region(centre, cov, float(level), names, robot=rb, columns=cols,
                    base=BaseSet(columns=[int(c) for c in bcols], grouping=G, names=list(names)), standard=x)
    if not np.all(np.isfinite(x)) or not np.all(np.isfinite(G)):
        raise WorkbenchError(f"region file {f}: 'standard' and 'base_set' must be finite")
    return region
