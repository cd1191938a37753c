r"""Guarded norms as lifted variables: ``||v|| = r``, ``r >= 0``, ``r^2 = v^T v`` (route ``lifted-norms``).

A residual ``lhs - rhs`` that uses a vector only through its Euclidean norm (the guarded
``if_else(v^T v > 0, sqrt(v^T v), 0)`` of a law, or its square ``v^T v``) is re-read in the
exact rational-function arithmetic of :class:`.poly_backend.PolyBackend` with one extra
variable ``l_i`` per norm, the smallest in the lexicographic order:

* every guard ``0 < A_i`` (``A_i`` a sum of squares, built by ``sq`` / ``a*a`` and sums, so
  ``A_i >= 0``) is decided by a case: true (``A_i > 0``, ``sqrt(A_i) = l_i > 0``, relation
  :math:`l_i^2 - A_i`) or false (``A_i = 0``, relation :math:`A_i`); ``if_else_zero`` and
  ``not`` follow the case, so each case reproduces the SX graph's own value exactly;
* the numerator and denominator are reduced to their normal form modulo a Groebner basis
  (SymPy, lex order, the ``x`` above the ``l``) of those relations and the ``sin``/``cos``
  ones: the ``x`` that enter only through ``A_i`` disappear;
* ``sqrt`` of a sum of squares without a guard (``casadi.norm_2``) is lifted the same way
  (``l_i``, or 0 in the false case);
* the sign of each reduced polynomial is read off its monomials: every generator in it is
  nonnegative on the case's region (``l_i``, ``exp`` atoms, variables with ``lo >= 0``), all
  coefficients share one sign, and one monomial has only strictly positive generators
  (``l_i`` of a true case, ``exp`` atoms, ``lo > 0``), so the polynomial is never 0;
  otherwise ``N/D < 0`` is shown by interval bisection of the generators left in ``N`` and
  ``D`` (monomial-wise enclosures with ``arb`` endpoints; ``l_i`` in ``[0, sup sqrt(A_i)]``,
  ``exp`` atoms in their enclosure, each generator's range taken independently).

The claim holds (strictly: ``lhs < rhs`` at every point) when ``N/D < 0`` in every case. The
certificate lists the guards and, per case, the reduced ``N`` and ``D``, their signs and the
number of boxes; :func:`verify_lifted` recomputes them from the claim (a changed or missing
case fails the replay).
"""
from __future__ import annotations

import itertools
from fractions import Fraction

import casadi as ca

from .arb_backend import flint
from .ops import Unsupported
from .poly_backend import PolyBackend
from .walk import walk

__all__ = ["LiftBackend", "lifted_sign", "try_lifted", "verify_lifted"]

MAX_GUARDS = 4
MAX_BOXES = 20000  # interval bisection of a reduced form
MAX_RELATION_TERMS = 400  # the SymPy Groebner basis stays small


class _Nonneg(tuple):
    """A value built as a sum of squares (so ``>= 0`` for real inputs)."""


class LiftBackend(PolyBackend):
    """:class:`PolyBackend` with lifted norm variables ``l0 ... l{nlift-1}`` (see the module docstring).

    Parameters
    ----------
    nin, natoms : int
        As for :class:`PolyBackend`.
    nlift : int
        Room for lifted norms.
    case : dict
        Guard key (the ``A_i`` numerator string) -> bool; a new guard is taken true.
    """

    def __init__(self, nin, natoms, nlift, case):
        super().__init__(nin, natoms, 40000, extra=[f"l{k}" for k in range(nlift)])
        self.L = self.extra
        self.case, self.guards = dict(case), {}  # key -> (index, A)
        self.atom_args = {}

    def _atom(self, op, *args):
        r = super()._atom(op, *args)
        self.atom_args[self.atoms[self._key(op, *args)][0]] = (op, args)
        return r

    def _constant(self, a):
        N, D = a
        if not (N.is_constant() and D.is_constant()):
            return None
        n = N.leading_coefficient() if not N.is_zero() else flint.fmpq(0)
        return Fraction(int(n.p), int(n.q)) / Fraction(int(D.leading_coefficient().p), int(D.leading_coefficient().q))

    def _bool(self, v):
        return (self.one if v else self.zero, self.one)

    def sq(self, a):
        return _Nonneg(super().sq(a))

    def mul(self, a, b):
        r = super().mul(a, b)
        return _Nonneg(r) if (a[0] == b[0] and a[1] == b[1]) else r

    def add(self, a, b):
        r = super().add(a, b)
        return _Nonneg(r) if isinstance(a, _Nonneg) and isinstance(b, _Nonneg) else r

    def _guard(self, b):
        """The case (True: ``A > 0``) of the sum of squares ``b = A``, registered on first use."""
        key = b[0].str()
        if key not in self.guards:
            self.guards[key] = (len(self.guards), b[0])
            if len(self.guards) > len(self.L):
                raise Unsupported("too many guarded norms")
        return self.case.get(key, True)

    def lt(self, a, b):
        if self._constant(a) == 0 and isinstance(b, _Nonneg) and b[1].is_one() and not b[0].is_constant():
            return self._bool(self._guard(b))
        raise Unsupported("a comparison other than 0 < (sum of squares)")

    def not_(self, a):
        c = self._constant(a)
        if c not in (0, 1):
            raise Unsupported("not of an undecided condition")
        return self._bool(c == 0)

    def if_else_zero(self, c, a):
        v = self._constant(c)
        if v is None:
            raise Unsupported("if_else of an undecided condition")
        return a if v != 0 else (self.zero, self.one)

    def sqrt(self, a):
        c = self._constant(a)
        if c is not None:
            if c >= 0:
                n, d = _isqrt(c.numerator), _isqrt(c.denominator)
                if n is not None and d is not None:
                    return (self.one * flint.fmpq(n, d), self.one)
            raise Unsupported("sqrt of a constant that is not a rational square")
        if a[1].is_one() and (a[0].str() in self.guards or isinstance(a, _Nonneg)):
            # a guarded norm's sqrt(A), or sqrt of a sum of squares (casadi.norm_2): l, or 0 if A = 0
            return (self.L[self.guards[a[0].str()][0]], self.one) if self._guard(a) else (self.zero, self.one)
        raise Unsupported("sqrt of an expression that is neither a guarded norm nor a sum of squares")


def _isqrt(n):
    import math

    r = math.isqrt(n)
    return r if r * r == n else None


def _groebner(be, rels):
    """Groebner basis (lex, the backend's generator order) of ``rels`` as backend polynomials."""
    import sympy as sp

    used = sorted({i for p in rels for m in p.monoms() for i, e in enumerate(m) if e}, )
    if not used:
        return rels
    if sum(len(p) for p in rels) > MAX_RELATION_TERMS:
        raise Unsupported(f"relations over {MAX_RELATION_TERMS} terms")
    gens = sp.symbols([be.names[i] for i in used])

    def to_sp(p):
        return sp.Poly.from_dict({tuple(m[i] for i in used): sp.Rational(int(c.p), int(c.q)) for m, c in zip(p.monoms(), p.coeffs())}, *gens)

    G = sp.groebner([to_sp(p).as_expr() for p in rels], *gens, order="lex")
    out = []
    n = len(be.names)
    for g in G.exprs:
        d = {}
        for m, c in sp.Poly(g, *gens).terms():
            full = [0] * n
            for i, e in zip(used, m):
                full[i] = e
            d[tuple(full)] = flint.fmpq(int(c.p), int(c.q))
        out.append(be.ctx.from_dict(d))
    return out


def _nf(p, basis):
    changed = True
    while changed and not p.is_zero():
        changed = False
        for g in basis:
            q, r = divmod(p, g)
            if not q.is_zero():
                p, changed = r, True
    return p


def _sign(p, be, d, case):
    """+1 / -1 if the monomials fix the sign of ``p`` (never 0) on the case's region, else 0."""
    nn, pos = set(), set()
    off = be.natoms + 2 * be.nin
    for key, (k, op) in be.atoms.items():
        if op == "exp":
            nn.add(be.natoms - 1 - k)
            pos.add(be.natoms - 1 - k)
    for j, (lo, hi) in enumerate(zip(d.lo, d.hi)):
        if lo >= 0:
            nn.add(off + j)
        if lo > 0:
            pos.add(off + j)
    for i, on in enumerate(case):
        nn.add(off + be.nin + i)
        if on:
            pos.add(off + be.nin + i)
    if p.is_zero():
        return 0
    signs, strict = set(), False
    for m, c in zip(p.monoms(), p.coeffs()):
        used = {i for i, e in enumerate(m) if e}
        if not used <= nn:
            return 0
        signs.add(c > 0)
        strict = strict or used <= pos
    if len(signs) == 1 and strict:
        return 1 if signs.pop() else -1
    return 0


def _imul(a, b):
    c = [a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1]]
    return (min((x.lower() for x in c), key=float), max((x.upper() for x in c), key=float))


def _enc(q, G):
    """Monomial-wise interval enclosure (``arb`` endpoints) of the polynomial ``q`` on the ranges ``G``."""
    arb = flint.arb
    lo, hi = arb(0), arb(0)
    for m, c in zip(q.monoms(), q.coeffs()):
        t = (arb(c), arb(c))
        for i, e in enumerate(m):
            for _ in range(e):
                if G[i] is None:
                    return None
                t = _imul(t, G[i])
        lo, hi = (lo + t[0]).lower(), (hi + t[1]).upper()
    return (lo, hi) if lo.is_finite() and hi.is_finite() else None


def _ranges(be, d):
    """Per generator a range (``arb`` endpoints) that contains its values on the domain (None: unknown)."""
    arb = flint.arb
    G = [None] * len(be.names)
    off = be.natoms + 2 * be.nin
    for j, (lo, hi) in enumerate(zip(d.lo, d.hi)):
        G[off + j] = (arb(lo), arb(hi))
        G[be.natoms + 2 * j] = G[be.natoms + 2 * j + 1] = (arb(-1), arb(1))
    for k in sorted(be.atom_args):
        op, args = be.atom_args[k]
        if op == "exp" and args[0][1].is_one():
            a = _enc(args[0][0], G)
            if a is not None:
                G[be.natoms - 1 - k] = (a[0].exp().lower(), a[1].exp().upper())
    for key, (i, A) in be.guards.items():
        a = _enc(A, G)
        if a is not None:
            G[off + be.nin + i] = (arb(0), a[1].sqrt().upper() if a[1] > 0 else arb(0))
    return G


def _side(v):
    return 0 if v is None else (1 if v[0] > 0 else (-1 if v[1] < 0 else 0))


def _bisect(N, D, G, limit):
    """Number of boxes on each of which ``N/D < 0`` by enclosures (bisecting the generators in
    ``N`` and ``D``), or None past ``limit`` boxes or with a generator of unknown range."""
    gens = sorted({i for p in (N, D) for m in p.monoms() for i, e in enumerate(m) if e})
    if any(G[i] is None for i in gens):
        return None
    stack, leaves, seen = [list(G)], 0, 0
    while stack:
        box = stack.pop()
        seen += 1
        if seen > limit:
            return None
        if _side(_enc(N, box)) * _side(_enc(D, box)) == -1:
            leaves += 1
            continue
        j = max(gens, key=lambda i: float(box[i][1] - box[i][0]))
        lo, hi = box[j]
        mid = ((lo + hi) / 2).mid()
        for part in ((lo, mid), (mid, hi)):
            nb = list(box)
            nb[j] = part
            stack.append(nb)
    return leaves


def lifted_sign(expr, d, budget=1.5):
    """Prove ``expr < 0`` on the domain ``d`` by lifted norms: (True, data) or (False, why).

    ``budget`` (seconds, times 4) bounds the exact walks; past it the route gives up.
    """
    import time

    deadline = time.monotonic() + 4.0 * budget
    f = ca.Function("g", [d.x], [ca.SX(expr)], ["x"], ["g"])
    nsqrt = sum(1 for k in range(f.n_instructions()) if f.instruction_id(k) == ca.OP_SQRT)
    if nsqrt == 0:
        return False, "no square root"
    natoms = sum(1 for k in range(f.n_instructions()) if f.instruction_id(k) not in (ca.OP_ADD, ca.OP_SUB, ca.OP_MUL, ca.OP_DIV, ca.OP_CONST, ca.OP_INPUT, ca.OP_OUTPUT)) + 1
    nlift = min(nsqrt, MAX_GUARDS)
    try:
        be = LiftBackend(d.nx, natoms, nlift, {})
        walk(f, [be.inputs()], be, deadline=deadline)
        keys = sorted(be.guards, key=lambda k: be.guards[k][0])
        if not keys:
            return False, "no guarded norm"
        cases = []
        for assign in itertools.product([True, False], repeat=len(keys)):
            be = LiftBackend(d.nx, natoms, nlift, dict(zip(keys, assign)))
            (N, D) = walk(f, [be.inputs()], be, deadline=deadline)[0][0]
            if sorted(be.guards, key=lambda k: be.guards[k][0]) != keys:
                return False, "the guards differ between cases"
            rels = [rel for _, rel in be.relations]
            for key, on in zip(keys, assign):
                i, A = be.guards[key]
                rels.append(be.L[i] ** 2 - A if on else A)
            if time.monotonic() > deadline:
                return False, "lifted norms: over the time budget"
            basis = _groebner(be, rels)
            Nr, Dr = _nf(N, basis), _nf(D, basis)
            sn, sd = _sign(Nr, be, d, assign), _sign(Dr, be, d, assign)
            boxes = 0 if sn * sd == -1 else _bisect(Nr, Dr, _ranges(be, d), MAX_BOXES)
            cases.append({"case": list(assign), "N": Nr.str(), "D": Dr.str(), "signs": [sn, sd], "boxes": boxes})
            if boxes is None:
                return False, f"case {list(assign)}: the reduced residual's sign is fixed neither by its monomials nor by interval bisection (N {len(Nr)} terms, D {len(Dr)} terms)"
    except Unsupported as exc:
        return False, f"lifted norms: {exc}"
    except (ValueError, OverflowError, ZeroDivisionError) as exc:  # e.g. a NaN or inf constant of the graph
        return False, f"lifted norms: not exact ({exc})"
    return True, {"guards": len(keys), "cases": cases, "atoms": be.describe_atoms()}


def try_lifted(claim):
    """(Verdict, "") if the claim is proven by lifted norms, else (None, why)."""
    from .verdict import Verdict

    ok, data = lifted_sign(claim.lhs - claim.rhs, claim.domain, claim.budget)
    if not ok:
        return None, data
    c = {"method": "lifted-norms", "data": data}
    ev = {"lifted_norms": f"{data['guards']} guarded norm(s) lifted, {len(data['cases'])} cases, lhs - rhs < 0 in each by its exact reduced form"}
    return Verdict("holds", "lifted-norms", ev, proven=True, certificate=c), ""


def verify_lifted(claim, c):
    """Replay a ``lifted-norms`` certificate: recompute every case's reduced form and signs."""
    ok, data = lifted_sign(claim.lhs - claim.rhs, claim.domain, max(claim.budget, 6.0))
    return bool(ok) and data["cases"] == c["data"]["cases"] and data["guards"] == c["data"]["guards"]
