r"""Inequalities in fewer variables by composition: ``via=Reduction(z, w, form)``.

An inequality ``lhs <= rhs`` (``<`` when strict) over a domain of many variables ``x`` is
often, identically, a function of a few named sub-expressions ``z(x)`` (a sliding variable
``s``, a tracking error ``e``, ...). ``Inequality(..., via=Reduction(z, w, form))`` (and
``LyapunovStep(..., via=...)``) proves it as two parts:

.. math::

   \underbrace{l(x) - r(x) \equiv F(z(x))}_{\text{identity}}
   \quad\text{and}\quad
   \underbrace{F(w) \le 0 \ \ \forall w \in W}_{\text{bound}},
   \qquad z(\mathcal{D}) \subseteq W
   \;\Longrightarrow\; l(x) \le r(x) \ \ \forall x \in \mathcal{D},

with ``w`` fresh SX symbols of ``z``'s shape and ``F = form`` an SX expression of ``w``
alone. The three steps:

* **box** -- ``W`` is the outward-rounded interval enclosure (python-flint ``arb``) of ``z``
  over the domain's box, which contains ``z(x)`` for every ``x`` of the domain; a box given
  by the user (``box=(lo, hi)``) is checked to contain that enclosure;
* **identity** -- ``l - r - F(z(x)) = 0`` by the engine's identity routes
  (:func:`.kinds.prove_zero`: structural zero, randomized identity test, polynomial
  reduction, SymPy; piecewise operations decided on the box);
* **bound** -- :math:`F \le 0` on ``W`` by interval branch-and-bound in ``dim(w)`` variables.
  A separable form is split first: ``F`` is read as :math:`\sum_j c_j T_j(w) + c_0`
  (sums, differences, negations and constant factors of the form's own SX graph, the
  coefficients :math:`c_j` exact rationals), the terms grouped by the ``w`` entries they
  share, and each group :math:`F_g` gets a target :math:`t_g` (a double) with

  .. math:: \sum_g t_g + \overline{c_0} \le 0 \ \text{(exact rationals)}, \qquad
            \sup_{W_g} F_g \le t_g \ \text{(branch-and-bound in } \dim w_g \text{ variables)},

  so that :math:`F \le \sum_g t_g + c_0 \le 0`. Strict claims need every
  :math:`\sup F_g < t_g` (a finite tree of boxes: a strict margin, never 0). A non-strict
  claim keeps the engine's tolerance: the right-hand side ``0`` is the claim's ``tol``
  (:math:`l - r \le \mathrm{tol}` implies the engine's non-strict test
  :math:`l - r \le \mathrm{tol}\,(1 + |l| + |r|)`); a strict one has none.

The certificate (``"method": "composition"``, ``data.route = "reduction"``) records the box,
the identity's certificate, and per group its variables, its target and its bisection tree;
:func:`.certify.verify_certificate` re-derives the enclosure, the split and the constant,
re-checks the targets' sum exactly and replays every tree and the identity certificate.

Nothing in the bound part is a counterexample to the claim: a point of ``W`` where ``F > 0``
need not be of the form ``z(x)``. A failed part (identity not proven, box not containing
the enclosure, ``F`` positive somewhere or the search undecided) makes the claim fall back to
the other routes, with ``evidence["composition"]`` saying which part failed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import casadi as ca
import numpy as np

from .arb_backend import flint  # python-flint, imported on first use
from ..errors import WorkbenchError
from .base import claim_sides
from .balls import BB_BITS
from .interval import interval_prove, replay_tree
from .domain import Domain, Var
from .identity import Identity
from .verdict import Verdict
from .walk import ArbBackend, Unsupported, arb_of, walk
from .zero import prove_zero

__all__ = ["Reduction", "compose_reduction", "verify_reduction", "claim_sides", "MAX_GROUP_DIM"]

#: Largest number of ``w`` entries of one group the branch-and-bound is tried on.
MAX_GROUP_DIM = 8
#: Samples per group used to choose its target.
TARGET_SAMPLES = 400


@dataclass
class Reduction:
    r"""The form :math:`F(w)` an inequality reduces to, with :math:`w := z(x)`.

    Means: :math:`l - r \equiv F(z(x))` on the domain, and :math:`F(w) \le 0` (``< 0`` for a
    strict claim) for every :math:`w \in W \supseteq z(\mathcal{D})`.

    Parameters
    ----------
    z : casadi.SX
        Expressions of the domain's variables (``m`` entries, any shape; read column-major).
    w : casadi.SX
        ``m`` fresh symbols (the same shape as ``z``), the variables of ``form``.
    form : casadi.SX or callable
        A scalar expression of ``w`` alone (no other symbols), or ``form(w) -> SX``.
    box : (array_like, array_like), optional
        ``(lo, hi)`` of ``W`` (``m`` entries each). Default: the outward-rounded interval
        enclosure of ``z`` over the domain's box. A given box must contain that enclosure.

    Examples
    --------
    ``s^T sdot <= -eta (||s||_1 - n phi)`` with ``sdot = -K sat(s/phi)``::

        w = ca.SX.sym("w", n)
        sat = ca.fmin(1, ca.fmax(-1, w / phi))
        form = ca.dot(w, -K * sat) + eta * (ca.sum1(ca.fabs(w)) - ca.sum1(phi))
        Inequality(id, text, ca.dot(s, sdot), rhs, d, via=Reduction(s, w, form))
    """

    z: object
    w: object
    form: object
    box: object = None

    def __post_init__(self):
        z, w = ca.SX(self.z), ca.SX(self.w)
        if z.shape != w.shape and z.numel() != w.numel():
            raise WorkbenchError(f"Reduction: w {w.shape} must have the shape of z {z.shape}")
        wv = ca.vec(w)
        if not all(wv[i].is_symbolic() for i in range(wv.numel())) or len({wv[i].name() for i in range(wv.numel())}) != wv.numel():
            raise WorkbenchError("Reduction: w must be distinct plain SX symbols (e.g. ca.SX.sym('w', m))")
        form = self.form(w) if callable(self.form) else self.form
        form = ca.SX(form)
        if form.numel() != 1:
            raise WorkbenchError(f"Reduction: form must be a scalar expression of w, got shape {form.shape}")
        names = {wv[i].name() for i in range(wv.numel())}
        other = sorted({s.name() for s in ca.symvar(form)} - names)
        if other:
            raise WorkbenchError(f"Reduction: form uses symbols other than w: {', '.join(other)}")
        self._zv, self._wv, self._form = ca.vec(z), wv, form
        if self.box is not None:
            lo, hi = (np.asarray(b, float).ravel() for b in self.box)
            if lo.shape != (wv.numel(),) or hi.shape != (wv.numel(),) or np.any(lo > hi):
                raise WorkbenchError(f"Reduction: box must be (lo, hi) of {wv.numel()} entries each with lo <= hi")
            self._box = (lo, hi)
        else:
            self._box = None

    @property
    def entries(self):
        """The number ``m`` of entries of ``z`` (and ``w``)."""
        return int(self._wv.numel())

    def form_expr(self):
        """The form :math:`F(w)` (SX scalar)."""
        return self._form

    def substituted(self):
        """:math:`F(z(x))`: the form with ``w := z``."""
        return ca.substitute(self._form, self._wv, self._zv)

    # ------------------------------------------------------------------
    def enclosure(self, domain):
        """Outward-rounded enclosure ``(lo, hi)`` (doubles) of ``z`` over the domain's box."""
        if domain.nx:
            f = ca.Function("reduction_z", [domain.x], [ca.densify(self._zv)], ["x"], ["z"])
            box = [arb_of((a, b)) for a, b in zip(domain.lo, domain.hi)]
        else:
            f = ca.Function("reduction_z", [], [ca.densify(self._zv)], [], ["z"])
            box = None
        old = flint.ctx.prec
        try:
            (vals,) = walk(f, [box] if box is not None else [], ArbBackend(BB_BITS))
        finally:
            flint.ctx.prec = old
        if not all(v.is_finite() for v in vals):
            raise Unsupported("z is not bounded on the domain's box")
        lo = np.array([_down(v.lower()) for v in vals])
        hi = np.array([_up(v.upper()) for v in vals])
        return lo, hi, vals

    def terms(self):
        """``(groups, constants)``: the form as :math:`\\sum_j c_j T_j(w) + c_0`.

        ``groups`` is a list of ``(indices of w, [(Fraction c_j, SX T_j), ...])``, terms
        grouped by shared ``w`` entries (sorted by their smallest index); ``constants`` the
        ``(c_j, T_j)`` that depend on no ``w``.
        """
        wv = self._wv
        m = wv.numel()
        out, stack = [], [(Fraction(1), self._form)]
        while stack:
            c, e = stack.pop()
            if c == 0:
                continue
            if e.is_op(ca.OP_ADD):
                stack += [(c, e.dep(1)), (c, e.dep(0))]
            elif e.is_op(ca.OP_SUB):
                stack += [(-c, e.dep(1)), (c, e.dep(0))]
            elif e.is_op(ca.OP_NEG):
                stack.append((-c, e.dep(0)))
            elif e.is_op(ca.OP_TWICE):
                stack.append((2 * c, e.dep(0)))
            elif e.is_op(ca.OP_MUL) and e.dep(0).is_constant() and _finite(e.dep(0)):
                stack.append((c * Fraction(float(e.dep(0))), e.dep(1)))
            elif e.is_op(ca.OP_MUL) and e.dep(1).is_constant() and _finite(e.dep(1)):
                stack.append((c * Fraction(float(e.dep(1))), e.dep(0)))
            elif e.is_op(ca.OP_DIV) and e.dep(1).is_constant() and _finite(e.dep(1)) and float(e.dep(1)) != 0:
                stack.append((c / Fraction(float(e.dep(1))), e.dep(0)))
            else:
                out.append((c, e))
        consts, parts = [], []
        for c, e in out:
            dep = [i for i, d in enumerate(ca.which_depends(ca.SX(e), wv, 1, False)) if d] if m else []
            if not dep:
                consts.append((c, e))
            else:
                parts.append((set(dep), c, e))
        # union of terms that share a w entry
        groups = []
        for dep, c, e in parts:
            hit = [g for g in groups if g[0] & dep]
            merged = (set(dep).union(*[g[0] for g in hit]), [t for g in hit for t in g[1]] + [(c, e)])
            groups = [g for g in groups if not (g[0] & dep)] + [merged]
        groups = sorted(((sorted(g[0]), g[1]) for g in groups), key=lambda g: g[0][0])
        return groups, consts


def _finite(e):
    return math.isfinite(float(e))


def _down(a):
    """A double <= the exact arb ``a`` (one ulp outward after rounding)."""
    return math.nextafter(float(a), -math.inf)


def _up(a):
    return math.nextafter(float(a), math.inf)


def _exact(a):
    """The exact rational value of an exact arb (``a.lower()`` / ``a.upper()``)."""
    man, exp = a.man_exp()
    man, exp = int(man), int(exp)
    return Fraction(man * 2**exp) if exp >= 0 else Fraction(man, 2 ** (-exp))



def _identity(claim, lhs, rhs):
    kw = dict(samples=claim.samples, starts=claim.starts, seed=claim.seed, tol=claim.tol, budget=claim.budget, prove=claim.prove)
    return Identity(claim.id, f"{claim.statement} (identity part: lhs - rhs = form(z))", lhs - rhs, claim.via.substituted(), claim.domain, **kw)


# ----------------------------------------------------------------------
class _Group:
    """One independent part of the bound: :math:`F_g(w_g) - t_g \\le 0` on ``W_g``."""

    def __init__(self, red, idx, terms, lo, hi):
        self.idx, self.terms = list(idx), terms
        wv = red._wv
        self.domain = Domain(f"reduction group w[{', '.join(map(str, self.idx))}]")
        self.domain.vars = [Var(f"w[{i}]", wv[i], np.array([lo[i]]), np.array([hi[i]])) for i in self.idx]
        x = self.domain.x
        self.funs = [ca.Function("reduction_term", [x], [ca.densify(ca.SX(e))], ["w"], ["t"]) for _, e in terms]
        self.coefs = [c for c, _ in terms]
        self.float_fun = ca.Function("reduction_group", [x], [sum((float(c) * ca.SX(e) for c, e in terms), ca.SX(0))], ["w"], ["F"])

    def enclose(self, box):
        """Ball enclosure of :math:`F_g` on an arb box."""
        be = ArbBackend(BB_BITS)
        tot = flint.arb(0)
        for c, f in zip(self.coefs, self.funs):
            (v,) = walk(f, [box], be)
            tot += v[0] * (flint.arb(c.numerator) / c.denominator)
        return tot

    def leaf(self, target, strict):
        t = flint.arb(float(target))

        def test(box):
            g = self.enclose(box) - t
            if not g.is_finite():
                return False, float("inf")
            ok = bool(g.upper() < 0) if strict else bool(g.upper() <= 0)
            return ok, float(g.upper())

        return test

    def sample_max(self, seed):
        """Largest sampled value of :math:`F_g` (float) and where: centre, corners, a grid, uniform draws."""
        d = self.domain
        X = d.samples(TARGET_SAMPLES, seed)
        if d.nx <= 2:
            grid = np.linspace(0, 1, 65)
            G = np.array(np.meshgrid(*[grid] * d.nx)).reshape(d.nx, -1)
            X = np.hstack([X, d.lo[:, None] + G * (d.hi - d.lo)[:, None]])
        if np.all(d.lo <= 0) and np.all(d.hi >= 0):
            X = np.hstack([X, np.zeros((d.nx, 1))])
        F = np.asarray(self.float_fun.map(X.shape[1])(ca.DM(X))).ravel()
        F = np.where(np.isfinite(F), F, np.inf)
        k = int(np.argmax(F))
        return float(F[k]), X[:, k]


def _prepare(claim):
    """Box, groups and exact constant upper bound of ``claim.via``: ``(W, groups, c0hi)`` or raises Unsupported."""
    red = claim.via
    lo_e, hi_e, vals = red.enclosure(claim.domain)
    if red._box is not None:
        lo, hi = red._box
        if not all(flint.arb(float(a)) <= v.lower() and v.upper() <= flint.arb(float(b)) for a, b, v in zip(lo, hi, vals)):
            raise _BoxError(f"the given box does not contain the enclosure of z over the domain's box ({_fmt(lo_e, hi_e)})")
        source = "given"
    else:
        lo, hi, source = lo_e, hi_e, "enclosure"
    groups, consts = red.terms()
    if consts:
        f = ca.Function("reduction_c", [], [ca.vertcat(*[ca.SX(e) for _, e in consts])], [], ["c"])
        old = flint.ctx.prec
        try:
            (cv,) = walk(f, [], ArbBackend(BB_BITS))
            c0 = sum((v * (flint.arb(c.numerator) / c.denominator) for (c, _), v in zip(consts, cv)), flint.arb(0))
            if not c0.is_finite():
                raise Unsupported("the form's constant part is not finite")
            c0hi = _exact(c0.upper())
        finally:
            flint.ctx.prec = old
    else:
        c0hi = Fraction(0)
    big = [g for g, _ in groups if len(g) > MAX_GROUP_DIM]
    if big:
        raise Unsupported(f"a group of the form has {len(big[0])} > {MAX_GROUP_DIM} variables w")
    return (lo, hi, source), [_Group(red, idx, terms, lo, hi) for idx, terms in groups], c0hi


class _BoxError(Exception):
    pass


def _fmt(lo, hi):
    return "[" + ", ".join(f"[{a:.4g}, {b:.4g}]" for a, b in zip(lo[:4], hi[:4])) + (", ..." if len(lo) > 4 else "") + "]"


def _targets(samples, c0hi, strict):
    """Targets ``t_g`` (doubles) with ``sum t_g + c0hi <= 0`` exactly, or None if the sampled
    maxima leave no room (``strict``: no positive room)."""
    G = len(samples)
    slack = -(sum(Fraction(m) for m in samples) + c0hi)
    if slack < 0 or (strict and slack == 0):
        return None
    if G == 0:
        return []
    t = [float(Fraction(m) + slack / G) for m in samples[:-1]]
    last = -(c0hi + sum(Fraction(x) for x in t))
    v = float(last)
    if Fraction(v) > last:
        v = math.nextafter(v, -math.inf)
    t.append(v)
    return t


def _slack(claim, strict):
    """0 for a strict claim; the claim's tolerance for a non-strict one (``l - r <= tol``
    implies the engine's non-strict test ``l - r <= tol (1 + |l| + |r|)``)."""
    return Fraction(0) if strict else Fraction(float(claim.tol))


def compose_reduction(claim):
    """Try ``claim.via`` (a :class:`Reduction`): ``(Verdict or None, note)``.

    ``note`` says which part failed (box, identity or bound) when no proof is found.
    """
    sides = claim_sides(claim)
    if sides is None:
        return None, "composition via Reduction applies to inequalities ('<=' or '<')"
    lhs, rhs, strict = sides
    red = claim.via
    claim.check_free(lhs, rhs, red._zv)
    try:
        (lo, hi, source), groups, c0hi = _prepare(claim)
    except _BoxError as exc:
        return None, f"composition: box part failed ({exc})"
    except Unsupported as exc:
        return None, f"composition: bound part not tried ({exc})"
    ident = _identity(claim, lhs, rhs)
    ok, how, icert = prove_zero(ident.lhs - ident.rhs, claim.domain, claim.budget, seed=claim.seed)
    if not ok:
        return None, f"composition: identity part lhs - rhs = form(z) not proven ({how})"
    # targets from sampled maxima; a positive sampled value of the form is reported
    maxima = [g.sample_max(claim.seed + 11 * k) for k, g in enumerate(groups)]
    slack = _slack(claim, strict)
    t = _targets([m for m, _ in maxima], c0hi - slack, strict)
    if t is None:
        wpt = np.zeros(red.entries)
        for g, (_, x) in zip(groups, maxima):
            wpt[g.idx] = x
        val = sum(m for m, _ in maxima) + float(c0hi)
        rel = "< 0" if strict else "<= tol"
        return None, (f"composition: bound part failed: form(w) = {val:.6g} (not {rel}) at w = {_short(wpt)} in W = {_fmt(lo, hi)} "
                      f"(sampled; W encloses z(x), such a w need not be attained: no counterexample to the claim)")
    gcerts = []
    for k, (g, tg) in enumerate(zip(groups, t)):
        try:
            status, data = interval_prove(None, g.domain, strict=strict, budget=claim.budget, leaf=g.leaf(tg, strict), cost_fun=g.float_fun)
        except Unsupported as exc:
            return None, f"composition: bound part failed (interval arithmetic unsupported: {exc})"
        if status != "proven":
            return None, f"composition: bound part not proven on group w[{', '.join(map(str, g.idx))}] (target {tg:.6g}): {data}"
        gcerts.append({"variables": g.idx, "terms": len(g.terms), "target": tg, "certificate": data})
    data = {
        "route": "reduction",
        "identity": icert,
        "z_entries": red.entries,
        "box": {"lo": [float(a) for a in lo], "hi": [float(b) for b in hi], "source": source},
        "bound": {"groups": gcerts, "constant_upper": str(c0hi), "slack": str(slack), "strict": bool(strict)},
        "statement": (f"lhs - rhs = form(z(x)) identically (identity part); z(x) in W for every x of the domain (box part); "
                      f"form(w) {'< 0' if strict else '<= tol'} on W: sum over {len(groups)} independent group(s) of sup F_g {'<' if strict else '<='} t_g, "
                      f"sum t_g + c0 <= {'0' if strict else 'tol'} exactly (bound part)"),
    }
    c = {"method": "composition", "data": data}
    ev = {"composition": {"identity": how, "box": f"W = {source} {_fmt(lo, hi)}",
                          "bound": f"interval branch-and-bound on {len(groups)} group(s) of sizes {[len(g.idx) for g in groups]}, "
                                   f"{sum(gc['certificate']['data']['boxes'] for gc in gcerts)} boxes"}}
    if icert.get("probabilistic"):
        c["probabilistic"] = True
        ev["proof_kind"] = "probabilistic (identity part by the randomized identity test)"
    return Verdict("holds", "composition", ev, proven=True, certificate=c), ""


def _short(v):
    v = list(np.asarray(v, float))
    return "[" + ", ".join(f"{a:.4g}" for a in v[:6]) + (", ..." if len(v) > 6 else "") + "]"


def verify_reduction(claim, cert, verify_certificate):
    """Re-check a ``composition`` certificate of route ``reduction`` for ``claim`` (True iff it verifies);
    ``verify_certificate`` replays the identity part (:func:`.replay.verify_certificate`, passed in: it dispatches here)."""
    sides = claim_sides(claim)
    if sides is None or not isinstance(getattr(claim, "via", None), Reduction):
        return False
    lhs, rhs, strict = sides
    data = cert["data"]
    if data.get("route") != "reduction":
        return False
    bound = data["bound"]
    if strict and not bound.get("strict"):
        return False
    try:
        (lo, hi, _), groups, c0hi = _prepare(claim)
    except (_BoxError, Unsupported):
        return False
    red = claim.via
    # the recorded box must contain the enclosure (replayed) and match a given box
    lo_e, hi_e, vals = red.enclosure(claim.domain)
    wlo, whi = np.asarray(data["box"]["lo"], float), np.asarray(data["box"]["hi"], float)
    if wlo.shape != (red.entries,) or whi.shape != (red.entries,):
        return False
    if not all(flint.arb(float(a)) <= v.lower() and v.upper() <= flint.arb(float(b)) for a, b, v in zip(wlo, whi, vals)):
        return False
    if red._box is not None and not (np.array_equal(wlo, red._box[0]) and np.array_equal(whi, red._box[1])):
        return False
    recs = bound["groups"]
    if [g.idx for g in groups] != [list(r["variables"]) for r in recs]:
        return False
    if Fraction(bound["constant_upper"]) < c0hi:
        return False
    if sum(Fraction(float(r["target"])) for r in recs) + c0hi > _slack(claim, strict):
        return False
    import base64
    import zlib

    for g, r in zip(groups, recs):
        g = _Group(red, g.idx, g.terms, wlo, whi)  # on the recorded box
        cd = r["certificate"]["data"]
        if bool(cd.get("strict")) != bool(bound.get("strict")):
            return False
        tree = zlib.decompress(base64.b64decode(cd["tree_zlib_b64"])).decode()
        leaf = g.leaf(float(r["target"]), bool(bound.get("strict")))
        if not replay_tree(g.domain, tree, lambda box: leaf(box)[0], cd.get("frozen", ())):
            return False
    return bool(verify_certificate(_identity(claim, lhs, rhs), data["identity"]))
