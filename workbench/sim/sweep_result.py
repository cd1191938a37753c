"""The result of a sweep (:class:`SweepResult`: the run table, the worst runs) and its files:
``table.csv``, ``table.parquet``, ``summary.json``, ``worst/run-<k>.csv`` and the figures."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .sweep_runner import metric_value

__all__ = ["INTERRUPTED", "SweepResult", "result_table", "write_outputs"]

#: The status of a run a Ctrl-C kept from running.
INTERRUPTED = "not run (interrupted)"


@dataclass
class SweepResult:
    """Result of :func:`workbench.sim.sweep.sweep`.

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
        from ..report.display import sweep_html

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


def result_table(columns, V, rows, status, pd):
    """``(table, metric columns)``: the ``pandas`` (module ``pd``) DataFrame of a sweep, one row per run: the
    varied ``columns`` (values ``V``), the metrics of the ``rows``, ``nsteps``, ``status`` and ``wall_s``."""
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


def write_outputs(res, folder, *, worst_case=None, figures=True):
    """``table.csv``, ``table.parquet``, ``summary.json``, ``worst/run-<k>.csv``, then the figures
    (``histograms.png``, ``metric_vs_parameters.png``, ``worst_trajectories.png``; none with
    ``figures=False``: matplotlib is then not imported)."""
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
    if figures:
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
