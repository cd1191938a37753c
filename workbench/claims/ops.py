"""The instruction loop shared by every walk of a CasADi SX ``Function`` (:func:`execute`).

:func:`.walk.walk` (a backend's arithmetic on every operation) and :func:`.piecewise.run`
(piecewise operations replaced by decided branches) are this loop with a ``hook``.
"""
from __future__ import annotations

import time

import casadi as ca

__all__ = ["execute", "Unsupported", "UNARY_OPS", "BINARY_OPS"]


class Unsupported(Exception):
    """The backend has no counterpart for an operation (or gave up on its budget)."""


_UN = {
    ca.OP_NEG: "neg", ca.OP_SIN: "sin", ca.OP_COS: "cos", ca.OP_TAN: "tan", ca.OP_SQRT: "sqrt", ca.OP_SQ: "sq",
    ca.OP_EXP: "exp", ca.OP_LOG: "log", ca.OP_FABS: "fabs", ca.OP_INV: "inv", ca.OP_TWICE: "twice",
    ca.OP_SIGN: "sign", ca.OP_NOT: "not_", ca.OP_ATAN: "atan", ca.OP_TANH: "tanh", ca.OP_SINH: "sinh",
    ca.OP_COSH: "cosh", ca.OP_ASIN: "asin", ca.OP_ACOS: "acos", ca.OP_ERF: "erf",
}
_BIN = {
    ca.OP_ADD: "add", ca.OP_SUB: "sub", ca.OP_MUL: "mul", ca.OP_DIV: "div", ca.OP_POW: "pow",
    ca.OP_CONSTPOW: "pow", ca.OP_FMIN: "fmin", ca.OP_FMAX: "fmax", ca.OP_LT: "lt", ca.OP_LE: "le",
    ca.OP_EQ: "eq", ca.OP_NE: "ne", ca.OP_AND: "and_", ca.OP_OR: "or_", ca.OP_IF_ELSE_ZERO: "if_else_zero",
    ca.OP_ATAN2: "atan2", ca.OP_COPYSIGN: "copysign",
}

#: CasADi unary / binary operation codes -> backend method names.
UNARY_OPS, BINARY_OPS = _UN, _BIN


def execute(f, inputs, backend, deadline=None, hook=None, hook_ops=()):
    """Run the instructions of the SX Function ``f`` with ``backend`` arithmetic.

    Parameters
    ----------
    f : casadi.Function
        An SX Function.
    inputs : list of sequences
        One sequence of backend values per input of ``f`` (its nonzeros, column-major).
    backend : object
        ``const(v)`` and one method per name of :data:`UNARY_OPS` / :data:`BINARY_OPS`.
    deadline : float, optional
        ``time.monotonic()`` value after which :class:`Unsupported` is raised.
    hook : callable, optional
        ``hook(k, op, args) -> value`` for the operations in ``hook_ops`` (instruction ``k``,
        its arguments), instead of the backend's method.

    Returns
    -------
    list of list
        Per output, the backend values of its nonzeros (structural zeros as ``backend.const(0)``).
    """
    w = {}
    outs = [[backend.const(0.0)] * f.nnz_out(i) for i in range(f.n_out())]
    for k in range(f.n_instructions()):
        if deadline is not None and (k & 63) == 0 and time.monotonic() > deadline:
            raise Unsupported("runaway guard (wall time) reached")
        op = f.instruction_id(k)
        o = f.instruction_output(k)
        i = f.instruction_input(k)
        if op == ca.OP_INPUT:
            w[o[0]] = inputs[i[0]][i[1]]
        elif op == ca.OP_OUTPUT:
            outs[o[0]][o[1]] = w[i[0]]
        elif op == ca.OP_CONST:
            w[o[0]] = backend.const(f.instruction_constant(k))
        elif op == ca.OP_ASSIGN:
            w[o[0]] = w[i[0]]
        elif op in hook_ops:
            w[o[0]] = hook(k, op, [w[i[0]]] if op in _UN else [w[i[0]], w[i[1]]])
        elif op in _UN:
            w[o[0]] = getattr(backend, _UN[op])(w[i[0]])
        elif op in _BIN:
            w[o[0]] = getattr(backend, _BIN[op])(w[i[0]], w[i[1]])
        else:
            raise Unsupported(f"CasADi operation {op}")
    return outs
