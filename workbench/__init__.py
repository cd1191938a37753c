"""Workbench: from a URDF and a controller to checked derivations, generated C code and
simulations.

The pipeline, one subpackage per step (URDF to report, or to a deployed step)::

    model/       URDF -> Pinocchio model (Robot) -> SX dynamics: kinematics, RNEA, CRBA, ABA,
                 derivatives; named Functions M, h, g, C, J, Y (symbolic); closed forms;
                 the "constants" parameterization (generic)
    components/  Controller, Observer, Reference, Disturbance and the standard library
    loop/        the closed loop (one builder: plant + measurement + observer + controller +
                 disturbance), its parameter vector, the true plant; Design; TOML scenarios
    analysis/    observer gains, poles, peaking, H-infinity; linearization; sample-rate limits
                 (`workbench design`)
    claims/      the claims engine: kinds, domains, proofs, certificates (`workbench check`)
    codegen/     the C bundle, compiled() externals, the fixed-rate controller_step
                 (`workbench codegen`)
    sim/         CVODES on the generated C, sampled-data runs, MuJoCo as a plant, sweeps,
                 worst case (`workbench simulate`, `workbench sweep`)
    ident/       identification: excitation design, identification from logs (`workbench excite`,
                 `workbench identify`)
    viz/         offline 3D animations of runs (MeshCat's viewer embedded in one HTML file)
    report/      study and design reports, a robot's derivation, notebook displays
                 (`workbench report`, `workbench derive`)
    cli/         the command line; `workbench bench`
    io/          loading user files, output folders that never destroy a user's files
    errors.py    WorkbenchError

The public names are those of ``__all__`` below (``wb.sweep`` and ``wb.worst_case`` are the
modules :mod:`workbench.sim.sweep` and :mod:`workbench.sim.worst_case`, imported on first use);
every other module is imported from its subpackage (``workbench.sim.simulation``,
``workbench.loop.designs``, ...).
"""
from .components import Component, Context, Controller, Disturbance, Observer, Param, Reference
from .components import controllers, disturbances, observers, references
from .codegen.discrete import DiscreteController
from .codegen.limits import LimitsWarning
from .loop.designs import Design, load_design
from .errors import WorkbenchError
from .model.robots import Robot, known_robots, load_robot, register_robot




def run_scenario(name_or_path, **kwargs):
    """Run a simulation scenario; lazy wrapper of :func:`workbench.sim.simulation.run_scenario`."""
    from .sim.simulation import run_scenario as _run

    return _run(name_or_path, **kwargs)


def simulate(design, out=None, **overrides):
    """Simulate a :class:`Design`; see :func:`workbench.sim.simulation.simulate`."""
    from .sim.simulation import simulate as _sim

    return _sim(design, out, **overrides)


def animate(runs, path=None, **options):
    """An offline 3D animation of one or several runs in one scene; see :func:`workbench.viz.animation.animate`."""
    from .viz.animation import animate as _animate

    return _animate(runs, path, **options)


def mujoco_check(robot, **kwargs):
    """MuJoCo's ``M`` and bias forces against the model's; see :func:`workbench.sim.mujoco_plant.mujoco_check`."""
    from .sim.mujoco_plant import mujoco_check as _check

    return _check(robot, **kwargs)


def excitation(robot, harmonics=5, base_frequency=0.1, periods=1, limits=None, seed=0, **kwargs):
    """Design an excitation trajectory; see :func:`workbench.ident.excite.excitation`."""
    from .ident.excite import excitation as _ex

    return _ex(robot, harmonics, base_frequency, periods, limits, seed, **kwargs)


def identify(robot, data, validate=None, **kwargs):
    """Identify a robot's parameters from logs; see :func:`workbench.ident.identify.identify`."""
    from .ident.identify import identify as _id

    return _id(robot, data, validate, **kwargs)


def log(res, path):
    """Write a simulation's samples as an identification log; see :func:`workbench.ident.data.log`."""
    from .ident.data import log as _log

    return _log(res, path)


def load_region(path, level=0.95, *, robot=None):
    """The confidence region an identification wrote (``workbench identify --out DIR``); see
    :func:`workbench.ident.region_file.load_region`."""
    from .ident.region_file import load_region as _load

    return _load(path, level, robot=robot)


def export_fmu(design, out, rate=None, method=None, **kwargs):
    """FMI 2.0 FMUs of a design's controller and plant; see :func:`workbench.fmu.export.export_fmu`."""
    from .fmu.export import export_fmu as _export

    return _export(design, out, rate, method, **kwargs)


#: Names resolved on first use (:func:`__getattr__`): ``{name: module}``.
_LAZY_MODULES = {"sweep": "workbench.sim.sweep", "worst_case": "workbench.sim.worst_case",
                 "ident": "workbench.ident"}


def __getattr__(name):
    """Lazy ``wb.sweep``, ``wb.worst_case`` and ``wb.ident``.

    ``wb.sweep`` is the module :mod:`workbench.sim.sweep`, callable as
    ``wb.sweep(scenario_or_design, *, samples=None, grid=None, n=None, seed=0, client=None)``
    (and holding ``wb.sweep.uniform``, ``wb.sweep.normal``, ...); ``wb.worst_case`` is
    :mod:`workbench.sim.worst_case`; ``wb.ident`` is :mod:`workbench.ident`. Each is imported on first use.
    """
    if name in _LAZY_MODULES:
        import importlib

        return importlib.import_module(_LAZY_MODULES[name])
    raise AttributeError(f"module 'workbench' has no attribute {name!r}")


__all__ = [
    "WorkbenchError", "Robot", "load_robot", "known_robots", "register_robot", "run_scenario", "simulate", "sweep",
    "Design", "load_design", "Controller", "Observer", "Reference", "Disturbance", "Param", "Component", "Context",
    "controllers", "observers", "references", "disturbances", "DiscreteController", "LimitsWarning", "mujoco_check",
    "excitation", "identify", "log", "load_region", "export_fmu", "animate",
]
__version__ = "0.1.0"
