"""The inequality claim: ``lhs <= rhs`` (or ``<``) on a domain (:class:`Inequality`)."""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from . import certify as cert
from .base import BB_MAX_DIM, Claim
from .conclude import conclude, ipopt_constraints, recheck, relative_violation
from .domain import Domain, Var
from .engine import evaluate, maximise
from .autoquad import try_detected
from .verdict import Verdict
from .via import compose_via
from .zero import prove_zero

__all__ = ["Inequality"]


class Inequality(Claim):
    """``lhs <= rhs`` (``lhs < rhs`` with ``strict=True``) for every point of the domain.

    ``via=Reduction(z, w, form)`` (:mod:`.reduction`) proves it by composition:
    ``lhs - rhs = form(z(x))`` identically and ``form <= 0`` on a box enclosing ``z``, in the
    variables ``w``; ``via=Quadratic(z, P)`` (non-strict) with ``lhs - rhs = -z^T P z``.
    Without ``via=``, a claim the other routes leave unproven is tried as a quadratic form
    ``rhs - lhs = x_S^T P x_S`` detected automatically (:mod:`.autoquad`).
    """

    kind = "inequality"
    #: Try the automatic quadratic-form composition (:mod:`.autoquad`) when the other routes
    #: did not prove the claim (a Lyapunov step with an explicit ``via=`` turns it off).
    detect_quadratic = True

    def __init__(self, id, statement, lhs, rhs, domain=None, reading="", strict=False, via=None, **kw):
        super().__init__(id, statement, domain, reading, **kw)
        self.lhs, self.rhs, self.strict = ca.SX(lhs), ca.SX(rhs), strict
        self.via = via
        if self.lhs.numel() != 1 or self.rhs.numel() != 1:
            raise WorkbenchError(f"claim {id}: an inequality compares scalars")

    def _gexpr(self, strict=None):
        """``g <= 0`` (``< 0`` if strict) is the claim with its tolerance."""
        l, r = self.lhs, self.rhs
        strict = self.strict if strict is None else strict
        if strict:
            return l - r  # a strict claim is proven with sup (l - r) < 0, no slack
        return l - r - self.tol * (1 + ca.fabs(l) + ca.fabs(r))

    def interval_leaf_test(self, strict=False):
        import flint

        g = ca.Function("g", [self.domain.x], [self._gexpr()], ["x"], ["g"])
        be = cert.ArbBackend(cert.BB_BITS)

        def leaf(box):
            (vals,) = cert.walk(g, [box], be)
            v = vals[0]
            return bool(v.is_finite() and ((v.upper() < 0) if strict else (v.upper() <= 0)))

        del flint
        return leaf

    def _interval(self):
        """Interval branch-and-bound: (verdict or None, note)."""
        d = self.domain
        frozen = cert.split_mask(self._gexpr(), d)
        if d.nx - len(frozen) > BB_MAX_DIM:
            return None, f"interval branch-and-bound not tried ({d.nx - len(frozen)} > {BB_MAX_DIM} variables)"
        try:
            g = ca.Function("g", [d.x], [self._gexpr()], ["x"], ["g"])
            cert.walk(g, [[cert.arb_of(0.5 * (a + b)) for a, b in zip(d.lo, d.hi)]], cert.ArbBackend(cert.BB_BITS))
        except cert.Unsupported as exc:
            return None, f"interval arithmetic unsupported ({exc})"

        def refute(xm):
            return recheck(self, None, d.point(xm), residual=False)

        if d.nx == 0:
            status, data = ("proven", None) if self.interval_leaf_test(self.strict)([]) else ("open", "ball evaluation undecided")
            if status == "proven":
                import base64
                import zlib

                data = {"method": "interval", "data": {"boxes": 1, "leaves": 1, "excluded": 0, "max_depth": 0, "strict": bool(self.strict), "precision_bits": cert.BB_BITS, "tree_zlib_b64": base64.b64encode(zlib.compress(b"0")).decode(), "recipe": "constants: one ball evaluation"}}
            else:
                ce = refute(np.zeros(0))
                if ce is not None:
                    status, data = "refuted", ce
        else:
            status, data = cert.interval_prove(g, d, strict=self.strict, budget=self.budget, refute=refute, frozen=frozen)
        if status == "proven":
            return Verdict("holds", "interval", {"interval": {k: v for k, v in data["data"].items() if k != "tree_zlib_b64"}}, proven=True, certificate=data), ""
        if status == "refuted":
            data["found_by"] = "interval"
            return Verdict("fails", "interval", {"note": "violation found by the interval branch-and-bound, confirmed in ball arithmetic"}, data), ""
        return None, data

    def _evaluate(self):
        note = None
        if self.via is not None and self.prove:
            v, note = compose_via(self)
            if v is not None:
                return v
        v = self._evaluate_routes()
        if self.prove and v.verdict != "fails" and not v.proven and self.domain.nx and not self.domain.constraints:
            from .lift import try_lifted  # guarded norms as lifted variables

            w, why = try_lifted(self)
            if w is not None:
                return w
            if why != "no square root":
                v.evidence["lifted_norms"] = why
        if self.via is None and self.prove and self.detect_quadratic and v.verdict != "fails" and not v.proven and self.domain.nx:
            w, why = try_detected(self)
            if w is not None:
                return _with_other_routes(w, v)
            if why:
                v.evidence["detected_quadratic"] = why
            if not self.strict:  # a quadratic form with variable coefficients (.paramquad)
                from .paramquad import try_parametric

                w, why = try_parametric(self)
                if w is not None:
                    return _with_other_routes(w, v)
                if why:
                    v.evidence["parametric_quadratic"] = why
        if note:
            v.evidence["composition"] = note
            if v.verdict == "holds" and not v.proven:
                v.evidence["not_proven"] = f"{note}; {v.evidence.get('not_proven', '')}"
        return v

    def _evaluate_routes(self):
        d = self.domain
        self.check_free(self.lhs, self.rhs)
        ev = {}
        f = self._fun(self.lhs, self.rhs)
        X = d.samples(self.samples, self.seed)
        L, R = evaluate(f, X)
        score = relative_violation(L, R)
        gross = bool(np.any(np.isfinite(score) & (score > 1e3 * self.tol + 1e-6)))
        if not self.strict and self.prove and d.nx and not gross:
            ok, how, c = prove_zero(self.lhs - self.rhs, d, min(self.budget, 1.0), seed=self.seed)
            if ok:
                return Verdict("holds", "symbolic", {"exact": f"lhs - rhs = 0 ({how})"}, proven=True, certificate=c)
        notes = []
        if gross:
            notes.append("violations far above the tolerance at samples: proof search skipped")
        elif self.prove:
            if d.punctures:
                v, note = self._homogeneous()
                if v is not None:
                    return v
                notes.append(note)
            else:
                if not self.strict:
                    ok, c = cert.sos_nonneg(self.rhs - self.lhs, d)
                    if ok:
                        return Verdict("holds", "sos", {"sos": f"Gram matrix {len(c['data']['basis'])} x {len(c['data']['basis'])}, exact"}, proven=True, certificate=c)
                    sos_note = c
                v, note = self._interval()
                if v is not None:
                    return v
                notes.append(note + ("; " + sos_note if not self.strict else ""))
        finite = np.isfinite(score)
        ev["samples"] = int(X.shape[1])
        if notes:
            ev["not_proven"] = "; ".join(n for n in notes if n)
        if d.nx and finite.any() and self.starts > 0:
            g, lbg, ubg = ipopt_constraints(d)
            ends = maximise(d.x, self.lhs - self.rhs, d.lo, d.hi, self._starts(X, np.where(finite, score, -np.inf)), g=g, lbg=lbg, ubg=ubg, cache=self._cache("ipopt"))
            ev["ipopt_starts"] = len(ends)
            if ends:
                Xe = np.array([e for e, _ in ends]).T
                Xe = Xe[:, d.inside(Xe)] if (d.constraints or d.punctures) else Xe
                Le, Re = evaluate(f, Xe)
                X, L, R = np.hstack([X, Xe]), np.hstack([L, Le]), np.hstack([R, Re])
                score = relative_violation(L, R)
                finite = np.isfinite(score)
        return conclude(self, f, X, L, R, score, finite, ev, residual=False)

    # "strict except at z = 0" by homogeneity -------------------------------
    def _homogeneous(self):
        """For a punctured domain: if ``lhs - rhs`` is homogeneous in the punctured ``z``
        (:math:`g(t z) = t^k g(z)`, checked on the exact rational-function form), the claim
        on the box minus ``z = 0`` is the claim on the faces of the ``z``-box, proven there by
        interval branch-and-bound (every face must pass)."""
        d = self.domain
        if len(d.punctures) != 1:
            return None, "homogeneity route handles one puncture"
        _, z, p = d.punctures[0]
        if np.any(p != 0):
            return None, "homogeneity route needs the puncture at 0"
        idx = _indices_of(d, z)
        if idx is None:
            return None, "punctured vector is not made of domain variables"
        lo, hi = d.lo, d.hi
        if not (np.all(lo[idx] < 0) and np.all(hi[idx] > 0)):
            return None, "0 must be interior to the punctured variables' box"
        k = _homogeneous_degree(self.lhs - self.rhs, d, idx, self.budget)
        if k is None:
            return None, "lhs - rhs not shown homogeneous in the punctured variables"
        certs = []
        for j in idx:
            for side in (0, 1):
                fd = _face_domain(d, j, side)
                sub = Inequality(self.id, self.statement, self.lhs, self.rhs, fd, strict=self.strict, tol=0.0 if self.strict else self.tol, budget=self.budget, samples=50, starts=0)
                sub.domain = fd
                v, note = sub._interval()
                if v is None:
                    return None, f"face {j}/{side}: {note}"
                if v.verdict == "fails":
                    v.evidence["note"] = "violation on a face of the punctured variables' box"
                    return v, ""
                certs.append({"face": [int(j), side], "certificate": v.certificate})
        c = {"method": "homogeneity+interval", "data": {"degree": k, "variables": [_flat_name(d, j) for j in idx], "faces": certs}}
        return Verdict("holds", "homogeneity+interval", {"homogeneity": f"lhs - rhs homogeneous of degree {k} in the punctured variables; proven on the {len(certs)} faces"}, proven=True, certificate=c), ""

    def recheck_homogeneous(self, c):
        d = self.domain
        _, z, _ = d.punctures[0]
        idx = _indices_of(d, z)
        if _homogeneous_degree(self.lhs - self.rhs, d, idx, 60.0) != c["data"]["degree"]:
            return False
        for item in c["data"]["faces"]:
            j, side = item["face"]
            fd = _face_domain(d, j, side)
            sub = Inequality(self.id, self.statement, self.lhs, self.rhs, fd, strict=self.strict, tol=0.0 if self.strict else self.tol)
            if not cert.verify_certificate(sub, item["certificate"]):
                return False
        return len(c["data"]["faces"]) == 2 * len(idx)


def _flat_name(d, j):
    k = 0
    for v in d.vars:
        if j < k + v.size:
            return v.name if v.size == 1 else f"{v.name}[{j - k}]"
        k += v.size
    return str(j)


def _indices_of(d, z):
    """Flat indices of the entries of ``z`` among the domain's variables (None if not plain symbols)."""
    names = []
    for v in d.vars:
        names += [str(v.sym[i]) for i in range(v.size)]
    out = []
    for i in range(z.numel()):
        e = z[i]
        if not e.is_symbolic():
            return None
        try:
            out.append(names.index(str(e)))
        except ValueError:
            return None
    return out


def _homogeneous_degree(expr, d, idx, budget):
    """Degree ``k`` if ``expr`` is a ratio of polynomials homogeneous in the variables ``idx``."""
    f = ca.Function("h", [d.x], [ca.densify(ca.vec(ca.SX(expr)))], ["x"], ["h"])
    try:
        be = cert.PolyBackend(d.nx, cert.count_nonpoly(f) + 1)
        (vals,) = cert.walk(f, [be.inputs()], be)
    except cert.Unsupported:
        return None
    if be.used_trig & set(idx):
        return None  # trig of a punctured variable breaks homogeneity
    for key in be.atoms:
        # an atom of the punctured variables could hide them
        if any(f"x{j}" in str(a) for j in idx for a in key[1:]):
            return None
    (N, D) = vals[0]
    off = be.natoms + 2 * be.nin

    def degs(P):
        return {sum(m[off + j] for j in idx) for m in P.monoms()}

    dn, dd = degs(be.reduce(N)), degs(D)
    if len(dn) != 1 or len(dd) != 1:
        return None
    return int(dn.pop()) - int(dd.pop())


def _face_domain(d, j, side):
    """A copy of ``d`` with flat variable ``j`` fixed at its lower (0) or upper (1) bound."""
    fd = Domain(d.description + f" (face {j}/{side})")
    fd.vars = []
    for v in d.vars:
        fd.vars.append(Var(v.name, v.sym, v.lo.copy(), v.hi.copy()))
    k = 0
    for v in fd.vars:
        if j < k + v.size:
            b = v.lo[j - k] if side == 0 else v.hi[j - k]
            v.lo[j - k] = v.hi[j - k] = b
            break
        k += v.size
    fd.params = d.params
    fd.constraints = list(d.constraints)
    return fd


def _with_other_routes(w, v):
    """The verdict ``w`` of a later route, with what stopped the earlier routes of ``v`` as its ``other_routes``."""
    if v.evidence.get("not_proven"):
        w.evidence["other_routes"] = v.evidence["not_proven"]
    return w
