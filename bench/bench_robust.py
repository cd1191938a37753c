"""Benchmark: robust verdicts over an identified region (issue 30).

The UR5 identified from a MuJoCo log of a seeded truth (as ``bench_identify.py``, seed 0: 52 base
parameters), its 95 % region, and a PD + gravity design (horizon :data:`HORIZON`):

- **sweep**: :data:`DRAWS` robots drawn from the region (``wb.sweep(design, uncertainty=region,
  samples=N)``), serially, beside the same number of runs over the scalar uncertainty
  (``samples={"plant.theta": "uniform(-0.2, 0.2)"}``), in interleaved blocks of 100 in this
  process (both see the same load): wall time per run of each, and the draws' own cost
  (consistent robots: null-space or projection);
- **claim**: ``g_2(q; beta) <= bound`` over a box of ``q_2`` and ``q_3`` and the whole 52-dimensional
  ellipsoid (:mod:`workbench.claims.region`), beside the same claim over the ellipsoid's bounding
  box (a domain variable with that box and no region): time and verdict of each.

Load averages are recorded (2 shared cores).

Run: ``python bench/bench_robust.py [out_dir]`` or ``workbench bench --only robust``.
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
DRAWS = int(os.environ.get("WB_BENCH_ROBUST_DRAWS", "1000"))
HORIZON = 1.0
DRIVE = {"armature": [0.5, 0.5, 0.3, 0.05, 0.05, 0.05], "damping": [2.0, 2.0, 1.5, 0.3, 0.3, 0.3],
         "frictionloss": [3.0, 3.0, 2.0, 0.5, 0.5, 0.5]}


def _load():
    try:
        return list(os.getloadavg())
    except OSError:
        return None


def run(out_dir):
    import casadi as ca

    import workbench as wb
    from workbench.claims import Domain, Inequality
    from workbench.ident import synthetic
    from workbench.ident.draws import draw

    out_dir = Path(out_dir)
    load0 = _load()
    ur5 = wb.load_robot("ur5")
    ex = wb.excitation(ur5, periods=2, seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        true = wb.load_robot(synthetic.perturbed_urdf(ur5, Path(tmp) / "true.urdf", seed=0))
        D = synthetic.mujoco_log(ur5, true, ex, DRIVE, seed=10)
    ident = wb.identify(ur5, D)
    region = ident.region(0.95)
    design = wb.Design(ur5, wb.controllers.pd_gravity(Kp=200.0, Kd=30.0), horizon=HORIZON, name="ur5_pd")
    design_r = design.with_changes(uncertainty=region)
    t0 = time.perf_counter()
    dr = draw(region, DRAWS, seed=1)
    t_draws = time.perf_counter() - t0
    kw = dict(workers=1, worst=0, progress=False)
    wb.sweep(design_r, uncertainty=region, samples=2, seed=0, **kw)  # warm-up: build and compile both once
    wb.sweep(design, samples={"plant.theta": "uniform(-0.2, 0.2)"}, n=2, seed=0, **kw)
    t_region = t_scalar = 0.0
    failed = [0, 0]
    block = min(100, DRAWS)
    for k in range(DRAWS // block):  # interleaved blocks: both sweeps see the same load
        t0 = time.perf_counter()
        a = wb.sweep(design_r, uncertainty=region, samples=block, seed=1 + k, **kw)
        t_region += time.perf_counter() - t0
        t0 = time.perf_counter()
        b = wb.sweep(design, samples={"plant.theta": "uniform(-0.2, 0.2)"}, n=block, seed=1 + k, **kw)
        t_scalar += time.perf_counter() - t0
        failed[0] += int(a.info["failed"])
        failed[1] += int(b.info["failed"])
    runs = block * (DRAWS // block)
    sweep = {"draws": runs, "block": block, "horizon_s": HORIZON, "region_sweep_s": t_region, "scalar_sweep_s": t_scalar,
             "region_per_run_ms": 1e3 * t_region / runs, "scalar_per_run_ms": 1e3 * t_scalar / runs,
             "ratio_region_over_scalar": t_region / t_scalar, "draws_alone_s": t_draws,
             "draws_per_robot_ms": 1e3 * t_draws / DRAWS, "region_info": dr.info(), "failed": failed,
             "note": "the region sweep's time includes drawing its robots (draws_per_robot_ms of it)"}
    print(json.dumps({k: v for k, v in sweep.items() if k != "region_info"}), flush=True)

    def claim(over_region, bound):
        d = Domain("UR5, q2 and q3 in a box")
        q2 = d.var("q2", 1, -1.0, -0.5)
        q3 = d.var("q3", 1, 0.5, 1.0)
        if over_region:
            beta = d.region("beta", region)
        else:
            lo, hi = region.bounding_box()
            beta = d.var("beta", len(region.centre), lo, hi)
        q = ca.vertcat(0.0, q2, q3, 0.3, 0.2, 0.1)
        g = region.dynamics().g(q, beta)[1]
        t0 = time.perf_counter()
        v = Inequality(f"bench/g2/{'region' if over_region else 'box'}", "g_2 <= bound", g, bound, d).evaluate()
        return v, time.perf_counter() - t0

    # the bound: the largest g_2 found over the region (exact per q), plus 1 %
    dd = Domain("probe")
    beta = dd.region("beta", region)
    grid = [(a_, b_) for a_ in np.linspace(-1, -0.5, 11) for b_ in np.linspace(0.5, 1, 11)]
    sup = -np.inf
    for a_, b_ in grid:
        g = region.dynamics().g(ca.DM([0.0, a_, b_, 0.3, 0.2, 0.1]), beta)[1]
        c = np.asarray(ca.Function("c", [beta], [ca.jacobian(g, beta)])(region.centre)).ravel()
        g0 = float(ca.Function("g", [beta], [g])(region.centre))
        sup = max(sup, region.support(c) + g0 - c @ region.centre)
    bound = sup + 0.01 * abs(sup)
    vr, tr = claim(True, bound)
    vb, tb = claim(False, bound)
    claims = {"parameters": len(region.centre), "bound": bound, "sampled_sup": sup,
              "region": {"verdict": vr.label, "method": vr.method, "s": tr},
              "bounding_box": {"verdict": vb.label, "method": vb.method, "s": tb,
                               "not_proven": str(vb.evidence.get("not_proven", ""))[:200]}}
    print(json.dumps(claims), flush=True)
    summary = {"region sweep, ms per run (1 s UR5 PD + gravity, draws included)": sweep["region_per_run_ms"],
               "scalar-uncertainty sweep, ms per run": sweep["scalar_per_run_ms"],
               "region / scalar time per run": sweep["ratio_region_over_scalar"],
               "consistent robot per draw, ms": sweep["draws_per_robot_ms"],
               "draws rejected (no consistent robot), share": sweep["region_info"]["rejected_share"],
               "draws projected (Clarabel), share": sweep["region_info"]["projected_share"],
               f"claim over the {claims['parameters']}-dimensional region, s ({claims['region']['verdict']})": claims["region"]["s"],
               f"same claim over its bounding box, s ({claims['bounding_box']['verdict']})": claims["bounding_box"]["s"]}
    result = {"robot": "ur5", "summary": summary, "sweep": sweep, "claim": claims, "load_average_before": load0, "load_average_after": _load(),
              "machine": {"cpus": os.cpu_count()}}
    (out_dir / "robust.json").write_text(json.dumps(result, indent=2, default=float) + "\n")
    return result


if __name__ == "__main__":
    from workbench.cli.bench import run_into

    run_into(run, sys.argv[1] if len(sys.argv) > 1 else RESULTS)
