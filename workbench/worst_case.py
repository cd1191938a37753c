r"""Worst-case search over an uncertainty box: a falsification certificate of a robustness claim.

:func:`worst_case` maximises one metric of a design's run over a box of varied quantities

.. math::

    \max_{v \in [lo, hi]} m(v), \qquad m = \text{e.g. } \max_{i,k} |\tau_i(t_k)|

with a derivative-free optimiser (``scipy.optimize.minimize``, Nelder-Mead with bounds, or
Powell) started from the worst samples of a sweep (:func:`workbench.sweep.sweep`) and the box
centre. The worst point is then **re-simulated directly** with
:func:`workbench.simulation.simulate_design` (fresh integrators, the full signal path) and
that value is what is reported. With a claimed ``bound`` (``m <= bound over the box``) the
verdict is ``fails`` when the re-simulated worst value exceeds it (the point is the
counterexample), otherwise ``holds`` -- evidence from sampling plus optimisation, not a proof.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .errors import WorkbenchError

__all__ = ["WorstCase", "worst_case"]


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
        The metric at ``point``, re-simulated with :func:`workbench.simulation.simulate_design`.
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
    from .sweep import _column, _resolve_name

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
        t, idx = _resolve_name(key, targets)
        if t.kind == "nominal":
            raise WorkbenchError(f"box[{key!r}]: nominal masses change the model; search them with a sweep grid")
        for i in idx:
            out[_column(t, i)] = (lo, hi)
    if not out:
        raise WorkbenchError("worst_case needs a non-empty box")
    return out


def _overrides(cl, p, x0):
    """simulate_design overrides reproducing ``(p, x0)`` exactly."""
    ov = {b: {k: v for k, v in vals.items()} for b, vals in cl.unpack_params(p).items()}
    parts = cl.split_state(x0)
    ov["q0"], ov["qd0"] = parts["q"], parts["qd"]
    ov["initial"] = {k: v for k, v in parts.items() if k not in ("q", "qd")}
    return ov


def worst_case(scenario_or_design, box, *, metric="peak_abs_tau", bound=None, start=None, starts=3, budget=60,
               method="Nelder-Mead", seed=0):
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
    start : workbench.sweep.SweepResult, optional
        Start from its worst rows (those inside the box).
    starts : int
        Number of optimiser starts.
    budget : int
        Total simulations of the search.
    method : {"Nelder-Mead", "Powell"}
    seed : int
        Seed of the random start (when the sweep gives fewer than ``starts``).

    Returns
    -------
    WorstCase
    """
    from scipy.optimize import minimize

    from .simulation import simulate_design
    from .sweep import _as_design, _Plan, _targets, metric_value, runner_for

    if method not in ("Nelder-Mead", "Powell"):
        raise WorkbenchError(f"unknown method {method!r}; known: Nelder-Mead, Powell")
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 1:
        raise WorkbenchError(f"budget must be a positive integer, got {budget!r}")
    design = _as_design(scenario_or_design)
    targets = _targets(design)
    B = _expand_box(box, targets)
    cols = list(B)
    lo = np.array([B[c][0] for c in cols])
    hi = np.array([B[c][1] for c in cols])
    plan = _Plan(design, cols, targets)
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
        res = simulate_design(design, overrides=_overrides(runner.cl, p, x0))
        from .sweep import _flatten

        value_re = metric_value(_flatten(res.summary), metric)
        t, tau, e = res.t, res.x["tau"], res.x["e"]
    except WorkbenchError as exc:
        status = str(exc)
    if bound is None:
        verdict = "worst"
    else:
        verdict = "fails" if (status != "ok" or value_re > bound) else "holds"
    evidence = {"method": f"scipy.optimize.minimize {method} (bounded, scaled to the unit box) from {len(runs)} start(s)",
                "evaluations": len(evals) + len(failures), "budget": budget, "starts": runs, "seed": seed,
                "search_value": best_v, "resimulated_value": value_re, "failures": failures[:5],
                "wall_s": time.perf_counter() - t0,
                "note": "the value is re-simulated with workbench.simulation.simulate_design at the point"}
    return WorstCase(metric, B, point, float(value_re), bound, verdict, evidence, t, tau, e, status)
