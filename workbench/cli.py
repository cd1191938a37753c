"""The ``workbench`` command line.

Every subcommand turns a :class:`~workbench.errors.WorkbenchError` (bad input,
solver failure) into one line on stderr and exit status 2; nothing else is
printed and no half-written output is left behind.
"""
from __future__ import annotations

import importlib.util
import os
import sys

import click

from .errors import WorkbenchError

__all__ = ["main", "cli"]


#: Subcommands, loaded lazily (``workbench derive`` does not import the
#: simulator): ``name -> "module:attribute"``. Register a subcommand by adding
#: one entry here.
COMMANDS = {
    "derive": "workbench.derive:derive_command",
    "check": "workbench.check:check_command",
    "codegen": "workbench.codegen:codegen_command",
    "simulate": "workbench.simulation:simulate_command",
    "design": "workbench.design:design_command",
    "report": "workbench.report:report_command",
    "bench": "workbench.bench:bench_command",
    "sweep": "workbench.sweep:sweep_command",
}


class _Group(click.Group):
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
