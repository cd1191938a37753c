"""Figures of a run (``positions.png``, ``torques.png``, ...) and of a comparison of runs.

Every figure is laid out once (``tight_layout`` with :data:`LAYOUT_PAD`) and drawn once by
:func:`save_figure`: no ``bbox_inches="tight"``, which draws a figure again (with rendering
off) and measures it again to crop it: two passes over the artists instead of four.
matplotlib is imported by the first figure only.

A run's figures are described by plain data (:func:`run_figure_data`, which pickles) and built,
laid out and drawn by the drawing processes of :mod:`workbench.sim.figure_pool`: up to 2 (the
cores there are, :func:`figure_workers`; ``WORKBENCH_FIGURE_WORKERS=1`` draws them here), forked
before the run by ``workbench simulate`` so that matplotlib is imported while the run is
simulated. Each figure's PNG is the same bytes whichever process draws it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .figure_pool import draw, figure_workers

__all__ = ["pyplot", "ROUNDOFF", "LAYOUT_PAD", "TITLE_HEIGHT", "save_figure", "tight_params", "figure_workers", "panel", "observer_label",
           "joint_positions", "joint_velocity_units", "run_figure_data", "run_figure_plan", "run_figure", "draw_run_figures",
           "run_jobs", "run_figures", "COMPARISON_ROWS", "comparison_data", "draw_comparison", "comparison_jobs",
           "comparison_figures"]


def pyplot():
    """``matplotlib.pyplot`` on the non-interactive Agg backend (figures are written to files)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


#: Padding of the one layout pass around a figure, in font sizes: 0.72 x 10 pt = 0.1 in, the margin that
#: ``bbox_inches="tight"`` (matplotlib's ``savefig.pad_inches``) left when it cropped the figure.
LAYOUT_PAD = 0.72

#: Height of a figure's title (10 pt, one line), in inches: the panels (and their own pad) start below it.
TITLE_HEIGHT = 0.15


def save_figure(fig, path, *, title=None, dpi=100, plt=None):
    """Lay ``fig`` out once and write it to ``path`` in one draw (and close it).

    ``title`` (10 pt) goes one pad (0.1 in at 10 pt) below the top edge and the panels below it:
    :func:`tight_params` (``fig.tight_layout(pad=LAYOUT_PAD, rect=...)``'s parameters from one
    measurement) places the labels, titles and legends, and the figure is saved as laid out, with
    ``savefig`` without ``bbox_inches="tight"`` (which would draw it a second time to find its
    bounding box).
    """
    import matplotlib

    h = fig.get_figheight()
    margin = LAYOUT_PAD * float(matplotlib.rcParams["font.size"]) / 72.0  # tight_layout's pad, in inches
    top = 1.0
    if title:
        suptitle = fig.suptitle(title, fontsize=10, y=1.0 - margin / h, va="top")
        top = 1.0 - (margin + TITLE_HEIGHT) / h
    else:
        suptitle = None
    params = tight_params(fig, pad=LAYOUT_PAD, rect=(0.0, 0.0, 1.0, top), suptitle=suptitle)
    if params:
        fig.subplots_adjust(**params)
    fig.savefig(path, dpi=dpi)
    (plt or pyplot()).close(fig)


def tight_params(fig, *, pad=LAYOUT_PAD, rect=(0.0, 0.0, 1.0, 1.0), suptitle=None):
    """The subplot parameters ``fig.tight_layout(pad=pad, rect=rect)`` sets, from one measurement.

    matplotlib's tight layout with a ``rect`` measures every Axes' decorations twice (once for
    the margins, then again, with the same figure, to fit them into ``rect``); this measures once
    (``Axes.get_tightbbox(for_layout_only=True)``, the public form of the same measurement) and
    does both steps' arithmetic, so that the parameters are the same
    (``tests/test_figures_parallel.py`` compares them with ``tight_layout``'s) at half the cost.
    For a grid of Axes of one gridspec, as the workbench's figures are; ``suptitle``: the
    figure's suptitle Text if it has one (``fig.suptitle``'s return value: the measured top margin
    makes room for it, as ``tight_layout`` does). ``None`` when the decorations do not fit
    (``tight_layout`` then warns and does nothing).
    """
    import matplotlib

    axes = [ax for ax in fig.axes if ax.get_visible()]
    specs = [ax.get_subplotspec() for ax in axes]
    if not axes or any(ss is None for ss in specs):
        return None
    renderer = fig.canvas.get_renderer()
    rows, cols = specs[0].get_gridspec().get_geometry()
    inv = fig.transFigure.inverted()
    vspaces, hspaces = np.zeros((rows + 1, cols)), np.zeros((rows, cols + 1))
    for ax, ss in zip(axes, specs):
        box = ss.get_position(fig)
        tight = inv.transform_bbox(ax.get_tightbbox(renderer, for_layout_only=True))
        r, c = ss.rowspan, ss.colspan
        hspaces[r, c.start] += box.xmin - tight.xmin
        hspaces[r, c.stop] += tight.xmax - box.xmax
        vspaces[r.start, c] += tight.ymax - box.ymax
        vspaces[r.stop, c] += box.ymin - tight.ymin
    w, h = fig.get_size_inches()
    pad_inch = pad * float(matplotlib.rcParams["font.size"]) / 72.0

    def fit(margins):
        """``_auto_adjust_subplotpars``' arithmetic: the margins given (or measured), then the spaces."""
        left, bottom, right, top = margins
        left = left or max(hspaces[:, 0].max(), 0) + pad_inch / w
        right = right or max(hspaces[:, -1].max(), 0) + pad_inch / w
        if not top:
            top = max(vspaces[0, :].max(), 0) + pad_inch / h
            if suptitle is not None and suptitle.get_in_layout():
                top += inv.transform_bbox(suptitle.get_window_extent(renderer)).height + pad_inch / h
        bottom = bottom or max(vspaces[-1, :].max(), 0) + pad_inch / h
        if left + right >= 1 or bottom + top >= 1:
            return None
        out = {"left": left, "right": 1 - right, "bottom": bottom, "top": 1 - top}
        if cols > 1:
            hs = hspaces[:, 1:-1].max() + pad_inch / w
            wa = (1 - right - left - hs * (cols - 1)) / cols
            if wa < 0:
                return None
            out["wspace"] = hs / wa
        if rows > 1:
            vs = vspaces[1:-1, :].max() + pad_inch / h
            ha = (1 - top - bottom - vs * (rows - 1)) / rows
            if ha < 0:
                return None
            out["hspace"] = vs / ha
        return out

    first = fit((None, None, None, None))
    if first is None or rect is None:
        return first
    left, bottom, right, top = rect
    left, bottom = left + first["left"], bottom + first["bottom"]
    right, top = right - (1 - first["right"]), top - (1 - first["top"])
    return fit((left, bottom, 1 - right if right else None, 1 - top if top else None))


#: Below this largest magnitude a panel holds only floating-point round-off (it is flagged and log-scaled).
ROUNDOFF = 1e-9


def panel(ax, t, curves, ylabel, title=None, *, xlim=None):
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


def run_figure_data(res):
    """What :func:`run_figures` draws of a run, as plain data (arrays, strings, lists: it pickles,
    so that a drawing process forked before the run can draw it, :mod:`workbench.sim.figure_pool`)."""
    t, x, n = res.t, res.x, res.x["e"].shape[1]
    obs = "qhat" in x
    cl = res.closed_loop
    model = cl.robot.model if cl is not None else None
    pos = joint_positions(model, x["q"])  # angles of continuous joints, not their (cos, sin)
    shown = {"q": pos["values"]}
    for k in ("qr", "qhat"):
        if k in x:  # unwrapped from the branch of the true angle at t = 0
            shown[k] = joint_positions(model, x[k], anchor=pos["values"][0])["values"]
    rc = cl.components.get("controller") if cl is not None else None
    states = list(rc.state_layout) if rc else []
    keys = ["q", "qd", "qr", "qrd", "tau", "e"] + (["qhat", "qdhat", "ehat", "eq", "eqd"] if obs else [])
    keys += [k for k, _ in states]
    force = cl is None or "disturbance" in cl.components
    if force:
        keys.append("fext")
    return {
        "t": np.asarray(t), "x": {k: np.asarray(x[k]) for k in dict.fromkeys(keys)}, "n": n, "obs": obs,
        "tag": f"{res.name} ({observer_label(res.parameters)})", "force": force,
        "shown": shown, "pos_labels": pos["labels"],
        "vel_labels": [f"joint {i + 1} velocity ({u})" for i, u in enumerate(joint_velocity_units(model, n))],
        "states": states, "truth": dict(res.summary.get("true_values", {})) if states else {},
        "controller": rc.component.name if rc else "",
    }


def run_figure_plan(data):
    """The figures of a run, in drawing order: ``[(file name, number of panels), ...]``."""
    plan = [("force.png", 1)] if data["force"] else []
    plan += [("positions.png", len(data["pos_labels"])), ("velocities.png", len(data["vel_labels"]))]
    if data["obs"]:
        plan.append(("estimation_errors.png", 4))
    plan += [("tracking_errors.png", 2), ("torques.png", 1)]
    if data["states"]:
        plan.append(("adaptive.png", (1 if any(s == 1 for _, s in data["states"]) else 0)
                     + sum(1 for _, s in data["states"] if s > 1)))
    return plan


def run_figure(plt, data, name):
    """Build the figure ``name`` (a file name of :func:`run_figure_plan`) of a run: ``(fig, title)``."""
    t, x, n, obs, tag = data["t"], data["x"], data["n"], data["obs"], data["tag"]
    if name == "force.png":
        fig, ax = plt.subplots(figsize=(6.4, 3.2))
        f = x["fext"]
        lab = "xyz" if f.shape[1] == 3 else [str(i + 1) for i in range(f.shape[1])]
        panel(ax, t, [(f[:, i], f"F{lab[i]}(t)", "-") for i in range(f.shape[1]) if np.any(f[:, i])]
              or [(f[:, 0], "F = 0", "-")], "Fext (N)")
        return fig, f"external force, {tag}"
    if name in ("positions.png", "velocities.png"):
        key, ref, true, what, sig, labels = (("qhat", "qr", "q", "position", data["shown"], data["pos_labels"])
                                             if name == "positions.png" else
                                             ("qdhat", "qrd", "qd", "velocity", x, data["vel_labels"]))
        m = len(labels)
        fig, axs = plt.subplots(m, 1, figsize=(6.4, 2.6 * m), squeeze=False)
        for i in range(m):
            cur = ([(sig[key][:, i], f"{key}{i + 1}", "-")] if obs else []) + [
                (sig[ref][:, i], f"{ref}{i + 1}", "--"), (sig[true][:, i], f"{true}{i + 1} (true)", ":")]
            panel(axs[i, 0], t, cur, labels[i])
        return fig, f"{'estimated and ' if obs else ''}reference {what}s, {tag}"
    if name == "estimation_errors.png":
        eq = [(x["eq"][:, i], f"q{i + 1} - qhat{i + 1}", "-") for i in range(n)]
        eqd = [(x["eqd"][:, i], f"qd{i + 1} - qdhat{i + 1}", "-") for i in range(n)]
        zoom = _transient(t, [c[0] for c in eq + eqd])
        ncol = 2 if zoom else 1
        fig, axs = plt.subplots(2, ncol, figsize=(6.4 * ncol, 5.2), squeeze=False)
        panel(axs[0, 0], t, eq, "q - qhat (rad)", "position estimation error")
        panel(axs[1, 0], t, eqd, "qd - qdhat (rad/s)", "velocity estimation error")
        if zoom:
            panel(axs[0, 1], t, eq, "q - qhat (rad)", f"zoom on the start-up transient, t <= {zoom[1]:.3g} s", xlim=zoom)
            panel(axs[1, 1], t, eqd, "qd - qdhat (rad/s)", f"zoom, t <= {zoom[1]:.3g} s", xlim=zoom)
        return fig, f"estimation errors, {tag}"
    if name == "tracking_errors.png":
        fig, axs = plt.subplots(2, 1, figsize=(6.4, 5.2))
        cur = [(x["ehat"][:, i], f"qr{i + 1} - qhat{i + 1}", "-") for i in range(n)] if obs else []
        panel(axs[0], t, cur + [(x["e"][:, i], f"qr{i + 1} - q{i + 1} (true)", ":") for i in range(n)],
              "position tracking error (rad)")
        vel = "qdhat" if obs else "qd"
        ed = x["qrd"] - x[vel]
        panel(axs[1], t, [(ed[:, i], f"qrd{i + 1} - {vel}{i + 1}", "-") for i in range(n)], "velocity tracking error (rad/s)")
        return fig, f"tracking errors, {tag}"
    if name == "torques.png":
        fig, ax = plt.subplots(figsize=(6.4, 3.2))
        panel(ax, t, [(x["tau"][:, i], f"tau{i + 1}", "-") for i in range(n)], "applied torque (N m)")
        return fig, f"applied torque, {tag}"
    if name == "adaptive.png":
        states, truth = data["states"], data["truth"]
        scal = [k for k, s_ in states if s_ == 1]
        vec = [k for k, s_ in states if s_ > 1]
        rows = (1 if scal else 0) + len(vec)
        fig, axs = plt.subplots(rows, 1, figsize=(6.4, 2.6 * rows), squeeze=False)
        r = 0
        if scal:
            panel(axs[0, 0], t, [(x[k][:, 0], k, "-") for k in scal], "state value (SI)", "scalar states")
            r = 1
        for k in vec:
            cur = [(x[k][:, i], f"{k}{i + 1}", "-") for i in range(x[k].shape[1])]
            cur += [(np.full_like(t, v), f"{k}{i + 1} (true)", ":") for i, v in enumerate(truth.get(k, []))]
            panel(axs[r, 0], t, cur, f"{k} (SI)", f"{k}" + (" and its true value" if k in truth else ""))
            r += 1
        return fig, f"controller states ({data['controller']}), {tag}"
    raise ValueError(f"no run figure {name!r}")


def draw_run_figures(data, folder, names):
    """Build and write the figures ``names`` of a run (:func:`run_figure_data`) into ``folder``, here."""
    plt = pyplot()
    for name in names:
        fig, title = run_figure(plt, data, name)
        save_figure(fig, Path(folder) / name, title=title, plt=plt)


def run_jobs(res, folder):
    """The drawing jobs of a run's figures: ``[(draw_run_figures, (data, folder, [name]), panels), ...]``
    (:func:`workbench.sim.figure_pool.draw`)."""
    data = run_figure_data(res)
    return [(draw_run_figures, (data, str(folder), [name]), nax) for name, nax in run_figure_plan(data)]


def run_figures(res, folder):
    """PNG panels of a run (one file per figure group), drawn for the signals the design has.

    ``force.png`` (the disturbance, if any; cf. Fig. 5-3), ``positions.png`` (qhat_i, qr_i and
    the true q_i, cf. 5-4/5-5), ``velocities.png`` (cf. 5-6/5-7), ``estimation_errors.png`` (with
    an observer: q - qhat, qd - qdhat, cf. 5-8/5-9, with a zoom on a start-up transient, round-off
    panels flagged on a log scale), ``tracking_errors.png`` (cf. 5-10/5-11), ``torques.png``
    (cf. 5-12) and ``adaptive.png`` (the controller's own states beside the true values the
    component declares, e.g. ahat, etahat, Thetahat of (5.9)-(5.11)). The scenario is named once
    per figure (its title). Drawn by :func:`workbench.sim.figure_pool.draw` (the drawing processes
    of a running pool, else forked now, else here).
    """
    draw(run_jobs(res, folder))


def comparison_data(runs):
    """What :func:`comparison_figures` draws, as plain data: ``{run name: (t, {signal: array})}``."""
    return {nm: (np.asarray(r.t), {k: np.asarray(r.x[k]) for k, _, _ in COMPARISON_ROWS}) for nm, r in runs.items()}


#: The rows of the comparison figure: (signal, y label, curve label).
COMPARISON_ROWS = (("tau", "applied torque (N m)", "tau"), ("ehat", "qr - qhat (rad)", "qr - qhat"),
                   ("eqd", "qd - qdhat (rad/s)", "qd - qdhat"))


def draw_comparison(data, folder):
    """Build and write ``comparison.png`` of :func:`comparison_data` into ``folder``, here."""
    plt = pyplot()
    names = list(data)
    rows = COMPARISON_ROWS
    fig, axs = plt.subplots(len(rows), len(names), figsize=(6.4 * len(names), 2.8 * len(rows)), squeeze=False)
    for j, nm in enumerate(names):
        t, x = data[nm]
        for i, (key, ylabel, lab) in enumerate(rows):
            a = x[key]
            panel(axs[i, j], t, [(a[:, k], f"{lab}, joint {k + 1}", "-") for k in range(a.shape[1])], ylabel,
                  nm if i == 0 else None)
    save_figure(fig, Path(folder) / "comparison.png", plt=plt)


def comparison_jobs(runs, folder):
    """The drawing job of :func:`comparison_figures` (:func:`workbench.sim.figure_pool.draw`)."""
    return [(draw_comparison, (comparison_data(runs), str(folder)), 3 * len(runs))]


def comparison_figures(runs, folder):
    """Section 5.7 style: the runs side by side (torques, tracking and estimation errors)."""
    draw(comparison_jobs(runs, folder))
