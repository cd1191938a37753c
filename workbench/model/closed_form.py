"""Closed forms: a CasADi SX Function -> SymPy expressions -> LaTeX and MathML.

The SX graph is replayed instruction by instruction on SymPy symbols named
after the Function's inputs (``q1, q2, v1, ...``; scalar inputs keep their
names, ``m1, l1, g``), then simplified. Used by ``workbench derive`` for robots
with ``nv <= 3`` so that a reader sees, for a two-joint arm of point masses
(:mod:`workbench.model.point_masses`), ``M11 = m1 l1^2 + m2 (l1^2 + l2^2 + 2 l1 l2 cos q2)``.

The MathML printer is SymPy's presentation printer with one correction: a
negated sum is fenced, :math:`-(a + b)`, where SymPy writes ``- a + b``. A
matrix is an ``<mtable class="wb-bmatrix">`` whose brackets the report draws
with CSS (they stretch over the rows without a math font). :func:`mathml_to_sympy`
reads that MathML back, so the renderings can be checked against the expressions.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET

import casadi as ca
import sympy as sp
from sympy.printing.mathml import MathMLPresentationPrinter

__all__ = ["to_sympy", "simplify_matrix", "latex_of", "mathml_of", "mathml_to_sympy", "MATRIX_CLASS"]

#: ``class`` of the ``<mtable>`` of a matrix (the report's CSS draws its brackets).
MATRIX_CLASS = "wb-bmatrix"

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


class _Printer(MathMLPresentationPrinter):
    """SymPy's presentation MathML, with negated sums fenced and bracket-less matrices."""

    def _fenced(self, e):
        mrow = self.dom.createElement("mrow")
        for text, node in (("(", None), (None, e), (")", None)):
            if node is None:
                mo = self.dom.createElement("mo")
                mo.appendChild(self.dom.createTextNode(text))
                mrow.appendChild(mo)
            else:
                mrow.appendChild(self._print(node))
        return mrow

    def _print_Mul(self, expr):
        # SymPy prints Mul(-1, a + b) as "- a + b": the sum must be fenced
        if expr.could_extract_minus_sign() and (-expr).is_Add:
            mrow = self.dom.createElement("mrow")
            mo = self.dom.createElement("mo")
            mo.appendChild(self.dom.createTextNode("-"))
            mrow.appendChild(mo)
            mrow.appendChild(self._fenced(-expr))
            return mrow
        return super()._print_Mul(expr)

    def _print_Add(self, expr, order=None):
        # "a - (b + c)": a subtracted term whose negation is a sum is fenced too
        mrow = self.dom.createElement("mrow")
        args = self._as_ordered_terms(expr, order=order)
        mrow.appendChild(self._print(args[0]))
        for arg in args[1:]:
            neg = arg.could_extract_minus_sign()
            mo = self.dom.createElement("mo")
            mo.appendChild(self.dom.createTextNode("-" if neg else "+"))
            term = -arg if neg else arg
            mrow.appendChild(mo)
            mrow.appendChild(self._fenced(term) if term.is_Add else self._print(term))
        return mrow

    def _print_MatrixBase(self, m):
        table = self.dom.createElement("mtable")
        table.setAttribute("class", MATRIX_CLASS)
        for i in range(m.rows):
            tr = self.dom.createElement("mtr")
            for j in range(m.cols):
                td = self.dom.createElement("mtd")
                td.appendChild(self._print(m[i, j]))
                tr.appendChild(td)
            table.appendChild(tr)
        return table


def mathml_of(name, A):
    r"""Presentation MathML of ``name = A`` (a ``<math>`` element).

    .. math::

        \mathtt{name} = A, \qquad -(a + b) \text{ fenced}, \quad
        A \in \mathbb{R}^{m \times n} \to \texttt{<mtable class="wb-bmatrix">}
    """
    lhs = sp.Symbol(name)
    body = _Printer().doprint(sp.Eq(lhs, A, evaluate=False))
    return f'<math xmlns="http://www.w3.org/1998/Math/MathML" display="block">{body}</math>'


# ----------------------------------------------------------------------------
# MathML -> SymPy (the subset the printer above emits)

_FUNCS = {"sin": sp.sin, "cos": sp.cos, "tan": sp.tan, "exp": sp.exp, "log": sp.log, "sinh": sp.sinh,
          "cosh": sp.cosh, "tanh": sp.tanh, "asin": sp.asin, "acos": sp.acos, "atan": sp.atan,
          "operatorname{asin}": sp.asin}
_TIMES = {"\u2062", "&InvisibleTimes;", "\u22c5", "\u00d7", "*"}


def _tag(el):
    return el.tag.rsplit("}", 1)[-1]


def _text(el):
    return "".join(el.itertext()).strip()


def _read(el, symbols):
    tag = _tag(el)
    kids = list(el)
    if tag == "mi":
        name = _text(el)
        return symbols.setdefault(name, sp.Symbol(name, real=True))
    if tag == "mn":
        return sp.Rational(_text(el)) if "." not in _text(el) else sp.Float(_text(el))
    if tag == "msub":
        base, sub = _text(kids[0]), _text(kids[1])
        name = base + sub
        return symbols.setdefault(name, sp.Symbol(name, real=True))
    if tag == "msup":
        return _read(kids[0], symbols) ** _read(kids[1], symbols)
    if tag == "mfrac":
        return _read(kids[0], symbols) / _read(kids[1], symbols)
    if tag == "msqrt":
        return sp.sqrt(_row(kids, symbols))
    if tag == "mtable":
        rows = [[_row(list(td), symbols) for td in tr] for tr in kids]
        return sp.Matrix(rows)
    if tag in ("mrow", "mtd", "math", "mstyle"):
        return _row(kids, symbols)
    if tag == "mfenced":
        return _row(kids, symbols)
    raise ValueError(f"MathML element <{tag}> is outside the subset mathml_to_sympy reads")


def _flatten(kids):
    """Splice nested ``<mrow>``s: an mrow groups nothing on the page, only ( ) do."""
    out = []
    for el in kids:
        if _tag(el) == "mrow":
            out += _flatten(list(el))
        else:
            out.append(el)
    return out


def _row(kids, symbols):
    """An ``<mrow>``'s children as a reader sees them: a sum of products, unary minus, ( ) groups."""
    kids = _flatten(kids)
    items = []  # ("op", text) | ("val", expr) | ("fun", callable)
    k = 0
    while k < len(kids):
        el = kids[k]
        tag = _tag(el)
        if tag == "mo":
            t = _text(el)
            if t == "(":  # a fenced group: up to the matching ")"
                depth, j = 1, k + 1
                while j < len(kids):
                    if _tag(kids[j]) == "mo" and _text(kids[j]) in "()" and _text(kids[j]):
                        depth += 1 if _text(kids[j]) == "(" else -1
                        if depth == 0:
                            break
                    j += 1
                if j == len(kids):
                    raise ValueError("unbalanced parentheses in MathML")
                items.append(("val", _row(kids[k + 1:j], symbols)))
                k = j + 1
                continue
            items.append(("op", t))
        elif tag == "mi" and _text(el) in _FUNCS:
            items.append(("fun", _FUNCS[_text(el)]))
        else:
            items.append(("val", _read(el, symbols)))
        k += 1
    # function application binds to the next value
    merged = []
    for kind, v in items:
        if merged and merged[-1][0] == "fun" and kind == "val":
            merged[-1] = ("val", merged[-1][1](v))
        else:
            merged.append((kind, v))
    # "=" splits an equation: return the right-hand side
    eq = [i for i, (kind, v) in enumerate(merged) if kind == "op" and v == "="]
    if eq:
        merged = merged[eq[-1] + 1:]
    total, term, sign = None, None, 1
    for kind, v in merged:
        if kind == "op" and v in ("+", "-", "\u2212"):
            s_ = -1 if v != "+" else 1
            if term is not None:  # binary: close the term
                total = sign * term if total is None else total + sign * term
                term, sign = None, s_
            else:  # unary
                sign *= s_
        elif kind == "op" and v in _TIMES:
            continue
        elif kind == "val":
            term = v if term is None else term * v
        else:
            raise ValueError(f"MathML operator {v!r} is outside the subset mathml_to_sympy reads")
    if term is not None:
        total = sign * term if total is None else total + sign * term
    if total is None:
        raise ValueError("empty MathML row")
    return total


def mathml_to_sympy(mathml):
    r"""Read MathML emitted by :func:`mathml_of` back into SymPy (the right-hand side).

    .. math::

        \mathrm{read}(\mathrm{mathml}(A)) - A = 0

    Parameters
    ----------
    mathml : str
        A ``<math>`` element as :func:`mathml_of` writes it.

    Returns
    -------
    sympy.Matrix or sympy.Expr
        The expression right of ``=``; symbols ``l1, q2, ...`` are real.
    """
    src = mathml.replace("&InvisibleTimes;", "\u2062").replace("&#8290;", "\u2062")
    try:
        root = ET.fromstring(src)
    except ET.ParseError as exc:
        raise ValueError(f"not well-formed MathML: {exc}") from None
    return _read(root, {})
