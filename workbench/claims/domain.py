r"""The domain of a claim: named variables in boxes, constraints, and fixed parameters.

Beyond boxes, a domain may carry constraints ``lo <= c(x) <= hi`` (SX expressions of its
variables): :meth:`Domain.ball`, :meth:`Domain.annulus`, :meth:`Domain.sublevel`
(:math:`\{V \le c\}`), :meth:`Domain.exclude_ball` (the box minus a neighbourhood of a
point), :meth:`Domain.region` (the base parameters of an identified robot in its confidence
ellipsoid, :mod:`.region`), :meth:`Domain.require` (any condition on the variables, e.g. gains
:math:`\lambda_i \ge 1/2`), and :meth:`Domain.punctured` (a point, e.g. ``x = 0``, left
out: "strict except at x = 0").

A :class:`Domain` hands out CasADi SX symbols named like the source's quantities
(``e``, ``edot``, ``S``, ``ahat``, ``e1``, ...), each with a box ``[lo, hi]``
(sign constraints such as ``ahat >= 0`` are boxes with ``lo = 0``). Fixed
parameters (gains at the source's values) are recorded so that a verdict's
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
        self.constraints: list[tuple] = []  # (label, SX expression, lo, hi)
        self.punctures: list[tuple] = []  # (label, SX vector z, point z0)
        self.regions: list[tuple] = []  # (name, SX vector beta, workbench.ident.estimate.Region)
        self.ellipsoids: dict = {}  # name -> (index of its constraint, P, h): Domain.region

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

    # constraints ---------------------------------------------------------
    def require(self, expr, lo=0.0, hi=np.inf, label=None):
        """Keep only the points with ``lo <= expr <= hi`` (``expr`` a scalar SX of the variables)."""
        e = ca.SX(expr)
        if e.numel() != 1:
            raise WorkbenchError(f"domain constraint {label or ''}: expression must be scalar, got shape {e.shape}")
        self.constraints.append((label or f"{lo:g} <= c(x) <= {hi:g}", e, float(lo), float(hi)))
        return self

    def region(self, name, region, label=None):
        r"""Add the variable ``name``: the base parameters :math:`\beta` in the ellipsoid of ``region``
        (an identification's :meth:`~workbench.ident.identify.Identification.region`).

        Its box is the ellipsoid's bounding box; the constraint :math:`(\beta - \hat\beta)^T
        P (\beta - \hat\beta) \le h` (:math:`P` the float inverse of :math:`\Sigma`, :math:`h` just above
        :math:`\chi^2_p`) keeps samples and searches inside; box and constraint are shown to contain the
        ellipsoid in ball arithmetic (:mod:`.ellipsoid`; ``ellipsoids[name] = (constraint index, P, h)``).
        A claim over it is proven over the ellipsoid itself (:mod:`.region`). Returns the SX vector.
        """
        if not (hasattr(region, "covariance") and hasattr(region, "centre")):
            raise WorkbenchError(f"domain region {name!r}: expected an identified region, got {type(region).__name__}")
        if self.regions:
            raise WorkbenchError(f"domain region {name!r}: a domain takes one region (it has {self.regions[0][0]!r})")
        from . import ellipsoid as ell

        r2 = ell.radius2_upper(region.level, len(region.centre))
        lo, hi = ell.covering_box(region.centre, region.covariance, r2)
        b = self.var(name, len(region.centre), lo, hi)
        P = np.linalg.pinv(0.5 * (region.covariance + region.covariance.T))
        P = 0.5 * (P + P.T)  # exactly symmetric
        self.ellipsoids[name] = (len(self.constraints), P, ell.constraint_bound(region.covariance, P, r2))
        self.require(ell.ellipsoid_expr(b, region.centre, P), -np.inf, self.ellipsoids[name][2],
                     label or f"{name} in the {region.level:g} confidence ellipsoid")
        self.regions.append((name, b, region))
        return b

    def ball(self, z, radius, center=None, label=None):
        r""":math:`\|z - z_0\|_2 \le r`."""
        z = ca.vec(ca.SX(z))
        c = np.zeros(z.numel()) if center is None else np.asarray(center, float).ravel()
        return self.require(ca.sumsqr(z - c), -np.inf, float(radius) ** 2, label or f"||z - z0|| <= {radius:g}")

    def annulus(self, z, r_in, r_out, center=None, label=None):
        r""":math:`r_{in} \le \|z - z_0\|_2 \le r_{out}`."""
        z = ca.vec(ca.SX(z))
        c = np.zeros(z.numel()) if center is None else np.asarray(center, float).ravel()
        return self.require(ca.sumsqr(z - c), float(r_in) ** 2, float(r_out) ** 2, label or f"{r_in:g} <= ||z - z0|| <= {r_out:g}")

    def sublevel(self, V, c, label=None):
        r"""The sublevel set :math:`\{V \le c\}`."""
        return self.require(V, -np.inf, float(c), label or f"V <= {c:g}")

    def exclude_ball(self, z, radius, center=None, label=None):
        r"""The box minus the open ball :math:`\|z - z_0\| < r`."""
        z = ca.vec(ca.SX(z))
        c = np.zeros(z.numel()) if center is None else np.asarray(center, float).ravel()
        return self.require(ca.sumsqr(z - c), float(radius) ** 2, np.inf, label or f"||z - z0|| >= {radius:g}")

    def punctured(self, z, point=None, label=None):
        """Leave out the single point ``z = point`` (default 0): "for all z != point"."""
        z = ca.vec(ca.SX(z))
        p = np.zeros(z.numel()) if point is None else np.asarray(point, float).ravel()
        self.punctures.append((label or "z != 0", z, p))
        return self

    def constraint_function(self):
        """``(Function x -> [c_1, ...], lo, hi)`` or ``(None, [], [])`` without constraints."""
        if not self.constraints:
            return None, [], []
        f = ca.Function("domain_constraints", [self.x], [ca.vertcat(*[c[1] for c in self.constraints])], ["x"], ["c"])
        return f, [c[2] for c in self.constraints], [c[3] for c in self.constraints]

    def inside(self, X):
        """Boolean mask of the columns of ``X`` (shape ``(nx, m)``) that satisfy the constraints and punctures."""
        m = X.shape[1]
        ok = np.ones(m, dtype=bool)
        if self.constraints:
            f, lo, hi = self.constraint_function()
            C = np.asarray(f.map(m)(ca.DM(X))) if m > 1 else np.asarray(f(ca.DM(X))).reshape(-1, 1)
            C = C.reshape(len(lo), m, order="F")
            ok &= np.all((C >= np.asarray(lo)[:, None]) & (C <= np.asarray(hi)[:, None]), axis=0)
        for _, z, p in self.punctures:
            fz = ca.Function("pz", [self.x], [z])
            Z = np.asarray(fz.map(m)(ca.DM(X))) if m > 1 else np.asarray(fz(ca.DM(X))).reshape(-1, 1)
            Z = Z.reshape(p.size, m, order="F")
            ok &= np.max(np.abs(Z - p[:, None]), axis=0) > 0
        return ok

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
        if self.constraints:
            out["constraints"] = [{"label": c[0], "lo": c[2], "hi": c[3]} for c in self.constraints]
        if self.regions:
            out["regions"] = [{"variable": nm, "level": r.level, "parameters": len(r.centre), "radius2": r.radius2,
                               "robot": getattr(r.robot, "name", None)} for nm, _, r in self.regions]
        if self.punctures:
            out["punctured"] = [{"label": p[0], "point": p[2].tolist()} for p in self.punctures]
        if self.description:
            out["description"] = self.description
        return out

    def samples(self, n, seed):
        """``n`` seeded points inside the domain: centre, vertices, blind spots, uniform.

        Blind spots of plain uniform sampling are added on purpose: points on the box
        faces, and points close to the origin (relative distances 1e-3 and 1e-6) when it
        lies in the box. Points violating the constraints or punctures are dropped and
        replaced by further uniform draws (up to 20 rounds).

        Returns an array of shape ``(nx, m)``.
        """
        X = self._box_samples(n, seed)
        if not self.constraints and not self.punctures:
            return X
        rng = np.random.default_rng(seed + 7)
        keep = X[:, self.inside(X)]
        lo, hi = self.lo, self.hi
        for _ in range(20):
            if keep.shape[1] >= n:
                break
            U = lo[:, None] + rng.random((lo.size, 4 * n)) * (hi - lo)[:, None]
            keep = np.hstack([keep, U[:, self.inside(U)]])
        return keep[:, : max(n, 1)] if keep.shape[1] else keep

    def _box_samples(self, n, seed):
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
        # blind spots: faces and the neighbourhood of the origin
        nf = min(2 * nx, max(n // 10, 4))
        for _ in range(nf):
            p = lo + rng.random(nx) * (hi - lo)
            j = int(rng.integers(nx))
            p[j] = lo[j] if rng.random() < 0.5 else hi[j]
            pts.append(p)
        if np.all(lo <= 0) and np.all(hi >= 0):
            for scale in (1e-3, 1e-6):
                for _ in range(2):
                    p = lo + rng.random(nx) * (hi - lo)
                    pts.append(np.clip(scale * p, lo, hi))
        m = max(n - len(pts), 0)
        U = rng.random((m, nx))
        pts.extend(lo + U * (hi - lo))
        return np.array(pts).T
