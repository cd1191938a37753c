"""Simulation scenarios: TOML files describing a :class:`workbench.Design`.

A scenario file (``tomllib``) has the top-level keys ``title``, ``description``, ``robot``,
``horizon`` (s), ``grid_step`` (s, the dense output grid), ``extends`` and the tables

* ``[controller]``, ``[observer]``, ``[reference]``, ``[disturbance]``: a component selected
  by ``kind = "computed_torque"`` (:data:`workbench.components.KINDS`) or by
  ``function = "file.py:name"`` (relative to the TOML file: a component, a factory returning
  one, or a plain law), the other entries being its parameter values. Scalars broadcast to a
  parameter's size;
* ``[plant]``: ``theta`` (relative error of every body of the true plant), ``payload`` (kg),
  ``kind`` (``"model"``, the workbench's own, or ``"mujoco"``: :mod:`workbench.sim.mujoco_plant`),
  ``robot`` (the true plant's robot, another of the same kinematic tree) and ``drive`` (the true
  plant's drive terms, a table as ``[drive]``);
* ``[drive]`` (or ``[robot.drive]`` with ``[robot] name = ...``): the design robot's drive terms
  (:mod:`workbench.model.drive`: ``armature``, ``viscous``, ``coulomb``, ``offset``,
  ``coulomb_velocity``) over its URDF's;
* ``[mujoco]``: the MuJoCo plant's options (``timestep``, ``integrator``, ``armature``, ...);
* ``[nominal]``: ``masses`` (one per body) and ``payload`` (kg at the tip) override the nominal
  model (what the controller and observer know);
* ``[saturation]``: ``u_max`` (N m per joint);
* ``[initial]``: ``q``, ``qd`` (plant) and component states by name (``ahat = 0.02``), or
  ``<state>_offset`` for an observer state that starts at the plant's value;
* ``[solver]``: ``abstol``, ``reltol``, ``max_num_steps`` (CVODES, BDF);
* ``[sampling]``, ``[sensor]``, ``[actuator]``: a sampled-data run (the controller at a fixed
  rate, encoder quantization and noise, delay, actuator limits; :mod:`workbench.sim.sampled`);
* ``[limits]``: the safety layer inside the design's ``controller_step`` (``torque``,
  ``torque_rate``, ``ramp``, ``nan_guard``, ``gravity``, ``target``; :mod:`workbench.codegen.limits`),
  used by ``workbench codegen`` and by sampled-data runs (a ``[limits]`` table alone makes a run sampled);

or, for a comparison, ``compare = ["scenario-a", "scenario-b"]``. ``extends = "name"`` starts
from another scenario (looked up beside the file, then in :data:`SCENARIO_DIR`) and overrides
table entries; a child whose component table selects another ``kind``/``function`` replaces
the parent's table instead of merging it. Files whose name starts with ``_`` are bases only.
Every unknown key, wrong size or bad value of a file is reported in one message.
"""
from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

from ..errors import WorkbenchError

__all__ = [
    "SCENARIO_DIR",
    "list_scenarios",
    "scenario_path",
    "load_scenario",
    "merge",
    "validate",
    "COMPONENT_TABLES",
    "runner_of",
]

def _study_scenarios():
    """``derivations/<study>/scenarios`` of the project's default study (``[tool.workbench] study``)."""
    root = Path(__file__).resolve().parents[2]
    try:
        study = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["workbench"]["study"]
    except (OSError, KeyError, tomllib.TOMLDecodeError):
        return root / "derivations" / "scenarios"
    return root / "derivations" / study / "scenarios"


#: Where scenario names are looked up: the default study's ``scenarios/`` folder.
SCENARIO_DIR = _study_scenarios()

COMPONENT_TABLES = ("controller", "observer", "reference", "disturbance")
TOP_KEYS = {"title", "description", "extends", "robot", "horizon", "grid_step", "compare"}
TABLES = set(COMPONENT_TABLES) | {"plant", "nominal", "saturation", "initial", "solver", "sampling", "sensor", "actuator", "mujoco",
                                   "limits", "drive"}
SOLVER_KEYS = {"abstol", "reltol", "max_num_steps"}
PLANT_KEYS = {"theta", "payload", "kind", "robot", "drive"}


def list_scenarios(directory=None):
    """Names of the scenario files (without ``.toml``), sorted; bases (``_*``) excluded.

    Chapter-6 files (``kind = "sync"``, run by :mod:`workbench.sync_sim`) are listed too;
    :func:`workbench.sync_sim.is_sync_scenario` tells them apart."""
    d = Path(directory) if directory else SCENARIO_DIR
    if not d.is_dir():
        return []
    return sorted(p.stem for p in d.glob("*.toml") if not p.name.startswith("_"))


def scenario_path(name_or_path, directory=None):
    """Resolve a scenario name or a path to an existing TOML file, or raise."""
    d = Path(directory) if directory else SCENARIO_DIR
    s = str(name_or_path)
    p = Path(s)
    if s.endswith(".toml") or p.parent != Path("."):
        if not p.is_file():
            raise WorkbenchError(f"scenario file {p} does not exist")
        return p.resolve()
    cand = d / f"{s}.toml"
    if cand.is_file():
        return cand
    known = ", ".join(list_scenarios(d)) or "(none)"
    raise WorkbenchError(f"unknown scenario {s!r}; known: {known}")


def _selector(t):
    return (t.get("kind"), t.get("function")) if isinstance(t, dict) else None


def merge(base, over):
    """Recursive dict merge: tables merge, other values of ``over`` replace. A component table
    of ``over`` that selects another component (``kind``/``function``) replaces the base's."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, str) and k in COMPONENT_TABLES:
            v = {"kind": v}  # observer="high_gain" shorthand
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            if k in COMPONENT_TABLES and ("kind" in v or "function" in v) and _selector(v) != _selector(out[k]):
                out[k] = copy.deepcopy(v)
            else:
                out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def load_scenario(name_or_path, directory=None, _seen=None):
    """Read a scenario (resolving ``extends``) into a plain dict with ``name`` and ``path``.

    Raises :class:`WorkbenchError` for unknown names, unreadable or malformed TOML and
    cyclic ``extends``.
    """
    path = scenario_path(name_or_path, directory)
    seen = set(_seen or ())
    if path in seen:
        raise WorkbenchError(f"scenario {path.stem}: cyclic 'extends'")
    seen.add(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise WorkbenchError(f"malformed scenario file {path.name}: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise WorkbenchError(f"cannot read scenario file {path}: {exc}") from None
    if "runner" in data:  # run by its own module (a study's runner), which checks it
        return dict(data, name=path.stem, path=str(path))
    absolute_functions(data, path.parent)
    unknown = set(data) - TOP_KEYS - TABLES
    if unknown:
        raise WorkbenchError(f"scenario {path.stem}: unknown key(s) {', '.join(sorted(unknown))}")
    if "extends" in data:
        parent = data["extends"]
        if not isinstance(parent, str):
            raise WorkbenchError(f"scenario {path.stem}: 'extends' must be a scenario name")
        if parent.endswith(".toml") or "/" in parent:  # a file: relative to this scenario's folder
            pp = Path(parent)
            parent = str(pp if pp.is_absolute() else (path.parent / pp).resolve())
            here = None
        else:
            here = path.parent if (path.parent / f"{parent}.toml").is_file() else None
        base = load_scenario(parent, here, seen)
        base.pop("title", None)
        base.pop("description", None)
        data = merge(base, {k: v for k, v in data.items() if k != "extends"})
    data["name"] = path.stem
    data["path"] = str(path)
    return data


def runner_of(name_or_path, directory=None):
    """The runner module of a scenario that names one (``runner = "file.py"``), else None.

    A runner module defines ``run_scenario(name_or_path, *, out, progress, backend, **overrides)``
    (taking ``figures=False`` too if it can write the data alone: ``--no-figures``) and optionally
    ``codegen_scenario(name_or_path, out_dir, echo=...)``.
    """
    from ..io.files import load_module

    try:
        path = scenario_path(name_or_path, directory)
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (WorkbenchError, tomllib.TOMLDecodeError, OSError, UnicodeDecodeError):
        return None
    r = data.get("runner")
    if r is None:
        return None
    if not isinstance(r, str):
        raise WorkbenchError(f"scenario {path.stem}: runner must be a file name")
    return load_module(path.parent / r, what=f"runner of scenario {path.stem}")


def absolute_functions(data, folder):
    """Resolve ``function = "file.py:name"`` against the folder of the file that declares it."""
    for t in COMPONENT_TABLES:
        tab = data.get(t)
        if isinstance(tab, dict) and isinstance(tab.get("function"), str) and ":" in tab["function"]:
            f, _, nm = tab["function"].rpartition(":")
            if not Path(f).is_absolute():
                tab["function"] = f"{(folder / f).resolve()}:{nm}"
    return data


def _num(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise WorkbenchError(f"{name} must be a finite number, got {v!r}")
    return float(v)


def validate(sc):
    """Check a loaded (and overridden) scenario's top-level values and tables; return it.

    All problems found are reported in one :class:`WorkbenchError`. Component parameters are
    checked against their components by :func:`workbench.loop.designs.design_from_scenario`.
    """
    name = sc.get("name", "scenario")
    errors = []
    unknown = set(sc) - TOP_KEYS - TABLES - {"name", "path"}
    if unknown:
        errors.append(f"unknown key(s) {', '.join(sorted(unknown))}")
    if "compare" in sc:
        c = sc["compare"]
        if not isinstance(c, list) or len(c) < 2 or not all(isinstance(s, str) for s in c):
            errors.append("'compare' must list at least two scenario names")
        if errors:
            raise WorkbenchError(f"scenario {name}: " + "; ".join(errors))
        return sc
    for key in ("robot", "horizon", "controller"):
        if key not in sc:
            errors.append(f"missing key '{key}'")
    for t in TABLES:
        if t in sc and not isinstance(sc[t], dict):
            errors.append(f"'{t}' must be a table")
    h = dt = None
    try:
        h = _num("horizon", sc.get("horizon", 1.0))
        if h <= 0:
            errors.append(f"horizon must be > 0, got {h}")
    except WorkbenchError as exc:
        errors.append(str(exc))
    if "grid_step" in sc:
        try:
            dt = _num("grid_step", sc["grid_step"])
            if h is not None and not 0 < dt <= h:
                errors.append(f"grid_step must be in (0, horizon], got {dt}")
            elif h is not None and h / dt > 2_000_000:
                errors.append(f"output grid of {h / dt:.0f} points is too dense")
        except WorkbenchError as exc:
            errors.append(str(exc))
    solver = sc.get("solver", {}) if isinstance(sc.get("solver", {}), dict) else {}
    bad = set(solver) - SOLVER_KEYS
    if bad:
        errors.append(f"unknown [solver] key(s) {', '.join(sorted(bad))}")
    for k in ("abstol", "reltol"):
        if k in solver:
            try:
                if _num(f"solver.{k}", solver[k]) <= 0:
                    errors.append(f"solver.{k} must be > 0, got {solver[k]}")
            except WorkbenchError as exc:
                errors.append(str(exc))
    if "max_num_steps" in solver:
        v = solver["max_num_steps"]
        if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
            errors.append(f"solver.max_num_steps must be a positive integer, got {v!r}")
    plant = sc.get("plant", {}) if isinstance(sc.get("plant", {}), dict) else {}
    bad = set(plant) - PLANT_KEYS
    if bad:
        errors.append(f"unknown [plant] key(s) {', '.join(sorted(bad))} (known: {', '.join(sorted(PLANT_KEYS))})")
    sat = sc.get("saturation", {}) if isinstance(sc.get("saturation", {}), dict) else {}
    bad = set(sat) - {"u_max"}
    if bad:
        errors.append(f"unknown [saturation] key(s) {', '.join(sorted(bad))} (known: u_max)")
    from ..sim.sampled_settings import table_errors

    errors += table_errors({k: sc.get(k) for k in ("sampling", "sensor", "actuator", "limits") if isinstance(sc.get(k), dict)})
    from ..sim.mujoco_settings import KINDS as PLANT_KINDS, table_errors as mujoco_errors

    if plant.get("kind", "model") not in PLANT_KINDS:
        errors.append(f"plant.kind must be one of {', '.join(PLANT_KINDS)}, got {plant['kind']!r}")
    errors += mujoco_errors(sc.get("mujoco"))
    if errors:
        raise WorkbenchError(f"scenario {name}: " + "; ".join(errors))
    return sc


def _fmt(v):
    return v[0] if len(v) == 1 else v
