"""The sampled-data tables ``[sampling]``, ``[sensor]``, ``[actuator]`` and ``[limits]``: their keys
and defaults, their validation, and a run's resolved settings (what each key means:
:mod:`workbench.sim.sampled`; ``[limits]``, the safety layer inside ``controller_step``:
:mod:`workbench.codegen.limits`)."""
from __future__ import annotations

import math

import numpy as np

from ..codegen.discrete import DEFAULT_METHOD
from ..codegen.limits import LIMIT_KEYS, limits_errors, merge_limits, resolve_limits, target_rate
from ..errors import WorkbenchError

__all__ = ["KEYS", "TABLES", "DEFAULTS", "PLANT_SOLVERS", "SETTING_TARGETS", "settings_given", "table_errors",
           "resolve_settings", "settings_record", "setting_layout", "settings_tables"]

#: The sampled-data tables and their keys.
KEYS = {
    "sampling": ("rate", "dt", "method", "substeps", "delay", "plant_solver", "plant_substeps"),
    "sensor": ("encoder_counts", "linear_resolution", "noise_std", "velocity_noise_std", "seed"),
    "actuator": ("u_max", "rate_limit"),
    "limits": LIMIT_KEYS,
}
TABLES = tuple(KEYS)
#: The defaults: ``method`` is :data:`workbench.codegen.discrete.DEFAULT_METHOD` (the one step method of
#: discretize, codegen and rate limits); ``plant_solver`` the compiled loop, ``"dopri5"`` (the CVODES
#: plant, ``"adams"`` or ``"bdf"``, is an option: :mod:`workbench.sim.sampled`, "Accuracy").
DEFAULTS = {"rate": 1000.0, "method": DEFAULT_METHOD, "substeps": 1, "delay": 0, "plant_solver": "dopri5", "plant_substeps": 4,
            "encoder_counts": 0, "linear_resolution": 0.0, "noise_std": 0.0, "velocity_noise_std": 0.0, "seed": 0,
            "u_max": None, "rate_limit": None, "limits": None}
PLANT_SOLVERS = ("adams", "bdf", "rk4", "dopri5")
#: The numeric settings a sweep may vary: ``"table.key"`` -> size (``"n"``: one per joint).
SETTING_TARGETS = {"sampling.rate": 1, "sampling.dt": 1, "sampling.delay": 1, "sampling.substeps": 1,
                   "sensor.encoder_counts": 1, "sensor.linear_resolution": 1, "sensor.noise_std": 1,
                   "sensor.velocity_noise_std": 1, "sensor.seed": 1, "actuator.u_max": "n", "actuator.rate_limit": "n"}


def settings_given(*tables):
    """Whether any of the tables is given (not None)."""
    return any(t is not None for t in tables)


def _merge(base, over):
    """``over`` over ``base``, key by key; a ``rate`` given drops the base's ``dt`` and back."""
    if base is None and over is None:
        return None
    out = dict(base or {})
    over = dict(over or {})
    if "rate" in over:
        out.pop("dt", None)
    if "dt" in over:
        out.pop("rate", None)
    out.update(over)
    return out


def _number(v):
    return not isinstance(v, (bool, np.bool_)) and isinstance(v, (int, float, np.integer, np.floating))


def _whole(v):
    """``int(v)`` when ``v`` is a whole number (an int or an integral float), else None."""
    if not _number(v) or not math.isfinite(float(v)) or float(v) != math.floor(float(v)):
        return None
    return int(v)


def table_errors(tables, nv=None):
    """The problems of sampled-data tables ``{"sampling": {...}, "sensor": ..., "actuator": ...}``
    (absent or None tables are fine), as a list of strings."""
    errors = limits_errors(tables.get("limits"), nv)
    for name in TABLES:
        tab = tables.get(name)
        if tab is None or name == "limits":
            continue
        if not isinstance(tab, dict):
            errors.append(f"[{name}] must be a table")
            continue
        bad = set(tab) - set(KEYS[name])
        if bad:
            errors.append(f"unknown [{name}] key(s) {', '.join(sorted(bad))} (known: {', '.join(KEYS[name])})")
    s = tables.get("sampling") if isinstance(tables.get("sampling"), dict) else {}
    if "rate" in s and "dt" in s:
        errors.append("[sampling]: give rate or dt, not both")
    for k, what in (("rate", "sampling.rate (Hz)"), ("dt", "sampling.dt (s)")):
        if k in s:
            v = s[k]
            if not _number(v) or not math.isfinite(float(v)) or float(v) <= 0:
                errors.append(f"{what} must be > 0 and finite, got {v!r}")
    if "method" in s:
        from ..codegen.discrete import METHODS

        if s["method"] not in METHODS:
            errors.append(f"sampling.method must be one of {', '.join(METHODS)}, got {s['method']!r}")
    if "substeps" in s and (_whole(s["substeps"]) is None or s["substeps"] < 1):
        errors.append(f"sampling.substeps must be a whole number >= 1, got {s['substeps']!r}")
    if "delay" in s and (_whole(s["delay"]) is None or s["delay"] < 0):
        errors.append(f"sampling.delay must be a whole number of samples >= 0, got {s['delay']!r}")
    if "plant_substeps" in s and (_whole(s["plant_substeps"]) is None or s["plant_substeps"] < 1):
        errors.append(f"sampling.plant_substeps must be a whole number >= 1, got {s['plant_substeps']!r}")
    if "plant_solver" in s and s["plant_solver"] not in PLANT_SOLVERS:
        errors.append(f"sampling.plant_solver must be one of {', '.join(PLANT_SOLVERS)}, got {s['plant_solver']!r}")
    se = tables.get("sensor") if isinstance(tables.get("sensor"), dict) else {}
    for k in ("encoder_counts", "seed"):
        if k in se and (_whole(se[k]) is None or se[k] < 0):
            errors.append(f"sensor.{k} must be a whole number >= 0, got {se[k]!r}")
    for k in ("linear_resolution", "noise_std", "velocity_noise_std"):
        if k in se and (not _number(se[k]) or not math.isfinite(float(se[k])) or float(se[k]) < 0):
            errors.append(f"sensor.{k} must be >= 0 and finite, got {se[k]!r}")
    a = tables.get("actuator") if isinstance(tables.get("actuator"), dict) else {}
    for k in ("u_max", "rate_limit"):
        if a.get(k) is None:
            continue
        v = a[k]
        vals = v if isinstance(v, (list, tuple, np.ndarray)) else [v]
        if not all(_number(x) and math.isfinite(float(x)) for x in np.ravel(vals)) or np.size(vals) == 0:
            errors.append(f"actuator.{k} must be a finite number or one per joint, got {v!r}")
            continue
        if nv is not None and np.size(vals) not in (1, nv):
            errors.append(f"actuator.{k} must be a scalar or have {nv} entries (one per joint), got {np.size(vals)}")
        if k == "rate_limit" and np.any(np.asarray(vals, dtype=float) <= 0):
            errors.append(f"actuator.rate_limit must be > 0 (N m/s), got {v!r}")
    return errors


def resolve_settings(design, sampling=None, sensor=None, actuator=None, limits=None):
    """The run's sampled-data settings (the design's tables, then these over them, key by key;
    ``limits`` over ``design.limits``, a ``target`` replacing the design's table), or None for a
    continuous run. ``out["limits"]`` is the normalized limits table or None; a target's rate is
    the run's rate unless ``rate`` or ``dt`` is given (``out["target_rate"]``: the target's rate).
    Raises a one-line :class:`WorkbenchError` on bad input."""
    tabs = {name: _merge(getattr(design, name, None), over) for name, over in
            (("sampling", sampling), ("sensor", sensor), ("actuator", actuator))}
    tabs["limits"] = merge_limits(getattr(design, "limits", None), limits)
    if not settings_given(*tabs.values()):
        return None
    errors = table_errors(tabs, design.robot.nv)
    if errors:
        raise WorkbenchError(f"design {design.name}: " + "; ".join(errors))
    out = dict(DEFAULTS)
    for name, tab in tabs.items():
        if name != "limits":
            out.update(tab or {})
    out["limits"] = resolve_limits(tabs["limits"], design.robot.nv, where=f"design {design.name}: ")
    out["target_rate"] = target_rate(out["limits"])
    if "dt" in (tabs["sampling"] or {}):
        out["dt"] = float(out["dt"])
        out["rate"] = 1.0 / out["dt"]
    else:
        given = "rate" in (tabs["sampling"] or {})
        out["rate"] = float(out["rate"] if given or out["target_rate"] is None else out["target_rate"])
        out["dt"] = 1.0 / out["rate"]
    for k in ("substeps", "delay", "encoder_counts", "seed", "plant_substeps"):
        out[k] = int(out[k])
    for k in ("linear_resolution", "noise_std", "velocity_noise_std"):
        out[k] = float(out[k])
    nv = design.robot.nv
    for k in ("u_max", "rate_limit"):
        if out[k] is not None:
            out[k] = np.broadcast_to(np.atleast_1d(np.asarray(out[k], dtype=float)).ravel(), (nv,)).copy()
    if out["dt"] > design.horizon:
        raise WorkbenchError(f"design {design.name}: the sample period {out['dt']:g} s is longer than the horizon "
                             f"{design.horizon:g} s")
    if out["substeps"] != 1 and out["method"] != "rk4":
        raise WorkbenchError(f"design {design.name}: sampling.substeps is for method 'rk4', not {out['method']!r}")
    return out


def settings_record(s):
    """The settings as plain JSON values (``res.parameters`` / ``res.summary``)."""
    out = {}
    for k in ("rate", "dt", "method", "substeps", "delay", "plant_solver", "plant_substeps", "encoder_counts", "linear_resolution",
              "noise_std", "velocity_noise_std", "seed", "u_max", "rate_limit"):
        v = s[k]
        out[k] = None if v is None else ([float(x) for x in v] if isinstance(v, np.ndarray) else v)
    if s.get("limits") is not None:  # only with limits (a run without has the record it had)
        out["limits"] = dict(s["limits"])
    return out


def setting_layout(nv):
    """``[("table.key", size), ...]``: the settings a sweep may vary, in the order they are appended
    to a run's parameter vector (NaN: not varied)."""
    return [(k, nv if s == "n" else 1) for k, s in SETTING_TARGETS.items()]


def settings_tables(design, values):
    """Sampled-data tables from ``{"table.key": value or array}`` (a sweep row's varied settings)."""
    tabs = {}
    for key, v in values.items():
        table, name = key.split(".", 1)
        a = np.atleast_1d(np.asarray(v, dtype=float))
        val = float(a[0]) if a.size == 1 else [float(x) for x in a]
        if name in ("delay", "substeps", "encoder_counts", "seed") and _whole(val) is not None:
            val = int(val)
        tabs.setdefault(table, {})[name] = val
    return tabs
