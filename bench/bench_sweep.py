"""Benchmark: sweeps of ch5-chgo-case4 (15 s, CHGO L4 = 1 + 100^4, force from 5 s).

All measured side by side in one run, one JSON file ``sweep.json`` (+ ``sweep_cost_model.png``):

1. ``per_run``: the cost of one run inside :func:`workbench.sim.sweep.sweep` (serial, ``R = 120``
   runs of ``plant.theta ~ U(-0.2, 0.4)``) against the integration alone (the reused CVODES
   integrators on the compiled C right-hand side, same draws), measured in interleaved blocks of
   30 runs (integration alone, then a sweep of the same 30 draws; ratio of the sums), against
   :func:`workbench.sim.simulation.integrate` (a fresh integrator per call, what ``simulate`` does)
   and against one ``scipy.integrate.solve_ivp`` LSODA run on the independent numpy right-hand
   side of ``bench_closed_loop.py`` (same tolerances, the break at the force onset).
   Goals: sweep / integration <= 1.2, LSODA / sweep >= 20.
2. ``big``: ``WB_BENCH_SWEEP_RUNS`` (default 10,000) runs on local worker processes (2 here).
   Goal <= 120 s on 2 cores.
3. ``dask``: the same ``M`` runs (default 1200, about 10 s on one worker: long enough that the
   fixed cost of one submission and gather, a few tenths of a second, does not hide the scaling)
   on a ``dask.distributed.LocalCluster`` with 1, then 2 worker processes (workers warmed up:
   the design is built once per worker), speed-up (goal >= 1.7), and the scheduler's per-task
   overhead (no-op tasks).
4. ``cost_model``: a 1e6-run study over N Dask workers from the measured per-run cost ``c`` and
   per-task overhead ``o`` (chunks of ``k`` runs, one build ``b`` per worker)::

       T(N) = b + max(1e6 c / N, (1e6 / k) o)

The machine's load average is recorded before and after: the 2 cores are shared, so ratios
measured in one run are what to read, not absolute times.

Run: ``python bench/bench_sweep.py [out_dir]``; ``run(out_dir)`` is the ``workbench bench`` entry.
"""
from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
SCENARIO = "ch5-chgo-case4"
R_PER_RUN = 120
M_DASK = int(os.environ.get("WB_BENCH_SWEEP_DASK_RUNS", 1200))
BIG = int(os.environ.get("WB_BENCH_SWEEP_RUNS", 10000))
STUDY = 1_000_000
CHUNK = 64


def _load():
    try:
        return [float(x) for x in os.getloadavg()]
    except OSError:
        return None


def _numpy_closed_loop():
    from workbench.cli.bench import load_bench_module

    return load_bench_module("bench_closed_loop.py")


def _per_run(design):
    import workbench as wb
    from workbench.sim.simulation import integrate
    from workbench.sim.sweep import runner_for

    runner = runner_for(design)
    cl = runner.cl
    rng = np.random.default_rng(0)
    th = rng.uniform(-0.2, 0.4, size=(R_PER_RUN, 2))
    p0 = design.parameter_values()
    x0 = design.initial_state(p=p0)
    sl = cl.param_slices()["plant.theta"]
    runner.integrate(x0, p0)  # warm: integrators built
    wb.sweep(design, samples={"plant.theta": th[:2]}, workers=1, worst=0, progress=False)  # warm (outputs compiled, maps built)
    # interleaved blocks: the integration alone of B draws, then a sweep of the same B draws, so that
    # a change of the machine's load hits both sides alike
    B = 30
    t_int, t_blocks_int, t_blocks_sweep, rows = [], [], [], []
    for k0 in range(0, R_PER_RUN, B):
        blk = th[k0 : k0 + B]
        tb = time.perf_counter()
        for th_k in blk:
            p = p0.copy()
            p[sl] = th_k
            t0 = time.perf_counter()
            runner.integrate(x0, p)
            t_int.append(time.perf_counter() - t0)
        t_blocks_int.append(time.perf_counter() - tb)
        t0 = time.perf_counter()
        res = wb.sweep(design, samples={"plant.theta": blk}, workers=1, worst=0, progress=False)
        t_blocks_sweep.append(time.perf_counter() - t0)
        assert (res.table["status"] == "ok").all()
        rows.append(res.table)
    t_fresh = []
    grid, breaks = runner.grid(p0)
    for k in range(min(10, R_PER_RUN)):
        p = p0.copy()
        p[sl] = th[k]
        t0 = time.perf_counter()
        integrate(runner.rhs, x0, p, grid, breaks=breaks, solver=runner.solver)
        t_fresh.append(time.perf_counter() - t0)
    t_sweep = sum(t_blocks_sweep) / R_PER_RUN
    import pandas as pd

    res_table = pd.concat(rows, ignore_index=True)
    in_loop = float(res_table["wall_s"].median())
    # one LSODA run of the same closed loop on the numpy rhs (nominal theta = 0.2)
    bcl = _numpy_closed_loop()
    f = bcl.NumpyClosedLoop(cl, p0)
    t_on = float(p0[cl.param_slices()["disturbance.t_on"]][0])
    lsoda = bcl._scipy("LSODA", f, x0, t_on, design.horizon)
    lsoda.pop("x_final", None)
    integ = float(np.median(t_int))
    return {
        "runs": R_PER_RUN,
        "integration_alone_s": {"median": integ, "min": float(np.min(t_int)), "mean": float(np.mean(t_int))},
        "simulation_integrate_fresh_integrator_s": float(np.median(t_fresh)),
        "sweep_per_run_s": t_sweep,
        "sweep_run_in_loop_median_s": in_loop,
        "sweep_over_integration": sum(t_blocks_sweep) / sum(t_blocks_int),  # interleaved blocks, sum against sum
        "blocks": {"runs_per_block": B, "integration_s": t_blocks_int, "sweep_s": t_blocks_sweep,
                   "median_block_ratio": float(np.median(np.array(t_blocks_sweep) / np.array(t_blocks_int)))},
        "scipy_lsoda_one_run": lsoda,
        "lsoda_over_sweep_per_run": lsoda["wall_s"] / t_sweep,
        "goals": {"sweep_over_integration <=": 1.2, "lsoda_over_sweep_per_run >=": 20},
    }


def _big(design, runs):
    import workbench as wb

    t0 = time.perf_counter()
    res = wb.sweep(design, samples={"plant.theta": "uniform(-0.2, 0.4)"}, n=runs, seed=1, worst=0, progress=False)
    wall = time.perf_counter() - t0
    return {"runs": runs, "workers": res.info["workers"], "mode": res.info["mode"], "wall_s": wall,
            "failed": res.info["failed"], "mean_run_wall_s_in_workers": float(res.table["wall_s"].mean()),
            "goal_wall_s <=": 120.0 if runs == 10000 else None}


def _dask(design):
    import workbench as wb
    from dask.distributed import Client, LocalCluster

    out = {"runs": M_DASK}
    for nw in (1, 2):
        with LocalCluster(n_workers=nw, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
                Client(cluster) as client:
            wb.sweep(design, samples={"plant.theta": "uniform(-0.2, 0.4)"}, n=4 * nw, seed=3, client=client, worst=0, progress=False)
            t0 = time.perf_counter()
            res = wb.sweep(design, samples={"plant.theta": "uniform(-0.2, 0.4)"}, n=M_DASK, seed=2, client=client, worst=0, progress=False)
            out[f"workers_{nw}_wall_s"] = time.perf_counter() - t0
            assert res.info["failed"] == 0
            if nw == 2:
                K = 400
                t0 = time.perf_counter()
                futs = client.map(_noop, range(K), pure=False)
                client.gather(futs)
                out["scheduler_overhead_per_task_s"] = (time.perf_counter() - t0) / K
    out["speedup_2_over_1"] = out["workers_1_wall_s"] / out["workers_2_wall_s"]
    out["goal_speedup >="] = 1.7
    return out


def _noop(i):
    return i


def _cost_model(c, o, b, out_dir):
    Ns = [1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024, 4096]
    rows = []
    for N in Ns:
        compute = STUDY * c / N
        sched = (STUDY / CHUNK) * o
        rows.append({"workers": N, "compute_s": compute, "scheduler_s": sched, "total_s": b + max(compute, sched)})
    fig_path = None
    try:
        from workbench.sim.figures import pyplot as _plt

        plt = _plt()
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.loglog(Ns, [r["total_s"] / 3600 for r in rows], "o-", label="T(N) = b + max(c 1e6/N, o 1e6/k)")
        ax.loglog(Ns, [r["compute_s"] / 3600 for r in rows], "--", label=f"compute c 1e6/N (c = {c * 1e3:.1f} ms)")
        ax.axhline(rows[0]["scheduler_s"] / 3600, color="C3", ls=":", label=f"scheduler floor (o = {o * 1e3:.2f} ms/task, k = {CHUNK})")
        ax.set_xlabel("Dask workers N")
        ax.set_ylabel("wall time of 1e6 runs (h)")
        ax.set_title(f"{SCENARIO}: 1e6-run study, measured c and o", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig_path = Path(out_dir) / "sweep_cost_model.png"
        fig.savefig(fig_path, dpi=110)
        plt.close(fig)
    except Exception as exc:  # the figure is optional; the numbers are the result
        fig_path = f"not drawn: {exc}"
    n_star = STUDY * c / ((STUDY / CHUNK) * o)
    return {"study_runs": STUDY, "per_run_s": c, "per_task_overhead_s": o, "chunk_runs": CHUNK, "build_per_worker_s": b,
            "formula": "T(N) = b + max(runs c / N, (runs / k) o)", "table": rows,
            "workers_where_scheduler_dominates": n_star,
            "figure": fig_path.name if isinstance(fig_path, Path) else fig_path}


def run(out_dir=RESULTS):
    from workbench.sim.sweep_plan import as_design as _as_design

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    load0 = _load()
    t0 = time.perf_counter()
    design = _as_design(SCENARIO)
    design.closed_loop()
    from workbench.sim.sweep import runner_for

    runner_for(design)  # compile (cached) once
    build = time.perf_counter() - t0
    per = _per_run(design)
    dask = _dask(design)
    big = _big(design, BIG)
    model = _cost_model(per["sweep_per_run_s"], dask["scheduler_overhead_per_task_s"], build, out_dir)
    load1 = _load()
    result = {
        "benchmark": "sweep",
        "scenario": SCENARIO,
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
        "load_average_before": load0,
        "load_average_after": load1,
        "machine_shared_while_measuring": bool(load0 and load1 and max(load0[0], load1[0]) > (os.cpu_count() or 1)),
        "shared_machine_note": "load averages above the core count mean other processes shared the cores while measuring: "
                               "read the ratios measured side by side, not the absolute times",
        "design_build_s": build,
        "per_run": per,
        "big": big,
        "dask": dask,
        "cost_model": model,
        "summary": {
            "sweep_over_integration": per["sweep_over_integration"],
            "lsoda_over_sweep_per_run": per["lsoda_over_sweep_per_run"],
            f"{BIG}_runs_wall_s": big["wall_s"],
            "dask_speedup_2_over_1": dask["speedup_2_over_1"],
            "study_1e6_hours_at_64_workers": next(r["total_s"] for r in model["table"] if r["workers"] == 64) / 3600,
        },
    }
    (out_dir / "sweep.json").write_text(json.dumps(result, indent=2, default=str) + "\n")
    return result


if __name__ == "__main__":
    from workbench.cli.bench import run_into

    res = run_into(run, sys.argv[1] if len(sys.argv) > 1 else RESULTS)
    print(json.dumps(res["summary"], indent=2))
