"""Spatial algebra on CasADi SX, in Pinocchio's conventions.

Spatial motion vectors are ``[v; w]`` (linear first) and forces ``[f; n]``, as in
Pinocchio. A placement ``aMb = (R, p)`` maps coordinates in frame ``b`` to frame
``a``: ``x_a = R x_b + p``.

.. math::

    \\mathrm{actInv}(aMb)\\,[v; w] = [R^T (v - p \\times w);\\; R^T w],\\qquad
    \\mathrm{act}^*(aMb)\\,[f; n] = [R f;\\; R n + p \\times R f].
"""
from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = [
    "skew",
    "rodrigues",
    "SE3",
    "spatial_inertia",
    "motion_cross",
    "force_cross",
]


def skew(a):
    """The 3 x 3 matrix ``[a]x`` with ``[a]x b = a x b``."""
    return ca.vertcat(
        ca.horzcat(0, -a[2], a[1]),
        ca.horzcat(a[2], 0, -a[0]),
        ca.horzcat(-a[1], a[0], 0),
    )


def rodrigues(axis, c, s):
    """Rotation about the unit ``axis`` by the angle with cosine ``c`` and sine ``s``.

    .. math:: R = I + s [a]_\\times + (1 - c) [a]_\\times^2
    """
    K = skew(ca.DM(axis))
    return ca.DM.eye(3) + s * K + (1 - c) * ca.mtimes(K, K)


class SE3:
    """A placement ``(R, p)`` with SX or numeric entries."""

    __slots__ = ("R", "p")

    def __init__(self, R, p):
        self.R = R
        self.p = p

    @classmethod
    def from_pin(cls, M):
        return cls(ca.DM(np.asarray(M.rotation)), ca.DM(np.asarray(M.translation)))

    def __mul__(self, other):
        return SE3(ca.mtimes(self.R, other.R), ca.mtimes(self.R, other.p) + self.p)

    def act_point(self, x):
        return ca.mtimes(self.R, x) + self.p

    def act_inv_motion(self, m):
        """Motion vector given in the parent frame, expressed in the child frame."""
        v, w = m[0:3], m[3:6]
        Rt = self.R.T
        return ca.vertcat(ca.mtimes(Rt, v - ca.cross(self.p, w)), ca.mtimes(Rt, w))

    def act_motion(self, m):
        """Motion vector given in the child frame, expressed in the parent frame."""
        v, w = m[0:3], m[3:6]
        w2 = ca.mtimes(self.R, w)
        return ca.vertcat(ca.mtimes(self.R, v) + ca.cross(self.p, w2), w2)

    def act_force(self, f):
        """Force given in the child frame, expressed in the parent frame."""
        lin, ang = f[0:3], f[3:6]
        f2 = ca.mtimes(self.R, lin)
        return ca.vertcat(f2, ca.mtimes(self.R, ang) + ca.cross(self.p, f2))


def spatial_inertia(pi):
    """The 6 x 6 spatial inertia of the 10 dynamic parameters ``pi``.

    ``pi = [m, m c_x, m c_y, m c_z, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`` with the
    rotational inertia taken about the frame origin, Pinocchio's
    ``Inertia.toDynamicParameters()`` order.

    .. math::

        \\mathcal{I} = \\begin{bmatrix} m I_3 & -[h]_\\times \\\\ [h]_\\times & I_o \\end{bmatrix},
        \\quad h = m c
    """
    m = pi[0]
    h = pi[1:4]
    Io = ca.vertcat(
        ca.horzcat(pi[4], pi[5], pi[7]),
        ca.horzcat(pi[5], pi[6], pi[8]),
        ca.horzcat(pi[7], pi[8], pi[9]),
    )
    H = skew(h)
    return ca.vertcat(ca.horzcat(m * ca.DM.eye(3), -H), ca.horzcat(H, Io))


def motion_cross(a, b):
    """``a x b`` for motion vectors ``a = [v; w]``, ``b``: ``[w x vb + v x wb; w x wb]``."""
    v, w = a[0:3], a[3:6]
    return ca.vertcat(ca.cross(w, b[0:3]) + ca.cross(v, b[3:6]), ca.cross(w, b[3:6]))


def force_cross(a, f):
    """``a x* f`` for a motion ``a = [v; w]`` and force ``f = [f; n]``."""
    v, w = a[0:3], a[3:6]
    return ca.vertcat(ca.cross(w, f[0:3]), ca.cross(w, f[3:6]) + ca.cross(v, f[0:3]))
