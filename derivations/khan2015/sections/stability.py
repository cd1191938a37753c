"""Section "Stability analysis (observers)": poles and Lyapunov solutions of the observers'
error dynamics at the thesis gains, and the TVHGO (5.40) at frozen times."""
from __future__ import annotations

import numpy as np

from workbench.report import Figure, Section, Table
from workbench.report.blocks import png_bytes

__all__ = ["stability_section"]


def stability_section(quick=False):
    """Observer error dynamics at the thesis gains: poles, Lyapunov solutions, TVHGO at frozen times."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from workbench.analysis.observer_design import analyse_gains
    from workbench.model.robots import load_robot

    robot = load_robot("thesis-arm")
    s = Section(
        "stability",
        "Stability analysis (observers)",
        "The observer error dynamics linearised about the reference point qr(0) (python-control: poles of A - L C, "
        "the Lyapunov equation (A - LC)^T P + P (A - LC) = -I by control.lyap), at the thesis's own simulation gains. "
        "The TVHGO gains (5.40) grow from lambda1(0) = 0, so its error dynamics are analysed at frozen times.",
    )
    cases = [
        ("CHGO (5.6.1)", "chgo", [51.0, 1.0, 50.0, 1.0 + 100.0**4], None),
        ("TVHGO (5.6.2), t = 0.01 s", "tvhgo", [100.0, 100.0, 1.0, 500.0], 0.01),
        ("TVHGO (5.6.2), t = 1 s", "tvhgo", [100.0, 100.0, 1.0, 500.0], 1.0),
        ("workbench HGO, eps = 0.005", "hgo", [2.0, 1.0, 0.005, 0.0], None),
    ]
    rows, data = [], {}
    for label, kind, p, tg in cases:
        d = analyse_gains(robot, kind, p, t_gain=tg)
        r = d.report
        poles = [complex(a, b) for a, b in r["poles"]]
        ly = r["lyapunov"]
        rows.append([
            label, ", ".join(f"{z.real:.4g}{z.imag:+.3g}j" if abs(z.imag) > 1e-12 else f"{z.real:.4g}" for z in poles),
            "holds" if r["hurwitz"]["verdict"] else "fails", f"{r['hurwitz']['max_real_part']:.4g}",
            "holds" if ly.get("positive_definite") else "fails", f"{ly.get('condition_number', float('nan')):.3g}",
        ])
        data[label] = r
    s.blocks.append(
        Table(
            "stability-observers",
            ["observer and gains", "poles of A - LC", "Hurwitz", "max Re", "P > 0", "cond(P)"],
            rows,
            "Linearised observer error dynamics at the thesis's gains (CHGO: L1 = 51, L2 = 1, L3 = 50, L4 = 1 + 100^4; "
            "TVHGO: lambda = lambda_max = 100, varsigma = 1, L3 = 500).",
            "workbench design observer (analyse_gains) / python-control",
        )
    )
    ts = np.logspace(-4, np.log10(15.0), 25 if quick else 60)
    mr = []
    for t in ts:
        d = analyse_gains(robot, "tvhgo", [100.0, 100.0, 1.0, 500.0], t_gain=float(t))
        mr.append(d.report["hurwitz"]["max_real_part"])
    mr = np.asarray(mr)
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.semilogx(ts, mr, "o-", ms=3)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("frozen time t (s)")
    ax.set_ylabel("max Re(pole)")
    ax.set_title("TVHGO error dynamics at frozen times (5.40)")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.grid(True, which="both", alpha=0.3)
    s.blocks.append(Figure("stability-tvhgo-frozen.png", png_bytes(fig), "Largest real part of the TVHGO error-dynamics poles with the gains of (5.40) frozen at time t.",
                           "workbench report (stability section: analyse_gains over frozen t)"))
    bad = ts[mr >= 0]
    s.blocks.append(
        f"Frozen-time TVHGO error dynamics are not Hurwitz for t in [{bad.min():.3g}, {bad.max():.3g}] s of the sampled grid."
        if bad.size else "Frozen-time TVHGO error dynamics are Hurwitz at every sampled time."
    )
    s.blocks.append("Frozen-time eigenvalues are evidence about the time-varying system, not a proof either way; "
                    "the audit's claims T5.2 and T5.3 check the printed Lyapunov arguments themselves.")
    data["tvhgo_frozen"] = {"t": ts.tolist(), "max_real_part": mr.tolist()}
    s.data["stability"] = data
    return s

