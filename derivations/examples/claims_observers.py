"""Claims of the library's observers: linearised error dynamics Hurwitz at the default gains.

The observers are the library's own (``observers.luenberger()``, ``observers.high_gain()``),
built through :func:`workbench.loop.closed_loop.build_closed_loop`; their ``observer_fn``
``(t, y, tau, z, p) -> z_dot`` is differentiated symbolically in ``z = (qhat, qdhat)``. The
estimation error ``z - x`` obeys, to first order at ``z = x`` (``y = q``),

.. math::  \\dot{\\tilde x} = A(q, \\dot q, \\tau)\\,\\tilde x,\\qquad A = \\partial \\dot z / \\partial z\\,|_{z = x},

and each claim computes ``max Re eig(A)`` at seeded operating points (``q`` in ``[-pi, pi]^n``,
``qd`` in ``[-2, 2]^n``, ``tau = g(q) + u``, ``u`` in ``[-5, 5]^n``) plus the rest point
``q = qd = 0``; the claim holds when the largest is negative (evidence: the worst point and
its eigenvalues). This is evidence at those points, not a proof for every state.

Run: ``workbench check --source derivations/examples/claims_observers.py``.
"""
import os

import casadi as ca
import numpy as np

import workbench as wb
from workbench.claims import Cond, Condition, Domain
from workbench.loop.closed_loop import build_closed_loop
from workbench.components import controllers, observers

ROBOT = os.environ.get("WB_CLAIMS_ROBOT", "thesis-arm")
SAMPLES = 200

__all__ = ["claims", "linearised_error_spectrum", "linearised_error_matrices", "spectrum_of"]


def linearised_error_spectrum(robot, observer, samples=SAMPLES, seed=0, points=None):
    """``(max Re eig(A), evidence)`` over seeded operating points (module docstring).

    ``points``: optional list of ``(q, qd, tau)`` to add (e.g. along a design's reference).
    """
    return spectrum_of(*linearised_error_matrices(robot, observer, samples, seed, points), seed=seed)


def spectrum_of(mats, pts, seed=0):
    """``(max Re eig, evidence)`` of the matrices ``mats`` at the operating points ``pts``."""
    worst, wpt, weig = -np.inf, None, None
    for Am, (q, qd, u) in zip(mats, pts):
        ev = np.linalg.eigvals(Am)
        m = float(np.max(ev.real))
        if m > worst:
            worst, wpt, weig = m, (q, qd, u), ev
    return worst, {"operating_points": len(pts), "seed": seed,
                   "worst_point": {"q": [float(v) for v in wpt[0]], "qd": [float(v) for v in wpt[1]],
                                   "tau": [float(v) for v in wpt[2]]},
                   "worst_eigenvalues": sorted(f"{v.real:.6g}{v.imag:+.6g}j" for v in weig)}


def linearised_error_matrices(robot, observer, samples=SAMPLES, seed=0, points=None):
    """``(matrices, points)``: ``A = d zdot / d z`` (doubles) at the seeded operating points
    (module docstring) and at ``points``; the exact Hurwitz test reads these doubles as
    the rationals they are."""
    import pinocchio as pin

    cl = build_closed_loop(robot, controllers.pd_gravity(), observer=observer)
    p = cl.block_vector("observer")
    n, nq = robot.nv, robot.nq
    y, tau = ca.SX.sym("y", nq), ca.SX.sym("tau", n)
    z = ca.SX.sym("z", nq + n)
    zdot = cl.observer_fn(0, y, tau, z, p)[0]
    # tangent coordinates of qhat: z = (integrate(y, dq), qd + dv)
    dq, dv = ca.SX.sym("dq", n), ca.SX.sym("dv", n)
    qh = y + dq if nq == n else _retract(robot, y, dq)
    xi = ca.vertcat(qh, z[nq:] + dv)
    zd = ca.substitute(zdot, z, xi)
    # error rate in tangent coordinates (nq == nv: the state itself)
    A = ca.jacobian(zd if nq == n else _to_tangent(robot, y, zd), ca.vertcat(dq, dv))
    fA = ca.Function("A", [y, z, tau, dq, dv], [ca.substitute(A, ca.vertcat(dq, dv), ca.DM.zeros(2 * n))])
    rng = np.random.default_rng(seed)
    model = robot.model
    data = model.createData()
    pts = [(pin.neutral(model), np.zeros(n), pin.computeGeneralizedGravity(model, data, pin.neutral(model)))]
    for _ in range(samples):
        q = pin.integrate(model, pin.neutral(model), rng.uniform(-np.pi, np.pi, n))
        pts.append((q, rng.uniform(-2, 2, n), pin.computeGeneralizedGravity(model, data, q) + rng.uniform(-5, 5, n)))
    pts += list(points or [])
    mats = [np.asarray(fA(q, np.concatenate([q, qd]), u, np.zeros(n), np.zeros(n))) for q, qd, u in pts]
    return mats, pts


def _retract(robot, y, dq):
    """``integrate(y, dq)`` (SX) for continuous joints stored as (cos, sin)."""
    kin = robot.symbolic().kinematics
    out = []
    for j in kin.joints:
        a = y[j.idx_q: j.idx_q + j.nq]
        d = dq[j.idx_v]
        if j.kind == "continuous":
            out += [a[0] * ca.cos(d) - a[1] * ca.sin(d), a[1] * ca.cos(d) + a[0] * ca.sin(d)]
        else:
            out.append(a[0] + d)
    return ca.vertcat(*out)


def _to_tangent(robot, y, zd):
    """The rate ``zd`` (nq + nv) in tangent coordinates at ``y`` (continuous: -s c' + c s')."""
    kin = robot.symbolic().kinematics
    nq = robot.nq
    out = []
    for j in kin.joints:
        if j.kind == "continuous":
            c, s = y[j.idx_q], y[j.idx_q + 1]
            out.append(-s * zd[j.idx_q] + c * zd[j.idx_q + 1])
        else:
            out.append(zd[j.idx_q])
    return ca.vertcat(*out, zd[nq:])


def claims():
    robot = wb.load_robot(ROBOT)
    out = []
    for name, obs in (("luenberger", observers.luenberger()), ("high_gain", observers.high_gain())):
        d = Domain(f"{ROBOT}: {SAMPLES} seeded operating points + rest; {name} default gains")
        mats, pts = linearised_error_matrices(robot, obs)
        out.append(Condition(
            f"{name}/linearised-Hurwitz", "the linearised estimation-error dynamics are Hurwitz at the default gains",
            [Cond("max Re eig(dz'/dz) < 0", (lambda m=mats, p=pts: spectrum_of(m, p)), "<", 0.0, hurwitz=mats)], d,
            reading="A = d zdot / d z at z = x (y = q), decided exactly at each seeded point (not a proof for every state)"))
    return out
