r"""Sweeps and Monte Carlo over a design's parameters and initial state (``workbench sweep``).

:func:`sweep` runs one design many times, varying only the parameter vector ``p`` and the
initial state ``x0`` of its closed loop

.. math::

    \dot x = f(t, x, p^{(k)}),\qquad x(0) = x_0^{(k)},\qquad k = 1, \dots, N

The closed loop is built and compiled once (:func:`workbench.simulation.rhs_backend`, cached
on the closed loop), and the CVODES integrator objects are built once per segment layout
(``ca.integrator`` with ``p`` as input) and reused by every run, so a run costs about its
integration. Runs execute serially, in local worker processes (``fork``: they inherit the
compiled design), or on a Dask cluster (``client=``; each worker rebuilds the design once from
its scenario or design file and loads the compiled library from the shared, content-addressed
compile cache :func:`workbench.codegen.cache_root`).

Varied quantities are named

* ``"block.name"`` or ``"block.name[i]"`` -- any entry of the parameter vector
  (:attr:`workbench.closed_loop.ClosedLoop.param_layout`, e.g. ``plant.theta[0]``,
  ``controller.gamma_eta``, ``disturbance.amplitude[2]``);
* ``"initial.q[i]"``, ``"initial.qd[i]"``, ``"initial.<state>[i]"`` (a component state, e.g.
  ``initial.ahat``) and ``"initial.<obs>_offset[i]"`` (an observer state's offset from the plant);
* ``"sampling.rate"``, ``"sampling.delay"``, ``"sensor.noise_std"``, ``"sensor.encoder_counts"``, ...
  (:data:`workbench.sampled.SETTING_TARGETS`) -- the settings of a sampled-data run
  (:mod:`workbench.sampled`): with one of them varied (or a design with ``[sampling]``,
  ``[sensor]`` or ``[actuator]``) every run is a sampled-data run, whose ``status`` is
  ``"ok"`` or ``"diverged at t = ..."``;
* ``"nominal.masses[i]"`` -- the nominal body masses. This changes the *model* (controller and
  observer use the nominal robot; the true plant is ``(1 + plant.theta)`` times the nominal), so
  the runs are grouped by distinct nominal masses and the design is rebuilt and compiled once per
  group (at most :data:`MAX_NOMINAL_GROUPS` groups: use ``grid=`` or few sample values).

Values come from explicit ``samples`` (arrays ``(runs, size)``), a ``grid`` (the product of value
lists) or ``n`` random draws of distributions (:func:`uniform`, :func:`normal`, or the strings
``"uniform(lo, hi)"`` / ``"normal(mu, sd)"``) seeded by ``seed``. Grid and samples combine as an
outer product (grid point major).
"""
from __future__ import annotations

import itertools
import math
import os
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import WorkbenchError

__all__ = [
    "Distribution", "uniform", "normal", "parse_distribution", "parse_name", "Runner", "runner_for", "SweepResult",
    "sweep", "sweep_command", "metric_value", "MAX_NOMINAL_GROUPS", "SKIP_SUMMARY_KEYS",
]

#: Largest number of distinct nominal-mass vectors in one sweep (one compile each).
MAX_NOMINAL_GROUPS = 16
#: Summary keys that are not per-run metrics (backend, timing, nested data).
SKIP_SUMMARY_KEYS = ("backend", "wall_time_s", "build_time_s", "n_points", "true_values", "solver_stats")
INTERRUPTED = "not run (interrupted)"
#: Sampled-data settings a sweep may vary (top-level tables of workbench.sampled).
_SETTING_KEYS = ("sampling.rate", "sampling.dt", "sampling.delay", "sampling.substeps", "sensor.encoder_counts",
                 "sensor.linear_resolution", "sensor.noise_std", "sensor.velocity_noise_std", "sensor.seed",
                 "actuator.u_max", "actuator.rate_limit")


# ---------------------------------------------------------------------------
# distributions
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Distribution:
    r"""A distribution of one varied entry: ``uniform(lo, hi)`` or ``normal(mu, sd)``.

    .. math::

        x \sim \mathcal U(lo, hi) \quad\text{or}\quad x \sim \mathcal N(\mu, sd^2)
    """

    kind: str
    a: float
    b: float

    def draw(self, rng, shape):
        if self.kind == "uniform":
            return rng.uniform(self.a, self.b, size=shape)
        return rng.normal(self.a, self.b, size=shape)

    @property
    def bounded(self):
        return self.kind == "uniform"

    def bounds(self):
        """``(lo, hi)`` of a uniform, ``(mu - 3 sd, mu + 3 sd)`` of a normal."""
        if self.kind == "uniform":
            return self.a, self.b
        return self.a - 3 * self.b, self.a + 3 * self.b

    def __str__(self):
        return f"{self.kind}({self.a:g}, {self.b:g})"


def _finite(v, what):
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise WorkbenchError(f"{what} must be a number, got {v!r}") from None
    if not math.isfinite(f):
        raise WorkbenchError(f"{what} must be finite, got {v!r}")
    return f


def uniform(lo, hi):
    """The uniform distribution on ``[lo, hi]`` (``lo <= hi``)."""
    lo, hi = _finite(lo, "uniform lo"), _finite(hi, "uniform hi")
    if lo > hi:
        raise WorkbenchError(f"uniform(lo, hi) needs lo <= hi, got uniform({lo:g}, {hi:g})")
    return Distribution("uniform", lo, hi)


def normal(mu, sd):
    """The normal distribution with mean ``mu`` and standard deviation ``sd >= 0``."""
    mu, sd = _finite(mu, "normal mu"), _finite(sd, "normal sd")
    if sd < 0:
        raise WorkbenchError(f"normal(mu, sd) needs sd >= 0, got normal({mu:g}, {sd:g})")
    return Distribution("normal", mu, sd)


_DIST_RE = re.compile(r"^\s*(uniform|normal)\s*\(\s*([^,()]+?)\s*,\s*([^,()]+?)\s*\)\s*$")


def parse_distribution(text):
    """``"uniform(-0.2, 0.4)"`` or ``"normal(0, 0.1)"`` -> :class:`Distribution`."""
    if isinstance(text, Distribution):
        return text
    m = _DIST_RE.match(str(text))
    if not m:
        raise WorkbenchError(f"cannot read distribution {text!r}; expected uniform(lo, hi) or normal(mu, sd)")
    return {"uniform": uniform, "normal": normal}[m.group(1)](m.group(2), m.group(3))


# ---------------------------------------------------------------------------
# names
# ---------------------------------------------------------------------------
_NAME_RE = re.compile(r"^([A-Za-z_][\w]*)\.([A-Za-z_][\w]*)(?:\[(\d+)\])?$")


def parse_name(key):
    """``"block.name[i]"`` -> ``(block, name, i or None)``."""
    m = _NAME_RE.match(str(key).strip())
    if not m:
        raise WorkbenchError(f"cannot read varied name {key!r}; expected block.name or block.name[i]")
    return m.group(1), m.group(2), (int(m.group(3)) if m.group(3) is not None else None)


@dataclass
class _Target:
    """Where a varied name lives: ``kind`` "p" (slice of p), "q"/"qd"/"state"/"offset" (initial), "nominal"."""

    key: str
    kind: str
    name: str
    size: int
    start: int = 0


def _targets(design):
    """``{"block.name": _Target}`` of everything a sweep may vary for ``design``."""
    cl = design.closed_loop()
    out = {}
    for key, s in cl.param_slices().items():
        out[key] = _Target(key, "p", key, s.stop - s.start, s.start)
    out["initial.q"] = _Target("initial.q", "q", "q", cl.robot.nq)
    out["initial.qd"] = _Target("initial.qd", "qd", "qd", cl.n)
    for nm, size in cl.state_layout[2:]:
        out[f"initial.{nm}"] = _Target(f"initial.{nm}", "state", nm, size)
    rc = cl.components.get("observer")
    if rc is not None:
        for nm, d in rc.state_defaults.items():
            if isinstance(d, str):
                out[f"initial.{nm}_offset"] = _Target(f"initial.{nm}_offset", "offset", nm + "_offset", rc.state_size(nm))
    out["nominal.masses"] = _Target("nominal.masses", "nominal", "masses", design.robot.model.njoints - 1)
    from .sampled import setting_layout

    for key, size in setting_layout(cl.n):  # sampled-data settings: top-level table overrides
        out[key] = _Target(key, "setting", key, size)
    return out


def _resolve_name(key, targets):
    """``(target, [entry indices])`` of a varied name."""
    block, name, idx = parse_name(key)
    base = f"{block}.{name}"
    if base not in targets:
        blocks = sorted({k.split(".", 1)[0] for k in targets})
        known = ", ".join(k for k in targets if k.startswith(block + ".")) if block in blocks else ""
        raise WorkbenchError(
            f"unknown parameter {key!r}" + (f" (known in {block}: {known})" if known else f" (known blocks: {', '.join(blocks)})")
        )
    t = targets[base]
    if idx is not None and idx >= t.size:
        raise WorkbenchError(f"{key}: index {idx} out of range ({base} has {t.size} entries)")
    return t, ([idx] if idx is not None else list(range(t.size)))


def _column(t, i):
    return f"{t.key}[{i}]"


# ---------------------------------------------------------------------------
# the run table
# ---------------------------------------------------------------------------
def _design_table(design, samples, grid, n, seed):
    """The varied columns: ``(columns, V (runs, ncols), random_cols)`` in input order."""
    targets = _targets(design)
    samples, grid = dict(samples or {}), dict(grid or {})
    if not samples and not grid:
        raise WorkbenchError("sweep needs samples=, grid= or distributions with n=")
    rng = np.random.default_rng(seed)
    explicit, dists = {}, {}
    for key, val in samples.items():
        t, idx = _resolve_name(key, targets)
        if isinstance(val, (Distribution, str)):
            d = parse_distribution(val)
            if d.bounded and t.kind == "p":  # a uniform box must lie inside the parameter's bounds
                cl = design.closed_loop()
                for v in (d.a, d.b):
                    bad = cl.check_value(t.key, np.full(t.size, v))
                    if bad:
                        raise WorkbenchError(f"{key} = {d}: {bad}")
            dists[key] = (t, idx, d)
        else:
            explicit[key] = (t, idx, val)
    if dists and n is None:
        raise WorkbenchError(f"distributions ({', '.join(dists)}) need n= (the number of draws)")
    if n is not None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise WorkbenchError(f"n must be a positive integer, got {n!r}")
        if not dists:
            raise WorkbenchError("n= is given but no distribution is (use uniform(lo, hi) or normal(mu, sd) in samples=)")
    # explicit sample arrays: all with the same number of runs
    cols, blocks, runs = [], [], None
    random_cols = set()
    for key, (t, idx, val) in explicit.items():
        try:
            a = np.asarray(val, dtype=float)
        except (TypeError, ValueError):
            raise WorkbenchError(f"samples[{key!r}] must be a numeric array of shape (runs, {len(idx)})") from None
        if a.ndim == 1 and len(idx) == 1:
            a = a[:, None]
        if a.ndim != 2 or a.shape[1] != len(idx):
            raise WorkbenchError(f"samples[{key!r}] must have shape (runs, {len(idx)}), got {a.shape}")
        if runs is None:
            runs = a.shape[0]
        elif a.shape[0] != runs:
            raise WorkbenchError(f"samples[{key!r}] has {a.shape[0]} runs, the other sample arrays have {runs}")
        if not np.all(np.isfinite(a)):
            raise WorkbenchError(f"samples[{key!r}] has non-finite values")
        cols += [_column(t, i) for i in idx]
        blocks.append(a)
    if dists:
        if runs is not None and runs != n:
            raise WorkbenchError(f"n={n} draws but the sample arrays have {runs} runs")
        runs = n
        for key, (t, idx, d) in dists.items():
            blocks.append(d.draw(rng, (n, len(idx))))
            c = [_column(t, i) for i in idx]
            cols += c
            if not d.bounded:
                random_cols.update(c)
    S = np.hstack(blocks) if blocks else np.zeros((1, 0))
    if runs is None:
        runs = 1
    # grid: product of value lists, grid point major
    gcols, gvals = [], []
    for key, vals in grid.items():
        t, idx = _resolve_name(key, targets)
        if isinstance(vals, (str, Distribution)) or not hasattr(vals, "__len__") or len(vals) == 0:
            raise WorkbenchError(f"grid[{key!r}] must be a non-empty list of values")
        rows = []
        for v in vals:
            a = np.atleast_1d(np.asarray(v, dtype=float)).ravel()
            if a.size == 1 and len(idx) > 1:
                a = np.full(len(idx), a[0])
            if a.size != len(idx) or not np.all(np.isfinite(a)):
                raise WorkbenchError(f"grid[{key!r}] values must be finite with {len(idx)} entries, got {v!r}")
            rows.append(a)
        gcols += [_column(t, i) for i in idx]
        gvals.append(rows)
    dup = {c for c in cols + gcols if (cols + gcols).count(c) > 1}
    if dup:
        raise WorkbenchError(f"entries varied twice: {', '.join(sorted(dup))}")
    if gvals:
        G = np.array([np.concatenate(combo) for combo in itertools.product(*gvals)])
        V = np.hstack([np.repeat(G, runs, axis=0), np.tile(S, (len(G), 1))])
    else:
        V = S
    return gcols + cols, V, random_cols, targets


# ---------------------------------------------------------------------------
# one compiled design, reusable integrators
# ---------------------------------------------------------------------------
def metric_value(row, metric):
    """A scalar of a run's metrics: ``"key[i]"`` or ``"key"`` (the largest ``|key[i]|``)."""
    if metric in row:
        return float(row[metric])
    vals = [abs(float(v)) for k, v in row.items() if k.startswith(metric + "[")]
    if not vals:
        raise WorkbenchError(f"unknown metric {metric!r}")
    return max(vals)


def runner_for(design, backend="auto"):
    """The :class:`Runner` of ``design``, cached on its closed loop (per horizon, grid and solver)."""
    cl = design.closed_loop()
    cache = cl.__dict__.setdefault("_sweep_runners", {})
    key = (design.horizon, design.grid_step, tuple(sorted(design.solver_options().items())), backend)
    r = cache.get(key)
    if r is None:
        r = cache[key] = Runner(design, backend=backend)
    return r


class Runner:
    """One design built and compiled once; CVODES integrators reused across runs.

    Parameters
    ----------
    design : workbench.Design
    horizon, grid_step : float, optional
        Override the design's horizon / output step.
    """

    def __init__(self, design, *, backend="auto"):
        from .integrate import rhs_backend

        self.design = design
        cl = self.cl = design.closed_loop()
        if backend == "vm":
            self.rhs, self.backend = cl.rhs, "vm"
        else:
            if getattr(cl, "_compiled", None) is None:
                cl._compiled = rhs_backend(cl.rhs, cl.jac)
            self.rhs, self.backend = cl._compiled
        self.grid0 = design.grid()
        self.solver = design.solver_options()
        self._integ = {}
        self._counters = {}  # cumulative statistics of the reused integrators
        self._metric_fns = {}
        self._dae = None
        self.outputs_fn = None

    # -- integrators -------------------------------------------------
    def _iopts(self):
        from .integrate import cvodes_options

        return cvodes_options(self.solver)

    def integrator(self, t0, tout):
        """The CVODES integrator from ``t0`` to the output times ``tout`` (built once per layout)."""
        import casadi as ca

        key = (float(t0), len(tout), float(tout[0]), float(tout[-1]))
        f = self._integ.get(key)
        if f is None:
            if self._dae is None:
                from .integrate import dae

                self._dae = dae(self.rhs, self.cl.nx, self.cl.np)
            f = ca.integrator(f"sweep_seg{len(self._integ)}", "cvodes", self._dae, float(t0), [float(t) for t in tout], self._iopts())
            self._integ[key] = f
        return f

    def grid(self, p):
        T = self.design.horizon
        breaks = [b for b in self.cl.breaks(p) if 0 < b < T]
        g = np.union1d(self.grid0, breaks) if breaks else self.grid0
        return g, breaks

    def integrate(self, x0, p):
        """``(grid, X, stats)``, ``X`` (len(grid), nx); raises WorkbenchError with the failure's location."""
        from .integrate import integrate_segments, locate_failure

        grid, breaks = self.grid(p)
        p = np.asarray(p, dtype=float)

        def failure(a, b, xa, exc):
            return locate_failure(self.rhs, xa, p, grid[a : b + 1], self._iopts(), exc, self.cl.split_state)

        X, stats = integrate_segments(lambda a, b: self.integrator(grid[a], grid[a + 1 : b + 1]), x0, p, grid, breaks,
                                      failure=failure, split_state=self.cl.split_state, counters=self._counters)
        return grid, X, stats

    def truth(self, p):
        vals = self.cl.unpack_params(p)
        truth = {}
        for rc in self.cl.components.values():
            if rc.component.truth is not None:
                truth.update({k: [float(x) for x in np.atleast_1d(v)] for k, v in rc.component.truth(self.design.robot, vals["plant"]).items()})
        return truth

    # -- metrics as one compiled Function of the trajectory ----------------
    def _metric_layout(self):
        cl, n = self.cl, self.cl.n
        lay = [("peak_abs_tau", n), ("peak_abs_fext", 3), ("rms_tracking_error", n), ("final_tracking_error", n),
               ("max_abs_tracking_error_last_5s", n)]
        if cl.observer is not None:
            lay += [(k, n) for k in ("rms_position_estimation_error", "rms_velocity_estimation_error",
                                     "max_abs_position_estimation_error", "max_abs_velocity_estimation_error",
                                     "final_position_estimation_error", "final_velocity_estimation_error")]
        for role in ("controller", "reference", "disturbance"):
            rc = cl.components.get(role)
            for nm, size in (rc.state_layout if rc else []):
                lay.append((f"final_{nm}", -1 if size == 1 else size))
        lay.append(("saturated_fraction", -1))
        return lay

    def metric_function(self, N, i5):
        r"""The run's summary metrics as one ``casadi.Function`` of the sampled trajectory.

        .. math::

            \mathrm{peak}_i = \max_k |\tau_i(t_k)|,\qquad
            \mathrm{rms}_i = \sqrt{\tfrac1N \textstyle\sum_k e_i(t_k)^2},\quad e = q_r - q

        (the keys of :func:`workbench.simulation._summary`), inputs ``t`` (1 x N), ``X`` (nx x N),
        ``p``; ``i5`` is the first grid index of the last 5 s.
        """
        import casadi as ca

        cl = self.cl
        T, X, P = ca.MX.sym("t", 1, N), ca.MX.sym("X", cl.nx, N), ca.MX.sym("p", cl.np)
        outs = dict(zip(cl.outputs.name_out(), cl.outputs.map(f"outputs_map{N}", "serial", N, [2], [])(T, X, P)))
        sl = cl.state_slices()
        q, qd = X[sl["q"].start : sl["q"].stop, :], X[sl["qd"].start : sl["qd"].stop, :]

        def rowmax(A):
            return ca.vertcat(*[ca.mmax(ca.fabs(A[i, :])) for i in range(A.size1())])

        def rms(A):
            return ca.sqrt(ca.sum2(A**2) / N)

        e = outs["qr"] - q
        vals = {"peak_abs_tau": rowmax(outs["tau"]), "peak_abs_fext": rowmax(outs["fext"]), "rms_tracking_error": rms(e),
                "final_tracking_error": e[:, -1], "max_abs_tracking_error_last_5s": rowmax(e[:, i5:])}
        if cl.observer is not None:
            eq, eqd = q - outs["qhat"], qd - outs["qdhat"]
            vals.update({"rms_position_estimation_error": rms(eq), "rms_velocity_estimation_error": rms(eqd),
                         "max_abs_position_estimation_error": rowmax(eq), "max_abs_velocity_estimation_error": rowmax(eqd),
                         "final_position_estimation_error": eq[:, -1], "final_velocity_estimation_error": eqd[:, -1]})
        for k, _ in self._metric_layout():
            if k.startswith("final_") and k not in vals:
                s = sl[k[len("final_"):]]
                vals[k] = X[s.start : s.stop, -1]
        sat = ca.sum1(ca.fabs(outs["tau"] - outs["tau_c"]) > 1e-12) > 0
        vals["saturated_fraction"] = ca.sum2(sat) / N
        names = [k for k, _ in self._metric_layout()]
        return ca.Function("sweep_metrics", [T, X, P], [vals[k] for k in names], ["t", "X", "p"], names)

    def _fast_ok(self):
        cl = self.cl
        names = cl.outputs.name_out()
        return cl.robot.nq == cl.robot.nv and all(k in names for k in ("tau", "tau_c", "fext", "qr")) and (
            cl.observer is None or all(k in names for k in ("qhat", "qdhat")))

    def metrics(self, grid, X, p):
        """The flat metrics row of one run by the compiled metric Function of the design's own
        output grid (``None`` when this run's grid is another one, e.g. a varied break adds a
        point, or no compiler: then the numpy route of :func:`workbench.simulation._summary`)."""
        N = len(grid)
        i5 = int(np.argmax(grid >= grid[-1] - 5))
        key = (N, i5)
        if key not in self._metric_fns:
            if self.backend != "c" or N != len(self.grid0) or not self._fast_ok() or self._metric_fns:
                return None  # compiled once, for the design's grid only
            from ..codegen import compiled

            try:
                self._metric_fns[key] = compiled(self.metric_function(N, i5), jacobian=False, opt="-O1", progress=False)
            except WorkbenchError:
                self._metric_fns[key] = None
        f = self._metric_fns.get(key)
        if f is None:
            return None
        outs = [np.empty(f.nnz_out(i)) for i in range(f.n_out())]
        buf, run = f.buffer()
        ins = (np.ascontiguousarray(grid, dtype=float), np.ascontiguousarray(X, dtype=float),
               np.ascontiguousarray(p, dtype=float).reshape(-1))
        for i, a in enumerate(ins):
            buf.set_arg(i, memoryview(a.reshape(-1)))
        for i, a in enumerate(outs):
            buf.set_res(i, memoryview(a))
        run()
        row = {}
        for (k, size), a in zip(self._metric_layout(), outs):
            if size == -1:
                row[k] = float(a[0])
            else:
                for i, x in enumerate(a):
                    row[f"{k}[{i}]"] = float(x)
        return row

    def outputs(self):
        """The closed loop's outputs Function: compiled once per closed loop (no derivatives)
        on the C backend, the CasADi VM's otherwise."""
        if self.outputs_fn is None:
            if self.backend == "c":
                from .signals import compiled_outputs

                self.outputs_fn = compiled_outputs(self.cl)
            else:
                self.outputs_fn = self.cl.outputs
        return self.outputs_fn

    def run(self, x0, p, *, trajectory=False):
        """One run: ``(metrics dict, status, (t, signals) or None)``; never raises on solver failure."""
        from .signals import closed_loop_signals, run_summary

        t0 = time.perf_counter()
        try:
            grid, X, stats = self.integrate(x0, p)
            wall = time.perf_counter() - t0
            row = None if trajectory else self.metrics(grid, X, p)
            traj = None
            if row is None:
                sig = closed_loop_signals(self.cl, grid, X, p, outputs=self.outputs())
                row = _flatten(run_summary(grid, sig, self.cl, self.truth(p), stats, self.backend, wall, 0.0))
                traj = (grid, sig) if trajectory else None
        except WorkbenchError as exc:
            return {"wall_s": time.perf_counter() - t0}, str(exc), None
        except Exception as exc:  # a run never crashes the sweep
            msg = (str(exc).strip().splitlines() or [""])[-1][:200]
            return {"wall_s": time.perf_counter() - t0}, f"{type(exc).__name__}: {msg}", None
        row["nsteps"] = int(stats.get("nsteps", 0))
        row["wall_s"] = time.perf_counter() - t0
        return row, "ok", traj


def _flatten(summary):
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


# ---------------------------------------------------------------------------
# per-run p and x0
# ---------------------------------------------------------------------------
class _Plan:
    """Turns the varied columns into ``(p, x0)`` of each run, for one design (one nominal group)."""

    def __init__(self, design, columns, targets, sampled=False):
        self.design = design
        self.cl = design.closed_loop()
        self.p_base = design.parameter_values()
        self.cols = []
        for c in columns:
            block, name, i = parse_name(c)
            self.cols.append((targets[f"{block}.{name}"], i))
        self.sampled = None
        if sampled:  # settings appended to p (workbench.sampled.SampledRunner), NaN where not varied
            from .sampled import setting_layout

            self.sampled, k = {}, self.cl.np
            for key, size in setting_layout(self.cl.n):
                self.sampled[key] = (k, size)
                k += size
            self.n_ext = k
        self.x0_fixed = None
        if not any(t.kind in ("q", "qd", "state", "offset") for t, _ in self.cols) and not any(
            t.kind == "p" and t.key.startswith("reference.") for t, _ in self.cols
        ):
            self.x0_fixed = design.initial_state(p=self.p_base)

    def point(self, v):
        """``(p, x0)`` of one row ``v`` of varied values; raises WorkbenchError on a bound violation."""
        cl = self.cl
        p = self.p_base.copy()
        ini = {}
        ext = None
        if self.sampled is not None:
            ext = np.full(self.n_ext - cl.np, np.nan)
        for (t, i), val in zip(self.cols, v):
            if t.kind == "p":
                p[t.start + i] = val
            elif t.kind == "setting":
                start, size = self.sampled[t.key]
                ext[start - cl.np + i] = val
            elif t.kind != "nominal":
                ini.setdefault(t.key, (t, []))[1].append((i, val))
        errs = []
        for key, s in cl.param_slices().items():
            bad = cl.check_value(key, p[s])
            if bad:
                errs.append(bad)
        if ext is not None:
            from .sampled import resolve_settings, setting_layout, settings_tables

            vals, k = {}, 0
            for key, size in setting_layout(cl.n):
                part = ext[k : k + size]
                k += size
                if not np.all(np.isnan(part)):
                    if np.any(np.isnan(part)):  # one entry of a per-joint setting varied: the others at the design's
                        base = resolve_settings(self.design, sampling={})[key.split(".", 1)[1]]
                        none = 0.0 if key == "actuator.u_max" else 1e300  # u_max <= 0: no limit; a rate limit never reached
                        part = np.where(np.isnan(part), none if base is None else base, part)
                    vals[key] = part
            try:
                resolve_settings(self.design, **settings_tables(self.design, vals))
            except WorkbenchError as exc:
                errs.append(str(exc).replace(f"design {self.design.name}: ", ""))
            for key, size in setting_layout(cl.n):
                if key in vals:
                    start, _ = self.sampled[key]
                    ext[start - cl.np : start - cl.np + size] = vals[key]
        if errs:
            raise WorkbenchError("; ".join(errs))
        if ext is not None:
            p = np.concatenate([p, ext])
        if self.x0_fixed is not None:
            return p, self.x0_fixed.copy()
        d = self.design
        q0 = qd0 = None
        states = {}
        base = cl.split_state(d.initial_state(p=p))
        for t, entries in ini.values():
            if t.kind == "q":
                vec = q0 = np.array(base["q"], dtype=float) if q0 is None else q0
            elif t.kind == "qd":
                vec = qd0 = np.array(base["qd"], dtype=float) if qd0 is None else qd0
            elif t.kind == "state":
                vec = states.setdefault(t.name, np.array(base[t.name], dtype=float))
            else:
                dflt = np.atleast_1d(np.asarray(d.initial.get(t.name, np.zeros(t.size)), dtype=float))
                vec = states.setdefault(t.name, np.broadcast_to(dflt, (t.size,)).copy())
            for i, val in entries:
                vec[i] = val
        return p, d.initial_state(q0, qd0, states, p=p[: cl.np])


# ---------------------------------------------------------------------------
# execution back ends
# ---------------------------------------------------------------------------
_FORK = {}      # group id -> Runner (inherited by forked workers)
_WORKER = {}    # recipe key -> Runner (built once per Dask worker process)


def _run_rows(runner, idx, P, X0):
    out = []
    for k, p, x0 in zip(idx, P, X0):
        row, status, _ = runner.run(x0, p)
        out.append((int(k), row, status))
    return out


def _fork_chunk(gid, idx, P, X0):
    return _run_rows(_FORK[gid], idx, P, X0)


def _ignore_sigint():
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _nominal_robot(robot, masses):
    """The robot with nominal ``masses``, under a name of its own (components cache their
    model functions by robot name)."""
    from ..designs import apply_nominal

    r = apply_nominal(robot, {"masses": [float(m) for m in masses]})
    r.name = f"{r.name}[m={','.join(f'{float(m):.17g}' for m in masses)}]"
    return r


class _StopOnSigint:
    """Ctrl-C during a sweep: the run in flight finishes, then the sweep stops (a second Ctrl-C
    interrupts at once). CasADi turns a KeyboardInterrupt inside a solver call into a solver
    error, so the first Ctrl-C only sets :attr:`flag`."""

    def __init__(self):
        self.flag = False
        self.old = None

    def _handler(self, signum, frame):
        if self.flag:
            raise KeyboardInterrupt
        self.flag = True

    def __enter__(self):
        import signal

        try:
            self.old = signal.signal(signal.SIGINT, self._handler)
        except ValueError:  # not the main thread: Ctrl-C is not ours to handle
            self.old = None
        return self

    def __exit__(self, *exc):
        import signal

        if self.old is not None:
            signal.signal(signal.SIGINT, self.old)
        return False

    def check(self):
        if self.flag:
            raise KeyboardInterrupt


def _recipe_design(recipe):
    """Rebuild a design on a worker from its recipe (source file, horizon, grid, solver, nominal, and the
    sampled-data tables)."""
    from ..designs import design_from_scenario, load_design

    src = recipe["source"]
    if src.endswith(".py"):
        d = load_design(src)
    else:
        from .. import scenarios as scn
        from .simulation import resolve_scenario

        d = design_from_scenario(resolve_scenario(scn.load_scenario(src), {}))
    if recipe.get("nominal") is not None:
        d = d.with_changes(robot=_nominal_robot(d.robot, recipe["nominal"]))
    # the sampled-data tables do not show in the right-hand side probe: carried explicitly
    tables = {k: recipe[k] for k in ("sampling", "sensor", "actuator", "plant", "mujoco") if k in recipe}
    return d.with_changes(horizon=recipe["horizon"], grid_step=recipe["grid_step"], solver=recipe["solver"], **tables)


def _dask_chunk(recipe, idx, P, X0):
    key = repr(sorted((k, repr(v)) for k, v in recipe.items()))
    runner = _WORKER.get(key)
    if runner is None:
        if recipe.get("sampled"):
            from .sampled import runner_for as sampled_runner_for

            runner = sampled_runner_for(_recipe_design(recipe), recipe["backend"])
        else:
            runner = runner_for(_recipe_design(recipe), recipe["backend"])
        t, x, p, f = recipe["probe"]
        got = np.array(runner.rhs(t, x, p)).ravel()
        if not np.allclose(got, f, rtol=1e-12, atol=1e-12):
            raise RuntimeError("the design rebuilt on the worker differs from the client's (right-hand side at a probe point)")
        _WORKER[key] = runner
    return _run_rows(runner, idx, P, X0)


def _recipe(design, runner, nominal, backend):
    src = design.source
    if not src:
        raise WorkbenchError(
            f"design {design.name}: client= needs a design that Dask workers can rebuild: a scenario name or file, "
            "or a design file (workbench.load_design)"
        )
    rng = np.random.default_rng(1)
    cl = runner.cl
    x = design.initial_state(p=design.parameter_values()) + 1e-3 * rng.standard_normal(cl.nx)
    p = design.parameter_values()
    f = np.array(runner.rhs(0.3, x, p)).ravel()
    from .sampled import SampledRunner

    return {"source": str(src), "horizon": design.horizon, "grid_step": design.grid_step, "solver": dict(design.solver),
            "nominal": None if nominal is None else [float(v) for v in nominal], "backend": backend,
            "probe": (0.3, x, p, f), "sampled": isinstance(runner, SampledRunner),
            **{k: getattr(design, k, None) for k in ("sampling", "sensor", "actuator", "plant", "mujoco")}}


def _chunks(idx, size):
    for a in range(0, len(idx), size):
        yield idx[a : a + size]


def connect(address, timeout=5):
    """A :class:`dask.distributed.Client` of the scheduler at ``address`` (error after ``timeout`` s)."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise WorkbenchError("--scheduler needs dask.distributed (pip install 'dask[distributed]')") from None
    try:
        return Client(address, timeout=timeout)
    except Exception as exc:  # OSError, TimeoutError, ValueError of a malformed address
        msg = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:160]
        raise WorkbenchError(f"cannot reach the Dask scheduler at {address} within {timeout} s: {msg}") from None


# ---------------------------------------------------------------------------
# result
# ---------------------------------------------------------------------------
@dataclass
class SweepResult:
    """Result of :func:`sweep`.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per run, in input order: the varied values ``block.name[i]``, the summary metrics
        ``key[i]``, ``nsteps``, ``status`` (``"ok"`` or the failure message) and ``wall_s``.
    varied : list of str
        The varied columns.
    metrics : list of str
        The metric columns.
    trajectories : dict
        ``{run index: (t, signals)}`` of the worst runs (by ``worst_metric``), re-simulated.
    worst_metric : str
    design : workbench.Design
    interrupted : bool
        True when Ctrl-C stopped the sweep (unfinished rows have status ``"not run (interrupted)"``).
    info : dict
        Runs, workers, back end, wall time, seed, the distributions.
    """

    table: object
    varied: list
    metrics: list
    trajectories: dict = field(default_factory=dict)
    worst_metric: str = "peak_abs_tau"
    design: object = None
    interrupted: bool = False
    info: dict = field(default_factory=dict)

    def to_csv(self, path):
        self.table.to_csv(path, index=False)

    def _repr_html_(self):
        from ..display import sweep_html

        return sweep_html(self)

    def to_parquet(self, path):
        self.table.to_parquet(path, index=False)

    def ok(self):
        """The rows that finished."""
        return self.table[self.table["status"] == "ok"]

    def worst(self, k=5, metric=None):
        """Indices of the ``k`` runs with the largest ``metric`` (default :attr:`worst_metric`)."""
        metric = metric or self.worst_metric
        ok = self.ok()
        if ok.empty:
            return []
        vals = np.array([metric_value(r, metric) for r in ok[self.metrics].to_dict("records")])
        order = np.argsort(-vals, kind="stable")[:k]
        return [int(ok.index[i]) for i in order]


# ---------------------------------------------------------------------------
def _as_design(scenario_or_design):
    from ..designs import Design, design_from_scenario

    if isinstance(scenario_or_design, Design):
        return scenario_or_design
    if isinstance(scenario_or_design, (str, Path)):
        from .. import scenarios as scn
        from .simulation import resolve_scenario

        src = str(scenario_or_design)
        if src.endswith(".py"):
            from ..designs import load_design

            return load_design(src)
        if scn.runner_of(src) is not None:
            raise WorkbenchError(f"scenario {src} has its own runner and cannot be swept")
        sc = scn.load_scenario(src)
        if "compare" in sc:
            raise WorkbenchError(f"scenario {src} is a comparison; sweep one of its scenarios ({', '.join(sc['compare'])})")
        return design_from_scenario(resolve_scenario(sc, {}))
    raise WorkbenchError(f"sweep() needs a scenario name, a TOML/design file or a workbench.Design, got {type(scenario_or_design).__name__}")


def sweep(scenario_or_design, *, samples=None, grid=None, n=None, seed=0, client=None, workers=None, progress=None,
          worst=3, worst_metric="peak_abs_tau", backend="auto", plant=None, mujoco=None):
    """Run a design over many parameter values and initial states (module docstring).

    Parameters
    ----------
    scenario_or_design : str, pathlib.Path or workbench.Design
        A scenario name or TOML file, a design file, or a :class:`workbench.Design`.
    samples : dict, optional
        ``{"block.name[i]": array (runs, size) | Distribution | "uniform(lo, hi)"}``.
    grid : dict, optional
        ``{"block.name[i]": [values]}``, expanded as a product.
    n : int, optional
        Number of random draws (needed with distributions).
    seed : int
        Seed of the draws (``numpy.random.default_rng(seed)``).
    client : dask.distributed.Client, optional
        Run on this Dask cluster (workers rebuild the design from its source file once each).
    workers : int, optional
        Local worker processes (default: the CPU count, 1 for fewer than 8 runs).
    progress : bool, optional
        Progress bar on stderr (default: when stderr is a terminal).
    worst : int
        Number of worst runs whose trajectories are kept (re-simulated in this process).
    worst_metric : str
        ``"key[i]"`` or ``"key"`` (largest ``|key[i]|``) ranking the worst runs.
    plant, mujoco : optional
        ``plant="mujoco"`` (and its options): every run on MuJoCo's physics
        (:mod:`workbench.mujoco_plant`, a sampled-data run), over the design's ``plant`` and ``mujoco``.

    Returns
    -------
    SweepResult
    """
    import pandas as pd

    from ..loop.checks import check_nominal_mass_matrix

    wall0 = time.perf_counter()
    design = _as_design(scenario_or_design)
    if plant is not None or mujoco is not None:
        design = design.with_changes(plant=plant or design.plant, mujoco={**(design.mujoco or {}), **(mujoco or {})})
    columns, V, random_cols, targets = _design_table(design, samples, grid, n, seed)
    runs = len(V)
    # groups of distinct nominal masses (one design each)
    nom_cols = [j for j, c in enumerate(columns) if c.startswith("nominal.masses[")]
    groups = {}
    if nom_cols:
        m0 = np.array([design.robot.model.inertias[b + 1].mass for b in range(design.robot.model.njoints - 1)])
        for k in range(runs):
            m = m0.copy()
            for j in nom_cols:
                m[parse_name(columns[j])[2]] = V[k, j]
            groups.setdefault(tuple(m), []).append(k)
        if len(groups) > MAX_NOMINAL_GROUPS:
            raise WorkbenchError(
                f"nominal.masses takes {len(groups)} distinct values (> {MAX_NOMINAL_GROUPS}); each needs a rebuild: "
                "use grid= or a few sample values"
            )
        if any(v <= 0 for key in groups for v in key):
            raise WorkbenchError("nominal.masses must be > 0")
    else:
        groups[None] = list(range(runs))
    status = [INTERRUPTED] * runs
    rows = [dict() for _ in range(runs)]
    work = []  # (gid, design, runner, idx, P, X0)
    # sampled-data runs (workbench.sampled) when a setting is varied or the design has sampled-data tables
    sampled = any(c.split("[", 1)[0] in _SETTING_KEYS for c in columns) or any(
        getattr(design, k, None) is not None for k in ("sampling", "sensor", "actuator")) or design.plant == "mujoco"
    for gid, (nom, idx) in enumerate(groups.items()):
        d = design if nom is None else design.with_changes(robot=_nominal_robot(design.robot, nom))
        plan = _Plan(d, columns, targets, sampled=sampled)
        check_nominal_mass_matrix(d, plan.cl, d.grid(), plan.p_base)
        if sampled:
            from .sampled import runner_for as sampled_runner_for

            runner = sampled_runner_for(d, backend)
        else:
            runner = runner_for(d, backend)
        good, P, X0 = [], [], []
        for k in idx:
            try:
                p, x0 = plan.point(V[k])
            except WorkbenchError as exc:
                bad = [columns[j] for j in range(len(columns)) if columns[j] in random_cols]
                if not bad:
                    raise WorkbenchError(f"run {k} ({_point_str(columns, V[k])}): {exc}") from None
                status[k] = f"invalid: {exc}"
                continue
            good.append(k)
            P.append(p)
            X0.append(x0)
        work.append((gid, nom, d, runner, good, np.array(P).reshape(len(good), -1), np.array(X0).reshape(len(good), -1)))
    total = sum(len(w[4]) for w in work)
    if workers is None:
        workers = 1 if total < 8 else (os.cpu_count() or 1)
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise WorkbenchError(f"workers must be a positive integer, got {workers!r}")
    if workers > 1 and client is None:
        import multiprocessing as mp

        if "fork" not in mp.get_all_start_methods():  # workers inherit the compiled design by fork
            import warnings

            warnings.warn("local worker processes need the 'fork' start method; running serially (use client= for Dask)",
                          stacklevel=2)
            workers = 1
    show = sys.stderr.isatty() if progress is None else bool(progress)
    from tqdm import tqdm

    bar = tqdm(total=total, desc=f"sweep {design.name}", unit="run", disable=not show, file=sys.stderr)
    interrupted = False
    mode = "serial"
    planned = list(work)  # every run's (runner, point), before the local workers' warm-up takes the first

    stop = _StopOnSigint()

    def take(results):
        for k, row, st in results:
            rows[k], status[k] = row, st
            bar.update(1)
        stop.check()

    try:
        stop.__enter__()
        if client is not None:
            mode = "dask"
            futures = []
            for gid, nom, d, runner, good, P, X0 in work:
                rec = _recipe(d, runner, nom, backend)
                nw = max(1, len(client.scheduler_info().get("workers", {})) or 1)
                # about 16 tasks a worker: the last ones are short, so no worker idles long at the end
                # (a task costs the scheduler ~2 ms, bench/bench_sweep.py)
                size = max(1, min(math.ceil(len(good) / (nw * 16)), 256))
                pos = {k: j for j, k in enumerate(good)}
                for ch in _chunks(good, size):
                    sel = [pos[k] for k in ch]
                    futures.append(client.submit(_dask_chunk, rec, ch, P[sel], X0[sel], pure=False))
            from dask.distributed import as_completed

            try:
                for fut in as_completed(futures):
                    try:
                        chunk = fut.result()
                    except Exception as exc:  # a worker that cannot rebuild the design, a lost connection
                        for f in futures:
                            f.cancel()
                        msg = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
                        raise WorkbenchError(f"Dask task failed: {type(exc).__name__}: {msg}") from None
                    take(chunk)
            except KeyboardInterrupt:
                for fut in futures:
                    fut.cancel()
                raise
        elif workers == 1:
            for gid, nom, d, runner, good, P, X0 in work:
                for j, k in enumerate(good):
                    take(_run_rows(runner, [k], P[j : j + 1], X0[j : j + 1]))
        else:
            mode = f"local processes ({workers})"
            import concurrent.futures as cf
            import multiprocessing as mp

            _FORK.clear()
            for j, (gid, nom, d, runner, good, P, X0) in enumerate(work):
                _FORK[gid] = runner
                if good:  # warm up in the parent (integrators, compiled outputs, maps): forked workers inherit them
                    take(_run_rows(runner, good[:1], P[:1], X0[:1]))
                    work[j] = (gid, nom, d, runner, good[1:], P[1:], X0[1:])
            ex = cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork"), initializer=_ignore_sigint)
            try:
                futures = []
                for gid, nom, d, runner, good, P, X0 in work:
                    size = max(1, min(64, math.ceil(len(good) / (workers * 8))))
                    pos = {k: j for j, k in enumerate(good)}
                    for ch in _chunks(good, size):
                        sel = [pos[k] for k in ch]
                        futures.append(ex.submit(_fork_chunk, gid, ch, P[sel], X0[sel]))
                for fut in cf.as_completed(futures):
                    take(fut.result())
            except KeyboardInterrupt:
                for fut in futures:
                    fut.cancel()
                ex.shutdown(wait=False, cancel_futures=True)
                raise
            else:
                ex.shutdown()
            finally:
                _FORK.clear()
    except KeyboardInterrupt:
        interrupted = True
    finally:
        stop.__exit__()
        bar.close()
    table, metrics = _table(columns, V, rows, status, pd)
    res = SweepResult(table, list(columns), metrics, worst_metric=worst_metric, design=design, interrupted=interrupted)
    if metrics and worst and not interrupted:
        metric_value({m: 0.0 for m in metrics}, worst_metric)  # unknown metric: one clear error
        by_run = {k: (w, j) for w in planned for j, k in enumerate(w[4])}
        for k in res.worst(worst):
            w, j = by_run[k]
            row, st, traj = w[3].run(w[6][j], w[5][j], trajectory=True)
            if traj is not None:
                res.trajectories[k] = traj
    res.info = {
        "design": design.name, "runs": runs, "finished": int(sum(s != INTERRUPTED for s in status)),
        "failed": int(sum(s not in ("ok", INTERRUPTED) for s in status)), "mode": mode,
        "workers": workers if client is None else len(client.scheduler_info().get("workers", {})),
        "backend": work[0][3].backend if work else None, "seed": seed, "nominal_groups": len(groups),
        "distributions": {k: str(parse_distribution(v)) for k, v in (samples or {}).items() if isinstance(v, (str, Distribution))},
        "grid": {k: [np.asarray(x).tolist() for x in v] for k, v in (grid or {}).items()},
        "wall_s": time.perf_counter() - wall0, "interrupted": interrupted,
    }
    return res


def _point_str(columns, v):
    return ", ".join(f"{c}={x:.6g}" for c, x in zip(columns, v))


def _table(columns, V, rows, status, pd):
    metrics = []
    for r in rows:
        for k in r:
            if k not in metrics and k not in ("wall_s", "nsteps"):
                metrics.append(k)
    data = {c: V[:, j] for j, c in enumerate(columns)}
    for m in metrics:
        data[m] = np.array([r.get(m, np.nan) for r in rows], dtype=float)
    data["nsteps"] = np.array([r.get("nsteps", -1) for r in rows], dtype=np.int64)
    data["status"] = list(status)
    data["wall_s"] = np.array([r.get("wall_s", np.nan) for r in rows], dtype=float)
    return pd.DataFrame(data), metrics


# ---------------------------------------------------------------------------
# outputs and CLI
# ---------------------------------------------------------------------------
def write_outputs(res, folder, *, worst_case=None):
    """``table.csv``, ``table.parquet``, ``summary.json``, ``worst/run-<k>.csv`` and figures."""
    import json

    folder = Path(folder)
    res.to_csv(folder / "table.csv")
    res.to_parquet(folder / "table.parquet")
    ok = res.ok()
    stats = {}
    for m in res.metrics:
        col = ok[m].to_numpy(dtype=float)
        col = col[np.isfinite(col)]
        if col.size:
            stats[m] = {"min": float(col.min()), "mean": float(col.mean()), "max": float(col.max()),
                        "p95": float(np.percentile(col, 95))}
    worst = {}
    (folder / "worst").mkdir(exist_ok=True)
    for k, (t, sig) in res.trajectories.items():
        cols, data = ["t"], [t[:, None]]
        for nm, a in sig.items():
            cols += [f"{nm}{i + 1}" if a.shape[1] > 1 else nm for i in range(a.shape[1])]
            data.append(a)
        np.savetxt(folder / "worst" / f"run-{k}.csv", np.hstack(data), delimiter=",", header=",".join(cols), comments="", fmt="%.10g")
        worst[str(k)] = {c: float(res.table.at[k, c]) for c in res.varied} | {res.worst_metric: metric_value(res.table.loc[k, res.metrics].to_dict(), res.worst_metric)}
    failed = res.table[~res.table["status"].isin(["ok", INTERRUPTED])]
    summary = {"info": res.info, "varied": res.varied, "metrics": stats, "worst_metric": res.worst_metric, "worst_runs": worst,
               "failures": {str(k): s for k, s in failed["status"].items()}}
    if worst_case is not None:
        summary["worst_case"] = worst_case.to_dict(trajectory=False)
    (folder / "summary.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
    _figures(res, folder)


def _figures(res, folder):
    from .figures import pyplot

    plt = pyplot()
    ok = res.ok()
    if ok.empty:
        return
    show = [m for m in res.metrics if m.split("[")[0] in ("peak_abs_tau", "rms_tracking_error", "final_tracking_error",
                                                             "max_abs_velocity_estimation_error")] or res.metrics[:4]
    nc = min(4, len(show))
    nr = math.ceil(len(show) / nc)
    fig, axs = plt.subplots(nr, nc, figsize=(3.2 * nc, 2.6 * nr), squeeze=False)
    for ax, m in zip(axs.ravel(), show):
        ax.hist(ok[m].to_numpy(dtype=float), bins=min(40, max(5, len(ok) // 5)), color="C0", alpha=0.8)
        ax.set_title(m, fontsize=8)
        ax.grid(True, alpha=0.3)
    for ax in axs.ravel()[len(show):]:
        ax.axis("off")
    fig.suptitle(f"{res.info.get('design')}: {len(ok)} runs", fontsize=9)
    fig.tight_layout()
    fig.savefig(folder / "histograms.png", dpi=110)
    plt.close(fig)
    # metric against each varied parameter
    y = np.array([metric_value(r, res.worst_metric) for r in ok[res.metrics].to_dict("records")])
    nv = len(res.varied)
    if nv:
        nc = min(4, nv)
        nr = math.ceil(nv / nc)
        fig, axs = plt.subplots(nr, nc, figsize=(3.2 * nc, 2.6 * nr), squeeze=False)
        for ax, c in zip(axs.ravel(), res.varied):
            ax.plot(ok[c].to_numpy(dtype=float), y, ".", ms=3)
            ax.set_xlabel(c, fontsize=8)
            ax.set_ylabel(res.worst_metric, fontsize=8)
            ax.grid(True, alpha=0.3)
        for ax in axs.ravel()[nv:]:
            ax.axis("off")
        fig.tight_layout()
        fig.savefig(folder / "metric_vs_parameters.png", dpi=110)
        plt.close(fig)
    if res.trajectories:
        fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        for k, (t, sig) in res.trajectories.items():
            axs[0].plot(t, np.max(np.abs(sig["tau"]), axis=1), lw=1, label=f"run {k}")
            axs[1].plot(t, np.linalg.norm(sig["e"], axis=1), lw=1, label=f"run {k}")
        axs[0].set_ylabel("max |tau_i| (N m)")
        axs[1].set_ylabel("||e|| (rad)")
        axs[1].set_xlabel("time (s)")
        axs[0].legend(fontsize=7)
        axs[0].set_title(f"worst runs by {res.worst_metric}", fontsize=9)
        for ax in axs:
            ax.grid(True, alpha=0.3)
        fig.tight_layout()
        fig.savefig(folder / "worst_trajectories.png", dpi=110)
        plt.close(fig)


def _kv(text, what):
    if "=" not in text:
        raise WorkbenchError(f"{what} {text!r} must be NAME=VALUE")
    k, v = text.split("=", 1)
    return k.strip(), v.strip()


def _sweep_cli(scenario, sample, grid_opt, n, seed, workers, scheduler, metric, out, search, bound, budget, method="Nelder-Mead"):
    samples, grid = {}, {}
    for s in sample:
        k, v = _kv(s, "--sample")
        samples[k] = parse_distribution(v)
    for g in grid_opt:
        k, v = _kv(g, "--grid")
        try:
            grid[k] = [float(x) for x in v.split(",") if x.strip()]
        except ValueError:
            raise WorkbenchError(f"--grid {g!r}: values must be comma-separated numbers") from None
    client = connect(scheduler) if scheduler else None
    try:
        res = sweep(scenario, samples=samples, grid=grid, n=n, seed=seed, client=client, workers=workers,
                    worst_metric=metric)
        wc = None
        if search and not res.interrupted:
            from .worst_case import worst_case

            box = {}
            for k, d in samples.items():
                box[k] = d.bounds()
            for k, v in grid.items():
                box[k] = (min(v), max(v))
            wc = worst_case(res.design, box, metric=metric, bound=bound, start=res, budget=budget, seed=seed, method=method)
    finally:
        if client is not None:
            client.close()
    return res, wc


def _build_command():
    import click

    from ..errors import atomic_output_dir

    @click.command("sweep")
    @click.option("--scenario", required=True, help="Scenario name or TOML file (or a design file .py).")
    @click.option("--sample", multiple=True, metavar="NAME=DIST", help="e.g. plant.theta=uniform(-0.2,0.4) (repeatable).")
    @click.option("--grid", "grid_opt", multiple=True, metavar="NAME=V1,V2,..", help="Grid values (repeatable; product).")
    @click.option("--n", type=int, default=None, help="Number of random draws.")
    @click.option("--seed", type=int, default=0, show_default=True)
    @click.option("--workers", type=int, default=None, help="Local worker processes (default: CPU count).")
    @click.option("--scheduler", default=None, metavar="ADDRESS", help="Run on an existing Dask cluster.")
    @click.option("--metric", default="peak_abs_tau", show_default=True, help="Metric ranking the worst runs.")
    @click.option("--worst-case", "search", is_flag=True, help="Then maximise the metric over the box (worst_case.json).")
    @click.option("--bound", type=float, default=None, help="Claimed bound: metric <= BOUND over the box.")
    @click.option("--budget", type=int, default=60, show_default=True, help="Simulations of the worst-case search.")
    @click.option("--method", type=click.Choice(["Nelder-Mead", "Powell", "ipopt"]), default="Nelder-Mead", show_default=True,
                  help="Worst-case optimiser: derivative-free, or IPOPT on CVODES forward sensitivities.")
    @click.option("--out", required=True, type=click.Path(path_type=Path), help="Output folder.")
    def sweep_command(scenario, sample, grid_opt, n, seed, workers, scheduler, metric, search, bound, budget, method, out):
        """Sweep / Monte Carlo of a scenario: table, figures, summary (and a worst-case search)."""
        from ..output import check_output_dir

        check_output_dir(out)  # refuse before the work, not after
        res, wc = _sweep_cli(scenario, sample, grid_opt, n, seed, workers, scheduler, metric, out, search, bound, budget,
                             method)
        with atomic_output_dir(out, command="workbench sweep") as tmp:
            write_outputs(res, tmp, worst_case=wc)
            if wc is not None:
                import json

                (tmp / "worst_case.json").write_text(json.dumps(wc.to_dict(), indent=2, default=float) + "\n")
        i = res.info
        click.echo(f"sweep {i['design']}: {i['finished']}/{i['runs']} runs ({i['failed']} failed), {i['mode']}, "
                   f"{i['wall_s']:.1f} s -> {out}")
        if wc is not None:
            click.echo(wc.statement())
        if res.interrupted:
            click.echo("workbench: interrupted; the finished rows were written", err=True)
            sys.exit(130)

    return sweep_command


sweep_command = _build_command()


# ``workbench.sweep`` is both this module and the function ``wb.sweep``: importing the module
# replaces the package attribute, so the module itself is callable as :func:`sweep`.
class _CallableModule(type(sys)):
    def __call__(self, scenario_or_design, **kwargs):
        return sweep(scenario_or_design, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
