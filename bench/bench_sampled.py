"""Benchmark: a sampled-data run against the continuous run of the same design (issue 19's goal).

10 s of the UR5 example (``derivations/examples/ur5_computed_torque.py``: computed torque +
Luenberger observer, 10 % heavier plant) at 1 kHz with the sensor model (17-bit encoders,
``noise_std = 1e-5`` rad, seed 0; RK4 step) against the same design's continuous
``wb.simulate`` (horizon 10 s), both after a first build in the same process (compiled C
cached), interleaved in ``REPEATS`` blocks, median of each, ratio side by side, for each plant
integrator: ``"adams"`` (CVODES restarted at every sample, from the Python loop, asked for by
name), ``"dopri5"`` (the default since issue 28: the whole loop in one compiled call, the plant by Dormand-Prince 5(4) with error
control to the design's tolerances: :mod:`workbench.sim.sampled_loop`) and ``"rk4"`` (4 fixed RK4
steps per period from the Python loop, no error control). Goal: the sampled run <= 5x the
continuous one. Recorded beside it: CasADi's CVODES cost per restart on the smallest ODE
(the floor under any CVODES sampled run: ``cvodes_floor_ratio``), the integration alone
(``summary["wall_time_s"]``), each run's solver work, a per-sample cost, the largest differences
between the solvers, and the load averages before and after (the 2 cores are shared: a load above
the core count means other processes ran meanwhile; the wall times are then upper bounds).

Run: ``python bench/bench_sampled.py [out_dir]``; ``run(out_dir)`` is the entry point used
by ``workbench bench``. Results: ``bench/results/sampled.json``.
"""
from __future__ import annotations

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


def _cvodes_floor_us(n=2000):
    """CasADi's CVODES per restart on the smallest ODE (xdot = -x over one period, Adams,
    functional iteration, the design's tolerances): the floor under every CVODES sampled run."""
    import casadi as ca

    x, p = ca.MX.sym("x"), ca.MX.sym("p")
    opts = {"linear_multistep_method": "adams", "nonlinear_solver_iteration": "functional", "abstol": 1e-9,
            "reltol": 1e-7, "step0": 1e-3}
    integ = ca.integrator("floor", "cvodes", {"x": x, "p": p, "ode": -p * x}, 0.0, [1.0 / RATE], opts)
    xx, pp, xf = np.array([1.0]), np.array([1.0]), np.zeros(1)
    b, r = integ.buffer()
    b.set_arg(0, memoryview(xx))
    b.set_arg(2, memoryview(pp))
    b.set_res(0, memoryview(xf))
    r()
    t0 = time.perf_counter()
    for _ in range(n):
        r()
    return (time.perf_counter() - t0) / n * 1e6


def run(out_dir):
    import workbench as wb
    from workbench.sim.sampled_settings import DEFAULTS

    out_dir = Path(out_dir)
    d = wb.load_design(EXAMPLE)  # the example design file, as `--design FILE` reads it
    kw = {"horizon": HORIZON}

    def skw(**extra):
        return {"horizon": HORIZON, "sampling": {"rate": RATE, "method": "rk4", **extra}, "sensor": dict(SENSOR)}

    variants = {"adams": skw(plant_solver="adams"), "dopri5": skw(plant_solver="dopri5"), "rk4": skw(plant_solver="rk4", plant_substeps=4)}
    load0 = _load()
    first = {}
    t0 = time.perf_counter()
    wb.simulate(d, **kw)
    first["continuous"] = time.perf_counter() - t0
    for name, v in variants.items():  # first calls: compile and cache
        t0 = time.perf_counter()
        wb.simulate(d, **v)
        first[name] = time.perf_counter() - t0
    times = {name: [] for name in ("continuous", *variants)}
    alone = {name: [] for name in times}
    last = {}
    for _ in range(REPEATS):  # interleaved blocks
        for name in times:
            t0 = time.perf_counter()
            r = wb.simulate(d, **(kw if name == "continuous" else variants[name]))
            times[name].append(time.perf_counter() - t0)
            alone[name].append(r.summary["wall_time_s"])
            last[name] = r
    med = {k: float(np.median(v)) for k, v in times.items()}
    tc = med["continuous"]
    rc, ra = last["continuous"], last["adams"]
    solvers = {}
    for name in variants:
        r = last[name]
        solvers[name] = {
            "sampled_s": med[name], "ratio": med[name] / tc, "status": r.summary["status"],
            "integration_alone_ratio": float(np.median(alone[name]) / np.median(alone["continuous"])),
            "per_sample_us": med[name] / r.summary["n_samples"] * 1e6,
            "solver_stats": r.summary["solver_stats"], "method": r.parameters["solver"]["method"],
            "max_abs_q_difference_vs_continuous_rad": float(np.max(np.abs(r.x["q"] - rc.x["q"]))),
            "max_abs_q_difference_vs_adams_rad": float(np.max(np.abs(r.x["q"] - ra.x["q"]))),
        }
    floor = _cvodes_floor_us()
    result = {
        "design": "ur5_computed_torque (computed torque + Luenberger observer)",
        "horizon_s": HORIZON,
        "rate_hz": RATE,
        "method": "rk4",
        "sensor": SENSOR,
        "n_samples": ra.summary["n_samples"],
        "continuous_s": tc,
        "continuous_solver_steps": rc.summary["solver_stats"].get("nsteps"),
        "goal_ratio": GOAL_RATIO,
        "ratio_dopri5_compiled_loop": solvers["dopri5"]["ratio"],
        "goal_met_dopri5_compiled_loop": solvers["dopri5"]["ratio"] <= GOAL_RATIO,
        "ratio_adams_cvodes": solvers["adams"]["ratio"],
        "goal_met_adams_cvodes": solvers["adams"]["ratio"] <= GOAL_RATIO,
        "default_plant_solver": DEFAULTS["plant_solver"],
        "ratio_rk4_fixed_step": solvers["rk4"]["ratio"],
        "cvodes_restart_floor_us": floor,
        "cvodes_floor_ratio": floor * ra.summary["n_samples"] * 1e-6 / tc,
        "plant_solvers": solvers,
        "first_call_s": first,
        "runs_s": times,
        "load_average_before": load0,
        "load_average_after": _load(),
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
        "notes": ("dopri5 is the default plant solver; adams and bdf are CVODES restarted at every sample; cvodes_restart_floor_us is CasADi's "
                  "CVODES on xdot = -x over one period, so a CVODES sampled run costs at least cvodes_floor_ratio times "
                  "the continuous run. dopri5 runs the whole loop in one compiled call (workbench.sim.sampled_loop), the "
                  "plant error controlled to the design's tolerances; rk4 is the fixed-step plant from Python, no error "
                  "control. With 17-bit quantization a difference of 1e-9 rad can move a reading by one count, so the "
                  "solvers' trajectories differ by more than their tolerances (the loop is discontinuous in the state)."),
        "shared_machine_note": "load averages above the core count mean other processes shared the cores while "
                               "measuring: the wall times are then upper bounds (the ratio less so: interleaved)",
    }
    print(json.dumps({k: result[k] for k in ("continuous_s", "ratio_dopri5_compiled_loop", "ratio_adams_cvodes",
                                             "ratio_rk4_fixed_step", "cvodes_floor_ratio")}), flush=True)
    (out_dir / "sampled.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    from workbench.cli.bench import run_into

    run_into(run, sys.argv[1] if len(sys.argv) > 1 else RESULTS)
