"""Stiff simulation of a closed loop with CVODES, and ``workbench simulate``.

:func:`simulate_design` (``wb.simulate``) and :func:`run_scenario` (a scenario file,
:mod:`workbench.scenarios`) build the closed loop (:func:`workbench.closed_loop.build_closed_loop`)
and integrate it with ``casadi.integrator(..., "cvodes", ...)`` (BDF, Newton with the exact
Jacobian of the right-hand side). The whole horizon is integrated inside the solver, one call
per segment with the dense output grid; the components' breaks (e.g. a disturbance's onset
``t_on``) cut the horizon into segments, so a discontinuity is a grid point and never inside
a step.

When :func:`workbench.codegen.compiled` is available the right-hand side is the generated
C code (compiled with ``gcc``, its generated Jacobian included): ``summary["backend"] ==
"c"``; otherwise the CasADi SX virtual machine is used (``"vm"``).

Signals of a result (arrays ``(len(t), k)``): ``q, qd`` (plant), ``qhat, qdhat``
(observer), ``qr, qrd`` (reference), ``tau`` (applied), ``tau_c`` (commanded, differs
only with saturation), ``fext`` (3-D, world axes), the components' states and recorded
signals, and the errors ``e = qr - q`` (tracking), ``ehat = qr - qhat`` (tracking seen
through the observer), ``eq = q - qhat`` and ``eqd = qd - qdhat`` (estimation errors).
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import click
import numpy as np

from .. import scenarios as scn
from ..errors import WorkbenchError, atomic_output_dir
from ..output import check_output_dir

__all__ = ["SimulationResult", "run_scenario", "simulate", "simulate_design", "simulate_scenario", "integrate", "simulate_command", "rhs_backend"]

DEFAULT_SOLVER = {"abstol": 1e-9, "reltol": 1e-7, "max_num_steps": 500000}


@dataclass
class SimulationResult:
    """Result of :func:`run_scenario`.

    Attributes
    ----------
    name : str
    t : numpy.ndarray
        Output grid (includes 0, ``t_on`` and the horizon).
    x : dict of str -> numpy.ndarray
        Named signals, each ``(len(t), k)`` (module docstring).
    parameters : dict
        Resolved scenario (robot, observer, horizon, initial state, parameter blocks, solver).
    summary : dict
        Peaks, RMS and final errors, solver statistics, backend, wall time.
    runs : dict
        For a comparison scenario, ``{name: SimulationResult}`` (``t``/``x`` are the first's).
    samples : dict or None
        A sampled-data run's per-sample arrays (:mod:`workbench.sampled`): ``t`` (K), ``y``
        (K x nq), ``yd``, ``tau_c``, ``tau`` (K x nv), ``z`` (K x nz, before the update); None
        for a continuous run.
    """

    name: str
    t: np.ndarray
    x: dict
    parameters: dict
    summary: dict
    runs: dict = field(default_factory=dict)
    closed_loop: object = None
    out: object = None
    samples: dict = None

    def _repr_html_(self):
        from ..display import simulation_html

        return simulation_html(self)


# ---------------------------------------------------------------------------
#: A right-hand side whose full Jacobian (w.r.t. t, x and p) has more operations than this is
#: compiled as two libraries (rhs at -O2, d xdot/d x alone at -O1/-O0) behind
#: :func:`workbench.codegen.ode_pair`; below, one library with the full generated Jacobian.
FULL_JACOBIAN_MAX_OPS = 20_000


def rhs_backend(fun, jac=None):
    """``(Function, backend)``: the compiled C version of ``fun`` if possible, else ``fun``.

    With ``jac`` (``d xdot / d x`` of ``fun``) and a large right-hand side, CVODES gets the pair
    of :func:`workbench.codegen.ode_pair` (only the state Jacobian is generated, and gcc time stays
    in seconds for 6-7 joints); backend ``"c"`` either way.
    """
    try:
        from ..codegen import compiled, ode_pair
    except ImportError:
        return fun, "vm"
    try:
        if jac is not None and fun.jacobian().n_instructions() > FULL_JACOBIAN_MAX_OPS:
            return ode_pair(fun, jac), "c"
        return compiled(fun), "c"
    except WorkbenchError as exc:  # e.g. no C compiler: the VM computes the same Function
        import warnings

        warnings.warn(f"compiled backend unavailable ({exc}); using the CasADi VM", stacklevel=2)
        return fun, "vm"


def compiled_outputs(cl):
    """The closed loop's ``outputs`` Function as compiled C (no derivatives; cached on ``cl``),
    or the Function itself when no compiler is available."""
    if getattr(cl, "_compiled_outputs", None) is None:
        try:
            from ..codegen import compiled

            cl._compiled_outputs = compiled(cl.outputs, jacobian=False, opt="-O1", progress=False)
        except WorkbenchError:
            cl._compiled_outputs = cl.outputs
    return cl._compiled_outputs


def _dae(rhs, nx, npar):
    t = ca.MX.sym("t")
    x = ca.MX.sym("x", nx)
    p = ca.MX.sym("p", npar)
    return {"t": t, "x": x, "p": p, "ode": rhs(t, x, p)}


def integrate(rhs, x0, p, grid, *, breaks=(), solver=None, progress=None, split_state=None, linear_solver=None):
    """Integrate ``xdot = rhs(t, x, p)`` over ``grid`` with CVODES (BDF, exact Jacobian).

    Parameters
    ----------
    rhs : casadi.Function
        ``(t, x, p) -> xdot``.
    x0, p : array_like
    grid : array_like
        Increasing output times; ``grid[0]`` is the initial time.
    breaks : sequence of float
        Times that start a new integrator call (discontinuities); each must be in ``grid``.
    solver : dict
        ``abstol``, ``reltol``, ``max_num_steps``.
    progress : callable, optional
        ``progress(t_reached)`` after every segment.
    split_state : callable, optional
        ``x -> {name: part}`` for the failure message.
    linear_solver : str, optional
        CVODES's linear solver (e.g. ``"csparse"`` for the sparse p-arm loop); CasADi's default otherwise.

    Returns
    -------
    X : numpy.ndarray (len(grid), nx)
    stats : dict
        Summed CVODES statistics of the segments and their count.
    """
    opts = dict(DEFAULT_SOLVER)
    opts.update(solver or {})
    grid = np.asarray(grid, dtype=float)
    x0 = np.asarray(x0, dtype=float)
    p = np.asarray(p, dtype=float)
    iopts = cvodes_options(opts, linear_solver)
    dae = _dae(rhs, x0.size, p.size)

    def integrator(a, b):
        return ca.integrator("closed_loop_sim", "cvodes", dae, float(grid[a]), [float(t) for t in grid[a + 1 : b + 1]], iopts)

    def failure(a, b, xa, exc):
        return _failure(rhs, xa, p, grid[a : b + 1], iopts, exc, split_state)

    return integrate_segments(integrator, x0, p, grid, breaks, failure=failure, progress=progress, split_state=split_state)


def cvodes_options(solver, linear_solver=None):
    """The CVODES options of a design's ``solver`` table (BDF, Newton with the exact Jacobian)."""
    iopts = {
        "abstol": float(solver["abstol"]),
        "reltol": float(solver["reltol"]),
        "max_num_steps": int(solver["max_num_steps"]),
        "linear_multistep_method": "bdf",
        "newton_scheme": "direct",
        "disable_internal_warnings": True,
    }
    if linear_solver:
        iopts["linear_solver"] = linear_solver
    return iopts


def integrate_segments(integrator, x0, p, grid, breaks=(), *, failure, progress=None, split_state=None, counters=None):
    """Integrate over ``grid`` in segments cut at ``breaks``; return ``(X, stats)``.

    ``integrator(a, b)`` gives the CVODES Function from ``grid[a]`` to the output times
    ``grid[a+1..b]``; ``failure(a, b, x_a, exc)`` the error to raise when CVODES fails.
    Each segment is evaluated through a ``FunctionBuffer`` that writes its states straight
    into the rows ``a+1..b`` of the C-ordered ``X`` (column-major ``nx x (b - a)`` block): no
    DM conversion on the way in or out.

    A reused integrator's ``n_call_*`` and ``t_wall_*`` statistics add up over its calls
    (CVODES's own counts start afresh): pass one ``counters`` dict per set of reused
    integrators and this run's share is reported.
    """
    x0 = np.ascontiguousarray(x0, dtype=float)
    p = np.ascontiguousarray(p, dtype=float).reshape(-1)
    nx = x0.size
    cuts = [0] + [int(np.searchsorted(grid, b)) for b in sorted(breaks) if grid[0] < b < grid[-1]] + [len(grid) - 1]
    X = np.empty((len(grid), nx))
    X[0] = x0
    stats = {"segments": 0}
    for a, b in zip(cuts[:-1], cuts[1:]):
        if b <= a:
            continue
        integ = integrator(a, b)
        xa = X[a].copy()
        buf, run = integ.buffer()
        buf.set_arg(integ.index_in("x0"), memoryview(xa))
        buf.set_arg(integ.index_in("p"), memoryview(p))
        buf.set_res(integ.index_out("xf"), memoryview(X[a + 1 : b + 1].reshape(-1)))
        try:
            run()
        except RuntimeError as exc:
            raise failure(a, b, xa, exc) from None
        Xs = X[a + 1 : b + 1]
        if not np.all(np.isfinite(Xs)):
            bad = int(np.argmax(~np.all(np.isfinite(Xs), axis=1)))
            raise WorkbenchError(
                f"simulation produced non-finite states at t={grid[a + 1 + bad]:.6g} s (last finite state at "
                f"t={grid[a + bad]:.6g} s: {_state_str(X[a + bad], split_state)})"
            )
        st = buf.stats()
        if counters is not None:
            seen = counters.setdefault(id(integ), {})
            for k in [k for k in st if k.startswith(("n_call_", "t_wall_"))]:
                st[k], seen[k] = st[k] - seen.get(k, 0), st[k]
        for k, v in st.items():
            if k in _STAT_KEYS:
                stats[k] = stats.get(k, 0) + v
        stats["segments"] += 1
        if progress:
            progress(float(grid[b]))
    return X, stats


_STAT_KEYS = ("nsteps", "nfevals", "nlinsetups", "netfails", "nniters", "nncfails", "n_call_jacF", "t_wall_daeF", "t_wall_jacF")


def _state_str(x, split_state):
    if split_state is None:
        return np.array2string(np.asarray(x), precision=4, max_line_width=10**6)
    parts = split_state(x)
    return ", ".join(f"{k}={np.array2string(np.atleast_1d(v), precision=4)}" for k, v in parts.items())


def _failure(rhs, x0, p, grid, iopts, exc, split_state):
    """Locate a CVODES failure: re-integrate grid interval by interval (failure path only)."""
    dae = _dae(rhs, x0.size, p.size)
    xk, tk = np.asarray(x0, dtype=float), float(grid[0])
    for t1 in grid[1:]:
        try:
            integ = ca.integrator("locate", "cvodes", dae, tk, [float(t1)], iopts)
            xn = np.array(integ(x0=xk, p=p)["xf"]).ravel()
            if not np.all(np.isfinite(xn)):
                raise RuntimeError("non-finite state")
        except RuntimeError:
            break
        xk, tk = xn, float(t1)
    import re

    m = re.search(r"(CV_[A-Z_]+)", str(exc))
    why = f"CVode returned {m.group(1)}" if m else (str(exc).strip().splitlines() or ["unknown error"])[-1][:160]
    return WorkbenchError(
        f"CVODES failed after t={tk:.6g} s ({why}); state there: {_state_str(xk, split_state)}"
    )


# ---------------------------------------------------------------------------
def _resolve(sc, overrides):
    """Apply overrides to a loaded scenario: top-level keys replace, tables merge (a component
    table selecting another kind/function replaces the scenario's; a relative
    ``function = "file.py:name"`` in an override is relative to the working directory)."""
    over = {k: v for k, v in overrides.items() if v is not None}
    over = scn._absolute_functions({k: (dict(v) if isinstance(v, dict) else v) for k, v in over.items()}, Path.cwd())
    smp = over.get("sampling")
    if isinstance(smp, dict) and isinstance(sc.get("sampling"), dict) and ({"rate", "dt"} & set(smp)):
        # a rate given over a file's dt (or back) replaces it
        sc = dict(sc, sampling={k: v for k, v in sc["sampling"].items() if k not in ({"rate", "dt"} - set(smp))})
    return scn.validate(scn.merge(sc, over)) if over else scn.validate(sc)


DESIGN_OVERRIDES = {"horizon", "grid_step", "q0", "qd0", "initial", "solver"}
BLOCK_OVERRIDES = {"controller", "observer", "reference", "disturbance", "plant", "saturation"}


def simulate_design(design, *, progress=None, backend="auto", overrides=None):
    """Simulate a :class:`workbench.Design`; return a :class:`SimulationResult` (no files).

    ``overrides``: ``horizon``, ``grid_step``, ``q0``, ``qd0``, ``initial``, ``solver`` and
    parameter blocks ``{block: {name: value}}`` (controller, observer, reference,
    disturbance, plant, saturation). The closed loop and its compiled C are built once per
    design and reused.
    """
    from ..designs import Design

    if not isinstance(design, Design):
        raise WorkbenchError(f"simulate() needs a workbench.Design, got {type(design).__name__}")
    ov = dict(overrides or {})
    from .sampled import TABLES as SAMPLED_TABLES, resolve_settings

    sampled = {k: ov.pop(k) for k in SAMPLED_TABLES if k in ov}
    from .mujoco_plant import plant_kind

    plant = plant_kind(design, ov)  # (kind, mujoco options): pops plant="mujoco" and mujoco={...}
    bad = set(ov) - DESIGN_OVERRIDES - BLOCK_OVERRIDES
    if bad:
        raise WorkbenchError(f"design {design.name}: unknown override(s) {', '.join(sorted(bad))}; known: "
                             + ", ".join(sorted(DESIGN_OVERRIDES | BLOCK_OVERRIDES)))
    cl = design.closed_loop()
    blocks = {k: v for k, v in ov.items() if k in BLOCK_OVERRIDES}
    for k, v in blocks.items():
        if not isinstance(v, dict):
            raise WorkbenchError(f"design {design.name}: override {k}= must be a dict of parameter values, got {v!r}")
    p = design.parameter_values(blocks)
    if ov.get("horizon") is not None or ov.get("grid_step") is not None:
        design = design.with_changes(horizon=ov.get("horizon", design.horizon), grid_step=ov.get("grid_step", design.grid_step))
        design._cl = cl
    x0 = design.initial_state(ov.get("q0"), ov.get("qd0"), ov.get("initial"), p=p)
    solver = design.solver_options()
    if ov.get("solver"):
        bad = set(ov["solver"]) - set(solver)
        if bad:
            raise WorkbenchError(f"design {design.name}: unknown solver key(s) {', '.join(sorted(bad))}")
        solver.update(ov["solver"])
    T = design.horizon
    grid = design.grid()
    breaks = [b for b in cl.breaks(p) if 0 < b < T]
    if breaks:
        grid = np.union1d(grid, breaks)
    check_nominal_mass_matrix(design, cl, grid, p)
    settings = resolve_settings(design, **sampled)  # None: a continuous run
    if settings is None and plant[0] == "mujoco":
        settings = resolve_settings(design, sampling={})
    if settings is not None:
        return _simulate_sampled(design, cl, p, x0, grid, breaks, solver, settings, progress, backend, plant)
    wall0 = time.perf_counter()
    if backend == "vm":
        rhs, kind = cl.rhs, "vm"
    else:
        if getattr(cl, "_compiled", None) is None:
            cl._compiled = rhs_backend(cl.rhs, cl.jac)
        rhs, kind = cl._compiled
    wall_build = time.perf_counter() - wall0
    wall1 = time.perf_counter()
    X, stats = integrate(rhs, x0, p, grid, breaks=breaks, solver=solver, progress=progress, split_state=cl.split_state)
    wall = time.perf_counter() - wall1
    sig = _signals(cl, grid, X, p, outputs=compiled_outputs(cl) if kind == "c" else None)
    parameters, truth = _parameters(design, cl, p, x0, grid, breaks, solver)
    summary = _summary(grid, sig, cl, truth, stats, kind, wall, wall_build)
    return SimulationResult(design.name, grid, sig, parameters, summary, closed_loop=cl)


def _simulate_sampled(design, cl, p, x0, grid, breaks, solver, settings, progress, backend, plant=("model", {})):
    """A sampled-data run (:mod:`workbench.sampled`; on MuJoCo, :mod:`workbench.mujoco_plant`) as a
    :class:`SimulationResult` with ``samples``."""
    from .sampled import run_sampled, sampled_summary, settings_record

    if plant[0] == "mujoco":
        from .mujoco_plant import run_mujoco

        sig, samples, info = run_mujoco(design, cl, p, x0, grid, settings, plant[1], progress=progress, backend=backend)
    else:
        sig, samples, info = run_sampled(design, cl, p, x0, grid, breaks, solver, settings, progress=progress, backend=backend)
    parameters, truth = _parameters(design, cl, p, x0, grid, breaks, solver)
    rec = settings_record(settings)
    parameters["sampling"] = {k: rec[k] for k in ("rate", "dt", "method", "substeps", "delay", "plant_solver", "plant_substeps")}
    parameters["sensor"] = {k: rec[k] for k in ("encoder_counts", "linear_resolution", "noise_std", "velocity_noise_std", "seed")}
    parameters["actuator"] = {k: rec[k] for k in ("u_max", "rate_limit")}
    parameters["solver"]["method"] = {
        "adams": "cvodes Adams, functional iteration, between events (torque held)",
        "bdf": "cvodes BDF, Newton (direct), exact Jacobian, between events (torque held)",
        "rk4": f"{settings['plant_substeps']} fixed RK4 steps per interval between events (torque held; no error control)",
        "dopri5": "Dormand-Prince 5(4), error control, between events (torque held), the whole loop in one compiled call",
    }[settings["plant_solver"]]
    if "plant" in info:
        parameters["plant"] = info["plant"]
        parameters["solver"]["method"] = f"MuJoCo {info['plant']['integrator']}, {info['plant']['timestep']:g} s steps (torque held)"
    with np.errstate(invalid="ignore"):
        summary = _summary(grid, sig, cl, truth, info["stats"], info["backend"], info["wall"], info["wall_build"])
    summary = sampled_summary(summary, samples, info, settings)
    res = SimulationResult(design.name, grid, sig, parameters, summary, closed_loop=cl)
    res.samples = samples
    return res


def _parameters(design, cl, p, x0, grid, breaks, solver):
    """``(res.parameters, true values)`` of a run."""
    T = float(grid[-1])
    values = cl.unpack_params(p)
    truth = {}
    for role, rc in cl.components.items():
        if rc.component.truth is not None:
            truth.update({k: [float(x) for x in np.atleast_1d(v)] for k, v in rc.component.truth(design.robot, values["plant"]).items()})
    parameters = {
        "scenario": design.name,
        "title": design.title,
        "robot": design.robot.name,
        "components": {role: rc.component.name for role, rc in cl.components.items()},
        "observer": cl.observer or "none",
        "horizon": T,
        "grid_step": float(grid[1] - grid[0]) if len(grid) > 1 else T,
        "initial_state": {k: [float(v) for v in np.atleast_1d(val)] for k, val in cl.split_state(x0).items()},
        "parameters": values,
        "true_values": truth,
        "solver": {**solver, "method": "cvodes BDF, Newton (direct), exact Jacobian"},
        "breaks": [float(b) for b in breaks],
    }
    return parameters, truth


def check_nominal_mass_matrix(design, cl, grid, p, *, samples=101):
    """Refuse a robot whose nominal ``M`` is singular on the reference (checked on samples of the
    reference's positions over the horizon: smallest eigenvalue ``<= 1e-12 * max(1, largest)``)."""
    key = (float(grid[0]), float(grid[-1]), np.asarray(p, dtype=float).tobytes())
    done = cl.__dict__.setdefault("_mass_checked", set())
    if key in done:  # the same reference and horizon were checked for this closed loop
        return
    ts = np.linspace(grid[0], grid[-1], min(samples, len(grid)))
    N = len(ts)
    outs = cl.outputs.map(N)(ca.DM(ts).T, ca.DM.zeros(cl.nx, N), ca.repmat(ca.DM(p), 1, N))
    qr = np.array(outs[cl.outputs.name_out().index("qr")])
    Mf = design.robot.symbolic().M
    Ms = np.array(Mf.map(N)(ca.DM(qr)))
    n = cl.n
    for k in range(N):
        Mk = Ms[:, k * n : (k + 1) * n]
        ev = np.linalg.eigvalsh(0.5 * (Mk + Mk.T))
        if not np.all(np.isfinite(ev)) or ev[0] <= 1e-12 * max(1.0, ev[-1]):
            raise WorkbenchError(
                f"design {design.name}: the nominal mass matrix M(q) of robot '{design.robot.name}' is singular on the "
                f"reference at t = {ts[k]:.4g} s (smallest eigenvalue {ev[0]:.3g}); check the URDF's inertias"
            )
    done.add(key)


def _signals(cl, t, X, p, outputs=None):
    parts = cl.split_state(X)
    N = len(t)
    o = _mapped(cl, outputs or cl.outputs, N)(t, X, p)
    names = cl.outputs.name_out()
    sig = {"q": parts["q"], "qd": parts["qd"]}
    for nm in ("qhat", "qdhat"):
        if cl.observer is not None:
            sig[nm] = o[nm]
    for nm in ("qr", "qrd", "tau", "tau_c", "fext"):
        sig[nm] = o[nm]
    for nm, _ in cl.state_layout[2:]:
        if nm not in sig:
            sig[nm] = parts[nm]
    for nm in names[8:]:
        sig.setdefault(nm, o[nm])
    robot = cl.robot
    if robot.nq == robot.nv:
        sig["e"] = sig["qr"] - sig["q"]
        if cl.observer is not None:
            sig["ehat"] = sig["qr"] - sig["qhat"]
            sig["eq"] = sig["q"] - sig["qhat"]
    else:
        diff = _difference_fn(robot)
        sig["e"] = np.array(diff.map(N)(ca.DM(sig["q"]).T, ca.DM(sig["qr"]).T)).T
        if cl.observer is not None:
            sig["ehat"] = np.array(diff.map(N)(ca.DM(sig["qhat"]).T, ca.DM(sig["qr"]).T)).T
            sig["eq"] = np.array(diff.map(N)(ca.DM(sig["qhat"]).T, ca.DM(sig["q"]).T)).T
    if cl.observer is not None:
        sig["eqd"] = sig["qd"] - sig["qdhat"]
    return {k: np.asarray(v, dtype=float).reshape(N, -1) for k, v in sig.items()}


def _mapped(cl, fun, N):
    """``fun`` evaluated at ``N`` points (a :class:`PointMap`), cached on the closed loop
    ``cl`` that owns ``fun`` (building a map costs milliseconds, as much as a short
    integration; repeated runs on one grid reuse it)."""
    cache = cl.__dict__.setdefault("_maps", {})
    key = (id(fun), N)
    if key not in cache:
        cache[key] = (fun, PointMap(fun, N))  # keeps fun alive, so its id stays its own
    return cache[key][1]


class PointMap:
    """``fun(t, x, p)`` at ``N`` points with one shared ``p``, on numpy arrays.

    ``fun.map(N)`` with ``p`` not repeated, evaluated through CasADi's ``FunctionBuffer``
    straight on the numpy arrays (CasADi is column-major, so an ``(N, nx)`` C-ordered state
    history *is* the ``nx x N`` input, and each ``(N, r)`` output array the ``r x N`` result):
    no DM conversion, which costs several times the evaluation itself. Falls back to an
    ordinary call when an input or output is not dense.
    """

    def __init__(self, fun, N):
        self.fun, self.N = fun, N
        self.names = list(fun.name_out())
        self.F = fun.map(f"{fun.name()}_map{N}", "serial", N, [fun.n_in() - 1], [])
        self.dense = all(fun.sparsity_in(i).is_dense() for i in range(fun.n_in())) and all(
            fun.sparsity_out(i).is_dense() and fun.size2_out(i) == 1 for i in range(fun.n_out()))

    def __call__(self, t, X, p):
        """``{output name: (N, size) array}``."""
        t = np.ascontiguousarray(t, dtype=float).reshape(-1)
        X = np.ascontiguousarray(X, dtype=float)
        p = np.ascontiguousarray(p, dtype=float).reshape(-1)
        if X.shape != (self.N, self.fun.size1_in(1)) or t.size != self.N or p.size != self.fun.size1_in(2):
            raise WorkbenchError(f"{self.fun.name()}: expected t ({self.N},), X ({self.N}, {self.fun.size1_in(1)}) and "
                                 f"p ({self.fun.size1_in(2)},); got {t.shape}, {X.shape}, {p.shape}")
        if not self.dense:
            outs = self.F(t[None, :], X.T, p)
            return {nm: np.array(v).T for nm, v in zip(self.names, outs)}
        res = {nm: np.empty((self.N, self.fun.size1_out(i))) for i, nm in enumerate(self.names)}
        buf, run = self.F.buffer()  # one per call: thread-safe, costs microseconds
        for i, a in enumerate((t, X, p)):
            buf.set_arg(i, memoryview(a.reshape(-1)))
        for i, nm in enumerate(self.names):
            buf.set_res(i, memoryview(res[nm].reshape(-1)))
        run()
        return res


def _difference_fn(robot):
    from ..closed_loop import difference

    a, b = ca.SX.sym("a", robot.nq), ca.SX.sym("b", robot.nq)
    return ca.Function("difference", [a, b], [difference(robot, a, b)], ["q0", "q1"], ["dq"])


def _lst(a):
    return [float(v) for v in np.atleast_1d(a)]


def _summary(t, sig, cl, truth, stats, backend, wall, wall_build):
    def rms(a):
        return _lst(np.sqrt(np.mean(a**2, axis=0)))

    last5 = t >= t[-1] - 5
    s = {
        "backend": backend,
        "wall_time_s": wall,
        "build_time_s": wall_build,
        "n_points": int(len(t)),
        "peak_abs_tau": _lst(np.max(np.abs(sig["tau"]), axis=0)),
        "peak_abs_fext": _lst(np.max(np.abs(sig["fext"]), axis=0)),
        "rms_tracking_error": rms(sig["e"]),
        "final_tracking_error": _lst(sig["e"][-1]),
        "max_abs_tracking_error_last_5s": _lst(np.max(np.abs(sig["e"][last5]), axis=0)),
    }
    if cl.observer is not None:
        s.update({
            "rms_position_estimation_error": rms(sig["eq"]),
            "rms_velocity_estimation_error": rms(sig["eqd"]),
            "max_abs_position_estimation_error": _lst(np.max(np.abs(sig["eq"]), axis=0)),
            "max_abs_velocity_estimation_error": _lst(np.max(np.abs(sig["eqd"]), axis=0)),
            "final_position_estimation_error": _lst(sig["eq"][-1]),
            "final_velocity_estimation_error": _lst(sig["eqd"][-1]),
        })
    for role in ("controller", "reference", "disturbance"):
        rc = cl.components.get(role)
        for nm, size in (rc.state_layout if rc else []):
            s[f"final_{nm}"] = float(sig[nm][-1, 0]) if size == 1 else _lst(sig[nm][-1])
    s["true_values"] = truth
    s["saturated_fraction"] = float(np.mean(np.any(np.abs(sig["tau"] - sig["tau_c"]) > 1e-12, axis=1)))
    s["solver_stats"] = dict(stats)
    return s


# ---------------------------------------------------------------------------
def simulate_scenario(sc, *, progress=None, backend="auto"):
    """Simulate a resolved scenario dict (its :class:`workbench.Design`)."""
    from ..designs import design_from_scenario

    return simulate_design(design_from_scenario(sc), progress=progress, backend=backend)


def simulate(design, out=None, *, progress=None, backend="auto", **overrides):
    """Simulate a :class:`workbench.Design` (CVODES on the generated C right-hand side).

    Parameters
    ----------
    design : workbench.Design
    out : path, optional
        Folder for ``trajectory.csv``, ``summary.json`` and the figures (atomic; a new, empty or
        workbench-written folder, see :mod:`workbench.output`).
    **overrides
        ``horizon``, ``grid_step``, ``q0``, ``qd0``, ``initial`` (component states),
        ``solver`` and parameter blocks, e.g. ``controller={"Kp": 50.0}``; ``sampling``,
        ``sensor``, ``actuator`` (tables over the design's own, key by key): a sampled-data
        run, the discrete controller at a fixed rate on the continuous plant
        (:mod:`workbench.sampled`; ``.samples`` and ``summary["status"]``).

    Returns
    -------
    SimulationResult
        ``.t``, ``.x`` (signals ``q, qd, qr, qrd, tau, tau_c, fext``, ``qhat, qdhat`` with an
        observer, the components' states and recorded signals, errors ``e`` (and ``eq, eqd,
        ehat``)), ``.parameters``, ``.summary``.
    """
    if out is not None:
        check_output_dir(out)  # refuse before the work, not after
    res = simulate_design(design, progress=progress, backend=backend, overrides=overrides)
    if out is not None:
        with atomic_output_dir(out, command="workbench simulate") as tmp:
            _write(res, tmp)
        res.out = Path(out).resolve()
    return res


def run_scenario(name_or_path, *, out=None, progress=None, backend="auto", **overrides):
    """Run a scenario by name or path; optionally write its outputs.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        A scenario in :data:`workbench.scenarios.SCENARIO_DIR` or a TOML file.
    out : path, optional
        Folder for ``trajectory.csv``, ``summary.json`` and the figures (written
        atomically: nothing is left on failure).
    progress : callable, optional
        ``progress(t_reached)`` after every integrator segment.
    backend : {"auto", "vm"}
        ``"auto"`` uses the compiled C right-hand side when available.
    **overrides
        Top-level scenario keys (``horizon=2.0``) or tables (``force={"t_on": 1.0}``),
        merged into the scenario before validation.

    Returns
    -------
    SimulationResult
    """
    runner = scn.runner_of(name_or_path)  # a scenario run by its own module (runner = "file.py")
    if runner is not None:
        return runner.run_scenario(name_or_path, out=out, progress=progress, backend=backend, **overrides)
    if out is not None:
        check_output_dir(out)  # refuse before the work, not after
    sc = scn.load_scenario(name_or_path)
    sc = _resolve(sc, overrides)
    if "compare" in sc:
        runs = {}
        for nm in sc["compare"]:
            sub = _resolve(scn.load_scenario(nm), {k: v for k, v in overrides.items()})
            runs[nm] = simulate_scenario(sub, progress=progress, backend=backend)
        first = next(iter(runs.values()))
        summary = {"compare": {nm: r.summary for nm, r in runs.items()}, "backend": first.summary["backend"]}
        summary["comparison"] = _comparison(runs)
        params = {"scenario": sc["name"], "title": sc.get("title", ""), "runs": {nm: r.parameters for nm, r in runs.items()}}
        res = SimulationResult(sc["name"], first.t, first.x, params, summary, runs=runs)
    else:
        res = simulate_scenario(sc, progress=progress, backend=backend)
    if out is not None:
        with atomic_output_dir(out, command="workbench simulate") as tmp:
            _write(res, tmp)
        res.out = Path(out).resolve()
    return res


def _comparison(runs):
    keys = ("peak_abs_tau", "rms_tracking_error", "max_abs_velocity_estimation_error", "max_abs_position_estimation_error")
    return {k: {nm: r.summary[k] for nm, r in runs.items()} for k in keys}


def _write(res, folder):
    folder = Path(folder)
    if res.runs:
        for nm, r in res.runs.items():
            _write_run(r, folder / nm)
        (folder / "summary.json").write_text(
            json.dumps({"parameters": res.parameters, "summary": res.summary}, indent=2, default=_json_default) + "\n"
        )
        comparison_figures(res.runs, folder)
    else:
        _write_run(res, folder)


def _write_run(res, folder):
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cols, data = ["t"], [res.t[:, None]]
    for k, a in res.x.items():
        cols += [f"{k}{i + 1}" if a.shape[1] > 1 else k for i in range(a.shape[1])]
        data.append(a)
    np.savetxt(folder / "trajectory.csv", np.hstack(data), delimiter=",", header=",".join(cols), comments="", fmt="%.10g")
    if res.samples is not None:  # a sampled-data run: what the controller read, computed and applied
        cols, data = ["t"], [res.samples["t"][:, None]]
        for k in ("y", "yd", "tau_c", "tau", "z"):
            a = res.samples[k]
            cols += [f"{k}{i + 1}" for i in range(a.shape[1])]
            data.append(a)
        np.savetxt(folder / "samples.csv", np.hstack(data), delimiter=",", header=",".join(cols), comments="", fmt="%.17g")
    (folder / "summary.json").write_text(
        json.dumps({"parameters": res.parameters, "summary": res.summary}, indent=2, default=_json_default) + "\n"
    )
    run_figures(res, folder)


# ---------------------------------------------------------------------------
def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


#: Below this largest magnitude a panel holds only floating-point round-off (it is flagged and log-scaled).
ROUNDOFF = 1e-9


def _panel(ax, t, curves, ylabel, title=None, *, xlim=None):
    """One panel: curves ``(y, label, style)``, y label with unit, legend outside the plotting area.

    A panel whose largest value is below ``ROUNDOFF`` shows round-off only: it is drawn as
    ``|y|`` on a log scale and says so, instead of magnifying 1e-16 noise into a full-height signal.
    """
    t = np.asarray(t)
    m = np.ones_like(t, dtype=bool) if xlim is None else (t >= xlim[0]) & (t <= xlim[1])
    ys = [np.asarray(y) for y, _, _ in curves]
    peak = max((float(np.nanmax(np.abs(y[m]))) for y in ys if y[m].size), default=0.0)
    roundoff = 0.0 < peak < ROUNDOFF
    for (y, label, style), ya in zip(curves, ys):
        if roundoff:
            ax.semilogy(t, np.maximum(np.abs(ya), 1e-300), style, label=f"|{label}|", lw=1.2)
        else:
            ax.plot(t, ya, style, label=label, lw=1.2)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"|{ylabel.split(' (')[0]}| ({ylabel.split(' (')[1]}" if roundoff and " (" in ylabel else ylabel)
    if roundoff:
        ax.set_ylim(1e-19, 1e-8)
        ax.text(0.02, 0.95, f"round-off only: max = {peak:.1e}", transform=ax.transAxes, va="top", fontsize=8,
                bbox=dict(facecolor="#fff5d6", edgecolor="#c9a400", boxstyle="round,pad=0.2"))
    if xlim is not None:
        ax.set_xlim(*xlim)
        if not roundoff and m.any():
            lo = min(float(np.nanmin(y[m])) for y in ys)
            hi = max(float(np.nanmax(y[m])) for y in ys)
            pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.05
            ax.set_ylim(lo - pad, hi + pad)
    if title:
        ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False)
    return roundoff


def _transient(t, ys, frac=0.03):
    """The zoom window ``(0, t_z)`` when the curves peak in the first ``frac`` of the run (a start-up spike), else None."""
    t = np.asarray(t)
    if t.size < 10 or t[-1] <= 0:
        return None
    early = t <= t[0] + frac * (t[-1] - t[0])
    a = np.max(np.abs(np.column_stack(ys)), axis=1)
    if not early.any() or (~early).sum() < 2:
        return None
    if a[early].max() > 5 * max(a[~early].max(), 1e-300):
        k = int(np.argmax(a))
        t_end = t[min(len(t) - 1, np.searchsorted(t, t[k]) + max(5, int(0.01 * len(t))))]
        tz = max(t_end, 4 * t[k], 2 * (t[1] - t[0]))
        return (float(t[0]), float(min(tz, frac * (t[-1] - t[0]) * 4)))
    return None


def observer_label(parameters):
    """The observer's name for a figure title, or ``"no observer"``."""
    obs = (parameters or {}).get("observer")
    return obs if obs and obs != "none" else "no observer"


def _joint_kind(joint):
    """``"prismatic"`` or ``"revolute"`` (also helical, and anything not prismatic) of a 1-DoF Pinocchio joint model."""
    s = joint.shortname()
    if "Prismatic" in s or s in ("JointModelPX", "JointModelPY", "JointModelPZ"):
        return "prismatic"
    return "revolute"


def joint_positions(model, Q, *, anchor=None):
    """Configurations ``Q`` (``(N, nq)``, rows over time) as the joints' positions for figures.

    Walks the Pinocchio ``model``'s joints: a joint with ``nq == nv`` keeps its coordinates
    (rad or m); a continuous joint (``nq = 2, nv = 1``, Pinocchio's ``(cos, sin)``) becomes its
    angle ``atan2(sin, cos)`` in rad, unwrapped over time; any other joint (``nq != nv``, e.g.
    a quaternion) keeps its raw coordinates, labelled as such. ``anchor`` (the angles of another
    signal at the first time, e.g. the true ``q``): unwrapped angles start on the branch nearest
    to it (so an estimate or a reference is not drawn 2 pi away from the truth).

    Returns ``{"values": (N, m) array, "labels": [y label with unit, ...], "columns": [(kind,
    joint index, coordinate index), ...]}``; without a model, ``Q`` as it is.
    """
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    if model is None:
        return {"values": Q, "labels": [f"coordinate {i + 1}" for i in range(Q.shape[1])],
                "columns": [("coordinate", None, i) for i in range(Q.shape[1])]}
    cols, labels, kinds = [], [], []
    dof = 0
    for j in range(1, model.njoints):
        jm = model.joints[j]
        iq, nq_j, nv_j = jm.idx_q, jm.nq, jm.nv
        if nq_j == nv_j:
            for c in range(nq_j):
                dof += 1
                unit = "m" if nq_j == 1 and _joint_kind(jm) == "prismatic" else "rad"
                cols.append(Q[:, iq + c])
                labels.append(f"joint {dof} position ({unit})" if nq_j == 1 else f"joint {dof} coordinate ({unit})")
                kinds.append(("joint", j, iq + c))
        elif nq_j == 2 and nv_j == 1:  # continuous: (cos, sin)
            dof += 1
            a = np.unwrap(np.arctan2(Q[:, iq + 1], Q[:, iq]))
            if anchor is not None and len(a):
                k = len(cols)
                a = a + 2 * np.pi * np.round((float(anchor[k]) - a[0]) / (2 * np.pi))
            cols.append(a)
            labels.append(f"joint {dof} position (rad)")
            kinds.append(("angle", j, iq))
        else:
            for c in range(nq_j):
                cols.append(Q[:, iq + c])
                labels.append(f"coordinate {iq + c + 1} of joint {model.names[j]} (1)")
                kinds.append(("coordinate", j, iq + c))
            dof += nv_j
    return {"values": np.column_stack(cols) if cols else Q[:, :0], "labels": labels, "columns": kinds}


def joint_velocity_units(model, nv):
    """Units of the ``nv`` velocity coordinates (rad/s, or m/s for a prismatic joint)."""
    if model is None:
        return ["rad/s"] * nv
    units = []
    for j in range(1, model.njoints):
        jm = model.joints[j]
        units += ["m/s" if jm.nv == 1 and jm.nq == 1 and _joint_kind(jm) == "prismatic" else "rad/s"] * jm.nv
    return units


def run_figures(res, folder):
    """PNG panels of a run (one file per figure group), drawn for the signals the design has.

    ``force.png`` (the disturbance, if any; cf. Fig. 5-3), ``positions.png`` (qhat_i, qr_i and
    the true q_i, cf. 5-4/5-5), ``velocities.png`` (cf. 5-6/5-7), ``estimation_errors.png`` (with
    an observer: q - qhat, qd - qdhat, cf. 5-8/5-9, with a zoom on a start-up transient, round-off
    panels flagged on a log scale), ``tracking_errors.png`` (cf. 5-10/5-11), ``torques.png``
    (cf. 5-12) and ``adaptive.png`` (the controller's own states beside the true values the
    component declares, e.g. ahat, etahat, Thetahat of (5.9)-(5.11)). The scenario is named once
    per figure (its title).
    """
    plt = _plt()
    t, x, n = res.t, res.x, res.x["e"].shape[1]
    obs = "qhat" in x
    tag = f"{res.name} ({observer_label(res.parameters)})"

    def save(fig, name, title):
        fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        fig.savefig(Path(folder) / name, dpi=100, bbox_inches="tight")
        plt.close(fig)

    cl = res.closed_loop
    if cl is None or "disturbance" in cl.components:
        fig, ax = plt.subplots(figsize=(6.4, 3.2))
        f = x["fext"]
        lab = "xyz" if f.shape[1] == 3 else [str(i + 1) for i in range(f.shape[1])]
        _panel(ax, t, [(f[:, i], f"F{lab[i]}(t)", "-") for i in range(f.shape[1]) if np.any(f[:, i])]
               or [(f[:, 0], "F = 0", "-")], "Fext (N)")
        save(fig, "force.png", f"external force, {tag}")
    model = cl.robot.model if cl is not None else None
    pos = joint_positions(model, x["q"])  # angles of continuous joints, not their (cos, sin)
    shown = {"q": pos["values"]}
    for k in ("qr", "qhat"):
        if k in x:  # unwrapped from the branch of the true angle at t = 0
            shown[k] = joint_positions(model, x[k], anchor=pos["values"][0])["values"]
    vel_labels = [f"joint {i + 1} velocity ({u})" for i, u in enumerate(joint_velocity_units(model, n))]
    for key, ref, true, nm, what, sig, labels in (
            ("qhat", "qr", "q", "positions", "position", shown, pos["labels"]),
            ("qdhat", "qrd", "qd", "velocities", "velocity", x, vel_labels)):
        m = len(labels)
        fig, axs = plt.subplots(m, 1, figsize=(6.4, 2.6 * m), squeeze=False)
        for i in range(m):
            cur = ([(sig[key][:, i], f"{key}{i + 1}", "-")] if obs else []) + [
                (sig[ref][:, i], f"{ref}{i + 1}", "--"), (sig[true][:, i], f"{true}{i + 1} (true)", ":")]
            _panel(axs[i, 0], t, cur, labels[i])
        save(fig, f"{nm}.png", f"{'estimated and ' if obs else ''}reference {what}s, {tag}")
    if obs:
        eq = [(x["eq"][:, i], f"q{i + 1} - qhat{i + 1}", "-") for i in range(n)]
        eqd = [(x["eqd"][:, i], f"qd{i + 1} - qdhat{i + 1}", "-") for i in range(n)]
        zoom = _transient(t, [c[0] for c in eq + eqd])
        ncol = 2 if zoom else 1
        fig, axs = plt.subplots(2, ncol, figsize=(6.4 * ncol, 5.2), squeeze=False)
        _panel(axs[0, 0], t, eq, "q - qhat (rad)", "position estimation error")
        _panel(axs[1, 0], t, eqd, "qd - qdhat (rad/s)", "velocity estimation error")
        if zoom:
            _panel(axs[0, 1], t, eq, "q - qhat (rad)", f"zoom on the start-up transient, t <= {zoom[1]:.3g} s", xlim=zoom)
            _panel(axs[1, 1], t, eqd, "qd - qdhat (rad/s)", f"zoom, t <= {zoom[1]:.3g} s", xlim=zoom)
        save(fig, "estimation_errors.png", f"estimation errors, {tag}")
    fig, axs = plt.subplots(2, 1, figsize=(6.4, 5.2))
    cur = [(x["ehat"][:, i], f"qr{i + 1} - qhat{i + 1}", "-") for i in range(n)] if obs else []
    _panel(axs[0], t, cur + [(x["e"][:, i], f"qr{i + 1} - q{i + 1} (true)", ":") for i in range(n)],
           "position tracking error (rad)")
    vel = "qdhat" if obs else "qd"
    ed = x["qrd"] - x[vel]
    _panel(axs[1], t, [(ed[:, i], f"qrd{i + 1} - {vel}{i + 1}", "-") for i in range(n)], "velocity tracking error (rad/s)")
    save(fig, "tracking_errors.png", f"tracking errors, {tag}")
    fig, ax = plt.subplots(figsize=(6.4, 3.2))
    _panel(ax, t, [(x["tau"][:, i], f"tau{i + 1}", "-") for i in range(n)], "applied torque (N m)")
    save(fig, "torques.png", f"applied torque, {tag}")
    rc = cl.components.get("controller") if cl is not None else None
    states = rc.state_layout if rc else []
    if states:
        truth = res.summary.get("true_values", {})
        scal = [k for k, s_ in states if s_ == 1]
        vec = [k for k, s_ in states if s_ > 1]
        rows = (1 if scal else 0) + len(vec)
        fig, axs = plt.subplots(rows, 1, figsize=(6.4, 2.6 * rows), squeeze=False)
        r = 0
        if scal:
            _panel(axs[0, 0], t, [(x[k][:, 0], k, "-") for k in scal], "state value (SI)", "scalar states")
            r = 1
        for k in vec:
            cur = [(x[k][:, i], f"{k}{i + 1}", "-") for i in range(x[k].shape[1])]
            cur += [(np.full_like(t, v), f"{k}{i + 1} (true)", ":") for i, v in enumerate(truth.get(k, []))]
            _panel(axs[r, 0], t, cur, f"{k} (SI)", f"{k}" + (" and its true value" if k in truth else ""))
            r += 1
        save(fig, "adaptive.png", f"controller states ({rc.component.name}), {tag}")


def comparison_figures(runs, folder):
    """Section 5.7 style: the runs side by side (torques, tracking and estimation errors)."""
    plt = _plt()
    names = list(runs)
    rows = (("tau", "applied torque (N m)", "tau"), ("ehat", "qr - qhat (rad)", "qr - qhat"), ("eqd", "qd - qdhat (rad/s)", "qd - qdhat"))
    fig, axs = plt.subplots(len(rows), len(names), figsize=(6.4 * len(names), 2.8 * len(rows)), squeeze=False)
    for j, nm in enumerate(names):
        r = runs[nm]
        for i, (key, ylabel, lab) in enumerate(rows):
            a = r.x[key]
            _panel(axs[i, j], r.t, [(a[:, k], f"{lab}, joint {k + 1}", "-") for k in range(a.shape[1])], ylabel,
                   nm if i == 0 else None)
    fig.tight_layout()
    fig.savefig(Path(folder) / "comparison.png", dpi=100, bbox_inches="tight")
    plt.close(fig)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(type(o).__name__)
# ---------------------------------------------------------------------------
@click.command("simulate")
@click.option("--scenario", "scenario", default=None, help="Scenario name (see --list) or a TOML path.")
@click.option("--design", "design_file", default=None, type=click.Path(path_type=Path),
              help="A design file: a Python module whose design() returns a workbench.Design.")
@click.option("--out", "out_dir", default=None, type=click.Path(path_type=Path),
              help="Output folder [default: simulations/<scenario or design>].")
@click.option("--list", "list_only", is_flag=True, help="List the known scenarios and exit.")
@click.option("--rate", type=float, default=None, help="Sampled-data run: the controller's rate (Hz) [sampling.rate].")
@click.option("--step-method", type=click.Choice(["euler", "rk4", "zoh"]), default=None,
              help="Discretization of the controller and observer [sampling.method, default rk4].")
@click.option("--substeps", type=int, default=None, help="RK4 steps per period [sampling.substeps].")
@click.option("--delay", type=float, default=None, help="Computation delay in whole samples [sampling.delay].")
@click.option("--plant-solver", type=click.Choice(["adams", "bdf", "rk4", "dopri5"]), default=None,
              help="The plant between samples: CVODES adams (default) or bdf, fixed-step rk4, or dopri5 (error "
                   "controlled, the whole loop compiled) [sampling.plant_solver].")
@click.option("--encoder-counts", type=float, default=None, help="Encoder counts per revolution, 0 = exact [sensor.encoder_counts].")
@click.option("--noise-std", type=float, default=None, help="Position noise std (rad) [sensor.noise_std].")
@click.option("--velocity-noise-std", type=float, default=None, help="Velocity noise std (rad/s) [sensor.velocity_noise_std].")
@click.option("--seed", type=int, default=None, help="Seed of the sensor noise [sensor.seed].")
@click.option("--u-max", default=None, help="Actuator saturation (N m): V or V1,V2,... [actuator.u_max].")
@click.option("--rate-limit", default=None, help="Actuator rate limit (N m/s): V or V1,V2,... [actuator.rate_limit].")
@click.option("--plant", "plant_kind", type=click.Choice(["model", "mujoco"]), default=None,
              help="The plant of a sampled-data run: the workbench's model or MuJoCo's physics [plant.kind; options in [mujoco]].")
def simulate_command(scenario, design_file, out_dir, list_only, rate, step_method, substeps, delay, plant_solver,
                     encoder_counts, noise_std, velocity_noise_std, seed, u_max, rate_limit, plant_kind):
    """Simulate a scenario (chapter 5 or 6 of the study, or your own) or a design file with CVODES on the
    generated C; write trajectory.csv, summary.json, figures.

    Any of --rate, --step-method, --delay, --plant-solver, --encoder-counts, --noise-std, --seed, --u-max, --rate-limit
    makes it a sampled-data run (the discrete controller at a fixed rate on the continuous plant; see
    workbench.sampled); they go over the scenario's [sampling], [sensor], [actuator] tables."""
    sampled = _sampled_options(rate=rate, method=step_method, substeps=substeps, delay=delay, plant_solver=plant_solver,
                               encoder_counts=encoder_counts, noise_std=noise_std,
                               velocity_noise_std=velocity_noise_std, seed=seed, u_max=u_max, rate_limit=rate_limit)
    if plant_kind is not None:
        sampled["plant"] = {"kind": plant_kind}
    if list_only:
        for nm in scn.list_scenarios():
            try:
                title = scn.load_scenario(nm).get("title", "")
            except WorkbenchError as exc:
                title = f"(invalid: {exc})"
            click.echo(f"{nm:20s} {title}")
        return
    if scenario and design_file:
        raise WorkbenchError("give --scenario or --design, not both")
    if not scenario and not design_file:
        raise WorkbenchError("give --scenario NAME, --design FILE (or --list); known scenarios: " + ", ".join(scn.list_scenarios()))
    from tqdm import tqdm

    if design_file:
        from ..designs import load_design

        design = load_design(design_file)
        name, total, subs = design.name, float(design.horizon), None
    else:
        sc = scn.load_scenario(scenario)
        name = sc["name"]
        subs = sc.get("compare")
        total = sum(float(scn.load_scenario(s).get("horizon", 0.0)) for s in subs) if subs else float(sc.get("horizon", 0.0))
    out = out_dir if out_dir is not None else Path("simulations") / name  # simulate / run_scenario refuse a bad one first
    state = {"done": 0.0, "last": 0.0}
    with tqdm(total=total, unit="s", desc=name, file=sys.stderr, leave=False, disable=None,
              bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s simulated [{elapsed}]") as bar:
        def progress(t):
            if t < state["last"]:  # a new run of a comparison
                state["done"] += state["last"]
            state["last"] = t
            bar.n = min(total, state["done"] + t)
            bar.refresh()

        import warnings

        from .sampled import SampledDataWarning

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", SampledDataWarning)
            if design_file:
                res = simulate(design, out, progress=progress, **sampled)
            else:
                res = run_scenario(scenario, out=out, progress=progress, **sampled)
    for w in caught:
        if issubclass(w.category, SampledDataWarning):
            click.echo(f"workbench: warning: {w.message}", err=True)
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    s = res.summary
    if res.runs:
        for nm, r in res.runs.items():
            click.echo(f"{nm}: peak |tau| = {_fmtv(r.summary['peak_abs_tau'])} N m, "
                       f"rms tracking error = {_fmtv(r.summary['rms_tracking_error'])} rad")
    else:
        if res.samples is not None:
            sp = s["sampling"]
            on = f" on MuJoCo {res.parameters['plant']['integrator']}" if "plant" in res.parameters else ""
            click.echo(f"{res.name}: sampled at {sp['rate']:g} Hz ({sp['method']}, delay {sp['delay']}){on}, "
                       f"{s['n_samples']} samples, backend {s['backend']}, {s['wall_time_s']:.2f} s wall; status {s['status']}; "
                       f"peak |tau| = {_fmtv(s['peak_abs_tau'])} N m; rms tracking error = {_fmtv(s['rms_tracking_error'])} rad")
        else:
            click.echo(f"{res.name}: backend {s['backend']}, {s['solver_stats'].get('nsteps', '?')} steps, "
                       f"{s['wall_time_s']:.2f} s wall; peak |tau| = {_fmtv(s['peak_abs_tau'])} N m; "
                       f"rms tracking error = {_fmtv(s['rms_tracking_error'])} rad")
    click.echo(f"wrote {out}")


def _sampled_options(**kw):
    """The CLI's sampled-data flags as ``{"sampling": {...}, "sensor": {...}, "actuator": {...}}``
    (only the tables with a flag given)."""
    def vec(text, what):
        if text is None:
            return None
        try:
            v = [float(x) for x in str(text).split(",")]
        except ValueError:
            raise WorkbenchError(f"--{what} must be a number or comma-separated numbers, got {text!r}") from None
        return v[0] if len(v) == 1 else v

    tabs = {"sampling": {"rate": kw["rate"], "method": kw["method"], "substeps": kw["substeps"], "delay": kw["delay"],
                         "plant_solver": kw["plant_solver"]},
            "sensor": {"encoder_counts": kw["encoder_counts"], "noise_std": kw["noise_std"],
                       "velocity_noise_std": kw["velocity_noise_std"], "seed": kw["seed"]},
            "actuator": {"u_max": vec(kw["u_max"], "u-max"), "rate_limit": vec(kw["rate_limit"], "rate-limit")}}
    out = {}
    for name, tab in tabs.items():
        tab = {k: v for k, v in tab.items() if v is not None}
        if tab:
            out[name] = tab
    return out


def _fmtv(v):
    return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"
