r"""Sample-rate limits over an identified region: the worst robot the data allow.

``design.rate_limits(over=region, draws=N, seed=s)`` (:func:`region_rate_limits`) draws ``N``
robots from the region (:func:`workbench.ident.draws.draw`: seeded, every draw a physically
consistent robot, inconsistent points rejected and counted), evaluates
:func:`workbench.analysis.rates.rate_limits` of the design on each (the plant of draw ``i`` is
the region's plant with ``plant.dpi`` and the drive terms of that robot, :mod:`workbench.loop.plant`; the controller
and observer keep the design's model), and reports per part (observer, closed loop) and step
method the **worst draw**: the smallest largest-stable period, its draw index, the draw's base
and standard parameters, beside the value of the region's identified robot (``"nominal"``: the
consistent fit the draws start from, the plant of ``wb.Design(..., uncertainty=region)``) and,
when the design's plant is not the region's, of the design as given (``"given"``). With
``rate=`` the noise gain's worst draw is the largest.

This is a sampled worst case (evidence, not a proof): a robot of the region between the draws
may need a shorter period. The draws are those of ``wb.sweep(design, uncertainty=region,
samples=N, seed=s)`` with the same seed and distribution.
"""
from __future__ import annotations

import numpy as np

from ..errors import WorkbenchError
from .rates import check_rate, rate_limits
from .sampled_maps import METHODS

__all__ = ["DEFAULT_DRAWS", "PARTS", "check_draws", "region_rate_limits"]

#: Robots drawn from the region when ``draws=`` is not given.
DEFAULT_DRAWS = 16
#: The limited parts of the loop, as keys of :func:`workbench.analysis.rates.rate_limits`'s result.
PARTS = ("observer", "closed_loop")


def check_draws(draws):
    """The number of robots as an int, or a one-line :class:`WorkbenchError` (not a whole number >= 1)."""
    if draws is None:
        return DEFAULT_DRAWS
    if isinstance(draws, bool) or not isinstance(draws, (int, np.integer)) or draws < 1:
        raise WorkbenchError(f"draws must be a whole number of robots >= 1, got {draws!r}")
    return int(draws)


def _checked_region(design, region):
    from ..ident.draws import check_region_robot

    if not (hasattr(region, "covariance") and hasattr(region, "standard")):
        raise WorkbenchError(f"over= must be an identified region (ident.region(level)), got {type(region).__name__}")
    check_region_robot(region, design.robot)
    return design if design.uncertainty is region else design.with_changes(uncertainty=region)


def region_rate_limits(design, region, rate=None, *, draws=None, seed=0, distribution="normal", samples=None,
                       substeps=1, delay=0, limits=None):
    """The worst rate limits over ``draws`` robots of ``region`` (module docstring).

    Parameters
    ----------
    design : workbench.Design
    region : workbench.ident.estimate.Region
        An identification's region of the design's robot (another robot: a one-line error).
    rate : float, optional
        Sample rate (Hz): adds the worst ``"noise_gain"`` and ``"warnings"``.
    draws : int, optional
        Robots drawn from the region (default :data:`DEFAULT_DRAWS`; ``< 1``: a one-line error).
    seed : int
        Seed of the draws.
    distribution : {"normal", "uniform"}
        How the region's points are drawn (:mod:`workbench.ident.draws`).
    samples, substeps, delay, limits
        As :func:`workbench.analysis.rates.rate_limits` (``samples``: reference samples over the
        horizon, per draw).

    Returns
    -------
    dict
        ``"observer"``, ``"closed_loop"``: ``{method: s}``, the worst (smallest) period over the
        draws; ``"worst"``: ``{part: {method: {"draw": i, "value": s, "nominal": s}}}``;
        ``"nominal"``: the region's identified robot (``observer``, ``closed_loop``,
        ``noise_gain``); ``"given"``: the same of the design as given, None when its
        ``uncertainty`` is the region;
        ``"range"``: ``{part: {method: [min, max]}}`` over the draws; ``"per_draw"``:
        ``{part: {method: [s per draw]}}``; ``"robots"``: ``{i: {"base", "standard", "how",
        "mahalanobis2"}}`` of every worst draw; ``"region"``: the draws' bookkeeping
        (:meth:`workbench.ident.draws.Draws.info`); ``"draws"``, ``"seed"``, ``"distribution"``,
        ``"samples"``, ``"substeps"``, ``"delay"``, ``"notes"`` (+ ``"rate"``, ``"noise_gain"``
        with its ``"worst"["noise_gain"]``, ``"warnings"``). Periods in seconds, ``inf``: every
        period stable.
    """
    from ..ident.draws import DISTRIBUTIONS, draw, plant_drive, plant_offsets

    n = check_draws(draws)
    if distribution not in DISTRIBUTIONS:
        raise WorkbenchError(f"distribution must be one of {', '.join(DISTRIBUTIONS)}, got {distribution!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise WorkbenchError(f"seed must be an integer, got {seed!r}")
    r = check_rate(rate)
    d = _checked_region(design, region)
    kw = dict(samples=samples, substeps=substeps, delay=delay, limits=limits)
    nominal = rate_limits(d, r, **kw)  # bad samples / substeps / delay / limits are refused here, before the draws
    given = None if d is design else rate_limits(design, r, **kw)
    dr = draw(region, n, int(seed), distribution)
    offsets = plant_offsets(region, d.robot, dr.standard)
    drive = {k.split(".", 1)[1]: v for k, v in plant_drive(region, dr.standard).items()}  # the draws' drive terms
    per = [rate_limits(d, r, overrides={"plant": {"dpi": offsets[i], **{k: v[i] for k, v in drive.items()}}}, **kw)
           for i in range(n)]
    out = {part: {} for part in PARTS}
    worst = {part: {} for part in PARTS}
    per_draw = {part: {} for part in PARTS}
    rng = {part: {} for part in PARTS}
    at = {part: {} for part in PARTS}
    for part in PARTS:
        for m in METHODS:
            vals = np.array([res[part][m] for res in per], float)
            i = int(np.argmin(vals))  # the first of equal minima
            out[part][m] = float(vals[i])
            worst[part][m] = {"draw": i, "value": float(vals[i]), "nominal": nominal[part][m]}
            per_draw[part][m] = vals.tolist()
            rng[part][m] = [float(vals.min()), float(vals.max())]
            at[part][m] = per[i]["at"][part][m]
    idx = sorted({w["draw"] for part in PARTS for w in worst[part].values()})
    keys = PARTS + ("noise_gain",)
    res = {**out, "worst": worst, "nominal": {k: nominal[k] for k in keys if k in nominal},
           "given": None if given is None else {k: given[k] for k in keys if k in given},
           "range": rng, "per_draw": per_draw, "at": at, "region": dr.info(), "draws": n, "seed": int(seed),
           "distribution": distribution, "samples": nominal["samples"], "substeps": nominal["substeps"],
           "delay": nominal["delay"], "notes": _notes(nominal, per)}
    if r is not None and nominal.get("noise_gain") is not None:
        res["noise_gain"], worst["noise_gain"] = {}, {}
        for m in METHODS:
            vals = np.array([p["noise_gain"][m] for p in per], float)
            i = int(np.argmax(vals))
            res["noise_gain"][m] = float(vals[i])
            worst["noise_gain"][m] = {"draw": i, "value": float(vals[i]), "nominal": nominal["noise_gain"][m]}
            idx = sorted(set(idx) | {i})
    elif r is not None:
        res["noise_gain"] = None
    if r is not None:
        res["rate"] = r
        res["warnings"] = _warnings(r, res)
    res["robots"] = {i: {"how": dr.how[i], "mahalanobis2": float(region.mahalanobis2(dr.beta[i])),
                         "base": dict(zip(region.names, map(float, dr.beta[i]))),
                         "standard": dict(zip(region.columns.names, map(float, dr.standard[i])))} for i in idx}
    return res


def _notes(nominal, per):
    """The nominal run's notes, then each different note of the draws once (with how many draws gave it)."""
    notes = list(nominal.get("notes", []))
    counts = {}
    for p in per:
        for note in p.get("notes", []):
            counts[note] = counts.get(note, 0) + 1
    notes += [f"{c} of {len(per)} draws: {note}" for note, c in counts.items() if note not in notes]
    return notes


def _warnings(r, res):
    dt = 1.0 / r
    out = []
    for part, label in (("observer", "observer"), ("closed_loop", "closed loop")):
        for m in METHODS:
            w = res["worst"][part][m]
            if dt > w["value"]:
                out.append(f"at {r:g} Hz (dt = {dt:.6g} s) the {m} {label} of draw {w['draw']} (the worst robot) is unstable: "
                           + (f"its largest stable period is {w['value']:.6g} s ({1 / w['value']:.6g} Hz)"
                              if w["value"] > 0 else "unstable at every period"))
    return out

