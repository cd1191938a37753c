"""Benchmark: the chapter-6 p-arm synchronization loop, p = 3 ... 48 arms.

Two measurements, written to ``<out_dir>/sync.json``:

1. **Scaling of a 5 s run** (scenario ``ch6-sync``: loop resolution ``exact``, TVHGO (6.50)
   per arm, all-to-all coupling ``K_ij = 0.5 I``) for ``p = 3, 6, 12, 24, 48``: wall time of
   the CVODES integration (CasADi VM right-hand side; the build of the SX graph is timed
   separately), steps, right-hand-side operation count. The loop of (6.20) is solved with
   its structure (``solve_structured`` of ``derivations/khan2015/sync.py``: ``p`` solves of ``n x n`` plus a
   capacitance solve), and CVODES's Newton uses the block-diagonal Jacobian
   (``jacobian="block"``, ``O(p)``); the exact Jacobian (``jacobian="exact"``, dense through
   the all-to-all coupling: ``O(p^2)`` entries and an ``O(p^3)`` factorisation) is timed for
   ``p <= 12`` for comparison. The coupling is normalised, ``K_ij = I/(p - 1)``, so that every
   arm's total coupling ``sum_j K_ij = I`` is the one of ``ch6-sync`` at ``p = 3`` (``K_ij = 0.5 I``):
   with ``K_ij = 0.5 I`` fixed, the per-arm coupling grows like ``p`` and at ``p = 48`` CVODES's
   modified Newton with the block Jacobian does not get through even 0.5 s in 120 s (measured
   while writing this benchmark; the exact Jacobian would be needed, ``O(p^3)``). The growth exponent is the least-squares slope of
   ``log(wall)`` against ``log(p)``; goal ``<= 1.5``. Before timing, the block- and
   exact-Jacobian runs at ``p = 3`` are compared (same trajectory within the tolerances).
2. **Per-step cost in generated C** of the p-arm controller ``sync_controller`` ((6.18)-(6.28),
   accelerations as input) against ``p`` times the single-arm controller
   ``sync_arm_controller`` ((6.23)-(6.28)), both from CasADi's code generator compiled with
   ``gcc -O2`` and called N times in a C loop (``clock_gettime``), best of R repeats; the C
   outputs are compared with the CasADi VM before timing.

Run: ``python bench/bench_sync.py [out_dir]`` or ``workbench bench --only sync``.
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

import casadi as ca
import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
PS = (3, 6, 12, 24, 48)
PS_EXACT = (3, 6, 12)
PS_C = (1, 3, 12, 48)
GOAL_EXPONENT = 1.5
N_C, REPEATS = 20000, 5


def _run(p, jacobian):
    import workbench as wb
    from workbench.io.files import load_module, project_root

    sync_sim = load_module(project_root() / "derivations" / "khan2015" / "sync_sim.py")

    gain = 1.0 / (p - 1)  # K_ij of total = 1: every arm's sum_j K_ij = I, as ch6-sync (K_ij = 0.5 I at p = 3)
    sc = sync_sim._resolve(sync_sim.load_sync_scenario("ch6-sync"),
                           {"arms": p, "jacobian": jacobian, "coupling": {"kind": "all-to-all", "total": 1.0}})
    t0 = time.perf_counter()
    robot, sl, par, x0, resolved = sync_sim._build(sc)
    build = time.perf_counter() - t0
    grid = np.union1d(np.linspace(0, 5.0, 1001), [1.0])
    t1 = time.perf_counter()
    rhs, _, keep = sync_sim.cvodes_rhs(sl, "vm")
    X, stats = sync_sim.integrate(rhs, x0, par, grid, breaks=[1.0], solver=sc.get("solver"))
    del keep
    wall = time.perf_counter() - t1
    del wb
    return {"p": p, "jacobian": jacobian, "coupling_gain": gain, "wall_s": wall, "build_s": build, "nsteps": int(stats.get("nsteps", 0)),
            "nfevals": int(stats.get("nfevals", 0)), "n_call_jacF": int(stats.get("n_call_jacF", 0)),
            "t_wall_rhs_s": float(stats.get("t_wall_daeF", 0.0)), "t_wall_jac_s": float(stats.get("t_wall_jacF", 0.0)),
            "rhs_operations": int(sl.rhs.n_instructions()), "jac_operations": int(sl.jac.n_instructions()),
            "jac_nnz": int(sl.jac.sparsity_out(0).nnz()), "nx": int(sl.nx)}, X


def _slope(ps, ts):
    A = np.vstack([np.log(ps), np.ones(len(ps))]).T
    return float(np.linalg.lstsq(A, np.log(ts), rcond=None)[0][0])


# ---------------------------------------------------------------------------
_HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "gen.h"
%(arrays)s
int main(void) {
    casadi_int sz_arg, sz_res, sz_iw, sz_w, i, k;
    const casadi_real* arg[64]; casadi_real* res[64];
    casadi_int* iw; casadi_real* w; int mem; double best = 1e30;
    static casadi_real out[%(nout)d];
    %(fname)s_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    iw = (casadi_int*) malloc(sizeof(casadi_int) * (sz_iw + 1));
    w = (casadi_real*) malloc(sizeof(casadi_real) * (sz_w + 1));
    %(setargs)s
    %(setres)s
    mem = %(fname)s_checkout();
    for (k = 0; k < %(repeats)d; ++k) {
        struct timespec a, b; double ns;
        clock_gettime(CLOCK_MONOTONIC, &a);
        for (i = 0; i < %(n)d; ++i) { %(fname)s(arg, res, iw, w, mem); }
        clock_gettime(CLOCK_MONOTONIC, &b);
        ns = ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / %(n)d;
        if (ns < best) best = ns;
    }
    %(fname)s_release(mem);
    printf("ns %%.3f\n", best);
    for (i = 0; i < %(nout)d; ++i) printf("%%.17g\n", out[i]);
    return 0;
}
"""


def _c_time(fun, inputs, tmp):
    """Generate ``fun`` into C, call it in a loop; return (ns per call, outputs (flat), vm outputs)."""
    tmp = Path(tmp)
    cg = ca.CodeGenerator("gen.c", {"with_header": True, "casadi_real": "double"})
    cg.add(fun)
    cg.generate(str(tmp) + os.sep)
    arrays, setargs = [], []
    for i, v in enumerate(inputs):
        v = np.asarray(v, dtype=float).ravel(order="F")
        arrays.append(f"static const casadi_real in{i}[{max(v.size, 1)}] = {{{', '.join(f'{x:.17g}' for x in v) or '0'}}};")
        setargs.append(f"arg[{i}] = in{i};")
    sizes = [fun.sparsity_out(i).nnz() for i in range(fun.n_out())]
    off = np.cumsum([0] + sizes)
    setres = [f"res[{i}] = out + {int(off[i])};" for i in range(fun.n_out())]
    src = _HARNESS % {"arrays": "\n".join(arrays), "setargs": " ".join(setargs), "setres": " ".join(setres),
                      "fname": fun.name(), "nout": int(off[-1]), "repeats": REPEATS, "n": N_C}
    (tmp / "harness.c").write_text(src)
    exe = tmp / "harness"
    subprocess.run(["gcc", "-O2", "-I", str(tmp), str(tmp / "harness.c"), str(tmp / "gen.c"), "-lm", "-o", str(exe)],
                   check=True, capture_output=True)
    lines = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split()
    ns = float(lines[1])
    outc = np.array([float(x) for x in lines[2:]])
    vm = np.concatenate([np.asarray(ca.DM(o).nonzeros()) for o in fun.call([ca.DM(np.asarray(v, float)) for v in inputs])])
    return ns, outc, vm


def _controller_inputs(robot, p, rng):
    from workbench.io.files import load_module, project_root

    control = load_module(project_root() / "derivations" / "khan2015" / "controller.py")
    n, nth = robot.nv, control.theta_size(robot)
    g = np.r_[[2.0] * n, [5.0, 8.0][:n] if n == 2 else [5.0] * n, 0.2, 0.1, 0.03, 0.03, [0.5] * nth]
    Q = np.column_stack([np.linspace(0.5, 0.6, p), np.zeros(p)]).T + 0.01 * rng.normal(size=(n, p))
    return [0.5, Q, 0.1 * rng.normal(size=(n, p)), rng.normal(size=(n, p)), [0.24, 0.44], [0.44, -0.24], [-0.24, -0.44],
            np.full((1, p), 0.05), np.full((1, p), 0.03), np.full((nth, p), 0.01), g]


def run(out_dir=RESULTS):
    import workbench as wb
    from workbench.io.files import load_module, project_root

    sync = load_module(project_root() / "derivations" / "khan2015" / "sync.py")  # the study's module (never in workbench/)

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    # correctness before timing: block and exact Jacobians give the same p = 3 trajectory
    rb, Xb = _run(3, "block")
    re_, Xe = _run(3, "exact")
    agree = float(np.max(np.abs(Xb - Xe)[:, :2]))
    scaling = []
    for p in PS:
        r, _ = _run(p, "block")
        scaling.append(r)
    exact = [re_] + [_run(p, "exact")[0] for p in PS_EXACT[1:]]
    slope = _slope([r["p"] for r in scaling], [r["wall_s"] for r in scaling])
    slope_exact = _slope([r["p"] for r in exact], [r["wall_s"] for r in exact])
    # C per-step cost of the controller
    robot = wb.load_robot("thesis-arm")
    rng = np.random.default_rng(20150406)
    arm = sync.arm_controller(robot)
    arm_in = [0.5, [0.5, 0.0], [0.0, 0.0], [0.2, 0.4], [0.4, -0.1], [-0.2, -0.4], 0.05, 0.03, [0.01, 0.01],
              _controller_inputs(robot, 1, rng)[-1]]
    c_rows = []
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "arm").mkdir()
        ns_arm, oc, ov = _c_time(arm, arm_in, Path(tmp) / "arm")
        if not np.allclose(oc, ov, rtol=1e-10, atol=1e-10):
            raise RuntimeError("generated C of sync_arm_controller disagrees with the CasADi VM")
        for p in PS_C:
            f = sync.sync_controller(robot, p)
            (Path(tmp) / f"p{p}").mkdir()
            ns, oc, ov = _c_time(f, _controller_inputs(robot, p, rng), Path(tmp) / f"p{p}")
            err = float(np.max(np.abs(oc - ov)) / (1 + np.max(np.abs(ov))))
            if err > 1e-10:
                raise RuntimeError(f"generated C of sync_controller (p={p}) disagrees with the CasADi VM ({err:.3g})")
            c_rows.append({"p": p, "ns_per_call": ns, "p_times_single_arm_ns": p * ns_arm, "ratio": ns / (p * ns_arm),
                           "operations": int(f.n_instructions()), "c_vs_vm_max_rel_diff": err})
    gcc = subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    res = {
        "benchmark": "sync",
        "what": "5 s run of ch6-sync (loop exact, TVHGO (6.50)) for p arms; C per-call cost of the p-arm controller",
        "machine": {"platform": platform.platform(), "python": sys.version.split()[0], "casadi": ca.__version__,
                    "cpus": os.cpu_count(), "compiler": gcc},
        "correctness": {"block_vs_exact_jacobian_p3_max_abs_state_diff": agree, "tolerance_note": "reltol 1e-7, abstol 1e-9"},
        "scaling_block_jacobian": scaling,
        "growth_exponent_block": slope,
        "goal_exponent": GOAL_EXPONENT,
        "goal_met": bool(slope <= GOAL_EXPONENT),
        "scaling_exact_jacobian": exact,
        "growth_exponent_exact": slope_exact,
        "c_controller": {"single_arm_ns": ns_arm, "rows": c_rows, "n_calls": N_C, "repeats": REPEATS, "cflags": ["-O2"]},
    }
    (out_dir / "sync.json").write_text(json.dumps(res, indent=2) + "\n")
    return res


if __name__ == "__main__":
    from workbench.cli.bench import run_into

    r = run_into(run, Path(sys.argv[1]) if len(sys.argv) > 1 else RESULTS)
    print(json.dumps({k: r[k] for k in ("growth_exponent_block", "goal_met", "growth_exponent_exact", "correctness")}, indent=1))
    for row in r["scaling_block_jacobian"]:
        print(f"p={row['p']:3d}  wall {row['wall_s']:.3f} s  steps {row['nsteps']}  rhs ops {row['rhs_operations']}")
    for row in r["scaling_exact_jacobian"]:
        print(f"p={row['p']:3d}  exact-Jacobian wall {row['wall_s']:.3f} s")
    print(f"single-arm controller in C: {r['c_controller']['single_arm_ns']:.1f} ns")
    for row in r["c_controller"]["rows"]:
        print(f"p={row['p']:3d}  C {row['ns_per_call']:.1f} ns  vs p x single {row['p_times_single_arm_ns']:.1f} ns  ratio {row['ratio']:.2f}")
