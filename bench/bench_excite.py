"""Benchmark: the excitation design (``wb.excitation``, ``workbench excite``) beside random trajectories.

Issue 29's goal: on the UR5 within its URDF limits, a condition number <= 20 of the column-scaled
(unit-norm columns) base regressor with the drive-term columns (armature, viscous, Coulomb), in
<= 60 s on 2 cores; a random 5-harmonic trajectory at half the limits gives about 46.

For each robot (the UR5: 6 joints, the panda: 7) and each of :data:`SEEDS`:

- ``wb.excitation(robot, harmonics=5, base_frequency=0.1, seed=seed)``: the wall time of the
  whole call (model, base parameters, building the NLP, IPOPT, the metric) and its condition
  number on the 100 Hz output samples;
- ``random_excitation(..., fraction=0.5, seed=seed)``: a random 5-harmonic trajectory at rest at
  both ends, scaled to half of the same limits (position half-range about the middle, velocity,
  acceleration), and its condition number on the same samples.

- FIGAROH's trajectory design (PyPI ``figaroh`` with ``cyipopt``; ``bench/figaroh_excite.py``: its
  ``BaseOptimalTrajectory``, IPOPT with numerical gradients, 2 segments of 7 waypoints) in a
  subprocess capped at :data:`FIGAROH_TIMEOUT` seconds per robot: its wall time (or the timeout)
  and the condition number of its trajectory on the same metric. It runs after every workbench
  run, so that it does not share their cores.

Load averages before and after are
recorded (2 shared cores: a load above 2 means other processes ran meanwhile, and the wall times
are then upper bounds).

Run: ``python bench/bench_excite.py [out_dir]`` or ``workbench bench --only excite``. Results:
``bench/results/excite.json``.
"""
from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
ROBOTS = ("ur5", "panda")
SEEDS = (0, 1, 2)
GOAL_CONDITION = 20.0
GOAL_SECONDS = 60.0
#: Seconds FIGAROH's trajectory design may take per robot before it is stopped
#: (``BENCH_EXCITE_FIGAROH_TIMEOUT`` overrides it; 0 skips FIGAROH).
FIGAROH_TIMEOUT = float(os.environ.get("BENCH_EXCITE_FIGAROH_TIMEOUT", "600"))


def _figaroh(name):
    """FIGAROH's trajectory design on robot ``name`` in a subprocess (module docstring)."""
    import subprocess
    import tempfile

    try:
        import cyipopt  # noqa: F401
        import figaroh  # noqa: F401
    except ImportError as exc:
        return {"status": f"not run: {exc}"}
    if FIGAROH_TIMEOUT <= 0:
        return {"status": "not run (BENCH_EXCITE_FIGAROH_TIMEOUT=0)"}
    script = Path(__file__).resolve().parent / "figaroh_excite.py"
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "figaroh.json"
        t0 = time.perf_counter()
        try:
            proc = subprocess.run([sys.executable, str(script), name, str(out)], capture_output=True, text=True,
                                  timeout=FIGAROH_TIMEOUT)
        except subprocess.TimeoutExpired:
            return {"status": f"timed out after {FIGAROH_TIMEOUT:g} s", "seconds": time.perf_counter() - t0}
        if proc.returncode != 0 or not out.is_file():
            tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
            return {"status": f"failed (exit {proc.returncode}): {tail[:300]}", "seconds": time.perf_counter() - t0}
        return {"status": "ran", **json.loads(out.read_text())}


def _load():
    try:
        return list(os.getloadavg())
    except OSError:
        return None


def run(out_dir):
    import workbench as wb
    from workbench.ident.excite import random_excitation

    out_dir = Path(out_dir)
    load0 = _load()
    robots = {}
    for name in ROBOTS:
        robot = wb.load_robot(name)
        rows = []
        for seed in SEEDS:
            t0 = time.perf_counter()
            ex = wb.excitation(robot, harmonics=5, base_frequency=0.1, seed=seed)
            secs = time.perf_counter() - t0
            rnd = random_excitation(robot, harmonics=5, base_frequency=0.1, seed=seed, fraction=0.5)
            rows.append({"seed": seed, "seconds": secs, "condition_number": ex.condition_number,
                         "random_half_limits_condition_number": rnd.condition_number,
                         "ipopt": ex.info["starts"]})
            print(json.dumps({"robot": name, **{k: rows[-1][k] for k in ("seed", "seconds", "condition_number",
                                                                          "random_half_limits_condition_number")}}),
                  flush=True)
        robots[name] = {
            "joints": robot.nv,
            "runs": rows,
            "median_seconds": float(np.median([r["seconds"] for r in rows])),
            "max_seconds": float(max(r["seconds"] for r in rows)),
            "median_condition_number": float(np.median([r["condition_number"] for r in rows])),
            "max_condition_number": float(max(r["condition_number"] for r in rows)),
            "median_random_condition_number": float(np.median([r["random_half_limits_condition_number"] for r in rows])),
            "limits": {k: np.asarray(v).tolist() for k, v in ex.limits.items()},
        }
    load_workbench = _load()
    for name in ROBOTS:  # after every workbench run, so that its subprocess does not share their cores
        robots[name]["figaroh"] = _figaroh(name)
        print(json.dumps({"robot": name, "figaroh": robots[name]["figaroh"]}), flush=True)
    ur5 = robots["ur5"]
    result = {
        "goal": f"UR5: condition number <= {GOAL_CONDITION:g} in <= {GOAL_SECONDS:g} s",
        "goal_met_condition": ur5["max_condition_number"] <= GOAL_CONDITION,
        "goal_met_seconds": ur5["max_seconds"] <= GOAL_SECONDS,
        "settings": {"harmonics": 5, "base_frequency_hz": 0.1, "periods": 1, "output_rate_hz": 100.0,
                     "drive_terms": ["Ia", "Fv", "Fc"], "starts": 1},
        "robots": robots,
        "figaroh_timeout_s": FIGAROH_TIMEOUT,
        "load_average_before": load0,
        "load_average_after_workbench_runs": load_workbench,
        "load_average_after": _load(),
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
        "shared_machine_note": "load averages above the core count mean other processes shared the cores while "
                               "measuring: the wall times are then upper bounds",
    }
    (out_dir / "excite.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    from workbench.cli.bench import run_into

    run_into(run, sys.argv[1] if len(sys.argv) > 1 else RESULTS)
