"""Exact rationals at a rational point for the SX walk: :class:`ExactBackend`."""
from __future__ import annotations

from fractions import Fraction

from .ops import Unsupported

__all__ = ["ExactBackend"]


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

