"""Ball arithmetic for the SX walk: :class:`ArbBackend` (python-flint ``arb``) and :func:`arb_of`."""
from __future__ import annotations

__all__ = ["ArbBackend", "arb_of"]


class _Flint:
    """python-flint, imported on first use: a design file that imports :mod:`workbench.claims`
    to declare its claims does not pay flint's import (about 0.1 s) on ``workbench simulate``."""

    def __getattr__(self, name):
        import flint as module

        return getattr(module, name)


flint = _Flint()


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

