"""Stiff simulation of a closed loop with CVODES, and ``workbench simulate``.

:func:`simulate_design` (``wb.simulate``) and :func:`run_scenario` (a scenario file,
:mod:`workbench.loop.scenarios`) build the closed loop (:func:`workbench.loop.closed_loop.build_closed_loop`)
and integrate it with ``casadi.integrator(..., "cvodes", ...)`` (BDF, Newton with the exact
Jacobian of the right-hand side). The whole horizon is integrated inside the solver, one call
per segment with the dense output grid; the components' breaks (e.g. a disturbance's onset
``t_on``) cut the horizon into segments, so a discontinuity is a grid point and never inside
a step.

When :func:`workbench.codegen.compiled` is available the right-hand side is the generated
C code (compiled with ``gcc``, its generated Jacobian included): ``summary["backend"] ==
"c"``; otherwise the CasADi SX virtual machine is used (``"vm"``).

Signals of a result (arrays ``(len(t), k)``): ``q, qd`` (plant), ``qhat, qdhat``
(observer), ``qr, qrd`` (reference), ``tau`` (applied), ``tau_c`` (commanded, differs
only with saturation), ``fext`` (3-D, world axes), the components' states and recorded
signals, and the errors ``e = qr - q`` (tracking), ``ehat = qr - qhat`` (tracking seen
through the observer), ``eq = q - qhat`` and ``eqd = qd - qdhat`` (estimation errors).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import click
import numpy as np

from ..loop import scenarios as scn
from ..codegen.targets import TARGET_NAMES
from ..errors import WorkbenchError
from ..loop.checks import check_nominal_mass_matrix
from ..io.output import atomic_output_dir, check_output_dir
from .integrate import integrate, rhs_backend
from .results import SimulationResult, write_result
from .signals import compiled_outputs, closed_loop_signals, run_parameters, run_summary

__all__ = ["SimulationResult", "run_scenario", "simulate", "simulate_design", "simulate_scenario", "integrate", "simulate_command", "rhs_backend"]
__all__ += ["DESIGN_OVERRIDES", "BLOCK_OVERRIDES", "resolve_scenario"]


# ---------------------------------------------------------------------------
def resolve_scenario(sc, overrides):
    """A loaded scenario with ``overrides`` applied, validated: top-level keys replace, tables merge (a component
    table selecting another kind/function replaces the scenario's; a relative
    ``function = "file.py:name"`` in an override is relative to the working directory)."""
    over = {k: v for k, v in overrides.items() if v is not None}
    over = scn.absolute_functions({k: (dict(v) if isinstance(v, dict) else v) for k, v in over.items()}, Path.cwd())
    smp = over.get("sampling")
    if isinstance(smp, dict) and isinstance(sc.get("sampling"), dict) and ({"rate", "dt"} & set(smp)):
        # a rate given over a file's dt (or back) replaces it
        sc = dict(sc, sampling={k: v for k, v in sc["sampling"].items() if k not in ({"rate", "dt"} - set(smp))})
    return scn.validate(scn.merge(sc, over)) if over else scn.validate(sc)


DESIGN_OVERRIDES = {"horizon", "grid_step", "q0", "qd0", "initial", "solver"}
BLOCK_OVERRIDES = {"controller", "observer", "reference", "disturbance", "plant", "saturation"}


def simulate_design(design, *, progress=None, backend="auto", overrides=None):
    """Simulate a :class:`workbench.Design`; return a :class:`SimulationResult` (no files).

    ``overrides``: ``horizon``, ``grid_step``, ``q0``, ``qd0``, ``initial``, ``solver`` and
    parameter blocks ``{block: {name: value}}`` (controller, observer, reference,
    disturbance, plant, saturation). The closed loop and its compiled C are built once per
    design and reused.
    """
    from ..loop.designs import Design

    if not isinstance(design, Design):
        raise WorkbenchError(f"simulate() needs a workbench.Design, got {type(design).__name__}")
    ov = dict(overrides or {})
    from .sampled_settings import TABLES as SAMPLED_TABLES, resolve_settings

    sampled = {k: ov.pop(k) for k in SAMPLED_TABLES if k in ov}
    from .mujoco_settings import plant_kind

    if isinstance(ov.get("plant"), dict) and "robot" in ov["plant"]:  # plant={"robot": R} as [plant] robot = R
        ov["plant"] = dict(ov["plant"])
        ov.setdefault("plant_robot", ov["plant"].pop("robot"))
        if not ov["plant"]:
            ov.pop("plant")
    if ov.get("plant_robot") is not None:  # another true plant: a copy of the design (its own closed loop)
        design = design.with_changes(plant_robot=ov.pop("plant_robot"))
    ov.pop("plant_robot", None)
    plant = plant_kind(design, ov)  # (kind, mujoco options): pops plant="mujoco" and mujoco={...}
    bad = set(ov) - DESIGN_OVERRIDES - BLOCK_OVERRIDES
    if bad:
        raise WorkbenchError(f"design {design.name}: unknown override(s) {', '.join(sorted(bad))}; known: "
                             + ", ".join(sorted(DESIGN_OVERRIDES | BLOCK_OVERRIDES)))
    cl = design.closed_loop()
    blocks = {k: v for k, v in ov.items() if k in BLOCK_OVERRIDES}
    for k, v in blocks.items():
        if not isinstance(v, dict):
            raise WorkbenchError(f"design {design.name}: override {k}= must be a dict of parameter values, got {v!r}")
    p = design.parameter_values(blocks)
    if ov.get("horizon") is not None or ov.get("grid_step") is not None:
        design = design.with_changes(keep_closed_loop=True, horizon=ov.get("horizon", design.horizon),
                                     grid_step=ov.get("grid_step", design.grid_step))
    x0 = design.initial_state(ov.get("q0"), ov.get("qd0"), ov.get("initial"), p=p)
    solver = design.solver_options()
    if ov.get("solver"):
        bad = set(ov["solver"]) - set(solver)
        if bad:
            raise WorkbenchError(f"design {design.name}: unknown solver key(s) {', '.join(sorted(bad))}")
        solver.update(ov["solver"])
    T = design.horizon
    grid = design.grid()
    breaks = [b for b in cl.breaks(p) if 0 < b < T]
    if breaks:
        grid = np.union1d(grid, breaks)
    check_nominal_mass_matrix(design, cl, grid, p)
    settings = resolve_settings(design, **sampled)  # None: a continuous run
    if settings is None and plant[0] == "mujoco":
        settings = resolve_settings(design, sampling={})
    if settings is not None:
        return _simulate_sampled(design, cl, p, x0, grid, breaks, solver, settings, progress, backend, plant)
    wall0 = time.perf_counter()
    if backend == "vm":
        rhs, kind = cl.rhs, "vm"
    else:
        rhs, kind = cl.cached("compiled", lambda: rhs_backend(cl.rhs, cl.jac))
    wall_build = time.perf_counter() - wall0
    wall1 = time.perf_counter()
    X, stats = integrate(rhs, x0, p, grid, breaks=breaks, solver=solver, progress=progress, split_state=cl.split_state)
    wall = time.perf_counter() - wall1
    sig = closed_loop_signals(cl, grid, X, p, outputs=compiled_outputs(cl) if kind == "c" else None)
    parameters, truth = run_parameters(design, cl, p, x0, grid, breaks, solver)
    summary = run_summary(grid, sig, cl, truth, stats, kind, wall, wall_build)
    return SimulationResult(design.name, grid, sig, parameters, summary, closed_loop=cl)


def _simulate_sampled(design, cl, p, x0, grid, breaks, solver, settings, progress, backend, plant=("model", {})):
    """A sampled-data run (:mod:`workbench.sim.sampled`; on MuJoCo, :mod:`workbench.sim.mujoco_plant`) as a
    :class:`SimulationResult` with ``samples``."""
    from .sampled import run_sampled, sampled_summary
    from .sampled_settings import settings_record

    if plant[0] == "mujoco":
        from .mujoco_plant import run_mujoco

        sig, samples, info = run_mujoco(design, cl, p, x0, grid, settings, plant[1], progress=progress, backend=backend)
    else:
        sig, samples, info = run_sampled(design, cl, p, x0, grid, breaks, solver, settings, progress=progress, backend=backend)
    parameters, truth = run_parameters(design, cl, p, x0, grid, breaks, solver)
    rec = settings_record(settings)
    parameters["sampling"] = {k: rec[k] for k in ("rate", "dt", "method", "substeps", "delay", "plant_solver", "plant_substeps")}
    parameters["sensor"] = {k: rec[k] for k in ("encoder_counts", "linear_resolution", "noise_std", "velocity_noise_std", "seed")}
    parameters["actuator"] = {k: rec[k] for k in ("u_max", "rate_limit")}
    parameters["solver"]["method"] = {
        "adams": "cvodes Adams, functional iteration, between events (torque held)",
        "bdf": "cvodes BDF, Newton (direct), exact Jacobian, between events (torque held)",
        "rk4": f"{settings['plant_substeps']} fixed RK4 steps per interval between events (torque held; no error control)",
        "dopri5": "Dormand-Prince 5(4), error control, between events (torque held), the whole loop in one compiled call",
    }[settings["plant_solver"]]
    if "plant" in info:
        parameters["plant"] = info["plant"]
        parameters["solver"]["method"] = f"MuJoCo {info['plant']['integrator']}, {info['plant']['timestep']:g} s steps (torque held)"
    with np.errstate(invalid="ignore"):
        summary = run_summary(grid, sig, cl, truth, info["stats"], info["backend"], info["wall"], info["wall_build"])
    summary = sampled_summary(summary, samples, info, settings)
    res = SimulationResult(design.name, grid, sig, parameters, summary, closed_loop=cl)
    res.samples = samples
    return res



# ---------------------------------------------------------------------------
def simulate_scenario(sc, *, progress=None, backend="auto"):
    """Simulate a resolved scenario dict (its :class:`workbench.Design`)."""
    from ..loop.designs import design_from_scenario

    return simulate_design(design_from_scenario(sc), progress=progress, backend=backend)


def simulate(design, out=None, *, progress=None, backend="auto", figures=True, animate=False, **overrides):
    """Simulate a :class:`workbench.Design` (CVODES on the generated C right-hand side).

    Parameters
    ----------
    design : workbench.Design
    out : path, optional
        Folder for ``trajectory.csv``, ``summary.json`` and the figures (atomic; a new, empty or
        workbench-written folder, see :mod:`workbench.io.output`).
    figures : bool
        ``False``: write the data files only (no PNG; matplotlib is not imported).
    animate : bool
        Also write ``animation.html`` into ``out`` (:meth:`SimulationResult.animate`).
    **overrides
        ``horizon``, ``grid_step``, ``q0``, ``qd0``, ``initial`` (component states),
        ``solver`` and parameter blocks, e.g. ``controller={"Kp": 50.0}``; ``sampling``,
        ``sensor``, ``actuator`` (tables over the design's own, key by key): a sampled-data
        run, the discrete controller at a fixed rate on the continuous plant
        (:mod:`workbench.sim.sampled`; ``.samples`` and ``summary["status"]``); ``limits``
        (over the design's ``limits``; one with a ``target`` replaces them): the safety layer
        inside that controller (:mod:`workbench.codegen.limits`; ``.samples["status"]``,
        ``summary["limits"]``, a :class:`~workbench.codegen.limits.LimitsWarning` when it acted);
        ``plant_robot`` (a :class:`workbench.Robot`, name or URDF path): the true plant is that
        robot (same kinematic tree, its own inertias and drive terms) while the controller keeps
        the design's model, on either plant (``plant="mujoco"``).

    Returns
    -------
    SimulationResult
        ``.t``, ``.x`` (signals ``q, qd, qr, qrd, tau, tau_c, fext``, ``qhat, qdhat`` with an
        observer, the components' states and recorded signals, errors ``e`` (and ``eq, eqd,
        ehat``)), ``.parameters``, ``.summary``.
    """
    if out is not None:
        check_output_dir(out)  # refuse before the work, not after
    res = simulate_design(design, progress=progress, backend=backend, overrides=overrides)
    if out is not None:
        with atomic_output_dir(out, command="workbench simulate") as tmp:
            write_result(res, tmp, figures=figures, animate=animate)
        res.out = Path(out).resolve()
    return res


def run_scenario(name_or_path, *, out=None, progress=None, backend="auto", figures=True, animate=False, **overrides):
    """Run a scenario by name or path; optionally write its outputs.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        A scenario in :data:`workbench.loop.scenarios.SCENARIO_DIR` or a TOML file.
    out : path, optional
        Folder for ``trajectory.csv``, ``summary.json`` and the figures (written
        atomically: nothing is left on failure).
    progress : callable, optional
        ``progress(t_reached)`` after every integrator segment.
    backend : {"auto", "vm"}
        ``"auto"`` uses the compiled C right-hand side when available.
    figures : bool
        ``False``: write the data files only (no PNG; matplotlib is not imported). A scenario
        run by its own runner module gets ``figures=False`` only if its ``run_scenario`` takes it.
    animate : bool
        Also write ``animation.html`` into ``out`` (a comparison's runs in one scene); a scenario
        run by its own runner module: only if its ``run_scenario`` takes ``animate=``.
    **overrides
        Top-level scenario keys (``horizon=2.0``) or tables (``force={"t_on": 1.0}``),
        merged into the scenario before validation.

    Returns
    -------
    SimulationResult
    """
    runner = scn.runner_of(name_or_path)  # a scenario run by its own module (runner = "file.py")
    if runner is not None:
        if not figures:
            overrides["figures"] = _runner_figures(runner, name_or_path)
        if animate:
            overrides["animate"] = _runner_takes(runner, name_or_path, "animate", "--animate / animate=True")
        return runner.run_scenario(name_or_path, out=out, progress=progress, backend=backend, **overrides)
    if out is not None:
        check_output_dir(out)  # refuse before the work, not after
    sc = scn.load_scenario(name_or_path)
    sc = resolve_scenario(sc, overrides)
    if "compare" in sc:
        runs = {}
        for nm in sc["compare"]:
            sub = resolve_scenario(scn.load_scenario(nm), {k: v for k, v in overrides.items()})
            runs[nm] = simulate_scenario(sub, progress=progress, backend=backend)
        first = next(iter(runs.values()))
        summary = {"compare": {nm: r.summary for nm, r in runs.items()}, "backend": first.summary["backend"]}
        summary["comparison"] = _comparison(runs)
        params = {"scenario": sc["name"], "title": sc.get("title", ""), "runs": {nm: r.parameters for nm, r in runs.items()}}
        res = SimulationResult(sc["name"], first.t, first.x, params, summary, runs=runs)
    else:
        res = simulate_scenario(sc, progress=progress, backend=backend)
    if out is not None:
        with atomic_output_dir(out, command="workbench simulate") as tmp:
            write_result(res, tmp, figures=figures, animate=animate)
        res.out = Path(out).resolve()
    return res


def _runner_takes(runner, name, arg, what):
    """``True`` if a scenario's runner module's ``run_scenario`` takes ``arg``, else one clear error."""
    import inspect

    if arg not in inspect.signature(runner.run_scenario).parameters:
        raise WorkbenchError(f"scenario {name}: its runner ({Path(runner.__file__).name}) takes no {arg}=; run it without {what}")
    return True


def _runner_figures(runner, name):
    """``False`` if a scenario's runner module takes ``figures=``, else one clear error."""
    import inspect

    if "figures" not in inspect.signature(runner.run_scenario).parameters:
        raise WorkbenchError(f"scenario {name}: its runner ({Path(runner.__file__).name}) always writes figures "
                             "(its run_scenario takes no figures=); run it without --no-figures / figures=False")
    return False


def _comparison(runs):
    keys = ("peak_abs_tau", "rms_tracking_error", "max_abs_velocity_estimation_error", "max_abs_position_estimation_error")
    return {k: {nm: r.summary[k] for nm, r in runs.items()} for k in keys}


# ---------------------------------------------------------------------------
@click.command("simulate")
@click.option("--scenario", "scenario", default=None, help="Scenario name (see --list) or a TOML path.")
@click.option("--design", "design_file", default=None, type=click.Path(path_type=Path),
              help="A design file: a Python module whose design() returns a workbench.Design.")
@click.option("--out", "out_dir", default=None, type=click.Path(path_type=Path),
              help="Output folder [default: simulations/<scenario or design>].")
@click.option("--list", "list_only", is_flag=True, help="List the known scenarios and exit.")
@click.option("--rate", type=float, default=None, help="Sampled-data run: the controller's rate (Hz) [sampling.rate].")
@click.option("--step-method", type=click.Choice(["euler", "rk4", "zoh"]), default=None,
              help="Discretization of the controller and observer [sampling.method, default euler].")
@click.option("--substeps", type=int, default=None, help="RK4 steps per period [sampling.substeps].")
@click.option("--delay", type=float, default=None, help="Computation delay in whole samples [sampling.delay].")
@click.option("--plant-solver", type=click.Choice(["adams", "bdf", "rk4", "dopri5"]), default=None,
              help="The plant between samples: dopri5 (default: error controlled, the whole loop compiled), CVODES "
                   "adams or bdf, or fixed-step rk4 [sampling.plant_solver].")
@click.option("--encoder-counts", type=float, default=None, help="Encoder counts per revolution, 0 = exact [sensor.encoder_counts].")
@click.option("--noise-std", type=float, default=None, help="Position noise std (rad) [sensor.noise_std].")
@click.option("--velocity-noise-std", type=float, default=None, help="Velocity noise std (rad/s) [sensor.velocity_noise_std].")
@click.option("--seed", type=int, default=None, help="Seed of the sensor noise [sensor.seed].")
@click.option("--u-max", default=None, help="Actuator saturation (N m): V or V1,V2,... [actuator.u_max].")
@click.option("--rate-limit", default=None, help="Actuator rate limit (N m/s): V or V1,V2,... [actuator.rate_limit].")
@click.option("--limits", "limits_text", default=None,
              help="The safety layer inside controller_step: a TOML table body ('torque = 50, torque_rate = 1000') or a "
                   ".toml file [limits] (workbench.codegen.limits); makes it a sampled-data run.")
@click.option("--target", type=click.Choice(TARGET_NAMES), default=None,
              help="A robot profile: its rate, limits and gravity handling (workbench.codegen.targets) [limits.target].")
@click.option("--plant", "plant_kind", type=click.Choice(["model", "mujoco"]), default=None,
              help="The plant of a sampled-data run: the workbench's model or MuJoCo's physics [plant.kind; options in [mujoco]].")
@click.option("--plant-robot", "plant_robot", default=None,
              help="The true plant's robot (a name or URDF of the same kinematic tree), while the controller keeps the "
                   "design's model [plant.robot].")
@click.option("--region", "region_path", default=None, type=click.Path(path_type=Path), metavar="PATH",
              help="The design's uncertainty is an identified region (a workbench identify output folder or its "
                   "identification.json): the true plant is the identified robot, the region's centre.")
@click.option("--level", type=float, default=0.95, show_default=True, help="Probability content of the --region.")
@click.option("--no-figures", "no_figures", is_flag=True,
              help="Write the data only (trajectory.csv, samples.csv, summary.json): no PNG figures, matplotlib not imported.")
@click.option("--animate", "animate", is_flag=True,
              help="Also write animation.html: the run in 3D (the URDF's meshes), offline, with play/pause and a time scrubber.")
def simulate_command(scenario, design_file, out_dir, list_only, rate, step_method, substeps, delay, plant_solver,
                     encoder_counts, noise_std, velocity_noise_std, seed, u_max, rate_limit, limits_text, target, plant_kind,
                     plant_robot, region_path=None, level=0.95, no_figures=False, animate=False):
    """Simulate a scenario (chapter 5 or 6 of the study, or your own) or a design file with CVODES on the
    generated C; write trajectory.csv, summary.json, figures (data first; --no-figures: the data only).

    Any of --rate, --step-method, --delay, --plant-solver, --encoder-counts, --noise-std, --seed, --u-max, --rate-limit,
    --limits, --target makes it a sampled-data run (the discrete controller at a fixed rate on the continuous plant; see
    workbench.sim.sampled); they go over the scenario's [sampling], [sensor], [actuator] tables."""
    sampled = _sampled_options(rate=rate, method=step_method, substeps=substeps, delay=delay, plant_solver=plant_solver,
                               encoder_counts=encoder_counts, noise_std=noise_std,
                               velocity_noise_std=velocity_noise_std, seed=seed, u_max=u_max, rate_limit=rate_limit)
    from ..codegen.limits import parse_limits_option

    limits = parse_limits_option(limits_text, target)
    if limits is not None:
        sampled["limits"] = limits
    if plant_kind is not None:
        sampled["plant"] = {"kind": plant_kind}
    region = None
    if region_path is not None:
        from ..ident.region_file import load_region

        if plant_robot is not None:
            raise WorkbenchError("give --region or --plant-robot, not both")
        region = load_region(region_path, level)
    if plant_robot is not None and design_file is None:
        sampled.setdefault("plant", {})["robot"] = plant_robot
    if list_only:
        for nm in scn.list_scenarios():
            try:
                title = scn.load_scenario(nm).get("title", "")
            except WorkbenchError as exc:
                title = f"(invalid: {exc})"
            click.echo(f"{nm:20s} {title}")
        return
    if scenario and design_file:
        raise WorkbenchError("give --scenario or --design, not both")
    if not scenario and not design_file:
        raise WorkbenchError("give --scenario NAME, --design FILE (or --list); known scenarios: " + ", ".join(scn.list_scenarios()))
    from .figure_pool import figure_pool

    with figure_pool(enabled=not no_figures):  # drawing processes import matplotlib while the run is simulated
        res, out = _simulate_cli(scenario, design_file, out_dir, sampled, no_figures, plant_robot, animate, region)
    _echo_result(res, out, animate)


def _simulate_cli(scenario, design_file, out_dir, sampled, no_figures, plant_robot=None, animate=False, region=None):
    """The run of ``workbench simulate``, with its progress bar; its sampled-data warnings on stderr
    (``region``: the design's ``uncertainty``; a scenario then becomes its design, the options merged into it)."""
    extra = sampled
    if design_file or region is not None:
        from ..loop.designs import design_from_scenario, load_design

        if design_file:
            design = load_design(design_file)
        else:
            if scn.runner_of(scenario) is not None:
                raise WorkbenchError(f"--region: scenario {scenario} has its own runner; give a --design file")
            sc = resolve_scenario(scn.load_scenario(scenario), sampled)
            if "compare" in sc:
                raise WorkbenchError(f"--region: scenario {scenario} is a comparison; give one of {', '.join(sc['compare'])}")
            design, extra = design_from_scenario(sc), {}
        if region is not None:
            from ..ident.draws import check_region_robot

            check_region_robot(region, design.robot)
            design = design.with_changes(uncertainty=region)
        name, total, subs = design.name, float(design.horizon), None
    else:
        sc = scn.load_scenario(scenario)
        name = sc["name"]
        subs = sc.get("compare")
        total = sum(float(scn.load_scenario(s).get("horizon", 0.0)) for s in subs) if subs else float(sc.get("horizon", 0.0))
    out = out_dir if out_dir is not None else Path("simulations") / name  # simulate / run_scenario refuse a bad one first
    state = {"done": 0.0, "last": 0.0}
    with _progress_bar(total, name) as bar:
        def progress(t):
            if t < state["last"]:  # a new run of a comparison
                state["done"] += state["last"]
            state["last"] = t
            bar.n = min(total, state["done"] + t)
            bar.refresh()

        import warnings

        from ..codegen.limits import LimitsWarning
        from ..viz.scene import AnimationWarning
        from .sampled import SampledDataWarning

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", SampledDataWarning)
            warnings.simplefilter("always", LimitsWarning)
            warnings.simplefilter("always", AnimationWarning)
            if design_file or region is not None:
                res = simulate(design, out, progress=progress, figures=not no_figures, plant_robot=plant_robot,
                               animate=animate, **extra)
            else:
                res = run_scenario(scenario, out=out, progress=progress, figures=not no_figures, animate=animate, **sampled)
    for w in caught:
        if issubclass(w.category, (SampledDataWarning, LimitsWarning, AnimationWarning)):
            click.echo(f"workbench: warning: {w.message}", err=True)
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    return res, out


def _echo_result(res, out, animate=False):
    """``workbench simulate``'s lines on stdout: the run's key numbers and where it was written."""
    s = res.summary
    if res.runs:
        for nm, r in res.runs.items():
            click.echo(f"{nm}: peak |tau| = {_fmtv(r.summary['peak_abs_tau'])} N m, "
                       f"rms tracking error = {_fmtv(r.summary['rms_tracking_error'])} rad")
    else:
        if res.samples is not None:
            sp = s["sampling"]
            on = f" on MuJoCo {res.parameters['plant']['integrator']}" if "plant" in res.parameters else ""
            click.echo(f"{res.name}: sampled at {sp['rate']:g} Hz ({sp['method']}, delay {sp['delay']}){on}, "
                       f"{s['n_samples']} samples, backend {s['backend']}, {s['wall_time_s']:.2f} s wall; status {s['status']}; "
                       f"peak |tau| = {_fmtv(s['peak_abs_tau'])} N m; rms tracking error = {_fmtv(s['rms_tracking_error'])} rad")
        else:
            click.echo(f"{res.name}: backend {s['backend']}, {s['solver_stats'].get('nsteps', '?')} steps, "
                       f"{s['wall_time_s']:.2f} s wall; peak |tau| = {_fmtv(s['peak_abs_tau'])} N m; "
                       f"rms tracking error = {_fmtv(s['rms_tracking_error'])} rad")
    anim = Path(out) / "animation.html"
    if animate and anim.is_file():
        click.echo(f"wrote {anim} ({anim.stat().st_size / 1e6:.2f} MB)")
    click.echo(f"wrote {out}")


class _NoBar:
    """What the progress callback updates when no bar is shown (stderr is not a terminal)."""

    n = 0.0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def refresh(self):
        pass


def _progress_bar(total, name):
    """A tqdm bar of the simulated time on a terminal; else nothing (tqdm is not even imported)."""
    if not (hasattr(sys.stderr, "isatty") and sys.stderr.isatty()):
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, unit="s", desc=name, file=sys.stderr, leave=False,
                bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s simulated [{elapsed}]")


def _sampled_options(**kw):
    """The CLI's sampled-data flags as ``{"sampling": {...}, "sensor": {...}, "actuator": {...}}``
    (only the tables with a flag given)."""
    def vec(text, what):
        if text is None:
            return None
        try:
            v = [float(x) for x in str(text).split(",")]
        except ValueError:
            raise WorkbenchError(f"--{what} must be a number or comma-separated numbers, got {text!r}") from None
        return v[0] if len(v) == 1 else v

    tabs = {"sampling": {"rate": kw["rate"], "method": kw["method"], "substeps": kw["substeps"], "delay": kw["delay"],
                         "plant_solver": kw["plant_solver"]},
            "sensor": {"encoder_counts": kw["encoder_counts"], "noise_std": kw["noise_std"],
                       "velocity_noise_std": kw["velocity_noise_std"], "seed": kw["seed"]},
            "actuator": {"u_max": vec(kw["u_max"], "u-max"), "rate_limit": vec(kw["rate_limit"], "rate-limit")}}
    out = {}
    for name, tab in tabs.items():
        tab = {k: v for k, v in tab.items() if v is not None}
        if tab:
            out[name] = tab
    return out


def _fmtv(v):
    return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"
