"""Section "Simulations (chapter 5)": every chapter 5 scenario, its figures, and the comparison with
the values read off the thesis's figures (:data:`.common.THESIS_VALUES`)."""
from __future__ import annotations

from pathlib import Path

from workbench.report import Figure, Section, Table
from workbench.report.blocks import anchored_paragraph

from .common import RATIO_BAND, THESIS_VALUES, thesis_ratio, thesis_values

__all__ = ["simulations_section"]


def _animation(res, cmd):
    """The arm in 3D (:mod:`workbench.viz`): the point masses as spheres on rods, a comparison's two
    runs in two colours, the reference's ghost and the tool path; embedded (offline) in index.html."""
    import html

    anim = res.animate(geometry="skeleton", fps=25)
    say = (f"{res.name} in 3D: the thesis arm's point masses as spheres on massless rods, "
           + ("the two observers' runs in two colours, " if res.runs else "")
           + f"the reference as a translucent ghost, the tool's path; play, pause, scrub or slow the time "
           f"({sum(anim.frames)} frames, {anim.size / 1e6:.1f} MB, no network).")
    frame = (f'<figure id="fig-{res.name}-animation">{anim.iframe(height=440)}'
             f"<figcaption>{html.escape(say)} Produced by <code>{html.escape(cmd)} --animate</code>.</figcaption></figure>")
    return ("html", frame, f"*{say[:-1]}; in index.html.* Produced by `{cmd} --animate`.")


def simulations_section(quick=False, progress=None):
    """Every chapter 5 scenario, its thesis-style figures, and the comparison with the thesis's figures."""
    import tempfile

    from workbench.loop.scenarios import list_scenarios
    from workbench.sim.figures import comparison_figures, run_figures
    from workbench.sim.simulation import run_scenario

    s = Section(
        "simulations",
        "Simulations (chapter 5)",
        "Every chapter 5 scenario (derivations/khan2015/scenarios/), simulated by CVODES (BDF, exact Jacobian) "
        "on the generated C right-hand side. Quantities the thesis leaves open are chosen in the TOML files, each with its reason.",
    )
    tv = thesis_values()
    peaks_ref = {k: v["value"] for k, v in tv["peak_abs_tau"].items()}
    vel_ref = {k: v["text"] for k, v in tv["velocity_estimation_error"].items()}
    pos_ref = float(tv["position_estimation_error"]["value"])
    names = [n for n in list_scenarios() if n.startswith("ch5-")]
    if quick:  # --quick: cases 1 and 4 of each observer, 6 s horizons
        names = [n for n in names if n.endswith(("case1", "case4")) and n != "ch5-compare"]
        s.intro += " This is a --quick build: cases 1 and 4 only, 6 s horizons; `workbench report` runs every scenario over 15 s."
    overrides = {"horizon": 6.0} if quick else {}
    rows, classes, summaries, per_scenario = [], {}, {}, []
    for k, name in enumerate(names):
        if progress:
            progress(k / len(names), name)
        res = run_scenario(name, **overrides)
        summ = res.summary
        summaries[name] = summ
        cmd = f"workbench simulate --scenario {name}" + (" (report --quick: horizon 6 s)" if quick else "")
        figs = []
        with tempfile.TemporaryDirectory() as tmp:
            if getattr(res, "runs", None):
                comparison_figures(res.runs, tmp)
                files = ["comparison.png"]
            else:
                run_figures(res, tmp)
                files = ["positions.png", "estimation_errors.png", "torques.png"] if quick else sorted(
                    f.name for f in Path(tmp).glob("*.png"))
            for fn in files:
                figs.append(Figure(f"{name}-{fn}", (Path(tmp) / fn).read_bytes(), f"{name}: {fn[:-4].replace('_', ' ')}.", cmd))
        if name == ("ch5-chgo-case4" if quick else "ch5-compare"):
            figs.append(_animation(res, cmd))
        obs = res.parameters.get("observer", "") if getattr(res, "parameters", None) else ""
        per_scenario.append((name, f"{name} ({obs})" if obs else name, figs))
        if "compare" in summ:
            continue
        r = len(rows)
        peak = max(summ["peak_abs_tau"])
        ref = peaks_ref.get(name)
        pos = max(summ["max_abs_position_estimation_error"])
        ratio, cls = thesis_ratio(peak, ref, "why-differ")
        thesis_run = name in peaks_ref  # the workbench's own observers (ch5-hgo-*) are not in the thesis
        pratio, pcls = thesis_ratio(pos, pos_ref, "why-qhat") if thesis_run else ("", "")
        if cls:
            classes[(r, 5)] = cls
        if pcls:
            classes[(r, 10)] = pcls
        rows.append([
            name, obs, summ["backend"], f"{peak:.1f}", "" if ref is None else f"~{ref}", ratio,
            f"{max(summ['max_abs_velocity_estimation_error']):.2e}", vel_ref.get(name, ""),
            f"{pos:.2e}", f"~{pos_ref:g}" if thesis_run else "", pratio,
            f"{max(summ['rms_tracking_error']):.3f}",
        ])
    s.blocks.append(
        Table(
            "simulations-vs-thesis",
            ["scenario", "observer", "backend", "peak |tau| (N m)", "thesis peak |tau| (N m)", "ratio",
             "max |qd - qdhat| (rad/s)", "thesis (rad/s)", "max |q - qhat| (rad)", "thesis (rad)", "ratio", "rms |qr - q| (rad)"],
            rows,
            f"Computed values next to the values read off the thesis's figures ({THESIS_VALUES} names the figure of each "
            f"value). Ratios outside {RATIO_BAND[0]}-{RATIO_BAND[1]} are highlighted and link to their explanation below.",
            "workbench simulate --scenario NAME" + (" (report --quick: horizon 6 s)" if quick else ""),
            html_cols=(5, 10),
            cell_classes=classes,
        )
    )
    s.blocks.append(anchored_paragraph(
        "why-differ",
        "The thesis gives neither the external-force waveform nor gamma_eta nor etahat(0), and its 'initial error' is not "
        "defined precisely; the scenario files state the choices made (force A sin/cos from the figures' 5 s onset, "
        "gamma_eta = gamma_a, etahat(0) = ahat(0), 'no initial error' = q(0) = qr(0)). The thesis values are the tops of "
        "its figure axes, read by eye.", "Why the peak torques differ where they do."))
    chgo_pos = [max(summaries[n]["max_abs_position_estimation_error"]) for n in summaries if n.startswith("ch5-chgo-")]
    if chgo_pos:
        worst = max(chgo_pos)
        s.blocks.append(anchored_paragraph(
            "why-qhat",
            "The printed CHGO (5.28)-(5.29) is driven by the measured velocity x2 (audit claim 5.28-5.29/signals): over the "
            f"CHGO runs above its largest position estimation error |q - qhat| is {worst:.2e} rad, against about "
            f"{pos_ref:g} rad in the thesis's figures"
            + (" -- the observer as printed cannot have produced those figures; its position-error panels show round-off."
               if worst < 1e-3 else "."), "Why |q - qhat| differs."))
    for name, title, figs in per_scenario:
        s.blocks.append(("heading", f"sim-{name}", title))
        s.blocks.extend(figs)
    s.data["simulations"] = summaries
    return s

