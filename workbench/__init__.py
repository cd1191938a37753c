"""Workbench: from a URDF and a controller to checked derivations, generated C code and
simulations.

The pipeline, one step per module or subpackage::

    model/           the robot model
      robots.py        URDF / name -> validated Pinocchio model (Robot); the robot registry
      spatial.py       spatial algebra on CasADi SX
      dynamics.py      Pinocchio model -> SX RNEA / CRBA / ABA / Minv / derivatives / Jacobian
      symbolic.py      named casadi.Functions M, h, g, C, Mdot, J, Y, Ysl, aba, ...
      regressor.py     base (identifiable) parameters
      properties.py    structural checks with evidence
      closed_form.py   SX -> SymPy -> LaTeX / MathML
      point_masses.py  the point-mass parameterization (symbolic masses and lengths)
    components/      Controller, Observer, Reference, Disturbance and the standard library
    designs.py       Design: robot + components + uncertainty; design files
    closed_loop.py   one builder: plant + measurement + observer + controller + disturbance
    claims/          the claims engine (`workbench check`)
    codegen.py       C bundle and compiled() externals (`workbench codegen`)
    scenarios.py     TOML scenarios -> Design
    simulation.py    CVODES on the generated C (`workbench simulate`)
    sweep.py         sweeps, Monte Carlo, Dask (`workbench sweep`); worst_case.py
    report.py        offline reports (`workbench report`); design_report.py, derive.py
    cli.py           the command line

The model modules were top-level modules before ``workbench.model`` existed: their old names
(``workbench.robots``, ``workbench.symbolic``, ...) stay importable as aliases of the same
module objects.
"""
from . import compat as _compat

_compat.install(__name__)  # old import paths (workbench.simulation, ...) -> the moved modules; before any import below

from .components import Component, Context, Controller, Disturbance, Observer, Param, Reference
from .components import controllers, disturbances, observers, references
from .codegen.discrete import DiscreteController
from .loop.designs import Design, load_design
from .errors import WorkbenchError
from .model.robots import Robot, known_robots, load_robot, register_robot




def run_scenario(name_or_path, **kwargs):
    """Run a simulation scenario; lazy wrapper of :func:`workbench.simulation.run_scenario`."""
    from .simulation import run_scenario as _run

    return _run(name_or_path, **kwargs)


def simulate(design, out=None, **overrides):
    """Simulate a :class:`Design`; see :func:`workbench.simulation.simulate`."""
    from .simulation import simulate as _sim

    return _sim(design, out, **overrides)


def mujoco_check(robot, **kwargs):
    """MuJoCo's ``M`` and bias forces against the model's; see :func:`workbench.mujoco_plant.mujoco_check`."""
    from .mujoco_plant import mujoco_check as _check

    return _check(robot, **kwargs)


def __getattr__(name):
    """Lazy ``workbench.sweep``: the module :mod:`workbench.sweep`, callable as
    ``wb.sweep(scenario_or_design, *, samples=None, grid=None, n=None, seed=0, client=None)``
    (and holding ``wb.sweep.uniform``, ``wb.sweep.normal``, ...). Imported on first use."""
    if name in ("sweep", "worst_case") or name in _compat.MOVED:
        import importlib

        return importlib.import_module(f"workbench.{name}")
    raise AttributeError(f"module 'workbench' has no attribute {name!r}")


__all__ = [
    "WorkbenchError", "Robot", "load_robot", "known_robots", "register_robot", "run_scenario", "simulate", "sweep",
    "Design", "load_design", "Controller", "Observer", "Reference", "Disturbance", "Param", "Component", "Context",
    "controllers", "observers", "references", "disturbances", "DiscreteController", "mujoco_check",
]
__version__ = "0.1.0"
