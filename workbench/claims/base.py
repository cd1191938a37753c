"""The base class of every claim kind (:class:`Claim`) and the exact derivative :func:`derivative`."""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from .domain import Domain
from .engine import seed_of
from .ties import rank

__all__ = ["Claim", "derivative", "claim_sides", "RTOL", "POLY_MAX_ANGLES", "BB_MAX_DIM", "DOMAIN_ROUTES", "DOMAIN_WRAPS"]

#: Default relative tolerance: a residual ``r`` with ``|r| / (1 + |lhs| + |rhs|)`` above this is a failure.
RTOL = 1e-9
#: An identity proven by the identity test with more sin/cos angles than this skips the
#: polynomial reduction (its expanded polynomial grows with the product of the angles' degrees).
POLY_MAX_ANGLES = 4
#: Interval branch-and-bound is tried up to this many scalar variables.
BB_MAX_DIM = 8
#: Routes tried before a claim kind's own when the domain has a non-empty attribute of this name:
#: ``{attribute: route(claim) -> Verdict or None}`` (:mod:`.region` registers ``"regions"``).
DOMAIN_ROUTES = {}
#: Applied to the verdict of a claim kind's own routes when the domain has a non-empty attribute of this name:
#: ``{attribute: wrap(claim, verdict) -> verdict}`` (:mod:`.region` wraps a proof's certificate with its region).
DOMAIN_WRAPS = {}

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
        v = None
        for attr, route in DOMAIN_ROUTES.items():  # e.g. base parameters in an identified region (.region)
            if getattr(self.domain, attr, None):
                v = route(self)
                if v is not None:
                    break
        if v is None:
            v = self._evaluate()
            for attr, wrap in DOMAIN_WRAPS.items():
                if getattr(self.domain, attr, None):
                    v = wrap(self, v)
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
        return self._all_caches().setdefault(key, {})

    def _all_caches(self):
        return self.__dict__.setdefault("_caches", {})

    def share_caches(self, other):
        """Use ``other``'s caches (built solvers) for this claim (a sub-claim of ``other``)."""
        self._caches = other._all_caches()
        return self

    # helpers -----------------------------------------------------------
    def _fun(self, *exprs):
        d = self.domain
        self.check_free(*exprs)
        return ca.Function(f"claim_{self.kind}", [d.x], [ca.densify(ca.vec(ca.SX(e))) for e in exprs], ["x"], [f"o{i}" for i in range(len(exprs))])

    def check_free(self, *exprs):
        """Raise :class:`~workbench.errors.WorkbenchError` if ``exprs`` use symbols that are not domain variables."""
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

def claim_sides(claim):
    """``(lhs, rhs, strict)`` of an inequality-like claim (an :class:`Inequality` or a
    ``"<="`` / ``"<"`` :class:`LyapunovStep`), or None for other claims."""
    if getattr(claim, "kind", None) == "lyapunov":
        if claim.relation not in ("<=", "<"):
            return None
        return claim.Vdot, claim.printed, claim.relation == "<"
    if getattr(claim, "kind", None) == "inequality":
        return claim.lhs, claim.rhs, bool(claim.strict)
    return None
