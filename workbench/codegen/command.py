"""``workbench codegen``: the C bundle of a robot, a design file or a scenario."""
from __future__ import annotations

from pathlib import Path

import click

from ..errors import WorkbenchError
from .bundle import generate_bundle
from .limits import merge_limits, parse_limits_option
from .targets import TARGET_NAMES

__all__ = ["codegen_command"]


@click.command("codegen")
@click.option("--robot", "source", default=None, help="Robot name or URDF path: its model functions.")
@click.option("--design", "design_file", default=None, type=click.Path(path_type=Path),
              help="A design file (design() -> workbench.Design): its controller, observer and closed loop too.")
@click.option("--scenario", default=None, help="A scenario (name or TOML): its design's functions.")
@click.option("--out", "out_dir", required=True, type=click.Path(path_type=Path), help="Output folder.")
@click.option("--step-method", type=click.Choice(["euler", "rk4", "zoh"]), default=None,
              help="How controller_step integrates the observer/controller states over a period (default: euler).")
@click.option("--substeps", type=click.IntRange(min=1), default=None, help="RK4 steps per period (--step-method rk4).")
@click.option("--limits", "limits_text", default=None,
              help="The safety layer inside controller_step: a TOML table body, e.g. 'torque = 50, torque_rate = 1000, "
                   "ramp = 0.5, gravity = \"robot\"', or a .toml file (its [limits] table); over the design's [limits].")
@click.option("--target", type=click.Choice(TARGET_NAMES), default=None,
              help="A robot profile: its rate, torque and rate limits and gravity handling (workbench.codegen.targets).")
def codegen_command(source, design_file, scenario, out_dir, step_method, substeps, limits_text, target):
    """Generate the self-contained C bundle (sources, header, Makefile, example)."""
    from ..model.robots import load_robot

    given = [x for x in (source, design_file, scenario) if x]
    if len(given) > 1:
        raise WorkbenchError("give one of --robot, --design, --scenario")
    design = None
    if scenario:
        from ..loop import scenarios as scn

        runner = scn.runner_of(scenario)
        if runner is not None:
            if not hasattr(runner, "codegen_scenario"):
                raise WorkbenchError(f"scenario {scenario}: its runner has no codegen_scenario()")
            if step_method is not None or substeps is not None or limits_text is not None or target is not None:
                raise WorkbenchError(f"scenario {scenario}: its runner writes its own bundle; --step-method, "
                                     "--substeps, --limits and --target are for a design (--design FILE, or a scenario "
                                     "that resolves to one)")
            runner.codegen_scenario(scenario, out_dir, echo=click.echo)
            return
        sc = scn.load_scenario(scenario)
        from ..loop.designs import design_from_scenario

        design = design_from_scenario(scn.validate(sc))
    elif design_file:
        from ..loop.designs import load_design

        design = load_design(design_file)
    if design is None and not source:
        raise WorkbenchError("give --robot SOURCE, --design FILE or --scenario NAME")
    robot = design.robot if design is not None else load_robot(source)
    limits = parse_limits_option(limits_text, target)
    if limits is not None and design is not None:
        limits = merge_limits(design.limits, limits)
    manifest = generate_bundle(robot, out_dir, design=design, step_method=step_method, substeps=substeps,
                               limits=limits)
    what = f"design '{design.name}'" if design is not None else f"robot '{robot.name}'"
    click.echo(f"wrote {out_dir} for {what} (casadi {manifest['casadi_version']})")
    width = max(len(f["name"]) for f in manifest["functions"])
    for f in manifest["functions"]:
        ins = ", ".join(i["name"] for i in f["inputs"])
        click.echo(f"  {f['name']:<{width}}  {f['instructions']:>7d} operations  ({ins})")
    st = manifest.get("controller_step")
    if st and "skipped" not in st:
        sub = f", {st['substeps']} substeps" if st["substeps"] != 1 else ""
        click.echo(f"  controller_step ({st['method']}{sub}) {st['instructions']:>7d} operations  "
                   f"(dt, t, y, yd, qr, qrd, qrdd, z, p); deploy.c: make deploy")
        if st.get("limits"):
            lim = st["limits"]
            what = ", ".join(f"{k} {lim[k]}" for k in ("torque", "torque_rate", "ramp") if lim[k] is not None)
            click.echo(f"  safety layer{' (target ' + lim['target'] + ')' if lim['target'] else ''}: {what or 'no limits'}; "
                       f"nan_guard {lim['nan_guard']}, gravity {lim['gravity']}; outputs tau, z_next, status")
    elif st:
        click.echo(f"  controller_step skipped: {st['skipped']}")
