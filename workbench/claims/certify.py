"""Proofs with certificates, and high-precision confirmation of counterexamples.

Methods (the engine tries them in this order and names the one that succeeded):

* ``polynomial-reduction`` (:func:`poly_zero`) -- the residual of an identity, walked from
  the SX graph into exact rational functions over :math:`\\mathbb{Q}` with
  :math:`s_i = \\sin x_i`, :math:`c_i = \\cos x_i` and the normal form modulo the Groebner
  basis :math:`\\{s_i^2 + c_i^2 - 1,\\ r_j^2 - A_j\\}` (:class:`.walk.PolyBackend`):

  .. math::

     r = N / D, \\quad N \\bmod G = 0 \\implies r \\equiv 0 .

* ``ldl-exact`` (:func:`ldl_exact`) -- a constant symmetric matrix (its doubles are exact
  rationals) factorised :math:`P = L D L^T` in ``fractions.Fraction``; all pivots
  :math:`d_k > 0` proves :math:`P \\succ 0` (with symmetric pivoting for ``psd``).
* ``interval`` (:func:`interval_prove`) -- branch-and-bound on the domain box with
  python-flint ``arb`` enclosures (outward rounding): every leaf box :math:`X` has
  :math:`\\sup G(X) \\le 0` (or is outside the domain's constraints), so :math:`g \\le 0`
  on the box. For definiteness, an interval :math:`LDL^T` with positive pivot enclosures.
  The certificate is the bisection tree (preorder string, deterministic split rule).
* ``lmi`` (:func:`lyapunov_lmi`) -- existence of :math:`P \\succ 0` with
  :math:`A^T P + P A \\prec 0`: solved by cvxpy (Clarabel), then re-verified *exactly*
  (rational :math:`LDL^T` of :math:`P` and :math:`-(A^T P + P A)`).

:func:`verify_certificate` re-checks a certificate from its data alone (independent of the
search that produced it). :func:`hp_eval` evaluates a Function's graph in 200-bit ball
arithmetic at a point: a ``fails`` verdict is said only when that rigorous enclosure
violates the claim by more than its tolerance.
"""
from __future__ import annotations

import time
from fractions import Fraction

import casadi as ca
import flint
import numpy as np

from .walk import ArbBackend, PolyBackend, Unsupported, arb_of, walk

__all__ = [
    "hp_eval",
    "poly_zero",
    "ldl_exact",
    "interval_prove",
    "interval_matrix_pd",
    "lyapunov_lmi",
    "sos_nonneg",
    "check_sos",
    "hurwitz_refute",
    "verify_certificate",
    "psd_exact",
    "HP_BITS",
]

#: Precision of the high-precision confirmations (bits; 200 bits ~ 60 digits).
HP_BITS = 200
#: Precision of the interval branch-and-bound (bits).
BB_BITS = 96


def _fun(domain, exprs, name="cert"):
    return ca.Function(name, [domain.x], [ca.densify(ca.vec(ca.SX(e))) for e in exprs], ["x"], [f"o{i}" for i in range(len(exprs))])


# ----------------------------------------------------------------------
def hp_eval(f, x, prec=HP_BITS):
    """Rigorous ``arb`` enclosures of the outputs of ``f`` at the double point ``x``.

    .. math:: f(x) \\in [m \\pm r], \\quad r \\approx 2^{-200} |m|
    """
    old = flint.ctx.prec
    try:
        be = ArbBackend(prec)
        xs = [flint.arb(float(v)) for v in np.asarray(x, float).ravel()]
        return walk(f, [xs], be)
    finally:
        flint.ctx.prec = old


def arb_str(a, digits=20):
    return a.str(digits, radius=True)


# ----------------------------------------------------------------------
def _count_nonpoly(f):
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
        be = PolyBackend(domain.nx, _count_nonpoly(f) + 1)
        (vals,) = walk(f, [be.inputs()], be, deadline=t0 + RUNAWAY_FACTOR * budget)
        for N, D in vals:
            if not be._reduce(N).is_zero():
                return None, "polynomial reduction leaves a non-zero numerator"
    except Unsupported as exc:
        return None, f"polynomial reduction gave up ({exc})"
    names = _flat_names(domain)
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


def _flat_names(domain):
    out = []
    for v in domain.vars:
        out += [v.name] if v.size == 1 else [f"{v.name}[{i}]" for i in range(v.size)]
    return out


# ----------------------------------------------------------------------
def _frac(v):
    return v if isinstance(v, Fraction) else Fraction(float(v))


def ldl_exact(P, sense="pd"):
    """Exact symmetric :math:`LDL^T` (with symmetric pivoting) of a constant matrix.

    Parameters
    ----------
    P : array (n, n) or list of lists of Fraction
        Doubles (read as the exact rationals they are), or exact rationals (a matrix
        evaluated exactly at a rational point, :mod:`.strict`); must be symmetric.
    sense : {"pd", "psd", "nd", "nsd"}

    Returns
    -------
    (bool, dict)
        Whether the sense holds exactly, and ``{"pivots": [...], "order": [...]}`` (pivots as
        ``"p/q"`` strings) or, when it fails, the exact witness vector ``u`` with
        :math:`u^T s P u` (``s = -1`` for the negative senses).
    """
    A = P if isinstance(P, list) else np.asarray(P, dtype=float)
    n = len(A)
    s = 1 if sense in ("pd", "psd") else -1
    strict = sense in ("pd", "nd")
    M = [[s * _frac(A[i][j]) for j in range(n)] for i in range(n)]
    orig = [row[:] for row in M]
    for i in range(n):
        for j in range(n):
            if M[i][j] != M[j][i]:
                raise ValueError("ldl_exact: matrix is not symmetric")
    perm = list(range(n))
    pivots = []
    L = [[Fraction(0)] * n for _ in range(n)]
    k = 0
    active = list(range(n))
    while active:
        # choose the largest diagonal among the active indices (symmetric pivoting)
        j = max(active, key=lambda a: M[a][a])
        d = M[j][j]
        if d <= 0:
            if d < 0 or strict or any(M[j][b] != 0 for b in active):
                u = _witness(orig, M, j, active, L, perm[:k], strict)
                return False, {"witness_u": [str(x) for x in u], "uPu": str(_qf(orig, u) * s), "pivots": [str(p) for p in pivots]}
            # psd: zero pivot with a zero row, drop it
            active.remove(j)
            pivots.append(d)
            perm[k] = j
            k += 1
            continue
        pivots.append(d)
        perm[k] = j
        k += 1
        active.remove(j)
        for a in active:
            L[a][j] = M[a][j] / d
        for a in active:
            for b in active:
                M[a][b] -= L[a][j] * M[j][b]
    return True, {"pivots": [str(p) for p in pivots], "order": perm}


def _qf(A, u):
    n = len(u)
    return sum(u[i] * A[i][j] * u[j] for i in range(n) for j in range(n))


def _witness(orig, M, j, active, L, done, strict):
    """A rational vector u with u^T A u <= 0 from the failed elimination (exact)."""
    n = len(orig)
    # solve for u with unit weight on j and the eliminated coordinates back-substituted
    best = None
    cands = [j] + [b for b in active if b != j]
    for jj in cands:
        for extra in [None] + [b for b in active if b != jj]:
            e = [Fraction(0)] * n
            e[jj] = Fraction(1)
            if extra is not None:
                # direction mixing two active coordinates: pick t minimising the 2x2 form
                b, c = M[jj][extra], M[extra][extra]
                if c > 0:
                    e[extra] = -b / c
                else:
                    e[extra] = Fraction(1) if b <= 0 else Fraction(-1)
            # back-substitute eliminated variables in reverse order: u_p = -sum L[i][p] u_i
            u = e[:]
            for p in reversed(done):
                u[p] = -sum(L[i][p] * u[i] for i in range(n) if i != p and L[i][p] != 0)
            q = _qf(orig, u)
            if best is None or q < best[0]:
                best = (q, u)
            if q < 0 or (strict and q == 0 and any(x != 0 for x in u)):
                return u
    return best[1]


# ----------------------------------------------------------------------
def _split_dim(lo, hi, W):
    w = np.where(W > 0, (hi - lo) / np.where(W > 0, W, 1), -1.0)
    return int(np.argmax(w))


def _box(lo, hi):
    return [arb_of((a, b)) for a, b in zip(lo, hi)]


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
        box = _box(lo, hi)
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
        box = _box(lo, hi)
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
    if min(mids[i][i] for i in range(n)) - rr > 0 and _ldl_frac(Mf)[0]:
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


# ----------------------------------------------------------------------
def lyapunov_lmi(A, decay=0.0):
    """Find :math:`P \\succ 0` with :math:`A^T P + P A + 2\\,\\mathrm{decay}\\,P \\prec 0` (cvxpy + Clarabel).

    Returns ``(True, certificate)`` with ``P`` verified exactly (rational ``LDL^T``), or
    ``(None, reason)``.
    """
    import cvxpy as cp

    A = np.asarray(A, float)
    n = A.shape[0]
    # scale A for conditioning; P for the scaled problem is a P for A (same sign pattern)
    sc = max(1.0, float(np.max(np.abs(A))))
    As = A / sc
    P = cp.Variable((n, n), symmetric=True)
    cons = [P >> np.eye(n), As.T @ P + P @ As + 2 * decay / sc * P << -np.eye(n) * 1e-3]
    prob = cp.Problem(cp.Minimize(cp.trace(P)), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except Exception as exc:  # pragma: no cover - solver failure
        return None, f"SDP solver failed ({type(exc).__name__})"
    if P.value is None or prob.status not in ("optimal", "optimal_inaccurate"):
        return None, f"SDP status {prob.status}"
    Pv = 0.5 * (P.value + P.value.T)
    Pv = Pv / np.max(np.abs(Pv))
    Pv = 0.5 * (Pv + Pv.T)
    ok, why = check_lyapunov_certificate(A, Pv, decay)
    if not ok:
        return None, f"the SDP's P does not verify exactly ({why})"
    return True, {"method": "lmi", "data": {"P": Pv.tolist(), "A": A.tolist(), "decay": decay, "verified": "exact rational LDL^T of P and -(A^T P + P A + 2 decay P)"}}


def check_lyapunov_certificate(A, P, decay=0.0):
    """Exact check: :math:`P \\succ 0` and :math:`-(A^T P + P A + 2\\,\\mathrm{decay}\\,P) \\succ 0` in rationals."""
    A = np.asarray(A, float)
    P = np.asarray(P, float)
    n = A.shape[0]
    Af = [[_frac(A[i, j]) for j in range(n)] for i in range(n)]
    Pf = [[_frac(P[i, j]) for j in range(n)] for i in range(n)]
    for i in range(n):
        for j in range(i):
            Pf[i][j] = Pf[j][i]
    dec = _frac(decay)
    Q = [[-(sum(Af[k][i] * Pf[k][j] for k in range(n)) + sum(Pf[i][k] * Af[k][j] for k in range(n)) + 2 * dec * Pf[i][j]) for j in range(n)] for i in range(n)]
    ok1, _ = _ldl_frac(Pf)
    ok2, _ = _ldl_frac(Q)
    if not ok1:
        return False, "P not positive definite"
    if not ok2:
        return False, "A^T P + P A not negative definite"
    return True, ""


def _ldl_frac(M):
    """Plain LDL^T on a Fraction matrix: (all pivots > 0, pivots)."""
    n = len(M)
    A = [row[:] for row in M]
    piv = []
    for k in range(n):
        d = A[k][k]
        piv.append(d)
        if d <= 0:
            return False, piv
        for i in range(k + 1, n):
            l = A[i][k] / d
            for j in range(k + 1, n):
                A[i][j] -= l * A[k][j]
    return True, piv


def hurwitz_refute(A, decay=0.0):
    """A rigorous eigenvalue enclosure of ``A`` with real part >= -decay, or None (python-flint ``acb_mat``)."""
    A = np.asarray(A, float)
    n = A.shape[0]
    M = flint.acb_mat([[flint.acb(float(A[i, j])) for j in range(n)] for i in range(n)])
    try:
        ev = M.eig(multiple=True)
    except Exception:  # pragma: no cover - enclosure failed
        return None
    for lam in ev:
        if lam.real.lower() >= -decay:
            return {"eigenvalue": lam.str(15, radius=True), "real_part_lower_bound": float(lam.real.lower())}
    return None


# ----------------------------------------------------------------------
def verify_certificate(claim, cert):
    """Re-check ``cert`` for ``claim`` from the certificate's data; True iff it verifies.

    * ``ldl-exact``: the claim's constant matrix is re-factorised with an independent plain
      rational :math:`LDL^T` on the stored pivot order.
    * ``interval``: the stored bisection tree is replayed leaf by leaf (fresh enclosures).
    * ``lmi``: the stored ``P`` is re-checked exactly against the claim's ``A``.
    * ``polynomial-reduction``: the reduction is re-run (it is deterministic).
    * ``identity-test``: the points are regenerated from the seed and compared with the
      recorded ones, the degree bounds recomputed, every evaluation mod p replayed
      (:func:`.identity_test.verify_identity_test`).
    * ``exact-comparison``: the constants are re-compared as rationals.
    """
    if cert is None:
        return False
    if cert.get("method") == "composition":
        from .quadratic import verify_composition
        from .reduction import Reduction, verify_reduction

        if isinstance(getattr(claim, "via", None), Reduction):
            return verify_reduction(claim, cert)
        return verify_composition(claim, cert)
    claim = claim.certificate_claim()
    m, data = cert["method"], cert["data"]
    if m == "structural-zero":
        r = ca.SX(claim.residual_expr())
        return bool(r.nnz() == 0 or r.is_zero() or ca.SX(ca.simplify(r)).is_zero())
    if m == "sympy":
        from .engine import symbolic_zero

        return bool(symbolic_zero(claim.residual_expr(), claim.domain)[0])
    if m == "polynomial-reduction":
        ok, _ = poly_zero(claim.residual_expr(), claim.domain, budget=60.0)
        return bool(ok)
    if m == "routh-hurwitz":
        return bool(claim.verify(data))
    if m == "identity-test":
        from .identity_test import verify_identity_test

        return bool(verify_identity_test(claim.residual_expr(), claim.domain, cert))
    if m == "ldl-exact":
        P = np.asarray(claim.constant_matrix(), float)
        s = 1 if claim.sense in ("pd", "psd") else -1
        order = data["order"]
        n = P.shape[0]
        M = [[s * _frac(P[i, j]) for j in order] for i in order]
        if claim.sense in ("pd", "nd"):
            ok, piv = _ldl_frac(M)
            return ok and len(order) == n
        # psd: eigenvalues of the exact matrix via sympy (independent route)
        import sympy as sp

        Ms = sp.Matrix([[sp.Rational(x.numerator, x.denominator) for x in row] for row in M])
        return all(sp.nsimplify(e) >= 0 for e in Ms.eigenvals())
    if m == "lmi":
        A = np.asarray(data["A"], float)
        if hasattr(claim, "A") and not np.array_equal(np.asarray(claim.A, float), A):
            return False
        return check_lyapunov_certificate(A, np.asarray(data["P"], float), data.get("decay", 0.0))[0]
    if m == "interval":
        import base64
        import zlib

        tree = zlib.decompress(base64.b64decode(data["tree_zlib_b64"])).decode()
        leaf = claim.interval_leaf_test(strict=data.get("strict", False))
        return replay_tree(claim.domain, tree, leaf, data.get("frozen", ()))
    if m == "sos":
        return check_sos(claim.rhs - claim.lhs, claim.domain, data)
    if m == "exact-comparison":
        return claim.recheck_exact()
    if m == "items":
        return all(verify_certificate(claim.item_claim(i), c) for i, c in enumerate(data["certificates"]))
    if m == "homogeneity+interval":
        return claim.recheck_homogeneous(cert)
    raise ValueError(f"unknown certificate method {m!r}")


# ----------------------------------------------------------------------
def _psd_frac(M):
    """Exact PSD test of a symmetric Fraction matrix (symmetric pivoting; zero pivots need zero rows)."""
    n = len(M)
    A = [row[:] for row in M]
    active = list(range(n))
    while active:
        j = max(active, key=lambda a: A[a][a])
        d = A[j][j]
        if d < 0:
            return False
        active.remove(j)
        if d == 0:
            if any(A[j][b] != 0 for b in active):
                return False
            continue
        for a in active:
            l = A[a][j] / d
            if l:
                for b in active:
                    A[a][b] -= l * A[j][b]
    return True


def psd_exact(M):
    """Exact PSD test of a symmetric matrix of Fractions (symmetric pivoting; zero pivots need zero rows)."""
    return _psd_frac(M)


def _denominator_ball(D, off, domain):
    """Ball enclosure of the denominator polynomial ``D`` over the domain's box, in arb at
    :data:`BB_BITS` bits (the sign the SOS certificate and its verification rest on)."""
    old = flint.ctx.prec
    flint.ctx.prec = BB_BITS
    try:
        return _mpoly_arb(D, off, _box(domain.lo, domain.hi))
    finally:
        flint.ctx.prec = old


def _mpoly_arb(P, off, box):
    """Enclosure of the fmpq_mpoly ``P`` (variables ``x`` from index ``off``) on an arb box."""
    tot = flint.arb(0)
    for mon, c in zip(P.monoms(), P.coeffs()):
        t = flint.arb(c.p) / c.q
        for k, e in enumerate(mon[off:]):
            if e:
                t = t * box[k] ** e
        tot += t
    return tot


def _poly_of(expr, domain):
    f = ca.Function("p", [domain.x], [ca.densify(ca.vec(ca.SX(expr)))], ["x"], ["p"])
    be = PolyBackend(domain.nx, _count_nonpoly(f) + 1)
    (vals,) = walk(f, [be.inputs()], be)
    return be, vals[0]


def sos_nonneg(expr, domain, max_basis=40):
    """Prove :math:`g \\ge 0` on the domain box by a sum-of-squares certificate.

    ``g = N / D`` exactly (polynomial walk, no trig or atoms); the sign :math:`\\sigma` of
    ``D`` on the box is fixed by an ``arb`` enclosure; then

    .. math:: \\sigma N = z^T G z, \\qquad G \\succeq 0 \\ (\\text{exact, rational}),

    with ``G`` from an SDP (cvxpy + Clarabel), rounded to rationals and projected exactly
    onto the coefficient-matching affine space (Peyrl-Parrilo), then checked PSD by an
    exact :math:`LDL^T`. Returns ``(True, certificate)`` or ``(None, reason)``.
    """
    import itertools

    f = ca.Function("p", [domain.x], [ca.densify(ca.vec(ca.SX(expr)))], ["x"], ["p"])
    if _count_nonpoly(f):
        return None, "SOS: expression has trig or non-polynomial operations"
    try:
        be, (N, D) = _poly_of(expr, domain)
    except Unsupported as exc:
        return None, f"SOS: not a rational function ({exc})"
    if be.atoms or be.used_trig:
        return None, "SOS: expression has trig or non-polynomial atoms"
    off = be.natoms + 2 * be.nin
    Dv = _denominator_ball(D, off, domain)
    if Dv.lower() > 0:
        sign = 1
    elif Dv.upper() < 0:
        sign = -1
    else:
        return None, "SOS: the denominator's sign is not fixed on the box"
    p = N * sign
    if p.is_zero():
        return None, "SOS: g = 0 (symbolic route)"
    terms = {tuple(m[off:]): Fraction(int(c.p), int(c.q)) for m, c in zip(p.monoms(), p.coeffs())}
    nv = domain.nx
    used = [k for k in range(nv) if any(m[k] for m in terms)]
    maxd = {k: max(m[k] for m in terms) for k in used}
    tdeg = [sum(m) for m in terms]
    hi_t, lo_t = max(tdeg) // 2, (min(tdeg) + 1) // 2
    if any(t % 2 for t in (max(tdeg), min(tdeg))):
        return None, "SOS: odd extreme degree"
    basis = []
    for exps in itertools.product(*[range(maxd[k] // 2 + 1) for k in used]):
        t = sum(exps)
        if lo_t <= t <= hi_t:
            basis.append(exps)
        if len(basis) > max_basis:
            return None, f"SOS: monomial basis larger than {max_basis}"
    # pairs per monomial
    pairs = {}
    for i, a in enumerate(basis):
        for j, b in enumerate(basis):
            m = tuple(x + y for x, y in zip(a, b))
            pairs.setdefault(m, []).append((i, j))
    tmap = {}
    for m, c in terms.items():
        key = tuple(m[k] for k in used)
        if any(m[k] for k in range(nv) if k not in used):
            return None, "SOS: inconsistent variables"
        tmap[key] = c
    if any(m not in pairs for m in tmap):
        return None, "SOS: a monomial of g lies outside the basis' products"
    import cvxpy as cp

    n = len(basis)
    G = cp.Variable((n, n), symmetric=True)
    cons = [G >> 0]
    for m, pr in pairs.items():
        cons.append(sum(G[i, j] for i, j in pr) == float(tmap.get(m, 0)))
    prob = cp.Problem(cp.Minimize(cp.trace(G)), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except Exception as exc:  # pragma: no cover
        return None, f"SOS: SDP solver failed ({type(exc).__name__})"
    if G.value is None or prob.status not in ("optimal", "optimal_inaccurate"):
        return None, f"SOS: SDP status {prob.status}"
    Gv = 0.5 * (G.value + G.value.T)
    for den in [1, 2, 4, 8, 16, 64, 256, 1024, 2**14, 2**20, 2**30]:
        Gr = [[Fraction(round(Gv[i, j] * den), den) for j in range(n)] for i in range(n)]
        for i in range(n):
            for j in range(i):
                Gr[i][j] = Gr[j][i]
        for m, pr in pairs.items():
            err = tmap.get(m, Fraction(0)) - sum(Gr[i][j] for i, j in pr)
            if err:
                corr = err / len(pr)
                for i, j in pr:
                    Gr[i][j] += corr
        if _psd_frac(Gr):
            names = _flat_names(domain)
            mons = ["*".join(f"{names[k]}^{e}" if e > 1 else names[k] for k, e in zip(used, b) if e) or "1" for b in basis]
            return True, {
                "method": "sos",
                "data": {
                    "basis": mons,
                    "basis_exponents": [list(b) for b in basis],
                    "variables": [names[k] for k in used],
                    "variable_indices": used,
                    "gram": [[str(x) for x in row] for row in Gr],
                    "denominator_sign": sign,
                    "statement": "sign(D) * N = z^T G z exactly with G rational PSD (exact LDL^T); g = N/D with D of fixed sign on the box",
                },
            }
    return None, "SOS: rounding of the Gram matrix did not give an exact PSD certificate"


def check_sos(expr, domain, data):
    """Independent re-check of an ``sos`` certificate: exact z^T G z == sign(D) N, G PSD, D sign."""
    be, (N, D) = _poly_of(expr, domain)
    off = be.natoms + 2 * be.nin
    Gr = [[Fraction(x) for x in row] for row in data["gram"]]
    if not _psd_frac(Gr):
        return False
    used = data["variable_indices"]
    X = be.X
    z = []
    for b in data["basis_exponents"]:
        t = be.one
        for k, e in zip(used, b):
            t = t * X[k] ** e
        z.append(t)
    q = be.zero
    for i in range(len(z)):
        for j in range(len(z)):
            if Gr[i][j]:
                q = q + z[i] * z[j] * flint.fmpq(Gr[i][j].numerator, Gr[i][j].denominator)
    sign = data["denominator_sign"]
    if q != N * sign:
        return False
    Dv = _denominator_ball(D, off, domain)
    return bool(Dv.lower() > 0) if sign > 0 else bool(Dv.upper() < 0)
