"""The chapter-6 synchronization scenario files (``kind = "sync"`` TOML): reading, checking, overrides.

The keys and tables are described in :mod:`.sync_sim` (the scenarios' runner).
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

from workbench.errors import WorkbenchError
from workbench.loop import scenarios as scn

__all__ = ["TOP_KEYS", "TABLES", "PARAM_TABLES", "INITIAL_KEYS", "DEFAULT_SOLVER", "POSITIVE", "NONNEGATIVE", "check_params",
           "list_sync_scenarios", "is_sync_scenario", "load_sync_scenario", "validate", "resolve"]

TOP_KEYS = {"kind", "runner", "title", "description", "robot", "arms", "loop", "observer_form", "jacobian", "newton",
            "horizon", "grid_step", "compare_loops"}
TABLES = {"coupling", "initial", "controller", "observer_gains", "force", "reference", "plant", "solver"}
PARAM_TABLES = {"controller": "controller", "observer_gains": "observer", "force": "force", "reference": "reference",
                "plant": "plant"}
#: The solver table of a scenario: its keys and their defaults (CVODES).
DEFAULT_SOLVER = {"abstol": 1e-9, "reltol": 1e-7, "max_num_steps": 500000}
INITIAL_KEYS = {"q", "qd", "q1", "x1hat_offset", "x2hat_offset", "ahat", "etahat", "Thetahat"}

#: gains that must be > 0 / >= 0 (block, name)
POSITIVE = {
    "controller": ("K", "Lambda", "delta", "gamma_a", "gamma_eta", "Gamma"),
    "observer": ("L1", "L3", "L4", "lambda", "lambda_max", "varsigma"),
}
NONNEGATIVE = {"controller": ("sigma",), "observer": ("L2",), "force": ("t_on",)}


def check_params(name, values):
    """Positivity of the gains in ``{block: {name: list}}`` (resolved parameters)."""
    for table, want, ok in ((POSITIVE, "> 0", lambda x: x > 0), (NONNEGATIVE, ">= 0", lambda x: x >= 0)):
        for block, names in table.items():
            for k in names:
                v = values.get(block, {}).get(k)
                if v is not None and not all(ok(x) for x in v):
                    raise WorkbenchError(f"scenario {name}: {block}.{k} must be {want}, got {v[0] if len(v) == 1 else v}")


def _read(path):
    try:
        return tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise WorkbenchError(f"malformed scenario file {Path(path).name}: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise WorkbenchError(f"cannot read scenario file {path}: {exc}") from None


def list_sync_scenarios(directory=None):
    """Names of the ``kind = "sync"`` scenario files, sorted."""
    d = Path(directory) if directory else scn.SCENARIO_DIR
    return sorted(p.stem for p in d.glob("*.toml") if not p.name.startswith("_") and is_sync_scenario(p))


def is_sync_scenario(name_or_path):
    """True if the scenario file says ``kind = "sync"`` (False if it does not exist or is not TOML)."""
    try:
        path = scn.scenario_path(name_or_path)
        return _read(path).get("kind") == "sync"
    except WorkbenchError:
        return False


def load_sync_scenario(name_or_path):
    """Read and check a sync scenario; return a dict with ``name`` and ``path``."""
    path = scn.scenario_path(name_or_path)
    data = _read(path)
    if data.get("kind") != "sync":
        raise WorkbenchError(f"scenario {path.stem} is not a synchronization scenario (kind = \"sync\")")
    data["name"] = path.stem
    data["path"] = str(path)
    return validate(data)


def validate(sc):
    """Check the top-level values and tables of a sync scenario (after overrides)."""
    name = sc.get("name", "scenario")
    unknown = set(sc) - TOP_KEYS - TABLES - {"name", "path"}
    if unknown:
        raise WorkbenchError(f"scenario {name}: unknown key(s) {', '.join(sorted(unknown))}")
    for key in ("robot", "arms", "horizon", "grid_step"):
        if key not in sc:
            raise WorkbenchError(f"scenario {name}: missing key '{key}'")
    for t in TABLES:
        if t in sc and not isinstance(sc[t], dict):
            raise WorkbenchError(f"scenario {name}: '{t}' must be a table")
    p = sc["arms"]
    if isinstance(p, bool) or not isinstance(p, int) or p < 2:
        raise WorkbenchError(f"scenario {name}: arms must be an integer >= 2, got {p!r}")
    h, dt = sc["horizon"], sc["grid_step"]
    for k, v in (("horizon", h), ("grid_step", dt)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise WorkbenchError(f"scenario {name}: {k} must be a positive number, got {v!r}")
    if dt > h or h / dt > 2_000_000:
        raise WorkbenchError(f"scenario {name}: grid_step must be in (0, horizon] and give at most 2e6 points")
    from .sync import LOOPS, OBSERVER_FORMS

    if sc.get("loop", "exact") not in LOOPS:
        raise WorkbenchError(f"scenario {name}: loop must be one of {', '.join(LOOPS)}, got {sc.get('loop')!r}")
    if sc.get("observer_form", "6.50") not in OBSERVER_FORMS:
        raise WorkbenchError(f"scenario {name}: observer_form must be one of {', '.join(OBSERVER_FORMS)}")
    if sc.get("jacobian", "block") not in ("block", "exact"):
        raise WorkbenchError(f"scenario {name}: jacobian must be 'block' or 'exact'")
    if not isinstance(sc.get("compare_loops", False), bool):
        raise WorkbenchError(f"scenario {name}: compare_loops must be true or false")
    nw = sc.get("newton", 5)
    if isinstance(nw, bool) or not isinstance(nw, int) or nw < 1:
        raise WorkbenchError(f"scenario {name}: newton must be a positive integer, got {nw!r}")
    bad = set(sc.get("initial", {})) - INITIAL_KEYS
    if bad:
        raise WorkbenchError(f"scenario {name}: unknown [initial] key(s) {', '.join(sorted(bad))}")
    solver = sc.get("solver", {})
    bad = set(solver) - set(DEFAULT_SOLVER)
    if bad:
        raise WorkbenchError(f"scenario {name}: unknown [solver] key(s) {', '.join(sorted(bad))}")
    for k in ("abstol", "reltol"):
        v = solver.get(k, 1.0)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
            raise WorkbenchError(f"scenario {name}: solver.{k} must be > 0, got {v!r}")
    return sc


def resolve(sc, overrides):
    """The scenario ``sc`` with top-level ``overrides`` (``arms``, alias ``robots`` or ``p``) merged in and checked again."""
    over = {}
    for k, v in overrides.items():
        if v is None:
            continue
        over["arms" if k in ("robots", "p") else k] = v
    return validate(scn.merge(sc, over)) if over else sc
