"""Simulation of the chapter-6 synchronization scenarios (``kind = "sync"`` TOML files).

A sync scenario (``derivations/khan2015/scenarios/ch6-*.toml``) has the top-level keys
``kind = "sync"``, ``title``, ``description``, ``robot``, ``arms`` (p), ``loop``
(``"exact" | "estimated"``, ``sync.py``), ``observer_form`` (``"6.50" | "5.29"``),
``jacobian`` (``"block" | "exact"``, what CVODES's Newton uses), ``newton`` (loop
iterations), ``horizon``, ``grid_step`` and the tables ``[coupling]`` (``kind``, ``gain`` or
``table``, :func:`workbench.loop.coupling.coupling_table`), ``[initial]`` (``q``, ``qd`` of every arm,
``q1``: the first joint's initial angle per arm, ``x1hat_offset``, ``x2hat_offset``,
``ahat``, ``etahat``, ``Thetahat``), ``[controller]``, ``[observer_gains]``, ``[force]``,
``[reference]``, ``[plant]`` (blocks of :func:`khan2015.sync_loop.build_sync_loop`) and
``[solver]`` (``abstol``, ``reltol``, ``max_num_steps``).

``q1`` with fewer entries than arms is spread evenly: arm ``i`` of ``p`` starts at
``q1[0] + (q1[-1] - q1[0]) i / (p - 1)`` (so the thesis's 0.5, 0.55, 0.6 for p = 3).

Signals of a result (``SyncResult.x``): per-arm arrays shaped ``(len(t), p, n)``: ``q, qd``
(plant), ``qhat, qdhat`` (observers), ``qr, qrd, qrdd`` (the arms' references
(6.18)-(6.20)), ``qdd`` (plant accelerations), ``xhat_ddot`` (observers' acceleration
estimates (6.50)), ``tau``, ``S`` (6.21), ``eps = qr - q`` (6.17, true), ``epshat = qr -
qhat`` (as the controller sees it), ``eq = q - qhat``, ``eqd = qd - qdhat``; ``(len(t), p)``:
``ahat, etahat``; ``(len(t), p, ntheta)``: ``Thetahat``; ``(len(t), n)``: ``qd_des,
qd_des_dot`` (the common desired trajectory); ``(len(t), 3)``: ``fext``; ``(len(t),)``:
``loop_residual``; and ``sync = q_i - q_j`` for the pairs ``i < j`` (``(len(t), npairs,
n)``, pairs in ``parameters["pairs"]``).
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from workbench.errors import WorkbenchError
from workbench.io.output import atomic_output_dir

from .sync_figures import animate, loop_comparison_figure, sync_figures, write
from .sync_scenarios import DEFAULT_SOLVER, PARAM_TABLES, check_params, is_sync_scenario, list_sync_scenarios, load_sync_scenario, resolve

__all__ = [
    "SyncResult",
    "is_sync_scenario",
    "list_sync_scenarios",
    "load_sync_scenario",
    "run_sync_scenario",
    "simulate_sync",
    "integrate",
    "cvodes_rhs",
    "sync_figures",
    "loop_comparison_figure",
    "animate",
    "codegen_scenario",
    "loop_difference",
    "resolve",
    "DEFAULT_SOLVER",
]

#: bench/bench_sync.py's name for :func:`resolve`.
_resolve = resolve



@dataclass
class SyncResult:
    """Result of :func:`run_sync_scenario` (module docstring for the signals)."""

    name: str
    t: np.ndarray
    x: dict
    parameters: dict
    summary: dict
    runs: dict = field(default_factory=dict)
    loop: object = None
    out: object = None


# ---------------------------------------------------------------------------
def _build(sc):
    from workbench.model.robots import load_robot
    from .sync_loop import build_sync_loop

    robot = load_robot(sc["robot"])
    p = int(sc["arms"])
    values = {PB: sc[T] for T, PB in PARAM_TABLES.items() if T in sc}
    sl = build_sync_loop(robot, p, coupling=sc.get("coupling"), loop=sc.get("loop", "exact"),
                         observer_form=sc.get("observer_form", "6.50"), newton=int(sc.get("newton", 5)),
                         jacobian=sc.get("jacobian", "block"))
    try:
        par = sl.pack_params(values)
    except WorkbenchError as exc:
        raise WorkbenchError(f"scenario {sc['name']}: {exc}") from None
    resolved = sl.unpack_params(par)
    check_params(sc["name"], resolved)
    n = sl.n
    ini = dict(sc.get("initial", {}))
    try:
        q = np.asarray(ini.get("q", [0.0] * n), dtype=float)
        qd = np.asarray(ini.get("qd", [0.0] * n), dtype=float)
        x1o = np.asarray(ini.get("x1hat_offset", [0.0] * n), dtype=float)
        x2o = np.asarray(ini.get("x2hat_offset", [0.0] * n), dtype=float)
        if any(a.shape != (n,) for a in (q, qd, x1o, x2o)):
            raise WorkbenchError(f"initial q, qd, x1hat_offset, x2hat_offset must have {n} entries each")
        Q = np.tile(q, (p, 1))
        if "q1" in ini:
            q1 = np.atleast_1d(np.asarray(ini["q1"], dtype=float))
            if q1.size == 0:
                raise WorkbenchError("initial q1 must not be empty")
            Q[:, 0] = q1 if q1.size == p else np.linspace(q1[0], q1[-1], p)
        QD = np.tile(qd, (p, 1))
        x0 = sl.initial_state(Q, QD, x1hat=Q + x1o, x2hat=QD + x2o, ahat=float(ini.get("ahat", 0.02)),
                              etahat=float(ini.get("etahat", 0.0)), Thetahat=ini.get("Thetahat"))
    except (TypeError, ValueError) as exc:
        raise WorkbenchError(f"scenario {sc['name']}: bad [initial] value: {exc}") from None
    except WorkbenchError as exc:
        raise WorkbenchError(f"scenario {sc['name']}: {exc}") from None
    return robot, sl, par, x0, resolved


def integrate(rhs, x0, p, grid, *, breaks=(), solver=None, progress=None, linear_solver="csparse", split_state=None):
    """CVODES (BDF, Newton with the Jacobian ``rhs`` reports) over ``grid``; breaks start new calls.

    :func:`workbench.sim.simulation.integrate` with the sparse linear solver and this module's solver
    defaults. Returns ``(X (len(grid), nx), stats)``; raises :class:`WorkbenchError` on failure.
    """
    from workbench.sim.simulation import integrate as _integrate

    opts = dict(DEFAULT_SOLVER)
    opts.update(solver or {})
    return _integrate(rhs, x0, p, grid, breaks=breaks, solver=opts, progress=progress, split_state=split_state,
                      linear_solver=linear_solver)


#: ``backend="auto"`` compiles the right-hand side to C only below this many SX operations
#: (gcc -O2 on larger straight-line code takes minutes; the VM is used instead).
AUTO_C_MAX_OPS = 60000


def cvodes_rhs(sl, backend="auto"):
    """``(rhs, kind, keep)`` for :func:`integrate`: compiled C (``"c"``, or ``"auto"`` below
    :data:`AUTO_C_MAX_OPS` operations) or the VM; with the block Jacobian on the VM, a
    :class:`workbench.sim.integrate.SparseJacobianRHS` (``keep`` holds it alive): the coupling makes
    the SX Function's structural Jacobian dense even when its ``custom_jacobian`` is block-diagonal."""
    if backend == "auto" and sl.rhs.n_instructions() > AUTO_C_MAX_OPS:
        backend = "vm"
    if backend != "vm":
        from workbench.sim.simulation import rhs_backend

        rhs, kind = rhs_backend(sl.rhs)
        return rhs, kind, None
    if sl.jacobian == "block":
        from workbench.sim.integrate import SparseJacobianRHS

        cb = SparseJacobianRHS(sl.rhs, sl.rhs.jacobian(), name="sync_rhs_block")
        return cb, "vm", cb
    return sl.rhs, "vm", None


def simulate_sync(sc, *, progress=None, backend="auto"):
    """Simulate a resolved sync scenario; return a :class:`SyncResult` (no files)."""
    from .sync import check_well_posed
    from .sync_loop import loop_blocks

    robot, sl, par, x0, resolved = _build(sc)
    A, T = loop_blocks(sl, 0.0, x0, par)
    cond0 = check_well_posed(A, T, sl.K)  # raises if the loop of (6.20) is ill posed at t = 0
    Tend, dt = float(sc["horizon"]), float(sc["grid_step"])
    grid = np.linspace(0.0, Tend, int(round(Tend / dt)) + 1)
    t_on = resolved["force"]["t_on"][0]
    breaks = []
    if any(abs(a) > 0 for a in resolved["force"]["amplitude"]) and 0 < t_on < Tend:
        grid = np.union1d(grid, [t_on])
        breaks = [t_on]
    w0 = time.perf_counter()
    rhs, kind, _keep = cvodes_rhs(sl, backend)
    wall_build = time.perf_counter() - w0
    solver = dict(DEFAULT_SOLVER)
    solver.update(sc.get("solver", {}))
    w1 = time.perf_counter()
    X, stats = integrate(rhs, x0, par, grid, breaks=breaks, solver=solver, progress=progress)
    wall = time.perf_counter() - w1
    sig = signals(sl, grid, X, par)
    conds = _conditions(sl, grid, X, par)
    p, n = sl.p, sl.n
    pairs = [[i, j] for i in range(p) for j in range(i + 1, p)]
    parameters = {
        "scenario": sc["name"], "title": sc.get("title", ""), "kind": "sync", "robot": sc["robot"], "arms": p,
        "loop": sl.loop, "observer_form": sl.observer_form, "jacobian": sl.jacobian, "newton": sl.newton,
        "horizon": Tend, "grid_step": dt,
        "coupling": {"spec": sc.get("coupling", "default all-to-all 0.5"), "K": sl.K.tolist()},
        "initial_state": {k: v.tolist() for k, v in sl.split_state(x0).items()},
        "parameters": resolved, "theta_true": sl.theta_true(par).tolist(),
        "solver": {**solver, "method": f"cvodes BDF, Newton (direct, csparse), {sl.jacobian} Jacobian"},
        "breaks": breaks, "pairs": pairs,
    }
    summary = _summary(grid, sig, sl, stats, kind, wall, wall_build, cond0, conds)
    return SyncResult(sc["name"], grid, sig, parameters, summary, loop=sl)


def signals(sl, t, X, par):
    """Named signals of a trajectory (module docstring)."""
    N, p, n = len(t), sl.p, sl.n
    parts = sl.split_state(X)
    outs = sl.outputs.map(N)(ca.DM(t).T, ca.DM(X).T, ca.repmat(ca.DM(par), 1, N))
    names = sl.outputs.name_out()
    o = {}
    for nm, v in zip(names, outs):
        a = np.array(v)
        if nm in ("tau", "qr", "qrd", "qrdd", "qdd", "xhat_ddot", "S"):
            o[nm] = a.reshape(n, p, N, order="F").transpose(2, 1, 0)
        elif nm == "fext":
            o[nm] = a.T
        elif nm == "loop_residual":
            o[nm] = a.ravel()
    ps = sl.param_slices()
    A_, w, ph, off = (par[ps[f"reference.{k}"]] for k in ("amplitude", "omega", "phase", "offset"))
    arg = np.outer(t, w) + ph
    sig = {"q": parts["q"], "qd": parts["qd"], "qhat": parts["x1hat"], "qdhat": parts["x2hat"],
           "qr": o["qr"], "qrd": o["qrd"], "qrdd": o["qrdd"], "qdd": o["qdd"], "xhat_ddot": o["xhat_ddot"],
           "tau": o["tau"], "S": o["S"], "fext": o["fext"], "loop_residual": o["loop_residual"],
           "ahat": parts["ahat"][..., 0], "etahat": parts["etahat"][..., 0], "Thetahat": parts["Thetahat"],
           "qd_des": off + A_ * np.sin(arg), "qd_des_dot": A_ * w * np.cos(arg)}
    sig["eps"] = sig["qr"] - sig["q"]
    sig["epshat"] = sig["qr"] - sig["qhat"]
    sig["eq"] = sig["q"] - sig["qhat"]
    sig["eqd"] = sig["qd"] - sig["qdhat"]
    iu, ju = np.triu_indices(p, 1)
    sig["sync"] = sig["q"][:, iu, :] - sig["q"][:, ju, :]
    return sig


def _conditions(sl, t, X, par, k=21):
    """Condition numbers of the linearised loop at ``k`` grid points (raises if ill posed)."""
    from .sync import check_well_posed
    from .sync_loop import loop_blocks

    idx = np.unique(np.linspace(0, len(t) - 1, k).astype(int))
    return [float(check_well_posed(*loop_blocks(sl, t[i], X[i], par), sl.K)) for i in idx]


def _lst(a):
    return np.asarray(a, dtype=float).tolist()


def _summary(t, sig, sl, stats, backend, wall, wall_build, cond0, conds):
    def rms(a):
        return np.sqrt(np.mean(a**2, axis=0))

    last = t >= t[-1] - 1.0
    s = {
        "loop": sl.loop, "observer_form": sl.observer_form, "jacobian": sl.jacobian, "backend": backend,
        "wall_time_s": wall, "build_time_s": wall_build, "n_points": int(len(t)), "arms": sl.p,
        "peak_abs_tau": _lst(np.max(np.abs(sig["tau"]), axis=(0, 1))),
        "peak_abs_tau_arm_joint": _lst(np.max(np.abs(sig["tau"]), axis=0)),
        "peak_abs_tau_per_arm": _lst(np.max(np.abs(sig["tau"]), axis=(0, 2))),
        "peak_abs_fext": _lst(np.max(np.abs(sig["fext"]), axis=0)),
        "rms_tracking_error": _lst(np.sqrt(np.mean(sig["eps"] ** 2, axis=(0, 1)))),
        "rms_sync_tracking_error": _lst(rms(sig["eps"])),
        "final_sync_tracking_error": _lst(sig["eps"][-1]),
        "rms_desired_tracking_error": _lst(rms(sig["q"] - sig["qd_des"][:, None, :])),
        "max_abs_desired_tracking_error_last_1s": _lst(np.max(np.abs(sig["q"] - sig["qd_des"][:, None, :])[last], axis=0)),
        "max_abs_sync_error": _lst(np.max(np.abs(sig["sync"]), axis=(0, 1))) if sig["sync"].size else [],
        "max_abs_sync_error_last_1s": _lst(np.max(np.abs(sig["sync"][last]), axis=(0, 1))) if sig["sync"].size else [],
        "max_abs_position_estimation_error": _lst(np.max(np.abs(sig["eq"]), axis=(0, 1))),
        "max_abs_velocity_estimation_error": _lst(np.max(np.abs(sig["eqd"]), axis=(0, 1))),
        "max_loop_residual": float(np.max(sig["loop_residual"])),
        "loop_solved": bool(np.max(sig["loop_residual"]) <= 1e-8 * (1 + np.max(np.abs(sig["tau"])))),
        "loop_condition_number": {"t0": cond0, "max_sampled": max(conds), "samples": len(conds)},
        "max_abs_acceleration_estimate_error": _lst(np.max(np.abs(sig["qdd"] - sig["xhat_ddot"]), axis=(0, 1))),
        "final_ahat": _lst(sig["ahat"][-1]), "final_etahat": _lst(sig["etahat"][-1]),
        "final_Thetahat": _lst(sig["Thetahat"][-1]), "Theta_true": _lst(sl.theta_true()),
        "solver_stats": dict(stats),
    }
    return s


def loop_difference(a, b):
    """How much two runs (e.g. ``exact`` and ``estimated``) differ: max and RMS of signal differences."""
    out = {}
    for key, unit in (("q", "rad"), ("qd", "rad/s"), ("tau", "N m"), ("qrdd", "rad/s^2"), ("sync", "rad"), ("eps", "rad")):
        d = a.x[key] - b.x[key]
        out[key] = {"max_abs": float(np.max(np.abs(d))), "rms": float(np.sqrt(np.mean(d**2))), "unit": unit,
                    "max_abs_ref": float(np.max(np.abs(a.x[key])))}
    return out


# ---------------------------------------------------------------------------
def run_sync_scenario(name_or_path, *, out=None, progress=None, backend="auto", compare_loops=None,
                      animation=True, figures=True, **overrides):
    """Run a sync scenario; optionally write its outputs (atomically).

    Parameters
    ----------
    name_or_path : str or path
    out : path, optional
        Folder for ``trajectory.csv``, ``signals.npz``, ``summary.json``, the PNG panels
        ``fig6-07_force.png`` ... ``fig6-22_torques.png`` and ``animation.gif``.
    backend : {"auto", "vm", "c"}
        ``"auto"``: compiled C below :data:`AUTO_C_MAX_OPS` right-hand-side operations, else the VM.
    compare_loops : bool, optional
        Also run the other loop resolution and record the difference (``summary["loop_comparison"]``,
        ``loop_comparison.png``); default: the scenario's ``compare_loops`` (false if absent).
    figures : bool
        ``False``: the data files only (no PNG panels, no animation).
    **overrides
        Top-level keys (``arms=5`` or ``robots=5``, ``horizon=1.0``, ``loop="estimated"``) or tables.
    """
    if out is not None:
        from workbench.io.output import check_output_dir

        check_output_dir(out)  # refuse before the work, not after
    sc = resolve(load_sync_scenario(name_or_path), overrides)
    res = simulate_sync(sc, progress=progress, backend=backend)
    if compare_loops is None:
        compare_loops = bool(sc.get("compare_loops", False))
    if compare_loops:
        other = "estimated" if res.parameters["loop"] == "exact" else "exact"
        res2 = simulate_sync(resolve(sc, {"loop": other}), progress=progress, backend=backend)
        res.runs[res.parameters["loop"]] = res
        res.runs[other] = res2
        res.summary["loop_comparison"] = {"other": other, "difference": loop_difference(res, res2),
                                          "other_summary": res2.summary}
    if out is not None:
        with atomic_output_dir(out, command="workbench simulate") as tmp:
            write(res, tmp, animation=animation and figures, figures=figures)
        res.out = Path(out).resolve()
    return res


# ---------------------------------------------------------------------------
def codegen_scenario(scenario, out_dir, *, echo=print, **overrides):
    """``workbench codegen --scenario NAME``: the p-arm closed loop of a sync scenario into the C bundle.

    The bundle (:func:`workbench.codegen.generate_bundle`) holds the robot's model Functions,
    ``sync_rhs`` (the p-arm closed-loop right-hand side, loop resolution of the scenario),
    ``sync_jac`` (the Jacobian CVODES uses), ``sync_controller`` ((6.18)-(6.28), accelerations
    as input) and ``sync_outputs``; ``functions.json`` gets a ``"sync"`` section with the
    state/parameter layouts, the scenario's parameter vector and initial state.
    """
    from workbench.codegen import generate_bundle
    from .sync import sync_controller

    sc = resolve(load_sync_scenario(scenario), overrides)
    robot, sl, par, x0, _ = _build(sc)
    ctrl = sync_controller(robot, sl.p, sc.get("coupling"))
    funs = ["mass_matrix", "nonlinear_effects", "jacobian", sl.rhs, sl.jac, ctrl, sl.outputs]
    manifest = generate_bundle(robot, out_dir, functions=funs)
    sync_info = {
        "scenario": sc["name"], "arms": sl.p, "loop": sl.loop, "observer_form": sl.observer_form,
        "jacobian": sl.jacobian, "arm_state_layout": [[a, int(s)] for a, s in sl.arm_layout],
        "state": "x = [arm_1; ...; arm_p], each arm_state_layout",
        "param_layout": [[a, int(s)] for a, s in sl.param_layout], "p": par.tolist(), "x0": x0.tolist(),
        "coupling_K": sl.K.tolist(),
    }
    manifest["sync"] = sync_info
    mf = Path(out_dir) / "functions.json"
    tmp = mf.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(manifest, indent=2) + "\n")
    tmp.replace(mf)
    echo(f"wrote {out_dir} for scenario '{sc['name']}' ({sl.p} arms of '{robot.name}', loop {sl.loop})")
    for f in manifest["functions"]:
        echo(f"  {f['name']:<20s} {f['instructions']:>8d} operations")
    return manifest


#: The runner protocol of :func:`workbench.loop.scenarios.runner_of` (``runner = "../sync_sim.py"``).
run_scenario = run_sync_scenario
