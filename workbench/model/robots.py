"""Robots: URDF (or a known name) -> validated Pinocchio model -> :class:`Robot`.

>>> import workbench
>>> robot = workbench.load_robot("ur5")
>>> robot.nq, robot.nv, robot.tip
(6, 6, 'tool0')
>>> sym = robot.symbolic()
>>> sym.M([0.1] * 6).shape
(6, 6)

Known names come from three places, looked up in this order:

* robots registered at run time with :func:`register_robot`;
* the project's robots, the table ``[tool.workbench.robots]`` of its ``pyproject.toml``
  (one entry per name: ``urdf`` relative to the project root, and optionally ``gravity``
  (a magnitude along -z or a 3-vector), ``parameterization`` (a name of
  :data:`PARAMETERIZATIONS`), ``note`` and ``lock`` (joints locked at neutral));
* robots of example-robot-data 6, whose wheel ships URDFs under the cmeel prefix with no
  Python loader; :func:`example_robot_data_dir` finds them from the installed
  distribution's file list, then from ``sys.path``.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import WorkbenchError
from .urdf_checks import captured_stderr, check_masses, validate_urdf

__all__ = [
    "Robot",
    "load_robot",
    "known_robots",
    "register_robot",
    "project_robots",
    "example_robot_data_dir",
    "PARAMETERIZATIONS",
    "URDF_DIR",
]

URDF_DIR = Path(__file__).resolve().parents[2] / "urdf"  # the repository's urdf/ folder

#: Named symbolic parameterizations a registry entry may declare: name -> "module:factory",
#: ``factory(robot) -> Parameterization`` (besides ``"inertial"``, which every robot has).
PARAMETERIZATIONS = {"point-masses": "workbench.model.point_masses:point_mass_parameterization"}


@dataclass(frozen=True)
class _Entry:
    path: str  # relative to the example-robot-data robots folder ("erd"), else absolute
    origin: str  # "erd", "project", "registered" or "file"
    gravity: object = None  # magnitude along -z or 3-vector; None: Pinocchio's default
    lock: tuple = ()  # joints locked at their neutral value (buildReducedModel)
    note: str = ""
    parameterization: str | None = None
    shown: str = ""  # the path as the user wrote it (messages name no machine-specific folder)


#: The example-robot-data robots (paths relative to its ``robots`` folder).
_REGISTRY = {
    "ur3": _Entry("ur_description/urdf/ur3_robot.urdf", "erd"),
    "ur5": _Entry("ur_description/urdf/ur5_robot.urdf", "erd"),
    "ur10": _Entry("ur_description/urdf/ur10_robot.urdf", "erd"),
    "xarm7": _Entry("xarm_description/urdf/xarm7.urdf", "erd"),
    "z1": _Entry("z1_description/urdf/z1.urdf", "erd"),
    "so100": _Entry("so_arm_description/urdf/so100.urdf", "erd"),
    "so101": _Entry("so_arm_description/urdf/so101.urdf", "erd"),
    "panda": _Entry(
        "panda_description/urdf/panda.urdf",
        "erd",
        lock=("panda_finger_joint1", "panda_finger_joint2"),
        note="7-joint arm; the gripper's mimic finger pair is locked at neutral",
    ),
    "double_pendulum": _Entry("double_pendulum_description/urdf/double_pendulum.urdf", "erd"),
    "asr_twodof": _Entry("asr_twodof_description/urdf/TwoDofs.urdf", "erd"),
    "finger_edu": _Entry("finger_edu_description/robots/finger_edu.urdf", "erd"),
    "a1": _Entry("a1_description/urdf/a1.urdf", "erd", note="fixed-base load of the legged tree"),
    "solo12": _Entry("solo_description/robots/solo12.urdf", "erd", note="fixed-base load of the legged tree"),
    "kinova": _Entry("kinova_description/robots/kinova.urdf", "erd"),
}

#: Robots registered at run time (:func:`register_robot`).
_REGISTERED = {}

_ENTRY_KEYS = ("urdf", "gravity", "parameterization", "note", "lock")


def _norm(name):
    return name.strip().lower().replace("_", "-")


def _taken(name, table):
    n = _norm(name)
    return next((k for k in table if _norm(k) == n), None)


def _check_gravity(gravity, what):
    if gravity is None:
        return None
    _gravity_vector(gravity, what=what)
    return tuple(float(x) for x in np.ravel(gravity)) if np.ndim(gravity) else float(gravity)


def _check_parameterization(par, what):
    if par is None:
        return None
    if not isinstance(par, str) or par not in PARAMETERIZATIONS:
        raise WorkbenchError(
            f"{what}: unknown parameterization {par!r}; known: {', '.join(sorted(PARAMETERIZATIONS))}"
        )
    return par


def _check_name(name, what):
    if not isinstance(name, str) or not name.strip() or "/" in name or name.endswith(".urdf"):
        raise WorkbenchError(f"{what}: a robot name must be a non-empty string without '/' or '.urdf', got {name!r}")


def project_robots():
    """The project's named robots: ``[tool.workbench.robots]`` of ``pyproject.toml``.

    Returns
    -------
    dict
        name -> entry (URDF paths resolved against the project root). A malformed entry
        is a :class:`WorkbenchError` naming its key.
    """
    from ..io.files import project_config, project_root

    table = project_config().get("robots", {})
    where = "pyproject.toml [tool.workbench.robots]"
    if not isinstance(table, dict):
        raise WorkbenchError(f"{where} must be a table of robots, got {type(table).__name__}")
    root = project_root()
    out = {}
    for name, e in table.items():
        what = f"{where} '{name}'"
        _check_name(name, where)
        clash = _taken(name, _REGISTRY) or _taken(name, out)
        if clash is not None:
            raise WorkbenchError(f"{what}: the name is already taken by robot '{clash}'")
        if not isinstance(e, dict):
            raise WorkbenchError(f"{what} must be a table (urdf = \"...\", ...), got {type(e).__name__}")
        bad = sorted(set(e) - set(_ENTRY_KEYS))
        if bad:
            raise WorkbenchError(f"{what}: unknown key(s) {', '.join(bad)}; known: {', '.join(_ENTRY_KEYS)}")
        urdf = e.get("urdf")
        if not isinstance(urdf, str) or not urdf.strip():
            raise WorkbenchError(f"{what}: 'urdf' must be a path relative to the project root, got {urdf!r}")
        if Path(urdf).is_absolute():
            raise WorkbenchError(f"{what}: 'urdf' must be relative to the project root, got an absolute path")
        note = e.get("note", "")
        if not isinstance(note, str):
            raise WorkbenchError(f"{what}: 'note' must be a string, got {note!r}")
        lock = e.get("lock", [])
        if not isinstance(lock, list) or not all(isinstance(j, str) for j in lock):
            raise WorkbenchError(f"{what}: 'lock' must be a list of joint names, got {lock!r}")
        out[name] = _Entry(
            str(root / urdf),
            "project",
            _check_gravity(e.get("gravity"), f"{what}: 'gravity'"),
            tuple(lock),
            note,
            _check_parameterization(e.get("parameterization"), f"{what}: 'parameterization'"),
            shown=urdf,
        )
    return out


def register_robot(name, urdf, *, gravity=None, parameterization=None, note=""):
    """Give a URDF a name that :func:`load_robot` (and ``--robot``) accepts.

    Parameters
    ----------
    name : str
        The robot's name; names compare case-insensitively with ``_`` = ``-``. A name of
        example-robot-data or of the project table ``[tool.workbench.robots]`` is refused;
        registering a name again replaces the earlier registration.
    urdf : str or pathlib.Path
        Path of the URDF (relative to the current folder); it must exist.
    gravity : float or array_like of 3, optional
        Default gravity of the robot: a magnitude along -z or a vector
        (default: Pinocchio's 9.81 along -z).
    parameterization : str, optional
        A symbolic parameterization the robot declares (a key of :data:`PARAMETERIZATIONS`),
        then accepted by :meth:`Robot.symbolic` and used by ``workbench derive``.
    note : str
        One line about the robot (shown by ``workbench derive``).

    Returns
    -------
    str
        ``name``.
    """
    what = f"register_robot({name!r})"
    _check_name(name, "register_robot")
    for table in (_REGISTRY, project_robots()):
        clash = _taken(name, table)
        if clash is not None:
            raise WorkbenchError(f"{what}: the name is already taken by robot '{clash}'")
    if not isinstance(urdf, (str, Path)):
        raise WorkbenchError(f"{what}: 'urdf' must be a path, got {type(urdf).__name__}")
    path = Path(urdf)
    if not path.is_file():
        raise WorkbenchError(f"{what}: URDF file not found: {urdf}")
    if not isinstance(note, str):
        raise WorkbenchError(f"{what}: 'note' must be a string, got {note!r}")
    entry = _Entry(
        str(path.resolve()),
        "registered",
        _check_gravity(gravity, f"{what}: 'gravity'"),
        (),
        note,
        _check_parameterization(parameterization, f"{what}: 'parameterization'"),
        shown=str(urdf),
    )
    old = _taken(name, _REGISTERED)
    if old is not None:
        del _REGISTERED[old]
    _REGISTERED[name] = entry
    return name


def _all_entries():
    return {**_REGISTRY, **project_robots(), **_REGISTERED}


def known_robots():
    """Names accepted by :func:`load_robot` (registered, project and example-robot-data robots)."""
    return sorted(_all_entries())


def example_robot_data_dir():
    """The ``robots`` folder of the installed example-robot-data, or raise."""
    from importlib import metadata

    tail = ("share", "example-robot-data", "robots")
    try:
        dist = metadata.distribution("example-robot-data")
        for f in dist.files or ():
            parts = Path(str(f)).parts
            if "share" in parts and "example-robot-data" in parts:
                i = parts.index("share")
                cand = Path(dist.locate_file(Path(*parts[: i + 1]))) / "example-robot-data" / "robots"
                if cand.is_dir():
                    return cand
    except metadata.PackageNotFoundError:
        pass
    for p in sys.path:
        cand = Path(p) / "cmeel.prefix" / Path(*tail)
        if cand.is_dir():
            return cand
    raise WorkbenchError("example-robot-data is not installed (pip install example-robot-data)")


def _resolve(source):
    if isinstance(source, Path) or (isinstance(source, str) and (source.endswith(".urdf") or "/" in source)):
        path = Path(source)
        if not path.is_file():
            raise WorkbenchError(f"URDF file not found: {path}")
        return path.stem, path, _Entry(str(path), "file")
    if not isinstance(source, str):
        raise WorkbenchError(f"robot source must be a URDF path or a name, got {type(source).__name__}")
    for table in (_REGISTERED, None, _REGISTRY):
        table = project_robots() if table is None else table
        name = source if source in table else _taken(source, table)
        if name is not None:
            break
    else:
        raise WorkbenchError(f"unknown robot '{source}'; known robots: {', '.join(known_robots())}")
    entry = table[name]
    path = example_robot_data_dir() / entry.path if entry.origin == "erd" else Path(entry.path)
    if not path.is_file():
        shown = entry.shown or entry.path
        where = " (relative to the project root)" if entry.origin == "project" else ""
        raise WorkbenchError(f"URDF of robot '{name}' not found: {shown}{where}")
    return name, path, entry


def _tip_frame(model, tip):
    import pinocchio as pin

    if tip is not None:
        if not isinstance(tip, str):
            raise WorkbenchError(f"tip must be a frame name (str), got {type(tip).__name__}")
        if not model.existFrame(tip):
            names = [f.name for f in model.frames]
            raise WorkbenchError(f"unknown tip frame '{tip}'; frames: {', '.join(names)}")
        # a frame fixed to the base is accepted: its Jacobian is honestly 0
        return model.getFrameId(tip)
    last = model.njoints - 1
    ids = [i for i, f in enumerate(model.frames) if f.parentJoint == last and f.type != pin.FrameType.JOINT]
    if not ids:
        ids = [i for i, f in enumerate(model.frames) if f.parentJoint == last]
    return ids[-1] if ids else len(model.frames) - 1


def _gravity_vector(gravity, what="gravity"):
    """``gravity`` (None, a magnitude along -z or a 3-vector) -> None or a 3-vector; raise naming ``what``."""
    if gravity is None:
        return None
    if isinstance(gravity, (bool, np.bool_, str, bytes, dict)):
        raise WorkbenchError(f"{what} must be a magnitude or a 3-vector, got {gravity!r}")
    try:
        arr = np.asarray(gravity, dtype=float)
    except (TypeError, ValueError):
        raise WorkbenchError(f"{what} must be a magnitude or a 3-vector, got {gravity!r}") from None
    if arr.shape == ():
        arr = np.array([0.0, 0.0, -float(arr)])
    if arr.shape != (3,):
        raise WorkbenchError(f"{what} must be a magnitude or a 3-vector, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise WorkbenchError(f"{what} must be finite, got {arr.tolist()}")
    return arr


class Robot:
    """A validated Pinocchio model with its tip frame.

    Attributes
    ----------
    name : str
    urdf : pathlib.Path
    model : pinocchio.Model
        The one model truth (gravity set on it).
    nq, nv : int
    tip : str
        Name of the tip (end-effector) frame; ``tip_id`` its index.
    note : str
    parameterization : str or None
        The symbolic parameterization the robot declares (its registry entry), accepted by
        :meth:`symbolic` besides ``"inertial"``.
    drive : workbench.model.drive.Drive
        The joints' drive terms (armature, viscous, Coulomb, offset; :mod:`workbench.model.drive`):
        armature, viscous and Coulomb are the Pinocchio model's ``armature``, ``damping`` and
        ``friction``. A ``drive`` given to the constructor is written into ``model``.
    """

    def __init__(self, name, urdf, model, tip_id, note="", *, parameterization=None, drive=None):
        self.name = name
        self.parameterization = _check_parameterization(parameterization, f"robot '{name}'")
        self.urdf = Path(urdf)
        self.model = model
        self.nq = model.nq
        self.nv = model.nv
        self.tip_id = int(tip_id)
        self.tip = model.frames[tip_id].name
        self.note = note
        self._symbolic = {}
        from .drive import Drive, drive_from

        base = Drive(np.asarray(model.armature, float).copy(), np.asarray(model.damping, float).copy(),
                     np.asarray(model.friction, float).copy(), np.zeros(model.nv))
        d = drive_from(drive, model.nv, base, what=f"robot '{name}': drive")
        model.armature, model.damping, model.friction = d.armature.copy(), d.viscous.copy(), d.coulomb.copy()
        self._offset, self._coulomb_velocity = d.offset.copy(), d.coulomb_velocity

    def __repr__(self):
        return f"Robot({self.name!r}, nq={self.nq}, nv={self.nv}, tip={self.tip!r})"

    @property
    def gravity(self):
        return np.asarray(self.model.gravity.linear).copy()

    @property
    def drive(self):
        """The joints' :class:`~workbench.model.drive.Drive` (a copy; see the class docstring)."""
        from .drive import Drive

        m = self.model
        return Drive(np.asarray(m.armature, float).copy(), np.asarray(m.damping, float).copy(),
                     np.asarray(m.friction, float).copy(), self._offset.copy(), self._coulomb_velocity)

    def with_drive(self, drive=None, *, name=None):
        """A copy of this robot with other drive terms (its Pinocchio model copied).

        Parameters
        ----------
        drive : dict, Drive or None
            A table of :data:`workbench.model.drive.DRIVE_KEYS` over this robot's values, a
            :class:`~workbench.model.drive.Drive`, or None: no drive terms at all.
        name : str, optional
            The copy's name (default: this robot's).
        """
        from .drive import Drive, drive_from

        d = drive_from(drive, self.nv, self.drive, what=f"robot '{self.name}': drive") if drive is not None else Drive.zero(self.nv)
        return Robot(name or self.name, self.urdf, self.model.copy(), self.tip_id, self.note,
                     parameterization=self.parameterization, drive=d)

    @property
    def joint_names(self):
        return [self.model.names[i] for i in range(1, self.model.njoints)]

    def parameterizations(self):
        """Names accepted by :meth:`symbolic` besides ``None``: ``"inertial"`` and the declared one
        (``"constants"``, :mod:`workbench.model.generic`, is accepted for every robot and not listed)."""
        names = ["inertial"]
        if self.parameterization is not None:
            names.append(self.parameterization)
        return names

    def symbolic(self, parameters=None):
        """The :class:`~workbench.model.symbolic.SymbolicModel` of this robot.

        Parameters
        ----------
        parameters : None, "inertial", str or Parameterization
            ``None``: numeric inertial parameters from the URDF. ``"inertial"``:
            all ``10 nb`` dynamic parameters as one input ``pi``. ``"constants"``: every
            numeric constant (placements as translations and quaternions, inertias, gravity,
            the tip placement, the armature if any) as one input ``kappa``, nominal value
            ``symbolic("constants").parameterization.nominal["kappa"]``
            (:mod:`workbench.model.generic`). The name of the robot's
            declared parameterization (:attr:`parameterization`, e.g. ``"point-masses"``:
            ``m1..mn, l1..ln, g`` as inputs, so that ``M(q, m1, m2, l1, l2, g)`` for two
            joints, :mod:`workbench.model.point_masses`). A
            :class:`~workbench.model.symbolic.Parameterization` is used as given.
        """
        from . import dynamics as dyn
        from .symbolic import Parameterization, SymbolicModel, inertial_parameterization

        key = parameters if isinstance(parameters, (str, type(None))) else id(parameters)
        if key in self._symbolic:
            return self._symbolic[key]
        kin = dyn.kinematics_of(self.model, self.tip_id)
        if parameters is None:
            par = None
        elif isinstance(parameters, Parameterization):
            par = parameters
        elif parameters == "inertial":
            par = inertial_parameterization(len(kin.joints))
        elif parameters == "constants":
            from .generic import constants_parameterization

            par = constants_parameterization(self)
        elif isinstance(parameters, str) and parameters == self.parameterization:
            import importlib

            module, _, factory = PARAMETERIZATIONS[parameters].partition(":")
            par = getattr(importlib.import_module(module), factory)(self)
        else:
            raise WorkbenchError(
                f"unknown parameterization {parameters!r} for robot '{self.name}'; known: None, "
                + ", ".join(repr(p) for p in self.parameterizations() + ["constants"])
            )
        sym = SymbolicModel(self, kin, par)
        self._symbolic[key] = sym
        return sym

    def random_state(self, seed, n=1):
        """Seeded random ``(q, v, a)`` arrays (nq x n, nv x n, nv x n), q on the manifold."""
        from .regressor import random_states

        return random_states(self, n, seed)


def load_robot(source, *, gravity=None, tip=None, drive=None):
    """Load a robot from a URDF path or a known name.

    Parameters
    ----------
    source : str or pathlib.Path
        A URDF path or a known name (:func:`known_robots`: registered, project or
        example-robot-data robots).
    gravity : float or array_like of 3, optional
        A magnitude (acting along -z) or a vector. Default: the registry entry's
        ``gravity``, else Pinocchio's 9.81 along -z.
    tip : str, optional
        Name of the tip frame. Default: the last frame attached to the last
        joint of the chain.
    drive : dict or workbench.model.drive.Drive, optional
        Drive terms over the URDF's ``<dynamics damping friction>``: ``{"armature": [...],
        "viscous": [...], "coulomb": [...], "offset": [...], "coulomb_velocity": vs}`` (a scalar
        broadcasts; keys not given keep the URDF's values), see :mod:`workbench.model.drive`.

    Returns
    -------
    Robot
    """
    import pinocchio as pin

    name, path, entry = _resolve(source)
    validate_urdf(path, entry.lock)
    try:
        with captured_stderr() as captured:
            model = pin.buildModelFromUrdf(str(path))
    except Exception as exc:  # Pinocchio's parser errors are RuntimeError/ValueError
        said = [ln.strip() for ln in captured.text().splitlines() if ln.strip()]
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        detail = f" ({said[0]})" if said else ""
        raise WorkbenchError(f"Pinocchio cannot build a model from {path}: {msg}{detail}") from None
    if entry.lock:
        ids = [model.getJointId(j) for j in entry.lock if model.existJointName(j)]
        model = pin.buildReducedModel(model, ids, pin.neutral(model))
    if model.nv == 0:
        raise WorkbenchError(f"robot '{name}' has no moving joints")
    from .dynamics import joints_of

    joints_of(model)  # raises on unsupported joint types
    check_masses(model, name)
    g = _gravity_vector(gravity) if gravity is not None else _gravity_vector(entry.gravity)
    if g is not None:
        model.gravity = pin.Motion(np.asarray(g, dtype=float), np.zeros(3))
    return Robot(name, path, model, _tip_frame(model, tip), entry.note, parameterization=entry.parameterization,
                 drive=drive)
