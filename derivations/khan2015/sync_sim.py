"""Simulation of the chapter-6 synchronization scenarios (``kind = "sync"`` TOML files).

A sync scenario (``derivations/khan2015/scenarios/ch6-*.toml``) has the top-level keys
``kind = "sync"``, ``title``, ``description``, ``robot``, ``arms`` (p), ``loop``
(``"exact" | "estimated"``, :mod:`workbench.sync`), ``observer_form`` (``"6.50" | "5.29"``),
``jacobian`` (``"block" | "exact"``, what CVODES's Newton uses), ``newton`` (loop
iterations), ``horizon``, ``grid_step`` and the tables ``[coupling]`` (``kind``, ``gain`` or
``table``, :func:`workbench.sync.coupling_table`), ``[initial]`` (``q``, ``qd`` of every arm,
``q1``: the first joint's initial angle per arm, ``x1hat_offset``, ``x2hat_offset``,
``ahat``, ``etahat``, ``Thetahat``), ``[controller]``, ``[observer_gains]``, ``[force]``,
``[reference]``, ``[plant]`` (blocks of :func:`workbench.sync.build_sync_loop`) and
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
import math
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from workbench import scenarios as scn
from workbench.errors import WorkbenchError, atomic_output_dir
from workbench.simulation import json_default as _json_default, pyplot as _plt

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
]

TOP_KEYS = {"kind", "runner", "title", "description", "robot", "arms", "loop", "observer_form", "jacobian", "newton",
            "horizon", "grid_step", "compare_loops"}
TABLES = {"coupling", "initial", "controller", "observer_gains", "force", "reference", "plant", "solver"}
PARAM_TABLES = {"controller": "controller", "observer_gains": "observer", "force": "force", "reference": "reference",
                "plant": "plant"}
INITIAL_KEYS = {"q", "qd", "q1", "x1hat_offset", "x2hat_offset", "ahat", "etahat", "Thetahat"}
DEFAULT_SOLVER = {"abstol": 1e-9, "reltol": 1e-7, "max_num_steps": 500000}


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


def _resolve(sc, overrides):
    over = {}
    for k, v in overrides.items():
        if v is None:
            continue
        over["arms" if k in ("robots", "p") else k] = v
    return validate(scn.merge(sc, over)) if over else sc


# ---------------------------------------------------------------------------
def _build(sc):
    from workbench.model.robots import load_robot
    from .sync import build_sync_loop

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

    :func:`workbench.simulation.integrate` with the sparse linear solver and this module's solver
    defaults. Returns ``(X (len(grid), nx), stats)``; raises :class:`WorkbenchError` on failure.
    """
    from workbench.simulation import integrate as _integrate

    opts = dict(DEFAULT_SOLVER)
    opts.update(solver or {})
    return _integrate(rhs, x0, p, grid, breaks=breaks, solver=opts, progress=progress, split_state=split_state,
                      linear_solver=linear_solver)


class _BlockRHS(ca.Callback):
    """``xdot = f(t, x, p)`` whose Jacobian (and its sparsity) is ``jac``, not CasADi's AD.

    An SX Function's Jacobian *sparsity* is structural: through the all-to-all coupling it is
    dense even when ``custom_jacobian`` returns the block-diagonal Jacobian, and CVODES's
    linear solver then factorises a dense pattern. This wrapper reports the sparsity of
    ``jac`` (the compiled C Function does the same through its generated ``jac_``).
    """

    def __init__(self, f, jac):
        ca.Callback.__init__(self)
        self.f, self.jacf = f, jac
        self.construct("sync_rhs_block", {"enable_fd": False})

    def get_n_in(self):
        return 3

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ("t", "x", "p")[i]

    def get_name_out(self, i):
        return "xdot"

    def get_sparsity_in(self, i):
        return self.f.sparsity_in(i)

    def get_sparsity_out(self, i):
        return self.f.sparsity_out(0)

    def eval(self, arg):
        return [self.f(*arg)]

    def has_jacobian(self):
        return True

    def has_jac_sparsity(self, oind, iind):
        return True

    def get_jac_sparsity(self, oind, iind, symmetric):
        return self.jacf.sparsity_out(iind)

    def get_jacobian(self, name, inames, onames, opts):
        ins = [ca.MX.sym(nm, self.f.sparsity_in(i)) for i, nm in enumerate(("t", "x", "p"))]
        out = ca.MX.sym("out_xdot", self.f.sparsity_out(0))
        J = self.jacf(*ins, out)
        return ca.Function(name, ins + [out], list(J), inames, onames, opts)


#: ``backend="auto"`` compiles the right-hand side to C only below this many SX operations
#: (gcc -O2 on larger straight-line code takes minutes; the VM is used instead).
AUTO_C_MAX_OPS = 60000


def cvodes_rhs(sl, backend="auto"):
    """``(rhs, kind, keep)`` for :func:`integrate`: compiled C (``"c"``, or ``"auto"`` below
    :data:`AUTO_C_MAX_OPS` operations) or the VM; with the block Jacobian on the VM, a
    :class:`_BlockRHS` wrapper (``keep`` holds it alive)."""
    if backend == "auto" and sl.rhs.n_instructions() > AUTO_C_MAX_OPS:
        backend = "vm"
    if backend != "vm":
        from workbench.simulation import rhs_backend

        rhs, kind = rhs_backend(sl.rhs)
        return rhs, kind, None
    if sl.jacobian == "block":
        cb = _BlockRHS(sl.rhs, sl.rhs.jacobian())
        return cb, "vm", cb
    return sl.rhs, "vm", None


def simulate_sync(sc, *, progress=None, backend="auto"):
    """Simulate a resolved sync scenario; return a :class:`SyncResult` (no files)."""
    from .sync import check_well_posed, loop_blocks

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
    from .sync import check_well_posed, loop_blocks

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
        from workbench.output import check_output_dir

        check_output_dir(out)  # refuse before the work, not after
    sc = _resolve(load_sync_scenario(name_or_path), overrides)
    res = simulate_sync(sc, progress=progress, backend=backend)
    if compare_loops is None:
        compare_loops = bool(sc.get("compare_loops", False))
    if compare_loops:
        other = "estimated" if res.parameters["loop"] == "exact" else "exact"
        res2 = simulate_sync(_resolve(sc, {"loop": other}), progress=progress, backend=backend)
        res.runs[res.parameters["loop"]] = res
        res.runs[other] = res2
        res.summary["loop_comparison"] = {"other": other, "difference": loop_difference(res, res2),
                                          "other_summary": res2.summary}
    if out is not None:
        with atomic_output_dir(out, command="workbench simulate") as tmp:
            write(res, tmp, animation=animation and figures, figures=figures)
        res.out = Path(out).resolve()
    return res


def write(res, folder, animation=True, figures=True):
    """Write the outputs of a result into ``folder`` (the data first; ``figures=False``: no PNG panels)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    p = res.parameters["arms"]
    cols, data = ["t"], [res.t[:, None]]
    for k, a in res.x.items():
        if k == "sync" and p > 6:
            continue  # all pairs are in signals.npz
        a2 = a.reshape(len(res.t), -1)
        if a.ndim == 1:
            cols.append(k)
        elif a.ndim == 2:
            cols += [f"{k}{i + 1}" if a.shape[1] > 1 else k for i in range(a.shape[1])]
        else:
            lab = ([f"{i + 1}-{j + 1}" for i, j in res.parameters["pairs"]] if k == "sync"
                   else [f"arm{i + 1}" for i in range(a.shape[1])])
            cols += [f"{k}_{lab[i]}_{m + 1}" for i in range(a.shape[1]) for m in range(a.shape[2])]
        data.append(a2)
    header = f"# loop resolution of (6.20): {res.parameters['loop']}; observer (6.50) form: {res.parameters['observer_form']}\n"
    with open(folder / "trajectory.csv", "w") as fh:
        fh.write(header)
        np.savetxt(fh, np.hstack(data), delimiter=",", header=",".join(cols), comments="", fmt="%.10g")
    np.savez_compressed(folder / "signals.npz", t=res.t, **res.x)
    (folder / "summary.json").write_text(json.dumps({"parameters": res.parameters, "summary": res.summary}, indent=2,
                                                    default=_json_default) + "\n")
    if figures:
        sync_figures(res, folder)
        if res.runs:
            loop_comparison_figure(res, folder)
    if animation:
        animate(res, folder / "animation.gif")


def sync_figures(res, folder):
    """PNG panels like the thesis's Figs. 6-7 to 6-22, one file per figure.

    ``fig6-07_force``; ``fig6-08/10`` ``qhat_{k,i}`` of every arm vs ``qd_k`` (joint k = 1, 2)
    and ``fig6-09/11`` magnified (0-1.2 s); ``fig6-12/14`` ``qdhat`` vs ``qd_dot`` and
    ``fig6-13/15`` magnified (0.1-0.7 s); ``fig6-16/17`` ``q - qhat``; ``fig6-18/19`` ``qd -
    qdhat``; ``fig6-20..22`` the torques of arms 1-3 (``fig6-2x_torques_arm<i>`` for every
    arm); plus ``sync_errors`` (``q_i - q_j``) and ``tracking_errors`` (``eps = qr - q`` and
    ``q - qd``). Every title names the loop resolution.
    """
    plt = _plt()
    folder = Path(folder)
    t, x = res.t, res.x
    p, n = x["q"].shape[1], x["q"].shape[2]
    form = res.parameters["observer_form"]
    tag = f"{res.name}, loop {res.parameters['loop']}, observer ({form})" + (" as printed" if form == "6.50" else "")
    shown = list(range(p)) if p <= 8 else sorted(set(np.linspace(0, p - 1, 8).astype(int)))

    def fig_lines(fname, curves, ylabel, title, xlim=None):
        fig, ax = plt.subplots(figsize=(6.4, 3.4))
        for y, lab, st in curves:
            ax.plot(t, y, st, label=lab, lw=1.1)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{title}\n{tag}", fontsize=9)
        ax.grid(True, alpha=0.3)
        if xlim:
            ax.set_xlim(*xlim)
            m = (t >= xlim[0]) & (t <= xlim[1])
            ys = np.concatenate([np.atleast_1d(y[m]) for y, _, _ in curves])
            if ys.size and np.all(np.isfinite(ys)):
                lo, hi = ys.min(), ys.max()
                pad = 0.05 * (hi - lo + 1e-12)
                ax.set_ylim(lo - pad, hi + pad)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False)
        fig.tight_layout()
        fig.savefig(folder / f"{fname}.png", dpi=100, bbox_inches="tight")
        plt.close(fig)

    f = x["fext"]
    fig_lines("fig6-07_force", [(f[:, i], f"F{'xyz'[i]}(t)", "-") for i in range(3) if np.any(f[:, i])]
              or [(f[:, 0], "F = 0", "-")], "Fext (N)", "Fig. 6-7: external force")
    num = {("qhat", 0): (8, 9), ("qhat", 1): (10, 11), ("qdhat", 0): (12, 13), ("qdhat", 1): (14, 15)}
    for k in range(min(n, 2)):
        for key, ref, unit, zoom in (("qhat", "qd_des", "rad", (0, 1.2)), ("qdhat", "qd_des_dot", "rad/s", (0.1, 0.7))):
            a, b = num[(key, k)]
            cur = [(x[key][:, i, k], f"{key}{k + 1},{i + 1}", "-") for i in shown] + [(x[ref][:, k], f"{ref}{k + 1}", "k--")]
            what = "position" if key == "qhat" else "velocity"
            lab = f"{key}{k + 1} ({unit})"
            fig_lines(f"fig6-{a:02d}_{key}{k + 1}", cur, lab, f"Fig. 6-{a}: estimated {what} {k + 1} of every arm vs desired")
            fig_lines(f"fig6-{b:02d}_{key}{k + 1}_zoom", cur, lab, f"Fig. 6-{b}: Fig. 6-{a} magnified", xlim=zoom)
    for k in range(min(n, 2)):
        fig_lines(f"fig6-{16 + k}_eq{k + 1}", [(x["eq"][:, i, k], f"q{k + 1},{i + 1} - qhat{k + 1},{i + 1}", "-") for i in shown],
                  f"q{k + 1} - qhat{k + 1} (rad)", f"Fig. 6-{16 + k}: position estimation error {k + 1}")
        fig_lines(f"fig6-{18 + k}_eqd{k + 1}", [(x["eqd"][:, i, k], f"qd{k + 1},{i + 1} - qdhat{k + 1},{i + 1}", "-") for i in shown],
                  f"qd{k + 1} - qdhat{k + 1} (rad/s)", f"Fig. 6-{18 + k}: velocity estimation error {k + 1}")
    for i in range(p):
        fig_lines(f"fig6-{20 + i}_torques_arm{i + 1}" if i < 3 else f"torques_arm{i + 1}",
                  [(x["tau"][:, i, k], f"tau{k + 1}", "-") for k in range(n)], "applied torque (N m)",
                  (f"Fig. 6-{20 + i}: " if i < 3 else "") + f"control input of arm {i + 1}")
    pairs = res.parameters["pairs"]
    sel = pairs if len(pairs) <= 10 else [pq for pq in pairs if pq[0] == 0][:10]
    fig, axs = plt.subplots(n, 1, figsize=(6.4, 2.6 * n), squeeze=False)
    for k in range(n):
        for (i, j) in sel:
            idx = pairs.index([i, j])
            axs[k, 0].plot(t, x["sync"][:, idx, k], lw=1.0, label=f"q{k + 1},{i + 1} - q{k + 1},{j + 1}")
        axs[k, 0].set_ylabel(f"joint {k + 1}: q_i - q_j (rad)")
        axs[k, 0].grid(True, alpha=0.3)
        axs[k, 0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False)
    axs[0, 0].set_title(f"synchronization errors q_i - q_j\n{tag}", fontsize=9)
    axs[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(folder / "sync_errors.png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    fig, axs = plt.subplots(2, 1, figsize=(6.4, 5.2))
    for i in shown:
        for k in range(n):
            axs[0].plot(t, x["eps"][:, i, k], lw=1.0, label=f"eps{k + 1},{i + 1}")
            axs[1].plot(t, x["q"][:, i, k] - x["qd_des"][:, k], lw=1.0, label=f"q{k + 1},{i + 1} - qd{k + 1}")
    axs[0].set_title(f"synchronization error (6.17) eps = qr - q (true)\n{tag}", fontsize=9)
    axs[1].set_title("deviation from the desired trajectory q - qd", fontsize=9)
    axs[0].set_ylabel("eps (rad)")
    axs[1].set_ylabel("q - qd (rad)")
    for ax in axs:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False,
                  ncol=1 if len(ax.get_lines()) <= 8 else 2)
        ax.set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(folder / "tracking_errors.png", dpi=100, bbox_inches="tight")
    plt.close(fig)


def loop_comparison_figure(res, folder):
    """``loop_comparison.png``: the two resolutions of the loop of (6.20), differences over time."""
    plt = _plt()
    other_name = res.summary["loop_comparison"]["other"]
    other = res.runs[other_name]
    t, p, n = res.t, res.x["q"].shape[1], res.x["q"].shape[2]
    shown = list(range(p)) if p <= 4 else [0, p // 2, p - 1]
    fig, axs = plt.subplots(3, 1, figsize=(6.4, 7.2))
    for i in shown:
        for k in range(n):
            axs[0].plot(t, res.x["tau"][:, i, k] - other.x["tau"][:, i, k], lw=1, label=f"tau{k + 1}, arm {i + 1}")
            axs[1].plot(t, res.x["q"][:, i, k] - other.x["q"][:, i, k], lw=1, label=f"q{k + 1}, arm {i + 1}")
            axs[2].plot(t, res.x["qrdd"][:, i, k] - other.x["qrdd"][:, i, k], lw=1, label=f"qrdd{k + 1}, arm {i + 1}")
    for ax, lab in zip(axs, ("torque difference (N m)", "position difference (rad)", "qrdd difference (rad/s^2)")):
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False,
                  ncol=1 if len(ax.get_lines()) <= 8 else 2)
    axs[0].set_title(f"{res.name}: loop {res.parameters['loop']} minus loop {other_name} (torque, position, (6.20) reference)", fontsize=9)
    axs[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(Path(folder) / "loop_comparison.png", dpi=100, bbox_inches="tight")
    plt.close(fig)


def _link_points(robot, Q):
    """Planar (x, z) positions of the joints and the tip for each configuration row of ``Q``."""
    import pinocchio as pin

    model, data = robot.model, robot.model.createData()
    pts = []
    for q in Q:
        pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
        pin.updateFramePlacements(model, data)
        P = [data.oMi[j].translation.copy() for j in range(1, model.njoints)]
        P.append(data.oMf[robot.tip_id].translation.copy())
        pts.append(np.array(P)[:, [0, 2]])
    return np.array(pts)


def animate(res, path, frames=60, fps=15):
    """GIF (matplotlib PillowWriter) of the arms moving together, side by side, with the desired pose."""
    plt = _plt()
    from matplotlib.animation import FuncAnimation, PillowWriter

    robot = res.loop.robot
    t, Q = res.t, res.x["q"]
    p = Q.shape[1]
    idx = np.unique(np.linspace(0, len(t) - 1, frames).astype(int))
    reach = float(np.max(np.linalg.norm(_link_points(robot, Q[:1, 0])[0], axis=1))) or 1.0
    sp = 2.2 * reach
    cols = int(np.ceil(np.sqrt(p))) if p > 4 else p
    rows = int(np.ceil(p / cols))
    pts = [_link_points(robot, Q[idx, i]) for i in range(p)]
    des = _link_points(robot, res.x["qd_des"][idx]) if res.x["qd_des"].shape[1] == robot.nq else None
    fig, ax = plt.subplots(figsize=(min(2.2 * cols, 12), min(2.2 * rows, 10) + 0.4))
    ax.set_aspect("equal")
    ax.set_xlim(-sp / 2, sp * (cols - 0.5))
    ax.set_ylim(-sp * (rows - 0.5), sp / 2)
    ax.axis("off")
    lines, ghosts = [], []
    for i in range(p):
        ox, oz = sp * (i % cols), -sp * (i // cols)
        ax.plot([ox], [oz], "ks", ms=5)
        ghost, = ax.plot([], [], "--", color="0.6", lw=1.2)
        ln, = ax.plot([], [], "o-", lw=2, ms=3)
        ax.text(ox, oz - 0.55 * sp, f"arm {i + 1}", ha="center", fontsize=7)
        lines.append((ln, ox, oz))
        ghosts.append(ghost)
    title = ax.set_title("", fontsize=8)

    def frame(k):
        for i, (ln, ox, oz) in enumerate(lines):
            P = np.vstack([[0.0, 0.0], pts[i][k]])
            ln.set_data(P[:, 0] + ox, P[:, 1] + oz)
            if des is not None:
                D = np.vstack([[0.0, 0.0], des[k]])
                ghosts[i].set_data(D[:, 0] + ox, D[:, 1] + oz)
        title.set_text(f"{res.name}: {p} arms (dashed: desired qd), loop {res.parameters['loop']}, t = {t[idx[k]]:.2f} s")
        return [ln for ln, _, _ in lines] + ghosts + [title]

    anim = FuncAnimation(fig, frame, frames=len(idx), blit=False)
    anim.save(str(path), writer=PillowWriter(fps=fps))
    plt.close(fig)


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

    sc = _resolve(load_sync_scenario(scenario), overrides)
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


#: The runner protocol of :func:`workbench.scenarios.runner_of` (``runner = "../sync_sim.py"``).
run_scenario = run_sync_scenario
