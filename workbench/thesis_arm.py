"""The thesis arm with symbolic masses, lengths and gravity (Khan 2015, ch. 3).

``robot.symbolic("thesis")`` replaces the URDF's numbers of the two thesis arms
by the symbols ``m1, m2, l1, l2, g``: point mass ``m_i`` at ``(l_i, 0, 0)`` of
joint frame ``i``, joint 2 at ``(l1, 0, 0)`` of joint frame 1, the tip at
``(l2, 0, 0)`` of joint frame 2, gravity ``(0, 0, -g)``. The joint axes and the
rotations of the placements are still read from the Pinocchio model, so the
structure is the URDF's; a test checks that substituting the URDF's values gives
Pinocchio's numerics.

A point mass ``m`` at ``c`` has the dynamic parameters (about the joint frame)

.. math:: \\pi = [m,\\ m c,\\ I_o],\\qquad I_o = m (\\|c\\|^2 I_3 - c c^T).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .errors import WorkbenchError
from .spatial import SE3

__all__ = ["thesis_parameterization", "point_mass_pi"]


def point_mass_pi(m, c):
    """The 10 dynamic parameters of a point mass ``m`` at ``c`` (3-vector)."""
    c = ca.vertcat(*[c[i] for i in range(3)])
    Io = m * (ca.dot(c, c) * ca.DM.eye(3) - ca.mtimes(c, c.T))
    return ca.vertcat(m, m * c[0], m * c[1], m * c[2], Io[0, 0], Io[0, 1], Io[1, 1], Io[0, 2], Io[1, 2], Io[2, 2])


def thesis_parameterization(robot):
    """:class:`~workbench.symbolic.Parameterization` with inputs m1, m2, l1, l2, g."""
    from .symbolic import Parameterization, _copy_kin

    model = robot.model
    if model.njoints != 3:
        raise WorkbenchError(f"the thesis parameterization needs a 2-joint arm, robot '{robot.name}' has {model.nv}")
    names = ("m1", "m2", "l1", "l2", "g")
    syms = {n: ca.SX.sym(n) for n in names}
    gdir = np.asarray(model.gravity.linear)
    gnorm = np.linalg.norm(gdir)
    gunit = gdir / gnorm if gnorm > 0 else np.array([0.0, 0.0, -1.0])

    def apply(kin):
        k = _copy_kin(kin)
        m1, m2, l1, l2, g = (syms[n] for n in names)
        j1, j2 = k.joints
        # joint 2 sits at the end of link 1 (same rotation as in the URDF)
        from dataclasses import replace

        k.joints = [j1, replace(j2, placement=SE3(j2.placement.R, ca.vertcat(l1, 0, 0)))]
        k.pis = [point_mass_pi(m1, [l1, 0, 0]), point_mass_pi(m2, [l2, 0, 0])]
        k.gravity = g * ca.DM(gunit)
        k.tip_placement = SE3(kin.tip_placement.R, ca.vertcat(l2, 0, 0))
        return k

    return Parameterization("thesis", [(n, syms[n]) for n in names], apply)


def thesis_values(robot):
    """The URDF's values of ``m1, m2, l1, l2, g`` for the thesis arms."""
    model = robot.model
    l1 = float(model.jointPlacements[2].translation[0])
    l2 = float(model.frames[robot.tip_id].placement.translation[0])
    return {
        "m1": float(model.inertias[1].mass),
        "m2": float(model.inertias[2].mass),
        "l1": l1,
        "l2": l2,
        "g": float(np.linalg.norm(model.gravity.linear)),
    }
