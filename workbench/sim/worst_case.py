r"""Worst-case search over an uncertainty box: a falsification certificate of a robustness claim.

:func:`worst_case` maximises one metric of a design's run over a box of varied quantities

.. math::

    \max_{v \in [lo, hi]} m(v), \qquad m = \text{e.g. } \max_{i,k} |\tau_i(t_k)|

with a derivative-free optimiser (``scipy.optimize.minimize``, Nelder-Mead with bounds, or
Powell), or with IPOPT on gradients from CVODES forward sensitivities (``method="ipopt"``, see
:func:`_ipopt_search`), started from the worst samples of a sweep (:func:`workbench.sim.sweep.sweep`)
and the box centre. The worst point is then **re-simulated directly** with
:func:`workbench.sim.simulation.simulate_design` (fresh integrators, the full signal path) and
that value is what is reported. With a claimed ``bound`` (``m <= bound over the box``) the
verdict is ``fails`` when the re-simulated worst value exceeds it (the point is the
counterexample), otherwise ``holds`` -- evidence from sampling plus optimisation, not a proof.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import WorkbenchError

__all__ = ["WorstCase", "worst_case", "metric_graph", "SURROGATES"]


@dataclass
class WorstCase:
    """Result of :func:`worst_case` (a certificate).

    Attributes
    ----------
    metric : str
    box : dict
        ``{"block.name[i]": (lo, hi)}``.
    point : dict
        The worst point found ``{"block.name[i]": value}``.
    value : float
        The metric at ``point``, re-simulated with :func:`workbench.sim.simulation.simulate_design`.
    bound : float or None
    verdict : str
        ``"fails"`` (value > bound), ``"holds"`` (no point above the bound found) or ``"worst"`` (no bound).
    evidence : dict
        Method, evaluations, starts and their values, seed, the search's own value at the point.
    t, tau, e : numpy.ndarray
        The worst run's time grid, applied torque and tracking error.
    status : str
        ``"ok"`` or the solver's failure message at the point (a failure is a falsification too).
    """

    metric: str
    box: dict
    point: dict
    value: float
    bound: float | None
    verdict: str
    evidence: dict = field(default_factory=dict)
    t: object = None
    tau: object = None
    e: object = None
    status: str = "ok"

    def _repr_html_(self):
        from ..report.display import worst_case_html

        return worst_case_html(self)

    def statement(self):
        """One line: the claim and its verdict."""
        box = ", ".join(f"{k} in [{lo:g}, {hi:g}]" for k, (lo, hi) in self.box.items())
        pt = ", ".join(f"{k}={v:.6g}" for k, v in self.point.items())
        claim = f"{self.metric} <= {self.bound:g} over {box}" if self.bound is not None else f"max {self.metric} over {box}"
        if self.status != "ok":
            return f"{claim}: fails (the solver fails at {pt}: {self.status})"
        if self.verdict == "fails":
            return f"{claim}: fails, {self.metric} = {self.value:.6g} at {pt}"
        if self.verdict == "holds":
            return f"{claim}: holds (largest found {self.value:.6g} at {pt}; sampling + optimisation, not a proof)"
        return f"{claim}: {self.value:.6g} at {pt}"

    def to_dict(self, trajectory=True):
        d = {"claim": self.statement(), "metric": self.metric, "box": {k: list(v) for k, v in self.box.items()},
             "point": self.point, "value": self.value, "bound": self.bound, "verdict": self.verdict,
             "status": self.status, "evidence": self.evidence}
        if trajectory and self.t is not None:
            d["trajectory"] = {"t": np.asarray(self.t).tolist(), "tau": np.asarray(self.tau).tolist(), "e": np.asarray(self.e).tolist()}
        return d


def _expand_box(box, targets):
    from .sweep_plan import column_name, resolve_name

    out = {}
    for key, b in (box or {}).items():
        try:
            lo, hi = (float(b[0]), float(b[1]))
        except (TypeError, ValueError, IndexError):
            raise WorkbenchError(f"box[{key!r}] must be (lo, hi), got {b!r}") from None
        if not (np.isfinite(lo) and np.isfinite(hi)):
            raise WorkbenchError(f"box[{key!r}] must be finite, got ({lo}, {hi})")
        if lo > hi:
            raise WorkbenchError(f"box[{key!r}] needs lo <= hi, got ({lo:g}, {hi:g})")
        t, idx = resolve_name(key, targets)
        if t.kind == "nominal":
            raise WorkbenchError(f"box[{key!r}]: nominal masses change the model; search them with a sweep grid")
        for i in idx:
            out[column_name(t, i)] = (lo, hi)
    if not out:
        raise WorkbenchError("worst_case needs a non-empty box")
    return out


def worst_case(scenario_or_design, box=None, *, metric="peak_abs_tau", bound=None, start=None, starts=3, budget=60,
               method="Nelder-Mead", seed=0, over=None):
    """Maximise ``metric`` over ``box`` (module docstring).

    Parameters
    ----------
    scenario_or_design : str or workbench.Design
    box : dict
        ``{"block.name[i]": (lo, hi)}`` (a name without index boxes all its entries).
    metric : str
        A metric column of a sweep (``"peak_abs_tau[0]"``) or its base name (the largest ``|.[i]|``).
    bound : float, optional
        The claimed bound ``metric <= bound``.
    start : workbench.sim.sweep.SweepResult, optional
        Start from its worst rows (those inside the box).
    starts : int
        Number of optimiser starts.
    budget : int
        Total simulations of the search.
    method : {"Nelder-Mead", "Powell", "ipopt"}
        ``"ipopt"``: gradient-based (:func:`_ipopt_search`); the box must leave the initial
        state and the integration breaks unchanged.
    seed : int
        Seed of the random start (when the sweep gives fewer than ``starts``).
    over : workbench.ident.estimate.Region, optional
        Search the robots of an identified region instead of a box
        (:func:`workbench.sim.sweep_region.region_worst_case`; returns its ``RegionWorstCase``).

    Returns
    -------
    WorstCase
    """
    if over is not None:
        from .sweep_plan import as_design
        from .sweep_region import region_worst_case

        if box is not None:
            raise WorkbenchError("worst_case: give a box or over=region, not both")
        return region_worst_case(as_design(scenario_or_design), over, metric=metric, bound=bound, start=start,
                                 starts=starts, budget=budget, method=method, seed=seed)
    from scipy.optimize import minimize

    from .simulation import simulate_design
    from .sweep_plan import Plan, as_design, resimulation_overrides, sweep_targets
    from .sweep_runner import metric_value, runner_for

    if method not in ("Nelder-Mead", "Powell", "ipopt"):
        raise WorkbenchError(f"unknown method {method!r}; known: Nelder-Mead, Powell, ipopt")
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 1:
        raise WorkbenchError(f"budget must be a positive integer, got {budget!r}")
    design = as_design(scenario_or_design)
    targets = sweep_targets(design)
    B = _expand_box(box, targets)
    cols = list(B)
    lo = np.array([B[c][0] for c in cols])
    hi = np.array([B[c][1] for c in cols])
    plan = Plan(design, cols, targets)
    runner = runner_for(design)
    evals = []
    failures = []

    def value(v):
        v = np.clip(np.asarray(v, dtype=float), lo, hi)
        try:
            p, x0 = plan.point(v)
        except WorkbenchError as exc:
            failures.append((v.tolist(), f"invalid: {exc}"))
            return -np.inf
        row, status, _ = runner.run(x0, p)
        if status != "ok":
            failures.append((v.tolist(), status))
            return np.inf  # a solver failure inside the box falsifies any bound
        m = metric_value(row, metric)
        evals.append((v.tolist(), m))
        return m

    # starts: the sweep's worst rows inside the box, then the centre, then seeded random points
    x_starts = []
    if start is not None:
        tab = start.ok()
        if all(c in tab.columns for c in cols) and len(tab):
            vals = np.array([metric_value(r, metric) for r in tab[start.metrics].to_dict("records")])
            for i in np.argsort(-vals, kind="stable"):
                x = tab.iloc[i][cols].to_numpy(dtype=float)
                if np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12):
                    x_starts.append(np.clip(x, lo, hi))
                if len(x_starts) >= starts:
                    break
    if len(x_starts) < starts:
        x_starts.append(0.5 * (lo + hi))
    rng = np.random.default_rng(seed)
    while len(x_starts) < starts:
        x_starts.append(rng.uniform(lo, hi))
    t0 = time.perf_counter()
    per = max(2, budget // max(1, len(x_starts)))
    runs = []
    best_x, best_v = None, -np.inf
    span = np.where(hi > lo, hi - lo, 1.0)
    if method == "ipopt":
        best_x, best_v, runs = _ipopt_search(design, runner, plan, cols, lo, hi, metric, x_starts, per, value)
        x_starts = []
    for x in x_starts:
        if len(evals) + len(failures) >= budget:
            break
        f0 = value(x)
        if f0 == np.inf:
            best_x, best_v = np.clip(x, lo, hi), np.inf
            break
        # optimise in the unit box (scaled), minimising -metric
        def obj(u):
            return -value(lo + u * span)

        u0 = (np.clip(x, lo, hi) - lo) / span
        opts = {"maxfev": per, "xatol": 1e-4, "fatol": 1e-6} if method == "Nelder-Mead" else {"maxfev": per, "xtol": 1e-4}
        if method == "Nelder-Mead":
            # an initial simplex of +-20 % of the box around the start (inside the box)
            simplex = [u0] + [np.clip(u0 + 0.2 * (np.eye(len(u0))[i] if u0[i] <= 0.5 else -np.eye(len(u0))[i]), 0, 1) for i in range(len(u0))]
            opts["initial_simplex"] = np.array(simplex)
        r = minimize(obj, u0, method=method, bounds=[(0.0, 1.0)] * len(u0), options=opts)
        xv, fv = lo + np.clip(r.x, 0, 1) * span, -float(r.fun)
        if f0 > fv:
            xv, fv = np.clip(x, lo, hi), f0
        runs.append({"start": dict(zip(cols, np.clip(x, lo, hi).tolist())), "start_value": f0, "value": fv, "nfev": int(r.nfev)})
        if fv > best_v:
            best_x, best_v = xv, fv
        if fv == np.inf:
            break
    if best_x is None:
        raise WorkbenchError("worst_case: no run inside the box could be evaluated" + (f" ({failures[0][1]})" if failures else ""))
    # the certificate: re-simulate the worst point directly (simulate_design, fresh integrators)
    p, x0 = plan.point(best_x)
    point = dict(zip(cols, [float(v) for v in best_x]))
    status, value_re, t, tau, e = "ok", np.inf, None, None, None
    try:
        res = simulate_design(design, overrides=resimulation_overrides(runner.cl, p, x0))
        from .signals import flatten_summary

        value_re = metric_value(flatten_summary(res.summary), metric)
        t, tau, e = res.t, res.x["tau"], res.x["e"]
    except WorkbenchError as exc:
        status = str(exc)
    if bound is None:
        verdict = "worst"
    else:
        verdict = "fails" if (status != "ok" or value_re > bound) else "holds"
    how = ("IPOPT (L-BFGS Hessian) on a smooth surrogate of the metric, gradients by CVODES forward sensitivities"
           if method == "ipopt" else f"scipy.optimize.minimize {method} (bounded, scaled to the unit box)")
    evidence = {"method": f"{how} from {len(runs)} start(s)",
                "evaluations": len(evals) + len(failures), "budget": budget, "starts": runs, "seed": seed,
                "search_value": best_v, "resimulated_value": value_re, "failures": failures[:5],
                "wall_s": time.perf_counter() - t0,
                "note": "the value is re-simulated with workbench.sim.simulation.simulate_design at the point"}
    return WorstCase(metric, B, point, float(value_re), bound, verdict, evidence, t, tau, e, status)


#: Smooth surrogates of the metrics for the gradient route (``key`` -> (signal, reduction)).
SURROGATES = {
    "peak_abs_tau": ("tau", "peak"), "peak_abs_fext": ("fext", "peak"), "rms_tracking_error": ("e", "rms"),
    "final_tracking_error": ("e", "final"), "max_abs_tracking_error_last_5s": ("e_last5", "peak"),
}


def _ipopt_search(design, runner, plan, cols, lo, hi, metric, starts, iters, value):
    r"""Gradient route of :func:`worst_case`: IPOPT maximises a smooth surrogate of ``metric``.

    The varied values ``v`` enter the parameter vector ``p(v)``; the trajectory at the output
    grid is CVODES's (``casadi.integrator``, one per segment between breaks) as an MX expression
    of ``v``, and its derivative is taken in forward mode (the objective Function has
    ``ad_weight = 0``), i.e. by CVODES forward sensitivities, one direction per varied value.
    Maxima over time and joints are replaced by the log-sum-exp

    .. math::

        \widetilde{\max}_j\, a_j = \frac{1}{\beta} \log \sum_j e^{\beta\, |a_j|_\epsilon},
        \qquad \max_j |a_j| \le \widetilde{\max}_j\, a_j \le \max_j |a_j| + \frac{\log m}{\beta}

    (``|a|_eps = sqrt(a^2 + eps^2)``) with ``log(m) / beta`` 0.5 % of the metric at the start.
    Every iterate IPOPT ends at is evaluated with the true metric by ``value`` (the sweep's route);
    the caller re-simulates the best one directly.
    """
    import re

    import casadi as ca

    if plan.x0_fixed is None:
        raise WorkbenchError("method='ipopt' needs a box over parameters that leave the initial state unchanged "
                             "(initial states or reference parameters are varied); use Nelder-Mead")
    if any(t.kind != "p" for t, _ in plan.cols):
        raise WorkbenchError("method='ipopt' varies parameters only; use Nelder-Mead")
    cl = runner.cl
    if cl.robot.nq != cl.robot.nv:
        raise WorkbenchError("method='ipopt' needs nq == nv (tracking errors as differences); use Nelder-Mead")
    base = metric.split("[")[0]
    if base not in SURROGATES:
        raise WorkbenchError(f"method='ipopt' supports the metrics {', '.join(SURROGATES)}; got {metric!r}")
    m_idx = re.match(r"^\w+\[(\d+)\]$", metric)
    i_sel = int(m_idx.group(1)) if m_idx else None
    grid0, breaks0 = runner.grid(plan.p_base)
    for corner in (lo, hi):
        if list(runner.grid(plan.point(corner)[0])[1]) != list(breaks0):
            raise WorkbenchError("method='ipopt' needs the integration breaks fixed over the box; use Nelder-Mead")
    v, a = metric_graph(runner, plan, SURROGATES[base], i_sel, breaks0)
    k = len(lo)
    m_exact = ca.Function("wc_metric", [v], [ca.mmax(ca.fabs(a))])
    results = []
    best_x, best_v = None, -np.inf
    for x in starts:
        x = np.clip(np.asarray(x, dtype=float), lo, hi)
        m0 = float(m_exact(x))
        scale = max(abs(m0), 1e-9)
        eps = 1e-6 * scale
        beta = np.log(max(a.numel(), 2)) / (0.005 * scale)
        absa = ca.sqrt(a**2 + eps**2)
        smax = ca.mmax(absa) + ca.log(ca.sum1(ca.exp(beta * (absa - ca.mmax(absa))))) / beta  # stable log-sum-exp
        fobj = ca.Function("wc_objective", [v], [-smax / scale], ["v"], ["f"], {"ad_weight": 0, "ad_weight_sp": 0})
        vs = ca.MX.sym("v", k)
        solver = ca.nlpsol("wc_ipopt", "ipopt", {"x": vs, "f": fobj(vs)},
                           {"ipopt.hessian_approximation": "limited-memory", "ipopt.max_iter": int(iters),
                            "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "ipopt.tol": 1e-6,
                            "error_on_fail": False})
        sol = solver(x0=x, lbx=lo, ubx=hi)
        st = solver.stats()
        xv = np.clip(np.array(sol["x"]).ravel(), lo, hi)
        fv = value(xv)  # the true metric on the sweep's route
        f0 = value(x)
        if f0 > fv:
            xv, fv = x, f0
        results.append({"start": dict(zip(cols, x.tolist())), "start_value": f0, "value": fv, "iterations": int(st.get("iter_count", 0)),
                        "ipopt_status": str(st.get("return_status", "")), "surrogate_at_end": -float(sol["f"]) * scale})
        if fv > best_v:
            best_x, best_v = xv, fv
        if fv == np.inf:
            break
    return best_x, best_v, results


def metric_graph(runner, plan, surrogate, i_sel, breaks):
    """``(v, a)``: the MX symbol of the varied values and the column of the metric's entries
    (``max |a|`` is the metric) as an MX expression of ``v`` through CVODES (see
    :func:`_ipopt_search`); ``surrogate`` is an entry of :data:`SURROGATES`, ``i_sel`` the
    joint index or None, ``breaks`` the integration breaks."""
    import casadi as ca

    from .integrate import dae as integrator_dae

    cl = runner.cl
    grid = runner.grid(plan.p_base)[0]
    N = len(grid)
    name, red = surrogate
    v = ca.MX.sym("v", len(plan.cols))
    idx = [t.start + i for t, i in plan.cols]
    p = ca.MX(ca.DM(plan.p_base))
    for j, ix in enumerate(idx):
        p[ix] = v[j]
    dae = integrator_dae(cl.rhs, cl.nx, cl.np)  # the SX right-hand side: CVODES's sensitivities need its second derivatives
    cuts = [0] + [int(np.searchsorted(grid, b)) for b in sorted(breaks)] + [N - 1]
    xk = ca.MX(ca.DM(plan.x0_fixed))
    pieces = [xk]
    opts = runner.integrator_options()
    for a, b in zip(cuts[:-1], cuts[1:]):
        if b <= a:
            continue
        F = ca.integrator(f"wc_seg{a}", "cvodes", dae, float(grid[a]), [float(t) for t in grid[a + 1 : b + 1]], opts)
        xf = F(x0=xk, p=p)["xf"]
        pieces.append(xf)
        xk = xf[:, -1]
    X = ca.horzcat(*pieces)
    outs = dict(zip(cl.outputs.name_out(), cl.outputs.map(N)(ca.DM(grid).T, X, ca.repmat(p, 1, N))))
    sl = cl.state_slices()
    e = outs["qr"] - X[sl["q"].start : sl["q"].stop, :]
    i5 = int(np.argmax(grid >= grid[-1] - 5))
    sig = {"tau": outs["tau"], "fext": outs["fext"], "e": e, "e_last5": e[:, i5:]}
    A = sig[name]
    rows = [i_sel] if i_sel is not None else list(range(A.size1()))
    if red == "rms":
        entries = [ca.sqrt(ca.sum2(A[i, :] ** 2) / N) for i in rows]
    elif red == "final":
        entries = [A[i, -1] for i in rows]
    else:
        entries = [A[i, c] for i in rows for c in range(A.size2())]
    a = ca.vertcat(*entries)
    return v, a


# ``wb.worst_case`` is this module (imported on first use, workbench.__init__): callable as
# :func:`worst_case`, as ``wb.sweep`` is.
class _CallableModule(type(sys)):
    def __call__(self, scenario_or_design, box=None, **kwargs):
        return worst_case(scenario_or_design, box, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
