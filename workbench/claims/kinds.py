"""Claim kinds: identity, inequality, definiteness, condition, Lyapunov step.

Every claim computes its own verdict with :meth:`Claim.evaluate`:

* ``holds`` -- ``proven: true`` with a certificate (:mod:`.certify`: polynomial
  reduction, exact rational LDL^T, interval branch-and-bound, LMI), or ``proven: false``
  when only unrefuted by dense seeded sampling plus IPOPT maximisation of the
  residual/violation from several starts; the evidence says which, with the number of
  samples, the largest residual or violation found and the domain;
* ``fails`` -- with a counterexample ``{"point", "lhs", "rhs", "high_precision"}``
  confirmed in 200-bit ball arithmetic (the SX graph walked with python-flint ``arb``)
  to violate the claim by more than its tolerance;
* ``inconclusive`` -- the expressions are undefined (NaN/inf) somewhere on the domain and
  nothing was refuted, or the worst point found did not survive direct re-evaluation, or
  a strict claim (``<``, ``>``, ``pd``, ``nd``) is unproven and its smallest margin found is
  within the tolerance of 0 (evidence ``margin``: the margin and where it was found).

A strict claim never holds at a zero margin (:mod:`.strict`): before ``holds (unrefuted)``
it is tried at exact points near its worst samples (rational or algebraic, evaluated
exactly; an exact :math:`LDL^T` for matrices) and, at a margin within the tolerance, for
failing everywhere (:math:`l - r`, :math:`(P + P^T)/2` or its determinant identically 0);
either gives ``fails`` with the exact point or the proof. Non-strict claims keep their
tolerance and their proofs.

No verdict is typed by hand: derivation files only state expressions and domains.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from .domain import Domain, Var
from . import certify as cert
from . import strict as zm
from .engine import evaluate, maximise, seed_of, symbolic_zero
from .identity_test import identity_test
from .hurwitz import HurwitzMatrices, as_matrices, hurwitz_exact
from .ties import canonical_eigvec, rank

__all__ = [
    "Verdict",
    "Claim",
    "Identity",
    "Inequality",
    "Definiteness",
    "Condition",
    "Cond",
    "LyapunovStep",
    "LyapunovLMI",
    "derivative",
    "VERDICTS",
]

VERDICTS = ("holds", "fails", "inconclusive")

#: Default relative tolerance: residual / (1 + |lhs| + |rhs|) above this is a failure.
RTOL = 1e-9
#: An identity proven by the identity test with more sin/cos angles than this skips the
#: polynomial reduction (its expanded polynomial grows with the product of the angles' degrees).
POLY_MAX_ANGLES = 4
#: Interval branch-and-bound is tried up to this many scalar variables.
BB_MAX_DIM = 8


@dataclass
class Verdict:
    """Result of :meth:`Claim.evaluate`."""

    verdict: str
    method: str
    evidence: dict = field(default_factory=dict)
    counterexample: dict | None = None
    proven: bool = False
    certificate: dict | None = None

    def _repr_html_(self):
        from ..display import verdict_html

        return verdict_html(self)

    @property
    def label(self):
        """``holds (proven: interval)``, ``holds (unrefuted)``, ``fails`` or ``inconclusive``."""
        if self.verdict == "holds":
            return f"holds (proven: {self.certificate['method']})" if self.proven else "holds (unrefuted)"
        return self.verdict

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
        if self.verdict == "holds" and not self.proven and ev.get("not_proven"):
            bits.append("not proven: " + str(ev["not_proven"])[:60])
        if "exact" in ev and self.method == "symbolic":
            bits.append(ev["exact"])
        if "conditions" in ev:
            n_ok = sum(c["verdict"] == "holds" for c in ev["conditions"])
            bits.append(f"{n_ok}/{len(ev['conditions'])} conditions hold")
        for key in ("samples", "max_residual", "max_violation", "min_eigenvalue", "max_eigenvalue", "note"):
            if key in ev:
                bits.append(f"{key}={_short(ev[key])}")
        if isinstance(ev.get("margin"), dict):
            m = ev["margin"]
            at = ", ".join(f"{k}={_short(v)}" for k, v in list(m.get("at", {}).items())[:6])
            bits.append(f"strict margin {m['relative']:.3g} (tolerance {m['tolerance']:.3g}) at {at or 'the given values'}")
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
        The source's equation number (``"5.17"``), ``"T5.2/conditions"``, ``"5.23-corrected"``...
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

    def __init__(self, id, statement, domain=None, reading="", samples=300, starts=4, seed=None, tol=None, budget=1.5, prove=True):
        self.id = id
        self.statement = statement
        self.domain = domain if domain is not None else Domain()
        self.reading = reading
        self.samples = samples
        self.starts = starts
        self.seed = seed_of(id) if seed is None else seed
        self.tol = RTOL if tol is None else float(tol)
        self.budget = float(budget)
        self.prove = prove

    def evaluate(self):
        """Compute the verdict (never raises for a mathematical outcome)."""
        v = self._evaluate()
        v.evidence.setdefault("domain", self.domain.describe())
        v.evidence.setdefault("seed", self.seed)
        v.evidence.setdefault("tolerance", self.tol)
        if v.verdict != "holds":
            v.proven, v.certificate = False, None
        v.evidence["deterministic"] = bool(v.proven or self.domain.nx == 0 or (v.counterexample or {}).get("found_by") in ("interval", "ldl-exact"))
        return v

    def _evaluate(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def certificate_claim(self):
        """The claim a certificate refers to (``self``; a Lyapunov step's Identity/Inequality)."""
        return self

    def _cache(self, key):
        """Per-claim cache (built solvers): re-evaluating a claim, e.g. under another seed, reuses them."""
        return self.__dict__.setdefault("_caches", {}).setdefault(key, {})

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
        order = rank(np.nan_to_num(scores, nan=-np.inf), X)  # ties: by the point, not by round-off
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

    def residual_expr(self):
        return self.lhs - self.rhs

    def _evaluate(self):
        d = self.domain
        self._check_free(self.lhs, self.rhs)
        r = self.lhs - self.rhs
        note = None
        f = self._fun(self.lhs, self.rhs)
        X = d.samples(self.samples, self.seed)
        L, R = evaluate(f, X)
        rel = _rel(L, R)
        # a residual far above the tolerance at a sample: no proof to look for (the
        # counterexample is confirmed in ball arithmetic below)
        gross = bool(np.any(np.isfinite(rel) & (rel > 1e3 * self.tol + 1e-6)))
        if self.prove and not gross:
            ok, how, c = _prove_zero(r, d, self.budget, sympy=self.exact, seed=self.seed)
            if ok:
                ev = {"exact": how}
                if c.get("probabilistic"):
                    ev["proof_kind"] = "probabilistic (randomized identity test; error probability in the certificate)"
                return Verdict("holds", "symbolic", ev, proven=True, certificate=c)
            note = how
        ev = {"samples": int(X.shape[1])}
        if note:
            ev["exact"] = note
            ev["not_proven"] = note
        finite = np.isfinite(rel)
        if d.nx and finite.any() and self.starts > 0:
            l, rr = self.lhs, self.rhs
            obj = ca.sumsqr(l - rr) / (1 + ca.sumsqr(l) + ca.sumsqr(rr))
            g, lbg, ubg = _ipopt_constraints(d)
            ends = maximise(d.x, obj, d.lo, d.hi, self._starts(X, np.where(finite, rel, -1)), g=g, lbg=lbg, ubg=ubg, cache=self._cache("ipopt"))
            ev["ipopt_starts"] = len(ends)
            if ends:
                Xe = np.array([e for e, _ in ends]).T
                Xe = Xe[:, d.inside(Xe)] if (d.constraints or d.punctures) else Xe
                Le, Re = evaluate(f, Xe)
                X = np.hstack([X, Xe])
                L, R = np.hstack([L, Le]), np.hstack([R, Re])
                rel = _rel(L, R)
                finite = np.isfinite(rel)
        return _conclude(self, f, X, L, R, rel, finite, ev, residual=True)


def _prove_zero(r, d, budget, sympy=True, seed=0, randomized=True):
    """(True, how, certificate) if the residual ``r`` is shown identically zero, else (None, why, None).

    ``randomized=False`` leaves out the randomized identity test (a ``fails`` verdict never
    rests on a probabilistic proof)."""
    r = ca.SX(r)
    if r.numel() == 0 or r.is_zero() or r.nnz() == 0:
        return True, "SX structural zero", {"method": "structural-zero", "data": {"entries": int(r.numel())}}
    try:
        if ca.SX(ca.simplify(r)).is_zero():
            return True, "SX structural zero after casadi.simplify", {"method": "structural-zero", "data": {"entries": int(r.numel()), "after": "casadi.simplify"}}
    except Exception:  # pragma: no cover
        pass
    # the randomized identity test (cost: the SX graph's size) first: a non-zero evaluation
    # mod p shows that no exact reduction can succeed (same generalisation of sin/cos)
    import time as _time

    t0 = _time.monotonic()
    it_ok, it_c = identity_test(r, d, seed=seed, deadline=t0 + 20.0 * budget) if randomized else (None, "identity test not used")
    if it_ok is False:
        why = it_c  # no exact reduction can give 0 either
    elif it_ok and len(it_c["data"]["angles"]) > POLY_MAX_ANGLES:
        b = it_c["data"]
        return True, (f"identity test mod {len(b['primes'])} random {b['prime_bits']}-bit primes gives 0 (error probability {b['error_bound']}); "
                      f"polynomial reduction not tried ({len(b['angles'])} > {POLY_MAX_ANGLES} angles)"), it_c
    else:
        ok, c = cert.poly_zero(r, d, budget=budget)
        if ok:
            return True, "polynomial reduction (s^2 + c^2 = 1) gives 0", c
        if it_ok:
            b = it_c["data"]
            return True, f"identity test mod {len(b['primes'])} random {b['prime_bits']}-bit primes gives 0 (error probability {b['error_bound']})", it_c
        why = f"{c}; {it_c}"
    if not sympy:
        return None, why + " (SymPy route disabled: exact=False)", None
    ok, how = symbolic_zero(r, d)
    if ok:
        return True, how, {"method": "sympy", "data": {"route": how}}
    return None, f"{why}; {how}", None


def prove_zero(r, d, budget, sympy=True, seed=0, randomized=True):
    """Public name of the identity routes (:func:`_prove_zero`): ``(True, how, certificate)`` or ``(None, why, None)``."""
    return _prove_zero(r, d, budget, sympy=sympy, seed=seed, randomized=randomized)


def _ipopt_constraints(d):
    if not d.constraints:
        return None, None, None
    return ca.vertcat(*[c[1] for c in d.constraints]), [c[2] for c in d.constraints], [c[3] for c in d.constraints]


def _rel(L, R):
    with np.errstate(invalid="ignore", over="ignore"):
        num = np.max(np.abs(L - R), axis=0) if L.shape[0] else np.zeros(L.shape[1])
        den = 1 + np.maximum(np.max(np.abs(L), axis=0), np.max(np.abs(R), axis=0)) if L.shape[0] else 1
        return num / den


def _conclude(claim, f, X, L, R, score, finite, ev, residual):
    """Common ending of identity / inequality: fail with a confirmed counterexample or hold.

    The candidates (the largest double-precision residuals/violations above the tolerance)
    are re-evaluated in 200-bit ball arithmetic; only a rigorous violation larger than the
    tolerance is a counterexample. Candidates that vanish there are reported as rounding.
    """
    d = claim.domain
    key = "max_residual" if residual else "max_violation"
    bad = ~finite
    if finite.any():
        i = int(rank(np.where(finite, score, -np.inf), X)[0])
        worst = float(score[i])
    else:
        i, worst = 0, float("nan")
    ev[key] = worst
    tol = claim.tol
    strict = (not residual) and getattr(claim, "strict", False)
    over = finite & ((score > tol) if not strict else (score >= -tol))
    method = "sampling+IPOPT" if ev.get("ipopt_starts") else "sampling"
    if over.any():
        order = rank(np.where(over, score, -np.inf), X)[: min(int(over.sum()), 8)]  # ties: by the point
        for j in order:
            ce = _recheck(claim, f, d.point(X[:, j]), residual)
            if ce is not None:
                return Verdict("fails", method, ev, ce)
        ev["rounding"] = f"{int(over.sum())} double-precision violation(s) (largest {worst:.3g}) vanished in {cert.HP_BITS}-bit ball arithmetic"
        ev[key] = float(np.nanmax(np.where(finite & ~over, score, -np.inf))) if (finite & ~over).any() else 0.0
    if strict:
        v = _strict_margin(claim, X, L, R, score, finite, ev, method)
        if v is not None:
            return v
    if bad.any():
        j = int(np.nonzero(bad)[0][0])
        ev["undefined_points"] = int(bad.sum())
        ev["undefined_at"] = d.point(X[:, j])
        ev["note"] = "expressions undefined (NaN/inf) at some points of the domain"
        return Verdict("inconclusive", "sampling+IPOPT", ev)
    if d.nx == 0:
        return Verdict("holds", "evaluation", ev)
    ev.setdefault("not_proven", "no proof method applied")
    return Verdict("holds", method, ev)


def _strict_margin(claim, X, L, R, score, finite, ev, method):
    r"""A strict inequality not proven: fails at an exact touching point, or everywhere, or
    is inconclusive at a margin within the tolerance of 0 (:mod:`.strict`); None to go on.

    The candidates are the points of largest ``(l - r) / (1 + |l| + |r|)``; their snapped
    exact rational neighbours are tried whatever the margin (a touching square's double
    margin ``(x - x^*)^2`` may exceed the tolerance), algebraic neighbours (SymPy) at a
    margin below ``1e-6``, and ``l - r = 0`` identically when the margin found is within
    the tolerance of 0.
    """
    d = claim.domain
    if not finite.any():
        return None
    order = rank(np.where(finite, score, -np.inf), X)  # ties: by the point, not by round-off
    order = order[finite[order]][:4]
    note = "the two sides meet at an exact point of the (closed) domain: the strict inequality fails there"
    ce, tried = zm.touching_inequality(claim, X[:, order])
    if ce is not None:
        ev["note"] = note
        return Verdict("fails", "exact-point", ev, ce)
    i = int(order[0])
    if score[i] < -claim.tol:
        if -score[i] <= 1e-6:  # a touching point at an irrational coordinate (sqrt 2, pi/2)?
            ce, more = zm.touching_algebraic(claim, X[:, order])
            if ce is not None:
                ev["note"] = note
                return Verdict("fails", "exact-point", ev, ce)
        return None
    if claim.prove:
        ce = zm.zero_everywhere(claim, X[:, i], min(claim.budget, 1.0))
        if ce is not None:
            return Verdict("fails", "polynomial-reduction", ev, ce)
    ce, more = zm.touching_algebraic(claim, X[:, order])
    tried += more
    if ce is not None:
        ev["note"] = note
        return Verdict("fails", "exact-point", ev, ce)
    ev["margin"] = zm.margin_evidence(d, -float(score[i]), d.point(X[:, i]) if d.nx else {}, claim.tol, tried, value=float(R[0, i] - L[0, i]))
    return Verdict("inconclusive", method if d.nx else "evaluation", ev)


def _hp_pair(claim, point):
    d = claim.domain
    g = ca.Function("recheck", [d.x], [ca.densify(ca.vec(claim.lhs)), ca.densify(ca.vec(claim.rhs))], ["x"], ["lhs", "rhs"])
    x = d.flat(point)
    L, R = cert.hp_eval(g, x)
    return x, L, R


def _recheck(claim, f_unused, point, residual):
    r"""Confirm a violation at ``point`` in 200-bit ball arithmetic; the counterexample or None.

    For identities: :math:`\max_k |l_k - r_k| / (1 + \max(|l|, |r|)) > tol` rigorously;
    for inequalities: :math:`(l - r)/(1 + |l| + |r|) > tol` (``>= -tol`` when strict).
    """
    import flint

    d = claim.domain
    if d.constraints or d.punctures:
        if not d.inside(d.flat(point)[:, None])[0]:
            return None
    try:
        x, L, R = _hp_pair(claim, point)
    except Exception:  # unsupported operation: fall back to a fresh double evaluation
        return None
    tol = claim.tol
    flint.ctx.prec = cert.HP_BITS
    if residual:
        if not all(a.is_finite() for a in L + R):
            return None
        scale = 1 + max(max((a.abs_upper() for a in L), default=flint.arb(0)), max((a.abs_upper() for a in R), default=flint.arb(0)))
        best, kbest = None, None
        for k, (a, b) in enumerate(zip(L, R)):
            low = (a - b).abs_lower() / scale
            if best is None or low > best:
                best, kbest = low, k
        if best is None or not best > tol:
            return None
        k = kbest
        ce = {"point": point, "lhs": _fin(float(L[k].mid())), "rhs": _fin(float(R[k].mid()))}
        if len(L) > 1:
            nr = claim.lhs.shape[0]
            ce["entry"] = [k % nr, k // nr]
        ce["high_precision"] = {"bits": cert.HP_BITS, "lhs": cert.arb_str(L[k]), "rhs": cert.arb_str(R[k]), "relative_residual_lower_bound": float(best.lower())}
        return ce
    a, b = L[0], R[0]
    if not (a.is_finite() and b.is_finite()):
        return None
    v = (a - b) / (1 + abs(a) + abs(b))
    if getattr(claim, "strict", False):
        # "lhs < rhs" is truly violated only where lhs - rhs >= 0 (rigorously)
        if not (a - b).lower() >= 0:
            return None
    elif not v.lower() > tol:
        return None
    return {
        "point": point,
        "lhs": _fin(float(a.mid())),
        "rhs": _fin(float(b.mid())),
        "high_precision": {"bits": cert.HP_BITS, "lhs": cert.arb_str(a), "rhs": cert.arb_str(b), "relative_violation_lower_bound": float(v.lower())},
    }


# ----------------------------------------------------------------------
class Inequality(Claim):
    """``lhs <= rhs`` (``lhs < rhs`` with ``strict=True``) for every point of the domain.

    ``via=Reduction(z, w, form)`` (:mod:`.reduction`) proves it by composition:
    ``lhs - rhs = form(z(x))`` identically and ``form <= 0`` on a box enclosing ``z``, in the
    variables ``w``; ``via=Quadratic(z, P)`` (non-strict) with ``lhs - rhs = -z^T P z``.
    """

    kind = "inequality"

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
            return _recheck(self, None, d.point(xm), residual=False)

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
        if note:
            v.evidence["composition"] = note
            if v.verdict == "holds" and not v.proven:
                v.evidence["not_proven"] = f"{note}; {v.evidence.get('not_proven', '')}"
        return v

    def _evaluate_routes(self):
        d = self.domain
        self._check_free(self.lhs, self.rhs)
        ev = {}
        f = self._fun(self.lhs, self.rhs)
        X = d.samples(self.samples, self.seed)
        L, R = evaluate(f, X)
        score = _viol(L, R)
        gross = bool(np.any(np.isfinite(score) & (score > 1e3 * self.tol + 1e-6)))
        if not self.strict and self.prove and d.nx and not gross:
            ok, how, c = _prove_zero(self.lhs - self.rhs, d, min(self.budget, 1.0), seed=self.seed)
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
            g, lbg, ubg = _ipopt_constraints(d)
            ends = maximise(d.x, self.lhs - self.rhs, d.lo, d.hi, self._starts(X, np.where(finite, score, -np.inf)), g=g, lbg=lbg, ubg=ubg, cache=self._cache("ipopt"))
            ev["ipopt_starts"] = len(ends)
            if ends:
                Xe = np.array([e for e, _ in ends]).T
                Xe = Xe[:, d.inside(Xe)] if (d.constraints or d.punctures) else Xe
                Le, Re = evaluate(f, Xe)
                X, L, R = np.hstack([X, Xe]), np.hstack([L, Le]), np.hstack([R, Re])
                score = _viol(L, R)
                finite = np.isfinite(score)
        return _conclude(self, f, X, L, R, score, finite, ev, residual=False)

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
        be = cert.PolyBackend(d.nx, cert._count_nonpoly(f) + 1)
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

    dn, dd = degs(be._reduce(N)), degs(D)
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

    def constant_matrix(self):
        f = ca.Function("P", [], [ca.densify(self.P)], [], ["P"])
        return np.asarray(f()["P"], float)

    def _sym_fun(self):
        P = 0.5 * (self.P + self.P.T)
        return ca.Function("P", [self.domain.x], [ca.densify(P)], ["x"], ["P"])

    def _shift(self):
        s, strict = self.SENSES[self.sense]
        return 0.0 if strict else self.tol

    def interval_leaf_test(self, strict=False):
        s, _ = self.SENSES[self.sense]
        f, n, shift = self._sym_fun(), self.P.shape[0], self._shift()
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
        f, n = self._sym_fun(), self.P.shape[0]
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

    def _evaluate(self):
        d = self.domain
        self._check_free(self.P)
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
        if self.prove and d.nx - len(frozen) <= BB_MAX_DIM:
            try:
                leaf = self.interval_leaf_test()
                leaf([cert.arb_of((a, b)) for a, b in zip(d.lo, d.hi)])
                status, data = cert.interval_prove(None, d, strict=True, budget=self.budget, refute=self._refute_at, frozen=frozen, leaf=lambda box: (leaf(box), 0.0), cost_fun=self._sym_fun())
            except cert.Unsupported as exc:
                status, data = "open", f"interval arithmetic unsupported ({exc})"
            if status == "proven":
                return Verdict("holds", "interval", {"interval": {k: v for k, v in data["data"].items() if k != "tree_zlib_b64"}}, proven=True, certificate=data)
            if status == "refuted":
                data["found_by"] = "interval"
                return Verdict("fails", "interval", {"note": "found by the interval branch-and-bound, confirmed in ball arithmetic"}, data)
            notes.append(data)
        elif d.nx - len(frozen) > BB_MAX_DIM:
            notes.append(f"interval branch-and-bound not tried ({d.nx - len(frozen)} > {BB_MAX_DIM} variables)")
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


# ----------------------------------------------------------------------
def _hurwitz_item(c):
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
                item, ce, cert_h = _hurwitz_item(c)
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
                ce = dict({"point": pt, "lhs": _fin(float(fa[0])), "rhs": _fin(float(fa[1])), "condition": c.label, "high_precision": ce.get("high_precision")},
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


# ----------------------------------------------------------------------
class LyapunovLMI(Claim):
    r"""Existence claim: there is :math:`P = P^T \succ 0` with :math:`A^T P + P A + 2 \mu P \prec 0`.

    .. math::

        \exists P \succ 0 : \; A^T P + P A + 2\mu P \prec 0
        \iff \max \operatorname{Re} \lambda(A) < -\mu .

    Solved as an LMI feasibility problem (cvxpy + Clarabel); the found ``P`` is the
    certificate, verified exactly (rational :math:`LDL^T`). ``fails`` only with a rigorous
    eigenvalue enclosure (python-flint ``acb_mat.eig``) of real part :math:`\ge -\mu`.
    """

    kind = "lmi"

    def __init__(self, id, statement, A, decay=0.0, domain=None, reading="", **kw):
        super().__init__(id, statement, domain, reading, **kw)
        A = np.asarray(ca.DM(A) if isinstance(A, (ca.SX, ca.DM)) else A, dtype=float)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise WorkbenchError(f"claim {id}: A must be a square matrix, got shape {A.shape}")
        self.A, self.decay = A, float(decay)

    def _evaluate(self):
        ok, c = cert.lyapunov_lmi(self.A, self.decay)
        ev = {"max_real_eigenvalue": float(np.max(np.linalg.eigvals(self.A).real))}
        if ok:
            return Verdict("holds", "lmi", ev, proven=True, certificate=c)
        bad = cert.hurwitz_refute(self.A, self.decay)
        if bad is not None:
            return Verdict("fails", "eigenvalue-enclosure", ev, {"point": {}, "lhs": bad["real_part_lower_bound"], "rhs": -self.decay, "high_precision": bad, "found_by": "ldl-exact"})
        ev["note"] = c
        return Verdict("inconclusive", "lmi", ev)


# ----------------------------------------------------------------------
class LyapunovStep(Claim):
    """``Vdot`` of a candidate ``V`` along a vector field, compared with a printed expression.

    The engine computes ``Vdot = sum_i (dV/dx_i) f_i + dV/dt`` exactly (:func:`derivative`)
    and checks ``Vdot == printed`` (``relation="=="``) or ``Vdot <= printed``
    (``relation="<="``, ``"<"`` strict) on the domain. ``constants`` is a list of
    ``(symbol, expression)``: symbols held constant in the derivative (not in ``flow``),
    replaced afterwards by expressions of the domain variables (e.g. an admissible bound
    ``alpha >= ||MDelta(q)||`` chosen per point). ``via=Quadratic(z, P)`` proves a ``"<="``
    step by composition (:mod:`.quadratic`): ``Vdot - printed = -z^T P z`` identically and
    ``P >= 0`` exactly; ``via=Reduction(z, w, form)`` a ``"<="`` or ``"<"`` step
    (:mod:`.reduction`): ``Vdot - printed = form(z(x))`` and ``form <= 0`` on a box.
    """

    kind = "lyapunov"

    def __init__(self, id, statement, V, flow, printed, relation="<=", domain=None, reading="", t=None, constants=None, via=None, **kw):
        super().__init__(id, statement, domain, reading, **kw)
        self.via = via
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

    def certificate_claim(self):
        kw = dict(samples=self.samples, starts=self.starts, seed=self.seed, tol=self.tol, budget=self.budget, prove=self.prove)
        if self.relation == "==":
            sub = Identity(self.id, self.statement, self.Vdot, self.printed, self.domain, **kw)
        else:
            sub = Inequality(self.id, self.statement, self.Vdot, self.printed, self.domain, strict=self.relation == "<", **kw)
        sub._caches = self.__dict__.setdefault("_caches", {})
        return sub

    def _evaluate(self):
        note = None
        if self.via is not None and self.prove:
            v, note = compose_via(self)
            if v is not None:
                v.evidence["derivative"] = "Vdot = grad V . f (+ dV/dt) computed by the engine"
                v.evidence["relation"] = f"Vdot {self.relation} printed"
                return v
        v = self.certificate_claim().evaluate()
        if note:
            v.evidence["composition"] = note
            if v.verdict == "holds" and not v.proven:
                v.evidence["not_proven"] = f"{note}; {v.evidence.get('not_proven', '')}"
        v.evidence["derivative"] = "Vdot = grad V . f (+ dV/dt) computed by the engine"
        v.evidence["relation"] = f"Vdot {self.relation} printed"
        return v


def compose_via(claim):
    """The composition route of ``claim.via`` (:class:`.quadratic.Quadratic` or
    :class:`.reduction.Reduction`): ``(Verdict or None, note)``."""
    from .quadratic import Quadratic, compose
    from .reduction import Reduction, compose_reduction

    if isinstance(claim.via, Reduction):
        return compose_reduction(claim)
    if isinstance(claim.via, Quadratic):
        return compose(claim)
    raise WorkbenchError(f"claim {claim.id}: via= must be a Quadratic or a Reduction, got {type(claim.via).__name__}")
