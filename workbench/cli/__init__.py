"""The command line: ``workbench <command>`` (:mod:`.main`) and ``workbench bench`` (:mod:`.bench`).

``workbench.cli`` was a module before this package: ``workbench.cli:main`` (the console
script) and ``workbench.cli.cli`` stay where they were.
"""
from .main import cli, main

__all__ = ["main", "cli"]
