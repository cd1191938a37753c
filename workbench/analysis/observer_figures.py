"""Figures of an observer design: poles and error transfer (:func:`plot_design`), peaking
(:func:`plot_peaking`).
"""
from __future__ import annotations

import numpy as np

from .hinf import error_transfer

__all__ = ["plot_design", "plot_peaking"]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def plot_design(design, path):
    """Figure: pole map of ``A - LC`` (``control.pole_zero_plot``), singular values of
    ``G(jw)`` (``control.singular_values_plot``) and, for ``hgo``, ``||G||_inf`` versus eps."""
    import control

    plt = _plt()
    hv = design.report.get("hinf_versus_eps")
    ncol = 3 if hv else 2
    fig, axs = plt.subplots(1, ncol, figsize=(5 * ncol, 4))
    G = error_transfer(design.lin.A, design.L, design.lin.C, design.lin.Bd)
    try:
        control.pole_zero_plot(control.pole_zero_map(G), ax=axs[0], title=f"poles of A - LC ({design.method})")
    except Exception:  # noqa: BLE001 - fall back to a plain scatter
        p = np.linalg.eigvals(design.A_obs)
        axs[0].plot(p.real, p.imag, "x")
        axs[0].set_title(f"poles of A - LC ({design.method})")
    axs[0].set_title(f"poles of A - LC ({design.method})", fontsize=10)
    axs[0].set_xlabel("Re")
    axs[0].set_ylabel("Im")
    axs[0].grid(True, alpha=0.3)
    if design.report["hurwitz"]["verdict"]:
        pm = np.abs(np.linalg.eigvals(design.A_obs))
        w = np.logspace(np.log10(pm.min() / 1e3), np.log10(pm.max() * 1e3), 400)
        try:
            control.singular_values_plot(G, w, ax=axs[1], title="delta -> e singular values (4.40)")
        except Exception:  # noqa: BLE001
            sv = [np.linalg.svd(np.asarray(G(1j * wi)).reshape(G.noutputs, G.ninputs), compute_uv=False) for wi in w]
            axs[1].loglog(w, np.array(sv))
            axs[1].set_title("delta -> e singular values (4.40)")
        axs[1].set_title("singular values of delta -> e, G(jw) (4.40)", fontsize=10)
        hn = design.report["hinf"]
        if np.isfinite(hn.get("value", np.inf)):
            axs[1].axhline(hn["value"], ls=":", color="k", lw=0.8)
    if hv:
        e = [r["eps"] for r in hv["rows"]]
        for tag, st in (("chain", "o-"), ("linearised", "s--")):
            axs[2].loglog(e, [r[f"hinf_{tag}"] for r in hv["rows"]], st, label=f"{tag}")
        e0 = np.array(e)
        ref = hv["rows"][-1]["hinf_chain"] * e0 / e0[-1]
        axs[2].loglog(e0, ref, "k:", label="O(eps)")
        axs[2].set_xlabel("eps")
        axs[2].set_ylabel("||G||_inf")
        axs[2].set_title("H-infinity norm of delta -> e vs eps")
        axs[2].grid(True, which="both", alpha=0.3)
        axs[2].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_peaking(peak, path):
    """Figure: peaks of ``x2 - x2hat`` and of the torque versus eps (log-log), per ``u_max``."""
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    ums = sorted({r["u_max"] for r in peak["rows"]})
    for um in ums:
        sub = [r for r in peak["rows"] if r["u_max"] == um]
        e = np.array([r["eps"] for r in sub])
        lab = "no saturation" if um <= 0 else f"u_max = {um:g} N m"
        axs[0].loglog(e, [r["peak_velocity_estimation_error"] for r in sub], "o-", label=lab)
        axs[1].loglog(e, [r["peak_tau"] for r in sub], "o-", label=f"|tau| applied, {lab}")
        axs[1].loglog(e, [r["peak_tau_commanded"] for r in sub], "x:", label=f"|tau_c| commanded, {lab}")
        axs[1].loglog(e, [r["peak_tau_excess"] for r in sub], "s--", label=f"|tau - tau_baseline|, {lab}")
    e = np.array(sorted({r["eps"] for r in peak["rows"]}))
    y0 = peak["rows"][0]["peak_velocity_estimation_error"] * peak["rows"][0]["eps"]
    axs[0].loglog(e, y0 / e, "k:", label="O(1/eps)")
    axs[0].set_title("peak |x2 - x2hat| (peaking)")
    axs[1].set_title("peak control input")
    for ax in axs:
        ax.set_xlabel("eps")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
