r"""Strict claims at a zero margin: exact touching points, "singular everywhere", or inconclusive.

A strict claim -- ``lhs < rhs``, a definiteness ``pd``/``nd``, a strict Lyapunov decrease
-- is false as soon as its margin is 0 at a single point of the (closed) domain:

.. math::

   \exists x^\star \in \mathcal{D}: \; l(x^\star) - r(x^\star) \ge 0
   \quad\text{or}\quad \exists u \ne 0: \; s\, u^T P(x^\star) u \le 0 .

Sampling and IPOPT work in doubles, so near such a point they find a margin within the
tolerance of 0 that the 200-bit ball re-evaluation cannot make rigorous in either
direction (the ball straddles 0, or the double point misses the touching point by a
rounding). Such a claim must not be reported as ``holds``. This module decides it:

1. **Exact touching point** (:func:`touching_inequality`, :func:`touching_matrix`): the
   candidates' coordinates are snapped to nearby exact rationals -- the simplest rational
   within a radius (continued fractions, :func:`simplest_between`), a constant of the
   expression graph or a bound of the box within that radius, the double itself -- and the
   claim is evaluated there in exact rational arithmetic (:class:`.walk.ExactBackend`). A
   point with :math:`l - r \ge 0` exactly, or where the exact :math:`LDL^T` of the
   symmetric part fails (:func:`.certify.ldl_exact`, with an exact witness ``u``), is a
   counterexample; it is re-evaluated in 200-bit ball arithmetic (the ball must contain
   the exact value) before it is reported.
2. **Failing everywhere** (:func:`singular_everywhere`, :func:`zero_everywhere`): the
   symmetric part :math:`(P + P^T)/2`, or its determinant, or :math:`l - r`, reduces to 0
   exactly (:func:`.certify.poly_zero`, angle relations :math:`s^2 + c^2 = 1`). Then every
   point of the domain is a counterexample (a singular matrix has :math:`u \ne 0` with
   :math:`P u = 0`); the found point is reported with the proof.
3. Otherwise, when the smallest margin found is within the tolerance of 0, the verdict is
   ``inconclusive`` with that margin and where it was found (:func:`margin_evidence`).

On a closed box the bounds belong to the domain: a strict claim whose two sides touch at
a boundary point fails there (the bounds are candidates of the snapping).
"""
from __future__ import annotations

import math
from fractions import Fraction

import casadi as ca
import numpy as np

from .arb_backend import flint  # python-flint, imported on first use
from . import balls as cert
from .exact import ldl_exact
from .polyzero import poly_zero
from .walk import ArbBackend, ExactBackend, Unsupported, walk

__all__ = [
    "simplest_between",
    "snap_points",
    "exact_inside",
    "touching_inequality",
    "touching_algebraic",
    "touching_matrix",
    "singular_everywhere",
    "zero_everywhere",
    "margin_evidence",
    "SNAP_RADII",
    "MAX_DET_SIZE",
]

#: Radii of the snapping, relative to the width of each variable's box (largest first).
SNAP_RADII = (1e-2, 1e-4, 1e-7)
#: The determinant route of :func:`singular_everywhere` is tried up to this matrix size.
MAX_DET_SIZE = 6
#: At most this many exact points are tried per claim.
MAX_EXACT_POINTS = 64


def simplest_between(lo, hi):
    r"""The rational of smallest denominator (then smallest magnitude) in :math:`[lo, hi]`.

    Continued-fraction recursion on exact ``Fraction`` bounds:

    .. math:: \lfloor lo \rfloor < lo \le hi < \lfloor lo \rfloor + 1 \implies
       q = \lfloor lo \rfloor + 1 / q', \quad q' \in [1/(hi - \lfloor lo \rfloor), 1/(lo - \lfloor lo \rfloor)] .
    """
    lo, hi = Fraction(lo), Fraction(hi)
    if lo > hi:
        raise ValueError("simplest_between: empty interval")
    if lo <= 0 <= hi:
        return Fraction(0)
    if hi < 0:
        return -simplest_between(-hi, -lo)
    fl = math.floor(lo)
    if fl == lo or fl + 1 <= hi:
        return Fraction(fl if fl == lo else fl + 1)
    return fl + 1 / simplest_between(1 / (hi - fl), 1 / (lo - fl))


def graph_constants(*exprs):
    """The finite constants of the SX graphs of ``exprs`` (and their negatives), sorted."""
    out = set()
    for e in exprs:
        e = ca.SX(e)
        f = ca.Function("consts", ca.symvar(e), [ca.densify(ca.vec(e))])
        for k in range(f.n_instructions()):
            if f.instruction_id(k) == ca.OP_CONST:
                c = float(f.instruction_constant(k))
                if math.isfinite(c):
                    out.update((c, -c))
        if len(out) > 400:
            break
    return sorted(out)


def _snap(v, lo, hi, radius, consts, prefer_consts):
    """One coordinate: an exact rational within ``radius`` of the double ``v`` in ``[lo, hi]``."""
    a, b = Fraction(max(lo, v - radius)), Fraction(min(hi, v + radius))
    if a > b:
        return Fraction(v)
    if prefer_consts:
        near = [c for c in consts if a <= Fraction(c) <= b] + [x for x in (lo, hi) if a <= Fraction(x) <= b]
        if near:
            return Fraction(min(near, key=lambda c: abs(c - v)))
    return simplest_between(a, b)


def snap_points(domain, X, consts=(), whole_box=True):
    """Exact candidate points near the columns of ``X`` (each a tuple of ``Fraction``).

    Per column and radius (:data:`SNAP_RADII` times each variable's width): the simplest
    rationals, the nearest graph constants or bounds, then the double itself. With
    ``whole_box`` the simplest point of the whole box comes first (0 where the box holds
    0: where trigonometric terms are rational). Duplicates are dropped; at most
    :data:`MAX_EXACT_POINTS`.
    """
    lo, hi = domain.lo.astype(float), domain.hi.astype(float)
    W = hi - lo
    out, seen = [], set()

    def add(p):
        p = tuple(p)
        if p not in seen and len(out) < MAX_EXACT_POINTS:
            seen.add(p)
            out.append(p)

    if whole_box:
        add(simplest_between(Fraction(a), Fraction(b)) for a, b in zip(lo, hi))
    for k in range(X.shape[1]):
        x = np.clip(np.asarray(X[:, k], float), lo, hi)
        for rel in SNAP_RADII:
            for prefer in (True, False):
                add(_snap(v, a, b, rel * w if w > 0 else 0.0, consts, prefer) for v, a, b, w in zip(x, lo, hi, W))
        add(Fraction(float(v)) for v in x)
    return out


def _exact(f, p):
    """Exact values of the outputs of ``f`` at the rational point ``p`` (``Unsupported`` if not rational)."""
    return walk(f, [list(p)], ExactBackend())


def _ball(f, p, prec=cert.HP_BITS):
    """Ball enclosures of the outputs of ``f`` at the rational point ``p`` (``prec`` bits)."""
    old = flint.ctx.prec
    try:
        be = ArbBackend(prec)
        xs = [flint.arb(int(v.numerator)) / int(v.denominator) for v in p]
        return walk(f, [xs], be)
    finally:
        flint.ctx.prec = old


def _contains(ball, q):
    """Does the ``arb`` ``ball`` contain the exact rational ``q``?"""
    old = flint.ctx.prec
    try:
        flint.ctx.prec = cert.HP_BITS
        return bool(ball.contains(flint.fmpq(int(q.numerator), int(q.denominator))))
    finally:
        flint.ctx.prec = old


def exact_inside(domain, p):
    """Is the rational point ``p`` exactly in the domain (box, constraints, punctures)?

    Constraints and punctures are evaluated exactly; one that cannot be (an irrational
    value) excludes the point.
    """
    for v, a, b in zip(p, domain.lo, domain.hi):
        if not (Fraction(float(a)) <= v <= Fraction(float(b))):
            return False
    try:
        cfun, clo, chi = domain.constraint_function()
        if cfun is not None:
            (vals,) = _exact(cfun, p)
            for c, a, b in zip(vals, clo, chi):
                if (math.isfinite(a) and c < Fraction(a)) or (math.isfinite(b) and c > Fraction(b)):
                    return False
        for _, z, z0 in domain.punctures:
            (vals,) = _exact(ca.Function("pz", [domain.x], [ca.densify(z)]), p)
            if all(a == Fraction(float(b)) for a, b in zip(vals, z0)):
                return False
    except Unsupported:
        return False
    return True


def _exact_point(domain, p):
    """``{name: "p/q"}`` of an exact point (vectors as lists)."""
    out, k = {}, 0
    for v in domain.vars:
        vals = [str(a) for a in p[k : k + v.size]]
        out[v.name] = vals[0] if v.size == 1 else vals
        k += v.size
    return out


def _float_point(domain, p):
    return domain.point(np.array([float(a) for a in p]))


def _fin(a):
    return float(a) if math.isfinite(float(a)) else float(np.sign(float(a)) * 1e308)


# ----------------------------------------------------------------------
def touching_inequality(claim, X):
    r"""An exact point of the domain where the strict ``lhs < rhs`` fails, or ``(None, tried)``.

    The points of :func:`snap_points` near the columns of ``X`` are evaluated exactly; the
    first with :math:`l - r \ge 0` is re-evaluated in ball arithmetic (its ball must contain
    the exact value) and returned as a counterexample ``{"point", "lhs", "rhs", "exact",
    "high_precision", "found_by": "exact"}``.

    Returns
    -------
    (dict or None, int)
        The counterexample and the number of exact points evaluated.
    """
    d = claim.domain
    f = ca.Function("lr", [d.x], [ca.densify(claim.lhs), ca.densify(claim.rhs)], ["x"], ["l", "r"])
    pts = snap_points(d, X, graph_constants(claim.lhs, claim.rhs)) if d.nx else [()]
    tried = 0
    for p in pts:
        if d.nx and not exact_inside(d, p):
            continue
        try:
            (l,), (r,) = _exact(f, p)
        except Unsupported:
            continue
        tried += 1
        if l - r < 0:
            continue
        (bl,), (br,) = _ball(f, p)
        if not (_contains(bl, l) and _contains(br, r)):  # pragma: no cover - a backend disagreement
            continue
        return {
            "point": _float_point(d, p),
            "lhs": _fin(l),
            "rhs": _fin(r),
            "exact": {"point": _exact_point(d, p), "lhs": str(l), "rhs": str(r), "lhs - rhs": str(l - r), "arithmetic": "exact rationals"},
            "high_precision": {"bits": cert.HP_BITS, "lhs": cert.arb_str(bl), "rhs": cert.arb_str(br), "contains_exact": True},
            "found_by": "exact",
        }, tried
    return None, tried


class _SympyBackend:
    """SymPy expressions for :func:`.walk.walk`; constants are the exact rationals of the doubles."""

    _UN = {"sin": "sin", "cos": "cos", "tan": "tan", "exp": "exp", "log": "log", "sqrt": "sqrt", "fabs": "Abs",
           "atan": "atan", "tanh": "tanh", "sinh": "sinh", "cosh": "cosh", "asin": "asin", "acos": "acos", "sign": "sign"}

    def __init__(self):
        import sympy

        self.sp = sympy

    def const(self, v):
        v = float(v)
        if not math.isfinite(v):
            raise Unsupported("non-finite constant")
        return self.sp.Rational(*Fraction(v).as_integer_ratio())

    def __getattr__(self, op):
        sp = self.__dict__["sp"]
        if op in _SympyBackend._UN:
            return getattr(sp, _SympyBackend._UN[op])
        table = {
            "neg": lambda a: -a, "sq": lambda a: a**2, "twice": lambda a: 2 * a, "inv": lambda a: 1 / a,
            "add": lambda a, b: a + b, "sub": lambda a, b: a - b, "mul": lambda a, b: a * b, "div": lambda a, b: a / b,
            "pow": lambda a, b: a**b, "fmin": sp.Min, "fmax": sp.Max, "atan2": sp.atan2,
        }
        if op in table:
            return table[op]
        raise Unsupported(f"no SymPy counterpart for {op}")


def _algebraic_options(v, lo, hi, width):
    """Exact algebraic numbers (SymPy ``nsimplify``, with and without pi) near ``v`` in ``[lo, hi]``."""
    import sympy as sp

    out = []
    for tol in (1e-4, 1e-7, 1e-10):
        for consts in ([], [sp.pi]):
            try:
                a = sp.nsimplify(v, consts, tolerance=tol * max(width, 1e-300))
            except Exception:  # pragma: no cover - nsimplify failure
                continue
            if a.is_Rational or sp.count_ops(a) > 8 or a in out:
                continue  # rationals are covered by the exact rational snapping
            if bool(sp.Rational(*Fraction(lo).as_integer_ratio()) <= a) and bool(a <= sp.Rational(*Fraction(hi).as_integer_ratio())):
                out.append(a)
    return out


def touching_algebraic(claim, X, max_points=16):
    r"""An algebraic point (e.g. :math:`\sqrt 2`, :math:`\pi/2`) where the strict ``lhs < rhs``
    fails, or ``(None, tried)``.

    For small expressions (at most :data:`.engine.SYMPY_MAX_INSTRUCTIONS` instructions):
    coordinates that are not near a simple rational are identified as algebraic numbers
    (SymPy ``nsimplify``), the SX graph is walked into SymPy with every constant as the
    exact rational of its double, and :math:`l - r` at the point must simplify to exactly 0
    (SymPy evaluates trigonometric functions at rational multiples of :math:`\pi`
    exactly). The point must lie in the box exactly (SymPy comparison); domains with
    constraints or punctures are not handled here. The counterexample is re-evaluated in
    200-bit ball arithmetic at the point's 80-digit decimal expansion (a ball of radius
    :math:`10^{-75}` around it).
    """
    from .engine import SYMPY_MAX_INSTRUCTIONS

    d = claim.domain
    if not d.nx or d.constraints or d.punctures or d.nx > 4:
        return None, 0
    f = ca.Function("lr", [d.x], [ca.densify(claim.lhs - claim.rhs), ca.densify(claim.lhs), ca.densify(claim.rhs)], ["x"], ["g", "l", "r"])
    if f.n_instructions() > SYMPY_MAX_INSTRUCTIONS:
        return None, 0
    import sympy as sp

    syms = [sp.Symbol(f"x{k}", real=True) for k in range(d.nx)]
    try:
        (g,), (l,), (r,) = walk(f, [syms], _SympyBackend())
    except Unsupported:
        return None, 0
    lo, hi = d.lo.astype(float), d.hi.astype(float)
    tried, seen = 0, set()
    for k in range(X.shape[1]):
        x = np.clip(X[:, k], lo, hi)
        opts = [_algebraic_options(float(v), a, b, b - a) if b > a else [] for v, a, b in zip(x, lo, hi)]
        if not any(opts):
            continue
        for level in range(max(len(o) for o in opts)):
            pt = []
            for j, o in enumerate(opts):
                if o:
                    pt.append(o[min(level, len(o) - 1)])
                else:
                    pt.append(sp.Rational(*simplest_between(Fraction(max(lo[j], x[j] - 1e-7 * (hi[j] - lo[j]))), Fraction(min(hi[j], x[j] + 1e-7 * (hi[j] - lo[j])))).as_integer_ratio()))
            key = tuple(pt)
            if key in seen:
                continue
            seen.add(key)
            tried += 1
            if tried > max_points:
                return None, tried
            sub = dict(zip(syms, pt))
            z = g.subs(sub)
            try:
                if abs(complex(sp.N(z, 40))) > 1e-30:
                    continue  # clearly not 0: no simplification needed
            except (TypeError, ValueError):
                continue
            if sp.simplify(z) != 0:
                continue
            xd = np.array([float(a) for a in pt])
            old = flint.ctx.prec
            try:
                flint.ctx.prec = cert.HP_BITS
                balls = [flint.arb(sp.N(a, 80).__str__(), rad=flint.arb(10) ** -75 * (1 + abs(float(a)))) for a in pt]
                (bg,), (bl,), (br,) = walk(f, [balls], ArbBackend(cert.HP_BITS))
            finally:
                flint.ctx.prec = old
            if not bg.contains(0):  # pragma: no cover - SymPy and the balls disagree
                continue
            names = _exact_point(d, [str(a) for a in pt])
            return {
                "point": d.point(xd),
                "lhs": _fin(bl.mid()),
                "rhs": _fin(br.mid()),
                "exact": {"point": names, "lhs": str(sp.nsimplify(l.subs(sub))), "rhs": str(sp.nsimplify(r.subs(sub))), "lhs - rhs": "0", "arithmetic": "SymPy exact algebraic numbers (constants as the exact rationals of their doubles)"},
                "high_precision": {"bits": cert.HP_BITS, "lhs": cert.arb_str(bl), "rhs": cert.arb_str(br), "lhs - rhs": cert.arb_str(bg), "contains_exact": True},
                "found_by": "exact",
            }, tried
    return None, tried


def touching_matrix(claim, X):
    r"""An exact point where the strict definiteness claim fails, or ``(None, tried)``.

    At each exact point of :func:`snap_points`, the symmetric part
    :math:`P_s = (P + P^T)/2` is evaluated exactly and factorised by the exact
    :math:`LDL^T` of :func:`.certify.ldl_exact`; a failed factorisation gives a rational
    :math:`u \ne 0` with :math:`s\,u^T P_s u \le 0`. The quadratic form is re-evaluated in
    ball arithmetic (it must contain the exact value) before it is reported.
    """
    d = claim.domain
    s, _ = claim.SENSES[claim.sense]
    n = claim.P.shape[0]
    f = claim.sym_fun()
    pts = snap_points(d, X, graph_constants(claim.P))
    tried = 0
    for p in pts:
        if not exact_inside(d, p):
            continue
        try:
            (vals,) = _exact(f, p)
        except Unsupported:
            continue
        tried += 1
        Pm = [[vals[i + j * n] for j in range(n)] for i in range(n)]
        Pm = [[(Pm[i][j] + Pm[j][i]) / 2 for j in range(n)] for i in range(n)]
        ok, info = ldl_exact(Pm, claim.sense)
        if ok:
            continue
        u = [Fraction(a) for a in info["witness_u"]]
        q = sum(u[i] * Pm[i][j] * u[j] for i in range(n) for j in range(n))
        if not (s * q <= 0 and any(a != 0 for a in u)):  # pragma: no cover - ldl_exact's witness
            continue
        (bv,) = _ball(f, p)
        old = flint.ctx.prec
        flint.ctx.prec = cert.HP_BITS
        ua = [flint.arb(int(a.numerator)) / int(a.denominator) for a in u]
        qb = sum(ua[i] * bv[i + j * n] * ua[j] for i in range(n) for j in range(n))
        flint.ctx.prec = old
        if not _contains(qb, q):  # pragma: no cover - a backend disagreement
            continue
        pt = _float_point(d, p)
        pt["u"] = [float(a) for a in u]
        ep = _exact_point(d, p)
        ep["u"] = [str(a) for a in u]
        return {
            "point": pt,
            "lhs": float(q),
            "rhs": 0.0,
            "exact": {"point": ep, "uPu": str(q), "pivots": info.get("pivots"), "arithmetic": "exact rationals (LDL^T of (P + P^T)/2)"},
            "high_precision": {"bits": cert.HP_BITS, "uPu": cert.arb_str(qb), "contains_exact": True},
            "found_by": "exact",
        }, tried
    return None, tried


def singular_everywhere(claim, x, budget=1.5):
    r"""Proof that the symmetric part is singular at every point, and a reported point, or None.

    :math:`P_s = (P + P^T)/2 \equiv 0`, or (for ``n <=`` :data:`MAX_DET_SIZE`)
    :math:`\det P_s \equiv 0`, by polynomial reduction (:func:`.certify.poly_zero`). Then
    at every point there is :math:`u \ne 0` with :math:`P_s u = 0`, so
    :math:`u^T P u = 0` and neither ``pd`` nor ``nd`` holds. The counterexample is the
    double point ``x`` (in the domain) with ``u`` the eigenvector of the smallest
    :math:`|\lambda|`, whose quadratic form is re-evaluated in 200-bit ball arithmetic.
    """
    d = claim.domain
    n = claim.P.shape[0]
    Ps = 0.5 * (claim.P + claim.P.T)
    ok, c = poly_zero(Ps, d, budget=budget)
    what = "(P + P^T)/2 = 0 identically"
    if not ok and n <= MAX_DET_SIZE:
        try:
            det = ca.det(Ps)
        except Exception:  # pragma: no cover - CasADi det unavailable
            return None
        ok, c = poly_zero(det, d, budget=budget)
        what = "det((P + P^T)/2) = 0 identically"
    if not ok:
        return None
    f = claim.sym_fun()
    Pk = np.asarray(f(ca.DM(x)), float)
    if not np.all(np.isfinite(Pk)):
        return None
    w, U = np.linalg.eigh(Pk)
    u = U[:, int(np.argmin(np.abs(w)))]
    (vals,) = cert.hp_eval(f, x)
    old = flint.ctx.prec
    flint.ctx.prec = cert.HP_BITS
    ua = [flint.arb(float(a)) for a in u]
    qb = sum(ua[i] * vals[i + j * n] * ua[j] for i in range(n) for j in range(n))
    flint.ctx.prec = old
    pt = dict(d.point(x)) if d.nx else {}
    pt["u"] = u.tolist()
    return {
        "point": pt,
        "lhs": float(qb.mid()),
        "rhs": 0.0,
        "proof": {"statement": what + f": at every point some u != 0 has (P + P^T)/2 u = 0, so u^T P u = 0 and the matrix is not {claim.sense}", "method": c["method"], "data": c["data"]},
        "high_precision": {"bits": cert.HP_BITS, "uPu": cert.arb_str(qb), "note": "u is the double eigenvector of the smallest |eigenvalue|; the exact null vector gives u^T P u = 0"},
        "found_by": "polynomial-reduction",
    }


def zero_everywhere(claim, x, budget=1.0):
    r"""Proof that :math:`l - r \equiv 0` (the strict ``lhs < rhs`` fails at every point), or None.

    The counterexample is the double point ``x`` with both sides re-evaluated in 200-bit
    ball arithmetic.
    """
    from .zero import prove_zero

    ok, how, c = prove_zero(claim.lhs - claim.rhs, claim.domain, budget, randomized=False)
    if not ok:
        return None
    d = claim.domain
    f = ca.Function("lr", [d.x], [ca.densify(claim.lhs), ca.densify(claim.rhs)], ["x"], ["l", "r"])
    (bl,), (br,) = cert.hp_eval(f, x)
    return {
        "point": d.point(x) if d.nx else {},
        "lhs": _fin(bl.mid()),
        "rhs": _fin(br.mid()),
        "proof": {"statement": f"lhs - rhs = 0 identically ({how}): the strict inequality fails at every point", "method": c["method"], "data": c["data"]},
        "high_precision": {"bits": cert.HP_BITS, "lhs": cert.arb_str(bl), "rhs": cert.arb_str(br)},
        "found_by": "polynomial-reduction",
    }


def margin_evidence(domain, margin, at, tol, tried, value=None):
    """Evidence of an inconclusive strict claim: the smallest margin found and where.

    ``margin`` is relative (``(rhs - lhs) / (1 + |lhs| + |rhs|)``, or the smallest
    eigenvalue of ``s P`` over ``1 + max |eigenvalue|``); ``value`` the absolute one.
    """
    out = {
        "relative": float(margin),
        "at": at,
        "tolerance": float(tol),
        "exact_points_tried": int(tried),
        "reading": "strict claim: the smallest margin found is within the tolerance of 0; no exact touching point, no proof either way",
    }
    if value is not None:
        out["value"] = float(value)
    return out
