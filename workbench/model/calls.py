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

Derivatives a user takes of a model output (``ca.jacobian(M(q) @ v, q)``) are built by CasADi's
AD from the nodes *inside* the model's graph, not from its outputs. Once a model call is
recorded, ``casadi.jacobian``, ``gradient``, ``jtimes`` and ``hessian`` are wrapped (same
arguments, same results; :func:`original` gives the unwrapped one): a call on an SX expression of
the recorded calls' argument symbols is recorded too (``model`` None, ``name`` the CasADi
function), at most :data:`MAX_RECORDS` of them, and the claims engine differentiates the
rebuilt expression instead. A derivative by ``Function.jacobian()`` / ``forward`` / ``reverse``,
or by a ``jacobian`` imported from casadi before the first recorded call, is not recorded.
"""
from __future__ import annotations

from collections import OrderedDict

import casadi as ca

__all__ = ["CallRecord", "record", "lookup", "operands", "apply_steps", "original", "DERIVATIVES", "EXACT_PREFIX", "MAX_RECORDS"]

#: At most this many recorded calls (oldest dropped first).
MAX_RECORDS = 1024

_BY_ELEMENT = {}  # element hash -> (CallRecord, output index, nonzero index, steps from the output)
_RECORDS = OrderedDict()  # id(CallRecord) -> CallRecord, oldest first
_DERIVATIVE_RECORDS = OrderedDict()  # the same for the recorded casadi derivatives
_SYMBOLS = {}  # element hash of a symbol in a recorded model call's arguments -> number of live records
#: Names of the claims engine's exact-model constants (``kappa_exact_<robot>``): expressions of
#: them are the engine's rebuilt ones, whose derivatives are not recorded.
EXACT_PREFIX = "kappa_exact_"
#: The casadi functions whose SX calls on recorded model outputs are recorded.
DERIVATIVES = ("jacobian", "gradient", "jtimes", "hessian")
_ORIGINAL = {}  # name -> the unwrapped casadi function


class CallRecord:
    """One call ``model.<name>(*args) -> outs`` on SX arguments (``model``: the numeric model), or
    ``casadi.<name>(*args) -> outs`` (``model`` None: a derivative, :data:`DERIVATIVES`)."""

    __slots__ = ("model", "name", "args", "outs", "elements", "symbols")

    def __init__(self, model, name, args, outs):
        self.model, self.name, self.args, self.outs = model, name, args, outs
        self.elements = []  # the recorded output nodes (kept alive: their hashes stay unique)
        self.symbols = []  # element hashes of the argument symbols (model calls)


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
            _BY_ELEMENT[e.element_hash()] = (rec, i, k, ())
            for y, how in operands(e):
                rec.elements.append(y)
                _BY_ELEMENT.setdefault(y.element_hash(), (rec, i, k, how))
    rec.symbols = [x.element_hash() for a in rec.args for x in ca.symvar(a)]
    for x in rec.symbols:
        _SYMBOLS[x] = _SYMBOLS.get(x, 0) + 1
    _keep(_RECORDS, rec)
    _wrap_derivatives()


def _register(rec):
    for i, o in enumerate(rec.outs):
        for k, e in enumerate(o.nonzeros()):
            if e.is_leaf():
                continue
            rec.elements.append(e)
            _BY_ELEMENT.setdefault(e.element_hash(), (rec, i, k, ()))
            for y, how in operands(e):
                rec.elements.append(y)
                _BY_ELEMENT.setdefault(y.element_hash(), (rec, i, k, how))


def _keep(ring, rec):
    """Append ``rec`` to ``ring``; drop the oldest records (with their entries) above MAX_RECORDS."""
    ring[id(rec)] = rec
    while len(ring) > MAX_RECORDS:
        _, old = ring.popitem(last=False)
        for e in old.elements:
            h = e.element_hash()
            if h in _BY_ELEMENT and _BY_ELEMENT[h][0] is old:
                del _BY_ELEMENT[h]
        for x in old.symbols:
            _SYMBOLS[x] -= 1
            if not _SYMBOLS[x]:
                del _SYMBOLS[x]


def original(name):
    """The unwrapped ``casadi.<name>`` (one of :data:`DERIVATIVES`)."""
    return _ORIGINAL.get(name) or getattr(ca, name)


def _record_derivative(name, args, result):
    ex = args[0] if args else None
    if not isinstance(ex, ca.SX) or not _SYMBOLS or ex.is_constant():
        return
    syms = ca.symvar(ex)
    if not any(x.element_hash() in _SYMBOLS for x in syms) or any(x.name().startswith(EXACT_PREFIX) for x in syms):
        return  # not on a recorded call, or the claims engine's own rebuilt (exact-model) expression
    outs = list(result) if isinstance(result, (list, tuple)) else [result]
    if not all(isinstance(o, ca.SX) for o in outs):
        return
    rec = CallRecord(None, name, [ca.SX(a) if isinstance(a, ca.SX) else a for a in args], outs)
    _register(rec)
    _keep(_DERIVATIVE_RECORDS, rec)


def _wrap_derivatives():
    if _ORIGINAL:
        return
    import casadi.casadi as cc

    for name in DERIVATIVES:
        orig = getattr(ca, name)

        def wrapped(*args, _orig=orig, _name=name, **kwargs):
            out = _orig(*args, **kwargs)
            _record_derivative(_name, args, out)
            return out

        wrapped.__name__, wrapped.__doc__, wrapped.__wrapped__ = name, orig.__doc__, orig
        _ORIGINAL[name] = orig
        for mod in (ca, cc):
            if getattr(mod, name, None) is orig:
                setattr(mod, name, wrapped)


def operands(e):
    """``[(y, how)]``: the operands ``y`` of the output node ``e`` that CasADi's simplifications can
    put in a user's graph in the output's place, each with ``how``, the steps that give ``y`` from
    the output (``("neg",)``, ``("inv",)``, ``("mul", c)``, ``("div", c)``, applied in order).

    CasADi rewrites ``x + (-y)`` into ``x - y`` and ``c * (-y)`` into ``-(c * y)`` (``y = -e``),
    ``c * (1 / y)`` into ``c / y`` (``y = 1 / e``: an entry of ``Minv`` that is a reciprocal), and
    ``(1 / d) * (d * y)``, ``d * (y / d)`` into ``y`` (``y = e / d``, ``y = e * d``; ``d`` a constant).
    The chain is followed through nested unary steps (``-(1 / y)``)."""
    out, how = [], ()
    while not e.is_leaf():
        op = e.op()
        if op == ca.OP_NEG:
            y, step = e.dep(0), ("neg",)
        elif op == ca.OP_INV:
            y, step = e.dep(0), ("inv",)
        elif op == ca.OP_MUL and e.dep(0).is_constant() and not e.dep(1).is_leaf():
            y, step = e.dep(1), ("div", float(e.dep(0)))
        elif op == ca.OP_MUL and e.dep(1).is_constant() and not e.dep(0).is_leaf():
            y, step = e.dep(0), ("div", float(e.dep(1)))
        elif op == ca.OP_DIV and e.dep(1).is_constant() and not e.dep(0).is_leaf():
            y, step = e.dep(0), ("mul", float(e.dep(1)))
        else:
            break
        if y.is_leaf():
            break
        how = how + (step,)
        out.append((y, how))
        e = y
    return out


def apply_steps(t, how):
    """The SX ``t`` (an output's value) taken through the steps ``how`` of :func:`lookup`."""
    for step in how:
        if step[0] == "neg":
            t = -t
        elif step[0] == "inv":
            t = 1 / t
        elif step[0] == "mul":
            t = t * step[1]
        else:
            t = t / step[1]
    return t


def lookup(element_hash):
    """``(CallRecord, output index, nonzero index, how)`` of a recorded output node (``how = ()``)
    or of an operand of one that a user's graph may hold in its place (``how``: the steps from the
    output to it, :func:`apply_steps`), or None."""
    return _BY_ELEMENT.get(element_hash)
