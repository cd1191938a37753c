"""Every closed form the report shows parses back to its expression (issue 14).

The MathML is read back by ``workbench.model.closed_form.mathml_to_sympy`` -- a reader
that, like a person, sees no grouping in ``<mrow>``, only in written parentheses --
and the LaTeX by SymPy's own LaTeX parser (``sympy.parsing.latex``, ANTLR). Both are
compared, at seeded random points, with the CasADi Functions of the thesis arm
(``robot.symbolic("point-masses")``): an independent route, not the SymPy expression the
renderings were printed from.
"""
from __future__ import annotations

import re

import numpy as np
import pytest
import sympy as sp

from workbench.model.closed_form import latex_of, mathml_of, mathml_to_sympy

SEED = 20260414
NAMES = ("M", "g", "h", "C", "J")


def _plain(expr):
    """Symbols ``l_{1}`` (LaTeX parser) or ``l1`` (any assumptions) -> real ``l1``.

    SymPy's LaTeX parser reads ``m_{2} \\left(x\\right)`` as a function ``m_2`` applied to x;
    the report has no such functions, so that is the product ``m_2 x`` a reader sees.
    """
    from sympy.core.function import AppliedUndef

    expr = expr.replace(lambda e: isinstance(e, AppliedUndef) and len(e.args) == 1,
                        lambda e: sp.Symbol(e.func.__name__) * e.args[0])
    return expr.xreplace({s: sp.Symbol(re.sub(r"[_{}]", "", s.name), real=True) for s in expr.free_symbols})


def parse_latex_matrix(tex):
    """``name = \\left[\\begin{matrix}a & b\\\\c & d\\end{matrix}\\right]`` -> SymPy Matrix (entries by ANTLR)."""
    pytest.importorskip("antlr4", reason="sympy.parsing.latex needs antlr4-python3-runtime 4.11 (the test extra)")
    from sympy.parsing.latex import parse_latex

    m = re.search(r"\\begin\{matrix\}(.*)\\end\{matrix\}", tex, re.S)
    assert m, f"no matrix in {tex[:80]!r}"
    rows = [r for r in m.group(1).split(r"\\") if r.strip()]
    return sp.Matrix([[_plain(parse_latex(c)) for c in r.split("&")] for r in rows])


def check_against_function(expr, fun, label, npoints=5, seed=SEED):
    """Evaluate ``expr`` (symbols q1, v2, m1, l2, g, ...) and the CasADi ``fun`` at seeded points."""
    expr = _plain(sp.Matrix(expr))
    rng = np.random.default_rng(seed)
    for k in range(npoints):
        args, subs = [], {}
        for i in range(fun.n_in()):
            name, n = fun.name_in(i), fun.numel_in(i)
            val = rng.uniform(-2, 2, n) if name in ("q", "v") else rng.uniform(0.3, 2.0, n)
            args.append(val)
            names = [name] if n == 1 else [f"{name}{j + 1}" for j in range(n)]
            subs.update({sp.Symbol(nm, real=True): float(x) for nm, x in zip(names, val)})
        extra = expr.free_symbols - set(subs)
        assert not extra, f"{label}: symbols {extra} are not inputs of {fun.name()} (seed {seed})"
        got = np.array(expr.xreplace(subs).evalf(), dtype=float)
        ref = np.array(fun(*args), dtype=float)
        assert got.shape == ref.shape, (label, got.shape, ref.shape)
        assert np.allclose(got, ref, rtol=1e-10, atol=1e-10), (
            f"{label} differs from {fun.name()} at point {k} (seed {seed}): max |diff| = {np.abs(got - ref).max():.3g}")


@pytest.fixture(scope="module")
def closed_forms():
    from workbench.report.derive import derive

    return derive("thesis-arm", closed_forms=True, samples=20)["closed_forms"]["functions"]


@pytest.fixture(scope="module")
def thesis_functions():
    import workbench as wb

    return wb.load_robot("thesis-arm").symbolic("point-masses")


@pytest.mark.parametrize("name", NAMES)
def test_mathml_parses_back(closed_forms, thesis_functions, name):
    check_against_function(mathml_to_sympy(closed_forms[name]["mathml"]), getattr(thesis_functions, name), f"MathML of {name}")


@pytest.mark.parametrize("name", NAMES)
def test_latex_parses_back(closed_forms, thesis_functions, name):
    check_against_function(parse_latex_matrix(closed_forms[name]["latex"]), getattr(thesis_functions, name), f"LaTeX of {name}")


def test_negated_sum_is_fenced():
    """J(1,1) = -(l1 sin q1 + l2 sin(q1 + q2)): SymPy's printer drops the parentheses; ours keeps them."""
    l1, l2, q1, q2 = sp.symbols("l1 l2 q1 q2", real=True)
    e = sp.Mul(-1, l1 * sp.sin(q1) + l2 * sp.sin(q1 + q2), evaluate=False)
    A = sp.Matrix([[e, 3 - (q1 + q2) * 0 - sp.Add(l1, -l2, evaluate=False)]])
    back = mathml_to_sympy(mathml_of("A", A))
    assert sp.simplify(back - A) == sp.zeros(1, 2), back
    # the reader is not lenient: SymPy's own MathML of the same matrix reads as a different expression
    raw = sp.printing.mathml(sp.Eq(sp.Symbol("A"), A, evaluate=False), printer="presentation")
    raw = raw.replace("<mo>[</mo>", "").replace("<mo>]</mo>", "")
    wrong = mathml_to_sympy(f"<math>{raw}</math>")
    assert sp.simplify(wrong - A) != sp.zeros(1, 2)


def test_reader_rejects_unknown_markup():
    with pytest.raises(ValueError, match="mover"):
        mathml_to_sympy("<math><mover><mi>x</mi><mo>^</mo></mover></math>")
    assert latex_of("x", sp.Matrix([[1]])).startswith("x = ")
