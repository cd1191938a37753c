"""Base (identifiable) dynamic parameters, by QR on seeded regressor samples.

As SymPyBotics does numerically: stack ``Y(q, v, a)`` at random states into
``W``, take the QR factorisation with column pivoting ``W P = Q R``, read the
rank ``r`` off the diagonal of ``R``, and split the pivoted columns into the
independent ones (``b``) and the rest (``d``). Then

.. math::

    Y \\pi = Y_b \\beta,\\qquad \\beta = \\pi_b + K \\pi_d,\\qquad
    K = R_{bb}^{-1} R_{bd},

and the grouping matrix ``G`` (r x np) gives ``beta = G pi``.

**Drive-term columns** (:mod:`workbench.model.drive`). Per joint ``k`` each drive term adds one
column, non-zero in row ``k`` only, after the ``10 nb`` rigid ones, term after term
(:data:`DRIVE_COLUMNS`), joint after joint:

.. math::

    \\tau_k + \\tau_{f,k} = Y_k \\pi + I_{a,k} \\ddot q_k + F_{v,k} \\dot q_k
        + F_{c,k} \\sigma(\\dot q_k) + F_{o,k}

with :math:`\\sigma(\\dot q) = \\tanh(\\dot q / v_s)` (the model's smooth Coulomb form) or
``sign(qd)`` (identification from data, :mod:`workbench.ident`). The model's ``Y`` carries the
columns of the terms the robot has (``sym.drive_terms``); :func:`drive_columns` and
:func:`drive_block` build any set. The base parameters group them like the rest (the armature
of a first joint with a vertical axis joins that link's ``Izz``).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg

__all__ = ["BaseParameters", "base_parameters", "pivoted_base", "random_states", "drive_columns", "drive_block",
           "stacked", "DRIVE_COLUMNS"]

#: The drive terms in column order: armature, viscous, Coulomb, offset.
DRIVE_COLUMNS = ("Ia", "Fv", "Fc", "Fo")


def drive_columns(v, a, terms, coulomb_velocity=None):
    """The drive-term columns (nv x nv len(terms), SX/MX) at one state, in ``terms`` order.

    ``Ia``: ``diag(a)``; ``Fv``: ``diag(v)``; ``Fc``: ``diag(tanh(v / coulomb_velocity))``
    (``coulomb_velocity`` a number or one per joint, a joint's 0 or ``None``: ``sign``,
    :func:`workbench.model.drive.coulomb_form`); ``Fo``: the identity.
    """
    from .drive import coulomb_form

    cols = []
    for t in terms:
        if t == "Ia":
            d = a
        elif t == "Fv":
            d = v
        elif t == "Fc":
            d = ca.sign(v) if coulomb_velocity is None else coulomb_form(v, coulomb_velocity)
        elif t == "Fo":
            d = ca.DM.ones(v.shape[0])
        else:
            raise ValueError(f"unknown drive term {t!r}")
        cols.append(ca.diag(d))
    return ca.horzcat(*cols) if cols else type(v).zeros(v.shape[0], 0)


def drive_block(V, A, terms, *, coulomb_velocity=None, coulomb_mask=None):
    """The drive-term columns at ``N`` samples (``V, A``: nv x N) as an ``N x nv x (nv len(terms))``
    array (numpy); ``coulomb_velocity`` (scalar or per joint, optional): the Coulomb column is
    ``tanh(qd_k / v_k)`` where ``v_k > 0``, ``sign(qd_k)`` where 0 or without it; ``coulomb_mask``
    (nv x N of bool): where False the Coulomb column is 0."""
    V, A = np.atleast_2d(np.asarray(V, float)), np.atleast_2d(np.asarray(A, float))
    nv, N = V.shape
    eye = np.eye(nv)
    blocks = []
    for t in terms:
        if t == "Ia":
            d = A
        elif t == "Fv":
            d = V
        elif t == "Fc":
            d = np.sign(V)
            if coulomb_velocity is not None:
                vs = np.broadcast_to(np.asarray(coulomb_velocity, float), (nv,))[:, None]
                d = np.where(vs > 0, np.tanh(V / np.where(vs > 0, vs, 1.0)), d)
            if coulomb_mask is not None:
                d = np.where(coulomb_mask, d, 0.0)
        elif t == "Fo":
            d = np.ones_like(V)
        else:
            raise ValueError(f"unknown drive term {t!r}")
        blocks.append(d.T[:, :, None] * eye[None, :, :])
    return np.concatenate(blocks, axis=2) if blocks else np.zeros((N, nv, 0))


def stacked(Y, Q, V, A, ncols):
    """The regressor Function ``Y(q, v, a)`` (nv x ``ncols``) at the columns of ``Q, V, A`` as one
    ``N x nv x ncols`` array (sample-major)."""
    N = np.atleast_2d(V).shape[1]
    nv = np.atleast_2d(V).shape[0]
    W = np.asarray(Y.map(N)(Q, V, A))  # nv x (ncols N)
    return W.reshape(nv, ncols, N, order="F").transpose(2, 0, 1)


@dataclass
class BaseParameters:
    """The base parameter set of a regressor.

    Attributes
    ----------
    columns : list of int
        Indices into ``pi`` of the independent columns (``Y_b = Y[:, columns]``).
    names : list of str
        The base parameters as linear combinations of ``pi`` names.
    grouping : ndarray, shape (r, 10 nb)
        ``beta = grouping @ pi``.
    rank : int
    samples : int
        Number of random states stacked.
    seed : int
    Yb : casadi.Function
        ``Yb(q, v, a) -> Yb`` with ``tau = Yb beta``.
    """

    columns: list
    names: list
    grouping: np.ndarray
    rank: int
    samples: int
    seed: int
    tolerance: float
    Yb: object

    def values(self, pi):
        """``beta = G pi``."""
        return self.grouping @ np.asarray(pi, dtype=float)


def random_states(robot, n, seed):
    """``n`` seeded random ``(q, v, a)`` with ``q`` on the manifold (nq x n, nv x n, nv x n)."""
    import pinocchio as pin

    rng = np.random.default_rng(seed)
    model = robot.model
    q0 = pin.neutral(model)
    Q = np.empty((model.nq, n))
    for k in range(n):
        Q[:, k] = pin.integrate(model, q0, rng.uniform(-np.pi, np.pi, model.nv))
    V = rng.uniform(-2, 2, (model.nv, n))
    A = rng.uniform(-5, 5, (model.nv, n))
    return Q, V, A


def pivoted_base(W, tolerance=None):
    r"""The base columns of a stacked regressor ``W`` and their grouping, by QR with column pivoting.

    ``W P = Q R``; the rank ``r`` counts ``|R_ii| > tolerance`` (default ``max(W.shape) eps |R_00|
    1e3``). The first ``r`` pivoted columns are the base ones ``b`` and the rest ``d`` are
    combinations of them, :math:`W_d = W_b K` with :math:`K = R_{bb}^{-1} R_{bd}` (entries below
    1e-10 set to 0): the base parameters are :math:`\pi_b + K \pi_d`.

    Returns
    -------
    (list of int, numpy.ndarray (r, ncols), float)
        ``b`` in increasing order, ``G`` with ``G[i] @ pi`` the base parameter of column ``b[i]``
        (1 at ``b[i]``, ``K`` in the columns ``d``), and the tolerance used.
    """
    _, R, P = scipy.linalg.qr(W, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    if tolerance is None:
        tolerance = max(W.shape) * np.finfo(float).eps * (d[0] if d.size else 1.0) * 1e3
    r = int(np.sum(d > tolerance))
    b = list(P[:r])
    dd = list(P[r:])
    K = np.linalg.solve(R[:r, :r], R[:r, r:]) if dd else np.zeros((r, 0))
    K[np.abs(K) < 1e-10] = 0.0
    G = np.zeros((r, W.shape[1]))
    for row, col in enumerate(b):
        G[row, col] = 1.0
    for c, col in enumerate(dd):
        G[:, col] = K[:, c]
    order = np.argsort(b)
    return [int(b[i]) for i in order], G[order], float(tolerance)


def base_parameters(sym, *, samples=None, seed=20150401, tolerance=None):
    """Compute the :class:`BaseParameters` of a :class:`~workbench.model.symbolic.SymbolicModel`."""
    robot = sym.robot
    npar = sym.np
    nv = sym.nv
    if samples is None:
        samples = max(20, 3 * npar // max(nv, 1) + 10)
    Q, V, A = random_states(robot, samples, seed)
    Y = sym.Y
    if sym.parameter_names:
        from ..errors import WorkbenchError

        raise WorkbenchError("base parameters are computed on the numeric model (parameters=None)")
    W = stacked(Y, Q, V, A, npar).reshape(samples * nv, npar)
    b, G, tolerance = pivoted_base(W, tolerance)
    r = len(b)
    names = []
    pn = sym.pi_names
    for row in range(r):
        terms = []
        for col in np.nonzero(G[row])[0]:
            c = G[row, col]
            if col == b[row] and c == 1.0:
                terms.insert(0, pn[col])
            else:
                terms.append(f"{c:+.6g}*{pn[col]}")
        names.append(" ".join(terms))
    q = ca.SX.sym("q", sym.nq)
    v = ca.SX.sym("v", nv)
    a = ca.SX.sym("a", nv)
    Yb = ca.Function("Yb", [q, v, a], [Y(q, v, a)[:, b]], ["q", "v", "a"], ["Yb"])
    return BaseParameters(
        columns=[int(x) for x in b],
        names=names,
        grouping=G,
        rank=r,
        samples=samples,
        seed=seed,
        tolerance=float(tolerance),
        Yb=Yb,
    )
