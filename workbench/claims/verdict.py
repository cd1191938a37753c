"""The result of a claim: :class:`Verdict` (verdict, method, evidence, counterexample, certificate)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Verdict", "VERDICTS", "short_value", "json_float"]

VERDICTS = ("holds", "fails", "inconclusive")


@dataclass
class Verdict:
    """Result of :meth:`Claim.evaluate`."""

    verdict: str
    method: str
    evidence: dict = field(default_factory=dict)
    counterexample: dict | None = None
    proven: bool = False
    certificate: dict | None = None

    def _repr_html_(self):
        from ..report.display import verdict_html

        return verdict_html(self)

    @property
    def label(self):
        """``holds (proven: interval)``, ``holds (unrefuted)``, ``fails`` or ``inconclusive``."""
        if self.verdict == "holds":
            return f"holds (proven: {self.certificate['method']})" if self.proven else "holds (unrefuted)"
        return self.verdict

    def summary(self):
        """One line of evidence for the table."""
        ev = self.evidence
        if self.counterexample is not None:
            c = self.counterexample
            pt = ", ".join(f"{k}={short_value(v)}" for k, v in list(c["point"].items())[:6]) or "the given values"
            if "condition" in c:
                pt += f" ({c['condition']})"
            if "conditions" in ev:
                n_ok = sum(i["verdict"] == "holds" for i in ev["conditions"])
                pt += f"; {n_ok}/{len(ev['conditions'])} conditions hold"
            return f"{self.method}; lhs={c['lhs']:.6g} rhs={c['rhs']:.6g} at {pt}"
        bits = [self.method]
        if self.verdict == "holds" and not self.proven and ev.get("not_proven"):
            bits.append("not proven: " + str(ev["not_proven"])[:60])
        if "exact" in ev and self.method == "symbolic":
            bits.append(ev["exact"])
        if "conditions" in ev:
            n_ok = sum(c["verdict"] == "holds" for c in ev["conditions"])
            bits.append(f"{n_ok}/{len(ev['conditions'])} conditions hold")
        for key in ("samples", "max_residual", "max_violation", "min_eigenvalue", "max_eigenvalue", "note"):
            if key in ev:
                bits.append(f"{key}={short_value(ev[key])}")
        if isinstance(ev.get("margin"), dict):
            m = ev["margin"]
            at = ", ".join(f"{k}={short_value(v)}" for k, v in list(m.get("at", {}).items())[:6])
            bits.append(f"strict margin {m['relative']:.3g} (tolerance {m['tolerance']:.3g}) at {at or 'the given values'}")
        return "; ".join(bits)


def short_value(v):
    """A short printable form of an evidence value (4 significant digits, 4 list entries)."""
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(short_value(a) for a in v[:4]) + (", ..." if len(v) > 4 else "") + "]"
    return str(v)


def json_float(a):
    """``a`` as a JSON-safe float (``inf`` as ``+-1e308``, NaN kept)."""
    return float(a) if np.isfinite(a) else (float("nan") if np.isnan(a) else float(np.sign(a) * 1e308))

