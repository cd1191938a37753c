"""Benchmark: one controller + observer step in generated C, in the CasADi VM, in numpy.

The step is what the closed loop evaluates per right-hand-side call: the robust
adaptive controller (5.4)-(5.11) fed by the observer's estimates, then the constant
high-gain observer (5.28)-(5.29) with that torque::

    tau, ahat_dot, etahat_dot, Thetahat_dot = controller(t, x1hat, x2hat, qr, qrd, qrdd,
                                                         ahat, etahat, Thetahat, p_c)
    x1hat_dot, x2hat_dot = observer_chgo(x1hat, x2hat, y, x2, tau, p_o)

measured side by side in one run, at the documented example state of
:func:`workbench.codegen.example_inputs` (thesis arm, section 5.6 gains):

* ``c``: the generated bundle compiled with ``gcc -O2``, a C loop calling
  ``controller`` and ``observer_chgo`` N times (``clock_gettime``), best of R repeats;
* ``vm``: the same two ``casadi.Function`` objects called from Python (per call);
* ``numpy``: a plain numpy implementation of the same step for the thesis arm (closed
  forms of the point-mass arm's ``M0, h0, M0dot, J, Phi``), called from Python.

Before timing, all three are evaluated at the same inputs and compared (the C output
is printed by the harness): a benchmark of a wrong implementation is not reported as a
result. Goals: <= 1 us per step in C, >= 4x faster than the VM.

Run: ``python bench/bench_codegen.py [out_dir]`` or ``workbench bench --only codegen``.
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
N_C = 200_000  # C steps per repeat
N_PY = 2_000  # Python calls per repeat
REPEATS = 5
GOAL_C_NS = 1000.0
GOAL_VM_RATIO = 4.0


# ---------------------------------------------------------------------------
# numpy reference implementation (thesis arm: point masses at the link ends)
# ---------------------------------------------------------------------------
def numpy_step_factory(m1, m2, l1, l2, g):
    """A numpy ``step(inputs_c, inputs_o_without_tau) -> (tau, ahat_dot, etahat_dot, Thetahat_dot, x1d, x2d)``.

    Closed forms of the 2R point-mass arm in the vertical plane (angles from the
    horizontal): ``M`` (3.3) with ``lbar^2 = l1^2 + l2^2 + 2 l1 l2 c2`` (derived, not the
    printed form), ``h`` (3.20), ``dM/dt``, the linear tip Jacobian in world axes (x, y, z
    rows; the arm moves in x-z) and ``Phi = dh/d(m1, m2)``.
    """
    l1l2 = l1 * l2

    def M(q, mm1=m1, mm2=m2):
        c2 = np.cos(q[1])
        m12 = mm2 * (l2 * l2 + l1l2 * c2)
        return np.array([[mm1 * l1 * l1 + mm2 * (l1 * l1 + l2 * l2 + 2 * l1l2 * c2), m12], [m12, mm2 * l2 * l2]])

    def h_phi(q, v):
        s2, c1, c12 = np.sin(q[1]), np.cos(q[0]), np.cos(q[0] + q[1])
        cor2 = -l1l2 * s2 * (2 * v[0] * v[1] + v[1] * v[1])
        cen2 = l1l2 * s2 * v[0] * v[0]
        Phi = np.array([[g * l1 * c1, cor2 + g * l1 * c1 + g * l2 * c12], [0.0, cen2 + g * l2 * c12]])
        return Phi @ np.array([m1, m2]), Phi

    def Mdot(q, v):
        a = -m2 * l1l2 * np.sin(q[1]) * v[1]
        return np.array([[2 * a, a], [a, 0.0]])

    def Jlin(q):
        s1, c1 = np.sin(q[0]), np.cos(q[0])
        s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
        return np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [0.0, 0.0], [l1 * c1 + l2 * c12, l2 * c12]])

    def controller(t, q, qd, qr, qrd, qrdd, ahat, etahat, Thetahat, p):
        """(5.4)-(5.11), reading Sr = qrdd + Lambda edot."""
        K, Lam = p[0:2], p[2:4]
        delta, sigma, gamma_a, gamma_eta = p[4], p[5], p[6], p[7]
        Gam = p[8:10]
        e, edot = qr - q, qrd - qd
        S = edot + Lam * e  # (5.4)
        Sr = qrdd + Lam * edot  # (5.5)
        h0, Phi = h_phi(q, qd)
        J = Jlin(q)
        nS, nSr = np.sqrt(S @ S), np.sqrt(Sr @ Sr)
        JS = J @ S
        nJS = np.sqrt(JS @ JS)
        d3 = delta * np.exp(-sigma * t) / 3
        tau_a1 = ahat * S * (0.5 + ahat / (nS * ahat + d3) + ahat * (Sr @ Sr) / (nSr * nS * ahat + d3))  # (5.7)
        tau_a2 = Phi @ Thetahat + etahat**2 * (J.T @ JS) / (nJS * etahat + d3)  # (5.8)
        tau = h0 + M(q) @ Sr + (0.5 * Mdot(q, qd)) @ S + K * S + tau_a1 + tau_a2  # (5.6)
        ahat_dot = gamma_a * ((nSr + 1) * nS + 0.5 * (S @ S))  # (5.9)
        etahat_dot = gamma_eta * nJS  # (5.10)
        Thetahat_dot = Gam * (Phi.T @ S)  # (5.11)
        return tau, ahat_dot, etahat_dot, Thetahat_dot

    def observer(x1hat, x2hat, y, x2, tau, p):
        """(5.28)-(5.29) with scalar gains."""
        L1, L2, L3, L4 = p
        h0, _ = h_phi(x1hat, x2hat)
        acc = np.linalg.solve(M(x1hat), tau - h0)
        e1, e2 = y - x1hat, x2 - x2hat
        return x2hat + L1 * e1 + L2 * e2, acc + L3 * e1 + L4 * e2

    def step(ci, oi):
        tau, ad, ed, thd = controller(*ci)
        x1d, x2d = observer(*oi[:4], tau, oi[5])
        return tau, ad, ed, thd, x1d, x2d

    return step


# ---------------------------------------------------------------------------
# C harness
# ---------------------------------------------------------------------------
def _c_array(name, vals):
    return f"static const casadi_real {name}[{len(vals)}] = {{{', '.join(f'{v:.17g}' for v in vals)}}};"


def harness_source(ctrl_in, obs_in, n):
    """C source of the timing harness (inputs embedded, ``tau`` fed from controller to observer)."""
    lines = ["#define _POSIX_C_SOURCE 199309L", "#include <stdio.h>", "#include <stdlib.h>", "#include <time.h>",
             '#include "workbench_gen.h"', ""]
    for k, v in ctrl_in.items():
        lines.append(_c_array(f"c_{k}", list(v)))
    for k, v in obs_in.items():
        if k != "tau":
            lines.append(_c_array(f"o_{k}", list(v)))
    cnames = list(ctrl_in)
    onames = list(obs_in)
    lines += [
        "",
        "static double now_ns(void) {",
        "    struct timespec ts;",
        "    clock_gettime(CLOCK_MONOTONIC, &ts);",
        "    return 1e9 * (double) ts.tv_sec + (double) ts.tv_nsec;",
        "}",
        "",
        "int main(int argc, char** argv) {",
        "    long n_steps = argc > 1 ? atol(argv[1]) : 100000, i;",
        "    int repeats = argc > 2 ? atoi(argv[2]) : 5, r, k;",
        f"    casadi_real t = c_t[0], tau[{n}], ahat_dot[1], etahat_dot[1], thd[64], x1d[{n}], x2d[{n}];",
        "    const casadi_real* carg[controller_SZ_ARG];",
        "    casadi_real* cres[controller_SZ_RES];",
        "    casadi_int ciw[controller_SZ_IW + 1];",
        "    casadi_real cw[controller_SZ_W + 1];",
        "    const casadi_real* oarg[observer_chgo_SZ_ARG];",
        "    casadi_real* ores[observer_chgo_SZ_RES];",
        "    casadi_int oiw[observer_chgo_SZ_IW + 1];",
        "    casadi_real ow[observer_chgo_SZ_W + 1];",
        "    double best = 1e300, best_c = 1e300, best_o = 1e300, t0, t1;",
        "    volatile double sink = 0.0;",
        "    int cmem, omem;",
    ]
    for k, name in enumerate(cnames):
        lines.append(f"    carg[{k}] = {'&t' if name == 't' else 'c_' + name};")
    for k, name in enumerate(onames):
        lines.append(f"    oarg[{k}] = {'tau' if name == 'tau' else 'o_' + name};")
    lines += [
        "    cres[0] = tau; cres[1] = ahat_dot; cres[2] = etahat_dot; cres[3] = thd;",
        "    ores[0] = x1d; ores[1] = x2d;",
        "    controller_incref(); observer_chgo_incref();",
        "    cmem = controller_checkout(); omem = observer_chgo_checkout();",
        "    /* one step at the documented state, printed for the correctness check */",
        "    if (controller(carg, cres, ciw, cw, cmem) || observer_chgo(oarg, ores, oiw, ow, omem)) return 1;",
        '    printf("tau"); for (k = 0; k < %d; ++k) printf(" %%.17g", tau[k]); printf("\\n");' % n,
        '    printf("x1hat_dot"); for (k = 0; k < %d; ++k) printf(" %%.17g", x1d[k]); printf("\\n");' % n,
        '    printf("x2hat_dot"); for (k = 0; k < %d; ++k) printf(" %%.17g", x2d[k]); printf("\\n");' % n,
        "    for (r = 0; r < repeats; ++r) {",
        "        t0 = now_ns();",
        "        for (i = 0; i < n_steps; ++i) {",
        "            t = c_t[0] + 1e-9 * (double) (i & 1023);",
        "            controller(carg, cres, ciw, cw, cmem);",
        "            observer_chgo(oarg, ores, oiw, ow, omem);",
        "            sink += x2d[0];",
        "        }",
        "        t1 = now_ns();",
        "        if ((t1 - t0) / (double) n_steps < best) best = (t1 - t0) / (double) n_steps;",
        "        t0 = now_ns();",
        "        for (i = 0; i < n_steps; ++i) {",
        "            t = c_t[0] + 1e-9 * (double) (i & 1023);",
        "            controller(carg, cres, ciw, cw, cmem);",
        "            sink += tau[0];",
        "        }",
        "        t1 = now_ns();",
        "        if ((t1 - t0) / (double) n_steps < best_c) best_c = (t1 - t0) / (double) n_steps;",
        "        t0 = now_ns();",
        "        for (i = 0; i < n_steps; ++i) {",
        "            observer_chgo(oarg, ores, oiw, ow, omem);",
        "            sink += x2d[0];",
        "        }",
        "        t1 = now_ns();",
        "        if ((t1 - t0) / (double) n_steps < best_o) best_o = (t1 - t0) / (double) n_steps;",
        "    }",
        "    controller_release(cmem); observer_chgo_release(omem);",
        "    controller_decref(); observer_chgo_decref();",
        '    printf("ns_per_step %.6g\\nns_controller %.6g\\nns_observer %.6g\\nsink %.17g\\n",'
        " best, best_c, best_o, (double) sink);",
        "    return 0;",
        "}",
        "",
    ]
    return "\n".join(lines)


def _best_per_call(fn, n, repeats):
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter_ns() - t0) / n)
    return best


def _relerr(a, b):
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


def study_functions(robot):
    """The Khan (2015) study's controller (5.4)-(5.11) and CHGO (5.28)-(5.29) Functions."""
    from workbench.codegen import renamed
    from workbench.io.files import load_module, project_root

    study = project_root() / "derivations" / "khan2015"
    ctl, obs = load_module(study / "controller.py"), load_module(study / "observers.py")
    return renamed(ctl.robust_adaptive_controller(robot), "controller"), renamed(obs.chgo(robot), "observer_chgo")


def documented_inputs(robot, fun):
    """The documented state (section 5.6 start): q = [0.5, 0], qd = 0 at t = 0.5 with the reference
    0.5 [sin t, cos t], ahat = 0.02, etahat = 0.01, Thetahat = 0.01, section 5.6 gains; observer
    estimates x1hat = q + 0.01, x2hat = qd - 0.02, y = q, x2 = qd, tau = linspace(1, 2, n)."""
    import numpy as np

    from workbench.codegen import EXAMPLE_T

    n = robot.nv
    t = EXAMPLE_T
    ph = t + np.array([0.0, np.pi / 2])
    q, qd = np.array([0.5, 0.0]), np.zeros(n)
    gains = {"controller": [2.0, 2.0, 5.0, 8.0, 0.2, 0.1, 0.03, 0.03, 0.5, 0.5],
             "observer_chgo": [51.0, 1.0, 50.0, 1.0 + 100.0**4]}
    base = {"t": [t], "q": q, "qd": qd, "qr": 0.5 * np.sin(ph), "qrd": 0.5 * np.cos(ph), "qrdd": -0.5 * np.sin(ph),
            "ahat": [0.02], "etahat": [0.01], "Thetahat": [0.01, 0.01], "x1hat": q + 0.01, "x2hat": qd - 0.02,
            "y": q, "x2": qd, "tau": np.linspace(1.0, 2.0, n), "p": gains[fun.name()]}
    return {k: np.asarray(base[k], dtype=float).ravel() for k in fun.name_in()}


def run(out_dir=RESULTS, *, n_c=N_C, n_py=N_PY, repeats=REPEATS):
    """Run the benchmark; write ``<out_dir>/codegen.json`` and return its content."""
    import casadi as ca

    import workbench as wb
    from workbench import codegen as cg
    from workbench.errors import WorkbenchError
    from workbench.model.point_masses import point_mass_values as thesis_values

    robot = wb.load_robot("thesis-arm")
    ctrl, obs = study_functions(robot)
    ci = documented_inputs(robot, ctrl)
    # the controller is fed the observer's estimates (output feedback, as in the closed loop)
    oi = documented_inputs(robot, obs)
    ci["q"], ci["qd"] = oi["x1hat"], oi["x2hat"]
    n = robot.nv

    # --- VM: one step, then timing ------------------------------------------------
    cargs = [ca.DM(ci[k]) for k in ctrl.name_in()]

    oargs = {k: ca.DM(oi[k]) for k in obs.name_in()}

    def vm_step():  # arguments pre-converted to DM: the VM's per-call cost, not numpy conversion
        tau = ctrl(*cargs)[0]
        return obs(oargs["x1hat"], oargs["x2hat"], oargs["y"], oargs["x2"], tau, oargs["p"])

    vm_tau = np.asarray(ctrl(*cargs)[0]).ravel()
    vm_obs = [np.asarray(o).ravel() for o in vm_step()]

    # --- numpy ---------------------------------------------------------------------
    v = thesis_values(robot)
    step = numpy_step_factory(v["m1"], v["m2"], v["l1"], v["l2"], v["g"])
    np_ci = [ci[k] if ci[k].size > 1 or k in ("q", "qd", "qr", "qrd", "qrdd", "Thetahat", "p") else float(ci[k][0])
             for k in ctrl.name_in()]
    np_oi = [oi[k] for k in obs.name_in()]
    np_out = step(np_ci, np_oi)
    err_np = max(_relerr(np_out[0], vm_tau), _relerr(np_out[4], vm_obs[0]), _relerr(np_out[5], vm_obs[1]))
    if not err_np <= 1e-10:
        raise WorkbenchError(f"numpy step differs from the VM: rel. error {err_np:.3g}")

    # --- C ---------------------------------------------------------------------------
    with tempfile.TemporaryDirectory(prefix="bench_codegen-") as tmp:
        tmp = Path(tmp)
        cg.generate_bundle(robot, tmp / "bundle", functions=[ctrl, obs])
        src = harness_source(ci, {k: oi[k] for k in obs.name_in()}, n)
        (tmp / "harness.c").write_text(src)
        flags = ["-std=c99", "-pedantic", "-Wall", "-Werror", "-O2"]
        cmd = ["gcc", *flags, f"-I{tmp / 'bundle'}", str(tmp / "harness.c"), str(tmp / "bundle" / "workbench_gen.c"),
               "-lm", "-o", str(tmp / "harness")]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            raise WorkbenchError(f"compiling the harness failed: {p.stderr.strip()[:300]}")
        p = subprocess.run([str(tmp / "harness"), str(n_c), str(repeats)], capture_output=True, text=True, timeout=600)
        if p.returncode != 0:
            raise WorkbenchError(f"harness failed: {p.stderr.strip()[:300]}")
        gcc = subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    out = {}
    for line in p.stdout.splitlines():
        key, *vals = line.split()
        out[key] = [float(x) for x in vals]
    err_c = max(_relerr(out["tau"], vm_tau), _relerr(out["x1hat_dot"], vm_obs[0]), _relerr(out["x2hat_dot"], vm_obs[1]))
    if not err_c <= 1e-12:
        raise WorkbenchError(f"C step differs from the VM: rel. error {err_c:.3g}")

    # --- timing side by side -----------------------------------------------------------
    vm_ns = _best_per_call(vm_step, n_py, repeats)
    vm_ctrl_ns = _best_per_call(lambda: ctrl(*cargs), n_py, repeats)
    np_ns = _best_per_call(lambda: step(np_ci, np_oi), n_py, repeats)
    # extra: the VM's own evaluation cost without Python's per-call overhead (serial map)
    sx_c = ctrl.sx_in()
    sx_o = obs.sx_in()
    tau_sx = ctrl.call(sx_c)[0]
    step_sx = ca.Function("step", sx_c + [s for k, s in zip(obs.name_in(), sx_o) if k != "tau"],
                          ctrl.call(sx_c) + obs.call([tau_sx if k == "tau" else s for k, s in zip(obs.name_in(), sx_o)]))
    n_map = 20_000
    mapped = step_sx.map(n_map, "serial")
    margs = [ca.repmat(a, 1, n_map) for a in cargs] + [ca.repmat(oargs[k], 1, n_map) for k in obs.name_in() if k != "tau"]
    vm_map_ns = _best_per_call(lambda: mapped(*margs), 1, repeats) / n_map
    c_ns = out["ns_per_step"][0]
    result = {
        "benchmark": "codegen",
        "what": "controller (5.4)-(5.11) + observer_chgo (5.28)-(5.29), one step at the documented state",
        "robot": robot.name,
        "state": {k: v.tolist() for k, v in ci.items()},
        "observer_inputs": {k: v.tolist() for k, v in oi.items()},
        "ns_per_step": {"c": c_ns, "vm": vm_ns, "numpy": np_ns},
        "ns_parts": {
            "c_controller": out["ns_controller"][0],
            "c_observer": out["ns_observer"][0],
            "vm_controller": vm_ctrl_ns,
            "vm_serial_map_per_step": vm_map_ns,
        },
        "notes": "vm = per call from Python (the comparison asked for); vm_serial_map_per_step = the same "
                 "step mapped serially over many columns in one call, i.e. the VM's evaluation cost without "
                 "Python's per-call overhead",
        "ratios": {"vm_over_c": vm_ns / c_ns, "vm_serial_map_over_c": vm_map_ns / c_ns, "numpy_over_c": np_ns / c_ns, "numpy_over_vm": np_ns / vm_ns},
        "goals": {
            "c_le_1us": {"goal_ns": GOAL_C_NS, "met": bool(c_ns <= GOAL_C_NS)},
            "vm_over_c_ge_4": {"goal": GOAL_VM_RATIO, "met": bool(vm_ns / c_ns >= GOAL_VM_RATIO)},
        },
        "correctness": {"c_vs_vm_relerr": err_c, "numpy_vs_vm_relerr": err_np, "tau_vm": vm_tau.tolist()},
        "settings": {"n_c": n_c, "n_py": n_py, "repeats": repeats, "timing": "best of repeats, per step",
                     "cflags": flags, "compiler": gcc},
        "machine": {"python": sys.version.split()[0], "platform": platform.platform(),
                    "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                    "casadi": ca.__version__, "numpy": np.__version__},
    }
    result["summary"] = {
        "c_ns": round(c_ns, 1),
        "vm_ns": round(vm_ns, 1),
        "numpy_ns": round(np_ns, 1),
        "vm_over_c": round(vm_ns / c_ns, 1),
        "vm_map_over_c": round(vm_map_ns / c_ns, 1),
        "numpy_over_c": round(np_ns / c_ns, 1),
        "goals_met": all(g["met"] for g in result["goals"].values()),
    }
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tmpf = out_dir / ".codegen.json.tmp"
    tmpf.write_text(json.dumps(result, indent=2) + "\n")
    os.replace(tmpf, out_dir / "codegen.json")
    return result


if __name__ == "__main__":
    from workbench.cli.bench import run_into

    res = run_into(run, Path(sys.argv[1]) if len(sys.argv) > 1 else RESULTS)
    print(json.dumps(res["summary"], indent=2))
