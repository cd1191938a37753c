r"""Interval branch-and-bound with certificates (:func:`interval_prove`, :func:`replay_tree`).

Branch-and-bound on the domain box with python-flint ``arb`` enclosures (outward rounding):
every leaf box :math:`X` has :math:`\sup G(X) \le 0` (or is outside the domain's
constraints), so :math:`g \le 0` on the box. For definiteness, an interval :math:`LDL^T`
with positive pivot enclosures (:func:`interval_matrix_pd`). The certificate is the
bisection tree (preorder string, deterministic split rule).
"""
from __future__ import annotations

import time
from fractions import Fraction

import casadi as ca
import numpy as np

from .arb_backend import flint  # python-flint, imported on first use
from .balls import BB_BITS, arb_box
from .exact import ldl_frac
from .walk import ArbBackend, walk

__all__ = ["interval_prove", "replay_tree", "interval_matrix_pd", "split_mask", "box_budget", "COST_PER_INSTRUCTION", "MAX_BOXES", "RUNAWAY_FACTOR"]


def _split_dim(lo, hi, W):
    w = np.where(W > 0, (hi - lo) / np.where(W > 0, W, 1), -1.0)
    return int(np.argmax(w))


def _constraints_exclude(cfun, box, clo, chi):
    """True if some constraint's enclosure misses its interval [clo, chi] on the box."""
    if cfun is None:
        return False, False
    (vals,) = walk(cfun, [box], ArbBackend(BB_BITS))
    inside = True
    for v, a, b in zip(vals, clo, chi):
        if not v.is_finite():
            inside = False
            continue
        if v.upper() < a or v.lower() > b:
            return True, False
        if not (v.lower() >= a and v.upper() <= b):
            inside = False
    return False, inside


def split_mask(expr, domain):
    """Flat indices of the variables ``expr`` does not depend on (never split)."""
    if domain.nx == 0:
        return []
    dep = ca.which_depends(ca.vec(ca.SX(expr)), domain.x, 1, False)
    return [j for j, dj in enumerate(dep) if not dj]


#: Modelled cost of one box per SX instruction (seconds): box budgets are counted in boxes,
#: so verdicts do not depend on the machine's load; wall time is only a runaway guard (RUNAWAY_FACTOR).
COST_PER_INSTRUCTION = 4e-6
MAX_BOXES = 20000
#: Wall-time guard against a runaway search, as a multiple of its modelled budget. It is not a
#: budget: the box count and the polynomial-size caps decide where a search stops, so the
#: verdicts and their evidence are the same on a loaded or a slow machine (a search of the
#: study stops at its box count well before; at 20x, a machine at load 10 on 2 cores changed
#: the reported evidence of one claim).
RUNAWAY_FACTOR = 1000


def box_budget(f, budget):
    """Deterministic number of boxes for a time ``budget`` (seconds) on the Function ``f``."""
    n = max(f.n_instructions(), 10) if f is not None else 50
    return int(min(MAX_BOXES, max(200, budget / (COST_PER_INSTRUCTION * n))))


def interval_prove(gfun, domain, strict=False, max_boxes=None, budget=3.0, refute=None, min_rel_width=1e-7, frozen=(), leaf=None, cost_fun=None):
    r"""Branch-and-bound proof of :math:`g(x) \le 0` (``< 0`` if ``strict``) on the domain.

    Best-first: the undecided box with the largest upper bound of ``g`` is split next
    (bisection of its widest dimension relative to the domain box), so a thin violating
    set is reached quickly; every undecided box's midpoint is tried as a counterexample.

    Parameters
    ----------
    gfun : casadi.Function or None
        ``x -> g`` (scalar) on ``domain.x``; or None with ``leaf`` given.
    leaf : callable, optional
        ``leaf(box) -> (decided, priority)`` replacing the test ``sup g(box) <= 0``.
    refute : callable, optional
        ``refute(x) -> counterexample or None``; a returned counterexample stops the search.

    Returns
    -------
    (status, data)
        ``("proven", certificate)``, ``("refuted", counterexample)`` or ``("open", reason)``.
    """
    import heapq

    if max_boxes is None:
        max_boxes = box_budget(gfun if gfun is not None else cost_fun, budget)
    lo0, hi0 = domain.lo.astype(float), domain.hi.astype(float)
    W = hi0 - lo0
    W[list(frozen)] = 0.0
    cfun, clo, chi = domain.constraint_function()
    t0 = time.monotonic()
    be = ArbBackend(BB_BITS)

    if leaf is None:

        def leaf(box):
            (vals,) = walk(gfun, [box], be)
            g = vals[0]
            if not g.is_finite():
                return False, float("inf")
            ok = bool(g.upper() < 0) if strict else bool(g.upper() <= 0)
            return ok, float(g.upper())

    split, leaves = set(), {}
    heap = []
    state = {"count": 0, "open": 0, "depth": 0}

    def gmid(x):
        if gfun is None:
            return 0.0
        try:
            v = float(gfun(ca.DM(x)))
        except Exception:  # pragma: no cover
            return 0.0
        return v if np.isfinite(v) else 0.0

    def assess(path, lo, hi):
        """Decide a new box or queue it; a counterexample ends the search."""
        state["count"] += 1
        state["depth"] = max(state["depth"], len(path))
        box = arb_box(lo, hi)
        if _constraints_exclude(cfun, box, clo, chi)[0]:
            leaves[path] = "x"
            return None
        ok, prio = leaf(box)
        if ok:
            leaves[path] = "0"
            return None
        mid = lo + 0.5 * (hi - lo)
        gm = gmid(mid)
        if refute is not None and (gfun is None or gm > 0):
            ce = refute(mid)
            if ce is not None:
                return ce
        key = -prio if np.isfinite(prio) else -1e300
        # largest upper bound first; ties: largest value at the midpoint, then deepest
        heapq.heappush(heap, (key, -gm, -len(path), state["count"], path, lo, hi))
        return None

    old = flint.ctx.prec
    try:
        ce = assess("", lo0.copy(), hi0.copy())
        while ce is None and heap:
            if state["count"] > max_boxes:
                return "open", f"interval branch-and-bound: budget exhausted ({state['count']} boxes)"
            if time.monotonic() - t0 > RUNAWAY_FACTOR * budget:  # a runaway guard, not a budget
                return "open", "interval branch-and-bound: runaway guard (wall time) reached"
            *_, path, lo, hi = heapq.heappop(heap)
            j = _split_dim(lo, hi, W)
            if W.size == 0 or W[j] <= 0 or (hi[j] - lo[j]) <= min_rel_width * W[j]:
                if refute is not None:
                    for corner in (lo, hi):
                        ce = refute(corner.copy())
                        if ce is not None:
                            break
                leaves[path] = "?"
                state["open"] += 1
                continue
            split.add(path)
            m = lo[j] + 0.5 * (hi[j] - lo[j])
            hi1, lo2 = hi.copy(), lo.copy()
            hi1[j] = m
            lo2[j] = m
            ce = assess(path + "0", lo, hi1) or assess(path + "1", lo2, hi)
        if ce is not None:
            return "refuted", ce
    finally:
        flint.ctx.prec = old
    count, nopen, depth = state["count"], state["open"], state["depth"]
    if nopen:
        return "open", f"interval branch-and-bound: {nopen} box(es) undecided at the minimum width"
    import base64
    import sys
    import zlib

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10000))

    def enc(path):
        return "1" + enc(path + "0") + enc(path + "1") if path in split else leaves[path]

    tree = enc("")
    data = {
        "boxes": count,
        "leaves": sum(1 for v in leaves.values() if v == "0"),
        "excluded": sum(1 for v in leaves.values() if v == "x"),
        "max_depth": depth,
        "strict": bool(strict),
        "frozen": [int(j) for j in frozen],
        "precision_bits": BB_BITS,
        "recipe": "bisection at the midpoint of the widest dimension relative to the domain box (frozen dimensions never split); preorder tree: 1 = split, 0 = leaf proven, x = leaf outside the constraints",
        "tree_zlib_b64": base64.b64encode(zlib.compress(tree.encode(), 9)).decode(),
        "seconds": round(time.monotonic() - t0, 3),
    }
    return "proven", {"method": "interval", "data": data}


def replay_tree(domain, tree, leaf_ok, frozen=()):
    """Walk a bisection tree (preorder string) over ``domain``'s box; True iff every leaf passes."""
    lo0, hi0 = domain.lo.astype(float), domain.hi.astype(float)
    W = hi0 - lo0
    W[list(frozen)] = 0.0
    cfun, clo, chi = domain.constraint_function()
    pos = [0]

    def rec(lo, hi):
        if pos[0] >= len(tree):
            return False
        c = tree[pos[0]]
        pos[0] += 1
        box = arb_box(lo, hi)
        if c == "x":
            return _constraints_exclude(cfun, box, clo, chi)[0]
        if c == "0":
            return leaf_ok(box)
        j = _split_dim(lo, hi, W)
        m = lo[j] + 0.5 * (hi[j] - lo[j])
        hi1, lo2 = hi.copy(), lo.copy()
        hi1[j] = m
        lo2[j] = m
        return rec(lo, hi1) and rec(lo2, hi)

    old = flint.ctx.prec
    try:
        flint.ctx.prec = BB_BITS
        return rec(lo0.copy(), hi0.copy()) and pos[0] == len(tree)
    finally:
        flint.ctx.prec = old


def interval_matrix_pd(vals, n, shift=0.0):
    r"""Is every symmetric matrix of the ``n x n`` enclosure ``vals`` (column-major arbs), plus ``shift I``, PD?

    Two sufficient tests. First the midpoint test: with :math:`A_c` the (double) midpoints
    and :math:`r \ge \|A - A_c\|_\infty \ge \|A - A_c\|_2` a rigorous bound,

    .. math:: A_c - r I \succ 0 \ (\text{exact rational } LDL^T) \implies A \succ 0 ;

    then an interval :math:`LDL^T` with positive pivot enclosures.
    """
    import math

    A = [[(vals[i + j * n] + vals[j + i * n]) / 2 + (shift if i == j else 0) for j in range(n)] for i in range(n)]
    if not all(a.is_finite() for row in A for a in row):
        return False
    mids = [[float(a.mid()) for a in row] for row in A]
    r = flint.arb(0)
    for i in range(n):
        row = flint.arb(0)
        for j in range(n):
            row += (A[i][j] - flint.arb(mids[i][j])).abs_upper()
        r = r.max(row)
    rr = math.nextafter(float(r.upper()), math.inf)
    Mf = [[Fraction(mids[i][j]) - (Fraction(rr) if i == j else 0) for j in range(n)] for i in range(n)]
    for i in range(n):
        for j in range(i):
            Mf[i][j] = Mf[j][i] = (Mf[i][j] + Mf[j][i]) / 2 if i != j else Mf[i][j]
    if min(mids[i][i] for i in range(n)) - rr > 0 and ldl_frac(Mf)[0]:
        # symmetrising the midpoints moves them by at most half their difference, covered below
        asym = max(abs(mids[i][j] - mids[j][i]) for i in range(n) for j in range(n))
        if asym == 0.0:
            return True
    for k in range(n):
        d = A[k][k]
        if not d.lower() > 0:
            return False
        for i in range(k + 1, n):
            lik = A[i][k] / d
            for j in range(k + 1, n):
                A[i][j] = A[i][j] - lik * A[k][j]
    return True

