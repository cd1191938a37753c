r"""Piecewise operations decided on a domain's box, for the identity test (:mod:`.identity_test`).

``fmin``/``fmax``, ``fabs``, ``sign``, comparisons, ``not``/``and``/``or`` and ``if_else``
whose branch is the same on the whole box are replaced by that branch. The branch is decided
by an interval enclosure of their arguments with float endpoints rounded outward (exact where
the result is a float, so a branch that touches at a bound of the box -- where both branches
agree -- is still decided):

.. math:: \sup (a - b) \le 0 \text{ on the box} \implies \min(a, b) = a \text{ on the box}.
"""
from __future__ import annotations

import math
from fractions import Fraction

import casadi as ca

from .ops import Unsupported, execute

__all__ = ["BRANCH_OPS", "decide", "run", "IntervalBackend", "Interval", "decisions"]

#: Piecewise operations decided on the domain's box (interval enclosure of their arguments).
BRANCH_OPS = {ca.OP_FMIN, ca.OP_FMAX, ca.OP_FABS, ca.OP_SIGN, ca.OP_LT, ca.OP_LE, ca.OP_EQ, ca.OP_NE, ca.OP_IF_ELSE_ZERO,
           ca.OP_NOT, ca.OP_AND, ca.OP_OR}


def decide(op, a, b):
    """The branch of a piecewise operation on intervals ``a``, ``b`` (:class:`Interval`), or None.

    Returns ``("arg", 0 | 1)`` (the value is that argument), ``("neg", 0)`` (minus the first),
    or ``("const", c)``.
    """
    if op in (ca.OP_FMIN, ca.OP_FMAX):
        d = a - b
        le, ge = bool(d.upper() <= 0), bool(d.lower() >= 0)
        if not (le or ge):
            return None
        return ("arg", 0 if (le == (op == ca.OP_FMIN)) else 1)
    if op == ca.OP_FABS:
        return ("arg", 0) if a.lower() >= 0 else (("neg", 0) if a.upper() <= 0 else None)
    if op == ca.OP_SIGN:
        return ("const", 1) if a.lower() > 0 else (("const", -1) if a.upper() < 0 else (("const", 0) if a.is_zero() else None))
    if op == ca.OP_NOT:
        return ("const", 1) if a.is_zero() else (("const", 0) if not a.contains(0) else None)
    if op == ca.OP_IF_ELSE_ZERO:
        return ("const", 0) if a.is_zero() else (("arg", 1) if not a.contains(0) else None)
    if op in (ca.OP_AND, ca.OP_OR):
        za, zb = a.is_zero(), b.is_zero()
        na, nb = not a.contains(0), not b.contains(0)
        if op == ca.OP_AND:
            return ("const", 1) if (na and nb) else (("const", 0) if (za or zb) else None)
        return ("const", 1) if (na or nb) else (("const", 0) if (za and zb) else None)
    d = a - b
    if op == ca.OP_LT:
        return ("const", 1) if d.upper() < 0 else (("const", 0) if d.lower() >= 0 else None)
    if op == ca.OP_LE:
        return ("const", 1) if d.upper() <= 0 else (("const", 0) if d.lower() > 0 else None)
    if op == ca.OP_EQ:
        return ("const", 1) if d.is_zero() else (("const", 0) if not d.contains(0) else None)
    if op == ca.OP_NE:
        return ("const", 0) if d.is_zero() else (("const", 1) if not d.contains(0) else None)
    return None  # pragma: no cover


def run(f, inputs, backend, decisions=None, record=False):
    """Walk the SX Function ``f`` like :func:`.walk.walk` (first output only, its nonzeros), with the
    piecewise operations replaced by their ``decisions`` (instruction index -> branch); with
    ``record`` (an interval backend on the domain box), return the decisions instead."""
    dec = {} if record else decisions

    def branch(k, op, args):
        if record:
            choice = decide(op, *(args + [None] * (2 - len(args))))
            if choice is None:
                raise Unsupported(f"a piecewise operation (CasADi op {op}) is not decided on the domain's box")
            dec[k] = choice
        choice = dec.get(k) if dec is not None else None
        if choice is None:
            raise Unsupported(f"non-rational operation (CasADi op {op}) not decided on the domain's box")
        kind, v = choice
        return args[v] if kind == "arg" else (backend.neg(args[0]) if kind == "neg" else backend.const(float(v)))

    outs = execute(f, inputs, backend, hook=branch, hook_ops=BRANCH_OPS)
    return dec if record else outs[0]


class Interval:
    """Closed interval ``[lo, hi]`` with float endpoints, rounded outward (exact where the
    result is a float): branch decisions that touch at a bound of the box stay decided."""

    __slots__ = ("lo", "hi")

    def __init__(self, lo, hi):
        self.lo, self.hi = lo, hi

    def upper(self):
        return self.hi

    def lower(self):
        return self.lo

    def is_zero(self):
        return self.lo == 0 and self.hi == 0

    def contains(self, v):
        return self.lo <= v <= self.hi

    def __sub__(self, o):
        return _iv_sub(self, o)

    def __rsub__(self, o):  # pragma: no cover
        return _iv_sub(Interval(o, o), self)


def _down(fr):
    v = float(fr)
    return v if Fraction(v) <= fr else math.nextafter(v, -math.inf)


def _up(fr):
    v = float(fr)
    return v if Fraction(v) >= fr else math.nextafter(v, math.inf)


def _hull(vals):
    vals = list(vals)
    if any(v is None for v in vals):
        return Interval(-math.inf, math.inf)
    return Interval(_down(min(vals)), _up(max(vals)))


def _fr(v):
    return None if not math.isfinite(v) else Fraction(v)


def _iv_sub(a, b):
    if not all(math.isfinite(v) for v in (a.lo, a.hi, b.lo, b.hi)):
        return Interval(-math.inf, math.inf)
    return Interval(_down(Fraction(a.lo) - Fraction(b.hi)), _up(Fraction(a.hi) - Fraction(b.lo)))


class IntervalBackend:
    """Outward-rounded interval arithmetic for the branch decisions (unknown: the whole line)."""

    ALL = None

    def const(self, v):
        v = float(v)
        return Interval(v, v)

    def _ends(self, a):
        return (_fr(a.lo), _fr(a.hi))

    def add(self, a, b):
        if not all(math.isfinite(v) for v in (a.lo, a.hi, b.lo, b.hi)):
            return Interval(-math.inf, math.inf)
        return Interval(_down(Fraction(a.lo) + Fraction(b.lo)), _up(Fraction(a.hi) + Fraction(b.hi)))

    def sub(self, a, b):
        return _iv_sub(a, b)

    def neg(self, a):
        return Interval(-a.hi, -a.lo)

    def twice(self, a):
        return self.add(a, a)

    def mul(self, a, b):
        ea, eb = self._ends(a), self._ends(b)
        return _hull(x * y if x is not None and y is not None else None for x in ea for y in eb)

    def sq(self, a):
        m = self.mul(a, a)
        return Interval(0.0, m.hi) if a.lo <= 0 <= a.hi else m

    def div(self, a, b):
        if b.lo <= 0 <= b.hi:
            return Interval(-math.inf, math.inf)
        return self.mul(a, self.inv(b))

    def inv(self, a):
        if a.lo <= 0 <= a.hi or not (math.isfinite(a.lo) and math.isfinite(a.hi)):
            return Interval(-math.inf, math.inf)
        return _hull([1 / Fraction(a.lo), 1 / Fraction(a.hi)])

    def pow(self, a, b):
        if b.lo != b.hi or b.lo != int(b.lo) or abs(b.lo) > 64:
            return Interval(-math.inf, math.inf)
        n = int(b.lo)
        if n < 0:
            return self.inv(self.pow(a, Interval(-n, -n)))
        r = Interval(1.0, 1.0)
        for _ in range(n):
            r = self.mul(r, a)
        if n % 2 == 0 and a.lo <= 0 <= a.hi:
            r = Interval(0.0, r.hi)
        return r

    def sin(self, a):
        return Interval(-1.0, 1.0)

    def cos(self, a):
        return Interval(-1.0, 1.0)

    def __getattr__(self, op):
        if op.startswith("_"):
            raise AttributeError(op)
        return lambda *args: Interval(-math.inf, math.inf)


def decisions(f, domain):
    """Branches of the piecewise operations on the domain's box, or {} without any."""
    if not any(f.instruction_id(k) in BRANCH_OPS for k in range(f.n_instructions())):
        return {}
    be = IntervalBackend()
    box = [Interval(float(a), float(b)) for a, b in zip(domain.lo, domain.hi)]
    return run(f, [box], be, record=True)
