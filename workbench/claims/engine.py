"""Numerical and symbolic machinery shared by the claim kinds.

* :func:`symbolic_zero` -- is an SX expression identically zero? First the SX graph
  (structural zero after CasADi's on-the-fly simplification), then, for small
  expressions, SymPy (``expand_trig`` + ``simplify``) through
  :func:`workbench.model.closed_form.to_sympy`.
* :func:`evaluate` -- evaluate a Function at many points (``Function.map``).
* :func:`maximise` -- maximise a scalar SX objective over a box (plus optional equality
  constraints) with IPOPT (``casadi.nlpsol``) from several starts.

Every number a verdict reports is produced here, from the claim's expressions.
"""
from __future__ import annotations

import zlib

import casadi as ca
import numpy as np

__all__ = ["symbolic_zero", "evaluate", "maximise", "seed_of", "SYMPY_MAX_INSTRUCTIONS"]

#: Expressions larger than this (SX instructions) skip the SymPy route.
SYMPY_MAX_INSTRUCTIONS = 1500


def seed_of(text):
    """A deterministic seed from a claim id (CRC32)."""
    return zlib.crc32(text.encode()) & 0x7FFFFFFF


def symbolic_zero(expr, domain):
    """Try to show that every entry of ``expr`` is identically zero on ``domain``.

    Returns
    -------
    (bool or None, str)
        ``True`` with the method when shown, ``None`` (not shown: not a proof of
        non-zero) with a note otherwise.
    """
    expr = ca.SX(expr)
    if expr.numel() == 0 or expr.is_zero() or (expr.nnz() == 0):
        return True, "SX structural zero"
    try:
        simp = ca.simplify(expr)
        if ca.SX(simp).is_zero():
            return True, "SX structural zero after casadi.simplify"
    except Exception:  # pragma: no cover - simplify is best effort
        pass
    names = [v.name for v in domain.vars]
    f = ca.Function("residual", [v.sym for v in domain.vars], [ca.densify(expr)], names, ["r"])
    if f.n_instructions() > SYMPY_MAX_INSTRUCTIONS:
        return None, f"SymPy route skipped ({f.n_instructions()} SX instructions)"
    import sympy as sp

    from ..model.closed_form import to_sympy

    try:
        M = to_sympy(f)
    except Exception as exc:  # pragma: no cover - unsupported operation
        return None, f"SymPy route unavailable ({type(exc).__name__})"
    for entry in M:
        z = sp.expand(sp.expand_trig(entry))
        if z == 0:
            continue
        if sp.count_ops(z) > 400:
            return None, "SymPy could not reduce the residual to 0 (too large to simplify)"
        z = sp.simplify(z)
        if z != 0:
            z = sp.simplify(sp.expand(sp.expand_trig(sp.together(z))))
        if z != 0:
            return None, "SymPy did not reduce the residual to 0"
    return True, "SymPy: expand_trig + simplify gives 0"


def evaluate(f, X):
    """Evaluate ``f(x)`` (one input) at the columns of ``X``; list of (n_out_i x m) arrays."""
    m = X.shape[1]
    if m == 0:
        return [np.zeros((f.numel_out(i), 0)) for i in range(f.n_out())]
    if m == 1:
        outs = f(ca.DM(X))
        outs = outs if isinstance(outs, (list, tuple)) else [outs]
        return [np.asarray(ca.DM(o)).reshape(-1, 1, order="F") for o in outs]
    F = f.map(m, "serial")
    outs = F(ca.DM(X))
    outs = outs if isinstance(outs, (list, tuple)) else [outs]
    res = []
    for i, o in enumerate(outs):
        a = np.asarray(ca.DM(o))
        res.append(a.reshape(f.numel_out(i), m, order="F") if f.numel_out(i) > 0 else np.zeros((0, m)))
    return res


_IPOPT = {
    "ipopt.print_level": 0,
    "print_time": 0,
    "ipopt.sb": "yes",
    "ipopt.max_iter": 150,
    "ipopt.tol": 1e-10,
    "ipopt.hessian_approximation": "limited-memory",
    "error_on_fail": False,
}


def maximise(z, objective, lbz, ubz, starts, g=None, lbg=None, ubg=None, cache=None):
    """Maximise ``objective(z)`` over ``lbz <= z <= ubz`` (and ``lbg <= g(z) <= ubg``).

    Parameters
    ----------
    z : casadi.SX
        Decision variables (column).
    objective : casadi.SX
        Scalar objective.
    starts : array (nz, k)
        Start points (clipped into the box).
    cache : dict, optional
        Keeps the built solver (same problem, e.g. the same claim under another seed).

    Returns
    -------
    list of (numpy.ndarray, str)
        The end point of every start and IPOPT's return status.
    """
    if z.numel() == 0:
        return []
    if cache is not None and "solver" in cache:
        solver = cache["solver"]
    else:
        nlp = {"x": z, "f": -objective}
        if g is not None:
            nlp["g"] = g
        solver = ca.nlpsol("claim_max", "ipopt", nlp, dict(_IPOPT))
        if cache is not None:
            cache["solver"] = solver
    out = []
    lbz = np.asarray(lbz, float)
    ubz = np.asarray(ubz, float)
    for k in range(starts.shape[1]):
        x0 = np.clip(starts[:, k], lbz, ubz)
        args = {"x0": x0, "lbx": lbz, "ubx": ubz}
        if g is not None:
            args["lbg"], args["ubg"] = lbg, ubg
        try:
            sol = solver(**args)
            status = solver.stats().get("return_status", "?")
            xs = np.asarray(sol["x"]).ravel()
            if np.all(np.isfinite(xs)):
                out.append((np.clip(xs, lbz, ubz), status))
        except RuntimeError as exc:  # pragma: no cover - evaluation errors
            out.append((x0, f"error: {exc}"[:80]))
    return out
