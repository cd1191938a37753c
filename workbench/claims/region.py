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

from .base import DOMAIN_ROUTES, DOMAIN_WRAPS, claim_sides
from .conclude import recheck
from . import ellipsoid as ell
from .region_points import INSIDE, inside_hp, reduced_domain, region_point, robot_of
from .verdict import Verdict

__all__ = ["INSIDE", "over_region", "over_box", "support_expression", "proof_data", "reduced_domain", "region_point", "robot_of",
           "inside_hp", "sub_claim", "inequality_reduction", "face_reduction"]



def support_expression(g, beta, region, white=None):
    """``(h, c)``: :math:`h = g(\\hat\\beta) + \\sqrt{\\chi^2 c^T \\Sigma c}` (the exact maximum over the
    ellipsoid) and :math:`c = \\partial g/\\partial \\beta`, or None if ``g`` is not affine in ``beta``.

    ``white`` is ``(centre, radius2, L, e)`` (default :func:`proof_data`): :math:`c^T \\Sigma c` is bounded by
    :math:`\\lVert L^T c\\rVert^2 + e \\lVert c\\rVert^2` (:func:`.ellipsoid.whitening_covers`); interval
    arithmetic on the whitened form does not suffer the cancellations of a correlated :math:`\\Sigma`."""
    centre, r2, L, e = proof_data(region) if white is None else white
    g = ca.SX(g)
    c = ca.jacobian(g, beta)
    if ca.depends_on(c, beta):
        return None
    g0 = ca.substitute(g, beta, ca.DM(np.asarray(centre, float)))
    w = ca.mtimes(ca.DM(np.asarray(L, float).T), c.T)
    q = ca.sumsqr(w) + float(e) * ca.sumsqr(c)
    return g0 + ca.sqrt(float(r2) * q), c


def proof_data(region):
    """``(centre, radius2, L, e)`` of a proof over ``region``: the radius covering the level
    (:func:`.ellipsoid.radius2_upper`), the symmetric square root ``L`` and the ball-arithmetic bound
    ``e`` of :math:`\\lambda_{max}(\\Sigma - L L^T)` (cached on the region)."""
    def build():
        L = region.factor()
        return (region.centre, ell.radius2_upper(region.level, len(region.centre)), L, ell.whitening(region.covariance, L))

    return region.cached("claims.region.proof_data", build)


def sub_claim(claim, id_suffix, h, domain, strict):
    """The reduced claim ``h <= 0`` (``< 0``) of ``claim`` over ``domain`` (built alike by a proof and its replay)."""
    from .inequality import Inequality

    sub = Inequality(f"{claim.id}/{id_suffix}", claim.statement, h, 0, domain, strict=strict, samples=claim.samples,
                     starts=claim.starts, seed=claim.seed, tol=claim.tol, budget=claim.budget, prove=claim.prove)
    sub.detect_quadratic = False
    return sub.share_caches(claim)


def _evaluate_sub(claim, id_suffix, h, domain, strict, tol=None):
    """``(sub-claim, verdict)`` of ``h <= 0`` (``< 0`` if strict). A non-strict claim is first tried strictly
    (a proof of ``h < 0`` proves ``h <= 0``, and skips the identity routes, which have nothing to show for a
    support function); only if that is not proven is it evaluated as stated."""
    sub = sub_claim(claim, id_suffix, h, domain, True)
    v = sub.evaluate()
    if strict or (v.verdict == "holds" and v.proven):
        return sub, v
    sub = sub_claim(claim, id_suffix, h, domain, False)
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
    ok, m2 = inside_hp(region, b)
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


def _verdict_of(claim, subs, region, name):
    """``holds`` if every reduced claim holds; its certificate (``region-support``) keeps the region, the
    whitening and every reduced claim's strictness and certificate (replayed by :mod:`.region_cert`)."""
    ev = {"region": _info(region, name), "reduced": [s.evidence for _, s in subs]}
    if all(s.verdict == "holds" for _, s in subs):
        proven = all(s.proven for _, s in subs)
        methods = sorted({s.method for _, s in subs})
        cert = None
        if proven:
            centre, r2, L, e = proof_data(region)
            cert = {"method": "region-support", "data": {
                **_info(region, name), "region": ell.record(region, r2),
                "whitening": {"L": [[float(a) for a in row] for row in L], "e": float(e)},
                "reduced": [{"strict": bool(sub.strict), "certificate": s.certificate} for sub, s in subs]}}
        return Verdict("holds", "region+" + "+".join(methods), ev, proven=proven, certificate=cert)
    return None


def inequality_reduction(claim, beta, region, white=None):
    """``(h, c, reduced domain, lhs, rhs, strict)`` of an inequality-like claim affine in ``beta``, or None."""
    sides = claim_sides(claim)
    if sides is None:
        return None
    lhs, rhs, strict = sides
    red = support_expression(ca.SX(lhs) - ca.SX(rhs), beta, region, white)
    if red is None:
        return None
    return red[0], red[1], reduced_domain(claim.domain, beta), lhs, rhs, strict


def _inequality(claim, beta, region, name):
    sides = claim_sides(claim)
    if sides is None:
        return None
    red = inequality_reduction(claim, beta, region)
    if red is None:
        from .region_quad import s_procedure

        return s_procedure(claim, ca.SX(sides[0]) - ca.SX(sides[1]), beta, region, name)
    h, c, sd, lhs, rhs, strict = red
    sub, v = _evaluate_sub(claim, "over-region", h, sd, strict)
    w = _verdict_of(claim, [(sub, v)], region, name)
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


def face_reduction(claim, beta, region, k, white=None):
    """``(h, reduced domain, v, s v^T P v)`` of a definiteness claim's face ``v_k = 1`` (module docstring), or None."""
    s = claim.SENSES[claim.sense][0]
    P = 0.5 * (claim.P + claim.P.T)
    n = P.shape[0]
    if ca.depends_on(ca.jacobian(ca.vec(P), beta), beta):
        return None
    sd = reduced_domain(claim.domain, beta, note=f"base parameters eliminated; direction v with v_{k + 1} = 1")
    free = sd.var(f"v_face{k + 1}", n - 1, -1.0, 1.0) if n > 1 else ca.SX(0, 1)
    vv = ca.vertcat(*[1 if j == k else free[j - (j > k)] for j in range(n)])
    quad = s * ca.mtimes(vv.T, ca.mtimes(P, vv))  # >= 0 claimed; g = -quad <= 0
    return support_expression(-quad, beta, region, white)[0], sd, vv, quad


def _definiteness(claim, beta, region, name):
    s, strict = claim.SENSES[claim.sense]
    P = 0.5 * (claim.P + claim.P.T)
    n = P.shape[0]
    if ca.depends_on(ca.jacobian(ca.vec(P), beta), beta):
        return None
    subs = []
    for k in range(n):
        h, sd, vv, quad = face_reduction(claim, beta, region, k)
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
    return _verdict_of(claim, subs, region, name)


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


def over_box(claim, v):
    """A verdict of the claim's own routes over the ellipsoid's bounding box (the ellipsoid a constraint):
    a proof's certificate is wrapped as ``region-box`` with the region, the constraint ``(index, P, h)`` and
    the box, so that its replay checks in ball arithmetic that box and constraint contain the ellipsoid."""
    d = claim.domain
    if not (v.proven and v.certificate) or len(d.regions) != 1 or d.regions[0][0] not in d.ellipsoids:
        return v
    name, beta, region = d.regions[0]
    idx, P, h = d.ellipsoids[name]
    var = next(x for x in d.vars if x.name == name)
    v.certificate = {"method": "region-box", "data": {
        "variable": name, "region": ell.record(region, ell.radius2_upper(region.level, len(region.centre))),
        "constraint": {"index": int(idx), "P": [[float(a) for a in row] for row in P], "hi": float(h)},
        "box": {"lo": [float(a) for a in var.lo], "hi": [float(a) for a in var.hi]},
        "inner": v.certificate}}
    v.evidence.setdefault("region", {**_info(region, name), "route": "the claim's own routes over the ellipsoid's "
                                     "bounding box, the ellipsoid a constraint (both shown to contain it)"})
    return v


DOMAIN_ROUTES["regions"] = over_region
DOMAIN_WRAPS["regions"] = over_box
