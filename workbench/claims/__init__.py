"""The claims engine: every printed equation gets a computed verdict.

Kinds (:mod:`.kinds`): :class:`Identity` (``a == b``), :class:`Inequality`
(``lhs <= rhs`` over a domain), :class:`Definiteness` (a symmetric matrix (semi)definite
over a domain), :class:`Condition` (a theorem's gain conditions at given gains),
:class:`LyapunovStep` (``Vdot`` computed by the engine along a vector field, compared with
or bounded by a printed expression). Domains (:mod:`.domain`), machinery (:mod:`.engine`),
loading derivation files (:mod:`.sources`) and reporting (:mod:`.reporting`).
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
