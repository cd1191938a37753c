"""One design built and compiled once, its CVODES integrators reused by every run of a sweep
(:class:`Runner`), and the metrics of a run as one compiled Function of the trajectory."""
from __future__ import annotations

import time

import numpy as np

from ..errors import WorkbenchError
from .signals import flatten_summary

__all__ = ["metric_value", "runner_for", "Runner"]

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
    cache = cl.cached("sweep_runners", dict)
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
            self.rhs, self.backend = cl.cached("compiled", lambda: rhs_backend(cl.rhs, cl.jac))
        self.grid0 = design.grid()
        self.solver = design.solver_options()
        self._integ = {}
        self._counters = {}  # cumulative statistics of the reused integrators
        self._metric_fns = {}
        self._dae = None
        self.outputs_fn = None

    # -- integrators -------------------------------------------------
    def integrator_options(self):
        """The CVODES options of the design's solver table (:func:`workbench.sim.integrate.cvodes_options`)."""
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
            f = ca.integrator(f"sweep_seg{len(self._integ)}", "cvodes", self._dae, float(t0), [float(t) for t in tout], self.integrator_options())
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
            return locate_failure(self.rhs, xa, p, grid[a : b + 1], self.integrator_options(), exc, self.cl.split_state)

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

        (the keys of :func:`workbench.sim.signals.run_summary`), inputs ``t`` (1 x N), ``X`` (nx x N),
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
        point, or no compiler: then the numpy route of :func:`workbench.sim.signals.run_summary`)."""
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
                row = flatten_summary(run_summary(grid, sig, self.cl, self.truth(p), stats, self.backend, wall, 0.0))
                traj = (grid, sig) if trajectory else None
        except WorkbenchError as exc:
            return {"wall_s": time.perf_counter() - t0}, str(exc), None
        except Exception as exc:  # a run never crashes the sweep
            msg = (str(exc).strip().splitlines() or [""])[-1][:200]
            return {"wall_s": time.perf_counter() - t0}, f"{type(exc).__name__}: {msg}", None
        row["nsteps"] = int(stats.get("nsteps", 0))
        row["wall_s"] = time.perf_counter() - t0
        return row, "ok", traj
