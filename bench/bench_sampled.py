"""Benchmark: a sampled-data run against the continuous run of the same design (issue 19's goal).

10 s of the UR5 example (``derivations/examples/ur5_computed_torque.py``: computed torque +
Luenberger observer, 10 % heavier plant) at 1 kHz with the sensor model (17-bit encoders,
``noise_std = 1e-5`` rad, seed 0; RK4 step) against the same design's continuous
``wb.simulate`` (horizon 10 s), both after a first build in the same process (compiled C
cached), interleaved in ``REPEATS`` blocks, median of each, ratio side by side. Goal: the
sampled run <= 5x the continuous one, with the default plant integrator (CVODES Adams between
samples, the design's tolerances). The opt-in fixed-step plant (``plant_solver = "rk4"``, 4 RK4
steps per period, no error control) is timed in the same blocks, for information (no goal), with
its largest difference from the CVODES run. Recorded: whole-call wall times, the integration alone
(``summary["wall_time_s"]``), the sampled run's CVODES work (intervals, right-hand side
calls), a per-sample cost and the load averages before and after (the 2 cores are shared:
a load above the core count means other processes ran meanwhile; the wall times are then
upper bounds).

Run: ``python bench/bench_sampled.py [out_dir]``; ``run(out_dir)`` is the entry point used
by ``workbench bench``. Results: ``bench/results/sampled.json``.
"""
from __future__ import annotations

import importlib.util
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"
EXAMPLE = ROOT / "derivations" / "examples" / "ur5_computed_torque.py"
GOAL_RATIO = 5.0
HORIZON = 10.0
RATE = 1000.0
SENSOR = {"encoder_counts": 2**17, "noise_std": 1e-5, "seed": 0}
REPEATS = 5


def _load():
    try:
        return [round(float(x), 2) for x in os.getloadavg()]
    except OSError:
        return None


def run(out_dir):
    import workbench as wb

    out_dir = Path(out_dir)
    spec = importlib.util.spec_from_file_location("_wb_bench_sampled_ur5", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    d = mod.design()
    kw = {"horizon": HORIZON}
    skw = {"horizon": HORIZON, "sampling": {"rate": RATE, "method": "rk4"}, "sensor": dict(SENSOR)}
    load0 = _load()
    t0 = time.perf_counter()
    wb.simulate(d, **kw)
    first_cont = time.perf_counter() - t0
    t0 = time.perf_counter()
    s = wb.simulate(d, **skw)
    first_sampled = time.perf_counter() - t0
    rkw = {"horizon": HORIZON, "sampling": {"rate": RATE, "method": "rk4", "plant_solver": "rk4", "plant_substeps": 4},
           "sensor": dict(SENSOR)}
    wb.simulate(d, **rkw)  # compile the fixed-step plant
    cont, samp, cont_int, samp_int, fixed = [], [], [], [], []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        sf = wb.simulate(d, **rkw)
        fixed.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        rc = wb.simulate(d, **kw)
        cont.append(time.perf_counter() - t0)
        cont_int.append(rc.summary["wall_time_s"])
        t0 = time.perf_counter()
        s = wb.simulate(d, **skw)
        samp.append(time.perf_counter() - t0)
        samp_int.append(s.summary["wall_time_s"])
    tc, ts = float(np.median(cont)), float(np.median(samp))
    err = float(np.max(np.abs(s.x["q"] - rc.x["q"])))
    result = {
        "design": "ur5_computed_torque (computed torque + Luenberger observer)",
        "horizon_s": HORIZON,
        "rate_hz": RATE,
        "method": "rk4",
        "sensor": SENSOR,
        "plant_solver": s.summary["sampling"]["plant_solver"],
        "status": s.summary["status"],
        "n_samples": s.summary["n_samples"],
        "sampled_solver_stats": s.summary["solver_stats"],
        "continuous_solver_steps": rc.summary["solver_stats"].get("nsteps"),
        "first_call_s": {"continuous": first_cont, "sampled": first_sampled},
        "continuous_s": tc,
        "sampled_s": ts,
        "ratio": ts / tc,
        "goal_ratio": GOAL_RATIO,
        "goal_met": ts / tc <= GOAL_RATIO,
        "integration_alone_s": {"continuous": float(np.median(cont_int)), "sampled": float(np.median(samp_int)),
                                "ratio": float(np.median(samp_int) / np.median(cont_int))},
        "sampled_per_sample_us": ts / s.summary["n_samples"] * 1e6,
        "runs": {"continuous_s": cont, "sampled_s": samp, "fixed_step_plant_s": fixed},
        "fixed_step_plant": {"plant_solver": "rk4", "plant_substeps": 4, "sampled_s": float(np.median(fixed)),
                             "ratio": float(np.median(fixed)) / tc, "goal": None, "status": sf.summary["status"],
                             "max_abs_q_difference_vs_cvodes_rad": float(np.max(np.abs(sf.x["q"] - s.x["q"])))},
        "max_abs_q_difference_sampled_vs_continuous_rad": err,
        "load_average_before": load0,
        "load_average_after": _load(),
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
        "shared_machine_note": "load averages above the core count mean other processes shared the cores while "
                               "measuring: the wall times are then upper bounds (the ratio less so: interleaved)",
    }
    print(json.dumps({k: result[k] for k in ("continuous_s", "sampled_s", "ratio", "goal_met")}
                     | {"fixed_step_plant_ratio": result["fixed_step_plant"]["ratio"]}), flush=True)
    (out_dir / "sampled.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    from workbench.bench import run_into

    run_into(run, sys.argv[1] if len(sys.argv) > 1 else RESULTS)
