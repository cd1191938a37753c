"""The claims engine: every printed equation gets a computed verdict.

Kinds (:mod:`.kinds` re-exports them): :class:`Identity` (``a == b``, :mod:`.identity`),
:class:`Inequality` (``lhs <= rhs`` over a domain, :mod:`.inequality`), :class:`Definiteness`
(a symmetric matrix (semi)definite over a domain, :mod:`.definiteness`), :class:`Condition`
(a theorem's gain conditions at given gains, :mod:`.condition`), :class:`LyapunovStep`
(``Vdot`` computed by the engine along a vector field, compared with or bounded by a printed
expression) and :class:`LyapunovLMI` (:mod:`.lyapunov`), on :mod:`.base` and :mod:`.verdict`.
Composition routes (``via=``): :class:`Quadratic` (:mod:`.quadratic`) and :class:`Reduction`
(:mod:`.reduction`); without ``via=``, a quadratic form detected automatically (:mod:`.autoquad`).

Proofs (:mod:`.certify` re-exports them): identity routes (:mod:`.zero`, :mod:`.polyzero`,
:mod:`.identity_test`, :mod:`.piecewise`; a claim on ``robot.symbolic()`` read on the exact
model, :mod:`.exact_model`), exact linear algebra (:mod:`.exact`), interval
branch-and-bound (:mod:`.interval`), LMIs (:mod:`.lmi`), SOS (:mod:`.sos`), exact Hurwitz
(:mod:`.hurwitz`), strict margins (:mod:`.strict`), ball arithmetic (:mod:`.balls`) and the
replay of certificates (:mod:`.replay`). The SX walk (:mod:`.walk`) runs one instruction loop
(:mod:`.ops`) with the backends :mod:`.arb_backend`, :mod:`.poly_backend`,
:mod:`.exact_backend`. Domains (:mod:`.domain`), sampling and IPOPT (:mod:`.engine`), the
sampled verdicts' ending (:mod:`.conclude`), loading derivation files (:mod:`.sources`) and
reporting (:mod:`.reporting`).
"""
from .domain import Domain, Var
from .kinds import (
    VERDICTS,
    Claim,
    Cond,
    Condition,
    Definiteness,
    Identity,
    Inequality,
    LyapunovLMI,
    LyapunovStep,
    Verdict,
    derivative,
)
from .quadratic import Quadratic
from .reduction import Reduction
from .certify import verify_certificate
from .reporting import counts, record, table, to_json
from .sources import load_claims, source_files
from . import region  # noqa: E402,F401  registers the route of a domain over an identified region
from . import region_cert  # noqa: E402,F401  registers the replay of its certificates

__all__ = [
    "Domain",
    "Var",
    "Claim",
    "Cond",
    "Condition",
    "Definiteness",
    "Identity",
    "Inequality",
    "LyapunovStep",
    "LyapunovLMI",
    "Quadratic",
    "Reduction",
    "Verdict",
    "verify_certificate",
    "counts",
    "VERDICTS",
    "derivative",
    "record",
    "table",
    "to_json",
    "load_claims",
    "source_files",
]
