r"""Inequalities whose residual is a quadratic form with *variable* coefficients, detected without ``via=``.

:mod:`.autoquad` proves ``lhs <= rhs`` when :math:`r = \mathrm{rhs} - \mathrm{lhs} \equiv
x_S^T P x_S` with a constant ``P``. Many bounds (Young's inequality
:math:`e_1^T e_2 \le \tfrac{\lambda}{2} e_1^T e_1 + \tfrac{1}{2\lambda} e_2^T e_2` inside a
Lyapunov step) are a quadratic form in some variables :math:`x_S` whose matrix depends on the
others, :math:`r \equiv x_S^T P(y) x_S`. This module, tried after :mod:`.autoquad` on a
non-strict claim the other routes left unproven, proves it in two parts:

* **detection (floats, seeded)**: at two points of the box (``numpy.random.default_rng(claim.seed
  + 13)``) the third finite difference of ``r`` along each variable decides ``S``: the variables
  ``r`` depends on (first difference non-zero) and is at most quadratic in; ``r`` must be
  homogeneous of degree 2 in :math:`x_S` at both points (:math:`r(2x_S) = 4 r(x_S)`,
  :math:`r(0, y) = 0`); ``S`` neither empty nor all the variables (that is :mod:`.autoquad`'s);
* **P(y) by polarization** as SX: :math:`P_{ii} = r(e_i, y)`,
  :math:`P_{ij} = (r(e_i + e_j, y) - P_{ii} - P_{jj})/2`;
* **identity**: :math:`\mathrm{lhs} - \mathrm{rhs} + x_S^T P(y) x_S \equiv 0` by the identity
  routes (:func:`.quadratic.identity_part`; a wrong guess fails here);
* **P(y) PSD on the box**: every principal minor, exact (SymPy), identically 0 or with
  sign-definite factors on the box (:mod:`.minors`).

The certificate is a ``composition`` with ``data.route = "parametric-quadratic"``, the variables
of ``S``, the identity's certificate and the minors' certificate; :func:`verify_parametric`
rebuilds ``P(y)`` from the claim and the recorded ``S`` and replays both.
"""
from __future__ import annotations

from types import SimpleNamespace

import casadi as ca
import numpy as np

from .autoquad import flat_names
from .base import claim_sides

__all__ = ["try_parametric", "verify_parametric", "quadratic_variables"]

#: Relative size of the third difference read as 0, and of the homogeneity test.
RTOL = 1e-7


def quadratic_variables(claim):
    """``(S, note)``: the flat indices of the variables the residual is a quadratic form in
    (with coefficients in the others), or ``(None, why)``."""
    lhs, rhs, _ = claim_sides(claim)
    d = claim.domain
    fr = ca.Function("pq_r", [d.x], [ca.SX(rhs - lhs)])
    rng = np.random.default_rng(int(claim.seed) + 13)
    pts = [d.lo + rng.random(d.nx) * (d.hi - d.lo) for _ in range(2)]
    dep, cubic = set(), set()
    for p in pts:
        base = abs(float(fr(p))) + 1.0
        for i in range(d.nx):
            h = 0.25 * (d.hi[i] - d.lo[i])
            if h <= 0:
                continue
            v = []
            for k in range(4):
                q = p.copy()
                q[i] = d.lo[i] + (k / 3.0) * (d.hi[i] - d.lo[i])
                v.append(float(fr(q)))
            if not np.all(np.isfinite(v)):
                return None, "residual not finite at the test points"
            scale = base + max(abs(a) for a in v)
            if max(abs(a - v[0]) for a in v) > RTOL * scale:
                dep.add(i)
            if abs(v[3] - 3 * v[2] + 3 * v[1] - v[0]) > RTOL * scale:
                cubic.add(i)
    S = sorted(dep - cubic)
    if not S or len(S) == d.nx:
        return None, "no proper subset of quadratic variables"
    for p in pts:
        q0, q2 = p.copy(), p.copy()
        q0[S] = 0.0
        q2[S] = 2 * p[S]
        r1, r0, r2 = float(fr(p)), float(fr(q0)), float(fr(q2))
        if abs(r0) > RTOL * (1 + abs(r1)) or abs(r2 - 4 * r1) > RTOL * (abs(r2) + 4 * abs(r1) + 1e-300):
            return None, "not homogeneous of degree 2 in the candidate variables"
    return S, ""


def _form(claim, S):
    """``(x_S, P(y))`` with ``P`` by polarization of the residual (SX)."""
    lhs, rhs, _ = claim_sides(claim)
    d = claim.domain
    r = ca.SX(rhs - lhs)
    xs = ca.vertcat(*[d.x[i] for i in S])
    m = len(S)

    def at(ones):
        v = ca.DM.zeros(m)
        for a in ones:
            v[a] = 1
        return ca.substitute(r, xs, v)

    P = ca.SX(m, m)
    diag = [at([a]) for a in range(m)]
    for a in range(m):
        P[a, a] = diag[a]
        for b in range(a + 1, m):
            P[a, b] = P[b, a] = (at([a, b]) - diag[a] - diag[b]) / 2
    return xs, P


def _parts(claim, S):
    from .quadratic import identity_part

    xs, P = _form(claim, S)
    ident = identity_part(claim, ca.mtimes([xs.T, P, xs]))
    psd = SimpleNamespace(P=P, sense="psd", domain=claim.domain)  # what minors.prove_minors reads of a Definiteness
    return ident, psd


def try_parametric(claim):
    """``(Verdict or None, note)`` for a non-strict inequality-like ``claim``."""
    from .minors import prove_minors
    from .verdict import Verdict

    sides = claim_sides(claim)
    if sides is None or sides[2] or claim.domain.nx == 0:
        return None, ""
    S, why = quadratic_variables(claim)
    if S is None:
        return None, ""
    names = flat_names(claim.domain)
    ident, psd = _parts(claim, S)
    ok, mc = prove_minors(psd)
    if not ok:
        return None, f"quadratic form in {', '.join(names[i] for i in S)} with variable coefficients: P(y) not shown PSD ({mc})"
    iv = ident.evaluate()
    if not iv.proven:
        return None, f"quadratic form in {', '.join(names[i] for i in S)}: identity part not proven ({iv.label})"
    cert = {"method": "composition", "data": {"route": "parametric-quadratic", "variables": [names[i] for i in S], "seed": int(claim.seed) + 13,
                                                "identity": iv.certificate, "psd": mc,
                                                "statement": "rhs - lhs = x_S^T P(y) x_S (identity part) with P(y) PSD on the box (exact minors)"}}
    ev = {"composition": {"route": "parametric-quadratic", "variables": cert["data"]["variables"], "identity": iv.certificate["method"], "psd": "minors"}}
    return Verdict("holds", "composition", ev, proven=True, certificate=cert), ""


def verify_parametric(claim, cert, verify_certificate):
    """Rebuild ``P(y)`` for the recorded variables; replay the identity part and the minors."""
    from .minors import verify_minors

    data = cert.get("data", {})
    sides = claim_sides(claim)
    if sides is None or sides[2] or data.get("route") != "parametric-quadratic":
        return False
    names = flat_names(claim.domain)
    try:
        S = [names.index(n) for n in data["variables"]]
    except (ValueError, KeyError, TypeError):
        return False
    if not S or len(set(S)) != len(S):
        return False
    ident, psd = _parts(claim, S)
    return bool(verify_minors(psd, data.get("psd", {})) and verify_certificate(ident, data.get("identity")))
