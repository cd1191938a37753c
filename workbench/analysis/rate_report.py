"""The text and JSON of a design's rate limits (``workbench design rate``)."""
from __future__ import annotations

import math

from .sampled_maps import METHODS

__all__ = ["format_table", "json_ready"]


def _fmt_dt(v):
    if v is None:
        return "-"
    if not math.isfinite(v):
        return "inf (every period)"
    if v == 0:
        return "0 (no period)"
    return f"{v:.6g} s ({1 / v:.4g} Hz)"


def format_table(design, res):
    """The text table of :func:`rate_limits`'s result."""
    lines = [f"largest stable period of design {design.name} ({res['samples']} reference samples over "
             f"0..{design.horizon:g} s; rk4 with {res['substeps']} step(s) per period"
             + (f"; closed loop with a delay of {res['delay']} sample(s)" if res.get("delay") else "") + ")"]
    w = max(len(_fmt_dt(v)) for part in ("observer", "closed_loop") for v in res[part].values())
    w = max(w, 6)
    lines.append(f"  {'':<12}" + "".join(f"  {m:<{w}}" for m in METHODS))
    for part, label in (("observer", "observer"), ("closed_loop", "closed loop")):
        lines.append(f"  {label:<12}" + "".join(f"  {_fmt_dt(res[part][m]):<{w}}" for m in METHODS))
    if "rate" in res:
        ng = res.get("noise_gain")
        if ng is None:
            lines.append(f"noise gain at {res['rate']:g} Hz: none (no observer)")
        else:
            lines.append(f"noise gain at {res['rate']:g} Hz (RMS velocity-estimate error per unit position-noise std, 1/s): "
                         + ", ".join(f"{m} {ng[m]:.6g}" for m in METHODS))
        for wline in res.get("warnings", []):
            lines.append("warning: " + wline)
    for n in res.get("notes", []):
        lines.append("note: " + n)
    return "\n".join(lines)


def json_ready(res):
    """The result with inf/nan as strings (strict JSON)."""
    if isinstance(res, float) and not math.isfinite(res):
        return "inf" if res > 0 else ("-inf" if res < 0 else "nan")
    if isinstance(res, dict):
        return {k: json_ready(v) for k, v in res.items()}
    if isinstance(res, (list, tuple)):
        return [json_ready(v) for v in res]
    return res
