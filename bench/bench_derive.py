"""Benchmarks of the symbolic model layer (issue 2).

1. ``workbench derive`` of the 7-joint arms xarm7 and z1, all checks included
   (goal: <= 20 s each on the 2-core machine).
2. Operation counts of M, h, C, Y for serial chains of 2 to 7 joints (goal:
   polynomial growth, ``M: count(7) / count(6) <= 1.6``).
3. Against the usual alternative, a SymPy Lagrange derivation (positions ->
   kinetic and potential energy -> ``M = d2T/dqd2``, Christoffel ``C``,
   ``g = dV/dq``, entries simplified as a user would), timed side by side with
   the workbench on planar chains of 2, 3, 4, ... joints, each SymPy run in a
   subprocess, all SymPy runs together stopped at ``sympy_budget_s`` (10 min by
   default).

Run: ``python bench/bench_derive.py [--budget SECONDS]`` or ``workbench bench --only derive``.
"""
from __future__ import annotations

import json
import multiprocessing as mp
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def chain_urdf(n, *, planar=False):
    """A serial chain of ``n`` revolute joints.

    ``planar``: point masses at the link ends, all axes +z, link length 0.5 m
    (the thesis arm generalised). Otherwise an anthropomorphic spatial chain
    (axes z, y, y, z, y, z, y, ...) with offsets and full inertias.
    """
    links = ['<link name="base"/>']
    joints = []
    spatial_axes = ["0 0 1", "0 1 0", "0 1 0", "0 0 1", "0 1 0", "0 0 1", "0 1 0"]
    for i in range(1, n + 1):
        if planar:
            inert = '<inertial><origin xyz="0.5 0 0"/><mass value="1"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial>'
            axis, xyz = "0 0 1", ("0 0 0" if i == 1 else "0.5 0 0")
        else:
            inert = ('<inertial><origin xyz="0.02 0.01 0.15"/><mass value="1.5"/>'
                     '<inertia ixx="0.02" iyy="0.025" izz="0.01" ixy="0.001" ixz="0.002" iyz="0.0015"/></inertial>')
            axis, xyz = spatial_axes[(i - 1) % len(spatial_axes)], ("0 0 0.1" if i == 1 else "0.03 0.02 0.3")
        links.append(f'<link name="l{i}">{inert}</link>')
        parent = "base" if i == 1 else f"l{i - 1}"
        joints.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="{xyz}" rpy="0 0 0"/><axis xyz="{axis}"/>'
            '<limit lower="-3.14" upper="3.14" effort="100" velocity="10"/></joint>'
        )
    return f'<robot name="chain{n}">' + "".join(links + joints) + "</robot>"


def _write(text, folder, name):
    p = Path(folder) / name
    p.write_text(text)
    return p


def sympy_lagrange(n, queue):
    """Planar n-link point-mass chain: M, C (Christoffel), g by SymPy, simplified."""
    import sympy as sp

    t0 = time.perf_counter()
    q = sp.symbols(f"q1:{n + 1}", real=True)
    qd = sp.symbols(f"qd1:{n + 1}", real=True)
    l, m, g = sp.Rational(1, 2), 1, sp.Rational(981, 100)
    x = y = 0
    ang = 0
    T = V = 0
    for i in range(n):
        ang = ang + q[i]
        x = x + l * sp.cos(ang)
        y = y + l * sp.sin(ang)
        xd = sum(sp.diff(x, q[k]) * qd[k] for k in range(n))
        yd = sum(sp.diff(y, q[k]) * qd[k] for k in range(n))
        T += sp.Rational(1, 2) * m * (xd**2 + yd**2)
        V += m * g * y
    M = sp.Matrix(n, n, lambda i, j: sp.trigsimp(sp.simplify(sp.diff(T, qd[i], qd[j]))))
    G = sp.Matrix([sp.simplify(sp.diff(V, q[i])) for i in range(n)])
    C = sp.zeros(n, n)
    for i in range(n):
        for j in range(n):
            C[i, j] = sp.simplify(sum(sp.Rational(1, 2) * (sp.diff(M[i, j], q[k]) + sp.diff(M[i, k], q[j]) - sp.diff(M[j, k], q[i])) * qd[k] for k in range(n)))
    queue.put({"n": n, "seconds": time.perf_counter() - t0, "ops_M": int(sp.count_ops(M))})


def run(out_dir=None, *, sympy_budget_s=600.0, max_sympy_n=8):
    import workbench as wb
    from workbench.report.derive import derive

    out_dir = Path(out_dir or HERE / "results")
    res = {"machine_note": "2-core CI machine; ratios taken side by side in one run"}
    # 1. derive of 7-joint arms, all checks
    res["derive_7dof"] = {}
    for name in ("xarm7", "z1"):
        t0 = time.perf_counter()
        d = derive(name, closed_forms=False)
        res["derive_7dof"][name] = {"seconds": time.perf_counter() - t0, "goal_s": 20.0, "verdicts": {c["id"]: c["verdict"] for c in d["checks"]}}
    # 2. operation counts on spatial chains
    counts = {}
    with tempfile.TemporaryDirectory() as tmp:
        for n in range(2, 8):
            sym = wb.load_robot(_write(chain_urdf(n), tmp, f"c{n}.urdf")).symbolic()
            oc = sym.operation_counts()
            counts[n] = {k: oc[k] for k in ("M", "h", "C", "Y")}
        res["operation_counts"] = counts
        res["growth_7_over_6"] = {k: counts[7][k] / counts[6][k] for k in ("M", "h", "C", "Y")}
        res["growth_goal_M"] = 1.6
        # 3. workbench vs SymPy Lagrange on planar chains
        rows = []
        spent = 0.0
        ctx = mp.get_context("fork")  # bench files are loaded by path: spawn could not re-import them
        for n in range(2, max_sympy_n + 1):
            t0 = time.perf_counter()
            robot = wb.load_robot(_write(chain_urdf(n, planar=True), tmp, f"p{n}.urdf"))
            sym = robot.symbolic()
            wb_s = time.perf_counter() - t0
            row = {"n": n, "workbench_s": wb_s, "workbench_ops_M": int(sym.M.n_instructions())}
            left = sympy_budget_s - spent
            if left <= 0:
                row["sympy"] = "not run: budget spent"
                rows.append(row)
                break
            qu = ctx.Queue()
            p = ctx.Process(target=sympy_lagrange, args=(n, qu))
            t0 = time.perf_counter()
            p.start()
            p.join(left)
            el = time.perf_counter() - t0
            spent += el
            if p.is_alive():
                p.terminate()
                p.join()
                row["sympy"] = f"stopped after {el:.0f} s (budget {sympy_budget_s:.0f} s)"
                rows.append(row)
                break
            r = qu.get()
            row["sympy_s"] = r["seconds"]
            row["sympy_ops_M"] = r["ops_M"]
            row["ratio_sympy_over_workbench"] = r["seconds"] / wb_s
            rows.append(row)
        res["sympy_vs_workbench"] = rows
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "derive.json").write_text(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    budget = 600.0
    if "--budget" in sys.argv:
        budget = float(sys.argv[sys.argv.index("--budget") + 1])
    from workbench.cli.bench import run_into

    print(json.dumps(run_into(run, RESULTS, sympy_budget_s=budget, name="derive"), indent=2))
