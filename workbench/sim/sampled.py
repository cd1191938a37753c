r"""Sampled-data simulation: the controller at a fixed rate on a continuous plant.

``wb.simulate(design, sampling={...}, sensor={...}, actuator={...})`` (any of the three
tables given, or the design's / scenario's ``[sampling]``, ``[sensor]``, ``[actuator]``)
runs the loop a robot runs::

    t_k = k dt,  k = 0, 1, ..., K - 1  (t_k < horizon)
    y_k      = Q(q(t_k)) + v_k,     yd_k = qd(t_k) + w_k          (sensor)
    tau_c_k, z_{k+1} = controller_step(dt, t_k, y_k, yd_k, qr(t_k), qrd(t_k), qrdd(t_k), z_k, p)
    tau_k    = A(tau_c_{k-d})   (tau_c_0 while k < d)                (delay d, actuator A)
    plant    qdd = M_true^{-1}(q) [tau_k + tau_ext(t, q, qd) - h_true(q, qd)]  on [t_k, t_{k+1}]

``controller_step`` is :func:`workbench.codegen.discrete.discretize` of the design (``method``,
``substeps``), compiled to C (:func:`workbench.codegen.compiled`). The plant stays continuous:
by default (``plant_solver = "dopri5"``) the whole loop -- sensor, step, delay, actuator and
the plant integrated by Dormand-Prince 5(4) with error control to the design's tolerances --
is one compiled C call (:mod:`workbench.sim.sampled_loop`). With ``"adams"`` or ``"bdf"`` the
loop runs from Python, the step called through a ``casadi.FunctionBuffer``, and one plant-only
ODE Function (the design's true plant, its disturbance and parameters, the torque a parameter)
is integrated by CVODES over every interval between consecutive event times (sample instants,
output grid points, the components' breaks) with the torque held. It is written in local time
:math:`\sigma \in [0, 1]`, :math:`t = t_0 + h\sigma`, so one integrator object serves every
interval; the integrator restarts at each sample (the torque jumps there).

Keys (defaults in brackets; every table optional, unknown keys refused):

``[sampling]``
    ``rate`` (Hz) [1000] or ``dt`` (s), not both; ``method`` ``"euler" | "rk4" | "zoh"``
    [:data:`workbench.codegen.discrete.DEFAULT_METHOD`, ``"euler"``: the default of
    ``discretize`` and ``workbench codegen`` too]; ``substeps`` (RK4 steps per period) [1];
    ``delay`` (whole samples >= 0) [0]; ``plant_solver`` ``"dopri5" | "adams" | "bdf" | "rk4"``
    ["dopri5"]: how the plant is integrated between events. ``"dopri5"``: the compiled loop
    above (on the UR5 example at 1 kHz 3.5x to 4.2x its continuous run, ``bench/bench_sampled.py``).
    ``"adams"`` and ``"bdf"`` are CVODES with the design's tolerances (``"bdf"``, with the exact
    Jacobian, is for a stiff plant; the plant alone with a held torque is usually not stiff: the
    stiff parts of a loop, a high-gain observer, are in the discrete step); CasADi's CVODES costs
    tens of microseconds per restart (every sample), 33x to 36x the continuous run of the UR5
    example at 1 kHz, and its error grows with the number of samples ("Accuracy" below).
    ``"rk4"`` is not CVODES: ``plant_substeps`` [4] fixed classic RK4 steps per interval, in
    one compiled call, with no error control (an opt-in for speed).
``[sensor]``
    ``encoder_counts`` (per revolution, whole >= 0; 0 = no quantization) [0];
    ``linear_resolution`` (m, prismatic joints; 0 = none) [0]; ``noise_std`` (position
    noise, rad or m) [0]; ``velocity_noise_std`` (rad/s or m/s) [0]; ``seed`` [0].
``[actuator]``
    ``u_max`` (N m, a scalar or one per joint; ``<= 0``: no limit on that joint) [none;
    the design's ``saturation`` when it has one]; ``rate_limit`` (N m/s, a scalar or one per
    joint) [none].
``[limits]``
    The safety layer *inside* ``controller_step`` (:mod:`workbench.codegen.limits`: ``torque``,
    ``torque_rate``, ``ramp``, ``nan_guard``, ``gravity``, ``target``) [the design's
    ``limits``]; a target's rate is the run's unless ``rate`` or ``dt`` is given. With
    ``gravity = "robot"`` the plant gets the command plus the model's ``g(y_k)``, the robot's own
    compensation (:func:`workbench.sim.sampled_parts.robot_side_step`); ``res.samples["status"]``
    holds the step's status per sample, ``summary["limits"]`` the counts, and a
    :class:`~workbench.codegen.limits.LimitsWarning` says when the layer acted.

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

**Accuracy** (measured against an independent Pinocchio + SciPy Radau loop at rtol 1e-11,
``tests/test_sampled_accuracy.py``; docs: "Accuracy of sampled runs"). Both plant solvers
control the local error of each step to ``abstol + reltol |x|``; what differs is how many
steps the error adds up over. CVODES restarts at every sample (the torque jumps there), at
order 1 with a small first step, and takes its low-order steps as long as the tolerance
allows, so each interval contributes an error near the tolerance and the error at the samples
grows with their number: on a UR5 PD + gravity design with a Luenberger observer (poles at
-100) at 500 Hz, Euler step, 2 s (1000 samples), max :math:`|q - q_\mathrm{ref}|` is about
5-9 ``reltol`` for ``reltol`` from 1e-4 to 1e-9 with Adams (9e-7 rad at the default 1e-7;
BDF 3.5e-6), and the same ODE restarted every 2 ms is 8.5x less accurate than integrated in
one call at the same tolerances (1.3e-6 against 1.5e-7). It is not the local time: the
local-time integrator gives the physical-time one's result to the last digit (the states are
not scaled, so ``abstol`` and ``reltol`` mean the same), nor ``abstol`` (1e-14 instead of
1e-9 changes the per-interval error by 13%), nor the first step (CVODES's own estimate is
less accurate, 2.6e-8 against 9.3e-9 per interval). A cure would be a per-interval tolerance
shrinking with the number of samples; the CVODES path keeps the design's tolerances (set
them tighter: ``reltol`` 1e-10 gives 1.6e-9 rad there). Dormand-Prince is a one-step method:
it restarts for free, its step carries over, and at 500 Hz one 5th-order step per interval
is already far below the tolerance (5e-15 rad on the same design, for ``reltol`` from 1e-3 to
1e-7): its error at the samples is bounded by the tolerance and, at the rates of a robot's
loop, usually by the truncation error of one step per period.

A period at which :func:`workbench.analysis.rates.rate_limits` finds the discretized observer or the
sampled loop unstable gives a :class:`SampledDataWarning` naming the largest stable period
(the run goes on). A run that diverges -- CVODES fails, or a state or torque is non-finite
or beyond :data:`DIVERGED` -- stops there: the rest of ``res.x`` and ``res.samples`` is NaN
and ``summary["status"]`` says where and why.
"""
from __future__ import annotations

import math
import time
import warnings

import numpy as np

from ..errors import WorkbenchError
from .sampled_parts import (DIVERGED, MAX_STEPS_PER_INTERVAL, STEP0, Diverged, SampledDataWarning,
                            Sensor, actuator_limits, apply_actuator, compiled_step, held_signals, limits_lines, mapped, robot_side_step,
                            plant_integrator, plant_loop, plant_rk4, reference_function, sample_events, stability_warnings)
from .sampled_settings import (DEFAULTS, KEYS, SETTING_TARGETS, TABLES, resolve_settings, setting_layout,
                               settings_given, settings_record, settings_tables, table_errors)

__all__ = ["SampledDataWarning", "TABLES", "KEYS", "DEFAULTS", "resolve_settings", "table_errors", "settings_given",
           "run_sampled", "SETTING_TARGETS", "DIVERGED", "apply_actuator", "held_signals", "actuator_limits", "sample_events", "Sensor",
           "compiled_step", "reference_function", "mapped", "stability_warnings", "Diverged",
           "sampled_summary", "SampledRunner", "runner_for"]


# ---------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------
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
    warn = stability_warnings(design, cl, s)
    for w in warn:
        warnings.warn(w, SampledDataWarning, stacklevel=4)
    step, stepf = compiled_step(design, s["method"], s["substeps"], backend, s.get("limits"))
    pl = plant_loop(design)
    fused = s["plant_solver"] == "dopri5"
    if fused:
        from .sampled_loop import fused_loop

        integ, kind = fused_loop(design, robot_side_step(step), pl), "c"
    elif s["plant_solver"] == "rk4":
        integ, kind = plant_rk4(cl, pl, s["plant_substeps"], backend)
    else:
        integ, kind = plant_integrator(cl, pl, solver, s["plant_solver"], backend)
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
    ts, ev, ev_k, ev_g = sample_events(T, dt, grid, breaks)
    K = len(ts)
    QR = mapped(reference_function(cl), [ts[:, None], p], K)
    sensor = Sensor(robot, s, K)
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
    Z[0] = np.concatenate([np.asarray(x0, dtype=float)[nxp : nxp + step.nz_law], step.z0[step.nz_law :]])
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
                    raise Diverged(ev[i], f"CVODES failed ({m.group(1) if m else 'integrator error'})") from None
                v = float(np.dot(xf, xf))
                if not v <= bound2:
                    raise Diverged(evl[i + 1], "the plant state is " + ("not finite" if not math.isfinite(v) else f"beyond {DIVERGED:g}"))
                x[:] = xf
                n_int += 1
                if progress is not None and evl[i + 1] - last_prog >= prog_every:
                    last_prog = evl[i + 1]
                    progress(float(last_prog))
        except Diverged as exc:
            status = f"diverged at t = {exc.t:.6g} s: {exc.why}"
            warn.append(f"design {design.name}: the sampled-data run {status}")
        wall = time.perf_counter() - wall1
        st1 = _counts(ib)
        stats = {"intervals": n_int, **{k: st1.get(k, 0) - st0.get(k, 0) for k in st1}}
    samples = {"t": ts, "y": Y, "yd": YD, "tau": TA, "tau_c": TC, "z": Z[:K]}
    warn += limits_lines(design, step, s, samples, QR, pstep)
    sig = held_signals(cl, p, grid, XG, samples, step, pstep, dt, compiled=kind == "c")
    info = {"status": status, "stats": stats, "backend": kind, "wall": wall, "wall_build": wall_build,
            "warnings": warn, "n_samples": K, "last_sample": k_cur}
    return sig, samples, info


def _run_fused(loop, robot, s, sensor, ev, ev_k, ev_g, QR, umax, rl, pstep, P, tau_off, x, Z, Y, YD, TC, TA, XG,
               solver, dt):
    """The loop of :func:`run_sampled` in one compiled call (:mod:`workbench.sim.sampled_loop`):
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


def sampled_summary(summary, samples, info, s):
    """A continuous run's summary updated for a sampled-data run (module docstring)."""
    TA, TC = samples["tau"], samples["tau_c"]
    ok = np.all(np.isfinite(TA), axis=1)
    if ok.any():
        summary["peak_abs_tau"] = [float(v) for v in np.max(np.abs(TA[ok]), axis=0)]
        summary["saturated_fraction"] = float(np.mean(np.any(np.abs(TA[ok] - TC[ok]) > 1e-12, axis=1)))
    summary["status"] = info["status"]
    if "status" in samples:  # a run with limits: the samples at which each status bit was set
        from ..codegen.limits import status_counts

        summary["limits"] = status_counts(samples["status"], samples["t"])
    summary["sampling"] = settings_record(s)
    summary["n_samples"] = int(info["n_samples"])
    summary["warnings"] = list(info["warnings"])
    return summary


# ---------------------------------------------------------------------------
# sweeps
# ---------------------------------------------------------------------------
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
                if getattr(d, "plant", None) == "mujoco":  # workbench.sim.mujoco_plant: one MuJoCo model per process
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
    cache = cl.cached("sampled_runners", dict)
    key = (design.horizon, design.grid_step, tuple(sorted(design.solver_options().items())), backend,
           repr(design.sampling), repr(design.sensor), repr(design.actuator), design.plant, repr(design.mujoco),
           repr(design.limits))
    if key not in cache:
        cache[key] = SampledRunner(design, backend=backend)
    return cache[key]
