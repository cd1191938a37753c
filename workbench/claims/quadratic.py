r"""Decrease claims by composition: an identity followed by an exact sign.

``LyapunovStep(..., "<=", printed, via=Quadratic(z, P))`` (or ``Inequality(lhs, printed, ...,
via=Quadratic(z, P))``, with ``lhs`` in the place of :math:`\dot V`) proves

.. math::

   \dot V \le b \quad\Longleftarrow\quad
   \dot V - b \equiv -z^T P z \ \text{(identity)} \quad\text{and}\quad P \succeq 0
   \ \text{(exact } LDL^T\text{)},

with ``z`` a named sub-expression of the domain's variables (``s``, ``ed``, ``e``, ...) and
``P`` a constant matrix (its doubles read as exact rationals). The identity is proven by the
engine's identity routes (structural zero, polynomial reduction, the randomized identity
test, SymPy); :math:`P \succeq 0` by the exact rational :math:`LDL^T` with symmetric
pivoting (:func:`.certify.ldl_exact`). The certificate ``composition`` names both parts and
:func:`.certify.verify_certificate` re-checks both.

A strict claim (``"<"``) would need :math:`P \succ 0` *and* :math:`z \ne 0` on the whole
domain (at :math:`z = 0` the margin is 0); the composition does not decide the second part, so
a strict step falls back to the other routes and the evidence says so.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from .base import claim_sides
from .exact import ldl_exact, psd_exact
from .identity import Identity
from .verdict import Verdict
from .zero import prove_zero

__all__ = ["Quadratic", "compose", "verify_composition", "exact_form", "exact_term", "identity_part"]


@dataclass
class Quadratic:
    """The quadratic form :math:`z^T P z` a decrease claim is bounded through.

    Parameters
    ----------
    z : casadi.SX
        A column of expressions of the domain's variables (``m`` entries).
    P : array_like (m, m)
        A constant matrix; its symmetric part is used.
    """

    z: object
    P: object

    def parts(self):
        z = ca.vec(ca.SX(self.z))
        try:
            P = np.asarray(ca.DM(self.P) if isinstance(self.P, (ca.SX, ca.DM)) else self.P, dtype=float)
        except Exception:  # symbolic P
            return z, None
        if P.ndim != 2 or P.shape != (z.numel(), z.numel()):
            raise WorkbenchError(f"Quadratic: P must be {z.numel()} x {z.numel()} (z has {z.numel()} entries), got shape {P.shape}")
        return z, P

    def form(self):
        """The SX expression :math:`z^T P z` (symmetric part of ``P``)."""
        z, P = self.parts()
        Ps = 0.5 * (P + P.T)
        return ca.mtimes([z.T, ca.DM(Ps), z])


def identity_part(step, form):
    """The identity claim ``lhs - rhs == -form`` (``Vdot - printed = -z^T P z``) of a composition."""
    lhs, rhs, _ = claim_sides(step)
    kw = dict(samples=step.samples, starts=step.starts, seed=step.seed, tol=step.tol, budget=step.budget, prove=step.prove)
    return Identity(step.id, f"{step.statement} (identity part: Vdot - printed = -z^T P z)", lhs - rhs, -form, step.domain, **kw)


def _identity(step):
    """The identity claim ``Vdot - printed == -z^T P z`` of the composition ``step.via``."""
    return identity_part(step, step.via.form())


def exact_term(c, e):
    r"""The SX expression :math:`c\,e` whose constants, read as the exact rationals they are
    (as the identity routes read them), give exactly the rational ``c``.

    A double ``c`` is one constant; a dyadic rational beyond a double's 53 bits is a sum of
    terms :math:`a_k 2^{53k} / 2^m\, e` (each constant a double; CasADi does not fold the sum
    of symbolic terms); a rational ``n / d`` with ``d`` below :math:`2^{53}` is that sum over
    the double ``d``. Raises ``ValueError`` for any other rational (its denominator is no double).
    """
    from fractions import Fraction

    c = Fraction(c)
    if c == 0:
        return ca.SX(0)
    if Fraction(float(c)) == c:
        return float(c) * e
    num, den = abs(c.numerator), c.denominator
    sign = 1 if c > 0 else -1
    dyadic = den & (den - 1) == 0
    if not dyadic and den >= 2**53:
        raise ValueError(f"exact_term: {c} has a denominator that is no double")
    scale = Fraction(1, den) if dyadic else Fraction(1)
    out, k = ca.SX(0), 0
    while num:
        chunk = (num % 2**53) * 2 ** (53 * k)
        num //= 2**53
        if chunk:
            v = Fraction(chunk) * scale
            if Fraction(float(v)) != v:
                raise ValueError(f"exact_term: {c} does not split into doubles")
            out = out + (sign * float(v)) * e
        k += 1
    return out if dyadic else out / float(den)


def exact_form(z, P):
    r"""The SX quadratic form :math:`z^T P z = \sum_i P_{ii} z_i^2 + \sum_{i<j} 2 P_{ij} z_i z_j`
    for a symmetric matrix ``P`` of ``fractions.Fraction``, every coefficient exact (:func:`exact_term`)."""
    z = ca.vec(ca.SX(z))
    m = z.numel()
    out = ca.SX(0)
    for i in range(m):
        for j in range(i, m):
            c = P[i][j] if i == j else 2 * P[i][j]
            if c:
                out = out + exact_term(c, z[i] * z[j])
    return out


def _psd(P):
    return ldl_exact(0.5 * (P + P.T), "psd")


def compose(step):
    """Try the composition for the Lyapunov step ``step``: ``(Verdict or None, note)``."""
    q = step.via
    sides = claim_sides(step)
    if sides is not None and sides[2]:
        return None, "composition via Quadratic not applicable to a strict step (needs z != 0 on the whole domain)"
    if sides is None:
        return None, "composition via Quadratic applies to '<=' steps"
    z, P = q.parts()
    if P is None:
        return None, "composition via Quadratic needs a constant P"
    ok_psd, info = _psd(P)
    if not ok_psd:
        return None, f"composition: P is not positive semidefinite (exact witness u with u^T P u = {info['uPu']})"
    return prove_parts(step, _identity(step), info, {"z_entries": int(z.numel()), "P": P.tolist()})


def prove_parts(step, ident, info, fields, sense="psd"):
    """The identity part ``ident`` proven (P's exact LDL^T ``info`` done): ``(Verdict or None, note)``.

    ``fields`` (``z_entries``, ``P``, ...) go into the certificate's data; ``sense`` is
    ``"psd"`` (a ``<=`` claim) or ``"pd"`` (a strict claim, :mod:`.autoquad`)."""
    step.check_free(ident.lhs, ident.rhs)
    ok, how, cert = prove_zero(ident.lhs - ident.rhs, step.domain, step.budget, seed=step.seed)
    if not ok:
        return None, f"composition: identity Vdot - printed = -z^T P z not proven ({how})"
    data = {"identity": cert, "psd": {"method": "ldl-exact", "data": info}}
    data.update(fields)
    data["statement"] = ("Vdot - printed = -z^T P z identically (identity part) and P >= 0 exactly (LDL^T): Vdot <= printed everywhere"
                         if sense == "psd" else
                         "Vdot - printed = -z^T P z identically (identity part), P > 0 exactly (LDL^T) and z != 0 on the domain: Vdot < printed everywhere")
    c = {"method": "composition", "data": data}
    if cert.get("probabilistic"):
        c["probabilistic"] = True
    ev = {"composition": {"identity": how, "psd": "exact LDL^T, pivots >= 0 (zero pivots with zero rows)" if sense == "psd" else "exact LDL^T, pivots > 0"}}
    if cert.get("probabilistic"):
        ev["proof_kind"] = "probabilistic (identity part by the randomized identity test)"
    return Verdict("holds", "composition", ev, proven=True, certificate=c), ""


def verify_composition(step, cert, verify_certificate):
    """Re-check both parts of a ``composition`` certificate for the Lyapunov step ``step``;
    ``verify_certificate`` replays the identity part (:func:`.replay.verify_certificate`, passed in: it dispatches here)."""
    from fractions import Fraction

    if not isinstance(getattr(step, "via", None), Quadratic) or claim_sides(step) is None or claim_sides(step)[2]:
        return False
    if cert["data"].get("route", "quadratic") != "quadratic" or "detected" in cert["data"]:
        return False
    z, P = step.via.parts()
    data = cert["data"]
    if P is None or not np.array_equal(np.asarray(data.get("P"), float), P):
        return False
    Ps = 0.5 * (P + P.T)
    if not psd_exact([[Fraction(float(v)) for v in row] for row in Ps]):
        return False
    return bool(verify_certificate(_identity(step), data["identity"]))
