"""Exact rational functions for the SX walk: :class:`PolyBackend` (``fmpq_mpoly``, sin/cos, atoms)."""
from __future__ import annotations

from fractions import Fraction

from .arb_backend import flint  # python-flint, imported on first use
from .ops import Unsupported

__all__ = ["PolyBackend"]


class PolyBackend:
    """Exact rational functions over ``fmpq_mpoly`` (see the module docstring).

    Parameters
    ----------
    nin : int
        Number of scalar inputs (variables ``x0 ... x{nin-1}``).
    natoms : int
        Room for opaque atoms (an upper bound: the number of non-polynomial instructions).
    max_terms : int
        Give up (:class:`Unsupported`) when a numerator or denominator grows beyond this.
    extra : sequence of str
        Names of further generators after the inputs (:attr:`extra`; e.g. the lifted norms of
        :mod:`.lift`).
    """

    def __init__(self, nin, natoms, max_terms=40000, extra=()):
        self.nin, self.natoms, self.max_terms = nin, natoms, max_terms
        names = [f"a{k}" for k in reversed(range(natoms))]
        for k in range(nin):
            names += [f"s{k}", f"c{k}"]
        names += [f"x{k}" for k in range(nin)] + list(extra)
        self.names = names
        self.ctx = flint.fmpq_mpoly_ctx.get(tuple(names), "lex")
        g = self.ctx.gens()
        self.A = list(reversed(g[:natoms]))
        self.S = [g[natoms + 2 * k] for k in range(nin)]
        self.C = [g[natoms + 2 * k + 1] for k in range(nin)]
        self.X = list(g[natoms + 2 * nin : natoms + 3 * nin])
        self.extra = list(g[natoms + 3 * nin :])  # generators after the inputs (``extra`` names)
        self.used_trig = set()
        self.relations = []  # (leading generator, relation polynomial) in creation order
        self.atoms = {}  # key -> (index, description)
        self.one = self.ctx.from_dict({(0,) * len(names): 1})
        self.zero = self.one - self.one

    # values are (N, D) pairs -------------------------------------------
    def inputs(self):
        return [(x, self.one) for x in self.X]

    def const(self, v):
        return (self.one * flint.fmpq(*Fraction(float(v)).as_integer_ratio()), self.one)

    def reduce(self, p):
        """The normal form of the polynomial ``p`` modulo the relations (raises :class:`Unsupported` past ``max_terms``)."""
        if p.is_zero():
            return p
        changed = True
        while changed:
            changed = False
            for _, rel in reversed(self.relations):
                q, r = divmod(p, rel)
                if not q.is_zero():
                    p, changed = r, True
        if len(p) > self.max_terms:
            raise Unsupported(f"polynomial grew beyond {self.max_terms} terms")
        return p

    def _norm(self, N, D):
        N, D = self.reduce(N), self.reduce(D)
        if D.is_zero():
            raise Unsupported("denominator reduces to 0")
        if N.is_zero():
            return (self.zero, self.one)
        if not D.is_constant():
            g = N.gcd(D)
            if not g.is_constant():
                N, D = N // g, D // g
        lc = D.leading_coefficient()
        if lc != 1:
            N, D = N / lc, D / lc
        return (N, D)

    def add(self, a, b):
        if a[1] == b[1]:
            return self._norm(a[0] + b[0], a[1])
        return self._norm(a[0] * b[1] + b[0] * a[1], a[1] * b[1])

    def sub(self, a, b):
        return self.add(a, self.neg(b))

    def neg(self, a):
        return (-a[0], a[1])

    def mul(self, a, b):
        return self._norm(a[0] * b[0], a[1] * b[1])

    def div(self, a, b):
        if b[0].is_zero():
            raise Unsupported("division by zero")
        return self._norm(a[0] * b[1], a[1] * b[0])

    def sq(self, a):
        return self.mul(a, a)

    def twice(self, a):
        return (2 * a[0], a[1])

    def inv(self, a):
        return self.div((self.one, self.one), a)

    def pow(self, a, b):
        N, D = b
        if not (N.is_constant() and D.is_constant()):
            return self._atom("pow", a, b)
        c = N.leading_coefficient() if not N.is_zero() else flint.fmpq(0)
        e = Fraction(int(c.p), int(c.q))
        if e.denominator != 1 or abs(e) > 64:
            return self._atom("pow", a, b)
        n = int(e)
        r = (self.one, self.one)
        base = a if n >= 0 else self.inv(a)
        for _ in range(abs(n)):
            r = self.mul(r, base)
        return r

    # trig of integer combinations of inputs ----------------------------
    def _linear(self, a):
        """``{input index: integer coefficient}`` if ``a`` is such a combination, else None."""
        N, D = a
        if not D.is_one():
            return None
        out = {}
        nv = len(self.names)
        off = self.natoms + 2 * self.nin
        for mon, c in zip(N.monoms(), N.coeffs()):
            if sum(mon) != 1 or c.q != 1:
                return None
            j = mon.index(1)
            if j < off:
                return None
            out[j - off] = int(c.p)
        del nv
        return out

    def _sincos(self, a):
        lin = self._linear(a)
        if lin is None:
            return None
        S, C = self.zero, self.one
        for j, n in lin.items():
            self._trig(j)
            sj = self.S[j] if n > 0 else -self.S[j]
            for _ in range(abs(n)):
                S, C = S * self.C[j] + C * sj, C * self.C[j] - S * sj
        return (self.reduce(S), self.one), (self.reduce(C), self.one)

    def _trig(self, j):
        if j not in self.used_trig:
            self.used_trig.add(j)
            self.relations.append((f"s{j}", self.S[j] ** 2 + self.C[j] ** 2 - 1))

    def sin(self, a):
        sc = self._sincos(a)
        return sc[0] if sc else self._atom("sin", a)

    def cos(self, a):
        sc = self._sincos(a)
        return sc[1] if sc else self._atom("cos", a)

    # opaque atoms ---------------------------------------------------------
    def _key(self, op, *args):
        return (op,) + tuple((n.str(), d.str()) for n, d in args)

    def _atom(self, op, *args):
        key = self._key(op, *args)
        if key in self.atoms:
            return (self.A[self.atoms[key][0]], self.one)
        k = len(self.atoms)
        if k >= self.natoms:
            raise Unsupported("too many atoms")
        self.atoms[key] = (k, op)
        return (self.A[k], self.one)

    def sqrt(self, a):
        key = self._key("sqrt", a)
        fresh = key not in self.atoms
        r = self._atom("sqrt", a)
        if fresh and a[1].is_one():
            self.relations.append((f"a{self.atoms[key][0]}", r[0] ** 2 - a[0]))
        return r

    def __getattr__(self, op):
        # every other operation: an opaque function of its arguments
        if op.startswith("_"):
            raise AttributeError(op)
        return lambda *args: self._atom(op, *args)

    def describe_atoms(self):
        return [f"a{k} = {op}(...)" for _, (k, op) in sorted(self.atoms.items(), key=lambda kv: kv[1][0])]

