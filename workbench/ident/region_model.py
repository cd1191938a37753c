r"""The identified model as a function of its base parameters: ``tau = Y_b(q, qd, qdd) beta``.

The torques are linear in the base parameters (:mod:`workbench.ident.columns`: ``W pi =
W[:, base.columns] beta``), so every quantity below is linear in :math:`\beta` and depends on
nothing else of the standard parameters: the claims over a region (:mod:`workbench.claims.region`)
bound it exactly over the ellipsoid. The drive terms identified are included (armature in
``M``, viscous and Coulomb friction ``sign(qd)`` in ``h``).

- ``tau(q, qd, qdd, beta)``;
- ``M(q, beta) = d tau / d qdd`` (symbolically);
- ``g(q, beta) = tau(q, 0, 0)``; ``h(q, qd, beta) = tau(q, qd, 0)`` (Coriolis, gravity, friction).
"""
from __future__ import annotations

import casadi as ca

__all__ = ["RegionDynamics"]


class RegionDynamics:
    """SX expressions of the identified model in the base parameters of ``region`` (module docstring)."""

    def __init__(self, region):
        from ..errors import WorkbenchError

        if region.columns is None or region.base is None:
            raise WorkbenchError("the region has no regressor: use an identification's region (ident.region(level))")
        self.region, self.cols, self.base = region, region.columns, region.base
        self.n = self.cols.robot.nv

    def tau(self, q, qd, qdd, beta):
        Y = self.cols.symbolic(ca.SX(q), ca.SX(qd), ca.SX(qdd), smooth=None)
        return ca.mtimes(Y[:, self.base.columns], ca.SX(beta))

    def g(self, q, beta):
        z = ca.SX.zeros(self.n)
        return self.tau(q, z, z, beta)

    def h(self, q, qd, beta):
        return self.tau(q, qd, ca.SX.zeros(self.n), beta)

    def M(self, q, beta):
        """``d tau / d qdd`` (symbolically: no gravity terms to cancel in interval arithmetic)."""
        a = ca.SX.sym("qdd_region_model", self.n)
        t = self.tau(q, ca.SX.zeros(self.n), a, beta)
        J = ca.jacobian(t, a)
        M = ca.substitute(J, a, ca.DM.zeros(self.n))
        return 0.5 * (M + M.T)
