r"""Decrease claims whose bound is a quadratic form, detected without ``via=``.

An inequality ``lhs <= rhs`` (a ``"<="`` / ``"<"`` :class:`~.lyapunov.LyapunovStep`:
``Vdot <= printed``) that the other routes did not prove is tried once more as a composition
(:mod:`.quadratic`): if the residual

.. math::

   r(x) = \mathrm{rhs}(x) - \mathrm{lhs}(x) \equiv x_S^T P x_S, \qquad P \succeq 0
   \ (\succ 0 \text{ for a strict claim}),

for a subset :math:`x_S` of the domain's scalar variables, the claim holds. A named
sub-expression linear in the variables (``s = ed + Lambda e``) gives a quadratic form in the
variables too, so ``-s^T K s`` is found as :math:`x^T P x` with ``P`` built from ``K`` and
``Lambda``.

**Detection (floats, seeded).** Two points :math:`x_1, x_2` of the domain's box are drawn
with ``numpy.random.default_rng(claim.seed + 11)``. The residual must be homogeneous of
degree 2 there (:math:`r(2x) = 4 r(x)`, :math:`r(x/2) = r(x)/4`, relative 1e-7); its Hessians
(CasADi AD) at both points must agree (relative 1e-7 of the largest entry); their mean over 2
is the guess :math:`\tilde P` (entries below 1e-9 of the largest set to 0); :math:`S` is the
set of variables with a non-zero row of :math:`\tilde P` (the variables ``r`` depends on).
``r`` and its gradient must vanish at :math:`x = 0` and at :math:`x_1` with
:math:`x_S = 0` (where finite), and :math:`r(x_k) = x_{k,S}^T \tilde P x_{k,S}`.

**Exact P (the snapping rule).** In this order:

1. *exact polarization*: ``r`` evaluated in exact rationals (:class:`.walk.ExactBackend`) at
   :math:`x_S = e_i` and :math:`x_S = e_i + e_j` (the other variables at 0, else at their
   box's midpoint), :math:`P_{ii} = r(e_i)`, :math:`P_{ij} = (r(e_i + e_j) - P_{ii} - P_{jj})/2`
   for the entries where :math:`\tilde P_{ij} \ne 0` -- exactly the rationals the graph's
   doubles give (products of gains included); kept if within 1e-6 of :math:`\tilde P`;
2. *rational snapping*: each entry of :math:`\tilde P` to
   ``Fraction(p).limit_denominator(10**6)``, kept if within 1e-9 (relative) of ``p``.

**Proof.** ``P`` exactly PSD (PD) by the rational :math:`LDL^T` (:func:`.exact.ldl_exact`),
then the identity :math:`\mathrm{lhs} - \mathrm{rhs} + x_S^T P x_S = 0` by the identity
routes (:func:`.zero.prove_zero`), the form's coefficients exact (:func:`.quadratic.exact_form`).
The certificate is the ``composition`` of :mod:`.quadratic` with ``data.detected`` (how the
form was found and ``P`` obtained), ``data.variables`` and ``P`` as exact ``"p/q"`` strings;
:func:`verify_detected` re-checks both parts from them.

**Strict claims.** :math:`x_S^T P x_S > 0` needs :math:`P \succ 0` *and* :math:`x_S \ne 0` at
every point of the domain; at :math:`x_S = 0` the margin is 0. A strict claim is proven this
way only when the domain excludes :math:`x_S = 0`: a variable of ``S`` whose box leaves out 0,
or a puncture ``Domain.punctured(z)`` at 0 with ``z`` plain variables all in ``S`` (every
point with :math:`x_S = 0` then has ``z = 0`` and is left out). Otherwise the evidence says
that :math:`x_S = 0` lies in the domain.

A wrong guess (the identity part not proven) or a ``P`` that is not PSD leaves the claim to
the other routes' verdict, with ``evidence["detected_quadratic"]`` saying why; a residual
that is not detected as a quadratic form adds nothing to the evidence.
"""
from __future__ import annotations

import time
from fractions import Fraction

import casadi as ca
import numpy as np

from .base import claim_sides
from .exact import ldl_exact, ldl_frac, psd_exact
from .quadratic import exact_form, identity_part, prove_parts
from .walk import ExactBackend, Unsupported, walk

__all__ = ["detect_quadratic", "try_detected", "verify_detected", "flat_names", "nonzero_reason",
           "AGREE_RTOL", "ZERO_RTOL", "SNAP_DENOMINATOR", "SNAP_RTOL"]

#: Relative agreement of the two Hessians and of the degree-2 homogeneity test.
AGREE_RTOL = 1e-7
#: Entries of the guessed P below this fraction of the largest are read as 0.
ZERO_RTOL = 1e-9
#: Largest denominator of the rational snapping (rule 2).
SNAP_DENOMINATOR = 10**6
#: Relative distance a snapped entry may have from its float guess.
SNAP_RTOL = 1e-9


def flat_names(d):
    """The names of the domain's scalar variables, flat (``"qd[0]"`` for an entry of a vector)."""
    out = []
    for v in d.vars:
        out += [v.name] if v.size == 1 else [f"{v.name}[{i}]" for i in range(v.size)]
    return out


def _symbols(d, idx):
    x = d.x
    return ca.vertcat(*[x[i] for i in idx]) if idx else ca.SX(0, 1)


def nonzero_reason(d, idx):
    """Why :math:`x_S \\ne 0` at every point of the domain ``d`` (``idx``: the flat indices of
    :math:`S`), or None when a point with :math:`x_S = 0` may lie in it."""
    lo, hi, names = d.lo, d.hi, flat_names(d)
    for i in idx:
        if lo[i] > 0 or hi[i] < 0:
            return f"{names[i]} in [{lo[i]:g}, {hi[i]:g}] is never 0"
    syms = [str(d.x[i]) for i in range(d.nx)]
    for label, z, p in d.punctures:
        if np.any(np.asarray(p) != 0):
            continue
        ents = [z[k] for k in range(z.numel())]
        if not all(e.is_symbolic() for e in ents):
            continue
        T = [syms.index(str(e)) for e in ents if str(e) in syms]
        if len(T) == len(ents) and set(T) <= set(idx):
            return f"the domain is punctured at {label} (variables {', '.join(names[t] for t in T)}, all in the form)"
    return None


def _exact_P(fr, d, idx, Pt, deadline):
    """Rule 1: P by exact polarization, or (None, why)."""
    n = d.nx
    bases = [[Fraction(0)] * n, [Fraction(0.5 * (a + b)) for a, b in zip(d.lo, d.hi)]]
    why = ""
    for base in bases:
        def at(ones):
            v = list(base)
            for i in idx:
                v[i] = Fraction(0)
            for i in ones:
                v[i] = Fraction(1)
            return walk(fr, [v], ExactBackend(), deadline=deadline)[0][0]

        try:
            m = len(idx)
            P = [[Fraction(0)] * m for _ in range(m)]
            for a in range(m):
                P[a][a] = at([idx[a]])
            for a in range(m):
                for b in range(a + 1, m):
                    if Pt[a, b] != 0:
                        P[a][b] = P[b][a] = (at([idx[a], idx[b]]) - P[a][a] - P[b][b]) / 2
        except (Unsupported, ZeroDivisionError, OverflowError) as exc:
            why = f"exact evaluation not possible ({exc})"
            continue
        scale = max(float(np.max(np.abs(Pt))), 1e-300)
        if max(abs(float(P[a][b]) - Pt[a, b]) for a in range(m) for b in range(m)) <= 1e-6 * scale:
            return P, "exact polarization (r evaluated in exact rationals at x_S = e_i, e_i + e_j)"
        why = "exact polarization disagrees with the float Hessian"
    return None, why


def _snapped_P(Pt):
    """Rule 2: every entry snapped to a rational of denominator <= SNAP_DENOMINATOR, or None."""
    m = Pt.shape[0]
    P = [[Fraction(0)] * m for _ in range(m)]
    for a in range(m):
        for b in range(m):
            p = float(Pt[a, b])
            s = Fraction(p).limit_denominator(SNAP_DENOMINATOR)
            if abs(float(s) - p) > SNAP_RTOL * max(1.0, abs(p)):
                return None
            P[a][b] = s
    for a in range(m):
        for b in range(a + 1, m):
            P[a][b] = P[b][a] = (P[a][b] + P[b][a]) / 2
    return P


def detect_quadratic(claim):
    """Guess the form of ``rhs - lhs``: ``(idx, candidates, detail)`` with ``candidates`` a
    list of ``(P, how)`` (P exact, symmetric, over the flat variable indices ``idx``), or
    ``(None, note, None)`` when the residual is not (numerically) a quadratic form."""
    lhs, rhs, _ = claim_sides(claim)
    d = claim.domain
    if d.nx == 0:
        return None, "no variables", None
    x = d.x
    r = ca.SX(rhs - lhs)
    fr = ca.Function("autoquad_r", [x], [r], ["x"], ["r"])
    seed = int(claim.seed) + 11
    rng = np.random.default_rng(seed)
    lo, hi = d.lo, d.hi
    pts = [lo + rng.random(d.nx) * (hi - lo) for _ in range(2)]

    def val(p):
        return float(fr(p))

    for p in pts:
        r1, r2, r3 = val(p), val(2 * p), val(0.5 * p)
        if not np.all(np.isfinite([r1, r2, r3])):
            return None, "residual not finite at the test points", None
        if abs(r2 - 4 * r1) > AGREE_RTOL * (abs(r2) + 4 * abs(r1)) or abs(4 * r3 - r1) > AGREE_RTOL * (4 * abs(r3) + abs(r1)):
            return None, "rhs - lhs is not homogeneous of degree 2 in the variables (r(2x) != 4 r(x))", None
    H, g = ca.hessian(r, x)
    F = ca.Function("autoquad_rgH", [x], [r, g, H], ["x"], ["r", "g", "H"])
    H1, H2 = (np.asarray(ca.DM(F(p)[2]).full(), float) for p in pts)
    scale = max(np.max(np.abs(H1)), np.max(np.abs(H2)))
    if not np.isfinite(scale) or scale == 0:
        return None, "the Hessian of rhs - lhs is zero or not finite at the test points", None
    if np.max(np.abs(H1 - H2)) > AGREE_RTOL * scale:
        return None, f"the Hessians of rhs - lhs at two seeded points disagree (seed {seed}): not a constant quadratic form", None
    Pf = 0.25 * (H1 + H2)
    Pf = 0.5 * (Pf + Pf.T)
    Pf[np.abs(Pf) <= ZERO_RTOL * scale] = 0.0
    idx = [i for i in range(d.nx) if np.any(Pf[i] != 0)]
    Pt = Pf[np.ix_(idx, idx)]
    x0 = pts[0].copy()
    x0[idx] = 0.0
    checked = 0
    for p in (np.zeros(d.nx), x0):
        rv, gv, _ = F(p)
        rv, gv = float(rv), np.asarray(ca.DM(gv).full(), float).ravel()
        if not (np.isfinite(rv) and np.all(np.isfinite(gv))):
            continue
        checked += 1
        if abs(rv) > ZERO_RTOL * scale or np.max(np.abs(gv), initial=0.0) > AGREE_RTOL * scale * (1 + np.max(np.abs(p), initial=0.0)):
            return None, "rhs - lhs or its gradient does not vanish at x_S = 0", None
    if not checked:
        return None, "rhs - lhs not finite at x = 0 nor at x_S = 0", None
    for p in pts:
        ps = p[idx]
        q = float(ps @ Pt @ ps)
        if abs(val(p) - q) > AGREE_RTOL * (abs(q) + scale * float(ps @ ps)):
            return None, "rhs - lhs differs from the guessed quadratic form at the test points", None
    cands = []
    Pe, why = _exact_P(fr, d, idx, Pt, time.monotonic() + 5.0 * claim.budget)
    if Pe is not None:
        cands.append((Pe, why))
    Ps = _snapped_P(Pt)
    if Ps is not None and (Pe is None or Ps != Pe):
        cands.append((Ps, f"rational snapping (Fraction.limit_denominator({SNAP_DENOMINATOR}) of the float guess, within {SNAP_RTOL:g})"))
    names = flat_names(d)
    detail = f"Hessian of rhs - lhs at 2 seeded points (seed {seed}) agree; quadratic form in {', '.join(names[i] for i in idx)}"
    if not cands:
        return None, f"{detail}; P not snapped to exact rationals ({why}; entries are not rationals of denominator <= {SNAP_DENOMINATOR})", None
    return idx, cands, detail


def try_detected(claim):
    """The automatic composition for ``claim`` (an :class:`.inequality.Inequality`, or the
    inequality of a Lyapunov step): ``(Verdict or None, note)``.

    The note is empty when ``rhs - lhs`` is not detected as a quadratic form (the reason is
    :func:`detect_quadratic`'s); otherwise it says why the detected form gave no proof (the
    identity part not proven, ``P`` not PSD, a strict claim on a domain containing
    :math:`x_S = 0`)."""
    sides = claim_sides(claim)
    if sides is None:
        return None, "not an inequality"
    strict = sides[2]
    idx, cands, detail = detect_quadratic(claim)
    if idx is None:
        return None, ""  # no quadratic form detected: nothing to add to the evidence
    d = claim.domain
    names = flat_names(d)
    sense = "pd" if strict else "psd"
    if strict:
        why0 = nonzero_reason(d, idx)
        if why0 is None:
            return None, (f"{detail}; a strict claim is not proven this way: x_S^T P x_S = 0 at x_S = 0 "
                          f"({', '.join(names[i] for i in idx)} = 0), which lies in the domain (the margin there is 0)")
    notes = []
    for P, how in cands[:2]:
        ok, info = ldl_exact(P, sense)
        if not ok:
            notes.append(f"P ({how}) is not positive {'definite' if strict else 'semidefinite'} (exact witness u with u^T P u = {info['uPu']})")
            continue
        try:
            form = exact_form(_symbols(d, idx), P)
        except ValueError as exc:
            notes.append(f"P ({how}) has entries the identity routes cannot read exactly ({exc})")
            continue
        ident = identity_part(claim, form)
        fields = {
            "route": "quadratic",
            "detected": {"how": f"automatic: {detail}", "P_from": how, "seed": int(claim.seed) + 11},
            "sense": sense,
            "variables": [names[i] for i in idx],
            "z_entries": len(idx),
            "P": [[str(v) for v in row] for row in P],
        }
        if strict:
            fields["detected"]["nonzero"] = why0
        v, note = prove_parts(claim, ident, info, fields, sense=sense)
        if v is not None:
            v.evidence["composition"]["detected"] = f"{detail}; P by {how}" + (f"; x_S != 0: {why0}" if strict else "")
            return v, ""
        notes.append(f"{note} (P by {how})")
    return None, f"{detail}; " + "; ".join(notes)


def verify_detected(claim, cert, verify_certificate):
    """Re-check a detected ``composition`` certificate for ``claim``: P exactly PSD (a plain
    rational :math:`LDL^T` with pivots > 0 and the domain excluding :math:`x_S = 0` for a
    strict claim), then the identity part replayed by ``verify_certificate``."""
    sides = claim_sides(claim)
    data = cert.get("data", {})
    if sides is None or "detected" not in data or data.get("route") != "quadratic":
        return False
    d = claim.domain
    names = flat_names(d)
    try:
        idx = [names.index(n) for n in data["variables"]]
        P = [[Fraction(s) for s in row] for row in data["P"]]
    except (ValueError, KeyError, TypeError):
        return False
    m = len(idx)
    if len(set(idx)) != m or len(P) != m or any(len(row) != m for row in P):
        return False
    if any(P[a][b] != P[b][a] for a in range(m) for b in range(m)):
        return False
    if sides[2]:
        if not ldl_frac(P)[0] or nonzero_reason(d, idx) is None:
            return False
    elif not psd_exact(P):
        return False
    try:
        form = exact_form(_symbols(d, idx), P)
    except ValueError:
        return False
    return bool(verify_certificate(identity_part(claim, form), data["identity"]))
