r"""The constants parameterization: every numeric constant of the rigid-body model a symbol.

``robot.symbolic("constants")`` returns a :class:`~workbench.model.symbolic.SymbolicModel`
whose Functions take one extra input ``kappa`` after their own (``M(q, kappa)``,
``aba(q, v, tau, kappa)``, ...). ``kappa`` holds, in this order:

* for every joint ``j`` (Pinocchio's order), its placement in the parent joint frame
  ``jointPlacements[j] = (R_j, p_j)``: the translation ``p_j`` (3) and an *unnormalised*
  quaternion ``u_j = (x, y, z, w)`` (4, Eigen's coefficient order) with

  .. math::

     R(u) = \frac{1}{\|u\|^2}
     \begin{bmatrix}
       w^2 + x^2 - y^2 - z^2 & 2 (x y - w z) & 2 (x z + w y) \\
       2 (x y + w z) & w^2 - x^2 + y^2 - z^2 & 2 (y z - w x) \\
       2 (x z - w y) & 2 (y z + w x) & w^2 - x^2 - y^2 + z^2
     \end{bmatrix},

  a rational function of ``u`` that is *exactly* orthogonal, :math:`R(u)^T R(u) = I` and
  :math:`\det R(u) = 1`, for every ``u != 0`` (:func:`quaternion_rotation`);
* the 10 dynamic parameters of every body (Pinocchio's ``toDynamicParameters`` order);
* the gravity vector (3);
* the tip frame's placement in its parent joint frame: translation (3) and quaternion (4);
* only for a robot with an armature (:mod:`workbench.model.drive`, any joint's non-zero): the
  armature of every velocity coordinate (nv), added to ``M``'s diagonal as in the numeric
  model, so that it is a symbol like the inertias (a robot without one has no such block, and
  its ``kappa`` is as before).

:func:`constants_values` gives the nominal ``kappa0`` read from the Pinocchio model (the
quaternion of every placement, the URDF's inertias, the model's gravity); at ``kappa0``
every Function equals the numeric model and Pinocchio (tests/test_model_constants.py).

Why: a claim built on the numeric model is an expression graph with float constants, and
CasADi folds products of constants at build time (rounded), differently along different
routes (the composite-inertia ``M`` and ABA/RNEA); the placements' rotations are only
orthogonal up to rounding. So ``aba(q, v, M(q) a + h(q, v)) - a`` is ~1e-16, not zero, in
exact arithmetic, and the randomized identity test rightly reports "not a formal identity".
With the constants as symbols no such constant product exists: the residual is a rational
function of ``(q, v, ..., kappa)``, and an identity that holds by the structure of rigid-body
dynamics is a *formal* identity, proven for every value of ``kappa`` -- every arm with this
kinematic tree (joint types and axes), any placements, inertias and gravity -- hence also
for the nominal one. A claim declares ``kappa`` as a point-box variable
(``Domain.var("kappa", nk, kappa0, kappa0)``): sampling and IPOPT use the nominal values, the
identity test draws ``kappa`` at random.

The friction terms (``robot.drive``'s viscous, Coulomb and offset) stay numeric: they enter
only the separate ``friction(v)`` Function, outside ``M``, ``h`` and ``aba``.

Joint axes stay numeric: every joint axis must be a signed unit coordinate axis ``+-e_k``
(the usual URDF ``<axis xyz="0 0 1"/>``), whose rotation ``R_k(q)`` has exact entries
``0, +-1, cos q, sin q``. A non-unit axis (say ``(0.6, 0.8, 0)``) gives a Rodrigues matrix
with float entries that is not exactly orthogonal; it is refused here (rotate the joint
frame in the URDF so that the axis is a coordinate axis, or parameterize the axis too).
"""
from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from .composite import unit_axis
from .spatial import SE3

__all__ = [
    "NAME",
    "quaternion_rotation",
    "rotation_quaternion",
    "constants_layout",
    "constants_names",
    "constants_values",
    "constants_parameterization",
]

#: The parameterization's name in :meth:`workbench.Robot.symbolic`.
NAME = "constants"

#: Largest ``|R(u0) - R|`` accepted for the nominal quaternion of a placement rotation ``R``.
ROTATION_TOL = 1e-9

_PI_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
_PLACEMENT_NAMES = ("px", "py", "pz", "ux", "uy", "uz", "uw")


def quaternion_rotation(u):
    r"""The rotation ``R(u)`` (3 x 3 SX) of an unnormalised quaternion ``u = (x, y, z, w)``.

    .. math:: R(u) = \frac{1}{\|u\|^2}\left((w^2 - \|v\|^2) I + 2 v v^T + 2 w [v]_\times\right),
              \quad v = (x, y, z)

    Exactly orthogonal with determinant 1 for every ``u != 0`` (a rational identity).
    """
    u = ca.SX(u) if not isinstance(u, (ca.SX, ca.MX)) else u
    if u.numel() != 4:
        raise WorkbenchError(f"quaternion_rotation: u must have 4 entries (x, y, z, w), got shape {u.shape}")
    x, y, z, w = u[0], u[1], u[2], u[3]
    inv = 1 / (x * x + y * y + z * z + w * w)
    xx, yy, zz, ww = x * x, y * y, z * z, w * w
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    rows = [
        [ww + xx - yy - zz, 2 * (xy - wz), 2 * (xz + wy)],
        [2 * (xy + wz), ww - xx + yy - zz, 2 * (yz - wx)],
        [2 * (xz - wy), 2 * (yz + wx), ww - xx - yy + zz],
    ]
    return ca.vertcat(*[ca.horzcat(*[e * inv for e in r]) for r in rows])


def rotation_quaternion(R, what="rotation"):
    """The unit quaternion ``(x, y, z, w)`` of a numeric rotation matrix ``R`` (``w >= 0``).

    Raises :class:`~workbench.errors.WorkbenchError` (naming ``what``) if ``R`` is not a
    rotation: ``|R(u) - R| > ROTATION_TOL``.
    """
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise WorkbenchError(f"{what}: the rotation must be a finite 3 x 3 matrix, got shape {R.shape}")
    # Shepperd's method: the largest of the four squared components first
    tr = np.trace(R)
    cand = [1 + 2 * R[0, 0] - tr, 1 + 2 * R[1, 1] - tr, 1 + 2 * R[2, 2] - tr, 1 + tr]
    k = int(np.argmax(cand))
    s = 0.5 / np.sqrt(max(cand[k], 1e-300))
    if k == 3:
        q = [(R[2, 1] - R[1, 2]) * s, (R[0, 2] - R[2, 0]) * s, (R[1, 0] - R[0, 1]) * s, 0.25 / s]
    elif k == 0:
        q = [0.25 / s, (R[0, 1] + R[1, 0]) * s, (R[0, 2] + R[2, 0]) * s, (R[2, 1] - R[1, 2]) * s]
    elif k == 1:
        q = [(R[0, 1] + R[1, 0]) * s, 0.25 / s, (R[1, 2] + R[2, 1]) * s, (R[0, 2] - R[2, 0]) * s]
    else:
        q = [(R[0, 2] + R[2, 0]) * s, (R[1, 2] + R[2, 1]) * s, 0.25 / s, (R[1, 0] - R[0, 1]) * s]
    q = np.asarray(q)
    q = q / np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    back = np.asarray(ca.DM(quaternion_rotation(ca.DM(q))))
    err = float(np.max(np.abs(back - R)))
    if err > ROTATION_TOL:
        raise WorkbenchError(f"{what} is not a rotation matrix (|R(u) - R| = {err:.3g} > {ROTATION_TOL:g} for its nearest quaternion)")
    return q


def _joints(robot):
    from .dynamics import joints_of

    return joints_of(robot.model)


def _has_armature(robot):
    """Whether ``kappa`` has the armature block: any joint's armature non-zero (as the numeric
    model's :class:`~workbench.model.dynamics.Kinematics` has one)."""
    return bool(np.any(np.asarray(robot.model.armature, dtype=float) != 0))


def constants_layout(robot):
    """``[(block, size)]``: the blocks of ``kappa`` in order (``"<joint>.placement"`` 7 each,
    ``"<joint>.pi"`` 10 each, ``"gravity"`` 3, ``"tip.placement"`` 7, and ``"armature"`` nv for a
    robot with an armature)."""
    names = [robot.model.names[j.id] for j in _joints(robot)]
    return ([(f"{n}.placement", 7) for n in names] + [(f"{n}.pi", 10) for n in names]
            + [("gravity", 3), ("tip.placement", 7)] + ([("armature", robot.nv)] if _has_armature(robot) else []))


def constants_names(robot):
    """The names of the entries of ``kappa``: ``"<joint>.px"``, ..., ``"<joint>.uw"``,
    ``"<joint>.m"``, ..., ``"gravity.z"``, ``"tip.px"``, ..., ``"tip.uw"``, then (with an
    armature) ``"armature.1"``, ..., ``"armature.<nv>"`` (one per velocity coordinate)."""
    names = [robot.model.names[j.id] for j in _joints(robot)]
    out = [f"{n}.{p}" for n in names for p in _PLACEMENT_NAMES]
    out += [f"{n}.{p}" for n in names for p in _PI_NAMES]
    out += ["gravity.x", "gravity.y", "gravity.z"] + [f"tip.{p}" for p in _PLACEMENT_NAMES]
    if _has_armature(robot):
        out += [f"armature.{k}" for k in range(1, robot.nv + 1)]
    return out


def _placement_values(M, what):
    return np.r_[np.asarray(M.translation, dtype=float), rotation_quaternion(np.asarray(M.rotation), what)]


def constants_values(robot):
    """The nominal ``kappa0`` of ``robot`` (numpy array, :func:`constants_names` order): the
    quaternion of every placement rotation, the translations, the URDF's dynamic parameters,
    the model's gravity, the tip frame's placement and (with one) the armature."""
    model = robot.model
    joints = _joints(robot)
    parts = [_placement_values(model.jointPlacements[j.id], f"placement of joint '{model.names[j.id]}'") for j in joints]
    parts += [np.asarray(model.inertias[j.id].toDynamicParameters(), dtype=float) for j in joints]
    parts.append(np.asarray(model.gravity.linear, dtype=float))
    parts.append(_placement_values(model.frames[robot.tip_id].placement, f"placement of the tip frame '{robot.tip}'"))
    if _has_armature(robot):
        parts.append(np.asarray(model.armature, dtype=float))
    return np.concatenate(parts)


def constants_parameterization(robot):
    """The :class:`~workbench.model.symbolic.Parameterization` ``"constants"`` of ``robot``:
    one input ``kappa`` (module docstring), nominal value ``nominal["kappa"]``.

    Raises :class:`~workbench.errors.WorkbenchError` for a joint whose axis is not a signed
    unit coordinate axis (its rotation would carry inexact float constants).
    """
    from .symbolic import Parameterization

    joints = _joints(robot)
    for j in joints:
        if unit_axis(j.axis) is None:
            raise WorkbenchError(
                f"the {NAME} parameterization needs joint axes along +-x, +-y or +-z; joint "
                f"'{j.name}' of robot '{robot.name}' has axis {np.round(j.axis, 12).tolist()}"
            )
    nb = len(joints)
    arm = _has_armature(robot)
    nk = 17 * nb + 10 + (robot.nv if arm else 0)
    kappa = ca.SX.sym("kappa", nk)
    kappa0 = constants_values(robot)
    if kappa0.size != nk:  # pragma: no cover - the layout and the values are built together
        raise WorkbenchError(f"internal: kappa0 has {kappa0.size} entries, the layout {nk}")

    def placement(k):
        return SE3(quaternion_rotation(kappa[k + 3 : k + 7]), kappa[k : k + 3])

    def apply(kin):
        from .symbolic import copy_kinematics

        k = copy_kinematics(kin)
        k.joints = [replace(j, placement=placement(7 * b)) for b, j in enumerate(kin.joints)]
        k.pis = [kappa[7 * nb + 10 * b : 7 * nb + 10 * b + 10] for b in range(nb)]
        k.gravity = kappa[17 * nb : 17 * nb + 3]
        k.tip_placement = placement(17 * nb + 3)
        if arm:  # where the numeric model has an armature (kin.armature, nv), the symbols in its place
            k.armature = kappa[17 * nb + 10 : 17 * nb + 10 + robot.nv]
        return k

    return Parameterization(NAME, [("kappa", kappa)], apply, nominal={"kappa": kappa0})
