r"""Replay of the certificates of claims over an identified region (:mod:`.region`, :mod:`.region_quad`).

Each replay recomputes the bound from the certificate's data, and fails if any of it was changed:

- the region record (level, centre, covariance) must be the claim's region, float for float, and its
  radius must cover the level (:func:`.ellipsoid.same_region`, 50 digits);
- ``region-support``: each reduced claim's whitening ``(S, L, e)`` must bound :math:`c^T \Sigma c`
  (``S`` the columns of ``c`` that are not structurally zero, recomputed;
  :func:`.ellipsoid.whitening_covers`, ball arithmetic); the reduced claims
  :math:`g(\hat\beta) + \sqrt{r^2 (\lVert L^T c_S\rVert^2 + e \lVert c_S\rVert^2)} \le 0` are rebuilt from the
  claim and these numbers and their certificates replayed (``interval-centred``: :func:`.centred.verify_centred`;
  a strict claim needs strict reduced claims);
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
from .centred import verify_centred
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
    rec, reduced = data["region"], data.get("reduced") or []
    centre, r2 = np.asarray(rec["centre"], float), float(rec["radius2"])
    if getattr(claim, "kind", None) == "definiteness":
        strict, n = claim.SENSES[claim.sense][1], claim.P.shape[0]
        if len(reduced) != n:
            return False
        build = [lambda w, k=k: face_reduction(claim, beta, region, k, w) for k in range(n)]
        names = [f"over-region/v{k + 1}" for k in range(n)]
    else:
        sides = claim_sides(claim)
        if sides is None or len(reduced) != 1:
            return False
        strict, build, names = sides[2], [lambda w: inequality_reduction(claim, beta, region, w)], ["over-region"]
    for make, suffix, item in zip(build, names, reduced):
        w = item.get("whitening") or {}
        red = make((centre, r2, w))
        if red is None or (strict and not item.get("strict")):
            return False
        (A, Q, r2_, c, _), sd = red[0], red[1]
        cols = w["columns"]
        if cols and not ell.whitening_covers(region.covariance[np.ix_(cols, cols)], np.asarray(w["L"], float), w["e"]):
            return False
        sub_cert = item.get("certificate") or {}
        if sub_cert.get("method") == "interval-centred":
            if not (item.get("strict") and verify_centred(A, Q, r2_, sd, sub_cert)):
                return False
        elif not verify(sub_claim(claim, suffix, A + ca.sqrt(r2_ * Q), sd, bool(item.get("strict"))), sub_cert):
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


def _guarded(verify_fn):
    """``verify_fn`` answering False for a certificate whose data are malformed (a tampered shape or key)."""
    def run(claim, cert, verify):
        try:
            return bool(verify_fn(claim, cert, verify))
        except (KeyError, TypeError, ValueError, IndexError):
            return False

    return run


CERTIFICATE_ROUTES.update({"region-support": _guarded(verify_support), "region-s-procedure": _guarded(verify_s_procedure),
                           "region-box": _guarded(verify_box)})
