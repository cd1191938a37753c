"""Sections "The audit (every printed claim)" and "Verdicts at a glance".

:func:`audit_pairs` runs ``workbench check --source khan2015`` once per report (and per
``quick``); the model section shows its chapter 3 rows, the audit the others, the summary the
theorems and the counts. The tables are :func:`workbench.report.claims_table.claims_table`.
"""
from __future__ import annotations

import json
import re

from workbench.report import Section, Table
from workbench.report.claims_table import check_with_progress, claim_anchor, claim_group, claims_table
from workbench.report.statements import pretty_statement

from .common import ROOT

__all__ = ["QUICK_CLAIMS", "THEOREMS", "audit_pairs", "audit_section", "summary_section"]

#: ``--quick`` audits these claims only: the model (chapter 3), the theorems and the remarks.
QUICK_CLAIMS = re.compile(r"^(3\.|T\d|R\d)")
#: The theorems of the summary table.
THEOREMS = ("T5.1", "T5.2", "T5.3", "T6.1")
_AUDIT_CACHE = {}


def audit_pairs(quick=False, progress=None):
    """``(claim, verdict)`` pairs of the khan2015 check, computed once per report (and per ``quick``)."""
    import os

    key = bool(quick)
    if key in _AUDIT_CACHE:
        return _AUDIT_CACHE[key]
    only = None
    if quick:
        from workbench.claims import load_claims

        only = [",".join(c.id for c in load_claims("khan2015") if QUICK_CLAIMS.match(c.id))]
    expected = _expected_check_seconds() * (0.3 if quick else 1.0)
    _AUDIT_CACHE[key] = check_with_progress("khan2015", only=only, jobs=min(2, os.cpu_count() or 1),
                                            expected_seconds=expected, progress=progress)
    return _AUDIT_CACHE[key]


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
        chapters.setdefault(claim_group(c.id), []).append((c, v))
    all_records = []
    for ch in sorted(chapters, key=lambda x: (not x.isdigit(), int(x) if x.isdigit() else 0, x)):
        t, recs = claims_table(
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
        rows.append([f'<a href="#{claim_anchor(tid)}">{tid}</a>', pretty_statement(r["statement"]), r["verdict"], kind,
                     ", ".join(f'<a href="#{claim_anchor(i)}">{i}</a> {vd}' for i, vd in subs)])
        ids.append(None)
    s.blocks.append(Table("summary-theorems", ["theorem", "statement", "verdict", "kind of evidence", "its parts"], rows,
                          "The theorems of chapters 5 and 6 with their computed verdicts; the ids link to the audit rows.",
                          "workbench check --source khan2015", html_cols=(0, 1, 4)))
    s.blocks.append(Table("summary-counts", ["proven", "unrefuted", "fails", "inconclusive", "claims"],
                          [[n_proven, n_holds - n_proven, n_fails, n_inc, len(recs)]],
                          "Counts over every claim of the audit ('proven' read from each verdict's record, false when absent).",
                          "workbench check --source khan2015 --json"))
    return s

