r"""Replay of the certificates of claims over an identified region (:mod:`.region`, :mod:`.region_quad`).

Each replay recomputes the bound from the certificate's data, and fails if any of it was changed:

- the region record (level, centre, covariance) must be the claim's region, float for float, and its
  radius must cover the level (:func:`.ellipsoid.same_region`, 50 digits);
- ``region-support``: the whitening ``(L, e)`` must bound :math:`c^T \Sigma c`
  (:func:`.ellipsoid.whitening_covers`, ball arithmetic); the reduced claims
  :math:`g(\hat\beta) + \sqrt{r^2 (\lVert L^T c\rVert^2 + e \lVert c\rVert^2)} \le 0` are rebuilt from the
  claim and these numbers and their certificates replayed (a strict claim needs strict reduced claims);
- ``region-s-procedure``: the claim must be quadratic in ``beta`` alone, the multiplier
  :math:`\lambda \ge 0`, and the congruent matrix positive definite in ball arithmetic
  (:func:`.region_quad.s_procedure_check`);
- ``region-box``: the claim's ellipsoid constraint must be the one recorded (rebuilt from the record's
  centre and ``P``, structurally equal, same bounds), contain the ellipsoid, the variable's box too
  (:func:`.ellipsoid.constraint_covers`, :func:`.ellipsoid.box_covers`); then the inner certificate
  (the claim's own route over that domain) is replayed.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from . import ellipsoid as ell
from .base import claim_sides
from .region import face_reduction, inequality_reduction, sub_claim
from .region_quad import quadratic_parts, s_procedure_check
from .replay import CERTIFICATE_ROUTES

__all__ = ["verify_support", "verify_s_procedure", "verify_box"]


def _region_of(claim, data):
    """``(name, beta, region)`` of the claim's one region if the certificate's record is it, else None."""
    d = claim.domain
    if len(getattr(d, "regions", ())) != 1:
        return None
    name, beta, region = d.regions[0]
    if data.get("variable", name) != name or not ell.same_region(data.get("region") or {}, region):
        return None
    return name, beta, region


def verify_support(claim, cert, verify):
    """Replay of ``region-support`` (module docstring)."""
    data = cert["data"]
    claim = claim.certificate_claim()
    got = _region_of(claim, data)
    if got is None:
        return False
    _, beta, region = got
    rec, w = data["region"], data.get("whitening") or {}
    L, e = np.asarray(w.get("L"), float), float(w.get("e", -1))
    if L.shape != region.covariance.shape or not ell.whitening_covers(region.covariance, L, e):
        return False
    white = (np.asarray(rec["centre"], float), float(rec["radius2"]), L, e)
    reduced = data.get("reduced") or []
    if getattr(claim, "kind", None) == "definiteness":
        strict = claim.SENSES[claim.sense][1]
        n = claim.P.shape[0]
        if len(reduced) != n:
            return False
        parts = []
        for k in range(n):
            red = face_reduction(claim, beta, region, k, white)
            if red is None:
                return False
            parts.append((f"over-region/v{k + 1}", red[0], red[1]))
    else:
        red = inequality_reduction(claim, beta, region, white)
        if red is None or len(reduced) != 1:
            return False
        strict = red[5]
        parts = [("over-region", red[0], red[2])]
    for (suffix, h, sd), item in zip(parts, reduced):
        if strict and not item.get("strict"):
            return False
        if not verify(sub_claim(claim, suffix, h, sd, bool(item.get("strict"))), item.get("certificate")):
            return False
    return True


def verify_s_procedure(claim, cert, verify):
    """Replay of ``region-s-procedure`` (module docstring)."""
    data = cert["data"]
    claim = claim.certificate_claim()
    got = _region_of(claim, data)
    sides = claim_sides(claim)
    if got is None or sides is None:
        return False
    _, beta, region = got
    f = quadratic_parts(claim, ca.SX(sides[0]) - ca.SX(sides[1]), beta)
    L = np.asarray(data.get("congruence"), float)
    if f is None or L.shape != region.covariance.shape:
        return False
    rec = data["region"]
    return s_procedure_check(f, np.asarray(rec["centre"], float), np.asarray(rec["covariance"], float),
                             float(rec["radius2"]), L, float(data.get("lambda", -1)))


def verify_box(claim, cert, verify):
    """Replay of ``region-box`` (module docstring)."""
    data = cert["data"]
    got = _region_of(claim, data)
    if got is None:
        return False
    name, beta, region = got
    d, rec, con, box = claim.domain, data["region"], data.get("constraint") or {}, data.get("box") or {}
    P, idx, h = np.asarray(con.get("P"), float), con.get("index"), float(con.get("hi", -np.inf))
    if not isinstance(idx, int) or not 0 <= idx < len(d.constraints) or P.shape != region.covariance.shape:
        return False
    _, expr, lo_c, hi_c = d.constraints[idx]
    if not (lo_c == -np.inf and hi_c == h and ca.is_equal(ca.SX(expr), ell.ellipsoid_expr(beta, rec["centre"], P), 10 ** 6)):
        return False
    var = next(v for v in d.vars if v.name == name)
    if not (np.array_equal(var.lo, np.asarray(box.get("lo"), float)) and np.array_equal(var.hi, np.asarray(box.get("hi"), float))):
        return False
    r2 = float(rec["radius2"])
    if not (ell.constraint_covers(region.covariance, P, r2, h) and ell.box_covers(region.centre, region.covariance, r2, var.lo, var.hi)):
        return False
    return bool(verify(claim, data.get("inner")))


CERTIFICATE_ROUTES.update({"region-support": verify_support, "region-s-procedure": verify_s_procedure,
                           "region-box": verify_box})
