"""Lyapunov claims: :class:`LyapunovStep` (``Vdot`` along a vector field against a printed
expression) and :class:`LyapunovLMI` (existence of a quadratic Lyapunov function)."""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from . import certify as cert
from .base import Claim, derivative
from .identity import Identity
from .inequality import Inequality
from .verdict import Verdict
from .via import compose_via

__all__ = ["LyapunovStep", "LyapunovLMI"]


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
    Without ``via=``, a ``"<="`` / ``"<"`` step the other routes leave unproven is tried as
    ``printed - Vdot = x_S^T P x_S`` with the form detected automatically (:mod:`.autoquad`).
    """

    kind = "lyapunov"

    def __init__(self, id, statement, V, flow, printed, relation="<=", domain=None, reading="", t=None, constants=None, via=None, **kw):
        super().__init__(id, statement, domain, reading, **kw)
        self.via = via
        self.V = ca.SX(V)
        self.flow, self.t, self.constants = list(flow), t, list(constants or [])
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
            sub.exact_sides = self.exact_sides
        else:
            sub = Inequality(self.id, self.statement, self.Vdot, self.printed, self.domain, strict=self.relation == "<", **kw)
            sub.detect_quadratic = self.via is None
        return sub.share_caches(self)

    def exact_sides(self, rewrite):
        """``(Vdot, printed)`` with ``V``, the flow and the printed expression rebuilt by ``rewrite``
        (the exact model, :mod:`.exact_model`), ``Vdot`` differentiated again."""
        vdot = derivative(rewrite(self.V), [(x, rewrite(f)) for x, f in self.flow], self.t)
        printed = rewrite(self.printed)
        if self.constants:
            syms = ca.vertcat(*[c for c, _ in self.constants])
            vals = ca.vertcat(*[rewrite(ca.SX(v)) for _, v in self.constants])
            vdot, printed = ca.substitute(vdot, syms, vals), ca.substitute(printed, syms, vals)
        return vdot, printed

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

