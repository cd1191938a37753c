"""Components (controller, observer, reference, disturbance) and the standard library.

:mod:`.base` defines the four roles; :mod:`.controllers`, :mod:`.observers`,
:mod:`.references` and :mod:`.disturbances` hold the standard components, registered by
kind name in :data:`KINDS` (what a scenario's ``kind = "..."`` selects).
"""
from __future__ import annotations

from . import controllers, disturbances, observers, references
from .base import Component, Context, Controller, Disturbance, Observer, Param, Reference
from ..errors import WorkbenchError

__all__ = ["Component", "Context", "Controller", "Observer", "Reference", "Disturbance", "Param", "KINDS",
           "ROLES", "by_kind", "controllers", "observers", "references", "disturbances"]


def _kinds(module):
    return {name: getattr(module, name) for name in module.__all__}


#: ``{role: class}``: the component roles of a design, in display order.
ROLES = {"controller": Controller, "observer": Observer, "reference": Reference, "disturbance": Disturbance}

#: ``{role: {kind: factory}}``: the standard components by name.
KINDS = {
    "controller": _kinds(controllers),
    "observer": _kinds(observers),
    "reference": _kinds(references),
    "disturbance": _kinds(disturbances),
}


def by_kind(role, kind):
    """The standard component ``kind`` of ``role`` (factory called with its defaults)."""
    known = KINDS[role]
    if kind not in known:
        raise WorkbenchError(f"unknown {role} kind {kind!r}; known: {', '.join(sorted(known))}")
    return known[kind]()
