"""Old import paths of modules that moved into subpackages.

The package layout follows the pipeline (``model/``, ``components/``, ``loop/``,
``analysis/``, ``claims/``, ``codegen/``, ``sim/``, ``report/``, ``cli/``, ``io/``). Modules
that sat at the top of ``workbench/`` before keep their old import paths:
``import workbench.simulation`` gives the module object of
:mod:`workbench.sim.simulation` itself (not a copy), so attributes set or patched through
either name are the same. The aliases are resolved on first import (nothing is imported
eagerly); :data:`MOVED` lists them, and the docs' changelog lists every move.
"""
from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys

__all__ = ["MOVED", "AliasFinder", "AliasLoader", "install"]

#: ``{old dotted name: new dotted name}`` (both below ``workbench``).
MOVED = {
    # model layer (moved before this module existed)
    "robots": "model.robots",
    "spatial": "model.spatial",
    "dynamics": "model.dynamics",
    "symbolic": "model.symbolic",
    "regressor": "model.regressor",
    "properties": "model.properties",
    "closed_form": "model.closed_form",
    "point_masses": "model.point_masses",
    # the closed loop, designs and scenarios
    "closed_loop": "loop.closed_loop",
    "designs": "loop.designs",
    "scenarios": "loop.scenarios",
    # analysis: observer design, rate limits
    "design": "analysis.observer_design",
    "rates": "analysis.rates",
    # code generation and deployment
    "codegen_step": "codegen.step",
    "discrete": "codegen.discrete",
    # simulation, sampled-data runs, MuJoCo, sweeps, worst case
    "simulation": "sim.simulation",
    "sampled": "sim.sampled",
    "sampled_loop": "sim.sampled_loop",
    "mujoco_plant": "sim.mujoco_plant",
    "mujoco_loop": "sim.mujoco_loop",
    "sweep": "sim.sweep",
    "worst_case": "sim.worst_case",
    # reports
    "design_report": "report.design",
    "display": "report.display",
    "derive": "report.derive",
    # command line
    "check": "claims.run",
    "bench": "cli.bench",
    # files and output folders
    "files": "io.files",
    "output": "io.output",
    "paths": "io.paths",
}


class AliasLoader(importlib.abc.Loader):
    """Loads an old name as the (already executed) module object of its new name."""

    def __init__(self, target):
        self.target = target

    def create_module(self, spec):
        module = importlib.import_module(self.target)
        self._spec = module.__spec__
        return module

    def exec_module(self, module):
        """Nothing to run (the target module executed when it was imported): keep its own spec."""
        module.__spec__ = self._spec


class AliasFinder(importlib.abc.MetaPathFinder):
    """Finds ``workbench.<old>`` and hands out the module object of ``workbench.<new>``."""

    def __init__(self, package, moved):
        self.package = package
        self.moved = dict(moved)

    def find_spec(self, fullname, path=None, target=None):
        prefix = self.package + "."
        if not fullname.startswith(prefix):
            return None
        old = fullname[len(prefix):]
        new = self.moved.get(old)
        if new is None:
            return None
        target = f"{self.package}.{new}"
        try:
            if importlib.util.find_spec(target) is None:
                return None
        except ModuleNotFoundError:
            return None
        return importlib.util.spec_from_loader(fullname, AliasLoader(target))


def install(package="workbench"):
    """Register the old import paths (idempotent)."""
    for f in sys.meta_path:
        if isinstance(f, AliasFinder) and f.package == package:
            return f
    finder = AliasFinder(package, MOVED)
    sys.meta_path.insert(0, finder)
    return finder
