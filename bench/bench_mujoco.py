"""Benchmark: the design's controller_step on MuJoCo's physics against MuJoCo's stepping alone (issue 20's goal).

10 s of the panda example (``derivations/examples/panda_pd_gravity.py``: PD + gravity on a quintic
move) at 1 kHz control (``sampling.method = "rk4"``) on MuJoCo at 2 kHz physics (``timestep =
0.5 ms``, the default integrator ``implicitfast``): ``wb.simulate(design, plant="mujoco", ...)``,
against MuJoCo's stepping alone on the same model (the run's true model, from the same initial
state): ``mj_step`` called 20000 times in a Python loop, and, for information, one
``mj_step(m, d, 20000)`` call (the stepping in C). Interleaved in ``REPEATS`` blocks after a first
build in the same process, median of each, ratios side by side. The overhead being measured is
the controller call and the data exchange: the goal (<= 2x) is on the run's loop (``summary
["wall_time_s"]``: sensor, controller_step, actuator and the physics, every sample) against the
Python ``mj_step`` loop; the whole call (the check, the model copy, the output signals on the grid
and the summary) and the ratio against the C stepping are recorded beside it. Load averages before
and after (2 shared cores: above 2, other processes ran meanwhile).

Run: ``python bench/bench_mujoco.py [out_dir]``; ``run(out_dir)`` is the entry point used by
``workbench bench``. Results: ``bench/results/mujoco.json``.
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
EXAMPLE = ROOT / "derivations" / "examples" / "panda_pd_gravity.py"
GOAL_RATIO = 2.0
HORIZON = 10.0
RATE = 1000.0
TIMESTEP = 0.0005
REPEATS = 5


def _load():
    try:
        return [round(float(x), 2) for x in os.getloadavg()]
    except OSError:
        return None


def run(out_dir):
    import mujoco

    import workbench as wb
    from workbench.sim.mujoco_plant import mujoco_model, resolve_options

    out_dir = Path(out_dir)
    d = wb.load_design(EXAMPLE)  # the example design file, as `--design FILE` reads it
    kw = {"horizon": HORIZON, "sampling": {"rate": RATE, "method": "rk4"}, "plant": "mujoco", "mujoco": {"timestep": TIMESTEP}}
    load0 = _load()
    t0 = time.perf_counter()
    res = wb.simulate(d, **kw)
    first = time.perf_counter() - t0
    from workbench.sim.sampled import resolve_settings

    s = resolve_settings(d, sampling=kw["sampling"])
    plant = mujoco_model(d.robot)
    opts = resolve_options(d, kw["mujoco"], s)
    nsteps = int(round(HORIZON / TIMESTEP))
    x0 = d.initial_state()

    def fresh():
        m = plant.true_model(None, None, opts)
        dd = mujoco.MjData(m)
        plant.to_qpos(x0[: d.robot.nq], dd.qpos)
        mujoco.mj_forward(m, dd)
        return m, dd

    whole, loop, py_step, c_step = [], [], [], []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        r = wb.simulate(d, **kw)
        whole.append(time.perf_counter() - t0)
        loop.append(r.summary["wall_time_s"])
        m, dd = fresh()
        step = mujoco.mj_step
        t0 = time.perf_counter()
        for _ in range(nsteps):
            step(m, dd)
        py_step.append(time.perf_counter() - t0)
        m, dd = fresh()
        t0 = time.perf_counter()
        mujoco.mj_step(m, dd, nsteps)
        c_step.append(time.perf_counter() - t0)
    med = lambda a: float(np.median(a))  # noqa: E731
    tl, tw, tp, tc = med(loop), med(whole), med(py_step), med(c_step)
    pr = r.parameters["plant"]
    result = {
        "design": "panda_pd_gravity (PD + gravity, quintic move)",
        "horizon_s": HORIZON,
        "rate_hz": RATE,
        "method": "rk4",
        "mujoco": {"version": pr["mujoco_version"], "timestep": pr["timestep"], "integrator": pr["integrator"],
                   "physics_steps": nsteps, "loop": pr["loop"]},
        "status": r.summary["status"],
        "n_samples": r.summary["n_samples"],
        "peak_abs_tau": r.summary["peak_abs_tau"],
        "first_call_s": first,
        "run_loop_s": tl,
        "mj_step_python_loop_s": tp,
        "ratio": tl / tp,
        "goal_ratio": GOAL_RATIO,
        "goal_met": tl / tp <= GOAL_RATIO,
        "whole_call_s": tw,
        "whole_call_ratio": tw / tp,
        "mj_step_c_s": tc,
        "ratio_vs_c_stepping": tl / tc,
        "overhead_per_sample_us": (tl - tc) / r.summary["n_samples"] * 1e6,
        "mj_step_us": tc / nsteps * 1e6,
        "runs": {"run_loop_s": loop, "whole_call_s": whole, "mj_step_python_loop_s": py_step, "mj_step_c_s": c_step},
        "load_average_before": load0,
        "load_average_after": _load(),
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
        "shared_machine_note": "load averages above the core count mean other processes shared the cores while "
                               "measuring: the wall times are then upper bounds (the ratio less so: interleaved)",
    }
    result["summary"] = {k: result[k] for k in ("run_loop_s", "mj_step_python_loop_s", "ratio", "goal_ratio", "goal_met",
                                                "whole_call_ratio", "ratio_vs_c_stepping")}
    print(json.dumps(result["summary"]), flush=True)
    (out_dir / "mujoco.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    from workbench.cli.bench import run_into

    run_into(run, sys.argv[1] if len(sys.argv) > 1 else RESULTS)
