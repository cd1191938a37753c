"""Benchmark: how the generated code grows with the number of joints (issue 11).

1. Operation counts (SX instructions) of RNEA (``h``), ABA (``forward_dynamics``),
   CRBA (``M``), ``Minv`` and the RNEA / ABA derivatives for serial spatial chains of
   6 to 20 joints (``bench_derive.chain_urdf``), with the exponent ``k`` of a
   least-squares fit ``ops ~ c n^k`` (goals: RNEA and ABA ``k <= 1.2`` (O(n)), M
   ``k <= 2.2`` (O(n^2))).
2. Generate + compile time (gcc ``-O2``, also ``-O1``) and C size of the model-function
   bundle (every Function of ``codegen.MODEL_FUNCTIONS``) for a 20-joint chain, panda
   and ur5; and of the whole bundle (``workbench codegen``: model plus control
   Functions) where it finishes within a time budget (each in a subprocess, stopped at
   the budget). Goals: 20-joint chain <= 90 s, panda <= 20 s and <= 1 MB of C, ur5
   <= 8 s.

Run: ``python bench/bench_growth.py [out_dir]`` or ``workbench bench --only growth``.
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

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
CHAIN_SIZES = (6, 8, 10, 12, 14, 16, 18, 20)
BUILD_TARGETS = ("chain20", "panda", "ur5")
GOALS_S = {"chain20": 90.0, "panda": 20.0, "ur5": 8.0}
GOAL_PANDA_BYTES = 1_000_000
GOAL_EXPONENT = {"rnea": 1.2, "aba": 1.2, "crba": 2.2}
WHOLE_BUDGET_S = 150.0


def _chain_urdf(n):
    from workbench.cli.bench import load_bench_module

    return load_bench_module("bench_derive.py").chain_urdf(n)


def _load(target, folder):
    import workbench as wb

    if target.startswith("chain"):
        p = Path(folder) / f"{target}.urdf"
        p.write_text(_chain_urdf(int(target[5:])))
        return wb.load_robot(str(p))
    return wb.load_robot(target)


def op_counts(n, folder):
    """Op counts of the dynamics algorithms on an ``n``-joint chain (URDF values)."""
    import casadi as ca

    from workbench.model import dynamics as dyn

    robot = _load(f"chain{n}", folder)
    kin = dyn.kinematics_of(robot.model, robot.tip_id)
    q, v, a = ca.SX.sym("q", robot.nq), ca.SX.sym("v", robot.nv), ca.SX.sym("a", robot.nv)

    def ops(*outs):
        return int(ca.Function("f", [q, v, a], list(outs)).n_instructions())

    _, dq, dv, dt = dyn.aba_derivatives(kin, q, v, a)
    return {
        "rnea": ops(dyn.rnea(kin, q, v, ca.DM.zeros(robot.nv))),
        "aba": ops(dyn.aba(kin, q, v, a)),
        "crba": ops(dyn.crba(kin, q)),
        "minv": ops(dyn.minv(kin, q)),
        "rnea_derivatives": ops(*dyn.rnea_derivatives(kin, q, v, a)),
        "aba_derivatives": ops(dq, dv, dt),
    }


def fit_exponent(ns, counts):
    """Least-squares slope of ``log(count)`` against ``log(n)``."""
    k, _ = np.polyfit(np.log(np.asarray(ns, float)), np.log(np.asarray(counts, float)), 1)
    return float(k)


def build_model_bundle(target, folder, opts=("-O2", "-O1")):
    """Generate the model-function bundle of ``target`` once and compile it at each
    optimisation level of ``opts``; timings (``total_s`` = generate + gcc at ``opts[0]``)
    and size."""
    from workbench import codegen as cg

    t0 = time.monotonic()
    robot = _load(target, folder)
    funs = cg.model_functions(robot)
    out = Path(folder) / f"bundle-{target}"
    out.mkdir()
    src = cg.sources.generate_sources(funs, out)
    t1 = time.monotonic()
    gcc = {}
    for opt in opts:
        t2 = time.monotonic()
        p = subprocess.run(["gcc", opt, "-fPIC", "-shared", str(src), "-o", str(out / "lib.so"), "-lm"],
                           capture_output=True, text=True)
        if p.returncode != 0:
            raise RuntimeError(f"gcc {opt} on the {target} bundle failed: {p.stderr.strip()[:200]}")
        gcc[opt] = round(time.monotonic() - t2, 2)
    return {
        "generate_s": round(t1 - t0, 2),
        "gcc_s": gcc,
        "total_s": round(t1 - t0 + gcc[opts[0]], 2),
        "total_s_by_opt": {o: round(t1 - t0 + g, 2) for o, g in gcc.items()},
        "c_bytes": src.stat().st_size,
        "ops": {n: int(f.n_instructions()) for n, f in funs.items()},
        "classes": {n: f.class_name() for n, f in funs.items()},
    }


_WHOLE = """
import sys, time, json, subprocess
from pathlib import Path
sys.path.insert(0, {bench!r})
import bench_growth as bg
from workbench import codegen as cg
t0 = time.monotonic()
robot = bg._load({target!r}, {folder!r})
man = cg.generate_bundle(robot, Path({folder!r}) / "whole")
t1 = time.monotonic()
whole = Path({folder!r}) / "whole"
ok, objs = True, []
for s in man["sources"]:  # each source at the Makefile's level (-O2; functions above BUNDLE_O2_MAX_OPS at -O0)
    o = whole / (s["file"][:-2] + ".o")
    p = subprocess.run(["gcc", s["opt"], "-fPIC", "-c", str(whole / s["file"]), "-o", str(o)], capture_output=True, text=True)
    ok, objs = ok and p.returncode == 0, objs + [str(o)]
if ok:
    p = subprocess.run(["gcc", "-shared", *objs, "-o", str(whole / "lib.so"), "-lm"], capture_output=True, text=True)
    ok = p.returncode == 0
t2 = time.monotonic()
print(json.dumps({{"generate_s": round(t1 - t0, 2), "gcc_s": round(t2 - t1, 2), "total_s": round(t2 - t0, 2),
                  "gcc_ok": ok,
                  "c_bytes": sum((whole / s["file"]).stat().st_size for s in man["sources"]),
                  "sources": {{s["file"]: s["opt"] for s in man["sources"]}},
                  "functions": [f["name"] for f in man["functions"]]}}))
"""


def build_whole_bundle(target, folder, budget=WHOLE_BUDGET_S):
    """``workbench codegen`` (model + control Functions) plus gcc (each source at its Makefile level), in a subprocess
    stopped at ``budget`` seconds."""
    import signal

    code = _WHOLE.format(bench=str(HERE), target=target, folder=str(folder))
    t0 = time.monotonic()
    # own process group: at the budget, gcc (a grandchild) is stopped too
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=budget)
    except BaseException as exc:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        if isinstance(exc, subprocess.TimeoutExpired):
            return {"stopped_at_budget_s": budget}
        raise
    if proc.returncode != 0:
        return {"error": (err.strip().splitlines() or ["?"])[-1], "after_s": round(time.monotonic() - t0, 1)}
    return json.loads(out.strip().splitlines()[-1])


def run(out_dir=RESULTS, *, sizes=CHAIN_SIZES, targets=BUILD_TARGETS, whole=True, log=None):
    """Run the benchmark; write ``<out_dir>/growth.json`` and return its content."""
    log = log or (lambda msg: print(msg, file=sys.stderr))
    import casadi as ca

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    result = {
        "benchmark": "growth",
        "machine": {"python": platform.python_version(), "platform": platform.platform(), "cpus": os.cpu_count()},
        "casadi": ca.__version__,
        "goals": {"exponent_max": GOAL_EXPONENT, "build_s_max": GOALS_S, "panda_c_bytes_max": GOAL_PANDA_BYTES},
    }
    with tempfile.TemporaryDirectory() as tmp:
        counts = {}
        for n in sizes:
            counts[n] = op_counts(n, tmp)
            log(f"  chain{n}: " + ", ".join(f"{k} {v}" for k, v in counts[n].items()))
        names = list(counts[sizes[0]])
        result["op_counts"] = {"n": list(sizes), **{k: [counts[n][k] for n in sizes] for k in names}}
        expo = {k: round(fit_exponent(sizes, [counts[n][k] for n in sizes]), 3) for k in names}
        result["exponents"] = expo
        result["exponents_meet_goals"] = {k: bool(expo[k] <= g) for k, g in GOAL_EXPONENT.items()}
        log("  exponents: " + ", ".join(f"{k} {v:.2f}" for k, v in expo.items()))
        builds = {}
        for target in targets:
            b = build_model_bundle(target, tmp)
            b["meets_time_goal"] = bool(b["total_s"] <= GOALS_S.get(target, float("inf")))
            if target == "panda":
                b["meets_size_goal"] = bool(b["c_bytes"] <= GOAL_PANDA_BYTES)
            builds[target] = b
            log(f"  {target} model bundle: generate {b['generate_s']} s, gcc {b['gcc_s']}, {b['c_bytes'] / 1e6:.2f} MB")
        result["model_bundle"] = builds
        if whole:
            wholes = {}
            for target in targets:
                folder = Path(tmp) / f"whole-{target}"
                folder.mkdir()
                w = build_whole_bundle(target, folder)
                if "total_s" in w:
                    w["meets_time_goal"] = bool(w["total_s"] <= GOALS_S.get(target, float("inf")) and w["gcc_ok"])
                wholes[target] = w
                log(f"  {target} whole bundle: {w}")
            result["whole_bundle"] = wholes
    (out_dir / "growth.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    from workbench.cli.bench import run_into

    run_into(run, Path(sys.argv[1]) if len(sys.argv) > 1 else RESULTS)
