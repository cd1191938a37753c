"""Symbolic calls of the numeric model's Functions, recorded for the claims engine.

``robot.symbolic()`` (no parameterization) is a graph of float constants that CasADi folds
when it builds the graph, differently along different algorithms (CRBA for ``M``, RNEA for
``h``): an identity that holds by the structure of rigid-body dynamics is not a formal
identity of those graphs. Each call of one of its Functions on SX arguments is recorded here
(:func:`record`): the call's Function name, arguments and outputs. The claims engine
(:mod:`workbench.claims.exact_model`) reads a claim's graph back through this record and
replaces every recorded output by the same Function of ``robot.symbolic("constants")`` (the
exact model: every constant a symbol of ``kappa``) on the rewritten arguments.

Recording changes nothing in the user's graph, in the numeric results or in the generated C
(the outputs are the ones CasADi built); it keeps the recorded SX objects alive, at most the
last :data:`MAX_RECORDS` calls (older records are dropped with their entries: a claim whose
calls were dropped is not read on the exact model, and stays unproven rather than wrong).
"""
from __future__ import annotations

from collections import OrderedDict

import casadi as ca

__all__ = ["CallRecord", "record", "lookup", "MAX_RECORDS"]

#: At most this many recorded calls (oldest dropped first).
MAX_RECORDS = 1024

_BY_ELEMENT = {}  # element hash -> (CallRecord, output index, nonzero index, sign)
_RECORDS = OrderedDict()  # id(CallRecord) -> CallRecord, oldest first


class CallRecord:
    """One call ``model.<name>(*args) -> outs`` on SX arguments (``model``: the numeric model)."""

    __slots__ = ("model", "name", "args", "outs", "elements", "twins")

    def __init__(self, model, name, args, outs):
        self.model, self.name, self.args, self.outs = model, name, args, outs
        self.elements = []  # the recorded output nodes (kept alive: their hashes stay unique)
        self.twins = {}  # cache for the claims engine


def record(model, name, args, result):
    """Record ``model.<name>(*args) == result`` when an argument is SX (no-op otherwise)."""
    if not any(isinstance(a, ca.SX) for a in args):
        return
    outs = list(result) if isinstance(result, (list, tuple)) else [result]
    if not all(isinstance(o, ca.SX) for o in outs):
        return
    rec = CallRecord(model, name, [ca.SX(a) for a in args], outs)
    for i, o in enumerate(outs):
        for k, e in enumerate(o.nonzeros()):
            if e.is_leaf():  # a symbol or a constant (small constants are shared nodes): never recorded
                continue
            rec.elements.append(e)
            _BY_ELEMENT[e.element_hash()] = (rec, i, k, 1)
            if e.op() == ca.OP_NEG and not e.dep(0).is_leaf():
                # CasADi simplifies x + (-y) into x - y: the operand y of a negated output is minus the output
                y = e.dep(0)
                rec.elements.append(y)
                _BY_ELEMENT.setdefault(y.element_hash(), (rec, i, k, -1))
    _RECORDS[id(rec)] = rec
    while len(_RECORDS) > MAX_RECORDS:
        _, old = _RECORDS.popitem(last=False)
        for e in old.elements:
            h = e.element_hash()
            if h in _BY_ELEMENT and _BY_ELEMENT[h][0] is old:
                del _BY_ELEMENT[h]


def lookup(element_hash):
    """``(CallRecord, output index, nonzero index, sign)`` of a recorded output node (``sign = -1``:
    the operand of a negated output), or None."""
    return _BY_ELEMENT.get(element_hash)
