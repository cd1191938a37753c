"""The outputs of a chapter-6 synchronization run: ``trajectory.csv``, ``signals.npz``, ``summary.json``,
the panels like the thesis's Figs. 6-7 to 6-22, the loop comparison and the animation."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from workbench.sim.figures import pyplot as _plt
from workbench.sim.results import json_default as _json_default

__all__ = ["write", "sync_figures", "loop_comparison_figure", "animate"]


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
