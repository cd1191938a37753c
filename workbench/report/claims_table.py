"""Claims and their verdicts as report tables: one row per claim, its certificate, evidence and counterexample.

:func:`claims_table` turns ``(claim, verdict)`` pairs (from :func:`workbench.claims.run.run_check`)
into a :class:`~workbench.report.render.Table` whose rows link by :func:`claim_anchor`;
the cell formatters (:func:`format_counterexample`, :func:`format_evidence`,
:func:`format_certificate`) read the claim's record (:func:`workbench.claims.reporting.record`).
:func:`claim_group` groups claim ids by their first number (``"5.17"``, ``"T5.1"`` -> ``"5"``)
and :func:`check_with_progress` runs a check in a thread while it reports progress.
"""
from __future__ import annotations

import re
import time

import numpy as np

from .render import Table
from .statements import pretty_statement

__all__ = [
    "CLAIMS_HEADER",
    "claims_table",
    "claim_anchor",
    "claim_group",
    "is_probabilistic",
    "format_point",
    "format_counterexample",
    "format_evidence",
    "format_certificate",
    "verdict_text",
    "check_with_progress",
]

#: The columns of :func:`claims_table`.
CLAIMS_HEADER = ["id", "printed statement", "reading", "verdict", "method and certificate", "evidence",
                 "counterexample (re-evaluated)"]


def format_point(point):
    """A point ``{name: value}`` as ``"q = [0.1, 0.2], t = 1.5"`` (vectors to 4 decimals, scalars to 4 digits)."""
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


def format_counterexample(r):
    """The counterexample cell: where the claim fails and both sides there (the point once, never a bare ``"; "``).

    Parameters
    ----------
    r : dict
        A claim's record (:func:`workbench.claims.reporting.record`).

    Returns
    -------
    str
        ``""`` without a counterexample; for a condition claim, every failing condition with its
        two sides (``"fails at the stated values: ..."``); otherwise ``"at <point>: lhs = .., rhs = .."``.
    """
    cex = r.get("counterexample")
    if not cex:
        return ""
    sides = _sides(cex)
    conds = [c for c in (r.get("evidence") or {}).get("conditions", []) if c.get("verdict") == "fails"]
    if conds:  # a Condition: every failing condition with its two sides, at the stated gains
        where = "at the stated values" if not cex.get("point") else f"at {format_point(cex['point'])}"
        items = []
        for c in conds:
            sub = c.get("counterexample") or {}
            cs = _sides(c) or _sides(sub)
            pt = f" at {format_point(sub['point'])}" if sub.get("point") and sub.get("point") != cex.get("point") else ""
            items.append(f"{c.get('condition', '?')}" + (f": {cs}" if cs else "") + pt
                         + (f" ({c['reading']})" if c.get("reading") else ""))
        return f"fails {where}: " + "; ".join(items)
    label = cex.get("condition")
    if cex.get("point"):
        return f"at {format_point(cex['point'])}: {sides}" + (f" ({label})" if label else "")
    return f"{label}: {sides}" if label else f"at the stated values: {sides}"


def format_evidence(r, v):
    """Method and search effort of a verdict ``v`` with record ``r``; a failing point is left to the counterexample cell."""
    summary = v.summary()
    if not r.get("counterexample"):
        return summary
    parts = [p for p in summary.split("; ") if not p.lstrip().startswith(("lhs=", "lhs ="))]
    ev = r.get("evidence") or {}
    extra = [f"{k.replace('_', ' ')} {ev[k]}" for k in ("samples", "ipopt_starts") if k in ev]
    return "; ".join(parts + [x for x in extra if x not in " ".join(parts)]) or r.get("method", "")


def claim_anchor(claim_id):
    """The HTML id of a claim's row: ``"claim-"`` and the id with characters outside ``[A-Za-z0-9_.-]`` as ``_``."""
    return "claim-" + re.sub(r"[^A-Za-z0-9_.-]", "_", claim_id)


def is_probabilistic(cert):
    """True when a certificate's proof rests on a randomized test (identity test), also inside items or compositions."""
    if not isinstance(cert, dict):
        return False
    if cert.get("probabilistic"):
        return True
    data = cert.get("data") or {}
    subs = list(data.get("certificates", [])) + [data.get("identity")]
    return any(is_probabilistic(c) for c in subs if c)


def format_certificate(r):
    """The proof method of record ``r`` and a compact view of its certificate (sizes of its first three parts)."""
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
    kind = "; probabilistic proof, error probability in the certificate" if is_probabilistic(cert) else "; deterministic proof"
    return cert["method"] + (f" ({', '.join(bits[:3])})" if bits else "") + kind


def verdict_text(r):
    """``"holds (proven)"``, ``"holds (proven, probabilistic)"``, ``"holds (unrefuted)"``, or the verdict itself."""
    if r["verdict"] != "holds":
        return r["verdict"]
    if not r.get("proven"):
        return r["verdict"] + " (unrefuted)"
    return r["verdict"] + (" (proven, probabilistic)" if is_probabilistic(r.get("certificate")) else " (proven)")


def claims_table(name, pairs, caption, source):
    """A table of claims with their verdicts, and the records behind it.

    Parameters
    ----------
    name : str
        The table's name (its ``data/<name>.json`` and HTML id).
    pairs : iterable of (Claim, Verdict)
        As returned by :func:`workbench.claims.run.run_check`.
    caption, source : str
        The caption and the command that produced the verdicts.

    Returns
    -------
    table : Table
        Columns :data:`CLAIMS_HEADER`; statements typeset by :func:`pretty_statement`;
        each row's HTML id is :func:`claim_anchor` of its claim.
    records : list of dict
        The claims' records, in row order.
    """
    from ..claims.reporting import record

    rows, records, ids = [], [], []
    for c, v in pairs:
        r = record(c, v)
        records.append(r)
        ids.append(claim_anchor(r["id"]))
        rows.append([r["id"], pretty_statement(r["statement"]), r.get("reading") or "", verdict_text(r),
                     format_certificate(r), format_evidence(r, v), format_counterexample(r)])
    return Table(name, list(CLAIMS_HEADER), rows, caption, source, html_cols=(1,), row_ids=ids), records


def claim_group(claim_id):
    """The first number in a claim id (``"5.17"``, ``"T5.1"``, ``"R6.5"`` -> ``"5"``, ``"5"``, ``"6"``), else ``"other"``."""
    m = re.search(r"\d+", claim_id)
    return m.group() if m else "other"


def check_with_progress(source, *, only=None, jobs=1, expected_seconds=40.0, progress=None):
    """``run_check(source, only=only, jobs=jobs)`` in a thread, reporting ``progress(fraction, label)`` every 0.5 s.

    Parameters
    ----------
    source : str
        A claims source (:func:`workbench.claims.sources.source_files`).
    only : list of str, optional
        Claim ids to check (comma-joined entries, as ``workbench check --only``).
    jobs : int
        Worker processes of the check.
    expected_seconds : float
        The check's expected wall time: the fraction is ``elapsed / expected_seconds``, at most 0.95.
    progress : callable, optional
        ``progress(fraction, label)``.

    Returns
    -------
    tuple of (Claim, Verdict)
        What :func:`~workbench.claims.run.run_check` returns; its exception is re-raised here.
    """
    import threading

    from ..claims.run import run_check

    box = {}

    def work():
        try:
            box["pairs"] = tuple(run_check(source, only=only, jobs=jobs))
        except BaseException as exc:  # re-raised in the caller's thread
            box["error"] = exc

    th = threading.Thread(target=work, daemon=True)
    t0 = time.perf_counter()
    th.start()
    while th.is_alive():
        th.join(0.5)
        if progress:
            el = time.perf_counter() - t0
            progress(min(0.95, el / expected_seconds), f"checking claims ({el:.0f} s)")
    if "error" in box:
        raise box["error"]
    return box["pairs"]
