"""Proofs with certificates, and high-precision confirmation of counterexamples.

Methods (the engine tries them in this order and names the one that succeeded):

* ``polynomial-reduction`` (:func:`poly_zero`) -- the residual of an identity, walked from
  the SX graph into exact rational functions over :math:`\\mathbb{Q}` with
  :math:`s_i = \\sin x_i`, :math:`c_i = \\cos x_i` and the normal form modulo the Groebner
  basis :math:`\\{s_i^2 + c_i^2 - 1,\\ r_j^2 - A_j\\}` (:class:`.walk.PolyBackend`):

  .. math::

     r = N / D, \\quad N \\bmod G = 0 \\implies r \\equiv 0 .

* ``ldl-exact`` (:func:`ldl_exact`) -- a constant symmetric matrix (its doubles are exact
  rationals) factorised :math:`P = L D L^T` in ``fractions.Fraction``; all pivots
  :math:`d_k > 0` proves :math:`P \\succ 0` (with symmetric pivoting for ``psd``).
* ``interval`` (:func:`interval_prove`) -- branch-and-bound on the domain box with
  python-flint ``arb`` enclosures (outward rounding): every leaf box :math:`X` has
  :math:`\\sup G(X) \\le 0` (or is outside the domain's constraints), so :math:`g \\le 0`
  on the box. For definiteness, an interval :math:`LDL^T` with positive pivot enclosures.
  The certificate is the bisection tree (preorder string, deterministic split rule).
* ``lmi`` (:func:`lyapunov_lmi`) -- existence of :math:`P \\succ 0` with
  :math:`A^T P + P A \\prec 0`: solved by cvxpy (Clarabel), then re-verified *exactly*
  (rational :math:`LDL^T` of :math:`P` and :math:`-(A^T P + P A)`).

:func:`verify_certificate` re-checks a certificate from its data alone (independent of the
search that produced it). :func:`hp_eval` evaluates a Function's graph in 200-bit ball
arithmetic at a point: a ``fails`` verdict is said only when that rigorous enclosure
violates the claim by more than its tolerance.

The methods live in their own modules (:mod:`.polyzero`, :mod:`.exact`, :mod:`.interval`,
:mod:`.lmi`, :mod:`.sos`, :mod:`.balls`; the replay in :mod:`.replay`); this module keeps
their names importable from here.
"""
from __future__ import annotations

from .balls import BB_BITS, HP_BITS, arb_str, hp_eval
from .exact import ldl_exact, psd_exact
from .interval import COST_PER_INSTRUCTION, MAX_BOXES, RUNAWAY_FACTOR, box_budget, interval_matrix_pd, interval_prove, replay_tree, split_mask
from .lmi import check_lyapunov_certificate, hurwitz_refute, lyapunov_lmi
from .polyzero import count_nonpoly, poly_zero
from .replay import verify_certificate
from .sos import check_sos, sos_nonneg
from .walk import ArbBackend, PolyBackend, Unsupported, arb_of, walk

__all__ = [
    "hp_eval",
    "poly_zero",
    "ldl_exact",
    "interval_prove",
    "interval_matrix_pd",
    "lyapunov_lmi",
    "sos_nonneg",
    "check_sos",
    "hurwitz_refute",
    "verify_certificate",
    "psd_exact",
    "HP_BITS",
]

