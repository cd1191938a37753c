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

The backends live in :mod:`.arb_backend`, :mod:`.poly_backend` and :mod:`.exact_backend`,
the instruction loop in :mod:`.ops`; this module keeps their names importable from here.
"""
from __future__ import annotations

from .arb_backend import ArbBackend, arb_of
from .exact_backend import ExactBackend
from .ops import BINARY_OPS, UNARY_OPS, Unsupported, execute
from .poly_backend import PolyBackend

__all__ = ["walk", "ArbBackend", "PolyBackend", "ExactBackend", "Unsupported", "arb_of", "UNARY_OPS", "BINARY_OPS"]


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
    outs = execute(f, inputs, backend, deadline=deadline)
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

