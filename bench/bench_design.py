"""Benchmark: a user's own design through the CLI (issue 10's goals), side by side in one run.

1. ``workbench simulate --design FILE`` for the two example designs (UR5 computed torque +
   Luenberger, panda PD + gravity), wall time of the whole command in a fresh compile cache
   (generate + gcc + integrate + figures). Goals: UR5 <= 15 s, panda <= 30 s.
2. Per-run cost after the first build: ``wb.simulate(design)`` again in the same process, and
   a ``wb.sweep`` of 20 runs after a warm-up sweep of 2 (its integrators built; ``worst=0``: no
   re-simulated worst runs), against the integration alone (the CVODES call, ``summary
   ["wall_time_s"]``). Goal: both <= 1.5x the integration time.
3. ``workbench simulate --scenario derivations/examples/ur5_thesis_controller.toml`` (the
   chapter-5 controller and CHGO on a UR5) in a fresh compile cache, whole command (issue 11's
   goal: <= 20 s).
4. ``workbench report --design FILE`` in a fresh compile cache, whole command (issue 18's goal:
   <= 20 s for a 6-DoF design with no claims): the UR5 computed-torque design without its claims
   (a design file whose ``design()`` is the example's), and the example itself with its two
   claims (no goal; the claims engine's time is its own). Recorded: wall time, the CPU time of
   the command and its children (gcc included; less sensitive to a shared machine than the wall
   time), the report's own ``timings.json`` sections, and the load averages before and after (the
   2 cores are shared: a load above the core count means other processes ran meanwhile).

Run: ``python bench/bench_design.py [out_dir]``; ``run(out_dir)`` is the entry point used by
``workbench bench``. Results: ``bench/results/design.json``.
"""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"
EXAMPLES = {"ur5_computed_torque": 15.0, "panda_pd_gravity": 30.0}
UR5_THESIS_GOAL_S = 20.0
DESIGN_REPORT_GOAL_S = 20.0
#: A 6-DoF design with no claims: the UR5 computed-torque example's design() alone.
NO_CLAIMS_DESIGN = '''# The UR5 computed-torque example's design, without its claims (bench_design).
import importlib.util

_spec = importlib.util.spec_from_file_location("_wb_bench_ur5_ct", {path!r})
_mod = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_mod)


def design():
    return _mod.design()
'''


def _load():
    try:
        return [round(float(x), 2) for x in os.getloadavg()]
    except OSError:
        return None


def _cli_time(design_file, cache, out, flag="--design"):
    env = dict(os.environ, MPLBACKEND="Agg", WORKBENCH_CACHE=str(cache))
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "workbench.cli", "simulate", flag, str(design_file), "--out", str(out)],
                       capture_output=True, text=True, env=env, timeout=1800)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"simulate {flag} {design_file.name} failed: {p.stderr.strip()[-300:]}")
    return wall


def _report_time(design_file, cache, out):
    """``workbench report --design FILE``: wall s, CPU s of the command and its children, timings.json."""
    import resource

    env = dict(os.environ, MPLBACKEND="Agg", WORKBENCH_CACHE=str(cache))
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    load0 = _load()
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "workbench.cli", "report", "--design", str(design_file), "--out", str(out)],
                       capture_output=True, text=True, env=env, timeout=3600)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise RuntimeError(f"report --design {design_file.name} failed: {p.stderr.strip()[-300:]}")
    timings = json.loads((Path(out) / "timings.json").read_text())
    return {"cli_report_fresh_cache_s": wall,
            "cpu_s": (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime),
            "report_total_seconds": timings.get("total_seconds"), "report_sections_s": timings.get("sections"),
            "load_average_before": load0, "load_average_after": _load()}


def _design_reports():
    ex = ROOT / "derivations" / "examples" / "ur5_computed_torque.py"
    rows = {}
    with tempfile.TemporaryDirectory(prefix="bench-design-report-") as tmp:
        f = Path(tmp) / "ur5_computed_torque_no_claims.py"
        f.write_text(NO_CLAIMS_DESIGN.format(path=str(ex)))
        for name, design_file, goal in (("ur5_computed_torque_no_claims", f, DESIGN_REPORT_GOAL_S),
                                        ("ur5_computed_torque_with_claims", ex, None)):
            r = _report_time(design_file, Path(tmp) / name / "cache", Path(tmp) / name / "report")
            r["goal_s"] = goal
            if goal is not None:
                r["goal_met"] = r["cli_report_fresh_cache_s"] <= goal
            ncpu = os.cpu_count() or 1
            r["machine_shared_while_measuring"] = bool(r["load_average_before"] and r["load_average_after"] and max(
                r["load_average_before"][0], r["load_average_after"][0]) > ncpu)
            rows[name] = r
            print(name, json.dumps(r), flush=True)
    return rows


def _per_run(design_file, repeats=5):
    import workbench as wb

    d = wb.load_design(design_file)
    wb.simulate(d)  # build + compile once
    runs, integ = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = wb.simulate(d)
        runs.append(time.perf_counter() - t0)
        integ.append(r.summary["wall_time_s"])
    out = {"simulate_per_run_s": float(np.median(runs)), "integration_s": float(np.median(integ))}
    out["simulate_ratio"] = out["simulate_per_run_s"] / out["integration_s"]
    try:
        n = 20
        k = d.robot.model.njoints - 1
        wb.sweep(d, samples={"plant.theta": np.full((2, k), 0.1)}, workers=1, worst=0, progress=False)  # warm: integrators
        t0 = time.perf_counter()
        res = wb.sweep(d, samples={"plant.theta": np.full((n, k), 0.1)}, workers=1, worst=0, progress=False)
        wall = time.perf_counter() - t0
        ok = res.table["status"].eq("ok").sum() if "status" in res.table else n
        out.update({"sweep_runs": n, "sweep_ok": int(ok), "sweep_per_run_s": wall / n,
                    "sweep_ratio": wall / n / out["integration_s"]})
    except Exception as exc:  # report, do not hide: the sweep route is optional here
        out["sweep_error"] = f"{type(exc).__name__}: {exc}"
    return out


def run(out_dir=RESULTS):
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    load0 = _load()
    rows = {}
    for name, goal in EXAMPLES.items():
        f = ROOT / "derivations" / "examples" / f"{name}.py"
        with tempfile.TemporaryDirectory(prefix="bench-design-") as tmp:
            wall = _cli_time(f, Path(tmp) / "cache", Path(tmp) / "out")
            os.environ["WORKBENCH_CACHE"] = str(Path(tmp) / "cache")
            try:
                per = _per_run(f)
            finally:
                os.environ.pop("WORKBENCH_CACHE", None)
        rows[name] = {"cli_simulate_fresh_cache_s": wall, "goal_s": goal, "goal_met": wall <= goal, **per,
                      "per_run_goal_ratio": 1.5, "per_run_goal_met": per["simulate_ratio"] <= 1.5 and per.get("sweep_ratio", 0.0) <= 1.5}
        print(name, json.dumps(rows[name]), flush=True)
    # issue 11's goal: the chapter-5 controller + CHGO on a UR5 through the CLI, compile included
    scen = ROOT / "derivations" / "examples" / "ur5_thesis_controller.toml"
    with tempfile.TemporaryDirectory(prefix="bench-design-") as tmp:
        wall = _cli_time(scen, Path(tmp) / "cache", Path(tmp) / "out", flag="--scenario")
    scenario_rows = {"ur5_thesis_controller": {"cli_simulate_fresh_cache_s": wall, "goal_s": UR5_THESIS_GOAL_S,
                                               "goal_met": wall <= UR5_THESIS_GOAL_S}}
    print("ur5_thesis_controller", json.dumps(scenario_rows["ur5_thesis_controller"]), flush=True)
    report_rows = _design_reports()  # issue 18's goal: workbench report --design
    result = {
        "benchmark": "design",
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                    "cpus": os.cpu_count()},
        "what": "workbench simulate --design (fresh compile cache, whole command) and the per-run cost after "
                "the first build against the integration alone; workbench report --design (fresh compile cache, whole command)",
        "designs": rows,
        "scenarios": scenario_rows,
        "design_reports": report_rows,
        "load_average_before": load0,
        "load_average_after": _load(),
        "shared_machine_note": "load averages above the core count mean other processes shared the cores while measuring: "
                               "the wall times are then upper bounds; cpu_s (the command and its children) is the work done",
    }
    (out_dir / "design.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    from workbench.cli.bench import run_into

    run_into(run, sys.argv[1] if len(sys.argv) > 1 else RESULTS)
