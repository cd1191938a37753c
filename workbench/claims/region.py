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

The reduced claim :math:`h = A + \sqrt{\chi^2 Q}` is tried first by the centred-form branch-and-bound
(:mod:`.centred`; the nominal-minus-identified differences it holds cancel there, not in the natural
interval), then by the engine's routes. Every proof keeps a certificate that records the region and
replays from its numbers (:mod:`.region_cert`); :math:`Q` uses only the columns of :math:`c` that are not
structurally zero, whitened by :math:`\Sigma_{SS}`.

A counterexample of the reduced claim at :math:`y^*` gives :math:`\beta^*` (pulled inside by a
relative :data:`INSIDE` of the radius); the original claim is then confirmed violated at
:math:`(y^*, \beta^*)` in 200-bit ball arithmetic, :math:`\beta^*` is checked inside the
ellipsoid in 50-digit arithmetic (mpmath), and the counterexample carries the robot
:math:`\beta^*` stands for (:mod:`workbench.ident.draws`: its consistent standard parameters and
URDF, or the note that no consistent robot has them). Unconfirmed: ``"inconclusive"``. A strict
claim whose reduced supremum is 0 is never proven (the reduced claim's strict rules).

A claim **quadratic** in :math:`\beta` with no other variable (:mod:`.region_quad`), :math:`g = g_0 + \nabla g_0^T d +
\frac12 d^T H d` (:math:`d = \beta - \hat\beta`), is proven by the S-procedure (lossless for one
ellipsoid): some :math:`\lambda \ge 0` makes :math:`-g + \lambda (d^T \Sigma^{-1} d - \chi^2)`
a positive definite form in :math:`(d, 1)`. Clarabel (cvxpy) finds :math:`\lambda` in whitened
coordinates; the matrix is then checked positive definite in ball arithmetic (its entries, and
:math:`\Sigma^{-1}`, as 200-bit balls; :func:`workbench.claims.interval.interval_matrix_pd`).
Not proven: the claim falls back as below (which may find a counterexample).

Claims **not affine** in :math:`\beta` fall back to the engine's routes over the ellipsoid's
bounding box with the ellipsoid as a constraint (sound: box and constraint are shown to contain the
ellipsoid, :mod:`.ellipsoid`; interval branch-and-bound only up to
:data:`workbench.claims.base.BB_MAX_DIM` variables); a proof's certificate is wrapped as
``region-box`` (:func:`over_box`).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .base import DOMAIN_ROUTES, DOMAIN_WRAPS, claim_sides
from .conclude import recheck
from . import ellipsoid as ell
from .region_points import INSIDE, inside_hp, reduced_domain, region_point, robot_of
from .verdict import Verdict

__all__ = ["INSIDE", "over_region", "over_box", "support_expression", "support_parts", "proof_data", "reduced_domain", "region_point", "robot_of",
           "inside_hp", "sub_claim", "inequality_reduction", "face_reduction"]



def support_expression(g, beta, region, white=None):
    """``(h, c)``: :math:`h = g(\\hat\\beta) + \\sqrt{\\chi^2 c^T \\Sigma c}` (the exact maximum over the
    ellipsoid) and :math:`c = \\partial g/\\partial \\beta`, or None if ``g`` is not affine in ``beta``
    (:func:`support_parts`)."""
    parts = support_parts(g, beta, region, white)
    if parts is None:
        return None
    A, Q, r2, c, _ = parts
    return A + ca.sqrt(r2 * Q), c


def support_parts(g, beta, region, white=None):
    """``(A, Q, r2, c, whitening)`` with :math:`h = A + \\sqrt{r^2 Q}` (:func:`support_expression`), or None if
    ``g`` is not affine in ``beta`` (or ``white`` does not fit it).

    ``A = g(centre)``; ``Q = ||L^T c_S||^2 + e ||c_S||^2`` bounds :math:`c^T \\Sigma c`, ``S`` the columns of ``c``
    that are not structurally zero, ``L`` a float square root of :math:`\\Sigma_{SS}` and ``e`` the ball-arithmetic
    bound of :math:`\\lambda_{max}(\\Sigma_{SS} - L L^T)` (:func:`.ellipsoid.whitening_covers`). Interval arithmetic
    on the whitened form does not suffer the cancellations of a correlated :math:`\\Sigma`. ``white`` is
    ``(centre, r2, whitening)`` from a certificate (its replay); by default the region's (:func:`proof_data`)."""
    g = ca.SX(g)
    c = ca.jacobian(g, beta)
    if ca.depends_on(c, beta):
        return None
    cols = sorted(set(int(j) for j in c.sparsity().get_col()))
    if white is None:
        centre, r2 = region.centre, ell.radius2_upper(region.level, len(region.centre))
        L, e = proof_data(region, tuple(cols))
    else:
        centre, r2, w = white
        if [int(j) for j in w.get("columns", [])] != cols:
            return None
        L, e = np.asarray(w.get("L"), float).reshape(len(cols), len(cols)), float(w.get("e", -1))
    cS = ca.horzcat(*[c[j] for j in cols]) if cols else ca.SX(1, 0)
    q = ca.sumsqr(ca.mtimes(ca.DM(L.T), cS.T)) + e * ca.sumsqr(cS) if cols else ca.SX(0)
    g0 = ca.substitute(g, beta, ca.DM(np.asarray(centre, float)))
    rec = {"columns": cols, "L": [[float(a) for a in row] for row in L], "e": float(e)}
    return g0, q, float(r2), c, rec


def proof_data(region, cols):
    """``(L, e)`` for the columns ``cols``: the symmetric square root of :math:`\\Sigma_{SS}` and the
    ball-arithmetic bound ``e`` of :math:`\\lambda_{max}(\\Sigma_{SS} - L L^T)` (cached on the region)."""
    def build():
        S = region.covariance[np.ix_(cols, cols)]
        w, V = np.linalg.eigh(0.5 * (S + S.T))
        L = (V * np.sqrt(np.maximum(w, 0.0))) @ V.T
        return L, ell.whitening(S, L)

    return region.cached(("claims.region.whitening", cols), build)


def sub_claim(claim, id_suffix, h, domain, strict):
    """The reduced claim ``h <= 0`` (``< 0``) of ``claim`` over ``domain`` (built alike by a proof and its replay)."""
    from .inequality import Inequality

    sub = Inequality(f"{claim.id}/{id_suffix}", claim.statement, h, 0, domain, strict=strict, samples=claim.samples,
                     starts=claim.starts, seed=claim.seed, tol=claim.tol, budget=claim.budget, prove=claim.prove)
    sub.detect_quadratic = False
    return sub.share_caches(claim)


def _evaluate_sub(claim, id_suffix, parts, domain, strict, tol=None):
    """``(sub-claim, verdict)`` of ``h <= 0`` (``< 0`` if strict), ``h = A + sqrt(r2 Q)`` from ``parts``.

    First the centred form (:mod:`.centred`) on ``h < 0`` (a proof of ``h < 0`` proves ``h <= 0``). Not
    proven: the reduced claim's own routes, a non-strict claim first strictly (which skips the identity
    routes, which have nothing to show for a support function), then as stated."""
    from .centred import centred_prove

    A, Q, r2 = parts[:3]
    h = A + ca.sqrt(r2 * Q)
    note = "no variable left"
    if domain.nx:
        status, data = centred_prove(A, Q, r2, domain, budget=claim.budget)
        if status == "proven":
            ev = {"interval": {k: x for k, x in data["data"].items() if k != "tree_zlib_b64"}}
            return sub_claim(claim, id_suffix, h, domain, True), Verdict("holds", "interval-centred", ev, proven=True,
                                                                         certificate=data)
        note = data if isinstance(data, str) else "a midpoint with h > 0, not confirmed (the other routes decide)"
        if status == "refuted":  # the midpoint, confirmed in ball arithmetic against the claim as stated
            sub = sub_claim(claim, id_suffix, h, domain, strict)
            if tol is not None:
                sub.tol = tol
            ce = recheck(sub, None, domain.point(np.asarray(data["point"], float)), residual=False)
            if ce is not None:
                ce["found_by"] = "interval-centred"
                return sub, Verdict("fails", "interval-centred", {"note": "violation at a box midpoint of the centred "
                                                                  "branch-and-bound, confirmed in ball arithmetic"}, ce)
    sub = sub_claim(claim, id_suffix, h, domain, True)
    v = sub.evaluate()
    if not (strict or (v.verdict == "holds" and v.proven)):
        sub = sub_claim(claim, id_suffix, h, domain, False)
        if tol is not None:
            sub.tol = tol
        try:
            v = sub.evaluate()
        except (OverflowError, RecursionError, ValueError) as exc:  # SymPy on the support function's constants
            v = Verdict("inconclusive", "region", {"note": f"reduced claim not decided ({type(exc).__name__})"})
    v.evidence.setdefault("centred", note)
    return sub, v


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


def _verdict_of(claim, subs, region, name, whitenings):
    """``holds`` if every reduced claim holds; its certificate (``region-support``) keeps the region and every
    reduced claim's strictness, whitening and certificate (replayed by :mod:`.region_cert`)."""
    ev = {"region": _info(region, name), "reduced": [s.evidence for _, s in subs]}
    if all(s.verdict == "holds" for _, s in subs):
        proven = all(s.proven for _, s in subs)
        methods = sorted({s.method for _, s in subs})
        cert = None
        if proven:
            r2 = ell.radius2_upper(region.level, len(region.centre))
            cert = {"method": "region-support", "data": {
                **_info(region, name), "region": ell.record(region, r2),
                "reduced": [{"strict": bool(sub.strict), "whitening": white, "certificate": s.certificate}
                            for (sub, s), white in zip(subs, whitenings)]}}
        return Verdict("holds", "region+" + "+".join(methods), ev, proven=proven, certificate=cert)
    return None


def inequality_reduction(claim, beta, region, white=None):
    """``(parts, reduced domain, lhs, rhs, strict)`` of an inequality-like claim affine in ``beta``
    (``parts`` of :func:`support_parts`), or None."""
    sides = claim_sides(claim)
    if sides is None:
        return None
    lhs, rhs, strict = sides
    parts = support_parts(ca.SX(lhs) - ca.SX(rhs), beta, region, white)
    if parts is None:
        return None
    return parts, reduced_domain(claim.domain, beta), lhs, rhs, strict


def _inequality(claim, beta, region, name):
    sides = claim_sides(claim)
    if sides is None:
        return None
    red = inequality_reduction(claim, beta, region)
    if red is None:
        from .region_quad import ellipsoid_search, s_procedure

        v = s_procedure(claim, ca.SX(sides[0]) - ca.SX(sides[1]), beta, region, name)
        return v if v is not None else ellipsoid_search(claim, beta, region, name)
    parts, sd, lhs, rhs, strict = red
    c = parts[3]
    sub, v = _evaluate_sub(claim, "over-region", parts, sd, strict)
    w = _verdict_of(claim, [(sub, v)], region, name, [parts[4]])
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
    """``(parts, reduced domain, v, s v^T P v)`` of a definiteness claim's face ``v_k = 1`` (module docstring;
    ``parts`` of :func:`support_parts`), or None."""
    s = claim.SENSES[claim.sense][0]
    P = 0.5 * (claim.P + claim.P.T)
    n = P.shape[0]
    if ca.depends_on(ca.jacobian(ca.vec(P), beta), beta):
        return None
    sd = reduced_domain(claim.domain, beta, note=f"base parameters eliminated; direction v with v_{k + 1} = 1")
    free = sd.var(f"v_face{k + 1}", n - 1, -1.0, 1.0) if n > 1 else ca.SX(0, 1)
    vv = ca.vertcat(*[1 if j == k else free[j - (j > k)] for j in range(n)])
    quad = s * ca.mtimes(vv.T, ca.mtimes(P, vv))  # >= 0 claimed; g = -quad <= 0
    parts = support_parts(-quad, beta, region, white)
    return None if parts is None else (parts, sd, vv, quad)


def _definiteness(claim, beta, region, name):
    s, strict = claim.SENSES[claim.sense]
    P = 0.5 * (claim.P + claim.P.T)
    n = P.shape[0]
    if ca.depends_on(ca.jacobian(ca.vec(P), beta), beta):
        return None
    subs, whitenings = [], []
    for k in range(n):
        parts, sd, vv, quad = face_reduction(claim, beta, region, k)
        sub, v = _evaluate_sub(claim, f"over-region/v{k + 1}", parts, sd, strict, tol=None if strict else claim.tol)
        subs.append((sub, v))
        whitenings.append(parts[4])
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
    return _verdict_of(claim, subs, region, name, whitenings)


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
