"""Walking a CasADi SX ``Function``'s instructions with another arithmetic.

The claims engine builds every expression once, as CasADi SX; the high-precision and
rigorous checks re-evaluate *the same graph* instruction by instruction
(``Function.instruction_id/input/output/constant``) in another number system:

* :class:`ArbBackend` -- python-flint ``arb`` balls (outward rounding). At a point
  (exact ``arb`` of the doubles) it is a >= 50-digit evaluation with a rigorous error
  bound; on a box (``arb`` midpoint-radius intervals) it encloses the range, the
  inclusion property behind the interval branch-and-bound of :mod:`.certify`:

  .. math::

     x \\in X \\implies f(x) \\in F(X).

* :class:`PolyBackend` -- exact rational functions ``N / D`` over python-flint's
  ``fmpq_mpoly``, with ``sin``/``cos`` of integer combinations of inputs replaced by
  ``s_i``, ``c_i`` (angle addition) and reduced modulo :math:`s_i^2 + c_i^2 - 1`; every
  other non-polynomial operation is an opaque atom keyed by its argument
  (``sqrt`` atoms reduced modulo :math:`r^2 - A`). The leading monomials of the
  relations are pairwise coprime, so they form a Groebner basis and the remainder is a
  normal form: a residual whose numerator reduces to 0 is identically zero.
* :class:`ExactBackend` -- exact rationals (``fractions.Fraction``) at a rational point;
  an operation whose value there is not rational raises :class:`Unsupported`. It decides
  ``lhs - rhs = 0`` exactly at a touching point of a strict claim.
"""
from __future__ import annotations

import time
from fractions import Fraction

import casadi as ca
import flint

__all__ = ["walk", "ArbBackend", "PolyBackend", "ExactBackend", "Unsupported", "arb_of", "UNARY_OPS", "BINARY_OPS"]


class Unsupported(Exception):
    """The backend has no counterpart for an operation (or gave up on its budget)."""


_UN = {
    ca.OP_NEG: "neg", ca.OP_SIN: "sin", ca.OP_COS: "cos", ca.OP_TAN: "tan", ca.OP_SQRT: "sqrt", ca.OP_SQ: "sq",
    ca.OP_EXP: "exp", ca.OP_LOG: "log", ca.OP_FABS: "fabs", ca.OP_INV: "inv", ca.OP_TWICE: "twice",
    ca.OP_SIGN: "sign", ca.OP_NOT: "not_", ca.OP_ATAN: "atan", ca.OP_TANH: "tanh", ca.OP_SINH: "sinh",
    ca.OP_COSH: "cosh", ca.OP_ASIN: "asin", ca.OP_ACOS: "acos", ca.OP_ERF: "erf",
}
_BIN = {
    ca.OP_ADD: "add", ca.OP_SUB: "sub", ca.OP_MUL: "mul", ca.OP_DIV: "div", ca.OP_POW: "pow",
    ca.OP_CONSTPOW: "pow", ca.OP_FMIN: "fmin", ca.OP_FMAX: "fmax", ca.OP_LT: "lt", ca.OP_LE: "le",
    ca.OP_EQ: "eq", ca.OP_NE: "ne", ca.OP_AND: "and_", ca.OP_OR: "or_", ca.OP_IF_ELSE_ZERO: "if_else_zero",
    ca.OP_ATAN2: "atan2", ca.OP_COPYSIGN: "copysign",
}

#: CasADi unary / binary operation codes -> backend method names.
UNARY_OPS, BINARY_OPS = _UN, _BIN


def walk(f, inputs, backend, deadline=None):
    """Evaluate the SX Function ``f`` with ``backend`` arithmetic.

    Parameters
    ----------
    f : casadi.Function
        An SX Function (MX Functions are expanded).
    inputs : list of sequences
        One sequence of backend values per input of ``f`` (its nonzeros, column-major).
    backend : ArbBackend or PolyBackend
    deadline : float, optional
        ``time.monotonic()`` value after which :class:`Unsupported` is raised.

    Returns
    -------
    list of list
        Per output, the backend values of its nonzeros (structural zeros as ``backend.const(0)``).
    """
    if not f.is_a("SXFunction"):
        f = f.expand()
    w = {}
    outs = [[backend.const(0.0)] * f.nnz_out(i) for i in range(f.n_out())]
    for k in range(f.n_instructions()):
        if deadline is not None and (k & 63) == 0 and time.monotonic() > deadline:
            raise Unsupported("runaway guard (wall time) reached")
        op = f.instruction_id(k)
        o = f.instruction_output(k)
        i = f.instruction_input(k)
        if op == ca.OP_INPUT:
            w[o[0]] = inputs[i[0]][i[1]]
        elif op == ca.OP_OUTPUT:
            outs[o[0]][o[1]] = w[i[0]]
        elif op == ca.OP_CONST:
            w[o[0]] = backend.const(f.instruction_constant(k))
        elif op == ca.OP_ASSIGN:
            w[o[0]] = w[i[0]]
        elif op in _UN:
            w[o[0]] = getattr(backend, _UN[op])(w[i[0]])
        elif op in _BIN:
            w[o[0]] = getattr(backend, _BIN[op])(w[i[0]], w[i[1]])
        else:
            raise Unsupported(f"CasADi operation {op}")
    # densify: place nonzeros in dense column-major order
    dense = []
    for j in range(f.n_out()):
        sp = f.sparsity_out(j)
        vals = [backend.const(0.0)] * (sp.size1() * sp.size2())
        rows, cols = sp.get_triplet()
        for nz, (r, c) in enumerate(zip(rows, cols)):
            vals[r + c * sp.size1()] = outs[j][nz]
        dense.append(vals)
    return dense


# ----------------------------------------------------------------------
def arb_of(x):
    """The exact ``arb`` of a double (or of an ``[lo, hi]`` pair: the enclosing ball)."""
    if isinstance(x, (tuple, list)):
        lo, hi = float(x[0]), float(x[1])
        if lo == hi:
            return flint.arb(lo)
        return flint.arb(lo).union(flint.arb(hi))
    return flint.arb(float(x))


class ArbBackend:
    """Ball arithmetic (python-flint ``arb``), ``prec`` bits (default 200, about 60 digits).

    Comparisons and ``if_else_zero`` return enclosures: a comparison that is not decided
    on the ball gives the ball ``[0, 1]``; ``fmax``, ``fmin``, ``fabs`` are exact on balls.
    """

    def __init__(self, prec=200):
        self.prec = prec
        flint.ctx.prec = prec

    def const(self, v):
        return flint.arb(float(v))

    # unary
    def neg(self, a):
        return -a

    def sin(self, a):
        return a.sin()

    def cos(self, a):
        return a.cos()

    def tan(self, a):
        return a.tan()

    def sqrt(self, a):
        return a.sqrt()

    def sq(self, a):
        # a**2 on a ball containing 0 is [0, max^2], tighter than a*a
        if a.lower() <= 0 <= a.upper():
            m = a.abs_upper()
            return flint.arb(0).union(m * m)
        return a * a

    def exp(self, a):
        return a.exp()

    def log(self, a):
        return a.log()

    def fabs(self, a):
        if a.lower() >= 0:
            return a
        if a.upper() <= 0:
            return -a
        return flint.arb(0).union(a.abs_upper())

    def inv(self, a):
        return 1 / a

    def twice(self, a):
        return 2 * a

    def sign(self, a):
        if a.lower() > 0:
            return flint.arb(1)
        if a.upper() < 0:
            return flint.arb(-1)
        return flint.arb(-1).union(flint.arb(1))

    def not_(self, a):
        if a.is_zero():
            return flint.arb(1)
        if not a.contains(0):
            return flint.arb(0)
        return flint.arb(0).union(flint.arb(1))

    def atan(self, a):
        return a.atan()

    def tanh(self, a):
        return a.tanh()

    def sinh(self, a):
        return a.sinh()

    def cosh(self, a):
        return a.cosh()

    def asin(self, a):
        return a.asin()

    def acos(self, a):
        return a.acos()

    def erf(self, a):
        return a.erf()

    # binary
    def add(self, a, b):
        return a + b

    def sub(self, a, b):
        return a - b

    def mul(self, a, b):
        return a * b

    def div(self, a, b):
        return a / b

    def pow(self, a, b):
        if b.is_exact() and b.is_integer():
            n = int(b.unique_fmpz())
            if n >= 0:
                if n % 2 == 0 and n > 0:
                    return self.sq(a) ** (n // 2)
                return a**n
            return 1 / (a ** (-n))
        return a**b

    def fmin(self, a, b):
        return a.min(b)

    def fmax(self, a, b):
        return a.max(b)

    def _cmp(self, true, false):
        if true:
            return flint.arb(1)
        if false:
            return flint.arb(0)
        return flint.arb(0).union(flint.arb(1))

    def lt(self, a, b):
        return self._cmp(a < b, a >= b)

    def le(self, a, b):
        return self._cmp(a <= b, a > b)

    def eq(self, a, b):
        return self._cmp(a == b, a != b)

    def ne(self, a, b):
        return self._cmp(a != b, a == b)

    def and_(self, a, b):
        return self._cmp(not a.contains(0) and not b.contains(0), a.is_zero() or b.is_zero())

    def or_(self, a, b):
        return self._cmp(not a.contains(0) or not b.contains(0), a.is_zero() and b.is_zero())

    def if_else_zero(self, c, x):
        if c.is_zero():
            return flint.arb(0)
        if not c.contains(0):
            return x
        return flint.arb(0).union(x)

    def atan2(self, a, b):
        return flint.arb.atan2(a, b)

    def copysign(self, a, b):
        return self.fabs(a) * self.sign(b)


# ----------------------------------------------------------------------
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
    """

    def __init__(self, nin, natoms, max_terms=40000):
        self.nin, self.natoms, self.max_terms = nin, natoms, max_terms
        names = [f"a{k}" for k in reversed(range(natoms))]
        for k in range(nin):
            names += [f"s{k}", f"c{k}"]
        names += [f"x{k}" for k in range(nin)]
        self.names = names
        self.ctx = flint.fmpq_mpoly_ctx.get(tuple(names), "lex")
        g = self.ctx.gens()
        self.A = list(reversed(g[:natoms]))
        self.S = [g[natoms + 2 * k] for k in range(nin)]
        self.C = [g[natoms + 2 * k + 1] for k in range(nin)]
        self.X = list(g[natoms + 2 * nin :])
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

    def _reduce(self, p):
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
        N, D = self._reduce(N), self._reduce(D)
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
        return (self._reduce(S), self.one), (self._reduce(C), self.one)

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


# ----------------------------------------------------------------------
class ExactBackend:
    r"""Exact rational arithmetic (``fractions.Fraction``) at a rational point.

    Used to verify a touching point of a strict claim exactly (:mod:`.strict`): with exact
    rational inputs, ``+ - * /`` and integer powers stay rational. A transcendental
    operation is exact only where its value is rational, e.g. :math:`\sin 0 = 0`,
    :math:`\cos 0 = 1`, :math:`\exp 0 = 1`, :math:`\log 1 = 0`, and :math:`\sqrt{p^2/q^2} =
    p/q`; anywhere else, and for ``nan``/``inf`` constants or division by zero, the walk
    raises :class:`Unsupported` (no value is ever approximated).

    Parameters
    ----------
    max_bits : int
        Give up (:class:`Unsupported`) when a numerator or denominator grows beyond this
        many bits (a deep graph at a point with large denominators).
    """

    def __init__(self, max_bits=200000):
        self.max_bits = max_bits

    def _ok(self, v):
        if v.numerator.bit_length() > self.max_bits or v.denominator.bit_length() > self.max_bits:
            raise Unsupported(f"exact value beyond {self.max_bits} bits")
        return v

    def const(self, v):
        v = float(v)
        if v != v or v in (float("inf"), float("-inf")):
            raise Unsupported("non-finite constant")
        return Fraction(v)

    def _at(self, a, where, value, op):
        if a == where:
            return Fraction(value)
        raise Unsupported(f"{op} of {a} is not rational")

    # unary
    def neg(self, a):
        return -a

    def sin(self, a):
        return self._at(a, 0, 0, "sin")

    def cos(self, a):
        return self._at(a, 0, 1, "cos")

    def tan(self, a):
        return self._at(a, 0, 0, "tan")

    def sinh(self, a):
        return self._at(a, 0, 0, "sinh")

    def cosh(self, a):
        return self._at(a, 0, 1, "cosh")

    def tanh(self, a):
        return self._at(a, 0, 0, "tanh")

    def atan(self, a):
        return self._at(a, 0, 0, "atan")

    def asin(self, a):
        return self._at(a, 0, 0, "asin")

    def acos(self, a):
        return self._at(a, 1, 0, "acos")

    def erf(self, a):
        return self._at(a, 0, 0, "erf")

    def exp(self, a):
        return self._at(a, 0, 1, "exp")

    def log(self, a):
        return self._at(a, 1, 0, "log")

    def sqrt(self, a):
        import math

        if a < 0:
            raise Unsupported("sqrt of a negative number")
        p, q = math.isqrt(a.numerator), math.isqrt(a.denominator)
        if p * p != a.numerator or q * q != a.denominator:
            raise Unsupported(f"sqrt of {a} is not rational")
        return Fraction(p, q)

    def sq(self, a):
        return self._ok(a * a)

    def fabs(self, a):
        return abs(a)

    def inv(self, a):
        if a == 0:
            raise Unsupported("division by zero")
        return 1 / a

    def twice(self, a):
        return 2 * a

    def sign(self, a):
        return Fraction((a > 0) - (a < 0))

    def not_(self, a):
        return Fraction(int(a == 0))

    # binary
    def add(self, a, b):
        return self._ok(a + b)

    def sub(self, a, b):
        return self._ok(a - b)

    def mul(self, a, b):
        return self._ok(a * b)

    def div(self, a, b):
        if b == 0:
            raise Unsupported("division by zero")
        return self._ok(a / b)

    def pow(self, a, b):
        if b.denominator == 1 and abs(b.numerator) <= 64:
            if b < 0 and a == 0:
                raise Unsupported("division by zero")
            return self._ok(a ** int(b))
        if b == Fraction(1, 2):
            return self.sqrt(a)
        raise Unsupported(f"power {b} is not an integer")

    def fmin(self, a, b):
        return min(a, b)

    def fmax(self, a, b):
        return max(a, b)

    def lt(self, a, b):
        return Fraction(int(a < b))

    def le(self, a, b):
        return Fraction(int(a <= b))

    def eq(self, a, b):
        return Fraction(int(a == b))

    def ne(self, a, b):
        return Fraction(int(a != b))

    def and_(self, a, b):
        return Fraction(int(a != 0 and b != 0))

    def or_(self, a, b):
        return Fraction(int(a != 0 or b != 0))

    def if_else_zero(self, c, x):
        return x if c != 0 else Fraction(0)

    def atan2(self, a, b):
        if a == 0 and b > 0:
            return Fraction(0)
        raise Unsupported("atan2 value is not rational")

    def copysign(self, a, b):
        return abs(a) if b >= 0 else -abs(a)
