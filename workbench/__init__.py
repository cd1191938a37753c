"""Workbench: from a URDF and a paper's controller to checked derivations,
generated C code and simulations (Khan 2015 audit).

Pipeline, one module per step::

    robots.py     URDF / name  -> validated Pinocchio model (Robot)
    dynamics.py   Pinocchio model -> CasADi SX RNEA / CRBA / Jacobian
    symbolic.py   named casadi.Functions M, h, g, C, Mdot, J, Y, Ysl
    regressor.py  base (identifiable) parameters
    properties.py structural checks with evidence (3.21)-(3.24)
    closed_form.py SX -> SymPy -> LaTeX / MathML
    derive.py     `workbench derive`
    cli.py        the command line
"""
from .errors import WorkbenchError
from .robots import Robot, known_robots, load_robot


def run_scenario(name_or_path, **kwargs):
    """Run a simulation scenario; lazy wrapper of :func:`workbench.simulate.run_scenario`."""
    from .simulate import run_scenario as _run

    return _run(name_or_path, **kwargs)


__all__ = ["WorkbenchError", "Robot", "load_robot", "known_robots", "run_scenario"]
__version__ = "0.1.0"
