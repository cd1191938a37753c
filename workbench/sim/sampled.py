r"""Sampled-data simulation: the controller at a fixed rate on a continuous plant.

``wb.simulate(design, sampling={...}, sensor={...}, actuator={...})`` (any of the three
tables given, or the design's / scenario's ``[sampling]``, ``[sensor]``, ``[actuator]``)
runs the loop a robot runs::

    t_k = k dt,  k = 0, 1, ..., K - 1  (t_k < horizon)
    y_k      = Q(q(t_k)) + v_k,     yd_k = qd(t_k) + w_k          (sensor)
    tau_c_k, z_{k+1} = controller_step(dt, t_k, y_k, yd_k, qr(t_k), qrd(t_k), qrdd(t_k), z_k, p)
    tau_k    = A(tau_c_{k-d})   (tau_c_0 while k < d)                (delay d, actuator A)
    plant    qdd = M_true^{-1}(q) [tau_k + tau_ext(t, q, qd) - h_true(q, qd)]  on [t_k, t_{k+1}]

``controller_step`` is :func:`workbench.discrete.discretize` of the design (``method``,
``substeps``), compiled to C (:func:`workbench.codegen.compiled`) and called through a
``casadi.FunctionBuffer`` on numpy buffers. The plant stays continuous: one plant-only ODE
Function (the design's true plant, its disturbance and parameters, the torque a parameter)
integrated by CVODES over every interval between consecutive event times (sample instants,
output grid points, the components' breaks) with the torque held. It is written in local
time :math:`\sigma \in [0, 1]`, :math:`t = t_0 + h\sigma`, so one integrator object serves
every interval; the integrator restarts at each sample (the torque jumps there).

Keys (defaults in brackets; every table optional, unknown keys refused):

``[sampling]``
    ``rate`` (Hz) [1000] or ``dt`` (s), not both; ``method`` ``"euler" | "rk4" | "zoh"``
    ["rk4"]; ``substeps`` (RK4 steps per period) [1]; ``delay`` (whole samples >= 0) [0];
    ``plant_solver`` ``"adams" | "bdf" | "rk4"`` ["adams"]: how the plant is integrated between
    events. ``"adams"`` and ``"bdf"`` are CVODES with the design's tolerances (the plant alone
    with a held torque is not stiff: the stiff parts of a loop, a high-gain observer, are in
    the discrete step; ``"bdf"``, with the exact Jacobian, is for a stiff plant). ``"rk4"`` is
    not CVODES: ``plant_substeps`` [4] fixed classic RK4 steps per interval, in one compiled
    call, with no error control (an opt-in for speed; check it against ``"adams"``).
    ``"dopri5"`` runs the whole loop (sensor, step, delay, actuator, plant) in one compiled C
    call, the plant integrated by Dormand-Prince 5(4) with error control to the design's
    tolerances (:mod:`workbench.sampled_loop`): the fast route for long runs and sweeps (on the
    UR5 example at 1 kHz, 5-10x faster than ``"adams"``, and within the tolerances of it).
    CVODES stays the default: CasADi's CVODES costs tens of microseconds per restart (every
    sample), which bounds a CVODES sampled run of the UR5 example at 1 kHz from below at about
    16x its continuous run (``bench/bench_sampled.py``).
``[sensor]``
    ``encoder_counts`` (per revolution, whole >= 0; 0 = no quantization) [0];
    ``linear_resolution`` (m, prismatic joints; 0 = none) [0]; ``noise_std`` (position
    noise, rad or m) [0]; ``velocity_noise_std`` (rad/s or m/s) [0]; ``seed`` [0].
``[actuator]``
    ``u_max`` (N m, a scalar or one per joint; ``<= 0``: no limit on that joint) [none;
    the design's ``saturation`` when it has one]; ``rate_limit`` (N m/s, a scalar or one per
    joint) [none].

**Quantization** ``Q``: a revolute (or continuous) joint angle is rounded to the nearest
multiple of :math:`2\pi/\mathrm{counts}` (a continuous joint's angle
:math:`\mathrm{atan2}(s, c)`, then measured as :math:`(\cos, \sin)` of the rounded angle);
a prismatic joint's position to the nearest multiple of ``linear_resolution`` (the
``encoder_counts`` are per revolution and say nothing about a linear encoder: without
``linear_resolution`` a prismatic joint is read exactly). **Noise**: ``v_k`` and ``w_k`` are
``noise_std`` and ``velocity_noise_std`` times standard normal draws of
``numpy.random.default_rng(seed)``: all position draws ``(K, nv)`` first, then all velocity
draws ``(K, nv)``, added after the quantization (so a noisy reading is not on the encoder
grid); the velocity is not quantized. **Delay**: with ``delay = d`` the torque computed at
:math:`t_k` is applied from :math:`t_{k+d}`; before the first one arrives, :math:`\tau_{c,0}`
is applied. **Actuator** ``A``: saturation ``|tau_i| <= u_max_i``, then the rate limit
:math:`|\tau_k - \tau_{k-1}| \le \mathrm{rate\_limit}\,\Delta t` per sample (the first
applied torque is not rate limited: the actuator starts at it).

Results: ``res.x`` holds the continuous signals on the output grid (``q, qd, qr, qrd, fext``,
the errors, as a continuous run; ``tau`` the torque actually applied and ``tau_c`` the
commanded one, held between samples; ``qhat, qdhat`` the estimates the controller used at the
last sample, held; the controller's states ``z_k`` held); the components' recorded signals
are not kept (they are the continuous law's). ``res.samples``: ``t`` (K), ``y`` (K x nq),
``yd`` (K x nv), ``tau`` (K x nv, applied), ``tau_c`` (K x nv, commanded), ``z`` (K x nz,
``z_k`` before the update). ``res.summary``: as a continuous run (``peak_abs_tau`` over the
applied samples, ``saturated_fraction`` the fraction of samples where the actuator changed the
command), plus ``status`` (``"ok"`` or ``"diverged at t = ... s: ..."``), ``sampling`` (the
settings), ``n_samples`` and ``warnings``.

A period at which :func:`workbench.rates.rate_limits` finds the discretized observer or the
sampled loop unstable gives a :class:`SampledDataWarning` naming the largest stable period
(the run goes on). A run that diverges -- CVODES fails, or a state or torque is non-finite
or beyond :data:`DIVERGED` -- stops there: the rest of ``res.x`` and ``res.samples`` is NaN
and ``summary["status"]`` says where and why.
"""
from __future__ import annotations

import math
import time
import warnings

import casadi as ca
import numpy as np

from ..errors import WorkbenchError

__all__ = ["SampledDataWarning", "TABLES", "KEYS", "DEFAULTS", "resolve_settings", "table_errors", "settings_given",
           "run_sampled", "SETTING_TARGETS", "DIVERGED", "apply_actuator", "held_signals", "actuator_limits", "sample_events", "Sensor",
           "compiled_step", "reference_function", "mapped", "stability_warnings", "Diverged"]

#: The sampled-data tables and their keys.
KEYS = {
    "sampling": ("rate", "dt", "method", "substeps", "delay", "plant_solver", "plant_substeps"),
    "sensor": ("encoder_counts", "linear_resolution", "noise_std", "velocity_noise_std", "seed"),
    "actuator": ("u_max", "rate_limit"),
}
TABLES = tuple(KEYS)
DEFAULTS = {"rate": 1000.0, "method": "rk4", "substeps": 1, "delay": 0, "plant_solver": "adams", "plant_substeps": 4,
            "encoder_counts": 0, "linear_resolution": 0.0, "noise_std": 0.0, "velocity_noise_std": 0.0, "seed": 0,
            "u_max": None, "rate_limit": None}
PLANT_SOLVERS = ("adams", "bdf", "rk4", "dopri5")
#: A run has diverged when a plant state, a controller state or a torque exceeds this (or is not finite).
DIVERGED = 1e10
#: Largest CVODES step count per interval between events.
MAX_STEPS_PER_INTERVAL = 20000
#: CVODES's first step in an interval, as a fraction of the interval.
STEP0 = 1e-3
#: The numeric settings a sweep may vary: ``"table.key"`` -> size (``"n"``: one per joint).
SETTING_TARGETS = {"sampling.rate": 1, "sampling.dt": 1, "sampling.delay": 1, "sampling.substeps": 1,
                   "sensor.encoder_counts": 1, "sensor.linear_resolution": 1, "sensor.noise_std": 1,
                   "sensor.velocity_noise_std": 1, "sensor.seed": 1, "actuator.u_max": "n", "actuator.rate_limit": "n"}


class SampledDataWarning(UserWarning):
    """A sample period at which the discretized observer or loop is unstable."""


# ---------------------------------------------------------------------------
# settings
# ---------------------------------------------------------------------------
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
    errors = []
    for name in TABLES:
        tab = tables.get(name)
        if tab is None:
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
        from ..discrete import METHODS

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


def resolve_settings(design, sampling=None, sensor=None, actuator=None):
    """The run's sampled-data settings (the design's tables, then these over them, key by key),
    or None for a continuous run. Raises a one-line :class:`WorkbenchError` on bad input."""
    tabs = {name: _merge(getattr(design, name, None), over) for name, over in
            (("sampling", sampling), ("sensor", sensor), ("actuator", actuator))}
    if not settings_given(*tabs.values()):
        return None
    errors = table_errors(tabs, design.robot.nv)
    if errors:
        raise WorkbenchError(f"design {design.name}: " + "; ".join(errors))
    out = dict(DEFAULTS)
    for tab in tabs.values():
        out.update(tab or {})
    if "dt" in (tabs["sampling"] or {}):
        out["dt"] = float(out["dt"])
        out["rate"] = 1.0 / out["dt"]
    else:
        out["rate"] = float(out["rate"])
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
    return out


# ---------------------------------------------------------------------------
# the plant alone and the compiled step (built once per closed loop)
# ---------------------------------------------------------------------------
def _held_torque():
    from ..components.base import Controller, Param

    return Controller("held_torque", lambda c: c.p["tau"], params={"tau": Param(0.0, size="n")},
                      doc="tau = the held torque (a parameter): the plant alone")


def plant_loop(design):
    """The design's plant alone: a closed loop whose controller is a parameter ``controller.tau``
    (the same builder, so the same true plant, disturbance and breaks as the design's loop)."""
    cl = design.closed_loop()
    if getattr(cl, "_sampled_plant_loop", None) is None:
        from ..closed_loop import build_closed_loop

        cl._sampled_plant_loop = build_closed_loop(
            design.robot, _held_torque(), reference=design.reference, disturbance=design.disturbance,
            saturation=False, uncertainty=design.uncertainty, payload=design.payload is not None)
    return cl._sampled_plant_loop


def plant_functions(pl):
    """``(f, J)``: the plant ODE in local time, ``f(s, x, P) = h xdot(t0 + h s, x, p)`` with
    ``P = [t0, h, p]`` (``p`` the plant loop's parameters), and ``J = df/dx``."""
    s, x, P = ca.SX.sym("s"), ca.SX.sym("x", pl.nx), ca.SX.sym("P", 2 + pl.np)
    t0, h = P[0], P[1]
    xd = h * pl.rhs(t0 + h * s, x, P[2:])
    f = ca.Function("sampled_plant", [s, x, P], [xd], ["t", "x", "p"], ["xdot"])
    J = ca.Function("sampled_plant_jac", [s, x, P], [ca.jacobian(xd, x)], ["t", "x", "p"], ["J"])
    return f, J


def _compiled_plant(cl, pl, plant_solver, backend):
    """The plant's right-hand side for CVODES: compiled C with its generated Jacobian
    (CasADi builds the Jacobian even for Adams with functional iteration)."""
    cache = cl.__dict__.setdefault("_sampled_plant_fn", {})
    key = backend
    if key not in cache:
        f, J = plant_functions(pl)
        fun, kind = f, "vm"
        if backend != "vm":
            try:
                from ..codegen import compiled

                fun = compiled(f)  # one library with the generated Jacobian (no Python callback in the loop)
                kind = "c"
            except (ImportError, WorkbenchError) as exc:
                warnings.warn(f"compiled backend unavailable ({exc}); using the CasADi VM", stacklevel=3)
        cache[key] = (fun, kind)
    return cache[key]


def _plant_integrator(cl, pl, solver, plant_solver, backend):
    from .integrate import cvodes_options

    fun, kind = _compiled_plant(cl, pl, plant_solver, backend)
    opts = cvodes_options(solver)
    opts["max_num_steps"] = min(int(opts["max_num_steps"]), MAX_STEPS_PER_INTERVAL)
    if plant_solver == "adams":
        opts["linear_multistep_method"] = "adams"
        opts["nonlinear_solver_iteration"] = "functional"
        opts.pop("newton_scheme", None)
    # the first step, in local time (a thousandth of the interval): CVODES's own estimate costs right-hand
    # side calls at every restart (measured on the UR5 example at 1 kHz: 13 calls an interval without, 10 with;
    # the step is error-controlled like any other)
    opts["step0"] = STEP0
    key = (plant_solver, backend, tuple(sorted(opts.items())))
    cache = cl.__dict__.setdefault("_sampled_integrators", {})
    if key not in cache:
        t, x, p = ca.MX.sym("t"), ca.MX.sym("x", pl.nx), ca.MX.sym("p", 2 + pl.np)
        cache[key] = ca.integrator("sampled_plant_interval", "cvodes", {"t": t, "x": x, "p": p, "ode": fun(t, x, p)},
                                   0.0, [1.0], opts)
    return cache[key], kind


def _plant_rk4(cl, pl, substeps, backend):
    """``plant_rk4(x0, p) -> xf``: ``substeps`` classic RK4 steps of the plant ODE in local time over one
    interval (``p = [t0, h, plant parameters]``), compiled; the fixed-step alternative to CVODES."""
    cache = cl.__dict__.setdefault("_sampled_plant_rk4", {})
    key = (substeps, backend)
    if key not in cache:
        f, _ = plant_functions(pl)
        x0, P = ca.SX.sym("x0", pl.nx), ca.SX.sym("p", 2 + pl.np)
        from ..discrete import rk4

        x = rk4(f, 0.0, x0, 1.0 / substeps, substeps, P)
        fun = ca.Function("sampled_plant_rk4", [x0, P], [x], ["x0", "p"], ["xf"])
        kind = "vm"
        if backend != "vm":
            try:
                from ..codegen import compiled

                fun, kind = compiled(fun, jacobian=False), "c"
            except (ImportError, WorkbenchError) as exc:
                warnings.warn(f"compiled backend unavailable ({exc}); using the CasADi VM", stacklevel=3)
        cache[key] = (fun, kind)
    return cache[key]


def _compiled_step(design, method, substeps, backend):
    cl = design.closed_loop()
    cache = cl.__dict__.setdefault("_sampled_steps", {})
    key = (method, substeps, backend)
    if key not in cache:
        step = design.discretize(method, substeps=substeps)
        fun = step.function
        if backend != "vm":
            try:
                from ..codegen import compiled

                fun = compiled(step.function, jacobian=False)
            except (ImportError, WorkbenchError):
                fun = step.function
        cache[key] = (step, fun)
    return cache[key]


def _reference_function(cl):
    """``reference(t, p) -> (qr, qrd, qrdd)`` of the closed loop (its outputs, pruned)."""
    if getattr(cl, "_sampled_reference", None) is None:
        sym = ca.SX if cl.outputs.is_a("SXFunction") else ca.MX
        t, x, p = sym.sym("t"), sym.sym("x", cl.nx), sym.sym("p", cl.np)
        outs = dict(zip(cl.outputs.name_out(), cl.outputs(t, x, p)))
        ref = [outs["qr"], outs["qrd"], outs["qrdd"]]
        if any(ca.depends_on(r, x) for r in ref):
            raise WorkbenchError("internal: the reference depends on the closed-loop state")
        cl._sampled_reference = ca.Function("sampled_reference", [t, p], ref, ["t", "p"], ["qr", "qrd", "qrdd"])
    return cl._sampled_reference


_MAPS = {}


def _mapped(fun, args, N):
    """``fun`` at ``N`` points: ``args`` are arrays (N, k) (per point) or 1-D (shared); returns
    the outputs as arrays (N, size). The mapped Function is built once per (function, N, shared
    inputs) and evaluated through a ``FunctionBuffer`` on the numpy arrays themselves (a C-ordered
    (N, k) array is the column-major k x N matrix the map reads; its dense outputs are written
    straight into (N, size) arrays): no DM conversion."""
    per = [i for i, a in enumerate(args) if np.ndim(a) == 2]
    shared = [i for i in range(len(args)) if i not in per]
    key = (id(fun), N, tuple(shared))
    if key not in _MAPS or _MAPS[key][0] is not fun:
        if len(_MAPS) > 64:
            _MAPS.clear()
        _MAPS[key] = (fun, fun.map(f"{fun.name()}_map", "serial", N, shared, []))
    F = _MAPS[key][1]
    ins = [np.ascontiguousarray(a, dtype=float) for a in args]
    dense = all(F.sparsity_in(i).is_dense() for i in range(F.n_in())) and all(
        F.sparsity_out(i).is_dense() for i in range(F.n_out()))
    if not dense:
        outs = F(*[ca.DM(a.T) if i in per else ca.DM(a) for i, a in enumerate(ins)])
        outs = outs if isinstance(outs, (list, tuple)) else [outs]
        return [np.ascontiguousarray(np.asarray(o, dtype=float).T.reshape(N, -1)) for o in outs]
    outs = [np.empty((N, F.size1_out(i) * F.size2_out(i) // N)) for i in range(F.n_out())]
    buf, run = F.buffer()
    for i, a in enumerate(ins):
        if a.size != F.nnz_in(i):
            raise WorkbenchError(f"internal: {fun.name()} input {i} has {a.size} values, the map expects {F.nnz_in(i)}")
        buf.set_arg(i, memoryview(a))
    for i, o in enumerate(outs):
        buf.set_res(i, memoryview(o))
    run()
    return outs


# ---------------------------------------------------------------------------
# stability warning
# ---------------------------------------------------------------------------
#: Reference samples of the limits behind the stability warning (``rate_limits(samples=...)``; the
#: warning is advice before the run, which reports its own divergence; 61 samples cost about 7 s
#: on a UR5 design, 21 a third of that).
WARNING_SAMPLES = 21


def _stability_warnings(design, cl, s):
    """Warning lines for a period at which the discretized observer or loop is unstable
    (:func:`workbench.rates.rate_limits`, cached per design and settings)."""
    cache = cl.__dict__.setdefault("_sampled_rate_limits", {})
    key = (s["method"], s["substeps"], s["delay"])
    if key not in cache:
        try:
            from ..rates import rate_limits
        except ImportError:
            cache[key] = None
        else:
            try:
                cache[key] = rate_limits(design, substeps=s["substeps"], samples=WARNING_SAMPLES, delay=s["delay"])
            except WorkbenchError as exc:
                cache[key] = f"sample-rate limits unavailable: {exc}"
    lim = cache[key]
    if lim is None:
        return []
    if isinstance(lim, str):
        return [lim]
    dt, m, out = s["dt"], s["method"], []
    for part, label in (("observer", "discretized observer"), ("closed_loop", "sampled-data loop")):
        v = (lim.get(part) or {}).get(m)
        if v is not None and dt > v:
            what = f"{m}, delay {s['delay']}" if s["delay"] and part == "closed_loop" else m
            out.append(f"design {design.name}: at {s['rate']:g} Hz (dt = {dt:.6g} s) the {label} ({what}) is unstable; "
                       + (f"the largest stable period is {v:.6g} s ({1 / v:.6g} Hz)" if v > 0 else "it is unstable at every period"))
    return out


# ---------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------
def _events(T, dt, grid, breaks):
    """Sample times and the sorted event times with, per event, its sample index (or -1) and grid index (or -1)."""
    tol = 1e-9 * dt
    K = int(math.ceil(T / dt - 1e-9))
    ts = np.arange(K) * dt
    ev = np.concatenate([ts, np.asarray(grid, dtype=float), np.asarray(breaks, dtype=float)])
    kind = np.concatenate([np.arange(K), np.full(len(grid), -1), np.full(len(breaks), -1)])
    gi = np.concatenate([np.full(K, -1), np.arange(len(grid)), np.full(len(breaks), -1)])
    order = np.lexsort((-kind, ev))  # by time; at equal times a sample first
    ev, kind, gi = ev[order], kind[order], gi[order]
    # the same instant (within tol of the previous event kept): merged into it. A group starts where the
    # gap to the previous event exceeds tol (events closer than tol are at most a sample, a grid point
    # and a break: the group's time is its first event's, its sample and grid index the ones it holds)
    new = np.ones(len(ev), dtype=bool)
    new[1:] = np.diff(ev) > tol
    starts = np.flatnonzero(new)
    times = ev[starts]
    samp = np.maximum.reduceat(kind, starts) if len(ev) else kind
    gidx = np.maximum.reduceat(gi, starts) if len(ev) else gi
    return ts, times.astype(float), samp.astype(np.int64), gidx.astype(np.int64)


class _Sensor:
    """``y_k``, ``yd_k`` of the plant state (module docstring: quantization, then noise)."""

    def __init__(self, robot, s, K):
        nq, nv = robot.nq, robot.nv
        self.nq, self.nv = nq, nv
        kin = robot.symbolic().kinematics
        counts, lin = s["encoder_counts"], s["linear_resolution"]
        self.res = np.zeros(nv)  # per joint coordinate (tangent index)
        self.cont = []  # (idx_q, idx_v) of continuous joints
        self.iq = np.zeros(nv, dtype=np.int64)
        for j in kin.joints:
            self.iq[j.idx_v] = j.idx_q
            if j.kind == "continuous":
                self.cont.append((j.idx_q, j.idx_v))
            if j.kind == "prismatic":
                self.res[j.idx_v] = lin
            else:
                self.res[j.idx_v] = 2 * np.pi / counts if counts > 0 else 0.0
        self.simple = not self.cont  # nq == nv: coordinate i is joint i
        self.qmask = self.res > 0
        self.quantize = bool(self.qmask.any())
        rng = np.random.default_rng(s["seed"])
        noisy = s["noise_std"] > 0 or s["velocity_noise_std"] > 0
        self.Npos = rng.standard_normal((K, nv)) * s["noise_std"] if noisy else None
        self.Nvel = rng.standard_normal((K, nv)) * s["velocity_noise_std"] if noisy else None
        self.pos_noise = s["noise_std"] > 0
        self.vel_noise = s["velocity_noise_std"] > 0
        self.ares = self.res[self.qmask]
        self.all_quantized = bool(self.qmask.all())
        self.inv = np.where(self.qmask, 1.0 / np.where(self.qmask, self.res, 1.0), 0.0)

    def read(self, k, q, qd, y, yd):
        """Write ``y_k`` into ``y`` (nq) and ``yd_k`` into ``yd`` (nv)."""
        if self.simple:
            if self.all_quantized:  # round(q / res) res, in place
                np.multiply(q, self.inv, out=y)
                np.rint(y, out=y)
                np.multiply(y, self.res, out=y)
            else:
                y[:] = q
                if self.quantize:
                    m = self.qmask
                    y[m] = np.rint(q[m] / self.ares) * self.ares
            if self.pos_noise:
                y += self.Npos[k]
        else:
            y[:] = q
            for i in range(self.nv):
                iq = self.iq[i]
                cont = any(c == (iq, i) for c in self.cont)
                a = math.atan2(q[iq + 1], q[iq]) if cont else float(q[iq])
                r = self.res[i]
                if r > 0:
                    a = round(a / r) * r
                if self.pos_noise:
                    a += float(self.Npos[k, i])
                if cont:
                    y[iq], y[iq + 1] = math.cos(a), math.sin(a)
                else:
                    y[iq] = a
        yd[:] = qd
        if self.vel_noise:
            yd += self.Nvel[k]


def run_sampled(design, cl, p, x0, grid, breaks, solver, s, *, progress=None, backend="auto"):
    """Integrate the sampled-data loop (module docstring) on the output ``grid``.

    Returns ``(sig, samples, info)``: the signals on the grid, the per-sample arrays and
    ``{"status", "stats", "backend", "wall", "wall_build", "warnings", "n_samples"}``.
    """

    robot = design.robot
    nq, nv = robot.nq, robot.nv
    nxp = nq + nv
    T = float(grid[-1])
    dt = s["dt"]
    wall0 = time.perf_counter()
    warn = _stability_warnings(design, cl, s)
    for w in warn:
        warnings.warn(w, SampledDataWarning, stacklevel=4)
    step, stepf = _compiled_step(design, s["method"], s["substeps"], backend)
    pl = plant_loop(design)
    fused = s["plant_solver"] == "dopri5"
    if fused:
        from .sampled_loop import fused_loop

        integ, kind = fused_loop(design, step.function, pl), "c"
    elif s["plant_solver"] == "rk4":
        integ, kind = _plant_rk4(cl, pl, s["plant_substeps"], backend)
    else:
        integ, kind = _plant_integrator(cl, pl, solver, s["plant_solver"], backend)
    wall_build = time.perf_counter() - wall0
    wall1 = time.perf_counter()

    # plant parameters: the held torque, then the design's values by name
    psl, clsl = pl.param_slices(), cl.param_slices()
    P = np.zeros(2 + pl.np)
    for key, sl in psl.items():
        if key != "controller.tau":
            P[2 + sl.start : 2 + sl.stop] = p[clsl[key]]
    tsl = psl["controller.tau"]
    Ptau = P[2 + tsl.start : 2 + tsl.stop]
    # controller step parameters and initial state
    pstep = np.concatenate([cl.block_vector("controller", p)] + ([cl.block_vector("observer", p)] if cl.observer else []))
    nz = step.nz
    ts, ev, ev_k, ev_g = _events(T, dt, grid, breaks)
    K = len(ts)
    QR = _mapped(_reference_function(cl), [ts[:, None], p], K)
    sensor = _Sensor(robot, s, K)
    umax = None
    if s["u_max"] is not None:
        umax = np.where(s["u_max"] > 0, s["u_max"], np.inf)
    elif cl.saturation:
        u = np.asarray(p[clsl["saturation.u_max"]], dtype=float)
        umax = np.where(u > 0, u, np.inf)
    rl = None if s["rate_limit"] is None else s["rate_limit"] * dt
    d = s["delay"]

    Y = np.full((K, nq), np.nan)
    YD = np.full((K, nv), np.nan)
    TC = np.full((K, nv), np.nan)
    TA = np.full((K, nv), np.nan)
    Z = np.full((K + 1, nz), np.nan)
    Z[0] = np.asarray(x0, dtype=float)[nxp : nxp + nz]
    XG = np.full((len(grid), nxp), np.nan)
    x = np.ascontiguousarray(np.asarray(x0, dtype=float)[:nxp]).copy()
    xf = np.zeros(nxp)

    # buffers of the compiled step: dt, t, y, yd, qr, qrd, qrdd, z, p -> tau, z_next
    sb, srun = stepf.buffer()
    dt_a, t_a = np.array([dt]), np.zeros(1)
    y_a, yd_a = np.zeros(nq), np.zeros(nv)
    qr_a, qrd_a, qrdd_a = np.zeros(nq), np.zeros(nv), np.zeros(nv)
    tau_a, z_a, zn_a = np.zeros(nv), np.zeros(nz), np.zeros(nz)
    for i, a in enumerate((dt_a, t_a, y_a, yd_a, qr_a, qrd_a, qrdd_a, z_a, pstep)):
        sb.set_arg(i, memoryview(a))
    sb.set_res(0, memoryview(tau_a))
    sb.set_res(1, memoryview(zn_a))
    if fused:
        status, k_cur, stats = _run_fused(integ, robot, s, sensor, ev, ev_k, ev_g, QR, umax, rl, pstep, P, tsl.start,
                                          x, Z, Y, YD, TC, TA, XG, solver, dt)
        if status != "ok":
            warn.append(f"design {design.name}: the sampled-data run {status}")
        wall = time.perf_counter() - wall1
    else:
        ib, irun = integ.buffer()
        ib.set_arg(integ.index_in("x0"), memoryview(x))
        ib.set_arg(integ.index_in("p"), memoryview(P))
        ib.set_res(integ.index_out("xf"), memoryview(xf))

        status = "ok"
        n_int = 0
        st0 = _counts(ib)
        bound2 = DIVERGED * DIVERGED
        last_prog, prog_every = 0.0, T / 20
        k_cur = -1
        n_ev = len(ev)
        qv, qdv = x[:nq], x[nq:]
        evl, hl = ev.tolist(), np.diff(ev).tolist() + [0.0]
        ev_gl, ev_kl, tsl = ev_g.tolist(), ev_k.tolist(), ts.tolist()
        QR0, QR1, QR2 = QR
        read = sensor.read
        try:
            for i in range(n_ev):
                g = ev_gl[i]
                if g >= 0:
                    XG[g] = x
                k = ev_kl[i]
                if k >= 0:  # a sample: sensor, controller step, delay, actuator
                    k_cur = k
                    y_a, yd_a = Y[k], YD[k]  # the sensor writes the sample's rows, the step reads them
                    read(k, qv, qdv, y_a, yd_a)
                    t_a[0] = tsl[k]
                    for j, a in ((2, y_a), (3, yd_a), (4, QR0[k]), (5, QR1[k]), (6, QR2[k]), (7, Z[k])):
                        sb.set_arg(j, memoryview(a))
                    sb.set_res(0, memoryview(TC[k]))
                    sb.set_res(1, memoryview(Z[k + 1]))
                    srun()
                    a = apply_actuator(k, TC, TA, Z, d, umax, rl, ts)
                    Ptau[:] = a
                if i + 1 == n_ev:
                    break
                P[0] = evl[i]
                P[1] = hl[i]
                try:
                    irun()
                except RuntimeError as exc:
                    import re

                    m = re.search(r"(CV_[A-Z_]+)", str(exc))
                    raise _Diverged(ev[i], f"CVODES failed ({m.group(1) if m else 'integrator error'})") from None
                v = float(np.dot(xf, xf))
                if not v <= bound2:
                    raise _Diverged(evl[i + 1], "the plant state is " + ("not finite" if not math.isfinite(v) else f"beyond {DIVERGED:g}"))
                x[:] = xf
                n_int += 1
                if progress is not None and evl[i + 1] - last_prog >= prog_every:
                    last_prog = evl[i + 1]
                    progress(float(last_prog))
        except _Diverged as exc:
            status = f"diverged at t = {exc.t:.6g} s: {exc.why}"
            warn.append(f"design {design.name}: the sampled-data run {status}")
        wall = time.perf_counter() - wall1
        st1 = _counts(ib)
        stats = {"intervals": n_int, **{k: st1.get(k, 0) - st0.get(k, 0) for k in st1}}
    samples = {"t": ts, "y": Y, "yd": YD, "tau": TA, "tau_c": TC, "z": Z[:K]}
    sig = held_signals(cl, p, grid, XG, samples, step, pstep, dt, compiled=kind == "c")
    info = {"status": status, "stats": stats, "backend": kind, "wall": wall, "wall_build": wall_build,
            "warnings": warn, "n_samples": K, "last_sample": k_cur}
    return sig, samples, info


def apply_actuator(k, TC, TA, Z, delay, umax, rl, ts):
    """Sample ``k``'s applied torque ``TA[k]`` from the commands ``TC`` (module docstring: the command
    of ``delay`` samples ago, saturated to ``umax``, then rate limited by ``rl`` per sample), written
    in place and returned; raises :class:`Diverged` (at ``ts[k]``) when it or the controller's next
    state ``Z[k + 1]`` is not finite or beyond :data:`DIVERGED`."""
    src = TC[k - delay] if k >= delay else TC[0]
    a = TA[k]
    if umax is not None:
        np.clip(src, -umax, umax, out=a)
    else:
        a[:] = src
    if rl is not None and k > 0:
        np.clip(a, TA[k - 1] - rl, TA[k - 1] + rl, out=a)
    zn = Z[k + 1]
    v = float(np.dot(a, a)) + float(np.dot(zn, zn))
    if not v <= DIVERGED * DIVERGED:
        raise _Diverged(ts[k], "the torque or the controller state is " + ("not finite" if not math.isfinite(v) else f"beyond {DIVERGED:g}"))
    return a


def _run_fused(loop, robot, s, sensor, ev, ev_k, ev_g, QR, umax, rl, pstep, P, tau_off, x, Z, Y, YD, TC, TA, XG,
               solver, dt):
    """The loop of :func:`run_sampled` in one compiled call (:mod:`workbench.sampled_loop`):
    ``(status, last sample, stats)``; the arrays are written in place."""
    nq, nv = robot.nq, robot.nv
    jcont = np.zeros(nv, dtype=np.int32)
    for iq, iv in sensor.cont:
        jcont[iv] = 1
    Pp = P[2:]
    code, t_fail, stats = loop.run(
        nq=nq, nv=nv, nz=Z.shape[1], nx=x.size, ev=ev, ev_k=ev_k, ev_g=ev_g, dt=dt, delay=s["delay"], QR=QR,
        NP=np.ascontiguousarray(sensor.Npos) if sensor.pos_noise else None,
        NV=np.ascontiguousarray(sensor.Nvel) if sensor.vel_noise else None,
        res=sensor.res, jcont=jcont, jiq=sensor.iq, umax=None if umax is None else np.ascontiguousarray(umax, dtype=float),
        rl=None if rl is None else np.ascontiguousarray(rl, dtype=float), pstep=pstep, P=Pp, tau_off=tau_off, x=x, Z=Z,
        Y=Y, YD=YD, TC=TC, TA=TA, XG=XG, rtol=float(solver["reltol"]), atol=float(solver["abstol"]),
        h0=dt * STEP0, bound=DIVERGED, max_steps=MAX_STEPS_PER_INTERVAL)
    K = TA.shape[0]
    if code == 0:
        return "ok", K - 1, stats
    k_cur = min(K - 1, int(math.floor(t_fail / dt + 1e-9)))
    from .sampled_loop import STATUS

    what = STATUS.get(code, f"the compiled loop (code {code})")
    if code == 1:
        v = np.concatenate([TA[k_cur], Z[k_cur + 1]]) if k_cur >= 0 else np.array([np.nan])
        what += " is " + ("not finite" if not np.all(np.isfinite(v)) else f"beyond {DIVERGED:g}")
    elif code == 2:
        what += " is " + ("not finite" if not np.all(np.isfinite(x)) else f"beyond {DIVERGED:g}")
    return f"diverged at t = {t_fail:.6g} s: {what}", k_cur, stats


def _counts(buf):
    """The integrator's cumulative evaluation counts (``n_call_daeF``, ``n_call_jacF``): read once
    before and once after the run (a stats call per interval costs as much as the interval)."""
    try:
        st = buf.stats()
    except RuntimeError:
        return {}
    return {k: st[k] for k in ("n_call_daeF", "n_call_jacF") if k in st}


class _Diverged(Exception):
    def __init__(self, t, why):
        super().__init__(why)
        self.t, self.why = float(t), why


def sampled_summary(summary, samples, info, s):
    """A continuous run's summary updated for a sampled-data run (module docstring)."""
    TA, TC = samples["tau"], samples["tau_c"]
    ok = np.all(np.isfinite(TA), axis=1)
    if ok.any():
        summary["peak_abs_tau"] = [float(v) for v in np.max(np.abs(TA[ok]), axis=0)]
        summary["saturated_fraction"] = float(np.mean(np.any(np.abs(TA[ok] - TC[ok]) > 1e-12, axis=1)))
    summary["status"] = info["status"]
    summary["sampling"] = settings_record(s)
    summary["n_samples"] = int(info["n_samples"])
    summary["warnings"] = list(info["warnings"])
    return summary


# ---------------------------------------------------------------------------
# sweeps
# ---------------------------------------------------------------------------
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


class SampledRunner:
    """A sweep's runner for sampled-data runs: ``run(x0, p_ext)`` with ``p_ext`` the closed loop's
    parameters followed by :func:`setting_layout` (NaN where a setting is not varied)."""

    def __init__(self, design, *, backend="auto"):
        self.design = design
        self.cl = design.closed_loop()
        self.rhs = self.cl.rhs  # for the Dask recipe's probe
        self.backend = backend
        self.layout = setting_layout(design.robot.nv)

    def split(self, p_ext):
        p_ext = np.asarray(p_ext, dtype=float)
        npar = self.cl.np
        p, sv = p_ext[:npar], p_ext[npar:]
        vals, k = {}, 0
        for key, size in self.layout:
            v = sv[k : k + size]
            k += size
            if not np.all(np.isnan(v)):
                vals[key] = v
        return p, settings_tables(self.design, vals)

    def run(self, x0, p_ext, *, trajectory=False):
        """One run: ``(metrics dict, status, (t, signals) or None)``; never raises on a failed run."""
        from .signals import flatten_summary, run_parameters, run_summary

        t0 = time.perf_counter()
        d, cl = self.design, self.cl
        try:
            p, tabs = self.split(p_ext)
            s = resolve_settings(d, **tabs)
            if s is None:
                s = resolve_settings(d, sampling={})
            T = d.horizon
            grid = d.grid()
            breaks = [b for b in cl.breaks(p) if 0 < b < T]
            if breaks:
                grid = np.union1d(grid, breaks)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", SampledDataWarning)  # the status column says it
                if getattr(d, "plant", None) == "mujoco":  # workbench.mujoco_plant: one MuJoCo model per process
                    from .mujoco_plant import run_mujoco

                    sig, samples, info = run_mujoco(d, cl, p, x0, grid, s, d.mujoco or {}, backend=self.backend)
                else:
                    sig, samples, info = run_sampled(d, cl, p, x0, grid, breaks, d.solver_options(), s, backend=self.backend)
            _, truth = run_parameters(d, cl, p, x0, grid, breaks, d.solver_options())
            with np.errstate(invalid="ignore"):
                summary = run_summary(grid, sig, cl, truth, info["stats"], info["backend"], info["wall"], info["wall_build"])
            summary = sampled_summary(summary, samples, info, s)
        except WorkbenchError as exc:
            return {"wall_s": time.perf_counter() - t0}, str(exc), None
        except Exception as exc:  # a run never crashes the sweep
            msg = (str(exc).strip().splitlines() or [""])[-1][:200]
            return {"wall_s": time.perf_counter() - t0}, f"{type(exc).__name__}: {msg}", None
        row = flatten_summary({k: v for k, v in summary.items() if k not in ("status", "sampling", "warnings")})
        row["nsteps"] = int(info["stats"].get("intervals", 0))
        row["wall_s"] = time.perf_counter() - t0
        return row, info["status"], ((grid, sig) if trajectory else None)


def runner_for(design, backend="auto"):
    """The :class:`SampledRunner` of ``design`` (cached on its closed loop, per horizon, grid and solver)."""
    cl = design.closed_loop()
    cache = cl.__dict__.setdefault("_sampled_runners", {})
    key = (design.horizon, design.grid_step, tuple(sorted(design.solver_options().items())), backend,
           repr(design.sampling), repr(design.sensor), repr(design.actuator), design.plant, repr(design.mujoco))
    if key not in cache:
        cache[key] = SampledRunner(design, backend=backend)
    return cache[key]


# ---------------------------------------------------------------------------
# the controller side, for another plant (workbench.mujoco_plant)
# ---------------------------------------------------------------------------
def held_signals(cl, p, grid, XG, samples, step, pstep, dt, *, compiled=False):
    """The signals on the output ``grid`` of a sampled-data run: the plant states ``XG``
    (``len(grid) x (nq + nv)``) with the sample at or before each grid time held
    (controller states, torques, estimates; module docstring, "Results")."""
    from .signals import closed_loop_signals, compiled_outputs

    robot = cl.robot
    nq, nv = robot.nq, robot.nv
    ts, Y, YD, TA, TC, Z = (samples[k] for k in ("t", "y", "yd", "tau", "tau_c", "z"))
    K = len(ts)
    kg = np.clip(np.searchsorted(ts, np.asarray(grid) + 1e-9 * dt, side="right") - 1, 0, K - 1)
    XF = np.hstack([XG, Z[kg]])
    outputs = compiled_outputs(cl) if compiled else None
    with np.errstate(invalid="ignore"):
        sig = closed_loop_signals(cl, np.asarray(grid, dtype=float), XF, p, outputs=outputs)
    for nm in cl.outputs.name_out()[8:]:
        if nm not in dict(cl.state_layout):
            sig.pop(nm, None)  # recorded signals of the continuous law: not kept
    sig["tau"], sig["tau_c"] = TA[kg], TC[kg]
    if cl.observer is not None:
        ok = np.all(np.isfinite(Y), axis=1) & np.all(np.isfinite(Z), axis=1)
        QH, QDH = np.full((K, nq), np.nan), np.full((K, nv), np.nan)
        if ok.any():
            idx = np.flatnonzero(ok)
            qh, qdh = _mapped(step.estimates, [ts[idx][:, None], Z[idx], Y[idx], YD[idx], pstep], len(idx))
            QH[idx], QDH[idx] = qh, qdh
        sig["qhat"], sig["qdhat"] = QH[kg], QDH[kg]
        q = sig["q"]
        if nq == nv:
            sig["ehat"] = sig["qr"] - sig["qhat"]
            sig["eq"] = q - sig["qhat"]
        else:
            from .signals import difference_function

            diff = difference_function(robot)
            N = len(grid)
            sig["ehat"] = np.array(diff.map(N)(ca.DM(sig["qhat"]).T, ca.DM(sig["qr"]).T)).T
            sig["eq"] = np.array(diff.map(N)(ca.DM(sig["qhat"]).T, ca.DM(q).T)).T
        sig["eqd"] = sig["qd"] - sig["qdhat"]
    return sig


def actuator_limits(cl, p, s):
    """``(u_max, rate_step)``: the per-joint saturation (``inf`` = none; the settings' ``u_max``,
    else the design's ``saturation``) or None, and the largest torque change per sample
    (``rate_limit * dt``) or None."""
    umax = None
    if s["u_max"] is not None:
        umax = np.where(s["u_max"] > 0, s["u_max"], np.inf)
    elif cl.saturation:
        u = np.asarray(p[cl.param_slices()["saturation.u_max"]], dtype=float)
        umax = np.where(u > 0, u, np.inf)
    return umax, (None if s["rate_limit"] is None else s["rate_limit"] * s["dt"])


#: Public names of the controller side for another plant: the sample and event times, the sensor,
#: the compiled step, the reference, the mapped evaluation, the stability warning, a divergence.
sample_events = _events
Sensor = _Sensor
compiled_step = _compiled_step
reference_function = _reference_function
mapped = _mapped
stability_warnings = _stability_warnings
Diverged = _Diverged
