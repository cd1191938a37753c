"""Closed forms: a CasADi SX Function -> SymPy expressions -> LaTeX and MathML.

The SX graph is replayed instruction by instruction on SymPy symbols named
after the Function's inputs (``q1, q2, v1, ...``; scalar inputs keep their
names, ``m1, l1, g``), then simplified. Used by ``workbench derive`` for robots
with ``nv <= 3`` so that a reader sees, for the thesis arm,
``M11 = m1 l1^2 + m2 (l1^2 + l2^2 + 2 l1 l2 cos q2)``.
"""
from __future__ import annotations

import casadi as ca
import sympy as sp

__all__ = ["to_sympy", "simplify_matrix", "latex_of", "mathml_of"]

_UNARY = {
    ca.OP_NEG: lambda a: -a,
    ca.OP_SIN: sp.sin,
    ca.OP_COS: sp.cos,
    ca.OP_TAN: sp.tan,
    ca.OP_SQRT: sp.sqrt,
    ca.OP_SQ: lambda a: a**2,
    ca.OP_EXP: sp.exp,
    ca.OP_LOG: sp.log,
    ca.OP_FABS: sp.Abs,
    ca.OP_ASIN: sp.asin,
    ca.OP_ACOS: sp.acos,
    ca.OP_ATAN: sp.atan,
    ca.OP_SINH: sp.sinh,
    ca.OP_COSH: sp.cosh,
    ca.OP_TANH: sp.tanh,
    ca.OP_INV: lambda a: 1 / a,
    ca.OP_TWICE: lambda a: 2 * a,
    ca.OP_SIGN: sp.sign,
}
_BINARY = {
    ca.OP_ADD: lambda a, b: a + b,
    ca.OP_SUB: lambda a, b: a - b,
    ca.OP_MUL: lambda a, b: a * b,
    ca.OP_DIV: lambda a, b: a / b,
    ca.OP_POW: lambda a, b: a**b,
    ca.OP_CONSTPOW: lambda a, b: a**b,
    ca.OP_ATAN2: sp.atan2,
    ca.OP_FMIN: sp.Min,
    ca.OP_FMAX: sp.Max,
}


def _input_symbols(f):
    syms = []
    for k in range(f.n_in()):
        name = f.name_in(k)
        n = f.numel_in(k)
        if n == 1:
            syms.append([sp.Symbol(name, real=True)])
        else:
            syms.append([sp.Symbol(f"{name}{i + 1}", real=True) for i in range(n)])
    return syms


def _rational(x):
    r = sp.nsimplify(x, rational=True, tolerance=1e-15)
    return r if abs(float(r) - x) <= 1e-14 * max(1.0, abs(x)) else sp.Float(x)


def to_sympy(f, out=0):
    """The output ``out`` of the SX Function ``f`` as a SymPy Matrix (dense)."""
    if not f.is_a("SXFunction"):
        f = f.expand()
    ins = _input_symbols(f)
    work = {}
    nrow, ncol = f.size_out(out)
    res = sp.zeros(nrow, ncol)
    sparsity = f.sparsity_out(out)
    rows, cols = sparsity.get_triplet()
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        o = f.instruction_output(k)
        i = f.instruction_input(k)
        if op == ca.OP_INPUT:
            work[o[0]] = ins[i[0]][i[1]]
        elif op == ca.OP_OUTPUT:
            if o[0] == out:
                nz = o[1]
                res[rows[nz], cols[nz]] = work[i[0]]
        elif op == ca.OP_CONST:
            work[o[0]] = _rational(f.instruction_constant(k))
        elif op == ca.OP_ASSIGN:
            work[o[0]] = work[i[0]]
        elif op in _UNARY:
            work[o[0]] = _UNARY[op](work[i[0]])
        elif op in _BINARY:
            work[o[0]] = _BINARY[op](work[i[0]], work[i[1]])
        else:
            raise NotImplementedError(f"CasADi operation {op} has no SymPy counterpart")
    return res


def _simplify(e):
    e = sp.expand(e)
    e = sp.trigsimp(sp.expand_trig(e))
    s = sp.simplify(e)
    # prefer the form with fewer operations, then a factored one
    best = min((e, s, sp.factor_terms(s)), key=sp.count_ops)
    return best


def simplify_matrix(A):
    """Entry-wise simplification (expand, trig simplification, simplify)."""
    return A.applyfunc(_simplify)


def latex_of(name, A):
    """``name = \\begin{bmatrix}...`` for a SymPy Matrix."""
    return f"{name} = {sp.latex(A)}"


def mathml_of(name, A):
    """Presentation MathML of ``name = A`` (a ``<math>`` element)."""
    lhs = sp.Symbol(name)
    body = sp.printing.mathml(sp.Eq(lhs, A, evaluate=False), printer="presentation")
    return f'<math xmlns="http://www.w3.org/1998/Math/MathML" display="block">{body}</math>'
