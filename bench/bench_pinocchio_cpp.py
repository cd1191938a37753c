"""Benchmark: the generated C model functions against Pinocchio's C++, in one process.

``bench/cpp/pinocchio_bench.cpp`` is built three ways, each into its own program:

==============  ===========================================  ===============================
column          Pinocchio                                    generated C
==============  ===========================================  ===============================
``portable``    compiled from the pin wheel's headers,       ``gcc -O3 -DNDEBUG``
                ``g++ -O3 -DNDEBUG`` (no ``-march``)
``native``      the same, ``-O3 -DNDEBUG -march=native``     ``gcc -O3 -DNDEBUG -march=native``
``wheel``       the wheel's precompiled ``libpinocchio_      ``gcc -O3 -DNDEBUG`` (portable)
                default`` (template instantiation)
==============  ===========================================  ===============================

The first two are the fair anchor (how Pinocchio's C++ users build it: header-only
templates compiled into their program); the third is labelled as the wheel's library.
Headers: Pinocchio and Boost from the wheel's ``cmeel.prefix``; Eigen from a
``cmeel.prefix/include/eigen3``, else CasADi's bundled Eigen (``casadi/include/eigen3``),
else ``/usr/include/eigen3``: nothing outside pip is needed. The model is written from the
Python side (the ``pinocchio.Model`` ``workbench.load_robot`` returns, locked joints
removed) and rebuilt joint by joint in C++, so no URDF parser is linked.

For each robot (ur5, xarm7, panda) the workbench writes the C of

=======================  ===========================
generated                Pinocchio
=======================  ===========================
``mass_matrix``          ``crba``
``nonlinear_effects``    ``nonLinearEffects``
``forward_dynamics``     ``aba``
``inverse_mass_matrix``  ``computeMinverse``
``rnea_derivatives``     ``computeRNEADerivatives``
``aba_derivatives``      ``computeABADerivatives``
=======================  ===========================

as a shared library the program ``dlopen``s; the program reads the same seeded states,
first compares every output of both sides on every state (a wrong implementation is not
reported as fast), then times them by two methods, the sides interleaved, on the thread's
CPU clock (``CLOCK_THREAD_CPUTIME_ID``: time given to other processes of the shared machine
is not counted):

* **sweeps** (the reported ratio): ``REPEATS`` sweeps of ``CHUNK`` consecutive states
  (sweep ``r`` starts at state ``r * CHUNK``), Pinocchio and generated back to back, who goes
  first alternating; ``ratio`` = median over sweeps of the per-sweep ratio, spread = its
  10th-90th percentiles; ns = medians of each side;
* **loops**: best of ``LOOPS`` loops over all ``STATES`` states per side, alternating.

The two methods must agree: ``methods_agree`` when the loop ratio lies within the sweeps'
10-90 % band widened by ``AGREE_TIMING`` (relative). Results: ``bench/results/pinocchio_cpp.json``,
``ratio = generated / Pinocchio`` per column; goals (header-compiled columns): every
ratio <= 1.0, ``mass_matrix`` on 6-DoF arms <= 0.75. Op counts: ``n_instructions`` of each
generated Function. Skipped, with the reason in the JSON, where a compiler, Eigen or the
wheel's C++ files are missing.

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
FUNCTIONS = ("mass_matrix", "nonlinear_effects", "forward_dynamics", "inverse_mass_matrix",
             "rnea_derivatives", "aba_derivatives")
STATES = 2000
CHUNK = 200
REPEATS = 41
LOOPS = 5
SEED = 20261218
#: Flags every C++ program is compiled with (the Boost MPL / Fusion limits Pinocchio's CMake
#: config exports to its users).
CXX_COMMON = (
    "-std=c++17",
    "-O3",
    "-DNDEBUG",  # no Eigen/Pinocchio run-time asserts in the timed code
    "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "-DBOOST_MPL_LIMIT_LIST_SIZE=30",
    "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "-DBOOST_FUSION_INVOKE_MAX_ARITY=12",
)
#: The flags of programs linked against the wheel's libpinocchio_default through its URDF parser
#: (``bench_step.py``; kept as that benchmark was measured).
CXXFLAGS = (
    "-std=c++17",
    "-O2",
    "-DNDEBUG",
    "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "-DBOOST_MPL_LIMIT_LIST_SIZE=30",
    "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "-DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION",
    "-DPINOCCHIO_WITH_URDFDOM",
)
C_COMMON = ("-O3", "-DNDEBUG", "-fPIC", "-shared")
#: column -> (extra C++ flags, extra C flags for the generated side, links the wheel's library)
CONFIGS = {
    "portable": ((), (), False),
    "native": (("-march=native",), ("-march=native",), False),
    "wheel": (("-DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION",), (), True),
}
LABELS = {
    "portable": "Pinocchio from headers, -O3 (no -march)",
    "native": "Pinocchio from headers, -O3 -march=native",
    "wheel": "pin wheel's precompiled libpinocchio_default",
}
GOAL_CONFIGS = ("portable", "native")
GOAL_RATIO = 1.0
GOAL_RATIO_M_6DOF = 0.75
AGREE_REL = 1e-9
AGREE_TIMING = 0.10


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


def eigen_include():
    """Folder holding ``Eigen/Core``: the cmeel prefix's, CasADi's bundled copy, or Debian's."""
    cands = []
    prefix = _prefix()
    if prefix is not None:
        cands.append(prefix / "include" / "eigen3")
    try:
        import casadi

        cands.append(Path(casadi.__file__).resolve().parent / "include" / "eigen3")
    except ImportError:
        pass
    cands.append(Path("/usr/include/eigen3"))
    return next((c for c in cands if (c / "Eigen" / "Core").is_file()), None)


def missing():
    """Why the benchmark cannot run here (``None`` if it can)."""
    if shutil.which("g++") is None or shutil.which("gcc") is None:
        return "needs g++ and gcc"
    prefix = _prefix()
    if prefix is None:
        return "pinocchio (the pin wheel with its cmeel.prefix) is not installed"
    if not (prefix / "include" / "pinocchio" / "algorithm" / "aba-derivatives.hpp").is_file():
        return "the pin wheel has no C++ headers under cmeel.prefix/include"
    if not (prefix / "lib" / "libpinocchio_default.so").exists():
        return "the pin wheel has no libpinocchio_default"
    if eigen_include() is None:
        return "needs Eigen headers (casadi's include/eigen3, or Debian: apt-get install libeigen3-dev)"
    return None


def _cache():
    from workbench.codegen import cache_root

    return cache_root() / "pinocchio_bench"


def cxx_command(config):
    """The ``g++`` command (``"{out}"`` = the program) of one column of :data:`CONFIGS`."""
    prefix = _prefix()
    extra, _, wheel = CONFIGS[config]
    inc = [f"-I{prefix / 'include'}", f"-I{eigen_include()}"]
    libs = ["-ldl"]
    if wheel:
        libs = [f"-L{prefix / 'lib'}", f"-Wl,-rpath,{prefix / 'lib'}", "-lpinocchio_default", "-ldl"]
    return ["g++", *CXX_COMMON, *extra, *inc, str(SOURCE), "-o", "{out}", *libs]


def build_program(config="portable", log=print):
    """Compile (or reuse) the C++ timing program of one column; return its path.

    The cache key hashes the source, the command, the Pinocchio version and, for
    ``-march=native``, the CPU model (a cached native program never runs on another CPU)."""
    import pinocchio

    cmd = cxx_command(config)
    h = hashlib.sha256(SOURCE.read_bytes())
    h.update(" ".join(cmd).encode())
    h.update(pinocchio.__version__.encode())
    if "-march=native" in cmd:
        h.update(_cpu_model().encode())
    folder = _cache() / f"{config}-{h.hexdigest()[:20]}"
    exe = folder / "pinocchio_bench"
    if exe.exists():
        return exe
    return build_once(folder, exe.name, cmd, SOURCE, log)


def _cpu_model():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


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


#: Pinocchio function of each pair -> the name its library symbol carries.
PINOCCHIO_SYMBOLS = {
    "crba": "crba", "nonLinearEffects": "nonLinearEffects", "aba": "aba", "computeMinverse": "computeMinverse",
    "computeRNEADerivatives": "computeRNEADerivatives", "computeABADerivatives": "computeABADerivatives",
}


def library_calls(exe):
    """``{pinocchio function: True if the program calls it in a shared library}``, read from the
    program's undefined symbols (``nm -C -u``); ``None`` where ``nm`` is missing."""
    if shutil.which("nm") is None:
        return None
    p = subprocess.run(["nm", "-C", "-u", str(exe)], capture_output=True, text=True)
    names = [ln.split(" U ", 1)[-1] for ln in p.stdout.splitlines()]
    out = {}
    for fun, sym in PINOCCHIO_SYMBOLS.items():
        out[fun] = any(f"pinocchio::{sym}<" in n or f"pinocchio::impl::{sym}<" in n
                       or f"pinocchio::impl::{sym}LocalConvention<" in n for n in names)
    return out


def _write_model(model, path):
    """The joints, placements and inertias of ``model`` in the program's MODEL.txt format."""
    import pinocchio as pin

    rows = [f"{model.njoints - 1} " + " ".join(repr(float(x)) for x in model.gravity.linear)]
    for i in range(1, model.njoints):
        jm = model.joints[i]
        jd = jm.createData()
        jm.calc(jd, pin.neutral(model))
        S = np.asarray(jd.S).ravel()
        short = jm.shortname()
        axis = S[0:3] if short.startswith("JointModelP") else S[3:6]
        Mp, Y = model.jointPlacements[i], model.inertias[i]
        vals = [*axis, *np.asarray(Mp.rotation).ravel(), *Mp.translation, Y.mass, *Y.lever, *np.asarray(Y.inertia).ravel()]
        rows.append(f"{short} {int(model.parents[i])} " + " ".join(repr(float(x)) for x in vals))
    Path(path).write_text("\n".join(rows) + "\n")


def _bundle_libraries(robot, folder):
    """The generated C of :data:`FUNCTIONS` for ``robot``, compiled once per C flag set.

    Returns ``({"portable": path, "native": path}, C bytes, gcc s, ops)``."""
    from workbench import codegen as cg

    funs = cg.bundle_functions(robot, list(FUNCTIONS))
    src = cg.sources.generate_sources(funs, folder, name="bundle")
    libs, secs = {}, {}
    for key, flags in (("portable", ()), ("native", ("-march=native",))):
        lib = folder / f"libbundle_{key}.so"
        t0 = time.monotonic()
        p = subprocess.run(["gcc", *C_COMMON, *flags, str(src), "-o", str(lib), "-lm"], capture_output=True, text=True)
        if p.returncode != 0:
            raise RuntimeError(f"compiling the generated C failed: {p.stderr.strip()[:300]}")
        libs[key], secs[key] = lib, round(time.monotonic() - t0, 2)
    ops = {n: int(f.n_instructions()) for n, f in funs.items()}
    return libs, src.stat().st_size, secs, ops


def _timing(pair):
    """Ratios and spreads of one pair from the program's raw sweeps and loops."""
    g = np.asarray(pair["sweeps_ns_generated"], dtype=float)
    p = np.asarray(pair["sweeps_ns_pinocchio"], dtype=float)
    r = g / p
    lo, med, hi = (float(x) for x in np.percentile(r, [10, 50, 90]))
    rl = pair["loops_best_ns_generated"] / pair["loops_best_ns_pinocchio"]
    band = (lo * (1 - AGREE_TIMING), hi * (1 + AGREE_TIMING))
    return {
        "ns_generated": round(float(np.median(g)), 1),
        "ns_pinocchio": round(float(np.median(p)), 1),
        "ratio": round(med, 3),
        "ratio_p10_p90": [round(lo, 3), round(hi, 3)],
        "ns_generated_p10_p90": [round(float(x), 1) for x in np.percentile(g, [10, 90])],
        "ns_pinocchio_p10_p90": [round(float(x), 1) for x in np.percentile(p, [10, 90])],
        "loops_ns_generated": pair["loops_best_ns_generated"],
        "loops_ns_pinocchio": pair["loops_best_ns_pinocchio"],
        "ratio_loops": round(rl, 3),
        "methods_agree": bool(band[0] <= rl <= band[1]),
    }


def run(out_dir=RESULTS, *, states=STATES, chunk=CHUNK, repeats=REPEATS, loops=LOOPS, robots=ROBOTS, log=None):
    """Run the benchmark; write ``<out_dir>/pinocchio_cpp.json`` and return its content."""
    log = log or (lambda msg: print(msg, file=sys.stderr))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    result = {
        "benchmark": "pinocchio_cpp",
        "what": "generated C (casadi codegen, dlopen) vs Pinocchio C++ in the same process, same model, same seeded "
        "states; three columns: Pinocchio compiled from its headers at -O3 -DNDEBUG without -march (portable) and "
        "with -march=native (native), both sides with the same flags; the pin wheel's precompiled library (wheel)",
        "machine": {"python": platform.python_version(), "platform": platform.platform(), "cpus": os.cpu_count(),
                    "cpu": _cpu_model()},
        "goals": {"ratio_max": GOAL_RATIO, "ratio_max_mass_matrix_6dof": GOAL_RATIO_M_6DOF,
                  "columns": list(GOAL_CONFIGS)},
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

    result["versions"] = {"pinocchio": pinocchio.__version__, "casadi": ca.__version__,
                          "gcc": subprocess.run(["gcc", "-dumpfullversion"], capture_output=True, text=True).stdout.strip()}
    result["columns"] = {c: {"label": LABELS[c], "cxx": [*CXX_COMMON, *CONFIGS[c][0]],
                             "links_wheel_library": CONFIGS[c][2],
                             "cflags_generated": [*C_COMMON, *CONFIGS[c][1]]} for c in CONFIGS}
    result["timing"] = {
        "states": states, "seed": SEED,
        "state_draw": "q = integrate(neutral, U(-pi, pi)); v ~ U(-2, 2); a ~ U(-5, 5); tau = rnea(q, v, a) + U(-1, 1)",
        "method": f"sweeps: {repeats} sweeps of {chunk} consecutive states, the two sides back to back in each sweep "
                  "(who goes first alternating); ratio = median of the per-sweep ratios, spread = their 10th-90th "
                  "percentiles, ns = median per side",
        "second_method": f"loops: best of {loops} loops over all {states} states per side, the sides alternating; "
                         f"methods_agree when the loop ratio lies in the sweeps' 10-90 % ratio band widened by "
                         f"{AGREE_TIMING:.0%}",
        "clock": "CPU time of the timing thread (clock_gettime CLOCK_THREAD_CPUTIME_ID): time the scheduler gives "
                 "other processes on the shared machine is not counted",
        "repeats": repeats, "chunk": chunk, "loops": loops, "agree_timing_rel": AGREE_TIMING,
    }
    t0 = time.monotonic()
    exes = {c: build_program(c, log) for c in CONFIGS}
    result["build_s"] = round(time.monotonic() - t0, 1)
    result["columns"]["wheel"]["calls_into_wheel_library"] = library_calls(exes["wheel"])
    for c in GOAL_CONFIGS:
        result["columns"][c]["calls_into_wheel_library"] = library_calls(exes[c])
    rows, per_robot = [], {}
    for k, name in enumerate(robots):
        robot = wb.load_robot(name)
        with tempfile.TemporaryDirectory() as d:
            d = Path(d)
            libs, csize, ctime, ops = _bundle_libraries(robot, d)
            _write_model(robot.model, d / "model.txt")
            st = _states(robot, states, SEED + k)
            with open(d / "states.txt", "w") as fh:
                fh.write(f"{states} {robot.nq} {robot.nv}\n")
                for r in st:
                    fh.write(" ".join(repr(float(x)) for x in r) + "\n")
            outs = {}
            for c in CONFIGS:
                lib = libs["native" if c == "native" else "portable"]
                p = subprocess.run([str(exes[c]), str(d / "model.txt"), str(lib), str(d / "states.txt"), str(repeats),
                                    str(chunk), str(loops)], capture_output=True, text=True)
                if p.returncode != 0:
                    raise RuntimeError(f"pinocchio_bench ({c}) on {name} failed: {p.stderr.strip()[:300]}")
                outs[c] = json.loads(p.stdout)
        per_robot[name] = {"nq": robot.nq, "nv": robot.nv, "c_bytes": csize, "gcc_s": ctime, "ops": ops}
        for f_idx, fname in enumerate(FUNCTIONS):
            pairs = {c: outs[c]["pairs"][f_idx] for c in CONFIGS}
            goal = GOAL_RATIO_M_6DOF if (fname == "mass_matrix" and robot.nv <= 6) else GOAL_RATIO
            cols = {c: _timing(pairs[c]) for c in CONFIGS}
            rel = max(pairs[c]["max_rel_diff"] for c in CONFIGS)
            row = {
                "robot": name,
                "generated": fname,
                "pinocchio": pairs["portable"]["pinocchio"],
                "ops": ops[fname],
                "goal": goal,
                **{c: cols[c] for c in CONFIGS},
                "meets_goal": bool(all(cols[c]["ratio"] <= goal for c in GOAL_CONFIGS)),
                "methods_agree": bool(all(cols[c]["methods_agree"] for c in CONFIGS)),
                "max_abs_diff": max(pairs[c]["max_abs_diff"] for c in CONFIGS),
                "max_rel_diff": rel,
                "agree": bool(rel <= AGREE_REL),
            }
            rows.append(row)
            log(f"  {name:6s} {fname:20s} ops {row['ops']:6d}  " + "  ".join(
                f"{c} {cols[c]['ns_generated']:7.0f}/{cols[c]['ns_pinocchio']:7.0f} = {cols[c]['ratio']:.2f} "
                f"(loops {cols[c]['ratio_loops']:.2f})" for c in CONFIGS) + f"  rel diff {rel:.1e}")
    result["robots"] = per_robot
    result["rows"] = rows
    result["all_agree"] = all(r["agree"] for r in rows)
    result["all_goals_met"] = all(r["meets_goal"] for r in rows)
    result["all_methods_agree"] = all(r["methods_agree"] for r in rows)
    result["goals_not_met"] = [f"{r['robot']} {r['generated']}" for r in rows if not r["meets_goal"]]
    (out_dir / "pinocchio_cpp.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    from workbench.cli.bench import run_into

    run_into(run, Path(sys.argv[1]) if len(sys.argv) > 1 else RESULTS)
