"""Checks of a closed loop before it is run or compiled."""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import WorkbenchError

__all__ = ["check_nominal_mass_matrix"]


def check_nominal_mass_matrix(design, cl, grid, p, *, samples=101):
    """Refuse a robot whose nominal ``M`` is singular on the reference (checked on samples of the
    reference's positions over the horizon: smallest eigenvalue ``<= 1e-12 * max(1, largest)``)."""
    key = (float(grid[0]), float(grid[-1]), np.asarray(p, dtype=float).tobytes())
    done = cl.cached("mass_checked", set)
    if key in done:  # the same reference and horizon were checked for this closed loop
        return
    ts = np.linspace(grid[0], grid[-1], min(samples, len(grid)))
    N = len(ts)
    outs = cl.outputs.map(N)(ca.DM(ts).T, ca.DM.zeros(cl.nx, N), ca.repmat(ca.DM(p), 1, N))
    qr = np.array(outs[cl.outputs.name_out().index("qr")])
    Mf = design.robot.symbolic().M
    Ms = np.array(Mf.map(N)(ca.DM(qr)))
    n = cl.n
    for k in range(N):
        Mk = Ms[:, k * n : (k + 1) * n]
        ev = np.linalg.eigvalsh(0.5 * (Mk + Mk.T))
        if not np.all(np.isfinite(ev)) or ev[0] <= 1e-12 * max(1.0, ev[-1]):
            raise WorkbenchError(
                f"design {design.name}: the nominal mass matrix M(q) of robot '{design.robot.name}' is singular on the "
                f"reference at t = {ts[k]:.4g} s (smallest eigenvalue {ev[0]:.3g}); check the URDF's inertias"
            )
    done.add(key)

