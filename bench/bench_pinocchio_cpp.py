"""Benchmark: the generated C model functions against Pinocchio's C++, in one process.

``bench/cpp/pinocchio_bench.cpp`` is built against the pin wheel (headers and
``libpinocchio_default`` / ``libpinocchio_parsers`` of its ``cmeel.prefix``; Debian's
``libeigen3-dev`` and ``liburdfdom-headers-dev``; the Boost MPL flags the wheel was
built with; no ``-march=native``, which breaks the Eigen alignment the wheel expects).
For each robot (ur5, xarm7, panda) the workbench writes the C of

=====================  ===========================
generated              Pinocchio
=====================  ===========================
``mass_matrix``        ``crba``
``nonlinear_effects``  ``nonLinearEffects``
``forward_dynamics``   ``aba``
``rnea_derivatives``   ``computeRNEADerivatives``
``aba_derivatives``    ``computeABADerivatives``
=====================  ===========================

compiles it with ``gcc -O2`` into a shared library that the C++ program ``dlopen``s; the
program parses the same URDF (panda: the finger joints locked, as ``workbench.load_robot``
does), reads the same seeded states, first compares every output of both sides (a wrong
implementation is not reported as fast), then times sweeps over the states with the two
sides interleaved, median of the repeats. Results: ``bench/results/pinocchio_cpp.json``,
ns per call and ``ratio = generated / Pinocchio`` (goal: every ratio <= 1.0, ``M`` and
``h`` <= 0.75). Skipped, with the reason in the JSON, where a compiler, Eigen, the urdfdom
headers or the wheel's C++ files are missing.

Run: ``python bench/bench_pinocchio_cpp.py [out_dir]`` or ``workbench bench --only pinocchio_cpp``.
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
SOURCE = HERE / "cpp" / "pinocchio_bench.cpp"
ROBOTS = ("ur5", "xarm7", "panda")
FUNCTIONS = ("mass_matrix", "nonlinear_effects", "forward_dynamics", "rnea_derivatives", "aba_derivatives")
STATES = 200
REPEATS = 41
SEED = 20261218
CXXFLAGS = (
    "-std=c++17",
    "-O2",
    "-DNDEBUG",  # no Eigen/Pinocchio run-time asserts in the timed code
    "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "-DBOOST_MPL_LIMIT_LIST_SIZE=30",
    "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "-DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION",
    "-DPINOCCHIO_WITH_URDFDOM",
)
CFLAGS = ("-O2", "-fPIC", "-shared")
GOAL_RATIO = 1.0
GOAL_RATIO_MH = 0.75
AGREE_REL = 1e-9


def _prefix():
    """The pin wheel's ``cmeel.prefix`` folder, or ``None``."""
    try:
        import pinocchio
    except ImportError:
        return None
    for parent in Path(pinocchio.__file__).resolve().parents:
        if parent.name == "cmeel.prefix":
            return parent
    return None


def missing():
    """Why the benchmark cannot run here (``None`` if it can)."""
    if shutil.which("g++") is None or shutil.which("gcc") is None:
        return "needs g++ and gcc"
    prefix = _prefix()
    if prefix is None:
        return "pinocchio (the pin wheel with its cmeel.prefix) is not installed"
    if not (prefix / "include" / "pinocchio" / "algorithm" / "aba-derivatives.hpp").is_file():
        return "the pin wheel has no C++ headers under cmeel.prefix/include"
    libs = [prefix / "lib" / f"libpinocchio_{n}.so" for n in ("default", "parsers")]
    if not all(p.exists() for p in libs):
        return "the pin wheel has no libpinocchio_default / libpinocchio_parsers"
    if not Path("/usr/include/eigen3/Eigen/Core").is_file():
        return "needs Eigen headers (Debian: apt-get install libeigen3-dev)"
    if not Path("/usr/include/urdf_model/model.h").is_file():
        return "needs urdfdom headers (Debian: apt-get install liburdfdom-headers-dev)"
    return None


def _cache():
    from workbench.codegen import cache_root

    return cache_root() / "pinocchio_bench"


def build_program(log=print):
    """Compile (or reuse) the C++ timing program; return its path."""
    import pinocchio

    prefix = _prefix()
    cmd_tail = [f"-I{prefix / 'include'}", "-I/usr/include/eigen3"]
    libs = [f"-L{prefix / 'lib'}", f"-Wl,-rpath,{prefix / 'lib'}", "-lpinocchio_default", "-lpinocchio_parsers", "-ldl"]
    h = hashlib.sha256(SOURCE.read_bytes())
    h.update(" ".join(CXXFLAGS + tuple(cmd_tail) + tuple(libs)).encode())
    h.update(pinocchio.__version__.encode())
    folder = _cache() / h.hexdigest()[:20]
    exe = folder / "pinocchio_bench"
    if exe.exists():
        return exe
    cmd = ["g++", *CXXFLAGS, *cmd_tail, str(SOURCE), "-o", "{out}", *libs]
    return build_once(folder, exe.name, cmd, SOURCE, log)


def build_once(folder, name, cmd, source, log=print):
    """Run the compiler command ``cmd`` (its ``"{out}"`` is the output file) into a temporary
    folder beside ``folder``, then rename it to ``folder`` (a cache entry keyed by its hash):
    a concurrent or interrupted build never leaves a half-written entry. Returns ``folder / name``."""
    import pinocchio

    out = Path(folder) / name
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=folder.parent))
    try:
        t0 = time.monotonic()
        log(f"building {source.name} against pinocchio {pinocchio.__version__} (takes minutes once) ...")
        p = subprocess.run([str(tmp / name) if a == "{out}" else a for a in cmd], capture_output=True, text=True)
        if p.returncode != 0:
            first = next((ln for ln in p.stderr.splitlines() if "error" in ln), p.stderr.strip()[:300])
            raise RuntimeError(f"building the C++ benchmark failed: {first}")
        log(f"  built in {time.monotonic() - t0:.0f} s")
        try:
            os.rename(tmp, folder)
            tmp = None
        except OSError:
            if not out.exists():
                raise
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return out


def _states(robot, n, seed):
    import pinocchio as pin

    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        q = pin.integrate(model, pin.neutral(model), rng.uniform(-np.pi, np.pi, model.nv))
        v, a = rng.uniform(-2, 2, model.nv), rng.uniform(-5, 5, model.nv)
        tau = np.asarray(pin.rnea(model, data, q, v, a)) + rng.uniform(-1, 1, model.nv)
        rows.append(np.concatenate([q, v, a, tau]))
    return rows


def _bundle_library(robot, folder):
    """The generated C of :data:`FUNCTIONS` for ``robot`` as a shared library; (path, C bytes, s)."""
    from workbench import codegen as cg

    funs = cg.bundle_functions(robot, list(FUNCTIONS))
    src = cg._generate_sources(funs, folder, name="bundle")
    lib = folder / "libbundle.so"
    t0 = time.monotonic()
    p = subprocess.run(["gcc", *CFLAGS, str(src), "-o", str(lib), "-lm"], capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"compiling the generated C failed: {p.stderr.strip()[:300]}")
    ops = {n: int(f.n_instructions()) for n, f in funs.items()}
    return lib, src.stat().st_size, time.monotonic() - t0, ops


def run(out_dir=RESULTS, *, states=STATES, repeats=REPEATS, robots=ROBOTS, log=None):
    """Run the benchmark; write ``<out_dir>/pinocchio_cpp.json`` and return its content."""
    log = log or (lambda msg: print(msg, file=sys.stderr))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    result = {
        "benchmark": "pinocchio_cpp",
        "what": "generated C (casadi codegen, gcc -O2, dlopen) vs Pinocchio C++ (pin wheel), same process, "
        "same URDF, same seeded states; ns per call, median of sweeps, sides interleaved",
        "machine": {"python": platform.python_version(), "platform": platform.platform(), "cpus": os.cpu_count()},
        "goals": {"ratio_max": GOAL_RATIO, "ratio_max_mass_matrix_nonlinear_effects": GOAL_RATIO_MH},
    }
    reason = missing()
    if reason is not None:
        result["skipped"] = reason
        (out_dir / "pinocchio_cpp.json").write_text(json.dumps(result, indent=2) + "\n")
        log(f"pinocchio_cpp: skipped: {reason}")
        return result
    import casadi as ca
    import pinocchio

    import workbench as wb
    from workbench.model import robots as wbrobots

    result["versions"] = {"pinocchio": pinocchio.__version__, "casadi": ca.__version__}
    result.update({"states": states, "repeats": repeats, "seed": SEED, "cxxflags": list(CXXFLAGS), "cflags": list(CFLAGS)})
    exe = build_program(log)
    rows = []
    per_robot = {}
    for k, name in enumerate(robots):
        robot = wb.load_robot(name)
        lock = list(wbrobots._REGISTRY[name].lock) if name in wbrobots._REGISTRY else []
        with tempfile.TemporaryDirectory() as d:
            d = Path(d)
            lib, csize, ctime, ops = _bundle_library(robot, d)
            st = _states(robot, states, SEED + k)
            with open(d / "states.txt", "w") as fh:
                fh.write(f"{states} {robot.nq} {robot.nv}\n")
                for r in st:
                    fh.write(" ".join(repr(float(x)) for x in r) + "\n")
            p = subprocess.run([str(exe), str(robot.urdf), str(lib), str(d / "states.txt"), str(repeats), *lock],
                               capture_output=True, text=True)
        if p.returncode != 0:
            raise RuntimeError(f"pinocchio_bench on {name} failed: {p.stderr.strip()[:300]}")
        out = json.loads(p.stdout)
        per_robot[name] = {"nq": out["nq"], "nv": out["nv"], "c_bytes": csize, "gcc_s": round(ctime, 2), "ops": ops}
        for pair in out["pairs"]:
            ratio = pair["ns_generated"] / pair["ns_pinocchio"]
            goal = GOAL_RATIO_MH if pair["generated"] in ("mass_matrix", "nonlinear_effects") else GOAL_RATIO
            row = {
                "robot": name,
                **{k2: pair[k2] for k2 in ("generated", "pinocchio", "ns_generated", "ns_pinocchio")},
                "ratio": round(ratio, 3),
                "goal": goal,
                "meets_goal": bool(ratio <= goal),
                "max_abs_diff": pair["max_abs_diff"],
                "max_rel_diff": pair["max_rel_diff"],
                "agree": bool(pair["max_rel_diff"] <= AGREE_REL),
            }
            rows.append(row)
            log(f"  {name:6s} {row['generated']:18s} {row['ns_generated']:8.0f} ns  {row['pinocchio']:24s} "
                f"{row['ns_pinocchio']:8.0f} ns  ratio {row['ratio']:.2f}  rel diff {row['max_rel_diff']:.1e}")
    result["robots"] = per_robot
    result["rows"] = rows
    result["all_agree"] = all(r["agree"] for r in rows)
    result["all_goals_met"] = all(r["meets_goal"] for r in rows)
    (out_dir / "pinocchio_cpp.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    from workbench.bench import run_into

    run_into(run, Path(sys.argv[1]) if len(sys.argv) > 1 else RESULTS)
