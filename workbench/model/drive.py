r"""Drive terms of a robot's joints: armature, viscous and Coulomb friction, an offset.

Per joint ``k`` (one per velocity coordinate):

.. math::

    \tau_k = [M(q) \ddot q + h(q, \dot q)]_k + \tau_{f,k}(\dot q_k),\qquad
    M(q) = M_\mathrm{rigid}(q) + \mathrm{diag}(I_a),\\
    \tau_{f,k}(\dot q_k) = F_{v,k} \dot q_k + F_{c,k} \tanh(\dot q_k / v_s) + F_{o,k}

- **armature** ``Ia`` (kg m^2, or kg for a prismatic joint): rotor inertia reflected through
  the gear, added to the diagonal of ``M`` as Pinocchio does (``model.armature``, included by
  ``pin.crba``, ``pin.rnea`` and ``pin.aba``);
- **viscous** ``Fv`` (N m s/rad): the URDF's ``<dynamics damping>`` (``model.damping``);
- **coulomb** ``Fc`` (N m): the URDF's ``<dynamics friction>`` (``model.friction``), in the
  smooth form :math:`F_c \tanh(\dot q / v_s)` with :math:`v_s` = ``coulomb_velocity``
  (:data:`COULOMB_VELOCITY`, 0.05 rad/s or m/s by default; a scalar or one value per joint):
  99.3 % of ``Fc`` at ``3 v_s``, a finite slope ``Fc / v_s`` at rest, so that an integrator
  sees a smooth right-hand side. A joint with :math:`v_{s,k} = 0` has the non-smooth
  :math:`F_{c,k} \operatorname{sign}(\dot q_k)` (an identification picks it for a joint whose
  data prefer it, :func:`workbench.ident.identify.coulomb_smoothing`; a plant with it has a
  right-hand side that jumps at :math:`\dot q_k = 0`, which an integrator crosses with small steps);
- **offset** ``Fo`` (N m): a constant torque (a current or torque-sensor offset).

The values live in the Pinocchio model (``armature``, ``damping``, ``friction``; the offset and
``v_s`` on the :class:`~workbench.Robot`), so Pinocchio's own algorithms agree with the
workbench's. :func:`workbench.load_robot` reads them from the URDF and takes a ``drive`` table
over them; :meth:`workbench.Robot.with_drive` gives a copy with other values.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import WorkbenchError

__all__ = ["Drive", "drive_from", "coulomb_form", "DRIVE_TERMS", "DRIVE_KEYS", "COULOMB_VELOCITY"]

#: The drive terms in column order and the :class:`Drive` field of each.
DRIVE_TERMS = {"Ia": "armature", "Fv": "viscous", "Fc": "coulomb", "Fo": "offset"}
#: Keys of a drive table (``damping`` and ``friction`` are the URDF's names of ``viscous`` and ``coulomb``).
DRIVE_KEYS = ("armature", "viscous", "coulomb", "offset", "coulomb_velocity", "damping", "friction")
#: Default :math:`v_s` of the smooth Coulomb form :math:`F_c \tanh(\dot q / v_s)` (rad/s or m/s).
COULOMB_VELOCITY = 0.05
_ALIAS = {"damping": "viscous", "friction": "coulomb"}


def coulomb_form(v, vs):
    r"""The Coulomb shape per joint, :math:`\tanh(\dot q_k / v_{s,k})` (``sign`` where
    :math:`v_{s,k} = 0`), of ``v`` (numpy nv or nv x N, or CasADi SX/MX nv x 1); ``vs``: a number
    or one per joint. With one positive value for every joint it is ``tanh(v / vs)`` with ``vs``
    a scalar (the graph and the numbers of a scalar ``coulomb_velocity``)."""
    import casadi as ca

    vs = np.asarray(vs, dtype=float).ravel()
    uniform = vs.size == 1 or bool(np.all(vs == vs[0]))
    if isinstance(v, (ca.SX, ca.MX)):
        if uniform and vs[0] > 0:
            return ca.tanh(v / float(vs[0]))
        vs = np.broadcast_to(vs, (v.shape[0],))
        return ca.vertcat(*[ca.sign(v[k]) if vs[k] == 0 else ca.tanh(v[k] / float(vs[k])) for k in range(v.shape[0])])
    v = np.asarray(v, dtype=float)
    if uniform and vs[0] > 0:
        return np.tanh(v / float(vs[0]))
    shape = (-1,) + (1,) * (v.ndim - 1)
    vs = np.broadcast_to(vs, (v.shape[0],)).reshape(shape)
    return np.where(vs > 0, np.tanh(v / np.where(vs > 0, vs, 1.0)), np.sign(v))


@dataclass(frozen=True, eq=False)
class Drive:
    """The drive terms of a robot (module docstring), one entry per joint (velocity coordinate).

    Attributes
    ----------
    armature, viscous, coulomb, offset : numpy.ndarray
    coulomb_velocity : numpy.ndarray
        :math:`v_s` of :math:`F_c \\tanh(\\dot q / v_s)`, one per joint (a number given is
        broadcast; 0: ``sign``, module docstring).
    """

    armature: np.ndarray
    viscous: np.ndarray
    coulomb: np.ndarray
    offset: np.ndarray
    coulomb_velocity: np.ndarray = COULOMB_VELOCITY

    def __post_init__(self):
        vs = np.array(np.broadcast_to(np.asarray(self.coulomb_velocity, dtype=float), np.shape(self.armature)))
        object.__setattr__(self, "coulomb_velocity", vs)

    @classmethod
    def zero(cls, nv, coulomb_velocity=COULOMB_VELOCITY):
        """No drive terms on ``nv`` joints."""
        z = np.zeros(nv)
        return cls(z, z.copy(), z.copy(), z.copy(), coulomb_velocity)

    @property
    def nv(self):
        return int(self.armature.size)

    def value(self, term):
        """The values of a term of :data:`DRIVE_TERMS` (``"Ia"``) or a field name (``"armature"``)."""
        return np.asarray(getattr(self, DRIVE_TERMS.get(term, term)), dtype=float).copy()

    @property
    def terms(self):
        """The terms of :data:`DRIVE_TERMS` with a non-zero value, in order (``()``: none)."""
        return tuple(t for t, f in DRIVE_TERMS.items() if np.any(getattr(self, f) != 0))

    @property
    def has_friction(self):
        return any(t in self.terms for t in ("Fv", "Fc", "Fo"))

    def friction(self, v):
        r"""The friction torque :math:`F_v \dot q + F_c \tanh(\dot q / v_s) + F_o` at ``v``
        (numpy array or CasADi SX/MX, nv)."""
        import casadi as ca

        if isinstance(v, (ca.SX, ca.MX)):
            out = type(v).zeros(self.nv)
            if np.any(self.viscous):
                out = out + ca.DM(self.viscous) * v
            if np.any(self.coulomb):
                out = out + ca.DM(self.coulomb) * coulomb_form(v, self.coulomb_velocity)
            if np.any(self.offset):
                out = out + ca.DM(self.offset)
            return out
        v = np.asarray(v, dtype=float)
        shape = (-1,) + (1,) * (v.ndim - 1)
        c = lambda a: a.reshape(shape)  # noqa: E731 (per joint along the first axis)
        return c(self.viscous) * v + c(self.coulomb) * coulomb_form(v, self.coulomb_velocity) + c(self.offset)

    @property
    def smoothing(self):
        """``coulomb_velocity`` as a number when every joint has the same value, else a list (as in :meth:`as_dict`)."""
        vs = self.coulomb_velocity
        return float(vs[0]) if vs.size and np.all(vs == vs[0]) else [float(x) for x in vs]

    def as_dict(self):
        """``{"armature": [...], "viscous": [...], "coulomb": [...], "offset": [...], "coulomb_velocity": vs}``
        (``vs`` a number when every joint has the same, else one per joint)."""
        out = {f: [float(x) for x in getattr(self, f)] for f in DRIVE_TERMS.values()}
        out["coulomb_velocity"] = self.smoothing
        return out

    def same(self, other):
        """Whether two drives have equal values."""
        return (np.array_equal(self.coulomb_velocity, other.coulomb_velocity)
                and all(np.array_equal(getattr(self, f), getattr(other, f)) for f in DRIVE_TERMS.values()))

    def __repr__(self):
        parts = [f"{f}={[float(x) for x in getattr(self, f)]}" for f in DRIVE_TERMS.values() if np.any(getattr(self, f))]
        vs = self.smoothing
        return f"Drive({', '.join(parts) or 'none'}, coulomb_velocity={vs:g})" if isinstance(vs, float) \
            else f"Drive({', '.join(parts) or 'none'}, coulomb_velocity={vs})"


def drive_from(value, nv, base=None, what="drive"):
    """A :class:`Drive` from a table ``{"armature": [...], ...}``, a :class:`Drive` or None.

    Parameters
    ----------
    value : dict, Drive or None
        Keys of :data:`DRIVE_KEYS`; a scalar broadcasts to every joint. Keys not given keep
        the values of ``base``.
    nv : int
    base : Drive, optional
        The values the table overrides (default: none).
    what : str
        Named in the one-line error.
    """
    base = base if base is not None else Drive.zero(nv)
    if value is None:
        return base
    if isinstance(value, Drive):
        if value.nv != nv:
            raise WorkbenchError(f"{what}: a Drive of {value.nv} joints for a robot of {nv}")
        return value
    if not isinstance(value, dict):
        raise WorkbenchError(f"{what} must be a table of drive terms ({', '.join(DRIVE_KEYS[:5])}), got {type(value).__name__}")
    bad = sorted(set(value) - set(DRIVE_KEYS))
    if bad:
        raise WorkbenchError(f"{what}: unknown key(s) {', '.join(bad)}; known: {', '.join(DRIVE_KEYS)}")
    twice = [k for k in _ALIAS if k in value and _ALIAS[k] in value]
    if twice:
        raise WorkbenchError(f"{what}: '{twice[0]}' and '{_ALIAS[twice[0]]}' name the same term; give one")
    vals = {f: base.value(f) for f in DRIVE_TERMS.values()}
    vs = base.coulomb_velocity
    for k, v in value.items():
        if k == "coulomb_velocity":
            vs = _smoothing(v, nv, what)
            continue
        f = _ALIAS.get(k, k)
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise WorkbenchError(f"{what}: '{k}' must be a number or one per joint, got {v!r}") from None
        if a.ndim == 0:
            a = np.full(nv, float(a))
        if a.shape != (nv,):
            raise WorkbenchError(f"{what}: '{k}' must be a number or one per joint ({nv}), got {a.size} values")
        if not np.all(np.isfinite(a)):
            raise WorkbenchError(f"{what}: '{k}' must be finite, got {a.tolist()}")
        if f != "offset" and np.any(a < 0):
            raise WorkbenchError(f"{what}: '{k}' must be >= 0, got {a.tolist()}")
        vals[f] = a
    return Drive(vals["armature"], vals["viscous"], vals["coulomb"], vals["offset"], vs)


def _smoothing(v, nv, what):
    """``coulomb_velocity`` of a table: a number > 0, or one per joint, each > 0 or 0 (``sign``)."""
    bad = f"{what}: coulomb_velocity must be a number > 0 (rad/s) or one per joint ({nv}), each > 0 or 0 (sign), got {v!r}"
    if isinstance(v, bool) or isinstance(v, str):
        raise WorkbenchError(bad)
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise WorkbenchError(bad) from None
    if a.ndim == 0:
        if not (np.isfinite(a) and a > 0):
            raise WorkbenchError(bad)
        return float(a)
    if a.shape != (nv,) or not np.all(np.isfinite(a)) or np.any(a < 0):
        raise WorkbenchError(bad)
    return a.copy()
