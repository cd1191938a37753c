"""The point-mass parameterization: symbolic masses, link lengths and gravity.

``robot.symbolic("point-masses")`` replaces the URDF's numbers of a serial chain of
``n`` joints whose links are point masses on the joint frames' x axes by the symbols
``m1..mn, l1..ln, g``: point mass ``m_i`` at ``(l_i, 0, 0)`` of joint frame ``i``,
joint ``i + 1`` at ``(l_i, 0, 0)`` of joint frame ``i``, the tip at ``(l_n, 0, 0)`` of
joint frame ``n``, gravity ``g`` times the model's gravity direction. The joint axes and
the rotations of the placements are still read from the Pinocchio model, so the
structure is the URDF's. A robot declares this parameterization in its registry entry
(``parameterization = "point-masses"``, see :func:`workbench.register_robot`); the URDF
must have that form (checked: :func:`point_mass_values`), and a test checks that
substituting :func:`point_mass_values` gives Pinocchio's numerics.

A point mass ``m`` at ``c`` has the dynamic parameters (about the joint frame)

.. math:: \\pi = [m,\\ m c,\\ I_o],\\qquad I_o = m (\\|c\\|^2 I_3 - c c^T).
"""
from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from .spatial import SE3

__all__ = ["NAME", "point_mass_parameterization", "point_mass_values", "point_mass_names", "point_mass_pi"]

#: The parameterization's name in :meth:`workbench.Robot.symbolic` and the robot registry.
NAME = "point-masses"

_TOL = 1e-9


def point_mass_pi(m, c):
    """The 10 dynamic parameters of a point mass ``m`` at ``c`` (3-vector).

    .. math:: \\pi = [m,\\ m c_x,\\ m c_y,\\ m c_z,\\ I_{xx}, I_{xy}, I_{yy}, I_{xz}, I_{yz}, I_{zz}],
              \\qquad I = m (\\|c\\|^2 I_3 - c c^T)
    """
    c = ca.vertcat(*[c[i] for i in range(3)])
    Io = m * (ca.dot(c, c) * ca.DM.eye(3) - ca.mtimes(c, c.T))
    return ca.vertcat(m, m * c[0], m * c[1], m * c[2], Io[0, 0], Io[0, 1], Io[1, 1], Io[0, 2], Io[1, 2], Io[2, 2])


def point_mass_names(n):
    """The input names for ``n`` joints: ``m1..mn, l1..ln, g``."""
    return tuple(f"m{i}" for i in range(1, n + 1)) + tuple(f"l{i}" for i in range(1, n + 1)) + ("g",)


def _offset(vec, what, robot):
    """``l`` of a translation ``(l, 0, 0)``; raise if it has another form."""
    t = np.asarray(vec, dtype=float).ravel()
    if abs(t[1]) > _TOL or abs(t[2]) > _TOL:
        raise WorkbenchError(
            f"the {NAME} parameterization needs {what} on the x axis of its joint frame; robot "
            f"'{robot.name}' has {np.round(t, 12).tolist()}"
        )
    return float(t[0])


def point_mass_values(robot):
    """The URDF's values of ``m1..mn, l1..ln, g``; raise if the URDF is not of that form.

    Required: a serial chain of ``n`` one-degree-of-freedom joints; body ``i`` a point mass
    (zero rotational inertia about its centre of mass) at ``(l_i, 0, 0)`` of joint frame ``i``;
    joint ``i + 1`` at ``(l_i, 0, 0)`` of joint frame ``i``; the tip frame on joint ``n`` at
    ``(l_n, 0, 0)``.

    Returns
    -------
    dict
        ``{"m1": .., ..., "l1": .., ..., "g": |gravity|}`` (floats).
    """
    model = robot.model
    n = model.njoints - 1
    if n < 1 or model.nq != n or model.nv != n or any(model.parents[i] != i - 1 for i in range(1, n + 1)):
        raise WorkbenchError(
            f"the {NAME} parameterization needs a serial chain of one-degree-of-freedom joints; robot "
            f"'{robot.name}' has nq={model.nq}, nv={model.nv}, parents {list(model.parents)}"
        )
    tip = model.frames[robot.tip_id]
    if int(tip.parentJoint) != n:
        raise WorkbenchError(
            f"the {NAME} parameterization needs the tip frame on the last joint; robot '{robot.name}' has "
            f"its tip '{robot.tip}' on joint {int(tip.parentJoint)} of {n}"
        )
    lengths = [_offset(model.jointPlacements[i + 1].translation, f"joint {i + 1}", robot) for i in range(1, n)]
    lengths.append(_offset(tip.placement.translation, "the tip frame", robot))
    vals = {}
    for i in range(1, n + 1):
        Y = model.inertias[i]
        scale = max(1.0, float(Y.mass))
        if np.abs(np.asarray(Y.lever) - [lengths[i - 1], 0.0, 0.0]).max() > _TOL * scale or np.abs(np.asarray(Y.inertia)).max() > _TOL * scale:
            raise WorkbenchError(
                f"the {NAME} parameterization needs body {i} of robot '{robot.name}' to be a point mass at "
                f"({lengths[i - 1]:g}, 0, 0) of its joint frame; it has its centre of mass at "
                f"{np.round(np.asarray(Y.lever), 12).tolist()} and a rotational inertia of norm "
                f"{np.abs(np.asarray(Y.inertia)).max():.3g}"
            )
        vals[f"m{i}"] = float(Y.mass)
    for i, li in enumerate(lengths, start=1):
        vals[f"l{i}"] = li
    vals["g"] = float(np.linalg.norm(model.gravity.linear))
    return vals


def point_mass_parameterization(robot):
    """:class:`~workbench.model.symbolic.Parameterization` with inputs ``m1..mn, l1..ln, g``.

    For joint frames ``i = 1..n`` (rotations from the URDF):

    .. math:: {}^{i}p_{i+1} = (l_i, 0, 0),\\quad \\pi_i = \\pi_{\\mathrm{point}}(m_i, (l_i, 0, 0)),
              \\quad {}^{n}p_{\\mathrm{tip}} = (l_n, 0, 0),\\quad g_{\\mathrm{vec}} = g\\, \\hat g

    Raises
    ------
    WorkbenchError
        If the robot's URDF is not a chain of point masses of that form.
    """
    from .symbolic import Parameterization, copy_kinematics

    model = robot.model
    point_mass_values(robot)  # the structure check
    n = model.njoints - 1
    names = point_mass_names(n)
    syms = {k: ca.SX.sym(k) for k in names}
    gdir = np.asarray(model.gravity.linear)
    gnorm = np.linalg.norm(gdir)
    gunit = gdir / gnorm if gnorm > 0 else np.array([0.0, 0.0, -1.0])
    m = [syms[f"m{i}"] for i in range(1, n + 1)]
    ll = [syms[f"l{i}"] for i in range(1, n + 1)]

    def apply(kin):
        k = copy_kinematics(kin)
        # joint i + 1 sits at the end of link i (same rotation as in the URDF)
        k.joints = [k.joints[0]] + [
            replace(j, placement=SE3(j.placement.R, ca.vertcat(ll[i], 0, 0))) for i, j in enumerate(k.joints[1:])
        ]
        k.pis = [point_mass_pi(m[i], [ll[i], 0, 0]) for i in range(n)]
        k.gravity = syms["g"] * ca.DM(gunit)
        k.tip_placement = SE3(kin.tip_placement.R, ca.vertcat(ll[-1], 0, 0))
        return k

    return Parameterization(NAME, [(k, syms[k]) for k in names], apply)
