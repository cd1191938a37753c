"""Points of an identified region for claims over it (:mod:`.region`): the reduced domain, the maximiser of
a linear functional, membership in 50 digits, and the robot a base-parameter point stands for."""
from __future__ import annotations

import casadi as ca
import numpy as np

from .domain import Domain, Var

__all__ = ["INSIDE", "reduced_domain", "region_point", "inside_hp", "robot_of"]

#: A counterexample's beta is pulled this far (relative to the radius) inside the ellipsoid.
INSIDE = 1e-12


def reduced_domain(d, beta, note="base parameters eliminated by their exact maximum over the ellipsoid"):
    """The domain ``d`` without ``beta`` (its variable, and constraints and punctures that use it)."""
    out = Domain(f"{d.description} ({note})" if d.description else note)
    out.vars = [Var(v.name, v.sym, v.lo.copy(), v.hi.copy()) for v in d.vars if not ca.depends_on(v.sym, beta)]
    out.params = dict(d.params)
    out.constraints = [c for c in d.constraints if not ca.depends_on(c[1], beta)]
    out.punctures = [p for p in d.punctures if not ca.depends_on(p[1], beta)]
    return out


def region_point(region, c, sign=1.0):
    """:math:`\\beta^*` maximising ``sign * c^T beta`` over the ellipsoid, pulled inside by :data:`INSIDE`."""
    c = np.asarray(c, float).ravel() * sign
    Sc = region.covariance @ c
    q = float(c @ Sc)
    if q <= 0:
        return region.centre.copy()
    return region.centre + (1 - INSIDE) * np.sqrt(region.radius2) * Sc / np.sqrt(q)


def inside_hp(region, beta):
    """``(beta - centre)^T Sigma^-1 (beta - centre) <= radius2`` in 50-digit arithmetic."""
    import mpmath as mp

    with mp.workdps(50):
        S = mp.matrix([[mp.mpf(float(a)) for a in row] for row in region.covariance])
        dlt = mp.matrix([mp.mpf(float(b)) - mp.mpf(float(c)) for b, c in zip(beta, region.centre)])
        m2 = (dlt.T * mp.lu_solve(S, dlt))[0]
        return bool(m2 <= mp.mpf(region.radius2)), float(m2)


def robot_of(region, beta):
    """The robot a base-parameter point stands for: ``{"consistent", "how", "standard", "urdf"}``."""
    from ..ident.consistent import identified_urdf
    from ..ident.draws import robot_map

    x, how = robot_map(region)(beta)
    if x is None:
        return {"consistent": False, "how": how, "standard": None, "urdf": None,
                "note": "no physically consistent robot has these base parameters"}
    return {"consistent": True, "how": how, "standard": dict(zip(region.columns.names, map(float, x))),
            "urdf": identified_urdf(region.robot, x, region.columns.terms)}
