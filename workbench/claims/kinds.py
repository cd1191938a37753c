"""Claim kinds: identity, inequality, definiteness, condition, Lyapunov step.

Every claim computes its own verdict with :meth:`Claim.evaluate`:

* ``holds`` -- shown exactly (symbolic zero) or not refuted by dense seeded sampling
  plus IPOPT maximisation of the residual/violation from several starts; the evidence
  says which, with the number of samples, the largest residual or violation found and
  the domain;
* ``fails`` -- with a counterexample ``{"point", "lhs", "rhs"}`` that is re-evaluated
  directly (a fresh Function call at the reported point, outside the optimiser) before it
  is reported;
* ``inconclusive`` -- the expressions are undefined (NaN/inf) somewhere on the domain and
  nothing was refuted, or the worst point found did not survive direct re-evaluation.

No verdict is typed by hand: derivation files only state expressions and domains.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from .domain import Domain
from .engine import evaluate, maximise, seed_of, symbolic_zero

__all__ = [
    "Verdict",
    "Claim",
    "Identity",
    "Inequality",
    "Definiteness",
    "Condition",
    "Cond",
    "LyapunovStep",
    "derivative",
    "VERDICTS",
]

VERDICTS = ("holds", "fails", "inconclusive")

#: Relative tolerance: residual / (1 + |lhs| + |rhs|) above this is a failure.
RTOL = 1e-9


@dataclass
class Verdict:
    """Result of :meth:`Claim.evaluate`."""

    verdict: str
    method: str
    evidence: dict = field(default_factory=dict)
    counterexample: dict | None = None

    def summary(self):
        """One line of evidence for the table."""
        ev = self.evidence
        if self.counterexample is not None:
            c = self.counterexample
            pt = ", ".join(f"{k}={_short(v)}" for k, v in list(c["point"].items())[:6]) or "the given values"
            if "condition" in c:
                pt += f" ({c['condition']})"
            if "conditions" in ev:
                n_ok = sum(i["verdict"] == "holds" for i in ev["conditions"])
                pt += f"; {n_ok}/{len(ev['conditions'])} conditions hold"
            return f"{self.method}; lhs={c['lhs']:.6g} rhs={c['rhs']:.6g} at {pt}"
        bits = [self.method]
        if "exact" in ev and self.method == "symbolic":
            bits.append(ev["exact"])
        if "conditions" in ev:
            n_ok = sum(c["verdict"] == "holds" for c in ev["conditions"])
            bits.append(f"{n_ok}/{len(ev['conditions'])} conditions hold")
        for key in ("samples", "max_residual", "max_violation", "min_eigenvalue", "max_eigenvalue", "note"):
            if key in ev:
                bits.append(f"{key}={_short(ev[key])}")
        return "; ".join(bits)


def _short(v):
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_short(a) for a in v[:4]) + (", ..." if len(v) > 4 else "") + "]"
    return str(v)


def _fin(a):
    return float(a) if np.isfinite(a) else (float("nan") if np.isnan(a) else float(np.sign(a) * 1e308))


class Claim:
    """Base class: ``id``, ``statement``, ``reading``, ``domain``; subclasses implement ``_evaluate``.

    Parameters
    ----------
    id : str
        The thesis's equation number (``"5.17"``), ``"T5.2/conditions"``, ``"5.23-corrected"``...
    statement : str
        The claim in words/formula, as printed (or as corrected).
    domain : Domain
    reading : str
        The reading chosen where the extraction is ambiguous, and modelling choices.
    samples : int
        Number of seeded samples.
    starts : int
        Number of IPOPT starts.
    """

    kind = "claim"

    def __init__(self, id, statement, domain=None, reading="", samples=300, starts=4, seed=None):
        self.id = id
        self.statement = statement
        self.domain = domain if domain is not None else Domain()
        self.reading = reading
        self.samples = samples
        self.starts = starts
        self.seed = seed_of(id) if seed is None else seed

    def evaluate(self):
        """Compute the verdict (never raises for a mathematical outcome)."""
        v = self._evaluate()
        v.evidence.setdefault("domain", self.domain.describe())
        v.evidence.setdefault("seed", self.seed)
        return v

    def _evaluate(self):  # pragma: no cover - abstract
        raise NotImplementedError

    # helpers -----------------------------------------------------------
    def _fun(self, *exprs):
        d = self.domain
        self._check_free(*exprs)
        return ca.Function(f"claim_{self.kind}", [d.x], [ca.densify(ca.vec(ca.SX(e))) for e in exprs], ["x"], [f"o{i}" for i in range(len(exprs))])

    def _check_free(self, *exprs):
        known = {v.name for v in self.domain.vars}
        names = set()
        for e in exprs:
            for s in ca.symvar(ca.SX(e)):
                names.add(s.name())
        own = {str(s) for v in self.domain.vars for s in ca.symvar(v.sym)}
        free = sorted(n for n in names if n not in own and n not in known)
        if free:
            raise WorkbenchError(f"claim {self.id}: expression uses symbols that are not domain variables: {', '.join(free)}")

    def _starts(self, X, scores, extra=1):
        """Best ``starts - extra`` samples plus ``extra`` random ones."""
        rng = np.random.default_rng(self.seed + 1)
        order = np.argsort(-np.nan_to_num(scores, nan=-np.inf))
        k = max(self.starts - extra, 1)
        cols = [X[:, i] for i in order[:k]]
        lo, hi = self.domain.lo, self.domain.hi
        for _ in range(extra):
            cols.append(lo + rng.random(lo.size) * (hi - lo))
        return np.array(cols).T


def derivative(V, flow, t=None):
    """Exact time derivative of ``V`` along ``flow``: ``sum_i dV/dx_i f_i + dV/dt``.

    Parameters
    ----------
    V : casadi.SX (scalar)
    flow : list of (casadi.SX, casadi.SX)
        ``(x_i, xdot_i)`` pairs: a state symbol and its right-hand side.
    t : casadi.SX, optional
        Time symbol for the explicit time derivative.
    """
    V = ca.SX(V)
    out = ca.SX(0)
    for x, f in flow:
        out = out + ca.mtimes(ca.jacobian(V, x), ca.vec(ca.SX(f)))
    if t is not None:
        out = out + ca.jacobian(V, t)
    return out


# ----------------------------------------------------------------------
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

    def _evaluate(self):
        d = self.domain
        self._check_free(self.lhs, self.rhs)
        r = self.lhs - self.rhs
        note = None
        if self.exact:
            ok, how = symbolic_zero(r, d)
            if ok:
                return Verdict("holds", "symbolic", {"exact": how})
            note = how
        f = self._fun(self.lhs, self.rhs)
        X = d.samples(self.samples, self.seed)
        L, R = evaluate(f, X)
        rel = _rel(L, R)
        ev = {"samples": int(X.shape[1])}
        if note:
            ev["exact"] = note
        finite = np.isfinite(rel)
        if d.nx and finite.any() and self.starts > 0:
            l, rr = self.lhs, self.rhs
            obj = ca.sumsqr(l - rr) / (1 + ca.sumsqr(l) + ca.sumsqr(rr))
            ends = maximise(d.x, obj, d.lo, d.hi, self._starts(X, np.where(finite, rel, -1)))
            ev["ipopt_starts"] = len(ends)
            if ends:
                Xe = np.array([e for e, _ in ends]).T
                Le, Re = evaluate(f, Xe)
                X = np.hstack([X, Xe])
                L, R = np.hstack([L, Le]), np.hstack([R, Re])
                rel = _rel(L, R)
                finite = np.isfinite(rel)
        return _conclude(self, f, X, L, R, rel, finite, ev, residual=True)


def _rel(L, R):
    with np.errstate(invalid="ignore", over="ignore"):
        num = np.max(np.abs(L - R), axis=0) if L.shape[0] else np.zeros(L.shape[1])
        den = 1 + np.maximum(np.max(np.abs(L), axis=0), np.max(np.abs(R), axis=0)) if L.shape[0] else 1
        return num / den


def _conclude(claim, f, X, L, R, score, finite, ev, residual):
    """Common ending of identity / inequality: fail with a re-evaluated counterexample or hold."""
    d = claim.domain
    key = "max_residual" if residual else "max_violation"
    bad = ~finite
    if finite.any():
        i = int(np.nanargmax(np.where(finite, score, -np.inf)))
        worst = float(score[i])
    else:
        i, worst = 0, float("nan")
    ev[key] = worst
    tol = RTOL
    failing = finite.any() and (worst > tol if residual or not getattr(claim, "strict", False) else worst >= -tol)
    if failing:
        point = d.point(X[:, i])
        ce = _recheck(claim, f, point, residual)
        if ce is not None:
            method = "sampling+IPOPT" if ev.get("ipopt_starts") else "sampling"
            return Verdict("fails", method, ev, ce)
        ev["note"] = "largest violation did not survive direct re-evaluation"
        return Verdict("inconclusive", "sampling+IPOPT", ev)
    if bad.any():
        j = int(np.nonzero(bad)[0][0])
        ev["undefined_points"] = int(bad.sum())
        ev["undefined_at"] = d.point(X[:, j])
        ev["note"] = "expressions undefined (NaN/inf) at some points of the domain"
        return Verdict("inconclusive", "sampling+IPOPT", ev)
    if d.nx == 0:
        return Verdict("holds", "evaluation", ev)
    return Verdict("holds", "sampling+IPOPT" if ev.get("ipopt_starts") else "sampling", ev)


def _recheck(claim, f_unused, point, residual):
    """Re-evaluate lhs and rhs at ``point`` with a fresh Function; return the counterexample or None."""
    d = claim.domain
    g = ca.Function("recheck", [d.x], [ca.densify(ca.vec(claim.lhs)), ca.densify(ca.vec(claim.rhs))])
    x = d.flat(point)
    L, R = (np.asarray(ca.DM(o)).ravel() for o in g(ca.DM(x)))
    if residual:
        diff = np.abs(L - R)
        k = int(np.nanargmax(diff))
        rel = diff[k] / (1 + max(np.max(np.abs(L)), np.max(np.abs(R))))
        if not rel > RTOL:
            return None
        ce = {"point": point, "lhs": _fin(L[k]), "rhs": _fin(R[k])}
        if L.size > 1:
            nr = claim.lhs.shape[0]
            ce["entry"] = [k % nr, k // nr]
        return ce
    lv, rv = float(L[0]), float(R[0])
    scale = 1 + abs(lv) + abs(rv)
    viol = (lv - rv) / scale
    if getattr(claim, "strict", False):
        if not viol >= -RTOL:
            return None
    elif not viol > RTOL:
        return None
    return {"point": point, "lhs": _fin(lv), "rhs": _fin(rv)}


# ----------------------------------------------------------------------
class Inequality(Claim):
    """``lhs <= rhs`` (``lhs < rhs`` with ``strict=True``) for every point of the domain."""

    kind = "inequality"

    def __init__(self, id, statement, lhs, rhs, domain=None, reading="", strict=False, **kw):
        super().__init__(id, statement, domain, reading, **kw)
        self.lhs, self.rhs, self.strict = ca.SX(lhs), ca.SX(rhs), strict
        if self.lhs.numel() != 1 or self.rhs.numel() != 1:
            raise WorkbenchError(f"claim {id}: an inequality compares scalars")

    def _evaluate(self):
        d = self.domain
        self._check_free(self.lhs, self.rhs)
        ev = {}
        if not self.strict:
            ok, how = symbolic_zero(self.lhs - self.rhs, d) if d.nx else (None, "")
            if ok:
                return Verdict("holds", "symbolic", {"exact": f"lhs - rhs = 0 ({how})"})
        f = self._fun(self.lhs, self.rhs)
        X = d.samples(self.samples, self.seed)
        L, R = evaluate(f, X)
        score = _viol(L, R)
        finite = np.isfinite(score)
        ev["samples"] = int(X.shape[1])
        if d.nx and finite.any() and self.starts > 0:
            ends = maximise(d.x, self.lhs - self.rhs, d.lo, d.hi, self._starts(X, np.where(finite, score, -np.inf)))
            ev["ipopt_starts"] = len(ends)
            if ends:
                Xe = np.array([e for e, _ in ends]).T
                Le, Re = evaluate(f, Xe)
                X, L, R = np.hstack([X, Xe]), np.hstack([L, Le]), np.hstack([R, Re])
                score = _viol(L, R)
                finite = np.isfinite(score)
        return _conclude(self, f, X, L, R, score, finite, ev, residual=False)


def _viol(L, R):
    with np.errstate(invalid="ignore", over="ignore"):
        return (L[0] - R[0]) / (1 + np.abs(L[0]) + np.abs(R[0]))


# ----------------------------------------------------------------------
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

    def _evaluate(self):
        d = self.domain
        self._check_free(self.P)
        s, strict = self.SENSES[self.sense]
        n = self.P.shape[0]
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
            order = np.argsort(np.where(finite, mins, np.inf))[: max(self.starts - 1, 1)]
            starts = np.vstack([X[:, order], vecs[:, order]])
            ends = maximise(z, obj, np.r_[d.lo, -np.ones(n) * 1.5], np.r_[d.hi, np.ones(n) * 1.5], starts, g=ca.dot(u, u), lbg=1, ubg=1)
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
        i = int(np.nanargmin(np.where(finite, mins, np.inf)))
        if s > 0:
            ev["min_eigenvalue"] = float(min(eigs[i]))
        else:
            ev["max_eigenvalue"] = float(max(eigs[i]))
        ev["eigenvalues"] = sorted(eigs[i])
        ev["at"] = d.point(X[:, i])
        method = "eigenvalues" if d.nx == 0 else ("sampling+IPOPT" if ev.get("ipopt_starts") else "sampling")
        failing = mins[i] <= RTOL if strict else mins[i] < -RTOL
        if failing:
            # re-evaluate directly at the reported point
            point = d.point(X[:, i])
            g = ca.Function("recheck", [d.x], [ca.densify(P)])
            Pk = np.asarray(g(ca.DM(d.flat(point))))
            w, U = np.linalg.eigh(s * Pk)
            uu = U[:, 0]
            qf = float(uu @ Pk @ uu)
            okfail = (w[0] / (1 + np.max(np.abs(w)))) <= RTOL if strict else (w[0] / (1 + np.max(np.abs(w)))) < -RTOL
            if okfail:
                pt = dict(point)
                pt["u"] = uu.tolist()
                ev["eigenvalues"] = sorted((s * w).tolist())
                return Verdict("fails", method, ev, {"point": pt, "lhs": qf, "rhs": 0.0})
        if np.any(~finite):
            ev["undefined_points"] = int((~finite).sum())
            return Verdict("inconclusive", method, ev)
        return Verdict("holds", method, ev)


# ----------------------------------------------------------------------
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


class Condition(Claim):
    """A list of :class:`Cond` evaluated at given gains (or over a domain, e.g. ``t``)."""

    kind = "condition"

    def __init__(self, id, statement, conds, domain=None, reading="", **kw):
        super().__init__(id, statement, domain, reading, **kw)
        self.conds = conds
        for c in conds:
            if c.op not in (">", ">=", "<", "<=", ">>"):
                raise WorkbenchError(f"claim {id}: unknown operator {c.op!r}")

    def _evaluate(self):
        items, first_fail, undefined = [], None, False
        extra = {}
        for c in self.conds:
            lhs, rhs = c.lhs, c.rhs
            if callable(lhs):
                lhs, ev_l = lhs()
                extra[c.label + " (lhs)"] = ev_l
            if callable(rhs):
                rhs, ev_r = rhs()
                extra[c.label + " (rhs)"] = ev_r
            a, b = ca.SX(lhs), ca.SX(rhs)
            if c.op == ">":
                sub = Inequality(self.id, c.label, b, a, self.domain, strict=True, samples=self.samples, starts=self.starts, seed=self.seed)
            elif c.op == ">=":
                sub = Inequality(self.id, c.label, b, a, self.domain, samples=self.samples, starts=self.starts, seed=self.seed)
            elif c.op == "<":
                sub = Inequality(self.id, c.label, a, b, self.domain, strict=True, samples=self.samples, starts=self.starts, seed=self.seed)
            elif c.op == "<=":
                sub = Inequality(self.id, c.label, a, b, self.domain, samples=self.samples, starts=self.starts, seed=self.seed)
            else:
                sub = Inequality(self.id, c.label, c.factor * b, a, self.domain, samples=self.samples, starts=self.starts, seed=self.seed)
            v = sub.evaluate()
            item = {"condition": c.label, "op": c.op, "verdict": v.verdict}
            if c.op == ">>":
                item["reading"] = f"lhs >= {c.factor:g} * rhs"
            if self.domain.nx == 0:
                fa = ca.Function("c", [], [ca.densify(a), ca.densify(b)])()
                item["lhs"], item["rhs"] = float(fa["o0"]), float(fa["o1"])
            if v.counterexample is not None:
                ce = v.counterexample
                pt = ce["point"]
                fa = ca.Function("c", [self.domain.x], [ca.densify(a), ca.densify(b)])(ca.DM(self.domain.flat(pt)))
                ce = {"point": pt, "lhs": _fin(float(fa[0])), "rhs": _fin(float(fa[1])), "condition": c.label}
                item["counterexample"] = ce
                if first_fail is None:
                    first_fail = ce
            if v.verdict == "inconclusive":
                undefined = True
            items.append(item)
        ev = {"conditions": items}
        if extra:
            ev["computed"] = extra
        method = "evaluation" if self.domain.nx == 0 else "sampling+IPOPT"
        if first_fail is not None:
            return Verdict("fails", method, ev, first_fail)
        if undefined:
            return Verdict("inconclusive", method, ev)
        return Verdict("holds", method, ev)


# ----------------------------------------------------------------------
class LyapunovStep(Claim):
    """``Vdot`` of a candidate ``V`` along a vector field, compared with a printed expression.

    The engine computes ``Vdot = sum_i (dV/dx_i) f_i + dV/dt`` exactly (:func:`derivative`)
    and checks ``Vdot == printed`` (``relation="=="``) or ``Vdot <= printed``
    (``relation="<="``, ``"<"`` strict) on the domain. ``constants`` is a list of
    ``(symbol, expression)``: symbols held constant in the derivative (not in ``flow``),
    replaced afterwards by expressions of the domain variables (e.g. an admissible bound
    ``alpha >= ||MDelta(q)||`` chosen per point).
    """

    kind = "lyapunov"

    def __init__(self, id, statement, V, flow, printed, relation="<=", domain=None, reading="", t=None, constants=None, **kw):
        super().__init__(id, statement, domain, reading, **kw)
        self.V = ca.SX(V)
        self.Vdot = derivative(V, flow, t)
        self.printed = ca.SX(printed)
        if constants:
            # constants (e.g. the true bound alpha) are held fixed while differentiating,
            # then expressed through the domain's variables
            syms = ca.vertcat(*[c for c, _ in constants])
            vals = ca.vertcat(*[ca.SX(v) for _, v in constants])
            self.Vdot = ca.substitute(self.Vdot, syms, vals)
            self.printed = ca.substitute(self.printed, syms, vals)
        self.relation = relation
        if relation not in ("==", "<=", "<"):
            raise WorkbenchError(f"claim {id}: unknown relation {relation!r}")

    def _evaluate(self):
        kw = dict(samples=self.samples, starts=self.starts, seed=self.seed)
        if self.relation == "==":
            sub = Identity(self.id, self.statement, self.Vdot, self.printed, self.domain, **kw)
        else:
            sub = Inequality(self.id, self.statement, self.Vdot, self.printed, self.domain, strict=self.relation == "<", **kw)
        v = sub.evaluate()
        v.evidence["derivative"] = "Vdot = grad V . f (+ dV/dt) computed by the engine"
        v.evidence["relation"] = f"Vdot {self.relation} printed"
        return v
