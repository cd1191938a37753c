r"""Claims over an identified region: the base parameters in their confidence ellipsoid.

A domain with :meth:`~workbench.claims.domain.Domain.region` holds a variable :math:`\beta` in
:math:`E = \{\beta : (\beta - \hat\beta)^T \Sigma^{-1} (\beta - \hat\beta) \le \chi^2\}`. The
dynamics are linear in :math:`\beta` (:mod:`workbench.ident.region_model`), so most claims are
**affine in** :math:`\beta` for fixed other variables :math:`y`:
:math:`g(y, \beta) = g(y, \hat\beta) + c(y)^T (\beta - \hat\beta)` (checked symbolically:
:math:`c = \partial g / \partial \beta` does not depend on :math:`\beta`). Over the ellipsoid
its maximum is exact,

.. math::

    \max_{\beta \in E} g(y, \beta) = g(y, \hat\beta) + \sqrt{\chi^2\, c(y)^T \Sigma\, c(y)},

attained at :math:`\beta^* = \hat\beta + \sqrt{\chi^2}\, \Sigma c / \sqrt{c^T \Sigma c}`. So

- an **inequality** ``lhs <= rhs`` (or ``<``; also a Lyapunov step's ``Vdot <= printed``) becomes
  the claim :math:`h(y) = g(y, \hat\beta) + \sqrt{\chi^2 c^T \Sigma c} \le 0` over the other
  variables alone, proven or refuted by the engine's own routes (interval branch-and-bound in
  ball arithmetic, sampling and IPOPT): an exact reduction, however many base parameters;
- a **definiteness** claim ``P(y, beta)`` positive definite is, for every direction ``v``, the
  inequality :math:`-v^T P(y, \hat\beta) v + \sqrt{\chi^2 c_v^T \Sigma c_v} < 0`
  (:math:`c_v = \partial (v^T P v) / \partial \beta`); by homogeneity in ``v`` it is proven on the
  faces ``v_k = 1`` of the unit box (``v -> -v`` covers the others), one sub-claim per face.

A counterexample of the reduced claim at :math:`y^*` gives :math:`\beta^*` (pulled inside by a
relative :data:`INSIDE` of the radius); the original claim is then confirmed violated at
:math:`(y^*, \beta^*)` in 200-bit ball arithmetic, :math:`\beta^*` is checked inside the
ellipsoid in 50-digit arithmetic (mpmath), and the counterexample carries the robot
:math:`\beta^*` stands for (:mod:`workbench.ident.draws`: its consistent standard parameters and
URDF, or the note that no consistent robot has them). Unconfirmed: ``"inconclusive"``. A strict
claim whose reduced supremum is 0 is never proven (the reduced claim's strict rules).

A claim **quadratic** in :math:`\beta` with no other variable, :math:`g = g_0 + \nabla g_0^T d +
\frac12 d^T H d` (:math:`d = \beta - \hat\beta`), is proven by the S-procedure (lossless for one
ellipsoid): some :math:`\lambda \ge 0` makes :math:`-g + \lambda (d^T \Sigma^{-1} d - \chi^2)`
a positive definite form in :math:`(d, 1)`. Clarabel (cvxpy) finds :math:`\lambda` in whitened
coordinates; the matrix is then checked positive definite in ball arithmetic (its entries, and
:math:`\Sigma^{-1}`, as 200-bit balls; :func:`workbench.claims.interval.interval_matrix_pd`).
Not proven: the claim falls back as below (which may find a counterexample).

Claims **not affine** in :math:`\beta` fall back to the engine's routes over the ellipsoid's
bounding box with the ellipsoid as a constraint (sound, as the box contains the ellipsoid;
interval branch-and-bound only up to :data:`workbench.claims.base.BB_MAX_DIM` variables).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .base import DOMAIN_ROUTES, claim_sides
from .conclude import recheck
from .domain import Domain, Var
from .verdict import Verdict

__all__ = ["INSIDE", "over_region", "support_expression", "reduced_domain", "region_point", "robot_of"]

#: A counterexample's beta is pulled this far (relative to the radius) inside the ellipsoid.
INSIDE = 1e-12


def support_expression(g, beta, region):
    """``(h, c)``: :math:`h = g(\\hat\\beta) + \\sqrt{\\chi^2 c^T \\Sigma c}` (the exact maximum over the
    ellipsoid) and :math:`c = \\partial g/\\partial \\beta`, or None if ``g`` is not affine in ``beta``."""
    g = ca.SX(g)
    c = ca.jacobian(g, beta)
    if ca.depends_on(c, beta):
        return None
    g0 = ca.substitute(g, beta, ca.DM(region.centre))
    L, e = _whitening(region)
    w = ca.mtimes(ca.DM(L.T), c.T)
    q = ca.sumsqr(w) + e * ca.sumsqr(c)  # >= c^T Sigma c (rigorously: _whitening)
    return g0 + ca.sqrt(region.radius2 * q), c


def _whitening(region):
    r"""``(L, e)`` with :math:`c^T \Sigma c \le \lVert L^T c\rVert^2 + e \lVert c\rVert^2` for every ``c``.

    ``L`` is the float symmetric square root; ``e`` bounds :math:`\lambda_{max}(\Sigma - L L^T)` by the
    row sums of the float residual plus the rounding bound of computing it (``(p + 2) u |L| |L|^T``,
    doubled). Interval arithmetic on the whitened form does not suffer the cancellations of a
    correlated :math:`\Sigma` (the reason it is used)."""
    S = 0.5 * (region.covariance + region.covariance.T)
    L = region.factor()
    p = S.shape[0]
    E = S - L @ L.T
    A = np.abs(L) @ np.abs(L).T
    gamma = 2.0 * (p + 2) * np.finfo(float).eps
    e = float(np.max(np.sum(np.abs(E) + gamma * (A + np.abs(S)), axis=1))) * (1 + 1e-6)
    return L, e


def reduced_domain(d, beta, note="base parameters eliminated by their exact maximum over the ellipsoid"):
    """The domain ``d`` without ``beta`` (its variable, and constraints and punctures that use it)."""
    out = Domain(f"{d.description} ({note})" if d.description else note)
    out.vars = [Var(v.name, v.sym, v.lo.copy(), v.hi.copy()) for v in d.vars if not ca.depends_on(v.sym, beta)]
    out.params = dict(d.params)
    out.constraints = [c for c in d.constraints if not ca.depends_on(c[1], beta)]
    out.punctures = [p for p in d.punctures if not ca.depends_on(p[1], beta)]
    return out


def region_point(region, c, sign=1.0):
    """:math:`\\beta^*` maximising ``sign * c^T beta`` over the ellipsoid, pulled inside by :data:`INSIDE`."""
    c = np.asarray(c, float).ravel() * sign
    Sc = region.covariance @ c
    q = float(c @ Sc)
    if q <= 0:
        return region.centre.copy()
    return region.centre + (1 - INSIDE) * np.sqrt(region.radius2) * Sc / np.sqrt(q)


def _inside_hp(region, beta):
    """``(beta - centre)^T Sigma^-1 (beta - centre) <= radius2`` in 50-digit arithmetic."""
    import mpmath as mp

    with mp.workdps(50):
        S = mp.matrix([[mp.mpf(float(a)) for a in row] for row in region.covariance])
        dlt = mp.matrix([mp.mpf(float(b)) - mp.mpf(float(c)) for b, c in zip(beta, region.centre)])
        m2 = (dlt.T * mp.lu_solve(S, dlt))[0]
        return bool(m2 <= mp.mpf(region.radius2)), float(m2)


def robot_of(region, beta):
    """The robot a base-parameter point stands for: ``{"consistent", "how", "standard", "urdf"}``."""
    from ..ident.consistent import identified_urdf
    from ..ident.draws import robot_map

    x, how = robot_map(region)(beta)
    if x is None:
        return {"consistent": False, "how": how, "standard": None, "urdf": None,
                "note": "no physically consistent robot has these base parameters"}
    return {"consistent": True, "how": how, "standard": dict(zip(region.columns.names, map(float, x))),
            "urdf": identified_urdf(region.robot, x, region.columns.terms)}


def _sub_claim(claim, id_suffix, h, domain, strict):
    from .inequality import Inequality

    sub = Inequality(f"{claim.id}/{id_suffix}", claim.statement, h, 0, domain, strict=strict, samples=claim.samples,
                     starts=claim.starts, seed=claim.seed, tol=claim.tol, budget=claim.budget, prove=claim.prove)
    sub.detect_quadratic = False
    return sub.share_caches(claim)


def _evaluate_sub(claim, id_suffix, h, domain, strict, tol=None):
    """``(sub-claim, verdict)`` of ``h <= 0`` (``< 0`` if strict). A non-strict claim is first tried strictly
    (a proof of ``h < 0`` proves ``h <= 0``, and skips the identity routes, which have nothing to show for a
    support function); only if that is not proven is it evaluated as stated."""
    sub = _sub_claim(claim, id_suffix, h, domain, True)
    v = sub.evaluate()
    if strict or (v.verdict == "holds" and v.proven):
        return sub, v
    sub = _sub_claim(claim, id_suffix, h, domain, False)
    if tol is not None:
        sub.tol = tol
    try:
        return sub, sub.evaluate()
    except (OverflowError, RecursionError, ValueError) as exc:  # SymPy on the support function's constants
        return sub, Verdict("inconclusive", "region", {"note": f"reduced claim not decided ({type(exc).__name__})"})


def _info(region, name):
    return {"variable": name, "level": region.level, "parameters": len(region.centre), "radius2": region.radius2,
            "route": "exact maximum of an affine functional over the ellipsoid: g(beta0) + sqrt(chi2 c^T Sigma c)"}


def _counterexample(claim, sub, v, beta, region, c_fun, sign, lhs, rhs, strict, extra=None):
    """The original claim's counterexample from the reduced claim's (module docstring), or None."""
    from .inequality import Inequality

    d, sd = claim.domain, sub.domain
    ys = sd.flat(v.counterexample["point"]) if sd.nx else np.zeros(0)
    c = np.asarray(c_fun(ys), float).ravel()
    b = region_point(region, c, sign)
    pt = {}
    yp = sd.point(ys) if sd.nx else {}
    for var in d.vars:
        pt[var.name] = [float(a) for a in b] if ca.depends_on(var.sym, beta) else yp.get(var.name, float(var.lo[0]))
    ok, m2 = _inside_hp(region, b)
    if not ok:
        return None
    proxy = Inequality(claim.id, claim.statement, lhs, rhs, d, strict=strict, tol=claim.tol)
    ce = recheck(proxy, None, pt, residual=False)
    if ce is None:
        return None
    ce.update(extra or {})
    ce["found_by"] = "region"
    ce["mahalanobis2"], ce["radius2"] = m2, region.radius2
    ce["robot"] = robot_of(region, b)
    return ce


def _verdict_of(claim, subs, beta, region, name):
    ev = {"region": _info(region, name), "reduced": [s.evidence for _, s in subs]}
    if all(s.verdict == "holds" for _, s in subs):
        proven = all(s.proven for _, s in subs)
        methods = sorted({s.method for _, s in subs})
        cert = {"method": "region-support", "data": {"region": _info(region, name),
                                                      "reduced": [s.certificate for _, s in subs]}} if proven else None
        return Verdict("holds", "region+" + "+".join(methods), ev, proven=proven, certificate=cert)
    return None


def _inequality(claim, beta, region, name):
    sides = claim_sides(claim)
    if sides is None:
        return None
    lhs, rhs, strict = sides
    red = support_expression(ca.SX(lhs) - ca.SX(rhs), beta, region)
    if red is None:
        return s_procedure(claim, ca.SX(lhs) - ca.SX(rhs), beta, region, name)
    h, c = red
    sd = reduced_domain(claim.domain, beta)
    sub, v = _evaluate_sub(claim, "over-region", h, sd, strict)
    w = _verdict_of(claim, [(sub, v)], beta, region, name)
    if w is not None:
        return w
    ev = {"region": _info(region, name), "reduced": v.evidence}
    if v.verdict == "fails" and v.counterexample is not None:
        c_fun = ca.Function("c", [sd.x], [ca.densify(c)])
        ce = _counterexample(claim, sub, v, beta, region, lambda y: c_fun(ca.DM(np.reshape(y, (-1, 1)))), 1.0, lhs, rhs,
                             strict)
        if ce is not None:
            return Verdict("fails", "region", ev, ce)
        ev["note"] = "the reduced claim fails but no violation inside the ellipsoid was confirmed in ball arithmetic"
    return Verdict("inconclusive" if v.verdict == "fails" else v.verdict, "region+" + v.method, ev, v.counterexample)


def s_procedure(claim, g, beta, region, name):
    """The S-procedure proof of ``g(beta) <= 0`` (``< 0``) over the ellipsoid for ``g`` quadratic in ``beta``
    alone (module docstring): a proven :class:`Verdict`, or None."""
    import cvxpy as cp
    import flint

    from . import certify as cert

    if reduced_domain(claim.domain, beta).nx:
        return None
    H = ca.hessian(g, beta)[0]
    if ca.depends_on(H, beta):
        return None
    f = ca.Function("quad", [beta], [ca.densify(g), ca.densify(ca.gradient(g, beta)), ca.densify(H)])
    g0, gr, Hm = (np.asarray(v, float) for v in f(region.centre))
    g0, gr = float(g0.ravel()[0]), gr.ravel()
    L, p, r2 = region.factor(), len(region.centre), region.radius2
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
        return _quadratic_counterexample(claim, g, beta, region, name, g0, Hw, gw, L)
    lam_v = float(lam.value) * scale
    old = flint.ctx.prec
    try:
        flint.ctx.prec = cert.HP_BITS
        (vals,) = cert.hp_eval(ca.Function("quad_all", [beta], [ca.vertcat(ca.densify(g), ca.densify(ca.gradient(g, beta)),
                                                                             ca.vec(ca.densify(H)))]), region.centre)
        G0, GR, HB = vals[0], vals[1:1 + p], vals[1 + p:]
        Lb = flint.arb_mat([[float(a) for a in row] for row in L])
        K = Lb.transpose() * flint.arb_mat([[float(a) for a in row] for row in region.covariance]).inv() * Lb
        Hb = flint.arb_mat([[HB[i + j * p] for j in range(p)] for i in range(p)])
        HwB = Lb.transpose() * Hb * Lb
        gwB = Lb.transpose() * flint.arb_mat([[a] for a in GR])
        lb = flint.arb(lam_v)
        n = p + 1
        Mv = [None] * (n * n)
        for i in range(p):
            for j in range(p):
                Mv[i + j * n] = lb * K[i, j] - HwB[i, j] / 2
            Mv[i + p * n] = Mv[p + i * n] = -gwB[i, 0] / 2
        Mv[p + p * n] = -G0 - lb * flint.arb(r2)
        ok = cert.interval_matrix_pd(Mv, n, 0.0)
    finally:
        flint.ctx.prec = old
    if not ok:
        return None
    cert_ = {"method": "region-s-procedure", "data": {"region": _info(region, name), "lambda": lam_v,
                                                       "sdp_margin": float(t.value) * scale}}
    ev = {"region": dict(_info(region, name), route="S-procedure: lambda >= 0 with -g + lambda (d^T Sigma^-1 d - chi2) "
                         "positive definite, checked in ball arithmetic"), "lambda": lam_v}
    return Verdict("holds", "region+s-procedure", ev, proven=True, certificate=cert_)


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


def _quadratic_counterexample(claim, g, beta, region, name, g0, Hw, gw, L):
    """The maximiser of a quadratic claim over the ellipsoid, confirmed as a counterexample, or None."""
    from .inequality import Inequality

    u = _trust_region_max(g0, Hw, gw, region.radius2)
    b = region.centre + (1 - INSIDE) * (L @ u)
    ok, m2 = _inside_hp(region, b)
    if not ok:
        return None
    d = claim.domain
    pt = {v.name: [float(a) for a in b] for v in d.vars if ca.depends_on(v.sym, beta)}
    lhs, rhs, strict = claim_sides(claim)
    ce = recheck(Inequality(claim.id, claim.statement, lhs, rhs, d, strict=strict, tol=claim.tol), None, pt, residual=False)
    if ce is None:
        return None
    ce.update({"found_by": "region", "mahalanobis2": m2, "radius2": region.radius2, "robot": robot_of(region, b)})
    ev = {"region": dict(_info(region, name), route="quadratic: no S-procedure multiplier; the maximiser over the "
                         "ellipsoid (trust-region subproblem) confirmed in ball arithmetic")}
    return Verdict("fails", "region", ev, ce)


def _definiteness(claim, beta, region, name):
    s, strict = claim.SENSES[claim.sense]
    P = 0.5 * (claim.P + claim.P.T)
    n = P.shape[0]
    if ca.depends_on(ca.jacobian(ca.vec(P), beta), beta):
        return None
    subs = []
    for k in range(n):
        sd = reduced_domain(claim.domain, beta, note=f"base parameters eliminated; direction v with v_{k + 1} = 1")
        free = sd.var(f"v_face{k + 1}", n - 1, -1.0, 1.0) if n > 1 else ca.SX(0, 1)
        vv = ca.vertcat(*[1 if j == k else free[j - (j > k)] for j in range(n)])
        quad = s * ca.mtimes(vv.T, ca.mtimes(P, vv))  # >= 0 claimed; g = -quad <= 0
        h, c = support_expression(-quad, beta, region)
        sub, v = _evaluate_sub(claim, f"over-region/v{k + 1}", h, sd, strict, tol=None if strict else claim.tol)
        subs.append((sub, v))
        if v.verdict == "fails" and v.counterexample is not None:
            ys = sd.flat(v.counterexample["point"])
            vf = ca.Function("v", [sd.x], [vv])
            u = np.asarray(vf(ys), float).ravel()
            u = u / np.linalg.norm(u)
            quad_u = s * ca.mtimes(ca.DM(u).T, ca.mtimes(P, ca.DM(u)))
            c_u = ca.Function("c", [sd.x], [ca.densify(ca.jacobian(-quad, beta))])
            ce = _counterexample(claim, sub, v, beta, region, lambda y: c_u(ca.DM(np.reshape(y, (-1, 1)))), 1.0, -quad_u, 0, strict,
                                 extra={"direction": [float(a) for a in u]})
            ev = {"region": _info(region, name), "reduced": v.evidence}
            if ce is not None:
                ce["lhs"], ce["rhs"] = -ce["lhs"] * s, 0.0
                return Verdict("fails", "region", ev, ce)
            ev["note"] = "the reduced claim fails but no violation inside the ellipsoid was confirmed in ball arithmetic"
            return Verdict("inconclusive", "region+" + v.method, ev)
        if v.verdict != "holds":
            return Verdict(v.verdict, "region+" + v.method, {"region": _info(region, name), "reduced": v.evidence})
    return _verdict_of(claim, subs, beta, region, name)


def over_region(claim):
    """The verdict of a claim whose domain has a region (module docstring), or None: not affine in the
    base parameters (the caller's routes then run over the bounding box with the ellipsoid as a constraint)."""
    d = claim.domain
    if len(d.regions) != 1:
        return None
    name, beta, region = d.regions[0]
    if getattr(claim, "kind", None) == "definiteness":
        return _definiteness(claim, beta, region, name)
    return _inequality(claim, beta, region, name)


DOMAIN_ROUTES["regions"] = over_region
