r"""Claims quadratic in the base parameters over their ellipsoid: the S-procedure (:mod:`.region`).

For :math:`g = g_0 + \nabla g_0^T d + \frac12 d^T H d` (:math:`d = \beta - \hat\beta`, no other variable),
:math:`g < 0` on the ellipsoid if some :math:`\lambda \ge 0` makes
:math:`-g + \lambda (d^T \Sigma^{-1} d - r^2)` a positive definite form in :math:`(d, 1)` (lossless for one
ellipsoid). Clarabel finds :math:`\lambda` in whitened coordinates :math:`d = L u`; the congruent matrix

.. math:: \begin{pmatrix} \lambda L^T \Sigma^{-1} L - L^T H L / 2 & -L^T \nabla g_0 / 2 \\
          -\nabla g_0^T L / 2 & -g_0 - \lambda r^2 \end{pmatrix}

is checked positive definite in 200-bit ball arithmetic (:func:`s_procedure_check`: :math:`g_0`,
:math:`\nabla g_0`, :math:`H` enclosed at the centre, :math:`\Sigma^{-1}` an enclosure of the inverse).
A positive definite congruent matrix implies ``L`` invertible and the original form positive definite,
so any ``L`` the certificate records will do. Without a multiplier, the maximiser over the ellipsoid (a
trust-region subproblem) is confirmed as a counterexample.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from . import ellipsoid as ell
from .base import claim_sides
from .conclude import recheck
from .region_points import INSIDE, inside_hp, reduced_domain, robot_of
from .verdict import Verdict

__all__ = ["s_procedure", "s_procedure_check", "quadratic_parts", "ellipsoid_search"]


def quadratic_parts(claim, g, beta):
    """The Function ``beta -> (g, grad g, vec H)`` if ``g`` is quadratic in ``beta`` and the domain has no other
    variable, else None."""
    if reduced_domain(claim.domain, beta).nx:
        return None
    H = ca.hessian(g, beta)[0]
    if ca.depends_on(H, beta):
        return None
    return ca.Function("quad_all", [beta], [ca.vertcat(ca.densify(g), ca.densify(ca.gradient(g, beta)), ca.vec(ca.densify(H)))])


def s_procedure_check(f, centre, covariance, r2, L, lam):
    """True iff the congruent S-procedure matrix (module docstring) of ``f = quadratic_parts(...)`` at the
    multiplier ``lam >= 0`` is shown positive definite in ball arithmetic."""
    import flint

    from .balls import HP_BITS, hp_eval
    from .interval import interval_matrix_pd

    if not (float(lam) >= 0 and np.isfinite(float(lam))):
        return False
    p = len(centre)
    old = flint.ctx.prec
    try:
        flint.ctx.prec = HP_BITS
        (vals,) = hp_eval(f, centre)
        G0, GR, HB = vals[0], vals[1:1 + p], vals[1 + p:]
        Lb = flint.arb_mat([[float(a) for a in row] for row in np.asarray(L, float)])
        S = flint.arb_mat([[float(a) for a in row] for row in np.asarray(covariance, float)])
        try:
            K = Lb.transpose() * S.inv() * Lb
        except ZeroDivisionError:
            return False
        Hb = flint.arb_mat([[HB[i + j * p] for j in range(p)] for i in range(p)])
        HwB = Lb.transpose() * Hb * Lb
        gwB = Lb.transpose() * flint.arb_mat([[a] for a in GR])
        lb = flint.arb(float(lam))
        n = p + 1
        Mv = [None] * (n * n)
        for i in range(p):
            for j in range(p):
                Mv[i + j * n] = lb * K[i, j] - HwB[i, j] / 2
            Mv[i + p * n] = Mv[p + i * n] = -gwB[i, 0] / 2
        Mv[p + p * n] = -G0 - lb * flint.arb(float(r2))
        return bool(interval_matrix_pd(Mv, n, 0.0))
    finally:
        flint.ctx.prec = old


def _info(region, name, route):
    return {"variable": name, "level": region.level, "parameters": len(region.centre), "radius2": region.radius2,
            "route": route}


def s_procedure(claim, g, beta, region, name):
    """The S-procedure proof of ``g(beta) <= 0`` (``< 0``) over the ellipsoid for ``g`` quadratic in ``beta``
    alone (module docstring): a proven :class:`Verdict`, a confirmed counterexample, or None."""
    import cvxpy as cp

    f = quadratic_parts(claim, g, beta)
    if f is None:
        return None
    p = len(region.centre)
    vals = np.asarray(f(region.centre), float).ravel()
    g0, gr, Hm = float(vals[0]), vals[1:1 + p], vals[1 + p:].reshape(p, p, order="F")
    L, r2 = region.factor(), ell.radius2_upper(region.level, p)
    Hw, gw = L.T @ Hm @ L, L.T @ gr
    lam, t = cp.Variable(nonneg=True), cp.Variable()
    scale = max(1.0, abs(g0), float(np.max(np.abs(Hw))), float(np.max(np.abs(gw))))
    Mx = cp.bmat([[lam * np.eye(p) - 0.5 * Hw / scale, -0.5 * gw[:, None] / scale],
                  [-0.5 * gw[None, :] / scale, cp.reshape(-g0 / scale - lam * r2, (1, 1), order="F")]])
    prob = cp.Problem(cp.Maximize(t), [0.5 * (Mx + Mx.T) >> t * np.eye(p + 1), t <= 1])
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return None
    if prob.status not in ("optimal", "optimal_inaccurate") or t.value is None:
        return None
    if t.value <= 0:  # no multiplier: the S-lemma is lossless, so look for the maximiser (a counterexample)
        return _quadratic_counterexample(claim, beta, region, name, g0, Hw, gw, L)
    lam_v = float(lam.value) * scale
    if not s_procedure_check(f, region.centre, region.covariance, r2, L, lam_v):
        return None
    route = ("S-procedure: lambda >= 0 with -g + lambda (d^T Sigma^-1 d - chi2) positive definite, checked in ball "
             "arithmetic")
    cert = {"method": "region-s-procedure", "data": {**_info(region, name, route), "region": ell.record(region, r2),
                                                      "lambda": lam_v, "congruence": [[float(a) for a in row] for row in L],
                                                      "sdp_margin": float(t.value) * scale}}
    ev = {"region": _info(region, name, route), "lambda": lam_v}
    return Verdict("holds", "region+s-procedure", ev, proven=True, certificate=cert)


def _trust_region_max(g0, H, b, r2):
    """``y`` maximising ``g0 + b^T y + y^T H y / 2`` over ``|y|^2 <= r2`` (eigenvalues and a bisection on the multiplier)."""
    w, Q = np.linalg.eigh(0.5 * (H + H.T))
    c = Q.T @ b
    r = np.sqrt(r2)
    if w[-1] < 0:
        y = -c / w
        if y @ y <= r2:
            return Q @ y
    lo = max(w[-1], 0.0) + 1e-15 * max(1.0, abs(w[-1]))
    if np.all(np.abs(c[w >= w[-1] - 1e-12 * max(1.0, abs(w[-1]))]) < 1e-300):  # the hard case: the top eigenvector
        y = c / np.where(w < w[-1], w[-1] - w, np.inf)
        extra = max(r2 - y @ y, 0.0)
        y[-1] += np.sqrt(extra)
        return Q @ y
    hi = lo + np.linalg.norm(c) / r + abs(w[-1]) + 1.0
    for _ in range(200):  # |c / (mu - w)| decreases in mu > w_max
        mu = 0.5 * (lo + hi)
        y = c / (mu - w)
        lo, hi = (mu, hi) if y @ y > r2 else (lo, mu)
    return Q @ (c / (hi - w))


def _quadratic_counterexample(claim, beta, region, name, g0, Hw, gw, L):
    """The maximiser of a quadratic claim over the ellipsoid, confirmed as a counterexample, or None."""
    from .inequality import Inequality

    u = _trust_region_max(g0, Hw, gw, region.radius2)
    b = region.centre + (1 - INSIDE) * (L @ u)
    ok, m2 = inside_hp(region, b)
    if not ok:
        return None
    d = claim.domain
    pt = {v.name: [float(a) for a in b] for v in d.vars if ca.depends_on(v.sym, beta)}
    lhs, rhs, strict = claim_sides(claim)
    ce = recheck(Inequality(claim.id, claim.statement, lhs, rhs, d, strict=strict, tol=claim.tol), None, pt, residual=False)
    if ce is None:
        return None
    ce.update({"found_by": "region", "mahalanobis2": m2, "radius2": region.radius2, "robot": robot_of(region, b)})
    ev = {"region": _info(region, name, "quadratic: no S-procedure multiplier; the maximiser over the ellipsoid "
                          "(trust-region subproblem) confirmed in ball arithmetic")}
    return Verdict("fails", "region", ev, ce)


def ellipsoid_search(claim, beta, region, name):
    """A counterexample of an inequality-like claim not affine in ``beta``, searched in whitened coordinates
    :math:`\\beta = \\hat\\beta + L u`, :math:`|u| \\le r` (seeded: directions on the sphere and inside it, and
    the maximisers :math:`\\pm r L^T e_j / |L^T e_j|` of each :math:`\\beta_j`; the best refined by Nelder-Mead),
    confirmed in ball arithmetic inside the ellipsoid: a ``fails`` :class:`Verdict`, or None (the claim then
    runs over the bounding box). The box fallback's own search samples the box, where the boundary points
    that maximise such a claim are rare."""
    from scipy.optimize import minimize

    from .inequality import Inequality

    sides = claim_sides(claim)
    if sides is None:
        return None
    lhs, rhs, strict = sides
    d = claim.domain
    f = ca.Function("g", [d.x], [ca.densify(ca.SX(lhs) - ca.SX(rhs))])
    rng = np.random.default_rng(claim.seed + 3)
    p, L, r = len(region.centre), region.factor(), np.sqrt(region.radius2) * (1 - 10 * INSIDE)
    m = max(4 * claim.samples, 200)
    V = rng.standard_normal((m, p))
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    V[m // 2:] *= rng.random((m - m // 2, 1)) ** (1.0 / p)
    T = L.T / np.maximum(np.linalg.norm(L.T, axis=0), 1e-300)  # column j: the direction maximising beta_j
    U = r * np.vstack([V, T.T, -T.T])
    slots = [(v, ca.depends_on(v.sym, beta)) for v in d.vars]

    def points(U, Y):
        cols = []
        for v, is_beta in slots:
            cols.append((region.centre[None, :] + U @ L.T) if is_beta else Y[v.name])
        return np.hstack(cols).T

    Y = {v.name: v.lo + rng.random((len(U), v.size)) * (v.hi - v.lo) for v, is_beta in slots if not is_beta}
    X = points(U, Y)
    vals = np.asarray(f.map(X.shape[1])(ca.DM(X))).ravel()
    vals = np.where(np.isfinite(vals), vals, -np.inf)
    proxy = Inequality(claim.id, claim.statement, lhs, rhs, d, strict=strict, tol=claim.tol)
    for k in np.argsort(-vals)[:3]:
        y0 = np.concatenate([Y[v.name][k] for v, is_beta in slots if not is_beta] + [U[k] / r])

        def unpack(z):
            u, ys, j = z[-p:], {}, 0
            for v, is_beta in slots:
                if not is_beta:
                    ys[v.name] = np.clip(z[j:j + v.size], v.lo, v.hi)[None, :]
                    j += v.size
            n = np.linalg.norm(u)
            return (r * u / n if n > 1 else r * u)[None, :], ys

        res = minimize(lambda z: -float(f(ca.DM(points(*unpack(z))))), y0, method="Nelder-Mead",
                       options={"maxiter": 200 * len(y0), "xatol": 1e-12, "fatol": 1e-15})
        for z in (res.x, y0):
            u, ys = unpack(z)
            b = region.centre + (L @ u[0])
            ok, m2 = inside_hp(region, b)
            if not ok:
                continue
            pt = d.point(points(u, ys)[:, 0])
            ce = recheck(proxy, None, pt, residual=False)
            if ce is not None:
                ce.update({"found_by": "region", "mahalanobis2": m2, "radius2": region.radius2, "robot": robot_of(region, b)})
                ev = {"region": _info(region, name, "not affine in beta: a counterexample searched in the ellipsoid's "
                                      "whitened coordinates, confirmed in ball arithmetic")}
                return Verdict("fails", "region", ev, ce)
    return None
