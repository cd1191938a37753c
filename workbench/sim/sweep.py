r"""Sweeps and Monte Carlo over a design's parameters and initial state (``workbench sweep``).

:func:`sweep` runs one design many times, varying only the parameter vector ``p`` and the
initial state ``x0`` of its closed loop

.. math::

    \dot x = f(t, x, p^{(k)}),\qquad x(0) = x_0^{(k)},\qquad k = 1, \dots, N

The closed loop is built and compiled once (:func:`workbench.sim.simulation.rhs_backend`, cached
on the closed loop), and the CVODES integrator objects are built once per segment layout
(``ca.integrator`` with ``p`` as input) and reused by every run, so a run costs about its
integration. Runs execute serially, in local worker processes (``fork``: they inherit the
compiled design), or on a Dask cluster (``client=``; each worker rebuilds the design once from
its scenario or design file and loads the compiled library from the shared, content-addressed
compile cache :func:`workbench.codegen.cache_root`).

Varied quantities are named

* ``"block.name"`` or ``"block.name[i]"`` -- any entry of the parameter vector
  (:attr:`workbench.loop.closed_loop.ClosedLoop.param_layout`, e.g. ``plant.theta[0]``,
  ``controller.gamma_eta``, ``disturbance.amplitude[2]``);
* ``"initial.q[i]"``, ``"initial.qd[i]"``, ``"initial.<state>[i]"`` (a component state, e.g.
  ``initial.ahat``) and ``"initial.<obs>_offset[i]"`` (an observer state's offset from the plant);
* ``"sampling.rate"``, ``"sampling.delay"``, ``"sensor.noise_std"``, ``"sensor.encoder_counts"``, ...
  (:data:`workbench.sim.sampled.SETTING_TARGETS`) -- the settings of a sampled-data run
  (:mod:`workbench.sim.sampled`): with one of them varied (or a design with ``[sampling]``,
  ``[sensor]`` or ``[actuator]``) every run is a sampled-data run, whose ``status`` is
  ``"ok"`` or ``"diverged at t = ..."``;
* ``"nominal.masses[i]"`` -- the nominal body masses. This changes the *model* (controller and
  observer use the nominal robot; the true plant is ``(1 + plant.theta)`` times the nominal), so
  the runs are grouped by distinct nominal masses and the design is rebuilt and compiled once per
  group (at most :data:`MAX_NOMINAL_GROUPS` groups: use ``grid=`` or few sample values).

Over an identified region (``uncertainty=ident.region(0.95), samples=N``) every run is a robot
drawn from the region (:mod:`workbench.sim.sweep_region`).

Values come from explicit ``samples`` (arrays ``(runs, size)``), a ``grid`` (the product of value
lists) or ``n`` random draws of distributions (:func:`uniform`, :func:`normal`, or the strings
``"uniform(lo, hi)"`` / ``"normal(mu, sd)"``) seeded by ``seed``. Grid and samples combine as an
outer product (grid point major).
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from ..errors import WorkbenchError
from ..loop.checks import check_nominal_mass_matrix
from .sampled import runner_for as sampled_runner_for
from .signals import SKIP_SUMMARY_KEYS
from .sweep_plan import (SETTING_KEYS, Distribution, Plan, as_design, normal, parse_distribution, parse_name, run_table,
                         uniform)
from .sweep_result import INTERRUPTED, SweepResult, result_table, write_outputs
from .sweep_runner import Runner, metric_value, runner_for
from .sweep_workers import StopOnSigint, connect, nominal_robot, run_dask, run_local, run_serial

__all__ = [
    "Distribution", "uniform", "normal", "parse_distribution", "parse_name", "Runner", "runner_for", "SweepResult",
    "sweep", "sweep_command", "metric_value", "MAX_NOMINAL_GROUPS", "SKIP_SUMMARY_KEYS",
]

#: Largest number of distinct nominal-mass vectors in one sweep (one compile each).
MAX_NOMINAL_GROUPS = 16


# ---------------------------------------------------------------------------
def sweep(scenario_or_design, *, samples=None, grid=None, n=None, seed=0, client=None, workers=None, progress=None,
          worst=3, worst_metric="peak_abs_tau", backend="auto", plant=None, mujoco=None, uncertainty=None,
          distribution="normal", out=None):
    """Run a design over many parameter values and initial states (module docstring).

    Parameters
    ----------
    scenario_or_design : str, pathlib.Path or workbench.Design
        A scenario name or TOML file, a design file, or a :class:`workbench.Design`.
    samples : dict, optional
        ``{"block.name[i]": array (runs, size) | Distribution | "uniform(lo, hi)"}``.
    grid : dict, optional
        ``{"block.name[i]": [values]}``, expanded as a product.
    n : int, optional
        Number of random draws (needed with distributions).
    seed : int
        Seed of the draws (``numpy.random.default_rng(seed)``).
    client : dask.distributed.Client, optional
        Run on this Dask cluster (workers rebuild the design from its source file once each).
    workers : int, optional
        Local worker processes (default: the CPU count, 1 for fewer than 8 runs).
    progress : bool, optional
        Progress bar on stderr (default: when stderr is a terminal).
    worst : int
        Number of worst runs whose trajectories are kept (re-simulated in this process).
    worst_metric : str
        ``"key[i]"`` or ``"key"`` (largest ``|key[i]|``) ranking the worst runs.
    plant, mujoco : optional
        ``plant="mujoco"`` (and its options): every run on MuJoCo's physics
        (:mod:`workbench.sim.mujoco_plant`, a sampled-data run), over the design's ``plant`` and ``mujoco``.
    uncertainty : workbench.ident.estimate.Region, optional
        Draw the true plant from this identified region: ``samples`` is then the number of
        robots (:mod:`workbench.sim.sweep_region`); ``grid=`` may vary other quantities.
    distribution : {"normal", "uniform"}
        How a region's points are drawn (:mod:`workbench.ident.draws`).
    out : str or pathlib.Path, optional
        With ``uncertainty``: write ``table.csv``, ``summary.json`` and ``draws/<i>.urdf``,
        ``draws/<i>.json`` (every draw's base parameters and drive terms) there.

    Returns
    -------
    SweepResult
    """
    import pandas as pd

    wall0 = time.perf_counter()
    design = as_design(scenario_or_design)
    if plant is not None or mujoco is not None:
        design = design.with_changes(plant=plant or design.plant, mujoco={**(design.mujoco or {}), **(mujoco or {})})
    draws = None
    if uncertainty is not None:
        from .sweep_region import region_plan

        if out is not None:
            from ..io.output import check_output_dir

            check_output_dir(out)  # refuse a user's folder before the work, not after
        design, samples, draws = region_plan(design, uncertainty, samples, seed, distribution)
    elif out is not None:
        raise WorkbenchError("out= is for a sweep over a region (uncertainty=); use workbench sweep --out otherwise")
    columns, V, random_cols, targets = run_table(design, samples, grid, n, seed)
    runs = len(V)
    # groups of distinct nominal masses (one design each)
    nom_cols = [j for j, c in enumerate(columns) if c.startswith("nominal.masses[")]
    groups = {}
    if nom_cols:
        m0 = np.array([design.robot.model.inertias[b + 1].mass for b in range(design.robot.model.njoints - 1)])
        for k in range(runs):
            m = m0.copy()
            for j in nom_cols:
                m[parse_name(columns[j])[2]] = V[k, j]
            groups.setdefault(tuple(m), []).append(k)
        if len(groups) > MAX_NOMINAL_GROUPS:
            raise WorkbenchError(
                f"nominal.masses takes {len(groups)} distinct values (> {MAX_NOMINAL_GROUPS}); each needs a rebuild: "
                "use grid= or a few sample values"
            )
        if any(v <= 0 for key in groups for v in key):
            raise WorkbenchError("nominal.masses must be > 0")
    else:
        groups[None] = list(range(runs))
    status = [INTERRUPTED] * runs
    rows = [dict() for _ in range(runs)]
    work = []  # (gid, design, runner, idx, P, X0)
    # sampled-data runs (workbench.sim.sampled) when a setting is varied or the design has sampled-data tables
    sampled = any(c.split("[", 1)[0] in SETTING_KEYS for c in columns) or any(
        getattr(design, k, None) is not None for k in ("sampling", "sensor", "actuator")) or design.plant == "mujoco"
    for gid, (nom, idx) in enumerate(groups.items()):
        d = design if nom is None else design.with_changes(robot=nominal_robot(design.robot, nom))
        plan = Plan(d, columns, targets, sampled=sampled)
        check_nominal_mass_matrix(d, plan.cl, d.grid(), plan.p_base)
        if sampled:
            runner = sampled_runner_for(d, backend)
        else:
            runner = runner_for(d, backend)
        good, P, X0 = [], [], []
        for k in idx:
            try:
                p, x0 = plan.point(V[k])
            except WorkbenchError as exc:
                bad = [columns[j] for j in range(len(columns)) if columns[j] in random_cols]
                if not bad:
                    raise WorkbenchError(f"run {k} ({_point_str(columns, V[k])}): {exc}") from None
                status[k] = f"invalid: {exc}"
                continue
            good.append(k)
            P.append(p)
            X0.append(x0)
        work.append((gid, nom, d, runner, good, np.array(P).reshape(len(good), -1), np.array(X0).reshape(len(good), -1)))
    total = sum(len(w[4]) for w in work)
    if workers is None:
        workers = 1 if total < 8 else (os.cpu_count() or 1)
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise WorkbenchError(f"workers must be a positive integer, got {workers!r}")
    if workers > 1 and client is None:
        import multiprocessing as mp

        if "fork" not in mp.get_all_start_methods():  # workers inherit the compiled design by fork
            import warnings

            warnings.warn("local worker processes need the 'fork' start method; running serially (use client= for Dask)",
                          stacklevel=2)
            workers = 1
    show = sys.stderr.isatty() if progress is None else bool(progress)
    from tqdm import tqdm

    bar = tqdm(total=total, desc=f"sweep {design.name}", unit="run", disable=not show, file=sys.stderr)
    interrupted = False
    mode = "serial"
    planned = list(work)  # every run's (runner, point), before the local workers' warm-up takes the first

    stop = StopOnSigint()

    def take(results):
        for k, row, st in results:
            rows[k], status[k] = row, st
            bar.update(1)
        stop.check()

    try:
        stop.__enter__()
        if client is not None:
            mode = "dask"
            run_dask(client, work, backend, take)
        elif workers == 1:
            run_serial(work, take)
        else:
            mode = f"local processes ({workers})"
            run_local(work, workers, take)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        stop.__exit__()
        bar.close()
    table, metrics = result_table(columns, V, rows, status, pd)
    res = SweepResult(table, list(columns), metrics, worst_metric=worst_metric, design=design, interrupted=interrupted)
    if metrics and worst and not interrupted:
        metric_value({m: 0.0 for m in metrics}, worst_metric)  # unknown metric: one clear error
        by_run = {k: (w, j) for w in planned for j, k in enumerate(w[4])}
        for k in res.worst(worst):
            w, j = by_run[k]
            row, st, traj = w[3].run(w[6][j], w[5][j], trajectory=True)
            if traj is not None:
                res.trajectories[k] = traj
    res.info = {
        "design": design.name, "runs": runs, "finished": int(sum(s != INTERRUPTED for s in status)),
        "failed": int(sum(s not in ("ok", INTERRUPTED) for s in status)), "mode": mode,
        "workers": workers if client is None else len(client.scheduler_info().get("workers", {})),
        "backend": work[0][3].backend if work else None, "seed": seed, "nominal_groups": len(groups),
        "distributions": {k: str(parse_distribution(v)) for k, v in (samples or {}).items() if isinstance(v, (str, Distribution))},
        "grid": {k: [np.asarray(x).tolist() for x in v] for k, v in (grid or {}).items()},
        "wall_s": time.perf_counter() - wall0, "interrupted": interrupted,
    }
    if draws is not None:
        from .sweep_region import annotate

        annotate(res, draws, out)
    return res


def _point_str(columns, v):
    return ", ".join(f"{c}={x:.6g}" for c, x in zip(columns, v))


# ---------------------------------------------------------------------------
# the command line
# ---------------------------------------------------------------------------
def _kv(text, what):
    if "=" not in text:
        raise WorkbenchError(f"{what} {text!r} must be NAME=VALUE")
    k, v = text.split("=", 1)
    return k.strip(), v.strip()


def _sweep_cli(scenario, sample, grid_opt, n, seed, workers, scheduler, metric, out, search, bound, budget, method="Nelder-Mead",
               region=None):
    samples, grid = {}, {}
    for s in sample:
        k, v = _kv(s, "--sample")
        samples[k] = parse_distribution(v)
    for g in grid_opt:
        k, v = _kv(g, "--grid")
        try:
            grid[k] = [float(x) for x in v.split(",") if x.strip()]
        except ValueError:
            raise WorkbenchError(f"--grid {g!r}: values must be comma-separated numbers") from None
    if region is not None:
        if samples:
            raise WorkbenchError("--region draws the plant from the region: give --grid for other quantities, not --sample")
        if n is None:
            raise WorkbenchError("--region needs --n N (the number of robots drawn from the region)")
        if search and method == "ipopt":
            raise WorkbenchError("--worst-case over a region: --method must be Nelder-Mead or Powell")
    client = connect(scheduler) if scheduler else None
    try:
        if region is not None:
            res = sweep(scenario, samples=n, grid=grid or None, seed=seed, client=client, workers=workers,
                        worst_metric=metric, uncertainty=region)
        else:
            res = sweep(scenario, samples=samples, grid=grid, n=n, seed=seed, client=client, workers=workers,
                        worst_metric=metric)
        wc = None
        if search and not res.interrupted:
            from .worst_case import worst_case

            if region is not None:
                wc = worst_case(res.design, over=region, metric=metric, bound=bound, start=res, budget=budget, seed=seed,
                                method=method)
            else:
                box = {}
                for k, d in samples.items():
                    box[k] = d.bounds()
                for k, v in grid.items():
                    box[k] = (min(v), max(v))
                wc = worst_case(res.design, box, metric=metric, bound=bound, start=res, budget=budget, seed=seed,
                                method=method)
    finally:
        if client is not None:
            client.close()
    return res, wc


def _build_command():
    import click

    from ..io.output import atomic_output_dir

    @click.command("sweep")
    @click.option("--scenario", required=True, help="Scenario name or TOML file (or a design file .py).")
    @click.option("--sample", multiple=True, metavar="NAME=DIST", help="e.g. plant.theta=uniform(-0.2,0.4) (repeatable).")
    @click.option("--grid", "grid_opt", multiple=True, metavar="NAME=V1,V2,..", help="Grid values (repeatable; product).")
    @click.option("--n", type=int, default=None, help="Number of random draws.")
    @click.option("--seed", type=int, default=0, show_default=True)
    @click.option("--workers", type=int, default=None, help="Local worker processes (default: CPU count).")
    @click.option("--scheduler", default=None, metavar="ADDRESS", help="Run on an existing Dask cluster.")
    @click.option("--metric", default="peak_abs_tau", show_default=True, help="Metric ranking the worst runs.")
    @click.option("--region", "region_path", default=None, type=click.Path(path_type=Path), metavar="PATH",
                  help="Draw the true plant from an identified region: a workbench identify output folder or its "
                       "identification.json (--n robots; draws/ under --out).")
    @click.option("--level", type=float, default=0.95, show_default=True, help="Probability content of the --region.")
    @click.option("--worst-case", "search", is_flag=True,
                  help="Then maximise the metric over the box, or the --region's robots (worst_case.json).")
    @click.option("--bound", type=float, default=None, help="Claimed bound: metric <= BOUND over the box.")
    @click.option("--budget", type=int, default=60, show_default=True, help="Simulations of the worst-case search.")
    @click.option("--method", type=click.Choice(["Nelder-Mead", "Powell", "ipopt"]), default="Nelder-Mead", show_default=True,
                  help="Worst-case optimiser: derivative-free, or IPOPT on CVODES forward sensitivities.")
    @click.option("--out", required=True, type=click.Path(path_type=Path), help="Output folder.")
    @click.option("--no-figures", "no_figures", is_flag=True,
                  help="Write the data only (table.csv, table.parquet, summary.json, worst/): no PNG figures.")
    def sweep_command(scenario, sample, grid_opt, n, seed, workers, scheduler, metric, region_path, level, search, bound,
                      budget, method, out, no_figures):
        """Sweep / Monte Carlo of a scenario: table, figures, summary (and a worst-case search).

        With --region, every run is a robot drawn from an identified region (wb.load_region): --n robots, seeded by
        --seed; each is written as draws/<i>.urdf and draws/<i>.json under --out."""
        from ..io.output import check_output_dir

        check_output_dir(out)  # refuse before the work, not after
        region = None
        if region_path is not None:
            from ..ident.region_file import load_region

            region = load_region(region_path, level)
        res, wc = _sweep_cli(scenario, sample, grid_opt, n, seed, workers, scheduler, metric, out, search, bound, budget,
                             method, region)
        with atomic_output_dir(out, command="workbench sweep") as tmp:
            write_outputs(res, tmp, worst_case=wc, figures=not no_figures)
            if region is not None:
                res.draws.write(tmp)
            if wc is not None:
                import json

                (tmp / "worst_case.json").write_text(json.dumps(wc.to_dict(), indent=2, default=float) + "\n")
        i = res.info
        click.echo(f"sweep {i['design']}: {i['finished']}/{i['runs']} runs ({i['failed']} failed), {i['mode']}, "
                   f"{i['wall_s']:.1f} s -> {out}")
        if wc is not None:
            click.echo(wc.statement())
        if res.interrupted:
            click.echo("workbench: interrupted; the finished rows were written", err=True)
            sys.exit(130)

    return sweep_command


sweep_command = _build_command()



# ``workbench.sim.sweep`` is both this module and the function ``wb.sweep``: importing the module
# replaces the package attribute, so the module itself is callable as :func:`sweep`.
class _CallableModule(type(sys)):
    def __call__(self, scenario_or_design, **kwargs):
        return sweep(scenario_or_design, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
