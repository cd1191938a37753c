"""Ball arithmetic at a point: :func:`hp_eval` (200-bit enclosures of a Function's outputs).

A ``fails`` verdict is said only when such a rigorous enclosure violates the claim by more
than its tolerance. :data:`BB_BITS` is the precision of the interval branch-and-bound.
"""
from __future__ import annotations

import numpy as np

from .walk import ArbBackend, arb_of, walk

__all__ = ["hp_eval", "arb_str", "arb_box", "HP_BITS", "BB_BITS"]

#: Precision of the high-precision confirmations (bits; 200 bits ~ 60 digits).
HP_BITS = 200
#: Precision of the interval branch-and-bound (bits).
BB_BITS = 96

def hp_eval(f, x, prec=HP_BITS):
    """Rigorous ``arb`` enclosures of the outputs of ``f`` at the double point ``x``.

    .. math:: f(x) \\in [m \\pm r], \\quad r \\approx 2^{-200} |m|
    """
    import flint

    old = flint.ctx.prec
    try:
        be = ArbBackend(prec)
        xs = [flint.arb(float(v)) for v in np.asarray(x, float).ravel()]
        return walk(f, [xs], be)
    finally:
        flint.ctx.prec = old


def arb_str(a, digits=20):
    """``a`` as ``mid +/- rad`` with ``digits`` digits."""
    return a.str(digits, radius=True)


def arb_box(lo, hi):
    """The ``arb`` balls enclosing the box ``[lo, hi]`` (one per entry)."""
    return [arb_of((a, b)) for a, b in zip(lo, hi)]
