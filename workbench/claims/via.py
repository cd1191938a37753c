"""The composition routes a claim's ``via=`` selects (:func:`compose_via`)."""
from __future__ import annotations

from ..errors import WorkbenchError
from .quadratic import Quadratic, compose
from .reduction import Reduction, compose_reduction

__all__ = ["compose_via"]


def compose_via(claim):
    """The composition route of ``claim.via`` (:class:`.quadratic.Quadratic` or
    :class:`.reduction.Reduction`): ``(Verdict or None, note)``."""
    if isinstance(claim.via, Reduction):
        return compose_reduction(claim)
    if isinstance(claim.via, Quadratic):
        return compose(claim)
    raise WorkbenchError(f"claim {claim.id}: via= must be a Quadratic or a Reduction, got {type(claim.via).__name__}")

