"""Benchmark: ``workbench simulate`` as a user runs it, against the integration inside it (issue 28).

The UR5 example (``derivations/examples/ur5_computed_torque.py``: computed torque + Luenberger
observer, 10 % heavier plant, 5 s) through the command line, each run a fresh interpreter
(``python -m workbench.cli simulate --design FILE --out DIR``), warm: the compiled C is in the
cache (a first run, not counted, fills it) and Python's bytecode cache is on (in a temporary
``PYTHONPYCACHEPREFIX``, as an installed package has its ``.pyc`` files). ``REPEATS`` interleaved
blocks of the two modes, the median of each, side by side:

* ``figures``: the full output (``trajectory.csv``, ``summary.json`` and the five PNG figures);
* ``no_figures``: ``--no-figures``, the data only (matplotlib is not imported).

Recorded: the wall time of each run (``time workbench simulate``), its CPU time (user + sys of
the child, less sensitive to the other processes on the shared cores), the integration alone
(``summary["wall_time_s"]`` of the same run), the ratios CLI / integration, the goal (the full
run <= ``GOAL_S`` s wall), and one run of each mode under ``cProfile``: the cumulative seconds of
its stages (start-up imports, loading the design, building the closed loop, the compiled-code
lookup, the integration, the data files, matplotlib's import, the figures), the profiler's
overhead included. Load averages before and after: a load above the core count means other
processes shared the cores, and the wall times are then upper bounds (the CPU times less so).

Run: ``python bench/bench_cli.py [out_dir]``; ``run(out_dir)`` is the entry point used by
``workbench bench``. Results: ``bench/results/cli.json``.
"""
from __future__ import annotations

import json
import os
import platform
import pstats
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"
EXAMPLE = ROOT / "derivations" / "examples" / "ur5_computed_torque.py"
GOAL_S = 2.0
REPEATS = 5
MODES = {"figures": [], "no_figures": ["--no-figures"]}

#: Stages of a run in the profile: name -> (file suffix, function name) whose cumulative time it is.
STAGES = {
    "load_design": ("loop/designs.py", "load_design"),
    "simulate_design": ("sim/simulation.py", "simulate_design"),
    "build_closed_loop": ("loop/closed_loop.py", "build_closed_loop"),
    "compiled_lookup": ("sim/integrate.py", "rhs_backend"),
    "integrate": ("sim/integrate.py", "integrate"),
    "write_result": ("sim/results.py", "write_result"),
    "matplotlib_import": ("sim/figures.py", "pyplot"),
    "figures": ("sim/figures.py", "run_figures"),
    "figure_pool_start": ("sim/figure_pool.py", "__init__"),
}


def _load():
    try:
        return [round(float(x), 2) for x in os.getloadavg()]
    except OSError:
        return None


def _env(pycache):
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPYCACHEPREFIX=str(pycache))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def _cli(args, env, cwd, prefix=()):
    """One CLI run: (wall s, CPU s of the child: user + sys)."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, *prefix, "-m", "workbench.cli", "simulate", *args], capture_output=True,
                       text=True, env=env, cwd=cwd, timeout=900)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise RuntimeError(f"workbench simulate failed: {p.stderr.strip()[-500:]}")
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def _stages(prof):
    """``{stage: cumulative s}`` of a cProfile file, and its total."""
    st = pstats.Stats(str(prof))
    out = {}
    for (fname, _, func), (_, _, _, ct, _) in st.stats.items():
        for name, (suffix, fn) in STAGES.items():
            if func == fn and fname.replace(os.sep, "/").endswith(suffix):
                out[name] = max(out.get(name, 0.0), ct)
    out["total"] = st.total_tt
    return {k: round(v, 4) for k, v in out.items()}


def run(out_dir):
    out_dir = Path(out_dir)
    load0 = _load()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        env = _env(tmp / "pycache")

        def args(mode, k):
            return ["--design", str(EXAMPLE), "--out", str(tmp / f"{mode}-{k}"), *MODES[mode]]

        first = _cli(args("figures", "first"), env, tmp)[0]  # fills the compile and bytecode caches
        wall = {m: [] for m in MODES}
        cpu = {m: [] for m in MODES}
        integ = {m: [] for m in MODES}
        for k in range(REPEATS):  # interleaved blocks
            for m in MODES:
                w, c = _cli(args(m, k), env, tmp)
                wall[m].append(w)
                cpu[m].append(c)
                s = json.loads((tmp / f"{m}-{k}" / "summary.json").read_text())["summary"]
                integ[m].append(s["wall_time_s"])
        files = {m: sorted(p.name for p in (tmp / f"{m}-0").iterdir()) for m in MODES}
        profile = {}
        for m in MODES:
            prof = tmp / f"{m}.prof"
            _cli(args(m, "prof"), env, tmp, prefix=("-m", "cProfile", "-o", str(prof)))
            profile[m] = _stages(prof)
    med = {m: float(np.median(wall[m])) for m in MODES}
    med_cpu = {m: float(np.median(cpu[m])) for m in MODES}
    med_int = float(np.median(integ["figures"] + integ["no_figures"]))
    modes = {m: {"wall_s": med[m], "cpu_s": med_cpu[m], "ratio_to_integration": med[m] / med_int,
                 "cpu_ratio_to_integration": med_cpu[m] / med_int, "goal_met": med[m] <= GOAL_S,
                 "files": files[m], "profile_s": profile[m]} for m in MODES}
    result = {
        "design": "ur5_computed_torque (computed torque + Luenberger observer), 5 s, continuous (CVODES on C)",
        "command": "python -m workbench.cli simulate --design derivations/examples/ur5_computed_torque.py --out DIR [--no-figures]",
        "goal_s": GOAL_S,
        "integration_s": med_int,
        "figures_wall_s": med["figures"],
        "no_figures_wall_s": med["no_figures"],
        "ratio_figures": modes["figures"]["ratio_to_integration"],
        "ratio_no_figures": modes["no_figures"]["ratio_to_integration"],
        "figures_cost_s": med["figures"] - med["no_figures"],
        "modes": modes,
        "first_run_s": first,
        "runs_wall_s": wall,
        "runs_cpu_s": cpu,
        "runs_integration_s": integ,
        "load_average_before": load0,
        "load_average_after": _load(),
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
        "notes": ("Each run is a fresh interpreter with Python's bytecode cache on; the compiled C is cached by the first "
                  "run. integration_s is CVODES alone (summary wall_time_s), the time the run cannot go below. "
                  "profile_s: cumulative seconds under cProfile (its overhead included, about 1.5-2x on matplotlib), "
                  "'total' the whole process; 'figures' is the calling process's "
                  "part of the figures (their data, then waiting for the two drawing processes that workbench.sim.figure_pool "
                  "forked before the run and that imported matplotlib meanwhile: 'matplotlib_import' is then absent here)."),
        "shared_machine_note": "load averages above the core count mean other processes shared the cores while "
                               "measuring: the wall times are then upper bounds; cpu_s is the child's own user + sys time",
    }
    result["summary"] = {k: round(result[k], 3) for k in ("integration_s", "figures_wall_s", "no_figures_wall_s",
                                                          "ratio_figures", "ratio_no_figures")}
    print(json.dumps(result["summary"]), flush=True)
    (out_dir / "cli.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    from workbench.cli.bench import run_into

    run_into(run, sys.argv[1] if len(sys.argv) > 1 else RESULTS)
