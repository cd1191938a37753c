"""One-period maps of a design run at a fixed period: the step methods' ``R(X)``, the sampled
observer's error map and the sampled-data loop's map (definitions: :mod:`workbench.analysis.rates`).
"""
from __future__ import annotations

import numpy as np

from ..codegen.discrete import DEFAULT_METHOD
from ..errors import WorkbenchError
from .loop_linearization import linearizer

__all__ = [
    "METHODS", "RK4_REAL_LIMIT", "check_method", "check_substeps", "stability_polynomial", "neutral_keep",
    "io_maps", "observer_map", "sampled_loop_map", "loop_phi", "loop_keep",
]

METHODS = ("euler", "rk4", "zoh")
#: The real-axis RK4 stability limit: ``|R(-x)| = 1`` at ``x = RK4_REAL_LIMIT``.
RK4_REAL_LIMIT = 2.785293563405282


def check_method(method):
    """Refuse a step method not in :data:`METHODS` (one line, :class:`~workbench.errors.WorkbenchError`)."""
    if method not in METHODS:
        raise WorkbenchError(f"unknown step method {method!r}; known: {', '.join(METHODS)}")


def check_substeps(substeps):
    """``substeps`` as an int, refused unless a whole number >= 1."""
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise WorkbenchError(f"substeps must be a whole number >= 1, got {substeps!r}")
    return int(substeps)


def stability_polynomial(method, X, substeps=1):
    """``R(X)`` of a method (:mod:`workbench.analysis.rates`) for a scalar, a vector of scalars or a square matrix."""
    check_method(method)
    X = np.asarray(X)
    if X.ndim == 2 and X.shape[0] == X.shape[1] and X.shape[0] > 0:
        n = X.shape[0]
        eye = np.eye(n)
        if method == "euler":
            return eye + X
        if method == "zoh":
            import scipy.linalg as sla

            return sla.expm(X)
        H = X / substeps
        R = eye + H @ (eye + H @ (eye / 2 + H @ (eye / 6 + H / 24)))
        return np.linalg.matrix_power(R, substeps)
    if method == "euler":
        return 1 + X
    if method == "zoh":
        return np.exp(X)
    H = X / substeps
    return (1 + H * (1 + H * (0.5 + H * (1 / 6 + H / 24)))) ** substeps


def neutral_keep(S, rows=(), cols=()):
    """Indices of the ``n`` states of ``S`` (n x n) left once neutral states are removed.

    State ``i`` is neutral when its row of ``S`` (over the states kept) and of every ``rows``
    matrix (n x m, its other inputs) is zero -- it does not move -- or when its column of ``S``
    and of every ``cols`` matrix (k x n, what else reads it) is zero -- nothing reads it. Such a
    state is an exact eigenvalue 1 of every one-period map (block-triangular deflation);
    removal is repeated until none is left."""
    n = S.shape[0]
    keep = list(range(n))
    mats = [S] + [np.asarray(m) for m in rows] + [np.asarray(m) for m in cols]
    scale = max([0.0] + [float(np.max(np.abs(m))) for m in mats if m.size])
    tol = 1e-14 * scale
    changed = True
    while changed:
        changed = False
        for i in list(keep):
            row0 = np.all(np.abs(S[i, keep]) <= tol) and all(np.all(np.abs(m[i, :]) <= tol) for m in rows)
            col0 = np.all(np.abs(S[keep, i]) <= tol) and all(np.all(np.abs(m[:, i]) <= tol) for m in cols)
            if row0 or col0:
                keep.remove(i)
                changed = True
    return keep


def _expm(X):
    """``exp`` of a stack of square matrices ``(K, n, n)``: scaling and squaring of a degree-16
    Taylor polynomial after scaling to a norm <= 1/2 (relative truncation error < 1e-19), all
    the stack at once (scipy's expm loops over a stack in Python)."""
    X = np.asarray(X, dtype=float)
    K, n = X.shape[0], X.shape[-1]
    if n == 0:
        return X.copy()
    nrm = np.max(np.sum(np.abs(X), axis=1), axis=1)  # 1-norm of each
    s = np.where(nrm > 0.5, np.ceil(np.log2(np.maximum(nrm, 1e-300) / 0.5)), 0).astype(int)
    s = np.minimum(s, 1100)
    Y = X / (2.0 ** s)[:, None, None]
    eye = np.eye(n)
    E = eye + Y / 16
    for k in range(15, 0, -1):
        E = eye + (Y @ E) / k
    with np.errstate(over="ignore", invalid="ignore"):
        for j in range(int(s.max()) if K else 0):
            sq = (s > j)
            E[sq] = E[sq] @ E[sq]
    return E


def io_maps(method, F, dts, substeps):
    """``(Phi, Gamma)`` of ``z' = F z + u`` (``u`` held) over each period of ``dts`` by the
    method, stacked ``(K, n, n)``."""
    dts = np.atleast_1d(np.asarray(dts, dtype=float))
    n, K = F.shape[0], dts.size
    eye = np.eye(n)
    if method == "euler":
        return eye + dts[:, None, None] * F, dts[:, None, None] * eye
    if method == "zoh":
        aug = np.block([[F, eye], [np.zeros((n, 2 * n))]])
        W = _expm(dts[:, None, None] * aug)
        return W[:, :n, :n], W[:, :n, n:]
    h = dts[:, None, None] / substeps
    H = h * F
    S = h * (eye + H @ (eye / 2 + H @ (eye / 6 + H / 24)))
    R = eye + H @ (eye + H @ (eye / 2 + H @ (eye / 6 + H / 24)))
    Phi, Gam = np.broadcast_to(eye, (K, n, n)).copy(), np.zeros((K, n, n))
    for _ in range(substeps):
        Gam = R @ Gam + S
        Phi = R @ Phi
    return Phi, Gam


def observer_map(design, t, dt, method=DEFAULT_METHOD, *, substeps=1):
    """The frozen one-period observer error map at sample ``t``: ``(Phi, Gamma, E_z, E_y)``.

    ``e_{k+1} = Phi e_k + Gamma v_k`` (``v`` position noise on ``y``), velocity-estimate error
    ``w_k = E_z e_k + E_y v_k`` (:mod:`workbench.analysis.rates`). Raises without an observer."""
    check_method(method)
    lz = linearizer(design)
    if lz.nzo == 0:
        raise WorkbenchError(f"design {design.name} has no observer")
    m = lz.at(float(t))
    no = lz.nzo
    Phi, Gam = io_maps(method, m["Fz"][:no, :no], float(dt), check_substeps(substeps))
    return Phi[0], Gam[0] @ m["Fy"][:no, :], m["Ez"][:, :no], m["Ey"]


def sampled_loop_map(design, t, dt, method=DEFAULT_METHOD, *, substeps=1, delay=0):
    """The frozen one-period map of the sampled-data loop at sample ``t`` over ``(q, qd, z)``,
    then with ``delay = d`` the last ``d`` commanded torques, newest first (:mod:`workbench.analysis.rates`)."""
    check_method(method)
    lz = linearizer(design)
    return loop_phi(lz, lz.at(float(t)), float(dt), method, check_substeps(substeps), int(delay))[0]


def loop_phi(lz, m, dts, method, substeps, delay=0):
    """The sampled-data one-period maps for the periods ``dts``, stacked ``(K, ns, ns)``; with
    ``delay = d`` the state carries the last ``d`` commanded torques (:mod:`workbench.analysis.rates`)."""
    dts = np.atleast_1d(np.asarray(dts, dtype=float))
    npl, nz = lz.npl, lz.nz
    Ap, Bp = m["Ap"], m["Bp"]
    nv = Bp.shape[1]
    cache = m.setdefault("_plant_zoh", {})  # the plant's map does not depend on the method
    miss = [d for d in dict.fromkeys(dts.tolist()) if d not in cache]
    if miss:
        aug = np.block([[Ap, Bp], [np.zeros((nv, npl + nv))]])
        W = _expm(np.asarray(miss)[:, None, None] * aug)
        for d, w in zip(miss, W):
            cache[d] = w
    W = np.stack([cache[d] for d in dts.tolist()])
    Ad, Bd = W[:, :npl, :npl], W[:, :npl, npl:]
    Mt = np.hstack([m["Ty"], m["Tyd"], m["Tz"]])  # delta tau over (q, qd, z)
    K, nb = dts.size, nv * delay
    if delay:  # the plant takes the torque commanded d samples ago (the last buffer block)
        top = np.concatenate([Ad, np.zeros((K, npl, nz + nb - nv)), Bd], axis=2)
    else:
        top = np.concatenate([Ad, np.zeros((K, npl, nz))], axis=2) + Bd @ Mt
    rows = [top]
    if nz:
        Phiz, Gam = io_maps(method, m["Fz"], dts, substeps)
        U = np.hstack([m["Fy"], m["Fyd"], np.zeros((nz, nz))]) + m["Ft"] @ Mt  # the step's own torque
        bot = Gam @ U + np.concatenate([np.zeros((K, nz, npl)), Phiz], axis=2)
        rows.append(np.concatenate([bot, np.zeros((K, nz, nb))], axis=2))
    if delay:  # buffer: b_1' = tau_c,k = Mt (q, qd, z); b_j' = b_{j-1}
        shift = np.zeros((nb, npl + nz + nb))
        shift[:nv, : npl + nz] = Mt
        for j in range(1, delay):
            shift[j * nv : (j + 1) * nv, npl + nz + (j - 1) * nv : npl + nz + j * nv] = np.eye(nv)
        rows.append(np.broadcast_to(shift, (K, nb, npl + nz + nb)))
    return np.concatenate(rows, axis=1) if len(rows) > 1 else top


def loop_keep(lz, m, delay=0):
    """Loop states left after neutral controller/observer states are removed (plant states and the
    delay buffer stay)."""
    nz, npl = lz.nz, lz.npl
    buf = list(range(npl + nz, npl + nz + delay * lz.nv))
    if nz == 0:
        return list(range(npl)) + buf
    keep_z = neutral_keep(m["Fz"], rows=[m["Fy"], m["Fyd"], m["Ft"]], cols=[m["Tz"]])
    return list(range(npl)) + [npl + i for i in keep_z] + buf
