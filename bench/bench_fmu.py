"""Benchmark: the FMUs of ``workbench fmu`` against the workbench's own calls (issue 31).

Design: the UR5 example (``derivations/examples/ur5_computed_torque.py``: computed torque +
Luenberger observer, 10 % heavier plant), exported at :data:`RATE` with the Euler step.

1. **Call overhead.** The controller FMU's ``fmi2DoStep`` through FMPy's low-level API
   (``FMU2Slave.doStep``, ctypes), against the bare ``controller_step`` called through ctypes in the
   same process (the FMU's own ``sources/<id>_step.c`` compiled alone with the FMU's ``-O2``;
   ``<id>_step(arg, res, iw, w, 0)``, the work arrays allocated once: the C call the FMU wraps). Also timed: one full period as a master runs it
   (``setReal`` of the 5 input blocks, ``getReal`` of ``tau``, ``doStep``). :data:`CALLS` calls per
   block, :data:`REPEATS` interleaved blocks, median ns per call by the thread's CPU time (the wall
   clock's beside it, ``call_ns_wall``); ``overhead_ratio_dostep =
   doStep / bare step``, ``overhead_ratio_period = full period / bare step``.
2. **Closed loop.** :data:`HORIZON` s of the two FMUs in closed loop under the FMPy master of
   :func:`workbench.fmu.cosim.closed_loop_fmpy` (and libcosim's, when ``libcosimpy`` is installed),
   against ``wb.simulate(design, sampling={"rate", "method": "euler", "delay": 0})`` with the
   compiled sampled loop (``plant_solver = "dopri5"``, the default), interleaved, medians;
   ``ratio_fmpy = two-FMU loop / compiled sampled loop``. The runs' largest ``q`` difference is
   recorded beside it (the FMPy loop is the delay-0 run, libcosim's the delay-1 run).

Load averages before and after are recorded (2 shared cores). Run: ``python bench/bench_fmu.py
[out_dir]`` or ``workbench bench --only fmu``. Results: ``bench/results/fmu.json``.
"""
from __future__ import annotations

import ctypes
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"
EXAMPLE = ROOT / "derivations" / "examples" / "ur5_computed_torque.py"
RATE = 1000.0
HORIZON = 1.0
CALLS = 2000
REPEATS = 7
LOOP_REPEATS = 3


def _load():
    try:
        return [round(float(x), 2) for x in os.getloadavg()]
    except OSError:
        return None


def _bare_step(slave, dc, ident):
    """``<ident>_step`` through ctypes, its buffers allocated once: the FMU's own ``sources/<ident>_step.c``
    compiled alone with the FMU's optimization flags (the FMU's library keeps its symbols hidden)."""
    from workbench.codegen import cached_library
    from workbench.fmu.export import C_FLAGS

    src = Path(slave.unzipdir, "sources", f"{ident}_step.c").read_text()
    flags = tuple(f for f in C_FLAGS if f not in ("-shared", "-fPIC", "-fvisibility=hidden", "-Wall"))
    lib = ctypes.CDLL(str(cached_library(f"{ident}_bare_step", src, flags=flags)))
    f = dc.function
    step = getattr(lib, f"{ident}_step")
    LL = ctypes.c_longlong
    step.argtypes = [ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(LL),
                     ctypes.POINTER(ctypes.c_double), ctypes.c_int]
    step.restype = ctypes.c_int
    rng = np.random.default_rng(0)
    ins = [np.ascontiguousarray(rng.uniform(-0.5, 0.5, max(int(f.sparsity_in(i).nnz()), 1))) for i in range(f.n_in())]
    ins[f.index_in("dt")][:] = 1.0 / RATE
    ins[f.index_in("p")][:] = dc.p0
    outs = [np.zeros(max(int(f.sparsity_out(j).nnz()), 1)) for j in range(f.n_out())]
    arg = (ctypes.c_void_p * max(int(f.sz_arg()), 1))(*[a.ctypes.data for a in ins])
    res = (ctypes.c_void_p * max(int(f.sz_res()), 1))(*[a.ctypes.data for a in outs])
    iw = (LL * (int(f.sz_iw()) + 1))()
    w = (ctypes.c_double * (int(f.sz_w()) + 1))()
    keep = (lib, ins, outs, arg, res, iw, w)

    def call():
        return step(arg, res, iw, w, 0)

    return call, keep


#: The C-level harness: the FMU's library by dlopen, fmi2DoStep of one period against the bare step
#: compiled into the harness from the FMU's own sources (inputs: the FMU's start values, as model.c
#: points the step's arguments into its value array), thread CPU time, median over the repeats.
HARNESS = r"""
#define _POSIX_C_SOURCE 200112L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "fmi2Functions.h"
#include "config.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void) e; (void) n; (void) s; (void) c; (void) m;
}
static double now(void) {
    struct timespec ts; clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts); return ts.tv_sec * 1e9 + ts.tv_nsec;
}
static int cmp(const void* a, const void* b) { double x = *(const double*) a, y = *(const double*) b; return (x > y) - (x < y); }

int main(int argc, char** argv) {
    long n = atol(argv[2]), reps = atol(argv[3]), i, r;
    void* lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    double *ds = malloc(sizeof(double) * reps), *bs = malloc(sizeof(double) * reps), t0, t = 0.0, period = START[VR_PERIOD];
    double rr[N_REALS];
    const casadi_real* arg[STEP_SZ_ARG + 1];
    casadi_real* res[STEP_SZ_RES + 1];
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    casadi_int* iw; casadi_real* w;
    fmi2InstantiateTYPE* inst; fmi2SetupExperimentTYPE* setup; fmi2EnterInitializationModeTYPE* enter;
    fmi2ExitInitializationModeTYPE* leave; fmi2DoStepTYPE* step;
    fmi2Component c;
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    inst = (fmi2InstantiateTYPE*) dlsym(lib, "fmi2Instantiate");
    setup = (fmi2SetupExperimentTYPE*) dlsym(lib, "fmi2SetupExperiment");
    enter = (fmi2EnterInitializationModeTYPE*) dlsym(lib, "fmi2EnterInitializationMode");
    leave = (fmi2ExitInitializationModeTYPE*) dlsym(lib, "fmi2ExitInitializationMode");
    step = (fmi2DoStepTYPE*) dlsym(lib, "fmi2DoStep");
    c = inst("bench", fmi2CoSimulation, MODEL_GUID, "", &cb, fmi2False, fmi2False);
    if (!c || setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) || enter(c) || leave(c)) return 1;
    STEP_WORK(&sz_arg, &sz_res, &sz_iw, &sz_w);
    iw = malloc(sizeof(casadi_int) * (sz_iw + 1)); w = malloc(sizeof(casadi_real) * (sz_w + 1));
    memcpy(rr, START, sizeof rr);
    for (i = 0; i < STEP_N_IN; ++i) arg[i] = rr + STEP_IN_VR[i];
    for (i = 0; i < STEP_N_OUT; ++i) res[i] = rr + STEP_OUT_VR[i];
    for (r = 0; r < reps; ++r) {
        t0 = now();
        for (i = 0; i < n; ++i) { if (step(c, t, period, fmi2True)) return 1; t += period; }
        ds[r] = (now() - t0) / n;
        t0 = now();
        for (i = 0; i < n; ++i) if (STEP_FN(arg, res, iw, w, 0)) return 1;
        bs[r] = (now() - t0) / n;
    }
    qsort(ds, reps, sizeof(double), cmp); qsort(bs, reps, sizeof(double), cmp);
    printf("{\"fmi2DoStep_ns\": %.1f, \"bare_step_ns\": %.1f}\n", ds[reps / 2], bs[reps / 2]);
    return 0;
}
"""


def _c_level(unzipdir, ident, calls=20000, repeats=15):
    """The harness (:data:`HARNESS`) on an extracted controller FMU: ``{"fmi2DoStep_ns", "bare_step_ns"}``."""
    import shutil
    import subprocess

    from workbench.fmu.export import C_FLAGS

    cc = shutil.which("gcc") or shutil.which("cc")
    src = Path(unzipdir, "sources")
    with tempfile.TemporaryDirectory() as tmp:
        Path(tmp, "harness.c").write_text(HARNESS)
        exe = Path(tmp, "harness")
        flags = [f for f in C_FLAGS if f not in ("-shared", "-fPIC", "-fvisibility=hidden")]
        subprocess.run([cc, *flags, "-I", str(src), str(Path(tmp, "harness.c")), str(src / f"{ident}_step.c"),
                        "-o", str(exe), "-ldl", "-lm"], check=True, capture_output=True, text=True)
        lib = Path(unzipdir, "binaries", "linux64", f"{ident}.so")
        out = subprocess.run([str(exe), str(lib), str(calls), str(repeats)], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def _per_call_ns(fn, n):
    """ns per call by the thread's CPU time (the cost of the call without the time slices other
    processes get on the shared cores) and by the wall clock."""
    c0, t0 = time.thread_time_ns(), time.perf_counter_ns()
    for _ in range(n):
        fn()
    return (time.thread_time_ns() - c0) / n, (time.perf_counter_ns() - t0) / n


def run(out_dir):
    import workbench as wb
    from workbench.fmu import cosim

    out_dir = Path(out_dir)
    d = wb.load_design(EXAMPLE).with_changes(horizon=HORIZON)
    load0 = _load()
    with tempfile.TemporaryDirectory() as tmp:
        paths = wb.export_fmu(d, Path(tmp) / "fmu", rate=RATE, method="euler")
        dc = d.discretize("euler")
        ident = paths["controller"].stem
        c = cosim.FmuSlave(paths["controller"])
        vin = c.refs("y", "yd", "qr", "qrd", "qrdd")
        vtau = c.refs("tau")
        u = list(np.linspace(-0.2, 0.2, len(vin)))
        c.fmu.setReal(vin, u)
        dt = 1.0 / RATE
        clock = {"t": 0.0}

        def do_step():
            c.fmu.doStep(clock["t"], dt)
            clock["t"] += dt

        def period():
            c.fmu.setReal(vin, u)
            c.fmu.getReal(vtau)
            c.fmu.doStep(clock["t"], dt)
            clock["t"] += dt

        c_level = _c_level(c.unzipdir, ident)
        bare, keep = _bare_step(c, dc, ident)
        sides = {"bare_step": bare, "fmi2DoStep": do_step, "period": period}
        for fn in sides.values():
            _per_call_ns(fn, 200)  # warm
        ns = {k: [] for k in sides}
        wall = {k: [] for k in sides}
        for r in range(REPEATS):
            for k in list(sides)[r % 3:] + list(sides)[:r % 3]:
                cpu_ns, wall_ns = _per_call_ns(sides[k], CALLS)
                ns[k].append(cpu_ns)
                wall[k].append(wall_ns)
        c.close()
        med = {k: float(np.median(v)) for k, v in ns.items()}
        wmed = {k: float(np.median(v)) for k, v in wall.items()}

        K = int(round(HORIZON * RATE))
        sampling = {"rate": RATE, "method": "euler", "delay": 0}
        wb.simulate(d, sampling=sampling)  # build and cache the compiled loop
        loops = {"compiled_sampled_loop": [], "fmpy_two_fmus": []}
        have_cosim = True
        try:
            import libcosimpy  # noqa: F401

            loops["libcosim_two_fmus"] = []
        except ImportError:
            have_cosim = False
        last = {}
        for _ in range(LOOP_REPEATS):
            t0 = time.perf_counter()
            last["sampled"] = wb.simulate(d, sampling=sampling)
            loops["compiled_sampled_loop"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            last["fmpy"] = cosim.closed_loop_fmpy(paths["controller"], paths["plant"], d, RATE, K)
            loops["fmpy_two_fmus"].append(time.perf_counter() - t0)
            if have_cosim:
                t0 = time.perf_counter()
                last["libcosim"] = cosim.closed_loop_libcosim(paths["controller"], paths["plant"], d, RATE, K)
                loops["libcosim_two_fmus"].append(time.perf_counter() - t0)
        delayed = wb.simulate(d, sampling={**sampling, "delay": 1}) if have_cosim else None
        del keep
    lmed = {k: float(np.median(v)) for k, v in loops.items()}
    s = last["sampled"].samples
    result = {
        "design": "ur5_computed_torque (computed torque + Luenberger observer), euler step",
        "rate_hz": RATE,
        "horizon_s": HORIZON,
        "n_samples": K,
        "call_ns": {k: round(v, 1) for k, v in med.items()},
        "call_ns_runs": {k: [round(x, 1) for x in v] for k, v in ns.items()},
        "call_ns_wall": {k: round(v, 1) for k, v in wmed.items()},
        "overhead_ratio_dostep_wall": wmed["fmi2DoStep"] / wmed["bare_step"],
        "overhead_ratio_dostep": med["fmi2DoStep"] / med["bare_step"],
        "overhead_ratio_period": med["period"] / med["bare_step"],
        "c_level_ns": c_level,
        "c_level_overhead_ratio_dostep": c_level["fmi2DoStep_ns"] / c_level["bare_step_ns"],
        "loop_s": lmed,
        "loop_s_runs": loops,
        "ratio_fmpy": lmed["fmpy_two_fmus"] / lmed["compiled_sampled_loop"],
        "ratio_libcosim": (lmed["libcosim_two_fmus"] / lmed["compiled_sampled_loop"]) if have_cosim else None,
        "max_abs_q_difference_fmpy_vs_sampled_delay0_rad": float(np.max(np.abs(last["fmpy"]["q"] - s["y"]))),
        "max_abs_q_difference_libcosim_vs_sampled_delay1_rad": (
            float(np.max(np.abs(last["libcosim"]["q"] - delayed.samples["y"]))) if have_cosim else None),
        "load_average_before": load0,
        "load_average_after": _load(),
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
        "notes": ("bare_step and fmi2DoStep are both ctypes calls from Python into the same library, so the ratio is the "
                  "FMI glue plus FMPy's wrapper (status check, logging hook) over one ctypes call; a period adds setReal "
                  "and getReal. The compiled sampled loop is one C call for the whole run; the two-FMU loops make about "
                  "six importer calls per sample from Python (libcosim: one execution step per sample from Python)."),
    }
    print(json.dumps({k: result[k] for k in ("call_ns", "overhead_ratio_dostep", "overhead_ratio_period", "c_level_ns",
                                             "c_level_overhead_ratio_dostep", "ratio_fmpy",
                                             "ratio_libcosim")}), flush=True)
    (out_dir / "fmu.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    from workbench.cli.bench import run_into

    run_into(run, sys.argv[1] if len(sys.argv) > 1 else RESULTS)
