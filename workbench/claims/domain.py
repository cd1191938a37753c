"""The domain of a claim: named variables in boxes, and fixed parameters.

A :class:`Domain` hands out CasADi SX symbols named like the thesis's quantities
(``e``, ``edot``, ``S``, ``ahat``, ``e1``, ...), each with a box ``[lo, hi]``
(sign constraints such as ``ahat >= 0`` are boxes with ``lo = 0``). Fixed
parameters (gains at the thesis's values) are recorded so that a verdict's
evidence states the domain completely.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import WorkbenchError

__all__ = ["Var", "Domain"]


@dataclass
class Var:
    """One named variable: a SX column ``sym`` of ``size`` entries in ``[lo, hi]``."""

    name: str
    sym: ca.SX
    lo: np.ndarray
    hi: np.ndarray

    @property
    def size(self):
        return int(self.sym.numel())


class Domain:
    """Variables in boxes plus fixed parameters.

    Parameters
    ----------
    description : str
        One line describing the domain (printed in the evidence).
    """

    def __init__(self, description=""):
        self.description = description
        self.vars: list[Var] = []
        self.params: dict[str, object] = {}

    # ------------------------------------------------------------------
    def var(self, name, size=1, lo=-1.0, hi=1.0):
        """Add a variable; return its SX symbol (scalar if ``size == 1``)."""
        if any(v.name == name for v in self.vars):
            raise WorkbenchError(f"domain variable {name!r} defined twice")
        lo = np.broadcast_to(np.asarray(lo, dtype=float), (size,)).copy()
        hi = np.broadcast_to(np.asarray(hi, dtype=float), (size,)).copy()
        if np.any(lo > hi):
            raise WorkbenchError(f"domain variable {name!r}: lower bound above upper bound")
        sym = ca.SX.sym(name, size)
        self.vars.append(Var(name, sym, lo, hi))
        return sym

    def param(self, name, value):
        """Record a fixed parameter (returned unchanged, as a float or numpy array)."""
        arr = np.asarray(value, dtype=float)
        self.params[name] = arr.tolist() if arr.ndim else float(arr)
        return float(arr) if arr.ndim == 0 else arr

    # ------------------------------------------------------------------
    @property
    def x(self):
        """All variables stacked in one SX column."""
        if not self.vars:
            return ca.SX(0, 1)
        return ca.vertcat(*[v.sym for v in self.vars])

    @property
    def nx(self):
        return sum(v.size for v in self.vars)

    @property
    def lo(self):
        return np.concatenate([v.lo for v in self.vars]) if self.vars else np.zeros(0)

    @property
    def hi(self):
        return np.concatenate([v.hi for v in self.vars]) if self.vars else np.zeros(0)

    def point(self, xval):
        """``{name: value}`` of a flat point (scalars as float, vectors as lists)."""
        xval = np.asarray(xval, dtype=float).ravel()
        out, k = {}, 0
        for v in self.vars:
            val = xval[k : k + v.size]
            out[v.name] = float(val[0]) if v.size == 1 else [float(a) for a in val]
            k += v.size
        return out

    def flat(self, point):
        """Inverse of :meth:`point`."""
        parts = []
        for v in self.vars:
            parts.append(np.atleast_1d(np.asarray(point[v.name], dtype=float)).ravel())
        return np.concatenate(parts) if parts else np.zeros(0)

    def describe(self):
        """The domain as a JSON-able dict (boxes and fixed parameters)."""
        box = {}
        for v in self.vars:
            if v.size == 1:
                box[v.name] = [float(v.lo[0]), float(v.hi[0])]
            else:
                box[v.name] = [[float(a) for a in v.lo], [float(b) for b in v.hi]]
        out = {"variables": box, "parameters": dict(self.params)}
        if self.description:
            out["description"] = self.description
        return out

    def samples(self, n, seed):
        """``n`` seeded points: centre, up to 64 box vertices, the rest uniform.

        Returns an array of shape ``(nx, m)``.
        """
        lo, hi = self.lo, self.hi
        nx = lo.size
        if nx == 0:
            return np.zeros((0, 1))
        rng = np.random.default_rng(seed)
        pts = [0.5 * (lo + hi)]
        free = np.nonzero(hi > lo)[0]
        nv = min(64, 2 ** len(free)) if len(free) < 30 else 64
        if len(free) <= 6:
            import itertools

            for bits in itertools.product((0, 1), repeat=len(free)):
                p = lo.copy()
                p[free] = np.where(np.array(bits) == 1, hi[free], lo[free])
                pts.append(p)
        else:
            for _ in range(nv):
                bits = rng.integers(0, 2, size=nx)
                pts.append(np.where(bits == 1, hi, lo))
        m = max(n - len(pts), 0)
        U = rng.random((m, nx))
        pts.extend(lo + U * (hi - lo))
        return np.array(pts).T
