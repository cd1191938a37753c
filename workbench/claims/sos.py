r"""Nonnegativity by a sum-of-squares certificate: :func:`sos_nonneg`, :func:`check_sos`."""
from __future__ import annotations

from fractions import Fraction

import casadi as ca

from .arb_backend import flint  # python-flint, imported on first use
from .balls import BB_BITS, arb_box
from .exact import psd_exact
from .polyzero import count_nonpoly, flat_names
from .walk import PolyBackend, Unsupported, walk

__all__ = ["sos_nonneg", "check_sos"]


def _denominator_ball(D, off, domain):
    """Ball enclosure of the denominator polynomial ``D`` over the domain's box, in arb at
    :data:`BB_BITS` bits (the sign the SOS certificate and its verification rest on)."""
    old = flint.ctx.prec
    flint.ctx.prec = BB_BITS
    try:
        return _mpoly_arb(D, off, arb_box(domain.lo, domain.hi))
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
    be = PolyBackend(domain.nx, count_nonpoly(f) + 1)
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
    if count_nonpoly(f):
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
        if psd_exact(Gr):
            names = flat_names(domain)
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
    if not psd_exact(Gr):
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

