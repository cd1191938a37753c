"""The definiteness claim: a symmetric matrix (semi)definite on a domain (:class:`Definiteness`)."""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from . import certify as cert
from . import strict as zm
from .base import BB_MAX_DIM, Claim
from .engine import evaluate, maximise
from .ties import canonical_eigvec, rank
from .verdict import Verdict

#: Share of the budget of the first interval pass, before exact minors (:meth:`Definiteness._evaluate`).
FIRST_PASS = 0.2

__all__ = ["Definiteness"]


class Definiteness(Claim):
    """A symmetric matrix ``P`` is ``"pd"``, ``"psd"``, ``"nd"`` or ``"nsd"`` on the domain.

    Sampling computes the eigenvalues (``numpy.linalg.eigvalsh``) at every sample; IPOPT
    then minimises the quadratic form ``s u^T P u`` over the domain and the unit sphere
    ``u^T u = 1`` (``s = -1`` for negative senses). A counterexample carries the point,
    the direction ``u`` and ``lhs = u^T P u``, ``rhs = 0``.
    """

    kind = "definiteness"
    SENSES = {"pd": (1, True), "psd": (1, False), "nd": (-1, True), "nsd": (-1, False)}

    def __init__(self, id, statement, P, sense, domain=None, reading="", **kw):
        super().__init__(id, statement, domain, reading, **kw)
        if sense not in self.SENSES:
            raise WorkbenchError(f"claim {id}: unknown sense {sense!r}")
        P = ca.SX(P)
        if P.shape[0] != P.shape[1]:
            raise WorkbenchError(f"claim {id}: matrix is not square {P.shape}")
        self.P, self.sense = P, sense

    def constant_matrix(self):
        f = ca.Function("P", [], [ca.densify(self.P)], [], ["P"])
        return np.asarray(f()["P"], float)

    def sym_fun(self):
        """``x -> (P + P^T)/2`` (dense)."""
        P = 0.5 * (self.P + self.P.T)
        return ca.Function("P", [self.domain.x], [ca.densify(P)], ["x"], ["P"])

    def _shift(self):
        s, strict = self.SENSES[self.sense]
        return 0.0 if strict else self.tol

    def interval_leaf_test(self, strict=False):
        s, _ = self.SENSES[self.sense]
        f, n, shift = self.sym_fun(), self.P.shape[0], self._shift()
        be = cert.ArbBackend(cert.BB_BITS)

        def leaf(box):
            (vals,) = cert.walk(f, [box], be)
            return cert.interval_matrix_pd([s * v for v in vals], n, shift)

        return leaf

    def _refute_at(self, x):
        """Counterexample at the double point ``x`` confirmed in ball arithmetic, or None."""
        import flint

        s, strict = self.SENSES[self.sense]
        d = self.domain
        if (d.constraints or d.punctures) and d.nx and not d.inside(np.asarray(x, float)[:, None])[0]:
            return None
        f, n = self.sym_fun(), self.P.shape[0]
        Pk = np.asarray(f(ca.DM(x)), float)
        if not np.all(np.isfinite(Pk)):
            return None
        w, U = np.linalg.eigh(s * Pk)
        if w[0] > 1e-6 * (1 + np.max(np.abs(w))):
            return None  # clearly definite in doubles: nothing to confirm
        u = canonical_eigvec(w, U)  # not LAPACK's sign / basis of a repeated eigenvalue
        (vals,) = cert.hp_eval(f, x)
        flint.ctx.prec = cert.HP_BITS
        ua = [flint.arb(float(a)) for a in u]
        qf = sum(ua[i] * vals[i + j * n] * ua[j] for i in range(n) for j in range(n)) * s
        nrm = max(v.abs_upper() for v in vals) * n
        bad = (qf.upper() <= 0) if strict else (qf.upper() < -self.tol * (1 + nrm))
        if not bad:
            return None
        pt = dict(self.domain.point(x)) if self.domain.nx else {}
        pt["u"] = u.tolist()
        return {"point": pt, "lhs": float(s * qf.mid()), "rhs": 0.0, "high_precision": {"bits": cert.HP_BITS, "uPu": cert.arb_str(s * qf)}}

    def _strict_margin(self, X, mins, finite, ev, method):
        r"""``pd``/``nd`` not proven: fails at an exact point (exact :math:`LDL^T`) or everywhere
        (:math:`(P + P^T)/2` or its determinant identically 0), or is inconclusive when the
        smallest relative eigenvalue found is within the tolerance of 0 (:mod:`.strict`)."""
        d = self.domain
        order = rank(np.where(finite, mins, np.inf), X, descending=False)  # ties: by the point
        order = order[finite[order]][:4]
        if order.size == 0:
            return None
        ce, tried = zm.touching_matrix(self, X[:, order])
        if ce is not None:
            ev["note"] = "the exact LDL^T of the symmetric part fails at an exact point of the (closed) domain"
            return Verdict("fails", "exact-point", ev, ce)
        i = int(order[0])
        if mins[i] > self.tol:
            return None
        if self.prove:
            ce = zm.singular_everywhere(self, X[:, i], self.budget)
            if ce is not None:
                return Verdict("fails", "polynomial-reduction", ev, ce)
        value = ev.get("min_eigenvalue", ev.get("max_eigenvalue"))
        ev["margin"] = zm.margin_evidence(d, float(mins[i]), d.point(X[:, i]), self.tol, tried, value=value)
        return Verdict("inconclusive", method, ev)

    def _interval(self, d, frozen, budget, notes):
        """The interval branch-and-bound with ``budget``: a Verdict, or None (its note appended to ``notes``)."""
        try:
            leaf = self.interval_leaf_test()
            leaf([cert.arb_of((a, b)) for a, b in zip(d.lo, d.hi)])
            status, data = cert.interval_prove(None, d, strict=True, budget=budget, refute=self._refute_at, frozen=frozen, leaf=lambda box: (leaf(box), 0.0), cost_fun=self.sym_fun())
        except cert.Unsupported as exc:
            status, data = "open", f"interval arithmetic unsupported ({exc})"
        if status == "proven":
            return Verdict("holds", "interval", {"interval": {k: v for k, v in data["data"].items() if k != "tree_zlib_b64"}}, proven=True, certificate=data)
        if status == "refuted":
            data["found_by"] = "interval"
            return Verdict("fails", "interval", {"note": "found by the interval branch-and-bound, confirmed in ball arithmetic"}, data)
        if notes is not None:
            notes.append(data)
        return None

    def _minors(self, notes):
        """Exact minors, block by block (:mod:`.minors`): a Verdict, or None (its note appended)."""
        from .minors import prove_minors

        ok, mc = prove_minors(self)
        if ok:
            return Verdict("holds", "minors", {"minors": {"blocks": [b["indices"] for b in mc["data"]["blocks"]]},
                                               "other_routes": "; ".join(str(n) for n in notes)},
                           proven=True, certificate=mc)
        notes.append(mc)
        return None

    def _evaluate(self):
        d = self.domain
        self.check_free(self.P)
        s, strict = self.SENSES[self.sense]
        n = self.P.shape[0]
        notes = []
        if d.nx == 0:
            Pc = self.constant_matrix()
            if not np.all(np.isfinite(Pc)):
                return Verdict("inconclusive", "evaluation", {"note": "matrix undefined"})
            Ps = 0.5 * (Pc + Pc.T)
            asym = float(np.max(np.abs(Pc - Pc.T))) if Pc.size else 0.0
            ok, info = cert.ldl_exact(Ps, self.sense)
            w = np.linalg.eigvalsh(Ps)
            ev = {"eigenvalues": sorted(w.tolist()), "pivots": info.get("pivots")}
            if asym > 0:
                ev["note"] = f"matrix not symmetric (max |P - P^T| = {asym:.3g}); its symmetric part is used"
            if ok:
                return Verdict("holds", "ldl-exact", ev, proven=True, certificate={"method": "ldl-exact", "data": info})
            from fractions import Fraction

            u = [float(Fraction(x)) for x in info["witness_u"]]
            ce = {"point": {"u": u}, "lhs": float(Fraction(info["uPu"])) * s, "rhs": 0.0, "exact": {"u": info["witness_u"], "uPu": info["uPu"]}, "found_by": "ldl-exact"}
            ce["high_precision"] = {"bits": "exact (rationals)", "uPu": info["uPu"]}
            return Verdict("fails", "ldl-exact", ev, ce)
        frozen = cert.split_mask(self.P, d) if d.nx else []
        bb = self.prove and d.nx - len(frozen) <= BB_MAX_DIM
        if d.nx - len(frozen) > BB_MAX_DIM:
            notes.append(f"interval branch-and-bound not tried ({d.nx - len(frozen)} > {BB_MAX_DIM} variables)")
        minors_ok = self.prove and strict and not (d.constraints or d.punctures)
        # With exact minors to try: a short interval pass (FIRST_PASS of the budget: what the interval
        # proofs and refutations of the study need), then the minors (cheap where they apply), then the
        # interval search with its whole budget. The verdict of a claim either route decides is the same.
        if bb and minors_ok:
            v = self._interval(d, frozen, self.budget * FIRST_PASS, None)
            if v is not None:
                return v
        if minors_ok:
            v = self._minors(notes)
            if v is not None:
                return v
        if bb:
            v = self._interval(d, frozen, self.budget, notes)
            if v is not None:
                return v
        P = 0.5 * (self.P + self.P.T)
        f = ca.Function("defin", [d.x], [ca.densify(P), ca.densify(self.P - self.P.T)])
        X = d.samples(self.samples, self.seed)
        Ps, As = evaluate(f, X)
        m = X.shape[1]
        mins = np.full(m, np.nan)
        vecs = np.zeros((n, m))
        eigs = []
        asym = float(np.nanmax(np.abs(As))) if As.size else 0.0
        for k in range(m):
            Pk = Ps[:, k].reshape(n, n, order="F")
            if not np.all(np.isfinite(Pk)):
                eigs.append(None)
                continue
            w, U = np.linalg.eigh(s * Pk)
            scale = 1 + np.max(np.abs(w))
            mins[k] = w[0] / scale
            vecs[:, k] = U[:, 0]
            eigs.append((s * w).tolist())
        ev = {"samples": int(m)}
        if asym > 1e-12:
            ev["note"] = f"matrix not symmetric (max |P - P^T| = {asym:.3g}); its symmetric part is used"
        finite = np.isfinite(mins)
        if d.nx and finite.any() and self.starts > 0:
            u = ca.SX.sym("u", n)
            z = ca.vertcat(d.x, u)
            obj = -s * ca.mtimes([u.T, P, u])
            order = rank(np.where(finite, mins, np.inf), X, descending=False)[: max(self.starts - 1, 1)]
            starts = np.vstack([X[:, order], vecs[:, order]])
            ends = maximise(z, obj, np.r_[d.lo, -np.ones(n) * 1.5], np.r_[d.hi, np.ones(n) * 1.5], starts, g=ca.dot(u, u), lbg=1, ubg=1, cache=self._cache("ipopt"))
            ev["ipopt_starts"] = len(ends)
            for zend, _ in ends:
                xk = zend[: d.nx]
                Pk = np.asarray(f(ca.DM(xk))[0])
                if np.all(np.isfinite(Pk)):
                    w, U = np.linalg.eigh(s * Pk)
                    X = np.hstack([X, xk[:, None]])
                    mins = np.r_[mins, w[0] / (1 + np.max(np.abs(w)))]
                    vecs = np.hstack([vecs, U[:, :1]])
                    eigs.append((s * w).tolist())
            finite = np.isfinite(mins)
        if not finite.any():
            return Verdict("inconclusive", "sampling", dict(ev, note="matrix undefined on the domain"))
        i = int(rank(np.where(finite, mins, np.inf), X, descending=False)[0])  # ties: by the point
        if s > 0:
            ev["min_eigenvalue"] = float(min(eigs[i]))
        else:
            ev["max_eigenvalue"] = float(max(eigs[i]))
        ev["eigenvalues"] = sorted(eigs[i])
        ev["at"] = d.point(X[:, i])
        method = "eigenvalues" if d.nx == 0 else ("sampling+IPOPT" if ev.get("ipopt_starts") else "sampling")
        if notes:
            ev["not_proven"] = "; ".join(notes)
        # candidates: the smallest (relative) eigenvalues; confirmed in ball arithmetic
        cand = rank(np.where(finite, mins, np.inf), X, descending=False)[:8]
        for j in cand:
            if not finite[j] or mins[j] > (0.0 if strict else -self.tol):
                break
            ce = self._refute_at(X[:, j])
            if ce is not None:
                return Verdict("fails", method, ev, ce)
        if finite[cand[0]] and mins[cand[0]] <= (0.0 if strict else -self.tol):
            ev["rounding"] = "double-precision eigenvalue tests below 0 not confirmed by u^T P u in ball arithmetic"
        if strict:
            v = self._strict_margin(X, mins, finite, ev, method)
            if v is not None:
                return v
        if np.any(~finite):
            ev["undefined_points"] = int((~finite).sum())
            return Verdict("inconclusive", method, ev)
        ev.setdefault("not_proven", "no proof method applied")
        return Verdict("holds", method, ev)

