"""The text and JSON of a design's rate limits (``workbench design rate``)."""
from __future__ import annotations

import math

from .sampled_maps import METHODS

__all__ = ["format_table", "format_region_table", "json_ready"]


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


def format_region_table(design, res):
    """The text table of :func:`workbench.analysis.rates_region.region_rate_limits`'s result: per part and
    method the worst draw's period, the draw, the range over the draws and the design as given."""
    info = res["region"]
    lines = [f"largest stable period of design {design.name} over {res['draws']} robots drawn from the region "
             f"(level {info['level']:g}, seed {res['seed']}, {res['distribution']}; {info['rejected']} of {info['tried']} "
             f"points rejected, {info['projected_share']:.0%} projected); {res['samples']} reference samples over "
             f"0..{design.horizon:g} s; rk4 with {res['substeps']} step(s) per period"
             + (f"; closed loop with a delay of {res['delay']} sample(s)" if res.get("delay") else "") + ")"]
    given = res.get("given")
    head = ["part", "method", "worst (s)", "draw", "range over the draws (s)", "identified robot (s)"] \
        + (["design as given (s)"] if given else [])
    rows = []
    for part, label in (("observer", "observer"), ("closed_loop", "closed loop")):
        for m in METHODS:
            w = res["worst"][part][m]
            lo, hi = res["range"][part][m]
            rows.append([label, m, _fmt_dt(w["value"]), str(w["draw"]), f"{lo:.6g} .. {hi:.6g}", _fmt_dt(w["nominal"])]
                        + ([_fmt_dt(given[part][m])] if given else []))
    width = [max(len(r[k]) for r in rows + [head]) for k in range(len(head))]
    for r in [head] + rows:
        lines.append("  " + "  ".join(c.ljust(width[k]) for k, c in enumerate(r)).rstrip())
    if "rate" in res:
        ng = res.get("noise_gain")
        if ng is None:
            lines.append(f"noise gain at {res['rate']:g} Hz: none (no observer)")
        else:
            lines.append(f"worst noise gain at {res['rate']:g} Hz (1/s): " + ", ".join(
                f"{m} {ng[m]:.6g} (draw {res['worst']['noise_gain'][m]['draw']})" for m in METHODS))
        for wline in res.get("warnings", []):
            lines.append("warning: " + wline)
    for i, rob in res["robots"].items():
        lines.append(f"draw {i} ({rob['how']}, Mahalanobis^2 {rob['mahalanobis2']:.4g} of {info['radius2']:.4g}): "
                     + ", ".join(f"{k} = {v:.6g}" for k, v in rob["base"].items()))
    for n in res.get("notes", []):
        lines.append("note: " + n)
    return "\n".join(lines)


def json_ready(res):
    """The result with inf/nan as strings (strict JSON)."""
    if isinstance(res, float) and not math.isfinite(res):
        return "inf" if res > 0 else ("-inf" if res < 0 else "nan")
    if isinstance(res, dict):
        return {(str(k) if not isinstance(k, str) else k): json_ready(v) for k, v in res.items()}
    if isinstance(res, (list, tuple)):
        return [json_ready(v) for v in res]
    return res
