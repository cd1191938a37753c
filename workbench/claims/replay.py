"""Re-checking a certificate from its data alone: :func:`verify_certificate` (one route per method)."""
from __future__ import annotations

import casadi as ca
import numpy as np

from .exact import frac, ldl_frac
from .interval import replay_tree
from .lmi import check_lyapunov_certificate
from .polyzero import poly_zero
from .sos import check_sos

__all__ = ["verify_certificate", "CERTIFICATE_ROUTES"]

#: Replays registered by other modules: ``{method: verify(claim, cert, verify_certificate) -> bool}``, called
#: with the claim as given (:mod:`.region_cert` registers the ``region-*`` methods).
CERTIFICATE_ROUTES = {}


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
    * ``minors``: the exact minors recomputed, their factors compared, every bisection tree
      replayed (:func:`.minors.verify_minors`).
    * ``composition``: both parts (:mod:`.quadratic`, :mod:`.reduction`; a quadratic form
      detected automatically: :func:`.autoquad.verify_detected`).
    * ``region-support``, ``region-s-procedure``, ``region-box``: claims over an identified region,
      recomputed from the certificate's region (:mod:`.region_cert`, via :data:`CERTIFICATE_ROUTES`).
    """
    if cert is None:
        return False
    if cert.get("method") in CERTIFICATE_ROUTES:
        return bool(CERTIFICATE_ROUTES[cert["method"]](claim, cert, verify_certificate))
    if cert.get("method") == "composition":
        if (cert.get("data") or {}).get("route") == "parametric-quadratic":
            from .paramquad import verify_parametric

            return verify_parametric(claim, cert, verify_certificate)
        if "detected" in (cert.get("data") or {}):
            from .autoquad import verify_detected

            return verify_detected(claim, cert, verify_certificate)
        from .quadratic import verify_composition
        from .reduction import Reduction, verify_reduction

        if isinstance(getattr(claim, "via", None), Reduction):
            return verify_reduction(claim, cert, verify_certificate)
        return verify_composition(claim, cert, verify_certificate)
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

        if "exact_model" in data:  # the residual read on robot.symbolic("constants") (.exact_model)
            from .exact_model import exact_residual

            how = data["exact_model"]
            r, dom, _ = exact_residual(claim, replace_constants=bool(how.get("constants_replaced")), pin=bool(how.get("constants_pinned")))
            return r is not None and bool(verify_identity_test(r, dom, cert))
        return bool(verify_identity_test(claim.residual_expr(), claim.domain, cert))
    if m == "ldl-exact":
        P = np.asarray(claim.constant_matrix(), float)
        s = 1 if claim.sense in ("pd", "psd") else -1
        order = data["order"]
        n = P.shape[0]
        M = [[s * frac(P[i, j]) for j in order] for i in order]
        if claim.sense in ("pd", "nd"):
            ok, piv = ldl_frac(M)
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
    if m == "minors":
        from .minors import verify_minors

        return verify_minors(claim, cert)
    if m == "sos":
        return check_sos(claim.rhs - claim.lhs, claim.domain, data)
    if m == "exact-comparison":
        return claim.recheck_exact()
    if m == "items":
        return all(verify_certificate(claim.item_claim(i), c) for i, c in enumerate(data["certificates"]))
    if m == "lifted-norms":
        from .lift import verify_lifted

        return verify_lifted(claim, cert)
    if m == "homogeneity+interval":
        return claim.recheck_homogeneous(cert)
    raise ValueError(f"unknown certificate method {m!r}")

