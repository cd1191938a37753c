"""The ``workbench`` command line.

Every subcommand turns a :class:`~workbench.errors.WorkbenchError` (bad input,
solver failure) into one line on stderr and exit status 2; nothing else is
printed and no half-written output is left behind.
"""
from __future__ import annotations

import os
import sys

import click

from .errors import WorkbenchError

__all__ = ["main", "cli"]


class _Group(click.Group):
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
    """Design and check robot-manipulator controllers (Khan 2015 audit)."""
    os.environ.setdefault("MPLBACKEND", "Agg")


def _register():
    from .derive import derive_command

    cli.add_command(derive_command)
    # Further subcommands register here, one line each.


_register()


def main(argv=None):
    try:
        cli.main(args=argv, prog_name="workbench", standalone_mode=True)
    except SystemExit as exc:
        if exc.code not in (0, None):
            raise
        return 0


if __name__ == "__main__":
    main()
