"""Simulation scenarios: TOML files in ``derivations/khan2015/scenarios/``.

A scenario file (``tomllib``) has the top-level keys ``title``, ``description``,
``robot``, ``observer`` (``"chgo" | "tvhgo" | "hgo"``), ``horizon`` (s), ``grid_step``
(s, the dense output grid) and the tables

* ``[initial]``: ``q``, ``qd`` (plant), ``x1hat_offset``, ``x2hat_offset`` (observer
  initial error: ``x1hat(0) = q(0) + x1hat_offset``), ``ahat``, ``etahat``, ``Thetahat``;
* ``[controller]``, ``[observer_gains]``, ``[force]``, ``[reference]``, ``[plant]``: the
  parameter blocks of :mod:`workbench.closed_loop` (``observer_gains`` is the block
  ``observer``);
* ``[solver]``: ``abstol``, ``reltol``, ``max_num_steps`` (CVODES, BDF);

or, for a comparison, ``compare = ["scenario-a", "scenario-b"]`` (section 5.7).
``extends = "name"`` starts from another scenario (looked up beside the file, then in
:data:`SCENARIO_DIR`) and overrides table entries;
files whose name starts with ``_`` are bases only and are not listed. A child that changes
``observer`` does not inherit the base's ``[observer_gains]``.
"""
from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

from .errors import WorkbenchError

__all__ = [
    "SCENARIO_DIR",
    "list_scenarios",
    "scenario_path",
    "load_scenario",
    "merge",
    "validate",
    "PARAM_TABLES",
    "check_params",
]

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "derivations" / "khan2015" / "scenarios"

#: scenario table -> closed-loop parameter block
PARAM_TABLES = {
    "controller": "controller",
    "observer_gains": "observer",
    "force": "force",
    "reference": "reference",
    "plant": "plant",
}
TOP_KEYS = {"title", "description", "extends", "robot", "observer", "horizon", "grid_step", "compare"}
TABLES = set(PARAM_TABLES) | {"initial", "solver"}
INITIAL_KEYS = {"q", "qd", "x1hat_offset", "x2hat_offset", "ahat", "etahat", "Thetahat"}
SOLVER_KEYS = {"abstol", "reltol", "max_num_steps"}

#: gains that must be > 0 (block, name); ">= 0" ones listed separately
POSITIVE = {
    "controller": ("K", "Lambda", "delta", "gamma_a", "gamma_eta", "Gamma"),
    "observer": ("L1", "L3", "L4", "lambda", "lambda_max", "varsigma", "alpha1", "alpha2", "eps"),
}
NONNEGATIVE = {"controller": ("sigma",), "observer": ("L2",), "force": ("t_on",)}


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


def merge(base, over):
    """Recursive dict merge: tables merge, other values of ``over`` replace."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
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
    if data.get("kind") == "sync":  # chapter 6 scenarios: checked and run by workbench.sync_sim
        return dict(data, name=path.stem, path=str(path))
    unknown = set(data) - TOP_KEYS - TABLES
    if unknown:
        raise WorkbenchError(f"scenario {path.stem}: unknown key(s) {', '.join(sorted(unknown))}")
    if "extends" in data:
        parent = data["extends"]
        if not isinstance(parent, str):
            raise WorkbenchError(f"scenario {path.stem}: 'extends' must be a scenario name")
        here = path.parent if (path.parent / f"{parent}.toml").is_file() else None
        base = load_scenario(parent, here, seen)
        base.pop("title", None)
        base.pop("description", None)
        if "observer" in data and data["observer"] != base.get("observer"):
            base.pop("observer_gains", None)  # gains of another observer kind do not carry over
        data = merge(base, {k: v for k, v in data.items() if k != "extends"})
    data["name"] = path.stem
    data["path"] = str(path)
    return data


def _num(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise WorkbenchError(f"{name} must be a finite number, got {v!r}")
    return float(v)


def validate(sc):
    """Check a loaded (and overridden) scenario's top-level values and tables; return it.

    Sizes and positivity of parameter blocks are checked against the closed loop by
    :func:`check_params` once the robot is known.
    """
    name = sc.get("name", "scenario")
    unknown = set(sc) - TOP_KEYS - TABLES - {"name", "path"}
    if unknown:
        raise WorkbenchError(f"scenario {name}: unknown key(s) {', '.join(sorted(unknown))}")
    if "compare" in sc:
        c = sc["compare"]
        if not isinstance(c, list) or len(c) < 2 or not all(isinstance(s, str) for s in c):
            raise WorkbenchError(f"scenario {name}: 'compare' must list at least two scenario names")
        return sc
    for key in ("robot", "observer", "horizon", "grid_step"):
        if key not in sc:
            raise WorkbenchError(f"scenario {name}: missing key '{key}'")
    for t in TABLES:
        if t in sc and not isinstance(sc[t], dict):
            raise WorkbenchError(f"scenario {name}: '{t}' must be a table")
    h = _num(f"scenario {name}: horizon", sc["horizon"])
    dt = _num(f"scenario {name}: grid_step", sc["grid_step"])
    if h <= 0:
        raise WorkbenchError(f"scenario {name}: horizon must be > 0, got {h}")
    if not 0 < dt <= h:
        raise WorkbenchError(f"scenario {name}: grid_step must be in (0, horizon], got {dt}")
    if h / dt > 2_000_000:
        raise WorkbenchError(f"scenario {name}: output grid of {h / dt:.0f} points is too dense")
    bad = set(sc.get("initial", {})) - INITIAL_KEYS
    if bad:
        raise WorkbenchError(f"scenario {name}: unknown [initial] key(s) {', '.join(sorted(bad))}")
    solver = sc.get("solver", {})
    bad = set(solver) - SOLVER_KEYS
    if bad:
        raise WorkbenchError(f"scenario {name}: unknown [solver] key(s) {', '.join(sorted(bad))}")
    for k in ("abstol", "reltol"):
        if k in solver and _num(f"scenario {name}: solver.{k}", solver[k]) <= 0:
            raise WorkbenchError(f"scenario {name}: solver.{k} must be > 0, got {solver[k]}")
    if "max_num_steps" in solver:
        v = solver["max_num_steps"]
        if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
            raise WorkbenchError(f"scenario {name}: solver.max_num_steps must be a positive integer, got {v!r}")
    return sc


def check_params(name, values):
    """Positivity of the gains in ``{block: {name: list}}`` (resolved parameters)."""
    for block, names in POSITIVE.items():
        for k in names:
            v = values.get(block, {}).get(k)
            if v is not None and not all(x > 0 for x in v):
                raise WorkbenchError(f"scenario {name}: {block}.{k} must be > 0, got {_fmt(v)}")
    for block, names in NONNEGATIVE.items():
        for k in names:
            v = values.get(block, {}).get(k)
            if v is not None and not all(x >= 0 for x in v):
                raise WorkbenchError(f"scenario {name}: {block}.{k} must be >= 0, got {_fmt(v)}")


def _fmt(v):
    return v[0] if len(v) == 1 else v
