"""Section "Performance": the benchmark results recorded under ``bench/results`` by ``workbench bench``
(read, not re-run), as curated rows with their goals."""
from __future__ import annotations

import json

from workbench.report import Figure, Section, Table
from workbench.report.blocks import fmt_value, goal_met, png_bytes

from .common import ROOT

__all__ = ["performance_section", "bench_rows"]


_PCPP_COLUMNS = (("portable", "headers -O3"), ("native", "headers -O3 -march=native"), ("wheel", "wheel library"))


def performance_section(quick=False):
    """The benchmark ratios recorded under bench/results by `workbench bench`."""
    s = Section(
        "performance",
        "Performance",
        "Benchmark results as recorded by `workbench bench` (ratios measured side by side in one run on this 2-core machine). "
        "The report reads the recorded files; it does not re-run the benchmarks.",
    )
    res_dir = ROOT / "bench" / "results"
    files = sorted(f for f in res_dir.glob("*.json") if not f.name.startswith(".")) if res_dir.is_dir() else []  # not the output manifest
    if not files:
        s.blocks.append("No benchmark results recorded yet: run `workbench bench`.")
        return s
    for f in files:
        d = json.loads(f.read_text())
        if f.stem == "pinocchio_cpp" and any("portable" in r for r in d.get("rows", [])):
            s.blocks.extend(_pinocchio_cpp_blocks(d))
            s.data[f"bench-{f.stem}"] = d
            continue
        rows = bench_rows(f.stem, d)
        s.blocks.append(
            Table(
                f"bench-{f.stem}",
                ["quantity", "value", "goal", "goal met"],
                rows,
                f"Benchmark {f.stem}; full results in bench/results/{f.name} (copied to data/).",
                f"workbench bench --only {f.stem}",
            )
        )
        s.data[f"bench-{f.stem}"] = d
    if (res_dir / "derive.json").is_file():
        d = json.loads((res_dir / "derive.json").read_text())
        rows = d.get("sympy_vs_workbench", [])
        if rows:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt

            fig, ax = plt.subplots(figsize=(5, 3.2))
            n = [r["n"] for r in rows]
            ax.semilogy(n, [r["workbench_s"] for r in rows], "o-", label="workbench (CasADi SX)")
            ns = [r["n"] for r in rows if "sympy_s" in r]
            ax.semilogy(ns, [r["sympy_s"] for r in rows if "sympy_s" in r], "s-", label="SymPy Lagrange")
            from matplotlib.ticker import MaxNLocator

            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
            ax.set_xlabel("joints")
            ax.set_ylabel("derivation time (s)")
            ax.legend()
            ax.grid(True, which="both", alpha=0.3)
            s.blocks.append(Figure("bench-derive-sympy.png", png_bytes(fig), "Derivation time, workbench vs SymPy Lagrange, planar chains.", "workbench bench --only derive"))
    return s


def _pinocchio_cpp_blocks(d):
    """The generated C against Pinocchio in three columns (bench/results/pinocchio_cpp.json, as recorded)."""
    t = d.get("timing", {})
    cols = d.get("columns", {})
    flags = "; ".join(f"{c}: Pinocchio `{' '.join(cols.get(c, {}).get('cxx', []))}`, generated C "
                      f"`{' '.join(cols.get(c, {}).get('cflags_generated', []))}`" for c, _ in _PCPP_COLUMNS)
    text = (f"Generated C against Pinocchio's C++ in one process ({t.get('states', '?')} seeded states; {t.get('method', '')}; "
            f"second method, {t.get('second_method', '')}; clock: {t.get('clock', 'wall')}). Flags, {flags}. Each cell: ns generated / ns Pinocchio = ratio "
            "[10-90 % band of the per-sweep ratios] (best-of-loops ratio). Goals on the two header-compiled columns "
            f"(the wheel's precompiled library is shown for comparison only).")
    calls = cols.get("wheel", {}).get("calls_into_wheel_library")
    if calls:
        lib = [k for k, v in calls.items() if v]
        hdr = [k for k, v in calls.items() if not v]
        text += (" In the wheel column, " + (", ".join(lib) if lib else "no algorithm") + " run in the wheel's library"
                 + ("; " + ", ".join(hdr) + (" is" if len(hdr) == 1 else " are") + " not instantiated there for these "
                   "arguments and compiled from the headers into that program" if hdr else "") + " (from the program's undefined symbols).")
    notmet = d.get("goals_not_met", [])
    text += (" Goals not met: " + ", ".join(notmet) + "." if notmet else " Every goal is met in both header-compiled columns.")
    if not d.get("all_methods_agree", True):
        text += " The two timing methods disagree beyond the noise on: " + ", ".join(
            f"{r['robot']} {r['generated']}" for r in d.get("rows", []) if not r.get("methods_agree")) + "."
    rows = []
    for r in d.get("rows", []):
        cells = []
        for c, _ in _PCPP_COLUMNS:
            x = r.get(c, {})
            band = x.get("ratio_p10_p90", ["?", "?"])
            cells.append(f"{x.get('ns_generated', 0):.4g} / {x.get('ns_pinocchio', 0):.4g} = {x.get('ratio', 0):.3g} "
                         f"[{band[0]:.3g}-{band[1]:.3g}] ({x.get('ratio_loops', 0):.3g})")
        rows.append([f"{r['robot']}: {r['generated']} / {r['pinocchio']}", str(r.get("ops", "")), *cells,
                     f"<= {r['goal']:g}", "yes" if r.get("meets_goal") else "no",
                     "yes" if r.get("agree") else "no"])
    table = Table(
        "bench-pinocchio_cpp",
        ["generated / Pinocchio", "SX ops", *(f"{lab}: ns / ns = ratio" for _, lab in _PCPP_COLUMNS), "goal",
         "goal met (both header columns)", "outputs agree"],
        rows,
        "Benchmark pinocchio_cpp; full results in bench/results/pinocchio_cpp.json (copied to data/).",
        "workbench bench --only pinocchio_cpp",
    )
    return [text, table]


def bench_rows(name, d):
    """Curated rows of a benchmark result: the measured quantities and their goals."""
    rows = []
    if name == "derive":
        for r, v in d.get("derive_7dof", {}).items():
            rows.append([f"workbench derive --robot {r} (all checks): wall s", fmt_value(v["seconds"]), f"<= {v['goal_s']:g}"])
        for k, v in d.get("growth_7_over_6", {}).items():
            rows.append([f"SX operations of {k}: 7-joint chain / 6-joint chain", fmt_value(v), "<= 1.6" if k == "M" else "polynomial"])
        for r in d.get("sympy_vs_workbench", []):
            if "sympy_s" in r:
                rows.append([f"{r['n']} joints: SymPy Lagrange / workbench time", fmt_value(r["ratio_sympy_over_workbench"]), ""])
            else:
                rows.append([f"{r['n']} joints: SymPy Lagrange", r.get("sympy", ""), ""])
    elif name == "closed_loop":
        runs = d.get("case4", {}).get("runs", {})
        c = runs.get("cvodes_c", {}).get("wall_s")
        lab = {"cvodes_c": "CVODES on the generated C", "cvodes_vm": "CVODES on the CasADi VM",
               "scipy_lsoda": "SciPy LSODA", "scipy_radau": "SciPy Radau"}
        for k, v in runs.items():
            rows.append([f"15 s case 4, {lab.get(k, k)}: wall s", fmt_value(v.get("wall_s")), ""])
            if c and k.startswith("scipy"):
                rows.append([f"{lab.get(k, k)} / CVODES on the generated C: wall-time ratio", fmt_value(v["wall_s"] / c), ">= 20" if "lsoda" in k else ""])
        st = d.get("stiffness", [])
        steps = [(e["L4"], e["cvodes"]["nsteps"], e["cvodes"]["wall_s"]) for e in st if "cvodes" in e]
        for L4, n, w in steps:
            rows.append([f"stiffness L4 = {L4:.0e}: CVODES steps / wall s", f"{n} / {w:.3g}", ""])
        if steps:
            rows.append(["CVODES steps, largest / smallest L4", fmt_value(steps[-1][1] / steps[0][1]), "<= 3"])
    elif name == "sync":
        for r in d.get("scaling_block_jacobian", []):
            rows.append([f"5 s ch6-sync run, p = {r['p']} arms: wall s", fmt_value(r["wall_s"]), ""])
        if "growth_exponent_block" in d:
            rows.append(["wall-time growth exponent in p (block Jacobian)", fmt_value(d["growth_exponent_block"]), f"<= {d.get('goal_exponent', 1.5):g}"])
        if "growth_exponent_exact" in d:
            rows.append(["wall-time growth exponent in p (dense exact Jacobian, for comparison)", fmt_value(d["growth_exponent_exact"]), ""])
        for r in d.get("c_controller", {}).get("rows", []):
            rows.append([f"p-arm controller in C, p = {r['p']}: {r['ns_per_call']:.4g} ns per call against p x single arm "
                         f"{r['p_times_single_arm_ns']:.4g} ns (ratio)", fmt_value(r["ratio"]), ""])
    elif name == "check":
        rows.append([f"workbench check --source khan2015: wall s ({d.get('claims', '?')} claims)", fmt_value(d.get("total_seconds")),
                     f"<= {d['goal_seconds']:g}" if "goal_seconds" in d else ""])
        if "load_seconds" in d:
            rows.append(["loading the derivation files, s", fmt_value(d["load_seconds"]), ""])
        for k, n in sorted(d.get("verdicts", {}).items()):
            rows.append([f"claims that {k}", str(n), ""])
        for e in d.get("slowest", [])[:3]:
            rows.append([f"slowest claim {e['id']} ({e['kind']}, {e['method']}), s", fmt_value(e["seconds"]), ""])
        if "proven_share_of_holds" in d:
            rows.append(["khan2015: share of holds proven", fmt_value(d["proven_share_of_holds"]), ">= 0.85"])
        for k, n in sorted(d.get("proof_kinds", {}).items()):
            rows.append([f"khan2015: {k} proofs", str(n), ""])
        ex = d.get("examples")
        if ex:
            rows.append([f"workbench check --source derivations/examples: wall s ({ex.get('claims', '?')} claims)", fmt_value(ex.get("total_seconds")),
                         f"<= {ex['goal_seconds']:g}"])
            rows.append(["derivations/examples: share of holds proven", fmt_value(ex.get("proven_share_of_holds")), f">= {ex['goal_proven_share']:g}"])
            for k, n in sorted(ex.get("proof_kinds", {}).items()):
                rows.append([f"derivations/examples: {k} proofs", str(n), ""])
    elif name == "codegen":
        ns = d.get("ns_per_step", {})
        labels = {"c": "generated C", "vm": "CasADi VM (per call from Python)", "numpy": "NumPy reference"}
        goals = d.get("goals", {})
        for k, v in ns.items():
            goal = f"<= {goals['c_le_1us']['goal_ns']:g}" if k == "c" and "c_le_1us" in goals else ""
            rows.append([f"controller + observer step, {labels.get(k, k)}: ns", fmt_value(v), goal])
        r = d.get("ratios", {})
        rl = {"vm_over_c": "VM / C", "vm_serial_map_over_c": "VM serial map / C (no Python call overhead)",
              "numpy_over_c": "NumPy / C", "numpy_over_vm": "NumPy / VM"}
        for k, v in r.items():
            goal = f">= {goals['vm_over_c_ge_4']['goal']:g}" if k == "vm_over_c" and "vm_over_c_ge_4" in goals else ""
            rows.append([f"time ratio {rl.get(k, k.replace('_', ' '))}", fmt_value(v), goal])
        if "c_vs_vm_relerr" in d.get("correctness", {}):
            rows.append(["max relative |C - VM| at the benchmark state", fmt_value(d["correctness"]["c_vs_vm_relerr"]), "0 (round-off)"])
    elif name == "design":
        for k, v in d.get("designs", {}).items():
            rows.append([f"workbench simulate --design {k} (fresh compile cache, all in): s", fmt_value(v["cli_simulate_fresh_cache_s"]),
                         f"<= {v['goal_s']:g}"])
            g = v.get("per_run_goal_ratio", 1.5)
            rows.append([f"{k}: wb.simulate per run / integration alone", fmt_value(v["simulate_ratio"]), f"<= {g:g}"])
            if "sweep_ratio" in v:
                rows.append([f"{k}: wb.sweep per run / integration alone", fmt_value(v["sweep_ratio"]), f"<= {g:g}"])
        for k, v in d.get("scenarios", {}).items():
            rows.append([f"workbench simulate --scenario {k} (fresh compile cache, all in): s", fmt_value(v["cli_simulate_fresh_cache_s"]),
                         f"<= {v['goal_s']:g}"])
    elif name == "growth":
        ex, goals = d.get("exponents", {}), d.get("goals", {})
        for k, v in ex.items():
            g = goals.get("exponent_max", {}).get(k)
            rows.append([f"SX operations ~ n^k, 6-20 joints: k of {k}", fmt_value(v), f"<= {g:g}" if g else ""])
        for t, w in d.get("whole_bundle", {}).items():
            g = goals.get("build_s_max", {}).get(t)
            if "total_s" in w:
                rows.append([f"{t}: whole bundle, generate + gcc -O2: s", fmt_value(w["total_s"]), f"<= {g:g}" if g else ""])
                if t == "panda":
                    rows.append([f"{t}: whole bundle C: bytes", str(w["c_bytes"]), f"<= {goals.get('panda_c_bytes_max', 1e6):g}"])
            else:
                rows.append([f"{t}: whole bundle", "; ".join(f"{a}: {b}" for a, b in w.items()), ""])
    elif name == "pinocchio_cpp":
        for r in d.get("rows", []):
            rows.append([f"{r['robot']}: generated {r['generated']} / Pinocchio {r['pinocchio']} (ns {r['ns_generated']:.4g} / "
                         f"{r['ns_pinocchio']:.4g}; outputs agree: {'yes' if r.get('agree') else 'no'})", fmt_value(r["ratio"]),
                         f"<= {r['goal']:g}"])
    elif name == "sweep":
        pr, big, dk = d.get("per_run", {}), d.get("big", {}), d.get("dask", {})
        goals = pr.get("goals", {})
        if "sweep_over_integration" in pr:
            rows.append([f"{d.get('scenario', '')}: sweep per run / integration alone (interleaved blocks)",
                         fmt_value(pr["sweep_over_integration"]), f"<= {goals.get('sweep_over_integration <=', 1.2):g}"])
        if "lsoda_over_sweep_per_run" in pr:
            rows.append(["one SciPy LSODA run (numpy rhs) / sweep per run", fmt_value(pr["lsoda_over_sweep_per_run"]),
                         f">= {goals.get('lsoda_over_sweep_per_run >=', 20):g}"])
        if "wall_s" in big:
            rows.append([f"{big.get('runs')} runs, {big.get('mode', '')}: wall s", fmt_value(big["wall_s"]),
                         f"<= {big['goal_wall_s <=']:g}" if big.get("goal_wall_s <=") else ""])
        if "speedup_2_over_1" in dk:
            rows.append([f"Dask LocalCluster, {dk.get('runs')} runs: 2 workers / 1 worker speed-up", fmt_value(dk["speedup_2_over_1"]),
                         f">= {dk.get('goal_speedup >=', 1.7):g}"])
        if "load_average_before" in d:
            rows.append(["machine load average before / after (1 min)",
                         f"{d['load_average_before'][0]:.2f} / {d['load_average_after'][0]:.2f}", ""])
        cm = d.get("cost_model", {})
        if cm.get("table"):
            t64 = next((r["total_s"] for r in cm["table"] if r["workers"] == 64), None)
            if t64 is not None:
                rows.append(["1e6-run study on 64 Dask workers (cost model from the measured c and o): hours", fmt_value(t64 / 3600), ""])
    elif name == "mujoco":
        m = d.get("mujoco", {})
        rows.append([f"{d.get('horizon_s', 10):g} s of the panda example, {d.get('rate_hz', 1000):g} Hz control on MuJoCo "
                     f"({m.get('integrator', '')}, {m.get('timestep', 0) * 1e3:g} ms steps): run loop / mj_step in a Python loop",
                     fmt_value(d["ratio"]), f"<= {d.get('goal_ratio', 2):g}"])
        rows.append(["whole wb.simulate call / mj_step in a Python loop", fmt_value(d["whole_call_ratio"]), ""])
        rows.append(["run loop / mj_step(m, d, n) in C", fmt_value(d["ratio_vs_c_stepping"]), ""])
        rows.append(["overhead per control sample (sensor, controller_step, actuator): us", fmt_value(d["overhead_per_sample_us"]), ""])
    else:
        summ = d.get("summary")
        src = summ if isinstance(summ, dict) else {k: v for k, v in d.items() if isinstance(v, (int, float, str))}
        rows = [[k.replace("_", " "), fmt_value(v), ""] for k, v in src.items()]
    return [r + [goal_met(r[1], r[2])] for r in rows]

