r"""Identities by polynomial reduction (:func:`poly_zero`).

The residual of an identity, walked from the SX graph into exact rational functions over
:math:`\mathbb{Q}` with :math:`s_i = \sin x_i`, :math:`c_i = \cos x_i` and the normal form
modulo the Groebner basis :math:`\{s_i^2 + c_i^2 - 1,\ r_j^2 - A_j\}`
(:class:`.walk.PolyBackend`):

.. math::

   r = N / D, \quad N \bmod G = 0 \implies r \equiv 0 .
"""
from __future__ import annotations

import time

import casadi as ca

from .interval import RUNAWAY_FACTOR
from .walk import PolyBackend, Unsupported, walk

__all__ = ["poly_zero", "count_nonpoly", "flat_names"]


def count_nonpoly(f):
    """Number of non-polynomial instructions of ``f`` (room for the opaque atoms of :class:`.walk.PolyBackend`)."""
    if not f.is_a("SXFunction"):
        f = f.expand()
    poly = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_ASSIGN, ca.OP_ADD, ca.OP_SUB, ca.OP_MUL, ca.OP_DIV, ca.OP_NEG, ca.OP_SQ, ca.OP_TWICE, ca.OP_INV, ca.OP_CONSTPOW}
    return sum(1 for k in range(f.n_instructions()) if f.instruction_id(k) not in poly)


def poly_zero(expr, domain, budget=4.0):
    """Prove that every entry of ``expr`` is identically zero by polynomial reduction.

    Returns ``(True, certificate)`` or ``(None, reason)``.
    """
    expr = ca.densify(ca.vec(ca.SX(expr)))
    f = ca.Function("residual", [domain.x], [expr], ["x"], ["r"])
    t0 = time.monotonic()
    try:
        be = PolyBackend(domain.nx, count_nonpoly(f) + 1)
        (vals,) = walk(f, [be.inputs()], be, deadline=t0 + RUNAWAY_FACTOR * budget)
        for N, D in vals:
            if not be.reduce(N).is_zero():
                return None, "polynomial reduction leaves a non-zero numerator"
    except Unsupported as exc:
        return None, f"polynomial reduction gave up ({exc})"
    names = flat_names(domain)
    rel = [f"sin({names[int(g[1:])]})^2 + cos({names[int(g[1:])]})^2 = 1" for g, _ in be.relations if g.startswith("s")]
    rel += [f"{g}^2 = its argument (sqrt atom)" for g, _ in be.relations if g.startswith("a")]
    cert = {
        "method": "polynomial-reduction",
        "data": {
            "entries": len(vals),
            "relations": rel,
            "atoms": be.describe_atoms(),
            "seconds": round(time.monotonic() - t0, 3),
            "statement": "every entry's numerator is 0 modulo the relations (a Groebner basis: pairwise coprime leading monomials)",
        },
    }
    return True, cert


def flat_names(domain):
    """``["q[0]", "q[1]", "t", ...]``: the names of the domain's scalar variables."""
    out = []
    for v in domain.vars:
        out += [v.name] if v.size == 1 else [f"{v.name}[{i}]" for i in range(v.size)]
    return out

