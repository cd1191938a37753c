"""The sections of ``workbench report``, each built from computations run now.

One builder per section, in report order: model, audit, stability, generated
code, simulations, synchronization, performance. Each returns a
:class:`~workbench.report.Section`.
"""
from __future__ import annotations

import functools
import io
import json
from pathlib import Path

import numpy as np

from .report import Figure, Section, Table

__all__ = [
    "model_section",
    "audit_section",
    "stability_section",
    "codegen_section",
    "simulations_section",
    "synchronization_section",
    "performance_section",
]

ROOT = Path(__file__).resolve().parent.parent


def _png(fig):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


# ----------------------------------------------------------------------------
def model_section(quick=False):
    """Closed forms of the thesis arm with symbolic parameters, and the property verdicts."""
    from .derive import derive

    d = derive("thesis-arm", closed_forms=True, samples=50 if quick else 200)
    s = Section(
        "model",
        "The model (chapter 3)",
        "The thesis arm (urdf/thesis_arm.urdf) walked from its Pinocchio model into CasADi SX, "
        "converted to SymPy and simplified, with symbolic masses m1, m2, lengths l1, l2 and gravity g. "
        "Every expression below is derived, not typed; the printed (3.3)-(3.25) are compared with it in the audit section.",
    )
    cf = d["closed_forms"]["functions"]
    for name in ("M", "g", "h", "C", "J"):
        s.blocks.append(("math", cf[name]["mathml"], cf[name]["latex"]))
    s.blocks.append(
        Table(
            "model-functions",
            ["function", "inputs", "output", "SX operations"],
            [[f["name"], ", ".join(i["name"] for i in f["inputs"]), "x".join(map(str, f["outputs"][0]["shape"])), f["operations"]] for f in d["functions"]],
            "Symbolic functions of the thesis arm (URDF values).",
            "workbench derive --robot thesis-arm",
        )
    )
    s.blocks.append(
        Table(
            "model-properties",
            ["id", "statement", "verdict", "method", "evidence"],
            [[c["id"], c["statement"], c["verdict"], c["method"], c["summary"]] for c in d["checks"]],
            "Structural properties of the derived model, with their evidence.",
            "workbench derive --robot thesis-arm",
        )
    )
    b = d["base_parameters"]
    s.blocks.append(
        Table(
            "model-base-parameters",
            ["#", "base parameter"],
            [[i + 1, n] for i, n in enumerate(b["names"])],
            f"Base parameters: {b['rank']} of {b['of']} ({b['method']}, seed {b['seed']}); "
            f"reproduction residual {b['reproduction_residual']:.1e}.",
            "workbench derive --robot thesis-arm",
        )
    )
    ch3 = [(c, v) for c, v in audit_pairs() if c.id.startswith("3.")]
    t, _ = _claims_table(
        "model-printed-vs-derived",
        ch3,
        "The printed model equations (3.3)-(3.25) against the model derived from the URDF (verdicts of the claims engine).",
        "workbench check --source khan2015 --only <id>",
    )
    s.blocks.append(t)
    s.data["derivation-thesis-arm"] = d
    return s


def _fmt_point(point):
    parts = []
    for k, v in point.items():
        if isinstance(v, (list, tuple)):
            parts.append(f"{k}={np.round(np.asarray(v, dtype=float), 4).tolist()}")
        else:
            parts.append(f"{k}={float(v):.4g}")
    return ", ".join(parts)


def _claims_table(name, pairs, caption, source):
    from .claims.reporting import record

    rows, records = [], []
    for c, v in pairs:
        r = record(c, v)
        records.append(r)
        cex = r.get("counterexample")
        cex_s = f"{_fmt_point(cex['point'])}; lhs = {cex['lhs']:.4g}, rhs = {cex['rhs']:.4g}" if cex else ""
        rows.append([r["id"], r["statement"], r.get("reading") or "", r["verdict"], v.summary(), cex_s])
    t = Table(name, ["id", "printed statement", "reading", "verdict", "evidence", "counterexample (re-evaluated)"], rows, caption, source)
    return t, records


@functools.lru_cache(maxsize=1)
def audit_pairs():
    """``(claim, verdict)`` pairs of the whole khan2015 check, computed once per report."""
    import os

    from .check import run_check

    return tuple(run_check("khan2015", jobs=min(2, os.cpu_count() or 1)))


def audit_section(quick=False):
    """Every claim of chapters 3 and 5 (and 6 where present) with its computed verdict."""
    s = Section(
        "audit",
        "The audit (every printed claim)",
        "Each printed equation as a claim, keyed by its equation number, with a verdict computed by the claims engine "
        "(exact symbolic zero where CasADi or SymPy shows it, otherwise seeded sampling plus IPOPT; counterexamples are "
        "re-evaluated directly). Where a printed claim fails, the claim the derivation supports is stated and checked "
        "under the id suffix -corrected.",
    )
    pairs = audit_pairs()
    counts = {}
    for _, v in pairs:
        counts[v.verdict] = counts.get(v.verdict, 0) + 1
    s.intro += " Totals: " + ", ".join(f"{k} {n}" for k, n in sorted(counts.items())) + f" of {len(pairs)} claims."
    chapters = {}
    import re

    for c, v in pairs:
        m = re.search(r"\d+", c.id)  # "5.17", "T5.1", "R6.5" (remarks) -> chapter 5, 5, 6
        chapters.setdefault(m.group() if m else "other", []).append((c, v))
    all_records = []
    for ch in sorted(chapters):
        t, recs = _claims_table(
            f"audit-ch{ch}", chapters[ch], f"Chapter {ch} claims of Khan (2015).", "workbench check --source khan2015 --json"
        )
        s.blocks.append(t)
        all_records += recs
    s.data["audit"] = {"claims": all_records}
    return s


def stability_section(quick=False):
    """Observer error dynamics at the thesis gains: poles, Lyapunov solutions, TVHGO at frozen times."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .design import analyse_gains
    from .robots import load_robot

    robot = load_robot("thesis-arm")
    s = Section(
        "stability",
        "Stability analysis (observers)",
        "The observer error dynamics linearised about the reference point qr(0) (python-control: poles of A - L C, "
        "the Lyapunov equation (A - LC)^T P + P (A - LC) = -I by control.lyap), at the thesis's own simulation gains. "
        "The TVHGO gains (5.40) grow from lambda1(0) = 0, so its error dynamics are analysed at frozen times.",
    )
    cases = [
        ("CHGO (5.6.1)", "chgo", [51.0, 1.0, 50.0, 1.0 + 100.0**4], None),
        ("TVHGO (5.6.2), t = 0.01 s", "tvhgo", [100.0, 100.0, 1.0, 500.0], 0.01),
        ("TVHGO (5.6.2), t = 1 s", "tvhgo", [100.0, 100.0, 1.0, 500.0], 1.0),
        ("workbench HGO, eps = 0.005", "hgo", [2.0, 1.0, 0.005, 0.0], None),
    ]
    rows, data = [], {}
    for label, kind, p, tg in cases:
        d = analyse_gains(robot, kind, p, t_gain=tg)
        r = d.report
        poles = [complex(a, b) for a, b in r["poles"]]
        ly = r["lyapunov"]
        rows.append([
            label, ", ".join(f"{z.real:.4g}{z.imag:+.3g}j" if abs(z.imag) > 1e-12 else f"{z.real:.4g}" for z in poles),
            "holds" if r["hurwitz"]["verdict"] else "fails", f"{r['hurwitz']['max_real_part']:.4g}",
            "holds" if ly.get("positive_definite") else "fails", f"{ly.get('condition_number', float('nan')):.3g}",
        ])
        data[label] = r
    s.blocks.append(
        Table(
            "stability-observers",
            ["observer and gains", "poles of A - LC", "Hurwitz", "max Re", "P > 0", "cond(P)"],
            rows,
            "Linearised observer error dynamics at the thesis's gains (CHGO: L1 = 51, L2 = 1, L3 = 50, L4 = 1 + 100^4; "
            "TVHGO: lambda = lambda_max = 100, varsigma = 1, L3 = 500).",
            "workbench design observer (analyse_gains) / python-control",
        )
    )
    ts = np.logspace(-4, np.log10(15.0), 25 if quick else 60)
    mr = []
    for t in ts:
        d = analyse_gains(robot, "tvhgo", [100.0, 100.0, 1.0, 500.0], t_gain=float(t))
        mr.append(d.report["hurwitz"]["max_real_part"])
    mr = np.asarray(mr)
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.semilogx(ts, mr, "o-", ms=3)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("frozen time t (s)")
    ax.set_ylabel("max Re(pole)")
    ax.set_title("TVHGO error dynamics at frozen times (5.40)")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.grid(True, which="both", alpha=0.3)
    s.blocks.append(Figure("stability-tvhgo-frozen.png", _png(fig), "Largest real part of the TVHGO error-dynamics poles with the gains of (5.40) frozen at time t.",
                           "workbench report (stability section: analyse_gains over frozen t)"))
    bad = ts[mr >= 0]
    s.blocks.append(
        f"Frozen-time TVHGO error dynamics are not Hurwitz for t in [{bad.min():.3g}, {bad.max():.3g}] s of the sampled grid."
        if bad.size else "Frozen-time TVHGO error dynamics are Hurwitz at every sampled time."
    )
    s.blocks.append("Frozen-time eigenvalues are evidence about the time-varying system, not a proof either way; "
                    "the audit's claims T5.2 and T5.3 check the printed Lyapunov arguments themselves.")
    data["tvhgo_frozen"] = {"t": ts.tolist(), "max_real_part": mr.tolist()}
    s.data["stability"] = data
    return s


def codegen_section(quick=False):
    """The C bundle of the thesis arm: functions, operation counts, hashes, and VM = C = Pinocchio."""
    import subprocess
    import tempfile

    import casadi as ca
    import pinocchio as pin

    from .codegen import generate_bundle
    from .robots import load_robot

    s = Section(
        "codegen",
        "Generated code",
        "The self-contained C bundle generated from the same CasADi Functions the audit and the simulations use, "
        "built with gcc -std=c99 -pedantic -Wall -Werror, loaded back with casadi.external and compared with the "
        "CasADi virtual machine and, for the model functions, with Pinocchio.",
    )
    robot = load_robot("thesis-arm")
    seed = 20150406
    nsamp = 20 if quick else 100
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bundle"
        manifest = generate_bundle(robot, out)
        p = subprocess.run(["make", "-s", "-C", str(out)], capture_output=True, text=True)
        if p.returncode != 0:
            from .errors import WorkbenchError

            raise WorkbenchError(f"the generated bundle does not build: {p.stderr.strip().splitlines()[-1] if p.stderr.strip() else p.returncode}")
        lib = str(out / "libworkbench_gen.so")
        from .codegen import bundle_functions, example_inputs

        funs, _ = bundle_functions(robot)
        rows = []
        sym = robot.symbolic()
        model, data = robot.model, robot.model.createData()
        oracle = {
            "mass_matrix": lambda q: pin.crba(model, data, q),
            "nonlinear_effects": lambda q, v: pin.nonLinearEffects(model, data, q, v),
            "gravity": lambda q: pin.computeGeneralizedGravity(model, data, q),
            "coriolis_matrix": lambda q, v: pin.computeCoriolisMatrix(model, data, q, v),
        }
        for name, f in funs.items():
            ext = ca.external(name, lib)
            worst_vm, worst_pin = 0.0, None
            base = example_inputs(robot, f)
            for _ in range(nsamp):
                # the documented example state, every entry perturbed by up to 10 % (gains stay positive)
                args = [np.asarray(base[f.name_in(i)], dtype=float).reshape(f.size_in(i), order="F")
                        * (1 + 0.1 * rng.uniform(-1, 1, f.size_in(i))) for i in range(f.n_in())]
                vm = [np.asarray(o) for o in f.call(args)]
                c = [np.asarray(o) for o in ext.call(args)]
                for a_, b_ in zip(vm, c):
                    if not (np.all(np.isfinite(a_)) and np.all(np.isfinite(b_))):
                        worst_vm = float("nan")
                    elif a_.size and worst_vm == worst_vm:
                        worst_vm = max(worst_vm, float(np.abs(a_ - b_).max() / max(1.0, np.abs(a_).max())))
                if name in oracle:
                    q = args[0].ravel()
                    ref = oracle[name](*([q] if f.n_in() == 1 else [q, args[1].ravel()]))
                    ref = np.triu(ref) + np.triu(ref, 1).T if name == "mass_matrix" else ref
                    e = float(np.abs(c[0].reshape(np.shape(ref)) - ref).max() / max(1.0, np.abs(ref).max()))
                    worst_pin = e if worst_pin is None else max(worst_pin, e)
            desc = next(d for d in manifest["functions"] if d["name"] == name)
            ins = ", ".join(i["name"] for i in desc["inputs"])
            rows.append([name, ins, desc.get("operations", f.n_instructions()), f"{worst_vm:.1e}", "" if worst_pin is None else f"{worst_pin:.1e}"])
    s.blocks.append(
        Table(
            "codegen-functions",
            ["function", "inputs", "SX operations", "max rel. |C - VM|", "max rel. |C - Pinocchio|"],
            rows,
            f"Every function of the bundle at {nsamp} seeded random inputs (seed {seed}): the documented example state of "
            "each function with every entry perturbed by up to 10 %.",
            "workbench codegen --robot thesis-arm --out DIR",
        )
    )
    s.blocks.append(
        Table(
            "codegen-hashes",
            ["file", "sha256"],
            [[k, v] for k, v in manifest["sha256"].items()],
            f"Hashes of the generated sources (casadi {manifest['casadi_version']}, flags {' '.join(manifest['cflags'])}).",
            "workbench codegen --robot thesis-arm --out DIR",
        )
    )
    s.data["codegen-manifest"] = manifest
    return s


#: Values read off the thesis figures (EQUATIONS.md, "Values read off the thesis figures").
THESIS_PEAK_TAU = {
    "ch5-chgo-case1": 25, "ch5-chgo-case2": 40, "ch5-chgo-case3": 35, "ch5-chgo-case4": 40,
    "ch5-tvhgo-case1": 25, "ch5-tvhgo-case2": 90, "ch5-tvhgo-case3": 30, "ch5-tvhgo-case4": 80,
}
THESIS_VEL_ERR = {
    "ch5-chgo-case1": "order 1e-7", "ch5-chgo-case3": "order 1e-7", "ch5-chgo-case4": "order 1e-6",
    "ch5-tvhgo-case1": "1 to 6 rad/s", "ch5-tvhgo-case2": "1 to 6 rad/s", "ch5-tvhgo-case3": "1 to 6 rad/s", "ch5-tvhgo-case4": "1 to 6 rad/s",
}


def simulations_section(quick=False):
    """Every chapter 5 scenario, its thesis-style figures, and the comparison with the thesis's figures."""
    import tempfile

    from .scenarios import list_scenarios
    from .simulation import comparison_figures, run_scenario, thesis_figures

    s = Section(
        "simulations",
        "Simulations (chapter 5)",
        "Every chapter 5 scenario (derivations/khan2015/scenarios/), simulated by CVODES (BDF, exact Jacobian) "
        "on the generated C right-hand side. Quantities the thesis leaves open are chosen in the TOML files, each with its reason.",
    )
    names = [n for n in list_scenarios() if n.startswith("ch5-")]
    if quick:  # --quick: cases 1 and 4 of each observer, 6 s horizons
        names = [n for n in names if n.endswith(("case1", "case4")) and n != "ch5-compare"]
        s.intro += " This is a --quick build: cases 1 and 4 only, 6 s horizons; `workbench report` runs every scenario over 15 s."
    overrides = {"horizon": 6.0} if quick else {}
    rows, summaries, figures = [], {}, []
    for name in names:
        res = run_scenario(name, **overrides)
        summ = res.summary
        summaries[name] = summ
        cmd = f"workbench simulate --scenario {name}" + (" (report --quick: horizon 6 s)" if quick else "")
        with tempfile.TemporaryDirectory() as tmp:
            if getattr(res, "runs", None):
                comparison_figures(res.runs, tmp)
                files = ["comparison.png"]
            else:
                thesis_figures(res, tmp)
                files = ["positions.png", "estimation_errors.png", "torques.png"] if quick else sorted(
                    f.name for f in Path(tmp).glob("*.png"))
            for fn in files:
                figures.append(Figure(f"{name}-{fn}", (Path(tmp) / fn).read_bytes(), f"{name}: {fn[:-4].replace('_', ' ')}.", cmd))
        if "compare" in summ:
            continue
        peak = max(summ["peak_abs_tau"])
        ref = THESIS_PEAK_TAU.get(name)
        rows.append([
            name, res.parameters.get("observer", ""), summ["backend"], f"{peak:.1f}", "" if ref is None else f"~{ref}",
            "" if ref is None else f"{peak / ref:.2f}",
            f"{max(summ['max_abs_velocity_estimation_error']):.2e}", THESIS_VEL_ERR.get(name, ""),
            f"{max(summ['max_abs_position_estimation_error']):.2e}",
            f"{max(summ['rms_tracking_error']):.3f}",
        ])
    s.blocks.append(
        Table(
            "simulations-vs-thesis",
            ["scenario", "observer", "backend", "peak |tau| (N m)", "thesis peak", "ratio", "max |qd - qdhat|", "thesis", "max |q - qhat|", "rms |qr - q|"],
            rows,
            "Computed values next to the values read off the thesis's figures (EQUATIONS.md).",
            "workbench simulate --scenario NAME" + (" (report --quick: horizon 6 s)" if quick else ""),
        )
    )
    s.blocks.append(
        "Why the numbers differ where they do: the thesis gives neither the external-force waveform nor gamma_eta nor "
        "etahat(0), and its 'initial error' is not defined precisely; the scenario files state the choices made "
        "(force A sin/cos from the figures' 5 s onset, gamma_eta = gamma_a, etahat(0) = ahat(0), 'no initial error' = "
        "q(0) = qr(0))."
    )
    chgo_pos = [max(summaries[n]["max_abs_position_estimation_error"]) for n in summaries if n.startswith("ch5-chgo-")]
    if chgo_pos:
        worst = max(chgo_pos)
        s.blocks.append(
            f"The printed CHGO (5.28)-(5.29) is driven by the measured velocity x2: over the CHGO runs above its largest "
            f"position estimation error |q - qhat| is {worst:.2e} rad, against about 0.1 rad in the thesis's figures"
            + (" -- the observer as printed cannot have produced those figures." if worst < 1e-3 else ".")
        )
    s.blocks.extend(figures)
    s.data["simulations"] = summaries
    return s


#: Peak torques read off the thesis's chapter 6 figures (EQUATIONS.md), N m, arms 1..3.
THESIS_CH6_PEAK_TAU = [200, 270, 90]


def synchronization_section(quick=False):
    """The ch6-sync scenario: figures, animation, both resolutions of the loop of (6.20)."""
    import tempfile

    from .sync_sim import run_sync_scenario

    s = Section(
        "synchronization",
        "Synchronization (chapter 6)",
        "Three thesis arms synchronised by the cooperative scheme (6.18)-(6.28) with one TVHGO (6.49)-(6.50) per arm "
        "(scenario derivations/khan2015/scenarios/ch6-sync.toml). The printed law is an algebraic loop through the "
        "arms' accelerations (6.20); the run uses the resolution named in the table and compares it with the other.",
    )
    overrides = {"horizon": 2.0} if quick else {}
    cmd = "workbench simulate --scenario ch6-sync" + (" (report --quick: horizon 2 s)" if quick else "")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        res = run_sync_scenario("ch6-sync", out=out, compare_loops=True, **overrides)
        summ = res.summary
        figures = []
        for f in sorted(out.glob("*.png")):
            figures.append(Figure(f"ch6-sync-{f.name}", f.read_bytes(), f"ch6-sync: {f.stem.replace('_', ' ')}.", cmd))
        gif = out / "animation.gif"
        if gif.is_file():
            figures.insert(0, Figure("ch6-sync-animation.gif", gif.read_bytes(), "ch6-sync: the arms moving together (animated GIF).", cmd, mime="image/gif"))
    peaks = summ["peak_abs_tau_per_arm"]
    rows = [[f"arm {i + 1}", f"{pk:.1f}", f"~{THESIS_CH6_PEAK_TAU[i]}" if i < len(THESIS_CH6_PEAK_TAU) else ""] for i, pk in enumerate(peaks)]
    s.blocks.append(Table("sync-peaks", ["arm", "peak |tau| (N m)", "thesis"], rows,
                          f"Peak applied torque per arm, loop resolution '{summ['loop']}', observer form ({summ['observer_form']}).", cmd))
    lc = summ.get("loop_comparison", {})
    diff = lc.get("difference", {})
    rows = [[k, f"{v['max_abs']:.3e}", f"{v['rms']:.3e}", f"{v['max_abs_ref']:.3g}", v["unit"]] for k, v in diff.items()]
    if rows:
        s.blocks.append(Table("sync-loop-comparison", ["signal", "max |difference|", "rms difference", "max |signal|", "unit"], rows,
                              f"How much the two honest resolutions of the loop (6.20) differ: '{summ['loop']}' vs '{lc.get('other', '')}'.", cmd))
    rows = [
        ["max |q_i - q_j| (rad)", ", ".join(f"{v:.3e}" for v in summ.get("max_abs_sync_error", []))],
        ["max |q_i - q_j| in the last second (rad)", ", ".join(f"{v:.3e}" for v in summ.get("max_abs_sync_error_last_1s", []))],
        ["rms tracking error (rad)", ", ".join(f"{v:.3e}" for v in summ["rms_tracking_error"])],
        ["max loop residual", f"{summ['max_loop_residual']:.2e}"],
        ["loop condition number (t = 0, max sampled)", f"{summ['loop_condition_number']['t0']:.3g}, {summ['loop_condition_number']['max_sampled']:.3g}"],
        ["backend", summ["backend"]],
    ]
    s.blocks.append(Table("sync-summary", ["quantity", "value"], rows, "Synchronization and loop evidence.", cmd))
    s.blocks.extend(figures)
    s.data["ch6-sync"] = summ
    return s


def performance_section(quick=False):
    """The benchmark ratios recorded under bench/results by `workbench bench`."""
    s = Section(
        "performance",
        "Performance",
        "Benchmark results as recorded by `workbench bench` (ratios measured side by side in one run on this 2-core machine). "
        "The report reads the recorded files; it does not re-run the benchmarks.",
    )
    res_dir = ROOT / "bench" / "results"
    files = sorted(res_dir.glob("*.json")) if res_dir.is_dir() else []
    if not files:
        s.blocks.append("No benchmark results recorded yet: run `workbench bench`.")
        return s
    for f in files:
        d = json.loads(f.read_text())
        rows = _bench_rows(f.stem, d)
        s.blocks.append(
            Table(
                f"bench-{f.stem}",
                ["quantity", "value", "goal"],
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
            ax.set_xlabel("joints")
            ax.set_ylabel("derivation time (s)")
            ax.legend()
            ax.grid(True, which="both", alpha=0.3)
            s.blocks.append(Figure("bench-derive-sympy.png", _png(fig), "Derivation time, workbench vs SymPy Lagrange, planar chains.", "workbench bench --only derive"))
    return s


def _fmt(x):
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def _bench_rows(name, d):
    """Curated rows of a benchmark result: the measured quantities and their goals."""
    rows = []
    if name == "derive":
        for r, v in d.get("derive_7dof", {}).items():
            rows.append([f"workbench derive {r} (all checks), s", _fmt(v["seconds"]), f"<= {v['goal_s']:g}"])
        for k, v in d.get("growth_7_over_6", {}).items():
            rows.append([f"operation count {k}: chain of 7 / chain of 6", _fmt(v), "<= 1.6" if k == "M" else "polynomial"])
        for r in d.get("sympy_vs_workbench", []):
            if "sympy_s" in r:
                rows.append([f"{r['n']} joints: SymPy Lagrange / workbench time", _fmt(r["ratio_sympy_over_workbench"]), ""])
            else:
                rows.append([f"{r['n']} joints: SymPy Lagrange", r.get("sympy", ""), ""])
    elif name == "closed_loop":
        runs = d.get("case4", {}).get("runs", {})
        c = runs.get("cvodes_c", {}).get("wall_s")
        for k, v in runs.items():
            rows.append([f"15 s case 4, {k}: wall s", _fmt(v.get("wall_s")), ""])
            if c and k.startswith("scipy"):
                rows.append([f"{k} / cvodes_c", _fmt(v["wall_s"] / c), ">= 20" if "lsoda" in k else ""])
        st = d.get("stiffness", [])
        steps = [(e["L4"], e["cvodes"]["nsteps"], e["cvodes"]["wall_s"]) for e in st if "cvodes" in e]
        for L4, n, w in steps:
            rows.append([f"stiffness L4 = {L4:.0e}: CVODES steps / wall s", f"{n} / {w:.3g}", ""])
        if steps:
            rows.append(["CVODES steps, largest / smallest L4", _fmt(steps[-1][1] / steps[0][1]), "<= 3"])
    elif name == "sync":
        for r in d.get("scaling_block_jacobian", []):
            rows.append([f"5 s ch6-sync run, p = {r['p']} arms: wall s", _fmt(r["wall_s"]), ""])
        if "growth_exponent_block" in d:
            rows.append(["wall-time growth exponent in p (block Jacobian)", _fmt(d["growth_exponent_block"]), f"<= {d.get('goal_exponent', 1.5):g}"])
        if "growth_exponent_exact" in d:
            rows.append(["wall-time growth exponent in p (dense exact Jacobian, for comparison)", _fmt(d["growth_exponent_exact"]), ""])
        for r in d.get("c_controller", {}).get("rows", []):
            rows.append([f"p-arm controller in C, p = {r['p']}: ns per call / p x single arm", f"{r['ns_per_call']:.4g} / {r['p_times_single_arm_ns']:.4g}", f"ratio {r['ratio']:.3g}"])
    else:
        summ = d.get("summary")
        src = summ if isinstance(summ, dict) else {k: v for k, v in d.items() if isinstance(v, (int, float, str))}
        rows = [[k, _fmt(v), ""] for k, v in src.items()]
    return rows
