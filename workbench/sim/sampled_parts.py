"""The parts of a sampled-data loop (:mod:`workbench.sim.sampled`), shared by every plant it runs on
(the model's ODE, :mod:`workbench.sim.sampled_loop`, MuJoCo in :mod:`workbench.sim.mujoco_plant`):
the plant alone and its integrators, the compiled controller step, the reference, the sample and
event times, the sensor, the actuator, the divergence test, the stability warning and the signals
held between samples."""
from __future__ import annotations

import math
import warnings
import weakref

import casadi as ca
import numpy as np

from ..errors import WorkbenchError

__all__ = ["DIVERGED", "MAX_STEPS_PER_INTERVAL", "STEP0", "WARNING_SAMPLES", "rate_limits_key", "SampledDataWarning", "Diverged",
           "plant_loop", "plant_functions", "plant_integrator", "plant_rk4", "compiled_step", "robot_side_step",
           "limits_check", "limits_lines", "reference_function",
           "mapped", "stability_warnings", "sample_events", "Sensor", "apply_actuator", "actuator_limits", "held_signals"]

#: A run has diverged when a plant state, a controller state or a torque exceeds this (or is not finite).
DIVERGED = 1e10
#: Largest CVODES step count per interval between events.
MAX_STEPS_PER_INTERVAL = 20000
#: CVODES's first step in an interval, as a fraction of the interval.
STEP0 = 1e-3


class SampledDataWarning(UserWarning):
    """A sample period at which the discretized observer or loop is unstable."""


class Diverged(Exception):
    """A sampled-data run diverged at time ``t`` (s), for the reason ``why`` (one line)."""

    def __init__(self, t, why):
        super().__init__(why)
        self.t, self.why = float(t), why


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
    from ..loop.closed_loop import build_closed_loop

    return design.closed_loop().cached("sampled_plant_loop", lambda: build_closed_loop(
        design.robot, _held_torque(), reference=design.reference, disturbance=design.disturbance,
        saturation=False, uncertainty=design.uncertainty, payload=design.payload is not None,
        plant_robot=design.plant_robot))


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
    cache = cl.cached("sampled_plant_fn", dict)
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


def plant_integrator(cl, pl, solver, plant_solver, backend):
    """``(integrator, backend)``: CVODES over one interval between events in local time (``x0``,
    ``p = [t0, h, plant parameters]`` -> ``xf``), Adams with functional iteration or BDF
    (``plant_solver``) at the design's ``solver`` tolerances; cached on the closed loop ``cl``."""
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
    cache = cl.cached("sampled_integrators", dict)
    if key not in cache:
        t, x, p = ca.MX.sym("t"), ca.MX.sym("x", pl.nx), ca.MX.sym("p", 2 + pl.np)
        cache[key] = ca.integrator("sampled_plant_interval", "cvodes", {"t": t, "x": x, "p": p, "ode": fun(t, x, p)},
                                   0.0, [1.0], opts)
    return cache[key], kind


def plant_rk4(cl, pl, substeps, backend):
    """``plant_rk4(x0, p) -> xf``: ``substeps`` classic RK4 steps of the plant ODE in local time over one
    interval (``p = [t0, h, plant parameters]``), compiled; the fixed-step alternative to CVODES."""
    cache = cl.cached("sampled_plant_rk4", dict)
    key = (substeps, backend)
    if key not in cache:
        f, _ = plant_functions(pl)
        x0, P = ca.SX.sym("x0", pl.nx), ca.SX.sym("p", 2 + pl.np)
        from ..codegen.discrete import rk4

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


def compiled_step(design, method, substeps, backend, limits=None):
    """``(step, function)``: the design's discretized controller
    (:func:`workbench.codegen.discrete.discretize`, ``method``, ``substeps``, ``limits`` -- a run's
    normalized ``s["limits"]``) and its Function compiled to C (the CasADi VM's with ``backend="vm"``
    or without a compiler); cached on the closed loop. With ``gravity = "robot"`` the function is
    the robot's side of the interface, :func:`robot_side_step`: the run's plant gets the command
    plus the robot's own gravity compensation."""
    import json

    cl = design.closed_loop()
    cache = cl.cached("sampled_steps", dict)
    key = (method, substeps, backend) if limits is None else (method, substeps, backend, json.dumps(limits, sort_keys=True))
    if key not in cache:
        from ..codegen.discrete import discretize

        step = discretize(design, method, substeps=substeps, limits=limits)
        fun = robot_side_step(step)
        if backend != "vm":
            try:
                from ..codegen import compiled

                fun = compiled(fun, jacobian=False)
            except (ImportError, WorkbenchError):
                pass
        cache[key] = (step, fun)
    return cache[key]


_ROBOT_SIDE = weakref.WeakKeyDictionary()


def robot_side_step(step):
    """What a sampled-data run calls at each sample (a CasADi SX Function, built once per step):
    the step's Function, or with ``gravity = "robot"`` (:mod:`workbench.codegen.limits`)
    ``controller_step`` with the robot's gravity compensation added, ``tau + g(y)``. A robot that
    compensates gravity itself (libfranka, UR's ``direct_torque``) adds *its own model's* gravity
    at the configuration it measures; the simulation takes the design's model ``g`` at the reading
    ``y_k`` (held over the period, and delayed with the command by ``sampling.delay``). The run's
    ``tau_c`` is then that sum."""
    f = step.function
    if step.limits is None or step.limits["gravity"] != "robot":
        return f
    if step not in _ROBOT_SIDE:
        ins = f.sx_in()
        out = f.call(ins)
        g = step.design.robot.symbolic().g(ins[2])
        _ROBOT_SIDE[step] = ca.Function("controller_step", ins, [out[0] + g] + list(out[1:]), f.name_in(), f.name_out())
    return _ROBOT_SIDE[step]


def limits_check(design, step, s, samples, QR, pstep):
    """``(status, lines)``: the step's ``status`` at every sample of a run with limits (the step
    evaluated again on the inputs it was given: the readings, the reference and ``z_k``; NaN where a
    sample was not reached) and the :class:`workbench.codegen.limits.LimitsWarning` lines: a target
    run at another rate than its interface's, and a run in which the safety layer saturated, rate
    limited or guarded the law's torque."""
    from ..codegen.limits import status_counts

    lim = s.get("limits")
    if lim is None or step.limits is None:
        return None, []
    ts, Y, YD, Z = samples["t"], samples["y"], samples["yd"], samples["z"]
    K = len(ts)
    status = np.full(K, np.nan)
    ok = np.all(np.isfinite(Y), axis=1) & np.all(np.isfinite(YD), axis=1) & np.all(np.isfinite(Z), axis=1)
    if ok.any():
        idx = np.flatnonzero(ok)
        out = mapped(step.function, [np.array([s["dt"]]), ts[idx][:, None], Y[idx], YD[idx], QR[0][idx], QR[1][idx],
                                     QR[2][idx], Z[idx], pstep], len(idx))
        status[idx] = out[2].ravel()
    lines = []
    name = f"target {lim['target']}" if lim.get("target") else "the limits"
    tr = s.get("target_rate")
    if tr is not None and abs(s["rate"] - tr) > 1e-9 * tr:
        lines.append(f"design {design.name}: {name} is an interface at {tr:g} Hz; this run samples at {s['rate']:g} Hz")
    c = status_counts(status, ts)
    acted = [(k, what) for k, what in (("saturated", "torque saturated"), ("rate_limited", "rate limited"),
                                       ("non_finite_guarded", "non-finite torque or state guarded")) if c[k]]
    if acted:
        parts = [f"{what} at {c[k]} of {int(ok.sum())} samples (first at t = {c['first_' + k]:.6g} s)" for k, what in acted]
        lines.append(f"design {design.name}: the law exceeds {name} at {s['rate']:g} Hz: " + "; ".join(parts))
    return status, lines


def reference_function(cl):
    """``reference(t, p) -> (qr, qrd, qrdd)`` of the closed loop (its outputs, pruned)."""
    def build():
        sym = ca.SX if cl.outputs.is_a("SXFunction") else ca.MX
        t, x, p = sym.sym("t"), sym.sym("x", cl.nx), sym.sym("p", cl.np)
        outs = dict(zip(cl.outputs.name_out(), cl.outputs(t, x, p)))
        ref = [outs["qr"], outs["qrd"], outs["qrdd"]]
        if any(ca.depends_on(r, x) for r in ref):
            raise WorkbenchError("internal: the reference depends on the closed-loop state")
        return ca.Function("sampled_reference", [t, p], ref, ["t", "p"], ["qr", "qrd", "qrdd"])

    return cl.cached("sampled_reference", build)


_MAPS = {}


def mapped(fun, args, N):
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


def rate_limits_key(design, method, substeps=1, delay=0, gravity="model"):
    """The key of the limits :func:`stability_warnings` caches on a closed loop
    (``cl.cached("sampled_rate_limits", dict)``): ``(method, substeps, delay, horizon)``, and
    ``"robot_gravity"`` last for a step with ``gravity = "robot"`` (its loop differs). Designs
    that share a closed loop (``Design.with_changes(keep_closed_loop=True)``) may differ in their
    horizon, and the limits are the worst over the reference's samples in it."""
    key = (method, int(substeps), int(delay), float(design.horizon))
    return key if gravity == "model" else key + ("robot_gravity",)


def stability_warnings(design, cl, s):
    """Warning lines for a period at which the discretized observer or loop is unstable
    (:func:`workbench.analysis.rates.rate_limits`, cached on the closed loop under
    :func:`rate_limits_key`: the settings and the design's horizon, over which the reference is
    sampled)."""
    cache = cl.cached("sampled_rate_limits", dict)
    lim = s.get("limits")
    gravity = lim["gravity"] if lim else "model"
    key = rate_limits_key(design, s["method"], s["substeps"], s["delay"], gravity)
    if key not in cache:
        try:
            from ..analysis.rates import rate_limits
        except ImportError:
            cache[key] = None
        else:
            try:
                cache[key] = rate_limits(design, substeps=s["substeps"], samples=WARNING_SAMPLES, delay=s["delay"],
                                         limits={"gravity": "robot"} if gravity == "robot" else None)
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
# events, sensor, actuator, held signals
# ---------------------------------------------------------------------------
def sample_events(T, dt, grid, breaks):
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


class Sensor:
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
        raise Diverged(ts[k], "the torque or the controller state is " + ("not finite" if not math.isfinite(v) else f"beyond {DIVERGED:g}"))
    return a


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


def limits_lines(design, step, s, samples, QR, pstep):
    """:func:`limits_check` of a run: ``samples["status"]`` set (with limits), the
    :class:`workbench.codegen.limits.LimitsWarning` lines warned and returned."""
    status, lines = limits_check(design, step, s, samples, QR, pstep)
    if status is not None:
        from ..codegen.limits import LimitsWarning

        samples["status"] = status
        for ln in lines:
            warnings.warn(ln, LimitsWarning, stacklevel=4)
    return lines


def held_signals(cl, p, grid, XG, samples, step, pstep, dt, *, compiled=False):
    """The signals on the output ``grid`` of a sampled-data run: the plant states ``XG``
    (``len(grid) x (nq + nv)``) with the sample at or before each grid time held
    (controller states, torques, estimates; module docstring, "Results")."""
    from .signals import closed_loop_signals, compiled_outputs

    robot = cl.robot
    nq, nv = robot.nq, robot.nv
    ts, Y, YD, TA, TC, Z = (samples[k] for k in ("t", "y", "yd", "tau", "tau_c", "z"))
    Z = Z[:, : step.nz_law]  # the law's states (a rate limit appends safety.tau_prev)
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
            qh, qdh = mapped(step.estimates, [ts[idx][:, None], Z[idx], Y[idx], YD[idx], pstep], len(idx))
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
