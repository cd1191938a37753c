"""The ``workbench`` command line.

Every subcommand turns a :class:`~workbench.errors.WorkbenchError` (bad input,
solver failure) into one line on stderr and exit status 2; nothing else is
printed and no half-written output is left behind.
"""
from __future__ import annotations

import os
import sys

import click

from ..errors import WorkbenchError

__all__ = ["main", "cli"]


#: Subcommands, loaded lazily (``workbench derive`` does not import the
#: simulator): ``name -> "module:attribute"``. Register a subcommand by adding
#: one entry here.
COMMANDS = {
    "derive": "workbench.report.derive:derive_command",
    "check": "workbench.claims.run:check_command",
    "codegen": "workbench.codegen.command:codegen_command",
    "simulate": "workbench.sim.simulation:simulate_command",
    "design": "workbench.analysis.design_cli:design_command",
    "report": "workbench.report.command:report_command",
    "bench": "workbench.cli.bench:bench_command",
    "sweep": "workbench.sim.sweep:sweep_command",
    "excite": "workbench.ident.excite:excite_command",
    "identify": "workbench.ident.identify:identify_command",
    "fmu": "workbench.fmu.command:fmu_command",
}


class _Group(click.Group):
    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        """Click's main, with a usage error as one line on stderr (exit 2), like every bad input."""
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.exceptions.Abort:
            click.echo("workbench: interrupted", err=True)
            sys.exit(130)
        except click.ClickException as exc:
            hint = f" (see '{exc.ctx.command_path} --help')" if getattr(exc, "ctx", None) is not None else ""
            click.echo(f"workbench: error: {' '.join(exc.format_message().split())}{hint}", err=True)
            sys.exit(exc.exit_code)
        sys.exit(rv if isinstance(rv, int) else 0)

    def list_commands(self, ctx):
        return [n for n in COMMANDS if self._load(n) is not None]

    def get_command(self, ctx, name):
        return self._load(name)

    @staticmethod
    def _load(name):
        import importlib

        target = COMMANDS.get(name)
        if target is None:
            return None
        mod, attr = target.split(":")
        try:
            return getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError):
            if importlib.util.find_spec(mod) is None:
                return None  # not part of this build
            raise

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except WorkbenchError as exc:
            click.echo(f"workbench: error: {exc}", err=True)
            sys.exit(2)
        except KeyboardInterrupt:
            click.echo("workbench: interrupted", err=True)
            sys.exit(130)


@click.group(cls=_Group)
@click.version_option(package_name="workbench")
def cli():
    """Design and check robot-manipulator controllers: models, claims, C code, simulations, reports."""
    os.environ.setdefault("MPLBACKEND", "Agg")


def main(argv=None):
    try:
        cli.main(args=argv, prog_name="workbench", standalone_mode=True)
    except SystemExit as exc:
        if exc.code not in (0, None):
            raise
        return 0


if __name__ == "__main__":
    main()
