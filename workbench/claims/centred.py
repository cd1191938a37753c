r"""Interval branch-and-bound with the centred (mean-value) form, for the reduced claims over a region.

A reduced claim :math:`h(y) = g(y, \hat\beta) + \sqrt{\chi^2 c^T \Sigma c}` is often a small difference of
large terms (a nominal model minus the identified one): the natural interval enclosure does not cancel
them, and its overestimate shrinks only linearly with the box. The mean-value form

.. math:: h(X) \subseteq h(m) + \nabla h(X)\,(X - m), \qquad m = \operatorname{mid} X,

overestimates quadratically. The reduced claim is :math:`A + \sqrt{r^2 Q} < 0`; ``A`` and ``Q`` are
enclosed apart, each by the smaller upper bound of the two forms (both rigorous, in ball arithmetic),
and ``sqrt`` is applied to the bound of ``Q`` (it is increasing). The form is used only for graphs of
smooth operations (:data:`SMOOTH`; a derivative enclosure that is not finite leaves the natural one).
A box is bisected in the dimension where the derivative enclosures say ``h`` varies most. Certificate
``interval-centred``: the bisection tree with each split's dimension, replayed leaf by leaf with the
same test (:func:`verify_centred`, from ``A``, ``Q`` and ``r2`` rebuilt by the replay of the region's
certificate).
"""
from __future__ import annotations

import base64
import zlib

import casadi as ca

from .balls import BB_BITS
from .interval import RUNAWAY_FACTOR, split_mask
from .walk import BINARY_OPS, UNARY_OPS, ArbBackend, Unsupported

__all__ = ["SMOOTH", "smooth", "Program", "centred_leaf", "centred_prove", "verify_centred", "MAX_BOXES"]

#: Box cap of the centred branch-and-bound (its boxes are otherwise counted as :func:`.interval.box_budget` does,
#: from the claim's budget; a leaf here costs about a millisecond, so the cap is above the natural search's).
MAX_BOXES = 200000

#: Operations whose graphs the mean-value form is used on (differentiable where their enclosures are finite).
SMOOTH = {getattr(ca, f"OP_{n}") for n in (
    "ADD", "SUB", "MUL", "DIV", "NEG", "SQ", "SQRT", "TWICE", "INV", "SIN", "COS", "TAN", "EXP", "LOG", "ATAN",
    "TANH", "SINH", "COSH", "CONST", "INPUT", "OUTPUT", "ASSIGN", "CONSTPOW")}


def smooth(f):
    """True iff every instruction of the Function ``f`` is in :data:`SMOOTH`."""
    return all(f.instruction_id(k) in SMOOTH for k in range(f.n_instructions()))


class Program:
    """A dense SX Function of one input decoded once for ``backend``: calling it on a list of backend values
    runs the backend's operation for every instruction (the loop of :func:`.ops.execute`, without decoding
    the instructions again on every call: the leaves of a branch-and-bound evaluate the same graph)."""

    def __init__(self, f, backend):
        code = []
        for k in range(f.n_instructions()):
            op, o, i = f.instruction_id(k), f.instruction_output(k), f.instruction_input(k)
            if op == ca.OP_INPUT:
                code.append((0, o[0], i[1]))
            elif op == ca.OP_OUTPUT:
                code.append((1, o[1], i[0]))
            elif op == ca.OP_CONST:
                code.append((2, o[0], backend.const(f.instruction_constant(k))))
            elif op == ca.OP_ASSIGN:
                code.append((3, o[0], i[0]))
            elif op in UNARY_OPS:
                code.append((4, o[0], getattr(backend, UNARY_OPS[op]), i[0]))
            elif op in BINARY_OPS:
                code.append((5, o[0], getattr(backend, BINARY_OPS[op]), i[0], i[1]))
            else:
                raise Unsupported(f"CasADi operation {op}")
        self.code, self.n_out, self.zero = code, f.nnz_out(0), backend.const(0.0)
        self.size = max([c[1] for c in code if c[0] != 1] + [0]) + 1

    def __call__(self, x):
        w, out = [None] * self.size, [self.zero] * self.n_out
        for c in self.code:
            t = c[0]
            if t == 5:
                w[c[1]] = c[2](w[c[3]], w[c[4]])
            elif t == 4:
                w[c[1]] = c[2](w[c[3]])
            elif t == 2 or t == 0:
                w[c[1]] = c[2] if t == 2 else x[c[2]]
            elif t == 3:
                w[c[1]] = w[c[2]]
            else:
                out[c[1]] = w[c[2]]
        return out


def _enclosure(f, J, box, mids):
    """Upper bound of ``f`` on ``box``: the smaller of the natural and the centred enclosure (None if neither is finite)."""
    nat = f(box)
    up = nat[0].upper() if nat[0].is_finite() else None
    gm = f(mids)
    dj = J(box)
    cen = gm[0]
    for d, b, m in zip(dj, box, mids):
        cen = cen + d * (b - m)
    if cen.is_finite() and (up is None or cen.upper() < up):
        up = cen.upper()
    return up, dj


def centred_leaf(A, Q, r2, domain):
    r"""``leaf(box) -> (decided, upper bound, split weights)`` of :math:`A + \sqrt{r^2 Q} < 0` (``Q >= 0``), or None if
    ``A`` or ``Q`` is not smooth. ``A`` and ``Q`` are enclosed apart (``sqrt`` is increasing: its derivative at 0 is
    not needed). The weights :math:`|\partial A/\partial x_i| w_i` choose the dimension to split."""
    import flint

    x = domain.x
    be = ArbBackend(BB_BITS)
    fs = []
    for e in (A, Q):
        e = ca.densify(ca.SX(e))
        f, J = ca.Function("g", [x], [e]), ca.Function("dg", [x], [ca.densify(ca.jacobian(e, x))])
        if not (smooth(f) and smooth(J)):
            return None
        fs.append((Program(f, be), Program(J, be)))
    R2 = float(r2)

    def leaf(box):
        mids = [flint.arb(b.mid()) for b in box]
        (a, da), (q, dq) = _enclosure(*fs[0], box, mids), _enclosure(*fs[1], box, mids)
        weights = [float((abs(u) * b.rad()).upper()) + float((abs(v) * b.rad()).upper()) if u.is_finite() and v.is_finite()
                   else float(b.rad()) for u, v, b in zip(da, dq, box)]
        if a is None or q is None:
            return False, float("inf"), weights
        up = flint.arb(a) + (flint.arb(R2) * flint.arb(q).max(flint.arb(0))).sqrt()
        return bool(up.upper() < 0), float(up.upper()), weights

    return leaf


def _constraint_test(domain):
    """``excluded(box)``: some constraint's enclosure misses its interval (None without constraints)."""
    cfun, clo, chi = domain.constraint_function()
    if cfun is None:
        return None
    prog = Program(ca.Function("c", [domain.x], [ca.densify(cfun(domain.x))]), ArbBackend(BB_BITS))

    def excluded(box):
        return any(v.is_finite() and (v.upper() < a or v.lower() > b) for v, a, b in zip(prog(box), clo, chi))

    return excluded


def centred_prove(A, Q, r2, domain, budget=3.0, max_boxes=None):
    """``("proven", certificate)``, ``("refuted", point)`` or ``("open", reason)`` for :math:`A + \\sqrt{r^2 Q} < 0`.

    Best-first branch-and-bound (largest upper bound first); a box is bisected in the dimension of largest
    weight (:func:`centred_leaf`), recorded in the tree, so that the replay follows the same boxes."""
    import heapq
    import time

    import flint
    import numpy as np

    from .balls import arb_box
    from .interval import COST_PER_INSTRUCTION

    leaf = centred_leaf(A, Q, r2, domain)
    if leaf is None or domain.nx == 0:
        return "open", "centred form not used (a non-smooth operation, or no variable)"
    h = ca.SX(A) + ca.sqrt(float(r2) * ca.SX(Q))
    f = ca.Function("h", [domain.x], [ca.densify(h)])
    if max_boxes is None:
        max_boxes = int(min(MAX_BOXES, max(200, budget / (COST_PER_INSTRUCTION * max(f.n_instructions(), 10)))))
    excluded = _constraint_test(domain)
    frozen = set(split_mask(h, domain))
    t0, count, leaves, splits, heap, depth = time.monotonic(), 0, {}, {}, [], 0
    old = flint.ctx.prec
    try:
        flint.ctx.prec = BB_BITS

        def assess(path, lo, hi):
            nonlocal count, depth
            count += 1
            depth = max(depth, len(path))
            box = arb_box(lo, hi)
            if excluded is not None and excluded(box):
                leaves[path] = "x"
                return None
            ok, up, wts = leaf(box)
            if ok:
                leaves[path] = "0"
                return None
            mid = lo + 0.5 * (hi - lo)
            v = float(f(ca.DM(mid)))
            if np.isfinite(v) and v > 0 and (excluded is None or not excluded(arb_box(mid, mid))):
                return {"point": mid.tolist(), "value": v}
            wts = [0.0 if (j in frozen or hi[j] <= lo[j]) else w for j, w in enumerate(wts)]
            heapq.heappush(heap, (-up if np.isfinite(up) else -1e300, count, path, lo, hi, wts))
            return None

        ce = assess("", domain.lo.astype(float), domain.hi.astype(float))
        while ce is None and heap:
            if count > max_boxes or time.monotonic() - t0 > RUNAWAY_FACTOR * budget:
                return "open", f"centred branch-and-bound: budget exhausted ({count} boxes)"
            _, _, path, lo, hi, wts = heapq.heappop(heap)
            j = int(np.argmax(wts))
            if wts[j] <= 0 or (hi[j] - lo[j]) <= 1e-7 * (domain.hi[j] - domain.lo[j]):
                return "open", "centred branch-and-bound: a box undecided at the minimum width"
            splits[path] = j
            m = lo[j] + 0.5 * (hi[j] - lo[j])
            hi1, lo2 = hi.copy(), lo.copy()
            hi1[j], lo2[j] = m, m
            ce = assess(path + "0", lo, hi1) or assess(path + "1", lo2, hi)
    finally:
        flint.ctx.prec = old
    if ce is not None:
        return "refuted", ce
    import sys

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10000))
    out = []

    def enc(path):  # iterative preorder would do; the depth is bounded by the minimum width
        if path in splits:
            out.append(_token(splits[path]))
            enc(path + "0")
            enc(path + "1")
        else:
            out.append(leaves[path])

    enc("")
    tree = "".join(out)
    data = {"boxes": count, "leaves": sum(1 for v in leaves.values() if v == "0"),
            "excluded": sum(1 for v in leaves.values() if v == "x"), "max_depth": depth, "strict": True,
            "precision_bits": BB_BITS, "enclosure": "A and Q each by min(natural, centred mean-value form); "
            "h <= A + sqrt(r2 max(Q, 0))",
            "recipe": "preorder tree: 0 = leaf proven, x = leaf outside the constraints, otherwise a split at the "
                      "midpoint of dimension ord(token) - 65",
            "tree_zlib_b64": base64.b64encode(zlib.compress(tree.encode(), 9)).decode(),
            "seconds": round(time.monotonic() - t0, 3)}
    return "proven", {"method": "interval-centred", "data": data}


def _token(j):
    return chr(65 + int(j))


def verify_centred(A, Q, r2, domain, cert):
    """Replay of an ``interval-centred`` certificate of :math:`A + \\sqrt{r^2 Q} < 0` on ``domain``: the
    recorded splits are followed and every leaf re-tested (proven, or outside the constraints)."""
    import flint

    from .balls import arb_box

    leaf = centred_leaf(A, Q, r2, domain)
    if leaf is None or (cert or {}).get("method") != "interval-centred":
        return False
    excluded = _constraint_test(domain)
    tree = zlib.decompress(base64.b64decode(cert["data"]["tree_zlib_b64"])).decode()
    n, pos = domain.nx, 0
    stack = [(domain.lo.astype(float), domain.hi.astype(float))]
    old = flint.ctx.prec
    try:
        flint.ctx.prec = BB_BITS
        while stack:
            if pos >= len(tree):
                return False
            lo, hi = stack.pop()
            t = tree[pos]
            pos += 1
            if t == "0":
                if not leaf(arb_box(lo, hi))[0]:
                    return False
            elif t == "x":
                if excluded is None or not excluded(arb_box(lo, hi)):
                    return False
            else:
                j = ord(t) - 65
                if not 0 <= j < n:
                    return False
                m = lo[j] + 0.5 * (hi[j] - lo[j])
                hi1, lo2 = hi.copy(), lo.copy()
                hi1[j], lo2[j] = m, m
                stack.append((lo2, hi))
                stack.append((lo, hi1))
        return pos == len(tree)
    finally:
        flint.ctx.prec = old
