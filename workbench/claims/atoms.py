r"""Uninterpreted atoms for the identity test (:mod:`.identity_test`): operations it cannot
evaluate become *functions of their argument values*.

A residual with ``exp(-sigma t)``, a norm ``if_else(s > 0, sqrt(s), 0)`` or an ``fmax`` not
decided on the domain's box is often still an identity *for every function* in their place:
the same ``exp``, the same norm appear on both sides and cancel. This module evaluates such a
residual with every

* non-rational operation (``exp``, ``log``, ``atan2``, ``tan``, ..., ``sin``/``cos`` of a
  non-linear argument, a symbolic power),
* piecewise operation not decided on the box (``fmin``/``fmax``, ``fabs``, comparisons,
  ``if_else``; decided ones take their branch as before, :mod:`.piecewise`),
* ``sqrt`` of a value that depends on an atom,

(``if_else(c, x, 0)`` undecided is ``[c != 0] x`` with the indicator an atom of ``c``, so that
the same condition factors out of different branches)

replaced by an *atom*: a pseudo-random value mod ``p`` determined by the operation and its
argument values (a hash of ``p``, the operation and the arguments). Two nodes with the same
operation and arguments that are equal as functions get the same value; the atom is a random
function (uninterpreted), so a residual that vanishes for it vanishes for the real operation.

Probability bound: the atoms are fresh variables of degree 1 (the degree bounds count them so).
Two atoms of the same operation whose arguments differ as rational functions may coincide at
the point; for ``n`` atoms of an operation with arguments of degree at most ``D``
(numerator plus denominator) this has probability at most ``C(n, 2) D / (p - 2)``, added to
the numerator degree bound (``atom_collision_degree``), so the identity test's
:math:`\varepsilon` covers it.
"""
from __future__ import annotations

import hashlib
import math
from fractions import Fraction

import casadi as ca

from .ops import BINARY_OPS, UNARY_OPS, Unsupported, execute
from .piecewise import BRANCH_OPS, Interval, IntervalBackend, decide

__all__ = ["AtomBackend", "DegreeAtoms", "atom_decisions", "describe", "merge_reason", "mod_atom", "prepare", "run_atoms", "snap", "ATOM_OPS"]

#: Backend operations that are always atoms (non-rational).
ATOM_OPS = frozenset(("exp", "log", "tan", "atan", "tanh", "sinh", "cosh", "asin", "acos", "erf", "atan2", "copysign"))
#: Operations that become atoms when the exact backend refuses them (non-linear angle, symbolic power).
_RETRY = frozenset(("sin", "cos", "pow"))
_NAMES = {**UNARY_OPS, **BINARY_OPS}


class AtomBackend:
    """Wraps an identity-test backend: values ``(inner value, depends on an atom)``.

    ``atom(name, raw)`` of the wrapped backend's owner gives the atom's inner value (see
    :func:`degree_atom` / :func:`mod_atom`).
    """

    def __init__(self, inner, atom, const=None):
        self.inner, self._atom, self._const = inner, atom, const
        self.snapped = {}

    def inputs(self, vals):
        return [(v, False) for v in vals]

    def const(self, v):
        if self._const is not None:
            fr = snap(v)
            if fr != Fraction(float(v)):
                self.snapped[float(v)] = fr
                return (self._const(fr), False)
        return (self.inner.const(v), False)

    def atom(self, name, args):
        return (self._atom(name, [a[0] for a in args]), True)

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)

        def op(*args):
            tainted = any(a[1] for a in args)
            if name in ATOM_OPS or (name == "sqrt" and tainted):
                return self.atom(name, args)
            try:
                return (getattr(self.inner, name)(*[a[0] for a in args]), tainted)
            except Unsupported:
                if name in _RETRY:
                    return self.atom(name, args)
                raise

        return op


#: Largest denominator of a snapped constant, and its distance to the float in units in the last place.
SNAP_DENOMINATOR, SNAP_ULPS = 10**6, 4
#: Or a decimal of at most this many significant digits (within the same distance).
SNAP_DIGITS = 12


def snap(v):
    """The short rational a float constant rounds (``p/q``, ``q <= 10**6``, or a decimal of at most
    12 significant digits, within 4 ulp), else the float's own value.

    ``0.03`` is ``3/100`` and the folded ``2/0.06`` is ``100/3``: a gain written in decimal is
    read as the number it denotes, not as its binary rounding.
    """
    v = float(v)
    fr = Fraction(v)
    if not math.isfinite(v) or fr.denominator == 1:
        return fr
    tol = SNAP_ULPS * Fraction(math.ulp(v))
    q = fr.limit_denominator(SNAP_DENOMINATOR)
    if abs(q - fr) <= tol:
        return q
    for k in range(1, SNAP_DIGITS + 1):  # a short decimal: 1e-08, -1.00000001
        q = Fraction(f"{v:.{k}e}")
        if abs(q - fr) <= tol:
            return q
    return fr


def atom_decisions(f, domain):
    """Branches of the piecewise operations decided on the domain's box; undecided ones are
    left out (they become atoms)."""
    be = IntervalBackend()
    box = [Interval(float(a), float(b)) for a, b in zip(domain.lo, domain.hi)]
    dec = {}

    def branch(k, op, args):
        choice = decide(op, *(args + [None] * (2 - len(args))))
        if choice is None:
            return Interval(-math.inf, math.inf)
        dec[k] = choice
        kind, v = choice
        return args[v] if kind == "arg" else (be.neg(args[0]) if kind == "neg" else be.const(float(v)))

    execute(f, [box], be, hook=branch, hook_ops=BRANCH_OPS)
    return dec


def run_atoms(f, inputs, backend, decisions):
    """Walk ``f`` (first output) with the :class:`AtomBackend` ``backend``: decided piecewise
    operations take their branch, the others are atoms. Returns the inner values."""

    def branch(k, op, args):
        choice = decisions.get(k)
        if choice is None and op == ca.OP_IF_ELSE_ZERO:  # c ? x : 0 = [c != 0] x, the indicator an atom of c
            return backend.mul(backend.atom("indicator", args[:1]), args[1])
        if choice is None:
            return backend.atom(_NAMES[op], args)
        kind, v = choice
        return args[v] if kind == "arg" else (backend.neg(args[0]) if kind == "neg" else backend.const(float(v)))

    outs = execute(f, [backend.inputs(inputs[0])], backend, hook=branch, hook_ops=BRANCH_OPS)
    return [v[0] for v in outs[0]]


class DegreeAtoms:
    """Atom bookkeeping of the degree pass: a fresh variable per atom; per operation the count
    and the largest argument degree (for the collision bound)."""

    def __init__(self):
        self.ops = {}

    def __call__(self, name, raw):
        n, dmax = self.ops.get(name, (0, 0))
        deg = max((int(v[0]) + int(v[1]) for v in raw), default=0)
        self.ops[name] = (n + 1, max(dmax, deg))
        return (1, 0, 0.0, 0.0, None, 0)

    def collision_degree(self):
        return sum(n * (n - 1) // 2 * d for n, d in self.ops.values())

    def summary(self):
        return {name: n for name, (n, _) in sorted(self.ops.items())}


def mod_atom(p):
    """The atom values of the point with prime ``p``: ``(hash mod p, no linear form, no root)``."""

    def atom(name, raw):
        key = f"atom:{p}:{name}:" + ";".join(f"{v[0]},{v[2]}" for v in raw)
        h = int.from_bytes(hashlib.sha256(key.encode()).digest(), "big")
        return (h % p, None, 0)

    return atom


def _frac_degree(fr):
    bn = math.log2(abs(fr.numerator)) if fr.numerator else 0.0
    return (0, 0, bn, math.log2(fr.denominator), {None: fr} if fr else {}, 0)


def prepare(f, domain, deg, mod_backend, snap=False):
    """``(decisions, bounds, angles, evaluate(p, xs, ts))`` of the identity test with atoms
    (``deg``: a fresh :class:`.identity_test.DegreeBackend`; ``mod_backend(p, ts)``: its
    ``ModBackend`` at a point), with ``snap`` the float constants read by :func:`snap`."""
    dec = atom_decisions(f, domain)
    book = DegreeAtoms()
    wrap = AtomBackend(deg, book, _frac_degree if snap else None)
    vals = run_atoms(f, [deg.inputs(domain.nx)], wrap, dec)
    if not (book.ops or wrap.snapped):
        raise Unsupported("no atom and no constant to read as a short rational")
    coll = book.collision_degree()
    bounds = {"degree_numerator": int(max((v[0] for v in vals), default=0)) + coll, "degree_divisors": int(deg.div_degree),
              "content_bits": math.ceil(max((v[2] for v in vals), default=0.0)), "atoms": book.summary(), "atom_collision_degree": coll}
    if deg.roots:
        bounds["square_roots"] = len(deg.roots)
    if snap:
        bounds["constants_snapped"] = {repr(k): f"{v.numerator}/{v.denominator}" for k, v in sorted(wrap.snapped.items())}

    def evaluate(p, xs, ts):
        be = mod_backend(p, ts)
        const = (lambda fr: (fr.numerator * pow(fr.denominator, -1, p) % p, {None: fr}, 0)) if snap else None
        return [v[0] for v in run_atoms(f, [be.inputs(xs)], AtomBackend(be, mod_atom(p), const), dec)]

    return dec, bounds, deg.angles, evaluate


def merge_reason(first, ok, out):
    """The identity test's answer after a failed repetition: the first one, except that a
    plain 'not applicable' stays not applicable (non-zero with atoms is not evidence against
    the real operations) with the repetition's reason appended."""
    if first is None:
        return (ok, out)
    if first[0] is None and "with uninterpreted atoms" not in first[1]:
        return (None, first[1][:-1] + f"; with uninterpreted atoms: {out.removeprefix('identity test: ')})")
    return first


def describe(data, bounds, atoms, snap):
    """Mark an identity-test certificate's ``data`` with the repetition that proved it."""
    if atoms:
        data["atoms"] = True
        data["statement"] += ("; the operations it cannot evaluate (" + (", ".join(bounds["atoms"]) or "none") + ") are "
                              "uninterpreted functions of their argument values (workbench.claims.atoms): the identity holds "
                              "for every function in their place, the real ones among them")
    if snap:
        data["constants_snapped"] = True
        data["statement"] += ("; the float constants are read as the short rationals they round (bounds.constants_snapped, "
                              "e.g. 0.03 as 3/100): the identity holds for the numbers the constants denote")
