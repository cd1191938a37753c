r"""The identification report (``workbench identify --report`` writes ``DIR/report.html``).

One self-contained page (the design reports' renderer, :func:`workbench.report.render.render_html`)
with:

- **summary**: base parameters, rows used, the condition number of the column-scaled base
  regressor, the covariance's parts, the consistent fit's status;
- **prediction**: per joint, the torque of the validation log (or, without one, of the data),
  low-pass filtered, beside the prediction of the URDF's model (rigid body only, no drive terms)
  and of the identified model, both filtered alike; their NRMSE (over the joint's filtered torque
  RMS) in the caption;
- **residuals**: per joint, the identified model's residual over time;
- **parameters**: every base parameter's combination, WLS value, standard deviation, relative
  standard deviation, the OLS value and the consistent fit's value;
- **feasibility of M** (Sousa & Cortesão 2014): at :data:`FEASIBILITY_SAMPLES` seeded
  configurations, the share where the mass matrix that a parameter vector implies is not
  positive definite, for the OLS and WLS estimates and the consistent fit. ``M(q)`` is exactly
  identifiable from the base parameters: its column ``i`` is :math:`W_b(q, 0, e_i)\beta -
  W_b(q, 0, 0)\beta` (armature included).

The figures are written by :func:`workbench.sim.figures.save_figure` into ``DIR/figures/`` and
embedded in the page.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["FEASIBILITY_SAMPLES", "FEASIBILITY_SEED", "mass_feasibility", "report_sections", "write_report"]

#: Configurations at which the mass matrices are checked.
FEASIBILITY_SAMPLES = 500
#: Seed of those configurations.
FEASIBILITY_SEED = 2014


def _mass_matrices(ident, beta, Q):
    """M(q) (K x n x n) at the columns of ``Q`` (n x K) from base parameters ``beta``."""
    cols, base = ident.columns, ident.base
    n, K = Q.shape
    V = np.zeros((n, K))
    A0 = np.zeros((n, K))
    g = (cols.numeric(Q, V, A0)[:, base.columns] @ beta).reshape(K, n)
    M = np.empty((K, n, n))
    for i in range(n):
        A = np.zeros((n, K))
        A[i] = 1.0
        M[:, :, i] = (cols.numeric(Q, V, A)[:, base.columns] @ beta).reshape(K, n) - g
    return M


def mass_feasibility(ident, samples=FEASIBILITY_SAMPLES, seed=FEASIBILITY_SEED):
    """Share of ``samples`` seeded configurations where M is not positive definite, per estimate.

    Returns ``{"ols": share, "wls": share, "consistent": share, "samples": samples, "seed": seed,
    "min_eigenvalue": {...}}`` (the smallest eigenvalue of M over the configurations, per estimate).
    """
    Q, _, _ = ident.robot_nominal.random_state(seed, samples)
    est = {"ols": ident.fit.ols, "wls": ident.fit.beta, "consistent": ident.base.grouping @ ident.standard}
    out = {"samples": int(samples), "seed": int(seed), "min_eigenvalue": {}}
    for k, beta in est.items():
        M = _mass_matrices(ident, beta, Q)
        w = np.linalg.eigvalsh(0.5 * (M + M.transpose(0, 2, 1)))[:, 0]
        out[k] = float(np.mean(w <= 0))
        out["min_eigenvalue"][k] = float(w.min())
    return out


def _predictions(ident, lg):
    """Filtered logged torque, URDF-model and identified predictions (filtered alike) on a log."""
    import pinocchio as pin

    from . import data as logs

    p = logs.prepare(lg, cutoff=ident.processing["cutoff_hz"], decimate=1, torque=ident.processing["torque"],
                     what="report")
    r = ident.robot_nominal
    d = r.model.createData()
    nom = np.array([pin.rnea(r.model, d, p.q[i], p.qd[i], p.qdd[i]) for i in range(p.t.size)])
    f = (lambda x: logs.lowpass(x, p.rate, p.cutoff))
    return p.t, p.tau, f(nom), f(ident.predict(p.q, p.qd, p.qdd))


def _nrmse(pred, ref):
    rms = np.sqrt(np.mean(ref ** 2, axis=0))
    return np.sqrt(np.mean((pred - ref) ** 2, axis=0)) / np.where(rms > 0, rms, 1.0)


def _figures(ident, t, tau, nom, pred, figdir, what):
    from ..report.render import Figure
    from ..sim.figures import pyplot, save_figure

    plt = pyplot()
    names = ident.joints
    n = len(names)
    rows = (n + 1) // 2
    out = []
    for kind in ("prediction", "residuals"):
        fig, axes = plt.subplots(rows, 2, figsize=(10, 2.1 * rows), sharex=True, squeeze=False)
        for k in range(n):
            ax = axes.flat[k]
            if kind == "prediction":
                ax.plot(t, tau[:, k], "k", lw=1.2, label="logged (filtered)")
                ax.plot(t, nom[:, k], "C3", lw=0.9, ls="--", label="URDF model")
                ax.plot(t, pred[:, k], "C0", lw=0.9, label="identified")
            else:
                ax.plot(t, pred[:, k] - tau[:, k], "C0", lw=0.8, label="identified - logged")
                ax.axhline(0.0, color="0.6", lw=0.6)
            ax.set_title(names[k], fontsize=9)
            ax.set_ylabel("N m" if kind == "prediction" else "residual (N m)", fontsize=8)
            ax.tick_params(labelsize=7)
        for ax in list(axes.flat)[n:]:
            ax.set_visible(False)
        for ax in axes[-1]:
            ax.set_xlabel("t (s)", fontsize=8)
        axes.flat[0].legend(fontsize=7, loc="best")
        path = Path(figdir) / f"ident_{kind}.png"
        title = f"Torques on the {what} log" if kind == "prediction" else f"Residuals of the identified model, {what} log"
        save_figure(fig, path, title=title, plt=plt)
        e_nom, e_id = _nrmse(nom, tau), _nrmse(pred, tau)
        cap = (f"{title}; NRMSE per joint, identified: {', '.join(f'{x:.1%}' for x in e_id)}; URDF model: "
               f"{', '.join(f'{x:.1%}' for x in e_nom)} (filtered alike, over the filtered torque RMS).")
        out.append(Figure(path.name, path.read_bytes(), cap, "workbench identify --report"))
    return out


def report_sections(ident, figdir, validate=None, data=None):
    """The report's :class:`~workbench.report.render.Section` list; figures go to ``figdir``."""
    from ..report.render import Section, Table
    from .columns import combination_text

    js = ident.to_json()
    fit = ident.fit
    lg, what = (validate, "validation") if validate is not None else (data, "identification")
    summary = Section("summary", "Summary")
    cov = js["covariance"]
    summary.blocks.append(
        f"{ident.base.rank} base parameters from {fit.rows} rows ({ident.processing['samples_used']} samples of "
        f"{len(ident.joints)} joints); condition number of the column-scaled base regressor "
        f"{ident.condition_number:.1f}. Covariance: {cov['method']}, bandwidth {cov['bandwidth']}, plus the "
        f"processing term (the fit repeated at {', '.join(f'{c:g}' for c in ident.processing['sensitivity_cutoffs_hz'])} Hz). "
        f"Consistent fit: {ident.consistent_info.get('status')} ({ident.consistent_info.get('solver')}).")
    secs = [summary]
    if lg is not None:
        t, tau, nom, pred = _predictions(ident, lg)
        figs = _figures(ident, t, tau, nom, pred, figdir, what)
        secs.append(Section("prediction", "Prediction", blocks=[figs[0]],
                            data={"nrmse_identified": _nrmse(pred, tau).tolist(), "nrmse_urdf": _nrmse(nom, tau).tolist(),
                                  "log": what}))
        secs.append(Section("residuals", "Residuals", blocks=[figs[1]]))
    rows = []
    xb = ident.base.grouping @ ident.standard
    for i, b in enumerate(js["base"]):
        rel = b["relative_std"]
        rows.append([b["name"], combination_text(b["combination"]), f"{b['value']:.6g}", f"{b['std']:.3g}",
                     "-" if rel is None else f"{rel:.2%}", f"{b['value_ols']:.6g}", f"{xb[i]:.6g}"])
    secs.append(Section("parameters", "Base parameters", blocks=[Table(
        "ident_parameters", ["name", "combination", "WLS value", "std", "relative std", "OLS value", "consistent"], rows,
        "Base parameters: WLS estimate, its standard deviation (HAC, CR3, plus the processing term) and relative "
        "standard deviation, the OLS estimate and the consistent fit's base combination.", "workbench identify --report")]))
    feas = mass_feasibility(ident)
    frows = [[k, f"{feas[k]:.1%}", f"{feas['min_eigenvalue'][k]:.3g}"] for k in ("ols", "wls", "consistent")]
    secs.append(Section("feasibility", "Feasibility of M", data={"feasibility": feas}, blocks=[
        f"The mass matrix each estimate implies, at {feas['samples']} configurations drawn with seed {feas['seed']} "
        "(Sousa & Cortesão 2014: least squares on a WAM gave a matrix that is not positive definite at 55 % of them).",
        Table("ident_feasibility", ["estimate", "M not positive definite", "smallest eigenvalue of M"], frows,
              "Share of sampled configurations where M is not positive definite.", "workbench identify --report")]))
    return secs


def write_report(ident, folder, validate=None, data=None):
    """Write ``report.html`` and ``figures/ident_*.png`` into an existing ``folder``; returns the page's path.

    ``validate`` / ``data``: the logs (paths, mappings or :class:`~workbench.ident.data.Log`) whose
    torques the prediction figures show (the validation log if given).
    """
    from .. import __version__
    from ..report.render import render_html
    from . import data as logs

    folder = Path(folder)
    figdir = folder / "figures"
    figdir.mkdir(exist_ok=True)
    r = ident.robot_nominal
    vl = logs.as_log(r, validate, "validate") if validate is not None else None
    dl = logs.as_log(r, data, "data") if data is not None else None
    secs = report_sections(ident, figdir, vl, dl)
    meta = {"title": f"Identification of {r.name}", "subtitle": f"Joints {', '.join(ident.joints)}.",
            "command": "workbench identify --report", "version": __version__}
    path = folder / "report.html"
    path.write_text(render_html(secs, meta))
    return path
