r"""The plant's coordinates and its true dynamics.

Joint coordinates on the configuration manifold (continuous joints stored as ``(cos, sin)``),
and the **true plant**: ``theta`` (one entry per body) scales every body's ten inertial
parameters, ``pi_b -> (1 + theta_b) pi_b``; ``payload`` (kg) adds a point mass at the tip
frame's origin. The true plant's drive terms (:mod:`workbench.model.drive`) are those of
the plant's robot: its armature is in ``M_true``, its friction ``tau_f`` is subtracted from the
applied torque (Coulomb in the smooth form :math:`F_c \tanh(\dot q / v_s)`).
A design whose ``uncertainty`` is an identified region
(:class:`~workbench.ident.estimate.Region`) has one more plant parameter, ``dpi`` (ten per body):
the true plant's parameters are then ``(1 + theta_b) pi_b + dpi_b`` (+ the payload's), with
``dpi`` of the region's identified robot by default and of a drawn robot in a sweep
(:mod:`workbench.ident.draws`). The drive terms the region identifies (its ``columns.terms``)
are plant parameters too, one per joint each: ``plant.armature``, ``plant.viscous``,
``plant.coulomb``, ``plant.offset`` (:data:`DRIVE_PARAMETERS`), the true plant's values of
those terms in place of the plant robot's (its other drive terms, and its ``coulomb_velocity``,
stay), by default the region's identified values. A region without drive terms adds none.

.. math::

    \ddot q = M_\mathrm{true}(q)^{-1} [\tau - \tau_{f,\mathrm{true}}(\dot q) - h_\mathrm{true}(q, \dot q)]

The plant's robot is the design's, or another robot of the same kinematic tree
(:func:`workbench.model.trees.same_tree`, ``wb.simulate(design, plant_robot=...)``).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..model.drive import DRIVE_TERMS

__all__ = ["DRIVE_PARAMETERS", "PlantOffsets", "plant_offsets_of", "plant_drive_of", "difference", "difference_np", "from_coordinates", "qdot_of", "true_model", "true_pi", "forward_dynamics"]


#: The plant parameter of each drive term an identified region can carry (module docstring).
DRIVE_PARAMETERS = dict(DRIVE_TERMS)


class PlantOffsets:
    """The default of ``plant.dpi`` (ten per body) and of the plant's drive-term parameters
    (``{"armature": [...], ...}``, module docstring): a picklable stand-in of an identified region
    in a design rebuilt elsewhere (a Dask worker)."""

    def __init__(self, values, drive=None):
        self.values = np.asarray(values, float).ravel()
        self.drive = {k: np.asarray(v, float).ravel() for k, v in (drive or {}).items()}

    def __repr__(self):
        import zlib

        a = np.concatenate([self.values] + list(self.drive.values()))
        return (f"PlantOffsets({self.values.size} entries, drive {sorted(self.drive)}, "
                f"crc32 {zlib.crc32(a.tobytes()) & 0xFFFFFFFF:08x})")


def plant_offsets_of(robot, uncertainty):
    """``plant.dpi``'s default when ``uncertainty`` is a region or :class:`PlantOffsets`, else None."""
    if isinstance(uncertainty, PlantOffsets):
        return uncertainty.values
    if hasattr(uncertainty, "covariance") and hasattr(uncertainty, "standard"):
        from ..ident.draws import check_region_robot, plant_offsets

        check_region_robot(uncertainty, robot)
        return plant_offsets(uncertainty, robot, uncertainty.standard)
    return None


def plant_drive_of(uncertainty):
    """``{name: default (nv)}`` of the plant's drive-term parameters (:data:`DRIVE_PARAMETERS`) when
    ``uncertainty`` is a region with drive terms or :class:`PlantOffsets`, else ``{}``."""
    if isinstance(uncertainty, PlantOffsets):
        return {k: v.copy() for k, v in uncertainty.drive.items()}
    if hasattr(uncertainty, "covariance") and hasattr(uncertainty, "standard"):
        from ..ident.draws import plant_drive

        return {k.split(".", 1)[1]: v for k, v in plant_drive(uncertainty, uncertainty.standard).items()}
    return {}


def difference(robot, q0, q1):
    """``q1 (-) q0`` on the configuration manifold (Pinocchio's ``difference``), SX, size nv.

    ``q1 - q0`` for revolute and prismatic joints; the angle of ``R(q0)^T R(q1)`` for a
    continuous joint stored as ``(cos, sin)``.
    """
    if robot.nq == robot.nv:
        return q1 - q0
    kin = robot.symbolic().kinematics
    out = []
    for j in kin.joints:
        a, b = q0[j.idx_q : j.idx_q + j.nq], q1[j.idx_q : j.idx_q + j.nq]
        if j.kind == "continuous":
            out.append(ca.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1]))
        else:
            out.append(b[0] - a[0])
    return ca.vertcat(*out)


def from_coordinates(robot, x):
    """The configuration of joint coordinates ``x`` (nv): ``integrate(neutral, x)``."""
    if robot.nq == robot.nv:
        return x
    kin = robot.symbolic().kinematics
    out = []
    for j in kin.joints:
        d = x[j.idx_v]
        out += [ca.cos(d), ca.sin(d)] if j.kind == "continuous" else [d]
    return ca.vertcat(*out)


def qdot_of(robot, q, v):
    """``dq/dt = T(q) v`` (nq), with a constraint-stabilising term for continuous joints.

    For a joint stored as ``(c, s)``: ``d/dt (c, s) = v (-s, c) + k (1 - c^2 - s^2)(c, s)``
    with ``k = 10`` 1/s, so that rounding does not drift off the unit circle.
    """
    if robot.nq == robot.nv:
        return v
    kin = robot.symbolic().kinematics
    out = []
    for j in kin.joints:
        if j.kind == "continuous":
            c, s = q[j.idx_q], q[j.idx_q + 1]
            w, k = v[j.idx_v], 10.0 * (1 - c * c - s * s)
            out += [-s * w + k * c, c * w + k * s]
        else:
            out.append(v[j.idx_v])
    return ca.vertcat(*out)


def _point_mass_pi(robot):
    """Dynamic parameters (10, about the tip joint's frame) of a 1 kg point at the tip frame."""
    import pinocchio as pin

    frame = robot.model.frames[robot.tip_id]
    c = np.asarray(frame.placement.translation)
    inertia = pin.Inertia(1.0, c, np.zeros((3, 3)))
    return int(frame.parentJoint), np.asarray(inertia.toDynamicParameters())


def true_model(robot, theta, payload=None):
    """``M(q), h(q, qd)`` builders of the true plant (module docstring).

    Parameters
    ----------
    theta : SX or array_like
        Relative error of every body's inertial parameters (one entry per body).
    payload : SX or float, optional
        Point mass (kg) at the tip frame's origin.
    """
    pi = true_pi(robot, theta, payload)
    symi = robot.symbolic("inertial")
    return (lambda q: symi.M(q, pi)), (lambda q, qd: symi.h(q, qd, pi))


def true_pi(robot, theta, payload=None):
    """The true plant's dynamic parameters ``pi_b (1 + theta_b)`` (+ the payload's)."""
    pi0 = robot.symbolic().pi
    nb = robot.model.njoints - 1
    pis = [ca.DM(pi0[10 * b : 10 * b + 10]) * (1 + theta[b]) for b in range(nb)]
    if payload is not None:
        jid, ppi = _point_mass_pi(robot)
        if jid >= 1:
            pis[jid - 1] = pis[jid - 1] + payload * ca.DM(ppi)
    return ca.vertcat(*pis)


def difference_np(robot, q):
    """Joint coordinates of a configuration (angles of continuous joints)."""
    kin = robot.symbolic().kinematics
    out = []
    for j in kin.joints:
        if j.kind == "continuous":
            out.append(np.arctan2(q[j.idx_q + 1], q[j.idx_q]))
        else:
            out.append(q[j.idx_q])
    return np.asarray(out)


def forward_dynamics(robot, q, qd, tau, pi, drive=None):
    """``qdd`` of the plant with dynamic parameters ``pi`` and ``robot``'s drive terms: ABA of
    ``tau - friction(qd)`` (module docstring).

    ``drive`` (optional): ``{"armature" | "viscous" | "coulomb" | "offset": expression (nv)}``,
    those terms' values in place of ``robot``'s (plant parameters; the Coulomb form keeps
    ``robot``'s ``coulomb_velocity``)."""
    d = robot.drive
    if not drive:
        symi = robot.symbolic("inertial")
        if d.has_friction:
            tau = tau - d.friction(qd)
        return symi.aba(q, qd, tau, pi)
    from ..model.drive import coulomb_form

    bad = sorted(set(drive) - set(DRIVE_PARAMETERS.values()))
    if bad:
        raise ValueError(f"unknown drive parameter(s) {bad}")
    val = {f: drive[f] if f in drive else (ca.DM(d.value(f)) if np.any(d.value(f)) else None)
           for f in ("viscous", "coulomb", "offset")}
    if val["viscous"] is not None:
        tau = tau - val["viscous"] * qd
    if val["coulomb"] is not None:
        tau = tau - val["coulomb"] * coulomb_form(qd, d.coulomb_velocity)
    if val["offset"] is not None:
        tau = tau - val["offset"]
    if "armature" not in drive:
        return robot.symbolic("inertial").aba(q, qd, tau, pi)
    return _armature_model(robot)(q, qd, tau, pi, drive["armature"])


_ARMATURE = {}


def _armature_model(robot):
    """``aba(q, v, tau, pi, armature) -> qdd`` of ``robot`` with its ``10 nb`` dynamic parameters and its
    armature (nv) as inputs, built once per robot (the closed loop calls it like ``symbolic("inertial").aba``)."""
    import dataclasses
    import weakref

    from ..model.articulated import aba

    key = id(robot)
    hit = _ARMATURE.get(key)
    if hit is not None and hit[0]() is robot:
        return hit[1]
    kin = robot.symbolic().kinematics
    nb, nq, nv = len(kin.joints), robot.nq, robot.nv
    q, v, tau = ca.SX.sym("q", nq), ca.SX.sym("v", nv), ca.SX.sym("tau", nv)
    pi, ia = ca.SX.sym("pi", 10 * nb), ca.SX.sym("armature", nv)
    k = dataclasses.replace(kin, pis=[pi[10 * b : 10 * b + 10] for b in range(nb)], armature=ia, joints=list(kin.joints),
                            extra=dict(kin.extra))
    f = ca.Function("aba", [q, v, tau, pi, ia], [aba(k, q, v, tau)], ["q", "v", "tau", "pi", "armature"], ["qdd"])
    _ARMATURE[key] = (weakref.ref(robot, lambda _r, key=key: _ARMATURE.pop(key, None)), f)
    return f
