r"""Sweeps and worst cases over an identified region: every run a robot the data allow.

``wb.sweep(design, uncertainty=region, samples=N, seed=s)`` draws ``N`` robots from the region
(:func:`workbench.ident.draws.draw`: physically consistent, drive terms >= 0, inconsistent
points rejected and counted) and runs the design on each: the design's plant gets the parameter
``plant.dpi`` and, for the drive terms the region identifies, ``plant.armature``,
``plant.viscous``, ``plant.coulomb``, ``plant.offset`` (:mod:`workbench.loop.plant`), which the
sweep varies like any other parameter, so serial, local-process and Dask runs give the same
table (with the ``plant.*`` columns of every draw). Each row records its draw: ``draw``
(the index of ``draws/<i>.urdf`` and ``draws/<i>.json`` under ``out=``) and the draw's base
parameters ``beta.<name>``; ``res.info["region"]`` holds the share of rejected and projected
draws (:meth:`workbench.ident.draws.Draws.info`).

``wb.worst_case(design, over=region, metric=..., bound=...)`` maximises the metric over the
region's robots: in whitened coordinates :math:`\beta = \hat\beta + \sqrt{\chi^2_p} L u`,
:math:`\lVert u\rVert \le 1` (points outside the unit ball are scaled onto it), started from the
worst rows of a region sweep (``start=``) or seeded draws, with Nelder-Mead or Powell; every
evaluated point is turned into its consistent robot (a point without one is skipped). The
worst robot is re-simulated directly and returned with its standard parameters and URDF.
"""
from __future__ import annotations

import time

import numpy as np

from ..errors import WorkbenchError

__all__ = ["region_plan", "annotate", "RegionWorstCase", "region_worst_case"]


def _checked(design, region):
    from ..ident.draws import check_region_robot

    if not (hasattr(region, "covariance") and hasattr(region, "standard")):
        raise WorkbenchError(f"uncertainty= must be an identified region (ident.region(level)), got {type(region).__name__}")
    check_region_robot(region, design.robot)
    return design if design.uncertainty is region else design.with_changes(uncertainty=region)


def region_plan(design, region, samples, seed, distribution="normal"):
    """``(design with the region, {"plant.dpi": array (N, 10 nb), "plant.<drive term>": array (N, nv), ...}, draws)``
    of a region sweep."""
    from ..ident.draws import draw, plant_drive, plant_offsets

    if isinstance(samples, dict) or samples is None:
        raise WorkbenchError("a sweep over a region needs samples=N (the number of robots drawn)")
    d = _checked(design, region)
    draws = draw(region, samples, seed, distribution)
    return d, {"plant.dpi": plant_offsets(region, d.robot, draws.standard), **plant_drive(region, draws.standard)}, draws


def _plan_columns(d, region):
    """The plan's columns of a region worst case and ``values(x)``: a robot's values of them."""
    from ..ident.draws import plant_drive, plant_offsets

    nv = d.robot.model.nv
    drive = list(plant_drive(region, region.standard))
    cols = [f"plant.dpi[{i}]" for i in range(10 * nv)] + [f"{k}[{i}]" for k in drive for i in range(nv)]

    def values(x):
        dr = plant_drive(region, x)
        return np.concatenate([plant_offsets(region, d.robot, x)] + [dr[k] for k in drive])

    return cols, values


def annotate(res, draws, out=None):
    """Add ``draw`` and ``beta.<name>`` columns and ``info["region"]`` to a region sweep's result;
    with ``out``, write the table, summary and ``draws/`` there (nothing on an error)."""
    tab = res.table
    reps = len(tab) // len(draws)  # a grid repeats the draws (grid point major)
    idx = np.tile(np.arange(len(draws)), reps)
    tab.insert(0, "draw", idx)
    for j, nm in enumerate(draws.region.names):
        tab[f"beta.{nm}"] = draws.beta[idx, j]
    res.info["region"] = draws.info()
    res.draws = draws
    if out is not None:
        from ..io.output import atomic_output_dir
        from .sweep_result import write_outputs

        with atomic_output_dir(out, command="wb.sweep") as tmp:
            write_outputs(res, tmp, figures=False)
            draws.write(tmp)
    return res


class RegionWorstCase:
    """Result of :func:`region_worst_case`: the worst robot found in the region.

    Attributes
    ----------
    metric : str
    value : float
        The metric re-simulated at the worst robot (:func:`workbench.sim.simulation.simulate_design`).
    bound : float or None
    verdict : str
        ``"fails"`` (value > bound: the robot is the counterexample), ``"holds"`` (none found above
        the bound: evidence, not a proof) or ``"worst"``.
    beta, standard : ndarray
        The worst robot's base and standard parameters (``urdf_text()`` its URDF).
    mahalanobis2, radius2 : float
    evidence : dict
    status : str
    """

    def __init__(self, region, metric, value, bound, verdict, beta, standard, evidence, status):
        self.region, self.metric, self.value, self.bound, self.verdict = region, metric, value, bound, verdict
        self.beta, self.standard, self.evidence, self.status = beta, standard, evidence, status
        self.mahalanobis2, self.radius2 = region.mahalanobis2(beta), region.radius2

    def urdf_text(self):
        from ..ident.consistent import identified_urdf

        return identified_urdf(self.region.robot, self.standard, self.region.columns.terms)

    def statement(self):
        over = f"the {self.region.level:g} region of '{self.region.robot.name}' ({len(self.beta)} base parameters)"
        claim = f"{self.metric} <= {self.bound:g} over {over}" if self.bound is not None else f"max {self.metric} over {over}"
        return f"{claim}: {self.verdict} (worst found {self.value:.6g})"

    def to_dict(self, trajectory=False):
        """The result as JSON-ready data (``trajectory`` is accepted as by
        :meth:`workbench.sim.worst_case.WorstCase.to_dict`: a region's worst case keeps none)."""
        return {"claim": self.statement(), "metric": self.metric, "value": self.value, "bound": self.bound,
                "verdict": self.verdict, "status": self.status, "mahalanobis2": self.mahalanobis2, "radius2": self.radius2,
                "base": dict(zip(self.region.names, map(float, self.beta))),
                "standard": dict(zip(self.region.columns.names, map(float, self.standard))), "evidence": self.evidence}


def region_worst_case(design, region, *, metric="peak_abs_tau", bound=None, start=None, starts=3, budget=60,
                      method="Nelder-Mead", seed=0):
    """Maximise ``metric`` over the robots of ``region`` (module docstring): :class:`RegionWorstCase`."""
    from scipy.optimize import minimize

    from ..ident.draws import draw, robot_map
    from .simulation import simulate_design
    from .signals import flatten_summary
    from .sweep_plan import Plan, sweep_targets
    from .sweep_runner import metric_value, runner_for

    if method not in ("Nelder-Mead", "Powell"):
        raise WorkbenchError(f"worst_case over a region: method must be Nelder-Mead or Powell, got {method!r}")
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 1:
        raise WorkbenchError(f"budget must be a positive integer, got {budget!r}")
    d = _checked(design, region)
    rmap = robot_map(region)
    cols, values = _plan_columns(d, region)
    plan = Plan(d, cols, sweep_targets(d))
    runner = runner_for(d)
    L, r = region.factor(), np.sqrt(region.radius2)
    evals, skipped = [], []

    def robot(u):
        u = np.asarray(u, float)
        nu = np.linalg.norm(u)
        u = u / nu if nu > 1 else u
        beta = region.centre + r * (L @ u)
        x, how = rmap(beta)
        return (None, beta, how) if x is None else (x, rmap.G @ x, how)

    def value(u):
        x, beta, how = robot(u)
        if x is None or not region.contains(beta):
            skipped.append(how)
            return -np.inf
        p, x0 = plan.point(values(x))
        row, status, _ = runner.run(x0, p)
        m = np.inf if status != "ok" else metric_value(row, metric)
        evals.append(m)
        return m

    Linv = np.linalg.pinv(L)
    us = []
    if start is not None and getattr(start, "draws", None) is not None:
        tab = start.ok()
        vals = np.array([metric_value(row, metric) for row in tab[start.metrics].to_dict("records")])
        for i in np.argsort(-vals, kind="stable")[:starts]:
            us.append(Linv @ (start.draws.beta[int(tab.iloc[i]["draw"])] - region.centre) / r)
    if len(us) < starts:
        extra = draw(region, starts - len(us), seed)
        us += [Linv @ (b - region.centre) / r for b in extra.beta]
    t0 = time.perf_counter()
    per = max(2, budget // max(1, len(us)))
    best_u, best_v, runs = None, -np.inf, []
    for u0 in us:
        if len(evals) + len(skipped) >= budget:
            break
        f0 = value(u0)
        res = minimize(lambda u: -value(u), u0, method=method, options={"maxfev": per})
        uv, fv = (res.x, -float(res.fun)) if -float(res.fun) >= f0 else (u0, f0)
        runs.append({"start_value": f0, "value": fv, "nfev": int(res.nfev)})
        if fv > best_v:
            best_u, best_v = uv, fv
        if fv == np.inf:
            break
    if best_u is None or best_v == -np.inf:
        raise WorkbenchError("worst_case over the region: no robot could be evaluated")
    x, beta, _ = robot(best_u)
    status, value_re = "ok", np.inf
    try:
        from .sweep_plan import resimulation_overrides

        p, x0 = plan.point(values(x))
        res = simulate_design(d, overrides=resimulation_overrides(runner.cl, p, x0))
        value_re = metric_value(flatten_summary(res.summary), metric)
    except WorkbenchError as exc:
        status = str(exc)
    verdict = "worst" if bound is None else ("fails" if (status != "ok" or value_re > bound) else "holds")
    ev = {"method": f"scipy.optimize.minimize {method} in whitened coordinates (unit ball) from {len(runs)} start(s)",
          "evaluations": len(evals), "skipped_inconsistent": len(skipped), "budget": budget, "starts": runs, "seed": seed,
          "search_value": best_v, "resimulated_value": value_re, "wall_s": time.perf_counter() - t0,
          "note": "evidence from sampling and optimisation, not a proof; the value is re-simulated at the worst robot"}
    return RegionWorstCase(region, metric, float(value_re), bound, verdict, beta, x, ev, status)
