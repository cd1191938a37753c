"""Observer-gain design (pole placement, Kalman/LQE, high gain; (4.16)-(4.44)) and ``workbench design observer``.

Plant and linearisation
-----------------------
The robot ``x1 = q, x2 = qd`` (5.25)-(5.26) with ``Fext = 0``::

    x1' = x2,   x2' = f(x1, x2, tau) = M^{-1}(x1) [tau - h(x1, x2)]

(``M, h`` of ``robot.symbolic()``, the nominal model the observers of
:mod:`workbench.observers` use). :func:`linearise` takes CasADi jacobians of ``f`` about a
reference point of ``qr(t) = 0.5 [sin t, cos t]`` (2-DOF; ``0.5 sin t`` per joint otherwise,
the defaults of :mod:`workbench.closed_loop`) at ``t = t_ref`` (default 0): ``q = qr(t_ref),
qd = qrd(t_ref)``, and ``tau_ref = M(q) qrdd + h(q, qd)`` (the inverse-dynamics torque, so the
point lies on the trajectory, ``f = qrdd`` there). Then::

    A = [[0, I], [df/dx1, df/dx2]],   B = [[0], [M^{-1}]],   Bd = [[0], [I]]

``Bd`` is where the model-mismatch disturbance ``delta`` of (4.35)-(4.36) enters. The output is
``y = C x`` with ``C = [I 0]`` (``output="position"``, the measured signal of the chapter-5
observers and of (4.31)), ``C = I`` (``"full"``: the printed (5.28)-(5.29) also use ``x2``), or
``C = [0 I]`` (``"velocity"``, offered to exhibit undetectable pairs). ``model="chain"`` drops the
robot's linear terms, ``A = [[0, I], [0, 0]]``: the error model (4.34)-(4.35) of section 4.6 where
the whole nonlinearity is the disturbance ``delta``.

Designs (observer error ``e = x - xhat``, ``e' = (A - L C) e + Bd delta``, (4.16), (4.25))
------------------------------------------------------------------------------------------
* ``place``: ``L`` with ``eig(A - L C)`` the requested poles (4.19)-(4.21), python-control
  ``place`` (``acker`` when the output is scalar, and per joint on the chain model when two
  poles are given);
* ``lqe``: the Kalman gain ``L = P C^T R^{-1}`` (4.17), ``P`` the stabilising solution of the
  algebraic Riccati equation (4.18) with ``P' = 0`` (python-control ``lqe``, noise input
  ``G = I``); needs ``R > 0``, ``Q >= 0``, ``(A, C)`` detectable and ``(A, Q^{1/2})``
  stabilisable, all checked first with the PBH test;
* ``hgo``: ``h1 = alpha1/eps, h2 = alpha2/eps^2`` (4.41), ``L = [[h1 I], [h2 I]]``, position
  output; ``s^2 + alpha1 s + alpha2`` must be Hurwitz (Routh: ``alpha1, alpha2 > 0``), ``eps > 0``.

Every design reports the poles of ``A - L C`` with a Hurwitz verdict, the solution ``P`` of
``(A - LC)^T P + P (A - LC) = -I`` (python-control ``lyap``) with its condition number, the
transfer function ``G(s) = (sI - A + LC)^{-1} Bd`` from ``delta`` to ``e`` ((4.40) on the chain
model) and its H-infinity norm. The norm is computed by a **frequency sweep** (log grid over
three decades either side of the pole magnitudes, plus ``w = 0`` and the pole frequencies, then a
bounded scalar refinement of the maximum) -- python-control's ``hinfnorm``/``linfnorm`` need
slycot, which is not installed -- and confirmed by the Hamiltonian test (Boyd-Balakrishnan):
``H(gamma)`` has imaginary eigenvalues for ``gamma`` just below the norm and none just above.

Gains layout
------------
``L`` is returned as the full ``2n x ny`` matrix. When its ``n x n`` blocks are scalars times
the identity, the design also maps to a gains vector of :data:`workbench.observers.OBSERVER_LAYOUTS`:
``hgo`` -> ``observer_hgo`` with ``p = [alpha1, alpha2, eps, u_max]``; position output ->
``observer_chgo`` with ``p = [L1, 0, L3, 0]``; full output -> ``observer_chgo`` with
``p = [L1, L2, L3, L4]``. The mapping is checked against the observer Function itself: the
CasADi jacobian of ``observer_*`` with respect to ``(x1hat, x2hat)`` at the reference point must
equal ``A - L C`` of the linearised model. Pole placement and LQE on the linearised robot give
full matrices in general, which the observers' scalar-gain layout cannot hold (``observer`` is
``None`` then and ``layout_note`` says why).

Separation (4.26)-(4.28) and peaking (4.42)-(4.44): :func:`separation_check`,
:func:`peaking_sweep`. :func:`analyse_gains` gives the same evidence for given gains of the
chapter-5 observers (e.g. CHGO gains (5.28)-(5.29), or the TVHGO gains (5.40) frozen at a time).
The H-infinity-versus-eps table is computed for ``hgo`` only (``eps`` is its parameter).

References
----------
The equation numbers (4.16)-(4.44), (5.25)-(5.29) and (5.40) are those of M. A. R. Khan,
*Observer based robust adaptive tracking for uncertain robot manipulators with external
force disturbance rejection*, MSc thesis, KFUPM, 2015, chapters 4 and 5.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import click
import numpy as np

from ..errors import WorkbenchError, atomic_output_dir

__all__ = [
    "Linearisation",
    "ObserverDesign",
    "reference_point",
    "linearise",
    "design_observer",
    "analyse_gains",
    "place_design",
    "lqe_design",
    "hgo_design",
    "routh_hurwitz",
    "pbh_modes",
    "hinf_norm",
    "error_transfer",
    "hinf_versus_eps",
    "separation_check",
    "peaking_sweep",
    "fit_exponent",
    "plot_design",
    "plot_peaking",
    "design_group",
    "design_command",
    "observer_command",
]

METHODS = ("place", "lqe", "hgo")
OUTPUTS = ("position", "full", "velocity")
MODELS = ("linearised", "chain")
_REL = 1e-9  # relative rank tolerance of the PBH tests


# ---------------------------------------------------------------------------
# linearisation
@dataclass
class Linearisation:
    """The plant linearised about a reference point (module docstring).

    Attributes
    ----------
    A, B, C, Bd : numpy.ndarray
        ``(2n x 2n), (2n x n), (ny x 2n), (2n x n)``.
    A_lin : numpy.ndarray
        The robot's linearisation (equal to ``A`` unless ``model == "chain"``).
    q, qd, qdd, tau : numpy.ndarray
        The reference point and its inverse-dynamics torque.
    """

    robot: str
    n: int
    t_ref: float
    model: str
    output: str
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Bd: np.ndarray
    A_lin: np.ndarray

    def to_dict(self):
        return {
            "robot": self.robot,
            "t_ref": self.t_ref,
            "model": self.model,
            "output": self.output,
            "reference": "qr(t) = 0.5 [sin t, cos t]" if self.n == 2 else "qr(t) = 0.5 sin t (every joint)",
            "q": _lst(self.q),
            "qd": _lst(self.qd),
            "qdd": _lst(self.qdd),
            "tau": _lst(self.tau),
            "A": _mat(self.A),
            "B": _mat(self.B),
            "C": _mat(self.C),
            "Bd": _mat(self.Bd),
        }


def reference_point(n, t_ref):
    """``qr, qrd, qrdd`` at ``t_ref`` of the workbench reference ``0.5 sin(t + phase)``.

    ``phase = [0, pi/2]`` for two joints (``qr = 0.5 [sin t, cos t]``), zeros else,
    as the defaults of :mod:`workbench.closed_loop`.
    """
    ph = np.array([0.0, np.pi / 2]) if n == 2 else np.zeros(n)
    arg = float(t_ref) + ph
    return 0.5 * np.sin(arg), 0.5 * np.cos(arg), -0.5 * np.sin(arg)


def _plant_functions(robot):
    sym = robot.symbolic()
    n = robot.nv
    q, qd, tau = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("tau", n)
    f = ca.solve(sym.M(q), tau - sym.h(q, qd))  # (5.26) with Fext = 0
    jac = ca.Function(
        "plant_linearisation",
        [q, qd, tau],
        [f, ca.jacobian(f, q), ca.jacobian(f, qd), ca.jacobian(f, tau)],
        ["q", "qd", "tau"],
        ["f", "df_dq", "df_dqd", "df_dtau"],
    )
    return sym, jac


def linearise(robot, t_ref=0.0, output="position", model="linearised"):
    """Linearise ``x1' = x2, x2' = M^{-1}(tau - h)`` about the reference point at ``t_ref``.

    Parameters
    ----------
    robot : workbench.Robot
    t_ref : float
        Time of the reference point on ``qr(t)`` (:func:`reference_point`).
    output : {"position", "full", "velocity"}
        ``y = x1``, ``y = (x1, x2)`` or ``y = x2``.
    model : {"linearised", "chain"}
        The robot's jacobians, or the chain of integrators of (4.34)-(4.35).

    Returns
    -------
    Linearisation
    """
    if output not in OUTPUTS:
        raise WorkbenchError(f"unknown output {output!r}; known: {', '.join(OUTPUTS)}")
    if model not in MODELS:
        raise WorkbenchError(f"unknown model {model!r}; known: {', '.join(MODELS)}")
    if not math.isfinite(float(t_ref)):
        raise WorkbenchError(f"t_ref must be a finite number, got {t_ref!r}")
    n = robot.nv
    if robot.nq != n:
        raise WorkbenchError(f"the observer design needs nq == nv, robot '{robot.name}' has nq={robot.nq}, nv={n}")
    sym, jac = _plant_functions(robot)
    q, qd, qdd = reference_point(n, t_ref)
    M = np.array(sym.M(q))
    tau = M @ qdd + np.array(sym.h(q, qd)).ravel()  # inverse dynamics (5.1), Fext = 0
    f, fq, fqd, ftau = (np.array(v) for v in jac(q, qd, tau))
    if not np.allclose(f.ravel(), qdd, atol=1e-9 * (1 + np.abs(qdd).max())):
        raise WorkbenchError("internal: the reference point is not on the trajectory (f != qrdd)")
    Z, I = np.zeros((n, n)), np.eye(n)
    A_lin = np.block([[Z, I], [fq, fqd]])
    A = np.block([[Z, I], [Z, Z]]) if model == "chain" else A_lin
    B = np.vstack([Z, ftau])
    Bd = np.vstack([Z, I])
    C = {"position": np.hstack([I, Z]), "full": np.eye(2 * n), "velocity": np.hstack([Z, I])}[output]
    return Linearisation(robot.name, n, float(t_ref), model, output, q, qd, qdd, tau, A, B, C, Bd, A_lin)


# ---------------------------------------------------------------------------
# small linear-algebra verdicts
def routh_hurwitz(coeffs):
    """Hurwitz test of the monic polynomial with coefficients ``[1, c1, ..., ck]`` by the Routh array.

    Returns
    -------
    dict
        ``hurwitz`` (bool), ``first_column`` (Routh), ``roots``, ``max_real_part``.
    """
    c = np.asarray([1.0] + [float(v) for v in coeffs])
    k = len(c) - 1
    rows = [c[0::2].copy(), c[1::2].copy()]
    width = len(rows[0])
    rows = [np.pad(r, (0, width - len(r))) for r in rows]
    ok = True
    for _ in range(k - 1):
        a, b = rows[-2], rows[-1]
        if b[0] == 0:
            ok = False
            break
        new = np.zeros(width)
        for j in range(width - 1):
            new[j] = (b[0] * a[j + 1] - a[0] * b[j + 1]) / b[0]
        rows.append(new)
    first = [float(r[0]) for r in rows[: k + 1]]
    ok = ok and len(first) == k + 1 and all(v > 0 for v in first)
    roots = np.roots(c)
    return {"hurwitz": bool(ok), "first_column": first, "roots": _cplx(roots),
            "max_real_part": float(np.max(roots.real)) if k else None}


def pbh_modes(A, M, *, dual=False):
    """PBH test: the eigenvalues of ``A`` that ``M`` does not see.

    ``dual=False``: unobservable modes of ``(A, M)`` (rank ``[lambda I - A; M] < n``);
    ``dual=True``: uncontrollable modes of ``(A, M)`` (rank ``[lambda I - A, M] < n``).

    Returns
    -------
    list of dict
        ``{"eigenvalue", "rank", "sigma_min_rel"}`` per mode that fails.
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    bad = []
    lam = np.linalg.eigvals(A)
    scale = max(1.0, np.linalg.norm(A, 2), np.linalg.norm(M, 2))
    seen = []
    for l in lam:
        if any(abs(l - s) < 1e-9 * scale for s in seen):
            continue
        seen.append(l)
        P = np.hstack([l * np.eye(n) - A, M]) if dual else np.vstack([l * np.eye(n) - A, M])
        s = np.linalg.svd(P, compute_uv=False)
        rank = int(np.sum(s > _REL * scale))
        if rank < n:
            bad.append({"eigenvalue": _c(l), "rank": rank, "sigma_min_rel": float(s[min(n, len(s)) - 1] / scale)})
    return bad


def _psd_sqrt(Q):
    w, V = np.linalg.eigh(Q)
    return V @ np.diag(np.sqrt(np.clip(w, 0, None))) @ V.T


def _match_residual(a, b):
    """Max distance of the optimal one-to-one matching of two eigenvalue lists."""
    from scipy.optimize import linear_sum_assignment

    a, b = np.asarray(a), np.asarray(b)
    if a.size != b.size:
        return float("inf")
    D = np.abs(a[:, None] - b[None, :])
    r, c = linear_sum_assignment(D)
    return float(D[r, c].max()) if a.size else 0.0


# ---------------------------------------------------------------------------
# H-infinity norm
def _sigma(A, B, C, w):
    n = A.shape[0]
    G = C @ np.linalg.solve(1j * w * np.eye(n) - A, B)
    return float(np.linalg.svd(G, compute_uv=False)[0])


#: The peak frequency of ``||G||_inf`` is determined only to the band of frequencies where
#: ``sigma_max(G(jw))`` is within this relative distance of the maximum (the check's tolerance,
#: :data:`workbench.report.CHECK_RTOL`: values closer than that are the same result).
PEAK_RTOL = 1e-6
#: A band reaching ``w = 0`` or wider than this factor is a flat response: no peak frequency.
FLAT_RATIO = 2.0
#: ``omega_peak`` of a peaked response: the centre of the (narrower) band within this of the maximum.
PEAK_CENTRE_RTOL = 1e-9


#: Significant digits of the H-infinity band edges (crossings of a nearly flat curve).
BAND_DIGITS = 4


def clustered_eigenvalues(ev, A):
    """Eigenvalues with every cluster closer than ``sqrt(eps) max(1, ||A||_2)`` replaced by its mean.

    A multiple (defective) eigenvalue comes out of ``eigvals`` split by round-off into a cluster of
    radius about ``(eps ||A||)^(1/m)``, which moves with the BLAS kernel; the cluster's mean is as
    accurate as a simple eigenvalue. Order and count are kept (a double pole is listed twice).
    """
    ev = np.asarray(ev, dtype=complex).ravel()
    tol = np.sqrt(np.finfo(float).eps) * max(1.0, float(np.linalg.norm(np.asarray(A, dtype=float), 2)))
    label = list(range(ev.size))
    for i in range(ev.size):  # single linkage
        for j in range(i):
            if abs(ev[i] - ev[j]) < tol and label[i] != label[j]:
                old, new = label[i], label[j]
                label = [new if x == old else x for x in label]
    out = ev.copy()
    for g in set(label):
        idx = [k for k, x in enumerate(label) if x == g]
        if len(idx) > 1:
            out[idx] = ev[idx].mean()
    return out


def hinf_norm(A, B, C, *, n_grid=600):
    """H-infinity norm of ``C (sI - A)^{-1} B`` (``A`` Hurwitz) by a frequency sweep.

    Log grid of ``n_grid`` points over ``[min|p|/1e3, max|p| 1e3]`` plus ``w = 0`` and the pole
    frequencies ``|Im p|``, ``|p|``; the maximum is refined by a bounded scalar search in
    ``log10 w`` between its grid neighbours. Confirmed by the Hamiltonian test.

    Where the maximum lies is only known to the band ``omega_band = [w_lo, w_hi]`` in which
    ``sigma_max >= value (1 - PEAK_RTOL)`` (its edges are crossings of a sloped curve, found by
    root bracketing, so they are reproducible; the argmax of a flat curve is round-off). A band
    that reaches ``w = 0`` or spans more than :data:`FLAT_RATIO` (or holds two separate peaks)
    is ``flat``: ``omega_peak`` is then ``None``. Otherwise ``omega_peak`` is the centre
    ``sqrt(a b)`` of the narrower band ``[a, b]`` within :data:`PEAK_CENTRE_RTOL` of the maximum
    (again crossings found by bracketing; the bias of the centre is of the order of that band's
    relative width squared).

    Returns
    -------
    dict
        ``value``, ``omega_peak``, ``omega_band``, ``flat``, ``method``, ``hamiltonian_check``
        (``below`` has imaginary eigenvalues, ``above`` has none, ``confirmed``).
    """
    from scipy.optimize import brentq, minimize_scalar

    A, B, C = (np.asarray(M, dtype=float) for M in (A, B, C))
    p = np.linalg.eigvals(A)
    if np.max(p.real) >= 0:
        return {"value": float("inf"), "omega_peak": None, "omega_band": None, "flat": None,
                "method": "not Hurwitz: norm is infinite", "hamiltonian_check": None}
    mags = np.abs(p)
    lo, hi = max(mags.min(), 1e-12) / 1e3, mags.max() * 1e3
    grid = np.unique(np.concatenate([np.logspace(np.log10(lo), np.log10(hi), n_grid), np.abs(p.imag), mags]))
    grid = grid[grid > 0]
    vals = np.array([_sigma(A, B, C, w) for w in grid])
    s0 = _sigma(A, B, C, 0.0)
    k = int(np.argmax(vals))
    best, wbest = (vals[k], grid[k]) if vals[k] >= s0 else (s0, 0.0)
    if wbest > 0:
        a = np.log10(grid[max(k - 1, 0)])
        b = np.log10(grid[min(k + 1, len(grid) - 1)])
        if b > a:
            r = minimize_scalar(lambda u: -_sigma(A, B, C, 10.0**u), bounds=(a, b), method="bounded",
                                options={"xatol": 1e-10})
            if -r.fun > best:
                best, wbest = float(-r.fun), float(10.0**r.x)
    band, one_run = _peak_band(A, B, C, grid, vals, s0, best, brentq)
    flat = bool(not one_run or band[0] == 0.0 or band[1] > FLAT_RATIO * band[0])
    check = _hamiltonian_check(A, B, C, best)
    peak = None
    if not flat:
        thr = best * (1.0 - PEAK_CENTRE_RTOL)
        g = lambda u: _sigma(A, B, C, 10.0**u) - thr  # noqa: E731
        um = np.log10(min(max(wbest, band[0]), band[1]))
        ends = [brentq(g, *sorted((um, np.log10(e))), xtol=1e-14) if g(np.log10(e)) < 0 < g(um) else um for e in band]
        peak = float(10.0 ** (0.5 * (ends[0] + ends[1])))
    # the edges are crossings of a nearly flat curve: reported to BAND_DIGITS (round-off moves them
    # in the 8th digit between BLAS kernels)
    band_out = None if band is None else [float(f"{e:.{BAND_DIGITS}g}") for e in band]
    return {"value": float(best), "omega_peak": peak,
            "omega_band": band_out, "flat": flat,
            "method": "frequency sweep (log grid + bounded refinement) with a Hamiltonian check",
            "hamiltonian_check": check}


def _peak_band(A, B, C, grid, vals, s0, best, brentq):
    """``([w_lo, w_hi], one_run)``: the outermost frequencies with ``sigma_max >= best (1 - PEAK_RTOL)``,
    and whether the grid points above that level are one run (else two peaks tie: no peak).

    Grid points above that level bound the band; each edge is then refined by ``brentq``
    between the outermost grid point above and its neighbour below (in ``log10 w``; between
    ``0`` and the first grid point in ``w``). ``w_lo = 0`` where ``sigma_max(0)`` is above.
    """
    thr = best * (1.0 - PEAK_RTOL)
    above = np.nonzero(vals >= thr)[0]
    g = lambda w: _sigma(A, B, C, w) - thr  # noqa: E731
    i, j = (int(above[0]), int(above[-1])) if above.size else (None, None)
    if s0 >= thr:
        w_lo = 0.0
    elif i is None:  # only the refined maximum is above: a band narrower than the grid
        return [float(x) for x in _narrow_band(g, grid, vals, brentq)], True
    elif i == 0:
        w_lo = brentq(g, 0.0, grid[0], xtol=1e-14 * grid[0], rtol=1e-13)
    else:
        w_lo = 10.0 ** brentq(lambda u: g(10.0**u), np.log10(grid[i - 1]), np.log10(grid[i]), xtol=1e-13)
    if j is None:  # w = 0 is the only point above
        w_hi = brentq(g, 0.0, grid[0], xtol=1e-14 * grid[0], rtol=1e-13) if g(grid[0]) < 0 else float(grid[0])
    elif j == len(grid) - 1:
        w_hi = float(grid[j])
    else:
        w_hi = 10.0 ** brentq(lambda u: g(10.0**u), np.log10(grid[j]), np.log10(grid[j + 1]), xtol=1e-13)
    one_run = above.size == 0 or (bool(np.all(np.diff(above) == 1)) and (s0 < thr or above[0] == 0))
    return [float(w_lo), float(w_hi)], one_run


def _narrow_band(g, grid, vals, brentq):
    """Edges of a peak that falls between two grid points (no grid point within PEAK_RTOL)."""
    from scipy.optimize import minimize_scalar

    k = int(np.argmax(vals))
    a, b = np.log10(grid[max(k - 1, 0)]), np.log10(grid[min(k + 1, len(grid) - 1)])
    r = minimize_scalar(lambda u: -g(10.0**u), bounds=(a, b), method="bounded", options={"xatol": 1e-12})
    um = float(r.x)
    lo = brentq(lambda u: g(10.0**u), a, um, xtol=1e-13) if g(10.0**a) < 0 < g(10.0**um) else um
    hi = brentq(lambda u: g(10.0**u), um, b, xtol=1e-13) if g(10.0**b) < 0 < g(10.0**um) else um
    return 10.0**lo, 10.0**hi


def _hamiltonian_check(A, B, C, gamma, rel=1e-3):
    """Imaginary-axis eigenvalues of H(g) = [[A, B B^T/g^2], [-C^T C, -A^T]] at g = gamma (1 -+ rel)."""

    def imag_eigs(g):
        H = np.block([[A, B @ B.T / g**2], [-C.T @ C, -A.T]])
        lam = np.linalg.eigvals(H)
        tol = 1e-7 * max(1.0, np.abs(lam).max())
        return int(np.sum(np.abs(lam.real) < tol))

    if gamma <= 0:
        return None
    below, above = imag_eigs(gamma * (1 - rel)), imag_eigs(gamma * (1 + rel))
    return {"gamma_below": gamma * (1 - rel), "imaginary_eigs_below": below,
            "gamma_above": gamma * (1 + rel), "imaginary_eigs_above": above,
            "confirmed": bool(below > 0 and above == 0)}


def error_transfer(A, L, C, Bd):
    """``G(s) = (sI - A + L C)^{-1} Bd``: model mismatch ``delta`` -> estimation error (4.40).

    Returns
    -------
    control.StateSpace
    """
    import control

    Acl = A - L @ C
    return control.ss(Acl, Bd, np.eye(A.shape[0]), np.zeros((A.shape[0], Bd.shape[1])))


def _h0_printed(h1, h2, s):
    """(4.40) as printed: ``H0(s) = [1, s + h1]^T / (s^2 + h1 s + h2)``."""
    return np.array([1.0, s + h1]) / (s**2 + h1 * s + h2)


# ---------------------------------------------------------------------------
@dataclass
class ObserverDesign:
    """An observer design and its evidence (module docstring).

    Attributes
    ----------
    L : numpy.ndarray
        Full gain matrix, ``2n x ny``.
    observer : str or None
        ``"hgo"`` / ``"chgo"`` when ``L`` fits :data:`workbench.observers.OBSERVER_LAYOUTS`.
    p : list of float or None
        The gains vector for that observer.
    report : dict
        Poles, Hurwitz verdict, Lyapunov solution, H-infinity norm, layout check, ...
    """

    method: str
    lin: Linearisation
    L: np.ndarray
    observer: object = None
    p: object = None
    layout_note: str = ""
    settings: dict = field(default_factory=dict)
    report: dict = field(default_factory=dict)

    @property
    def A_obs(self):
        """``A - L C``, the error dynamics (4.16)."""
        return self.lin.A - self.L @ self.lin.C

    def to_dict(self):
        return {
            "method": self.method,
            "settings": self.settings,
            "linearisation": self.lin.to_dict(),
            "L": _mat(self.L),
            "observer": self.observer,
            "p": self.p,
            "layout_note": self.layout_note,
            **self.report,
        }


def _block_scalar(L, n, ny):
    """``[[c11 I, c12 I], [c21 I, c22 I]]`` coefficients of ``L`` if it has that form, else None."""
    nb = ny // n
    coef = np.zeros((2, nb))
    scale = max(1.0, np.abs(L).max())
    for i in range(2):
        for j in range(nb):
            blk = L[i * n : (i + 1) * n, j * n : (j + 1) * n]
            c = float(np.trace(blk) / n)
            if np.abs(blk - c * np.eye(n)).max() > 1e-9 * scale:
                return None
            coef[i, j] = c
    return coef


def _map_layout(design):
    """Set ``observer``/``p``/``layout_note`` from ``L`` (module docstring, "Gains layout")."""
    lin, L = design.lin, design.L
    n = lin.n
    if design.method == "hgo":
        return
    if lin.output == "velocity":
        design.layout_note = "velocity-only output: the chapter-5 observers all measure the position; no layout"
        return
    coef = _block_scalar(L, n, lin.C.shape[0])
    if coef is None and lin.output == "position":
        design.observer, design.p = "luenberger", [float(v) for v in np.asarray(L).ravel(order="F")]
        design.layout_note = (
            "L is a full matrix (its n x n blocks are not scalars times I): observer_luenberger, "
            "the workbench's matrix-gain position observer, p = vec(L) column-major"
        )
        return
    if coef is None:
        design.layout_note = (
            "L is a full matrix (its n x n blocks are not scalars times I); observer_chgo "
            "(scalar gains L1..L4) cannot hold it and the matrix-gain observer_luenberger measures "
            "the position only: use L"
        )
        return
    if lin.output == "position":
        design.observer, design.p = "chgo", [coef[0, 0], 0.0, coef[1, 0], 0.0]
        design.layout_note = "observer_chgo with L2 = L4 = 0 (position-only correction)"
    else:
        design.observer, design.p = "chgo", [coef[0, 0], coef[0, 1], coef[1, 0], coef[1, 1]]
        design.layout_note = "observer_chgo (5.28)-(5.29), L = [[L1 I, L2 I], [L3 I, L4 I]]"
    design.p = [float(v) for v in design.p]


def _layout_check(robot, design):
    """Jacobian of the observer Function wrt (x1hat, x2hat) vs ``A_lin - L C_used`` at the point."""
    lin = design.lin
    n = lin.n
    if design.observer is None:
        return None
    x1, x2, tau = lin.q, lin.qd, lin.tau
    xh1, xh2 = ca.SX.sym("xh1", n), ca.SX.sym("xh2", n)
    if design.observer in ("hgo", "luenberger"):
        from ..closed_loop import build_closed_loop
        from ..components import controllers, observers as obs_lib

        comp = obs_lib.high_gain() if design.observer == "hgo" else obs_lib.luenberger()
        ofn = build_closed_loop(robot, controllers.pd_gravity(), observer=comp).observer_fn
        po = design.p[:3] if design.observer == "hgo" else design.p
        out = ofn(0.0, x1, tau, ca.vertcat(xh1, xh2), po)[0]
        out = [out[:n], out[n:]]
        fname = f"observer ({comp.name})"
        Lused, Cused = design.L, np.hstack([np.eye(n), np.zeros((n, n))])
        if design.observer == "luenberger":
            Lused = np.asarray(design.p).reshape(2 * n, n, order="F")
    else:
        out = _scalar_gain_observer(robot, xh1, xh2, x1, x2, tau, design.p)
        fname = "scalar-gain observer measuring q and qd (L = [[L1 I, L2 I], [L3 I, L4 I]])"
        c = design.p
        I = np.eye(n)
        Lused, Cused = np.block([[c[0] * I, c[1] * I], [c[2] * I, c[3] * I]]), np.eye(2 * n)
    J = ca.Function("J", [xh1, xh2], [ca.jacobian(ca.vertcat(*out), ca.vertcat(xh1, xh2))])
    Jn = np.array(J(x1, x2))
    ref = lin.A_lin - Lused @ Cused
    ref_design = lin.A_lin - design.L @ lin.C
    scale = max(1.0, np.abs(ref).max())
    return {
        "function": fname,
        "residual_rel": float(np.abs(Jn - ref).max() / scale),
        "same_error_dynamics_as_design": bool(np.abs(ref - ref_design).max() <= 1e-12 * scale),
        "passed": bool(np.abs(Jn - ref).max() <= 1e-9 * scale and np.abs(ref - ref_design).max() <= 1e-12 * scale),
        "note": "d(observer rhs)/d(x1hat, x2hat) at the reference point equals A_lin - L C",
    }


def _analyse(robot, design):
    """Poles, Hurwitz verdict, Lyapunov solution, H-infinity norm (module docstring)."""
    import control

    lin = design.lin
    Aobs = design.A_obs
    poles = np.linalg.eigvals(Aobs)
    rep = {}
    rep["poles"] = _cplx(_sorted(clustered_eigenvalues(poles, Aobs)))
    mr = float(np.max(poles.real))
    acc = float((design.report.get("design") or {}).get("pole_accuracy") or 0.0)
    rep["hurwitz"] = {"verdict": bool(mr + acc < 0), "max_real_part": mr,
                      "evidence": "eigenvalues of A - L C (numpy.linalg.eigvals)"
                      + (f"; max Re + pole accuracy {acc:.2g} < 0 required" if acc else "")}
    n2 = Aobs.shape[0]
    if mr < 0:
        P = np.asarray(control.lyap(Aobs.T, np.eye(n2)))
        res = Aobs.T @ P + P @ Aobs + np.eye(n2)
        w = np.linalg.eigvalsh((P + P.T) / 2)
        rep["lyapunov"] = {
            "equation": "(A - LC)^T P + P (A - LC) = -I (control.lyap)",
            "P": _mat(P),
            "eigenvalues": _lst(w),
            "positive_definite": bool(w.min() > 0),
            "condition_number": float(np.linalg.cond(P)),
            "residual": float(np.abs(res).max()),
        }
        h = hinf_norm(Aobs, lin.Bd, np.eye(n2))
    else:
        rep["lyapunov"] = {"equation": "(A - LC)^T P + P (A - LC) = -I", "P": None,
                           "note": "A - L C is not Hurwitz: no positive definite solution"}
        h = {"value": float("inf"), "method": "not Hurwitz: norm is infinite"}
    rep["hinf"] = {"transfer": "delta -> e = x - xhat, G(s) = (sI - A + LC)^{-1} Bd (4.40)", **h}
    rep["layout_check"] = _layout_check(robot, design)
    return rep


# ---------------------------------------------------------------------------
def _sym_check(name, M, size):
    M = np.asarray(M, dtype=float)
    if M.shape != (size, size):
        raise WorkbenchError(f"{name} must be {size} x {size}, got {M.shape}")
    if not np.all(np.isfinite(M)):
        raise WorkbenchError(f"{name} must be finite")
    if np.abs(M - M.T).max() > 1e-12 * max(1.0, np.abs(M).max()):
        raise WorkbenchError(f"{name} must be symmetric")
    return (M + M.T) / 2


def _as_matrix(name, value, size):
    """Scalar -> value I, vector -> diag, matrix -> itself."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise WorkbenchError(f"{name} must be a number, a list (diagonal) or a matrix, got {value!r}") from None
    if a.ndim == 0:
        return float(a) * np.eye(size)
    if a.ndim == 1:
        if a.size != size:
            raise WorkbenchError(f"{name} diagonal must have {size} entries, got {a.size}")
        return np.diag(a)
    return _sym_check(name, a, size)


def _parse_poles(poles):
    try:
        vals = np.array([complex(p) for p in poles])
    except (TypeError, ValueError) as exc:
        raise WorkbenchError(f"poles must be numbers (complex as -1+2j): {exc}") from None
    if not np.all(np.isfinite(vals)):
        raise WorkbenchError("poles must be finite")
    return vals


def place_design(lin, poles):
    """Pole placement (4.19)-(4.21): ``L`` with ``eig(A - L C) = poles``.

    ``poles`` has ``2n`` entries, or 2 on the chain model with position output (then placed per
    joint with ``control.acker`` on ``[[0, 1], [0, 0]], [1, 0]`` and repeated, ``L = l (x) I``).
    Otherwise ``control.place`` on the dual pair ``(A^T, C^T)`` (``acker`` for a scalar output).

    Raises :class:`WorkbenchError` if a pole is not in the open left half-plane, complex poles
    are not in conjugate pairs, a mode is unobservable, or the placement fails / misses.
    """
    import control

    n2 = lin.A.shape[0]
    n = lin.n
    p = _parse_poles(poles)
    convergence = {"converged": True}
    per_joint = lin.model == "chain" and lin.output == "position" and p.size == 2 and n2 != 2
    if p.size != n2 and not per_joint:
        raise WorkbenchError(f"give {n2} poles for a {n}-joint robot (2 per joint on the chain model), got {p.size}")
    if np.max(p.real) >= 0:
        raise WorkbenchError(f"observer poles must have negative real parts (Hurwitz), got {_fmt_c(p)}")
    if not _conjugate_closed(p):
        raise WorkbenchError(f"poles cannot be placed: complex poles must come in conjugate pairs, got {_fmt_c(p)}")
    unobs = pbh_modes(lin.A, lin.C)
    if unobs:
        lam = ", ".join(_fmt1(complex(*m["eigenvalue"])) for m in unobs)
        raise WorkbenchError(
            f"poles cannot be placed: (A, C) is not observable, mode(s) {lam} unobservable "
            f"(PBH rank {unobs[0]['rank']} < {n2}) on the {lin.model} model with {lin.output} output"
        )
    if not per_joint and lin.C.shape[0] > 1:
        rank = int(np.linalg.matrix_rank(lin.C))
        for z in p:
            mult = int(np.sum(np.abs(p - z) <= 1e-9 * max(1.0, abs(z))))
            if mult > rank:
                raise WorkbenchError(
                    f"poles cannot be placed: {_fmt1(z)} is repeated {mult} times, more than rank(C) = {rank} "
                    "(control.place / scipy place_poles); give distinct poles, or 2 per joint with --model chain"
                )
    if per_joint:
        l = np.asarray(control.acker(np.array([[0.0, 1.0], [0.0, 0.0]]).T, np.array([[1.0], [0.0]]), p)).reshape(2, 1)
        L = np.kron(l, np.eye(n))
        target = np.repeat(p, n)
        how = "control.acker per joint on the chain (4.34)-(4.35), L = l (x) I"
    else:
        try:
            if lin.C.shape[0] == 1:
                L = np.asarray(control.acker(lin.A.T, lin.C.T, p)).reshape(-1, 1)
                how = "control.acker on (A^T, C^T)"
            else:
                import warnings

                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    L = np.asarray(control.place(lin.A.T, lin.C.T, p)).T
                how = "control.place on (A^T, C^T) (scipy place_poles, YT)"
                notes = [str(w.message).replace("\n", " ") for w in caught if "onvergence" in str(w.message)]
                if notes:
                    convergence = {"converged": False, "warning": notes[0]}
        except Exception as exc:  # noqa: BLE001 (python-control / scipy raise several kinds)
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise WorkbenchError(f"poles {_fmt_c(p)} cannot be placed: {msg}") from None
        target = p
    got = np.linalg.eigvals(lin.A - L @ lin.C)
    res = _match_residual(got, target)
    scale = max(1.0, np.abs(target).max())
    if not np.all(np.isfinite(L)) or res > 1e-6 * scale:
        raise WorkbenchError(f"poles {_fmt_c(p)} cannot be placed: achieved {_fmt_c(got)} (residual {res:.3g})")
    w, V = np.linalg.eig(lin.A - L @ lin.C)
    kappa = float(np.linalg.cond(V))
    # Bauer-Fike: round-off of size eps ||A - LC|| moves each pole by at most kappa(V) times that
    accuracy = float(kappa * np.finfo(float).eps * max(np.linalg.norm(lin.A - L @ lin.C, 2), 1.0))
    ok = convergence["converged"] and res <= max(1e-9 * scale, 10 * accuracy)
    verdict = "holds" if ok else "inconclusive"
    why = ("poles placed to the requested values within the round-off bound" if ok else
           (f"python-control did not converge ({convergence.get('warning', '')})" if not convergence["converged"] else
            "placement residual above the round-off bound")
           + f"; eigenvector condition number {kappa:.3g}: computed poles are accurate to +-{accuracy:.2g} only")
    return L, {"how": how, "requested": _cplx(_sorted(target)), "placement_residual": res,
               "placement_residual_rel": res / scale, "eigenvector_condition": kappa, "pole_accuracy": accuracy,
               "verdict": verdict, "evidence": why, **convergence}


def lqe_design(lin, Q, R):
    """Kalman/LQE gain (4.17)-(4.18): ``L = P C^T R^{-1}``, ``A P + P A^T - P C^T R^{-1} C P + Q = 0``.

    ``control.lqe(A, I, C, Q, R)``. Checks first: ``R`` symmetric positive definite, ``Q``
    symmetric positive semi-definite, ``(A, C)`` detectable and ``(A, Q^{1/2})`` stabilisable
    (PBH tests on the modes with ``Re >= 0``).
    """
    import control

    n2, ny = lin.A.shape[0], lin.C.shape[0]
    Q = _as_matrix("Q", Q, n2)
    R = _as_matrix("R", R, ny)
    wq, wr = np.linalg.eigvalsh(Q), np.linalg.eigvalsh(R)
    if wr.min() <= 0:
        raise WorkbenchError(f"R must be positive definite, its eigenvalues are {_fmt_r(wr)}")
    if wq.min() < -1e-12 * max(1.0, np.abs(wq).max()):
        raise WorkbenchError(f"Q must be positive semi-definite, its eigenvalues are {_fmt_r(wq)}")
    tol = 1e-9 * max(1.0, np.linalg.norm(lin.A, 2))
    undet = [m for m in pbh_modes(lin.A, lin.C) if m["eigenvalue"][0] >= -tol]
    if undet:
        lam = ", ".join(_fmt1(complex(*m["eigenvalue"])) for m in undet)
        raise WorkbenchError(
            f"(A, C) is not detectable: mode(s) {lam} with Re >= 0 are unobservable (PBH rank "
            f"{undet[0]['rank']} < {n2}) on the {lin.model} model with {lin.output} output"
        )
    Qh = _psd_sqrt(Q)
    unstab = [m for m in pbh_modes(lin.A, Qh, dual=True) if m["eigenvalue"][0] >= -tol]
    if unstab:
        lam = ", ".join(_fmt1(complex(*m["eigenvalue"])) for m in unstab)
        raise WorkbenchError(
            f"(A, Q^1/2) is not stabilisable: mode(s) {lam} with Re >= 0 get no process noise "
            f"(PBH rank {unstab[0]['rank']} < {n2}): no stabilising Riccati solution"
        )
    try:
        L, P, E = control.lqe(lin.A, np.eye(n2), lin.C, Q, R)
    except Exception as exc:  # noqa: BLE001
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise WorkbenchError(f"lqe failed: {msg}") from None
    L, P = np.asarray(L), np.asarray(P)
    ric = lin.A @ P + P @ lin.A.T - P @ lin.C.T @ np.linalg.solve(R, lin.C @ P) + Q
    return L, {
        "how": "control.lqe(A, G = I, C, Q, R); L = P C^T R^-1 (4.17)",
        "Q": _mat(Q),
        "R": _mat(R),
        "riccati_P": _mat(P),
        "riccati_residual": float(np.abs(ric).max()),
        "gain_residual": float(np.abs(L - P @ lin.C.T @ np.linalg.inv(R)).max()),
        "detectable": {"verdict": True, "unobservable_modes": pbh_modes(lin.A, lin.C)},
        "stabilisable_Q": {"verdict": True, "uncontrollable_modes": pbh_modes(lin.A, Qh, dual=True)},
    }


def hgo_design(lin, alpha, eps):
    """High-gain observer (4.41): ``L = [[alpha1/eps I], [alpha2/eps^2 I]]``, position output.

    Raises :class:`WorkbenchError` if ``eps <= 0``, the output is not the position, or
    ``s^2 + alpha1 s + alpha2`` is not Hurwitz (Routh: ``alpha1 > 0, alpha2 > 0``).
    """
    a = np.asarray(alpha, dtype=float).ravel()
    if a.size != 2 or not np.all(np.isfinite(a)):
        raise WorkbenchError(f"alpha must be two finite numbers alpha1,alpha2, got {alpha!r}")
    eps = float(eps)
    if not math.isfinite(eps) or eps <= 0:
        raise WorkbenchError(f"eps must be > 0, got {eps:g}")
    if lin.output != "position":
        raise WorkbenchError(f"the high-gain observer (4.41) measures the position only; got output {lin.output!r}")
    rh = routh_hurwitz(a)
    if not rh["hurwitz"]:
        raise WorkbenchError(
            f"alpha = [{a[0]:g}, {a[1]:g}] fails the Hurwitz condition: s^2 + {a[0]:g} s + {a[1]:g} has roots "
            f"{_fmt_c(np.array([complex(*r) for r in rh['roots']]))} (Routh first column {_fmt_r(rh['first_column'])}; "
            "need alpha1 > 0, alpha2 > 0)"
        )
    n = lin.n
    L = np.vstack([a[0] / eps * np.eye(n), a[1] / eps**2 * np.eye(n)])
    return L, {"how": "h1 = alpha1/eps, h2 = alpha2/eps^2 (4.41)", "alpha_hurwitz": rh,
               "h1": a[0] / eps, "h2": a[1] / eps**2,
               "scaled_poles": _cplx(np.array([complex(*r) for r in rh["roots"]]) / eps)}


def design_observer(robot, method, *, poles=None, Q=None, R=None, alpha=(2.0, 1.0), eps=0.01, u_max=0.0,
                    t_ref=0.0, output="position", model="linearised", eps_sweep=None):
    """Design observer gains and compute their evidence (module docstring).

    Parameters
    ----------
    robot : workbench.Robot or str
    method : {"place", "lqe", "hgo"}
    poles : sequence of complex
        ``place``: the error-dynamics poles (``2n``; or 2 per joint on the chain model).
    Q, R : float, sequence or matrix
        ``lqe``: process / measurement noise intensities (scalar -> times I, list -> diagonal).
    alpha, eps, u_max :
        ``hgo``: (4.41); ``u_max`` is stored in the ``observer_hgo`` layout for the closed loop.
    t_ref, output, model :
        :func:`linearise`.
    eps_sweep : sequence of float, optional
        ``hgo``: the ``eps`` values of the H-infinity-versus-eps table (default 6 values in
        ``[1e-3, 1e-1]``).

    Returns
    -------
    ObserverDesign
    """
    from ..model.robots import load_robot

    if isinstance(robot, (str, Path)):
        robot = load_robot(robot)
    if method not in METHODS:
        raise WorkbenchError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    lin = linearise(robot, t_ref, output, model)
    settings = {"t_ref": float(t_ref), "output": output, "model": model}
    if method == "place":
        if poles is None:
            raise WorkbenchError("method place needs --poles")
        L, extra = place_design(lin, poles)
        d = ObserverDesign("place", lin, L, settings=settings)
    elif method == "lqe":
        if Q is None or R is None:
            raise WorkbenchError("method lqe needs --Q and --R")
        L, extra = lqe_design(lin, Q, R)
        d = ObserverDesign("lqe", lin, L, settings=settings)
    else:
        um = float(u_max)
        if not math.isfinite(um):
            raise WorkbenchError(f"u_max must be finite, got {u_max!r}")
        L, extra = hgo_design(lin, alpha, eps)
        a = np.asarray(alpha, dtype=float).ravel()
        d = ObserverDesign("hgo", lin, L, observer="hgo", p=[float(a[0]), float(a[1]), float(eps), um],
                           layout_note="observer_hgo, p = [alpha1, alpha2, eps, u_max]", settings=settings)
        settings.update({"alpha": _lst(a), "eps": float(eps), "u_max": um})
    d.report["design"] = extra
    _map_layout(d)
    d.report.update(_analyse(robot, d))
    if method == "hgo":
        d.report["hinf_versus_eps"] = hinf_versus_eps(robot, np.asarray(alpha, dtype=float), eps_sweep, lin=lin)
    return d


def analyse_gains(robot, observer, p, *, t_ref=0.0, t_gain=None, model="linearised"):
    """Evidence (poles, Hurwitz, Lyapunov, H-infinity) for given gains of a chapter-5 observer.

    ``observer="chgo"``: ``p = [L1, L2, L3, L4]`` of (5.28)-(5.29), full output (the printed
    observer uses ``x2``); ``"tvhgo"``: ``p = [lambda, lambda_max, varsigma, L3]`` with the gains of
    (5.40) frozen at ``t_gain`` (default ``t_ref``); ``"hgo"``: ``p = [alpha1, alpha2, eps, u_max]``,
    position output. Returns an :class:`ObserverDesign` with ``method = "given"``.
    """
    from ..model.robots import load_robot

    if isinstance(robot, (str, Path)):
        robot = load_robot(robot)
    p = [float(v) for v in np.asarray(p, dtype=float).ravel()]
    if len(p) != 4 or not all(math.isfinite(v) for v in p):
        raise WorkbenchError(f"gains p must be 4 finite numbers, got {p}")
    n = robot.nv
    I = np.eye(n)
    if observer == "hgo":
        lin = linearise(robot, t_ref, "position", model)
        L, extra = hgo_design(lin, p[:2], p[2])
        obs, pp = "hgo", p
    elif observer in ("chgo", "tvhgo"):
        lin = linearise(robot, t_ref, "full", model)
        if observer == "chgo":
            L1, L2, L3, L4 = p
            extra = {"how": "given L1..L4 of (5.28)-(5.29)"}
        else:
            lam, lmax, vs, L3 = p
            tg = float(t_ref if t_gain is None else t_gain)
            l1 = lmax * (1 - math.exp(-vs * tg))  # (5.40)
            L1, L2, L4 = 1 + lam / 2, 1 + l1, 1 + l1**4
            extra = {"how": f"(5.40) gains frozen at t = {tg:g}: lambda1 = {l1:.6g}", "lambda1": l1}
        L = np.block([[L1 * I, L2 * I], [L3 * I, L4 * I]])
        obs, pp = "chgo", [L1, L2, L3, L4]
    else:
        raise WorkbenchError(f"unknown observer {observer!r}; known: chgo, tvhgo, hgo")
    d = ObserverDesign("given", lin, L, observer=obs, p=[float(v) for v in pp],
                       layout_note=f"given gains of observer_{observer}",
                       settings={"t_ref": float(t_ref), "output": lin.output, "model": model, "observer": observer, "p": p})
    d.report["design"] = extra
    d.report.update(_analyse(robot, d))
    return d


# ---------------------------------------------------------------------------
def fit_exponent(eps, values):
    """Least-squares fit ``values = c eps^(-k)`` in log-log; returns ``{"k", "c", "residual_max"}``."""
    x, y = np.log(np.asarray(eps, dtype=float)), np.log(np.asarray(values, dtype=float))
    Aa = np.vstack([x, np.ones_like(x)]).T
    (s, b), *_ = np.linalg.lstsq(Aa, y, rcond=None)
    r = y - (s * x + b)
    return {"k": float(-s), "c": float(np.exp(b)), "residual_max_log": float(np.abs(r).max())}


def hinf_versus_eps(robot, alpha, eps_values=None, *, lin=None):
    """H-infinity norm of ``delta -> e`` and ``cond(P)`` over ``eps`` for the HGO (4.40)-(4.41).

    Both on the chain model, where (4.40) is checked against the state-space transfer function,
    and on the linearised robot. Fitted exponents ``||G||_inf ~ eps^(-k)`` (theory: ``k = -1``,
    i.e. ``||G|| = O(eps)``, ``lim_{eps -> 0} H0 = 0``).
    """
    eps_values = np.logspace(-3, -1, 6) if eps_values is None else np.asarray(eps_values, dtype=float)
    if np.any(~np.isfinite(eps_values)) or np.any(eps_values <= 0):
        raise WorkbenchError(f"eps values must be > 0, got {_fmt_r(eps_values)}")
    if lin is None:
        lin = linearise(robot)
    n = lin.n
    Z, I = np.zeros((n, n)), np.eye(n)
    A_chain = np.block([[Z, I], [Z, Z]])
    C = np.hstack([I, Z])
    rows = []
    rng = np.random.default_rng(0)
    for e in eps_values:
        L = np.vstack([alpha[0] / e * I, alpha[1] / e**2 * I])
        row = {"eps": float(e)}
        for tag, A in (("chain", A_chain), ("linearised", lin.A_lin)):
            Aobs = A - L @ C
            hn = hinf_norm(Aobs, lin.Bd, np.eye(2 * n))
            row[f"hinf_{tag}"] = hn["value"]
            row[f"hamiltonian_confirmed_{tag}"] = (hn["hamiltonian_check"] or {}).get("confirmed")
            if np.max(np.linalg.eigvals(Aobs).real) < 0:
                import control

                P = np.asarray(control.lyap(Aobs.T, np.eye(2 * n)))
                row[f"lyapunov_cond_{tag}"] = float(np.linalg.cond(P))
        # (4.40) against the state space of (4.34)-(4.35), one joint, at seeded s = j w
        h1, h2 = alpha[0] / e, alpha[1] / e**2
        a1 = np.array([[-h1, 1.0], [-h2, 0.0]])
        ws = np.abs(h1) * 10.0 ** rng.uniform(-2, 2, 5)
        err = 0.0
        for w in ws:
            s = 1j * w
            g_ss = np.linalg.solve(s * np.eye(2) - a1, np.array([0.0, 1.0]))
            g_pr = _h0_printed(h1, h2, s)
            err = max(err, float(np.abs(g_ss - g_pr).max() / max(1e-300, np.abs(g_ss).max())))
        row["eq_4_40_residual_rel"] = err
        rows.append(row)
    out = {"alpha": _lst(alpha), "rows": rows,
           "eq_4_40_check": {"claim": "(4.40) H0(s) = [1, s + h1]^T/(s^2 + h1 s + h2) is the transfer "
                                      "delta -> (x1 - x1hat, x2 - x2hat) of (4.34)-(4.35)",
                             "max_residual_rel": max(r["eq_4_40_residual_rel"] for r in rows),
                             "seed": 0}}
    out["eq_4_40_check"]["verdict"] = bool(out["eq_4_40_check"]["max_residual_rel"] < 1e-10)
    if len(eps_values) >= 2:
        for tag in ("chain", "linearised"):
            vals = [r[f"hinf_{tag}"] for r in rows]
            if all(np.isfinite(vals)):
                out[f"fit_{tag}"] = fit_exponent(eps_values, vals)
        out["theory"] = "||G||_inf = O(eps) (k = -1): the x2 channel (s + h1)/(s^2 + h1 s + h2) has DC gain alpha1 eps/alpha2"
    return out


# ---------------------------------------------------------------------------
def _scalar_gain_observer(robot, xh1, xh2, y, y2, tau, p):
    r"""The observer with scalar gains measuring position and velocity (C = I):

    .. math::

        \dot{\hat x}_1 = \hat x_2 + L_1 (y - \hat x_1) + L_2 (y_2 - \hat x_2),\qquad
        \dot{\hat x}_2 = M_0^{-1}(\hat x_1)[\tau - h_0(\hat x_1, \hat x_2)] + L_3 (y - \hat x_1) + L_4 (y_2 - \hat x_2)
    """
    sym = robot.symbolic()
    e1, e2 = y - xh1, y2 - xh2
    acc = ca.solve(sym.M(xh1), tau - sym.h(xh1, xh2))
    return [xh2 + p[0] * e1 + p[1] * e2, acc + p[2] * e1 + p[3] * e2]


def _default_controller():
    from ..components import controllers

    return controllers.computed_torque()


def _controller_linearisation(robot, lin, controller=None, states=None):
    """``K = -d tau_c / d xhat`` of ``controller`` (a :class:`workbench.Controller`, default the
    library's computed torque) at the reference point ``xhat = x_ref``, its own states at their
    initial values (or ``states``), default gains."""
    from ..closed_loop import build_closed_loop

    controller = controller or _default_controller()
    cl = build_closed_loop(robot, controller, reference=_reference_component())
    f = cl.controller_fn
    n = lin.n
    rc = cl.components["controller"]
    x0 = cl.initial_state(lin.q, lin.qd, states or {})
    z = np.concatenate([cl.split_state(x0)[k] for k, _ in rc.state_layout] or [np.zeros(0)])
    pc = np.concatenate([cl.p0[s] for k, s in cl.param_slices().items() if k.startswith("controller.")] or [np.zeros(0)])
    qh, qdh = ca.SX.sym("qh", n), ca.SX.sym("qdh", n)
    qr, qrd, qrdd = reference_point(n, lin.t_ref)
    args = [lin.t_ref, qh, qdh, qr, qrd, qrdd] + ([z] if rc.state_layout else []) + [pc]
    tau = f(*args)
    tau = tau[0] if isinstance(tau, (tuple, list)) else tau
    F = ca.Function("ctrl_lin", [qh, qdh], [tau, ca.jacobian(tau, ca.vertcat(qh, qdh))])
    t0, J = (np.array(v) for v in F(lin.q, lin.qd))
    return -J, t0.ravel(), pc


def separation_check(robot, design, *, theta=0.2, e0=0.05, controller=None, controller_states=None):
    """Separation (4.26)-(4.28) for the linearised observer-based closed loop, and where it fails.

    Linear claim: with ``u = -K xhat`` (``K`` the jacobian of the chapter-5 controller at the
    reference point) the block matrix ``Abar = [[A - BK, BK], [0, A - LC]]`` (4.27) has the
    eigenvalues ``eig(A - BK) u eig(A - LC)`` (4.28); residuals: optimal eigenvalue matching and
    the determinant identity at seeded random ``s``.

    Nonlinear evidence (when the design has a gains layout): the jacobian of the closed loop
    of :mod:`workbench.closed_loop` (adaptation frozen: ``gamma_a = gamma_eta = Gamma = 0``,
    no force) at the reference point, in coordinates ``(x, e = x - xhat)``, for (a) the nominal
    plant with ``xhat = x``, (b) the true plant ``theta`` = +20 % and (c) the nominal plant with an
    estimation error ``e0`` (rad) in ``x1hat``. Separation needs the block ``d e'/d x`` to vanish;
    it is ``d delta/d x`` of the mismatch ``delta = f(x) - f0(xhat)`` (4.36).
    """
    lin = design.lin
    robot_obj = robot
    n = lin.n
    # the linear block matrix uses the robot's linearisation A_lin and the design's L, C
    A, C, L = lin.A_lin, lin.C, design.L
    K, tau_c, pc = _controller_linearisation(robot_obj, lin, controller, controller_states)
    B = lin.B
    Acl_c, Acl_o = A - B @ K, A - L @ C
    Z = np.zeros_like(A)
    Abar = np.block([[Acl_c, B @ K], [Z, Acl_o]])  # (4.26)-(4.27)
    ev_bar = np.linalg.eigvals(Abar)
    union = np.concatenate([np.linalg.eigvals(Acl_c), np.linalg.eigvals(Acl_o)])
    scale = max(1.0, np.abs(ev_bar).max())
    res = _match_residual(ev_bar, union)
    rng = np.random.default_rng(1)
    det_res = 0.0
    for _ in range(5):
        s = complex(*(rng.normal(size=2) * scale))
        I2 = np.eye(2 * n)
        lhs = np.linalg.slogdet(s * np.eye(4 * n) - Abar)
        r1 = np.linalg.slogdet(s * I2 - Acl_c)
        r2 = np.linalg.slogdet(s * I2 - Acl_o)
        d = abs(lhs[0] * np.exp(lhs[1] - r1[1] - r2[1]) - r1[0] * r2[0])
        det_res = max(det_res, float(d))
    out = {
        "controller": "K = -d tau_c/d xhat of (5.4)-(5.8) at the reference point (ahat = 0.02, etahat = 0, Thetahat = 0, default gains)",
        "K": _mat(K),
        "tau_c_minus_tau_ref": float(np.abs(tau_c - lin.tau).max()),
        "stabilisable_AB": {"verdict": not pbh_modes(A, B, dual=True), "uncontrollable_modes": pbh_modes(A, B, dual=True)},
        "controller_poles": _cplx(_sorted(np.linalg.eigvals(Acl_c))),
        "observer_poles": _cplx(_sorted(np.linalg.eigvals(Acl_o))),
        "linear": {
            "claim": "eig([[A - BK, BK], [0, A - LC]]) = eig(A - BK) u eig(A - LC) (4.26)-(4.28)",
            "eigenvalue_residual_rel": res / scale,
            "determinant_identity_residual_rel": det_res,
            "determinant_seed": 1,
            "verdict": bool(res / scale < 1e-6 and det_res < 1e-6),
        },
    }
    if design.observer is None:
        out["nonlinear"] = {"note": f"not evaluated: {design.layout_note}"}
        return out
    out["nonlinear"] = _nonlinear_separation(robot_obj, design, Abar, union, theta, e0, controller, controller_states)
    return out


def _nonlinear_separation(robot, design, Abar, union, theta, e0, controller=None, controller_states=None):
    from ..closed_loop import build_closed_loop
    from ..components import observers as obs_lib

    lin = design.lin
    n = lin.n
    pvals = list(design.p)
    n_ = robot.nv
    if design.observer == "luenberger":
        observer, obs = obs_lib.luenberger(), {"L": pvals}
    elif design.observer == "hgo":  # no saturation in the linearisation
        observer, obs = obs_lib.high_gain(), {"alpha1": pvals[0], "alpha2": pvals[1], "eps": pvals[2]}
    else:  # scalar gains measuring q and qd: the matrix-gain observer with L = [[L1, L2], [L3, L4]] (x) I
        L = np.kron(np.array([[pvals[0], pvals[1]], [pvals[2], pvals[3]]]), np.eye(n_))
        observer, obs = obs_lib.luenberger(measures=("q", "qd")), {"L": L.ravel(order="F").tolist()}
    T = np.block([[np.eye(2 * n), np.zeros((2 * n, 2 * n))], [np.eye(2 * n), -np.eye(2 * n)]])  # (x, xhat) -> (x, e)
    cases = {}
    for tag, th, off in (("nominal_plant_xhat_eq_x", 0.0, 0.0), (f"true_plant_theta_{theta:g}", theta, 0.0),
                         (f"nominal_plant_estimation_error_{e0:g}rad", 0.0, e0)):
        cl = build_closed_loop(robot, controller or _default_controller(), observer=observer,
                               reference=_reference_component(), uncertainty=th, params={"observer": obs})
        x1h = lin.q + off
        x0 = cl.initial_state(lin.q, lin.qd, {"qhat": x1h, "qdhat": lin.qd, **(controller_states or {})})
        J = np.array(cl.jac(lin.t_ref, x0, cl.p0))[: 4 * n, : 4 * n]
        Jt = T @ J @ T  # T^{-1} = T
        ll = Jt[2 * n :, : 2 * n]
        ev = np.linalg.eigvals(Jt)
        scale = max(1.0, np.abs(ev).max())
        c = {
            "theta": th,
            "x1hat_offset": off,
            "de_dx_block_norm": float(np.linalg.norm(ll, 2)),
            "de_dx_block_rel": float(np.linalg.norm(ll, 2) / max(1.0, np.linalg.norm(Jt, 2))),
            "eigenvalue_residual_vs_union_rel": _match_residual(ev, union) / scale,
            "jacobian_minus_Abar_rel": float(np.abs(Jt - Abar).max() / max(1.0, np.abs(Abar).max())),
            "eigenvalues": _cplx(_sorted(ev)),
        }
        c["separation_holds"] = bool(c["de_dx_block_rel"] < 1e-9 and c["eigenvalue_residual_vs_union_rel"] < 1e-6)
        cases[tag] = c
    return {
        "method": "jacobian of closed_loop_rhs (workbench.closed_loop) at the reference point, states (q, qd, "
                  "x1hat, x2hat) mapped to (x, e = x - xhat); adaptation frozen (gamma_a = gamma_eta = Gamma = 0), Fext = 0",
        "cases": cases,
        "explanation": "e' = f(x, tau) - f0(xhat, tau) - L C e: the block d e'/d x = df/dx(x) - df0/dx(xhat) + "
                       "(df/dtau(x) - df0/dtau(xhat)) dtau/dxhat vanishes only if the observer's model is exact "
                       "(f0 = f) and it is evaluated on xhat = x; the mismatch delta(x, xtilde) of (4.36) couples the "
                       "estimation error to the plant state, so the closed loop is not block triangular and its "
                       "eigenvalues are not the union of the controller's and the observer's",
    }


# ---------------------------------------------------------------------------
def _nv(robot):
    from ..model.robots import Robot, load_robot

    return (robot if isinstance(robot, Robot) else load_robot(robot)).nv


def _peaking_run(robot, controller, gains, u_max, horizon, dt, initial):
    """One run of :func:`peaking_sweep` without a scenario: ``controller`` + high-gain observer."""
    from ..components import observers as obs_lib
    from ..designs import Design
    from ..simulation import simulate

    g = {k: v for k, v in gains.items() if k != "kind"}
    d = Design(robot, controller or _default_controller(), observer=obs_lib.high_gain(**g), reference=_reference_component(),
               saturation=float(u_max), horizon=float(horizon), grid_step=dt, initial=initial, name="peaking")
    return simulate(d, backend="vm")


def _reference_component():
    """The reference of :func:`reference_point` as a component (0.5 sin(t + k pi/2) per joint)."""
    from ..components import references

    return references.sinusoid(amplitude=0.5, omega=1.0, phase=lambda r: [0.0, np.pi / 2] if r.nv == 2 else [0.0] * r.nv)


def peaking_sweep(robot, eps_values=(0.02, 0.01, 0.005), *, alpha=(2.0, 1.0), u_max_values=(0.0, 60.0),
                  horizon=0.5, x1hat_offset=0.05, scenario=None, controller=None):
    """Peaking of the HGO (4.42)-(4.44): peaks of the estimation error and of the torque versus eps.

    Each run is a closed loop (the scenario ``scenario`` if given, else ``controller`` -- default
    the library's computed torque -- on ``robot`` tracking the reference of
    :func:`reference_point` from its value at t = 0; no external force) with the
    workbench HGO ``[alpha1, alpha2, eps, u_max]``, the observer started with a position error
    ``x1hat(0) = q(0) + x1hat_offset`` (so ``eta1(0) = x1tilde(0)/eps`` is ``O(1/eps)``), over
    ``horizon`` seconds, on a grid of ``min(eps)/20``. A baseline run without the observer error
    gives the torque peak that is not due to peaking. Fitted exponents ``peak ~ eps^(-k)``; the
    theory predicts ``k = 1`` for ``x2 - x2hat`` (and, unsaturated, for the torque excess).

    Parameters
    ----------
    robot : str, pathlib.Path or Robot
        The robot (a known name, a URDF path or a loaded :class:`~workbench.Robot`); required.
    eps_values : sequence of float
        At least two ``eps > 0``.

    Returns
    -------
    dict
        ``rows`` (one per ``u_max`` and ``eps``) and ``fits`` per ``u_max``.
    """
    from ..simulation import run_scenario

    eps_values = [float(e) for e in eps_values]
    if len(eps_values) < 2 or any(not math.isfinite(e) or e <= 0 for e in eps_values):
        raise WorkbenchError(f"peaking needs at least two eps values > 0, got {eps_values}")
    rname = robot if isinstance(robot, (str, Path)) else robot.name
    rh = routh_hurwitz(alpha)
    if not rh["hurwitz"]:
        raise WorkbenchError(f"alpha = {list(alpha)} fails the Hurwitz condition (need alpha1 > 0, alpha2 > 0)")
    dt = min(eps_values) / 20
    rows = []
    for um in u_max_values:
        for e in eps_values:
            gains = {"kind": "high_gain", "alpha1": float(alpha[0]), "alpha2": float(alpha[1]), "eps": e}
            kw = dict(backend="vm", robot=str(rname), horizon=float(horizon), grid_step=dt, observer=gains,
                      saturation={"u_max": float(um)}, disturbance={"amplitude": [0.0, 0.0, 0.0]})
            try:
                n_ = len(reference_point(1 if rname is None else _nv(rname), 0.0)[0])
                off = {"qhat_offset": [float(x1hat_offset)] * n_, "qdhat_offset": [0.0] * n_}
                zero = {"qhat_offset": [0.0] * n_, "qdhat_offset": [0.0] * n_}
                if scenario is not None:
                    r = run_scenario(scenario, initial=off, **kw)
                    b = run_scenario(scenario, initial=zero, **kw)
                else:
                    r, b = (_peaking_run(robot, controller, gains, um, horizon, dt, ini) for ini in (off, zero))
            except WorkbenchError as exc:
                raise WorkbenchError(f"peaking run eps={e:g}, u_max={um:g}: {exc}") from None
            x, xb = r.x, b.x
            rows.append({
                "u_max": float(um),
                "eps": e,
                "peak_velocity_estimation_error": float(np.abs(x["eqd"]).max()),
                "peak_position_estimation_error": float(np.abs(x["eq"]).max()),
                "peak_tau": float(np.abs(x["tau"]).max()),
                "peak_tau_commanded": float(np.abs(x["tau_c"]).max()),
                "peak_tau_baseline": float(np.abs(xb["tau"]).max()),
                "peak_tau_excess": float(np.abs(x["tau"] - xb["tau"]).max()),
                "peak_tracking_error": float(np.abs(x["e"]).max()),
                "saturated_fraction": float(r.summary["saturated_fraction"]),
                "t_of_peak_velocity_error": float(r.t[np.argmax(np.abs(x["eqd"]).max(axis=1))]),
            })
    fits = {}
    for um in u_max_values:
        sub = [r for r in rows if r["u_max"] == float(um)]
        es = [r["eps"] for r in sub]
        f = {}
        for key in ("peak_velocity_estimation_error", "peak_tau_commanded", "peak_tau_excess", "peak_tau"):
            vals = [r[key] for r in sub]
            if all(v > 0 for v in vals):
                f[key] = fit_exponent(es, vals)
        if um > 0:
            f["tau_within_u_max"] = bool(all(r["peak_tau"] <= um * (1 + 1e-12) for r in sub))
        fits[f"u_max={um:g}"] = f
    return {
        "scenario": scenario,
        "robot": str(rname),
        "alpha": [float(a) for a in alpha],
        "horizon": float(horizon),
        "grid_step": dt,
        "x1hat_offset": float(x1hat_offset),
        "theory": "(4.42)-(4.44): eta1(0) = x1tilde(0)/eps, the transient (1/eps) exp(-a t/eps) peaks x2tilde to O(1/eps), k = 1",
        "rows": rows,
        "fits": fits,
    }


# ---------------------------------------------------------------------------
def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def plot_design(design, path):
    """Figure: pole map of ``A - LC`` (``control.pole_zero_plot``), singular values of
    ``G(jw)`` (``control.singular_values_plot``) and, for ``hgo``, ``||G||_inf`` versus eps."""
    import control

    plt = _plt()
    hv = design.report.get("hinf_versus_eps")
    ncol = 3 if hv else 2
    fig, axs = plt.subplots(1, ncol, figsize=(5 * ncol, 4))
    G = error_transfer(design.lin.A, design.L, design.lin.C, design.lin.Bd)
    try:
        control.pole_zero_plot(control.pole_zero_map(G), ax=axs[0], title=f"poles of A - LC ({design.method})")
    except Exception:  # noqa: BLE001 - fall back to a plain scatter
        p = np.linalg.eigvals(design.A_obs)
        axs[0].plot(p.real, p.imag, "x")
        axs[0].set_title(f"poles of A - LC ({design.method})")
    axs[0].set_title(f"poles of A - LC ({design.method})", fontsize=10)
    axs[0].set_xlabel("Re")
    axs[0].set_ylabel("Im")
    axs[0].grid(True, alpha=0.3)
    if design.report["hurwitz"]["verdict"]:
        pm = np.abs(np.linalg.eigvals(design.A_obs))
        w = np.logspace(np.log10(pm.min() / 1e3), np.log10(pm.max() * 1e3), 400)
        try:
            control.singular_values_plot(G, w, ax=axs[1], title="delta -> e singular values (4.40)")
        except Exception:  # noqa: BLE001
            sv = [np.linalg.svd(np.asarray(G(1j * wi)).reshape(G.noutputs, G.ninputs), compute_uv=False) for wi in w]
            axs[1].loglog(w, np.array(sv))
            axs[1].set_title("delta -> e singular values (4.40)")
        axs[1].set_title("singular values of delta -> e, G(jw) (4.40)", fontsize=10)
        hn = design.report["hinf"]
        if np.isfinite(hn.get("value", np.inf)):
            axs[1].axhline(hn["value"], ls=":", color="k", lw=0.8)
    if hv:
        e = [r["eps"] for r in hv["rows"]]
        for tag, st in (("chain", "o-"), ("linearised", "s--")):
            axs[2].loglog(e, [r[f"hinf_{tag}"] for r in hv["rows"]], st, label=f"{tag}")
        e0 = np.array(e)
        ref = hv["rows"][-1]["hinf_chain"] * e0 / e0[-1]
        axs[2].loglog(e0, ref, "k:", label="O(eps)")
        axs[2].set_xlabel("eps")
        axs[2].set_ylabel("||G||_inf")
        axs[2].set_title("H-infinity norm of delta -> e vs eps")
        axs[2].grid(True, which="both", alpha=0.3)
        axs[2].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_peaking(peak, path):
    """Figure: peaks of ``x2 - x2hat`` and of the torque versus eps (log-log), per ``u_max``."""
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    ums = sorted({r["u_max"] for r in peak["rows"]})
    for um in ums:
        sub = [r for r in peak["rows"] if r["u_max"] == um]
        e = np.array([r["eps"] for r in sub])
        lab = "no saturation" if um <= 0 else f"u_max = {um:g} N m"
        axs[0].loglog(e, [r["peak_velocity_estimation_error"] for r in sub], "o-", label=lab)
        axs[1].loglog(e, [r["peak_tau"] for r in sub], "o-", label=f"|tau| applied, {lab}")
        axs[1].loglog(e, [r["peak_tau_commanded"] for r in sub], "x:", label=f"|tau_c| commanded, {lab}")
        axs[1].loglog(e, [r["peak_tau_excess"] for r in sub], "s--", label=f"|tau - tau_baseline|, {lab}")
    e = np.array(sorted({r["eps"] for r in peak["rows"]}))
    y0 = peak["rows"][0]["peak_velocity_estimation_error"] * peak["rows"][0]["eps"]
    axs[0].loglog(e, y0 / e, "k:", label="O(1/eps)")
    axs[0].set_title("peak |x2 - x2hat| (peaking)")
    axs[1].set_title("peak control input")
    for ax in axs:
        ax.set_xlabel("eps")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------
# formatting helpers
def _c(z):
    return [float(np.real(z)), float(np.imag(z))]


def _cplx(a):
    return [_c(z) for z in np.asarray(a).ravel()]


def _sorted(a):
    a = np.asarray(a)
    return a[np.lexsort((a.imag, a.real))]


def _lst(a):
    return [float(v) for v in np.asarray(a).ravel()]


def _mat(M):
    return [[float(v) for v in row] for row in np.atleast_2d(np.asarray(M, dtype=float))]


def _fmt1(z, tol=None):
    """A pole: the imaginary part is dropped when within ``tol`` (default 1e-12 |z|) of zero."""
    z = complex(z)
    tol = 1e-12 * max(1.0, abs(z)) if tol is None else tol
    return f"{z.real:.4g}" if abs(z.imag) <= tol else f"{z.real:.4g}{z.imag:+.4g}j"


def _fmt_c(a, tol=None):
    return "[" + ", ".join(_fmt1(z, tol) for z in np.asarray(a).ravel()) + "]"


#: Relative size below which a printed number is round-off of the computation and shown as 0
#: (e.g. 0.5 cos(pi/2) = 3.062e-17): 100 machine epsilons of the vector's largest entry.
ZERO_REL = 100 * np.finfo(float).eps


def _peak_words(hn):
    """Where ``||G||_inf`` is attained: ``at w = ...`` or, for a flat response, its band."""
    band = hn.get("omega_band")
    if hn.get("flat") and band:
        return f"(flat: within {PEAK_RTOL:g} of it for w in [{_fmt_small(band[0])}, {band[1]:.4g}] rad/s)"
    return f"at w = {_fmt_small(hn.get('omega_peak'))} rad/s"


def _fmt_small(v, scale=1.0):
    """``v`` to 4 digits, or ``0`` when ``|v| <= ZERO_REL * max(1, scale)`` (round-off, not a value)."""
    if v is None:
        return "None"
    v = float(v)
    return "0" if abs(v) <= ZERO_REL * max(1.0, abs(scale)) else f"{v:.4g}"


def _fmt_r(a):
    a = np.asarray(a, dtype=float).ravel()
    scale = float(np.abs(a).max()) if a.size else 1.0
    return "[" + ", ".join(_fmt_small(v, scale) for v in a) + "]"


def _conjugate_closed(p):
    rest = list(p)
    tol = 1e-9 * max(1.0, np.abs(p).max())
    while rest:
        z = rest.pop(0)
        if abs(z.imag) <= tol:
            continue
        k = next((i for i, w in enumerate(rest) if abs(w - np.conj(z)) <= tol), None)
        if k is None:
            return False
        rest.pop(k)
    return True


def _worded(obj):
    """Copy of a report with every boolean ``verdict`` / ``separation_holds`` as holds/fails."""
    if isinstance(obj, dict):
        return {k: (("holds" if v else "fails") if k in ("verdict", "separation_holds") and isinstance(v, (bool, np.bool_))
                    else _worded(v)) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_worded(v) for v in obj]
    return obj


def _word(b):
    return "holds" if b else "fails"


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, (np.bool_,)):
        return bool(o)
    if isinstance(o, complex):
        return [o.real, o.imag]
    raise TypeError(type(o).__name__)


def _finite_json(o):
    """Replace inf/nan by strings (strict JSON)."""
    if isinstance(o, float) and not math.isfinite(o):
        return "inf" if o > 0 else ("-inf" if o < 0 else "nan")
    if isinstance(o, dict):
        return {k: _finite_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite_json(v) for v in o]
    return o


# ---------------------------------------------------------------------------
# CLI
def _split_list(name, text, conv=float):
    if text is None:
        return None
    try:
        return [conv(s.strip().replace(" ", "")) for s in str(text).split(",") if s.strip()]
    except ValueError:
        raise WorkbenchError(f"--{name} must be a comma-separated list of numbers, got {text!r}") from None


def _parse_matrix(name, text):
    """``2`` -> scalar, ``1,2,3,4`` -> diagonal, ``[[...], ...]`` -> matrix (JSON)."""
    if text is None:
        return None
    t = str(text).strip()
    if t.startswith("["):
        try:
            return np.asarray(json.loads(t), dtype=float)
        except (ValueError, TypeError):
            raise WorkbenchError(f"--{name} must be a number, a comma list (diagonal) or a JSON matrix, got {text!r}") from None
    vals = _split_list(name, t)
    if not vals:
        raise WorkbenchError(f"--{name} is empty")
    return vals[0] if len(vals) == 1 else np.asarray(vals)


@click.group("design")
def design_group():
    """Design gains (observer) and check them with evidence (chapter 4)."""


#: The ``design`` click group as :mod:`workbench.cli` registers it (``COMMANDS["design"]``).
design_command = design_group


@design_command.command("observer")
@click.option("--robot", "robot_src", required=True, help="Robot name or URDF path.")
@click.option("--method", type=click.Choice(METHODS), required=True, help="place | lqe | hgo.")
@click.option("--poles", default=None, help="place: comma-separated error poles (complex as -1+2j); 2n values.")
@click.option("--Q", "Q", default=None, help="lqe: process noise: scalar (x I), comma list (diagonal) or JSON matrix.")
@click.option("--R", "R", default=None, help="lqe: measurement noise: scalar, comma list or JSON matrix.")
@click.option("--alpha", default="2,1", show_default=True, help="hgo: alpha1,alpha2 of (4.41).")
@click.option("--eps", default=0.01, type=float, show_default=True, help="hgo: eps of (4.41), > 0.")
@click.option("--u-max", default=0.0, type=float, show_default=True, help="hgo: saturation abs(tau_i) <= u_max (0: none).")
@click.option("--eps-sweep", default=None, help="hgo: eps values of the H-infinity table [default: 6 in 1e-3..1e-1].")
@click.option("--output", type=click.Choice(OUTPUTS), default="position", show_default=True,
              help="Measured signal: position (y = x1), full (y = (x1, x2), as printed (5.28)-(5.29)), velocity.")
@click.option("--model", type=click.Choice(MODELS), default="linearised", show_default=True,
              help="Error model: the robot linearised at the reference point, or the chain (4.34)-(4.35).")
@click.option("--t-ref", default=0.0, type=float, show_default=True, help="Reference point qr(t_ref), qr = 0.5[sin t, cos t].")
@click.option("--separation/--no-separation", default=True, show_default=True, help="Separation check (4.26)-(4.28).")
@click.option("--peaking", is_flag=True, help="hgo: simulate the closed loop for the eps sweep (peaking).")
@click.option("--peaking-eps", default="0.02,0.01,0.005,0.0025", show_default=True, help="eps values of the peaking runs.")
@click.option("--peaking-u-max", default="0,60", show_default=True, help="u_max values of the peaking runs (0: none).")
@click.option("--horizon", default=0.5, type=float, show_default=True, help="Peaking runs: horizon (s).")
@click.option("--out", "out_dir", default=None, type=click.Path(path_type=Path), help="Write design.json and figures here.")
@click.option("--json", "as_json", is_flag=True, help="Print the full report as JSON.")
def observer_command(robot_src, method, poles, Q, R, alpha, eps, u_max, eps_sweep, output, model, t_ref, separation,
                     peaking, peaking_eps, peaking_u_max, horizon, out_dir, as_json):
    """Design observer gains: pole placement, Kalman/LQE or high-gain, with their evidence."""
    from ..model.robots import load_robot

    robot = load_robot(robot_src)
    d = design_observer(
        robot, method,
        poles=_split_list("poles", poles, complex) if poles is not None else None,
        Q=_parse_matrix("Q", Q), R=_parse_matrix("R", R),
        alpha=_split_list("alpha", alpha), eps=eps, u_max=u_max,
        t_ref=t_ref, output=output, model=model,
        eps_sweep=_split_list("eps-sweep", eps_sweep),
    )
    rep = d.to_dict()
    if separation:
        rep["separation"] = separation_check(robot, d)
    peak = None
    if peaking:
        if method != "hgo":
            raise WorkbenchError("--peaking is for --method hgo (the eps sweep)")
        if not (math.isfinite(horizon) and horizon > 0):
            raise WorkbenchError(f"--horizon must be > 0, got {horizon:g}")
        peak = peaking_sweep(robot_src, _split_list("peaking-eps", peaking_eps), alpha=_split_list("alpha", alpha),
                             u_max_values=_split_list("peaking-u-max", peaking_u_max), horizon=horizon)
        rep["peaking"] = peak
    rep = _finite_json(rep)
    if out_dir is not None:
        with atomic_output_dir(out_dir, command="workbench design observer") as tmp:
            (Path(tmp) / "design.json").write_text(json.dumps(_worded(rep), indent=2, default=_json_default) + "\n")
            plot_design(d, Path(tmp) / "design.png")
            if peak is not None:
                plot_peaking(peak, Path(tmp) / "peaking.png")
    if as_json:
        click.echo(json.dumps(_worded(rep), indent=2, default=_json_default))
    else:
        _echo_summary(d, rep)
    if out_dir is not None and not as_json:
        click.echo(f"wrote {Path(out_dir).resolve()}")


def _echo_summary(d, rep):
    e = click.echo
    lin = d.lin
    e(f"observer design: method {d.method}, robot {lin.robot}, model {lin.model}, output {lin.output}, "
      f"reference point t = {lin.t_ref:g} s (q = {_fmt_r(lin.q)}, qd = {_fmt_r(lin.qd)})")
    e(f"(numbers within {ZERO_REL:.1e} of zero, relative to the largest entry of their vector, are round-off and printed as 0)")
    e("L =")
    for row in d.L:
        e("  " + _fmt_r(row))
    e(f"gains layout: {d.observer or 'none'}" + (f" p = {_fmt_r(d.p)}" if d.p else "") + f" ({d.layout_note})")
    h = rep["hurwitz"]
    pl = rep.get("design") or {}
    acc = pl.get("pole_accuracy")
    e(f"poles of A - LC: {_fmt_c([complex(*z) for z in rep['poles']], tol=acc)}"
      + (f" (accurate to +-{acc:.2g}; imaginary parts below that printed as 0)" if acc and acc > 1e-12 else ""))
    if pl.get("verdict"):
        e(f"pole placement: {pl['verdict']} ({pl['evidence']})")
    e(f"Hurwitz: {_word(h['verdict'])} (max Re = {h['max_real_part']:.4g})")
    ly = rep["lyapunov"]
    if ly.get("P") is not None:
        e(f"Lyapunov P: positive definite {ly['positive_definite']}, cond(P) = {ly['condition_number']:.4g}, "
          f"residual {ly['residual']:.2g}")
    hn = rep["hinf"]
    hc = hn.get("hamiltonian_check") or {}
    hv_ = hn["value"]
    e(f"||delta -> e||_inf = {hv_:.6g} {_peak_words(hn)} ({hn['method']}: "
      + ("confirmed" if hc.get("confirmed") else "not confirmed" if hc else "not run") + ")"
      if isinstance(hv_, float) and np.isfinite(hv_) else f"||delta -> e||_inf = {hv_} ({hn['method']})")
    lc = rep.get("layout_check")
    if lc:
        e(f"layout check ({lc['function']}): jacobian residual {lc['residual_rel']:.2g}, passed {lc['passed']}")
    hv = rep.get("hinf_versus_eps")
    if hv:
        e(f"(4.40) vs state space: max residual {hv['eq_4_40_check']['max_residual_rel']:.2g}, verdict {_word(hv['eq_4_40_check']['verdict'])}")
        for r in hv["rows"]:
            e(f"  eps = {r['eps']:.4g}: ||G||_inf chain {r['hinf_chain']:.4g}, linearised {r['hinf_linearised']:.4g}, "
              f"cond(P) chain {r.get('lyapunov_cond_chain', float('nan')):.3g}")
        for tag in ("chain", "linearised"):
            f = hv.get(f"fit_{tag}")
            if f:
                e(f"  fit {tag}: ||G||_inf ~ eps^{-f['k']:.3f} (theory eps^1)")
    sep = rep.get("separation")
    if sep:
        li = sep["linear"]
        e(f"separation (4.26)-(4.28), linearised: verdict {_word(li['verdict'])}, eigenvalue residual {li['eigenvalue_residual_rel']:.2g}, "
          f"det identity residual {li['determinant_identity_residual_rel']:.2g}")
        nl = sep["nonlinear"]
        if "cases" in nl:
            for tag, c in nl["cases"].items():
                e(f"  nonlinear closed loop, {tag}: |de'/dx| = {c['de_dx_block_norm']:.4g}, eigenvalue residual vs union "
                  f"{c['eigenvalue_residual_vs_union_rel']:.3g}, separation {_word(c['separation_holds'])}")
        else:
            e(f"  nonlinear: {nl['note']}")
    pk = rep.get("peaking")
    if pk:
        for r in pk["rows"]:
            e(f"  peaking u_max={r['u_max']:g} eps={r['eps']:g}: peak |x2 - x2hat| {r['peak_velocity_estimation_error']:.4g}, "
              f"peak |tau| {r['peak_tau']:.4g} (commanded {r['peak_tau_commanded']:.4g}, baseline {r['peak_tau_baseline']:.4g})")
        for k, f in pk["fits"].items():
            for key, v in f.items():
                if isinstance(v, dict):
                    e(f"  fit {k} {key}: exponent k = {v['k']:.3f} (theory 1 for the estimation error)")
                else:
                    e(f"  {k} {key}: {v}")


@design_command.command("rate")
@click.option("--design", "design_file", default=None, type=click.Path(path_type=Path), help="A design file (design()).")
@click.option("--scenario", default=None, help="A scenario (name or TOML path).")
@click.option("--rate", default=None, help="A sample rate (Hz): adds the noise gain and a warning per unstable method.")
@click.option("--samples", default=None, type=int, help="Reference samples over the horizon [default: 61].")
@click.option("--substeps", default=1, type=int, show_default=True, help="RK4 steps per period.")
@click.option("--delay", default=0, type=int, show_default=True,
              help="Computation delay in whole samples (the closed-loop limits only).")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON (inf as the string \"inf\").")
def rate_command(design_file, scenario, rate, samples, substeps, delay, as_json):
    """Largest stable sample period per step method (euler, rk4, zoh), observer and sampled-data loop."""
    from . import rates

    if rate is not None:
        try:
            rate = float(rate)
        except ValueError:
            raise WorkbenchError(f"--rate must be a number (Hz), got {rate!r}") from None
        rates.check_rate(rate)  # bad input is refused before any work
    if samples is not None and samples < 1:
        raise WorkbenchError(f"--samples must be >= 1, got {samples}")
    if substeps < 1:
        raise WorkbenchError(f"--substeps must be >= 1, got {substeps}")
    if delay < 0:
        raise WorkbenchError(f"--delay must be a whole number of samples >= 0, got {delay}")
    design = rates.design_of(design_file, scenario)
    res = rates.rate_limits(design, rate, samples=samples, substeps=substeps, delay=delay)
    if as_json:
        click.echo(json.dumps(rates.json_ready(res), indent=2))
    else:
        click.echo(rates.format_table(design, res))
