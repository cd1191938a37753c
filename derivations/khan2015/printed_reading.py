r"""The printed reading of (5.5), ``Sr = qdd + Lambda edot``, simulated where it can be.

Printed, (5.5) puts the plant's acceleration ``qdd`` in ``Sr``; (5.6)-(5.9) then make ``tau``
depend on ``qdd``, which depends on ``tau`` through the plant: an algebraic loop. Two readings
of where the controller gets ``qdd`` are implementable, and each is computed here, case by case,
with the scenario's own values (``derivations/khan2015/scenarios``):

``measured``
    The controller is given the plant's true acceleration (an ideal accelerometer). The closed
    loop is the semi-explicit DAE

    .. math::

        \dot x = f(t, x, p \oplus z), \qquad 0 = z - \ddot q(t, x, p \oplus z)

    where ``z`` is the acceleration fed to (5.5): the chapter's closed loop built by the
    workbench with a reference component whose ``qrdd`` output is the parameter ``acc``
    (:func:`acc_reference`; ``qrdd`` enters the robust adaptive law only through ``Sr``), and
    ``acc = z``. IDAS integrates it (BDF, consistent initial ``z`` by its own Newton iteration).
    It is well posed where the loop Jacobian :math:`I - \partial \ddot q / \partial z` is
    non-singular.

``estimated``
    The controller uses the observer's acceleration estimate :math:`\dot{\hat x}_2` of (5.29).
    Then ``M0(qhat) z`` in (5.6) meets ``M0(qhat)^{-1} tau`` in (5.29): the linear parts cancel
    and the loop Jacobian :math:`I - \partial \dot{\hat x}_2 / \partial z` keeps only the
    ``tau_a1`` term (5.7), rank at most 1. Its singular values are sampled along the case's run
    (reading ``qdd_r``); a smallest singular value at round-off level means the loop has no
    unique solution, so no simulation of this reading exists.

:func:`printed_reading` returns both per case with the evidence (singular values, the IDAS run's
peak torque and velocity estimation error against the figure's values, or IDAS's failure).

Run: ``python derivations/khan2015/printed_reading.py [CASE ...]``.
"""
from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

import workbench as wb

__all__ = ["acc_reference", "printed_reading", "loop_jacobians"]

HERE = Path(__file__).resolve().parent
#: Points of the case's run where the loop Jacobians are evaluated.
SAMPLES = 61


def acc_reference():
    """``qr = offset + A sin(omega t + phi)``, ``qrd`` its derivative, and ``qrdd = acc`` (a
    parameter): the sinusoid of the scenarios with its acceleration replaced by an input."""
    sin = wb.references.sinusoid()

    def law(c):
        A, w, ph, off = c.p["amplitude"], c.p["omega"], c.p["phase"], c.p["offset"]
        arg = w * c.t + ph
        return off + A * ca.sin(arg), A * w * ca.cos(arg), c.p["acc"]

    params = dict(sin.params)
    params["acc"] = wb.Param(0.0, size="n", doc="the acceleration fed to Sr (5.5)")
    return wb.Reference("sinusoid_acc_input", law, params=params, doc="qr = offset + A sin(omega t + phi), qrdd = acc")


def _reproduction():
    """:mod:`.reproduction` (also when this file runs as a script)."""
    if __package__:
        from . import reproduction

        return reproduction
    from workbench.io.files import load_module

    return load_module(HERE / "reproduction.py")


def _design(case):
    from workbench.sim.sweep_plan import as_design as _as_design

    return _as_design(HERE / "scenarios" / f"{case}.toml")


class _Loop:
    """The case's closed loop with ``acc`` as the algebraic variable ``z`` (one SX graph)."""

    def __init__(self, design):
        self.base_rhs, self.p_base = design.closed_loop().rhs, design.parameter_values()
        self.design = design.with_changes(reference=acc_reference())
        self.cl = cl = self.design.closed_loop()
        self.p = self.design.parameter_values()
        n = cl.n
        self.acc = cl.param_slices()["reference.acc"]
        ss = cl.state_slices()
        t, x, z, p = ca.SX.sym("t"), ca.SX.sym("x", cl.nx), ca.SX.sym("z", n), ca.SX.sym("p", cl.np)
        pz = ca.vertcat(p[: self.acc.start], z, p[self.acc.stop :])
        xdot = cl.rhs(t, x, pz)
        self.alg = {"measured": z - xdot[ss["qd"]], "estimated": z - xdot[ss["qdhat"]]}
        self.sym = (t, x, z, p)
        self.xdot = xdot
        self.jac = {k: ca.Function(f"loop_jacobian_{k}", [t, x, z, p], [ca.jacobian(a, z)], ["t", "x", "z", "p"], ["J"])
                    for k, a in self.alg.items()}
        outs = cl.outputs(t, x, pz)
        names = cl.outputs.name_out()
        self.outputs = ca.Function("outputs_acc", [t, x, z, p], [outs[names.index("tau")], outs[names.index("qdhat")]],
                                   ["t", "x", "z", "p"], ["tau", "qdhat"])


def loop_jacobians(loop, t, X, Z=None):
    """Singular values of both readings' loop Jacobians at the states ``X`` (rows) and times ``t``."""
    out = {}
    for k, f in loop.jac.items():
        sv = []
        for i in range(len(t)):
            z = np.zeros(loop.cl.n) if Z is None else Z[i]
            J = np.array(f(t[i], X[i], z, loop.p))
            sv.append(np.linalg.svd(J, compute_uv=False))
        sv = np.array(sv)
        out[k] = {"sv_min": float(sv[:, -1].min()), "sv_min_max": float(sv[:, -1].max()), "sv_max": float(sv[:, 0].max()),
                  "points": int(len(t))}
    return out


def _consistent_z(loop, t0, x0, guess=None, starts=20, seed=0):
    """The acceleration solving the loop at ``(t0, x0)``: ``0 = z - qdd(t0, x0, p + z)``.

    Least squares (``scipy.optimize.least_squares``, trust region with the exact Jacobian) from
    ``guess`` (default: the ``qdd`` of the ``qdd_r`` loop there), then from ``starts`` seeded
    random points. Raises
    RuntimeError with the smallest residual found when no start solves it (evidence that
    no consistent acceleration was found, not a proof that none exists).
    """
    from scipy.optimize import least_squares

    t, x, z, p = loop.sym
    g = ca.Function("loop_residual", [z, t, x, p], [loop.alg["measured"]], ["z", "t", "x", "p"], ["r"])
    jg = ca.Function("loop_residual_jac", [z, t, x, p], [ca.jacobian(loop.alg["measured"], z)], ["z", "t", "x", "p"], ["J"])

    def res(v):
        return np.array(g(v, t0, x0, loop.p)).ravel()

    def ok(v):
        return np.all(np.isfinite(v)) and np.abs(res(v)).max() <= 1e-9 * max(1.0, np.abs(v).max())

    if guess is None:
        guess = np.array(loop.base_rhs(t0, x0, loop.p_base)).ravel()[loop.cl.state_slices()["qd"]]  # qdd of the qdd_r loop
    rng = np.random.default_rng(seed)
    best = None
    for s in [guess] + [rng.normal(0.0, 10 ** rng.uniform(0, 4), loop.cl.n) for _ in range(starts)]:
        r = least_squares(res, s, jac=lambda v: np.array(jg(v, t0, x0, loop.p)), xtol=1e-15, ftol=1e-15, gtol=1e-15)
        if ok(r.x):
            return r.x
        if best is None or r.cost < best.cost:
            best = r
    raise RuntimeError(f"no consistent acceleration at t = {t0:g} s: least squares from {starts + 1} "
                       f"seeded starts (seed {seed}) leave a residual of at least {np.abs(best.fun).max():.3g} m/s^2")


def _simulate_measured(loop, grid, x0):
    """IDAS over ``grid`` (segments cut at the loop's breaks); ``(X, Z, stats)`` or raises RuntimeError."""
    from workbench.sim.simulation import rhs_backend

    t, x, z, p = loop.sym
    nx = loop.cl.nx
    w = ca.vertcat(x, z)
    F = ca.Function("printed_dae", [t, w, p], [ca.vertcat(loop.xdot, loop.alg["measured"])], ["t", "w", "p"], ["f"])
    Fc, _ = rhs_backend(F)  # generated C with its Jacobian (the CasADi VM if no compiler)
    tm, xm, zm, pm = ca.MX.sym("t"), ca.MX.sym("x", nx), ca.MX.sym("z", loop.cl.n), ca.MX.sym("p", loop.cl.np)
    fm = Fc(tm, ca.vertcat(xm, zm), pm)
    dae = {"t": tm, "x": xm, "z": zm, "p": pm, "ode": fm[:nx], "alg": fm[nx:]}
    s = loop.design.solver_options()
    opts = {"abstol": float(s["abstol"]), "reltol": float(s["reltol"]), "max_num_steps": int(s["max_num_steps"]),
            "disable_internal_warnings": True, "calc_ic": False}  # z(0) from _consistent_z
    T = loop.design.horizon
    breaks = [b for b in loop.cl.breaks(loop.p) if 0 < b < T]
    cuts = [0] + [int(np.searchsorted(grid, b)) for b in breaks] + [len(grid) - 1]
    X = np.empty((len(grid), loop.cl.nx))
    Z = np.empty((len(grid), loop.cl.n))
    X[0] = x0
    steps = 0
    zk = None
    for a, b in zip(cuts[:-1], cuts[1:]):
        # a consistent acceleration at every segment start (the force steps at a break)
        zk = _consistent_z(loop, float(grid[a]), X[a], guess=zk)
        if a == 0:
            Z[0] = zk
        F = ca.integrator("printed_5_5", "idas", dae, float(grid[a]), [float(v) for v in grid[a + 1 : b + 1]], opts)
        try:
            r = F(x0=X[a], z0=zk, p=loop.p)
        except RuntimeError as exc:
            m = re.search(r"(IDA[A-Za-z]* returned \"?[A-Z_]+)", str(exc))
            raise RuntimeError(f"IDAS failed on [{grid[a]:g}, {grid[b]:g}] s ({m.group(1) if m else 'error'})") from None
        X[a + 1 : b + 1] = np.array(r["xf"]).T
        Z[a + 1 : b + 1] = np.array(r["zf"]).T
        zk = Z[b]
        steps += int(F.stats().get("nsteps", 0))
        if not np.all(np.isfinite(X[a + 1 : b + 1])):
            raise RuntimeError(f"non-finite states after t = {grid[a]:.4g} s")
    # re-evaluated directly: the loop's residual z - qdd(x, z) on the whole output grid
    t, x, z, p = loop.sym
    g = ca.Function("loop_residual", [t, x, z, p], [loop.alg["measured"]], ["t", "x", "z", "p"], ["r"])
    N = len(grid)
    r = np.array(g.map(N)(ca.DM(grid).T, ca.DM(X).T, ca.DM(Z).T, ca.repmat(ca.DM(loop.p), 1, N)))
    resid = float(np.abs(r).max())
    return X, Z, {"nsteps": steps, "segments": len(cuts) - 1, "max_loop_residual": resid}


def printed_reading(cases=None, *, targets=None, tol=None, simulate=True):
    """Both implementable readings of the printed (5.5), per case (module docstring).

    Returns
    -------
    dict
        ``{case: {"estimated": {...}, "measured": {...}}}`` with the loop Jacobians' singular
        values, and for ``measured`` the IDAS run's ``status``, ``peak_tau`` (N m), ``vel_err``
        (``max |qd - qdhat|``, rad/s) and whether they match the figure (``targets``, ``tol``:
        :data:`.reproduction.TARGETS`, :data:`.reproduction.TORQUE_TOL`). ``simulate=False``:
        only the loop Jacobians and the consistent acceleration at ``t = 0`` (no IDAS run).
    """
    rp = _reproduction()
    targets = targets or rp.TARGETS
    tol = rp.TORQUE_TOL if tol is None else tol
    out = {}
    for case in cases or list(targets):
        t0 = time.perf_counter()
        base = _design(case)
        res = wb.simulate(base)  # the qdd_r reading: the states where the loop Jacobians are sampled
        idx = np.linspace(0, len(res.t) - 1, SAMPLES).round().astype(int)
        X = np.hstack([res.x[k] for k, _ in base.closed_loop().state_layout])
        loop = _Loop(base)
        qrdd = res.x["qrdd"] if "qrdd" in res.x else None
        jac = loop_jacobians(loop, res.t[idx], X[idx], None if qrdd is None else qrdd[idx])
        entry = {"estimated": {"loop_jacobian": jac["estimated"]},
                 "measured": {"loop_jacobian_on_qdd_r_run": jac["measured"]}}
        eps = np.finfo(float).eps
        singular = jac["estimated"]["sv_min_max"] <= 1e3 * eps * max(1.0, jac["estimated"]["sv_max"])
        entry["estimated"]["verdict"] = ("singular at every sampled state: no unique acceleration, not simulable"
                                         if singular else "non-singular at the sampled states")
        grid = base.grid()
        x0 = base.initial_state(p=base.parameter_values())
        m = entry["measured"]
        try:
            if not simulate:
                _consistent_z(loop, float(grid[0]), x0)
                m.update({"status": "not simulated (quick)", "reproduces": None})
                entry["wall_s"] = time.perf_counter() - t0
                out[case] = entry
                continue
            Xm, Zm, stats = _simulate_measured(loop, grid, x0)
            o = loop.outputs.map(len(grid))(ca.DM(grid).T, ca.DM(Xm).T, ca.DM(Zm).T, ca.repmat(ca.DM(loop.p), 1, len(grid)))
            tau, qdhat = np.array(o[0]).T, np.array(o[1]).T
            qd = Xm[:, loop.cl.state_slices()["qd"]]
            pk, ve = float(np.abs(tau).max()), float(np.abs(qd - qdhat).max())
            tgt = targets[case]
            m.update({"status": "ok", "peak_tau": pk, "vel_err": ve, "solver": {"method": "idas BDF", **stats},
                      "max_loop_residual": stats["max_loop_residual"],
                      "torque_ok": bool(abs(pk - tgt["peak_tau"]) <= tol * tgt["peak_tau"]),
                      "vel_ok": bool(tgt["vel_err"] is None or tgt["vel_err"][0] <= ve <= tgt["vel_err"][1]),
                      "loop_jacobian": loop_jacobians(loop, grid[idx], Xm[idx], Zm[idx])["measured"]})
            m["reproduces"] = m["torque_ok"] and m["vel_ok"]
        except RuntimeError as exc:
            msg = (str(exc).strip().splitlines() or ["IDAS failed"])[-1][:240]
            m.update({"status": msg, "reproduces": False})
        entry["wall_s"] = time.perf_counter() - t0
        out[case] = entry
    return out


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    res = printed_reading(argv or None)
    print(json.dumps(res, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
