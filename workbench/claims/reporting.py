"""Reporting verdicts: the table printed by ``workbench check`` and its JSON form."""
from __future__ import annotations

import json
import math

__all__ = ["record", "table", "to_json"]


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
    return obj


def record(claim, verdict):
    """The JSON record of one evaluated claim."""
    return _clean(
        {
            "id": claim.id,
            "statement": claim.statement,
            "kind": claim.kind,
            "reading": claim.reading,
            "verdict": verdict.verdict,
            "method": verdict.method,
            "evidence": verdict.evidence,
            "counterexample": verdict.counterexample,
        }
    )


def _cut(s, n):
    s = " ".join(str(s).split())
    return s if len(s) <= n else s[: n - 3] + "..."


def table(pairs):
    """Plain-text table: id, statement, verdict, one-line evidence."""
    rows = [("id", "statement", "verdict", "evidence")]
    for c, v in pairs:
        rows.append((c.id, _cut(c.statement, 60), v.verdict, _cut(v.summary(), 110)))
    w = [max(len(r[i]) for r in rows) for i in range(3)]
    lines = []
    for k, r in enumerate(rows):
        lines.append(f"{r[0]:<{w[0]}}  {r[1]:<{w[1]}}  {r[2]:<{w[2]}}  {r[3]}")
        if k == 0:
            lines.append("-" * (sum(w) + 6 + 20))
    counts = {}
    for _, v in pairs:
        counts[v.verdict] = counts.get(v.verdict, 0) + 1
    lines.append("")
    lines.append(", ".join(f"{n} {k}" for k, n in sorted(counts.items())) + f" ({len(pairs)} claims)")
    return "\n".join(lines)


def to_json(pairs):
    """``{"claims": [record, ...]}`` as a JSON string."""
    return json.dumps({"claims": [record(c, v) for c, v in pairs]}, indent=1)
