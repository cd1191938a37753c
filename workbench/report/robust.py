r"""The design report's section "Robustness over the identified set" (issue 30).

A design whose ``uncertainty`` is an identified region (``wb.Design(..., uncertainty=ident.region(0.95))``),
or whose file's ``robustness()`` returns one under ``"region"``, gets this section in
``workbench report --design FILE``. Every number is computed here:

* **tracking over the region** -- ``wb.sweep(design, uncertainty=region, samples=N, seed=s)``
  (serial): the share of the N drawn robots whose tracking error meets ``tracking_bound`` (rad;
  a run that did not finish does not meet it). ``tracking="rms"`` (default) bounds the RMS
  tracking error over the run, ``"peak"`` the largest ``|qr_i - q_i|`` over the last 5 s of the
  run (the whole run when the horizon is 5 s or less); either is the worst joint's
  (``rms_tracking_error`` / ``max_abs_tracking_error_last_5s`` of a run's summary);
* **worst case** -- ``wb.worst_case(design, over=region, metric=..., bound=tracking_bound,
  start=sweep)``: the worst robot found, re-simulated, its base parameters, and its URDF written
  as ``robust/worst_case.urdf`` in the report folder (:attr:`workbench.report.render.Section.files`);
* **claims over the region** -- the design file's claims whose domain has a region
  (:meth:`workbench.claims.domain.Domain.region`), as the claims section decided them; without
  any, the default claim :math:`M(q; \beta) \succ 0` for every :math:`\beta` of the region and
  :math:`q` in the joints' position limits (:math:`[-\pi, \pi]` where a limit is not finite);
* **rate limits over the region** -- ``design.rate_limits(over=region, draws=..., seed=s)``
  (:mod:`workbench.analysis.rates_region`): the worst draw's largest stable period per part and
  step method beside the identified robot's.

The options (:data:`OPTIONS`: the design file's ``robustness()`` dict, then the report's own,
e.g. ``workbench report --design F --tracking-bound 0.02``) are checked before any work.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import WorkbenchError
from .render import Section, Table

__all__ = ["OPTIONS", "TRACKING", "robustness_options", "region_of_design", "region_claims", "default_claim",
           "robustness_section"]

#: The section's options and their defaults (module docstring).
OPTIONS = {"region": None, "tracking_bound": None, "tracking": "rms", "samples": 16, "seed": 0, "budget": 12,
           "starts": 1, "rate_draws": 8, "rate_samples": 21, "distribution": "normal"}
#: ``tracking`` -> the metric of a run's summary it bounds (the worst joint's).
TRACKING = {"rms": "rms_tracking_error", "peak": "max_abs_tracking_error_last_5s"}


def _count(opts, key, lo=1):
    v = opts[key]
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
        raise WorkbenchError(f"robustness option {key} must be a whole number >= {lo}, got {v!r}")
    return int(v)


def robustness_options(design, given=None):
    """The checked options (:data:`OPTIONS`) of ``design``: its file's ``robustness()`` (if any), then
    ``given``; a one-line :class:`WorkbenchError` for an unknown key or a bad value."""
    opts = dict(OPTIONS)
    if design.source:
        from ..io.files import load_module

        mod = load_module(design.source, what="design file")
        if hasattr(mod, "robustness"):
            try:
                extra = mod.robustness()
            except WorkbenchError:
                raise
            except Exception as exc:
                msg = (str(exc).strip().splitlines() or [""])[-1][:200]
                raise WorkbenchError(f"robustness() of {design.source}: {type(exc).__name__}: {msg}") from None
            if not isinstance(extra, dict):
                raise WorkbenchError(f"robustness() must return a dict, got {type(extra).__name__}")
            opts.update(extra)
    opts.update({k: v for k, v in (given or {}).items() if v is not None})
    bad = sorted(set(opts) - set(OPTIONS))
    if bad:
        raise WorkbenchError(f"unknown robustness option(s) {', '.join(bad)} (known: {', '.join(OPTIONS)})")
    tb = opts["tracking_bound"]
    if tb is not None:
        if isinstance(tb, bool) or not isinstance(tb, (int, float, np.integer, np.floating)) or not (math.isfinite(tb) and tb > 0):
            raise WorkbenchError(f"robustness option tracking_bound must be a number > 0 (rad), got {tb!r}")
        opts["tracking_bound"] = float(tb)
    if opts["tracking"] not in TRACKING:
        raise WorkbenchError(f"robustness option tracking must be one of {', '.join(TRACKING)}, got {opts['tracking']!r}")
    for key in ("samples", "budget", "starts", "rate_draws", "rate_samples"):
        opts[key] = _count(opts, key)
    if isinstance(opts["seed"], bool) or not isinstance(opts["seed"], (int, np.integer)):
        raise WorkbenchError(f"robustness option seed must be an integer, got {opts['seed']!r}")
    from ..ident.draws import DISTRIBUTIONS

    if opts["distribution"] not in DISTRIBUTIONS:
        raise WorkbenchError(f"robustness option distribution must be one of {', '.join(DISTRIBUTIONS)}, "
                             f"got {opts['distribution']!r}")
    region = region_of_design(design, opts)
    if region is not None:
        from ..ident.draws import check_region_robot

        check_region_robot(region, design.robot)
    return opts


def region_of_design(design, opts=None):
    """The identified region of the section: ``robustness()["region"]``, else the design's
    ``uncertainty`` if it is one, else None (no section)."""
    r = (opts or {}).get("region")
    if r is not None:
        if not (hasattr(r, "covariance") and hasattr(r, "standard")):
            raise WorkbenchError(f"robustness option region must be an identified region (ident.region(level)), "
                                 f"got {type(r).__name__}")
        return r
    u = design.uncertainty
    return u if hasattr(u, "covariance") and hasattr(u, "standard") else None


def region_claims(pairs):
    """The ``(claim, verdict)`` pairs whose claim's domain has a region."""
    return [(c, v) for c, v in (pairs or []) if getattr(getattr(c, "domain", None), "regions", None)]


def default_claim(design, region):
    r"""The claim :math:`M(q; \beta) \succ 0` over ``region`` and the joints' position limits (module docstring)."""
    from ..claims import Definiteness, Domain

    r = design.robot
    if r.nq != r.nv:
        raise WorkbenchError(f"robot '{r.name}' has continuous joints (nq {r.nq} != nv {r.nv}): "
                             "the default claim over the region needs joint angles")
    lo = np.asarray(r.model.lowerPositionLimit, float)
    hi = np.asarray(r.model.upperPositionLimit, float)
    ok = np.isfinite(lo) & np.isfinite(hi) & (hi > lo) & (hi - lo < 1e6)
    lo, hi = np.where(ok, lo, -np.pi), np.where(ok, hi, np.pi)
    d = Domain("joint limits and the identified region")
    q = d.var("q", r.nq, lo, hi)
    beta = d.region("beta", region)
    return Definiteness("region/M-pd", "M(q; beta) > 0 for every beta of the region and q within the joint limits",
                        region.dynamics().M(q, beta), "pd", d)


def _fmt(v, digits=4):
    v = float(v)
    if math.isnan(v):
        return "-"
    return "inf" if math.isinf(v) else f"{v:.{digits}g}"


def _tracking_block(design, region, opts, metric, sweep_res):
    from ..sim.sweep_runner import metric_value

    tab = sweep_res.table
    vals = np.array([metric_value(row, metric) if row["status"] == "ok" else np.inf
                     for row in tab.to_dict("records")], float)
    n, ok = len(vals), int(np.sum(tab["status"] == "ok"))
    bound = opts["tracking_bound"]
    met = None if bound is None else int(np.sum(vals <= bound))
    info = sweep_res.info["region"]
    label = {"rms": "RMS tracking error", "peak": "peak |qr - q| (last 5 s)"}[opts["tracking"]]
    rows = [["robots drawn (seed, distribution)", f"{n} (seed {opts['seed']}, {opts['distribution']})"],
            ["points rejected / projected", f"{info['rejected']} of {info['tried']} / {info['projected_share']:.0%}"],
            ["runs finished", f"{ok} of {n}"],
            [f"{label}, worst joint: min / median / max (rad)",
             " / ".join(_fmt(x) for x in (np.min(vals), np.median(vals), np.max(vals)))]]
    if bound is None:
        rows.append(["share meeting the tracking bound", "no tracking_bound given (robustness() of the design file)"])
    else:
        rows.append([f"share with {label} <= {bound:g} rad", f"{met} of {n} ({met / n:.0%})"])
    src = f"wb.sweep(design, uncertainty=region, samples={n}, seed={opts['seed']})"
    table = Table("design-robust-tracking", ["quantity", "value"], rows,
                  f"Tracking over {n} robots drawn from the identified region ({label}: the worst joint's; a run "
                  "that did not finish does not meet the bound).", src)
    data = {"metric": metric, "tracking": opts["tracking"], "bound": bound, "draws": n, "finished": ok, "met": met,
            "share": None if met is None else met / n, "values": [None if not math.isfinite(v) else float(v) for v in vals],
            "draw_index": [int(i) for i in tab["draw"]], "region": info}
    return table, data


def _worst_block(design, region, opts, metric, sweep_res, files):
    from ..sim.worst_case import worst_case

    wc = worst_case(design, over=region, metric=metric, bound=opts["tracking_bound"], start=sweep_res,
                    starts=opts["starts"], budget=opts["budget"], seed=opts["seed"])
    files["robust/worst_case.urdf"] = wc.urdf_text()
    rows = [["claim", wc.statement()], ["value, re-simulated (rad)", _fmt(wc.value, 6)],
            ["verdict", wc.verdict + ("" if wc.bound is None else " (a search: evidence, not a proof)")],
            ["Mahalanobis^2 of the robot", f"{wc.mahalanobis2:.4g} of {wc.radius2:.4g}"],
            ["evaluations (skipped: no consistent robot)",
             f"{wc.evidence['evaluations']} ({wc.evidence['skipped_inconsistent']}) of a budget of {wc.evidence['budget']}"],
            ["robot", "robust/worst_case.urdf (this folder); base parameters: "
             + ", ".join(f"{k} = {v:.6g}" for k, v in zip(region.names, wc.beta))]]
    table = Table("design-robust-worst", ["quantity", "value"], rows,
                  "The worst robot of the region found by the search (Nelder-Mead in whitened coordinates from the sweep's "
                  "worst rows), re-simulated with its drive terms (armature, viscous and Coulomb friction). Its URDF carries "
                  "its inertias, damping and friction; its armature is in the standard parameters of the report data.", f"wb.worst_case(design, over=region, metric={metric!r}, "
                  f"bound={opts['tracking_bound']}, budget={opts['budget']}, seed={opts['seed']})")
    return table, wc.to_dict()


def _claims_block(design, region, pairs):
    from ..claims import record

    chosen = region_claims(pairs)
    how = "the design file's claims over a region"
    src = "workbench check" + (f" --source {design.source}" if design.source else "")
    if not chosen:
        c = default_claim(design, region)
        chosen = [(c, c.evaluate())]
        how = "the default claim (the design file has no claim over a region)"
        src = "workbench.report.robust.default_claim(design, region).evaluate()"
    recs = [record(c, v) for c, v in chosen]
    rows = [[r["id"], r["statement"], r["verdict"] + (" (proven)" if r.get("proven") else ""), r.get("method", "")]
            for r in recs]
    table = Table("design-robust-claims", ["id", "statement", "verdict", "method"], rows,
                  f"Claims over the identified region: {how}, decided by the claims engine over the whole ellipsoid "
                  "(workbench.claims.region).", src)
    return table, {"how": how, "claims": recs}


def _rates_block(design, region, opts):
    res = design.rate_limits(over=region, draws=opts["rate_draws"], seed=opts["seed"], samples=opts["rate_samples"],
                             distribution=opts["distribution"])
    rows = []
    for part, label in (("observer", "observer"), ("closed_loop", "closed loop")):
        for m in ("euler", "rk4", "zoh"):
            w = res["worst"][part][m]
            lo, hi = res["range"][part][m]
            rows.append([label, m, _fmt(w["value"], 6), str(w["draw"]), f"{_fmt(lo, 6)} .. {_fmt(hi, 6)}",
                         _fmt(w["nominal"], 6)])
    table = Table("design-robust-rates", ["part", "step", "worst period (s)", "draw", "range over the draws (s)",
                                          "identified robot (s)"], rows,
                  f"Largest stable sample period over {res['draws']} robots drawn from the region (seed {res['seed']}; "
                  f"{res['samples']} reference samples each; inf: every period), the worst draw beside the identified robot.",
                  f"workbench design rate --region ... --draws {res['draws']} --seed {res['seed']} --samples {res['samples']}")
    from ..analysis.rates import json_ready

    return table, json_ready(res)


def robustness_section(design, opts=None, *, pairs=None):
    """The section (module docstring), or None when the design has no identified region.

    Parameters
    ----------
    design : workbench.Design
    opts : dict, optional
        Checked options (:func:`robustness_options`; default: the design's own).
    pairs : list of (Claim, Verdict), optional
        The design file's claims as the claims section decided them (default: none).
    """
    from ..sim.sweep import sweep

    opts = robustness_options(design) if opts is None else opts
    region = region_of_design(design, opts)
    if region is None:
        return None
    metric = TRACKING[opts["tracking"]]
    s = Section("robustness", "Robustness over the identified set",
                f"Does the design work for every robot the data allow? Over the identified region ({region!r}): robots drawn from it (every draw physically consistent), the worst "
                "robot found, claims proven over the whole ellipsoid and the sample-rate limits over the draws.")
    sres = sweep(design, uncertainty=region, samples=opts["samples"], seed=opts["seed"], workers=1, worst=0,
                 distribution=opts["distribution"])
    files = {}
    for key, build in (("tracking", lambda: _tracking_block(design, region, opts, metric, sres)),
                       ("worst-case", lambda: _worst_block(design, region, opts, metric, sres, files)),
                       ("claims", lambda: _claims_block(design, region, pairs)),
                       ("rate-limits", lambda: _rates_block(design, region, opts))):
        table, data = build()
        s.blocks.append(table)
        s.data[f"robustness-{key}"] = data  # data/robustness-<key>.json (the tables: data/design-robust-*.json)
    s.files.update(files)
    return s
