"""Reporting verdicts: the table printed by ``workbench check`` and its JSON form."""
from __future__ import annotations

import json
import math

__all__ = ["record", "table", "to_json", "counts"]


def _clean(obj):
    """JSON-safe copy (NaN/inf as strings, numpy scalars as floats)."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        try:
            obj = obj.item()
        except (ValueError, AttributeError):
            obj = obj.tolist()
            return _clean(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    try:  # python-flint integers and rationals
        return int(obj) if type(obj).__name__ == "fmpz" else str(obj)
    except (TypeError, ValueError):  # pragma: no cover
        return str(obj)


def record(claim, verdict):
    """The JSON record of one evaluated claim."""
    return _clean(
        {
            "id": claim.id,
            "statement": claim.statement,
            "kind": claim.kind,
            "reading": claim.reading,
            "verdict": verdict.verdict,
            "proven": bool(verdict.proven),
            "certificate": verdict.certificate,
            "method": verdict.method,
            "evidence": verdict.evidence,
            "counterexample": verdict.counterexample,
        }
    )


def _cut(s, n):
    s = " ".join(str(s).split())
    return s if len(s) <= n else s[: n - 3] + "..."


def _wrap(s, n):
    import textwrap

    return textwrap.wrap(" ".join(str(s).split()), n, break_long_words=True, break_on_hyphens=False) or [""]


def table(pairs, width=(60, 100)):
    """Plain-text table: id, statement, verdict, evidence; long statements and evidence
    (counterexamples) wrap onto further lines of their column, never cut."""
    rows = [(["id"], ["statement"], ["verdict"], ["evidence"])]
    for c, v in pairs:
        rows.append(([c.id], _wrap(c.statement, width[0]), [v.label], _wrap(v.summary(), width[1])))
    w = [max(len(x) for r in rows for x in r[i]) for i in range(3)]
    lines = []
    for k, r in enumerate(rows):
        for j in range(max(len(col) for col in r)):
            cell = [col[j] if j < len(col) else "" for col in r]
            lines.append(f"{cell[0]:<{w[0]}}  {cell[1]:<{w[1]}}  {cell[2]:<{w[2]}}  {cell[3]}".rstrip())
        if k == 0:
            lines.append("-" * (sum(w) + 6 + 20))
    c = counts(pairs)
    lines.append("")
    lines.append(
        f"{c['proven']} proven, {c['unrefuted']} unrefuted, {c['fails']} fails, {c['inconclusive']} inconclusive"
        f" ({len(pairs)} claims; {c['holds']} holds, {c['proven_share']:.1%} of them proven)"
    )
    return "\n".join(lines)


def counts(pairs):
    """Verdict counts: ``proven`` / ``unrefuted`` (holds without certificate) / ``fails`` / ``inconclusive``."""
    out = {"proven": 0, "unrefuted": 0, "fails": 0, "inconclusive": 0, "holds": 0}
    for _, v in pairs:
        if v.verdict == "holds":
            out["holds"] += 1
            out["proven" if v.proven else "unrefuted"] += 1
        else:
            out[v.verdict] += 1
    out["proven_share"] = out["proven"] / out["holds"] if out["holds"] else 0.0
    return out


def to_json(pairs):
    """``{"claims": [record, ...]}`` as a JSON string."""
    c = counts(pairs)
    return json.dumps({"claims": [record(c_, v) for c_, v in pairs], "counts": c}, indent=1)
