"""Claim kinds: identity, inequality, definiteness, condition, Lyapunov step.

Every claim computes its own verdict with :meth:`Claim.evaluate`:

* ``holds`` -- ``proven: true`` with a certificate (:mod:`.certify`: polynomial
  reduction, exact rational LDL^T, interval branch-and-bound, LMI), or ``proven: false``
  when only unrefuted by dense seeded sampling plus IPOPT maximisation of the
  residual/violation from several starts; the evidence says which, with the number of
  samples, the largest residual or violation found and the domain;
* ``fails`` -- with a counterexample ``{"point", "lhs", "rhs", "high_precision"}``
  confirmed in 200-bit ball arithmetic (the SX graph walked with python-flint ``arb``)
  to violate the claim by more than its tolerance;
* ``inconclusive`` -- the expressions are undefined (NaN/inf) somewhere on the domain and
  nothing was refuted, or the worst point found did not survive direct re-evaluation, or
  a strict claim (``<``, ``>``, ``pd``, ``nd``) is unproven and its smallest margin found is
  within the tolerance of 0 (evidence ``margin``: the margin and where it was found).

A strict claim never holds at a zero margin (:mod:`.strict`): before ``holds (unrefuted)``
it is tried at exact points near its worst samples (rational or algebraic, evaluated
exactly; an exact :math:`LDL^T` for matrices) and, at a margin within the tolerance, for
failing everywhere (:math:`l - r`, :math:`(P + P^T)/2` or its determinant identically 0);
either gives ``fails`` with the exact point or the proof. Non-strict claims keep their
tolerance and their proofs.

No verdict is typed by hand: derivation files only state expressions and domains.

The kinds live in their own modules (:mod:`.identity`, :mod:`.inequality`,
:mod:`.definiteness`, :mod:`.condition`, :mod:`.lyapunov`) on the base :mod:`workbench.claims.base` and the
result :mod:`.verdict`; this module keeps their names importable from here.
"""
from __future__ import annotations

from .base import BB_MAX_DIM, POLY_MAX_ANGLES, RTOL, Claim, derivative
from .condition import Cond, Condition, hurwitz_item
from .conclude import conclude, ipopt_constraints, recheck, relative_residual, relative_violation, strict_margin
from .definiteness import Definiteness
from .identity import Identity
from .inequality import Inequality
from .lyapunov import LyapunovLMI, LyapunovStep
from .verdict import VERDICTS, Verdict
from .via import compose_via
from .zero import prove_zero

__all__ = [
    "Verdict",
    "Claim",
    "Identity",
    "Inequality",
    "Definiteness",
    "Condition",
    "Cond",
    "LyapunovStep",
    "LyapunovLMI",
    "derivative",
    "VERDICTS",
]

