"""Checks of a URDF and of the model Pinocchio builds from it, before anything is derived.

:func:`validate_urdf` reads the XML (inertias positive definite and physical, no massless link
in the middle of a chain, locked joints named), :class:`captured_stderr` keeps urdfdom's own
messages for the workbench's one-line error, :func:`check_masses` refuses a moving joint that
moves no mass.
"""
from __future__ import annotations

import math
import os
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..errors import WorkbenchError

__all__ = ["validate_urdf", "check_masses", "captured_stderr", "MOVING"]


def _inertia_matrix(el):
    missing = [k for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz") if el.get(k) is None]
    if missing:  # urdfdom drops the whole inertial then, and Pinocchio silently gets I = 0
        raise ValueError(f"<inertia> lacks the attribute(s) {', '.join(missing)}")
    g = lambda k: float(el.get(k))  # noqa: E731
    return np.array(
        [[g("ixx"), g("ixy"), g("ixz")], [g("ixy"), g("iyy"), g("iyz")], [g("ixz"), g("iyz"), g("izz")]]
    )


def validate_urdf(path, locked=()):
    """Parse and check a URDF before Pinocchio sees it; return the XML root.

    Rejected, each with one clear message: unreadable or malformed XML, a root
    that is not ``<robot>``, floating or planar joints, mimic joints, negative
    mass, zero mass with a non-zero rotational inertia, and rotational inertias
    that are not positive semi-definite or break the triangle inequalities
    (physically impossible bodies). Zero rotational inertia about the centre of
    mass is accepted: it is an exact point mass (:mod:`workbench.model.point_masses`).
    """
    try:
        text = Path(path).read_bytes()
    except OSError as exc:
        raise WorkbenchError(f"cannot read URDF {path}: {exc.strerror or exc}") from None
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise WorkbenchError(f"malformed URDF {path}: {exc}") from None
    if root.tag != "robot":
        raise WorkbenchError(f"malformed URDF {path}: root element is <{root.tag}>, expected <robot>")
    for j in root.iter("joint"):
        if j.find("parent") is None and j.find("child") is None:
            continue  # transmission-style references
        jtype = j.get("type")
        name = j.get("name")
        if jtype in ("floating", "planar"):
            raise WorkbenchError(f"joint '{name}' is {jtype}: floating-base models are not supported yet")
        if j.find("mimic") is not None and name not in locked:
            raise WorkbenchError(f"joint '{name}' is a mimic joint: mimic joints are not supported yet")
        axis = j.find("axis")
        if jtype in ("revolute", "continuous", "prismatic") and axis is not None and axis.get("xyz") is not None:
            try:
                a = np.array([float(x) for x in axis.get("xyz").split()])
            except ValueError:
                a = np.array([])
            if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-12:
                raise WorkbenchError(f"joint '{name}' has an invalid axis '{axis.get('xyz')}': need a non-zero 3-vector")
    _check_massless_middle_links(root)
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        lname = link.get("name")
        mass_el = inertial.find("mass")
        try:
            mass = float(mass_el.get("value")) if mass_el is not None else 0.0
            I = _inertia_matrix(inertial.find("inertia")) if inertial.find("inertia") is not None else np.zeros((3, 3))
        except (TypeError, ValueError) as exc:
            raise WorkbenchError(f"malformed URDF {path}: link '{lname}' inertial: {exc}") from None
        if not np.isfinite(mass) or not np.all(np.isfinite(I)):
            raise WorkbenchError(f"link '{lname}' has a non-finite mass or inertia")
        if mass < 0:
            raise WorkbenchError(f"link '{lname}' has negative mass {mass:g} kg")
        scale = max(1.0, float(np.abs(I).max()))
        if mass == 0 and np.abs(I).max() > 0:
            raise WorkbenchError(f"link '{lname}' has zero mass but a non-zero rotational inertia")
        ev = np.linalg.eigvalsh(I)
        if ev.min() < -1e-9 * scale:
            raise WorkbenchError(
                f"link '{lname}' has an inertia that is not positive (semi)definite: eigenvalues {np.round(ev, 12).tolist()}"
            )
        e = np.sort(ev)
        if e[0] + e[1] < e[2] - 1e-9 * scale:
            raise WorkbenchError(
                f"link '{lname}' has a physically impossible inertia: principal moments {e.tolist()} break the triangle inequality"
            )
    return root


MOVING = ("revolute", "continuous", "prismatic")


def _check_massless_middle_links(root):
    """Refuse a body without ``<inertial>`` between two moving joints (the middle of a chain).

    Pinocchio would silently give it zero inertia; a body that is moved by a joint and moves
    another one is part of the chain, and its mass must be stated (``<mass value="0"/>`` with a
    zero ``<inertia>`` is accepted: it says so explicitly). Links joined by fixed joints are one
    body: a massless frame fixed to a link with mass is fine.
    """
    parent_of, children = {}, {}
    for j in root.iter("joint"):
        par, ch = j.find("parent"), j.find("child")
        if par is None or ch is None:
            continue
        parent_of[ch.get("link")] = (j.get("type"), j.get("name"), par.get("link"))
        children.setdefault(par.get("link"), []).append((j.get("type"), j.get("name"), ch.get("link")))
    has_inertial = {l.get("name"): l.find("inertial") is not None for l in root.iter("link")}

    def body_root(link):  # the link whose parent joint moves (links joined by fixed joints are one body)
        while link in parent_of and parent_of[link][0] not in MOVING:
            link = parent_of[link][2]
        return link

    def body_links(root):
        out, todo = [], [root]
        while todo:
            lk = todo.pop()
            out.append(lk)
            todo += [ch for jtype, _, ch in children.get(lk, []) if jtype not in MOVING]
        return out

    seen = set()
    for link, ok in has_inertial.items():
        if ok:
            continue
        root = body_root(link)
        if root in seen or root not in parent_of:  # the fixed base is not a moving body
            continue
        seen.add(root)
        body = body_links(root)
        if any(has_inertial.get(lk, False) for lk in body):
            continue
        below = [jname for lk in body for jtype, jname, _ in children.get(lk, []) if jtype in MOVING]
        if below:
            raise WorkbenchError(
                f"link '{root}' has no <inertial> but lies between the moving joints '{parent_of[root][1]}' and "
                f"'{below[0]}': give it a mass and inertia (or an explicit zero mass)"
            )


class captured_stderr:
    """Capture what C++ code (urdfdom) writes to file descriptor 2.

    urdfdom prints its parse errors straight to stderr; the workbench reports
    them in its own one-line error instead.
    """

    def __enter__(self):
        import tempfile

        self._file = tempfile.TemporaryFile(mode="w+b")
        try:
            sys.stderr.flush()
        except Exception:  # pragma: no cover
            pass
        self._saved = os.dup(2)
        os.dup2(self._file.fileno(), 2)
        return self

    def __exit__(self, *exc):
        os.dup2(self._saved, 2)
        os.close(self._saved)
        return False

    def text(self):
        self._file.seek(0)
        data = self._file.read().decode(errors="replace")
        self._file.close()
        return data


def check_masses(model, name):
    """Every moving joint must carry some mass (itself or its subtree)."""
    sub = [model.inertias[i].mass for i in range(model.njoints)]
    for i in range(model.njoints - 1, 0, -1):
        p = model.parents[i]
        if p > 0:
            sub[p] += sub[i]
    for i in range(1, model.njoints):
        if not sub[i] > 0 or not math.isfinite(sub[i]):
            raise WorkbenchError(f"joint '{model.names[i]}' of robot '{name}' moves zero mass")
