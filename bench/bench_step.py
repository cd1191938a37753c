"""Benchmark: the bundle's ``controller_step`` against the same law by hand with Pinocchio C++.

Issue 19's goal: "``controller_step`` for the panda example with an observer costs <= 2 us per
call, and <= 1.0x the same law written with Pinocchio C++ (crba, nle or gravity) in the same
process."

The panda example (``derivations/examples/panda_pd_gravity.py``: PD + gravity on a quintic
move) has no observer; the benchmark's design is that design plus ``wb.observers.luenberger()``
(default gains ``L1 = 200 I``, ``L2 = 1e4 I``), stepped by explicit Euler:

    tau    = g(qhat) + Kp (qr - qhat) + Kd (qrd - qdhat)
    z_next = [qhat + dt (qdhat + L1 e);  qdhat + dt (aba(qhat, qdhat, tau) + L2 e)],  e = y - qhat

1. ``workbench.codegen.generate_bundle(design=..., step_method="euler")`` writes the bundle;
   its ``controller_step.c`` is compiled as the bundle's Makefile does (``gcc -std=c99 -pedantic
   -Wall -Werror -O2 -fPIC -c``).
2. ``bench/cpp/step_bench.cpp`` (built once against the pin wheel, as
   ``bench/bench_pinocchio_cpp.py`` does: its headers and ``libpinocchio_default`` /
   ``libpinocchio_parsers``, Debian's Eigen and urdfdom headers, ``g++ -O2 -DNDEBUG``, no
   ``-march=native``) is linked with that object and calls ``controller_step`` through its
   generated C API (work sizes queried once, ``arg``/``res``/``iw``/``w`` allocated once), and
   the same law by hand with Pinocchio in two ways a user would write it:
   ``computeGeneralizedGravity`` + ``aba``, and ``computeGeneralizedGravity`` + ``crba`` +
   ``nonLinearEffects`` + ``cholesky::decompose/solve``.
3. At every one of :data:`STATES` seeded states the hand-written sides' ``(tau, z_next)`` are
   compared with ``controller_step``'s (goal of agreement: :data:`AGREE_REL` relative to the
   largest entry of each output); ``controller_step``'s outputs at the first states are also
   compared with the CasADi VM of ``design.discretize("euler")``. A side that computes something
   else is reported as disagreeing, and its timing is not a result.
4. Timing: :data:`REPEATS` sweeps over the states, the three sides interleaved (order rotated
   every sweep), ns per call per sweep by two clocks: the thread's CPU time
   (``CLOCK_THREAD_CPUTIME_ID``: the cost of the call, without the time slices other processes
   get on the 2 shared cores; the goals are judged on it) and the wall clock (``steady_clock``;
   under ``summary["wall"]``); median, quartiles, min and max over the sweeps. ``ratio =
   controller_step / fastest agreeing hand-written Pinocchio side`` (each hand-written side as
   written, never tuned), and the median of the sweep-by-sweep ratios. Goals:
   ``controller_step`` <= :data:`GOAL_NS` ns per call, ratio <= :data:`GOAL_RATIO`.

Skipped, with the reason in the JSON, where a compiler, Eigen, the urdfdom headers or the
wheel's C++ files are missing (``bench_pinocchio_cpp.missing``). Load averages before and after
are recorded (2 shared cores: a load above the core count means other processes ran meanwhile).

Run: ``python bench/bench_step.py [out_dir]`` or ``workbench bench --only step``. Results:
``bench/results/step.json``.
"""
from __future__ import annotations

import hashlib
import importlib.util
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
ROOT = HERE.parent
RESULTS = HERE / "results"
SOURCE = HERE / "cpp" / "step_bench.cpp"
EXAMPLE = ROOT / "derivations" / "examples" / "panda_pd_gravity.py"
STATES = 2000
REPEATS = 61
SEED = 20261219
DT = 1e-3  # 1 kHz
METHOD = "euler"
GOAL_NS = 2000.0
GOAL_RATIO = 1.0
AGREE_REL = 1e-10
#: controller_step (C, gcc -O2) against the CasADi VM of the same Function (issue 19: bit for bit or 1e-15)
VM_AGREE_REL = 1e-15
#: controller_step.c as the bundle's Makefile compiles it (CFLAGS = STRICT_CFLAGS -O2, PICFLAGS)
STEP_CFLAGS = ("-std=c99", "-pedantic", "-Wall", "-Werror", "-O2", "-fPIC")
SIDES = ("controller_step", "gravity_aba", "gravity_crba_nle_chol")
PINOCCHIO_SIDES = {
    "gravity_aba": "pinocchio::computeGeneralizedGravity + pinocchio::aba",
    "gravity_crba_nle_chol": "pinocchio::computeGeneralizedGravity + crba + nonLinearEffects + cholesky::decompose/solve",
}


def _pcpp():
    spec = importlib.util.spec_from_file_location("workbench_bench_pinocchio_cpp_for_step", HERE / "bench_pinocchio_cpp.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _load():
    try:
        return [round(float(x), 2) for x in os.getloadavg()]
    except OSError:
        return None


def missing():
    """Why the benchmark cannot run here (``None`` if it can)."""
    pcpp = _pcpp()
    reason = pcpp.missing()
    if reason is not None:
        return reason
    if not (pcpp._prefix() / "lib" / "libpinocchio_parsers.so").exists():
        return "the pin wheel has no libpinocchio_parsers"
    if not Path("/usr/include/eigen3/Eigen/Core").is_file():
        return "needs Eigen headers (Debian: apt-get install libeigen3-dev)"
    if not Path("/usr/include/urdf_model/model.h").is_file():
        return "needs urdfdom headers (Debian: apt-get install liburdfdom-headers-dev)"
    return None


def _link_flags(prefix):
    return [f"-L{prefix / 'lib'}", f"-Wl,-rpath,{prefix / 'lib'}", "-lpinocchio_default", "-lpinocchio_parsers"]


def build_object(log=print):
    """Compile (or reuse) ``step_bench.cpp`` into an object file; return its path."""
    import pinocchio

    pcpp = _pcpp()
    prefix = pcpp._prefix()
    flags = [*pcpp.CXXFLAGS, f"-I{prefix / 'include'}", "-I/usr/include/eigen3"]
    h = hashlib.sha256(SOURCE.read_bytes())
    h.update(" ".join(flags).encode())
    h.update(pinocchio.__version__.encode())
    from workbench.codegen import cache_root

    folder = cache_root() / "step_bench" / h.hexdigest()[:20]
    obj = folder / "step_bench.o"
    if obj.exists():
        return obj, flags
    cmd = ["g++", *flags, "-c", str(SOURCE), "-o", "{out}"]
    return pcpp.build_once(folder, obj.name, cmd, SOURCE, log), flags


def bench_design():
    """The panda example's design plus a Luenberger observer (the example has none)."""
    import workbench as wb

    base = wb.load_design(EXAMPLE)
    return base.with_changes(observer=wb.observers.luenberger(), name="panda_pd_gravity_luenberger",
                             title="panda: PD + gravity on a quintic move, fed by a Luenberger observer (bench_step)")


def _layout(section, key):
    return {name: (size, off) for name, size, off in section[key]}


def _states(design, n_states, seed):
    """Seeded rows ``t y yd qr qrd qrdd z`` about the design's joint range."""
    robot = design.robot
    model = robot.model
    n = robot.nv
    lo, hi = np.asarray(model.lowerPositionLimit, float), np.asarray(model.upperPositionLimit, float)
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n_states):
        y = rng.uniform(lo, hi)
        qhat = y + rng.normal(0.0, 0.02, n)
        qdhat = rng.uniform(-1.5, 1.5, n)
        yd = qdhat + rng.normal(0.0, 0.05, n)
        qr = y + rng.uniform(-0.3, 0.3, n)
        qrd, qrdd = rng.uniform(-1.0, 1.0, n), rng.uniform(-2.0, 2.0, n)
        t = rng.uniform(0.0, float(design.horizon))
        rows.append(np.concatenate([[t], y, yd, qr, qrd, qrdd, qhat, qdhat]))
    return np.array(rows)


def _write_states(path, rows, p0, Kp, Kd, L, nq, nv):
    with open(path, "w") as fh:
        fh.write(f"{len(rows)} {nq} {nv} {p0.size} {DT!r}\n")
        for vec in (p0, Kp, Kd, L.ravel(order="F")):
            fh.write(" ".join(repr(float(x)) for x in vec) + "\n")
        for r in rows:
            fh.write(" ".join(repr(float(x)) for x in r) + "\n")


def _stats(x):
    x = np.asarray(x, float)
    return {"median": round(float(np.median(x)), 1), "q25": round(float(np.percentile(x, 25)), 1),
            "q75": round(float(np.percentile(x, 75)), 1), "min": round(float(x.min()), 1), "max": round(float(x.max()), 1)}


def step_object(design, folder):
    """The design's bundle (euler ``controller_step``) in ``folder/bundle`` and its
    ``controller_step.o`` compiled as the bundle's Makefile does.

    Returns ``(object path, functions.json "controller_step" section, (Kp, Kd, L), bundle facts)``;
    refuses a design whose step is not the hand-written law's (PD + gravity, position-only
    Luenberger observer, ``z = [qhat, qdhat]``).
    """
    from workbench import codegen

    folder = Path(folder)
    nv = design.robot.nv
    t0 = time.monotonic()
    manifest = codegen.generate_bundle(design.robot, folder / "bundle", design=design, step_method=METHOD)
    gen_s = time.monotonic() - t0
    sec = manifest["controller_step"]
    if "skipped" in sec:
        raise RuntimeError(f"the bundle has no controller_step: {sec['skipped']}")
    src = folder / "bundle" / "controller_step.c"
    obj = folder / "controller_step.o"
    t0 = time.monotonic()
    p = subprocess.run(["gcc", *STEP_CFLAGS, "-c", str(src), "-o", str(obj)], capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"compiling controller_step.c failed: {p.stderr.strip()[:300]}")
    gcc_s = time.monotonic() - t0
    pl = _layout(sec, "p_layout")
    zl = [name for name, _, _ in sec["z_layout"]]
    if (zl != ["qhat", "qdhat"] or set(pl) != {"controller.Kp", "controller.Kd", "observer.L"}
            or design.controller.name != "pd_gravity" or pl["observer.L"][0] != 2 * nv * nv):
        raise RuntimeError(f"bench_step's hand-written law is PD + gravity with a position-only Luenberger observer; "
                           f"this design's z is {zl}, p {sec['p_layout']}")
    p0 = np.asarray(sec["p0"], float)
    block = lambda name: p0[pl[name][1]:pl[name][1] + pl[name][0]]  # noqa: E731
    Kp, Kd = block("controller.Kp"), block("controller.Kd")
    L = block("observer.L").reshape(2 * nv, nv, order="F")
    facts = {"generate_bundle_s": round(gen_s, 2), "controller_step_gcc_s": round(gcc_s, 2),
             "controller_step_c_bytes": src.stat().st_size, "instructions": sec["instructions"],
             "work": sec["work"], "z_layout": sec["z_layout"], "p_layout": sec["p_layout"]}
    return obj, sec, (Kp, Kd, L), facts


def run(out_dir=RESULTS, *, states=STATES, repeats=REPEATS, design=None, log=None):
    """Run the benchmark; write ``<out_dir>/step.json`` and return its content.

    ``design`` (default :func:`bench_design`) must be PD + gravity fed by a position-only
    Luenberger observer on a robot with revolute joints only (the hand-written law's).
    """
    log = log or (lambda msg: print(msg, file=sys.stderr))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    load0 = _load()
    result = {
        "benchmark": "step",
        "what": "controller_step (the bundle's generated C, euler, gcc -O2, called through its C API with buffers "
                "allocated once) vs the same law and observer update by hand with Pinocchio C++ (pin wheel), same "
                "process, same seeded states; ns per call, sweeps over the states with the sides interleaved",
        "machine": {"python": platform.python_version(), "platform": platform.platform(), "cpus": os.cpu_count()},
        "goals": {"controller_step_ns_max": GOAL_NS, "ratio_max": GOAL_RATIO, "agree_rel": AGREE_REL},
        "design": {
            "example": str(EXAMPLE.relative_to(ROOT)),
            "observer": "the example has no observer; the benchmark's design is the example's design() plus "
                        "wb.observers.luenberger() (default gains L1 = 200 I, L2 = 1e4 I, position measured)",
        },
    }
    reason = missing()
    if reason is not None:
        result["skipped"] = reason
        (out_dir / "step.json").write_text(json.dumps(result, indent=2) + "\n")
        log(f"step: skipped: {reason}")
        return result
    import casadi as ca
    import pinocchio

    from workbench.model import robots as wbrobots

    pcpp = _pcpp()
    if design is not None:
        result["design"] = {"observer": "a design given to run()"}
    design = design if design is not None else bench_design()
    robot = design.robot
    nq, nv = robot.nq, robot.nv
    result["design"].update({"name": design.name, "robot": robot.name, "nq": nq, "nv": nv,
                             "controller": design.controller.name, "observer_name": design.observer.name})
    result["versions"] = {"pinocchio": pinocchio.__version__, "casadi": ca.__version__}
    result.update({"states": states, "repeats": repeats, "seed": SEED, "dt": DT, "method": METHOD,
                   "cxxflags": list(pcpp.CXXFLAGS), "step_cflags": list(STEP_CFLAGS),
                   "pinocchio_sides": PINOCCHIO_SIDES})
    obj, cxx = build_object(log)
    result["cxx_command_flags"] = cxx
    result["hand_written_note"] = ("the Pinocchio sides read the same state memory through Eigen::Map, write into "
                                   "Eigen vectors sized once (no allocation in the loop), and use the model parsed "
                                   "from the same URDF with the same locked joints")
    lock = list(wbrobots._REGISTRY[robot.name].lock) if robot.name in wbrobots._REGISTRY else []
    with tempfile.TemporaryDirectory(prefix="bench-step-") as d:
        d = Path(d)
        step_obj, sec, gains, bundle = step_object(design, d)
        Kp, Kd, L = gains
        p0 = np.asarray(sec["p0"], float)
        result["bundle"] = bundle
        exe = d / "step_bench"
        p = subprocess.run(["g++", str(obj), str(step_obj), "-o", str(exe), *_link_flags(pcpp._prefix()), "-lm"],
                           capture_output=True, text=True)
        if p.returncode != 0:
            raise RuntimeError(f"linking step_bench failed: {p.stderr.strip()[:300]}")
        dc = design.discretize(METHOD)
        rows = _states(design, states, SEED)
        _write_states(d / "states.txt", rows, p0, Kp, Kd, L, nq, nv)
        load_run0 = _load()
        p = subprocess.run([str(exe), str(robot.urdf), str(d / "states.txt"), str(repeats), *lock],
                           capture_output=True, text=True)
        load_run1 = _load()
    if p.returncode != 0:
        raise RuntimeError(f"step_bench failed: {p.stderr.strip()[:300]}")
    out = json.loads(p.stdout)
    # controller_step (C) against the CasADi VM of design.discretize at the first states
    shown = np.asarray(out["generated_first_outputs"], float).reshape(-1, nv + 2 * nv)
    vm_rel = 0.0
    o = np.cumsum([0, 1, nq, nv, nq, nv, nv, 2 * nv])
    for k, got in enumerate(shown):
        r = rows[k]
        tau, zn = dc.step(DT, r[0], r[o[1]:o[2]], r[o[2]:o[3]], r[o[3]:o[4]], r[o[4]:o[5]], r[o[5]:o[6]], r[o[6]:o[7]], p0)
        for ref, g in ((tau, got[:nv]), (zn, got[nv:])):
            vm_rel = max(vm_rel, float(np.max(np.abs(g - ref)) / max(np.max(np.abs(ref)), 1e-300)))
    result["c_vs_casadi_vm"] = {"states": int(len(shown)), "max_rel_diff": vm_rel, "agree": bool(vm_rel <= VM_AGREE_REL)}
    agree = {}
    for side in PINOCCHIO_SIDES:
        df = out["diff"][side]
        rel = max(df["tau_rel"], df["z_next_rel"])
        agree[side] = {**df, "max_rel_diff": rel, "agree": bool(rel <= AGREE_REL)}
        log(f"  {side:22s} vs controller_step: max |diff| tau {df['tau_abs']:.2e}, z_next {df['z_next_abs']:.2e}; "
            f"relative {rel:.2e} ({'agree' if rel <= AGREE_REL else 'DISAGREE'} at {AGREE_REL:g})")
    result["agreement"] = agree
    result["ns_per_call"] = {side: _stats(out["ns"][side]) for side in SIDES}
    result["cpu_ns_per_call"] = {side: _stats(out["cpu_ns"][side]) for side in SIDES}
    result["ns_per_sweep_raw"] = out["ns"]
    result["cpu_ns_per_sweep_raw"] = out["cpu_ns"]
    summary = {}
    for clock in ("cpu_ns", "ns"):
        st = result[f"{clock}_per_call"]
        gen = st["controller_step"]["median"]
        ratios = {s: round(gen / st[s]["median"], 3) for s in PINOCCHIO_SIDES}
        paired = {s: round(float(np.median(np.asarray(out[clock]["controller_step"]) / np.asarray(out[clock][s]))), 3)
                  for s in PINOCCHIO_SIDES}
        anchors = {s: st[s]["median"] for s in PINOCCHIO_SIDES if agree[s]["agree"]}
        anchor = min(anchors, key=anchors.get) if anchors else None
        ratio = gen / anchors[anchor] if anchor else None
        summary[clock] = {"controller_step_ns": gen, "pinocchio_ns": anchors.get(anchor), "anchor": anchor,
                          "ratio": round(ratio, 3) if ratio is not None else None, "ratios": ratios,
                          "ratios_paired_median": paired, "ns_goal_met": bool(gen <= GOAL_NS),
                          "ratio_goal_met": bool(ratio is not None and ratio <= GOAL_RATIO)}
    main = summary["cpu_ns"]
    result["summary"] = {
        "clock": "thread CPU time (CLOCK_THREAD_CPUTIME_ID); the wall-clock figures are under 'wall'",
        **{k: main[k] for k in ("controller_step_ns", "pinocchio_ns", "anchor", "ratio", "ns_goal_met", "ratio_goal_met")},
        "goals_met": main["ns_goal_met"] and main["ratio_goal_met"],
        "all_agree": bool(all(a["agree"] for a in agree.values()) and result["c_vs_casadi_vm"]["agree"]),
        "wall": {k: summary["ns"][k] for k in ("controller_step_ns", "pinocchio_ns", "anchor", "ratio", "ns_goal_met",
                                               "ratio_goal_met")},
    }
    result["by_clock"] = summary
    for clock, label in (("cpu_ns", "CPU"), ("ns", "wall")):
        st = result[f"{clock}_per_call"]
        for side in SIDES:
            log(f"  {label:4s} {side:22s} {st[side]['median']:8.1f} ns/call  (q25 {st[side]['q25']:.1f}, "
                f"q75 {st[side]['q75']:.1f}, min {st[side]['min']:.1f})")
        sm = summary[clock]
        log(f"  {label:4s} ratio controller_step / {sm['anchor']}: {sm['ratio']}  goals: <= {GOAL_NS:g} ns "
            f"{'met' if sm['ns_goal_met'] else 'MISSED'}, ratio <= {GOAL_RATIO:g} {'met' if sm['ratio_goal_met'] else 'MISSED'}")
    ncpu = os.cpu_count() or 1
    result.update({"load_average_before": load0, "load_average_timing_before": load_run0,
                   "load_average_timing_after": load_run1, "load_average_after": _load()})
    result["machine_shared_while_measuring"] = bool(load_run0 and load_run1 and max(load_run0[0], load_run1[0]) > ncpu)
    result["shared_machine_note"] = ("the sides are interleaved sweep by sweep, so other processes on the shared cores slow "
                                     "all of them alike; the ratio is steadier than the ns")
    (out_dir / "step.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    from workbench.cli.bench import run_into

    run_into(run, Path(sys.argv[1]) if len(sys.argv) > 1 else RESULTS)
