"""The identity claim: ``lhs == rhs`` on a domain (:class:`Identity`)."""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from .base import Claim
from .conclude import conclude, ipopt_constraints, relative_residual
from .engine import evaluate, maximise
from .exact_model import prove_on_exact_model
from .verdict import Verdict
from .zero import prove_zero

__all__ = ["Identity"]


class Identity(Claim):
    """``lhs == rhs`` on the domain (matrices compared entrywise)."""

    kind = "identity"

    def __init__(self, id, statement, lhs, rhs, domain=None, reading="", exact=True, **kw):
        super().__init__(id, statement, domain, reading, **kw)
        lhs, rhs = ca.SX(lhs), ca.SX(rhs)
        if lhs.shape != rhs.shape:
            if lhs.numel() == rhs.numel():
                rhs = ca.reshape(rhs, lhs.shape[0], lhs.shape[1])
            else:
                raise WorkbenchError(f"claim {id}: lhs {lhs.shape} and rhs {rhs.shape} differ in shape")
        self.lhs, self.rhs, self.exact = lhs, rhs, exact

    def residual_expr(self):
        return self.lhs - self.rhs

    def exact_sides(self, rewrite):
        """``(lhs, rhs)`` rebuilt by ``rewrite`` (the exact model, :mod:`.exact_model`)."""
        return rewrite(self.lhs), rewrite(self.rhs)

    def _evaluate(self):
        d = self.domain
        self.check_free(self.lhs, self.rhs)
        r = self.lhs - self.rhs
        note, blocked = None, None
        f = self._fun(self.lhs, self.rhs)
        X = d.samples(self.samples, self.seed)
        L, R = evaluate(f, X)
        rel = relative_residual(L, R)
        # a residual far above the tolerance at a sample: no proof to look for (the
        # counterexample is confirmed in ball arithmetic below)
        gross = bool(np.any(np.isfinite(rel) & (rel > 1e3 * self.tol + 1e-6)))
        if self.prove and not gross:
            ok, how, c = prove_zero(r, d, self.budget, sympy=self.exact, seed=self.seed)
            if ok:
                ev = {"exact": how}
                if c.get("probabilistic"):
                    ev["proof_kind"] = "probabilistic (randomized identity test; error probability in the certificate)"
                if c.get("data", {}).get("point_box_variables"):
                    ev["for_every"] = ("formal identity in every variable, including the point-box variables "
                                       + ", ".join(c["data"]["point_box_variables"]) + " (any value, not only the nominal one)")
                return Verdict("holds", "symbolic", ev, proven=True, certificate=c)
            note = how
            ok, how, c = prove_on_exact_model(self, self.budget, self.seed)
            if ok:
                ev = {"exact": how, "proof_kind": "probabilistic (randomized identity test; error probability in the certificate)",
                      "exact_model": c["data"]["exact_model"]["statement"], "direct_route": note}
                if c["data"].get("point_box_variables"):
                    ev["for_every"] = ("formal identity in every variable, including the point-box variables "
                                       + ", ".join(c["data"]["point_box_variables"]) + " (any value, not only the nominal one)")
                return Verdict("holds", "symbolic", ev, proven=True, certificate=c)
            blocked = {"graph as built (identity test, polynomial reduction, SymPy)": note, "exact model": how}
            note = f"{note}; {how}"
        ev = {"samples": int(X.shape[1])}
        if note:
            ev["exact"] = note
            ev["not_proven"] = note
        if blocked:
            ev["blocked"] = blocked  # which operation blocked which method
        finite = np.isfinite(rel)
        if d.nx and finite.any() and self.starts > 0:
            l, rr = self.lhs, self.rhs
            obj = ca.sumsqr(l - rr) / (1 + ca.sumsqr(l) + ca.sumsqr(rr))
            g, lbg, ubg = ipopt_constraints(d)
            ends = maximise(d.x, obj, d.lo, d.hi, self._starts(X, np.where(finite, rel, -1)), g=g, lbg=lbg, ubg=ubg, cache=self._cache("ipopt"))
            ev["ipopt_starts"] = len(ends)
            if ends:
                Xe = np.array([e for e, _ in ends]).T
                Xe = Xe[:, d.inside(Xe)] if (d.constraints or d.punctures) else Xe
                Le, Re = evaluate(f, Xe)
                X = np.hstack([X, Xe])
                L, R = np.hstack([L, Le]), np.hstack([R, Re])
                rel = relative_residual(L, R)
                finite = np.isfinite(rel)
        return conclude(self, f, X, L, R, rel, finite, ev, residual=True)

