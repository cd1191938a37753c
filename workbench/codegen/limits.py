r"""The safety layer of ``controller_step``: saturation, rate limit, NaN guard, ramp-in, gravity.

``discretize(design, method, limits={...})``, ``workbench codegen --limits ... --target ...``,
a ``[limits]`` table of a scenario or ``Design(limits=...)``, and ``wb.simulate(design,
limits={...})`` put it inside the step, so that the sampled-data runs (the workbench's plant,
the compiled loop, MuJoCo), the exported C and the FMU see what the robot sees.

Keys of a limits table (all optional; unknown keys are refused):

``torque``
    Per-joint saturation (N m): a positive number (every joint) or one per joint
    (``inf``: none on that joint). :math:`|\tau_i| \le` ``torque[i]``.
``torque_rate``
    Per-joint rate limit (N m/s), a positive number or one per joint:
    :math:`|\tau_{k,i} - \tau_{k-1,i}| \le` ``torque_rate[i]`` :math:`\Delta t` at every call
    (``dt`` is the step's input). The previous torque becomes part of ``z``: the entry
    ``safety.tau_prev`` (nv) at the end of ``z_layout``; it starts at zero (``z0``), so the
    first commands rise from zero at the rate limit.
``ramp``
    Seconds (>= 0; 0 = none): the command is scaled by :math:`\min(\max(t, 0)/\mathrm{ramp}, 1)`
    (``t`` the step's input).
``nan_guard``
    Bool, default ``True`` when any limit is given (``false``: a non-finite torque passes through
    the layer unchanged, saturation does not turn a NaN into a limit). When the law's torque is not finite
    (NaN or inf in any joint) the step outputs the *safe torque* -- the previous torque when
    ``torque_rate`` is given, else zero (with ``gravity = "robot"`` a zero command leaves the
    robot holding its own gravity; with ``"model"`` it is a zero joint torque) -- and when
    ``z_next`` is not finite it keeps ``z`` (a non-finite reading freezes the observer and the
    controller states instead of poisoning them). Either sets status bit 4.
``gravity``
    ``"model"`` (default): the command includes the law's gravity term. ``"robot"``: the
    command is the law's torque minus the design's model gravity :math:`g(\hat q)` at the
    configuration the law uses (the observer's estimate, else ``y``), for robots that add
    gravity themselves (libfranka, URScript ``direct_torque``).
``target``
    ``"franka" | "ur" | "generic"``: a robot profile (:mod:`workbench.codegen.targets`); the
    other keys override the profile's.

Order inside the step: the law's torque :math:`\tau_\ell` (minus :math:`g(\hat q)` with
``gravity = "robot"``) -> ramp -> saturation -> the NaN guard (a non-finite torque replaced by
the safe torque) -> the rate limit (last, so :math:`|\Delta\tau| \le r\Delta t` holds at every
sample, and saturation too: the previous torque is within it). The observer is fed the
torque the robot is expected to apply: the limited command (plus :math:`g(\hat q)` with
``gravity = "robot"``), held over the period (with limits, ``zoh`` holds it too).

With limits the step has a third output, ``status``, an integer-valued double, the bitwise OR
of :data:`STATUS_BITS`: 1 torque saturated (any joint), 2 rate limited (any joint), 4
non-finite guarded, 8 ramping (``t < ramp``)::

    controller_step(dt, t, y, yd, qr, qrd, qrdd, z, p) -> (tau, z_next, status)

Without limits (``None``, ``{}``, a ``generic`` target alone) the step is the plain one,
unchanged (same Function, same C).
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import WorkbenchError

__all__ = ["LIMIT_KEYS", "STATUS_BITS", "TAU_PREV", "LimitsWarning", "resolve_limits", "limits_errors", "merge_limits",
           "parse_limits_option", "apply_limits", "finite_expr", "target_rate", "status_counts", "header_lines",
           "deploy_with_status"]

#: The keys of a limits table.
LIMIT_KEYS = ("torque", "torque_rate", "ramp", "nan_guard", "gravity", "target")
#: ``status`` bits of a limited ``controller_step``.
STATUS_BITS = {"saturated": 1, "rate_limited": 2, "non_finite_guarded": 4, "ramping": 8}
#: The ``z_layout`` name of the previous torque (rate limit).
TAU_PREV = "safety.tau_prev"
_BIG = 1.7976931348623157e308  # DBL_MAX: |x| <= it is false for NaN and inf


class LimitsWarning(UserWarning):
    """A sampled-data run in which the safety layer acted (saturation, rate limit, NaN guard), or
    that runs a robot profile at another rate than its interface's."""


def _number(v):
    return not isinstance(v, (bool, np.bool_)) and isinstance(v, (int, float, np.integer, np.floating))


def _per_joint(key, v, nv, unit, errors):
    vals = list(np.ravel(v)) if isinstance(v, (list, tuple, np.ndarray)) else [v]
    if not vals or not all(_number(x) and not math.isnan(float(x)) for x in vals):
        errors.append(f"limits.{key} must be a positive number or one per joint ({unit}), got {v!r}")
        return None
    if nv is not None and len(vals) not in (1, nv):
        errors.append(f"limits.{key} must be a scalar or have {nv} entries (one per joint), got {len(vals)}")
        return None
    if any(float(x) <= 0 for x in vals):
        errors.append(f"limits.{key} must be > 0 ({unit}), got {v!r}")
        return None
    return [float(x) for x in vals] * (nv if len(vals) == 1 and nv is not None else 1)


def limits_errors(limits, nv=None):
    """The problems of a limits table (a list of strings; ``None`` is fine)."""
    errors = []
    _check(limits, nv, errors)
    return errors


def _check(limits, nv, errors, where=""):
    from .targets import TARGET_NAMES, target_profile

    if limits is None:
        return None
    if not isinstance(limits, dict):
        errors.append(f"[limits] must be a table, got {type(limits).__name__}")
        return None
    bad = sorted(set(limits) - set(LIMIT_KEYS))
    if bad:
        errors.append(f"unknown [limits] key(s) {', '.join(bad)} (known: {', '.join(LIMIT_KEYS)})")
    out = {"target": None, "torque": None, "torque_rate": None, "ramp": None, "nan_guard": None, "gravity": "model"}
    tgt = limits.get("target")
    if tgt is not None:
        if tgt not in TARGET_NAMES:
            errors.append(f"unknown target {tgt!r}; known: {', '.join(TARGET_NAMES)}")
        else:
            prof = target_profile(tgt)
            out.update(target=tgt, gravity=prof["gravity"])
            for k in ("torque", "torque_rate"):
                if prof[k] is not None and k not in limits:
                    n = len(np.ravel(prof[k]))
                    if nv is not None and n not in (1, nv):
                        errors.append(f"target {tgt}: its {k} limits are for {n} joints ({prof['robot']}), the robot has "
                                      f"{nv}: give limits.{k} for it")
                    else:
                        out[k] = _per_joint(k, prof[k], nv, "", errors)
    for k, unit in (("torque", "N m"), ("torque_rate", "N m/s")):
        if limits.get(k) is not None:
            out[k] = _per_joint(k, limits[k], nv, unit, errors)
    if limits.get("ramp") is not None:
        r = limits["ramp"]
        if not _number(r) or not math.isfinite(float(r)) or float(r) < 0:
            errors.append(f"limits.ramp must be a number of seconds >= 0, got {r!r}")
        elif float(r) > 0:
            out["ramp"] = float(r)
    if "nan_guard" in limits:
        if not isinstance(limits["nan_guard"], (bool, np.bool_)):
            errors.append(f"limits.nan_guard must be true or false, got {limits['nan_guard']!r}")
        else:
            out["nan_guard"] = bool(limits["nan_guard"])
    if "gravity" in limits:
        if limits["gravity"] not in ("model", "robot"):
            errors.append(f"limits.gravity must be \"model\" or \"robot\", got {limits['gravity']!r}")
        else:
            out["gravity"] = limits["gravity"]
    return out


def resolve_limits(limits, nv, *, target=None, where=""):
    """The normalized limits table, or ``None`` when no limit is given (module docstring).

    Parameters
    ----------
    limits : dict or None
        A limits table (keys :data:`LIMIT_KEYS`).
    nv : int
        The robot's joints (per-joint lists are checked against it; scalars broadcast).
    target : str, optional
        A robot profile, as ``limits["target"]`` (the table's own ``target`` wins).
    where : str
        Prefix of the error message (``"design ur5: "``).

    Returns
    -------
    dict or None
        ``{"target", "torque", "torque_rate", "ramp", "nan_guard", "gravity"}`` (per-joint lists of
        nv floats or None; ``nan_guard`` a bool), or None.

    Raises
    ------
    WorkbenchError
        Every problem in one line: an unknown key or target, a wrong length or sign.
    """
    if target is not None:
        limits = dict(limits or {})
        limits.setdefault("target", target)
    errors = []
    out = _check(limits, nv, errors)
    if errors:
        raise WorkbenchError(where + "; ".join(errors))
    if out is None:
        return None
    active = out["torque"] is not None or out["torque_rate"] is not None or out["ramp"] is not None \
        or out["gravity"] == "robot"
    if out["nan_guard"] is None:
        out["nan_guard"] = active
    if not active and not out["nan_guard"]:
        return None
    return out


def merge_limits(base, over):
    """``over`` over ``base`` key by key (a ``target`` given in ``over`` replaces the base's whole table)."""
    if base is None and over is None:
        return None
    if over is not None and not isinstance(over, dict):
        return over  # refused by the check
    if over and "target" in over:
        return dict(over)
    out = dict(base or {}) if isinstance(base, dict) else {}
    out.update(over or {})
    return out


def parse_limits_option(text, target=None):
    """A limits table from the CLI's ``--limits`` (an inline TOML table's body, ``"torque = 50,
    torque_rate = 1000"``, or a TOML file: its ``[limits]`` table or its top-level keys) and
    ``--target``; ``None`` when neither is given."""
    import tomllib
    from pathlib import Path

    out = None
    if text is not None:
        p = Path(text)
        try:
            if p.suffix == ".toml" and p.is_file():
                data = tomllib.loads(p.read_text())
                out = data["limits"] if isinstance(data.get("limits"), dict) else data
            else:
                body = str(text).strip()
                if body.startswith("{"):
                    body = body[1:-1] if body.endswith("}") else body[1:]
                out = tomllib.loads(f"limits = {{{body}}}")["limits"]
        except (tomllib.TOMLDecodeError, OSError, UnicodeDecodeError) as exc:
            msg = " ".join(str(exc).split())
            raise WorkbenchError(f"--limits must be a TOML table body like 'torque = 50, torque_rate = 1000' or a "
                                 f".toml file, got {text!r} ({msg})") from None
    if target is not None:
        out = dict(out or {})
        out["target"] = target
    return out


def target_rate(lim):
    """The sample rate (Hz) of a normalized limits table's target, or ``None``."""
    if not lim or not lim.get("target"):
        return None
    from .targets import TARGETS

    return TARGETS[lim["target"]]["rate"]


# ---------------------------------------------------------------------------
def finite_expr(v):
    """An SX 0/1: every entry of ``v`` is finite (``|v_i| <= DBL_MAX``, false for NaN and inf)."""
    import casadi as ca

    n = v.numel()
    if n == 0:
        return ca.SX(1)
    ok = ca.fabs(v[0]) <= _BIG
    for i in range(1, n):
        ok = ca.logic_and(ok, ca.fabs(v[i]) <= _BIG)
    return ok


def _clip(x, lo, hi):
    """``x`` clipped to ``[lo, hi]`` by comparisons: a NaN passes through (``fmin``/``fmax`` would turn
    it into a limit, a full torque, when the NaN guard is off)."""
    import casadi as ca

    return ca.if_else(x > hi, hi, ca.if_else(x < lo, lo, x))


def _any(conds):
    import casadi as ca

    out = ca.SX(0)
    for c in conds:
        out = ca.logic_or(out, c)
    return out


def apply_limits(lim, *, dt, t, tau, tau_prev, g_hat):
    r"""The limited command of a law's torque (module docstring, "Order inside the step").

    Parameters
    ----------
    lim : dict
        A normalized table (:func:`resolve_limits`).
    dt, t : casadi.SX
        The step's inputs.
    tau : casadi.SX
        The law's torque (nv), gravity included.
    tau_prev : casadi.SX or None
        The previous command (``z``'s ``safety.tau_prev``) when rate limited.
    g_hat : casadi.SX or None
        :math:`g(\hat q)` (``gravity = "robot"``).

    Returns
    -------
    (tau_cmd, flags)
        The command and ``{"saturated", "rate_limited", "guard_ok", "ramping"}`` (SX 0/1).
    """
    import casadi as ca

    nv = tau.numel()
    cmd = tau - g_hat if g_hat is not None else tau
    ok = finite_expr(cmd) if lim["nan_guard"] else ca.SX(1)
    flags = {"saturated": ca.SX(0), "rate_limited": ca.SX(0), "guard_ok": ok, "ramping": ca.SX(0)}
    if lim["ramp"] is not None:
        flags["ramping"] = t < lim["ramp"]
        cmd = cmd * ca.fmin(ca.fmax(t / lim["ramp"], 0.0), 1.0)
    if lim["torque"] is not None:
        parts, over = [], []
        for i in range(nv):
            L = lim["torque"][i]
            if math.isfinite(L):
                over.append(ca.fabs(cmd[i]) > L)
                parts.append(_clip(cmd[i], -L, L))
            else:
                parts.append(cmd[i])
        cmd = ca.vertcat(*parts)
        flags["saturated"] = ca.logic_and(ok, _any(over))
    if lim["nan_guard"]:
        safe = tau_prev if tau_prev is not None else ca.SX.zeros(nv)
        cmd = ca.if_else(ok, cmd, safe)
    if tau_prev is not None:
        parts, over = [], []
        for i in range(nv):
            r = lim["torque_rate"][i]
            if math.isfinite(r):
                lo, hi = tau_prev[i] - r * dt, tau_prev[i] + r * dt
                over.append(ca.logic_or(cmd[i] < lo, cmd[i] > hi))
                parts.append(_clip(cmd[i], lo, hi))
            else:
                parts.append(cmd[i])
        cmd = ca.vertcat(*parts)
        flags["rate_limited"] = _any(over)
    return cmd, flags


def status_counts(status, ts=None):
    """``{bit name: samples with it set}`` (and ``"first_<name>"``: the first such time when ``ts``
    is given) of an array of ``status`` values (NaN rows ignored)."""
    st = np.asarray(status, dtype=float).ravel()
    ok = np.isfinite(st)
    bits = st[ok].astype(np.int64)
    out = {}
    for name, b in STATUS_BITS.items():
        hit = (bits & b) != 0
        out[name] = int(hit.sum())
        if ts is not None:
            tk = np.asarray(ts, dtype=float)[ok][hit]
            out[f"first_{name}"] = float(tk[0]) if tk.size else None
    return out


# ---------------------------------------------------------------------------
# the bundle: controller_step.h and deploy.c with limits
def header_lines(lim):
    """The lines of ``controller_step.h`` on a step's safety layer (a normalized table)."""
    def v(x):
        return "none" if x is None else ("[" + ", ".join(f"{a:g}" for a in x) + "]" if isinstance(x, list) else f"{x:g}")

    bits = ", ".join(f"{b} {k.replace('_', ' ')}" for k, b in STATUS_BITS.items())
    return [
        " *",
        " * Safety layer (workbench.codegen.limits)" + (f", target {lim['target']}" if lim["target"] else "") + ":",
        f" *   torque {v(lim['torque'])} N m; torque_rate {v(lim['torque_rate'])} N m/s"
        + (" (the previous torque is z's safety.tau_prev)" if lim["torque_rate"] else "")
        + f"; ramp {v(lim['ramp'])} s; nan_guard {'on' if lim['nan_guard'] else 'off'}; gravity {lim['gravity']}"
        + (" (tau excludes the model's g(qhat): the robot adds its own)" if lim["gravity"] == "robot" else ""),
        f" *   status (a double holding an integer): the OR of {bits}",
    ]


#: The edits of ``deploy.c``'s loop for a step with limits (its third output, ``status``); a step
#: without limits keeps the loop it had, byte for byte.
_STATUS_EDITS = (
    ("controller_step_n_out() != 2", "controller_step_n_out() != 3"),
    ("p[NP1], tau[NV];\n", "p[NP1], tau[NV], status = 0;\n    long limited = 0;\n"),
    ("res[0] = tau; res[1] = z_next;\n", "res[0] = tau; res[1] = z_next; res[2] = &status; /* the safety layer's bits */\n"),
    ("        if (!all_finite(tau, NV)", "        if (status != 0.0) ++limited;\n        if (!all_finite(tau, NV)"),
    ("    if (realtime) printf(\"overruns", "    printf(\"safety layer: status != 0 at %ld of %ld calls\\n\", limited, calls);\n"
     "    if (realtime) printf(\"overruns"),
)


def deploy_with_status(body):
    """``deploy.c``'s loop (:func:`workbench.codegen.step.deploy_c`) reading the third output, ``status``."""
    for old, new in _STATUS_EDITS:
        if body.count(old) != 1:
            raise WorkbenchError(f"internal: deploy.c's loop has no single {old.strip()!r}")
        body = body.replace(old, new)
    return body
