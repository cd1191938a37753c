"""The sections of ``workbench report``, each built from computations run now.

One builder per section, in report order: model, audit, stability, generated
code, simulations, rates (the observers at a real rate: :mod:`.deployment`),
reproduction, synchronization, performance. Each returns a
:class:`~workbench.report.Section`.
"""
from __future__ import annotations

import io
import json
import re
import time
from pathlib import Path

import numpy as np

from workbench.report import Figure, Section, Table

__all__ = [
    "summary_section",
    "model_section",
    "audit_section",
    "stability_section",
    "codegen_section",
    "simulations_section",
    "rates_section",
    "synchronization_section",
    "performance_section",
    "audit_pairs",
    "pretty_statement",
]

from workbench.files import project_root

ROOT = project_root()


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
    from workbench.derive import derive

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
    ch3 = [(c, v) for c, v in audit_pairs(quick) if _chapter(c.id) == "3"]
    t, _ = _claims_table(
        "model-printed-vs-derived",
        ch3,
        "The printed model equations (3.3)-(3.25) against the model derived from the URDF (verdicts of the claims engine); "
        "these are the chapter 3 rows of the audit, shown here only.",
        "workbench check --source khan2015 --only <id>",
    )
    s.blocks.append(("heading", "audit-ch3", "Chapter 3: printed model vs derived"))
    s.blocks.append(t)
    s.data["derivation-thesis-arm"] = d
    return s


def _fmt_point(point):
    parts = []
    for k, v in point.items():
        if isinstance(v, (list, tuple)):
            parts.append(f"{k} = {np.round(np.asarray(v, dtype=float), 4).tolist()}")
        else:
            parts.append(f"{k} = {float(v):.4g}")
    return ", ".join(parts)


def _num(x):
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        return f"{x:.4g}"
    if isinstance(x, (list, tuple)):
        return str(np.round(np.asarray(x, dtype=float), 4).tolist())
    return str(x)


def _sides(d):
    parts = [f"{k} = {_num(d[k])}" for k in ("lhs", "rhs") if k in d and d[k] is not None]
    return ", ".join(parts)


def _fmt_cex(r):
    """The counterexample cell: where the claim fails and both sides there (the point once, never a bare "; ")."""
    cex = r.get("counterexample")
    if not cex:
        return ""
    sides = _sides(cex)
    conds = [c for c in (r.get("evidence") or {}).get("conditions", []) if c.get("verdict") == "fails"]
    if conds:  # a Condition: every failing condition with its two sides, at the stated gains
        where = "at the stated values" if not cex.get("point") else f"at {_fmt_point(cex['point'])}"
        items = []
        for c in conds:
            sub = c.get("counterexample") or {}
            cs = _sides(c) or _sides(sub)
            pt = f" at {_fmt_point(sub['point'])}" if sub.get("point") and sub.get("point") != cex.get("point") else ""
            items.append(f"{c.get('condition', '?')}" + (f": {cs}" if cs else "") + pt
                         + (f" ({c['reading']})" if c.get("reading") else ""))
        return f"fails {where}: " + "; ".join(items)
    label = cex.get("condition")
    if cex.get("point"):
        return f"at {_fmt_point(cex['point'])}: {sides}" + (f" ({label})" if label else "")
    return f"{label}: {sides}" if label else f"at the stated values: {sides}"


def _fmt_evidence(r, v):
    """Method and search effort; the failing point is in the counterexample column, not repeated here."""
    summary = v.summary()
    if not r.get("counterexample"):
        return summary
    parts = [p for p in summary.split("; ") if not p.lstrip().startswith(("lhs=", "lhs ="))]
    ev = r.get("evidence") or {}
    extra = [f"{k.replace('_', ' ')} {ev[k]}" for k in ("samples", "ipopt_starts") if k in ev]
    return "; ".join(parts + [x for x in extra if x not in " ".join(parts)]) or r.get("method", "")


def _anchor(claim_id):
    return "claim-" + re.sub(r"[^A-Za-z0-9_.-]", "_", claim_id)


def _probabilistic(cert):
    """True when the proof rests on a randomized test (identity-test), also inside items/compositions."""
    if not isinstance(cert, dict):
        return False
    if cert.get("probabilistic"):
        return True
    data = cert.get("data") or {}
    subs = list(data.get("certificates", [])) + [data.get("identity")]
    return any(_probabilistic(c) for c in subs if c)


def _fmt_certificate(r):
    """The proof method and a compact view of its certificate (the full data are in data/audit.json)."""
    cert = r.get("certificate")
    if not cert:
        return f"{r.get('method', '')}: no certificate (sampling + IPOPT found no violation)" if r["verdict"] == "holds" else r.get("method", "")
    data = cert.get("data") or {}
    keys = ("pivots", "entries", "boxes", "leaves", "depth", "gram_size", "size", "relations")
    bits = []
    for k in keys:
        if k in data:
            v = data[k]
            bits.append(f"{k} {len(v) if isinstance(v, (list, tuple)) else v}")
    kind = "; probabilistic proof, error probability in the certificate" if _probabilistic(cert) else "; deterministic proof"
    return cert["method"] + (f" ({', '.join(bits[:3])})" if bits else "") + kind


def _claims_table(name, pairs, caption, source):
    from workbench.claims.reporting import record

    rows, records, ids = [], [], []
    for c, v in pairs:
        r = record(c, v)
        records.append(r)
        ids.append(_anchor(r["id"]))
        proven = " (proven, probabilistic)" if _probabilistic(r.get("certificate")) else " (proven)"
        verdict = r["verdict"] + ((proven if r.get("proven") else " (unrefuted)") if r["verdict"] == "holds" else "")
        rows.append([r["id"], pretty_statement(r["statement"]), r.get("reading") or "", verdict, _fmt_certificate(r),
                     _fmt_evidence(r, v), _fmt_cex(r)])
    t = Table(name, ["id", "printed statement", "reading", "verdict", "method and certificate", "evidence",
                     "counterexample (re-evaluated)"], rows, caption, source, html_cols=(1,), row_ids=ids)
    return t, records


def _chapter(claim_id):
    m = re.search(r"\d+", claim_id)  # "5.17", "T5.1", "R6.5" (remarks) -> chapter 5, 5, 6
    return m.group() if m else "other"


#: Sections whose builders take ``progress(fraction, label)``.
PROGRESS_SECTIONS = ("audit", "simulations")

#: Section builders in build order (the summary is built last: it reads the audit's verdicts),
#: and the order on the page; the report's title (the study protocol of workbench.report).
SECTION_NAMES = ("audit", "model", "stability", "codegen", "simulations", "rates", "reproduction", "synchronization",
                 "performance", "summary")
ORDER = ("summary", "model", "audit", "stability", "codegen", "simulations", "rates", "reproduction", "synchronization",
         "performance")
META = {
    "title": "Khan (2015), audited: derivations, verdicts, generated code and simulations",
    "subtitle": "M. A. R. Khan, Observer based robust adaptive tracking for uncertain robot manipulators with "
    "external force disturbance rejection, MSc thesis, KFUPM, 2015 — every verdict below was computed by the workbench.",
}
#: ``--quick`` audits these claims only: the model (chapter 3), the theorems and the remarks.
QUICK_CLAIMS = re.compile(r"^(3\.|T\d|R\d)")
_AUDIT_CACHE = {}


def audit_pairs(quick=False, progress=None):
    """``(claim, verdict)`` pairs of the khan2015 check, computed once per report (and per ``quick``)."""
    import os
    import threading

    key = bool(quick)
    if key in _AUDIT_CACHE:
        return _AUDIT_CACHE[key]
    from workbench.check import run_check

    only = None
    if quick:
        from workbench.claims import load_claims

        only = [",".join(c.id for c in load_claims("khan2015") if QUICK_CLAIMS.match(c.id))]
    box = {}

    def work():
        try:
            box["pairs"] = tuple(run_check("khan2015", only=only, jobs=min(2, os.cpu_count() or 1)))
        except BaseException as exc:  # re-raised in the caller's thread
            box["error"] = exc

    th = threading.Thread(target=work, daemon=True)
    t0 = time.perf_counter()
    th.start()
    expected = _expected_check_seconds() * (0.3 if quick else 1.0)
    while th.is_alive():
        th.join(0.5)
        if progress:
            el = time.perf_counter() - t0
            progress(min(0.95, el / expected), f"checking claims ({el:.0f} s)")
    if "error" in box:
        raise box["error"]
    _AUDIT_CACHE[key] = box["pairs"]
    return box["pairs"]


def _expected_check_seconds():
    """The recorded wall time of `workbench check` (bench/results/check.json), for the progress bar only."""
    try:
        return max(5.0, float(json.loads((ROOT / "bench" / "results" / "check.json").read_text())["total_seconds"]))
    except (OSError, ValueError, KeyError, TypeError):
        return 40.0


def audit_section(quick=False, progress=None):
    """Every claim of chapters 5 and 6 with its computed verdict (chapter 3: in the model section)."""
    s = Section(
        "audit",
        "The audit (every printed claim)",
        "Each printed equation as a claim, keyed by its equation number, with a verdict computed by the claims engine "
        "(exact symbolic zero where CasADi or SymPy shows it, otherwise seeded sampling plus IPOPT; counterexamples are "
        "re-evaluated directly). Where a printed claim fails, the claim the derivation supports is stated and checked "
        "under the id suffix -corrected. The chapter 3 rows are in the model section.",
    )
    pairs = audit_pairs(quick, progress)
    counts = {}
    for _, v in pairs:
        counts[v.verdict] = counts.get(v.verdict, 0) + 1
    s.intro += " Totals: " + ", ".join(f"{k} {n}" for k, n in sorted(counts.items())) + f" of {len(pairs)} claims."
    if quick:
        s.intro += (" This is a --quick build: only the chapter 3 claims, the theorems (T...) and the remarks (R...) are "
                    "checked; `workbench report` checks every claim.")
    chapters = {}
    for c, v in pairs:
        chapters.setdefault(_chapter(c.id), []).append((c, v))
    all_records = []
    for ch in sorted(chapters, key=lambda x: (not x.isdigit(), int(x) if x.isdigit() else 0, x)):
        t, recs = _claims_table(
            f"audit-ch{ch}", chapters[ch], f"Chapter {ch} claims of Khan (2015).", "workbench check --source khan2015 --json"
        )
        all_records += recs
        if ch == "3":  # shown once, in the model section (same table)
            s.data[f"audit-ch{ch}"] = {"caption": t.caption, "source": t.source, "header": t.header,
                                       "rows": [[re.sub(r"<[^>]+>", "", str(x)) if i == 1 else x for i, x in enumerate(r)] for r in t.rows],
                                       "shown_in": "model-printed-vs-derived"}
            continue
        s.blocks.append(("heading", f"audit-ch{ch}", f"Chapter {ch}" if ch.isdigit() else "Other claims"))
        s.blocks.append(t)
    s.data["audit"] = {"claims": all_records}
    return s


THEOREMS = ("T5.1", "T5.2", "T5.3", "T6.1")


def summary_section(quick=False):
    """The verdicts at a glance: each theorem, and the counts proven / unrefuted / fails / inconclusive."""
    from workbench.claims.reporting import record

    pairs = audit_pairs(quick)
    recs = [(record(c, v), v) for c, v in pairs]
    n_proven = sum(1 for r, _ in recs if r["verdict"] == "holds" and bool(r.get("proven", False)))
    n_holds = sum(1 for r, _ in recs if r["verdict"] == "holds")
    n_fails = sum(1 for r, _ in recs if r["verdict"] == "fails")
    n_inc = sum(1 for r, _ in recs if r["verdict"] == "inconclusive")
    s = Section(
        "summary",
        "Verdicts at a glance",
        f"{len(recs)} claims checked: {n_proven} proven (an exact or certified argument), {n_holds - n_proven} unrefuted "
        f"(hold on every sample and every IPOPT search, which is evidence, not proof), {n_fails} fail (a re-evaluated "
        f"counterexample), {n_inc} inconclusive." + (" (--quick build: a subset of the claims.)" if quick else ""),
    )
    by_id = {r["id"]: (r, v) for r, v in recs}
    rows, ids = [], []
    for k, tid in enumerate(THEOREMS):
        if tid not in by_id:
            continue
        r, v = by_id[tid]
        kind = "proven" if r["verdict"] == "holds" and r.get("proven", False) else (
            "unrefuted" if r["verdict"] == "holds" else r["verdict"])
        subs = [(x["id"], x["verdict"]) for x, _ in recs if x["id"].startswith(tid + "/")]
        rows.append([f'<a href="#{_anchor(tid)}">{tid}</a>', pretty_statement(r["statement"]), r["verdict"], kind,
                     ", ".join(f'<a href="#{_anchor(i)}">{i}</a> {vd}' for i, vd in subs)])
        ids.append(None)
    s.blocks.append(Table("summary-theorems", ["theorem", "statement", "verdict", "kind of evidence", "its parts"], rows,
                          "The theorems of chapters 5 and 6 with their computed verdicts; the ids link to the audit rows.",
                          "workbench check --source khan2015", html_cols=(0, 1, 4)))
    s.blocks.append(Table("summary-counts", ["proven", "unrefuted", "fails", "inconclusive", "claims"],
                          [[n_proven, n_holds - n_proven, n_fails, n_inc, len(recs)]],
                          "Counts over every claim of the audit ('proven' read from each verdict's record, false when absent).",
                          "workbench check --source khan2015 --json"))
    return s


def stability_section(quick=False):
    """Observer error dynamics at the thesis gains: poles, Lyapunov solutions, TVHGO at frozen times."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from workbench.design import analyse_gains
    from workbench.model.robots import load_robot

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

    from workbench.codegen import generate_bundle
    from workbench.model.robots import load_robot

    s = Section(
        "codegen",
        "Generated code",
        "The self-contained C bundle generated from the same CasADi Functions the audit and the simulations use, "
        "built with gcc -std=c99 -pedantic -Wall -Werror, loaded back with casadi.external and compared with the "
        "CasADi virtual machine and, for the model functions, with Pinocchio.",
    )
    from workbench import scenarios as scn
    from workbench.designs import design_from_scenario

    design = design_from_scenario(scn.validate(scn.load_scenario("ch5-chgo-case4")))  # the thesis's design
    robot = design.robot
    seed = 20150406
    nsamp = 20 if quick else 100
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bundle"
        manifest = generate_bundle(robot, out, design=design)
        p = subprocess.run(["make", "-s", "-C", str(out)], capture_output=True, text=True)
        if p.returncode != 0:
            from workbench.errors import WorkbenchError

            raise WorkbenchError(f"the generated bundle does not build: {p.stderr.strip().splitlines()[-1] if p.stderr.strip() else p.returncode}")
        lib = str(out / "libworkbench_gen.so")
        from workbench.codegen import bundle_functions, example_inputs

        funs = bundle_functions(robot, design=design)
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
            base = example_inputs(robot, f, design)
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
            "workbench codegen --scenario ch5-chgo-case4 --out DIR",
        )
    )
    s.blocks.append(
        Table(
            "codegen-hashes",
            ["file", "sha256"],
            [[k, v] for k, v in manifest["sha256"].items()],
            f"Hashes of the generated sources (casadi {manifest['casadi_version']}, flags {' '.join(manifest['cflags'])}).",
            "workbench codegen --scenario ch5-chgo-case4 --out DIR",
        )
    )
    s.data["codegen-manifest"] = manifest
    return s


#: Where the values read off the thesis's figures live (with the figure each is read from).
THESIS_VALUES = "derivations/khan2015/thesis_values.toml"
#: A computed / thesis ratio outside this band is flagged and linked to its explanation.
RATIO_BAND = (0.8, 1.25)


def thesis_values():
    """The values read off the thesis figures (``derivations/khan2015/thesis_values.toml``)."""
    import tomllib

    return tomllib.loads((ROOT / THESIS_VALUES).read_text())


def _ratio_cell(ours, ref, anchor):
    """(html, css class): the ratio ours / ref, flagged and linked to ``anchor`` when outside RATIO_BAND.

    .. math::

        r = \\frac{\\text{computed}}{\\text{thesis}}, \\qquad r \\notin [0.8, 1.25] \\Rightarrow \\text{flagged}
    """
    if ref in (None, 0):
        return "", ""
    r = ours / ref
    txt = f"{r:.2f}" if r >= 0.01 else f"{r:.1e}"
    if RATIO_BAND[0] <= r <= RATIO_BAND[1]:
        return txt, ""
    return f'<a href="#{anchor}" title="outside {RATIO_BAND[0]}-{RATIO_BAND[1]}: why">{txt}</a>', "off"


def _html_par(anchor, text, bold=""):
    import html as _h

    lead = f"<b>{_h.escape(bold)}</b> " if bold else ""
    return ("html", f'<p id="{anchor}">{lead}{_h.escape(text)}</p>', (f"**{bold}** " if bold else "") + text)


def simulations_section(quick=False, progress=None):
    """Every chapter 5 scenario, its thesis-style figures, and the comparison with the thesis's figures."""
    import tempfile

    from workbench.scenarios import list_scenarios
    from workbench.simulation import comparison_figures, run_figures, run_scenario

    s = Section(
        "simulations",
        "Simulations (chapter 5)",
        "Every chapter 5 scenario (derivations/khan2015/scenarios/), simulated by CVODES (BDF, exact Jacobian) "
        "on the generated C right-hand side. Quantities the thesis leaves open are chosen in the TOML files, each with its reason.",
    )
    tv = thesis_values()
    peaks_ref = {k: v["value"] for k, v in tv["peak_abs_tau"].items()}
    vel_ref = {k: v["text"] for k, v in tv["velocity_estimation_error"].items()}
    pos_ref = float(tv["position_estimation_error"]["value"])
    names = [n for n in list_scenarios() if n.startswith("ch5-")]
    if quick:  # --quick: cases 1 and 4 of each observer, 6 s horizons
        names = [n for n in names if n.endswith(("case1", "case4")) and n != "ch5-compare"]
        s.intro += " This is a --quick build: cases 1 and 4 only, 6 s horizons; `workbench report` runs every scenario over 15 s."
    overrides = {"horizon": 6.0} if quick else {}
    rows, classes, summaries, per_scenario = [], {}, {}, []
    for k, name in enumerate(names):
        if progress:
            progress(k / len(names), name)
        res = run_scenario(name, **overrides)
        summ = res.summary
        summaries[name] = summ
        cmd = f"workbench simulate --scenario {name}" + (" (report --quick: horizon 6 s)" if quick else "")
        figs = []
        with tempfile.TemporaryDirectory() as tmp:
            if getattr(res, "runs", None):
                comparison_figures(res.runs, tmp)
                files = ["comparison.png"]
            else:
                run_figures(res, tmp)
                files = ["positions.png", "estimation_errors.png", "torques.png"] if quick else sorted(
                    f.name for f in Path(tmp).glob("*.png"))
            for fn in files:
                figs.append(Figure(f"{name}-{fn}", (Path(tmp) / fn).read_bytes(), f"{name}: {fn[:-4].replace('_', ' ')}.", cmd))
        obs = res.parameters.get("observer", "") if getattr(res, "parameters", None) else ""
        per_scenario.append((name, f"{name} ({obs})" if obs else name, figs))
        if "compare" in summ:
            continue
        r = len(rows)
        peak = max(summ["peak_abs_tau"])
        ref = peaks_ref.get(name)
        pos = max(summ["max_abs_position_estimation_error"])
        ratio, cls = _ratio_cell(peak, ref, "why-differ")
        thesis_run = name in peaks_ref  # the workbench's own observers (ch5-hgo-*) are not in the thesis
        pratio, pcls = _ratio_cell(pos, pos_ref, "why-qhat") if thesis_run else ("", "")
        if cls:
            classes[(r, 5)] = cls
        if pcls:
            classes[(r, 10)] = pcls
        rows.append([
            name, obs, summ["backend"], f"{peak:.1f}", "" if ref is None else f"~{ref}", ratio,
            f"{max(summ['max_abs_velocity_estimation_error']):.2e}", vel_ref.get(name, ""),
            f"{pos:.2e}", f"~{pos_ref:g}" if thesis_run else "", pratio,
            f"{max(summ['rms_tracking_error']):.3f}",
        ])
    s.blocks.append(
        Table(
            "simulations-vs-thesis",
            ["scenario", "observer", "backend", "peak |tau| (N m)", "thesis peak |tau| (N m)", "ratio",
             "max |qd - qdhat| (rad/s)", "thesis (rad/s)", "max |q - qhat| (rad)", "thesis (rad)", "ratio", "rms |qr - q| (rad)"],
            rows,
            f"Computed values next to the values read off the thesis's figures ({THESIS_VALUES} names the figure of each "
            f"value). Ratios outside {RATIO_BAND[0]}-{RATIO_BAND[1]} are highlighted and link to their explanation below.",
            "workbench simulate --scenario NAME" + (" (report --quick: horizon 6 s)" if quick else ""),
            html_cols=(5, 10),
            cell_classes=classes,
        )
    )
    s.blocks.append(_html_par(
        "why-differ",
        "The thesis gives neither the external-force waveform nor gamma_eta nor etahat(0), and its 'initial error' is not "
        "defined precisely; the scenario files state the choices made (force A sin/cos from the figures' 5 s onset, "
        "gamma_eta = gamma_a, etahat(0) = ahat(0), 'no initial error' = q(0) = qr(0)). The thesis values are the tops of "
        "its figure axes, read by eye.", "Why the peak torques differ where they do."))
    chgo_pos = [max(summaries[n]["max_abs_position_estimation_error"]) for n in summaries if n.startswith("ch5-chgo-")]
    if chgo_pos:
        worst = max(chgo_pos)
        s.blocks.append(_html_par(
            "why-qhat",
            "The printed CHGO (5.28)-(5.29) is driven by the measured velocity x2 (audit claim 5.28-5.29/signals): over the "
            f"CHGO runs above its largest position estimation error |q - qhat| is {worst:.2e} rad, against about "
            f"{pos_ref:g} rad in the thesis's figures"
            + (" -- the observer as printed cannot have produced those figures; its position-error panels show round-off."
               if worst < 1e-3 else "."), "Why |q - qhat| differs."))
    for name, title, figs in per_scenario:
        s.blocks.append(("heading", f"sim-{name}", title))
        s.blocks.extend(figs)
    s.data["simulations"] = summaries
    return s


def _period(v):
    """A period (s) of rate_limits: 'inf' when every period is stable."""
    return "inf" if v is None or v == float("inf") else f"{v:.4g}"


#: How the report names a sampled run's plant solver (``sampling.plant_solver``).
_PLANT_SOLVERS = {"dopri5": "Dormand-Prince 5(4) in the compiled loop", "adams": "CVODES (Adams)", "bdf": "CVODES (BDF)",
                  "rk4": "fixed RK4 steps"}

def rates_section(quick=False):
    """The chapter 5 observers run at a real rate (:mod:`.deployment`): the largest stable period per
    step method, sampled-data runs with encoders and noise against the continuous run, and what that
    means for (5.28)-(5.29) as printed."""
    from workbench.rates import RK4_REAL_LIMIT, json_ready

    from . import deployment as dp

    res = dp.study(quick)
    st, O = res["settings"], res["observers"]
    rates = st["rates"]
    khz = ", ".join(f"{r / 1000:g} kHz" for r in rates)
    s = Section(
        "rates",
        "Running the observers at a real rate",
        "A robot runs the observer and the controller at a fixed period from encoder readings "
        "(design.discretize: the observer's and controller's states stepped once per period, the torque held). "
        "For the CHGO (5.28)-(5.29) as printed, the TVHGO (5.28)-(5.29) with the gains (5.40) and the workbench's "
        "own position-only HGO, on their case-4 scenarios: the largest stable period of each step method "
        "(workbench.rates.rate_limits: spectral radius of the one-period map, worst over the reference's samples), "
        f"and sampled-data runs at {khz} ({st['method']} step; plant by "
        f"{_PLANT_SOLVERS.get(st.get('plant_solver'), 'CVODES')} between samples, torque held) "
        f"over {st['horizon']:g} s against the continuous run over the same {st['horizon']:g} s.",
    )
    if quick:
        more = ", ".join(f"{r / 1000:g} kHz" for r in dp.RATES if r not in rates)
        s.intro += (f" This is a --quick build: {khz} only and {st['rate_limit_samples']} reference samples for the "
                    f"limits; `workbench report` adds {more} and uses the rates module's default samples.")
    rows, ids = [], []
    for key, e in O.items():
        ng = [e["noise_gain"].get(dp.rate_key(r)) for r in rates]
        rows.append([e["label"], e["scenario"]] + [_period(e["observer"][m]) for m in ("euler", "rk4", "zoh")]
                    + [_period(e["closed_loop"][m]) for m in ("euler", "rk4", "zoh")]
                    + ["-" if g is None else _period(g) for g in ng])
        ids.append(f"rates-{key}")
    refused = [e["label"] for e in O.values() if any(n.startswith("zoh:") for n in e["notes"])]
    samples = sorted({e["samples"] for e in O.values()})
    s.blocks.append(Table(
        "rates-limits",
        ["observer", "scenario", "observer: euler (s)", "observer: rk4 (s)", "observer: zoh (s)",
         "closed loop: euler (s)", "closed loop: rk4 (s)", "closed loop: zoh (s)"]
        + [f"noise gain, {st['method']} at {r / 1000:g} kHz (1/s)" for r in rates],
        rows,
        "Largest stable period per step method of the observer's error dynamics and of the sampled-data loop "
        f"(plant exact with the torque held), the worst over {', '.join(map(str, samples))} reference samples of each "
        "scenario's horizon; inf: stable at every period. Noise gain: RMS velocity-estimate error per unit of "
        "position-noise std at that rate (inf: the discrete observer is unstable there)."
        + (f" zoh is refused as a step for {', '.join(refused)} (the state equation is not linear in its state): "
           "those zoh columns are the exact discretization of the frozen linearization." if refused else ""),
        "workbench design rate --scenario NAME --rate R --json", row_ids=ids))
    rows, cls, reasons = [], {}, {}
    for key, e in O.items():
        for r in e["runs"]:
            ok = r["status"] == "ok"
            run = "continuous (CVODES)" if r["rate"] is None else f"{r['rate'] / 1000:g} kHz, {r['sensor_label']}"

            def cell(v):
                return "-" if v is None else (v if isinstance(v, str) else f"{v:.3g}")

            rows.append([e["label"], run,
                         ", ".join(f"{v:.4g}" for v in r["rms_tracking_error"]) if ok else "-",
                         "" if r["rate"] is None else cell(r.get("max_abs_tracking_difference")),
                         cell(r["max_abs_position_estimation_error"]), cell(r["max_abs_velocity_estimation_error"]),
                         r["status"].split(":", 1)[0]])  # the reason goes into the caption (a narrow column)
            if not ok:
                cls[(len(rows) - 1, 6)] = "fails"
                if ":" in r["status"]:
                    reasons.setdefault(r["status"].split(":", 1)[1].strip(), None)
    s.blocks.append(Table(
        "rates-runs",
        ["observer", "run", "rms |qr - q| per joint (rad)", "max |e - e continuous| (rad)", "max |q - qhat| (rad)",
         "max |qd - qdhat| (rad/s)", "status"],
        rows,
        f"Sampled-data runs ({st['method']} step, no delay) against the continuous run, {st['horizon']:g} s of each "
        "case-4 scenario. A sampled run's estimates are those of the last sample, held, against the continuous "
        "plant (so they include up to one period of motion); e = qr - q. A diverged run shows its status"
        + (f" (diverged: {'; '.join(reasons)})." if reasons else "."),
        f"wb.simulate(design, horizon={st['horizon']:g}, sampling={{'rate': R, 'method': '{st['method']}'}}, sensor=...)",
        cell_classes=cls))
    fig = dp.hgo_figure(res)
    s.blocks.append(Figure("rates-hgo-sampled.png", _png(fig),
                           f"The workbench HGO (ch5-hgo-case4) sampled at {khz} against the continuous run: tracking "
                           "errors, their difference from the continuous run, and the velocity-estimation errors.",
                           "workbench report (rates section: wb.simulate with sampling= and sensor=)"))
    s.blocks.append(_mujoco_paragraph(res["mujoco"]))
    s.data["rates-mujoco"] = json_ready(res["mujoco"])
    s.blocks.append(("heading", "rates-5.28-5.29", "What this means for (5.28)-(5.29) as printed"))
    for text in _rates_paragraphs(O, rates, RK4_REAL_LIMIT, st):
        s.blocks.append(text)
    s.data["observer-rates"] = json_ready({"settings": st, "observers": O})
    return s


def _mujoco_paragraph(m):
    """The HGO's sampled run on MuJoCo's physics (workbench.mujoco_plant), from the study's numbers."""
    if "refused" in m:
        return ("On MuJoCo's physics (plant = \"mujoco\", an independent plant for the same controller_step): not run "
                "for these scenarios. " + "; ".join(w.rstrip(".") for w in m["refused"]) + ".")
    d = m["max_abs_q_difference"]
    return (f"On MuJoCo's physics (plant = \"mujoco\", {m['plant']}), the workbench HGO's {m['rate'] / 1000:g} kHz run: "
            f"status {m['status']}; the largest joint difference from the same loop on the workbench's plant is "
            f"{d['sampled']:.3g} rad and from the continuous run {d['continuous']:.3g} rad; peak |tau| "
            + ", ".join(f"{v:.4g}" for v in m["peak_abs_tau"]["mujoco"]) + " N m on MuJoCo against "
            + ", ".join(f"{v:.4g}" for v in m["peak_abs_tau"]["sampled"]) + " N m on the workbench's plant.")


def _fmt_times(runs, rate):
    ts = sorted({r["diverged_at"] for r in runs if r["rate"] == rate and r["diverged_at"] is not None})
    return " and ".join(f"{t:g} s" for t in ts)


def _rates_paragraphs(O, rates, rk4_limit, st):
    """The paragraphs on (5.28)-(5.29) as printed: every number from the results."""
    import math

    out = []
    ch = O["chgo"]
    L4 = ch["observer_parameters"]["L4"][0]
    eu, rk = ch["observer"]["euler"], ch["observer"]["rk4"]
    lam = 2.0 / eu
    sampled = [r for r in ch["runs"] if r["rate"] is not None]
    div = [r for r in sampled if r["status"] != "ok"]
    where = "; ".join(f"at {r / 1000:g} kHz at t = {_fmt_times(ch['runs'], r)}" for r in rates if _fmt_times(ch["runs"], r))
    out.append(
        f"(5.28)-(5.29) as printed, with L4 = {L4:.10g} in (5.29), have an observer-error eigenvalue of modulus "
        f"2/dt_euler = {lam:.4g} 1/s (|lambda| / L4 = {lam / L4:.4f}: the L4 (x2 - x2hat) term alone sets it). An "
        f"explicit update is stable only for dt < {eu:.4g} s ({1e-6 / eu:.4g} MHz) with Euler and dt < {rk:.4g} s "
        f"({1e-6 / rk:.4g} MHz) with "
        f"RK4 ({rk * lam:.4g}/|lambda|, the RK4 real-axis limit): a {rates[0] / 1000:g} kHz period is "
        f"{1 / (rates[0] * eu):.3g} times too long. "
        + ("The exact (zoh) update of the frozen error dynamics would be stable at every period, but (5.29) is not "
           "linear in the observer's state (M0^-1(x1hat)), so no such step can be exported (design.discretize "
           "refuses zoh); " if any(n.startswith("zoh:") for n in ch["notes"]) else "")
        + f"with the torque held for a period the exact update's loop is stable only for dt < "
        f"{ch['closed_loop']['zoh']:.4g} s. "
        f"{len(div)} of {len(sampled)} sampled CHGO runs diverge" + (f" ({where})" if where else "")
        + (": the observer as printed cannot run at any real loop rate." if div and len(div) == len(sampled) else ".")
    )
    tv = O["tvhgo"]
    p = {k: v[0] for k, v in tv["observer_parameters"].items()}
    items = []
    for r in rates:
        ts = sorted({x["diverged_at"] for x in tv["runs"] if x["rate"] == r and x["diverged_at"] is not None})
        for t in ts:
            l1 = p["lambda_max"] * (1 - math.exp(-p["varsigma"] * t))
            L4t = 1 + l1 ** 4
            items.append(f"at {r / 1000:g} kHz it diverges at t = {t:g} s, where L4(t) = 1 + lambda1(t)^4 = "
                         f"{L4t:.4g} and L4(t) dt = {L4t / r:.3g}")
    out.append(
        "The TVHGO is the same (5.28)-(5.29) with L4(t) = 1 + lambda1(t)^4 and lambda1(t) = "
        f"{p['lambda_max']:g} (1 - exp(-{p['varsigma']:g} t)) (5.40): it starts with small gains and runs until "
        f"the gain outgrows the period ({'; '.join(items) or 'no run diverges'}), past the RK4 limit {rk4_limit:.4g}. "
        f"Over the horizon its largest stable period is {tv['observer']['euler']:.4g} s (Euler) and "
        f"{tv['observer']['rk4']:.4g} s (RK4)"
        + (", the CHGO's: the time-varying gain postpones the problem, it does not remove it."
           if (tv["observer"]["euler"], tv["observer"]["rk4"]) == (eu, rk) else ".")
    )
    h = O["hgo"]
    ok = [x for x in h["runs"] if x["rate"] is not None and x["status"] == "ok"]
    diffs = "; ".join(f"{r / 1000:g} kHz: " + ", ".join(f"{x['max_abs_tracking_difference']:.3g} rad ({x['sensor']})"
                                                      for x in ok if x["rate"] == r) for r in rates)
    same = all(len({(x["max_abs_tracking_difference"], x["max_abs_velocity_estimation_error"]) for x in ok
                    if x["rate"] == r}) == 1 for r in rates)
    counts = st["sensors"]["encoders"]["encoder_counts"]
    ng = h["noise_gain"]
    sd = st["sensors"]["noise"]["noise_std"]
    noise = ", ".join(f"{ng[dp_key]:.4g} 1/s at {float(dp_key) / 1000:g} kHz (so {sd:g} rad of noise gives about "
                      f"{ng[dp_key] * sd:.2g} rad/s RMS on qdhat)" for dp_key in ng if ng[dp_key] not in (None, math.inf))
    out.append(
        "An observer that can run at a real rate needs its fastest error eigenvalue below about 2/dt (Euler) or "
        f"{rk4_limit:.4g}/dt (RK4): at {rates[0] / 1000:g} kHz, |lambda| below {2 * rates[0]:.4g} or "
        f"{rk4_limit * rates[0]:.4g} 1/s, against "
        f"{lam:.4g} for (5.28)-(5.29) as printed. The workbench's position-only HGO (poles at -1/eps, eps = "
        f"{h['observer_parameters']['eps'][0]:g}) is such an observer: observer stable for dt < "
        f"{h['observer']['euler']:.4g} s (Euler) and {h['observer']['rk4']:.4g} s (RK4), the sampled loop for dt < "
        f"{h['closed_loop']['rk4']:.4g} s (RK4). Its sampled runs all finish ({len(ok)} of "
        f"{len([x for x in h['runs'] if x['rate'] is not None])}) and stay within max |e - e continuous| = {diffs}"
        + (f"; encoders (step 2 pi/{counts} = {2 * math.pi / counts:.3g} rad) and noise give the same errors to the "
           "digits shown: at these rates the sampling, not the sensor, sets them. " if same else ". ")
        + f"Its noise gain is {noise}."
    )
    return out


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
    tv = thesis_values()["ch6_peak_abs_tau"]
    ref = tv["value"]
    peaks = summ["peak_abs_tau_per_arm"]
    rows, classes = [], {}
    for i, pk in enumerate(peaks):
        r = ref[i] if i < len(ref) else None
        ratio, cls = _ratio_cell(pk, r, "why-ch6-peaks")
        if cls:
            classes[(i, 3)] = cls
        rows.append([f"arm {i + 1}", f"{pk:.1f}", "" if r is None else f"~{r} (Fig. {tv['figure'][i]})", ratio])
    s.blocks.append(Table("sync-peaks", ["arm", "peak |tau| (N m)", "thesis peak |tau| (N m)", "ratio"], rows,
                          f"Peak applied torque per arm, loop resolution '{summ['loop']}', observer form ({summ['observer_form']}); "
                          f"thesis values from {THESIS_VALUES}. Ratios outside {RATIO_BAND[0]}-{RATIO_BAND[1]} are highlighted.",
                          cmd, html_cols=(3,), cell_classes=classes))
    s.blocks.append(_html_par(
        "why-ch6-peaks",
        "The thesis gives neither the coupling gains K_ij nor the force waveform nor a resolution of the algebraic loop "
        "(6.20); the scenario file states the choices made. The thesis's own peaks (about 200 / 270 / 90 N m for three "
        "identical arms started 0.05 rad apart) are the tops of its figure axes, read by eye.",
        "Why the chapter 6 peak torques differ."))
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
    s.blocks.append(("heading", "sync-figures", "Chapter 6 figures"))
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
        rows = _bench_rows(f.stem, d)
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
            s.blocks.append(Figure("bench-derive-sympy.png", _png(fig), "Derivation time, workbench vs SymPy Lagrange, planar chains.", "workbench bench --only derive"))
    return s


def _fmt(x):
    return f"{x:.4g}" if isinstance(x, float) else str(x)


_PCPP_COLUMNS = (("portable", "headers -O3"), ("native", "headers -O3 -march=native"), ("wheel", "wheel library"))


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


def _bench_rows(name, d):
    """Curated rows of a benchmark result: the measured quantities and their goals."""
    rows = []
    if name == "derive":
        for r, v in d.get("derive_7dof", {}).items():
            rows.append([f"workbench derive --robot {r} (all checks): wall s", _fmt(v["seconds"]), f"<= {v['goal_s']:g}"])
        for k, v in d.get("growth_7_over_6", {}).items():
            rows.append([f"SX operations of {k}: 7-joint chain / 6-joint chain", _fmt(v), "<= 1.6" if k == "M" else "polynomial"])
        for r in d.get("sympy_vs_workbench", []):
            if "sympy_s" in r:
                rows.append([f"{r['n']} joints: SymPy Lagrange / workbench time", _fmt(r["ratio_sympy_over_workbench"]), ""])
            else:
                rows.append([f"{r['n']} joints: SymPy Lagrange", r.get("sympy", ""), ""])
    elif name == "closed_loop":
        runs = d.get("case4", {}).get("runs", {})
        c = runs.get("cvodes_c", {}).get("wall_s")
        lab = {"cvodes_c": "CVODES on the generated C", "cvodes_vm": "CVODES on the CasADi VM",
               "scipy_lsoda": "SciPy LSODA", "scipy_radau": "SciPy Radau"}
        for k, v in runs.items():
            rows.append([f"15 s case 4, {lab.get(k, k)}: wall s", _fmt(v.get("wall_s")), ""])
            if c and k.startswith("scipy"):
                rows.append([f"{lab.get(k, k)} / CVODES on the generated C: wall-time ratio", _fmt(v["wall_s"] / c), ">= 20" if "lsoda" in k else ""])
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
            rows.append([f"p-arm controller in C, p = {r['p']}: {r['ns_per_call']:.4g} ns per call against p x single arm "
                         f"{r['p_times_single_arm_ns']:.4g} ns (ratio)", _fmt(r["ratio"]), ""])
    elif name == "check":
        rows.append([f"workbench check --source khan2015: wall s ({d.get('claims', '?')} claims)", _fmt(d.get("total_seconds")),
                     f"<= {d['goal_seconds']:g}" if "goal_seconds" in d else ""])
        if "load_seconds" in d:
            rows.append(["loading the derivation files, s", _fmt(d["load_seconds"]), ""])
        for k, n in sorted(d.get("verdicts", {}).items()):
            rows.append([f"claims that {k}", str(n), ""])
        for e in d.get("slowest", [])[:3]:
            rows.append([f"slowest claim {e['id']} ({e['kind']}, {e['method']}), s", _fmt(e["seconds"]), ""])
        if "proven_share_of_holds" in d:
            rows.append(["khan2015: share of holds proven", _fmt(d["proven_share_of_holds"]), ">= 0.85"])
        for k, n in sorted(d.get("proof_kinds", {}).items()):
            rows.append([f"khan2015: {k} proofs", str(n), ""])
        ex = d.get("examples")
        if ex:
            rows.append([f"workbench check --source derivations/examples: wall s ({ex.get('claims', '?')} claims)", _fmt(ex.get("total_seconds")),
                         f"<= {ex['goal_seconds']:g}"])
            rows.append(["derivations/examples: share of holds proven", _fmt(ex.get("proven_share_of_holds")), f">= {ex['goal_proven_share']:g}"])
            for k, n in sorted(ex.get("proof_kinds", {}).items()):
                rows.append([f"derivations/examples: {k} proofs", str(n), ""])
    elif name == "codegen":
        ns = d.get("ns_per_step", {})
        labels = {"c": "generated C", "vm": "CasADi VM (per call from Python)", "numpy": "NumPy reference"}
        goals = d.get("goals", {})
        for k, v in ns.items():
            goal = f"<= {goals['c_le_1us']['goal_ns']:g}" if k == "c" and "c_le_1us" in goals else ""
            rows.append([f"controller + observer step, {labels.get(k, k)}: ns", _fmt(v), goal])
        r = d.get("ratios", {})
        rl = {"vm_over_c": "VM / C", "vm_serial_map_over_c": "VM serial map / C (no Python call overhead)",
              "numpy_over_c": "NumPy / C", "numpy_over_vm": "NumPy / VM"}
        for k, v in r.items():
            goal = f">= {goals['vm_over_c_ge_4']['goal']:g}" if k == "vm_over_c" and "vm_over_c_ge_4" in goals else ""
            rows.append([f"time ratio {rl.get(k, k.replace('_', ' '))}", _fmt(v), goal])
        if "c_vs_vm_relerr" in d.get("correctness", {}):
            rows.append(["max relative |C - VM| at the benchmark state", _fmt(d["correctness"]["c_vs_vm_relerr"]), "0 (round-off)"])
    elif name == "design":
        for k, v in d.get("designs", {}).items():
            rows.append([f"workbench simulate --design {k} (fresh compile cache, all in): s", _fmt(v["cli_simulate_fresh_cache_s"]),
                         f"<= {v['goal_s']:g}"])
            g = v.get("per_run_goal_ratio", 1.5)
            rows.append([f"{k}: wb.simulate per run / integration alone", _fmt(v["simulate_ratio"]), f"<= {g:g}"])
            if "sweep_ratio" in v:
                rows.append([f"{k}: wb.sweep per run / integration alone", _fmt(v["sweep_ratio"]), f"<= {g:g}"])
        for k, v in d.get("scenarios", {}).items():
            rows.append([f"workbench simulate --scenario {k} (fresh compile cache, all in): s", _fmt(v["cli_simulate_fresh_cache_s"]),
                         f"<= {v['goal_s']:g}"])
    elif name == "growth":
        ex, goals = d.get("exponents", {}), d.get("goals", {})
        for k, v in ex.items():
            g = goals.get("exponent_max", {}).get(k)
            rows.append([f"SX operations ~ n^k, 6-20 joints: k of {k}", _fmt(v), f"<= {g:g}" if g else ""])
        for t, w in d.get("whole_bundle", {}).items():
            g = goals.get("build_s_max", {}).get(t)
            if "total_s" in w:
                rows.append([f"{t}: whole bundle, generate + gcc -O2: s", _fmt(w["total_s"]), f"<= {g:g}" if g else ""])
                if t == "panda":
                    rows.append([f"{t}: whole bundle C: bytes", str(w["c_bytes"]), f"<= {goals.get('panda_c_bytes_max', 1e6):g}"])
            else:
                rows.append([f"{t}: whole bundle", "; ".join(f"{a}: {b}" for a, b in w.items()), ""])
    elif name == "pinocchio_cpp":
        for r in d.get("rows", []):
            rows.append([f"{r['robot']}: generated {r['generated']} / Pinocchio {r['pinocchio']} (ns {r['ns_generated']:.4g} / "
                         f"{r['ns_pinocchio']:.4g}; outputs agree: {'yes' if r.get('agree') else 'no'})", _fmt(r["ratio"]),
                         f"<= {r['goal']:g}"])
    elif name == "sweep":
        pr, big, dk = d.get("per_run", {}), d.get("big", {}), d.get("dask", {})
        goals = pr.get("goals", {})
        if "sweep_over_integration" in pr:
            rows.append([f"{d.get('scenario', '')}: sweep per run / integration alone (interleaved blocks)",
                         _fmt(pr["sweep_over_integration"]), f"<= {goals.get('sweep_over_integration <=', 1.2):g}"])
        if "lsoda_over_sweep_per_run" in pr:
            rows.append(["one SciPy LSODA run (numpy rhs) / sweep per run", _fmt(pr["lsoda_over_sweep_per_run"]),
                         f">= {goals.get('lsoda_over_sweep_per_run >=', 20):g}"])
        if "wall_s" in big:
            rows.append([f"{big.get('runs')} runs, {big.get('mode', '')}: wall s", _fmt(big["wall_s"]),
                         f"<= {big['goal_wall_s <=']:g}" if big.get("goal_wall_s <=") else ""])
        if "speedup_2_over_1" in dk:
            rows.append([f"Dask LocalCluster, {dk.get('runs')} runs: 2 workers / 1 worker speed-up", _fmt(dk["speedup_2_over_1"]),
                         f">= {dk.get('goal_speedup >=', 1.7):g}"])
        if "load_average_before" in d:
            rows.append(["machine load average before / after (1 min)",
                         f"{d['load_average_before'][0]:.2f} / {d['load_average_after'][0]:.2f}", ""])
        cm = d.get("cost_model", {})
        if cm.get("table"):
            t64 = next((r["total_s"] for r in cm["table"] if r["workers"] == 64), None)
            if t64 is not None:
                rows.append(["1e6-run study on 64 Dask workers (cost model from the measured c and o): hours", _fmt(t64 / 3600), ""])
    elif name == "mujoco":
        m = d.get("mujoco", {})
        rows.append([f"{d.get('horizon_s', 10):g} s of the panda example, {d.get('rate_hz', 1000):g} Hz control on MuJoCo "
                     f"({m.get('integrator', '')}, {m.get('timestep', 0) * 1e3:g} ms steps): run loop / mj_step in a Python loop",
                     _fmt(d["ratio"]), f"<= {d.get('goal_ratio', 2):g}"])
        rows.append(["whole wb.simulate call / mj_step in a Python loop", _fmt(d["whole_call_ratio"]), ""])
        rows.append(["run loop / mj_step(m, d, n) in C", _fmt(d["ratio_vs_c_stepping"]), ""])
        rows.append(["overhead per control sample (sensor, controller_step, actuator): us", _fmt(d["overhead_per_sample_us"]), ""])
    else:
        summ = d.get("summary")
        src = summ if isinstance(summ, dict) else {k: v for k, v in d.items() if isinstance(v, (int, float, str))}
        rows = [[k.replace("_", " "), _fmt(v), ""] for k, v in src.items()]
    return [r + [_met(r[1], r[2])] for r in rows]


def _met(value, goal):
    """'yes' / 'no' when the goal is a number bound (<= x, >= x), else ''."""
    m = re.fullmatch(r"(<=|>=)\s*([-+0-9.eE]+)", str(goal).strip())
    v = re.match(r"\s*([-+0-9.eE]+)", str(value))
    if not (m and v):
        return ""
    try:
        x, g = float(v.group(1)), float(m.group(2))
    except ValueError:
        return ""
    return "yes" if (x <= g if m.group(1) == "<=" else x >= g) else "no"


# ----------------------------------------------------------------------------
# printed statements as mathematics

_GREEK = {
    "alpha": "α", "beta": "β", "gamma": "γ", "Gamma": "Γ", "delta": "δ", "Delta": "Δ", "eps": "ε", "epsilon": "ε",
    "zeta": "ζ", "eta": "η", "theta": "θ", "Theta": "Θ", "lambda": "λ", "Lambda": "Λ", "mu": "μ", "xi": "ξ",
    "pi": "π", "sigma": "σ", "varsigma": "ς", "tau": "τ", "phi": "φ", "Phi": "Φ", "omega": "ω", "Omega": "Ω",
}
_ACCENT = {"hat": "\u0302", "tilde": "\u0303", "dot": "\u0307", "dd": "\u0308"}
_UPRIGHT = {"sin", "cos", "tan", "exp", "log", "max", "min", "sqrt", "diag", "det", "sum", "tr", "sign"}
_IDENT = re.compile(r"(?P<base>[A-Za-z]+?)(?P<num>\d*)(?P<acc>hat|tilde|dot|dd)?(?P<acc2>_dot)?(?:_(?P<sub>[A-Za-z0-9]+))?")
_TOKEN = re.compile(r"(?P<sup>\^(?:\{[^{}]*\}|\([^()]*\)|-?[A-Za-z0-9]+))|(?P<id>[A-Za-z_][A-Za-z0-9_]*)|(?P<op><=|>=|>>|<<|!=|==|->|\|\||\*)|(?P<other>.)", re.S)
_WORDS = {"that", "what", "chat", "add", "odd", "a", "at", "is", "as", "in", "of", "on", "to", "by", "or", "if", "it", "be"}
_OPS = {"<=": "≤", ">=": "≥", ">>": "≫", "<<": "≪", "!=": "≠", "==": "=", "->": "→", "||": "‖", "*": "·"}


def _math_ident(tok):
    """``lambda1`` -> λ<sub>1</sub>, ``ahat`` -> â, ``qdd_r`` -> q̈<sub>r</sub>; English words unchanged."""
    import html as _h

    m = _IDENT.fullmatch(tok)
    if tok in _UPRIGHT or tok.lower() in _WORDS:
        return _h.escape(tok)
    if not m:
        return _h.escape(tok)
    base = m.group("base")
    if not (len(base) == 1 or base in _GREEK):
        return _h.escape(tok)
    out = _GREEK.get(base, base)
    for acc in (m.group("acc"), "dot" if m.group("acc2") else None):
        if acc:
            out += _ACCENT[acc]
    subs = [x for x in (m.group("num"), m.group("sub")) if x]
    sub = ",".join(_GREEK.get(x, x) for x in subs)
    return f"<i>{out}</i>" + (f"<sub>{sub}</sub>" if sub else "")


def pretty_statement(text):
    """A printed statement in plain text (``Vdot <= -e^T K e``) as HTML mathematics (V̇ ≤ −eᵀ K e).

    .. math::

        \\texttt{lambda1} \\mapsto \\lambda_1,\\quad \\texttt{e\\^{}T} \\mapsto e^{T},\\quad
        \\texttt{<=} \\mapsto \\le,\\quad \\texttt{||S||} \\mapsto \\lVert S \\rVert

    Greek names, accents (``hat``, ``tilde``, ``dot``, ``dd``), subscripts and
    superscripts become typeset symbols; words that are not single letters or
    Greek names stay as they are.
    """
    import html as _h

    out, prev = [], " "
    for m in _TOKEN.finditer(text):
        kind, tok = m.lastgroup, m.group()
        if kind == "sup":
            body = tok[1:]
            if body[:1] in "{(":
                body = body[1:-1]
            out.append(f"<sup>{pretty_statement(body)}</sup>")
        elif kind == "id":
            out.append(_h.escape(tok) if prev == "'" else _math_ident(tok))
        elif kind == "op":
            out.append(_h.escape(_OPS[tok]))
        elif tok == "-" and (prev in " (=[,;:" or not out):
            out.append("\u2212")
        else:
            out.append(_h.escape(tok))
        prev = tok[-1:]
    return '<span class="stmt">' + "".join(out) + "</span>"


def reproduction_section(quick=False):
    """The search over the quantities the thesis leaves open (:mod:`.reproduction`, ``workbench sweep``)."""
    from . import reproduction as rp

    n, refine = (16, 0) if quick else (64, 20)
    res = rp.search(n=n, seed=0, refine=refine, workers=1)
    s = Section(
        "reproduction",
        "What reproduces the thesis's figures",
        f"The quantities the thesis leaves open (the force waveform and amplitude within the figures' axes, what "
        f"'initial error' means for the plant and the observer, gamma_eta, etahat(0), the TVHGO ramp) searched with "
        f"workbench.sweep: {n} seeded draws, the same draw in every case"
        + (", then a Nelder-Mead refinement of every case no draw reproduces" if refine else "")
        + f". A case is reproduced when the peak |tau| is within {100 * rp.TORQUE_TOL:.0f} % of the figure's and the "
        "velocity estimation error within the figure's range.",
    )
    rows = []
    for case, c in res["cases"].items():
        pr, vr, cl = c["peak_tau_range"], c["vel_err_range"], c["closest"]
        ref = c.get("refined")
        close = "-" if cl is None else f"{cl['peak_tau']:.1f} N m, {cl['vel_err']:.3g} rad/s"
        if ref:
            close += f"; refined: {ref['peak_tau']:.1f} N m, {ref['vel_err']:.3g} rad/s"
        rows.append([case, f"{c['target']['peak_tau']:g}", "-" if not pr else f"{pr[0]:.1f} - {pr[1]:.1f}",
                     "-" if not vr else f"{vr[0]:.3g} - {vr[1]:.3g}", c["verdict"], close])
    s.blocks.append(Table("reproduction", ["case", "figure peak |tau| (N m)", "searched peaks (N m)",
                                           "max |qd - qdhat| range (rad/s)", "verdict", "closest run"], rows,
                          "Which choices reproduce which figure (derivations/khan2015/reproduction.py).",
                          f"python derivations/khan2015/reproduction.py (n = {n})"))
    j = res["joint"]
    s.blocks.append(f"One consistent reading (the same draw in every case): draw {j['best_draw']} matches "
                    f"{j['cases_matched']} of {len(res['cases'])} cases ({', '.join(j['cases']) or 'none'}).")
    for k, v in res["not_searched"].items():
        s.blocks.append(f"Not searched: {k}: {v}.")
    s.data["reproduction"] = {k: v for k, v in res.items() if k not in ("wall_s",)}
    _printed_reading_blocks(s, quick)
    return s


def _printed_reading_blocks(s, quick):
    """(5.5) as printed, ``Sr = qdd + Lambda edot``: its two implementable readings per case (:mod:`.printed_reading`)."""
    from . import printed_reading as pr

    res = pr.printed_reading(simulate=not quick)
    rows = []
    for case, e in res.items():
        est, m = e["estimated"]["loop_jacobian"], e["measured"]
        if m["status"] == "ok":
            meas = (f"{m['peak_tau']:.1f} N m, max |qd - qdhat| {m['vel_err']:.3g} rad/s: "
                    + ("reproduces" if m["reproduces"] else "does not reproduce"))
        else:
            meas = m["status"]
        rows.append([case, f"{pr._reproduction().TARGETS[case]['peak_tau']:g}", f"{est['sv_min_max']:.1e}", meas])
    s.blocks.append(Table("printed_reading", ["case", "figure peak |tau| (N m)",
                                              "estimated qdd (5.29): largest sampled min singular value of the loop Jacobian",
                                              "measured qdd: IDAS run of the DAE"], rows,
                          "(5.5) as printed, Sr = qdd + Lambda edot: with the observer's acceleration estimate the loop "
                          "Jacobian I - d(x2hat_dot)/dz is singular at every sampled state (M0 Sr in (5.6) cancels "
                          "M0^-1 tau in (5.29)): no unique acceleration, nothing to simulate. With the plant's acceleration "
                          "measured, the closed loop is a DAE; IDAS runs it from a consistent acceleration (least squares) "
                          "or the table says none was found (derivations/khan2015/printed_reading.py).",
                          "python derivations/khan2015/printed_reading.py"))
    s.data["printed_reading"] = {c: {"estimated": e["estimated"],
                                     "measured": {k: v for k, v in e["measured"].items() if k != "solver"}}
                                 for c, e in res.items()}
