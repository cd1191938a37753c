r"""Definiteness on a box by exact leading principal minors, block by block (method ``minors``).

A symmetric matrix :math:`P(x)` is positive definite iff, after a permutation that makes it
block diagonal (the connected components of its structural non-zeros), every block's leading
principal minors are positive (Sylvester; ``nd``: those of :math:`-P`). Each minor is computed
exactly by SymPy (:func:`workbench.model.closed_form.to_sympy` of the symmetric part),
factored, and every factor is shown sign-definite on the closed box by ball arithmetic
(``arb``) with bisection over that factor's own variables; the product of the factors' signs
(even powers: non-zero) must be positive. The interval enclosure of a factored minor avoids
the dependency blow-up of the matrix entries: ``k_i^2 (2 l_i - 1)`` is decided on one box.

The certificate records the blocks, every minor's factors (SymPy ``srepr``), their signs and
bisection trees (``"L"`` a leaf decided, ``"(" left right ")"`` a split of the widest variable
at its midpoint); :func:`verify_minors` recomputes the minors from the claim, compares the
factors and replays every tree leaf by leaf. The semidefinite senses (``psd``, ``nsd``) use
every principal minor of a block (each identically 0, or positive on the box).
"""
from __future__ import annotations

import casadi as ca

from .arb_backend import arb_of, flint

__all__ = ["prove_minors", "verify_minors", "MAX_BOXES"]

#: Bisection budget per factor.
MAX_BOXES = 4000
#: Largest block (minors of bigger blocks are not expanded).
MAX_BLOCK = 4


def _blocks(M):
    """Index lists of the connected components of the non-zero entries of the SymPy matrix ``M``."""
    n = M.shape[0]
    parent = list(range(n))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for r in range(n):
        for c in range(n):
            if M[r, c] != 0:
                parent[find(r)] = find(c)
    groups = {}
    for i in range(n):
        groups.setdefault(find(i), []).append(i)
    return sorted(groups.values())


def _subsets(m, strict):
    """The leading index sets (strict senses) or every non-empty subset (semidefinite)."""
    if strict:
        return [list(range(k)) for k in range(1, m + 1)]
    from itertools import combinations

    return [list(c) for k in range(1, m + 1) for c in combinations(range(m), k)]


def _factors(e):
    """``(coefficient, [(factor, power)])`` of a rational function (the denominator's powers negative)."""
    import sympy as sp

    num, den = sp.fraction(sp.cancel(sp.together(e)))
    cn, fn = sp.factor_list(num)
    cd, fd = sp.factor_list(den)
    return cn / cd, list(fn) + [(f, -int(k)) for f, k in fd]


def _minors(claim):
    """``(blocks, [[(subset, factor list) of each minor] per block], symbols)`` of ``s P``."""
    import sympy as sp

    from ..model.closed_form import to_sympy

    d, s = claim.domain, (1 if claim.sense in ("pd", "psd") else -1)
    strict = claim.sense in ("pd", "nd")
    P = 0.5 * (claim.P + claim.P.T)
    M = to_sympy(ca.Function("P", [d.x], [ca.densify(P)], ["x"], ["P"]))
    M = M.applyfunc(lambda e: sp.cancel(sp.together(e)))
    blocks = _blocks(M)
    if max(len(b) for b in blocks) > MAX_BLOCK:
        raise ValueError(f"a block of size {max(len(b) for b in blocks)} > {MAX_BLOCK}")
    syms = [sp.Symbol(f"x{i + 1}", real=True) if d.nx > 1 else sp.Symbol("x", real=True) for i in range(d.nx)]
    out = []
    for b in blocks:
        Mb = s * M.extract(b, b)
        out.append([(sub, _factors(Mb.extract(sub, sub).det(method="berkowitz"))) for sub in _subsets(len(b), strict)])
    return blocks, out, syms


def _arb_eval(e, env):
    import sympy as sp

    if e.is_Symbol:
        return env[e]
    if e.is_Rational:
        return flint.arb(int(e.p)) / int(e.q)
    if e.is_Add:
        out = flint.arb(0)
        for a in e.args:
            out = out + _arb_eval(a, env)
        return out
    if e.is_Mul:
        out = flint.arb(1)
        for a in e.args:
            out = out * _arb_eval(a, env)
        return out
    if isinstance(e, sp.exp):
        return _arb_eval(e.args[0], env).exp()
    if e.is_Pow and e.exp.is_Integer:
        base, n = _arb_eval(e.base, env), int(e.exp)
        return base**n if n >= 0 else 1 / base**(-n)
    raise ValueError(f"{sp.srepr(e)[:60]} has no ball evaluation")


def _sign_on(e, box, sign):
    """``sign * e > 0`` on the box? ball arithmetic on the factor."""
    try:
        v = _arb_eval(e, {k: arb_of(iv) for k, iv in box.items()}) * sign
    except (ValueError, ZeroDivisionError):
        return False
    return bool(v > 0)


def _bisect(e, box, sign, budget):
    """The bisection tree proving ``sign * e > 0`` on ``box`` (a dict symbol -> (lo, hi)), or None."""
    count = [0]

    def rec(bx):
        count[0] += 1
        if count[0] > budget:
            return None
        if _sign_on(e, bx, sign):
            return "L"
        k = max(bx, key=lambda s: bx[s][1] - bx[s][0]) if bx else None
        if k is None or bx[k][1] - bx[k][0] <= 1e-12 * (1 + abs(bx[k][0])):
            return None
        lo, hi = bx[k]
        mid = 0.5 * (lo + hi)
        left = rec({**bx, k: (lo, mid)})
        if left is None:
            return None
        right = rec({**bx, k: (mid, hi)})
        return None if right is None else "(" + left + right + ")"

    return rec(box)


def _replay(e, box, sign, tree):
    pos = [0]

    def rec(bx):
        if pos[0] >= len(tree):
            return False
        c = tree[pos[0]]
        pos[0] += 1
        if c == "L":
            return _sign_on(e, bx, sign)
        if c != "(" or not bx:
            return False
        k = max(bx, key=lambda s: bx[s][1] - bx[s][0])
        lo, hi = bx[k]
        mid = 0.5 * (lo + hi)
        ok = rec({**bx, k: (lo, mid)}) and rec({**bx, k: (mid, hi)})
        if not ok or pos[0] >= len(tree) or tree[pos[0]] != ")":
            return False
        pos[0] += 1
        return True

    return rec(box) and pos[0] == len(tree)


def _factor_box(f, syms, domain):
    return {s: (float(domain.lo[i]), float(domain.hi[i])) for i, s in enumerate(syms) if s in f.free_symbols}


def prove_minors(claim, budget=MAX_BOXES):
    """``(True, certificate)`` or ``(None, reason)``: definiteness by exact minors on the box."""
    import sympy as sp

    strict = claim.sense in ("pd", "nd")
    try:
        blocks, minors, syms = _minors(claim)
    except Exception as exc:  # noqa: BLE001 - an operation SymPy has no counterpart for, a large block
        return None, f"minors not applicable ({type(exc).__name__}: {str(exc)[:80]})"
    out = []
    for b, ms in zip(blocks, minors):
        rows = []
        for k, (sub, (coeff, factors)) in enumerate(ms):
            sign, facs = (1 if coeff > 0 else -1), []
            if coeff == 0 and strict:
                return None, f"minors: the leading minor {k + 1} of block {b} is identically 0"
            if coeff == 0:  # a semidefinite block: a principal minor identically 0 is fine
                rows.append({"subset": sub, "coefficient": "0", "factors": []})
                continue
            for f, e in factors:
                box = _factor_box(f, syms, claim.domain)
                mid = {s: flint.arb(0.5 * (lo + hi)) for s, (lo, hi) in box.items()}
                try:
                    fs = 1 if _arb_eval(f, mid).mid() > 0 else -1
                except (ValueError, ZeroDivisionError):
                    return None, f"minors: factor {sp.sstr(f)[:60]} not evaluated"
                tree = _bisect(f, box, fs, budget)
                if tree is None:
                    return None, f"minors: factor {sp.sstr(f)[:60]} of block {b} not shown sign-definite on the box"
                sign *= fs ** abs(int(e))
                facs.append({"factor": sp.srepr(f), "power": int(e), "sign": fs, "tree": tree})
            if sign <= 0:
                return None, f"minors: the minor {sub} of block {b} is negative on the box"
            rows.append({"subset": sub, "coefficient": str(coeff), "factors": facs})
        out.append({"indices": b, "minors": rows})
    data = {"blocks": out, "statement": "each block's leading principal minors of the sense-signed symmetric part, exact (SymPy), "
                                         "factored; every factor sign-definite on the closed box in ball arithmetic (bisection trees)"}
    return True, {"method": "minors", "data": data}


def verify_minors(claim, cert):
    """Recompute the minors from the claim, compare the recorded factors, replay every tree."""
    import sympy as sp

    try:
        blocks, minors, syms = _minors(claim)
    except Exception:  # noqa: BLE001
        return False
    rec = cert.get("data", {}).get("blocks", [])
    if [r.get("indices") for r in rec] != blocks:
        return False
    for r, ms in zip(rec, minors):
        if len(r["minors"]) != len(ms):
            return False
        for row, (sub, (coeff, factors)) in zip(r["minors"], ms):
            if row.get("subset") != sub or row["coefficient"] != str(coeff) or len(row["factors"]) != len(factors):
                return False
            if coeff == 0:
                if claim.sense in ("pd", "nd"):
                    return False
                continue
            sign = 1 if coeff > 0 else -1
            for fr, (f, e) in zip(row["factors"], factors):
                if fr["factor"] != sp.srepr(f) or int(fr["power"]) != int(e) or fr["sign"] not in (1, -1):
                    return False
                if not _replay(f, _factor_box(f, syms, claim.domain), fr["sign"], fr["tree"]):
                    return False
                sign *= fr["sign"] ** abs(int(e))
            if sign <= 0:
                return False
    return True
