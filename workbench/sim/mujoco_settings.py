"""The ``[plant]`` and ``[mujoco]`` tables of a design: plant kinds, MuJoCo options, their validation
and a run's resolved options (what they mean: :mod:`workbench.sim.mujoco_plant`). Needs neither
MuJoCo nor the sampled-data loop, so designs and scenarios validate with it alone."""
from __future__ import annotations

import math

import numpy as np

from ..errors import WorkbenchError

__all__ = ["KINDS", "KEYS", "INTEGRATORS", "table_errors", "plant_kind", "resolve_options"]

KINDS = ("model", "mujoco")
KEYS = ("timestep", "integrator", "armature", "damping", "frictionloss")
INTEGRATORS = {"euler": "mjINT_EULER", "rk4": "mjINT_RK4", "implicit": "mjINT_IMPLICIT", "implicitfast": "mjINT_IMPLICITFAST"}


def _number(v):
    return not isinstance(v, bool) and isinstance(v, (int, float, np.integer, np.floating)) and math.isfinite(float(v))


def table_errors(tab, nv=None):
    """The problems of a ``mujoco`` table (None is fine), as a list of strings."""
    if tab is None:
        return []
    if not isinstance(tab, dict):
        return ["[mujoco] must be a table"]
    errors = []
    bad = set(tab) - set(KEYS)
    if bad:
        errors.append(f"unknown [mujoco] key(s) {', '.join(sorted(bad))} (known: {', '.join(KEYS)})")
    if "timestep" in tab and not (_number(tab["timestep"]) and float(tab["timestep"]) > 0):
        errors.append(f"mujoco.timestep must be > 0 and finite (s), got {tab['timestep']!r}")
    if "integrator" in tab and str(tab["integrator"]).lower() not in INTEGRATORS:
        errors.append(f"mujoco.integrator must be one of Euler, RK4, implicit, implicitfast, got {tab['integrator']!r}")
    for k in ("armature", "damping", "frictionloss"):
        if k in tab:
            v = np.ravel(np.asarray(tab[k], dtype=object))
            if v.size == 0 or not all(_number(x) and float(x) >= 0 for x in v):
                errors.append(f"mujoco.{k} must be >= 0 (a scalar or one per joint), got {tab[k]!r}")
            elif nv is not None and v.size not in (1, nv):
                errors.append(f"mujoco.{k} must be a scalar or have {nv} entries (one per joint), got {v.size}")
    return errors


def plant_kind(design, ov):
    """``(kind, mujoco table)`` of a run: pops ``mujoco`` and a plant kind (``plant="mujoco"`` or
    ``plant={"kind": ...}``) from the overrides ``ov``, over the design's ``plant`` and ``mujoco``."""
    kind = getattr(design, "plant", None) or "model"
    pl = ov.get("plant")
    if isinstance(pl, str):
        kind = ov.pop("plant")
    elif isinstance(pl, dict) and "kind" in pl:
        pl = dict(pl)
        kind = pl.pop("kind")
        if pl:
            ov["plant"] = pl
        else:
            ov.pop("plant")
    if kind not in KINDS:
        raise WorkbenchError(f"design {design.name}: plant kind must be one of {', '.join(KINDS)}, got {kind!r}")
    tab = dict(getattr(design, "mujoco", None) or {})
    over = ov.pop("mujoco", None)
    if over is not None and not isinstance(over, dict):
        raise WorkbenchError(f"design {design.name}: mujoco= must be a dict of options, got {over!r}")
    tab.update(over or {})
    errors = table_errors(tab, design.robot.nv)
    if errors:
        raise WorkbenchError(f"design {design.name}: " + "; ".join(errors))
    if tab and kind != "mujoco":
        raise WorkbenchError(f"design {design.name}: mujoco options are for plant 'mujoco', not {kind!r}")
    return kind, tab


def resolve_options(design, tab, s):
    """The run's MuJoCo options (defaults filled in), with ``substeps`` = physics steps per sample."""
    nv, dt = design.robot.nv, s["dt"]
    out = {"timestep": min(1e-3, dt / 2), "integrator": "implicitfast", "armature": 0.0, "damping": 0.0, "frictionloss": 0.0}
    out.update(tab)
    out["timestep"] = float(out["timestep"])
    out["integrator"] = next(k for k in ("Euler", "RK4", "implicit", "implicitfast") if k.lower() == str(out["integrator"]).lower())
    for k in ("armature", "damping", "frictionloss"):
        out[k] = np.broadcast_to(np.atleast_1d(np.asarray(out[k], dtype=float)).ravel(), (nv,)).copy()
    n = round(dt / out["timestep"])
    if n < 1 or abs(n * out["timestep"] - dt) > 1e-9 * dt:
        raise WorkbenchError(f"design {design.name}: the control period {dt:.9g} s ({s['rate']:g} Hz) is not a whole number of "
                             f"MuJoCo steps of {out['timestep']:.9g} s (ratio {dt / out['timestep']:.6g})")
    out["substeps"] = int(n)
    return out
