"""A run's signals and summary from its state history on the output grid.

Signals (arrays ``(len(t), k)``): ``q, qd`` (plant), ``qhat, qdhat`` (observer), ``qr, qrd``
(reference), ``tau`` (applied), ``tau_c`` (commanded, differs only with saturation), ``fext``
(3-D, world axes), the components' states and recorded signals, and the errors ``e = qr - q``
(tracking), ``ehat = qr - qhat`` (tracking seen through the observer), ``eq = q - qhat`` and
``eqd = qd - qdhat`` (estimation errors). The summary: peaks, RMS and final errors, solver
statistics, backend, wall time; :func:`flatten_summary` makes it one sweep row.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import WorkbenchError

__all__ = ["compiled_outputs", "run_parameters", "closed_loop_signals", "PointMap", "difference_function", "run_summary",
           "SKIP_SUMMARY_KEYS", "flatten_summary"]

#: Summary keys that are not per-run metrics (backend, timing, nested data).
SKIP_SUMMARY_KEYS = ("backend", "wall_time_s", "build_time_s", "n_points", "true_values", "solver_stats")


def compiled_outputs(cl):
    """The closed loop's ``outputs`` Function as compiled C (no derivatives; cached on ``cl``),
    or the Function itself when no compiler is available."""
    def build():
        try:
            from ..codegen import compiled

            return compiled(cl.outputs, jacobian=False, opt="-O1", progress=False)
        except WorkbenchError:
            return cl.outputs

    return cl.cached("compiled_outputs", build)


def run_parameters(design, cl, p, x0, grid, breaks, solver):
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
    if design.robot.drive.terms:  # the model's drive terms (workbench.model.drive)
        parameters["drive"] = design.robot.drive.as_dict()
    pr = cl.plant_robot
    if pr is not None and pr is not design.robot:
        parameters["plant_robot"] = {"name": pr.name, "urdf": pr.urdf.name, "drive": pr.drive.as_dict()}
    return parameters, truth


def closed_loop_signals(cl, t, X, p, outputs=None):
    """The signals of a run (module docstring): ``{name: (len(t), k) array}`` from the closed loop
    ``cl``'s state history ``X`` (``len(t) x nx``) and parameters ``p``; ``outputs`` the outputs
    Function to evaluate (default ``cl.outputs``; e.g. its compiled C, :func:`compiled_outputs`)."""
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
        diff = difference_function(robot)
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
    cache = cl.cached("maps", dict)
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


def difference_function(robot):
    """``difference(q0, q1) -> dq``: the tangent difference of two configurations of ``robot`` as a
    CasADi Function (:func:`workbench.loop.closed_loop.difference`; ``q1 - q0`` when ``nq == nv``)."""
    from ..loop.closed_loop import difference

    a, b = ca.SX.sym("a", robot.nq), ca.SX.sym("b", robot.nq)
    return ca.Function("difference", [a, b], [difference(robot, a, b)], ["q0", "q1"], ["dq"])


def _lst(a):
    return [float(v) for v in np.atleast_1d(a)]


def run_summary(t, sig, cl, truth, stats, backend, wall, wall_build):
    """A run's summary (``res.summary``) from its grid ``t`` and signals ``sig``: peak ``|tau|`` and
    ``|fext|``, RMS, final and last-5-s tracking errors, estimation errors with an observer, the
    components' final states, the true values ``truth``, the saturated fraction, the solver's
    ``stats``, ``backend`` and the wall times."""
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


def flatten_summary(summary):
    """A run's summary as one flat row of metrics: ``key[i]`` per entry of a list, ``key`` per
    number (booleans and the :data:`SKIP_SUMMARY_KEYS` left out)."""
    row = {}
    for k, v in summary.items():
        if k in SKIP_SUMMARY_KEYS:
            continue
        if isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                row[f"{k}[{i}]"] = float(x)
        elif isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
            row[k] = float(v)
    return row
