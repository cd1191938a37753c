"""``workbench fmu``: FMI 2.0 FMUs of a design's controller and plant."""
from __future__ import annotations

import json
from pathlib import Path

import click

from ..errors import WorkbenchError

__all__ = ["fmu_command", "read_limits"]


def read_limits(text):
    """``--limits``: a JSON object, or a ``.json`` / ``.toml`` file (a TOML file's ``[limits]`` table, or the whole file)."""
    if text is None:
        return None
    path = Path(text)
    if path.suffix.lower() in (".json", ".toml") or path.is_file():
        if not path.is_file():
            raise WorkbenchError(f"--limits: no such file: {text}")
        raw = path.read_text()
        if path.suffix.lower() == ".toml":
            import tomllib

            try:
                data = tomllib.loads(raw)
            except tomllib.TOMLDecodeError as exc:
                raise WorkbenchError(f"--limits {text}: not valid TOML ({exc})") from None
            data = data.get("limits", data)
        else:
            try:
                data = json.loads(raw)
            except json.JSONDecodeError as exc:
                raise WorkbenchError(f"--limits {text}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError:
            raise WorkbenchError(f"--limits: neither a file nor a JSON object: {text!r}") from None
    if not isinstance(data, dict):
        raise WorkbenchError(f"--limits: expected a table (JSON object), got {type(data).__name__}")
    return data


@click.command("fmu")
@click.option("--design", "design_file", required=True, type=click.Path(path_type=Path),
              help="A design file (design() -> workbench.Design).")
@click.option("--out", "out_dir", required=True, type=click.Path(path_type=Path), help="Output folder.")
@click.option("--rate", type=float, default=None, help="The controller's rate in Hz (default: the design's [sampling] rate).")
@click.option("--step-method", type=click.Choice(["euler", "rk4", "zoh"]), default=None,
              help="How controller_step integrates its states over a period (default: the design's, else euler).")
@click.option("--substeps", type=click.IntRange(min=1), default=None, help="RK4 steps per period (--step-method rk4).")
@click.option("--limits", default=None, help="The safety layer's limits: a JSON object or a .json/.toml file.")
@click.option("--target", default=None, help="A robot interface profile for the safety layer (franka, ur, generic).")
def fmu_command(design_file, out_dir, rate, step_method, substeps, limits, target):
    """Write <design>_controller.fmu and <design>_plant.fmu (FMI 2.0 Co-Simulation, linux64 binary and C sources)."""
    from ..loop.designs import load_design
    from .export import export_fmu

    lim = read_limits(limits)
    design = load_design(design_file)
    paths = export_fmu(design, out_dir, rate=rate, method=step_method, substeps=substeps, limits=lim, target=target)
    click.echo(f"wrote {paths['controller']} and {paths['plant']} (FMI 2.0 Co-Simulation, linux64, with sources)")
