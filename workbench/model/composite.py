"""The joint-space inertia ``M(q)`` by the composite rigid body algorithm, on SX scalars.

:func:`crba_local` is Featherstone's CRBA in the local (joint-frame) convention, the
one Pinocchio's ``crba`` uses, built so that the SX graph holds only the products
that are not structurally zero:

* a composite inertia is kept as its 10 numbers ``(m, h, I_o)`` (mass, first moment
  ``h = m c``, rotational inertia about the joint origin; ``I_o`` symmetric, 6
  entries), never as a 6 x 6 matrix;
* the child-to-parent transform ``liMi(q) = placement * X_J(q)`` is applied as a
  sequence of elementary steps, never as one dense product: the joint's own rotation
  about a unit axis ``+-e_k`` (it only mixes the two other coordinates), then the
  placement's rotation (numeric: its exact zeros drop out; or SX, e.g. the exactly
  orthogonal quaternion rotation of ``robot.symbolic("constants")``,
  :mod:`workbench.model.generic`) and its translation (numeric or SX);
* a joint about a unit axis has a selector as motion subspace: ``F = I^c S`` is a
  column of ``I_o`` and two entries of ``h``, and ``M_ij = S_i^T F`` one entry;
* ``M`` is symmetric: each ``M_ij``, ``i <= j``, is one SX node written to both halves.

.. math::

    I^c_{\\lambda(i)} \\mathrel{+}= {}^{\\lambda(i)}X_i^*\\, I^c_i\\, {}^iX_{\\lambda(i)},\\qquad
    F_i = I^c_i S_i,\\quad M_{ii} = S_i^T F_i,\\qquad
    F \\leftarrow {}^{\\lambda(k)}X_k^* F,\\quad M_{\\lambda(k) i} = S_{\\lambda(k)}^T F,

with the inertia and force transports (``aMb = (R, p)``, ``r = R h``)

.. math::

    h' = r + m p,\\quad
    I_o' = R I_o R^T - (p r^T + r p^T - 2 (r \\cdot p) 1) - m [p]_\\times^2,\\qquad
    f' = R f,\\quad n' = R n + p \\times R f .
"""
from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["crba_local", "unit_axis"]

# symmetric 3 x 3 as a dict {(i, j): entry} with i <= j
_PAIRS = [(0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2)]


def _key(i, j):
    return (i, j) if i <= j else (j, i)


def unit_axis(axis):
    """``(k, sign)`` if ``axis`` is exactly ``sign * e_k``, else ``None``."""
    a = np.asarray(axis, dtype=float).ravel()
    nz = np.flatnonzero(a)
    if nz.size == 1 and abs(a[nz[0]]) == 1.0:
        return int(nz[0]), float(np.sign(a[nz[0]]))
    return None


class _Rot:
    """A rotation about ``sign * e_k`` by the angle of cosine ``c`` and sine ``s`` (SX)."""

    def __init__(self, k, sign, c, s):
        self.i, self.j, self.k = (k + 1) % 3, (k + 2) % 3, k
        self.c, self.s = c, s * sign if sign < 0 else s
        self._sym = None

    def vec(self, x):
        i, j, c, s = self.i, self.j, self.c, self.s
        y = list(x)
        y[i] = c * x[i] - s * x[j]
        y[j] = s * x[i] + c * x[j]
        return y

    def sym(self, S):
        """``R S R^T`` of a symmetric ``S``."""
        if self._sym is None:
            c, s = self.c, self.s
            self._sym = (c * c, s * s, c * s)
        cc, ss, cs = self._sym
        i, j, k = self.i, self.j, self.k
        a, b, d = S[_key(i, i)], S[_key(i, j)], S[_key(j, j)]
        e, f = S[_key(i, k)], S[_key(j, k)]
        out = dict(S)
        t = 2 * cs * b
        out[_key(i, i)] = cc * a - t + ss * d
        out[_key(j, j)] = ss * a + t + cc * d
        out[_key(i, j)] = cs * (a - d) + (cc - ss) * b
        out[_key(i, k)] = self.c * e - self.s * f
        out[_key(j, k)] = self.s * e + self.c * f
        return out


def _num_vec(R, x):
    return [_lin(R[r], x) for r in range(3)]


def _entries(X, shape):
    """Entries of a DM / SX matrix as nested lists: floats where constant, SX scalars otherwise."""
    def one(e):
        if isinstance(e, ca.SX):
            return float(ca.DM(e)) if e.is_constant() else e
        return float(e)

    X = ca.SX(X) if not isinstance(X, ca.SX) else X
    if shape[1] == 1:
        return [one(X[r]) for r in range(shape[0])]
    return [[one(X[r, c]) for c in range(shape[1])] for r in range(shape[0])]


def _lin(row, x):
    """``sum_j row_j x_j`` with the exact zeros (and ones) of the constant entries of ``row`` skipped."""
    acc = None
    for w, xj in zip(row, x):
        if isinstance(w, float) and w == 0.0:
            continue
        if isinstance(w, float) and abs(w) == 1.0:
            term = xj if w == 1.0 else -xj
        else:
            term = w * xj
        acc = term if acc is None else acc + term
    return 0 if acc is None else acc


def _num_sym(R, S):
    """``R S R^T`` for ``R`` as nested lists (see :func:`_entries`) and a symmetric ``S``."""
    full = [[S[_key(a, b)] for b in range(3)] for a in range(3)]
    T = [[_lin(R[r], [full[a][c] for a in range(3)]) for c in range(3)] for r in range(3)]  # R S
    return {(r, c): _lin(R[c], T[r]) for r, c in _PAIRS}


def _sym_vec(R, x):
    """``R x`` for a general SX rotation ``R`` (a joint about a non-unit axis)."""
    return [sum((R[r, c] * x[c] for c in range(3)), 0) for r in range(3)]


def _sym_rot_sym(R, S):
    full = ca.vertcat(*[ca.horzcat(*[S[_key(a, b)] for b in range(3)]) for a in range(3)])
    T = ca.mtimes(ca.mtimes(R, full), R.T)
    return {(r, c): T[r, c] for r, c in _PAIRS}


def _cross(p, f):
    return [p[1] * f[2] - p[2] * f[1], p[2] * f[0] - p[0] * f[2], p[0] * f[1] - p[1] * f[0]]


def _translate_inertia(m, h, Io, p):
    """Move ``(m, h, I_o)`` by the translation ``p`` (``h`` already rotated)."""
    hn = [h[a] + m * p[a] for a in range(3)]
    rp = sum((h[a] * p[a] for a in range(3)), 0)
    out = {}
    for a, b in _PAIRS:
        # -(p r^T + r p^T - 2 (r.p) 1) - m [p]x^2,  [p]x^2 = p p^T - |p|^2 1
        sym = p[a] * h[b] + h[a] * p[b]
        pp = p[a] * p[b] - (sum(x * x for x in p) if a == b else 0)
        v = Io[a, b] - sym - m * pp
        if a == b:
            v = v + 2 * rp
        out[a, b] = v
    return m, hn, out


class _Step:
    """``liMi(q)`` of one joint as elementary steps (see the module docstring)."""

    def __init__(self, j, q):
        qj = q[j.idx_q : j.idx_q + j.nq]
        self.rot = None  # _Rot about a unit axis
        self.Rsym = None  # general SX rotation (non-unit axis)
        self.tj = None  # prismatic translation (SX 3-list)
        ua = unit_axis(j.axis)
        if j.kind in ("revolute", "continuous"):
            c, s = (ca.cos(qj[0]), ca.sin(qj[0])) if j.kind == "revolute" else (qj[0], qj[1])
            if ua is not None:
                self.rot = _Rot(ua[0], ua[1], c, s)
            else:
                from .spatial import rodrigues

                self.Rsym = rodrigues(j.axis, c, s)
        else:
            self.tj = [float(j.axis[a]) * qj[0] if j.axis[a] != 0.0 else 0 for a in range(3)]
        R = _entries(j.placement.R, (3, 3))
        eye = [[1.0 if r == c else 0.0 for c in range(3)] for r in range(3)]
        numeric = all(isinstance(x, float) for row in R for x in row)
        self.Rp = None if numeric and R == eye else R
        p = _entries(j.placement.p, (3, 1))
        self.pp = None if all(isinstance(x, float) and x == 0.0 for x in p) else [0 if isinstance(x, float) and x == 0.0 else x for x in p]

    def inertia(self, m, h, Io):
        if self.rot is not None:
            h, Io = self.rot.vec(h), self.rot.sym(Io)
        elif self.Rsym is not None:
            h, Io = _sym_vec(self.Rsym, h), _sym_rot_sym(self.Rsym, Io)
        else:
            m, h, Io = _translate_inertia(m, h, Io, self.tj)
        if self.Rp is not None:
            h, Io = _num_vec(self.Rp, h), _num_sym(self.Rp, Io)
        if self.pp is not None:
            m, h, Io = _translate_inertia(m, h, Io, self.pp)
        return m, h, Io

    def force(self, f, n):
        if self.rot is not None:
            f, n = self.rot.vec(f), self.rot.vec(n)
        elif self.Rsym is not None:
            f, n = _sym_vec(self.Rsym, f), _sym_vec(self.Rsym, n)
        else:
            n = [n[a] + x for a, x in enumerate(_cross(self.tj, f))]
        if self.Rp is not None:
            f, n = _num_vec(self.Rp, f), _num_vec(self.Rp, n)
        if self.pp is not None:
            n = [n[a] + x for a, x in enumerate(_cross(self.pp, f))]
        return f, n


def _own(pi):
    m = pi[0]
    h = [pi[1], pi[2], pi[3]]
    Io = {(0, 0): pi[4], (0, 1): pi[5], (1, 1): pi[6], (0, 2): pi[7], (1, 2): pi[8], (2, 2): pi[9]}
    return m, h, Io


def _dot_axis(j, f, n):
    """``S_j^T [f; n]``."""
    ua = unit_axis(j.axis)
    vec = f if j.kind == "prismatic" else n
    if ua is not None:
        return vec[ua[0]] if ua[1] > 0 else -vec[ua[0]]
    return sum((float(j.axis[a]) * vec[a] for a in range(3) if j.axis[a] != 0.0), 0)


def _column(j, m, h, Io):
    """``F = I^c S`` of joint ``j``: ``[a x h; I_o a]`` (revolute) or ``[m a; h x a]`` (prismatic)."""
    a = [float(x) if x != 0.0 else 0 for x in j.axis]
    full = [[Io[_key(r, c)] for c in range(3)] for r in range(3)]
    if j.kind == "prismatic":
        return [m * x if x != 0 else 0 for x in a], _cross(h, a)
    return _cross(a, h), [_lin(a, full[r]) for r in range(3)]


def crba_local(kin, q):
    """``M(q)`` (nv x nv SX, symmetric) by the CRBA in joint frames (see the module docstring).

    Parameters
    ----------
    kin : workbench.model.dynamics.Kinematics
        Joints (1-DoF: revolute, continuous, prismatic) and the 10 dynamic parameters
        of each body (numeric or SX).
    q : casadi.SX
        Configuration, ``nq`` x 1.
    """
    joints = kin.joints
    n = len(joints)
    steps = {j.id: _Step(j, q) for j in joints}
    pis = [kin.pis[k] for k in range(n)]
    comp = {j.id: _own([pis[k][r] for r in range(10)]) for k, j in enumerate(joints)}
    for j in reversed(joints):
        if j.parent > 0:
            m, h, Io = steps[j.id].inertia(*comp[j.id])
            pm, ph, pI = comp[j.parent]
            comp[j.parent] = (pm + m, [ph[a] + h[a] for a in range(3)], {k2: pI[k2] + Io[k2] for k2 in _PAIRS})
    byid = {j.id: j for j in joints}
    M = ca.SX.zeros(kin.nv, kin.nv)
    for j in joints:
        f, nn = _column(j, *comp[j.id])
        M[j.idx_v, j.idx_v] = _dot_axis(j, f, nn)
        k = j
        while k.parent > 0:
            f, nn = steps[k.id].force(f, nn)
            k = byid[k.parent]
            val = _dot_axis(k, f, nn)
            M[k.idx_v, j.idx_v] = val
            M[j.idx_v, k.idx_v] = val
    return M
