r"""The identification regressor: the model's rigid-body regressor with drive-term columns.

The rigid-body part is the model's own ``Y(q, v, a)`` (:mod:`workbench.model.regressor`,
Pinocchio's ten dynamic parameters of every link about its joint frame, in Pinocchio's
order). Per joint ``k`` (1-based) the drive terms append one column each, non-zero in row
``k`` only:

.. math::

    \tau_k = Y_k(q, \dot q, \ddot q)\,\pi + I_{a,k}\,\ddot q_k + F_{v,k}\,\dot q_k
             + F_{c,k}\,\sigma(\dot q_k) + F_{o,k}

- armature ``Ia_k``: column ``qdd_k`` (rotor inertia reflected through the gear);
- viscous friction ``Fv_k``: column ``qd_k``;
- Coulomb friction ``Fc_k``: column :math:`\sigma(\dot q_k)`, ``sign(qd_k)`` in the
  identification (samples slower than a threshold are left out of the fit, see
  :mod:`workbench.ident.identify`) and the smooth :math:`\tanh(\dot q_k / v_s)` in the
  excitation design, which needs gradients (:data:`SMOOTH_VELOCITY`);
- offset ``Fo_k`` (optional): column ``1`` (a torque-sensor or current offset).

The columns are the model's own (:func:`workbench.model.regressor.drive_columns` and
:func:`~workbench.model.regressor.drive_block`): the rigid part is the first ``10 nb`` columns
of the model's ``Y``, the drive terms those asked for here, whatever the robot's own drive
terms (:mod:`workbench.model.drive`) are.

**Standard names.** ``m_k mx_k my_k mz_k Ixx_k Ixy_k Iyy_k Ixz_k Iyz_k Izz_k`` (Pinocchio's
dynamic parameters of link ``k`` about its joint frame: ``mx = m c_x``, inertia about the
joint origin), then ``Ia_k Fv_k Fc_k Fo_k``.

**Base parameters** of the augmented regressor, by QR with column pivoting on seeded random
states, as :func:`workbench.model.regressor.base_parameters` does for the rigid part (the
armature of a first joint with a vertical axis, for one, joins that link's ``Izz``).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from ..model.regressor import DRIVE_COLUMNS as _DRIVE_COLUMNS, drive_block, drive_columns, stacked

__all__ = ["STANDARD", "DRIVE_TERMS", "FRICTION_KINDS", "SMOOTH_VELOCITY", "Columns", "columns", "standard_names",
           "drive_terms", "BaseSet", "base_set", "combination_text"]

#: Pinocchio's dynamic parameters of one link, as named in identification outputs.
STANDARD = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
#: The drive terms, in column order: armature, viscous, Coulomb, offset (the model's).
DRIVE_TERMS = _DRIVE_COLUMNS
#: Friction kinds a user may ask for, and the drive term of each.
FRICTION_KINDS = {"viscous": "Fv", "coulomb": "Fc", "offset": "Fo"}
#: :math:`v_s` (rad/s or m/s) of the smooth Coulomb column :math:`\tanh(\dot q / v_s)` used by the
#: excitation design.
SMOOTH_VELOCITY = 0.05


def drive_terms(friction=("viscous", "coulomb"), armature=True):
    """The drive terms asked for, in :data:`DRIVE_TERMS` order (``("Ia", "Fv", "Fc")`` by default)."""
    if isinstance(friction, str):
        friction = [f.strip() for f in friction.split(",") if f.strip()]
    friction = list(friction or ())
    bad = [f for f in friction if f not in FRICTION_KINDS]
    if bad:
        raise WorkbenchError(f"unknown friction kind(s) {', '.join(map(repr, bad))}; known: {', '.join(FRICTION_KINDS)}")
    want = {FRICTION_KINDS[f] for f in friction} | ({"Ia"} if armature else set())
    return tuple(t for t in DRIVE_TERMS if t in want)


def standard_names(nv, terms):
    """Names of the standard parameters: ten per link, then one per joint and drive term."""
    names = [f"{p}_{k}" for k in range(1, nv + 1) for p in STANDARD]
    names += [f"{t}_{k}" for t in terms for k in range(1, nv + 1)]
    return names


@dataclass
class Columns:
    """The augmented regressor of a robot.

    Attributes
    ----------
    robot : workbench.Robot
    terms : tuple of str
        The drive terms (:data:`DRIVE_TERMS` subset).
    names : list of str
        The standard parameter names (:func:`standard_names`), one per column.
    nrigid : int
        ``10 nv`` rigid-body columns come first.
    """

    robot: object
    terms: tuple
    names: list
    nrigid: int

    @property
    def n(self):
        return len(self.names)

    def symbolic(self, q, v, a, *, smooth=SMOOTH_VELOCITY):
        """The augmented regressor (SX or MX, nv x n) at one state; ``smooth=None``: ``sign(qd)``."""
        Y = self.robot.symbolic().Y(q, v, a)[:, : self.nrigid]
        return ca.horzcat(Y, drive_columns(v, a, self.terms, smooth))

    def numeric(self, Q, V, A, *, coulomb_mask=None, smooth=None, lead=None):
        """The stacked regressor ``W`` ((N nv) x n, sample-major: rows ``i nv .. i nv + nv - 1`` are
        sample ``i``) at the columns of ``Q, V, A`` (nq x N, nv x N, nv x N).

        ``coulomb_mask`` (nv x N of bool, optional): where ``False`` the Coulomb column is set
        to 0 (a sample too slow for ``sign(qd)``; its row is dropped by the caller).
        ``smooth`` (per joint, optional): the Coulomb column is ``tanh(qd_k / smooth_k)`` where
        ``smooth_k > 0`` (``sign(qd_k)`` where 0 or without ``smooth``). ``lead`` (per joint, s,
        optional): the Coulomb column is taken at ``qd_k + lead_k qdd_k`` (the velocity ``lead_k``
        ahead; :func:`workbench.ident.identify.coulomb_smoothing`)."""
        Q, V, A = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (Q, V, A))
        nv, N = V.shape
        sym = self.robot.symbolic()
        W = stacked(sym.Y, Q, V, A, sym.np)[:, :, : self.nrigid]  # N x nv x nr
        D = drive_block(V, A, self.terms, coulomb_velocity=smooth, coulomb_mask=coulomb_mask)
        if lead is not None and "Fc" in self.terms:
            ahead = V + np.broadcast_to(np.asarray(lead, float), (nv,))[:, None] * A
            i = self.terms.index("Fc") * nv
            D[:, :, i:i + nv] = drive_block(ahead, A, ("Fc",), coulomb_velocity=smooth, coulomb_mask=coulomb_mask)
        return np.concatenate([W, D], axis=2).reshape(N * nv, -1)

    def nominal(self):
        """The URDF's standard parameters (drive terms: the URDF's ``<dynamics>`` damping and
        friction as ``Fv``/``Fc``, Pinocchio's armature as ``Ia``, offsets 0)."""
        m = self.robot.model
        vals = {"Ia": np.asarray(m.armature, float), "Fv": np.asarray(m.damping, float),
                "Fc": np.asarray(m.friction, float), "Fo": np.zeros(m.nv)}
        return np.concatenate([self.robot.symbolic().pi[: self.nrigid]] + [vals[t] for t in self.terms])


def columns(robot, friction=("viscous", "coulomb"), armature=True):
    """The :class:`Columns` of ``robot`` with the drive terms asked for (:func:`drive_terms`)."""
    if robot.nq != robot.nv:
        raise WorkbenchError(f"identification of robot '{robot.name}': continuous joints (nq != nv) are not supported yet")
    terms = drive_terms(friction, armature)
    return Columns(robot=robot, terms=terms, names=standard_names(robot.nv, terms), nrigid=10 * robot.nv)


@dataclass
class BaseSet:
    """Base parameters of an augmented regressor: ``beta = G pi``, ``W pi = W[:, columns] beta``.

    Attributes
    ----------
    columns : list of int
        The independent columns (increasing).
    grouping : ndarray, shape (r, n)
    names : list of str
        One per base parameter: the name of its independent column.
    """

    columns: list
    grouping: np.ndarray
    names: list

    @property
    def rank(self):
        return len(self.columns)

    def combination(self, row, standard):
        """``{standard name: coefficient}`` of base parameter ``row`` (non-zero coefficients)."""
        g = self.grouping[row]
        return {standard[j]: float(g[j]) for j in np.nonzero(g)[0]}


def base_set(cols, *, samples=None, seed=20150401):
    """The :class:`BaseSet` of :class:`Columns` ``cols``, from seeded random states."""
    from ..model.regressor import random_states

    nv, n = cols.robot.nv, cols.n
    samples = samples or max(30, 3 * n // nv + 10)
    Q, V, A = random_states(cols.robot, samples, seed)
    return base_of(cols.numeric(Q, V, A), cols.names)


def base_of(W, names, tolerance=None):
    """:class:`BaseSet` of a stacked regressor ``W``: QR with column pivoting, ``K = R_bb^{-1} R_bd``
    (:func:`workbench.model.regressor.pivoted_base`, the model's own base-parameter route)."""
    from ..model.regressor import pivoted_base

    b, G, _ = pivoted_base(W, tolerance)
    return BaseSet(columns=b, grouping=G, names=[names[c] for c in b])


def combination_text(comb):
    """``"Izz_1 + 0.19*m_2"``: a combination as text, its leading 1 coefficient first."""
    parts = []
    for k, c in comb.items():
        parts.append(k if c == 1.0 and not parts else f"{c:+.6g}*{k}")
    return " ".join(parts)
