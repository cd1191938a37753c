"""The identity routes: is a residual identically zero on a domain? (:func:`prove_zero`)."""
from __future__ import annotations

import time

import casadi as ca

from . import polyzero as cert
from .base import POLY_MAX_ANGLES
from .engine import symbolic_zero
from .identity_test import identity_test

__all__ = ["prove_zero"]


def prove_zero(r, d, budget, sympy=True, seed=0, randomized=True):
    """(True, how, certificate) if the residual ``r`` is shown identically zero, else (None, why, None).

    ``randomized=False`` leaves out the randomized identity test (a ``fails`` verdict never
    rests on a probabilistic proof)."""
    r = ca.SX(r)
    if r.numel() == 0 or r.is_zero() or r.nnz() == 0:
        return True, "SX structural zero", {"method": "structural-zero", "data": {"entries": int(r.numel())}}
    try:
        if ca.SX(ca.simplify(r)).is_zero():
            return True, "SX structural zero after casadi.simplify", {"method": "structural-zero", "data": {"entries": int(r.numel()), "after": "casadi.simplify"}}
    except Exception:  # pragma: no cover
        pass
    # the randomized identity test (cost: the SX graph's size) first: a non-zero evaluation
    # mod p shows that no exact reduction can succeed (same generalisation of sin/cos)
    t0 = time.monotonic()
    it_ok, it_c = identity_test(r, d, seed=seed, deadline=t0 + 20.0 * budget) if randomized else (None, "identity test not used")
    # a test that needed atoms or decimal constants (the plain one failed): the deterministic
    # routes polynomial reduction and SymPy, which proved such claims before, still go first
    repeated = bool(it_ok) and sympy and bool(it_c["data"].get("atoms") or it_c["data"].get("constants_snapped"))
    if it_ok is False:
        why = it_c  # no exact reduction can give 0 either
    elif it_ok and len(it_c["data"]["angles"]) > POLY_MAX_ANGLES:
        b = it_c["data"]
        ok, how = symbolic_zero(r, d) if repeated else (None, "")
        if ok:
            return True, how, {"method": "sympy", "data": {"route": how}}
        return True, (f"identity test mod {len(b['primes'])} random {b['prime_bits']}-bit primes gives 0 (error probability {b['error_bound']}); "
                      f"polynomial reduction not tried ({len(b['angles'])} > {POLY_MAX_ANGLES} angles)"), it_c
    else:
        ok, c = cert.poly_zero(r, d, budget=budget)
        if ok:
            return True, "polynomial reduction (s^2 + c^2 = 1) gives 0", c
        if it_ok:
            b = it_c["data"]
            ok, how = symbolic_zero(r, d) if repeated else (None, "")
            if ok:
                return True, how, {"method": "sympy", "data": {"route": how}}
            return True, f"identity test mod {len(b['primes'])} random {b['prime_bits']}-bit primes gives 0 (error probability {b['error_bound']})", it_c
        why = f"{c}; {it_c}"
    if not sympy:
        return None, why + " (SymPy route disabled: exact=False)", None
    ok, how = symbolic_zero(r, d)
    if ok:
        return True, how, {"method": "sympy", "data": {"route": how}}
    return None, f"{why}; {how}", None

