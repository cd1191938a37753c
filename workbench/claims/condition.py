"""A theorem's gain conditions at given gains (:class:`Cond`, :class:`Condition`)."""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from . import certify as cert
from .base import Claim
from .hurwitz import HurwitzMatrices, as_matrices, hurwitz_exact
from .inequality import Inequality
from .verdict import Verdict, json_float

__all__ = ["Cond", "Condition", "hurwitz_item"]


def hurwitz_item(c):
    """Decide ``Cond(..., hurwitz=A)`` exactly (:mod:`.hurwitz`): (item, counterexample or None, certificate or None).

    ``A`` is one constant matrix or a list of them (the claim's operating points); each is
    decided by its exact characteristic polynomial and the Liénard--Chipart conditions.
    """
    reading = "equivalent to: A is Hurwitz (exact characteristic polynomial, Lienard-Chipart conditions in rationals)"
    try:
        mats = as_matrices(c.hurwitz)
        recs = []
        for k, A in enumerate(mats):
            ok, rec = hurwitz_exact(A)
            recs.append(rec)
            if not ok:
                eig = np.linalg.eigvals(A)
                ce = {"point": {"matrix": k} if len(mats) > 1 else {}, "lhs": float(np.max(eig.real)), "rhs": 0.0, "condition": c.label,
                      "exact": {"violated": rec["violated"], "value": next(x["value_float"] for x in rec["conditions"] if x["label"] == rec["violated"]),
                                "reading": "a Lienard-Chipart condition is <= 0 exactly: A is not Hurwitz (the criterion is an equivalence)"},
                      "high_precision": {"bits": "exact (rationals)", "violated": rec["violated"]}, "found_by": "routh-hurwitz"}
                bad = cert.hurwitz_refute(A)
                if bad is not None:
                    ce["high_precision"]["eigenvalue_enclosure"] = bad
                item = {"condition": c.label, "op": c.op, "verdict": "fails", "method": "routh-hurwitz", "proven": False, "reading": reading, "counterexample": ce}
                return item, ce, None
    except ValueError as exc:
        return {"condition": c.label, "op": c.op, "verdict": "inconclusive", "method": "routh-hurwitz", "proven": False, "reading": reading, "note": str(exc)}, None, None
    item = {"condition": c.label, "op": c.op, "verdict": "holds", "method": "routh-hurwitz", "proven": True, "reading": reading, "matrices": len(mats)}
    if len(mats) > 1:
        item["scope"] = (f"proven exactly at each of the {len(mats)} matrices given (the claim's points); no interval version over a state box: "
                         "the Jacobian's entries (through M(q)^-1) would need an interval characteristic polynomial whose Hurwitz minors "
                         "(degree up to n^2/4 in the coefficients) lose their sign under interval overestimation")
    certificate = {"method": "routh-hurwitz", "data": {"matrices": recs, "statement": "every matrix: all Lienard-Chipart conditions > 0 exactly"}}
    return item, None, certificate


@dataclass
class Cond:
    """One condition ``lhs op rhs`` of a theorem.

    ``lhs``/``rhs`` are SX expressions on the claim's domain, floats, or callables
    returning ``(value, evidence_dict)`` (e.g. poles from python-control). ``op`` is one of
    ``> >= < <= >>``; ``>>`` ("much greater") is read as ``lhs >= factor * rhs``.
    """

    label: str
    lhs: object
    op: str
    rhs: object
    factor: float = 10.0
    #: optional matrix ``A`` (or a list of matrices: operating points): the condition is
    #: equivalent to "A is Hurwitz" (poles in the open left half-plane, or a positive definite
    #: Lyapunov solution); decided exactly (characteristic polynomial + Lienard-Chipart)
    hurwitz: object = None


class Condition(Claim):
    """A list of :class:`Cond` evaluated at given gains (or over a domain, e.g. ``t``)."""

    kind = "condition"

    def __init__(self, id, statement, conds, domain=None, reading="", **kw):
        super().__init__(id, statement, domain, reading, **kw)
        self.conds = conds
        for c in conds:
            if c.op not in (">", ">=", "<", "<=", ">>"):
                raise WorkbenchError(f"claim {id}: unknown operator {c.op!r}")

    def _sub(self, c, a, b):
        kw = dict(samples=self.samples, starts=self.starts, seed=self.seed, tol=self.tol, budget=self.budget, prove=self.prove)
        if c.op == ">":
            return Inequality(self.id, c.label, b, a, self.domain, strict=True, **kw)
        if c.op == ">=":
            return Inequality(self.id, c.label, b, a, self.domain, **kw)
        if c.op == "<":
            return Inequality(self.id, c.label, a, b, self.domain, strict=True, **kw)
        if c.op == "<=":
            return Inequality(self.id, c.label, a, b, self.domain, **kw)
        return Inequality(self.id, c.label, c.factor * b, a, self.domain, **kw)

    def item_claim(self, i):
        """The sub-claim that decides condition ``i`` (for :func:`certify.verify_certificate`)."""
        c = self.conds[i]
        if c.hurwitz is not None:
            return HurwitzMatrices(as_matrices(c.hurwitz))
        return self._sub(c, ca.SX(c.lhs), ca.SX(c.rhs))

    def _evaluate(self):
        items, first_fail, undefined = [], None, False
        extra, certs, unproven = {}, [], []
        for c in self.conds:
            lhs, rhs = c.lhs, c.rhs
            if callable(lhs):
                lhs, ev_l = lhs()
                extra[c.label + " (lhs)"] = ev_l
            if callable(rhs):
                rhs, ev_r = rhs()
                extra[c.label + " (rhs)"] = ev_r
            if c.hurwitz is not None:
                item, ce, cert_h = hurwitz_item(c)
                if ce is not None:
                    first_fail = first_fail or ce
                if item["verdict"] == "inconclusive":
                    undefined = True
                (certs if cert_h is not None else unproven).append(cert_h if cert_h is not None else c.label)
                items.append(item)
                continue
            a, b = ca.SX(lhs), ca.SX(rhs)
            if callable(c.lhs) or callable(c.rhs):
                unproven.append(f"{c.label}: computed by an external routine")
            sub = self._sub(c, a, b)
            v = sub.evaluate()
            item = {"condition": c.label, "op": c.op, "verdict": v.verdict, "method": v.method, "proven": v.proven}
            if c.op == ">>":
                item["reading"] = f"lhs >= {c.factor:g} * rhs"
            if self.domain.nx == 0:
                fa = ca.Function("c", [], [ca.densify(a), ca.densify(b)])()
                item["lhs"], item["rhs"] = float(fa["o0"]), float(fa["o1"])
            if v.counterexample is not None:
                ce = v.counterexample
                pt = ce["point"]
                fa = ca.Function("c", [self.domain.x], [ca.densify(a), ca.densify(b)])(ca.DM(self.domain.flat(pt)))
                ce = dict({"point": pt, "lhs": json_float(float(fa[0])), "rhs": json_float(float(fa[1])), "condition": c.label, "high_precision": ce.get("high_precision")},
                          **{k: ce[k] for k in ("exact", "proof") if k in ce})
                item["counterexample"] = ce
                if first_fail is None:
                    first_fail = ce
            if v.verdict == "inconclusive":
                undefined = True
            if v.proven and not (callable(c.lhs) or callable(c.rhs)):
                certs.append(v.certificate)
            elif v.verdict == "holds":
                unproven.append(c.label)
            items.append(item)
        ev = {"conditions": items}
        if extra:
            ev["computed"] = extra
        method = "evaluation" if self.domain.nx == 0 else "sampling+IPOPT"
        if first_fail is not None:
            return Verdict("fails", method, ev, first_fail)
        if undefined:
            return Verdict("inconclusive", method, ev)
        if not unproven:
            methods = sorted({c["method"] for c in certs})
            return Verdict("holds", "+".join(methods), ev, proven=True, certificate={"method": "items", "data": {"methods": methods, "certificates": certs}})
        ev["not_proven"] = "not proven: " + ", ".join(unproven)
        return Verdict("holds", method, ev)

