"""Benchmark: the 15 s chapter-5 case-4 closed loop, CVODES + generated C vs scipy.

Two parts, one JSON file ``closed_loop.json``:

1. ``case4``: the scenario ``ch5-chgo-case4`` (thesis CHGO, L4 = 1 + 100^4, external
   force from 5 s, q(0) = [0.5, 0]) integrated by

   * ``cvodes_c``: :func:`workbench.sim.simulation.integrate` on the compiled C right-hand side
     (BDF, Newton with the generated exact Jacobian), one call per force segment;
   * ``cvodes_vm``: the same on the CasADi SX virtual machine;
   * ``scipy_lsoda`` and ``scipy_radau``: ``scipy.integrate.solve_ivp`` on an independent
     *numpy* right-hand side of the same closed loop (Pinocchio's CRBA / RNEA / Coriolis
     matrix / frame Jacobian for the 20 % heavier plant and the nominal model, the
     controller (5.4)-(5.11) and the observer (5.28)-(5.29) written in numpy), finite-
     difference Jacobian, the same tolerances and the same break at the force onset.

   Final states are compared against ``cvodes_c`` (max relative difference); a run whose
   final state disagrees is flagged ``"agrees": false``.

2. ``stiffness``: the same scenario over 2 s with ``L4`` = 1e4 ... 1e8: steps, right-hand-side
   evaluations and wall time of CVODES (C) and of scipy Radau / LSODA (numpy rhs), and of
   the explicit RK45 at L4 = 1e4 only (its steps grow like L4: the stiffness).

Run: ``python bench/bench_closed_loop.py [out_dir]``; ``run(out_dir)`` is the entry point
for ``workbench bench``.
"""
from __future__ import annotations

import copy
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
SCENARIO = "ch5-chgo-case4"
RTOL, ATOL = 1e-7, 1e-9
AGREE_TOL = 1e-4
L4_SWEEP = (1e4, 1e5, 1e6, 1e7, 1e8)
SWEEP_HORIZON = 2.0
RK45_MAX_L4 = 1e4  # explicit RK45 only where it finishes in seconds


# ---------------------------------------------------------------------------
class NumpyClosedLoop:
    """The chapter-5 closed loop (chgo observer) in numpy + Pinocchio, from the equations."""

    def __init__(self, cl, p):
        import pinocchio as pin

        self.pin = pin
        self.robot = cl.robot
        self.n = cl.n
        self.sl = cl.state_slices()
        ps = {k: p[s] for k, s in cl.param_slices().items()}
        self.ps = ps
        self.nom = cl.robot.model
        self.true = copy.deepcopy(self.nom)
        th = ps["plant.theta"]
        for b in (1, 2):
            inertia = self.true.inertias[b]
            self.true.inertias[b] = pin.Inertia(inertia.mass * (1 + th[b - 1]), inertia.lever, inertia.inertia * (1 + th[b - 1]))
        self.unit = []  # nominal models with +1 kg on body j: Phi columns (h linear in the masses)
        for j in (1, 2):
            m = copy.deepcopy(self.nom)
            inertia = m.inertias[j]
            m.inertias[j] = pin.Inertia(inertia.mass + 1.0, inertia.lever, inertia.inertia * (inertia.mass + 1.0) / inertia.mass)
            self.unit.append(m)
        self.datas = {id(m): m.createData() for m in [self.nom, self.true, *self.unit]}
        self.nfev = 0

    def _M(self, m, q):
        M = self.pin.crba(m, self.datas[id(m)], q)
        return np.triu(M) + np.triu(M, 1).T

    def _h(self, m, q, v):
        return self.pin.rnea(m, self.datas[id(m)], q, v, np.zeros(self.n))

    def _J(self, q):
        pin, m = self.pin, self.nom
        d = self.datas[id(m)]
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        return pin.getFrameJacobian(m, d, self.robot.tip_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]

    def __call__(self, t, x):
        self.nfev += 1
        ps, sl, n = self.ps, self.sl, self.n
        q, qd, x1, x2 = x[sl["q"]], x[sl["qd"]], x[sl["qhat"]], x[sl["qdhat"]]
        ahat, etahat, Th = x[sl["ahat"]][0], x[sl["etahat"]][0], x[sl["Thetahat"]]
        A, w, ph, off = (ps[f"reference.{k}"] for k in ("amplitude", "omega", "phase", "offset"))
        qr = off + A * np.sin(w * t + ph)
        qrd = A * w * np.cos(w * t + ph)
        qrdd = -A * w**2 * np.sin(w * t + ph)
        Fa, Fph, Fw, Fon = (ps[f"disturbance.{k}"] for k in ("amplitude", "phase", "omega", "t_on"))
        F = Fa * np.sin(Fw * (t - Fon[0]) + Fph) if t >= Fon[0] else np.zeros(3)
        K, Lam = np.diag(ps["controller.K"]), np.diag(ps["controller.Lambda"])
        delta, sigma = ps["controller.delta"][0], ps["controller.sigma"][0]
        ga, ge, Gam = ps["controller.gamma_a"][0], ps["controller.gamma_eta"][0], np.diag(ps["controller.Gamma"])
        # controller (5.4)-(5.11) on the estimates
        e, ed = qr - x1, qrd - x2
        S, Sr = ed + Lam @ e, qrdd + Lam @ ed
        M0, h0 = self._M(self.nom, x1), self._h(self.nom, x1, x2)
        C = self.pin.computeCoriolisMatrix(self.nom, self.datas[id(self.nom)], x1, x2)
        M0d = C + C.T
        J = self._J(x1)
        Phi = np.column_stack([self._h(m, x1, x2) - h0 for m in self.unit])
        d3 = delta * np.exp(-sigma * t) / 3
        nS, nSr, JS = np.linalg.norm(S), np.linalg.norm(Sr), J @ S
        nJS = np.linalg.norm(JS)
        ta1 = ahat * S * (0.5 + ahat / (nS * ahat + d3) + ahat * (Sr @ Sr) / (nSr * nS * ahat + d3))
        ta2 = Phi @ Th + etahat**2 * (J.T @ JS) / (nJS * etahat + d3)
        tau = h0 + M0 @ Sr + (0.5 * M0d + K) @ S + ta1 + ta2
        # plant (5.1)
        Jq = self._J(q)
        qdd = np.linalg.solve(self._M(self.true, q), tau + Jq.T @ F - self._h(self.true, q, qd))
        # observer (5.28)-(5.29)
        L1, L2, L3, L4 = (ps[f"observer.{k}"][0] for k in ("L1", "L2", "L3", "L4"))
        acc = np.linalg.solve(M0, tau - h0)
        x1d = x2 + L1 * (q - x1) + L2 * (qd - x2)
        x2d = acc + L3 * (q - x1) + L4 * (qd - x2)
        return np.concatenate(
            [qd, qdd, x1d, x2d, [ga * ((nSr + 1) * nS + 0.5 * S @ S)], [ge * nJS], Gam @ Phi.T @ S]
        )


def _scipy(method, f, x0, t_on, T):
    from scipy.integrate import solve_ivp

    segs = [(0.0, t_on), (t_on, T)] if 0 < t_on < T else [(0.0, T)]
    x, nfev, njev, nsteps = np.asarray(x0, float), 0, 0, 0
    t0 = time.perf_counter()
    for a, b in segs:
        sol = solve_ivp(f, (a, b), x, method=method, rtol=RTOL, atol=ATOL)
        if not sol.success:
            return {"success": False, "message": sol.message, "wall_s": time.perf_counter() - t0}
        x = sol.y[:, -1]
        nfev += sol.nfev
        njev += sol.njev
        nsteps += len(sol.t) - 1
    return {"success": True, "wall_s": time.perf_counter() - t0, "nfev": int(nfev), "njev": int(njev),
            "nsteps": int(nsteps), "x_final": x.tolist()}


def _cvodes(rhs, x0, p, t_on, T):
    from workbench.sim.simulation import integrate

    grid = np.array(sorted({0.0, T} | ({t_on} if 0 < t_on < T else set())))
    t0 = time.perf_counter()
    X, st = integrate(rhs, x0, p, grid, breaks=[t_on] if 0 < t_on < T else [], solver={"abstol": ATOL, "reltol": RTOL})
    return {"success": True, "wall_s": time.perf_counter() - t0, "nsteps": int(st["nsteps"]), "nfev": int(st["nfevals"]),
            "njev": int(st["n_call_jacF"]), "x_final": X[-1].tolist()}


def _setup(L4=None):
    from workbench.loop import scenarios as scn
    from workbench.loop.designs import design_from_scenario

    d = design_from_scenario(scn.validate(scn.load_scenario(SCENARIO)))
    cl = d.closed_loop()
    p = d.parameter_values()
    x0 = d.initial_state(p=p)
    if L4 is not None:
        p = p.copy()
        p[cl.param_slices()["observer.L4"]] = L4
    return cl, p, x0, float(d.horizon), float(p[cl.param_slices()["disturbance.t_on"]][0])


def _check_numpy_rhs(cl, p, x0, t_on, seed=7):
    """The numpy rhs must equal the CasADi rhs (x0 and seeded random states, before/after t_on)."""
    f = NumpyClosedLoop(cl, p)
    rng = np.random.default_rng(seed)
    worst = 0.0
    for k in range(6):
        x = x0 if k == 0 else x0 + 0.3 * rng.normal(size=x0.size)
        t = [0.0, 1.0, t_on + 0.7][k % 3]
        a, b = f(t, x), np.array(cl.rhs(t, x, p)).ravel()
        worst = max(worst, float(np.max(np.abs(a - b) / (1 + np.abs(b)))))
    if worst > 1e-8:
        raise RuntimeError(f"numpy rhs disagrees with the CasADi rhs (max rel diff {worst:.2e}, seed {seed})")
    return worst


def _rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b) / (1 + np.abs(b))))


def run(out_dir=RESULTS):
    from workbench.sim.simulation import rhs_backend

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cl, p, x0, T, t_on = _setup()
    rhs_c, backend = rhs_backend(cl.rhs)
    check = _check_numpy_rhs(cl, p, x0, t_on)
    case = {"numpy_rhs_check_max_rel_diff": check, "scenario": SCENARIO, "horizon": T, "t_on": t_on, "rtol": RTOL, "atol": ATOL, "runs": {}}
    ref = _cvodes(rhs_c, x0, p, t_on, T)
    case["runs"][f"cvodes_{backend}"] = ref
    case["runs"]["cvodes_vm"] = _cvodes(cl.rhs, x0, p, t_on, T)
    for method in ("LSODA", "Radau"):
        f = NumpyClosedLoop(cl, p)
        case["runs"][f"scipy_{method.lower()}"] = _scipy(method, f, x0, t_on, T)
    for name, r in case["runs"].items():
        if r.get("success"):
            r["max_rel_diff_final_vs_cvodes"] = _rel(r["x_final"], ref["x_final"])
            r["agrees"] = r["max_rel_diff_final_vs_cvodes"] < AGREE_TOL
    sweep = []
    for L4 in L4_SWEEP:
        cl2, p2, x02, _, _ = _setup(L4)
        row = {"L4": L4, "horizon": SWEEP_HORIZON}
        row["cvodes"] = _cvodes(rhs_c, x02, p2, t_on, SWEEP_HORIZON)
        for method in ("Radau", "LSODA"):
            row[method.lower()] = _scipy(method, NumpyClosedLoop(cl2, p2), x02, t_on, SWEEP_HORIZON)
        if L4 <= RK45_MAX_L4:  # explicit reference: its step count grows ~ L4 (stability limit)
            row["rk45"] = _scipy("RK45", NumpyClosedLoop(cl2, p2), x02, t_on, SWEEP_HORIZON)
        for k in ("cvodes", "radau", "lsoda", "rk45"):
            if k in row:
                row[k].pop("x_final", None)
        sweep.append(row)
    result = {
        "benchmark": "closed_loop",
        "backend": backend,
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "processor": platform.processor(),
        "case4": case,
        "stiffness": sweep,
        "agree_tol": AGREE_TOL,
    }
    (out_dir / "closed_loop.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    from workbench.cli.bench import run_into

    res = run_into(run, sys.argv[1] if len(sys.argv) > 1 else RESULTS)
    for nm, r in res["case4"]["runs"].items():
        print(f"{nm:14s} wall {r['wall_s']:.3f} s steps {r.get('nsteps')} nfev {r.get('nfev')} "
              f"diff {r.get('max_rel_diff_final_vs_cvodes', float('nan')):.2e}")
    for row in res["stiffness"]:
        print(f"L4={row['L4']:.0e}: " + ", ".join(f"{k} {row[k].get('nsteps')} steps {row[k]['wall_s']:.3f} s"
                                               for k in ("cvodes", "radau", "lsoda", "rk45") if k in row))
