"""The H-infinity norm of the observer error transfer ``delta -> e`` and its table versus ``eps``.

:func:`hinf_norm`: a frequency sweep refined at the maximum and confirmed by the Hamiltonian test
(the method of :mod:`workbench.analysis.observer_design`); :func:`error_transfer` the
python-control system; :func:`hinf_versus_eps` the high-gain observer's norm versus ``eps``
with the fitted exponent (:func:`fit_exponent`).
"""
from __future__ import annotations

import numpy as np

from ..errors import WorkbenchError
from .numbers import float_list, format_reals
from .observer_linearisation import linearise

__all__ = [
    "PEAK_RTOL", "FLAT_RATIO", "PEAK_CENTRE_RTOL", "BAND_DIGITS", "clustered_eigenvalues", "hinf_norm",
    "error_transfer", "fit_exponent", "hinf_versus_eps",
]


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
        raise WorkbenchError(f"eps values must be > 0, got {format_reals(eps_values)}")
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
    out = {"alpha": float_list(alpha), "rows": rows,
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
