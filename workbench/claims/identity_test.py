r"""Randomized identity test (Schwartz--Zippel) at the size of the SX graph.

The residual ``r = lhs - rhs`` of an identity is walked instruction by instruction
(:func:`.walk.walk`) *modulo a large prime* ``p`` at random points. ``sin``/``cos`` of a
linear combination of the variables become points of the unit circle through the rational
parametrization

.. math::

   \cos\theta = \frac{1 - t^2}{1 + t^2}, \qquad \sin\theta = \frac{2t}{1 + t^2},

one independent parameter ``t`` per *base angle* (a variable ``x_j`` with an integer
coefficient; ``sin(k x_j)`` is the ``k``-th power of :math:`\cos\theta + i\sin\theta`
in :math:`\mathbb{F}_p[i]/(i^2 + 1)`; a constant offset or a non-integer coefficient is
its own base angle). Treating the angles as independent of the variables is a
*generalisation*: a residual that vanishes for independent generic values vanishes at the
real ones. The residual is then a rational function :math:`N/D` over :math:`\mathbb{Q}` of
the variables and the ``t``'s; degrees of ``N`` and ``D`` are bounded by propagation
through the graph (:class:`DegreeBackend`: ``+`` gives
:math:`(\max(n_1 + d_2, n_2 + d_1), d_1 + d_2)`, ``*`` adds, ``/`` crosses, a circle point
of multiplicity ``m`` counts :math:`(2m, 2m)`). If :math:`N \ne 0`, a uniform point of
:math:`\mathbb{F}_p` is a root of :math:`N` with probability at most
:math:`\deg N / (p - 2)` (Schwartz--Zippel; ``t`` avoids the two roots of
:math:`1 + t^2`), conditioned on the point being defined (no divisor vanishes:
probability at least :math:`1 - \deg D_{\mathrm{div}}/(p-2)`), plus the chance that ``p``
divides the content of ``N``: the primes are uniform among the ``b``-bit primes
(rejection sampling), at most :math:`\lceil B/(b-1) \rceil` of them divide a content
of at most :math:`B` bits (``B`` propagated through the graph as :math:`\log_2` of the
coefficients' 1-norm), and there are more than
:math:`\pi_b = \frac{2^{b-1}}{\ln 2}\left(\frac{2}{b} - \frac{1.25506}{b-1}\right)` of them
(Rosser--Schoenfeld). ``b`` is chosen from the bounds (at least 64). With ``k``
independent points and primes the error probability is at most :math:`\varepsilon^k`,

.. math::

   \varepsilon = \frac{\deg N / (2^{b-1} - 2)}{1 - \deg D_{\mathrm{div}} / (2^{b-1} - 2)}
   + \frac{\lceil B / (b-1) \rceil}{\pi_b} .

Piecewise operations (``fmin``/``fmax``, ``fabs``, ``sign``, comparisons, ``if_else``) whose
branch is the same on the whole domain box (decided by an interval enclosure of their
arguments with outward-rounded float endpoints, :mod:`.piecewise`) are replaced by that branch: the residual is then tested *on the
domain* (closed box; at a tie both branches agree), which is what the claim states.

Float constants are the exact binary rationals they are (as in the polynomial reduction).
Operations it cannot evaluate (``exp``, ``atan2``, undecided piecewise ones) make it repeat
with them as uninterpreted atoms, then also with the constants read as the short rationals
they round (:mod:`.atoms`); if that fails too, the claim falls back to the other routes.

The certificate records the seed, the primes, the points (variables and ``t`` of every base
angle), the bounds and the error probability; :func:`verify_identity_test` regenerates the
points from the seed, checks that they are the recorded ones, recomputes the bounds and
replays every evaluation.

Variables with a point box (``lo == hi``, e.g. the model constants ``kappa`` of
``robot.symbolic("constants")``, :mod:`workbench.model.generic`) are drawn at random like the
others: a passed test proves the identity for every value of them (listed in the certificate
as ``point_box_variables``), a formal identity of the structure, not only at the nominal point.
"""
from __future__ import annotations

import math
import random
import time
from fractions import Fraction

import casadi as ca

from . import atoms as _atoms_mod
from .arb_backend import flint  # python-flint, imported on first use
from .piecewise import decisions as _decisions
from .piecewise import run as _run
from .walk import Unsupported

__all__ = ["identity_test", "verify_identity_test", "DegreeBackend", "ModBackend", "TARGET_BITS"]

#: Points are added until the error probability is below ``2**-TARGET_BITS``.
TARGET_BITS = 64
#: At most this many points (primes).
MAX_POINTS = 8
#: Primes have at least this many bits (more when the degree bounds need it).
PRIME_BITS = 64
#: Extra bits of the primes above the bounds' sizes (per-point error ~ 2**-MARGIN_BITS).
MARGIN_BITS = 40
#: Linear forms wider than this are not tracked (``sin`` of them is unsupported).
MAX_LINEAR = 32


class BadPoint(Exception):
    """A divisor vanishes at the point (mod p): draw another point."""


# ----------------------------------------------------------------------
def _lin_add(a, b, sb=1):
    if a is None or b is None:
        return None
    out = dict(a)
    for k, v in b.items():
        out[k] = out.get(k, 0) + sb * v
        if out[k] == 0:
            del out[k]
    return out if len(out) <= MAX_LINEAR else None


def _lin_scale(a, c):
    if a is None:
        return None
    return {k: v * c for k, v in a.items()} if c != 0 else {}


def _lin_const(a):
    """The constant of a linear form that is a constant, else None."""
    if a is None or any(k is not None for k in a):
        return None
    return a.get(None, Fraction(0))


def _lin_mul(a, b):
    ca_, cb = _lin_const(a), _lin_const(b)
    if ca_ is not None:
        return _lin_scale(b, ca_)
    if cb is not None:
        return _lin_scale(a, cb)
    return None


def _angles(lin):
    """``[(base-angle key, integer multiplicity)]`` of ``sin``/``cos`` of the linear form ``lin``."""
    if lin is None:
        raise Unsupported("sin/cos of a non-linear argument")
    out = []
    for k, v in sorted(lin.items(), key=lambda kv: (kv[0] is None, kv[0] if kv[0] is not None else 0)):
        if k is None:
            out.append((f"const:{v.numerator}/{v.denominator}", 1))
        elif v.denominator == 1:
            out.append((f"x{k}", int(v)))
        else:
            out.append((f"x{k}*{v.numerator}/{v.denominator}", 1))
    return out


class _LinearShadow:
    """Tracks, beside every value, its exact linear form ``{input index | None: Fraction}``."""

    _UNSUPPORTED = ("exp", "log", "tan", "fabs", "sign", "not_", "atan", "tanh", "sinh", "cosh", "asin", "acos", "erf",
                    "fmin", "fmax", "lt", "le", "eq", "ne", "and_", "or_", "if_else_zero", "atan2", "copysign")

    def __getattr__(self, op):
        if op in self._UNSUPPORTED:
            def bad(*args):
                raise Unsupported(f"non-rational operation {op}")
            return bad
        raise AttributeError(op)


def _bits(m):
    """The indices of the set bits of ``m`` (a square-root monomial)."""
    out, j = [], 0
    while m:
        if m & 1:
            out.append(j)
        m >>= 1
        j += 1
    return out


def _sqrt_mismatch():
    return Unsupported("sqrt whose square roots do not cancel (a sum of terms with different square-root factors; "
                       "a linear solve's QR, casadi.solve / casadi.inv, has none)")


class DegreeBackend(_LinearShadow):
    r"""Degree and coefficient-size bounds: values ``(deg N, deg D, bits N, bits D, lin, S)``.

    ``bits`` bounds :math:`\log_2` of the 1-norm of the integer-scaled numerator/denominator;
    ``div_degree`` accumulates the degree of every divisor's numerator (the points where one
    vanishes are redrawn); ``angles`` lists the base angles in order of appearance. ``S`` is
    the value's square-root monomial (a bitmask over the ``sqrt`` nodes, :mod:`identity_test`):
    the value is ``c * prod_{j in S} r_j`` and the bounds are those of the coefficient ``c``;
    ``roots`` holds the bounds of every ``r_j``'s argument ``A_j``.
    """

    def __init__(self):
        self.div_degree = 0
        self.angles = []
        self.roots = []

    def inputs(self, n):
        return [(1, 0, 0.0, 0.0, {j: Fraction(1)}, 0) for j in range(n)]

    def const(self, v):
        v = float(v)
        if not math.isfinite(v):
            raise Unsupported("non-finite constant")
        fr = Fraction(v)
        bn = math.log2(abs(fr.numerator)) if fr.numerator else 0.0
        return (0, 0, bn, math.log2(fr.denominator), {None: fr} if fr else {}, 0)

    def _times_roots(self, a, m, den=False):
        """``a``'s coefficient bounds times (``den``: divided by) the arguments ``A_j``, ``j`` in ``m``."""
        n, d, bn, bd = a[:4]
        for j in _bits(m):
            rn, rd, rbn, rbd = self.roots[j]
            if den:
                n, d, bn, bd = n + rd, d + rn, bn + rbd, bd + rbn
            else:
                n, d, bn, bd = n + rn, d + rd, bn + rbn, bd + rbd
        return (n, d, bn, bd)

    def neg(self, a):
        return a[:4] + (_lin_scale(a[4], -1), a[5])

    def twice(self, a):
        return (a[0], a[1], a[2] + 1, a[3], _lin_scale(a[4], 2), a[5])

    def add(self, a, b):
        if a[5] != b[5]:
            raise _sqrt_mismatch()
        lin = _lin_add(a[4], b[4]) if not a[5] else None
        if a[1] == 0 and b[1] == 0 and a[3] == 0 and b[3] == 0:
            return (max(a[0], b[0]), 0, max(a[2], b[2]) + 1, 0.0, lin, a[5])
        return (max(a[0] + b[1], b[0] + a[1]), a[1] + b[1], max(a[2] + b[3], b[2] + a[3]) + 1, a[3] + b[3], lin, a[5])

    def sub(self, a, b):
        s = self.add(a, b)
        return s[:4] + (_lin_add(a[4], b[4], -1) if not a[5] else None, a[5])

    def mul(self, a, b):
        if not (a[5] or b[5]):
            return (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3], _lin_mul(a[4], b[4]), 0)
        c = self._times_roots((a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3]), a[5] & b[5])
        return c + (None, a[5] ^ b[5])

    def sq(self, a):
        if a[5]:
            return self.mul(a, a)
        return self.mul(a, a)[:4] + (None if _lin_const(a[4]) is None else {None: _lin_const(a[4]) ** 2}, 0)

    def div(self, a, b):
        # c_a r^Sa / (c_b r^Sb) = c_a / (c_b prod_{Sb \ Sa} A_j) r^(Sa xor Sb)
        self.div_degree += b[0]
        if not (a[5] or b[5]):
            cb = _lin_const(b[4])
            lin = _lin_scale(a[4], 1 / cb) if cb else None
            return (a[0] + b[1], a[1] + b[0], a[2] + b[3], a[3] + b[2], lin, 0)
        c = self._times_roots((a[0] + b[1], a[1] + b[0], a[2] + b[3], a[3] + b[2]), b[5] & ~a[5], den=True)
        return c + (None, a[5] ^ b[5])

    def inv(self, a):
        return self.div(self.const(1.0), a)

    def pow(self, a, b):
        e = _lin_const(b[4]) if not b[5] else None
        if e is None or e.denominator != 1 or abs(e) > 64:
            raise Unsupported("power with a non-integer or symbolic exponent")
        n = int(e)
        if n < 0:
            a = self.inv(a)
            n = -n
        if a[5]:
            out = self.const(1.0)
            for _ in range(n):
                out = self.mul(out, a)
            return out
        return (n * a[0], n * a[1], n * a[2], n * a[3], {None: Fraction(1)} if n == 0 else (a[4] if n == 1 else None), 0)

    def sqrt(self, a):
        """A new square root ``r_j`` of ``a`` (``a != 0`` at the point: a divisor): the value ``1 * r_j``."""
        if a[5]:
            raise Unsupported("sqrt of an expression that has a square-root factor")
        self.div_degree += a[0]
        self.roots.append(a[:4])
        return (0, 0, 0.0, 0.0, None, 1 << (len(self.roots) - 1))

    def _trig(self, a):
        if a[5]:
            raise Unsupported("sin/cos of an expression with a square-root factor")
        ang = _angles(a[4])
        m = 0
        for key, k in ang:
            if key not in self.angles:
                self.angles.append(key)
            m += abs(k)
        return (2 * m, 2 * m, 2.0 * m, float(m), None, 0)

    def sin(self, a):
        return self._trig(a)

    def cos(self, a):
        return self._trig(a)


class ModBackend(_LinearShadow):
    """Arithmetic modulo the prime ``p``; values ``(c mod p, lin, S)`` meaning ``c * prod_{j in S} r_j``
    (``r_j``: the ``sqrt`` nodes, ``r_j^2 = A_j``, ``roots[j] = A_j mod p``); ``circle``: base-angle
    key -> ``(c, s)``."""

    def __init__(self, p, circle):
        self.p = p
        self.circle = circle
        self._consts = {}
        self.roots = []

    def inputs(self, xs):
        return [(x % self.p, {j: Fraction(1)}, 0) for j, x in enumerate(xs)]

    def const(self, v):
        v = float(v)
        if v in self._consts:
            return self._consts[v]
        if not math.isfinite(v):
            raise Unsupported("non-finite constant")
        fr = Fraction(v)
        out = (fr.numerator * pow(fr.denominator, -1, self.p) % self.p, {None: fr} if fr else {}, 0)
        self._consts[v] = out
        return out

    def _roots(self, m):
        out = 1
        for j in _bits(m):
            out = out * self.roots[j] % self.p
        return out

    def neg(self, a):
        return ((-a[0]) % self.p, _lin_scale(a[1], -1), a[2])

    def twice(self, a):
        return ((2 * a[0]) % self.p, _lin_scale(a[1], 2), a[2])

    def add(self, a, b):
        if a[2] != b[2]:
            raise _sqrt_mismatch()
        return ((a[0] + b[0]) % self.p, _lin_add(a[1], b[1]) if not a[2] else None, a[2])

    def sub(self, a, b):
        if a[2] != b[2]:
            raise _sqrt_mismatch()
        return ((a[0] - b[0]) % self.p, _lin_add(a[1], b[1], -1) if not a[2] else None, a[2])

    def mul(self, a, b):
        if not (a[2] or b[2]):
            return ((a[0] * b[0]) % self.p, _lin_mul(a[1], b[1]), 0)
        return ((a[0] * b[0] * self._roots(a[2] & b[2])) % self.p, None, a[2] ^ b[2])

    def sq(self, a):
        if a[2]:
            return self.mul(a, a)
        c = _lin_const(a[1])
        return ((a[0] * a[0]) % self.p, None if c is None else {None: c * c}, 0)

    def div(self, a, b):
        if b[0] == 0:
            raise BadPoint("a divisor vanishes at the point")
        if not (a[2] or b[2]):
            cb = _lin_const(b[1])
            return ((a[0] * pow(b[0], -1, self.p)) % self.p, _lin_scale(a[1], 1 / cb) if cb else None, 0)
        den = b[0] * self._roots(b[2] & ~a[2]) % self.p
        return ((a[0] * pow(den, -1, self.p)) % self.p, None, a[2] ^ b[2])

    def inv(self, a):
        return self.div(self.const(1.0), a)

    def pow(self, a, b):
        e = _lin_const(b[1]) if not b[2] else None
        if e is None or e.denominator != 1 or abs(e) > 64:
            raise Unsupported("power with a non-integer or symbolic exponent")
        n = int(e)
        if n < 0:
            a, n = self.inv(a), -n
        if a[2]:
            out = self.const(1.0)
            for _ in range(n):
                out = self.mul(out, a)
            return out
        return (pow(a[0], n, self.p), {None: Fraction(1)} if n == 0 else (a[1] if n == 1 else None), 0)

    def sqrt(self, a):
        if a[2]:
            raise Unsupported("sqrt of an expression that has a square-root factor")
        if a[0] == 0:
            raise BadPoint("the argument of a square root vanishes at the point")
        self.roots.append(a[0])
        return (1, None, 1 << (len(self.roots) - 1))

    def _eit(self, a):
        if a[2]:
            raise Unsupported("sin/cos of an expression with a square-root factor")
        p = self.p
        re, im = 1, 0
        for key, k in _angles(a[1]):
            c, s = self.circle[key]
            if k < 0:
                s, k = (-s) % p, -k
            for _ in range(k):
                re, im = (re * c - im * s) % p, (re * s + im * c) % p
        return re, im

    def sin(self, a):
        return (self._eit(a)[1], None, 0)

    def cos(self, a):
        return (self._eit(a)[0], None, 0)


def _function(expr, domain):
    expr = ca.densify(ca.vec(ca.SX(expr)))
    return ca.Function("residual", [domain.x], [expr], ["x"], ["r"])


def _bounds(f, nx, decisions=None):
    be = DegreeBackend()
    vals = _run(f, [be.inputs(nx)], be, decisions)
    deg = max((v[0] for v in vals), default=0)
    bits = max((v[2] for v in vals), default=0.0)
    out = {"degree_numerator": int(deg), "degree_divisors": int(be.div_degree), "content_bits": math.ceil(bits)}
    if be.roots:
        out["square_roots"] = len(be.roots)
    return out, be.angles


def _prepare(f, domain, atoms=False, snap=False):
    """``(decisions, bounds, angles, evaluate(p, xs, ts))``, plain or with atoms (``snap``: the
    constants read by :func:`.atoms.snap`); raises :class:`Unsupported`."""
    if not atoms:
        dec = _decisions(f, domain)
        bounds, angles = _bounds(f, domain.nx, dec)
        return dec, bounds, angles, lambda p, xs, ts: _evaluate(f, p, xs, ts, dec)
    return _atoms_mod.prepare(f, domain, DegreeBackend(), lambda p, ts: ModBackend(p, _circle(p, ts)), snap)


def prime_bits(bounds):
    """Bits ``b`` of the primes for these bounds (the per-point error is about ``2**-MARGIN_BITS``)."""
    big = max(bounds["degree_numerator"] + bounds["degree_divisors"], bounds["content_bits"], 1)
    return max(PRIME_BITS, big.bit_length() + MARGIN_BITS)


def _epsilon(bounds, b):
    """Per-point error probability bound (a float; see the module docstring)."""
    pmin = Fraction(2 ** (b - 1) - 2)
    if bounds["degree_divisors"] >= pmin:
        return 1.0
    sz = (bounds["degree_numerator"] / pmin) / (1 - bounds["degree_divisors"] / pmin)
    n_primes = Fraction(2 ** (b - 1)) / Fraction(math.log(2) * (1 + 1e-12)) * (Fraction(2, b) - Fraction(125506, 100000 * (b - 1)))
    content = math.ceil(bounds["content_bits"] / (b - 1)) / n_primes
    return min(1.0, float(sz + content) * (1 + 1e-9))


def _draw(seed, index, nx, angles, b):
    """The ``b``-bit prime and the point number ``index`` of ``seed`` (deterministic; the
    prime uniform among ``b``-bit primes by rejection sampling)."""
    rng = random.Random(f"identity-test:{seed}:{index}")
    while True:
        n = 2 ** (b - 1) + rng.getrandbits(b - 1)
        if flint.fmpz(n).is_prime():
            break
    p = n
    xs = [rng.randrange(p) for _ in range(nx)]
    ts = {}
    for key in angles:
        while True:
            t = rng.randrange(p)
            if (1 + t * t) % p:
                break
        ts[key] = t
    return p, xs, ts


def _circle(p, ts):
    out = {}
    for key, t in ts.items():
        w = pow(1 + t * t, -1, p)
        out[key] = ((1 - t * t) * w % p, 2 * t * w % p)
    return out


def _evaluate(f, p, xs, ts, decisions=None):
    """The residual's entries mod ``p`` at the point (raises :class:`BadPoint`)."""
    be = ModBackend(p, _circle(p, ts))
    vals = _run(f, [be.inputs(xs)], be, decisions)
    return [v[0] for v in vals]


def identity_test(expr, domain, seed=0, deadline=None):
    r"""Test whether every entry of ``expr`` is identically zero (randomized, exact mod p).

    Returns
    -------
    (True, certificate) or (None, reason) or (False, reason)
        ``False``: an entry is non-zero at a point (the residual is not a formal identity:
        *not* a counterexample -- the engine then searches one and confirms it).
    """
    t0 = time.monotonic()
    f = _function(expr, domain)
    if f.nnz_out(0) == 0:
        return None, "identity test: empty residual"
    first = None
    for atoms, snap in ((False, False), (True, False), (True, True)):
        # plain; then the operations it cannot evaluate as uninterpreted functions of their
        # arguments; then also the float constants read as the short rationals they round
        try:
            prep = _prepare(f, domain, atoms, snap)
        except Unsupported as exc:
            first = first or (None, f"identity test not applicable ({exc}; falls back to the other routes)")
            continue
        ok, out = _test(f, domain, seed, deadline, t0, prep, atoms, snap)
        if ok:
            return ok, out
        first = _atoms_mod.merge_reason(first, ok, out)
    return first


def _test(f, domain, seed, deadline, t0, prep, atoms, snap):
    dec, bounds, angles, evalf = prep
    b = prime_bits(bounds)
    eps = _epsilon(bounds, b)
    if eps >= 0.5:  # pragma: no cover - prime_bits keeps eps near 2**-MARGIN_BITS
        return None, f"identity test not applicable (degree bound {bounds['degree_numerator']})"
    k = max(2, math.ceil(TARGET_BITS / -math.log2(eps))) if eps > 0 else 2
    if k > MAX_POINTS:
        return None, f"identity test not applicable (error bound {eps:.3g} per point needs {k} > {MAX_POINTS} points)"
    primes, points, index, bad = [], [], 0, 0
    while len(points) < k:
        if deadline is not None and time.monotonic() > deadline:
            return None, "identity test: budget exhausted"
        if bad > 3 * k:
            return None, "identity test: divisors vanish at too many random points"
        p, xs, ts = _draw(seed, index, domain.nx, angles, b)
        index += 1
        try:
            vals = evalf(p, xs, ts)
        except BadPoint:
            bad += 1
            continue
        except Unsupported as exc:
            return None, f"identity test not applicable ({exc})"
        nz = [i for i, v in enumerate(vals) if v]
        if nz:
            return False, f"identity test: entry {nz[0]} is non-zero mod {p} at a random point: not a formal identity (not a counterexample)"
        primes.append(p)
        points.append({"index": index - 1, "x": [str(v) for v in xs], "t": {key: str(v) for key, v in ts.items()}})
    prob = eps ** k
    fixed = [v.name for v in domain.vars if v.size and all(v.lo == v.hi)]
    cert = {
        "method": "identity-test",
        "probabilistic": True,
        "data": {
            "probabilistic": True,
            "seed": int(seed),
            "prime_bits": b,
            "primes": [str(p) for p in primes],
            "points": points,
            "angles": list(angles),
            "bounds": bounds,
            "error_probability": prob,
            "error_bound": f"<= ({eps:.3g})^{k} = {prob:.3g}",
            "entries": int(f.nnz_out(0)),
            "piecewise_decided_on_box": len(dec),
            "instructions": int(f.n_instructions()),
            "seconds": round(time.monotonic() - t0, 3),
            "statement": "every entry of the residual's SX graph evaluates to 0 mod p at every point (sin/cos of base angles on the "
                         "rational unit circle); if the residual were not a formal identity, this happens with probability <= error_probability",
        },
    }
    _atoms_mod.describe(cert["data"], bounds, atoms, snap)
    if fixed:  # e.g. the constants kappa of robot.symbolic("constants"): proven for every value, not only the box's
        cert["data"]["point_box_variables"] = fixed
        cert["data"]["statement"] += ("; the point-box variables " + ", ".join(fixed) + " (their box: one nominal value, used by "
                                      "sampling) are drawn at random like the others: the identity holds for every value of them")
    return True, cert


def verify_identity_test(expr, domain, cert):
    """Replay an ``identity-test`` certificate: the points are the first defined points of the
    seed (a skipped index must be one where a divisor vanishes), the bounds are recomputed,
    every evaluation gives 0 and the error probability follows from them."""
    data = cert.get("data", {})
    f = _function(expr, domain)
    try:
        dec, bounds, angles, evalf = _prepare(f, domain, atoms=bool(data.get("atoms")), snap=bool(data.get("constants_snapped")))
    except Unsupported:
        return False
    if len(dec) != int(data.get("piecewise_decided_on_box", 0)):
        return False
    if bounds != data.get("bounds") or list(angles) != list(data.get("angles", [])):
        return False
    b = prime_bits(bounds)
    if int(data.get("prime_bits", -1)) != b:
        return False
    eps = _epsilon(bounds, b)
    points, primes = data.get("points", []), data.get("primes", [])
    if len(points) != len(primes) or len(points) < 2:
        return False
    if not math.isclose(eps ** len(points), float(data.get("error_probability", -1)), rel_tol=1e-9, abs_tol=0.0):
        return False
    indices = [int(pt["index"]) for pt in points]
    if indices != sorted(set(indices)):
        return False
    # no cherry-picking: every index skipped before the last one is a point where a divisor vanishes
    for idx in sorted(set(range(indices[-1])) - set(indices)):
        p, xs, ts = _draw(int(data["seed"]), idx, domain.nx, angles, b)
        try:
            evalf(p, xs, ts)
            return False
        except BadPoint:
            pass
        except Unsupported:
            return False
    for p_s, pt in zip(primes, points):
        idx = int(pt["index"])
        p, xs, ts = _draw(int(data["seed"]), idx, domain.nx, angles, b)
        if str(p) != p_s or [str(v) for v in xs] != pt["x"] or {k: str(v) for k, v in ts.items()} != pt["t"]:
            return False
        if not flint.fmpz(p).is_prime() or p.bit_length() != b:
            return False
        try:
            vals = evalf(p, xs, ts)
        except (BadPoint, Unsupported):
            return False
        if any(vals):
            return False
    return True
